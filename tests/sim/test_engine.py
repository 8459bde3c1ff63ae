"""The closed loop end to end: built-in scenarios, determinism, faults, outputs, bad input."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import yaml

from sim.cli import main
from sim.engine import Simulation
from sim.metrics import compute
from sim.scenario import BUILTIN_DIR, builtin_scenarios, load_sim_scenario, parse

THESIS_SCENARIOS = {
    "matlab-50", "six-states-all-comm", "six-states-all-nocomm", "six-states-one-comm",
    "six-states-one-nocomm", "boids-states-centre", "boids-states-hit", "obstacles-states-house",
    "obstacles-states-forest",
}


def shortened(name: str, duration: float, **changes) -> object:
    data = yaml.safe_load((BUILTIN_DIR / f"{name}.yaml").read_text())
    data["duration"] = duration
    data.update(changes)
    return parse(data)


def test_builtins_are_there_and_load():
    assert THESIS_SCENARIOS <= set(builtin_scenarios())
    for name in builtin_scenarios():
        assert load_sim_scenario(name).spec.duration > 0


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(THESIS_SCENARIOS - {"matlab-50"})
                         + ["four-uvdar-one-nocomm", "obstacles-uvdar-forest", "four-uvdar-onestates-nocomm"])
def test_every_builtin_runs_without_nan(name):
    # UVDAR scenarios default to render sensing; here the fitted model keeps CI fast (render
    # sensing closes the loop in its own tests below and in the demo).
    changes = {"sensing": "model"} if "uvdar" in name else {}
    result = Simulation(shortened(name, 20.0, **changes)).run()
    assert np.isfinite(result.log.position).all() and result.nan_events == 0
    m = compute(result)
    assert m["t_s"] is not None  # the predator reaches the swarm within 20 s


@pytest.mark.slow
def test_boids_alone_are_hit_when_hunted():
    m = compute(Simulation(load_sim_scenario("boids-states-hit")).run())
    assert m["collisions"]["mav_predator"] >= 1 and not m["escaped"]


@pytest.mark.slow
def test_escape_with_communication_reacts_faster_than_without():
    comm = compute(Simulation(shortened("six-states-all-comm", 25.0)).run())
    nocomm = compute(Simulation(shortened("six-states-all-nocomm", 25.0)).run())
    assert comm["t_r"] is not None and nocomm["t_r"] is not None
    assert comm["t_r"] < nocomm["t_r"]
    assert comm["escaped"] and comm["collisions"]["mav_predator"] == 0


def test_same_seed_same_run():
    sc = shortened("six-states-all-comm", 6.0)
    a, b = Simulation(sc, seed=4).run(), Simulation(sc, seed=4).run()
    np.testing.assert_array_equal(a.log.position, b.log.position)
    c = Simulation(sc, seed=5).run()
    assert not np.array_equal(a.log.position, c.log.position)


def test_faults_leave_no_nan():
    sc = shortened("six-states-all-comm", 12.0, faults={
        "loss_bursts": [{"start": 3.0, "end": 6.0}],
        "failures": [{"mav": 2, "time": 4.0}],
        "dropouts": [{"mav": 1, "start": 2.0, "end": 5.0}],
    }, comm={"latency": 0.1, "loss": 0.3, "range": 100.0})
    result = Simulation(sc).run()
    assert np.isfinite(result.log.position).all() and result.nan_events == 0
    assert not result.log.flying[-1, 2]  # the failed MAV fell
    assert result.log.position[-1, 2, 2] == 0.0  # and lies on the ground


def test_fast_predator_and_kalman_tracking():
    sc = shortened("six-states-all-nocomm", 10.0, tracking="kalman", gps_noise=0.5,
                   predator={"start": [30.0, 0.0, 5.0], "behaviour": {"hunt": {"speed": 9.0}},
                             "limits": {"v_max": 10.0, "a_max": 8.0, "radius": 0.5}})
    result = Simulation(sc).run()
    assert np.isfinite(result.log.position).all()


@pytest.mark.slow
def test_sim_run_writes_metrics_log_and_plots(tmp_path):
    path = tmp_path / "short.yaml"
    data = yaml.safe_load((BUILTIN_DIR / "six-states-all-comm.yaml").read_text())
    data["duration"] = 16.0
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    assert main(["sim", "run", str(path), "--out", str(out), "--seed", "1", "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("t_s", "t_d", "t_e", "t_r", "min_dist_predator", "min_dist_agents", "min_dist_obstacles",
                "collisions", "escaped", "real_time_factor"):
        assert key in metrics
    log = pd.read_parquet(out / "log.parquet")
    assert set(log["mav"]) == set(range(6)) | {-1}
    assert (out / "predator_distance.png").is_file() and (out / "agent_distance.png").is_file()


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"swarm": {"count": 6, "wings": 2}}, "unknown key 'swarm.wings'"),
        ({"duration": -1}, "'duration'"),
        ({"params": "no-such-preset"}, "no such parameter file"),
        ({"faults": {"failures": [{"mav": 9, "time": 1.0}]}}, "fault names MAV 9"),
        ({"predator": {"start": [40, 0, 5], "behaviour": {"centre": {}}, "seer": 6}}, "predator.seer"),
        ({"route": {"points": [[0, 0, 5], [0, 0, 5]]}}, "two consecutive points coincide"),
    ],
)
def test_bad_scenarios_exit_2_with_one_line(tmp_path, capsys, change, match):
    data = yaml.safe_load((BUILTIN_DIR / "six-states-all-comm.yaml").read_text())
    data.update(change)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["sim", "run", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and match in err[0]
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_unknown_scenario_and_sensing(tmp_path, capsys):
    assert main(["sim", "run", "nope", "--out", str(tmp_path)]) == 2
    assert "neither a built-in simulation scenario" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["sim", "run", "six-states-all-comm", "--out", str(tmp_path), "--sensing", "radar"])
    assert info.value.code == 2 and "invalid choice: 'radar'" in capsys.readouterr().err


def test_sensing_flag_switches_to_the_uvdar_model(tmp_path):
    out = tmp_path / "m"
    assert main(["sim", "run", str(BUILTIN_DIR / "six-states-all-comm.yaml"), "--out", str(out),
                 "--sensing", "model", "--no-plots", "--quiet"]) == 0
    assert json.loads((out / "metrics.json").read_text())["t_s"] is not None


def test_ideal_particles_follow_the_controller_velocity():
    sc = shortened("six-states-all-comm", 3.0, swarm={"count": 6, "spacing": 5.0, "dynamics": "ideal",
                                                      "limits": {"v_max": 1.0}})
    result = Simulation(sc).run()
    speed = np.linalg.norm(result.log.velocity, axis=2)
    assert np.isfinite(result.log.position).all() and speed.max() <= 1.0 + 1e-9


UVDAR_SCENARIOS = ["four-uvdar-all-comm", "four-uvdar-all-nocomm", "four-uvdar-one-comm",
                   "four-uvdar-one-nocomm", "boids-uvdar-centre", "boids-uvdar-hit",
                   "obstacles-uvdar-house", "obstacles-uvdar-forest"]


def test_uvdar_scenarios_are_built_in_with_render_sensing():
    assert set(UVDAR_SCENARIOS) <= set(builtin_scenarios())
    assert all(load_sim_scenario(n).spec.sensing == "render" for n in UVDAR_SCENARIOS)


@pytest.mark.slow
def test_passive_mode_without_communication_through_the_active_code():
    """Thesis 4.4.2: one MAV sees the predator; the others turn Passive on its LED code."""
    nocomm = compute(Simulation(shortened("four-uvdar-one-nocomm", 22.0, sensing="model")).run())
    comm = compute(Simulation(shortened("four-uvdar-one-comm", 22.0, sensing="model")).run())
    assert nocomm["t_e"] is not None and nocomm["t_r"] is not None  # everybody escaped
    assert comm["t_r"] < nocomm["t_r"]
    for m in (comm, nocomm):
        assert m["collisions"]["mav_mav"] == 0 and m["collisions"]["mav_predator"] == 0


def test_uvdar_model_errors_follow_the_fit():
    from sim.sensing_model import UvdarModel

    model = UvdarModel.load()
    rng = np.random.default_rng(0)
    rel = np.tile([[8.0, 0.0, 0.0]], (20000, 1))
    meas = model.measure(rel, rng)
    r = np.linalg.norm(meas, axis=1)
    assert np.mean(r) - 8.0 == pytest.approx(model.range_bias[0] + model.range_bias[1] * 8.0, abs=0.01)
    assert np.std(r) == pytest.approx(model.range_std[0] + model.range_std[1] * 8.0, rel=0.05)
    assert model.code_switch > 0  # the decoder needs frames to read a new code


def test_the_rig_is_blind_straight_ahead():
    from sim.sensing_model import UvdarModelSensing

    sc = load_sim_scenario("four-uvdar-all-comm")
    sim = Simulation(sc)
    assert isinstance(sim.sensing, UvdarModelSensing)
    seen = sim.sensing._in_view(np.array([[5.0, 0.0, 0.0], [0.0, 5.0, 0.0], [4.0, 3.0, 0.0]]))
    np.testing.assert_array_equal(seen, [False, True, True])


@pytest.mark.slow
def test_render_sensing_closes_the_loop_through_the_uvdar_pipeline():
    """Rendered UV frames, decoded, drive the swarm: the others turn Passive on the LED code."""
    data = yaml.safe_load((BUILTIN_DIR / "four-uvdar-one-nocomm.yaml").read_text())
    data.update(duration=17.0, sensing="render")
    result = Simulation(parse(data), seed=1).run()
    m = compute(result)
    assert np.isfinite(result.log.position).all() and result.nan_events == 0
    assert m["t_d"] is not None and m["t_e"] is not None  # detected, and everybody escaping
    assert m["collisions"]["mav_predator"] == 0  # (its speed is bench_sim's to measure, not a test's)


def test_render_sensing_beyond_the_manchester_set_identifies_high_ids():
    # 28 MAVs: more than the 26 identities of the real code set, so generated 20-bit codes.
    # Without the neighbour tracks (uvdar_hold 0): the decoded estimates themselves, not the
    # tracks' cautious positions (a standard deviation nearer), are what is located here.
    sc = parse({
        "name": "render-28", "duration": 0.6, "params": "gazebo-4-uvdar", "sensing": "render",
        "uvdar_hold": 0.0,
        "swarm": {"count": 28, "formation": "grid", "spacing": 4.0, "centre": [0.0, 0.0, 5.0],
                  "formation_yaw": 22.5},
        "predator": {"start": [60.0, 22.5, 5.0], "start_time": 0.0, "behaviour": {"centre": {"speed": 1.0}}},
    })
    sim = Simulation(sc)
    assert len(sim.sensing.book.codes) == 30
    state = sim.state
    for step in range(37):  # 0.6 s at 60 Hz: longer than one 20-bit code
        t = step / 60.0
        sim.sensing.record(t, state)
    obs = sim.sensing.perceive(state, 0.6)
    seen = set(obs.nbr_ids[obs.nbr_ids >= 0].tolist())
    assert {26, 27} & seen  # MAVs whose codes are generated ones are identified
    # and located as well as the others (median error a few % of range, as bench_uvdar's)
    def median_error(select):
        errs = []
        for i, c in np.argwhere(select):
            true = state.mavs.p[obs.nbr_ids[i, c]] - state.mavs.p[i]
            errs.append(np.linalg.norm(obs.nbr_rel[i, c] - true) / np.linalg.norm(true))
        return np.median(errs)

    high = median_error(obs.nbr_ids >= 26)
    assert high < 0.1
    assert high < 2 * median_error((obs.nbr_ids >= 0) & (obs.nbr_ids < 26))


@pytest.mark.slow
def test_an_active_mav_slides_off_the_predators_path_along_the_house():
    """``obstacles-uvdar-house``, sensor model, seed 12: a MAV fleeing along the predator's line
    reaches the house 1.5 m from its wall, inside r_O. The thesis' orthogonal force (2.22)
    slides it on along its velocity, towards the predator's line, and the predator catches it
    at 22 s (0.74 m apart); sliding along v + 0.5 s F_E there (``obstacle.slide_escape``, as
    shipped) takes it off the line (0.99 m: 0.14 m between the hulls)."""
    shipped = {"braking": {}, "obstacle": {"slide_escape": 0.5}}
    thesis_slide = {"braking": {}, "obstacle": {"slide_escape": 0.0}}
    caught = compute(Simulation(shortened("obstacles-uvdar-house", 25.0, sensing="model",
                                          params_override=thesis_slide), seed=12).run())
    slid = compute(Simulation(shortened("obstacles-uvdar-house", 25.0, sensing="model",
                                        params_override=shipped), seed=12).run())
    assert load_sim_scenario("obstacles-uvdar-house").params.obstacle.slide_escape == 0.5
    assert caught["collisions"]["mav_predator"] == 1
    assert slid["collisions"] == {"mav_mav": 0, "mav_predator": 0, "mav_obstacle": 0}
    assert slid["min_dist_predator"] > caught["min_dist_predator"] + 0.2


@pytest.mark.parametrize("name", ["six-states-one-comm", "four-uvdar-all-nocomm"])
def test_the_lateral_escape_keeps_the_swarm_off_the_predators_path(name):
    """Tables 5.3 and 5.6 (the UVDAR one with its sensor model), one seed each, as shipped
    (the lateral escape) and with (4.1)."""
    data = yaml.safe_load((BUILTIN_DIR / f"{name}.yaml").read_text())
    data["duration"] = 25.0
    if "uvdar" in name:
        data["sensing"] = "model"
    runs = {}
    for direction, lateral in (("(4.1)", None), ("lateral", {})):
        data["params_override"]["escape"] = {**data["params_override"].get("escape", {}), "lateral": lateral}
        runs[direction] = compute(Simulation(parse(data), seed=7).run())
    lat, thesis = runs["lateral"], runs["(4.1)"]
    assert lat["min_dist_predator"] >= 3.0 and lat["min_dist_predator"] > thesis["min_dist_predator"] + 0.3
    assert lat["collisions"] == {"mav_mav": 0, "mav_predator": 0, "mav_obstacle": 0}
    assert lat["t_r"] == thesis["t_r"]  # the direction changes where the MAVs go, not when


@pytest.mark.parametrize("name", ["four-uvdar-one-nocomm", "four-uvdar-onestates-nocomm"])
def test_the_fountain_parts_the_group_round_the_predators_line(name):
    """Tables 5.8 and A.2 with the UVDAR sensor model, one seed each: the one MAV that sees the
    predator is the corner farthest from it and nothing is sent. With the thesis' escape the
    others follow it down the predator's path; with the fountain and the guard (as shipped)
    the group parts round the path, stays one r_B-linked group, and rejoins."""
    data = yaml.safe_load((BUILTIN_DIR / f"{name}.yaml").read_text())
    data.update(duration=30.0, sensing="model")
    shipped = compute(Simulation(parse(data), seed=11).run())
    data["params_override"]["escape"] = {"fountain": None, "guard": None}
    thesis = compute(Simulation(parse(data), seed=11).run())
    assert load_sim_scenario(name).params.escape.fountain is not None
    assert thesis["min_dist_predator"] < 2.5 and shipped["min_dist_predator"] >= 3.0
    assert shipped["collisions"] == {"mav_mav": 0, "mav_predator": 0, "mav_obstacle": 0}
    assert shipped["groups_max"] == 1
    assert shipped["t_r"] <= thesis["t_r"] + 0.1


@pytest.mark.slow
def test_a_hundred_mavs_escape_without_contact_on_an_unseen_seed():
    """swarm-100-states (the topological neighbourhood, braking and the tuned parameters): the
    predator flies through the swarm and meets no MAV, no two MAVs meet, the closest pair
    stays beyond 1 m."""
    m = compute(Simulation(load_sim_scenario("swarm-100-states"), seed=4242).run())
    assert m["collisions"] == {"mav_mav": 0, "mav_predator": 0, "mav_obstacle": 0}
    assert m["escaped"] and m["min_dist_agents"] >= 1.0 and m["t_s"] is not None


@pytest.mark.slow
def test_the_thesis_neighbourhood_collapses_a_hundred_mavs():
    """The same swarm with section 2.1's r_B neighbourhood and the summed Separation (2.10): the
    mean Cohesion of tens of neighbours pulls the formation together before any predator."""
    data = yaml.safe_load((BUILTIN_DIR / "swarm-100-states.yaml").read_text())
    data.update(duration=8.0, predator=None)
    data["params_override"] = {"neighbourhood": None}
    topo = dict(data, params_override={})
    thesis_pair = compute(Simulation(parse(data), seed=1).run())["min_dist_agents"]
    topo_pair = compute(Simulation(parse(topo), seed=1).run())["min_dist_agents"]
    assert thesis_pair < 1.5 < topo_pair


@pytest.mark.slow
def test_a_hundred_mavs_on_uvdar_fly_level_and_escape_without_contact():
    """swarm-100-uvdar (the UVDAR sensor model, level flight): on an unseen seed no contact, the
    closest pair beyond 1 m, and every MAV within half a metre of its starting altitude, where
    3D Boids (level flight off) spread half the swarm over more than a metre of altitude."""
    result = Simulation(load_sim_scenario("swarm-100-uvdar"), seed=4243).run()
    m = compute(result)
    assert m["collisions"] == {"mav_mav": 0, "mav_predator": 0, "mav_obstacle": 0}
    assert m["escaped"] and m["min_dist_agents"] >= 1.0
    z = result.log.position[..., 2]
    data = yaml.safe_load((BUILTIN_DIR / "swarm-100-uvdar.yaml").read_text())
    data["params_override"] = {"level": None}
    z3d = Simulation(parse(data), seed=4243).run().log.position[..., 2]
    assert np.abs(z - z[0]).max() < 0.5
    assert np.median(np.abs(z3d - z3d[0]).max(axis=0)) > 1.0
