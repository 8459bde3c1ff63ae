"""Frames in the style of the standard UVDAR simulation (uvdar_core's Gazebo plugin).

Each visible, lit LED is a filled disc of radius sqrt(I / pi) px on a flat grey
background, with I = round(max(0, cos a) * (1.3398 + 31.4704 / (d + 0.0154)^2)), d the
distance (m) and a the angle between the LED's axis and the camera (uvdar_core README):
far LEDs become single pixels. Geometry, blinking and occlusion are the analytic
renderer's; there is no noise, blur or background structure.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike

from synth_data.analytic import AnalyticRenderer, camera_pose, clear_sight
from synth_data.core import Frame


def disc_size(cos_a: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """The standard simulation's disc area I (px) for cosines and distances (m)."""
    return np.round(np.maximum(0.0, cos_a) * (1.3398 + 31.4704 / (dist + 0.0154) ** 2))


class UvdarStyleRenderer(AnalyticRenderer):
    """Renders a scene like the standard UVDAR simulation (flat background, LED discs)."""

    name = "uvdar-style"
    background = 40  # DN, below the simulation's marker threshold of 100
    led_value = 255

    def render_batch(self, t: ArrayLike) -> list[Frame]:
        tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
        times = tt[:, None]  # mid-exposure only: the plugin samples one instant
        R_wc, c_w = camera_pose(self.scene, self.camera, times.ravel())
        R_wc, c_w = R_wc.reshape(len(tt), 1, 3, 3), c_w.reshape(len(tt), 1, 3)
        geo = self.led_geometry(times, R_wc, c_w)
        n_f = len(tt)
        clear = clear_sight(self.scene, c_w[:, 0], geo.pos[:, 0], geo.centres[:, 0])
        size = disc_size(geo.cos_a[:, 0], geo.dist[:, 0])
        visible = clear & geo.facing[:, 0] & np.isfinite(geo.uv[:, 0, :, 0]) & (size > 0)
        truths = self.led_truths(times, geo, visible)
        frames = []
        for k in range(n_f):
            img = np.full((self.height, self.width), self.background, np.uint8)
            lit = np.nonzero(visible[k] & geo.on[k, 0])[0]
            for i in lit:
                u, v = geo.uv[k, 0, i]
                r = np.sqrt(size[k, i] / np.pi)
                if r < 0.75:
                    img[int(round(v)), int(round(u))] = self.led_value
                else:
                    cv2.circle(img, (int(round(u * 16)), int(round(v * 16))), int(round(r * 16)),
                               self.led_value, -1, cv2.LINE_8, shift=4)
            frames.append(Frame(image=img, truth=truths[k], t=float(tt[k]), camera=self.camera.name))
        return frames
