"""Domain randomisation: sprites, composites, training on them, and the operating threshold."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from detector.evaluate import average_precision, choose_threshold, operating_figures
from detector.infer import Detector
from detector.train import MixedSampler, TrainConfig, train
from detector.weights import BUNDLED_WEIGHTS, load_weights, save_weights
from sim.cli import main
from synth_data.drones import HELD_OUT_FAMILIES, TRAIN_FAMILIES, UNSEEN_FAMILIES, random_drone
from synth_data.predator import SPLITS, PredatorFrameRenderer
from synth_data.randomise import (
    ComposeOptions,
    CompositeSampler,
    SpriteBank,
    SpriteRenderer,
    _random_background,
    compose,
)


@pytest.fixture(scope="module")
def bank(bank_file):
    return SpriteBank.load(bank_file)


def test_sprites_hold_their_drone_inside_the_box(bank):
    assert len(bank) == 12
    for s in bank.sprites:
        h, w = s.coverage.shape
        assert s.colour.shape == (h, w, 3) and 0 <= s.coverage.min() and s.coverage.max() <= 1.0 + 1e-6
        x1, y1, x2, y2 = s.box
        assert 0 <= x1 < x2 <= w and 0 <= y1 < y2 <= h
        covered = np.nonzero(s.coverage > 0.02)
        assert covered[1].min() >= np.floor(x1) and covered[1].max() < np.ceil(x2)
        assert covered[0].min() >= np.floor(y1) and covered[0].max() < np.ceil(y2)
        # Premultiplied: no colour where nothing covers.
        assert np.all(s.colour[s.coverage == 0] == 0)


def test_spinning_rotors_are_translucent_and_colours_vary():
    r = SpriteRenderer()
    sprites = [r.render(np.random.default_rng([77, i])) for i in range(10)]
    # Where a translucent disc lies over the background the coverage is neither 0 nor 1.
    partial = [np.mean((s.coverage > 0.05) & (s.coverage < 0.7)) for s in sprites]
    assert max(partial) > 0.05
    mean_colour = [s.colour[s.coverage > 0.95].mean(axis=0) for s in sprites if (s.coverage > 0.95).any()]
    assert np.ptp(np.array(mean_colour), axis=0).max() > 60  # not one palette of greys


def test_bank_round_trip_and_bad_files(bank, bank_file, tmp_path):
    again = SpriteBank.load(bank_file)
    assert [s.box for s in again.sprites] == [s.box for s in bank.sprites]
    with pytest.raises(ValueError, match="no such sprite bank"):
        SpriteBank.load(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    np.savez(bad, hello=np.zeros(2))
    with pytest.raises(ValueError, match="not a sprite bank"):
        SpriteBank.load(bad)
    with pytest.raises(ValueError, match="at least one sprite"):
        SpriteBank([])


def test_composites_are_seeded_and_their_boxes_hold_drones(bank):
    a, boxes = compose(np.random.default_rng(3), bank, 192, 256)
    b, again = compose(np.random.default_rng(3), bank, 192, 256)
    assert a.shape == (192, 256, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b) and np.array_equal(boxes, again)
    counts = []
    for seed in range(40):
        img, boxes = compose(np.random.default_rng(seed), bank, 256, 256, ComposeOptions(p_empty=0.0))
        counts.append(len(boxes))
        assert ((boxes >= 0) & (boxes <= 256)).all()
        assert (boxes[:, 2] - boxes[:, 0] >= 2).all() and (boxes[:, 3] - boxes[:, 1] >= 2).all()
    assert min(counts) >= 0 and max(counts) >= 2 and np.mean(counts) > 0.8
    for seed in range(5):
        _, none = compose(np.random.default_rng(seed), bank, 128, 128, ComposeOptions(p_empty=1.0))
        assert len(none) == 0
    with pytest.raises(ValueError, match="p_empty"):
        ComposeOptions(p_empty=2.0)


def test_composites_draw_the_background_kinds_asked_for():
    for seed in range(4):
        # A plain background is one colour per row (a vertical gradient); the others are not.
        plain = _random_background(np.random.default_rng(seed), 64, 80, ("plain",))
        assert np.ptp(plain, axis=1).max() < 1e-3
        for kind in ("texture", "mosaic", "strokes"):
            other = _random_background(np.random.default_rng(seed), 64, 80, (kind,))
            assert np.ptp(other, axis=1).max() > 1.0
    with pytest.raises(ValueError, match="backgrounds"):
        ComposeOptions(backgrounds=("nebula",))


def test_a_pasted_drone_changes_the_pixels_of_its_box(bank):
    o = ComposeOptions(p_empty=0.0, p_occlude=0.0, distractors=0.0, box_px=(40.0, 60.0))
    img, boxes = compose(np.random.default_rng(11), bank, 256, 256, o)
    assert len(boxes) >= 1
    x1, y1, x2, y2 = boxes[0].astype(int)
    inside = np.abs(img[y1:y2, x1:x2].astype(int) - img[y1:y2, x1:x2].astype(int).mean(axis=(0, 1)))
    assert inside.max() > 25  # the drone stands out of what lies around it


def test_the_unseen_family_is_in_no_training_data():
    assert not set(UNSEEN_FAMILIES) & set(TRAIN_FAMILIES + HELD_OUT_FAMILIES)
    unseen, train_opts = SPLITS["unseen"][1], SPLITS["train"][1]
    assert set(unseen.drone_families) == set(UNSEEN_FAMILIES)
    assert not set(unseen.backgrounds) & set(train_opts.backgrounds)
    drone = random_drone(np.random.default_rng(2), "ducted")
    assert {p.kind for p in drone.parts} >= {"ellipsoid", "ring"}
    frame = PredatorFrameRenderer(options=unseen).render(SPLITS["unseen"][0], 1)
    assert all(d.family == "ducted" for d in frame.drones)


def test_average_precision_of_known_rankings():
    gt = [np.array([[0, 0, 10, 10]], float), np.array([[20, 20, 30, 30]], float), np.zeros((0, 4))]
    hit = (np.array([[0, 0, 10, 10]], float), np.array([0.9]))
    hit2 = (np.array([[20, 20, 30, 30]], float), np.array([0.8]))
    false = (np.array([[50, 50, 60, 60]], float), np.array([0.95]))
    none = (np.zeros((0, 4)), np.zeros(0))
    assert average_precision(gt, [hit, hit2, none]) == pytest.approx(1.0)
    # A false detection ranked first: precision 1/2 at recall 1/2, 2/3 at recall 1; the
    # interpolated precision at recall 1/2 is the best at any higher recall, 2/3.
    assert average_precision(gt, [hit, hit2, false]) == pytest.approx(2 / 3)
    assert average_precision(gt, [none, none, none]) == 0.0


def test_threshold_choice_and_operating_figures():
    empty = [np.array([0.9, 0.2]), np.array([0.4]), np.zeros(0), np.array([0.1])]
    # 4 frames at most 0.25 false detections each: one detection in all may pass.
    t = choose_threshold(empty, per_frame=0.25)
    assert 0.4 < t <= 0.9
    assert sum(int((s >= t).sum()) for s in empty) <= 1
    labels = pd.DataFrame({"frame": [0, 1, 2], "x1": [0.0, 0.0, np.nan], "y1": [0.0, 0.0, np.nan],
                           "x2": [20.0, 10.0, np.nan], "y2": [20.0, 10.0, np.nan]})
    preds = {0: (np.array([[0, 0, 20, 20]], float), np.array([0.8])),
             1: (np.array([[40, 40, 50, 50]], float), np.array([0.9])),
             2: (np.array([[5, 5, 15, 15]], float), np.array([0.7]))}
    got = operating_figures(labels, preds, 0.5)
    assert got["recall_iou50"] == pytest.approx(0.5) and got["recall_iou50_16px"] == pytest.approx(1.0)
    assert got["false_per_empty_frame"] == pytest.approx(1.0)
    assert got["false_per_frame"] == pytest.approx(2 / 3)


def test_training_on_composites_resumes_and_logs_validation_ap(bank_file, tmp_path):
    composites = CompositeSampler([bank_file], 128)
    cfg = TrainConfig(iterations=4, batch=2, crop=128, checkpoint_every=2, threads=1, randomised=1.0,
                      validation=4, workers=1)
    straight = train(None, tmp_path / "straight", cfg, progress=False, composites=composites)
    out = tmp_path / "stopped"
    train(None, out, cfg, progress=False, composites=composites, stop_at=3)
    inline = TrainConfig(**{**cfg.__dict__, "workers": 0})  # the crops do not depend on who makes them
    resumed = train(None, out, inline, progress=False, composites=composites)
    log = pd.read_csv(out / "train_log.csv")
    assert list(log["iteration"]) == [1, 2, 3, 4]
    assert log["val_ap50"].notna().tolist() == [False, True, True, True]
    a, meta = load_weights(straight)
    b, _ = load_weights(resumed)
    assert "sprites" in meta["composites"]
    for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(x, y), name
    with pytest.raises(ValueError, match="needs composites"):
        train(None, tmp_path / "x", cfg, progress=False)
    with pytest.raises(ValueError, match="randomised"):
        TrainConfig(randomised=1.5)


def test_mixed_sampler_draws_from_both(bank):
    class Empty:
        crop = 64

        def sample(self, rng):
            return np.zeros((64, 64, 3), np.uint8), np.zeros((0, 4), np.float32)

    class One(Empty):
        def sample(self, rng):
            return np.full((64, 64, 3), 255, np.uint8), np.array([[1, 1, 9, 9]], np.float32)

    m = MixedSampler([Empty(), One()], [0.5, 0.5])
    rng = np.random.default_rng(0)
    drawn = [len(m.sample(rng)[1]) for _ in range(200)]
    assert 60 < sum(drawn) < 140
    with pytest.raises(ValueError):
        MixedSampler([Empty()], [0.0])


def test_calibrate_writes_the_threshold_that_detect_uses(bank_file, tmp_path):
    weights = tmp_path / "w.pt"
    model, meta = load_weights(BUNDLED_WEIGHTS)
    meta.pop("operating_threshold", None)
    save_weights(model, weights, meta)
    # The first stage alone (--weights without --verifier): no operating threshold, 0.3.
    assert Detector(weights, verifier=False).threshold == pytest.approx(0.3)
    assert main(["detector", "calibrate", "--weights", str(weights), "--sprites", str(bank_file),
                 "--frames", "6", "--per-frame", "0.5", "--quiet"]) == 0
    chosen = load_weights(weights)[1]["operating_threshold"]
    assert 0.05 <= chosen <= 0.99
    assert Detector(weights, verifier=False).threshold == pytest.approx(chosen)
    assert Detector(weights, verifier=False, threshold=0.7).threshold == pytest.approx(0.7)


def test_sprites_cli(tmp_path, capsys):
    out = tmp_path / "b.npz"
    assert main(["detector", "sprites", "--count", "2", "--seed", "3", "--out", str(out), "--quiet"]) == 0
    assert len(SpriteBank.load(out)) == 2
    assert main(["detector", "sprites", "--count", "0", "--out", str(out), "--quiet"]) == 2
    assert "count" in capsys.readouterr().err


def test_train_cli_on_sprites_alone(bank_file, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["detector", "train", "--sprites", str(bank_file), "--out", str(out), "--iterations", "2",
            "--batch", "2", "--threads", "1", "--quiet"]
    assert main(args) == 0
    _, meta = load_weights(out / "detector.pt")
    assert meta["train_config"]["randomised"] == 1.0 and meta["data"] is None
    assert main(["detector", "train", "--out", str(tmp_path / "none"), "--quiet"]) == 2
    assert "sprite banks" in capsys.readouterr().err
