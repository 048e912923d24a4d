"""Geographic frames: WGS84 longitude/latitude to and from the local metric frame.

A field drawn in QGIS (or any GIS) comes as RFC 7946 GeoJSON: WGS84 longitude and
latitude in degrees. Every planner works in metres with x east and y north, so the field
is projected once, on reading, into a ``GeoFrame``: a local frame tangent to the
ellipsoid at an origin (by default the field's centroid). Outputs go back through the
same frame to lon/lat, so paths, hotspots and routes land where the field is on a map.

The projection is a transverse Mercator on the WGS84 ellipsoid centred at the origin
(``+proj=tmerc``, scale 1 on the central meridian, no false easting/northing), through
pyproj. Why transverse Mercator rather than an azimuthal equidistant one:

* it is conformal, so angles survive: rows drawn parallel stay parallel and headlands
  square, which the row and aisle geometry relies on;
* its scale error grows as ``x**2 / (2 R**2)`` with the distance ``x`` east of the
  origin: 3e-9 at 500 m (a few micrometres across a 1 km field), 7.7e-6 at 25 km
  (under 1 cm per km), which is why the GeoJSON reader bounds fields to
  ``vinescout.world.geojson.MAX_GEO_RADIUS`` (25 km) around their origin;
* PROJ's default tmerc algorithm (Poder/Engsager) is accurate to the millimetre far
  beyond any field, and y points to true north along the central meridian (grid
  convergence is under 0.005 degrees 500 m away at 45 N).

The azimuthal equidistant projection keeps distances from the origin exact but distorts
angles away from it, so it was not chosen.
"""

from __future__ import annotations

import copy
import math
import re
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from vinescout.errors import VinescoutError

if TYPE_CHECKING:  # pragma: no cover
    from pyproj import Transformer

    from vinescout.world.model import World

GEO_FRAME = "wgs84"
"""Value of ``properties.frame`` in a lon/lat file written by vinescout."""
GEO_CRS = "EPSG:4326 (RFC 7946)"
"""Value of ``properties.crs`` in such a file: WGS84, longitude first, degrees."""
LOCAL_FRAME = "local-xy-m"
"""Value of ``properties.frame`` in a local-metres file (the same as ``geojson.FRAME``)."""
MAX_COLLECTION_NESTING = 8
"""Deepest nesting of GeometryCollections converted (RFC 7946 advises against any)."""

_DEPTH = {"Point": 0, "MultiPoint": 1, "LineString": 1, "MultiLineString": 2, "Polygon": 2, "MultiPolygon": 3}
"""How deep the positions lie in each geometry type's ``coordinates``."""


class GeoError(VinescoutError):
    """A geographic frame, origin or position that cannot be used; the message says which."""


@dataclass(frozen=True)
class GeoFrame:
    """A local east-north metric frame tangent at (lat0, lon0): x east, y north, metres.

    The projection is a transverse Mercator centred at the origin (see the module
    docstring for why); its pyproj transformers are built once per origin and shared.
    """

    lat0: float
    lon0: float

    def __post_init__(self) -> None:
        for name, v, limit in (("lat0", self.lat0, 90.0), ("lon0", self.lon0, 180.0)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise GeoError(f"GeoFrame.{name} must be a number of degrees, got {_short(v)}")
            f = float(v) if _finite(v) else math.inf
            if not math.isfinite(f) or abs(f) > limit:
                raise GeoError(f"GeoFrame.{name} must be a finite number of degrees within +-{limit:g}, "
                               f"got {_short(v)}")
            object.__setattr__(self, name, f)

    @property
    def proj(self) -> str:
        """The PROJ string of the local projection (WGS84 datum, metres)."""
        return (f"+proj=tmerc +lat_0={self.lat0!r} +lon_0={self.lon0!r} +k_0=1 +x_0=0 +y_0=0 "
                "+datum=WGS84 +units=m +no_defs")

    def to_local(self, lon: Any, lat: Any) -> tuple[np.ndarray, np.ndarray]:
        """Local (x, y) metres of WGS84 (lon, lat) degrees; arrays of the inputs' broadcast shape."""
        lo, la = _float_arrays("lon", lon, "lat", lat)
        bad = ~(np.isfinite(lo) & np.isfinite(la) & (np.abs(lo) <= 180.0) & (np.abs(la) <= 90.0))
        if bad.any():
            k = int(np.flatnonzero(bad.reshape(-1))[0])
            raise GeoError(f"GeoFrame.to_local: position {k} (lon {lo.reshape(-1)[k]!r}, lat {la.reshape(-1)[k]!r}) "
                           "is not a longitude/latitude (finite, |lon| <= 180, |lat| <= 90)")
        x, y = _transformers(self.lat0, self.lon0)[0].transform(lo, la)
        return _checked_out("to_local", np.asarray(x, dtype=float), np.asarray(y, dtype=float))

    def to_lonlat(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 (lon, lat) degrees of local (x, y) metres; arrays of the inputs' broadcast shape."""
        xs, ys = _float_arrays("x", x, "y", y)
        bad = ~(np.isfinite(xs) & np.isfinite(ys))
        if bad.any():
            k = int(np.flatnonzero(bad.reshape(-1))[0])
            raise GeoError(f"GeoFrame.to_lonlat: position {k} ({xs.reshape(-1)[k]!r}, {ys.reshape(-1)[k]!r}) "
                           "must be finite metres")
        lon, lat = _transformers(self.lat0, self.lon0)[1].transform(xs, ys)
        return _checked_out("to_lonlat", np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))

    def to_dict(self) -> dict:
        """Plain JSON: the origin and the projection, as stored in ``World.meta["geo"]``."""
        return {"lat0": self.lat0, "lon0": self.lon0, "proj": self.proj}

    @classmethod
    def from_dict(cls, d: Any, what: str = "geo frame") -> "GeoFrame":
        """The frame ``to_dict`` wrote; a ``proj`` other than this frame's is refused, since
        positions written through another projection would be misplaced."""
        if not isinstance(d, dict):
            raise GeoError(f"{what} must be an object with lat0, lon0 (and proj), got {type(d).__name__}")
        for name in ("lat0", "lon0"):
            if name not in d:
                raise GeoError(f"{what}: {name!r} is missing")
        try:
            frame = cls(d["lat0"], d["lon0"])
        except GeoError as e:
            raise GeoError(f"{what}: {e}") from None
        if "proj" in d and _proj_params(d["proj"]) != _proj_params(frame.proj):
            raise GeoError(f"{what}: proj {_short(d['proj'])} is not the frame vinescout builds at this origin "
                           f"({frame.proj!r}); re-export the field from its lon/lat source")
        return frame

    def same_as(self, other: "GeoFrame", tol_deg: float = 1e-9) -> bool:
        """Whether two frames share an origin (to ``tol_deg``, about 0.1 mm at 1e-9)."""
        return abs(self.lat0 - other.lat0) <= tol_deg and abs(_wrap(self.lon0 - other.lon0)) <= tol_deg


def parse_origin(text: str) -> GeoFrame:
    """The frame of a ``"LAT,LON"`` origin in degrees, as given on the command line
    (``--origin 45.07,7.68``): latitude first, as a GPS or a map shows it."""
    if not isinstance(text, str):
        raise GeoError(f"origin must be a 'LAT,LON' string of degrees (e.g. 45.07,7.68), got {type(text).__name__}")
    parts = text.split(",")
    if len(parts) != 2:
        got = "no comma" if len(parts) == 1 else f"{len(parts) - 1} commas"
        raise GeoError(f"origin {text[:60]!r} must be 'LAT,LON' in degrees, e.g. 45.07,7.68 (got {got}; use a "
                       "decimal point, not a decimal comma)")
    values = []
    for name, part in zip(("latitude", "longitude"), parts):
        try:
            v = float(part.strip())
        except ValueError:
            raise GeoError(f"origin {text[:60]!r}: {name} {part.strip()[:30]!r} is not a number of degrees") from None
        if not math.isfinite(v):
            raise GeoError(f"origin {text[:60]!r}: {name} must be a finite number of degrees, got {part.strip()!r}")
        values.append(v)
    lat, lon = values
    if abs(lat) > 90.0:
        hint = " (LAT comes first: did you swap them?)" if abs(lon) <= 90.0 and abs(lat) <= 180.0 else ""
        raise GeoError(f"origin {text[:60]!r}: latitude {lat:g} is outside -90..90 degrees{hint}")
    if abs(lon) > 180.0:
        raise GeoError(f"origin {text[:60]!r}: longitude {lon:g} is outside -180..180 degrees")
    return GeoFrame(lat, lon)


def geojson_to_lonlat(obj: dict, frame: GeoFrame) -> dict:
    """A deep copy of a GeoJSON object in local metres, every position in WGS84 lon/lat.

    A malformed object is a ``GeoJSONError`` naming the place (``features[3].geometry...``).

    ``obj`` is a FeatureCollection, a Feature or a bare geometry; a position's third and
    later values (altitude) are kept. The top-level properties of a collection or a
    feature (a bare geometry has none) are kept and say what the file now is:
    ``frame`` ``"wgs84"``, ``crs`` ``"EPSG:4326 (RFC 7946)"``, ``origin`` the frame's
    dict (so a reader can reproject into exactly this frame); ``units`` and ``axes``
    of the local frame are replaced.
    """
    if not isinstance(frame, GeoFrame):
        raise GeoError(f"geojson_to_lonlat needs a GeoFrame, got {type(frame).__name__}")
    out = copy.deepcopy(obj)
    try:
        leaves = list(_object_positions(out))
    except GeoError as e:
        from vinescout.world.geojson import GeoJSONError  # here, as geojson imports this module

        raise GeoJSONError(f"geojson_to_lonlat: {e}") from None
    if leaves:
        xy = np.array([(p[0], p[1]) for _, p in leaves], dtype=float)
        lon, lat = frame.to_lonlat(xy[:, 0], xy[:, 1])
        for (_, p), a, b in zip(leaves, lon.tolist(), lat.tolist()):
            p[0], p[1] = a, b
    if out.get("type") in ("FeatureCollection", "Feature"):
        props = out.get("properties")
        props = dict(props) if isinstance(props, dict) else {}
        props.pop("units", None)
        props.update(frame=GEO_FRAME, crs=GEO_CRS, axes="longitude, latitude (degrees)", origin=frame.to_dict())
        out["properties"] = props
    return out


def local_collection(obj: dict, frame: GeoFrame | None = None) -> dict:
    """The collection marked as local metres (``frame`` ``"local-xy-m"``, ``units``
    ``"m"``), so no reader takes its positions for WGS84; with ``frame``, its origin too.

    A shallow copy: the top-level properties are new, the features are shared.
    """
    if not isinstance(obj, dict) or obj.get("type") != "FeatureCollection":
        got = obj.get("type") if isinstance(obj, dict) else type(obj).__name__
        raise GeoError(f"local_collection needs a GeoJSON FeatureCollection dict, got {_short(got)}")
    props = obj.get("properties")
    props = dict(props) if isinstance(props, dict) else {}
    props.update(frame=LOCAL_FRAME, units="m", axes="x east, y north")
    if frame is not None:
        props["origin"] = frame.to_dict()
    out = dict(obj)
    out["properties"] = props
    return out


def world_frame(world: "World") -> GeoFrame | None:
    """The geographic frame of a world read from (or placed on) the map, else ``None``."""
    geo = world.meta.get("geo") if isinstance(world.meta, dict) else None
    if geo is None:
        return None
    return GeoFrame.from_dict(geo, f"World {world.name!r} meta['geo']")


def geodesic_distances(frame: GeoFrame, lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """WGS84 geodesic distances (m) from the frame's origin to each (lon, lat)."""
    from pyproj import Geod

    lon = np.asarray(lon, dtype=float).reshape(-1)
    lat = np.asarray(lat, dtype=float).reshape(-1)
    if len(lon) == 0:
        return np.zeros(0)
    _, _, d = Geod(ellps="WGS84").inv(np.full_like(lon, frame.lon0), np.full_like(lat, frame.lat0), lon, lat)
    return np.asarray(d, dtype=float)


def mean_lonlat(lon: np.ndarray, lat: np.ndarray) -> tuple[float, float]:
    """The direction-mean of positions on the sphere: right across the antimeridian,
    and near enough the centre of a small field to seed its tangent frame."""
    lo, la = np.radians(np.asarray(lon, dtype=float)), np.radians(np.asarray(lat, dtype=float))
    v = np.array([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)]).mean(axis=1)
    n = float(np.linalg.norm(v))
    if not n > 1e-12:  # positions spread evenly around the globe: no mean direction
        return float(np.degrees(lo[0])), float(np.degrees(la[0]))
    v /= n
    return float(np.degrees(math.atan2(v[1], v[0]))), float(np.degrees(math.asin(max(-1.0, min(1.0, v[2])))))


# --- positions inside GeoJSON objects --------------------------------------------------


def geometry_positions(geom: Any, what: str = "geometry") -> list[tuple[str, list]]:
    """Every position (a list, mutable in place) of a GeoJSON geometry with its path for
    messages, e.g. ``coordinates[0][3]``; ``None`` (a null geometry) has none.

    Raises ``GeoError`` naming the path for a shape that is not GeoJSON; the numbers
    themselves are checked to be finite, their range is the caller's business.
    """
    if geom is None:
        return []
    out: list[tuple[str, list]] = []
    stack: list[tuple[Any, str, int]] = [(geom, what, 0)]
    while stack:
        g, where, nesting = stack.pop()
        if not isinstance(g, dict):
            raise GeoError(f"{where} must be a GeoJSON geometry object, got {_jtype(g)}")
        gtype = g.get("type")
        if gtype == "GeometryCollection":
            if nesting >= MAX_COLLECTION_NESTING:
                raise GeoError(f"{where}: GeometryCollections nested deeper than {MAX_COLLECTION_NESTING}")
            members = g.get("geometries")
            if not isinstance(members, list):
                raise GeoError(f"{where}.geometries must be an array, got {_jtype(members)}")
            stack.extend((m, f"{where}.geometries[{k}]", nesting + 1) for k, m in reversed(list(enumerate(members))))
            continue
        if gtype not in _DEPTH:
            raise GeoError(f"{where}: unknown geometry type {_short(gtype)}; expected one of "
                           f"{', '.join(_DEPTH)} or GeometryCollection")
        if "coordinates" not in g:
            raise GeoError(f"{where}: 'coordinates' is missing")
        prefix = "coordinates" if where == "geometry" else f"{where}.coordinates"
        out.extend(_positions_at(g["coordinates"], _DEPTH[gtype], prefix))
    return out


def _positions_at(c: Any, depth: int, where: str) -> Iterator[tuple[str, list]]:
    """The positions ``depth`` array levels below ``c``, checked."""
    stack: list[tuple[Any, int, str]] = [(c, depth, where)]
    while stack:
        v, d, w = stack.pop()
        if d == 0:
            yield w, _check_position(v, w)
            continue
        if not isinstance(v, list):
            raise GeoError(f"{w} must be an array, got {_jtype(v)}")
        stack.extend((item, d - 1, f"{w}[{k}]") for k, item in reversed(list(enumerate(v))))


def _check_position(p: Any, where: str) -> list:
    if not isinstance(p, list) or len(p) < 2:
        n = f"{len(p)} values" if isinstance(p, list) else _jtype(p)
        raise GeoError(f"{where} must be a position [x, y] (or [lon, lat]) of 2 or 3 numbers, got {n}")
    for k, v in enumerate(p):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
            axis = ("x (lon)", "y (lat)", "z")[k] if k < 3 else f"value {k}"
            raise GeoError(f"{where} {axis} must be a finite number, got {_short(v)}")
    return p


def _object_positions(obj: Any) -> Iterator[tuple[str, list]]:
    """The positions of a FeatureCollection, a Feature or a geometry."""
    if not isinstance(obj, dict):
        raise GeoError(f"not a GeoJSON object: got {_jtype(obj)}")
    t = obj.get("type")
    if t == "FeatureCollection":
        feats = obj.get("features")
        if not isinstance(feats, list):
            raise GeoError(f"'features' must be an array, got {_jtype(feats)}")
        for i, f in enumerate(feats):
            if not isinstance(f, dict) or f.get("type") != "Feature":
                raise GeoError(f"features[{i}] must be a Feature object")
            yield from geometry_positions(f.get("geometry"), f"features[{i}].geometry")
    elif t == "Feature":
        yield from geometry_positions(obj.get("geometry"), "geometry")
    else:
        yield from geometry_positions(obj, "geometry")


# --- helpers ---------------------------------------------------------------------------

_LOCK = threading.Lock()
_CACHE: dict[tuple[float, float], tuple["Transformer", "Transformer"]] = {}
_CACHE_SIZE = 64


def _transformers(lat0: float, lon0: float) -> tuple["Transformer", "Transformer"]:
    """(lon/lat -> local, local -> lon/lat) for an origin, built once (pyproj's
    transformers are thread-safe since 3.1, so one pair serves every thread)."""
    key = (lat0, lon0)
    with _LOCK:
        hit = _CACHE.get(key)
    if hit is not None:
        return hit
    from pyproj import CRS, Transformer

    local = CRS.from_proj4(GeoFrame(lat0, lon0).proj)
    pair = (Transformer.from_crs("EPSG:4326", local, always_xy=True),
            Transformer.from_crs(local, "EPSG:4326", always_xy=True))
    with _LOCK:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = pair
    return pair


def _float_arrays(na: str, a: Any, nb: str, b: Any) -> tuple[np.ndarray, np.ndarray]:
    try:
        xa, xb = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    except (TypeError, ValueError) as e:
        raise GeoError(f"{na} and {nb} must be numbers or arrays of one shape: {e}") from None
    return np.array(xa, dtype=float), np.array(xb, dtype=float)


def _checked_out(what: str, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise GeoError(f"GeoFrame.{what}: a position is too far from the origin to project")
    return a, b


def _proj_params(proj: Any) -> dict[str, Any] | None:
    """A PROJ string's parameters, numbers as floats (so ``+lat_0=45`` is ``+lat_0=45.0``)."""
    if not isinstance(proj, str):
        return None
    out: dict[str, Any] = {}
    for token in proj.split():
        key, _, value = token.lstrip("+").partition("=")
        try:
            out[key] = float(value)
        except ValueError:
            out[key] = value
    return out


def _wrap(d: float) -> float:
    return (d + 180.0) % 360.0 - 180.0


def _finite(v: Any) -> bool:
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def _jtype(o: Any) -> str:
    names = {dict: "object", list: "array", str: "string", bool: "boolean", int: "number", float: "number"}
    return "null" if o is None else names.get(type(o), type(o).__name__)


def _short(v: Any) -> str:
    if isinstance(v, (dict, list)):
        return f"an {_jtype(v)}"
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**30:
        return "an integer of more than 30 digits"
    r = repr(v) if not isinstance(v, str) else repr(v[:80])
    return r if len(r) <= 60 else r[:57] + "..."


_ACCEPTED_CRS = re.compile(
    r"^(?:urn:ogc:def:crs:(?:ogc:(?:1\.3)?:crs84|epsg:[0-9.]*:4326)"
    r"|(?:ogc:)?crs84|epsg:4326(?: \(rfc 7946\))?"
    r"|https?://www\.opengis\.net/def/crs/(?:ogc/1\.3/crs84|epsg/0/4326))$"
)


def is_wgs84_name(name: str) -> bool:
    """Whether a CRS name is WGS84 lon/lat as GeoJSON writers spell it (OGC CRS84, EPSG:4326).

    EPSG:4326 is formally latitude-first, but GeoJSON positions are longitude-first
    whatever the ``crs`` member says (GDAL and QGIS write them so).
    """
    return isinstance(name, str) and bool(_ACCEPTED_CRS.match(name.strip().lower()))
