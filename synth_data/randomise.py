"""Domain-randomised training data for the predator detector (Tobin et al. 2017).

A detector trained on one renderer's drones learns those drones; randomising everything that
is not "a multirotor" (its colours and materials, the light, the camera, the background and
what else is in the sky) leaves the shape as what the network can rely on. Two parts:

- ``SpriteBank``: drones rendered once by pyrender (headless EGL) in a window around their
  bounding sphere, supersampled, as premultiplied RGB and coverage with their box. Every part
  takes a random material (any hue, white and pale ones included, metallic or matte, with a
  random mottle or stripes); spinning rotors are translucent discs (a second pass composited
  by depth); the sun's direction, strength and colour and the ambient (overcast) light vary
  (no cast shadows: pyrender 0.1.45's shadow pass does not run under numpy 2).
- ``compose``: a frame or crop of any size at training time, a few milliseconds each: a
  randomised background (the procedural families of ``synth_data.backgrounds``, multi-octave
  colour textures, plain colours with coloured blobs, colour mosaics, sky gradients), 0-3
  drones pasted at box sizes from 6 px to 200 px (cut by the border, partly occluded, dimmed
  or hazed, never quite the light of their background), distractors (birds, insects, leaves,
  balloons, coloured blobs, power lines, specks of glare) and a camera (exposure, white
  balance, gamma, optics and motion blur, noise, JPEG).

The drones of the bank are the training families' (``drones.TRAIN_FAMILIES``); the families
kept out of training (``drones.HELD_OUT_FAMILIES``, ``UNSEEN``) and their backgrounds never
appear here. Boxes follow COCO's continuous pixel coordinates, as ``synth_data.predator``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from synth_data.backgrounds import TRAIN_BACKGROUNDS, _texture, background
from synth_data.drones import TRAIN_FAMILIES, DroneModel, part_mesh, random_drone
from synth_data.predator import _GL_FROM_CV, CV_FROM_FLU, flu_rotation, motion_blur
from synth_data.pyrender_renderer import _import_pyrender, _offscreen

Image = NDArray[np.uint8]
Floats = NDArray[np.float32]

BANK_FORMAT = "uvdar-escape-sprites/1"
_SIZES = (64, 128, 256, 512)  # px, supersampled render windows (one EGL context each)


@dataclass(frozen=True)
class Sprite:
    """One rendered drone: premultiplied colour ``(h,w,3)`` (0-255) and coverage ``(h,w)`` (0-1),
    its box in the window (x1, y1, x2, y2, continuous px) and its bounding-sphere radius in px."""

    colour: Floats
    coverage: Floats
    box: tuple[float, float, float, float]
    radius_px: float


def _random_rgb(rng: np.random.Generator) -> NDArray[np.float64]:
    """Any colour: a quarter pale or white, a quarter near-black or grey, the rest any hue."""
    u = rng.random()
    if u < 0.25:
        return np.clip(rng.uniform(0.75, 1.0) + rng.normal(0, 0.04, 3), 0, 1)
    if u < 0.5:
        return np.clip(rng.uniform(0.02, 0.5) + rng.normal(0, 0.03, 3), 0, 1)
    hsv = np.uint8([[[rng.integers(0, 180), rng.integers(60, 256), rng.integers(60, 256)]]])
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0] / 255.0


def _rotor(part) -> bool:
    return part.kind == "cylinder" and part.size[1] < 0.01  # rotor discs are 6 mm thin


class SpriteRenderer:
    """Renders randomised drone sprites (see the module docstring)."""

    def __init__(self) -> None:
        self._pr, _ = _import_pyrender()

    def _meshes(self, drone: DroneModel, rng: np.random.Generator) -> tuple[list, list]:
        """pyrender meshes of the opaque parts and of the rotor discs, one random material per
        original part colour (the drone's body, arms, rotors, motors keep being one part each)."""
        pr = self._pr
        looks: dict[tuple, tuple] = {}
        opaque, discs = [], []
        spinning = rng.random() < 0.7
        for part in drone.parts:
            key = tuple(np.round(part.colour, 4))
            if key not in looks:
                rgb = _random_rgb(rng)
                metal = rng.uniform(0.0, 0.9) if rng.random() < 0.4 else 0.0
                rough = rng.uniform(0.25, 1.0)
                pattern = rng.choice(["plain", "mottle", "stripes"], p=[0.5, 0.35, 0.15])
                looks[key] = (rgb, metal, rough, pattern)
            rgb, metal, rough, pattern = looks[key]
            m = part_mesh(part, placed=False)
            if pattern != "plain":  # face colours: a texture of the part
                centres = m.triangles_center
                if pattern == "mottle":
                    shade = 1.0 + rng.normal(0, 0.18, len(centres))
                else:
                    axis = rng.normal(size=3)
                    period = rng.uniform(0.01, 0.06)
                    shade = np.where(((centres @ axis / np.linalg.norm(axis)) // period) % 2 == 0, 1.0,
                                     rng.uniform(0.3, 0.7))
                colours = np.clip(rgb[None] * shade[:, None], 0, 1)
            else:
                colours = np.broadcast_to(rgb, (len(m.faces), 3))
            m.apply_transform(part.transform)
            # Flat-shaded faces with their own colours under the part's material (pyrender's
            # from_trimesh drops face colours once a material is given).
            material = pr.MetallicRoughnessMaterial(baseColorFactor=[1.0, 1.0, 1.0, 1.0],
                                                    metallicFactor=metal, roughnessFactor=rough)
            rgba = np.column_stack([colours, np.ones(len(m.faces))]).astype(np.float32)
            mesh = pr.Mesh([pr.Primitive(positions=m.vertices[m.faces].reshape(-1, 3),
                                         normals=np.repeat(m.face_normals, 3, axis=0),
                                         color_0=np.repeat(rgba, 3, axis=0), material=material)])
            (discs if spinning and _rotor(part) else opaque).append(mesh)
        return opaque, discs

    def render(self, rng: np.random.Generator, families: tuple[str, ...] = TRAIN_FAMILIES) -> Sprite | None:
        """One sprite of a random drone of ``families``; None where the drone is out of view."""
        pr = self._pr
        drone = random_drone(rng, families=families)
        # Size on screen: mostly small to medium (what the detector must find far away), some
        # large so that close drones are not upsampled blur.
        r_px = float(np.exp(rng.uniform(np.log(10.0), np.log(48.0)))) if rng.random() < 0.8 else \
            float(rng.uniform(48.0, 110.0))
        dist = rng.uniform(3.0, 30.0)
        f = r_px * dist / drone.radius
        half = int(np.ceil(1.15 * r_px + 3))
        s = 4 if half <= 16 else 2
        size = next((w for w in _SIZES if w >= 2 * half * s), _SIZES[-1])
        half = size // (2 * s)
        camera = pr.IntrinsicsCamera(fx=f * s, fy=f * s, cx=size / 2, cy=size / 2, znear=0.05, zfar=500.0)
        R = CV_FROM_FLU @ flu_rotation(rng.uniform(-np.pi, np.pi), rng.normal(0, 0.4), rng.normal(0, 0.3))
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = R, (0.0, 0.0, dist)
        overcast = rng.random() < 0.3
        ambient = rng.uniform(0.35, 0.8) if overcast else rng.uniform(0.05, 0.45)
        sun = np.eye(4)
        sun[:3, :3] = flu_rotation(rng.uniform(-np.pi, np.pi), rng.uniform(-1.4, 0.6), 0.0)
        temperature = np.array([1.0, rng.uniform(0.85, 1.0), rng.uniform(0.65, 1.0)])
        sun_strength = rng.uniform(0.5, 2.5) if overcast else rng.uniform(2.0, 9.0)
        flags = pr.RenderFlags.RGBA
        opaque, discs = self._meshes(drone, rng)

        def draw(meshes: list):
            scene = pr.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=np.full(3, ambient) * temperature)
            for m in meshes:
                scene.add(m, pose=_GL_FROM_CV @ pose)
            scene.add(pr.DirectionalLight(color=temperature, intensity=sun_strength), pose=sun)
            scene.add(camera, pose=np.eye(4))
            rgba, depth = _offscreen(pr, size, size).render(scene, flags=flags)
            return rgba[..., :3].astype(np.float32), depth

        rgb, depth = draw(opaque)
        covered = (depth > 0).astype(np.float32)
        colour = rgb * covered[..., None]
        silhouette = depth > 0
        if discs:
            d_rgb, d_depth = draw(discs)
            alpha = rng.uniform(0.12, 0.55)  # a spinning rotor: a faint disc
            front = (d_depth > 0) & ((depth == 0) | (d_depth < depth))
            a = alpha * front.astype(np.float32)
            colour = a[..., None] * d_rgb + (1 - a[..., None]) * colour
            covered = a + (1 - a) * covered
            silhouette |= d_depth > 0
        rows, cols = np.nonzero(silhouette.any(axis=1))[0], np.nonzero(silhouette.any(axis=0))[0]
        if len(rows) == 0:
            return None
        out = size // s
        cov = cv2.resize(covered, (out, out), interpolation=cv2.INTER_AREA)
        col = cv2.resize(colour, (out, out), interpolation=cv2.INTER_AREA)
        box = (cols[0] / s, rows[0] / s, (cols[-1] + 1) / s, (rows[-1] + 1) / s)
        return Sprite(colour=col, coverage=cov, box=box, radius_px=r_px)


class SpriteBank:
    """Sprites in memory (one ``.npz`` file: uint8 colour and coverage, boxes, radii)."""

    def __init__(self, sprites: list[Sprite]) -> None:
        if not sprites:
            raise ValueError("a sprite bank needs at least one sprite")
        self.sprites = sprites

    def __len__(self) -> int:
        return len(self.sprites)

    @staticmethod
    def render(count: int, seed: int, progress: bool = True) -> SpriteBank:
        """``count`` sprites; sprite ``i`` depends on ``(seed, i)`` only."""
        renderer = SpriteRenderer()
        sprites = []
        for i in tqdm(range(count), desc="sprites", unit="sprite", disable=not progress, mininterval=0.5):
            rng = np.random.default_rng([seed, i])
            while (sprite := renderer.render(rng)) is None:
                pass
            sprites.append(sprite)
        return SpriteBank(sprites)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {"format": np.array(BANK_FORMAT), "boxes": np.array([s.box for s in self.sprites]),
                  "radius_px": np.array([s.radius_px for s in self.sprites])}
        for k, s in enumerate(self.sprites):
            arrays[f"c{k}"] = np.clip(np.round(s.colour), 0, 255).astype(np.uint8)
            arrays[f"a{k}"] = np.clip(np.round(s.coverage * 255), 0, 255).astype(np.uint8)
        tmp = path.with_name(path.name + ".partial.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)
        return path

    @staticmethod
    def load(path: str | Path) -> SpriteBank:
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"{path}: no such sprite bank")
        try:
            data = np.load(path)
            fmt = str(data["format"])
        except (OSError, ValueError, KeyError) as exc:
            raise ValueError(f"{path}: not a sprite bank ({exc})") from None
        if fmt != BANK_FORMAT:
            raise ValueError(f"{path}: not a sprite bank (format {BANK_FORMAT} expected)")
        boxes, radii = data["boxes"], data["radius_px"]
        return SpriteBank([Sprite(colour=data[f"c{k}"].astype(np.float32),
                                  coverage=data[f"a{k}"].astype(np.float32) / 255.0,
                                  box=tuple(float(v) for v in boxes[k]), radius_px=float(radii[k]))
                           for k in range(len(boxes))])

    @staticmethod
    def load_all(paths: list[str | Path]) -> SpriteBank:
        """One bank of the sprites of all the banks at ``paths``."""
        if not paths:
            raise ValueError("no sprite bank given")
        return SpriteBank([s for p in paths for s in SpriteBank.load(p).sprites])


# --- compositing ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ComposeOptions:
    """What composited frames are drawn from."""

    p_empty: float = 0.2  # frames without a drone (the distractors alone: hard negatives)
    max_drones: int = 3
    box_px: tuple[float, float] = (6.0, 200.0)  # longest box side, log-uniform
    p_truncate: float = 0.15  # a drone placed across the frame's border
    p_occlude: float = 0.15  # something in front of part of a drone
    distractors: float = 5.0  # mean count per 256 x 256 px
    min_contrast: float = 25.0  # DN, mean change a pasted drone makes under its coverage
    backgrounds: tuple[str, ...] | None = None  # background kinds (BACKGROUND_KINDS), None: all

    def __post_init__(self) -> None:
        if not 0 <= self.p_empty <= 1:
            raise ValueError(f"p_empty must lie in [0, 1], got {self.p_empty}")
        lo, hi = self.box_px
        if not 1 <= lo <= hi:
            raise ValueError(f"box_px must satisfy 1 <= min <= max, got {self.box_px}")
        if self.max_drones < 1:
            raise ValueError("max_drones must be at least 1")
        kinds = self.backgrounds
        if kinds is not None and (not kinds or set(kinds) - set(BACKGROUND_KINDS)):
            raise ValueError(f"backgrounds must be kinds of {', '.join(BACKGROUND_KINDS)}, got {kinds}")


def _colour(rng: np.random.Generator) -> NDArray[np.float64]:
    return _random_rgb(rng) * 255.0


def _field(rng: np.random.Generator, h: int, w: int) -> Floats:
    """Smooth noise in [0, 1] at a random scale."""
    t = _texture(rng, h, w) if rng.random() < 0.5 else cv2.GaussianBlur(
        rng.random((h, w), dtype=np.float32), (0, 0), rng.uniform(2, 25))
    lo, hi = float(t.min()), float(t.max())
    return (t - lo) / max(hi - lo, 1e-6)


BACKGROUND_KINDS = {"procedural": 0.26, "texture": 0.18, "plain": 0.18, "mosaic": 0.13, "sky": 0.13,
                    "strokes": 0.12}  # and their shares


def _random_background(rng: np.random.Generator, h: int, w: int,
                       kinds: tuple[str, ...] | None = None) -> Floats:
    """One of the randomised families (float RGB, 0-255); ``kinds``: drawn among these alone,
    evenly."""
    if kinds is None:
        kind = rng.choice(list(BACKGROUND_KINDS), p=list(BACKGROUND_KINDS.values()))
    else:
        kind = kinds[int(rng.integers(len(kinds)))]
    if kind == "procedural":
        return background(rng, w, h, str(rng.choice(TRAIN_BACKGROUNDS))).astype(np.float32)
    if kind == "texture":  # two or three colours blended by smooth noise fields
        img = np.broadcast_to(_colour(rng).astype(np.float32), (h, w, 3)).copy()
        for _ in range(int(rng.integers(1, 3))):
            m = _field(rng, h, w)[..., None]
            img = img * (1 - m) + _colour(rng).astype(np.float32) * m
        return img
    if kind == "plain":  # a flat colour with a gentle gradient; blobs come as distractors
        top = _colour(rng)
        bottom = top * rng.uniform(0.6, 1.3)
        frac = np.linspace(0, 1, h, dtype=np.float32)[:, None, None] * rng.uniform(0, 0.5)
        return np.broadcast_to(top * (1 - frac) + bottom * frac, (h, w, 3)).astype(np.float32).copy()
    if kind == "mosaic":  # rectangles and polygons of random colours, like facades or fields
        img = np.empty((h, w, 3), np.float32)
        img[:] = _colour(rng)
        for _ in range(int(rng.integers(5, 40))):
            x, y = rng.uniform(-0.2, 1.0) * w, rng.uniform(-0.2, 1.0) * h
            pts = np.array([[x, y]]) + rng.uniform(0, 0.5, (int(rng.integers(3, 7)), 2)) * (w, h)
            cv2.fillPoly(img, [pts.astype(np.int32)], tuple(float(c) for c in _colour(rng)), cv2.LINE_AA)
        return cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 3.0))
    if kind == "strokes":  # short strokes strewn over a texture: wave crests, grass, rain, bark
        img = _random_background(rng, h, w) if rng.random() < 0.5 else \
            np.broadcast_to(_colour(rng).astype(np.float32), (h, w, 3)).copy()
        angle = rng.uniform(0, np.pi)
        for _ in range(int(rng.uniform(0.5, 4) * h * w / 4096)):
            _stroke(img, rng, angle + rng.normal(0, rng.uniform(0.02, 0.4)))
        return cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.5))
    top, horizon = _colour(rng) * 0.5 + np.array([60, 100, 200]) * 0.5, _colour(rng) * 0.3 + 180 * 0.7
    frac = np.linspace(0, 1, h, dtype=np.float32)[:, None, None] * rng.uniform(0.5, 1.5)
    img = np.broadcast_to(top + (horizon - top) * np.clip(frac, 0, 1), (h, w, 3)).astype(np.float32).copy()
    clouds = np.clip(_texture(rng, h, w) * rng.uniform(1, 3) + rng.uniform(-0.5, 0.3), 0, 1)[..., None]
    return img + (np.float32(rng.uniform(180, 250)) - img) * clouds


def _stroke(img: Floats, rng: np.random.Generator, angle: float, colour: tuple | None = None) -> None:
    """One short stroke (2-60 px, 1-4 px thick) at ``angle``, pale, dark or any colour."""
    h, w = img.shape[:2]
    x, y = float(rng.uniform(0, w)), float(rng.uniform(0, h))
    if colour is None:
        pale = float(rng.uniform(170, 255))
        colour = tuple(float(c) for c in (
            np.clip(pale * rng.uniform(0.9, 1.05, 3), 0, 255) if rng.random() < 0.5 else _colour(rng)))
    d = np.array([np.cos(angle), np.sin(angle)]) * np.exp(rng.uniform(np.log(1), np.log(30)))
    cv2.line(img, (int(x - d[0]), int(y - d[1])), (int(x + d[0]), int(y + d[1])), colour,
             int(rng.integers(1, 5)), cv2.LINE_AA)


def _distractor(img: Floats, rng: np.random.Generator) -> None:
    """Draw one thing that is not a drone into ``img`` (in place)."""
    h, w = img.shape[:2]
    x, y = float(rng.uniform(0, w)), float(rng.uniform(0, h))
    colour = tuple(float(c) for c in _colour(rng))
    dark = tuple(float(c) for c in rng.uniform(10, 70, 3))
    kind = rng.choice(["bird", "insect", "leaf", "balloon", "blob", "line", "glare", "cross", "dashes"],
                      p=[0.15, 0.09, 0.11, 0.07, 0.25, 0.09, 0.07, 0.07, 0.1])
    if kind == "bird":  # a V, or a body with wings
        s = rng.uniform(2, 16)
        lift = rng.uniform(0.1, 0.6, 2) * s
        pts = np.array([[x - s, y - lift[0]], [x, y], [x + s, y - lift[1]]])
        cv2.polylines(img, [pts.astype(np.int32)], False, dark, max(1, int(s / 5)), cv2.LINE_AA)
        if rng.random() < 0.5:
            cv2.ellipse(img, (int(x), int(y)), (max(1, int(s / 3)), max(1, int(s / 7))), 0, 0, 360, dark, -1)
    elif kind == "insect":
        r = rng.uniform(1, 4)
        cv2.ellipse(img, (int(x), int(y)), (max(1, int(r)), max(1, int(r / 2))), rng.uniform(0, 180), 0, 360,
                    dark, -1, cv2.LINE_AA)
    elif kind == "leaf":
        a, b = rng.uniform(3, 30), rng.uniform(1.5, 12)
        leaf = tuple(float(c) for c in np.array([50, 90, 30]) * rng.uniform(0.4, 1.6, 3))
        cv2.ellipse(img, (int(x), int(y)), (int(a), int(b)), rng.uniform(0, 180), 0, 360, leaf, -1,
                    cv2.LINE_AA)
    elif kind == "balloon":
        r = rng.uniform(3, 25)
        cv2.circle(img, (int(x), int(y)), int(r), colour, -1, cv2.LINE_AA)
        string_end = (int(x + rng.normal(0, r)), int(y + r * rng.uniform(2, 5)))
        cv2.line(img, (int(x), int(y + r)), string_end, dark, 1)
    elif kind == "blob":  # any colour, sharp or soft, round or elongated
        a, b = rng.uniform(2, 45), rng.uniform(2, 45)
        if rng.random() < 0.5:
            cv2.ellipse(img, (int(x), int(y)), (int(a), int(b)), rng.uniform(0, 180), 0, 360, colour, -1,
                        cv2.LINE_AA)
        else:
            r0, r1 = max(int(y - 3 * b), 0), min(int(y + 3 * b) + 1, h)
            c0, c1 = max(int(x - 3 * a), 0), min(int(x + 3 * a) + 1, w)
            if r1 > r0 and c1 > c0:
                yy, xx = np.mgrid[r0:r1, c0:c1].astype(np.float32)
                m = np.exp(-0.5 * (((xx - x) / a) ** 2 + ((yy - y) / b) ** 2))[..., None]
                img[r0:r1, c0:c1] = img[r0:r1, c0:c1] * (1 - m) + np.array(colour, np.float32) * m
    elif kind == "line":  # power lines, cables, branches
        x1, y1 = rng.uniform(0, w), rng.uniform(0, h)
        cv2.line(img, (int(x), int(y)), (int(x1), int(y1)), dark, int(rng.integers(1, 4)), cv2.LINE_AA)
    elif kind == "glare":
        r = rng.uniform(1, 6)
        cv2.circle(img, (int(x), int(y)), int(np.ceil(r)), (255.0, 255.0, 250.0), -1, cv2.LINE_AA)
    elif kind == "dashes":  # one to five near-parallel short strokes (glints, wakes, contrails)
        angle = rng.uniform(0, np.pi)
        pale = rng.random() < 0.5
        for _ in range(int(rng.integers(1, 6))):
            _stroke(img, rng, angle + rng.normal(0, 0.1), (255.0, 255.0, 250.0) if pale else None)
    else:  # a cross or star of thin strokes (antennas, masts, kites)
        s = rng.uniform(4, 25)
        for a in rng.uniform(0, np.pi, int(rng.integers(2, 4))):
            d = np.array([np.cos(a), np.sin(a)]) * s
            cv2.line(img, (int(x - d[0]), int(y - d[1])), (int(x + d[0]), int(y + d[1])), dark,
                     int(rng.integers(1, 3)), cv2.LINE_AA)


def _paste(img: Floats, sprite: Sprite, rng: np.random.Generator, options: ComposeOptions,
           taken: list[NDArray[np.float64]]) -> NDArray[np.float64] | None:
    """Paste ``sprite`` at a random size and place; its box in ``img``, or None where it did not
    fit (out of the frame, or over another drone)."""
    h, w = img.shape[:2]
    bx = np.array(sprite.box)
    side = max(bx[2] - bx[0], bx[3] - bx[1])
    lo, hi = options.box_px
    scale = float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) / side
    sh, sw = sprite.coverage.shape
    out_w, out_h = max(1, int(round(sw * scale))), max(1, int(round(sh * scale)))
    scale_x, scale_y = out_w / sw, out_h / sh
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    cov = cv2.resize(sprite.coverage, (out_w, out_h), interpolation=interp)
    col = cv2.resize(sprite.colour, (out_w, out_h), interpolation=interp)
    box = bx * (scale_x, scale_y, scale_x, scale_y)
    if rng.random() < 0.5:  # mirror
        cov, col = cov[:, ::-1], col[:, ::-1]
        box = np.array([out_w - box[2], box[1], out_w - box[0], box[3]])
    bw, bh = box[2] - box[0], box[3] - box[1]
    if rng.random() < options.p_truncate:  # across the border: up to half of the box outside
        x0 = rng.uniform(-0.5 * bw, w - 0.5 * bw) - box[0]
        y0 = rng.uniform(-0.5 * bh, h - 0.5 * bh) - box[1]
    else:
        x0 = rng.uniform(0, max(w - bw, 1e-3)) - box[0]
        y0 = rng.uniform(0, max(h - bh, 1e-3)) - box[1]
    ix, iy = int(np.floor(x0)), int(np.floor(y0))
    full = box + (ix, iy, ix, iy)
    clipped = np.clip(full, 0, [w, h, w, h])
    area = (clipped[2] - clipped[0]) * (clipped[3] - clipped[1])
    if clipped[2] - clipped[0] < 2 or clipped[3] - clipped[1] < 2 or area < 0.4 * bw * bh:
        return None
    for other in taken:  # drones may overlap a little, not hide each other
        overlap = np.minimum(clipped[2:], other[2:]) - np.maximum(clipped[:2], other[:2])
        inter = np.prod(np.clip(overlap, 0, None))
        if inter > 0.2 * min(area, (other[2] - other[0]) * (other[3] - other[1])):
            return None
    # The drone's light never quite matches its background's: exposure, tint, and haze toward
    # the local background colour for far (small) drones.
    gain = rng.uniform(0.55, 1.4) * rng.uniform(0.9, 1.1, 3)
    r0, r1, c0, c1 = max(iy, 0), min(iy + out_h, h), max(ix, 0), min(ix + out_w, w)
    a = cov[r0 - iy:r1 - iy, c0 - ix:c1 - ix, None]
    c = col[r0 - iy:r1 - iy, c0 - ix:c1 - ix] * gain.astype(np.float32)
    under = img[r0:r1, c0:c1]
    haze = rng.uniform(0.0, 0.45) if side * scale < 24 else 0.0
    if haze > 0:
        c = c * (1 - haze) + a * under.mean(axis=(0, 1)) * haze
    pasted = c + under * (1 - a)
    # A drone nobody could see (dark on dark, pale on pale, hazed away) is not a label.
    weight = a[..., 0]
    contrast = float((np.abs(pasted - under).max(axis=2) * weight).sum() / max(weight.sum(), 1e-6))
    if contrast < options.min_contrast:
        return None
    img[r0:r1, c0:c1] = pasted
    return clipped


def _occlude(img: Floats, box: NDArray[np.float64], rng: np.random.Generator) -> None:
    """Something in front of a part of a drone: a leaf, a branch or a blob over <= a third of it."""
    x1, y1, x2, y2 = box
    bw, bh = x2 - x1, y2 - y1
    x, y = rng.uniform(x1, x2), rng.uniform(y1, y2)
    colour = tuple(float(c) for c in (_colour(rng) if rng.random() < 0.5 else rng.uniform(20, 90, 3)))
    if rng.random() < 0.5:
        cv2.line(img, (int(x - bw), int(y + rng.normal(0, bh))), (int(x + bw), int(y + rng.normal(0, bh))),
                 colour, max(1, int(rng.uniform(0.05, 0.2) * bh)), cv2.LINE_AA)
    else:
        cv2.ellipse(img, (int(x), int(y)), (max(1, int(rng.uniform(0.1, 0.3) * bw)),
                                            max(1, int(rng.uniform(0.1, 0.3) * bh))),
                    rng.uniform(0, 180), 0, 360, colour, -1, cv2.LINE_AA)


def _camera(img: Floats, rng: np.random.Generator) -> Image:
    """The sensor: optics and motion blur, exposure, white balance, gamma, vignetting, noise, JPEG."""
    h, w = img.shape[:2]
    img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.3))
    if rng.random() < 0.2:
        length = int(rng.integers(3, 9))
        img = motion_blur(img, length, rng.uniform(0, 180))
    gain = rng.uniform(0.6, 1.5) * rng.uniform(0.8, 1.2, 3)
    img = img * gain.astype(np.float32)
    if rng.random() < 0.3:
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / (0.25 * (w * w + h * h))
        img = img * (1 - rng.uniform(0.1, 0.5) * r2)[..., None]
    lut = (255.0 * (np.arange(256) / 255.0) ** rng.uniform(0.7, 1.4)).round().astype(np.uint8)
    out = cv2.LUT(np.clip(img + 0.5, 0, 255).astype(np.uint8), lut)
    sigma = rng.uniform(0.0, 8.0)
    if sigma > 0.5:
        noise = rng.standard_normal(out.shape, dtype=np.float32) * sigma
        out = np.clip(out + noise + 0.5, 0, 255).astype(np.uint8)
    if rng.random() < 0.6:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(30, 96))])
        out = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if ok else out
    return out


def compose(rng: np.random.Generator, bank: SpriteBank, height: int, width: int,
            options: ComposeOptions | None = None) -> tuple[Image, NDArray[np.float32]]:
    """One randomised ``(height, width, 3)`` RGB frame and its drones' boxes ``(n, 4)``."""
    o = options or ComposeOptions()
    img = _random_background(rng, height, width, o.backgrounds)
    for _ in range(int(rng.poisson(o.distractors * height * width / 256**2))):
        _distractor(img, rng)
    boxes: list[NDArray[np.float64]] = []
    if rng.random() >= o.p_empty:
        wanted = 1 + int(rng.binomial(o.max_drones - 1, 0.25))
        for _ in range(4 * wanted):
            if len(boxes) == wanted:
                break
            box = _paste(img, bank.sprites[int(rng.integers(len(bank)))], rng, o, boxes)
            if box is not None:
                boxes.append(box)
    for box in boxes:
        if rng.random() < o.p_occlude:
            _occlude(img, box, rng)
    for _ in range(int(rng.poisson(0.5))):  # distractors in front of everything
        _distractor(img, rng)
    out = _camera(np.clip(img, 0, 255), rng)
    return out, np.array(boxes, np.float32).reshape(-1, 4)


class CompositeSampler:
    """Training crops composited from sprite banks: ``sample(rng)`` gives a ``(crop, crop, 3)``
    RGB crop and its ``(n, 4)`` boxes (the sampler ``detector.train.train`` takes)."""

    def __init__(self, banks: list[str | Path], crop: int, options: ComposeOptions | None = None) -> None:
        self.bank = SpriteBank.load_all(banks)
        self.crop, self.options = crop, options or ComposeOptions()
        self.source = f"{len(self.bank)} sprites of {', '.join(str(p) for p in banks)}"

    def sample(self, rng: np.random.Generator) -> tuple[Image, NDArray[np.float32]]:
        return compose(rng, self.bank, self.crop, self.crop, self.options)
