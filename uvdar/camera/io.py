"""Camera calibration files: OCamCalib ``calib_results*.txt`` and ROS/OpenCV camera YAML."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from uvdar import DATA
from uvdar.camera.models import CameraModel, FisheyeCamera, OCamCamera, PinholeCamera

DEFAULT_UV_CALIBRATION = DATA / "calib_results_bf_uv_fe.txt"
DEFAULT_RGB_CALIBRATION = DATA / "rgb_camera.yaml"


def load(path: str | Path) -> CameraModel:
    """Read a camera model from an OCamCalib ``calib_results*.txt`` or a ROS/OpenCV YAML.

    Raises ValueError naming the file and what is wrong.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such calibration file")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p}: cannot read calibration ({exc})") from None
    try:
        if p.suffix.lower() in (".yaml", ".yml") or text.lstrip().startswith("%YAML"):
            return _load_yaml(text, p.stem)
        return _load_ocam(text, p.stem)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


@lru_cache(maxsize=1)
def default_uv_camera() -> OCamCamera:
    """The real UVDAR camera: mvBlueFOX MLC200wG, 752x480, Sunnex DSL215 fisheye (OCamCalib)."""
    cam = load(DEFAULT_UV_CALIBRATION)
    assert isinstance(cam, OCamCamera)
    return cam


@lru_cache(maxsize=1)
def default_rgb_camera() -> PinholeCamera:
    """The onboard RGB camera of the predator detector: 752x480 pinhole, f = 540 px."""
    cam = load(DEFAULT_RGB_CALIBRATION)
    assert isinstance(cam, PinholeCamera)
    return cam


def _numbers(line: str) -> list[float]:
    try:
        return [float(tok) for tok in line.split()]
    except ValueError:
        raise ValueError(f"expected numbers, got {line.strip()!r}") from None


def _load_ocam(text: str, name: str) -> OCamCamera:
    """OCamCalib's calib_results.txt: five numeric lines after their '#' headers."""
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    rows = [_numbers(line) for line in lines]
    if len(rows) < 5:
        raise ValueError("OCamCalib file needs 5 data lines (pol, invpol, centre, affine, size), "
                         f"got {len(rows)}")
    pol_line, inv_line, centre, affine, size = rows[:5]

    def counted(values: list[float], what: str) -> np.ndarray:
        n = int(values[0]) if values else -1
        if n < 1 or len(values) != n + 1:
            raise ValueError(f"{what}: the count {int(values[0]) if values else '?'} does not match "
                             f"{len(values) - 1} coefficients")
        return np.asarray(values[1:])

    pol = counted(pol_line, "direct polynomial")
    invpol = counted(inv_line, "inverse polynomial")
    if len(centre) != 2 or len(affine) != 3 or len(size) != 2:
        raise ValueError("centre needs 2 numbers, affine 3, image size 2")
    height, width = int(size[0]), int(size[1])
    if height <= 0 or width <= 0:
        raise ValueError(f"image size must be positive, got {height}x{width}")
    return OCamCamera(width=width, height=height, pol=pol, invpol=invpol, xc=centre[0],
                      yc=centre[1], c=affine[0], d=affine[1], e=affine[2], name=name)


def _matrix(node: object, what: str, count: int | None = None) -> np.ndarray:
    data = node.get("data") if isinstance(node, dict) else node
    if not isinstance(data, list) or not all(isinstance(x, (int, float)) for x in data):
        raise ValueError(f"'{what}' must be a list of numbers or a mapping with 'data'")
    if count is not None and len(data) != count:
        raise ValueError(f"'{what}' needs {count} numbers, got {len(data)}")
    return np.asarray(data, dtype=np.float64)


def _load_yaml(text: str, name: str) -> CameraModel:
    """ROS camera_info YAML (image_width, camera_matrix, distortion_model, ...)."""
    if text.lstrip().startswith("%YAML"):
        text = text.split("\n", 1)[1] if "\n" in text else ""
        text = text.replace("!!opencv-matrix", "")
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"invalid YAML ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict):
        raise ValueError("camera YAML must be a mapping")
    for key in ("image_width", "image_height", "camera_matrix"):
        if key not in doc:
            raise ValueError(f"missing key '{key}'")
    width, height = doc["image_width"], doc["image_height"]
    if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
        raise ValueError("image_width and image_height must be positive integers")
    K = _matrix(doc["camera_matrix"], "camera_matrix", 9).reshape(3, 3)
    model = str(doc.get("distortion_model", "plumb_bob"))
    D = _matrix(doc.get("distortion_coefficients", {"data": []}), "distortion_coefficients")
    cam_name = str(doc.get("camera_name", name))
    if model in ("plumb_bob", "rational_polynomial") and len(D) <= 5:
        return PinholeCamera(width=width, height=height, K=K, D=D, name=cam_name)
    if model in ("equidistant", "fisheye", "kannala_brandt"):
        if len(D) != 4:
            raise ValueError(f"'equidistant' needs 4 distortion coefficients, got {len(D)}")
        return FisheyeCamera(width=width, height=height, K=K, D=D, name=cam_name)
    raise ValueError(f"unsupported distortion_model '{model}' with {len(D)} coefficients "
                     "(plumb_bob with up to 5, or equidistant with 4)")
