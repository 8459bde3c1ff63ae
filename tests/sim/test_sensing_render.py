"""Render sensing's memory of neighbours, and the closed loop where every MAV escapes at once."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from controller.tracking import MAX_RANGE_STD, NeighbourMemory, range_std
from sim.engine import Simulation
from sim.metrics import compute
from sim.scenario import BUILTIN_DIR, parse
from sim.sensing_render import History

OWN = np.zeros(3)


def _cov(rel, range_std, bearing_std=0.01):
    """A decoded estimate's covariance: ``range_std`` along ``rel``, ``bearing_std`` rad across."""
    rel = np.asarray(rel, float)
    r = np.linalg.norm(rel)
    u = rel / r
    across = (bearing_std * r) ** 2
    return across * (np.eye(3) - np.outer(u, u)) + range_std**2 * np.outer(u, u)


def _unit(v):
    return np.asarray(v, float) / np.linalg.norm(v)


def _single_spot(rel):
    """What the decoder gives for one LED spot: its bearing at the default 8 m, 6 m spread."""
    rel = 8.0 * np.asarray(rel, float) / np.linalg.norm(rel)
    return rel, _cov(rel, 6.0)


def test_a_single_spot_takes_the_remembered_range():
    memory = NeighbourMemory(hold=1.0)
    for k in range(5):  # a neighbour 4 m ahead, ranged, moving +y at 1 m/s
        rel = np.array([4.0, 0.1 * k, 0.0])
        out = memory.observe(2, 0.1 * k, OWN, rel, _cov(rel, 0.3), False)
        assert np.linalg.norm(out) <= np.linalg.norm(rel) + 1e-9  # never farther than measured
    memory.observe(2, 0.5, OWN, *_single_spot([4.0, 0.5, 0.0]), False)
    assert np.linalg.norm(memory.predicted(2, 0.5, OWN)) == pytest.approx(np.hypot(4.0, 0.5), abs=0.3)
    assert memory.known[2].t_fix == pytest.approx(0.4)  # a bearing does not renew the range


def test_a_bearing_without_memory_has_no_position():
    memory = NeighbourMemory(hold=1.0)
    assert memory.observe(1, 0.0, OWN, *_single_spot([8.0, 0.0, 0.0]), False) is None
    assert 1 not in memory.known
    rel = np.array([8.0, 0.0, 0.0])
    assert range_std(rel, _cov(rel, MAX_RANGE_STD + 1.0)) > MAX_RANGE_STD


def test_a_head_on_neighbour_seen_as_one_spot_keeps_closing():
    """Two MAVs closing head-on at 2 m/s: ranged from 8 m to 5 m, then one spot on the same
    bearing for 1.5 s. The filter's range keeps falling (the memory it replaces let it grow, the
    norm of a prediction left behind the observer), and what the controller gets is nearer still."""
    memory = NeighbourMemory(hold=1.0, v_max=2.0)
    t = 0.0
    for k in range(16):
        t = 0.1 * k
        rel = np.array([8.0 - 2.0 * t, 0.0, 0.0])
        memory.observe(3, t, OWN, rel, _cov(rel, 0.1 * rel[0]), False)
    ranges = []
    for k in range(1, 16):
        tk = t + 0.1 * k
        out = memory.observe(3, tk, OWN, *_single_spot([1.0, 0.0, 0.0]), False)
        est = np.linalg.norm(memory.predicted(3, tk, OWN))
        ranges.append((est, np.linalg.norm(out), 5.0 - 2.0 * 0.1 * k))
    est, handed, true = np.array(ranges).T
    assert np.all(np.diff(est) < 0)
    np.testing.assert_allclose(est, true, atol=0.6)
    assert np.all(handed <= est + 1e-9) and np.all(handed >= memory.floor - 1e-9)


def test_a_single_spot_with_a_brightness_bound_starts_at_the_bound():
    """Never ranged, one spot bounded at 4 m: the track starts at the bound, range spread 2 m, and
    the controller gets it a spread nearer (2 m). A bound of 2 m is handed at the 1.5 m floor."""
    memory = NeighbourMemory(hold=1.0)
    out = memory.observe(1, 0.0, OWN, *_single_spot([3.0, 0.0, 0.0]), False, range_max=4.0)
    np.testing.assert_allclose(memory.predicted(1, 0.0, OWN), [4.0, 0.0, 0.0], atol=1e-9)
    assert range_std(memory.predicted(1, 0.0, OWN), memory.known[1].P[:3, :3]) == pytest.approx(2.0)
    np.testing.assert_allclose(out, [2.0, 0.0, 0.0], atol=1e-9)
    near = memory.observe(2, 0.0, OWN, *_single_spot([0.0, 1.0, 0.0]), False, range_max=2.0)
    assert np.linalg.norm(near) == pytest.approx(memory.floor)


def test_a_track_beyond_the_brightness_bound_is_drawn_onto_it():
    """A neighbour ranged at 8 m whose next single spot is bright enough to be at most 5 m away:
    the track's range is 5 m (estimate projection), its bearing the filter's."""
    memory = NeighbourMemory(hold=1.0)
    rel = np.array([8.0, 0.0, 0.0])
    memory.observe(4, 0.0, OWN, rel, _cov(rel, 0.5), False)
    memory.observe(4, 0.1, OWN, *_single_spot(rel), False, range_max=5.0)
    assert np.linalg.norm(memory.predicted(4, 0.1, OWN)) == pytest.approx(5.0)
    memory.observe(4, 0.2, OWN, *_single_spot(rel), False, range_max=9.0)  # a looser bound: no pull
    assert np.linalg.norm(memory.predicted(4, 0.2, OWN)) == pytest.approx(5.0, abs=0.1)


def test_bearings_from_a_moving_observer_do_not_pull_a_far_track_in():
    """A vehicle 20 m away, seen as one spot only, whose brightness bounds it at 24 m; the observer
    flies across the line of sight at 2 m/s, and the spot is one LED or another, up to 0.245 m off
    the centre. A full Kalman update on these bearings drew the range in to 4 m in 2 s (range is
    unobservable from bearings without an observer manoeuvre; in the closed loop a predator's
    track fell from 23 m to 11 m in 0.3 s while it was 20 m away). Updated across the ray only,
    the range stays between the truth and the bound, and the across-ray error within the LEDs'
    offset."""
    rng = np.random.default_rng(3)
    target = np.array([20.0, 0.0, 0.0])
    memory = NeighbourMemory(hold=1.0, v_max=3.0, spot_offset=0.245)
    for k in range(21):
        t = 0.1 * k
        own = np.array([0.0, 2.0 * t, 0.0])
        led = target + np.array([0.0, rng.choice([-0.245, 0.245]), 0.0])
        memory.observe(7, t, own, *_single_spot(led - own), False, range_max=24.0)
        rel, true = memory.predicted(7, t, own), target - own
        assert np.linalg.norm(true) - 0.5 <= np.linalg.norm(rel) <= 24.0 + 1e-9
        bearing_error = np.arccos(np.clip(_unit(rel) @ _unit(true), -1.0, 1.0))
        assert bearing_error * np.linalg.norm(true) <= 0.5


def test_lost_neighbours_are_predicted_for_hold_seconds_then_forgotten():
    memory = NeighbourMemory(hold=1.0)
    for k in range(5):
        rel = np.array([3.0, 0.1 * k, 0.0])
        memory.observe(0, 0.1 * k, OWN, rel, _cov(rel, 0.2), False)
    memory.forget(1.0)
    assert memory.predicted(0, 1.0, OWN)[1] > 0.6  # moved on along +y at its estimated velocity
    memory.forget(1.5)
    assert memory.known == {}


def test_a_range_outside_the_gate_counts_as_a_bearing():
    """A wrong pairing of spots (a range twice the true one) right after a good fix moves the
    estimate across the ray only; the same range after ``hold`` s without one is taken."""
    memory = NeighbourMemory(hold=1.0)
    rel = np.array([5.0, 0.0, 0.0])
    memory.observe(1, 0.0, OWN, rel, _cov(rel, 0.3), False)
    memory.observe(1, 0.1, OWN, 2 * rel, _cov(2 * rel, 0.5), False)
    assert np.linalg.norm(memory.predicted(1, 0.1, OWN)) == pytest.approx(5.0, abs=0.2)
    assert memory.known[1].t_fix == 0.0
    memory.observe(1, 0.9, OWN, *_single_spot(rel), False)  # seen, not ranged
    memory.observe(1, 1.2, OWN, 2 * rel, _cov(2 * rel, 0.5), False)
    assert np.linalg.norm(memory.predicted(1, 1.2, OWN)) == pytest.approx(10.0, abs=0.5)
    assert memory.known[1].t_fix == 1.2


def test_a_bearing_on_the_far_side_of_the_prediction_puts_the_vehicle_near():
    memory = NeighbourMemory(hold=1.0)
    rel = np.array([3.0, 0.0, 0.0])
    memory.observe(1, 0.0, OWN, rel, _cov(rel, 0.2), False)
    out = memory.observe(1, 0.1, OWN, *_single_spot([-1.0, 0.0, 0.0]), False)
    assert out[0] < 0 and np.linalg.norm(out) == pytest.approx(memory.floor)


def test_velocities_stay_within_the_top_speed():
    memory = NeighbourMemory(hold=1.0, v_max=2.0)
    for k in range(6):  # ranges that would mean 10 m/s
        rel = np.array([3.0 + 1.0 * k, 0.0, 0.0])
        memory.observe(0, 0.1 * k, OWN, rel, _cov(rel, 1.0), False)
    assert np.linalg.norm(memory.known[0].x[3:]) <= 2.0 + 1e-9


def test_an_unnamed_escaping_vehicle_is_the_remembered_one_that_fits():
    memory = NeighbourMemory(hold=1.0)
    for key, rel in ((0, np.array([0.0, 5.0, 0.0])), (1, np.array([5.0, 0.0, 0.0]))):
        memory.observe(key, 0.0, OWN, rel, _cov(rel, 0.3), False)
    near_0 = np.array([0.3, 5.2, 0.0])
    near_1 = np.array([5.1, -0.2, 0.0])
    sightings = [(near_1, _cov(near_1, 0.3)), (near_0, _cov(near_0, 0.3))]
    assert memory.associate(0.2, OWN, sightings, exclude=set()) == [1, 0]
    assert memory.associate(0.2, OWN, sightings, exclude={0}) == [1, None]
    away = np.array([-5.0, -5.0, 0.0])
    assert memory.associate(0.2, OWN, [(away, _cov(away, 0.3))], exclude=set()) == [None]
    assert memory.associate(0.2, OWN, [_single_spot([0.05, 1.0, 0.0])], exclude=set()) == [0]


def _escape_without_contact(name: str, seed: int, duration: float) -> dict:
    """Metrics of built-in ``name`` run for ``duration`` s, asserted to escape without contacts."""
    data = yaml.safe_load((BUILTIN_DIR / f"{name}.yaml").read_text())
    data.update(duration=duration)
    m = compute(Simulation(parse(data), seed=seed).run())
    assert m["t_e"] is not None
    assert m["collisions"] == {"mav_mav": 0, "mav_predator": 0, "mav_obstacle": 0}
    return m


@pytest.mark.slow
def test_render_sensing_all_escaping_at_once_keeps_the_swarm_apart():
    """All four MAVs see the predator and escape together, showing the one shared active-mode
    code: the decoder tells them apart, and nobody collides (this seed collided while the
    decoder merged them into one estimate)."""
    m = _escape_without_contact("four-uvdar-all-comm", seed=0, duration=24.0)
    assert m["min_dist_agents"] > 1.0


@pytest.mark.slow
def test_render_sensing_passive_mavs_rejoining_do_not_meet():
    """Table A.2 (one MAV sees the predator by states sharing, no communication), seed 6: the
    halves of the group close again 10-15 s after the escape, each MAV localising the others
    to 0.1 m; a MAV back with its group flocks Normal while one across the line still
    returns. The thesis' Separation (2.10)-(2.13) decelerates by at most 0.7 m/s^2 from 5 m to
    2 m; with the scenario's braking term the closest pair here is 2.2 m apart."""
    m = _escape_without_contact("four-uvdar-onestates-nocomm", seed=6, duration=39.0)
    assert m["min_dist_agents"] > 1.5


@pytest.mark.slow
def test_render_sensing_head_on_pass_is_seen_by_the_back_camera():
    """Table A.1 seed 5: the thesis' two side fisheyes leave a 13 deg wedge ahead and behind
    where neither images a MAV, and MAVs passing head-on inside it met (0.6 m). The scenarios'
    third fisheye facing back sees the MAV behind: the closest pair is 3.5 m apart (2.3 m
    with the thesis' rig in this run)."""
    m = _escape_without_contact("four-uvdar-onestates-comm", seed=5, duration=40.0)
    assert m["min_dist_agents"] > 1.5


def test_history_interpolates_and_answers_a_repeated_query_from_the_last_records():
    """Every renderer of every MAV asks the history for the same frame times: the answer is
    kept until the next record."""
    h = History()
    for k in range(3):
        h.record(0.1 * k, np.array([[k, 0.0, 0.0], [0.0, 2.0 * k, 0.0]]))
    times = np.array([0.05, 0.15])
    first = h.at(times)
    np.testing.assert_allclose(first[:, 0, 0], [0.5, 1.5])
    assert h.at(times.copy()) is first
    h.record(0.3, np.array([[9.0, 0.0, 0.0], [0.0, 9.0, 0.0]]))
    again = h.at(times)
    assert again is not first  # computed again from the records
    np.testing.assert_allclose(again, first)
    np.testing.assert_allclose(h.at(np.array([0.25]))[0, 0], [5.5, 0.0, 0.0])
    assert not first.flags.writeable  # shared by every caller: nobody may change it


def test_render_sensing_differences_its_own_tracks_under_tracking_kalman():
    """``tracking: kalman`` filters the fitted sensor's raw estimates; render sensing hands on
    filtered tracks already (a second filter keyed by its pseudo identities crashed)."""
    data = yaml.safe_load((BUILTIN_DIR / "four-uvdar-one-nocomm.yaml").read_text())
    data.update(tracking="kalman")
    assert Simulation(parse(data), seed=0).sensing.trackers is None
    data.update(sensing="model")
    assert Simulation(parse(data), seed=0).sensing.trackers is not None


def test_each_vehicles_led_clock_starts_its_sequence_at_its_own_bit():
    """LED clocks are not synchronised: a vehicle's sequence starts at a random bit, a random
    part of a bit ahead of the cameras away from the bit edges, the same in every observer's
    scene. In phase, every switch to the active-mode code at a given time would be read after
    the same delay in every seed."""
    from sim.sensing_render import FPS

    data = yaml.safe_load((BUILTIN_DIR / "six-states-one-nocomm.yaml").read_text())
    data.update(sensing="render")
    sensing = Simulation(parse(data), seed=3).sensing
    offsets = {}
    for scene, others in sensing.scenes:
        for j, target in zip(others, scene.targets):
            offsets.setdefault(j, set()).add(target.clock_offset)
        assert len(scene.targets) == len(others) + 1  # and the predator
    assert all(len(v) == 1 for v in offsets.values())  # one clock per vehicle
    bits = np.array([next(iter(v)) for v in offsets.values()]) * FPS
    assert np.all((bits % 1.0 > 0.3) & (bits % 1.0 < 0.7))
    assert len(set(np.floor(bits).astype(int))) > 1  # six vehicles, not all at one bit


def test_the_scenario_picks_the_rig_of_both_uvdar_sensings():
    data = yaml.safe_load((BUILTIN_DIR / "four-uvdar-one-nocomm.yaml").read_text())
    render = Simulation(parse(data), seed=0).sensing
    assert [c.name for c in render.rig] == ["left", "right", "back"]  # the 4-MAV scenarios' rig
    assert all(len(d) == 3 and len(r) == 3 for d, r in zip(render.decoders, render.renderers))
    data.update(uvdar_rig="left-right")  # the thesis' rig
    assert [c.name for c in Simulation(parse(data), seed=0).sensing.rig] == ["left", "right"]
    data.update(sensing="model")
    assert len(Simulation(parse(data), seed=0).sensing.rig) == 2


def test_a_swarm_rendered_in_passes_over_many_cameras_flies_as_camera_by_camera():
    """Every camera of every MAV rendered together (render_many) or one by one: the same
    frames, so the same flight, to the bit (an escape with its code switches included)."""
    spec = yaml.safe_load((BUILTIN_DIR / "four-uvdar-one-nocomm.yaml").read_text())
    spec.update(duration=5.0, sensing="render", seed=4)
    spec["predator"].update(start=[14.0, 8.0, 5.0], start_time=0.0)  # the escape within the run
    logs = []
    for batched in (True, False):
        sim = Simulation(parse(spec))
        sim.sensing.batched = batched
        logs.append(sim.run().log)
    np.testing.assert_array_equal(logs[0].position, logs[1].position)
    assert (logs[0].mode != 0).any()  # the escape ran
