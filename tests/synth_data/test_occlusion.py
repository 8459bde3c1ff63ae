"""The compiled segment-sphere test against the vectorised formula it replaces."""

from __future__ import annotations

import numpy as np
import pytest

from synth_data import occlusion


def spheres_reference(origins, ends, centres, radius):
    """Every segment against every sphere at once (the quadratic's roots in the open segment)."""
    d = ends - origins
    f = origins[:, None, :] - centres
    a = np.einsum("ij,ij->i", d, d)[:, None]
    b = 2.0 * np.einsum("ij,imj->im", d, f)
    c = np.einsum("imj,imj->im", f, f) - radius**2
    disc = b * b - 4 * a * c
    ok = (disc >= 0) & (c >= 0)
    root = np.sqrt(np.where(ok, disc, 0.0))
    a = np.maximum(a, 1e-9)
    inside = lambda s: (s > 1e-9) & (s < 1.0 - 1e-6)  # noqa: E731
    return (ok & (inside((-b - root) / (2 * a)) | inside((-b + root) / (2 * a)))).any(axis=1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_spheres_match_the_vectorised_formula(seed):
    rng = np.random.default_rng(seed)
    n, m = 400, 12
    origins = rng.uniform(-5, 5, (n, 3))
    ends = rng.uniform(-5, 5, (n, 3))
    centres = rng.uniform(-5, 5, (n, m, 3))
    centres[:10, 0] = origins[:10]  # spheres holding the origin: ignored
    centres[10:20, 1] = ends[10:20]  # a sphere on the segment's end: blocks (it reaches inside)
    got = occlusion.blocked_by_spheres(origins, ends, centres, 0.8)
    ref = spheres_reference(origins, ends, centres, 0.8)
    np.testing.assert_array_equal(got, ref)
    assert 0 < got.sum() < n


def test_spheres_edge_cases():
    o = np.zeros((3, 3))
    e = np.array([[10.0, 0, 0], [10.0, 0, 0], [0.0, 0, 0]])
    c = np.array([[[5.0, 0.05, 0]], [[5.0, 2.0, 0]], [[0.0, 0, 1.0]]])
    np.testing.assert_array_equal(occlusion.blocked_by_spheres(o, e, c, 0.1), [True, False, False])
    assert occlusion.blocked_by_spheres(o, e, np.zeros((3, 0, 3)), 0.1).tolist() == [False] * 3
