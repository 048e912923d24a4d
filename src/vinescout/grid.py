"""Metric <-> cell conversions for every grid in the project (one place: docs/architecture.md, "Conventions").

Grids are numpy arrays indexed ``[row, col]``; row 0 is the lowest y, col 0 the lowest x.
A cell ``(r, c)`` covers ``[x0 + c*cell, x0 + (c+1)*cell) x [y0 + r*cell, y0 + (r+1)*cell)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from vinescout.errors import VinescoutError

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
            raise VinescoutError(f"empty box: ({xmin}, {ymin}) .. ({xmax}, {ymax})")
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


def _kernels():
    """The compiled kernels (``vinescout._kernels``), imported on first use: this module is
    imported everywhere, numba only where a raster is drawn."""
    global _KERNELS
    if _KERNELS is None:
        from vinescout import _kernels

        _KERNELS = _kernels
    return _KERNELS


_KERNELS = None


def safety_ring(occupied: np.ndarray, cells: int = 2) -> np.ndarray:
    """Cells within ``cells`` (Chebyshev distance) of an occupied cell, occupied ones excluded.

    A binary dilation by a (2 cells + 1)^2 square, outside the grid counting as free
    (``scipy.ndimage.binary_dilation``'s default), computed as two passes of spans.
    """
    occupied = np.asarray(occupied, dtype=bool)
    if cells <= 0 or not occupied.any():
        return np.zeros_like(occupied)
    if occupied.ndim != 2:
        raise VinescoutError(f"safety_ring: need a 2-D grid, got shape {occupied.shape}")
    return _kernels().chebyshev_ring(np.ascontiguousarray(occupied), int(cells))


def body_clearance(occupied: np.ndarray, radius: float, cell: float) -> np.ndarray:
    """Free cells whose centre lies closer than ``radius`` to an occupied cell's square.

    A planner that moves a point from cell centre to cell centre keeps a body of that
    radius clear only if it never enters these: with 0.1 m cells and the Crazyflie's
    0.065 m, the four side neighbours of every occupied cell (their centres are 0.05 m
    from its edge), not the diagonal ones (0.071 m from its corner).
    """
    occupied = np.asarray(occupied, dtype=bool)
    if occupied.ndim != 2:
        raise VinescoutError(f"body_clearance: need a 2-D grid, got shape {occupied.shape}")
    if not (math.isfinite(radius) and radius >= 0 and math.isfinite(cell) and cell > 0):
        raise VinescoutError(f"body_clearance: radius must be >= 0 and cell > 0, got {radius!r} and {cell!r}")
    k = int(math.ceil(radius / cell - 0.5 - 1e-12))
    if k <= 0 or not occupied.any():
        return np.zeros_like(occupied)
    if k > 50:
        raise VinescoutError(f"body_clearance: radius {radius} m is {k} cells of {cell} m; at most 50 cells")
    from scipy import ndimage  # here: most users of the grid never grow anything

    off = np.maximum(np.abs(np.arange(-k, k + 1)) - 0.5, 0.0) * cell
    footprint = np.hypot(off[:, None], off[None, :]) < radius
    return ndimage.binary_dilation(occupied, structure=footprint) & ~occupied


def polyline_cells(grid: GridSpec, xy: np.ndarray) -> np.ndarray:
    """Exact supercover of a metric polyline: every cell (K, 2) as (row, col) of ``grid``
    that a segment passes through, without gaps, clipped to the grid (unique, sorted by
    row then column).

    Per segment: Liang-Barsky clip to the grid, the parameters of its grid-line crossings,
    and the cells of its ends and of the midpoints between consecutive crossings (a
    compiled kernel: a mission's global path has thousands of vertices and the local map
    is rebuilt for every ToF frame). Non-finite points break the polyline. A segment
    through an exact grid corner steps diagonally.
    """
    pts = np.ascontiguousarray(np.asarray(xy, dtype=float).reshape(-1, 2))
    nr, nc = (int(v) for v in grid.shape)
    if len(pts) == 0 or nr <= 0 or nc <= 0:
        return np.zeros((0, 2), dtype=np.int64)
    ox, oy = (float(v) for v in grid.origin)
    return _kernels().supercover(pts, False, 0.0, 0.0, 1.0, 0.0, ox, oy, float(grid.cell), nr, nc)


def polyline_mask(grid: GridSpec, xy: np.ndarray) -> np.ndarray:
    """``polyline_cells`` as a boolean mask of ``grid.shape``."""
    mask = np.zeros(grid.shape, dtype=bool)
    c = polyline_cells(grid, xy)
    mask[c[:, 0], c[:, 1]] = True
    return mask
