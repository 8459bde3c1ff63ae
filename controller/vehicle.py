"""The law by which a MAV's position tracker follows the controller's decision.

The vehicle tracks the reference segment ``p(t) = p0 + v0 tau + a tau^2 / 2`` of the last
decision (2.29, 2.32) with feed-forward acceleration and PD feedback, like the MPC tracker
the thesis used; the commanded acceleration passes a first-order lag (the tracker's and the
attitude loop's delay) and is limited in norm and in rate (jerk); velocity is limited in
norm. ``sim.dynamics`` flies every vehicle with it; the change test's prediction
(``controller.params.ResponseParams``) runs it for the neighbours. World frame, metres,
seconds; arrays of any leading shape, the last axis the three coordinates.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]
GRAVITY = 9.81  # m/s^2


class TrackerLimits(Protocol):
    """What the tracking law reads: scalars, or arrays that broadcast against the rows."""

    v_max: float | Vec  # m/s
    a_max: float | Vec  # m/s^2
    j_max: float | Vec  # m/s^3
    lag: float | Vec  # s, first-order lag of the acceleration
    k_p: float | Vec  # 1/s^2, position feedback
    k_d: float | Vec  # 1/s, velocity feedback


def clip_norm(x: Vec, limit: float | Vec) -> Vec:
    """Rows of ``x`` ``(...,3)`` scaled down to norms of at most ``limit`` (scalar or ``(...,1)``)."""
    n = np.sqrt(np.einsum("...i,...i->...", x, x))[..., None]
    return x * np.minimum(1.0, limit / np.maximum(n, 1e-12))


def track_law(p: Vec, v: Vec, a: Vec, p_ref: Vec, v_ref: Vec, a_ref: Vec, limits: TrackerLimits,
              dt: float, active: NDArray[np.bool_] | None = None) -> tuple[Vec, Vec, Vec]:
    """Advance ``dt`` s tracking the references: the new position, velocity and acceleration.
    Rows not ``active`` (``(N,)``) fall freely, their velocity unlimited."""
    a_cmd = a_ref + limits.k_p * (p_ref - p) + limits.k_d * (v_ref - v)
    a_cmd = clip_norm(a_cmd, limits.a_max)
    a_lagged = a + (a_cmd - a) * np.minimum(1.0, dt / limits.lag)
    a_new = a + clip_norm(a_lagged - a, limits.j_max * dt)
    if active is not None:
        a_new = np.where(active[:, None], a_new, [0.0, 0.0, -GRAVITY])
    v_new = v + a_new * dt
    if active is not None:
        v_new = np.where(active[:, None], clip_norm(v_new, limits.v_max), v_new)
    else:
        v_new = clip_norm(v_new, limits.v_max)
    return p + v_new * dt, v_new, a_new


def respond(v: Vec, a: Vec, force: Vec, limits: TrackerLimits, dt: float, steps: int) -> tuple[Vec, Vec]:
    """The velocity and acceleration after a control period ``dt`` of vehicles at velocity
    ``v`` and (tracker) acceleration ``a`` given the decision ``force`` (the Total force as
    the reference segment's acceleration), tracked in ``steps`` equal steps. The law is
    invariant to translation: the segment starts where the vehicle is."""
    h = dt / steps
    p, vel = np.zeros_like(v), v
    for q in range(steps):
        tau = q * h
        p, vel, a = track_law(p, vel, a, v * tau + 0.5 * force * tau**2, v + force * tau, force, limits, h)
    return vel, a
