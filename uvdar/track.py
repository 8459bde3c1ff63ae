"""Tracking blinking markers across frames, and reading their blink codes.

A track follows one marker in the image with a constant-velocity prediction (pixels per
frame), gating and a one-to-one assignment (Hungarian); it survives the frames in which
its LED is dark, and records one bit per frame: 1 when its marker was seen, 0 when not,
and ``UNKNOWN`` for a frame the camera took but the input lost (frame indices are the
camera's frame grid, ``uvdar.timing``). Code identification matches those bits against
the code set: bit sequences by cyclic matching with a bit-error allowance, unknown bits
as erasures, frequencies by the period of the on/off pattern.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from uvdar import kernels
from uvdar.detect import Blobs
from uvdar.markers import CodeSet

Vec = NDArray[np.float64]

UNKNOWN = -1  # the bit of a frame the input lost
# UNKNOWN, 0, 1 (indexed by bit + 1) as matched. Scores are sums of a window's +-1 and 0: small
# integers, exact in float32, whose products run twice as fast as float64's.
_SIGN = np.array([0.0, -1.0, 1.0], dtype=np.float32)


@dataclass
class Track:
    """One marker's track."""

    id: int
    uv: Vec  # (2,) px at the last sighting
    velocity: Vec  # (2,) px per frame
    last_seen: int  # frame index
    bits: list[int] = field(default_factory=list)  # one per frame since the track started: 1, 0, UNKNOWN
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
    max_tracks: int = 256  # live tracks at most (salt noise, glitter): new ones wait for room
    smoothing: float = 0.3  # weight of a sighting's innovation in the track's jitter (EWMA of its square)
    max_jitter: float = 3.0  # px, RMS innovation above which a track's code is not read: a LED's track
    # follows it within a px or two, a track strung through noise pixels jumps within the gate
    steady_gate: float | None = None  # beyond uvdar_core: a track's gate shrinks to this many of its
    # RMS innovations (never below min_gate): salt noise stays out of a steady LED's track. None: ``gate``
    min_gate: float = 3.0  # px
    intensity_ratio: float | None = 8.0  # beyond uvdar_core: a blob more than this many times dimmer or
    # brighter than a track's last sighting is not its marker. A far vehicle's LEDs behind a near one's
    # light its spot in the near one's dark frames, and its bits turned to noise. None: any blob
    blend_margin: float | None = 1.0  # beyond uvdar_core: px; a dark track whose prediction lies within
    # a matched blob's radius (sqrt(area / pi)) and this margin is lit by it: spots a few px apart
    # (one vehicle's LEDs, or two vehicles on one bearing) blend into one blob when both are on, and
    # the track left out read a dark bit in its code. None: a blob lights one track

    def __post_init__(self) -> None:
        if not (self.gate > 0 and self.min_gate > 0 and self.max_jitter > 0 and 0 < self.smoothing <= 1):
            raise ValueError("TrackerParams.gate, min_gate, max_jitter must be positive, smoothing in (0, 1]")
        if self.steady_gate is not None and not self.steady_gate > 0:
            raise ValueError(f"TrackerParams.steady_gate must be positive or None, got {self.steady_gate}")
        if self.blend_margin is not None and not self.blend_margin >= 0:
            raise ValueError(f"TrackerParams.blend_margin must be >= 0 or None, got {self.blend_margin}")
        if self.intensity_ratio is not None and not self.intensity_ratio >= 1:
            raise ValueError(f"TrackerParams.intensity_ratio must be >= 1 or None, "
                             f"got {self.intensity_ratio}")
        if self.max_missed < 0 or self.history < 1 or self.max_tracks < 1:
            raise ValueError("TrackerParams.max_missed must be >= 0, history and max_tracks >= 1")


_FIELDS = ("ids", "uv", "velocity", "last_seen", "start", "hits", "intensity", "code", "jitter2", "bits")


class MarkerTracker:
    """Tracks of all markers of one camera, as arrays (one row per live track, oldest first).

    ``bits`` is a ring of the last ``history`` frames per track (column ``frame % history``);
    ``window(n)`` reads the last n frames of every track at once.
    """

    def __init__(self, params: TrackerParams | None = None) -> None:
        self.params = params or TrackerParams()
        self.frame: int | None = None
        self._next_id = 0
        self.ids = np.zeros(0, dtype=np.int64)
        self.uv = np.zeros((0, 2))  # px at the last sighting
        self.velocity = np.zeros((0, 2))  # px per frame
        self.last_seen = np.zeros(0, dtype=np.int64)
        self.start = np.zeros(0, dtype=np.int64)  # frame each track began
        self.hits = np.zeros(0, dtype=np.int64)
        self.intensity = np.zeros(0)  # DN, the blob's summed intensity at the last sighting
        self.code = np.zeros(0, dtype=np.int64)  # the code each track showed last (-1: none), for the matcher
        self.jitter2 = np.zeros(0)  # px^2, EWMA of the squared innovation (new tracks: (gate / 2)^2)
        self.bits = np.zeros((0, self.params.history), dtype=np.int8)

    def __len__(self) -> int:
        return len(self.ids)

    def predict(self, frame: int) -> Vec:
        """Predicted pixels ``(n,2)`` of every track at ``frame``."""
        return self.uv + self.velocity * (frame - self.last_seen)[:, None]

    def window(self, length: int) -> NDArray[np.int8]:
        """The last ``length`` bits (at most ``history``) of every track, ``(n, length)``, oldest
        first; frames before a track began are ``UNKNOWN``."""
        if length > self.params.history:
            raise ValueError(f"a window of {length} frames exceeds the tracks' history "
                             f"({self.params.history})")
        frames = (self.frame or 0) - length + 1 + np.arange(length)
        return self.bits[:, frames % self.params.history]  # a new track's row starts all UNKNOWN

    def steady(self) -> NDArray[np.bool_]:
        """Tracks that follow one marker (RMS innovation within ``max_jitter``)."""
        return self.jitter2 <= self.params.max_jitter ** 2

    @property
    def tracks(self) -> list[Track]:
        """The live tracks as objects (a snapshot: for inspection and drawing)."""
        out = []
        history = self.window(self.params.history)
        for i in range(len(self)):
            age = min(int(self.frame - self.start[i]) + 1, self.params.history)
            bits = history[i, self.params.history - age:].tolist()
            out.append(Track(int(self.ids[i]), self.uv[i].copy(), self.velocity[i].copy(),
                             int(self.last_seen[i]), bits, int(self.hits[i]), float(self.intensity[i])))
        return out

    def update(self, frame: int, blobs: Blobs) -> None:
        """Fuse the markers detected in ``frame`` (an index of the camera's frame grid: frames
        skipped since the last update are lost frames, their bits ``UNKNOWN``)."""
        p = self.params
        if self.frame is not None and frame <= self.frame:
            raise ValueError(f"frame {frame} is not after the last one ({self.frame})")
        gap = 1 if self.frame is None else frame - self.frame
        self.frame = frame
        hist = p.history
        if gap > 1 and len(self):
            lost = (frame - np.arange(1, min(gap, hist + 1))) % hist
            self.bits[:, lost] = UNKNOWN
        col = frame % hist
        self.bits[:, col] = 0
        matched = np.zeros(len(blobs), dtype=bool)
        if len(self) and len(blobs):
            gate = np.full(len(self), p.gate)
            if p.steady_gate is not None:
                gate = np.clip(p.steady_gate * np.sqrt(self.jitter2), p.min_gate, p.gate)
            r, c, dist, simple = kernels.gated_pairs(self.uv, self.velocity, self.last_seen, frame, blobs.uv,
                                                     gate)
            if p.intensity_ratio is not None and len(r):
                # Fewer pairs contend less: an unambiguous set stays so.
                ratio = np.asarray(blobs.intensity, dtype=np.float64)[c] / np.maximum(self.intensity[r], 1e-9)
                like = (ratio * p.intensity_ratio >= 1.0) & (ratio <= p.intensity_ratio)
                r, c, dist = r[like], c[like], dist[like]
            if len(r) and not simple:  # markers contend for tracks: the optimal assignment
                rows_in, cols_in, sub = kernels.pair_matrix(r, c, dist, len(self), len(blobs), 1e6)
                r_opt, c_opt = linear_sum_assignment(sub)
                good = sub[r_opt, c_opt] < 1e6
                r, c = rows_in[r_opt[good]], cols_in[c_opt[good]]
            before = self.intensity.copy() if p.blend_margin is not None else None  # for _light_blended
            if len(r):
                matched = kernels.apply_matches(self.uv, self.velocity, self.last_seen, self.intensity,
                                                self.jitter2, self.hits, self.bits, r, c, blobs.uv,
                                                np.asarray(blobs.intensity, dtype=np.float64), frame, col,
                                                p.alpha, p.beta, p.smoothing)
            if p.blend_margin is not None and matched.any():
                self._light_blended(frame, col, blobs, matched, r, c, before)
        alive = frame - self.last_seen <= p.max_missed
        if not alive.all():
            self._keep(alive)
        new = np.nonzero(~matched)[0]
        room = max(p.max_tracks - len(self), 0)
        if len(new) > room:  # more markers than tracks allowed: the brightest start tracks
            new = np.sort(new[np.argsort(-blobs.intensity[new], kind="stable")[:room]])
        if len(new):
            k = len(new)
            bits = np.full((k, hist), UNKNOWN, dtype=np.int8)
            bits[:, col] = 1
            rows = {"ids": self._next_id + np.arange(k), "uv": blobs.uv[new], "velocity": np.zeros((k, 2)),
                    "last_seen": np.full(k, frame), "start": np.full(k, frame),
                    "hits": np.ones(k, dtype=np.int64), "intensity": blobs.intensity[new],
                    "code": np.full(k, -1), "jitter2": np.full(k, (p.gate / 2) ** 2), "bits": bits}
            for name in _FIELDS:
                setattr(self, name, np.concatenate([getattr(self, name), rows[name]]))
            self._next_id += k

    def _light_blended(self, frame: int, col: int, blobs: Blobs, matched: NDArray[np.bool_],
                       r: NDArray[np.int64], c: NDArray[np.int64], before: Vec) -> None:
        """Light the tracks left dark this frame whose prediction lies within a matched blob
        (``TrackerParams.blend_margin``) not too dim to hold their spot (``intensity_ratio``);
        they keep their predicted path, and the track matched to a blend keeps its intensity
        (``before`` the frame): the blend's is several spots' (its range bound, its gate)."""
        ratio = self.params.intensity_ratio
        kernels.light_blended(self.uv, self.velocity, self.last_seen, self.intensity, self.hits, self.bits,
                              frame, col, blobs.uv, np.asarray(blobs.area, dtype=np.float64),
                              np.asarray(blobs.intensity, dtype=np.float64), matched, r, c, before,
                              float(self.params.blend_margin), 0.0 if ratio is None else float(ratio),
                              ratio is not None)

    def _keep(self, rows: NDArray[np.bool_]) -> None:
        for name in _FIELDS:
            setattr(self, name, getattr(self, name)[rows])


class CodeMatcher(Protocol):
    """Reads code indices from tracks' recent bits."""

    length: int  # frames of history read
    min_age: int  # frames a track needs before it can be read

    def match_windows(self, windows: NDArray[np.int8], ready: NDArray[np.bool_],
                      prior: NDArray[np.int64] | None = None) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Best code index per ``(n, length)`` window of bits (1, 0, ``UNKNOWN``; -1: none) and
        its bit errors, for the ``ready`` rows; ``prior`` (n,): the code each track showed
        before (-1: none), which a matcher may keep while it still fits."""
        ...

    def match(self, bits: list[list[int]], prior: NDArray[np.int64] | None = None
              ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """``match_windows`` of bit histories given as lists."""
        ...


def _windows(bits: list[list[int]], length: int) -> NDArray[np.int8]:
    """Bit histories as ``(n, length)`` windows of their last bits, ``UNKNOWN`` before the start."""
    out = np.full((len(bits), length), UNKNOWN, dtype=np.int8)
    for i, b in enumerate(bits):
        tail = b[-length:]
        if tail:
            out[i, length - len(tail):] = tail
    return out


class _ListsMatcher:
    """``match`` for a matcher of windows: bit histories given as lists, read once they hold
    ``min_age`` bits."""

    length: int
    min_age: int

    def match(self, bits: list[list[int]], prior: NDArray[np.int64] | None = None
              ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        ready = np.array([len(b) >= self.min_age for b in bits], dtype=bool)
        return self.match_windows(_windows(bits, self.length), ready, prior)

    def match_windows(self, windows: NDArray[np.int8], ready: NDArray[np.bool_],
                      prior: NDArray[np.int64] | None = None) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        raise NotImplementedError


class SequenceMatcher(_ListsMatcher):
    """Cyclic matching of the last W frames' bits against the code set seen at every phase.

    A frame at time k / fps sees bit ``floor(k bit_rate / fps + phase) mod L`` of a code of L
    bits, so one window of W frames (one code period, W = L fps / bit_rate, at least L) is
    compared with every code at every phase at which the window's pattern differs: the L
    rotations when the camera runs at the bit rate, ``fps / bit_rate`` times as many for a
    camera that is a whole multiple faster, and the distinct sampled patterns for any other
    ratio (a camera slower than the bit rate samples an aliased pattern; two codes alike
    there cannot be told apart and match neither).

    Unknown bits (frames the input lost) are erasures: the bit errors count over the known
    bits, a window needs ``min_known`` of them, and the best code must have fewer errors than
    every other code. A track's ``prior`` code (the one it showed before) is kept while it
    fits as well as the best, so a window made ambiguous by lost frames does not lose it.
    """

    def __init__(self, codes: CodeSet, max_errors: int = 1, fps: float | None = None,
                 min_known: float = 0.75) -> None:
        if codes.bits is None:
            raise ValueError("SequenceMatcher needs bit-sequence codes")
        lengths = {len(b) for b in codes.bits}
        if len(lengths) != 1:
            raise ValueError("all codes of a set must have the same length")
        bits_len = lengths.pop()
        ratio = 1.0 if fps is None else fps / codes.bit_rate  # frames per bit
        if not ratio > 0:
            raise ValueError(f"frame rate {fps} must be positive")
        whole = abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1
        self.length = int(round(bits_len * ratio)) if whole else int(np.ceil(bits_len * max(ratio, 1.0)))
        self.max_errors = int(np.ceil(max_errors * max(ratio, 1.0)))
        self.min_known = int(np.ceil(min_known * self.length))
        k = np.arange(self.length)
        # Phases within a bit at which some frame of the window crosses a bit edge: one
        # phase between each pair of consecutive crossings gives every distinct pattern.
        edges = np.unique(np.round(np.mod(-k / ratio, 1.0), 9))
        mids = (edges + np.append(edges[1:], edges[0] + 1.0)) / 2
        phases = (np.arange(bits_len)[:, None] + mids[None, :]).ravel()
        frame_bit = np.floor(k[None, :] / ratio + phases[:, None]).astype(np.int64) % bits_len
        table = np.stack([np.asarray(b, float) * 2 - 1 for b in codes.bits])  # (codes, L) in {-1, +1}
        self.min_age = self.length
        self.codes, self._phases = len(codes.bits), len(phases)
        self._templates = table[:, frame_bit].reshape(-1, self.length).astype(np.float32)  # (codes*phases, W)

    def match_windows(self, windows: NDArray[np.int8], ready: NDArray[np.bool_],
                      prior: NDArray[np.int64] | None = None) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Best code per window (-1: not ready, or no unique match) and its bit errors."""
        n = len(windows)
        code = np.full(n, -1, dtype=np.int64)
        errors = np.full(n, self.length, dtype=np.int64)
        idx = np.nonzero(ready)[0]
        if len(idx) == 0:
            return code, errors
        raw = windows if len(idx) == n else windows[idx]  # (r, W): 1, 0, UNKNOWN
        score = _SIGN[raw + 1] @ self._templates.T  # on +1, off -1, unknown 0
        known = self.length - np.count_nonzero(raw < 0, axis=1)
        before = (np.full(len(idx), -1, dtype=np.int64) if prior is None
                  else np.asarray(prior, dtype=np.int64)[idx])
        found, err = kernels.best_codes(score, known, self.codes, self._phases, self.max_errors,
                                        self.min_known, before)
        code[idx] = found
        errors[idx] = err
        return code, errors


class FrequencyMatcher(_ListsMatcher):
    """Blink frequency from the on/off runs of the last ``window`` bits, nearest code within
    ``tolerance`` (relative)."""

    def __init__(self, codes: CodeSet, fps: float, window: int = 30, tolerance: float = 0.2) -> None:
        if codes.frequency is None:
            raise ValueError("FrequencyMatcher needs frequency codes")
        self.freq = codes.frequency
        self.fps = fps
        self.window = window
        self.tolerance = tolerance

    @property
    def length(self) -> int:
        return self.window

    min_age = 8

    def estimate(self, bits: list[int] | NDArray[np.int8]) -> float | None:
        """Frequency (Hz) of a bit history: rising edges per second over the window (an edge
        across unknown bits counts at the first known on-bit after them)."""
        window = np.asarray(bits[-self.window:], dtype=np.int8)
        where = np.nonzero(window >= 0)[0]
        if len(where) < self.min_age:
            return None
        b = window[where]
        rises = where[1:][np.diff(b) == 1]
        if len(rises) >= 2:
            return self.fps * (len(rises) - 1) / (rises[-1] - rises[0])
        return None

    def match_windows(self, windows: NDArray[np.int8], ready: NDArray[np.bool_],
                      prior: NDArray[np.int64] | None = None) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Nearest code frequency per window (-1: none within the tolerance)."""
        code = np.full(len(windows), -1, dtype=np.int64)
        err = np.zeros(len(windows), dtype=np.int64)
        for i in np.nonzero(ready)[0]:
            f = self.estimate(windows[i])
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
