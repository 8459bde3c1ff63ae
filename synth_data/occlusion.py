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
def _hits_sphere(ox: float, oy: float, oz: float, dx: float, dy: float, dz: float, a: float,
                 cx: float, cy: float, cz: float, r2: float) -> bool:
    """Does the segment from ``o`` along ``d`` (``a`` = |d|^2) cross the sphere of centre ``c``
    and squared radius ``r2``: a root of |o + s d - c|^2 = r^2 in the open segment? A sphere
    holding the origin does not."""
    fx, fy, fz = ox - cx, oy - cy, oz - cz
    c = fx * fx + fy * fy + fz * fz - r2
    if c < 0:  # the origin inside: ignored
        return False
    b = 2.0 * (dx * fx + dy * fy + dz * fz)
    disc = b * b - 4 * a * c
    if disc < 0:
        return False
    root = np.sqrt(disc)
    a_safe = max(a, _EPS)
    s0, s1 = (-b - root) / (2 * a_safe), (-b + root) / (2 * a_safe)
    return (_EPS < s0 < _END) or (_EPS < s1 < _END)


@njit(cache=True)
def _spheres(origins: Vec, ends: Vec, centres: Vec, radius: float) -> NDArray[np.bool_]:
    """``blocked_by_spheres``: per segment, the spheres in turn (the first that blocks ends
    the segment's loop)."""
    n, m = centres.shape[0], centres.shape[1]
    out = np.zeros(n, dtype=np.bool_)
    r2 = radius * radius
    for i in range(n):
        ox, oy, oz = origins[i, 0], origins[i, 1], origins[i, 2]
        dx, dy, dz = ends[i, 0] - ox, ends[i, 1] - oy, ends[i, 2] - oz
        a = dx * dx + dy * dy + dz * dz
        for k in range(m):
            c = centres[i, k]
            if _hits_sphere(ox, oy, oz, dx, dy, dz, a, c[0], c[1], c[2], r2):
                out[i] = True
                break
    return out


def blocked_by_hubs(origins: Vec, ends: Vec, hubs: Vec, owner: NDArray[np.int64], radius: float,
                    need: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
    """Per frame and point ``(f, n)``: does the line from the frame's camera ``origins[f]``
    ``(f,3)`` to ``ends`` ``(f,n,3)`` pass through one of the frame's hub spheres ``hubs``
    ``(f,m,3)``? ``owner`` ``(n,)``: the hub each point sits on. The same answers as
    ``blocked_by_spheres`` with every hub seen by every segment; a hub is tested only against
    the points of the vehicles whose line of sight it comes near (within the radius plus how
    far their points lie from their hub), so a swarm costs about its vehicles squared per
    frame, not its points times its vehicles. ``need`` ``(f, n)``: the points whose answer is
    wanted (the others read False)."""
    f, n = ends.shape[:2]
    if hubs.shape[1] == 0 or n == 0:
        return np.zeros((f, n), dtype=bool)
    need = np.ones((f, n), dtype=bool) if need is None else np.ascontiguousarray(need, dtype=bool)
    return _hubs(np.ascontiguousarray(origins, np.float64), np.ascontiguousarray(ends, np.float64),
                 np.ascontiguousarray(hubs, np.float64), np.ascontiguousarray(owner, np.int64), float(radius),
                 need)


@njit(cache=True)
def _hubs(origins: Vec, ends: Vec, hubs: Vec, owner: NDArray[np.int64], radius: float,
          need: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``blocked_by_hubs``. Every point of vehicle ``j`` lies within ``reach[j]`` of its hub, so
    its segment stays within ``reach[j]`` of the segment from the origin to that hub (points at
    the same fraction of both are at most that far apart): a sphere farther than ``radius +
    reach[j]`` from the hub's segment cannot block it."""
    n_f, n = ends.shape[0], ends.shape[1]
    m = hubs.shape[1]
    out = np.zeros((n_f, n), dtype=np.bool_)
    r2 = radius * radius
    reach = np.zeros(m)
    wanted = np.zeros(m, dtype=np.bool_)
    near = np.zeros((m, m), dtype=np.bool_)
    for f in range(n_f):
        ox, oy, oz = origins[f, 0], origins[f, 1], origins[f, 2]
        reach[:] = 0.0
        wanted[:] = False
        for i in range(n):
            j = owner[i]
            ex, ey, ez = (ends[f, i, 0] - hubs[f, j, 0], ends[f, i, 1] - hubs[f, j, 1],
                          ends[f, i, 2] - hubs[f, j, 2])
            reach[j] = max(reach[j], np.sqrt(ex * ex + ey * ey + ez * ez))
            wanted[j] |= need[f, i]
        for j in range(m):
            if not wanted[j]:
                continue
            dx, dy, dz = hubs[f, j, 0] - ox, hubs[f, j, 1] - oy, hubs[f, j, 2] - oz
            a = max(dx * dx + dy * dy + dz * dz, _EPS)
            gate = radius + reach[j] + 1e-6
            for k in range(m):
                px, py, pz = hubs[f, k, 0] - ox, hubs[f, k, 1] - oy, hubs[f, k, 2] - oz
                s = min(max((px * dx + py * dy + pz * dz) / a, 0.0), 1.0)
                qx, qy, qz = px - s * dx, py - s * dy, pz - s * dz
                near[j, k] = qx * qx + qy * qy + qz * qz < gate * gate
        for i in range(n):
            if not need[f, i]:
                continue
            j = owner[i]
            dx, dy, dz = ends[f, i, 0] - ox, ends[f, i, 1] - oy, ends[f, i, 2] - oz
            a = dx * dx + dy * dy + dz * dz
            for k in range(m):
                if near[j, k] and _hits_sphere(ox, oy, oz, dx, dy, dz, a, hubs[f, k, 0], hubs[f, k, 1],
                                               hubs[f, k, 2], r2):
                    out[f, i] = True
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
