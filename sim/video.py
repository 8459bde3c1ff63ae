"""A top-down video of a run: MAVs coloured by mode, the predator, trails and obstacles.

Drawn with OpenCV straight into frames (no figure per frame), written as MP4 (``mp4v``);
one video frame per logged control step, played back at ``speed`` times real time.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from controller.swarm import ACTIVE, NORMAL, PASSIVE
from sim.engine import SimResult

# BGR colours: Normal blue, Active red, Passive orange (the plots' colours), predator black.
_MODE_BGR = {NORMAL: (180, 119, 31), ACTIVE: (40, 39, 214), PASSIVE: (14, 127, 255)}
_PREDATOR_BGR = (0, 0, 0)
_OBSTACLE_BGR = (90, 120, 90)


class _View:
    """World x, y (m) -> pixel (u, v) with y up, fitted around the whole run."""

    def __init__(self, xy: np.ndarray, size: int, margin: float = 3.0) -> None:
        lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
        self.span = float(max(hi - lo))
        self.centre = (lo + hi) / 2
        self.size = size
        self.scale = size / self.span  # px per m

    def px(self, xy: np.ndarray) -> np.ndarray:
        rel = (np.asarray(xy)[..., :2] - self.centre) * self.scale
        uv = np.stack([self.size / 2 + rel[..., 0], self.size / 2 - rel[..., 1]], axis=-1)
        return uv.round().astype(np.int32)


def write_video(
    result: SimResult,
    path: str | Path,
    size: int = 720,
    speed: float = 1.0,
    trail_s: float = 3.0,
    progress: bool = False,
) -> Path:
    """Write the run as an MP4 video of ``size`` x ``size`` pixels; returns the path."""
    if size < 64:
        raise ValueError(f"video size must be at least 64 px, got {size}")
    if speed <= 0:
        raise ValueError(f"video speed must be positive, got {speed}")
    log = result.log
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dt = float(np.median(np.diff(log.t))) if len(log.t) > 1 else 0.1
    fps = speed / dt
    all_xy = np.concatenate([log.position.reshape(-1, 3), log.predator])[:, :2]
    view = _View(all_xy, size)
    base = np.full((size, size, 3), 245, np.uint8)
    obs = result.obstacles
    for x, y, r, *_ in obs.cylinders:
        cv2.circle(
            base,
            tuple(int(c) for c in view.px(np.array([x, y]))),
            max(1, int(r * view.scale)),
            _OBSTACLE_BGR,
            -1,
            cv2.LINE_AA,
        )
    for x0, y0, _, x1, y1, _ in obs.boxes:
        a, b = view.px(np.array([x0, y1])), view.px(np.array([x1, y0]))
        cv2.rectangle(base, tuple(int(c) for c in a), tuple(int(c) for c in b), _OBSTACLE_BGR, -1)
    bar_m = 10.0 ** np.floor(np.log10(view.span / 4))  # a scale bar of 1, 10 or 100 m
    bar = int(bar_m * view.scale)
    cv2.line(base, (20, size - 20), (20 + bar, size - 20), (0, 0, 0), 2)
    cv2.putText(
        base, f"{bar_m:g} m", (20, size - 28), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA
    )

    tmp = path.with_name(path.name + ".partial.mp4")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (size, size))
    if not writer.isOpened():
        raise OSError(f"{path}: OpenCV cannot write MP4 video here")
    mav_px = view.px(log.position)  # (T,N,2)
    pred_px = view.px(log.predator)  # (T,2)
    trail = max(1, int(round(trail_s / dt)))
    radius = max(2, int(0.5 * view.scale))
    try:
        for k in tqdm(range(len(log.t)), desc="video", unit="frame", disable=not progress, mininterval=0.5):
            img = base.copy()
            k0 = max(0, k - trail)
            trails = list(np.ascontiguousarray(np.swapaxes(mav_px[k0 : k + 1], 0, 1)))
            cv2.polylines(img, trails, False, (200, 200, 200), 1)
            cv2.polylines(img, [np.ascontiguousarray(pred_px[k0 : k + 1])], False, (120, 120, 120), 1)
            for i, (u, v) in enumerate(mav_px[k]):
                colour = _MODE_BGR.get(int(log.mode[k, i]), (128, 128, 128))
                cv2.circle(img, (int(u), int(v)), radius, colour, -1 if log.flying[k, i] else 1, cv2.LINE_AA)
            u, v = pred_px[k]
            cv2.drawMarker(img, (int(u), int(v)), _PREDATOR_BGR, cv2.MARKER_TILTED_CROSS, 3 * radius, 2)
            counts = np.bincount(log.mode[k].astype(np.int64), minlength=3)
            cv2.putText(
                img,
                f"t = {log.t[k]:5.1f} s   normal {counts[NORMAL]}  active {counts[ACTIVE]}  "
                f"passive {counts[PASSIVE]}",
                (10, 24),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.6,
                (0, 0, 0),
                1,
                cv2.LINE_AA,
            )
            writer.write(img)
    finally:
        writer.release()
    tmp.replace(path)
    return path
