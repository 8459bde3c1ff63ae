"""Obstacle point clouds to obstacles: one beta-agent per cluster instead of per point.

The thesis places a beta-agent on every laser point (section 2.2), so the mean of
(2.25) weights a wall by how many points the scanner returned on it, and the far
points of a large obstacle dilute the force of its near side. Its future work
suggests clustering the cloud into obstacles first; here each cluster (points
connected by gaps shorter than ``link``) contributes one beta-agent at its point
closest to the agent. Units: metres, points relative to the agent.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from controller.forces import as_points

Vec = NDArray[np.float64]


def cluster_labels(points: ArrayLike, link: float) -> NDArray[np.int64]:
    """Cluster label ``(n,)`` of each ``(n,3)`` point: single linkage with gap ``link`` (m)."""
    pts = as_points(points, "points")
    if not link > 0:
        raise ValueError(f"link must be positive, got {link}")
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    pairs = cKDTree(pts).query_pairs(link, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64)


def nearest_per_cluster(points: ArrayLike, link: float) -> Vec:
    """The point of each cluster closest to the agent (the origin): ``(k,3)``, one per obstacle."""
    pts = as_points(points, "points")
    if len(pts) == 0:
        return pts
    labels = cluster_labels(pts, link)
    dist = np.linalg.norm(pts, axis=1)
    order = np.lexsort((dist, labels))  # by label, then by distance
    first = np.ones(len(order), dtype=bool)
    first[1:] = labels[order][1:] != labels[order][:-1]
    return pts[order[first]]
