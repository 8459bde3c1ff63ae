"""Relative position of a MAV, with covariance, from the bearings of its visible markers.

The yaw of the observed MAV is unknown. Its LEDs sit in groups ("spots", e.g. two LEDs
per arm end); which spots face the camera depends on the yaw through the LEDs'
emission cones. ``SpreadModel`` tabulates, over all yaws, how wide the visible spots
appear across the line of sight, per number of visible spots; the range is that width
over the observed angular spread, and its spread over yaws gives the range variance.
A single visible spot gives a bearing with a long range covariance. Camera frame
(OpenCV), metres.

Beyond the thesis: a spot's brightness bounds its distance. ``Photometry`` holds the
brightest a spot can look at each distance (its LEDs facing the camera); a dimmer look is
the LED turned away or farther, never nearer, so a single spot, which has no range from
the spread, still has an upper bound on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvdar import kernels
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
        """Tabulate over yaw (and a few view elevations, rad) for ``layout``.

        Once a process per layout and setting: every decoder of a closed loop (three cameras
        on each of N MAVs) reads the same layout, and the table takes ~0.1 s to build. The
        model's arrays are read-only, as the decoders share it."""
        key = (layout.position.tobytes(), layout.direction.tobytes(), float(cos_min), int(samples),
               tuple(float(e) for e in elevations))
        model = _SPREAD_MODELS.get(key)
        if model is None:
            model = _SPREAD_MODELS[key] = SpreadModel._tabulate(layout, cos_min, samples, elevations)
        return model

    @staticmethod
    def _tabulate(layout: LedLayout, cos_min: float, samples: int,
                  elevations: tuple[float, ...]) -> SpreadModel:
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
        mean.flags.writeable = False
        std.flags.writeable = False
        return SpreadModel(mean=mean, std=std, spot_count=k)


_SPREAD_MODELS: dict[tuple, SpreadModel] = {}  # SpreadModel.from_layout's tables, by layout and setting


@dataclass(frozen=True, eq=False)
class Photometry:
    """The largest summed intensity (DN above the background) of one spot's blob at each
    ``distance`` from the camera, over the views of the spot (a calibration of the camera,
    its exposure and the LEDs; ``synth_data.analytic.calibrate_photometry`` makes one for
    the analytic renderer)."""

    distance: Vec  # (k,) m, increasing
    intensity: Vec  # (k,) DN

    def __post_init__(self) -> None:
        d = np.asarray(self.distance, dtype=np.float64)
        i = np.asarray(self.intensity, dtype=np.float64)
        if d.ndim != 1 or d.shape != i.shape or len(d) < 2:
            raise ValueError("Photometry needs two or more distances and as many intensities")
        if not (np.all(np.diff(d) > 0) and d[0] > 0 and np.all(i > 0)):
            raise ValueError("Photometry distances must increase from above 0, intensities be positive")
        # As bright as at any farther distance (saturation can make a near spot look dimmer
        # than a slightly farther one): the bound is the farthest distance that bright.
        object.__setattr__(self, "distance", d)
        object.__setattr__(self, "intensity", np.maximum.accumulate(i[::-1])[::-1])

    def max_range(self, intensity: ArrayLike) -> Vec:
        """Upper bound (m) on the distance of spots of summed ``intensity`` (DN): the table
        interpolated in log-log; beyond its far end the inverse square law; brighter than at its
        nearest distance, that distance."""
        i = np.maximum(np.asarray(intensity, dtype=np.float64), 1e-9)
        near_to_far = np.log(self.intensity[::-1]), np.log(self.distance[::-1])
        d = np.exp(np.interp(np.log(i), *near_to_far))
        far = self.distance[-1] * np.sqrt(self.intensity[-1] / i)  # flux ~ 1/d^2
        return np.where(i < self.intensity[-1], far, d)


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


def estimate_positions(bearings: Vec, starts: NDArray[np.int64], model: SpreadModel,
                       bearing_std: float = 0.003, spot_merge: float = 0.004) -> tuple[Vec, Vec]:
    """``estimate_position`` of several targets at once, compiled (``uvdar.kernels.positions``):
    their markers' unit bearings ``(n,3)`` one target after another, target k's rows from
    ``starts[k]`` to ``starts[k+1]`` (``(k+1,)``, increasing, ``starts[-1] == n``). Returns
    positions ``(k,3)`` m and covariances ``(k,3,3)`` m^2, as ``estimate_position`` gives them
    one by one."""
    b = np.ascontiguousarray(bearings, dtype=np.float64).reshape(-1, 3)
    starts = np.asarray(starts, dtype=np.int64)
    if len(starts) < 1 or starts[0] != 0 or starts[-1] != len(b) or np.any(np.diff(starts) <= 0):
        raise ValueError("every target needs at least one bearing, and starts must cover them all")
    return kernels.positions(b, starts, model.mean, model.std, model.spot_count, model.default_range,
                             model.default_range_std, float(bearing_std), float(spot_merge))
