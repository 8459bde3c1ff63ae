"""Predator RGB frames: procedural drones, exact labels, deterministic datasets split by seed."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from synth_data.backgrounds import BACKGROUNDS, background
from synth_data.drones import FAMILIES, random_drone
from synth_data.predator import (
    CV_FROM_FLU,
    LABEL_COLUMNS,
    SPLITS,
    FrameOptions,
    PredatorFrameRenderer,
    flu_rotation,
    write_predator_dataset,
)
from uvdar.camera import default_rgb_camera


@pytest.mark.parametrize("family", FAMILIES)
def test_drone_models_are_seeded_and_bounded(family):
    a = random_drone(np.random.default_rng(5), family)
    b = random_drone(np.random.default_rng(5), family)
    assert a.radius == b.radius and len(a.parts) == len(b.parts)
    assert all(
        np.array_equal(p.transform, q.transform) and p.colour == q.colour for p, q in zip(a.parts, b.parts)
    )
    verts = a.trimesh().vertices
    assert np.linalg.norm(verts, axis=1).max() == pytest.approx(a.radius)
    assert 0.15 < a.radius < 1.0
    with pytest.raises(ValueError, match="unknown drone family"):
        random_drone(np.random.default_rng(0), "blimp")


def test_label_box_is_the_extent_of_the_projected_mesh():
    cam = default_rgb_camera()
    r = PredatorFrameRenderer(cam)
    rng = np.random.default_rng(3)
    for k, (dist, u, v) in enumerate(((3.0, 300.0, 200.0), (12.0, 600.0, 120.0), (35.0, 80.0, 400.0))):
        drone = random_drone(rng, FAMILIES[k])
        R = CV_FROM_FLU @ flu_rotation(0.3 + k, 0.2, -0.1)
        centre = dist * cam.unproject(np.array([[u, v]]))[0]
        img = np.zeros((cam.height, cam.width, 3), np.float32)
        label = r.draw_drone(img, drone, R, centre, rng)
        # The silhouette's extremes are mesh vertices: their projections bound the box.
        pix = cam.project(drone.trimesh().vertices @ R.T + centre)
        expect = np.array(
            [pix[:, 0].min() + 0.5, pix[:, 1].min() + 0.5, pix[:, 0].max() + 0.5, pix[:, 1].max() + 0.5]
        )
        s = 4 if label.box[2] - label.box[0] < 30 else 2
        assert np.abs(np.array(label.box) - expect).max() <= 1.0 / s + 1e-6
        assert label.distance == pytest.approx(dist)
        assert label.radius == drone.radius and not label.truncated
        # The drone is drawn where its box says, and nowhere else.
        drawn = np.nonzero(img.max(axis=2) > 0)
        assert drawn[1].min() >= np.floor(label.box[0]) and drawn[1].max() < np.ceil(label.box[2])
        assert drawn[0].min() >= np.floor(label.box[1]) and drawn[0].max() < np.ceil(label.box[3])


def test_frames_are_deterministic_per_seed_and_index():
    r = PredatorFrameRenderer()
    a, b, c = r.render(7, 3), r.render(7, 3), r.render(8, 3)
    assert np.array_equal(a.image, b.image) and a.drones == b.drones
    assert not np.array_equal(a.image, c.image)
    assert a.image.shape == (480, 752, 3) and a.image.dtype == np.uint8


@pytest.mark.parametrize("family", BACKGROUNDS)
def test_backgrounds_of_every_family(family):
    img = background(np.random.default_rng(0), 752, 480, family)
    assert img.shape == (480, 752, 3) and img.dtype == np.uint8
    assert img.std() > 5  # not a flat colour
    with pytest.raises(ValueError, match="unknown background family"):
        background(np.random.default_rng(0), 752, 480, "moon")


def test_options_are_validated():
    with pytest.raises(ValueError, match="distance range"):
        FrameOptions(distance=(10.0, 2.0))
    with pytest.raises(ValueError, match="unknown drone family"):
        FrameOptions(drone_families=("blimp",))
    with pytest.raises(ValueError, match="p_empty"):
        FrameOptions(p_empty=1.5)


def test_held_out_split_shares_no_family_with_training():
    train = SPLITS["train"][1]
    for name in ("heldout", "unseen"):
        held = SPLITS[name][1]
        assert not set(train.drone_families) & set(held.drone_families)
        assert not set(train.backgrounds) & set(held.backgrounds)
    assert len({seed for seed, _ in SPLITS.values()}) == len(SPLITS)


def test_dataset_writer_labels_and_coco(tmp_path):
    out = write_predator_dataset(tmp_path / "d", 6, "test", seed=11, progress=False)
    labels = pd.read_csv(out / "labels.csv")
    assert list(labels.columns) == LABEL_COLUMNS
    assert sorted(labels["frame"].unique()) == list(range(6))
    assert len(list((out / "images").glob("*.jpg"))) == 6
    coco = json.loads((out / "coco.json").read_text())
    assert len(coco["images"]) == 6
    assert len(coco["annotations"]) == labels["x1"].notna().sum()
    r = PredatorFrameRenderer()
    for f in range(6):
        truth = r.render(11, f).drones
        rows = labels[(labels["frame"] == f) & labels["x1"].notna()]
        assert len(rows) == len(truth)
        for d, row in zip(truth, rows.itertuples()):
            assert (row.x1, row.y1, row.x2, row.y2) == pytest.approx(d.box)
            assert row.distance == pytest.approx(d.distance)
    assert not list(out.glob("*.partial"))


def test_apparent_radius_of_a_ring_and_of_drones():
    from synth_data.drones import apparent_radius

    a = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    assert apparent_radius(ring) == pytest.approx(1.0, abs=1e-4)
    square = np.array([[1.0, 1.0, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]])
    # Half-width of a square seen from every side: between 1 (face on) and sqrt 2 (corner on).
    assert 1.0 < apparent_radius(square) < np.sqrt(2)
    for family in FAMILIES:
        d = random_drone(np.random.default_rng(2), family)
        assert 0.6 * d.radius < d.apparent_radius < d.radius
