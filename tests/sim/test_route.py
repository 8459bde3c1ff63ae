"""Escape without communication: a swarm on a route reads no escape, a real one is read fast.

The closed-loop runs here use seeds that the study (20 seeds from 0) does not.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from sim.engine import Route, Simulation
from sim.metrics import compute
from sim.scenario import BUILTIN_DIR, load_sim_scenario, parse


def with_escape(name: str, escape: dict, **changes) -> object:
    data = yaml.safe_load((BUILTIN_DIR / f"{name}.yaml").read_text())
    data.setdefault("params_override", {})["escape"] = escape
    data.update(changes)
    return parse(data)


def test_the_route_leader_flies_each_leg_at_its_speed_then_hovers():
    route = Route(np.array([[0, 0, 5], [10, 0, 5], [10, 20, 5]]), speed=2.0, gain=1.5, start_time=4.0)
    np.testing.assert_array_equal(route.leader_velocity(3.9), 0.0)
    np.testing.assert_allclose(route.leader_velocity(4.0), [2, 0, 0])
    np.testing.assert_allclose(route.leader_velocity(8.9), [2, 0, 0])  # 9.8 m of the first leg
    np.testing.assert_allclose(route.leader_velocity(9.1), [0, 2, 0])  # past the turn at 10 m
    np.testing.assert_array_equal(route.leader_velocity(19.0), 0.0)  # 30 m: the end
    assert route.migration(3.0, np.zeros((2, 3))) is None
    np.testing.assert_allclose(route.migration(5.0, np.array([[1.0, 1.0, 0.0]])), [[1.5, -1.5, 0.0]])


def test_a_scenario_without_predator_never_meets_one():
    m = compute(Simulation(load_sim_scenario("six-states-route-nocomm"), seed=101).run())
    assert m["t_s"] is None and m["t_d"] is None and m["min_dist_predator"] is None
    assert m["escaped"]


@pytest.mark.slow
def test_six_states_on_the_route_read_no_escape_and_follow_it():
    """60 s of 90 degree turns at 2 m/s: nobody leaves Normal mode, and the swarm flies the
    square (its centroid ends near the start after 120 m of route)."""
    result = Simulation(load_sim_scenario("six-states-route-nocomm"), seed=103).run()
    m = compute(result)
    assert m["false_escapes"] == 0 and (result.log.mode == 0).all()
    assert m["collisions"]["mav_mav"] == 0
    far = np.linalg.norm(result.log.position.mean(axis=1)[:, :2] - [30.0, 30.0], axis=1).min()
    assert far < 5.0  # it went round the far corner


@pytest.mark.slow
def test_four_uvdar_on_the_route_read_no_escape_from_noisy_velocities():
    result = Simulation(load_sim_scenario("four-uvdar-route-nocomm"), seed=104).run()
    assert compute(result)["false_escapes"] == 0


def test_an_oversensitive_test_reads_escapes_on_the_route():
    """The metric that counts false escapes, on a test set below the noise of a manoeuvre."""
    sc = with_escape("six-states-route-nocomm",
                     {"passive_trigger": "change", "change": {"drift": 0.05, "threshold": 0.001}},
                     duration=25.0)
    m = compute(Simulation(sc, seed=105).run())
    assert m["false_escapes"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["six-states-all-nocomm", "six-states-one-nocomm"])
def test_tables_5_2_and_5_4_are_read_within_half_a_second_and_flown_without_contact(name):
    """As shipped (the change test, the alarm of the Passive MAVs) against the thesis' velocity
    variance (4.8) and Passive mode on the same run of a seed the study does not use: t_r at
    most 0.5 s and defined, no contact, where (4.8) reads the smooth escape late or never
    (Tables 5.2, 5.4: 0.92 s and 0.93 s in the thesis)."""
    data = yaml.safe_load((BUILTIN_DIR / f"{name}.yaml").read_text())
    data["duration"] = 22.0
    shipped = compute(Simulation(parse(data), seed=106).run())
    assert shipped["t_r"] is not None and shipped["t_r"] <= 0.5
    assert shipped["false_escapes"] == 0
    assert shipped["collisions"] == {"mav_mav": 0, "mav_predator": 0, "mav_obstacle": 0}
    thesis = with_escape(name, {"delta_min_speed": 0.2, "lateral": {}, "passive_trigger": "velocity",
                                "change": None, "alarm": None}, duration=22.0)
    m = compute(Simulation(thesis, seed=106).run())
    assert m["t_r"] is None or m["t_r"] > 1.0


@pytest.mark.slow
def test_a_hovering_swarm_reads_no_escape_from_the_prediction_where_the_mean_misreads_it():
    """The swarm of Table 5.4 without its predator, 30 s: with the residual of the Boids
    prediction (as shipped) nobody leaves Normal mode; the test on the recent mean of the
    relative acceleration reads the flock's breathing as escapes."""
    data = yaml.safe_load((BUILTIN_DIR / "six-states-one-nocomm.yaml").read_text())
    data.pop("predator")
    data["duration"] = 30.0
    assert compute(Simulation(parse(data), seed=108).run())["false_escapes"] == 0
    data["params_override"]["escape"]["change"] = {"threshold": 0.02}  # predict: null, the defaults
    assert compute(Simulation(parse(data), seed=108).run())["false_escapes"] > 0


def test_states_sharing_reaches_as_far_as_the_scenario_says():
    """``states_range``: the neighbours' neighbours the prediction needs (20 m) against the
    default 1.2 r_B (9.6 m with Table B.2)."""
    data = yaml.safe_load((BUILTIN_DIR / "six-states-one-nocomm.yaml").read_text())
    data["swarm"] = {"count": 2, "formation": "grid", "spacing": 15.0, "centre": [0.0, 0.0, 5.0]}
    data["predator"]["seer"] = 0
    for states_range, seen in ((20.0, True), (None, False)):
        data["states_range"] = states_range
        sim = Simulation(parse(data), seed=0)
        obs = sim.sensing.perceive(sim.state, 0.0)
        assert bool((obs.nbr_ids >= 0).any()) is seen


@pytest.mark.slow
def test_the_prediction_takes_the_latency_of_states_sharing():
    """States two control steps late (0.15 s): the neighbours decided on states as old again,
    and the prediction pairs them so: no escape read on the route, Table 5.4 read in 0.4 s."""
    route = with_escape("six-states-route-nocomm", yaml.safe_load(
        (BUILTIN_DIR / "six-states-route-nocomm.yaml").read_text())["params_override"]["escape"],
        comm={"latency": 0.15}, duration=30.0)
    assert route.params.escape.change.predict.latency == 2
    assert compute(Simulation(route, seed=109).run())["false_escapes"] == 0
    data = yaml.safe_load((BUILTIN_DIR / "six-states-one-nocomm.yaml").read_text())
    data.update(comm={"latency": 0.15}, duration=20.0)
    m = compute(Simulation(parse(data), seed=109).run())
    assert m["t_r"] is not None and m["t_r"] <= 0.5 and m["false_escapes"] == 0
