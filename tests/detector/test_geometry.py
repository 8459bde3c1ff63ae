"""Bounding-sphere localisation (3.6)-(3.8) against spheres rendered at known positions."""

from __future__ import annotations

import numpy as np
import pytest

from detector.geometry import edge_rays, sphere_covariance, sphere_position
from synth_data.pyrender_renderer import _import_pyrender, _offscreen
from uvdar.camera import FisheyeCamera, default_rgb_camera

GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def rendered_box(centre, radius, camera, s=2):
    """Box (COCO continuous pixels) of a sphere rendered by pyrender through the pinhole
    ``camera``, supersampled ``s`` times."""
    pr, trimesh = _import_pyrender()
    fx, fy, cx, cy = camera.K[0, 0], camera.K[1, 1], camera.K[0, 2], camera.K[1, 2]
    w, h = camera.width * s, camera.height * s
    scene = pr.Scene(bg_color=[0, 0, 0, 0])
    # An icosphere's faces lie inside its vertices' sphere; scale it out to circumscribe.
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=radius)
    mesh.vertices *= radius / np.min(np.linalg.norm(mesh.triangles_center, axis=1))
    pose = np.eye(4)
    pose[:3, 3] = centre
    scene.add(pr.Mesh.from_trimesh(mesh), pose=GL_FROM_CV @ pose)
    # pyrender's principal point is in continuous pixel coordinates, OpenCV's at pixel centres.
    scene.add(pr.IntrinsicsCamera(fx * s, fy * s, (cx + 0.5) * s, (cy + 0.5) * s, 0.05, 500.0))
    _, depth = _offscreen(pr, w, h).render(scene)
    rows, cols = np.nonzero((depth > 0).any(axis=1))[0], np.nonzero((depth > 0).any(axis=0))[0]
    return np.array([cols[0] / s, rows[0] / s, (cols[-1] + 1) / s, (rows[-1] + 1) / s])


def exact_box(centre, radius, camera, step=0.125):
    """Box of the exact image of a sphere through any camera model: the pixels whose rays
    lie within asin(r/d) of the centre's direction (a 1 px grid over the image, then a
    ``step`` px grid around what it found)."""
    d = np.linalg.norm(centre)
    cos_max = np.cos(np.arcsin(radius / d))

    def inside(u0, u1, v0, v1, du):
        u, v = np.meshgrid(np.arange(u0, u1, du), np.arange(v0, v1, du))
        rays = camera.unproject(np.column_stack([u.ravel(), v.ravel()]))
        hit = rays @ (np.asarray(centre) / d) > cos_max
        return u.ravel()[hit], v.ravel()[hit]

    pu, pv = inside(0, camera.width, 0, camera.height, 1.0)
    pu, pv = inside(pu.min() - 2, pu.max() + 2, pv.min() - 2, pv.max() + 2, step)
    return np.array(
        [
            pu.min() + 0.5 - step / 2,
            pv.min() + 0.5 - step / 2,
            pu.max() + 0.5 + step / 2,
            pv.max() + 0.5 + step / 2,
        ]
    )


def test_formula_is_r_over_sin_half_angle():
    cam = default_rgb_camera()
    box = np.array([[300.0, 200.0, 452.0, 280.0]])
    a1, a2 = edge_rays(box, cam)
    theta = np.arccos(np.clip(a1[0] @ a2[0], -1, 1))
    l = np.linalg.norm(sphere_position(box, 0.5, cam)[0])  # noqa: E741
    assert l == pytest.approx(0.5 / np.sin(theta / 2), rel=1e-12)


@pytest.mark.parametrize("distance", [2.0, 10.0, 40.0])
def test_rendered_sphere_on_axis_and_horizontally_off_axis(distance):
    cam = default_rgb_camera()
    r = 0.5
    for bearing in (0.0, 0.3):  # on the optical axis, and 17 degrees to the side (inside the frame)
        centre = distance * np.array([np.sin(bearing), 0.0, np.cos(bearing)])
        box = rendered_box(centre, r, cam)
        est = sphere_position(box, r, cam)[0]
        # Exact up to the 1/2 px quantisation of the rendered box: relative error of the
        # range ~ 0.5 px over the sphere's image diameter.
        assert 0 < box[0] and box[2] < cam.width
        diameter_px = box[2] - box[0]
        assert abs(np.linalg.norm(est) - distance) / distance < 1.0 / diameter_px + 2e-3
        bearing_err = np.arccos(np.clip(est @ centre / (np.linalg.norm(est) * distance), -1, 1))
        assert bearing_err < 1e-3


def test_rendered_sphere_diagonal_off_axis_is_close():
    # Off both axes the image is a tilted ellipse: the rays through the box's edge centres
    # are then only nearly tangent; the error stays below 1.5 % even in the image corner.
    cam = default_rgb_camera()
    for u, v in ((600.0, 400.0), (80.0, 60.0)):
        ray = cam.unproject(np.array([[u, v]]))[0]
        centre = 10.0 * ray
        est = sphere_position(rendered_box(centre, 0.5, cam), 0.5, cam)[0]
        assert abs(np.linalg.norm(est) - 10.0) / 10.0 < 0.015


def test_fisheye_through_the_camera_model():
    cam = FisheyeCamera(
        width=752,
        height=480,
        K=np.array([[215.0, 0, 376], [0, 215.0, 240], [0, 0, 1]]),
        D=np.array([0.05, -0.01, 0.0, 0.0]),
    )
    for centre in (np.array([0.0, 0.0, 8.0]), np.array([5.0, 0.0, 5.0]), np.array([-3.0, 0.5, 6.0])):
        est = sphere_position(exact_box(centre, 0.5, cam), 0.5, cam)[0]
        assert abs(np.linalg.norm(est) - np.linalg.norm(centre)) / np.linalg.norm(centre) < 0.02


def test_covariance_grows_with_range_and_points_along_the_ray():
    cam = default_rgb_camera()
    near = np.array([[330.0, 215.0, 422.0, 265.0]])  # ~3 m for r = 0.5
    far = np.array([[370.0, 237.0, 382.0, 243.0]])  # ~22 m
    c_near, c_far = sphere_covariance(near, 0.5, cam), sphere_covariance(far, 0.5, cam)
    assert np.all(np.linalg.eigvalsh(c_near[0]) >= -1e-12)
    assert np.trace(c_far[0]) > 50 * np.trace(c_near[0])
    # The range dominates: the principal axis lies along the viewing ray.
    p = sphere_position(far, 0.5, cam)[0]
    w, v = np.linalg.eigh(c_far[0])
    assert abs(v[:, -1] @ p / np.linalg.norm(p)) > 0.99
    # Monte Carlo: 1 px box noise reproduces the predicted range spread within 15 %.
    rng = np.random.default_rng(0)
    samples = sphere_position(far + rng.normal(0, 1.0, (4000, 4)), 0.5, cam)
    ranges = np.linalg.norm(samples, axis=1)
    predicted = np.sqrt(p @ c_far[0] @ p) / np.linalg.norm(p)
    assert np.std(ranges) == pytest.approx(predicted, rel=0.15)


def test_degenerate_boxes_give_nan_not_errors():
    cam = default_rgb_camera()
    out = sphere_position(np.array([[100.0, 100.0, 100.0, 120.0]]), 0.5, cam)
    assert np.isnan(out).all()
