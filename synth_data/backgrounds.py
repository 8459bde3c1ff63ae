"""Procedural outdoor backgrounds for the predator detector's RGB frames.

Vectorised numpy/OpenCV drawing, a few milliseconds a frame: a sky (gradient,
clouds from upsampled noise), a tilted horizon, textured ground, and per family
the clutter a drone is seen against: tree lines and single trees (``field``,
``forest``), buildings with windows and poles (``town``), ridges with snow
(``mountains``, kept out of training), sea with glitter, a beach and a far coast
(``coast``, used neither in training nor in the domain-randomised data). Birds, power
lines and leaves are distractors: small dark things that are not drones.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

Image = NDArray[np.uint8]

TRAIN_BACKGROUNDS = ("field", "forest", "town")
HELD_OUT_BACKGROUNDS = ("mountains",)
UNSEEN_BACKGROUNDS = ("coast",)
BACKGROUNDS = TRAIN_BACKGROUNDS + HELD_OUT_BACKGROUNDS + UNSEEN_BACKGROUNDS

_SKIES = np.array(
    [  # (top, horizon) RGB: clear, hazy, overcast, dusk
        [[60, 110, 200], [170, 200, 235]],
        [[110, 150, 210], [210, 220, 230]],
        [[150, 155, 165], [200, 200, 205]],
        [[70, 80, 140], [240, 170, 110]],
    ],
    dtype=np.float32,
)
_GROUNDS = {
    "field": np.array([[80, 120, 40], [150, 140, 70], [95, 110, 50]], np.float32),
    "forest": np.array([[40, 70, 30], [60, 80, 40]], np.float32),
    "town": np.array([[100, 100, 100], [90, 110, 60], [130, 120, 110]], np.float32),
    "mountains": np.array([[110, 100, 90], [140, 135, 130]], np.float32),
    "coast": np.array([[40, 90, 120], [60, 110, 110], [30, 70, 100]], np.float32),  # the sea
}


def _noise(rng: np.random.Generator, h: int, w: int, cells: int) -> NDArray[np.float32]:
    """Smooth noise in [0, 1]: a ``cells``-wide random grid upsampled bicubically."""
    ch = max(2, int(cells * h / w))
    small = rng.random((ch, cells)).astype(np.float32)
    return np.clip(cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC), 0, 1)


def _texture(rng: np.random.Generator, h: int, w: int) -> NDArray[np.float32]:
    """Multi-octave noise around 0 (ground texture, clouds)."""
    out = np.zeros((h, w), np.float32)
    for k, cells in enumerate((4, 16, 64, 200)):
        out += (_noise(rng, h, w, cells) - 0.5) * 0.6**k
    return out


def _dark(rng: np.random.Generator, base: tuple[int, int, int], spread: int = 20) -> tuple[int, ...]:
    return tuple(int(np.clip(c + rng.integers(-spread, spread + 1), 0, 255)) for c in base)


def _trees(img: Image, rng: np.random.Generator, horizon, count: int, scale: tuple[float, float]) -> None:
    w = img.shape[1]
    for _ in range(count):
        x = int(rng.uniform(0, w))
        base_y = int(horizon(x)) + int(rng.uniform(-2, 10))
        hgt = rng.uniform(*scale)
        crown = (max(2, int(hgt * rng.uniform(0.25, 0.45))), max(2, int(hgt * rng.uniform(0.35, 0.6))))
        trunk_w = max(1, int(hgt * 0.05))
        cv2.rectangle(
            img, (x - trunk_w, base_y - int(hgt * 0.4)), (x + trunk_w, base_y), _dark(rng, (60, 45, 30)), -1
        )
        cv2.ellipse(
            img,
            (x, base_y - int(hgt * 0.4) - crown[1] // 2),
            crown,
            0,
            0,
            360,
            _dark(rng, (35, 75, 30), 25),
            -1,
            cv2.LINE_AA,
        )


def _buildings(img: Image, rng: np.random.Generator, horizon, count: int) -> None:
    h, w = img.shape[:2]
    for _ in range(count):
        bw, bh = int(rng.uniform(30, 200)), int(rng.uniform(20, 0.5 * h))
        x = int(rng.uniform(-bw / 2, w))
        base_y = int(horizon(x + bw / 2)) + int(rng.uniform(0, 30))
        wall = _dark(rng, (int(rng.integers(90, 220)),) * 3, 30)
        cv2.rectangle(img, (x, base_y - bh), (x + bw, base_y), wall, -1)
        if rng.random() < 0.5:  # pitched roof
            pts = np.array([[x, base_y - bh], [x + bw, base_y - bh], [x + bw // 2, base_y - bh - bw // 4]])
            cv2.fillPoly(img, [pts.astype(np.int32)], _dark(rng, (120, 50, 40)), cv2.LINE_AA)
        step = int(rng.uniform(8, 20))
        win = _dark(rng, (40, 50, 70)) if rng.random() < 0.7 else _dark(rng, (220, 210, 150))
        for wy in range(base_y - bh + step // 2, base_y - step, step):
            for wx in range(x + step // 2, x + bw - step // 2, step):
                cv2.rectangle(img, (wx, wy), (wx + step // 3, wy + step // 2), win, -1)
    for _ in range(int(rng.integers(0, 4))):  # poles and street lamps
        x = int(rng.uniform(0, w))
        top = int(horizon(x) - rng.uniform(20, 150))
        cv2.line(img, (x, top), (x, int(horizon(x)) + 20), _dark(rng, (50, 50, 50)), int(rng.integers(1, 4)))


def _ridges(img: Image, rng: np.random.Generator, horizon) -> None:
    h, w = img.shape[:2]
    for layer in range(int(rng.integers(1, 4))):
        xs = np.linspace(-10, w + 10, 40)
        heights = np.cumsum(rng.normal(0, 12, len(xs))) + rng.uniform(30, 0.4 * h) / (layer + 1)
        ys = np.array([horizon(x) for x in xs]) - np.abs(heights)
        poly = np.vstack([np.column_stack([xs, ys]), [[w + 10, h], [-10, h]]]).astype(np.int32)
        shade = 150 - 35 * layer + int(rng.integers(-15, 16))
        cv2.fillPoly(img, [poly], (shade - 10, shade, shade + 25), cv2.LINE_AA)
        if rng.random() < 0.6:  # snow on the peaks
            snow = np.column_stack([xs, ys + np.abs(rng.normal(0, 8, len(xs)))])
            top = np.vstack([np.column_stack([xs, ys]), snow[::-1]]).astype(np.int32)
            cv2.fillPoly(img, [top], (235, 240, 245), cv2.LINE_AA)


def _coast(img: Image, rng: np.random.Generator, horizon) -> None:
    """Waves and sun glitter on the sea below the horizon, a far coast on it, a beach in front."""
    h, w = img.shape[:2]
    for _ in range(int(rng.integers(40, 120))):  # wave crests: short light strokes
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        if y < horizon(x) + 2:
            continue
        depth = (y - horizon(x)) / max(h - horizon(x), 1)
        length = 3 + 25 * depth * rng.uniform(0.5, 1.5)
        shade = int(rng.integers(150, 230))
        end = (int(x + length), int(y + rng.normal(0, 1)))
        cv2.line(img, (int(x - length), int(y)), end, (shade,) * 3, 1, cv2.LINE_AA)
    for _ in range(int(rng.integers(0, 60))):  # glitter: single bright pixels near the horizon
        x = rng.uniform(0, w)
        y = horizon(x) + abs(rng.normal(0, 0.08 * h))
        if 0 <= y < h:
            img[int(y), int(x)] = (255, 250, 235)
    if rng.random() < 0.7:  # the far coast: a low flat band on the horizon
        xs = np.linspace(-10, w + 10, 30)
        ys = np.array([horizon(x) for x in xs]) - np.abs(np.cumsum(rng.normal(0, 2, len(xs)))) - 2
        base = np.column_stack([xs, [horizon(x) + 1 for x in xs]])
        poly = np.vstack([np.column_stack([xs, ys]), base[::-1]])
        cv2.fillPoly(img, [poly.astype(np.int32)], _dark(rng, (90, 105, 100)), cv2.LINE_AA)
    if rng.random() < 0.5:  # a beach across the bottom
        top = h - rng.uniform(0.05, 0.3) * h
        pts = np.array([[0, top + rng.normal(0, 10)], [w, top + rng.normal(0, 10)], [w, h], [0, h]])
        cv2.fillPoly(img, [pts.astype(np.int32)], _dark(rng, (200, 185, 150)), cv2.LINE_AA)


def _distractors(img: Image, rng: np.random.Generator, sky_bottom: float) -> None:
    h, w = img.shape[:2]
    for _ in range(int(rng.poisson(1.5))):  # birds: a small dark V or blob
        x, y = int(rng.uniform(0, w)), int(rng.uniform(0, max(10, sky_bottom)))
        s = rng.uniform(2, 9)
        colour = _dark(rng, (30, 30, 30))
        if rng.random() < 0.6:
            pts = np.array([[x - s, y - s * 0.4], [x, y], [x + s, y - s * 0.4]], np.int32)
            cv2.polylines(img, [pts], False, colour, max(1, int(s / 4)), cv2.LINE_AA)
        else:
            cv2.ellipse(
                img,
                (x, y),
                (max(1, int(s)), max(1, int(s / 2.5))),
                rng.uniform(0, 180),
                0,
                360,
                colour,
                -1,
                cv2.LINE_AA,
            )
    for _ in range(int(rng.poisson(0.5))):  # power lines across the sky
        y0, y1 = rng.uniform(0, sky_bottom, 2)
        cv2.line(img, (0, int(y0)), (w, int(y1)), _dark(rng, (40, 40, 40)), 1, cv2.LINE_AA)
    for _ in range(int(rng.poisson(0.3))):  # a leaf or insect close to the lens: a large blurred blob
        x, y = int(rng.uniform(0, w)), int(rng.uniform(0, h))
        r = int(rng.uniform(5, 25))
        alpha = np.zeros((h, w), np.float32)
        cv2.circle(alpha, (x, y), r, 1.0, -1, cv2.LINE_AA)
        alpha = cv2.GaussianBlur(alpha, (0, 0), r / 3)[..., None]  # out of focus
        img[:] = (img * (1 - alpha) + np.array(_dark(rng, (40, 60, 30)), np.float32) * alpha).astype(np.uint8)


def background(rng: np.random.Generator, width: int, height: int, family: str) -> Image:
    """One ``height`` x ``width`` RGB background of ``family``."""
    if family not in BACKGROUNDS:
        raise ValueError(f"unknown background family '{family}' (one of {', '.join(BACKGROUNDS)})")
    h, w = height, width
    top, bottom = _SKIES[rng.integers(len(_SKIES))] * rng.uniform(0.8, 1.1)
    y_h = rng.uniform(0.15, 0.85) * h
    slope = np.tan(np.deg2rad(rng.normal(0, 6)))

    def horizon(x: float) -> float:
        return y_h + slope * (x - w / 2)

    # Smooth fields (sky gradient, clouds, ground shading and haze) at a quarter of the
    # resolution, upsampled; the horizon edge and the finest ground texture at full size.
    q = 4
    hq, wq = -(-h // q), -(-w // q)
    ys, xs = np.mgrid[0:hq, 0:wq].astype(np.float32) * q
    hor = (y_h + slope * (xs - w / 2)).astype(np.float32)
    frac = np.clip(ys / np.maximum(hor, 1), 0, 1)[..., None]
    sky = top + (bottom - top) * frac
    clouds = np.clip(_texture(rng, hq, wq) * rng.uniform(1, 3) + rng.uniform(-0.6, 0.2), 0, 1)[..., None]
    sky = sky + (np.float32(235) - sky) * clouds * rng.uniform(0.3, 1.0)
    ground_rgb = _GROUNDS[family][rng.integers(len(_GROUNDS[family]))] * rng.uniform(0.7, 1.2)
    depth = np.clip((ys - hor) / max(h - y_h, 1), 0, 1)[..., None]  # 0 at the horizon, 1 at the bottom
    tex = _texture(rng, hq, wq)[..., None] * (30 + 50 * depth)
    haze = (1 - depth) ** 4 * 0.5
    ground = (ground_rgb * (0.8 + 0.3 * depth) + tex) * (1 - haze) + bottom * haze
    sky_full = cv2.resize(np.clip(sky, 0, 255).astype(np.uint8), (wq * q, hq * q))[:h, :w]
    fine = (rng.random((h // 2 + 1, w // 2 + 1), dtype=np.float32) - 0.5) * rng.uniform(10, 40)
    ground_full = cv2.resize(ground.astype(np.float32), (wq * q, hq * q))[:h, :w]
    ground_full += cv2.resize(fine, (w, h), interpolation=cv2.INTER_NEAREST)[..., None]
    img = sky_full
    below = np.zeros((h, w), np.uint8)
    poly = np.array([[0, horizon(0)], [w, horizon(w)], [w, h], [0, h]]) * 16
    cv2.fillPoly(below, [poly.round().astype(np.int32)], 1, cv2.LINE_AA, shift=4)
    np.copyto(img, np.clip(ground_full, 0, 255).astype(np.uint8), where=below[..., None] > 0)
    if family == "field":
        _trees(img, rng, horizon, int(rng.integers(0, 12)), (15, 70))
    elif family == "forest":
        _trees(img, rng, horizon, int(rng.integers(30, 90)), (20, 140))
        for _ in range(int(rng.integers(0, 4))):  # trunks close by
            x = int(rng.uniform(0, w))
            cv2.rectangle(img, (x, 0), (x + int(rng.uniform(8, 40)), h), _dark(rng, (50, 40, 30)), -1)
    elif family == "town":
        _buildings(img, rng, horizon, int(rng.integers(2, 12)))
        _trees(img, rng, horizon, int(rng.integers(0, 6)), (20, 80))
    elif family == "coast":
        _coast(img, rng, horizon)
    else:
        _ridges(img, rng, horizon)
    _distractors(img, rng, min(h, max(0.0, y_h)))
    return img
