"""Datasets rendered in parallel through the sweep machinery (Dask): detector RGB frames.

``generate_predator_dataset`` cuts a split into chunks of frames, renders them on a
Dask cluster (local by default, ``scheduler`` for an existing one) and writes the
labels once every chunk is in. Chunks already rendered (their ``chunks/*.json``
label files exist) are not rendered again, so an interrupted run resumes.
"""

from __future__ import annotations

import json
from pathlib import Path

from synth_data.predator import SPLITS, render_chunk, write_predator_dataset


def _chunk(job: tuple[str, int, int, int, str]) -> tuple[int, list[dict]]:
    out, seed, start, stop, split = job
    rows = render_chunk(out, seed, start, stop, SPLITS[split][1])
    return start, rows


def generate_predator_dataset(
    out_dir: str | Path,
    split: str,
    count: int,
    seed: int | None = None,
    workers: int = 2,
    scheduler: str | None = None,
    chunk: int = 200,
    progress: bool = True,
) -> Path:
    """Render ``count`` frames of ``split`` into ``out_dir`` on Dask (see the module)."""
    from sim.sweep import dask_results

    if split not in SPLITS:
        raise ValueError(f"unknown split '{split}' (one of {', '.join(SPLITS)})")
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    seed = SPLITS[split][0] if seed is None else seed
    out = Path(out_dir)
    done_dir = out / "chunks"
    done_dir.mkdir(parents=True, exist_ok=True)
    starts = list(range(0, count, chunk))

    def done_file(start: int) -> Path:
        return done_dir / f"{seed}-{start:06d}-{min(start + chunk, count):06d}.json"

    todo = [(str(out), seed, s, min(s + chunk, count), split) for s in starts if not done_file(s).exists()]
    for start, rows in dask_results(
        _chunk,
        todo,
        [f"frames-{split}-{seed}-{j[2]}" for j in todo],
        scheduler,
        workers,
        progress,
        desc=f"{split} frames",
        total=len(starts),
    ):
        tmp = done_file(start).with_suffix(".partial")
        tmp.write_text(json.dumps(rows))
        tmp.replace(done_file(start))
    chunks = [json.loads(done_file(s).read_text()) for s in starts]
    return write_predator_dataset(out, count, split, seed, chunks=chunks)
