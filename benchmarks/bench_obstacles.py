"""Obstacle force from a laser scan: one beta-agent per point (thesis) against one per cluster.

An agent flies past a wall (many laser points) with a pole (few points) on its
other side, as in a street with a lamp post. With one beta-agent per point, the
mean of (2.25) weights each obstacle by its number of points, so the wall
drowns the pole's push; with clustering each obstacle counts once. Reports
the lateral force, the time per call, and the closest approach to the pole of
an agent integrating (2.32) through the gap.

Run: ``python benchmarks/bench_obstacles.py [--out FILE]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _common import write_result

from controller import forces
from controller.escape import AgentState, desired_position
from controller.obstacles import nearest_per_cluster
from controller.params import SwarmParams

PARAMS = SwarmParams.preset("obstacles-6-states").obstacle
REL = 0.05  # gap allowance per metre of range: 0.25 deg steps are 4.4 mm/m, grazing far more


def scan(position: np.ndarray, step_deg: float = 0.25, max_range: float = 25.0) -> np.ndarray:
    """2D scan (RPLIDAR-like) of a wall at y = -3 m and a pole of radius 0.15 m at (0, 2.5)."""
    ang = np.deg2rad(np.arange(0.0, 360.0, step_deg))
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    px, py = position[:2]
    rng = np.full(len(ang), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_wall = (-3.0 - py) / d[:, 1]
        rng = np.where((t_wall > 0) & (np.abs(px + t_wall * d[:, 0]) < 50), t_wall, rng)
    oc = np.array([0.0 - px, 2.5 - py])
    b = d @ oc
    c = oc @ oc - 0.15**2
    disc = b**2 - c
    t_pole = b - np.sqrt(np.where(disc > 0, disc, np.nan))
    rng = np.where((disc > 0) & (t_pole > 0) & (t_pole < rng), t_pole, rng)
    hit = rng < max_range
    return np.column_stack([d[hit] * rng[hit, None], np.zeros(hit.sum())])


def fly(cluster: bool, dt: float = 0.1) -> float:
    """Fly from x = -15 m at 2 m/s along y = 0.5 m; return the closest distance to the pole axis."""
    state = AgentState(position=[-15.0, 0.5, 2.0], velocity=[2.0, 0.0, 0.0])
    closest = np.inf
    for _ in range(150):
        pts = scan(state.position)
        if cluster:
            pts = nearest_per_cluster(pts, link=0.5, relative_link=REL)
        f = forces.obstacle(pts, state.velocity, PARAMS) + np.array([0.3, 0.0, 0.0])
        p, v = desired_position(state, f, dt)
        v = v * min(1.0, 3.0 / max(np.linalg.norm(v), 1e-9))
        state = AgentState(position=p, velocity=v)
        closest = min(closest, float(np.hypot(p[0], p[1] - 2.5)))
    return closest


def timing(fn, repeats: int = 200) -> float:
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_obstacles.json"))
    args = ap.parse_args(argv)
    here = np.array([0.0, 0.5, 0.0])
    pts = scan(here)
    v = np.array([2.0, 0.0, 0.0])
    clustered = nearest_per_cluster(pts, link=0.5, relative_link=REL)
    result = {
        "scan_points": len(pts),
        "clusters": len(clustered),
        "lateral_force_at_gap": {
            "per_point": float(forces.obstacle(pts, v, PARAMS)[1]),
            "per_cluster": float(forces.obstacle(clustered, v, PARAMS)[1]),
            "note": "negative = towards the wall, away from the pole (the pole is nearer)",
        },
        "seconds_per_call": {
            "per_point": timing(lambda: forces.obstacle(pts, v, PARAMS)),
            "per_cluster_including_clustering": timing(
                lambda: forces.obstacle(nearest_per_cluster(pts, 0.5, REL), v, PARAMS)),
        },
        "closest_to_pole_m": {"per_point": fly(False), "per_cluster": fly(True)},
    }
    write_result(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
