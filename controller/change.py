"""The change test that reads an escape from a neighbour's motion (beyond the thesis).

``controller.params.ChangeParams`` states the test and why. This module holds its one
step on the recent mean of the relative acceleration (``change_step``) and on the residual
of a Boids prediction (``predicted_forces``, ``predicted_step``: ``ChangeParams.predict``),
vectorised over any batch of (agent, neighbour) pairs, so that the single-agent
``EscapeController`` and the swarm-wide ``SwarmController`` run the same arithmetic.
Velocities in m/s in one world-aligned frame, times in s. The prediction costs
O(B K^2) per step for B agents that see K neighbours each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller import forces, vehicle
from controller.params import ChangeParams, SwarmParams

Vec = NDArray[np.float64]
Mask = NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class ChangeState:
    """The test's memory of a batch of pairs, arrays of any common leading shape ``S``.

    Without ``ChangeParams.predict`` ``u`` is the neighbour's velocity relative to the agent
    (smoothed) and ``a`` the recent mean of its relative acceleration; with it ``u`` is the
    neighbour's velocity, ``a`` its tracker's acceleration as predicted and ``force`` the
    Normal-mode Total force predicted for it, all at the last step."""

    u: Vec  # S+(3,) m/s
    a: Vec  # S+(3,) m/s^2
    g: Vec  # S, m/s, the CUSUM statistic
    age: NDArray[np.int64]  # S, consecutive steps the pair was seen (1: u only, 2+: a too)
    # With ChangeParams.predict (else zero): S+(3,) m/s^2 the force predicted and the recent mean
    # of the residual; S the neighbours of the neighbour the prediction saw (a signature of the
    # set) and whether it differs from those of the prediction before.
    force: Vec | None = None
    r_mean: Vec | None = None
    view: NDArray[np.int64] | None = None
    new_view: NDArray[np.bool_] | None = None

    def __post_init__(self) -> None:
        shape = np.shape(self.g)
        for name, fill in (("force", np.zeros(self.u.shape)), ("r_mean", np.zeros(self.u.shape)),
                           ("view", np.zeros(shape, np.int64)), ("new_view", np.zeros(shape, bool))):
            if getattr(self, name) is None:
                object.__setattr__(self, name, fill)

    @staticmethod
    def fresh(u: Vec) -> ChangeState:
        """The state of pairs seen for the first time with (relative) velocities ``u``."""
        shape = u.shape[:-1]
        return ChangeState(u.copy(), np.zeros_like(u), np.zeros(shape), np.ones(shape, np.int64))

    def __getitem__(self, index) -> ChangeState:
        return ChangeState(self.u[index], self.a[index], self.g[index], self.age[index], self.force[index],
                           self.r_mean[index], self.view[index], self.new_view[index])

    def reshape(self, *shape: int) -> ChangeState:
        """The same pairs laid out in ``shape`` (the leading axes)."""
        vectors = (self.u, self.a, self.force, self.r_mean)
        u, a, force, r_mean = (x.reshape(*shape, 3) for x in vectors)
        return ChangeState(u, a, self.g.reshape(shape), self.age.reshape(shape), force, r_mean,
                           self.view.reshape(shape), self.new_view.reshape(shape))

    @staticmethod
    def stack(rows: list[ChangeState]) -> ChangeState:
        """Single pairs' states ``rows`` as one batch ``(len(rows),)``."""
        return ChangeState(*(np.stack([getattr(r, name) for r in rows])
                             for name in ChangeState.__dataclass_fields__))


def change_step(prev: ChangeState, known: NDArray[np.bool_], u: Vec, dt: float,
                params: ChangeParams) -> ChangeState:
    """One control step of the test (``ChangeParams``) for a batch of pairs.

    ``prev`` is last step's state of the same pairs (any values where ``known`` is False:
    pairs not seen at the last step start afresh), ``u`` their relative velocities now.
    Returns the new state; ``state.g > params.threshold`` is the evidence.
    """
    if dt <= 0.0:  # the first step, or two at one instant: nothing to difference
        return ChangeState(u.copy(), np.where(known[..., None], prev.a, 0.0), np.where(known, prev.g, 0.0),
                           np.where(known, prev.age, 1))
    if params.smoothing > 0.0:  # exponential smoothing of noisy relative velocities
        u = np.where(known[..., None], prev.u + min(dt / params.smoothing, 1.0) * (u - prev.u), u)
    a = (u - prev.u) / dt  # relative acceleration over the last step
    has_mean = known & (prev.age >= 2)
    e = forces.norm(a - prev.a)
    g = np.where(has_mean, np.maximum(0.0, prev.g + (e - params.drift) * dt), 0.0)
    w = min(dt / params.memory, 1.0)
    a_mean = np.where(has_mean[..., None], prev.a + w * (a - prev.a), a)
    a_mean = np.where(known[..., None], a_mean, 0.0)
    age = np.where(known, prev.age + 1, 1)
    return ChangeState(u.copy(), a_mean, g, age)


@dataclass(frozen=True, eq=False)
class Seen:
    """What the prediction (``ChangeParams.predict``) keeps of one step of a batch of ``B``
    agents: their positions ``(B,3)`` and velocities as their neighbours received them, the
    neighbours ``ids`` ``(B,K)`` (-1: none) with their positions ``rel`` ``(B,K,3)`` relative to
    the agents and velocities ``vel``, and with a route the agents' Migration terms and the
    velocities they were computed at (``(B,3)`` each)."""

    position: Vec
    own_vel: Vec
    ids: NDArray[np.int64]
    rel: Vec
    vel: Vec
    migration: tuple[Vec, Vec] | None = None


def remember(history: tuple[Seen, ...], now: Seen, params: ChangeParams) -> tuple[Seen, ...]:
    """The steps the prediction keeps, ``now`` added: 2 x latency of them, the latest last."""
    return (*history, now)[-2 * params.predict.latency:]


@dataclass(frozen=True, eq=False)
class Sight:
    """What a batch of ``B`` agents saw at the last step, the states their neighbours decided
    on (``ChangeParams.predict``: the neighbours' states arrive a control step late, and so
    did theirs): the agents' neighbours ``ids`` ``(B,M)`` (-1: none), their positions ``rel``
    ``(B,M,3)`` relative to the agents now and velocities ``vel``; the agents' own positions
    as sent then, relative to now, ``own_rel`` ``(B,3)``, and velocities ``own_vel``."""

    ids: NDArray[np.int64]
    rel: Vec
    vel: Vec
    own_rel: Vec
    own_vel: Vec


def sight_of(history: tuple[Seen, ...], now: Seen,
             params: ChangeParams) -> tuple[Sight, tuple[Vec, Vec] | None]:
    """The states the neighbours seen ``now`` decided on, from the steps kept (``remember``),
    and the agents' Migration terms of the step they decided at. States arrive ``latency``
    steps late, and so did those the neighbours decided on: the agents' sight of that many
    steps before, their own positions as sent twice that many steps before. On the first
    step the states of now stand in."""
    if not history:
        return Sight(now.ids, now.rel, now.vel, np.zeros_like(now.position), now.own_vel), None
    lag = params.predict.latency
    seen, sent = history[max(len(history) - lag, 0)], history[max(len(history) - 2 * lag, 0)]
    return Sight(seen.ids, seen.rel + (seen.position - now.position)[:, None, :], seen.vel,
                 sent.position - now.position, seen.own_vel), seen.migration


def predicted_forces(ids: NDArray[np.int64], rel: Vec, vel: Vec, sight: Sight, params: SwarmParams,
                     migration: tuple[Vec, Vec] | None = None, migration_gain: float = 0.0
                     ) -> tuple[Vec, NDArray[np.int64]]:
    """The Normal-mode Total force ``(B,K,3)`` that each neighbour of a batch of ``B`` agents
    flies by what the agent sees (``ChangeParams.predict``), and a signature ``(B,K)`` of the
    others it counts among each neighbour's neighbours (the agent, always in sight, aside).

    ``ids`` ``(B,K)``: the neighbours (-1: none), ``rel``, ``vel`` ``(B,K,3)`` their positions
    relative to the agent and their velocities now; ``sight`` the states they decided on.
    Neighbour j's own neighbours are the others of ``sight`` and the agent, within r_B of j
    (the k nearest with ``params.neighbourhood``); its terms are Cohesion (2.3), Separation
    (2.10), Alignment (2.16) with the Normal mode's gains, the braking term where ``params``
    has one, and with a route (``migration``: the agent's own Migration term ``(B,3)`` of the
    step the neighbours decided at and the velocity ``v_agent`` it was computed at) the
    neighbour's, ``F_M + migration_gain (v_agent - v_j)``. Obstacles are not in it: the agent does
    not see the neighbour's."""
    b, k, _ = rel.shape
    m = sight.ids.shape[1]
    mask = ids >= 0
    members = np.concatenate([sight.rel[:, None, :, :] - rel[:, :, None, :],  # [b, j, q] = rel_q - rel_j
                              (sight.own_rel[:, None, :] - rel)[:, :, None, :]], axis=2)
    m_vel = np.concatenate([np.broadcast_to(sight.vel[:, None, :, :], (b, k, m, 3)),
                            np.broadcast_to(sight.own_vel[:, None, None, :], (b, k, 1, 3))], axis=2)
    others = (sight.ids[:, None, :] >= 0) & (sight.ids[:, None, :] != ids[:, :, None])
    seen = np.concatenate([others, np.ones((b, k, 1), dtype=bool)], axis=2) & mask[:, :, None]
    members, m_vel, seen = members.reshape(b * k, m + 1, 3), m_vel.reshape(b * k, m + 1, 3), \
        seen.reshape(b * k, m + 1)
    dist, unit = forces.unit_vectors(members)
    hood = params.neighbourhood
    near = forces.near_batch(dist, seen, params.r_b, hood.k if hood is not None else None)
    mean_sep = hood is not None and hood.mean_separation
    normal = params.normal
    f_c, f_s, f_a = forces.boids_batch(dist, unit, near, m_vel, normal.cohesion, normal.separation,
                                       params.alignment_k_a, mean_sep)
    total = f_c + f_s + f_a
    if params.braking is not None:
        rel_vel = m_vel - vel.reshape(b * k, 1, 3)
        total = total + forces.braking_batch(dist, unit, near, rel_vel, params.braking)
    total = total.reshape(b, k, 3)
    if migration is not None:
        f_m, v_agent = migration
        total = total + f_m[:, None, :] + migration_gain * (v_agent[:, None, :] - vel)
    # The set as one number: the sum of (id + 1)^2 over the others counted.
    other_ids = np.broadcast_to(sight.ids[:, None, :] + 1, (b, k, m)).reshape(b * k, m)
    view = np.where(near[:, :m], other_ids * other_ids, 0).sum(axis=1).reshape(b, k)
    return np.where(mask[..., None], total, 0.0), view


def predicted_step(prev: ChangeState, known: Mask, v: Vec, force: Vec, view: NDArray[np.int64], dt: float,
                   params: ChangeParams) -> ChangeState:
    """One control step of the test with ``params.predict`` for a batch of pairs: ``v`` the
    neighbours' velocities now, ``force`` and ``view`` the Normal-mode Total force predicted for
    them now and the signature of the neighbours it counted (``predicted_forces``); ``prev``
    and ``known`` as in ``change_step``. The residual is the acceleration that turns the
    velocity predicted at the last step (``controller.vehicle.respond``) into ``v``; the
    deviation that of the residual from its recent mean. Where the neighbours that the last
    prediction counted differ from those of the one before (one came within r_B of the
    neighbour, or in or out of the agent's sight), the mean starts afresh and the statistic
    waits a step: the residual steps by the contribution the agent cannot see."""
    response = params.predict
    assert response is not None
    new_view = known & (view != prev.view)
    if dt <= 0.0:
        keep = known[..., None]
        return ChangeState(v.copy(), np.where(keep, prev.a, force), np.where(known, prev.g, 0.0),
                           np.where(known, prev.age, 1), force.copy(), np.where(keep, prev.r_mean, 0.0),
                           view.copy(), new_view | prev.new_view)
    steps = max(1, int(round(dt * response.rate)))
    v_hat, a_end = vehicle.respond(prev.u, prev.a, prev.force, response, dt, steps)
    r = (v - v_hat) / dt  # the residual: what the prediction leaves of the neighbour's acceleration
    # A pair's first prediction starts from a guessed acceleration, and its second from what the
    # agent saw the step before it saw the pair: neither starts the mean.
    has_r = known & (prev.age >= 3)
    has_mean = known & (prev.age >= 4) & ~prev.new_view
    e = forces.norm(r - prev.r_mean)
    g = np.where(has_mean, np.maximum(0.0, prev.g + (e - params.drift) * dt), np.where(known, prev.g, 0.0))
    w = min(dt / params.memory, 1.0)
    r_mean = np.where(has_mean[..., None], prev.r_mean + w * (r - prev.r_mean),
                      np.where(has_r[..., None], r, 0.0))
    # A pair seen afresh: its tracker as if it had flown the predicted force for a while.
    a = np.where(known[..., None], a_end, force)
    return ChangeState(v.copy(), a, g, np.where(known, prev.age + 1, 1), force.copy(), r_mean, view.copy(),
                       new_view)
