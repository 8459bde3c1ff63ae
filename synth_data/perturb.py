"""What other cameras and recordings do to UV frames: backgrounds (a grey simulator, a sky
gradient, vignetting, daylight, an exposure ramp), read and salt noise, the sun, glare
beside bright LEDs, and the timing faults of recordings (lost, repeated and jittered
frames). Applied to any frames (this project's renderers or a user's), they make the test
inputs the decoder must hold on. Frames ``(h, w)`` uint8, DN; times in seconds; light adds.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray


def add_light(image: NDArray[np.uint8], light: NDArray[np.floating] | float) -> NDArray[np.uint8]:
    """A frame with ``light`` (DN, scalar or ``(h, w)``) added, saturating at 255."""
    return np.clip(image.astype(np.float32) + np.asarray(light, dtype=np.float32), 0, 255).astype(np.uint8)


def gradient(shape: tuple[int, int], top: float, bottom: float) -> NDArray[np.float32]:
    """A sky-to-ground gradient ``(h, w)``: ``top`` DN on the first row, ``bottom`` on the last."""
    h, w = shape
    return np.repeat(np.linspace(top, bottom, h, dtype=np.float32)[:, None], w, axis=1)


def vignetting(shape: tuple[int, int], centre: float, edge: float) -> NDArray[np.float32]:
    """A radial fall-off ``(h, w)``: ``centre`` DN at the image centre, ``edge`` at its corners
    (cos^4-like, as a wide lens darkens towards the border)."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r = np.hypot((xx - (w - 1) / 2) / (w / 2), (yy - (h - 1) / 2) / (h / 2)) / np.sqrt(2.0)
    return (edge + (centre - edge) * np.cos(np.clip(r, 0, 1) * np.pi / 2) ** 2).astype(np.float32)


def read_noise(image: NDArray[np.uint8], sigma: float, rng: np.random.Generator) -> NDArray[np.uint8]:
    """Gaussian read noise of ``sigma`` DN."""
    return add_light(image, rng.normal(0.0, sigma, image.shape).astype(np.float32))


def salt(image: NDArray[np.uint8], fraction: float, rng: np.random.Generator,
         value: int = 255) -> NDArray[np.uint8]:
    """Hot pixels: a random ``fraction`` of the pixels at ``value``."""
    out = image.copy()
    out[rng.random(image.shape) < fraction] = value
    return out


def sun(image: NDArray[np.uint8], centre: tuple[float, float], radius: float,
        corona: float = 2.0) -> NDArray[np.uint8]:
    """A saturated sun disc of ``radius`` px at ``centre`` (u, v) with a glow that falls off over
    ``corona`` radii."""
    h, w = image.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    d = np.hypot(xx - centre[0], yy - centre[1]) / radius
    glow = np.where(d <= 1, 255.0, 255.0 * np.exp(-(d - 1) * 3.0 / corona))
    return add_light(image, glow.astype(np.float32))


def glare(image: NDArray[np.uint8], rng: np.random.Generator, min_area: int = 16, fragments: int = 2,
          level: float = 160.0) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
    """Glare beside the frame's large bright blobs (near, saturated LEDs): per blob of
    ``min_area`` px or more, ``fragments`` small separate spots (1-4 px) 1-3 px outside its
    edge and a short streak, at ``level`` DN, as lens flare and filter reflections leave them.
    Returns the frame and the fragments' centres ``(k, 2)`` (u, v)."""
    out = image.copy()
    binary = (image >= 250).astype(np.uint8)
    n, _, stats, cents = cv2.connectedComponentsWithStats(binary, connectivity=8)
    centres = []
    for k in range(1, n):
        area = stats[k, cv2.CC_STAT_AREA]
        if area < min_area:
            continue
        radius = np.sqrt(area / np.pi)
        for _ in range(fragments):
            ang = rng.uniform(0, 2 * np.pi)
            size = int(rng.integers(1, 3))
            dist = radius + rng.uniform(1.5, 3.0) + size
            cu, cv_ = cents[k] + dist * np.array([np.cos(ang), np.sin(ang)])
            u0, v0 = int(round(cu)), int(round(cv_))
            lo_v, lo_u = max(v0 - size // 2, 0), max(u0 - size // 2, 0)
            out[lo_v:v0 + (size + 1) // 2, lo_u:u0 + (size + 1) // 2] = level
            centres.append((u0, v0))
        ang = rng.uniform(0, 2 * np.pi)  # a streak from 2 px off the edge outwards
        start = cents[k] + (radius + 2.0) * np.array([np.cos(ang), np.sin(ang)])
        end = start + 4.0 * np.array([np.cos(ang), np.sin(ang)])
        cv2.line(out, tuple(int(round(x)) for x in start), tuple(int(round(x)) for x in end),
                 int(level * 0.6), 1)
        centres.append(tuple((start + end) / 2))
    return out, np.asarray(centres, dtype=np.float64).reshape(-1, 2)


@dataclass(frozen=True)
class Timing:
    """How a recording mistimes its frames."""

    drop_rate: float = 0.0  # fraction of frames lost at random
    drop_every: int = 0  # every n-th frame lost (0: none)
    repeat_rate: float = 0.0  # fraction of frames written twice with the same stamp
    jitter: float = 0.0  # s, std of the stamps' noise (clipped to a third of a frame)


def mistime(count: int, fps: float, timing: Timing, rng: np.random.Generator) -> tuple[NDArray[np.int64],
                                                                                     NDArray[np.float64]]:
    """Which of ``count`` frames a recording keeps, in order (a repeated frame appears twice),
    and their stamps (s). The first frame is always kept."""
    keep = np.ones(count, dtype=bool)
    if timing.drop_rate > 0:
        keep &= rng.random(count) >= timing.drop_rate
    if timing.drop_every > 0:
        keep[timing.drop_every - 1::timing.drop_every] = False
    keep[0] = True
    index = np.nonzero(keep)[0]
    if timing.repeat_rate > 0:
        index = np.repeat(index, np.where(rng.random(len(index)) < timing.repeat_rate, 2, 1))
    third = 1 / (3 * fps)
    noise = np.clip(rng.normal(0.0, timing.jitter, count), -third, third) if timing.jitter else 0.0
    stamps = np.arange(count) / fps + noise
    return index, stamps[index]
