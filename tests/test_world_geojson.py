"""GeoJSON world files: exact round trip, extras, and validation messages."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from vinescout.world.geojson import (
    FRAME,
    GeoJSONError,
    load_geojson,
    parse_geojson,
    path_feature,
    path_from_feature,
    read_geojson,
    world_from_geojson,
    world_to_geojson,
    write_geojson,
)
from vinescout.world.model import BARREL_HEIGHT, BARREL_RADIUS, Circle, Hotspot, World
from vinescout.world.vineyard import VineyardSpec, generate_vineyard


@pytest.fixture(scope="module")
def world() -> World:
    w = generate_vineyard(VineyardSpec(width=12.0, height=9.0, headland=1.5, orientation=0.3, name="plot-a"))
    barrels = (Circle(3.1234567890123, 4.0, BARREL_RADIUS, BARREL_HEIGHT), Circle(8.5, 6.25, 0.4, 1.0))
    hotspots = (Hotspot(2.5, 3.5), Hotspot(7.0 / 3.0, 5.1, 4, "cetonia_aurata"))
    return w.with_barrels(barrels).with_hotspots(hotspots)


def test_round_trip_in_memory(world: World) -> None:
    obj = json.loads(json.dumps(world_to_geojson(world)))
    back = world_from_geojson(obj)
    assert back == world
    assert back.meta == world.meta and back.name == "plot-a" and back.row_spacing == world.row_spacing
    assert back.hotspots == world.hotspots and back.barrels == world.barrels


def test_round_trip_through_file(world: World, tmp_path: Path) -> None:
    path = write_geojson(world, tmp_path / "plots" / "a.geojson")
    assert path.exists() and [p.name for p in path.parent.iterdir()] == ["a.geojson"]  # no temp left
    assert read_geojson(path) == world
    assert read_geojson(path).meta == world.meta


def test_layout_and_frame(world: World) -> None:
    obj = world_to_geojson(world)
    assert obj["type"] == "FeatureCollection"
    assert obj["properties"]["frame"] == FRAME and obj["properties"]["units"] == "m"
    kinds = [f["properties"]["kind"] for f in obj["features"]]
    assert kinds.count("boundary") == 1
    assert kinds.count("row") == len(world.rows) and kinds.count("post") == len(world.posts)
    assert kinds.count("barrel") == 2 and kinds.count("hotspot") == 2
    row = next(f for f in obj["features"] if f["properties"]["kind"] == "row")
    assert row["geometry"]["type"] == "LineString" and row["properties"]["canopy_width"] == 0.6
    barrel = next(f for f in obj["features"] if f["properties"]["kind"] == "barrel")
    assert barrel["geometry"]["type"] == "Point" and barrel["properties"]["radius"] == BARREL_RADIUS


def test_extras_are_kept_apart(world: World, tmp_path: Path) -> None:
    xy = np.array([[1.0, 1.0], [2.0, 1.5], [3.0, 1.0]])
    path = path_feature(xy, yaw=np.array([0.1, 0.2, 0.3]), z=[1.0, 1.0, 1.0], uav=np.int64(3))
    custom = {"type": "Feature", "geometry": None, "properties": {"kind": "note", "text": "hi"}}
    p = write_geojson(world, tmp_path / "w.geojson", [path, custom])
    w2, extras = load_geojson(p)
    assert w2 == world
    assert [e["properties"]["kind"] for e in extras] == ["path", "note"]
    assert extras[1]["properties"]["extra"] is True  # flagged so that reading tolerates it
    pts, props = path_from_feature(extras[0])
    assert np.array_equal(pts, xy) and props["yaw"] == [0.1, 0.2, 0.3] and props["uav"] == 3
    assert read_geojson(p) == world


def test_path_feature_validation() -> None:
    with pytest.raises(ValueError, match="N >= 2"):
        path_feature(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="yaw has 2 values for 3 points"):
        path_feature(np.zeros((3, 2)), yaw=[0, 1])
    with pytest.raises(ValueError, match="reserved"):
        path_feature(np.zeros((3, 2)), kind="row")


def test_not_json(tmp_path: Path) -> None:
    p = tmp_path / "broken.geojson"
    p.write_text("{not json", encoding="utf-8")
    with pytest.raises(GeoJSONError, match=r"broken\.geojson: not valid JSON"):
        read_geojson(p)


def test_wgs84_file_without_frame_is_refused(world: World) -> None:
    obj = world_to_geojson(world)
    del obj["properties"]["frame"]
    with pytest.raises(GeoJSONError, match=r"properties\.frame must be 'local-xy-m'"):
        world_from_geojson(obj, "x.geojson")


def index_of(obj: dict, kind: str, nth: int = 0) -> int:
    return [i for i, f in enumerate(obj["features"]) if f["properties"].get("kind") == kind][nth]


def set_prop(kind: str, name: str, value: Any) -> Callable[[dict], int]:
    def mutate(obj: dict) -> int:
        i = index_of(obj, kind)
        obj["features"][i]["properties"][name] = value
        return i

    return mutate


def set_coords(kind: str, coords: Any, gtype: str | None = None) -> Callable[[dict], int]:
    def mutate(obj: dict) -> int:
        i = index_of(obj, kind)
        obj["features"][i]["geometry"]["coordinates"] = coords
        if gtype:
            obj["features"][i]["geometry"]["type"] = gtype
        return i

    return mutate


def del_prop(kind: str, name: str) -> Callable[[dict], int]:
    def mutate(obj: dict) -> int:
        i = index_of(obj, kind)
        del obj["features"][i]["properties"][name]
        return i

    return mutate


CASES = {
    "negative barrel radius": (set_prop("barrel", "radius", -1), ["(kind 'barrel')", "property 'radius' must be a positive number, got -1"]),
    "negative canopy width": (set_prop("row", "canopy_width", -0.5), ["(kind 'row')", "'canopy_width' must be a positive number, got -0.5"]),
    "negative post radius": (set_prop("post", "radius", -0.1), ["(kind 'post')", "'radius' must be a number >= 0"]),
    "string height": (set_prop("post", "height", "tall"), ["(kind 'post')", "'height' must be a positive number, got 'tall'"]),
    "missing radius": (del_prop("barrel", "radius"), ["(kind 'barrel')", "property 'radius' is missing"]),
    "bad hotspot count": (set_prop("hotspot", "count", 1.5), ["(kind 'hotspot')", "'count' must be an integer >= 1"]),
    "unknown kind": (set_prop("barrel", "kind", "barel"), ["unknown kind 'barel'", "boundary, row, post, barrel, hotspot"]),
    "missing kind": (del_prop("post", "kind"), ["property 'kind' is missing"]),
    "wrong geometry for kind": (
        set_coords("barrel", [[1.0, 1.0], [2.0, 2.0]], "LineString"),
        ["(kind 'barrel')", "geometry must be a Point, got 'LineString'"],
    ),
    "row with three positions": (
        set_coords("row", [[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]),
        ["(kind 'row')", "exactly 2 positions", "got 3"],
    ),
    "point with z": (set_coords("post", [1.0, 1.0, 0.0]), ["(kind 'post')", "position [x, y] of 2 numbers, got 3 values"]),
    "NaN coordinate": (set_coords("hotspot", [float("nan"), 1.0]), ["(kind 'hotspot')", "coordinates x must be a finite number, got nan"]),
    "string coordinate": (set_coords("barrel", [1.0, "2"]), ["(kind 'barrel')", "coordinates y must be a finite number, got '2'"]),
    "boolean coordinate": (set_coords("barrel", [True, 2.0]), ["(kind 'barrel')", "coordinates x must be a finite number, got True"]),
    "open boundary ring": (
        set_coords("boundary", [[[0, 0], [10, 0], [10, 10], [0, 10]]]),
        ["(kind 'boundary')", "must be closed"],
    ),
    "post outside the boundary": (
        set_coords("post", [100.0, 3.0]),
        ["(kind 'post')", "point (100, 3) lies outside the boundary"],
    ),
    "row end outside": (
        set_coords("row", [[1.0, 1.0], [1.0, -50.0]]),
        ["(kind 'row')", "end point (1, -50) lies outside the boundary"],
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_feature_errors_name_the_feature_and_field(world: World, case: str) -> None:
    mutate, expected = CASES[case]
    obj = copy.deepcopy(world_to_geojson(world))
    i = mutate(obj)
    with pytest.raises(GeoJSONError) as info:
        world_from_geojson(obj, "plots/a.geojson")
    msg = str(info.value)
    assert msg.startswith(f"plots/a.geojson: features[{i}]"), msg
    for part in expected:
        assert part in msg, msg
    assert isinstance(info.value, ValueError)


def test_error_through_a_file_names_the_file(world: World, tmp_path: Path) -> None:
    obj = world_to_geojson(world)
    i = set_prop("barrel", "radius", -1)(obj)
    p = tmp_path / "a.geojson"
    p.write_text(json.dumps(obj), encoding="utf-8")
    with pytest.raises(GeoJSONError, match=rf"a\.geojson: features\[{i}\] \(kind 'barrel'\): property 'radius'"):
        read_geojson(p)


def test_collection_level_errors(world: World) -> None:
    base = world_to_geojson(world)
    with pytest.raises(GeoJSONError, match="top-level 'type' must be 'FeatureCollection', got 'Feature'"):
        world_from_geojson({"type": "Feature"}, "a")
    with pytest.raises(GeoJSONError, match="top level must be a JSON object"):
        world_from_geojson([1, 2], "a")
    obj = copy.deepcopy(base)
    obj["features"] = {"a": 1}
    with pytest.raises(GeoJSONError, match="'features' must be a list"):
        world_from_geojson(obj, "a")
    obj = copy.deepcopy(base)
    obj["features"][1] = [1, 2]
    with pytest.raises(GeoJSONError, match=r"features\[1\]: must be a Feature"):
        world_from_geojson(obj, "a")
    obj = copy.deepcopy(base)
    obj["properties"]["row_spacing"] = -2
    with pytest.raises(GeoJSONError, match="row_spacing must be a positive number"):
        world_from_geojson(obj, "a")


def test_missing_or_duplicate_boundary(world: World) -> None:
    obj = copy.deepcopy(world_to_geojson(world))
    b = obj["features"].pop(index_of(obj, "boundary"))
    with pytest.raises(GeoJSONError, match="a: no feature of kind 'boundary'; expected exactly one"):
        world_from_geojson(obj, "a")
    obj["features"].insert(0, b)
    obj["features"].append(copy.deepcopy(b))
    n = len(obj["features"]) - 1
    with pytest.raises(GeoJSONError, match=rf"features\[0\] and features\[{n}\] are both of kind 'boundary'"):
        world_from_geojson(obj, "a")


def test_hand_written_minimal_file_uses_defaults() -> None:
    obj = {
        "type": "FeatureCollection",
        "properties": {"frame": FRAME},
        "features": [
            {"type": "Feature", "properties": {"kind": "boundary"},
             "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [5, 0], [5, 4], [0, 4], [0, 0]]]}},
            {"type": "Feature", "properties": {"kind": "row", "canopy_width": 0.5},
             "geometry": {"type": "LineString", "coordinates": [[1, 2], [4, 2]]}},
            {"type": "Feature", "properties": {"kind": "hotspot"},
             "geometry": {"type": "Point", "coordinates": [2, 3]}},
        ],
    }
    w, extras = parse_geojson(obj)
    assert w.bounds == (0.0, 0.0, 5.0, 4.0) and extras == []
    assert w.rows[0].height == 1.8 and w.hotspots == (Hotspot(2.0, 3.0),)


def test_missing_or_binary_file_is_named(tmp_path) -> None:
    with pytest.raises(GeoJSONError, match=r"nothere\.geojson: cannot read the file: No such file"):
        read_geojson(tmp_path / "nothere.geojson")
    blob = tmp_path / "blob.geojson"
    blob.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(GeoJSONError, match=r"blob\.geojson: cannot read the file"):
        read_geojson(blob)


# --- field outlines that are not boxes -----------------------------------------------------

from shapely.geometry import MultiPolygon, Polygon, box  # noqa: E402

from vinescout.errors import VinescoutError  # noqa: E402
from vinescout.world.vineyard import vineyard_in_field  # noqa: E402

HOLED_L = Polygon([(0, 0), (30, 0), (30, 15), (15, 15), (15, 30), (0, 30)], [[(4, 4), (10, 4), (10, 9.5), (4, 9.5)]])


@pytest.mark.parametrize("field", [HOLED_L, MultiPolygon([box(0, 0, 20, 20), box(25, 0, 45, 12)])],
                         ids=["holed L", "two parts"])
def test_a_field_polygon_round_trips_with_its_holes_and_parts(field: Polygon, tmp_path: Path) -> None:
    world = vineyard_in_field(field, name="real")
    obj = world_to_geojson(world)
    geom = obj["features"][0]["geometry"]
    assert geom["type"] == field.geom_type
    rings = geom["coordinates"] if geom["type"] == "Polygon" else geom["coordinates"][0]
    assert len(rings) == 1 + len(getattr(field, "interiors", []))
    shell = Polygon(rings[0])
    assert shell.exterior.is_ccw and all(not Polygon(r).exterior.is_ccw for r in rings[1:])  # RFC 7946 winding
    back = read_geojson(write_geojson(world, tmp_path / "real.geojson"))
    assert back == world and not back.is_box and back.boundary.equals(field)
    assert back.bounds == tuple(float(v) for v in field.bounds)


def test_a_clockwise_hand_drawn_field_is_read_and_normalised() -> None:
    ring = [[0, 0], [0, 10], [6, 10], [6, 4], [12, 4], [12, 0], [0, 0]]  # clockwise L
    obj = {"type": "FeatureCollection", "properties": {"frame": FRAME}, "features": [
        {"type": "Feature", "properties": {"kind": "boundary"}, "geometry": {"type": "Polygon", "coordinates": [ring]}},
        {"type": "Feature", "properties": {"kind": "post", "radius": 0.05, "height": 1.8},
         "geometry": {"type": "Point", "coordinates": [3, 8]}},
    ]}
    w = world_from_geojson(obj)
    assert w.bounds == (0.0, 0.0, 12.0, 10.0) and w.boundary.exterior.is_ccw and w.area == 6 * 10 + 6 * 4
    obj["features"][1]["geometry"]["coordinates"] = [9, 8]  # in the notch
    with pytest.raises(GeoJSONError, match=r"features\[1\] \(kind 'post'\): point \(9, 8\) lies outside the boundary"):
        world_from_geojson(obj, "a")


def test_reader_errors_are_the_projects_clear_error() -> None:
    with pytest.raises(VinescoutError):
        world_from_geojson({"type": "Feature"}, "a")
    with pytest.raises(GeoJSONError, match="not a LineString feature"):
        path_from_feature({"geometry": {"type": "Point", "coordinates": [0, 0]}})
    with pytest.raises(GeoJSONError, match=r"coordinates\[1\] x must be a finite number"):
        path_from_feature({"geometry": {"type": "LineString", "coordinates": [[0, 0], ["a", 1]]}})
