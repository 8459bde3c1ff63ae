"""Training runs, checkpoints and resumes where it stopped."""

from __future__ import annotations

import pandas as pd
import pytest
import torch

from detector.train import CropSampler, TrainConfig, train
from detector.weights import load_weights
from synth_data.predator import write_predator_dataset


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_predator_dataset(tmp_path_factory.mktemp("tiny"), 8, "train", seed=123, progress=False)


def test_crops_keep_their_drones(tiny):
    import numpy as np

    s = CropSampler(tiny, 128, 1.0, (1.0, 1.0))
    rng = np.random.default_rng(0)
    with_box = 0
    for _ in range(20):
        img, boxes = s.sample(rng)
        assert img.shape == (128, 128, 3)
        assert ((boxes >= 0) & (boxes <= 128)).all()
        with_box += len(boxes) > 0
    assert with_box >= 12  # frames with a drone give crops around it


def test_train_checkpoints_and_resumes_to_the_same_weights(tiny, tmp_path):
    cfg = TrainConfig(iterations=4, batch=2, crop=128, checkpoint_every=2, threads=1)
    straight = train(tiny, tmp_path / "straight", cfg, progress=False)
    out = tmp_path / "stopped"
    ckpt = train(tiny, out, cfg, progress=False, stop_at=3)
    assert torch.load(ckpt, weights_only=False)["iteration"] == 3
    assert not (out / "detector.pt").exists()
    resumed = train(tiny, out, cfg, progress=False)
    assert list(pd.read_csv(out / "train_log.csv")["iteration"]) == [1, 2, 3, 4]
    a, meta = load_weights(straight)
    b, _ = load_weights(resumed)
    assert meta["train_config"]["iterations"] == 4
    for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(x, y), name


def test_not_a_dataset(tmp_path):
    with pytest.raises(ValueError, match="not a detector dataset"):
        CropSampler(tmp_path, 128, 0.5, (1.0, 1.0))
