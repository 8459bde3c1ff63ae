"""Tracking blinking markers across frames, and reading their blink codes.

A track follows one marker in the image with a constant-velocity prediction (pixels per
frame), gating and a one-to-one assignment (Hungarian); it survives the frames in which
its LED is dark, and records one bit per frame: 1 when its marker was seen, 0 when not.
Code identification matches those bits against the code set: bit sequences by cyclic
matching with a bit-error allowance, frequencies by the period of the on/off pattern.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from uvdar.detect import Blobs
from uvdar.markers import CodeSet

Vec = NDArray[np.float64]


@dataclass
class Track:
    """One marker's track."""

    id: int
    uv: Vec  # (2,) px at the last sighting
    velocity: Vec  # (2,) px per frame
    last_seen: int  # frame index
    bits: list[int] = field(default_factory=list)  # one per frame since the track started
    hits: int = 1
    intensity: float = 0.0  # DN, the blob's summed intensity at the last sighting

    def predict(self, frame: int) -> Vec:
        return self.uv + self.velocity * (frame - self.last_seen)


@dataclass(frozen=True)
class TrackerParams:
    """Tuning of the marker tracker."""

    gate: float = 8.0  # px, largest jump between prediction and detection
    max_missed: int = 8  # frames a marker may stay dark before its track ends
    history: int = 64  # bits kept per track
    alpha: float = 0.6  # position smoothing of the alpha-beta filter
    beta: float = 0.3  # velocity smoothing


class MarkerTracker:
    """Tracks of all markers of one camera."""

    def __init__(self, params: TrackerParams | None = None) -> None:
        self.params = params or TrackerParams()
        self.tracks: list[Track] = []
        self._next_id = 0
        self.frame: int | None = None

    def update(self, frame: int, blobs: Blobs) -> list[Track]:
        """Fuse the markers detected in ``frame``; returns the live tracks."""
        p = self.params
        if self.frame is not None and frame <= self.frame:
            raise ValueError(f"frame {frame} is not after the last one ({self.frame})")
        gap = 1 if self.frame is None else frame - self.frame
        self.frame = frame
        for tr in self.tracks:  # frames skipped since the last update count as dark
            tr.bits.extend([0] * (gap - 1))
        matched_tracks: set[int] = set()
        matched_blobs: set[int] = set()
        if self.tracks and len(blobs):
            pred = np.array([tr.predict(frame) for tr in self.tracks])
            cost = np.linalg.norm(pred[:, None, :] - blobs.uv[None, :, :], axis=2)
            big = 1e6
            rows, cols = linear_sum_assignment(np.where(cost <= p.gate, cost, big))
            for r, c in zip(rows, cols):
                if cost[r, c] <= p.gate:
                    tr = self.tracks[r]
                    dt = frame - tr.last_seen
                    resid = blobs.uv[c] - tr.predict(frame)
                    tr.uv = tr.predict(frame) + p.alpha * resid
                    tr.velocity = tr.velocity + p.beta * resid / max(dt, 1)
                    tr.last_seen = frame
                    tr.intensity = float(blobs.intensity[c])
                    tr.bits.append(1)
                    tr.hits += 1
                    matched_tracks.add(r)
                    matched_blobs.add(c)
        for i, tr in enumerate(self.tracks):
            if i not in matched_tracks:
                tr.bits.append(0)
        for tr in self.tracks:
            del tr.bits[:-p.history]
        self.tracks = [tr for tr in self.tracks if frame - tr.last_seen <= p.max_missed]
        for c in range(len(blobs)):
            if c not in matched_blobs:
                self.tracks.append(Track(self._next_id, blobs.uv[c].copy(), np.zeros(2), frame, [1],
                                         intensity=float(blobs.intensity[c])))
                self._next_id += 1
        return self.tracks


class CodeMatcher(Protocol):
    """Reads code indices from tracks' bit histories."""

    def match(self, bits: list[list[int]]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Best code index per history (-1: none yet) and its bit errors."""
        ...


class SequenceMatcher:
    """Cyclic matching of the last L frames' bits against every rotation of every code.

    L is one code period in frames: the code length times ``fps / codes.bit_rate`` (a camera
    faster than the LEDs' bit rate sees each bit on several frames), which must be a whole
    number of frames.
    """

    def __init__(self, codes: CodeSet, max_errors: int = 1, fps: float | None = None) -> None:
        if codes.bits is None:
            raise ValueError("SequenceMatcher needs bit-sequence codes")
        lengths = {len(b) for b in codes.bits}
        if len(lengths) != 1:
            raise ValueError("all codes of a set must have the same length")
        bits_len = lengths.pop()
        ratio = 1.0 if fps is None else fps / codes.bit_rate
        period = bits_len * ratio
        if abs(period - round(period)) > 1e-6 or ratio < 1 - 1e-9:
            raise ValueError(f"a code period of {bits_len} bits at {codes.bit_rate} bit/s is "
                             f"{period:.3f} frames at {fps} fps: it must be a whole number, at "
                             "least one frame per bit")
        self.length = int(round(period))
        self.max_errors = int(np.ceil(max_errors * ratio))
        frame_bit = (np.arange(self.length) / ratio).astype(int)  # the bit each frame sees
        sampled = [np.asarray(b, float)[frame_bit] for b in codes.bits]
        rot = [np.roll(b * 2 - 1, -k) for b in sampled for k in range(self.length)]
        self._rotations = np.stack(rot)  # (codes * L, L) in {-1, +1}
        self._code_of = np.repeat(np.arange(len(codes.bits)), self.length)

    def match(self, bits: list[list[int]]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        n = len(bits)
        code = np.full(n, -1, dtype=np.int64)
        errors = np.full(n, self.length, dtype=np.int64)
        ready = [i for i, b in enumerate(bits) if len(b) >= self.length]
        if not ready:
            return code, errors
        h = np.array([bits[i][-self.length:] for i in ready], dtype=float) * 2 - 1  # (r, L)
        score = h @ self._rotations.T  # L - 2 * hamming
        best = np.argmax(score, axis=1)
        ham = ((self.length - score[np.arange(len(ready)), best]) / 2).astype(np.int64)
        ok = ham <= self.max_errors
        idx = np.asarray(ready)
        code[idx[ok]] = self._code_of[best[ok]]
        errors[idx] = ham
        return code, errors


class FrequencyMatcher:
    """Blink frequency from the on/off runs of the last ``window`` bits, nearest code within
    ``tolerance`` (relative)."""

    def __init__(self, codes: CodeSet, fps: float, window: int = 30, tolerance: float = 0.2) -> None:
        if codes.frequency is None:
            raise ValueError("FrequencyMatcher needs frequency codes")
        self.freq = codes.frequency
        self.fps = fps
        self.window = window
        self.tolerance = tolerance

    def estimate(self, bits: list[int]) -> float | None:
        """Frequency (Hz) of a bit history: rising edges per second over the window."""
        b = np.asarray(bits[-self.window:], dtype=np.int8)
        if len(b) < 8:
            return None
        rises = np.nonzero(np.diff(b) == 1)[0]
        if len(rises) >= 2:
            return self.fps * (len(rises) - 1) / (rises[-1] - rises[0])
        return None

    def match(self, bits: list[list[int]]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        code = np.full(len(bits), -1, dtype=np.int64)
        err = np.zeros(len(bits), dtype=np.int64)
        for i, b in enumerate(bits):
            f = self.estimate(b)
            if f is None:
                continue
            k = int(np.argmin(np.abs(self.freq - f)))
            if abs(self.freq[k] - f) <= self.tolerance * self.freq[k]:
                code[i] = k
        return code, err


def make_matcher(codes: CodeSet, fps: float, max_errors: int = 1) -> CodeMatcher:
    """The matcher for a code set's kind."""
    if codes.bits is not None:
        return SequenceMatcher(codes, max_errors, fps)
    return FrequencyMatcher(codes, fps)
