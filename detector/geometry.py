"""Localisation of a detected drone from its box and bounding sphere (thesis section 3.3,
after Vrba and Saska, RA-L 2020).

The rays a_1, a_2 through the centres of the box's two vertical edges are taken as
tangent to the drone's bounding sphere of radius r; then

    l   = sqrt(2) r / sqrt(1 - a_1.a_2 / (|a_1| |a_2|))      (3.6)
    a_c = (a_1 + a_2) / 2                                      (3.7)
    p   = l a_c / |a_c|                                        (3.8)

Since 1 - cos(theta) = 2 sin^2(theta / 2) for the angle theta between the rays, (3.6) is
l = r / sin(theta / 2): the distance from the camera to the centre of a sphere whose
tangents open at theta. The rays come from the camera model's ``unproject``, so this
holds for pinhole and fisheye cameras alike.

Boxes are in COCO continuous pixel coordinates (pixel (row i, column j) covers
[j, j+1] x [i, i+1]); camera models take pixel centres, so a box coordinate x is the
camera pixel x - 0.5.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvdar.camera import CameraModel

Vec = NDArray[np.float64]


def edge_rays(boxes: ArrayLike, camera: CameraModel) -> tuple[Vec, Vec]:
    """Unit rays ``(n,3)`` through the centres of the left and right edges of ``(n,4)`` boxes."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    yc = (b[:, 1] + b[:, 3]) / 2 - 0.5
    left = camera.unproject(np.column_stack([b[:, 0] - 0.5, yc]))
    right = camera.unproject(np.column_stack([b[:, 2] - 0.5, yc]))
    return left, right


def sphere_position(boxes: ArrayLike, radius: float | ArrayLike, camera: CameraModel) -> Vec:
    """Bounding-sphere centres ``(n,3)`` in the camera frame (m) of ``(n,4)`` boxes whose
    drones have bounding spheres of ``radius`` m; NaN where a ray cannot be formed or the
    edges coincide."""
    a1, a2 = edge_rays(boxes, camera)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(a1),))
    cos = np.einsum("ij,ij->i", a1, a2) / (np.linalg.norm(a1, axis=1) * np.linalg.norm(a2, axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        dist = np.sqrt(2.0) * r / np.sqrt(1.0 - cos)  # (3.6): l
        dist = np.where(cos < 1.0, dist, np.nan)
    a_c = (a1 + a2) / 2  # (3.7)
    return dist[:, None] * a_c / np.linalg.norm(a_c, axis=1, keepdims=True)  # (3.8)


def sphere_covariance(
    boxes: ArrayLike,
    radius: float | ArrayLike,
    camera: CameraModel,
    sigma_px: float | ArrayLike = 1.0,
    sigma_radius: float = 0.0,
) -> Vec:
    """Covariances ``(n,3,3)`` of ``sphere_position`` from independent errors of ``sigma_px``
    pixels on each box coordinate (and ``sigma_radius`` m on the radius), by first-order
    propagation through a central-difference Jacobian."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    n = len(b)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
    sig = np.broadcast_to(np.asarray(sigma_px, dtype=np.float64), (n,))
    h = 0.25  # px
    cols = []
    for k in range(4):
        step = np.zeros(4)
        step[k] = h
        cols.append((sphere_position(b + step, r, camera) - sphere_position(b - step, r, camera)) / (2 * h))
    J = np.stack(cols, axis=2)  # (n,3,4)
    cov = np.einsum("nik,njk->nij", J, J) * (sig**2)[:, None, None]
    if sigma_radius > 0:
        dr = 1e-3
        jr = (sphere_position(b, r + dr, camera) - sphere_position(b, r - dr, camera)) / (2 * dr)
        cov += sigma_radius**2 * np.einsum("ni,nj->nij", jr, jr)
    return cov


def box_iou(box: NDArray[np.floating], boxes: NDArray[np.floating]) -> NDArray[np.float64]:
    """IoU of one box (x1, y1, x2, y2) with each of ``boxes`` ``(n,4)``."""
    x1 = np.maximum(box[0], boxes[:, 0])
    y1 = np.maximum(box[1], boxes[:, 1])
    x2 = np.minimum(box[2], boxes[:, 2])
    y2 = np.minimum(box[3], boxes[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = (box[2] - box[0]) * (box[3] - box[1])
    return inter / (area + (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]) - inter)
