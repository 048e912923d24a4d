import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vinescout.geometry import Pose, body_to_world, lookahead_yaw, wrap_angle, world_to_body
from vinescout.grid import GridSpec, polyline_cells, safety_ring

finite = st.floats(-100, 100, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(x=finite, y=finite, yaw=st.floats(-7, 7), px=finite, py=finite)
def test_world_body_round_trip(x, y, yaw, px, py):
    pose = Pose(x, y, 1.0, yaw)
    p = np.array([px, py])
    np.testing.assert_allclose(body_to_world(pose, world_to_body(pose, p)), p, atol=1e-9)


def test_body_forward_is_the_yaw_direction():
    pose = Pose(1.0, 2.0, 1.0, math.pi / 2)
    np.testing.assert_allclose(body_to_world(pose, np.array([1.0, 0.0])), [1.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(body_to_world(pose, np.array([0.0, 1.0])), [0.0, 2.0], atol=1e-12)  # left = west


def test_lookahead_yaw_uses_the_point_five_steps_ahead_or_the_last():
    xy = np.array([[i * 0.1, 0.0] for i in range(5)] + [[0.4, 0.1 * k] for k in range(1, 6)])
    yaw = lookahead_yaw(xy, 5)
    assert yaw[0] == pytest.approx(math.atan2(0.1, 0.4))  # point 5 is (0.4, 0.1)
    assert yaw[6] == pytest.approx(math.pi / 2)  # only the last point is ahead, straight north
    assert yaw[-1] == pytest.approx(yaw[-2])
    assert lookahead_yaw(np.zeros((1, 2))).shape == (1,)
    assert np.all(np.isfinite(lookahead_yaw(np.zeros((3, 2)))))


def test_wrap_angle():
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(0.5) == pytest.approx(0.5)


def test_gridspec_conversions_round_trip_and_cover():
    g = GridSpec.covering(-1.0, 2.0, 3.05, 4.0)
    assert g.shape == (20, 41)
    cells = np.array([[0, 0], [19, 40], [7, 13]])
    np.testing.assert_array_equal(g.to_cell(g.to_metric(cells)), cells)
    assert g.to_cell((-1.0, 2.0)).tolist() == [0, 0]
    assert g.to_cell((-0.95, 2.0999)).tolist() == [0, 0]
    assert list(g.contains(np.array([[0, 0], [20, 0], [-1, 3]]))) == [True, False, False]
    with pytest.raises(ValueError, match="empty box"):
        GridSpec.covering(0, 0, 0, 1)


def test_polyline_cells_horizontal_and_clipped():
    g = GridSpec((0.0, 0.0), (10, 10), 0.1)
    cells = polyline_cells(g, np.array([[-1.0, 0.55], [0.35, 0.55]]))
    assert sorted(map(tuple, cells)) == [(5, c) for c in range(4)]
    assert len(polyline_cells(g, np.array([[2.0, 2.0], [3.0, 3.0]]))) == 0


def test_safety_ring_is_a_chebyshev_band():
    occ = np.zeros((9, 9), bool)
    occ[4, 4] = True
    ring = safety_ring(occ, 2)
    assert ring.sum() == 25 - 1 and not ring[4, 4]
    assert not safety_ring(np.zeros((3, 3), bool), 2).any()


def test_a_path_without_extent_keeps_the_current_heading():
    assert lookahead_yaw(np.array([[2.0, 3.0]]), 5, current_yaw=1.2).tolist() == [1.2]
    assert lookahead_yaw(np.array([[2.0, 3.0]] * 4), 5, current_yaw=-2.0).tolist() == [-2.0] * 4
    assert lookahead_yaw(np.array([[2.0, 3.0]])).tolist() == [0.0]


def test_a_one_cell_detour_keeps_the_drones_yaw():
    from dataclasses import dataclass

    from vinescout.grid import CellClass, GridSpec
    from vinescout.planning.local import replan

    @dataclass(frozen=True)
    class Map:
        classes: np.ndarray
        grid: GridSpec
        pose: Pose

    m = Map(np.full((40, 40), CellClass.FREE, np.uint8), GridSpec((0.0, -2.0), (40, 40)), Pose(5.0, 5.0, 1.0, 2.5))
    p = replan(m, (5.0, 5.0))  # the target is the drone's own cell
    assert len(p.cells) == 1 and p.waypoints[0, 3] == 2.5


def test_polyline_window_keeps_a_segment_longer_than_the_window():
    """A rejoin route starts with one straight segment from the drone to the global path,
    which can be longer than the 12 m checked ahead: the window must still hold that
    segment (it held only its start, so an obstacle on it went unseen and the drone flew
    into a vine row)."""
    from vinescout.geometry import polyline_window

    route = np.array([[20.0, 6.6], [36.0, 8.8], [35.9, 8.8]])
    got = polyline_window(route, 2.5, 12.0)
    np.testing.assert_array_equal(got, route[:2])
    # a dense path: the vertex before the start and the first one past the end
    dense = np.column_stack([np.arange(0.0, 10.01, 0.5), np.zeros(21)])
    got = polyline_window(dense, 1.2, 3.0)
    assert got[0, 0] == 1.0 and got[-1, 0] == 4.5
    assert len(polyline_window(dense, 20.0, 3.0)) == 1  # past the end: the last vertex


def test_lookahead_yaw_is_exact_up_to_the_last_point():
    """Every point's yaw looks at the point ``steps`` ahead, or at the last point once fewer
    than ``steps`` remain, so the points just before the end of an L-shaped path already
    point along its last leg (north); the last point keeps the yaw of the one before."""
    xy = np.array([[i * 0.1, 0.0] for i in range(5)] + [[0.4, 0.1 * k] for k in range(1, 6)])
    n = len(xy)
    want = [math.atan2(*(xy[min(i + 5, n - 1)] - xy[i])[::-1]) for i in range(n - 1)]
    want.append(want[-1])
    np.testing.assert_allclose(lookahead_yaw(xy, 5), want, atol=1e-12)
    assert lookahead_yaw(xy, 5)[-2:].tolist() == [math.pi / 2, math.pi / 2]


def test_repeated_points_take_the_heading_of_the_next_move():
    """A point whose look-ahead vector is zero (repeated points, as a route that waits in
    place has) takes the yaw of the point after it, back to the very first point: a
    drone starting on repeated points must face its first real move, not yaw 0 (east)."""
    north = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 1.0], [0.0, 2.0]])
    np.testing.assert_allclose(lookahead_yaw(north, 1), [math.pi / 2] * 5)
    bend = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    np.testing.assert_allclose(lookahead_yaw(bend, 1), [0.0, math.pi / 2, math.pi / 2, math.pi / 2])


def test_arc_lengths_of_4dof_waypoints_use_only_x_and_y():
    """Coverage paths and missions are (x, y, z, yaw) rows; their length along the route is
    the planar one: altitude and yaw changes add nothing."""
    from vinescout.geometry import arc_lengths

    wp = np.array([[0.0, 0.0, 1.0, 0.0], [3.0, 0.0, 2.0, 1.5], [3.0, 4.0, 0.5, -3.0]])
    np.testing.assert_array_equal(arc_lengths(wp), [0.0, 3.0, 7.0])
    np.testing.assert_array_equal(arc_lengths(wp), arc_lengths(wp[:, :2]))


def test_polyline_window_at_vertices_and_before_the_start():
    """Exact edges of the window on a path with a vertex every 0.5 m: a window starting on
    a vertex starts there (the segment behind it, already flown, is not checked for
    obstacles); one ending on a vertex keeps the vertex after it ("the one just after");
    a window starting before the path's first vertex starts at that vertex."""
    from vinescout.geometry import polyline_window

    dense = np.column_stack([np.arange(0.0, 10.01, 0.5), np.zeros(21)])
    got = polyline_window(dense, 1.0, 3.0)
    np.testing.assert_array_equal(got[:, 0], np.arange(1.0, 4.51, 0.5))
    got = polyline_window(dense, -2.0, 3.0)
    np.testing.assert_array_equal(got[:, 0], [0.0, 0.5, 1.0, 1.5])
