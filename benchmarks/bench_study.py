"""The evaluation study: chapter 5 of the thesis side by side, its comparisons with
statistics, and the questions the thesis could not ask.

Every run goes through the sweep machinery (``sim.sweep``) on a local Dask cluster,
so the runs land in ``--work`` and an interrupted study resumes.

- Chapter 5 side by side: each scenario of Tables 5.1-5.12, A.1, A.2 over ``--seeds``
  seeds (default 20): mean and 95 % interval of t_s, t_d, t_e, t_r, minimum distances,
  collisions and escape rate, beside the thesis' numbers. The UVDAR scenarios run the
  fitted UVDAR sensor model there (``--sensing model``); the 4-MAV UVDAR tables (5.5-5.8,
  A.1, A.2) run again with full render in the loop, their default (``chapter5_render``),
  and once more with the thesis' forces and rig (``chapter5_render_thesis``: without the
  braking term, ``controller.params.BrakingParams``, and the third fisheye facing back that
  these scenarios add beyond the thesis).
- Section 5.5 over ``--obstacle-seeds`` seeds (default 50) with the sensor model and 10 with
  render sensing (``obstacles``): the house and the forest, the UVDAR scenarios as shipped, with
  the thesis' orthogonal obstacle force, with the braking term alone (the obstacle force not
  yielding to it) and with the thesis' controller and rig; the states-sharing ones as shipped
  (the thesis' controller with the lateral escape and the braking term), with the braking term
  alone, with the thesis' controller and with the escape slide.
- The thesis' comparisons: escape against Boids alone, with against without
  communication, states sharing against UVDAR, all see against one sees; each a
  two-sided Mann-Whitney U test over the seeds.
- Beyond the thesis: communication loss 0-50 %, predator speed, swarm size 3-100
  with UVDAR (model) sensing, the UVDAR sensor model against full render in the loop,
  render sensing with and without the neighbour memory (``uvdar_hold``, 0: the thesis'
  controller sees only the current frames) and with and without the brightness bound on
  single spots (``uvdar_photometry``), and predator detection by the CNN against the
  predator's UVDAR code.

Run: ``python benchmarks/bench_study.py [--quick] [--out FILE] [--work DIR] [--no-render] [--keep A,B]``
(``--no-render`` keeps the render-sensing sections of an existing ``--out``: the runs that
take most of the study's time; ``--keep`` keeps the sections it names, of ``SECTIONS``, e.g.
all but the obstacle worlds after a change to obstacle avoidance. The result lists the
sections kept, and the report says so.)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _common import save_figure, write_result
from scipy import stats

from sim.report import THESIS_RESULTS
from sim.sweep import Task, run_sweep

TABLES = {  # thesis table -> built-in scenario
    "5.1": "six-states-all-comm",
    "5.2": "six-states-all-nocomm",
    "5.3": "six-states-one-comm",
    "5.4": "six-states-one-nocomm",
    "5.5": "four-uvdar-all-comm",
    "5.6": "four-uvdar-all-nocomm",
    "5.7": "four-uvdar-one-comm",
    "5.8": "four-uvdar-one-nocomm",
    "A.1": "four-uvdar-onestates-comm",
    "A.2": "four-uvdar-onestates-nocomm",
    "5.9": "boids-states-centre",
    "5.10": "boids-states-hit",
    "5.11": "boids-uvdar-centre",
    "5.12": "boids-uvdar-hit",
}
COMPARISONS = {  # question -> (metric, [(A, B), ...]) compared as tables
    "escape vs Boids alone (min distance to predator)": (
        "min_dist_predator",
        [("5.2", "5.9"), ("5.6", "5.11")],
    ),
    "with vs without communication (t_r)": (
        "t_r",
        [("5.1", "5.2"), ("5.3", "5.4"), ("5.5", "5.6"), ("5.7", "5.8"), ("A.1", "A.2")],
    ),
    "states sharing vs UVDAR (t_r)": (
        "t_r",
        [("5.1", "5.5"), ("5.2", "5.6"), ("5.3", "5.7"), ("5.4", "5.8")],
    ),
    "all see vs one sees (t_r)": ("t_r", [("5.1", "5.3"), ("5.2", "5.4"), ("5.5", "5.7"), ("5.6", "5.8")]),
}
RENDER_TABLES = ("5.5", "5.6", "5.7", "5.8", "A.1", "A.2")  # run again with render sensing
RENDER_GRIDS = ("sensing_model_vs_render", "render_memory", "render_photometry", "predator_cnn_vs_uvdar")
# The render-sensing sections, which --no-render takes from an existing --out instead of running them.
RENDER_SECTIONS = ("chapter5_render", "chapter5_render_thesis", "obstacles_render") + RENDER_GRIDS
# The sections that --keep can take so: chapter 5 with the sensor model (and the comparisons),
# the model grids and the render-sensing sections.
SECTIONS = ("chapter5", "comm_loss", "predator_speed", "swarm_size") + RENDER_SECTIONS
THESIS_NAMES = ("t_s", "t_d", "t_e", "t_r")


def ci95(values: pd.Series) -> tuple[float | None, float | None, float | None, int]:
    """Mean and 95 % t interval of the finite values; their count."""
    v = pd.to_numeric(values, errors="coerce").dropna().to_numpy(float)
    if len(v) == 0:
        return None, None, None, 0
    m = float(v.mean())
    if len(v) < 2:
        return m, None, None, 1
    half = float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v)))
    return m, m - half, m + half, len(v)


def side_by_side(results: pd.DataFrame, tables: tuple[str, ...] | None = None) -> list[dict]:
    rows = []
    for table, scenario in TABLES.items():
        if tables is not None and table not in tables:
            continue
        r = results[results["scenario"] == scenario]
        row = {"table": table, "scenario": scenario, "runs": len(r)}
        for k, name in enumerate(THESIS_NAMES):
            mean, lo, hi, n = ci95(r[name])
            defined = pd.to_numeric(r[name], errors="coerce").dropna()
            row[name] = {
                "thesis": THESIS_RESULTS[table][k],
                "mean": mean,
                "ci95": [lo, hi],
                "runs_defined": n,
                "max": float(defined.max()) if len(defined) else None,
            }
        for name in ("min_dist_predator", "min_dist_agents"):
            mean, lo, hi, _ = ci95(r[name])
            row[name] = {"mean": mean, "ci95": [lo, hi], "min": float(r[name].min())}
        row["collisions"] = {k: int(r[f"collisions.{k}"].sum()) for k in ("mav_mav", "mav_predator")}
        row["runs_with_collision"] = int(((r["collisions.mav_mav"] + r["collisions.mav_predator"]) > 0).sum())
        row["escape_rate"] = float(r["escaped"].mean())
        rows.append(row)
    return rows


def comparisons(results: pd.DataFrame) -> list[dict]:
    out = []
    for question, (metric, pairs) in COMPARISONS.items():
        for a, b in pairs:
            va = pd.to_numeric(results[results["scenario"] == TABLES[a]][metric], errors="coerce").dropna()
            vb = pd.to_numeric(results[results["scenario"] == TABLES[b]][metric], errors="coerce").dropna()
            row = {
                "question": question,
                "metric": metric,
                "a": f"{a} {TABLES[a]}",
                "b": f"{b} {TABLES[b]}",
                "mean_a": float(va.mean()) if len(va) else None,
                "mean_b": float(vb.mean()) if len(vb) else None,
                "n_a": len(va),
                "n_b": len(vb),
            }
            if metric in THESIS_NAMES:
                k = THESIS_NAMES.index(metric)
                row["thesis_a"], row["thesis_b"] = THESIS_RESULTS[a][k], THESIS_RESULTS[b][k]
            if (
                len(va) >= 2
                and len(vb) >= 2
                and not (va.nunique() == 1 and vb.nunique() == 1 and va.iloc[0] == vb.iloc[0])
            ):
                row["p_mann_whitney"] = float(stats.mannwhitneyu(va, vb, alternative="two-sided").pvalue)
            else:
                row["p_mann_whitney"] = None
            out.append(row)
    return out


def grid_summary(results: pd.DataFrame, key: str, metrics: tuple[str, ...]) -> list[dict]:
    rows = []
    for value, g in results.groupby(f"grid.{key}"):
        row = {
            key: value,
            "runs": len(g),
            "escape_rate": float(g["escaped"].mean()),
            "runs_with_collision": int(((g["collisions.mav_mav"] + g["collisions.mav_predator"]) > 0).sum()),
        }
        for m in metrics:
            mean, lo, hi, n = ci95(g[m])
            row[m] = {"mean": mean, "ci95": [lo, hi], "runs_defined": n}
        rows.append(row)
    return rows


# Overrides that fly the thesis' controller and rig in the 4-MAV UVDAR scenarios, which add the
# braking term (controller.params.BrakingParams), Kalman-filtered neighbour velocities and a
# third fisheye facing back.
# The thesis' escape: the shipped escape scenarios fly the lateral escape
# (controller.params.LateralParams), Tables 5.7 and A.1 the guard and the gain floor
# (EscapeParams.guard, min_gain), Tables 5.8 and A.2 the guard and the fountain
# (FountainParams). The render-sensing runs of chapter 5 and of the grids fly (4.1), (4.4.1)
# and (4.2) (bench_evasion.py compares them under render sensing too); the obstacle worlds'
# render runs fly each variant as it is named.
THESIS_DIRECTION = (("params_override.escape.lateral", None), ("params_override.escape.guard", None),
                    ("params_override.escape.min_gain", None), ("params_override.escape.fountain", None))
THESIS_FORCES_AND_RIG = (("params_override.braking", None), ("uvdar_rig", "left-right")) + THESIS_DIRECTION
THESIS_CONTROLLER = THESIS_FORCES_AND_RIG + (("tracking", "none"),)


# Section 5.5 over many seeds (the thesis flew one run of each world). The UVDAR obstacle
# scenarios add the 4-MAV scenarios' braking, filtered velocities and back camera, and let an
# Active MAV within r_O of an obstacle slide along it with its escape
# (controller.params.ObstacleParams.slide_escape); the variants take these away. The
# states-sharing ones fly the thesis' controller but for the lateral escape and the braking term.
THESIS_SLIDE = (("params_override.obstacle.slide_escape", 0.0),)
# The braking term without the obstacle force yielding to it (BrakingParams.obstacle_yield).
BRAKING_ALONE = (("params_override.braking.obstacle_yield", False),)
OBSTACLE_VARIANTS = {
    "obstacles-uvdar-house": {"as shipped": (), "thesis' slide": THESIS_SLIDE, "braking alone": BRAKING_ALONE,
                              "thesis' controller and rig": THESIS_CONTROLLER + THESIS_SLIDE},
    "obstacles-states-house": {"as shipped": (), "braking alone": BRAKING_ALONE,
                               "thesis' controller": THESIS_DIRECTION + (("params_override.braking", None),),
                               "slide with the escape": (("params_override.obstacle.slide_escape", 0.5),)},
}
OBSTACLE_VARIANTS["obstacles-uvdar-forest"] = OBSTACLE_VARIANTS["obstacles-uvdar-house"]
OBSTACLE_VARIANTS["obstacles-states-forest"] = OBSTACLE_VARIANTS["obstacles-states-house"]
# also run with render sensing
OBSTACLE_RENDER = ("as shipped", "braking alone", "thesis' controller and rig")


def obstacle_summary(results: pd.DataFrame, variant: dict[str, str]) -> list[dict]:
    """Per scenario and variant (``variant``: task key -> name): runs with each kind of
    contact, escape rate and the closest approaches."""
    r = results.assign(variant=results["key"].map(variant))
    rows = []
    for scenario, variants in OBSTACLE_VARIANTS.items():  # in the order they are declared
        for name in variants:
            g = r[(r["scenario"] == scenario) & (r["variant"] == name)]
            if len(g):
                rows.append(_obstacle_row(scenario, name, g))
    return rows


def _obstacle_row(scenario: str, name: str, g: pd.DataFrame) -> dict:
    row = {"scenario": scenario, "variant": name, "runs": len(g),
           "escape_rate": float(g["escaped"].mean())}
    for kind in ("mav_mav", "mav_predator", "mav_obstacle"):
        row[f"runs_with_{kind}_contact"] = int((g[f"collisions.{kind}"] > 0).sum())
    for m in ("min_dist_predator", "min_dist_agents", "min_dist_obstacles"):
        row[m] = {"min": float(g[m].min()), "mean": float(g[m].mean()),
                  "seed_of_min": int(g.loc[g[m].idxmin(), "seed"])}
    return row


def obstacle_study(seeds: list[int], render_seeds: list[int], work: Path, workers: int,
                   with_render: bool = True) -> dict:
    """Section 5.5's scenarios and their variants over ``seeds`` with the fitted sensor model,
    the UVDAR ones also over ``render_seeds`` with render sensing (unless not ``with_render``)."""
    out = {"seeds": seeds, "render_seeds": render_seeds}
    for label, render in (("model", False), ("render", True))[: 2 if with_render else 1]:
        variant, todo = {}, []
        for scenario, variants in OBSTACLE_VARIANTS.items():
            if render and "uvdar" not in scenario:
                continue
            for name, extra in variants.items():
                if render and name not in OBSTACLE_RENDER:
                    continue
                # Each variant as it is named: "as shipped" flies the shipped escape in render too.
                for t in tasks(scenario, render_seeds if render else seeds, render=render, extra=extra,
                               thesis_escape=False):
                    variant[t.key] = name
                    todo.append(t)
        res = run_sweep(todo, work / f"obstacles_{label}", workers=workers)
        out[label] = obstacle_summary(res, variant)
    return out


def tasks(scenario: str, seeds: list[int], key: str | None = None, values: list | None = None,
          render: bool = False, extra: tuple = (), thesis_escape: bool = True) -> list[Task]:
    """Runs of ``scenario`` over ``seeds`` (and ``key`` over ``values``), with the overrides
    ``extra``. UVDAR scenarios run the fitted UVDAR sensor model unless the grid sets the
    sensing or ``render``: their default, render sensing, costs about half a minute a run;
    ``render`` runs fly the thesis' escape (``THESIS_DIRECTION``) unless not ``thesis_escape``."""
    base = (("sensing", "model"),) if "uvdar" in scenario and key != "sensing" and not render else ()
    base += tuple(extra)
    if render and thesis_escape and THESIS_DIRECTION[0] not in base:
        base += THESIS_DIRECTION
    if key is None:
        return [Task(scenario, s, base) for s in seeds]
    return [Task(scenario, s, base + ((key, v),)) for v in values for s in seeds]


def plot(study: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    ax = axes[0, 0]
    rows = [r for r in study["chapter5"] if r["t_r"]["thesis"] is not None]
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [r["t_r"]["thesis"] for r in rows], 0.4, label="thesis", color="0.6")
    means = [r["t_r"]["mean"] if r["t_r"]["mean"] is not None else np.nan for r in rows]
    err = [
        [m - (r["t_r"]["ci95"][0] or m) for m, r in zip(means, rows)],
        [(r["t_r"]["ci95"][1] or m) - m for m, r in zip(means, rows)],
    ]
    ax.bar(x + 0.2, means, 0.4, yerr=err, capsize=2, label="this project (95 % CI)", color="tab:blue")
    ax.set_xticks(x, [r["table"] for r in rows], rotation=45)
    ax.set_ylabel("t_r [s]")
    ax.set_title("Reaction time t_r per thesis table")
    ax.legend(fontsize=8)
    for ax, (name, key, metric, label) in zip(
        [axes[0, 1], axes[1, 0], axes[1, 1]],
        [
            ("comm_loss", "comm.loss", "t_r", "message loss rate"),
            (
                "predator_speed",
                "predator.behaviour.centre.speed",
                "min_dist_predator",
                "predator speed [m/s]",
            ),
            ("swarm_size", "swarm.count", "min_dist_agents", "MAVs (UVDAR model sensing)"),
        ],
    ):
        rows = study["beyond"][name]
        xs = [r[key] for r in rows]
        ms = [r[metric]["mean"] if r[metric]["mean"] is not None else np.nan for r in rows]
        lo = [r[metric]["ci95"][0] if r[metric]["ci95"][0] is not None else m for r, m in zip(rows, ms)]
        hi = [r[metric]["ci95"][1] if r[metric]["ci95"][1] is not None else m for r, m in zip(rows, ms)]
        ax.plot(xs, ms, "o-")
        ax.fill_between(xs, lo, hi, alpha=0.25)
        ax.set_xlabel(label)
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
        ax2 = ax.twinx()
        ax2.plot(xs, [r["escape_rate"] for r in rows], "s--", color="tab:green", alpha=0.7)
        ax2.set_ylabel("escape rate", color="tab:green")
        ax2.set_ylim(-0.05, 1.05)
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 seeds and shorter grids")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--obstacle-seeds", type=int, default=50, help="model runs of each section 5.5 variant")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("runs/study"), help="sweep folders (resumable)")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_study.json"))
    ap.add_argument("--no-render", action="store_true",
                    help="skip every render-sensing run and keep those sections of an existing --out")
    ap.add_argument("--keep", default="",
                    help="comma-separated sections of an existing --out kept, not run: "
                         + ", ".join(SECTIONS))
    args = ap.parse_args(argv)
    keep = set(filter(None, args.keep.split(","))) | (set(RENDER_SECTIONS) if args.no_render else set())
    if unknown := sorted(keep - set(SECTIONS)):
        ap.error(f"--keep: no section {', '.join(unknown)} (sections: {', '.join(SECTIONS)})")
    old: dict = {}
    if keep:
        if not args.out.is_file():
            ap.error(f"--keep and --no-render keep sections of --out, and there is no {args.out}")
        old = json.loads(args.out.read_text())
    n = 5 if args.quick else args.seeds
    seeds = list(range(n))
    start = time.perf_counter()
    if "chapter5" in keep:
        study = {k: old[k] for k in ("seeds", "chapter5", "comparisons")}
    else:
        ch5 = [t for sc in TABLES.values() for t in tasks(sc, seeds)]
        res = run_sweep(ch5, args.work / "chapter5", workers=args.workers)
        study = {"seeds": seeds, "chapter5": side_by_side(res), "comparisons": comparisons(res)}
    render_seeds = seeds[:1] if args.quick else seeds
    ch5r = [t for table in RENDER_TABLES for t in tasks(TABLES[table], render_seeds, render=True)]
    if "chapter5_render" in keep:
        study.update({k: old[k] for k in ("chapter5_render", "chapter5_render_seeds") if k in old})
    else:
        res_r = run_sweep(ch5r, args.work / "chapter5_render", workers=args.workers)
        study["chapter5_render"] = side_by_side(res_r, RENDER_TABLES)
        study["chapter5_render_seeds"] = render_seeds
    if "chapter5_render_thesis" in keep:
        study.update({k: old[k] for k in ("chapter5_render_thesis",) if k in old})
    else:
        # The same runs with the thesis' forces and rig: without the scenarios' braking term
        # (controller.params.BrakingParams) and back camera, both beyond the thesis.
        ch5t = [Task(t.scenario, t.seed, t.overrides + THESIS_FORCES_AND_RIG) for t in ch5r]
        res_t = run_sweep(ch5t, args.work / "chapter5_render_thesis", workers=args.workers)
        study["chapter5_render_thesis"] = side_by_side(res_t, RENDER_TABLES)
    few = seeds[: max(3, n // 2)]
    grids = {
        "comm_loss": ("six-states-one-comm", "comm.loss", [0.0, 0.1, 0.25, 0.5], ("t_r", "t_d")),
        "predator_speed": (
            "six-states-all-nocomm",
            "predator.behaviour.centre.speed",
            [2.0, 3.0, 4.5, 6.0],
            ("min_dist_predator", "t_r"),
        ),
        # The thesis' controller (no braking, finite-difference velocities, two fisheyes);
        # bench_swarm flies the same grid with the tuned swarm-uvdar preset.
        "swarm_size": (
            "four-uvdar-all-nocomm",
            "swarm.count",
            [3, 6, 12, 25] if args.quick else [3, 6, 12, 25, 50, 100],
            ("min_dist_agents", "min_dist_predator", "real_time_factor"),
            THESIS_CONTROLLER,
        ),
        "sensing_model_vs_render": (
            "four-uvdar-one-nocomm",
            "sensing",
            ["model", "render"],
            ("t_d", "t_r", "min_dist_predator", "min_dist_agents"),
        ),
        "render_memory": (
            "four-uvdar-all-comm",
            "uvdar_hold",
            [0.0, 1.0],
            ("t_r", "min_dist_predator", "min_dist_agents"),
        ),
        "render_photometry": (
            "four-uvdar-onestates-nocomm",
            "uvdar_photometry",
            [False, True],
            ("t_r", "min_dist_predator", "min_dist_agents"),
        ),
        "predator_cnn_vs_uvdar": (
            "four-uvdar-one-nocomm",
            "predator.sensing",
            ["uvdar", "cnn"],
            ("t_d", "t_r", "min_dist_predator"),
        ),
    }
    study["beyond"] = {}
    for name, (scenario, key, values, metrics, *extra) in grids.items():
        if name in keep:
            study["beyond"].update({k: v for k, v in old.get("beyond", {}).items()
                                    if k in (name, name + "_scenario")})
            continue
        run_seeds = few if name == "swarm_size" else seeds
        render = name in ("render_memory", "render_photometry")
        if render or name == "sensing_model_vs_render":  # render sensing: ~30 s a run
            run_seeds = seeds[:2] if args.quick else seeds[:10]
        if name == "predator_cnn_vs_uvdar":  # every control step renders RGB frames and runs the CNN
            run_seeds = seeds[:2] if args.quick else seeds[:5]
        extra = (extra[0] if extra else ()) + (THESIS_DIRECTION if name in RENDER_GRIDS else ())
        r = run_sweep(tasks(scenario, run_seeds, key, values, render=render, extra=extra),
                      args.work / name, workers=args.workers)
        study["beyond"][name] = grid_summary(r, key, metrics)
        study["beyond"][name + "_scenario"] = {"scenario": scenario, "seeds": run_seeds}
    study["obstacles"] = obstacle_study(list(range(5 if args.quick else args.obstacle_seeds)),
                                        seeds[:1] if args.quick else seeds[:10], args.work, args.workers,
                                        with_render="obstacles_render" not in keep)
    if "obstacles_render" in keep and "render" in old.get("obstacles", {}):
        study["obstacles"]["render"] = old["obstacles"]["render"]
    study["wall_s"] = time.perf_counter() - start
    study["quick"] = args.quick
    study["kept"] = sorted(keep)  # sections taken as they were from an earlier --out
    write_result(args.out, study)
    plot(study, args.out.with_suffix(".png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
