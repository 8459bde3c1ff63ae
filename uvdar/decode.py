"""From UV frames to "MAV k is at (x, y, z) with covariance C, showing code c".

Per frame: detect markers against the frame's background -> place the frame on the
camera's frame grid by its time -> track the markers -> read each track's code -> group
the tracks of a target (code index // signals per target) -> estimate its position from
the bearings of its markers. Pure algorithms on arrays; file and video I/O is in
``uvdar.io``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from uvdar import kernels
from uvdar.camera import CameraModel
from uvdar.camera.table import bearing_table
from uvdar.detect import Background, Blobs, DetectParams, find_blobs, find_fast_ring
from uvdar.markers import CodeSet, LedLayout
from uvdar.pose import Photometry, SpreadModel, estimate_positions
from uvdar.sparse import SparseFrame
from uvdar.timing import FrameClock
from uvdar.track import MarkerTracker, TrackerParams, make_matcher

Vec = NDArray[np.float64]
log = logging.getLogger(__name__)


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
    threshold: int = 50  # DN, absolute floor (real images: 50; the standard simulation: 100 in its launch
    # files)
    max_area: int = 400  # px, larger bright regions (the sun) are not markers
    detection: DetectParams = DetectParams()  # the rest of the detector's tuning (contrast, glare...;
    # its threshold and max_area are the two fields above)
    max_errors: int = 1  # bit errors allowed in cyclic code matching
    tracker: TrackerParams = TrackerParams()
    # Targets whose code several vehicles may show at once (the active-mode code f_AM of
    # section 4.4.2): their markers are split into one estimate per vehicle.
    shared_targets: tuple[int, ...] = ()
    instance_gate: float = 60.0  # px, a new marker of a shared code joins a vehicle this close
    origin_frames: int = 12  # frames a marker must show one target's code to be that target's
    # Beyond uvdar_core: a marker that is one vehicle's (origin_frames of its code) counts as
    # another unshared target only once it is that one's (origin_frames of its code in a row): a
    # code switching to f_AM passes through windows that match other vehicles' codes for up to
    # ~10 frames, and those markers, counted with the other vehicle's own, give it a spread of
    # tens of degrees (a range of decimetres). False: every frame's code counts.
    keep_names: bool = True


    def detect_params(self) -> DetectParams:
        """The detector's parameters."""
        return replace(self.detection, threshold=self.threshold, max_area=self.max_area)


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


_NONE = -(1 << 62)  # no target, no label (labels and targets are far from it)


@dataclass(frozen=True, eq=False)
class _Tracks:
    """The decoder's bookkeeping of each track, one row per tracker row (``kernels.track_names``)."""

    ids: NDArray[np.int64]  # the tracker's track ids (ascending: it appends new ones, keeps the order)
    origin: NDArray[np.int64]  # the last unshared target the track showed (_NONE: none)
    run_target: NDArray[np.int64]  # the target of its current run of frames (_NONE: none)
    run: NDArray[np.int64]  # frames in that run
    label: NDArray[np.int64]  # its instance label while it shows a shared code (_NONE: none)

    @staticmethod
    def empty() -> _Tracks:
        z = np.zeros(0, dtype=np.int64)
        return _Tracks(z, z, z, z, z)


class UvdarDecoder:
    """Decodes the frames of one camera, in order of time.

    Each frame is placed on the camera's frame grid by its time ``t`` (``uvdar.timing``):
    a frame missing from the input is a gap, its bits unknown to the code matching, not a
    shift of the code; a frame at the time of the previous one is a repeat and changes
    nothing. A frame whose background leaves no headroom for markers (saturated), or with more
    bright pixels than markers make (``DetectParams.max_bright``: noise, glitter), is logged once
    per decoder (``logging``, logger ``uvdar.decode``) and counted (``saturated_frames``,
    ``cluttered_frames``).

    Markers of a shared code (``DecoderParams.shared_targets``: several vehicles may blink
    f_AM at once) are told apart by their tracks: a marker that showed a vehicle's own
    code before the switch keeps that vehicle as its instance label (the tracker follows
    the blob through the change of code); a marker first seen with the shared code joins
    the nearest labelled marker of that code within ``instance_gate`` px, or starts a new
    vehicle with a fresh negative label; a marker known as one vehicle's names another only
    after ``origin_frames`` of its code (``keep_names``: a change of code passes through other
    vehicles' codes). One estimate per (target, instance). With a
    ``photometry`` of the camera, each estimate carries an upper bound on its range from its
    brightest marker (``TargetEstimates.range_max``; inf without).
    """

    def __init__(self, camera: CameraModel, layout: LedLayout, codes: CodeSet, fps: float,
                 params: DecoderParams | None = None, mask: NDArray[np.bool_] | None = None,
                 photometry: Photometry | None = None) -> None:
        if not fps > 0:
            raise ValueError(f"frame rate must be positive, got {fps}")
        kernels.warm_up()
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
        self.clock = FrameClock(1.0 / fps)
        self.saturated_frames = 0
        self.cluttered_frames = 0  # frames with too many bright pixels to read markers in
        self.background: Background | None = None  # of the last frame detected
        self.blobs = Blobs.empty()  # markers of the last frame detected
        self._detect = self.params.detect_params()
        self._bearings = bearing_table(camera)
        self._bearing_std = 0.7 / max(camera.width, 1) * np.pi  # ~0.7 px of a 180 deg fisheye
        # Per track, in the tracker's rows at the last frame followed: the last unshared target it
        # showed, the target of its current run of frames and its length, its instance label
        # while it shows a shared code.
        self._tracks = _Tracks.empty()
        self._shared = np.asarray(self.params.shared_targets, dtype=np.int64)
        self._fresh = 0
        self._codes = np.zeros(0, dtype=np.int64)  # the code each track shows now (-1: none)
        self._groups: tuple[list[tuple[int, int]], NDArray[np.int64], NDArray[np.int64]] = (
            [], np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64))

    def detect(self, image: NDArray[np.uint8] | SparseFrame) -> Blobs:
        """Markers of one frame with the configured detector."""
        p = self.params
        if image.shape != (self.camera.height, self.camera.width):
            raise ValueError(f"frame of {image.shape[1]}x{image.shape[0]} px does not match the "
                             f"calibration's {self.camera.width}x{self.camera.height}")
        if image.dtype != np.uint8:
            raise ValueError(f"frame of dtype {image.dtype}: the decoder reads 8-bit mono frames")
        find = find_fast_ring if p.detector == "fast" else find_blobs
        hint = None if self.background is None else int(self.background.threshold.min())
        blobs, self.background = find(image, self._detect, self.mask, hint=hint)
        self.blobs = blobs
        bg = self.background
        if bg.headroom < 1.0 - self._detect.saturated_fraction:
            self.saturated_frames += 1
            self._warn_first(self.saturated_frames, f"{100 * (1 - bg.headroom):.0f} % of a {image.shape[1]}x"
                             f"{image.shape[0]} frame has no headroom above its background (saturated): "
                             "markers there cannot be seen; lower the exposure or gain")
        elif bg.cluttered:
            self.cluttered_frames += 1
            self._warn_first(self.cluttered_frames, f"{100 * bg.bright:.1f} % of a frame's pixels rise above "
                             "its background (noise, glitter, a reflection): no markers read in such frames")
        return blobs

    @staticmethod
    def _warn_first(count: int, message: str) -> None:
        """Log ``message`` for the first frame of its kind; the others are only counted."""
        if count == 1:
            log.warning("%s (further ones are counted, not reported)", message)

    def _instances(self, members: NDArray[np.int64], pred: Vec) -> list[int]:
        """Instance labels of the tracks ``members`` (rows of the tracker) showing one shared
        code; ``pred`` (n,2): every track's predicted pixel."""
        ids = self.tracker.ids
        tracks = self._tracks
        labels: dict[int, int] = {}
        fresh = []
        for i in members.tolist():
            if tracks.label[i] != _NONE:
                labels[i] = int(tracks.label[i])
            elif tracks.origin[i] != _NONE:
                labels[i] = int(tracks.origin[i])
            else:
                fresh.append(i)
        for i in sorted(fresh, key=lambda i: ids[i]):
            near = [(float(np.linalg.norm(pred[j] - pred[i])), j) for j in labels]
            d, j = min(near, default=(np.inf, -1))
            if d <= self.params.instance_gate:
                labels[i] = labels[j]
            else:
                self._fresh += 1
                labels[i] = -self._fresh
        for i, label in labels.items():
            tracks.label[i] = label
        return [labels[i] for i in members.tolist()]

    def process(self, image: NDArray[np.uint8] | SparseFrame, frame: int, t: float) -> TargetEstimates:
        """Decode one frame (in order of time ``t``, s): the targets' estimates at it.
        ``frame`` labels the estimates (the frame's index in the input)."""
        if self.clock.advance(t):
            self._groups = self._follow(image)
        return self._estimate(frame, t)

    def update(self, image: NDArray[np.uint8] | SparseFrame, frame: int, t: float | None = None) -> None:
        """Follow the markers of one frame without estimating positions: for the frames of a
        batch whose estimates nobody reads (the tracks and codes come out as with ``process``).
        ``t`` defaults to ``frame / fps``."""
        if self.clock.advance(frame / self.fps if t is None else t):
            self._groups = self._follow(image)

    def _follow(self, image: NDArray[np.uint8] | SparseFrame
                ) -> tuple[list[tuple[int, int]], NDArray[np.int64], NDArray[np.int64]]:
        """Detection, tracking, code matching and instance labels of the frame at the clock's
        grid frame. Returns the (target, instance) keys in order, the tracker rows of their
        markers one key after another, and where each key's rows start (``(keys+1,)``)."""
        slot = self.clock.slot
        blobs = self.detect(image)
        tr = self.tracker
        tr.update(slot, blobs)
        m = self.matcher
        ready = (slot - tr.start + 1 >= m.min_age) & tr.steady()
        codes, _ = m.match_windows(tr.window(m.length), ready, tr.code)
        tr.code = np.where(codes >= 0, codes, tr.code)
        self._codes = codes
        # A target's markers: identified tracks seen within the last few frames.
        sel = np.nonzero((codes >= 0) & (slot - tr.last_seen <= self.params.tracker.max_missed))[0]
        target = codes[sel] // self.signals
        shared = self.params.shared_targets
        if not shared:
            order = np.argsort(target, kind="stable")
            rows, target = sel[order], target[order]
            starts = kernels.group_starts(target)
            return [(int(k), int(k)) for k in target[starts[:-1]]], rows, starts
        return self._shared_groups(sel, target)

    def _shared_groups(self, sel: NDArray[np.int64], target: NDArray[np.int64]
                       ) -> tuple[list[tuple[int, int]], NDArray[np.int64], NDArray[np.int64]]:
        """``_follow``'s groups with the instance bookkeeping of shared codes. Only a code read
        for a while names a marker's vehicle (``origin_frames``): a marker whose code is changing
        matches other codes for a frame or two (``keep_names``: it stays with its vehicle)."""
        t = self._tracks
        ids = self.tracker.ids
        origin, run_target, run, label, is_shared, keep = kernels.track_names(
            t.ids, t.origin, t.run_target, t.run, t.label, ids, sel, target, self._shared,
            self.params.origin_frames, self.params.keep_names, _NONE)
        self._tracks = _Tracks(ids.copy(), origin, run_target, run, label)
        instance = target.copy()  # an unshared code's instance is its target
        if is_shared.any():
            pred = self.tracker.predict(self.clock.slot)
            codes = target[is_shared]
            for code in codes[np.sort(np.unique(codes, return_index=True)[1])].tolist():  # as they come
                at = np.nonzero(is_shared & (target == code))[0]
                instance[at] = self._instances(sel[at], pred)
        rows, target, instance = sel[keep], target[keep], instance[keep]
        # By (target, instance), each group in the order of sel (instances fit in 32 bits).
        order = np.argsort((target << 32) + (instance + (1 << 31)), kind="stable")
        rows, target, instance = rows[order], target[order], instance[order]
        new = np.ones(len(rows), dtype=bool)
        new[1:] = (target[1:] != target[:-1]) | (instance[1:] != instance[:-1])
        first = np.nonzero(new)[0]
        keys = list(zip(target[first].tolist(), instance[first].tolist()))
        return keys, rows, np.append(first, len(rows)).astype(np.int64)

    def _estimate(self, frame: int, t: float) -> TargetEstimates:
        """Position, covariance and range bound of each (target, instance) of the last frame
        followed, from its markers' positions predicted at the clock's grid frame."""
        keys, rows, starts = self._groups
        tr = self.tracker
        slot = self.clock.slot
        uv = tr.uv[rows] + tr.velocity[rows] * (slot - tr.last_seen[rows])[:, None]
        bearings = self._bearings.unproject(uv)
        ok = np.isfinite(bearings).all(axis=1)  # markers off the model's domain carry no bearing
        shown = kernels.group_mode(self._codes[rows], starts)
        brightest = np.maximum.reduceat(tr.intensity[rows], starts[:-1]) if len(rows) else np.zeros(0)
        if ok.all():
            kept, count, inside = keys, np.diff(starts), starts
        else:
            group = np.repeat(np.arange(len(keys)), np.diff(starts))
            count = np.bincount(group[ok], minlength=len(keys))
            has = count > 0
            kept = [k for k, h in zip(keys, has) if h]
            count, shown, brightest = count[has], shown[has], brightest[has]
            bearings = bearings[ok]
            inside = np.concatenate([[0], np.cumsum(count)]).astype(np.int64)
        n = len(kept)
        pos, cov = estimate_positions(bearings, inside, self.model, self._bearing_std)
        bound = self.photometry.max_range(brightest) if self.photometry is not None else np.full(n, np.inf)
        return TargetEstimates(frame=frame, t=t, target=np.array([k[0] for k in kept], dtype=np.int64),
                               position=pos, covariance=cov,
                               n_markers=np.asarray(count, dtype=np.int64),
                               code=shown.reshape(n),
                               instance=np.array([k[1] for k in kept], dtype=np.int64),
                               range_max=np.asarray(bound, dtype=np.float64).reshape(n))
