"""Relative position of a MAV, with covariance, from the bearings of its visible markers.

The yaw of the observed MAV is unknown. Its LEDs sit in groups ("spots", e.g. two LEDs
per arm end); which spots face the camera depends on the yaw through the LEDs'
emission cones. ``SpreadModel`` tabulates, over all yaws, how wide the visible spots
appear across the line of sight, per number of visible spots; the range is that width
over the observed angular spread, and its spread over yaws gives the range variance.
A single visible spot gives a bearing with a long range covariance. Camera frame
(OpenCV), metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uvdar.markers import LedLayout

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class SpreadModel:
    """Apparent width of the visible spots (m) by their number: mean and std over yaw."""

    mean: Vec  # (k_max+1,) index = number of visible spots
    std: Vec
    spot_count: int
    default_range: float = 8.0  # m, prior for a single spot
    default_range_std: float = 6.0  # m

    @staticmethod
    def from_layout(layout: LedLayout, cos_min: float = 0.2, samples: int = 720,
                    elevations: tuple[float, ...] = (-0.3, 0.0, 0.3)) -> SpreadModel:
        """Tabulate over yaw (and a few view elevations, rad) for ``layout``."""
        spots, inverse = np.unique(np.round(layout.position, 6), axis=0, return_inverse=True)
        inverse = inverse.ravel()
        k = len(spots)
        widths: list[list[float]] = [[] for _ in range(k + 1)]
        for el in elevations:
            for yaw in np.linspace(0, 2 * np.pi, samples, endpoint=False):
                view = np.array([np.cos(el) * np.cos(yaw), np.cos(el) * np.sin(yaw), np.sin(el)])  # to camera
                facing = layout.direction @ view > cos_min
                vis = np.unique(inverse[facing])
                if len(vis) == 0:
                    continue
                across = spots[vis] - np.outer(spots[vis] @ view, view)
                if len(vis) == 1:
                    widths[1].append(0.0)
                    continue
                gaps = np.linalg.norm(across[:, None] - across[None], axis=2)
                widths[len(vis)].append(float(gaps.max()))
        mean = np.array([np.mean(w) if w else np.nan for w in widths])
        std = np.array([np.std(w) if w else np.nan for w in widths])
        return SpreadModel(mean=mean, std=std, spot_count=k)


@dataclass(frozen=True, eq=False)
class PoseEstimate:
    """One target's position in the camera frame."""

    position: Vec  # (3,) m
    covariance: Vec  # (3,3) m^2
    n_markers: int


def estimate_position(bearings: Vec, model: SpreadModel, bearing_std: float = 0.003,
                      spot_merge: float = 0.004) -> PoseEstimate:
    """Position of a target from the unit bearings ``(m,3)`` of its markers.

    Bearings closer than ``spot_merge`` rad are one spot (two LEDs of one arm end). The
    covariance is ``s_r^2 b b' + r^2 s_b^2 (I - b b')`` with b the centre bearing.
    """
    b = np.asarray(bearings, dtype=np.float64).reshape(-1, 3)
    if len(b) == 0:
        raise ValueError("no bearings")
    centre = b.mean(axis=0)
    centre /= np.linalg.norm(centre)
    ang = np.arccos(np.clip(b @ b.T, -1.0, 1.0))
    # Group markers into spots by single linkage on the angle.
    spot = np.arange(len(b))
    for i in range(len(b)):
        for j in range(i + 1, len(b)):
            if ang[i, j] < spot_merge:
                spot[spot == spot[j]] = spot[i]
    n_spots = len(np.unique(spot))
    spread = float(ang.max())
    k = min(n_spots, model.spot_count)
    if k >= 2 and np.isfinite(model.mean[k]) and spread > 0:
        r = model.mean[k] / spread
        s_r = np.hypot(model.std[k] / spread, r * bearing_std / spread)
    else:
        r, s_r = model.default_range, model.default_range_std
    outer = np.outer(centre, centre)
    cov = s_r**2 * outer + (r * bearing_std) ** 2 * (np.eye(3) - outer)
    return PoseEstimate(position=centre * r, covariance=cov, n_markers=len(b))
