"""The ``uvdar-escape`` command: one entry point, one thin function per subcommand.

Errors in inputs (files, flags, configs) end the command with exit status 2 and
one line on stderr that names the file and what is wrong.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import NoReturn

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_USAGE)


def _render_uv(args: argparse.Namespace) -> int:
    from synth_data.io import render_dataset
    from synth_data.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    summary = render_dataset(scenario, args.out, seed=args.seed, fmt=args.format,
                             progress=not args.quiet)
    names = ", ".join(p.name for p in summary.files)
    print(f"rendered {summary.frames} frames x {len(summary.cameras)} cameras into "
          f"{summary.out_dir}: {names}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from sim.demo import run_demo

    result = run_demo(Path(args.out), progress=not args.quiet)
    for line in result.lines:
        print(line)
    return 0


def _sim_run(args: argparse.Namespace) -> int:
    from sim.engine import Simulation
    from sim.metrics import compute
    from sim.report import write_outputs
    from sim.scenario import load_sim_scenario

    if args.video_speed <= 0:
        raise ValueError(f"--video-speed must be positive, got {args.video_speed}")
    scenario = load_sim_scenario(args.scenario)
    if args.sensing is not None:
        from sim.scenario import parse

        data = scenario.spec.model_dump()
        data["sensing"] = args.sensing
        scenario = parse(data, scenario.source)
    result = Simulation(scenario, seed=args.seed).run(progress=not args.quiet)
    metrics = compute(result)
    files = write_outputs(result, metrics, args.out, with_plots=not args.no_plots)
    if args.video:
        from sim.video import write_video

        files.append(write_video(result, Path(args.out) / "run.mp4", speed=args.video_speed,
                                 progress=not args.quiet))
    c = metrics["collisions"]

    def f(key: str) -> str:
        value = metrics[key]
        return "-" if value is None else f"{value:.2f}"

    print(f"{scenario.name} seed {result.seed}: t_s={f('t_s')} t_d={f('t_d')} t_e={f('t_e')} "
          f"t_r={f('t_r')} s; min distance to predator {f('min_dist_predator')} m, between MAVs "
          f"{f('min_dist_agents')} m, to obstacles {f('min_dist_obstacles')} m; collisions "
          f"MAV-MAV {c['mav_mav']}, MAV-predator {c['mav_predator']}, MAV-obstacle {c['mav_obstacle']}; "
          f"{f('real_time_factor')}x real time")
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def _sim_sweep(args: argparse.Namespace) -> int:
    from sim.sweep import load_sweep, run_sweep

    tasks = load_sweep(args.sweep)
    results = run_sweep(tasks, args.out, scheduler=args.scheduler, workers=args.workers,
                        progress=not args.quiet)
    print(f"{len(results)} runs in {args.out}/results.parquet; summary in {args.out}/summary.csv")
    return 0


def _sim_list(args: argparse.Namespace) -> int:
    from sim.scenario import builtin_scenarios, load_sim_scenario

    for name in builtin_scenarios():
        sc = load_sim_scenario(name)
        print(f"{name:26s} {sc.spec.description}")
    return 0


def _decode(args: argparse.Namespace) -> int:
    from uvdar.camera import load
    from uvdar.decode import DecoderParams, UvdarDecoder
    from uvdar.detect import DetectParams
    from uvdar.io import decode_file, nominal_rate, open_source
    from uvdar.markers import load_codes, load_layout

    camera = load(args.camera)
    layout = load_layout(args.markers)
    source = open_source(args.input, args.topic)
    fps = nominal_rate(source, args.fps)
    codes = load_codes(args.codes, bit_rate=args.bit_rate or fps)
    mask = None
    if args.mask:
        import cv2

        mask_img = cv2.imread(args.mask, cv2.IMREAD_GRAYSCALE)
        if mask_img is None:
            raise ValueError(f"{args.mask}: not a readable mask image")
        if mask_img.shape != (camera.height, camera.width):
            raise ValueError(f"{args.mask}: mask of {mask_img.shape[1]}x{mask_img.shape[0]} px does not "
                             f"match the calibration's {camera.width}x{camera.height}")
        mask = mask_img > 0
    params = DecoderParams(detector=args.detector, threshold=args.threshold,
                           detection=DetectParams(contrast=args.contrast))
    decoder = UvdarDecoder(camera, layout, codes, fps, params, mask=mask)
    summary = decode_file(source, decoder, Path(args.out), camera_name=args.camera_name,
                          video=Path(args.video) if args.video else None, progress=not args.quiet)
    timing = "--fps" if args.fps else ("the stamps" if source.stamped else "the container")
    print(f"decoded {summary.frames} frames of {args.input}: {summary.rows} target rows -> {args.out}")
    print(f"frame interval {summary.interval * 1e3:.3f} ms (from {timing}); {summary.dropped} frames lost "
          f"in {len(summary.gaps)} gaps, {summary.repeated} repeated")
    if summary.saturated or summary.cluttered:
        print(f"{summary.saturated} frames saturated (no headroom above the background), "
              f"{summary.cluttered} cluttered (too many bright pixels): no markers read in them")
    return 0


def _scenarios(args: argparse.Namespace) -> int:
    from synth_data.scenario import builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        sc = load_scenario(name)
        print(f"{name:16s} {sc.duration:5.1f} s  {len(sc.scene.targets)} target(s)")
    return 0


def _detector_data(args: argparse.Namespace) -> int:
    from sim.datasets import generate_predator_dataset

    out = generate_predator_dataset(args.out, args.split, args.count, args.seed, args.workers, args.scheduler,
                                    progress=not args.quiet)
    print(f"wrote {args.count} {args.split} frames into {out} (images/, labels.csv, coco.json)")
    return 0


def _detector_train(args: argparse.Namespace) -> int:
    from detector.train import TrainConfig, train

    cfg = TrainConfig(iterations=args.iterations, batch=args.batch, seed=args.seed, threads=args.threads)
    path = train(args.data, args.out, cfg, progress=not args.quiet, resume=not args.restart, init=args.init)
    print(f"wrote {path}")
    return 0


def _detector_eval(args: argparse.Namespace) -> int:
    import json

    from detector.evaluate import evaluate
    from detector.infer import Detector

    result = evaluate(Detector(args.weights, threads=args.threads), args.data, limit=args.limit,
                      progress=not args.quiet)
    ap = result["coco"]
    print(f"{args.data}: {result['frames']} frames, {result['drones']} drones; AP {ap['AP']:.3f}, "
          f"AP50 {ap['AP50']:.3f}, AP small {ap['AP_small']:.3f}; median range error up to 20 m "
          f"{100 * result['median_rel_range_error_upto_20m']:.1f} %")
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2, default=str) + "\n")
        print(f"wrote {args.out}")
    return 0


def _detector_export(args: argparse.Namespace) -> int:
    from detector.infer import export_onnx
    from detector.weights import load_weights

    model, _ = load_weights(args.weights)
    print(f"wrote {export_onnx(model, args.out)}")
    return 0


def _detect(args: argparse.Namespace) -> int:
    import csv

    from tqdm import tqdm

    from detector.infer import Detector
    from uvdar.camera import load
    from uvdar.io import open_source

    camera = load(args.camera)
    source = open_source(args.input, topic=args.topic)
    detector = Detector(args.weights, camera, radius=args.radius, threshold=args.threshold)
    out = Path(args.out)
    tmp = out.with_name(out.name + ".partial")
    count = frames = 0
    try:
        with tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["frame", "x1", "y1", "x2", "y2", "score", "x", "y", "z"])
            for k, (_, img) in enumerate(tqdm(source.frames(color=True), total=source.count, desc="detect",
                                              unit="frame", disable=args.quiet)):
                try:
                    (d,) = detector.detect(img)
                except ValueError as exc:
                    raise ValueError(f"{args.input}: frame {k}: {exc} ({args.camera})") from None
                frames += 1
                for b, sc, p in zip(d.boxes, d.scores, d.positions):
                    w.writerow([k, *(f"{v:.2f}" for v in b), f"{sc:.4f}", *(f"{v:.3f}" for v in p)])
                    count += 1
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    print(f"wrote {count} detections of {frames} frames to {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``uvdar-escape`` and its subcommands."""
    parser = _Parser(prog="uvdar-escape",
                     description="UVDAR swarm perception and escape behaviour toolkit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("render-uv", help="render synthetic UV camera frames of a scenario",
                       description="Render lossless UV camera frames and truth.csv for a scenario.")
    p.add_argument("--scenario", required=True, help="built-in scenario name or YAML file")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--seed", type=int, default=None, help="noise seed (default: the scenario's)")
    p.add_argument("--format", choices=["mkv", "png"], default="mkv",
                   help="FFV1 video per camera (default) or a PNG folder per camera")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_render_uv)

    p = sub.add_parser("decode", help="decode recorded UV video into target positions",
                       description="Find, track and identify blinking UV markers and estimate each "
                                   "target's relative position with a covariance.")
    p.add_argument("input", help="video file, image folder, or ROS1/ROS2 bag")
    p.add_argument("--camera", required=True,
                   help="calibration (OCamCalib calib_results*.txt or camera YAML)")
    p.add_argument("--markers", required=True, help="LED layout file (uvdar_core format)")
    p.add_argument("--codes", required=True, help="code file (bit sequences or frequencies)")
    p.add_argument("--fps", type=float, default=None,
                   help="nominal frame rate (default: inferred from the stamps, else the container's)")
    p.add_argument("--topic", default=None, help="image topic of a ROS bag")
    p.add_argument("--bit-rate", type=float, default=None,
                   help="bits per second of the codes (default: the frame rate, as in uvdar_core)")
    p.add_argument("--out", required=True, help="output CSV")
    p.add_argument("--video", default=None, help="annotated output video (mp4)")
    p.add_argument("--detector", choices=["blobs", "fast"], default="blobs",
                   help="connected components (default) or the real system's FAST-like ring test")
    p.add_argument("--threshold", type=int, default=50,
                   help="absolute floor of marker pixels, DN (the threshold moves with the background "
                   "above it)")
    p.add_argument("--contrast", type=int, default=36,
                   help="least rise of a marker above the local background, DN")
    p.add_argument("--camera-name", default="camera", help="value of the CSV's camera column")
    p.add_argument("--mask", default=None,
                   help="image of the camera's size: markers only where it is non-zero")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_decode)

    p = sub.add_parser("scenarios", help="list the built-in rendering scenarios",
                       description="List the built-in rendering scenarios.")
    p.set_defaults(func=_scenarios)

    p = sub.add_parser("sim", help="closed-loop simulations",
                       description="Closed-loop swarm simulations with a predator.")
    simsub = p.add_subparsers(dest="sim_command", required=True, parser_class=_Parser)
    q = simsub.add_parser("run", help="run a scenario", description="Run a simulation scenario and "
                          "write metrics.json, log.parquet and plots into --out.")
    q.add_argument("scenario", help="built-in scenario name (see 'sim list') or YAML file")
    q.add_argument("--out", required=True, type=Path, help="output folder")
    q.add_argument("--seed", type=int, default=None, help="seed (default: the scenario's)")
    q.add_argument("--sensing", choices=["states", "model", "render"], default=None,
                   help="sensing fidelity: states sharing, the statistical UVDAR model, or "
                        "rendered and decoded UV frames")
    q.add_argument("--no-plots", action="store_true", help="skip the plots")
    q.add_argument("--video", action="store_true", help="also write a top-down video, DIR/run.mp4")
    q.add_argument("--video-speed", type=float, default=1.0, help="video playback speed, x real time")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_sim_run)
    q = simsub.add_parser("sweep", help="scenarios x seeds x parameter grids on Dask",
                          description="Run a sweep file on a local Dask cluster (or --scheduler), "
                                      "resumably; results.parquet and summary.csv in --out.")
    q.add_argument("sweep", help="sweep YAML (scenarios, seeds, grid)")
    q.add_argument("--out", required=True, type=Path, help="output folder (reused to resume)")
    q.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    q.add_argument("--workers", type=int, default=2, help="local cluster workers")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_sim_sweep)
    q = simsub.add_parser("list", help="list the built-in scenarios",
                          description="List the built-in simulation scenarios.")
    q.set_defaults(func=_sim_list)

    p = sub.add_parser("detect", help="find the predator in RGB frames (CNN + bounding sphere)",
                       description="Run the predator detector on a video, an image folder or a ROS "
                                   "bag; rows frame,x1,y1,x2,y2,score,x,y,z (box in pixels, position "
                                   "of the bounding-sphere centre in the camera frame, m).")
    p.add_argument("input", help="video file, image folder, or ROS1/ROS2 bag")
    p.add_argument("--camera", required=True, help="camera calibration (ROS/OpenCV YAML or OCamCalib txt)")
    p.add_argument("--radius", type=float, default=0.5, help="bounding-sphere radius of the predator, m")
    p.add_argument("--weights", default=None, help="weights (.pt) or exported model (.onnx); default bundled")
    p.add_argument("--threshold", type=float, default=0.3, help="detection score threshold")
    p.add_argument("--topic", default=None, help="image topic of a ROS bag")
    p.add_argument("--out", required=True, help="output CSV")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_detect)

    p = sub.add_parser("detector", help="predator detector: datasets, training, evaluation, export",
                       description="Render detector datasets, train the CNN, evaluate it (COCO AP, "
                                   "range error), export it to ONNX.")
    dsub = p.add_subparsers(dest="detector_command", required=True, metavar="COMMAND")
    q = dsub.add_parser("data", help="render a dataset split on Dask",
                        description="Render RGB predator frames with labels "
                                    "(images/, labels.csv, coco.json).")
    q.add_argument("--split", choices=["train", "test", "heldout"], default="train")
    q.add_argument("--count", type=int, required=True, help="number of frames")
    q.add_argument("--out", required=True, type=Path, help="output folder (reused to resume)")
    q.add_argument("--seed", type=int, default=None, help="seed (default: the split's)")
    q.add_argument("--workers", type=int, default=2, help="local cluster workers")
    q.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_detector_data)
    q = dsub.add_parser("train", help="train the detector from scratch (resumable)",
                        description="Train on a dataset folder; checkpoint.pt and detector.pt in --out.")
    q.add_argument("data", help="dataset folder (from 'detector data')")
    q.add_argument("--out", required=True, type=Path, help="output folder (reused to resume)")
    q.add_argument("--iterations", type=int, default=5000)
    q.add_argument("--batch", type=int, default=24)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--threads", type=int, default=2, help="PyTorch threads")
    q.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    q.add_argument("--init", default=None, help="start from these weights (.pt) instead of from scratch")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_detector_train)
    q = dsub.add_parser("eval", help="COCO AP and range error on a dataset split",
                        description="Evaluate weights on a dataset folder (pycocotools AP; range error "
                                    "of the bounding-sphere localisation by distance).")
    q.add_argument("data", help="dataset folder")
    q.add_argument("--weights", default=None, help="weights (.pt) or .onnx; default bundled")
    q.add_argument("--limit", type=int, default=None, help="first N frames only")
    q.add_argument("--threads", type=int, default=2)
    q.add_argument("--out", default=None, help="write the full result as JSON")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_detector_eval)
    q = dsub.add_parser("export", help="export weights to ONNX", description="Export weights to ONNX.")
    q.add_argument("--weights", default=None, help="weights (.pt); default bundled")
    q.add_argument("--out", required=True, help="output .onnx")
    q.set_defaults(func=_detector_export)

    p = sub.add_parser("demo", help="the main job on its embedded defaults",
                       description="Run the default scenario (four-uvdar-one-nocomm with render "
                                   "sensing: four MAVs see each other through rendered and decoded "
                                   "UV frames, one sees the predator, no communication) and write "
                                   "metrics.json, report.md and the plots.")
    p.add_argument("--out", default="demo-out", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_demo)
    return parser


class _WarningLine(logging.Handler):
    """The library's warnings (e.g. a saturated frame) as one line on stderr each."""

    def __init__(self, command: str) -> None:
        super().__init__(logging.WARNING)
        self.command = command

    def emit(self, record: logging.LogRecord) -> None:
        sys.stderr.write(f"uvdar-escape {self.command}: warning: {record.getMessage()}\n")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``uvdar-escape`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    root = logging.getLogger("uvdar")
    handler = _WarningLine(args.command)
    root.addHandler(handler)
    try:
        return int(args.func(args))
    except ValueError as exc:
        sys.stderr.write(f"uvdar-escape {args.command}: error: {exc}\n")
        return EXIT_USAGE
    finally:
        root.removeHandler(handler)


if __name__ == "__main__":
    raise SystemExit(main())
