"""The tractor's row graph over a field of several blocks joined across service alleys."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
import shapely

from vinescout.experiments.tractor import random_hotspots
from vinescout.geometry import arc_lengths
from vinescout.planning.tractor import (
    SPEED, distance_matrix, entrance_point, full_pass, nearest_on_graph, plan_tractor, point_distances,
    project_points, row_graph,
)
from vinescout.world import BlockLayout, VineRow, World, block_world, find_blocks, generate_blocks, generate_vineyard
from vinescout.world.vineyard import VineyardSpec

SMALL = BlockLayout(2, 2, block=VineyardSpec(width=20.0, height=15.0, headland=2.0), alley=3.0, name="small")
"""Blocks of 5 rows (y = 1.9 ... 13.1 in each) from x = 2 to 18, 3 m alleys: headland lines
1 m beyond the row ends, so the drive across an alley along an aisle is 1 + 3 + 1 = 5 m."""


@pytest.fixture(scope="module")
def small():
    w = generate_blocks(SMALL)
    return w, row_graph(w)


@pytest.fixture(scope="module")
def default():
    w = generate_blocks()
    return w, row_graph(w)


def test_aisles_come_block_by_block_each_in_order_across(small):
    w, g = small
    assert g.n_blocks == 4 and g.n_aisles == 4 * 6  # 4 between the rows and 2 outer ones per block
    np.testing.assert_array_equal(g.block_of_aisle, np.repeat(np.arange(4), 6))
    np.testing.assert_array_equal(g.edges[: g.n_aisles], np.arange(2 * g.n_aisles).reshape(-1, 2))
    for k, rect in enumerate(w.meta["blocks"]):
        mine = g.nodes[2 * 6 * k: 2 * 6 * (k + 1)]
        np.testing.assert_allclose(mine[0::2, 0], rect[0] + 1.0)  # start side: 1 m into the 2 m headland
        np.testing.assert_allclose(mine[1::2, 0], rect[2] - 1.0)
        np.testing.assert_allclose(mine[0::2, 1], rect[1] + 0.5 + 2.8 * np.arange(6))  # south to north
    assert g.headlands == (True, True) and g.link_reach > 0 and g.n_links > 0


def test_each_block_is_the_graph_of_its_block_world(small):
    """Per block, the aisles and headland segments are those of the block alone (headland
    room measured in the block's rectangle, not the field's box)."""
    w, g = small
    for k, rows in enumerate(find_blocks(w)):
        alone = row_graph(block_world(w, rows))
        sl = slice(2 * 6 * k, 2 * 6 * (k + 1))
        np.testing.assert_array_equal(g.nodes[sl], alone.nodes)
        np.testing.assert_array_equal(g.node_distances[sl, sl] <= alone.node_distances + 1e-9, True)


def test_one_block_gives_exactly_the_old_graph():
    env3 = generate_vineyard("env3")
    one = generate_blocks(BlockLayout(1, 1, block=VineyardSpec(width=40.0, height=40.0, headland=2.0), name="env3"))
    a, b = row_graph(env3), row_graph(one)
    for f in ("nodes", "edges", "lengths", "node_distances", "predecessors"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert (a.n_aisles, a.bounds, a.headlands, b.block_of_aisle, b.n_links) == (b.n_aisles, b.bounds, b.headlands,
                                                                                 None, 0)
    assert full_pass(a).length == full_pass(b).length


def test_distance_inside_one_aisle_is_the_along_difference(small):
    _, g = small
    for aisle in (0, 7, 15, 23):
        a, b = g.nodes[2 * aisle], g.nodes[2 * aisle + 1]
        xy = [a + 0.2 * (b - a), a + 0.7 * (b - a)]
        d = point_distances(g, project_points(g, xy))
        assert d[0, 1] == pytest.approx(0.5 * np.linalg.norm(b - a), abs=1e-9)


def test_same_aisle_of_blocks_side_by_side_is_the_straight_drive_across_the_alley(small):
    _, g = small
    for k in range(6):
        y = g.nodes[2 * k, 1]
        assert g.nodes[2 * (6 + k), 1] == pytest.approx(y)  # block 1 is east of block 0, rows collinear
        for x1, x2 in ((5.0, 30.0), (18.5, 24.5), (2.0, 40.0)):
            pts = project_points(g, [(x1, y), (x2, y)])
            assert pts.edge.tolist() == [k, 6 + k]
            assert point_distances(g, pts)[0, 1] == pytest.approx(x2 - x1, abs=1e-9)


def test_blocks_north_of_each_other_are_joined_across_the_alley(small):
    _, g = small
    # outer aisles 0.5 m inside the blocks: block 0's northern one at y = 14.5, block 2's southern at 18.5
    pts = project_points(g, [(10.0, 14.5), (10.0, 18.5)])
    assert pts.edge.tolist() == [5, 12]
    assert point_distances(g, pts)[0, 1] == pytest.approx(9.0 + 4.0 + 9.0, abs=1e-9)  # west headland, 4 m across


def test_distances_are_a_symmetric_metric_on_random_points(small):
    w, g = small
    rng = np.random.default_rng(5)
    m, pts = distance_matrix(g, rng.uniform(w.bounds[:2], w.bounds[2:], (40, 2)))
    np.testing.assert_array_equal(m, m.T)
    assert np.all(np.diag(m) == 0)
    assert np.all(m[:, :, None] <= m[:, None, :] + m.T[None, :, :] + 1e-9)
    straight = np.linalg.norm(pts.snapped[:, None] - pts.snapped[None], axis=2)
    assert np.all(m >= straight - 1e-9)  # never shorter than the crow flies


def staggered() -> World:
    """Two blocks along x; in the western one the northern rows reach 6 m further east,
    so a straight drive from the southern aisles' east ends (x = 15) to the east block's
    northern aisles (x = 23) would cut through them. A third block 10 m north makes the
    reach long enough for such drives to be candidates."""
    ys = (2.0, 4.8, 7.6, 10.4)
    west = tuple(VineRow((2.0, y), (14.0 if k < 2 else 20.0, y), 0.6) for k, y in enumerate(ys))
    east = tuple(VineRow((24.0, y), (40.0, y), 0.6) for y in ys)
    north = tuple(VineRow((2.0, y), (20.0, y), 0.6) for y in (22.4, 25.2))
    return World(bounds=(0.0, 0.0, 42.0, 27.6), rows=west + east + north, row_spacing=2.8, name="staggered")


@pytest.mark.parametrize("which", ["default", "staggered"])
def test_every_edge_is_drivable(which, default):
    """Aisles, headlands and links stay in the field and cross no canopy; links are no
    longer than the reach."""
    w, g = default if which == "default" else (staggered(), row_graph(staggered()))
    segs = shapely.linestrings(g.segments())
    assert shapely.covers(w.boundary, segs).all()
    hits = shapely.STRtree([r.footprint for r in w.rows]).query(segs, predicate="intersects")
    assert hits.size == 0
    links = g.lengths[len(g.edges) - g.n_links:]
    assert g.n_links > 0 and links.max() <= g.link_reach + 1e-9
    a, b = (g.nodes[g.edges[len(g.edges) - g.n_links:, k]] for k in (0, 1))
    ab = b - a
    t = np.einsum("lnk,lk->ln", g.nodes[None] - a[:, None], ab) / np.einsum("lk,lk->l", ab, ab)[:, None]
    inner = (t > 1e-9) & (t < 1 - 1e-9)
    gap = np.linalg.norm(g.nodes[None] - (a[:, None] + t[..., None] * ab[:, None]), axis=2)
    assert not np.any(inner & (gap < 1e-9))  # no link runs through another node (along an aisle, say)
    if which == "default":
        assert g.link_reach == pytest.approx(4.5 + w.row_spacing)  # longest needed link: 1 + 2.5 + 1 m along a row


def test_every_vine_hotspot_of_every_block_is_reachable(default):
    w, g = default
    xy = random_hotspots(w, 2000, np.random.default_rng(3))
    pts = project_points(g, xy)
    assert pts.offset.max() <= w.row_spacing / 2 + 1e-9
    assert set(g.block_of_aisle[pts.edge[pts.edge < g.n_aisles]]) == set(range(25))


def test_plan_over_blocks_is_the_best_permutation(small):
    w, g = small
    xy = [(5.0, 3.4), (30.0, 9.0), (12.0, 25.0), (35.0, 28.0), (19.0, 16.0), (21.5, 7.0)]  # all four blocks, alleys
    plan = plan_tractor(g, xy)
    d = point_distances(g, plan.points)
    best = min(d[0, p[0]] + sum(d[a, b] for a, b in zip(p, p[1:])) + d[p[-1], 0]
               for p in itertools.permutations(range(1, 7)))
    assert plan.lengths_m[0] == pytest.approx(best, abs=1e-6)
    path = plan.paths[0]
    assert arc_lengths(path)[-1] == pytest.approx(plan.lengths_m[0], abs=1e-6)
    assert nearest_on_graph(g, path).offset.max() < 1e-9
    np.testing.assert_allclose(entrance_point(g).snapped[0], [1.0, 0.5])


def test_full_pass_of_the_default_field_sweeps_block_by_block(default):
    w, g = default
    fp = full_pass(g)
    assert sorted(fp.aisle_order) == list(range(g.n_aisles)) and g.n_aisles == 25 * 14
    blocks = [int(g.block_of_aisle[a]) for a in fp.aisle_order]
    seen = [b for k, b in enumerate(blocks) if k == 0 or b != blocks[k - 1]]
    assert seen in (list(g.block_sweep), list(g.block_sweep)[::-1])  # each block once, in the serpentine
    assert g.block_sweep[:6] == (0, 5, 10, 15, 20, 21)  # up the western column, down the next
    least = g.aisle_lengths.sum() + 25 * 13 * w.row_spacing  # every aisle, 13 moves between aisles per block
    assert least <= fp.length <= least + 800.0
    assert arc_lengths(fp.path)[-1] == pytest.approx(fp.length, abs=1e-6)
    assert 19.0 <= fp.time_s(SPEED) / 3600 <= 21.0  # the paper: about 20 h
    sub = full_pass(g, aisles=[3, 200, 17])
    assert sub.aisle_order in ((3, 17, 200), (200, 17, 3))


def test_rows_at_equal_offsets_in_different_blocks_are_no_overlap():
    w = generate_blocks(BlockLayout(2, 1))
    g = row_graph(w)  # the single-block graph would call rows[0] and rows[13] overlapping
    assert g.n_blocks == 2 and g.n_aisles == 28


def test_blocks_no_drive_can_join_are_an_error():
    w = generate_blocks(SMALL)
    field = shapely.box(*w.bounds).difference(shapely.box(19.5, 0.0, 22.5, w.bounds[3]))  # the alley is a ditch
    cut = replace(w, boundary=field)
    with pytest.raises(ValueError, match=r"not connected: blocks \[1, 3\] cannot be reached from block 0"):
        row_graph(cut)


def test_errors_name_the_block():
    w = generate_blocks(SMALL)
    with pytest.raises(ValueError, match=r"headland_offset 2.5 m is wider than the free strip of 2.000 m beyond "
                                         r"the rows' start ends in field 'small' \(block 0, rows 0..4\)"):
        row_graph(w, headland_offset=2.5)
    skew = World(bounds=w.bounds, rows=w.rows + (VineRow((30.0, 20.0), (36.0, 26.0), 0.5),), row_spacing=2.8)
    with pytest.raises(ValueError, match=r"not parallel to rows\[0\]"):
        row_graph(skew)
