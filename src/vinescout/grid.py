"""Metric <-> cell conversions for every grid in the project (one place, per DESIGN).

Grids are numpy arrays indexed ``[row, col]``; row 0 is the lowest y, col 0 the lowest x.
A cell ``(r, c)`` covers ``[x0 + c*cell, x0 + (c+1)*cell) x [y0 + r*cell, y0 + (r+1)*cell)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

L_CELL = 0.1
"""Cell side in metres (the paper's ``L_cell``, equal to the drone's side)."""


class CellClass(IntEnum):
    """Occupancy classes of a local map (paper Table 2), ordered from cheapest to blocked."""

    GLOBAL_PATH = 0
    FREE = 1
    UNKNOWN = 2
    SAFETY = 3
    OBSTACLE = 4


@dataclass(frozen=True)
class GridSpec:
    """Placement of a regular grid in a metric frame.

    ``origin`` is the metric (x, y) of the lower-left corner of cell (0, 0).
    """

    origin: tuple[float, float]
    shape: tuple[int, int]
    cell: float = L_CELL

    @classmethod
    def covering(cls, xmin: float, ymin: float, xmax: float, ymax: float, cell: float = L_CELL) -> "GridSpec":
        """The smallest grid with lower-left corner at (xmin, ymin) that covers the box."""
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"empty box: ({xmin}, {ymin}) .. ({xmax}, {ymax})")
        cols = int(np.ceil((xmax - xmin) / cell - 1e-9))
        rows = int(np.ceil((ymax - ymin) / cell - 1e-9))
        return cls((float(xmin), float(ymin)), (rows, cols), float(cell))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the grid, matplotlib ``imshow`` order."""
        x0, y0 = self.origin
        return (x0, x0 + self.shape[1] * self.cell, y0, y0 + self.shape[0] * self.cell)

    def to_cell(self, xy: np.ndarray | tuple[float, float]) -> np.ndarray:
        """Metric points (..., 2) as (x, y) -> integer cells (..., 2) as (row, col). No bounds check."""
        p = np.asarray(xy, dtype=float)
        col = np.floor((p[..., 0] - self.origin[0]) / self.cell).astype(np.int64)
        row = np.floor((p[..., 1] - self.origin[1]) / self.cell).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def to_metric(self, rc: np.ndarray | tuple[int, int]) -> np.ndarray:
        """Cells (..., 2) as (row, col) -> metric cell centres (..., 2) as (x, y)."""
        c = np.asarray(rc, dtype=float)
        x = self.origin[0] + (c[..., 1] + 0.5) * self.cell
        y = self.origin[1] + (c[..., 0] + 0.5) * self.cell
        return np.stack([x, y], axis=-1)

    def contains(self, rc: np.ndarray | tuple[int, int]) -> np.ndarray | bool:
        """Whether cells (..., 2) lie inside the grid."""
        c = np.asarray(rc)
        return (c[..., 0] >= 0) & (c[..., 0] < self.shape[0]) & (c[..., 1] >= 0) & (c[..., 1] < self.shape[1])


def local_source_cell(grid: GridSpec) -> tuple[int, int]:
    """The drone's cell in a body-frame local map: middle of the rear edge, (rows // 2, 0)
    (the paper's source cell, written there as (floor(L_map / L_cell), 0))."""
    return (grid.shape[0] // 2, 0)


def safety_ring(occupied: np.ndarray, cells: int = 2) -> np.ndarray:
    """Cells within ``cells`` (Chebyshev distance) of an occupied cell, occupied ones excluded."""
    from scipy.ndimage import binary_dilation

    occupied = np.asarray(occupied, dtype=bool)
    if cells <= 0 or not occupied.any():
        return np.zeros_like(occupied)
    grown = binary_dilation(occupied, structure=np.ones((2 * cells + 1, 2 * cells + 1), dtype=bool))
    return grown & ~occupied


def _clip_segments(p0: np.ndarray, p1: np.ndarray, hi: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Liang-Barsky clip of segments (m, 2) to the box [0, hi[0]] x [0, hi[1]]; clipped ends + keep."""
    d = p1 - p0
    t0 = np.zeros(len(p0))
    t1 = np.ones(len(p0))
    keep = np.ones(len(p0), dtype=bool)
    for ax in range(2):
        for q, sgn in ((p0[:, ax], -1.0), (hi[ax] - p0[:, ax], 1.0)):  # -d t <= p0 ; d t <= hi - p0
            pk = sgn * d[:, ax]
            with np.errstate(divide="ignore", invalid="ignore"):
                r = q / pk
            par = pk == 0
            keep &= ~(par & (q < 0))
            t0 = np.where(~par & (pk < 0), np.maximum(t0, r), t0)
            t1 = np.where(~par & (pk > 0), np.minimum(t1, r), t1)
    keep &= t0 <= t1
    return p0 + t0[:, None] * d, p0 + t1[:, None] * d, keep


def polyline_cells(grid: GridSpec, xy: np.ndarray) -> np.ndarray:
    """Exact supercover of a metric polyline: every cell (K, 2) as (row, col) of ``grid``
    that a segment passes through, without gaps, clipped to the grid (unordered, unique).

    Vectorised over segments and crossings (no per-cell loop): a mission's global path has
    thousands of vertices and the local map is rebuilt for every ToF frame. Non-finite
    points break the polyline. A segment through an exact grid corner steps diagonally.
    """
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    pts = (pts - np.asarray(grid.origin)) / grid.cell  # continuous (col, row) units
    nr, nc = grid.shape
    ok = np.isfinite(pts).all(axis=1)
    a, b, keep = _clip_segments(pts[:-1], pts[1:], (nc, nr))
    keep &= ok[:-1] & ok[1:]
    a, b = a[keep], b[keep]
    if not len(a):
        return np.zeros((0, 2), dtype=np.int64)
    m = len(a)
    d = b - a
    ts = [np.zeros(m), np.ones(m)]
    segs = [np.arange(m), np.arange(m)]
    for ax in range(2):  # parameters where each segment crosses a grid line
        lo = np.minimum(a[:, ax], b[:, ax])
        hi = np.maximum(a[:, ax], b[:, ax])
        first = np.floor(lo).astype(np.int64) + 1
        cnt = np.maximum(np.ceil(hi).astype(np.int64) - first, 0)
        cnt[d[:, ax] == 0] = 0
        if cnt.sum() == 0:
            continue
        sid = np.repeat(np.arange(m), cnt)
        k = first[sid] + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        ts.append((k - a[sid, ax]) / d[sid, ax])
        segs.append(sid)
    t = np.concatenate(ts)
    sid = np.concatenate(segs)
    order = np.lexsort((t, sid))
    t, sid = t[order], sid[order]
    same = sid[1:] == sid[:-1]
    tm = np.concatenate([(t[1:] + t[:-1])[same] / 2.0, np.zeros(m), np.ones(m)])  # mid-pieces and ends
    sm = np.concatenate([sid[1:][same], np.arange(m), np.arange(m)])
    p = a[sm] + tm[:, None] * d[sm]
    col = np.clip(np.floor(p[:, 0]).astype(np.int64), 0, nc - 1)  # points on the far border stay in
    row = np.clip(np.floor(p[:, 1]).astype(np.int64), 0, nr - 1)
    return np.unique(np.stack([row, col], axis=1), axis=0)


def polyline_mask(grid: GridSpec, xy: np.ndarray) -> np.ndarray:
    """``polyline_cells`` as a boolean mask of ``grid.shape``."""
    mask = np.zeros(grid.shape, dtype=bool)
    c = polyline_cells(grid, xy)
    mask[c[:, 0], c[:, 1]] = True
    return mask
