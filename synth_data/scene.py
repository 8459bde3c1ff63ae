"""The scene that the renderers draw: MAVs flying trajectories, LEDs, obstacles, distractors.

World frame: x, y horizontal, z up (metres). A MAV's body frame: x forward, y
left, z up; its attitude is yaw about z, then pitch about y, then roll about x
(``R_world_body = Rz(yaw) Ry(pitch) Rx(roll)``). Times in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvdar.camera import CameraRig
from uvdar.markers import CodeBook, LedLayout

Vec = NDArray[np.float64]


def _constant_yaw(yaw: float, n: int) -> Vec:
    return np.broadcast_to(rotation_zyx(yaw), (n, 3, 3))


def rotation_zyx(yaw: ArrayLike, pitch: ArrayLike = 0.0, roll: ArrayLike = 0.0) -> Vec:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` for broadcast angle arrays (rad): ``(..., 3, 3)``."""
    y, p, r = np.broadcast_arrays(np.asarray(yaw, float), np.asarray(pitch, float),
                                  np.asarray(roll, float))
    cy, sy, cp, sp, cr, sr = np.cos(y), np.sin(y), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    R = np.empty(y.shape + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


class Trajectory(Protocol):
    """A MAV's motion: positions ``(T,3)`` m and attitudes ``(T,3,3)`` at times ``(T,)`` s."""

    def pose(self, t: Vec) -> tuple[Vec, Vec]: ...


@dataclass(frozen=True)
class Static:
    """Hovering in place."""

    position: tuple[float, float, float]
    yaw: float = 0.0  # rad

    def pose(self, t: Vec) -> tuple[Vec, Vec]:
        t = np.atleast_1d(t)
        return np.tile(np.asarray(self.position, float), (len(t), 1)), _constant_yaw(self.yaw, len(t))


@dataclass(frozen=True)
class Linear:
    """Constant velocity from ``start``, facing ``yaw``."""

    start: tuple[float, float, float]
    velocity: tuple[float, float, float]  # m/s
    yaw: float = 0.0

    def pose(self, t: Vec) -> tuple[Vec, Vec]:
        t = np.atleast_1d(t)
        pos = np.asarray(self.start, float) + t[:, None] * np.asarray(self.velocity, float)
        return pos, _constant_yaw(self.yaw, len(t))


@dataclass(frozen=True)
class Circle:
    """Horizontal circle about ``centre``; the MAV banks into the turn and yaws at ``yaw_rate``."""

    centre: tuple[float, float, float]
    radius: float  # m
    period: float  # s, one lap; negative for clockwise
    phase: float = 0.0  # rad
    yaw_rate: float = 0.0  # rad/s
    bank: bool = True  # tilt by the centripetal acceleration

    def pose(self, t: Vec) -> tuple[Vec, Vec]:
        t = np.atleast_1d(t)
        w = 2 * np.pi / self.period
        a = self.phase + w * t
        c = np.asarray(self.centre, float)
        pos = c + np.column_stack([self.radius * np.cos(a), self.radius * np.sin(a), np.zeros_like(a)])
        yaw = self.yaw_rate * t
        if not self.bank:
            return pos, rotation_zyx(yaw)
        acc = -w**2 * (pos - c)  # centripetal, world frame
        # Small-angle attitude of a multirotor accelerating horizontally: tilt = acc / g.
        ax_b = np.cos(yaw) * acc[:, 0] + np.sin(yaw) * acc[:, 1]
        ay_b = -np.sin(yaw) * acc[:, 0] + np.cos(yaw) * acc[:, 1]
        return pos, rotation_zyx(yaw, np.arctan2(ax_b, 9.81), -np.arctan2(ay_b, 9.81))


@dataclass(frozen=True)
class Waypoints:
    """Piecewise-linear path through ``(t, x, y, z)`` rows; holds the ends outside them."""

    points: tuple[tuple[float, float, float, float], ...]
    yaw: float = 0.0

    def pose(self, t: Vec) -> tuple[Vec, Vec]:
        t = np.atleast_1d(t)
        wp = np.asarray(self.points, float)
        pos = np.column_stack([np.interp(t, wp[:, 0], wp[:, k]) for k in (1, 2, 3)])
        return pos, _constant_yaw(self.yaw, len(t))


@dataclass(frozen=True)
class Target:
    """A MAV seen by the observer: its identity (a code-book target), LEDs and motion."""

    target: int  # code-book target index (the identity the decoder reports)
    trajectory: Trajectory
    layout: LedLayout
    clock_offset: float = 0.0  # s, LED clock minus camera clock
    active_from: float = np.inf  # s, shows the active-mode code from then on (4.4.2)


@dataclass(frozen=True)
class Obstacles:
    """Static occluders: vertical cylinders (trees, poles) and axis-aligned boxes (houses)."""

    cylinders: Vec = field(default_factory=lambda: np.zeros((0, 5)))  # x y radius z_min z_max
    boxes: Vec = field(default_factory=lambda: np.zeros((0, 6)))  # x0 y0 z0 x1 y1 z1

    def __post_init__(self) -> None:
        cyl = np.asarray(self.cylinders, float).reshape(-1, 5)
        box = np.asarray(self.boxes, float).reshape(-1, 6)
        if np.any(cyl[:, 2] <= 0) or np.any(cyl[:, 4] <= cyl[:, 3]):
            raise ValueError("cylinders need a positive radius and z_max > z_min")
        if np.any(box[:, 3:] <= box[:, :3]):
            raise ValueError("boxes need max corners above their min corners")
        object.__setattr__(self, "cylinders", cyl)
        object.__setattr__(self, "boxes", box)


@dataclass(frozen=True)
class Distractors:
    """Bright things that are not LEDs: the sun and static glints (reflections)."""

    sun_direction: Vec | None = None  # (3,) unit vector towards the sun, world frame
    sun_flux: float = 5e6  # DN per ms of exposure, spread over the sun's disc
    sun_radius_px: float = 12.0
    glints: Vec = field(default_factory=lambda: np.zeros((0, 4)))  # x y z flux (DN m^2 per ms)


@dataclass(frozen=True)
class Scene:
    """Everything the observer's cameras can see."""

    observer: Trajectory
    rig: CameraRig
    targets: tuple[Target, ...]
    codebook: CodeBook
    obstacles: Obstacles = field(default_factory=Obstacles)
    distractors: Distractors = field(default_factory=Distractors)
    hub_radius: float = 0.1  # m, occluding sphere at each MAV's centre
    ground_z: float = 0.0  # m, the ground plane (occludes, and is the dark half of the view)
    # The targets as some of another scene's (``(scene, index of each target there)``): every
    # member of a swarm sees the others, and their LEDs are placed once for all (``leds_world``).
    within: tuple[Scene, NDArray[np.int64]] | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        s = self.codebook.signals_per_target
        for tg in self.targets:
            if len(tg.layout.signals) != s:
                raise ValueError(f"target {tg.target}: layout has {len(tg.layout.signals)} signal ids, "
                                 f"the code book {s}")
            self.codebook.code_indices(tg.target)
        if self.within is not None:
            parent, index = self.within[0], np.asarray(self.within[1], np.int64)
            if len(index) != len(self.targets) or not all(
                    tg == parent.targets[k] for tg, k in zip(self.targets, index.tolist())):
                raise ValueError("Scene.within: each target must be the other scene's target at its index")
            if parent.codebook is not self.codebook:
                raise ValueError("Scene.within: the other scene must show the same code book")
            object.__setattr__(self, "within", (parent, index))

    @property
    def n_leds(self) -> int:
        """LEDs of all targets together."""
        return sum(len(tg.layout) for tg in self.targets)

    def led_table(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Per LED of all targets (in order): target index into ``targets`` and LED index."""
        return self._stack["owner"], self._stack["led"]

    @property
    def _stack(self) -> dict[str, np.ndarray]:
        """The targets' layouts stacked into one row per LED (computed once)."""
        cached = self.__dict__.get("_stack_cache")
        if cached is None:
            s = self.codebook.signals_per_target
            tg = self.targets
            cached = {
                "owner": np.concatenate([np.full(len(t.layout), i) for i, t in enumerate(tg)]),
                "led": np.concatenate([np.arange(len(t.layout)) for t in tg]),
                "position": np.concatenate([t.layout.position for t in tg]),
                "direction": np.concatenate([t.layout.direction for t in tg]),
                "identity": np.concatenate([t.target * s + t.layout.signal_index for t in tg]),
                "active": np.concatenate([self.codebook.active_target * s + t.layout.signal_index
                                          for t in tg]),
                "clock_offset": np.concatenate([np.full(len(t.layout), t.clock_offset) for t in tg]),
                "active_from": np.concatenate([np.full(len(t.layout), t.active_from) for t in tg]),
                "active_until": np.full(sum(len(t.layout) for t in tg), np.inf),
            }
            cached["owner"] = cached["owner"].astype(np.int64)
            cached["led"] = cached["led"].astype(np.int64)
            object.__setattr__(self, "_stack_cache", cached)
        return cached

    def leds_world(self, t: ArrayLike) -> tuple[Vec, Vec, NDArray[np.bool_], Vec]:
        """All LEDs at times ``t`` ``(T,)``: positions ``(T,n,3)``, axes ``(T,n,3)``,
        on/off ``(T,n)`` and the MAV centres ``(T,m,3)`` of the targets."""
        tt = np.atleast_1d(np.asarray(t, float))
        key = tt.tobytes()
        last = self.__dict__.get("_leds_cache")
        if last is not None and last[0] == key:  # the rig's cameras ask for the same instants
            return last[1]
        if self.within is not None:
            out = self._leds_within(tt)
            object.__setattr__(self, "_leds_cache", (key, out))
            return out
        st = self._stack
        poses = [tg.trajectory.pose(tt) for tg in self.targets]
        centres = np.stack([p for p, _ in poses], axis=1)  # (T,m,3)
        R = np.stack([r for _, r in poses], axis=1)[:, st["owner"]]  # (T,n,3,3)
        pos = centres[:, st["owner"]] + (R @ st["position"][:, :, None])[..., 0]
        axes = (R @ st["direction"][:, :, None])[..., 0]
        t_led = tt[:, None] + st["clock_offset"][None, :]
        active = (t_led >= st["active_from"]) & (t_led < st["active_until"])
        code = np.where(active, st["active"], st["identity"])
        out = (pos, axes, self.codebook.codes.is_on(code, t_led), centres)
        for a in out:
            a.flags.writeable = False  # shared by the cameras that ask
        object.__setattr__(self, "_leds_cache", (key, out))
        return out

    def _leds_within(self, tt: Vec) -> tuple[Vec, Vec, NDArray[np.bool_], Vec]:
        """``leds_world`` as rows of the scene this one lies ``within``: the same values."""
        parent, index = self.within
        rows = self.__dict__.get("_within_rows")
        if rows is None:
            starts = np.concatenate([[0], np.cumsum([len(t.layout) for t in parent.targets])])
            rows = np.concatenate([np.arange(starts[k], starts[k + 1]) for k in index.tolist()])
            rows = rows.astype(np.int64)
            object.__setattr__(self, "_within_rows", rows)
        pos, axes, on, centres = parent.leds_world(tt)
        out = (pos[:, rows], axes[:, rows], on[:, rows], centres[:, index])
        for a in out:
            a.flags.writeable = False
        return out

    def code_of(self, t: float) -> NDArray[np.int64]:
        """Code index shown by each LED ``(n,)`` at time ``t`` (camera clock)."""
        st = self._stack
        t_led = t + st["clock_offset"]
        active = (t_led >= st["active_from"]) & (t_led < st["active_until"])
        return np.where(active, st["active"], st["identity"])

    def set_active_window(self, index: int, start: float, end: float = np.inf) -> None:
        """Target ``index`` (into ``targets``) shows the active-mode code from ``start`` to ``end``
        (s, LED clock): the closed loop switches codes as modes change."""
        st = self._stack
        rows = st["owner"] == index
        st["active_from"][rows] = start
        st["active_until"][rows] = end
        object.__setattr__(self, "_leds_cache", None)
        if self.within is not None:  # where its LEDs are placed
            self.within[0].set_active_window(int(self.within[1][index]), start, end)
