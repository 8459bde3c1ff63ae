"""Fit the statistical UVDAR sensor of ``--sensing model`` from decoding data.

Decodes the frames of the UVDAR benchmark (``bench_uvdar.py``: three quadrotors at 2-16 m,
analytic renderer, connected-component detector) and fits, against range r:
range bias ``b0 + b1 r`` and robust range spread ``s0 + s1 r`` (m), the robust bearing
error (rad), and the share of frames in which a target in view is decoded. Writes
``sim/data/uvdar_model.json``, which ``sim.sensing_model`` reads.

Run: ``python benchmarks/fit_uvdar_model.py [--duration S] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from bench_uvdar import bench_scene

from synth_data.analytic import AnalyticRenderer, SensorParams
from uvdar.decode import DecoderParams, UvdarDecoder
from uvdar.markers import load_layout

BINS = np.array([2, 4, 6, 8, 10, 12, 14, 16.0])


def decoded(switch_at: float, duration: float, seed: int):
    """(frame, estimates) of the left camera over ``duration`` s of bench_uvdar's scene."""
    scene = bench_scene(switch_at=switch_at)
    cam = scene.rig["left"]
    renderer = AnalyticRenderer(scene, cam, SensorParams(), seed=seed)
    decoder = UvdarDecoder(cam.model, load_layout(), scene.codebook.codes, 60.0, DecoderParams())
    times = np.arange(int(duration * 60)) / 60.0
    k = 0
    for start in range(0, len(times), 120):
        for f in renderer.render_batch(times[start:start + 120]):
            yield f, decoder.process(f.image, k, f.t)
            k += 1


def samples(duration: float) -> tuple[np.ndarray, np.ndarray]:
    """(range, range error, bearing error) per decoded target-frame, and (range, decoded?)
    per target-frame in which the target had a lit, visible LED."""
    errs, seen = [], []
    for f, est in decoded(1e9, duration, seed=1):
        codes_seen = set(int(c) for c in est.code)
        for code in np.unique(f.truth.code):
            sel = f.truth.code == code
            centre = f.truth.xyz[sel].mean(axis=0)
            r = float(np.linalg.norm(centre))
            if (f.truth.visible[sel] & f.truth.on[sel]).any() or int(code) in codes_seen:
                seen.append((r, int(code) in codes_seen))
        for j in range(len(est)):
            sel = f.truth.code == est.code[j]
            if not sel.any():
                continue
            centre = f.truth.xyz[sel].mean(axis=0)
            r = float(np.linalg.norm(centre))
            p = est.position[j]
            bearing = np.arccos(np.clip(p @ centre / (np.linalg.norm(p) * r), -1.0, 1.0))
            errs.append((r, float(np.linalg.norm(p)) - r, float(bearing)))
    return np.asarray(errs), np.asarray(seen, dtype=float)


def code_switch_delay(duration: float) -> float:
    """Seconds from a MAV's switch to the active-mode code until the decoder reports it."""
    switch = duration / 2
    active = bench_scene(switch_at=switch).codebook.active_target
    for f, est in decoded(switch, duration, seed=2):
        if f.t >= switch and (est.code == active).any():
            return float(f.t - switch)
    return float("nan")


def robust_std(x: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def fit(errs: np.ndarray, seen: np.ndarray) -> dict:
    centres, bias, spread, detect = [], [], [], []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        e = errs[(errs[:, 0] >= lo) & (errs[:, 0] < hi)]
        s = seen[(seen[:, 0] >= lo) & (seen[:, 0] < hi)]
        if len(e) < 20:
            continue
        centres.append((lo + hi) / 2)
        bias.append(float(np.median(e[:, 1])))
        spread.append(robust_std(e[:, 1]))
        detect.append(float(s[:, 1].mean()) if len(s) else 1.0)
    c = np.asarray(centres)
    b1, b0 = np.polyfit(c, bias, 1)
    s1, s0 = np.polyfit(c, spread, 1)
    return {
        "range_bias": [float(b0), float(b1)],
        "range_std": [max(float(s0), 0.01), float(s1)],
        "bearing_std_rad": robust_std(errs[:, 2]) + float(np.median(errs[:, 2])),
        "detection": {"range_m": centres, "probability": detect},
        "max_range_m": 15.0,
        "source": "benchmarks/fit_uvdar_model.py on bench_uvdar's scene (analytic frames, components)",
        "samples": int(len(errs)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of frames to decode")
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).resolve().parents[1] / "sim" / "data" / "uvdar_model.json")
    args = ap.parse_args(argv)
    model = fit(*samples(args.duration))
    model["code_switch_s"] = code_switch_delay(min(args.duration, 10.0))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(model, indent=2) + "\n")
    print(json.dumps(model, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
