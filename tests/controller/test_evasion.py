"""The lateral escape (controller.evasion): the predator filter and the escape direction's geometry."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from controller import evasion
from controller.escape import AgentState, EscapeController, Neighbours
from controller.params import AlarmParams, LateralParams, StartleReference, SwarmParams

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


def test_a_committed_side_is_kept_until_the_agent_is_beyond_the_margin_on_the_other():
    committed = LateralParams(commit_margin=1.0)
    v = np.array([[3.0, 0.0, 0.0]])
    right = np.array([[0.0, -1.0, 0.0]])

    def turn(rel, group, params=committed, side=right, velocity=v):
        return evasion.escape_directions(np.array([[rel]], float), velocity, np.array([True]),
                                         np.array([group], float), params, side)[0, 0]

    # On the line with the neighbours now to the left (+y): the side taken (right) is kept.
    assert turn((-8.0, 0.0, 0.0), (0.0, 3.0, 0.0))[1] < -0.5
    assert turn((-8.0, 0.0, 0.0), (0.0, 3.0, 0.0), params=P)[1] > 0.5  # without the margin: the group's
    # Half a metre left of the line (within the margin): kept; two metres left: its own side.
    assert turn((-8.0, -0.5, 0.0), (0.0, 3.0, 0.0))[1] < -0.5
    assert turn((-8.0, -2.0, 0.0), (0.0, 3.0, 0.0))[1] > 0.5
    # The predator has turned by 90 degrees: the old side is along its line, chosen afresh.
    d = turn((0.0, 8.0, 0.0), (3.0, 0.0, 0.0), velocity=np.array([[0.0, -3.0, 0.0]]))
    assert d[0] > 0.5
    # No side taken: as without the margin.
    np.testing.assert_allclose(turn((-8.0, 0.0, 0.0), (0.0, 3.0, 0.0), side=np.zeros((1, 3))),
                               turn((-8.0, 0.0, 0.0), (0.0, 3.0, 0.0), params=P), atol=1e-12)


def test_the_side_taken_is_the_escape_forces_across_the_predators_line():
    track = evasion.PredatorTrack.empty(3)
    for k in range(30):  # a predator flying +x at 3 m/s, seen by all three
        track = evasion.track_step(track, np.tile([3.0 * 0.1 * k, 0.0, 5.0], (3, 1)), np.ones(3, bool),
                                   0.1 * k, P)
    escape = np.array([[1.0, -2.0, 0.3], [0.0, 0.0, 0.0], [1.0, 2.0, 0.0]])
    side = evasion.commit(track, escape, np.array([True, True, False]), P).side
    np.testing.assert_allclose(side[0], [0.0, -1.0, 0.0], atol=0.05)  # across and horizontal
    np.testing.assert_allclose(side[1:], 0.0)  # no force yet, and an agent not Active: none
    kept = evasion.commit(replace(track, side=side), np.zeros((3, 3)), np.array([True, True, True]), P)
    np.testing.assert_allclose(kept.side[0], side[0])  # no force this step: the side taken before
    slow = replace(track, v=track.v * 0.1)  # a near-still predator: (4.1), which takes no side
    np.testing.assert_allclose(evasion.commit(slow, escape, np.ones(3, bool), P).side, 0.0)
    gone = evasion.track_step(kept, np.zeros((3, 3)), np.zeros(3, bool), 10.0, P)
    assert not gone.alive.any() and not gone.side.any()  # a dropped track forgets the side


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
    with pytest.raises(ValueError, match="commit_margin"):
        LateralParams(commit_margin=-1.0)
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


def test_the_alarm_infers_a_predator_on_the_line_from_the_neighbours_that_showed_the_escape():
    # Agent 0 at the origin sees two neighbours; the one at (4, 0) showed the escape. Agent 1
    # does not start an alarm.
    position = np.zeros((2, 3))
    rel = np.array([[[4.0, 0.0, 0.0], [-4.0, 3.0, 0.0]]] * 2)
    showing = np.array([[True, False], [True, False]])
    alarm = evasion.alarm_start(evasion.Alarm.empty(2), position, rel, np.ones((2, 2), bool), showing,
                                np.array([True, False]), t=10.0)
    np.testing.assert_allclose(alarm.base[0], [4.0, 0.0, 0.0])
    centroid = np.array([0.0, 1.0, 0.0])  # the agent and both neighbours
    line = centroid - alarm.base[0]
    np.testing.assert_allclose(alarm.heading[0], line / np.linalg.norm(line))
    assert alarm.on.tolist() == [True, False] and alarm.t[0] == 10.0
    params = AlarmParams(lead=6.0, speed=3.0)
    # At the alarm it is `lead` before the base: drawn at the base; 2 s on it has come 6 - 6 = 0 m
    # past it; 3 s on, 3 m; it stops abeam of the agent.
    for t, run in ((10.0, 0.0), (12.0, 0.0), (13.0, 3.0), (20.0, np.dot(-alarm.base[0], alarm.heading[0]))):
        x, v, on = alarm.threat(t, position, params)
        np.testing.assert_allclose(x[0], alarm.base[0] + run * alarm.heading[0], atol=1e-12)
        np.testing.assert_allclose(v[0], 3.0 * alarm.heading[0])
    assert on.tolist() == [True, False]
    # An agent at the centroid takes the heading from the base to itself.
    pair = np.array([[[4.0, 0, 0], [-4.0, 0, 0]]])
    at_centre = evasion.alarm_start(evasion.Alarm.empty(1), np.zeros((1, 3)), pair, np.ones((1, 2), bool),
                                    np.array([[True, False]]), np.array([True]), t=0.0)
    np.testing.assert_allclose(at_centre.heading[0], [-1.0, 0.0, 0.0])


def test_the_alarm_escape_is_the_escape_force_from_the_inferred_predator():
    thesis = SwarmParams.preset("gazebo-6-states").escape
    threat = (np.array([[3.0, 0.0, 5.0], [0.0, 0.0, 0.0]]), np.array([[-3.0, 0.0, 0.0]] * 2),
              np.array([True, False]))
    position = np.array([[0.0, 0.0, 5.0], [9.0, 9.0, 9.0]])
    f = evasion.alarm_escape(threat, position, np.zeros((2, 3)), thesis)
    gain = float(forces_gain(3.0, thesis))
    np.testing.assert_allclose(f[0], [-gain, 0.0, 0.0])  # (4.1)-(4.2): straight away from it
    np.testing.assert_allclose(f[1], 0.0)  # no alarm
    lateral = replace(thesis, lateral=LateralParams())
    g = evasion.alarm_escape(threat, position, np.zeros((2, 3)), lateral)[0]
    assert np.linalg.norm(g) == pytest.approx(gain) and abs(g[1]) > 0.5 * gain  # off its line


def forces_gain(d: float, escape) -> float:
    from controller import forces

    return forces.escape_gain(np.array([d]), escape.force)[0]


def test_a_passive_agent_flees_from_the_neighbour_that_showed_the_code():
    params = SwarmParams.from_dict({"escape": {"alarm": {"lead": 0.0, "following": 0.0}}},
                                   base=SwarmParams.preset("gazebo-4-uvdar"))
    thesis = SwarmParams.preset("gazebo-4-uvdar")
    out = {}
    for name, p in (("alarm", params), ("thesis", thesis)):
        agent = EscapeController(0, p)
        for k in range(3):  # the neighbour 3 m ahead (+x) flies away along +y showing the active code
            nb = Neighbours(np.array([1]), np.array([[3.0, 0.0, 0.0]]), np.array([[0.0, 2.0, 0.0]]),
                            np.array([k > 0]))
            d = agent.step(AgentState([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]), nb, np.zeros((0, 3)),
                           np.zeros((0, 3)), [], 0.1 * k)
        out[name] = d
    assert out["alarm"].mode.value == "passive" and out["thesis"].mode.value == "passive"
    np.testing.assert_allclose(out["thesis"].forces.escape, 0.0)  # the thesis' Passive mode: no escape
    f = out["alarm"].forces.escape
    # Read at 0.1 s: from there the inferred predator flies from the neighbour towards the pair's
    # centroid (-x) at 3 m/s, 2.7 m from the agent at 0.2 s; the agent flees straight away from it.
    np.testing.assert_allclose(f, [-forces_gain(2.7, params.escape), 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(out["alarm"].forces.following, 0.0)  # following 0: dropped
    assert np.linalg.norm(out["thesis"].forces.following) > 0


def test_alarm_parameters_are_checked():
    for name in ("lead", "speed", "following"):
        with pytest.raises(ValueError, match=name):
            AlarmParams(**{name: -1.0})


def _guard_step(params, neighbour, predator):
    agent = EscapeController(0, params, communication=True)
    nb = Neighbours(np.array([1]), np.array([neighbour], float), np.zeros((1, 3)))
    return agent.step(AgentState([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]), nb, np.array([predator], float),
                      np.zeros((0, 3)), [], 0.0)


def test_the_guard_turns_active_on_a_predator_near_a_neighbour():
    thesis = SwarmParams.preset("gazebo-4-uvdar")  # d_E1 10 m, d_E2 15 m, r_B 10 m
    guard = SwarmParams.from_dict({"escape": {"guard": 10.0}}, base=thesis)
    # The predator 13 m ahead of the agent (beyond d_E1), 7 m from the neighbour 6 m ahead.
    ahead = ([6.0, 0.0, 0.0], [13.0, 0.0, 0.0])
    assert _guard_step(thesis, *ahead).mode.value == "normal"  # (4.4.1): beyond d_E1 of itself
    d = _guard_step(guard, *ahead)
    assert d.mode.value == "active"
    np.testing.assert_allclose(d.predators, [[13.0, 0.0, 5.0]])  # what it reports and flees
    # Not when the predator is beyond the guard distance of every neighbour, nor when it is
    # beyond d_E2 of the agent (not seen to escape from), nor for a neighbour beyond r_B.
    assert _guard_step(guard, [-6.0, 0.0, 0.0], [13.0, 0.0, 0.0]).mode.value == "normal"
    assert _guard_step(guard, [9.0, 0.0, 0.0], [16.0, 0.0, 0.0]).mode.value == "normal"
    assert _guard_step(guard, [10.5, 0.0, 0.0], [14.0, 0.0, 0.0]).mode.value == "normal"


def test_guarding_is_per_agent_over_predators_and_neighbours():
    pred = np.array([[[12.0, 0.0, 0.0]], [[0.0, 12.0, 0.0]], [[12.0, 0.0, 0.0]]])
    nbr = np.array([[[5.0, 0.0, 0.0], [0.0, -5.0, 0.0]]] * 3)
    near = np.array([[True, True], [True, True], [False, True]])
    got = evasion.guarding(pred, np.ones((3, 1), bool), nbr, near, 8.0)
    np.testing.assert_array_equal(got, [True, False, False])  # 7 m, 13 m, the near one left out
    assert not evasion.guarding(pred, np.zeros((3, 1), bool), nbr, near, 8.0).any()
    assert evasion.guarding(np.zeros((2, 0, 3)), np.zeros((2, 0), bool), nbr[:2], near[:2], 8.0).shape == (2,)
    with pytest.raises(ValueError, match="guard"):
        SwarmParams.from_dict({"escape": {"guard": 0.0}}, base=SwarmParams.preset("gazebo-4-uvdar"))
    with pytest.raises(ValueError, match="min_gain"):
        SwarmParams.from_dict({"escape": {"min_gain": -1.0}}, base=SwarmParams.preset("gazebo-4-uvdar"))


# FountainParams: the group parts round the predator's line and closes behind it.
UVDAR = SwarmParams.preset("gazebo-4-uvdar")
F = SwarmParams.from_dict({"escape": {"fountain": {}}}, base=UVDAR).escape.fountain


def _view(position, nbr_rel, *, t=0.0, velocity=(0.0, 0.0, 0.0), nbr_vel=None, active=False, passive=False,
          shown=True, predator=(0.0, 0.0, 0.0), ids=None):
    """A FountainView of one agent."""
    rel = np.array(nbr_rel, float).reshape(1, -1, 3)
    k = rel.shape[1]
    return evasion.FountainView(
        t, np.array([position], float), np.array([velocity], float),
        np.array([ids if ids is not None else list(range(1, k + 1))]), rel,
        np.zeros((1, k, 3)) if nbr_vel is None else np.array(nbr_vel, float).reshape(1, k, 3),
        np.ones((1, k), bool), np.array([active]), np.array([passive]), np.array([shown]),
        np.array([predator], float))


def test_an_active_agent_draws_the_line_from_the_predator_to_its_group_on_its_own_side():
    # The group's centroid at (-1, -1.125), the predator 21 m from it on +x: the agent is above the line.
    own = (2.0, 1.5, 5.0)
    nbr = [(-4.0, -1.5, 0.0), (-2.0, -4.5, 0.0), (-6.0, -4.5, 0.0)]
    v = _view(own, nbr, velocity=(0.3, 0.0, 0.0), active=True, predator=(20.0, -1.5, 5.0))
    f = evasion.fountain_update(evasion.Fountain.empty(1), v, F)
    centroid = np.array(own) + np.sum(nbr, axis=0) / 4
    np.testing.assert_allclose(f.base[0], centroid)
    head = (centroid - [20.0, -1.5, 5.0]) * [1, 1, 0]
    head /= np.linalg.norm(head)
    assert f.side[0] @ head == pytest.approx(0.0, abs=1e-12) and f.side[0, 2] == 0.0
    assert f.side[0] @ (np.array(own) - centroid) > 0  # its own side
    np.testing.assert_allclose(f.ref[0], [0.3, 0.0, 0.0])  # the velocity it holds along the line
    # On the line: the left of the predator's heading.
    on = evasion.fountain_update(evasion.Fountain.empty(1), _view((0, 0, 5), [(-3.0, 0, 0), (3.0, 0, 0)],
                                                                  active=True, predator=(20.0, 0, 5)), F)
    np.testing.assert_allclose(on.side[0], [0.0, -1.0, 0.0])  # heading -x: left is -y
    # The line, once drawn, is kept while Active (in Normal mode: the next test).
    later = evasion.fountain_update(f, replace(v, predator=np.array([[10.0, 3.0, 5.0]])), F)
    np.testing.assert_allclose(later.side, f.side)


def test_a_passive_agent_reads_the_line_from_the_startle_of_the_neighbour_that_showed_it():
    own, nbr = np.array([0.0, -2.0, 5.0]), np.array([(3.0, 4.0, 0.0), (-3.0, 4.0, 0.0)])  # centroid y 0.67
    flock = np.array([1.0, 0.0, 0.0])  # the agent's velocity when it read the escape at t = 0
    f = evasion.fountain_read(evasion.Fountain.empty(1), np.array([True]), own[None], flock[None],
                              np.array([[7, 8]]), nbr[None], np.array([[True, False]]), 0.0)
    assert f.ids.tolist() == [[7, -1]] and not f.known[0]

    def later(t, moved, velocity, ids=(7, 8)):
        """Neighbour 7 (or whichever ``ids`` names first) has moved by ``moved`` across the
        flock by ``t``, at ``velocity`` relative to it; the flock, agent included, by t * flock."""
        drift = flock * t
        rel = nbr + [np.array(moved), np.zeros(3)]
        vel = [flock + velocity, flock]
        view = _view(own + drift, rel, t=t, velocity=flock, passive=True, ids=list(ids), nbr_vel=vel)
        return evasion.fountain_update(f, view, F)
    dart = np.array([0.0, 1.6, 0.0])  # neighbour 7 darts to +y at 1.6 m/s: the line runs along x
    assert not later(0.5, (0.0, 0.8, 0.0), dart).known[0]  # 0.8 m: not yet
    assert not later(1.0, (0.0, 1.2, 0.0), (0.0, 1.2, 0.0)).known[0]  # 1.2 m/s: not a startle
    g = later(1.0, (0.0, 1.2, 0.0), dart + [0.0, 0.0, 0.4])
    np.testing.assert_allclose(g.side[0], [0.0, -1.0, 0.0])  # the agent is on the -y side of the line
    seen_then = nbr + [(0.0, 1.2, 0.0), (0.0, 0.0, 0.0)]
    np.testing.assert_allclose(g.base[0], own + flock + seen_then.sum(axis=0) / 3)  # the centroid it saw then
    assert g.distance((own + flock)[None])[0] == pytest.approx((4.0 + 5.2) / 3)
    assert not later(1.0, (0.0, 1.2, 0.0), dart, ids=(8, 9)).known[0]  # only those that showed it count
    # While it is shown and they keep their speed, the line is read again from the mean of
    # their velocities; the side stays that of where the agent read it.
    again = evasion.fountain_update(g, _view(own + 1.2 * flock, nbr + [(0.3, 1.6, 0.0), (0, 0, 0)], t=1.2,
                                             velocity=flock, passive=True, ids=[7, 8],
                                             nbr_vel=[flock + (0.8, 1.4, 0.0), flock]), F)
    np.testing.assert_allclose(again.side[0], -np.array([0.8, 3.0, 0.0]) / np.hypot(0.8, 3.0))
    np.testing.assert_allclose(again.base, g.base)


def test_the_startle_is_read_against_the_flock_or_the_ground():
    """FountainParams.against. Near hover the agent's own velocity when it read the escape is
    the flock's breathing (0.6 m/s along -x here), which the neighbour that darts across its line
    (+y at 2 m/s, from standing) does not share: read against the flock its dart is tilted by
    17 degrees, against the ground it is across the line exactly."""
    own, nbr = np.array([0.0, -2.0, 5.0]), np.array([(3.0, 4.0, 0.0), (-3.0, 4.0, 0.0)])
    breathing = np.array([-0.6, 0.0, 0.0])
    read = evasion.fountain_read(evasion.Fountain.empty(1), np.array([True]), own[None], breathing[None],
                                 np.array([[7, 8]]), nbr[None], np.array([[True, False]]), 0.0)
    dart = np.array([0.0, 2.0, 0.0])
    view = _view(own, nbr + [(0.0, 1.5, 0.0), (0, 0, 0)], t=1.0, velocity=breathing, passive=True, ids=[7, 8],
                 nbr_vel=[dart, np.zeros(3)])
    flock = evasion.fountain_update(read, view, replace(F, against="flock"))
    ground = evasion.fountain_update(read, view, replace(F, against="ground"))
    np.testing.assert_allclose(ground.side[0], [0.0, -1.0, 0.0])
    tilt = np.degrees(np.arccos(-flock.side[0, 1]))
    assert tilt == pytest.approx(np.degrees(np.arctan2(0.6, 2.0)), abs=1e-6)
    with pytest.raises(ValueError, match="against"):
        replace(F, against="air")


def test_the_startle_is_read_against_the_low_passed_own_velocity():
    """FountainParams.against = "drift". The agent flew with the flock at 1 m/s along +x for
    5 s, then breathed back to 0.4 m/s for the 0.3 s before it read the escape: its drift (a
    first-order low-pass of its velocity, drift_tau 3 s) is still near the flock's, so the
    dart of the neighbour that showed it (flock + 2 m/s across) reads within 2 degrees of
    across the line, where against its velocity at the read it reads 17 degrees off."""
    drifting = replace(F, against="drift")
    own, nbr = np.array([0.0, -2.0, 5.0]), np.array([(3.0, 4.0, 0.0), (-3.0, 4.0, 0.0)])
    flock, breathing = np.array([1.0, 0.0, 0.0]), np.array([0.4, 0.0, 0.0])
    f, dt = evasion.Fountain.empty(1), 0.1
    for k in range(54):  # Normal mode: the drift follows the agent's velocity
        f = evasion.fountain_update(f, _view(own, nbr, t=k * dt, velocity=flock if k < 51 else breathing),
                                    drifting)
    kept = np.exp(-dt / drifting.drift_tau)
    expected = flock + (breathing - flock) * (1.0 - kept ** 3)
    np.testing.assert_allclose(f.drift[0], expected, atol=1e-4)  # 5 s of flock: its start has decayed
    t0 = 5.4
    for against, tol in (("drift", 2.0), ("flock", None)):
        read = evasion.fountain_read(f, np.array([True]), own[None], breathing[None], np.array([[7, 8]]),
                                     nbr[None], np.array([[True, False]]), t0, StartleReference(against))
        np.testing.assert_allclose(read.ref[0], expected if against == "drift" else breathing)
        moved = nbr + [flock + (0.0, 1.5, 0.0) - breathing, flock - breathing]  # relative to the agent
        view = _view(own + breathing, moved, t=t0 + 1.0, velocity=breathing, passive=True, ids=[7, 8],
                     nbr_vel=[flock + (0.0, 2.0, 0.0), flock])
        side = evasion.fountain_update(read, view, replace(F, against=against)).side[0]
        tilt = np.degrees(np.arccos(abs(side[1])))
        if tol is not None:
            assert tilt < tol
        else:
            assert tilt == pytest.approx(np.degrees(np.arctan2(0.6, 2.0)), abs=1e-6)
    with pytest.raises(ValueError, match="drift_tau"):
        replace(F, drift_tau=0.0)


def test_one_tilted_reading_of_the_startle_does_not_put_an_agent_near_the_line_across_it():
    # The agent 3 m ahead of the centroid along the line (x) and 1.5 m off it on -y: a reading of
    # the startle (+y) tilted by more than 27 degrees towards +x would put it on the +y side.
    own, nbr = np.array([0.0, 0.0, 5.0]), np.array([(-6.0, 1.5, 0.0), (-3.0, 3.0, 0.0)])  # centroid (-3, 1.5)
    read = evasion.fountain_read(evasion.Fountain.empty(1), np.array([True]), own[None], np.zeros((1, 3)),
                                 np.array([[7, 8]]), nbr[None], np.array([[True, False]]), 0.0)
    dart = np.array([0.0, 1.6, 0.0])
    tilted = 1.6 * np.array([np.sin(np.radians(40)), np.cos(np.radians(40)), 0.0])

    def step(f, t, velocity):
        rel = nbr + [1.6 * t * np.array([0.0, 1.0, 0.0]), np.zeros(3)]
        view = _view(own, rel, t=t, passive=True, ids=[7, 8], nbr_vel=[velocity, np.zeros(3)])
        return evasion.fountain_update(f, view, F)
    alone = step(read, 0.7, tilted)
    assert alone.side[0, 1] > 0.0  # read from that reading alone
    f = read
    for t in (0.7, 0.8, 0.9):
        f = step(f, t, dart)
    np.testing.assert_allclose(f.side[0], [0.0, -1.0, 0.0])
    f = step(f, 1.0, tilted)
    assert f.side[0, 1] < -0.98  # the mean of four readings: tilted by 10 degrees


def _flight(distance, velocity=0.0, gap=None, shown=True, active=False):
    """The force across the line of an agent ``distance`` m off the x axis on +y, and its axes."""
    f = replace(evasion.Fountain.empty(1), side=np.array([[0.0, 1.0, 0.0]]), ref=np.array([[0.5, 0.0, 0.0]]))
    nbr = [(0.0, -gap, 0.0)] if gap is not None else np.zeros((0, 3))  # a MAV across the line
    view = _view((0.0, distance, 5.0), nbr, velocity=(0.0, velocity, 0.0), passive=not active, active=active,
                 shown=shown)
    fly, axes, force = evasion.fountain_flight(f, view, F)
    assert fly[0] and force[0, 2] == 0.0
    return force[0], axes[0]


def test_the_flight_is_a_velocity_target_to_the_offset_that_never_pulls_towards_the_line():
    def y(*args, **kw):
        force, axes = _flight(*args, **kw)
        assert force[0] == 0.0 and axes[1] @ axes[1] == 0.0  # a Passive agent: across the line only
        return force[1]
    assert y(0.5) == pytest.approx(F.gain * F.speed)  # from rest, far from the offset: full speed
    assert y(0.5, velocity=F.speed) == pytest.approx(0.0)  # at speed: no more
    assert y(F.offset - 0.5) == pytest.approx(F.gain * 0.5 * F.gain * 0.5)  # within 2 speed / gain: slower
    assert y(F.offset + 1.0) == 0.0  # beyond the offset at rest: nothing
    assert y(F.offset + 1.0, velocity=1.0) == pytest.approx(-F.gain)  # moving out: it brakes
    assert y(F.offset + 1.0, velocity=-0.3) == pytest.approx(0.3 * F.gain)  # drifting in: it holds
    # At the offset with the nearest MAV across 0.2 m beyond the link: it closes in, slowly.
    assert y(F.offset, gap=F.link + 0.2) == pytest.approx(F.gain * -0.5 * F.gain * 0.2)
    assert y(F.offset, gap=F.link + 5.0) == pytest.approx(-F.gain * F.rejoin_speed)
    assert y(F.offset, gap=F.link - 0.5) == 0.0  # within the link: it holds
    # After the escape a Passive agent returns to the rejoin distance.
    assert y(F.offset, shown=False) == pytest.approx(-F.gain * F.rejoin_speed)


def test_an_active_agent_startles_across_the_line_alone():
    force, axes = _flight(0.5, active=True)  # at rest; it drew the line flying 0.5 m/s along it
    np.testing.assert_allclose(axes, [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    np.testing.assert_allclose(force, [F.gain * 0.5, F.gain * F.speed, 0.0])


def test_after_the_escape_a_passive_agent_flocks_again_once_back_at_the_rejoin_distance():
    f = replace(evasion.Fountain.empty(1), side=np.array([[0.0, 1.0, 0.0]]))
    away = evasion.fountain_update(f, _view((0.0, F.rejoin + 1.0, 5.0), np.zeros((0, 3)), passive=True,
                                            shown=False), F)
    back = evasion.fountain_update(f, _view((0.0, F.rejoin + 0.1, 5.0), np.zeros((0, 3)), passive=True,
                                            shown=False), F)
    assert away.known[0] and not back.known[0]
    assert back.over[0] and not away.over[0]  # back: its escape is over
    again = evasion.fountain_read(back, np.array([True]), np.zeros((1, 3)), np.zeros((1, 3)),
                                  np.array([[1]]), np.zeros((1, 1, 3)), np.array([[True]]), 2.0)
    assert not again.over[0]  # a new escape shown


def test_an_agent_whose_active_mode_ends_returns_to_its_group_off_its_line():
    # It startled to the offset on +y of the x axis; Normal again (the predator gone), it keeps
    # its line and closes at the rejoin speed across it (its Cohesion would run it into its
    # group), flocks once back at the rejoin distance, and draws a new line if Active again.
    f = replace(evasion.Fountain.empty(1), side=np.array([[0.0, 1.0, 0.0]]), ref=np.array([[0.5, 0.0, 0.0]]))
    far = _view((0.0, F.offset, 5.0), np.zeros((0, 3)))  # neither Active nor Passive
    g = evasion.fountain_update(f, far, F)
    assert g.known[0] and g.returning[0] and not g.over[0]
    fly, axes, force = evasion.fountain_flight(g, far, F)
    assert fly[0]
    np.testing.assert_allclose(axes[0], [[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])  # across the line only
    np.testing.assert_allclose(force[0], [0.0, -F.gain * F.rejoin_speed, 0.0])
    near = _view((0.0, F.rejoin + 0.1, 5.0), np.zeros((0, 3)))
    back = evasion.fountain_update(g, near, F)
    assert not back.known[0] and not back.returning[0]
    assert not evasion.fountain_flight(back, near, F)[0][0]  # it flocks
    # Active again on the way back: the predator now ahead on +y, the agent on its line.
    anew = evasion.fountain_update(g, _view((0.0, F.offset, 5.0), [(0.0, -2 * F.offset, 0.0)], active=True,
                                            predator=(0.0, 20.0, 5.0)), F)
    assert not anew.returning[0]
    np.testing.assert_allclose(anew.base[0], [0.0, 0.0, 5.0])  # its group's centroid now
    np.testing.assert_allclose(anew.side[0], [1.0, 0.0, 0.0])  # the left of the heading -y


def test_the_code_missing_for_a_moment_is_not_the_end_of_the_escape():
    # Shown at t = 0, 0.2 m off the line: a frame without the code (a missed detection, a
    # neighbour hidden for a step) within the hold keeps the line and the flight to the offset.
    f = replace(evasion.Fountain.empty(1), side=np.array([[0.0, 1.0, 0.0]]), shown_at=np.array([0.0]))

    def at(t):
        view = _view((0.0, 0.2, 5.0), np.zeros((0, 3)), t=t, passive=True, shown=False)
        g = evasion.fountain_update(f, view, F)
        return g, evasion.fountain_flight(g, view, F)[2][0, 1]
    kept, across = at(0.5 * F.hold)
    assert kept.known[0] and across == pytest.approx(F.gain * F.speed)
    assert not at(F.hold + 0.1)[0].known[0]  # beyond it the escape is over: back, it flocks


def test_the_flocking_terms_act_off_the_flights_axes_only_and_the_parameters_are_checked():
    axes = np.array([[[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]], [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]])
    got = evasion.without(np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]), axes)
    np.testing.assert_allclose(got, [[1.0, 0.0, 3.0], [0.0, 0.0, 3.0]])
    for key in ("offset", "speed", "gain", "cue", "cue_speed", "link", "rejoin", "rejoin_speed", "window",
                "hold"):
        with pytest.raises(ValueError, match=key):
            SwarmParams.from_dict({"escape": {"fountain": {key: 0.0}}}, base=UVDAR)


def test_a_passive_agent_waiting_for_the_startle_holds_the_flocks_velocity():
    # It read the escape at t = 0 flying with the flock at 0.5 m/s along x; the Following force
    # takes it along with the startle (here 1 m/s along y). Until the line shows, within the
    # window, it holds the flock's velocity on both horizontal axes; past it, the thesis' Passive.
    f = replace(evasion.Fountain.empty(1), ids=np.array([[7]]), start=np.zeros((1, 1, 3)),
                ref=np.array([[0.5, 0.0, 0.0]]), shown_at=np.array([0.0]))

    def flight(t):
        view = _view((0.0, 0.0, 5.0), [(5.0, 0.0, 0.0)], t=t, velocity=(0.4, 1.0, 0.3), passive=True, ids=[7])
        return evasion.fountain_flight(f, view, F)
    fly, axes, force = flight(0.5)
    assert fly[0]
    np.testing.assert_allclose(axes[0], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    np.testing.assert_allclose(force[0], [F.gain * 0.1, -F.gain * 1.0, 0.0])
    assert not flight(F.window + 0.1)[0][0]
