"""Simulation speed: control steps per second and real time factor against swarm size.

Runs a states-sharing swarm of N MAVs (grid, 4 m spacing, 3 layers for large N) with a
predator flying to its centre, no obstacles, for a few simulated seconds, at 50 Hz physics
and 10 Hz control; neighbours come from a scipy cKDTree (at most 64 per MAV). Also times
the built-in ``matlab-50`` scenario (50 MAVs between trees, 40 s) end to end.

With ``--sensing render`` (every MAV's three UV cameras rendered at 60 Hz and decoded), it
reports the real time factor of ``four-uvdar-one-nocomm`` and, for 4, 10, 30 and 100 MAVs
(beyond 26, the most the real Manchester code set tells apart, generated 20-bit codes), how
the time splits into rendering, decoding and the rest (control, physics), with sparse frames
(the lit blocks over the analytic background, as the closed loop flies) and with dense ones in
the same run, and with the cameras rendered one by one rather than in passes over many cameras
(``render_many``), beside the naive OpenCV pipeline's frames/s on one rendered frame (the targets
of render sensing hold where it does 500 frames/s: ``--render-only`` runs just these rows),
and with the CNN finding the predator on rendered RGB frames (one core), each camera keeping
its scene and rendering the drone's window, against a new scene and the sensor over the whole
frame in every frame, in the same run.

Against VMAS (Bettini et al. 2022, a vectorised multi-agent simulator in PyTorch, the
``bench`` extra): its ``flocking`` scenario with 50 agents, one environment on one thread,
stepped in the same process, beside ``matlab-50`` (and ``matlab-50-tuned``, the topological
neighbourhood) run as ``sim run`` runs it (the run with its log, then the metrics); and the
cost per MAV-step of the topological neighbourhood (``swarm-states``) at 50 and 1,000 MAVs.

Run: ``python benchmarks/bench_sim.py [--quick] [--render-only] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from _common import write_result
from bench_uvdar import _naive

from sim.engine import Simulation
from sim.scenario import load_sim_scenario, parse
from sim.sensing_render import rig_photometry
from synth_data.analytic import SensorParams
from uvdar.markers import load_layout
from uvdar.pose import SpreadModel


def swarm_scenario(n: int, duration: float, params: str = "matlab-50"):
    layers = 1 if n <= 100 else 3
    return parse({
        "name": f"bench-{n}", "duration": duration, "params": params, "sensing": "states",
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


def as_a_user_runs_it(name: str) -> dict:
    """``sim run NAME`` without its plots: the run, its log and the metrics, timed."""
    from sim.metrics import compute

    start = time.perf_counter()
    result = Simulation(load_sim_scenario(name)).run()
    m = compute(result)
    wall = time.perf_counter() - start
    return {"scenario": name, "simulated_s": result.log.t[-1], "wall_s": wall,
            "real_time_factor": result.log.t[-1] / wall, "mav_mav": m["collisions"]["mav_mav"]}


@contextmanager
def one_core() -> Iterator[None]:
    """PyTorch and OpenCV on one thread inside the block (the figures are per core)."""
    import cv2
    import torch

    threads = torch.get_num_threads(), cv2.getNumThreads()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads[0])
        cv2.setNumThreads(threads[1])


def vmas_flocking(agents: int = 50, steps: int = 50) -> dict | None:
    """VMAS's flocking scenario: real time factor of one environment on one thread (its world
    steps 0.1 s), or None where VMAS is not installed."""
    try:
        import torch
        import vmas
    except ImportError:
        return None
    with one_core():
        env = vmas.make_env(scenario="flocking", num_envs=1, device="cpu", continuous_actions=True,
                            n_agents=agents, seed=0)
        env.reset()
        actions = [torch.zeros(1, 2) for _ in env.agents]
        env.step(actions)  # warm-up
        start = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        wall = time.perf_counter() - start
        dt = float(env.scenario.world.dt)
    return {"agents": agents, "steps": steps, "world_dt_s": dt, "wall_s": wall,
            "real_time_factor": steps * dt / wall, "version": vmas.__version__}


def naive_fps(frames: int = 400) -> float:
    """Frames/s of the naive OpenCV pipeline (threshold + connected components, one core) on a
    rendered 752x480 UV frame of ``hover-3``: the yardstick the render-sensing targets scale by
    (they hold where it does 500 frames/s)."""
    from synth_data.analytic import AnalyticRenderer
    from synth_data.scenario import load_scenario

    scenario = load_scenario("hover-3")
    image = AnalyticRenderer(scenario.scene, scenario.scene.rig.cameras[0], scenario.sensor).render(1.0).image
    with one_core():
        for _ in range(20):
            _naive(image)
        start = time.perf_counter()
        for _ in range(frames):
            _naive(image)
        return frames / (time.perf_counter() - start)


def render_run(n: int, duration: float, sparse: bool = True, batched: bool = True) -> dict:
    """``--sensing render`` with ``n`` MAVs: real time factor and where the time goes; with
    ``sparse`` False the frames are rendered and decoded dense (every pixel); with ``batched``
    False the cameras are rendered one by one, not in passes over many cameras."""
    data = {
        "name": f"bench-render-{n}", "duration": duration, "params": "gazebo-4-uvdar", "sensing": "render",
        "uvdar_rig": "left-right-back",  # the 4-MAV UVDAR scenarios' rig
        "swarm": {"count": n, "formation": "grid", "spacing": 5.0, "centre": [0.0, 0.0, 5.0],
                  "formation_yaw": 22.5},
        "predator": {"start": [39.0, 22.5, 5.0], "start_time": 0.0, "behaviour": {"centre": {"speed": 3.0}}},
    }
    scenario = parse(data)
    start = time.perf_counter()
    sim = Simulation(scenario)  # a renderer and a decoder per camera and MAV
    setup = time.perf_counter() - start
    sim.sensing.sparse = sparse
    sim.sensing.batched = batched
    start = time.perf_counter()
    result = sim.run()
    wall = time.perf_counter() - start
    t = sim.sensing.timing
    return {"mavs": n, "frames": "sparse" if sparse else "dense", "batched": batched and sparse,
            "simulated_s": duration, "wall_s": wall,
            "real_time_factor": duration / wall, "ms_per_camera_frame": 1e3 * wall / max(t["frames"], 1),
            "frames_rendered": t["frames"], "render_s": t["render_s"], "decode_s": t["decode_s"],
            "control_and_rest_s": wall - t["render_s"] - t["decode_s"], "setup_s": setup,
            "finite": bool(np.isfinite(result.log.position).all())}


def cnn_run(duration: float = 20.0, windowed: bool = True) -> dict:
    """``four-uvdar-one-nocomm`` with the CNN finding the predator on rendered RGB frames (the
    neighbours from the UVDAR sensor model, so that the CNN's share shows), on one core: real
    time factor and where the time goes. ``windowed`` False: a new scene per frame and the
    sensor over the whole frame (``CnnPredatorSensing.windowed``)."""
    data = load_sim_scenario("four-uvdar-one-nocomm").spec.model_dump()
    data.update(sensing="model", duration=duration)
    data["predator"]["sensing"] = "cnn"
    with one_core():
        start = time.perf_counter()
        sim = Simulation(parse(data))  # the detector traced for the frame's shape
        setup = time.perf_counter() - start
        sim.cnn.windowed = windowed
        start = time.perf_counter()
        sim.run()
        wall = time.perf_counter() - start
    t = sim.cnn.timing
    return {"scenario": "four-uvdar-one-nocomm", "windowed": windowed, "simulated_s": duration,
            "wall_s": wall, "real_time_factor": duration / wall, "frames": t["frames"],
            "render_s": t["render_s"], "detect_s": t["detect_s"],
            "rest_s": wall - t["render_s"] - t["detect_s"],
            "setup_s": setup, "detections": t["detections"]}


def render_rows(sizes: list[tuple[int, float]]) -> dict:
    """Render sensing at each swarm size with sparse frames (what the closed loop flies) and
    dense ones (every pixel rendered and decoded), ``four-uvdar-one-nocomm`` with it (three and
    two fisheyes) and with the CNN predator sensing, and the naive OpenCV pipeline's frames/s
    measured before and after them (its mean scales the targets)."""
    before = naive_fps()
    start = time.perf_counter()  # what every render-sensing run of a process shares, made once
    rig_photometry(SensorParams())
    SpreadModel.from_layout(load_layout())
    once = time.perf_counter() - start
    sparse, alone, dense = [], [], []
    for n, d in sizes:  # in turn, so that all see the VM at the same speed
        sparse.append(render_run(n, d))
        alone.append(render_run(n, d, batched=False))
        dense.append(render_run(n, d, sparse=False))
    render4 = load_sim_scenario("four-uvdar-one-nocomm").spec.model_dump()
    render4["sensing"] = "render"
    thesis_rig = dict(render4, uvdar_rig="left-right")  # the thesis' two fisheyes
    four = {"four_uvdar_one_nocomm_render": timed(parse(render4)),
            "four_uvdar_one_nocomm_render_two_cameras": timed(parse(thesis_rig)), "cnn_predator": cnn_run(),
            "cnn_predator_per_frame_scene": cnn_run(windowed=False)}
    after = naive_fps()
    naive = 0.5 * (before + after)
    for s, a, d in zip(sparse, alone, dense):
        s["speed_vs_dense"] = s["real_time_factor"] / d["real_time_factor"]
        s["speed_vs_one_by_one"] = s["real_time_factor"] / a["real_time_factor"]
        s["target_scale"] = naive / 500.0  # the targets hold where the naive pipeline does 500 frames/s
    return {**four, "render_scaling": sparse, "render_scaling_one_by_one": alone,
            "render_scaling_dense": dense, "naive_fps_one_core": naive, "render_setup_once_s": once,
            "naive_fps_before_after": [before, after],
            "render_codes": "up to 26 MAVs: the real Manchester set (28 codes, 2 reserved); more: "
                            "generated 20-bit codes of cyclic Hamming distance 3"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--render-only", action="store_true",
                    help="only the render-sensing rows, merged into the existing --out file")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_sim.json"))
    args = ap.parse_args(argv)
    render_sizes = [(4, 10.0), (10, 3.0), (30, 1.0), (100, 0.5)]
    if args.quick:
        render_sizes = [(4, 3.0), (10, 1.0), (30, 0.3)]
    if args.render_only:
        result = json.loads(args.out.read_text()) if args.out.is_file() else {}
        result.pop("machine", None)
        result.update(render_rows(render_sizes))
        write_result(args.out, result)
        return 0
    sizes = [(10, 20.0), (100, 10.0), (1000, 3.0), (10000, 1.0)]
    if args.quick:
        sizes = [(10, 10.0), (100, 5.0), (1000, 1.0)]
    rows = [timed(swarm_scenario(n, d)) for n, d in sizes]
    vmas = vmas_flocking(steps=20 if args.quick else 50)
    matlab = timed(load_sim_scenario("matlab-50"))
    as_user = [as_a_user_runs_it(name) for name in ("matlab-50", "matlab-50-tuned")]
    # The topological neighbourhood: cost per MAV-step at 50 and 1,000 MAVs.
    sizes_topo = ((50, 10.0), (1000, 2.0 if args.quick else 4.0))
    topo = [timed(swarm_scenario(n, d, "swarm-states")) for n, d in sizes_topo]
    for r in topo:  # wall time per MAV and control step (each with its physics steps)
        r["s_per_mav_step"] = 1.0 / (r["mavs"] * r["control_steps_per_s"])
    model4 = load_sim_scenario("four-uvdar-one-nocomm").spec.model_dump()
    model4["sensing"] = "model"  # the scenario's default is render sensing (timed below)
    uvdar4 = timed(parse(model4))
    result = {"scaling": rows, "matlab_50": matlab, "vmas_flocking_50": vmas, "as_a_user_runs_it": as_user,
              "vs_vmas": ({r["scenario"]: r["real_time_factor"] / vmas["real_time_factor"] for r in as_user}
                          if vmas else None),
              "topological_scaling": topo,
              "topological_cost_ratio_1000_vs_50": topo[1]["s_per_mav_step"] / topo[0]["s_per_mav_step"],
              "four_uvdar_one_nocomm_model": uvdar4, **render_rows(render_sizes), "quick": args.quick}
    write_result(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
