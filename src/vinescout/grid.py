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


def safety_ring(occupied: np.ndarray, cells: int = 2) -> np.ndarray:
    """Cells within ``cells`` (Chebyshev distance) of an occupied cell, occupied ones excluded."""
    from scipy.ndimage import binary_dilation

    occupied = np.asarray(occupied, dtype=bool)
    if cells <= 0 or not occupied.any():
        return np.zeros_like(occupied)
    grown = binary_dilation(occupied, structure=np.ones((2 * cells + 1, 2 * cells + 1), dtype=bool))
    return grown & ~occupied


def polyline_cells(grid: GridSpec, xy: np.ndarray, inside_only: bool = True) -> np.ndarray:
    """Cells (K, 2) a metric polyline passes through, in order, without gaps.

    Conservative: where the line crosses a cell corner diagonally, both orthogonal
    neighbours are included, so the cells form a 4-connected chain (no obstacle can be
    "jumped" between two diagonal cells). Consecutive duplicates are removed.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    pts = [xy[:1]]
    for a, b in zip(xy[:-1], xy[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / (grid.cell / 8.0))))
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        pts.append(a + t * (b - a))
    cells = grid.to_cell(np.concatenate(pts))
    keep = np.ones(len(cells), dtype=bool)
    keep[1:] = np.any(cells[1:] != cells[:-1], axis=1)
    cells = cells[keep]
    if len(cells) > 1:
        out = [cells[:1]]
        for p, q in zip(cells[:-1], cells[1:]):
            if p[0] != q[0] and p[1] != q[1]:  # diagonal move: add both corner neighbours
                out.append(np.array([[p[0], q[1]], [q[0], p[1]]]))
            out.append(q[None])
        cells = np.concatenate(out)
    if inside_only:
        cells = cells[grid.contains(cells)]
    return cells.astype(np.int64)
