"""Simulation scenarios: validated YAML (built-ins in ``sim/scenarios/``) -> ``SimScenario``.

An unknown key, a wrong type or an impossible value raises ValueError with one line
naming the file and the key.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import (
    Field,
    NonNegativeFloat,
    PositiveFloat,
    ValidationError,
    model_validator,
)

from controller.params import ResponseParams, SwarmParams
from sim.comm import ChannelParams
from sim.dynamics import Limits
from synth_data.spec import OneOf, Strict, builtin_or_file, format_error, read_mapping

BUILTIN_DIR = Path(__file__).resolve().parent / "scenarios"
Vec3 = tuple[float, float, float]


class LimitsSpec(Strict):
    v_max: PositiveFloat = 2.0  # m/s: the MPC tracker's constraint in the thesis' swarm runs
    a_max: PositiveFloat = 3.0
    j_max: PositiveFloat = 20.0
    lag: PositiveFloat = 0.15
    k_p: PositiveFloat = 2.0
    k_d: PositiveFloat = 2.8
    radius: PositiveFloat = 0.35

    def build(self) -> Limits:
        return Limits(**self.model_dump())


class SwarmSpec(Strict):
    count: int = Field(ge=1)
    formation: Literal["grid", "random"] = "grid"
    spacing: PositiveFloat = 4.0  # m
    centre: Vec3 = (0.0, 0.0, 5.0)
    layers: int = Field(1, ge=1)  # grid layers in z
    formation_yaw: float = 0.0  # deg, rotation of the grid about z (UVDAR rigs are blind straight ahead)
    limits: LimitsSpec = LimitsSpec()
    # point-mass: tracking with limits and lag (Gazebo-like); ideal: massless particles that
    # move at the controller's velocity (2.29), capped at v_max (the thesis' Matlab runs)
    dynamics: Literal["point-mass", "ideal"] = "point-mass"


class CentreSpec(Strict):
    speed: PositiveFloat = 3.0


class HuntSpec(Strict):
    speed: PositiveFloat = 4.0
    law: Literal["pursuit", "pn"] = "pursuit"
    lead: NonNegativeFloat = 0.5


class WaypointSpec(Strict):
    points: list[Vec3] = Field(min_length=1)
    speed: PositiveFloat = 3.0


class ChaseSpec(Strict):
    keep_distance: NonNegativeFloat = 0.0  # m, the pilot holds back this close
    speed: tuple[PositiveFloat, PositiveFloat] = (1.5, 4.0)
    chase_time: tuple[PositiveFloat, PositiveFloat] = (5.0, 20.0)
    pause_time: tuple[PositiveFloat, PositiveFloat] = (2.0, 8.0)


class BehaviourSpec(OneOf):
    centre: CentreSpec | None = None
    hunt: HuntSpec | None = None
    waypoints: WaypointSpec | None = None
    chase: ChaseSpec | None = None


class PredatorSpec(Strict):
    start: Vec3
    start_time: NonNegativeFloat = 0.0  # s, hovers until then
    stop_time: PositiveFloat | None = None  # s, hovers from then on
    behaviour: BehaviourSpec
    limits: LimitsSpec = LimitsSpec(v_max=6.0, a_max=4.0, radius=0.5)
    seen_by: Literal["all", "one"] = "all"
    seer: int = Field(0, ge=0)  # the MAV that sees it when seen_by is "one"
    # UVDAR sensing: the predator by its own UVDAR code, or by states sharing (thesis A.1, A.2);
    # cnn (any sensing): by the CNN detector on rendered RGB frames (sim.sensing_cnn)
    sensing: Literal["uvdar", "states", "cnn"] = "uvdar"
    detection_range: PositiveFloat = 100.0  # m, states sharing of its position


class RouteSpec(Strict):
    """Beyond the thesis: a route for the swarm, Reynolds' migratory urge. A virtual leader flies
    ``points`` in order at ``speed`` from ``start_time`` and hovers at the last; every MAV adds
    the Migration term ``F_M = gain (v_L - v)`` (v_L the leader's velocity, v its own) to its
    Total force in every mode (``sim.engine.Route``). The whole swarm shares the plan and the
    clock, so a turn of the route is a manoeuvre of all its members at once."""

    points: list[Vec3] = Field(min_length=2)
    speed: PositiveFloat = 2.0  # m/s
    gain: PositiveFloat = 1.0  # 1/s
    start_time: NonNegativeFloat = 5.0  # s; no Migration term before it

    @model_validator(mode="after")
    def _legs(self) -> RouteSpec:
        pts = np.asarray(self.points, float)
        if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) <= 0):
            raise ValueError("route.points: two consecutive points coincide")
        return self


class WorldSpec(Strict):
    type: Literal["none", "forest", "house", "random"] = "none"
    seed: int = 0
    density: PositiveFloat = 0.01  # trees per m^2 (forest)
    offset: tuple[float, float] = (0.0, 0.0)  # m (house)


class CommSpec(Strict):
    latency: NonNegativeFloat = 0.05
    loss: float = Field(0.0, ge=0, le=1)
    range: PositiveFloat = 100.0


class LossBurst(Strict):
    start: NonNegativeFloat
    end: PositiveFloat


class MavFailure(Strict):
    mav: int = Field(ge=0)
    time: NonNegativeFloat


class SensorDropout(Strict):
    mav: int = Field(ge=0)
    start: NonNegativeFloat
    end: PositiveFloat


class FaultsSpec(Strict):
    loss_bursts: list[LossBurst] = []
    failures: list[MavFailure] = []
    dropouts: list[SensorDropout] = []


class RatesSpec(Strict):
    physics: PositiveFloat = 50.0  # Hz
    control: PositiveFloat = 10.0  # Hz


class SimScenarioSpec(Strict):
    name: str
    description: str = ""
    table: str = ""  # the thesis table this scenario reproduces
    duration: PositiveFloat
    seed: int = 0
    params: str = "gazebo-6-states"  # a preset name or a parameter YAML file
    params_override: dict[str, Any] = {}
    communication: bool = False
    escape_after: NonNegativeFloat = 5.0  # s of Boids alone first, while the swarm forms
    sensing: Literal["states", "model", "render"] = "states"
    gps_noise: NonNegativeFloat = 0.1  # m, per axis
    velocity_noise: NonNegativeFloat = 0.0  # m/s, per axis, white (the shared estimate is smooth)
    # Neighbours' velocities: finite differences (3.5) or Kalman-filtered (controller.tracking),
    # for states sharing and --sensing model (render sensing filters its tracks in its memory)
    tracking: Literal["none", "kalman"] = "none"
    uvdar_noise_scale: PositiveFloat = 1.0  # --sensing model: multiplies the fitted errors
    # --sensing render: s a MAV predicts a neighbour its decoder lost, or one seen as a single
    # spot (controller.tracking.NeighbourMemory); 0: only what the current frames show (thesis)
    uvdar_hold: NonNegativeFloat = 1.0
    # --sensing render: a spot's brightness bounds its range (uvdar.pose.Photometry, calibrated
    # on the analytic renderer), which places MAVs seen as one spot; false: no bound (thesis).
    uvdar_photometry: bool = True
    # --sensing render and model: the UV camera rig (uvdar.camera.named_rig); "left-right" is
    # the thesis' two fisheyes, "left-right-back" adds a back camera, "left-right-back-front" a
    # front one too (both beyond the thesis)
    uvdar_rig: Literal["left-right", "left-right-back", "left-right-back-front"] = "left-right"
    max_neighbours: int = Field(128, ge=1)
    # --sensing states: the range (m) within which a MAV receives the others' states; None:
    # 1.2 r_B, a little beyond the neighbours that Boids counts. The change test's prediction
    # (controller.params.ChangeParams.predict) needs the neighbours' neighbours: 2 r_B or more.
    states_range: PositiveFloat | None = None
    obstacle_sensing: Literal["lidar", "ideal"] = "lidar"
    lidar_step_deg: PositiveFloat = 0.5
    lidar_range: PositiveFloat = 25.0
    cluster_obstacles: bool = False
    swarm: SwarmSpec
    predator: PredatorSpec | None = None  # None: no predator (PARKED_PREDATOR stands in)
    route: RouteSpec | None = None
    world: WorldSpec = WorldSpec()
    comm: CommSpec = CommSpec()
    faults: FaultsSpec = FaultsSpec()
    rates: RatesSpec = RatesSpec()

    @model_validator(mode="after")
    def _rates(self) -> SimScenarioSpec:
        if self.rates.physics < self.rates.control:
            raise ValueError("rates.physics must be at least rates.control")
        if self.predator is not None and self.predator.seer >= self.swarm.count:
            raise ValueError(f"predator.seer is MAV {self.predator.seer}, the swarm has {self.swarm.count}")
        for f in self.faults.failures + self.faults.dropouts:
            if f.mav >= self.swarm.count:
                raise ValueError(f"fault names MAV {f.mav}, the swarm has {self.swarm.count}")
        return self


# A scenario without a predator flies with this one: parked 10 km away for good, beyond every
# sensor's range (states sharing's detection_range, UVDAR's decoding range).
PARKED_PREDATOR = PredatorSpec(start=(1.0e4, 0.0, 5.0), start_time=1.0e9,
                               behaviour=BehaviourSpec(centre=CentreSpec()))


@dataclass(frozen=True)
class SimScenario:
    """A validated simulation scenario with its parameters resolved."""

    spec: SimScenarioSpec
    params: SwarmParams
    channel: ChannelParams
    source: Path | None

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def has_predator(self) -> bool:
        return self.spec.predator is not None

    @property
    def predator(self) -> PredatorSpec:
        """The predator's spec; ``PARKED_PREDATOR`` for a scenario without one."""
        return self.spec.predator if self.spec.predator is not None else PARKED_PREDATOR

    def initial_positions(self) -> np.ndarray:
        """``(N,3)`` start positions of the swarm."""
        sw = self.spec.swarm
        rng = np.random.default_rng(self.spec.seed)
        if sw.formation == "random":
            side = sw.spacing * np.cbrt(sw.count / sw.layers) * 1.5
            pts, tries = [], 0
            while len(pts) < sw.count and tries < 100000:
                tries += 1
                c = rng.uniform(-side, side, 3) * [1, 1, 0.2 * sw.layers]
                if all(np.linalg.norm(c - q) >= 0.75 * sw.spacing for q in pts):
                    pts.append(c)
            return np.asarray(pts) + sw.centre
        per_layer = int(np.ceil(sw.count / sw.layers))
        cols = int(np.ceil(np.sqrt(per_layer)))
        idx = np.arange(sw.count)
        layer, k = idx // per_layer, idx % per_layer
        x, y = (k % cols) - (cols - 1) / 2, (k // cols) - (int(np.ceil(per_layer / cols)) - 1) / 2
        z = layer - (sw.layers - 1) / 2
        a = np.deg2rad(sw.formation_yaw)
        x, y = x * np.cos(a) - y * np.sin(a), x * np.sin(a) + y * np.cos(a)
        return np.column_stack([x, y, z]) * sw.spacing + sw.centre


def _with_tracker(params: SwarmParams, spec: SimScenarioSpec, channel: ChannelParams) -> SwarmParams:
    """The change test's prediction (``ChangeParams.predict``) with the tracker the scenario's
    MAVs fly (their limits and the physics rate) and the latency of their states, whatever the
    parameters said."""
    esc = params.escape
    if esc is None or esc.change is None or esc.change.predict is None:
        return params
    lim = spec.swarm.limits
    tracker = ResponseParams(v_max=lim.v_max, a_max=lim.a_max, j_max=lim.j_max, lag=lim.lag, k_p=lim.k_p,
                             k_d=lim.k_d, rate=spec.rates.physics,
                             latency=channel.lag_steps(1.0 / spec.rates.control))
    return replace(params, escape=replace(esc, change=replace(esc.change, predict=tracker)))


def builtin_scenarios() -> list[str]:
    """Names of the built-in simulation scenarios."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml"))


def parse(data: Any, source: Path | None = None) -> SimScenario:
    """Validate a scenario mapping; errors name ``source`` and the key."""
    label = str(source) if source is not None else "scenario"
    try:
        spec = SimScenarioSpec.model_validate(data)
        params_path = Path(spec.params)
        if spec.params in SwarmParams.presets():
            base = SwarmParams.preset(spec.params)
        else:
            from sim.config import load_swarm_params

            if not params_path.is_absolute() and source is not None:
                params_path = source.parent / params_path
            base = load_swarm_params(params_path)
        params = SwarmParams.from_dict(spec.params_override, base=base) if spec.params_override else base
        bursts = tuple((b.start, b.end) for b in spec.faults.loss_bursts)
        channel = ChannelParams(latency=spec.comm.latency, loss=spec.comm.loss, range=spec.comm.range,
                                bursts=bursts)
        params = _with_tracker(params, spec, channel)
    except ValidationError as exc:
        raise ValueError(f"{label}: {format_error(exc)}") from None
    except ValueError as exc:
        raise ValueError(f"{label}: {exc}") from None
    return SimScenario(spec=spec, params=params, channel=channel, source=source)


def load_sim_scenario(name_or_path: str | Path) -> SimScenario:
    """A built-in simulation scenario by name, or a scenario YAML file."""
    p = builtin_or_file(name_or_path, BUILTIN_DIR, builtin_scenarios(), "simulation scenario")
    data = read_mapping(p, "scenario")
    return parse(data, p)
