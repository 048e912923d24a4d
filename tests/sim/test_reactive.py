"""The reactive baseline (navground's HLBehavior) in the closed loop: what it is fed, what
it answers, and how it flies the small aisle worlds."""

from __future__ import annotations

import importlib.util
import math
import sys

import numpy as np
import pytest

from tests.sim.conftest import aisle_world, straight_plan
from vinescout.geometry import Pose
from vinescout.sensing.tof import ToFFrame, ToFSensor, ToFSpec, ZoneStatus
from vinescout.sim import EndReason, MissionInfo, Observation, PlanStatus, make_planner, planner_names, run_episode
from vinescout.sim.planners.reactive import NEEDS_NAVGROUND, ReactivePlanner, frame_segments
from vinescout.world.model import BARREL_HEIGHT, BARREL_RADIUS, Circle, World

FOOTPRINT = 0.065
needs_navground = pytest.mark.skipif(importlib.util.find_spec("navground") is None, reason="needs navground")


def _frame(row3: list[float], pose: Pose, other_rows: float = 1.5) -> ToFFrame:
    """A frame whose row 3 holds ``row3`` (NaN invalid, inf no target) and every other
    row a target at ``other_rows``, which the planner must ignore."""
    d = np.full((8, 8), other_rows)
    st = np.full((8, 8), ZoneStatus.VALID, dtype=np.uint8)
    r = np.asarray(row3, dtype=float)
    st[3, np.isnan(r)] = ZoneStatus.INVALID
    st[3, np.isposinf(r)] = ZoneStatus.NO_TARGET
    d[3] = np.where(np.isfinite(r), r, np.nan)
    return ToFFrame(d, st, pose)


def _mission(world: World, plan, tof: ToFSpec = ToFSpec()) -> MissionInfo:
    return MissionInfo(world, plan.path, plan.waypoints, plan.waypoint_index, tof, 1.0, 0.3, 360.0)


def _observe(pose: Pose, frame: ToFFrame, route: np.ndarray) -> Observation:
    return Observation(0.0, pose, frame, 1, np.array([True, False]), route, 0.0, False)


@needs_navground
def test_reactive_is_registered():
    assert "reactive" in planner_names()
    assert isinstance(make_planner("reactive"), ReactivePlanner)


def test_without_navground_construction_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "navground", None)  # makes `import navground` fail
    with pytest.raises(ImportError, match=r"planner 'reactive' needs navground \(pip install 'vinescout\[sim\]'\)"):
        ReactivePlanner()
    with pytest.raises(ImportError, match="needs navground"):
        make_planner("reactive")
    assert NEEDS_NAVGROUND == "planner 'reactive' needs navground (pip install 'vinescout[sim]')"


@pytest.mark.parametrize("mount_x", [0.0, 0.04])
def test_segments_are_the_valid_zones_of_row_3_on_their_arcs(mount_x):
    tof = ToFSpec(mount_x=mount_x)
    pose = Pose(1.0, 2.0, 1.0, 0.3)
    row3 = [1.0, np.nan, np.inf, 2.0, 2.0, 3.5, np.nan, 0.5]
    seg = frame_segments(_frame(row3, pose), pose, tof)
    valid = [0, 3, 4, 5, 7]
    assert seg.shape == (len(valid), 2, 2)
    origin = np.array([1.0 + mount_x * math.cos(0.3), 2.0 + mount_x * math.sin(0.3)])
    el = math.radians(45.0 / 16)  # row 3 looks 2.8125 deg up
    half = math.radians(45.0 / 16)
    for s, j in zip(seg, valid):
        rel = s - origin
        np.testing.assert_allclose(np.hypot(rel[:, 0], rel[:, 1]), row3[j] * math.cos(el), rtol=1e-12)
        az = math.radians(22.5 - (j + 0.5) * 45.0 / 8)  # zone j's centre, col 0 leftmost
        np.testing.assert_allclose(np.arctan2(rel[:, 1], rel[:, 0]), [0.3 + az + half, 0.3 + az - half], atol=1e-12)
    # zones 3 and 4 read the same range: their chords join into one wall
    np.testing.assert_allclose(seg[1, 1], seg[2, 0], atol=1e-12)


@needs_navground
def test_the_behavior_is_given_exactly_those_segments():
    plan = straight_plan(0.5, 6.5, 1.4, spacing=3.0)
    pl = ReactivePlanner()
    pl.reset(_mission(aisle_world(), plan), np.random.default_rng(0))
    pose = Pose(2.0, 1.4, 1.0, 0.1)
    frame = _frame([np.inf, 3.0, 2.5, np.nan, 2.5, 3.0, np.inf, np.inf], pose)
    res = pl.update(_observe(pose, frame, plan.path))
    given = np.array([[o.p1, o.p2] for o in pl.behavior.environment_state.line_obstacles])
    np.testing.assert_allclose(given, frame_segments(frame, pose), atol=1e-5)  # navground keeps float32
    assert len(given) == 4 and len(pl.behavior.environment_state.static_obstacles) == 0
    assert res.status is PlanStatus.NEW and res.info["segments"] == 4


def test_segments_of_a_real_scan_lie_on_the_barrel_face():
    d = 1.2  # the barrel spans +-28 deg from here: it fills the 45 deg row
    world = World((-1.0, -3.0, 5.0, 3.0), barrels=(Circle(d, 0.0, BARREL_RADIUS, BARREL_HEIGHT),))
    pose = Pose(0.0, 0.0, 1.0, 0.0)
    seg = frame_segments(ToFSensor(rng=None).scan(world, pose), pose)
    assert len(seg) == 8
    rh = np.hypot(seg[:, 0, 0], seg[:, 0, 1])
    # the two central zones read the barrel's nearest point (through the lowest sub-ray)
    np.testing.assert_allclose(rh[3:5], d - BARREL_RADIUS, rtol=2e-3)
    assert np.all(np.diff(rh[:4]) < 0) and np.all(np.diff(rh[4:]) > 0)  # nearer toward the middle
    # each zone reads its nearest return, so its chord lies on the barrel's face: in front of
    # it up to the < 1 cm the sensor's sub-rays, 0.94 deg inside the zone edges, miss
    gap = np.hypot(seg[..., 0] - d, seg[..., 1]) - BARREL_RADIUS
    assert -0.01 < gap.min() and gap.max() < 0.05


@needs_navground
def test_the_command_is_a_short_route_along_the_velocity_looking_where_it_goes():
    plan = straight_plan(0.5, 6.5, 1.4, spacing=3.0)
    pl = ReactivePlanner()
    pl.reset(_mission(aisle_world(), plan), np.random.default_rng(0))
    pose = Pose(2.0, 1.4, 1.0, 0.0)
    free = pl.update(_observe(pose, _frame([np.inf] * 8, pose), plan.path))
    assert free.status is PlanStatus.NEW and free.route.shape == (2, 4)
    np.testing.assert_allclose(free.route[0, :3], [2.0, 1.4, 1.0])
    np.testing.assert_allclose(free.route[1, :2], [2.5, 1.4], atol=1e-6)  # 1 m/s for eta = 0.5 s, at the waypoint
    assert free.route[:, 3] == pytest.approx([0.0, 0.0], abs=1e-6)
    # a wall 1 m ahead across the left half: it veers right, slower, and yaws that way
    wall = pl.update(_observe(pose, _frame([1.0] * 5 + [np.inf] * 3, pose), plan.path))
    step = wall.route[1, :2] - wall.route[0, :2]
    heading = math.atan2(step[1], step[0])
    assert -math.radians(22.5) <= heading < -0.05 and wall.route[1, 3] == pytest.approx(heading, abs=1e-6)


@needs_navground
def test_the_command_is_in_the_world_frame_whatever_the_yaw():
    plan = straight_plan(0.5, 6.5, 1.4, spacing=3.0)  # next waypoint (3.5, 1.4)
    pl = ReactivePlanner()
    pl.reset(_mission(aisle_world(), plan), np.random.default_rng(0))
    for yaw in (-0.3, 0.0, 0.2, 0.4):
        pose = Pose(2.0, 1.2, 1.0, yaw)
        res = pl.update(_observe(pose, _frame([np.inf] * 8, pose), plan.path))
        step = res.route[1, :2] - res.route[0, :2]
        # straight at the waypoint where it lies in the view, else the view's nearest edge
        want = float(np.clip(math.atan2(0.2, 1.5), yaw - math.radians(22.5), yaw + math.radians(22.5)))
        assert math.atan2(step[1], step[0]) == pytest.approx(want, abs=0.01), yaw


@needs_navground
def test_a_wall_filling_the_view_close_ahead_holds_the_drone():
    """The local minimum: every heading it may take is blocked, so HL commands zero."""
    plan = straight_plan(0.5, 6.5, 1.4, spacing=3.0)
    pl = ReactivePlanner()
    pl.reset(_mission(aisle_world(), plan), np.random.default_rng(0))
    pose = Pose(2.0, 1.4, 1.0, 0.0)
    res = pl.update(_observe(pose, _frame([0.2] * 8, pose), plan.path))
    assert res.status is PlanStatus.NO_PLAN and res.kind == "blocked" and res.info["speed"] == 0.0


@needs_navground
def test_reactive_completes_the_empty_aisle(aisle_plan):
    r = run_episode(aisle_world(), aisle_plan, "reactive", seed=0)
    assert r.end_reason is EndReason.COMPLETE, r.metrics()
    assert r.waypoints_reached == r.waypoints_total == 7 and r.no_plans == 0
    assert 11.7 < r.flight_time_s < 12.5
    assert np.abs(r.trajectory[:, 2] - 1.4).max() < 0.02  # the rows at the view's edges do not push it


@needs_navground
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reactive_steers_around_a_barrel_that_blocks_part_of_the_aisle(seed):
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    world = aisle_world(barrels=((5.0, 1.85),))  # covers the midline; the way is to its right
    assert run_episode(world, plan, "B", seed=seed).collided
    r = run_episode(world, plan, "reactive", seed=seed)
    assert r.end_reason is EndReason.COMPLETE and not r.collided, r.metrics()
    xy = r.trajectory[:, 1:3]
    i = np.argmin(abs(xy[:, 0] - 5.0))
    assert xy[i, 1] < 1.85 - BARREL_RADIUS - FOOTPRINT  # abeam, on the barrel's right
    clearance = np.hypot(xy[:, 0] - 5.0, xy[:, 1] - 1.85).min() - BARREL_RADIUS - FOOTPRINT
    assert clearance > 0.05
