"""From UV frames to "MAV k is at (x, y, z) with covariance C, showing code c".

Per frame: detect markers -> track them -> read each track's code -> group the tracks
of a target (code index // signals per target) -> estimate its position from the
bearings of its markers. Pure algorithms on arrays; file and video I/O is in
``uvdar.io``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from uvdar.camera import CameraModel
from uvdar.detect import Blobs, detect_blobs, detect_fast_ring
from uvdar.markers import CodeSet, LedLayout
from uvdar.pose import SpreadModel, estimate_position
from uvdar.track import MarkerTracker, TrackerParams, make_matcher

Vec = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class TargetEstimates:
    """The targets decoded in one frame: one row each."""

    frame: int
    t: float
    target: NDArray[np.int64]  # (n,)
    position: Vec  # (n,3) m, camera frame (OpenCV)
    covariance: Vec  # (n,3,3) m^2
    n_markers: NDArray[np.int64]  # (n,)
    code: NDArray[np.int64]  # (n,) code index seen (the most frequent among the target's markers)

    def __post_init__(self) -> None:
        n = len(self.target)
        for name, shape in (("position", (n, 3)), ("covariance", (n, 3, 3)), ("n_markers", (n,)),
                            ("code", (n,))):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"TargetEstimates.{name} must have shape {shape}")

    def __len__(self) -> int:
        return len(self.target)


@dataclass(frozen=True)
class DecoderParams:
    """Tuning of the decoder."""

    detector: Literal["blobs", "fast"] = "blobs"
    threshold: int = 50  # DN (real images: 50; the standard simulation: 100 in its launch files)
    max_area: int = 400  # px, larger bright regions (the sun) are not markers
    max_errors: int = 1  # bit errors allowed in cyclic code matching
    tracker: TrackerParams = TrackerParams()


def fuse_rig(estimates: dict[str, TargetEstimates], rig) -> TargetEstimates:
    """Fuse the cameras of a rig: each camera's estimates to the body frame
    (p_b = R p_c + t, C_b = R C_c R'), then one information-weighted estimate per target
    (C = (sum C_i^-1)^-1, p = C sum C_i^-1 p_i). Frame and time from the first camera."""
    by_target: dict[int, list[tuple[Vec, Vec, int, int]]] = {}
    first = next(iter(estimates.values()))
    for name, est in estimates.items():
        cam = rig[name]
        R, t = cam.R_body_cam, cam.t_body_cam
        for k in range(len(est)):
            p = R @ est.position[k] + t
            C = R @ est.covariance[k] @ R.T
            by_target.setdefault(int(est.target[k]), []).append((p, C, int(est.n_markers[k]),
                                                                 int(est.code[k])))
    targets, pos, cov, count, code = [], [], [], [], []
    for target, parts in sorted(by_target.items()):
        info = sum(np.linalg.inv(C) for _, C, _, _ in parts)
        C = np.linalg.inv(info)
        p = C @ sum(np.linalg.solve(Ci, pi) for pi, Ci, _, _ in parts)
        targets.append(target)
        pos.append(p)
        cov.append(C)
        count.append(sum(n for _, _, n, _ in parts))
        code.append(max(parts, key=lambda x: x[2])[3])
    n = len(targets)
    return TargetEstimates(frame=first.frame, t=first.t, target=np.asarray(targets, dtype=np.int64),
                           position=np.asarray(pos).reshape(n, 3),
                           covariance=np.asarray(cov).reshape(n, 3, 3),
                           n_markers=np.asarray(count, dtype=np.int64),
                           code=np.asarray(code, dtype=np.int64))


class UvdarDecoder:
    """Decodes the frames of one camera, in order."""

    def __init__(self, camera: CameraModel, layout: LedLayout, codes: CodeSet, fps: float,
                 params: DecoderParams | None = None, mask: NDArray[np.bool_] | None = None) -> None:
        self.camera = camera
        self.layout = layout
        self.codes = codes
        self.fps = fps
        self.params = params or DecoderParams()
        self.mask = mask
        self.signals = len(layout.signals)
        self.tracker = MarkerTracker(self.params.tracker)
        self.matcher = make_matcher(codes, fps, self.params.max_errors)
        self.model = SpreadModel.from_layout(layout)
        self._bearing_std = 0.7 / max(camera.width, 1) * np.pi  # ~0.7 px of a 180 deg fisheye

    def detect(self, image: NDArray[np.uint8]) -> Blobs:
        """Markers of one frame with the configured detector."""
        p = self.params
        if image.shape != (self.camera.height, self.camera.width):
            raise ValueError(f"frame of {image.shape[1]}x{image.shape[0]} px does not match the "
                             f"calibration's {self.camera.width}x{self.camera.height}")
        if p.detector == "fast":
            return detect_fast_ring(image, p.threshold, mask=self.mask)
        return detect_blobs(image, p.threshold, p.max_area, mask=self.mask)

    def process(self, image: NDArray[np.uint8], frame: int, t: float) -> TargetEstimates:
        """Decode one frame (frames must come in order)."""
        blobs = self.detect(image)
        tracks = self.tracker.update(frame, blobs)
        codes, _ = self.matcher.match([tr.bits for tr in tracks])
        groups: dict[int, list[int]] = {}
        for i, (tr, c) in enumerate(zip(tracks, codes)):
            # A target's markers: identified tracks seen within the last few frames.
            if c >= 0 and frame - tr.last_seen <= self.params.tracker.max_missed:
                groups.setdefault(int(c) // self.signals, []).append(i)
        targets, pos, cov, count, shown = [], [], [], [], []
        order = [i for _, members in sorted(groups.items()) for i in members]
        all_bearings = (self.camera.unproject(np.array([tracks[i].predict(frame) for i in order]))
                        if order else np.zeros((0, 3)))
        bearing_of = dict(zip(order, all_bearings))
        for target, members in sorted(groups.items()):
            bearings = np.array([bearing_of[i] for i in members])
            ok = np.isfinite(bearings).all(axis=1)
            if not ok.any():
                continue
            est = estimate_position(bearings[ok], self.model, self._bearing_std)
            targets.append(target)
            pos.append(est.position)
            cov.append(est.covariance)
            count.append(est.n_markers)
            member_codes = codes[members]
            shown.append(int(np.bincount(member_codes).argmax()))
        n = len(targets)
        return TargetEstimates(frame=frame, t=t, target=np.asarray(targets, dtype=np.int64),
                               position=np.asarray(pos).reshape(n, 3),
                               covariance=np.asarray(cov).reshape(n, 3, 3),
                               n_markers=np.asarray(count, dtype=np.int64),
                               code=np.asarray(shown, dtype=np.int64))
