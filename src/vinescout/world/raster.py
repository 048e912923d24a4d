"""Rasterization of a ``World`` into a boolean occupancy grid (True = occupied).

Conservative, as in the paper: a cell is occupied when any part of it, the *closed*
square, touches an obstacle footprint. Cells that touch a footprint only along an edge
or at a corner are therefore occupied too; a planner that avoids occupied cells can never
graze an obstacle, whatever point of a cell the vehicle actually is at.

The test is exact for every footprint the world holds (circles and convex polygons),
computed band by band: for each grid row (a horizontal strip ``y in [ya, yb]``) the
footprint's intersection with the closed strip has an x-extent ``[lo, hi]`` (exact for a
convex set, since the strip is convex), and the cells of that row whose closed x-interval
meets ``[lo, hi]`` are exactly the cells that touch the footprint. All those runs are
then written at once through a difference array, so the 200x200 m field (2000x2000
cells) rasterizes in well under a second.

A tolerance of ``TOUCH_EPS`` (1 nm) is applied in favour of occupancy, so that a canopy
edge lying on a grid line marks the cells on both sides regardless of floating-point
noise in ``x0 + k * cell``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from vinescout.grid import L_CELL, GridSpec
from vinescout.world.model import Circle, World

TOUCH_EPS = 1e-9
"""Metres: a cell this close to a footprint (per axis) counts as touching it."""


def world_grid(world: World, cell: float = L_CELL) -> GridSpec:
    """The grid of ``cell``-sided cells whose lower-left corner is the world's (xmin, ymin)
    and that covers ``world.bounds`` (the last row/column may stick out by < one cell)."""
    return GridSpec.covering(*world.bounds, cell=cell)


def rasterize(
    world: World,
    grid: GridSpec | None = None,
    *,
    include_barrels: bool = True,
    cell: float = L_CELL,
) -> np.ndarray:
    """Boolean occupancy ``[row, col]`` of ``grid`` (default ``world_grid(world, cell)``).

    Vine-row canopies, posts and (with ``include_barrels``) barrels are marked; the
    global planner rasterizes without barrels, since it only knows the static map.
    ``grid`` may be any placement (a window, another cell size); footprints outside it
    are clipped, and ``cell`` is used only when ``grid`` is None. Cells outside
    ``world.bounds`` are not marked: the grid's extent is the limit of travel.
    """
    if grid is None:
        grid = world_grid(world, cell)
    circles: list[Circle] = list(world.posts)
    if include_barrels:
        circles += list(world.barrels)
    polygons = [np.asarray(r.footprint.exterior.coords, dtype=float) for r in world.rows if r.canopy_width > 0]
    return occupancy(grid, circles=circles, polygons=polygons)


def occupancy(
    grid: GridSpec,
    *,
    circles: Iterable[Circle] = (),
    polygons: Iterable[np.ndarray] = (),
) -> np.ndarray:
    """Conservative occupancy of ``grid`` by circles and convex polygons.

    ``polygons`` are (K, 2) vertex arrays (closed or not) of *convex* polygons, e.g. the
    exterior coordinates of a vine-row footprint; a non-convex polygon would be filled
    to its per-row x-extent (still conservative, no longer exact).
    """
    runs = [_circle_runs(grid, np.array([[c.x, c.y, c.radius] for c in circles], dtype=float).reshape(-1, 3))]
    runs += [_polygon_runs(grid, np.asarray(p, dtype=float)) for p in polygons]
    return _paint(grid, runs)


def circle_cells(grid: GridSpec, x: float, y: float, radius: float) -> tuple[slice, slice, np.ndarray]:
    """Occupancy of one circle in the smallest window of ``grid`` that holds it.

    Returns ``(rows, cols, mask)`` with ``mask`` the boolean window ``grid[rows, cols]``
    (empty slices when the circle misses the grid). Same rule as ``rasterize``; used to
    try candidate obstacles cheaply.
    """
    r_idx, lo, hi = _circle_runs(grid, np.array([[x, y, radius]], dtype=float))
    c_lo, c_hi = _col_range(grid, lo, hi)
    keep = c_lo <= c_hi
    r_idx, c_lo, c_hi = r_idx[keep], c_lo[keep], c_hi[keep]
    if len(r_idx) == 0:
        return slice(0, 0), slice(0, 0), np.zeros((0, 0), dtype=bool)
    r0, r1 = int(r_idx.min()), int(r_idx.max()) + 1
    k0, k1 = int(c_lo.min()), int(c_hi.max()) + 1
    cols = np.arange(k0, k1)
    mask = np.zeros((r1 - r0, k1 - k0), dtype=bool)
    mask[r_idx - r0] = (cols[None, :] >= c_lo[:, None]) & (cols[None, :] <= c_hi[:, None])
    return slice(r0, r1), slice(k0, k1), mask


# --- internals -------------------------------------------------------------------------

Runs = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(grid rows, x_lo, x_hi): per touched grid row, the footprint's x-extent in that strip."""


def _row_edges(grid: GridSpec, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper y of grid rows, dilated by the touch tolerance."""
    y0, h = grid.origin[1], grid.cell
    return y0 + rows * h - TOUCH_EPS, y0 + (rows + 1) * h + TOUCH_EPS


def _row_span(grid: GridSpec, ymin: np.ndarray, ymax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last grid row whose closed (dilated) strip meets [ymin, ymax], clipped."""
    y0, h = grid.origin[1], grid.cell
    first = np.ceil((ymin - TOUCH_EPS - y0) / h).astype(np.int64) - 1
    last = np.floor((ymax + TOUCH_EPS - y0) / h).astype(np.int64)
    return np.maximum(first, 0), np.minimum(last, grid.shape[0] - 1)


def _col_range(grid: GridSpec, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last column whose closed (dilated) x-interval meets [lo, hi], clipped."""
    x0, h = grid.origin[0], grid.cell
    first = np.ceil((lo - TOUCH_EPS - x0) / h).astype(np.int64) - 1
    last = np.floor((hi + TOUCH_EPS - x0) / h).astype(np.int64)
    return np.maximum(first, 0), np.minimum(last, grid.shape[1] - 1)


def _circle_runs(grid: GridSpec, cxyr: np.ndarray) -> Runs:
    """Runs of (N, 3) circles (x, y, radius), vectorised over circles and their strips."""
    if len(cxyr) == 0:
        return _no_runs()
    cx, cy, rad = cxyr[:, 0], cxyr[:, 1], cxyr[:, 2]
    first, last = _row_span(grid, cy - rad, cy + rad)
    n = int(max(0, (last - first).max(initial=-1) + 1))
    if n == 0:
        return _no_runs()
    rows = first[:, None] + np.arange(n)[None, :]
    valid = rows <= last[:, None]
    ya, yb = _row_edges(grid, rows)
    dy = np.maximum(np.maximum(ya - cy[:, None], cy[:, None] - yb), 0.0)
    half2 = rad[:, None] ** 2 - dy**2
    valid &= half2 >= 0
    half = np.sqrt(np.where(valid, half2, 0.0))
    x = np.broadcast_to(cx[:, None], rows.shape)
    return rows[valid], (x - half)[valid], (x + half)[valid]


def _polygon_runs(grid: GridSpec, xy: np.ndarray) -> Runs:
    """Runs of one convex polygon: per strip, the x-extent of the boundary inside it.

    The leftmost (rightmost) point of polygon-within-strip lies on the polygon's
    boundary, so clipping each edge to the strip and taking min/max x is exact.
    """
    if len(xy) >= 2 and np.array_equal(xy[0], xy[-1]):
        xy = xy[:-1]
    if len(xy) == 0:
        return _no_runs()
    first, last = _row_span(grid, np.array([xy[:, 1].min()]), np.array([xy[:, 1].max()]))
    first, last = int(first[0]), int(last[0])
    if last < first:
        return _no_runs()
    rows = np.arange(first, last + 1)
    ya, yb = _row_edges(grid, rows)
    ya, yb = ya[:, None], yb[:, None]
    p, q = xy, np.roll(xy, -1, axis=0)
    x1, y1, x2, y2 = p[:, 0], p[:, 1], q[:, 0], q[:, 1]
    flat = y1 == y2
    dyv = np.where(flat, 1.0, y2 - y1)
    ta = (ya - y1) / dyv
    tb = (yb - y1) / dyv
    t_lo = np.maximum(np.minimum(ta, tb), 0.0)
    t_hi = np.minimum(np.maximum(ta, tb), 1.0)
    hit = np.where(flat, (y1 >= ya) & (y1 <= yb), t_lo <= t_hi)
    t_lo = np.where(flat, 0.0, t_lo)
    t_hi = np.where(flat, 1.0, t_hi)

    def x_at(t: np.ndarray) -> np.ndarray:  # endpoints exactly, not x1 + 1 * (x2 - x1)
        return np.where(t <= 0.0, x1, np.where(t >= 1.0, x2, x1 + t * (x2 - x1)))

    xa, xb = x_at(t_lo), x_at(t_hi)
    lo = np.where(hit, np.minimum(xa, xb), np.inf).min(axis=1)
    hi = np.where(hit, np.maximum(xa, xb), -np.inf).max(axis=1)
    ok = lo <= hi
    return rows[ok], lo[ok], hi[ok]


def _no_runs() -> Runs:
    return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)


def _paint(grid: GridSpec, runs: Sequence[Runs]) -> np.ndarray:
    """Write all runs into one grid through a per-row difference array."""
    rows_n, cols_n = grid.shape
    diff = np.zeros((rows_n, cols_n + 1), dtype=np.int32)
    for rows, lo, hi in runs:
        if len(rows) == 0:
            continue
        c_lo, c_hi = _col_range(grid, lo, hi)
        keep = c_lo <= c_hi
        rows, c_lo, c_hi = rows[keep], c_lo[keep], c_hi[keep]
        np.add.at(diff, (rows, c_lo), 1)
        np.add.at(diff, (rows, c_hi + 1), -1)
    return np.cumsum(diff[:, :cols_n], axis=1) > 0
