"""RGB frames of a predator drone for the CNN detector, with exact labels.

Each frame: a procedural background (``synth_data.backgrounds``) and, in most frames,
one procedural multirotor (``synth_data.drones``) rendered by pyrender (headless EGL)
at a random pose 2-40 m in front of the camera, under a random sun and sky light.
The drone is rendered only in a window around its bounding sphere, supersampled
(2x, 4x for small ones) and area-averaged, so that its coverage is anti-aliased
and its box is exact to a fraction of a pixel; it is composited over the
background, then the whole frame gets optics blur, optional motion blur, a
brightness and colour change and sensor noise.

Labels per drone: the box (COCO convention: continuous pixel coordinates, pixel
(row i, column j) covering [j, j+1] x [i, i+1]), the bounding-sphere centre in the
camera frame (OpenCV axes, m) and radius (m), the distance, the drone and
background families and whether the box touches the image border (``truncated``).

A frame depends only on ``(seed, index)``, so datasets split by seed and can be
generated in parallel chunks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from numpy.typing import NDArray
from tqdm import tqdm

from synth_data.backgrounds import (
    BACKGROUNDS,
    HELD_OUT_BACKGROUNDS,
    TRAIN_BACKGROUNDS,
    UNSEEN_BACKGROUNDS,
    background,
)
from synth_data.drones import (
    FAMILIES,
    HELD_OUT_FAMILIES,
    TRAIN_FAMILIES,
    UNSEEN_FAMILIES,
    DroneModel,
    random_drone,
)
from synth_data.pyrender_renderer import _import_pyrender, _offscreen
from uvdar.camera import PinholeCamera, default_rgb_camera

Vec = NDArray[np.float64]
_GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenCV camera axes -> OpenGL camera axes
# World-like axes (x forward, y left, z up) expressed in the OpenCV camera frame.
CV_FROM_FLU = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
_WINDOWS = (64, 128, 256, 512, 1024)


@dataclass(frozen=True)
class DroneLabel:
    """The truth of one drone in a frame."""

    box: tuple[float, float, float, float]  # x1, y1, x2, y2 (px, COCO continuous coordinates)
    centre: tuple[float, float, float]  # bounding-sphere centre, camera frame (m)
    radius: float  # bounding-sphere radius (m)
    distance: float  # |centre| (m)
    apparent_radius: float  # half the drone's mean silhouette width (m), see drones.apparent_radius
    family: str
    truncated: bool
    rotation: tuple[float, ...] = ()  # camera-from-body rotation, row-major 3x3 (not in labels.csv)


@dataclass(frozen=True)
class RgbFrame:
    """One frame: the ``(H,W,3)`` RGB image and its drones."""

    image: NDArray[np.uint8]
    drones: tuple[DroneLabel, ...]
    background: str


@dataclass(frozen=True)
class FrameOptions:
    """What a dataset's frames are drawn from."""

    drone_families: tuple[str, ...] = TRAIN_FAMILIES
    backgrounds: tuple[str, ...] = TRAIN_BACKGROUNDS
    distance: tuple[float, float] = (2.0, 40.0)  # bounding-sphere centre (m)
    p_empty: float = 0.1  # share of frames with no drone
    p_motion_blur: float = 0.25

    def __post_init__(self) -> None:
        for f in self.drone_families:
            if f not in FAMILIES:
                raise ValueError(f"unknown drone family '{f}' (one of {', '.join(FAMILIES)})")
        for b in self.backgrounds:
            if b not in BACKGROUNDS:
                raise ValueError(f"unknown background family '{b}' (one of {', '.join(BACKGROUNDS)})")
        lo, hi = self.distance
        if not 0 < lo <= hi:
            raise ValueError(f"distance range must satisfy 0 < min <= max, got {self.distance}")
        if not 0 <= self.p_empty <= 1:
            raise ValueError(f"p_empty must lie in [0, 1], got {self.p_empty}")


def flu_rotation(yaw: float, pitch: float, roll: float) -> Vec:
    """Rotation of a body (x forward, y left, z up) by yaw, pitch and roll (rad): Rz Ry Rx."""
    cy, sy, cp, sp, cr, sr = (
        np.cos(yaw),
        np.sin(yaw),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(roll),
        np.sin(roll),
    )
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


class PredatorFrameRenderer:
    """Draws labelled RGB frames for one pinhole camera (default: ``default_rgb_camera()``)."""

    def __init__(self, camera: PinholeCamera | None = None, options: FrameOptions | None = None) -> None:
        self.camera = camera or default_rgb_camera()
        if not isinstance(self.camera, PinholeCamera) or np.any(self.camera.D != 0):
            raise ValueError("predator frames are rendered through an undistorted pinhole camera")
        self.options = options or FrameOptions()
        self._pyrender, _ = _import_pyrender()

    def render(self, seed: int, index: int) -> RgbFrame:
        """Frame ``index`` of the dataset with ``seed`` (the same pair gives the same frame)."""
        rng = np.random.default_rng([seed, index])
        o = self.options
        img, family = self.background_frame(rng)
        labels = []
        if rng.random() >= o.p_empty:
            drone = random_drone(rng, families=o.drone_families)
            label = self._place_drone(img, drone, rng)
            if label is not None:
                labels.append(label)
        return RgbFrame(image=self.finish(img, rng), drones=tuple(labels), background=family)

    def background_frame(self, rng: np.random.Generator) -> tuple[NDArray[np.float32], str]:
        """A float background of one of the options' families, and the family."""
        family = str(self.options.backgrounds[rng.integers(len(self.options.backgrounds))])
        return background(rng, self.camera.width, self.camera.height, family).astype(np.float32), family

    # --- drone ------------------------------------------------------------------------

    def _place_drone(
        self, img: NDArray[np.float32], drone: DroneModel, rng: np.random.Generator
    ) -> DroneLabel | None:
        cam = self.camera
        lo, hi = self.options.distance
        dist = float(rng.uniform(lo, hi))
        # The sphere centre images uniformly over the frame (a margin of its own size).
        fx = cam.K[0, 0]
        r_px = fx * drone.radius / dist
        margin = min(r_px, 0.4 * cam.height)
        u = rng.uniform(margin, cam.width - margin)
        v = rng.uniform(margin, cam.height - margin)
        ray = cam.unproject(np.array([[u, v]]))[0]
        centre = dist * ray
        R = CV_FROM_FLU @ flu_rotation(rng.uniform(-np.pi, np.pi), rng.normal(0, 0.25), rng.normal(0, 0.25))
        return self.draw_drone(img, drone, R, centre, rng)

    def draw_drone(
        self, img: NDArray[np.float32], drone: DroneModel, R: Vec, centre: Vec, rng: np.random.Generator
    ) -> DroneLabel | None:
        """Render ``drone`` with camera-from-body rotation ``R`` and its origin at ``centre``
        (camera frame, m) into the float ``img`` (in place, lit by a sun drawn from ``rng``);
        its label, or None where it falls outside the frame."""
        cam = self.camera
        dist = float(np.linalg.norm(centre))
        u, v = cam.project(np.asarray(centre, float)[None], clip=False)[0]
        coverage, colour, mask, (x0, y0), s = self._render_window(drone, R, centre, (u, v), rng)
        # Composite the premultiplied window (colour already carries its coverage).
        h, w = coverage.shape
        ix0, iy0 = max(x0, 0), max(y0, 0)
        ix1, iy1 = min(x0 + w, cam.width), min(y0 + h, cam.height)
        if ix1 <= ix0 or iy1 <= iy0:
            return None
        a = coverage[iy0 - y0 : iy1 - y0, ix0 - x0 : ix1 - x0, None]
        c = colour[iy0 - y0 : iy1 - y0, ix0 - x0 : ix1 - x0]
        img[iy0:iy1, ix0:ix1] = c + img[iy0:iy1, ix0:ix1] * (1 - a)
        rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
        if len(rows) == 0:
            return None
        # The silhouette's extent in the supersampled mask, in final-image pixels.
        x1, y1 = x0 + cols[0] / s, y0 + rows[0] / s
        x2, y2 = x0 + (cols[-1] + 1) / s, y0 + (rows[-1] + 1) / s
        truncated = x1 <= 0 or y1 <= 0 or x2 >= cam.width or y2 >= cam.height
        box = (max(x1, 0.0), max(y1, 0.0), min(x2, float(cam.width)), min(y2, float(cam.height)))
        if box[2] - box[0] < 1 or box[3] - box[1] < 1:
            return None
        return DroneLabel(
            box=box,
            centre=tuple(float(c) for c in centre),
            radius=drone.radius,
            distance=dist,
            apparent_radius=drone.apparent_radius,
            family=drone.family,
            truncated=bool(truncated),
            rotation=tuple(float(x) for x in R.ravel()),
        )

    def _render_window(
        self, drone: DroneModel, R: Vec, centre: Vec, uv: tuple[float, float], rng: np.random.Generator
    ):
        """Render the drone supersampled in a window around its image; returns the coverage
        ``(h,w)`` in [0,1], the premultiplied colour ``(h,w,3)`` (0-255), the supersampled
        silhouette mask, the window's top-left pixel and the supersampling factor."""
        pr = self._pyrender
        cam = self.camera
        fx, fy, cx, cy = cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2]
        d = float(np.linalg.norm(centre))
        r_px = fx * drone.radius / np.sqrt(max(d**2 - drone.radius**2, 1e-6))
        # Off-axis, the image of the sphere stretches by up to 1/cos^2 of the ray's angle.
        stretch = 1.0 / max(centre[2] / d, 0.3) ** 2
        half = int(np.ceil(1.2 * r_px * stretch + 4))
        s = 4 if half <= 16 else 2
        size = next((w for w in _WINDOWS if w >= 2 * half * s), _WINDOWS[-1])
        half = size // (2 * s)
        x0, y0 = int(round(uv[0])) - half, int(round(uv[1])) - half
        # Supersampled window intrinsics. pyrender's principal point is in continuous
        # coordinates (pixel j spans [j, j+1]), OpenCV's at pixel centres: a camera point
        # images at continuous x = u + 0.5, i.e. at (u + 0.5 - x0) s in the window.
        camera = pr.IntrinsicsCamera(
            fx=fx * s, fy=fy * s, cx=(cx + 0.5 - x0) * s, cy=(cy + 0.5 - y0) * s, znear=0.05, zfar=200.0
        )
        light_rgb = np.array([1.0, 0.97, 0.9]) * rng.uniform(0.8, 1.2, 3).clip(0.85, 1.15)
        scene = pr.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=np.full(3, rng.uniform(0.25, 0.6)))
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = R, centre
        scene.add(pr.Mesh.from_trimesh(drone.trimesh(), smooth=False), pose=_GL_FROM_CV @ pose)
        sun = np.eye(4)
        sun[:3, :3] = flu_rotation(rng.uniform(-np.pi, np.pi), rng.uniform(-1.2, 0.3), 0.0)
        scene.add(pr.DirectionalLight(color=light_rgb, intensity=rng.uniform(2.0, 6.0)), pose=sun)
        scene.add(camera, pose=np.eye(4))
        renderer = _offscreen(pr, size, size)
        rgb, depth = renderer.render(scene)
        covered = (depth > 0).astype(np.float32)
        cov = cv2.resize(covered, (size // s, size // s), interpolation=cv2.INTER_AREA)
        col = cv2.resize(
            rgb.astype(np.float32) * covered[..., None], (size // s, size // s), interpolation=cv2.INTER_AREA
        )
        return cov, col, depth > 0, (x0, y0), s

    # --- sensor -----------------------------------------------------------------------

    def finish(self, img: NDArray[np.float32], rng: np.random.Generator) -> NDArray[np.uint8]:
        """The sensor: optics blur, optional motion blur, exposure, white balance, gamma, noise."""
        settings = SensorSettings.draw(rng, self.options.p_motion_blur)
        out = settings.optics(img)
        noise = rng.standard_normal(out.shape, dtype=np.float32) * rng.uniform(0.5, 6.0)
        return np.clip(out + noise + 0.5, 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class SensorSettings:
    """An RGB camera's optics and exposure for a frame (``PredatorFrameRenderer.finish``)."""

    blur: float  # px, sigma of the optics' Gaussian blur
    motion: tuple[int, float] | None  # motion blur: length (px) and angle (degrees), or none
    gain: tuple[float, float, float]  # exposure times white balance, per channel
    gamma: float

    @staticmethod
    def draw(rng: np.random.Generator, p_motion_blur: float) -> SensorSettings:
        blur = float(rng.uniform(0.4, 0.9))
        moving = rng.random() < p_motion_blur
        motion = (int(rng.integers(3, 10)), float(rng.uniform(0, 180))) if moving else None
        gain = rng.uniform(0.6, 1.3) * rng.uniform(0.9, 1.1, 3)
        return SensorSettings(blur, motion, tuple(float(g) for g in gain), float(rng.uniform(0.8, 1.25)))

    @property
    def reach(self) -> int:
        """px, how far a pixel's change spreads through ``optics``."""
        return int(np.ceil(4 * self.blur)) + 1 + (self.motion[0] if self.motion else 0)

    def optics(self, img: NDArray[np.float32]) -> NDArray[np.uint8]:
        """The float frame ``img`` (0-255, any size) through blur, gain and gamma, before noise."""
        img = cv2.GaussianBlur(img, (0, 0), self.blur)
        if self.motion is not None:
            img = motion_blur(img, *self.motion)
        img = cv2.multiply(img, self.gain + (0.0,))
        lut = 255.0 * (np.arange(256) / 255.0) ** self.gamma
        return cv2.LUT(np.clip(img + 0.5, 0, 255).astype(np.uint8), lut.round().astype(np.uint8))


def motion_blur(img: NDArray[np.float32], length: int, angle: float) -> NDArray[np.float32]:
    """``img`` smeared along a line of ``length`` px at ``angle`` degrees (a camera moving during
    the exposure)."""
    k = np.zeros((length, length), np.float32)
    k[length // 2] = 1.0 / length
    rot = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), angle, 1.0)
    k = cv2.warpAffine(k, rot, (length, length))
    return cv2.filter2D(img, -1, k / max(k.sum(), 1e-6))


# --- datasets -------------------------------------------------------------------------

SPLITS = {  # split -> (default seed, what its frames are drawn from)
    "train": (1, FrameOptions()),
    "test": (2, FrameOptions()),
    "heldout": (3, FrameOptions(drone_families=HELD_OUT_FAMILIES, backgrounds=HELD_OUT_BACKGROUNDS)),
    # The generalisation test: its own drones (ducted), backgrounds (coast, mountains) and a
    # quarter of empty frames (false detections per empty frame); nothing of it in training.
    "unseen": (4, FrameOptions(drone_families=UNSEEN_FAMILIES,
                               backgrounds=UNSEEN_BACKGROUNDS + HELD_OUT_BACKGROUNDS, p_empty=0.25)),
}
LABEL_COLUMNS = [
    "image",
    "frame",
    "background",
    "x1",
    "y1",
    "x2",
    "y2",
    "cx",
    "cy",
    "cz",
    "radius",
    "distance",
    "apparent_radius",
    "family",
    "truncated",
]


def render_chunk(
    out_dir: str | Path,
    seed: int,
    start: int,
    stop: int,
    options: FrameOptions,
    camera: PinholeCamera | None = None,
    quality: int = 92,
    progress: bool = False,
) -> list[dict]:
    """Render frames ``start``..``stop-1`` of a dataset into ``out_dir/images`` (JPEG) and
    return their label rows (one per drone; a frame without a drone has a row with empty
    box). Frames depend on ``(seed, index)`` only, so chunks can run in parallel."""
    images = Path(out_dir) / "images"
    images.mkdir(parents=True, exist_ok=True)
    renderer = PredatorFrameRenderer(camera, options)
    rows = []
    for i in tqdm(range(start, stop), desc="frames", unit="frame", disable=not progress, mininterval=0.5):
        frame = renderer.render(seed, i)
        name = f"{i:06d}.jpg"
        ok, buf = cv2.imencode(
            ".jpg", cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
        )
        if not ok:
            raise OSError(f"{images / name}: JPEG encoding failed")
        (images / name).write_bytes(buf.tobytes())
        base = {"image": f"images/{name}", "frame": i, "background": frame.background}
        if not frame.drones:
            rows.append(base | {k: None for k in LABEL_COLUMNS[3:]})
        for d in frame.drones:
            rows.append(
                base
                | dict(zip(("x1", "y1", "x2", "y2"), d.box))
                | dict(zip(("cx", "cy", "cz"), d.centre))
                | {
                    "radius": d.radius,
                    "distance": d.distance,
                    "apparent_radius": d.apparent_radius,
                    "family": d.family,
                    "truncated": d.truncated,
                }
            )
    return rows


def coco_dict(labels: pd.DataFrame, camera: PinholeCamera) -> dict:
    """COCO detection ground truth (one category, ``drone``) of a label table."""
    frames = labels.drop_duplicates("frame").sort_values("frame")
    images = [
        {"id": int(f), "file_name": str(n), "width": camera.width, "height": camera.height}
        for f, n in zip(frames["frame"], frames["image"])
    ]
    boxes = labels.dropna(subset=["x1"])
    anns = [
        {
            "id": k + 1,
            "image_id": int(r.frame),
            "category_id": 1,
            "iscrowd": 0,
            "bbox": [r.x1, r.y1, r.x2 - r.x1, r.y2 - r.y1],
            "area": (r.x2 - r.x1) * (r.y2 - r.y1),
        }
        for k, r in enumerate(boxes.itertuples())
    ]
    return {"images": images, "annotations": anns, "categories": [{"id": 1, "name": "drone"}]}


def write_predator_dataset(
    out_dir: str | Path,
    count: int,
    split: str = "train",
    seed: int | None = None,
    camera: PinholeCamera | None = None,
    progress: bool = True,
    chunks: list[list[dict]] | None = None,
) -> Path:
    """Write ``count`` frames of ``split`` (train, test, heldout or unseen) into ``out_dir``:
    ``images/*.jpg``, ``labels.csv`` (columns ``LABEL_COLUMNS``), ``coco.json`` and
    ``meta.json``; ``labels.csv`` and ``coco.json`` are written last, under partial names
    renamed when complete. ``chunks``: label rows already rendered by ``render_chunk``
    (e.g. in parallel), in order, instead of rendering here."""
    if split not in SPLITS:
        raise ValueError(f"unknown split '{split}' (one of {', '.join(SPLITS)})")
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    default_seed, options = SPLITS[split]
    seed = default_seed if seed is None else seed
    camera = camera or default_rgb_camera()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if chunks is None:
        chunks = [render_chunk(out, seed, 0, count, options, camera, progress=progress)]
    labels = pd.DataFrame([r for rows in chunks for r in rows], columns=LABEL_COLUMNS)
    meta = {
        "split": split,
        "seed": seed,
        "count": count,
        "camera": camera.name,
        "drone_families": list(options.drone_families),
        "backgrounds": list(options.backgrounds),
        "distance": list(options.distance),
        "p_empty": options.p_empty,
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    for name, write in (
        ("labels.csv", lambda p: labels.to_csv(p, index=False)),
        ("coco.json", lambda p: p.write_text(json.dumps(coco_dict(labels, camera)))),
    ):
        tmp = out / (name + ".partial")
        write(tmp)
        tmp.replace(out / name)
    return out
