"""The closed loop: swarm and predator dynamics, sensing, the escape controller, faults.

Per MAV and control step (``rates.control``): sensing (here states sharing over the
channel, section 3.1) -> optional Kalman neighbour tracking -> escape controller
(vectorised over the swarm) -> a reference segment (2.29, 2.32) that the vehicle
tracks at the physics rate. The seam where other sensing plugs in is ``Sensing``.
World frame, metres, seconds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist
from tqdm import tqdm

from controller.escape import ObstacleClustering
from controller.obstacles import nearest_per_cluster
from controller.swarm import ACTIVE, Padded, SwarmController, SwarmDecision, SwarmObservation
from controller.tracking import NeighbourTracker
from sim import world as wl
from sim.comm import Channel
from sim.dynamics import PointMasses, RowLimits, clip_norm, track
from sim.predators import HumanChase, HuntNearest, PredatorPolicy, ScriptedWaypoints, StopAfter, ToCentre
from sim.scenario import SimScenario
from synth_data.scene import Obstacles

Vec = NDArray[np.float64]


@dataclass
class WorldState:
    """Everything true at one instant. The swarm and the predator (last row) share one
    ``PointMasses`` so that the physics steps them together."""

    t: float
    vehicles: PointMasses  # (N+1) rows: the MAVs, then the predator
    flying: NDArray[np.bool_]  # (N,) controlled and in the air
    obstacles: Obstacles

    @property
    def mavs(self) -> PointMasses:
        """The swarm's rows (views)."""
        v = self.vehicles
        return PointMasses(v.p[:-1], v.v[:-1], v.a[:-1])

    @property
    def predator(self) -> PointMasses:
        """The predator's row (views, shape (1,3))."""
        v = self.vehicles
        return PointMasses(v.p[-1:], v.v[-1:], v.a[-1:])


class Sensing(Protocol):
    """What the MAVs perceive of each other and of the predator at a control step."""

    def perceive(self, state: WorldState, t: float) -> SwarmObservation: ...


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


def make_world(sc: SimScenario) -> Obstacles:
    w = sc.spec.world
    rng = np.random.default_rng(w.seed)
    centre = np.asarray(sc.spec.swarm.centre)
    extent = float(np.max(np.linalg.norm(sc.initial_positions()[:, :2] - centre[:2], axis=1)))
    if w.type == "forest":  # no tree where the swarm starts
        return wl.forest(rng, density=w.density, clear=(centre[0], centre[1], extent + 6.0))
    if w.type == "house":
        return wl.house_with_car(w.offset)
    if w.type == "random":
        return wl.random_world(rng)
    return Obstacles()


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


class StatesSharing:
    """States sharing (section 3.1): each MAV broadcasts its GPS position and velocity; the
    predator's state is shared to the MAVs that see it (all, or one)."""

    def __init__(self, sc: SimScenario, channel: Channel, rng: np.random.Generator,
                 control_dt: float) -> None:
        self.sc = sc
        self.channel = channel
        self.rng = rng
        n = sc.spec.swarm.count
        self.lag = channel.lag_steps(control_dt)
        self.history: list[tuple[Vec, Vec]] = []  # broadcast (position, velocity) per step
        self.seers = np.zeros(n, dtype=bool)
        if sc.predator.seen_by == "all":
            self.seers[:] = True
        else:
            self.seers[sc.predator.seer] = True
        self.r_sense = sc.params.r_b * 1.2
        self.k = min(sc.spec.max_neighbours, n - 1)
        self._slot_ids: NDArray[np.int64] | None = None  # fixed neighbour slots of small swarms
        self.last_decision: SwarmDecision | None = None
        self.dropouts = [(d.mav, d.start, d.end) for d in sc.spec.faults.dropouts]
        self.trackers = [NeighbourTracker() for _ in range(n)] if sc.spec.tracking == "kalman" else None
        self.lidar = wl.Lidar2D(step_deg=sc.spec.lidar_step_deg, max_range=sc.spec.lidar_range)
        self.clustering = ObstacleClustering() if sc.spec.cluster_obstacles else None

    def _obstacles(self, state: WorldState) -> Padded:
        n = len(state.mavs.p)
        spec = self.sc.spec
        predator_as_obstacle = not self.sc.params.has_escape  # Boids alone see it as an obstacle
        r_pred = self.sc.predator.limits.radius
        if spec.obstacle_sensing == "ideal" and self.clustering is None:
            pts, mask = wl.nearest_points_many(state.mavs.p, state.obstacles, spec.lidar_range)
            if predator_as_obstacle:
                rel = state.predator.p[0] - state.mavs.p
                d = np.sqrt(np.einsum("ni,ni->n", rel, rel))[:, None]
                surf = rel * (1 - r_pred / np.maximum(d, 1e-9))
                pts = np.concatenate([pts, surf[:, None, :]], axis=1)
                mask = np.concatenate([mask, d < spec.lidar_range], axis=1)
            return Padded(pts, mask & state.flying[:, None])
        rows = []
        for i in range(n):
            if not state.flying[i]:
                rows.append(np.zeros((0, 3)))
                continue
            p = state.mavs.p[i]
            if spec.obstacle_sensing == "lidar":
                pts = self.lidar.scan(p, state.obstacles, state.predator.p if predator_as_obstacle else None,
                                      r_pred)
            else:
                pts = wl.nearest_points(p, state.obstacles, spec.lidar_range)
            if self.clustering is not None and len(pts):
                pts = nearest_per_cluster(pts, self.clustering.link, self.clustering.relative_link)
            rows.append(pts)
        return Padded.from_rows(rows)

    def perceive(self, state: WorldState, t: float) -> SwarmObservation:
        spec = self.sc.spec
        n = len(state.mavs.p)
        noise = self.rng.normal(0.0, spec.gps_noise, (n, 3))
        gps = state.mavs.p + noise
        vel = state.mavs.v + self.rng.normal(0.0, spec.velocity_noise, (n, 3))
        self.history.append((gps, vel))
        if len(self.history) > self.lag + 1:
            self.history.pop(0)
        sent_p, sent_v = self.history[0]  # what arrives now was sent `lag` steps ago
        dist, idx = self._candidates(state.mavs.p)
        valid = idx < n
        idx_safe = np.where(valid, idx, 0)
        valid &= state.flying[idx_safe] & state.flying[:, None]
        valid &= self.channel.delivered(t, np.where(valid, dist, np.inf))
        for mav, a, b in self.dropouts:
            if a <= t < b:
                valid[mav] = False
        ids = np.where(valid, idx_safe, -1)
        rel = np.take(sent_p, idx_safe, axis=0) - gps[:, None, :]
        nv = np.take(sent_v, idx_safe, axis=0)
        if self.trackers is not None:
            rel, nv = self._track(t, ids, sent_p, gps)
        predators = self._shared_predator(state, gps)
        reported = self._reported(t, state, dist, idx_safe, valid)
        return SwarmObservation(position=gps, velocity=state.mavs.v, nbr_ids=ids, nbr_rel=rel,
                                nbr_vel=nv, nbr_active_code=np.zeros(ids.shape, bool), predators=predators,
                                obstacles=self._obstacles(state), reported=reported,
                                velocity_ref=None if self.trackers is not None else sent_v)

    def _shared_predator(self, state: WorldState, own: Vec) -> Padded:
        """The predator's shared (GPS) position, relative to ``own`` ``(N,3)``, for the MAVs
        that see it (section 3.3: states sharing stands in for a predator detector)."""
        spec = self.sc.spec
        n = len(own)
        if not self.sc.params.has_escape:
            return Padded(np.zeros((n, 0, 3)), np.zeros((n, 0), bool))
        pred_rel = state.predator.p[0] + self.rng.normal(0.0, spec.gps_noise, 3) - own
        in_range = np.einsum("ni,ni->n", pred_rel, pred_rel) < self.sc.predator.detection_range**2
        sees = self.seers & state.flying & in_range
        return Padded(pred_rel[:, None, :], sees[:, None])

    def _candidates(self, p: Vec) -> tuple[Vec, NDArray[np.int64]]:
        """Up to ``k`` MAVs within the sensing radius of each MAV, in id order (a stable slot
        per neighbour from step to step): distances and indices ``(N,K)``, index N = none.
        Small swarms use the dense distance matrix; large ones a cKDTree (n log n)."""
        n = len(p)
        if n <= 256 and n - 1 <= self.k:
            # Small swarms: every other MAV has a fixed column (id order), masked by range, so
            # each neighbour keeps its slot from step to step.
            # Dropping the diagonal of an (n,n) array: its flat form without the first element,
            # cut into rows of n+1, starts each row with the n-1 off-diagonal entries.
            d_off = cdist(p, p).reshape(-1)[1:].reshape(n - 1, n + 1)[:, :-1].reshape(n, n - 1)
            if self._slot_ids is None or len(self._slot_ids) != n:
                ids = np.broadcast_to(np.arange(n), (n, n)).reshape(-1)[1:]
                self._slot_ids = ids.reshape(n - 1, n + 1)[:, :-1].reshape(n, n - 1).copy()
            idx = self._slot_ids
            within = d_off < self.r_sense
            return np.where(within, d_off, np.inf), np.where(within, idx, n)
        dist, idx = cKDTree(p).query(p, k=self.k + 1, distance_upper_bound=self.r_sense)
        dist, idx = dist.reshape(n, -1)[:, 1:], idx.reshape(n, -1)[:, 1:]  # drop self
        order = np.argsort(idx, axis=1, kind="stable")  # id order; misses (index n) last
        return np.take_along_axis(dist, order, axis=1), np.take_along_axis(idx, order, axis=1)

    def _track(self, t: float, ids: NDArray[np.int64], sent_p: Vec, gps: Vec) -> tuple[Vec, Vec]:
        rel = np.zeros(ids.shape + (3,))
        vel = np.zeros(ids.shape + (3,))
        cov = np.eye(3) * max(self.sc.spec.gps_noise, 1e-3) ** 2
        for i, tracker in enumerate(self.trackers):
            seen = ids[i][ids[i] >= 0]
            if len(seen):
                tracker.update(t, seen, sent_p[seen], np.broadcast_to(cov, (len(seen), 3, 3)))
            est = tracker.estimate(t)
            lookup = {int(j): k for k, j in enumerate(est.ids)}
            for col, j in enumerate(ids[i]):
                if j >= 0 and int(j) in lookup:
                    rel[i, col] = est.position[lookup[int(j)]] - gps[i]
                    vel[i, col] = est.velocity[lookup[int(j)]]
        return rel, vel

    def _reported(self, t: float, state: WorldState, dist: Vec, idx: NDArray[np.int64], valid) -> Padded:
        """Predator positions from the Active messages of the last step (section 4.5)."""
        n = len(state.mavs.p)
        d = self.last_decision
        if not self.sc.spec.communication or d is None or d.predators.values.shape[1] == 0:
            return Padded.empty(n)
        ok = self.channel.delivered(t, np.where(idx < n, dist, np.inf)) & (idx < n)
        ok &= state.flying[idx] & state.flying[:, None]
        sender_active = (d.mode == ACTIVE)[idx] & ok  # (N,K)
        vals = d.predators.values[idx].reshape(n, -1, 3)  # (N,K*Q,3)
        mask = (d.predators.mask[idx] & sender_active[..., None]).reshape(n, -1)
        keep = mask.any(axis=0)
        return Padded(vals[:, keep], mask[:, keep])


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
            obs = replace(obs, migration=self.route.migration(t, obs.velocity))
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
