"""Fields of blocks separated by service alleys: the layout, finding blocks from geometry,
and cutting one block out as the world one drone flies."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import shapely
from shapely import affinity

from vinescout.world import (
    BLOCK_PRESETS, BARREL_HEIGHT, BARREL_RADIUS, BlockLayout, Circle, Hotspot, VineRow, World, WorldError,
    block_rect, block_world, find_blocks, generate_blocks, generate_vineyard,
)
from vinescout.world import vineyard
from vinescout.world.geojson import read_geojson, write_geojson
from vinescout.world.vineyard import VineyardSpec


def translated(world: World, dx: float, dy: float) -> tuple[list, list]:
    rows = [((r.start[0] + dx, r.start[1] + dy), (r.end[0] + dx, r.end[1] + dy), r.canopy_width, r.height)
            for r in world.rows]
    posts = [(p.x + dx, p.y + dy, p.radius, p.height) for p in world.posts]
    return rows, posts


def as_tuples(world: World) -> tuple[list, list]:
    return ([(r.start, r.end, r.canopy_width, r.height) for r in world.rows],
            [(p.x, p.y, p.radius, p.height) for p in world.posts])


def test_default_layout_is_the_200_m_field_as_25_blocks():
    layout = BLOCK_PRESETS["blocks"]
    assert layout == BlockLayout() and layout.size == (200.0, 200.0)
    w = generate_blocks()
    assert w.bounds == (0.0, 0.0, 200.0, 200.0) and w.is_box and w.name == "blocks"
    assert w.row_spacing == layout.block.row_spacing
    rects = w.meta["blocks"]
    assert len(rects) == 25 and w.meta["layout"]["blocks_x"] == 5
    assert rects[0] == [0.0, 0.0, 38.0, 38.0] and rects[1] == [40.5, 0.0, 78.5, 38.0]  # west to east first
    assert rects[5] == [0.0, 40.5, 38.0, 78.5] and rects[-1] == [162.0, 162.0, 200.0, 200.0]
    base = generate_vineyard(layout.block)
    assert len(w.rows) == 25 * len(base.rows) and len(w.posts) == 25 * len(base.posts)


def test_each_block_world_is_the_block_generated_alone_translated():
    layout = BlockLayout()
    w = generate_blocks(layout)
    base = generate_vineyard(layout.block)
    blocks = find_blocks(w)
    for k, rows in enumerate(blocks):
        i, j = k % layout.blocks_x, k // layout.blocks_x
        ox, oy = layout.origin(i, j)
        sub = block_world(w, rows)
        assert as_tuples(sub) == translated(base, ox, oy)
        assert list(sub.bounds) == w.meta["blocks"][k] and sub.is_box
        assert sub.name == f"blocks-block{k}" and sub.row_spacing == w.row_spacing
        assert sub.meta["spec"] == w.meta["layout"]["block"] and sub.meta["rows"] == list(rows)


def test_find_blocks_recovers_the_blocks_in_meta_order_from_geometry_alone():
    w = generate_blocks()
    n = len(generate_vineyard(BlockLayout().block).rows)
    expected = [tuple(range(k * n, (k + 1) * n)) for k in range(25)]
    assert find_blocks(w) == expected
    assert find_blocks(replace(w, meta={})) == expected
    # each block's rows lie in its own meta rectangle
    for rows, rect in zip(find_blocks(w), w.meta["blocks"]):
        assert shapely.box(*rect).covers(shapely.union_all([w.rows[i].footprint for i in rows]))


def test_find_blocks_orders_rows_across_whatever_their_order_in_the_world():
    w = generate_blocks(BlockLayout(2, 1))
    rng = np.random.default_rng(0)
    perm = rng.permutation(len(w.rows))
    flipped = tuple(VineRow(r.end, r.start, r.canopy_width, r.height) if k % 3 == 0 else r
                    for k, r in enumerate(w.rows[p] for p in perm))  # some drawn east to west
    shuffled = World(bounds=w.bounds, rows=flipped, row_spacing=w.row_spacing, name="shuffled")
    blocks = find_blocks(shuffled)
    assert [sorted(perm[list(b)].tolist()) for b in blocks] == [list(b) for b in find_blocks(w)]
    for b in blocks:  # ordered across: south to north
        ys = [shuffled.rows[i].start[1] for i in b]
        assert ys == sorted(ys)


def test_one_block_worlds_are_one_block():
    for name in ("env1", "env3", "field"):
        w = generate_vineyard(name)
        assert find_blocks(w) == [tuple(range(len(w.rows)))]
        sub = block_world(w, range(len(w.rows)))
        assert sub.bounds == w.bounds and sub.rows == w.rows and sub.posts == w.posts
    assert find_blocks(World(bounds=(0, 0, 10, 10), name="bare")) == []


@pytest.mark.parametrize("bx,by", [(2, 1), (1, 3)])
def test_small_layouts(bx: int, by: int):
    layout = BlockLayout(bx, by, block=VineyardSpec(width=20.0, height=14.0, headland=2.0), alley=3.0, name="small")
    w = generate_blocks(layout)
    assert w.bounds == (0.0, 0.0, bx * 20.0 + (bx - 1) * 3.0, by * 14.0 + (by - 1) * 3.0)
    blocks = find_blocks(w)
    assert len(blocks) == bx * by == len(w.meta["blocks"])
    base = generate_vineyard(layout.block)
    for k, rows in enumerate(blocks):
        sub = block_world(w, rows)
        assert as_tuples(sub) == translated(base, *layout.origin(k % bx, k // bx))
        assert list(sub.bounds) == w.meta["blocks"][k]


def test_a_field_drawn_elsewhere_rotated_splits_into_its_blocks():
    """Two blocks side by side along the rows and one north of them, rotated by 30 degrees,
    with no meta: found from the rows alone, each ordered across."""
    w = generate_blocks(BlockLayout(2, 2, block=VineyardSpec(width=30.0, height=20.0, headland=2.0), alley=4.0))
    keep = [i for i, r in enumerate(w.rows) if not (r.start[0] > 30 and r.start[1] > 20)]  # drop the NE block
    rot = lambda p: tuple(affinity.rotate(shapely.Point(p), 30, origin=(0, 0)).coords[0])  # noqa: E731
    rows = tuple(VineRow(rot(w.rows[i].start), rot(w.rows[i].end), 0.6) for i in keep)
    xy = np.array([p for r in rows for p in (r.start, r.end)])
    lo, hi = xy.min(axis=0) - 5, xy.max(axis=0) + 5
    drawn = World(bounds=(*lo, *hi), rows=rows, row_spacing=w.row_spacing, name="drawn")
    blocks = find_blocks(drawn)
    n = len(generate_vineyard(VineyardSpec(width=30.0, height=20.0)).rows)
    # turned by 30 degrees the south-east block rises so far north that the north-west
    # block's centroid lies within its y-extent: one band of the two, west to east
    assert blocks == [tuple(range(0, n)), tuple(range(2 * n, 3 * n)), tuple(range(n, 2 * n))]
    # the generic rectangle: half the alley between blocks, the field's box elsewhere
    a, b = (blk for blk in blocks if len(set(blk) & set(range(2 * n))) == n)
    ra, rb = block_rect(drawn, a), block_rect(drawn, b)
    assert ra.intersection(rb).area == pytest.approx(0.0, abs=1e-6)
    assert ra.distance(rb) == pytest.approx(0.0, abs=1e-6)  # they meet in the middle of the alley


def test_collinear_rows_across_an_alley_and_rows_far_apart_are_separate_blocks():
    rows = (VineRow((1, 2), (9, 2), 0.5), VineRow((1, 4), (9, 4), 0.5),  # block A
            VineRow((12, 2), (20, 2), 0.5), VineRow((12, 4), (20, 4), 0.5),  # B: collinear with A, 3 m on
            VineRow((1, 9), (9, 9), 0.5))  # C: 5 m north of A, more than 1.5 spacings
    w = World(bounds=(0, 0, 21, 11), rows=rows, row_spacing=2.0, name="three")
    assert find_blocks(w) == [(0, 1), (2, 3), (4,)]
    assert find_blocks(w, gap=5.0) == [(2, 3), (0, 1, 4)]  # by centroid: B's is the more southern
    for bad in (0, -1.0, math.nan, "2"):
        with pytest.raises(WorldError, match="gap must be a finite number"):
            find_blocks(w, gap=bad)
    # the generic rectangle of A: half the 3 m gap to B east, half the gap to C north, the box elsewhere
    ra = block_rect(w, (0, 1))
    np.testing.assert_allclose(ra.bounds, (0.0, 0.0, 10.5, 4.25 + (8.75 - 4.25) / 2))
    np.testing.assert_allclose(block_rect(w, (0, 1), margin=0.5).bounds, (0.5, 1.25, 9.5, 4.75))


def test_generic_rectangles_tile_the_default_field():
    w = replace(generate_blocks(), meta={})
    rects = [block_rect(w, b) for b in find_blocks(w)]
    assert sum(r.area for r in rects) == pytest.approx(200.0 * 200.0)
    assert shapely.union_all(rects).area == pytest.approx(200.0 * 200.0)
    np.testing.assert_allclose(rects[6].bounds, (39.25, 39.25, 79.75, 79.75))  # half of 6.5 m and 6.3 m gaps


def test_barrels_and_hotspots_go_to_the_block_they_lie_in_and_alley_ones_to_none():
    w = generate_blocks()
    in_block = Circle(10.0, 10.0 + 1.4, BARREL_RADIUS, BARREL_HEIGHT)  # block 0, in an aisle
    alley_x = Circle(39.25, 10.0, BARREL_RADIUS, BARREL_HEIGHT)  # east-west alley between blocks 0 and 1
    crossing = Circle(39.25, 39.25, BARREL_RADIUS, BARREL_HEIGHT)  # where four blocks' alleys meet
    on_edge = Circle(38.0, 20.0, BARREL_RADIUS, BARREL_HEIGHT)  # centre on block 0's edge: in block 0
    w = w.with_barrels((in_block, alley_x, crossing, on_edge)).with_hotspots((Hotspot(20.0, 60.0), Hotspot(39.0, 5)))
    subs = [block_world(w, b) for b in find_blocks(w)]
    assert subs[0].barrels == (in_block, on_edge)
    assert all(s.barrels == () for s in subs[1:])
    assert subs[5].hotspots == (Hotspot(20.0, 60.0),) and sum(len(s.hotspots) for s in subs) == 1


def test_block_world_of_a_field_with_a_hole_cuts_the_outline():
    outline = shapely.box(0, 0, 200, 200).difference(shapely.box(30, 30, 50, 50))
    w = replace(generate_blocks(), boundary=outline)
    sub = block_world(w, find_blocks(w)[0])
    assert sub.boundary.equals(shapely.box(0, 0, 38, 38).difference(shapely.box(30, 30, 38, 38)))
    assert sub.bounds == (0.0, 0.0, 38.0, 38.0) and not sub.is_box


def test_blocks_survive_a_geojson_round_trip(tmp_path):
    w = generate_blocks(BlockLayout(2, 2, block=VineyardSpec(width=20.0, height=14.0), alley=3.0))
    path = tmp_path / "blocks.geojson"
    write_geojson(w, path)
    back = read_geojson(path)
    assert find_blocks(back) == find_blocks(w)
    assert [list(block_world(back, b).bounds) for b in find_blocks(back)] == w.meta["blocks"]


@pytest.mark.parametrize("kw,needle", [
    ({"blocks_x": 0}, "blocks_x must be an integer >= 1"),
    ({"blocks_y": 1.5}, "blocks_y must be an integer >= 1"),
    ({"blocks_x": True}, "blocks_x must be an integer >= 1"),
    ({"alley": -1.0}, "alley must be a finite number of metres >= 0"),
    ({"alley": math.inf}, "alley must be a finite number"),
    ({"block": VineyardSpec(orientation=0.3)}, "block.orientation must be 0"),
    ({"block": "env3"}, "block must be a VineyardSpec"),
    ({"name": ""}, "name must be a non-empty string"),
    ({"blocks_x": 10**6, "blocks_y": 10**6}, "more than MAX_OBJECTS"),
    ({"block": VineyardSpec(width=1e7, height=1e7, row_spacing=1e6, canopy_width=1.0, post_spacing=1e7),
      "blocks_x": 20}, "beyond MAX_COORDINATE"),
])
def test_invalid_layouts_are_refused_with_the_option_named(kw, needle):
    with pytest.raises(WorldError, match=needle):
        BlockLayout(**kw)


def test_generate_blocks_refuses_unknown_presets_and_counts_against_max_objects(monkeypatch):
    with pytest.raises(WorldError, match=r"unknown block layout 'nine'; choose one of \['blocks'\]"):
        generate_blocks("nine")
    with pytest.raises(WorldError, match="layout must be a BlockLayout"):
        generate_blocks(42)  # type: ignore[arg-type]
    layout = BlockLayout(2, 2)
    monkeypatch.setattr(vineyard, "MAX_OBJECTS", 400)  # 4 blocks of 13 rows and 104 posts
    with pytest.raises(WorldError, match="more than MAX_OBJECTS"):
        generate_blocks(layout)


def test_block_world_refuses_bad_rows_and_margins():
    w = generate_blocks(BlockLayout(2, 1))
    for rows, needle in [((), "at least one row"), ((0, 999), "index 999 is not a row"), ((1, 1), "named twice"),
                         (("a",), "sequence of row indices")]:
        with pytest.raises(WorldError, match=needle):
            block_world(w, rows)
    with pytest.raises(WorldError, match="margin must be a finite number of metres >= 0"):
        block_world(w, (0,), margin=-1.0)
    sub = block_world(w, find_blocks(w)[1], margin=0.0, name="east")
    assert sub.name == "east" and len(sub.rows) == 13
    np.testing.assert_allclose(sub.bounds, (42.5, 1.9, 76.5, 36.1))  # the canopies' extent


def test_bands_of_a_block_split_its_rectangle_halfway_between_them():
    w = generate_blocks()
    rows = find_blocks(w)[6]
    south, north = block_world(w, rows[:6]), block_world(w, rows[6:])
    whole = block_world(w, rows)
    assert south.bounds[:3] == whole.bounds[:3]
    assert (north.bounds[0], *north.bounds[2:]) == (whole.bounds[0], *whole.bounds[2:])
    gap_mid = (w.rows[rows[5]].start[1] + w.rows[rows[6]].start[1]) / 2
    assert south.bounds[3] == pytest.approx(gap_mid) and north.bounds[1] == pytest.approx(gap_mid)
    assert south.posts + north.posts == whole.posts
    env3 = generate_vineyard("env3")  # bands of a single-block world: the box, split the same way
    assert block_world(env3, range(7)).bounds == (0.0, 0.0, 40.0, 20.0)
