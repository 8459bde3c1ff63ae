"""Reading an escape without communication: detection delay against false escapes.

Closed-loop runs, per sensing and per test, over a sweep of the test's threshold:

- false escapes: the fraction of MAV flights in which the MAV left Normal mode without a
  predator, on the route scenarios (90 degree turns at 2 m/s for 60 s:
  ``six-states-route-nocomm`` for states sharing, ``four-uvdar-route-nocomm`` for the UVDAR
  sensor model and render sensing) and hovering (the escape table's swarm without its
  predator for 60 s);
- detection delay: on the escape tables without communication (5.4 ``six-states-one-nocomm``
  for states sharing; 5.8 ``four-uvdar-one-nocomm`` for UVDAR, with the active-mode LED code
  switched off so that the test alone reads the escape), t_r and the share of runs in which
  every MAV read the escape (t_r defined).

The tests: the thesis' velocity variance (4.8) over delta_TH, the change test
(``controller.params.ChangeParams``) on the recent mean of the relative acceleration
("change") and, under states sharing, on the residual of the neighbours' predicted Boids
forces ("predicted", ``ChangeParams.predict``: what the states-sharing scenarios ship), each
over its threshold around its setting; (4.8) with the hover gate delta_min_speed 0.2 m/s
(controller.params.EscapeParams: the thesis' test exactly false-alarms near hover). The
states-sharing rows all receive states within the scenarios' ``states_range``. Seeds from 200
on: not those of the study.

Run: ``python benchmarks/bench_escape.py [--quick] [--only SENSING] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml
from _common import RESULTS, save_figure, write_result

from sim.engine import Simulation
from sim.metrics import compute
from sim.scenario import BUILTIN_DIR, parse

STATES_PREDICTED = {"predict": {}, "drift": 0.2}  # the shipped states-sharing scenarios' test
UVDAR_CHANGE = {"drift": 0.7, "threshold": 0.5, "memory": 0.5, "smoothing": 1.0}  # four-uvdar-route-nocomm
SENSINGS = {  # sensing -> (route scenario, escape table, sensing override)
    "states": ("six-states-route-nocomm", "six-states-one-nocomm", None),
    "model": ("four-uvdar-route-nocomm", "four-uvdar-one-nocomm", "model"),
    "render": ("four-uvdar-route-nocomm", "four-uvdar-one-nocomm", "render"),
}


def tests_for(sensing: str) -> list[tuple[str, float, dict]]:
    """(test, threshold, escape override) of the sweep; the LED code is off in every one."""
    out = [("(4.8)", th, {"passive_trigger": "velocity", "delta_th": th, "delta_min_speed": 0.2,
                          "change": None}) for th in (0.75, 0.5, 0.3, 0.2, 0.1)]
    if sensing == "states":
        out += [("change", th, {"passive_trigger": "change", "change": {"threshold": th}})
                for th in (0.005, 0.01, 0.02, 0.05, 0.1)]
        out += [("predicted", th, {"passive_trigger": "change",
                                   "change": {**STATES_PREDICTED, "threshold": th}})
                for th in (0.005, 0.01, 0.02, 0.05)]
    else:
        out += [("change", th, {"passive_trigger": "change", "change": {**UVDAR_CHANGE, "threshold": th}})
                for th in (0.1, 0.2, 0.3, 0.5, 1.0)]
    return out


def one_run(job: tuple) -> dict:
    scenario, escape, sensing, seed, hover = job
    data = yaml.safe_load((BUILTIN_DIR / f"{scenario}.yaml").read_text())
    over = data.setdefault("params_override", {})
    over["escape"] = {**(over.get("escape") or {}), **escape}  # the rest as shipped (escape.lateral)
    if sensing is not None:
        data["sensing"] = sensing
    if hover:  # the table's swarm without its predator
        data.pop("predator")
        data["duration"] = 60.0
    m = compute(Simulation(parse(data), seed=seed).run())
    return {"t_r": m["t_r"], "false_escapes": m["false_escapes"], "count": data["swarm"]["count"],
            "mav_predator": m["collisions"]["mav_predator"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds")
    ap.add_argument("--out", type=Path, default=RESULTS / "bench_escape.json")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", choices=list(SENSINGS),
                    help="one sensing's rows, merged into the existing --out file's others")
    args = ap.parse_args(argv)
    seeds = {"states": 5 if args.quick else 10, "model": 3 if args.quick else 6,
             "render": 1 if args.quick else 2}
    start = time.perf_counter()
    rows = []
    kept: list[dict] = []
    if args.only is not None:
        kept = [r for r in json.loads(args.out.read_text())["rows"] if r["sensing"] != args.only]
    with ProcessPoolExecutor(args.workers) as pool:
        for sensing, (route, table, override) in SENSINGS.items():
            if args.only is not None and sensing != args.only:
                continue
            sweep = tests_for(sensing)
            if sensing == "render":  # the shipped settings only: render runs take minutes
                sweep = [s for s in sweep if (s[0], s[1]) in {("(4.8)", 0.75), ("change", 0.5)}]
            for test, th, escape in sweep:
                s = range(200, 200 + seeds[sensing])
                neg = list(pool.map(one_run, [(route, escape, override, k, False) for k in s]))
                still = list(pool.map(one_run, [(table, escape, override, k, True) for k in s]))
                pos = list(pool.map(one_run, [(table, escape, override, k, False) for k in s]))
                t_r = [r["t_r"] for r in pos if r["t_r"] is not None]
                row = {
                    "sensing": sensing, "test": test, "threshold": th, "seeds": len(s),
                    "false_escape_rate": sum(r["false_escapes"] for r in neg) / sum(r["count"] for r in neg),
                    "false_escape_rate_hover": sum(r["false_escapes"] for r in still)
                    / sum(r["count"] for r in still),
                    "t_r_median": float(np.median(t_r)) if t_r else None,
                    "t_r_max": float(np.max(t_r)) if t_r else None,
                    "read": len(t_r) / len(pos),
                    "mav_predator": sum(r["mav_predator"] for r in pos),
                }
                rows.append(row)
                print(row, flush=True)
    rows = sorted(kept + rows, key=lambda r: list(SENSINGS).index(r["sensing"])) if kept else rows
    plot = args.out.with_suffix(".png")
    _plot(rows, plot)
    write_result(args.out, {"rows": rows, "seeds_from": 200, "seeds": seeds, "quick": args.quick,
                            "plot": plot.name, "wall_s": time.perf_counter() - start})
    return 0


def _plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharey=True)
    for ax, sensing in zip(axes, SENSINGS):
        for test, marker in (("(4.8)", "o"), ("change", "s"), ("predicted", "^")):
            sel = [r for r in rows if r["sensing"] == sensing and r["test"] == test]
            if not sel:
                continue
            x = [100 * max(r["false_escape_rate"], r["false_escape_rate_hover"]) for r in sel]
            y = [r["t_r_median"] if r["t_r_median"] is not None else 12.0 for r in sel]
            ax.plot(x, y, marker=marker, label=test)
            for r, xi, yi in zip(sel, x, y):
                ax.annotate(f"{r['threshold']:g}", (xi, yi), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        ax.axhspan(-15, 0, color="0.92", zorder=0)
        ax.set_title(sensing)
        ax.set_xlabel("MAVs with a false escape, route or hover [%]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("median t_r [s] (12: not read; < 0: read before the predator)")
    axes[0].legend()
    save_figure(fig, path)


if __name__ == "__main__":
    raise SystemExit(main())
