"""The five-irregular-obstacles experiment: W and S as the paper's local routing plans them,
the reactive baseline stepped on what its ToF sees, and the figure."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from vinescout.grid import CellClass
from vinescout.sensing.local_fixtures import FIXTURES, START, Fixture, fixture_map
from vinescout.sensing.localmap import LocalMapSpec

needs_navground = pytest.mark.skipif(importlib.util.find_spec("navground") is None, reason="needs navground")

# (cost, expanded, b*) per fixture and metric, as `vinescout fixtures --json` reports them
CLI_NUMBERS = {
    "A": {"W": (1902.698, 1303, 1.1187), "S": (48.113, 405, 1.0968)},
    "B": {"W": (1760.012, 1077, 1.1006), "S": (51.426, 495, 1.1042)},
    "C": {"W": (1222.042, 1330, 1.1352), "S": (44.556, 296, 1.0821)},
    "D": {"W": (1731.012, 1278, 1.1181), "S": (50.598, 473, 1.1025)},
    "E": {"W": (1779.355, 1293, 1.1185), "S": (49.77, 479, 1.103)},
}


@pytest.fixture(scope="module")
def results():
    pytest.importorskip("navground")
    from vinescout.experiments.fixtures import run_fixtures

    return run_fixtures()


def _open_fixture(obstacles: np.ndarray) -> Fixture:
    return Fixture("open", "test map", fixture_map(obstacles), START, (20, 39))


@pytest.mark.parametrize("name", sorted(FIXTURES))
@pytest.mark.parametrize("metric", ["W", "S"])
def test_w_and_s_equal_the_cli_numbers(name, metric):
    from vinescout.experiments.fixtures import astar_run

    fx = FIXTURES[name]()
    r = astar_run(fx, metric)
    cost, expanded, b_star = CLI_NUMBERS[name][metric]
    assert (round(r.cost, 3), r.expanded, round(r.b_star, 4)) == (cost, expanded, b_star)
    assert r.reached and r.end == "reached" and r.steps is None
    assert tuple(r.path[0]) == fx.start and tuple(r.path[-1]) == fx.goal
    assert not fx.obstacles[r.path[:, 0], r.path[:, 1]].any()
    steps = np.linalg.norm(np.diff(r.path, axis=0), axis=1)
    assert r.length_m == pytest.approx(0.1 * steps.sum())
    if metric == "S":  # S prices a path by its length alone
        assert r.cost == pytest.approx(steps.sum())


def test_the_tof_sees_the_fixture_cells_where_they_are():
    from vinescout.experiments.fixtures import obstacle_scene
    from vinescout.geometry import Pose
    from vinescout.sensing.tof import ToFSensor
    from vinescout.sim.planners.reactive import frame_segments

    wall = np.zeros((40, 40), dtype=bool)
    wall[:, 15] = True  # its near face is at x = 1.5 m, the drone's cell centre at 0.05 m
    pose = Pose(0.05, 0.05, 1.0, 0.0)
    seg = frame_segments(ToFSensor(rng=None).scan(obstacle_scene(wall), pose), pose)
    assert len(seg) == 8
    # each zone reads the wall along its sub-ray nearest the boresight and lowest in the row
    az = np.radians(22.5 - (np.arange(8) + 0.5) * 5.625)
    sub = np.radians(1.875)
    slant = 1.45 / np.cos(np.abs(az) - sub) / np.cos(np.radians(2.8125) - sub)
    rh = np.hypot(seg[:, :, 0] - 0.05, seg[:, :, 1] - 0.05)
    np.testing.assert_allclose(rh, np.repeat((slant * np.cos(np.radians(2.8125)))[:, None], 2, axis=1), rtol=1e-9)
    # so every chord lies on the wall's face, up to the < 1 cm the sub-rays miss at the zone edges
    assert np.all(np.abs(seg[..., 0] - 0.05 - 1.45) < 0.01 + 1.45 * (1 - np.cos(np.radians(22.5))))
    assert np.all(seg[..., 0] - 0.05 <= 1.45 + 0.01)


@needs_navground
def test_the_reactive_trajectory_never_enters_an_obstacle_cell(results):
    grid = LocalMapSpec().grid
    for name, fr in results.items():
        xy = fr.runs["reactive"].xy
        # every centimetre of the flown polyline, not only the positions at the frames
        t = np.linspace(0.0, 1.0, 11)[None, :, None]
        dense = (xy[:-1, None] + t * (xy[1:] - xy[:-1])[:, None]).reshape(-1, 2)
        cells = grid.to_cell(dense)
        assert grid.contains(cells).all(), name
        assert not fr.fixture.obstacles[cells[:, 0], cells[:, 1]].any(), name
        assert np.array_equal(fr.runs["reactive"].path[0], fr.fixture.start)


@needs_navground
def test_the_reactive_baseline_is_stuck_in_front_of_every_fixture(results):
    """The paper: it gets stuck when non-convex obstacles fill the FoV; A* goes around."""
    for name, fr in results.items():
        r = fr.runs["reactive"]
        assert r.end == "stuck" and not r.reached, (name, r.end)
        assert 1.0 < r.length_m < 4.0 and r.steps < 100, (name, r.length_m, r.steps)
        goal = LocalMapSpec().grid.to_metric(fr.fixture.goal)
        assert np.hypot(*(r.xy[-1] - goal)) > 0.5  # held up in front of the obstacle, not at the goal
        assert r.expanded is None and r.cost is None
        assert fr.runs["W"].reached and fr.runs["S"].reached


@needs_navground
def test_the_reactive_stepper_reaches_the_goal_where_the_way_is_open():
    """So "stuck" on the fixtures is the heuristic's, not the stepper's."""
    from vinescout.experiments.fixtures import reactive_run

    empty = np.zeros((40, 40), dtype=bool)
    r = reactive_run(_open_fixture(empty))
    assert r.reached and r.end == "reached" and r.length_m == pytest.approx(3.6, abs=0.1)
    block = empty.copy()
    block[17:24, 18:21] = True  # a 0.7 m convex block across the line of flight
    fx = _open_fixture(block)
    r = reactive_run(fx)
    assert r.reached, r.end
    assert np.abs(r.xy[:, 1]).max() > 0.35  # it went around the block
    cells = LocalMapSpec().grid.to_cell(r.xy)
    assert not fx.obstacles[cells[:, 0], cells[:, 1]].any()


@needs_navground
def test_the_figure_has_three_rows_of_five(results):
    from vinescout.experiments.fixtures import fixtures_figure

    fig = fixtures_figure(results)
    axes = fig.axes
    assert len(axes) == 15
    grids = {ax.get_subplotspec().get_geometry()[:2] for ax in axes}
    assert grids == {(3, 5)}
    titles = [ax.get_title() for ax in sorted(axes, key=lambda a: a.get_subplotspec().num1)]
    assert titles[0].startswith("A / W") and titles[5].startswith("A / S") and titles[10].startswith("A / reactive")
    assert sum(ax.get_legend() is not None for ax in axes) == 1


@needs_navground
def test_results_serialise_with_the_cli_keys(results):
    d = json.loads(json.dumps({k: fr.to_dict() for k, fr in results.items()}))
    assert list(d) == ["A", "B", "C", "D", "E"]
    for name, row in d.items():
        for metric in ("W", "S"):
            assert (row[metric]["cost"], row[metric]["expanded"], row[metric]["b*"]) == CLI_NUMBERS[name][metric]
        assert row["reactive"]["end"] == "stuck" and "steps" in row["reactive"]
        assert row["description"] == FIXTURES[name]().description
    # the fixture maps are not modified by the experiment
    assert (results["A"].fixture.classes == FIXTURES["A"]().classes).all()
    assert results["A"].fixture.classes[START] == CellClass.GLOBAL_PATH
