"""Escape behaviour of one agent (thesis chapter 4): modes, transitions, total force.

Frames and units: every position is in one world-aligned frame (x, y horizontal,
z up) in metres; ``own.position`` is the agent's position in that frame, the
neighbours' and predators' ``rel_pos`` are relative to it (``p_i - p_A``);
velocities in m/s; times in s.

The pure functions (``next_mode``, ``total_force``, ``desired_position``) hold the
algorithm; ``EscapeController`` is the thin stateful wrapper that keeps the memory
between control steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
from controller.obstacles import nearest_per_cluster
from controller.params import PassiveTrigger, SwarmParams

Vec = NDArray[np.float64]

MAX_REPORTED = 4  # reported predator positions an agent escapes from: the nearest ones


class EscapeMode(str, Enum):
    """The three escape modes of chapter 4."""

    NORMAL = "normal"
    ACTIVE = "active"
    PASSIVE = "passive"


class LedCode(str, Enum):
    """Which blink code an agent shows: its identity, or the active-mode code f_AM (4.4.2)."""

    IDENTITY = "identity"
    ACTIVE = "active"


@dataclass(frozen=True)
class AgentState:
    """The agent's own state in the world frame."""

    position: Vec  # (3,) m
    velocity: Vec  # (3,) m/s

    def __post_init__(self) -> None:
        for name in ("position", "velocity"):
            value = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if value.shape != (3,):
                raise ValueError(f"AgentState.{name} must have shape (3,), got {value.shape}")
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class Neighbours:
    """A batch of observed swarm members: one row each."""

    ids: NDArray[np.int64]  # (n,)
    rel_pos: Vec  # (n, 3) m, relative to the agent
    velocity: Vec  # (n, 3) m/s, world frame (from the tracker or states sharing)
    active_code: NDArray[np.bool_] | None = None  # (n,) shows the active-mode LED code

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        n = len(ids)
        rel = forces.as_points(self.rel_pos, "Neighbours.rel_pos")
        vel = forces.as_points(self.velocity, "Neighbours.velocity")
        code = (np.zeros(n, dtype=bool) if self.active_code is None
                else np.asarray(self.active_code, dtype=bool).reshape(-1))
        if len(rel) != n or len(vel) != n or len(code) != n:
            raise ValueError(
                f"Neighbours fields disagree in length: ids {n}, rel_pos {len(rel)}, "
                f"velocity {len(vel)}, active_code {len(code)}"
            )
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "rel_pos", rel)
        object.__setattr__(self, "velocity", vel)
        object.__setattr__(self, "active_code", code)

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, mask: NDArray[np.bool_] | slice) -> Neighbours:
        return Neighbours(self.ids[mask], self.rel_pos[mask], self.velocity[mask],
                          self.active_code[mask])

    @staticmethod
    def empty() -> Neighbours:
        """No neighbours."""
        return Neighbours(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)))


@dataclass(frozen=True)
class Message:
    """Escape state broadcast by one agent (the thesis' Communication, section 4.5)."""

    sender: int
    t: float  # s, when it was sent
    mode: EscapeMode
    predators: Vec = field(default_factory=lambda: np.zeros((0, 3)))  # (n,3) world positions

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", EscapeMode(self.mode))
        object.__setattr__(self, "predators", forces.as_points(self.predators, "Message.predators"))


@dataclass(frozen=True)
class EscapeMemory:
    """What an agent remembers between control steps."""

    mode: EscapeMode = EscapeMode.NORMAL
    t_passive_start: float = -np.inf  # s, start of the passive timer Tmr (4.4.2)
    t_last_detection: float = -np.inf  # s, last own sighting of a predator within d_E2
    previous_velocity: dict[int, Vec] = field(default_factory=dict)  # for delta (4.8)
    active_by_message: bool = False  # Active because a message reported a predator (4.5)
    last_predators: Vec = field(default_factory=lambda: np.zeros((0, 3)))  # (n,3) world, m
    change: dict[int, ChangeState] = field(default_factory=dict)  # the change test, per neighbour
    t_previous: float | None = None  # s, the last step's time
    predator_track: evasion.PredatorTrack | None = None  # the predator's velocity (LateralParams)
    z_ref: float | None = None  # m, the altitude level flight holds (LevelParams)
    alarm: evasion.Alarm | None = None  # where the agent read the escape, while Passive (AlarmParams)
    fountain: evasion.Fountain | None = None  # what it knows of the predator's line (FountainParams)
    history: tuple[Seen, ...] = ()  # the change test's prediction's last steps (change.remember)


@dataclass(frozen=True)
class Observation:
    """Everything one control step sees."""

    own: AgentState
    neighbours: Neighbours
    predators: Vec  # (n,3) m, predators detected by the agent itself, relative to it
    obstacle_points: Vec  # (n,3) m, relative to the agent
    messages: tuple[Message, ...] = ()
    # (3,) m/s: own velocity when the neighbours were measured (SwarmObservation.velocity_ref)
    velocity_ref: Vec | None = None


@dataclass(frozen=True)
class ForceBreakdown:
    """The terms of the Total force (2.26), (4.4), (4.7), each ``(3,)``."""

    cohesion: Vec
    separation: Vec
    alignment: Vec
    obstacle: Vec
    escape: Vec
    following: Vec
    braking: Vec = field(default_factory=lambda: np.zeros(3))  # beyond the thesis (BrakingParams)
    level: Vec = field(default_factory=lambda: np.zeros(3))  # beyond the thesis (LevelParams)

    @property
    def total(self) -> Vec:
        """F_T: the sum of the terms."""
        return (self.cohesion + self.separation + self.alignment + self.obstacle
                + self.escape + self.following + self.braking + self.level)


@dataclass(frozen=True)
class Decision:
    """The result of one control step."""

    desired_position: Vec  # (3,) m, for the position controller (2.32)
    desired_velocity: Vec  # (3,) m/s, v' of (2.29)
    mode: EscapeMode
    led_code: LedCode
    message: Message
    forces: ForceBreakdown
    predators: Vec  # (n,3) world positions of the predators the escape force used


def velocity_variance(v_now: ArrayLike, v_prev: ArrayLike) -> Vec:
    """The thesis' velocity variance delta (4.8) per row of ``(n,3)`` velocities; 0 at rest."""
    now = forces.as_points(v_now, "v_now")
    prev = forces.as_points(v_prev, "v_prev")
    num = np.linalg.norm(now - prev, axis=1)
    den = np.linalg.norm(now, axis=1) + np.linalg.norm(prev, axis=1)
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0.0)  # (4.8)


def _seen(obs: Observation, own_velocity: Vec) -> Seen:
    """What the change test's prediction keeps of an observation (``change.Seen``, one row)."""
    nb = obs.neighbours
    return Seen(obs.own.position.copy()[None], np.array(own_velocity, float)[None], nb.ids[None],
                nb.rel_pos[None], nb.velocity[None])


def _change_memory(memory: EscapeMemory, obs: Observation, own_velocity: Vec, t: float,
                   params: SwarmParams) -> dict[int, ChangeState]:
    """One step of the change test (controller.change) for each neighbour seen now."""
    nb = obs.neighbours
    change = params.escape.change
    if len(nb) == 0:
        return {}
    ids = [int(i) for i in nb.ids]
    blank = ChangeState.fresh(np.zeros(3))
    rows = [memory.change.get(i, blank) for i in ids]
    prev = ChangeState.stack(rows)
    known = np.array([i in memory.change for i in ids])
    dt = 0.0 if memory.t_previous is None else t - memory.t_previous
    if change.predict is None:
        new = change_step(prev, known, nb.velocity - own_velocity, dt, change)
    else:
        sight, _ = sight_of(memory.history, _seen(obs, own_velocity), change)
        force, view = predicted_forces(nb.ids[None], nb.rel_pos[None], nb.velocity[None], sight, params)
        new = predicted_step(prev, known, nb.velocity, force[0], view[0], dt, change)
    return {i: new[k] for k, i in enumerate(ids)}


def _k(params: SwarmParams) -> int | None:
    """The topological neighbourhood's k (``NeighbourhoodParams``), None for the thesis' r_B."""
    return params.neighbourhood.k if params.neighbourhood is not None else None


def _passive_evidence(memory: EscapeMemory, nb: Neighbours, params: SwarmParams,
                      change: dict[int, ChangeState]) -> NDArray[np.bool_]:
    """Section 4.4.2: the neighbours whose behaviour reveals a predator, ``(n,)``.

    The active-mode LED code counts from any MAV the agent sees; the velocity variance
    delta (4.8) is computed for the neighbours within r_B, and so is the change test
    (``change``: this step's state, beyond the thesis).
    """
    esc = params.escape
    assert esc is not None
    near = forces.neighbourhood(nb.rel_pos, params.r_b, _k(params))
    showing = np.zeros(len(nb), dtype=bool)
    if esc.change is not None:  # beyond the thesis: besides the trigger (ChangeParams)
        showing |= near & np.array([change[int(nid)].g > esc.change.threshold for nid in nb.ids], bool)
    if esc.passive_trigger is PassiveTrigger.LED_CODE:
        return showing | nb.active_code
    if esc.passive_trigger is PassiveTrigger.CHANGE:
        return showing
    known = np.array([bool(near[i]) and int(nid) in memory.previous_velocity for i, nid in enumerate(nb.ids)],
                     bool)
    if not known.any():
        return showing
    prev = np.stack([memory.previous_velocity[int(nb.ids[i])] for i in np.flatnonzero(known)])
    now = nb.velocity[known]
    delta = velocity_variance(now, prev)
    moving = np.maximum(np.linalg.norm(now, axis=1), np.linalg.norm(prev, axis=1)) > esc.delta_min_speed
    showing[known] |= (delta > esc.delta_th) & (moving | (esc.delta_min_speed == 0))
    return showing


def next_mode(memory: EscapeMemory, obs: Observation, t: float, params: SwarmParams,
              communication: bool) -> tuple[EscapeMemory, Vec]:
    """One transition of the escape state machine (sections 4.4 and 4.5).

    Returns the new memory and the ``(n,3)`` world positions of the predators that
    the Escape force must avoid (empty unless the new mode is Active).
    """
    esc = params.escape
    if esc is None:
        raise ValueError("these parameters have no escape behaviour (Boids alone)")
    own_pos = obs.own.position
    dist = np.linalg.norm(obs.predators, axis=1)
    seen = obs.predators[dist < esc.d_e2]
    t_last = t if len(seen) else memory.t_last_detection
    last_predators = seen + own_pos if len(seen) else memory.last_predators
    prev_vel = {int(i): v.copy() for i, v in zip(obs.neighbours.ids, obs.neighbours.velocity)}
    own_ref = obs.own.velocity if obs.velocity_ref is None else obs.velocity_ref
    change = _change_memory(memory, obs, own_ref, t, params) if esc.change is not None else {}
    history: tuple[Seen, ...] = ()
    if esc.change is not None and esc.change.predict is not None:
        history = remember(memory.history, _seen(obs, own_ref), esc.change)
    fountain = None
    if esc.fountain is not None:  # beyond the thesis (FountainParams), kept by fountain_update
        fountain = memory.fountain if memory.fountain is not None else evasion.Fountain.empty(1)
    base = replace(memory, t_last_detection=t_last, previous_velocity=prev_vel,
                   active_by_message=False, last_predators=last_predators, change=change, t_previous=t,
                   alarm=None, fountain=fountain, history=history)

    # 4.4.1: a predator within d_E1 makes the agent Active whatever its mode; beyond the
    # thesis (EscapeParams.guard), also one within d_E2 that is near a neighbour.
    nb = obs.neighbours
    if np.any(dist < esc.d_e1) or (esc.guard is not None and evasion.guarding(
            obs.predators[None], (dist < esc.d_e2)[None], nb.rel_pos[None],
            forces.neighbourhood(nb.rel_pos, params.r_b, _k(params))[None], esc.guard)[0]):
        return replace(base, mode=EscapeMode.ACTIVE), seen + own_pos
    # 4.4.3: an Active agent stays Active while it sees the predator within d_E2, and
    # for t_nd after it lost sight of it (escaping from where it last saw it).
    own_active = memory.mode is EscapeMode.ACTIVE and not memory.active_by_message
    if own_active and len(seen):
        return replace(base, mode=EscapeMode.ACTIVE), seen + own_pos
    if own_active and len(obs.predators) == 0 and t - memory.t_last_detection <= esc.t_nd:
        return replace(base, mode=EscapeMode.ACTIVE), memory.last_predators

    if communication:
        # 4.5: without an own detection the messages decide. A message reporting
        # Active with a predator makes the agent Active when that predator is within
        # d_E2 of it, else Passive; when no message reports Active, Normal (passive
        # agents do not hold each other passive).
        reported = [m.predators for m in obs.messages
                    if m.mode is EscapeMode.ACTIVE and len(m.predators)]
        if reported:
            predators = np.concatenate(reported)
            dist_rep = np.linalg.norm(predators - own_pos, axis=1)
            order = np.argsort(dist_rep, kind="stable")
            order = order[dist_rep[order] < esc.d_e2][:MAX_REPORTED]
            near = predators[order]
            if len(near):
                return replace(base, mode=EscapeMode.ACTIVE, active_by_message=True), near
            mode = EscapeMode.PASSIVE
            start = t if memory.mode is not EscapeMode.PASSIVE else memory.t_passive_start
            return replace(base, mode=mode, t_passive_start=start), np.zeros((0, 3))
        return replace(base, mode=EscapeMode.NORMAL), np.zeros((0, 3))

    # 4.4.3: Passive ends when the timer Tmr has run for t_esc (beyond the thesis, FountainParams:
    # or once the agent is back with its group after the escape).
    if memory.mode is EscapeMode.PASSIVE:
        if t - memory.t_passive_start < esc.t_esc and not (fountain is not None and fountain.over[0]):
            return replace(base, mode=EscapeMode.PASSIVE, alarm=memory.alarm), np.zeros((0, 3))
        return replace(base, mode=EscapeMode.NORMAL), np.zeros((0, 3))
    # 4.4.2: a Normal agent (or one whose Active mode just ended) turns Passive on a
    # neighbour's velocity variance or active-mode LED code, and starts Tmr.
    showing = _passive_evidence(memory, obs.neighbours, params, base.change)
    if showing.any():
        alarm = None
        if esc.alarm is not None:  # beyond the thesis (AlarmParams): with Tmr
            alarm = evasion.alarm_start(memory.alarm or evasion.Alarm.empty(1), own_pos[None],
                                        nb.rel_pos[None], np.ones((1, len(nb)), bool), showing[None],
                                        np.array([True]), t)
        if fountain is not None:  # beyond the thesis (FountainParams): with Tmr
            fountain = evasion.fountain_read(fountain, np.array([True]), own_pos[None],
                                             obs.own.velocity[None], nb.ids[None], nb.rel_pos[None],
                                             showing[None], t, esc.fountain.against)
        return replace(base, mode=EscapeMode.PASSIVE, t_passive_start=t, alarm=alarm, fountain=fountain), \
            np.zeros((0, 3))
    return replace(base, mode=EscapeMode.NORMAL), np.zeros((0, 3))


@dataclass(frozen=True)
class ObstacleClustering:
    """Cluster laser points into obstacles before (2.25): one beta-agent per obstacle."""

    link: float = 0.5  # m, largest gap inside one obstacle
    relative_link: float = 0.05  # extra gap per metre of range (scan points spread with range)


def total_force(mode: EscapeMode, obs: Observation, predators_world: Vec,
                params: SwarmParams, clustering: ObstacleClustering | None = None,
                track: evasion.PredatorTrack | None = None,
                inferred: tuple[Vec, Vec, NDArray[np.bool_]] | None = None,
                fountain: tuple[Vec, Vec] | None = None) -> ForceBreakdown:
    """The Total force of a mode: (2.26) Normal, (4.4) Active, (4.7) Passive.

    Only neighbours within r_B count (section 2.1), with ``params.neighbourhood`` only the k
    nearest of them. With ``clustering`` the obstacle
    points are first reduced to the nearest point of each obstacle (beyond the thesis).
    With ``params.escape.lateral`` and the agent's predator ``track`` (one row) the Escape
    force takes the direction of ``controller.evasion`` instead of (4.1)'s. A Passive agent
    with the predator it ``inferred`` (``evasion.Alarm.threat``, one row; AlarmParams) flees
    from it with the Escape force. An agent that flies off the predator's line (``fountain``:
    the axes ``(2,3)`` and the force ``(3,)`` of ``evasion.fountain_flight``; FountainParams)
    takes that force as its Escape force, and its flocking terms act off those axes only.
    """
    nb = obs.neighbours[forces.neighbourhood(obs.neighbours.rel_pos, params.r_b, _k(params))]
    zero = np.zeros(3)
    mode_params = params.passive if mode is EscapeMode.PASSIVE else params.normal
    assert mode_params is not None
    points = obs.obstacle_points
    if clustering is not None:
        points = nearest_per_cluster(points, clustering.link, clustering.relative_link)
    f_e = zero
    # the neighbours' mean offset: the side of the lateral escape and of the alarm
    group = nb.rel_pos.mean(axis=0, keepdims=True) if len(nb) else np.zeros((1, 3))
    if mode is EscapeMode.ACTIVE and len(predators_world):
        assert params.escape is not None
        rel = predators_world - obs.own.position
        lateral = params.escape.lateral
        away = None  # (4.1)
        if lateral is not None and track is not None:  # beyond the thesis: LateralParams' direction
            vel, ok = track.velocity(lateral)
            away = evasion.escape_directions(rel[None], vel, ok, group, lateral, track.side)[0]
        f_e = forces.escape(rel, params.escape.force, away)
    if mode is EscapeMode.PASSIVE and inferred is not None:  # beyond the thesis (AlarmParams)
        assert params.escape is not None
        f_e = evasion.alarm_escape(inferred, obs.own.position[None], group, params.escape)[0]
    if fountain is not None:  # beyond the thesis (FountainParams)
        f_e = fountain[1]
    f_o = (forces.obstacle(points, obs.own.velocity, params.obstacle, f_e)
           if params.obstacle is not None else zero)
    if params.braking is not None and params.braking.obstacle_yield and np.any(f_o):
        f_o = forces.yield_obstacle(f_o, obs.own.velocity, nb.rel_pos, nb.velocity - obs.own.velocity,
                                    params.braking)
    f_f = zero
    if mode is EscapeMode.PASSIVE:
        assert params.following is not None
        f_f = forces.following(nb.velocity, params.following)
        if inferred is not None and inferred[2][0]:  # AlarmParams.following
            assert params.escape is not None and params.escape.alarm is not None
            f_f = params.escape.alarm.following * f_f
    mean_separation = params.neighbourhood is not None and params.neighbourhood.mean_separation
    f_c = forces.cohesion(nb.rel_pos, mode_params.cohesion)
    f_a = forces.alignment(nb.velocity, params.alignment_k_a)
    if fountain is not None:  # FountainParams: on the axes the flight sets, the flight alone
        f_c, f_a, f_f = (evasion.without(f[None], fountain[0][None])[0] for f in (f_c, f_a, f_f))
    return ForceBreakdown(
        cohesion=f_c,
        separation=forces.separation(nb.rel_pos, mode_params.separation, mean_separation),
        alignment=f_a,
        obstacle=f_o,
        escape=f_e,
        following=f_f,
        braking=(forces.braking(nb.rel_pos, nb.velocity - obs.own.velocity, params.braking)
                 if params.braking is not None else zero),
    )


def desired_position(own: AgentState, force: ArrayLike, dt: float,
                     mass: float = 1.0) -> tuple[Vec, Vec]:
    """New desired position (2.32) and velocity (2.29) after ``dt`` seconds of ``force``."""
    if not dt >= 0.0:
        raise ValueError(f"dt must be non-negative, got {dt}")
    a = np.asarray(force, dtype=np.float64).reshape(3) / mass  # (2.27)
    k_pa = 1.0  # m s^-2, k_pv k_va
    v_new = own.velocity + a * dt  # (2.29), k_vv = 1, k_va = 1
    p_new = own.position + own.velocity * dt + 0.5 * k_pa * a * dt**2  # (2.32)
    return p_new, v_new


class EscapeController:
    """The decision-making of one MAV: Boids plus escape behaviour, step by step.

    Deterministic: the same observations at the same times give the same decisions.
    With ``params.escape`` None it is Boids alone (the agent stays Normal). The thesis
    places a beta-agent on every obstacle point; ``clustering`` makes it one per obstacle.
    """

    def __init__(self, agent_id: int, params: SwarmParams, communication: bool = False,
                 t_start: float | None = None, clustering: ObstacleClustering | None = None) -> None:
        self.agent_id = int(agent_id)
        self.params = params
        self.communication = bool(communication)
        self.clustering = clustering
        self.memory = EscapeMemory()
        self._t_prev = t_start

    @property
    def mode(self) -> EscapeMode:
        """The current escape mode."""
        return self.memory.mode

    def _fountain_view(self, obs: Observation, predators_world: Vec, t: float) -> evasion.FountainView:
        """This step's inputs to FountainParams' lines and flight, one row."""
        nb = obs.neighbours
        passive = self.memory.mode is EscapeMode.PASSIVE
        shown = passive
        if self.params.escape.passive_trigger is PassiveTrigger.LED_CODE:
            shown = passive and bool(nb.active_code.any())
        nearest, has = evasion.nearest((predators_world - obs.own.position)[None],
                                       np.ones((1, len(predators_world)), dtype=bool))
        return evasion.FountainView(
            t, obs.own.position[None], obs.own.velocity[None], nb.ids[None], nb.rel_pos[None],
            nb.velocity[None], np.ones((1, len(nb)), dtype=bool),
            np.array([self.memory.mode is EscapeMode.ACTIVE]) & has, np.array([passive]), np.array([shown]),
            nearest + obs.own.position)

    def step(self, own: AgentState, neighbours: Neighbours, predators: ArrayLike,
             obstacle_points: ArrayLike, messages: tuple[Message, ...] | list[Message],
             t: float, velocity_ref: ArrayLike | None = None) -> Decision:
        """One control step at time ``t`` (s); see ``Observation`` for the inputs' frames."""
        if self._t_prev is not None and t < self._t_prev:
            raise ValueError(f"control step at t={t} s is earlier than the last one ({self._t_prev} s)")
        obs = Observation(own, neighbours, forces.as_points(predators, "predators"),
                          forces.as_points(obstacle_points, "obstacle_points"), tuple(messages),
                          None if velocity_ref is None else np.asarray(velocity_ref, float).reshape(3))
        lateral = self.params.escape.lateral if self.params.escape is not None else None
        if lateral is not None:
            reported = [m.predators for m in obs.messages
                        if self.communication and m.mode is EscapeMode.ACTIVE and len(m.predators)]
            rep = np.concatenate(reported) if reported else np.zeros((0, 3))
            self.memory = replace(self.memory, predator_track=evasion.observe(
                self.memory.predator_track, own.position[None], obs.predators[None],
                np.ones((1, len(obs.predators)), dtype=bool), rep[None], np.ones((1, len(rep)), dtype=bool),
                t, lateral))
        if self.params.has_escape:
            self.memory, predators_world = next_mode(self.memory, obs, t, self.params,
                                                     self.communication)
        else:
            predators_world = np.zeros((0, 3))
        fountain = None
        if self.memory.fountain is not None:  # beyond the thesis (FountainParams)
            view = self._fountain_view(obs, predators_world, t)
            fp = self.params.escape.fountain
            lines = evasion.fountain_update(self.memory.fountain, view, fp)
            self.memory = replace(self.memory, fountain=lines)
            fly, axes, force = evasion.fountain_flight(lines, view, fp)
            if fly[0]:
                fountain = (axes[0], force[0])
        alarm = self.memory.alarm
        inferred = None
        if alarm is not None and alarm.on.any():
            inferred = alarm.threat(t, own.position[None], self.params.escape.alarm)
        breakdown = total_force(self.memory.mode, obs, predators_world, self.params, self.clustering,
                                self.memory.predator_track, inferred, fountain)
        if lateral is not None and lateral.commit_margin is not None:
            self.memory = replace(self.memory, predator_track=evasion.commit(
                self.memory.predator_track, breakdown.escape[None],
                np.array([self.memory.mode is EscapeMode.ACTIVE]), lateral))
        if self.params.level is not None:  # beyond the thesis (params.LevelParams)
            if self.memory.z_ref is None:
                self.memory = replace(self.memory, z_ref=float(own.position[2]))
            level = forces.level(breakdown.total, breakdown.obstacle, own.position[2], self.memory.z_ref,
                                 own.velocity[2], self.params.level)
            breakdown = replace(breakdown, level=level)
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        p_new, v_new = desired_position(own, breakdown.total, dt)
        mode = self.memory.mode
        return Decision(
            desired_position=p_new,
            desired_velocity=v_new,
            mode=mode,
            led_code=LedCode.ACTIVE if mode is EscapeMode.ACTIVE else LedCode.IDENTITY,
            message=Message(self.agent_id, t, mode,
                            predators_world if mode is EscapeMode.ACTIVE else np.zeros((0, 3))),
            forces=breakdown,
            predators=predators_world,
        )
