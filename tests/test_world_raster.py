"""Conservative rasterization: exact against a per-cell shapely check."""

from __future__ import annotations


import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from vinescout.grid import GridSpec
from vinescout.world.model import BARREL_HEIGHT, BARREL_RADIUS, Circle, VineRow, World
from vinescout.world.raster import TOUCH_EPS, circle_cells, rasterize, world_grid
from vinescout.world.vineyard import VineyardSpec, generate_vineyard


def cell_boxes(grid: GridSpec) -> np.ndarray:
    r, c = np.mgrid[0 : grid.shape[0], 0 : grid.shape[1]]
    x0, y0 = grid.origin
    h = grid.cell
    return shapely.box(x0 + c * h, y0 + r * h, x0 + (c + 1) * h, y0 + (r + 1) * h)


def brute_force(world: World, grid: GridSpec, include_barrels: bool = True) -> np.ndarray:
    """Per cell: does the closed square touch a canopy rectangle or a true circle?"""
    boxes = cell_boxes(grid)
    occ = np.zeros(grid.shape, dtype=bool)
    for row in world.rows:
        occ |= shapely.distance(boxes, row.footprint) <= TOUCH_EPS
    circles = list(world.posts) + (list(world.barrels) if include_barrels else [])
    for c in circles:
        occ |= shapely.distance(boxes, shapely.Point(c.x, c.y)) <= c.radius + TOUCH_EPS
    return occ


def random_world(rng: np.random.Generator) -> World:
    w, h = rng.uniform(2.0, 4.0, size=2)
    rows = []
    for _ in range(rng.integers(1, 4)):
        a, b = rng.uniform((0, 0), (w, h), size=(2, 2))
        rows.append(VineRow(tuple(a), tuple(b), float(rng.uniform(0.03, 0.7))))
    posts = [Circle(*rng.uniform((-0.2, -0.2), (w + 0.2, h + 0.2)), float(rng.uniform(0.0, 0.1)), 1.8) for _ in range(6)]
    barrels = [Circle(*rng.uniform((0, 0), (w, h)), float(rng.uniform(0.05, 0.7)), 1.2) for _ in range(4)]
    return World((0.0, 0.0, float(w), float(h)), tuple(rows), tuple(posts), tuple(barrels))


@pytest.mark.parametrize("seed", range(12))
def test_exact_against_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    world = random_world(rng)
    grids = [
        world_grid(world),
        # an unaligned grid of another cell size that only partly covers the world
        GridSpec((float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5))), (23, 31), float(rng.uniform(0.06, 0.15))),
    ]
    for grid in grids:
        for include in (True, False):
            got = rasterize(world, grid, include_barrels=include)
            want = brute_force(world, grid, include_barrels=include)
            assert got.shape == grid.shape and got.dtype == bool
            assert np.array_equal(got, want), f"seed {seed}: {np.argwhere(got != want)[:5]}"


def test_rotated_vineyard_matches_brute_force() -> None:
    world = generate_vineyard(VineyardSpec(width=8.0, height=6.0, headland=1.0, orientation=0.5))
    assert len(world.rows) == 2
    grid = world_grid(world)
    occ = rasterize(world, grid)
    assert np.array_equal(occ, brute_force(world, grid))
    # the middle of the aisle between the two rows is free
    mid = np.mean([world.rows[0].start, world.rows[0].end, world.rows[1].start, world.rows[1].end], axis=0)
    r, c = grid.to_cell(mid)
    assert not occ[r, c]


# exact binary fractions: a 0.25 m grid at the origin, so edges are exactly k / 4
GRID = GridSpec((0.0, 0.0), (8, 8), 0.25)


def circle_world(x: float, y: float, r: float) -> World:
    return World((0.0, 0.0, 2.0, 2.0), barrels=(Circle(x, y, r, BARREL_HEIGHT),))


def test_circle_touching_only_an_edge_marks_the_cell() -> None:
    occ = rasterize(circle_world(1.0, 0.125, 0.5), GRID)  # leftmost point (0.5, 0.125): right edge of col 1
    assert occ[0, 1] and not occ[0, 0]
    occ = rasterize(circle_world(1.0, 0.125, 0.5 - 1e-6), GRID)
    assert not occ[0, 1]


def test_circle_touching_only_a_corner_marks_the_cell() -> None:
    # 3-4-5 triangle: centre (1.25, 1.5), radius 1.25 reaches the corner (0.5, 0.5) exactly
    occ = rasterize(circle_world(1.25, 1.5, 1.25), GRID)
    assert occ[1, 1]  # cell [0.25, 0.5] x [0.25, 0.5] touches at its upper-right corner only
    assert not occ[1, 0] and not occ[0, 1]
    occ = rasterize(circle_world(1.25, 1.5, 1.25 - 1e-6), GRID)
    assert not occ[1, 1]


def test_rectangle_edge_on_grid_line_marks_both_sides() -> None:
    row = VineRow((0.5, 1.0), (1.5, 1.0), 0.5)  # canopy y in [0.75, 1.25], x in [0.5, 1.5]
    occ = rasterize(World((0.0, 0.0, 2.0, 2.0), rows=(row,)), GRID)
    rows, cols = np.nonzero(occ.any(axis=1))[0], np.nonzero(occ.any(axis=0))[0]
    assert rows.tolist() == [2, 3, 4, 5]  # [0.5, 0.75] touches y = 0.75, [1.25, 1.5] touches y = 1.25
    assert cols.tolist() == [1, 2, 3, 4, 5, 6]


def test_env3_rows_occupy_expected_cells() -> None:
    world = generate_vineyard("env3")
    spec = world.meta["spec"]
    occ = rasterize(world)
    assert occ.shape == (400, 400)
    half = spec["canopy_width"] / 2
    expected_rows = set()
    for row in world.rows:
        y = row.start[1]
        # closed cells touching [y - half, y + half]; canopy edges lie on grid lines here
        lo, hi = int(round((y - half) / 0.1)) - 1, int(round((y + half) / 0.1))
        expected_rows.update(range(lo, hi + 1))
    first_col = int(round(spec["headland"] / 0.1)) - 1
    last_col = int(round((spec["width"] - spec["headland"]) / 0.1))
    inside = occ[:, first_col : last_col + 1]
    assert set(np.nonzero(inside.all(axis=1))[0].tolist()) == expected_rows
    assert set(np.nonzero(inside.any(axis=1))[0].tolist()) == expected_rows
    assert not occ[:, :first_col].any() and not occ[:, last_col + 1 :].any()
    assert len(world.rows) == 14 and len(expected_rows) == 14 * 8


def test_barrels_flag_and_world_grid() -> None:
    world = generate_vineyard("env1").with_barrels((Circle(0.8, 0.8, BARREL_RADIUS, BARREL_HEIGHT),))
    grid = world_grid(world)
    assert grid.origin == (0.0, 0.0) and grid.shape == (100, 100) and grid.cell == 0.1
    with_b, without = rasterize(world), rasterize(world, include_barrels=False)
    assert with_b[8, 8] and not without[8, 8]
    assert np.array_equal(with_b & ~without, rasterize(World(world.bounds, barrels=world.barrels)))
    assert rasterize(world, cell=0.2).shape == (50, 50)


def test_circle_cells_window_matches_rasterize() -> None:
    grid = GridSpec((0.0, 0.0), (50, 50), 0.1)
    rs, cs, mask = circle_cells(grid, 2.03, 1.97, BARREL_RADIUS)
    full = np.zeros(grid.shape, dtype=bool)
    full[rs, cs] = mask
    world = World((0.0, 0.0, 5.0, 5.0), barrels=(Circle(2.03, 1.97, BARREL_RADIUS, 1.2),))
    assert np.array_equal(full, rasterize(world, grid))
    rs, cs, mask = circle_cells(grid, -5.0, -5.0, 0.5)  # off the grid
    assert mask.size == 0


def test_field_rasterizes_every_row() -> None:
    world = generate_vineyard("field")
    occ = rasterize(world)
    assert occ.shape == (2000, 2000)
    # each 0.6 m canopy whose edges fall on cell lines touches 7-8 cell rows; 71 rows in all
    rows_hit = occ[:, 1000]
    starts = np.flatnonzero(rows_hit[1:] & ~rows_hit[:-1])
    assert len(starts) == len(world.rows)


@settings(max_examples=60, deadline=None)
@given(
    x=st.floats(-0.3, 1.3),
    y=st.floats(-0.3, 1.3),
    r=st.floats(0.0, 0.6),
    # offsets within a few TOUCH_EPS of a cell line make the two exact tests disagree by
    # rounding at the tolerance itself; keep the offset clear of that scale
    ox=st.floats(-0.05, 0.05).filter(lambda v: v == 0.0 or abs(v) > 1e-6),
    cell=st.sampled_from([0.1, 0.125, 0.07]),
)
def test_single_circle_property(x: float, y: float, r: float, ox: float, cell: float) -> None:
    grid = GridSpec((ox, -ox), (14, 14), cell)
    world = World((0.0, 0.0, 1.0, 1.0), barrels=(Circle(x, y, r, 1.2),))
    assert np.array_equal(rasterize(world, grid), brute_force(world, grid))


# --- fields that are not their bounding box ------------------------------------------------

from shapely.geometry import Polygon  # noqa: E402

from vinescout.world.raster import GridTooLargeError, MAX_RASTER_CELLS, outside_cells  # noqa: E402


def star_field(rng: np.random.Generator) -> Polygon:
    """A random star-shaped (so simple, mostly concave) polygon, with a square hole when one fits."""
    k = int(rng.integers(5, 11))
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    rad = rng.uniform(0.8, 2.0, k)
    shell = np.column_stack([2.0 + rad * np.cos(ang), 2.0 + rad * np.sin(ang)])
    hole = 2.0 + np.array([[-0.3, -0.3], [0.33, -0.3], [0.33, 0.27], [-0.3, 0.27]])
    poly = Polygon(shell, [hole])
    return poly if poly.is_valid else Polygon(shell)


def outside_brute_force(field: Polygon, grid: GridSpec) -> np.ndarray:
    """Per cell: is the closed square (shrunk by the tolerance) not wholly inside the field?"""
    r, c = np.mgrid[0 : grid.shape[0], 0 : grid.shape[1]]
    x0, y0 = grid.origin
    h, e = grid.cell, TOUCH_EPS
    boxes = shapely.box(x0 + c * h + e, y0 + r * h + e, x0 + (c + 1) * h - e, y0 + (r + 1) * h - e)
    return ~shapely.within(boxes, field)


@pytest.mark.parametrize("seed", range(8))
def test_cells_outside_a_concave_holed_field_are_exact(seed: int) -> None:
    rng = np.random.default_rng(seed)
    field = star_field(rng)
    world = World(tuple(field.bounds), boundary=field)
    assert not world.is_box
    for grid in (world_grid(world), GridSpec((float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5))),
                                             (37, 43), float(rng.uniform(0.07, 0.13)))):
        want = outside_brute_force(field, grid)
        assert np.array_equal(outside_cells(world, grid), want)
        assert np.array_equal(rasterize(world, grid), want)  # no obstacles: only the outside is marked
        assert not rasterize(world, grid, include_outside=False).any()


def test_field_edges_on_grid_lines_leave_the_inside_cells_free() -> None:
    L = Polygon([(0, 0), (4, 0), (4, 2), (2, 2), (2, 4), (0, 4)])
    world = World((0.0, 0.0, 4.0, 4.0), boundary=L)
    out = outside_cells(world)
    assert out.shape == (40, 40)
    assert out[20:, 20:].all() and not out[:20, :].any() and not out[:, :20].any()
    assert out.sum() == 400


def test_a_box_field_marks_nothing_outside_and_a_rotated_box_is_not_a_box() -> None:
    world = generate_vineyard("env1")
    assert world.is_box and not outside_cells(world).any()
    diamond = Polygon([(2, 0), (4, 2), (2, 4), (0, 2)])
    out = outside_cells(World((0.0, 0.0, 4.0, 4.0), boundary=diamond))
    assert out[0, 0] and out[-1, -1] and not out[20, 20]


def test_a_grid_past_the_limit_is_refused_before_allocating() -> None:
    side = int(np.sqrt(MAX_RASTER_CELLS)) + 1
    huge = World((0.0, 0.0, side * 0.1, side * 0.1))
    with pytest.raises(GridTooLargeError, match=rf"{side} x {side} grid .* exceeds MAX_RASTER_CELLS"):
        rasterize(huge)
    with pytest.raises(GridTooLargeError, match="vinescout.world.raster.MAX_RASTER_CELLS"):
        world_grid(huge)
    with pytest.raises(GridTooLargeError):
        rasterize(generate_vineyard("env1"), GridSpec((0.0, 0.0), (side, side), 0.1))
