"""Parameter tuning: CMA-ES over the controller's parameters, each candidate flown over
scenarios x seeds on a Dask cluster (``uvdar-escape sim tune SPEC.yaml``).

The thesis tuned its tables by hand for 4-6 MAVs in Gazebo and 50 in Matlab; the flocks that
flew best outdoors (Vasarhelyi et al., Science Robotics 3(20), 2018: 30 drones) came from an
evolutionary optimisation in simulation with a fitness of safety, order and speed. A tune file
(YAML) names the scenarios, the seeds, the parameters with their ranges and the budget:

```yaml
scenarios: [swarm-100-states]
seeds: {start: 1000, count: 2}         # or a list
parameters:                            # dotted keys into the scenario file: [low, high(, start)]
  params_override.normal.separation.k_2s: [0.5, 4.0, 1.45]
  params_override.braking.gain: [0.2, 3.0]
generations: 8
population: 8                          # candidates per generation (CMA-ES lambda)
sigma: 0.25                            # initial step, a fraction of each parameter's range
seed: 0
pair_target: 1.5                       # m, the closest MAV pair the fitness asks for
```

CMA-ES (Hansen, the ``cma`` package) searches the unit cube that maps linearly onto the
ranges (start: the given values, else the middle). A candidate's cost (lower is better) is
the mean over its runs of, in decreasing weight: contacts (100 per contact: a MAV pair that
met, a MAV the predator caught or one that hit an obstacle), the closest pair's shortfall
below ``pair_target`` (10 per m), a caught swarm (10), disorder (1 - the mean order
parameter, which is 1 when all MAVs fly one heading) and the reaction time (0.1 per s of t_r;
10 s when undefined). Every run's metrics land in ``DIR/runs/<key>.json`` as it ends, the
optimiser's state in ``DIR/state.pkl`` after each ``ask`` and ``tell``: an interrupted tune
resumes where it stopped, with the same candidates, and a larger ``generations`` continues a
finished one. ``DIR/candidates.csv`` lists every candidate with its cost, ``DIR/progress.csv``
and ``DIR/progress.png`` the cost per generation (rewritten after each), and
``DIR/best.yaml`` the best candidate as scenario keys.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from pydantic import Field, field_validator

from sim.sweep import SeedRange, Task, resolve_scenarios, run_cached, seed_list
from synth_data.spec import Strict, read_spec

CONTACT_COST = 100.0  # per MAV in contact
PAIR_COST = 10.0  # per m of closest pair below the target
CAUGHT_COST = 10.0  # per run in which the predator caught a MAV
DISORDER_COST = 1.0  # per unit of 1 - order
REACTION_COST = 0.1  # per s of t_r
UNDEFINED_T_R = 10.0  # s, the t_r charged when not every MAV escaped


class TuneSpec(Strict):
    scenarios: list[str] = Field(min_length=1)
    seeds: list[int] | SeedRange = [0]
    parameters: dict[str, list[float]] = Field(min_length=1)
    generations: int = Field(10, ge=1)
    population: int = Field(8, ge=2)
    sigma: float = Field(0.25, gt=0, le=1)
    seed: int = Field(0, ge=0)
    pair_target: float = Field(1.5, gt=0)
    integers: list[str] = []  # parameters rounded to whole numbers (e.g. neighbourhood.k)

    @field_validator("parameters")
    @classmethod
    def _ranges(cls, value: dict[str, list[float]]) -> dict[str, list[float]]:
        for key, r in value.items():
            if len(r) not in (2, 3):
                raise ValueError(f"{key}: give [low, high] or [low, high, start]")
            if not r[0] < r[1]:
                raise ValueError(f"{key}: low {r[0]} must be below high {r[1]}")
            if len(r) == 3 and not r[0] <= r[2] <= r[1]:
                raise ValueError(f"{key}: start {r[2]} is outside [{r[0]}, {r[1]}]")
        return value

    @field_validator("integers")
    @classmethod
    def _known(cls, value: list[str], info) -> list[str]:
        unknown = [k for k in value if k not in info.data.get("parameters", {})]
        if unknown:
            raise ValueError(f"'{unknown[0]}' is not among the parameters")
        return value


@dataclass(frozen=True)
class Tune:
    """A loaded tune file: its spec, scenario paths or names, and seeds."""

    spec: TuneSpec
    scenarios: list[str]
    seeds: list[int]

    @property
    def keys(self) -> list[str]:
        return list(self.spec.parameters)

    def values(self, u: np.ndarray) -> dict[str, float]:
        """Parameter values of a point ``u`` of the unit cube."""
        out: dict[str, float] = {}
        for x, (key, r) in zip(np.clip(u, 0.0, 1.0), self.spec.parameters.items()):
            value = float(r[0] + x * (r[1] - r[0]))
            out[key] = int(round(value)) if key in self.spec.integers else value
        return out

    def start(self) -> np.ndarray:
        return np.array([(r[2] - r[0]) / (r[1] - r[0]) if len(r) == 3 else 0.5
                         for r in self.spec.parameters.values()])

    def tasks(self, values: dict[str, float]) -> list[Task]:
        overrides = tuple(sorted(values.items()))
        return [Task(s, seed, overrides) for s in self.scenarios for seed in self.seeds]


def load_tune(path: str | Path) -> Tune:
    """A tune file; ValueError naming the file and the key that is wrong."""
    p = Path(path)
    spec = read_spec(p, TuneSpec, "tune file")
    return Tune(spec, resolve_scenarios(spec.scenarios, p), seed_list(spec.seeds))


def run_cost(row: dict[str, Any], pair_target: float, duration_t_r: float = UNDEFINED_T_R) -> float:
    """The cost of one run's metrics row (``sim.sweep.run_task``); lower is better."""
    contacts = sum(row[f"collisions.{k}"] for k in ("mav_mav", "mav_predator", "mav_obstacle"))
    pair = row["min_dist_agents"] if row["min_dist_agents"] is not None else np.inf
    order = row["order_mean"] if row["order_mean"] is not None else 0.0
    t_r = row["t_r"] if row["t_r"] is not None else duration_t_r
    return float(CONTACT_COST * contacts + PAIR_COST * max(0.0, pair_target - pair)
                 + CAUGHT_COST * (not row["escaped"]) + DISORDER_COST * (1.0 - order)
                 + REACTION_COST * max(t_r, 0.0))


def _nested(values: dict[str, float]) -> dict[str, Any]:
    """Dotted keys as the nested mapping of a scenario file."""
    out: dict[str, Any] = {}
    for key, v in values.items():
        node = out
        *head, last = key.split(".")
        for part in head:
            node = node.setdefault(part, {})
        node[last] = v
    return out


class _Normal:
    """CMA-ES's normal samples from a seeded generator that is saved with the optimiser (the
    package's default draws from numpy's global one, which a resumed tune would not restore)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


def _save(path: Path, state: dict) -> None:
    tmp = path.with_suffix(".partial")
    tmp.write_bytes(pickle.dumps(state))
    tmp.replace(path)


def run_tune(tune: Tune, out_dir: str | Path, scheduler: str | None = None, workers: int = 2,
             progress: bool = True) -> pd.DataFrame:
    """Run (or resume) the tune into ``out_dir``; returns the progress table (one row per
    generation: best and median cost, the best candidate so far)."""
    import cma

    out = Path(out_dir)
    runs = out / "runs"
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / "state.pkl"
    # A budget of more generations continues a tune; any other change starts another one.
    fingerprint = json.dumps([tune.spec.model_dump(exclude={"generations"}), tune.scenarios, tune.seeds],
                             sort_keys=True, default=str)
    if state_path.exists():
        state = pickle.loads(state_path.read_bytes())
        if state["fingerprint"] != fingerprint:
            raise ValueError(f"{out}: holds a tune of another file; use a new --out")
    else:
        es = cma.CMAEvolutionStrategy(tune.start(), tune.spec.sigma, {
            "bounds": [0.0, 1.0], "popsize": tune.spec.population, "seed": tune.spec.seed + 1,
            "randn": _Normal(tune.spec.seed), "verbose": -9})
        state = {"fingerprint": fingerprint, "es": es, "generation": 0, "pending": None, "candidates": []}
    es = state["es"]
    while state["generation"] < tune.spec.generations:
        if state["pending"] is None:
            state["pending"] = [np.asarray(x) for x in es.ask()]
            _save(state_path, state)
        candidates = [tune.values(x) for x in state["pending"]]
        g = state["generation"]
        done = run_cached([t for c in candidates for t in tune.tasks(c)], runs, scheduler, workers, progress,
                          f"generation {g + 1}/{tune.spec.generations}")
        costs = []
        for c in candidates:
            rows = [done[t.key] for t in tune.tasks(c)]
            cost = float(np.mean([run_cost(r, tune.spec.pair_target) for r in rows]))
            costs.append(cost)
            state["candidates"].append({
                "generation": g + 1, "cost": cost, **c,
                "contacts": float(np.mean([sum(r[f"collisions.{k}"] for k in
                                               ("mav_mav", "mav_predator", "mav_obstacle")) for r in rows])),
                "min_dist_agents": float(np.min([r["min_dist_agents"] for r in rows])),
                "escaped_rate": float(np.mean([r["escaped"] for r in rows])),
                "order_mean": float(np.mean([r["order_mean"] or 0.0 for r in rows]))})
        es.tell(state["pending"], costs)
        state.update(generation=g + 1, pending=None)
        _save(state_path, state)
        _write_outputs(tune, out, pd.DataFrame(state["candidates"]))
    return _write_outputs(tune, out, pd.DataFrame(state["candidates"]))


def _write_outputs(tune: Tune, out: Path, cand: pd.DataFrame) -> pd.DataFrame:
    cand.to_csv(out / "candidates.csv", index=False)
    rows = []
    for g, group in cand.groupby("generation"):
        seen = cand[cand["generation"] <= g]
        best = seen.loc[seen["cost"].idxmin()]
        rows.append({"generation": int(g), "best": float(group["cost"].min()),
                     "median": float(group["cost"].median()), "best_so_far": float(best["cost"]),
                     **{k: float(best[k]) for k in tune.keys}})
    prog = pd.DataFrame(rows)
    prog.to_csv(out / "progress.csv", index=False)
    best = cand.loc[cand["cost"].idxmin()]
    (out / "best.yaml").write_text(
        f"# sim tune: best candidate, cost {best['cost']:.3f} over {len(tune.scenarios)} scenario(s) x "
        f"{len(tune.seeds)} seed(s) (contacts {best['contacts']:.2f} per run, closest pair "
        f"{best['min_dist_agents']:.2f} m)\n"
        + yaml.safe_dump(_nested({k: int(best[k]) if k in tune.spec.integers else round(float(best[k]), 4)
                                  for k in tune.keys}), sort_keys=True))
    _plot(prog, cand, out / "progress.png")
    return prog


def _plot(prog: pd.DataFrame, cand: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.scatter(cand["generation"], cand["cost"], s=10, color="0.6", label="candidates")
    ax.plot(prog["generation"], prog["median"], "-o", ms=3, label="median")
    ax.plot(prog["generation"], prog["best_so_far"], "-o", ms=3, label="best so far")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("generation")
    ax.set_ylabel("cost (lower is better)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
