"""Hunt the nearest member: pure pursuit or proportional navigation (section 5.4, where
the predator must be able to hit Boids that do not escape)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.predators.base import Vec, towards


@dataclass(frozen=True)
class HuntNearest:
    """Chases the nearest MAV at ``speed``.

    ``law='pursuit'`` aims at the target's predicted position ``lead`` s ahead (0: pure
    pursuit); ``law='pn'`` steers the velocity by proportional navigation,
    ``a = N V_c (LOS rate)``, turning at most ``turn_rate`` rad/s.
    """

    speed: float = 4.0  # m/s
    t_start: float = 0.0  # s
    law: str = "pursuit"
    lead: float = 0.5  # s
    navigation_constant: float = 3.0
    dt: float = 0.02  # s, the physics step the PN law integrates over

    def __post_init__(self) -> None:
        if self.law not in ("pursuit", "pn"):
            raise ValueError(f"hunting law must be 'pursuit' or 'pn', got '{self.law}'")

    def velocity(self, t: float, position: Vec, velocity: Vec, swarm: Vec, swarm_velocity: Vec) -> Vec:
        if t < self.t_start or len(swarm) == 0:
            return np.zeros(3)
        k = int(np.argmin(np.linalg.norm(swarm - position, axis=1)))
        if self.law == "pursuit" or np.linalg.norm(velocity) < 0.5:
            return towards(position, swarm[k] + self.lead * swarm_velocity[k], self.speed)
        r = swarm[k] - position
        v_rel = swarm_velocity[k] - velocity
        r2 = max(float(r @ r), 1e-6)
        omega = np.cross(r, v_rel) / r2  # line-of-sight rate
        closing = -float(r @ v_rel) / np.sqrt(r2)
        acc = self.navigation_constant * closing * np.cross(omega, velocity / np.linalg.norm(velocity))
        new = velocity + acc * self.dt
        return new * (self.speed / max(np.linalg.norm(new), 1e-9))
