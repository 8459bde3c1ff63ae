"""Camera models in the OpenCV camera frame (x right, y down, z along the optical axis).

Pixels are ``(u, v)`` = (column, row) with pixel centres at integers. Every model
projects ``(n,3)`` points to ``(n,2)`` pixels (NaN where a point cannot be
imaged: outside the model's field of view or outside the image) and unprojects
``(n,2)`` pixels to ``(n,3)`` unit bearing vectors (NaN outside the model's domain).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

Vec = NDArray[np.float64]


def _as(values: ArrayLike, cols: int, name: str) -> Vec:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, cols)
    if arr.ndim != 2 or arr.shape[1] != cols:
        raise ValueError(f"{name} must have shape (n, {cols}), got {arr.shape}")
    return arr


class CameraModel(ABC):
    """A calibrated camera: ``project`` and ``unproject`` in the OpenCV camera frame."""

    width: int
    height: int
    name: str

    @abstractmethod
    def _project(self, points: Vec) -> tuple[Vec, NDArray[np.bool_]]:
        """Pixels ``(n,2)`` of the points and whether the model can image them."""

    @abstractmethod
    def _unproject(self, pixels: Vec) -> tuple[Vec, NDArray[np.bool_]]:
        """Unit bearings ``(n,3)`` of the pixels and whether they are in the model's domain."""

    def project(self, points: ArrayLike, clip: bool = True) -> Vec:
        """Pixels ``(n,2)`` of camera-frame points ``(n,3)`` (m); NaN where not imaged.

        With ``clip`` False, points outside the image keep their (extrapolated) pixels.
        """
        pts = _as(points, 3, "points")
        uv, ok = self._project(pts)
        if clip:
            ok &= self.in_image(uv)
        uv[~ok] = np.nan
        return uv

    def unproject(self, pixels: ArrayLike) -> Vec:
        """Unit bearing vectors ``(n,3)`` of pixels ``(n,2)``; NaN outside the model's domain."""
        uv = _as(pixels, 2, "pixels")
        bearing, ok = self._unproject(uv)
        bearing[~ok] = np.nan
        return bearing

    def in_image(self, pixels: ArrayLike) -> NDArray[np.bool_]:
        """Whether pixels ``(n,2)`` fall on the sensor (pixel centres at integers)."""
        uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        with np.errstate(invalid="ignore"):
            return ((uv[:, 0] >= -0.5) & (uv[:, 0] < self.width - 0.5)
                    & (uv[:, 1] >= -0.5) & (uv[:, 1] < self.height - 0.5))

    def pixel_grid(self, step: float = 1.0) -> Vec:
        """Pixel centres ``(n,2)`` over the whole image every ``step`` pixels."""
        u, v = np.meshgrid(np.arange(0, self.width, step), np.arange(0, self.height, step))
        return np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)


def _brown_conrady(xy: Vec, d: Vec) -> Vec:
    """OpenCV plumb_bob distortion of normalised coordinates ``(n,2)``, d = k1 k2 p1 p2 k3."""
    k1, k2, p1, p2, k3 = d
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.column_stack([xd, yd])


@dataclass(frozen=True, eq=False)
class PinholeCamera(CameraModel):
    """Pinhole with OpenCV ``plumb_bob`` (Brown-Conrady) distortion."""

    width: int
    height: int
    K: Vec  # (3,3) camera matrix, pixels
    D: Vec = field(default_factory=lambda: np.zeros(5))  # k1 k2 p1 p2 k3
    name: str = "pinhole"

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        D = np.zeros(5)
        d_in = np.asarray(self.D, dtype=np.float64).ravel()
        if len(d_in) > 5:
            raise ValueError(f"plumb_bob takes at most 5 distortion coefficients, got {len(d_in)}")
        D[: len(d_in)] = d_in
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise ValueError("camera matrix focal lengths must be positive")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "D", D)

    def _project(self, points: Vec) -> tuple[Vec, NDArray[np.bool_]]:
        z = points[:, 2]
        ok = z > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = points[:, :2] / np.where(ok, z, 1.0)[:, None]
        xd = _brown_conrady(xy, self.D)
        K = self.K
        u = K[0, 0] * xd[:, 0] + K[0, 1] * xd[:, 1] + K[0, 2]
        v = K[1, 1] * xd[:, 1] + K[1, 2]
        return np.column_stack([u, v]), ok

    def _unproject(self, pixels: Vec) -> tuple[Vec, NDArray[np.bool_]]:
        K = self.K
        yd = (pixels[:, 1] - K[1, 2]) / K[1, 1]
        xd = (pixels[:, 0] - K[0, 2] - K[0, 1] * yd) / K[0, 0]
        target = np.column_stack([xd, yd])
        xy = target.copy()
        if not self.D.any():  # no distortion: the normalised coordinates are the ray's
            rays = np.column_stack([xy, np.ones(len(xy))])
            return rays / np.linalg.norm(rays, axis=1, keepdims=True), np.isfinite(xy).all(axis=1)
        h = 1e-7
        for _ in range(20):  # Newton on the distortion, 2x2 Jacobian per point
            f = _brown_conrady(xy, self.D) - target
            if not (np.abs(f) >= 1e-14).any():  # converged (quadratically) everywhere (NaN: never)
                break
            jx = (_brown_conrady(xy + [h, 0.0], self.D) - _brown_conrady(xy - [h, 0.0], self.D)) / (2 * h)
            jy = (_brown_conrady(xy + [0.0, h], self.D) - _brown_conrady(xy - [0.0, h], self.D)) / (2 * h)
            det = jx[:, 0] * jy[:, 1] - jy[:, 0] * jx[:, 1]
            det = np.where(np.abs(det) > 1e-12, det, 1e-12)
            dx = (jy[:, 1] * f[:, 0] - jy[:, 0] * f[:, 1]) / det
            dy = (-jx[:, 1] * f[:, 0] + jx[:, 0] * f[:, 1]) / det
            xy = xy - np.column_stack([dx, dy])
        ok = np.all(np.abs(_brown_conrady(xy, self.D) - target) < 1e-9, axis=1)
        rays = np.column_stack([xy, np.ones(len(xy))])
        return rays / np.linalg.norm(rays, axis=1, keepdims=True), ok


@dataclass(frozen=True, eq=False)
class FisheyeCamera(CameraModel):
    """OpenCV fisheye (``equidistant``, Kannala-Brandt): theta_d = theta (1 + k1 theta^2 + ...)."""

    width: int
    height: int
    K: Vec  # (3,3) camera matrix, pixels (K[0,1] = fx * alpha, the skew)
    D: Vec = field(default_factory=lambda: np.zeros(4))  # k1 k2 k3 k4
    name: str = "fisheye"
    theta_max: float = field(init=False, default=np.pi)  # rad, where theta_d stops increasing

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        D = np.asarray(self.D, dtype=np.float64).ravel()
        if D.shape != (4,):
            raise ValueError(f"equidistant fisheye takes 4 distortion coefficients, got {len(D)}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "D", D)
        theta = np.linspace(0.0, np.pi, 20001)
        slope = np.gradient(self._theta_d(theta), theta)
        bad = np.nonzero(slope <= 0)[0]
        object.__setattr__(self, "theta_max", float(theta[bad[0] - 1]) if len(bad) else np.pi)

    def _theta_d(self, theta: Vec) -> Vec:
        t2 = theta * theta
        k1, k2, k3, k4 = self.D
        return theta * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))

    def _project(self, points: Vec) -> tuple[Vec, NDArray[np.bool_]]:
        r = np.hypot(points[:, 0], points[:, 1])
        theta = np.arctan2(r, points[:, 2])
        ok = (theta <= self.theta_max) & (np.linalg.norm(points, axis=1) > 0)
        scale = np.divide(self._theta_d(theta), r, out=np.ones_like(r), where=r > 0)
        x, y = points[:, 0] * scale, points[:, 1] * scale
        K = self.K
        u = K[0, 0] * x + K[0, 1] * y + K[0, 2]
        v = K[1, 1] * y + K[1, 2]
        return np.column_stack([u, v]), ok

    def _unproject(self, pixels: Vec) -> tuple[Vec, NDArray[np.bool_]]:
        K = self.K
        y = (pixels[:, 1] - K[1, 2]) / K[1, 1]
        x = (pixels[:, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        theta_d = np.hypot(x, y)
        theta = np.clip(theta_d, 0.0, self.theta_max)
        k1, k2, k3, k4 = self.D
        for _ in range(30):  # Newton on theta_d(theta) = theta_d
            t2 = theta * theta
            f = self._theta_d(theta) - theta_d
            df = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
            theta = np.clip(theta - f / np.where(df > 1e-12, df, 1e-12), 0.0, self.theta_max)
        ok = np.abs(self._theta_d(theta) - theta_d) < 1e-9
        s = np.divide(np.sin(theta), theta_d, out=np.ones_like(theta), where=theta_d > 0)
        return np.column_stack([x * s, y * s, np.cos(theta)]), ok


@dataclass(frozen=True, eq=False)
class OCamCamera(CameraModel):
    """Scaramuzza's omnidirectional model (OCamCalib), converted at its boundary.

    OCamCalib's native frame has x along rows, y along columns and z pointing out
    of the back of the lens; here ``X_cv = y_ocam, Y_cv = x_ocam, Z_cv = -z_ocam``.
    ``project`` is ``world2cam`` (inverse polynomial ``invpol``) exactly as in
    ocam_functions.c; ``unproject`` is ``cam2world`` (direct polynomial ``pol``)
    followed by a fixed-point correction that makes it the exact inverse of
    ``project``: the two polynomials are independent fits that disagree by up
    to ~0.02 px in the image corners of the real UVDAR calibration.
    """

    width: int
    height: int
    pol: Vec  # direct polynomial, increasing powers of rho (pixels)
    invpol: Vec  # inverse polynomial, increasing powers of theta (rad)
    xc: float  # pixels, centre row
    yc: float  # pixels, centre column
    c: float = 1.0  # affine parameters
    d: float = 0.0
    e: float = 0.0
    name: str = "ocam"
    theta_max: float = field(init=False, default=np.pi / 2)  # rad off the axis, image border

    def __post_init__(self) -> None:
        object.__setattr__(self, "pol", np.asarray(self.pol, dtype=np.float64).ravel())
        object.__setattr__(self, "invpol", np.asarray(self.invpol, dtype=np.float64).ravel())
        if abs(self.c - self.d * self.e) < 1e-12:
            raise ValueError("OCamCalib affine matrix [c d; e 1] is singular")
        # The inverse polynomial is a fit over the angles the image covers: beyond the
        # angle of the farthest image pixel from the centre it is not trusted.
        u = np.array([0.0, self.width - 1.0, 0.0, self.width - 1.0, self.yc, self.yc, 0.0,
                      self.width - 1.0])
        v = np.array([0.0, 0.0, self.height - 1.0, self.height - 1.0, 0.0, self.height - 1.0,
                      self.xc, self.xc])
        bearing = self._cam2world(np.column_stack([u, v]))
        off_axis = np.arccos(np.clip(bearing[:, 2], -1.0, 1.0))
        object.__setattr__(self, "theta_max", float(np.nanmax(off_axis)) + np.deg2rad(1.0))

    def _project(self, points: Vec) -> tuple[Vec, NDArray[np.bool_]]:
        xo, yo, zo = points[:, 1], points[:, 0], -points[:, 2]  # OpenCV -> OCam axes
        norm = np.hypot(xo, yo)
        theta = np.arctan2(zo, norm)  # world2cam: atan(z / norm)
        rho = np.polynomial.polynomial.polyval(theta, self.invpol)
        s = np.divide(rho, norm, out=np.zeros_like(norm), where=norm > 0)
        x, y = xo * s, yo * s
        row = x * self.c + y * self.d + self.xc
        col = x * self.e + y + self.yc
        off_axis = np.arctan2(norm, points[:, 2])
        ok = (off_axis <= self.theta_max) & (np.linalg.norm(points, axis=1) > 0)
        return np.column_stack([col, row]), ok

    def cam2world(self, pixels: Vec) -> Vec:
        """OCamCalib's ``cam2world`` on ``(n,2)`` pixels, in the OpenCV frame, uncorrected."""
        return self._cam2world(np.asarray(pixels, dtype=np.float64).reshape(-1, 2))

    def _unproject(self, pixels: Vec) -> tuple[Vec, NDArray[np.bool_]]:
        target = pixels
        uv = pixels.copy()
        ray = self._cam2world(uv)
        for _ in range(6):  # uv' <- uv' + (uv - world2cam(cam2world(uv'))) until below 1e-6 px
            step = target - self._project(ray)[0]
            if not np.nanmax(np.abs(step), initial=0.0) > 1e-6:
                break
            uv = uv + step
            ray = self._cam2world(uv)
        return ray, np.isfinite(ray).all(axis=1)

    def _cam2world(self, pixels: Vec) -> Vec:
        row, col = pixels[:, 1], pixels[:, 0]
        invdet = 1.0 / (self.c - self.d * self.e)
        xp = invdet * ((row - self.xc) - self.d * (col - self.yc))
        yp = invdet * (-self.e * (row - self.xc) + self.c * (col - self.yc))
        r = np.hypot(xp, yp)
        zp = np.polynomial.polynomial.polyval(r, self.pol)
        ray = np.column_stack([yp, xp, -zp])  # OCam -> OpenCV axes
        return ray / np.linalg.norm(ray, axis=1, keepdims=True)
