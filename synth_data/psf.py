"""The analytic renderer's point-spread function: a pixel-integrated Gaussian core plus a
wide blooming halo, summed over the instants of an exposure (motion blur), with shot noise.

Each source is drawn in its own window about its flux-weighted centre: the first of a few
radii beyond which its light provably falls below 0.2 DN, or its camera's batch window if
that is smaller (where the batch's brightest source falls below 0.25 DN), so that the pixels
drawn (> 0.25 DN) and their values are those of the batch's window, at the cost of each
source's own footprint. Pixels ``(u, v)`` = (column, row), centres at integers; DN.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.special import erf, erfc

Vec = NDArray[np.float64]


class SensorParams(Protocol):
    """What the PSF reads of a sensor (``synth_data.analytic.SensorParams`` has it)."""

    halo_sigma: float  # px, blooming halo
    halo_fraction: float  # of the flux in the halo
    gain: float  # DN per electron: shot-noise variance = gain x signal


def pixel_gaussian(centre: Vec, start: NDArray[np.int64], size: int, sigma: float) -> Vec:
    """Pixel-integrated 1D Gaussian ``(..., size)`` of unit mass centred at ``centre`` (...)."""
    edges = start[..., None] + np.arange(size + 1) - 0.5 - centre[..., None]
    cdf = erf(edges / (np.sqrt(2.0) * sigma))
    return 0.5 * (cdf[..., 1:] - cdf[..., :-1])


RADIUS_STEPS = (2, 3, 4, 6, 9)  # px, the windows a source's PSF is drawn in (and the batch's)


def footprint_window(total: Vec, streak: Vec, sigma: float, halo_sigma: float | None, halo_fraction: float,
                     steps: NDArray[np.int64]) -> NDArray[np.int64]:
    """Per source ``(k,)`` of ``total`` DN whose sub-sample positions lie within ``streak`` px
    of its flux-weighted centre: the first of the radii ``steps`` (px, increasing; the last
    is taken where none holds) such that every pixel more than that many px (in either axis)
    from the rounded centre receives at most 0.2 DN. There, in that axis, each sub-sample's
    Gaussian is at least ``r - streak`` px from the pixel's edge: the pixel gets at most its
    tail beyond that, times the largest share one pixel takes in the other axis
    (``erf(1 / (2 sqrt 2 sigma))``)."""
    gap = np.maximum(steps[None, :-1] - streak[:, None], 0.0)  # (k, steps - 1)
    bound = ((1.0 - halo_fraction) * erf(0.5 / (np.sqrt(2.0) * sigma))
             * 0.5 * erfc(gap / (np.sqrt(2.0) * sigma)))
    if halo_sigma is not None:
        bound = bound + halo_fraction * erf(0.5 / (np.sqrt(2.0) * halo_sigma)) * 0.5 * erfc(
            gap / (np.sqrt(2.0) * halo_sigma))
    ok = np.concatenate([total[:, None] * bound <= 0.2, np.ones((len(total), 1), bool)], axis=1)
    return steps[np.argmax(ok, axis=1)]


def batch_radius(sensor: SensorParams, sigma: float, use_halo: bool, brightest: float, streak: float) -> int:
    """The window (px) of a camera's batch: where the widest component of its brightest source
    (``brightest`` DN) falls below 0.25 DN, at most 4 sigma + 2, widened by the batch's largest
    motion within an exposure (``streak`` px)."""
    reach_sigma = sensor.halo_sigma if use_halo else sigma
    reach_flux = brightest * (sensor.halo_fraction if use_halo else 1.0)
    level = max(reach_flux / (2 * np.pi * reach_sigma**2) / 0.25, 1.0)
    return int(min(np.ceil(reach_sigma * np.sqrt(2 * np.log(level))) + 1,
                   np.ceil(4 * reach_sigma) + 2) + np.ceil(min(streak, 64.0)))


def deposits(sensor: SensorParams, uv: Vec, flux: Vec, sigma: float, halo: bool, shape: tuple[int, int],
             rngs: list[np.random.Generator]) -> list[tuple[NDArray[np.int64], Vec] | None]:
    """What the PSFs (with shot noise) of point sources add to the frames of ``c`` cameras of
    one ``sensor`` and frame ``shape`` (h, w): the sources at ``uv`` ``(c, f, n, s, 2)`` px
    (NaN: not imaged) with ``flux`` ``(c, f, n, s)`` DN at the ``s`` instants of each
    exposure; per camera, flat pixel indices ``f * h * w + row * w + column`` (sorted, unique)
    and the DN each receives, or None if nothing; each camera's shot noise from its own stream
    ``rngs[c]``."""
    s = sensor
    h, w = shape
    n_c = len(rngs)
    total = flux.sum(axis=3)  # (c,f,n)
    cam_of, frame_of, which = np.nonzero(total > 0.5)
    out: list[tuple[NDArray[np.int64], Vec] | None] = [None] * n_c
    if len(which) == 0:
        return out
    uv = np.nan_to_num(uv[cam_of, frame_of, which])  # (k,s,2)
    flux = flux[cam_of, frame_of, which]  # (k,s)
    use_halo = halo and s.halo_fraction > 0
    centre = (flux[..., None] * uv).sum(axis=1) / flux.sum(axis=1)[:, None]
    streak = np.abs(uv - centre[:, None, :]).max(axis=(1, 2))  # motion within the exposure, px
    bounds = np.searchsorted(cam_of, np.arange(n_c + 1))
    has = np.nonzero(np.diff(bounds))[0]
    brightest = total.reshape(n_c, -1).max(axis=1)
    radius = np.zeros(n_c, np.int64)
    for c in has.tolist():
        radius[c] = batch_radius(s, sigma, use_halo, brightest[c], streak[bounds[c]:bounds[c + 1]].max())
    # Each source's own window: the first of a few radii beyond which its PSF provably adds at
    # most a fifth of a DN, or its camera's batch window if that is smaller. A pixel outside it
    # gets no more than the pixels the batch's window would have drawn there (below 0.25 DN:
    # none), so the drawn pixels and their values are the same, at the cost of each source's
    # own footprint rather than the brightest one's.
    steps = np.array(RADIUS_STEPS + (1 << 30,), np.int64)
    window = np.minimum(footprint_window(flux.sum(axis=1), streak, sigma, s.halo_sigma if use_halo else None,
                                          s.halo_fraction if use_halo else 0.0, steps), radius[cam_of])
    parts = []
    for r in np.unique(window).tolist():
        sel = np.nonzero(window == r)[0]
        parts.append(patch_pixels(s, sel, uv[sel], flux[sel], centre[sel], r, sigma, use_halo))
    kk = np.concatenate([q[0] for q in parts])
    order = np.argsort(kk, kind="stable")  # camera by camera, source by source, in raster order
    kk, rows, cols, signal = (np.concatenate([q[i] for q in parts])[order] for i in range(4))
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    kk, signal = kk[inside], signal[inside]
    idx = (frame_of[kk] * h + rows[inside]) * w + cols[inside]
    cuts = np.searchsorted(kk, bounds)
    for c in has.tolist():
        lo, hi = cuts[c], cuts[c + 1]
        sig = signal[lo:hi]
        sig = sig + np.sqrt(s.gain * sig) * rngs[c].standard_normal(sig.shape)
        uniq, inv = np.unique(idx[lo:hi], return_inverse=True)
        out[c] = uniq, np.bincount(inv, weights=sig)
    return out


def patch_pixels(s: SensorParams, sel: NDArray[np.int64], uv: Vec, flux: Vec, centre: Vec, radius: int,
                  sigma: float, halo: bool
                  ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], Vec]:
    """The pixels above 0.25 DN of the PSFs of sources ``sel`` (``uv`` ``(k,s,2)``, ``flux``
    ``(k,s)``, flux-weighted ``centre`` ``(k,2)``) in windows of ``radius`` px about their
    centres: source (from ``sel``), row, column and DN, source by source in raster order."""
    size = 2 * radius + 1
    origin = np.round(centre).astype(np.int64) - radius  # (k,2): column, row
    o_s = np.broadcast_to(origin[:, None, :], uv.shape)
    # patch[k] = sum_s flux[k,s] gy[k,s]^T gx[k,s] (separable PSF), core and halo
    # stacked along s so that one batched matrix product does it.
    gx = pixel_gaussian(uv[..., 0], o_s[..., 0], size, sigma)  # (k,s,size)
    gy = pixel_gaussian(uv[..., 1], o_s[..., 1], size, sigma)
    wy = gy * (flux * (1.0 - s.halo_fraction) if halo else flux)[..., None]
    if halo:
        hx = pixel_gaussian(uv[..., 0], o_s[..., 0], size, s.halo_sigma)
        hy = pixel_gaussian(uv[..., 1], o_s[..., 1], size, s.halo_sigma)
        wy = np.concatenate([wy, hy * (flux * s.halo_fraction)[..., None]], axis=1)
        gx = np.concatenate([gx, hx], axis=1)
    patch = np.matmul(np.swapaxes(wy, 1, 2), gx)  # (k,size,size): rows, columns
    # Only pixels that receive at least a quarter DN are worth drawing.
    kk, rr, cc = np.nonzero(patch > 0.25)
    return sel[kk], origin[kk, 1] + rr, origin[kk, 0] + cc, patch[kk, rr, cc]
