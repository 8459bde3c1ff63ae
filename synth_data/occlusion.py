"""Vectorised segment tests: is the line of sight from a camera to a point blocked?

All arrays in the world frame, metres. Segment ``i`` runs from ``origins[i]`` to
``ends[i]`` (both ``(n,3)``); a hit counts strictly between the two ends.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

Vec = NDArray[np.float64]
_EPS = 1e-9
_END = 1.0 - 1e-6  # a hit counts strictly before the segment's end


def _in_open_segment(s: Vec) -> NDArray[np.bool_]:
    return (s > _EPS) & (s < _END)


def blocked_by_spheres(origins: Vec, ends: Vec, centres: Vec, radius: float) -> NDArray[np.bool_]:
    """Per segment ``(n,)``: does it pass through a sphere of ``centres`` ``(n,m,3)`` (the
    spheres seen by each segment)? A sphere holding the segment's origin is ignored."""
    if centres.shape[1] == 0 or len(ends) == 0:
        return np.zeros(len(ends), dtype=bool)
    return _spheres(np.ascontiguousarray(origins, np.float64), np.ascontiguousarray(ends, np.float64),
                    np.ascontiguousarray(centres, np.float64), float(radius))


@njit(cache=True)
def _spheres(origins: Vec, ends: Vec, centres: Vec, radius: float) -> NDArray[np.bool_]:
    """``blocked_by_spheres``: per segment and sphere, the roots of |o + s d - c|^2 = r^2 in the
    open segment (the first sphere that blocks ends the segment's loop)."""
    n, m = centres.shape[0], centres.shape[1]
    out = np.zeros(n, dtype=np.bool_)
    r2 = radius * radius
    for i in range(n):
        dx, dy, dz = ends[i, 0] - origins[i, 0], ends[i, 1] - origins[i, 1], ends[i, 2] - origins[i, 2]
        a = dx * dx + dy * dy + dz * dz
        a_safe = max(a, _EPS)
        for k in range(m):
            fx = origins[i, 0] - centres[i, k, 0]
            fy = origins[i, 1] - centres[i, k, 1]
            fz = origins[i, 2] - centres[i, k, 2]
            c = fx * fx + fy * fy + fz * fz - r2
            if c < 0:  # the origin inside: ignored
                continue
            b = 2.0 * (dx * fx + dy * fy + dz * fz)
            disc = b * b - 4 * a * c
            if disc < 0:
                continue
            root = np.sqrt(disc)
            s0, s1 = (-b - root) / (2 * a_safe), (-b + root) / (2 * a_safe)
            if (_EPS < s0 < _END) or (_EPS < s1 < _END):
                out[i] = True
                break
    return out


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
    hit = (t_near <= t_far) & (t_far > _EPS) & (t_near < _END)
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
