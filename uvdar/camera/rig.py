"""Camera rigs: several cameras with extrinsics on a MAV body.

Body frame: x forward, y left, z up (metres). ``R_body_cam`` has the camera
axes (OpenCV: x right, y down, z optical axis) as its columns, in body
coordinates; ``t_body_cam`` is the camera centre in the body frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvdar.camera.io import default_uv_camera
from uvdar.camera.models import CameraModel

Vec = NDArray[np.float64]

# Camera facing body +y (left): optical axis +y, image right = forward, image down = -z.
R_LEFT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
# Camera facing body -y (right): optical axis -y, image right = backward, image down = -z.
R_RIGHT = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
# Camera facing body -x (back): optical axis -x, image right = body left (+y), image down = -z.
R_BACK = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
R_FRONT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
RIGS = ("left-right", "left-right-back", "left-right-back-front")


@dataclass(frozen=True, eq=False)
class MountedCamera:
    """One camera of a rig."""

    name: str
    model: CameraModel
    R_body_cam: Vec  # (3,3)
    t_body_cam: Vec  # (3,) m

    def __post_init__(self) -> None:
        R = np.asarray(self.R_body_cam, dtype=np.float64).reshape(3, 3)
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ValueError(f"camera '{self.name}': R_body_cam is not a rotation")
        object.__setattr__(self, "R_body_cam", R)
        object.__setattr__(self, "t_body_cam", np.asarray(self.t_body_cam, dtype=np.float64).reshape(3))

    def body_to_camera(self, points: ArrayLike) -> Vec:
        """Body-frame points ``(n,3)`` in this camera's frame."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return (pts - self.t_body_cam) @ self.R_body_cam

    def camera_to_body(self, points: ArrayLike) -> Vec:
        """Camera-frame points or directions ``(n,3)`` in the body frame (add ``t`` for points)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return pts @ self.R_body_cam.T + self.t_body_cam


@dataclass(frozen=True, eq=False)
class CameraRig:
    """The cameras of one MAV."""

    cameras: tuple[MountedCamera, ...]

    def __post_init__(self) -> None:
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names in a rig must be unique, got {names}")

    def __iter__(self):
        return iter(self.cameras)

    def __len__(self) -> int:
        return len(self.cameras)

    def __getitem__(self, name: str) -> MountedCamera:
        for cam in self.cameras:
            if cam.name == name:
                return cam
        raise KeyError(name)


def default_rig(model: CameraModel | None = None, offset: float = 0.1) -> CameraRig:
    """Two UV fisheye cameras facing left and right, ``offset`` m from the centre (thesis)."""
    cam = model if model is not None else default_uv_camera()
    return CameraRig((
        MountedCamera("left", cam, R_LEFT, [0.0, offset, 0.0]),
        MountedCamera("right", cam, R_RIGHT, [0.0, -offset, 0.0]),
    ))


def named_rig(name: str, model: CameraModel | None = None, offset: float = 0.1) -> CameraRig:
    """A rig by name (``RIGS``): ``left-right`` is ``default_rig``; ``left-right-back`` adds a
    third fisheye facing backwards, ``offset`` m behind the centre, as on the real UVDAR's
    three-camera MAVs. With the real calibration each fisheye sees 173.3 deg across (its
    principal point lies off the image centre), so two leave 13.4 deg blind ahead and behind;
    the back camera closes the wedge behind. ``left-right-back-front`` adds a fourth facing
    forwards, ``offset`` m ahead (beyond the real system's rigs): the simulated MAVs do not yaw
    towards their motion, so a MAV fleeing backwards keeps its forward wedge towards a predator
    chasing it."""
    if name not in RIGS:
        raise ValueError(f"unknown rig '{name}': expected one of {', '.join(RIGS)}")
    rig = default_rig(model, offset)
    if name == "left-right":
        return rig
    back = MountedCamera("back", rig.cameras[0].model, R_BACK, [-offset, 0.0, 0.0])  # the sides' model
    if name == "left-right-back":
        return CameraRig(rig.cameras + (back,))
    front = MountedCamera("front", rig.cameras[0].model, R_FRONT, [offset, 0.0, 0.0])
    return CameraRig(rig.cameras + (back, front))
