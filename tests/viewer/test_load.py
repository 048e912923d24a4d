"""A broken or partial folder ends as one clear error naming the file, never a blank page."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from vinescout.cli import app
from vinescout.errors import VinescoutError
from vinescout.viewer import ViewerInputError, build_page, load_folder
from vinescout.viewer.load import MISSION_FILES

from .conftest import copy_folder

runner = CliRunner()


@pytest.fixture
def broken(tmp_path, mission_folder):
    return copy_folder(mission_folder, tmp_path / "m")


def _error(folder) -> str:
    with pytest.raises(ViewerInputError) as e:
        build_page(folder)
    assert not (folder / "index.html").exists(), "a page was written for a folder that was refused"
    return str(e.value)


def test_the_error_is_the_projects_bad_input_error():
    assert issubclass(ViewerInputError, VinescoutError)


def test_a_whole_mission_folder_loads_with_every_part(mission_folder):
    data = load_folder(mission_folder)
    assert data.kind == "mission" and data.frame is None
    assert len(data.sorties) == data.numbers["sorties"]
    assert all(s.planned is not None and len(s.planned) > 1 for s in data.sorties)
    assert sum(len(s.maps) for s in data.sorties) > 0
    assert {h["kind"] for h in data.hotspots} >= {"hotspot", "true_hotspot", "lookalike_plant"}
    assert data.tractor_routes and data.tractor_stops and data.entrance is not None
    assert data.detections and set(data.thumbnails) >= {d["frame"] for d in data.detections}


def test_missing_report_is_named(broken):
    (broken / "report.json").unlink()
    msg = _error(broken)
    assert "report.json is missing" in msg and "not a complete mission folder" in msg


def test_several_missing_files_are_all_named(broken):
    for name in ("events.json", "local_maps.json"):
        (broken / name).unlink()
    msg = _error(broken)
    assert "events.json, local_maps.json are missing" in msg


@pytest.mark.parametrize("name", ["hotspots.geojson", "world.geojson", "drone_paths.geojson", "trajectories.json"])
def test_truncated_file_is_named_as_cut_short(broken, name):
    path = broken / name
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    msg = _error(broken)
    assert str(path) in msg and "not valid JSON" in msg and "cut short" in msg


def test_empty_file(broken):
    (broken / "tractor_route.geojson").write_text("")
    assert "tractor_route.geojson: empty file" in _error(broken)


def test_newer_schema_is_refused(broken):
    doc = json.loads((broken / "report.json").read_text())
    doc["schema_version"] = 99
    (broken / "report.json").write_text(json.dumps(doc))
    msg = _error(broken)
    assert "report.json: schema_version: 99" in msg and "reads version 1" in msg


def test_report_without_its_numbers(broken):
    doc = json.loads((broken / "report.json").read_text())
    del doc["report"]["hotspots_found"]
    (broken / "report.json").write_text(json.dumps(doc))
    assert "report: 'hotspots_found' is missing" in _error(broken)


def test_files_of_different_runs_are_refused(broken):
    doc = json.loads((broken / "events.json").read_text())
    doc["sorties"][0]["area"] = 77
    (broken / "events.json").write_text(json.dumps(doc))
    msg = _error(broken)
    assert "events.json: sorties[0]: area 77 sortie 0 is not in trajectories.json" in msg


def test_a_lon_lat_file_in_a_local_mission_is_refused(broken, geo_folder):
    (broken / "hotspots.geojson").write_text((geo_folder / "hotspots.geojson").read_text())
    msg = _error(broken)
    assert "hotspots.geojson: properties.frame" in msg and "different runs" in msg


def test_a_damaged_local_map(broken):
    doc = json.loads((broken / "local_maps.json").read_text())
    s = next(i for i, s in enumerate(doc["sorties"]) if s["maps"])
    doc["sorties"][s]["maps"][0]["classes"] = "AAAA"
    (broken / "local_maps.json").write_text(json.dumps(doc))
    assert f"sorties[{s}].maps[0].classes: holds 3 cells, expected 1600" in _error(broken)


def test_a_trajectory_row_of_the_wrong_width(broken):
    doc = json.loads((broken / "trajectories.json").read_text())
    doc["sorties"][1]["rows"][3] = [1.0, 2.0]
    (broken / "trajectories.json").write_text(json.dumps(doc))
    assert "trajectories.json: sorties[1].rows[3]: must be an array of 5 numbers" in _error(broken)


def test_a_folder_with_no_run(tmp_path):
    msg = _error(tmp_path)
    assert "holds neither a mission" in msg and "episode.json" in msg


def test_no_such_folder(tmp_path):
    with pytest.raises(ViewerInputError, match="no such folder"):
        build_page(tmp_path / "nope")


def test_flight_whose_field_file_is_gone(tmp_path, flight_folder):
    folder = copy_folder(flight_folder, tmp_path / "f")
    doc = json.loads((folder / "episode.json").read_text())
    doc["scenario"]["config"]["env"] = str(tmp_path / "gone.geojson")
    (folder / "episode.json").write_text(json.dumps(doc))
    msg = _error(folder)
    assert "episode.json: scenario.config.env" in msg and "gone.geojson" in msg


def test_the_mission_files_are_what_the_mission_writes(mission_folder):
    assert all((mission_folder / n).is_file() for n in MISSION_FILES)


def test_cli_prints_one_error_line_and_exits_2(broken):
    text = (broken / "world.geojson").read_text()
    (broken / "world.geojson").write_text(text[:-40])
    res = runner.invoke(app, ["view", str(broken)])
    assert res.exit_code == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "world.geojson" in lines[0]
    assert not (broken / "index.html").exists()


def test_cli_bad_port_before_any_work(mission_folder):
    res = runner.invoke(app, ["view", str(mission_folder), "--serve", "--port", "70000"])
    assert res.exit_code == 2 and "--port must be in 0..65535" in res.stderr


def test_a_sortie_compares_by_identity_not_by_its_arrays():
    import numpy as np

    from vinescout.viewer.load import Sortie

    track = np.zeros((3, 5))
    s = Sortie(0, 0, 0, "complete", track)
    assert s == s and s != Sortie(0, 0, 0, "complete", track.copy())  # no ambiguous array truth value
