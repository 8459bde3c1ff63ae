"""Predator detection by the CNN in the closed loop: rendered RGB frames, the bundled
detector, bounding-sphere localisation, the escape it triggers."""

from __future__ import annotations

import numpy as np

from controller.swarm import ACTIVE
from sim.engine import Simulation
from sim.scenario import parse
from sim.sensing_cnn import CnnPredatorSensing
from synth_data.scene import Obstacles


def test_cnn_sensor_localises_the_predator_around_the_mav():
    cnn = CnnPredatorSensing(seed=4)
    own = np.zeros((1, 3)) + [0.0, 0.0, 5.0]
    errors = []
    for bearing in np.deg2rad([0, 75, 150, 210, 290, 340]):  # all around: every camera
        rel = 10.0 * np.array([np.cos(bearing), np.sin(bearing), 0.05])
        got = cnn.perceive(own, np.array([True]), own[0] + rel, np.array([-2.0, 0.0, 0.0]), Obstacles())
        if got.mask[0, 0]:
            errors.append(np.linalg.norm(got.values[0, 0] - rel) / 10.0)
    # bench_detector at 10-15 m: recall about 0.8, median range error about 8 %; six samples.
    assert len(errors) >= 4
    assert np.median(errors) < 0.2
    assert cnn.timing["frames"] >= 6
    # A predator behind a wall is not rendered, not detected.
    wall = Obstacles(boxes=np.array([[4.0, -5.0, 0.0, 5.0, 5.0, 20.0]]))
    got = cnn.perceive(own, np.array([True]), own[0] + [10.0, 0.0, 0.0], np.zeros(3), wall)
    assert not got.mask.any()


def test_closed_loop_escape_triggered_by_the_cnn():
    sc = parse(
        {
            "name": "cnn-short",
            "duration": 4.0,
            "params": "gazebo-6-states",
            "sensing": "states",
            "escape_after": 0.5,
            "swarm": {"count": 3, "formation": "grid", "spacing": 5.0, "centre": [0.0, 0.0, 5.0]},
            "predator": {
                "start": [14.0, 1.0, 5.0],
                "start_time": 0.0,
                "behaviour": {"centre": {"speed": 3.0}},
                "seen_by": "one",
                "sensing": "cnn",
            },
        }
    )
    sim = Simulation(sc)
    result = sim.run()
    assert sim.cnn is not None and sim.cnn.timing["detections"] > 0.5 * sim.cnn.timing["frames"]
    assert (result.log.mode[:, 0] == ACTIVE).any()  # the one that sees it escapes
    assert np.isfinite(result.log.position).all()
