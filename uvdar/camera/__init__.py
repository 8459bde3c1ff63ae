"""Camera models (pinhole, OpenCV fisheye, OCamCalib), their files, and camera rigs."""

from uvdar.camera.io import default_rgb_camera, default_uv_camera, load
from uvdar.camera.models import CameraModel, FisheyeCamera, OCamCamera, PinholeCamera
from uvdar.camera.rig import RIGS, CameraRig, MountedCamera, default_rig, named_rig

__all__ = [
    "CameraModel",
    "CameraRig",
    "FisheyeCamera",
    "MountedCamera",
    "OCamCamera",
    "PinholeCamera",
    "RIGS",
    "default_rgb_camera",
    "default_rig",
    "default_uv_camera",
    "load",
    "named_rig",
]
