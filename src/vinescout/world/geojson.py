"""GeoJSON in/out of a ``World``, in a local metric frame.

File layout (a FeatureCollection)::

    {"type": "FeatureCollection",
     "properties": {"frame": "local-xy-m", "units": "m", "axes": "x east, y north",
                    "format": "vinescout-world", "version": 1,
                    "name": ..., "row_spacing": ..., "meta": {...}},
     "features": [...]}

Coordinates are **not** WGS84 longitude/latitude (RFC 7946's default): they are metres
in a local frame with x east, y north and an arbitrary origin, as allowed by prior
arrangement (RFC 7946, section 4); ``properties.frame`` says so and is checked on read.
Every feature carries ``properties.kind``:

============  ============  =================================================
kind          geometry      properties
============  ============  =================================================
boundary      Polygon or    (exactly one) the field: any valid polygon, holes
              MultiPolygon  and several parts allowed; a box field is written
                            as its axis-aligned box
row           LineString    canopy_width (m, > 0), height (m, > 0, optional)
post          Point         radius (m, >= 0), height (m, > 0)
barrel        Point         radius (m, > 0), height (m, > 0)
hotspot       Point         count (int >= 1, optional), label (str, optional)
============  ============  =================================================

Optional properties default to the ``World`` dataclasses' defaults. Positions are
``[x, y]``: exactly two finite numbers within ``MAX_COORDINATE`` of the origin (heights
are properties, not z). Rows (their whole trunk line) and post/barrel/hotspot points
must lie inside the field, off its holes.

Other features, such as coverage paths (``path_feature``), travel in the same file as
*extras*: a feature is an extra when its kind is one of ``EXTRA_KINDS`` or its
properties hold ``"extra": true`` (``world_to_geojson`` adds that flag to extras of any
other kind). ``parse_geojson``/``load_geojson`` return extras next to the world;
``world_from_geojson``/``read_geojson`` ignore them. Any other kind is an error, so a
typo such as ``"barel"`` is caught rather than silently dropped.

Reading is bounded: files past ``MAX_FILE_BYTES``, more than ``MAX_BARRELS`` barrels and
values nested deeper than ``MAX_DEPTH`` are refused. Every problem is a ``GeoJSONError``
(a ``VinescoutError``) naming the file, the feature index and the field.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon

from vinescout.errors import VinescoutError
from vinescout.io import atomic_write_json
from vinescout.world.model import MAX_COORDINATE, Circle, Field, Hotspot, VineRow, World, WorldError

FRAME = "local-xy-m"
"""Value of ``properties.frame``: local metric frame, x east, y north, metres."""
FORMAT = "vinescout-world"
VERSION = 1
WORLD_KINDS = ("boundary", "row", "post", "barrel", "hotspot")
EXTRA_KINDS = ("path", "route", "waypoints", "area", "annotation")
"""Kinds that are never world geometry: read back as extras without an ``extra`` flag."""

MAX_FILE_BYTES = 64 * 2**20
"""Largest file read (64 MiB, some 400k features). Raise ``vinescout.world.geojson.MAX_FILE_BYTES``
for bigger fields; the paper's 200 x 200 m vineyard is under 1 MiB."""
MAX_BARRELS = 100_000
"""Most barrels read from one file: a 200 x 200 m field holds 40 000 of 1 m^2. Raise
``vinescout.world.geojson.MAX_BARRELS`` for more."""
MAX_DEPTH = 64
"""Deepest nesting of arrays and objects accepted in ``meta`` and in extra features (kept
and written back); the JSON text itself is refused where Python's parser gives up."""

_ROW_DEFAULT_HEIGHT = VineRow.__dataclass_fields__["height"].default
_HOTSPOT_DEFAULTS = {k: Hotspot.__dataclass_fields__[k].default for k in ("count", "label")}


class GeoJSONError(VinescoutError):
    """A GeoJSON world file that cannot be read; the message names file, feature and field."""


# --- writing ---------------------------------------------------------------------------


def world_to_geojson(world: World, extra_features: Iterable[Mapping[str, Any]] = ()) -> dict:
    """The world as a FeatureCollection dict (plain JSON types), extras appended."""
    features: list[dict] = [_boundary_feature(world)]
    for r in world.rows:
        features.append(
            _feature("LineString", [list(r.start), list(r.end)], kind="row", canopy_width=r.canopy_width, height=r.height)
        )
    for kind, circles in (("post", world.posts), ("barrel", world.barrels)):
        for c in circles:
            features.append(_feature("Point", [c.x, c.y], kind=kind, radius=c.radius, height=c.height))
    for h in world.hotspots:
        features.append(_feature("Point", [h.x, h.y], kind="hotspot", count=h.count, label=h.label))
    for i, f in enumerate(extra_features):
        features.append(_as_extra(f, i))
    return {
        "type": "FeatureCollection",
        "properties": {
            "frame": FRAME,
            "units": "m",
            "axes": "x east, y north",
            "format": FORMAT,
            "version": VERSION,
            "name": world.name,
            "row_spacing": world.row_spacing,
            "meta": _plain(world.meta),
        },
        "features": features,
    }


def _boundary_feature(world: World) -> dict:
    """The field: its box corners counter-clockwise from (xmin, ymin), or its rings."""
    if world.is_box:
        xmin, ymin, xmax, ymax = world.bounds
        return _feature("Polygon", [[[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax], [xmin, ymin]]],
                        kind="boundary")
    geom = world.boundary
    if isinstance(geom, MultiPolygon):
        return _feature("MultiPolygon", [_rings(p) for p in geom.geoms], kind="boundary")
    return _feature("Polygon", _rings(geom), kind="boundary")


def _rings(poly: Polygon) -> list[list[list[float]]]:
    return [np.asarray(r.coords)[:, :2].tolist() for r in (poly.exterior, *poly.interiors)]


def write_geojson(world: World, path: str | os.PathLike, extra_features: Iterable[Mapping[str, Any]] = ()) -> Path:
    """Write ``world_to_geojson(world, extra_features)`` to ``path`` atomically."""
    return atomic_write_json(path, world_to_geojson(world, extra_features))


def path_feature(
    xy: np.ndarray,
    *,
    z: Iterable[float] | None = None,
    yaw: Iterable[float] | None = None,
    kind: str = "path",
    **properties: Any,
) -> dict:
    """A LineString extra feature for a coverage path or route through (N >= 2, 2) points.

    Per-vertex ``z`` (m) and ``yaw`` (rad) become property lists of length N; any other
    keyword becomes a property (numpy values are converted to plain JSON types).
    """
    pts = np.asarray(xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise GeoJSONError(f"path_feature needs an (N >= 2, 2) array of points, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise GeoJSONError("path_feature: points must be finite")
    props: dict[str, Any] = {"kind": kind}
    for name, values in (("z", z), ("yaw", yaw)):
        if values is not None:
            v = np.asarray(values, dtype=float).reshape(-1)
            if len(v) != len(pts):
                raise GeoJSONError(f"path_feature: {name} has {len(v)} values for {len(pts)} points")
            props[name] = v.tolist()
    props.update(_plain(properties))
    if kind in WORLD_KINDS:
        raise GeoJSONError(f"path_feature: kind {kind!r} is reserved for world geometry")
    if kind not in EXTRA_KINDS:
        props["extra"] = True
    return {"type": "Feature", "geometry": {"type": "LineString", "coordinates": pts.tolist()}, "properties": props}


def path_from_feature(feature: Mapping[str, Any]) -> tuple[np.ndarray, dict]:
    """(N, 2) points and the properties of a LineString feature (e.g. from ``path_feature``)."""
    geom = feature.get("geometry") if isinstance(feature, Mapping) else None
    if not isinstance(geom, Mapping) or geom.get("type") != "LineString":
        got = geom.get("type") if isinstance(geom, Mapping) else _jtype(geom)
        raise GeoJSONError(f"not a LineString feature: geometry type {got!r}")
    coords = geom.get("coordinates")
    if not isinstance(coords, list) or not coords:
        raise GeoJSONError(f"LineString coordinates must be a non-empty array of positions, got {_jtype(coords)}")
    at = _Where("<feature>", 0)
    pts = [_position(at, p[:2] if isinstance(p, list) else p, f"coordinates[{j}]") for j, p in enumerate(coords)]
    props = feature.get("properties")
    return np.array(pts, dtype=float).reshape(-1, 2), dict(props) if isinstance(props, Mapping) else {}


# --- reading ---------------------------------------------------------------------------


def read_geojson(path: str | os.PathLike) -> World:
    """The ``World`` stored at ``path`` (extras ignored)."""
    return load_geojson(path)[0]


def load_geojson(path: str | os.PathLike) -> tuple[World, list[dict]]:
    """The ``World`` stored at ``path`` and its extra features, in file order."""
    return parse_geojson(_load_json(path), source=str(path))


def world_from_geojson(obj: Any, source: str = "<memory>") -> World:
    """The ``World`` of a parsed GeoJSON object (extras ignored)."""
    return parse_geojson(obj, source)[0]


def parse_geojson(obj: Any, source: str = "<memory>") -> tuple[World, list[dict]]:
    """Validate a parsed GeoJSON object; return its ``World`` and its extra features."""
    top, features = _collection(obj, source)
    parts = _Parts()
    for i, f in enumerate(features):
        _read_feature(_Where(source, i), f, parts)
    return _build_world(source, top, parts), parts.extras


# --- reading: the file -----------------------------------------------------------------


class _BadNumber(Exception):
    """Raised inside the JSON parser for a number JSON (RFC 8259) cannot hold."""


def _load_json(path: str | os.PathLike) -> Any:
    """The parsed file, read with a size limit and strict numbers."""
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise GeoJSONError(f"{path}: cannot read the file: {e.strerror or e}") from None
    if len(data) > MAX_FILE_BYTES:
        raise GeoJSONError(f"{path}: the file is larger than MAX_FILE_BYTES ({MAX_FILE_BYTES:,} bytes); "
                           "split the field, or raise vinescout.world.geojson.MAX_FILE_BYTES")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise GeoJSONError(f"{path}: cannot read the file: not UTF-8 text ({e.reason} at byte {e.start})") from None
    try:
        return json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float)
    except json.JSONDecodeError as e:
        raise GeoJSONError(f"{path}: not valid JSON: {e}") from None
    except _BadNumber as e:
        raise GeoJSONError(f"{path}: not valid JSON: {e}") from None
    except RecursionError:
        raise GeoJSONError(f"{path}: not readable JSON: arrays or objects nested too deeply "
                           f"(more than {MAX_DEPTH} levels are refused anyway)") from None
    except ValueError as e:  # e.g. an integer literal of more than 4300 digits
        raise GeoJSONError(f"{path}: not valid JSON: {e}") from None


def _refuse_constant(name: str) -> Any:
    raise _BadNumber(f"{name} is not a JSON number (RFC 8259); write a finite number")


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise _BadNumber(f"the number {text[:40]} overflows a 64-bit float")
    return v


# --- reading: the collection -----------------------------------------------------------


class _Parts:
    """What the features hold, each with its feature index (for later messages)."""

    def __init__(self) -> None:
        self.boundary: tuple[int, Field] | None = None
        self.rows: list[tuple[int, VineRow]] = []
        self.posts: list[tuple[int, Circle]] = []
        self.barrels: list[tuple[int, Circle]] = []
        self.hotspots: list[tuple[int, Hotspot]] = []
        self.extras: list[dict] = []


def _collection(obj: Any, source: str) -> tuple[dict, list]:
    """The top-level properties and the features list, checked."""
    if not isinstance(obj, dict):
        raise GeoJSONError(f"{source}: top level must be a JSON object (a FeatureCollection), got {_jtype(obj)}")
    if obj.get("type") != "FeatureCollection":
        raise GeoJSONError(f"{source}: top-level 'type' must be 'FeatureCollection', got {_short(obj.get('type'))}")
    top = obj.get("properties", {})
    if not isinstance(top, dict):
        raise GeoJSONError(f"{source}: top-level 'properties' must be an object, got {_jtype(top)}")
    if top.get("frame") != FRAME:
        raise GeoJSONError(
            f"{source}: top-level properties.frame must be {FRAME!r} (local metres, x east, y north), "
            f"got {_short(top.get('frame'))}; WGS84 longitude/latitude files must be projected first"
        )
    name = top.get("name", World.__dataclass_fields__["name"].default)
    if not isinstance(name, str):
        raise GeoJSONError(f"{source}: top-level properties.name must be a string, got {_jtype(name)}")
    row_spacing = top.get("row_spacing", World.__dataclass_fields__["row_spacing"].default)
    if not (_is_number(row_spacing) and 0 < row_spacing <= MAX_COORDINATE):
        raise GeoJSONError(f"{source}: top-level properties.row_spacing must be a positive number, "
                           f"got {_short(row_spacing)}")
    meta = top.get("meta", {})
    if not isinstance(meta, dict):
        raise GeoJSONError(f"{source}: top-level properties.meta must be an object, got {_jtype(meta)}")
    if _too_deep(meta, MAX_DEPTH - 1):
        raise GeoJSONError(f"{source}: top-level properties.meta is nested deeper than MAX_DEPTH ({MAX_DEPTH})")
    features = obj.get("features")
    if not isinstance(features, list):
        raise GeoJSONError(f"{source}: 'features' must be a list, got {_jtype(features)}")
    return top, features


def _read_feature(at: _Where, f: Any, parts: _Parts) -> None:
    """Validate one feature and add what it holds to ``parts``."""
    if not isinstance(f, dict) or f.get("type") != "Feature":
        got = f.get("type") if isinstance(f, dict) else _jtype(f)
        raise at.error(f"must be a Feature object, got {_short(got)}")
    props = f.get("properties")
    if not isinstance(props, dict):
        raise at.error(f"'properties' must be an object holding 'kind', got {_jtype(props)}")
    kind = props.get("kind")
    if kind is None:
        raise at.error(f"property 'kind' is missing; expected one of {', '.join(WORLD_KINDS)} (or an extra)")
    if not isinstance(kind, str):
        raise at.error(f"property 'kind' must be a string, got {_jtype(kind)}")
    if kind not in WORLD_KINDS:
        if kind in EXTRA_KINDS or props.get("extra") is True:
            if _too_deep(f, MAX_DEPTH):
                raise at.error(f"the extra feature is nested deeper than MAX_DEPTH ({MAX_DEPTH})")
            parts.extras.append(f)
            return
        raise at.error(
            f"unknown kind {_short(kind)}; expected one of {', '.join(WORLD_KINDS)}, an extra kind "
            f"({', '.join(EXTRA_KINDS)}), or a feature marked \"extra\": true"
        )
    at.kind = kind
    geom = f.get("geometry")
    if not isinstance(geom, dict):
        raise at.error(f"'geometry' must be an object, got {_jtype(geom)}")
    try:
        _READERS[kind](at, geom, props, parts)
    except WorldError as e:  # a value the dataclasses refuse (kept as a second line of defence)
        raise at.error(str(e)) from None


def _read_boundary(at: _Where, geom: dict, props: dict, parts: _Parts) -> None:
    poly = _field(at, geom)
    if parts.boundary is not None:
        raise GeoJSONError(
            f"{at.source}: features[{parts.boundary[0]}] and features[{at.index}] are both of kind 'boundary'; "
            "expected exactly one"
        )
    parts.boundary = (at.index, poly)


def _read_row(at: _Where, geom: dict, props: dict, parts: _Parts) -> None:
    (x1, y1), (x2, y2) = _linestring(at, geom, 2)
    width = _prop(at, props, "canopy_width", positive=True)
    height = _prop(at, props, "height", positive=True, default=_ROW_DEFAULT_HEIGHT)
    parts.rows.append((at.index, VineRow((x1, y1), (x2, y2), width, height)))


def _read_circle(at: _Where, geom: dict, props: dict, parts: _Parts) -> None:
    x, y = _point(at, geom)
    radius = _prop(at, props, "radius", positive=at.kind == "barrel", nonnegative=True)
    height = _prop(at, props, "height", positive=True)
    items = parts.posts if at.kind == "post" else parts.barrels
    if at.kind == "barrel" and len(items) >= MAX_BARRELS:
        raise at.error(f"more than MAX_BARRELS ({MAX_BARRELS:,}) barrels in one file; "
                       "raise vinescout.world.geojson.MAX_BARRELS to read more")
    items.append((at.index, Circle(x, y, radius, height)))


def _read_hotspot(at: _Where, geom: dict, props: dict, parts: _Parts) -> None:
    x, y = _point(at, geom)
    count = props.get("count", _HOTSPOT_DEFAULTS["count"])
    if not (isinstance(count, int) and not isinstance(count, bool) and count >= 1):
        raise at.error(f"property 'count' must be an integer >= 1, got {_short(count)}")
    label = props.get("label", _HOTSPOT_DEFAULTS["label"])
    if not (isinstance(label, str) and label):
        raise at.error(f"property 'label' must be a non-empty string, got {_short(label)}")
    parts.hotspots.append((at.index, Hotspot(x, y, count, label)))


_READERS = {"boundary": _read_boundary, "row": _read_row, "post": _read_circle, "barrel": _read_circle,
            "hotspot": _read_hotspot}


def _build_world(source: str, top: dict, parts: _Parts) -> World:
    """The world of the features, once every position is known to be inside the field."""
    if parts.boundary is None:
        raise GeoJSONError(f"{source}: no feature of kind 'boundary'; expected exactly one (a Polygon or MultiPolygon)")
    b_index, field = parts.boundary
    bounds = tuple(float(v) for v in field.bounds)
    shapely.prepare(field)
    for i, r in parts.rows:
        for end, p in (("start", r.start), ("end", r.end)):
            _inside(source, i, "row", f"{end} point", p, field, bounds)
        if not field.covers(r.centerline):
            raise GeoJSONError(f"{source}: features[{i}] (kind 'row'): the trunk line from "
                               f"({r.start[0]:g}, {r.start[1]:g}) to ({r.end[0]:g}, {r.end[1]:g}) leaves the "
                               "boundary (crosses a hole or a notch of the field); split the row at the gap")
    for kind, items in (("post", parts.posts), ("barrel", parts.barrels), ("hotspot", parts.hotspots)):
        for i, c in items:
            _inside(source, i, kind, "point", (c.x, c.y), field, bounds)
    try:
        return World(
            bounds=bounds,  # type: ignore[arg-type]
            rows=tuple(r for _, r in parts.rows),
            posts=tuple(p for _, p in parts.posts),
            barrels=tuple(b for _, b in parts.barrels),
            hotspots=tuple(h for _, h in parts.hotspots),
            row_spacing=float(top.get("row_spacing", World.__dataclass_fields__["row_spacing"].default)),
            name=top.get("name", World.__dataclass_fields__["name"].default),
            meta=top.get("meta", {}),
            boundary=field,
        )
    except ValueError as e:
        raise GeoJSONError(f"{source}: features[{b_index}] (kind 'boundary'): {e}") from None


# --- helpers ---------------------------------------------------------------------------


class _Where:
    """Where a validation error is: file, feature index and (once known) its kind."""

    def __init__(self, source: str, index: int) -> None:
        self.source, self.index, self.kind = source, index, None

    def error(self, msg: str) -> GeoJSONError:
        kind = f" (kind {self.kind!r})" if self.kind else ""
        return GeoJSONError(f"{self.source}: features[{self.index}]{kind}: {msg}")


def _feature(gtype: str, coords: Any, **props: Any) -> dict:
    return {"type": "Feature", "geometry": {"type": gtype, "coordinates": _plain(coords)}, "properties": _plain(props)}


def _as_extra(f: Mapping[str, Any], i: int) -> dict:
    """A copy of an extra feature, flagged ``extra`` unless its kind is a known extra kind."""
    if not isinstance(f, Mapping) or f.get("type") != "Feature":
        raise GeoJSONError(f"extra_features[{i}] must be a GeoJSON Feature dict")
    props = dict(f.get("properties") or {})
    kind = props.get("kind")
    if kind in WORLD_KINDS:
        raise GeoJSONError(f"extra_features[{i}] has world kind {kind!r}; put such geometry in the World")
    if kind not in EXTRA_KINDS:
        props["extra"] = True
    out = _plain(dict(f))
    out["properties"] = _plain(props)
    return out


def _plain(o: Any) -> Any:
    """Plain JSON types: tuples -> lists, numpy scalars/arrays -> Python numbers/lists."""
    if isinstance(o, Mapping):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_plain(v) for v in o]
    if isinstance(o, np.ndarray):
        return _plain(o.tolist())
    if isinstance(o, np.generic):
        return o.item()
    return o


def _too_deep(o: Any, limit: int) -> bool:
    """Whether arrays/objects nest more than ``limit`` levels below ``o`` (iterative: no recursion)."""
    stack = [(o, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (dict, list)):
            if d > limit:
                return True
            stack.extend((c, d + 1) for c in (v.values() if isinstance(v, dict) else v))
    return False


def _jtype(o: Any) -> str:
    names = {dict: "object", list: "array", str: "string", bool: "boolean", int: "number", float: "number"}
    return "null" if o is None else names.get(type(o), type(o).__name__)


def _short(v: Any) -> str:
    """A value for a message: scalars as ``repr`` cut to a readable length, containers by
    their JSON type (a deeply nested one has no printable ``repr``)."""
    if isinstance(v, (dict, list)):
        return f"an {_jtype(v)}"
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**30:
        return "an integer of more than 30 digits"
    r = repr(v) if not isinstance(v, str) else repr(v[:80])
    return r if len(r) <= 60 else r[:57] + "..."


def _is_number(v: Any) -> bool:
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:  # an integer past the float range
        return False


def _position(at: _Where, p: Any, what: str) -> tuple[float, float]:
    if not isinstance(p, list) or len(p) != 2:
        n = f"{len(p)} values" if isinstance(p, list) else _jtype(p)
        raise at.error(f"{what} must be a position [x, y] of 2 numbers, got {n}")
    for axis, v in zip("xy", p):
        if not _is_number(v):
            raise at.error(f"{what} {axis} must be a finite number, got {_short(v)}")
        if abs(v) > MAX_COORDINATE:
            raise at.error(f"{what} {axis} = {float(v):g} m is beyond MAX_COORDINATE ({MAX_COORDINATE:g} m from the "
                           "local origin; vinescout.world.model.MAX_COORDINATE): move the origin near the field")
    return float(p[0]), float(p[1])


def _coords(at: _Where, geom: dict, gtype: str | tuple[str, ...]) -> Any:
    got = geom.get("type")
    want = (gtype,) if isinstance(gtype, str) else gtype
    if got not in want:
        raise at.error(f"geometry must be a {' or '.join(want)}, got {_short(got)}")
    if "coordinates" not in geom:
        raise at.error("geometry 'coordinates' is missing")
    return geom["coordinates"]


def _point(at: _Where, geom: dict) -> tuple[float, float]:
    return _position(at, _coords(at, geom, "Point"), "coordinates")


def _linestring(at: _Where, geom: dict, n: int) -> list[tuple[float, float]]:
    c = _coords(at, geom, "LineString")
    if not isinstance(c, list) or len(c) != n:
        got = f"{len(c)}" if isinstance(c, list) else _jtype(c)
        raise at.error(f"coordinates must hold exactly {n} positions (a straight row: start, end), got {got}")
    pts = [_position(at, p, f"coordinates[{j}]") for j, p in enumerate(c)]
    if pts[0] == pts[1]:
        raise at.error("coordinates: the row's start and end are the same point")
    return pts


def _field(at: _Where, geom: dict) -> Field:
    """The boundary: a Polygon (shell and holes) or a MultiPolygon, valid and of positive area."""
    c = _coords(at, geom, ("Polygon", "MultiPolygon"))
    if geom.get("type") == "Polygon":
        out: Field = _polygon(at, c, "coordinates")
    else:
        if not isinstance(c, list) or not c:
            raise at.error(f"coordinates must be a non-empty array of polygons, got {_jtype(c)}")
        out = MultiPolygon([_polygon(at, p, f"coordinates[{k}]") for k, p in enumerate(c)])
    if not out.is_valid or not out.area > 0:
        raise at.error(f"coordinates are not a valid field of positive area: {shapely.is_valid_reason(out)}")
    return out


def _polygon(at: _Where, c: Any, what: str) -> Polygon:
    if not isinstance(c, list) or not c:
        raise at.error(f"{what} must be a non-empty array of linear rings (shell first, then holes), got "
                       f"{_jtype(c) if not isinstance(c, list) else 'no rings'}")
    rings = [_ring(at, r, f"{what}[{k}]") for k, r in enumerate(c)]
    poly = Polygon(rings[0], rings[1:])
    if not poly.is_valid or poly.area <= 0:
        raise at.error(f"{what} is not a valid polygon of positive area: {shapely.is_valid_reason(poly)}")
    return poly


def _ring(at: _Where, ring: Any, what: str) -> list[tuple[float, float]]:
    if not isinstance(ring, list) or len(ring) < 4:
        got = f"{len(ring)} positions" if isinstance(ring, list) else _jtype(ring)
        raise at.error(f"{what} must be a closed ring of >= 4 positions, got {got}")
    pts = [_position(at, p, f"{what}[{j}]") for j, p in enumerate(ring)]
    if pts[0] != pts[-1]:
        raise at.error(f"{what} must be closed (last position equal to the first), got {pts[0]} .. {pts[-1]}")
    return pts


def _prop(
    at: _Where,
    props: dict,
    name: str,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    default: float | None = None,
) -> float:
    want = "a positive number" if positive else "a number >= 0" if nonnegative else "a finite number"
    if name not in props:
        if default is not None:
            return float(default)
        raise at.error(f"property {name!r} is missing; expected {want}")
    v = props[name]
    if not (_is_number(v) and (v > 0 if positive else v >= 0 if nonnegative else True)):
        raise at.error(f"property {name!r} must be {want}, got {_short(v)}")
    if abs(v) > MAX_COORDINATE:
        raise at.error(f"property {name!r} = {float(v):g} m is beyond MAX_COORDINATE ({MAX_COORDINATE:g} m; "
                       "vinescout.world.model.MAX_COORDINATE)")
    return float(v)


def _inside(
    source: str, i: int, kind: str, what: str, p: tuple[float, float], poly: Field, bounds: tuple[float, ...]
) -> None:
    if not poly.covers(Point(p)):
        raise GeoJSONError(
            f"{source}: features[{i}] (kind {kind!r}): {what} ({p[0]:g}, {p[1]:g}) lies outside the boundary "
            f"(bounds {tuple(round(b, 6) for b in bounds)}; holes excluded)"
        )
