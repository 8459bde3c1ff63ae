"""Neighbour velocity: Kalman filter against the thesis' finite difference (3.5).

Flies neighbours on smooth random trajectories (swarm-like: speed up to ~2 m/s,
accelerations ~1 m/s^2), measures their positions at the control rate with
UVDAR-like noise (isotropic Gaussian scaled to the thesis' 1.35 m mean position
error, section 3.2), and reports for both velocity sources:

- velocity RMSE against the truth;
- the false Passive trigger rate: control steps where the velocity variance
  delta (4.8) of a neighbour exceeds delta_TH = 0.75 (Table B.2) while nothing
  escapes;
- the reaction: how long after a neighbour starts escaping (3 m/s^2 from
  hover) delta first exceeds delta_TH, and the share of escapes seen within 2 s.

Run: ``python benchmarks/bench_tracking.py [--quick] [--out FILE]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _common import write_result
from tqdm import tqdm

from controller.escape import velocity_variance
from controller.tracking import NeighbourTracker, TrackerParams, finite_difference_velocity

MEAN_ERROR = 1.35  # m, thesis section 3.2
SIGMA = MEAN_ERROR / np.sqrt(8.0 / np.pi)  # per axis: E||e|| = sigma sqrt(8/pi) in 3D
DELTA_TH = 0.75
RATE = 10.0  # Hz, control and measurement rate


def random_flight(rng: np.random.Generator, duration: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth swarm-like motion: Ornstein-Uhlenbeck acceleration, speed capped at 2 m/s."""
    n = int(duration / dt)
    pos = np.zeros((n, 3))
    vel = np.zeros((n, 3))
    acc = np.zeros(3)
    v = rng.normal(0, 0.5, 3) * [1, 1, 0.2]
    p = rng.uniform(-5, 5, 3)
    for k in range(n):
        acc += -acc * dt / 2.0 + rng.normal(0, 0.7, 3) * np.sqrt(dt) * [1, 1, 0.3]
        v = v + acc * dt
        speed = np.linalg.norm(v)
        if speed > 2.0:
            v *= 2.0 / speed
        p = p + v * dt
        pos[k], vel[k] = p, v
    return pos, vel


def escape_flight(rng: np.random.Generator, duration: float, dt: float, t_escape: float):
    """Hover, then accelerate at 3 m/s^2 in a random horizontal direction up to 4 m/s."""
    n = int(duration / dt)
    t = np.arange(n) * dt
    heading = rng.uniform(0, 2 * np.pi)
    direction = np.array([np.cos(heading), np.sin(heading), 0.0])
    tau = np.clip(t - t_escape, 0, None)
    speed = np.minimum(3.0 * tau, 4.0)
    dist = np.where(3.0 * tau < 4.0, 1.5 * tau**2, 4.0**2 / 6.0 + 4.0 * (tau - 4.0 / 3.0))
    return dist[:, None] * direction, speed[:, None] * direction


def velocities(t: np.ndarray, z: np.ndarray, params: TrackerParams) -> tuple[np.ndarray, np.ndarray]:
    """Finite-difference and Kalman velocities at each step (the first step has none)."""
    v_fd = finite_difference_velocity(t, z)
    tracker = NeighbourTracker(params)
    cov = (np.eye(3) * SIGMA**2)[None]
    v_kf = np.zeros((len(t), 3))
    for k, tk in enumerate(t):
        tracker.update(tk, [0], z[k:k + 1], cov)
        v_kf[k] = tracker.estimate(tk).velocity[0]
    return v_fd, v_kf[1:]


def first_trigger(t: np.ndarray, v: np.ndarray, t_escape: float) -> float:
    """Delay (s) from ``t_escape`` to the first delta > delta_TH at or after it; inf if none."""
    delta = velocity_variance(v[1:], v[:-1])
    tt = t[2:]
    hits = np.nonzero((delta > DELTA_TH) & (tt >= t_escape))[0]
    return float(tt[hits[0]] - t_escape) if len(hits) else float("inf")


def run(n_tracks: int, duration: float, seed: int, params: TrackerParams) -> dict:
    rng = np.random.default_rng(seed)
    dt = 1.0 / RATE
    t = np.arange(int(duration / dt)) * dt
    sq_fd, sq_kf, trig_fd, trig_kf, steps = 0.0, 0.0, 0, 0, 0
    start = time.perf_counter()
    for _ in tqdm(range(n_tracks), desc="random flights", leave=False):
        pos, vel = random_flight(rng, duration, dt)
        z = pos + rng.normal(0, SIGMA, pos.shape)
        v_fd, v_kf = velocities(t, z, params)
        burn = int(2.0 / dt)  # let the filter converge: 2 s
        sq_fd += np.sum((v_fd[burn:] - vel[1 + burn:]) ** 2)
        sq_kf += np.sum((v_kf[burn:] - vel[1 + burn:]) ** 2)
        trig_fd += int(np.sum(velocity_variance(v_fd[burn + 1:], v_fd[burn:-1]) > DELTA_TH))
        trig_kf += int(np.sum(velocity_variance(v_kf[burn + 1:], v_kf[burn:-1]) > DELTA_TH))
        steps += len(v_fd) - burn - 1
    elapsed = time.perf_counter() - start
    n_val = steps + n_tracks
    delay_fd, delay_kf = [], []
    for _ in tqdm(range(n_tracks), desc="escapes", leave=False):
        pos, vel = escape_flight(rng, 15.0, dt, t_escape=10.0)
        te = np.arange(len(pos)) * dt
        z = pos + rng.normal(0, SIGMA, pos.shape)
        v_fd, v_kf = velocities(te, z, params)
        delay_fd.append(first_trigger(te, v_fd, 10.0))
        delay_kf.append(first_trigger(te, v_kf, 10.0))

    def reaction(d: list[float]) -> dict:
        arr = np.array(d)
        ok = arr[arr <= 2.0]
        return {"seen_within_2s": float(np.mean(arr <= 2.0)),
                "median_delay_s": float(np.median(ok)) if len(ok) else None}

    fd_rmse = float(np.sqrt(sq_fd / n_val))
    kf_rmse = float(np.sqrt(sq_kf / n_val))
    fd_rate, kf_rate = trig_fd / steps, trig_kf / steps
    return {
        "noise_sigma_per_axis_m": SIGMA,
        "mean_position_error_m": MEAN_ERROR,
        "rate_hz": RATE,
        "n_tracks": n_tracks,
        "duration_s": duration,
        "tracker": {"model": params.model.value, "q": params.q},
        "finite_difference": {"velocity_rmse_m_s": fd_rmse, "false_trigger_rate": fd_rate,
                              "escape_reaction": reaction(delay_fd)},
        "kalman": {"velocity_rmse_m_s": kf_rmse, "false_trigger_rate": kf_rate,
                   "escape_reaction": reaction(delay_kf)},
        "rmse_ratio": fd_rmse / kf_rmse,
        # With no Kalman false trigger at all, one is assumed: a lower bound of the ratio.
        "false_trigger_ratio_at_least": fd_rate / (max(trig_kf, 1) / steps),
        "kalman_s_per_update": elapsed / (n_tracks * len(t)) / 2.0,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer, shorter flights")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--q", type=float, default=0.3, help="process noise density, m^2/s^3")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_tracking.json"))
    args = ap.parse_args(argv)
    n, duration = (20, 30.0) if args.quick else (100, 60.0)
    result = run(n, duration, args.seed, TrackerParams(q=args.q, gate=None))
    result.update(seed=args.seed, quick=args.quick)
    write_result(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
