"""Simulation speed: control steps per second and real time factor against swarm size.

Runs a states-sharing swarm of N MAVs (grid, 4 m spacing, 3 layers for large N) with a
predator flying to its centre, no obstacles, for a few simulated seconds, at 50 Hz physics
and 10 Hz control; neighbours come from a scipy cKDTree (at most 64 per MAV). Also times
the built-in ``matlab-50`` scenario (50 MAVs between trees, 40 s) end to end.

With ``--sensing render`` (every MAV's three UV cameras rendered at 60 Hz and decoded), it
reports the real time factor of ``four-uvdar-one-nocomm`` and, for 4, 10, 30 and 100 MAVs
(beyond 26, the most the real Manchester code set tells apart, generated 20-bit codes), how
the time splits into rendering, decoding and the rest (control, physics).

Run: ``python benchmarks/bench_sim.py [--quick] [--out FILE]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _common import write_result

from sim.engine import Simulation
from sim.scenario import load_sim_scenario, parse


def swarm_scenario(n: int, duration: float):
    layers = 1 if n <= 100 else 3
    return parse({
        "name": f"bench-{n}", "duration": duration, "params": "matlab-50", "sensing": "states",
        "obstacle_sensing": "ideal", "max_neighbours": 64, "gps_noise": 0.0,
        "swarm": {"count": n, "formation": "grid", "spacing": 4.0, "centre": [0.0, 0.0, 20.0],
                  "layers": layers},
        "predator": {"start": [200.0, 0.0, 20.0], "start_time": 0.0, "behaviour": {"centre": {"speed": 3.0}}},
    })


def timed(sc) -> dict:
    sim = Simulation(sc)
    start = time.perf_counter()
    result = sim.run()
    wall = time.perf_counter() - start
    steps = len(result.log.t)
    return {"mavs": sc.spec.swarm.count, "simulated_s": sc.spec.duration, "wall_s": wall,
            "control_steps_per_s": steps / wall, "real_time_factor": sc.spec.duration / wall,
            "finite": bool(np.isfinite(result.log.position).all())}


def render_run(n: int, duration: float) -> dict:
    """``--sensing render`` with ``n`` MAVs: real time factor and where the time goes."""
    data = {
        "name": f"bench-render-{n}", "duration": duration, "params": "gazebo-4-uvdar", "sensing": "render",
        "uvdar_rig": "left-right-back",  # the 4-MAV UVDAR scenarios' rig
        "swarm": {"count": n, "formation": "grid", "spacing": 5.0, "centre": [0.0, 0.0, 5.0],
                  "formation_yaw": 22.5},
        "predator": {"start": [39.0, 22.5, 5.0], "start_time": 0.0, "behaviour": {"centre": {"speed": 3.0}}},
    }
    sim = Simulation(parse(data))
    start = time.perf_counter()
    result = sim.run()
    wall = time.perf_counter() - start
    t = sim.sensing.timing
    return {"mavs": n, "simulated_s": duration, "wall_s": wall, "real_time_factor": duration / wall,
            "frames_rendered": t["frames"], "render_s": t["render_s"], "decode_s": t["decode_s"],
            "control_and_rest_s": wall - t["render_s"] - t["decode_s"],
            "finite": bool(np.isfinite(result.log.position).all())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_sim.json"))
    args = ap.parse_args(argv)
    sizes = [(10, 20.0), (100, 10.0), (1000, 3.0), (10000, 1.0)]
    if args.quick:
        sizes = [(10, 10.0), (100, 5.0), (1000, 1.0)]
    rows = [timed(swarm_scenario(n, d)) for n, d in sizes]
    matlab = timed(load_sim_scenario("matlab-50"))
    model4 = load_sim_scenario("four-uvdar-one-nocomm").spec.model_dump()
    model4["sensing"] = "model"  # the scenario's default is render sensing (timed below)
    uvdar4 = timed(parse(model4))
    render = [render_run(n, d) for n, d in ([(4, 10.0), (10, 3.0), (30, 1.0), (100, 0.5)] if not args.quick
                                            else [(4, 3.0), (10, 1.0), (30, 0.3)])]
    render4 = load_sim_scenario("four-uvdar-one-nocomm").spec.model_dump()
    render4["sensing"] = "render"
    thesis_rig = dict(render4, uvdar_rig="left-right")  # the thesis' two fisheyes
    result = {"scaling": rows, "matlab_50": matlab, "four_uvdar_one_nocomm_model": uvdar4,
              "four_uvdar_one_nocomm_render": timed(parse(render4)),
              "four_uvdar_one_nocomm_render_two_cameras": timed(parse(thesis_rig)), "render_scaling": render,
              "render_codes": "up to 26 MAVs: the real Manchester set (28 codes, 2 reserved); more: "
                              "generated 20-bit codes of cyclic Hamming distance 3",
              "quick": args.quick}
    write_result(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
