"""Rendering speed: frames per second of the analytic and pyrender UV renderers.

The analytic case is the foundation's figure: a 752x480 frame of the real UVDAR
camera with 16 LEDs (two quadrotors at 3-8 m, moving) and every effect on:
motion blur and blink edges (4 instants per exposure), emission cones,
inverse-square fall-off, PSF with blooming halo, shot and read noise, a sky/ground
background, occlusion tests against trees, a house and the MAV hubs, the sun and
glints. It runs pinned to one core, in batches of 60 frames (one second at 60 fps),
as the closed loop and ``render-uv`` use it. Both an all-lit worst case and the
real Manchester codes (about half the LEDs lit) are measured.

Run: ``python benchmarks/bench_render.py [--quick] [--out FILE]``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from _common import write_result  # noqa: E402

from synth_data import scene as sc  # noqa: E402
from synth_data.analytic import AnalyticRenderer, SensorParams  # noqa: E402
from uvdar.camera import default_rig  # noqa: E402
from uvdar.markers import CodeBook, CodeSet, load_codes, load_layout  # noqa: E402


def bench_scene(all_lit: bool) -> sc.Scene:
    """Observer hovering; two quadrotors (16 LEDs) crossing its left camera's view."""
    codes = (CodeSet(bits=tuple(np.ones(18, bool) for _ in range(28)), bit_rate=60.0) if all_lit
             else load_codes())
    layout = load_layout()
    targets = (
        sc.Target(0, sc.Circle((0.0, 5.0, 3.5), 2.0, 6.0, yaw_rate=0.4), layout, clock_offset=0.003),
        sc.Target(1, sc.Linear((-4.0, 7.0, 2.5), (1.5, 0.2, 0.1), yaw=0.3), layout, clock_offset=0.011),
    )
    obstacles = sc.Obstacles(cylinders=[[-6.0, 9.0, 0.3, 0.0, 8.0], [6.0, 10.0, 0.4, 0.0, 8.0]],
                             boxes=[[-3.0, 14.0, 0.0, 3.0, 18.0, 5.0]])
    sun = np.array([0.3, 0.85, 0.43])
    distractors = sc.Distractors(sun_direction=sun / np.linalg.norm(sun),
                                 glints=np.array([[2.0, 6.0, 0.05, 2e4], [-2.0, 8.0, 0.05, 2e4]]))
    return sc.Scene(observer=sc.Circle((0.0, 0.0, 3.0), 0.5, 20.0), rig=default_rig(), targets=targets,
                    codebook=CodeBook(codes), obstacles=obstacles, distractors=distractors)


def analytic_fps(scene: sc.Scene, frames: int, repeats: int, batch: int = 60) -> dict:
    """Median frames/s over ``repeats`` runs of ``frames`` frames (the VM's neighbours add noise)."""
    renderer = AnalyticRenderer(scene, scene.rig["left"], SensorParams(), seed=0)
    times = np.arange(frames) / 60.0
    renderer.render_batch(times[:batch])  # warm caches
    runs, lit = [], 0
    for _ in range(repeats):
        lit = 0
        start = time.perf_counter()
        for k in range(0, frames, batch):
            for f in renderer.render_batch(times[k:k + batch]):
                lit += int(np.sum(f.truth.on & f.truth.visible))
        runs.append(frames / (time.perf_counter() - start))
    return {"frames": frames, "repeats": repeats, "fps": float(np.median(runs)),
            "fps_runs": [round(r, 1) for r in runs], "mean_lit_visible_leds": lit / frames,
            "leds": scene.n_leds}


def pyrender_fps(scene: sc.Scene, frames: int) -> dict:
    from synth_data.pyrender_renderer import PyrenderRenderer

    renderer = PyrenderRenderer(scene, scene.rig["left"], dataclasses.replace(SensorParams(), subsamples=1))
    renderer.render(0.0)
    start = time.perf_counter()
    for k in range(frames):
        renderer.render(k / 60.0)
    elapsed = time.perf_counter() - start
    return {"frames": frames, "seconds": elapsed, "fps": frames / elapsed,
            "face_size": renderer.face_size}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_render.json"))
    args = ap.parse_args(argv)
    core = None
    if hasattr(os, "sched_setaffinity"):  # one core: the last one (the first takes interrupts)
        core = sorted(os.sched_getaffinity(0))[-1]
        os.sched_setaffinity(0, {core})
    cv2.setNumThreads(1)
    n, repeats = (600, 3) if args.quick else (3000, 5)
    result = {
        "analytic_all_lit": analytic_fps(bench_scene(all_lit=True), n, repeats),
        "analytic_manchester": analytic_fps(bench_scene(all_lit=False), n, repeats),
        "pyrender": pyrender_fps(bench_scene(all_lit=True), 5 if args.quick else 20),
        "resolution": [752, 480],
        "cores": 1,
        "pinned_core": core,
        "quick": args.quick,
    }
    write_result(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
