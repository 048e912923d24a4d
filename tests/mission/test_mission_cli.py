"""`vinescout mission` from the command line: the folder it writes, its config file, a
field drawn in a GIS, and the errors a careless user meets."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from vinescout.cli import app
from vinescout.detection.runtime import resolve_model
from vinescout.provenance import file_sha256
from vinescout.world.geo import parse_origin
from vinescout.world.geojson import write_geojson

from .conftest import small_field

runner = CliRunner()


@pytest.fixture(scope="module")
def field_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("field") / "small.geojson"
    write_geojson(small_field(), p)
    return p


def _run(*args):
    return runner.invoke(app, ["mission", "--workers", "1", *map(str, args)])


def test_mission_writes_its_folder_and_prints_the_numbers(tmp_path, field_file):
    out = tmp_path / "m"
    res = _run("--world", field_file, "--hotspots", 2, "--seed", 3, "--out", out, "--json")
    assert res.exit_code == 0, res.output
    printed = json.loads(res.stdout)
    saved = json.loads((out / "report.json").read_text())
    assert printed["hotspots_true"] == saved["report"]["hotspots_true"] == 2
    assert saved["seed"] == 3 and saved["config"]["pests"]["hotspots"] == 2
    assert saved["provenance"]["inputs"]["world"]["sha256"]
    assert (out / "mission.png").read_bytes()[:4] == b"\x89PNG"


def test_a_toml_file_sets_the_rest_and_the_options_win(tmp_path, field_file):
    cfg = tmp_path / "m.toml"
    cfg.write_text('[mission]\nseed = 5\nreflights = 0\n[pests]\nhotspots = 3\nlookalike_plants = 0\n'
                   '[detection]\nempty_frames = 2\n[[camera]]\nname = "left"\nyaw_deg = 90.0\nhfov_deg = 4.9\n')
    out = tmp_path / "m"
    res = _run("--world", field_file, "--config", cfg, "--hotspots", 1, "--out", out, "--json")
    assert res.exit_code == 0, res.output
    saved = json.loads((out / "report.json").read_text())
    assert saved["seed"] == 5 and saved["config"]["reflights"] == 0
    assert saved["config"]["pests"] == {**saved["config"]["pests"], "hotspots": 1, "lookalike_plants": 0}
    assert [c["name"] for c in saved["config"]["rig"]] == ["left"]
    assert saved["report"]["frames"]["frames_empty_sampled"] == 2 * saved["report"]["sorties"]
    inputs = saved["provenance"]["inputs"]  # every file the run read, by content: field, config and detector
    assert sorted(inputs) == ["config", "model", "world"]
    model = resolve_model(saved["config"]["detection"]["model"])
    assert inputs["config"]["sha256"] == file_sha256(cfg) and inputs["model"]["sha256"] == file_sha256(model)


@pytest.mark.parametrize("toml, match", [
    ("[pests]\nhotspot = 3\n", r"\[pests\]: unknown key\(s\) hotspot"),
    ("[mision]\nseed = 1\n", r"unknown section\(s\) mision"),
    ("[mission]\nseed = -2\n", "seed must be a whole number"),
    ("[episode]\nbattery_s = 'long'\n", r"\[episode\]"),
    ("[[camera]]\nhfov_deg = 200.0\n", "hfov_deg"),
    ("[mission]\nspecies_vote = 1.5\n", "species_vote must be a share from 0 to 1"),
    ("seed = [1,\n", "not valid TOML"),
])
def test_bad_config_files_name_file_section_and_key(tmp_path, field_file, toml, match):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    res = _run("--world", field_file, "--config", cfg, "--out", tmp_path / "o")
    assert res.exit_code == 2, res.output
    assert "error:" in res.output and str(cfg) in res.output
    assert __import__("re").search(match, res.output), res.output
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


@pytest.mark.parametrize("args, match", [
    (["--drones", "0"], "--drones"),
    (["--hotspots", "-3"], "--hotspots"),
    (["--origin", "95,7"], "lat"),
    (["--origin", "45.0"], "LAT,LON"),
    (["--planner", "Z"], "unknown planner"),
    (["--barrels", "nan"], "--barrels"),
    (["--model", "/nonexistent/model.onnx"], "model.onnx"),
])
def test_bad_options_end_in_one_error_line(tmp_path, field_file, args, match):
    res = _run("--world", field_file, *args, "--out", tmp_path / "o")
    assert res.exit_code == 2, res.output
    assert match in res.output and "Traceback" not in res.output


def test_a_field_drawn_in_wgs84_is_planted_flown_and_comes_back_on_the_map(tmp_path):
    frame = parse_origin("45.07,7.68")
    x = np.array([0.0, 36.0, 36.0, 0.0, 0.0])
    y = np.array([0.0, 0.0, 22.0, 22.0, 0.0])
    lon, lat = frame.to_lonlat(x, y)
    qgis = {"type": "FeatureCollection", "name": "vigna",
            "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}},
            "features": [{"type": "Feature", "properties": {"id": 1},
                          "geometry": {"type": "Polygon", "coordinates": [np.column_stack([lon, lat]).tolist()]}}]}
    src = tmp_path / "vigna.geojson"
    src.write_text(json.dumps(qgis))
    out = tmp_path / "m"
    res = _run("--world", src, "--hotspots", 1, "--out", out)
    assert res.exit_code == 0, res.output
    assert "planted" in res.output and "warning:" in res.output
    paths = json.loads((out / "drone_paths.geojson").read_text())
    assert paths["properties"]["frame"] == "wgs84"
    pts = np.array([c for f in paths["features"] for c in f["geometry"]["coordinates"]])
    inside = (pts[:, 0] >= lon.min() - 1e-5) & (pts[:, 0] <= lon.max() + 1e-5) & \
             (pts[:, 1] >= lat.min() - 1e-5) & (pts[:, 1] <= lat.max() + 1e-5)
    assert inside.all()  # every flown point lies on the field as drawn


def test_the_tractor_command_replans_a_missions_wgs84_hotspots(tmp_path):
    """The files a mission writes for a geographic field feed `vinescout tractor` as they are."""
    out = tmp_path / "m"
    field = tmp_path / "field.geojson"
    write_geojson(small_field(), field)
    cfg = tmp_path / "band.toml"
    cfg.write_text("[pests]\nmin_height_m = 0.97\nmax_height_m = 1.03\n")  # where the cameras look
    res = _run("--world", field, "--origin", "45.07,7.68", "--hotspots", 3, "--config", cfg, "--out", out)
    assert res.exit_code == 0, res.output
    rep = json.loads((out / "report.json").read_text())["report"]
    assert rep["hotspots_reported"] >= 2
    t = runner.invoke(app, ["tractor", "--hotspots", str(out / "hotspots.geojson"), "--world",
                            str(out / "world.geojson"), "--out", str(tmp_path / "t"), "--json"])
    assert t.exit_code == 0, t.output
    s = json.loads(t.stdout)
    assert s["visited"] == rep["hotspots_reported"]
    assert s["tractor_hours"] == pytest.approx(rep["tractor_hours"], abs=2e-4)
    route = json.loads((tmp_path / "t" / "tractor_route.geojson").read_text())
    assert route["properties"]["frame"] == "wgs84"


def test_a_given_field_keeps_its_barrels_unless_told(tmp_path):
    from vinescout.world.barrels import place_barrels

    world = small_field()
    from vinescout.mission.areas import split_areas

    wps = __import__("numpy").vstack([a.plan.waypoints[:, :2] for a in split_areas(world)])
    with_barrels = place_barrels(world, 1.0, wps, __import__("numpy").random.default_rng(0))
    src = tmp_path / "f.geojson"
    write_geojson(with_barrels, src)
    res = _run("--world", src, "--hotspots", 0, "--out", tmp_path / "a", "--json")
    assert res.exit_code == 0, res.output
    rep = json.loads((tmp_path / "a" / "report.json").read_text())["report"]
    assert rep["barrels"] == len(with_barrels.barrels)
    assert sum(a["barrels"] for a in rep["per_area"]) + rep["barrels_outside_areas"] == rep["barrels"]
    if rep["barrels_outside_areas"]:
        assert any("outside every area" in w for w in rep["warnings"])
    res = _run("--world", src, "--hotspots", 0, "--barrels", 5, "--out", tmp_path / "b", "--json")
    per_area = json.loads((tmp_path / "b" / "report.json").read_text())["report"]["per_area"]
    assert sum(a["barrels"] for a in per_area) > len(with_barrels.barrels)


def test_the_built_in_field_gets_two_percent_barrels_and_a_file_keeps_its_own(tmp_path):
    from vinescout.mission.run import MissionConfig, prepare_mission

    cfg, world, _ = prepare_mission(MissionConfig(), None, "45.07,7.68")
    assert cfg.barrel_percent == 2.0 and world.meta["geo"]["lat0"] == 45.07 and len(world.rows) == 325
    src = tmp_path / "f.geojson"
    write_geojson(small_field(), src)
    cfg, world, _ = prepare_mission(MissionConfig(), str(src))
    assert cfg.barrel_percent == 0.0
    cfg, _, _ = prepare_mission(MissionConfig(barrel_percent=5.0), str(src))
    assert cfg.barrel_percent == 5.0


@pytest.mark.parametrize("text, words", [
    ("[tractor]\nspeed = 0\n", ["[tractor]: ", "speed must be a positive number of m/s, got 0"]),
    ("[tractor]\ntractors = 100000\n", ["[tractor]: ", "tractors must be a whole number from 1 to 100"]),
    ('[tractor]\nentrance = "middle"\n', ["[tractor]: ", "entrance must be one of sw, se, nw, ne"]),
    ("[mission]\nmin_detections = 0\n", ["min_detections must be a whole number >= 1, got 0"]),
])
def test_a_bad_setting_in_the_file_is_refused_when_it_is_read(tmp_path, text, words):
    """Every section is checked as the file is read, naming it, so nothing flies first."""
    from vinescout.mission.config import ConfigFileError, load_config

    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    with pytest.raises(ConfigFileError) as e:
        load_config(cfg)
    assert str(e.value).startswith(f"{cfg}: ")
    for w in words:
        assert w in str(e.value)


def test_with_nothing_to_find_the_summary_says_so_instead_of_a_perfect_recall(field_file, tmp_path):
    res = _run("--world", field_file, "--hotspots", 0, "--out", tmp_path / "z")
    assert res.exit_code == 0, res.output
    assert "0 true, 0 found (recall n/a: none to find)" in res.output


@pytest.mark.parametrize("args, words", [
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "give one of the two"),
    (["--scheduler", " "], "empty address"),
])
def test_executor_options_are_refused_before_the_field_is_read(tmp_path, field_file, monkeypatch, args, words):
    from vinescout.mission import run

    def read(*a, **k):
        raise AssertionError("the field was read before the executor options were checked")

    monkeypatch.setattr(run, "prepare_mission", read)
    res = _run("--world", field_file, *args, "--out", tmp_path / "o")
    assert res.exit_code == 2, res.output
    assert words in res.output and "Traceback" not in res.output


def test_a_config_asking_more_aisles_per_pass_than_any_block_has_is_refused_before_flying(tmp_path, field_file):
    cfg = tmp_path / "wide.toml"
    cfg.write_text("[coverage]\naisles_per_pass = 50\n")
    res = _run("--world", field_file, "--config", cfg, "--out", tmp_path / "o")
    assert res.exit_code == 2, res.output
    assert "aisles_per_pass 50 is more than the aisles of any block" in res.output and "give 1 to" in res.output
    assert "Traceback" not in res.output
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())
