"""Large swarms: the thesis' parameters against the tuned presets, from 3 to 1,000 MAVs.

Closed-loop runs on a local Dask cluster (``sim.sweep``) of ``matlab-50`` (the thesis'
Table B.1 and metric neighbourhood) beside ``matlab-50-tuned``, and of ``swarm-100-states``,
``swarm-100-uvdar`` (the UVDAR sensor model) and ``swarm-1000-states`` (the tuned presets
``swarm-states`` and ``swarm-uvdar``: the topological neighbourhood, the braking term and the
lateral escape, found by ``sim tune``; ``swarm-100-uvdar`` flies ``swarm-uvdar-level``, which
adds level flight): contacts (MAV-MAV pairs, MAVs caught), the escape
rate, the closest pair and the closest approach to the predator, the order parameter and
group splits, t_r. Then the swarm-size grid of the study (``four-uvdar-all-nocomm`` with
3-100 MAVs on the UVDAR sensor model) flown with ``swarm-uvdar``; the study's own rows are the
thesis' controller. Seeds from 2000 on: none of them is the tuner's (1000-1001), the
study's (0-19) or another benchmark's. The tuners' progress (``sim tune``, committed under
``benchmarks/results/tune-*.csv``) is plotted beside.

Run: ``python benchmarks/bench_swarm.py [--quick] [--seeds 20] [--out FILE]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _common import RESULTS, save_figure, write_result

from sim.sweep import Task, run_sweep

SEEDS_FROM = 2000
SCENARIOS = ["matlab-50", "matlab-50-tuned", "swarm-100-states", "swarm-100-uvdar", "swarm-1000-states"]
SIZES = [3, 6, 12, 25, 50, 100]
SIZE_OVERRIDES = (("params", "swarm-uvdar"), ("sensing", "model"))
TUNES = {"matlab-50-tuned": "tune-matlab-50.csv", "swarm-states": "tune-swarm-states.csv",
         "swarm-uvdar": "tune-swarm-uvdar.csv", "swarm-uvdar-level": "tune-swarm-uvdar-level.csv"}


def _contacts(g: pd.DataFrame) -> pd.Series:
    return g["collisions.mav_mav"] + g["collisions.mav_predator"] + g["collisions.mav_obstacle"]


def scenario_row(name: str, g: pd.DataFrame) -> dict:
    t_r = pd.to_numeric(g["t_r"], errors="coerce").dropna()
    return {
        "scenario": name, "runs": len(g),
        "runs_with_contact": int((_contacts(g) > 0).sum()),
        "mav_mav": int(g["collisions.mav_mav"].sum()),
        "mav_predator": int(g["collisions.mav_predator"].sum()),
        "escape_rate": float(g["escaped"].mean()),
        "closest_pair_min": float(g["min_dist_agents"].min()),
        "closest_pair_mean": float(g["min_dist_agents"].mean()),
        "predator_min": float(g["min_dist_predator"].min()),
        "predator_mean": float(g["min_dist_predator"].mean()),
        "order_mean": float(g["order_mean"].mean()), "splits": int((g["groups_max"] > 1).sum()),
        "t_r_mean": float(t_r.mean()) if len(t_r) else None, "t_r_defined": len(t_r),
        "real_time_factor": float(g["real_time_factor"].median()),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 seeds (1 of 1,000 MAVs), sizes up to 25")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--big-seeds", type=int, default=5, help="seeds of swarm-1000-states")
    ap.add_argument("--size-seeds", type=int, default=10, help="seeds per size of the swarm-size grid")
    ap.add_argument("--out", type=Path, default=RESULTS / "bench_swarm.json")
    ap.add_argument("--work", type=Path, default=Path("bench-swarm-runs"), help="run cache (resumes)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.big_seeds, args.size_seeds = 3, 1, 3
    start = time.perf_counter()
    tasks = []
    for name in SCENARIOS:
        n = args.big_seeds if name == "swarm-1000-states" else args.seeds
        tasks += [Task(name, s, ()) for s in range(SEEDS_FROM, SEEDS_FROM + n)]
    res = run_sweep(tasks, args.work / "scenarios", workers=args.workers)
    rows = [scenario_row(name, res[res["scenario"] == name]) for name in SCENARIOS]
    for r in rows:
        print(r, flush=True)
    sizes = SIZES[:4] if args.quick else SIZES
    size_tasks = [Task("four-uvdar-all-nocomm", s, SIZE_OVERRIDES + (("swarm.count", c),))
                  for c in sizes for s in range(SEEDS_FROM, SEEDS_FROM + args.size_seeds)]
    res_s = run_sweep(size_tasks, args.work / "sizes", workers=args.workers)
    size_rows = []
    for c in sizes:
        g = res_s[res_s["grid.swarm.count"] == c]
        row = scenario_row(f"{c} MAVs", g)
        row.pop("scenario")
        size_rows.append({"mavs": c, **row})
    tunes = {}
    for preset, file in TUNES.items():
        path = RESULTS / file
        if path.is_file():
            tunes[preset] = pd.read_csv(path)[["generation", "best", "median", "best_so_far"]].to_dict("list")
    plot = args.out.with_suffix(".png")
    _plot(rows, size_rows, tunes, plot)
    write_result(args.out, {"scenarios": rows, "sizes": size_rows, "size_overrides": dict(SIZE_OVERRIDES),
                            "tunes": tunes, "seeds_from": SEEDS_FROM, "seeds": args.seeds,
                            "big_seeds": args.big_seeds, "size_seeds": args.size_seeds, "plot": plot.name,
                            "quick": args.quick, "wall_s": time.perf_counter() - start})
    return 0


def _plot(rows: list[dict], size_rows: list[dict], tunes: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    ax = axes[0]
    y = np.arange(len(rows))
    ax.barh(y, [r["closest_pair_mean"] for r in rows], color="tab:blue", label="mean of the run minima")
    ax.plot([r["closest_pair_min"] for r in rows], y, "k|", ms=10, label="closest run")
    ax.axvline(1.0, color="tab:red", ls="--", lw=0.8)
    ax.set_yticks(y, [f"{r['scenario']} ({r['runs_with_contact']}/{r['runs']} with contact)" for r in rows],
                  fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("closest MAV pair [m] (red: 1 m)")
    ax.legend(fontsize=7)
    ax = axes[1]
    m = [r["mavs"] for r in size_rows]
    ax.plot(m, [r["closest_pair_mean"] for r in size_rows], "o-", label="swarm-uvdar: mean")
    ax.plot(m, [r["closest_pair_min"] for r in size_rows], "s--", label="swarm-uvdar: closest run")
    ax.set_xscale("log")
    ax.axhline(0.7, color="tab:red", lw=0.8)
    ax.set_xlabel("MAVs (four-uvdar-all-nocomm, UVDAR model)")
    ax.set_ylabel("closest pair [m] (red: contact)")
    ax.legend(fontsize=7)
    ax = axes[2]
    for preset, t in tunes.items():
        ax.plot(t["generation"], t["best_so_far"], "-o", ms=3, label=f"{preset}: best so far")
        ax.plot(t["generation"], t["median"], ":", lw=1, color=ax.lines[-1].get_color())
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("generation (sim tune, CMA-ES)")
    ax.set_ylabel("cost (dotted: the generation's median)")
    ax.legend(fontsize=7)
    for a in axes:
        a.grid(alpha=0.3)
    save_figure(fig, path)


if __name__ == "__main__":
    raise SystemExit(main())
