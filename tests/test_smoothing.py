"""String pulling of A* paths: straight where allowed, never a dearer class or a closer pass."""

import math

import numpy as np
import pytest

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose
from vinescout.grid import CellClass, GridSpec, polyline_cells
from vinescout.planning.astar import astar
from vinescout.planning.costs import cell_costs
from vinescout.planning.local import replan
from vinescout.planning.smoothing import obstacle_clearance, resample_polyline, shortcut_path
from vinescout.sensing.localmap import LocalMap, LocalMapSpec


def _grid(n=40, cell=0.1):
    return GridSpec(origin=(0.0, 0.0), cell=cell, shape=(n, n))


def _path_xy(grid, costs, a, b):
    res = astar(costs, a, b)
    assert res.path is not None
    return grid.to_metric(res.path)


def _length(xy):
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def _cells_of(grid, xy):
    return polyline_cells(grid, xy)


def _bends(xy):
    """Vertices where the polyline changes direction."""
    d = np.diff(xy[:, :2], axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return int((np.abs(np.diff(np.unwrap(h))) > 1e-6).sum())


def test_staircase_in_open_space_becomes_the_straight_line():
    g = _grid()
    costs = np.full(g.shape, 25.0)  # metric W in free space: A* takes 45 deg steps
    xy = _path_xy(g, costs, (2, 2), (12, 32))
    assert len(xy) > 3
    out = shortcut_path(xy, g, costs, obstacle_clearance(np.isinf(costs)))
    np.testing.assert_array_equal(out[0], xy[0])
    np.testing.assert_array_equal(out[-1], xy[-1])
    assert _length(out) == pytest.approx(math.hypot(*(xy[-1] - xy[0])), abs=1e-9)
    assert _length(out) < _length(xy) - 0.2
    steps = np.hypot(*np.diff(out, axis=0).T)
    assert steps.max() <= g.cell + 1e-9  # resampled at the cell size


def _pulled_round(block: tuple[slice, slice], polyline: list) -> tuple:
    """A polyline (resampled at 0.1 m) round an obstacle block on a uniform grid, pulled:
    (obstacle, clearance, path, pulled path, the path's smallest clearance)."""
    g = _grid()
    obstacle = np.zeros(g.shape, dtype=bool)
    obstacle[block] = True
    costs = np.where(obstacle, np.inf, 1.0)
    clearance = obstacle_clearance(obstacle)
    xy = resample_polyline(np.array(polyline), 0.1)
    out = shortcut_path(xy, g, costs, clearance)
    return obstacle, clearance, xy, out, clearance[tuple(_cells_of(g, xy).T)].min()


def test_never_closer_to_an_obstacle_than_the_path():
    # round a wall's lower end, 5 cells off it, and back up on the other side
    obstacle, clearance, xy, out, before = _pulled_round(
        (slice(10, 30), slice(18, 22)), [[1.25, 2.0], [1.25, 0.45], [2.65, 0.45], [2.65, 2.0]])
    cells = _cells_of(_grid(), out)
    assert not obstacle[cells[:, 0], cells[:, 1]].any()
    assert clearance[cells[:, 0], cells[:, 1]].min() >= before  # a chord under the wall's end would pass nearer


def test_a_corner_around_a_barrel_is_not_cut():
    # a detour that keeps 5 cells off a barrel's corner
    _, clearance, xy, out, before = _pulled_round((slice(18, 22), slice(18, 22)), [[1.0, 0.5], [2.7, 0.5], [2.7, 3.0]])
    assert before >= 5
    after = clearance[tuple(_cells_of(_grid(), out).T)].min()
    assert after >= before  # without the clearance rule the chord passes ~2 cells from the barrel
    assert _length(out) < _length(xy)


def test_the_shortcut_keeps_out_of_a_dearer_class():
    g = _grid()
    cls = np.full(g.shape, CellClass.FREE, dtype=np.uint8)
    cls[12:28, 15:25] = CellClass.UNKNOWN  # unseen space A* goes round
    costs = cell_costs(cls, "W")
    a, b = (20, 2), (20, 37)
    xy = _path_xy(g, costs, a, b)
    assert (costs[tuple(_cells_of(g, xy).T)] <= 25.0).all()
    out = shortcut_path(xy, g, costs, obstacle_clearance(cls == CellClass.OBSTACLE))
    assert costs[tuple(_cells_of(g, out).T)].max() <= 25.0
    assert _length(out) <= _length(xy) + 1e-9


def test_short_paths_and_bad_shapes():
    g = _grid()
    costs = np.zeros(g.shape)
    clearance = obstacle_clearance(np.zeros(g.shape, dtype=bool))
    assert np.isinf(clearance).all()
    two = np.array([[0.5, 0.5], [1.0, 1.0]])
    np.testing.assert_array_equal(shortcut_path(two, g, costs, clearance), two)
    with pytest.raises(VinescoutError, match="grid's shape"):
        shortcut_path(np.zeros((4, 2)), g, costs[:-1], clearance)
    with pytest.raises(VinescoutError, match=r"\(N, 2\)"):
        shortcut_path(np.zeros((4, 3)), g, costs, clearance)
    with pytest.raises(VinescoutError, match="step"):
        shortcut_path(np.zeros((4, 2)), g, costs, clearance, step=0.0)


def test_points_off_the_grid_are_kept():
    g = _grid()
    costs = np.zeros(g.shape)
    xy = np.array([[-1.0, 0.5], [0.5, 0.5], [1.0, 1.0], [1.5, 0.5], [9.0, 0.5]])
    out = shortcut_path(xy, g, costs, obstacle_clearance(np.zeros(g.shape, dtype=bool)))
    for p in xy[[0, -1]]:
        assert np.min(np.hypot(*(out - p).T)) == 0.0


def _barrel_map():
    spec = LocalMapSpec()
    n = spec.n
    grid = spec.grid
    cls = np.full((n, n), CellClass.FREE, dtype=np.uint8)
    cls[n // 2, :] = CellClass.GLOBAL_PATH  # the path straight ahead (body +x)
    cls[n // 2 - 3:n // 2 + 4, 12:19] = CellClass.SAFETY
    cls[n // 2 - 1:n // 2 + 2, 14:17] = CellClass.OBSTACLE
    return LocalMap(cls, grid, Pose(0.0, 0.0, 1.0, 0.0), spec)


def test_replan_smooth_flies_fewer_bends_through_the_same_classes():
    lm = _barrel_map()
    target = (3.5, 0.0)
    grid_plan = replan(lm, target, "W")
    smooth = replan(lm, target, "W", smooth=True)
    np.testing.assert_array_equal(smooth.cells, grid_plan.cells)  # A*'s own path is kept
    np.testing.assert_array_equal(smooth.waypoints[[0, -1], :2], grid_plan.waypoints[[0, -1], :2])
    assert _bends(smooth.waypoints) < _bends(grid_plan.waypoints)
    costs = cell_costs(lm.classes, "W")
    worst = costs[grid_plan.cells[:, 0], grid_plan.cells[:, 1]].max()
    cells = polyline_cells(lm.grid, smooth.waypoints[:, :2])  # world = body at this pose
    assert costs[cells[:, 0], cells[:, 1]].max() <= worst
    assert np.isfinite(smooth.waypoints[:, 3]).all()


def test_replan_smooth_has_no_float32_reference():
    with pytest.raises(VinescoutError, match="float32"):
        replan(_barrel_map(), (3.5, 0.0), "W", smooth=True, float32=True)


def test_coverage_legs_round_known_barrels_are_string_pulled():
    """``plan_coverage(smooth=True)``: the same waypoints, a path no longer and with fewer
    bends, that still keeps the drone's body off every known barrel (no cell of it is one
    the flight may not enter)."""
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.planning.coverage import flight_occupancy, plan_coverage
    from vinescout.world.raster import world_grid

    sc = build_scenario(ScenarioConfig(env="env2", barrel_percent=10.0, seed=3))
    grid_plan = plan_coverage(sc.world, sc.plan.spec, known_barrels=True)
    pulled = plan_coverage(sc.world, sc.plan.spec, known_barrels=True, smooth=True)
    np.testing.assert_array_equal(pulled.waypoints[:, :2], grid_plan.waypoints[:, :2])
    assert _bends(pulled.path) < _bends(grid_plan.path)
    assert pulled.length < grid_plan.length
    grid = world_grid(sc.world)
    blocked = flight_occupancy(sc.world, grid, pulled.waypoints[:, :2], known_barrels=True)
    cells = polyline_cells(grid, pulled.path[:, :2])
    assert not blocked[cells[:, 0], cells[:, 1]].any()
