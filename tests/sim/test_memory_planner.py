"""WM: it passes where the paper's memoryless W, whose field of view sees a barrel only in
part, does not; its memory keeps surfaces and forgets blips; recovery and the
base-station replan happen in that order; the base station never knows a barrel the
drone has not measured."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.sim.conftest import aisle_world, straight_plan
from vinescout.geometry import Pose
from vinescout.grid import CellClass
from vinescout.sensing.localmap import LocalMap, LocalMapSpec
from vinescout.sim import EndReason, EpisodeConfig, make_planner, run_episode
from vinescout.sim.planners.base import MissionInfo, Observation
from vinescout.sim.planners.memory import WorldMemory
from vinescout.sensing.tof import ToFSensor, ToFSpec
from vinescout.world.model import BARREL_RADIUS


@pytest.mark.parametrize("bx, seed", [(5.0, 1)])
def test_wm_passes_a_barrel_in_the_middle_of_the_aisle_where_w_does_not(bx, seed):
    """A barrel on the midline leaves 0.54 m on each side; close to it the 45 deg view sees
    a sliver, and the memoryless W (in this layout and seed) routes into its unseen flank."""
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    world = aisle_world(barrels=((bx, 1.4),))
    w = run_episode(world, plan, "W", seed=seed)
    assert w.end_reason in (EndReason.COLLISION, EndReason.STUCK)
    wm = run_episode(world, plan, "WM", seed=seed)
    assert wm.end_reason is EndReason.COMPLETE, wm.metrics()
    i = np.argmin(abs(wm.trajectory[:, 1] - bx))
    assert abs(wm.trajectory[i, 2] - 1.4) > BARREL_RADIUS + 0.065


@pytest.mark.parametrize("seed, expected", [(0, [2]), (1, []), (2, [2])])
def test_a_waypoint_inside_an_unexpected_barrel_is_skipped_not_the_flight_ended(seed, expected):
    """Nothing on a real field keeps an unexpected obstacle off the waypoints. The barrel
    here stands on the third of five waypoints: WM tries its remedies, then aims at the
    next one, so the flight ends at the last waypoint with only that one missed, said in a
    ``skip_waypoint`` replan, and without touching the barrel (seed 1's detour comes within
    reach of the fourth waypoint on its own, which the episode counts, so no skip is needed)."""
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)  # waypoints at x = 0.5, 3.5, 6.5, 9.5, 12.5
    r = run_episode(aisle_world(barrels=((6.5, 1.4),)), plan, "WM", seed=seed)
    assert r.end_reason is EndReason.PATH_END, r.metrics()
    assert np.flatnonzero(np.isnan(r.reached_t)).tolist() == [2]
    skipped = [e.info["skipped"] for e in r.events if e.kind in ("replan", "no_plan") and "skipped" in e.info]
    assert skipped == expected


def test_memory_keeps_a_surface_and_forgets_a_blip():
    lm_spec = LocalMapSpec()
    mem = WorldMemory((0.0, 0.0, 10.0, 10.0))
    grid = lm_spec.grid
    lm = LocalMap(np.zeros((40, 40), np.uint8), grid, Pose(1.0, 5.0, 1.0, 0.0), lm_spec)
    wall = np.zeros((40, 40), bool)
    wall[15:25, 20] = True  # 2 m ahead
    blip = np.zeros((40, 40), bool)
    blip[20, 10] = True  # 1 m ahead, once
    free = np.zeros((40, 40), bool)
    free[15:25, :20] = True
    mem.update(lm, wall | blip, np.zeros_like(free))
    for _ in range(5):  # later frames see through the blip, and the wall again
        mem.update(lm, wall, free)
    got = mem.sample(lm, mem.obstacle_mask())
    assert got[wall].all() and not got[blip].any()
    assert mem.sample(lm, mem.free_mask())[20, 10]


def _mission(world, plan):
    return MissionInfo(world.with_barrels(()), plan.path, plan.waypoints, plan.waypoint_index, ToFSpec(), 1.0,
                       0.3, 360.0)


def test_the_base_station_knows_only_what_was_measured():
    world = aisle_world(barrels=((5.5, 1.4),))
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    wm = make_planner("WM")
    wm.reset(_mission(world, plan), np.random.default_rng(0))
    assert not wm.memory.obstacle_mask().any()
    obs = Observation(0.0, Pose(3.5, 1.4, 1.0, 0.0), None, 2, np.zeros(5, bool), plan.path, 0.0, False)
    res = wm._global_replan(obs, None)
    xy = res.route[:, :2]
    d = np.hypot(xy[:, 0] - 5.5, xy[:, 1] - 1.4)
    assert d.min() < BARREL_RADIUS  # straight through the barrel it has never seen
    # once it has seen the barrel, the base station routes around it
    sensor = ToFSensor(ToFSpec(), None)
    for x in (2.0, 2.5, 3.0, 3.5):
        frame = sensor.scan(world, Pose(x, 1.4, 1.0, 0.0))
        wm.local_map(Observation(0.0, frame.pose, frame, 2, np.zeros(5, bool), plan.path, 0.0, False))
    face = wm.memory.grid.to_cell(np.array([5.5 - BARREL_RADIUS + 0.03, 1.4]))
    assert wm.memory.obstacle_mask()[face[0], face[1]]  # the barrel's face is remembered
    res = wm._global_replan(obs, None)
    xy = res.route[:, :2]
    assert np.hypot(xy[:, 0] - 5.5, xy[:, 1] - 1.4).min() > BARREL_RADIUS


def test_static_rows_are_in_the_local_map_before_they_are_seen():
    world = aisle_world()
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    wm = make_planner("WM")
    wm.reset(_mission(world, plan), np.random.default_rng(0))
    frame = ToFSensor(ToFSpec(), None).scan(world, Pose(3.0, 1.4, 1.0, 0.0))
    lm = wm.local_map(Observation(0.0, frame.pose, frame, 1, np.zeros(5, bool), plan.path, 0.0, False))
    # the canopy edges at y = 0.3 and 2.5 (1.1 m to each side), right beside the drone,
    # outside the 45 deg view
    assert lm.classes[20 - 12, 2] == CellClass.OBSTACLE and lm.classes[20 + 12, 2] == CellClass.OBSTACLE
    assert lm.classes[20, 2] != CellClass.OBSTACLE


def test_a_closed_aisle_goes_stuck_then_recovery_then_base_station():
    # two barrels close the aisle at x = 6: the next waypoint is behind them
    world = aisle_world(barrels=((6.0, 0.85), (6.0, 1.95)))
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    r = run_episode(world, plan, "WM", seed=0)
    kinds = [e.info.get("route") for e in r.events if e.kind == "replan"]
    assert "recovery_turn" in kinds and "global_replan" in kinds
    assert kinds.index("recovery_turn") < kinds.index("global_replan")
    assert not r.collided
    assert r.end_reason in (EndReason.COMPLETE, EndReason.GAVE_UP, EndReason.PATH_END, EndReason.STUCK)


def _measured_obstacle(wm, xy, half: int = 0) -> None:
    """Write a remembered obstacle at world point ``xy`` (as many frames' hits would), over
    the cell and ``half`` cells around it."""
    r, c = wm.memory.grid.to_cell(np.asarray(xy, float))
    wm.memory.logodds[r - half:r + half + 1, c - half:c + half + 1] = wm.memory.clamp


def test_cells_flown_through_are_never_obstacles_in_the_local_map():
    """A conservative hit or a grazing arc painted on the drone's own trail must not wall
    it into a pocket: the trail stays free, the static map (a row) does not."""
    world = aisle_world()
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    wm = make_planner("WM")
    wm.reset(_mission(world, plan), np.random.default_rng(0))
    sensor = ToFSensor(ToFSpec(), None)
    for x in (2.0, 2.4, 2.8):  # flying east along the aisle leaves a trail
        frame = sensor.scan(world, Pose(x, 1.4, 1.0, 0.0))
        wm.local_map(Observation(0.0, frame.pose, frame, 1, np.zeros(5, bool), plan.path, 0.0, False))
    _measured_obstacle(wm, (2.4, 1.4), half=1)  # over the trail
    _measured_obstacle(wm, (2.4, 0.9), half=1)  # beside it
    frame = sensor.scan(world, Pose(2.9, 1.4, 1.0, np.pi))  # turned back to look at the trail
    obs = Observation(0.0, frame.pose, frame, 1, np.zeros(5, bool), plan.path, 0.0, False)
    lm = wm.local_map(obs)
    cls = lambda x, y: lm.classes[tuple(lm.from_world(np.array([[x, y]]))[0])]  # noqa: E731
    on_trail = wm.memory.sample(lm, wm.memory.flown)
    assert on_trail.sum() >= 5
    assert not (lm.classes[on_trail] == CellClass.OBSTACLE).any()
    assert cls(2.4, 0.9) == CellClass.OBSTACLE
    wm.memory.flown[:] = True  # even a trail over the row (a pose estimate off by metres)
    lm = wm.local_map(obs)
    assert cls(2.4, 0.0) == CellClass.OBSTACLE  # leaves the rows known before the flight


def test_the_base_station_opens_a_gap_the_grown_map_closes():
    """Two barrels 0.25 m apart across the aisle's only way: grown by a cell for the drone's
    width the map is closed, as measured it is not, so the base station still finds the gap
    (and goes through it, the one way there is)."""
    world = aisle_world()
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    wm = make_planner("WM")
    wm.reset(_mission(world, plan), np.random.default_rng(0))
    g = wm.memory.grid
    rr, cc = np.nonzero(~wm.static)
    xy = g.to_metric(np.stack([rr, cc], 1))
    wall = (np.abs(xy[:, 0] - 6.0) < 0.06) & ~(np.abs(xy[:, 1] - 1.4) < 0.13)
    wm.memory.logodds[rr[wall], cc[wall]] = wm.memory.clamp  # a wall across x = 6 with a 0.25 m slot
    obs = Observation(0.0, Pose(3.5, 1.4, 1.0, 0.0), None, 3, np.zeros(5, bool), plan.path, 0.0, False)
    res = wm._global_replan(obs, None)
    assert res.kind == "global_replan", res.kind
    at_wall = res.route[np.argmin(np.abs(res.route[:, 0] - 6.0)), :2]
    assert abs(at_wall[1] - 1.4) < 0.15
    # the slot measured shut as well (a conservative hit): closed, unless the drone has flown it
    _measured_obstacle(wm, (6.0, 1.4), half=1)
    assert wm._global_replan(obs, None).kind == "global_no_route"
    for x in np.arange(5.0, 7.01, 0.1):
        wm.memory.visit(np.array([x, 1.42]))
    res = wm._global_replan(obs, None)
    assert res.kind == "global_replan"


def test_wmo_reorders_round_a_closed_aisle_and_reaches_more_than_wm():
    """Env 3 at 10 %, seed 17: an aisle closes and WM goes round to the waypoint past it;
    WMO's base station takes a shorter order of the waypoints left (at least 20 m shorter
    on its map), reaches waypoints out of the plan's order, and more of them in the
    battery. The same seed gives the same flight (the order is solved deterministically)."""
    from vinescout.mission.scenario import ScenarioConfig, build_scenario

    sc = build_scenario(ScenarioConfig("env3", 10.0, 17))
    wm = run_episode(sc.world, sc.plan, "WM", seed=17)
    wmo = run_episode(sc.world, sc.plan, "WMO", seed=17)
    assert wmo.waypoints_reached >= wm.waypoints_reached + 10
    assert not wmo.collided and not wm.collided
    reorders = [e for e in wmo.events if e.kind == "replan" and "reordered" in e.info]
    assert reorders
    order = [e.info["index"] for e in wmo.events if e.kind == "waypoint"]
    assert order != sorted(order)  # visited out of the plan's order
    again = run_episode(sc.world, sc.plan, "WMO", seed=17)
    assert np.array_equal(again.reached_t, wmo.reached_t, equal_nan=True)


def test_wmo_aims_past_reached_waypoints_but_not_past_all_before_a_far_one():
    """WMO scores any waypoint whenever reached, so a leg that crosses a waypoint far ahead
    in its order says nothing of those before it: the target stays; one within the
    episode's window ahead moves it on, as the in-order rule does."""
    from vinescout.sim.planners.memory_order import OrderingMemoryPlanner

    p = OrderingMemoryPlanner()
    p.order = np.array([3, 0, 1, 2, 4, 5, 6, 7, 8, 9])
    p.cursor = 0
    obs = Observation(0.0, Pose(0, 0, 1, 0), None, 0, np.zeros(10, dtype=bool), np.zeros((1, 4)), 0.0, False)
    reached = np.zeros(10, dtype=bool)
    reached[3] = True  # the first in the flown order
    assert p._in_order(dataclasses.replace(obs, reached=reached)).next_waypoint == 1
    reached[9] = True  # far ahead in the flown order (position 9)
    out = p._in_order(dataclasses.replace(obs, reached=reached))
    assert out.next_waypoint == 1 and out.reached[9] and out.reached[0]
    reached[2] = True  # position 3, within the window after the target: 0 and 1 are missed
    assert p._in_order(dataclasses.replace(obs, reached=reached)).next_waypoint == 4


def test_wmo_hands_over_the_reached_first_then_the_shortest_order_left():
    """A plan that zig-zags along a 40 m aisle (x = 1, 3, 35, 5, 33, 7, 31, 9): with the first
    two and the fifth reached, the drone at x = 3.5 and its target already past the fifth,
    the base station's order of the rest is 5, 7, 9, 31, 35 (31.5 m against 109.5 m). What
    it hands over: the reached ones first in their order, then that order; the mission's
    waypoints and their indices into the new path follow it; the target is the first one
    left; the first leg ends there."""
    from vinescout.planning.coverage import CoverageSpec
    from vinescout.sim.planners.memory_order import OrderingMemoryPlanner

    xs = np.array([1.0, 3.0, 35.0, 5.0, 33.0, 7.0, 31.0, 9.0])
    legs = [np.linspace(a, b, int(round(abs(b - a) / 0.1)) + 1)[1:] for a, b in zip(xs, xs[1:])]
    px = np.concatenate([xs[:1], *legs])
    path = np.column_stack([px, np.full(len(px), 1.4), np.ones(len(px)), np.zeros(len(px))])
    index = np.r_[0, np.cumsum([len(leg) for leg in legs])]
    from vinescout.planning.coverage import CoveragePlan

    plan = CoveragePlan(path[index].copy(), path, index, (), 0, 0, 0, CoverageSpec())
    p = OrderingMemoryPlanner()
    p.reset(_mission(aisle_world(length=40.0), plan), np.random.default_rng(0))
    p.cursor = 5  # past the fifth, reached on the way
    p.skip_to = 6  # a skip in the old order means nothing in the new one
    reached = np.zeros(8, dtype=bool)
    reached[[0, 1, 4]] = True
    obs = Observation(10.0, Pose(3.5, 1.4, 1.0, 0.0), None, 5, reached, plan.path, 0.0, False)
    res = p._global_replan(obs, None)
    assert res.kind == "global_replan" and res.info["reordered"] == 5
    assert (p.skip_to, p.global_tries) == (0, 1)  # a reorder is one of the base station's tries
    assert p.order.tolist() == [0, 1, 4, 3, 5, 7, 6, 2]
    assert p.cursor == 3 and p.reorders == 1
    np.testing.assert_array_equal(p.mission.waypoints, plan.waypoints[p.order])
    wi = p.mission.waypoint_index
    assert len(wi) == 8 and wi[:3].tolist() == [0, 0, 0] and (np.diff(wi[3:]) > 0).all()
    np.testing.assert_allclose(p.mission.global_path[wi[3:], :2], plan.waypoints[p.order[3:], :2], atol=1e-9)
    np.testing.assert_allclose(res.route[-1, :2], [5.0, 1.4], atol=1e-9)
    assert p._in_order(obs).next_waypoint == 3  # the plan's mask, seen in the new order
    # an order no shorter by the gain is not taken
    q = OrderingMemoryPlanner(reorder_gain_m=80.0)
    q.reset(_mission(aisle_world(length=40.0), plan), np.random.default_rng(0))
    q.cursor = 5
    q._global_replan(obs, None)
    assert q.order.tolist() == list(range(8)) and q.reorders == 0


def test_wm_keeps_the_papers_rules_and_wmo_turns_on_the_time_savers():
    """WM's base station plans on its local costs (W) and waits out the stuck rule; WMO asks
    the base station after 0.5 s without a route, on distance-first costs; a keyword wins."""
    from vinescout.planning.costs import METRIC_W
    from vinescout.sim.planners.memory import BASE_STATION_COSTS

    wm, wmo = make_planner("WM"), make_planner("WMO")
    assert (wm.hold_to_base_s, wm.base_scheme) == (None, METRIC_W)
    assert (wmo.hold_to_base_s, wmo.base_scheme) == (0.5, BASE_STATION_COSTS)
    assert make_planner("WMO", hold_to_base_s=None).hold_to_base_s is None
    world = aisle_world()
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    for p, free, unknown in ((wm, 25.0, 50.0), (wmo, 0.0, 0.3)):
        p.reset(_mission(world, plan), np.random.default_rng(0))
        seen = p.memory.grid.to_cell(np.array([2.0, 1.4]))
        p.memory.seen[seen[0], seen[1]] = True
        p.memory.logodds[seen[0], seen[1]] = -1.0
        costs = p._global_costs(p.static.copy(), ())
        away = p.memory.grid.to_cell(np.array([9.0, 1.4]))
        assert (costs[seen[0], seen[1]], costs[away[0], away[1]]) == (free, unknown)


def test_a_held_drone_asks_the_base_station_before_any_random_recovery():
    """The closed aisle of the test above: with ``hold_to_base_s`` the first remedy is the
    base station's route, asked half a second into a hold without a local route, where WM
    waits 6 s and turns at random twice first."""
    world = aisle_world(barrels=((6.0, 0.85), (6.0, 1.95)))
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    r = run_episode(world, plan, make_planner("WM", hold_to_base_s=0.5), seed=0)
    replans = [e for e in r.events if e.kind == "replan" and e.info.get("route") in ("recovery_turn", "global_replan")]
    assert replans and replans[0].info["route"] == "global_replan"
    held = [e.t for e in r.events if e.kind == "no_plan"]
    assert any(replans[0].t - 0.7 <= t <= replans[0].t - 0.4 for t in held)
    assert not r.collided


def test_wmo_goes_back_for_waypoints_its_route_passed_by():
    """Env 2 at 10 %, seed 3: ways round reach waypoints past some the drone could not get
    to yet, which the order then counts as passed by. At the order's end WMO goes back for
    them as an order of their own and reaches all 28, where hovering out the battery left 26."""
    from vinescout.mission.scenario import ScenarioConfig, build_scenario

    sc = build_scenario(ScenarioConfig("env2", 10.0, 3))
    with_sweep = run_episode(sc.world, sc.plan, "WMO", seed=3)
    without = run_episode(sc.world, sc.plan, make_planner("WMO", sweeps=0), seed=3)
    assert (with_sweep.waypoints_reached, without.waypoints_reached) == (28, 26)
    assert not with_sweep.collided


@pytest.mark.parametrize("name, options, words", [
    ("WM", {"stuck_after_s": -1.0}, "stuck_after_s must be a finite number > 0"),
    ("WM", {"recoveries": 1.5}, "recoveries must be a whole number >= 0"),
    ("WM", {"hold_to_base_s": float("nan")}, "hold_to_base_s must be a finite number >= 0 or None"),
    ("WM", {"base_scheme": "W"}, "base_scheme must be a CostScheme or None"),
    ("WMO", {"sweeps": -1}, "sweeps must be a whole number >= 0"),
    ("WMO", {"reorder_gain_m": None}, "reorder_gain_m must be a finite number >= 0"),
    ("WMO", {"order_time_limit_s": 0}, "order_time_limit_s must be a finite number > 0"),
])
def test_memory_planner_options_out_of_range_are_refused_by_name(name, options, words):
    from vinescout.errors import VinescoutError

    with pytest.raises(VinescoutError, match=f"planner '{name}': {words}"):
        make_planner(name, **options)


def _wm(world=None, plan=None, **options):
    world = aisle_world() if world is None else world
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0) if plan is None else plan
    wm = make_planner("WM", **options)
    wm.reset(_mission(world, plan), np.random.default_rng(0))
    return wm, world, plan


def test_memory_counts_a_cell_hit_and_seen_free_in_one_frame_as_hit_and_clamps_its_log_odds():
    lm_spec = LocalMapSpec()
    mem = WorldMemory((0.0, 0.0, 10.0, 10.0))
    lm = LocalMap(np.zeros((40, 40), np.uint8), lm_spec.grid, Pose(1.0, 5.0, 1.0, 0.0), lm_spec)
    cell, none = np.zeros((40, 40), bool), np.zeros((40, 40), bool)
    cell[20, 20] = True
    mem.update(lm, cell, cell)
    assert mem.sample(lm, mem.logodds)[20, 20] == pytest.approx(mem.hit)
    for _ in range(20):
        mem.update(lm, cell, none)
    assert mem.logodds.max() == pytest.approx(mem.clamp)  # a surface seen often, not unbounded
    for _ in range(40):
        mem.update(lm, none, cell)
    assert mem.logodds.min() == pytest.approx(-mem.clamp)
    for _ in range(5):  # ... so a few hits bring back what 40 misses cleared
        mem.update(lm, cell, none)
    assert mem.sample_obstacle(lm)[20, 20]


def test_the_global_path_is_cheap_only_where_it_has_been_seen_free():
    """A barrel 2 m ahead on the path: the path cells in front of it are GLOBAL_PATH, the
    ones behind it (never seen) are UNKNOWN, so a detour cannot rejoin through them."""
    wm, world, plan = _wm(aisle_world(barrels=((4.0, 1.4),)))
    frame = ToFSensor(ToFSpec(), None).scan(world, Pose(2.0, 1.4, 1.0, 0.0))
    lm = wm.local_map(Observation(0.0, frame.pose, frame, 1, np.zeros(5, bool), plan.path, 0.0, False))
    cls = lambda x: lm.classes[tuple(lm.from_world(np.array([[x, 1.4]]))[0])]  # noqa: E731
    assert cls(2.8) == CellClass.GLOBAL_PATH
    assert cls(3.95 + BARREL_RADIUS) == CellClass.UNKNOWN


def test_a_recovery_step_stops_a_tenth_short_of_the_first_blocked_cell():
    wm, _, _ = _wm()
    spec = LocalMapSpec()
    classes = np.full((40, 40), CellClass.FREE, np.uint8)
    classes[:, 5] = CellClass.OBSTACLE  # body x in [0.5, 0.6)
    pose = Pose(3.0, 1.4, 1.0, np.pi / 2)
    lm = LocalMap(classes, spec.grid, pose, spec)
    obs = Observation(0.0, pose, None, 1, np.zeros(5, bool), np.zeros((1, 4)), 0.0, True)
    res = wm._recovery_step(obs, lm)
    assert res.kind == "recovery_step" and res.info["length"] == pytest.approx(0.4)
    np.testing.assert_allclose(res.route[-1, :2], [3.0, 1.8], atol=1e-9)  # north, the way it faces
    classes[:, 1] = CellClass.SAFETY  # blocked at 0.1 m: no step at all
    assert wm._recovery_step(obs, dataclasses.replace(lm, classes=classes)).kind == "recovery_blocked"


def test_the_base_station_route_ends_on_the_waypoint_and_keeps_static_obstacles_under_a_trail():
    wm, _, plan = _wm()
    obs = Observation(0.0, Pose(3.5, 1.4, 1.0, 0.0), None, 3, np.zeros(5, bool), plan.path, 0.0, False)
    res = wm._global_replan(obs, None)
    np.testing.assert_array_equal(res.route[-1, :2], plan.waypoints[3, :2])  # not its cell's centre
    np.testing.assert_array_equal(res.route[0, :2], [3.5, 1.4])
    wm.memory.flown[:] = True  # a trail everywhere (a pose estimate off by metres)
    assert wm._base_station_obstacles(1)[wm.static].all()  # the rows known before the flight stay


def test_wm_skips_at_most_as_far_as_the_episode_still_counts():
    wm, world, plan = _wm()
    frame = ToFSensor(ToFSpec(), None).scan(world, Pose(3.5, 1.4, 1.0, 0.0))
    obs = Observation(0.0, frame.pose, frame, 2, np.zeros(5, bool), plan.path, 0.0, False)
    lm = wm.local_map(obs)
    assert wm._skip(obs, lm, episode_next=1).kind == "skip_waypoint"  # 3 is within the window after 1
    assert wm.skip_to == 3
    far = dataclasses.replace(obs, next_waypoint=3)
    assert wm._skip(far, lm, episode_next=1).status.value == "give_up"  # 4 is not


def test_each_remedy_gets_its_own_stuck_time_and_a_new_waypoint_restarts_them():
    world = aisle_world(barrels=((6.0, 0.85), (6.0, 1.95)))  # the closed aisle
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    r = run_episode(world, plan, "WM", seed=0)
    remedies = [e.t for e in r.events if e.kind == "replan" and e.info.get("route") in ("recovery_turn", "global_replan")]
    assert len(remedies) >= 3
    assert min(np.diff(remedies)) >= 6.0 - 0.1  # stuck_after_s between one remedy and the next
    wm, _, _ = _wm()
    wm.tries, wm.global_tries, wm.progress_wp = 2, 6, 1
    obs = Observation(30.0, Pose(3.5, 1.4, 1.0, 0.0), None, 2, np.zeros(5, bool), plan.path, 0.0, False)
    assert not wm._stuck(obs) and (wm.tries, wm.global_tries) == (0, 0)


def test_a_held_drone_asks_the_base_station_no_more_often_than_allowed():
    world = aisle_world(barrels=((6.0, 0.85), (6.0, 1.95)))
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    r = run_episode(world, plan, make_planner("WM", hold_to_base_s=0.5, global_replans=0), seed=0,
                    config=EpisodeConfig(battery_s=40.0))
    kinds = [e.info.get("route") for e in r.events if e.kind == "replan"]
    assert "recovery_turn" in kinds and "global_replan" not in kinds


def _zigzag_plan():
    from vinescout.planning.coverage import CoveragePlan, CoverageSpec

    xs = np.array([1.0, 3.0, 35.0, 5.0, 33.0, 7.0, 31.0, 9.0])
    legs = [np.linspace(a, b, int(round(abs(b - a) / 0.1)) + 1)[1:] for a, b in zip(xs, xs[1:])]
    px = np.concatenate([xs[:1], *legs])
    path = np.column_stack([px, np.full(len(px), 1.4), np.ones(len(px)), np.zeros(len(px))])
    index = np.r_[0, np.cumsum([len(leg) for leg in legs])]
    return CoveragePlan(path[index].copy(), path, index, (), 0, 0, 0, CoverageSpec())


def test_wmo_orders_a_waypoint_beside_a_measured_obstacle_by_its_real_distance():
    """A barrel measured next to the waypoint at x = 5: grown by a cell for the drone's
    width it covers the waypoint's own cell, which must stay open, or the waypoint reads as
    unreachable and is put last (after the 30 m trip east)."""
    from vinescout.sim.planners.memory_order import OrderingMemoryPlanner

    plan = _zigzag_plan()
    p = OrderingMemoryPlanner()
    p.reset(_mission(aisle_world(length=40.0), plan), np.random.default_rng(0))
    _measured_obstacle(p, (5.0, 1.5))  # one cell north of the waypoint's
    p.cursor = 2
    reached = np.zeros(8, dtype=bool)
    reached[[0, 1]] = True
    obs = Observation(10.0, Pose(3.5, 1.4, 1.0, 0.0), None, 2, reached, plan.path, 0.0, False)
    assert p._global_replan(obs, None).kind == "global_replan"
    assert p.order.tolist()[2:4] == [3, 5]  # x = 5 first, then 7
    # the way there is the base station's route: the next frame's stuck check keeps it
    assert p.progress_wp == p.cursor == 2
    assert not p._stuck(p._in_order(dataclasses.replace(obs, t=10.1))) and p.base_route is not None


def test_wmo_skips_in_its_own_order_and_gives_up_only_at_its_last_waypoint():
    from vinescout.sim.planners.memory_order import OrderingMemoryPlanner

    plan = _zigzag_plan()
    world = aisle_world(length=40.0)
    p = OrderingMemoryPlanner()
    p.reset(_mission(world, plan), np.random.default_rng(0))
    frame = ToFSensor(ToFSpec(), None).scan(world, Pose(3.5, 1.4, 1.0, 0.0))
    obs = p._in_order(Observation(0.0, frame.pose, frame, 6, np.zeros(8, bool), plan.path, 0.0, False))
    lm = p.local_map(obs)
    six = dataclasses.replace(obs, next_waypoint=6)
    assert p._skip(six, lm, 6).kind == "skip_waypoint" and p.cursor == 7  # on to the last one
    last = dataclasses.replace(obs, next_waypoint=7)
    assert p._skip(last, lm, 7).status.value == "give_up"


def _bends(route: np.ndarray) -> int:
    d = np.diff(route[:, :2], axis=0)
    d = d[np.hypot(*d.T) > 1e-9]
    return int((np.abs(np.diff(np.unwrap(np.arctan2(d[:, 1], d[:, 0])))) > 1e-6).sum())


def test_wm_smooth_flies_string_pulled_base_station_routes():
    """With ``smooth``, WM's base-station route round a measured barrel has straight legs,
    not the grid's 45 deg staircase, and comes no nearer the barrel than A*'s own cells.
    Every planner flies A*'s cells by default (the paper's W, and WM: see its docstring)."""
    assert [make_planner(n).smooth for n in ("W", "S", "WM", "WMO")] == [False] * 4
    routes = {}
    for smooth in (True, False):
        wm, world, plan = _wm(world=aisle_world(barrels=((6.5, 1.4),)), smooth=smooth)
        _measured_obstacle(wm, (6.5, 1.4), half=4)
        obs = Observation(0.0, Pose(3.5, 1.4, 1.0, 0.0), None, 3, np.zeros(5, bool), plan.path, 0.0, False)
        res = wm._global_replan(obs, None)
        assert res.kind == "global_replan"
        routes[smooth] = res.route
    pulled, grid_route = routes[True], routes[False]
    np.testing.assert_array_equal(pulled[[0, -1], :2], grid_route[[0, -1], :2])
    assert _bends(pulled) < _bends(grid_route)
    def gap(r):
        return np.hypot(r[:, 0] - 6.5, r[:, 1] - 1.4).min()
    assert gap(pulled) >= gap(grid_route) - 0.1  # within a cell: the clearance rule is per cell
    assert np.hypot(*np.diff(pulled[:, :2], axis=0).T).sum() <= np.hypot(*np.diff(grid_route[:, :2], axis=0).T).sum()
