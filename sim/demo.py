"""``uvdar-escape demo``: the main job on its embedded defaults.

Until the closed-loop simulation lands, the demo renders the default scene
(``hover-3``: an observer with two UV fisheye cameras and three blinking
quadrotors) and writes the frames, their truth and a preview image.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synth_data.core import Frame
from synth_data.io import render_dataset
from synth_data.scenario import load_scenario

DEMO_SCENARIO = "hover-3"
_COLOURS = [(255, 120, 40), (60, 200, 255), (120, 255, 80), (255, 80, 200), (200, 200, 60)]


@dataclass(frozen=True)
class DemoResult:
    """What the demo made, and the lines the command prints."""

    out_dir: Path
    preview: Path
    lines: tuple[str, ...]


class _Preview:
    """Accumulates a max-over-time image per camera and truth markers every second."""

    def __init__(self, fps: float) -> None:
        self.stack: dict[str, np.ndarray] = {}
        self.marks: dict[str, list[tuple[int, float, float]]] = {}
        self.every = max(1, int(round(fps)))
        self.count: dict[str, int] = {}
        self.lit_visible = 0

    def __call__(self, frame: Frame) -> None:
        cam = frame.camera
        k = self.count.get(cam, 0)
        self.count[cam] = k + 1
        acc = self.stack.get(cam)
        self.stack[cam] = frame.image.copy() if acc is None else np.maximum(acc, frame.image)
        tr = frame.truth
        seen = tr.visible & tr.on
        self.lit_visible += int(seen.sum())
        if k % self.every == 0:
            for target in np.unique(tr.target[tr.visible]):
                sel = tr.visible & (tr.target == target)
                u, v = np.nanmean(tr.uv[sel], axis=0)
                self.marks.setdefault(cam, []).append((int(target), float(u), float(v)))

    def save(self, path: Path) -> None:
        import cv2

        panels = []
        for cam, img in self.stack.items():
            rgb = cv2.cvtColor(cv2.convertScaleAbs(img, alpha=2.0), cv2.COLOR_GRAY2BGR)
            for target, u, v in self.marks.get(cam, []):
                colour = _COLOURS[target % len(_COLOURS)]
                cv2.circle(rgb, (int(round(u)), int(round(v))), 9, colour, 1, cv2.LINE_AA)
            for target in sorted({m[0] for m in self.marks.get(cam, [])}):
                cv2.putText(rgb, f"target {target}", (10, 50 + 22 * target), cv2.FONT_HERSHEY_SIMPLEX,
                            0.55, _COLOURS[target % len(_COLOURS)], 1, cv2.LINE_AA)
            cv2.putText(rgb, f"{cam} camera: LED trails over the run, truth every 1 s", (10, 24),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
            panels.append(rgb)
        cv2.imwrite(str(path), np.concatenate(panels, axis=1))


def run_demo(out_dir: Path, progress: bool = True) -> DemoResult:
    """Render ``hover-3`` into ``out_dir`` and write ``preview.png`` there."""
    scenario = load_scenario(DEMO_SCENARIO)
    preview = _Preview(scenario.fps)
    start = time.perf_counter()
    summary = render_dataset(scenario, out_dir, progress=progress, on_frame=preview)
    elapsed = time.perf_counter() - start
    path = Path(out_dir) / "preview.png"
    preview.save(path)
    n = summary.frames * len(summary.cameras)
    lines = (
        f"scenario {scenario.name}: {len(scenario.scene.targets)} quadrotors, "
        f"{scenario.duration:.0f} s at {scenario.fps:.0f} fps, cameras {', '.join(summary.cameras)}",
        f"rendered {n} frames in {elapsed:.1f} s ({n / elapsed:.0f} frames/s, writing included)",
        f"lit and visible LED images: {preview.lit_visible}",
        f"frames and truth: {', '.join(str(p) for p in summary.files)}",
        f"preview: {path}",
    )
    return DemoResult(Path(out_dir), path, lines)
