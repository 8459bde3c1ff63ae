"""Predator detection by the CNN in the closed loop (``predator.sensing: cnn``).

Each MAV that sees the predator carries six RGB cameras (the detector's 752x480,
70 x 48 degree pinhole) looking out horizontally every 60 degrees, so that together
they cover the horizon. At every control step, the cameras whose frame the
predator's bounding sphere reaches are rendered (``synth_data.predator``: the
predator's procedural mesh posed along its velocity, a random outdoor background,
the sensor model), the bundled detector runs on each, and the best detection above
the threshold is localised by its bounding sphere (3.6)-(3.8) and turned into a
relative position in the world-aligned body frame (the MAVs fly level at yaw 0 in
this simulation, as in the UVDAR sensor model).

Each camera keeps its scene for the run (``windowed``, the default): a random outdoor
background of its own and its own optics, exposure and noise level, drawn once, as a
real camera's settings and view change little over a flight. A frame then costs the
drone's window: the drone is rendered and composited there, the optics (blur, gain,
gamma) run on that window alone and are pasted into the camera's background through
the same optics, drawn once (the same pixels as the optics over the whole frame), and
the sensor noise is read from a bank of the camera's noise at a random offset. With
``windowed`` False every frame draws a new background and new settings and runs the
sensor over the whole frame (the dataset's frames, ``synth_data.predator``).

Limitations, stated rather than hidden: cameras that do not see the predator are
not rendered (a false detection on an empty frame is therefore never fed to the
controller; ``bench_detector`` measures how often that happens); the background is
not the simulated world's (the world's trees and houses still block the line of
sight); no motion blur. ``timing`` says where the time goes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.swarm import Padded
from detector.infer import Detector
from synth_data import occlusion
from synth_data.drones import random_drone
from synth_data.predator import CV_FROM_FLU, FrameOptions, PredatorFrameRenderer, SensorSettings, flu_rotation
from uvdar.camera import CameraRig, MountedCamera, default_rgb_camera

Vec = NDArray[np.float64]
CAMERA_YAWS = np.deg2rad(np.arange(0, 360, 60))  # six cameras, 60 degrees apart


def rgb_rig() -> CameraRig:
    """Six RGB cameras looking out horizontally every 60 degrees from the body centre."""
    cam = default_rgb_camera()
    # R_body_cam: the camera axes in body coordinates; a forward camera's are CV_FROM_FLU^T.
    return CameraRig(tuple(
        MountedCamera(f"rgb-{np.degrees(y):.0f}", cam, flu_rotation(y, 0.0, 0.0) @ CV_FROM_FLU.T, np.zeros(3))
        for y in CAMERA_YAWS))


@dataclass(frozen=True, eq=False)
class CameraView:
    """What one RGB camera shows for the run, but the predator: its background, its sensor
    settings, the background through them, and a bank of its sensor noise (the sun that
    lights the predator is the camera's too: ``CnnPredatorSensing._frame``)."""

    raw: NDArray[np.float32]  # (h,w,3) the background, 0-255, before the sensor
    settings: SensorSettings
    clean: NDArray[np.uint8]  # (h,w,3) settings.optics(raw)
    noise: NDArray[np.int16]  # (2 h w 3,) the sensor noise, rounded; a frame reads a window of it

    @staticmethod
    def draw(renderer: PredatorFrameRenderer, rng: np.random.Generator) -> CameraView:
        raw, _ = renderer.background_frame(rng)
        settings = SensorSettings.draw(rng, p_motion_blur=0.0)
        sigma = rng.uniform(0.5, 6.0)
        noise = np.round(rng.standard_normal(2 * raw.size, dtype=np.float32) * sigma).astype(np.int16)
        return CameraView(raw, settings, settings.optics(raw), noise)

    def optics_with(self, img: NDArray[np.float32], box: tuple[float, float, float, float] | None
                    ) -> NDArray[np.uint8]:
        """``settings.optics(img)`` for a frame ``img`` that differs from ``raw`` only inside
        ``box`` (x1, y1, x2, y2 px; None: nowhere), from the optics of a window round it."""
        out = self.clean.copy()
        if box is None:
            return out
        h, w = out.shape[:2]
        r = self.settings.reach
        x0, y0 = max(int(np.floor(box[0])) - r, 0), max(int(np.floor(box[1])) - r, 0)
        x1, y1 = min(int(np.ceil(box[2])) + r, w), min(int(np.ceil(box[3])) + r, h)
        if x1 <= x0 or y1 <= y0:
            return out
        # The window's pixels read the image within r of them: the optics run on a margin of r.
        a0, b0, a1, b1 = max(x0 - r, 0), max(y0 - r, 0), min(x1 + r, w), min(y1 + r, h)
        done = self.settings.optics(np.ascontiguousarray(img[b0:b1, a0:a1]))
        out[y0:y1, x0:x1] = done[y0 - b0:y1 - b0, x0 - a0:x1 - a0]
        return out

    def add_noise(self, clean: NDArray[np.uint8], rng: np.random.Generator) -> NDArray[np.uint8]:
        """``clean`` plus a window of the camera's noise at a random offset, saturated."""
        size = clean.size
        off = int(rng.integers(0, len(self.noise) - size + 1))
        frame = clean.astype(np.int16)
        frame += self.noise[off:off + size].reshape(clean.shape)
        return np.clip(frame, 0, 255).astype(np.uint8)


class CnnPredatorSensing:
    """Renders and runs the detector for the MAVs that see the predator."""

    # Each camera keeps its background and sensor settings, and a frame runs the sensor on the
    # drone's window (CameraView); False: a new background and settings per frame, the sensor
    # over the whole frame.
    windowed = True

    def __init__(self, seed: int, threshold: float | None = None) -> None:
        self.camera = default_rgb_camera()
        self.rig = rgb_rig()
        self.drone = random_drone(np.random.default_rng([seed, 77]), "hexa")
        # The predator's apparent radius (half its mean silhouette width; its bounding sphere
        # would over-estimate the range, see detector.evaluate).
        self.radius = self.drone.apparent_radius
        self.detector = Detector(camera=self.camera, radius=self.radius, threshold=threshold)
        # The detector's graph is traced for the frame's shape on its first frame: at set-up.
        self.detector.detect(np.zeros((self.camera.height, self.camera.width, 3), np.uint8))
        self.renderer = PredatorFrameRenderer(self.camera, FrameOptions())
        self.seed = seed
        self.frame = 0
        self.views: dict[tuple[int, int], CameraView] = {}
        self.timing = {"frames": 0, "render_s": 0.0, "detect_s": 0.0, "detections": 0}

    def view(self, mav: int, camera: int) -> CameraView:
        """Camera ``camera`` of MAV ``mav``'s scene (drawn on its first frame)."""
        key = (mav, camera)
        if key not in self.views:
            rng = np.random.default_rng([self.seed, 92, mav, camera])
            self.views[key] = CameraView.draw(self.renderer, rng)
        return self.views[key]

    def _frame(self, rel_cam: Vec, R_cam_pred: Vec, mav: int, camera: int) -> NDArray[np.uint8]:
        """One frame of camera ``camera`` of MAV ``mav`` with the predator at ``rel_cam``
        (camera frame)."""
        rng = np.random.default_rng([self.seed, 91, self.frame])
        self.frame += 1
        if not self.windowed:
            frame, _ = self.renderer.background_frame(rng)
            self.renderer.draw_drone(frame, self.drone, R_cam_pred, rel_cam, rng)
            return self.renderer.finish(frame, rng)
        view = self.view(mav, camera)
        img = view.raw.copy()
        light = np.random.default_rng([self.seed, 93, mav, camera])  # the same sun in every frame
        label = self.renderer.draw_drone(img, self.drone, R_cam_pred, rel_cam, light)
        return view.add_noise(view.optics_with(img, label.box if label is not None else None), rng)

    def perceive(
        self, own: Vec, seers: NDArray[np.bool_], predator_p: Vec, predator_v: Vec, obstacles
    ) -> Padded:
        """Relative predator positions ``(N,1,3)`` for the MAVs at ``own`` ``(N,3)``."""
        n = len(own)
        out = np.zeros((n, 1, 3))
        mask = np.zeros((n, 1), dtype=bool)
        speed = np.linalg.norm(predator_v[:2])
        heading = float(np.arctan2(predator_v[1], predator_v[0])) if speed > 0.1 else 0.0
        R_world_pred = flu_rotation(heading, 0.0, 0.0)
        idx = np.nonzero(seers)[0]
        if len(idx):
            ends = np.repeat(predator_p[None], len(idx), 0)
            idx = idx[~occlusion.blocked_by_world(own[idx], ends, obstacles)]
        for i in idx:
            rel_body = predator_p - own[i]
            best = None
            for k, mounted in enumerate(self.rig):
                rel_cam = mounted.body_to_camera(rel_body)[0]
                if rel_cam[2] <= self.radius:
                    continue
                uv = self.camera.project(rel_cam[None], clip=False)[0]
                r_px = self.camera.K[0, 0] * self.radius / rel_cam[2]
                if not (
                    -r_px < uv[0] < self.camera.width + r_px and -r_px < uv[1] < self.camera.height + r_px
                ):
                    continue
                t0 = time.perf_counter()
                img = self._frame(rel_cam, mounted.R_body_cam.T @ R_world_pred, int(i), k)
                t1 = time.perf_counter()
                (d,) = self.detector.detect(img)  # boxes localised by (3.6)-(3.8)
                self.timing["render_s"] += t1 - t0
                self.timing["detect_s"] += time.perf_counter() - t1
                self.timing["frames"] += 1
                if len(d) and (best is None or d.scores[0] > best[0]):
                    best = (d.scores[0], mounted.camera_to_body(d.positions[:1])[0])
            if best is not None:
                out[i, 0], mask[i, 0] = best[1], True
                self.timing["detections"] += 1
        return Padded(out, mask)
