"""Random barrel placement: counts, overlaps, waypoint clearance and reachability."""

from __future__ import annotations


import numpy as np
import pytest
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from vinescout.world.barrels import (PASSAGE_MARGIN, WAYPOINT_CLEARANCE, BarrelPlacementError, barrel_count,
                                     place_barrels)
from vinescout.world.model import BARREL_HEIGHT, BARREL_RADIUS, VineRow, World
from vinescout.world.raster import rasterize, world_grid
from vinescout.world.vineyard import generate_vineyard


def boustrophedon(world: World, step: float = 4.0) -> np.ndarray:
    """Waypoints down the aisles (midway between consecutive rows), alternating direction."""
    ys = [r.start[1] for r in world.rows]
    x0, x1 = world.rows[0].start[0], world.rows[0].end[0]
    xs = np.arange(x0, x1 + 1e-9, step)
    pts = []
    for i, y in enumerate((a + b) / 2 for a, b in zip(ys[:-1], ys[1:])):
        pts += [(x, y) for x in (xs if i % 2 == 0 else xs[::-1])]
    return np.array(pts)


def components_8_no_corner_cutting(free: np.ndarray) -> np.ndarray:
    """Component label per cell of the planner's graph: 8-connected, diagonal steps only
    when both orthogonal neighbours are free (built directly, not via 4-connectivity)."""
    rows, cols = free.shape
    idx = np.arange(free.size).reshape(free.shape)
    src, dst = [], []
    for dr, dc in [(0, 1), (1, 0), (1, 1), (1, -1)]:
        r0, r1 = 0, rows - dr
        c0, c1 = max(0, -dc), cols - max(0, dc)
        a = (slice(r0, r1), slice(c0, c1))
        b = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
        ok = free[a] & free[b]
        if dr and dc:  # both orthogonal neighbours of the diagonal step
            ok &= free[r0 + dr : r1 + dr, c0:c1] & free[r0:r1, c0 + dc : c1 + dc]
        src.append(idx[a][ok])
        dst.append(idx[b][ok])
    s, d = np.concatenate(src), np.concatenate(dst)
    graph = coo_matrix((np.ones(len(s)), (s, d)), shape=(free.size, free.size))
    _, labels = connected_components(graph, directed=False)
    return labels.reshape(free.shape)


def assert_valid(world: World, result: World, waypoints: np.ndarray, n: int) -> None:
    bar = np.array([[b.x, b.y] for b in result.barrels])
    assert len(result.barrels) == n
    assert all(b.radius == BARREL_RADIUS and b.height == BARREL_HEIGHT for b in result.barrels)
    assert result.rows == world.rows and result.posts == world.posts
    xmin, ymin, xmax, ymax = world.bounds
    assert np.all(bar[:, 0] - BARREL_RADIUS >= xmin) and np.all(bar[:, 0] + BARREL_RADIUS <= xmax)
    assert np.all(bar[:, 1] - BARREL_RADIUS >= ymin) and np.all(bar[:, 1] + BARREL_RADIUS <= ymax)
    d = np.hypot(bar[:, None, 0] - bar[None, :, 0], bar[:, None, 1] - bar[None, :, 1])
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 2 * BARREL_RADIUS - 1e-12
    centres = shapely.points(bar)
    for row in world.rows:
        assert shapely.distance(centres, row.footprint).min() >= BARREL_RADIUS
    for p in world.posts:
        assert np.hypot(bar[:, 0] - p.x, bar[:, 1] - p.y).min() >= BARREL_RADIUS + p.radius
    if len(waypoints):
        dw = np.hypot(bar[:, None, 0] - waypoints[None, :, 0], bar[:, None, 1] - waypoints[None, :, 1])
        assert dw.min() >= BARREL_RADIUS + WAYPOINT_CLEARANCE
    grid = world_grid(result)
    free = ~rasterize(result, grid)
    cells = grid.to_cell(waypoints)
    assert free[cells[:, 0], cells[:, 1]].all()
    labels = components_8_no_corner_cutting(free)
    wl = labels[cells[:, 0], cells[:, 1]]
    assert np.all(wl[1:] == wl[:-1]), "a waypoint is cut off from the previous one"


@pytest.fixture(scope="module")
def env3() -> World:
    return generate_vineyard("env3")


def test_barrel_count(env3: World) -> None:
    assert barrel_count(env3, 10) == 160
    assert barrel_count(env3, 2) == 32
    assert barrel_count(env3, 0) == 0
    assert barrel_count(generate_vineyard("env1"), 5) == 5
    with pytest.raises(ValueError):
        barrel_count(env3, -1)
    with pytest.raises(ValueError):
        barrel_count(env3, float("nan"))


def test_ten_percent_of_env3(env3: World) -> None:
    wps = boustrophedon(env3)
    result = place_barrels(env3, 10, wps, np.random.default_rng(0))
    assert_valid(env3, result, wps, 160)


@pytest.mark.parametrize("seed", [1, 2])
def test_two_percent_dense_waypoints(env3: World, seed: int) -> None:
    wps = boustrophedon(env3, step=1.0)
    result = place_barrels(env3, 2, wps, np.random.default_rng(seed))
    assert_valid(env3, result, wps, 32)


def test_deterministic_for_a_seed(env3: World) -> None:
    wps = boustrophedon(env3)
    a = place_barrels(env3, 2, wps, np.random.default_rng(7))
    b = place_barrels(env3, 2, wps, np.random.default_rng(7))
    c = place_barrels(env3, 2, wps, np.random.default_rng(8))
    assert a.barrels == b.barrels
    assert a.barrels != c.barrels


def test_count_keyword_and_zero(env3: World) -> None:
    wps = boustrophedon(env3)
    assert len(place_barrels(env3, None, wps, np.random.default_rng(0), count=7).barrels) == 7
    assert place_barrels(env3, 0, wps, np.random.default_rng(0)).barrels == ()
    with pytest.raises(ValueError, match="exactly one"):
        place_barrels(env3, 2, wps, np.random.default_rng(0), count=3)
    with pytest.raises(ValueError, match="exactly one"):
        place_barrels(env3, None, wps, np.random.default_rng(0))


def test_existing_barrels_are_replaced(env3: World) -> None:
    wps = boustrophedon(env3)
    once = place_barrels(env3, 1, wps, np.random.default_rng(0))
    twice = place_barrels(once, 1, wps, np.random.default_rng(0))
    assert twice.barrels == once.barrels


def test_narrow_corridor_is_never_blocked() -> None:
    """A 1.8 m corridor (a wall of canopy above it): a barrel leaves 0.67 m, nearly closing
    the 0.33 m passage the default keeps (the wall and the edge grown by whole cells), so
    the reachability check decides; the end waypoints must stay connected."""
    wall = VineRow((0.0, 2.3), (6.0, 2.3), 1.0)  # canopy y in [1.8, 2.8]
    world = World((0.0, 0.0, 6.0, 2.8), rows=(wall,))
    wps = np.array([[0.25, 0.9], [5.75, 0.9]])
    for seed in range(6):
        result = place_barrels(world, None, wps, np.random.default_rng(seed), count=2, max_attempts=3000)
        assert_valid(world, result, wps, 2)


def test_too_many_barrels_raise_quickly() -> None:
    world = generate_vineyard("env1")
    with pytest.raises(BarrelPlacementError, match=r"placed 0 of 90 barrels.*m\^2") as info:
        place_barrels(world, 90, np.zeros((0, 2)), np.random.default_rng(0))
    assert info.value.placed == 0 and info.value.requested == 90
    assert isinstance(info.value, ValueError)


def test_attempts_exhausted_raise_with_progress() -> None:
    world = generate_vineyard("env1")
    wps = boustrophedon(world, step=0.5)
    with pytest.raises(BarrelPlacementError, match=r"placed \d+ of 40 barrels: no valid position found in 300") as info:
        place_barrels(world, 40, wps, np.random.default_rng(0), max_attempts=300)
    assert info.value.placed < 40


def test_waypoint_on_obstacle_names_its_index(env3: World) -> None:
    wps = boustrophedon(env3)
    bad = wps.copy()
    bad[3] = env3.rows[2].start[0] + 5.0, env3.rows[2].start[1]  # on a row's trunk line
    with pytest.raises(ValueError, match=r"waypoint 3 .* on an obstacle"):
        place_barrels(env3, 1, bad, np.random.default_rng(0))
    bad = wps.copy()
    bad[5] = (-1.0, 3.0)
    with pytest.raises(ValueError, match=r"waypoint 5 .* outside"):
        place_barrels(env3, 1, bad, np.random.default_rng(0))


def test_disconnected_waypoints_are_rejected() -> None:
    wall = VineRow((3.0, 0.0), (3.0, 4.0), 0.4)  # splits the box in two
    world = World((0.0, 0.0, 6.0, 4.0), rows=(wall,))
    with pytest.raises(ValueError, match="waypoint 1 is not reachable from waypoint 0"):
        place_barrels(world, 1, np.array([[1.0, 2.0], [5.0, 2.0]]), np.random.default_rng(0))


@pytest.mark.parametrize("seed", range(4))
def test_local_shortcut_never_hides_a_split(seed: int) -> None:
    """Whenever the local test calls a new blob harmless, no two remaining free cells
    that were connected become disconnected (checked by global labelling)."""
    from scipy import ndimage

    from vinescout.grid import GridSpec
    from vinescout.world.barrels import _locally_harmless
    from vinescout.world.model import Circle
    from vinescout.world.raster import circle_cells

    rng = np.random.default_rng(seed)
    four = ndimage.generate_binary_structure(2, 1)
    grid = GridSpec((0.0, 0.0), (40, 40), 0.1)
    circles = [Circle(*rng.uniform(0, 4, 2), float(rng.uniform(0.1, 0.5)), 1.0) for _ in range(10)]
    occ = rasterize(World((0.0, 0.0, 4.0, 4.0), barrels=tuple(circles)), grid)
    harmless = 0
    for _ in range(150):
        rs, cs, mask = circle_cells(grid, *rng.uniform(0, 4, 2), float(rng.uniform(0.1, 0.6)))
        new = mask & ~occ[rs, cs]
        if not new.any() or not _locally_harmless(occ, rs, cs, new):
            continue
        harmless += 1
        after = occ.copy()
        after[rs, cs] |= new
        before_l, _ = ndimage.label(~occ, structure=four)
        after_l, _ = ndimage.label(~after, structure=four)
        keep = ~after
        pairs = np.unique(np.stack([before_l[keep], after_l[keep]], axis=1), axis=0)
        assert len(np.unique(pairs[:, 0])) == len(pairs), "an old component was split"
    assert harmless > 20


# --- fields that are not their bounding box ------------------------------------------------

from shapely.geometry import Polygon  # noqa: E402

from vinescout.errors import VinescoutError  # noqa: E402
from vinescout.world.vineyard import vineyard_in_field  # noqa: E402


@pytest.fixture(scope="module")
def holed_l() -> World:
    shell = [(0, 0), (30, 0), (30, 15), (15, 15), (15, 30), (0, 30)]
    return vineyard_in_field(Polygon(shell, [[(4, 4), (10, 4), (10, 9.5), (4, 9.5)]]), name="holed-L")


def test_barrels_stay_inside_a_concave_holed_field(holed_l: World) -> None:
    from vinescout.planning.coverage import plan_coverage

    wps = plan_coverage(holed_l).waypoints[:, :2]
    assert barrel_count(holed_l, 10) == round(0.1 * holed_l.boundary.area)  # the field's area, holes excluded
    result = place_barrels(holed_l, 10, wps, np.random.default_rng(3))
    n = barrel_count(holed_l, 10)
    disks = shapely.buffer(shapely.points([(b.x, b.y) for b in result.barrels]), BARREL_RADIUS - 1e-9)
    assert len(result.barrels) == n
    assert shapely.within(disks, holed_l.boundary).all()  # off the notch and out of the hole
    assert_valid(holed_l, result, wps, n)
    assert result.boundary.equals(holed_l.boundary)


def test_a_waypoint_in_a_hole_is_named(holed_l: World) -> None:
    with pytest.raises(BarrelPlacementError, match=r"waypoint 1 at \(7\.000, 7\.000\) is outside the field polygon"):
        place_barrels(holed_l, 1, np.array([[2.0, 2.0], [7.0, 7.0]]), np.random.default_rng(0))


def test_barrel_errors_are_the_projects_clear_error(env3: World) -> None:
    wps = boustrophedon(env3)
    for kwargs, word in (({"count": 2.5}, "count"), ({"count": True}, "count"), ({"radius": 0.0}, "radius"),
                         ({"clearance": -1.0}, "clearance"), ({"height": float("inf")}, "height"),
                         ({"max_attempts": -1}, "max_attempts")):
        args = {"count": 3, **kwargs}
        with pytest.raises(BarrelPlacementError, match=word) as info:
            place_barrels(env3, None, wps, np.random.default_rng(0), **args)
        assert isinstance(info.value, VinescoutError)


def test_no_barrel_leaves_a_gap_narrower_than_the_drone() -> None:
    """A 1.25 m corridor: any barrel in it leaves at most 1.25 - 1.128 = 0.12 m, less than
    the Crazyflie's 0.13 m. A point fits through (drone_radius=0 places one); the drone
    does not, so with the default no barrel can go between the two waypoints."""
    wall = VineRow((0.0, 1.75), (6.0, 1.75), 1.0)  # canopy y in [1.25, 2.25]
    world = World((0.0, 0.0, 6.0, 2.25), rows=(wall,))
    wps = np.array([[0.2, 0.625], [5.8, 0.625]])
    placed = place_barrels(world, None, wps, np.random.default_rng(0), count=1, max_attempts=2000, drone_radius=0.0,
                           passage_margin=0.0)
    assert len(placed.barrels) == 1
    with pytest.raises(BarrelPlacementError, match="placed 0 of 1"):
        place_barrels(world, None, wps, np.random.default_rng(0), count=1, max_attempts=2000, passage_margin=0.0)


def test_the_passage_left_keeps_a_margin_beside_the_drone() -> None:
    """A 1.45 m corridor: a barrel in it leaves at most 1.45 - 1.128 = 0.32 m, more than the
    drone's 0.13 m but less than the 0.33 m passage the default margin keeps (0.065 + 0.10
    each side): the body-only rule places one, the default none."""
    wall = VineRow((0.0, 1.95), (6.0, 1.95), 1.0)  # canopy y in [1.45, 2.45]
    world = World((0.0, 0.0, 6.0, 2.45), rows=(wall,))
    wps = np.array([[0.2, 0.725], [5.8, 0.725]])
    placed = place_barrels(world, None, wps, np.random.default_rng(0), count=1, max_attempts=2000,
                           passage_margin=0.0)
    (b,) = placed.barrels
    gap = max(b.y - b.radius, 1.45 - (b.y + b.radius))
    assert 0.13 <= gap < 0.33  # the slot the body-only rule accepts
    with pytest.raises(BarrelPlacementError, match="placed 0 of 1"):
        place_barrels(world, None, wps, np.random.default_rng(0), count=1, max_attempts=2000)
    assert PASSAGE_MARGIN == 0.10


def test_waypoints_cut_off_for_the_drone_are_refused() -> None:
    """Two rows 0.12 m apart leave a slot a point passes (one free cell) and the drone does not."""
    a = VineRow((3.0, 0.0), (3.0, 1.99), 0.4)
    b = VineRow((3.0, 2.11), (3.0, 4.0), 0.4)
    world = World((0.0, 0.0, 6.0, 4.0), rows=(a, b))
    wps = np.array([[1.0, 2.0], [5.0, 2.0]])
    assert place_barrels(world, 0, wps, np.random.default_rng(0), drone_radius=0.0,
                         passage_margin=0.0).barrels == ()
    with pytest.raises(BarrelPlacementError, match="not reachable .* passage 0.13 m wide"):
        place_barrels(world, 0, wps, np.random.default_rng(0), passage_margin=0.0)


def test_the_field_edge_is_a_wall_for_the_drone() -> None:
    """A 1.25 m strip of field with nothing else in it: a barrel leaves at most 0.12 m to
    an edge, less than the drone, which must stay in the field as the planners keep it."""
    world = World((0.0, 0.0, 6.0, 1.25))
    wps = np.array([[0.2, 0.625], [5.8, 0.625]])
    assert len(place_barrels(world, None, wps, np.random.default_rng(0), count=1, max_attempts=2000,
                             drone_radius=0.0, passage_margin=0.0).barrels) == 1
    with pytest.raises(BarrelPlacementError, match="placed 0 of 1"):
        place_barrels(world, None, wps, np.random.default_rng(0), count=1, max_attempts=2000, passage_margin=0.0)
