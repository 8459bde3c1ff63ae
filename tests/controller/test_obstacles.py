"""Clustering of obstacle point clouds."""

from __future__ import annotations

import numpy as np

from controller.obstacles import cluster_labels, nearest_per_cluster


def test_two_walls_give_two_obstacles_at_their_nearest_points():
    wall_a = np.stack([np.full(50, 3.0), np.linspace(-2, 2, 50), np.zeros(50)], axis=1)
    wall_b = np.stack([np.linspace(-8, -4, 40), np.full(40, 5.0), np.zeros(40)], axis=1)
    pts = np.concatenate([wall_b, wall_a])
    labels = cluster_labels(pts, link=0.5)
    assert len(np.unique(labels)) == 2
    nearest = nearest_per_cluster(pts, link=0.5)
    assert len(nearest) == 2
    norms = sorted(np.linalg.norm(nearest, axis=1))
    np.testing.assert_allclose(norms[0], 3.0, atol=0.01)
    np.testing.assert_allclose(norms[1], np.hypot(4.0, 5.0), atol=1e-9)


def test_empty_cloud():
    assert nearest_per_cluster(np.zeros((0, 3)), link=0.5).shape == (0, 3)
