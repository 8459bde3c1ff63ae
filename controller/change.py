"""The change test that reads an escape from a neighbour's motion (beyond the thesis).

``controller.params.ChangeParams`` states the test and why. This module holds its one
step, vectorised over any batch of (agent, neighbour) pairs, so that the single-agent
``EscapeController`` and the swarm-wide ``SwarmController`` run the same arithmetic.
Velocities in m/s in one world-aligned frame, times in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.params import ChangeParams

Vec = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ChangeState:
    """The test's memory of a batch of pairs, arrays of any common leading shape ``S``."""

    u: Vec  # S+(3,) m/s, the neighbour's velocity relative to the agent (smoothed) at the last step
    a_mean: Vec  # S+(3,) m/s^2, the recent mean of its relative acceleration
    g: Vec  # S, m/s, the CUSUM statistic
    age: NDArray[np.int64]  # S, consecutive steps the pair was seen (1: u only, 2+: a_mean too)

    @staticmethod
    def fresh(u: Vec) -> ChangeState:
        """The state of pairs seen for the first time with relative velocities ``u``."""
        shape = u.shape[:-1]
        return ChangeState(u.copy(), np.zeros_like(u), np.zeros(shape), np.ones(shape, np.int64))

    def __getitem__(self, index) -> ChangeState:
        return ChangeState(self.u[index], self.a_mean[index], self.g[index], self.age[index])


def change_step(prev: ChangeState, known: NDArray[np.bool_], u: Vec, dt: float,
                params: ChangeParams) -> ChangeState:
    """One control step of the test (``ChangeParams``) for a batch of pairs.

    ``prev`` is last step's state of the same pairs (any values where ``known`` is False:
    pairs not seen at the last step start afresh), ``u`` their relative velocities now.
    Returns the new state; ``state.g > params.threshold`` is the evidence.
    """
    if dt <= 0.0:  # the first step, or two at one instant: nothing to difference
        return ChangeState(u.copy(), np.where(known[..., None], prev.a_mean, 0.0),
                           np.where(known, prev.g, 0.0), np.where(known, prev.age, 1))
    if params.smoothing > 0.0:  # exponential smoothing of noisy relative velocities
        u = np.where(known[..., None], prev.u + min(dt / params.smoothing, 1.0) * (u - prev.u), u)
    a = (u - prev.u) / dt  # relative acceleration over the last step
    has_mean = known & (prev.age >= 2)
    e = np.sqrt(np.einsum("...i,...i->...", a - prev.a_mean, a - prev.a_mean))
    g = np.where(has_mean, np.maximum(0.0, prev.g + (e - params.drift) * dt), 0.0)
    w = min(dt / params.memory, 1.0)
    a_mean = np.where(has_mean[..., None], prev.a_mean + w * (a - prev.a_mean), a)
    a_mean = np.where(known[..., None], a_mean, 0.0)
    age = np.where(known, prev.age + 1, 1)
    return ChangeState(u.copy(), a_mean, g, age)
