"""The ``uvdar-escape`` command end to end: render-uv, demo, and its errors."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest
import yaml

from sim.cli import main
from synth_data.io import read_frames
from synth_data.scenario import BUILTIN_DIR

TRUTH_HEADER = ["frame", "t", "camera", "target", "led", "x", "y", "z", "u", "v", "on", "visible"]


@pytest.fixture
def short_scenario(tmp_path):
    data = yaml.safe_load((BUILTIN_DIR / "hover-3.yaml").read_text())
    data["duration"] = 0.5
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.slow
def test_render_uv_writes_lossless_frames_and_truth(tmp_path, short_scenario):
    out = tmp_path / "out"
    assert main(["render-uv", "--scenario", str(short_scenario), "--out", str(out), "--seed", "3",
                 "--quiet"]) == 0
    frames = {cam: list(read_frames(out / f"{cam}.mkv")) for cam in ("left", "right")}
    assert all(len(f) == 30 and f[0].shape == (480, 752) for f in frames.values())
    with (out / "truth.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][: len(TRUTH_HEADER)] == TRUTH_HEADER
    assert len(rows) - 1 == 30 * 2 * 24  # every LED of every frame of both cameras
    # same seed, same frames bit for bit (FFV1 is lossless)
    out2 = tmp_path / "out2"
    main(["render-uv", "--scenario", str(short_scenario), "--out", str(out2), "--seed", "3",
          "--quiet", "--format", "png"])
    again = list(read_frames(out2 / "left"))
    assert all(np.array_equal(a, b) for a, b in zip(frames["left"], again))
    assert not list(out.glob("*partial*"))


@pytest.mark.slow
def test_demo_runs(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "sim.cli", "demo", "--out", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (out / "report.md").is_file() and (out / "metrics.json").is_file()
    assert (out / "predator_distance.png").is_file() and "report:" in proc.stdout


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["render-uv", "--scenario", "nope", "--out", "X"], "neither a built-in scenario"),
        (["render-uv", "--out", "X"], "required: --scenario"),
        (["render-uv", "--scenario", "hover-3", "--out", "X", "--seed", "abc"], "invalid int"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, args, match):
    args = [str(tmp_path / a) if a == "X" else a for a in args]
    proc = subprocess.run([sys.executable, "-m", "sim.cli", *args], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0] and "Traceback" not in proc.stderr


def test_bad_scenario_file_names_it(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nduration: 1\nobserver: {static: {position: [0, 0, 1]}}\n"
                   "targets: [{target: 0, trajectory: {static: {position: [0, 3, 1]}}, wings: 2}]\n")
    assert main(["render-uv", "--scenario", str(bad), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "unknown key 'targets.0.wings'" in err
    assert not (tmp_path / "o" / "truth.csv").exists()
