"""Compiled loops (numba) of the decoder's per-frame work on few items: the bright pixels of
a frame, its blobs, a target's markers. Each is the loop its docstring's maths spells out;
the numpy versions they replace are the tests' references (``tests/uvdar``). Compiled on
first use and cached beside this file."""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

Vec = NDArray[np.float64]


@njit(cache=True)
def _find(parent: NDArray[np.int64], i: int) -> int:
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        parent[i], i = root, parent[i]
    return root


@njit(cache=True)
def _union(parent: NDArray[np.int64], a: int, b: int) -> None:
    ra, rb = _find(parent, a), _find(parent, b)
    if ra < rb:
        parent[rb] = ra
    elif rb < ra:
        parent[ra] = rb


@njit(cache=True)
def components(us: NDArray[np.int64], vs: NDArray[np.int64]) -> tuple[int, NDArray[np.int64]]:
    """8-connected components of pixels ``(u, v)`` given in raster order: (count, label per
    pixel, 0-based, numbered in raster order of each component's first pixel). Union-find:
    each pixel joins its left neighbour and its three neighbours in the row above, found by a
    pointer that walks that row's pixels."""
    n = len(us)
    parent = np.arange(n)
    row_start = 0  # first pixel of the current row
    above_start, above_end = 0, 0  # pixels of the row above the current one (end exclusive)
    p = 0
    for i in range(n):
        if i > 0 and vs[i] != vs[i - 1]:
            if vs[i] == vs[i - 1] + 1:
                above_start, above_end = row_start, i
            else:
                above_start, above_end = i, i
            row_start = i
            p = above_start
        u = us[i]
        if i > row_start and us[i - 1] == u - 1:
            _union(parent, i - 1, i)
        while p < above_end and us[p] < u - 1:
            p += 1
        q = p
        while q < above_end and us[q] <= u + 1:
            _union(parent, q, i)
            q += 1
    labels = np.empty(n, dtype=np.int64)
    label_of = np.full(n, -1, dtype=np.int64)
    count = 0
    for i in range(n):
        r = _find(parent, i)
        if label_of[r] < 0:
            label_of[r] = count
            count += 1
        labels[i] = label_of[r]
    return count, labels


@njit(cache=True)
def measure(values: NDArray[np.uint8], level: NDArray[np.uint8], tile: int, us: NDArray[np.int64],
            vs: NDArray[np.int64], labels: NDArray[np.int64], count: int
            ) -> tuple[Vec, Vec, NDArray[np.int64], NDArray[np.int64]]:
    """Per component of the pixels ``us, vs`` (values ``values``, same length): intensity-weighted
    centroid ``(n,2)`` (weights: the pixel above its cell's background, + 1e-6), summed weight
    (DN), area (px) and peak (DN)."""
    sums = np.zeros(count)
    su = np.zeros(count)
    sv = np.zeros(count)
    area = np.zeros(count, dtype=np.int64)
    peak = np.zeros(count, dtype=np.int64)
    for i in range(len(us)):
        u, v, k = us[i], vs[i], labels[i]
        value = np.int64(values[i])
        w = max(float(value) - float(level[v // tile, u // tile]), 0.0) + 1e-6
        sums[k] += w
        su[k] += w * u
        sv[k] += w * v
        area[k] += 1
        if value > peak[k]:
            peak[k] = value
    cent = np.empty((count, 2))
    for k in range(count):
        cent[k, 0] = su[k] / sums[k]
        cent[k, 1] = sv[k] / sums[k]
    return cent, sums, area, peak


@njit(cache=True)
def glare(uv: Vec, intensity: Vec, area: NDArray[np.int64], source_area: int, gap: float,
          ratio: float) -> NDArray[np.bool_]:
    """Blob i is glare of blob j when ``area_j >= source_area``, ``I_i <= ratio I_j`` and
    ``|c_i - c_j| <= r_i + 2 r_j + gap`` (r = sqrt(area / pi)); the cost follows the sources."""
    n = len(uv)
    out = np.zeros(n, dtype=np.bool_)
    radius = np.sqrt(area / np.pi)
    sources = np.nonzero(area >= source_area)[0]
    for i in range(n):
        for j in sources:
            if i != j and intensity[i] <= ratio * intensity[j]:
                du, dv = uv[i, 0] - uv[j, 0], uv[i, 1] - uv[j, 1]
                reach = radius[i] + 2.0 * radius[j] + gap
                if du * du + dv * dv <= reach * reach:
                    out[i] = True
                    break
    return out


@njit(cache=True)
def noise_sigma(img: NDArray[np.uint8], start: int, step: int) -> float:
    """Read-noise sigma (DN) of a frame: 1.4826 / sqrt 2 times the median absolute difference
    of horizontally adjacent pixels on a grid of ``step`` px (a 256-bin histogram)."""
    h, w = img.shape
    hist = np.zeros(256, dtype=np.int64)
    n = 0
    for v in range(start, h, step):
        for u in range(start, w - 1, step):
            hist[abs(np.int64(img[v, u]) - np.int64(img[v, u + 1]))] += 1
            n += 1
    if n == 0:
        return 0.0
    half, seen = n // 2, 0
    for d in range(256):
        seen += hist[d]
        if seen > half:
            return 1.4826 / np.sqrt(2.0) * d
    return 0.0


@njit(cache=True)
def positions(b: Vec, starts: NDArray[np.int64], mean: Vec, std: Vec, spot_count: int,
              default_range: float, default_range_std: float, bearing_std: float,
              spot_merge: float) -> tuple[Vec, Vec]:
    """``uvdar.pose.estimate_positions``: per target (rows ``starts[k]:starts[k+1]`` of the unit
    bearings ``b``), the centre bearing, the spots (single linkage within ``spot_merge`` rad),
    the angular spread, the range from the spread model and the covariance
    ``s_r^2 c c' + (r s_b)^2 (I - c c')``."""
    k_targets = len(starts) - 1
    pos = np.empty((k_targets, 3))
    cov = np.empty((k_targets, 3, 3))
    for k in range(k_targets):
        lo, hi = starts[k], starts[k + 1]
        m = hi - lo
        c = np.zeros(3)
        for i in range(lo, hi):
            c += b[i]
        c /= np.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        parent = np.arange(m)
        spread = 0.0
        for i in range(m):
            for j in range(i + 1, m):
                d = b[lo + i, 0] * b[lo + j, 0] + b[lo + i, 1] * b[lo + j, 1] + b[lo + i, 2] * b[lo + j, 2]
                ang = np.arccos(min(max(d, -1.0), 1.0))
                if ang > spread:
                    spread = ang
                if ang < spot_merge:
                    _union(parent, i, j)
        spots = 0
        for i in range(m):
            if _find(parent, i) == i:
                spots += 1
        kk = min(spots, spot_count)
        if kk >= 2 and np.isfinite(mean[kk]) and spread > 0:
            r = mean[kk] / spread
            s_r = np.hypot(std[kk] / spread, r * bearing_std / spread)
        else:
            r, s_r = default_range, default_range_std
        across = (r * bearing_std) ** 2
        for i in range(3):
            pos[k, i] = c[i] * r
            for j in range(3):
                cov[k, i, j] = (s_r * s_r - across) * c[i] * c[j] + (across if i == j else 0.0)
    return pos, cov


@njit(cache=True)
def best_codes(score: Vec, known: NDArray[np.int64], codes: int, phases: int, max_errors: int,
               min_known: int, prior: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Code per window from its template scores ``(r, codes * phases)`` (known bits - 2 errors):
    the code of fewest errors at its best phase when it has at most ``max_errors``, fewer than
    every other code, and the window ``min_known`` known bits; the ``prior`` code (-1: none)
    instead while it has as few errors as the best and at most ``max_errors``. Returns the code
    (-1: none) and its errors (the best's when none)."""
    r = score.shape[0]
    found = np.full(r, -1, dtype=np.int64)
    errors = np.zeros(r, dtype=np.int64)
    ham = np.empty(codes, dtype=np.int64)
    for i in range(r):
        for c in range(codes):
            top = score[i, c * phases]
            for p in range(1, phases):
                if score[i, c * phases + p] > top:
                    top = score[i, c * phases + p]
            ham[c] = np.int64(np.rint((known[i] - top) * 0.5))
        best, runner = 0, np.int64(1 << 30)
        for c in range(1, codes):
            if ham[c] < ham[best]:
                runner = ham[best]
                best = c
            elif ham[c] < runner:
                runner = ham[c]
        errors[i] = ham[best]
        if known[i] < min_known:
            continue
        if ham[best] <= max_errors and ham[best] < runner:
            found[i] = best
        before = prior[i]
        if before >= 0 and ham[before] <= ham[best] and ham[before] <= max_errors:
            found[i] = before
        if found[i] >= 0:
            errors[i] = ham[found[i]]
    return found, errors


@njit(cache=True)
def gated_pairs(uv: Vec, velocity: Vec, last_seen: NDArray[np.int64], frame: int, blobs: Vec,
                gate: Vec) -> tuple[NDArray[np.int64], NDArray[np.int64], Vec, bool]:
    """Track-marker pairs within each track's ``gate`` (px, ``(n,)``) of its prediction at
    ``frame`` (constant velocity: uv + velocity (frame - last_seen)): rows, columns and
    distances, and whether they are unambiguous (no track nor marker in two pairs: then
    matching them all is the assignment)."""
    n, m = len(uv), len(blobs)
    rows, cols, dist = [], [], []
    row_hits = np.zeros(n, dtype=np.int64)
    col_hits = np.zeros(m, dtype=np.int64)
    for i in range(n):
        dt = frame - last_seen[i]
        pu, pv = uv[i, 0] + velocity[i, 0] * dt, uv[i, 1] + velocity[i, 1] * dt
        for j in range(m):
            du, dv = pu - blobs[j, 0], pv - blobs[j, 1]
            d2 = du * du + dv * dv
            if d2 <= gate[i] * gate[i]:
                rows.append(i)
                cols.append(j)
                dist.append(np.sqrt(d2))
                row_hits[i] += 1
                col_hits[j] += 1
    simple = (row_hits.max() if n else 0) <= 1 and (col_hits.max() if m else 0) <= 1
    return (np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64), np.array(dist, dtype=np.float64),
            simple)


@njit(cache=True)
def apply_matches(uv: Vec, velocity: Vec, last_seen: NDArray[np.int64], intensity: Vec, jitter2: Vec,
                  hits: NDArray[np.int64], bits: NDArray[np.int8], rows: NDArray[np.int64],
                  cols: NDArray[np.int64], blobs: Vec, blob_intensity: Vec, frame: int, col: int,
                  alpha: float, beta: float, smoothing: float) -> NDArray[np.bool_]:
    """The alpha-beta update of each matched track ``rows[k]`` by marker ``cols[k]``, in place:
    r = z - x_pred; x = x_pred + alpha r; v += beta r / dt; jitter2 += smoothing (|r|^2 - jitter2);
    its bit of ``frame`` (column ``col``) on. Returns which markers were matched."""
    matched = np.zeros(len(blobs), dtype=np.bool_)
    for k in range(len(rows)):
        i, j = rows[k], cols[k]
        dt = frame - last_seen[i]
        step = max(dt, 1)
        r2 = 0.0
        for a in range(2):
            pred = uv[i, a] + velocity[i, a] * dt
            resid = blobs[j, a] - pred
            r2 += resid * resid
            uv[i, a] = pred + alpha * resid
            velocity[i, a] += beta * resid / step
        jitter2[i] += smoothing * (r2 - jitter2[i])
        last_seen[i] = frame
        intensity[i] = blob_intensity[j]
        bits[i, col] = 1
        hits[i] += 1
        matched[j] = True
    return matched


@njit(cache=True)
def light_blended(uv: Vec, velocity: Vec, last_seen: NDArray[np.int64], intensity: Vec,
                  hits: NDArray[np.int64], bits: NDArray[np.int8], frame: int, col: int, blobs: Vec,
                  blob_area: Vec, blob_intensity: Vec, matched: NDArray[np.bool_], rows: NDArray[np.int64],
                  cols: NDArray[np.int64], before: Vec, margin: float, ratio: float, use_ratio: bool) -> None:
    """``MarkerTracker._light_blended`` in place: each track left dark at ``frame`` whose
    prediction lies within a matched marker (its radius sqrt(area / pi) plus ``margin``) at
    least ``1 / ratio`` as bright as the track (with ``use_ratio``) is lit on its predicted
    path (bit of column ``col`` on); each track matched (``rows[k]`` to marker ``cols[k]``) to
    such a blend gets its intensity ``before`` the frame back."""
    m = len(blobs)
    blend = np.zeros(m, dtype=np.bool_)
    for i in range(len(last_seen)):
        if last_seen[i] == frame:
            continue
        dt = float(frame - last_seen[i])
        pu, pv = uv[i, 0] + velocity[i, 0] * dt, uv[i, 1] + velocity[i, 1] * dt
        inside = False
        for j in range(m):
            if not matched[j]:
                continue
            du, dv = pu - blobs[j, 0], pv - blobs[j, 1]
            if np.sqrt(du * du + dv * dv) <= np.sqrt(blob_area[j] / np.pi) + margin and (
                    not use_ratio or blob_intensity[j] * ratio >= intensity[i]):
                inside = True
                blend[j] = True
        if inside:
            uv[i, 0], uv[i, 1] = pu, pv
            last_seen[i] = frame
            bits[i, col] = 1
            hits[i] += 1
    for k in range(len(rows)):
        if blend[cols[k]]:
            intensity[rows[k]] = before[rows[k]]


@njit(cache=True)
def track_names(prev_ids: NDArray[np.int64], prev_origin: NDArray[np.int64],
                prev_run_target: NDArray[np.int64], prev_run: NDArray[np.int64],
                prev_label: NDArray[np.int64], ids: NDArray[np.int64], sel: NDArray[np.int64],
                target: NDArray[np.int64], shared: NDArray[np.int64], origin_frames: int, keep_names: bool,
                none: int
                ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64],
                           NDArray[np.bool_], NDArray[np.bool_]]:
    """The decoder's bookkeeping of each track (``UvdarDecoder._shared_groups``) carried from the
    tracks ``prev_ids`` to the tracks ``ids`` (both ascending; new ones start with ``none``) and
    updated by this frame's identified tracks ``sel`` showing ``target``: a track's run of
    frames on one unshared target, its origin once the run reaches ``origin_frames`` (and its
    instance label cleared). Returns the origin, run target, run and label per track, which of
    ``sel`` show a ``shared`` target, and which of ``sel`` keep their place (with ``keep_names``,
    a track known as one vehicle's that shows another's code does not)."""
    n = len(ids)
    origin = np.full(n, none, dtype=np.int64)
    run_target = np.full(n, none, dtype=np.int64)
    run = np.zeros(n, dtype=np.int64)
    label = np.full(n, none, dtype=np.int64)
    k = 0
    for i in range(n):
        while k < len(prev_ids) and prev_ids[k] < ids[i]:
            k += 1
        if k < len(prev_ids) and prev_ids[k] == ids[i]:
            origin[i], run_target[i] = prev_origin[k], prev_run_target[k]
            run[i], label[i] = prev_run[k], prev_label[k]
    is_shared = np.zeros(len(sel), dtype=np.bool_)
    keep = np.ones(len(sel), dtype=np.bool_)
    for q in range(len(sel)):
        tgt = target[q]
        for s in shared:
            if tgt == s:
                is_shared[q] = True
        if is_shared[q]:
            continue
        i = sel[q]
        run[i] = run[i] + 1 if run_target[i] == tgt else 1
        run_target[i] = tgt
        if run[i] >= origin_frames:
            origin[i] = tgt
            label[i] = none
        if keep_names and origin[i] != none and origin[i] != tgt:
            keep[q] = False
    return origin, run_target, run, label, is_shared, keep


@njit(cache=True)
def pair_matrix(rows: NDArray[np.int64], cols: NDArray[np.int64], dist: Vec, n: int, m: int,
                absent: float) -> tuple[NDArray[np.int64], NDArray[np.int64], Vec]:
    """The tracks and markers of the pairs, and their cost matrix (``absent`` where no pair)."""
    row_at = np.full(n, -1, dtype=np.int64)
    col_at = np.full(m, -1, dtype=np.int64)
    rows_in, cols_in = [], []
    for r in rows:
        if row_at[r] < 0:
            row_at[r] = len(rows_in)
            rows_in.append(r)
    for c in cols:
        if col_at[c] < 0:
            col_at[c] = len(cols_in)
            cols_in.append(c)
    cost = np.full((len(rows_in), len(cols_in)), absent)
    for k in range(len(rows)):
        cost[row_at[rows[k]], col_at[cols[k]]] = dist[k]
    return np.array(rows_in, dtype=np.int64), np.array(cols_in, dtype=np.int64), cost


@njit(cache=True)
def group_starts(keys: NDArray[np.int64]) -> NDArray[np.int64]:
    """Where each run of equal values of sorted ``keys`` starts, and ``len(keys)`` at the end."""
    out = [0]
    for i in range(1, len(keys)):
        if keys[i] != keys[i - 1]:
            out.append(i)
    if len(keys):
        out.append(len(keys))
    return np.array(out, dtype=np.int64)


@njit(cache=True)
def group_mode(values: NDArray[np.int64], starts: NDArray[np.int64]) -> NDArray[np.int64]:
    """The most frequent value (the least among ties) of each group ``starts[k]:starts[k+1]``."""
    k_groups = len(starts) - 1
    out = np.empty(k_groups, dtype=np.int64)
    for k in range(k_groups):
        best, best_n = -1, 0
        for i in range(starts[k], starts[k + 1]):
            n = 0
            for j in range(starts[k], starts[k + 1]):
                if values[j] == values[i]:
                    n += 1
            if n > best_n or (n == best_n and values[i] < best):
                best, best_n = values[i], n
        out[k] = best
    return out


@njit(cache=True)
def ring_test(img: NDArray[np.uint8], us: NDArray[np.int64], vs: NDArray[np.int64], ring: NDArray[np.int64],
              threshold: NDArray[np.int16], level: NDArray[np.uint8], tile: int,
              floor: int) -> NDArray[np.bool_]:
    """The FAST-like test of each pixel ``(u, v)`` (at least the ring's radius inside the frame):
    every pixel of the ring ``(k,2)`` (du, dv) is darker than it by half its cell's rise above
    the background, and by at least ``floor / 2``."""
    out = np.zeros(len(us), dtype=np.bool_)
    for i in range(len(us)):
        u, v = us[i], vs[i]
        margin = max((np.int64(threshold[v // tile, u // tile]) - np.int64(level[v // tile, u // tile])) // 2,
                     floor // 2)
        top = np.int64(img[v, u]) - margin
        ok = True
        for k in range(len(ring)):
            if np.int64(img[v + ring[k, 1], u + ring[k, 0]]) > top:
                ok = False
                break
        out[i] = ok
    return out


_WARM = False


@njit(cache=True)
def grid_from_blocks(out: NDArray[np.uint8], v0: int, u0: int, step: int, rows: NDArray[np.int64],
                     cols: NDArray[np.int64], pixels: NDArray[np.uint8], h: int, w: int) -> None:
    """Write into ``out`` ``(m0, m1)`` (the grid of rows ``v0 + step i``, columns ``u0 + step j``)
    the pixels of a sparse frame's blocks (``pixels`` ``(k, b, b)`` at block rows and columns
    ``rows``, ``cols``) that lie on it, inside the ``h`` x ``w`` frame."""
    m0, m1 = out.shape
    b = pixels.shape[1]
    for k in range(len(rows)):
        rb, cb = rows[k] * b, cols[k] * b
        r_end, c_end = min(rb + b, h), min(cb + b, w)
        i = 0 if rb <= v0 else (rb - v0 + step - 1) // step
        while i < m0 and v0 + step * i < r_end:
            j = 0 if cb <= u0 else (cb - u0 + step - 1) // step
            while j < m1 and u0 + step * j < c_end:
                out[i, j] = pixels[k, v0 + step * i - rb, u0 + step * j - cb]
                j += 1
            i += 1


@njit(cache=True)
def bright_in_blocks(rows: NDArray[np.int64], cols: NDArray[np.int64], pixels: NDArray[np.uint8], h: int,
                     w: int, level: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.uint8]]:
    """The pixels of a sparse frame's blocks above ``level`` (DN), inside the ``h`` x ``w`` frame:
    rows, columns and values, in raster order of the frame."""
    b = pixels.shape[1]
    n = 0
    for k in range(len(rows)):
        for r in range(b):
            for c in range(b):
                if pixels[k, r, c] > level:
                    n += 1
    flat = np.empty(n, np.int64)
    vals = np.empty(n, np.uint8)
    n = 0
    for k in range(len(rows)):
        for r in range(b):
            v = rows[k] * b + r
            for c in range(b):
                u = cols[k] * b + c
                if pixels[k, r, c] > level and v < h and u < w:
                    flat[n] = v * w + u
                    vals[n] = pixels[k, r, c]
                    n += 1
    order = np.argsort(flat[:n], kind="mergesort")
    flat, vals = flat[:n][order], vals[:n][order]
    return flat // w, flat % w, vals


def warm_up() -> None:
    """Compile (or load from the cache) every kernel once, on tiny inputs of the decoder's
    dtypes, so that no frame of a decode waits for it (once per process)."""
    global _WARM
    if _WARM:
        return
    i1 = np.array([0, 1], dtype=np.int64)
    img = np.zeros((8, 8), np.uint8)
    uv = np.zeros((2, 2))
    count, labels = components(i1, i1)
    measure(img[0, :2].copy(), img, 4, i1, i1, labels, count)
    glare(uv, np.ones(2), i1 + 20, 16, 2.0, 0.15)
    noise_sigma(img, 1, 2)
    positions(np.eye(3)[:2].copy(), i1 * 2, np.ones(4), np.ones(4), 3, 8.0, 6.0, 0.003, 0.004)
    best_codes(np.zeros((1, 4), np.float32), i1[:1], 2, 2, 1, 1, i1[:1] - 1)
    rows, cols, dist, _ = gated_pairs(uv, uv.copy(), i1.copy(), 1, uv.copy(), np.full(2, 8.0))
    pair_matrix(rows, cols, dist, 2, 2, 1e6)
    apply_matches(uv.copy(), uv.copy(), i1.copy(), np.ones(2), np.ones(2), i1.copy(),
                  np.zeros((2, 4), np.int8), i1, i1, uv, np.ones(2), 2, 1, 0.6, 0.3, 0.3)
    light_blended(uv.copy(), uv.copy(), i1.copy(), np.ones(2), i1.copy(), np.zeros((2, 4), np.int8), 2, 1, uv,
                  np.ones(2), np.ones(2), np.ones(2, dtype=np.bool_), i1, i1, np.ones(2), 2.0, 2.0, True)
    track_names(i1, i1, i1, i1, i1, i1, i1, i1, i1[:1], 3, True, -(1 << 62))
    group_starts(i1)
    group_mode(i1, i1 * 2)
    blocks = np.zeros((1, 4, 4), np.uint8)
    grid_from_blocks(np.zeros((2, 2), np.uint8), 1, 1, 2, i1[:1], i1[:1], blocks, 8, 8)
    bright_in_blocks(i1[:1], i1[:1], blocks, 8, 8, 50)
    ring_test(np.zeros((9, 9), np.uint8), i1 + 4, i1 + 4, np.array([[1, 0], [0, 1]], dtype=np.int64),
              np.zeros((3, 3), np.int16), np.zeros((3, 3), np.uint8), 4, 50)
    _WARM = True
