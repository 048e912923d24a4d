"""Options that must not be dropped, defaulted or half-applied: a sweep that cannot reach
its scheduler writes nothing, comma lists refuse empty items, ``view --port`` needs
``--serve``, and ``plan --aisles-per-pass`` stays within the field's aisles."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vinescout.cli import app
from vinescout.experiments.waypoints import COLUMNS, SweepError, parse_list

runner = CliRunner()
UNREACHABLE = "tcp://127.0.0.1:1"
"""Loopback port 1: nothing listens there, so a connection is refused until the timeout."""

TINY_WAYPOINTS = ["reproduce", "waypoints", "--envs", "1", "--densities", "0", "--planners", "B", "--seeds", "1",
                  "--battery-s", "5", "--no-progress"]
TINY_CAMERA = ["reproduce", "camera", "--hfovs", "14", "--seeds", "1", "--no-progress"]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def one_error_line(res) -> str:
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    return lines[0]


# --- 1. the scheduler is reached before anything is written --------------------------------


@pytest.fixture
def short_timeout(monkeypatch):
    import vinescout.parallel

    monkeypatch.setattr(vinescout.parallel, "SCHEDULER_TIMEOUT_S", 0.5)


@pytest.mark.parametrize("args", [TINY_WAYPOINTS, TINY_CAMERA], ids=["waypoints", "camera"])
def test_an_unreachable_scheduler_fails_by_address_and_creates_no_folder(tmp_path, short_timeout, args):
    out = tmp_path / "new"
    line = one_error_line(runner.invoke(app, [*args, "--scheduler", UNREACHABLE, "--out", str(out)]))
    assert "--scheduler" in line and UNREACHABLE in line and "cannot reach" in line
    assert not out.exists()


def test_an_unreachable_scheduler_leaves_an_existing_results_folder_byte_for_byte(tmp_path, short_timeout):
    out = tmp_path / "runs"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    # a header and a line cut short by a kill: a run that goes ahead cuts it, a failed one must not
    (out / "waypoints.csv").write_text(",".join(COLUMNS) + "\n1,0.0,B,0,kinem")
    before = snapshot(out)
    line = one_error_line(runner.invoke(app, [*TINY_WAYPOINTS, "--scheduler", UNREACHABLE, "--out", str(out)]))
    assert UNREACHABLE in line
    assert snapshot(out) == before


@pytest.mark.parametrize("extra, words", [
    (["--scheduler", ""], ["--scheduler: empty address"]),
    (["--scheduler", "   "], ["--scheduler: empty address"]),
    (["--scheduler", UNREACHABLE, "--workers", "2"], ["--workers 2", "--scheduler", "give one of the two"]),
])
def test_scheduler_options_that_would_be_ignored_are_refused_before_writing(tmp_path, extra, words):
    out = tmp_path / "new"
    line = one_error_line(runner.invoke(app, [*TINY_WAYPOINTS, *extra, "--out", str(out)]))
    for w in words:
        assert w in line, (w, line)
    assert not out.exists()


# --- 2. comma lists: an empty item is refused, naming the option and the text --------------


# Each sweep is sent to the unreachable scheduler (the tractor study is tiny): a list read
# with its empty item skipped then fails fast on another error, instead of running.
SWEEPS = {"camera": [*TINY_CAMERA, "--scheduler", UNREACHABLE],
          "waypoints": [*TINY_WAYPOINTS, "--scheduler", UNREACHABLE],
          "tractor": ["reproduce", "tractor", "--counts", "1", "--runs", "1", "--time-limit-s", "0.1", "--no-progress"]}


@pytest.mark.parametrize("sweep, option, text", [
    ("camera", "--hfovs", "14,,"),
    ("camera", "--fps", ",6.8"),
    ("waypoints", "--envs", "1,,"),
    ("waypoints", "--densities", "0,"),
    ("waypoints", "--planners", "B, ,"),
    ("tractor", "--counts", "1,,"),
])
def test_an_empty_list_item_is_refused_not_skipped(tmp_path, short_timeout, sweep, option, text):
    out = tmp_path / "new"
    line = one_error_line(runner.invoke(app, [*SWEEPS[sweep], option, text, "--out", str(out)]))
    assert f"{option}: empty item" in line and repr(text) in line, line
    assert not out.exists()


def test_parse_list_names_the_empty_positions_and_keeps_good_lists():
    assert parse_list(" 1, 2 ,3", int, "--envs") == (1, 2, 3)
    assert parse_list("B,W", str, "--planners") == ("B", "W")
    with pytest.raises(SweepError, match=r"--hfovs: empty items \(position 2, 3 of 3\) in '14,,'"):
        parse_list("14,,", float, "--hfovs")
    with pytest.raises(SweepError, match="--fps: empty list"):
        parse_list(" ", float, "--fps")
    with pytest.raises(SweepError, match="--counts: expected comma-separated whole numbers, got '5,1.5'"):
        parse_list("5,1.5", int, "--counts", "whole numbers")


# --- 3. view --port needs --serve -------------------------------------------------------------


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("flight")
    res = runner.invoke(app, ["fly", "--env", "env1", "--barrels", "0", "--battery-s", "2", "--no-gif",
                              "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.parametrize("port", ["9123", "8000"])
def test_view_refuses_a_port_without_serve_and_writes_no_page(flight, port):
    (flight / "index.html").unlink(missing_ok=True)
    line = one_error_line(runner.invoke(app, ["view", str(flight), "--port", port]))
    assert "--port needs --serve" in line and port in line
    assert not (flight / "index.html").exists()


def test_view_without_port_still_writes_the_page(flight):
    (flight / "index.html").unlink(missing_ok=True)
    res = runner.invoke(app, ["view", str(flight)])
    assert res.exit_code == 0, res.output
    assert (flight / "index.html").exists()


# --- 4. plan --aisles-per-pass within the field's aisles ------------------------------------


@pytest.mark.parametrize("env, k, aisles, rows", [("env3", "14", 13, 14), ("env1", "1000", 2, 3)])
def test_plan_refuses_more_aisles_per_pass_than_the_field_has(tmp_path, env, k, aisles, rows):
    out = tmp_path / "new"
    line = one_error_line(runner.invoke(app, ["plan", "--env", env, "--aisles-per-pass", k, "--out", str(out)]))
    assert f"--aisles-per-pass {k} is more than the {aisles} aisles of '{env}' (between its {rows} rows)" in line
    assert f"give 1 to {aisles}" in line
    assert not out.exists()


def test_plan_at_the_fields_aisle_count_says_it_adds_the_last_aisle(tmp_path):
    res = runner.invoke(app, ["plan", "--env", "env3", "--barrels", "0", "--aisles-per-pass", "13",
                              "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "coverage: 2 aisles (every 13, and the last)" in res.stdout
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["summary"]["coverage"]["aisles_per_pass"] == 13
    assert saved["summary"]["coverage"]["aisles_flown"] == 2


def test_plan_by_default_says_every_second_aisle_alone(tmp_path):
    res = runner.invoke(app, ["plan", "--env", "env3", "--barrels", "0", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "coverage: 7 aisles (every 2), " in res.stdout
