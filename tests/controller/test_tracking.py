"""Kalman neighbour tracking against plain filterpy, and its handling of real-world data."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

from controller.tracking import (
    MotionModel,
    NeighbourTracker,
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
