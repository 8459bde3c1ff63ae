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
from uvdar.pose import Photometry, SpreadModel, estimate_position
from uvdar.track import MarkerTracker, Track, TrackerParams, make_matcher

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
    # (n,) which vehicle showing the target's code: the target itself for a code only one
    # vehicle shows; for a shared code (``DecoderParams.shared_targets``) a label that lasts
    # while the decoder follows that vehicle (``UvdarDecoder`` explains them). None: ``target``.
    instance: NDArray[np.int64] | None = None
    # (n,) m, an upper bound on the distance from the camera by the brightest marker
    # (``Photometry``); None: no bound (inf).
    range_max: Vec | None = None

    def __post_init__(self) -> None:
        n = len(self.target)
        if self.instance is None:
            object.__setattr__(self, "instance", np.asarray(self.target, dtype=np.int64).copy())
        if self.range_max is None:
            object.__setattr__(self, "range_max", np.full(n, np.inf))
        for name, shape in (("position", (n, 3)), ("covariance", (n, 3, 3)), ("n_markers", (n,)),
                            ("code", (n,)), ("instance", (n,)), ("range_max", (n,))):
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
    # Targets whose code several vehicles may show at once (the active-mode code f_AM of
    # section 4.4.2): their markers are split into one estimate per vehicle.
    shared_targets: tuple[int, ...] = ()
    instance_gate: float = 60.0  # px, a new marker of a shared code joins a vehicle this close
    origin_frames: int = 12  # frames a marker must show one target's code to be that target's


def fuse_rig(estimates: dict[str, TargetEstimates], rig) -> TargetEstimates:
    """Fuse the cameras of a rig: each camera's estimates to the body frame
    (p_b = R p_c + t, C_b = R C_c R'), then one information-weighted estimate per target
    and instance (C = (sum C_i^-1)^-1, p = C sum C_i^-1 p_i). Instances a camera labelled
    itself (negative) stay that camera's: their labels become ``label * cameras - index``,
    unique in the rig. The range along the fused bearing is the cameras' ranges' inverse-
    variance mean (no triangulation over the rig's baseline). A range bound holds from the
    body origin |t| farther (|p_b| <= |p_c| + |t|); the rig's is its cameras' least. Frame and
    time from the first camera."""
    by_target: dict[tuple[int, int], list[tuple[Vec, Vec, int, int]]] = {}
    bound: dict[tuple[int, int], float] = {}
    first = next(iter(estimates.values()))
    cams = len(estimates)
    for index, (name, est) in enumerate(estimates.items()):
        cam = rig[name]
        R, t = cam.R_body_cam, cam.t_body_cam
        for k in range(len(est)):
            p = R @ est.position[k] + t
            C = R @ est.covariance[k] @ R.T
            inst = int(est.instance[k])
            key = (int(est.target[k]), inst if inst >= 0 else inst * cams - index)
            by_target.setdefault(key, []).append((p, C, int(est.n_markers[k]), int(est.code[k])))
            reach = float(est.range_max[k]) + float(np.linalg.norm(t))
            bound[key] = min(bound.get(key, np.inf), reach)
    targets, instances, pos, cov, count, code, bounds = [], [], [], [], [], [], []
    for (target, inst), parts in sorted(by_target.items()):
        info = sum(np.linalg.inv(C) for _, C, _, _ in parts)
        C = np.linalg.inv(info)
        p = C @ sum(np.linalg.solve(Ci, pi) for pi, Ci, _, _ in parts)
        if len(parts) > 1:
            # The range comes from the spread of each camera's spots, not from the 0.2 m
            # between the cameras: two rays through a single spot each, both at the default
            # range, must not triangulate to a confident range. Along the fused bearing u:
            # the inverse-variance mean of the cameras' ranges and its variance, never less.
            u = p / max(float(np.linalg.norm(p)), 1e-9)
            var = np.array([u @ Ci @ u for _, Ci, _, _ in parts])
            r = float(np.sum([u @ pi for pi, _, _, _ in parts] / var) / np.sum(1 / var))
            var_r = float(1 / np.sum(1 / var))
            p = u * r
            C = C + max(var_r - float(u @ C @ u), 0.0) * np.outer(u, u)
        targets.append(target)
        instances.append(inst)
        pos.append(p)
        cov.append(C)
        count.append(sum(n for _, _, n, _ in parts))
        code.append(max(parts, key=lambda x: x[2])[3])
        bounds.append(bound[(target, inst)])
    n = len(targets)
    return TargetEstimates(frame=first.frame, t=first.t, target=np.asarray(targets, dtype=np.int64),
                           position=np.asarray(pos).reshape(n, 3),
                           covariance=np.asarray(cov).reshape(n, 3, 3),
                           n_markers=np.asarray(count, dtype=np.int64),
                           code=np.asarray(code, dtype=np.int64),
                           instance=np.asarray(instances, dtype=np.int64),
                           range_max=np.asarray(bounds, dtype=np.float64).reshape(n))


class UvdarDecoder:
    """Decodes the frames of one camera, in order.

    Markers of a shared code (``DecoderParams.shared_targets``: several vehicles may blink
    f_AM at once) are told apart by their tracks: a marker that showed a vehicle's own
    code before the switch keeps that vehicle as its instance label (the tracker follows
    the blob through the change of code); a marker first seen with the shared code joins
    the nearest labelled marker of that code within ``instance_gate`` px, or starts a new
    vehicle with a fresh negative label. One estimate per (target, instance). With a
    ``photometry`` of the camera, each estimate carries an upper bound on its range from its
    brightest marker (``TargetEstimates.range_max``; inf without).
    """

    def __init__(self, camera: CameraModel, layout: LedLayout, codes: CodeSet, fps: float,
                 params: DecoderParams | None = None, mask: NDArray[np.bool_] | None = None,
                 photometry: Photometry | None = None) -> None:
        self.camera = camera
        self.photometry = photometry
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
        self._origin: dict[int, int] = {}  # track id -> the last unshared target it showed
        self._streak: dict[int, tuple[int, int]] = {}  # track id -> (target, frames in a row)
        self._label: dict[int, int] = {}  # track id -> instance label while it shows a shared code
        self._fresh = 0

    def detect(self, image: NDArray[np.uint8]) -> Blobs:
        """Markers of one frame with the configured detector."""
        p = self.params
        if image.shape != (self.camera.height, self.camera.width):
            raise ValueError(f"frame of {image.shape[1]}x{image.shape[0]} px does not match the "
                             f"calibration's {self.camera.width}x{self.camera.height}")
        if p.detector == "fast":
            return detect_fast_ring(image, p.threshold, mask=self.mask)
        return detect_blobs(image, p.threshold, p.max_area, mask=self.mask)

    def _instances(self, tracks: list[Track], members: list[int], frame: int) -> list[int]:
        """Instance labels of the tracks ``members`` (indices) showing one shared code."""
        labels: dict[int, int] = {}
        fresh = []
        for i in members:
            tid = tracks[i].id
            if tid in self._label:
                labels[i] = self._label[tid]
            elif tid in self._origin:
                labels[i] = self._origin[tid]
            else:
                fresh.append(i)
        for i in sorted(fresh, key=lambda i: tracks[i].id):
            uv = tracks[i].predict(frame)
            near = [(float(np.linalg.norm(tracks[j].predict(frame) - uv)), j) for j in labels]
            d, j = min(near, default=(np.inf, -1))
            if d <= self.params.instance_gate:
                labels[i] = labels[j]
            else:
                self._fresh += 1
                labels[i] = -self._fresh
        for i, label in labels.items():
            self._label[tracks[i].id] = label
        return [labels[i] for i in members]

    def process(self, image: NDArray[np.uint8], frame: int, t: float) -> TargetEstimates:
        """Decode one frame (frames must come in order): the targets' estimates at it."""
        return self._estimate(*self._follow(image, frame), frame, t)

    def update(self, image: NDArray[np.uint8], frame: int) -> None:
        """Follow the markers of one frame without estimating positions: for the frames of a
        batch whose estimates nobody reads (the tracks and codes come out as with ``process``)."""
        self._follow(image, frame)

    def _follow(self, image: NDArray[np.uint8],
                frame: int) -> tuple[list[Track], NDArray[np.int64], dict[tuple[int, int], list[int]]]:
        """Detection, tracking, code matching and instance labels of one frame: its tracks,
        their codes, and the tracks of each (target, instance)."""
        blobs = self.detect(image)
        tracks = self.tracker.update(frame, blobs)
        codes, _ = self.matcher.match([tr.bits for tr in tracks])
        shared = set(self.params.shared_targets)
        if shared:  # the instance bookkeeping, for live tracks only
            live = {tr.id for tr in tracks}
            self._origin = {k: v for k, v in self._origin.items() if k in live}
            self._streak = {k: v for k, v in self._streak.items() if k in live}
            self._label = {k: v for k, v in self._label.items() if k in live}
        by_target: dict[int, list[int]] = {}
        for i, (tr, c) in enumerate(zip(tracks, codes)):
            # A target's markers: identified tracks seen within the last few frames.
            if c >= 0 and frame - tr.last_seen <= self.params.tracker.max_missed:
                target = int(c) // self.signals
                by_target.setdefault(target, []).append(i)
                if shared and target not in shared:
                    # Only a code read for a while names the marker's vehicle: a marker
                    # whose code is changing matches other codes for a frame or two.
                    last, run = self._streak.get(tr.id, (target, 0))
                    run = run + 1 if last == target else 1
                    self._streak[tr.id] = (target, run)
                    if run >= self.params.origin_frames:
                        self._origin[tr.id] = target
                        self._label.pop(tr.id, None)
        groups: dict[tuple[int, int], list[int]] = {}
        for target, members in by_target.items():
            labels = self._instances(tracks, members, frame) if target in shared else [target] * len(members)
            for i, label in zip(members, labels):
                groups.setdefault((target, label), []).append(i)
        return tracks, codes, groups

    def _estimate(self, tracks: list[Track], codes: NDArray[np.int64],
                  groups: dict[tuple[int, int], list[int]], frame: int, t: float) -> TargetEstimates:
        """Position, covariance and range bound of each (target, instance) of ``groups``."""
        targets, instances, pos, cov, count, shown, brightest = [], [], [], [], [], [], []
        order = [i for _, members in sorted(groups.items()) for i in members]
        all_bearings = (self.camera.unproject(np.array([tracks[i].predict(frame) for i in order]))
                        if order else np.zeros((0, 3)))
        bearing_of = dict(zip(order, all_bearings))
        for (target, label), members in sorted(groups.items()):
            bearings = np.array([bearing_of[i] for i in members])
            ok = np.isfinite(bearings).all(axis=1)
            if not ok.any():
                continue
            est = estimate_position(bearings[ok], self.model, self._bearing_std)
            targets.append(target)
            instances.append(label)
            pos.append(est.position)
            cov.append(est.covariance)
            count.append(est.n_markers)
            member_codes = codes[members]
            shown.append(int(np.bincount(member_codes).argmax()))
            if self.photometry is not None:
                brightest.append(max(tracks[i].intensity for i in members))
        n = len(targets)
        bound = self.photometry.max_range(brightest) if brightest else np.full(n, np.inf)
        return TargetEstimates(frame=frame, t=t, target=np.asarray(targets, dtype=np.int64),
                               position=np.asarray(pos).reshape(n, 3),
                               covariance=np.asarray(cov).reshape(n, 3, 3),
                               n_markers=np.asarray(count, dtype=np.int64),
                               code=np.asarray(shown, dtype=np.int64),
                               instance=np.asarray(instances, dtype=np.int64),
                               range_max=np.asarray(bound, dtype=np.float64).reshape(n))
