"""The closed loop: end rules, reach rule, determinism, and the paper's planners on
worlds where the right answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.sim.conftest import aisle_world, estimate_errors, straight_plan
from vinescout.sim import EndReason, EpisodeConfig, PlanResult, PlanStatus, make_planner, run_episode
from vinescout.sim.backends.kinematic import FootprintChecker
from vinescout.sim.planners.base import KEEP, PLANNERS, register_planner
from vinescout.world.model import BARREL_RADIUS


def test_empty_aisle_every_planner_but_random_completes(aisle_plan):
    world = aisle_world()
    for name in ("B", "W", "S"):
        r = run_episode(world, aisle_plan, name, seed=0)
        assert r.end_reason is EndReason.COMPLETE, name
        assert r.waypoints_reached == r.waypoints_total == 7
        assert not r.collided and r.replans == 0
        # the last waypoint counts 0.3 m before it: 11.7 m at 1 m/s plus the acceleration
        assert 11.7 < r.flight_time_s < 12.5
        assert np.all(np.diff(r.reached_t) > 0)  # reached in order along the aisle


def test_blind_hits_the_barrel_on_its_path(aisle_plan):
    world = aisle_world(barrels=((5.5, 1.4),))  # on the midline, between waypoints 4.5 and 6.5 m
    b = run_episode(world, aisle_plan, "B", seed=0)
    assert b.end_reason is EndReason.COLLISION and b.collision_with == "barrel 0"
    # the first control step (2 cm at 1 m/s) at which the footprint touches the barrel
    contact = 5.5 - BARREL_RADIUS - 0.065
    assert contact <= b.trajectory[-1, 1] <= contact + 0.021
    assert b.waypoints_reached == 3  # x = 0.5, 2.5, 4.5


@pytest.mark.parametrize("planner, dy", [("W", 0.4), ("W", 0.45), ("W", 0.55), ("S", 0.45)])
def test_local_routing_goes_around_a_barrel_that_blocks_the_path(planner, dy):
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    world = aisle_world(barrels=((5.0, 1.4 + dy),))  # covers the midline, free space to its right
    b = run_episode(world, plan, "B", seed=0)
    assert b.collided
    r = run_episode(world, plan, planner, seed=0)
    assert r.end_reason is EndReason.COMPLETE, r.metrics()
    assert r.replans >= 1
    # abeam the barrel the drone was to its right, clear of it by more than its own radius
    i = np.argmin(abs(r.trajectory[:, 1] - 5.0))
    assert r.trajectory[i, 2] < 1.4 + dy - BARREL_RADIUS - 0.065


def test_battery_end_and_exploring_share(aisle_plan):
    r = run_episode(aisle_world(), aisle_plan, "W", seed=0, config=EpisodeConfig(battery_s=5.0, exploring_s=3.0))
    assert r.end_reason is EndReason.BATTERY
    assert r.flight_time_s == pytest.approx(5.0, abs=1e-6)  # at the limit, not a step after it
    assert r.waypoints_reached == 3  # 0.5 (t=0), 2.5, 4.5 m
    assert r.waypoints_reached_exploring == 2


class _NeverPlans:
    name = "never"
    stuck_timeout_s = 4.0

    def reset(self, mission, rng):
        return PlanResult(PlanStatus.NEW, mission.global_path[:1])

    def update(self, obs):
        return PlanResult(PlanStatus.NO_PLAN) if obs.frame is not None else KEEP


def test_stuck_rule_ends_a_planner_that_finds_no_route(aisle_plan):
    r = run_episode(aisle_world(), aisle_plan, _NeverPlans(), seed=0)
    assert r.end_reason is EndReason.STUCK and r.blocked
    assert r.flight_time_s == pytest.approx(4.0, abs=0.021)
    assert r.no_plans >= 50  # one per frame at 15 Hz for 4 s
    assert r.waypoints_reached == 1


def test_random_wanders_until_the_battery_and_counts_waypoints_within_30_cm(aisle_plan):
    r = run_episode(aisle_world(), aisle_plan, "R", seed=3, config=EpisodeConfig(battery_s=30.0))
    assert r.end_reason in (EndReason.BATTERY, EndReason.COLLISION)
    tr = r.trajectory
    for i, w in enumerate(r.waypoints):
        d = np.hypot(tr[:, 1] - w[0], tr[:, 2] - w[1])
        assert np.isfinite(r.reached_t[i]) == bool((d <= 0.3 + 1e-9).any())


def test_same_seed_same_flight_and_noise_changes_it(aisle_plan):
    world = aisle_world(barrels=((5.5, 1.4),))
    a = run_episode(world, aisle_plan, "W", seed=1)
    b = run_episode(world, aisle_plan, "W", seed=1)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    noisy = EpisodeConfig(pose_noise_xy=0.02, pose_noise_yaw=0.01)
    c = run_episode(world, aisle_plan, "W", seed=1, config=noisy)
    d = run_episode(world, aisle_plan, "W", seed=2, config=noisy)
    assert not np.array_equal(c.trajectory, d.trajectory)


def test_yaw_faces_the_direction_of_travel_on_a_turn():
    """Env 1's coverage flight turns at every headland: the ToF keeps looking where the
    drone goes."""
    from vinescout.mission.scenario import ScenarioConfig, build_scenario

    sc = build_scenario(ScenarioConfig(env="env1", barrel_percent=0.0, seed=0))
    r = run_episode(sc.world, sc.plan, "W", seed=0)
    assert r.end_reason is EndReason.COMPLETE
    tr = r.trajectory
    v = np.diff(tr[:, 1:3], axis=0)
    moving = np.hypot(v[:, 0], v[:, 1]) > 0.015  # > 0.75 m/s
    heading = np.arctan2(v[moving, 1], v[moving, 0])
    err = np.angle(np.exp(1j * (heading - tr[:-1][moving, 4])))
    assert np.percentile(abs(err), 95) < math.radians(10)
    assert abs(err).max() < math.radians(45)


def test_footprint_checker_is_exact():
    world = aisle_world(barrels=((5.5, 1.4),))
    fc = FootprintChecker(world, 0.065)
    gap = BARREL_RADIUS + 0.065
    assert fc.hit(5.5 - gap - 1e-6, 1.4) is None
    assert fc.hit(5.5 - gap + 1e-6, 1.4) == "barrel 0"
    assert fc.hit(3.0, 0.3 + 0.065 + 1e-3) is None  # row 0 canopy edge at y = 0.3
    assert fc.hit(3.0, 0.3 + 0.065 - 1e-3) == "row 0"


def test_planner_registry_and_errors():
    assert {"B", "R", "W", "S"} <= set(PLANNERS) or make_planner("W")
    with pytest.raises(ValueError, match="unknown planner 'X'.*W"):
        make_planner("X")
    with pytest.raises(ValueError, match=r"unknown option\(s\) nonsense; it takes: "):
        make_planner("W", nonsense=1)

    @register_planner("test-hover")
    class Hover:
        name = "test-hover"
        stuck_timeout_s = 1.0

        def reset(self, mission, rng):
            return PlanResult(PlanStatus.NEW, mission.global_path[:1])

        def update(self, obs):
            return KEEP

    try:
        r = run_episode(aisle_world(), straight_plan(0.5, 4.5, 1.4), "test-hover")
        assert r.planner == "test-hover" and r.end_reason is EndReason.STUCK
    finally:
        PLANNERS.pop("test-hover")


def test_plan_result_validates_routes():
    with pytest.raises(ValueError, match="finite"):
        PlanResult(PlanStatus.NEW, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        PlanResult(PlanStatus.NEW, np.array([[0.0, np.nan, 1.0, 0.0]]))


def test_episode_config_refuses_bad_values():
    for bad in ({"battery_s": math.nan}, {"cruise_speed": 0}, {"pose_noise_xy": -1}, {"battery_s": 1e9},
                {"control_hz": 1e7}, {"max_replan_hz": 51.0}, {"cruise_speed": 1000.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            EpisodeConfig(**bad)
    # the step budget: what would be allocated is refused before the loop starts
    with pytest.raises(ValueError, match="control steps, more than MAX_EPISODE_STEPS"):
        EpisodeConfig(battery_s=86400.0, control_hz=100.0)
    EpisodeConfig(battery_s=86400.0, control_hz=50.0, max_replan_hz=50.0, cruise_speed=10.0)  # the limits themselves


@pytest.mark.parametrize("env", ["env1", "env2", "env3"])
@pytest.mark.parametrize("planner", ["W", "S"])
def test_no_barrels_w_and_s_reach_every_waypoint(env, planner):
    from vinescout.mission.scenario import ScenarioConfig, build_scenario

    s = build_scenario(ScenarioConfig(env, 0.0, 0))
    r = run_episode(s.world, s.plan, planner, seed=0)
    assert r.end_reason is EndReason.COMPLETE and r.waypoints_reached == len(s.plan.waypoints)
    assert r.replans == 0


def test_a_closed_tour_does_not_end_at_its_start():
    from vinescout.geometry import lookahead_yaw
    from vinescout.planning.coverage import CoveragePlan, CoverageSpec
    from vinescout.world.model import World

    corners = np.array([[1.0, 1.0], [5.0, 1.0], [5.0, 5.0], [1.0, 5.0], [1.0, 1.0]])
    xy = np.concatenate([np.linspace(a, b, 41)[:-1] for a, b in zip(corners[:-1], corners[1:])] + [corners[-1:]])
    path = np.column_stack([xy, np.ones(len(xy)), lookahead_yaw(xy)])
    idx = np.arange(0, len(xy), 20)
    plan = CoveragePlan(path[idx].copy(), path, idx, (), 0, 0, 0, CoverageSpec())
    r = run_episode(World((0.0, 0.0, 6.0, 6.0)), plan, "B", seed=0)
    assert r.end_reason is EndReason.COMPLETE and r.waypoints_reached == len(idx) == 9
    assert r.flight_time_s > 15.0  # the 16 m square, not t = 0
    assert r.reached_t[-1] == r.flight_time_s


def test_the_geofence_follows_a_concave_field():
    """An L-shaped field: flying across its notch leaves the field although it stays in
    the bounding box."""
    from shapely.geometry import Polygon

    from vinescout.geometry import lookahead_yaw
    from vinescout.planning.coverage import CoveragePlan, CoverageSpec
    from vinescout.world.model import World

    field = Polygon([(0, 0), (10, 0), (10, 3), (3, 3), (3, 10), (0, 10)])
    xy = np.column_stack([np.linspace(1.0, 9.0, 81), np.linspace(1.0, 9.0, 81)])  # the diagonal cuts the notch
    path = np.column_stack([xy, np.ones(len(xy)), lookahead_yaw(xy)])
    idx = np.array([0, 40, 80])
    plan = CoveragePlan(path[idx].copy(), path, idx, (), 0, 0, 0, CoverageSpec())
    r = run_episode(World((0.0, 0.0, 10.0, 10.0), boundary=field), plan, "B", seed=0)
    assert r.end_reason is EndReason.GEOFENCE
    x, y = r.trajectory[-1, 1:3]
    assert field.buffer(1.0).exterior.distance(__import__("shapely").Point(x, y)) < 0.05
    box = run_episode(World((0.0, 0.0, 10.0, 10.0)), plan, "B", seed=0)
    assert box.end_reason is EndReason.COMPLETE


def test_a_finished_detour_is_left_at_once_not_at_the_next_frame():
    """Between frames the loop calls the planner when a route ends (up to 50 Hz), so W
    rejoins the global path in the control step its detour ends."""
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    r = run_episode(aisle_world(barrels=((5.0, 1.85),)), plan, "W", seed=0)
    frame_steps, t, k = set(), 0.0, 0
    while t < r.flight_time_s + 1:  # the loop's 15 Hz frame schedule on its 50 Hz steps
        if k * 0.02 >= t - 1e-9:
            frame_steps.add(k)
            t += 1 / 15
        k += 1
    rejoins = [round(e.t / 0.02) for e in r.events if e.kind == "replan" and e.info.get("route") == "rejoin"]
    assert rejoins and any(s not in frame_steps for s in rejoins)


def test_the_tracker_passes_a_spike_to_a_waypoint_and_back():
    """A route that runs out to a waypoint and back along the same line (as a coverage plan
    made around known barrels does): the closest-point projection sees the two legs as one,
    so without counting the fold as flown the carrot flips between the tip and the return
    leg, the yaw with it, and the drone hovers there until the battery ends."""
    from vinescout.geometry import Pose
    from vinescout.sensing.tof import ToFSpec
    from vinescout.sim.backends.kinematic import KinematicBackend
    from vinescout.sim.tracker import RouteTracker
    from vinescout.world.model import World

    xy = [(39.05, 8.15), (39.05, 8.35), (39.05, 8.55), (39.05, 8.65), (39.15, 8.75), (39.0, 8.8), (39.15, 8.75),
          (39.05, 8.65), (38.95, 8.55), (38.85, 8.55), (38.75, 8.45)] + [(38.75 - 0.2 * i, 8.45) for i in range(1, 10)]
    route = np.array([(x, y, 1.0, 0.0) for x, y in xy])
    route[:, 3] = [math.pi / 2] * 4 + [2.8] * 3 + [-2.4] * 3 + [math.pi] * (len(xy) - 10)
    config = EpisodeConfig()
    be = KinematicBackend()
    state = be.reset(World((30.0, 0.0, 40.0, 10.0)), Pose(39.05, 8.15, 1.0, math.pi / 2), config, ToFSpec(),
                     np.random.default_rng(0))
    tracker = RouteTracker(route, config.cruise_speed, config.lookahead)
    for _ in range(int(20 / config.dt)):
        if tracker.done(state):
            break
        state = be.step(tracker.command(state), config.dt)
    assert tracker.done(state), (state.x, state.y, tracker.progress, tracker.length)
    assert state.t < 10.0


def test_the_drone_turns_to_where_it_goes_when_the_route_yaw_points_elsewhere():
    """A route whose yaw column looks back the way it came (a detour's last cells can): the
    tracker turns the ToF to the direction of travel, so the drone flies on instead of
    creeping sideways or stopping."""
    from vinescout.geometry import Pose
    from vinescout.sensing.tof import ToFSpec
    from vinescout.sim.backends.kinematic import KinematicBackend
    from vinescout.sim.tracker import RouteTracker
    from vinescout.world.model import World

    route = np.array([(x, 1.0, 1.0, math.pi) for x in np.arange(0.0, 6.01, 0.1)])  # east, yaw west
    config = EpisodeConfig()
    be = KinematicBackend()
    state = be.reset(World((-1.0, -1.0, 8.0, 3.0)), Pose(0.0, 1.0, 1.0, 0.0), config, ToFSpec(),
                     np.random.default_rng(0))
    tracker = RouteTracker(route, config.cruise_speed, config.lookahead)
    for _ in range(int(5.0 / config.dt)):
        state = be.step(tracker.command(state), config.dt)
    assert state.x > 4.0
    assert abs(math.remainder(state.yaw, 2 * math.pi)) < math.radians(10)


def test_the_drone_moves_only_as_fast_as_its_heading_lets_the_tof_see_ahead():
    """Full speed while the direction of travel lies in the 45 deg field of view, none from
    60 deg off, linear in between."""
    from vinescout.sim.tracker import BLIND_STOP, heading_speed_factor

    half = math.radians(22.5)
    assert heading_speed_factor(0.0, half) == 1.0
    assert heading_speed_factor(half, half) == 1.0
    assert heading_speed_factor(BLIND_STOP, half) == 0.0
    assert heading_speed_factor(math.pi, half) == 0.0
    mid = (half + BLIND_STOP) / 2
    assert heading_speed_factor(mid, half) == pytest.approx(0.5)
    assert heading_speed_factor(math.radians(45.0), half) < 0.45  # the cosine would allow 0.71


@pytest.mark.parametrize("seed", [1, 2])
def test_wm_turns_a_row_end_beside_a_barrel_without_sliding_into_it(seed):
    """Env 1 at 10 % barrels: a barrel stands at the end of a row where the coverage path
    turns into the next aisle. Moving sideways at the cosine of the heading error, the
    drone slid round the row end into the barrel's flank before the ToF faced it (both
    seeds collided); turning first, it sees the barrel and goes on."""
    from vinescout.mission.scenario import ScenarioConfig, build_scenario

    sc = build_scenario(ScenarioConfig("env1", 10.0, seed))
    r = run_episode(sc.world, sc.plan, "WM", seed=seed)
    assert r.end_reason is not EndReason.COLLISION, r.metrics()
    assert r.waypoints_reached >= 6, r.metrics()  # past the turn where it collided (after 5 and 4)


@pytest.mark.parametrize("planner", ["W", "WM"])
def test_an_obstacle_between_the_drone_and_its_route_counts_as_blocking(planner, aisle_plan):
    """Off its route, pure pursuit flies the line from the drone back onto it, not the
    route's cells: a barrel face seen on that line (the drone grazed past it, the route
    runs on its far side) must trigger a detour, though the route itself is clear."""
    from vinescout.geometry import Pose, arc_lengths
    from vinescout.grid import CellClass
    from vinescout.sensing.localmap import LocalMap, LocalMapSpec
    from vinescout.sim.planners.base import MissionInfo, Observation
    from vinescout.sensing.tof import ToFSpec

    world = aisle_world()
    pl = make_planner(planner)
    mission = MissionInfo(world, aisle_plan.path, aisle_plan.waypoints, aisle_plan.waypoint_index, ToFSpec(), 1.0,
                          0.3, 360.0)
    pl.reset(mission, np.random.default_rng(0))
    pose = Pose(3.0, 1.0, 1.0, 0.0)  # 0.4 m right of the route (y = 1.4), heading along it
    spec = LocalMapSpec()
    classes = np.full(spec.grid.shape, CellClass.FREE, dtype=np.uint8)  # all seen free
    xs = np.arange(-0.3, 1.6, 0.05)
    wall = spec.grid.to_cell(np.column_stack([xs, np.full(len(xs), 0.2)]))  # 0.2 m to the left
    classes[wall[:, 0], wall[:, 1]] = CellClass.OBSTACLE
    lm = LocalMap(classes, spec.grid, pose, spec)
    route = aisle_plan.path
    obs = Observation(1.0, pose, None, 1, np.zeros(len(aisle_plan.waypoints), bool), route, 2.5, False,
                      arc_lengths(route))
    res = pl._navigate(obs, lm)
    assert res.status in (PlanStatus.NEW, PlanStatus.NO_PLAN), res
    # the same wall beyond the route, where the drone does not fly, leaves it alone
    classes2 = np.full(spec.grid.shape, CellClass.FREE, dtype=np.uint8)
    wall2 = spec.grid.to_cell(np.column_stack([xs, np.full(len(xs), 0.7)]))
    classes2[wall2[:, 0], wall2[:, 1]] = CellClass.OBSTACLE
    pl.reset(mission, np.random.default_rng(0))
    assert pl._navigate(obs, LocalMap(classes2, spec.grid, pose, spec)).status is PlanStatus.KEEP


def _plan_of(xy, idx):
    from vinescout.geometry import lookahead_yaw
    from vinescout.planning.coverage import CoveragePlan, CoverageSpec

    xy = np.asarray(xy, dtype=float)
    path = np.column_stack([xy, np.ones(len(xy)), lookahead_yaw(xy)])
    idx = np.asarray(idx)
    return CoveragePlan(path[idx].copy(), path, idx, (), 0, 0, 0, CoverageSpec())


def test_a_waypoint_more_than_two_past_the_target_does_not_count_when_passed():
    """Out along the aisle to x = 13 and back to x = 6: the last waypoint (x = 6) lies on
    the way out, but then it is three past the target and must wait for the way back."""
    out = np.column_stack([np.linspace(0.5, 13.0, 126), np.full(126, 1.4)])
    back = np.column_stack([np.linspace(12.9, 6.0, 70), np.full(70, 1.4)])
    xy = np.vstack([out, back])
    plan = _plan_of(xy, [0, 115, 120, 125, len(xy) - 1])  # x = 0.5, 12, 12.5, 13, then 6
    r = run_episode(aisle_world(), plan, "B", seed=0)
    assert r.end_reason is EndReason.COMPLETE and r.waypoints_reached == 5
    assert r.reached_t[4] > r.reached_t[3] > 12.0  # on the way back, not at t ~ 5.5 on the way out


@pytest.mark.parametrize("heading", ["east", "west", "north", "south"])
def test_the_geofence_ends_a_flight_that_leaves_the_field_box(heading):
    from vinescout.world.model import World

    c, far = 5.0, {"east": (12.0, 5.0), "west": (-2.0, 5.0), "north": (5.0, 12.0), "south": (5.0, -2.0)}[heading]
    xy = np.column_stack([np.linspace(c, far[0], 81), np.linspace(c, far[1], 81)])
    r = run_episode(World((0.0, 0.0, 10.0, 10.0)), _plan_of(xy, [0, 80]), "B", seed=0)
    assert r.end_reason is EndReason.GEOFENCE
    x, y = r.trajectory[-1, 1:3]
    gone = {"east": x - 11.0, "west": -1.0 - x, "north": y - 11.0, "south": -1.0 - y}[heading]
    assert 0.0 < gone <= 0.021  # one 2 cm step past the 1 m margin


def test_pose_noise_is_independent_in_x_and_y():
    sigma = 0.05
    ex, ey = estimate_errors(EpisodeConfig(pose_noise_xy=sigma))
    assert len(ex) > 100
    assert np.std(ex) == pytest.approx(sigma, rel=0.25) and np.std(ey) == pytest.approx(sigma, rel=0.25)
    assert abs(np.corrcoef(ex, ey)[0, 1]) < 0.3
