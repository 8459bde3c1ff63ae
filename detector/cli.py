"""The ``uvdar-escape detect`` and ``detector`` commands: the predator detector on
recordings, its training, evaluation and export (``detector data``, which renders
datasets on Dask, is ``sim.cli``'s)."""

from __future__ import annotations

import argparse
from pathlib import Path


def _detector_train(args: argparse.Namespace) -> int:
    """``detector train``; with ``--sprites`` (which ``sim.cli`` adds, with the ``composites``
    maker: this package does not import ``synth_data``) on domain-randomised composites beside
    or instead of a rendered dataset."""
    from detector.train import TrainConfig, train

    sprites = getattr(args, "sprites", None)
    if args.data is None and not sprites:
        raise ValueError("give a dataset folder, sprite banks (--sprites), or both")
    randomised = getattr(args, "randomised", None)
    if randomised is None:
        randomised = 1.0 if args.data is None else 0.0
    cfg = TrainConfig(iterations=args.iterations, batch=args.batch, seed=args.seed, threads=args.threads,
                      randomised=randomised if sprites else 0.0, lr=args.lr)
    composites = args.composites(sprites, cfg.crop) if sprites else None
    path = train(args.data, args.out, cfg, progress=not args.quiet, resume=not args.restart, init=args.init,
                 composites=composites)
    print(f"wrote {path}")
    return 0


def _detector_eval(args: argparse.Namespace) -> int:
    import json

    from detector.evaluate import evaluate
    from detector.infer import Detector

    detector = Detector(args.weights, threads=args.threads,
                        verifier=False if args.one_stage else args.verifier)
    result = evaluate(detector, args.data, limit=args.limit, progress=not args.quiet)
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
    detector = Detector(args.weights, camera, radius=args.radius, threshold=args.threshold,
                        verifier=False if args.one_stage else args.verifier)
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


def add_commands(sub: argparse._SubParsersAction) -> argparse._SubParsersAction:
    """Add this package's subcommands to the ``uvdar-escape`` parser (``sim.cli``); returns the
    ``detector`` command's own, to which ``sim.cli`` adds ``data`` (datasets render on Dask)."""
    p = sub.add_parser("detect", help="find the predator in RGB frames (CNN + bounding sphere)",
                       description="Run the predator detector on a video, an image folder or a ROS "
                                   "bag; rows frame,x1,y1,x2,y2,score,x,y,z (box in pixels, position "
                                   "of the bounding-sphere centre in the camera frame, m).")
    p.add_argument("input", help="video file, image folder, or ROS1/ROS2 bag")
    p.add_argument("--camera", required=True, help="camera calibration (ROS/OpenCV YAML or OCamCalib txt)")
    p.add_argument("--radius", type=float, default=0.5, help="bounding-sphere radius of the predator, m")
    p.add_argument("--weights", default=None, help="weights (.pt) or exported model (.onnx); default bundled")
    p.add_argument("--threshold", type=float, default=None,
                   help="detection score threshold (default: the detector's operating threshold)")
    p.add_argument("--verifier", default=None, help="second-stage verifier (.pt); default bundled")
    p.add_argument("--one-stage", action="store_true",
                   help="the network's own peaks and boxes, no verifier")
    p.add_argument("--topic", default=None, help="image topic of a ROS bag")
    p.add_argument("--out", required=True, help="output CSV")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_detect)

    p = sub.add_parser("detector", help="predator detector: datasets, training, evaluation, export",
                       description="Render detector datasets, train the CNN, evaluate it (COCO AP, "
                                   "range error), export it to ONNX.")
    dsub = p.add_subparsers(dest="detector_command", required=True, metavar="COMMAND")
    q = dsub.add_parser("train", help="train the detector from scratch (resumable)",
                        description="Train on a dataset folder; checkpoint.pt and detector.pt in --out.")
    q.add_argument("data", nargs="?", default=None, help="dataset folder (from 'detector data')")
    q.add_argument("--out", required=True, type=Path, help="output folder (reused to resume)")
    q.add_argument("--iterations", type=int, default=5000)
    q.add_argument("--lr", type=float, default=3e-3, help="peak learning rate of the one-cycle schedule")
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
    q.add_argument("--verifier", default=None, help="second-stage verifier (.pt); default bundled")
    q.add_argument("--one-stage", action="store_true", help="no verifier: the network's own peaks")
    q.add_argument("--limit", type=int, default=None, help="first N frames only")
    q.add_argument("--threads", type=int, default=2)
    q.add_argument("--out", default=None, help="write the full result as JSON")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_detector_eval)
    q = dsub.add_parser("export", help="export weights to ONNX", description="Export weights to ONNX.")
    q.add_argument("--weights", default=None, help="weights (.pt); default bundled")
    q.add_argument("--out", required=True, help="output .onnx")
    q.set_defaults(func=_detector_export)
    return dsub
