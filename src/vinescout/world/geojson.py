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

Geographic files (a field drawn in QGIS)
----------------------------------------
A file whose ``properties.frame`` is absent or ``"wgs84"`` is RFC 7946 GeoJSON: WGS84
longitude/latitude in degrees, longitude first. A legacy top-level ``crs`` member is
accepted when it names WGS84 (``urn:ogc:def:crs:OGC:1.3:CRS84``, ``EPSG:4326`` and
their spellings) and refused, naming it, for any other CRS. Such a file is read as:

* features with a ``kind`` as above; features without one (or with ``"kind": null``,
  as QGIS writes an empty attribute) by their geometry: the one Polygon/MultiPolygon
  is the boundary (several: an error, unless one has kind ``boundary``; the others are
  then extras), each LineString is a row; a Point needs a kind (post, barrel, hotspot);
* rows without ``canopy_width`` get ``DEFAULT_CANOPY_WIDTH``, counted in
  ``World.meta["notes"]``; null properties count as absent; a position's altitude is
  dropped (counted too);
* every position must be a longitude/latitude (|lon| <= 180, |lat| <= 90) within
  ``MAX_GEO_RADIUS`` (25 km, so fields up to 50 km across) of the frame's origin:
  numbers that look like metres are refused, saying so;
* the origin is, first found: the ``origin=`` argument, the file's
  ``properties.origin`` or ``properties.meta.geo`` (as vinescout writes them), the
  field's centroid. Every position (extras' too) is projected into that
  ``vinescout.world.geo.GeoFrame`` and ``World.meta["geo"]`` is its ``to_dict()``.

A world with ``meta["geo"]`` is still written in local metres (its frame kept in
``meta``); ``world_to_geojson(world, lonlat=True)`` writes it back in WGS84 so it lies on
the field in QGIS, and reading that file back gives the world again (to nanometres).
``world_frame(world)`` is the frame, or ``None``. ``origin=`` given for a local-metres
file attaches that frame to the world.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import shapely.errors
import shapely.geometry
from shapely.geometry import MultiPolygon, Point, Polygon

from vinescout.errors import VinescoutError
from vinescout.io import atomic_write_json, read_json
from vinescout.world import geo
from vinescout.world.geo import GEO_FRAME, GeoError, GeoFrame, geojson_to_lonlat, world_frame
from vinescout.world.model import MAX_COORDINATE, Circle, Field, Hotspot, VineRow, World, WorldError
from vinescout.world.vineyard import VineyardSpec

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

DEFAULT_CANOPY_WIDTH: float = VineyardSpec.__dataclass_fields__["canopy_width"].default
"""Metres: the canopy width of a row read from a lon/lat file without one (the generator's
default, a common trained canopy)."""
MAX_GEO_RADIUS = 25_000.0
"""Metres: the farthest a lon/lat position may lie from the frame's origin (geodesic
distance), so a field centred on its origin may be up to 50 km across. There the
transverse Mercator scale error is under 1 cm per km (see ``vinescout.world.geo``);
beyond, one tangent frame is the wrong tool: split the field, or raise
``vinescout.world.geojson.MAX_GEO_RADIUS`` knowingly."""

__all__ = [
    "DEFAULT_CANOPY_WIDTH", "EXTRA_KINDS", "FORMAT", "FRAME", "GEO_FRAME", "MAX_BARRELS", "MAX_DEPTH", "MAX_FILE_BYTES",
    "MAX_GEO_RADIUS", "VERSION", "WORLD_KINDS", "GeoJSONError", "GeoFrame", "load_geojson", "parse_geojson",
    "path_feature", "path_from_feature", "read_geojson", "world_frame", "world_from_geojson", "world_to_geojson",
    "write_geojson",
]

_ROW_DEFAULT_HEIGHT = VineRow.__dataclass_fields__["height"].default
_HOTSPOT_DEFAULTS = {k: Hotspot.__dataclass_fields__[k].default for k in ("count", "label")}


class GeoJSONError(VinescoutError):
    """A GeoJSON world file that cannot be read; the message names file, feature and field."""


# --- writing ---------------------------------------------------------------------------


def world_to_geojson(
    world: World,
    extra_features: Iterable[Mapping[str, Any]] = (),
    *,
    lonlat: bool = False,
    frame: GeoFrame | None = None,
) -> dict:
    """The world as a FeatureCollection dict (plain JSON types), extras appended.

    Local metres by default. With ``lonlat``, every position (extras' too, which must be
    in the world's local metres) goes to WGS84 lon/lat through the world's frame
    (``world_frame``) or ``frame`` for a world without one, so the file lies on the
    field in a GIS. ``frame`` without ``lonlat`` records the origin in a local file.
    """
    doc = _local_document(world, extra_features)
    if not lonlat and frame is None:
        return doc
    own = _own_frame(world)
    if frame is not None:
        if not isinstance(frame, GeoFrame):
            raise GeoJSONError(f"world_to_geojson: frame must be a vinescout.world.geo.GeoFrame, "
                               f"got {type(frame).__name__}")
        if own is not None and not own.same_as(frame):
            raise GeoJSONError(f"world_to_geojson: world {world.name!r} lies in its own frame about "
                               f"({own.lat0:.9g}, {own.lon0:.9g}) (meta['geo']); frame ({frame.lat0:.9g}, "
                               f"{frame.lon0:.9g}) would misplace it: leave frame out")
    use = frame or own
    if not lonlat:
        if frame is not None:
            doc["properties"]["origin"] = frame.to_dict()
        return doc
    if use is None:
        raise GeoJSONError(f"world_to_geojson: world {world.name!r} has no geographic frame (meta['geo']) to write "
                           "lon/lat through: read it from a lon/lat file, or pass frame=GeoFrame(lat0, lon0) "
                           "(vinescout.world.geo.parse_origin('LAT,LON'))")
    try:
        return geojson_to_lonlat(doc, use)
    except GeoError as e:
        raise GeoJSONError(f"world_to_geojson: world {world.name!r}: {e}") from None


def _own_frame(world: World) -> GeoFrame | None:
    try:
        return world_frame(world)
    except GeoError as e:
        raise GeoJSONError(f"world_to_geojson: {e}") from None


def _local_document(world: World, extra_features: Iterable[Mapping[str, Any]]) -> dict:
    """The world in local metres, as ``world_to_geojson`` writes it by default."""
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


def write_geojson(
    world: World,
    path: str | os.PathLike,
    extra_features: Iterable[Mapping[str, Any]] = (),
    *,
    lonlat: bool = False,
    frame: GeoFrame | None = None,
) -> Path:
    """Write ``world_to_geojson(world, extra_features, lonlat=..., frame=...)`` to ``path`` atomically."""
    return atomic_write_json(path, world_to_geojson(world, extra_features, lonlat=lonlat, frame=frame))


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


def read_geojson(path: str | os.PathLike, *, origin: GeoFrame | None = None) -> World:
    """The ``World`` stored at ``path`` (extras ignored)."""
    return load_geojson(path, origin=origin)[0]


def load_geojson(path: str | os.PathLike, *, origin: GeoFrame | None = None) -> tuple[World, list[dict]]:
    """The ``World`` stored at ``path`` and its extra features, in file order."""
    return parse_geojson(_load_json(path), source=str(path), origin=origin)


def world_from_geojson(obj: Any, source: str = "<memory>", *, origin: GeoFrame | None = None) -> World:
    """The ``World`` of a parsed GeoJSON object (extras ignored)."""
    return parse_geojson(obj, source, origin=origin)[0]


def parse_geojson(obj: Any, source: str = "<memory>", *, origin: GeoFrame | None = None) -> tuple[World, list[dict]]:
    """Validate a parsed GeoJSON object; return its ``World`` and its extra features.

    A lon/lat file is projected to local metres about ``origin`` (default: the file's
    own origin, else the field's centroid); a local-metres file gets ``origin`` as its
    geographic frame. Extras come back in the world's local metres either way.
    """
    if origin is not None and not isinstance(origin, GeoFrame):
        raise GeoJSONError(f"{source}: origin must be a vinescout.world.geo.GeoFrame "
                           f"(e.g. parse_origin('45.07,7.68')), got {type(origin).__name__}")
    top, features, geographic = _collection(obj, source)
    file_frame = _file_frame(source, top)
    notes: list[str] = []
    if geographic:
        features, frame, notes = _project(source, obj, top, features, origin or file_frame)
    else:
        frame = file_frame
        if origin is not None and frame is not None and not frame.same_as(origin):
            raise GeoJSONError(
                f"{source}: the file's local metres are about ({frame.lat0:.9g}, {frame.lon0:.9g}) (its "
                f"properties.meta.geo); origin ({origin.lat0:.9g}, {origin.lon0:.9g}) would misplace the field: "
                "leave origin out")
        frame = frame or origin
    parts = _Parts(geographic)
    for i, f in enumerate(features):
        _read_feature(_Where(source, i), f, parts)
    meta = dict(top.get("meta", {}))
    if frame is not None:
        meta["geo"] = frame.to_dict()
    if notes:
        old = meta.get("notes")
        meta["notes"] = [*(old if isinstance(old, list) else [] if old is None else [old]), *notes]
    return _build_world(source, top, parts, meta, frame if geographic else None), parts.extras


# --- reading: the file -----------------------------------------------------------------


def _load_json(path: str | os.PathLike) -> Any:
    """The parsed file, read with a size limit (``MAX_FILE_BYTES``) and strict numbers."""
    return read_json(path, error=GeoJSONError, max_bytes=MAX_FILE_BYTES,
                     limit_name="vinescout.world.geojson.MAX_FILE_BYTES")


# --- reading: the collection -----------------------------------------------------------


class _Parts:
    """What the features hold, each with its feature index (for later messages)."""

    def __init__(self, geographic: bool = False) -> None:
        self.geographic = geographic
        self.boundary: tuple[int, Field] | None = None
        self.rows: list[tuple[int, VineRow]] = []
        self.posts: list[tuple[int, Circle]] = []
        self.barrels: list[tuple[int, Circle]] = []
        self.hotspots: list[tuple[int, Hotspot]] = []
        self.extras: list[dict] = []


def _collection(obj: Any, source: str) -> tuple[dict, list, bool]:
    """The top-level properties, the features list, and whether positions are lon/lat, checked."""
    if not isinstance(obj, dict):
        raise GeoJSONError(f"{source}: top level must be a JSON object (a FeatureCollection), got {_jtype(obj)}")
    if obj.get("type") != "FeatureCollection":
        raise GeoJSONError(f"{source}: top-level 'type' must be 'FeatureCollection', got {_short(obj.get('type'))}")
    top = obj.get("properties", {})
    if not isinstance(top, dict):
        raise GeoJSONError(f"{source}: top-level 'properties' must be an object, got {_jtype(top)}")
    frame = top.get("frame")
    if frame is not None and frame not in (FRAME, GEO_FRAME):
        raise GeoJSONError(
            f"{source}: top-level properties.frame must be {FRAME!r} (local metres, x east, y north), or "
            f"{GEO_FRAME!r} or absent (WGS84 longitude/latitude, RFC 7946), got {_short(frame)}"
        )
    geographic = frame != FRAME
    if frame is None and top.get("units") == "m":
        raise GeoJSONError(
            f"{source}: top-level properties say units 'm' but give no frame: for local metres, top-level "
            f"properties.frame must be {FRAME!r}; for WGS84 longitude/latitude, drop 'units'"
        )
    if geographic and "name" not in top and isinstance(obj.get("name"), str):
        top = {**top, "name": obj["name"]}  # a GIS layer's name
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
    return top, features, geographic


# --- reading: lon/lat files ------------------------------------------------------------

_GEO_TYPES = ("Point", "MultiPoint", "LineString", "MultiLineString", "Polygon", "MultiPolygon")


def _file_frame(source: str, top: dict) -> GeoFrame | None:
    """The frame the file says it was written in (``properties.origin``, ``properties.meta.geo``)."""
    found: list[tuple[str, GeoFrame]] = []
    meta = top.get("meta", {})
    for what, holder, key in (("properties.origin", top, "origin"), ("properties.meta.geo", meta, "geo")):
        if key in holder:
            try:
                found.append((what, GeoFrame.from_dict(holder[key], f"top-level {what}")))
            except GeoError as e:
                raise GeoJSONError(f"{source}: {e}") from None
    if len(found) == 2 and not found[0][1].same_as(found[1][1]):
        (wa, a), (wb, b) = found
        raise GeoJSONError(f"{source}: top-level {wa} ({a.lat0:.9g}, {a.lon0:.9g}) and {wb} ({b.lat0:.9g}, "
                           f"{b.lon0:.9g}) disagree; keep one")
    return found[0][1] if found else None


def _check_crs(source: str, obj: dict, top: dict) -> None:
    """Refuse a file that names a CRS other than WGS84 lon/lat (positions would be misread)."""
    export = ("export the layer as EPSG:4326 (WGS 84) GeoJSON (QGIS: Export > Save Features As..., CRS "
              f"EPSG:4326), or write local metres with top-level properties.frame {FRAME!r}")
    for what, crs in (("top-level 'crs'", obj.get("crs")), ("top-level properties.crs", top.get("crs"))):
        if crs is None:
            continue
        name: str | None = None
        if isinstance(crs, str):
            name = crs
        elif isinstance(crs, dict) and isinstance(crs.get("properties"), dict):
            p = crs["properties"]
            code = p.get("code")
            if crs.get("type") == "EPSG" and not isinstance(code, bool) and code in (4326, "4326"):
                name = "EPSG:4326"
            elif isinstance(p.get("name"), str):
                name = p["name"]
        if name is None:
            raise GeoJSONError(f"{source}: {what} is not a named CRS (got {_short(crs)}); {export}")
        if not geo.is_wgs84_name(name):
            raise GeoJSONError(f"{source}: {what} names {_short(name)}, which is not WGS84 longitude/latitude "
                               f"(vinescout reads lon/lat GeoJSON, RFC 7946); {export}")


def _project(
    source: str, obj: dict, top: dict, features: list, origin: GeoFrame | None
) -> tuple[list, GeoFrame, list[str]]:
    """The features of a lon/lat file in local metres about ``origin`` (default: the
    field's centroid), kinds given to GIS features that have none, and counted notes."""
    _check_crs(source, obj, top)
    said = f"properties.frame {GEO_FRAME!r}" if top.get("frame") else "no top-level properties.frame"
    hint = (f"the file has {said}, so it is read as WGS84 lon/lat (RFC 7946); if the positions are local metres, "
            f"the top-level properties.frame must be {FRAME!r}")
    out = list(features)
    leaves: list[tuple[int, str | None, str, list]] = []
    polygons: list[int] = []
    boundary: int | None = None
    defaulted = dropped = 0
    for i, f in enumerate(features):
        if not isinstance(f, dict) or f.get("type") != "Feature":
            continue  # _read_feature names the problem
        props = {} if f.get("properties") is None else f.get("properties")
        if not isinstance(props, dict):
            continue
        props = {k: v for k, v in props.items() if v is not None}  # a GIS's empty attributes
        at = _Where(source, i)
        kind = props.get("kind")
        geom = f.get("geometry")
        gtype = geom.get("type") if isinstance(geom, dict) else None
        extra = props.get("extra") is True and kind not in WORLD_KINDS or kind in EXTRA_KINDS
        if kind is None and not extra:
            if gtype in ("Polygon", "MultiPolygon"):
                polygons.append(i)
            elif gtype == "LineString":
                kind = props["kind"] = "row"
            elif gtype in ("Point", "MultiPoint"):
                raise at.error("a Point without property 'kind': set kind to 'post' (radius, height), 'barrel' "
                               "(radius, height) or 'hotspot', or mark it \"extra\": true")
            else:
                raise at.error(f"a feature without property 'kind' must be a Polygon or MultiPolygon (the field "
                               f"boundary) or a LineString (a vine row), got geometry {_short(gtype or _jtype(geom))}"
                               "; give it a kind or mark it \"extra\": true")
        elif kind is not None and (not isinstance(kind, str) or (kind not in WORLD_KINDS and not extra)):
            continue  # a bad or unknown kind: _read_feature names it
        if kind in WORLD_KINDS:
            at.kind = kind
        if kind == "boundary" and boundary is None:
            boundary = i
        if kind == "row" and "canopy_width" not in props:
            props["canopy_width"] = DEFAULT_CANOPY_WIDTH
            defaulted += 1
        new = dict(f)
        new["properties"] = props
        try:
            if extra:
                if _too_deep(f, MAX_DEPTH):
                    raise at.error(f"the extra feature is nested deeper than MAX_DEPTH ({MAX_DEPTH})")
                new["geometry"] = copy.deepcopy(geom)
                found = geo.geometry_positions(new["geometry"])
            elif gtype in _GEO_TYPES:
                geo.geometry_positions(geom)  # shape checked, so the copy below is shallow in depth
                new["geometry"] = {"type": gtype, "coordinates": copy.deepcopy(geom["coordinates"])}
                found = geo.geometry_positions(new["geometry"])
                for _, p in found:
                    if len(p) > 2:
                        del p[2:]
                        dropped += 1
            else:
                found = []  # _read_feature names the geometry problem
        except GeoError as e:
            raise at.error(str(e)) from None
        for path, p in found:
            _lonlat(at, path, p, hint)
            leaves.append((i, at.kind, path, p))
        out[i] = new
    if polygons:
        if boundary is not None:
            for i in polygons:
                out[i]["properties"]["extra"] = True
        elif len(polygons) > 1:
            more = f" (and {len(polygons) - 2} more)" if len(polygons) > 2 else ""
            raise GeoJSONError(
                f"{source}: features[{polygons[0]}] and features[{polygons[1]}]{more} are polygons without a "
                "'kind': which is the field? Set property kind to 'boundary' on the field's polygon (the others are "
                "then kept as extras), or merge the parts into one MultiPolygon")
        else:
            boundary = polygons[0]
            out[boundary]["properties"]["kind"] = "boundary"
    frame = origin or _centroid_frame([p for i, _, _, p in leaves if i == boundary] or [p for *_, p in leaves],
                                      out[boundary]["geometry"] if boundary is not None else None)
    if leaves:
        lon = np.array([p[0] for *_, p in leaves], dtype=float)
        lat = np.array([p[1] for *_, p in leaves], dtype=float)
        dist = geo.geodesic_distances(frame, lon, lat)
        k = int(np.argmax(dist))
        if dist[k] > MAX_GEO_RADIUS:
            i, kind, path, _ = leaves[k]
            what = f" (kind {kind!r})" if kind else ""
            raise GeoJSONError(
                f"{source}: features[{i}]{what}: {path} (lon {lon[k]:.7f}, lat {lat[k]:.7f}) lies "
                f"{dist[k] / 1000:,.1f} km from the frame's origin ({frame.lat0:.7f}, {frame.lon0:.7f}), beyond "
                f"MAX_GEO_RADIUS ({MAX_GEO_RADIUS / 1000:g} km; one tangent frame serves fields up to "
                f"{2 * MAX_GEO_RADIUS / 1000:g} km across): split the field, or raise "
                f"vinescout.world.geojson.MAX_GEO_RADIUS; {hint}")
        x, y = frame.to_local(lon, lat)
        for (*_, p), a, b in zip(leaves, x.tolist(), y.tolist()):
            p[0], p[1] = a, b
    notes = []
    if defaulted:
        notes.append(f"{defaulted} row{'s' if defaulted > 1 else ''} without canopy_width: {DEFAULT_CANOPY_WIDTH:g} m "
                     "assumed (vinescout.world.geojson.DEFAULT_CANOPY_WIDTH)")
    if dropped:
        notes.append(f"altitude dropped from {dropped} position{'s' if dropped > 1 else ''} (heights are properties)")
    return out, frame, notes


def _lonlat(at: _Where, path: str, p: list, hint: str) -> None:
    """Refuse a position that is no longitude/latitude (say metres, or lat first)."""
    lon, lat = p[0], p[1]
    if abs(lon) <= 180 and abs(lat) <= 90:
        return
    looks = ("these look like metres or a projected CRS (UTM, Web Mercator): export the layer as EPSG:4326, or"
             if abs(lon) > 180 or abs(lat) > 180 else "longitude comes first in GeoJSON;")
    raise at.error(f"{path} [{_short(lon)}, {_short(lat)}] is not a WGS84 longitude/latitude (|lon| <= 180, "
                   f"|lat| <= 90): {looks} {hint}")


def _centroid_frame(positions: list[list], geometry: Any) -> GeoFrame:
    """The frame at the field's centroid: the centroid taken in a first frame at the mean
    position (so it is the planar centroid of the field as it will be in metres)."""
    if not positions:
        return GeoFrame(0.0, 0.0)  # nothing to place: the reader reports what is missing
    lon, lat = geo.mean_lonlat(np.array([p[0] for p in positions]), np.array([p[1] for p in positions]))
    first = GeoFrame(lat, lon)
    if not isinstance(geometry, dict):
        return first
    try:
        local = copy.deepcopy(geometry)
        pts = geo.geometry_positions(local)
        x, y = first.to_local(np.array([p[0] for _, p in pts]), np.array([p[1] for _, p in pts]))
        for (_, p), a, b in zip(pts, x.tolist(), y.tolist()):
            p[0], p[1] = a, b
        c = shapely.geometry.shape(local).centroid
        if c.is_empty or not (math.isfinite(c.x) and math.isfinite(c.y)):
            return first
        clon, clat = first.to_lonlat(c.x, c.y)
        return GeoFrame(float(clat), float(clon))
    except (GeoError, ValueError, TypeError, IndexError, shapely.errors.GEOSException):
        return first  # not a valid polygon: the reader reports why


def _read_feature(at: _Where, f: Any, parts: _Parts) -> None:
    """Validate one feature and add what it holds to ``parts``."""
    if not isinstance(f, dict) or f.get("type") != "Feature":
        got = f.get("type") if isinstance(f, dict) else _jtype(f)
        raise at.error(f"must be a Feature object, got {_short(got)}")
    props = f.get("properties")
    if not isinstance(props, dict):
        raise at.error(f"'properties' must be an object holding 'kind', got {_jtype(props)}")
    kind = props.get("kind")
    if kind is None and parts.geographic and props.get("extra") is True:  # a GIS feature kept aside
        parts.extras.append(f)
        return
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


def _build_world(source: str, top: dict, parts: _Parts, meta: dict, frame: GeoFrame | None = None) -> World:
    """The world of the features, once every position is known to be inside the field.

    ``frame`` (for a lon/lat file) makes messages quote positions in lon/lat."""
    if parts.boundary is None:
        raise GeoJSONError(f"{source}: no feature of kind 'boundary'; expected exactly one (a Polygon or MultiPolygon)")
    b_index, field = parts.boundary
    bounds = tuple(float(v) for v in field.bounds)
    shapely.prepare(field)
    for i, r in parts.rows:
        for end, p in (("start", r.start), ("end", r.end)):
            _inside(source, i, "row", f"{end} point", p, field, bounds, frame)
        if not field.covers(r.centerline):
            raise GeoJSONError(f"{source}: features[{i}] (kind 'row'): the trunk line from "
                               f"{_at(r.start, frame)} to {_at(r.end, frame)} leaves the "
                               "boundary (crosses a hole or a notch of the field); split the row at the gap")
    for kind, items in (("post", parts.posts), ("barrel", parts.barrels), ("hotspot", parts.hotspots)):
        for i, c in items:
            _inside(source, i, kind, "point", (c.x, c.y), field, bounds, frame)
    try:
        return World(
            bounds=bounds,  # type: ignore[arg-type]
            rows=tuple(r for _, r in parts.rows),
            posts=tuple(p for _, p in parts.posts),
            barrels=tuple(b for _, b in parts.barrels),
            hotspots=tuple(h for _, h in parts.hotspots),
            row_spacing=float(top.get("row_spacing", World.__dataclass_fields__["row_spacing"].default)),
            name=top.get("name", World.__dataclass_fields__["name"].default),
            meta=meta,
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
    source: str,
    i: int,
    kind: str,
    what: str,
    p: tuple[float, float],
    poly: Field,
    bounds: tuple[float, ...],
    frame: GeoFrame | None = None,
) -> None:
    if not poly.covers(Point(p)):
        box_in = "local-metre bounds" if frame is not None else "bounds"
        raise GeoJSONError(
            f"{source}: features[{i}] (kind {kind!r}): {what} {_at(p, frame)} lies outside the boundary "
            f"({box_in} {tuple(round(b, 6) for b in bounds)}; holes excluded)"
        )


def _at(p: tuple[float, float], frame: GeoFrame | None) -> str:
    """A position for a message: local metres, or lon/lat when the file was lon/lat."""
    if frame is None:
        return f"({p[0]:g}, {p[1]:g})"
    lon, lat = frame.to_lonlat(p[0], p[1])
    return f"(lon {float(lon):.7f}, lat {float(lat):.7f})"
