"""UVDAR decoding accuracy, robustness and speed on synthetic frames with truth.

Three quadrotors fly in front of the observer's left UV camera (the real calibration)
between 2 and 16 m, blinking Manchester codes; one switches to the active-mode code
half-way; a fourth circles the observer at 7 m, through every angle from the optical
axis out to the fisheye's edge (the errors by bearing). Frames come from the analytic
renderer (noise, blur, halo, background) and in the standard UVDAR simulation's style
(flat background, discs of the plugin's size, 1-px points far away). For each renderer
and each detector (the real system's FAST-like ring test, and connected components) it
reports code identification, position error against range and bearing (tables, and a
plot in the results folder), how many frames the active-code switch takes to show, and
frames/s of detection + tracking + identification + pose on one pinned core, beside the
naive OpenCV pipeline (threshold + ``connectedComponentsWithStats``, which does none of
that) on the same frames in the same process: their ratio is the figure that holds from
one hour of this VM to the next.

The robustness table decodes the standard simulation's frames as other cameras and
recordings deliver them (``synth_data.perturb``): grey backgrounds up to 200 DN, a sky
gradient with read noise, vignetting, an exposure ramp, the sun, salt, glare, lost,
repeated and jittered frames, a saturated frame. Coverage is the share of the (frame,
MAV) pairs decoded from the clean frames that the perturbed ones still give; wrong
identity the share of rows whose code is not the one of the MAV nearest the estimate.
The worst-case table times detection alone on frames built to be expensive.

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

from synth_data import perturb  # noqa: E402
from synth_data import scene as sc  # noqa: E402
from synth_data.analytic import AnalyticRenderer, SensorParams  # noqa: E402
from synth_data.scoring import coverage, identity_errors  # noqa: E402
from synth_data.uvdar_style import UvdarStyleRenderer  # noqa: E402
from uvdar.camera import default_rig  # noqa: E402
from uvdar.decode import DecoderParams, UvdarDecoder  # noqa: E402
from uvdar.detect import find_blobs  # noqa: E402
from uvdar.markers import CodeBook, load_codes, load_layout  # noqa: E402
from uvdar.track import TrackerParams  # noqa: E402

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


def render(renderer_cls, duration: float, background: int | None = None) -> tuple[sc.Scene, list]:
    """The bench scene's left-camera frames over ``duration`` s (the switch half-way)."""
    scene = bench_scene(duration / 2)
    renderer = renderer_cls(scene, scene.rig["left"], SensorParams(), seed=0)
    if background is not None:
        renderer.background = background
    times = np.arange(int(duration * 60)) / 60.0
    return scene, [f for k in range(0, len(times), 120) for f in renderer.render_batch(times[k:k + 120])]


def _naive(img) -> None:
    cv2.connectedComponentsWithStats(cv2.threshold(img, 50, 255, cv2.THRESH_BINARY)[1], connectivity=8)


def timed_decode(decoder: UvdarDecoder, images: list, stamps) -> tuple[list, float, float]:
    """The decoder's estimates of every frame, its frames/s and the naive pipeline's frames/s on
    the same frames. The two are timed in turn over chunks of 50 frames, in alternating order
    (whichever runs second finds the frames in the cache), so that both see the VM at the same
    speed; the first chunk warms up and is not timed."""
    estimates, ours, naive, chunk = [], 0.0, 0.0, 50
    for n, lo in enumerate(range(0, len(images), chunk)):
        part = range(lo, min(lo + chunk, len(images)))
        spent = {}
        for which in (("naive", "ours") if n % 2 else ("ours", "naive")):
            start = time.perf_counter()
            if which == "ours":
                estimates += [decoder.process(images[k], k, float(stamps[k])) for k in part]
            else:
                for k in part:
                    _naive(images[k])
            spent[which] = time.perf_counter() - start
        if n > 0:
            ours, naive = ours + spent["ours"], naive + spent["naive"]
    timed = max(len(images) - chunk, 1)
    return estimates, timed / max(ours, 1e-9), timed / max(naive, 1e-9)


def evaluate(renderer_cls, detector: str, duration: float) -> dict:
    switch = duration / 2
    scene, frames = render(renderer_cls, duration)
    cam = scene.rig["left"]
    threshold = 100 if renderer_cls is UvdarStyleRenderer else 50
    decoder = UvdarDecoder(cam.model, load_layout(), scene.codebook.codes, 60.0,
                           DecoderParams(detector=detector, threshold=threshold))
    estimates, fps, naive = timed_decode(decoder, [f.image for f in frames], [f.t for f in frames])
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
        "fps_one_core": fps,
        "naive_fps_one_core": naive,
        "speed_ratio_to_naive": fps / naive,
        "by_range": table,
        "by_bearing": by_bearing,
        "_errors": err,
    }


def _flat(level: float):
    return lambda k, img, rng: perturb.add_light(img, level)


def _salt(k, img, rng):
    return perturb.salt(perturb.add_light(img, 20), 0.002, rng)


STEADY = DecoderParams(tracker=TrackerParams(steady_gate=4.0))
# uvdar_core's tracker: a blob joins any track whose gate holds it, and lights one track.
CORE_TRACKER = DecoderParams(tracker=TrackerParams(intensity_ratio=None, blend_margin=None))
CONDITIONS = {  # name -> (image perturbation, recording timing, decoder params; None: the default)
    "clean (black background)": (None, None, None),
    "grey 62 DN": (_flat(62), None, None),
    "grey 118 DN": (_flat(118), None, None),
    "grey 200 DN": (_flat(200), None, None),
    "sky gradient 105-35 DN, 4 DN noise": (lambda k, img, rng: perturb.read_noise(
        perturb.add_light(img, perturb.gradient(img.shape, 105, 35)), 4.0, rng), None, None),
    "vignetting 150-30 DN": (
        lambda k, img, rng: perturb.add_light(img, perturb.vignetting(img.shape, 150, 30)), None, None),
    "exposure ramp 0-120 DN": (lambda k, img, rng: perturb.add_light(img, 0.1 * (k % 1200)), None, None),
    "sun disc r 40 px": (lambda k, img, rng: perturb.sun(perturb.add_light(img, 30), (640, 80), 40), None,
                         None),
    "salt 0.2 %": (_salt, None, None),
    "salt 0.2 %, gate by track jitter (steady_gate 4)": (_salt, None, STEADY),
    "clean, gate by track jitter (steady_gate 4)": (None, None, STEADY),
    "glare beside near LEDs": (lambda k, img, rng: perturb.glare(img, rng)[0], None, None),
    "clean, uvdar_core's tracker (intensity_ratio, blend_margin None)": (None, None, CORE_TRACKER),
    "salt 0.2 %, uvdar_core's tracker": (_salt, None, CORE_TRACKER),
    "glare, uvdar_core's tracker": (lambda k, img, rng: perturb.glare(img, rng)[0], None, CORE_TRACKER),
    "4 % frames lost at random": (_flat(62), perturb.Timing(drop_rate=0.04), None),
    "every 23rd frame lost": (_flat(62), perturb.Timing(drop_every=23), None),
    "5 % frames repeated": (_flat(62), perturb.Timing(repeat_rate=0.05), None),
    "3 ms stamp jitter": (_flat(62), perturb.Timing(jitter=0.003), None),
    "4 % lost + 3 ms jitter": (_flat(62), perturb.Timing(drop_rate=0.04, jitter=0.003), None),
    "saturated (240 DN)": (_flat(240), None, None),
}


def robustness(duration: float) -> list[dict]:
    """The robustness table: the standard simulation's frames under each condition."""
    scene, frames = render(UvdarStyleRenderer, duration, background=0)
    cam = scene.rig["left"]
    clean_pairs: set | None = None
    out = []
    for name, (change, timing, params) in CONDITIONS.items():
        rng = np.random.default_rng(0)
        if timing is None:
            index, stamps = np.arange(len(frames)), np.arange(len(frames)) / 60.0
        else:
            index, stamps = perturb.mistime(len(frames), 60.0, timing, rng)
        images = [frames[k].image if change is None else change(int(k), frames[k].image, rng) for k in index]
        decoder = UvdarDecoder(cam.model, load_layout(), scene.codebook.codes, 60.0,
                               params or DecoderParams())
        estimates, fps, naive = timed_decode(decoder, images, stamps)
        rows = [(int(k), int(est.code[j]), est.position[j])
                for k, est in zip(index, estimates) for j in range(len(est))]
        total, wrong, pairs = identity_errors(rows, frames)
        if clean_pairs is None:
            clean_pairs = pairs
        rel = []
        for k, est in zip(index, estimates):
            truth = frames[k].truth
            for j in range(len(est)):
                shown = truth.code == est.code[j]
                if shown.any():
                    centre = truth.xyz[shown].mean(axis=0)
                    r = float(np.linalg.norm(centre))
                    if 3.0 <= r <= 12.0:
                        rel.append(float(np.linalg.norm(est.position[j] - centre)) / r)
        out.append({"condition": name, "frames": len(index), "rows": total,
                    "coverage": coverage(pairs, clean_pairs, index),
                    "wrong_identity": wrong / max(total, 1),
                    "median_relative_error_3_12m": float(np.median(rel)) if rel else None,
                    "lost_reported": decoder.clock.dropped, "repeated_reported": decoder.clock.repeated,
                    "saturated_frames": decoder.saturated_frames,
                    "fps_one_core": fps, "naive_fps_one_core": naive, "speed_ratio_to_naive": fps / naive})
        print(f"{name:40s} coverage {out[-1]['coverage']:.3f} wrong {out[-1]['wrong_identity']:.4f} "
              f"fps {fps:.0f} ({fps / naive:.2f}x naive)", flush=True)
    return out


OVERLAP_TRACKERS = {  # name -> tracker
    "as shipped (intensity_ratio 8, blend_margin 1 px)": TrackerParams(),
    "uvdar_core's (any blob in the gate, one track a blob)": TrackerParams(intensity_ratio=None,
                                                                           blend_margin=None),
}


def overlap(duration: float) -> list[dict]:
    """Two MAVs on one bearing: a neighbour 5 m from the left camera and another 14-17 m
    behind it, both drifting across the image, their LED clocks at other bits (unsynchronised).
    Per tracker: the share of frames in which the near MAV is decoded, the median and the 95th
    percentile of its range error, the share of its estimates more than 1 m off, and of its
    brightness bounds nearer than it is (``Photometry``, the closed loop's setting)."""
    from synth_data.photometry import calibrate_photometry

    layout = load_layout()
    codes = load_codes()
    near = sc.Target(0, sc.Waypoints(((0.0, -1.0, 5.0, 3.0), (duration, 1.0, 5.0, 3.1))), layout,
                     clock_offset=0.004)
    far = sc.Target(3, sc.Waypoints(((0.0, -3.4, 16.0, 3.2), (duration, 3.4, 16.0, 3.4)), yaw=0.7), layout,
                    clock_offset=0.004 + 7 / 60.0)
    scene = sc.Scene(observer=sc.Static((0.0, 0.0, 3.0)), rig=default_rig(), targets=(near, far),
                     codebook=CodeBook(codes))
    cam = scene.rig["left"]
    photometry = calibrate_photometry(cam, layout, codes, SensorParams())
    renderer = AnalyticRenderer(scene, cam, SensorParams(), seed=0)
    times = np.arange(int(duration * 60)) / 60.0
    frames = [f for k in range(0, len(times), 120) for f in renderer.render_batch(times[k:k + 120])]
    out = []
    for name, tracker in OVERLAP_TRACKERS.items():
        decoder = UvdarDecoder(cam.model, layout, codes, 60.0, DecoderParams(tracker=tracker),
                               photometry=photometry)
        err, bound_near, seen = [], 0, 0
        for k, f in enumerate(frames):
            est = decoder.process(f.image, k, f.t)
            close = np.linalg.norm(f.truth.xyz, axis=1) < 10.0  # the near MAV's LEDs
            truth = f.truth.xyz[close]
            if not len(truth) or k < 60:
                continue
            rows = np.nonzero(np.isin(est.code, f.truth.code[close]))[0]
            if not len(rows):
                continue
            seen += 1
            true_range = float(np.linalg.norm(truth.mean(axis=0)))
            err.append(abs(float(np.linalg.norm(est.position[rows[0]])) - true_range))
            bound_near += bool(est.range_max[rows[0]] < true_range - 0.3)
        e = np.array(err)
        row = {"tracker": name, "frames": len(frames) - 60, "near_decoded": seen / (len(frames) - 60),
               "median_range_error_m": float(np.median(e)), "p95_range_error_m": float(np.percentile(e, 95)),
               "off_by_1m": float(np.mean(e > 1.0)), "bound_too_near": bound_near / max(seen, 1)}
        out.append(row)
        print(f"overlap, {name}: decoded {row['near_decoded']:.3f} "
              f"median {row['median_range_error_m']:.2f} m p95 {row['p95_range_error_m']:.2f} m "
              f">1 m {row['off_by_1m']:.3f} "
              f"bound too near {row['bound_too_near']:.3f}", flush=True)
    return out


def worst_cases(repeats: int) -> list[dict]:
    """Detection alone (``find_blobs`` with its defaults) on 752x480 frames built to be
    expensive, against the naive pipeline on the same frame: ms per frame, best of ``repeats``."""
    rng = np.random.default_rng(0)
    base = np.full((480, 752), 30, np.uint8)
    spots = base.copy()
    for _ in range(400):
        u, v = rng.integers(5, 747), rng.integers(5, 475)
        spots[v - 1:v + 2, u - 1:u + 2] = 255
    frames = {
        "all pixels 255": np.full((480, 752), 255, np.uint8),
        "all pixels 128": np.full((480, 752), 128, np.uint8),
        "salt 1 %": perturb.salt(base, 0.01, rng),
        "salt 2.9 % (just under clutter)": perturb.salt(base, 0.029, rng),
        "salt 5 % (cluttered)": perturb.salt(base, 0.05, rng),
        "salt 35 % (cluttered)": perturb.salt(base, 0.35, rng),
        "sun disc r 80 px": perturb.sun(base, (376, 240), 80),
        "400 spots": spots,
        "noise sigma 30 DN": perturb.read_noise(np.full((480, 752), 100, np.uint8), 30.0, rng),
        "checkerboard 0/255": (np.indices((480, 752)).sum(axis=0) % 2 * 255).astype(np.uint8),
    }
    out = []
    for name, img in frames.items():
        find_blobs(img)
        ours, naive = np.inf, np.inf
        for _ in range(repeats):
            start = time.perf_counter()
            blobs, _ = find_blobs(img)
            ours = min(ours, time.perf_counter() - start)
            start = time.perf_counter()
            _naive(img)
            naive = min(naive, time.perf_counter() - start)
        out.append({"frame": name, "detect_ms": 1e3 * ours, "naive_ms": 1e3 * naive, "markers": len(blobs)})
        print(f"{name:24s} detect {1e3 * ours:.3f} ms, naive {1e3 * naive:.3f} ms, {len(blobs)} markers",
              flush=True)
    return out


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
    out = {"results": results, "quick": args.quick, "thesis_mean_error_m": 1.35,
           "robustness": robustness(duration), "overlap": overlap(duration),
           "worst_cases": worst_cases(20 if args.quick else 100)}
    write_result(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
