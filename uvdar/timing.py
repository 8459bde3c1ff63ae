"""Frame timing: the nominal frame interval of a recording from its stamps, and where each
frame falls on the camera's frame grid.

A blink code is read one bit per camera frame, so the decoder must know which frame of
the camera's sequence each input frame is. Recordings lose frames (a bag's queue
overflows, a driver drops a buffer), repeat them, and stamp them with a few ms of
jitter; counting input frames would shift every code after the first loss. Here a frame
is placed by its time: ``round(dt / interval)`` frames after the previous one (0: the
same frame again). Seconds throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


def frame_interval(stamps: ArrayLike) -> float:
    """The nominal frame interval (s) of increasing ``stamps`` (s) with lost frames (intervals
    of 2, 3... frames), repeated frames (intervals near 0) and jitter: a first guess, the
    median of the intervals that are not repeats, places the frames on a grid (``FrameClock``),
    and a least-squares line through (grid frame, stamp) gives the interval, free of the
    jitter that each raw interval carries twice. Fewer than half the frames may be lost.
    ValueError when the stamps hold fewer than two distinct times or go back in time."""
    t = np.asarray(stamps, dtype=np.float64).ravel()
    d = np.diff(t)
    if len(d) and np.any(d < 0):
        raise ValueError("frame stamps go back in time")
    span = float(t[-1] - t[0]) if len(t) else 0.0
    positive = d[d > 1e-3 * max(span, 1e-9) / max(len(d), 1)]
    if len(positive) == 0:
        raise ValueError("the stamps hold fewer than two distinct times: give --fps")
    guess = float(np.median(positive))
    guess = float(np.median(positive[positive > 0.5 * guess]))  # without repeats stamped a little apart
    clock = FrameClock(guess)
    slots, times = [], []
    for stamp in t:
        if clock.advance(float(stamp)):
            slots.append(clock.slot)
            times.append(stamp)
    return float(np.polyfit(np.asarray(slots, dtype=np.float64), np.asarray(times), 1)[0])


@dataclass
class FrameClock:
    """Places frames on the camera's frame grid by their times: ``advance(t)`` is how many
    frames of the grid ``t`` lies after the previous frame (0: a repeat of it).

    A frame within a quarter frame of the previous stamp is a repeat. Any other lies
    ``round((t - t_grid) / interval)`` frames (at least one) after the grid's last frame,
    where the grid is a phase-locked loop on the stamps: an alpha-beta filter on the time of
    the last grid frame and on the interval (the phase gain starts as a running mean, 1/k,
    and settles at ``alpha``). Stamps jittered by a few ms, whose raw differences carry the
    jitter twice, so place every frame right, and a nominal rate a little off the camera's
    (59.94 against 60) is followed."""

    interval: float  # s, nominal frame interval (adapted while frames come)
    alpha: float = 0.1  # of a frame's timing error taken into the grid's phase
    beta: float = 0.005  # ... and into its interval
    slot: int = -1  # grid index of the last frame placed (-1: none yet)
    grid_t: float | None = None  # s, the grid's time of the last frame placed
    last_t: float | None = None  # s, the last frame's own stamp
    dropped: int = 0  # grid frames skipped so far (lost from the input)
    repeated: int = 0  # input frames that fell on the grid frame before them
    placed: int = 0  # frames placed on the grid

    def __post_init__(self) -> None:
        if not self.interval > 0:
            raise ValueError(f"frame interval must be positive, got {self.interval}")

    def advance(self, t: float) -> int:
        """Grid frames from the previous frame to one at ``t`` (s); the first frame is 1."""
        t = float(t)
        if self.grid_t is None:
            self.grid_t, self.last_t, self.slot, self.placed = t, t, 0, 1
            return 1
        if t < self.last_t - 0.5 * self.interval:
            raise ValueError(f"frame at {t:.6f} s comes before the previous one ({self.last_t:.6f} s)")
        if t - self.last_t < 0.25 * self.interval:
            self.repeated += 1
            return 0
        steps = max(int(round((t - self.grid_t) / self.interval)), 1)
        predicted = self.grid_t + steps * self.interval
        err = t - predicted
        self.placed += 1
        self.grid_t = predicted + max(self.alpha, 1.0 / self.placed) * err
        self.interval += self.beta * err / steps
        self.dropped += steps - 1
        self.slot += steps
        self.last_t = t
        return steps
