"""Typed, frozen parameter objects of the swarm controller, and the thesis' parameter tables.

Field names are the thesis' symbols (Novák 2020, chapters 2 and 4). Units: metres,
seconds; the forces are dimensionless (mass 1), so gains carry the units that make
them so (k_1C in m^-2, k_2S in m^(1/2), k_A in s/m). Presets hold Tables 2.1, 2.2,
4.1, 4.2, B.1-B.7, C.1 and C.2 as transcribed in ``reference/thesis_tables.md``;
cells that the thesis' text garbled take the value of the same symbol in the
closest legible table, and each such cell is listed in the preset's ``notes``.

This module does no I/O: ``to_dict``/``from_dict`` are the seam that the YAML
loader of ``sim.config`` uses.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any


def _check_positive(obj: Any, *names: str) -> None:
    """Raise ValueError naming the first field of ``names`` that is not in R+."""
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{type(obj).__name__}.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class CohesionParams:
    """Cohesion force parameters, equations (2.3)-(2.6)."""

    d_min: float  # m, below it no attraction
    d_c: float  # m, end of the quadratic part
    k_1c: float  # m^-2, gain of the quadratic part
    k_2c: float  # 1, gain of the logarithmic part
    k_3c: float = 1.0  # m^-1
    l: float = 1.0  # m, subtracted from the distance (2.5)  # noqa: E741

    def __post_init__(self) -> None:
        _check_positive(self, "d_min", "d_c", "k_1c", "k_2c", "k_3c", "l")
        if self.d_min >= self.d_c:
            raise ValueError(f"CohesionParams.d_min ({self.d_min}) must be below d_c ({self.d_c})")


@dataclass(frozen=True)
class SeparationParams:
    """Separation force parameters, equations (2.10)-(2.13)."""

    d_max: float  # m, beyond it no repulsion
    d_s: float  # m, end of the quadratic part
    k_1s: float  # m^-2, gain of the quadratic part
    k_2s: float  # m^(1/2), gain of the inverse-square-root part
    l: float = 1.0  # m  # noqa: E741
    l_min: float = 1e-4  # m, floor of the shifted distance (2.12)

    def __post_init__(self) -> None:
        _check_positive(self, "d_max", "d_s", "k_1s", "k_2s", "l", "l_min")
        if self.d_s >= self.d_max:
            raise ValueError(f"SeparationParams.d_s ({self.d_s}) must be below d_max ({self.d_max})")


@dataclass(frozen=True)
class ObstacleParams:
    """Obstacle repulsive and orthogonal force parameters, equations (2.17)-(2.25).

    ``slide_escape`` > 0 goes beyond the thesis. Within r_O of an obstacle both of its
    forces reach k / sqrt(l_min) (2.19), and the orthogonal one (2.22) carries the agent
    along the obstacle wherever its velocity points. An agent that fled along a predator's
    path into a wall slides on along that path, and a predator faster than it catches it
    there (the one loss of ``obstacles-uvdar-house`` in 50 model seeds). With
    ``slide_escape`` an Active agent slides, for the obstacle points within r_O, along
    ``v + slide_escape F_E`` projected on the obstacle in place of ``v`` (2.21): the velocity
    its Escape force (4.1) would give it within ``slide_escape`` seconds, off the predator's
    path. Elsewhere, and at 0, the thesis' (2.21) exactly.
    """

    k_o1: float  # m^(1/2), repulsive gain
    k_o2: float  # m^(1/2), orthogonal gain
    r_o: float  # m, subtracted from the distance (2.19)
    d_o_max: float  # m, beyond it no force
    l_min: float = 1e-4  # m
    slide_escape: float = 0.0  # s, beyond the thesis (above); 0: the thesis

    def __post_init__(self) -> None:
        _check_positive(self, "k_o1", "k_o2", "r_o", "d_o_max", "l_min")
        value = self.slide_escape
        if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)
                                           and value >= 0):
            raise ValueError(f"ObstacleParams.slide_escape must be a non-negative number of seconds, "
                             f"got {self.slide_escape!r}")


@dataclass(frozen=True)
class EscapeForceParams:
    """Escape force parameters, equations (4.1)-(4.3)."""

    k_e: float  # m^(1/2)
    d_e2: float  # m, beyond it no force
    l: float = 1.0  # m  # noqa: E741
    l_min: float = 1e-4  # m
    min_gain: float | None = None  # m/s^2, EscapeParams.min_gain (beyond the thesis)

    def __post_init__(self) -> None:
        _check_positive(self, "k_e", "d_e2", "l", "l_min")
        if self.min_gain is not None:
            _check_positive(self, "min_gain")


@dataclass(frozen=True)
class FollowingParams:
    """Following force parameters, equations (4.5)-(4.6)."""

    k_f: float  # 1
    d_f: float  # 1, offset inside the logarithm
    k_v: float = 1.0  # s/m

    def __post_init__(self) -> None:
        _check_positive(self, "k_f", "d_f", "k_v")


class StartleReference(str, Enum):
    """What a Passive agent reads its neighbours' startle against (``FountainParams.against``):
    the flock's velocity, as the agent knows it when it reads the escape."""

    DRIFT = "drift"  # its own velocity low-passed over FountainParams.drift_tau: the flock's drift
    FLOCK = "flock"  # its own velocity at the read: the drift plus the flock's breathing near hover
    GROUND = "ground"  # nothing: the neighbours' own move


class PassiveTrigger(str, Enum):
    """What makes an agent without communication switch to Passive mode (section 4.4.2)."""

    VELOCITY = "velocity"  # a neighbour's velocity variance delta (4.8) above delta_TH
    LED_CODE = "led_code"  # a neighbour shows the active-mode blink code f_AM
    CHANGE = "change"  # beyond the thesis: the change test of ChangeParams alone


@dataclass(frozen=True)
class ResponseParams:
    """How a MAV's position tracker answers a decision (``controller.vehicle``): its limits,
    lag and feedback gains and the rate it runs at, the same for every MAV of a swarm, and the
    latency of the states the agent receives. The defaults are the thesis' MPC tracker as
    ``sim.scenario.LimitsSpec`` models it (50 Hz) and states a control step late; the
    simulator puts in the limits, rate and latency of the scenario it flies."""

    v_max: float = 2.0  # m/s
    a_max: float = 3.0  # m/s^2
    j_max: float = 20.0  # m/s^3
    lag: float = 0.15  # s, first-order lag of the acceleration
    k_p: float = 2.0  # 1/s^2, position feedback
    k_d: float = 2.8  # 1/s, velocity feedback
    rate: float = 50.0  # Hz, the tracker's update rate
    # control steps a neighbour's state takes to arrive (states sharing's latency): the
    # neighbours decided on states as old again
    latency: int = 1

    def __post_init__(self) -> None:
        _check_positive(self, "v_max", "a_max", "j_max", "lag", "rate")
        if not (isinstance(self.latency, int) and self.latency >= 1):
            raise ValueError(f"ResponseParams.latency must be a whole number of steps >= 1, "
                             f"got {self.latency!r}")
        for name in ("k_p", "k_d"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"ResponseParams.{name} must be non-negative, got {getattr(self, name)}")


@dataclass(frozen=True)
class ChangeParams:
    """Beyond the thesis: a CUSUM change test (Page 1954) on each neighbour's acceleration
    relative to the agent's own, which reads an escape from smooth motion (``controller.change``).

    (4.8) compares two consecutive velocities: a neighbour that accelerates smoothly away from
    a predator never changes its velocity by delta_TH in one control step, and filtered
    velocities smooth the change further. An escape is instead a sudden, sustained change of
    the neighbour's acceleration that the agent itself does not share: a step in the Escape
    force (4.1) or the Following force (4.5), where Boids' forces vary smoothly with the
    neighbours' positions and a manoeuvre of the whole swarm (a route's turn) moves every
    member alike. Per neighbour, with ``u`` its velocity relative to the agent and
    ``a = du/dt`` its relative acceleration:

        e_k = |a_k - abar_{k-1}|                    deviation from the recent mean
        g_k = max(0, g_{k-1} + (e_k - drift) dt)    one-sided CUSUM, m/s
        abar_k = abar_{k-1} + (a_k - abar_{k-1}) dt / memory

    and the neighbour reveals an escape when ``g_k > threshold``. ``drift`` is the deviation
    that smooth flocking and sensing noise reach; ``threshold`` the velocity that a larger
    deviation must accumulate (detection after about ``threshold / (step - drift)`` s for a
    step of the relative acceleration). The defaults suit exact velocities; UVDAR's filtered
    velocities need a larger drift (the shipped UVDAR scenarios say theirs).

    With ``predict`` the deviation is instead from what the neighbour would do if it flew
    Boids in Normal mode, the likelihood-ratio idea of model-based fault detection
    (Willsky 1976; Basseville and Nikiforov 1993): from the states the agent sees it computes
    the neighbour's Normal-mode Total force (Cohesion, Separation, Alignment, and the
    Migration term of a route), runs the neighbour's position tracker on it for a control
    period (``ResponseParams``, ``controller.vehicle.respond``) and compares the velocity this
    predicts with the one the neighbour shows next:

        e_k = |v_k - v_hat_k| / dt                  v_hat_k: the predicted velocity

    The deviation from the recent mean reads breathing of the flock (its accelerations
    turning over a few seconds), a neighbour crossing r_B and a neighbour reaching its speed
    limit as deviations of 0.2-0.4 m/s^2, as large as an escape's first steps at d_E1; the
    prediction knows all three, and leaves the escape force, the Following force and Passive
    mode's gains (which the neighbour flies and the prediction does not) as the deviation.
    What it does not know (neighbours of the neighbour the agent does not see, obstacles,
    sensing noise) stays in ``drift``; ``memory`` is then that of the residual's mean (see
    ``controller.change.predicted_step``, ``docs/controller.md``), and ``smoothing`` is unused.
    The shipped states-sharing scenarios fly it with drift 0.2 m/s^2 and threshold 0.01 m/s
    (``benchmarks/bench_escape.py``).
    """

    drift: float = 0.3  # m/s^2, CUSUM reference value
    threshold: float = 0.02  # m/s, CUSUM decision interval h
    memory: float = 0.5  # s, time constant of the mean relative acceleration
    smoothing: float = 0.0  # s, time constant of an exponential smoothing of u; 0: none
    # Beyond the mean: the deviation from the Boids prediction (ResponseParams). None: from the
    # recent mean relative acceleration.
    predict: ResponseParams | None = None

    def __post_init__(self) -> None:
        _check_positive(self, "drift", "threshold", "memory")
        if not (isinstance(self.smoothing, (int, float)) and math.isfinite(self.smoothing)
                and self.smoothing >= 0):
            raise ValueError(f"ChangeParams.smoothing must be a non-negative number of seconds, "
                             f"got {self.smoothing!r}")


@dataclass(frozen=True)
class LateralParams:
    """Beyond the thesis: an escape direction that leaves the predator's path
    (``controller.evasion``).

    The Escape force (4.1) points straight away from the predator: ahead of a faster predator
    that is along the predator's own path, where it runs the agent down. With the predator's
    velocity ``v_P`` (a constant-velocity Kalman filter of the positions the escape uses) the
    agent takes, among the directions in the plane of ``v_P`` and its own offset from the
    predator's line, the one whose straight-line encounter at ``prey_speed`` against
    ``v_P`` has the largest closest approach: for a prey on the line this is Weihs and Webb's
    (1984) optimum ``cos alpha = U / V`` from the predator's heading, for one beside it more
    lateral, for one behind a receding predator (4.1) itself. The side is that of the local
    group's centroid (own offset from the line and the mean offset of the neighbours within
    r_B, weighted alike), so that a MAV near the line joins its neighbours. The gain (4.2)
    is unchanged: only the direction of (4.1) turns.

    With ``commit_margin`` an Active agent keeps the side it has taken for as long as it stays
    Active, unless it finds itself more than ``commit_margin`` beyond the predator's line on
    the other side (or the predator turns by more than 60 degrees). Without it the side is
    chosen afresh at every step: near the line the neighbours' mean offset decides, and as
    the k nearest neighbours change from step to step a MAV on the line can swing from one
    side to the other and never leave it. Prey commit to a side as well: fish keep the turn
    direction of their escape response once it starts (Domenici and Blake 1997).
    """

    prey_speed: float = 2.0  # m/s, the agent's escape speed U (the MPC tracker's v_max)
    min_speed: float = 0.5  # m/s, a slower predator estimate keeps (4.1)
    position_std: float = 0.5  # m, the filter's measurement noise of a predator position
    accel_std: float = 1.0  # m/s^2, the filter's process noise (predator manoeuvres)
    velocity_std: float = 1.0  # m/s, the estimate is used once its std is below this
    hold: float = 3.0  # s, the track is dropped after this long without a position
    commit_margin: float | None = None  # m; None: the side is chosen afresh at every step

    def __post_init__(self) -> None:
        _check_positive(self, "prey_speed", "min_speed", "position_std", "accel_std",
                        "velocity_std", "hold")
        if self.commit_margin is not None and not self.commit_margin >= 0.0:
            raise ValueError(f"commit_margin must be non-negative or None, got {self.commit_margin}")


@dataclass(frozen=True)
class AlarmParams:
    """Beyond the thesis: a Passive agent flees from the predator it infers from the escape it
    read (``controller.evasion.Alarm``).

    Without communication a Passive agent knows neither where the predator is nor where it
    flies, and the Following force (4.5) takes it along with the Active neighbours, often
    into the predator's path, where the faster predator runs it down. What it knows is where
    the escape came from: the neighbours that showed it (their velocity variance (4.8), the
    change test or the active-mode LED code). It infers a predator on the line from there to
    the centroid of the group it sees (where a predator hunting the group flies), ``lead`` m
    before those neighbours at the moment it reads the escape and flying at ``speed``; it is
    never drawn before them, and once abeam of the agent it stays abeam. The agent flees from
    it with the Escape force (4.1)-(4.2), in the lateral escape's direction where the preset
    has one, for as long as it stays Passive, and its Following force is scaled by
    ``following``. The effect is the flash expansion of fish schools: the group parts round
    the line along which the escape spread, before the predator arrives.
    """

    lead: float = 5.0  # m, how far before the neighbours that showed the escape the predator is
    speed: float = 3.0  # m/s, the inferred predator's speed
    following: float = 1.0  # 1, the share of the Following force (4.5) that is kept

    def __post_init__(self) -> None:
        for name in ("lead", "speed", "following"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"AlarmParams.{name} must be non-negative, got {getattr(self, name)}")


@dataclass(frozen=True)
class FountainParams:
    """Beyond the thesis: the group parts round the predator's line and holds apart while the
    predator passes, then closes again (``controller.evasion.Fountain``): the fountain effect
    of fish schools (Pitcher and Wyche 1983).

    A predator that hunts a group flies at its centroid, and where one MAV sees it and no
    message spreads its position, the others know only that it comes: the Following force
    (4.5) takes them along with the MAV that flees, down the predator's path, where the
    faster predator runs them down (Tables 5.8, A.2). Here an Active agent draws the line
    from the predator to the centroid of the group it sees and flies across it, on its own
    side, to ``offset`` m off it, with a velocity target (``speed``, reached at ``gain``): a
    startle its neighbours see (along the line it holds the velocity it had). A Passive agent
    remembers where the neighbours that showed it the escape were when it read it, and the
    flock's velocity then (``against``: its own velocity low-passed over ``drift_tau`` s, the
    drift without the flock's breathing near hover, which the agent that saw the predator does
    not share); once they have moved more than ``cue`` m relative to the
    flock and move faster than ``cue_speed`` relative to it, their velocity is across the
    line, which passes through the centroid the agent sees then, and the agent flies to
    ``offset`` m off it on its own side (until then it holds the flock's velocity: the
    Following force would take it along with the startle). It reads the direction again at
    every step while they keep that speed, for ``window`` s after the escape was shown (the
    startle's time), as the mean of the readings: UVDAR's range estimates lag its bearings by a
    few tenths of a second and scatter, so that one reading of a neighbour's move is tilted by
    tens of degrees, and after the startle the readings that pass ``cue_speed`` are those of
    the scatter alone. Every agent keeps the nearest MAV it sees across the line within
    ``link`` (closing in towards the line where it is farther), so that the two halves stay
    one group of r_B-linked MAVs:
    ``offset`` is under r_B / 2, ``link`` under r_B. After the escape (no neighbour shows the
    active-mode LED code, with the LED-code trigger) a Passive agent returns to ``rejoin`` m
    off the line at ``rejoin_speed`` and flocks again (the code missing from a few frames, a
    neighbour lost for a moment, is not the end: the escape counts as shown for ``hold`` s
    after the code was last read): the halves close behind the predator
    without the run-in that the Passive Cohesion would give them from 2 ``offset`` apart (an
    Active agent whose Active mode ends returns so too, where its Cohesion would run it into
    its group, and near misses there kick MAVs out of each other's view). Back
    there its escape is over and it turns Normal (else Tmr's t_esc, 30 s, would keep it
    Passive, the Following force (4.5) taking it and the other Passive agents along at up to
    their top speed, away from the MAV that saw the predator, long Normal again).
    While an agent flies the line this term is its Escape force and sets its Total force
    across the line, and for an Active agent along it too (the flocking terms act on the rest;
    Separation, braking and the obstacle force as ever); elsewhere (4.1)-(4.2) or the lateral
    escape.
    """

    offset: float = 4.8  # m, how far off the predator's line each agent flies
    speed: float = 2.0  # m/s, the velocity target across the line
    gain: float = 3.0  # 1/s, acceleration per m/s of velocity error across the line
    cue: float = 1.0  # m, the showing neighbours' move relative to the flock read as their startle
    cue_speed: float = 1.4  # m/s, and their speed relative to it
    link: float = 9.5  # m, the nearest MAV across the line is kept within this
    rejoin: float = 2.5  # m, off the line, where a Passive agent flocks again after the escape
    rejoin_speed: float = 0.5  # m/s, the velocity target towards the line
    window: float = 3.0  # s, after the escape was shown, how long the startle is read
    hold: float = 1.0  # s, the escape counts as shown for this long after the code was last read
    against: StartleReference = StartleReference.DRIFT  # what the startle is read against
    drift_tau: float = 3.0  # s, the low-pass time constant of the own velocity (against="drift")

    def __post_init__(self) -> None:
        _check_positive(self, "offset", "speed", "gain", "cue", "cue_speed", "link", "rejoin", "rejoin_speed",
                        "window", "hold", "drift_tau")
        try:
            object.__setattr__(self, "against", StartleReference(self.against))
        except ValueError:
            choices = ", ".join(r.value for r in StartleReference)
            raise ValueError(f"FountainParams.against must be one of {choices}, got {self.against!r}") \
                from None


@dataclass(frozen=True)
class EscapeParams:
    """Escape behaviour parameters (chapter 4): force gains and mode transitions."""

    k_e: float  # m^(1/2), escape force gain (4.2)
    d_e1: float  # m, a predator closer than this makes the agent Active (4.4.1)
    d_e2: float  # m, escape force range (4.2); Active ends beyond it (4.4.3)
    t_nd: float  # s, Active ends after this long without detection (4.4.3)
    t_esc: float  # s, Passive ends after this long (4.4.3)
    delta_th: float | None = None  # 1, threshold of (4.8); None where the LED code is used
    passive_trigger: PassiveTrigger = PassiveTrigger.VELOCITY
    # m/s; beyond the thesis: (4.8) is ill-conditioned near hover (any jitter of a still MAV
    # gives delta ~ 1), so a neighbour counts only when it moves faster than this in one of
    # the two steps. 0 is the thesis' test exactly.
    delta_min_speed: float = 0.0
    # Beyond the thesis: the change test (ChangeParams), read besides passive_trigger (with
    # passive_trigger 'change', alone). None: the thesis' trigger only.
    change: ChangeParams | None = None
    # Beyond the thesis: the escape direction of LateralParams. None: (4.1), away from the predator.
    lateral: LateralParams | None = None
    # Beyond the thesis: Passive agents flee from the predator they infer (AlarmParams). None:
    # the thesis' Passive mode.
    alarm: AlarmParams | None = None
    # Beyond the thesis: the group parts round the predator's line (FountainParams). None: the
    # Escape force (4.1)-(4.2) for Active agents, the thesis' Passive mode.
    fountain: FountainParams | None = None
    # m; beyond the thesis: an agent that sees the predator within d_E2 turns Active as well
    # when the predator is within this distance of a neighbour it localises within r_B (it
    # stands guard for its group; controller.evasion.guarding). Where one MAV sees the
    # predator and it is the one farthest from it, (4.4.1) alone makes it Active when the
    # predator is already among the others (Tables 5.7, A.1). None: (4.4.1) only.
    guard: float | None = None
    # m/s^2; beyond the thesis: the gain epsilon_p of the Escape force (4.2) is at least this
    # within d_E2. (4.2) falls to zero towards d_E2, so that an agent Active at 8-15 m from the
    # predator (by the guard, or by a message) barely moves: 0.6 m/s^2 at 8 m, 0.15 at 13 m (k_E 5).
    # None: (4.2).
    min_gain: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "passive_trigger", PassiveTrigger(self.passive_trigger))
        if self.passive_trigger is PassiveTrigger.CHANGE and self.change is None:
            raise ValueError("EscapeParams.change is required when passive_trigger is 'change'")
        if not self.delta_min_speed >= 0:
            raise ValueError("EscapeParams.delta_min_speed must be non-negative")
        _check_positive(self, "k_e", "d_e1", "d_e2", "t_nd", "t_esc")
        if self.delta_th is not None:
            _check_positive(self, "delta_th")
        if self.guard is not None:
            _check_positive(self, "guard")
        if self.min_gain is not None:
            _check_positive(self, "min_gain")
        if self.passive_trigger is PassiveTrigger.VELOCITY and self.delta_th is None:
            raise ValueError("EscapeParams.delta_th is required when passive_trigger is 'velocity'")

    @property
    def force(self) -> EscapeForceParams:
        """The parameters of the Escape force (4.1)-(4.3)."""
        return EscapeForceParams(k_e=self.k_e, d_e2=self.d_e2, min_gain=self.min_gain)


@dataclass(frozen=True)
class BrakingParams:
    """Beyond the thesis: a braking term after the velocity-alignment friction of Vasarhelyi
    et al. (Science Robotics 3(20), 2018, eqs. 3-5), on the closing speed only. A neighbour
    approached faster than the braking curve ``D(d - r_0, a, p)`` allows at distance ``d``
    is pushed away along the line of sight by ``gain`` times the excess speed. The thesis'
    Separation (2.10)-(2.13) grows with nearness alone and cannot stop two MAVs closing
    head-on at top speed; this term does, from where braking at ``a`` must begin.

    With ``obstacle_yield`` the obstacle force (2.25) gives way to such a neighbour: an agent
    already moving away from the obstacle (its velocity along F_O) loses the part of F_O towards
    each neighbour it closes on faster than the curve allows. Within r_O (2.19) floors F_O at
    tens of m/s^2, which saturates the vehicle and drowns the braking term and Separation: in
    ``obstacles-uvdar-forest`` a tree 1.6 m behind one MAV threw it into another at 2.4 m/s
    (0.45 m apart). An agent moving towards the obstacle keeps all of F_O (the obstacle's
    priority); ``obstacle_yield: false`` is the braking term alone."""

    r_0: float = 1.0  # m, distance at which no closing speed is allowed
    a: float = 1.0  # m/s^2, deceleration of the braking curve
    p: float = 2.0  # 1/s, gain of the curve's linear part near r_0
    gain: float = 1.0  # 1/s, acceleration per m/s of excess closing speed
    obstacle_yield: bool = True  # the obstacle force gives way to a neighbour closed on too fast

    def __post_init__(self) -> None:
        _check_positive(self, "r_0", "a", "p", "gain")
        if not isinstance(self.obstacle_yield, bool):
            raise ValueError(f"BrakingParams.obstacle_yield must be true or false, "
                             f"got {self.obstacle_yield!r}")


@dataclass(frozen=True)
class NeighbourhoodParams:
    """Beyond the thesis: a neighbourhood whose strength does not grow with the swarm.

    Section 2.1 counts every neighbour within r_B, and the Separation force (2.10) sums over
    them while Cohesion (2.3) and Alignment (2.16) average: in a large swarm a MAV has tens of
    neighbours within r_B whose mean Cohesion pulls it towards the local centre, and the
    swarm's spacing shrinks as it grows. Here only the ``k`` nearest of those within r_B count
    (a topological neighbourhood: starlings interact with 6-7 neighbours whatever the
    density, Ballerini et al., PNAS 105(4), 2008), and with ``mean_separation`` the Separation
    sum (2.10) is divided by the number of neighbours that repel (those within d_max), so that
    its strength does not grow with their number either. Every term of the controller (the
    forces, the escape triggers (4.8) and the change test, the lateral escape's group) sees the
    same neighbours.
    """

    k: int = 7  # nearest neighbours within r_B that count
    mean_separation: bool = True  # (2.10) over the repelling neighbours divided by their number

    def __post_init__(self) -> None:
        if not (isinstance(self.k, int) and self.k >= 1):
            raise ValueError(f"NeighbourhoodParams.k must be a positive integer, got {self.k!r}")


@dataclass(frozen=True)
class LevelParams:
    """Beyond the thesis: level flight. Every term but the obstacle force acts in the
    horizontal plane, and each MAV holds the altitude it flew at on its first control step
    with a spring and a damper, ``a_z = k_z (z_0 - z) - c_z v_z`` (plus the obstacle force's
    vertical part). The UV fisheyes image nothing more than ~50 deg above or below the horizon:
    a swarm that drifts in altitude in 3D Boids hides its MAVs from each other; the thesis'
    UVDAR swarms flew level too."""

    k_z: float = 1.0  # 1/s^2, altitude error to vertical acceleration
    c_z: float = 2.0  # 1/s, vertical speed to vertical deceleration

    def __post_init__(self) -> None:
        _check_positive(self, "k_z", "c_z")


@dataclass(frozen=True)
class ModeParams:
    """Cohesion and Separation parameters of one escape mode (Tables 4.1, 4.2)."""

    cohesion: CohesionParams
    separation: SeparationParams


@dataclass(frozen=True)
class SwarmParams:
    """The full parameter set of one agent's controller (one thesis table)."""

    r_b: float  # m, neighbourhood radius (section 2.1)
    normal: ModeParams
    passive: ModeParams | None = None  # None for Boids without escape behaviour
    alignment_k_a: float = 0.1  # s/m, (2.16)
    obstacle: ObstacleParams | None = None  # None where the table lists none
    escape: EscapeParams | None = None  # None for Boids without escape behaviour
    following: FollowingParams | None = None
    braking: BrakingParams | None = None  # beyond the thesis; None: the thesis' forces only
    # beyond the thesis; None: every neighbour within r_B, Separation summed (section 2.1, (2.10))
    neighbourhood: NeighbourhoodParams | None = None
    level: LevelParams | None = None  # beyond the thesis; None: Boids in 3D (section 2)
    name: str = ""
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        _check_positive(self, "r_b")
        if not math.isfinite(self.alignment_k_a):
            raise ValueError(f"SwarmParams.alignment_k_a must be finite, got {self.alignment_k_a!r}")
        if self.escape is not None and (self.passive is None or self.following is None):
            raise ValueError("SwarmParams with escape behaviour need 'passive' and 'following'")

    @property
    def has_escape(self) -> bool:
        """Whether the escape behaviour of chapter 4 is on (False for Boids alone)."""
        return self.escape is not None

    @staticmethod
    def presets() -> list[str]:
        """Names of the built-in parameter tables."""
        return list(_PRESETS)

    @staticmethod
    def preset(name: str) -> SwarmParams:
        """The parameter set of a thesis table, e.g. ``"gazebo-4-uvdar"`` (Table B.3)."""
        try:
            return _PRESETS[name]
        except KeyError:
            raise ValueError(
                f"unknown parameter preset {name!r}; known: {', '.join(_PRESETS)}"
            ) from None

    def to_dict(self) -> dict[str, Any]:
        """A plain nested dict (YAML-ready) of every field."""
        out = dataclasses.asdict(self)
        out["notes"] = list(self.notes)
        if self.escape is not None:
            out["escape"]["passive_trigger"] = self.escape.passive_trigger.value
        return out

    @staticmethod
    def from_dict(data: dict[str, Any], base: SwarmParams | None = None) -> SwarmParams:
        """Build from a nested dict; keys absent from ``data`` come from ``base``.

        An unknown key raises ValueError naming its dotted path.
        """
        start = base.to_dict() if base is not None else {}
        merged = _merge(start, data, "")
        return _build(SwarmParams, merged, "")


_NESTED: dict[tuple[type, str], type] = {
    (SwarmParams, "normal"): ModeParams,
    (SwarmParams, "passive"): ModeParams,
    (SwarmParams, "obstacle"): ObstacleParams,
    (SwarmParams, "escape"): EscapeParams,
    (SwarmParams, "following"): FollowingParams,
    (SwarmParams, "braking"): BrakingParams,
    (SwarmParams, "neighbourhood"): NeighbourhoodParams,
    (SwarmParams, "level"): LevelParams,
    (EscapeParams, "change"): ChangeParams,
    (ChangeParams, "predict"): ResponseParams,
    (EscapeParams, "lateral"): LateralParams,
    (EscapeParams, "alarm"): AlarmParams,
    (EscapeParams, "fountain"): FountainParams,
    (ModeParams, "cohesion"): CohesionParams,
    (ModeParams, "separation"): SeparationParams,
}


def _merge(base: dict[str, Any], over: dict[str, Any], path: str) -> dict[str, Any]:
    if not isinstance(over, dict):
        raise ValueError(f"{path or 'parameters'} must be a mapping, got {type(over).__name__}")
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value, f"{path}{key}.")
        else:
            out[key] = value
    return out


def _build(cls: type, data: dict[str, Any], path: str) -> Any:
    if not isinstance(data, dict):
        raise ValueError(f"{path.rstrip('.') or 'parameters'} must be a mapping")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"unknown parameter key '{path}{unknown[0]}'")
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        sub = _NESTED.get((cls, key))
        if sub is not None and value is not None:
            value = _build(sub, value, f"{path}{key}.")
        elif key == "notes":
            value = tuple(value)
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ValueError(f"{path.rstrip('.') or 'parameters'}: {exc}") from None


# --- the thesis' tables ----------------------------------------------------------------

_NORMAL = ModeParams(
    CohesionParams(d_min=4.0, d_c=6.0, k_1c=0.1, k_2c=1.0),  # Table 2.1
    SeparationParams(d_max=4.0, d_s=2.0, k_1s=0.075, k_2s=1.45),  # Table 2.2
)
_PASSIVE_STATES = ModeParams(  # B.2 passive columns
    CohesionParams(d_min=4.0, d_c=6.0, k_1c=0.1, k_2c=0.42),
    SeparationParams(d_max=4.0, d_s=2.0, k_1s=0.075, k_2s=1.45),
)
_PASSIVE_UVDAR = ModeParams(  # Tables 4.1, 4.2 (= B.3 passive columns)
    CohesionParams(d_min=3.5, d_c=5.5, k_1c=0.2, k_2c=1.5),
    SeparationParams(d_max=3.5, d_s=1.5, k_1s=0.175, k_2s=1.95),
)


def _obstacle(k: float, r_o: float = 1.5, d_o_max: float = 6.0) -> ObstacleParams:
    return ObstacleParams(k_o1=k, k_o2=k, r_o=r_o, d_o_max=d_o_max)


def _velocity_escape(k_e: float, d_e2: float, t_nd: float = 3.0) -> EscapeParams:
    return EscapeParams(k_e=k_e, d_e1=10.0, d_e2=d_e2, t_nd=t_nd, t_esc=30.0, delta_th=0.75)


def _led_escape(k_e: float, d_e1: float, d_e2: float, t_nd: float, t_esc: float) -> EscapeParams:
    return EscapeParams(
        k_e=k_e, d_e1=d_e1, d_e2=d_e2, t_nd=t_nd, t_esc=t_esc,
        passive_trigger=PassiveTrigger.LED_CODE,
    )


_PRESETS: dict[str, SwarmParams] = {
    p.name: p
    for p in (
        SwarmParams(
            name="thesis-2.1-2.2", r_b=10.0, normal=_NORMAL, obstacle=_obstacle(4.0),
            notes=("Tables 2.1, 2.2; k_A from (2.16); obstacle values from Figures 2.10, 2.11;",
                   "r_B is not given in chapter 2: 10 m as in Table B.3"),
        ),
        SwarmParams(
            name="thesis-4.1-4.2", r_b=10.0, normal=_NORMAL, passive=_PASSIVE_UVDAR,
            obstacle=_obstacle(4.0),
            escape=_led_escape(k_e=7.0, d_e1=10.0, d_e2=15.0, t_nd=2.0, t_esc=30.0),
            following=FollowingParams(k_f=3.0, d_f=1.0),
            notes=("Tables 4.1, 4.2; k_E, d_E2 from Figure 4.3, k_F, d_F from Figure 4.5,",
                   "d_E1 from section 4.1; r_B, t_nd, t_ESC and obstacles as in Table B.3"),
        ),
        SwarmParams(
            name="matlab-50", r_b=15.0, normal=_NORMAL, passive=_PASSIVE_STATES,
            obstacle=_obstacle(4.0), escape=_velocity_escape(k_e=7.0, d_e2=10.0),
            following=FollowingParams(k_f=1.0, d_f=1.0),
            notes=("Table B.1; illegible cells d_min^P=4, d_C^P=6, k_2C^P=0.42, delta_TH=0.75",
                   "taken from Table B.2"),
        ),
        SwarmParams(
            # sim tune examples/tune-matlab-50.yaml: 10 generations of 8 candidates
            name="matlab-50-tuned", r_b=15.0,
            normal=ModeParams(_NORMAL.cohesion, replace(_NORMAL.separation, k_2s=1.7584)),
            passive=ModeParams(_PASSIVE_STATES.cohesion, replace(_PASSIVE_STATES.separation, k_2s=3.2168)),
            obstacle=_obstacle(4.0), escape=_velocity_escape(k_e=7.0, d_e2=10.0),
            following=FollowingParams(k_f=1.0, d_f=1.0),
            braking=BrakingParams(r_0=2.609, a=1.7339, p=2.0, gain=2.3591),
            neighbourhood=NeighbourhoodParams(k=7),
            notes=("Beyond the thesis: Table B.1 (matlab-50) with the topological neighbourhood and",
                   "the braking term; k, k_2S (both modes) and the braking curve tuned by CMA-ES",
                   "(sim tune)"),
        ),
        SwarmParams(
            # sim tune examples/tune-swarm-states.yaml: 8 generations of 8 candidates, each flown
            # over two seeds of swarm-100-states (docs/simulation.md)
            name="swarm-states", r_b=15.0, alignment_k_a=0.0987,
            normal=ModeParams(CohesionParams(d_min=4.0, d_c=6.0, k_1c=0.021, k_2c=1.0),
                              SeparationParams(d_max=4.0, d_s=2.0, k_1s=0.075, k_2s=1.069)),
            passive=ModeParams(CohesionParams(d_min=4.0, d_c=6.0, k_1c=0.1, k_2c=0.42),
                               SeparationParams(d_max=4.0, d_s=2.0, k_1s=0.075, k_2s=0.6293)),
            # the escape's side committed (LateralParams.commit_margin), as in swarm-uvdar-level
            obstacle=_obstacle(4.0), escape=replace(_velocity_escape(k_e=7.0, d_e2=10.0), delta_min_speed=0.2,
                                                     lateral=LateralParams(commit_margin=1.0)),
            following=FollowingParams(k_f=1.0, d_f=1.0),
            braking=BrakingParams(r_0=2.9593, a=1.3364, p=2.0, gain=0.9106),
            neighbourhood=NeighbourhoodParams(k=8),
            notes=("Beyond the thesis, for swarms of 100-1,000 MAVs: Table B.1 (matlab-50) with the",
                   "topological neighbourhood, the braking term and the lateral escape; k, k_A, k_1C,",
                   "k_2S (both modes) and the braking curve tuned by CMA-ES (sim tune); the escape's",
                   "side committed"),
        ),
        SwarmParams(
            # sim tune examples/tune-swarm-uvdar.yaml (examples/swarm-100-uvdar-3d.yaml: Boids in
            # 3D, three fisheyes): 8 generations of 8 candidates, two seeds each; of its
            # candidates without contact the one that also had none on the validation seeds
            # 3000-3003 (the cost's best met the predator there)
            name="swarm-uvdar", r_b=10.0,
            normal=ModeParams(_NORMAL.cohesion, replace(_NORMAL.separation, k_2s=4.9167)),
            passive=ModeParams(replace(_PASSIVE_UVDAR.cohesion, k_1c=0.1584),
                               replace(_PASSIVE_UVDAR.separation, k_2s=3.0122)),
            escape=replace(_led_escape(k_e=5.0, d_e1=10.0, d_e2=15.0, t_nd=2.0, t_esc=30.0),
                           lateral=LateralParams()),
            following=FollowingParams(k_f=0.3401, d_f=1.0),
            braking=BrakingParams(r_0=0.6332, a=2.0014, p=2.0, gain=0.2782),
            neighbourhood=NeighbourhoodParams(k=4),
            notes=("Beyond the thesis, for swarms of 100 MAVs on UVDAR: Table B.3 (gazebo-4-uvdar)",
                   "with the topological neighbourhood, the braking term and the lateral escape; k,",
                   "k_2S (both modes), k_1C^P, k_F and the braking curve tuned by CMA-ES (sim tune)"),
        ),
        SwarmParams(
            # sim tune examples/tune-swarm-uvdar-level.yaml (flown with three fisheyes): 10
            # generations of 10 candidates, four seeds each; of its four best candidates without
            # contact, the one that also had none on the 30 validation seeds 3000-3029 (the
            # cost's best met the predator there twice)
            name="swarm-uvdar-level", r_b=10.0,
            normal=ModeParams(_NORMAL.cohesion, replace(_NORMAL.separation, k_2s=5.1214)),
            passive=ModeParams(replace(_PASSIVE_UVDAR.cohesion, k_1c=0.1033),
                               replace(_PASSIVE_UVDAR.separation, k_2s=4.9728)),
            # The escape's side committed (LateralParams.commit_margin): with the side chosen
            # afresh at every step a MAV on the predator's line swings between its changing
            # neighbours' sides and is caught (bench_swarm: 1 run in 20 of swarm-100-uvdar)
            escape=replace(_led_escape(k_e=5.0, d_e1=10.0, d_e2=15.0, t_nd=2.0, t_esc=30.0),
                           lateral=LateralParams(commit_margin=1.0)),
            following=FollowingParams(k_f=0.3241, d_f=1.0),
            braking=BrakingParams(r_0=1.0248, a=2.4083, p=2.0, gain=0.6564),
            neighbourhood=NeighbourhoodParams(k=4),
            level=LevelParams(k_z=0.93, c_z=1.8469),
            notes=("Beyond the thesis, for swarms of 100 MAVs on UVDAR: Table B.3 (gazebo-4-uvdar)",
                   "with the topological neighbourhood, the braking term, the lateral escape and",
                   "level flight; k, k_2S (both modes), k_1C^P, k_F, the braking curve and the",
                   "altitude hold tuned by CMA-ES (sim tune); the escape's side committed"),
        ),
        SwarmParams(
            name="gazebo-6-states", r_b=8.0, normal=_NORMAL, passive=_PASSIVE_STATES,
            obstacle=_obstacle(4.0), escape=_velocity_escape(k_e=7.0, d_e2=15.0),
            following=FollowingParams(k_f=3.0, d_f=1.0),
            notes=("Table B.2",),
        ),
        SwarmParams(
            name="gazebo-4-uvdar", r_b=10.0, normal=_NORMAL, passive=_PASSIVE_UVDAR,
            obstacle=_obstacle(4.0),
            escape=_led_escape(k_e=5.0, d_e1=10.0, d_e2=15.0, t_nd=2.0, t_esc=30.0),
            following=FollowingParams(k_f=0.1, d_f=1.0),
            notes=("Table B.3; passive mode on the active-mode LED code",),
        ),
        SwarmParams(
            name="boids-states", r_b=8.0, normal=_NORMAL,
            obstacle=_obstacle(3.0, r_o=1.6, d_o_max=5.0),
            notes=("Table B.4 (Boids without escape behaviour, states sharing, 6 MAVs)",),
        ),
        SwarmParams(
            name="boids-uvdar", r_b=8.0, normal=_NORMAL,
            obstacle=_obstacle(3.0, r_o=1.6, d_o_max=5.0),
            notes=("Table B.5 (Boids without escape behaviour, UVDAR, 4 MAVs)",),
        ),
        SwarmParams(
            name="obstacles-6-states", r_b=8.0, normal=_NORMAL, passive=_PASSIVE_STATES,
            obstacle=_obstacle(6.0), escape=_velocity_escape(k_e=5.0, d_e2=15.0),
            following=FollowingParams(k_f=3.0, d_f=1.0),
            notes=("Table B.6; illegible cells d_E1=10, d_min^P=4, d_C^P=6, k_1C^P=0.1,",
                   "d_max^P=4, d_S^P=2, delta_TH=0.75, t_ESC=30, t_nd=3, r_O=1.5 from Table B.2"),
        ),
        SwarmParams(
            name="obstacles-4-uvdar", r_b=10.0, normal=_NORMAL, passive=_PASSIVE_UVDAR,
            obstacle=_obstacle(6.0, r_o=1.6),
            escape=_led_escape(k_e=5.0, d_e1=10.0, d_e2=15.0, t_nd=2.0, t_esc=30.0),
            following=FollowingParams(k_f=0.1, d_f=1.0),
            notes=("Table B.7; passive mode on the active-mode LED code",),
        ),
        SwarmParams(
            name="experiment-comm", r_b=10.0, normal=_NORMAL, passive=_PASSIVE_UVDAR,
            escape=_led_escape(k_e=7.0, d_e1=10.0, d_e2=15.0, t_nd=3.0, t_esc=30.0),
            following=FollowingParams(k_f=0.1, d_f=1.0),
            notes=("Table C.1; illegible cells r_B=10, d_E1=10, d_E2=15, k_2C^P=1.5 from",
                   "Tables C.2/B.3; no obstacle parameters were listed"),
        ),
        SwarmParams(
            name="experiment-nocomm", r_b=10.0, normal=_NORMAL, passive=_PASSIVE_UVDAR,
            escape=_led_escape(k_e=7.0, d_e1=9.5, d_e2=12.0, t_nd=3.0, t_esc=25.0),
            following=FollowingParams(k_f=0.1, d_f=1.0),
            notes=("Table C.2; illegible cell d_F=1 from Table C.1; no obstacle parameters",),
        ),
    )
}
