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

============  ==========  ===================================================
kind          geometry    properties
============  ==========  ===================================================
boundary      Polygon     (exactly one; an axis-aligned box is written, any
                          simple polygon is read and its bounding box used)
row           LineString  canopy_width (m, > 0), height (m, > 0, optional)
post          Point       radius (m, >= 0), height (m, > 0)
barrel        Point       radius (m, > 0), height (m, > 0)
hotspot       Point       count (int >= 1, optional), label (str, optional)
============  ==========  ===================================================

Optional properties default to the ``World`` dataclasses' defaults. Positions are
``[x, y]``: exactly two finite numbers (heights are properties, not z). Feature
centres (row ends, post/barrel/hotspot points) must lie inside the boundary.

Other features, such as coverage paths (``path_feature``), travel in the same file as
*extras*: a feature is an extra when its kind is one of ``EXTRA_KINDS`` or its
properties hold ``"extra": true`` (``world_to_geojson`` adds that flag to extras of any
other kind). ``parse_geojson``/``load_geojson`` return extras next to the world;
``world_from_geojson``/``read_geojson`` ignore them. Any other kind is an error, so a
typo such as ``"barel"`` is caught rather than silently dropped.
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
from shapely.geometry import Point, Polygon

from vinescout.io import atomic_write_json
from vinescout.world.model import Circle, Hotspot, VineRow, World

FRAME = "local-xy-m"
"""Value of ``properties.frame``: local metric frame, x east, y north, metres."""
FORMAT = "vinescout-world"
VERSION = 1
WORLD_KINDS = ("boundary", "row", "post", "barrel", "hotspot")
EXTRA_KINDS = ("path", "route", "waypoints", "area", "annotation")
"""Kinds that are never world geometry: read back as extras without an ``extra`` flag."""

_ROW_DEFAULT_HEIGHT = VineRow.__dataclass_fields__["height"].default
_HOTSPOT_DEFAULTS = {k: Hotspot.__dataclass_fields__[k].default for k in ("count", "label")}


class GeoJSONError(ValueError):
    """A GeoJSON world file that cannot be read; the message names file, feature and field."""


# --- writing ---------------------------------------------------------------------------


def world_to_geojson(world: World, extra_features: Iterable[Mapping[str, Any]] = ()) -> dict:
    """The world as a FeatureCollection dict (plain JSON types), extras appended."""
    xmin, ymin, xmax, ymax = world.bounds
    features: list[dict] = [
        _feature(
            "Polygon",
            [[[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax], [xmin, ymin]]],
            kind="boundary",
        )
    ]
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
        raise ValueError(f"path_feature needs an (N >= 2, 2) array of points, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("path_feature: points must be finite")
    props: dict[str, Any] = {"kind": kind}
    for name, values in (("z", z), ("yaw", yaw)):
        if values is not None:
            v = np.asarray(values, dtype=float).reshape(-1)
            if len(v) != len(pts):
                raise ValueError(f"path_feature: {name} has {len(v)} values for {len(pts)} points")
            props[name] = v.tolist()
    props.update(_plain(properties))
    if kind in WORLD_KINDS:
        raise ValueError(f"path_feature: kind {kind!r} is reserved for world geometry")
    if kind not in EXTRA_KINDS:
        props["extra"] = True
    return {"type": "Feature", "geometry": {"type": "LineString", "coordinates": pts.tolist()}, "properties": props}


def path_from_feature(feature: Mapping[str, Any]) -> tuple[np.ndarray, dict]:
    """(N, 2) points and the properties of a LineString feature (e.g. from ``path_feature``)."""
    geom = feature.get("geometry") or {}
    if geom.get("type") != "LineString":
        raise ValueError(f"not a LineString feature: geometry type {geom.get('type')!r}")
    return np.asarray(geom["coordinates"], dtype=float)[:, :2], dict(feature.get("properties") or {})


# --- reading ---------------------------------------------------------------------------


def read_geojson(path: str | os.PathLike) -> World:
    """The ``World`` stored at ``path`` (extras ignored)."""
    return load_geojson(path)[0]


def load_geojson(path: str | os.PathLike) -> tuple[World, list[dict]]:
    """The ``World`` stored at ``path`` and its extra features, in file order."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        reason = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        raise GeoJSONError(f"{path}: cannot read the file: {reason}") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise GeoJSONError(f"{path}: not valid JSON: {e}") from None
    return parse_geojson(obj, source=str(path))


def world_from_geojson(obj: Any, source: str = "<memory>") -> World:
    """The ``World`` of a parsed GeoJSON object (extras ignored)."""
    return parse_geojson(obj, source)[0]


def parse_geojson(obj: Any, source: str = "<memory>") -> tuple[World, list[dict]]:
    """Validate a parsed GeoJSON object; return its ``World`` and its extra features."""
    if not isinstance(obj, dict):
        raise GeoJSONError(f"{source}: top level must be a JSON object (a FeatureCollection), got {_jtype(obj)}")
    if obj.get("type") != "FeatureCollection":
        raise GeoJSONError(f"{source}: top-level 'type' must be 'FeatureCollection', got {obj.get('type')!r}")
    top = obj.get("properties", {})
    if not isinstance(top, dict):
        raise GeoJSONError(f"{source}: top-level 'properties' must be an object, got {_jtype(top)}")
    if top.get("frame") != FRAME:
        raise GeoJSONError(
            f"{source}: top-level properties.frame must be {FRAME!r} (local metres, x east, y north), "
            f"got {top.get('frame')!r}; WGS84 longitude/latitude files must be projected first"
        )
    name = top.get("name", World.__dataclass_fields__["name"].default)
    if not isinstance(name, str):
        raise GeoJSONError(f"{source}: top-level properties.name must be a string, got {_jtype(name)}")
    row_spacing = top.get("row_spacing", World.__dataclass_fields__["row_spacing"].default)
    if not (_is_number(row_spacing) and row_spacing > 0):
        raise GeoJSONError(f"{source}: top-level properties.row_spacing must be a positive number, got {row_spacing!r}")
    meta = top.get("meta", {})
    if not isinstance(meta, dict):
        raise GeoJSONError(f"{source}: top-level properties.meta must be an object, got {_jtype(meta)}")
    features = obj.get("features")
    if not isinstance(features, list):
        raise GeoJSONError(f"{source}: 'features' must be a list, got {_jtype(features)}")

    boundary: tuple[int, Polygon] | None = None
    rows: list[tuple[int, VineRow]] = []
    posts: list[tuple[int, Circle]] = []
    barrels: list[tuple[int, Circle]] = []
    hotspots: list[tuple[int, Hotspot]] = []
    extras: list[dict] = []
    for i, f in enumerate(features):
        at = _Where(source, i)
        if not isinstance(f, dict) or f.get("type") != "Feature":
            got = f.get("type") if isinstance(f, dict) else _jtype(f)
            raise at.error(f"must be a Feature object, got {got!r}")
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
                extras.append(f)
                continue
            raise at.error(
                f"unknown kind {kind!r}; expected one of {', '.join(WORLD_KINDS)}, an extra kind "
                f"({', '.join(EXTRA_KINDS)}), or a feature marked \"extra\": true"
            )
        at.kind = kind
        geom = f.get("geometry")
        if not isinstance(geom, dict):
            raise at.error(f"'geometry' must be an object, got {_jtype(geom)}")
        if kind == "boundary":
            poly = _polygon(at, geom)
            if boundary is not None:
                raise GeoJSONError(
                    f"{source}: features[{boundary[0]}] and features[{i}] are both of kind 'boundary'; "
                    "expected exactly one"
                )
            boundary = (i, poly)
        elif kind == "row":
            (x1, y1), (x2, y2) = _linestring(at, geom, 2)
            width = _prop(at, props, "canopy_width", positive=True)
            height = _prop(at, props, "height", positive=True, default=_ROW_DEFAULT_HEIGHT)
            rows.append((i, VineRow((x1, y1), (x2, y2), width, height)))
        elif kind in ("post", "barrel"):
            x, y = _point(at, geom)
            radius = _prop(at, props, "radius", positive=kind == "barrel", nonnegative=True)
            height = _prop(at, props, "height", positive=True)
            (posts if kind == "post" else barrels).append((i, Circle(x, y, radius, height)))
        else:  # hotspot
            x, y = _point(at, geom)
            count = props.get("count", _HOTSPOT_DEFAULTS["count"])
            if not (isinstance(count, int) and not isinstance(count, bool) and count >= 1):
                raise at.error(f"property 'count' must be an integer >= 1, got {count!r}")
            label = props.get("label", _HOTSPOT_DEFAULTS["label"])
            if not (isinstance(label, str) and label):
                raise at.error(f"property 'label' must be a non-empty string, got {label!r}")
            hotspots.append((i, Hotspot(x, y, count, label)))

    if boundary is None:
        raise GeoJSONError(f"{source}: no feature of kind 'boundary'; expected exactly one (a Polygon)")
    bpoly = boundary[1]
    bounds = tuple(float(v) for v in bpoly.bounds)
    for i, r in rows:
        for end, p in (("start", r.start), ("end", r.end)):
            _inside(source, i, "row", f"{end} point", p, bpoly, bounds)
    for kind, items in (("post", posts), ("barrel", barrels), ("hotspot", hotspots)):
        for i, c in items:
            _inside(source, i, kind, "point", (c.x, c.y), bpoly, bounds)
    try:
        world = World(
            bounds=bounds,  # type: ignore[arg-type]
            rows=tuple(r for _, r in rows),
            posts=tuple(p for _, p in posts),
            barrels=tuple(b for _, b in barrels),
            hotspots=tuple(h for _, h in hotspots),
            row_spacing=float(row_spacing),
            name=name,
            meta=meta,
        )
    except ValueError as e:
        raise GeoJSONError(f"{source}: features[{boundary[0]}] (kind 'boundary'): {e}") from None
    return world, extras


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
        raise ValueError(f"extra_features[{i}] must be a GeoJSON Feature dict")
    props = dict(f.get("properties") or {})
    kind = props.get("kind")
    if kind in WORLD_KINDS:
        raise ValueError(f"extra_features[{i}] has world kind {kind!r}; put such geometry in the World")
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


def _jtype(o: Any) -> str:
    names = {dict: "object", list: "array", str: "string", bool: "boolean", int: "number", float: "number"}
    return "null" if o is None else names.get(type(o), type(o).__name__)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _position(at: _Where, p: Any, what: str) -> tuple[float, float]:
    if not isinstance(p, list) or len(p) != 2:
        n = f"{len(p)} values" if isinstance(p, list) else _jtype(p)
        raise at.error(f"{what} must be a position [x, y] of 2 numbers, got {n}")
    for axis, v in zip("xy", p):
        if not _is_number(v):
            raise at.error(f"{what} {axis} must be a finite number, got {v!r}")
    return float(p[0]), float(p[1])


def _coords(at: _Where, geom: dict, gtype: str) -> Any:
    got = geom.get("type")
    if got != gtype:
        raise at.error(f"geometry must be a {gtype}, got {got!r}")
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


def _polygon(at: _Where, geom: dict) -> Polygon:
    c = _coords(at, geom, "Polygon")
    if not isinstance(c, list) or len(c) != 1:
        got = f"{len(c)} rings" if isinstance(c, list) else _jtype(c)
        raise at.error(f"coordinates must hold exactly 1 linear ring (no holes), got {got}")
    ring = c[0]
    if not isinstance(ring, list) or len(ring) < 4:
        got = f"{len(ring)} positions" if isinstance(ring, list) else _jtype(ring)
        raise at.error(f"coordinates[0] must be a closed ring of >= 4 positions, got {got}")
    pts = [_position(at, p, f"coordinates[0][{j}]") for j, p in enumerate(ring)]
    if pts[0] != pts[-1]:
        raise at.error(f"coordinates[0] must be closed (last position equal to the first), got {pts[0]} .. {pts[-1]}")
    poly = Polygon(pts)
    if not poly.is_valid or poly.area <= 0:
        raise at.error(f"coordinates[0] is not a valid simple polygon of positive area: {shapely.is_valid_reason(poly)}")
    return poly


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
    ok = _is_number(v) and (v > 0 if positive else v >= 0 if nonnegative else True)
    if not ok:
        raise at.error(f"property {name!r} must be {want}, got {v!r}")
    return float(v)


def _inside(
    source: str, i: int, kind: str, what: str, p: tuple[float, float], poly: Polygon, bounds: tuple[float, ...]
) -> None:
    if not poly.covers(Point(p)):
        raise GeoJSONError(
            f"{source}: features[{i}] (kind {kind!r}): {what} ({p[0]:g}, {p[1]:g}) lies outside the boundary "
            f"(bounds {tuple(round(b, 6) for b in bounds)})"
        )
