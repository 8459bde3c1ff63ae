"""The compiled kernels against the plain numpy and Python they stand for."""

from __future__ import annotations

import numpy as np

from uvdar import kernels
from uvdar.markers import load_layout
from uvdar.pose import SpreadModel, estimate_position, estimate_positions


def test_positions_of_many_targets_are_estimate_position_one_by_one():
    model = SpreadModel.from_layout(load_layout())
    rng = np.random.default_rng(0)
    groups = []
    for m in (1, 2, 2, 3, 5, 8):  # a single spot, pairs, chains of spots within the merge angle
        centre = rng.normal(size=3)
        b = centre / np.linalg.norm(centre) + rng.normal(scale=0.004 if m > 4 else 0.02, size=(m, 3))
        groups.append(b / np.linalg.norm(b, axis=1, keepdims=True))
    starts = np.cumsum([0] + [len(g) for g in groups])
    pos, cov = estimate_positions(np.concatenate(groups), starts, model, 0.003)
    for k, g in enumerate(groups):
        one = estimate_position(g, model, 0.003)
        np.testing.assert_allclose(pos[k], one.position, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(cov[k], one.covariance, rtol=1e-9, atol=1e-15)


def test_measure_is_the_weighted_bincount():
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (40, 64)).astype(np.uint8)
    level = rng.integers(0, 60, (5, 8)).astype(np.uint8)
    vs, us = np.nonzero(img > 200)
    us, vs = us.astype(np.int64), vs.astype(np.int64)
    n, lab = kernels.components(us, vs)
    cent, sums, area, peak = kernels.measure(img[vs, us], level, 8, us, vs, lab, n)
    w = np.maximum(img[vs, us].astype(float) - level[vs // 8, us // 8], 0.0) + 1e-6
    ref_sums = np.bincount(lab, weights=w, minlength=n)
    np.testing.assert_allclose(sums, ref_sums)
    np.testing.assert_allclose(cent[:, 0], np.bincount(lab, weights=w * us, minlength=n) / ref_sums)
    np.testing.assert_allclose(cent[:, 1], np.bincount(lab, weights=w * vs, minlength=n) / ref_sums)
    np.testing.assert_array_equal(area, np.bincount(lab, minlength=n))
    ref_peak = np.zeros(n, dtype=np.int64)
    np.maximum.at(ref_peak, lab, img[vs, us])
    np.testing.assert_array_equal(peak, ref_peak)


def test_glare_is_the_pairwise_rule():
    rng = np.random.default_rng(2)
    uv = rng.uniform(0, 60, (40, 2))
    intensity = rng.uniform(10, 5000, 40)
    area = rng.integers(1, 60, 40)
    found = kernels.glare(uv, intensity, area, 16, 2.0, 0.15)
    r = np.sqrt(area / np.pi)
    expected = [any(j != i and area[j] >= 16 and intensity[i] <= 0.15 * intensity[j]
                    and np.linalg.norm(uv[i] - uv[j]) <= r[i] + 2 * r[j] + 2.0 for j in range(40))
                for i in range(40)]
    assert any(expected) and not all(expected)
    np.testing.assert_array_equal(found, expected)
