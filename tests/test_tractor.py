import math
import warnings

import networkx as nx
import numpy as np
import pytest

from vinescout.geometry import arc_lengths
from vinescout.planning.tractor import (
    SPEED, UnreachableHotspotError, UnreachableHotspotWarning, distance_matrix, entrance_point, full_pass,
    nearest_on_graph, plan_tractor, point_distances, project_points, row_graph,
)
from vinescout.world import VineRow, World, generate_vineyard
from vinescout.world.vineyard import VineyardSpec


def small_field(**kw) -> World:
    """20 x 10 m, rows along x from 2 to 18 m at y = 2, 4, 6, 8 (spacing 2 m)."""
    rows = tuple(VineRow((2.0, y), (18.0, y), 0.5) for y in (2.0, 4.0, 6.0, 8.0))
    return World(bounds=(0.0, 0.0, 20.0, 10.0), rows=rows, row_spacing=2.0, name="small", **kw)


def fine_graph_distances(graph, pts, step: float = 0.7) -> np.ndarray:
    """Shortest paths with networkx on the same lines cut into pieces <= ``step`` m, the
    snapped points inserted as vertices."""
    g = nx.Graph()
    key = lambda p: (round(float(p[0]), 6), round(float(p[1]), 6))  # noqa: E731
    for e, (a, b) in enumerate(graph.segments()):
        length = float(np.linalg.norm(b - a))
        ts = set(np.linspace(0.0, length, max(2, int(math.ceil(length / step)) + 1)).tolist())
        ts |= {float(t) for t in pts.along[pts.edge == e]}
        ts = sorted(ts)
        xy = [a + (b - a) * (t / length) for t in ts]
        for (t0, p0), (t1, p1) in zip(zip(ts, xy), zip(ts[1:], xy[1:])):
            g.add_edge(key(p0), key(p1), weight=t1 - t0)
    out = np.zeros((len(pts), len(pts)))
    for i in range(len(pts)):
        lengths = nx.single_source_dijkstra_path_length(g, key(pts.snapped[i]))
        out[i] = [lengths[key(p)] for p in pts.snapped]
    return out


def test_small_field_graph_by_hand():
    g = row_graph(small_field())
    # 3 inner aisles (y = 3, 5, 7) and 2 outer ones (y = 1, 9); headlands at x = 1 and 19
    assert g.n_aisles == 5 and g.headlands == (True, True)
    np.testing.assert_allclose(g.nodes[0::2], [[1, y] for y in (1, 3, 5, 7, 9)])
    np.testing.assert_allclose(g.nodes[1::2], [[19, y] for y in (1, 3, 5, 7, 9)])
    np.testing.assert_allclose(g.aisle_lengths, 18.0)
    assert len(g.edges) == 5 + 2 * 4


def test_hotspots_two_aisles_apart_exact_by_hand():
    g = row_graph(small_field())
    pts = project_points(g, [(6.0, 3.2), (15.0, 7.0), (12.0, 3.0)])
    assert pts.edge.tolist() == [1, 3, 1]  # aisles k = 1 and k + 2
    d = point_distances(g, pts)
    # west: 5 + 4 + 14 = 23; east: 13 + 4 + 4 = 21 (2 m between aisles, twice)
    assert d[0, 1] == pytest.approx(21.0, abs=1e-12)
    assert d[0, 2] == pytest.approx(6.0, abs=1e-12)  # same aisle: straight along it
    assert d[2, 1] == pytest.approx(7.0 + 4.0 + 4.0, abs=1e-12)


@pytest.mark.parametrize("world", [
    generate_vineyard("env2"),
    generate_vineyard(VineyardSpec(width=30, height=24, row_spacing=2.5, headland=3.0, orientation=0.5, name="tilted")),
    World(bounds=(0, 0, 16, 9), rows=tuple(VineRow((1.5, y), (16.0, y), 0.5) for y in (1.5, 4.0, 6.5)),
          row_spacing=2.5, name="one-headland"),
    World(bounds=(0, 0, 30, 12), rows=tuple(VineRow((2.0 + 3 * (k % 2), y), (27.0 - 2 * k, y), 0.6)
                                           for k, y in enumerate((2.0, 4.8, 7.6, 10.4))),
          row_spacing=2.8, name="staggered"),
], ids=["env2", "tilted", "one-headland", "staggered"])
def test_distances_equal_networkx_on_a_fine_graph(world):
    g = row_graph(world)
    rng = np.random.default_rng(3)
    xmin, ymin, xmax, ymax = world.bounds
    xy = rng.uniform([xmin, ymin], [xmax, ymax], (40, 2))
    pts = nearest_on_graph(g, xy)
    np.testing.assert_allclose(point_distances(g, pts), fine_graph_distances(g, pts), atol=1e-9)


def test_one_sided_field_has_dead_end_aisles():
    world = World(bounds=(0, 0, 16, 9), rows=tuple(VineRow((1.5, y), (16.0, y), 0.5) for y in (1.5, 4.0, 6.5)),
                  row_spacing=2.5, name="one-headland")
    g = row_graph(world)
    assert g.headlands == (True, False)
    pts = project_points(g, [(14.0, 2.75), (14.0, 5.25)])
    # out west along the aisle, 2.5 m across, back east: 13.25 + 2.5 + 13.25
    assert point_distances(g, pts)[0, 1] == pytest.approx(2 * (14.0 - 0.75) + 2.5)


def test_matrix_is_a_symmetric_metric_with_zero_diagonal():
    g = row_graph(generate_vineyard("env3"))
    rng = np.random.default_rng(0)
    m, pts = distance_matrix(g, rng.uniform(0, 40, (25, 2)))
    assert m.shape == (26, 26) and len(pts) == 26
    np.testing.assert_array_equal(m, m.T)
    assert np.all(np.diag(m) == 0) and np.all(m >= 0)
    assert np.all(m[:, :, None] <= m[:, None, :] + m.T[None, :, :] + 1e-9)  # d(i,k) <= d(i,j) + d(j,k)


def test_canopy_hotspot_snaps_to_the_aisle_on_its_side():
    g = row_graph(small_field())
    pts = project_points(g, [(10.0, 4.2), (10.0, 3.8)])  # inside the canopy of the row at y = 4
    np.testing.assert_allclose(pts.snapped, [[10.0, 5.0], [10.0, 3.0]])
    np.testing.assert_allclose(pts.offset, [0.8, 0.8])


def test_field_preset_full_pass_is_about_20_hours():
    g = row_graph(generate_vineyard("field"))
    fp = full_pass(g)
    # 71 rows every 2.8 m -> 70 aisles between rows + 2 outer ones, 196 m between the
    # headland lines; 71 headland moves of 2.8 m and 198.8 m back to the south-west entrance
    assert g.n_aisles == 72
    expected = 72 * 196.0 + 71 * 2.8 + 71 * 2.8
    assert fp.length == pytest.approx(expected, abs=1e-6)
    assert fp.time_s(SPEED) / 3600 == pytest.approx(20.152, abs=1e-3)
    assert arc_lengths(fp.path)[-1] == pytest.approx(fp.length, abs=1e-6)
    np.testing.assert_allclose(fp.path[0], fp.path[-1])
    assert sorted(fp.aisle_order) == list(range(72))


def test_full_pass_over_a_subset_and_over_none():
    g = row_graph(small_field())
    assert full_pass(g, aisles=[]).length == 0.0
    one = full_pass(g, aisles=[2])  # from (1, 1): 4 m up the headland, 18 m along, 22 m back either way
    assert one.length == pytest.approx(2 * 4 + 2 * 18 + 0.0, abs=1e-9)
    with pytest.raises(ValueError, match="aisles must be indices"):
        full_pass(g, aisles=[7])


def test_entrance_is_the_south_west_corner_of_the_headland_by_default():
    g = row_graph(generate_vineyard("field"))
    np.testing.assert_allclose(entrance_point(g).snapped[0], [2.0, 0.6])
    np.testing.assert_allclose(entrance_point(g, "ne").snapped[0], [198.0, 199.4])
    with pytest.raises(ValueError, match="entrance must be one of"):
        entrance_point(g, "north")


def test_plan_route_matches_its_length_and_stays_on_the_lines():
    g = row_graph(generate_vineyard("env3"))
    rng = np.random.default_rng(7)
    plan = plan_tractor(g, rng.uniform(0, 40, (15, 2)), time_limit_s=0.5)
    path = plan.paths[0]
    assert arc_lengths(path)[-1] == pytest.approx(plan.lengths_m[0], abs=1e-6)
    on = nearest_on_graph(g, path)
    assert on.offset.max() < 1e-9
    assert sorted(v["hotspot"] for v in plan.visits()) == list(range(15))
    assert plan.times_s[0] == pytest.approx(plan.lengths_m[0] / SPEED)


def test_no_hotspots_means_the_tractor_stays_home():
    g = row_graph(generate_vineyard("env3"))
    plan = plan_tractor(g, np.zeros((0, 2)))
    assert plan.makespan_s == 0.0 and plan.routes == ((0,),)
    assert plan.saved_s == pytest.approx(plan.full_pass_s)


def test_treatment_time_is_added_per_hotspot():
    g = row_graph(small_field())
    xy = [(6.0, 3.0), (15.0, 7.0)]
    base = plan_tractor(g, xy)
    treated = plan_tractor(g, xy, treatment_s=60.0)
    assert treated.makespan_s == pytest.approx(base.makespan_s + 120.0)


def test_refills_cost_no_treatment_and_the_fleet_is_done_when_its_last_tractor_is():
    """A refill stop (a 0 inside a route) is a drive home, not a hotspot treated; the
    makespan is the longest tractor's time, not the sum; a drawn route repeats no vertex."""
    g = row_graph(small_field())
    xy = [(6.0, 3.0), (15.0, 7.0), (10.0, 5.0)]
    one = plan_tractor(g, xy, capacity=1, treatment_s=60.0)
    (route,) = one.routes
    assert route.count(0) == 3  # out, two refills, (home is implicit)
    assert one.times_s[0] == pytest.approx(one.lengths_m[0] / SPEED + 3 * 60.0)
    two = plan_tractor(g, xy, tractors=2)
    assert all(t > 0 for t in two.times_s) and two.makespan_s == pytest.approx(max(two.times_s))
    for path in (*one.paths, *two.paths):
        assert (np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9).all()


def test_fleet_plan_respects_the_tank():
    g = row_graph(generate_vineyard("env3"))
    rng = np.random.default_rng(2)
    plan = plan_tractor(g, rng.uniform(0, 40, (14, 2)), tractors=2, capacity=4, time_limit_s=0.5)
    visited = sorted(n for r in plan.routes for n in r[1:] if n != 0)
    assert visited == list(range(1, 15))
    per_trip: dict[tuple[int, int], int] = {}
    for v in plan.visits():
        per_trip[v["tractor"], v["trip"]] = per_trip.get((v["tractor"], v["trip"]), 0) + 1
    assert max(per_trip.values()) <= 4 and sum(per_trip.values()) == 14
    assert len(per_trip) >= 4 and plan.summary()["refills"] == len(per_trip) - sum(1 for r in plan.routes if len(r) > 1)


def test_errors_name_what_is_wrong():
    with pytest.raises(ValueError, match="no vine rows"):
        row_graph(World(bounds=(0, 0, 10, 10), name="bare"))
    g = row_graph(small_field())
    with pytest.raises(ValueError, match=r"hotspot 1 at \(25, 3\) lies outside the field 'small'"):
        project_points(g, [(5, 3), (25, 3)])
    with pytest.raises(ValueError, match="not finite"):
        project_points(g, [(5, np.nan)])
    skew = small_field()
    skew = World(bounds=skew.bounds, rows=skew.rows[:3] + (VineRow((2, 8), (18, 9.5), 0.5),), name="skew")
    with pytest.raises(ValueError, match=r"rows\[3\] is not parallel"):
        row_graph(skew)
    overlap = World(bounds=(0, 0, 20, 10), rows=(VineRow((2, 4), (18, 4), 0.5), VineRow((2, 4.3), (18, 4.3), 0.5)),
                    name="overlap")
    with pytest.raises(ValueError, match="overlap across the row direction"):
        row_graph(overlap)
    closed = World(bounds=(0, 0, 20, 10), rows=tuple(VineRow((0.2, y), (19.8, y), 0.5) for y in (2.0, 4.0, 6.0)),
                   row_spacing=2.0, name="closed")
    with pytest.raises(ValueError, match="not connected.*no headland"):
        row_graph(closed)
    with pytest.raises(ValueError, match="wider than the free strip"):
        row_graph(small_field(), headland_offset=3.0)


def test_unreachable_hotspot_is_an_error_or_a_counted_warning():
    # a wide field with rows only in its lower part: the upper part is far from every line
    world = World(bounds=(0, 0, 20, 30), rows=small_field().rows, row_spacing=2.0, name="half")
    g = row_graph(world)
    xy = [(6.0, 3.0), (10.0, 25.0), (12.0, 28.0)]
    with pytest.raises(UnreachableHotspotError, match=r"2 hotspot\(s\) farther than 2 m") as e:
        plan_tractor(g, xy)
    assert e.value.indices == (1, 2)
    with pytest.warns(UnreachableHotspotWarning, match="2 of 3 hotspots"):
        plan = plan_tractor(g, xy, unreachable="skip")
    assert plan.kept == (0,) and plan.skipped == (1, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert plan_tractor(g, xy, tolerance=30.0).kept == (0, 1, 2)


def test_bad_parameters_are_refused():
    g = row_graph(small_field())
    for kw, needle in [({"speed": 0}, "speed"), ({"treatment_s": -1}, "treatment_s"), ({"tractors": 0}, "tractors"),
                       ({"capacity": 0}, "capacity"), ({"unreachable": "drop"}, "unreachable"),
                       # a slip of units, not a tractor: the hours would mean nothing
                       ({"speed": 1e-300}, "speed must be .* from 0.01 to 30"), ({"speed": 50.0}, "from 0.01 to 30"),
                       ({"treatment_s": 1e300}, "treatment_s must be .* from 0 to 86400")]:
        with pytest.raises(ValueError, match=needle):
            plan_tractor(g, [(6.0, 3.0)], **kw)


def test_tractors_beyond_one_per_hotspot_stay_home_and_a_huge_fleet_is_refused():
    from vinescout.planning.tractor import MAX_TRACTORS

    g = row_graph(small_field())
    xy = [(6.0, 3.0), (15.0, 7.0)]
    plan = plan_tractor(g, xy, tractors=5, time_limit_s=0.2)
    assert len(plan.routes) == 5 and plan.routes[2:] == ((0,), (0,), (0,))
    assert sorted(n for r in plan.routes for n in r[1:]) == [1, 2]
    assert plan.notes == ("3 of 5 tractors stay home: only 2 hotspots to treat",)
    assert plan_tractor(g, np.zeros((0, 2)), tractors=3).routes == ((0,), (0,), (0,))
    with pytest.raises(ValueError, match=rf"tractors must be a whole number from 1 to {MAX_TRACTORS} .*got 101"):
        plan_tractor(g, xy, tractors=MAX_TRACTORS + 1)


def test_too_many_hotspots_are_refused_before_the_distance_matrix():
    from vinescout.planning.tractor import MAX_HOTSPOTS

    g = row_graph(small_field())
    xy = np.tile([[6.0, 3.0]], (MAX_HOTSPOTS + 1, 1))
    with pytest.raises(ValueError, match=rf"{MAX_HOTSPOTS + 1} hotspots is more than one tractor plan takes"):
        plan_tractor(g, xy)


def test_ordered_length_with_and_without_turning_in_aisles_by_hand():
    from vinescout.planning.tractor import ordered_length

    g = row_graph(small_field())
    _, pts = distance_matrix(g, [(10.0, 3.0), (8.0, 3.0)])  # B is 2 m behind A in the same aisle
    # entrance (1, 1) -> A: 2 + 9; A -> B: 2; B -> entrance: 7 + 2
    assert ordered_length(g, pts, [0, 1, 2]) == pytest.approx(22.0)
    # no turning inside the aisle: past A to the east end (9), turn on the headland, back to B (11),
    # on west to the end (7) and down to the entrance (2)
    assert ordered_length(g, pts, [0, 1, 2], turn_in_aisles=False) == pytest.approx(11 + 9 + 11 + 7 + 2)
    assert ordered_length(g, pts, [0, 2, 1], turn_in_aisles=False) == pytest.approx(2 + 7 + 2 + 9 + 18 + 2)


def test_random_hotspots_on_the_vines_lie_in_the_canopies():
    from vinescout.experiments.tractor import random_hotspots

    w = generate_vineyard("env3")
    xy = random_hotspots(w, 200, np.random.default_rng(1))
    ys = np.array([r.start[1] for r in w.rows])
    assert np.abs(xy[:, 1, None] - ys[None]).min(axis=1).max() <= w.rows[0].canopy_width / 2
    assert xy[:, 0].min() >= w.rows[0].start[0] and xy[:, 0].max() <= w.rows[0].end[0]
    np.testing.assert_array_equal(xy, random_hotspots(w, 200, np.random.default_rng(1)))
    g = row_graph(w)
    assert project_points(g, xy).offset.max() <= w.row_spacing / 2
