"""The communication channel: latency, loss, range, loss bursts (a fault on demand)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class ChannelParams:
    """Radio between MAVs."""

    latency: float = 0.05  # s
    loss: float = 0.0  # probability that one message to one receiver is lost
    range: float = 100.0  # m
    bursts: tuple[tuple[float, float], ...] = ()  # (start, end) s: every message lost

    def __post_init__(self) -> None:
        if not (self.latency >= 0 and 0 <= self.loss <= 1 and self.range > 0):
            raise ValueError("channel needs latency >= 0, 0 <= loss <= 1 and range > 0")

    def lag_steps(self, control_period: float) -> int:
        """Latency in whole control periods (a message sent at one step is used at the next,
        at the earliest)."""
        return max(1, int(np.ceil(self.latency / control_period - 1e-9)))


@dataclass
class Channel:
    """Decides which sender-receiver pairs get a message through at time ``t``."""

    params: ChannelParams
    rng: np.random.Generator = field(default_factory=np.random.default_rng)

    def in_burst(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.params.bursts)

    def delivered(self, t: float, distance: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Mask of the pairs (any shape of ``distance``, m) whose message arrives."""
        if self.in_burst(t):
            return np.zeros(distance.shape, dtype=bool)
        ok = distance <= self.params.range
        if self.params.loss > 0:
            ok &= self.rng.random(distance.shape) >= self.params.loss
        return ok

    def lag_steps(self, control_period: float) -> int:
        """``ChannelParams.lag_steps``."""
        return self.params.lag_steps(control_period)
