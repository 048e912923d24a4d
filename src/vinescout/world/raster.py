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

A field that is not its bounding box (concave, with holes, in parts) marks every cell
that does not lie wholly inside it, band by band as well: each strip minus the field is
a set of pieces whose x-extents are the runs of cells that stick out (here the tolerance
goes the other way, so a field edge on a grid line leaves the cell inside it free).

Sizes are checked before anything is allocated: a grid of more than ``MAX_RASTER_CELLS``
cells is refused with ``GridTooLargeError``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import shapely

from vinescout.grid import L_CELL, GridSpec
from vinescout.world.model import Circle, World, WorldError

TOUCH_EPS = 1e-9
"""Metres: a cell this close to a footprint (per axis) counts as touching it."""

MAX_RASTER_CELLS = 16_000_000
"""Largest grid rasterized or planned on: 4000 x 4000 cells, a 400 x 400 m field at
0.1 m (four times the paper's 200 x 200 m vineyard). Raise it (``vinescout.world.raster.
MAX_RASTER_CELLS = ...``) only with the memory for it: about ``PLANNING_BYTES_PER_CELL``
bytes a cell while planning."""

PLANNING_BYTES_PER_CELL = 100
"""Peak bytes per cell of a coverage plan (occupancy, costs, safety ring, a whole-grid A*)."""


class GridTooLargeError(WorldError):
    """A grid past ``MAX_RASTER_CELLS``: refused before anything is allocated."""


def check_grid_size(shape: tuple[int, int], cell: float, what: str = "world") -> None:
    """Refuse a grid of more than ``MAX_RASTER_CELLS`` cells, naming the limit and how to raise it."""
    rows, cols = (int(v) for v in shape)
    n = rows * cols
    if n > MAX_RASTER_CELLS:
        gib = n * PLANNING_BYTES_PER_CELL / 2**30
        raise GridTooLargeError(
            f"{what}: a {rows} x {cols} grid of {cell:g} m cells ({n:.3g} cells, about {gib:.1f} GiB to plan on) "
            f"exceeds MAX_RASTER_CELLS = {MAX_RASTER_CELLS:,}; split the field into blocks, or raise "
            "vinescout.world.raster.MAX_RASTER_CELLS if the memory is there"
        )


def world_grid(world: World, cell: float = L_CELL) -> GridSpec:
    """The grid of ``cell``-sided cells whose lower-left corner is the world's (xmin, ymin)
    and that covers ``world.bounds`` (the last row/column may stick out by < one cell).

    Raises ``WorldError`` for a cell that is not a finite size > 0 and
    ``GridTooLargeError`` past ``MAX_RASTER_CELLS``.
    """
    if isinstance(cell, bool) or not (isinstance(cell, (int, float, np.floating)) and math.isfinite(cell) and cell > 0):
        raise WorldError(f"cell must be a finite size > 0 m, got {cell!r}")
    xmin, ymin, xmax, ymax = world.bounds
    what = f"world {world.name!r} ({xmax - xmin:g} x {ymax - ymin:g} m)"
    rows, cols = (ymax - ymin) / cell, (xmax - xmin) / cell
    if not rows * cols < 1e15:  # a cell so small that the counts overflow, or nearly
        raise GridTooLargeError(f"{what}: cells of {cell:g} m make some {rows * cols:.3g} cells, more than "
                                f"MAX_RASTER_CELLS = {MAX_RASTER_CELLS:,}; use a coarser cell, split the field "
                                "into blocks, or raise vinescout.world.raster.MAX_RASTER_CELLS")
    check_grid_size((math.ceil(rows - 1e-9), math.ceil(cols - 1e-9)), cell, what)
    return GridSpec.covering(*world.bounds, cell=cell)


def rasterize(
    world: World,
    grid: GridSpec | None = None,
    *,
    include_barrels: bool = True,
    include_outside: bool = True,
    cell: float = L_CELL,
) -> np.ndarray:
    """Boolean occupancy ``[row, col]`` of ``grid`` (default ``world_grid(world, cell)``).

    Vine-row canopies, posts and (with ``include_barrels``) barrels are marked; the
    global planner rasterizes without barrels, since it only knows the static map.
    ``grid`` may be any placement (a window, another cell size); footprints outside it
    are clipped, and ``cell`` is used only when ``grid`` is None. With
    ``include_outside``, a field that is not its bounding box also marks every cell not
    wholly inside it (holes included): out of bounds for planning. A box field marks
    nothing outside ``world.bounds``: the grid's extent is the limit of travel.
    """
    if grid is None:
        grid = world_grid(world, cell)
    check_grid_size(grid.shape, grid.cell, f"world {world.name!r}")
    circles: list[Circle] = list(world.posts)
    if include_barrels:
        circles += list(world.barrels)
    polygons = [np.asarray(r.footprint.exterior.coords, dtype=float) for r in world.rows if r.canopy_width > 0]
    runs = [_circle_runs(grid, _circle_array(circles))] + [_polygon_runs(grid, p) for p in polygons]
    if include_outside and not world.is_box:
        runs.append(_outside_runs(grid, world.boundary))
    return _paint(grid, runs)


def outside_cells(world: World, grid: GridSpec | None = None) -> np.ndarray:
    """Boolean ``[row, col]``: the cells of ``grid`` not wholly inside the field (none for a box field)."""
    if grid is None:
        grid = world_grid(world)
    check_grid_size(grid.shape, grid.cell, f"world {world.name!r}")
    if world.is_box:
        return np.zeros(grid.shape, dtype=bool)
    return _paint(grid, [_outside_runs(grid, world.boundary)])


def _circle_array(circles: Iterable[Circle]) -> np.ndarray:
    return np.array([[c.x, c.y, c.radius] for c in circles], dtype=float).reshape(-1, 3)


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


def _outside_runs(grid: GridSpec, field: shapely.Geometry) -> Runs:
    """Runs of the cells not wholly inside ``field``: per grid row, the x-extent of each
    piece of (strip minus field), the strip shrunk by the tolerance so that field edges
    on grid lines leave the cells inside free."""
    rows_n, cols_n = grid.shape
    rows = np.arange(rows_n)
    (x0, y0), h = grid.origin, grid.cell
    ya = y0 + rows * h + TOUCH_EPS
    yb = y0 + (rows + 1) * h - TOUCH_EPS
    strips = shapely.box(x0 - h, ya, x0 + (cols_n + 1) * h, yb)
    parts, idx = shapely.get_parts(shapely.difference(strips, field), return_index=True)
    b = shapely.bounds(parts)
    keep = (shapely.get_type_id(parts) == 3) & (b[:, 2] - b[:, 0] > 4 * TOUCH_EPS)
    b = b[keep]
    # the outside runs touch cells through their open interior only: shrink by the tolerance
    return idx[keep].astype(np.int64), b[:, 0] + 2 * TOUCH_EPS, b[:, 2] - 2 * TOUCH_EPS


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
