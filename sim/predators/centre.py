"""Go to the swarm's centre (thesis sections 5.2-5.4): the predator flies at the swarm's
centroid and on through it in a straight line."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.predators.base import Vec, towards


@dataclass
class ToCentre:
    """From ``t_start`` flies at ``speed`` towards the centroid the swarm has then; once
    within ``lock`` m of the centroid it keeps its heading and passes through."""

    speed: float = 3.0  # m/s
    t_start: float = 0.0  # s
    lock: float = 6.0  # m
    _heading: Vec | None = field(default=None, init=False)

    def velocity(self, t: float, position: Vec, velocity: Vec, swarm: Vec, swarm_velocity: Vec) -> Vec:
        if t < self.t_start or len(swarm) == 0:
            return np.zeros(3)
        if self._heading is None:
            aim = towards(position, swarm.mean(axis=0), self.speed)
            if np.linalg.norm(swarm.mean(axis=0) - position) > self.lock:
                return aim
            self._heading = aim if np.linalg.norm(aim) > 0 else np.array([self.speed, 0.0, 0.0])
        return self._heading
