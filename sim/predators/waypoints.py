"""Scripted predator: fly through waypoints at a given speed, then hover."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.predators.base import Vec, towards


@dataclass
class ScriptedWaypoints:
    """Visits ``points`` ``(k,3)`` in order at ``speed``; a point counts as reached within 0.5 m."""

    points: Vec
    speed: float = 3.0
    t_start: float = 0.0
    _next: int = field(default=0, init=False)

    def velocity(self, t: float, position: Vec, velocity: Vec, swarm: Vec, swarm_velocity: Vec) -> Vec:
        pts = np.asarray(self.points, float).reshape(-1, 3)
        if t < self.t_start:
            return np.zeros(3)
        while self._next < len(pts) and np.linalg.norm(pts[self._next] - position) < 0.5:
            self._next += 1
        if self._next >= len(pts):
            return np.zeros(3)
        return towards(position, pts[self._next], self.speed)
