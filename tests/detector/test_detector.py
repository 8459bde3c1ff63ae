"""The bundled detector end to end: real frames, real weights, PyTorch and ONNX, the CLI."""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pytest
import torch

from detector.evaluate import coco_ap
from detector.geometry import box_iou, sphere_position
from detector.infer import Detector, export_onnx
from detector.model import CenterNet, ModelConfig, decode
from detector.train import gaussian_radius, targets
from detector.verify import BUNDLED_VERIFIER, Verifier, load_verifier
from detector.weights import BUNDLED_WEIGHTS, load_weights, save_weights
from sim.cli import main
from synth_data.predator import SPLITS, PredatorFrameRenderer
from uvdar.camera import default_rgb_camera

TEST_SEED = SPLITS["test"][0]


@pytest.fixture(scope="module")
def frames():
    """Frames of the test split (seeds never used in training) that hold a drone within 20 m."""
    r = PredatorFrameRenderer()
    out = []
    i = 0
    while len(out) < 12:
        f = r.render(TEST_SEED, 10_000 + i)
        i += 1
        if f.drones and f.drones[0].distance < 20 and not f.drones[0].truncated:
            out.append(f)
    return out


def test_bundled_weights_load_with_weights_only():
    model, meta = load_weights()
    assert isinstance(model, CenterNet) and not model.training
    assert 50_000 < sum(p.numel() for p in model.parameters()) < 1_000_000
    assert BUNDLED_WEIGHTS.stat().st_size < 5_000_000
    assert meta["train_config"]["iterations"] > 0


def test_bundled_verifier_loads_with_weights_only_and_is_the_default():
    model, meta = load_verifier()
    assert isinstance(model, Verifier) and not model.training
    assert BUNDLED_VERIFIER.stat().st_size < 5_000_000
    assert meta["windows"] > 10_000 and 0 < meta["positives"] < meta["windows"]
    assert 0.05 <= meta["operating_threshold"] <= 0.99
    det = Detector()
    assert det.verifier is not None and det.threshold == pytest.approx(meta["operating_threshold"])


def test_bundled_detector_finds_and_localises_drones(frames):
    # bench_detector measures the shipped weights on 1,000 test frames (recall at IoU 0.5 by
    # distance, range error); this checks a sample of 12 drones within 20 m against them.
    cam = default_rgb_camera()
    found, errors = 0, []
    for f, d in zip(frames, Detector(camera=cam).detect(np.stack([f.image for f in frames]))):
        truth = f.drones[0]
        if len(d) and box_iou(np.array(truth.box), d.boxes[:1])[0] >= 0.5:
            found += 1
            # Localise with the drone's apparent radius (half its mean silhouette width).
            p = sphere_position(d.boxes[:1], truth.apparent_radius, cam)[0]
            errors.append(abs(np.linalg.norm(p) - truth.distance) / truth.distance)
    # The benchmark: recall 0.85 within 20 m and a 9 % median range error (apparent radius);
    # a sample of 12 has the margin of a small sample.
    assert found >= 8
    assert np.median(errors) < 0.15


def test_onnx_export_matches_pytorch(tmp_path, frames):
    model, _ = load_weights()
    path = export_onnx(model, tmp_path / "d.onnx")
    imgs = np.stack([f.image for f in frames[:2]])
    a = Detector().raw(imgs)
    b = Detector(path).raw(imgs)
    assert torch.allclose(a, b, atol=1e-3)
    da, db = Detector().detect(imgs), Detector(path).detect(imgs)
    for x, y in zip(da, db):
        assert np.allclose(x.boxes, y.boxes, atol=0.05) and np.allclose(x.scores, y.scores, atol=1e-3)


def test_targets_decode_back_to_their_boxes():
    boxes = np.array([[40.0, 60.0, 72.0, 76.0], [150.0, 20.0, 157.0, 25.0]], np.float32)
    t = targets([boxes], 256)
    out = torch.zeros(1, 5, 64, 64)
    logit = torch.logit(t["heat"].clamp(1e-6, 1 - 1e-6))
    out[:, 0] = logit[0]
    out[:, 1:5] = t["reg"][0]
    dets = decode(out, k=5, threshold=0.5)[0].numpy()
    assert len(dets) == 2
    got = dets[np.argsort(dets[:, 0]), :4]
    assert np.allclose(got, boxes, atol=1e-4)
    assert gaussian_radius(8, 8) > gaussian_radius(2, 2) >= 0


def test_coco_ap_of_perfect_and_empty_predictions():
    gt = {
        "images": [{"id": 0, "width": 752, "height": 480}, {"id": 1, "width": 752, "height": 480}],
        "annotations": [
            {"id": 1, "image_id": 0, "category_id": 1, "bbox": [10, 10, 40, 20], "area": 800, "iscrowd": 0}
        ],
        "categories": [{"id": 1, "name": "drone"}],
    }
    perfect = {0: (np.array([[10.0, 10.0, 50.0, 30.0]]), np.array([0.9])), 1: (np.zeros((0, 4)), np.zeros(0))}
    assert coco_ap(gt, perfect)["AP50"] == pytest.approx(1.0)
    assert coco_ap(gt, {0: (np.zeros((0, 4)), np.zeros(0))})["AP50"] <= 0


def test_bad_weights_files(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable weights file"):
        load_weights(bad)
    other = tmp_path / "other.pt"
    torch.save({"hello": torch.zeros(2)}, other)
    with pytest.raises(ValueError, match="not a uvdar-escape detector"):
        load_weights(other)
    mismatched = tmp_path / "mismatch.pt"
    save_weights(CenterNet(ModelConfig(neck=16)), mismatched)
    blob = torch.load(mismatched, weights_only=True)
    blob["config"]["neck"] = 32
    torch.save(blob, mismatched)
    with pytest.raises(ValueError, match="do not match"):
        load_weights(mismatched)
    with pytest.raises(ValueError, match="no such weights"):
        load_weights(tmp_path / "missing.pt")


def test_detect_cli_writes_the_contract_csv(tmp_path, frames):
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, f in enumerate(frames[:4]):
        cv2.imwrite(str(folder / f"{k:03d}.png"), cv2.cvtColor(f.image, cv2.COLOR_RGB2BGR))
    out = tmp_path / "det.csv"
    cam = "uvdar/data/rgb_camera.yaml"
    args = ["detect", str(folder), "--camera", cam, "--radius", "0.4", "--out", str(out), "--quiet"]
    assert main(args) == 0
    rows = list(csv.DictReader(out.open()))
    assert list(rows[0].keys()) == ["frame", "x1", "y1", "x2", "y2", "score", "x", "y", "z"]
    # The rows are the library's detections of the same frames (PNG is lossless).
    expect = Detector(camera=default_rgb_camera(), radius=0.4).detect(np.stack([f.image for f in frames[:4]]))
    assert len(rows) == sum(len(d) for d in expect)
    for k, d in enumerate(expect):
        got = [r for r in rows if r["frame"] == str(k)]
        for r, box, p in zip(got, d.boxes, d.positions):
            assert np.allclose([float(r[c]) for c in ("x1", "y1", "x2", "y2")], box, atol=0.01)
            assert np.allclose([float(r[c]) for c in "xyz"], p, atol=2e-3)
    # --one-stage: the network's own peaks, as Detector(verifier=False) gives them.
    assert main(args + ["--one-stage"]) == 0
    one = Detector(camera=default_rgb_camera(), radius=0.4, verifier=False)
    expect = one.detect(np.stack([f.image for f in frames[:4]]))
    assert len(list(csv.DictReader(out.open()))) == sum(len(d) for d in expect)


def test_detect_cli_bad_input_exits_2_with_one_line(tmp_path, capsys):
    folder = tmp_path / "frames"
    folder.mkdir()
    (folder / "000.png").write_bytes(b"garbage")
    cam = "uvdar/data/rgb_camera.yaml"
    assert main(["detect", str(folder), "--camera", cam, "--out", str(tmp_path / "o.csv"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a readable image" in err[0]
    assert not (tmp_path / "o.csv").exists()
    # A camera model that does not match the frames.
    good = tmp_path / "good"
    good.mkdir()
    cv2.imwrite(str(good / "000.png"), np.zeros((480, 752, 3), np.uint8))
    small = tmp_path / "small.yaml"
    small.write_text(
        "image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: "
        "[500, 0, 320, 0, 500, 240, 0, 0, 1]}\n"
    )
    args = ["detect", str(good), "--camera", str(small), "--out", str(tmp_path / "o.csv"), "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "640x480" in err[0]
    corrupt = tmp_path / "w.pt"
    corrupt.write_bytes(b"\x00" * 100)
    assert (
        main(
            [
                "detect",
                str(good),
                "--camera",
                cam,
                "--weights",
                str(corrupt),
                "--out",
                str(tmp_path / "o.csv"),
            ]
        )
        == 2
    )
    assert "not a readable weights file" in capsys.readouterr().err
