"""The lateral escape (controller.evasion): the predator filter and the escape direction's geometry."""

from __future__ import annotations

import numpy as np
import pytest

from controller import evasion
from controller.escape import AgentState, EscapeController, Neighbours
from controller.params import LateralParams, SwarmParams

P = LateralParams()


def closest(q: np.ndarray, d: np.ndarray, v: np.ndarray, u: float = P.prey_speed) -> float:
    """Straight-line closest approach of an agent at ``q`` (relative to the predator) fleeing along
    the unit ``d`` at ``u`` from a predator flying at ``v``."""
    w = u * d - v
    s = max(0.0, -float(q @ w) / float(w @ w))
    return float(np.linalg.norm(q + s * w))


def direction(rel, v, group=(0.0, 0.0, 0.0), valid=True) -> np.ndarray:
    return evasion.escape_directions(np.array([[rel]], float), np.array([v], float), np.array([valid]),
                                     np.array([group], float), P)[0, 0]


def test_a_faster_predator_ahead_on_its_line_is_fled_at_weihs_and_webbs_angle():
    # The predator 10 m behind the agent, flying at it at 3 m/s; the agent flies 2 m/s at most.
    d = direction(rel=(-10.0, 0.0, 0.0), v=(3.0, 0.0, 0.0))
    angle = np.degrees(np.arccos(d[0]))  # from the predator's heading (+x)
    assert angle == pytest.approx(np.degrees(np.arccos(2.0 / 3.0)), abs=2.6)  # cos alpha = U / V
    assert d[1] > 0 and d[2] == pytest.approx(0.0)  # on the line: the left of the heading
    assert closest(np.array([10.0, 0, 0]), d, np.array([3.0, 0, 0])) == pytest.approx(10 * 2 / 3, rel=0.01)
    assert closest(np.array([10.0, 0, 0]), np.array([1.0, 0, 0]), np.array([3.0, 0, 0])) == pytest.approx(0)


def test_the_direction_has_the_largest_straight_line_closest_approach():
    rng = np.random.default_rng(4)
    for _ in range(50):
        rel = np.append(rng.uniform(-15, 15, 2), 0.0)
        v = np.append(rng.normal(0, 3, 2), 0.0)
        d = direction(rel, v)
        q = -rel
        best = max(closest(q, np.array([np.cos(a), np.sin(a), 0.0]), v)
                   for a in np.linspace(0, 2 * np.pi, 721))
        assert closest(q, d, v) >= min(best, np.linalg.norm(q)) - 0.1
        assert closest(q, d, v) >= closest(q, -rel / np.linalg.norm(rel), v) - 1e-9  # never worse than (4.1)


def test_a_predator_nearly_abeam_is_fled_across_its_line():
    v = np.array([3.0, 0.0, 0.0])
    # 3 m short of abeam, 1 m to the agent's right (-y): (4.1) flees mostly along the line and closes.
    d = direction(rel=(-3.0, -1.0, 0.0), v=v)
    away = np.array([3.0, 1.0, 0.0]) / np.sqrt(10.0)
    assert d[1] > away[1] + 0.3
    assert closest(np.array([3.0, 1.0, 0]), d, v) > closest(np.array([3.0, 1.0, 0]), away, v) + 0.3
    # Abeam at 3 m: (4.1) already opens the distance, and stays.
    np.testing.assert_allclose(direction(rel=(0.0, -3.0, 0.0), v=v), [0.0, 1.0, 0.0], atol=1e-9)


def test_a_receding_predator_and_a_slower_one_keep_the_thesis_direction():
    away = np.array([-1.0, -0.5, 0.0]) / np.linalg.norm([1.0, 0.5, 0.0])
    # The agent behind the predator, which flies away from it: (4.1).
    np.testing.assert_allclose(direction(rel=(4.0, 2.0, 0.0), v=(3.0, 0.0, 0.0)), away, atol=1e-9)
    # A predator slower than the agent is outrun straight away from it.
    np.testing.assert_allclose(direction(rel=(4.0, 2.0, 0.0), v=(-1.5, 0.0, 0.0)), away, atol=1e-9)
    # Without a velocity estimate, or a near-still predator: (4.1).
    np.testing.assert_allclose(direction(rel=(4.0, 2.0, 0.0), v=(-3.0, 0, 0), valid=False), away, atol=1e-9)
    np.testing.assert_allclose(direction(rel=(4.0, 2.0, 0.0), v=(-0.3, 0, 0)), away, atol=1e-9)


def test_an_overtaking_predator_is_left_to_the_side_the_agent_is_on():
    # Both fly +x, the predator at 4 m/s 6 m behind and 1 m to the agent's left (+y).
    d = direction(rel=(-6.0, 1.0, 0.0), v=(4.0, 0.0, 0.0))
    assert d[1] < -0.5  # the agent is right of the line: it leaves to the right
    assert closest(np.array([6.0, -1.0, 0]), d, np.array([4.0, 0, 0])) > 3.0


def test_the_side_is_the_local_groups():
    # On the predator's line, the neighbours to the right (-y): the agent joins them.
    assert direction(rel=(-10.0, 0.0, 0.0), v=(3.0, 0, 0), group=(0.0, -4.0, 0.0))[1] < 0
    # Slightly left of the line with the neighbours far right: still the group's side.
    assert direction(rel=(-10.0, -0.5, 0.0), v=(3.0, 0, 0), group=(0.0, -4.0, 0.0))[1] < 0
    # Well left of the line: its own side, whatever the group (the swarm splits round the predator).
    assert direction(rel=(-10.0, -3.0, 0.0), v=(3.0, 0, 0), group=(0.0, -4.0, 0.0))[1] > 0


def test_the_filter_estimates_the_predators_velocity_and_forgets_it():
    rng = np.random.default_rng(0)
    track = evasion.PredatorTrack.empty(2)
    v_true = np.array([[3.0, -1.0, 0.0], [0.0, 2.0, 0.5]])
    for k in range(30):  # 3 s at 10 Hz, positions with 0.3 m noise
        z = v_true * 0.1 * k + rng.normal(0, 0.3, (2, 3))
        track = evasion.track_step(track, z, np.array([True, True]), 0.1 * k, P)
    v, ok = track.velocity(P)
    assert ok.all()
    np.testing.assert_allclose(v, v_true, atol=0.6)
    v0, ok0 = evasion.track_step(evasion.PredatorTrack.empty(1), np.zeros((1, 3)), np.array([True]), 0.0,
                                 P).velocity(P)
    assert not ok0.any() and np.all(v0 == 0)  # one sighting tells no velocity
    for t in (3.5, 6.5):  # no positions: the track runs on, then is dropped after `hold`
        track = evasion.track_step(track, np.zeros((2, 3)), np.array([False, False]), t, P)
    assert not track.alive.any()


def test_the_escape_force_turns_off_the_predators_path_with_the_same_gain():
    thesis = SwarmParams.preset("gazebo-6-states")
    lateral = SwarmParams.from_dict({"escape": {"lateral": {}}}, base=thesis)
    forces = {}
    for name, params in (("thesis", thesis), ("lateral", lateral)):
        agent = EscapeController(0, params)
        for k in range(20):  # the predator flies at the agent along +x at 3 m/s, seen every step
            t = 0.1 * k
            pred = np.array([-14.0 + 3.0 * t, 0.0, 5.0])
            d = agent.step(AgentState([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]), Neighbours.empty(),
                           (pred - [0.0, 0.0, 5.0])[None], np.zeros((0, 3)), [], t)
        forces[name] = d.forces.escape
    assert forces["thesis"][1] == pytest.approx(0.0)  # (4.1): straight along the predator's heading
    assert np.linalg.norm(forces["lateral"]) == pytest.approx(np.linalg.norm(forces["thesis"]))  # (4.2)
    assert abs(forces["lateral"][1]) > 0.6 * np.linalg.norm(forces["lateral"])  # across the line


def test_lateral_parameters_are_checked():
    with pytest.raises(ValueError, match="prey_speed"):
        LateralParams(prey_speed=0.0)
    with pytest.raises(ValueError, match="hold"):
        SwarmParams.from_dict({"escape": {"lateral": {"hold": -1.0}}},
                              base=SwarmParams.preset("gazebo-6-states"))


def test_the_vectorised_filter_is_filterpys_constant_velocity_filter():
    """PredatorTrack against plain filterpy, one axis at a time, with missed measurements."""
    from filterpy.common import Q_continuous_white_noise
    from filterpy.kalman import KalmanFilter

    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.05, 0.2, 40))
    seen = rng.random(40) > 0.25
    seen[0] = True
    z = np.array([2.0, -1.0, 0.3]) * times[:, None] + rng.normal(0, 0.4, (40, 3))
    track = evasion.PredatorTrack.empty(1)
    kfs = []
    for k, t in enumerate(times):
        track = evasion.track_step(track, z[k][None], np.array([seen[k]]), t, P)
        if k == 0:
            for axis in range(3):
                kf = KalmanFilter(dim_x=2, dim_z=1)
                kf.x = np.array([z[0, axis], 0.0])
                kf.P = np.diag([P.position_std**2, (3.0 * P.velocity_std) ** 2])
                kf.H = np.array([[1.0, 0.0]])
                kf.R = np.array([[P.position_std**2]])
                kfs.append(kf)
        else:
            dt = t - times[k - 1]
            for axis, kf in enumerate(kfs):
                kf.F = np.array([[1.0, dt], [0.0, 1.0]])
                kf.Q = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=P.accel_std**2)
                kf.predict()  # x = F x, P = F P F' + Q
                if seen[k]:
                    kf.update(z[k, axis])
        np.testing.assert_allclose(track.x[0], [kf.x[0] for kf in kfs], atol=1e-9)
        np.testing.assert_allclose(track.v[0], [kf.x[1] for kf in kfs], atol=1e-9)
        np.testing.assert_allclose(track.P[0], kfs[0].P, atol=1e-9)
