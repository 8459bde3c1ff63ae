"""Writing rendered datasets: lossless video or PNG folders per camera, and ``truth.csv``.

``truth.csv`` has one row for every LED in every frame, visible or not:
``frame,t,camera,target,led,x,y,z,u,v,on,visible`` (x, y, z in metres in that
camera's frame; u, v in pixels, empty where the LED cannot be imaged), plus the
``code`` index the LED shows.
"""

from __future__ import annotations

import csv
import json
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from synth_data.analytic import AnalyticRenderer
from synth_data.core import Frame, Renderer
from synth_data.scenario import Scenario

TRUTH_COLUMNS = ["frame", "t", "camera", "target", "led", "x", "y", "z", "u", "v", "on", "visible",
                 "code"]


class FrameWriter:
    """Lossless 8-bit mono frames of one camera: an FFV1 ``.mkv`` or a folder of PNGs.

    Encoding runs on a worker thread of its own (OpenCV releases the GIL), in order.
    """

    def __init__(self, out_dir: Path, camera: str, size: tuple[int, int], fps: float,
                 fmt: str = "mkv") -> None:
        self.fmt = fmt
        self.count = 0
        self._pool = ThreadPoolExecutor(max_workers=1)
        self._pending: deque[Future] = deque()
        if fmt == "mkv":
            self.path = out_dir / f"{camera}.mkv"
            self._tmp = out_dir / f"{camera}.partial.mkv"
            self._video = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"FFV1"), fps, size,
                                          isColor=False)
            if not self._video.isOpened():
                raise ValueError(f"{self.path}: this OpenCV build cannot write FFV1 video; use PNGs")
        elif fmt == "png":
            self.path = out_dir / camera
            self._tmp = out_dir / f"{camera}.partial"
            self._tmp.mkdir(parents=True, exist_ok=True)
        else:
            raise ValueError(f"unknown frame format '{fmt}' (mkv or png)")

    def _write(self, image: np.ndarray, index: int) -> None:
        if self.fmt == "mkv":
            self._video.write(image)
        else:
            cv2.imwrite(str(self._tmp / f"{index:06d}.png"), image)

    def write(self, image: np.ndarray) -> None:
        """Append one ``(h,w)`` uint8 frame (queued; at most 120 wait at a time)."""
        self._pending.append(self._pool.submit(self._write, image, self.count))
        self.count += 1
        while len(self._pending) > 120:
            self._pending.popleft().result()

    def close(self, complete: bool) -> None:
        """Finish the file; only a complete one gets its final name."""
        while self._pending:
            self._pending.popleft().result()
        self._pool.shutdown()
        if self.fmt == "mkv":
            self._video.release()
        if complete:
            if self.path.is_dir():
                for old in self.path.glob("*.png"):
                    old.unlink()
                self.path.rmdir()
            self._tmp.replace(self.path)


def truth_rows(index: int, frame: Frame) -> Iterable[list]:
    """The truth.csv rows of one frame."""
    tr = frame.truth
    for k in range(len(tr)):
        u, v = tr.uv[k]
        x, y, z = tr.xyz[k]
        yield [index, f"{frame.t:.6f}", frame.camera, int(tr.target[k]), int(tr.led[k]),
               f"{x:.5f}", f"{y:.5f}", f"{z:.5f}",
               "" if np.isnan(u) else f"{u:.4f}", "" if np.isnan(v) else f"{v:.4f}",
               int(tr.on[k]), int(tr.visible[k]), int(tr.code[k])]


@dataclass(frozen=True)
class RenderSummary:
    """What ``render_dataset`` wrote."""

    out_dir: Path
    frames: int
    cameras: tuple[str, ...]
    files: tuple[Path, ...]


def make_renderers(scenario: Scenario, seed: int) -> list[Renderer]:
    """One renderer per rig camera, as the scenario asks (analytic or pyrender)."""
    if scenario.renderer == "pyrender":
        from synth_data.pyrender_renderer import PyrenderRenderer

        return [PyrenderRenderer(scenario.scene, cam, scenario.sensor, seed=seed + i)
                for i, cam in enumerate(scenario.scene.rig)]
    return [AnalyticRenderer(scenario.scene, cam, scenario.sensor, seed=seed + i)
            for i, cam in enumerate(scenario.scene.rig)]


def render_dataset(scenario: Scenario, out_dir: str | Path, seed: int | None = None,
                   fmt: str = "mkv", batch: int = 60, progress: bool = True,
                   on_frame: Callable[[Frame], None] | None = None) -> RenderSummary:
    """Render every frame of every rig camera of ``scenario`` into ``out_dir``.

    Files are written under temporary names and renamed when complete, so an
    interrupted run never leaves output that looks finished.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seed = scenario.seed if seed is None else seed
    times = scenario.frame_times
    renderers = make_renderers(scenario, seed)
    model = scenario.scene.rig.cameras[0].model
    writers = [FrameWriter(out, r.camera.name, (model.width, model.height), scenario.fps, fmt)
               for r in renderers]
    truth_tmp = out / "truth.csv.partial"
    bar = tqdm(total=len(times) * len(renderers), desc=f"render {scenario.name}", unit="frame",
               disable=not progress)
    complete = False
    try:
        with truth_tmp.open("w", newline="") as fh:
            out_csv = csv.writer(fh)
            out_csv.writerow(TRUTH_COLUMNS)
            for start in range(0, len(times), batch):
                chunk = times[start:start + batch]
                for renderer, writer in zip(renderers, writers):
                    frames = (renderer.render_batch(chunk) if hasattr(renderer, "render_batch")
                              else [renderer.render(t) for t in chunk])
                    for offset, frame in enumerate(frames):
                        writer.write(frame.image)
                        out_csv.writerows(truth_rows(start + offset, frame))
                        if on_frame is not None:
                            on_frame(frame)
                    bar.update(len(frames))
        complete = True
    finally:
        for w in writers:
            w.close(complete)
        bar.close()
    truth_tmp.replace(out / "truth.csv")
    meta = {"scenario": scenario.name, "seed": seed, "fps": scenario.fps, "frames": len(times),
            "cameras": [r.camera.name for r in renderers], "format": fmt,
            "renderer": scenario.renderer,
            "source": str(scenario.source) if scenario.source else None}
    (out / "render.json").write_text(json.dumps(meta, indent=2) + "\n")
    return RenderSummary(out, len(times), tuple(meta["cameras"]),
                         tuple(w.path for w in writers) + (out / "truth.csv",))


def read_frames(path: str | Path) -> Iterable[np.ndarray]:
    """Frames of a written camera (``.mkv`` file or PNG folder) as ``(h,w)`` uint8 arrays."""
    p = Path(path)
    if p.is_dir():
        for f in sorted(p.glob("*.png")):
            yield cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        return
    cap = cv2.VideoCapture(str(p))
    if not cap.isOpened():
        raise ValueError(f"{p}: cannot open video")
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                break
            yield img if img.ndim == 2 else img[:, :, 0]
    finally:
        cap.release()
