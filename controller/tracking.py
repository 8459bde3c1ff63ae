"""Kalman tracking of neighbours' positions and velocities (filterpy).

The thesis differentiates UVDAR positions (3.5), which turns a 1.35 m position
error into velocity noise that falsely triggers Passive mode (4.8). Here each
neighbour id gets a linear Kalman filter fed with positions and their
covariances; its velocity estimate replaces the finite difference.

Frames and units: positions are in whatever frame the caller feeds (feed
world-frame positions, own odometry plus the relative measurement, to get
world-frame velocities); metres, seconds. State order ``[x y z vx vy vz]``
(constant velocity) or ``[x y z vx vy vz ax ay az]`` (constant acceleration).

``NeighbourTracker`` tracks by id (states sharing, the UVDAR sensor model);
``NeighbourMemory`` is the bearing-aware memory of render sensing, which also places
vehicles seen as a single spot (a bearing only) and ones its decoder lost for a while.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import Enum

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from controller.escape import Neighbours

Vec = NDArray[np.float64]


class MotionModel(str, Enum):
    """Kinematic model of a track."""

    CONSTANT_VELOCITY = "cv"
    CONSTANT_ACCELERATION = "ca"

    @property
    def order(self) -> int:
        """Number of derivatives in the state (1 for CV, 2 for CA)."""
        return 1 if self is MotionModel.CONSTANT_VELOCITY else 2


def transition(model: MotionModel, dt: float) -> tuple[Vec, Vec]:
    """State transition F and the white-jerk/acceleration process noise shape Q/q for ``dt``.

    Q is the discretised continuous white-noise model (Bar-Shalom): for CV the noise
    is white acceleration of spectral density q (m^2 s^-3), for CA white jerk.
    """
    k = model.order + 1
    eye = np.eye(3)
    f1 = np.array([[dt ** (j - i) / _fact(j - i) if j >= i else 0.0 for j in range(k)]
                   for i in range(k)])
    q1 = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            p = 2 * (k - 1) + 1 - i - j
            q1[i, j] = dt**p / (p * _fact(k - 1 - i) * _fact(k - 1 - j))
    return np.kron(f1, eye), np.kron(q1, eye)


def _fact(n: int) -> float:
    out = 1.0
    for i in range(2, n + 1):
        out *= i
    return out


def predict(x: Vec, P: Vec, F: Vec, Q: Vec) -> tuple[Vec, Vec]:
    """Kalman prediction: x = F x, P = F P F' + Q."""
    return F @ x, F @ P @ F.T + Q


def update(x: Vec, P: Vec, z: Vec, R: Vec, H: Vec) -> tuple[Vec, Vec, float]:
    """Kalman update with measurement z ``(3,)``; returns x, P and the squared Mahalanobis
    distance of the innovation."""
    y = z - H @ x  # innovation
    S = H @ P @ H.T + R  # S = H P H' + R
    K = np.linalg.solve(S, H @ P).T  # K = P H' S^-1 (S symmetric)
    I_KH = np.eye(len(x)) - K @ H
    P_new = I_KH @ P @ I_KH.T + K @ R @ K.T  # Joseph form
    return x + K @ y, P_new, float(y @ np.linalg.solve(S, y))


@dataclass(frozen=True)
class TrackerParams:
    """Tuning of the neighbour tracker."""

    model: MotionModel = MotionModel.CONSTANT_VELOCITY
    q: float = 1.0  # m^2 s^-3 (CV) or m^2 s^-5 (CA): process noise spectral density
    initial_velocity_std: float = 3.0  # m/s, prior on a new track's velocity
    initial_acceleration_std: float = 2.0  # m/s^2 (CA only)
    max_age: float = 2.0  # s without a measurement before a track is dropped
    gate: float | None = 16.27  # squared Mahalanobis gate (chi2 3 dof, p=0.999); None: off
    history: int = 32  # measurements kept for replaying out-of-order ones

    def __post_init__(self) -> None:
        object.__setattr__(self, "model", MotionModel(self.model))
        for name in ("q", "initial_velocity_std", "initial_acceleration_std", "max_age"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TrackerParams.{name} must be positive")
        if self.history < 1:
            raise ValueError("TrackerParams.history must be at least 1")


@dataclass(frozen=True)
class TrackEstimate:
    """Estimates of all live tracks at one time: one row per neighbour id."""

    ids: NDArray[np.int64]  # (n,)
    position: Vec  # (n, 3) m
    velocity: Vec  # (n, 3) m/s
    position_cov: Vec  # (n, 3, 3) m^2
    velocity_cov: Vec  # (n, 3, 3) m^2/s^2

    def __post_init__(self) -> None:
        n = len(self.ids)
        for name, shape in (("position", (n, 3)), ("velocity", (n, 3)), ("position_cov", (n, 3, 3)),
                            ("velocity_cov", (n, 3, 3))):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"TrackEstimate.{name} must have shape {shape}")

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, mask: NDArray[np.bool_] | slice) -> TrackEstimate:
        return TrackEstimate(self.ids[mask], self.position[mask], self.velocity[mask],
                             self.position_cov[mask], self.velocity_cov[mask])

    def to_neighbours(self, own_position: ArrayLike,
                      active_code: NDArray[np.bool_] | None = None) -> Neighbours:
        """The tracks as the controller's ``Neighbours``: positions relative to the agent at
        ``own_position`` (same frame as the tracks), filtered velocities."""
        own = np.asarray(own_position, dtype=np.float64).reshape(1, 3)
        return Neighbours(ids=self.ids, rel_pos=self.position - own, velocity=self.velocity,
                          active_code=active_code)


@dataclass
class _Entry:
    t: float
    z: Vec
    R: Vec
    x: Vec  # state after the update
    P: Vec


class Track:
    """One neighbour's filter: a filterpy ``KalmanFilter`` plus timing and replay."""

    def __init__(self, t: float, z: Vec, R: Vec, params: TrackerParams) -> None:
        self.params = params
        dim = 3 * (params.model.order + 1)
        self.kf = KalmanFilter(dim_x=dim, dim_z=3)
        self.kf.H = np.hstack([np.eye(3), np.zeros((3, dim - 3))])
        self._init_state(z, R)
        self.t = t
        self.t_last_update = t
        self.n_updates = 1
        self.n_rejected = 0
        self.n_out_of_order = 0
        self._history: deque[_Entry] = deque(maxlen=params.history)
        self._history.append(_Entry(t, z, R, self.kf.x.copy(), self.kf.P.copy()))

    def _init_state(self, z: Vec, R: Vec) -> None:
        dim = self.kf.dim_x
        self.kf.x = np.zeros(dim)
        self.kf.x[:3] = z
        P = np.zeros((dim, dim))
        P[:3, :3] = R
        P[3:6, 3:6] = np.eye(3) * self.params.initial_velocity_std**2
        if dim == 9:
            P[6:, 6:] = np.eye(3) * self.params.initial_acceleration_std**2
        self.kf.P = P

    def predict_to(self, t: float) -> None:
        """Propagate the filter to time ``t`` (no-op for ``t`` at or before the filter time)."""
        dt = t - self.t
        if dt <= 0.0:
            return
        F, Qs = transition(self.params.model, dt)
        self.kf.F = F
        self.kf.Q = Qs * self.params.q
        self.kf.predict()
        self.t = t

    def _update(self, t: float, z: Vec, R: Vec) -> bool:
        self.predict_to(t)
        y = z - self.kf.H @ self.kf.x
        S = self.kf.H @ self.kf.P @ self.kf.H.T + R
        d2 = float(y @ np.linalg.solve(S, y))
        if self.params.gate is not None and d2 > self.params.gate:
            self.n_rejected += 1
            return False
        self.kf.update(z, R=R)
        self.t_last_update = max(self.t_last_update, t)
        self.n_updates += 1
        return True

    def add(self, t: float, z: Vec, R: Vec) -> bool:
        """Fuse the position ``z`` (3,) with covariance ``R`` (3,3) measured at ``t``.

        A measurement older than the filter's time is inserted where it belongs and
        the later ones are replayed; one older than the kept history is dropped.
        Returns whether it was used.
        """
        if t >= self.t:
            used = self._update(t, z, R)
            if used:
                self._history.append(_Entry(t, z, R, self.kf.x.copy(), self.kf.P.copy()))
            return used
        self.n_out_of_order += 1
        entries = list(self._history)
        before = [e for e in entries if e.t <= t]
        if not before:
            return False
        anchor = before[-1]
        later = [e for e in entries if e.t > t]
        self._history = deque(before, maxlen=self.params.history)
        self.kf.x, self.kf.P, self.t = anchor.x.copy(), anchor.P.copy(), anchor.t
        used = False
        for e in [_Entry(t, z, R, anchor.x, anchor.P), *later]:
            ok = self._update(e.t, e.z, e.R)
            used = used or (ok and e.t == t)
            if ok:
                self._history.append(_Entry(e.t, e.z, e.R, self.kf.x.copy(), self.kf.P.copy()))
        return used


class NeighbourTracker:
    """Kalman filters of all neighbours, keyed by id; handles misses, late data and loss."""

    def __init__(self, params: TrackerParams | None = None) -> None:
        self.params = params or TrackerParams()
        self.tracks: dict[int, Track] = {}

    def update(self, t: float, ids: ArrayLike, positions: ArrayLike, covariances: ArrayLike) -> None:
        """Fuse measurements taken at ``t`` (s): ids ``(n,)``, positions ``(n,3)`` m,
        covariances ``(n,3,3)`` m^2. A new id starts a track."""
        ids_arr = np.asarray(ids, dtype=np.int64).reshape(-1)
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        cov = np.asarray(covariances, dtype=np.float64).reshape(-1, 3, 3)
        if not (len(ids_arr) == len(pos) == len(cov)):
            raise ValueError("ids, positions and covariances must have the same length")
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(cov))):
            raise ValueError("positions and covariances must be finite")
        for nid, z, R in zip(ids_arr, pos, cov):
            track = self.tracks.get(int(nid))
            if track is None:
                self.tracks[int(nid)] = Track(t, z, R, self.params)
            else:
                track.add(t, z, R)

    def estimate(self, t: float) -> TrackEstimate:
        """Predicted states of the live tracks at ``t``; tracks silent for ``max_age`` are dropped."""
        for nid in [i for i, tr in self.tracks.items() if t - tr.t_last_update > self.params.max_age]:
            del self.tracks[nid]
        ids = sorted(self.tracks)
        n = len(ids)
        pos = np.zeros((n, 3))
        vel = np.zeros((n, 3))
        pcov = np.zeros((n, 3, 3))
        vcov = np.zeros((n, 3, 3))
        for k, nid in enumerate(ids):
            tr = self.tracks[nid]
            F, Qs = transition(self.params.model, max(0.0, t - tr.t))
            x, P = predict(tr.kf.x, tr.kf.P, F, Qs * self.params.q)
            pos[k], vel[k] = x[:3], x[3:6]
            pcov[k], vcov[k] = P[:3, :3], P[3:6, 3:6]
        return TrackEstimate(np.asarray(ids, dtype=np.int64), pos, vel, pcov, vcov)


class PairTracker:
    """``NeighbourTracker``'s constant-velocity filters of every observer at once, for
    measurements whose covariance is isotropic (``variance`` times the identity) and that
    arrive in time order: the sensing of a whole swarm in one vectorised step.

    With an isotropic measurement noise, F, Q and H of the constant-velocity model act on
    each axis alike, so a track's covariance stays ``P1`` (2x2, position and velocity of one
    axis) times the identity of 3 and the filter is three identical scalar-position filters:
    the same predictions, updates (Joseph form), gate and drops as one filterpy
    ``KalmanFilter`` per track (``tests/controller/test_tracking.py`` holds them equal).
    Tracks are keyed by (observer, neighbour id).
    """

    def __init__(self, params: TrackerParams | None = None) -> None:
        self.params = params or TrackerParams()
        if self.params.model is not MotionModel.CONSTANT_VELOCITY:
            raise ValueError("PairTracker filters the constant-velocity model only")
        self.keys = np.zeros(0, np.int64)  # sorted observer * 2^32 + id
        self.x = np.zeros((0, 6))  # world position and velocity
        self.P = np.zeros((0, 2, 2))  # per-axis covariance of (position, velocity)
        self.t = np.zeros(0)  # s, time of x
        self.t_update = np.zeros(0)  # s, last accepted measurement

    @staticmethod
    def _key(observer: NDArray[np.int64], ids: NDArray[np.int64]) -> NDArray[np.int64]:
        return np.asarray(observer, np.int64) * (1 << 32) + np.asarray(ids, np.int64)

    def _find(self, key: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        idx = np.searchsorted(self.keys, key)
        found = idx < len(self.keys)
        found[found] = self.keys[idx[found]] == key[found]
        return idx, found

    def update(self, t: float, observer: ArrayLike, ids: ArrayLike, positions: ArrayLike,
               variances: ArrayLike) -> None:
        """Fuse positions ``(m,3)`` m of the neighbours ``ids`` ``(m,)`` seen by ``observer``
        ``(m,)`` at ``t`` (s), each with covariance ``variances`` ``(m,)`` m^2 times the
        identity; a new (observer, id) starts a track. Each pair at most once per call."""
        key = self._key(np.asarray(observer).reshape(-1), np.asarray(ids).reshape(-1))
        z = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        var = np.asarray(variances, dtype=np.float64).reshape(-1)
        if not (len(key) == len(z) == len(var)):
            raise ValueError("observer, ids, positions and variances must have the same length")
        if not (np.all(np.isfinite(z)) and np.all(var > 0)):
            raise ValueError("positions must be finite and variances positive")
        idx, found = self._find(key)
        k = idx[found]
        if len(k):
            if np.any(self.t[k] > t):
                raise ValueError(f"PairTracker.update at t={t} s is earlier than a track's time")
            x, P = self.x[k], self.P[k]
            dt = t - self.t[k]
            # Prediction (Track.predict_to): F1 = [[1, dt], [0, 1]], Q1 = q [[dt^3/3, dt^2/2], [dt^2/2, dt]].
            x = np.concatenate([x[:, :3] + dt[:, None] * x[:, 3:], x[:, 3:]], axis=1)
            p00 = P[:, 0, 0] + 2 * dt * P[:, 0, 1] + dt**2 * P[:, 1, 1]
            p01 = P[:, 0, 1] + dt * P[:, 1, 1]
            q = self.params.q
            P = np.stack([np.stack([p00 + q * dt**3 / 3, p01 + q * dt**2 / 2], axis=1),
                          np.stack([p01 + q * dt**2 / 2, P[:, 1, 1] + q * dt], axis=1)], axis=1)
            r = var[found]
            y = z[found] - x[:, :3]  # innovation
            s = P[:, 0, 0] + r  # S = H P H' + R, per axis
            d2 = np.einsum("ki,ki->k", y, y) / s
            ok = d2 <= self.params.gate if self.params.gate is not None else np.ones(len(k), bool)
            gain = P[:, :, 0] / s[:, None]  # K = P H' S^-1, (k, 2)
            # Joseph form (I - K H) P (I - K H)' + K R K', I - K H = [[1 - K0, 0], [-K1, 1]].
            a = np.zeros_like(P)
            a[:, 0, 0], a[:, 1, 0], a[:, 1, 1] = 1 - gain[:, 0], -gain[:, 1], 1.0
            P_new = a @ P @ np.swapaxes(a, 1, 2) + r[:, None, None] * gain[:, :, None] * gain[:, None, :]
            x_new = np.concatenate([x[:, :3] + gain[:, :1] * y, x[:, 3:] + gain[:, 1:] * y], axis=1)
            self.x[k] = np.where(ok[:, None], x_new, x)
            self.P[k] = np.where(ok[:, None, None], P_new, P)
            self.t[k] = t
            self.t_update[k] = np.where(ok, t, self.t_update[k])
        new = ~found
        if new.any():
            n_new = int(new.sum())
            P0 = np.zeros((n_new, 2, 2))
            P0[:, 0, 0], P0[:, 1, 1] = var[new], self.params.initial_velocity_std**2
            keys = np.concatenate([self.keys, key[new]])
            order = np.argsort(keys, kind="stable")
            self.keys = keys[order]
            self.x = np.concatenate([self.x, np.hstack([z[new], np.zeros((n_new, 3))])])[order]
            self.P = np.concatenate([self.P, P0])[order]
            self.t = np.concatenate([self.t, np.full(n_new, t)])[order]
            self.t_update = np.concatenate([self.t_update, np.full(n_new, t)])[order]

    def estimate(self, t: float, observer: ArrayLike, ids: ArrayLike) -> tuple[Vec, Vec, NDArray[np.bool_]]:
        """Predicted positions ``(m,3)`` m and velocities ``(m,3)`` m/s at ``t`` of the pairs
        asked for, and whether each has a live track ``(m,)``; tracks silent for ``max_age``
        are dropped first (``NeighbourTracker.estimate``)."""
        live = t - self.t_update <= self.params.max_age
        if not live.all():
            self.keys, self.x, self.P = self.keys[live], self.x[live], self.P[live]
            self.t, self.t_update = self.t[live], self.t_update[live]
        idx, found = self._find(self._key(np.asarray(observer).reshape(-1), np.asarray(ids).reshape(-1)))
        pos, vel = np.zeros((len(idx), 3)), np.zeros((len(idx), 3))
        k = idx[found]
        vel[found] = self.x[k, 3:]
        pos[found] = self.x[k, :3] + np.maximum(t - self.t[k], 0.0)[:, None] * vel[found]
        return pos, vel, found


def finite_difference_velocity(t: ArrayLike, positions: ArrayLike) -> Vec:
    """The thesis' velocity from two successive positions (3.5), per step: ``(m-1, 3)`` m/s."""
    tt = np.asarray(t, dtype=np.float64)
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    return np.diff(pos, axis=0) / np.diff(tt)[:, None]  # (3.5)


# --- the bearing-aware memory of render sensing -------------------------------------

MAX_RANGE_STD = 2.5  # m: a fused estimate with a longer range spread has a bearing only
CHI2_GATE = {2: 9.21, 3: 11.34}  # 99 % quantiles of chi^2 with 2 and 3 degrees of freedom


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
