"""Run metrics at swarm scale: the closest pair and the MAVs in contact without an (T,N,N) array."""

from __future__ import annotations

import numpy as np

from sim.metrics import _closest_pairs


def _dense(position, flying, contact):
    n = position.shape[1]
    iu = np.triu_indices(n, 1)
    dd = np.linalg.norm(position[:, :, None] - position[:, None], axis=3)[:, iu[0], iu[1]]
    dd = np.where(flying[:, iu[0]] & flying[:, iu[1]], dd, np.inf)
    return dd.min(), int(np.any(dd < contact, axis=0).sum())


def test_the_tree_of_large_swarms_gives_what_the_dense_matrix_gives():
    rng = np.random.default_rng(0)
    t, n = 30, 150
    position = rng.uniform(0, 40, (t, n, 3))
    flying = rng.random((t, n)) > 0.05
    closest, touched = _closest_pairs(position, flying, 1.5)
    ref_closest, ref_touched = _dense(position, flying, 1.5)
    assert abs(closest - ref_closest) < 1e-12
    assert touched == ref_touched and touched > 0
