"""Core types shared by the renderers: per-frame LED truth, frames, the Renderer protocol."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from uvdar.sparse import SparseFrame

Vec = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class LedTruth:
    """Ground truth of every LED in one frame: one row per LED of the scene."""

    target: NDArray[np.int64]  # (n,) code-book target of the LED's MAV
    led: NDArray[np.int64]  # (n,) index in its layout
    xyz: Vec  # (n,3) m, camera frame, at mid-exposure
    uv: Vec  # (n,2) px at mid-exposure; NaN where not imaged
    on: NDArray[np.bool_]  # (n,) lit at mid-exposure
    visible: NDArray[np.bool_]  # (n,) in the image, facing the camera and not occluded
    code: NDArray[np.int64]  # (n,) code index the LED shows
    flux: Vec  # (n,) DN the LED deposits over the exposure (before noise and saturation)

    def __post_init__(self) -> None:
        n = len(self.target)
        shapes = {"led": (n,), "xyz": (n, 3), "uv": (n, 2), "on": (n,), "visible": (n,),
                  "code": (n,), "flux": (n,)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"LedTruth.{name} must have shape {shape}, "
                                 f"got {np.shape(getattr(self, name))}")

    def __len__(self) -> int:
        return len(self.target)

    def __getitem__(self, mask: NDArray[np.bool_] | slice) -> LedTruth:
        return LedTruth(self.target[mask], self.led[mask], self.xyz[mask], self.uv[mask],
                        self.on[mask], self.visible[mask], self.code[mask], self.flux[mask])


@dataclass(frozen=True, eq=False)
class Frame:
    """One rendered camera frame and its truth."""

    image: NDArray[np.uint8] | SparseFrame  # (height, width); a SparseFrame from render_batch(sparse=True)
    truth: LedTruth | None  # None where the renderer was asked for none
    t: float  # s, mid-exposure
    camera: str


class Renderer(Protocol):
    """Renders the frames of one rig camera of a scene."""

    name: str

    def render(self, t: float) -> Frame:
        """The frame whose exposure is centred at ``t`` (s)."""
        ...
