"""Sparse UV frames: the few square blocks of a frame where light was drawn, over a known base.

A UV frame of a swarm is almost all background: a renderer that knows the background can
hand over only the blocks its LEDs lit, and the decoder reads them without a pass over the
whole frame. ``SparseFrame`` holds those blocks (``block`` px squares on a grid aligned with
the frame's corner, raster order) and the base everything else is (a function of the pixel,
e.g. an analytic background with its noise) together with the highest value the base takes
anywhere. Every pixel of a sparse frame is defined: ``at`` reads any pixels, ``dense`` builds
the full ``(h, w)`` uint8 frame (video, ``render-uv``, detectors without a sparse path), and
the detector (``uvdar.detect``) gives the same markers on a sparse frame as on its dense one.

Pixels ``(u, v)`` = (column, row); DN.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from uvdar import kernels

Pixels = NDArray[np.uint8]
Index = NDArray[np.int64]
Base = Callable[[Index, Index], Pixels]  # (rows, cols) -> their values, any equal shapes


def _zero_base(vs: Index, us: Index) -> Pixels:
    return np.zeros(np.shape(vs), np.uint8)


@dataclass(frozen=True, eq=False)
class SparseFrame:
    """A ``shape`` = (h, w) uint8 frame given as ``k`` blocks over a base."""

    shape: tuple[int, int]
    block: int  # px, side of the blocks
    rows: Index  # (k,) block row of each block (raster order, no repeats)
    cols: Index  # (k,) block column
    pixels: Pixels = field(repr=False)  # (k, block, block) DN; parts beyond the frame's edge are ignored
    base: Base = field(repr=False)  # the frame's value wherever no block lies
    base_peak: int  # DN, no pixel of the base exceeds it

    def __post_init__(self) -> None:
        k, b = len(self.rows), self.block
        if b < 1 or np.shape(self.cols) != (k,) or np.shape(self.pixels) != (k, b, b):
            raise ValueError(f"SparseFrame: {k} blocks need cols (k,) and pixels (k, {b}, {b})")
        if self.pixels.dtype != np.uint8:
            raise ValueError("SparseFrame.pixels must be uint8")
        object.__setattr__(self, "shape", (int(self.shape[0]), int(self.shape[1])))

    dtype = np.dtype(np.uint8)
    ndim = 2

    @property
    def size(self) -> int:
        """Pixels of the frame."""
        return self.shape[0] * self.shape[1]

    @property
    def grid(self) -> tuple[int, int]:
        """Blocks per column and per row of the frame."""
        h, w = self.shape
        return -(-h // self.block), -(-w // self.block)

    def _slots(self) -> Index:
        """Per block of the grid (flattened): its index in ``pixels``, or -1 (computed once)."""
        slot = self.__dict__.get("_slot")
        if slot is None:
            gr, gc = self.grid
            slot = np.full(gr * gc, -1, np.int64)
            slot[self.rows * gc + self.cols] = np.arange(len(self.rows))
            object.__setattr__(self, "_slot", slot)
        return slot

    def at(self, vs: Index, us: Index) -> Pixels:
        """The values of the pixels at rows ``vs`` and columns ``us`` (equal shapes, inside)."""
        vs, us = np.asarray(vs, np.int64), np.asarray(us, np.int64)
        b = self.block
        out = np.asarray(self.base(vs, us), np.uint8)
        if len(self.rows):
            slot = self._slots()[(vs // b) * self.grid[1] + us // b]
            hit = slot >= 0
            if hit.any():
                out = out.copy()
                out[hit] = self.pixels[slot[hit], vs[hit] % b, us[hit] % b]
        return out

    def block_pixels(self) -> tuple[Index, Index, NDArray[np.bool_]]:
        """Rows and columns ``(k, block, block)`` of every block pixel, and which lie in the frame
        (computed once)."""
        got = self.__dict__.get("_coords")
        if got is None:
            b = self.block
            ar = np.arange(b)
            vs = np.broadcast_to(self.rows[:, None, None] * b + ar[None, :, None], self.pixels.shape)
            us = np.broadcast_to(self.cols[:, None, None] * b + ar[None, None, :], self.pixels.shape)
            got = vs, us, (vs < self.shape[0]) & (us < self.shape[1])
            object.__setattr__(self, "_coords", got)
        return got

    def at_grid(self, v0: int, u0: int, step: int, count: tuple[int, int]) -> Pixels:
        """The ``count`` = (rows, columns) pixels of the grid from row ``v0``, column ``u0``,
        every ``step`` px (``image[v0::step, u0::step]`` of the dense frame, cut to ``count``).
        A base with a ``grid(v0, u0, step, count)`` method reads it there directly."""
        grid = getattr(self.base, "grid", None)
        if grid is not None:
            out = np.array(grid(v0, u0, step, count), np.uint8)
        else:
            vv, uu = np.meshgrid(v0 + step * np.arange(count[0]), u0 + step * np.arange(count[1]),
                                 indexing="ij")
            out = np.array(self.base(vv, uu), np.uint8)
        if len(self.rows):
            kernels.grid_from_blocks(out, v0, u0, step, self.rows, self.cols, self.pixels, *self.shape)
        return out

    def dense(self) -> Pixels:
        """The full ``(h, w)`` uint8 frame."""
        h, w = self.shape
        vv, uu = np.mgrid[0:h, 0:w]
        image = np.asarray(self.base(vv, uu), np.uint8).reshape(h, w).copy()
        vs, us, inside = self.block_pixels()
        image[vs[inside], us[inside]] = self.pixels[inside]
        return image

    @staticmethod
    def whole(image: Pixels, block: int = 16) -> SparseFrame:
        """A dense ``(h, w)`` uint8 frame as a sparse one of all its blocks (no base left)."""
        img = np.asarray(image, np.uint8)
        h, w = img.shape
        gr, gc = -(-h // block), -(-w // block)
        padded = np.zeros((gr * block, gc * block), np.uint8)
        padded[:h, :w] = img
        pixels = padded.reshape(gr, block, gc, block).swapaxes(1, 2).reshape(-1, block, block)
        rows, cols = np.divmod(np.arange(gr * gc, dtype=np.int64), gc)
        return SparseFrame((h, w), block, rows, cols, np.ascontiguousarray(pixels), _zero_base, 0)
