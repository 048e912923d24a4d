"""The seen-corridor guard: the speed cap a corridor's first unknown cell sets, the
planner-neutral cap the loop applies, the frames' cones a memory counts as looked at, and
WM with ``guard`` in flight: it stops short of unseen space and looks, never deadlocks on
an open aisle, and rounds the barrel whose unseen flank a string-pulled WM hits."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tests.sim.conftest import aisle_world, straight_plan
from vinescout.errors import VinescoutError
from vinescout.geometry import Pose
from vinescout.grid import GridSpec
from vinescout.sensing.localmap import LocalMap, LocalMapSpec
from vinescout.sim import EndReason, EpisodeConfig, make_planner, run_episode
from vinescout.sim.guard import corridor_speed
from vinescout.sim.planners.base import PlanResult, PlanStatus
from vinescout.sim.planners.local_astar import WeightedPlanner
from vinescout.sim.planners.memory import WorldMemory
from vinescout.sim.tracker import RouteTracker
from vinescout.sim.types import DroneState

GRID = GridSpec.covering(0.0, 0.0, 4.0, 2.0, 0.1)
R, MARGIN, ACCEL = 0.065, 0.05, 2.0  # reach 0.115 m


def _cap(known, xy, route, start=0.0):
    route = np.asarray(route, dtype=float)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route[:, :2], axis=0).T))])
    return corridor_speed(known, GRID, np.asarray(xy, float), route, start, along, radius=R, margin=MARGIN,
                          accel=ACCEL, horizon=3.0)


def _known_but(*cells):
    known = np.ones(GRID.shape, bool)
    for r, c in cells:
        known[r, c] = False
    return known


def test_the_first_unknown_cell_on_the_corridor_sets_the_braking_cap():
    """Route along y = 1.05 from x = 0.55; the unknown cell spans x 1.5-1.6: the first
    sample (every 0.05 m) whose 0.115 m disc meets its square is x = 1.40, 0.85 m ahead,
    so the cap is sqrt(2 * 2 * (0.85 - 0.05))."""
    route = [[0.55, 1.05], [3.55, 1.05]]
    assert _cap(np.ones(GRID.shape, bool), (0.55, 1.05), route) == (math.inf, None)
    known = _known_but((10, 15))
    v, cell = _cap(known, (0.55, 1.05), route)
    assert v == pytest.approx(math.sqrt(2 * ACCEL * (0.85 - MARGIN)), abs=1e-9)
    assert cell == pytest.approx([1.55, 1.05])
    # the same "known" as a function of the cells asked for
    v2, cell2 = _cap(lambda r, c: known[r, c], (0.55, 1.05), route)
    assert v2 == v and tuple(cell2) == tuple(cell)


@pytest.mark.parametrize("row, swept", [(11, True), (12, False), (8, False), (9, True)])
def test_a_cell_beside_the_route_counts_when_its_square_meets_the_grown_footprint(row, swept):
    """Rows 11 (y 1.1-1.2) and 9 (y 0.9-1.0) are 0.05 m from the route's line, inside the
    0.115 m reach; rows 12 and 8, 0.15 m away, are not."""
    v, _ = _cap(_known_but((row, 20)), (0.55, 1.05), [[0.55, 1.05], [3.55, 1.05]])
    assert math.isfinite(v) is swept


def test_cells_under_the_drones_grown_footprint_are_left_out():
    """(11, 6) spans x 0.6-0.7, y 1.1-1.2: 0.071 m from the drone, within its 0.115 m reach."""
    assert _cap(_known_but((11, 6)), (0.55, 1.05), [[0.55, 1.05], [3.55, 1.05]])[0] == math.inf
    assert _cap(_known_but((11, 7)), (0.55, 1.05), [[0.55, 1.05], [3.55, 1.05]])[0] < math.inf


def test_the_corridor_starts_at_the_drone_not_at_the_routes_point():
    """The route's point at ``start`` 2 cm behind the drone: a cell behind the drone within
    reach of that point (0.113 m) but not of the drone (0.128 m) is not ahead."""
    assert _cap(_known_but((11, 4)), (0.60, 1.02), [[0.58, 1.02], [3.58, 1.02]])[0] == math.inf


def test_corridor_speed_refuses_bad_arguments():
    with pytest.raises(VinescoutError, match="known has shape"):
        corridor_speed(np.ones((3, 3), bool), GRID, np.zeros(2), np.zeros((2, 4)), 0.0, np.zeros(2),
                       radius=R, margin=MARGIN, accel=ACCEL, horizon=1.0)
    with pytest.raises(VinescoutError, match="accel must be a finite number > 0"):
        _ = corridor_speed(np.ones(GRID.shape, bool), GRID, np.zeros(2), np.zeros((2, 4)), 0.0, np.zeros(2),
                           radius=R, margin=MARGIN, accel=0.0, horizon=1.0)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), True, "1"])
def test_a_plan_result_refuses_a_bad_speed_limit(bad):
    with pytest.raises(VinescoutError, match="speed_limit"):
        PlanResult(PlanStatus.KEEP, speed_limit=bad)
    PlanResult(PlanStatus.KEEP, speed_limit=0.0)
    PlanResult(PlanStatus.KEEP, speed_limit=math.inf)


def test_the_tracker_caps_its_speed_and_a_stop_keeps_the_route_yaw():
    t = RouteTracker(np.array([[0.0, 0.0, 1.0, 0.0], [5.0, 0.0, 1.0, 0.0]]), 1.0, 0.2)
    s = DroneState(t=0.0, x=0.0, y=0.0, z=1.0, yaw=0.0)
    assert math.hypot(*(lambda c: (c.vx, c.vy))(t.command(s))) == pytest.approx(1.0)
    t.speed_cap = 0.3
    assert math.hypot(*(lambda c: (c.vx, c.vy))(t.command(s))) == pytest.approx(0.3)
    # a turn on the spot 5 cm from its point: left alone, the tracker turns to the point
    # (behind the drone); told to stop, it brakes and takes the route's yaw
    turn = RouteTracker(np.array([[0.0, 0.0, 1.0, 1.0]]), 1.0, 0.2)
    off = DroneState(t=0.0, x=0.05, y=0.0, z=1.0, yaw=0.0)
    assert abs(turn.command(off).yaw) == pytest.approx(math.pi)
    turn.speed_cap = 0.0
    c = turn.command(off)
    assert (c.vx, c.vy, c.yaw) == (0.0, 0.0, 1.0)


class _Capped(WeightedPlanner):
    """W whose every answer caps the speed at 0.4 m/s."""

    def reset(self, mission, rng):
        return dataclasses.replace(super().reset(mission, rng), speed_limit=0.4)

    def update(self, obs):
        return dataclasses.replace(super().update(obs), speed_limit=0.4)


def test_the_loop_applies_every_answers_speed_limit(aisle_plan):
    free = run_episode(aisle_world(), aisle_plan, WeightedPlanner(), seed=0)
    capped = run_episode(aisle_world(), aisle_plan, _Capped(), seed=0)
    assert free.trajectory[:, 5].max() > 0.95
    assert capped.end_reason is EndReason.COMPLETE
    assert capped.trajectory[:, 5].max() <= 0.4 + 1e-9
    assert capped.trajectory[-1, 0] > 1.5 * free.trajectory[-1, 0]


def test_memory_looks_at_the_cells_in_front_of_each_zones_return():
    spec = LocalMapSpec()
    mem = WorldMemory((0.0, 0.0, 10.0, 10.0))
    lm = LocalMap(np.zeros(spec.grid.shape, np.uint8), spec.grid, Pose(1.0, 5.0, 1.0, 0.0), spec)
    fov = math.radians(45.0)
    ranges = np.array([np.nan, np.inf, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5])  # left to right

    def looked(bx, by):
        rc = mem.grid.to_cell((1.0 + bx, 5.0 + by))
        return bool(mem.looked[rc[0], rc[1]])

    mem.look(lm, ranges, fov, 1.0)
    assert looked(0.35, 0.0) and not looked(0.75, 0.0)  # in front of a 0.5 m return; behind it
    # the second zone from the left (11-17 deg) saw nothing: looked up to the reach only
    assert looked(0.85, 0.85 * math.tan(math.radians(14))) and not looked(1.25, 1.25 * math.tan(math.radians(14)))
    assert not looked(0.8, 0.8 * math.tan(math.radians(20)))  # the invalid zone: nothing
    assert not looked(0.3, 0.3)  # outside the field of view


def test_guard_is_a_switch():
    with pytest.raises(VinescoutError, match="guard must be true or false, got 'yes'"):
        make_planner("WM", guard="yes")
    assert make_planner("WMO(guard=true)").guard is True and make_planner("WM").guard is False


def test_guarded_wm_looks_before_it_moves_and_still_completes_an_open_aisle(aisle_plan):
    """At take-off nothing beside the drone has been seen: it turns to look before moving.
    The guard must not deadlock: the aisle is flown to its end, the looks are few."""
    r = run_episode(aisle_world(), aisle_plan, make_planner("WM(guard=true)"), seed=0)
    assert r.end_reason is EndReason.COMPLETE, r.metrics()
    looks = [e for e in r.events if e.kind == "replan" and e.info.get("route") == "look"]
    assert 1 <= len(looks) <= 6
    assert looks[0].t == 0.0


def test_the_guard_stops_a_string_pulled_wm_hitting_the_unseen_flank_of_a_barrel():
    """Env 3 at 10 %, seed 9: string-pulled WM rounds barrel 77 with it 50-90 deg off its
    heading and hits it at 19.6 s; with the guard it slows for the flank it has not seen,
    turns to it and passes."""
    from vinescout.mission.scenario import ScenarioConfig, build_scenario

    s = build_scenario(ScenarioConfig(env="env3", barrel_percent=10.0, seed=9))
    config = EpisodeConfig(battery_s=30.0)
    bare = run_episode(s.world, s.plan, make_planner("WM(smooth=true)"), seed=9, config=config)
    assert bare.end_reason is EndReason.COLLISION and bare.collision_with == "barrel 77"
    guarded = run_episode(s.world, s.plan, make_planner("WM(smooth=true;guard=true)"), seed=9, config=config)
    assert guarded.end_reason is EndReason.BATTERY and guarded.waypoints_reached > bare.waypoints_reached


def test_guarded_wm_caps_its_speed_short_of_a_cell_known_occupied_and_of_one_unknown(aisle_plan):
    """Everything seen but one cell on the path whose square begins 1.0 m ahead: measured
    occupied, the bare footprint (0.065 m) meets it at the sample 0.95 m ahead (samples
    every 0.05 m) and the cap brakes to it; unknown, the grown one (0.115 m) meets it at
    0.90 m and the cap ends 0.05 m short of that."""
    from vinescout.sim.planners.base import MissionInfo, Observation
    from vinescout.sensing.tof import ToFSpec

    world = aisle_world()
    mission = MissionInfo(world, aisle_plan.path, aisle_plan.waypoints, aisle_plan.waypoint_index, ToFSpec(), 1.0,
                          0.3, 360.0)
    wm = make_planner("WM(guard=true)")
    wm.reset(mission, np.random.default_rng(0))
    mem = wm.memory
    mem.seen[:] = True
    x0, y0 = aisle_plan.path[0, :2]  # (0.5, 1.4)
    cell = tuple(mem.grid.to_cell((x0 + 1.0 + 0.05, y0)))  # the cell spanning x0 + 1.0 .. x0 + 1.1
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(aisle_plan.path[:, :2], axis=0).T))])
    obs = Observation(0.0, Pose(float(x0), float(y0), 1.0, 0.0), None, 0, np.zeros(len(aisle_plan.waypoints), bool),
                      aisle_plan.path, 0.0, False, along)
    keep = PlanResult(PlanStatus.KEEP)
    assert wm._guarded(obs, keep).speed_limit == math.inf
    mem.logodds[cell] = 1.0
    assert wm._guarded(obs, keep).speed_limit == pytest.approx(math.sqrt(2 * 2.0 * 0.95), abs=1e-6)
    mem.logodds[cell] = 0.0
    mem.seen[cell] = False
    assert wm._guarded(obs, keep).speed_limit == pytest.approx(math.sqrt(2 * 2.0 * (0.90 - 0.05)), abs=1e-6)


def test_a_look_resumes_its_route_where_it_began_not_on_a_later_pass_nearby():
    """The route spikes 0.8 m out to a waypoint and back past where the look began (nearer
    the drone than the route's start): the resumed route still flies the spike."""
    from vinescout.sim.planners.base import Observation

    out = np.linspace(0.0, 0.8, 9)
    xs = np.r_[out, out[::-1][1:], np.zeros(5)]
    ys = np.r_[np.zeros(9), np.full(8, 0.02), np.linspace(0.1, 0.5, 5)]  # back 2 cm to the side
    route = np.column_stack([xs, ys, np.ones(len(xs)), np.zeros(len(xs))])
    wm = make_planner("WM(guard=true)")
    wm.resume, wm.mode = (route, "global"), "look"
    obs = Observation(1.0, Pose(0.0, 0.015, 1.0, 0.0), None, 0, np.zeros(1, bool), route[:1], 0.0, True)
    res = wm._resume_after_look(obs)
    assert wm.mode == "global" and res.kind == "look_resume"
    assert res.route[:, 0].max() == pytest.approx(0.8) and len(res.route) == len(route)
