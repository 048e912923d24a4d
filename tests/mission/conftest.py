from __future__ import annotations

import pytest

from vinescout.mission.pests import PestSpec
from vinescout.mission.run import MissionConfig, run_mission
from vinescout.world.vineyard import BlockLayout, VineyardSpec, generate_blocks


def small_field():
    """2 x 2 blocks of 20 x 20 m (a quarter of a minute of flight each)."""
    block = VineyardSpec(width=20.0, height=20.0, headland=2.0, name="block")
    return generate_blocks(BlockLayout(blocks_x=2, blocks_y=2, block=block, alley=2.5, name="small"))


SMALL = MissionConfig(barrel_percent=2.0, pests=PestSpec(hotspots=4, lookalike_plants=2, beetles_min=20, beetles_max=40))


@pytest.fixture(scope="session")
def small_world():
    return small_field()


@pytest.fixture(scope="session")
def small_mission(small_world):
    return run_mission(SMALL, small_world, workers=1)
