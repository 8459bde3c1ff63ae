"""MAV and predator dynamics: position-controlled point masses with limits and lag.

Each vehicle tracks a reference segment ``p(t) = p0 + v0 tau + a tau^2 / 2`` from
the controller's last decision (2.29, 2.32) with feed-forward acceleration and PD
feedback, like the MPC tracker the thesis used; the commanded acceleration
passes a first-order lag (the tracker's and the attitude loop's delay) and is
limited in norm and in rate (jerk); velocity is limited in norm. World frame,
metres, seconds; arrays over ``N`` vehicles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]
GRAVITY = 9.81  # m/s^2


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


def clip_norm(x: Vec, limit: float | Vec) -> Vec:
    """Rows of ``x`` ``(N,3)`` scaled down to norms of at most ``limit`` (scalar or ``(N,1)``)."""
    n = np.sqrt(np.einsum("ij,ij->i", x, x))[:, None]
    return x * np.minimum(1.0, limit / np.maximum(n, 1e-12))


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
    """Advance ``dt`` s tracking the references ``(N,3)``; vehicles not ``active`` fall freely."""
    a_cmd = a_ref + limits.k_p * (p_ref - state.p) + limits.k_d * (v_ref - state.v)
    a_cmd = clip_norm(a_cmd, limits.a_max)
    a_lagged = state.a + (a_cmd - state.a) * np.minimum(1.0, dt / limits.lag)
    a_new = state.a + clip_norm(a_lagged - state.a, limits.j_max * dt)
    if active is not None:
        a_new = np.where(active[:, None], a_new, [0.0, 0.0, -GRAVITY])
    v_new = state.v + a_new * dt
    if active is not None:
        v_new = np.where(active[:, None], clip_norm(v_new, limits.v_max), v_new)
    else:
        v_new = clip_norm(v_new, limits.v_max)
    return PointMasses(state.p + v_new * dt, v_new, a_new)
