"""The escape direction: (4.1) straight away from the predator against the lateral escape.

Closed-loop runs of every escape table of chapter 5 and A.1-A.2 (states sharing for the
six-MAV tables, the UVDAR sensor model for the four-MAV ones; ``--render`` adds render
sensing for the four-MAV tables), the obstacle worlds, and the all-see tables with a faster
predator (4.5 and 6 m/s against the MAVs' 2 m/s), each with the escape direction of (4.1)
(``escape.lateral: null``) and with the lateral escape of ``controller.params.LateralParams``
(as the scenario ships it: ``escape.lateral: {commit_margin: 1.0}`` in 5.7, ``{}`` elsewhere),
and where the scenario ships the guard (``EscapeParams.guard``, with ``min_gain``) the lateral
escape with the thesis' trigger (4.4.1) and gain (4.2) as well;
where it ships the fountain (``controller.params.FountainParams``), the rows (4.1) and lateral
without it, and the fountain as shipped against the thesis' escape ((4.1), (4.4.1), (4.2), no
fountain); where an obstacle world ships the braking term with the obstacle force yielding to it
(``controller.params.BrakingParams.obstacle_yield``), the shipped escape with the braking term alone
(``braking: {obstacle_yield: false}``) as well; everything else as shipped. Per row: the closest
approach to the predator (the minimum over the runs and the mean of the per-run minima), t_r,
MAV-MAV and MAV-predator contacts, and group splits (runs whose swarm fell into more than one
group of r_B-connected MAVs; ``sim.metrics``). Seeds from 300 on: none of them is the study's
(0-19), bench_escape's (200 on) or the scenarios' default.

Run: ``python benchmarks/bench_evasion.py [--quick] [--seeds 20] [--render [--render-seeds N]] [--out FILE]``
(``--no-render`` keeps the render rows of an existing ``--out``: the runs that take most of its time;
``--rerun-render A,B`` runs those of scenarios A and B again. ``--rows A,B:V`` runs only the rows of
scenario A, in every sensing, and the variant V of B, with the seeds of ``--out``, and keeps its others.)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml
from _common import RESULTS, save_figure, write_result

from sim.engine import Simulation
from sim.metrics import compute
from sim.scenario import BUILTIN_DIR, load_sim_scenario, parse

SEEDS_FROM = 300
TABLES = [  # (table, scenario)
    ("5.1", "six-states-all-comm"), ("5.2", "six-states-all-nocomm"), ("5.3", "six-states-one-comm"),
    ("5.4", "six-states-one-nocomm"), ("5.5", "four-uvdar-all-comm"), ("5.6", "four-uvdar-all-nocomm"),
    ("5.7", "four-uvdar-one-comm"), ("5.8", "four-uvdar-one-nocomm"), ("A.1", "four-uvdar-onestates-comm"),
    ("A.2", "four-uvdar-onestates-nocomm"),
]
WORLDS = ["obstacles-states-house", "obstacles-states-forest", "obstacles-uvdar-house",
          "obstacles-uvdar-forest"]
FAST = [("5.2", "six-states-all-nocomm"), ("5.6", "four-uvdar-all-nocomm")]
# escape settings over the shipped ones
VARIANTS = {"(4.1)": {"lateral": None, "fountain": None}, "lateral": {"lateral": {}, "fountain": None}}
# Where the scenario ships the guard (EscapeParams.guard, with the gain floor min_gain), the lateral
# escape with the thesis' trigger (4.4.1) and gain (4.2) too.
GUARDLESS = {"lateral, (4.4.1), (4.2)": {"lateral": {}, "guard": None, "min_gain": None}}
# Where it ships the fountain (FountainParams, with the guard), the fountain as shipped, with the
# startle read against the agent's velocity at the read instead of its low-passed one
# (FountainParams.against), and the thesis' escape.
FOUNTAIN = {"fountain": {}, "fountain (against the velocity at the read)": {"fountain": {"against": "flock"}},
            "(4.1), (4.4.1)": {"lateral": None, "fountain": None, "guard": None, "min_gain": None}}


# Where an obstacle world ships the braking term with the obstacle force yielding to it
# (BrakingParams.obstacle_yield), the shipped escape with the braking term alone too.
UNYIELDING = "lateral, braking alone"


def variants(scenario: str) -> dict[str, dict]:
    """The rows' settings over ``scenario``'s ``params_override`` (by section); its lateral rows
    fly the lateral escape as the scenario ships it (``LateralParams()`` where it ships none)."""
    sc = load_sim_scenario(scenario)
    params, esc = sc.params, sc.params.escape
    shipped = {} if esc.lateral is None else dataclasses.asdict(esc.lateral)
    if esc.fountain is not None:
        return {k: {"escape": v} for k, v in {**VARIANTS, **FOUNTAIN}.items()}
    rows = {**VARIANTS, **(GUARDLESS if esc.guard is not None else {})}
    out = {k: {"escape": {**v, "lateral": shipped} if v.get("lateral") == {} else v} for k, v in rows.items()}
    if sc.spec.world.type != "none" and params.braking is not None and params.braking.obstacle_yield:
        out[UNYIELDING] = {"escape": out["lateral"]["escape"], "braking": {"obstacle_yield": False}}
    return out


def _model(scenario: str) -> str | None:
    """The sensing these rows fly: the UVDAR sensor model where the scenario renders."""
    return "model" if "uvdar" in scenario else None


def one_run(job: tuple) -> dict:
    scenario, settings, sensing, speed, seed = job
    data = yaml.safe_load((BUILTIN_DIR / f"{scenario}.yaml").read_text())
    over = data.setdefault("params_override", {})
    for section, values in settings.items():
        over[section] = {**(over.get(section) or {}), **values}
    if sensing is not None:
        data["sensing"] = sensing
    if speed is not None:
        data["predator"]["behaviour"] = {"centre": {"speed": speed}}
    m = compute(Simulation(parse(data), seed=seed).run())
    return {"min_dist_predator": m["min_dist_predator"], "t_r": m["t_r"], "groups_max": m["groups_max"],
            "mav_mav": m["collisions"]["mav_mav"], "mav_predator": m["collisions"]["mav_predator"]}


def summarise(runs: list[dict]) -> dict:
    """The row of one (case, variant) over its runs."""
    d = np.array([r["min_dist_predator"] for r in runs], float)
    t_r = [r["t_r"] for r in runs if r["t_r"] is not None]
    return {
        "runs": len(runs),
        "closest_min": float(d.min()), "closest_mean": float(d.mean()),
        "t_r_mean": float(np.mean(t_r)) if t_r else None, "t_r_defined": len(t_r),
        "mav_mav": sum(r["mav_mav"] > 0 for r in runs),
        "mav_predator": sum(r["mav_predator"] > 0 for r in runs),
        "splits": sum(r["groups_max"] > 1 for r in runs),
    }


def cases(render: bool) -> list[tuple[str, str, str | None, float | None]]:
    """(label, scenario, sensing override, predator speed) of every row."""
    out = [(f"{t} {s}", s, _model(s), None) for t, s in TABLES]
    if render:
        out += [(f"{t} {s} (render)", s, "render", None) for t, s in TABLES if "uvdar" in s]
    out += [(s, s, _model(s), None) for s in WORLDS]
    out += [(f"{t} {s}, predator {v:g} m/s", s, _model(s), v) for t, s in FAST for v in (4.5, 6.0)]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 seeds, one render seed")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--render", action="store_true", help="also the four-MAV tables with render sensing")
    ap.add_argument("--render-seeds", type=int, default=None,
                    help="seeds of the render rows (default --seeds)")
    ap.add_argument("--no-render", action="store_true",
                    help="skip the render runs and keep the render rows of an existing --out")
    ap.add_argument("--rerun-render", default="",
                    help="with --no-render: comma-separated scenarios whose render rows are run again")
    ap.add_argument("--rows", default="",
                    help="comma-separated SCENARIO or SCENARIO:VARIANT: run only those rows again and keep "
                         "the others of --out")
    ap.add_argument("--out", type=Path, default=RESULTS / "bench_evasion.json")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.render_seeds = 5, 1
    kept: dict[tuple[str, str], dict] = {}  # (case, variant) -> the row of --out kept as it is
    if args.no_render or args.rows:
        old = json.loads(args.out.read_text())
        if args.rows:
            wanted = [tuple(x.split(":", 1)) for x in args.rows.split(",") if x]
            if unknown := sorted({w[0] for w in wanted} - {r["scenario"] for r in old["rows"]}):
                ap.error(f"--rows: no rows of {', '.join(unknown)} in {args.out}")

            def keep(r: dict) -> bool:
                return not any(r["scenario"] == w[0] and w[1:] in ((), (r["variant"],)) for w in wanted)
            args.seeds = old["seeds"]
        else:
            rerun = set(filter(None, args.rerun_render.split(",")))

            def keep(r: dict) -> bool:
                return r["sensing"] == "render" and r["scenario"] not in rerun
        kept = {(r["case"], r["variant"]): r for r in old["rows"] if keep(r)}
        args.render_seeds = old["render_seeds"]
        args.render = bool(old["render_seeds"]) if args.rows else bool(kept)
    start = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(args.workers) as pool:
        for label, scenario, sensing, speed in cases(args.render):
            n = args.render_seeds if sensing == "render" and args.render_seeds else args.seeds
            for variant, settings in variants(scenario).items():
                if (label, variant) in kept:
                    rows.append(kept[(label, variant)])
                    continue
                jobs = [(scenario, settings, sensing, speed, s) for s in range(SEEDS_FROM, SEEDS_FROM + n)]
                runs = list(pool.map(one_run, jobs))
                row = {"case": label, "scenario": scenario, "sensing": sensing or "states",
                       "predator_speed": speed, "variant": variant, **summarise(runs)}
                rows.append(row)
                print(row, flush=True)
    plot = args.out.with_suffix(".png")
    _plot(rows, plot)
    write_result(args.out, {"rows": rows, "seeds_from": SEEDS_FROM, "seeds": args.seeds,
                            "render_seeds": args.render_seeds or args.seeds if args.render else 0,
                            "plot": plot.name, "wall_s": time.perf_counter() - start})
    return 0


def _plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(r["case"] for r in rows))
    fig, ax = plt.subplots(figsize=(8, 0.32 * len(labels) + 1.2))
    y = np.arange(len(labels))
    for k, (variant, colour) in enumerate((("(4.1)", "tab:grey"), ("lateral", "tab:blue"),
                                           ("fountain", "tab:green"))):
        sel = {r["case"]: r for r in rows if r["variant"] == variant}
        at = [i for i, c in enumerate(labels) if c in sel]
        if not at:
            continue
        mean = [sel[labels[i]]["closest_mean"] for i in at]
        low = [sel[labels[i]]["closest_min"] for i in at]
        ax.barh(y[at] + (k - 1) * 0.27, mean, height=0.26, color=colour,
                label=f"{variant}: mean of the run minima")
        ax.plot(low, y[at] + (k - 1) * 0.27, "k|", ms=6)
    ax.axvline(3.0, color="tab:red", lw=0.8, ls="--")
    ax.axvline(0.85, color="tab:red", lw=1.5)
    ax.set_yticks(y, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("closest approach to the predator [m] (|: the closest run; red: contact, 3 m)")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(axis="x", alpha=0.3)
    save_figure(fig, path)


if __name__ == "__main__":
    raise SystemExit(main())
