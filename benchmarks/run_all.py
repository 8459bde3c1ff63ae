"""Run every benchmark and write one report.

Each benchmark script runs in its own process and writes ``DIR/<name>.json`` (its
figures, the machine, the versions and the seeds) and, where it plots, a PNG beside
it; then ``DIR/BENCHMARKS.md`` gathers them in tables next to the thesis' numbers.
``--quick`` runs fewer frames, flights and seeds (the study with 5 seeds and one render
run per table) and writes the same files. ``--docs`` also copies the report over the repository's
``BENCHMARKS.md`` and its plots into ``docs/benchmarks/``.

Run: ``python benchmarks/run_all.py [--quick] --out DIR [--docs] [--only NAME ...]``
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
# name -> takes --quick
BENCHES = {
    "bench_render": True,
    "bench_uvdar": True,
    "bench_tracking": True,
    "bench_escape": True,
    "bench_evasion": True,
    "bench_obstacles": False,
    "bench_detector": True,
    "bench_sim": True,
    "bench_swarm": True,
    "bench_study": True,
}


def run(name: str, out: Path, quick: bool) -> dict:
    cmd = [sys.executable, str(HERE / f"{name}.py"), "--out", str(out / f"{name}.json")]
    if quick and BENCHES[name]:
        cmd.append("--quick")
    if name in ("bench_study", "bench_swarm"):
        cmd += ["--work", str(out / f"{name.removeprefix('bench_')}-runs")]
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    wall = time.perf_counter() - start
    (out / f"{name}.log").write_text(proc.stdout[-20000:] + proc.stderr[-20000:])
    flags = " --quick" if quick and BENCHES[name] else ""
    shown = f"python benchmarks/{name}.py{flags} --out DIR/{name}.json"
    return {"name": name, "command": shown, "returncode": proc.returncode, "wall_s": wall}


def _f(v, digits: int = 2, pct: bool = False) -> str:
    if v is None or (isinstance(v, float) and v != v):
        return "–"
    return f"{100 * v:.1f} %" if pct else f"{v:.{digits}f}"


def _p(p: float | None) -> str:
    return "–" if p is None else f"{p:.1e}"


def _ci(d: dict, digits: int = 2) -> str:
    if d.get("mean") is None:
        return "–"
    lo, hi = d.get("ci95", [None, None])
    if lo is None:
        return _f(d["mean"], digits)
    return f"{d['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _load(out: Path, name: str) -> dict | None:
    p = out / f"{name}.json"
    return json.loads(p.read_text()) if p.is_file() else None


def _chapter5_table(rows: list[dict]) -> list[str]:
    lines = [
        "| table | scenario | t_s thesis | t_s | t_d thesis | t_d | t_e thesis | t_e | t_r thesis | t_r "
        "| min d pred [m] | min d MAVs [m] | collisions MAV-MAV / MAV-pred | escape rate |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = []
        for k in ("t_s", "t_d", "t_e", "t_r"):
            cells += [_f(r[k]["thesis"], 3), f"{_ci(r[k])} ({r[k]['runs_defined']})"]
        lines.append(
            f"| {r['table']} | {r['scenario']} | "
            + " | ".join(cells)
            + f" | {_ci(r['min_dist_predator'])} | {_ci(r['min_dist_agents'])} | "
            f"{r['collisions']['mav_mav']} / {r['collisions']['mav_predator']} | "
            f"{_f(r['escape_rate'], pct=True)} |"
        )
    return lines


def _obstacle_tables(obst: dict) -> list[str]:
    """Section 5.5 over many seeds: one row per scenario and variant, model then render."""
    lines = [
        "",
        "### Section 5.5 (obstacles) over many seeds",
        "",
        "The thesis flew one run of each world. Contacts count the runs with at least one; "
        "distances are each run's closest approach (MAV to predator, MAV to MAV, MAV to "
        "obstacle surface), their minimum over the runs (seed) and mean. The UVDAR scenarios "
        "as shipped add, beyond the thesis, the braking term, Kalman-filtered velocities, the "
        "back camera and `obstacle.slide_escape: 0.5` (an Active MAV within r_O of an obstacle "
        "slides along `v + 0.5 s F_E`, off the predator's path); \"thesis' slide\" takes the "
        "last away. The braking term comes with the obstacle force yielding to it (a MAV moving "
        "away from an obstacle loses the part of its obstacle force towards a neighbour it closes "
        "on too fast); \"braking alone\" takes that away (`braking: {obstacle_yield: false}`). "
        "Every scenario as shipped flies the lateral escape (`escape.lateral`, beyond the thesis), "
        "under render sensing too, and the states-sharing ones add the braking term; their "
        "\"thesis' controller\" is (4.1) without it. Contact: closer "
        "than the two radii (0.35 + 0.5 m to the predator, 0.7 m between MAVs, 0.35 m to an "
        "obstacle).",
    ]
    for label, seeds in (("model", obst["seeds"]), ("render", obst["render_seeds"])):
        sensing = ("Fitted UVDAR sensor model (states sharing for the `obstacles-states-*` scenarios)"
                   if label == "model" else "Render sensing")
        lines += [
            "",
            f"{sensing}, {len(seeds)} seeds:",
            "",
            "| scenario | variant | runs | escape | MAV-MAV | MAV-predator | MAV-obstacle "
            "| closest to predator [m] | closest pair [m] | closest to obstacle [m] |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in obst[label]:
            dist = " | ".join(
                f"{r[m]['min']:.2f} (seed {r[m]['seed_of_min']}), mean {r[m]['mean']:.2f}"
                for m in ("min_dist_predator", "min_dist_agents", "min_dist_obstacles")
            )
            lines.append(
                f"| `{r['scenario']}` | {r['variant']} | {r['runs']} | {_f(r['escape_rate'], pct=True)} | "
                f"{r['runs_with_mav_mav_contact']} | {r['runs_with_mav_predator_contact']} | "
                f"{r['runs_with_mav_obstacle_contact']} | {dist} |"
            )
    return lines


ESCAPE_TABLES = ("5.1", "5.2", "5.3", "5.4", "5.5", "5.6", "5.7", "5.8", "A.1", "A.2")


def _row(figure: str, target: str, measured: str, ok: bool | None, source: str) -> str:
    status = "–" if ok is None else ("pass" if ok else "**miss**")
    return f"| {figure} | {target} | {measured} | {status} | {source} |"


def headline(out: Path) -> list[str]:
    """The figures with a target, first: what is met and what is not, each with its script."""
    rows = []
    study = _load(out, "bench_study")
    if study:
        ch5 = {r["table"]: r for r in study["chapter5"]}
        for table in ("5.2", "5.4"):
            r = ch5.get(table)
            if r:
                t_r, defined, worst = r["t_r"]["mean"], r["t_r"]["runs_defined"], r["t_r"].get("max")
                rows.append(_row(f"t_r without communication, states sharing, Table {table}",
                                 "<= 0.5 s, every seed",
                                 f"{_f(t_r)} s mean, {_f(worst)} s the slowest run, defined in {defined} of "
                                 f"{r['runs']} seeds",
                                 worst is not None and worst <= 0.5 and defined == r["runs"], "bench_study"))
        esc = [ch5[t] for t in ESCAPE_TABLES if t in ch5]
        contacts = sum(r["collisions"]["mav_predator"] for r in esc)
        pairs = sum(r["collisions"]["mav_mav"] for r in esc)
        hit = [r["table"] for r in esc if r["collisions"]["mav_predator"]]
        rows.append(_row("MAV-predator contacts, escape tables (states, UVDAR model)", "0",
                         f"{contacts}" + (f" (Table {', '.join(hit)})" if hit else ""), contacts == 0,
                         "bench_study"))
        rows.append(_row("MAV-MAV contacts, escape tables (states, UVDAR model)", "0", str(pairs), pairs == 0,
                         "bench_study"))
        render = study.get("chapter5_render", [])
        if render:
            c = sum(r["collisions"]["mav_predator"] + r["collisions"]["mav_mav"] for r in render)
            rows.append(_row("contacts, the six 4-MAV UVDAR tables with render sensing", "0", str(c), c == 0,
                             "bench_study"))
        closest = min(r["min_dist_predator"]["mean"] for r in esc)
        worst = min(esc, key=lambda r: r["min_dist_predator"]["mean"])["table"]
        rows.append(_row("closest approach to the predator, mean of the per-run minima, escape tables",
                         ">= 4 m in every table", f"{closest:.2f} m (Table {worst})", closest >= 4.0,
                         "bench_study"))
        shipped = [r for r in study.get("obstacles", {}).get("render", []) if r["variant"] == "as shipped"]
        if shipped:
            hits = [(r["scenario"], r["runs_with_mav_mav_contact"] + r["runs_with_mav_predator_contact"]
                     + r["runs_with_mav_obstacle_contact"]) for r in shipped]
            total = sum(h for _, h in hits)
            where = ", ".join(f"{n} in `{s}`" for s, n in hits if n)
            measured = f"{total} of {sum(r['runs'] for r in shipped)}" + (f" ({where})" if where else "")
            # Each kind of contact counts its runs: a run with two kinds counts twice.
            rows.append(_row("contacts (runs, each kind), obstacle worlds as shipped, render sensing", "0",
                             measured, total == 0, "bench_study"))
    ev = _load(out, "bench_evasion")
    if ev:
        rows += _evasion_headline(ev["rows"])
    es = _load(out, "bench_escape")
    if es:
        change_at = {"states": 0.02, "model": 0.5, "render": 0.5}
        for r in es["rows"]:
            if (r["test"], r["threshold"]) in {("(4.8)", 0.75), ("change", change_at[r["sensing"]]),
                                               ("predicted", 0.01)}:
                worst = max(r["false_escape_rate"], r.get("false_escape_rate_hover", 0.0))
                rows.append(_row(f"false escapes without predator (route, hover), {r['test']} at "
                                 f"{r['threshold']:g}, {r['sensing']} sensing", "0",
                                 f"{_f(r['false_escape_rate'], pct=True)}, "
                                 f"{_f(r.get('false_escape_rate_hover'), pct=True)} of the MAVs",
                                 worst == 0, "bench_escape"))
    det = _load(out, "bench_detector")
    if det:
        splits = [k for k in ("test", "heldout", "unseen") if k in det]
        held = [k for k in splits if k != "test"]
        worst16 = min(held, key=lambda k: det[k]["coco"].get("AP50_>=16", -1.0))
        rows.append(_row("detector AP50, boxes >= 16 px, data whose generator training never drew from",
                         ">= 0.9", f"{det[worst16]['coco'].get('AP50_>=16', float('nan')):.3f} ({worst16})",
                         det[worst16]["coco"].get("AP50_>=16", -1.0) >= 0.9, "bench_detector"))
        if "unseen" in det:
            o = det["unseen"]["operating"]
            rows.append(_row("detector recall at IoU 0.5, boxes >= 16 px, never-seen family (unseen)",
                             ">= 0.9",
                             f"{o['recall_iou50_16px']:.3f} at score {o['threshold']:.2f}",
                             o["recall_iou50_16px"] >= 0.9, "bench_detector"))
        worst = min(splits, key=lambda k: det[k]["coco"]["AP50"])
        rows.append(_row("detector AP50, all box sizes", ">= 0.8",
                         f"{det[worst]['coco']['AP50']:.3f} ({worst})", det[worst]["coco"]["AP50"] >= 0.8,
                         "bench_detector"))
        if all("operating" in det[k] for k in splits):
            fp = max(splits, key=lambda k: det[k]["operating"]["false_per_empty_frame"])
            rate = det[fp]["operating"]["false_per_empty_frame"]
            rows.append(_row("detector false detections per empty frame, at the operating threshold",
                             "<= 0.05", f"{rate:.3f} ({fp})", rate <= 0.05, "bench_detector"))
        err = max(splits, key=lambda k: det[k]["median_rel_range_error_upto_20m"])
        rows.append(_row("detector median range error to 20 m (bounding radius, (3.6)-(3.8))", "<= 10 %",
                         f"{_f(det[err]['median_rel_range_error_upto_20m'], pct=True)} ({err})",
                         det[err]["median_rel_range_error_upto_20m"] <= 0.10, "bench_detector"))
        fps = det["frames_per_s_752x480"]
        rows.append(_row("detector frames/s, 752x480, 2 threads", ">= 50",
                         f"{fps['onnxruntime']:.0f} (onnxruntime), {fps['pytorch']:.0f} (PyTorch)",
                         min(fps["onnxruntime"], fps["pytorch"]) >= 50, "bench_detector"))
    sw = _load(out, "bench_swarm")
    if sw:
        big = [r for r in sw["scenarios"] if r["scenario"] != "matlab-50"]
        contacts = sum(r["runs_with_contact"] for r in big)
        runs = sum(r["runs"] for r in big)
        rows.append(_row("runs with a contact, `matlab-50-tuned`, `swarm-100-states`, `swarm-100-uvdar`, "
                         "`swarm-1000-states`", "0", f"{contacts} of {runs}", contacts == 0, "bench_swarm"))
        pair = min(big, key=lambda r: r["closest_pair_min"])
        rows.append(_row("closest MAV pair, the same runs", ">= 1 m",
                         f"{pair['closest_pair_min']:.2f} m (`{pair['scenario']}`)",
                         pair["closest_pair_min"] >= 1.0, "bench_swarm"))
        rate = min(r["escape_rate"] for r in big)
        rows.append(_row("escape rate, the same runs", "100 %", _f(rate, pct=True), rate == 1.0,
                         "bench_swarm"))
    sim = _load(out, "bench_sim")
    if sim:
        rtf = sim["matlab_50"]["real_time_factor"]
        rows.append(_row("`matlab-50` real time factor", ">= 100x", f"{rtf:.0f}x", rtf >= 100, "bench_sim"))
        for name, ratio in (sim.get("vs_vmas") or {}).items():
            rows.append(_row(f"`sim run {name}` against VMAS flocking (50 agents), same process", ">= 100x",
                             f"{ratio:.0f}x", ratio >= 100, "bench_sim"))
        if "topological_cost_ratio_1000_vs_50" in sim:
            ratio = sim["topological_cost_ratio_1000_vs_50"]
            rows.append(_row("cost per MAV-step, 1,000 against 50 MAVs (topological neighbourhood)", "<= 3x",
                             f"{ratio:.2f}x", ratio <= 3.0, "bench_sim"))
        scale = sim.get("naive_fps_one_core", 500.0) / 500.0  # the targets hold at 500 naive frames/s
        if "cnn_predator" in sim:
            rtf = sim["cnn_predator"]["real_time_factor"]
            rows.append(_row("CNN predator sensing, `four-uvdar-one-nocomm`, one core",
                             f">= 1x real time where naive OpenCV does 500 frames/s (here >= {scale:.2f}x)",
                             f"{rtf:.2f}x", rtf >= scale, "bench_sim"))
        for r in sim.get("render_scaling", []):
            target = {10: 2.0, 30: 1.0, 100: 0.3}.get(r["mavs"])
            if target is not None:
                naive = sim.get("naive_fps_one_core", 500.0)
                rows.append(_row(f"render sensing, {r['mavs']} MAVs, one core",
                                 f">= {target:g}x real time where naive OpenCV does 500 frames/s "
                                 f"(here {naive:.0f}: >= {target * scale:.2f}x)",
                                 f"{r['real_time_factor']:.2f}x", r["real_time_factor"] >= target * scale,
                                 "bench_sim"))
    if not rows:
        return []
    return ["## Headline", "",
            "Each figure with a target, and whether this run meets it; speeds depend on the hour "
            "of this VM (the sections give ratios against a baseline run in the same process).", "",
            "| figure | target | measured | status | script |", "|---|---|---|---|---|", *rows, ""]


def _shipped(scenario: str) -> str:
    """The escape a built-in scenario flies as shipped: bench_evasion's variant."""
    from sim.scenario import load_sim_scenario

    esc = load_sim_scenario(scenario).params.escape
    return "fountain" if esc.fountain is not None else "lateral" if esc.lateral is not None else "(4.1)"


def _evasion_headline(rows: list[dict]) -> list[str]:
    """bench_evasion's figures: the scenarios as shipped (each with the direction it flies) in the
    tables and worlds, and the lateral escape against (4.1) where it is shipped."""
    ship = {s: _shipped(s) for s in {r["scenario"] for r in rows}}
    shipped = [r for r in rows if r["variant"] == ship[r["scenario"]] and r["predator_speed"] is None]
    out = []
    for what, sel, target in (
        ("escape tables (states, model, render)",
         [r for r in shipped if not r["scenario"].startswith("obstacles")], 3.0),
        ("obstacle worlds", [r for r in shipped if r["scenario"].startswith("obstacles")], 2.0),
    ):
        if not sel:
            continue
        low = min(sel, key=lambda r: r["closest_min"])
        mean = min(sel, key=lambda r: r["closest_mean"])
        ok = low["closest_min"] >= target and (target < 3.0 or mean["closest_mean"] >= 4.0)
        goal = f">= {target:g} m every run" + (", mean >= 4 m" if target >= 3.0 else "")
        out.append(_row(f"closest approach to the predator as shipped, {what}", goal,
                        f"{low['closest_min']:.2f} m ({low['case']}, {low['variant']}), mean "
                        f"{mean['closest_mean']:.2f} m ({mean['case']})", ok, "bench_evasion"))
    hit = [r for r in shipped if r["mav_mav"] + r["mav_predator"]]
    contacts = sum(r["mav_mav"] + r["mav_predator"] for r in hit)
    out.append(_row("runs with a contact as shipped, tables and worlds (bench_evasion's seeds)", "0",
                    f"{contacts}" + (f" ({', '.join(r['case'] for r in hit)})" if hit else ""),
                    contacts == 0, "bench_evasion"))
    thesis = {r["case"]: r for r in rows if r["variant"] == "(4.1)"}
    lat = [r for r in rows if r["variant"] == "lateral" and ship[r["scenario"]] == "lateral"]
    out.append(_no_worse_row("lateral escape against (4.1)", lat, thesis))
    trigger = {r["case"]: r for r in rows if r["variant"] == "lateral, (4.4.1), (4.2)"}
    if trigger:
        out.append(_no_worse_row("the guard and gain floor against (4.4.1), (4.2)",
                                 [r for r in lat if r["case"] in trigger], trigger))
    escape = {r["case"]: r for r in rows if r["variant"] == "(4.1), (4.4.1)"}
    if escape:
        out.append(_no_worse_row("the fountain against the thesis' escape",
                                 [r for r in rows if r["variant"] == "fountain"], escape))
    return out


def _no_worse_row(what: str, rows: list[dict], baseline: dict[str, dict]) -> str:
    """The headline row: t_r (by more than 0.05 s) and group splits of ``rows`` against the
    ``baseline`` row of the same case."""
    slower = [r["case"] for r in rows if r["t_r_mean"] is not None
              and baseline[r["case"]]["t_r_mean"] is not None
              and r["t_r_mean"] > baseline[r["case"]]["t_r_mean"] + 0.05]
    splits = [r["case"] for r in rows if r["splits"] > baseline[r["case"]]["splits"]]
    return _row(f"t_r and group splits, {what}, where shipped", "no worse in any row",
                f"t_r worse in {len(slower)}, more splits in {len(splits)} of {len(rows)} rows"
                + (f" ({', '.join(dict.fromkeys(slower + splits))})" if slower or splits else ""),
                not slower and not splits, "bench_evasion")


def _evasion_section(ev: dict, plots_prefix: str) -> list[str]:
    lines = [
        "## The escape direction: (4.1) against the lateral escape",
        "",
        f"`bench_evasion.py`, closed loop, seeds from {ev['seeds_from']} ({ev['seeds']} per row, "
        f"{ev['render_seeds']} under render sensing): every escape table (states sharing for the six-MAV "
        "tables, the UVDAR sensor model for the four-MAV ones, and render sensing), the obstacle worlds "
        "and the all-see tables with a faster predator, each with (4.1) (`escape.lateral: null`) and the "
        "lateral escape (`escape.lateral: {}`, `controller.params.LateralParams`), and where the scenario "
        "ships the guard and the gain floor (`escape.guard`, `escape.min_gain`, "
        "`controller.params.EscapeParams`) the lateral escape with the thesis' trigger (4.4.1) and gain "
        "(4.2) as well (`escape: {guard: null, min_gain: null}`), and where it ships the fountain "
        "(`escape.fountain`, `controller.params.FountainParams`; (4.1) and lateral are then without it) "
        "the fountain with the startle read against the agent's velocity at the read instead of its "
        "low-passed velocity (`escape.fountain.against: flock`), and against the thesis' escape "
        "((4.1), (4.4.1), (4.2): "
        "`escape: {lateral: null, fountain: null, guard: null, min_gain: null}`), all else as shipped. "
        "Closest: each run's closest approach of any MAV to the predator, the minimum over the runs and "
        "the mean; contacts and splits count runs (splits: more than one group of r_B-linked MAVs).",
        "",
        "| case | sensing | direction | runs | closest [m] | mean closest [m] | t_r [s] (runs) "
        "| MAV-MAV | MAV-predator | splits |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    ship = {s: _shipped(s) for s in {r["scenario"] for r in ev["rows"]}}

    def direction(r: dict) -> str:
        shipped = r["predator_speed"] is None and r["variant"] == ship[r["scenario"]]
        return r["variant"] + (" (shipped)" if shipped else "")

    lines += [
        f"| {r['case']} | {r['sensing']} | {direction(r)} | {r['runs']} | {r['closest_min']:.2f} | "
        f"{r['closest_mean']:.2f} | {_f(r['t_r_mean'])} ({r['t_r_defined']}) | {r['mav_mav']} | "
        f"{r['mav_predator']} | {r['splits']} |"
        for r in ev["rows"]
    ]
    return lines + ["", f"![escape direction]({plots_prefix}bench_evasion.png)", ""]


def _swarm_section(sw: dict, study: dict | None, plots_prefix: str) -> list[str]:
    """bench_swarm: the large-swarm scenarios, and the swarm-size grid beside the study's."""
    lines = [
        "## Large swarms",
        "",
        f"`bench_swarm.py`, closed loop on a local Dask cluster, seeds from {sw['seeds_from']} "
        f"({sw['seeds']} per scenario, {sw['big_seeds']} of 1,000 MAVs; the tuner flew 1000-1001): "
        "`matlab-50` with the thesis' Table B.1 beside the presets tuned by `sim tune` "
        "(`controller.params`: the topological neighbourhood, the braking term and, for the `swarm-*` "
        "scenarios, the lateral escape). Contacts: "
        "runs with any (MAV pairs closer than two radii, MAVs caught, MAVs on an obstacle); closest pair "
        "and closest approach to the predator: the minimum over the runs and the mean of the run minima; "
        "splits: runs whose swarm fell into several r_B-linked groups. `matlab-50` has no noise: every "
        "seed flies the same run.",
        "",
        "| scenario | runs | with contact | MAV-MAV | caught | escape | closest pair [m] | closest to "
        "predator [m] | order | splits | t_r [s] (runs) | real time |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sw["scenarios"]:
        lines.append(
            f"| `{r['scenario']}` | {r['runs']} | {r['runs_with_contact']} | {r['mav_mav']} | "
            f"{r['mav_predator']} | {_f(r['escape_rate'], pct=True)} | {r['closest_pair_min']:.2f}, mean "
            f"{r['closest_pair_mean']:.2f} | {r['predator_min']:.2f}, mean {r['predator_mean']:.2f} | "
            f"{r['order_mean']:.2f} | {r['splits']} | {_f(r['t_r_mean'])} ({r['t_r_defined']}) | "
            f"{r['real_time_factor']:.1f}x |")
    thesis = {}
    if study:
        thesis = {r["swarm.count"]: r for r in study.get("beyond", {}).get("swarm_size", [])}
    lines += [
        "",
        f"Swarm size on the UVDAR sensor model (`four-uvdar-all-nocomm` with `params: swarm-uvdar`, "
        f"{sw['size_seeds']} seeds per size) beside the study's rows with the thesis' controller and rig "
        "(Table B.3, no braking, finite-difference velocities, two fisheyes; the study's seeds):",
        "",
        "| MAVs | closest pair [m], swarm-uvdar (closest run) | runs with contact | escape | closest pair "
        "[m], thesis | runs with a collision, thesis | escape, thesis |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sw["sizes"]:
        t = thesis.get(r["mavs"])
        th = (f"{_f(t['min_dist_agents']['mean'])} | {t['runs_with_collision']} / {t['runs']} | "
              f"{_f(t['escape_rate'], pct=True)}") if t else "– | – | –"
        lines.append(f"| {r['mavs']} | {r['closest_pair_mean']:.2f} ({r['closest_pair_min']:.2f}) | "
                     f"{r['runs_with_contact']} / {r['runs']} | {_f(r['escape_rate'], pct=True)} | {th} |")
    if sw.get("tunes"):
        lines += ["", "The tuners (`sim tune examples/tune-*.yaml`): cost of the best candidate so far per "
                      "generation, and of the best after the last one:", ""]
        lines += [f"- `{k}`: {len(t['generation'])} generations, cost {t['best_so_far'][0]:.2f} -> "
                  f"{t['best_so_far'][-1]:.2f}" for k, t in sw["tunes"].items()]
    return lines + ["", f"![large swarms]({plots_prefix}bench_swarm.png)", ""]


def report(out: Path, runs: list[dict], quick: bool, plots_prefix: str = "") -> str:
    lines = [
        "# Benchmarks",
        "",
        f"Regenerate: `python benchmarks/run_all.py {'--quick ' if quick else ''}--out DIR` "
        f"({'quick: fewer runs' if quick else 'full runs'}); each section names its own script.",
        "",
        *headline(out),
    ]
    m = None
    for r in runs:
        d = _load(out, r["name"])
        if d and "machine" in d:
            m = d["machine"]
            break
    if m:
        lines += [
            f"Machine: {m.get('processor')}, {m.get('cpus')} CPUs, {m.get('system')}; "
            f"Python {m.get('python')}, "
            f"numpy {m.get('numpy')}, OpenCV {m.get('opencv-python-headless')}, torch {m.get('torch')}, "
            f"onnxruntime {m.get('onnxruntime')}.",
            "",
        ]
    lines += ["| benchmark | command | exit | wall [s] |", "|---|---|---|---|"]
    lines += [
        f"| {r['name']} | `{r['command']}` | {r['returncode']} | {r['wall_s']:.0f} |"
        for r in runs
    ]
    lines.append("")

    study = _load(out, "bench_study")
    if study:
        n = len(study["seeds"])
        lines += [
            "## Chapter 5 side by side",
            "",
            f"Every scenario of Tables 5.1-5.12 and A.1-A.2 over {n} seeds: thesis value, then this "
            "project's mean [95 % interval]. t_e is undefined where nobody escapes (Boids alone); "
            "'runs' counts the seeds where the time is defined. Script: `bench_study.py`.",
            "",
        ]
        if study.get("kept"):
            lines += [f"Sections kept from an earlier run of the study (`--keep`), not measured by this one: "
                      f"{', '.join(study['kept'])}.", ""]
        lines += _chapter5_table(study["chapter5"])
        if study.get("chapter5_render"):
            lines += [
                "",
                f"The 4-MAV UVDAR tables again with full render sensing in the loop (their default: "
                f"rendered UV frames decoded by the pipeline at 60 Hz) and the thesis' escape, the "
                f"direction of (4.1), the trigger (4.4.1) and the gain (4.2) "
                f"(`escape: {{lateral: null, fountain: null, guard: null, min_gain: null}}`; "
                f"the section on the escape direction has both under render sensing), over "
                f"{len(study['chapter5_render_seeds'])} seeds:",
                "",
            ]
            lines += _chapter5_table(study["chapter5_render"])
        if study.get("chapter5_render_thesis"):
            lines += [
                "",
                "The same render runs with the thesis' forces and rig (`params_override: {braking: "
                "null}`, `uvdar_rig: left-right`; the 4-MAV UVDAR scenarios add, beyond the thesis, "
                "the braking term `controller.params.BrakingParams`, which pushes away a neighbour "
                "closed on faster than a 1 m/s^2 braking curve allows, and a third fisheye facing back):",
                "",
            ]
            lines += _chapter5_table(study["chapter5_render_thesis"])
        if study.get("obstacles"):
            lines += _obstacle_tables(study["obstacles"])
        lines += [
            "",
            "### The thesis' comparisons",
            "",
            "Two-sided Mann-Whitney U over the seeds (p < 0.05: the difference is unlikely to be chance).",
            "",
            "| question | A | B | A mean | B mean | thesis A | thesis B | p |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c in study["comparisons"]:
            lines.append(
                f"| {c['question']} | {c['a']} | {c['b']} | {_f(c['mean_a'])} | {_f(c['mean_b'])} | "
                f"{_f(c.get('thesis_a'), 3)} | {_f(c.get('thesis_b'), 3)} | {_p(c['p_mann_whitney'])} |"
            )
        lines += ["", "### Beyond the thesis", ""]
        for name, title in (
            ("comm_loss", "Communication loss"),
            ("predator_speed", "Predator speed"),
            ("swarm_size", "Swarm size with UVDAR (model) sensing, the thesis' controller and rig"),
            ("sensing_model_vs_render", "UVDAR sensor model against full render in the loop"),
            ("render_memory", "Render sensing without (0, the thesis) and with the neighbour memory [s]"),
            ("render_photometry", "Render sensing without (thesis) and with a brightness bound on range"),
            ("predator_cnn_vs_uvdar", "Predator detection: the CNN on RGB frames against its UVDAR code"),
        ):
            if name not in study["beyond"]:
                continue
            rows = study["beyond"][name]
            meta = study["beyond"][name + "_scenario"]
            key = next(
                k
                for k in rows[0]
                if k not in ("runs", "escape_rate", "runs_with_collision")
                and not isinstance(rows[0][k], dict)
            )
            metrics = [k for k in rows[0] if isinstance(rows[0][k], dict)]
            lines += [
                f"**{title}** (`{meta['scenario']}`, {len(meta['seeds'])} seeds):",
                "",
                f"| {key} | " + " | ".join(metrics) + " | escape rate | runs with a collision |",
                "|---" * (len(metrics) + 3) + "|",
            ]
            for r in rows:
                lines.append(
                    f"| {r[key]} | "
                    + " | ".join(_ci(r[k]) for k in metrics)
                    + f" | {_f(r['escape_rate'], pct=True)} | {r['runs_with_collision']} / {r['runs']} |"
                )
            lines.append("")
        lines += [f"![study]({plots_prefix}bench_study.png)", ""]

    tr = _load(out, "bench_tracking")
    if tr:
        fd, kf = tr["finite_difference"], tr["kalman"]
        lines += [
            "## Kalman-smoothed velocities against finite differences",
            "",
            f"`bench_tracking.py`: {tr['n_tracks']} flights of {tr['duration_s']:.0f} s "
            f"at {tr['rate_hz']:.0f} Hz, "
            f"{tr['mean_position_error_m']} m mean position error (the thesis' UVDAR figure).",
            "",
            "| | velocity RMSE [m/s] | false Passive triggers (4.8) | real escapes seen within 2 s |",
            "|---|---|---|---|",
            f"| finite differences (3.5), thesis | {fd['velocity_rmse_m_s']:.2f} | "
            f"{_f(fd['false_trigger_rate'], pct=True)} | "
            f"{_f(fd['escape_reaction']['seen_within_2s'], pct=True)} |",
            f"| Kalman (filterpy) | {kf['velocity_rmse_m_s']:.2f} | "
            f"{_f(kf['false_trigger_rate'], pct=True)} | "
            f"{_f(kf['escape_reaction']['seen_within_2s'], pct=True)} |",
            "",
        ]

    es = _load(out, "bench_escape")
    if es:
        lines += [
            "## Reading an escape without communication",
            "",
            "`bench_escape.py`, closed loop, seeds from "
            f"{es['seeds_from']} (states {es['seeds']['states']}, model {es['seeds']['model']}, "
            f"render {es['seeds']['render']} per row): MAVs that leave Normal mode without a predator, "
            "on the route scenarios (90 degree turns at 2 m/s, 60 s) and hovering (60 s), against "
            "t_r in Table 5.4 "
            "(states) or 5.8 (UVDAR, the active-mode LED code off), over each test's threshold. "
            "(4.8) with the hover gate of 0.2 m/s; t_r < 0 is an escape read before any MAV saw "
            "the predator. The states-sharing scenarios without communication fly the change test "
            "on the residual of the Boids prediction ('predicted') at 0.01, receiving states within "
            "20 m (`states_range`, for every states row here); the UVDAR ones the LED code. The "
            "change test on the recent mean ('change') is at its defaults at 0.02 (states) and at "
            "the setting of `four-uvdar-route-nocomm` at 0.5 (UVDAR).",
            "",
            "| sensing | test | threshold | false escapes, route | false escapes, hover | median t_r [s] "
            "| max t_r [s] | runs read | MAV-predator contacts |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {r['sensing']} | {r['test']} | {r['threshold']:g} | "
            f"{_f(r['false_escape_rate'], pct=True)} | {_f(r.get('false_escape_rate_hover'), pct=True)} | "
            f"{_f(r['t_r_median'])} | {_f(r['t_r_max'])} | "
            f"{_f(r['read'], pct=True)} | {r['mav_predator']} |"
            for r in es["rows"]
        ]
        lines += ["", f"![escape reading]({plots_prefix}bench_escape.png)", ""]

    ev = _load(out, "bench_evasion")
    if ev:
        lines += _evasion_section(ev, plots_prefix)

    sw = _load(out, "bench_swarm")
    if sw:
        lines += _swarm_section(sw, _load(out, "bench_study"), plots_prefix)

    uv = _load(out, "bench_uvdar")
    if uv:
        lines += [
            "## UVDAR perception",
            "",
            f"`bench_uvdar.py`: rendered flights decoded by the pipeline; the thesis reports "
            f"{uv.get('thesis_mean_error_m', 1.35)} m mean error in Gazebo and the real system ~15 m range.",
            "",
            "| renderer | detector | frames | identified <= 15 m | median rel. error 3-12 m | mean error [m] "
            "| active-code switch [frames] | frames/s (1 core) | naive OpenCV frames/s | speed / naive |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in uv["results"]:
            lines.append(
                f"| {r['renderer']} | {r['detector']} | {r['frames']} | "
                f"{_f(r['identification_rate_up_to_15m'], pct=True)} | "
                f"{_f(r['median_relative_error_3_12m'], pct=True)} | {_f(r['mean_error_m'])} | "
                f"{r['active_switch_frames']} | {r['fps_one_core']:.0f} | "
                f"{_f(r.get('naive_fps_one_core'), 0)} | {_f(r.get('speed_ratio_to_naive'))} |"
            )
        lines += ["", "The naive pipeline is threshold + `connectedComponentsWithStats` on the same frames "
                  "in the same process (no tracking, identification or pose); the ratio holds from one hour "
                  "of this VM to the next, the frames/s do not."]
        if uv.get("robustness"):
            lines += ["", "### Frames and recordings the renderers do not make as they are", "",
                      "The standard UVDAR simulation's frames of the same flight under each condition "
                      "(`synth_data.perturb`), decoded with the defaults. Coverage: the (frame, MAV) pairs "
                      "of the clean decode still decoded; wrong identity: rows whose code is not the one of "
                      "the MAV nearest the estimate.", "",
                      "| condition | frames | coverage | wrong identity | median rel. error 3-12 m "
                      "| lost / repeated reported | frames/s | speed / naive |",
                      "|---|---|---|---|---|---|---|---|"]
            lines += [f"| {r['condition']} | {r['frames']} | {_f(r['coverage'], pct=True)} | "
                      f"{_f(r['wrong_identity'], pct=True)} | "
                      f"{_f(r['median_relative_error_3_12m'], pct=True)} | "
                      f"{r['lost_reported']} / {r['repeated_reported']} | {r['fps_one_core']:.0f} | "
                      f"{_f(r['speed_ratio_to_naive'])} |" for r in uv["robustness"]]
        if uv.get("overlap"):
            lines += ["", "### Two MAVs on one bearing", "",
                      "A neighbour 5 m from the left camera and another 16 m behind it, drifting across the "
                      "image together, their LED clocks at other bits (analytic frames, the closed loop's "
                      "brightness bound): the far one's LEDs light spots a pixel from the near one's, in its "
                      "dark frames, and blend with them where both are lit. The near MAV's range error, by "
                      "tracker (`uvdar.track.TrackerParams`):", "",
                      "| tracker | near MAV decoded | median range error [m] | 95th percentile [m] "
                      "| > 1 m off | bound nearer than it is |", "|---|---|---|---|---|---|"]
            lines += [f"| {r['tracker']} | {_f(r['near_decoded'], pct=True)} | "
                      f"{r['median_range_error_m']:.2f} | {r['p95_range_error_m']:.2f} | "
                      f"{_f(r['off_by_1m'], pct=True)} | {_f(r['bound_too_near'], pct=True)} |"
                      for r in uv["overlap"]]
        if uv.get("worst_cases"):
            lines += ["", "Detection alone (`uvdar.detect.find_blobs`, defaults) on 752x480 frames built "
                      "to be expensive, best of the repeats on one core:", "",
                      "| frame | detection [ms] | naive OpenCV [ms] | markers |", "|---|---|---|---|"]
            lines += [f"| {r['frame']} | {r['detect_ms']:.3f} | {r['naive_ms']:.3f} | {r['markers']} |"
                      for r in uv["worst_cases"]]
        blobs = next((r for r in uv["results"] if r["detector"] == "blobs" and r.get("by_bearing")), None)
        if blobs:
            lines += ["", f"By the target's angle from the optical axis ({blobs['renderer']} frames, "
                      f"{blobs['detector']} detector):", "",
                      "| off-axis [deg] | estimates | median rel. position error "
                      "| median bearing error [deg] |",
                      "|---|---|---|---|"]
            lines += [f"| {r['off_axis_deg'][0]:.0f}-{r['off_axis_deg'][1]:.0f} | {r['n']} | "
                      f"{_f(r['median_relative_error'], pct=True)} | {r['median_bearing_error_deg']:.2f} |"
                      for r in blobs["by_bearing"]]
        lines += ["", f"![uvdar]({plots_prefix}bench_uvdar.png)", ""]

    det = _load(out, "bench_detector")
    if det:
        lines += [
            "## Predator detector",
            "",
            f"`bench_detector.py`: the bundled detector. First stage {det['parameters']:,} parameters, "
            f"trained on rendered frames on this machine's CPUs in "
            f"{det['training'].get('train_seconds', 0) / 60:.0f} min"
            + (f"; verifier {det['verifier']['parameters']:,} parameters, trained on "
               f"{det['verifier']['windows']:,} windows of composites and rendered frames in "
               f"{det['verifier']['train_seconds'] / 60:.0f} min" if det.get("verifier") else "")
            + ". 'test': new seeds of the rendered training families; "
            "'heldout': a drone family (octo) and a background family (mountains) never in training; "
            "'unseen': the generalisation test, its own drones (ducted quads), coast and mountain "
            "backgrounds, a quarter of the frames empty, no part of its generator in the training data. "
            "COCO AP by pycocotools; AP50 by box size (the square root of its area, px); recall and "
            f"false detections at the operating threshold `detect` writes at "
            f"({det.get('operating_threshold', 0.3):.2f}).",
            "",
            "| weights | split | frames | AP | AP50 | AP50 < 16 px | 16-32 | 32-96 | > 96 | >= 16 px | "
            "recall IoU 0.5, >= 16 px | false per empty frame | median range error <= 20 m, bounding "
            "radius (thesis) | same, apparent radius |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        tables = [("two stages (bundled)" if det.get("verifier") else "bundled", det)]
        if det.get("baseline"):
            base = det["baseline"]
            tables.append((base.get("label") or Path(base["weights"]).name, base))
        for label, table in tables:
            for split in ("test", "heldout", "unseen"):
                if split not in table:
                    continue
                s = table[split]
                c, o = s["coco"], s.get("operating", {})
                bins = ("<16", "16-32", "32-96", ">96", ">=16")
                sizes = " | ".join(_f(c.get(f"AP50_{b}"), 3) for b in bins)
                lines.append(
                    f"| {label} | {split} | {s['frames']} | {c['AP']:.3f} | {c['AP50']:.3f} | {sizes} | "
                    f"{_f(o.get('recall_iou50_16px'), 3)} | {_f(o.get('false_per_empty_frame'), 3)} | "
                    f"{_f(s['median_rel_range_error_upto_20m'], pct=True)} | "
                    f"{_f(s['median_rel_range_error_upto_20m_apparent_radius'], pct=True)} |"
                )
        if det.get("composites"):
            lines += [
                "",
                "Composites (`synth_data.randomise`) of drone sprites of a seed no training drew: drones "
                "of any colour and material with translucent rotors, 16-200 px, a quarter of the frames "
                "empty, over plain colours with blobs (the quick test a user makes) and over every "
                "background kind; at each detector's operating threshold:",
                "",
                "| detector | backgrounds | frames | AP50 | recall IoU 0.5 | false per empty frame |",
                "|---|---|---|---|---|---|",
            ]
            for label, table in tables:
                for style, r in (table.get("composites") or {}).items():
                    lines.append(f"| {label} | {style} | {r['frames']} | {r['AP50']:.3f} | "
                                 f"{r['recall_iou50']:.3f} at {r['threshold']:.2f} | "
                                 f"{r['false_per_empty_frame']:.3f} |")
        lines += [
            "",
            "Range error of the bounding-sphere localisation (3.6)-(3.8) by distance (test split; "
            "'true box': the formula on the exact box, the error of the method itself):",
            "",
            "| distance [m] | drones | recall | median rel. error | 90th pct | apparent radius | true box |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in det["test"]["by_distance"]:
            lines.append(
                f"| {r['distance_bin']} | {r['drones']} | {_f(r['recall'], pct=True)} | "
                f"{_f(r['median_rel_error'], pct=True)} | {_f(r['p90_rel_error'], pct=True)} | "
                f"{_f(r['median_rel_error_apparent'], pct=True)} | "
                f"{_f(r['median_rel_error_true_box'], pct=True)} |"
            )
        fps = det["frames_per_s_752x480"]
        lines += [
            "",
            f"Inference, 752x480, {det['threads']} threads: PyTorch {fps['pytorch']:.0f} frames/s, "
            f"onnxruntime {fps['onnxruntime']:.0f} frames/s "
            + (f"(the network alone, same run: {fps['pytorch_one_stage']:.0f} and "
               f"{fps['onnxruntime_one_stage']:.0f}; " if "pytorch_one_stage" in fps else "(")
            + f"the first stage's outputs agree to {det['onnx_max_abs_diff']:.1e}).",
            "",
            f"![detector]({plots_prefix}bench_detector.png)",
            "",
        ]

    rd, sm = _load(out, "bench_render"), _load(out, "bench_sim")
    lines += ["## Speed", ""]
    if rd:
        lines += [
            f"Rendering (`bench_render.py`, one core, 752x480): analytic {rd['analytic_all_lit']['fps']:.0f} "
            f"frames/s with every LED lit, {rd['analytic_manchester']['fps']:.0f} with Manchester codes; "
            f"pyrender {rd['pyrender']['fps']:.1f} frames/s.",
            "",
        ]
    if uv:
        lines += ["Decoding: see the UVDAR table (frames/s on one core).", ""]
    if det:
        lines += [
            f"Detection: {det['frames_per_s_752x480']['pytorch']:.0f} frames/s (PyTorch), "
            f"{det['frames_per_s_752x480']['onnxruntime']:.0f} (onnxruntime).",
            "",
        ]
    if sm:
        lines += [
            "Simulation (`bench_sim.py`): real time factor against swarm size (states sharing):",
            "",
            "| MAVs | real time factor |",
            "|---|---|",
        ]
        lines += [f"| {r['mavs']} | {r['real_time_factor']:.1f} |" for r in sm["scaling"]]
        lines += [
            "",
            *([f"Against VMAS {sm['vmas_flocking_50']['version']} (its `flocking` scenario, 50 agents, "
               f"one environment on one thread, world step {sm['vmas_flocking_50']['world_dt_s']:g} s) "
               f"in the same process: VMAS {sm['vmas_flocking_50']['real_time_factor']:.2f}x real time; "
               + "; ".join(f"`sim run {r['scenario']}` (run, log and metrics) {r['real_time_factor']:.0f}x, "
                           f"{sm['vs_vmas'][r['scenario']]:.0f}x VMAS" for r in sm["as_a_user_runs_it"])
               + ". The topological neighbourhood (`swarm-states`) costs "
               + ", ".join(f"{1e6 * r['s_per_mav_step']:.0f} us per MAV-step at {r['mavs']}"
                           for r in sm["topological_scaling"])
               + f" MAVs ({sm['topological_cost_ratio_1000_vs_50']:.2f}x).", ""]
              if sm.get("vmas_flocking_50") else []),
            f"matlab-50: {sm['matlab_50']['real_time_factor']:.0f}x; four-uvdar-one-nocomm: "
            f"{sm['four_uvdar_one_nocomm_model']['real_time_factor']:.0f}x with the sensor model, "
            f"{sm['four_uvdar_one_nocomm_render']['real_time_factor']:.2f}x with render sensing"
            + (f" ({sm['four_uvdar_one_nocomm_render_two_cameras']['real_time_factor']:.2f}x with the "
               "thesis' two fisheyes)" if "four_uvdar_one_nocomm_render_two_cameras" in sm else "")
            + " (one core).",
            "",
        ]
        dense = {r["mavs"]: r for r in sm.get("render_scaling_dense", [])}
        alone = {r["mavs"]: r for r in sm.get("render_scaling_one_by_one", [])}
        if "naive_fps_one_core" in sm:
            lines += [f"Render sensing with sparse frames (the lit blocks over the analytic background, "
                      f"decoded without a full-frame pass, every camera of every MAV rendered in passes "
                      f"over many cameras: what the closed loop flies) beside the same frames rendered "
                      f"camera by camera and dense frames (every pixel rendered and decoded), in the same "
                      f"run; the naive OpenCV pipeline "
                      f"did {sm['naive_fps_one_core']:.0f} frames/s on one rendered frame in it (the "
                      f"targets hold at 500).", ""]
        if "render_setup_once_s" in sm:
            lines += [f"Setup: building the renderers and decoders of every camera of every MAV "
                      f"(the column), after what all runs of a process share and make once, the "
                      f"photometric calibration and the spot-spread table: "
                      f"{sm['render_setup_once_s']:.1f} s.", ""]
        lines += [
            "| render sensing, MAVs | real time factor | ms per camera frame | render [s] | decode [s] | "
            "control and rest [s] | setup [s] | camera by camera: real time factor | dense frames: real time "
            "factor | many cameras / camera by camera | sparse / dense |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {r['mavs']} | {r['real_time_factor']:.2f} | {_f(r.get('ms_per_camera_frame'))} | "
            f"{r['render_s']:.1f} | {r['decode_s']:.1f} | {r['control_and_rest_s']:.1f} | "
            f"{_f(r.get('setup_s'))} | {_f(alone.get(r['mavs'], {}).get('real_time_factor'))} | "
            f"{_f(dense.get(r['mavs'], {}).get('real_time_factor'))} | {_f(r.get('speed_vs_one_by_one'))} | "
            f"{_f(r.get('speed_vs_dense'))} |"
            for r in sm["render_scaling"]
        ]
        if "cnn_predator" in sm:
            c = sm["cnn_predator"]
            lines += ["", f"CNN predator sensing (`four-uvdar-one-nocomm`, the neighbours from the sensor "
                          f"model, {c['simulated_s']:g} s, one core): {c['real_time_factor']:.2f}x real "
                          f"time; {c['frames']} RGB frames rendered in {c['render_s']:.1f} s and detected in "
                          f"{c['detect_s']:.1f} s, the rest {c['rest_s']:.1f} s"
                          + (f"; set-up (the detector traced) {c['setup_s']:.1f} s" if "setup_s" in c else "")
                          + "."]
            if "cnn_predator_per_frame_scene" in sm:
                o = sm["cnn_predator_per_frame_scene"]
                lines[-1] += (
                    " Each camera keeps its background and sensor settings, and a frame renders the drone's "
                    "window and runs the sensor there (`sim.sensing_cnn.CnnPredatorSensing.windowed`); "
                    "with a new background and settings and the sensor over the whole frame in every frame, "
                    f"in the same run: {o['real_time_factor']:.2f}x, rendering {o['render_s']:.1f} s, "
                    f"detection {o['detect_s']:.1f} s "
                    f"(kept: {c['real_time_factor'] / o['real_time_factor']:.2f}x faster).")
        lines.append("")
    discussion = HERE / "discussion.md"  # the honest discussion, written against the last full run
    if discussion.is_file():
        lines += ["", discussion.read_text().strip()]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames, flights and seeds")
    ap.add_argument("--out", type=Path, required=True, help="folder for the JSON results and the report")
    ap.add_argument(
        "--only", nargs="*", choices=sorted(BENCHES), help="run only these (the report uses all found)"
    )
    ap.add_argument("--docs", action="store_true", help="also write BENCHMARKS.md and docs/benchmarks/")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    runs_file = args.out / "runs.json"
    previous = {r["name"]: r for r in json.loads(runs_file.read_text())} if runs_file.is_file() else {}
    for name in args.only or list(BENCHES):
        r = run(name, args.out, args.quick)
        previous[name] = r
        print(f"{name}: exit {r['returncode']} in {r['wall_s']:.0f} s", flush=True)
    runs = [previous[n] for n in BENCHES if n in previous]
    runs_file.write_text(json.dumps(runs, indent=2) + "\n")
    (args.out / "BENCHMARKS.md").write_text(report(args.out, runs, args.quick))
    print(f"wrote {args.out / 'BENCHMARKS.md'}")
    if args.docs:
        docs = REPO / "docs" / "benchmarks"
        docs.mkdir(parents=True, exist_ok=True)
        for png in args.out.glob("*.png"):
            shutil.copy(png, docs / png.name)
        (REPO / "BENCHMARKS.md").write_text(report(args.out, runs, args.quick, "docs/benchmarks/"))
        print(f"wrote {REPO / 'BENCHMARKS.md'} and {docs}")
    return 0 if all(r["returncode"] == 0 for r in runs) else 1


if __name__ == "__main__":
    raise SystemExit(main())
