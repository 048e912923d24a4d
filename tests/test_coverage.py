import math
import warnings

import numpy as np
import pytest

from vinescout.planning.coverage import (
    CoverageBudgetWarning,
    CoverageSpec,
    plan_coverage,
    select_aisles,
    vineyard_aisles,
)
from vinescout.world.raster import rasterize, world_grid
from vinescout.world.vineyard import PRESETS, VineyardSpec, generate_vineyard


@pytest.fixture(scope="module")
def env3_plan():
    world = generate_vineyard("env3")
    return world, plan_coverage(world)


def test_env3_default_flies_every_other_aisle_and_sees_every_row(env3_plan):
    world, plan = env3_plan
    assert len(world.rows) == 14
    assert len(plan.aisles) == 7
    assert plan.rows_seen_once == 14 and plan.rows_seen_twice == 0
    assert plan.within_budget
    # 7 aisles of 38 m (36 m rows + 1 m turn margin each end) + 6 headland crossings of 5.6 m
    assert plan.length == pytest.approx(7 * 38.0 + 6 * 5.6, rel=0.02)
    assert plan.flight_time == pytest.approx(plan.length / 1.0)


def test_dense_path_is_connected_and_avoids_static_obstacles(env3_plan):
    world, plan = env3_plan
    steps = np.linalg.norm(np.diff(plan.path[:, :2], axis=0), axis=1)
    assert steps.max() <= math.sqrt(2) * 0.1 + 0.06
    grid = world_grid(world)
    occ = rasterize(world, grid, include_barrels=False)
    cells = grid.to_cell(plan.path[:, :2])
    assert not occ[cells[:, 0], cells[:, 1]].any()


def test_waypoints_sit_on_the_path_with_altitude_and_yaw(env3_plan):
    _, plan = env3_plan
    np.testing.assert_allclose(plan.path[plan.waypoint_index], plan.waypoints)
    assert np.all(plan.waypoints[:, 2] == 1.0)
    # along an aisle the yaw points along +x or -x
    mid = plan.waypoints[1:-1]
    along = np.isclose(np.abs(np.cos(mid[:, 3])), 1.0, atol=1e-6)
    assert along.mean() > 0.7
    # waypoint spacing never exceeds the spec's along an aisle
    a = plan.aisles[0]
    n = math.ceil(a.length / 3.0)
    assert np.allclose(plan.waypoints[: n + 1, 1], a.start[1])


def test_every_aisle_sees_rows_from_both_sides_and_exceeds_the_budget():
    world = generate_vineyard("env3")
    with pytest.warns(CoverageBudgetWarning, match="exploring budget"):
        plan = plan_coverage(world, CoverageSpec(aisles_per_pass=1))
    assert len(plan.aisles) == 13
    assert plan.rows_seen_twice == 12
    assert not plan.within_budget


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_row_is_seen_with_two_aisles_per_pass(name):
    world = generate_vineyard(name)
    aisles = vineyard_aisles(world)
    picked = select_aisles(aisles, 2, len(world.rows))
    seen = {r for a in picked for r in a.rows}
    assert seen == set(range(len(world.rows)))


def test_rotated_vineyard_is_covered_off_the_canopy():
    world = generate_vineyard(VineyardSpec(width=20, height=20, orientation=math.radians(30), name="tilted"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plan = plan_coverage(world)
    occ = rasterize(world, world_grid(world), include_barrels=False)
    grid = world_grid(world)
    cells = grid.to_cell(plan.path[:, :2])
    assert grid.contains(cells).all()
    assert not occ[cells[:, 0], cells[:, 1]].any()
    assert plan.rows_seen_once == len(world.rows)


def test_start_point_picks_the_nearest_aisle_end():
    world = generate_vineyard("env2")
    far_corner = (world.bounds[2], world.bounds[3])
    plan = plan_coverage(world, start_xy=far_corner)
    first = plan.waypoints[0, :2]
    ends = [p for a in plan.aisles for p in (a.start, a.end)]
    assert math.dist(first, far_corner) == pytest.approx(min(math.dist(e, far_corner) for e in ends))


def test_bad_spec_is_rejected_with_the_field_named():
    with pytest.raises(ValueError, match="aisles_per_pass"):
        CoverageSpec(aisles_per_pass=0)
    with pytest.raises(ValueError, match="waypoint_spacing"):
        CoverageSpec(waypoint_spacing=-1)


def test_non_parallel_rows_are_refused_with_the_row_named():
    from dataclasses import replace

    from vinescout.world.model import VineRow

    world = generate_vineyard("env1")
    rows = list(world.rows)
    rows[2] = VineRow(rows[2].start, (rows[2].end[0], rows[2].end[1] + 2.0), rows[2].canopy_width)
    with pytest.raises(ValueError, match=r"rows\[2\] is not parallel"):
        plan_coverage(replace(world, rows=tuple(rows)))


def test_known_barrels_plan_goes_around_them_and_the_default_plan_does_not():
    import shapely

    from vinescout.mission.scenario import ScenarioConfig, build_scenario

    sc = build_scenario(ScenarioConfig("env2", 5.0, 0))
    barrels = shapely.union_all([b.footprint for b in sc.world.barrels])
    assert shapely.contains_xy(barrels, sc.plan.path[:, 0], sc.plan.path[:, 1]).any()
    known = plan_coverage(sc.world, sc.plan.spec, known_barrels=True)
    assert not shapely.contains_xy(barrels, known.path[:, 0], known.path[:, 1]).any()
    assert known.length > sc.plan.length
    np.testing.assert_allclose(known.waypoints[:, :2], sc.plan.waypoints[:, :2])


def test_canopies_that_leave_no_aisle_are_refused_and_unseen_rows_are_said():
    from vinescout.world.model import VineRow, World

    rows = tuple(VineRow((0.0, y), (10.0, y), 2.7) for y in (1.0, 3.8, 6.6))  # 0.1 m between canopies
    with pytest.raises(ValueError, match=r"leave 0\.10 m between their canopies.*2 of 2 row pairs"):
        plan_coverage(World((-2.0, -1.0, 12.0, 8.0), rows=rows))
    p = plan_coverage(generate_vineyard("env3"), CoverageSpec(aisles_per_pass=1000))
    assert p.rows_seen_once < p.rows_total
    assert any(f"{p.rows_total - p.rows_seen_once} of 14 rows are not seen" in n for n in p.notes)


@pytest.mark.parametrize("field, value", [("waypoint_spacing", 1e-6), ("exploring_budget", math.inf),
                                          ("speed", math.nan), ("turn_margin", math.inf)])
def test_non_finite_or_runaway_options_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        CoverageSpec(**{field: value})
