"""A planner with options as one word (``WM(smooth=true)``): parsed, spelled one way,
checked before any flight, and flown with its options in sweeps and by ``fly``."""

from __future__ import annotations

import csv

import pytest
from typer.testing import CliRunner

from vinescout.cli import app
from vinescout.errors import VinescoutError
from vinescout.experiments.results_file import SweepError
from vinescout.experiments.waypoints import SweepSpec, run_sweep
from vinescout.sim.planners.base import (KEEP, PLANNERS, PlanResult, PlanStatus, check_planner, make_planner,
                                         parse_planner, planner_spec, register_planner)


def test_a_spec_parses_to_a_name_and_typed_options_and_is_spelled_one_way():
    assert parse_planner("WM") == ("WM", {})
    assert parse_planner(" WM( smooth = true ; hold_to_base_s=0.5;recoveries=3; flank=none) ") == (
        "WM", {"smooth": True, "hold_to_base_s": 0.5, "recoveries": 3, "flank": None})
    assert check_planner("WM( smooth = TRUE ; hold_to_base_s=0.5 )") == "WM(hold_to_base_s=0.5;smooth=true)"
    assert check_planner("WM()") == "WM" == planner_spec("WM", {})
    # a whole number written as a float is the same value, so the same word (and row key)
    assert check_planner("WM(stuck_after_s=3.0)") == check_planner("WM(stuck_after_s=3)") == "WM(stuck_after_s=3)"
    with pytest.raises(SweepError, match=r"planners must not repeat, got \['WM\(stuck_after_s=3\)', 'WM\(stuck"):
        SweepSpec(planners=("WM(stuck_after_s=3)", "WM(stuck_after_s=3.0)"))
    wm = make_planner("WM(smooth=true;stuck_after_s=3)")
    assert (wm.smooth, wm.stuck_after_s) == (True, 3)
    assert make_planner("WM(smooth=true)", recoveries=0).recoveries == 0


@pytest.mark.parametrize("spec, words", [
    ("WM(smoth=true)", "planner 'WM': unknown option(s) smoth; it takes: base_scheme, "),
    ("WM(smooth=yes)", "option smooth='yes': expected true, false, none or a number"),
    ("WM(smooth)", "option 'smooth' is not key=value"),
    ("WM(smooth=true;smooth=false)", "option 'smooth' is given twice"),
    ("WM(stuck_after_s=-1)", "stuck_after_s must be a finite number > 0, got -1"),
    ("WM smooth", "expected NAME or NAME(key=value;...)"),
    ("XX(smooth=true)", "unknown planner 'XX'"),
    ("B(x=1)", "planner 'B': unknown option(s) x; it takes: stuck_timeout_s"),
])
def test_a_bad_spec_is_refused_naming_what_is_wrong(spec, words):
    with pytest.raises(VinescoutError) as e:
        check_planner(spec)
    assert words in str(e.value)


def test_an_option_in_the_name_and_as_a_keyword_is_refused():
    with pytest.raises(VinescoutError, match=r"option\(s\) \['smooth'\] given in the name and as keywords"):
        make_planner("WM(smooth=true)", smooth=False)


@pytest.fixture
def stopper():
    """A planner that flies the coverage path and gives up after ``frames`` calls (None: never)."""
    @register_planner("test-stopper")
    class Stopper:
        name = "test-stopper"
        stuck_timeout_s = 20.0

        def __init__(self, frames: int | None = None) -> None:
            self.frames = frames

        def reset(self, mission, rng):
            self.calls = 0
            return PlanResult(PlanStatus.NEW, mission.global_path, kind="global")

        def update(self, obs):
            self.calls += 1
            if self.frames is not None and self.calls >= self.frames:
                return PlanResult(PlanStatus.GIVE_UP, kind="stopped")
            return KEEP

    yield "test-stopper"
    PLANNERS.pop("test-stopper")


def test_a_sweep_flies_each_spelling_of_a_planner_once_with_its_options(tmp_path, stopper):
    spec = SweepSpec(envs=(1,), densities=(0.0,), planners=(stopper, "test-stopper( frames = 3 )"), seeds=1)
    assert spec.planners == ("test-stopper", "test-stopper(frames=3)")
    rep = run_sweep(spec, tmp_path, workers=1, progress=False)
    assert rep.ran == 2
    with (tmp_path / "waypoints.csv").open(newline="") as f:
        rows = {r["planner"]: r for r in csv.DictReader(f)}
    assert rows["test-stopper"]["end_reason"] == "complete"
    assert rows["test-stopper(frames=3)"]["end_reason"] == "gave_up"  # the option reached the flight
    assert int(rows["test-stopper(frames=3)"]["waypoints_reached"]) < int(rows["test-stopper"]["waypoints_reached"])
    again = run_sweep(SweepSpec(envs=(1,), densities=(0.0,), planners=("test-stopper(frames=3)",), seeds=1),
                      tmp_path, workers=1, progress=False)
    assert again.ran == 0  # found under its one spelling


def test_the_cli_takes_a_planner_with_options_and_refuses_a_bad_one(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["reproduce", "waypoints", "--envs", "1", "--densities", "0", "--seeds", "1",
                              "--planners", "W,WM(smoth=true)", "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "unknown option(s) smoth" in res.output, res.output
    with pytest.raises(VinescoutError, match="'oracle' is a reference row, not a planner: it takes no options"):
        SweepSpec(planners=("W", "oracle(seconds=10)"))
    res = runner.invoke(app, ["fly", "--env", "env1", "--barrels", "0", "--planner", "WM(recoveries=none)",
                              "--no-gif", "--out", str(tmp_path / "f")])
    assert res.exit_code == 2 and "--planner: planner 'WM': recoveries must be a whole number" in res.output, res.output


def test_a_flight_records_its_planner_with_the_options_it_flew(aisle_plan):
    """The plot's title, episode.json and the metrics name the planner as asked, options
    included and in the one spelling: a guarded flight is not recorded as plain WM."""
    from tests.sim.conftest import aisle_world
    from vinescout.sim import EpisodeConfig, run_episode

    r = run_episode(aisle_world(), aisle_plan, "WM( smooth = true )", seed=0, config=EpisodeConfig(battery_s=2.0))
    assert r.planner == "WM(smooth=true)" == r.metrics()["planner"]
    assert run_episode(aisle_world(), aisle_plan, make_planner("WM"), seed=0,
                       config=EpisodeConfig(battery_s=2.0)).planner == "WM"

