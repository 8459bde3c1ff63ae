"""Render sensing's memory of neighbours, and the closed loop where every MAV escapes at once."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from sim.engine import Simulation
from sim.metrics import compute
from sim.scenario import BUILTIN_DIR, parse
from sim.sensing_render import MAX_RANGE_STD, NeighbourMemory

OWN = np.zeros(3)


def test_a_single_spot_takes_the_remembered_range():
    memory = NeighbourMemory(hold=1.0)
    for k in range(5):  # a neighbour 4 m ahead, ranged, moving +y at 1 m/s
        rel = memory.observe(2, 0.1 * k, OWN, np.array([4.0, 0.1 * k, 0.0]), 0.3, False)
        np.testing.assert_allclose(rel, [4.0, 0.1 * k, 0.0], atol=0.05)
    # Then one spot only: the decoder's default 8 m along the right bearing, 6 m spread.
    rel = memory.observe(2, 0.5, OWN, 8.0 * np.array([4.0, 0.5, 0.0]) / np.hypot(4.0, 0.5), 6.0, False)
    assert np.linalg.norm(rel) == pytest.approx(np.hypot(4.0, 0.5), abs=0.2)
    assert memory.known[2].t_fix == pytest.approx(0.4)  # a bearing does not renew the range


def test_a_bearing_without_memory_has_no_position():
    memory = NeighbourMemory(hold=1.0)
    assert memory.observe(1, 0.0, OWN, np.array([8.0, 0.0, 0.0]), MAX_RANGE_STD + 1.0, False) is None
    assert 1 not in memory.known


def test_lost_neighbours_are_predicted_for_hold_seconds_then_forgotten():
    memory = NeighbourMemory(hold=1.0)
    memory.observe(0, 0.0, OWN, np.array([3.0, 0.0, 0.0]), 0.2, False)
    memory.observe(0, 0.1, OWN, np.array([3.0, 0.1, 0.0]), 0.2, False)
    memory.forget(0.8)
    ahead = memory.predicted(0, 0.8, OWN)
    assert ahead[1] > 0.1  # moved on along +y with the smoothed velocity
    memory.forget(1.2)
    assert memory.known == {}


def test_an_unnamed_escaping_vehicle_is_the_remembered_one_on_its_bearing():
    memory = NeighbourMemory(hold=1.0, gate=0.3)
    memory.observe(0, 0.0, OWN, np.array([0.0, 5.0, 0.0]), 0.3, False)
    memory.observe(1, 0.0, OWN, np.array([5.0, 0.0, 0.0]), 0.3, False)
    assert memory.nearest(0.2, OWN, np.array([0.3, 6.0, 0.0]), exclude=set()) == 0
    assert memory.nearest(0.2, OWN, np.array([0.3, 6.0, 0.0]), exclude={0}) is None
    assert memory.nearest(0.2, OWN, np.array([-5.0, -5.0, 0.0]), exclude=set()) is None


@pytest.mark.slow
def test_render_sensing_all_escaping_at_once_keeps_the_swarm_apart():
    """All four MAVs see the predator and escape together, showing the one shared active-mode
    code: the decoder tells them apart, and nobody collides (this seed collided while the
    decoder merged them into one estimate)."""
    data = yaml.safe_load((BUILTIN_DIR / "four-uvdar-all-comm.yaml").read_text())
    data.update(duration=24.0)
    m = compute(Simulation(parse(data), seed=0).run())
    assert m["t_e"] is not None
    assert m["collisions"] == {"mav_mav": 0, "mav_predator": 0, "mav_obstacle": 0}
    assert m["min_dist_agents"] > 1.0
