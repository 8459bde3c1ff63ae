"""The forces of the Boids swarm with escape behaviour (thesis chapters 2 and 4).

Every force takes ``(n, 3)`` float arrays of the agent's neighbours (relative
positions ``p_i = p_Ai - p_A`` in metres, or velocities in m/s, all in one
world-aligned frame) and returns a ``(3,)`` dimensionless force (mass 1).
``n`` in the averages is the number of rows passed in; an empty set gives a
zero vector. A zero vector has no direction, so its term is zero: no force is
ever NaN.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controller.params import (
    BrakingParams,
    CohesionParams,
    EscapeForceParams,
    FollowingParams,
    LevelParams,
    ObstacleParams,
    SeparationParams,
)

Vec = NDArray[np.float64]

_PARALLEL_TOL = 1e-9  # relative norm below which a projected velocity counts as zero


def as_points(values: ArrayLike, name: str = "points") -> Vec:
    """``values`` as an ``(n, 3)`` float64 array; raises ValueError on another shape."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {arr.shape}")
    return arr


def norm(v: Vec) -> Vec:
    """Euclidean norm over the last axis (einsum: several times faster than linalg.norm)."""
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def unit_vectors(vectors: Vec, tol: float | Vec = 0.0) -> tuple[Vec, Vec]:
    """Norms ``(...)`` and unit vectors ``(..., 3)`` over the last axis; a vector whose norm is
    at most ``tol`` (scalar, or one per vector) has no direction and stays zero."""
    norms = norm(vectors)
    if np.ndim(tol) == 0 and tol == 0.0:
        n = norms[..., None]
        return norms, np.divide(vectors, n, out=np.zeros_like(vectors), where=n > 0.0)
    tol_arr = np.asarray(tol)
    has_dir = norms > (tol_arr[..., None] if 0 < tol_arr.ndim < norms.ndim else tol_arr)
    safe = np.where(has_dir, norms, 1.0)
    return norms, np.where(has_dir[..., None], vectors / safe[..., None], 0.0)


def _shifted_distance(norms: Vec, l: float, l_min: float) -> Vec:  # noqa: E741
    """(2.12), (2.19), (4.3): ``||p|| - l`` where ``||p|| > l + l_min``, else ``l_min``."""
    return np.where(norms > l + l_min, norms - l, l_min)


def _inverse_sqrt_gain(k: float, p2: Vec, d: float) -> Vec:
    """``k (sqrt(p2)/p2 - sqrt(d)/d)`` for ``p2 < d``, else 0 (2.18, 2.23, 4.2)."""
    return np.where(p2 < d, k * (1.0 / np.sqrt(p2) - 1.0 / np.sqrt(d)), 0.0)


def neighbourhood(rel_pos: ArrayLike, r_b: float, k: int | None = None) -> NDArray[np.bool_]:
    """Mask ``(n,)`` of the neighbours that count: closer than r_B (section 2.1); with ``k``
    (beyond the thesis, ``NeighbourhoodParams``) only the ``k`` nearest of those."""
    pts = as_points(rel_pos, "rel_pos")
    dist = np.linalg.norm(pts, axis=1)
    near = dist < r_b
    if k is not None and near.sum() > k:
        keep = np.argsort(np.where(near, dist, np.inf), kind="stable")[:k]
        near = np.zeros_like(near)
        near[keep] = True
    return near


def cohesion_gain(distance: ArrayLike, p: CohesionParams) -> Vec:
    """epsilon_i of the Cohesion force (2.4) for distances ``||p_i||`` (m)."""
    p2 = np.asarray(distance, dtype=np.float64) - p.l  # (2.5)
    c = p.k_1c * (p.d_c - p.d_min) ** 2  # (2.6)
    # (2.4); at p2 == d_min both of the first two branches give 0, so it joins the first;
    # the log branch is evaluated only where its argument is >= 1.
    log_arg = p.k_3c * np.maximum(p2 - p.d_c, 0.0) + 1.0
    # Nested np.where rather than np.select: same branches, half the overhead on small arrays.
    return np.where(p2 <= p.d_min, 0.0,
                    np.where(p2 < p.d_c, p.k_1c * (p2 - p.d_min) ** 2, p.k_2c * np.log(log_arg) + c))


def cohesion(rel_pos: ArrayLike, p: CohesionParams) -> Vec:
    """Cohesion force F_C (2.3): mean of epsilon_i p_i/||p_i|| over the ``(n,3)`` neighbours."""
    pts = as_points(rel_pos, "rel_pos")
    if len(pts) == 0:
        return np.zeros(3)
    norms, units = unit_vectors(pts)
    eps = cohesion_gain(norms, p)
    return (eps[:, None] * units).sum(axis=0) / len(pts)  # (2.3)


def separation_gain(distance: ArrayLike, p: SeparationParams) -> Vec:
    """epsilon_i of the Separation force (2.11) for distances ``||p_i||`` (m)."""
    p2 = _shifted_distance(np.asarray(distance, dtype=np.float64), p.l, p.l_min)  # (2.12)
    inv_d_max = 1.0 / np.sqrt(p.d_max)
    c = p.k_1s * (p.d_s - p.d_max) ** 2 - p.k_2s * (1.0 / np.sqrt(p.d_s) - inv_d_max)  # (2.13)
    # (2.11); the branches are continuous at d_S and d_max, so the boundaries' side is moot.
    return np.where(p2 >= p.d_max, 0.0,
                    np.where(p2 > p.d_s, p.k_1s * (p2 - p.d_max) ** 2,
                             p.k_2s * (1.0 / np.sqrt(p2) - inv_d_max) + c))


def separation(rel_pos: ArrayLike, p: SeparationParams, mean: bool = False) -> Vec:
    """Separation force F_S (2.10): minus the sum (not the mean) of epsilon_i p_i/||p_i||;
    with ``mean`` (beyond the thesis, ``NeighbourhoodParams.mean_separation``) the sum divided
    by the number of neighbours that repel (epsilon_i > 0)."""
    pts = as_points(rel_pos, "rel_pos")
    if len(pts) == 0:
        return np.zeros(3)
    norms, units = unit_vectors(pts)
    eps = separation_gain(norms, p)
    f_s = -(eps[:, None] * units).sum(axis=0)  # (2.10)
    return f_s / max(int(np.count_nonzero(eps > 0)), 1) if mean else f_s


def alignment(velocities: ArrayLike, k_a: float) -> Vec:
    """Alignment force F_A (2.16): the mean of k_A v_i over the ``(n,3)`` velocities (m/s)."""
    vel = as_points(velocities, "velocities")
    if len(vel) == 0:
        return np.zeros(3)
    return k_a * vel.mean(axis=0)  # (2.16)


def slide_directions(units: Vec, norms: Vec, velocity: Vec, escape: Vec | None, p: ObstacleParams) -> Vec:
    """Unit directions ``v^P / ||v^P||`` of the Obstacle orthogonal forces (2.20)-(2.22), one
    per obstacle point: ``units`` ``(..., n, 3)`` towards the points at ``norms`` ``(..., n)``
    m, the agent's ``velocity`` ``(..., 3)``. A ``v^P`` that is zero up to rounding (``v``
    along ``p_O``) has no direction. Beyond the thesis (``ObstacleParams.slide_escape``): for
    the points within r_O, ``v + slide_escape F_E`` with the agent's ``escape`` ``(..., 3)``
    in place of ``v``."""

    def tangents(vec: Vec) -> Vec:
        along_p = np.einsum("...pi,...i->...p", units, vec)[..., None] * units
        v_p = vec[..., None, :] - along_p  # P v (2.20), (2.21)
        return unit_vectors(v_p, tol=_PARALLEL_TOL * norm(vec))[1]

    out = tangents(velocity)
    if p.slide_escape and escape is not None and np.any(escape):
        inside = (norms <= p.r_o + p.l_min)[..., None]  # where (2.19) floors p_O2 at l_min
        if inside.any():
            out = np.where(inside, tangents(velocity + p.slide_escape * escape), out)
    return out


def obstacle_terms(rel_points: ArrayLike, velocity: ArrayLike, p: ObstacleParams,
                   escape: ArrayLike | None = None) -> tuple[Vec, Vec]:
    """Per-point repulsive F_O1,i (2.17) and orthogonal F_O2,i (2.22) forces, each ``(n,3)``.

    ``rel_points`` are obstacle points relative to the agent (m), ``velocity`` the
    agent's own ``(3,)`` velocity (m/s), ``escape`` its Escape force ``(3,)`` (used only
    with ``p.slide_escape``, beyond the thesis).
    """
    pts = as_points(rel_points, "rel_points")
    v = np.asarray(velocity, dtype=np.float64).reshape(3)
    f_e = None if escape is None else np.asarray(escape, dtype=np.float64).reshape(3)
    norms, units = unit_vectors(pts)
    p_o2 = _shifted_distance(norms, p.r_o, p.l_min)  # (2.19), (2.24)
    eps_1 = _inverse_sqrt_gain(p.k_o1, p_o2, p.d_o_max)  # (2.18)
    eps_2 = _inverse_sqrt_gain(p.k_o2, p_o2, p.d_o_max)  # (2.23)
    f_o1 = -eps_1[:, None] * units  # (2.17)
    # A coincident point has no direction either.
    slide = slide_directions(units, norms, v, f_e, p)
    f_o2 = np.where((norms > 0.0)[:, None], eps_2[:, None] * slide, 0.0)  # (2.22)
    return f_o1, f_o2


def obstacle(rel_points: ArrayLike, velocity: ArrayLike, p: ObstacleParams,
             escape: ArrayLike | None = None) -> Vec:
    """Obstacle force F_O (2.25): mean over the ``(n,3)`` points of F_O1,i + F_O2,i
    (``escape``: see ``obstacle_terms``)."""
    f_o1, f_o2 = obstacle_terms(rel_points, velocity, p, escape)
    if len(f_o1) == 0:
        return np.zeros(3)
    return (f_o1 + f_o2).sum(axis=0) / len(f_o1)  # (2.25)


def escape_gain(distance: ArrayLike, p: EscapeForceParams) -> Vec:
    """epsilon_p of the Escape force (4.2) for predator distances (m); with ``p.min_gain``
    (beyond the thesis) at least that within d_E2."""
    p2 = _shifted_distance(np.asarray(distance, dtype=np.float64), p.l, p.l_min)  # (4.3)
    gain = _inverse_sqrt_gain(p.k_e, p2, p.d_e2)  # (4.2)
    if p.min_gain is not None:
        gain = np.where(p2 < p.d_e2, np.maximum(gain, p.min_gain), gain)
    return gain


def escape(rel_predators: ArrayLike, p: EscapeForceParams, directions: Vec | None = None) -> Vec:
    """Escape force F_E (4.1): away from the ``(n,3)`` predators' relative positions, or along
    the unit ``directions`` ``(n,3)`` with the same gains (4.2) (controller.evasion)."""
    pts = as_points(rel_predators, "rel_predators")
    if len(pts) == 0:
        return np.zeros(3)
    norms, units = unit_vectors(pts)
    eps = escape_gain(norms, p)
    away = -units if directions is None else directions
    return (eps[:, None] * away).sum(axis=0) / len(pts)  # (4.1)


def braking_curve(distance: ArrayLike, a: float, p: float) -> Vec:
    """Vasarhelyi et al. (2018), eq. 5: the speed that stops within ``distance`` (m) braking at
    ``a`` (m/s^2), with a linear final approach of gain ``p`` (1/s); 0 at or below 0 m."""
    r = np.asarray(distance, dtype=np.float64)
    linear = r * p
    curve = np.sqrt(np.maximum(2.0 * a * r - a**2 / p**2, 0.0))
    return np.where(r <= 0.0, 0.0, np.where(linear < a / p, linear, curve))


def braking_excess(distance: ArrayLike, closing: ArrayLike, p: BrakingParams) -> Vec:
    """Closing speed (m/s) above what the braking curve allows at ``distance`` (m), else 0."""
    allowed = braking_curve(np.asarray(distance, dtype=np.float64) - p.r_0, p.a, p.p)
    return np.maximum(np.asarray(closing, dtype=np.float64) - allowed, 0.0)


def near_batch(dist: Vec, mask: NDArray[np.bool_], r_b: float, k: int | None = None) -> NDArray[np.bool_]:
    """``neighbourhood`` for a batch ``(B,K)`` of neighbours at distances ``dist``, those in
    ``mask`` seen: within r_B, with ``k`` only the k nearest of them (ties: the lower slot)."""
    near = mask & (dist < r_b)
    if k is not None and near.shape[1] > k:
        ranked = np.where(near, dist, np.inf)
        order = np.argsort(ranked, axis=1, kind="stable")[:, :k]  # stable, as argsort in neighbourhood
        keep = np.zeros_like(near)
        np.put_along_axis(keep, order, True, axis=1)
        near &= keep
    return near


def weighted_sum(weights: Vec, values: Vec) -> Vec:
    """``sum_k weights[b,k] values[b,k,:]`` ``(B,3)``, as a batched matrix product."""
    return np.matmul(weights[:, None, :], values)[:, 0, :]


def boids_batch(dist: Vec, unit: Vec, near: NDArray[np.bool_], nbr_vel: Vec, coh: CohesionParams,
                sep: SeparationParams, k_a: float, mean_separation: bool = False,
                inv_count: Vec | None = None) -> tuple[Vec, Vec, Vec]:
    """Cohesion (2.3), Separation (2.10) and Alignment (2.16) ``(B,3)`` of a batch of agents
    from their neighbours ``(B,K)`` at distances ``dist`` along ``unit`` ``(B,K,3)`` with
    velocities ``nbr_vel``, those in ``near`` counting; ``coh`` and ``sep`` scalars or ``(B,1)``
    arrays per agent; ``mean_separation`` as ``separation(mean=True)``; ``inv_count`` ``(B,1)``
    one over the number that count (0 for none), where the caller has it."""
    if inv_count is None:
        count = near.sum(axis=1)
        inv_count = np.where(count > 0, 1.0 / np.maximum(count, 1), 0.0)[:, None]
    # Per-neighbour gains times the mask, then one weighted sum over neighbours each.
    w_c = np.where(near, cohesion_gain(dist, coh), 0.0)
    w_s = np.where(near, separation_gain(dist, sep), 0.0)
    f_c = weighted_sum(w_c, unit) * inv_count  # (2.3)
    f_s = -weighted_sum(w_s, unit)  # (2.10)
    if mean_separation:  # separation(mean=True)
        f_s = f_s / np.maximum(np.count_nonzero(w_s > 0, axis=1), 1)[:, None]
    f_a = k_a * weighted_sum(near.astype(np.float64), nbr_vel) * inv_count  # (2.16)
    return f_c, f_s, f_a


def excess_batch(dist: Vec, unit: Vec, near: NDArray[np.bool_], rel_vel: Vec, p: BrakingParams) -> Vec:
    """``braking_excess`` ``(B,K)`` (m/s) of a batch of agents' neighbours (as in ``boids_batch``)
    moving at ``rel_vel`` ``(B,K,3)`` relative to them; 0 for those not ``near``."""
    closing = -np.einsum("nki,nki->nk", rel_vel, unit)
    return np.where(near, braking_excess(dist, closing, p), 0.0)


def braking_from_excess(excess: Vec, unit: Vec, p: BrakingParams) -> Vec:
    """``braking`` ``(B,3)`` of a batch of agents from the ``excess_batch`` ``(B,K)`` of their
    neighbours along ``unit`` ``(B,K,3)``."""
    return -p.gain * weighted_sum(excess, unit)


def braking_batch(dist: Vec, unit: Vec, near: NDArray[np.bool_], rel_vel: Vec, p: BrakingParams) -> Vec:
    """``braking`` ``(B,3)`` of a batch of agents from their neighbours ``(B,K)`` (as in
    ``boids_batch``) moving at ``rel_vel`` ``(B,K,3)`` relative to them."""
    return braking_from_excess(excess_batch(dist, unit, near, rel_vel, p), unit, p)


def obstacle_yield(f_o: Vec, velocity: Vec, dist: Vec, unit: Vec, excess: Vec) -> Vec:
    """``BrakingParams.obstacle_yield``: the obstacle forces ``f_o`` ``(B,3)`` of agents moving
    at ``velocity`` ``(B,3)`` without their part towards each neighbour ``(B,K)`` (at ``dist``
    along ``unit``) with a braking ``excess`` > 0, where the agent moves along its F_O already.
    One neighbour after another, the nearest last, so that F_O has no part towards it at all."""
    out = np.array(f_o, dtype=np.float64)
    closing = (excess > 0.0) & (np.einsum("bi,bi->b", velocity, out) > 0.0)[:, None]
    if not closing.any():
        return out
    order = np.argsort(np.where(closing, -dist, -np.inf), axis=1, kind="stable")  # farthest first
    for k in range(int((~closing).sum(axis=1).min()), order.shape[1]):
        slot = order[:, k : k + 1]
        u = np.take_along_axis(unit, slot[..., None], axis=1)[:, 0]
        towards = np.maximum(np.einsum("bi,bi->b", out, u), 0.0)
        out -= np.where(np.take_along_axis(closing, slot, axis=1)[:, 0], towards, 0.0)[:, None] * u
    return out


def braking(rel_pos: ArrayLike, rel_vel: ArrayLike, p: BrakingParams) -> Vec:
    """Braking term (``BrakingParams``, beyond the thesis): minus the sum of ``gain`` times the
    excess closing speed along each unit line of sight, over the ``(n,3)`` neighbours at
    ``rel_pos`` moving at ``rel_vel`` relative to the agent."""
    pts = as_points(rel_pos, "rel_pos")
    vel = as_points(rel_vel, "rel_vel")
    if len(pts) == 0:
        return np.zeros(3)
    dist, units = unit_vectors(pts)
    closing = -np.einsum("ki,ki->k", vel, units)
    return -p.gain * (braking_excess(dist, closing, p)[:, None] * units).sum(axis=0)


def yield_obstacle(f_o: ArrayLike, velocity: ArrayLike, rel_pos: ArrayLike, rel_vel: ArrayLike,
                   p: BrakingParams) -> Vec:
    """``BrakingParams.obstacle_yield`` for one agent moving at ``velocity`` (m/s): its obstacle
    force ``f_o`` ``(3,)`` without the part towards each of the ``(n,3)`` neighbours at
    ``rel_pos`` (moving at ``rel_vel`` relative to it) it closes on faster than the braking
    curve allows, the nearest last; unchanged unless it moves along ``f_o`` already."""
    f = np.array(f_o, dtype=np.float64).reshape(3)
    pts = as_points(rel_pos, "rel_pos")
    vel = as_points(rel_vel, "rel_vel")
    if len(pts) == 0 or not float(np.dot(np.asarray(velocity, dtype=np.float64).reshape(3), f)) > 0.0:
        return f
    dist, units = unit_vectors(pts)
    excess = braking_excess(dist, -np.einsum("ki,ki->k", vel, units), p)
    for k in sorted(np.flatnonzero(excess > 0.0), key=lambda k: -dist[k]):
        f = f - max(float(f @ units[k]), 0.0) * units[k]
    return f


def level(total: ArrayLike, obstacle: ArrayLike, z: ArrayLike, z_ref: ArrayLike, v_z: ArrayLike,
          p: LevelParams) -> Vec:
    """The level-flight term ``(..., 3)`` (``LevelParams``): it cancels the vertical part of the
    other terms' sum ``total`` but the ``obstacle`` force's, and adds the altitude hold
    ``k_z (z_ref - z) - c_z v_z`` (m, m/s)."""
    total = np.asarray(total, dtype=np.float64)
    out = np.zeros_like(total)
    out[..., 2] = (np.asarray(obstacle, dtype=np.float64)[..., 2] - total[..., 2]
                   + p.k_z * (np.asarray(z_ref) - np.asarray(z)) - p.c_z * np.asarray(v_z))
    return out


def following(velocities: ArrayLike, p: FollowingParams) -> Vec:
    """Following force F_F (4.5): mean of epsilon_i v_i/||v_i|| over the ``(n,3)`` velocities."""
    vel = as_points(velocities, "velocities")
    if len(vel) == 0:
        return np.zeros(3)
    speeds, units = unit_vectors(vel)
    eps = p.k_f * np.log(p.k_v * speeds + p.d_f)  # (4.6)
    return (eps[:, None] * units).sum(axis=0) / len(vel)  # (4.5)
