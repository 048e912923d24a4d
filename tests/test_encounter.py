import numpy as np
import pytest
import shapely

from vinescout.grid import CellClass
from vinescout.mission.encounter import encounter, first_blocking_barrel
from vinescout.mission.scenario import ScenarioConfig, build_scenario

@pytest.mark.parametrize("seed", [0, 1, 2, 5])
def test_detours_from_a_simulated_tof_frame_clear_the_true_obstacles(seed):
    sc = build_scenario(ScenarioConfig(env="env3", barrel_percent=2.0, seed=seed))
    hit = first_blocking_barrel(sc.world, sc.plan)
    assert hit is not None
    barrel_union = shapely.union_all([b.footprint for b in sc.world.barrels])
    assert shapely.contains_xy(barrel_union, *sc.plan.path[hit, :2])
    enc = encounter(sc.world, sc.plan, hit, standoff=1.5, seed=seed)
    assert enc.blocked
    walked = np.linalg.norm(sc.plan.path[hit, :2] - enc.pose.xy)
    assert 1.3 <= walked <= 1.6
    obstacles = sc.world.obstacle_union
    classes = enc.local_map.classes
    for metric, plan in enc.plans.items():
        assert plan is not None, metric
        cls = classes[plan.cells[:, 0], plan.cells[:, 1]]
        assert not np.any(cls[1:] == CellClass.OBSTACLE)
        # where the detour runs through cells the sensor saw as free, it clears every real
        # barrel, row and post; it may only meet an obstacle where the frame could not see
        # (unknown space, the safety ring around a seen surface), which later frames reveal
        for k in range(len(plan.cells) - 1):
            seg = shapely.LineString(plan.waypoints[k : k + 2, :2])
            if seg.intersects(obstacles):
                assert cls[k] != CellClass.FREE or cls[k + 1] != CellClass.FREE, (metric, k)
    w, s = enc.plans["W"], enc.plans["S"]
    assert w.expanded >= s.expanded


def test_a_world_without_barrels_has_no_blocking_barrel():
    sc = build_scenario(ScenarioConfig(env="env1", barrel_percent=0.0))
    assert first_blocking_barrel(sc.world, sc.plan) is None


@pytest.mark.parametrize("standoff", [-5.0, 0.0, float("nan"), float("inf"), 1e6])
def test_impossible_standoffs_are_refused(standoff):
    sc = build_scenario(ScenarioConfig(env="env3", barrel_percent=2.0, seed=0))
    hit = first_blocking_barrel(sc.world, sc.plan)
    with pytest.raises(ValueError, match="standoff"):
        encounter(sc.world, sc.plan, hit, standoff=standoff)
