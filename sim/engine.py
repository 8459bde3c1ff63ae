"""The closed loop: swarm and predator dynamics, sensing, the escape controller, faults.

Per MAV and control step (``rates.control``): sensing (``sim.sensing.Sensing``: states
sharing over the channel, section 3.1, the UVDAR sensor model or render sensing) ->
escape controller (vectorised over the swarm) -> a reference segment (2.29, 2.32) that
the vehicle tracks at the physics rate. World frame, metres, seconds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from controller.swarm import SwarmController
from sim.comm import Channel
from sim.dynamics import PointMasses, RowLimits, clip_norm, track
from sim.predators import HumanChase, HuntNearest, PredatorPolicy, ScriptedWaypoints, StopAfter, ToCentre
from sim.scenario import SimScenario
from sim.sensing import Sensing, StatesSharing, WorldState
from sim.world import make_world
from synth_data.scene import Obstacles

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class SimLog:
    """The run at the control rate."""

    t: Vec  # (T,)
    position: Vec  # (T,N,3)
    velocity: Vec  # (T,N,3)
    mode: NDArray[np.int8]  # (T,N)
    flying: NDArray[np.bool_]  # (T,N)
    predator: Vec  # (T,3)
    predator_velocity: Vec  # (T,3)


@dataclass(frozen=True)
class SimResult:
    """A finished run."""

    scenario: SimScenario
    seed: int
    log: SimLog
    obstacles: Obstacles
    wall_time: float  # s
    nan_events: int = 0
    extra: dict = field(default_factory=dict)


def make_predator_policy(sc: SimScenario, seed: int, physics_dt: float) -> PredatorPolicy:
    b = sc.predator.behaviour
    t0 = sc.predator.start_time
    policy: PredatorPolicy
    if b.centre:
        policy = ToCentre(speed=b.centre.speed, t_start=t0)
    elif b.hunt:
        policy = HuntNearest(speed=b.hunt.speed, t_start=t0, law=b.hunt.law, lead=b.hunt.lead, dt=physics_dt)
    elif b.waypoints:
        policy = ScriptedWaypoints(points=np.asarray(b.waypoints.points), speed=b.waypoints.speed, t_start=t0)
    else:
        assert b.chase is not None
        policy = HumanChase(speed=b.chase.speed, chase_time=b.chase.chase_time,
                            pause_time=b.chase.pause_time, t_start=t0, seed=seed,
                            keep_distance=b.chase.keep_distance)
    if sc.predator.stop_time is not None:
        policy = StopAfter(policy, sc.predator.stop_time)
    return policy


class Route:
    """The swarm's route (``sim.scenario.RouteSpec``): the virtual leader's velocity at time ``t``
    and the Migration term it gives every MAV."""

    def __init__(self, points: Vec, speed: float, gain: float, start_time: float) -> None:
        self.points = np.asarray(points, float).reshape(-1, 3)
        legs = np.diff(self.points, axis=0)
        self.length = np.linalg.norm(legs, axis=1)
        self.direction = legs / self.length[:, None]
        self.ends = np.cumsum(self.length)  # m along the route where each leg ends
        self.speed, self.gain, self.start_time = float(speed), float(gain), float(start_time)

    def leader_velocity(self, t: float) -> Vec:
        """The leader's velocity ``(3,)``: along the current leg, zero before the start and at the end."""
        s = self.speed * (t - self.start_time)
        if s < 0 or s >= self.ends[-1]:
            return np.zeros(3)
        return self.speed * self.direction[int(np.searchsorted(self.ends, s, side="right"))]

    def migration(self, t: float, velocity: Vec) -> Vec | None:
        """``F_M = gain (v_L - v)`` for the MAVs' velocities ``(N,3)``; None before the start."""
        if t < self.start_time:
            return None
        return self.gain * (self.leader_velocity(t) - velocity)


class Simulation:
    """One closed-loop run of a scenario."""

    def __init__(self, sc: SimScenario, seed: int | None = None, sensing: Sensing | None = None) -> None:
        spec = sc.spec
        self.sc = sc
        self.seed = spec.seed if seed is None else seed
        self.rng = np.random.default_rng(self.seed)
        self.physics_dt = 1.0 / spec.rates.physics
        self.control_every = max(1, int(round(spec.rates.physics / spec.rates.control)))
        self.control_dt = self.physics_dt * self.control_every
        self.obstacles = make_world(sc)
        n = spec.swarm.count
        self.state = WorldState(
            t=0.0, vehicles=PointMasses.at_rest(np.vstack([sc.initial_positions(), sc.predator.start])),
            flying=np.ones(n, dtype=bool), obstacles=self.obstacles)
        self.alive = np.ones(n, dtype=bool)
        self.failures = {f.mav: f.time for f in spec.faults.failures}
        self.channel = Channel(sc.channel, np.random.default_rng(self.seed + 1))
        if sensing is None:
            kind = StatesSharing
            if spec.sensing == "model":
                from sim.sensing_model import UvdarModelSensing

                kind = UvdarModelSensing
            elif spec.sensing == "render":
                from sim.sensing_render import UvdarRenderSensing

                kind = UvdarRenderSensing
            sensing = kind(sc, self.channel, np.random.default_rng(self.seed + 2), self.control_dt)
        self.sensing = sensing
        self.cnn = None
        if sc.predator.sensing == "cnn" and sc.params.has_escape:
            from sim.sensing_cnn import CnnPredatorSensing

            self.cnn = CnnPredatorSensing(seed=self.seed)
        self._record = getattr(sensing, "record", None)  # sensing that renders needs the motion
        self.controller = SwarmController(n, sc.params, spec.communication)
        r = spec.route
        self.route = Route(r.points, r.speed, r.gain, r.start_time) if r is not None else None
        self.policy = make_predator_policy(sc, self.seed, self.physics_dt)
        self.mav_limits = spec.swarm.limits.build()
        self.pred_limits = sc.predator.limits.build()
        rows = RowLimits.stack((self.mav_limits, n), (self.pred_limits, 1))
        k_p = rows.k_p.copy()
        k_p[-1] = 0.0  # the predator tracks a velocity, not a position
        self._row_limits = RowLimits(rows.v_max, rows.a_max, rows.j_max, rows.lag, k_p, rows.k_d)
        self._buf = (np.zeros((n + 1, 3)), np.zeros((n + 1, 3)), np.zeros((n + 1, 3)))
        self._active_rows = np.ones(n + 1, dtype=bool)
        self._active_rows[:n] = self.alive  # a view would not follow reassignment: refreshed in _physics
        self._ref = (self.state.mavs.p.copy(), np.zeros((n, 3)), np.zeros((n, 3)), 0.0)
        self.nan_events = 0

    def _control(self, t: float) -> NDArray[np.int8]:
        obs = self.sensing.perceive(self.state, t)
        if self.cnn is not None:  # the predator by the CNN on rendered RGB frames instead
            s = self.state
            obs = replace(obs, predators=self.cnn.perceive(s.mavs.p, self.sensing.seers & s.flying,
                                                           s.predator.p[0], s.predator.v[0], s.obstacles))
        if self.route is not None:
            obs = replace(obs, migration=self.route.migration(t, obs.velocity),
                          migration_gain=self.route.gain)
        decision = self.controller.step(obs, t, escape_enabled=t >= self.sc.spec.escape_after)
        if isinstance(self.sensing, StatesSharing):
            self.sensing.last_decision = decision
        force = sum(decision.force.values())
        bad = ~np.isfinite(force).all(axis=1)
        if bad.any():  # never feed NaN to the vehicles: hold position instead
            self.nan_events += int(bad.sum())
            force[bad] = 0.0
        self._ref = (self.state.mavs.p.copy(), self.state.mavs.v.copy(), force, t)
        return decision.mode

    def _physics(self, t: float) -> None:
        p0, v0, a, t0 = self._ref
        tau = t - t0
        s = self.state
        for mav, t_fail in self.failures.items():
            if t >= t_fail:
                self.alive[mav] = False
                self._active_rows[mav] = False
        veh = s.vehicles
        n = len(veh.p) - 1
        flying = s.flying
        v_des = self.policy.velocity(t, veh.p[n], veh.v[n], veh.p[:n][flying], veh.v[:n][flying])
        v_des = np.asarray(v_des, float)
        if not np.isfinite(v_des).all():
            v_des = np.zeros(3)
        # The predator follows its desired velocity only (k_p = 0 on its row, set in __init__).
        p_ref, v_ref, a_ref = self._buf
        p_ref[:n] = p0 + v0 * tau + 0.5 * a * tau**2
        p_ref[n] = veh.p[n]
        v_ref[:n] = v0 + a * tau
        v_ref[n] = v_des
        a_ref[:n] = a
        new = track(veh, p_ref, v_ref, a_ref, self._row_limits, self.physics_dt, active=self._active_rows)
        if self.sc.spec.swarm.dynamics == "ideal":
            alive = self.alive[:, None]
            vi = np.where(alive, clip_norm(v_ref[:n] + a * self.physics_dt, self.mav_limits.v_max), new.v[:n])
            new.p[:n] = np.where(alive, veh.p[:n] + vi * self.physics_dt, new.p[:n])
            new.v[:n], new.a[:n] = vi, np.where(alive, a, new.a[:n])
        s.vehicles = new
        landed = new.p[:n, 2] <= 0.0
        new.p[:n][landed, 2] = 0.0
        new.v[:n][landed] = 0.0
        s.flying = self.alive & ~landed
        s.t = t + self.physics_dt

    def run(self, progress: bool = False) -> SimResult:
        """Run the whole scenario."""
        spec = self.sc.spec
        steps = int(round(spec.duration / self.physics_dt))
        n_log = steps // self.control_every + 1
        n = spec.swarm.count
        log_t = np.zeros(n_log)
        log_p, log_v = np.zeros((n_log, n, 3)), np.zeros((n_log, n, 3))
        log_m = np.zeros((n_log, n), np.int8)
        log_f = np.zeros((n_log, n), bool)
        log_pp, log_pv = np.zeros((n_log, 3)), np.zeros((n_log, 3))
        start = time.perf_counter()
        k = 0
        bar = tqdm(total=steps, desc=f"sim {spec.name}", unit="step", disable=not progress,
                   mininterval=0.5)
        for step in range(steps + 1):
            t = step * self.physics_dt
            if self._record is not None:
                self._record(t, self.state)
            if step % self.control_every == 0 and k < n_log:
                mode = self._control(t)
                s = self.state
                log_t[k], log_p[k], log_v[k], log_m[k], log_f[k] = t, s.mavs.p, s.mavs.v, mode, s.flying
                log_pp[k], log_pv[k] = s.predator.p[0], s.predator.v[0]
                k += 1
            if step < steps:
                self._physics(t)
                bar.update(1)
        bar.close()
        wall = time.perf_counter() - start
        log = SimLog(log_t[:k], log_p[:k], log_v[:k], log_m[:k], log_f[:k], log_pp[:k], log_pv[:k])
        return SimResult(self.sc, self.seed, log, self.obstacles, wall, self.nan_events)
