"""Sparse frames (lit blocks over a known base) read as their dense frames: pixels, markers,
background and decoded targets."""

from __future__ import annotations

import numpy as np
import pytest

from synth_data.analytic import AnalyticRenderer
from synth_data.scenario import load_scenario
from uvdar.decode import UvdarDecoder
from uvdar.detect import DetectParams, estimate_background, find_blobs, find_fast_ring
from uvdar.markers import load_codes, load_layout
from uvdar.sparse import SparseFrame

H, W, B = 120, 200, 16  # a frame whose last blocks are cut by its edges


def _base(level):
    """A base ``level(v, u)`` with a little deterministic texture (never above level + 3)."""
    return lambda vs, us: np.asarray(level(vs, us) + (vs * 7 + us * 3) % 4, np.uint8)


def _frame(level, peak, spots, rng):
    """A sparse frame over ``_base(level)`` and the dense frame it stands for: ``spots``
    (u, v, size, value) drawn into the blocks they touch."""
    vv, uu = np.mgrid[0:H, 0:W]
    base = _base(level)
    dense = base(vv, uu).copy()
    for u, v, size, value in spots:
        patch = dense[v:v + size, u:u + size]
        patch[...] = np.clip(patch + value + rng.integers(0, 9, patch.shape), 0, 255)
    lit = np.zeros((-(-H // B), -(-W // B)), bool)
    for u, v, size, _ in spots:
        lit[v // B:(min(v + size, H) - 1) // B + 1, u // B:(min(u + size, W) - 1) // B + 1] = True
    rows, cols = np.nonzero(lit)
    padded = np.zeros((lit.shape[0] * B, lit.shape[1] * B), np.uint8)
    padded[:H, :W] = dense
    pixels = np.stack([padded[r * B:r * B + B, c * B:c * B + B] for r, c in zip(rows, cols)]) if len(rows) \
        else np.zeros((0, B, B), np.uint8)
    return SparseFrame((H, W), B, rows.astype(np.int64), cols.astype(np.int64), pixels, base, peak), dense


FLAT = (lambda vs, us: np.full(np.shape(vs), 14), 17)  # a dark sky: the base never reaches the floor
RAMP = (lambda vs, us: 5 + (us * 60) // W, 68)  # a ramp: per-cell thresholds vary


@pytest.mark.parametrize("base", [FLAT, RAMP], ids=["flat", "ramp"])
@pytest.mark.parametrize("spots", [
    [],
    [(20, 30, 2, 200), (21, 33, 1, 120), (100, 60, 6, 240), (190, 110, 8, 230)],  # one cut by the corner
    [(u, v, 3, 150) for u in range(2, 190, 19) for v in range(2, 110, 23)],  # many markers
    [(u, v, 3, 150) for u in range(2, 190, 9) for v in range(2, 110, 11)],  # cluttered: none read
    [(0, 0, 120, 200)],  # a bright region over most blocks: more pixels than the sparse labelling takes
], ids=["empty", "few", "many", "cluttered", "region"])
def test_sparse_frames_read_as_their_dense_frame(base, spots):
    rng = np.random.default_rng(len(spots))
    level, peak = base
    frame, dense = _frame(level, peak, spots, rng)
    np.testing.assert_array_equal(frame.dense(), dense)
    vs, us = rng.integers(0, H, 500), rng.integers(0, W, 500)
    np.testing.assert_array_equal(frame.at(vs, us), dense[vs, us])
    np.testing.assert_array_equal(frame.at_grid(4, 5, 8, (15, 24)), dense[4::8, 5::8][:15, :24])
    params = DetectParams(max_area=20000)
    for detect in (find_blobs, find_fast_ring):
        got, bg_s = detect(frame, params)
        ref, bg_d = detect(dense, params)
        np.testing.assert_array_equal(got.uv, ref.uv)
        np.testing.assert_array_equal(got.intensity, ref.intensity)
        np.testing.assert_array_equal(got.area, ref.area)
        assert (bg_s.noise, bg_s.bright, bg_s.cluttered) == (bg_d.noise, bg_d.bright, bg_d.cluttered)
        np.testing.assert_array_equal(bg_s.threshold, bg_d.threshold)
    if spots and spots[0][2] < 10:
        assert bg_d.cluttered == (len(spots) > 100)
        assert (len(find_blobs(frame, params)[0]) > 0) == (not bg_d.cluttered)


def test_a_base_that_may_rise_above_the_threshold_is_read_densely():
    rng = np.random.default_rng(5)
    frame, dense = _frame(lambda vs, us: 40 + 20 * (us > 150), 63, [(30, 30, 3, 150)], rng)
    got, ref = find_blobs(frame)[0], find_blobs(dense)[0]
    np.testing.assert_array_equal(got.uv, ref.uv)
    assert estimate_background(frame).threshold.min() == estimate_background(dense).threshold.min()


def test_whole_frames_and_bad_blocks():
    img = np.random.default_rng(0).integers(0, 256, (H, W)).astype(np.uint8)
    whole = SparseFrame.whole(img, B)
    np.testing.assert_array_equal(whole.dense(), img)
    assert whole.shape == (H, W) and whole.size == H * W and whole.dtype == np.uint8
    with pytest.raises(ValueError, match="blocks need"):
        SparseFrame((H, W), B, np.zeros(2, np.int64), np.zeros(1, np.int64), np.zeros((2, B, B), np.uint8),
                    _base(FLAT[0]), 17)
    with pytest.raises(ValueError, match="uint8"):
        SparseFrame((H, W), B, np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros((1, B, B)),
                    _base(FLAT[0]), 17)


def test_the_decoder_reads_sparse_renders_as_dense_ones():
    scenario = load_scenario("hover-3")
    cam = scenario.scene.rig.cameras[0]
    times = np.arange(90) / 60.0
    dense = AnalyticRenderer(scenario.scene, cam, scenario.sensor, seed=4).render_batch(times)
    sparse = AnalyticRenderer(scenario.scene, cam, scenario.sensor, seed=4).render_batch(times, sparse=True)
    decoders = [UvdarDecoder(cam.model, load_layout(), load_codes(bit_rate=60.0), 60.0) for _ in range(2)]
    seen = 0
    for k, (d, s) in enumerate(zip(dense, sparse)):
        a = decoders[0].process(d.image, k, d.t)
        b = decoders[1].process(s.image, k, s.t)
        np.testing.assert_array_equal(a.target, b.target)
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.covariance, b.covariance)
        seen += len(a)
    assert seen > 60  # the hover's MAVs are decoded
