"""Global coverage planner: a boustrophedon through the vineyard's aisles.

The drone flies along aisle midlines (between two vine rows), turning in the headland.
With ``aisles_per_pass = k`` it flies every k-th aisle: k = 1 sees every row from both
sides; k = 2 (the default) sees every row from one side, which is what lets a 40x40 m
area fit the ~5 min exploration budget at 1 m/s (every aisle would need ~9-10 min at
2.8 m spacing; see DESIGN.md). Between consecutive waypoints the path is routed with
A* on the global occupancy grid of the static obstacles (rows, posts), keeping off the
safety ring where it can.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from vinescout.geometry import lookahead_yaw
from vinescout.grid import CellClass, GridSpec, polyline_cells, safety_ring
from vinescout.planning.astar import astar
from vinescout.planning.costs import CostScheme, cell_costs
from vinescout.world.model import World
from vinescout.world.raster import rasterize, world_grid


MIN_WAYPOINT_SPACING = 0.1
"""Metres: waypoints closer than one 0.1 m cell say nothing more, and their number grows
without bound (``--spacing 1e-6`` asked for billions)."""


MIN_AISLE_WIDTH = 0.5
"""Metres of free width between two canopies below which there is no aisle to fly (the
drone is 0.13 m across and the local planner keeps 0.2 m off each side)."""


class CoverageBudgetWarning(UserWarning):
    """The planned coverage flight does not fit the exploration battery budget."""


@dataclass(frozen=True)
class CoverageSpec:
    """Parameters of the coverage flight (paper: 1 m/s, 1 m altitude, ~5 min exploring)."""

    aisles_per_pass: int = 2
    waypoint_spacing: float = 3.0
    altitude: float = 1.0
    speed: float = 1.0
    exploring_budget: float = 300.0
    turn_margin: float = 1.0
    boundary_margin: float = 0.3
    safety_cells: int = 2
    safety_cost: float = 5.0
    yaw_lookahead: int = 5

    def __post_init__(self) -> None:
        problems = []
        if self.aisles_per_pass < 1:
            problems.append(f"aisles_per_pass must be >= 1, got {self.aisles_per_pass}")
        for name in ("waypoint_spacing", "speed", "exploring_budget"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                problems.append(f"{name} must be a finite number > 0, got {v}")
        for name in ("altitude", "turn_margin", "boundary_margin", "safety_cost"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                problems.append(f"{name} must be a finite number >= 0, got {v}")
        if self.waypoint_spacing < MIN_WAYPOINT_SPACING:
            problems.append(f"waypoint_spacing must be at least {MIN_WAYPOINT_SPACING} m (one grid cell), "
                            f"got {self.waypoint_spacing}")
        if problems:
            raise ValueError("CoverageSpec: " + "; ".join(problems))


@dataclass(frozen=True)
class Aisle:
    """A straight aisle midline between rows ``left_row`` and ``right_row`` (indices in offset order)."""

    start: tuple[float, float]
    end: tuple[float, float]
    rows: tuple[int, ...]

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)


@dataclass(frozen=True)
class CoveragePlan:
    """A coverage flight: inspection waypoints and the dense routed path through them.

    ``waypoints`` and ``path`` are (N, 4) arrays of (x, y, z, yaw); ``waypoint_index[i]``
    is the index in ``path`` of waypoint i.
    """

    waypoints: np.ndarray
    path: np.ndarray
    waypoint_index: np.ndarray
    aisles: tuple[Aisle, ...]
    rows_total: int
    rows_seen_once: int
    rows_seen_twice: int
    spec: CoverageSpec
    notes: tuple[str, ...] = field(default=())

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.path[:, :2], axis=0), axis=1).sum())

    @property
    def flight_time(self) -> float:
        return self.length / self.spec.speed

    @property
    def within_budget(self) -> bool:
        return self.flight_time <= self.spec.exploring_budget

    @property
    def row_coverage(self) -> float:
        return self.rows_seen_once / self.rows_total if self.rows_total else 1.0

    def summary(self) -> dict:
        return {
            "waypoints": int(len(self.waypoints)),
            "aisles_flown": len(self.aisles),
            "aisles_per_pass": self.spec.aisles_per_pass,
            "length_m": round(self.length, 2),
            "flight_time_s": round(self.flight_time, 1),
            "exploring_budget_s": self.spec.exploring_budget,
            "within_budget": self.within_budget,
            "rows_total": self.rows_total,
            "rows_seen": self.rows_seen_once,
            "rows_seen_both_sides": self.rows_seen_twice,
            "row_coverage": round(self.row_coverage, 4),
        }


def vineyard_aisles(world: World, turn_margin: float = 1.0, boundary_margin: float = 0.3) -> list[Aisle]:
    """Aisle midlines between consecutive (parallel) rows, extended into the headland.

    Rows are ordered by their offset across the row direction. A single-row world gets
    one aisle beside the row.
    """
    if not world.rows:
        raise ValueError(f"world {world.name!r} has no vine rows: nothing to cover")
    r0 = world.rows[0]
    u = np.subtract(r0.end, r0.start).astype(float)
    if not np.linalg.norm(u) > 0:
        raise ValueError("world.rows[0] has zero length")
    u /= np.linalg.norm(u)
    n = np.array([-u[1], u[0]])
    starts = np.array([r.start for r in world.rows], dtype=float)
    ends = np.array([r.end for r in world.rows], dtype=float)
    d = ends - starts
    lengths = np.linalg.norm(d, axis=1)
    sin_off = np.abs(d[:, 0] * u[1] - d[:, 1] * u[0]) / np.maximum(lengths, 1e-12)
    skew = np.flatnonzero((sin_off > math.sin(math.radians(2.0))) | (lengths == 0))
    if len(skew):
        i = int(skew[0])
        raise ValueError(
            f"world {world.name!r}: rows[{i}] is not parallel to rows[0] (off by "
            f"{math.degrees(math.asin(min(1.0, sin_off[i]))):.1f} deg); the coverage planner "
            "needs a block of parallel rows: split the field into blocks"
        )
    flip = (ends - starts) @ u < 0  # make every row point along u
    starts[flip], ends[flip] = ends[flip].copy(), starts[flip].copy()
    order = np.argsort(starts @ n)
    starts, ends = starts[order], ends[order]
    widths = np.array([world.rows[i].canopy_width for i in order], dtype=float)
    gaps = np.diff(starts @ n) - (widths[:-1] + widths[1:]) / 2.0
    tight = np.flatnonzero(gaps < MIN_AISLE_WIDTH)
    if len(tight):
        i = int(tight[0])
        raise ValueError(
            f"world {world.name!r}: rows[{int(order[i])}] and rows[{int(order[i + 1])}] leave "
            f"{max(gaps[i], 0.0):.2f} m between their canopies (less than {MIN_AISLE_WIDTH} m): no aisle to "
            f"fly; {len(tight)} of {len(gaps)} row pairs are that close"
        )
    if len(order) == 1:
        shift = n * world.row_spacing / 2.0
        mids = [(starts[0] + shift, ends[0] + shift, (0,))]
    else:
        mids = [((starts[i] + starts[i + 1]) / 2, (ends[i] + ends[i + 1]) / 2, (i, i + 1)) for i in range(len(order) - 1)]
    xmin, ymin, xmax, ymax = world.bounds
    lo = np.array([xmin, ymin]) + boundary_margin
    hi = np.array([xmax, ymax]) - boundary_margin
    aisles = []
    for a, b, rows in mids:
        a = _extend_inside(a, -u, turn_margin, lo, hi)
        b = _extend_inside(b, u, turn_margin, lo, hi)
        aisles.append(Aisle(tuple(map(float, a)), tuple(map(float, b)), rows))
    return aisles


def _extend_inside(p: np.ndarray, d: np.ndarray, dist: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Move ``p`` by up to ``dist`` along unit ``d`` while staying in the box [lo, hi]."""
    t = dist
    for k in range(2):
        if d[k] > 1e-12:
            t = min(t, (hi[k] - p[k]) / d[k])
        elif d[k] < -1e-12:
            t = min(t, (lo[k] - p[k]) / d[k])
    return p + max(t, 0.0) * d


def select_aisles(aisles: list[Aisle], aisles_per_pass: int, n_rows: int) -> list[Aisle]:
    """Every k-th aisle from the first, plus the last one if a row would stay unseen."""
    picked = list(range(0, len(aisles), aisles_per_pass))
    seen = {r for i in picked for r in aisles[i].rows}
    if picked[-1] != len(aisles) - 1 and (n_rows - 1) not in seen:
        picked.append(len(aisles) - 1)
    return [aisles[i] for i in picked]


def _aisle_waypoints(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    n = max(1, int(math.ceil(math.dist(a, b) / spacing - 1e-9)))
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return a + t * (b - a)


def plan_coverage(world: World, spec: CoverageSpec = CoverageSpec(), start_xy: tuple[float, float] | None = None,
                  *, known_barrels: bool = False) -> CoveragePlan:
    """Plan the coverage flight of ``world``'s static layout (barrels are not known a priori).

    ``known_barrels=True`` plans as if the barrels were on the map too: the flight a
    drone with perfect knowledge would need (a bound for the closed-loop experiments).
    Warns with ``CoverageBudgetWarning`` when the flight exceeds ``spec.exploring_budget``.
    """
    aisles = vineyard_aisles(world, spec.turn_margin, spec.boundary_margin)
    flown = select_aisles(aisles, spec.aisles_per_pass, len(world.rows))
    if start_xy is not None:  # start from the end of the first/last aisle nearest the take-off point
        ends = [flown[0].start, flown[0].end, flown[-1].start, flown[-1].end]
        best = int(np.argmin([math.dist(start_xy, e) for e in ends]))
        if best >= 2:
            flown = flown[::-1]
        first_reversed = best in (1, 3)
    else:
        first_reversed = False
    ordered: list[Aisle] = []
    wps: list[np.ndarray] = []
    for i, aisle in enumerate(flown):
        rev = (i % 2 == 1) != first_reversed
        a, b = (aisle.end, aisle.start) if rev else (aisle.start, aisle.end)
        ordered.append(Aisle(a, b, aisle.rows))
        wps.append(_aisle_waypoints(np.array(a), np.array(b), spec.waypoint_spacing))
    waypoints_xy = np.concatenate(wps)

    grid = world_grid(world)
    occupied = rasterize(world, grid, include_barrels=known_barrels)
    classes = np.full(occupied.shape, CellClass.FREE, dtype=np.uint8)
    classes[safety_ring(occupied, spec.safety_cells)] = CellClass.SAFETY
    classes[occupied] = CellClass.OBSTACLE
    scheme = CostScheme(global_path=0.0, free=0.0, unknown=0.0, safety=spec.safety_cost)
    costs = cell_costs(classes, "W", scheme)

    notes: list[str] = []
    cells = grid.to_cell(waypoints_xy)
    keep = np.array([bool(grid.contains(c)) and np.isfinite(costs[c[0], c[1]]) for c in cells])
    if not keep.all():
        notes.append(f"{int((~keep).sum())} waypoint(s) fell on static obstacles and were dropped")
        waypoints_xy, cells = waypoints_xy[keep], cells[keep]

    dense, index = _route_through(costs, grid, waypoints_xy, cells, notes)
    yaw = lookahead_yaw(dense, spec.yaw_lookahead)
    z = np.full(len(dense), spec.altitude)
    path = np.column_stack([dense, z, yaw])
    waypoints = path[index]

    seen = [r for a in ordered for r in a.rows]
    counts = np.bincount(np.array(seen, dtype=int), minlength=len(world.rows)) if seen else np.zeros(len(world.rows), int)
    unseen = int((counts == 0).sum())
    if unseen:
        notes.append(f"{unseen} of {len(world.rows)} rows are not seen from any flown aisle "
                     f"(aisles_per_pass {spec.aisles_per_pass} over {len(aisles)} aisles)")
    plan = CoveragePlan(
        waypoints=waypoints,
        path=path,
        waypoint_index=index,
        aisles=tuple(ordered),
        rows_total=len(world.rows),
        rows_seen_once=int((counts >= 1).sum()),
        rows_seen_twice=int((counts >= 2).sum()),
        spec=spec,
        notes=tuple(notes),
    )
    if not plan.within_budget:
        warnings.warn(
            f"coverage of {world.name!r} needs {plan.flight_time:.0f} s of flight "
            f"({plan.length:.0f} m at {spec.speed} m/s), more than the {spec.exploring_budget:.0f} s "
            f"exploring budget: split the area, raise aisles_per_pass, or use more drones",
            CoverageBudgetWarning,
            stacklevel=2,
        )
    return plan


def _route_through(
    costs: np.ndarray, grid: GridSpec, xy: np.ndarray, cells: np.ndarray, notes: list[str], window: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """Dense metric path through the waypoints, and each waypoint's index in it.

    A leg whose straight segment crosses only zero-cost cells is flown straight (sampled
    at the cell size); any other leg is routed with A* in a window around its two ends
    (cheap on a 2000x2000 field), and on the whole grid only if the window has no route.
    """
    points: list[np.ndarray] = [xy[:1]]
    index = [0]
    for i in range(1, len(xy)):
        a, b = xy[i - 1], xy[i]
        line = polyline_cells(grid, np.stack([a, b]))
        if len(line) and np.all(costs[line[:, 0], line[:, 1]] == 0.0):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / grid.cell - 1e-9)))
            metric = a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a)
        else:
            leg = _astar_windowed(costs, tuple(cells[i - 1]), tuple(cells[i]), window)
            if leg is None:
                notes.append(f"waypoint {i} is unreachable from waypoint {i - 1}; flown as a straight leg")
                metric = xy[i : i + 1]
            else:
                metric = grid.to_metric(leg[1:]) if len(leg) > 1 else xy[i : i + 1]
                metric[-1] = b  # end exactly on the waypoint, not its cell centre
        points.append(metric)
        index.append(index[-1] + len(metric))
    return np.concatenate(points), np.array(index, dtype=np.int64)


def _astar_windowed(costs: np.ndarray, a: tuple[int, int], b: tuple[int, int], margin: int) -> np.ndarray | None:
    r0 = max(0, min(a[0], b[0]) - margin)
    r1 = min(costs.shape[0], max(a[0], b[0]) + margin + 1)
    c0 = max(0, min(a[1], b[1]) - margin)
    c1 = min(costs.shape[1], max(a[1], b[1]) + margin + 1)
    sub = costs[r0:r1, c0:c1]
    res = astar(sub, (a[0] - r0, a[1] - c0), (b[0] - r0, b[1] - c0))
    if res.path is not None:
        return res.path + np.array([r0, c0])
    if sub.shape == costs.shape:
        return None
    res = astar(costs, a, b)
    return res.path
