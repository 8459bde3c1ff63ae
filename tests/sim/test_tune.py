"""sim tune: CMA-ES over controller parameters on a real local Dask cluster, resumable."""

from __future__ import annotations

import pandas as pd
import pytest
import yaml

from sim.cli import main
from sim.scenario import BUILTIN_DIR
from sim.tune import load_tune, run_cost, run_tune


def _files(tmp_path, generations):
    scenario = yaml.safe_load((BUILTIN_DIR / "six-states-all-nocomm.yaml").read_text())
    scenario.update(name="tiny", duration=6.0, escape_after=1.0)
    scenario["predator"]["start"] = [20.0, 2.0, 5.0]
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(scenario))
    spec = {"scenarios": ["tiny.yaml"], "seeds": [0], "generations": generations, "population": 3,
            "parameters": {"params_override.normal.separation.k_2s": [0.5, 4.0, 1.45],
                           "params_override.neighbourhood.k": [2, 5]},
            "integers": ["params_override.neighbourhood.k"], "sigma": 0.3, "seed": 1}
    path = tmp_path / "tune.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


@pytest.mark.slow
def test_a_tune_resumes_into_the_candidates_an_uninterrupted_one_flies(tmp_path):
    path = _files(tmp_path, 2)
    straight = run_tune(load_tune(path), tmp_path / "straight", workers=2, progress=False)
    short = _files(tmp_path, 1)  # the same tune stopped after one generation, then given two
    assert len(run_tune(load_tune(short), tmp_path / "resumed", workers=2, progress=False)) == 1
    resumed = run_tune(load_tune(_files(tmp_path, 2)), tmp_path / "resumed", workers=2, progress=False)
    pd.testing.assert_frame_equal(straight, resumed)
    cand = pd.read_csv(tmp_path / "resumed" / "candidates.csv")
    assert len(cand) == 6 and set(cand["params_override.neighbourhood.k"]) <= {2, 3, 4, 5}
    assert cand["params_override.normal.separation.k_2s"].between(0.5, 4.0).all()
    assert len(list((tmp_path / "resumed" / "runs").glob("*.json"))) == len(cand)  # each flown once
    best = yaml.safe_load((tmp_path / "resumed" / "best.yaml").read_text())
    assert best["params_override"]["normal"]["separation"]["k_2s"] == pytest.approx(
        cand.loc[cand["cost"].idxmin(), "params_override.normal.separation.k_2s"], abs=1e-4)
    assert (tmp_path / "resumed" / "progress.png").stat().st_size > 0
    # The command line, on the finished tune: nothing left to fly, the summary printed.
    assert main(["sim", "tune", str(path), "--out", str(tmp_path / "straight"), "--quiet"]) == 0


def test_cost_orders_contacts_before_the_closest_pair_before_order():
    base = {"collisions.mav_mav": 0, "collisions.mav_predator": 0, "collisions.mav_obstacle": 0,
            "min_dist_agents": 2.0, "order_mean": 0.9, "escaped": True, "t_r": 1.0}
    contact = dict(base, **{"collisions.mav_mav": 2, "min_dist_agents": 0.6})
    close = dict(base, min_dist_agents=1.0)
    disordered = dict(base, order_mean=0.1)
    costs = [run_cost(r, 1.5) for r in (base, disordered, close, contact)]
    assert costs == sorted(costs) and len(set(costs)) == 4
    assert run_cost(dict(base, t_r=None), 1.5) > run_cost(base, 1.5)  # not every MAV escaped


def test_bad_tune_files_name_what_is_wrong(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"scenarios": ["six-states-all-nocomm"],
                                    "parameters": {"params_override.alignment_k_a": [0.5, 0.1]}}))
    with pytest.raises(ValueError, match="bad.yaml.*low 0.5 must be below high 0.1"):
        load_tune(path)
    path.write_text(yaml.safe_dump({"scenarios": ["nowhere.yaml"], "parameters": {"x": [0, 1]}}))
    assert main(["sim", "tune", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "nowhere.yaml" in capsys.readouterr().err
