"""``--sensing model``: a statistical UVDAR sensor fitted from decoding data.

Each MAV sees the others (and a predator carrying its UVDAR code) within the model's
maximum range when its rig's fisheyes image them and no MAV hub, obstacle or the ground
hides them; a seen target is decoded with the fitted, range-dependent probability; its
relative position has the fitted range bias and spread along the line of sight and the
bearing error across it. Neighbours' velocities are finite differences of successive
measurements (thesis 3.5) or Kalman-filtered (``tracking: kalman``); a neighbour in
Active mode shows the active-mode LED code. The model file is made by
``benchmarks/fit_uvdar_model.py``. World-aligned frames, metres, seconds.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from controller.swarm import ACTIVE, Padded, SwarmObservation
from sim.sensing import StatesSharing, WorldState
from synth_data import occlusion
from uvdar.camera import named_rig

MODEL_FILE = Path(__file__).resolve().parent / "data" / "uvdar_model.json"
HUB_RADIUS = 0.15  # m, the part of a MAV that hides what is behind it
Vec = NDArray[np.float64]


@dataclass(frozen=True)
class UvdarModel:
    """Fitted errors of UVDAR relative localisation."""

    range_bias: tuple[float, float]  # m: b0 + b1 r
    range_std: tuple[float, float]  # m: s0 + s1 r
    bearing_std: float  # rad
    detection_range: Vec  # m, bin centres
    detection_probability: Vec
    max_range: float  # m
    code_switch: float = 0.0  # s until a switch to the active-mode code is read

    @staticmethod
    def load(path: Path = MODEL_FILE, noise_scale: float = 1.0) -> UvdarModel:
        d = json.loads(Path(path).read_text())
        return UvdarModel(
            range_bias=tuple(noise_scale * np.asarray(d["range_bias"])),
            range_std=tuple(noise_scale * np.asarray(d["range_std"])),
            bearing_std=noise_scale * float(d["bearing_std_rad"]),
            detection_range=np.asarray(d["detection"]["range_m"], float),
            detection_probability=np.asarray(d["detection"]["probability"], float),
            max_range=float(d["max_range_m"]), code_switch=float(d.get("code_switch_s", 0.0)))

    def measure(self, rel: Vec, rng: np.random.Generator) -> Vec:
        """Noisy relative positions ``(...,3)`` for true ones."""
        r = np.linalg.norm(rel, axis=-1, keepdims=True)
        u = rel / np.maximum(r, 1e-9)
        r_hat = r + self.range_bias[0] + self.range_bias[1] * r + \
            (self.range_std[0] + self.range_std[1] * r) * rng.standard_normal(r.shape)
        across = rng.standard_normal(rel.shape) * self.bearing_std
        across -= np.sum(across * u, axis=-1, keepdims=True) * u  # perpendicular to the bearing
        direction = u + across
        direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
        return direction * np.maximum(r_hat, 0.3)

    def detected(self, r: Vec, rng: np.random.Generator) -> NDArray[np.bool_]:
        p = np.interp(r, self.detection_range, self.detection_probability)
        return (r <= self.max_range) & (rng.random(r.shape) < p)


class UvdarModelSensing(StatesSharing):
    """Neighbours and the predator through the statistical UVDAR sensor."""

    def __init__(self, sc, channel, rng: np.random.Generator, control_dt: float) -> None:
        super().__init__(sc, channel, rng, control_dt)
        self.model = UvdarModel.load(noise_scale=sc.spec.uvdar_noise_scale)
        self.r_sense = self.model.max_range
        self.rig = named_rig(sc.spec.uvdar_rig)
        self.control_dt = control_dt
        self.prev: dict[tuple[int, int], tuple[float, Vec]] = {}
        self.active_since = np.full(sc.spec.swarm.count, np.inf)  # s, when each MAV turned Active

    def _in_view(self, rel_body: Vec) -> NDArray[np.bool_]:
        """Whether body-frame directions ``(k,3)`` fall in one of the rig's images."""
        ok = np.zeros(len(rel_body), dtype=bool)
        for cam in self.rig:
            uv = cam.model.project(cam.body_to_camera(rel_body))
            ok |= np.isfinite(uv[:, 0])
        return ok

    def _visible(self, state: WorldState, observer: NDArray[np.int64], target_pos: Vec) -> NDArray[np.bool_]:
        """Line of sight from each observer to each target position ``(k,3)``."""
        return ~occlusion.blocked_by_world(state.mavs.p[observer], target_pos, state.obstacles)

    def perceive(self, state: WorldState, t: float) -> SwarmObservation:
        n = len(state.mavs.p)
        p = state.mavs.p
        dist, idx = self._candidates(p)
        valid = idx < n
        idx_safe = np.where(valid, idx, 0)
        valid &= state.flying[idx_safe] & state.flying[:, None]
        rows = np.broadcast_to(np.arange(n)[:, None], idx.shape)
        rel_true = p[idx_safe] - p[:, None, :]
        flat = valid.ravel()
        if flat.any():
            obs_i, tgt_pos = rows.ravel()[flat], p[idx_safe.ravel()[flat]]
            # The observers fly level at their yaw 0 here: world-aligned body frames.
            seen = self._in_view(rel_true.reshape(-1, 3)[flat]) & self._visible(state, obs_i, tgt_pos)
            # Lines of sight to the near side of each target (its own hub does not hide it).
            toward = p[obs_i] - tgt_pos
            near_side = tgt_pos + toward * (0.3 / np.maximum(np.linalg.norm(toward, axis=1), 0.3))[:, None]
            # What can hide a target is nearer than it, so among the observer's candidates
            # (sorted by distance, cut at the most any observer has in range; far beyond: none).
            order = np.argsort(dist, axis=1)[:, :max(int(np.isfinite(dist).sum(axis=1).max()), 1)]
            near_idx = np.take_along_axis(idx, order, axis=1)
            centres = np.vstack([p, np.full((1, 3), 1e9)])[np.minimum(near_idx, n)]  # index n: none
            hub_hidden = occlusion.blocked_by_spheres(p[obs_i], near_side, centres[obs_i], HUB_RADIUS)
            seen &= ~hub_hidden & self.model.detected(dist.ravel()[flat], self.rng)
            v = valid.ravel().copy()
            v[flat] = seen
            valid = v.reshape(valid.shape)
        for mav, a, b in self.dropouts:
            if a <= t < b:
                valid[mav] = False
        rel = self.model.measure(rel_true, self.rng)
        ids = np.where(valid, idx_safe, -1)
        vel = self._velocities(t, ids, rel, p)
        d = self.last_decision
        if d is not None:  # the active-mode code is read a decoding delay after the switch
            now_active = d.mode == ACTIVE
            self.active_since = np.where(now_active, np.minimum(self.active_since, t), np.inf)
        shows = t - self.active_since >= self.model.code_switch
        active_code = shows[idx_safe] & valid
        # The predator through its UVDAR code, for the MAVs that see it.
        pred_rel_true = state.predator.p[0] - p
        r_pred = np.linalg.norm(pred_rel_true, axis=1)
        sees = self.seers & state.flying & self.model.detected(r_pred, self.rng)
        sees &= self._in_view(pred_rel_true)
        sees &= self._visible(state, np.arange(n), np.repeat(state.predator.p, n, 0))
        pred_rel = self.model.measure(pred_rel_true, self.rng)
        has_escape = self.sc.params.has_escape
        predators = Padded(pred_rel[:, None, :] if has_escape else np.zeros((n, 0, 3)),
                           sees[:, None] if has_escape else np.zeros((n, 0), bool))
        if self.sc.predator.sensing == "states":
            predators = self._shared_predator(state, p)
        return SwarmObservation(position=p, velocity=state.mavs.v, nbr_ids=ids, nbr_rel=rel, nbr_vel=vel,
                                nbr_active_code=active_code, predators=predators,
                                obstacles=self._obstacles(state),
                                reported=self._reported(t, state, dist, idx_safe, valid))

    def _velocities(self, t: float, ids: NDArray[np.int64], rel: Vec, own: Vec) -> Vec:
        """Neighbour velocities: finite differences of world positions (3.5) or Kalman."""
        world = rel + own[:, None, :]
        vel = np.zeros(ids.shape + (3,))
        if self.trackers is not None:
            obs_i, col = np.nonzero(ids >= 0)
            r = np.linalg.norm(rel[obs_i, col], axis=1)
            sd = self.model.range_std[0] + self.model.range_std[1] * r
            self.trackers.update(t, obs_i, ids[obs_i, col], world[obs_i, col],
                                 np.maximum(sd, r * self.model.bearing_std) ** 2)
            vel[obs_i, col] = self.trackers.estimate(t, obs_i, ids[obs_i, col])[1]
            return vel
        new: dict[tuple[int, int], tuple[float, Vec]] = {}
        for i, j in zip(*np.nonzero(ids >= 0)):
            key = (int(i), int(ids[i, j]))
            if key in self.prev:
                t0, w0 = self.prev[key]
                vel[i, j] = (world[i, j] - w0) / max(t - t0, 1e-6)  # (3.5)
            new[key] = (t, world[i, j])
        self.prev = new
        return vel
