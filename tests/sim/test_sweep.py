"""The Table 5 sweep: contract columns, resume, failures recorded, foreign files refused,
and the same rows from a Dask cluster as from local execution."""

from __future__ import annotations

import csv
import json
import numpy as np
import pytest
from typer.testing import CliRunner

from vinescout.cli import app
from vinescout.experiments.waypoints import (
    COLUMNS,
    SweepError,
    SweepSpec,
    read_results,
    run_sweep,
    summarize,
    table_markdown,
)
from vinescout.sim.planners.base import PLANNERS, register_planner

CONTRACT = ("env", "density_pct", "planner", "seed", "waypoints_total", "waypoints_reached", "collided", "blocked",
            "flight_time_s", "replans")
OUTCOME = ("waypoints_total", "waypoints_reached", "collided", "blocked", "end_reason", "flight_time_s", "replans")


def _small(**kw) -> SweepSpec:
    return SweepSpec(**{"envs": (1,), "densities": (0.0, 10.0), "planners": ("B", "W"), "seeds": 1, **kw})


def _rows(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_sweep_writes_one_row_per_episode_with_the_contract_columns(tmp_path):
    rep = run_sweep(_small(), tmp_path, workers=1, progress=False)
    assert (rep.total, rep.ran, rep.failed) == (4, 4, 0)
    rows = _rows(tmp_path / "waypoints.csv")
    assert set(CONTRACT) <= set(rows[0]) and tuple(rows[0]) == COLUMNS
    assert sorted((r["density_pct"], r["planner"]) for r in rows) == [("0.0", "B"), ("0.0", "W"), ("10.0", "B"),
                                                                     ("10.0", "W")]
    by = {(float(r["density_pct"]), r["planner"]): r for r in rows}
    assert by[(0.0, "W")]["waypoints_reached"] == by[(0.0, "W")]["waypoints_total"] == "8"
    assert by[(10.0, "B")]["collided"] == "true"  # blind flies into the first barrel on its path
    assert all(r["env"] == "1" and r["seed"] == "0" and r["collided"] in ("true", "false") for r in rows)
    md = table_markdown(rep.rows, _small())
    assert "| **10** |" in md and "(100)" in md and "(20)" in md  # paper's Env 1 W and B values at 10 %


def test_an_interrupted_sweep_resumes_without_redoing_finished_episodes(tmp_path):
    run_sweep(_small(), tmp_path, workers=1, progress=False)
    path = tmp_path / "waypoints.csv"
    full = path.read_text()
    lines = full.splitlines(keepends=True)
    path.write_text("".join(lines[:-1]) + lines[-1][:15])  # killed while writing the last row
    again = run_sweep(_small(), tmp_path, workers=1, progress=False)
    assert (again.done_before, again.ran, again.dropped_lines) == (3, 1, 1)
    rows = _rows(path)
    assert len(rows) == 4
    old = {tuple(r[k] for k in ("density_pct", "planner")): [r[k] for k in OUTCOME]
           for r in csv.DictReader(full.splitlines())}
    new = {tuple(r[k] for k in ("density_pct", "planner")): [r[k] for k in OUTCOME] for r in rows}
    assert old == new  # the redone episode gives the same result
    third = run_sweep(_small(), tmp_path, workers=1, progress=False)
    assert third.ran == 0 and len(_rows(path)) == 4


def test_a_failing_episode_is_recorded_and_the_sweep_goes_on(tmp_path):
    @register_planner("test-broken")
    class Broken:
        name = "test-broken"
        stuck_timeout_s = 20.0

        def reset(self, mission, rng):
            raise RuntimeError("planner exploded")

        def update(self, obs):  # pragma: no cover
            raise AssertionError

    try:
        spec = _small(planners=("W", "test-broken"), densities=(0.0,))
        rep = run_sweep(spec, tmp_path, workers=1, progress=False)
        assert (rep.ran, rep.failed) == (2, 1)
        rows = {r["planner"]: r for r in _rows(tmp_path / "waypoints.csv")}
        assert "RuntimeError: planner exploded" in rows["test-broken"]["error"]
        assert rows["test-broken"]["end_reason"] == "error" and rows["W"]["error"] == ""
        s = summarize(rep.rows)
        assert s[(1, 0.0, "test-broken")].errors == 1 and s[(1, 0.0, "W")].mean == 100.0
        # a failed episode is tried again by the next run, and replaced when it succeeds
        again = run_sweep(spec, tmp_path, workers=1, progress=False)
        assert again.ran == 1
    finally:
        PLANNERS.pop("test-broken")


def test_foreign_or_other_config_results_are_refused(tmp_path):
    (tmp_path / "waypoints.csv").write_text("a,b\n1,2\n")
    with pytest.raises(SweepError, match="not a vinescout waypoints results file"):
        run_sweep(_small(), tmp_path, workers=1, progress=False)
    other = tmp_path / "other"
    run_sweep(_small(densities=(0.0,), planners=("B",)), other, workers=1, progress=False)
    from vinescout.sim.types import EpisodeConfig

    with pytest.raises(SweepError, match="another episode configuration"):
        run_sweep(_small(episode=EpisodeConfig(battery_s=100.0)), other, workers=1, progress=False)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "waypoints.csv").write_text(",".join(COLUMNS) + "\n" + "x," * (len(COLUMNS) - 1) + "x\n")
    with pytest.raises(SweepError, match="waypoints.csv:2: malformed row"):
        read_results(bad / "waypoints.csv")


@pytest.fixture(scope="module")
def finished_csv(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished")
    run_sweep(_small(densities=(0.0,)), out, workers=1, progress=False)
    return (out / "waypoints.csv").read_text()


def _edited(text: str, line: int, **cells) -> str:
    rows = list(csv.DictReader(text.splitlines()))
    rows[line - 2].update(cells)
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


@pytest.mark.parametrize("cells, words", [
    ({"waypoints_reached": "999", "waypoints_reached_pct": "12487.5"}, "<= waypoints_total"),
    ({"waypoints_reached_pct": "nan"}, "waypoints_reached_pct must be a finite number >= 0, got 'nan'"),
    ({"waypoints_reached_pct": "50.0"}, "waypoints_reached_pct 50.0 is not 100 \\* 8 / 8"),
    ({"waypoints_reached_pct": "99.9"}, "waypoints_reached_pct 99.9 is not 100 \\* 8 / 8"),
    ({"waypoints_reached_exploring": "9"}, "got 9, 8, 8"),
    ({"flight_time_s": "-5"}, "flight_time_s must be a finite number >= 0"),
    ({"collided": "yes"}, "collided must be true or false"),
    ({"waypoints_total": "0", "waypoints_reached": "0", "waypoints_reached_exploring": "0"}, "total \\(> 0\\)"),
])
def test_a_results_row_the_sweep_cannot_have_written_is_refused_by_line(tmp_path, finished_csv, cells, words):
    """A hand-edited results file must not reach Table 5 (999 of 8 waypoints gave a cell
    of 6294 %): the resumed sweep refuses it, naming the file, the line and the field."""
    (tmp_path / "waypoints.csv").write_text(_edited(finished_csv, 3, **cells))
    with pytest.raises(SweepError, match=f"waypoints.csv:3: .*{words}"):
        run_sweep(_small(densities=(0.0,)), tmp_path, workers=1, progress=False)


def test_summarize_counts_collisions_and_blockages_apart_and_leaves_failures_out():
    def row(seed, pct, collided="false", blocked="false", error=""):
        return {"env": "3", "density_pct": "10.0", "planner": "W", "seed": str(seed), "waypoints_reached_pct":
                "" if error else str(pct), "collided": collided, "blocked": blocked, "error": error}

    rows = [row(0, 20.0, collided="true"), row(1, 40.0, collided="true", blocked="true"), row(2, 90.0, blocked="true"),
            row(3, 60.0, blocked="true"), row(4, 0, error="RuntimeError: boom")]
    cell = summarize(rows)[(3, 10.0, "W")]
    assert (cell.n, cell.errors, cell.collisions, cell.blocked) == (4, 1, 2, 3)
    assert (cell.mean, cell.lo, cell.hi) == (52.5, 20.0, 90.0)


def test_a_finished_episode_twice_is_refused_but_a_retry_after_a_failure_is_not(tmp_path, finished_csv):
    lines = finished_csv.splitlines(keepends=True)
    (tmp_path / "waypoints.csv").write_text("".join(lines) + _edited(finished_csv, 2, waypoints_reached="0",
                                                                     waypoints_reached_pct="0.0",
                                                                     waypoints_reached_exploring="0").splitlines(
        keepends=True)[1])
    with pytest.raises(SweepError, match="waypoints.csv:4: repeats the finished row on line 2"):
        run_sweep(_small(densities=(0.0,)), tmp_path, workers=1, progress=False)
    failed = _edited(finished_csv, 2, error="RuntimeError: boom", end_reason="error").splitlines(keepends=True)
    (tmp_path / "waypoints.csv").write_text(failed[0] + failed[1] + "".join(lines[1:]))  # the failure, then its retry
    rows, _ = read_results(tmp_path / "waypoints.csv")
    assert len(rows) == 3
    assert run_sweep(_small(densities=(0.0,)), tmp_path, workers=1, progress=False).ran == 0


def test_bad_specs_name_the_problem():
    for kw, words in (({"envs": (4,)}, "envs must be among 1, 2, 3"), ({"planners": ("X",)}, "unknown planner"),
                      ({"densities": (float("nan"),)}, "densities"), ({"seeds": 0}, "seeds must be a count"),
                      ({"backend": "webots"}, "backend")):
        with pytest.raises(SweepError, match=words):
            SweepSpec(**kw)


def test_dask_cluster_gives_the_same_rows_as_local_execution(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = _small(densities=(10.0,))
    local = run_sweep(spec, tmp_path / "local", workers=1, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        remote = run_sweep(spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    key = lambda r: (r["planner"], r["seed"])  # noqa: E731
    assert [[r[k] for k in OUTCOME] for r in sorted(local.rows, key=key)] == \
        [[r[k] for k in OUTCOME] for r in sorted(remote.rows, key=key)]


def test_cli_reproduce_waypoints_and_its_errors(tmp_path):
    runner = CliRunner()
    r = runner.invoke(app, ["reproduce", "waypoints", "--envs", "1", "--densities", "0", "--planners", "B,W",
                            "--seeds", "1", "--workers", "1", "--no-progress", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert "2 episodes: 0 already done, 2 run now, 0 failed" in r.output
    for f in ("waypoints.csv", "waypoints.md", "waypoints.png", "waypoints.json"):
        assert (tmp_path / f).stat().st_size > 0
    for args, words in ((["--envs", "4"], "envs must be among"), (["--planners", "B,Q"], "unknown planner"),
                        (["--densities", "1,x"], "--densities: expected comma-separated float"),
                        (["--workers", "0"], "--workers must be >= 1")):
        r = runner.invoke(app, ["reproduce", "waypoints", "--out", str(tmp_path / "e"), "--no-progress", *args])
        assert r.exit_code == 2 and words in r.output, (args, r.output)
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "waypoints.csv").write_text("nope\n")
    r = runner.invoke(app, ["reproduce", "waypoints", "--out", str(tmp_path / "f"), "--no-progress", "--envs", "1"])
    assert r.exit_code == 2 and "not a vinescout waypoints results file" in r.output


def test_a_killed_worker_loses_only_unfinished_episodes(tmp_path, monkeypatch):
    """A worker that dies mid-sweep: finished rows are kept, the sweep says how to resume,
    and the next run redoes only what is missing."""
    import concurrent.futures as cf
    import multiprocessing as mp
    import os

    import vinescout.parallel as par

    @register_planner("test-dies")
    class Dies:
        name = "test-dies"
        stuck_timeout_s = 20.0

        def reset(self, mission, rng):
            os._exit(3)  # the process vanishes, as under the OOM killer

        def update(self, obs):  # pragma: no cover
            raise AssertionError

    def forked(scheduler, workers):  # fork: the worker inherits the test's planner
        pool = cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("fork"))
        return pool.submit, cf.as_completed, (lambda: pool.shutdown(cancel_futures=True))

    monkeypatch.setattr(par, "executor", forked)
    spec = _small(densities=(0.0,), planners=("B", "W", "test-dies"))
    try:
        with pytest.raises(SweepError, match="a worker process died.*run the same command again"):
            run_sweep(spec, tmp_path, progress=False)
        kept = {r["planner"] for r in _rows(tmp_path / "waypoints.csv")}
        assert "test-dies" not in kept and kept <= {"B", "W"}
        again = run_sweep(_small(densities=(0.0,), planners=("B", "W")), tmp_path, workers=1, progress=False)
        assert again.done_before == len(kept) and again.ran == 2 - len(kept)
    finally:
        PLANNERS.pop("test-dies")


def test_the_known_reference_flies_the_plan_made_with_the_barrels(tmp_path):
    """`known` flies the coverage plan made with the barrels on the map, blind: where B
    crashes into the first barrel on its path, the known flight reaches every waypoint and
    is scored on the episode's own waypoints; its route is longer than the barrel-free one."""
    from vinescout.experiments.waypoints import KNOWN, _scenario, known_plan

    rep = run_sweep(_small(densities=(10.0,), planners=("B", KNOWN)), tmp_path, workers=1, progress=False)
    by = {r["planner"]: r for r in rep.rows}
    assert by["B"]["collided"] == "true"
    k = by[KNOWN]
    assert (k["collided"], k["end_reason"], k["waypoints_reached"], k["waypoints_total"]) == ("false", "complete",
                                                                                          "8", "8")
    sc = _scenario(1, 10.0, 0)
    plan = known_plan(1, 10.0, 0)
    assert (plan.waypoints[:, :2] == sc.plan.waypoints[:, :2]).all()
    assert plan.length > sc.plan.length
    with pytest.raises(SweepError, match="unknown planner"):
        SweepSpec(planners=("K",))


def test_the_oracle_row_is_the_best_route_any_order_within_the_battery(tmp_path):
    """`oracle` is computed, not flown: every waypoint of Env 1 at 10 % on a route no longer
    than the known flight's; with a battery of 8 s at 1 m/s, fewer, on a route within 8 m
    whose exploring share is counted by the same budget rule."""
    from vinescout.experiments.waypoints import ORACLE
    from vinescout.sim.types import EpisodeConfig

    rep = run_sweep(_small(planners=("known", ORACLE)), tmp_path, workers=1, progress=False)
    by = {(r["planner"], float(r["density_pct"])): r for r in rep.rows}
    o = by[(ORACLE, 10.0)]
    assert float(o["distance_m"]) > float(by[(ORACLE, 0.0)]["distance_m"])  # the barrels are on its grid
    assert (o["collided"], o["end_reason"], o["waypoints_reached"], o["waypoints_total"]) == ("false", "complete",
                                                                                          "8", "8")
    assert float(o["distance_m"]) <= float(o["known_route_m"]) and float(o["distance_m"]) > 15.0
    assert "`oracle`" in table_markdown(rep.rows, _small(densities=(10.0,), planners=("known", ORACLE)))
    short = EpisodeConfig(battery_s=16.0, exploring_s=8.0, cruise_speed=0.5)  # 8 m, 4 m exploring
    rep = run_sweep(_small(densities=(10.0,), planners=(ORACLE,), episode=short), tmp_path / "short", workers=1,
                    progress=False)
    (o,) = rep.rows
    assert 1 < int(o["waypoints_reached"]) < 8 and o["end_reason"] == "battery"
    assert float(o["distance_m"]) <= 8.0 and float(o["flight_time_s"]) == pytest.approx(2 * float(o["distance_m"]), abs=0.002)
    assert 1 <= int(o["waypoints_reached_exploring"]) < int(o["waypoints_reached"])


def test_the_flown_oracle_flies_the_oracles_order_blind_and_reaches_no_more(tmp_path):
    """`oracle-flown` flies the oracle's route (its order first, every barrel known) through
    the same dynamics: no collision, never more waypoints than the oracle; all 8 of Env 1
    at 10 % in the battery, a few in 8 m of it."""
    from vinescout.experiments.waypoints import ORACLE, ORACLE_FLOWN, _scenario, oracle_plan, oracle_visits
    from vinescout.sim.types import EpisodeConfig

    ep = EpisodeConfig()
    visits, n = oracle_visits(1, 10.0, 0, ep)
    plan = oracle_plan(1, 10.0, 0, ep)
    wps = _scenario(1, 10.0, 0).plan.waypoints[:, :2]
    assert np.allclose(plan.waypoints[: visits.count, :2], wps[list(visits.order)])
    assert sorted(map(tuple, plan.waypoints[:, :2].round(6))) == sorted(map(tuple, wps.round(6)))
    short = EpisodeConfig(battery_s=16.0, exploring_s=8.0, cruise_speed=0.5)  # 8 m at 0.5 m/s
    for episode, sub in ((ep, "full"), (short, "short")):
        spec = _small(densities=(10.0,), planners=(ORACLE, ORACLE_FLOWN), episode=episode)
        rep = run_sweep(spec, tmp_path / sub, workers=1, progress=False)
        by = {r["planner"]: r for r in rep.rows}
        f, o = by[ORACLE_FLOWN], by[ORACLE]
        assert f["collided"] == "false" and not f["error"]
        assert 1 < int(f["waypoints_reached"]) <= int(o["waypoints_reached"])
        assert (f["waypoints_reached"] == "8") == (sub == "full")
        if sub == "full":  # the row is that plan's flight, blind
            from vinescout.sim.episode import run_episode
            from vinescout.sim.planners.blind import BlindPlanner

            flown = run_episode(_scenario(1, 10.0, 0).world, plan, BlindPlanner(None), seed=0, config=ep)
            assert float(f["distance_m"]) == pytest.approx(flown.metrics()["distance_m"], abs=1e-3)
    assert "`oracle-flown`" in table_markdown(rep.rows, spec)


def test_the_cli_default_planners_are_the_library_defaults():
    import inspect

    from vinescout.experiments import cli as xcli
    from vinescout.experiments.waypoints import DEFAULT_PLANNERS

    fn = next(f for name, f in inspect.getmembers(xcli, inspect.isfunction)
              if "planners" in inspect.signature(f).parameters and "densities" in inspect.signature(f).parameters)
    assert inspect.signature(fn).parameters["planners"].default.default == ",".join(DEFAULT_PLANNERS)


def test_the_layout_rule_is_part_of_the_results_file_identity(tmp_path):
    """Episodes on body-only layouts are another configuration: a results file of one is
    not resumed by a sweep of the other."""
    assert SweepSpec(passage_margin=0.0).config_hash() != SweepSpec().config_hash()
    run_sweep(_small(densities=(0.0,), planners=("B",), passage_margin=0.0), tmp_path, workers=1, progress=False)
    with pytest.raises(SweepError, match="another episode configuration"):
        run_sweep(_small(densities=(0.0,), planners=("B",)), tmp_path, workers=1, progress=False)
    with pytest.raises(SweepError, match="passage_margin"):
        SweepSpec(passage_margin=-0.1)


def test_the_layout_rule_reaches_the_episodes(tmp_path):
    """The rule is the one the sweep's layouts are placed with: Env 2 at 10 %, seed 0, has
    another layout under each rule, and the known flight's route length says so."""
    spec = dict(envs=(2,), densities=(10.0,), planners=("known",), seeds=1)
    body = run_sweep(SweepSpec(**spec, passage_margin=0.0), tmp_path / "body", workers=1, progress=False).rows
    wide = run_sweep(SweepSpec(**spec), tmp_path / "wide", workers=1, progress=False).rows
    assert float(body[0]["known_route_m"]) != float(wide[0]["known_route_m"])


def test_cli_reproduce_waypoints_flies_on_a_noisy_pose_when_asked(tmp_path):
    """``--pose-noise`` reaches every episode (recorded in waypoints.json and said in the
    table), changes the flight (another config hash: a results file of noise-free episodes
    is refused, not mixed), and is refused by its option's name when negative."""
    runner = CliRunner()
    base = ["reproduce", "waypoints", "--envs", "1", "--densities", "10", "--planners", "W", "--seeds", "1",
            "--workers", "1", "--no-progress"]
    r = runner.invoke(app, [*base, "--pose-noise", "0.05", "--out", str(tmp_path / "noisy")])
    assert r.exit_code == 0, r.output
    meta = json.loads((tmp_path / "noisy" / "waypoints.json").read_text())
    assert meta["spec"]["episode"]["pose_noise_xy"] == 0.05
    assert "pose estimate with 0.05 m of x/y noise (standard deviation, drawn from each episode's seed, independent " \
        "at every estimate)" in (tmp_path / "noisy" / "waypoints.md").read_text()
    r = runner.invoke(app, [*base, "--out", str(tmp_path / "plain")])
    assert r.exit_code == 0 and "pose estimate" not in (tmp_path / "plain" / "waypoints.md").read_text()
    noisy_row = (tmp_path / "noisy" / "waypoints.csv").read_text().splitlines()[1]
    plain_row = (tmp_path / "plain" / "waypoints.csv").read_text().splitlines()[1]
    for column in ("config_hash", "distance_m"):  # another configuration, and another flight
        assert noisy_row.split(",")[COLUMNS.index(column)] != plain_row.split(",")[COLUMNS.index(column)], column
    r = runner.invoke(app, [*base, "--pose-noise", "0.05", "--out", str(tmp_path / "plain")])
    assert r.exit_code == 2 and "another episode configuration" in r.output
    r = runner.invoke(app, [*base, "--pose-noise", "-0.1", "--out", str(tmp_path / "bad")])
    assert r.exit_code == 2 and "--pose-noise: pose_noise_xy must be a finite number >= 0" in r.output
    assert not (tmp_path / "bad").exists()


def test_a_rule_added_later_leaves_older_results_files_resumable():
    """The hashes of the default and of a noisy sweep, and of the default camera study, are
    those results files were written with before ``pose_noise_tau_s`` existed; a
    correlation time is another configuration."""
    from vinescout.experiments.camera import CameraStudySpec
    from vinescout.sim.types import EpisodeConfig

    assert CameraStudySpec().config_hash() == "a336de0c5d1f"

    assert SweepSpec().config_hash() == "45684f0b069c"
    assert SweepSpec(episode=EpisodeConfig(pose_noise_xy=0.03)).config_hash() == "aacd76af6ba5"
    assert SweepSpec(episode=EpisodeConfig(pose_noise_xy=0.03, pose_noise_tau_s=1.0)).config_hash() != "aacd76af6ba5"


def test_cli_reproduce_waypoints_flies_on_a_drifting_pose_when_asked(tmp_path):
    runner = CliRunner()
    base = ["reproduce", "waypoints", "--envs", "1", "--densities", "10", "--planners", "W", "--seeds", "1",
            "--workers", "1", "--no-progress", "--pose-noise", "0.05"]
    r = runner.invoke(app, [*base, "--pose-noise-tau", "1.5", "--pose-noise-yaw", "0.01", "--out",
                            str(tmp_path / "drift")])
    assert r.exit_code == 0, r.output
    meta = json.loads((tmp_path / "drift" / "waypoints.json").read_text())
    assert meta["spec"]["episode"]["pose_noise_tau_s"] == 1.5 and meta["spec"]["episode"]["pose_noise_yaw"] == 0.01
    assert ("0.05 m of x/y noise and 0.01 rad of yaw noise (standard deviation, drawn from each episode's seed, "
            "correlated over 1.5 s)") in (tmp_path / "drift" / "waypoints.md").read_text()
    for option, field in (("--pose-noise-tau", "pose_noise_tau_s"), ("--pose-noise-yaw", "pose_noise_yaw")):
        r = runner.invoke(app, [*base, option, "-1", "--out", str(tmp_path / "bad")])
        assert r.exit_code == 2 and f"{option}: {field} must be a finite number >= 0" in r.output
        assert not (tmp_path / "bad").exists()
