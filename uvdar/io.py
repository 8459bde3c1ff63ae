"""Offline decoding I/O: frame sources (video, image folder, ROS bag), CSV rows, annotated video."""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass
from itertools import islice
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from uvdar.camera import CameraModel
from uvdar.decode import TargetEstimates, UvdarDecoder
from uvdar.detect import Blobs
from uvdar.timing import frame_interval

DECODE_COLUMNS = ["frame", "t", "camera", "target", "x", "y", "z", "cov_xx", "cov_xy", "cov_xz", "cov_yy",
                  "cov_yz", "cov_zz", "n_markers", "code"]
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm"}
VIDEO_SUFFIXES = {".mp4", ".avi", ".mkv", ".mov", ".webm"}


PROBE_FRAMES = 120  # frames read at opening to infer a stamped input's frame interval


@dataclass(frozen=True)
class FrameSource:
    """An opened input: its frames with timestamps, and what is known of its timing."""

    path: Path
    kind: str  # video, images, rosbag
    fps: float | None  # the container's nominal frame rate; None where it has none
    count: int | None
    topic: str | None = None  # ROS bags: the image topic
    interval: float | None = None  # s, the frame interval inferred from the first stamps (None: unstamped)

    @property
    def stamped(self) -> bool:
        """Whether the frames carry timestamps (bag header or record stamps, container PTS)."""
        return self.interval is not None

    def frames(self, color: bool = False) -> Iterator[tuple[float | None, NDArray[np.uint8]]]:
        """(timestamp in s or None, 8-bit frame) in order: mono, or RGB ``(H,W,3)`` with ``color``."""
        if self.kind == "video":
            cap = cv2.VideoCapture(str(self.path))
            try:
                while True:
                    ok, img = cap.read()
                    if not ok:
                        break
                    stamp = cap.get(cv2.CAP_PROP_POS_MSEC) * 1e-3 if self.stamped else None
                    yield stamp, _convert(img, "bgr", color)
            finally:
                cap.release()
        elif self.kind == "images":
            depth = DepthScaler()
            for f in _images(self.path):
                img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
                if img is None:
                    raise ValueError(f"{f}: not a readable image")
                yield None, _convert(depth(img), "bgr", color)
        else:
            assert self.topic is not None
            yield from _bag_frames(self.path, self.topic, color)


def _convert(img: NDArray[np.uint8], order: str, color: bool) -> NDArray[np.uint8]:
    """A decoded frame (mono, or 3 or 4 channels in ``order`` bgr/rgb, alpha dropped) as mono or RGB."""
    if img.ndim == 3 and img.shape[2] == 4:
        img = np.ascontiguousarray(img[:, :, :3])
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB) if color else img
    if color:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if order == "bgr" else np.ascontiguousarray(img)
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if order == "bgr" else cv2.COLOR_RGB2GRAY)


def _images(folder: Path) -> list[Path]:
    return sorted(f for f in folder.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)


def _probe_interval(stamps: list[float]) -> float | None:
    """The frame interval of the first stamps, or None where they carry no timing."""
    try:
        return frame_interval(stamps)
    except ValueError:
        return None


def open_source(path: str | Path, topic: str | None = None) -> FrameSource:
    """Open a video file, an image folder or a ROS1/ROS2 bag; ValueError naming what is wrong.
    A stamped input's frame interval is inferred from its first ``PROBE_FRAMES`` stamps."""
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
        stamps = [stamp for stamp, _ in islice(_bag_frames(p, topic, decode=False), PROBE_FRAMES)]
        return FrameSource(p, "rosbag", None, None, topic, _probe_interval(stamps))
    if p.suffix.lower() in VIDEO_SUFFIXES or p.is_file():
        cap = cv2.VideoCapture(str(p))
        ok = cap.isOpened()
        fps = cap.get(cv2.CAP_PROP_FPS) if ok else 0.0
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if ok else 0
        stamps = []
        while ok and len(stamps) < PROBE_FRAMES and cap.grab():
            stamps.append(cap.get(cv2.CAP_PROP_POS_MSEC) * 1e-3)
        cap.release()
        if not stamps:
            raise ValueError(f"{p}: not a readable video (missing, truncated or corrupt)")
        return FrameSource(p, "video", fps if fps and fps > 0 else None, count or None,
                           interval=_probe_interval(stamps))
    raise ValueError(f"{p}: unknown input kind")


def _bag_frames(path: Path, topic: str, color: bool = False, decode: bool = True
                ) -> Iterator[tuple[float, NDArray[np.uint8] | None]]:
    """(stamp in s, frame) of a bag's image topic: the message header's stamp where it has one,
    else the bag's record time; ``decode`` False yields the stamps alone (frame None)."""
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
        depth = DepthScaler()
        for conn, stamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            empty = False
            header = getattr(msg, "header", None)
            ns = int(header.stamp.sec) * 10**9 + int(header.stamp.nanosec) if header is not None else 0
            yield (ns if ns > 0 else stamp) * 1e-9, (_image_message(msg, color, depth) if decode else None)
        if empty:
            raise ValueError(f"{path}: topic '{topic}' holds no messages")
    finally:
        reader.close()


MONO8 = ("mono8", "8UC1")
MONO16 = ("mono16", "16UC1")
COLOR8 = {"bgr8": ("bgr", 3), "rgb8": ("rgb", 3), "8UC3": ("bgr", 3), "bgra8": ("bgr", 4),
          "rgba8": ("rgb", 4), "8UC4": ("bgr", 4)}
# ROS Bayer names to OpenCV's demosaicing to BGR, as cv_bridge pairs them (OpenCV names the
# pattern by the second row's first two pixels)
BAYER8 = {"bayer_rggb8": cv2.COLOR_BayerBG2BGR, "bayer_bggr8": cv2.COLOR_BayerRG2BGR,
          "bayer_gbrg8": cv2.COLOR_BayerGR2BGR, "bayer_grbg8": cv2.COLOR_BayerGB2BGR}
ENCODINGS = (*MONO8, *MONO16, *COLOR8, *BAYER8)


class DepthScaler:
    """16-bit frames to 8 bits by the recording's bit depth: the least of the sensors' depths
    (8, 10, 12, 14, 16 bits) that holds the highest value seen so far, shifted down to 8 (a
    12-bit camera's 4095 becomes 255; a full-range 16-bit frame is divided by 256, as cv_bridge
    does). The depth only grows, so a recording keeps one scale once a bright LED has shown.
    8-bit frames pass unchanged."""

    DEPTHS = (8, 10, 12, 14, 16)

    def __init__(self) -> None:
        self.bits = 8

    def __call__(self, img: NDArray) -> NDArray[np.uint8]:
        if img.dtype == np.uint8:
            return img
        if img.dtype != np.uint16:
            raise ValueError(f"frames of dtype {img.dtype} are not read (8 or 16-bit unsigned)")
        need = int(img.max()).bit_length()
        self.bits = max(self.bits, next(d for d in self.DEPTHS if d >= need))
        return (img >> (self.bits - 8)).astype(np.uint8)


def _image_message(msg, color: bool = False, depth: DepthScaler | None = None) -> NDArray[np.uint8]:
    """The 8-bit frame of a ``sensor_msgs/Image`` or ``CompressedImage``: mono as it is, 16-bit
    mono by the recording's bit depth (``DepthScaler``), colour and Bayer to grey (or to RGB with
    ``color``); any other encoding is refused, naming those it could read."""
    depth = depth or DepthScaler()
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if not hasattr(msg, "encoding"):  # CompressedImage: JPEG or PNG, 8 or 16 bit
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError(f"corrupt or unsupported compressed image ('{getattr(msg, 'format', '?')}')")
        return _convert(depth(img), "bgr", color)
    h, w, step, enc = int(msg.height), int(msg.width), int(msg.step), str(msg.encoding)
    if enc not in ENCODINGS:
        raise ValueError(f"unsupported image encoding '{enc}' (reads {', '.join(ENCODINGS)})")
    if len(data) < h * step:
        raise ValueError(f"image message of {len(data)} bytes is short of {h} rows of {step}")
    rows = data[: h * step].reshape(h, step)
    if enc in MONO8:
        return _convert(np.ascontiguousarray(rows[:, :w]), "bgr", color)
    if enc in MONO16:
        big = bool(getattr(msg, "is_bigendian", 0))
        wide = np.ascontiguousarray(rows[:, : 2 * w]).view(">u2" if big else "<u2").astype(np.uint16)
        return _convert(depth(wide), "bgr", color)
    if enc in BAYER8:
        return _convert(cv2.cvtColor(np.ascontiguousarray(rows[:, :w]), BAYER8[enc]), "bgr", color)
    order, channels = COLOR8[enc]
    img = np.ascontiguousarray(rows[:, : channels * w].reshape(h, w, channels)[:, :, :3])
    return _convert(img, order, color)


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

    frames: int  # frames read
    rows: int  # CSV rows written
    interval: float  # s, the nominal frame interval the frames were placed by
    gaps: list[tuple[int, int]]  # (frame index as read, camera frames missing before it)
    repeated: int  # frames at the time of the frame before them (duplicates), read as nothing new
    saturated: int  # frames without headroom above their background
    cluttered: int  # frames with too many bright pixels to read markers in

    @property
    def dropped(self) -> int:
        """Camera frames missing from the input."""
        return sum(n for _, n in self.gaps)


def nominal_rate(source: FrameSource, fps: float | None) -> float:
    """The frame rate (Hz) to place ``source``'s frames by: ``fps`` where given, else the one
    inferred from the input's stamps, else its container's; ValueError when it has none."""
    if fps is not None:
        if not fps > 0:
            raise ValueError(f"--fps must be positive, got {fps}")
        return float(fps)
    if source.interval is not None:
        return 1.0 / source.interval
    if source.fps is not None:
        return float(source.fps)
    raise ValueError(f"{source.path}: the input has no timing: give --fps")


def decode_file(source: FrameSource, decoder: UvdarDecoder, out_csv: Path, camera_name: str = "camera",
                video: Path | None = None, progress: bool = True) -> DecodeSummary:
    """Decode every frame of ``source`` into ``out_csv`` (written under a partial name, renamed
    when complete). Frames are placed by their stamps (from the first frame's) where the input
    has them, else at ``frame / decoder.fps``; the decoder sees lost frames as gaps in the codes
    and repeated stamps as repeats. ``frame`` in the CSV is the frame's index as read."""
    tmp = out_csv.with_name(out_csv.name + ".partial")
    writer = None
    n_rows, n_frames, gaps = 0, 0, []
    t0 = None
    clock = decoder.clock
    bar = tqdm(total=source.count, desc=f"decode {source.path.name}", unit="frame", disable=not progress)
    try:
        with tmp.open("w", newline="") as fh:
            out = csv.writer(fh)
            out.writerow(DECODE_COLUMNS)
            for index, (stamp, image) in enumerate(source.frames()):
                if stamp is None:
                    t = index / decoder.fps
                else:
                    t0 = stamp if t0 is None else t0
                    t = stamp - t0
                dropped = clock.dropped
                est = decoder.process(image, index, t)
                if clock.dropped > dropped:
                    gaps.append((index, clock.dropped - dropped))
                for row in rows(est, camera_name):
                    out.writerow(row)
                    n_rows += 1
                if video is not None:
                    frame_bgr = annotate(image, decoder.blobs, decoder, est, decoder.camera)
                    if writer is None:
                        writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), decoder.fps,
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
    return DecodeSummary(n_frames, n_rows, clock.interval, gaps, clock.repeated, decoder.saturated_frames,
                         decoder.cluttered_frames)
