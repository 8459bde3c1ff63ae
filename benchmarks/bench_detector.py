"""Predator detector on data its training did not draw from: AP by box size, recall, false
detections per empty frame, range error by distance, speed.

Renders (once, cached under ``--data``) three splits with pyrender: ``test`` (drone models
and backgrounds of the training families, other seeds), ``heldout`` (a drone family, octo,
and a background family, mountains, never in training) and ``unseen`` (the generalisation
test: its own drones, ducted quads in safety colours, over coast and mountain backgrounds,
a quarter of the frames empty; no part of its generator is in the training data, rendered
frames or domain-randomised composites); and composites of drone sprites of a seed no
training drew, over plain backgrounds with blobs (the quick test a user makes) and over every
background kind. Evaluates the weights (default: the bundled ones)
on each: COCO AP by pycocotools, AP50 by box size (< 16, 16-32, 32-96, > 96 px, and >= 16
px: the predator within about 25 m), and at the weights' operating threshold (the one
``detect`` writes at) recall at IoU 0.5 and false detections per empty frame; the relative
error of the bounding-sphere range (3.6)-(3.8) by distance bin. The detector is the two
stages (the network's peaks verified and boxed again by ``detector.verify``); the network
alone (``--one-stage`` of ``detect``) is evaluated on the same frames beside it, or, with
``--baseline WEIGHTS``, other weights. Speed: 752x480 frames one at a time on ``--threads``
cores, PyTorch and onnxruntime on the exported first stage, both with and without the
verifier.

Run: ``python benchmarks/bench_detector.py [--quick] [--verifier FILE] [--baseline WEIGHTS] [--out FILE]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _common import save_figure, write_result

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from detector.evaluate import average_precision, evaluate, operating_figures  # noqa: E402
from detector.infer import Detector, export_onnx  # noqa: E402
from detector.model import count_parameters  # noqa: E402
from detector.verify import load_verifier  # noqa: E402
from detector.weights import BUNDLED_WEIGHTS, load_weights  # noqa: E402
from sim.datasets import generate_predator_dataset  # noqa: E402
from synth_data.predator import PredatorFrameRenderer  # noqa: E402
from synth_data.randomise import ComposeOptions, SpriteBank, compose  # noqa: E402


def split(root: Path, name: str, count: int) -> Path:
    folder = root / f"{name}-{count}"
    if not (folder / "labels.csv").is_file():
        generate_predator_dataset(folder, name, count, workers=2, progress=True)
    return folder


COMPOSITE_STYLES = {"plain": ("plain",), "any": None}  # composite backgrounds: plain colours, every kind


def composited(detectors: dict[str, Detector], root: Path, count: int) -> dict:
    """Each detector on 752x480 composites (``synth_data.randomise``) of a sprite bank of a seed
    no training drew (drones of any colour and material, translucent rotors, 16-200 px, a
    quarter of the frames empty), over plain backgrounds with blobs and over every kind: AP50,
    and at the detector's operating threshold recall at IoU 0.5 and false detections per
    empty frame."""
    path = root / "sprites-200.npz"
    if not path.is_file():
        root.mkdir(parents=True, exist_ok=True)
        SpriteBank.render(400, 200, progress=True).save(path)
    bank = SpriteBank.load(path)
    out: dict = {name: {} for name in detectors}
    for style, kinds in COMPOSITE_STYLES.items():
        rng = np.random.default_rng(4242)
        options = ComposeOptions(p_empty=0.25, box_px=(16.0, 200.0), backgrounds=kinds)
        frames = [compose(rng, bank, 480, 752, options) for _ in range(count)]
        gts = [f[1].astype(np.float64) for f in frames]
        labels = pd.DataFrame([{"frame": k, "x1": b[0], "y1": b[1], "x2": b[2], "y2": b[3]}
                               for k, gt in enumerate(gts) for b in gt]
                              + [{"frame": k} for k, gt in enumerate(gts) if not len(gt)],
                              columns=["frame", "x1", "y1", "x2", "y2"])
        for name, det in detectors.items():
            preds = []
            for i in range(0, count, 8):
                found = det.detect(np.stack([f[0] for f in frames[i:i + 8]]), threshold=0.01)
                preds += [(d.boxes, d.scores) for d in found]
            figures = operating_figures(labels, dict(enumerate(preds)), det.threshold)
            out[name][style] = {"frames": count, "drones": len(labels.dropna()),
                                "AP50": average_precision(gts, preds),
                                "recall_iou50": figures["recall_iou50"],
                                "false_per_empty_frame": figures["false_per_empty_frame"],
                                "threshold": det.threshold}
    return out


def speed(detector: Detector, frames: np.ndarray, repeats: int) -> float:
    detector.detect(frames[0])  # warm-up
    start = time.perf_counter()
    for k in range(repeats):
        detector.detect(frames[k % len(frames)])
    return repeats / (time.perf_counter() - start)


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for name, res in results.items():
        rows = res["by_distance"]
        labels = [r["distance_bin"] for r in rows]
        axes[0].plot(
            labels,
            [100 * r["median_rel_error"] for r in rows],
            "o-",
            label=f"{name}: bounding radius (thesis)",
        )
        axes[0].plot(
            labels,
            [100 * r["median_rel_error_apparent"] for r in rows],
            "s--",
            label=f"{name}: apparent radius",
        )
        axes[1].plot(labels, [r["recall"] for r in rows], "o-", label=name)
    rows = results["test"]["by_distance"]
    axes[0].plot(
        [r["distance_bin"] for r in rows],
        [100 * r["median_rel_error_true_box"] for r in rows],
        "k:",
        label="test: true box, bounding radius",
    )
    axes[0].axhline(10, color="r", lw=0.8, ls="--", label="10 % target")
    axes[0].set_ylabel("median |range error| / range [%]")
    axes[1].set_ylabel("recall at IoU 0.5")
    for ax in axes:
        ax.set_xlabel("distance bin [m]")
        ax.tick_params(axis="x", rotation=30)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Predator detector on held-out frames")
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="300 test and 150 held-out frames")
    ap.add_argument("--weights", default=None, help="weights (.pt); default the bundled ones")
    ap.add_argument("--verifier", default=None, help="second stage (.pt); default the bundled one")
    ap.add_argument("--baseline", default=None,
                    help="other weights (.pt) evaluated on the same frames (default: the network alone)")
    ap.add_argument("--baseline-label", default=None, help="what the baseline weights are, for the report")
    ap.add_argument("--data", type=Path, default=Path("benchmarks/data/detector"), help="dataset cache")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_detector.json"))
    args = ap.parse_args(argv)
    counts = {"test": 300, "heldout": 150, "unseen": 200} if args.quick else \
        {"test": 1000, "heldout": 500, "unseen": 600}
    model, meta = load_weights(args.weights)
    results, baseline = {}, {}
    det = Detector(args.weights, threads=args.threads, verifier=args.verifier)
    if args.baseline:
        base = Detector(args.baseline, threads=args.threads)
    elif det.verifier is not None:
        base = Detector(args.weights, threads=args.threads, verifier=False)
        args.baseline = args.weights or BUNDLED_WEIGHTS.name
        args.baseline_label = "one stage (the network alone)"
    else:
        base = None
    for name, count in counts.items():
        folder = split(args.data, name, count)
        results[name] = evaluate(det, folder, progress=True)
        if base is not None:
            baseline[name] = evaluate(base, folder, progress=True)
    both = {"detector": det, **({"baseline": base} if base is not None else {})}
    composites = composited(both, args.data, 60 if args.quick else 200)
    frames = np.stack([PredatorFrameRenderer().render(99, i).image for i in range(8)])
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = export_onnx(model, Path(tmp) / "detector.onnx")
        ort = Detector(onnx_path, threads=args.threads, verifier=args.verifier)
        repeats = 40 if args.quick else 150
        fps = {"pytorch": speed(det, frames, repeats), "onnxruntime": speed(ort, frames, repeats)}
        if det.verifier is not None:  # the network alone, in the same run
            fps["pytorch_one_stage"] = speed(Detector(args.weights, threads=args.threads, verifier=False),
                                             frames, repeats)
            fps["onnxruntime_one_stage"] = speed(Detector(onnx_path, threads=args.threads, verifier=False),
                                                 frames, repeats)
        # The two back ends agree on the raw output.
        diff = float((det.raw(frames[:2]) - ort.raw(frames[:2])).abs().max())
    result = {
        "weights": str(args.weights or BUNDLED_WEIGHTS.name),
        "parameters": count_parameters(model),
        "training": meta,
        "frames_per_s_752x480": fps,
        "threads": args.threads,
        "onnx_max_abs_diff": diff,
        "operating_threshold": det.threshold,
        "verifier": ({"file": str(args.verifier or "bundled"),
                      "parameters": count_parameters(load_verifier(args.verifier)[0]),
                      "training": det.verifier_meta.get("train_config"),
                      "train_seconds": det.verifier_meta.get("train_seconds"),
                      "windows": det.verifier_meta.get("windows")} if det.verifier is not None else None),
        **results,
        "composites": composites["detector"],
        "baseline": ({"composites": composites.get("baseline"), "weights": str(args.baseline),
                      "label": args.baseline_label or Path(args.baseline).name,
                      "operating_threshold": base.threshold, "training": base.meta.get("train_config"),
                      **baseline} if base is not None else None),
        "quick": args.quick,
    }
    write_result(args.out, result)
    plot(results, args.out.with_suffix(".png"))
    for label, table in (("", results), ("baseline ", baseline)):
        for name, res in table.items():
            c, o = res["coco"], res["operating"]
            print(
                f"{label}{name}: AP50 {c['AP50']:.3f}, >= 16 px {c['AP50_>=16']:.3f}; "
                f"at {o['threshold']:.2f}: "
                f"recall >= 16 px {o['recall_iou50_16px']:.3f}, false per empty frame "
                f"{o['false_per_empty_frame']:.3f}; median range error <= 20 m "
                f"{100 * res['median_rel_range_error_upto_20m']:.1f} % (bounding radius), "
                f"{100 * res['median_rel_range_error_upto_20m_apparent_radius']:.1f} % (apparent radius)"
            )
    for label, table in composites.items():
        for style, r in table.items():
            print(f"{label} composites ({style} backgrounds): AP50 {r['AP50']:.3f}; at {r['threshold']:.2f}: "
                  f"recall {r['recall_iou50']:.3f}, false per empty frame {r['false_per_empty_frame']:.3f}")
    print("frames/s: " + ", ".join(f"{k} {v:.1f}" for k, v in fps.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
