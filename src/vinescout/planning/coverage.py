"""Global coverage planner: a boustrophedon through the vineyard's aisles.

The drone flies along aisle midlines (between two vine rows), turning in the headland.
With ``aisles_per_pass = k`` it flies every k-th aisle: k = 1 sees every row from both
sides; k = 2 (the default) sees every row from one side, which is what lets a 40x40 m
area fit the ~5 min exploration budget at 1 m/s (every aisle would need ~9-10 min at
2.8 m spacing; see docs/architecture.md). Between consecutive waypoints the path is
routed with A* on the global occupancy grid of the static obstacles (rows, posts),
keeping off the safety ring where it can.

Real blocks are not rectangles. Each aisle midline is clipped to the field polygon
shrunk by ``boundary_margin`` (holes grown by it), so an aisle that a hole or a notch
cuts becomes several pieces, flown one after the other; the legs between them and the
headland turns are routed by A* on a grid where every cell not wholly inside the field
is an obstacle. So every path point stays inside the field, or the plan is refused with
``CoverageError`` saying why. A row counts as seen when flown aisle pieces run beside
its whole length (up to ``ROW_VIEW_REACH`` past their ends); rows that are not are
listed in the plan's notes and ``unseen_rows``.

Sizes are bounded before anything is allocated: the grid by
``vinescout.world.raster.MAX_RASTER_CELLS``, the waypoints by ``MAX_WAYPOINTS`` and the
dense path by ``MAX_PATH_POINTS``.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
import shapely
from shapely.geometry import LineString, box

from vinescout.errors import VinescoutError
from vinescout.geometry import lookahead_yaw
from vinescout.grid import L_CELL, CellClass, GridSpec, body_clearance, polyline_cells, safety_ring
from vinescout.planning.astar import astar
from vinescout.planning.costs import CostScheme, cell_costs
from vinescout.planning.smoothing import obstacle_clearance, shortcut_path
from vinescout.world.model import DRONE_RADIUS, World
from vinescout.world.raster import rasterize, world_grid

MIN_WAYPOINT_SPACING = 0.1
"""Metres: waypoints closer than one 0.1 m cell say nothing more, and their number grows
without bound (``--spacing 1e-6`` asked for billions)."""

MIN_AISLE_WIDTH = 0.5
"""Metres of free width between two canopies below which there is no aisle to fly (the
drone is 0.13 m across and the local planner keeps 0.2 m off each side)."""

MIN_PIECE_LENGTH = L_CELL
"""Metres: a piece of an aisle shorter than one cell (a sliver where the outline grazes
the midline) is not flown."""

ROW_VIEW_REACH = 1.0
"""Metres along a row that the camera still sees past the end of an aisle piece beside it."""

MAX_WAYPOINTS = 1_000_000
"""Most inspection waypoints one plan may hold (the 200 x 200 m field has about 2500).
Raise ``vinescout.planning.coverage.MAX_WAYPOINTS`` for more."""

MAX_PATH_POINTS = 5_000_000
"""Most points of the dense path (one per 0.1 m cell: 500 km of flight; the 200 x 200 m
field needs about 75 000). Raise ``vinescout.planning.coverage.MAX_PATH_POINTS`` for more."""

_MAX_SAFETY_CELLS = 100
_FULL = 1.0 - 1e-9
"""A row seen along this fraction of its length is seen whole (floating-point slack)."""


class CoverageBudgetWarning(UserWarning):
    """The planned coverage flight does not fit the exploration battery budget."""


class CoverageError(VinescoutError):
    """Coverage cannot be planned as asked: a bad option, or a field it cannot fly (the reason is said)."""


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
        problems = [p for p in (*self._integer_problems(), *self._number_problems()) if p]
        if problems:
            raise CoverageError("CoverageSpec: " + "; ".join(problems))

    def _integer_problems(self) -> list[str]:
        out = []
        for name, lo, hi in (("aisles_per_pass", 1, None), ("safety_cells", 0, _MAX_SAFETY_CELLS),
                             ("yaw_lookahead", 1, None)):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= lo and (hi is None or v <= hi)):
                want = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
                out.append(f"{name} must be an integer {want}, got {v!r}")
        return out

    def _number_problems(self) -> list[str]:
        out = []
        for name, positive in (("waypoint_spacing", True), ("speed", True), ("exploring_budget", True),
                               ("altitude", False), ("turn_margin", False), ("boundary_margin", False),
                               ("safety_cost", False)):
            v = getattr(self, name)
            ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
            if not (ok and (v > 0 if positive else v >= 0)):
                out.append(f"{name} must be a finite number {'> 0' if positive else '>= 0'}, got {v!r}")
            elif name == "waypoint_spacing" and v < MIN_WAYPOINT_SPACING:
                out.append(f"waypoint_spacing must be at least {MIN_WAYPOINT_SPACING} m (one grid cell), got {v}")
        return out


@dataclass(frozen=True)
class Aisle:
    """A straight piece of an aisle midline, flown from ``start`` to ``end``.

    ``rows`` are the indices (into ``World.rows``) of the rows it runs beside; ``index``
    is its midline's place across the block (0 = the lowest offset), shared by the
    pieces of one midline that a hole or a notch cuts.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    rows: tuple[int, ...]
    index: int = 0

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)

    def reversed(self) -> "Aisle":
        return Aisle(self.end, self.start, self.rows, self.index)


@dataclass(frozen=True, eq=False)
class CoveragePlan:
    """A coverage flight: inspection waypoints and the dense routed path through them.

    ``waypoints`` and ``path`` are (N, 4) arrays of (x, y, z, yaw); ``waypoint_index[i]``
    is the index in ``path`` of waypoint i. ``unseen_rows`` lists the rows (indices into
    ``World.rows``) not seen along their whole length. Compared by identity (it holds
    arrays).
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
    unseen_rows: tuple[int, ...] = field(default=())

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


# --- the block of rows -----------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Block:
    """The rows in the block's frame: ``u`` along them, ``n`` across. Rows at the same
    offset (a row cut by a hole) form one line; ``lines`` hold row indices by offset."""

    u: np.ndarray
    n: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    s0: np.ndarray
    s1: np.ndarray
    lines: tuple[np.ndarray, ...]
    line_of: np.ndarray


def _block(world: World) -> _Block:
    if not world.rows:
        raise CoverageError(f"world {world.name!r} has no vine rows: nothing to cover (a field outline alone is "
                            "what `vinescout mission` takes: it plants rows along the field's longest side)")
    starts = np.array([r.start for r in world.rows], dtype=float)
    ends = np.array([r.end for r in world.rows], dtype=float)
    d = ends - starts
    lengths = np.linalg.norm(d, axis=1)
    if not lengths.min() > 0:
        raise CoverageError(f"world {world.name!r}: rows[{int(np.argmin(lengths))}] has zero length")
    u = d[0] / lengths[0]
    n = np.array([-u[1], u[0]])
    sin_off = np.abs(d[:, 0] * u[1] - d[:, 1] * u[0]) / lengths
    skew = np.flatnonzero(sin_off > math.sin(math.radians(2.0)))
    if len(skew):
        i = int(skew[0])
        raise CoverageError(
            f"world {world.name!r}: rows[{i}] is not parallel to rows[0] (off by "
            f"{math.degrees(math.asin(min(1.0, sin_off[i]))):.1f} deg); the coverage planner "
            "needs a block of parallel rows: split the field into blocks"
        )
    flip = d @ u < 0  # make every row point along u
    starts[flip], ends[flip] = ends[flip].copy(), starts[flip].copy()
    widths = np.array([r.canopy_width for r in world.rows], dtype=float)
    lines = _lines(starts @ n, widths, starts @ u, ends @ u)
    line_of = np.empty(len(world.rows), dtype=np.int64)
    for j, members in enumerate(lines):
        line_of[members] = j
    _check_gaps(world, lines, starts @ n, widths)
    return _Block(u, n, starts, ends, starts @ u, ends @ u, lines, line_of)


def _lines(offset: np.ndarray, widths: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> tuple[np.ndarray, ...]:
    """Rows grouped by offset: a row joins the line before it when it is less than half a
    canopy across from it and does not overlap it along the rows."""
    order = np.argsort(offset, kind="stable")
    lines: list[list[int]] = []
    for i in order:
        last = lines[-1] if lines else None
        if last is not None and abs(offset[i] - offset[last[0]]) < max(widths[i], widths[last[0]]) / 2 \
                and all(s1[j] <= s0[i] or s1[i] <= s0[j] for j in last):
            last.append(int(i))
        else:
            lines.append([int(i)])
    return tuple(np.array(sorted(m, key=lambda k: s0[k]), dtype=np.int64) for m in lines)


def _check_gaps(world: World, lines: tuple[np.ndarray, ...], offset: np.ndarray, widths: np.ndarray) -> None:
    """Refuse neighbouring lines whose canopies leave no aisle between them."""
    off = np.array([offset[m].mean() for m in lines])
    w = np.array([widths[m].max() for m in lines])
    gaps = np.diff(off) - (w[:-1] + w[1:]) / 2.0
    tight = np.flatnonzero(gaps < MIN_AISLE_WIDTH)
    if len(tight):
        i = int(tight[0])
        raise CoverageError(
            f"world {world.name!r}: rows[{int(lines[i][0])}] and rows[{int(lines[i + 1][0])}] leave "
            f"{max(gaps[i], 0.0):.2f} m between their canopies (less than {MIN_AISLE_WIDTH} m): no aisle to "
            f"fly; {len(tight)} of {len(gaps)} row pairs are that close"
        )


# --- aisles ----------------------------------------------------------------------------


def vineyard_aisles(world: World, *, turn_margin: float = 1.0, boundary_margin: float = 0.3) -> list[Aisle]:
    """Aisle midlines between consecutive lines of (parallel) rows, extended into the
    headland by ``turn_margin`` and clipped to the field shrunk by ``boundary_margin``.

    A midline spans both its lines' rows. A single-row world gets one aisle beside the
    row. A midline cut by a hole or a notch gives several pieces (same ``index``), in
    order along the rows. Raises ``CoverageError`` when no piece is left.
    """
    for name, v in (("turn_margin", turn_margin), ("boundary_margin", boundary_margin)):
        if not (isinstance(v, numbers.Real) and math.isfinite(v) and v >= 0):
            raise CoverageError(f"{name} must be a finite number >= 0, got {v!r}")
    return _aisles(world, _block(world), turn_margin, boundary_margin)


def _aisles(world: World, blk: _Block, turn_margin: float, boundary_margin: float) -> list[Aisle]:
    inner, lo, hi = _inner_field(world, boundary_margin)
    aisles: list[Aisle] = []
    for k, (a, b) in enumerate(_midlines(world, blk, inner)):
        a = _extend_inside(a, -blk.u, turn_margin, lo, hi)
        b = _extend_inside(b, blk.u, turn_margin, lo, hi)
        for p, q in _clip(inner, a, b, blk.u):
            aisles.append(Aisle(tuple(map(float, p)), tuple(map(float, q)), _rows_beside(blk, k, p, q), k))
    _check_clear(world, aisles)
    if not aisles:
        raise CoverageError(
            f"world {world.name!r}: no aisle lies inside the field once {boundary_margin:g} m "
            f"(boundary_margin) are kept from its outline and holes: the field is too small or too narrow "
            "for its rows"
        )
    return aisles


def _check_clear(world: World, aisles: list[Aisle]) -> None:
    """Refuse aisles that run under canopies for more than half their length: the canopies
    cover the aisles, and flying around them would not be coverage."""
    canopies = shapely.union_all([r.footprint for r in world.rows if r.canopy_width > 0])
    for a in aisles:
        under = canopies.intersection(LineString([a.start, a.end])).length
        if under > 0.5 * a.length:
            raise CoverageError(
                f"world {world.name!r}: aisle {a.index} runs under the canopies of rows "
                f"{', '.join(map(str, a.rows))} for {under:.1f} of its {a.length:.1f} m: the canopies cover the "
                "aisles (canopy_width too large for row_spacing)"
            )


def _inner_field(world: World, margin: float) -> tuple[shapely.Geometry, np.ndarray, np.ndarray]:
    """Where waypoints may lie: the field shrunk by ``margin`` (holes grown by it), and the
    box ``[lo, hi]`` of the shrunk bounds."""
    xmin, ymin, xmax, ymax = world.bounds
    lo = np.array([xmin, ymin]) + margin
    hi = np.array([xmax, ymax]) - margin
    if not np.all(lo < hi):
        inner: shapely.Geometry = shapely.Polygon()
    elif world.is_box:
        inner = box(lo[0], lo[1], hi[0], hi[1])
    else:
        inner = world.boundary.buffer(-margin) if margin > 0 else world.boundary
    if inner.is_empty:
        raise CoverageError(
            f"world {world.name!r}: nothing of the {world.width:g} x {world.height:g} m field lies "
            f"{margin:g} m (boundary_margin) inside its outline: too small to fly"
        )
    shapely.prepare(inner)
    return inner, lo, hi


def _midlines(world: World, blk: _Block, inner: shapely.Geometry) -> list[tuple[np.ndarray, np.ndarray]]:
    """(start, end) of each midline, spanning the rows of the two lines it lies between."""
    if len(blk.lines) == 1:
        return [_single_line_aisle(world, blk, inner)]
    out = []
    for m0, m1 in zip(blk.lines[:-1], blk.lines[1:]):
        out.append((_mid_end(blk.starts, blk.s0, m0, m1, np.argmin, blk.u),
                    _mid_end(blk.ends, blk.s1, m0, m1, np.argmax, blk.u)))
    return out


def _mid_end(pts: np.ndarray, s: np.ndarray, m0: np.ndarray, m1: np.ndarray, pick, u: np.ndarray) -> np.ndarray:
    """Midway between the extreme row ends of two lines, moved along ``u`` to the outer one."""
    i, j = int(m0[pick(s[m0])]), int(m1[pick(s[m1])])
    mid = (pts[i] + pts[j]) / 2
    shift = (min(s[i], s[j]) if pick is np.argmin else max(s[i], s[j])) - (s[i] + s[j]) / 2
    return mid + shift * u if abs(shift) > 1e-9 else mid


def _single_line_aisle(world: World, blk: _Block, inner: shapely.Geometry) -> tuple[np.ndarray, np.ndarray]:
    """The aisle beside a lone line of rows: on the +n side, or on the -n side when more of it fits there."""
    m = blk.lines[0]
    a, b = blk.starts[m[np.argmin(blk.s0[m])]], blk.ends[m[np.argmax(blk.s1[m])]]
    shift = blk.n * world.row_spacing / 2.0
    fits = [inner.intersection(LineString([a + sg * shift, b + sg * shift])).length for sg in (1.0, -1.0)]
    sign = -1.0 if fits[1] > fits[0] else 1.0
    return a + sign * shift, b + sign * shift


def _extend_inside(p: np.ndarray, d: np.ndarray, dist: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Move ``p`` by up to ``dist`` along unit ``d`` while staying in the box [lo, hi]."""
    t = dist
    for k in range(2):
        if d[k] > 1e-12:
            t = min(t, (hi[k] - p[k]) / d[k])
        elif d[k] < -1e-12:
            t = min(t, (lo[k] - p[k]) / d[k])
    return p + max(t, 0.0) * d


def _clip(inner: shapely.Geometry, a: np.ndarray, b: np.ndarray, u: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The pieces of segment a-b inside ``inner``, in order along ``u`` (the segment itself
    when it lies wholly inside, so a box field's aisles are exactly as drawn)."""
    seg = LineString([a, b])
    if inner.covers(seg):
        return [(a, b)]
    pieces = []
    for g in shapely.get_parts(inner.intersection(seg)):
        if isinstance(g, LineString) and g.length >= MIN_PIECE_LENGTH:
            xy = np.asarray(g.coords)[:, :2]
            s = xy @ u
            pieces.append((xy[np.argmin(s)], xy[np.argmax(s)]))
    return sorted(pieces, key=lambda pq: float(pq[0] @ u))


def _rows_beside(blk: _Block, k: int, p: np.ndarray, q: np.ndarray) -> tuple[int, ...]:
    """Rows of the lines on both sides of midline ``k`` that the piece p-q runs beside."""
    lines = blk.lines[k: k + 2]
    sp, sq = float(p @ blk.u) - ROW_VIEW_REACH, float(q @ blk.u) + ROW_VIEW_REACH
    return tuple(int(r) for m in lines for r in m if blk.s0[r] <= sq and blk.s1[r] >= sp)


def select_aisles(aisles: list[Aisle], aisles_per_pass: int, n_rows: int) -> list[Aisle]:
    """The pieces of every k-th midline from the first, plus the last midline if a row
    beside it would stay unseen."""
    if not aisles:
        return []
    picked = {a.index for a in aisles if a.index % aisles_per_pass == 0}
    last = max(a.index for a in aisles)
    seen = {r for a in aisles if a.index in picked for r in a.rows}
    if last not in picked and any(r not in seen and 0 <= r < n_rows for a in aisles if a.index == last for r in a.rows):
        picked.add(last)
    return [a for a in aisles if a.index in picked]


# --- which rows are seen ---------------------------------------------------------------


def _row_cover(blk: _Block, flown: list[Aisle]) -> list[list[list[tuple[float, float]]]]:
    """Per row and side (0: the midline below its line, 1: above), the along-intervals
    that flown pieces see of it."""
    cover: list[list[list[tuple[float, float]]]] = [[[], []] for _ in range(len(blk.s0))]
    for a in flown:
        s = sorted((float(np.dot(a.start, blk.u)), float(np.dot(a.end, blk.u))))
        for r in a.rows:
            side = 0 if blk.line_of[r] == a.index + 1 else 1
            cover[r][side].append((s[0] - ROW_VIEW_REACH, s[1] + ROW_VIEW_REACH))
    return cover


def _covered(intervals: list[tuple[float, float]], lo: float, hi: float) -> float:
    """Length of [lo, hi] inside the union of ``intervals``."""
    total, reach = 0.0, lo
    for a, b in sorted(intervals):
        a, b = max(a, reach), min(b, hi)
        if b > a:
            total += b - a
            reach = b
    return total


def _seen_fraction(blk: _Block, cover: list, r: int, sides: tuple[int, ...] = (0, 1)) -> float:
    lo, hi = float(blk.s0[r]), float(blk.s1[r])
    got = _covered([iv for sd in sides for iv in cover[r][sd]], lo, hi)
    return min(1.0, got / (hi - lo))


def _repair(blk: _Block, aisles: list[Aisle], flown: list[Aisle]) -> list[Aisle]:
    """Add pieces of the other aisle beside rows that the chosen midlines should see but,
    cut by the field's outline or a hole, see only in part."""
    picked = {a.index for a in flown}
    cover = _row_cover(blk, flown)
    wanted: set[int] = set()
    for r in range(len(blk.s0)):
        j = int(blk.line_of[r])
        if (j - 1 in picked or j in picked) and _seen_fraction(blk, cover, r) < _FULL:
            wanted.add(r)
    extra = [a for a in aisles if a not in flown and wanted.intersection(a.rows)]
    if not extra:
        return flown
    return sorted(flown + extra, key=lambda a: (a.index, float(np.dot(a.start, blk.u))))


def _seen(blk: _Block, flown: list[Aisle]) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the fraction of its length seen from either side, and from both sides."""
    cover = _row_cover(blk, flown)
    rows = range(len(blk.s0))
    once = np.array([_seen_fraction(blk, cover, r) for r in rows])
    both = np.array([min(_seen_fraction(blk, cover, r, (0,)), _seen_fraction(blk, cover, r, (1,))) for r in rows])
    return once, both


def _seen_notes(once: np.ndarray, spec: CoverageSpec, n_aisles: int) -> list[str]:
    """Counted notes naming the rows not seen at all and those seen only in part."""
    notes = []
    unseen = np.flatnonzero(once <= 0.0)
    partial = np.flatnonzero((once > 0.0) & (once < _FULL))
    if len(unseen):
        notes.append(f"{len(unseen)} of {len(once)} rows are not seen from any flown aisle "
                     f"(aisles_per_pass {spec.aisles_per_pass} over {n_aisles} aisles): rows {_listed(unseen)}")
    if len(partial):
        notes.append(f"{len(partial)} of {len(once)} rows are seen along only part of their length (the field's "
                     f"outline or a hole keeps the aisles beside them short): rows "
                     f"{_listed(partial, [f' ({100 * once[r]:.0f} %)' for r in partial])}")
    return notes


def _listed(rows: np.ndarray, suffix: list[str] | None = None, limit: int = 20) -> str:
    parts = [f"{int(r)}{suffix[k] if suffix else ''}" for k, r in enumerate(rows[:limit])]
    return ", ".join(parts) + (f" and {len(rows) - limit} more" if len(rows) > limit else "")


# --- the plan --------------------------------------------------------------------------


def plan_coverage(world: World, spec: CoverageSpec = CoverageSpec(), *, start_xy: tuple[float, float] | None = None,
                  known_barrels: bool = False, smooth: bool = False) -> CoveragePlan:
    """Plan the coverage flight of ``world``'s static layout (barrels are not known a priori).

    ``start_xy`` (the take-off point) picks the end of the first or last aisle nearest to
    it as the start. ``known_barrels=True`` plans as if the barrels were on the map too:
    the flight a drone with perfect knowledge would need (a bound for the closed-loop
    experiments). ``smooth=True`` string-pulls every leg A* routes (round a known barrel,
    a headland turn; ``planning.smoothing``) instead of flying the grid's 45 deg steps, as
    WM flies its own routes. Warns with ``CoverageBudgetWarning`` when the flight exceeds
    ``spec.exploring_budget``. Raises ``CoverageError`` (a ``VinescoutError``) when the
    field cannot be covered from inside it, saying why, and
    ``vinescout.world.raster.GridTooLargeError`` for a field past the grid limit.
    """
    if not isinstance(spec, CoverageSpec):
        raise CoverageError(f"spec must be a CoverageSpec, got {type(spec).__name__}")
    if not isinstance(world, World):
        raise CoverageError(f"world must be a World, got {type(world).__name__}")
    start = _check_start(start_xy)
    blk = _block(world)
    aisles = _aisles(world, blk, spec.turn_margin, spec.boundary_margin)
    flown = _repair(blk, aisles, select_aisles(aisles, spec.aisles_per_pass, len(world.rows)))
    _check_one_part(world, flown)
    ordered = _boustrophedon(flown, start)
    waypoints_xy = _waypoints(ordered, spec.waypoint_spacing)

    grid = world_grid(world)
    costs = _costs(flight_occupancy(world, grid, waypoints_xy, known_barrels=known_barrels), spec)

    notes: list[str] = []
    cells = grid.to_cell(waypoints_xy)
    keep = np.array([bool(grid.contains(c)) and np.isfinite(costs[c[0], c[1]]) for c in cells])
    if not keep.any():
        raise CoverageError(f"world {world.name!r}: every one of the {len(keep)} waypoints lies on a row, a post "
                            "or outside the field: the canopies or posts cover the aisles")
    if not keep.all():
        notes.append(f"{int((~keep).sum())} waypoint(s) fell on static obstacles and were dropped")
        waypoints_xy, cells = waypoints_xy[keep], cells[keep]

    path, index = _path(costs, grid, waypoints_xy, cells, spec, smooth=smooth)
    waypoints = path[index]

    once, both = _seen(blk, flown)
    notes += _seen_notes(once, spec, 1 + max(a.index for a in aisles))
    plan = CoveragePlan(
        waypoints=waypoints,
        path=path,
        waypoint_index=index,
        aisles=tuple(ordered),
        rows_total=len(world.rows),
        rows_seen_once=int((once >= _FULL).sum()),
        rows_seen_twice=int((both >= _FULL).sum()),
        spec=spec,
        notes=tuple(notes),
        unseen_rows=tuple(int(r) for r in np.flatnonzero(once < _FULL)),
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


def _path(costs: np.ndarray, grid: GridSpec, xy: np.ndarray, cells: np.ndarray,
          spec: CoverageSpec, *, smooth: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) x, y, z, yaw path through the waypoints in order, and their indices in it."""
    dense, index = _route_through(costs, grid, xy, cells, smooth=smooth)
    yaw = lookahead_yaw(dense, spec.yaw_lookahead)
    return np.column_stack([dense, np.full(len(dense), spec.altitude), yaw]), index


def reorder_plan(world: World, plan: CoveragePlan, order: np.ndarray, *, known_barrels: bool,
                 smooth: bool = False) -> CoveragePlan:
    """``plan`` with its waypoints visited in ``order`` (a permutation of their indices):
    the path routed through them as ``plan_coverage`` routes it, on the same grid. The
    rest (aisles, rows seen, notes) is ``plan``'s: the same waypoints see the same rows."""
    order = np.asarray(order, dtype=np.int64)
    n = len(plan.waypoints)
    if order.shape != (n,) or not np.array_equal(np.sort(order), np.arange(n)):
        raise CoverageError(f"order must be a permutation of the plan's {n} waypoint indices")
    grid = world_grid(world)
    xy = plan.waypoints[order, :2]
    costs = _costs(flight_occupancy(world, grid, plan.waypoints[:, :2], known_barrels=known_barrels), plan.spec)
    path, index = _path(costs, grid, xy, grid.to_cell(xy), plan.spec, smooth=smooth)
    return replace(plan, waypoints=path[index], path=path, waypoint_index=index)


def flight_occupancy(world: World, grid: GridSpec, waypoints_xy: np.ndarray, *, known_barrels: bool) -> np.ndarray:
    """Cells a coverage flight may not enter: rows, posts and outside the field, the cells
    whose centre lies within the drone's half-width of them (a turn squeezed between row
    ends and a hole in the field must keep the body, not only its centre, inside), and
    with ``known_barrels`` the barrels grown by the drone's half-width (as the layout was
    checked, so a flight planned on it clears them). The waypoints' own cells are kept free.

    The half-width is measured to the true shapes, not to their cells: the raster already
    closes every cell a shape touches, and growing it by whole cells would close passages
    the layout keeps open (``grid.body_clearance`` only picks the cells to measure).
    """
    occupied = rasterize(world, grid, include_barrels=known_barrels)
    grown = _within_body(world, grid, occupied)
    if known_barrels and world.barrels:
        fat = tuple(replace(b, radius=b.radius + DRONE_RADIUS) for b in world.barrels)
        grown |= rasterize(World(world.bounds, barrels=fat), grid, include_barrels=True)
    wc = grid.to_cell(np.asarray(waypoints_xy, dtype=float).reshape(-1, 2))
    ok = grid.contains(wc)
    grown[wc[ok, 0], wc[ok, 1]] = False
    return occupied | grown


def _within_body(world: World, grid: GridSpec, occupied: np.ndarray) -> np.ndarray:
    """Free cells whose centre is closer than ``DRONE_RADIUS`` to a row, a post or the
    field's edge. Only a cell beside an occupied one can be (``grid.body_clearance``)."""
    near = body_clearance(occupied, DRONE_RADIUS, grid.cell)
    out = np.zeros_like(occupied)
    if not near.any():
        return out
    rc = np.argwhere(near)
    walls = [*world.static_obstacles(), world.boundary.boundary]
    close = shapely.distance(shapely.union_all(walls), shapely.points(grid.to_metric(rc))) < DRONE_RADIUS
    out[rc[close, 0], rc[close, 1]] = True
    return out


def _check_one_part(world: World, flown: list[Aisle]) -> None:
    """Refuse a field of separate parts whose aisles lie in more than one of them: no path
    joins them inside the field."""
    parts = getattr(world.boundary, "geoms", ())
    if len(parts) < 2:
        return
    mids = shapely.points([np.add(a.start, a.end) / 2 for a in flown])
    used = [k for k, g in enumerate(parts) if shapely.dwithin(g, mids, 1e-6).any()]
    if len(used) > 1:
        raise CoverageError(
            f"world {world.name!r}: the field is in {len(parts)} separate parts and its aisles lie in "
            f"{len(used)} of them (parts {', '.join(map(str, used))}); no flight joins them inside the field: "
            "plan each part as its own world"
        )


def _check_start(start_xy: tuple[float, float] | None) -> np.ndarray | None:
    if start_xy is None:
        return None
    try:
        p = np.asarray(start_xy, dtype=float).reshape(2)
    except (TypeError, ValueError):
        raise CoverageError(f"start_xy must be an (x, y) pair of numbers, got {start_xy!r}") from None
    if not np.all(np.isfinite(p)):
        raise CoverageError(f"start_xy must be finite, got {start_xy!r}")
    return p


def _boustrophedon(flown: list[Aisle], start: np.ndarray | None) -> list[Aisle]:
    """The pieces in flying order: midline by midline, every other one reversed, starting
    at the end of the first or last midline nearest ``start``."""
    groups: list[list[Aisle]] = []
    for a in flown:
        if groups and groups[-1][0].index == a.index:
            groups[-1].append(a)
        else:
            groups.append([a])
    first_reversed = False
    if start is not None:
        ends = [groups[0][0].start, groups[0][-1].end, groups[-1][0].start, groups[-1][-1].end]
        best = int(np.argmin([math.dist(start, e) for e in ends]))
        if best >= 2:
            groups = groups[::-1]
        first_reversed = best in (1, 3)
    ordered: list[Aisle] = []
    for i, g in enumerate(groups):
        rev = (i % 2 == 1) != first_reversed
        ordered += [a.reversed() for a in reversed(g)] if rev else g
    return ordered


def _waypoints(ordered: list[Aisle], spacing: float) -> np.ndarray:
    """Waypoints along every piece at most ``spacing`` apart, both ends included; the
    count is checked against ``MAX_WAYPOINTS`` before any array is made."""
    counts = [max(1, int(math.ceil(a.length / spacing - 1e-9))) + 1 for a in ordered]
    total = sum(counts)
    if total > MAX_WAYPOINTS:
        raise CoverageError(f"waypoint_spacing {spacing:g} m gives {total:,} waypoints, more than MAX_WAYPOINTS "
                            f"({MAX_WAYPOINTS:,}); widen the spacing, split the field, or raise "
                            "vinescout.planning.coverage.MAX_WAYPOINTS")
    return np.concatenate([_aisle_waypoints(np.array(a.start), np.array(a.end), spacing) for a in ordered])


def _aisle_waypoints(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    n = max(1, int(math.ceil(math.dist(a, b) / spacing - 1e-9)))
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return a + t * (b - a)


def _costs(occupied: np.ndarray, spec: CoverageSpec) -> np.ndarray:
    """Metric-W cell costs: obstacles (and cells outside the field) inf, the safety ring priced."""
    classes = np.full(occupied.shape, CellClass.FREE, dtype=np.uint8)
    classes[safety_ring(occupied, spec.safety_cells)] = CellClass.SAFETY
    classes[occupied] = CellClass.OBSTACLE
    scheme = CostScheme(global_path=0.0, free=0.0, unknown=0.0, safety=spec.safety_cost)
    return cell_costs(classes, "W", scheme)


def _route_through(
    costs: np.ndarray, grid: GridSpec, xy: np.ndarray, cells: np.ndarray, window: int = 20, *, smooth: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Dense metric path through the waypoints, and each waypoint's index in it.

    A leg whose straight segment crosses only zero-cost cells is flown straight (sampled
    at the cell size); any other leg is routed with A* in a window around its two ends
    (cheap on a 2000x2000 field), and on the whole grid only if the window has no route.
    A leg with no route at all is refused: flying it straight would cross a row or leave
    the field. The dense path is held to ``MAX_PATH_POINTS``. ``smooth``: each A* leg is
    string-pulled (``planning.smoothing.shortcut_path``, clearance to the ``inf`` cells).
    """
    straight = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) / grid.cell + len(xy)
    _check_path_points(straight, "at least")
    points: list[np.ndarray] = [xy[:1]]
    index = [0]
    clearance = obstacle_clearance(np.isinf(costs)) if smooth else None
    for i in range(1, len(xy)):
        metric = _leg(costs, grid, xy, cells, i, window, clearance)
        points.append(metric)
        index.append(index[-1] + len(metric))
        _check_path_points(index[-1] + 1, "more than")
    return np.concatenate(points), np.array(index, dtype=np.int64)


def _leg(costs: np.ndarray, grid: GridSpec, xy: np.ndarray, cells: np.ndarray, i: int, window: int,
         clearance: np.ndarray | None = None) -> np.ndarray:
    """The points after waypoint ``i - 1`` up to waypoint ``i`` (exactly), straight or by A*
    (string-pulled when a ``clearance`` is given)."""
    a, b = xy[i - 1], xy[i]
    line = polyline_cells(grid, np.stack([a, b]))
    if len(line) and np.all(costs[line[:, 0], line[:, 1]] == 0.0):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / grid.cell - 1e-9)))
        return a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a)
    leg = _astar_windowed(costs, tuple(cells[i - 1]), tuple(cells[i]), window)
    if leg is None:
        raise CoverageError(
            f"waypoint {i} at ({b[0]:.2f}, {b[1]:.2f}) cannot be reached from waypoint {i - 1} at "
            f"({a[0]:.2f}, {a[1]:.2f}) without crossing a row, a post or the field's outline: the field is in "
            "separate parts, or rows reach its outline with no headland to turn in; split it into blocks"
        )
    metric = grid.to_metric(leg[1:]) if len(leg) > 1 else xy[i: i + 1].copy()
    metric[-1] = b  # end exactly on the waypoint, not its cell centre
    if clearance is not None and len(metric) > 1:
        metric = shortcut_path(np.vstack([a[None], metric]), grid, costs, clearance)[1:]
    return metric


def _check_path_points(n: float, how: str) -> None:
    if n > MAX_PATH_POINTS:
        raise CoverageError(f"the coverage path needs {how} {n:,.0f} points (one per {L_CELL:g} m cell), more than "
                            f"MAX_PATH_POINTS ({MAX_PATH_POINTS:,}); split the field into blocks, or raise "
                            "vinescout.planning.coverage.MAX_PATH_POINTS")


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
