"""MAV and predator dynamics: position-controlled point masses with limits and lag.

Each vehicle tracks the reference segment of the controller's last decision by the
tracking law of ``controller.vehicle`` (feed-forward and PD feedback, a first-order lag,
limits on acceleration, jerk and velocity), like the MPC tracker the thesis used. World
frame, metres, seconds; arrays over ``N`` vehicles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.vehicle import GRAVITY, clip_norm, track_law

Vec = NDArray[np.float64]
__all__ = ["GRAVITY", "Limits", "PointMasses", "RowLimits", "clip_norm", "track"]


@dataclass(frozen=True)
class Limits:
    """Motion limits of one kind of vehicle."""

    v_max: float = 4.0  # m/s
    a_max: float = 3.0  # m/s^2
    j_max: float = 20.0  # m/s^3
    lag: float = 0.15  # s, first-order lag of the acceleration
    k_p: float = 2.0  # 1/s^2, position feedback
    k_d: float = 2.8  # 1/s, velocity feedback
    radius: float = 0.35  # m, body radius for collisions

    def __post_init__(self) -> None:
        for name in ("v_max", "a_max", "j_max", "lag", "radius"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Limits.{name} must be positive, got {getattr(self, name)}")


@dataclass
class PointMasses:
    """State of ``N`` vehicles."""

    p: Vec  # (N,3) m
    v: Vec  # (N,3) m/s
    a: Vec  # (N,3) m/s^2

    @staticmethod
    def at_rest(positions: Vec) -> PointMasses:
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 3).copy()
        return PointMasses(p, np.zeros_like(p), np.zeros_like(p))


@dataclass(frozen=True)
class RowLimits:
    """Limits per vehicle, ``(N,1)`` arrays, so that swarm and predator step together."""

    v_max: Vec
    a_max: Vec
    j_max: Vec
    lag: Vec
    k_p: Vec
    k_d: Vec

    @staticmethod
    def stack(*groups: tuple[Limits, int]) -> RowLimits:
        """Rows for ``count`` vehicles of each ``Limits``, in order."""
        def col(name: str) -> Vec:
            return np.concatenate([np.full(count, getattr(lim, name)) for lim, count in groups])[:, None]
        return RowLimits(*(col(n) for n in ("v_max", "a_max", "j_max", "lag", "k_p", "k_d")))


def track(state: PointMasses, p_ref: Vec, v_ref: Vec, a_ref: Vec, limits: Limits | RowLimits, dt: float,
          active: NDArray[np.bool_] | None = None) -> PointMasses:
    """Advance ``dt`` s tracking the references ``(N,3)`` (``controller.vehicle.track_law``);
    vehicles not ``active`` fall freely."""
    return PointMasses(*track_law(state.p, state.v, state.a, p_ref, v_ref, a_ref, limits, dt, active))
