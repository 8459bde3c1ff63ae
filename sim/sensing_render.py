"""``--sensing render``: the real UVDAR pipeline in the closed loop.

Every MAV carries the default rig (two UV fisheyes, left and right). At each control
step the frames of the last control period are rendered at 60 Hz by the analytic
renderer from the recorded motion of all vehicles, decoded by ``UvdarDecoder`` per
camera, and the rig's cameras fused (``fuse_rig``) into body-frame (here world-aligned:
the vehicles do not yaw) positions of the decoded targets: MAV identities, the
predator's own code, and the shared active-mode code (a MAV in Active mode loses its
identity while it escapes, as on the real system). A MAV's LEDs show the active-mode
code while its escape mode is Active.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.distance import cdist

from controller.swarm import ACTIVE, Padded, SwarmObservation
from sim.engine import WorldState, make_world
from sim.sensing_model import UvdarModelSensing
from synth_data import scene as sc
from synth_data.analytic import AnalyticRenderer, SensorParams
from uvdar.camera import default_rig
from uvdar.decode import DecoderParams, UvdarDecoder, fuse_rig
from uvdar.markers import CodeBook, generate_codes, load_codes, load_layout

Vec = NDArray[np.float64]
FPS = 60.0
MAX_RANGE_STD = 2.5  # m: a fused estimate with a longer range spread has a bearing only


class History:
    """Recorded positions of all vehicles (MAVs, then the predator) at the physics steps."""

    def __init__(self, keep: float = 2.0) -> None:
        self.t: list[float] = []
        self.p: list[Vec] = []
        self.keep = keep

    def record(self, t: float, positions: Vec) -> None:
        self.t.append(t)
        self.p.append(positions.copy())
        while self.t and self.t[0] < t - self.keep:
            self.t.pop(0)
            self.p.pop(0)

    def at(self, times: Vec) -> Vec:
        """Positions ``(T, N+1, 3)`` at ``times``, interpolated between records."""
        tt = np.asarray(self.t)
        pp = np.stack(self.p)
        k = np.clip(np.searchsorted(tt, times) - 1, 0, len(tt) - 1)
        k1 = np.minimum(k + 1, len(tt) - 1)
        span = np.maximum(tt[k1] - tt[k], 1e-9)
        w = np.clip((times - tt[k]) / span, 0.0, 1.0)[:, None, None]
        return pp[k] * (1 - w) + pp[k1] * w


@dataclass(frozen=True)
class Recorded:
    """A vehicle's trajectory read from the shared history (row ``row``), level, yaw 0."""

    history: History
    row: int

    def pose(self, t: Vec) -> tuple[Vec, Vec]:
        t = np.atleast_1d(t)
        return self.history.at(t)[:, self.row], np.broadcast_to(np.eye(3), (len(t), 3, 3))


class UvdarRenderSensing(UvdarModelSensing):
    """Neighbours and the predator from rendered, decoded UV frames."""

    def __init__(self, sc_, channel, rng: np.random.Generator, control_dt: float) -> None:
        super().__init__(sc_, channel, rng, control_dt)
        n = sc_.spec.swarm.count
        codes = load_codes(bit_rate=FPS)
        if n > len(CodeBook(codes).identities):
            # More MAVs than the real Manchester set tells apart (26): generated 20-bit cyclic
            # codes of Hamming distance 3 (uvdar.markers.generate_codes), two kept for the
            # active-mode and predator codes.
            codes = generate_codes(n + 2, length=20, bit_rate=FPS)
        self.book = CodeBook(codes)
        self.identity = np.asarray(self.book.identities[:n])
        self.history = History()
        obstacles = make_world(sc_)
        layout = load_layout()
        rig = default_rig()
        self.rig = rig
        self.scenes, self.renderers, self.decoders = [], [], []
        offsets = rng.uniform(0.3, 0.7, n + 1) / FPS
        for i in range(n):
            others = [j for j in range(n) if j != i]
            # LED clocks run a random part of a bit ahead of the cameras, away from the bit
            # edges (an exposure across an edge reads half a bit: the tolerated bit error).
            targets = [sc.Target(int(self.identity[j]), Recorded(self.history, j), layout,
                                 clock_offset=offsets[j]) for j in others]
            targets.append(sc.Target(int(self.book.predator_target), Recorded(self.history, n), layout,
                                     clock_offset=offsets[n]))
            scene = sc.Scene(observer=Recorded(self.history, i), rig=rig, targets=tuple(targets),
                             codebook=self.book, obstacles=obstacles)
            self.scenes.append((scene, others))
            self.renderers.append([AnalyticRenderer(scene, cam, SensorParams(),
                                                    seed=int(rng.integers(1 << 30))) for cam in rig])
            self.decoders.append([UvdarDecoder(cam.model, layout, codes, FPS, DecoderParams())
                                  for cam in rig])
        self.was_active = np.zeros(n, dtype=bool)
        self.t_rendered = -np.inf
        self.timing = {"render_s": 0.0, "decode_s": 0.0, "frames": 0}  # where the time goes

    def record(self, t: float, state: WorldState) -> None:
        """Called by the engine at every physics step."""
        self.history.record(t, state.vehicles.p)

    def _switch_codes(self, t: float) -> None:
        """LEDs follow the escape modes decided at the last control step."""
        d = self.last_decision
        if d is None:
            return
        active = d.mode == ACTIVE
        for scene, others in self.scenes:
            for k, j in enumerate(others):
                if active[j] and not self.was_active[j]:
                    scene.set_active_window(k, t)
                elif not active[j] and self.was_active[j]:
                    scene.set_active_window(k, -np.inf, -np.inf)
        self.was_active = active

    def perceive(self, state: WorldState, t: float) -> SwarmObservation:
        n = len(state.mavs.p)
        self._switch_codes(t)
        start = max(self.t_rendered, self.history.t[0] if self.history.t else t)
        frame_times = np.arange(np.floor(start * FPS) + 1, np.floor(t * FPS) + 1) / FPS
        self.t_rendered = t
        rows: list[list[tuple[int, Vec, bool]]] = [[] for _ in range(n)]
        pred_rel = np.zeros((n, 3))
        sees = np.zeros(n, dtype=bool)
        for i in range(n):
            latest = {}
            for cam, renderer, decoder in zip(self.rig, self.renderers[i], self.decoders[i]):
                est = None
                t0 = time.perf_counter()
                frames = renderer.render_batch(frame_times) if len(frame_times) else []
                t1 = time.perf_counter()
                for f in frames:
                    est = decoder.process(f.image, int(round(f.t * FPS)), f.t)
                self.timing["render_s"] += t1 - t0
                self.timing["decode_s"] += time.perf_counter() - t1
                self.timing["frames"] += len(frames)
                if est is not None:
                    latest[cam.name] = est
            if not latest:
                continue
            fused = fuse_rig(latest, self.rig)
            for k in range(len(fused)):
                target = int(fused.target[k])
                b = fused.position[k] / max(np.linalg.norm(fused.position[k]), 1e-9)
                range_std = float(np.sqrt(b @ fused.covariance[k] @ b))
                if target == self.book.predator_target:
                    # A predator seen as one LED spot has no range: it cannot be placed
                    # within d_E1, so it does not count as detected.
                    if range_std < MAX_RANGE_STD:
                        pred_rel[i], sees[i] = fused.position[k], bool(self.seers[i])
                elif target == self.book.active_target:
                    rows[i].append((n + k, fused.position[k], True))  # an escaping MAV: no identity
                else:
                    match = np.nonzero(self.identity == target)[0]
                    if len(match) and match[0] != i:
                        rows[i].append((int(match[0]), fused.position[k], False))
        width = max(1, max(len(r) for r in rows))
        ids = np.full((n, width), -1, dtype=np.int64)
        rel = np.zeros((n, width, 3))
        code = np.zeros((n, width), dtype=bool)
        for i, r in enumerate(rows):
            for c, (j, pos, is_active) in enumerate(sorted(r, key=lambda x: x[0])):
                ids[i, c], rel[i, c], code[i, c] = j, pos, is_active
        ids[~state.flying] = -1
        vel = self._velocities(t, ids, rel, state.mavs.p)
        has_escape = self.sc.params.has_escape
        predators = Padded(pred_rel[:, None, :] if has_escape else np.zeros((n, 0, 3)),
                           (sees & state.flying)[:, None] if has_escape else np.zeros((n, 0), bool))
        if self.sc.spec.predator.sensing == "states":
            predators = self._shared_predator(state, state.mavs.p)
        # Messages travel by radio, not by sight: every other MAV is a candidate sender.
        radio = cdist(state.mavs.p, state.mavs.p)
        np.fill_diagonal(radio, np.inf)
        senders = np.broadcast_to(np.arange(n), (n, n))
        return SwarmObservation(position=state.mavs.p, velocity=state.mavs.v, nbr_ids=ids, nbr_rel=rel,
                                nbr_vel=vel, nbr_active_code=code, predators=predators,
                                obstacles=self._obstacles(state),
                                reported=self._reported(t, state, radio, senders, np.isfinite(radio)))
