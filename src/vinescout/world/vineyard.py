"""Parametric vineyard generator and the paper's environment presets.

``generate_vineyard`` lays a rectangular block out (the presets); ``vineyard_in_field``
fills any field polygon (concave, with holes) with rows, as real blocks are.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString

from vinescout.world.model import MAX_COORDINATE, Circle, Field, VineRow, World, WorldError, check_field

MAX_OBJECTS = 200_000
"""Most rows plus posts one generated vineyard may hold (the 200 x 200 m preset has some
3000); refused before generating. Raise ``vinescout.world.vineyard.MAX_OBJECTS`` for more."""

MIN_ROW_LENGTH = 1.0
"""Metres: a row piece shorter than this (a corner of a field cut by its outline) is not planted."""


@dataclass(frozen=True)
class VineyardSpec:
    """Geometry of a block of straight, parallel vine rows.

    Rows run along ``orientation`` (radians, CCW from +x) and are centred across the
    block; ``headland`` is the free strip at both row ends where vehicles turn.
    """

    width: float = 40.0
    height: float = 40.0
    row_spacing: float = 2.8
    canopy_width: float = 0.6
    canopy_height: float = 1.8
    headland: float = 2.0
    post_spacing: float = 5.0
    post_radius: float = 0.05
    orientation: float = 0.0
    name: str = "vineyard"

    def __post_init__(self) -> None:
        bad = [k for k in _NUMBERS if not _finite(getattr(self, k))]
        if not bad:
            checks = {
                "width": 0 < self.width <= MAX_COORDINATE,
                "height": 0 < self.height <= MAX_COORDINATE,
                "row_spacing": self.row_spacing > self.canopy_width > 0,
                "canopy_width": self.canopy_width > 0,
                "canopy_height": self.canopy_height > 0,
                "headland": 0 <= self.headland < self.width / 2,
                "post_spacing": self.post_spacing > 0,
                "post_radius": self.post_radius >= 0,
            }
            bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise WorldError(f"VineyardSpec: invalid {', '.join(bad)} in {self}")


_NUMBERS = ("width", "height", "row_spacing", "canopy_width", "canopy_height", "headland", "post_spacing",
            "post_radius", "orientation")


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)


PRESETS: dict[str, VineyardSpec] = {
    "env1": VineyardSpec(width=10.0, height=10.0, headland=1.5, name="env1"),
    "env2": VineyardSpec(width=20.0, height=20.0, headland=2.0, name="env2"),
    "env3": VineyardSpec(width=40.0, height=40.0, headland=2.0, name="env3"),
    "field": VineyardSpec(width=200.0, height=200.0, headland=4.0, name="field"),
}
"""The paper's Env 1/2/3 (10, 20, 40 m squares) and its 200x200 m vineyard."""


def preset(name: str) -> VineyardSpec:
    try:
        return PRESETS[name.lower()]
    except (KeyError, AttributeError):
        raise WorldError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}") from None


def row_offsets(spec: VineyardSpec) -> np.ndarray:
    """Across-row coordinates of the row centrelines, centred in the block."""
    return _offsets(spec.height, spec.row_spacing, f"block height {spec.height} m")


def _offsets(extent: float, spacing: float, what: str) -> np.ndarray:
    n = int(math.floor(extent / spacing + 1e-9))
    if n < 1:
        raise WorldError(f"{what} holds no row at spacing {spacing} m")
    if n > MAX_OBJECTS:
        raise WorldError(f"{what} at spacing {spacing} m makes {n:,} rows, more than MAX_OBJECTS ({MAX_OBJECTS:,}); "
                         "split the field into blocks, or raise vinescout.world.vineyard.MAX_OBJECTS")
    first = (extent - (n - 1) * spacing) / 2.0
    return first + spacing * np.arange(n)


def _check_object_count(n_rows: int, row_length: float, spec: VineyardSpec) -> None:
    """Refuse a layout of more than ``MAX_OBJECTS`` rows and posts before building it."""
    n = n_rows * (2 + row_length / spec.post_spacing)
    if n > MAX_OBJECTS:
        raise WorldError(
            f"VineyardSpec {spec.name!r}: {n_rows} rows with posts every {spec.post_spacing:g} m make about "
            f"{n:.3g} objects, more than MAX_OBJECTS ({MAX_OBJECTS:,}); split the field into blocks, widen "
            "post_spacing, or raise vinescout.world.vineyard.MAX_OBJECTS"
        )


def _posts_along(start: tuple[float, float], end: tuple[float, float], spec: VineyardSpec) -> list[Circle]:
    """Posts at both ends of a row and at most ``post_spacing`` apart between them."""
    n_posts = max(1, int(math.ceil(math.dist(start, end) / spec.post_spacing - 1e-9)))
    t = np.linspace(0.0, 1.0, n_posts + 1)
    xs = start[0] + t * (end[0] - start[0])
    ys = start[1] + t * (end[1] - start[1])
    return [Circle(float(x), float(y), spec.post_radius, spec.canopy_height) for x, y in zip(xs, ys)]


def generate_vineyard(spec: VineyardSpec | str = "env3") -> World:
    """Build the ``World`` of a vineyard block (rows and posts, no barrels or hotspots).

    The block is laid out with rows along +x in [0, width] x [0, height] and then
    rotated by ``orientation`` about its centre; bounds are the rotated block's box.
    """
    if isinstance(spec, str):
        spec = preset(spec)
    offsets = row_offsets(spec)
    _check_object_count(len(offsets), spec.width, spec)
    cx, cy = spec.width / 2.0, spec.height / 2.0
    c, s = math.cos(spec.orientation), math.sin(spec.orientation)

    def rot(x: float, y: float) -> tuple[float, float]:
        dx, dy = x - cx, y - cy
        return (float(cx + c * dx - s * dy), float(cy + s * dx + c * dy))

    x0, x1 = spec.headland, spec.width - spec.headland
    rows: list[VineRow] = []
    posts: list[Circle] = []
    n_posts = max(1, int(math.ceil((x1 - x0) / spec.post_spacing - 1e-9)))
    post_x = np.linspace(x0, x1, n_posts + 1)
    for y in offsets:
        rows.append(VineRow(rot(x0, y), rot(x1, y), spec.canopy_width, spec.canopy_height))
        for px in post_x:
            posts.append(Circle(*rot(float(px), float(y)), spec.post_radius, spec.canopy_height))
    if spec.orientation == 0.0:
        bounds = (0.0, 0.0, spec.width, spec.height)
    else:
        corners = np.array([rot(0, 0), rot(spec.width, 0), rot(spec.width, spec.height), rot(0, spec.height)])
        bounds = (*corners.min(axis=0).tolist(), *corners.max(axis=0).tolist())
    return World(
        bounds=tuple(float(b) for b in bounds),
        rows=tuple(rows),
        posts=tuple(posts),
        row_spacing=spec.row_spacing,
        name=spec.name,
        meta={"spec": asdict(spec)},
    )


def vineyard_in_field(field: Field, spec: VineyardSpec | str = VineyardSpec(), *, name: str | None = None) -> World:
    """Fill a field polygon (concave, with holes, in parts) with straight parallel rows.

    Uses ``spec``'s row spacing, canopy, posts and orientation (its width and height are
    the block's, ignored here). Rows keep ``headland`` metres of free ground between
    their canopy and the outline (or a hole) on every side, are centred across the
    field, and a row that the outline or a hole cuts becomes several rows; pieces
    shorter than ``MIN_ROW_LENGTH`` are not planted. Raises ``WorldError`` when the field
    holds no row.
    """
    if isinstance(spec, str):
        spec = preset(spec)
    field = check_field(field)
    label = name or spec.name
    theta = spec.orientation
    flat = affinity.rotate(field, -theta, origin=(0.0, 0.0), use_radians=True)  # rows along +x
    inner = flat.buffer(-(spec.headland + spec.canopy_width / 2.0))
    if inner.is_empty:
        raise WorldError(f"field {label!r} holds no row: nothing of it lies {spec.headland + spec.canopy_width / 2:g} m "
                         "(headland plus half a canopy) inside its outline")
    xmin, ymin, xmax, ymax = inner.bounds
    offsets = ymin + _offsets(ymax - ymin, spec.row_spacing, f"field {label!r}")
    _check_object_count(len(offsets), xmax - xmin, spec)
    c, s = math.cos(theta), math.sin(theta)

    def back(x: float, y: float) -> tuple[float, float]:
        return (float(c * x - s * y), float(s * x + c * y)) if theta else (float(x), float(y))

    rows: list[VineRow] = []
    posts: list[Circle] = []
    for y in offsets:
        for a, b in _pieces(inner, xmin - 1.0, xmax + 1.0, float(y)):
            start, end = back(a, y), back(b, y)
            rows.append(VineRow(start, end, spec.canopy_width, spec.canopy_height))
            posts += _posts_along(start, end, spec)
    if not rows:
        raise WorldError(f"field {label!r} holds no row of at least {MIN_ROW_LENGTH:g} m")
    return World(
        bounds=tuple(float(v) for v in field.bounds),  # type: ignore[arg-type]
        rows=tuple(rows),
        posts=tuple(posts),
        row_spacing=spec.row_spacing,
        name=label,
        meta={"spec": asdict(replace(spec, name=label))},
        boundary=field,
    )


def _pieces(region: shapely.Geometry, x0: float, x1: float, y: float) -> list[tuple[float, float]]:
    """The x-intervals of the line at ``y`` inside ``region``, left to right, long enough to plant."""
    cut = region.intersection(LineString([(x0, y), (x1, y)]))
    spans = []
    for g in shapely.get_parts(cut):
        if isinstance(g, LineString) and g.length >= MIN_ROW_LENGTH:
            xs = np.asarray(g.coords)[:, 0]
            spans.append((float(xs.min()), float(xs.max())))
    return sorted(spans)
