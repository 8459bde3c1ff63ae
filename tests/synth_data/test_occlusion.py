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


@pytest.mark.parametrize("seed", [0, 1])
def test_hub_spheres_give_the_answers_of_every_sphere_against_every_segment(seed):
    """A swarm's hubs are tested only against the vehicles whose line of sight they come
    near; the answers are those of every hub against every LED's segment."""
    rng = np.random.default_rng(seed)
    n_f, m, per = 3, 40, 6
    hubs = rng.uniform(-6, 6, (n_f, m, 3))
    owner = np.repeat(np.arange(m), per)
    ends = hubs[:, owner] + rng.normal(0, 0.12, (n_f, m * per, 3))  # LEDs about their hub
    origins = rng.uniform(-6, 6, (n_f, 3))
    origins[0] = hubs[0, 3]  # a camera inside a hub: that sphere is ignored
    got = occlusion.blocked_by_hubs(origins, ends, hubs, owner, 0.3)
    ref = occlusion.blocked_by_spheres(np.repeat(origins, m * per, axis=0), ends.reshape(-1, 3),
                                       np.repeat(hubs, m * per, axis=0), 0.3).reshape(n_f, -1)
    np.testing.assert_array_equal(got, ref)
    assert 0.05 < got.mean() < 0.95
    need = rng.random(ref.shape) < 0.3  # only these answers wanted: the others read False
    got = occlusion.blocked_by_hubs(origins, ends, hubs, owner, 0.3, need)
    np.testing.assert_array_equal(got, ref & need)
