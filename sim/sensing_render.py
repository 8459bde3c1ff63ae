"""``--sensing render``: the real UVDAR pipeline in the closed loop.

Every MAV carries the scenario's rig (``uvdar_rig``; the thesis' two UV fisheyes facing left
and right by default, or a third facing back). At each control
step the frames of the last control period are rendered at 60 Hz by the analytic
renderer from the recorded motion of all vehicles, decoded by ``UvdarDecoder`` per
camera, and the rig's cameras fused (``fuse_rig``) into body-frame (here world-aligned:
the vehicles do not yaw) positions of the decoded targets: MAV identities, the
predator's own code, and the shared active-mode code (a MAV in Active mode loses its
identity while it escapes, as on the real system). A MAV's LEDs show the active-mode
code while its escape mode is Active.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.distance import cdist

from controller.swarm import ACTIVE, Padded, SwarmObservation
from controller.tracking import NeighbourMemory, bearing_only
from sim.sensing import WorldState
from sim.sensing_model import UvdarModelSensing
from sim.world import make_world
from synth_data import scene as sc
from synth_data.analytic import AnalyticRenderer, SensorParams, render_many
from synth_data.photometry import calibrate_photometry
from uvdar.camera import default_rig, named_rig
from uvdar.decode import DecoderParams, UvdarDecoder, fuse_rig
from uvdar.markers import CodeBook, generate_codes, load_codes, load_layout
from uvdar.pose import Photometry

Vec = NDArray[np.float64]
FPS = 60.0


class History:
    """Recorded positions of all vehicles (MAVs, then the predator) at the physics steps."""

    def __init__(self, keep: float = 2.0) -> None:
        self.t: list[float] = []
        self.p: list[Vec] = []
        self.keep = keep
        self._last: tuple[bytes, Vec] | None = None  # the last query: every vehicle of every rig asks it

    def record(self, t: float, positions: Vec) -> None:
        self.t.append(t)
        self.p.append(positions.copy())
        while self.t and self.t[0] < t - self.keep:
            self.t.pop(0)
            self.p.pop(0)
        self._last = None

    def at(self, times: Vec) -> Vec:
        """Positions ``(T, N+1, 3)`` at ``times``, interpolated between records."""
        key = np.asarray(times, dtype=np.float64).tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        tt = np.asarray(self.t)
        pp = np.stack(self.p)
        k = np.clip(np.searchsorted(tt, times) - 1, 0, len(tt) - 1)
        k1 = np.minimum(k + 1, len(tt) - 1)
        span = np.maximum(tt[k1] - tt[k], 1e-9)
        w = np.clip((times - tt[k]) / span, 0.0, 1.0)[:, None, None]
        out = pp[k] * (1 - w) + pp[k1] * w
        out.flags.writeable = False  # shared by all callers of the same times
        self._last = (key, out)
        return out


@functools.lru_cache(maxsize=4)
def rig_photometry(sensor: SensorParams) -> Photometry:
    """The rig's cameras' photometric calibration on the analytic renderer (once a process,
    ~3 s: the cameras of the default rig are one model)."""
    return calibrate_photometry(default_rig().cameras[0], load_layout(), load_codes(bit_rate=FPS), sensor)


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

    # Frames rendered and decoded as the lit blocks over their analytic background
    # (``uvdar.sparse``): the decoder's markers are those of the dense frames, at the cost of
    # the LEDs in view instead of the pixels of the frame. False: dense frames.
    sparse = True
    # Sparse frames of every camera of every MAV rendered in passes over many cameras
    # (``render_many``: each camera's frames those it renders alone). False: camera by camera.
    batched = True

    def __init__(self, sc_, channel, rng: np.random.Generator, control_dt: float) -> None:
        super().__init__(sc_, channel, rng, control_dt)
        # Neighbour velocities are finite differences (3.5) of what NeighbourMemory hands on,
        # its filtered tracks; ``tracking: kalman`` filters the fitted sensor's raw estimates.
        self.trackers = None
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
        rig = named_rig(sc_.spec.uvdar_rig)
        self.rig = rig
        self.scenes, self.renderers, self.decoders = [], [], []
        photometry = rig_photometry(SensorParams()) if sc_.spec.uvdar_photometry else None
        # LED clocks run a random part of a bit ahead of the cameras, away from the bit edges (an
        # exposure across an edge reads half a bit: the tolerated bit error), and each vehicle's
        # sequence starts at its own bit (their clocks are not synchronised).
        offsets = rng.uniform(0.3, 0.7, n + 1) / FPS
        start = rng.spawn(1)[0].integers(0, max(len(b) for b in codes.bits), n + 1)  # its own stream
        offsets = offsets + start / FPS
        vehicles = [sc.Target(int(self.identity[j]), Recorded(self.history, j), layout,
                              clock_offset=offsets[j]) for j in range(n)]
        vehicles.append(sc.Target(int(self.book.predator_target), Recorded(self.history, n), layout,
                                  clock_offset=offsets[n]))
        # Every vehicle's LEDs placed once per batch of frames, for all observers (Scene.within).
        swarm = sc.Scene(observer=Recorded(self.history, 0), rig=rig, targets=tuple(vehicles),
                         codebook=self.book, obstacles=obstacles)
        for i in range(n):
            others = [j for j in range(n) if j != i]
            seen = np.array(others + [n], dtype=np.int64)
            scene = sc.Scene(observer=Recorded(self.history, i), rig=rig,
                             targets=tuple(vehicles[j] for j in seen.tolist()), codebook=self.book,
                             obstacles=obstacles, within=(swarm, seen))
            self.scenes.append((scene, others))
            self.renderers.append([AnalyticRenderer(scene, cam, SensorParams(),
                                                    seed=int(rng.integers(1 << 30))) for cam in rig])
            params = DecoderParams(shared_targets=(self.book.active_target,))
            self.decoders.append([UvdarDecoder(cam.model, layout, codes, FPS, params, photometry=photometry)
                                  for cam in rig])
        hold = sc_.spec.uvdar_hold
        offset = float(np.max(np.linalg.norm(layout.position, axis=1)))  # farthest LED from the centre
        self.memory = [NeighbourMemory(hold, sc_.spec.swarm.limits.v_max, spot_offset=offset)
                       for _ in range(n)]
        # The predator as estimated (margin 0): Active mode starts when the estimate is within
        # d_E1 (4.4.1), not a standard deviation before.
        self.predator_memory = [NeighbourMemory(hold, sc_.predator.limits.v_max, margin=0.0,
                                                spot_offset=offset) for _ in range(n)]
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

    def _remembered(self, i: int, t: float, own: Vec,
                    seen: list[tuple[int | None, int, Vec, Vec, bool, float]],
                    n: int) -> list[tuple[int, Vec, bool]]:
        """Rows (id, relative position, active code) of observer ``i`` from its decoded
        neighbours ``seen`` (MAV index or None, id, position, covariance, active code, range
        bound) and its ``NeighbourMemory``; without memory (``uvdar_hold`` 0) the decoded
        estimates as they are."""
        memory = self.memory[i]
        if memory.hold <= 0:
            return [(out, rel, active) for _, out, rel, _, active, _ in seen]
        memory.forget(t)
        taken = {key for key, *_ in seen if key is not None}
        unnamed = [k for k, (key, *_) in enumerate(seen) if key is None]
        # An unnamed escaping vehicle: the remembered one that fits it.
        sightings = [(seen[k][2], seen[k][3]) for k in unnamed]
        matched = dict(zip(unnamed, memory.associate(t, own, sightings, taken)))
        rows = []
        for k, (key, out, rel, cov, active, range_max) in enumerate(seen):
            if key is None:
                key = matched[k]
                if key is None:  # as decoded; a single spot no farther than its bound allows
                    if bearing_only(rel, cov) and np.isfinite(range_max):
                        rel = memory.at_bound(rel, cov, range_max)[0]
                    rows.append((out, rel, active))
                    continue
                out = n + key
                taken.add(key)
            fused = memory.observe(key, t, own, rel, cov, active, range_max)
            rows.append((out, rel if fused is None else fused, active))
        for key, m in memory.known.items():
            if key not in taken:  # lost: predicted on
                rows.append((n + key if m.active else key, memory.cautious(key, own), m.active))
        return rows

    def _predator(self, i: int, t: float, own: Vec, seen: tuple[Vec, Vec, float] | None) -> Vec | None:
        """Where observer ``i`` places the predator from its decoded code (position,
        covariance, range bound), or None. A predator seen as one LED spot has no range:
        without memory it cannot be placed within d_E1, so it does not count as detected; with
        memory its range is its track's (or its brightness bound's), and a predator lost for
        less than ``uvdar_hold`` is predicted on."""
        memory = self.predator_memory[i]
        if memory.hold <= 0:
            return seen[0] if seen is not None and not bearing_only(seen[0], seen[1]) else None
        memory.forget(t)
        if seen is not None:
            return memory.observe(0, t, own, seen[0], seen[1], False, seen[2])
        return memory.cautious(0, own) if 0 in memory.known else None

    def _pseudo_id(self, instance: int, n: int) -> tuple[int | None, int]:
        """The MAV (or None) and a neighbour id (>= n, never a MAV's) for an instance label of
        the active-mode code: MAV j and n + j for the markers the decoder followed from j's own
        code; other labels None and above 2n (even: another target's code, odd: a vehicle
        first seen with f_AM)."""
        if instance >= 0:
            match = np.nonzero(self.identity == instance)[0]
            if len(match):
                return int(match[0]), n + int(match[0])
            return None, 2 * n + 2 * instance
        return None, 2 * n + 2 * (-instance) + 1

    def perceive(self, state: WorldState, t: float) -> SwarmObservation:
        n = len(state.mavs.p)
        self._switch_codes(t)
        start = max(self.t_rendered, self.history.t[0] if self.history.t else t)
        frame_times = np.arange(np.floor(start * FPS) + 1, np.floor(t * FPS) + 1) / FPS
        self.t_rendered = t
        rows: list[list[tuple[int, Vec, bool]]] = [[] for _ in range(n)]
        own = state.mavs.p
        pred_rel = np.zeros((n, 3))
        sees = np.zeros(n, dtype=bool)
        t0 = time.perf_counter()
        # Every camera of every MAV in passes over many cameras (render_many: each camera's
        # frames are those it renders alone).
        cameras = [r for rs in self.renderers for r in rs]
        if not len(frame_times):
            rendered = [[] for _ in cameras]
        elif self.sparse and self.batched:
            rendered = render_many(cameras, frame_times)
        else:
            rendered = [r.render_batch(frame_times, sparse=self.sparse, truth=False) for r in cameras]
        self.timing["render_s"] += time.perf_counter() - t0
        per_mav = len(self.rig.cameras)
        for i in range(n):
            latest = {}
            mine = rendered[i * per_mav:(i + 1) * per_mav]  # this MAV's cameras, in the rig's order
            for cam, decoder, frames in zip(self.rig, self.decoders[i], mine):
                est = None
                t1 = time.perf_counter()
                for f in frames[:-1]:  # only the last frame's estimates reach the controller
                    decoder.update(f.image, int(round(f.t * FPS)), f.t)
                if frames:
                    est = decoder.process(frames[-1].image, int(round(frames[-1].t * FPS)), frames[-1].t)
                self.timing["decode_s"] += time.perf_counter() - t1
                self.timing["frames"] += len(frames)
                if est is not None:
                    latest[cam.name] = est
            seen: list[tuple[int | None, int, Vec, Vec, bool, float]] = []
            predator: tuple[Vec, Vec, float] | None = None
            fused = fuse_rig(latest, self.rig) if latest else None
            for k in range(len(fused) if fused is not None else 0):
                target, cov, bound = int(fused.target[k]), fused.covariance[k], float(fused.range_max[k])
                if target == self.book.predator_target:
                    predator = (fused.position[k], cov, bound)
                elif target == self.book.active_target:
                    # An escaping MAV shows no identity; the decoder still tells the MAVs that
                    # share the code apart (its instance labels), which key them here.
                    key, out = self._pseudo_id(int(fused.instance[k]), n)
                    seen.append((key, out, fused.position[k], cov, True, bound))
                else:
                    match = np.nonzero(self.identity == target)[0]
                    if len(match) and match[0] != i:
                        j = int(match[0])
                        seen.append((j, j, fused.position[k], cov, False, bound))
            rows[i] = self._remembered(i, t, own[i], seen, n)
            rel_pred = self._predator(i, t, own[i], predator)
            if rel_pred is not None:
                pred_rel[i], sees[i] = rel_pred, bool(self.seers[i])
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
        if self.sc.predator.sensing == "states":
            predators = self._shared_predator(state, state.mavs.p)
        # Messages travel by radio, not by sight: every other MAV is a candidate sender.
        radio = cdist(state.mavs.p, state.mavs.p)
        np.fill_diagonal(radio, np.inf)
        senders = np.broadcast_to(np.arange(n), (n, n))
        return SwarmObservation(position=state.mavs.p, velocity=state.mavs.v, nbr_ids=ids, nbr_rel=rel,
                                nbr_vel=vel, nbr_active_code=code, predators=predators,
                                obstacles=self._obstacles(state),
                                reported=self._reported(t, state, radio, senders, np.isfinite(radio)))
