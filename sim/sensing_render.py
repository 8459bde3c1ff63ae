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
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from controller.swarm import ACTIVE, Padded, SwarmObservation
from sim.engine import WorldState, make_world
from sim.sensing_model import UvdarModelSensing
from synth_data import scene as sc
from synth_data.analytic import AnalyticRenderer, SensorParams
from synth_data.photometry import calibrate_photometry
from uvdar.camera import default_rig, named_rig
from uvdar.decode import DecoderParams, UvdarDecoder, fuse_rig
from uvdar.markers import CodeBook, generate_codes, load_codes, load_layout
from uvdar.pose import Photometry

Vec = NDArray[np.float64]
FPS = 60.0
MAX_RANGE_STD = 2.5  # m: a fused estimate with a longer range spread has a bearing only
CHI2_GATE = {2: 9.21, 3: 11.34}  # 99 % quantiles of chi^2 with 2 and 3 degrees of freedom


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


@dataclass
class _Remembered:
    x: Vec  # (6,) world position and velocity
    P: Vec  # (6, 6) their covariance
    t: float  # s, time of x
    t_fix: float  # s, last estimate with a range
    t_seen: float  # s, last estimate of any kind
    active: bool


def _unit(v: Vec) -> Vec:
    return v / max(float(np.linalg.norm(v)), 1e-9)


def _across(rel: Vec) -> Vec:
    """Projector onto the plane across the ray of ``rel``."""
    unit = _unit(rel)
    return np.eye(3) - np.outer(unit, unit)


def range_std(rel: Vec, cov: Vec) -> float:
    """Standard deviation (m) of an estimate's range: of ``cov`` along the bearing of ``rel``."""
    unit = _unit(rel)
    return float(np.sqrt(max(unit @ cov @ unit, 0.0)))


def bearing_only(rel: Vec, cov: Vec) -> bool:
    """Whether an estimate has a bearing only: its range spread is ``MAX_RANGE_STD`` or more (a
    single spot at the decoder's default range)."""
    return range_std(rel, cov) >= MAX_RANGE_STD


def _constant_velocity(dt: float, accel_std: float) -> tuple[Vec, Vec]:
    """Transition F and process noise Q over ``dt`` of a constant-velocity model driven by white
    acceleration of spectral density ``accel_std``^2 (the continuous white-noise model)."""
    eye = np.eye(3)
    f = np.block([[eye, dt * eye], [np.zeros((3, 3)), eye]])
    q = accel_std**2 * np.block([[dt**3 / 3 * eye, dt**2 / 2 * eye], [dt**2 / 2 * eye, dt * eye]])
    return f, q


class NeighbourMemory:
    """What one MAV keeps of the vehicles it sees between frames (beyond the thesis, whose
    controller sees only what the current frames show).

    Each remembered vehicle is a constant-velocity Kalman filter on its world position and
    velocity (white acceleration of ``accel_std`` m/s^2). A vehicle decoded with a range (the
    spread of two or more spots) updates it with the decoded position and its covariance; the
    first such estimate starts the filter (velocity 0 +- ``speed_std`` m/s). An estimate without
    a range (a single spot: the decoder's default range) is a bearing: it corrects the filter's
    position and velocity across the line of sight only (a consider update: the range and the
    closing speed are the filter's own), with the decoder's angular spread taken at the filter's
    range plus ``spot_offset`` (the spot is one LED, not the centre), so a vehicle closing
    head-on in the rig's blind cones, seen as one spot until the MAVs meet, keeps closing at the
    velocity estimated before. A vehicle the decoder lost
    (blind seam, a hub in the way, the dark frames of a code switch) is predicted on for
    ``hold`` seconds; a vehicle first seen with the shared active-mode code is the remembered
    neighbour that fits it best within the filters' 99 % gates, if any. Bearing-only sightings
    keep a vehicle for at most ``keep`` seconds after its last range. Velocities stay within
    ``v_max``, the vehicles' top speed. A spot's brightness bounds the range from above
    (``uvdar.pose.Photometry``): a vehicle seen as one spot only starts at its bound (range
    standard deviation half of it), and a filter beyond the bound is projected back onto it
    (estimate projection for an inequality constraint). Positions handed to the controller
    lie ``margin`` standard deviations of the range nearer than the estimate (at least
    ``floor`` m away): when the range is uncertain, the neighbour is taken as the near end of
    it. ``hold`` 0: no memory.
    """

    def __init__(self, hold: float, v_max: float = np.inf, accel_std: float = 2.0, speed_std: float = 2.0,
                 keep: float = 5.0, margin: float = 1.0, floor: float = 1.5,
                 spot_offset: float = 0.0) -> None:
        self.hold, self.v_max, self.accel_std = hold, v_max, accel_std
        self.speed_std, self.keep, self.margin, self.floor = speed_std, keep, margin, floor
        self.spot_offset = spot_offset
        self.known: dict[int, _Remembered] = {}

    def forget(self, t: float) -> None:
        """Drop the vehicles not seen for ``hold`` s or not ranged for ``keep`` s, and predict the
        others to ``t``."""
        self.known = {k: m for k, m in self.known.items()
                      if t - m.t_seen <= self.hold and t - m.t_fix <= self.keep}
        for m in self.known.values():
            self._predict(m, t)

    def _predict(self, m: _Remembered, t: float) -> None:
        if t > m.t:
            f, q = _constant_velocity(t - m.t, self.accel_std)
            m.x, m.P, m.t = f @ m.x, f @ m.P @ f.T + q, t  # KF time update

    def predicted(self, key: int, t: float, own: Vec) -> Vec:
        """Relative position of ``key`` at ``t`` from ``own`` (world), the filter's estimate."""
        m = self.known[key]
        self._predict(m, t)
        return m.x[:3] - own

    def cautious(self, key: int, own: Vec) -> Vec:
        """Relative position handed to the controller: ``margin`` range standard deviations
        nearer than the estimate along its bearing, at least ``floor`` m (never farther than
        the estimate)."""
        m = self.known[key]
        rel = m.x[:3] - own
        r = float(np.linalg.norm(rel))
        return _unit(rel) * min(r, max(self.floor, r - self.margin * range_std(rel, m.P[:3, :3])))

    def at_bound(self, rel: Vec, cov: Vec, range_max: float) -> tuple[Vec, Vec]:
        """A bearing ``rel`` (covariance ``cov``) placed at the range bound ``range_max``: its
        position there, and a covariance of standard deviation ``range_max``/2 along the ray and
        the bearing's spread across it at that range, plus ``spot_offset``."""
        unit = _unit(rel)
        across = _across(rel)
        scale = range_max / max(float(np.linalg.norm(rel)), 1e-9)
        along = (range_max / 2) ** 2 * np.outer(unit, unit)
        return unit * range_max, scale**2 * across @ cov @ across + self.spot_offset**2 * across + along

    def _start(self, position: Vec, cov: Vec) -> tuple[Vec, Vec]:
        """State and covariance of a filter started at ``position`` (covariance ``cov``), at rest
        +- ``speed_std`` m/s."""
        p = np.zeros((6, 6))
        p[:3, :3], p[3:, 3:] = cov, self.speed_std**2 * np.eye(3)
        return np.concatenate([position, np.zeros(3)]), p

    @staticmethod
    def _behind(m: _Remembered, own: Vec, rel: Vec) -> bool:
        """Whether the bearing of ``rel`` points away from ``m`` (the ray, not the line)."""
        return bool(rel @ (m.x[:3] - own) <= 0.0)

    def _measurement(self, m: _Remembered, own: Vec, rel: Vec, cov: Vec,
                     bearing: bool) -> tuple[Vec, Vec, Vec]:
        """Innovation ``y``, its model ``H`` and noise ``R`` of an estimate against ``m``: the
        position (3 rows), or for a bearing the residual across the ray (2 rows, in a basis
        orthogonal to it: the distance along the ray is unobserved). A bearing's spread across
        the ray is the decoder's angular spread taken at the filter's range, not at the
        decoder's default range, plus ``spot_offset`` (the spot is an LED, not the vehicle's
        centre): trusted at the wrong range, bearings taken over the observer's own motion
        triangulate a range the spot never gave."""
        if bearing:
            e = np.linalg.svd(_across(rel))[0][:, :2]
            h = np.zeros((2, 6))
            h[:, :3] = e.T
            scale = float(np.linalg.norm(m.x[:3] - own)) / max(float(np.linalg.norm(rel)), 1e-9)
            noise = scale**2 * e.T @ cov @ e + self.spot_offset**2 * np.eye(2)
            return -e.T @ (m.x[:3] - own), h, noise
        return own + rel - m.x[:3], np.hstack([np.eye(3), np.zeros((3, 3))]), cov

    def _distance(self, m: _Remembered, own: Vec, rel: Vec, cov: Vec, bearing: bool) -> float:
        """Mahalanobis distance squared of an estimate from ``m``, over its gate (1: on it);
        infinite for a bearing pointing away from ``m``."""
        if bearing and self._behind(m, own, rel):
            return np.inf
        y, h, noise = self._measurement(m, own, rel, cov, bearing)
        d2 = float(y @ np.linalg.solve(h @ m.P @ h.T + noise, y))
        return d2 / CHI2_GATE[len(y)]

    def associate(self, t: float, own: Vec, sightings: list[tuple[Vec, Vec]],
                  exclude: set[int]) -> list[int | None]:
        """The remembered vehicle (or None) of each unnamed sighting (relative position,
        covariance): the assignment of least total Mahalanobis distance within the gates (a
        vehicle first seen with the shared active-mode code), among the vehicles not in
        ``exclude``."""
        keys = [k for k in self.known if k not in exclude]
        if not keys or not sightings:
            return [None] * len(sightings)
        for k in keys:
            self._predict(self.known[k], t)
        bearing = [bearing_only(rel, cov) for rel, cov in sightings]
        cost = np.array([[self._distance(self.known[k], own, rel, cov, b) for k in keys]
                         for (rel, cov), b in zip(sightings, bearing)])
        rows, cols = linear_sum_assignment(np.minimum(cost, 1e6))
        out: list[int | None] = [None] * len(sightings)
        for r, c in zip(rows, cols):
            if cost[r, c] <= 1.0:
                out[r] = keys[c]
        return out

    def observe(self, key: int, t: float, own: Vec, rel: Vec, cov: Vec, active: bool,
                range_max: float = np.inf) -> Vec | None:
        """Fuse an estimate (relative position ``rel``, covariance ``cov``, range at most
        ``range_max``) of vehicle ``key``; returns its relative position for the controller, or
        None for a bearing-only estimate of a vehicle not remembered and without a bound (its
        range is unknown). A range outside the gate of a vehicle ranged within ``hold`` s counts
        as a bearing only (a wrong pairing of spots); one of a vehicle ranged longer ago restarts
        its filter. A bearing pointing away from the prediction (the vehicle passed the
        observer) restarts it ``floor`` m along the ray."""
        bearing = bearing_only(rel, cov)
        m = self.known.get(key)
        if m is not None:
            self._predict(m, t)
            if not bearing and self._distance(m, own, rel, cov, bearing) > 1.0:
                if t - m.t_fix > self.hold:
                    m = None
                else:
                    bearing = True
            if bearing and m is not None and self._behind(m, own, rel):
                # Seen on the other side of the prediction: the vehicle passed by (or through)
                # the predicted point; it starts again at the near end of the ray, ``floor``.
                m.x, m.P = self._start(own + self.floor * _unit(rel), cov)
                m.t_seen, m.active = t, active
                return self.cautious(key, own)
        if m is None:
            if bearing:
                if not np.isfinite(range_max):
                    return None
                rel, cov = self.at_bound(rel, cov, range_max)
            self.known[key] = _Remembered(*self._start(own + rel, cov), t, t, t, active)
            return self.cautious(key, own)
        y, h, noise = self._measurement(m, own, rel, cov, bearing)
        s = h @ m.P @ h.T + noise
        gain = np.linalg.solve(s, h @ m.P).T  # K = P H^T S^-1 (S symmetric)
        if bearing:
            # Range is unobservable from bearings while observer and vehicle move at constant
            # velocity (bearing-only tracking needs an observer manoeuvre): the optimal gain would
            # still move the range along its correlations, and it pulls it in. The update corrects
            # position and velocity across the ray only (a consider, or Schmidt, update).
            across = _across(rel)
            gain = np.vstack([across @ gain[:3], across @ gain[3:]])
        m.x = m.x + gain @ y  # KF measurement update
        i_kh = np.eye(6) - gain @ h
        m.P = i_kh @ m.P @ i_kh.T + gain @ noise @ gain.T  # Joseph form: right for any gain
        m.P = (m.P + m.P.T) / 2
        speed = float(np.linalg.norm(m.x[3:]))
        if speed > self.v_max:  # a vehicle no faster than its top speed (state constraint)
            m.x[3:] *= self.v_max / speed
        reach = m.x[:3] - own
        if np.linalg.norm(reach) > range_max:  # no farther than the brightness allows
            m.x[:3] = own + _unit(reach) * range_max
        m.t_seen, m.active = t, active
        if not bearing:
            m.t_fix = t
        return self.cautious(key, own)


@functools.lru_cache(maxsize=4)
def _photometry(sensor: SensorParams) -> Photometry:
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
        photometry = _photometry(SensorParams()) if sc_.spec.uvdar_photometry else None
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
        for i in range(n):
            latest = {}
            for cam, renderer, decoder in zip(self.rig, self.renderers[i], self.decoders[i]):
                est = None
                t0 = time.perf_counter()
                frames = renderer.render_batch(frame_times) if len(frame_times) else []
                t1 = time.perf_counter()
                for f in frames[:-1]:  # only the last frame's estimates reach the controller
                    decoder.update(f.image, int(round(f.t * FPS)), f.t)
                if frames:
                    est = decoder.process(frames[-1].image, int(round(frames[-1].t * FPS)), frames[-1].t)
                self.timing["render_s"] += t1 - t0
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
