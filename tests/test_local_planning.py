import math
from dataclasses import dataclass

import numpy as np
import pytest

from vinescout.geometry import Pose, body_to_world
from vinescout.grid import CellClass, GridSpec
from vinescout.grid import local_source_cell as source_cell
from vinescout.planning.local import path_blocked, project_destination, replan
from vinescout.sensing.local_fixtures import FIXTURES


@dataclass(frozen=True)
class Map:
    classes: np.ndarray
    grid: GridSpec
    pose: Pose


BODY = GridSpec((0.0, -2.0), (40, 40))


def straight_path(pose: Pose, length: float = 6.0) -> np.ndarray:
    return body_to_world(pose, np.array([[0.0, 0.0], [length, 0.0]]))


def fixture_map(name: str, pose: Pose = Pose(5.0, 3.0, 1.0, 0.0)) -> Map:
    return Map(FIXTURES[name]().classes, BODY, pose)


def test_source_is_middle_of_rear_edge():
    assert source_cell(BODY) == (20, 0)


@pytest.mark.parametrize("name", sorted(FIXTURES))
def test_fixture_blocks_the_straight_path_and_w_s_detours_avoid_obstacles(name):
    m = fixture_map(name)
    assert path_blocked(m, straight_path(m.pose))
    target = body_to_world(m.pose, np.array([3.95, 0.05]))
    for metric in ("W", "S"):
        plan = replan(m, target, metric=metric)
        assert plan is not None
        assert tuple(plan.cells[0]) == (20, 0)
        cls = m.classes[plan.cells[1:, 0], plan.cells[1:, 1]]
        assert not np.any(cls == CellClass.OBSTACLE)
        assert plan.waypoints.shape == (len(plan.cells), 4)
        assert np.all(plan.waypoints[:, 2] == 1.0)
        np.testing.assert_allclose(plan.waypoints[0, :2], m.pose.xy)


def test_open_map_is_not_blocked_and_plan_follows_the_global_path():
    classes = np.full((40, 40), CellClass.FREE, np.uint8)
    classes[20, :] = CellClass.GLOBAL_PATH
    m = Map(classes, BODY, Pose(0.0, 0.0, 1.0, 0.0))
    assert not path_blocked(m, straight_path(m.pose))
    plan = replan(m, (3.95, 0.05), metric="W")
    assert plan.cost == pytest.approx(39.0)  # 39 unit steps along zero-cost global-path cells
    assert np.all(plan.cells[:, 0] == 20)


def test_rotated_pose_maps_body_forward_to_world_north():
    classes = np.full((40, 40), CellClass.FREE, np.uint8)
    pose = Pose(10.0, 10.0, 1.0, math.pi / 2)
    m = Map(classes, BODY, pose)
    plan = replan(m, (10.0, 13.0), metric="S")
    assert plan.destination == (20, 30)
    np.testing.assert_allclose(plan.waypoints[-1, :2], (10.05 - 0.1, 13.05), atol=0.11)
    assert plan.waypoints[0, 3] == pytest.approx(math.pi / 2, abs=0.2)


def test_destination_outside_the_map_is_clipped_on_the_drone_target_segment():
    classes = np.full((40, 40), CellClass.FREE, np.uint8)
    m = Map(classes, BODY, Pose(0.0, 0.0, 1.0, 0.0))
    assert project_destination(m, (10.0, 0.0)) == (20, 39)
    r, c = project_destination(m, (10.0, 10.0))
    assert r == 39 or c == 39


def test_destination_on_an_obstacle_moves_to_the_nearest_clear_cell():
    classes = np.full((40, 40), CellClass.FREE, np.uint8)
    classes[18:23, 28:33] = CellClass.SAFETY
    classes[20, 30] = CellClass.OBSTACLE
    m = Map(classes, BODY, Pose(0.0, 0.0, 1.0, 0.0))
    r, c = project_destination(m, BODY.to_metric((20, 30)))
    assert classes[r, c] == CellClass.FREE
    assert max(abs(r - 20), abs(c - 30)) == 3


def test_no_route_returns_none():
    classes = np.full((40, 40), CellClass.FREE, np.uint8)
    classes[:, 5] = CellClass.OBSTACLE
    m = Map(classes, BODY, Pose(0.0, 0.0, 1.0, 0.0))
    assert replan(m, (3.0, 0.0)) is None


def test_destination_is_always_a_cell_of_the_map():
    """Targets all round the drone, near and far, on the map's far edges and just behind it
    project to a cell inside the map. A target behind the drone is clipped onto the rear
    edge, x = 0, where a rounding error without the inward margin gives col -1, a cell
    numpy silently reads as col 39; a target exactly on the far edge (x = 4 m or y = 2 m)
    is outside the half-open map and must be clipped, not turned into col or row 40."""
    classes = np.full((40, 40), CellClass.FREE, np.uint8)
    m = Map(classes, BODY, Pose(0.0, 0.0, 1.0, 0.0))
    ang = np.linspace(-math.pi, math.pi, 721)
    targets = [R * np.array([math.cos(a), math.sin(a)]) for R in (3.0, 6.0, 12.0) for a in ang]
    targets += [np.array(p) for p in ((4.0, 0.05), (2.05, 2.0), (4.0, 2.0), (4.0, -2.0),
                                      (-2.7805714834329827, 1.5381528623252407),
                                      (-5.387155820125051, -8.959573978711807))]
    for t in targets:
        r, c = project_destination(m, t)
        assert 0 <= r < 40 and 0 <= c < 40, (t, (r, c))
    assert project_destination(m, (4.0, 0.05)) == (20, 39)
    assert project_destination(m, (2.05, 2.0)) == (39, 20)
    assert project_destination(m, (-2.7805714834329827, 1.5381528623252407)) == (20, 0)


def test_global_path_cells_on_a_non_square_map():
    """On a map with more columns than rows the path's cells are exactly the supercover of
    the body-frame path on that grid: rows and columns are not interchangeable (on the
    square 40x40 map a swap of the two would go unseen)."""
    from vinescout.geometry import world_to_body
    from vinescout.grid import polyline_cells
    from vinescout.planning.local import global_path_cells

    grid = GridSpec((0.0, -1.5), (30, 60))
    m = Map(np.full((30, 60), CellClass.FREE, np.uint8), grid, Pose(2.0, 1.0, 1.0, 0.3))
    path = body_to_world(m.pose, np.array([[0.0, 0.0], [5.5, 0.2], [3.0, 1.4], [1.0, -2.0]]))
    got = global_path_cells(m, path)
    np.testing.assert_array_equal(got, polyline_cells(grid, world_to_body(m.pose, path)))
    assert got[:, 1].max() == 55 and got[:, 0].max() == 28  # past col 29 of a 30x30 map
    classes = m.classes.copy()
    classes[:, 50] = CellClass.SAFETY  # only the wide map's far columns are on the path there
    assert path_blocked(Map(classes, grid, m.pose), path, include_safety=True)


def test_replan_waypoints_use_the_altitude_and_yaw_lookahead_asked_for():
    """The detour's waypoints fly at the altitude given, their yaw is ``lookahead_yaw`` of
    their own xy with the look-ahead given (a 1-step look-ahead turns at the bend, the
    default 5-step one earlier), and the metric is reported in upper case whatever case it
    was asked in."""
    from vinescout.geometry import lookahead_yaw

    m = fixture_map(min(FIXTURES))
    target = body_to_world(m.pose, np.array([3.95, 0.05]))
    p1 = replan(m, target, metric="w", altitude=2.5, yaw_lookahead=1)
    assert p1.metric == "W"
    assert np.all(p1.waypoints[:, 2] == 2.5)
    xy = p1.waypoints[:, :2]
    np.testing.assert_allclose(p1.waypoints[:, 3], lookahead_yaw(xy, 1, current_yaw=m.pose.yaw))
    p5 = replan(m, target, metric="W")
    np.testing.assert_array_equal(p5.cells, p1.cells)
    assert not np.allclose(p5.waypoints[:, 3], p1.waypoints[:, 3])
    assert replan(m, target, metric="s").metric == "S"
