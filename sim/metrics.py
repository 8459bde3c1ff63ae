"""Metrics of a run as the thesis defines them (chapter 5 introduction), and more.

t_s: the predator first within d_E1 of any MAV; t_d: its first detection by any MAV
(first Active mode; for Boids alone, the first time it enters the obstacle force's
range, as the thesis counts a detection as a static obstacle); t_e: all MAVs
escaping (Active or Passive); t_r = t_e - t_d (Boids alone: t_d - t_s);
false_escapes: MAVs that left Normal mode before any MAV turned Active (every one that left
it, in a run where none did: a scenario without predator).
"""

from __future__ import annotations

import numpy as np

from controller.swarm import NORMAL
from sim import world as wl
from sim.engine import SimResult


def _first(t: np.ndarray, cond: np.ndarray) -> float | None:
    hit = np.nonzero(cond)[0]
    return float(t[hit[0]]) if len(hit) else None


def connected_groups(points: np.ndarray, link: float) -> int:
    """Number of groups of points connected by gaps shorter than ``link``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    if len(points) == 0:
        return 0
    pairs = cKDTree(points).query_pairs(link, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(points),) * 2)
    return int(connected_components(g, directed=False)[0])


def _closest_pairs(position: np.ndarray, flying: np.ndarray, contact: float) -> tuple[float, int]:
    """The closest distance between two flying MAVs over a log ``(T,N,3)`` and the number
    of MAV pairs that came closer than ``contact``. Up to 100 MAVs from the dense distance
    matrix; beyond, a cKDTree per step (the dense one of 1,000 MAVs over a run would take
    gigabytes)."""
    from scipy.spatial import cKDTree

    n = position.shape[1]
    if n < 2:
        return np.inf, 0
    if n <= 100:
        iu = np.triu_indices(n, 1)
        gap = position[:, :, None, :] - position[:, None, :, :]
        dd = np.linalg.norm(gap, axis=3)[:, iu[0], iu[1]]
        dd = np.where(flying[:, iu[0]] & flying[:, iu[1]], dd, np.inf)
        return float(dd.min()), int(np.any(dd < contact, axis=0).sum())
    closest, touched = np.inf, []
    for p, f in zip(position, flying):
        idx = np.nonzero(f)[0]
        if len(idx) < 2:
            continue
        tree = cKDTree(p[idx])
        closest = min(closest, float(tree.query(p[idx], k=2)[0][:, 1].min()))
        pairs = idx[tree.query_pairs(contact, output_type="ndarray")]  # (k,2), i < j
        touched.append(pairs[:, 0] * n + pairs[:, 1])
    return closest, int(len(np.unique(np.concatenate(touched)))) if touched else 0


def compute(result: SimResult) -> dict:
    """The metrics dictionary written to metrics.json."""
    sc = result.scenario
    p = sc.params
    log = result.log
    t = log.t
    r_mav = sc.spec.swarm.limits.radius
    r_pred = sc.predator.limits.radius
    flying = log.flying
    d_pred = np.linalg.norm(log.position - log.predator[:, None, :], axis=2)  # (T,N)
    d_pred_f = np.where(flying & sc.has_predator, d_pred, np.inf)  # no predator: never near
    d_e1 = p.escape.d_e1 if p.escape is not None else 10.0
    t_s = _first(t, (d_pred_f < d_e1).any(axis=1))
    if p.has_escape:
        t_d = _first(t, (log.mode == 1).any(axis=1))
        escaping = (log.mode != NORMAL) | ~flying
        t_e = _first(t, escaping.all(axis=1) & flying.any(axis=1))
        t_r = t_e - t_d if t_e is not None and t_d is not None else None
        # MAVs that left Normal mode before any MAV saw the predator: escapes read where
        # there was none (all of them when no MAV ever turned Active)
        before = t < t_d if t_d is not None else np.ones(len(t), dtype=bool)
        false_escapes = int(np.any((log.mode != NORMAL) & before[:, None], axis=0).sum())
    else:
        reach = (p.obstacle.d_o_max + p.obstacle.r_o) if p.obstacle is not None else d_e1
        t_d = _first(t, (d_pred_f - r_pred < reach).any(axis=1))
        t_e = None
        t_r = t_d - t_s if t_d is not None and t_s is not None else None
        false_escapes = 0
    min_agents, mav_mav = _closest_pairs(log.position, flying, 2 * r_mav)
    caught = np.any(d_pred_f < r_mav + r_pred, axis=0)
    d_obst = np.full(d_pred.shape, np.inf)
    if len(result.obstacles.cylinders) or len(result.obstacles.boxes):
        d_obst = wl.surface_distance(log.position.reshape(-1, 3), result.obstacles).reshape(d_pred.shape)
        d_obst = np.where(flying, d_obst, np.inf)
    mav_obstacle = int(np.any(d_obst < r_mav, axis=0).sum())
    speed = np.linalg.norm(log.velocity, axis=2, keepdims=True)
    units = np.where(speed > 0.2, log.velocity / np.maximum(speed, 1e-9), 0.0)
    moving = (speed[..., 0] > 0.2) & flying
    order = np.linalg.norm(units.sum(axis=1), axis=1) / np.maximum(moving.sum(axis=1), 1)
    groups = [connected_groups(log.position[k][flying[k]], p.r_b) for k in range(0, len(t), 10)]
    duration = float(t[-1]) if len(t) else 0.0

    nearest_pred = np.min(d_pred_f, axis=1)
    nearest_pred = nearest_pred[np.isfinite(nearest_pred)]  # steps with a flying MAV and a predator

    def num(x: float) -> float | None:
        return None if x is None or not np.isfinite(x) else float(x)

    def ms(x: float | None) -> float | None:  # times to the millisecond
        return None if x is None else round(x, 3)

    return {
        "scenario": sc.name, "seed": result.seed, "table": sc.spec.table,
        "t_s": ms(t_s), "t_d": ms(t_d), "t_e": ms(t_e), "t_r": ms(t_r),
        "min_dist_predator": num(d_pred_f.min()),
        "mean_dist_predator": num(nearest_pred.mean()) if nearest_pred.size else None,
        "min_dist_agents": num(min_agents),
        "min_dist_obstacles": num(d_obst.min()),
        "collisions": {"mav_mav": mav_mav, "mav_predator": int(caught.sum()), "mav_obstacle": mav_obstacle},
        "escaped": bool(not caught.any()),
        "false_escapes": false_escapes,
        "order_mean": float(order.mean()) if len(order) else None,
        "groups_max": int(max(groups)) if groups else 0,
        "failed_mavs": int((~flying[-1]).sum()) if len(t) else 0,
        "nan_events": result.nan_events,
        "duration": duration,
        "wall_time": result.wall_time,
        "real_time_factor": duration / result.wall_time if result.wall_time > 0 else None,
    }
