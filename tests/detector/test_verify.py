"""The second stage: windows, box coding, training that resumes, and the two stages in ``Detector``."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from detector import verify
from detector.infer import Detector
from detector.verify import (
    SIZE,
    Verifier,
    VerifierTrainConfig,
    crop_windows,
    decode_boxes,
    encode,
    load_verifier,
    nms,
    save_verifier,
    train_verifier,
    windows_for_training,
    windows_of,
)
from sim.cli import main
from synth_data.randomise import CompositeSampler


def test_windows_are_square_around_the_box_and_never_tiny():
    boxes = np.array([[100.0, 50.0, 140.0, 70.0], [10.0, 10.0, 12.0, 13.0]])
    win = windows_of(boxes)
    side = win[:, 2] - win[:, 0]
    assert np.array_equal(side, win[:, 3] - win[:, 1])
    assert side[0] == pytest.approx(64.0) and side[1] == pytest.approx(verify.MIN_SIDE)
    centre = (win[:, :2] + win[:, 2:]) / 2
    assert np.abs(centre - (boxes[:, :2] + boxes[:, 2:]) / 2).max() <= 0.5  # whole pixels


def test_crop_windows_resamples_and_continues_the_frame_edge():
    img = np.zeros((120, 160, 3), np.uint8)
    img[:, :80] = (200, 0, 0)  # left half red, right half black
    win = np.array([[60.0, 40.0, 100.0, 80.0],  # across the boundary
                    [-30.0, -30.0, 10.0, 10.0],  # mostly outside the top-left corner: red
                    [500.0, 500.0, 520.0, 520.0]])  # wholly outside: the nearest pixel, black
    out = crop_windows(img, win)
    assert out.shape == (3, SIZE, SIZE, 3) and out.dtype == np.uint8
    assert out[0, :, :SIZE // 2 - 1, 0].min() == 200 and out[0, :, SIZE // 2 + 1:].max() == 0
    assert (out[1, ..., 0] == 200).all()
    assert (out[2] == 0).all()


def test_box_coding_round_trips():
    rng = np.random.default_rng(3)
    corners = np.sort(rng.uniform(0, 300, (50, 2, 2)), axis=1)  # (box, low/high, x/y)
    boxes = corners.reshape(50, 4)[:, [0, 1, 2, 3]]
    w, h = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
    boxes = boxes[(w > 3) & (h > 3) & (np.maximum(w, h) < 20 * np.minimum(w, h))]
    win = windows_of(boxes + rng.normal(0, 2, boxes.shape))
    assert np.allclose(decode_boxes(win, encode(win, boxes)), boxes, atol=1e-3)


def test_nms_keeps_the_best_of_overlapping_boxes():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [50, 50, 60, 60], [0, 0, 10, 10.5]], float)
    assert nms(boxes, np.array([0.5, 0.9, 0.3, 0.2])).tolist() == [1, 2]


def test_window_labels_want_a_drone_centred_at_the_window_scale():
    gt = np.array([[100.0, 100.0, 120.0, 120.0]])  # 20 px, centre (110, 110)
    win = np.array([[94.0, 94.0, 126.0, 126.0],  # 32 px, centred: positive
                    [98.0, 98.0, 130.0, 130.0],  # centre 4 px (1/8 of the side) off: positive
                    [104.0, 104.0, 136.0, 136.0],  # 10 px (0.31 of the side) off: ambiguous
                    [60.0, 60.0, 160.0, 160.0],  # the drone a fifth of the side: ambiguous
                    [-40.0, -40.0, 260.0, 260.0],  # the drone 1/15 of the side: another scale, negative
                    [300.0, 300.0, 332.0, 332.0]])  # elsewhere: negative
    label, row = verify.window_labels(win, gt)
    assert label.tolist() == [1, 1, -1, -1, 0, 0] and (row[label > 0] == 0).all()
    assert verify.window_labels(win, np.zeros((0, 4)))[0].tolist() == [0] * 6


def test_training_windows_label_drones_and_other_things(bank_file):
    sampler = CompositeSampler([bank_file], 192)
    x, y, t = windows_for_training(sampler, lambda imgs: [(np.zeros((0, 4)), np.zeros(0))] * len(imgs),
                                   np.random.default_rng(0), 12)
    assert x.shape[1:] == (SIZE, SIZE, 3) and len(x) == len(y) == len(t)
    assert 0 < y.mean() < 1
    # The jittered drone boxes: their targets bring the box back within a quarter of the window.
    assert np.abs(t[y > 0, :2]).max() <= 0.25
    assert (t[y == 0] == 0).all()


def test_verifier_training_resumes_to_the_same_weights(bank_file, tmp_path):
    sampler = CompositeSampler([bank_file], 160)
    first = Detector(verifier=False, max_detections=6)

    def proposer(images):
        return [(d.boxes, d.scores) for d in first.detect(images, threshold=0.05)]

    cfg = VerifierTrainConfig(frames=24, epochs=2, batch=64, seed=4, validation=0.2)
    torch.manual_seed(0)
    whole = train_verifier(sampler, proposer, tmp_path / "whole", cfg, progress=False)
    torch.manual_seed(0)
    ckpt = train_verifier(sampler, proposer, tmp_path / "parts", cfg, progress=False, stop_after_epoch=1)
    assert ckpt.name == "checkpoint.pt" and not (tmp_path / "parts" / "verifier.pt").exists()
    resumed = train_verifier(sampler, proposer, tmp_path / "parts", cfg, progress=False)
    a, meta = load_verifier(whole)
    b, _ = load_verifier(resumed)
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(va, vb), k
    log = (tmp_path / "parts" / "train_log.csv").read_text().splitlines()
    assert log[0].startswith("epoch,loss") and len(log) == 3  # one row per epoch, across the resume
    assert meta["windows"] > 0 and 0 < meta["positives"] < meta["windows"]


def test_detector_with_a_verifier_reports_its_boxes_and_threshold(tmp_path):
    torch.manual_seed(1)
    model = Verifier()
    with torch.no_grad():  # a verifier that says "drone" everywhere, boxes as the window's centre half
        model.head[-1].weight.zero_()
        model.head[-1].bias.copy_(torch.tensor([5.0, 0.0, 0.0, np.log(0.5), np.log(0.5)]))
    path = save_verifier(model, tmp_path / "v.pt", {"operating_threshold": 0.6})
    img = np.random.default_rng(0).integers(0, 255, (480, 752, 3), np.uint8)
    two = Detector(verifier=path, proposal_threshold=0.0, proposals=5, first_weight=0.0, box_blend=1.0)
    assert two.threshold == pytest.approx(0.6)
    (d,) = two.detect(img)
    assert 1 <= len(d) <= 5 and (d.scores > 0.99).all()
    # Square boxes, half the window's side.
    assert np.allclose(d.boxes[:, 2] - d.boxes[:, 0], d.boxes[:, 3] - d.boxes[:, 1])
    one = Detector(verifier=False)
    assert one.verifier is None and one.threshold == pytest.approx(one.meta.get("operating_threshold", 0.3))


def test_bad_verifier_files(tmp_path):
    with pytest.raises(ValueError, match="no such verifier"):
        load_verifier(tmp_path / "none.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a file of ours")
    with pytest.raises(ValueError, match="not a readable verifier"):
        Detector(verifier=tmp_path / "junk.pt")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a uvdar-escape verifier"):
        load_verifier(tmp_path / "other.pt")


def test_verifier_cli_trains_and_calibrate_writes_its_threshold(bank_file, tmp_path, capsys):
    out = tmp_path / "v"
    assert main(["detector", "verifier", "--sprites", str(bank_file), "--randomised", "1", "--frames", "16",
                 "--epochs", "1", "--out", str(out), "--quiet"]) == 0
    assert (out / "verifier.pt").is_file()
    assert main(["detector", "calibrate", "--verifier", str(out / "verifier.pt"), "--sprites", str(bank_file),
                 "--frames", "4", "--quiet"]) == 0
    _, meta = load_verifier(out / "verifier.pt")
    assert 0.05 <= meta["operating_threshold"] <= 0.99
    assert Detector(verifier=out / "verifier.pt").threshold == pytest.approx(meta["operating_threshold"])
    assert main(["detector", "verifier", "--sprites", str(bank_file), "--out", str(out), "--quiet"]) == 2
    assert "randomised 1" in capsys.readouterr().err
