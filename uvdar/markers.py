"""UV LED layouts on a MAV and their blink codes (uvdar_core file formats).

Layout files: one LED per line, ``X Y Z Type Pitch Yaw signal_id`` (metres and
radians in the body frame: x forward, y left, z up; ``#`` starts a comment).
The LED's emission axis points along yaw about z, then pitch (positive pitch
tilts the axis down, as for a body's pitch).

Code files: one code per line, either a comma-separated bit sequence (one bit
per camera frame at the code's bit rate) or a frequency such as ``15Hz`` (a
square wave with 50 % duty). Code index ``k`` belongs to target ``k // s``, with
``s`` the number of distinct signal_ids of the layout.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvdar import DATA

Vec = NDArray[np.float64]

DEFAULT_LAYOUT = DATA / "quadrotor.txt"
DEFAULT_CODES = DATA / "manchesterPropeties.txt"
FREQUENCIES_2020 = DATA / "frequencies_2020.txt"


@dataclass(frozen=True, eq=False)
class LedLayout:
    """The LEDs of one MAV: one row each."""

    position: Vec  # (n,3) m, body frame
    direction: Vec  # (n,3) unit emission axes, body frame
    signal_id: NDArray[np.int64]  # (n,)
    led_type: NDArray[np.int64]  # (n,)

    def __post_init__(self) -> None:
        pos = np.asarray(self.position, dtype=np.float64).reshape(-1, 3)
        n = len(pos)
        direc = np.asarray(self.direction, dtype=np.float64).reshape(-1, 3)
        sig = np.asarray(self.signal_id, dtype=np.int64).reshape(-1)
        typ = np.asarray(self.led_type, dtype=np.int64).reshape(-1)
        if not (len(direc) == len(sig) == len(typ) == n):
            raise ValueError("LedLayout fields disagree in length")
        if n == 0:
            raise ValueError("an LED layout needs at least one LED")
        norms = np.linalg.norm(direc, axis=1)
        if np.any(norms < 1e-9):
            raise ValueError("LED directions must be non-zero")
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "direction", direc / norms[:, None])
        object.__setattr__(self, "signal_id", sig)
        object.__setattr__(self, "led_type", typ)

    def __len__(self) -> int:
        return len(self.position)

    @property
    def signals(self) -> NDArray[np.int64]:
        """The distinct signal ids, sorted; ``len`` is the signals per target ``s``."""
        return np.unique(self.signal_id)

    @property
    def signal_index(self) -> NDArray[np.int64]:
        """Per LED, the rank ``(n,)`` of its signal_id among ``signals`` (0..s-1)."""
        return np.searchsorted(self.signals, self.signal_id)

    @staticmethod
    def from_angles(xyz: ArrayLike, pitch: ArrayLike, yaw: ArrayLike, signal_id: ArrayLike,
                    led_type: ArrayLike | None = None) -> LedLayout:
        """Layout from positions ``(n,3)``, pitch and yaw ``(n,)`` (rad) and signal ids."""
        pitch = np.asarray(pitch, dtype=np.float64)
        yaw = np.asarray(yaw, dtype=np.float64)
        direction = np.column_stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw),
                                     -np.sin(pitch)])
        sig = np.asarray(signal_id)
        return LedLayout(xyz, direction, sig, np.zeros(len(sig)) if led_type is None else led_type)


def load_layout(path: str | Path = DEFAULT_LAYOUT) -> LedLayout:
    """Read a uvdar_core LED layout file; raises ValueError naming the file and line."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such LED layout file")
    rows = []
    for number, line in enumerate(p.read_text().splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        fields = body.split()
        if len(fields) != 7:
            raise ValueError(f"{p}:{number}: expected 7 fields 'X Y Z Type Pitch Yaw signal_id', "
                             f"got {len(fields)}")
        try:
            rows.append([float(f) for f in fields])
        except ValueError:
            raise ValueError(f"{p}:{number}: not a number in {body!r}") from None
    if not rows:
        raise ValueError(f"{p}: no LEDs in layout file")
    a = np.asarray(rows)
    return LedLayout.from_angles(a[:, :3], a[:, 4], a[:, 5], a[:, 6].astype(np.int64),
                                 a[:, 3].astype(np.int64))


@dataclass(frozen=True, eq=False)
class CodeSet:
    """Blink codes: bit sequences (``bits``) or square-wave frequencies (``frequency``)."""

    bits: tuple[NDArray[np.bool_], ...] | None = None  # per code, one bit per frame
    frequency: Vec | None = None  # (k,) Hz
    bit_rate: float = 60.0  # Hz, bits per second of the sequences (the camera's frame rate)

    def __post_init__(self) -> None:
        if (self.bits is None) == (self.frequency is None):
            raise ValueError("a CodeSet holds either bit sequences or frequencies")
        if not self.bit_rate > 0:
            raise ValueError(f"bit rate must be positive, got {self.bit_rate}")
        if self.bits is not None:
            seqs = tuple(np.asarray(b, dtype=bool).ravel() for b in self.bits)
            if not seqs or any(len(s) == 0 for s in seqs):
                raise ValueError("empty code")
            object.__setattr__(self, "bits", seqs)
            lengths = np.array([len(b) for b in seqs])
            table = np.zeros((len(seqs), lengths.max()), dtype=bool)
            for i, b in enumerate(seqs):
                table[i, : len(b)] = b
            object.__setattr__(self, "_lengths", lengths)
            object.__setattr__(self, "_table", table)
        else:
            f = np.asarray(self.frequency, dtype=np.float64).ravel()
            if len(f) == 0 or np.any(~(f > 0)):
                raise ValueError("frequencies must be positive")
            object.__setattr__(self, "frequency", f)

    def __len__(self) -> int:
        return len(self.bits) if self.bits is not None else len(self.frequency)

    def is_on(self, code: ArrayLike, t: ArrayLike) -> NDArray[np.bool_]:
        """LED state for code indices and times (s), broadcast together."""
        code_arr, tt = np.broadcast_arrays(np.asarray(code, dtype=np.int64),
                                           np.asarray(t, dtype=np.float64))
        if np.any((code_arr < 0) | (code_arr >= len(self))):
            raise ValueError(f"code index out of range 0..{len(self) - 1}")
        if self.frequency is not None:
            phase = tt * self.frequency[code_arr]
            return (phase - np.floor(phase)) < 0.5
        bit = np.floor(tt * self.bit_rate).astype(np.int64) % self._lengths[code_arr]
        return self._table[code_arr, bit]


_FREQ = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*hz\s*$", re.IGNORECASE)


def load_codes(path: str | Path = DEFAULT_CODES, bit_rate: float = 60.0) -> CodeSet:
    """Read a code file (bit sequences or frequencies); raises ValueError naming the line."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such code file")
    bits: list[list[int]] = []
    freqs: list[float] = []
    for number, line in enumerate(p.read_text().splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        m = _FREQ.match(body)
        if m:
            freqs.append(float(m.group(1)))
            continue
        try:
            seq = [int(tok) for tok in body.split(",")]
        except ValueError:
            raise ValueError(f"{p}:{number}: expected '0,1,...' bits or a frequency like '15Hz', "
                             f"got {body!r}") from None
        if any(b not in (0, 1) for b in seq):
            raise ValueError(f"{p}:{number}: bits must be 0 or 1")
        bits.append(seq)
    if bits and freqs:
        raise ValueError(f"{p}: mixes bit sequences and frequencies")
    if not bits and not freqs:
        raise ValueError(f"{p}: empty code file")
    if freqs:
        if any(f <= 0 for f in freqs):
            raise ValueError(f"{p}: frequencies must be positive")
        return CodeSet(frequency=np.asarray(freqs), bit_rate=bit_rate)
    return CodeSet(bits=tuple(np.asarray(b, dtype=bool) for b in bits), bit_rate=bit_rate)


def _max_cyclic_run(bits: NDArray[np.bool_]) -> int:
    """Longest run of equal bits in a cyclic sequence."""
    if bits.all() or not bits.any():
        return len(bits)
    start = int(np.nonzero(bits != bits[-1])[0][0])  # rotate so that a run starts at 0
    b = np.roll(bits, -start)
    edges = np.nonzero(np.diff(b.astype(np.int8)))[0]
    runs = np.diff(np.concatenate([[-1], edges, [len(b) - 1]]))
    return int(runs.max())


def generate_codes(count: int, length: int = 20, min_distance: int = 3, max_run: int = 3, seed: int = 0,
                   bit_rate: float = 60.0, attempts: int = 200_000) -> CodeSet:
    """``count`` cyclic blink sequences of ``length`` bits in the manner of the UVDAR
    sequence files (e.g. ``TBS-L14-P0.5-HD3-NO3-NZ3``): every rotation of every code is at
    least ``min_distance`` bits from every rotation of every other code and from its own
    other rotations, no run of equal bits is longer than ``max_run``, half the bits are on.
    Found by a seeded greedy search; ValueError if ``attempts`` candidates are not enough."""
    if count < 1 or length < 4 or min_distance < 1 or max_run < 1:
        raise ValueError("count >= 1, length >= 4, min_distance >= 1 and max_run >= 1 are needed")
    rng = np.random.default_rng(seed)
    shifts = np.arange(length)
    rotations = np.zeros((0, length), dtype=bool)  # every rotation of every accepted code
    codes: list[NDArray[np.bool_]] = []
    for _ in range(attempts):
        c = np.zeros(length, dtype=bool)
        c[rng.choice(length, length // 2, replace=False)] = True
        if _max_cyclic_run(c) > max_run:
            continue
        own = np.stack([np.roll(c, k) for k in shifts])
        if (own[1:] != c).sum(axis=1).min() < min_distance:
            continue  # a rotation of itself would be confused with another phase
        if len(rotations) and (rotations != c).sum(axis=1).min() < min_distance:
            continue
        codes.append(c)
        rotations = np.vstack([rotations, own])
        if len(codes) == count:
            return CodeSet(bits=tuple(codes), bit_rate=bit_rate)
    raise ValueError(f"found only {len(codes)} of {count} codes of {length} bits with distance "
                     f"{min_distance}; allow longer codes")


@dataclass(frozen=True, eq=False)
class CodeBook:
    """Which codes each MAV shows: identity, the shared active-mode code f_AM, the predator's.

    ``active_target`` and ``predator_target`` are target indices reserved for the
    active-mode code (section 4.4.2) and the predator's own code.
    """

    codes: CodeSet
    signals_per_target: int = 1
    active_target: int = -1  # -1: the last target of the code set
    predator_target: int | None = -2  # -2: the one before; None: no predator code

    def __post_init__(self) -> None:
        if self.signals_per_target < 1:
            raise ValueError("signals_per_target must be at least 1")
        n = self.n_targets
        if n < 2:
            raise ValueError(f"{len(self.codes)} codes give {n} target(s); need at least 2")
        object.__setattr__(self, "active_target", self.active_target % n)
        if self.predator_target is not None:
            object.__setattr__(self, "predator_target", self.predator_target % n)
            if self.predator_target == self.active_target:
                raise ValueError("the predator and the active mode need different codes")

    @property
    def n_targets(self) -> int:
        """How many targets the code set can tell apart."""
        return len(self.codes) // self.signals_per_target

    @property
    def identities(self) -> list[int]:
        """Target indices free for MAV identities."""
        return [k for k in range(self.n_targets) if k not in (self.active_target, self.predator_target)]

    def code_indices(self, target: int) -> NDArray[np.int64]:
        """Code indices ``(s,)`` of a target, one per signal id (target = code // s)."""
        if not 0 <= target < self.n_targets:
            raise ValueError(f"target {target} out of range 0..{self.n_targets - 1}")
        s = self.signals_per_target
        return np.arange(target * s, (target + 1) * s, dtype=np.int64)

    def target_of(self, code: ArrayLike) -> NDArray[np.int64]:
        """Target of code indices (k // s)."""
        return np.asarray(code, dtype=np.int64) // self.signals_per_target
