"""Random barrel placement for the obstacle experiments (paper Table 5).

Barrels are cylinders of 1 m^2 footprint dropped uniformly at random in the map,
"without overlapping waypoints and checking that there is always at least one path
available to reach the next waypoint of the path". Here that is made exact on the same
rasterized grid the planners use, for a drone of the Crazyflie's width flying with some
room on either side: connectivity is checked with every obstacle grown by the drone's
half-width plus ``PASSAGE_MARGIN``, so the path that must exist is a passage a drone
can fly, not a gap its body fits into with a centimetre to spare.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
import shapely
from scipy import ndimage

from vinescout.errors import VinescoutError
from vinescout.grid import L_CELL, GridSpec, safety_ring
from vinescout.world.model import BARREL_AREA, BARREL_HEIGHT, BARREL_RADIUS, DRONE_RADIUS, Circle, World
from vinescout.world.raster import circle_cells, rasterize, world_grid

WAYPOINT_CLEARANCE = 0.15
"""Metres between a barrel's footprint and any waypoint. Larger than the diagonal of a
0.1 m cell (0.1414 m), so a barrel never touches the cell a waypoint lies in."""

PASSAGE_MARGIN = 0.10
"""Metres of room on each side of the drone's body that the guaranteed path keeps
(passages at least 2 x (0.065 + 0.10) = 0.33 m wide). Why not 0: the check for the body
alone lets a barrel leave a slot barely wider than the Crazyflie's 13 cm as an aisle's
only way through; a drone that holds its position to a few centimetres and sees the barrels
through 5.6 deg ToF cones treats such a slot as a wall, and so do the planners' safety
rings. In Env 3 at 10 %, 20 layouts each (``vinescout reproduce waypoints --envs 3
--densities 10 --planners WM,known,oracle --seeds 20 [--passage-margin 0]``), WM reached
51 % of the waypoints on body-only layouts (one collision, one flight given up) and 67 %
with this margin (none); the oracle 97 % and 99 %. ``passage_margin=0`` gives the
body-only layouts."""
MAX_PASSAGE_MARGIN = 1.0
"""Largest passage margin a layout takes (m): 2 m passages, wider than most aisles."""


def passage_margin_problem(margin) -> str | None:
    """What is wrong with a ``passage_margin`` option, or None (one rule for every caller)."""
    if isinstance(margin, bool) or not (isinstance(margin, (int, float)) and math.isfinite(margin)
                                        and 0 <= margin <= MAX_PASSAGE_MARGIN):
        return f"passage_margin must be a number of metres in [0, {MAX_PASSAGE_MARGIN:g}], got {margin!r}"
    return None


_FOUR = ndimage.generate_binary_structure(2, 1)


class BarrelPlacementError(VinescoutError):
    """The requested barrels could not be placed (a bad option, too many, or attempts exhausted)."""

    def __init__(self, message: str, placed: int = 0, requested: int = 0) -> None:
        super().__init__(message)
        self.placed = placed
        self.requested = requested


def barrel_count(world: World, percent: float) -> int:
    """Barrels covering ``percent`` of the field's area: round(p/100 * A / 1 m^2).

    ``A`` is the field polygon's area (holes excluded), the bounds' width x height for a
    box field. Rounds half up (not to even), so counts do not jump oddly between nearby
    percents. 10 % of Env 3 (1600 m^2) is 160 barrels, as in the paper.
    """
    if not (_is_real(percent) and math.isfinite(percent) and 0.0 <= percent <= 100.0):
        raise BarrelPlacementError(f"percent must be a number in [0, 100], got {percent!r}")
    return int(math.floor(percent / 100.0 * world.area / BARREL_AREA + 0.5))


def _what_fits(percent: float | None, n: int, fit: int) -> str:
    """How much of the area the barrels that fit cover, where they were asked by percent."""
    if percent is None or n <= 0:
        return ""
    return f"; only about {percent * min(fit, n) / n:.3g} % fit in this draw: ask for less"


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _check_options(count: Any, radius: float, height: float, clearance: float, max_attempts: Any,
                   drone_radius: float, passage_margin: float = 0.0) -> None:
    """``BarrelPlacementError`` naming the first option that is not a usable value."""
    if count is not None and not (isinstance(count, numbers.Integral) and not isinstance(count, bool) and count >= 0):
        raise BarrelPlacementError(f"count must be an integer >= 0, got {count!r}")
    for name, v, positive in (("radius", radius, True), ("height", height, True), ("clearance", clearance, False),
                              ("drone_radius", drone_radius, False), ("passage_margin", passage_margin, False)):
        if not (_is_real(v) and math.isfinite(v) and (v > 0 if positive else v >= 0)):
            raise BarrelPlacementError(f"{name} must be a finite number {'> 0' if positive else '>= 0'}, got {v!r}")
    if max_attempts is not None and not (isinstance(max_attempts, numbers.Integral) and max_attempts >= 0):
        raise BarrelPlacementError(f"max_attempts must be an integer >= 0, got {max_attempts!r}")


def place_barrels(
    world: World,
    percent: float | None,
    waypoints: np.ndarray,
    rng: np.random.Generator,
    *,
    count: int | None = None,
    clearance: float = WAYPOINT_CLEARANCE,
    max_attempts: int | None = None,
    cell: float = L_CELL,
    radius: float = BARREL_RADIUS,
    height: float = BARREL_HEIGHT,
    drone_radius: float = DRONE_RADIUS,
    passage_margin: float = PASSAGE_MARGIN,
) -> World:
    """``world`` with barrels covering ``percent`` of its area (or exactly ``count`` of them).

    ``waypoints`` is (N, 2) metric x, y in visiting order (extra columns, e.g. z and
    yaw of a 4-DoF path, are ignored). Give either ``percent`` or ``count=`` (then pass
    ``percent=None``). Any barrels already in ``world`` are replaced. Each barrel is a
    circle of ``radius`` whose centre is drawn uniformly so that it lies fully inside
    the bounds, and it is kept only if

    - it lies wholly inside the field polygon (off its holes), when the field is not a box;

    - it does not overlap the rows, the posts or the barrels placed before it;
    - its footprint stays ``clearance`` metres away from every waypoint;
    - on the conservative raster (``cell``) of all obstacles grown by ``drone_radius +
      passage_margin`` (the configuration space of a drone with that room on each side:
      rows and posts grown by whole cells, barrels by their radius), every waypoint
      ``i + 1`` stays reachable from waypoint ``i``; the waypoints' own cells count as
      free, the field's edge is a wall. A passage narrower than ``2 * (drone_radius +
      passage_margin)`` is therefore closed, and so is one a little wider where the cells
      fall badly; both 0 check for a point.

    Reachability: the planners move on the 8-connected grid without corner cutting (a
    diagonal step needs both orthogonal neighbours free). Such a diagonal step can be
    replaced by the two orthogonal steps through either neighbour, and every orthogonal
    step is also an 8-connected step, so two free cells are joined by an 8-connected
    no-corner-cutting path exactly when they are in the same 4-connected component of
    free cells. Components are therefore labelled with 4-connectivity.

    To stay fast the check is local first: the new cells can only cut paths that pass
    through them, and every such path can be rerouted if all free cells bordering the
    new cells are 4-connected to each other within a small window around the barrel.
    Only when that local test fails is the whole grid relabelled (exact either way).

    Deterministic for a given ``rng`` state. Raises ``BarrelPlacementError`` (a
    ``VinescoutError``) naming the option for a bad option; when the barrels cannot fit
    the free area, or after ``max_attempts`` draws (default ``1000 + 100 * count``); when
    a waypoint is outside the field, on an obstacle, or not reachable from the previous
    one even without barrels.
    """
    if (percent is None) == (count is None):
        raise BarrelPlacementError("give exactly one of percent or count")
    if not isinstance(rng, np.random.Generator):  # a seed is made into one by the caller, on purpose
        raise BarrelPlacementError(f"rng must be a numpy Generator (numpy.random.default_rng(seed)), got "
                                   f"{type(rng).__name__}")
    _check_options(count, radius, height, clearance, max_attempts, drone_radius, passage_margin)
    reach = drone_radius + passage_margin  # the half-width of the passage that must stay open
    n = barrel_count(world, percent) if count is None else int(count)
    wp = _waypoints_xy(waypoints)
    base_world = world.with_barrels(())
    grid = world_grid(base_world, cell)
    body = rasterize(base_world, grid)  # the obstacles themselves (waypoints must be off them)
    occ = _grown(body, reach, grid.cell)  # where the passage's centre line cannot be
    wp_cells = _check_waypoints(base_world, grid, body, wp)
    occ[wp_cells[:, 0], wp_cells[:, 1]] = False
    _check_connected(occ, wp_cells, reach)
    if n == 0:
        return base_world

    asked = "" if percent is None else f"percent {percent:g}: "
    xmin, ymin, xmax, ymax = world.bounds
    if xmax - xmin < 2 * radius or ymax - ymin < 2 * radius:
        raise BarrelPlacementError(f"{asked}placed 0 of {n} barrels: the world is smaller than one barrel", 0, n)
    free_area = float((~body).sum()) * grid.cell**2
    need = n * math.pi * radius**2
    if need > free_area:
        raise BarrelPlacementError(
            f"{asked}placed 0 of {n} barrels: they need {need:.1f} m^2 but only {free_area:.1f} m^2 "
            f"of the {world.area:.1f} m^2 field is free of rows and posts"
            + _what_fits(percent, n, int(free_area / (math.pi * radius**2))),
            0,
            n,
        )
    budget = 1000 + 100 * n if max_attempts is None else int(max_attempts)

    inside = _barrel_centres(world, radius)
    rows = [r.footprint for r in world.rows if r.canopy_width > 0]
    tree = shapely.STRtree(rows) if rows else None
    posts = np.array([[p.x, p.y, p.radius] for p in world.posts], dtype=float).reshape(-1, 3)
    placed = np.zeros((n, 2))
    k = 0
    pairs = (wp_cells[:-1], wp_cells[1:]) if len(wp_cells) > 1 else None
    wp_flat = np.ravel_multi_index(wp_cells.T, grid.shape) if len(wp_cells) else np.zeros(0, np.int64)
    attempts = 0
    while k < n:
        if attempts >= budget:
            raise BarrelPlacementError(
                f"{asked}placed {k} of {n} barrels: no valid position found in {budget} attempts "
                "(free space too fragmented, or too crowded to keep the waypoints connected)"
                + _what_fits(percent, n, k),
                k,
                n,
            )
        attempts += 1
        x = float(rng.uniform(xmin + radius, xmax - radius))
        y = float(rng.uniform(ymin + radius, ymax - radius))
        if inside is not None and not shapely.contains_xy(inside, x, y):
            continue
        if k and np.any(np.hypot(placed[:k, 0] - x, placed[:k, 1] - y) < 2 * radius):
            continue
        if len(wp) and np.any(np.hypot(wp[:, 0] - x, wp[:, 1] - y) < radius + clearance):
            continue
        if len(posts) and np.any(np.hypot(posts[:, 0] - x, posts[:, 1] - y) < radius + posts[:, 2]):
            continue
        if tree is not None and _touches_rows(tree, x, y, radius):
            continue
        rs, cs, mask = circle_cells(grid, x, y, radius + reach)
        window = occ[rs, cs]
        new = mask & ~window
        if new.any():
            if np.any(np.isin(wp_flat, _flat_cells(grid, rs, cs, new))):
                continue
            if not _locally_harmless(occ, rs, cs, new) and not _still_connected(occ, rs, cs, new, pairs):
                continue
            window |= mask  # view into occ
        placed[k] = (x, y)
        k += 1
    barrels = tuple(Circle(float(px), float(py), float(radius), float(height)) for px, py in placed)
    return base_world.with_barrels(barrels)


def _barrel_centres(world: World, radius: float) -> shapely.Geometry | None:
    """Where a barrel's centre may lie so that its disk stays inside the field (None: a
    box field, whose draw range already keeps it inside)."""
    if world.is_box:
        return None
    inner = world.boundary.buffer(-radius)
    if inner.is_empty:
        raise BarrelPlacementError(f"the field of {world.name!r} is nowhere wide enough for a barrel of radius "
                                   f"{radius:g} m")
    shapely.prepare(inner)
    return inner


def _waypoints_xy(waypoints: np.ndarray) -> np.ndarray:
    """(N, 2) x, y of waypoints given as (N, >= 2) rows (extra columns such as z and yaw
    are ignored) or as one (2,) point."""
    try:
        a = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError) as e:
        raise BarrelPlacementError(f"waypoints must be an (N, 2) array of metric x, y: {e}") from None
    if a.size == 0:
        return np.zeros((0, 2))
    if a.ndim == 1 and a.shape[0] >= 2:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] < 2:
        raise BarrelPlacementError(f"waypoints must be an (N, 2) array of metric x, y, got shape {a.shape}")
    return np.ascontiguousarray(a[:, :2])


def _check_waypoints(world: World, grid: GridSpec, occ: np.ndarray, wp: np.ndarray) -> np.ndarray:
    """Waypoint cells (N, 2); ``BarrelPlacementError`` naming the first waypoint that cannot work."""
    if not np.all(np.isfinite(wp)):
        i = int(np.nonzero(~np.all(np.isfinite(wp), axis=1))[0][0])
        raise BarrelPlacementError(f"waypoint {i} is not finite: {wp[i].tolist()}")
    xmin, ymin, xmax, ymax = world.bounds
    cells = grid.to_cell(wp) if len(wp) else np.zeros((0, 2), dtype=np.int64)
    in_field = shapely.covers(world.boundary, shapely.points(wp)) if len(wp) else np.zeros(0, bool)
    for i, ((x, y), rc) in enumerate(zip(wp, cells)):
        if not (xmin <= x <= xmax and ymin <= y <= ymax) or not grid.contains(rc):
            raise BarrelPlacementError(f"waypoint {i} at ({x:.3f}, {y:.3f}) is outside the world bounds {world.bounds}")
        if not in_field[i]:
            raise BarrelPlacementError(f"waypoint {i} at ({x:.3f}, {y:.3f}) is outside the field polygon "
                                       "(beyond its outline or in a hole)")
        if occ[rc[0], rc[1]]:
            raise BarrelPlacementError(
                f"waypoint {i} at ({x:.3f}, {y:.3f}) is on an obstacle: its cell {tuple(int(v) for v in rc)} "
                "is occupied by a row or a post, or sticks out of the field"
            )
    return cells


def _grown(occ: np.ndarray, drone_radius: float, cell: float) -> np.ndarray:
    """``occ`` grown by ``drone_radius``, rounded up to whole cells (Chebyshev distance).

    The grid ends at the field's bounds, and the drone's body must stay in the field as
    the planners keep it (they treat outside as an obstacle): the border cells are closed too.
    """
    k = int(math.ceil(drone_radius / cell - 1e-9))
    if k <= 0:
        return occ.copy()
    grown = occ | safety_ring(occ, k)
    grown[:k, :] = grown[-k:, :] = True
    grown[:, :k] = grown[:, -k:] = True
    return grown


def _check_connected(occ: np.ndarray, cells: np.ndarray, reach: float) -> None:
    """Every waypoint reachable from the previous one on the free cells of ``occ``."""
    if len(cells) < 2:
        return
    labels, _ = ndimage.label(~occ, structure=_FOUR)
    lab = labels[cells[:, 0], cells[:, 1]]
    bad = np.nonzero(lab[1:] != lab[:-1])[0]
    if len(bad):
        i = int(bad[0])
        raise BarrelPlacementError(f"waypoint {i + 1} is not reachable from waypoint {i} even without barrels, "
                                   f"through a passage {2 * reach:g} m wide (the drone's width plus "
                                   "passage_margin on each side)")


def _touches_rows(tree: shapely.STRtree, x: float, y: float, radius: float) -> bool:
    """Whether a disk of ``radius`` at (x, y) overlaps a row canopy (touching is overlap)."""
    return len(tree.query(shapely.Point(x, y), predicate="dwithin", distance=radius)) > 0


def _flat_cells(grid: GridSpec, rs: slice, cs: slice, mask: np.ndarray) -> np.ndarray:
    r, c = np.nonzero(mask)
    return (r + rs.start) * grid.shape[1] + (c + cs.start)


def _locally_harmless(occ: np.ndarray, rs: slice, cs: slice, new: np.ndarray, margin: int = 3) -> bool:
    """Sufficient test that occupying ``new`` cells disconnects no two free cells.

    If all free cells 4-adjacent to the new cells are 4-connected among themselves
    inside a window around them, any path through the new cells can detour there.
    """
    r0, r1 = max(rs.start - margin, 0), min(rs.stop + margin, occ.shape[0])
    c0, c1 = max(cs.start - margin, 0), min(cs.stop + margin, occ.shape[1])
    blocked = occ[r0:r1, c0:c1].copy()
    added = np.zeros_like(blocked)
    added[rs.start - r0 : rs.stop - r0, cs.start - c0 : cs.stop - c0] = new
    blocked |= added
    free = ~blocked
    ring = ndimage.binary_dilation(added, structure=_FOUR) & free
    if not ring.any():
        return True
    labels, _ = ndimage.label(free, structure=_FOUR)
    return bool(np.unique(labels[ring]).size == 1)


def _still_connected(
    occ: np.ndarray, rs: slice, cs: slice, new: np.ndarray, pairs: tuple[np.ndarray, np.ndarray] | None
) -> bool:
    """Exact global test: every consecutive waypoint pair shares a 4-component once
    ``new`` is occupied."""
    if pairs is None:
        return True
    window = occ[rs, cs]
    before = window.copy()
    window |= new
    try:
        labels, _ = ndimage.label(~occ, structure=_FOUR)
    finally:
        occ[rs, cs] = before
    a, b = pairs
    la, lb = labels[a[:, 0], a[:, 1]], labels[b[:, 0], b[:, 1]]
    return bool(np.all((la == lb) & (la > 0)))
