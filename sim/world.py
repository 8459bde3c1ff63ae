"""Obstacle worlds (section 5.5) and the sensors that see them: a 2D laser scanner like
the RPLIDAR A3 and an ideal nearest-point sensor. World frame, metres."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from synth_data.scene import Obstacles

if TYPE_CHECKING:
    from sim.scenario import SimScenario

Vec = NDArray[np.float64]


def forest(rng: np.random.Generator, area: tuple[float, float, float, float] = (-30, 30, -30, 30),
           density: float = 0.01, radius: tuple[float, float] = (0.15, 0.4), height: float = 12.0,
           clear: tuple[float, float, float] = (0.0, 0.0, 8.0)) -> Obstacles:
    """Trees (vertical cylinders) at ``density`` per m^2 in ``area`` (x0 x1 y0 y1), none within
    ``clear[2]`` m of ``clear[:2]`` (where the swarm starts)."""
    x0, x1, y0, y1 = area
    n = rng.poisson(density * (x1 - x0) * (y1 - y0))
    xy = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
    xy = xy[np.linalg.norm(xy - np.asarray(clear[:2]), axis=1) > clear[2]]
    r = rng.uniform(*radius, len(xy))
    return Obstacles(cylinders=np.column_stack([xy, r, np.zeros(len(xy)), np.full(len(xy), height)]))


def house_with_car(offset: tuple[float, float] = (0.0, 0.0)) -> Obstacles:
    """A house, a car beside it and a lamp post along a road, as in Figure 5.x of the thesis."""
    ox, oy = offset
    boxes = np.array([
        [ox + 10.0, oy - 6.0, 0.0, ox + 18.0, oy + 4.0, 7.0],  # house
        [ox + 10.5, oy + 6.0, 0.0, ox + 15.0, oy + 7.8, 1.5],  # car beside it
    ])
    cylinders = np.array([[ox + 6.0, oy + 9.0, 0.15, 0.0, 6.0]])  # lamp post by the road
    return Obstacles(cylinders=cylinders, boxes=boxes)


def random_world(rng: np.random.Generator, n_trees: int = 10, n_boxes: int = 3,
                 extent: float = 40.0) -> Obstacles:
    """Random trees and boxes, keeping 8 m around the origin free."""
    trees = forest(rng, (-extent, extent, -extent, extent), n_trees / (4 * extent**2))
    boxes = []
    while len(boxes) < n_boxes:
        c = rng.uniform(-extent, extent, 2)
        if np.linalg.norm(c) < 12.0:
            continue
        size = rng.uniform(2.0, 8.0, 2)
        boxes.append([c[0], c[1], 0.0, c[0] + size[0], c[1] + size[1], rng.uniform(3.0, 10.0)])
    return Obstacles(cylinders=trees.cylinders, boxes=np.asarray(boxes).reshape(-1, 6))


@dataclass(frozen=True)
class Lidar2D:
    """A horizontal 360-degree laser scanner (RPLIDAR A3-like)."""

    step_deg: float = 0.5
    max_range: float = 25.0  # m
    rate: float = 10.0  # Hz

    def scan(self, position: Vec, obstacles: Obstacles, spheres: Vec | None = None,
             sphere_radius: float = 0.5) -> Vec:
        """Hit points ``(k,3)`` relative to ``position`` ``(3,)`` in the scan plane."""
        ang = np.deg2rad(np.arange(0.0, 360.0, self.step_deg))
        d = np.column_stack([np.cos(ang), np.sin(ang)])
        best = np.full(len(ang), np.inf)
        px, py, pz = position
        cyl = obstacles.cylinders
        cyl = cyl[(cyl[:, 3] <= pz) & (cyl[:, 4] >= pz)]
        circles = [cyl[:, :3]]
        if spheres is not None and len(spheres):
            dz = spheres[:, 2] - pz
            r_cut = np.sqrt(np.maximum(sphere_radius**2 - dz**2, 0.0))
            sel = r_cut > 0
            circles.append(np.column_stack([spheres[sel, :2], r_cut[sel]]))
        circ = np.concatenate(circles)
        if len(circ):
            oc = circ[None, :, :2] - [px, py]  # (1,c,2)
            b = d @ oc[0].T  # (r,c)
            c = np.sum(oc[0] ** 2, axis=1)[None, :] - circ[None, :, 2] ** 2
            disc = b * b - c
            t = b - np.sqrt(np.where(disc >= 0, disc, 0.0))
            t = np.where((disc >= 0) & (t > 0), t, np.inf)
            best = np.minimum(best, t.min(axis=1))
        box = obstacles.boxes
        box = box[(box[:, 2] <= pz) & (box[:, 5] >= pz)]
        if len(box):
            ds = np.where(np.abs(d) > 1e-12, d, 1e-12)[:, None, :]  # (r,1,2)
            t0 = (box[None, :, :2] - [px, py]) / ds
            t1 = (box[None, :, 3:5] - [px, py]) / ds
            near = np.minimum(t0, t1).max(axis=2)
            far = np.maximum(t0, t1).min(axis=2)
            t = np.where((near <= far) & (near > 0), near, np.inf)
            best = np.minimum(best, t.min(axis=1))
        hit = best < self.max_range
        return np.column_stack([d[hit] * best[hit, None], np.zeros(hit.sum())])


def nearest_points(position: Vec, obstacles: Obstacles, max_range: float = 25.0) -> Vec:
    """Ideal obstacle sensing (as in the thesis' Matlab runs): the nearest point of each
    obstacle within ``max_range``, relative to ``position`` ``(3,)``."""
    out = []
    cyl = obstacles.cylinders
    if len(cyl):
        dxy = position[:2] - cyl[:, :2]
        n = np.linalg.norm(dxy, axis=1)
        surf = cyl[:, :2] + dxy * (cyl[:, 2] / np.maximum(n, 1e-9))[:, None]
        z = np.clip(position[2], cyl[:, 3], cyl[:, 4])
        out.append(np.column_stack([surf, z]) - position)
    box = obstacles.boxes
    if len(box):
        out.append(np.clip(position, box[:, :3], box[:, 3:]) - position)
    if not out:
        return np.zeros((0, 3))
    pts = np.concatenate(out)
    return pts[np.linalg.norm(pts, axis=1) < max_range]


def nearest_points_many(positions: Vec, obstacles: Obstacles, max_range: float = 25.0
                        ) -> tuple[Vec, NDArray[np.bool_]]:
    """``nearest_points`` for ``(N,3)`` positions at once: ``(N,M,3)`` relative points, one per
    obstacle, and the ``(N,M)`` mask of those within ``max_range``."""
    parts = []
    cyl = obstacles.cylinders
    if len(cyl):
        dxy = positions[:, None, :2] - cyl[None, :, :2]
        n = np.sqrt(np.einsum("nmi,nmi->nm", dxy, dxy))[..., None]
        surf = cyl[None, :, :2] + dxy * (cyl[None, :, 2:3] / np.maximum(n, 1e-9))
        z = np.clip(positions[:, None, 2], cyl[None, :, 3], cyl[None, :, 4])
        parts.append(np.concatenate([surf, z[..., None]], axis=2) - positions[:, None, :])
    box = obstacles.boxes
    if len(box):
        here = positions[:, None, :]
        parts.append(np.clip(here, box[None, :, :3], box[None, :, 3:]) - here)
    if not parts:
        return np.zeros((len(positions), 0, 3)), np.zeros((len(positions), 0), dtype=bool)
    pts = np.concatenate(parts, axis=1)
    return pts, np.einsum("nmi,nmi->nm", pts, pts) < max_range**2


def surface_distance(points: Vec, obstacles: Obstacles) -> Vec:
    """Distance ``(n,)`` from each point ``(n,3)`` to the nearest obstacle surface (inf if none)."""
    best = np.full(len(points), np.inf)
    cyl = obstacles.cylinders
    if len(cyl):
        dxy = np.linalg.norm(points[:, None, :2] - cyl[None, :, :2], axis=2) - cyl[None, :, 2]
        z = points[:, None, 2]
        dz = np.maximum(cyl[None, :, 3] - z, 0) + np.maximum(z - cyl[None, :, 4], 0)
        best = np.minimum(best, np.sqrt(np.maximum(dxy, 0) ** 2 + dz**2).min(axis=1))
    box = obstacles.boxes
    if len(box):
        pts = points[:, None, :]
        q = np.maximum(box[None, :, :3] - pts, 0) + np.maximum(pts - box[None, :, 3:], 0)
        best = np.minimum(best, np.linalg.norm(q, axis=2).min(axis=1))
    return best


def make_world(sc: SimScenario) -> Obstacles:
    """The obstacles of a scenario's world (``world:`` in the scenario file)."""
    w = sc.spec.world
    rng = np.random.default_rng(w.seed)
    centre = np.asarray(sc.spec.swarm.centre)
    extent = float(np.max(np.linalg.norm(sc.initial_positions()[:, :2] - centre[:2], axis=1)))
    if w.type == "forest":  # no tree where the swarm starts
        return forest(rng, density=w.density, clear=(centre[0], centre[1], extent + 6.0))
    if w.type == "house":
        return house_with_car(w.offset)
    if w.type == "random":
        return random_world(rng)
    return Obstacles()
