"""Bright-marker detection in UV frames: the real system's FAST-like ring test, and a
connected-component detector that also handles large blobs and rejects the sun.

Both find markers against the frame's own background, not a fixed level: the background
is read off a coarse grid of pixels (one per ``tile`` px square) with a grey opening that
removes everything smaller than the grid's three cells (markers, glints), and a pixel is
a marker pixel when it rises above its tile's background by ``contrast`` DN (or by
``noise_k`` read-noise sigmas where the camera is noisier) and above the absolute floor
``threshold``. A dark UV frame keeps the real system's 50 DN; a grey simulator frame, a
sky gradient, vignetting, a bright day or a changed exposure move the threshold with the
background. A glare fragment (a dimmer blob a few pixels from a brighter one) is part of
the brighter marker's light, not a marker of its own.

The cost of a frame is bounded whatever it shows: a few full-frame passes of OpenCV
(threshold, count), a labelling of the bright pixels that is sparse while they are few
and one OpenCV pass when they are many, and at most ``max_markers`` markers out. A sparse
frame (``uvdar.sparse.SparseFrame``: the lit blocks over a base that stays below the
threshold) costs no full-frame pass: the grid's samples and the noise are read where they
lie, the bright pixels only in its blocks; the markers are those of its dense frame.

Frames are ``(h, w)`` uint8; pixels ``(u, v)`` = (column, row), centres at integers; DN.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from uvdar import kernels
from uvdar.sparse import SparseFrame

Vec = NDArray[np.float64]

_K3 = np.ones((3, 3), np.uint8)


@dataclass(frozen=True, eq=False)
class Blobs:
    """Detected markers of one frame: one row each."""

    uv: Vec  # (n,2) px, sub-pixel centroids
    intensity: Vec  # (n,) DN summed above the local background
    area: NDArray[np.int64]  # (n,) px

    def __post_init__(self) -> None:
        n = len(self.uv)
        uv = np.asarray(self.uv, dtype=np.float64).reshape(n, 2)
        if np.shape(self.intensity) != (n,) or np.shape(self.area) != (n,):
            raise ValueError("Blobs fields disagree in length")
        object.__setattr__(self, "uv", uv)

    def __len__(self) -> int:
        return len(self.uv)

    def __getitem__(self, mask) -> Blobs:
        return Blobs(self.uv[mask], self.intensity[mask], self.area[mask])

    @staticmethod
    def empty() -> Blobs:
        return Blobs(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64))


@dataclass(frozen=True)
class DetectParams:
    """Marker detection against the local background."""

    threshold: int = 50  # DN, absolute floor: a marker pixel is always above it (the real system's 50)
    contrast: int = 36  # DN, least rise above the local background (the real system's 50 over its ~14 DN sky)
    noise_k: float = 8.0  # the rise is at least this many read-noise sigmas of the frame
    tile: int = 8  # px, side of the background grid's cells
    max_area: int = 400  # px, larger bright regions (the sun, sky reflections) are not markers
    max_markers: int = 128  # the brightest this many markers of a frame (salt noise, glitter: a LED spot
    # outshines a noise pixel)
    glare_area: int = 16  # px, a blob this large (a near, saturated LED) casts glare ...
    glare_gap: float = 2.0  # ... onto dim blobs whose edge is within its radius plus this of its edge,
    glare_ratio: float = 0.15  # ... and whose summed intensity is at most this fraction of its own
    ring_radius: int = 3  # px, the FAST-like test's ring
    sparse_limit: int = 4096  # bright pixels labelled sparsely; more: one full-frame OpenCV labelling
    max_bright: float = 0.03  # a frame with more of its pixels above the threshold (noise, glitter,
    # a sky reflection; 30 blobs of max_area in a 752x480 frame) is cluttered: no markers are read
    saturated_fraction: float = 0.5  # a frame with no headroom over this fraction of its area is saturated

    def __post_init__(self) -> None:
        if not 0 <= self.threshold < 255 or not 0 < self.contrast < 255:
            raise ValueError("DetectParams.threshold must be in [0, 255) and contrast in (0, 255) DN")
        if min(self.tile - 1, self.ring_radius, self.max_area, self.max_markers, self.glare_area) < 1:
            raise ValueError("DetectParams.tile, ring_radius, max_area and max_markers must be positive")
        if (self.noise_k < 0 or self.glare_gap < 0 or not 0 <= self.glare_ratio <= 1
                or not 0 < self.max_bright <= 1):
            raise ValueError("DetectParams.noise_k and glare_gap must be >= 0, glare_ratio in [0, 1], "
                             "max_bright in (0, 1]")


@dataclass(frozen=True, eq=False)
class Background:
    """A frame's background on the detection grid."""

    level: NDArray[np.uint8]  # (ceil(h/tile), ceil(w/tile)) DN, the background of each cell
    threshold: NDArray[np.int16]  # same shape, DN: marker pixels are above it (>= 255: no headroom)
    noise: float  # DN, read-noise sigma of the frame
    tile: int  # px
    samples: NDArray[np.uint8] | None = None  # same shape, DN: the pixel at each cell's centre
    bright: float = 0.0  # fraction of the frame's pixels above the threshold (set by the detectors)
    cluttered: bool = False  # more than DetectParams.max_bright of them: no markers were read

    @property
    def headroom(self) -> float:
        """Fraction of the frame where a marker can still rise above the background."""
        return float(np.count_nonzero(self.threshold < 255)) / self.threshold.size


def estimate_background(image: NDArray[np.uint8] | SparseFrame,
                        params: DetectParams = DetectParams()) -> Background:
    """The background of a ``(h, w)`` uint8 frame on a grid of ``params.tile`` px cells.

    One sample per cell (its centre pixel), a 3x3 grey opening of the samples (a marker or
    glint covers at most a few samples: the erosion removes it, the dilation restores the
    extended background), and a threshold per cell: the cell's background dilated by one cell
    (so that a sun disc's rim, which the grid resolves to a cell, is not a marker) plus the
    rise, floored at ``params.threshold``. The noise sigma is the median absolute difference
    of horizontally adjacent pixels on a sparser grid (1.4826 / sqrt 2 of it)."""
    sparse = isinstance(image, SparseFrame)
    img = image if sparse else np.asarray(image)
    h, w = img.shape
    t = params.tile
    half = t // 2
    if sparse:
        samples = img.at_grid(half, half, t, (len(range(half, h, t)), len(range(half, w, t))))
        noise = _noise_sigma_sparse(img, half, 2 * t)
    else:
        samples = np.ascontiguousarray(img[half::t, half::t])
        noise = kernels.noise_sigma(img, half, 2 * t)
    rows, cols = -(-h // t), -(-w // t)
    if samples.shape != (rows, cols):  # a last partial cell without a centre pixel: its edge
        samples = np.pad(samples, ((0, rows - samples.shape[0]), (0, cols - samples.shape[1])), mode="edge")
    opened = cv2.dilate(cv2.erode(samples, _K3), _K3)
    rise = int(np.ceil(max(params.contrast, params.noise_k * noise)))
    threshold = np.maximum(cv2.dilate(opened, _K3).astype(np.int16) + rise, params.threshold).astype(np.int16)
    # The level markers are weighed above: the samples' 3x3 median, unbiased on a noisy
    # background (the opening's min-then-max sits below its mean by about a sigma).
    return Background(level=cv2.medianBlur(samples, 3), threshold=threshold, noise=noise, tile=t,
                      samples=samples)


def _noise_sigma_sparse(frame: SparseFrame, start: int, step: int) -> float:
    """``kernels.noise_sigma`` of a sparse frame: the same pixel pairs, read where they lie."""
    h, w = frame.shape
    count = (len(range(start, h, step)), len(range(start, w - 1, step)))
    d = np.abs(frame.at_grid(start, start, step, count).astype(np.int16)
               - frame.at_grid(start, start + 1, step, count)).ravel()
    if d.size == 0:
        return 0.0
    return 1.4826 / np.sqrt(2.0) * float(np.partition(d, d.size // 2)[d.size // 2])


def _bright_sparse(frame: SparseFrame, params: DetectParams, bg: Background, label: bool
                   ) -> tuple[NDArray[np.int64], NDArray[np.int64], int, NDArray[np.int64], Background,
                              NDArray[np.uint8] | None] | None:
    """``_bright_pixels`` of a sparse frame with background ``bg`` from its blocks alone, or None
    where the dense frame must be read (its base may rise above the threshold; more bright pixels
    than a sparse labelling takes). Each branch mirrors the dense one, so pixels, labels and
    counts agree."""
    none = np.zeros(0, np.int64)
    lowest = int(bg.threshold.min())
    if lowest >= 255:
        return none, none, 0, none, bg, None
    if frame.base_peak > lowest:
        return None
    varies = int(bg.threshold.max()) > lowest
    many = (varies and bg.samples is not None
            and np.count_nonzero(bg.samples > lowest) * bg.tile**2 > params.sparse_limit)
    v, u, vals = kernels.bright_in_blocks(frame.rows, frame.cols, frame.pixels, *frame.shape, lowest)
    count = params.sparse_limit + 1 if many else len(v)
    if count > params.sparse_limit and varies:  # the dense frame's per-pixel comparison
        keep = vals > np.minimum(bg.threshold, 255)[v // bg.tile, u // bg.tile]
        v, u, vals = v[keep], u[keep], vals[keep]
        count = len(v)
        varies = False
    if count > params.sparse_limit:  # the dense frame labels these with OpenCV
        return None
    size = frame.size
    cluttered = count > params.max_bright * size
    bg = replace(bg, bright=count / size, cluttered=cluttered)
    if count == 0 or cluttered:
        return none, none, 0, none, bg, None
    if varies:
        keep = vals > bg.threshold[v // bg.tile, u // bg.tile]
        u, v, vals = u[keep], v[keep], vals[keep]
    if not label:
        return u, v, 0, none, bg, None
    n, lab = kernels.components(u, v)
    return u, v, n, lab, bg, vals


def _upsample(cells: NDArray[np.uint8], tile: int, h: int, w: int) -> NDArray[np.uint8]:
    """A per-cell map at full resolution (each cell's value over its ``tile`` x ``tile`` px)."""
    rows, cols = cells.shape
    out = np.empty((rows * tile, cols * tile), np.uint8)
    out.reshape(rows, tile, cols * tile)[:] = np.repeat(cells, tile, axis=1)[:, None, :]
    return out[:h, :w]


def _bright_pixels(img: NDArray[np.uint8], params: DetectParams, mask: NDArray[np.bool_] | None,
                   background: Background | None, label: bool = True, hint: int | None = None
                   ) -> tuple[NDArray[np.int64], NDArray[np.int64], int, NDArray[np.int64], Background,
                              NDArray[np.uint8] | None]:
    """Pixels above their cell's threshold: columns, rows (raster order), their components
    (count, label per pixel: 0-based, numbered in raster order of each component's first pixel;
    with ``label`` False, 0 and no labels), the frame's background and the pixels' values where
    they were read on the way (a sparse frame's blocks), else None. ``hint``: the lowest
    threshold of the frame before (a decoder's), where this frame's likely lies."""
    if isinstance(img, SparseFrame):
        # The background is the dense frame's: a frame read densely after all keeps it.
        background = background if background is not None else estimate_background(img, params)
        if mask is None:
            got = _bright_sparse(img, params, background, label)
            if got is not None:
                return got
        img = img.dense()
    h, w = img.shape
    none = np.zeros(0, np.int64)
    # A threshold first: it streams the frame into the cache, which the background's sparse
    # samples would otherwise fetch line by line; at the floor on a dark frame, or at the frame
    # before's level on a steady one, it is the final one.
    first = params.threshold if hint is None else max(params.threshold, min(int(hint), 254))
    binary = cv2.threshold(img, first, 255, cv2.THRESH_BINARY)[1]
    bg = background if background is not None else estimate_background(img, params)
    lowest = int(bg.threshold.min())
    if lowest >= 255:
        return none, none, 0, none, bg, None
    allowed = None if mask is None else np.asarray(mask, dtype=bool).view(np.uint8)
    varies = int(bg.threshold.max()) > lowest
    # The grid's samples tell whether the lowest threshold leaves few pixels to sort per cell.
    many = (varies and bg.samples is not None
            and np.count_nonzero(bg.samples > lowest) * bg.tile**2 > params.sparse_limit)
    count = params.sparse_limit + 1
    if not many:
        if lowest != first:
            binary = cv2.threshold(img, lowest, 255, cv2.THRESH_BINARY)[1]
        if allowed is not None:
            binary = cv2.bitwise_and(binary, binary, mask=allowed)
        count = cv2.countNonZero(binary)
    if count > params.sparse_limit and varies:  # many above the lowest threshold: compare per pixel
        full = _upsample(np.minimum(bg.threshold, 255).astype(np.uint8), bg.tile, h, w)
        binary = cv2.compare(img, full, cv2.CMP_GT)
        if allowed is not None:
            binary = cv2.bitwise_and(binary, binary, mask=allowed)
        count = cv2.countNonZero(binary)
        varies = False
    cluttered = count > params.max_bright * img.size
    bg = replace(bg, bright=count / img.size, cluttered=cluttered)
    if count == 0 or cluttered:
        return none, none, 0, none, bg, None
    nz = cv2.findNonZero(binary).reshape(-1, 2)
    us, vs = nz[:, 0].astype(np.int64), nz[:, 1].astype(np.int64)
    if varies:  # a few pixels above the lowest threshold: each against its own cell's
        keep = img[vs, us] > bg.threshold[vs // bg.tile, us // bg.tile]
        us, vs = us[keep], vs[keep]
    if not label:
        return us, vs, 0, none, bg, None
    if count > params.sparse_limit:  # many (the binary is final here): one OpenCV labelling
        n, labels = cv2.connectedComponentsWithAlgorithm(binary, 8, cv2.CV_32S, cv2.CCL_SAUF)
        return us, vs, n - 1, labels[vs, us].astype(np.int64) - 1, bg, None
    n, lab = kernels.components(us, vs)
    return us, vs, n, lab, bg, None


def glare_fragments(uv: Vec, intensity: Vec, area: NDArray[np.int64], source_area: int = 16,
                    gap: float = 2.0, ratio: float = 0.15) -> NDArray[np.bool_]:
    """Which blobs ``(n,)`` are glare of a brighter one: a source of ``source_area`` px or more
    (a near LED, saturated), the blob at most ``ratio`` of its summed intensity, their edges at
    most the source's radius plus ``gap`` px apart (radius: sqrt(area / pi)). Only near LEDs
    flare, and their neighbours on the MAV are tens of px away; far MAVs' LEDs lie 3-4 px
    apart, one often a tenth as bright as the next (turned away), and are never glare."""
    return kernels.glare(np.ascontiguousarray(uv, dtype=np.float64), np.asarray(intensity, dtype=np.float64),
                         np.asarray(area, dtype=np.int64), int(source_area), float(gap), float(ratio))


def _select(cent: Vec, sums: Vec, area: NDArray[np.int64], keep: NDArray[np.bool_],
            params: DetectParams) -> Blobs:
    """The markers among measured components: size limit, the brightest ``max_markers``,
    glare removed; in the components' (raster) order."""
    idx = np.nonzero(keep)[0]
    if len(idx) > params.max_markers:
        idx = np.sort(idx[np.argpartition(-sums[idx], params.max_markers - 1)[: params.max_markers]])
    uv, s, a = cent[idx], sums[idx], area[idx]
    real = ~glare_fragments(uv, s, a, params.glare_area, params.glare_gap, params.glare_ratio)
    return Blobs(uv[real], s[real], a[real])


def find_blobs(image: NDArray[np.uint8] | SparseFrame, params: DetectParams = DetectParams(),
               mask: NDArray[np.bool_] | None = None, min_peak: int | None = None,
               background: Background | None = None, hint: int | None = None) -> tuple[Blobs, Background]:
    """Connected components (8-connected) of the pixels above the local threshold, with
    intensity-weighted sub-pixel centroids; 1-px points and large saturated blobs alike.
    Components larger than ``max_area`` px are rejected, glare fragments dropped. Returns the
    markers and the frame's background (for its headroom). ``hint`` (DN): the lowest threshold
    of the frame before, which saves a pass over a steady background (the result is the same)."""
    img = image if isinstance(image, SparseFrame) else np.asarray(image)
    us, vs, n, lab, bg, values = _bright_pixels(img, params, mask, background, hint=hint)
    if n == 0:
        return Blobs.empty(), bg
    if values is None:
        values = img.at(vs, us) if isinstance(img, SparseFrame) else img[vs, us]
    cent, sums, area, peak = kernels.measure(values, bg.level, bg.tile, us, vs, lab, n)
    keep = area <= params.max_area
    if min_peak is not None:
        keep &= peak >= min_peak
    return _select(cent, sums, area, keep, params), bg


@lru_cache(maxsize=8)
def _ring(radius: int) -> NDArray[np.int64]:
    """Integer offsets ``(k,2)`` (du, dv) of a Bresenham-like circle of ``radius`` px."""
    ang = np.linspace(0, 2 * np.pi, 8 * radius, endpoint=False)
    pts = np.unique(np.round(np.column_stack([np.cos(ang), np.sin(ang)]) * radius).astype(np.int64), axis=0)
    return pts


def find_fast_ring(image: NDArray[np.uint8] | SparseFrame, params: DetectParams = DetectParams(),
                   mask: NDArray[np.bool_] | None = None, background: Background | None = None,
                   hint: int | None = None) -> tuple[Blobs, Background]:
    """The real UVDAR's marker test on the local threshold: a pixel above its cell's threshold
    whose ring of ``ring_radius`` px is darker than it everywhere by half the rise over the
    background (at least ``threshold / 2``); touching hits merge into one marker at their
    intensity-weighted centroid. Blobs wider than the ring fail the test (as on the real
    system). Returns the markers and the frame's background; ``hint`` as for ``find_blobs``."""
    img = image.dense() if isinstance(image, SparseFrame) else np.asarray(image)  # the ring reads around
    h, w = img.shape
    us, vs, n, _, bg, _ = _bright_pixels(img, params, mask, background, label=False, hint=hint)
    radius = params.ring_radius
    keep = (us >= radius) & (us < w - radius) & (vs >= radius) & (vs < h - radius)
    us, vs = us[keep], vs[keep]
    if len(us) == 0:
        return Blobs.empty(), bg
    hit = kernels.ring_test(img, us, vs, _ring(radius), bg.threshold, bg.level, bg.tile, params.threshold)
    if not hit.any():
        return Blobs.empty(), bg
    hu, hv = us[hit], vs[hit]
    n, lab = kernels.components(hu, hv)
    cent, sums, area, _ = kernels.measure(img[hv, hu], bg.level, bg.tile, hu, hv, lab, n)
    return _select(cent, sums, area, np.ones(n, dtype=bool), params), bg


def _params(threshold: int | None, max_area: int | None, params: DetectParams | None) -> DetectParams:
    p = params or DetectParams()
    if threshold is not None:
        p = replace(p, threshold=int(threshold))
    if max_area is not None:
        p = replace(p, max_area=int(max_area))
    return p


def detect_blobs(image: NDArray[np.uint8] | SparseFrame, threshold: int | None = None,
                 max_area: int | None = None, min_peak: int | None = None,
                 mask: NDArray[np.bool_] | None = None, params: DetectParams | None = None) -> Blobs:
    """The markers of one ``(h, w)`` uint8 frame by connected components against the local
    background (``find_blobs``). ``threshold`` (DN, the absolute floor) and ``max_area`` (px)
    override those of ``params`` (default ``DetectParams()``, which suits any background)."""
    return find_blobs(image, _params(threshold, max_area, params), mask, min_peak)[0]


def detect_fast_ring(image: NDArray[np.uint8], threshold: int | None = None, radius: int | None = None,
                     mask: NDArray[np.bool_] | None = None, params: DetectParams | None = None) -> Blobs:
    """The markers of one frame by the real system's ring test against the local background
    (``find_fast_ring``); ``threshold`` (DN floor) and ``radius`` (px) override ``params``."""
    p = _params(threshold, None, params)
    if radius is not None:
        p = replace(p, ring_radius=int(radius))
    return find_fast_ring(image, p, mask)[0]
