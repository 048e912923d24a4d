"""Bad input to the world library, as a careless or hostile user gives it.

Each case is a malformed GeoJSON file (built in ``tmp_path``) or a bad value, passed
through the library (``read_geojson``, ``plan_coverage``, ``place_barrels``, ...), with
the project's error class it must raise and the words its message must contain (the
file, the feature index, the field). Then property tests: whatever the reader is given,
it returns a world or raises ``GeoJSONError``, never anything else.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon, Polygon, box

import vinescout.io
from vinescout.errors import VinescoutError
from vinescout.planning import coverage
from vinescout.planning.coverage import CoverageError, CoverageSpec, plan_coverage
from vinescout.world import geojson
from vinescout.world.barrels import BarrelPlacementError, place_barrels
from vinescout.world.geojson import GeoJSONError, parse_geojson, read_geojson, world_to_geojson
from vinescout.world.model import BARREL_HEIGHT, BARREL_RADIUS, Circle, Hotspot, VineRow, World, WorldError
from vinescout.world.raster import GridTooLargeError, rasterize, world_grid
from vinescout.world.vineyard import VineyardSpec, generate_vineyard, vineyard_in_field

BASE_WORLD = generate_vineyard(VineyardSpec(width=12.0, height=9.0, headland=1.5, name="plot")).with_barrels(
    (Circle(6.0, 4.5, BARREL_RADIUS, BARREL_HEIGHT),)).with_hotspots((Hotspot(3.0, 3.0),))
BASE = world_to_geojson(BASE_WORLD)
HOLED = Polygon([(0, 0), (12, 0), (12, 9), (0, 9)], [[(4, 3), (8, 3), (8, 6), (4, 6)]])  # cuts the middle row
BETWEEN_ROWS = Polygon([(0, 0), (12, 0), (12, 9), (0, 9)], [[(5, 5), (7, 5), (7, 6.6), (5, 6.6)]])


def kind_index(doc: dict, kind: str) -> int:
    return next(i for i, f in enumerate(doc["features"]) if f["properties"].get("kind") == kind)


def edit(change: Callable[[dict], Any]) -> Callable[[], tuple[str, int | None]]:
    """A document: the base one changed by ``change``, which returns the feature index it touched."""
    def build() -> tuple[Any, int | None]:
        doc = copy.deepcopy(BASE)
        return doc, change(doc)
    return build


def set_geometry(kind: str, coords: Any, gtype: str | None = None) -> Callable[[dict], int]:
    def change(doc: dict) -> int:
        i = kind_index(doc, kind)
        doc["features"][i]["geometry"]["coordinates"] = coords
        if gtype:
            doc["features"][i]["geometry"]["type"] = gtype
        return i
    return change


def set_property(kind: str, name: str, value: Any) -> Callable[[dict], int]:
    def change(doc: dict) -> int:
        i = kind_index(doc, kind)
        doc["features"][i]["properties"][name] = value
        return i
    return change


def with_field(field: Polygon, then: Callable[[dict], int] | None = None) -> Callable[[dict], int]:
    """Replace the boundary by ``field`` (its rings), then apply ``then``."""
    def change(doc: dict) -> int:
        i = kind_index(doc, "boundary")
        doc["features"][i]["geometry"]["coordinates"] = [[list(p) for p in r.coords]
                                                         for r in (field.exterior, *field.interiors)]
        return then(doc) if then else i
    return change


def many_barrels(n: int) -> Callable[[dict], int]:
    def change(doc: dict) -> int:
        b = doc["features"][kind_index(doc, "barrel")]
        doc["features"] += [copy.deepcopy(b) for _ in range(n)]
        return len(doc["features"]) - 1
    return change


def deep(n: int) -> Any:
    v: Any = 1
    for _ in range(n):
        v = [v]
    return v


# (builder of the document: an object, or raw text; the words its message must hold)
DOCS: dict[str, tuple[Callable[[], tuple[Any, int | None]], list[str]]] = {
    "1e308 coordinate": (edit(set_geometry("post", [1e308, 2.0])),
                         ["(kind 'post')", "coordinates x", "beyond MAX_COORDINATE"]),
    "1e308 boundary": (edit(set_geometry("boundary", [[[0, 0], [1e308, 0], [1e308, 9], [0, 9], [0, 0]]])),
                       ["(kind 'boundary')", "coordinates[0][1] x", "MAX_COORDINATE"]),
    "integer past the float range": (edit(set_geometry("hotspot", [10**400, 1.0])),
                                     ["(kind 'hotspot')", "coordinates x must be a finite number"]),
    "huge canopy width": (edit(set_property("row", "canopy_width", 1e300)),
                          ["(kind 'row')", "'canopy_width'", "MAX_COORDINATE"]),
    "string radius": (edit(set_property("barrel", "radius", "big")), ["(kind 'barrel')", "'radius'", "'big'"]),
    "boolean height": (edit(set_property("post", "height", True)), ["(kind 'post')", "'height'", "True"]),
    "bow-tie boundary": (edit(set_geometry("boundary", [[[0, 0], [12, 9], [12, 0], [0, 9], [0, 0]]])),
                         ["(kind 'boundary')", "coordinates", "not a valid polygon", "Self-intersection"]),
    "hole outside the shell": (edit(set_geometry("boundary", [[[0, 0], [12, 0], [12, 9], [0, 9], [0, 0]],
                                                              [[20, 20], [21, 20], [21, 21], [20, 20]]])),
                               ["(kind 'boundary')", "not a valid polygon", "Hole lies outside shell"]),
    "ring of three positions": (edit(set_geometry("boundary", [[[0, 0], [12, 0], [0, 0]]])),
                                ["(kind 'boundary')", "coordinates[0]", ">= 4 positions", "got 3"]),
    "no rings": (edit(set_geometry("boundary", [])), ["(kind 'boundary')", "non-empty array of linear rings"]),
    "flat boundary": (edit(set_geometry("boundary", [[[0, 0], [12, 0], [6, 0], [0, 0]]])),
                      ["(kind 'boundary')", "positive area"]),
    "boundary as a line": (edit(set_geometry("boundary", [[0, 0], [12, 9]], "LineString")),
                           ["(kind 'boundary')", "geometry must be a Polygon or MultiPolygon", "'LineString'"]),
    "overlapping multipolygon": (
        edit(set_geometry("boundary", [[[[0, 0], [8, 0], [8, 9], [0, 9], [0, 0]]],
                                       [[[4, 0], [12, 0], [12, 9], [4, 9], [4, 0]]]], "MultiPolygon")),
        ["(kind 'boundary')", "not a valid field"]),
    "row across a hole": (edit(with_field(HOLED, lambda d: kind_index(d, "row") + 1)),
                          ["(kind 'row')", "trunk line", "leaves the boundary", "hole"]),
    "barrel in a hole": (edit(with_field(BETWEEN_ROWS, set_geometry("barrel", [6.0, 5.8]))),
                         ["(kind 'barrel')", "point (6, 5.8) lies outside the boundary", "holes excluded"]),
    "null geometry": (edit(lambda d: d["features"][kind_index(d, "row")].update(geometry=None) or kind_index(d, "row")),
                      ["(kind 'row')", "'geometry' must be an object, got null"]),
    "deep kind": (edit(set_property("post", "kind", deep(50))), ["property 'kind' must be a string, got array"]),
    "deep meta": (edit(lambda d: d["properties"].update(meta={"a": deep(200)})),
                  ["properties.meta", "MAX_DEPTH"]),
    "deep extra": (edit(lambda d: d["features"].append({"type": "Feature", "geometry": None,
                                                        "properties": {"kind": "path", "x": deep(200)}})
                        or len(d["features"]) - 1), ["MAX_DEPTH"]),
    "name as a number": (edit(lambda d: d["properties"].update(name=7)), ["properties.name must be a string"]),
    "row spacing as text": (edit(lambda d: d["properties"].update(row_spacing="2.8")), ["properties.row_spacing"]),
    "NaN in memory": (edit(set_geometry("post", [math.nan, 1.0])), ["(kind 'post')", "finite number, got nan"]),
    "infinite property in memory": (edit(set_property("barrel", "height", math.inf)), ["'height'", "inf"]),
}

TEXTS: dict[str, tuple[Callable[[], str], list[str]]] = {
    "NaN literal": (lambda: json.dumps(BASE).replace('"height": 1.2', '"height": NaN', 1),
                    ["not valid JSON", "NaN is not a JSON number"]),
    "Infinity literal": (lambda: json.dumps(BASE).replace('"height": 1.2', '"height": -Infinity', 1),
                         ["not valid JSON", "-Infinity is not a JSON number"]),
    "1e400": (lambda: json.dumps(BASE).replace('"height": 1.2', '"height": 1e400', 1), ["overflows", "1e400"]),
    "100000-deep JSON": (lambda: "[" * 100_000 + "]" * 100_000, ["nested too deeply"]),
    "100000-deep inside a feature": (
        lambda: json.dumps(BASE)[:-1] + ', "x": ' + "[" * 100_000 + "]" * 100_000 + "}", ["nested too deeply"]),
    "5000-digit integer": (lambda: json.dumps(BASE).replace('"version": 1', '"version": ' + "9" * 5000, 1),
                           ["not valid JSON"]),
    "truncated": (lambda: json.dumps(BASE)[:200], ["not valid JSON"]),
    "empty file": (lambda: "", ["not valid JSON"]),
    "a number": (lambda: "3", ["top level must be a JSON object"]),
}


@pytest.mark.parametrize("case", sorted(DOCS))
def test_malformed_document_names_file_feature_and_field(case: str, tmp_path: Path) -> None:
    build, words = DOCS[case]
    doc, index = build()
    path = tmp_path / "field.geojson"
    try:
        path.write_text(json.dumps(doc, allow_nan=False), encoding="utf-8")
        read: Callable[[], Any] = lambda: read_geojson(path)  # noqa: E731
        where = "field.geojson"
    except ValueError:  # NaN or infinity: JSON cannot hold it, so only an in-memory object can
        read = lambda: parse_geojson(doc, "memory.geojson")  # noqa: E731
        where = "memory.geojson"
    with pytest.raises(GeoJSONError) as info:
        read()
    msg = str(info.value)
    assert isinstance(info.value, VinescoutError)
    assert where in msg, msg
    if index is not None and case not in ("deep meta", "row spacing as text", "name as a number"):
        assert f"features[{index}]" in msg, msg
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("case", sorted(TEXTS))
def test_malformed_text_names_the_file(case: str, tmp_path: Path) -> None:
    make, words = TEXTS[case]
    path = tmp_path / "broken.geojson"
    path.write_text(make(), encoding="utf-8")
    with pytest.raises(GeoJSONError) as info:
        read_geojson(path)
    msg = str(info.value)
    assert "broken.geojson" in msg and "Traceback" not in msg, msg
    for w in words:
        assert w in msg, msg


def test_file_limits_are_named_with_how_to_raise_them(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    doc, _ = edit(many_barrels(6))()
    path = tmp_path / "barrels.geojson"
    path.write_text(json.dumps(doc), encoding="utf-8")
    monkeypatch.setattr(geojson, "MAX_BARRELS", 5)
    sixth = [i for i, f in enumerate(doc["features"]) if f["properties"]["kind"] == "barrel"][5]
    with pytest.raises(GeoJSONError, match=rf"barrels\.geojson: features\[{sixth}\] \(kind 'barrel'\): "
                                           r"more than MAX_BARRELS \(5\).*vinescout\.world\.geojson\.MAX_BARRELS"):
        read_geojson(path)
    monkeypatch.setattr(geojson, "MAX_FILE_BYTES", 1000)
    with pytest.raises(GeoJSONError, match=r"barrels\.geojson: the file is larger than MAX_FILE_BYTES \(1,000 bytes\)"):
        read_geojson(path)


def test_the_reader_never_asks_for_more_than_the_limit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A device or a pipe has no size to check first: the read itself must be bounded."""
    asked: list[int] = []

    class Endless:
        def __enter__(self) -> "Endless":
            return self

        def __exit__(self, *exc: object) -> None:
            return None

        def read(self, n: int = -1) -> bytes:
            asked.append(n)
            assert n is not None and n >= 0, "unbounded read"
            return b" " * n

    monkeypatch.setattr(geojson, "MAX_FILE_BYTES", 1000)
    monkeypatch.setattr(vinescout.io, "open", lambda *a, **k: Endless(), raising=False)  # the one reader
    with pytest.raises(GeoJSONError, match=r"endless\.geojson: the file is larger than MAX_FILE_BYTES"):
        read_geojson(tmp_path / "endless.geojson")
    assert asked == [1001]


def test_unreadable_paths_are_named(tmp_path: Path) -> None:
    with pytest.raises(GeoJSONError, match=r"cannot read the file: Is a directory"):
        read_geojson(tmp_path)
    bad = tmp_path / "latin1.geojson"
    bad.write_bytes(b'{"type": "Feature\xe9"}')
    with pytest.raises(GeoJSONError, match=r"latin1\.geojson: cannot read the file: not UTF-8"):
        read_geojson(bad)


# --- values through the library -------------------------------------------------------------


def tiny_field() -> World:
    """A 0.5 m field holding one short row (the case that gave an IndexError)."""
    return World((0.0, 0.0, 0.5, 0.5), rows=(VineRow((0.1, 0.25), (0.4, 0.25), 0.1),), row_spacing=0.3, name="tiny")


def five_km() -> World:
    return World((0.0, 0.0, 5000.0, 5000.0), rows=(VineRow((10.0, 10.0), (4990.0, 10.0), 0.6),), name="five-km")


def covered_field() -> World:
    """One row whose canopy covers its only aisle."""
    return World((0.0, 0.0, 10.0, 10.0), rows=(VineRow((1.0, 5.0), (9.0, 5.0), 9.0),), name="canopy")


def post_everywhere() -> World:
    w = generate_vineyard("env1")
    return World(w.bounds, rows=w.rows, posts=(Circle(5.0, 5.0, 20.0, 2.0),), name="post")


def two_parts() -> World:
    return vineyard_in_field(MultiPolygon([box(0, 0, 20, 20), box(30, 0, 50, 20)]), name="two")


def env1_wps() -> np.ndarray:
    return plan_coverage(generate_vineyard("env1")).waypoints[:, :2]


def holed_barrels() -> World:
    return vineyard_in_field(Polygon([(0, 0), (20, 0), (20, 20), (0, 20)], [[(8, 8), (12, 8), (12, 12), (8, 12)]]))


# (call, error class, words)
VALUES: dict[str, tuple[Callable[[], Any], type[Exception], list[str]]] = {
    "0.5 m field": (lambda: plan_coverage(tiny_field()), CoverageError, ["'tiny'", "boundary_margin", "too small"]),
    "0.5 m block": (lambda: generate_vineyard(VineyardSpec(width=0.5, height=0.5, headland=0.1)), WorldError,
                    ["holds no row"]),
    "1e308 bounds": (lambda: World((0.0, 0.0, 1e308, 1e308)), WorldError, ["World.bounds[2]", "MAX_COORDINATE"]),
    "NaN bounds": (lambda: World((0.0, math.nan, 1.0, 1.0)), WorldError, ["World.bounds[1]", "finite"]),
    "NaN row start": (lambda: VineRow((math.nan, 0.0), (1.0, 0.0), 0.5), WorldError, ["VineRow.start x", "nan"]),
    "infinite post radius": (lambda: Circle(1.0, 1.0, math.inf, 1.0), WorldError, ["Circle.radius"]),
    "negative row spacing": (lambda: World((0, 0, 1, 1), row_spacing=-1.0), WorldError, ["World.row_spacing"]),
    "infinite block width": (lambda: VineyardSpec(width=math.inf), WorldError, ["invalid width"]),
    "NaN headland": (lambda: VineyardSpec(headland=math.nan), WorldError, ["invalid headland"]),
    "headland of a 0.5 m block": (lambda: VineyardSpec(width=0.5), WorldError,
                                  ["VineyardSpec 'vineyard': invalid headland = 2", "less than width/2 = 0.25 m"]),
    "row spacing inside the canopy": (lambda: VineyardSpec(row_spacing=1e-6), WorldError,
                                      ["invalid row_spacing = 1e-06", "must exceed canopy_width = 0.6 m"]),
    "5 km block": (lambda: generate_vineyard(VineyardSpec(width=5000.0, height=5000.0)), WorldError,
                   ["MAX_OBJECTS", "vinescout.world.vineyard.MAX_OBJECTS"]),
    "5 km raster": (lambda: rasterize(five_km()), GridTooLargeError,
                    ["50000 x 50000", "MAX_RASTER_CELLS", "vinescout.world.raster.MAX_RASTER_CELLS", "GiB"]),
    "5 km coverage": (lambda: plan_coverage(five_km()), GridTooLargeError, ["'five-km'", "MAX_RASTER_CELLS"]),
    "zero cell": (lambda: world_grid(generate_vineyard("env1"), cell=0.0), WorldError, ["cell", "> 0"]),
    "subnormal cell": (lambda: world_grid(generate_vineyard("env1"), cell=1e-320), GridTooLargeError,
                       ["'env1'", "MAX_RASTER_CELLS", "coarser cell"]),
    "barrels on a 1 mm grid": (lambda: place_barrels(generate_vineyard("env1"), 1.0, env1_wps(),
                                                     np.random.default_rng(0), cell=0.001),
                               GridTooLargeError, ["10000 x 10000", "MAX_RASTER_CELLS"]),
    "canopy covers the aisle": (lambda: plan_coverage(covered_field()), CoverageError,
                                ["'canopy'", "aisle 0 runs under the canopies of rows 0", "cover the aisles"]),
    "a post covers everything": (lambda: plan_coverage(post_everywhere()), CoverageError, ["cover the aisles"]),
    "canopies touch": (lambda: plan_coverage(World((-2.0, -1.0, 12.0, 8.0), rows=tuple(
        VineRow((0.0, y), (10.0, y), 2.7) for y in (1.0, 3.8)))), CoverageError, ["between their canopies"]),
    "field in two parts": (lambda: plan_coverage(two_parts()), CoverageError, ["'two'", "2 separate parts"]),
    "boundary margin too wide": (lambda: plan_coverage(generate_vineyard("env1"), CoverageSpec(boundary_margin=6.0)),
                                 CoverageError, ["boundary_margin", "too small"]),
    "NaN speed": (lambda: CoverageSpec(speed=math.nan), CoverageError, ["speed", "finite"]),
    "fractional aisles per pass": (lambda: CoverageSpec(aisles_per_pass=2.5), CoverageError,
                                   ["aisles_per_pass", "integer"]),
    "negative safety cells": (lambda: CoverageSpec(safety_cells=-1), CoverageError, ["safety_cells"]),
    "NaN start": (lambda: plan_coverage(generate_vineyard("env1"), start_xy=(math.nan, 0.0)), CoverageError,
                  ["start_xy", "finite"]),
    "zero-length row": (lambda: plan_coverage(World((0, 0, 10, 10), rows=(VineRow((1, 5), (1, 5), 0.5),))),
                        CoverageError, ["rows[0]", "zero length"]),
    "NaN barrel count": (lambda: place_barrels(generate_vineyard("env1"), None, env1_wps(), np.random.default_rng(0),
                                               count=math.nan), BarrelPlacementError, ["count", "integer"]),
    "NaN percent": (lambda: place_barrels(generate_vineyard("env1"), math.nan, env1_wps(), np.random.default_rng(0)),
                    BarrelPlacementError, ["percent"]),
    "infinite barrel radius": (lambda: place_barrels(generate_vineyard("env1"), 1.0, env1_wps(),
                                                     np.random.default_rng(0), radius=math.inf),
                               BarrelPlacementError, ["radius", "finite"]),
    "NaN clearance": (lambda: place_barrels(generate_vineyard("env1"), 1.0, env1_wps(), np.random.default_rng(0),
                                            clearance=math.nan), BarrelPlacementError, ["clearance"]),
    "waypoint in a hole": (lambda: place_barrels(holed_barrels(), 1.0, np.array([[2.0, 1.0], [10.0, 10.0]]),
                                                 np.random.default_rng(0)),
                           BarrelPlacementError, ["waypoint 1", "outside the field polygon", "hole"]),
    "invalid boundary": (lambda: World((0, 0, 12, 9), boundary=Polygon([(0, 0), (12, 9), (12, 0), (0, 9)])),
                         WorldError, ["World.boundary", "not a valid polygon"]),
    "boundary off its bounds": (lambda: World((0, 0, 20, 20), boundary=box(0, 0, 10, 10)), WorldError,
                                ["World.boundary", "bounding box"]),
}


@pytest.mark.parametrize("case", sorted(VALUES))
def test_bad_value_raises_the_projects_clear_error(case: str) -> None:
    call, cls, words = VALUES[case]
    with pytest.raises(cls) as info:
        call()
    assert isinstance(info.value, VinescoutError) and isinstance(info.value, ValueError)
    msg = str(info.value)
    for w in words:
        assert w in msg, msg


def test_waypoint_and_path_limits_are_refused_before_allocating(monkeypatch: pytest.MonkeyPatch) -> None:
    world = generate_vineyard("env1")
    monkeypatch.setattr(coverage, "MAX_WAYPOINTS", 5)
    with pytest.raises(CoverageError, match=r"gives \d+ waypoints, more than MAX_WAYPOINTS \(5\).*"
                                            r"vinescout\.planning\.coverage\.MAX_WAYPOINTS"):
        plan_coverage(world)
    monkeypatch.setattr(coverage, "MAX_WAYPOINTS", 1_000_000)
    monkeypatch.setattr(coverage, "MAX_PATH_POINTS", 100)
    with pytest.raises(CoverageError, match=r"MAX_PATH_POINTS \(100\).*vinescout\.planning\.coverage\.MAX_PATH_POINTS"):
        plan_coverage(world)


# --- property tests: the reader's only failure is GeoJSONError ------------------------------

JSON_SCALARS = st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats(allow_nan=False,
                                                                                      allow_infinity=False) | st.text(max_size=8)
JSON_VALUES = st.recursive(JSON_SCALARS, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=6), inner, max_size=4), max_leaves=12)
IN_MEMORY = JSON_VALUES | st.floats() | st.integers()  # memory may hold NaN, inf and huge integers


def paths_of(o: Any, prefix: tuple = ()) -> list[tuple]:
    """Every place in a JSON document, as a key path."""
    out = [prefix]
    if isinstance(o, dict):
        for k, v in o.items():
            out += paths_of(v, prefix + (k,))
    elif isinstance(o, list):
        for k, v in enumerate(o):
            out += paths_of(v, prefix + (k,))
    return out


FUZZ_WORLD = World((0.0, 0.0, 6.0, 4.0), rows=(VineRow((1.0, 2.0), (5.0, 2.0), 0.5),),
                   posts=(Circle(1.0, 2.0, 0.05, 1.8),), barrels=(Circle(3.0, 1.0, BARREL_RADIUS, BARREL_HEIGHT),),
                   hotspots=(Hotspot(3.0, 3.0, 2, "x"),), meta={"a": [1]})
FUZZ = world_to_geojson(FUZZ_WORLD, [{"type": "Feature", "geometry": None, "properties": {"kind": "note"}}])
FUZZ_PATHS = paths_of(FUZZ)
"""Every place of a small world file: each is replaced by random values in turn."""


def replaced(doc: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    doc = copy.deepcopy(doc)
    at = doc
    for k in path[:-1]:
        at = at[k]
    at[path[-1]] = value
    return doc


def read_or_clear_error(obj: Any) -> str:
    """'world' when the document reads as one, else the GeoJSONError's message (any other
    exception propagates and fails the test)."""
    try:
        world, extras = parse_geojson(obj, "fuzz.geojson")
    except GeoJSONError as e:
        return str(e)
    assert isinstance(world, World) and isinstance(extras, list)
    return "world"


@pytest.mark.parametrize("path", FUZZ_PATHS, ids=lambda p: "/".join(map(str, p)) or "root")
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                HealthCheck.function_scoped_fixture])
@given(value=IN_MEMORY)
def test_any_value_anywhere_in_a_world_gives_a_world_or_geojson_error(path: tuple, value: Any) -> None:
    outcome = read_or_clear_error(replaced(FUZZ, path, value))
    assert outcome == "world" or outcome.startswith("fuzz.geojson"), outcome


@settings(max_examples=40, deadline=None)
@given(doc=JSON_VALUES)
def test_arbitrary_json_gives_geojson_error(doc: Any) -> None:
    outcome = read_or_clear_error(doc)
    assert outcome == "world" or outcome.startswith("fuzz.geojson"), outcome


@settings(max_examples=40, deadline=None)
@given(data=st.binary(max_size=64) | st.text(max_size=64).map(str.encode))
def test_arbitrary_bytes_give_geojson_error(data: bytes, tmp_path_factory: pytest.TempPathFactory) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "fuzz.geojson"
    path.write_bytes(data)
    with pytest.raises(GeoJSONError, match="fuzz.geojson"):
        read_geojson(path)


@settings(max_examples=30, deadline=None)
@given(cut=st.integers(0, len(json.dumps(BASE)) - 1), junk=st.text(max_size=4))
def test_cut_or_spliced_files_give_geojson_error(cut: int, junk: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    text = json.dumps(BASE)
    path = tmp_path_factory.mktemp("fuzz") / "fuzz.geojson"
    path.write_text(text[:cut] + junk + text[cut + 1:], encoding="utf-8")
    try:
        read_geojson(path)
    except GeoJSONError as e:
        assert "fuzz.geojson" in str(e)
