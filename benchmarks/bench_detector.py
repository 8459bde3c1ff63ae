"""Predator detector on held-out data: COCO AP, range error by distance, speed.

Renders (once, cached under ``--data``) the ``test`` split (drone models and
backgrounds of the training families, other seeds: nothing shared with training)
and the ``heldout`` split (a drone family, octo, and a background family,
mountains, never seen in training), then evaluates the weights (default: the
bundled ones) on both: COCO AP by pycocotools (AP, AP50, AP75, AP for small boxes,
area < 32^2 px), recall at IoU 0.5 and the relative error of the bounding-sphere
range (3.6)-(3.8) by distance bin. Speed: 752x480 frames one at a time on
``--threads`` cores, PyTorch and onnxruntime on the exported model.

Run: ``python benchmarks/bench_detector.py [--quick] [--out FILE]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import save_figure, write_result

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from detector.evaluate import evaluate  # noqa: E402
from detector.infer import Detector, export_onnx  # noqa: E402
from detector.model import count_parameters  # noqa: E402
from detector.weights import BUNDLED_WEIGHTS, load_weights  # noqa: E402
from sim.datasets import generate_predator_dataset  # noqa: E402
from synth_data.predator import PredatorFrameRenderer  # noqa: E402


def split(root: Path, name: str, count: int) -> Path:
    folder = root / f"{name}-{count}"
    if not (folder / "labels.csv").is_file():
        generate_predator_dataset(folder, name, count, workers=2, progress=True)
    return folder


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
    ap.add_argument("--data", type=Path, default=Path("benchmarks/data/detector"), help="dataset cache")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_detector.json"))
    args = ap.parse_args(argv)
    n_test, n_held = (300, 150) if args.quick else (1000, 500)
    model, meta = load_weights(args.weights)
    results = {}
    det = Detector(args.weights, threads=args.threads)
    for name, count in (("test", n_test), ("heldout", n_held)):
        results[name] = evaluate(det, split(args.data, name, count), progress=True)
    frames = np.stack([PredatorFrameRenderer().render(99, i).image for i in range(8)])
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = export_onnx(model, Path(tmp) / "detector.onnx")
        ort = Detector(onnx_path, threads=args.threads)
        repeats = 40 if args.quick else 150
        fps = {"pytorch": speed(det, frames, repeats), "onnxruntime": speed(ort, frames, repeats)}
        # The two back ends agree on the raw output.
        diff = float((det.raw(frames[:2]) - ort.raw(frames[:2])).abs().max())
    result = {
        "weights": str(args.weights or BUNDLED_WEIGHTS.name),
        "parameters": count_parameters(model),
        "training": meta,
        "frames_per_s_752x480": fps,
        "threads": args.threads,
        "onnx_max_abs_diff": diff,
        **results,
        "quick": args.quick,
    }
    write_result(args.out, result)
    plot(results, args.out.with_suffix(".png"))
    for name, res in results.items():
        c = res["coco"]
        print(
            f"{name}: AP {c['AP']:.3f} AP50 {c['AP50']:.3f} AP_small {c['AP_small']:.3f}; median range error "
            f"<= 20 m {100 * res['median_rel_range_error_upto_20m']:.1f} % (bounding radius), "
            f"{100 * res['median_rel_range_error_upto_20m_apparent_radius']:.1f} % (apparent radius)"
        )
    print(f"frames/s: PyTorch {fps['pytorch']:.1f}, onnxruntime {fps['onnxruntime']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
