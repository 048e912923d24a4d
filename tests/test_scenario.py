import numpy as np
import pytest

from vinescout.mission.scenario import ScenarioConfig, build_scenario
from vinescout.planning.astar import astar
from vinescout.world.raster import rasterize, world_grid


@pytest.mark.parametrize("env, pct, n", [("env1", 10.0, 10), ("env2", 5.0, 20), ("env3", 10.0, 160)])
def test_paper_barrel_densities_keep_every_next_waypoint_reachable_by_astar(env, pct, n):
    sc = build_scenario(ScenarioConfig(env=env, barrel_percent=pct, seed=7))
    assert len(sc.world.barrels) == n
    grid = world_grid(sc.world)
    occ = rasterize(sc.world, grid)
    cost = np.where(occ, np.inf, 0.0)
    cells = grid.to_cell(sc.plan.waypoints[:, :2])
    assert not occ[cells[:, 0], cells[:, 1]].any()  # never on a waypoint
    for a, b in zip(cells[:-1], cells[1:]):
        assert astar(cost, tuple(a), tuple(b)).path is not None


def test_same_seed_same_world_other_seed_other_world():
    a = build_scenario(ScenarioConfig(env="env2", barrel_percent=2.0, seed=1))
    b = build_scenario(ScenarioConfig(env="env2", barrel_percent=2.0, seed=1))
    c = build_scenario(ScenarioConfig(env="env2", barrel_percent=2.0, seed=2))
    assert a.world.barrels == b.world.barrels
    assert a.world.barrels != c.world.barrels
    np.testing.assert_array_equal(a.plan.path, c.plan.path)  # barrels are unknown to the global plan


def test_the_passage_margin_reaches_the_barrel_placement():
    """The scenario's passage rule is the one its barrels are placed with: the body-only
    rule (0) keeps layouts the default's wider passage refuses, so the layouts differ."""
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.world.barrels import PASSAGE_MARGIN

    assert ScenarioConfig().passage_margin == PASSAGE_MARGIN
    wide = build_scenario(ScenarioConfig("env3", 10.0, 0))
    body = build_scenario(ScenarioConfig("env3", 10.0, 0, passage_margin=0.0))
    assert len(wide.world.barrels) == len(body.world.barrels) == 160
    assert wide.world.barrels != body.world.barrels
