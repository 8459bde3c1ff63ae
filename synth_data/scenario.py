"""Rendering scenarios: validated YAML files that build a ``Scene`` and its sensor settings.

Built-in scenarios live in ``synth_data/scenarios/*.yaml``; ``load_scenario`` takes
a built-in name or a file path. An unknown key, a wrong type or an impossible value
raises ValueError with one line naming the file and the key.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, PositiveFloat, ValidationError, model_validator

from synth_data import scene as sc
from synth_data.analytic import SensorParams
from synth_data.spec import OneOf, Strict, builtin_or_file, format_error, read_mapping
from uvdar import DATA
from uvdar.camera import default_rig, default_uv_camera, load
from uvdar.markers import CodeBook, load_codes, load_layout

BUILTIN_DIR = Path(__file__).resolve().parent / "scenarios"
_BUILTIN_FILES = {
    "manchester": DATA / "manchesterPropeties.txt",
    "tbs-14": DATA / "TBS-L14-P0.500000-HD3-NO3-NZ3-N21.txt",
    "l4": DATA / "L4.txt",
    "frequencies-2020": DATA / "frequencies_2020.txt",
    "quadrotor": DATA / "quadrotor.txt",
    "quadrotor-twosided": DATA / "quadrotor_twosided.txt",
    "quadrotor-foursided": DATA / "quadrotor_foursided_px4_motor_aligned.txt",
}

Vec3 = tuple[float, float, float]


class StaticSpec(Strict):
    position: Vec3
    yaw: float = 0.0


class LinearSpec(Strict):
    start: Vec3
    velocity: Vec3
    yaw: float = 0.0


class CircleSpec(Strict):
    centre: Vec3
    radius: PositiveFloat
    period: float
    phase: float = 0.0
    yaw_rate: float = 0.0
    bank: bool = True

    @model_validator(mode="after")
    def _period(self) -> CircleSpec:
        if self.period == 0:
            raise ValueError("period must not be zero")
        return self


class WaypointsSpec(Strict):
    points: list[tuple[float, float, float, float]] = Field(min_length=1)
    yaw: float = 0.0

    @model_validator(mode="after")
    def _increasing(self) -> WaypointsSpec:
        times = [p[0] for p in self.points]
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError("waypoint times must increase")
        return self


class TrajectorySpec(OneOf):
    static: StaticSpec | None = None
    linear: LinearSpec | None = None
    circle: CircleSpec | None = None
    waypoints: WaypointsSpec | None = None

    def build(self) -> sc.Trajectory:
        if self.static:
            return sc.Static(self.static.position, self.static.yaw)
        if self.linear:
            return sc.Linear(self.linear.start, self.linear.velocity, self.linear.yaw)
        if self.circle:
            c = self.circle
            return sc.Circle(c.centre, c.radius, c.period, c.phase, c.yaw_rate, c.bank)
        assert self.waypoints is not None
        return sc.Waypoints(tuple(self.waypoints.points), self.waypoints.yaw)


class TargetSpec(Strict):
    target: int = Field(ge=0)
    trajectory: TrajectorySpec
    layout: str | None = None  # default: the scenario's layout
    clock_offset: float | None = None  # s; default drawn from the seed
    active_from: float | None = None  # s; shows the active-mode code from then on


class ObstaclesSpec(Strict):
    cylinders: list[tuple[float, float, float, float, float]] = []  # x y r z0 z1
    boxes: list[tuple[float, float, float, float, float, float]] = []  # x0 y0 z0 x1 y1 z1


class SunSpec(Strict):
    azimuth: float  # deg, from +x towards +y
    elevation: float  # deg
    flux: PositiveFloat = 5e6
    radius_px: PositiveFloat = 12.0


class DistractorsSpec(Strict):
    sun: SunSpec | None = None
    glints: list[tuple[float, float, float, float]] = []  # x y z flux


class SensorSpec(Strict):
    exposure: PositiveFloat = 1e-3
    led_flux: PositiveFloat = 7.0e4
    emission_exponent: float = Field(1.0, ge=0)
    psf_sigma: PositiveFloat = 0.7
    halo_sigma: PositiveFloat = 3.0
    halo_fraction: float = Field(0.02, ge=0, lt=1)
    sky_level: float = Field(14.0, ge=0)
    ground_level: float = Field(5.0, ge=0)
    horizon_softness: PositiveFloat = 0.08
    read_noise: float = Field(1.5, ge=0)
    gain: float = Field(0.5, ge=0)
    subsamples: int = Field(4, ge=1)


class ScenarioSpec(Strict):
    name: str
    description: str = ""
    duration: PositiveFloat
    fps: PositiveFloat = 60.0
    seed: int = 0
    camera: str = "uvdar"  # "uvdar" (the real calibration) or a calibration file
    rig_offset: float = Field(0.1, ge=0)  # m, cameras' distance from the body centre
    codes: str = "manchester"
    signals_per_target: int | None = None  # default: from the layout
    layout: str = "quadrotor"
    sensor: SensorSpec = SensorSpec()
    observer: TrajectorySpec
    targets: list[TargetSpec] = Field(min_length=1)
    obstacles: ObstaclesSpec = ObstaclesSpec()
    distractors: DistractorsSpec = DistractorsSpec()
    hub_radius: PositiveFloat = 0.1
    ground_z: float = 0.0
    renderer: Literal["analytic", "pyrender"] = "analytic"


@dataclass(frozen=True)
class Scenario:
    """A ready-to-render scenario."""

    name: str
    scene: sc.Scene
    sensor: SensorParams
    duration: float  # s
    fps: float  # Hz
    seed: int
    renderer: str
    source: Path | None

    @property
    def frame_times(self) -> np.ndarray:
        """Mid-exposure times ``(n,)`` s of every frame."""
        return np.arange(int(round(self.duration * self.fps))) / self.fps


def builtin_scenarios() -> list[str]:
    """Names of the built-in rendering scenarios."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml"))


def _resolve(value: str, base: Path | None, what: str) -> Path:
    if value in _BUILTIN_FILES:
        return _BUILTIN_FILES[value]
    p = Path(value)
    if not p.is_absolute() and base is not None:
        p = base / p
    if not p.is_file():
        raise ValueError(f"{what} '{value}' is neither built in ({', '.join(_BUILTIN_FILES)}) "
                         "nor an existing file")
    return p


def build(spec: ScenarioSpec, base: Path | None = None) -> Scenario:
    """Turn a validated spec into a scene; file references are relative to ``base``."""
    camera = default_uv_camera() if spec.camera == "uvdar" else load(_resolve(spec.camera, base, "camera"))
    rig = default_rig(camera, offset=spec.rig_offset)
    layout = load_layout(_resolve(spec.layout, base, "layout"))
    codes = load_codes(_resolve(spec.codes, base, "codes"), bit_rate=spec.fps)
    s = spec.signals_per_target or len(layout.signals)
    book = CodeBook(codes, signals_per_target=s)
    rng = np.random.default_rng(spec.seed)
    bit_period = 1.0 / spec.fps
    targets = []
    for i, tg in enumerate(spec.targets):
        if tg.target in (book.active_target, book.predator_target):
            raise ValueError(f"'targets.{i}.target': {tg.target} is the code book's reserved "
                             f"{'active-mode' if tg.target == book.active_target else 'predator'} code")
        lay = layout if tg.layout is None else load_layout(_resolve(tg.layout, base, "layout"))
        offset = tg.clock_offset if tg.clock_offset is not None else float(rng.uniform(0, bit_period))
        targets.append(sc.Target(
            target=tg.target, trajectory=tg.trajectory.build(), layout=lay, clock_offset=offset,
            active_from=np.inf if tg.active_from is None else tg.active_from))
    sun = None
    if spec.distractors.sun is not None:
        az, el = np.deg2rad(spec.distractors.sun.azimuth), np.deg2rad(spec.distractors.sun.elevation)
        sun = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    distractors = sc.Distractors(
        sun_direction=sun,
        sun_flux=spec.distractors.sun.flux if spec.distractors.sun else 5e6,
        sun_radius_px=spec.distractors.sun.radius_px if spec.distractors.sun else 12.0,
        glints=np.asarray(spec.distractors.glints, float).reshape(-1, 4))
    scene = sc.Scene(
        observer=spec.observer.build(), rig=rig, targets=tuple(targets), codebook=book,
        obstacles=sc.Obstacles(np.asarray(spec.obstacles.cylinders, float).reshape(-1, 5),
                               np.asarray(spec.obstacles.boxes, float).reshape(-1, 6)),
        distractors=distractors, hub_radius=spec.hub_radius, ground_z=spec.ground_z)
    return Scenario(name=spec.name, scene=scene, sensor=SensorParams(**spec.sensor.model_dump()),
                    duration=spec.duration, fps=spec.fps, seed=spec.seed, renderer=spec.renderer,
                    source=None)


def parse(data: Any, source: Path | None = None) -> Scenario:
    """Validate a scenario mapping and build it; errors name ``source`` and the key."""
    label = str(source) if source is not None else "scenario"
    try:
        spec = ScenarioSpec.model_validate(data)
        scenario = build(spec, source.parent if source is not None else None)
    except ValidationError as exc:
        raise ValueError(f"{label}: {format_error(exc)}") from None
    except ValueError as exc:
        raise ValueError(f"{label}: {exc}") from None
    return Scenario(**{**scenario.__dict__, "source": source})


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name (see ``builtin_scenarios``) or a scenario YAML file."""
    p = builtin_or_file(name_or_path, BUILTIN_DIR, builtin_scenarios(), "scenario")
    data = read_mapping(p, "scenario")
    return parse(data, p)
