"""Procedural multirotor meshes for the predator detector's RGB frames.

A drone is a central body, ``arms`` arms in a star (or an H frame), a motor and a
rotor disc at each arm's end, optional landing legs and a camera gimbal. Sizes,
colours and proportions are drawn from a ``numpy.random.Generator``, so a seed
fixes a model. The model's frame is the body frame (x forward, y left, z up), its
origin the body centre; ``radius`` is the bounding sphere about that origin, the
sphere that (3.6)-(3.8) localise.

Families: ``quad``, ``hexa`` (training and test), ``octo`` (coaxial X8-like, kept
out of training to test drones the detector never saw), ``ducted`` (an X quad of another
build: a rounded shell for a body, rotors in ducts, skids, in safety colours; never used
in training nor in the domain-randomised sprites, the generalisation test's own drones).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]

TRAIN_FAMILIES = ("quad", "hexa")
HELD_OUT_FAMILIES = ("octo",)
UNSEEN_FAMILIES = ("ducted",)
FAMILIES = TRAIN_FAMILIES + HELD_OUT_FAMILIES + UNSEEN_FAMILIES
_ARMS = {"quad": 4, "hexa": 6, "octo": 8}


@dataclass(frozen=True)
class Part:
    """One box or cylinder of a drone, in the body frame."""

    kind: str  # "box", "cylinder", "ellipsoid" or "ring"
    size: tuple[float, ...]  # box: extents (x, y, z); cylinder: (radius, height); ellipsoid: radii
    # (x, y, z); ring: (inner radius, outer radius, height), about z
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
            m = part_mesh(part)
            rgba = np.array([*part.colour, 1.0]) * 255
            m.visual.face_colors = np.tile(rgba.astype(np.uint8), (len(m.faces), 1))
            meshes.append(m)
        mesh = trimesh.util.concatenate(meshes)
        object.__setattr__(self, "_trimesh", mesh)
        return mesh


def part_mesh(part: Part, placed: bool = True):
    """The part as a ``trimesh.Trimesh`` (no colours): in the body frame, or with ``placed``
    False in its own (before ``part.transform``)."""
    import trimesh

    if part.kind == "box":
        m = trimesh.creation.box(extents=part.size)
    elif part.kind == "cylinder":
        m = trimesh.creation.cylinder(radius=part.size[0], height=part.size[1], sections=20)
    elif part.kind == "ellipsoid":
        m = trimesh.creation.icosphere(subdivisions=2)
        m.apply_scale(part.size)
    elif part.kind == "ring":
        m = trimesh.creation.annulus(r_min=part.size[0], r_max=part.size[1], height=part.size[2], sections=24)
    else:
        raise ValueError(f"unknown part kind '{part.kind}'")
    if placed:
        m.apply_transform(part.transform)
    return m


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
    if family == "ducted":
        return _finished(family, _ducted_parts(rng), 0.0)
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
    return _finished(family, parts, 2 * arm_len)


def _finished(family: str, parts: list[Part], span: float) -> DroneModel:
    """The model with its bounding sphere and apparent radius (``span`` 0: from the parts)."""
    model = DroneModel(family=family, parts=tuple(parts), radius=0.0, span=span)
    verts = model.trimesh().vertices
    if span <= 0:
        span = float(np.ptp(verts[:, 0]) + np.ptp(verts[:, 1])) / 2
    return DroneModel(
        family=family,
        parts=model.parts,
        radius=float(np.linalg.norm(verts, axis=1).max()),
        span=span,
        apparent_radius=apparent_radius(verts),
    )


_SAFETY = np.array(  # orange, lime, yellow, white, black: the ducted family's own colours
    [[1.0, 0.35, 0.0], [0.75, 1.0, 0.1], [1.0, 0.85, 0.0], [0.95, 0.95, 0.95], [0.1, 0.1, 0.12]]
)


def _ducted_parts(rng: np.random.Generator) -> list[Part]:
    """An X quad with a rounded shell, four ducted rotors on short struts and two skids."""
    reach = float(rng.uniform(0.15, 0.35))  # body centre to rotor axis (m)
    shell, accent = _SAFETY[rng.integers(len(_SAFETY))], _SAFETY[rng.integers(len(_SAFETY))]
    shell = tuple(np.clip(shell + rng.normal(0, 0.04, 3), 0, 1))
    accent = tuple(np.clip(accent + rng.normal(0, 0.04, 3), 0, 1))
    duct_r = reach * rng.uniform(0.5, 0.68)
    duct_h = reach * rng.uniform(0.12, 0.25)
    parts = [Part("ellipsoid", (reach * 0.45, reach * 0.32, reach * 0.2), np.eye(4), shell)]
    for k in range(4):
        a = np.pi / 4 + np.pi / 2 * k
        c = np.array([np.cos(a), np.sin(a), 0.0]) * reach
        t, length = _cylinder_along(c * 0.3, c * (1 - duct_r / reach * 0.9))
        parts.append(Part("cylinder", (reach * 0.05, length), t, accent))
        parts.append(Part("ring", (duct_r * 0.92, duct_r, duct_h), _translate(*c), shell))
        parts.append(Part("cylinder", (duct_r * 0.18, duct_h * 0.8), _translate(*c), (0.1, 0.1, 0.1)))
    skid_z = -reach * rng.uniform(0.3, 0.5)
    for side in (-1, 1):
        y = side * reach * 0.35
        t, length = _cylinder_along(np.array([-reach * 0.5, y, skid_z]), np.array([reach * 0.5, y, skid_z]))
        parts.append(Part("cylinder", (reach * 0.025, length), t, accent))
        for x in (-0.25, 0.25):
            t, length = _cylinder_along(np.array([x * reach, y * 0.6, -reach * 0.15]),
                                        np.array([x * reach, y, skid_z]))
            parts.append(Part("cylinder", (reach * 0.02, length), t, accent))
    return parts


def apparent_radius(vertices: Vec, views: int = 72) -> float:
    """Half the width of a level drone's silhouette across the line of sight, averaged over
    ``views`` viewing directions around it: the radius of the sphere whose image is, on
    average, as wide as the drone's box. The bounding sphere is wider than the box (the
    drone does not fill it), so (3.6) with the bounding radius over-estimates the range;
    with this radius it does not, on average."""
    yaw = np.linspace(0.0, np.pi, views, endpoint=False)
    across = np.asarray(vertices)[:, :2] @ np.stack([np.cos(yaw), np.sin(yaw)])  # (n, views)
    return float(np.mean(across.max(axis=0) - across.min(axis=0)) / 2)
