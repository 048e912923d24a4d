import json

import pytest
from typer.testing import CliRunner

from vinescout.cli import app
from vinescout.world.geojson import read_geojson

runner = CliRunner()


def test_help_lists_the_commands():
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    for cmd in ("plan", "local", "presets", "sensor-speed", "detect"):
        assert cmd in res.output


def test_plan_writes_world_picture_and_summary(tmp_path):
    out = tmp_path / "p"
    res = runner.invoke(app, ["plan", "--env", "env2", "--barrels", "2", "--seed", "4", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert summary["barrels"] == 8  # 2 % of 400 m^2 in 1 m^2 barrels
    assert summary["coverage"]["rows_seen"] == summary["rows"]
    world = read_geojson(out / "world.geojson")
    assert len(world.barrels) == 8
    assert (out / "coverage.png").read_bytes()[:4] == b"\x89PNG"
    saved = json.loads((out / "summary.json").read_text())
    assert saved["config"]["seed"] == 4 and saved["provenance"]["vinescout"]
    assert saved["summary"] == summary and summary["warning_count"] == 0
    assert sorted(p.name for p in out.iterdir()) == ["coverage.png", "summary.json", "world.geojson"]


def test_plan_on_a_written_world_keeps_its_barrels(tmp_path):
    first = tmp_path / "a"
    assert runner.invoke(app, ["plan", "--env", "env1", "--barrels", "5", "--out", str(first)]).exit_code == 0
    again = tmp_path / "b"
    res = runner.invoke(app, ["plan", "--world", str(first / "world.geojson"), "--out", str(again), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["barrels"] == len(read_geojson(first / "world.geojson").barrels) == 5


def test_plan_reports_a_bad_geojson_by_file_and_feature(tmp_path):
    bad = tmp_path / "bad.geojson"
    good = tmp_path / "g"
    runner.invoke(app, ["plan", "--env", "env1", "--barrels", "0", "--out", str(good)])
    doc = json.loads((good / "world.geojson").read_text())
    for i, f in enumerate(doc["features"]):
        if f["properties"]["kind"] == "row":
            f["properties"]["canopy_width"] = -1
            break
    bad.write_text(json.dumps(doc))
    res = runner.invoke(app, ["plan", "--world", str(bad), "--out", str(tmp_path / "x")])
    assert res.exit_code == 2
    assert "bad.geojson" in res.output and f"features[{i}]" in res.output and "canopy_width" in res.output
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("args, needle", [
    (["plan", "--env", "env9"], "env9"),
    (["plan", "--barrels", "150"], "--barrels"),
    (["plan", "--aisles-per-pass", "0"], "--aisles-per-pass: "),
    (["plan", "--env", "env1", "--barrels", "60"], "barrels"),
])
def test_plan_bad_options_fail_cleanly(tmp_path, args, needle):
    res = runner.invoke(app, args + ["--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert needle in res.output and "Traceback" not in res.output


def test_json_on_stdout_is_written_like_the_files(tmp_path, monkeypatch):
    """--json prints through the files' serializer: numpy numbers are plain numbers."""
    import numpy as np

    from vinescout.mission.scenario import Scenario

    summary = Scenario.summary
    monkeypatch.setattr(Scenario, "summary", lambda self: {**summary(self), "rows": np.int64(3)})
    res = runner.invoke(app, ["plan", "--env", "env1", "--barrels", "0", "--out", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["rows"] == 3


def test_local_encounter_replans_around_the_barrel(tmp_path):
    res = runner.invoke(app, ["local", "--seed", "0", "--out", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    assert s["path_blocked"] is True
    assert s["W"] is not None and s["S"] is not None
    assert s["W"]["expanded"] >= s["S"]["expanded"]
    assert (tmp_path / "local_map.png").stat().st_size > 10_000


def test_sensor_speed_plot(tmp_path):
    res = runner.invoke(app, ["sensor-speed", "--out", str(tmp_path)])
    assert res.exit_code == 0
    assert "4.43-19.45 m/s" in res.output
    assert (tmp_path / "tof_max_speed.png").stat().st_size > 10_000
    saved = json.loads((tmp_path / "tof_max_speed.json").read_text())  # the numbers and what made them
    v = saved["max_speed_m_s"]["values"]
    assert len(v) == len(saved["distances_m"]) and len(v[0]) == len(saved["object_sides_m"])
    assert min(map(min, v)) == pytest.approx(4.43, abs=0.01) and saved["config"]["tof"]["rate_hz"] == 15.0
    assert saved["provenance"]["vinescout"] and saved["provenance"]["inputs"] == {}


def test_fixtures_gallery_reports_w_expanding_more_than_s(tmp_path):
    res = runner.invoke(app, ["fixtures", "--out", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.output)
    assert sorted(rows) == ["A", "B", "C", "D", "E"]
    for r in rows.values():
        assert r["W"]["expanded"] > r["S"]["expanded"]
        assert r["W"]["b*"] > 1.0
        assert r["reactive"]["reached"] is False  # the paper: the reactive baseline gets stuck
    assert (tmp_path / "fixtures.png").stat().st_size > 20_000
    saved = json.loads((tmp_path / "fixtures.json").read_text())
    assert saved["fixtures"] == rows
    assert saved["provenance"]["vinescout"] and "navground" in saved["provenance"]["packages"]


def test_plan_says_and_counts_rows_left_unseen(tmp_path):
    res = runner.invoke(app, ["plan", "--barrels", "0", "--aisles-per-pass", "13", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "warning: 10 of 14 rows are not seen from any flown aisle" in res.stderr
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["summary"]["warning_count"] == len(saved["summary"]["warnings"]) == 1
    assert saved["summary"]["coverage"]["rows_seen"] == 4


def test_plan_records_its_input_by_content_hash_and_leaves_other_files_alone(tmp_path):
    import hashlib

    first = tmp_path / "a"
    assert runner.invoke(app, ["plan", "--env", "env1", "--barrels", "0", "--out", str(first)]).exit_code == 0
    field = first / "world.geojson"
    again = tmp_path / "b"
    again.mkdir()
    (again / "notes.txt").write_text("mine")
    res = runner.invoke(app, ["plan", "--world", str(field), "--out", str(again)])
    assert res.exit_code == 0, res.output
    prov = json.loads((again / "summary.json").read_text())["provenance"]
    assert prov["inputs"]["world"] == {"path": str(field), "bytes": field.stat().st_size,
                                       "sha256": hashlib.sha256(field.read_bytes()).hexdigest()}
    assert json.loads((first / "summary.json").read_text())["provenance"]["inputs"] == {}
    assert sorted(p.name for p in again.iterdir()) == ["coverage.png", "notes.txt", "summary.json", "world.geojson"]
    assert (again / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("standoff, words", [("-5", "> 0"), ("0", "> 0"), ("1000", "more than")])
def test_local_names_the_standoff(tmp_path, standoff, words):
    res = runner.invoke(app, ["local", "--standoff", standoff, "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert res.output.startswith("error: --standoff: ") and words in res.output
    assert not (tmp_path / "o").exists()


def _commands(cmd, path=()):
    yield path, cmd
    for name, sub in getattr(cmd, "commands", {}).items():  # a group's
        yield from _commands(sub, (*path, name))


def test_help_texts_survive_rich_markup():
    """--help renders help as rich markup, where "[m]" or "[seed, N, r]" is a tag and
    vanishes: no command or option help may hold text that markup would eat."""
    import typer.main
    from rich.text import Text

    checked = 0
    for path, cmd in _commands(typer.main.get_command(app)):
        for text in [cmd.help or ""] + [p.help or "" for p in cmd.params if getattr(p, "help", None)]:
            assert Text.from_markup(text).plain == text, f"vinescout {' '.join(path)} --help garbles {text!r}"
            checked += 1
    assert checked > 100


def test_help_shows_units_and_exits_quietly_into_a_closed_pipe(capsys):
    import errno

    res = runner.invoke(app, ["fly", "--help"])
    assert res.exit_code == 0 and "battery ends (s)." in " ".join(res.output.replace("│", " ").split())

    # `vinescout ... | head -40`: once head has exited, a write raises EPIPE
    import typer

    from vinescout.cli import VinescoutGroup

    probe = typer.Typer(cls=VinescoutGroup)

    @probe.command()
    def spill():
        raise BrokenPipeError(errno.EPIPE, "Broken pipe")

    @probe.command()
    def other():
        pass

    with pytest.raises(SystemExit) as exc:
        probe(["spill"], prog_name="vinescout")
    assert exc.value.code == 1  # click's quiet exit, not exit 2 with "error: [Errno 32] Broken pipe"
    assert capsys.readouterr().err == ""


def test_plan_on_a_world_reports_the_share_its_own_barrels_cover(tmp_path):
    runner.invoke(app, ["plan", "--env", "env1", "--barrels", "2", "--out", str(tmp_path / "a")])
    res = runner.invoke(app, ["plan", "--world", str(tmp_path / "a" / "world.geojson"), "--out", str(tmp_path / "b"),
                              "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert (summary["barrels"], summary["barrel_percent"]) == (2, 2.0)  # 2 m^2 of 100 m^2, not the 0 % asked


def test_a_field_without_rows_is_named_by_its_file_with_the_command_that_takes_it(tmp_path):
    from vinescout.world.geojson import write_geojson
    from vinescout.world.model import World

    src = tmp_path / "outline.geojson"
    write_geojson(World((0.0, 0.0, 30.0, 20.0), name="outline"), src)
    for cmd in (["plan"], ["fly", "--no-gif"]):
        res = runner.invoke(app, [*cmd, "--world", str(src), "--out", str(tmp_path / "o")])
        assert res.exit_code == 2
        assert f"error: {src}: world 'outline' has no vine rows" in res.output and "vinescout mission" in res.output
