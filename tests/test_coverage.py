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
from shapely.geometry import LineString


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


# --- real field shapes: concave, trapezoid, with holes -------------------------------------

import shapely  # noqa: E402
from shapely.geometry import MultiPolygon, Polygon, box  # noqa: E402

from vinescout.planning.coverage import CoverageError, CoveragePlan  # noqa: E402
from vinescout.world.model import VineRow, World  # noqa: E402
from vinescout.world.vineyard import vineyard_in_field  # noqa: E402

SQUARE = [(0, 0), (40, 0), (40, 40), (0, 40)]
FIELDS = {
    "L": (Polygon([(0, 0), (40, 0), (40, 20), (20, 20), (20, 40), (0, 40)]), 0.0),
    "trapezoid": (Polygon([(0, 0), (40, 0), (30, 30), (8, 30)]), 0.0),
    "holed": (Polygon(SQUARE, [[(14, 14), (26, 14), (26, 24), (14, 24)]]), 0.0),
    "holed, rows at 23 deg": (Polygon(SQUARE, [[(14, 14), (26, 14), (26, 24), (14, 24)]]), 0.4),
    "U": (Polygon([(0, 0), (40, 0), (40, 40), (28, 40), (28, 15), (12, 15), (12, 40), (0, 40)]), 0.0),
}


def field_plan(name: str, k: int) -> tuple[World, CoveragePlan]:
    field, theta = FIELDS[name]
    world = vineyard_in_field(field, VineyardSpec(orientation=theta), name=name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoverageBudgetWarning)
        return world, plan_coverage(world, CoverageSpec(aisles_per_pass=k))


@pytest.mark.parametrize("k", [1, 2])
@pytest.mark.parametrize("name", sorted(FIELDS))
def test_coverage_of_a_real_field_shape_stays_inside_and_sees_every_row(name: str, k: int) -> None:
    world, plan = field_plan(name, k)
    pts = shapely.points(plan.path[:, :2])
    assert shapely.contains(world.boundary, pts).all()  # inside the outline, in no hole
    for hole in world.boundary.interiors:
        assert not shapely.intersects(Polygon(hole), pts).any()
    grid = world_grid(world)
    occ = rasterize(world, grid, include_barrels=False)  # cells not wholly inside the field are occupied
    cells = grid.to_cell(plan.path[:, :2])
    assert not occ[cells[:, 0], cells[:, 1]].any()
    steps = np.linalg.norm(np.diff(plan.path[:, :2], axis=0), axis=1)
    assert steps.max() <= math.sqrt(2) * 0.1 + 0.06
    assert plan.rows_total == len(world.rows) and plan.rows_seen_once == plan.rows_total
    assert plan.unseen_rows == () and not any("not seen" in n or "part of" in n for n in plan.notes)
    if k == 1:  # only rows at the outline miss their second side
        assert plan.rows_seen_twice >= plan.rows_total // 2


def test_a_hole_cuts_an_aisle_into_pieces_flown_one_after_the_other() -> None:
    world, plan = field_plan("holed", 2)
    by_index: dict[int, int] = {}
    for a in plan.aisles:
        by_index[a.index] = by_index.get(a.index, 0) + 1
    assert max(by_index.values()) == 2  # a midline crossing the hole is flown in two pieces
    hole = Polygon(world.boundary.interiors[0])
    for a in plan.aisles:
        assert not LineString([a.start, a.end]).intersects(hole.buffer(0.3 - 1e-9))


def test_a_turn_squeezed_by_a_hole_keeps_the_drones_body_clear() -> None:
    """Rows end 0.5 m short of a hole (a shed, a pond): the headland turns pass through
    that gap, and the drone's body, not only its centre, must stay out of the hole, the
    outline and the canopy."""
    from vinescout.grid import body_clearance
    from vinescout.world.model import DRONE_RADIUS

    field = Polygon([(0, 0), (40, 0), (40, 25), (0, 25)], [[(37.5, 5), (39.5, 5), (39.5, 20), (37.5, 20)]])
    rows = tuple(VineRow((3.0, y), (37.0, y), 0.6) for y in 3.0 + 2.8 * np.arange(8))
    world = World((0.0, 0.0, 40.0, 25.0), rows=rows, name="pinch", boundary=field)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoverageBudgetWarning)
        plan = plan_coverage(world, CoverageSpec(aisles_per_pass=2))
    pts = shapely.points(plan.path[:, :2])
    hole = Polygon(field.interiors[0])
    canopy = shapely.union_all([r.footprint for r in rows])
    assert shapely.distance(hole, pts).min() >= DRONE_RADIUS
    assert shapely.distance(field.exterior, pts).min() >= DRONE_RADIUS
    assert shapely.distance(canopy, pts).min() >= DRONE_RADIUS
    # the rule on the grid: side neighbours of occupied cells, not diagonal ones
    occ = np.zeros((5, 5), dtype=bool)
    occ[2, 2] = True
    ring = body_clearance(occ, DRONE_RADIUS, 0.1)
    assert sorted(map(tuple, np.argwhere(ring))) == [(1, 2), (2, 1), (2, 3), (3, 2)]
    assert body_clearance(occ, 0.08, 0.1).sum() == 8 and not body_clearance(occ, 0.05, 0.1).any()


def test_the_bounding_box_is_not_flown_any_more() -> None:
    """The case of the issue: an L-shaped field read from a file gave 84 path points outside it."""
    from vinescout.world.geojson import world_from_geojson, world_to_geojson

    world, _ = field_plan("L", 2)
    back = world_from_geojson(world_to_geojson(world))
    assert not back.is_box and back.boundary.equals(FIELDS["L"][0])
    plan = plan_coverage(back)
    assert shapely.contains(back.boundary, shapely.points(plan.path[:, :2])).all()
    assert not shapely.intersects(box(20.3, 20.3, 40, 40), shapely.points(plan.path[:, :2])).any()


def test_rows_seen_in_part_are_counted_and_named() -> None:
    field = Polygon(SQUARE, [[(14, 14), (26, 14), (26, 24), (14, 24)]])
    rows = tuple(VineRow((2.0, y), (38.0, y), 0.6) for y in np.arange(2.0, 39.0, 2.8))  # some cross the hole
    with pytest.warns(CoverageBudgetWarning):  # the aisles cut by the hole are flown from both sides
        plan = plan_coverage(World((0, 0, 40, 40), rows=rows, boundary=field, name="through"))
    crossing = tuple(i for i, r in enumerate(rows) if 14 - 0.3 < r.start[1] < 24 + 0.3)
    assert plan.unseen_rows == crossing and plan.rows_seen_once == len(rows) - len(crossing)
    note = next(n for n in plan.notes if "part of their length" in n)
    assert note.startswith(f"{len(crossing)} of {len(rows)} rows") and all(f"{r} (" in note for r in crossing)
    assert shapely.contains(field, shapely.points(plan.path[:, :2])).all()


def test_a_field_that_cannot_be_flown_inside_is_refused_with_the_reason() -> None:
    tri = vineyard_in_field(Polygon([(0, 0), (40, 0), (20, 30)]), VineyardSpec(headland=0.0), name="tri")
    with pytest.raises(CoverageError, match=r"cannot be reached .* without crossing a row, a post or the field's "
                                            r"outline.*no headland to turn in"):
        plan_coverage(tri)
    two = vineyard_in_field(MultiPolygon([box(0, 0, 20, 20), box(30, 0, 50, 20)]), name="two")
    with pytest.raises(CoverageError, match=r"'two': the field is in 2 separate parts"):
        plan_coverage(two)
    with pytest.raises(CoverageError, match=r"no aisle lies inside the field|too small"):
        plan_coverage(vineyard_in_field(box(0, 0, 8, 8), VineyardSpec(headland=0.5)),
                      CoverageSpec(boundary_margin=4.5))


def test_plans_compare_by_identity_and_options_are_keywords() -> None:
    world = generate_vineyard("env1")
    a, b = plan_coverage(world), plan_coverage(world)
    assert a == a and a != b  # arrays inside: no element-wise comparison raising
    with pytest.raises(TypeError):
        plan_coverage(world, CoverageSpec(), (0.0, 0.0))  # type: ignore[misc]
    with pytest.raises(TypeError):
        vineyard_aisles(world, 1.0, 0.3)  # type: ignore[misc]


def test_reorder_plan_routes_the_same_waypoints_in_the_order_given():
    """The plan's own order gives back its path exactly; the reverse order visits the same
    waypoints backwards on a path as long (the same legs, flown the other way); anything
    but a permutation of the indices is refused."""
    from vinescout.planning.coverage import CoverageError, reorder_plan

    world = generate_vineyard("env1")
    plan = plan_coverage(world)
    n = len(plan.waypoints)
    same = reorder_plan(world, plan, np.arange(n), known_barrels=False)
    assert np.array_equal(same.path, plan.path) and np.array_equal(same.waypoint_index, plan.waypoint_index)
    back = reorder_plan(world, plan, np.arange(n)[::-1], known_barrels=False)
    assert np.allclose(back.waypoints[:, :2], plan.waypoints[::-1, :2])
    assert np.allclose(back.path[back.waypoint_index, :2], back.waypoints[:, :2])
    assert back.length == pytest.approx(plan.length, rel=0.02)
    for bad in (np.arange(n - 1), np.r_[0, np.arange(n - 1)], np.arange(1, n + 1)):
        with pytest.raises(CoverageError, match="permutation"):
            reorder_plan(world, plan, bad, known_barrels=False)


def test_flight_time_and_budget_use_the_speed():
    """Flight time is length / speed, and the budget is judged on it: every aisle of env3
    (about 560 m) is over the 300 s budget at 1 m/s and within it at 2 m/s, with no warning."""
    world = generate_vineyard("env3")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plan = plan_coverage(world, CoverageSpec(aisles_per_pass=1, speed=2.0))
    assert plan.length > plan.spec.exploring_budget
    assert plan.flight_time == pytest.approx(plan.length / 2.0)
    assert plan.within_budget and plan.summary()["within_budget"]


def test_path_altitude_and_yaw_follow_the_spec():
    """Every path point flies at ``spec.altitude``, and its yaw is ``lookahead_yaw`` of the
    dense path with ``spec.yaw_lookahead`` (a 1-point look-ahead turns at the headland
    corners, the default 5-point one before them)."""
    from vinescout.geometry import lookahead_yaw

    world = generate_vineyard("env1")
    plan = plan_coverage(world, CoverageSpec(altitude=2.5, yaw_lookahead=1))
    assert np.all(plan.path[:, 2] == 2.5) and np.all(plan.waypoints[:, 2] == 2.5)
    np.testing.assert_array_equal(plan.path[:, 3], lookahead_yaw(plan.path[:, :2], 1))
    default = plan_coverage(world)
    np.testing.assert_array_equal(default.path[:, :2], plan.path[:, :2])
    assert not np.array_equal(default.path[:, 3], plan.path[:, 3])


@pytest.mark.parametrize("corner", range(4))
def test_the_flight_starts_at_whichever_of_the_four_outer_aisle_ends_is_nearest(corner):
    """The start picks the nearest of the first midline's two ends and the last one's two
    ends, each of the four in turn: a take-off beside any of them starts there."""
    world = generate_vineyard("env1")
    aisles = vineyard_aisles(world)
    ends = [aisles[0].start, aisles[0].end, aisles[-1].start, aisles[-1].end]
    start = np.add(ends[corner], (0.0, -0.2 if corner < 2 else 0.2))
    plan = plan_coverage(world, start_xy=tuple(start))
    np.testing.assert_allclose(plan.waypoints[0, :2], ends[corner])


def test_reorder_plan_with_known_barrels_routes_around_them():
    """Reordering a plan made with the barrels known keeps them known: the plan's own order
    gives back its path (around the barrel on the first aisle), not one through it."""
    from vinescout.planning.coverage import reorder_plan
    from vinescout.world import BARREL_RADIUS, Circle

    world = generate_vineyard("env1").with_barrels((Circle(5.0, 3.6, BARREL_RADIUS, 1.2),))
    plan = plan_coverage(world, known_barrels=True)
    barrel = shapely.Point(5.0, 3.6).buffer(BARREL_RADIUS)
    blind = plan_coverage(world).path
    assert shapely.contains_xy(barrel, blind[:, 0], blind[:, 1]).any()
    assert not shapely.contains_xy(barrel, plan.path[:, 0], plan.path[:, 1]).any()
    same = reorder_plan(world, plan, np.arange(len(plan.waypoints)), known_barrels=True)
    np.testing.assert_array_equal(same.path, plan.path)


def test_rows_near_the_end_of_a_piece_count_as_beside_it_and_seen():
    """A hole cuts the one aisle at x in [3.7, 4.9]. A row that starts or ends within
    ``ROW_VIEW_REACH`` (1 m) of a piece is beside it (row 2 starts at 4.5, 0.8 m past the
    first piece; row 1 ends at 4.0, 0.9 m before the second), and the camera's reach
    bridges the cut, so row 0, which runs past the hole, is seen whole."""
    rows = (VineRow((0.0, 1.0), (10.0, 1.0), 0.2), VineRow((0.0, 3.8), (4.0, 3.8), 0.2),
            VineRow((4.5, 3.8), (10.0, 3.8), 0.2))
    field = Polygon([(-3, -1), (13, -1), (13, 6), (-3, 6)], [[(4.0, 2.0), (4.6, 2.0), (4.6, 2.8), (4.0, 2.8)]])
    world = World((-3.0, -1.0, 13.0, 6.0), rows=rows, boundary=field, name="cut")
    aisles = vineyard_aisles(world)
    assert [(a.start[0], a.end[0]) for a in aisles] == [(-1.0, 3.7), (pytest.approx(4.9), 11.0)]
    assert [a.rows for a in aisles] == [(0, 1, 2), (0, 1, 2)]
    plan = plan_coverage(world)
    assert plan.rows_seen_once == 3 and plan.unseen_rows == () and plan.notes == ()


def test_rows_seen_from_both_sides_count_only_when_both_sides_see_them_whole():
    """Rows crossing a hole are seen in part from each side: they count for neither
    ``rows_seen_once`` nor ``rows_seen_twice`` (one row of the field is seen whole from both
    sides); rows not seen at all are not called seen in part."""
    field = Polygon(SQUARE, [[(14, 14), (26, 14), (26, 24), (14, 24)]])
    rows = tuple(VineRow((2.0, y), (38.0, y), 0.6) for y in np.arange(2.0, 39.0, 2.8))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoverageBudgetWarning)
        plan = plan_coverage(World((0, 0, 40, 40), rows=rows, boundary=field, name="through"))
    assert plan.rows_seen_twice == 1
    p = plan_coverage(generate_vineyard("env3"), CoverageSpec(aisles_per_pass=1000))
    assert p.unseen_rows and not any("part of their length" in n for n in p.notes)


def test_one_pair_of_rows_with_no_aisle_is_refused_and_spec_limits_are_inclusive():
    """Two rows 0.1 m apart between their canopies are refused (a single tight pair is
    enough); a waypoint spacing of exactly one cell (0.1 m) is allowed; more waypoints
    than ``MAX_WAYPOINTS`` are refused before anything is routed."""
    from vinescout.planning import coverage

    rows = tuple(VineRow((0.0, y), (10.0, y), 2.7) for y in (1.0, 3.8))
    with pytest.raises(CoverageError, match=r"leave 0\.10 m between their canopies.*1 of 1 row pairs"):
        plan_coverage(World((-2.0, -1.0, 12.0, 6.0), rows=rows))
    assert CoverageSpec(waypoint_spacing=0.1).waypoint_spacing == 0.1
    world = generate_vineyard("env1")
    n = len(plan_coverage(world).waypoints)
    old = coverage.MAX_WAYPOINTS
    try:
        coverage.MAX_WAYPOINTS = n - 1
        with pytest.raises(CoverageError, match="MAX_WAYPOINTS"):
            plan_coverage(world)
    finally:
        coverage.MAX_WAYPOINTS = old


def test_cell_costs_price_the_safety_ring_and_waypoint_cells_stay_free():
    """The coverage grid's costs: occupied cells inf, the ``safety_cells`` Chebyshev ring
    around them at ``safety_cost``, 0 elsewhere; and a waypoint's own cell is never closed
    for being within the drone's half-width of a row (only the row's cells are)."""
    from vinescout.grid import safety_ring
    from vinescout.planning.coverage import _costs, flight_occupancy

    occ = np.zeros((9, 9), dtype=bool)
    occ[4, 4] = True
    c = _costs(occ, CoverageSpec(safety_cells=2, safety_cost=5.0))
    ring = safety_ring(occ, 2)
    assert np.isinf(c[4, 4]) and np.all(c[ring] == 5.0) and np.all(c[~ring & ~occ] == 0.0)
    world = World((0.0, 0.0, 2.0, 2.0), rows=(VineRow((0.2, 1.0), (1.8, 1.0), 0.2),))
    grid = world_grid(world)
    bare = flight_occupancy(world, grid, np.zeros((0, 2)), known_barrels=False)
    wp = grid.to_metric(np.argwhere(bare & ~rasterize(world, grid, include_barrels=False))[:1])
    assert len(wp) == 1  # a cell closed only for the body's half-width
    kept = flight_occupancy(world, grid, wp, known_barrels=False)
    r, col = grid.to_cell(wp)[0]
    want = bare.copy()
    want[r, col] = False
    np.testing.assert_array_equal(kept, want)
