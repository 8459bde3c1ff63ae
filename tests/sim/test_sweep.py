"""Sweeps on a real local Dask cluster: every combination runs once, results gather, resume."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import yaml

from sim.cli import main
from sim.scenario import BUILTIN_DIR
from sim.sweep import load_sweep, run_sweep


@pytest.fixture
def sweep_file(tmp_path):
    data = yaml.safe_load((BUILTIN_DIR / "six-states-all-comm.yaml").read_text())
    data["duration"] = 4.0
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(data))
    spec = {"scenarios": ["short.yaml"], "seeds": {"start": 0, "count": 2},
            "grid": {"comm.loss": [0.0, 0.5], "params_override.escape.k_e": [7.0]}}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


@pytest.mark.slow
def test_sweep_on_a_local_dask_cluster_resumes(sweep_file, tmp_path):
    tasks = load_sweep(sweep_file)
    assert len(tasks) == 4 and len({t.key for t in tasks}) == 4
    out = tmp_path / "out"
    results = run_sweep(tasks, out, workers=2, progress=False)
    assert len(results) == 4 and set(results["grid.comm.loss"]) == {0.0, 0.5}
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 2 and (summary["runs"] == 2).all()
    # Resume: drop one finished run; only it runs again, the others are kept as they were.
    runs = sorted((out / "runs").glob("*.json"))
    kept = runs[1].read_text()
    runs[0].unlink()
    again = run_sweep(tasks, out, workers=1, progress=False)
    assert len(again) == 4 and runs[0].exists() and runs[1].read_text() == kept
    assert json.loads(runs[0].read_text())["scenario"] == "six-states-all-comm"


def test_bad_sweep_files(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenarios: [nope]\n")
    assert main(["sim", "sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "scenario 'nope' is neither built in nor a file" in capsys.readouterr().err
    bad.write_text("scenarios: [six-states-all-comm]\nseedz: [1]\n")
    assert main(["sim", "sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "unknown key 'seedz'" in capsys.readouterr().err


def test_mapping_grid_values_are_stored_as_json_text(tmp_path):
    """A grid over a mapping (``params_override.braking: {}``) gathers into Parquet and groups."""
    import pandas as pd

    from sim.sweep import _grid_as_text, summarise

    rows = pd.DataFrame([{"scenario": "s", "seed": k, "grid.params_override.braking": {} if k else None,
                          "escaped": True, "t_r": 0.1 * k} for k in range(3)])
    out = _grid_as_text(rows)
    column = out["grid.params_override.braking"]
    assert column.isna()[0] and list(column[1:]) == ["{}", "{}"]
    out.to_parquet(tmp_path / "r.parquet", index=False)
    assert sorted(summarise(out)["runs"]) == [1, 2]
