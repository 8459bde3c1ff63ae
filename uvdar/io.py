"""Offline decoding I/O: frame sources (video, image folder, ROS bag), CSV rows, annotated video."""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from uvdar.camera import CameraModel
from uvdar.decode import TargetEstimates, UvdarDecoder
from uvdar.detect import Blobs

DECODE_COLUMNS = ["frame", "t", "camera", "target", "x", "y", "z", "cov_xx", "cov_xy", "cov_xz", "cov_yy",
                  "cov_yz", "cov_zz", "n_markers", "code"]
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm"}
VIDEO_SUFFIXES = {".mp4", ".avi", ".mkv", ".mov", ".webm"}


@dataclass(frozen=True)
class FrameSource:
    """An opened input: its frames with timestamps, and what is known of its timing."""

    path: Path
    kind: str  # video, images, rosbag
    fps: float | None  # None where the input carries per-frame stamps only
    count: int | None
    topic: str | None = None  # ROS bags: the image topic

    def frames(self, color: bool = False) -> Iterator[tuple[float | None, NDArray[np.uint8]]]:
        """(timestamp or None, 8-bit frame) in order: mono, or RGB ``(H,W,3)`` with ``color``."""
        if self.kind == "video":
            cap = cv2.VideoCapture(str(self.path))
            try:
                while True:
                    ok, img = cap.read()
                    if not ok:
                        break
                    yield None, _convert(img, "bgr", color)
            finally:
                cap.release()
        elif self.kind == "images":
            for f in _images(self.path):
                img = cv2.imread(str(f), cv2.IMREAD_COLOR if color else cv2.IMREAD_GRAYSCALE)
                if img is None:
                    raise ValueError(f"{f}: not a readable image")
                yield None, _convert(img, "bgr", color)
        else:
            assert self.topic is not None
            yield from _bag_frames(self.path, self.topic, color)


def _convert(img: NDArray[np.uint8], order: str, color: bool) -> NDArray[np.uint8]:
    """A decoded frame (mono, or 3 channels in ``order`` bgr/rgb) as mono or RGB."""
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB) if color else img
    if color:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if order == "bgr" else np.ascontiguousarray(img)
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if order == "bgr" else cv2.COLOR_RGB2GRAY)


def _images(folder: Path) -> list[Path]:
    return sorted(f for f in folder.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)


def open_source(path: str | Path, topic: str | None = None) -> FrameSource:
    """Open a video file, an image folder or a ROS1/ROS2 bag; ValueError naming what is wrong."""
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{p}: no such input")
    if p.is_dir() and not (p / "metadata.yaml").exists():
        files = _images(p)
        if not files:
            raise ValueError(f"{p}: folder holds no images ({', '.join(sorted(IMAGE_SUFFIXES))})")
        return FrameSource(p, "images", None, len(files))
    if p.suffix == ".bag" or p.is_dir():
        if topic is None:
            raise ValueError(f"{p}: a ROS bag needs --topic")
        return FrameSource(p, "rosbag", None, None, topic)
    if p.suffix.lower() in VIDEO_SUFFIXES or p.is_file():
        cap = cv2.VideoCapture(str(p))
        ok = cap.isOpened()
        fps = cap.get(cv2.CAP_PROP_FPS) if ok else 0.0
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if ok else 0
        first_ok = ok and cap.read()[0]
        cap.release()
        if not first_ok:
            raise ValueError(f"{p}: not a readable video (missing, truncated or corrupt)")
        return FrameSource(p, "video", fps if fps and fps > 0 else None, count or None)
    raise ValueError(f"{p}: unknown input kind")


def _bag_frames(path: Path, topic: str, color: bool = False
                ) -> Iterator[tuple[float | None, NDArray[np.uint8]]]:
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - a dependency of the project
        raise ImportError("reading ROS bags needs 'rosbags' (pip install rosbags)") from exc
    reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    try:
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises several of its own
        raise ValueError(f"{path}: not a readable ROS bag ({exc})") from None
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise ValueError(f"{path}: no topic '{topic}' (topics: "
                             f"{', '.join(sorted({c.topic for c in reader.connections}))})")
        empty = True
        for conn, stamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            empty = False
            yield stamp * 1e-9, _image_message(msg, color)
        if empty:
            raise ValueError(f"{path}: topic '{topic}' holds no messages")
    finally:
        reader.close()


def _image_message(msg, color: bool = False) -> NDArray[np.uint8]:
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if hasattr(msg, "encoding"):  # sensor_msgs/Image
        h, w, step = int(msg.height), int(msg.width), int(msg.step)
        img = data.reshape(h, step)
        if msg.encoding in ("mono8", "8UC1"):
            return _convert(np.ascontiguousarray(img[:, :w]), "bgr", color)
        if msg.encoding in ("bgr8", "rgb8"):
            return _convert(img[:, : 3 * w].reshape(h, w, 3), msg.encoding[:3], color)
        raise ValueError(f"unsupported image encoding '{msg.encoding}'")
    img = cv2.imdecode(data, cv2.IMREAD_COLOR if color else cv2.IMREAD_GRAYSCALE)  # CompressedImage
    if img is None:
        raise ValueError("corrupt compressed image message")
    return _convert(img, "bgr", color)


def rows(est: TargetEstimates, camera: str) -> list[list]:
    """CSV rows (DECODE_COLUMNS) of one frame's estimates."""
    out = []
    for k in range(len(est)):
        c = est.covariance[k]
        x, y, z = est.position[k]
        out.append([est.frame, f"{est.t:.6f}", camera, int(est.target[k]), f"{x:.4f}", f"{y:.4f}",
                    f"{z:.4f}", *(f"{v:.6g}" for v in (c[0, 0], c[0, 1], c[0, 2], c[1, 1], c[1, 2], c[2, 2])),
                    int(est.n_markers[k]), int(est.code[k])])
    return out


def annotate(image: NDArray[np.uint8], blobs: Blobs, decoder: UvdarDecoder, est: TargetEstimates,
             camera: CameraModel) -> NDArray[np.uint8]:
    """A BGR frame with markers, tracks with their codes, and each target's estimate."""
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for u, v in blobs.uv:
        cv2.circle(out, (int(round(u)), int(round(v))), 4, (0, 200, 255), 1, cv2.LINE_AA)
    for tr in decoder.tracker.tracks:
        u, v = tr.predict(decoder.tracker.frame or 0)
        cv2.putText(out, str(tr.id), (int(u) + 5, int(v) - 5), cv2.FONT_HERSHEY_PLAIN, 0.8,
                    (120, 120, 255), 1)
    for k in range(len(est)):
        uv = camera.project(est.position[k][None])[0]
        if np.isfinite(uv).all():
            p = (int(round(uv[0])), int(round(uv[1])))
            cv2.drawMarker(out, p, (80, 255, 80), cv2.MARKER_CROSS, 14, 1)
            d = float(np.linalg.norm(est.position[k]))
            cv2.putText(out, f"T{est.target[k]} c{est.code[k]} {d:.1f}m", (p[0] + 8, p[1] + 14),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.45, (80, 255, 80), 1, cv2.LINE_AA)
    return out


@dataclass(frozen=True)
class DecodeSummary:
    """What ``decode_file`` did."""

    frames: int
    rows: int
    gaps: list[tuple[int, float]]  # (frame, seconds missing before it)


def decode_file(source: FrameSource, decoder: UvdarDecoder, out_csv: Path, fps: float | None,
                camera_name: str = "camera", video: Path | None = None,
                progress: bool = True) -> DecodeSummary:
    """Decode every frame of ``source`` into ``out_csv`` (written under a partial name, renamed
    when complete). Timestamp gaps longer than 1.5 frame periods are reported, and the frame
    counter skips the missing frames so that the blink codes stay aligned."""
    rate = fps or source.fps
    if rate is None:
        if source.kind != "rosbag":
            raise ValueError(f"{source.path}: the input has no timing: give --fps")
    tmp = out_csv.with_name(out_csv.name + ".partial")
    writer = None
    n_rows, n_frames, gaps = 0, 0, []
    frame_index, t0, last_t = -1, None, None
    bar = tqdm(total=source.count, desc=f"decode {source.path.name}", unit="frame", disable=not progress)
    try:
        with tmp.open("w", newline="") as fh:
            out = csv.writer(fh)
            out.writerow(DECODE_COLUMNS)
            for stamp, image in source.frames():
                if stamp is None:
                    frame_index += 1
                    t = frame_index / rate
                else:
                    t0 = stamp if t0 is None else t0
                    t = stamp - t0
                    period = 1.0 / rate if rate else None
                    if last_t is not None and period is not None and t - last_t > 1.5 * period:
                        missing = int(round((t - last_t) / period)) - 1
                        gaps.append((frame_index + 1, t - last_t - period))
                        frame_index += missing
                    frame_index += 1
                    last_t = t
                est = decoder.process(image, frame_index, t)
                for row in rows(est, camera_name):
                    out.writerow(row)
                    n_rows += 1
                if video is not None:
                    frame_bgr = annotate(image, decoder.detect(image), decoder, est, decoder.camera)
                    if writer is None:
                        writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), rate or 30.0,
                                                 (image.shape[1], image.shape[0]))
                    writer.write(frame_bgr)
                n_frames += 1
                bar.update(1)
        if n_frames == 0:
            raise ValueError(f"{source.path}: no frames")
        tmp.replace(out_csv)
    finally:
        bar.close()
        if writer is not None:
            writer.release()
        tmp.unlink(missing_ok=True)
    return DecodeSummary(n_frames, n_rows, gaps)
