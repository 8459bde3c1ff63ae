"""UVDAR decoding accuracy and speed on synthetic frames with truth.

Three quadrotors fly in front of the observer's left UV camera (the real calibration)
between 2 and 16 m, blinking Manchester codes; one switches to the active-mode code
half-way; a fourth circles the observer at 7 m, through every angle from the optical
axis out to the fisheye's edge (the errors by bearing). Frames come from the analytic
renderer (noise, blur, halo, background) and in the standard UVDAR simulation's style
(flat background, discs of the plugin's size, 1-px points far away). For each renderer
and each detector (the real system's FAST-like ring test, and connected components) it
reports code identification, position error against range and bearing (tables, and a
plot in the results folder), how many frames the active-code switch takes to show, and
frames/s of detection + tracking + identification + pose on one pinned core.

Run: ``python benchmarks/bench_uvdar.py [--quick] [--out FILE]``
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from _common import write_result  # noqa: E402

from synth_data import scene as sc  # noqa: E402
from synth_data.analytic import AnalyticRenderer, SensorParams  # noqa: E402
from synth_data.uvdar_style import UvdarStyleRenderer  # noqa: E402
from uvdar.camera import default_rig  # noqa: E402
from uvdar.decode import DecoderParams, UvdarDecoder  # noqa: E402
from uvdar.markers import CodeBook, load_codes, load_layout  # noqa: E402

BINS = [2, 3, 4, 6, 8, 10, 12, 14, 16]
BEARING_BINS = (0.0, 20.0, 40.0, 60.0, 80.0, 100.0)  # degrees from the optical axis


def bench_scene(switch_at: float) -> sc.Scene:
    layout = load_layout()
    targets = (
        sc.Target(0, sc.Waypoints(((0.0, -2.0, 2.0, 3.2), (20.0, 3.0, 9.0, 4.0))), layout,
                  clock_offset=0.004),
        sc.Target(3, sc.Waypoints(((0.0, 4.0, 6.0, 2.5), (20.0, -6.0, 14.0, 3.5)), yaw=0.7), layout,
                  clock_offset=0.009, active_from=switch_at),
        sc.Target(5, sc.Circle((0.0, 9.0, 3.0), 3.0, 12.0, yaw_rate=0.5), layout, clock_offset=0.013),
        # Around the observer at 7 m: every angle from the optical axis, out to the fisheye's edge.
        sc.Target(7, sc.Circle((0.0, 0.0, 3.4), 7.0, 20.0, phase=np.pi / 2, yaw_rate=-0.4), layout,
                  clock_offset=0.006),
    )
    return sc.Scene(observer=sc.Static((0.0, 0.0, 3.0)), rig=default_rig(), targets=targets,
                    codebook=CodeBook(load_codes()))


def evaluate(renderer_cls, detector: str, duration: float) -> dict:
    switch = duration / 2
    scene = bench_scene(switch)
    cam = scene.rig["left"]
    threshold = 100 if renderer_cls is UvdarStyleRenderer else 50
    frames = []
    renderer = renderer_cls(scene, cam, SensorParams(), seed=0)
    times = np.arange(int(duration * 60)) / 60.0
    for k in range(0, len(times), 120):
        frames += renderer.render_batch(times[k:k + 120])
    decoder = UvdarDecoder(cam.model, load_layout(), scene.codebook.codes, 60.0,
                           DecoderParams(detector=detector, threshold=threshold))
    start = time.perf_counter()
    estimates = [decoder.process(f.image, k, f.t) for k, f in enumerate(frames)]
    elapsed = time.perf_counter() - start
    ok = bad = 0
    errors, first_active = [], None
    active_code = scene.codebook.active_target
    for f, est in zip(frames, estimates):
        for j in range(len(est)):
            shown = f.truth.code == est.code[j]
            if not shown.any():
                bad += 1
                continue
            centre = f.truth.xyz[shown].mean(axis=0)
            r = float(np.linalg.norm(centre))
            if r <= 15.0:
                ok += 1
            e = est.position[j] - centre
            bearing_err = np.degrees(np.arccos(np.clip(est.position[j] @ centre / (
                np.linalg.norm(est.position[j]) * r + 1e-12), -1, 1)))
            off_axis = float(np.degrees(np.arccos(np.clip(centre[2] / r, -1, 1))))  # from the optical axis
            errors.append((r, float(np.linalg.norm(e)), float(np.linalg.norm(est.position[j]) - r),
                           bearing_err, off_axis))
            if est.code[j] == active_code and first_active is None and f.t >= switch:
                first_active = f.t
    err = np.asarray(errors)
    table = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        sel = (err[:, 0] >= lo) & (err[:, 0] < hi)
        if sel.any():
            table.append({"range_m": [lo, hi], "n": int(sel.sum()),
                          "median_error_m": float(np.median(err[sel, 1])),
                          "median_relative_error": float(np.median(err[sel, 1] / err[sel, 0])),
                          "median_range_bias_m": float(np.median(err[sel, 2])),
                          "median_bearing_error_deg": float(np.median(err[sel, 3]))})
    by_bearing = []  # the same errors by the target's angle from the optical axis (fisheye: up to ~100)
    for lo, hi in zip(BEARING_BINS[:-1], BEARING_BINS[1:]):
        sel = (err[:, 4] >= lo) & (err[:, 4] < hi)
        if sel.any():
            by_bearing.append({"off_axis_deg": [lo, hi], "n": int(sel.sum()),
                               "median_relative_error": float(np.median(err[sel, 1] / err[sel, 0])),
                               "median_bearing_error_deg": float(np.median(err[sel, 3]))})
    band = (err[:, 0] >= 3) & (err[:, 0] <= 12)
    return {
        "renderer": renderer_cls.name, "detector": detector, "frames": len(frames),
        "identification_rate_up_to_15m": ok / max(ok + bad, 1),
        "median_relative_error_3_12m": float(np.median(err[band, 1] / err[band, 0])),
        "mean_error_m": float(err[:, 1].mean()),
        "active_switch_frames": None if first_active is None else int(round((first_active - switch) * 60)),
        "fps_one_core": len(frames) / elapsed,
        "by_range": table,
        "by_bearing": by_bearing,
        "_errors": err,
    }


def plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for r in results:
        mids = [np.mean(row["range_m"]) for row in r["by_range"]]
        ax.plot(mids, [row["median_error_m"] for row in r["by_range"]], "o-",
                label=f"{r['renderer']}, {r['detector']}")
    ax.axhline(1.35, color="k", ls=":", label="thesis: mean 1.35 m (Gazebo)")
    ax.set_xlabel("range [m]")
    ax.set_ylabel("median position error [m]")
    ax.set_title("UVDAR decoding: position error against range")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_uvdar.json"))
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
    cv2.setNumThreads(1)
    duration = 8.0 if args.quick else 20.0
    results = [evaluate(r, d, duration) for r in (AnalyticRenderer, UvdarStyleRenderer)
               for d in ("fast", "blobs")]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    plot(results, args.out.with_suffix(".png"))
    for r in results:
        r.pop("_errors")
    out = {"results": results, "quick": args.quick,
           "thesis_mean_error_m": 1.35}
    write_result(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
