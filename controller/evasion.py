"""Escapes beyond the thesis: leaving the predator's path, and fleeing a predator inferred.

``controller.params.LateralParams`` and ``AlarmParams`` state the rules and why. This
module holds their parts, vectorised over any batch of agents so that the single-agent
``EscapeController`` and the swarm-wide ``SwarmController`` run the same arithmetic:

- ``PredatorTrack`` / ``track_step``: per agent, a constant-velocity Kalman filter of the
  predator's world position, fed with the nearest predator the agent sees (or, with
  communication, the nearest one reported to it), which gives the predator's velocity;
- ``guarding``: whether a predator an agent sees threatens one of its neighbours
  (``EscapeParams.guard``);
- ``escape_directions``: the unit direction that replaces (4.1)'s ``-p/||p||``;
- ``commit``: the side of the predator's line each Active agent has taken
  (``LateralParams.commit_margin``);
- ``Alarm``, ``alarm_start``, ``alarm_escape``: the predator a Passive agent infers from the
  neighbours that showed it the escape, and its flight from it (``AlarmParams``);
- ``Fountain``, ``fountain_read``, ``fountain_update``, ``fountain_flight``: the line an
  Active agent draws from the predator to its group, the one a Passive agent reads from the
  startle of the neighbours that showed it the escape, and the flight off it and back
  (``FountainParams``).

World-aligned frame, metres, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from controller import forces
from controller.params import AlarmParams, EscapeParams, FountainParams, LateralParams, StartleReference

Vec = NDArray[np.float64]
Mask = NDArray[np.bool_]

# Candidate headings, from the predator's heading (0) round to the side away from its line (pi).
_ANGLES = np.linspace(0.0, np.pi, 37)
_TIE = 1e-3  # m per unit of alignment with (4.1): equal closest approaches keep (4.1)'s direction
_FLAT = np.array([1.0, 1.0, 0.0])  # the horizontal plane, where the geometry is drawn


@dataclass(frozen=True, eq=False)
class PredatorTrack:
    """The filter of a batch of ``N`` agents; the covariance is the same on the three axes."""

    x: Vec  # (N,3) m, predator position
    v: Vec  # (N,3) m/s, predator velocity
    P: Vec  # (N,2,2) covariance of (position, velocity) per axis
    t: Vec  # (N,) s, time of the state
    t_seen: Vec  # (N,) s, last measurement
    alive: Mask  # (N,)
    side: Vec  # (N,3) horizontal unit vector, the side the agent has taken (zero: none; ``commit``)

    @staticmethod
    def empty(n: int) -> PredatorTrack:
        return PredatorTrack(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 2, 2)), np.zeros(n),
                             np.full(n, -np.inf), np.zeros(n, dtype=bool), np.zeros((n, 3)))

    def velocity(self, params: LateralParams) -> tuple[Vec, Mask]:
        """The predator's velocity ``(N,3)`` and where the estimate is good enough to use."""
        ok = self.alive & (self.P[:, 1, 1] < params.velocity_std**2)
        return self.v, ok


def track_step(track: PredatorTrack, z: Vec, has: Mask, t: float, params: LateralParams) -> PredatorTrack:
    """Predict every live track to ``t`` and update those with a measurement ``z`` ``(N,3)``
    (``has``); a measurement without a live track starts one at rest."""
    dt = np.where(track.alive, np.maximum(t - track.t, 0.0), 0.0)
    x = track.x + track.v * dt[:, None]
    # F P F^T + Q of the constant-velocity model with white acceleration noise.
    p00, p01, p11 = track.P[:, 0, 0], track.P[:, 0, 1], track.P[:, 1, 1]
    q = params.accel_std**2
    n00 = p00 + 2 * dt * p01 + dt**2 * p11 + q * dt**3 / 3
    n01 = p01 + dt * p11 + q * dt**2 / 2
    n11 = p11 + q * dt
    r = params.position_std**2
    s = n00 + r
    k0, k1 = n00 / s, n01 / s
    upd = has & track.alive
    innov = z - x
    x = np.where(upd[:, None], x + k0[:, None] * innov, x)
    v = np.where(upd[:, None], track.v + k1[:, None] * innov, track.v)
    n00, n01, n11 = (np.where(upd, (1 - k0) * n00, n00), np.where(upd, (1 - k0) * n01, n01),
                     np.where(upd, n11 - k1 * n01, n11))
    start = has & ~track.alive
    x = np.where(start[:, None], z, x)
    v = np.where(start[:, None], 0.0, v)
    v0 = (3.0 * params.velocity_std) ** 2  # a predator's speed is unknown at first sight
    n00, n01, n11 = np.where(start, r, n00), np.where(start, 0.0, n01), np.where(start, v0, n11)
    P = np.stack([np.stack([n00, n01], -1), np.stack([n01, n11], -1)], -2)
    t_seen = np.where(has, t, track.t_seen)
    alive = (track.alive | has) & (t - t_seen <= params.hold)
    return PredatorTrack(x, v, P, np.full(len(x), float(t)), t_seen, alive,
                         np.where(alive[:, None], track.side, 0.0))


def commit(track: PredatorTrack, escape: Vec, active: Mask, params: LateralParams) -> PredatorTrack:
    """The side of the predator's line each agent takes with its ``escape`` force ``(N,3)``:
    the force's horizontal part across the predator's velocity where the lateral escape
    steered it (a good estimate of a moving predator), the side taken before elsewhere;
    none where the agent is not ``active``."""
    vel, ok = track.velocity(params)
    head, speed = _unit(vel * _FLAT)
    across = escape * _FLAT - np.einsum("ni,ni->n", escape, head)[:, None] * head
    side, size = _unit(across)
    side = np.where((ok & (speed >= params.min_speed) & (size > 1e-9))[:, None], side, track.side)
    return replace(track, side=np.where((active & track.alive)[:, None], side, 0.0))


def observe(track: PredatorTrack | None, position: Vec, seen: Vec, seen_mask: Mask, reported: Vec,
            reported_mask: Mask, t: float, params: LateralParams) -> PredatorTrack:
    """One step of every agent's filter: the nearest predator it sees, ``seen`` ``(N,Q,3)``
    relative to its ``position`` ``(N,3)``, else the nearest one reported to it, ``reported``
    ``(N,R,3)`` in the world frame (empty without communication)."""
    own, has = nearest(seen, seen_mask)
    rep, has_rep = nearest(reported - position[:, None, :], reported_mask)
    z = np.where(has[:, None], own, rep) + position
    return track_step(track if track is not None else PredatorTrack.empty(len(position)), z, has | has_rep,
                      t, params)


def guarding(predators: Vec, predator_mask: Mask, nbr_rel: Vec, near: Mask, distance: float) -> Mask:
    """Per agent ``(N,)``: a predator it sees (``predators`` ``(N,P,3)`` relative to it,
    ``predator_mask``) is within ``distance`` of a neighbour that counts (``nbr_rel``
    ``(N,K,3)``, ``near``), by the agent's own estimates of both (``EscapeParams.guard``)."""
    if predators.shape[1] == 0 or nbr_rel.shape[1] == 0:
        return np.zeros(len(predators), dtype=bool)
    gap = forces.norm(predators[:, :, None, :] - nbr_rel[:, None, :, :])  # (N,P,K)
    return np.any(predator_mask[:, :, None] & near[:, None, :] & (gap < distance), axis=(1, 2))


def nearest(rel: Vec, mask: Mask) -> tuple[Vec, Mask]:
    """Per row, the nearest masked entry of ``rel`` ``(N,Q,3)`` and whether there is one."""
    if rel.shape[1] == 0:
        return np.zeros((len(rel), 3)), np.zeros(len(rel), dtype=bool)
    d = np.where(mask, np.einsum("nqi,nqi->nq", rel, rel), np.inf)
    k = np.argmin(d, axis=1)
    return rel[np.arange(len(rel)), k], mask.any(axis=1)


def _unit(v: Vec) -> tuple[Vec, Vec]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 1e-9), n[..., 0]


def escape_directions(rel: Vec, velocity: Vec, valid: Mask, group_offset: Vec,
                      params: LateralParams, committed: Vec | None = None) -> Vec:
    """Unit escape directions for predators at ``rel`` ``(N,Q,3)`` (predator minus agent).

    ``velocity`` ``(N,3)`` is each agent's estimate of the predator's velocity, ``valid``
    ``(N,)`` where it holds; ``group_offset`` ``(N,3)`` the mean position of the agent's
    neighbours relative to it (zero without neighbours), which decides the side. The
    geometry is that of the horizontal plane, the swarm's flight level: the vertical errors
    of a UVDAR estimate do not steer it, and the directions it gives are horizontal. Rows
    without a valid estimate, or with a predator slower than ``min_speed`` over the ground,
    get (4.1)'s ``-rel/||rel||``. ``committed`` ``(N,3)`` is the side each agent has taken
    (``commit``; zero: none), kept with ``params.commit_margin``.
    """
    away, _ = _unit(-rel)  # (4.1)
    flat = _FLAT
    q = -rel * flat  # the agent relative to the predator, horizontal
    vel = np.broadcast_to((velocity * flat)[:, None, :], rel.shape)
    head, speed = _unit(vel)
    along = np.einsum("nqi,nqi->nq", q, head)
    offset = q - along[..., None] * head
    side = offset + 0.5 * (group_offset * flat)[:, None, :]  # own offset and the neighbours' mean, alike
    side = side - np.einsum("nqi,nqi->nq", side, head)[..., None] * head
    side_u, side_n = _unit(side)
    # On the line with a symmetric group: the left of the predator's heading, the same for all.
    left = np.cross(np.array([0.0, 0.0, 1.0]), head)
    side_u = np.where((side_n > 1e-3)[..., None], side_u, left)
    if params.commit_margin is not None and committed is not None:
        # The side taken, across the predator's present heading: kept unless the predator has
        # turned by more than 60 degrees or the agent is beyond the margin on the other side.
        taken = committed[:, None, :] - np.einsum("ni,nqi->nq", committed, head)[..., None] * head
        taken_u, taken_n = _unit(taken)
        keep = (taken_n > 0.5) & (np.einsum("nqi,nqi->nq", offset, taken_u) > -params.commit_margin)
        side_u = np.where(keep[..., None], taken_u, side_u)
    cand = (np.cos(_ANGLES)[:, None, None, None] * head + np.sin(_ANGLES)[:, None, None, None] * side_u)
    away_flat, _ = _unit(q)
    cand = np.concatenate([cand, away_flat[None]], axis=0)  # (C,N,Q,3)
    w = params.prey_speed * cand - vel  # velocity of the agent relative to the predator
    w2 = np.einsum("cnqi,cnqi->cnq", w, w)
    qw = np.einsum("nqi,cnqi->cnq", q, w)
    closing = qw < 0
    s = np.where(closing, qw / np.maximum(w2, 1e-12), 0.0)
    closest = np.linalg.norm(q - s[..., None] * w, axis=-1)  # the straight-line closest approach
    score = closest + _TIE * np.einsum("cnqi,nqi->cnq", cand, away_flat)
    best = np.argmax(score, axis=0)  # (N,Q)
    n_idx, q_idx = np.indices(best.shape)
    out = cand[best, n_idx, q_idx]
    use = (valid[:, None] & (speed >= params.min_speed))[..., None]
    return np.where(use, out, away)


@dataclass(frozen=True, eq=False)
class Alarm:
    """Where each of a batch of ``N`` agents read an escape from its neighbours, and the
    line of the predator it infers from it (``AlarmParams``)."""

    base: Vec  # (N,3) m, world: the mean position of the neighbours that showed it, then
    heading: Vec  # (N,3) horizontal unit vector: from there towards the agent's group
    t: Vec  # (N,) s, when
    on: Mask  # (N,)

    @staticmethod
    def empty(n: int) -> Alarm:
        return Alarm(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.zeros(n, dtype=bool))

    def threat(self, t: float, position: Vec, params: AlarmParams) -> tuple[Vec, Vec, Mask]:
        """The predator each agent at ``position`` ``(N,3)`` infers at ``t``: positions
        ``(N,3)``, velocities ``(N,3)`` and where there is one ``(N,)``.

        It is ``lead`` m before the base on its line at the alarm and flies the line at
        ``speed``; it is never drawn before the base (a MAV beside the neighbours that showed
        the escape flees from them), and once abeam of the agent it stays abeam: the real
        predator, later, comes along the same line."""
        along = np.einsum("ni,ni->n", (position - self.base) * _FLAT, self.heading)
        run = np.minimum(params.speed * np.maximum(t - self.t, 0.0) - params.lead, along)
        return self.base + np.maximum(run, 0.0)[:, None] * self.heading, params.speed * self.heading, self.on


def alarm_start(alarm: Alarm, position: Vec, nbr_rel: Vec, seen: Mask, showing: Mask, start: Mask,
                t: float) -> Alarm:
    """Start the alarms of the agents ``start`` ``(N,)`` that read an escape now: ``showing``
    ``(N,K)`` the neighbours (relative positions ``nbr_rel``) that showed it, ``seen`` all
    those the agent sees. The base is the mean position of the showing neighbours; the
    heading is from there to the centroid of the agent and the neighbours it sees, where a
    predator hunting the group flies (an agent at that centroid: from there to itself)."""
    w = showing.astype(np.float64)
    base = position + np.einsum("nk,nki->ni", w, nbr_rel) / np.maximum(w.sum(axis=1), 1.0)[:, None]
    centroid = _centroid(position, nbr_rel, seen)
    head, size = _unit((centroid - base) * _FLAT)
    own, _ = _unit((position - base) * _FLAT)
    head = np.where((size > 1e-3)[:, None], head, own)
    sel = start[:, None]
    return Alarm(np.where(sel, base, alarm.base), np.where(sel, head, alarm.heading),
                 np.where(start, t, alarm.t), alarm.on | start)


def alarm_escape(threat: tuple[Vec, Vec, Mask], position: Vec, group_offset: Vec,
                 params: EscapeParams) -> Vec:
    """The Escape force (4.1)-(4.2) ``(N,3)`` from the inferred predators ``threat``
    (``Alarm.threat``), in the lateral escape's direction where ``params.lateral`` is set
    (``group_offset`` as in ``escape_directions``); zero where there is none."""
    x, v, on = threat
    rel = (x - position)[:, None, :]
    d, u = forces.unit_vectors(rel)
    away = -u  # (4.1)
    if params.lateral is not None:
        away = escape_directions(rel, v, on, group_offset, params.lateral)
    f = (forces.escape_gain(d, params.force)[..., None] * away)[:, 0]  # (4.2)
    return np.where(on[:, None], f, 0.0)


@dataclass(frozen=True, eq=False)
class Fountain:
    """What each of a batch of ``N`` agents knows of the predator's line (``FountainParams``):
    for a Passive agent, who showed it the escape, where they were and how the flock flew then,
    against which their startle shows; once it knows the line (an Active agent at once), the
    side it flies to and a point of the line."""

    ids: NDArray[np.int64]  # (N,W) the neighbours that showed the escape (-1: padding)
    start: Vec  # (N,W,3) m, world: where they were when the agent read it
    ref: Vec  # (N,3) m/s, the flock's velocity then (FountainParams.against)
    t: Vec  # (N,) s, when
    side: Vec  # (N,3) horizontal unit vector across the line, the agent's side (zero: no line)
    base: Vec  # (N,3) m, world: a point of the line
    anchor: Vec  # (N,3) m, world: where a Passive agent was when it read the line, which sets its side
    startle: Vec  # (N,3) m/s, the sum of the startle velocities a Passive agent has read since
    shown_at: Vec  # (N,) s, when the escape was last shown to it
    over: Mask  # (N,) a Passive agent back with its group after the escape: its Passive mode ends
    returning: Mask  # (N,) an agent whose Active mode ended, flying back to its group off its line
    drift: Vec  # (N,3) m/s, the agent's own velocity low-passed (FountainParams.drift_tau)
    drift_t: Vec  # (N,) s, when it was last updated (-inf: never)

    @staticmethod
    def empty(n: int) -> Fountain:
        return Fountain(np.full((n, 0), -1, np.int64), np.zeros((n, 0, 3)), np.zeros((n, 3)), np.zeros(n),
                        np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)),
                        np.full(n, -np.inf), np.zeros(n, bool), np.zeros(n, bool), np.zeros((n, 3)),
                        np.full(n, -np.inf))

    def shown(self, v: FountainView, params: FountainParams) -> Mask:
        """Where the escape counts as shown ``(N,)``: shown now, or within ``params.hold`` s."""
        return v.shown | (v.t - self.shown_at <= params.hold)

    @property
    def known(self) -> Mask:
        """Where the agent knows the line ``(N,)``."""
        return np.any(self.side != 0.0, axis=1)

    def distance(self, position: Vec) -> Vec:
        """How far each agent at ``position`` ``(N,3)`` is off its line, on its side ``(N,)``."""
        return np.einsum("ni,ni->n", (position - self.base) * _FLAT, self.side)


def fountain_read(f: Fountain, start: Mask, position: Vec, velocity: Vec, nbr_ids: NDArray[np.int64],
                  nbr_rel: Vec, showing: Mask, t: float,
                  against: StartleReference = StartleReference.DRIFT) -> Fountain:
    """Start the readings of the agents ``start`` ``(N,)`` that turn Passive at ``t``:
    ``showing`` ``(N,K)`` marks the neighbours (``nbr_ids``, at ``nbr_rel``) that showed the
    escape; ``position`` and ``velocity`` ``(N,3)`` are the agents' own. The flock's velocity
    that the agent keeps is its low-passed velocity (``f.drift``; its velocity where none is
    known yet), or with ``against`` FLOCK or GROUND its velocity now (``FountainParams.against``)."""
    if against is StartleReference.DRIFT:
        velocity = np.where(np.isfinite(f.drift_t)[:, None], f.drift, velocity)
    width = max(f.ids.shape[1], nbr_ids.shape[1])

    def widen(a: NDArray, fill: float) -> NDArray:
        pad = [(0, 0), (0, width - a.shape[1])] + [(0, 0)] * (a.ndim - 2)
        return np.pad(a, pad, constant_values=fill)
    sel = start[:, None]
    ids = np.where(sel, widen(np.where(showing, nbr_ids, -1), -1), widen(f.ids, -1))
    where = np.where(sel[..., None], widen(nbr_rel + position[:, None, :], 0.0), widen(f.start, 0.0))
    return replace(f, ids=ids, start=where, ref=np.where(sel, velocity, f.ref), t=np.where(start, t, f.t),
                   side=np.where(sel, 0.0, f.side), startle=np.where(sel, 0.0, f.startle),
                   shown_at=np.where(start, t, f.shown_at), over=f.over & ~start,
                   returning=f.returning & ~start)


@dataclass(frozen=True, eq=False)
class FountainView:
    """One control step's inputs to ``fountain_update`` and ``fountain_flight`` for a batch of
    ``N`` agents (world-aligned, metres, seconds)."""

    t: float  # s
    position: Vec  # (N,3) own
    velocity: Vec  # (N,3) own
    nbr_ids: NDArray[np.int64]  # (N,K) (-1: padding)
    nbr_rel: Vec  # (N,K,3) relative to the agent
    nbr_vel: Vec  # (N,K,3)
    seen: Mask  # (N,K) the neighbours the agent sees
    active: Mask  # (N,) Active with a predator to escape from
    passive: Mask  # (N,)
    shown: Mask  # (N,) the escape is still shown to it (the active-mode LED code; else: Passive)
    predator: Vec  # (N,3) world, the nearest predator an Active agent escapes from


def fountain_update(f: Fountain, v: FountainView, params: FountainParams) -> Fountain:
    """The lines after a step's mode transitions: an Active agent that knows none draws it
    from its predator to the centroid of its group; a Passive one reads it from the startle of
    the neighbours that showed it the escape; one whose Active mode has ended keeps its line
    (``returning``); a Passive or returning one back within ``params.rejoin`` of it after the
    escape, and every other agent, forgets it (the Passive one back: its escape is over)."""
    drift = _drift(f, v, params) if params.against is StartleReference.DRIFT else {}  # read by it alone
    f = replace(f, shown_at=np.where(v.shown, v.t, f.shown_at), **drift)
    shown = f.shown(v, params)
    # An agent whose Active mode has ended keeps its line and returns like a Passive one after
    # the escape (its Cohesion would run it into the group from 2 offset off); Active again, it
    # draws a new line.
    f = replace(f, side=np.where((v.active & f.returning)[:, None], 0.0, f.side))
    returning = f.known & ~v.active & ~v.passive
    back = ((v.passive & ~shown) | returning) & f.known & (f.distance(v.position) < params.rejoin + _REJOINED)
    knowing = (v.active | v.passive | returning) & ~back
    f = replace(f, ids=np.where(v.passive[:, None], f.ids, -1), side=np.where(knowing[:, None], f.side, 0.0),
                startle=np.where(v.passive[:, None], f.startle, 0.0), over=f.over | (back & v.passive),
                returning=returning & ~back)
    centroid = _centroid(v.position, v.nbr_rel, v.seen)
    draw = v.active & ~f.known
    if draw.any():
        # The line from the predator to the centroid, where a predator hunting the group flies;
        # an agent on it takes the left of the predator's heading.
        head, _ = _unit((centroid - v.predator) * _FLAT)
        q = (v.position - centroid) * _FLAT
        side, size = _unit(q - np.einsum("ni,ni->n", q, head)[:, None] * head)
        side = np.where((size > 1e-6)[:, None], side, np.cross(np.array([0.0, 0.0, 1.0]), head))
        sel = draw[:, None]
        f = replace(f, side=np.where(sel, side, f.side), base=np.where(sel, centroid, f.base),
                    ref=np.where(sel, v.velocity, f.ref))
    reading = v.passive & shown
    if reading.any() and f.ids.shape[1] and v.nbr_ids.shape[1]:
        # Their startle: how far and how fast those that showed the escape have moved since,
        # against the flock; its direction from the mean of their velocities over the steps
        # they moved at that speed within the window, read again at every such step: a single
        # UVDAR velocity estimate is tilted by tens of degrees (its range, slower and noisier
        # than its bearing), and the side of an agent near the line flips with it.
        seen = v.seen & (v.nbr_ids >= 0)
        match = (v.nbr_ids[:, :, None] == f.ids[:, None, :]) & seen[:, :, None]  # (N,K,W)
        w = match.astype(np.float64)
        count = w.sum(axis=(1, 2))
        now = np.einsum("nkw,nki->ni", w, v.nbr_rel + v.position[:, None, :])
        then = np.einsum("nkw,nwi->ni", w, f.start)
        # Against the flock's velocity when the agent read the escape, its own low-passed (the
        # drift: near hover each MAV's velocity now is the flock's "breathing", which the MAV that
        # saw the predator does not share along its line), or its own then, or the ground
        # (FountainParams.against).
        ref = np.zeros_like(f.ref) if params.against is StartleReference.GROUND else f.ref
        moved = (now - then) / np.maximum(count, 1.0)[:, None] - ref * (v.t - f.t)[:, None]
        speed = np.einsum("nkw,nki->ni", w, v.nbr_vel) / np.maximum(count, 1.0)[:, None] - ref
        fast = forces.norm(speed * _FLAT)
        startle = reading & (count > 0) & (fast > params.cue_speed) & (v.t - f.t <= params.window)
        total = f.startle + np.where(startle[:, None], speed * _FLAT, 0.0)
        change, _ = _unit(total)
        first = (startle & ~f.known & (forces.norm(moved * _FLAT) > params.cue))[:, None]
        again = (startle & f.known)[:, None]
        base, anchor = np.where(first, centroid, f.base), np.where(first, v.position, f.anchor)
        sign = np.where(np.einsum("ni,ni->n", anchor - base, change) >= 0.0, 1.0, -1.0)
        f = replace(f, side=np.where(first | again, sign[:, None] * change, f.side), base=base, anchor=anchor,
                    startle=np.where(reading[:, None], total, f.startle))
    return f


def _drift(f: Fountain, v: FountainView, params: FountainParams) -> dict[str, Vec]:
    """``f.drift`` and ``f.drift_t`` after this step: the own velocity through a first-order
    low-pass of time constant ``params.drift_tau`` (the first step: the velocity itself)."""
    dt = v.t - f.drift_t
    keep = np.where(np.isfinite(dt), np.exp(-np.maximum(dt, 0.0) / params.drift_tau), 0.0)[:, None]
    return {"drift": keep * f.drift + (1.0 - keep) * v.velocity, "drift_t": np.full_like(f.drift_t, v.t)}


def fountain_flight(f: Fountain, v: FountainView, params: FountainParams) -> tuple[Mask, Vec, Vec]:
    """Where each agent flies off its line ``(N,)``, the horizontal axes that the flight sets
    ``(N,2,3)`` (unit vectors, or zero) and the force ``(N,3)`` that flies it: a velocity
    target across the line, and for an Active agent along it too, the velocity it had when it
    drew the line, so that its startle is across the line alone (its neighbours read the line
    from it). Active agents and Passive ones while the escape is shown fly to
    ``params.offset`` m off it, or closer where the nearest MAV they see across the line is
    farther than ``params.link``; Passive ones after the escape, and those whose Active mode
    has ended, return to ``params.rejoin``.
    The target across is ``speed`` until within ``2 speed / gain`` of the distance to fly to,
    then proportional to what is left (the loop's damping ratio is 0.7), reached at ``gain``;
    towards the line it is at most ``rejoin_speed``, and it pushes towards the line only to
    brake, to keep the link or to rejoin. A Passive agent that waits for the startle to show
    the line (within ``params.window``) holds the velocity it had when it read the escape, the
    flock's, on both horizontal axes: the Following force (4.5) would take it along with the
    startle, towards the line and across it where the agent is on the other side."""
    shown = f.shown(v, params)
    waiting = v.passive & ~f.known & shown & (v.t - f.t <= params.window)
    fly = (f.known & (v.active | v.passive | f.returning)) | waiting
    axes = np.zeros((len(fly), 2, 3))
    if not fly.any():
        return fly, axes, np.zeros_like(v.position)
    dist = f.distance(v.position)
    world = (v.nbr_rel + v.position[:, None, :] - f.base[:, None, :]) * _FLAT
    across_line = v.seen & (np.einsum("nki,ni->nk", world, f.side) < 0.0)
    gap = np.where(across_line, forces.norm(v.nbr_rel), np.inf).min(axis=1, initial=np.inf)
    tight = gap > params.link
    after = (v.passive & ~shown) | f.returning
    goal = np.where(after, params.rejoin, params.offset)
    goal = np.where(tight & np.isfinite(gap), np.minimum(goal, dist - (gap - params.link)), goal)
    lowest = np.where(after | (tight & np.isfinite(gap)), -params.rejoin_speed, 0.0)
    target = np.clip(0.5 * params.gain * (goal - dist), lowest, params.speed)
    force = (params.gain * (target - np.einsum("ni,ni->n", v.velocity, f.side)))[:, None] * f.side
    along = np.cross(np.array([0.0, 0.0, 1.0]), f.side) * v.active[:, None]
    force = force + (params.gain * np.einsum("ni,ni->n", f.ref - v.velocity, along))[:, None] * along
    axes[:, 0], axes[:, 1] = f.side, along
    axes = np.where(waiting[:, None, None], _HORIZONTAL, axes)
    force = np.where(waiting[:, None], params.gain * (f.ref - v.velocity) * _FLAT, force)
    return fly, np.where(fly[:, None, None], axes, 0.0), np.where(fly[:, None], force, 0.0)


_REJOINED = 0.2  # m, within this of FountainParams.rejoin a Passive agent is back with its group
_HORIZONTAL = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # the axes a waiting agent's flight sets


def _centroid(position: Vec, nbr_rel: Vec, seen: Mask) -> Vec:
    """The centroid ``(N,3)`` of each agent and the neighbours it sees."""
    g = seen.astype(np.float64)
    return position + np.einsum("nk,nki->ni", g, nbr_rel) / (g.sum(axis=1) + 1.0)[:, None]


# The Total force's terms that FountainParams' flight replaces on the axes it sets: those of
# flocking, not those that keep MAVs apart or off obstacles.
FLOCKING_TERMS = ("cohesion", "alignment", "following", "migration")


def without(force: Vec, axes: Vec) -> Vec:
    """``force`` ``(N,3)`` without its parts along ``axes`` ``(N,A,3)`` (orthogonal unit
    vectors, or zero)."""
    return force - np.einsum("na,nai->ni", np.einsum("ni,nai->na", force, axes), axes)
