"""Evaluating the detector on a rendered split: COCO AP (pycocotools) and range error.

Range error: each drone whose box is inside the frame (not truncated) is matched to
the best-scoring detection with IoU >= 0.5; its distance by (3.6)-(3.8) from the
detected box is compared with the true distance, twice: with the drone's bounding-
sphere radius (the thesis), and with its apparent radius (half its mean silhouette
width, ``synth_data.drones.apparent_radius``: a drone does not fill its bounding
sphere, so the thesis' radius makes its box look too small and the range too long).
The formula on the true box separates the method's own error from the detector's.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from tqdm import tqdm

from detector.geometry import box_iou, sphere_position
from detector.infer import Detector
from detector.verify import load_verifier, save_verifier
from detector.weights import load_weights, save_weights
from uvdar.camera import CameraModel, default_rgb_camera

DISTANCE_BINS = (2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0)
COCO_STATS = ("AP", "AP50", "AP75", "AP_small", "AP_medium", "AP_large")
# Box size bins of AP50 (sqrt of the box area, px): far drones are the small ones; ">=16" is
# the predator within about 25 m (beyond the escape's d_E2 = 15 m).
SIZE_BINS = {"all": (0.0, 1e5), "<16": (0.0, 16.0), "16-32": (16.0, 32.0), "32-96": (32.0, 96.0),
             ">96": (96.0, 1e5), ">=16": (16.0, 1e5)}


def load_split(root: str | Path) -> tuple[pd.DataFrame, dict]:
    root = Path(root)
    for name in ("labels.csv", "coco.json"):
        if not (root / name).is_file():
            raise ValueError(f"{root}: not a detector dataset (no {name})")
    return pd.read_csv(root / "labels.csv"), json.loads((root / "coco.json").read_text())


def predict(
    detector: Detector,
    root: str | Path,
    frames: list[int],
    images: list[str],
    batch: int = 8,
    progress: bool = True,
    threshold: float | None = None,
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Boxes and scores (above ``threshold``, default the detector's) per frame of a dataset folder."""
    root = Path(root)
    out = {}
    for i in tqdm(range(0, len(frames), batch), desc="detect", unit="batch", disable=not progress):
        imgs = []
        for name in images[i : i + batch]:
            img = cv2.imread(str(root / name), cv2.IMREAD_COLOR)
            if img is None:
                raise ValueError(f"{root / name}: unreadable image")
            imgs.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        for f, d in zip(frames[i : i + batch], detector.detect(np.stack(imgs), threshold)):
            out[f] = (d.boxes, d.scores)
    return out


def coco_ap(gt: dict, preds: dict[int, tuple[np.ndarray, np.ndarray]]) -> dict[str, float]:
    """COCO bbox AP of ``preds`` against the ground truth dict, through pycocotools; with
    ``AP50_<bin>`` for the box sizes of ``SIZE_BINS`` (NaN where a bin holds no drone)."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    results = [
        {
            "image_id": int(f),
            "category_id": 1,
            "score": float(s),
            "bbox": [float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])],
        }
        for f, (boxes, scores) in preds.items()
        for b, s in zip(boxes, scores)
    ]
    with contextlib.redirect_stdout(io.StringIO()):
        coco = COCO()
        coco.dataset = gt
        coco.createIndex()
        dets = coco.loadRes(results) if results else COCO()
        ev = COCOeval(coco, dets, "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
        stats = {k: float(v) for k, v in zip(COCO_STATS, ev.stats[:6])}
        sized = COCOeval(coco, dets, "bbox")
        sized.params.areaRng = [[lo**2, hi**2] for lo, hi in SIZE_BINS.values()]
        sized.params.areaRngLbl = list(SIZE_BINS)
        sized.evaluate()
        sized.accumulate()
    # precision (iou thresholds, recall points, classes, areas, max detections): IoU 0.5, 100 dets
    precision = sized.eval["precision"][0, :, 0, :, -1]
    for k, name in enumerate(SIZE_BINS):
        p = precision[:, k]
        stats[f"AP50_{name}"] = float(p[p > -1].mean()) if (p > -1).any() else float("nan")
    return stats


def operating_figures(labels: pd.DataFrame, preds: dict[int, tuple[np.ndarray, np.ndarray]],
                      threshold: float) -> dict[str, float]:
    """At score ``threshold``: recall at IoU 0.5 of all drones and of those of >= 16 px (the
    square root of the box area), false detections per empty frame and per frame (a detection
    matching no drone)."""
    found, found16, false, empty_false = [], [], 0, 0
    frames = labels.drop_duplicates("frame")
    empty = set(frames.loc[frames["x1"].isna(), "frame"])
    boxes_of = {int(f): g[["x1", "y1", "x2", "y2"]].to_numpy(float)
                for f, g in labels.dropna(subset=["x1"]).groupby("frame")}
    for f in frames["frame"]:
        gt = boxes_of.get(int(f), np.zeros((0, 4)))
        boxes, scores = preds.get(int(f), (np.zeros((0, 4)), np.zeros(0)))
        keep = scores >= threshold
        hits, used = _matches(gt, boxes[keep], scores[keep], 0.5)
        false += int((~hits).sum())
        empty_false += int((~hits).sum()) if int(f) in empty else 0
        size = np.sqrt((gt[:, 2] - gt[:, 0]) * (gt[:, 3] - gt[:, 1]))
        found += list(used)
        found16 += list(used[size >= 16])
    return {"threshold": threshold, "recall_iou50": float(np.mean(found)) if found else float("nan"),
            "recall_iou50_16px": float(np.mean(found16)) if found16 else float("nan"),
            "empty_frames": len(empty), "false_per_empty_frame": empty_false / max(len(empty), 1),
            "false_per_frame": false / max(len(frames), 1)}


def choose_threshold(empty_scores: list[np.ndarray], per_frame: float = 0.02) -> float:
    """The lowest score threshold at which frames without a drone get at most ``per_frame``
    false detections on average; ``empty_scores``: the detection scores of each empty frame."""
    scores = np.sort(np.concatenate([np.asarray(s, float) for s in empty_scores] + [np.zeros(0)]))[::-1]
    allowed = int(np.floor(per_frame * len(empty_scores)))  # detections the frames may hold in all
    if len(scores) <= allowed:
        return 0.05
    return float(min(max(scores[allowed] + 1e-4, 0.05), 0.99))


def average_precision(gt: list[np.ndarray], preds: list[tuple[np.ndarray, np.ndarray]],
                      iou: float = 0.5) -> float:
    """AP at IoU ``iou`` of one class (all-point interpolation, as COCO and VOC 2010 on): ``gt``
    the ``(n,4)`` boxes of each image, ``preds`` its (boxes, scores). NaN without ground truth."""
    total = sum(len(g) for g in gt)
    if total == 0:
        return float("nan")
    scores, hits = [], []
    for boxes, (pb, ps) in zip(gt, preds):
        scores.append(np.sort(ps)[::-1] if len(ps) else np.zeros(0))
        hits.append(_matches(boxes, pb, ps, iou)[0])
    scores, hits = np.concatenate(scores), np.concatenate(hits)
    if not len(hits):
        return 0.0
    order = np.argsort(-scores, kind="stable")
    tp = np.cumsum(hits[order])
    recall = tp / total
    precision = tp / np.arange(1, len(tp) + 1)
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    return float(np.sum(np.diff(np.concatenate([[0.0], recall])) * envelope))


def _matches(gt: np.ndarray, boxes: np.ndarray, scores: np.ndarray,
             iou: float) -> tuple[np.ndarray, np.ndarray]:
    """Greedy matching of one image's detections to its ``(n,4)`` drones, best score first (as
    COCO): per detection in that order whether it found a drone not found before at IoU >=
    ``iou``, and per drone whether it was found."""
    used = np.zeros(len(gt), bool)
    order = np.argsort(-scores, kind="stable")
    hits = np.zeros(len(order), bool)
    for n, k in enumerate(order):
        if len(gt):
            ious = np.where(used, -1.0, box_iou(boxes[k], gt))
            j = int(np.argmax(ious))
            if ious[j] >= iou:
                used[j] = hits[n] = True
    return hits, used


def range_table(
    labels: pd.DataFrame,
    preds: dict[int, tuple[np.ndarray, np.ndarray]],
    camera: CameraModel,
    score_threshold: float = 0.3,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per drone: matched or not, range from the detected and from the true box; and the
    table by distance bin (count, recall, median and 90th percentile relative error)."""
    gt = labels.dropna(subset=["x1"])
    gt = gt[~gt["truncated"].astype(bool)]
    rows = []
    for r in gt.itertuples():
        true_box = np.array([r.x1, r.y1, r.x2, r.y2])
        boxes, scores = preds.get(int(r.frame), (np.zeros((0, 4)), np.zeros(0)))
        keep = scores >= score_threshold
        boxes, scores = boxes[keep], scores[keep]
        apparent = getattr(r, "apparent_radius", np.nan)
        row = {
            "frame": int(r.frame),
            "distance": r.distance,
            "radius": r.radius,
            "family": r.family,
            "width_px": r.x2 - r.x1,
        }
        row["range_true_box"] = float(np.linalg.norm(sphere_position(true_box, r.radius, camera)[0]))
        ious = box_iou(true_box, boxes) if len(boxes) else np.zeros(0)
        row["range"] = row["range_apparent"] = np.nan
        row["matched"] = bool(len(ious) and ious.max() >= 0.5)
        if row["matched"]:
            best = boxes[np.argmax(np.where(ious >= 0.5, scores, -1))]
            row["range"] = float(np.linalg.norm(sphere_position(best, r.radius, camera)[0]))
            row["range_apparent"] = float(np.linalg.norm(sphere_position(best, apparent, camera)[0]))
        rows.append(row)
    per = pd.DataFrame(rows)
    for col, src in (
        ("rel_error", "range"),
        ("rel_error_apparent", "range_apparent"),
        ("rel_error_true_box", "range_true_box"),
    ):
        per[col] = (per[src] - per["distance"]).abs() / per["distance"]
    bins = pd.cut(per["distance"], DISTANCE_BINS, include_lowest=True)
    table = (
        per.groupby(bins, observed=False)
        .agg(
            drones=("distance", "size"),
            recall=("matched", "mean"),
            median_rel_error=("rel_error", "median"),
            p90_rel_error=("rel_error", lambda s: s.quantile(0.9)),
            median_rel_error_apparent=("rel_error_apparent", "median"),
            median_rel_error_true_box=("rel_error_true_box", "median"),
        )
        .reset_index()
    )
    table["distance_bin"] = table["distance"].astype(str)
    return per, table.drop(columns="distance")


def evaluate(
    detector: Detector,
    root: str | Path,
    camera: CameraModel | None = None,
    batch: int = 8,
    limit: int | None = None,
    progress: bool = True,
) -> dict:
    """COCO AP and the range table of ``detector`` on the dataset folder ``root``."""
    labels, gt = load_split(root)
    camera = camera or default_rgb_camera()
    frames = labels.drop_duplicates("frame").sort_values("frame")
    if limit is not None:
        frames = frames.iloc[:limit]
        keep = set(frames["frame"])
        labels = labels[labels["frame"].isin(keep)]
        gt = {
            **gt,
            "images": [i for i in gt["images"] if i["id"] in keep],
            "annotations": [a for a in gt["annotations"] if a["image_id"] in keep],
        }
    # AP is computed over every score the network gives (threshold 0.01), as COCO intends.
    preds = predict(detector, root, list(frames["frame"]), list(frames["image"]), batch, progress,
                    threshold=min(detector.threshold, 0.01))
    ap = coco_ap(gt, preds)
    per, table = range_table(labels, preds, camera, detector.threshold)
    upto20 = per[per["distance"] <= 20.0]
    return {
        "frames": len(frames),
        "drones": int(labels["x1"].notna().sum()),
        "coco": ap,
        "operating": operating_figures(labels, preds, detector.threshold),
        "median_rel_range_error_upto_20m": float(upto20["rel_error"].median()),
        "median_rel_range_error_upto_20m_apparent_radius": float(upto20["rel_error_apparent"].median()),
        "median_rel_range_error_all": float(per["rel_error"].median()),
        "recall_iou50": float(per["matched"].mean()),
        "by_distance": table.to_dict(orient="records"),
        "by_family": per.groupby("family")
        .agg(
            drones=("distance", "size"), recall=("matched", "mean"), median_rel_error=("rel_error", "median")
        )
        .reset_index()
        .to_dict(orient="records"),
    }


def calibrate_threshold(weights: str | Path | None, frames, count: int, per_frame: float = 0.02,
                        batch: int = 8, progress: bool = True, verifier: str | Path | None = None) -> float:
    """Choose the operating threshold of ``weights`` (``choose_threshold`` on ``count`` frames
    without a drone from ``frames(count, width, height)``, RGB at the detector's 752x480) and
    write it into their metadata (``Detector`` and ``detect`` use it by default); with a
    ``verifier``, the threshold of the two stages, written into the verifier's; returns it."""
    camera = default_rgb_camera()
    detector = Detector(weights, threshold=0.01, verifier=verifier if verifier is not None else False)
    scores, chunk = [], []
    for img in tqdm(frames(count, camera.width, camera.height), total=count, desc="empty frames",
                    unit="frame", disable=not progress):
        chunk.append(img)
        if len(chunk) == batch:
            scores += [d.scores for d in detector.detect(np.stack(chunk))]
            chunk = []
    if chunk:
        scores += [d.scores for d in detector.detect(np.stack(chunk))]
    threshold = choose_threshold(scores, per_frame)
    rule = f"{per_frame:g} false detections a frame, {count} frames, no drone"
    if verifier is not None:
        model, meta = load_verifier(verifier)
        save_verifier(model, verifier, {**meta, "operating_threshold": threshold,
                                        "operating_threshold_rule": rule,
                                        "first_stage": str(weights) if weights is not None else "bundled"})
        return threshold
    model, meta = load_weights(weights)
    meta["operating_threshold"] = threshold
    meta["operating_threshold_rule"] = rule
    save_weights(model, weights, meta)
    return threshold
