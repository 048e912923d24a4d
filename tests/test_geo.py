"""Geographic fields: a lon/lat field (as QGIS draws it) in local metres and back."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
from pyproj import Geod
from shapely.geometry import Polygon

from vinescout.errors import VinescoutError
from vinescout.world import geojson
from vinescout.world.geo import (
    GeoError,
    GeoFrame,
    geojson_to_lonlat,
    local_collection,
    mean_lonlat,
    parse_origin,
    world_frame,
)
from vinescout.world.geojson import (
    FRAME,
    GeoJSONError,
    load_geojson,
    parse_geojson,
    path_feature,
    path_from_feature,
    read_geojson,
    world_to_geojson,
    write_geojson,
)
from vinescout.world.vineyard import VineyardSpec, generate_vineyard

LAT0, LON0 = 45.07, 7.68
WGS84 = Geod(ellps="WGS84")
FIELD_RING = [[7.6795, 45.0695], [7.6812, 45.0693], [7.6815, 45.0708], [7.6799, 45.0710], [7.6795, 45.0695]]
"""A quadrilateral of some 130 x 170 m near Turin, counter-clockwise as RFC 7946 has it."""
CRS84 = {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}


def qgis_field(ring: list | None = None, crs: dict | None = CRS84, extra: list | None = None) -> dict:
    """A FeatureCollection as QGIS exports a polygon layer: no kinds, layer name, crs member."""
    doc = {"type": "FeatureCollection", "name": "vigna", "features": [
        {"type": "Feature", "properties": {"fid": 1, "kind": None},
         "geometry": {"type": "Polygon", "coordinates": [copy.deepcopy(ring or FIELD_RING)]}},
        *(extra or [])]}
    if crs is not None:
        doc["crs"] = crs
    return doc


def line(a: list, b: list, **props) -> dict:
    return {"type": "Feature", "properties": props, "geometry": {"type": "LineString", "coordinates": [a, b]}}


def point(p: list, **props) -> dict:
    return {"type": "Feature", "properties": props, "geometry": {"type": "Point", "coordinates": p}}


def square_ring(lat: float, lon: float, half_m: float) -> list:
    """A lon/lat ring of a square of side 2 * half_m metres about (lat, lon)."""
    dlat = half_m / 111_132.0
    dlon = half_m / (111_320.0 * math.cos(math.radians(lat)))
    return [[lon - dlon, lat - dlat], [lon + dlon, lat - dlat], [lon + dlon, lat + dlat], [lon - dlon, lat + dlat],
            [lon - dlon, lat - dlat]]


# --- the frame ----------------------------------------------------------------------------


def test_lonlat_to_local_and_back_is_exact_to_1e9_degrees_over_2_km() -> None:
    frame = GeoFrame(LAT0, LON0)
    x, y = np.meshgrid(np.linspace(-1000, 1000, 41), np.linspace(-1000, 1000, 41))
    lon, lat = frame.to_lonlat(x, y)
    assert lon.shape == x.shape
    x2, y2 = frame.to_local(lon, lat)
    lon2, lat2 = frame.to_lonlat(x2, y2)
    assert np.abs(lon2 - lon).max() < 1e-9 and np.abs(lat2 - lat).max() < 1e-9
    assert np.abs(x2 - x).max() < 1e-6 and np.abs(y2 - y).max() < 1e-6
    assert np.hypot(*frame.to_local(LON0, LAT0)) < 1e-9  # the origin is (0, 0)


def test_local_distances_match_geodesic_ones_to_1_cm_over_1_km() -> None:
    frame = GeoFrame(LAT0, LON0)
    rng = np.random.default_rng(7)
    x, y = rng.uniform(-500, 500, (2, 400))
    lon, lat = frame.to_lonlat(x, y)
    i, j = rng.integers(0, 400, (2, 2000))
    _, _, geodesic = WGS84.inv(lon[i], lat[i], lon[j], lat[j])
    local = np.hypot(x[i] - x[j], y[i] - y[j])
    assert local.max() > 1000
    assert np.abs(local - geodesic).max() < 0.01


def test_x_is_east_and_y_is_north() -> None:
    frame = GeoFrame(LAT0, LON0)
    x, y = frame.to_local([LON0 + 0.001, LON0], [LAT0, LAT0 + 0.001])
    assert x[0] > 70 and abs(y[0]) < 0.01 and abs(x[1]) < 1e-9 and y[1] > 110


def test_frame_dict_round_trip_and_refusals() -> None:
    frame = GeoFrame(LAT0, LON0)
    d = frame.to_dict()
    assert set(d) == {"lat0", "lon0", "proj"} and "+proj=tmerc" in d["proj"]
    assert GeoFrame.from_dict(json.loads(json.dumps(d))) == frame
    assert GeoFrame.from_dict({"lat0": 45, "lon0": 8, "proj": "+proj=tmerc +lat_0=45 +lon_0=8 +k_0=1 +x_0=0 +y_0=0 "
                               "+datum=WGS84 +units=m +no_defs"}) == GeoFrame(45.0, 8.0)
    with pytest.raises(GeoError, match="proj '\\+proj=aeqd"):
        GeoFrame.from_dict({**d, "proj": "+proj=aeqd +lat_0=45.07 +lon_0=7.68"})
    with pytest.raises(GeoError, match="'lon0' is missing"):
        GeoFrame.from_dict({"lat0": 1.0})
    with pytest.raises(GeoError, match="GeoFrame.lat0 must be a finite number"):
        GeoFrame(91.0, 0.0)
    with pytest.raises(GeoError, match="GeoFrame.lon0 must be a number"):
        GeoFrame(0.0, "7")  # type: ignore[arg-type]
    with pytest.raises(GeoError, match="not a longitude/latitude"):
        frame.to_local(5000.0, 3000.0)
    with pytest.raises(GeoError, match="finite metres"):
        frame.to_lonlat(math.nan, 0.0)


@pytest.mark.parametrize("text, words", [
    ("45.07", ["'LAT,LON'", "no comma"]),
    ("45,07,7,68", ["'LAT,LON'", "3 commas", "decimal point"]),
    ("north,7.68", ["latitude 'north' is not a number"]),
    ("45.07,", ["longitude '' is not a number"]),
    ("nan,7.68", ["latitude must be a finite number"]),
    ("45.07,inf", ["longitude must be a finite number"]),
    ("95,7.68", ["latitude 95 is outside -90..90"]),
    ("145.07,7.68", ["latitude 145.07 is outside", "did you swap them"]),
    ("45.07,181", ["longitude 181 is outside -180..180"]),
])
def test_parse_origin_errors(text: str, words: list[str]) -> None:
    with pytest.raises(GeoError) as info:
        parse_origin(text)
    assert isinstance(info.value, VinescoutError)
    for w in words:
        assert w in str(info.value), str(info.value)


def test_parse_origin_reads_lat_then_lon() -> None:
    assert parse_origin(" 45.07 , 7.68 ") == GeoFrame(45.07, 7.68)
    assert parse_origin("-33.9,18.8") == GeoFrame(-33.9, 18.8)


# --- reading a field drawn in QGIS -------------------------------------------------------


def test_a_qgis_polygon_reads_into_a_world_of_the_geodesic_area() -> None:
    w, extras = parse_geojson(qgis_field(), "vigna.geojson")
    area, _ = WGS84.geometry_area_perimeter(Polygon(FIELD_RING))
    assert abs(w.area / abs(area) - 1) < 1e-3
    assert abs(w.area / abs(area) - 1) < 1e-8  # in fact to a few parts in 1e10
    assert w.rows == () and extras == [] and w.name == "vigna"  # boundary only: rows are filled elsewhere
    frame = world_frame(w)
    assert frame is not None and w.meta["geo"] == frame.to_dict()
    c = w.boundary.centroid
    assert math.hypot(c.x, c.y) < 1e-6  # the default origin is the field's centroid
    assert abs(frame.lat0 - 45.0702) < 1e-3 and abs(frame.lon0 - 7.6805) < 1e-3


def test_writing_back_in_lonlat_gives_the_input_coordinates(tmp_path: Path) -> None:
    w = parse_geojson(qgis_field(), "vigna.geojson")[0]
    out = world_to_geojson(w, lonlat=True)
    ring = out["features"][0]["geometry"]["coordinates"][0]
    assert len(ring) == len(FIELD_RING)
    assert np.abs(np.array(ring) - np.array(FIELD_RING)).max() < 1e-8
    props = out["properties"]
    assert props["frame"] == "wgs84" and props["crs"] == "EPSG:4326 (RFC 7946)" and "units" not in props
    assert props["origin"] == w.meta["geo"]
    assert "crs" not in out  # RFC 7946 has no crs member
    back = read_geojson(write_geojson(w, tmp_path / "back.geojson", lonlat=True))
    assert back.meta["geo"] == w.meta["geo"]  # read back in the frame it was written in
    assert np.allclose(back.bounds, w.bounds, atol=1e-6) and back.boundary.equals_exact(w.boundary, 1e-6)


def test_local_output_of_a_geographic_world_stays_in_metres_with_its_frame(tmp_path: Path) -> None:
    w = parse_geojson(qgis_field(), "vigna.geojson")[0]
    doc = world_to_geojson(w)
    assert doc["properties"]["frame"] == FRAME and doc["properties"]["meta"]["geo"] == w.meta["geo"]
    back = read_geojson(write_geojson(w, tmp_path / "local.geojson"))
    assert back == w and back.meta["geo"] == w.meta["geo"] and world_frame(back) == world_frame(w)


def test_rows_and_extras_are_projected_and_come_back(tmp_path: Path) -> None:
    doc = qgis_field(extra=[line([7.6800, 45.0700, 0.0], [7.6810, 45.0700, 0.0], fid=2),
                            line([7.6800, 45.0702], [7.6810, 45.0702], canopy_width=0.8, height=None),
                            point([7.6805, 45.0701], kind="hotspot", count=3)])
    w, _ = parse_geojson(doc, "vigna.geojson")
    assert [r.canopy_width for r in w.rows] == [geojson.DEFAULT_CANOPY_WIDTH, 0.8]
    assert w.rows[1].height == 1.8  # a null attribute is an absent one
    assert w.meta["notes"] == ["1 row without canopy_width: 0.6 m assumed "
                               "(vinescout.world.geojson.DEFAULT_CANOPY_WIDTH)",
                               "altitude dropped from 2 positions (heights are properties)"]
    r = w.rows[0]
    _, _, length = WGS84.inv(7.6800, 45.0700, 7.6810, 45.0700)
    assert abs(math.dist(r.start, r.end) - length) < 0.001
    assert w.hotspots[0].count == 3
    xy = np.array([[r.start[0], r.start[1] + 1.0], [r.end[0], r.end[1] + 1.0]])
    p = write_geojson(w, tmp_path / "plan.geojson", [path_feature(xy, uav=1)], lonlat=True)
    on_map = json.loads(p.read_text())
    lon, lat = np.array(on_map["features"][-1]["geometry"]["coordinates"]).T
    assert np.all(np.abs(lon - 7.6805) < 0.001) and np.all(np.abs(lat - 45.07) < 0.001)  # the path is on the field
    w2, extras = load_geojson(p)
    pts, props = path_from_feature(extras[0])
    assert np.abs(pts - xy).max() < 1e-6 and props["uav"] == 1
    assert len(w2.rows) == 2 and w2.rows[0].canopy_width == geojson.DEFAULT_CANOPY_WIDTH


def test_epsg_4326_and_ours_are_accepted_other_crs_refused() -> None:
    for name in ("EPSG:4326", "urn:ogc:def:crs:EPSG::4326", "OGC:CRS84",
                 "http://www.opengis.net/def/crs/OGC/1.3/CRS84"):
        parse_geojson(qgis_field(crs={"type": "name", "properties": {"name": name}}), "a.geojson")
    parse_geojson(qgis_field(crs={"type": "EPSG", "properties": {"code": 4326}}), "a.geojson")
    parse_geojson({**qgis_field(crs=None), "properties": {"crs": "EPSG:4326 (RFC 7946)"}}, "a.geojson")
    with pytest.raises(GeoJSONError, match=r"top-level properties.crs names 'EPSG:32632', which is not WGS84"):
        parse_geojson({**qgis_field(crs=None), "properties": {"crs": "EPSG:32632"}}, "a.geojson")
    doc = qgis_field(crs={"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3857"}})
    with pytest.raises(GeoJSONError, match=r"vigna3857\.geojson: top-level 'crs' names 'urn:ogc:def:crs:EPSG::3857'"
                                           r", which is not WGS84.*export the layer as EPSG:4326"):
        parse_geojson(doc, "vigna3857.geojson")
    with pytest.raises(GeoJSONError, match=r"top-level 'crs' is not a named CRS"):
        parse_geojson(qgis_field(crs={"type": "link", "properties": {"href": "x.prj"}}), "a")


def test_metre_numbers_without_a_local_frame_are_refused_saying_so(tmp_path: Path) -> None:
    ring = [[5000, 3000], [5100, 3000], [5100, 3100], [5000, 3100], [5000, 3000]]
    p = tmp_path / "metres.geojson"
    p.write_text(json.dumps(qgis_field(ring=ring, crs=None)), encoding="utf-8")
    with pytest.raises(GeoJSONError) as info:
        read_geojson(p)
    msg = str(info.value)
    for w in ("metres.geojson: features[0]: coordinates[0][0] [5000, 3000] is not a WGS84 longitude/latitude",
              "look like metres", "properties.frame must be 'local-xy-m'"):
        assert w in msg, msg


def test_swapped_lat_lon_is_named() -> None:
    ring = square_ring(13.6, 99.9, 100.0)  # a vineyard near Hua Hin, lon 99.9 E
    parse_geojson(qgis_field(ring=ring), "a")
    with pytest.raises(GeoJSONError, match=r"features\[0\]: coordinates\[0\]\[0\] \[13\.59.*\] is not a WGS84 "
                                           r"longitude/latitude .*longitude comes first"):
        parse_geojson(qgis_field(ring=[[lat, lon] for lon, lat in ring]), "a")


def test_a_field_too_large_for_one_tangent_frame_is_refused_naming_the_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    doc = qgis_field(ring=square_ring(LAT0, LON0, 30_000.0))
    with pytest.raises(GeoJSONError, match=r"big\.geojson: features\[0\]: coordinates\[0\]\[\d\] .* lies 42\.\d km "
                                           r"from the frame's origin .*beyond MAX_GEO_RADIUS \(25 km; .*50 km across"):
        parse_geojson(doc, "big.geojson")
    parse_geojson(qgis_field(ring=square_ring(LAT0, LON0, 17_000.0)), "a")  # 34 km across, 24 km corners: fine
    monkeypatch.setattr(geojson, "MAX_GEO_RADIUS", 50_000.0)
    assert 3.5e9 < parse_geojson(doc, "big.geojson")[0].area < 3.7e9  # the limit, raised, lets it in


def test_gis_features_without_a_kind() -> None:
    two = qgis_field(extra=[qgis_field()["features"][0]])
    with pytest.raises(GeoJSONError, match=r"features\[0\] and features\[1\] are polygons without a 'kind': which is "
                                           r"the field\? Set property kind to 'boundary'"):
        parse_geojson(two, "a")
    two["features"][1]["properties"]["kind"] = "boundary"
    w, extras = parse_geojson(two, "a")
    assert len(extras) == 1 and extras[0]["properties"]["extra"] is True and w.area > 20_000
    with pytest.raises(GeoJSONError, match=r"a: features\[1\]: a Point without property 'kind': set kind to 'post'"):
        parse_geojson(qgis_field(extra=[point([7.6805, 45.0701], fid=3)]), "a")
    with pytest.raises(GeoJSONError, match=r"features\[1\]: a feature without property 'kind' must be a Polygon"):
        parse_geojson(qgis_field(extra=[{"type": "Feature", "properties": None, "geometry": None}]), "a")
    marked = qgis_field(extra=[{**point([7.6805, 45.0701]), "properties": {"extra": True, "note": "gate"}}])
    extras = parse_geojson(marked, "a")[1]
    assert extras[0]["properties"]["note"] == "gate" and max(map(abs, extras[0]["geometry"]["coordinates"])) < 200


def test_an_outside_point_is_quoted_in_lonlat() -> None:
    doc = qgis_field(extra=[point([7.6900, 45.0701], kind="barrel", radius=0.5, height=1.2)])
    with pytest.raises(GeoJSONError, match=r"features\[1\] \(kind 'barrel'\): point \(lon 7\.6900000, "
                                           r"lat 45\.0701000\) lies outside the boundary"):
        parse_geojson(doc, "a")


def test_the_origin_argument() -> None:
    origin = GeoFrame(45.0, 7.7)
    w = parse_geojson(qgis_field(), "a", origin=origin)[0]
    assert world_frame(w) == origin
    ref = parse_geojson(qgis_field(), "a")[0]
    assert abs(w.area - ref.area) < 1e-3 * ref.area
    local = world_to_geojson(generate_vineyard(VineyardSpec(width=12.0, height=9.0, headland=1.5)))
    placed = parse_geojson(local, "plot.geojson", origin=origin)[0]
    assert world_frame(placed) == origin
    with pytest.raises(GeoJSONError, match=r"plot\.geojson: the file's local metres are about \(45, 7\.7\).*would "
                                           r"misplace"):
        parse_geojson(world_to_geojson(placed), "plot.geojson", origin=GeoFrame(46.0, 7.7))
    with pytest.raises(GeoJSONError, match="origin must be a vinescout.world.geo.GeoFrame"):
        parse_geojson(local, "a", origin="45,7")  # type: ignore[arg-type]


def test_a_generated_world_can_be_placed_on_the_map() -> None:
    w = generate_vineyard(VineyardSpec(width=12.0, height=9.0, headland=1.5))
    with pytest.raises(GeoJSONError, match="has no geographic frame .*pass frame=GeoFrame"):
        world_to_geojson(w, lonlat=True)
    on_map = world_to_geojson(w, lonlat=True, frame=GeoFrame(LAT0, LON0))
    back = parse_geojson(on_map, "a")[0]
    assert world_frame(back) == GeoFrame(LAT0, LON0)
    assert np.allclose(back.bounds, w.bounds, atol=1e-6) and len(back.rows) == len(w.rows)
    assert parse_geojson(world_to_geojson(w, frame=GeoFrame(LAT0, LON0)), "a")[0].meta["geo"]["lat0"] == LAT0


def test_meta_geo_survives_a_local_write_and_read(tmp_path: Path) -> None:
    w = parse_geojson(qgis_field(), "a")[0]
    p = write_geojson(w, tmp_path / "w.geojson")
    assert json.loads(p.read_text())["properties"]["frame"] == FRAME
    back = read_geojson(p)
    assert back.meta["geo"] == w.meta["geo"] and back == w
    doc = json.loads(p.read_text())
    doc["properties"]["meta"]["geo"] = {"lat0": 95.0, "lon0": 7.0}
    with pytest.raises(GeoJSONError, match=r"a: top-level properties.meta.geo: GeoFrame.lat0 must be"):
        parse_geojson(doc, "a")


def test_a_field_across_the_antimeridian() -> None:
    ring = [[179.999, -16.0], [-179.999, -16.0], [-179.999, -15.998], [179.999, -15.998], [179.999, -16.0]]
    w = parse_geojson(qgis_field(ring=ring), "fiji.geojson")[0]
    assert 200 < w.width < 230 and 220 < w.height < 223
    assert abs(abs(world_frame(w).lon0) - 180.0) < 1e-6
    lon, lat = mean_lonlat(np.array([179.9, -179.9, 179.95]), np.array([-16.0, -16.0, -16.1]))
    assert abs(abs(lon) - 180.0) < 0.05 and abs(lat + 16.03) < 0.01


def test_geojson_to_lonlat_and_local_collection() -> None:
    frame = GeoFrame(LAT0, LON0)
    feature = {"type": "Feature", "properties": {"kind": "route", "t": 1},
               "geometry": {"type": "LineString", "coordinates": [[0.0, 0.0, 1.5], [100.0, 0.0, 1.5]]}}
    out = geojson_to_lonlat(feature, frame)
    assert feature["geometry"]["coordinates"][1] == [100.0, 0.0, 1.5]  # the input is left alone
    (lon0, lat0, z0), (lon1, _, _) = out["geometry"]["coordinates"]
    assert abs(lon0 - LON0) < 1e-12 and abs(lat0 - LAT0) < 1e-12 and z0 == 1.5 and lon1 > LON0
    assert out["properties"]["t"] == 1 and out["properties"]["frame"] == "wgs84"
    geom = geojson_to_lonlat({"type": "GeometryCollection", "geometries": [{"type": "Point", "coordinates": [0, 0]}]},
                             frame)
    assert "properties" not in geom and geom["geometries"][0]["coordinates"] == pytest.approx([LON0, LAT0])
    with pytest.raises(GeoJSONError, match=r"features\[0\].geometry.coordinates\[1\] must be a position"):
        geojson_to_lonlat({"type": "FeatureCollection", "features": [
            {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[0, 0], 5]}}]}, frame)
    marked = local_collection({"type": "FeatureCollection", "features": []}, frame)
    assert marked["properties"] == {"frame": FRAME, "units": "m", "axes": "x east, y north", "origin": frame.to_dict()}
    w = parse_geojson({**marked, "features": world_to_geojson(generate_vineyard("env1"))["features"]}, "a")[0]
    assert world_frame(w) == frame
    with pytest.raises(GeoError, match="needs a GeoJSON FeatureCollection"):
        local_collection({"type": "Feature"})


def test_bad_geographic_input_is_always_a_clear_error() -> None:
    """Whatever a lon/lat file holds in its positions, the reader names the feature."""
    rng = np.random.default_rng(3)
    values = [None, "7.68", True, [], [1.0], 10**400, math.nan, -math.inf, 1e308, {"a": 1}]
    base = qgis_field(extra=[line([7.6800, 45.0700], [7.6810, 45.0700])])
    for _ in range(60):
        doc = copy.deepcopy(base)
        f = int(rng.integers(0, 2))
        coords = doc["features"][f]["geometry"]["coordinates"]
        pos = coords[0][int(rng.integers(0, 4))] if f == 0 else coords[int(rng.integers(0, 2))]
        pos[int(rng.integers(0, 2))] = values[int(rng.integers(0, len(values)))]
        try:
            parse_geojson(doc, "fuzz.geojson")
        except GeoJSONError as e:
            assert str(e).startswith(f"fuzz.geojson: features[{f}]"), str(e)
