"""Behaviours that a mutation of the code must not survive: each test fails if the named
rule is removed or weakened."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from vinescout.geometry import Pose
from vinescout.grid import CellClass, GridSpec
from vinescout.io import atomic_write, write_output_set
from vinescout.planning.costs import CostScheme
from vinescout.planning.local import path_blocked, project_destination, replan

BODY = GridSpec((0.0, -2.0), (40, 40))


@dataclass(frozen=True)
class Map:
    classes: np.ndarray
    grid: GridSpec
    pose: Pose


def test_replan_frees_the_drones_own_cell_when_an_obstacle_is_read_on_it():
    classes = np.full((40, 40), CellClass.FREE, np.uint8)
    classes[20, 0:2] = CellClass.OBSTACLE  # a return within 10 cm covers the drone's cell
    m = Map(classes, BODY, Pose(0.0, 0.0, 1.0, 0.0))
    for metric in ("W", "S"):
        p = replan(m, (3.0, 1.0), metric=metric)
        assert p is not None and tuple(p.cells[0]) == (20, 0)


def test_destination_falls_back_to_safety_cells_when_nothing_else_is_clear():
    classes = np.full((40, 40), CellClass.SAFETY, np.uint8)
    classes[20, 30] = CellClass.OBSTACLE
    m = Map(classes, BODY, Pose(0.0, 0.0, 1.0, 0.0))
    r, c = project_destination(m, BODY.to_metric((20, 30)))
    assert classes[r, c] == CellClass.SAFETY and max(abs(r - 20), abs(c - 30)) == 1
    all_obstacle = Map(np.full((40, 40), CellClass.OBSTACLE, np.uint8), BODY, Pose(0.0, 0.0))
    assert project_destination(all_obstacle, (3.0, 0.0)) is None


def test_path_blocked_counts_safety_cells_only_when_asked():
    classes = np.full((40, 40), CellClass.FREE, np.uint8)
    classes[20, 10:12] = CellClass.SAFETY
    m = Map(classes, BODY, Pose(0.0, 0.0, 1.0, 0.0))
    path = np.array([[0.0, 0.05], [3.9, 0.05]])
    assert not path_blocked(m, path)
    assert path_blocked(m, path, include_safety=True)
    classes[20, 15] = CellClass.OBSTACLE
    assert path_blocked(m, path)


def test_tof_sub_rays_see_a_thin_post_between_zone_centres():
    from vinescout.sensing.tof import RayScene, ToFSensor, ToFSpec

    spec = ToFSpec()
    # zone centres of row 3 are 5.625 deg apart; put an 8 cm post on the boundary between
    # the two middle zones (azimuth 0) 2 m ahead: no zone-centre ray hits it
    scene = RayScene.from_parts(circles=[(2.0, 0.0, 0.04, 2.0)])
    pose = Pose(0.0, 0.0, 1.0, 0.0)
    seen = ToFSensor(spec).true_ranges(scene, pose)[3]
    centres_only = ToFSensor(ToFSpec(subrays=1)).true_ranges(scene, pose)[3]
    assert np.isfinite(seen[3]) and np.isfinite(seen[4]) and seen[3] == pytest.approx(1.98, abs=0.01)
    assert not np.isfinite(centres_only[3:5]).any()


def test_cost_scheme_refuses_a_broken_ranking():
    with pytest.raises(ValueError, match="ranking"):
        CostScheme(free=60.0, unknown=50.0)
    with pytest.raises(ValueError, match="ranking"):
        CostScheme(global_path=30.0)
    CostScheme(0.0, 1.0, 2.0, 3.0)  # any values with the ranking kept are fine


def test_atomic_write_leaves_the_old_file_and_no_temporary_on_failure(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")

    def boom(p):
        p.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, boom)
    assert target.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.json"]


def test_output_set_appears_whole_or_not_at_all(tmp_path):
    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "keep.txt").write_text("other")

    def fail(p):
        raise OSError("no space")

    with pytest.raises(OSError):
        write_output_set(tmp_path, {"a.txt": lambda p: p.write_text("new a"), "b.txt": fail})
    assert (tmp_path / "a.txt").read_text() == "old a" and not (tmp_path / "b.txt").exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.txt", "keep.txt"]
    write_output_set(tmp_path, {"a.txt": lambda p: p.write_text("new a"), "b.txt": lambda p: p.write_text("b")})
    assert (tmp_path / "a.txt").read_text() == "new a" and (tmp_path / "keep.txt").read_text() == "other"
    with pytest.raises(NotADirectoryError):
        write_output_set(tmp_path / "keep.txt", {"x": lambda p: p.write_text("x")})


def _files(folder):
    return {p.name: p.read_text() for p in sorted(folder.iterdir()) if p.is_file()}


def test_a_rename_that_fails_midway_puts_the_previous_set_back(tmp_path, monkeypatch):
    import os

    import vinescout.io

    for name in ("a.txt", "b.txt", "c.txt"):
        (tmp_path / name).write_text(f"old {name}")
    before = _files(tmp_path)
    real, calls = os.replace, []

    def third_fails(src, dst):
        calls.append(dst)
        if len(calls) == 3:
            raise OSError(5, "Input/output error")
        real(src, dst)

    monkeypatch.setattr(vinescout.io.os, "replace", third_fails)
    new = {n: (lambda p, n=n: p.write_text(f"new {n}")) for n in ("a.txt", "new.txt", "b.txt", "c.txt")}
    with pytest.raises(OSError, match="cannot write .*b.txt: Input/output error"):
        write_output_set(tmp_path, new)
    monkeypatch.setattr(vinescout.io.os, "replace", real)
    assert _files(tmp_path) == before  # a.txt restored, new.txt (not there before) removed, no temporary file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt", "c.txt"]


def test_a_folder_at_a_members_place_is_refused_before_any_file_moves(tmp_path):
    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "z.txt").mkdir()
    with pytest.raises(OSError, match=r"cannot write .*z\.txt: Is a directory"):
        write_output_set(tmp_path, {"a.txt": lambda p: p.write_text("new a"), "z.txt": lambda p: p.write_text("z")})
    assert _files(tmp_path) == {"a.txt": "old a"} and (tmp_path / "z.txt").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "z.txt"]


def test_an_optional_member_left_out_goes_with_the_old_set(tmp_path, monkeypatch):
    import vinescout.io

    def put(text):
        return lambda p: p.write_text(text)

    write_output_set(tmp_path, {"e.json": put("seed 0"), "e.gif": put("gif of seed 0")}, optional=["e.gif"])
    write_output_set(tmp_path, {"e.json": put("seed 3")}, optional=["e.gif"])
    assert _files(tmp_path) == {"e.json": "seed 3"}  # no seed-0 animation beside the seed-3 record
    write_output_set(tmp_path, {"e.json": put("seed 4"), "e.gif": put("gif of seed 4")}, optional=["e.gif"])

    real = vinescout.io._keep_aside

    def keep_aside(final, *, move):  # the drop of e.gif fails: e.json must come back too
        if final.name == "e.gif":
            raise OSError(13, "Permission denied")
        return real(final, move=move)

    monkeypatch.setattr(vinescout.io, "_keep_aside", keep_aside)
    with pytest.raises(OSError):
        write_output_set(tmp_path, {"e.json": put("seed 5")}, optional=["e.gif"])
    assert _files(tmp_path) == {"e.json": "seed 4", "e.gif": "gif of seed 4"}


def test_input_files_are_read_bounded_and_named(tmp_path, monkeypatch):
    import vinescout.io
    from vinescout.errors import VinescoutError
    from vinescout.io import read_json, read_toml

    f = tmp_path / "in.json"
    for text, words in [("", "empty file"), ('{"a": [1, 2', "cut short"), ('{"a": NaN}', "NaN is not a JSON number"),
                        ("[" * 50_000 + "]" * 50_000, "nested too deeply"), ("[1e999]", "overflows")]:
        f.write_text(text)
        with pytest.raises(VinescoutError, match=rf"in\.json: .*{words}"):
            read_json(f)
    t = tmp_path / "in.toml"
    for text, words in [("a = " + "[" * 50_000 + "]" * 50_000, "nested too deeply"), ("a = [1,", "not valid TOML"),
                        ("a = " + "9" * 5000, "not valid TOML")]:
        t.write_text(text)
        with pytest.raises(VinescoutError, match=rf"in\.toml: .*{words}"):
            read_toml(t)
    t.write_text("".join(f"a{i} = {i}\n" for i in range(20)))
    monkeypatch.setattr(vinescout.io, "MAX_INPUT_BYTES", 100)
    with pytest.raises(VinescoutError, match=r"larger than MAX_INPUT_BYTES \(100 bytes\); raise vinescout\.io\.MAX"):
        read_toml(t)
    assert read_toml(t, max_bytes=1000)["a19"] == 19


def test_build_scenario_replaces_a_given_worlds_barrels_only_when_asked():
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.world.model import BARREL_HEIGHT, BARREL_RADIUS, Circle
    from vinescout.world.vineyard import generate_vineyard

    mine = generate_vineyard("env2").with_barrels((Circle(10.0, 0.7, BARREL_RADIUS, BARREL_HEIGHT),))
    kept = build_scenario(ScenarioConfig("mine", 0.0, 0), world=mine)
    assert kept.world.barrels == mine.barrels
    replaced = build_scenario(ScenarioConfig("mine", 2.0, 3), world=mine)
    assert len(replaced.world.barrels) == 8 and mine.barrels[0] not in replaced.world.barrels


def test_coverage_drops_waypoints_on_static_obstacles_and_says_so():
    from vinescout.planning.coverage import plan_coverage
    from vinescout.world.model import Circle
    from vinescout.world.vineyard import generate_vineyard

    w = generate_vineyard("env1")
    clean = plan_coverage(w)
    x, y = clean.waypoints[3, :2]
    blocked = plan_coverage(w.__class__(**{**w.__dict__, "posts": w.posts + (Circle(x, y, 0.1, 2.0),)}))
    assert len(blocked.waypoints) == len(clean.waypoints) - 1
    assert any("1 waypoint(s) fell on static obstacles and were dropped" in n for n in blocked.notes)
    d = np.hypot(blocked.path[:, 0] - x, blocked.path[:, 1] - y)
    assert d.min() > 0.1
