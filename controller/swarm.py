"""The escape controller of a whole swarm at once: the same decisions as one
``EscapeController`` per agent, vectorised over agents for simulations at scale.

Every agent's inputs are padded to a common width with a boolean mask:
neighbours ``(N,K)``, predators ``(N,Q)``, obstacle points ``(N,P)``, predator
positions reported by Active messages ``(N,R)``. Frames and units as in
``controller.escape`` (world-aligned, metres, seconds); neighbour ids are integers.
``tests/controller/test_swarm.py`` holds the two implementations equal.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from types import SimpleNamespace

import numpy as np
from numpy.typing import NDArray

from controller import evasion, forces
from controller.change import (
    ChangeState,
    Seen,
    change_step,
    predicted_forces,
    predicted_step,
    remember,
    sight_of,
)
from controller.escape import MAX_REPORTED, EscapeMode
from controller.params import PassiveTrigger, SwarmParams

Vec = NDArray[np.float64]
Mask = NDArray[np.bool_]

NORMAL, ACTIVE, PASSIVE = 0, 1, 2
MODES = (EscapeMode.NORMAL, EscapeMode.ACTIVE, EscapeMode.PASSIVE)


@dataclass(frozen=True, eq=False)
class Padded:
    """Rows of variable length padded to ``(N, K, 3)`` with a ``(N, K)`` mask."""

    values: Vec
    mask: Mask

    def __post_init__(self) -> None:
        if self.values.ndim != 3 or self.values.shape[2] != 3 or self.mask.shape != self.values.shape[:2]:
            raise ValueError(f"Padded needs values (N,K,3) and mask (N,K), got {self.values.shape}, "
                             f"{self.mask.shape}")

    @staticmethod
    def empty(n: int) -> Padded:
        return Padded(np.zeros((n, 0, 3)), np.zeros((n, 0), dtype=bool))

    @staticmethod
    def from_rows(rows: list[Vec]) -> Padded:
        """Pad a list of ``(k_i, 3)`` arrays."""
        width = max((len(r) for r in rows), default=0)
        values = np.zeros((len(rows), width, 3))
        mask = np.zeros((len(rows), width), dtype=bool)
        for i, r in enumerate(rows):
            values[i, : len(r)] = r
            mask[i, : len(r)] = True
        return Padded(values, mask)


@dataclass(frozen=True, eq=False)
class SwarmObservation:
    """What every agent perceives at one control step."""

    position: Vec  # (N,3) own positions, world
    velocity: Vec  # (N,3) own velocities
    nbr_ids: NDArray[np.int64]  # (N,K) observed neighbours' ids (-1 in padding)
    nbr_rel: Vec  # (N,K,3) their positions relative to the agent
    nbr_vel: Vec  # (N,K,3) their velocities
    nbr_active_code: Mask  # (N,K) they show the active-mode LED code
    predators: Padded  # relative positions of predators the agent detects itself
    obstacles: Padded  # relative obstacle points
    reported: Padded  # world positions of predators in Active messages the agent received
    # (N,3) m/s^2, beyond the thesis: the migration term of a route (sim.scenario.RouteSpec),
    # added to the Total force of every mode; None: no route
    migration: Vec | None = None
    # (N,3) m/s: the agent's own velocity at the instant its neighbours' states were measured
    # (states sharing: sent, a latency ago), against which the change test (ChangeParams) reads
    # their relative motion; None: ``velocity``
    velocity_ref: Vec | None = None
    # 1/s: the route's gain, with which the change test's prediction (ChangeParams.predict)
    # works out a neighbour's Migration term from the agent's own
    migration_gain: float = 0.0

    @property
    def nbr_mask(self) -> Mask:
        return self.nbr_ids >= 0

    @cached_property
    def nbr_geometry(self) -> tuple[Vec, Vec]:
        """Distances ``(N,K)`` and unit vectors ``(N,K,3)`` to the neighbours, computed once
        for the mode transitions and the forces."""
        return forces.unit_vectors(self.nbr_rel)

    @cached_property
    def nbr_velocity_geometry(self) -> tuple[Vec, Vec]:
        """Speeds ``(N,K)`` and unit velocity vectors ``(N,K,3)`` of the neighbours, computed
        once for the velocity variance (4.8) and the Following force (4.5)."""
        return forces.unit_vectors(self.nbr_vel)


@dataclass
class SwarmMemory:
    """Per-agent memory between control steps (arrays over the N agents)."""

    mode: NDArray[np.int8]
    t_passive_start: Vec
    t_last_detection: Vec
    active_by_message: Mask
    last_predators: Padded  # world positions last seen within d_E2
    prev_ids: NDArray[np.int64]  # (N,K') neighbours of the last step
    prev_vel: Vec  # (N,K',3)
    t_prev: float | None = None
    change: ChangeState | None = None  # the change test's state (ChangeParams), aligned with prev_ids
    predator_track: evasion.PredatorTrack | None = None  # the predator's velocity (LateralParams)
    z_ref: Vec | None = None  # (N,) m, the altitudes level flight holds (LevelParams)
    alarm: evasion.Alarm | None = None  # where each Passive agent read the escape (AlarmParams)
    fountain: evasion.Fountain | None = None  # what each agent knows of the predator's line (FountainParams)
    history: tuple[Seen, ...] = ()  # the change test's prediction's last steps (change.remember)

    @staticmethod
    def initial(n: int) -> SwarmMemory:
        return SwarmMemory(
            mode=np.zeros(n, np.int8), t_passive_start=np.full(n, -np.inf),
            t_last_detection=np.full(n, -np.inf), active_by_message=np.zeros(n, bool),
            last_predators=Padded.empty(n), prev_ids=np.full((n, 0), -1, np.int64),
            prev_vel=np.zeros((n, 0, 3)))


@dataclass(frozen=True, eq=False)
class SwarmDecision:
    """The result of one control step for every agent."""

    desired_position: Vec  # (N,3)
    desired_velocity: Vec  # (N,3)
    mode: NDArray[np.int8]  # (N,) NORMAL / ACTIVE / PASSIVE
    predators: Padded  # world positions each agent escapes from (empty unless Active)
    force: dict[str, Vec] = field(default_factory=dict)  # each term (N,3)

    def modes(self) -> list[EscapeMode]:
        return [MODES[m] for m in self.mode]


_wsum = forces.weighted_sum


def _masked_sum(values: Vec, mask: Mask) -> Vec:
    return _wsum(mask.astype(np.float64), values)


def _mode_params(params: SwarmParams, mode: NDArray[np.int8]) -> tuple[object, object]:
    """Cohesion and separation parameters per agent, ``(N,1)`` arrays, by mode (Tables 4.1, 4.2)."""
    passive = (mode == PASSIVE)[:, None]
    if not passive.any():
        return params.normal.cohesion, params.normal.separation
    if params.passive is not None and passive.all():
        return params.passive.cohesion, params.passive.separation

    def pick(normal_obj, passive_obj):
        out = {}
        for name in normal_obj.__dataclass_fields__:
            a = getattr(normal_obj, name)
            b = getattr(passive_obj, name) if passive_obj is not None else a
            out[name] = np.where(passive, b, a)
        return SimpleNamespace(**out)

    pas = params.passive
    return (pick(params.normal.cohesion, pas.cohesion if pas else None),
            pick(params.normal.separation, pas.separation if pas else None))


def _nearest(p: Padded, origin: Vec, k: int) -> Padded:
    """Per row, the ``k`` masked entries nearest to ``origin`` ``(N,3)`` (in a stable order)."""
    if p.values.shape[1] <= k:
        return p
    dist = np.where(p.mask, forces.norm(p.values - origin[:, None, :]), np.inf)
    order = np.argsort(dist, axis=1, kind="stable")[:, :k]
    rows = np.arange(len(order))[:, None]
    return Padded(p.values[rows, order], p.mask[rows, order])


def _align(prev_ids: NDArray[np.int64], ids: NDArray[np.int64]) -> tuple[Mask, NDArray[np.int64]]:
    """Match each agent's current neighbours ``ids`` ``(N,K)`` with the same ids in its row of
    ``prev_ids`` ``(N,K')``: whether each was there ``(N,K)`` and its flat index into
    ``(N*K')`` arrays laid out like ``prev_ids`` (0 where not found)."""
    n, k = ids.shape
    if k == 0 or prev_ids.shape[1] == 0:
        return np.zeros((n, k), dtype=bool), np.zeros((n, k), np.int64)
    if prev_ids.shape == ids.shape and np.all((prev_ids == ids) | (prev_ids < 0) | (ids < 0)):
        # Every neighbour seen now and then sits in the same slot as last step.
        return (ids >= 0) & (prev_ids == ids), np.arange(n * k).reshape(n, k)
    top = int(max(ids.max(), prev_ids.max()))
    if top < 512:
        # Small id space: scatter last step's flat indices into an (agent, id) table, gather.
        rows = np.broadcast_to(np.arange(n)[:, None], prev_ids.shape)
        ok = prev_ids >= 0
        table = np.full((n, top + 1), -1, np.int64)
        table[rows[ok], prev_ids[ok]] = np.arange(prev_ids.size).reshape(prev_ids.shape)[ok]
        src = table[np.arange(n)[:, None], np.maximum(ids, 0)]
        found = (src >= 0) & (ids >= 0)
        return found, np.where(found, src, 0)
    # Sort (agent, id) keys of the last step and search the current ones.
    big = top + 2
    rows = np.arange(n)[:, None]
    prev_key = np.where(prev_ids >= 0, rows * big + prev_ids, -1).ravel()
    order = np.argsort(prev_key)
    sorted_keys = prev_key[order]
    key = (rows * big + ids).ravel()
    pos = np.clip(np.searchsorted(sorted_keys, key), 0, len(sorted_keys) - 1)
    found = (sorted_keys[pos] == key) & (ids.ravel() >= 0)
    return found.reshape(n, k), np.where(found, order[pos], 0).reshape(n, k)


def _velocity_evidence(obs: SwarmObservation, mem: SwarmMemory, near: Mask, delta_th: float,
                       min_speed: float = 0.0) -> Mask:
    """Per pair ``(N,K)``: delta (4.8) above delta_TH for a neighbour within r_B seen at the
    last step too."""
    found, src = _align(mem.prev_ids, obs.nbr_ids)
    if not found.any():
        return found
    prev_v = mem.prev_vel.reshape(-1, 3)[src]
    now = obs.nbr_vel
    speed_now, speed_prev = obs.nbr_velocity_geometry[0], forces.norm(prev_v)
    num = forces.norm(now - prev_v)
    den = speed_now + speed_prev
    delta = np.divide(num, den, out=np.zeros_like(num), where=den > 0)  # (4.8)
    evidence = found & near & (delta > delta_th)
    if min_speed > 0:
        evidence &= np.maximum(speed_now, speed_prev) > min_speed
    return evidence


def _seen(obs: SwarmObservation) -> Seen:
    """What the change test's prediction keeps of an observation (``change.Seen``), copied."""
    own = obs.velocity if obs.velocity_ref is None else obs.velocity_ref
    mig = None if obs.migration is None else (obs.migration.copy(), obs.velocity.copy())
    return Seen(obs.position.copy(), own.copy(), obs.nbr_ids.copy(), obs.nbr_rel.copy(), obs.nbr_vel.copy(),
                mig)


def _change_update(obs: SwarmObservation, mem: SwarmMemory, t: float, params: SwarmParams) -> ChangeState:
    """The change test (controller.change) of every agent's neighbours, aligned with ``obs.nbr_ids``."""
    change = params.escape.change
    assert change is not None
    dt = 0.0 if mem.t_prev is None else t - mem.t_prev
    own = obs.velocity if obs.velocity_ref is None else obs.velocity_ref
    found, src = _align(mem.prev_ids, obs.nbr_ids)
    prev = mem.change  # laid out like mem.prev_ids
    if prev is None or not found.any():
        prev = ChangeState.fresh(np.zeros(obs.nbr_vel.shape))
    else:
        prev = prev.reshape(-1)[src]
    if change.predict is None:
        return change_step(prev, found, obs.nbr_vel - own[:, None, :], dt, change)
    sight, migration = sight_of(mem.history, _seen(obs), change)
    force, view = predicted_forces(obs.nbr_ids, obs.nbr_rel, obs.nbr_vel, sight, params, migration,
                                   obs.migration_gain)
    return predicted_step(prev, found, obs.nbr_vel, force, view, dt, change)


class SwarmController:
    """``EscapeController`` for N agents at once (same decisions, vectorised)."""

    def __init__(self, n: int, params: SwarmParams, communication: bool = False) -> None:
        self.n = n
        self.params = params
        self.communication = communication
        self.memory = SwarmMemory.initial(n)
        self._mode_cache: tuple[NDArray[np.int8], tuple[object, object]] | None = None
        self._near: tuple[SwarmObservation, Mask] | None = None  # near() of the last observation

    def _transition(self, obs: SwarmObservation, t: float) -> Padded:
        """Sections 4.4 and 4.5 for every agent; returns the predators to escape from (world)."""
        esc = self.params.escape
        assert esc is not None
        mem = self.memory
        own = obs.position[:, None, :]
        pred_world = obs.predators.values + own
        dist = np.where(obs.predators.mask, forces.norm(obs.predators.values), np.inf)
        seen = obs.predators.mask & (dist < esc.d_e2)
        any_seen = seen.any(axis=1)
        any_pred = obs.predators.mask.any(axis=1)
        width = max(pred_world.shape[1], mem.last_predators.values.shape[1])

        def widen(p: Padded) -> Padded:
            pad = width - p.values.shape[1]
            if pad == 0:
                return p
            return Padded(np.pad(p.values, ((0, 0), (0, pad), (0, 0))),
                          np.pad(p.mask, ((0, 0), (0, pad))))

        seen_p = widen(Padded(pred_world, seen))
        last_p = widen(mem.last_predators)
        new_last = Padded(np.where(any_seen[:, None, None], seen_p.values, last_p.values),
                          np.where(any_seen[:, None], seen_p.mask, last_p.mask))
        t_last = np.where(any_seen, t, mem.t_last_detection)

        change = _change_update(obs, mem, t, self.params) if esc.change is not None else None
        alarm = mem.alarm if mem.alarm is not None or esc.alarm is None else evasion.Alarm.empty(self.n)
        fountain = mem.fountain if mem.fountain is not None or esc.fountain is None \
            else evasion.Fountain.empty(self.n)
        mode = mem.mode.copy()
        start = mem.t_passive_start.copy()
        by_msg = np.zeros(self.n, dtype=bool)
        decided = np.zeros(self.n, dtype=bool)
        out_vals = np.zeros((self.n, max(width, obs.reported.values.shape[1]), 3))
        out_mask = np.zeros(out_vals.shape[:2], dtype=bool)

        def assign(sel: Mask, new_mode: int, src: Padded | None = None) -> None:
            nonlocal decided
            sel = sel & ~decided
            mode[sel] = new_mode
            if src is not None:
                w = src.values.shape[1]
                out_vals[sel, :w] = src.values[sel]
                out_mask[sel, :w] = src.mask[sel]
            decided |= sel

        trigger = np.any(dist < esc.d_e1, axis=1)  # 4.4.1
        if esc.guard is not None:  # beyond the thesis: a predator near a neighbour (EscapeParams.guard)
            trigger |= evasion.guarding(obs.predators.values, seen, obs.nbr_rel, self.near(obs), esc.guard)
        assign(trigger, ACTIVE, seen_p)
        own_active = (mem.mode == ACTIVE) & ~mem.active_by_message
        assign(own_active & any_seen, ACTIVE, seen_p)  # 4.4.3, still in sight within d_E2
        assign(own_active & ~any_pred & (t - mem.t_last_detection <= esc.t_nd), ACTIVE, last_p)
        if self.communication:  # 4.5
            rep = obs.reported
            rep_any = rep.mask.any(axis=1)
            near = rep.mask & (forces.norm(rep.values - own) < esc.d_e2)
            near_sel = rep_any & near.any(axis=1) & ~decided
            by_msg |= near_sel
            assign(near_sel, ACTIVE, _nearest(Padded(rep.values, near), obs.position, MAX_REPORTED))
            passive_sel = rep_any & ~decided
            start = np.where(passive_sel & (mem.mode != PASSIVE), t, start)
            assign(passive_sel, PASSIVE)
            assign(np.ones(self.n, dtype=bool), NORMAL)
        else:  # 4.4.2, 4.4.3
            was_passive = mem.mode == PASSIVE
            # beyond the thesis (FountainParams): back with its group after the escape, Tmr ends too
            over = fountain.over if fountain is not None else np.zeros(self.n, dtype=bool)
            assign(was_passive & (t - mem.t_passive_start < esc.t_esc) & ~over, PASSIVE)
            assign(was_passive, NORMAL)
            near_nb = self.near(obs)
            if esc.passive_trigger is PassiveTrigger.LED_CODE:
                pairs = obs.nbr_active_code & obs.nbr_mask
            elif esc.passive_trigger is PassiveTrigger.VELOCITY:
                pairs = _velocity_evidence(obs, mem, near_nb, esc.delta_th, esc.delta_min_speed)
            else:
                pairs = np.zeros(obs.nbr_mask.shape, dtype=bool)
            if change is not None:  # beyond the thesis: besides the trigger (ChangeParams)
                pairs = pairs | (near_nb & (change.g > esc.change.threshold))
            evidence = np.any(pairs, axis=1)
            if alarm is not None:  # beyond the thesis (AlarmParams): with Tmr
                alarm = evasion.alarm_start(alarm, obs.position, obs.nbr_rel, obs.nbr_mask, pairs,
                                            evidence & ~decided, t)
            if fountain is not None:  # beyond the thesis (FountainParams): with Tmr
                fountain = evasion.fountain_read(fountain, evidence & ~decided, obs.position, obs.velocity,
                                                 obs.nbr_ids, obs.nbr_rel, pairs, t, esc.fountain.against)
            start = np.where(evidence & ~decided, t, start)
            assign(evidence, PASSIVE)
            assign(np.ones(self.n, dtype=bool), NORMAL)

        if alarm is not None:
            alarm = replace(alarm, on=alarm.on & (mode == PASSIVE))
        self.memory = SwarmMemory(mode=mode, t_passive_start=start, t_last_detection=t_last,
                                  active_by_message=by_msg, last_predators=new_last,
                                  prev_ids=obs.nbr_ids.copy(), prev_vel=obs.nbr_vel.copy(),
                                  t_prev=mem.t_prev, change=change, predator_track=mem.predator_track,
                                  z_ref=mem.z_ref, alarm=alarm, fountain=fountain,
                                  history=self._history(obs, mem))
        return Padded(out_vals, out_mask & (mode == ACTIVE)[:, None])

    def _history(self, obs: SwarmObservation, mem: SwarmMemory) -> tuple[Seen, ...]:
        """The steps the change test's prediction keeps, this one added (none without it)."""
        esc = self.params.escape
        if esc is None or esc.change is None or esc.change.predict is None:
            return ()
        return remember(mem.history, _seen(obs), esc.change)

    def near(self, obs: SwarmObservation) -> Mask:
        """The neighbours that count ``(N,K)``: within r_B (section 2.1), with
        ``params.neighbourhood`` only the k nearest of them (``forces.neighbourhood``)."""
        if self._near is not None and self._near[0] is obs:  # the transitions' and the forces'
            return self._near[1]
        hood = self.params.neighbourhood
        near = forces.near_batch(obs.nbr_geometry[0], obs.nbr_mask, self.params.r_b,
                                 hood.k if hood is not None else None)
        self._near = (obs, near)
        return near

    def forces(self, obs: SwarmObservation, mode: NDArray[np.int8], predators: Padded,
               inferred: tuple[Vec, Vec, Mask] | None = None,
               fountain: tuple[Mask, Vec, Vec] | None = None) -> dict[str, Vec]:
        """Each term of the Total force (2.26), (4.4), (4.7) for every agent, ``(N,3)``.

        ``inferred``: the predators Passive agents infer (``evasion.Alarm.threat``: world
        positions ``(N,3)``, velocities ``(N,3)``, where there is one ``(N,)``)."""
        p = self.params
        n = self.n
        # Modes change rarely from step to step: reuse the last per-agent parameter arrays.
        cached = self._mode_cache
        if cached is not None and np.array_equal(cached[0], mode):
            coh, sep = cached[1]
        else:
            coh, sep = _mode_params(p, mode)
            self._mode_cache = (mode.copy(), (coh, sep))
        dist, unit = obs.nbr_geometry
        near = self.near(obs)
        count = near.sum(axis=1)
        inv_count = np.where(count > 0, 1.0 / np.maximum(count, 1), 0.0)[:, None]
        mean_sep = p.neighbourhood is not None and p.neighbourhood.mean_separation
        f_c, f_s, f_a = forces.boids_batch(dist, unit, near, obs.nbr_vel, coh, sep, p.alignment_k_a, mean_sep,
                                           inv_count)
        f_e = np.zeros((n, 3))
        group = None  # the neighbours' mean offset: the side of the lateral escape and of the alarm
        if p.escape is not None and (p.escape.lateral is not None or inferred is not None):
            group = _wsum(near.astype(np.float64), obs.nbr_rel) * inv_count
        if p.escape is not None and predators.values.shape[1] and predators.mask.any():
            rel = predators.values - obs.position[:, None, :]
            d_e, u_e = forces.unit_vectors(rel)
            eps = forces.escape_gain(d_e, p.escape.force)
            cnt = predators.mask.sum(axis=1)
            away = -u_e  # (4.1)
            track = self.memory.predator_track
            if p.escape.lateral is not None and track is not None:  # beyond the thesis (LateralParams)
                vel, ok = track.velocity(p.escape.lateral)
                away = evasion.escape_directions(rel, vel, ok, group, p.escape.lateral, track.side)
            f_e = _masked_sum(eps[..., None] * away, predators.mask) / np.where(cnt > 0, cnt, 1)[:, None]
        f_e = np.where((mode == ACTIVE)[:, None], f_e, 0.0)
        if fountain is not None:  # beyond the thesis (FountainParams): the flight off the predator's line
            f_e = np.where(fountain[0][:, None], fountain[2], f_e)
        if inferred is not None:  # beyond the thesis: the alarm of Passive agents (AlarmParams)
            f_alarm = evasion.alarm_escape(inferred, obs.position, group, p.escape)
            f_e = np.where((mode == PASSIVE)[:, None], f_alarm, f_e)
        f_o = np.zeros((n, 3))
        if p.obstacle is not None and obs.obstacles.values.shape[1]:
            po = p.obstacle
            pts, m = obs.obstacles.values, obs.obstacles.mask
            d_o, u_o = forces.unit_vectors(pts)
            p_o2 = np.where(d_o > po.r_o + po.l_min, d_o - po.r_o, po.l_min)  # (2.19)
            inv = np.where(p_o2 < po.d_o_max, 1.0 / np.sqrt(p_o2) - 1.0 / np.sqrt(po.d_o_max), 0.0)
            v_pu = forces.slide_directions(u_o, d_o, obs.velocity, f_e, po)  # (2.20)-(2.22)
            w = np.where(m, inv, 0.0)
            cnt = m.sum(axis=1)
            # (2.17) and (2.22) summed over the points with their gains as weights, then (2.25).
            f_o = (-po.k_o1 * _wsum(w, u_o) + po.k_o2 * _wsum(np.where(d_o > 0, w, 0.0), v_pu)) \
                / np.where(cnt > 0, cnt, 1.0)[:, None]
        f_f = np.zeros((n, 3))
        if p.following is not None and (mode == PASSIVE).any():
            speed, u_v = obs.nbr_velocity_geometry
            fp = p.following
            eps = fp.k_f * np.log(fp.k_v * speed + fp.d_f)  # (4.6)
            f_f = _masked_sum(eps[..., None] * u_v, near) * inv_count  # (4.5)
            f_f = np.where((mode == PASSIVE)[:, None], f_f, 0.0)
            if inferred is not None:  # AlarmParams.following: Following while the alarm holds
                f_f = np.where(inferred[2][:, None], p.escape.alarm.following * f_f, f_f)
        terms = {"cohesion": f_c, "separation": f_s, "alignment": f_a, "obstacle": f_o,
                 "escape": f_e, "following": f_f}
        if obs.migration is not None:
            terms["migration"] = obs.migration
        if p.braking is not None:  # beyond the thesis (params.BrakingParams)
            excess = forces.excess_batch(dist, unit, near, obs.nbr_vel - obs.velocity[:, None, :], p.braking)
            terms["braking"] = forces.braking_from_excess(excess, unit, p.braking)
            if p.braking.obstacle_yield and f_o.any():
                terms["obstacle"] = forces.obstacle_yield(f_o, obs.velocity, dist, unit, excess)
        if fountain is not None:  # FountainParams: on the axes the flight sets, the flight alone
            for name in evasion.FLOCKING_TERMS:
                if name in terms:
                    terms[name] = evasion.without(terms[name], fountain[1])
        return terms

    def _fountain_view(self, obs: SwarmObservation, mode: NDArray[np.int8], predators: Padded,
                       t: float) -> evasion.FountainView:
        """This step's inputs to FountainParams' lines and flight (``evasion.FountainView``)."""
        shown = mode == PASSIVE
        if self.params.escape.passive_trigger is PassiveTrigger.LED_CODE:
            shown &= np.any(obs.nbr_active_code & obs.nbr_mask, axis=1)
        nearest, has = evasion.nearest(predators.values - obs.position[:, None, :], predators.mask)
        return evasion.FountainView(t, obs.position, obs.velocity, obs.nbr_ids, obs.nbr_rel, obs.nbr_vel,
                                    obs.nbr_mask, (mode == ACTIVE) & has, mode == PASSIVE, shown,
                                    nearest + obs.position)

    def step(self, obs: SwarmObservation, t: float, escape_enabled: bool = True) -> SwarmDecision:
        """One control step of every agent at time ``t`` (s).

        With ``escape_enabled`` False the agents fly Boids alone (Normal mode) but keep
        remembering their neighbours' velocities: a swarm starting from rest would
        otherwise read its own take-off as an escape (delta of (4.8) is 1 from rest).
        """
        t_prev = self.memory.t_prev
        if t_prev is not None and t < t_prev:
            raise ValueError(f"control step at t={t} s is earlier than the last one ({t_prev} s)")
        lateral = self.params.escape.lateral if self.params.escape is not None else None
        if lateral is not None:
            reported = obs.reported if self.communication else Padded.empty(self.n)
            self.memory.predator_track = evasion.observe(
                self.memory.predator_track, obs.position, obs.predators.values, obs.predators.mask,
                reported.values, reported.mask, t, lateral)
        if self.params.has_escape and escape_enabled:
            predators = self._transition(obs, t)
        else:
            predators = Padded.empty(self.n)
            esc = self.params.escape
            if esc is not None and esc.change is not None:
                self.memory.change = _change_update(obs, self.memory, t, self.params)
            self.memory.prev_ids = obs.nbr_ids.copy()
            self.memory.prev_vel = obs.nbr_vel.copy()
            self.memory.history = self._history(obs, self.memory)
        mode = self.memory.mode
        fountain = None
        if self.memory.fountain is not None:  # beyond the thesis (FountainParams)
            view = self._fountain_view(obs, mode, predators, t)
            lines = evasion.fountain_update(self.memory.fountain, view, self.params.escape.fountain)
            self.memory.fountain = lines
            fly, axes, force = evasion.fountain_flight(lines, view, self.params.escape.fountain)
            if fly.any():
                fountain = (fly, axes, force)
        alarm = self.memory.alarm
        inferred = None
        if alarm is not None and alarm.on.any():
            inferred = alarm.threat(t, obs.position, self.params.escape.alarm)
        terms = self.forces(obs, mode, predators, inferred, fountain)
        if lateral is not None and lateral.commit_margin is not None:
            self.memory.predator_track = evasion.commit(self.memory.predator_track, terms["escape"],
                                                        mode == ACTIVE, lateral)
        total = sum(terms.values())
        if self.params.level is not None:  # beyond the thesis (params.LevelParams)
            if self.memory.z_ref is None:
                self.memory.z_ref = obs.position[:, 2].copy()
            terms["level"] = forces.level(total, terms["obstacle"], obs.position[:, 2], self.memory.z_ref,
                                          obs.velocity[:, 2], self.params.level)
            total = total + terms["level"]
        dt = 0.0 if t_prev is None else t - t_prev
        self.memory.t_prev = t
        v_new = obs.velocity + total * dt  # (2.29)
        p_new = obs.position + obs.velocity * dt + 0.5 * total * dt**2  # (2.32)
        return SwarmDecision(desired_position=p_new, desired_velocity=v_new, mode=mode.copy(),
                             predators=predators, force=terms)
