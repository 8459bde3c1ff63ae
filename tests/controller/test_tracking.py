"""Kalman neighbour tracking against plain filterpy, and its handling of real-world data."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

from controller.tracking import (
    MotionModel,
    NeighbourTracker,
    PairTracker,
    TrackerParams,
    finite_difference_velocity,
    predict,
    transition,
    update,
)

R = np.eye(3) * 0.5**2


def trajectory(t):
    return np.stack([2.0 * t, 5.0 + np.sin(t), 3.0 + 0.1 * t], axis=1)


@pytest.mark.parametrize(("model", "dim"), [(MotionModel.CONSTANT_VELOCITY, 2),
                                            (MotionModel.CONSTANT_ACCELERATION, 3)])
def test_process_noise_matches_filterpy(model, dim):
    _, Q = transition(model, 0.07)
    np.testing.assert_allclose(Q, Q_continuous_white_noise(dim, 0.07, 1.0, block_size=3,
                                                           order_by_dim=False), atol=1e-15)


def test_pure_functions_match_filterpy():
    rng = np.random.default_rng(0)
    F, Q = transition(MotionModel.CONSTANT_VELOCITY, 0.1)
    H = np.hstack([np.eye(3), np.zeros((3, 3))])
    kf = KalmanFilter(dim_x=6, dim_z=3)
    kf.x, kf.P, kf.F, kf.Q, kf.H, kf.R = rng.normal(size=6), np.eye(6) * 2, F, Q, H, R
    x, P = kf.x.copy(), kf.P.copy()
    for _ in range(5):
        z = rng.normal(size=3)
        kf.predict()
        kf.update(z)
        x, P = predict(x, P, F, Q)
        x, P, _ = update(x, P, z, R, H)
        np.testing.assert_allclose(x, kf.x, atol=1e-12)
        np.testing.assert_allclose(P, kf.P, atol=1e-12)


def test_tracker_matches_a_plain_filterpy_filter():
    params = TrackerParams(q=0.5, gate=None)
    t = np.arange(0.0, 3.0, 0.1)
    z = trajectory(t) + np.random.default_rng(1).normal(0, 0.5, (len(t), 3))
    tracker = NeighbourTracker(params)
    kf = KalmanFilter(dim_x=6, dim_z=3)
    kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
    kf.x = np.r_[z[0], 0, 0, 0]
    kf.P = np.diag([0.25] * 3 + [9.0] * 3)
    for k, tk in enumerate(t):
        tracker.update(tk, [7], z[k:k + 1], R[None])
        if k:
            F, Q = transition(MotionModel.CONSTANT_VELOCITY, t[k] - t[k - 1])
            kf.predict(F=F, Q=Q * 0.5)
            kf.update(z[k], R=R)
    est = tracker.estimate(t[-1])
    np.testing.assert_allclose(est.position[0], kf.x[:3], atol=1e-9)
    np.testing.assert_allclose(est.velocity[0], kf.x[3:], atol=1e-9)


def test_velocity_beats_finite_differences():
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 20.0, 0.1)
    truth = trajectory(t)
    z = truth + rng.normal(0, 0.5, truth.shape)
    tracker = NeighbourTracker(TrackerParams(q=0.5))
    v_kf = []
    for k, tk in enumerate(t):
        tracker.update(tk, [1], z[k:k + 1], R[None])
        v_kf.append(tracker.estimate(tk).velocity[0])
    v_true = np.stack([2.0 * np.ones_like(t), np.cos(t), 0.1 * np.ones_like(t)], axis=1)
    err_kf = np.sqrt(np.mean(np.sum((np.array(v_kf)[50:] - v_true[50:]) ** 2, axis=1)))
    v_fd = finite_difference_velocity(t, z)
    err_fd = np.sqrt(np.mean(np.sum((v_fd[49:] - v_true[50:]) ** 2, axis=1)))
    assert err_kf < err_fd / 5


def test_missed_measurements_are_predicted_through():
    tracker = NeighbourTracker(TrackerParams(q=0.01))
    t = np.arange(0.0, 2.0, 0.1)
    pos = np.stack([t, np.zeros_like(t), np.zeros_like(t)], axis=1)
    for k, tk in enumerate(t):
        tracker.update(tk, [1], pos[k:k + 1], (np.eye(3) * 1e-4)[None])
    est = tracker.estimate(2.9)  # nine missed steps
    np.testing.assert_allclose(est.position[0], [2.9, 0, 0], atol=0.02)
    assert est.position_cov[0, 0, 0] > tracker.estimate(1.9).position_cov[0, 0, 0]


def test_out_of_order_measurements_are_replayed():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 2.0, 0.1)
    z = trajectory(t) + rng.normal(0, 0.3, (len(t), 3))
    in_order, shuffled = NeighbourTracker(), NeighbourTracker()
    for k in range(len(t)):
        in_order.update(t[k], [1], z[k:k + 1], R[None])
    order = list(range(len(t)))
    order[5], order[6] = order[6], order[5]
    order[12], order[14] = order[14], order[12]
    for k in order:
        shuffled.update(t[k], [1], z[k:k + 1], R[None])
    a, b = in_order.estimate(2.0), shuffled.estimate(2.0)
    np.testing.assert_allclose(a.position, b.position, atol=1e-9)
    np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-9)
    assert shuffled.tracks[1].n_out_of_order == 3  # 5 after 6; 13 and 12 after 14


def test_tracks_are_lost_after_max_age_and_outliers_gated():
    tracker = NeighbourTracker(TrackerParams(max_age=1.0))
    for k in range(10):
        tracker.update(0.1 * k, [1, 2], [[0.0, 0, 0], [5.0, 0, 0]], np.stack([R, R]))
    tracker.update(1.0, [1], [[30.0, 0, 0]], R[None])  # 30 m jump: outside the gate
    assert tracker.tracks[1].n_rejected == 1
    tracker.update(1.6, [2], [[5.0, 0, 0]], R[None])
    est = tracker.estimate(2.05)
    assert list(est.ids) == [2]


def test_constant_acceleration_model_follows_a_parabola():
    tracker = NeighbourTracker(TrackerParams(model="ca", q=0.1))
    t = np.arange(0.0, 4.0, 0.05)
    pos = np.stack([0.5 * t**2, np.zeros_like(t), np.zeros_like(t)], axis=1)
    for k, tk in enumerate(t):
        tracker.update(tk, [1], pos[k:k + 1], (np.eye(3) * 1e-3)[None])
    np.testing.assert_allclose(tracker.estimate(t[-1]).velocity[0], [t[-1], 0, 0], atol=0.05)


def test_bad_measurements_raise():
    with pytest.raises(ValueError, match="finite"):
        NeighbourTracker().update(0.0, [1], [[np.nan, 0, 0]], R[None])


def test_estimates_feed_the_controller_as_neighbours():
    tracker = NeighbourTracker()
    tracker.update(0.0, [4, 9], [[10.0, 0, 5], [0, 3.0, 5]], np.stack([R, R]))
    nb = tracker.estimate(0.0).to_neighbours([1.0, 0.0, 5.0])
    np.testing.assert_array_equal(nb.ids, [4, 9])
    np.testing.assert_allclose(nb.rel_pos, [[9.0, 0, 0], [-1.0, 3.0, 0]])


def test_pair_tracker_equals_one_neighbour_tracker_per_observer():
    """PairTracker (every observer at once, isotropic noise) against NeighbourTracker's filterpy
    filters: neighbours missing from steps, a changing noise, gated outliers and lost tracks."""
    rng = np.random.default_rng(3)
    n_obs, n_ids = 4, 6
    params = TrackerParams(max_age=0.35)
    pairs = PairTracker(params)
    singles = [NeighbourTracker(params) for _ in range(n_obs)]
    truth = rng.normal(0, 5, (n_ids, 3))
    speed = rng.normal(0, 1.5, (n_ids, 3))
    rejected = lost = 0
    for k in range(60):
        t = 0.1 * k + (0.03 if k % 7 == 0 else 0.0)  # uneven steps
        obs, ids, z, var = [], [], [], []
        for i in range(n_obs):
            for j in range(n_ids):
                if rng.random() < 0.25 or (j == 5 and 20 <= k < 30):  # misses; id 5 gone for 1 s
                    continue
                sd = 0.2 + 0.05 * j
                pos = truth[j] + speed[j] * t + rng.normal(0, sd, 3)
                if rng.random() < 0.03:
                    pos = pos + 30.0  # an outlier for the gate
                obs.append(i), ids.append(j), z.append(pos), var.append(sd**2)
        obs, ids, z, var = map(np.asarray, (obs, ids, z, var))
        pairs.update(t, obs, ids, z, var)
        for i in range(n_obs):
            m = obs == i
            singles[i].update(t, ids[m], z[m], var[m][:, None, None] * np.eye(3))
        ask_obs, ask_ids = np.repeat(np.arange(n_obs), n_ids), np.tile(np.arange(n_ids), n_obs)
        pos, vel, found = pairs.estimate(t, ask_obs, ask_ids)
        for i in range(n_obs):
            est = singles[i].estimate(t)
            rows = ask_obs == i
            assert set(ask_ids[rows][found[rows]]) == set(est.ids.tolist())
            for j, p, v in zip(ask_ids[rows][found[rows]], pos[rows][found[rows]], vel[rows][found[rows]]):
                k_est = int(np.nonzero(est.ids == j)[0][0])
                np.testing.assert_allclose(p, est.position[k_est], atol=1e-9)
                np.testing.assert_allclose(v, est.velocity[k_est], atol=1e-9)
        rejected = sum(tr.n_rejected for s in singles for tr in s.tracks.values())
        lost += int((~found[ask_ids == 5]).sum())
    assert rejected > 0 and lost > 0  # the gate and the drop were exercised


def test_pair_tracker_rejects_what_it_cannot_filter():
    with pytest.raises(ValueError, match="constant-velocity"):
        PairTracker(TrackerParams(model=MotionModel.CONSTANT_ACCELERATION))
    tracker = PairTracker()
    with pytest.raises(ValueError, match="variances"):
        tracker.update(0.0, [0], [1], np.zeros((1, 3)), [0.0])
    tracker.update(1.0, [0], [1], np.zeros((1, 3)), [1.0])
    with pytest.raises(ValueError, match="earlier"):
        tracker.update(0.5, [0], [1], np.zeros((1, 3)), [1.0])
