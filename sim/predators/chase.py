"""A human pilot chasing the swarm for minutes (thesis chapter 6): picks a MAV, chases it
for a while, pauses, repositions, changes speed."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.predators.base import Vec, towards


@dataclass
class HumanChase:
    """Chase phases of random length at random speeds, with pauses; deterministic per seed."""

    speed: tuple[float, float] = (1.5, 4.0)  # m/s, range of chase speeds
    chase_time: tuple[float, float] = (5.0, 20.0)  # s
    pause_time: tuple[float, float] = (2.0, 8.0)  # s
    t_start: float = 0.0
    seed: int = 0
    keep_distance: float = 0.0  # m, a pilot holds back this close to the chased MAV
    _rng: np.random.Generator = field(init=False, repr=False)
    _phase_end: float = field(default=-1.0, init=False)
    _chasing: bool = field(default=False, init=False)
    _target: int = field(default=0, init=False)
    _speed: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def velocity(self, t: float, position: Vec, velocity: Vec, swarm: Vec, swarm_velocity: Vec) -> Vec:
        if t < self.t_start or len(swarm) == 0:
            return np.zeros(3)
        if t >= self._phase_end:
            self._chasing = not self._chasing
            span = self.chase_time if self._chasing else self.pause_time
            self._phase_end = t + float(self._rng.uniform(*span))
            self._target = int(self._rng.integers(len(swarm)))
            self._speed = float(self._rng.uniform(*self.speed))
        if not self._chasing:
            return np.zeros(3)
        target = swarm[min(self._target, len(swarm) - 1)]
        if np.linalg.norm(target - position) < self.keep_distance:
            return np.zeros(3)
        return towards(position, target, self._speed)
