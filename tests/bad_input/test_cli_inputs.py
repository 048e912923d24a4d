"""Bad input to the command line, as a careless or hostile user gives it.

Each case is the arguments, the exit code and the words its message must contain. Every
case must end with exactly one line ``error: ...`` (no traceback), write nothing (the
previous output set and the folder's other files stay as they were) and leave no
temporary files behind.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vinescout.cli import app

IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
HAS_PROC = Path("/proc/self").exists()

HOTSPOTS = {"type": "FeatureCollection", "properties": {"frame": "local-xy-m"},
            "features": [{"type": "Feature", "geometry": {"type": "Point", "coordinates": [5.0, 6.1]},
                          "properties": {}}]}

# Each command with what it needs besides --out (kept cheap: the case fails before work).
COMMANDS: dict[str, list[str]] = {
    "plan": ["plan", "--env", "env1"],
    "local": ["local", "--env", "env1"],
    "fixtures": ["fixtures"],
    "sensor-speed": ["sensor-speed"],
    "fly": ["fly", "--env", "env1", "--no-gif"],
    "tractor": ["tractor", "--hotspots", "{hs}", "--env", "env1"],
    "reproduce waypoints": ["reproduce", "waypoints", "--no-progress"],
    "reproduce astar-timing": ["reproduce", "astar-timing"],
    "reproduce tractor": ["reproduce", "tractor", "--no-progress"],
}

# (label, --out value, words of the message)
BAD_OUT = [
    ("a file", "{file}", ["--out", "is not a folder"]),
    ("/dev/null", "/dev/null", ["--out", "/dev/null", "is not a folder"]),
    ("under a file", "{file}/sub/dir", ["--out", "is a file, not a folder"]),
    ("read-only folder", "{ro}/out", ["--out", "cannot create files"]),
    ("/proc", "/proc/vinescout-out", ["--out", "/proc", "cannot create files"]),
]

# Every numeric option of the top-level commands: floats refuse NaN and infinities,
# integers refuse anything that is not a whole number.
FLOATS = {
    "plan": ["--barrels", "--spacing", "--budget"],
    "local": ["--barrels", "--standoff"],
    "fly": ["--barrels", "--battery-s", "--pose-noise", "--pose-noise-yaw", "--pose-noise-tau"],
    "tractor": ["--speed", "--treatment-s", "--time-limit-s"],
    "reproduce waypoints": ["--battery-s", "--pose-noise", "--pose-noise-yaw", "--pose-noise-tau"],
    "reproduce tractor": ["--speed", "--treatment-s", "--time-limit-s"],
}
INTS = {
    "plan": ["--seed", "--aisles-per-pass"],
    "local": ["--seed"],
    "fly": ["--seed"],
    "tractor": ["--tractors", "--capacity"],
    "reproduce waypoints": ["--seeds", "--workers"],
    "reproduce astar-timing": ["--repeats"],
    "reproduce tractor": ["--runs", "--seed"],
}


NO_OUT = {"view"}
"""Commands that write into the folder they are given rather than an ``--out``."""


def _cases() -> list:
    cases = []
    for cmd, base in COMMANDS.items():
        for label, value, words in BAD_OUT:
            marks = []
            if label == "read-only folder":
                marks.append(pytest.mark.skipif(IS_ROOT, reason="root writes into read-only folders; see /proc"))
            if label == "/proc":
                marks.append(pytest.mark.skipif(not HAS_PROC, reason="no /proc here"))
            cases.append(pytest.param([*base, "--out", value], 2, words, id=f"{cmd} --out {label}", marks=marks))
    for cmd, opts in FLOATS.items():
        for opt in opts:
            for bad in ("nan", "inf", "-inf"):
                cases.append(pytest.param([*COMMANDS[cmd], opt, bad], 2, [opt, "finite", bad.lstrip("-")],
                                          id=f"{cmd} {opt} {bad}"))
    for cmd, opts in INTS.items():
        for opt in opts:
            cases.append(pytest.param([*COMMANDS[cmd], opt, "nan"], 2, [opt, "integer"], id=f"{cmd} {opt} nan"))
    named = [
        (["plan", "--env", "env9"], ["--env", "unknown preset 'env9'"]),
        (["local", "--env", "env9"], ["--env", "unknown preset 'env9'"]),
        (["fly", "--env", "env9", "--no-gif"], ["--env", "unknown preset 'env9'"]),
        (["fly", "--planner", "Q", "--no-gif"], ["--planner", "unknown planner 'Q'", "known: "]),
        (["fly", "--backend", "warp", "--no-gif"], ["--backend", "unknown backend 'warp'", "kinematic"]),
        (["tractor", "--hotspots", "{hs}", "--env", "env9"], ["--env", "unknown preset 'env9'"]),
        (["tractor", "--hotspots", "{hs}", "--env", "env1", "--entrance", "middle"], ["entrance", "middle"]),
        (["reproduce", "waypoints", "--planners", "B,Q"], ["--planners", "unknown planner", "'Q'"]),
        (["reproduce", "waypoints", "--backend", "warp"], ["--backend", "warp"]),
        (["reproduce", "waypoints", "--envs", "4"], ["--envs", "envs must be among"]),
        (["reproduce", "waypoints", "--densities", "1,nan"], ["--densities", "finite"]),
        (["reproduce", "tractor", "--env", "env9"], ["env9"]),
        (["reproduce", "tractor", "--placement", "sky"], ["placement", "sky"]),
        (["reproduce", "tractor", "--counts", "1,inf"], ["--counts", "whole numbers"]),
        (["plan", "--barrels", "150"], ["--barrels", "[0, 100)"]),
        (["plan", "--spacing", "0"], ["--spacing", "waypoint_spacing"]),
        (["plan", "--budget", "-1"], ["--budget", "exploring_budget"]),
        (["plan", "--aisles-per-pass", "0"], ["--aisles-per-pass", "aisles_per_pass"]),
        (["fly", "--pose-noise", "-1", "--no-gif"], ["--pose-noise", "pose_noise_xy"]),
        (["fly", "--pose-noise-tau", "-1", "--no-gif"], ["--pose-noise-tau", "pose_noise_tau_s"]),
        (["fly", "--pose-noise-yaw", "-1", "--no-gif"], ["--pose-noise-yaw", "pose_noise_yaw"]),
        (["fly", "--pose-noise-tau", "2", "--no-gif"], ["--pose-noise-tau", "but there is none"]),
        (["reproduce", "waypoints", "--pose-noise-tau", "2"], ["--pose-noise-tau", "but there is none"]),
        (["tractor", "--hotspots", "{hs}", "--env", "env1", "--speed", "0"], ["--speed", "positive"]),
        (["plan", "--world", "{tmp}/missing.geojson"], ["missing.geojson"]),
        (["tractor", "--hotspots", "{tmp}/missing.geojson", "--env", "env1"], ["missing.geojson"]),
        # input nested 100 000 deep: one line naming the file, not a RecursionError
        (["tractor", "--hotspots", "{tmp}/deep.geojson", "--env", "env1"], ["deep.geojson", "nested too deeply"]),
        (["mission", "--config", "{tmp}/deep.toml"], ["deep.toml", "nested too deeply"]),
        (["reproduce", "camera", "--config", "{tmp}/deep.toml"], ["deep.toml", "nested too deeply"]),
        (["view", "{tmp}/deep"], ["episode.json", "nested too deeply"]),
        # a problem in a file is named by the file alone, not by the options that could also set the key
        (["mission", "--config", "{tmp}/bogus.toml"], ["error: {tmp}/bogus.toml: [mission]: unknown key(s) bogus"]),
        # a value from the file is blamed on the file, not on the option that could also set it
        (["mission", "--config", "{tmp}/model.toml"], ["error: {tmp}/model.toml: model file not found: nope.onnx"]),
        (["mission", "--model", "nope.onnx"], ["error: --model: model file not found: nope.onnx"]),
        (["plan", "--env", "env1", "--barrels", "60"], ["--barrels", "placed 27 of 60 barrels", "27 % fit"]),
        # a negative seed is refused by name, not a numpy traceback
        (["plan", "--env", "env1", "--seed", "-1"], ["--seed", "seed must be a whole number >= 0, got -1"]),
        (["fly", "--env", "env1", "--no-gif", "--seed", "-1"], ["--seed", "whole number >= 0"]),
        (["local", "--env", "env1", "--seed", "-1"], ["--seed", "whole number >= 0"]),
        (["fly", "--env", "env1", "--no-gif", "--passage-margin", "1e300"], ["--passage-margin", "in [0, 1]"]),
        # --env beside --world would be ignored
        (["plan", "--world", "{tmp}/missing.geojson", "--env", "env2"], ["one of --world", "--env", "not both"]),
        (["fly", "--world", "{tmp}/missing.geojson", "--env", "env2", "--no-gif"], ["not both"]),
        (["plan", "--env", "blocks"], ["--env", "several vineyard blocks", "vinescout mission", "env1"]),
        # each list option named for its own problem
        (["reproduce", "waypoints", "--densities", "0,0"], ["--densities: densities must not repeat"]),
        (["reproduce", "waypoints", "--planners", "B,B"], ["--planners: planners must not repeat"]),
        (["reproduce", "waypoints", "--densities", "1e-300"], ["--densities", "at most 6 decimals"]),
        (["reproduce", "waypoints", "--seeds", "100000000"], ["--seeds", "more than the limit of 100000"]),
        # sizes refused before allocating, naming the option or the file
        (["reproduce", "tractor", "--runs", "100000000"], ["--runs", "MAX_RUNS_TOTAL"]),
        (["tractor", "--hotspots", "{hs}", "--env", "env1", "--tractors", "100000"], ["--tractors", "from 1 to 100"]),
        (["tractor", "--hotspots", "{hs}", "--env", "env1", "--tractors", "2"],
         ["--tractors", "2 tractors for the 1 hotspot of {tmp}/hs.geojson"]),
        (["tractor", "--hotspots", "{tmp}/kind.geojson", "--env", "env1"],
         ["{tmp}/kind.geojson: features[0]: unknown kind 'Hotspot'"]),
        (["mission", "--drones", "100000000"], ["--drones", "from 1 to 5000", "MAX_DRONES"]),
        (["mission", "--hotspots", "100000000"], ["--hotspots", "100000020 plants", "MAX_PLANTS"]),
        (["mission", "--config", "{tmp}/tspeed.toml"], ["error: {tmp}/tspeed.toml: [tractor]: ", "speed"]),
        (["mission", "--config", "{tmp}/mindet0.toml"], ["{tmp}/mindet0.toml", "min_detections", ">= 1"]),
    ]
    for args, words in named:
        cases.append(pytest.param(args, 2, words, id=" ".join(a for a in args if "{" not in a)))
    return cases


CASES = _cases()


@pytest.fixture
def places(tmp_path) -> dict[str, str]:
    """The files and folders the cases point at, and a previous output set in ``prev``."""
    (tmp_path / "a_file.txt").write_text("not a folder")
    (tmp_path / "hs.geojson").write_text(json.dumps(HOTSPOTS))
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    prev = tmp_path / "prev"
    prev.mkdir()
    for name in ("world.geojson", "coverage.png", "summary.json", "local_map.png", "episode.json", "tractor.json",
                 "fixtures.json", "tof_max_speed.png", "astar_timing.json", "waypoints.csv", "other.txt"):
        (prev / name).write_text(f"previous {name}")
    deep = "[" * 100_000 + "]" * 100_000
    (tmp_path / "deep.geojson").write_text(deep)
    (tmp_path / "deep.toml").write_text("a = " + deep)
    (tmp_path / "deep").mkdir()
    (tmp_path / "deep" / "episode.json").write_text(deep)
    (tmp_path / "bogus.toml").write_text("[mission]\nbogus = 1\n")
    (tmp_path / "model.toml").write_text('[detection]\nmodel = "nope.onnx"\n')
    (tmp_path / "tspeed.toml").write_text("[tractor]\nspeed = 0\n")
    (tmp_path / "mindet0.toml").write_text("[mission]\nmin_detections = 0\n")
    kind = json.loads(json.dumps(HOTSPOTS))
    kind["features"][0]["properties"]["kind"] = "Hotspot"
    (tmp_path / "kind.geojson").write_text(json.dumps(kind))
    yield {"tmp": str(tmp_path), "file": str(tmp_path / "a_file.txt"), "hs": str(tmp_path / "hs.geojson"),
           "ro": str(ro), "prev": str(prev)}
    ro.chmod(0o755)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_the_corpus_covers_every_command_and_numeric_option():
    ids = {c.id for c in CASES}
    assert len(CASES) >= 100
    for cmd in COMMANDS:
        assert sum(i.startswith(f"{cmd} --out") for i in ids) == len(BAD_OUT)
    for table in (FLOATS, INTS):
        assert all(f"{cmd} {opt} nan" in ids for cmd, opts in table.items() for opt in opts)


@pytest.mark.parametrize("args, code, words", CASES)
def test_bad_input_ends_with_one_clear_line_and_writes_nothing(places, args, code, words):
    args = [a.format(**places) for a in args]
    words = [w.format(**places) for w in words]
    if "--out" not in args and args[0] not in NO_OUT:
        args += ["--out", places["prev"]]
    tmp = Path(places["tmp"])
    before = snapshot(tmp)
    res = CliRunner().invoke(app, args)
    assert res.exit_code == code, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert snapshot(tmp) == before  # nothing written, nothing half-written, no temporary file


# --- a failure while writing, and a kill, leave the previous set as it was -----------------


def test_a_failure_while_writing_is_one_line_and_keeps_the_previous_set(tmp_path, monkeypatch):
    out = tmp_path / "plan"
    runner = CliRunner()
    assert runner.invoke(app, ["plan", "--env", "env1", "--barrels", "0", "--out", str(out)]).exit_code == 0
    (out / "mine.txt").write_text("keep me")
    before = snapshot(out)

    def disk_full(self, *args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("matplotlib.figure.Figure.savefig", disk_full)
    res = runner.invoke(app, ["plan", "--env", "env2", "--barrels", "0", "--out", str(out)])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert res.output.strip().splitlines() == [f"error: cannot write {out / 'coverage.png'}: No space left on device"]
    assert snapshot(out) == before


@pytest.mark.parametrize("args, blocked", [(["plan", "--env", "env1", "--barrels", "0"], "summary.json"),
                                           (["fly", "--env", "env1", "--battery-s", "3", "--no-gif"], "episode.png")])
def test_a_folder_in_the_place_of_a_later_file_leaves_the_whole_previous_set(tmp_path, args, blocked):
    out = tmp_path / "o"
    runner = CliRunner()
    assert runner.invoke(app, [*args, "--out", str(out)]).exit_code == 0
    (out / blocked).unlink()
    (out / blocked).mkdir()
    before = snapshot(out)
    res = runner.invoke(app, [*args, "--seed", "4", "--out", str(out)])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert res.output.strip().splitlines() == [f"error: cannot write {out / blocked}: Is a directory"]
    assert snapshot(out) == before and (out / blocked).is_dir()  # no file of the new set moved in


def test_only_the_members_a_flight_replaces_or_drops_are_called_stale(tmp_path):
    from vinescout.experiments.fly import stale_members

    assert stale_members(tmp_path, gif=False) == []
    (tmp_path / "episode.gif").write_bytes(b"old")
    (tmp_path / "index.html").write_text("old")
    assert stale_members(tmp_path, gif=True) == [tmp_path / "index.html"]  # the gif is written anew
    assert stale_members(tmp_path, gif=False) == [tmp_path / "episode.gif", tmp_path / "index.html"]


def test_a_flight_without_an_animation_removes_the_previous_ones(tmp_path):
    out = tmp_path / "fly"
    runner = CliRunner()
    assert runner.invoke(app, ["fly", "--env", "env1", "--battery-s", "3", "--out", str(out)]).exit_code == 0
    assert (out / "episode.gif").is_file()
    assert runner.invoke(app, ["view", str(out)]).exit_code == 0 and (out / "index.html").is_file()
    res = runner.invoke(app, ["fly", "--env", "env1", "--battery-s", "3", "--seed", "3", "--no-gif", "--out", str(out)])
    assert res.exit_code == 0, res.output
    # no seed-0 gif beside seed 3, and no viewer page of the seed-0 flight either; both said
    assert sorted(p.name for p in out.iterdir()) == ["episode.json", "episode.png"]
    assert f"removed {out / 'episode.gif'}, {out / 'index.html'} (of the earlier flight" in res.output
    assert json.loads((out / "episode.json").read_text())["episode"]["seed"] == 3


KILLED_RUN = textwrap.dedent("""
    import os, signal, sys
    import matplotlib.figure
    import vinescout.io
    from vinescout.cli import app

    where = sys.argv[1]
    if where == "staging":  # SIGTERM while the files are being staged: none may appear
        real = matplotlib.figure.Figure.savefig
        def savefig(self, *a, **k):
            real(self, *a, **k)
            os.kill(os.getpid(), signal.SIGTERM)
        matplotlib.figure.Figure.savefig = savefig
    else:  # SIGTERM at the first rename: it waits until the whole set is in place
        real_replace = os.replace
        def replace(src, dst):
            os.kill(os.getpid(), signal.SIGTERM)
            real_replace(src, dst)
        vinescout.io.os.replace = replace
    app(["plan", "--env", "env2", "--barrels", "0", "--out", sys.argv[2]])
""")


@pytest.mark.parametrize("where", ["staging", "renaming"])
def test_sigterm_leaves_a_whole_set_and_no_temporary_files(tmp_path, where):
    out = tmp_path / "plan"
    assert CliRunner().invoke(app, ["plan", "--env", "env1", "--barrels", "0", "--out", str(out)]).exit_code == 0
    before = snapshot(out)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-c", KILLED_RUN, where, str(out)], capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 128 + 15, proc.stderr
    after = snapshot(out)
    assert sorted(after) == ["coverage.png", "summary.json", "world.geojson"]  # no .tmp left
    if where == "staging":
        assert after == before
    else:  # all three are the new run's
        assert all(after[k] != before[k] for k in after)
        assert json.loads(after["summary.json"])["config"]["env"] == "env2"


def test_the_next_run_sweeps_away_what_a_sigkill_left(tmp_path):
    out = tmp_path / "plan"
    out.mkdir()
    left = [out / ".summary.json.k1ll3d00.tmp", out / ".coverage.png.x8y9z0ab.tmp"]
    for p in left:
        p.write_text("half")
    (out / ".mine.tmp").write_text("not ours")
    res = CliRunner().invoke(app, ["plan", "--env", "env1", "--barrels", "0", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == [".mine.tmp", "coverage.png", "summary.json", "world.geojson"]


@pytest.mark.parametrize("args, words", [(["--planner", "Q"], "--planner: unknown planner 'Q'"),
                                         (["--backend", "warp"], "--backend: unknown backend 'warp'")])
def test_fly_refuses_unknown_names_before_any_work(tmp_path, monkeypatch, args, words):
    def no_work(*a, **k):
        raise AssertionError("built a scenario for a flight that cannot run")

    monkeypatch.setattr("vinescout.mission.scenario.build_scenario", no_work)
    res = CliRunner().invoke(app, ["fly", "--no-gif", "--out", str(tmp_path / "o"), *args])
    assert res.exit_code == 2 and res.output.startswith(f"error: {words}"), res.output
