"""Unit bearings of a camera's pixels, tabulated once and interpolated: the decoder's
unprojection, at a fixed cost per point whatever the model (an OCamCalib model inverts
its polynomial by iteration). Camera frame (OpenCV), pixels ``(u, v)``."""

from __future__ import annotations

import weakref

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvdar.camera.models import CameraModel

Vec = NDArray[np.float64]


class BearingTable:
    """``camera.unproject`` on a grid of ``step`` px over the image (and a step beyond it),
    bilinearly interpolated (OpenCV's remap) and renormalised; pixels whose cell touches the
    model's domain edge (a NaN corner) are unprojected by the model itself. With ``step`` 2
    the bearings agree with the model's to 1e-5 rad (0.002 px) on the UVDAR fisheye."""

    def __init__(self, camera: CameraModel, step: float = 2.0) -> None:
        if not step > 0:
            raise ValueError(f"BearingTable step must be positive, got {step}")
        self.camera, self.step = camera, float(step)
        us = np.arange(-step, camera.width + 2 * step, step)
        vs = np.arange(-step, camera.height + 2 * step, step)
        grid = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2)
        self._origin = np.array([us[0], vs[0]])
        self._image = camera.unproject(grid).reshape(len(vs), len(us), 3).astype(np.float32)

    def unproject(self, pixels: ArrayLike) -> Vec:
        """Unit bearings ``(n,3)`` of pixels ``(n,2)``; NaN outside the model's domain."""
        uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        if len(uv) == 0:
            return np.zeros((0, 3))
        g = ((uv - self._origin) * (1.0 / self.step)).astype(np.float32)
        b = cv2.remap(self._image, g[None, :, 0], g[None, :, 1], cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=(np.nan, np.nan, np.nan))[0]
        b = b.astype(np.float64)
        out = b / np.sqrt(np.einsum("ij,ij->i", b, b))[:, None]
        edge = ~np.isfinite(out).all(axis=1)
        if edge.any():  # a NaN corner (the domain's edge) or off the table: the model itself
            out[edge] = self.camera.unproject(uv[edge])
        return out


_TABLES: dict[int, tuple[weakref.ref, BearingTable]] = {}


def _forget(key: int) -> None:
    if _TABLES is not None:  # None while the interpreter shuts down
        _TABLES.pop(key, None)


def bearing_table(camera: CameraModel, step: float = 2.0) -> BearingTable:
    """The camera's ``BearingTable``, built once per camera object and step."""
    key = id(camera)
    hit = _TABLES.get(key)
    if hit is not None and hit[0]() is camera and hit[1].step == step:
        return hit[1]
    table = BearingTable(camera, step)
    _TABLES[key] = (weakref.ref(camera, lambda _, k=key: _forget(k)), table)
    return table
