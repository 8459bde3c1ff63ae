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

Limitations, stated rather than hidden: cameras that do not see the predator are
not rendered (a false detection on an empty frame is therefore never fed to the
controller; ``bench_detector`` measures how often that happens); the background is
not the simulated world's (the world's trees and houses still block the line of
sight). ``timing`` says where the time goes.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from controller.swarm import Padded
from detector.infer import Detector
from synth_data import occlusion
from synth_data.drones import random_drone
from synth_data.predator import CV_FROM_FLU, FrameOptions, PredatorFrameRenderer, flu_rotation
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


class CnnPredatorSensing:
    """Renders and runs the detector for the MAVs that see the predator."""

    def __init__(self, seed: int, threshold: float | None = None) -> None:
        self.camera = default_rgb_camera()
        self.rig = rgb_rig()
        self.drone = random_drone(np.random.default_rng([seed, 77]), "hexa")
        # The predator's apparent radius (half its mean silhouette width; its bounding sphere
        # would over-estimate the range, see detector.evaluate).
        self.radius = self.drone.apparent_radius
        self.detector = Detector(camera=self.camera, radius=self.radius, threshold=threshold)
        self.renderer = PredatorFrameRenderer(self.camera, FrameOptions())
        self.seed = seed
        self.frame = 0
        self.timing = {"frames": 0, "render_s": 0.0, "detect_s": 0.0, "detections": 0}

    def _frame(self, rel_cam: Vec, R_cam_pred: Vec) -> NDArray[np.uint8]:
        """One camera frame with the predator at ``rel_cam`` (camera frame)."""
        rng = np.random.default_rng([self.seed, 91, self.frame])
        self.frame += 1
        frame, _ = self.renderer.background_frame(rng)
        self.renderer.draw_drone(frame, self.drone, R_cam_pred, rel_cam, rng)
        return self.renderer.finish(frame, rng)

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
            for mounted in self.rig:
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
                img = self._frame(rel_cam, mounted.R_body_cam.T @ R_world_pred)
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
