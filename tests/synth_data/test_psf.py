"""The PSF's windows against the PSF drawn in a window far wider than any of them."""

from __future__ import annotations

import numpy as np
import pytest

from synth_data import psf
from synth_data.analytic import SensorParams


@pytest.mark.parametrize("halo", [True, False])
def test_no_pixel_beyond_a_sources_window_gets_more_than_a_fifth_of_a_dn(halo):
    """Sources from 1 DN to saturating thousands, still or streaking, at any sub-pixel
    position: every pixel more than the window (``footprint_window``) from the rounded centre
    receives at most 0.2 DN, and the windows are mostly small."""
    rng = np.random.default_rng(0)
    sensor = SensorParams()
    k, s = 400, sensor.subsamples
    total = 10.0 ** rng.uniform(0.0, 4.0, k)
    centre = rng.uniform(100.0, 110.0, (k, 2))
    motion = rng.uniform(-3.0, 3.0, (k, 1, 2)) * (rng.random((k, 1, 1)) < 0.3)  # px over the exposure
    uv = centre[:, None, :] + motion * np.linspace(-0.5, 0.5, s)[None, :, None]
    flux = np.repeat(total[:, None] / s, s, axis=1)
    centre = (flux[..., None] * uv).sum(axis=1) / flux.sum(axis=1)[:, None]
    streak = np.abs(uv - centre[:, None, :]).max(axis=(1, 2))
    steps = np.array(psf.RADIUS_STEPS + (1 << 30,), np.int64)
    window = psf.footprint_window(total, streak, sensor.psf_sigma, sensor.halo_sigma if halo else None,
                                  sensor.halo_fraction if halo else 0.0, steps)
    wide = 24
    size = 2 * wide + 1
    origin = np.round(centre).astype(np.int64) - wide
    o_s = np.broadcast_to(origin[:, None, :], uv.shape)
    gx = psf.pixel_gaussian(uv[..., 0], o_s[..., 0], size, sensor.psf_sigma)
    gy = psf.pixel_gaussian(uv[..., 1], o_s[..., 1], size, sensor.psf_sigma)
    patch = np.einsum("ks,ksr,ksc->krc", flux * ((1.0 - sensor.halo_fraction) if halo else 1.0), gy, gx)
    if halo:
        hx = psf.pixel_gaussian(uv[..., 0], o_s[..., 0], size, sensor.halo_sigma)
        hy = psf.pixel_gaussian(uv[..., 1], o_s[..., 1], size, sensor.halo_sigma)
        patch += np.einsum("ks,ksr,ksc->krc", flux * sensor.halo_fraction, hy, hx)
    off = np.abs(np.arange(size) - wide)
    reach = np.maximum(off[:, None], off[None, :])  # px from the rounded centre, either axis
    beyond = reach[None, :, :] > np.minimum(window, wide)[:, None, None]
    assert patch[beyond].max() <= 0.2
    assert (window <= 4).mean() > 0.5 and window.max() < 1 << 30
