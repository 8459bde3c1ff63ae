"""Procedural multirotor meshes for the predator detector's RGB frames.

A drone is a central body, ``arms`` arms in a star (or an H frame), a motor and a
rotor disc at each arm's end, optional landing legs and a camera gimbal. Sizes,
colours and proportions are drawn from a ``numpy.random.Generator``, so a seed
fixes a model. The model's frame is the body frame (x forward, y left, z up), its
origin the body centre; ``radius`` is the bounding sphere about that origin, the
sphere that (3.6)-(3.8) localise.

Families: ``quad``, ``hexa`` (training and test), ``octo`` (coaxial X8-like, kept
out of training to test drones the detector never saw).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]

TRAIN_FAMILIES = ("quad", "hexa")
HELD_OUT_FAMILIES = ("octo",)
FAMILIES = TRAIN_FAMILIES + HELD_OUT_FAMILIES
_ARMS = {"quad": 4, "hexa": 6, "octo": 8}


@dataclass(frozen=True)
class Part:
    """One box or cylinder of a drone, in the body frame."""

    kind: str  # "box" or "cylinder"
    size: tuple[float, ...]  # box: extents (x, y, z); cylinder: (radius, height)
    transform: Vec  # (4,4) body-from-part
    colour: tuple[float, float, float]  # linear RGB, 0-1


@dataclass(frozen=True)
class DroneModel:
    """A procedurally built multirotor."""

    family: str
    parts: tuple[Part, ...]
    radius: float  # bounding sphere about the body origin (m)
    span: float  # motor-to-motor diameter (m)
    apparent_radius: float = 0.0  # half the horizontal silhouette width, mean over viewing yaw (m)

    def trimesh(self):
        """The model as one ``trimesh.Trimesh`` with per-face colours (built once per model and
        shared by every call: read it, do not modify it)."""
        cached = self.__dict__.get("_trimesh")
        if cached is not None:
            return cached
        import trimesh

        meshes = []
        for part in self.parts:
            if part.kind == "box":
                m = trimesh.creation.box(extents=part.size)
            else:
                m = trimesh.creation.cylinder(radius=part.size[0], height=part.size[1], sections=20)
            m.apply_transform(part.transform)
            rgba = np.array([*part.colour, 1.0]) * 255
            m.visual.face_colors = np.tile(rgba.astype(np.uint8), (len(m.faces), 1))
            meshes.append(m)
        mesh = trimesh.util.concatenate(meshes)
        object.__setattr__(self, "_trimesh", mesh)
        return mesh


def _translate(x: float, y: float, z: float) -> Vec:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def _cylinder_along(start: Vec, end: Vec) -> tuple[Vec, float]:
    """Transform putting trimesh's z-axis cylinder between ``start`` and ``end``; its length."""
    d = end - start
    length = float(np.linalg.norm(d))
    z = d / length
    x = np.cross(z, [0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, :3] = np.column_stack([x, y, z])
    t[:3, 3] = (start + end) / 2
    return t, length


_PALETTE = np.array(
    [  # body colours seen on commercial and research drones
        [0.05, 0.05, 0.05],
        [0.9, 0.9, 0.88],
        [0.55, 0.55, 0.58],
        [0.8, 0.1, 0.08],
        [0.95, 0.55, 0.05],
        [0.1, 0.25, 0.6],
        [0.2, 0.35, 0.15],
        [0.85, 0.8, 0.1],
        [0.3, 0.3, 0.32],
    ]
)


def _colour(rng: np.random.Generator) -> tuple[float, float, float]:
    base = _PALETTE[rng.integers(len(_PALETTE))]
    return tuple(np.clip(base + rng.normal(0, 0.05, 3), 0, 1))


def random_drone(
    rng: np.random.Generator, family: str | None = None, families: tuple[str, ...] = TRAIN_FAMILIES
) -> DroneModel:
    """A random drone of ``family`` (default: one of ``families``)."""
    if family is None:
        family = str(families[rng.integers(len(families))])
    if family not in _ARMS:
        raise ValueError(f"unknown drone family '{family}' (one of {', '.join(FAMILIES)})")
    arms = _ARMS[family]
    arm_len = float(rng.uniform(0.18, 0.45))  # body centre to motor (m)
    body_c, arm_c, rotor_c = _colour(rng), _colour(rng), _colour(rng)
    body = (
        arm_len * rng.uniform(0.35, 0.7),
        arm_len * rng.uniform(0.3, 0.6),
        arm_len * rng.uniform(0.15, 0.3),
    )
    parts = [Part("box", body, np.eye(4), body_c)]
    arm_r = arm_len * rng.uniform(0.03, 0.06)
    rotor_r = min(arm_len * rng.uniform(0.45, 0.7), arm_len * np.sin(np.pi / arms) * 1.1)
    motor_h = arm_len * rng.uniform(0.1, 0.2)
    h_frame = family == "quad" and rng.random() < 0.3
    offset = np.pi / arms if rng.random() < 0.7 else 0.0  # X or + configuration
    motors = []
    for k in range(arms):
        a = offset + 2 * np.pi * k / arms
        if h_frame:  # two side rails, motors at the corners
            motors.append(
                np.array([np.sign(np.cos(a)) * arm_len * 0.75, np.sign(np.sin(a)) * arm_len * 0.7, 0.0])
            )
        else:
            motors.append(np.array([np.cos(a), np.sin(a), 0.0]) * arm_len)
    if h_frame:
        for side in (-1, 1):
            t, length = _cylinder_along(
                np.array([-arm_len * 0.75, side * arm_len * 0.7, 0.0]),
                np.array([arm_len * 0.75, side * arm_len * 0.7, 0.0]),
            )
            parts.append(Part("cylinder", (arm_r, length), t, arm_c))
        t, length = _cylinder_along(np.array([0.0, -arm_len * 0.7, 0.0]), np.array([0.0, arm_len * 0.7, 0.0]))
        parts.append(Part("cylinder", (arm_r, length), t, arm_c))
    for m in motors:
        if not h_frame:
            t, length = _cylinder_along(np.zeros(3), m)
            parts.append(Part("cylinder", (arm_r, length), t, arm_c))
        levels = (1.0, -1.0) if family == "octo" else (1.0,)  # octo: coaxial pairs above and below
        for s in levels:
            parts.append(
                Part(
                    "cylinder",
                    (arm_r * 1.6, motor_h),
                    _translate(*(m + [0, 0, s * motor_h / 2])),
                    (0.15, 0.15, 0.15),
                )
            )
            parts.append(
                Part("cylinder", (rotor_r, 0.006), _translate(*(m + [0, 0, s * (motor_h + 0.004)])), rotor_c)
            )
    if rng.random() < 0.7:  # landing legs
        leg_h = arm_len * rng.uniform(0.3, 0.6)
        for sx in (-1, 1):
            for sy in (-1, 1):
                top = np.array([sx * body[0] * 0.4, sy * body[1] * 0.4, -body[2] / 2])
                foot = top + np.array([sx * leg_h * 0.3, sy * leg_h * 0.3, -leg_h])
                t, length = _cylinder_along(top, foot)
                parts.append(Part("cylinder", (arm_r * 0.6, length), t, arm_c))
    if rng.random() < 0.5:  # camera gimbal under the nose
        g = arm_len * 0.18
        parts.append(
            Part("box", (g, g, g), _translate(body[0] * 0.4, 0.0, -body[2] / 2 - g / 2), (0.1, 0.1, 0.1))
        )
    model = DroneModel(family=family, parts=tuple(parts), radius=0.0, span=2 * arm_len)
    verts = model.trimesh().vertices
    return DroneModel(
        family=family,
        parts=model.parts,
        radius=float(np.linalg.norm(verts, axis=1).max()),
        span=2 * arm_len,
        apparent_radius=apparent_radius(verts),
    )


def apparent_radius(vertices: Vec, views: int = 72) -> float:
    """Half the width of a level drone's silhouette across the line of sight, averaged over
    ``views`` viewing directions around it: the radius of the sphere whose image is, on
    average, as wide as the drone's box. The bounding sphere is wider than the box (the
    drone does not fill it), so (3.6) with the bounding radius over-estimates the range;
    with this radius it does not, on average."""
    yaw = np.linspace(0.0, np.pi, views, endpoint=False)
    across = np.asarray(vertices)[:, :2] @ np.stack([np.cos(yaw), np.sin(yaw)])  # (n, views)
    return float(np.mean(across.max(axis=0) - across.min(axis=0)) / 2)
