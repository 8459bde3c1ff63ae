"""Kalman tracking of neighbours' positions and velocities (filterpy).

The thesis differentiates UVDAR positions (3.5), which turns a 1.35 m position
error into velocity noise that falsely triggers Passive mode (4.8). Here each
neighbour id gets a linear Kalman filter fed with positions and their
covariances; its velocity estimate replaces the finite difference.

Frames and units: positions are in whatever frame the caller feeds (feed
world-frame positions, own odometry plus the relative measurement, to get
world-frame velocities); metres, seconds. State order ``[x y z vx vy vz]``
(constant velocity) or ``[x y z vx vy vz ax ay az]`` (constant acceleration).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import Enum

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike, NDArray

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


def finite_difference_velocity(t: ArrayLike, positions: ArrayLike) -> Vec:
    """The thesis' velocity from two successive positions (3.5), per step: ``(m-1, 3)`` m/s."""
    tt = np.asarray(t, dtype=np.float64)
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    return np.diff(pos, axis=0) / np.diff(tt)[:, None]  # (3.5)
