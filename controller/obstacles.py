"""Obstacle point clouds to obstacles: one beta-agent per cluster instead of per point.

The thesis places a beta-agent on every laser point (section 2.2), so the mean of
(2.25) weights a wall by how many points the scanner returned on it, and the far
points of a large obstacle dilute the force of its near side. Its future work
suggests clustering the cloud into obstacles first; here each cluster (points
connected by gaps shorter than ``link + relative_link * range``, so that the
wider spacing of far laser points does not split a wall) contributes one
beta-agent at its point closest to the agent. Units: metres, points relative to
the agent.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from controller.forces import as_points

Vec = NDArray[np.float64]


def cluster_labels(points: ArrayLike, link: float, relative_link: float = 0.0) -> NDArray[np.int64]:
    """Cluster label ``(n,)`` of each ``(n,3)`` point: single linkage, two points joined when
    closer than ``link + relative_link * r`` (m), ``r`` the nearer one's range."""
    pts = as_points(points, "points")
    if not link > 0 or relative_link < 0:
        raise ValueError(f"link must be positive and relative_link >= 0, got {link}, {relative_link}")
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    rng = np.linalg.norm(pts, axis=1)
    pairs = cKDTree(pts).query_pairs(link + relative_link * rng.max(), output_type="ndarray")
    if len(pairs):
        gap = np.linalg.norm(pts[pairs[:, 0]] - pts[pairs[:, 1]], axis=1)
        near = np.minimum(rng[pairs[:, 0]], rng[pairs[:, 1]])
        pairs = pairs[gap < link + relative_link * near]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64)


def nearest_per_cluster(points: ArrayLike, link: float, relative_link: float = 0.0) -> Vec:
    """The point of each cluster closest to the agent (the origin): ``(k,3)``, one per obstacle."""
    pts = as_points(points, "points")
    if len(pts) == 0:
        return pts
    labels = cluster_labels(pts, link, relative_link)
    dist = np.linalg.norm(pts, axis=1)
    order = np.lexsort((dist, labels))  # by label, then by distance
    first = np.ones(len(order), dtype=bool)
    first[1:] = labels[order][1:] != labels[order][:-1]
    return pts[order[first]]
