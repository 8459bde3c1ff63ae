"""Camera models against OpenCV, against the OCamCalib formulas on the real calibration,
round trips over the whole image, and the loaders' errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from uvdar.camera import (
    FisheyeCamera,
    OCamCamera,
    PinholeCamera,
    default_rig,
    default_uv_camera,
    load,
    named_rig,
)

K = np.array([[420.0, 0.0, 376.0], [0.0, 415.0, 240.0], [0.0, 0.0, 1.0]])
PLUMB_BOB = np.array([-0.28, 0.09, 0.001, -0.0005, -0.012])
EQUIDISTANT = np.array([-0.02, 0.004, -0.003, 0.0006])
FISHEYE_K = np.array([[210.0, 0.0, 376.0], [0.0, 210.0, 240.0], [0.0, 0.0, 1.0]])


def random_points(rng, n, max_angle_deg):
    """Points in front of the camera within ``max_angle_deg`` of the axis, 0.5-30 m away."""
    theta = np.deg2rad(rng.uniform(0, max_angle_deg, n))
    phi = rng.uniform(-np.pi, np.pi, n)
    d = np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    return d * rng.uniform(0.5, 30.0, n)[:, None]


def test_pinhole_matches_cv2_project_points():
    cam = PinholeCamera(752, 480, K, PLUMB_BOB)
    pts = random_points(np.random.default_rng(0), 2000, 40)
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, PLUMB_BOB)
    ours = cam.project(pts, clip=False)
    assert np.max(np.linalg.norm(ours - ref.reshape(-1, 2), axis=1)) < 0.05


def test_fisheye_matches_cv2_fisheye_project_points():
    cam = FisheyeCamera(752, 480, FISHEYE_K, EQUIDISTANT)
    pts = random_points(np.random.default_rng(1), 2000, 85)
    ref, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), FISHEYE_K,
                                       EQUIDISTANT)
    ours = cam.project(pts, clip=False)
    assert np.max(np.linalg.norm(ours - ref.reshape(-1, 2), axis=1)) < 0.05


def test_ocam_project_is_world2cam():
    """world2cam of ocam_functions.c, written out for one point in OCamCalib's own axes."""
    cam = default_uv_camera()
    X, Y, Z = 0.7, -0.4, 2.0  # OpenCV frame
    xo, yo, zo = Y, X, -Z  # OCamCalib frame
    norm = np.hypot(xo, yo)
    theta = np.arctan(zo / norm)
    rho = sum(c * theta**i for i, c in enumerate(cam.invpol))
    x, y = xo / norm * rho, yo / norm * rho
    row = x * cam.c + y * cam.d + cam.xc
    col = x * cam.e + y + cam.yc
    np.testing.assert_allclose(cam.project([[X, Y, Z]])[0], [col, row], atol=1e-9)


def test_ocam_unproject_agrees_with_cam2world():
    cam = default_uv_camera()
    grid = cam.pixel_grid(4.0)
    raw = cam.cam2world(grid)
    ours = cam.unproject(grid)
    angle = np.arccos(np.clip(np.sum(raw * ours, axis=1), -1, 1))
    assert np.rad2deg(angle.max()) < 0.01  # the two polynomials' fits disagree this little


def test_real_calibration_values():
    cam = default_uv_camera()
    assert (cam.width, cam.height) == (752, 480)
    np.testing.assert_allclose([cam.xc, cam.yc], [229.581672, 364.430465])
    np.testing.assert_allclose(cam.project([[0.0, 0.0, 1.0]])[0], [364.430465, 229.581672])
    # OpenCV axes: a point to the right images right of the centre, one below images below.
    right, down = cam.project([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    assert right[0] > cam.yc + 100 and abs(right[1] - cam.xc) < 1
    assert down[1] > cam.xc + 100 and abs(down[0] - cam.yc) < 1
    assert np.rad2deg(cam.theta_max) > 100  # a fisheye of over 180 degrees


@pytest.mark.parametrize(
    "cam",
    [
        PinholeCamera(752, 480, K, PLUMB_BOB),
        FisheyeCamera(752, 480, FISHEYE_K, EQUIDISTANT),
        default_uv_camera(),
    ],
    ids=["pinhole", "fisheye", "ocam"],
)
def test_round_trip_over_the_whole_image(cam):
    grid = cam.pixel_grid(1.0)
    bearing = cam.unproject(grid)
    assert np.isfinite(bearing).all()
    np.testing.assert_allclose(np.linalg.norm(bearing, axis=1), 1.0, atol=1e-12)
    back = cam.project(bearing * 7.0, clip=False)
    assert np.max(np.linalg.norm(back - grid, axis=1)) < 0.01


def test_points_that_cannot_be_imaged_are_nan():
    pin = PinholeCamera(752, 480, K, PLUMB_BOB)
    uv = pin.project([[0, 0, -1.0], [100.0, 0, 1.0], [0.1, 0.1, 1.0]])
    assert np.isnan(uv[0]).all() and np.isnan(uv[1]).all() and np.isfinite(uv[2]).all()
    ocam = default_uv_camera()
    assert np.isnan(ocam.project([[0.0, 0.0, -1.0]])).all()  # straight behind the lens
    assert np.isnan(ocam.project(np.zeros((1, 3)))).all()


def test_ros_yaml(tmp_path):
    pin = tmp_path / "pin.yaml"
    pin.write_text(
        "image_width: 752\nimage_height: 480\ncamera_name: uv_left\n"
        f"camera_matrix: {{rows: 3, cols: 3, data: {K.ravel().tolist()}}}\n"
        "distortion_model: plumb_bob\n"
        f"distortion_coefficients: {{rows: 1, cols: 5, data: {PLUMB_BOB.tolist()}}}\n")
    cam = load(pin)
    assert isinstance(cam, PinholeCamera) and cam.name == "uv_left"
    np.testing.assert_allclose(cam.K, K)
    fe = tmp_path / "fe.yaml"
    fe.write_text(
        "image_width: 752\nimage_height: 480\n"
        f"camera_matrix: {{data: {FISHEYE_K.ravel().tolist()}}}\n"
        f"distortion_model: equidistant\ndistortion_coefficients: {{data: {EQUIDISTANT.tolist()}}}\n")
    assert isinstance(load(fe), FisheyeCamera)


def test_ocam_file_loads(uvdar_data):
    assert isinstance(load(uvdar_data / "calib_results_bf_uv_fe.txt"), OCamCamera)


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("missing.txt", None, "no such calibration file"),
        ("short.txt", "5 1 2 3 4 5\n", "needs 5 data lines"),
        ("count.txt", "3 1 2\n2 1 2\n1 2\n1 0 0\n480 752\n", "count 3 does not match"),
        ("words.txt", "a b c\n", "expected numbers"),
        ("bad.yaml", "image_width: 752\n", "missing key 'image_height'"),
        ("model.yaml", "image_width: 2\nimage_height: 2\ncamera_matrix: {data: [1,0,0,0,1,0,0,0,1]}\n"
                       "distortion_model: weird\n", "unsupported distortion_model 'weird'"),
    ],
)
def test_bad_files_name_the_file_and_problem(tmp_path, name, text, match):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        load(path)
    assert str(path) in str(info.value)


def test_default_rig_faces_left_and_right():
    rig = default_rig()
    assert [c.name for c in rig] == ["left", "right"]
    left_pt = rig["left"].body_to_camera([[0.0, 5.0, 0.0]])[0]
    right_pt = rig["right"].body_to_camera([[0.0, -5.0, 0.0]])[0]
    assert left_pt[2] > 4.8 and right_pt[2] > 4.8  # on each optical axis
    fwd = rig["left"].body_to_camera([[5.0, 5.0, 0.0]])[0]
    assert fwd[0] > 0  # forward is image-right for the left camera
    up = rig["left"].body_to_camera([[0.0, 5.0, 2.0]])[0]
    assert up[1] < 0  # up is image-up


def _blind_azimuths(rig, distance=10.0, step=0.5):
    """Azimuths (deg, level) at ``distance`` m where no camera of ``rig`` images the point."""
    az = np.arange(-180.0, 180.0, step)
    pts = distance * np.stack([np.cos(np.radians(az)), np.sin(np.radians(az)), np.zeros_like(az)], axis=1)
    seen = np.zeros(len(az), dtype=bool)
    for cam in rig:
        seen |= np.isfinite(cam.model.project(cam.body_to_camera(pts))[:, 0])
    return az[~seen]


def test_the_two_fisheye_rig_is_blind_ahead_and_behind_and_a_back_camera_closes_behind():
    """The real calibration's principal point lies off the image centre: each fisheye images
    173.3 deg across, so the thesis' two leave a wedge ahead and one behind; the three-camera
    rig (a fisheye facing back) leaves only the one ahead."""
    two = _blind_azimuths(named_rig("left-right"))
    assert np.any(np.abs(two) < 7.0) and np.any(np.abs(two) > 173.0)
    assert len(two) * 0.5 <= 16.0
    three = _blind_azimuths(named_rig("left-right-back"))
    assert len(three) and np.all(np.abs(three) < 7.0)
    assert [c.name for c in named_rig("left-right-back")] == ["left", "right", "back"]
    four = named_rig("left-right-back-front")  # a fourth facing forwards closes the wedge ahead
    assert len(_blind_azimuths(four)) == 0 and four["front"].t_body_cam[0] > 0
    with pytest.raises(ValueError, match="unknown rig"):
        named_rig("left-back")
