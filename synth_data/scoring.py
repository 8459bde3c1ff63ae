"""Decoded estimates scored against rendered truth: which rows name the wrong MAV, and which
(frame, MAV) pairs a decode covers. Camera frame, metres."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from synth_data.core import Frame


def identity_errors(rows: Iterable[tuple[int, int, NDArray[np.float64]]], frames: Sequence[Frame]
                    ) -> tuple[int, int, set[tuple[int, int]]]:
    """Rows ``(frame index into frames, code shown, position (3,))``: how many there are, how many
    name the wrong MAV (the code of the MAV nearest the position, among those with a LED in view
    in that frame, lit or dark, is another; or no MAV is in view), and the (frame, code) pairs of
    the right ones."""
    total, wrong, pairs = 0, 0, set()
    for k, code, pos in rows:
        total += 1
        truth = frames[k].truth
        seen = truth.visible
        best, best_d = None, np.inf
        for target in np.unique(truth.target[seen]):
            mine = seen & (truth.target == target)
            d = float(np.linalg.norm(truth.xyz[mine].mean(axis=0) - pos))
            if d < best_d:
                best, best_d = mine, d
        if best is None or int(np.bincount(truth.code[best]).argmax()) != code:
            wrong += 1
        else:
            pairs.add((int(k), int(code)))
    return total, wrong, pairs


def coverage(pairs: set[tuple[int, int]], reference: set[tuple[int, int]], frames: Iterable[int]) -> float:
    """The share of the ``reference`` (frame, code) pairs (a decode of every frame) in ``frames``
    (the frames a recording kept) that ``pairs`` (a decode of those frames) still has."""
    kept = set(int(k) for k in frames)
    wanted = {p for p in reference if p[0] in kept}
    return len(pairs & wanted) / max(len(wanted), 1)
