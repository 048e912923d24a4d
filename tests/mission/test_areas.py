"""Areas: one per block, or bands of whole aisles where one battery cannot fly a block."""

from __future__ import annotations

import numpy as np
import pytest

from vinescout.mission.areas import AreaError, area_of_points, split_areas
from vinescout.planning.coverage import CoverageSpec
from vinescout.world import World, generate_vineyard
from vinescout.world.vineyard import VineyardSpec, generate_blocks

from .conftest import small_field


def test_one_area_per_block_of_the_default_field():
    world = generate_blocks()
    areas = split_areas(world)
    assert len(areas) == 25
    assert [list(a.rect) for a in areas] == world.meta["blocks"]
    assert all(a.plan.flight_time <= 300.0 for a in areas)
    assert sorted(r for a in areas for r in a.rows) == list(range(len(world.rows)))


def test_a_block_too_long_for_one_battery_becomes_bands_of_whole_aisles():
    world = generate_vineyard(VineyardSpec(width=80.0, height=40.0, headland=2.0, name="long"))
    whole = split_areas(world, CoverageSpec(exploring_budget=10_000.0))
    assert len(whole) == 1 and whole[0].plan.flight_time > 300.0
    areas = split_areas(world)
    assert len(areas) >= 2
    assert all(a.plan.flight_time <= 300.0 for a in areas)
    rows = [r for a in areas for r in a.rows]
    assert sorted(rows) == list(range(len(world.rows)))  # every row in exactly one band
    for a in areas:  # a band is consecutive rows across the block
        assert list(a.rows) == list(range(min(a.rows), max(a.rows) + 1))
        assert a.plan.rows_seen_once == len(a.rows)  # each band sees all its rows
    xy = np.array([[40.0, world.rows[r].start[1] + 1.4] for r in (0, len(world.rows) - 2)])
    assert (area_of_points(areas, xy) >= 0).all()


def test_a_field_without_rows_is_refused():
    with pytest.raises(AreaError, match="no vine rows"):
        split_areas(World(bounds=(0.0, 0.0, 30.0, 30.0)))


def test_points_in_an_alley_belong_to_no_area():
    areas = split_areas(small_field())
    assert area_of_points(areas, np.array([[21.0, 5.0], [5.0, 5.0]])).tolist() == [-1, 0]
