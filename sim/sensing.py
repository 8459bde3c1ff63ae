"""The sensing fidelities' interface: what the engine hands a sensing each control step
(``WorldState``: everything true at one instant) and what it gets back (a
``SwarmObservation``), and the states-sharing fidelity (section 3.1) that the UVDAR ones
build on. Nothing here imports the engine: ``sim.engine`` uses a ``Sensing``, the
fidelities (``sim.sensing_model``, ``sim.sensing_render``) implement it. World frame,
metres, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from controller.escape import ObstacleClustering
from controller.obstacles import nearest_per_cluster
from controller.swarm import ACTIVE, Padded, SwarmDecision, SwarmObservation
from controller.tracking import PairTracker
from sim import world as wl
from sim.comm import Channel
from sim.dynamics import PointMasses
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
        self.r_sense = sc.spec.states_range if sc.spec.states_range is not None else sc.params.r_b * 1.2
        self.k = min(sc.spec.max_neighbours, n - 1)
        self._slot_ids: NDArray[np.int64] | None = None  # fixed neighbour slots of small swarms
        self.last_decision: SwarmDecision | None = None
        self.dropouts = [(d.mav, d.start, d.end) for d in sc.spec.faults.dropouts]
        # ``tracking: kalman``: one constant-velocity filter per (MAV, neighbour), all at once
        self.trackers = PairTracker() if sc.spec.tracking == "kalman" else None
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
        obs_i, col = np.nonzero(ids >= 0)
        nbr = ids[obs_i, col]
        var = np.full(len(nbr), max(self.sc.spec.gps_noise, 1e-3) ** 2)
        self.trackers.update(t, obs_i, nbr, sent_p[nbr], var)
        pos, v, found = self.trackers.estimate(t, obs_i, nbr)
        rel[obs_i[found], col[found]] = pos[found] - gps[obs_i[found]]
        vel[obs_i[found], col[found]] = v[found]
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
