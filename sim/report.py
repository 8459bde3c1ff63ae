"""Run outputs: metrics.json, log.parquet, thesis-style plots, report.md."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from controller.swarm import MODES
from sim.engine import SimResult

# Thesis Tables 5.1-5.12 (reference/thesis_tables.md): t_s, t_d, t_e, t_r in seconds.
THESIS_RESULTS = {
    "5.1": (13.308, 13.352, 13.652, 0.300), "5.2": (11.900, 11.930, 12.852, 0.922),
    "5.3": (11.585, 11.700, 11.900, 0.200), "5.4": (10.888, 10.918, 11.852, 0.934),
    "5.5": (20.700, 21.600, 21.752, 0.152), "5.6": (23.168, 23.416, 24.400, 0.984),
    "5.7": (18.522, 26.400, 26.500, 0.100), "5.8": (38.180, 48.316, 49.248, 0.932),
    "A.1": (18.860, 22.800, 22.948, 0.148), "A.2": (29.828, 35.316, 36.352, 1.036),
    "5.9": (9.496, 14.324, None, 4.828), "5.10": (6.760, 10.048, None, 3.288),
    "5.11": (11.352, 14.268, None, 2.916), "5.12": (8.640, 12.688, None, 4.048),
}


def log_frame(result: SimResult) -> pd.DataFrame:
    """The run in long format: one row per vehicle per control step (predator: mav = -1)."""
    log = result.log
    t_count, n = log.mode.shape
    t = np.repeat(log.t, n)
    mav = np.tile(np.arange(n), t_count)
    pos = log.position.reshape(-1, 3)
    vel = log.velocity.reshape(-1, 3)
    swarm = pd.DataFrame({
        "t": t, "mav": mav, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
        "vx": vel[:, 0], "vy": vel[:, 1], "vz": vel[:, 2],
        "mode": pd.Categorical([MODES[m].value for m in log.mode.ravel()],
                               categories=[m.value for m in MODES]),
        "flying": log.flying.ravel(),
    })
    predator = pd.DataFrame({
        "t": log.t, "mav": -1, "x": log.predator[:, 0], "y": log.predator[:, 1], "z": log.predator[:, 2],
        "vx": log.predator_velocity[:, 0], "vy": log.predator_velocity[:, 1],
        "vz": log.predator_velocity[:, 2],
        "mode": pd.Categorical(["predator"] * t_count, categories=[m.value for m in MODES] + ["predator"]),
        "flying": True,
    })
    swarm["mode"] = swarm["mode"].cat.add_categories(["predator"])
    return pd.concat([swarm, predator], ignore_index=True)


def _finish(fig, ax, title: str, path: Path, files: list[Path], ylabel: str = "d [m]") -> None:
    """Label a time plot, save it to ``path`` and remember it in ``files``."""
    import matplotlib.pyplot as plt

    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)


MODE_COLOURS = {0: "tab:blue", 1: "tab:red", 2: "tab:orange"}  # Normal, Active, Passive


def _positions_plot(result: SimResult, metrics: dict, path: Path, plt) -> Path:
    """Top view of the paths coloured by escape mode, MAV ids at the start, the predator's path,
    where each MAV was at the first detection (t_d); beside it, each MAV's mode over time."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    log = result.log
    t = log.t
    n = log.position.shape[1]
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1.2, 1]})
    ax = axes[0]
    for x, y, r, *_ in result.obstacles.cylinders:
        ax.add_patch(plt.Circle((x, y), r, color="0.6"))
    for x0, y0, _, x1, y1, _ in result.obstacles.boxes:
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.6"))
    xy = log.position[:, :, :2]
    segments = np.stack([xy[:-1], xy[1:]], axis=2).transpose(1, 0, 2, 3).reshape(-1, 2, 2)
    modes = log.mode[1:].T.reshape(-1)
    palette = np.array(list(MODE_COLOURS.values()))
    ax.add_collection(LineCollection(segments, colors=palette[modes], lw=1.2))
    for i in range(n):
        ax.plot(*xy[0, i], "k.", ms=4)
        if n <= 30:
            ax.annotate(str(i), xy[0, i], fontsize=8, xytext=(3, 3), textcoords="offset points")
    handles = [Line2D([], [], color=c, label=m) for c, m in zip(MODE_COLOURS.values(),
                                                               ("Normal", "Active", "Passive"))]
    t_d = metrics.get("t_d")
    if result.scenario.has_predator:
        ax.plot(log.predator[:, 0], log.predator[:, 1], "k--", lw=1.2)
        ax.plot(*log.predator[-1, :2], "k>", ms=6)
        handles.append(Line2D([], [], color="k", ls="--", label="predator"))
        if t_d is not None:
            k = int(np.searchsorted(t, t_d))
            ax.plot(xy[k, :, 0], xy[k, :, 1], "o", mfc="none", mec="k", ms=7)
            ax.plot(*log.predator[k, :2], "kx", ms=8)
            handles.append(Line2D([], [], marker="o", mfc="none", mec="k", ls="",
                                  label=f"MAVs and predator (x) at t_d = {t_d:.1f} s"))
    ax.autoscale()
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{result.scenario.name}: paths by escape mode (top view)")
    ax.legend(handles=handles, loc="best", fontsize=8)
    ax = axes[1]
    from matplotlib.colors import ListedColormap

    ax.imshow(log.mode.T, aspect="auto", interpolation="nearest", origin="lower",
              cmap=ListedColormap(palette.tolist()), vmin=-0.5, vmax=2.5,
              extent=(t[0], t[-1], -0.5, n - 0.5))
    for key, colour in (("t_s", "tab:green"), ("t_d", "k"), ("t_e", "tab:purple")):
        if metrics.get(key) is not None:
            ax.axvline(metrics[key], color=colour, lw=1, label=f"{key} {metrics[key]:.1f} s")
    if n <= 30:
        ax.set_yticks(range(n))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("MAV")
    ax.set_title("escape mode (blue Normal, red Active, orange Passive)")
    if any(metrics.get(k) is not None for k in ("t_s", "t_d", "t_e")):
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plots(result: SimResult, metrics: dict, out: Path) -> list[Path]:
    """Thesis-style figures: positions, distances to the predator, between MAVs, to obstacles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim import world as wl

    log = result.log
    t = log.t
    name = result.scenario.name
    files = [_positions_plot(result, metrics, out / "positions.png", plt)]

    if result.scenario.has_predator:
        d = np.linalg.norm(log.position - log.predator[:, None, :], axis=2)
        d = np.where(log.flying, d, np.nan)
        fig, ax = plt.subplots(figsize=(10, 4.5))
        ax.plot(t, d, lw=0.8, alpha=0.6)
        ax.plot(t, np.nanmin(d, axis=1), "k", lw=2, label="min")
        ax.plot(t, np.nanmean(d, axis=1), "k--", lw=1.5, label="mean")
        esc = result.scenario.params.escape
        if esc is not None:
            ax.axhline(esc.d_e1, color="r", lw=0.8, ls=":", label="d_E1")
            ax.axhline(esc.d_e2, color="m", lw=0.8, ls=":", label="d_E2")
        for key, colour in (("t_s", "tab:orange"), ("t_d", "tab:red"), ("t_e", "tab:green")):
            if metrics.get(key) is not None:
                ax.axvline(metrics[key], color=colour, lw=1, label=key)
        ax.set_ylim(0, min(60, np.nanmax(d) * 1.05 if np.isfinite(np.nanmax(d)) else 60))
        ax.legend(ncol=4, fontsize=8)
        _finish(fig, ax, f"{name}: distance of each MAV to the predator", out / "predator_distance.png",
                files)

    n = log.position.shape[1]
    if n > 1:
        iu = np.triu_indices(n, 1)
        dd = np.linalg.norm(log.position[:, :, None] - log.position[:, None], axis=3)[:, iu[0], iu[1]]
        dd = np.where(log.flying[:, iu[0]] & log.flying[:, iu[1]], dd, np.nan)
        fig, ax = plt.subplots(figsize=(10, 4.5))
        if dd.shape[1] <= 300:
            ax.plot(t, dd, lw=0.5, alpha=0.4)
        ax.plot(t, np.nanmin(dd, axis=1), "k", lw=2, label="min")
        ax.axhline(2 * result.scenario.spec.swarm.limits.radius, color="r", ls=":", label="collision")
        ax.set_ylim(0, min(30, np.nanmax(dd)))
        ax.legend()
        _finish(fig, ax, f"{name}: distances between MAVs", out / "agent_distance.png", files)

    if len(result.obstacles.cylinders) or len(result.obstacles.boxes):
        do = wl.surface_distance(log.position.reshape(-1, 3), result.obstacles).reshape(log.flying.shape)
        fig, ax = plt.subplots(figsize=(10, 4.5))
        ax.plot(t, np.where(log.flying, do, np.nan), lw=0.8, alpha=0.6)
        ax.plot(t, np.nanmin(np.where(log.flying, do, np.nan), axis=1), "k", lw=2, label="min")
        ax.set_ylim(0, 20)
        ax.legend()
        _finish(fig, ax, f"{name}: distance of each MAV to the nearest obstacle",
                out / "obstacle_distance.png", files)
    return files


def write_outputs(result: SimResult, metrics: dict, out_dir: str | Path,
                  with_plots: bool = True) -> list[Path]:
    """metrics.json, log.parquet and the plots; metrics.json is written last (its presence
    marks a complete run)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").unlink(missing_ok=True)
    files = []
    log_frame(result).to_parquet(out / "log.parquet", index=False)
    files.append(out / "log.parquet")
    if with_plots:
        files += plots(result, metrics, out)
    tmp = out / "metrics.json.partial"
    tmp.write_text(json.dumps(metrics, indent=2) + "\n")
    tmp.replace(out / "metrics.json")
    files.append(out / "metrics.json")
    return files


def report_markdown(result: SimResult, metrics: dict, files: list[Path]) -> str:
    """A short report of one run beside the thesis' numbers for the same table."""
    sc = result.scenario
    ref = THESIS_RESULTS.get(sc.spec.table)

    def fmt(x):
        return "–" if x is None else f"{x:.3f}" if isinstance(x, float) else str(x)

    lines = [f"# {sc.name}", "", sc.spec.description, "",
             "| metric | this run | thesis |", "|---|---|---|"]
    for k, key in enumerate(("t_s", "t_d", "t_e", "t_r")):
        lines.append(f"| {key} [s] | {fmt(metrics[key])} | {fmt(ref[k]) if ref else '–'} |")
    for key in ("min_dist_predator", "min_dist_agents", "min_dist_obstacles", "escaped", "real_time_factor"):
        lines.append(f"| {key} | {fmt(metrics[key])} | |")
    c = metrics["collisions"]
    lines.append(f"| collisions MAV-MAV / MAV-predator / MAV-obstacle | {c['mav_mav']} / "
                 f"{c['mav_predator']} / {c['mav_obstacle']} | |")
    lines += ["", f"Seed {result.seed}; thesis table {sc.spec.table or '–'}.", ""]
    lines += [f"![{p.stem}]({p.name})" for p in files if p.suffix == ".png"]
    return "\n".join(lines) + "\n"
