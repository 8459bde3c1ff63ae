"""Bright-marker detection in UV frames: the real system's FAST-like ring test, and a
connected-component detector that also handles large blobs and rejects the sun.

Frames are ``(h, w)`` uint8; pixels ``(u, v)`` = (column, row), centres at integers.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]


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


def _ring(radius: int) -> NDArray[np.int64]:
    """Integer offsets ``(k,2)`` (du, dv) of a Bresenham-like circle of ``radius`` px."""
    ang = np.linspace(0, 2 * np.pi, 8 * radius, endpoint=False)
    pts = np.unique(np.round(np.column_stack([np.cos(ang), np.sin(ang)]) * radius).astype(np.int64), axis=0)
    return pts


def detect_fast_ring(image: NDArray[np.uint8], threshold: int = 50, radius: int = 3,
                     mask: NDArray[np.bool_] | None = None) -> Blobs:
    """The real UVDAR's marker test: a pixel above ``threshold`` whose ring of ``radius`` px is
    darker than it by at least ``threshold / 2`` everywhere; touching hits merge into one marker
    at their intensity-weighted centroid. Blobs wider than the ring fail the test (as on the
    real system)."""
    img = np.asarray(image)
    h, w = img.shape
    nz = cv2.findNonZero(cv2.threshold(img, threshold, 1, cv2.THRESH_BINARY)[1])
    if nz is None:
        return Blobs.empty()
    nz = nz.reshape(-1, 2)
    us, vs = nz[:, 0], nz[:, 1]
    keep = (us >= radius) & (us < w - radius) & (vs >= radius) & (vs < h - radius)
    if mask is not None:
        keep &= mask[vs, us]
    vs, us = vs[keep], us[keep]
    if len(us) == 0:
        return Blobs.empty()
    ring = _ring(radius)
    centre = img[vs, us].astype(np.int16)
    around = img[vs[:, None] + ring[None, :, 1], us[:, None] + ring[None, :, 0]].astype(np.int16)
    hit = np.all(around <= centre[:, None] - threshold // 2, axis=1)
    if not hit.any():
        return Blobs.empty()
    hu, hv = us[hit].astype(np.int64), vs[hit].astype(np.int64)
    n, lab = _sparse_components(hu, hv, w)
    wgt = np.maximum(img[hv, hu].astype(np.float64) - _background(img), 0.0) + 1e-6
    sums = np.bincount(lab, weights=wgt, minlength=n)
    cent = np.column_stack([np.bincount(lab, weights=wgt * hu, minlength=n),
                            np.bincount(lab, weights=wgt * hv, minlength=n)]) / sums[:, None]
    return Blobs(cent, sums, np.bincount(lab, minlength=n).astype(np.int64))


def _background(img: NDArray[np.uint8]) -> float:
    """Median of a sparse grid of pixels: the level markers stand out from."""
    return float(np.median(img[::16, ::16]))


def _sparse_components(us: NDArray[np.int64], vs: NDArray[np.int64],
                       width: int) -> tuple[int, NDArray[np.int64]]:
    """8-connected components of a sparse set of pixels: (count, label per pixel, 0-based,
    numbered in raster order of each component's first pixel).

    Bright pixels are few in a UV frame, so labelling them beats labelling the whole frame:
    pixels in raster order make horizontal runs; runs linked through their pixels' three
    lower neighbours (a sorted search) take the least run index along the links, with
    pointer jumping, until nothing changes (a few rounds: blobs are a few rows tall)."""
    n = len(us)
    if n == 0:
        return 0, np.zeros(0, dtype=np.int64)
    key = vs.astype(np.int64) * (width + 2) + us
    order = np.argsort(key)
    key_sorted = key[order]
    starts = np.ones(n, dtype=bool)
    starts[1:] = key_sorted[1:] != key_sorted[:-1] + 1  # right neighbours share a run
    run = np.cumsum(starts) - 1
    a, b = [], []
    for off in (width + 1, width + 2, width + 3):  # down-left, down, down-right
        target = key_sorted + off
        pos = np.minimum(np.searchsorted(key_sorted, target), n - 1)
        hit = key_sorted[pos] == target
        a.append(run[hit])
        b.append(run[pos[hit]])
    up, down = np.concatenate(a), np.concatenate(b)
    lab = np.arange(int(run[-1]) + 1)
    while len(up):
        low = np.minimum(lab[up], lab[down])
        new = lab.copy()
        np.minimum.at(new, up, low)
        np.minimum.at(new, down, low)
        new = new[new]  # pointer jumping
        if np.array_equal(new, lab):
            break
        lab = new
    roots, comp = np.unique(lab, return_inverse=True)  # the least run of each: raster order
    labels = np.empty(n, dtype=np.int64)
    labels[order] = comp[run]
    return len(roots), labels


def detect_blobs(image: NDArray[np.uint8], threshold: int = 50, max_area: int = 400,
                 min_peak: int | None = None, mask: NDArray[np.bool_] | None = None) -> Blobs:
    """Connected components above ``threshold`` (8-connected) with intensity-weighted
    sub-pixel centroids; 1-px points and large saturated blobs alike. Components larger
    than ``max_area`` px (the sun, reflections of the sky) are rejected."""
    img = np.asarray(image)
    binary = cv2.threshold(img, threshold, 1, cv2.THRESH_BINARY)[1]
    if mask is not None:
        binary &= mask.astype(np.uint8)
    nz = cv2.findNonZero(binary)
    if nz is None:
        return Blobs.empty()
    nz = nz.reshape(-1, 2)
    us, vs = nz[:, 0].astype(np.int64), nz[:, 1].astype(np.int64)
    n, lab = _sparse_components(us, vs, img.shape[1])
    w = np.maximum(img[vs, us].astype(np.float64) - _background(img), 0.0) + 1e-6
    sums = np.bincount(lab, weights=w, minlength=n)
    cent = np.column_stack([np.bincount(lab, weights=w * us, minlength=n),
                            np.bincount(lab, weights=w * vs, minlength=n)]) / sums[:, None]
    area = np.bincount(lab, minlength=n).astype(np.int64)
    keep = area <= max_area
    if min_peak is not None:
        peak = np.zeros(n)
        np.maximum.at(peak, lab, img[vs, us])
        keep &= peak >= min_peak
    return Blobs(cent[keep], sums[keep], area[keep])
