"""``flow``: a detour flies on into the route it rejoins instead of braking to a stop at its end."""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim.conftest import aisle_world, straight_plan
from vinescout.errors import VinescoutError
from vinescout.sensing.tof import ToFSpec
from vinescout.sim.episode import run_episode
from vinescout.sim.planners.base import MissionInfo, Observation, make_planner
from vinescout.sim.types import EpisodeConfig
from vinescout.geometry import Pose


def _planner(name: str, world=None, plan=None):
    world = aisle_world() if world is None else world
    plan = straight_plan(0.5, 12.5, 1.4) if plan is None else plan
    p = make_planner(name)
    p.reset(MissionInfo(world, plan.path, plan.waypoints, plan.waypoint_index, ToFSpec(), 1.0, 0.3, 360.0), np.random.default_rng(0))
    return p, plan


def _obs(plan, x: float, y: float, next_wp: int) -> Observation:
    return Observation(0.0, Pose(x, y, 1.0, 0.0), None, next_wp, np.zeros(len(plan.waypoints), bool), plan.path, 0.0,
                       False)


@pytest.mark.parametrize("end, first_x", [
    ((4.03, 1.5), 4.1),   # past the nearest vertex (4.0): on from the one after, no fold back
    ((4.0, 1.4), 4.1),    # on a vertex: from the next one, not the same point twice
    ((3.97, 1.3), 4.0),   # short of the nearest vertex: from that one
])
def test_onward_is_the_global_path_from_the_vertex_ahead_of_the_detours_end(end, first_x):
    p, plan = _planner("W(flow=true)")
    onward = p._onward(_obs(plan, 3.0, 1.4, 2), np.array(end))
    assert onward[0, 0] == pytest.approx(first_x)
    np.testing.assert_array_equal(onward[-1], plan.path[-1])  # ... to the path's end
    assert (np.diff(onward[:, 0]) > 0).all()


def test_onward_of_a_base_station_route_is_that_route_on_from_the_vertex_after_the_end():
    p, plan = _planner("WM(flow=true)")
    base = np.column_stack([np.linspace(2.0, 6.0, 9), np.full(9, 0.8), np.ones(9), np.zeros(9)])
    p.base_route = base
    np.testing.assert_array_equal(p._onward(_obs(plan, 2.0, 0.8, 3), base[3, :2]), base[4:])


def test_flow_is_off_by_default_and_takes_only_a_bool():
    assert [make_planner(n).flow for n in ("W", "S", "WM", "WMO")] == [False] * 4
    assert make_planner("WMO(flow=true)").flow is True
    with pytest.raises(VinescoutError, match="flow must be true or false, got 1"):
        make_planner("W", flow=1)


@pytest.mark.parametrize("planner", ["W", "WM"])
def test_a_flowing_detour_rejoins_without_stopping(planner):
    """A barrel off the aisle's middle: without ``flow`` the drone brakes to a stop at the
    end of its detour before the rejoin route starts; with it the detour's route goes on
    along the global path, the drone keeps moving and the aisle takes less time."""
    world = aisle_world(barrels=((5.5, 1.9),) if planner == "W" else ((5.5, 0.9),))
    plan = straight_plan(0.5, 12.5, 1.4)
    config = EpisodeConfig(record_replan_maps=True)
    flights = {flow: run_episode(world, plan, f"{planner}(flow={str(flow).lower()})", seed=0, config=config)
               for flow in (False, True)}
    slowest = {}
    for flow, r in flights.items():
        m = r.metrics()
        assert (m["waypoints_reached"], m["collided"]) == (7, False)
        routes = [e.info["route"] for e in r.events if e.kind == "replan"]
        assert ("rejoin" in routes) is not flow
        t0 = min(e.t for e in r.events if e.kind == "replan")
        tr = r.trajectory
        slowest[flow] = tr[(tr[:, 0] > t0) & (tr[:, 1] < 11.5), 5].min()
        if flow:  # every detour flown goes on to the end of the coverage path
            assert all(np.array_equal(route[-1], plan.path[-1]) for _, _, route in r.maps)
    assert slowest[False] < 0.1 and slowest[True] > 0.3
    assert flights[True].metrics()["flight_time_s"] < flights[False].metrics()["flight_time_s"] - 1.0
