"""The top-down run video: one frame per control step, MAVs drawn where the log has them."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sim.cli import main
from sim.engine import Simulation
from sim.video import _MODE_BGR, _View, write_video
from tests.sim.test_engine import shortened


def test_video_has_a_frame_per_step_and_draws_the_mavs(tmp_path):
    result = Simulation(shortened("six-states-all-comm", 3.0)).run()
    path = write_video(result, tmp_path / "run.mp4", size=256)
    cap = cv2.VideoCapture(str(path))
    frames = []
    ok, frame = cap.read()
    while ok:
        frames.append(frame)
        ok, frame = cap.read()
    assert len(frames) == len(result.log.t)
    assert frames[0].shape == (256, 256, 3)
    # Every MAV of the last frame sits on a pixel of its mode's colour (lossy codec: near it).
    log = result.log
    view = _View(np.concatenate([log.position.reshape(-1, 3), log.predator])[:, :2], 256)
    last = frames[-1].astype(int)
    for (u, v), mode in zip(view.px(log.position[-1]), log.mode[-1]):
        assert np.abs(last[v, u] - np.array(_MODE_BGR[int(mode)])).max() < 60
    assert not (tmp_path / "run.mp4.partial.mp4").exists()


def test_sim_run_video_flag_and_bad_speed(tmp_path, capsys):
    out = tmp_path / "o"
    assert (
        main(
            [
                "sim",
                "run",
                "boids-states-centre",
                "--out",
                str(out),
                "--no-plots",
                "--quiet",
                "--video",
                "--video-speed",
                "20",
            ]
        )
        == 0
    )
    assert (out / "run.mp4").stat().st_size > 0
    bad = ["sim", "run", "boids-states-centre", "--out", str(tmp_path / "p"), "--video-speed", "0"]
    assert main(bad) == 2
    assert "--video-speed must be positive" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()
    with pytest.raises(ValueError, match="speed"):
        write_video(Simulation(shortened("six-states-all-comm", 0.5)).run(), tmp_path / "x.mp4", speed=0)
