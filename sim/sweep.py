"""Monte Carlo sweeps: scenarios x seeds x parameter grids, run on a Dask cluster.

A sweep file (YAML) names the scenarios, the seeds and a grid of overrides:

```yaml
scenarios: [six-states-all-comm, six-states-all-nocomm]
seeds: {start: 0, count: 20}          # or a list: [0, 1, 2]
grid:                                  # dotted keys into the scenario file
  comm.loss: [0.0, 0.2]
  params_override.escape.k_e: [5.0, 7.0]
```

Every run's metrics land in ``DIR/runs/<key>.json`` as soon as it ends, so an
interrupted sweep resumes where it stopped; ``DIR/results.parquet`` gathers them and
``DIR/summary.csv`` holds the mean and a 95 % interval of each metric per scenario and
grid point.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from pydantic import Field

from sim.scenario import BUILTIN_DIR, builtin_scenarios
from synth_data.spec import Strict, read_spec

METRICS = ("t_s", "t_d", "t_e", "t_r", "min_dist_predator", "min_dist_agents", "min_dist_obstacles",
           "order_mean", "groups_max", "false_escapes", "real_time_factor")


class SeedRange(Strict):
    start: int = 0
    count: int = Field(ge=1)


class SweepSpec(Strict):
    scenarios: list[str] = Field(min_length=1)
    seeds: list[int] | SeedRange = [0]
    grid: dict[str, list[Any]] = {}


@dataclass(frozen=True)
class Task:
    """One run of a sweep."""

    scenario: str  # built-in name or file path
    seed: int
    overrides: tuple[tuple[str, Any], ...]

    @property
    def key(self) -> str:
        text = json.dumps([self.scenario, self.seed, list(self.overrides)], sort_keys=True, default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


def seed_list(seeds: list[int] | SeedRange) -> list[int]:
    """The seeds a file's ``seeds`` key names: a list as it is, or a range."""
    return list(range(seeds.start, seeds.start + seeds.count)) if isinstance(seeds, SeedRange) else seeds


def resolve_scenarios(names: list[str], path: Path) -> list[str]:
    """Built-in names as they are, files relative to the file ``path`` that names them."""
    scenarios = []
    for name in names:
        if name in builtin_scenarios():
            scenarios.append(name)
            continue
        candidate = Path(name) if Path(name).is_absolute() else path.parent / name
        if not candidate.is_file():
            raise ValueError(f"{path}: scenario '{name}' is neither built in nor a file")
        scenarios.append(str(candidate))
    return scenarios


def load_sweep(path: str | Path) -> list[Task]:
    """The tasks of a sweep file; ValueError naming the file and key."""
    p = Path(path)
    spec = read_spec(p, SweepSpec, "sweep file")
    scenarios = resolve_scenarios(spec.scenarios, p)
    seeds = seed_list(spec.seeds)
    keys = sorted(spec.grid)
    combos = list(itertools.product(*(spec.grid[k] for k in keys))) if keys else [()]
    tasks = []
    for scenario in scenarios:
        for combo in combos:
            for seed in seeds:
                tasks.append(Task(scenario, seed, tuple(zip(keys, combo))))
    return tasks


def _set(data: dict, dotted: str, value: Any) -> None:
    node = data
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ValueError(f"grid key '{dotted}': '{part}' is not a section")
    node[parts[-1]] = value


def run_task(task: Task) -> dict:
    """Run one task and return its metrics row (runs in a Dask worker)."""
    from sim.engine import Simulation
    from sim.metrics import compute
    from sim.scenario import parse

    builtin = task.scenario in builtin_scenarios()
    path = BUILTIN_DIR / f"{task.scenario}.yaml" if builtin else Path(task.scenario)
    data = yaml.safe_load(path.read_text())
    for key, value in task.overrides:
        _set(data, key, value)
    metrics = compute(Simulation(parse(data, path), seed=task.seed).run())
    row = {"key": task.key, "scenario": data["name"], "seed": task.seed,
           **{f"grid.{k}": v for k, v in task.overrides}}
    row.update({k: metrics[k] for k in METRICS})
    row.update({f"collisions.{k}": v for k, v in metrics["collisions"].items()})
    row["escaped"] = metrics["escaped"]
    return row


def summarise(results: pd.DataFrame) -> pd.DataFrame:
    """Mean and 95 % interval (normal approximation) per scenario and grid point."""
    group = ["scenario"] + [c for c in results.columns if c.startswith("grid.")]
    numeric = [m for m in METRICS if m in results] + [c for c in results if c.startswith("collisions.")]
    rows = []
    for keys, g in results.groupby(group, dropna=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        row = dict(zip(group, keys))
        row["runs"] = len(g)
        row["escaped_rate"] = float(g["escaped"].mean())
        for m in numeric:
            v = pd.to_numeric(g[m], errors="coerce").dropna()
            row[f"{m}.mean"] = float(v.mean()) if len(v) else np.nan
            half = 1.96 * float(v.std(ddof=1)) / np.sqrt(len(v)) if len(v) > 1 else np.nan
            row[f"{m}.ci95"] = half
        rows.append(row)
    return pd.DataFrame(rows)


def dask_results(fn: Callable[[Any], Any], items: list, keys: list[str], scheduler: str | None = None,
                 workers: int = 2, progress: bool = True, desc: str = "tasks", total: int | None = None
                 ) -> Iterator[Any]:
    """``fn(item)`` for every item on a Dask cluster (a local one of ``workers`` single-thread
    processes unless ``scheduler`` names one), yielded as they finish, with a progress bar
    over ``total`` (default: the items; more when some were done before)."""
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    total = len(items) if total is None else total
    if not items:
        return
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
    client = Client(scheduler if scheduler is not None else cluster)
    try:
        futures = [client.submit(fn, item, key=key, pure=False) for item, key in zip(items, keys)]
        with tqdm(total=total, initial=total - len(items), desc=desc, unit="task",
                  disable=not progress) as bar:
            for fut in as_completed(futures):
                yield fut.result()
                bar.update(1)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _grid_as_text(results: pd.DataFrame) -> pd.DataFrame:
    """Grid values that are mappings or lists (``params_override.braking: {}``) as JSON text:
    Parquet cannot store an empty struct, and a table groups by hashable cells."""
    for col in [c for c in results.columns if c.startswith("grid.")]:
        if results[col].map(lambda v: isinstance(v, (dict, list))).any():
            results[col] = results[col].map(lambda v: json.dumps(v, sort_keys=True)
                                            if isinstance(v, (dict, list)) else v)
    return results


def run_cached(tasks: list[Task], runs: Path, scheduler: str | None, workers: int, progress: bool,
               desc: str) -> dict[str, dict]:
    """Every task's metrics row by key: the ones in ``runs/<key>.json`` from before, the others
    run on a Dask cluster and written there as each ends (so that an interruption loses none)."""
    runs.mkdir(parents=True, exist_ok=True)
    todo = [t for t in tasks if not (runs / f"{t.key}.json").exists()]
    for row in dask_results(run_task, todo, [f"run-{t.key}" for t in todo], scheduler, workers, progress,
                            desc=desc, total=len(tasks)):
        tmp = runs / f"{row['key']}.json.partial"
        tmp.write_text(json.dumps(row, default=float) + "\n")
        tmp.replace(runs / f"{row['key']}.json")
    return {t.key: json.loads((runs / f"{t.key}.json").read_text()) for t in tasks}


def run_sweep(tasks: list[Task], out_dir: str | Path, scheduler: str | None = None,
              workers: int = 2, progress: bool = True) -> pd.DataFrame:
    """Run the tasks not done yet on a Dask cluster (a local one unless ``scheduler`` names
    one), then gather every run of ``out_dir`` into results.parquet and summary.csv."""
    out = Path(out_dir)
    rows = run_cached(tasks, out / "runs", scheduler, workers, progress, "sweep")
    results = _grid_as_text(pd.DataFrame(sorted(rows.values(), key=lambda r: r["key"])))
    results.to_parquet(out / "results.parquet", index=False)
    summarise(results).to_csv(out / "summary.csv", index=False)
    return results
