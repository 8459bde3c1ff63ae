"""Predator detection by the CNN in the closed loop: rendered RGB frames, the bundled
detector, bounding-sphere localisation, the escape it triggers."""

from __future__ import annotations

import numpy as np
import pytest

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


def test_a_cameras_frame_is_the_sensor_over_the_whole_frame_computed_on_the_drones_window():
    """CameraView: the optics run on the drone's window alone, pasted into the background
    through the same optics, give the optics over the whole composited frame; in the middle
    of the frame and cut by its border."""
    cnn = CnnPredatorSensing(seed=4)
    view = cnn.view(0, 0)
    R = np.eye(3)
    for centre in ([0.3, -0.2, 9.0], [-3.3, 1.0, 6.0], [0.0, 0.0, 2.5]):  # middle, at the left edge, large
        img = view.raw.copy()
        label = cnn.renderer.draw_drone(img, cnn.drone, R, np.array(centre), np.random.default_rng(1))
        assert label is not None
        whole = view.settings.optics(img)
        windowed = view.optics_with(img, label.box)
        np.testing.assert_array_equal(windowed, whole)
        assert (whole != view.clean).any()  # the drone shows
    assert label.box[2] - label.box[0] > 100
    # The noise: the camera's own level, zero mean, a new window in every frame.
    rng = np.random.default_rng(0)
    a, b = (view.add_noise(view.clean, rng).astype(float) - view.clean for _ in range(2))
    inside = (view.clean > 10) & (view.clean < 245)  # away from saturation
    sigma = np.std(view.noise.astype(float))
    assert abs(a[inside].mean()) < 0.05 * sigma + 0.05
    assert np.std(a[inside]) == pytest.approx(sigma, rel=0.1) and not np.array_equal(a, b)


def test_each_camera_keeps_its_scene_and_the_per_frame_scene_is_one_setting_away():
    cnn = CnnPredatorSensing(seed=4)
    rel, R = np.array([0.5, 0.2, 12.0]), np.eye(3)
    one, two = cnn._frame(rel, R, 0, 1), cnn._frame(rel, R, 0, 1)
    diff = np.abs(one.astype(int) - two).mean()
    assert diff < 8.0  # the same background and drone: only the sensor noise differs
    other = cnn._frame(rel, R, 1, 1)  # another MAV's camera: another background
    assert np.abs(one.astype(int) - other).mean() > 2 * diff
    cnn.windowed = False
    a, b = cnn._frame(rel, R, 0, 1), cnn._frame(rel, R, 0, 1)
    assert a.shape == one.shape and np.abs(a.astype(int) - b).mean() > 2 * diff  # a new scene each frame
