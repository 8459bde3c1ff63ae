"""Vectorised segment tests: is the line of sight from a camera to a point blocked?

All arrays in the world frame, metres. Segment ``i`` runs from ``origins[i]`` to
``ends[i]`` (both ``(n,3)``); a hit counts strictly between the two ends.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]
_EPS = 1e-9


def _in_open_segment(s: Vec) -> NDArray[np.bool_]:
    return (s > _EPS) & (s < 1.0 - 1e-6)


def blocked_by_spheres(origins: Vec, ends: Vec, centres: Vec, radius: float) -> NDArray[np.bool_]:
    """Per segment ``(n,)``: does it pass through a sphere of ``centres`` ``(n,m,3)`` (the
    spheres seen by each segment)? A sphere holding the segment's origin is ignored."""
    if centres.shape[1] == 0 or len(ends) == 0:
        return np.zeros(len(ends), dtype=bool)
    d = ends - origins  # (n,3)
    f = origins[:, None, :] - centres  # (n,m,3)
    a = np.einsum("ij,ij->i", d, d)[:, None]  # (n,1)
    b = 2.0 * np.einsum("ij,imj->im", d, f)  # (n,m)
    c = np.einsum("imj,imj->im", f, f) - radius**2
    disc = b * b - 4 * a * c
    ok = (disc >= 0) & (c >= 0)
    root = np.sqrt(np.where(ok, disc, 0.0))
    a = np.maximum(a, _EPS)
    hit = ok & (_in_open_segment((-b - root) / (2 * a)) | _in_open_segment((-b + root) / (2 * a)))
    return hit.any(axis=1)


def blocked_by_cylinders(origins: Vec, ends: Vec, cylinders: Vec) -> NDArray[np.bool_]:
    """Per segment: does it cross a vertical cylinder ``(k,5)`` = x y radius z_min z_max?"""
    if len(cylinders) == 0 or len(ends) == 0:
        return np.zeros(len(ends), dtype=bool)
    d = ends - origins  # (n,3)
    cx, cy, r, z0, z1 = (cylinders[:, i][None, :] for i in range(5))
    fx, fy, oz = origins[:, 0:1] - cx, origins[:, 1:2] - cy, origins[:, 2:3]  # (n,k)
    dx, dy, dz = d[:, 0:1], d[:, 1:2], d[:, 2:3]
    a = dx * dx + dy * dy
    b = 2 * (dx * fx + dy * fy)
    c = fx * fx + fy * fy - r * r
    disc = b * b - 4 * a * c
    ok = (disc >= 0) & (a > _EPS)
    root = np.sqrt(np.where(ok, disc, 0.0))
    a_safe = np.where(a > _EPS, a, 1.0)
    hit = np.zeros(b.shape, dtype=bool)
    for s in ((-b - root) / (2 * a_safe), (-b + root) / (2 * a_safe)):
        z = oz + s * dz
        hit |= ok & _in_open_segment(s) & (z >= z0) & (z <= z1)
    vertical = np.abs(dz) > _EPS
    dz_safe = np.where(vertical, dz, _EPS)
    for zc in (z0, z1):  # the caps
        s = (zc - oz) / dz_safe
        px, py = fx + s * dx, fy + s * dy
        hit |= vertical & _in_open_segment(s) & (px * px + py * py <= r * r)
    return hit.any(axis=1)


def blocked_by_boxes(origins: Vec, ends: Vec, boxes: Vec) -> NDArray[np.bool_]:
    """Per segment: does it cross an axis-aligned box ``(j,6)`` = x0 y0 z0 x1 y1 z1?"""
    if len(boxes) == 0 or len(ends) == 0:
        return np.zeros(len(ends), dtype=bool)
    d = ends - origins  # (n,3)
    d_safe = np.where(np.abs(d) > _EPS, d, _EPS)[:, None, :]  # (n,1,3)
    t0 = (boxes[None, :, :3] - origins[:, None, :]) / d_safe  # (n,j,3)
    t1 = (boxes[None, :, 3:] - origins[:, None, :]) / d_safe
    t_near = np.minimum(t0, t1).max(axis=2)
    t_far = np.maximum(t0, t1).min(axis=2)
    hit = (t_near <= t_far) & (t_far > _EPS) & (t_near < 1.0 - 1e-6)
    return hit.any(axis=1)


def blocked_by_ground(origins: Vec, ends: Vec, ground_z: float) -> NDArray[np.bool_]:
    """Per segment: is either end under the ground (then the segment goes through it)?"""
    return (ends[:, 2] < ground_z) | (origins[:, 2] < ground_z)


def blocked_by_world(origins: Vec, ends: Vec, obstacles, ground_z: float = 0.0) -> NDArray[np.bool_]:
    """Segments ``(n,3)`` to ``(n,3)`` blocked by the ground, or by the cylinders or boxes of
    ``obstacles`` (``synth_data.scene.Obstacles``)."""
    blocked = blocked_by_ground(origins, ends, ground_z)
    blocked |= blocked_by_cylinders(origins, ends, obstacles.cylinders)
    blocked |= blocked_by_boxes(origins, ends, obstacles.boxes)
    return blocked
