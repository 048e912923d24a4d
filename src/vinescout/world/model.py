"""The vineyard world: plain, frozen geometry in a local metric frame (x east, y north).

Obstacles are vertical extrusions from the ground: polygons (vine canopies) and circles
(posts, barrels), each with a height. Everything a planner or sensor needs is derived
from this one description.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box


@dataclass(frozen=True)
class VineRow:
    """A straight vine row: the trunk line from ``start`` to ``end`` and its canopy width."""

    start: tuple[float, float]
    end: tuple[float, float]
    canopy_width: float
    height: float = 1.8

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


BARREL_AREA = 1.0
"""Barrel footprint in m^2 (paper: cylindric barrels of 1 m^2)."""
BARREL_RADIUS = float(np.sqrt(BARREL_AREA / np.pi))
BARREL_HEIGHT = 1.2
"""Taller than the 1 m flight altitude, so the ToF's horizontal ray row sees them."""


@dataclass(frozen=True)
class World:
    """A vineyard area: boundary box, vine rows, posts, barrels and hotspots.

    ``bounds`` is (xmin, ymin, xmax, ymax). ``row_spacing`` is kept so planners know
    the aisle geometry without re-deriving it.
    """

    bounds: tuple[float, float, float, float]
    rows: tuple[VineRow, ...] = ()
    posts: tuple[Circle, ...] = ()
    barrels: tuple[Circle, ...] = ()
    hotspots: tuple[Hotspot, ...] = ()
    row_spacing: float = 2.8
    name: str = "vineyard"
    meta: dict = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self) -> None:
        xmin, ymin, xmax, ymax = self.bounds
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"World.bounds must be (xmin, ymin, xmax, ymax) with max > min, got {self.bounds}")

    @property
    def width(self) -> float:
        return self.bounds[2] - self.bounds[0]

    @property
    def height(self) -> float:
        return self.bounds[3] - self.bounds[1]

    @property
    def boundary(self) -> Polygon:
        return box(*self.bounds)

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
        """Whether the point (with a clearance radius) is inside the bounds and off every obstacle."""
        p = Point(x, y)
        if not self.boundary.contains(p):
            return False
        return self.obstacle_union.distance(p) > clearance if clearance > 0 else not self.obstacle_union.intersects(p)
