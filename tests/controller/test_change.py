"""The change test that reads an escape from a neighbour's motion (controller.change)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.change import ChangeState, Sight, change_step, predicted_forces, predicted_step
from controller.params import ChangeParams, ResponseParams, SwarmParams
from controller.swarm import PASSIVE, Padded, SwarmController, SwarmObservation
from controller.vehicle import respond

DT = 0.1


def run(u_seq, params, known=True):
    """Feed one pair's relative velocities ``(T,3)``; the CUSUM statistic after each step."""
    state = ChangeState.fresh(np.asarray(u_seq[0], float)[None])
    g = [0.0]
    for u in u_seq[1:]:
        state = change_step(state, np.array([known]), np.asarray(u, float)[None], DT, params)
        g.append(float(state.g[0]))
    return np.array(g)


def ramp(accel, steps, start=5):
    """Relative velocities of a neighbour that holds still, then accelerates at ``accel`` (3,)."""
    k = np.arange(steps)
    return np.maximum(k - start, 0)[:, None] * DT * np.asarray(accel, float)


def test_smooth_relative_motion_never_alarms():
    """A constant relative velocity, and a constant relative acceleration (what the mean
    learns), leave the statistic at zero."""
    p = ChangeParams()
    np.testing.assert_array_equal(run(np.tile([1.0, -0.5, 0.0], (50, 1)), p), 0.0)
    steady = np.arange(50)[:, None] * DT * np.array([0.8, 0.0, 0.0])  # 0.8 m/s^2 all along
    assert run(steady, p).max() == 0.0


def test_a_step_of_the_relative_acceleration_alarms_after_threshold_over_excess():
    """From rest a step to |a| = 1 m/s^2 at step 6: the first deviation from the mean (0) is
    1 m/s^2, so g grows by (1 - drift) dt = 0.07 m/s, past the 0.02 m/s threshold at once;
    with threshold 0.1 it takes two steps (the mean follows the step: the second deviation
    is 1 - 0.2 = 0.8 m/s^2, adding 0.05)."""
    p = ChangeParams(drift=0.3, threshold=0.02, memory=0.5)
    g = run(ramp([1.0, 0.0, 0.0], 30), p)
    first = int(np.argmax(g > p.threshold))
    assert first == 6 and math.isclose(g[6], 0.07, rel_tol=1e-9)
    g2 = run(ramp([1.0, 0.0, 0.0], 30), ChangeParams(drift=0.3, threshold=0.1, memory=0.5))
    assert int(np.argmax(g2 > 0.1)) == 7 and math.isclose(g2[7], 0.07 + 0.05, rel_tol=1e-9)


def test_a_step_below_the_drift_is_not_an_escape():
    """A change of the relative acceleration smaller than the drift never accumulates."""
    assert run(ramp([0.0, 0.25, 0.0], 40), ChangeParams(drift=0.3)).max() == 0.0


def test_a_single_spike_accumulates_less_than_a_sustained_change():
    """One step of 0.5 m/s^2 and back (a manoeuvre's transient) adds (0.5 - 0.3) dt and the
    deviations that follow; the statistic then drains back to zero."""
    p = ChangeParams(drift=0.3, threshold=0.05, memory=0.5)
    u = np.zeros((40, 3))
    u[10:, 0] = 0.05  # 0.5 m/s^2 for one step, then a constant relative velocity
    g = run(u, p)
    assert 0.0 < g.max() < p.threshold
    assert g[-1] == 0.0


def test_a_pair_not_seen_at_the_last_step_starts_afresh():
    """An unknown pair keeps nothing of the state passed in: no acceleration from a jump in u."""
    p = ChangeParams()
    stale = ChangeState(np.array([[5.0, 0, 0]]), np.array([[3.0, 0, 0]]), np.array([9.0]), np.array([7]))
    new = change_step(stale, np.array([False]), np.zeros((1, 3)), DT, p)
    assert new.g[0] == 0.0 and new.age[0] == 1
    np.testing.assert_array_equal(new.a, 0.0)
    # Seen once: a relative velocity but no acceleration yet; twice: the mean starts.
    once = change_step(new, np.array([True]), np.array([[1.0, 0, 0]]), DT, p)
    assert once.age[0] == 2 and once.g[0] == 0.0
    np.testing.assert_allclose(once.a, [[10.0, 0, 0]])


def test_a_step_at_one_instant_changes_nothing():
    p = ChangeParams()
    state = ChangeState(np.array([[1.0, 0, 0]]), np.array([[0.5, 0, 0]]), np.array([0.01]), np.array([4]))
    same = change_step(state, np.array([True]), np.array([[3.0, 0, 0]]), 0.0, p)
    assert same.g[0] == 0.01 and same.age[0] == 4
    np.testing.assert_array_equal(same.a, state.a)


def test_smoothing_trades_sensitivity_for_immunity_to_velocity_noise():
    """White velocity noise of 0.1 m/s per axis (finite differences: about 1.4 m/s^2) trips the
    unsmoothed test; smoothed over 1 s it stays at zero. The smoothed test still reads a
    5 m/s^2 change within 0.6 s, but no longer a 3 m/s^2 one: on filtered UVDAR velocities
    the test is a safety net, the active-mode LED code the reading (benchmarks/discussion.md)."""
    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, 0.1, (300, 3))
    raw = ChangeParams(drift=0.5, threshold=0.3, memory=0.5)
    smooth = ChangeParams(drift=0.5, threshold=0.3, memory=0.5, smoothing=1.0)
    assert run(noise, raw).max() > raw.threshold
    assert run(noise, smooth).max() == 0.0
    g = run(noise + ramp([5.0, 0.0, 0.0], 300, start=200), smooth)
    assert 200 < int(np.argmax(g > smooth.threshold)) <= 206
    assert run(noise + ramp([3.0, 0.0, 0.0], 300, start=200), smooth).max() < smooth.threshold


@pytest.mark.parametrize("bad", [{"drift": 0.0}, {"threshold": -1.0}, {"memory": float("nan")},
                                 {"smoothing": -0.1}])
def test_change_params_reject_impossible_values(bad):
    with pytest.raises(ValueError, match="ChangeParams"):
        ChangeParams(**bad)


def test_passive_trigger_change_needs_its_parameters():
    with pytest.raises(ValueError, match="change is required"):
        SwarmParams.from_dict({"escape": {"passive_trigger": "change"}},
                              base=SwarmParams.preset("gazebo-6-states"))


def swarm_step(ctrl, t, pos, vel, nbr_vel, velocity_ref=None):
    """Two agents that see each other; agent 0's neighbour velocity is ``nbr_vel``."""
    obs = SwarmObservation(pos, vel, np.array([[1], [0]]), (pos[::-1] - pos)[:, None, :],
                           nbr_vel[:, None, :], np.zeros((2, 1), bool), Padded.empty(2),
                           Padded.empty(2), Padded.empty(2), velocity_ref=velocity_ref)
    return ctrl.step(obs, t)


def test_a_manoeuvre_of_the_whole_swarm_is_not_an_escape_but_one_neighbour_alone_is():
    """Both agents accelerate alike (a route's turn): their relative velocity is constant and
    neither turns Passive. The same acceleration of the neighbour alone is an escape. The
    thesis' (4.8) reads neither: 0.3 m/s^2 changes the velocity by far less than delta_TH."""
    base = SwarmParams.preset("gazebo-6-states")
    params = SwarmParams.from_dict({"escape": {"passive_trigger": "change", "change": {}}}, base=base)
    pos = np.array([[0.0, 0.0, 5.0], [4.0, 0.0, 5.0]])

    def fly(own_accel, nbr_accel, p):
        ctrl = SwarmController(2, p)
        for k in range(30):
            t = k * DT
            turn = max(t - 1.0, 0.0)
            vel = np.array([[1.0, 0, 0], [1.0, 0, 0]]) + turn * np.array([own_accel, nbr_accel])
            d = swarm_step(ctrl, t, pos, vel, vel[::-1])
        return d.mode

    assert (fly([0, 3.0, 0], [0, 3.0, 0], params) == 0).all()  # a common 3 m/s^2 turn
    assert fly([0, 0, 0], [0, 1.0, 0], params)[0] == PASSIVE  # the neighbour alone accelerates
    assert (fly([0, 0, 0], [0, 1.0, 0], base) == 0).all()  # (4.8): 0.1 m/s per step, delta < 0.75


def test_the_relative_motion_is_read_against_the_own_velocity_of_the_same_instant():
    """States sharing delivers neighbours' velocities a latency late: against the current own
    velocity a common turn looks like a relative acceleration for one latency, against the own
    velocity sent at the same instant (velocity_ref) it does not."""
    params = SwarmParams.from_dict({"escape": {"passive_trigger": "change", "change": {}}},
                                   base=SwarmParams.preset("gazebo-6-states"))
    pos = np.array([[0.0, 0.0, 5.0], [4.0, 0.0, 5.0]])
    modes = {}
    for ref in (False, True):
        ctrl = SwarmController(2, params)
        prev = np.array([[1.0, 0, 0], [1.0, 0, 0]])
        for k in range(30):
            t = k * DT
            vel = np.array([[1.0, 0, 0], [1.0, 0, 0]]) + max(t - 1.0, 0.0) * np.array([0, 3.0, 0])
            d = swarm_step(ctrl, t, pos, vel, prev[::-1], velocity_ref=prev if ref else None)
            prev = vel
        modes[ref] = d.mode
    assert (modes[False] == PASSIVE).all()
    assert (modes[True] == 0).all()


# --- ChangeParams.predict: the residual of a Boids prediction ----------------------------------------

PREDICT = ChangeParams(drift=0.2, threshold=0.01, predict=ResponseParams())


def _swarm_obs(rng, n=6, migration=None, gain=0.0):
    """Every agent sees every other: positions ~4 m apart at 5 m, random velocities."""
    pos = rng.normal(0, 3.0, (n, 3)) + [0, 0, 5]
    vel = rng.normal(0, 0.8, (n, 3))
    ids = np.array([[j for j in range(n) if j != i] for i in range(n)])
    rel = pos[ids] - pos[:, None]
    return SwarmObservation(pos, vel, ids, rel, vel[ids], np.zeros(ids.shape, bool), Padded.empty(n),
                            Padded.empty(n), Padded.empty(n), migration=migration, migration_gain=gain)


@pytest.mark.parametrize("extra", ["", "braking", "route", "topological"])
def test_the_prediction_is_the_normal_mode_force_the_neighbour_flies(extra):
    """An agent that sees what its neighbours see predicts their Total force exactly: each of
    them computes, from the same states, the Cohesion, Separation and Alignment (and the braking
    term, the Migration term of a route, the k nearest) the prediction adds up."""
    rng = np.random.default_rng(3)
    params = SwarmParams.preset("gazebo-6-states")
    if extra == "braking":
        params = SwarmParams.from_dict({"braking": {}}, base=params)
    if extra == "topological":
        params = SwarmParams.from_dict({"neighbourhood": {"k": 3}}, base=params)
    migration, gain = None, 0.0
    obs = _swarm_obs(rng)
    if extra == "route":
        gain, leader = 1.5, np.array([2.0, 0.0, 0.0])
        migration = gain * (leader - obs.velocity)
        obs = _swarm_obs(np.random.default_rng(3), migration=migration, gain=gain)
    terms = SwarmController(6, params).forces(obs, np.zeros(6, np.int8), Padded.empty(6))
    total = sum(terms.values())
    sight = Sight(obs.nbr_ids, obs.nbr_rel, obs.nbr_vel, np.zeros((6, 3)), obs.velocity)
    force, _ = predicted_forces(obs.nbr_ids, obs.nbr_rel, obs.nbr_vel, sight, params,
                                None if migration is None else (migration, obs.velocity), gain)
    for i in range(6):
        np.testing.assert_allclose(force[i], total[obs.nbr_ids[i]], atol=1e-12)


def test_the_tracker_response_is_the_simulators():
    """``respond`` over a control period is the simulator's vehicle tracking the decision's
    reference segment (2.29, 2.32) at its physics rate."""
    from sim.dynamics import Limits, PointMasses, track

    rng = np.random.default_rng(4)
    v, a, f = rng.normal(0, 1, (3, 5, 3))
    f[0] *= 5.0  # beyond a_max: the limits act
    lim = Limits(v_max=2.0)
    state = PointMasses(np.zeros((5, 3)), v.copy(), a.copy())
    for q in range(5):
        tau = 0.02 * q
        state = track(state, v * tau + 0.5 * f * tau**2, v + f * tau, f, lim, 0.02)
    v_hat, a_hat = respond(v, a, f, ResponseParams(), 0.1, 5)
    np.testing.assert_allclose(v_hat, state.v, atol=1e-12)
    np.testing.assert_allclose(a_hat, state.a, atol=1e-12)


def _fly(force_seq, steps=30, view=None):
    """One neighbour flying the forces ``force_seq[k]`` (3,) through its tracker, observed with
    the Boids prediction ``predicted`` (3,) at each step: the CUSUM statistic after each step."""
    v, a = np.array([[0.5, 0.0, 0.0]]), np.zeros((1, 3))
    predicted = np.array([[0.3, 0.1, 0.0]])
    state = ChangeState.fresh(v)
    g, new_view = [], []
    for k in range(steps):
        view_k = np.array([0 if view is None else view[k]])
        state = predicted_step(state, np.array([k > 0]), v, predicted, view_k, DT, PREDICT)
        g.append(float(state.g[0]))
        new_view.append(bool(state.new_view[0]))
        v, a = respond(v, a, predicted + force_seq[k], PREDICT.predict, DT, 5)
    return np.array(g), np.array(new_view)


def test_a_neighbour_that_flies_its_prediction_shows_nothing():
    g, _ = _fly([np.zeros(3)] * 30)
    assert np.all(g == 0.0)


def test_an_escape_force_the_prediction_lacks_is_read_within_three_steps():
    """The Escape force (4.2) at d_E1 of Table B.2 (k_E 7, d_E2 15 m: 0.41 m/s^2) from step 10 on:
    past the tracker's lag the residual's deviation from its mean exceeds the drift."""
    g, _ = _fly([np.zeros(3)] * 10 + [np.array([0.41, 0.0, 0.0])] * 20)
    assert np.all(g[:11] == 0.0)
    first = int(np.argmax(g > PREDICT.threshold))
    assert g[first] > PREDICT.threshold and 11 <= first <= 13


def test_a_steady_error_of_the_prediction_is_learnt_not_read():
    """A constant force the agent cannot see (a neighbour's neighbour out of its sight) from the
    start: the residual's mean holds it and the statistic stays at zero."""
    g, _ = _fly([np.array([0.3, -0.2, 0.0])] * 15, steps=15)  # 15 steps: below its speed limit
    assert g.max() == 0.0


def test_a_change_of_the_neighbours_counted_restarts_the_mean_without_reading():
    """At step 10 a neighbour of the neighbour leaves the agent's sight: its pull (0.5 m/s^2)
    is no longer predicted. The new set is flagged, the mean starts afresh on the residual of
    the new prediction, and nothing is read; the same step without the flag is read."""
    lost = [np.zeros(3)] * 10 + [np.array([0.0, 0.5, 0.0])] * 20
    g, new_view = _fly(lost, view=[5] * 10 + [3] * 20)
    assert new_view[10] and not new_view[11:].any()
    assert g.max() <= PREDICT.threshold
    g_unflagged, _ = _fly(lost)
    assert g_unflagged.max() > PREDICT.threshold


def test_a_pair_seen_afresh_waits_for_a_prediction_from_a_full_sight():
    """The first two residuals of a new pair start nothing: the first comes from a guessed
    tracker state, the second from what the agent saw before it saw the pair. A neighbour
    that is far from its prediction throughout is read from the fourth step it is seen on."""
    state = ChangeState.fresh(np.zeros((1, 3)))
    g = []
    for k in range(5):
        state = predicted_step(state, np.array([k > 0]), np.array([[2.0 * k, 0, 0]]), np.zeros((1, 3)),
                               np.zeros(1, np.int64), DT, PREDICT)
        g.append(float(state.g[0]))
    assert g[:3] == [0.0, 0.0, 0.0] and g[4] > PREDICT.threshold

