"""The vineyard world: plain, frozen geometry in a local metric frame (x east, y north).

Obstacles are vertical extrusions from the ground: polygons (vine canopies) and circles
(posts, barrels), each with a height. Everything a planner or sensor needs is derived
from this one description.

The field itself is ``World.boundary``, a polygon that may be concave or hold holes (a
shed, a pond), or a multipolygon; ``World.bounds`` stays its bounding box. A world built
without a boundary is the box of its bounds, which is what every generated preset is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon, box

from vinescout.errors import VinescoutError

MAX_COORDINATE = 1e8
"""Metres: the largest coordinate magnitude accepted. Projected frames (UTM northings
reach 1e7 m) fit; anything larger is not a field, and squares of such numbers overflow."""


class WorldError(VinescoutError):
    """A world value that cannot describe a field (non-finite, out of range, inconsistent)."""


def check_coordinate(what: str, v: Any) -> float:
    """``v`` as a float, or ``WorldError`` naming ``what`` when not a finite number in range."""
    try:
        f = float(v)
    except (TypeError, ValueError, OverflowError):
        raise WorldError(f"{what} must be a finite number, got {v!r}") from None
    if not math.isfinite(f) or isinstance(v, bool):
        raise WorldError(f"{what} must be a finite number, got {v!r}")
    if abs(f) > MAX_COORDINATE:
        raise WorldError(f"{what} = {f:g} m is beyond MAX_COORDINATE ({MAX_COORDINATE:g} m from the local origin; "
                         "vinescout.world.model.MAX_COORDINATE): move the origin near the field")
    return f


def check_length(what: str, v: Any, *, positive: bool = False) -> float:
    """A finite size in metres (>= 0, or > 0 with ``positive``), else ``WorldError`` naming ``what``."""
    f = check_coordinate(what, v)
    if f < 0 or (positive and f == 0):
        raise WorldError(f"{what} must be {'> 0' if positive else '>= 0'} m, got {v!r}")
    return f


def _check_point(what: str, p: Any) -> None:
    try:
        x, y = p
    except (TypeError, ValueError):
        raise WorldError(f"{what} must be an (x, y) pair, got {p!r}") from None
    check_coordinate(f"{what} x", x)
    check_coordinate(f"{what} y", y)


@dataclass(frozen=True)
class VineRow:
    """A straight vine row: the trunk line from ``start`` to ``end`` and its canopy width."""

    start: tuple[float, float]
    end: tuple[float, float]
    canopy_width: float
    height: float = 1.8

    def __post_init__(self) -> None:
        _check_point("VineRow.start", self.start)
        _check_point("VineRow.end", self.end)
        check_length("VineRow.canopy_width", self.canopy_width)
        check_length("VineRow.height", self.height)

    @property
    def centerline(self) -> LineString:
        return LineString([self.start, self.end])

    @property
    def footprint(self) -> Polygon:
        """The canopy as a rectangle (flat caps): what the drone must not enter."""
        return self.centerline.buffer(self.canopy_width / 2.0, cap_style="flat")


@dataclass(frozen=True)
class Circle:
    """A round obstacle (post or barrel): centre, radius and height in metres."""

    x: float
    y: float
    radius: float
    height: float

    def __post_init__(self) -> None:
        check_coordinate("Circle.x", self.x)
        check_coordinate("Circle.y", self.y)
        check_length("Circle.radius", self.radius)
        check_length("Circle.height", self.height)

    @property
    def footprint(self) -> Polygon:
        return Point(self.x, self.y).buffer(self.radius, quad_segs=16)


@dataclass(frozen=True)
class Hotspot:
    """A place where pests were seen (or, in a generated world, are)."""

    x: float
    y: float
    count: int = 1
    label: str = "popillia_japonica"

    def __post_init__(self) -> None:
        check_coordinate("Hotspot.x", self.x)
        check_coordinate("Hotspot.y", self.y)


BARREL_AREA = 1.0
"""Barrel footprint in m^2 (paper: cylindric barrels of 1 m^2)."""
BARREL_RADIUS = float(np.sqrt(BARREL_AREA / np.pi))
BARREL_HEIGHT = 1.2
"""Taller than the 1 m flight altitude, so the ToF's horizontal ray row sees them."""
DRONE_RADIUS = 0.065
"""Half-width of the Crazyflie 2.1 with its propellers: the body a way between obstacles must fit."""

Field = Polygon | MultiPolygon
"""A field outline: one polygon (holes allowed) or several disjoint ones."""


def check_field(geom: Any, what: str = "field") -> Field:
    """``geom`` when it is a valid (multi)polygon of positive area with finite coordinates in range.

    Raises ``WorldError`` naming ``what`` and the reason (shapely's validity reason for a
    self-intersecting ring or a hole outside its shell).
    """
    if not isinstance(geom, (Polygon, MultiPolygon)):
        raise WorldError(f"{what} must be a shapely Polygon or MultiPolygon, got {type(geom).__name__}")
    xy = shapely.get_coordinates(geom)
    if len(xy) == 0 or geom.is_empty:
        raise WorldError(f"{what} is empty")
    if not np.all(np.isfinite(xy)):
        raise WorldError(f"{what} has a non-finite coordinate")
    if np.abs(xy).max() > MAX_COORDINATE:
        raise WorldError(f"{what} has a coordinate beyond MAX_COORDINATE ({MAX_COORDINATE:g} m; "
                         "vinescout.world.model.MAX_COORDINATE)")
    if not geom.is_valid:
        raise WorldError(f"{what} is not a valid polygon: {shapely.is_valid_reason(geom)}")
    if not geom.area > 0:
        raise WorldError(f"{what} has no area")
    return geom


@dataclass(frozen=True)
class World:
    """A vineyard area: field outline, vine rows, posts, barrels and hotspots.

    ``bounds`` is (xmin, ymin, xmax, ymax). ``boundary`` is the field polygon (holes and
    several parts allowed) whose bounding box is ``bounds``; left out, it is the box of
    ``bounds``. Nothing of the field outside ``boundary`` may be flown over. ``row_spacing``
    is kept so planners know the aisle geometry without re-deriving it.
    """

    bounds: tuple[float, float, float, float]
    rows: tuple[VineRow, ...] = ()
    posts: tuple[Circle, ...] = ()
    barrels: tuple[Circle, ...] = ()
    hotspots: tuple[Hotspot, ...] = ()
    row_spacing: float = 2.8
    name: str = "vineyard"
    meta: dict = field(default_factory=dict, compare=False, hash=False)
    boundary: Field | None = None

    def __post_init__(self) -> None:
        try:
            xmin, ymin, xmax, ymax = (check_coordinate(f"World.bounds[{i}]", v) for i, v in enumerate(self.bounds))
        except (TypeError, ValueError) as e:
            if isinstance(e, WorldError):
                raise
            raise WorldError(f"World.bounds must be (xmin, ymin, xmax, ymax), got {self.bounds!r}") from None
        if not (xmax > xmin and ymax > ymin):
            raise WorldError(f"World.bounds must be (xmin, ymin, xmax, ymax) with max > min, got {self.bounds}")
        check_length("World.row_spacing", self.row_spacing, positive=True)
        object.__setattr__(self, "boundary", _normal_field(self.boundary, self.bounds))

    @property
    def width(self) -> float:
        return self.bounds[2] - self.bounds[0]

    @property
    def height(self) -> float:
        return self.bounds[3] - self.bounds[1]

    @property
    def is_box(self) -> bool:
        """Whether the field is its bounding box (every generated preset is)."""
        return _is_box(self.boundary, self.bounds)

    @property
    def area(self) -> float:
        """Field area in m^2 (holes excluded); the box's width x height for a box field."""
        return self.width * self.height if self.is_box else float(self.boundary.area)

    def with_barrels(self, barrels: tuple[Circle, ...]) -> "World":
        return replace(self, barrels=tuple(barrels))

    def with_hotspots(self, hotspots: tuple[Hotspot, ...]) -> "World":
        return replace(self, hotspots=tuple(hotspots))

    def static_obstacles(self) -> list[Polygon]:
        """Footprints known before the mission (rows and posts): what the global planner sees."""
        return [r.footprint for r in self.rows] + [p.footprint for p in self.posts]

    def obstacles(self) -> list[Polygon]:
        """All footprints, barrels included."""
        return self.static_obstacles() + [b.footprint for b in self.barrels]

    @cached_property
    def obstacle_union(self) -> shapely.Geometry:
        return shapely.union_all(self.obstacles())

    def is_free(self, x: float, y: float, clearance: float = 0.0) -> bool:
        """Whether the point (with a clearance radius from obstacles) is inside the field
        (off its holes) and off every obstacle."""
        if not shapely.contains_xy(self.boundary, x, y):
            return False
        p = Point(x, y)
        return self.obstacle_union.distance(p) > clearance if clearance > 0 else not self.obstacle_union.intersects(p)


def _is_box(geom: Field, bounds: tuple[float, float, float, float]) -> bool:
    return isinstance(geom, Polygon) and not geom.interiors and geom.area >= 0.999999 * _box_area(bounds) \
        and bool(geom.equals(box(*bounds)))


def _box_area(bounds: tuple[float, float, float, float]) -> float:
    return (bounds[2] - bounds[0]) * (bounds[3] - bounds[1])


def _normal_field(geom: Field | None, bounds: tuple[float, float, float, float]) -> Field:
    """The field in one canonical form: the exact box when it is one, otherwise oriented
    counter-clockwise (holes clockwise, as RFC 7946 has it) and prepared for fast tests."""
    if geom is None:
        out: Field = box(*bounds)
    else:
        check_field(geom, "World.boundary")
        got = tuple(float(v) for v in geom.bounds)
        scale = max(1.0, *(abs(v) for v in bounds))
        if any(abs(a - b) > 1e-9 * scale for a, b in zip(got, bounds)):
            raise WorldError(f"World.boundary's bounding box {got} is not World.bounds {tuple(bounds)}")
        out = box(*bounds) if _is_box(geom, bounds) else shapely.orient_polygons(geom, exterior_cw=False)
    shapely.prepare(out)
    return out
