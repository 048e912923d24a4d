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
