"""The predator's decision: a desired velocity from what it sees of the swarm."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]


class PredatorPolicy(Protocol):
    """Decides the predator's desired velocity ``(3,)`` m/s at time ``t`` (s) from its own
    position and velocity ``(3,)`` and the positions and velocities ``(N,3)`` of the MAVs
    still flying."""

    def velocity(self, t: float, position: Vec, velocity: Vec, swarm: Vec, swarm_velocity: Vec) -> Vec: ...


def towards(position: Vec, target: Vec, speed: float) -> Vec:
    """Velocity of ``speed`` m/s from ``position`` to ``target`` (zero when there)."""
    d = np.asarray(target, float) - position
    n = np.linalg.norm(d)
    return d * (speed / n) if n > 1e-9 else np.zeros(3)


@dataclass(frozen=True)
class StopAfter:
    """Wraps a policy: from ``t_stop`` on the predator hovers where it is."""

    inner: PredatorPolicy
    t_stop: float  # s

    def velocity(self, t: float, position: Vec, velocity: Vec, swarm: Vec, swarm_velocity: Vec) -> Vec:
        if t >= self.t_stop:
            return np.zeros(3)
        return self.inner.velocity(t, position, velocity, swarm, swarm_velocity)
