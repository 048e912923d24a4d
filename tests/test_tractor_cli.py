import csv
import hashlib
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from vinescout.cli import app
from vinescout.geometry import arc_lengths
from vinescout.world.geojson import GeoJSONError, write_geojson
from vinescout.world.vineyard import generate_vineyard

runner = CliRunner()
HOTSPOTS = [(5.0, 6.1), (33.0, 20.0), (12.5, 30.4), (20.0, 3.0), (36.0, 37.0)]


def hotspot_doc(points=HOTSPOTS, frame="local-xy-m") -> dict:
    feats = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": list(p)},
              "properties": {"count": 2 + i}} for i, p in enumerate(points)]
    props = {} if frame is None else {"frame": frame}
    return {"type": "FeatureCollection", "properties": props, "features": feats}


def write(path, doc) -> str:
    path.write_text(json.dumps(doc))
    return str(path)


def test_route_files_from_a_preset(tmp_path):
    src = write(tmp_path / "hs.geojson", hotspot_doc())
    out = tmp_path / "out"
    res = runner.invoke(app, ["tractor", "--hotspots", src, "--env", "env3", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "5 hotspots" in res.output
    geo = json.loads((out / "tractor_route.geojson").read_text())
    assert geo["properties"]["frame"] == "local-xy-m"
    lines = [f for f in geo["features"] if f["geometry"]["type"] == "LineString"]
    points = [f for f in geo["features"] if f["properties"]["kind"] == "hotspot"]
    assert len(lines) == 1 and sorted(p["properties"]["order"] for p in points) == [1, 2, 3, 4, 5]
    assert sorted(p["properties"]["feature"] for p in points) == [0, 1, 2, 3, 4]
    assert {p["properties"]["count"] for p in points} == {2, 3, 4, 5, 6}
    record = json.loads((out / "tractor.json").read_text())
    length = arc_lengths(np.array(lines[0]["geometry"]["coordinates"]))[-1]
    assert length == pytest.approx(record["summary"]["route_length_m"][0], abs=0.01)
    assert record["summary"]["tractor_hours"] == pytest.approx(record["summary"]["route_length_m"][0] / 0.2 / 3600,
                                                               abs=1e-3)
    assert record["provenance"]["vinescout"] and record["config"]["env"] == "env3"
    data = open(src, "rb").read()
    assert record["provenance"]["inputs"] == {"hotspots": {"path": src, "bytes": len(data),
                                                           "sha256": hashlib.sha256(data).hexdigest()}}
    assert [v["order"] for v in record["visits"]] == [1, 2, 3, 4, 5]
    assert (out / "tractor_route.png").read_bytes()[:4] == b"\x89PNG"


def test_route_on_a_world_file_with_two_tractors_and_a_tank(tmp_path):
    world = write_geojson(generate_vineyard("env2"), tmp_path / "field.geojson")
    pts = [(x, y) for x in (3.0, 10.0, 17.0) for y in (2.0, 9.9, 17.0)]
    src = write(tmp_path / "hs.geojson", hotspot_doc(pts))
    out = tmp_path / "out"
    res = runner.invoke(app, ["tractor", "--hotspots", src, "--world", str(world), "--tractors", "2",
                              "--capacity", "3", "--time-limit-s", "0.3", "--treatment-s", "30", "--out", str(out),
                              "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    assert s["visited"] == 9 and s["tractors"] == 2 and s["refills"] >= 9 // 3 - 2
    record = json.loads((out / "tractor.json").read_text())
    assert set(record["provenance"]["inputs"]) == {"hotspots", "world"}
    assert record["provenance"]["inputs"]["world"]["sha256"] == hashlib.sha256(world.read_bytes()).hexdigest()
    for v in range(2):
        trips = {}
        for visit in record["visits"]:
            if visit["tractor"] == v:
                trips.setdefault(visit["trip"], []).append(visit)
        assert all(len(t) <= 3 for t in trips.values())


def test_a_world_file_can_serve_as_the_hotspot_file(tmp_path):
    from vinescout.world.model import Hotspot

    w = generate_vineyard("env1").with_hotspots((Hotspot(3.0, 4.0), Hotspot(7.0, 2.2, count=3)))
    path = write_geojson(w, tmp_path / "w.geojson")
    out = tmp_path / "o"
    res = runner.invoke(app, ["tractor", "--hotspots", str(path), "--world", str(path), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["visited"] == 2


def test_no_hotspots_keeps_the_tractor_home(tmp_path):
    src = write(tmp_path / "none.geojson", hotspot_doc([]))
    res = runner.invoke(app, ["tractor", "--hotspots", src, "--env", "env1", "--out", str(tmp_path / "o"), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["tractor_hours"] == 0.0


@pytest.mark.parametrize("mutate, needles", [
    (lambda d: d["features"][2]["geometry"].update(coordinates=[1.0, "x"]), ["features[2]", "coordinates"]),
    (lambda d: d["features"][1].update(geometry={"type": "LineString", "coordinates": [[0, 0], [1, 1]]}),
     ["features[1]", "geometry must be a Point"]),
    (lambda d: d["features"][3]["properties"].update(count=0), ["features[3]", "count"]),
    (lambda d: d["properties"].pop("frame"), ["properties.frame"]),
    (lambda d: d["features"][4]["geometry"].update(coordinates=[80.0, 10.0]), ["features[4]", "outside the field"]),
    (lambda d: d.update(type="Feature"), ["FeatureCollection"]),
])
def test_bad_hotspot_geojson_exits_2_naming_file_feature_and_field(tmp_path, mutate, needles):
    doc = hotspot_doc()
    mutate(doc)
    src = write(tmp_path / "bad_hotspots.geojson", doc)
    out = tmp_path / "never"
    res = runner.invoke(app, ["tractor", "--hotspots", src, "--env", "env3", "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "error:" in res.output and "bad_hotspots.geojson" in res.output
    for needle in needles:
        assert needle in res.output
    assert not out.exists()


def test_invalid_json_and_missing_file(tmp_path):
    bad = tmp_path / "broken.geojson"
    bad.write_text("{ not json")
    res = runner.invoke(app, ["tractor", "--hotspots", str(bad), "--env", "env3", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "broken.geojson" in res.output and "not valid JSON" in res.output
    res = runner.invoke(app, ["tractor", "--hotspots", str(tmp_path / "gone.geojson"), "--env", "env3"])
    assert res.exit_code == 2 and "gone.geojson" in res.output


def test_unreachable_hotspot_fails_or_is_skipped_and_counted(tmp_path):
    from vinescout.world import VineRow, World

    rows = tuple(VineRow((2.0, y), (18.0, y), 0.5) for y in (2.0, 4.0, 6.0))
    world = write_geojson(World(bounds=(0, 0, 20, 30), rows=rows, row_spacing=2.0, name="half"), tmp_path / "f.geojson")
    src = write(tmp_path / "hs.geojson", hotspot_doc([(6.0, 3.0), (10.0, 25.0)]))
    args = ["tractor", "--hotspots", src, "--world", str(world), "--out", str(tmp_path / "o")]
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "features[1]" in res.output and "cannot reach" in res.output
    res = runner.invoke(app, args + ["--skip-unreachable"])
    assert res.exit_code == 0, res.output
    assert "1 of 2 hotspots" in res.output and "half: 1 hotspot," in res.output
    geo = json.loads((tmp_path / "o" / "tractor_route.geojson").read_text())
    assert [f["properties"]["feature"] for f in geo["features"] if f["properties"]["kind"] == "unreachable"] == [1]


@pytest.mark.parametrize("extra, needle", [
    ([], "exactly one of --world"),
    (["--env", "env3", "--world", "x.geojson"], "exactly one of --world"),
    (["--env", "env9"], "env9"),
    (["--env", "env3", "--speed", "0"], "speed"),
    (["--env", "env3", "--tractors", "0"], "tractors"),
    (["--env", "env3", "--capacity", "0"], "capacity"),
    (["--env", "env3", "--entrance", "middle"], "entrance"),
])
def test_bad_options_exit_2(tmp_path, extra, needle):
    src = write(tmp_path / "hs.geojson", hotspot_doc())
    res = runner.invoke(app, ["tractor", "--hotspots", src, "--out", str(tmp_path / "o"), *extra])
    assert res.exit_code == 2, res.output
    assert needle in res.output


def test_reproduce_tractor_writes_the_contract_files(tmp_path):
    out = tmp_path / "rep"
    res = runner.invoke(app, ["reproduce", "tractor", "--env", "env3", "--counts", "0,4,12", "--runs", "2",
                              "--time-limit-s", "0.2", "--no-progress", "--out", str(out)])
    assert res.exit_code == 0, res.output
    with open(out / "tractor.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {"n_hotspots", "run", "tractor_hours", "full_coverage_hours"} <= set(rows[0])
    assert [(int(r["n_hotspots"]), int(r["run"])) for r in rows] == [(n, k) for n in (0, 4, 12) for k in (0, 1)]
    assert all(float(r["tractor_hours"]) == 0.0 for r in rows if r["n_hotspots"] == "0")
    full = {float(r["full_coverage_hours"]) for r in rows}
    assert len(full) == 1 and 0 < float(rows[-1]["tractor_hours"]) < full.pop()
    assert (out / "tractor.png").read_bytes()[:4] == b"\x89PNG"
    md = (out / "tractor.md").read_text()
    assert "| 12 |" in md and "paper" in md
    meta = json.loads((out / "tractor.json").read_text())
    assert meta["config"]["counts"] == [0, 4, 12] and meta["seeds"]["seed"] == 0
    assert meta["provenance"]["packages"]["ortools"]
    assert "| 12 |" in res.output


def test_reproduce_tractor_same_seed_same_hotspots(tmp_path):
    args = ["reproduce", "tractor", "--env", "env2", "--counts", "6", "--runs", "2", "--no-progress"]
    a = runner.invoke(app, args + ["--out", str(tmp_path / "a")])
    b = runner.invoke(app, args + ["--out", str(tmp_path / "b")])
    assert a.exit_code == b.exit_code == 0
    col = lambda p: [r["tractor_hours"] for r in csv.DictReader(open(p / "tractor.csv"))]  # noqa: E731
    assert col(tmp_path / "a") == col(tmp_path / "b")  # 7 nodes: exact, so identical


@pytest.mark.parametrize("extra, needle", [
    (["--counts", "0,x"], "--counts"), (["--counts", ""], "--counts"), (["--runs", "0"], "runs"),
    (["--placement", "sky"], "placement"), (["--env", "env9"], "env9"), (["--speed", "-1"], "speed"),
])
def test_reproduce_tractor_bad_input_exits_2(tmp_path, extra, needle):
    res = runner.invoke(app, ["reproduce", "tractor", "--no-progress", "--out", str(tmp_path / "o"), *extra])
    assert res.exit_code == 2, res.output
    assert "error:" in res.output and needle in res.output
    assert not (tmp_path / "o").exists()


def test_a_hotspot_file_without_a_frame_is_lonlat_as_a_field_file_is(tmp_path):
    """RFC 7946: no properties.frame means WGS84 lon/lat (what a GIS exports), for hotspot
    files as for field files: projected with the file's origin or the field's, the same
    points as the file that says "wgs84"; with no origin anywhere, refused saying why;
    units 'm' with no frame, refused."""
    from vinescout.experiments.tractor import read_hotspots
    from vinescout.world.geo import parse_origin

    geo = parse_origin("45.07,7.68")
    lon, lat = geo.to_lonlat(np.array([3.0, 7.0]), np.array([4.0, 2.2]))
    lonlat = list(zip(lon.tolist(), lat.tolist()))
    said = hotspot_doc(lonlat, frame="wgs84")
    bare = hotspot_doc(lonlat, frame=None)
    a = read_hotspots(write(tmp_path / "said.geojson", said), geo)
    b = read_hotspots(write(tmp_path / "bare.geojson", bare), geo)
    assert np.allclose(a.xy, b.xy) and np.allclose(b.xy, [[3.0, 4.0], [7.0, 2.2]], atol=1e-6)
    bare["properties"]["origin"] = geo.to_dict()
    assert np.allclose(read_hotspots(write(tmp_path / "own.geojson", bare)).xy, b.xy)
    with pytest.raises(GeoJSONError, match="no top-level properties.frame, so its hotspots are WGS84"):
        read_hotspots(write(tmp_path / "nowhere.geojson", hotspot_doc(lonlat, frame=None)))
    metres = hotspot_doc(frame=None)
    metres["properties"]["units"] = "m"
    with pytest.raises(GeoJSONError, match="units 'm' but give no frame"):
        read_hotspots(write(tmp_path / "m.geojson", metres))


@pytest.mark.parametrize("kind, needles", [
    ("Hotspot", ["unknown kind 'Hotspot'", "did you mean 'hotspot'"]),
    ("true_hotspot", ["unknown kind 'true_hotspot'", '"extra": true']),
    ("hotspots", ["unknown kind 'hotspots'", "kind 'hotspot'"]),
    (5, ["unknown kind 5"]),
    ([1], ["unknown kind [1]"]),
])
def test_a_feature_of_a_kind_the_reader_does_not_take_is_refused_by_name(tmp_path, kind, needles):
    """A misspelled kind must not drop a hotspot silently: file, feature and kind named
    (a kind that is not a string is refused even on an extra)."""
    doc = hotspot_doc()
    doc["features"][2]["properties"].update(kind=kind, extra=not isinstance(kind, str))
    src = write(tmp_path / "kinds.geojson", doc)
    res = runner.invoke(app, ["tractor", "--hotspots", src, "--env", "env3", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    assert res.output.startswith(f"error: {src}: features[2]: ")
    for needle in needles:
        assert needle in res.output
    assert "boundary, row, post, barrel" in res.output  # the kinds it does take
    assert not (tmp_path / "o").exists()


def test_features_that_are_not_hotspots_are_skipped_and_counted(tmp_path):
    """World geometry and extras (a mission's truth, marked extra) are skipped on purpose,
    and said: a warning in text, a note in the JSON summary and tractor.json; a null kind
    (a GIS's empty attribute) is a hotspot like a missing one."""
    doc = hotspot_doc(HOTSPOTS[:3])
    doc["features"][1]["properties"]["kind"] = None

    def point(xy, **props):
        return {"type": "Feature", "geometry": {"type": "Point", "coordinates": list(xy)}, "properties": props}

    doc["features"] += [point((9.0, 9.0), kind="barrel"), point((5.0, 6.0), kind="true_hotspot", extra=True),
                        point((6.0, 6.0), kind="lookalike_plant", extra=True),
                        point((7.0, 6.0), kind="lookalike_plant", extra=True)]
    src = write(tmp_path / "mixed.geojson", doc)
    out = tmp_path / "o"
    res = runner.invoke(app, ["tractor", "--hotspots", src, "--env", "env3", "--out", str(out)])
    assert res.exit_code == 0, res.output
    note = f"{src}: 4 features skipped as not hotspots (1 barrel, 1 true_hotspot, 2 lookalike_plant); 3 hotspots read"
    assert f"warning: {note}" in res.output and "env3: 3 hotspots" in res.output
    assert note in json.loads((out / "tractor.json").read_text())["summary"]["notes"]
    res = runner.invoke(app, ["tractor", "--hotspots", src, "--env", "env3", "--out", str(out), "--json"])
    assert res.exit_code == 0 and json.loads(res.output)["notes"] == [note]


def test_the_route_file_feeds_the_tractor_again(tmp_path):
    """tractor_route.geojson (route, hotspots in order, the entrance marked extra) is a hotspot file."""
    src = write(tmp_path / "hs.geojson", hotspot_doc())
    first = runner.invoke(app, ["tractor", "--hotspots", src, "--env", "env3", "--out", str(tmp_path / "a"), "--json"])
    route = str(tmp_path / "a" / "tractor_route.geojson")
    again = runner.invoke(app, ["tractor", "--hotspots", route, "--env", "env3", "--out", str(tmp_path / "b"),
                                "--json"])
    assert first.exit_code == again.exit_code == 0, again.output
    a, b = json.loads(first.output), json.loads(again.output)
    assert b["visited"] == a["visited"] == 5 and b["tractor_hours"] == pytest.approx(a["tractor_hours"], abs=1e-3)
    assert b["notes"] == [f"{route}: 2 features skipped as not hotspots (1 route, 1 entrance); 5 hotspots read"]


@pytest.mark.parametrize("tractors, needles", [
    ("100000", ["--tractors", "from 1 to 100", "MAX_TRACTORS", "got 100000"]),
    ("6", ["--tractors", "6 tractors for the 5 hotspots of", "give at most 5"]),
])
def test_more_tractors_than_make_sense_are_refused_before_planning(tmp_path, tractors, needles):
    src = write(tmp_path / "hs.geojson", hotspot_doc())
    res = runner.invoke(app, ["tractor", "--hotspots", src, "--env", "env3", "--tractors", tractors,
                              "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    for needle in needles:
        assert needle in res.output
    assert "--capacity" not in res.output and "--time-limit-s" not in res.output
    if tractors == "6":
        assert src in res.output


def test_too_many_hotspots_are_refused_naming_the_file(tmp_path):
    from vinescout.planning.tractor import MAX_HOTSPOTS

    rng = np.random.default_rng(0)
    src = write(tmp_path / "many.geojson", hotspot_doc([tuple(p) for p in rng.uniform(1, 39, (MAX_HOTSPOTS + 1, 2))]))
    res = runner.invoke(app, ["tractor", "--hotspots", src, "--env", "env3", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    assert res.output.startswith(f"error: {src}: {MAX_HOTSPOTS + 1} hotspots is more than one tractor plan takes "
                                 f"({MAX_HOTSPOTS}")
    assert "max_nodes" not in res.output and "--" not in res.output.split(src)[0]


def test_reproduce_tractor_caps_the_number_of_tours(tmp_path):
    """runs x counts is checked before the first tour, naming --runs."""
    from vinescout.experiments.tractor import MAX_RUNS_TOTAL, TractorExperimentSpec

    TractorExperimentSpec(counts=(0, 1), runs=MAX_RUNS_TOTAL // 2)
    with pytest.raises(ValueError, match="MAX_RUNS_TOTAL"):
        TractorExperimentSpec(counts=(0, 1), runs=MAX_RUNS_TOTAL // 2 + 1)
    res = runner.invoke(app, ["reproduce", "tractor", "--no-progress", "--runs", "100000000",
                              "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    assert "--runs" in res.output and "1100000000 tours" in res.output and "MAX_RUNS_TOTAL" in res.output
    assert not (tmp_path / "o").exists()
