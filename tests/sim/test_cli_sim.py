"""`vinescout fly` and `vinescout reproduce astar-timing` from the outside."""

from __future__ import annotations

import json

from PIL import Image
from typer.testing import CliRunner

from vinescout.cli import app


def test_fly_writes_its_output_set(tmp_path):
    r = CliRunner().invoke(app, ["fly", "--env", "env1", "--barrels", "5", "--planner", "W", "--seed", "0",
                                 "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    rec = json.loads((tmp_path / "episode.json").read_text())
    m = rec["metrics"]
    assert m["planner"] == "W" and m["waypoints_total"] == 8
    assert f"reached {m['waypoints_reached']}/8 waypoints" in r.output
    assert rec["scenario"]["config"]["barrel_percent"] == 5.0 and rec["episode"]["seed"] == 0
    assert rec["trajectory"]["rows"][0][:3] == [0.0, 0.5, 3.6]  # t, x, y of the start
    assert [e["kind"] for e in rec["events"]][-1] == "end"
    assert Image.open(tmp_path / "episode.png").size[0] > 300
    with Image.open(tmp_path / "episode.gif") as gif:
        assert gif.n_frames >= 2
    assert not list(tmp_path.glob(".*.tmp"))


def test_fly_bad_input_exits_2_with_a_clear_message(tmp_path):
    runner = CliRunner()
    for args, words in ((["--planner", "Q"], "unknown planner 'Q'"), (["--barrels", "150"], "--barrels must be in"),
                        (["--env", "env9"], "unknown preset"),
                        (["--battery-s", "nan"], "--battery-s must be a finite number"),
                        (["--world", str(tmp_path / "none.geojson")], "none.geojson")):
        r = runner.invoke(app, ["fly", "--no-gif", "--out", str(tmp_path / "o"), *args])
        assert r.exit_code == 2 and words in r.output, (args, r.output)
        assert r.exception is None or isinstance(r.exception, SystemExit)
    # a zero battery is one problem, reported as the option given (not also a derived setting)
    r = runner.invoke(app, ["fly", "--no-gif", "--out", str(tmp_path / "o"), "--battery-s", "0"])
    assert r.exit_code == 2 and "battery_s must be a finite number > 0" in r.output and "exploring_s" not in r.output


def test_fly_records_the_world_file_by_content_hash(tmp_path):
    import hashlib

    from vinescout.world.geojson import write_geojson
    from vinescout.world.vineyard import generate_vineyard

    field = write_geojson(generate_vineyard("env1"), tmp_path / "field.geojson")
    out = tmp_path / "o"
    r = CliRunner().invoke(app, ["fly", "--world", str(field), "--no-gif", "--battery-s", "20", "--out", str(out)])
    assert r.exit_code == 0, r.output
    inputs = json.loads((out / "episode.json").read_text())["provenance"]["inputs"]
    assert inputs == {"world": {"path": str(field), "bytes": field.stat().st_size,
                                "sha256": hashlib.sha256(field.read_bytes()).hexdigest()}}
    assert sorted(p.name for p in out.iterdir()) == ["episode.json", "episode.png"]


def test_reproduce_astar_timing(tmp_path):
    r = CliRunner().invoke(app, ["reproduce", "astar-timing", "--repeats", "3", "--out", str(tmp_path), "--json"])
    assert r.exit_code == 0, r.output
    assert [x["fixture"] for x in json.loads(r.stdout)] == ["A", "B", "C", "D", "E"]  # stdout: the JSON alone
    rows = json.loads((tmp_path / "astar_timing.json").read_text())["rows"]
    assert [x["fixture"] for x in rows] == ["A", "B", "C", "D", "E"]
    for x in rows:
        assert x["W"]["expanded"] > x["S"]["expanded"]  # W expands more nodes than S
        assert x["nodes_ratio_W_S"] == round(x["W"]["expanded"] / x["S"]["expanded"], 2)
    assert "| A |" in (tmp_path / "astar_timing.md").read_text()
    r = CliRunner().invoke(app, ["reproduce", "astar-timing", "--repeats", "0", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "repeats must be" in r.output
