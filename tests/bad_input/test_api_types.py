"""The Python API given the wrong kind of argument: a VinescoutError that names it (or
an OSError naming the file the user gave), not an AttributeError from deep inside."""

from __future__ import annotations

import numpy as np
import pytest

from vinescout.errors import VinescoutError
from vinescout.planning.costs import cell_costs
from vinescout.planning.coverage import CoverageSpec, plan_coverage
from vinescout.world.barrels import place_barrels
from vinescout.world.geojson import write_geojson
from vinescout.world.vineyard import generate_vineyard


@pytest.fixture(scope="module")
def env1():
    world = generate_vineyard("env1")
    return world, plan_coverage(world)


def test_cell_costs_refuses_an_array_that_holds_no_classes():
    with pytest.raises(VinescoutError, match="integer array of CellClass values, got dtype float64"):
        cell_costs(np.full((4, 4), 1.5), "W")
    assert cell_costs(np.zeros((2, 2), np.uint8), "W").shape == (2, 2)


@pytest.mark.parametrize("rng", [None, 0, "seed"])
def test_place_barrels_wants_a_generator_not_a_seed(env1, rng):
    world, plan = env1
    with pytest.raises(VinescoutError, match="rng must be a numpy Generator"):
        place_barrels(world, 2.0, plan.waypoints, rng)


def test_the_world_builders_name_a_missing_world():
    with pytest.raises(VinescoutError, match="VineyardSpec or a preset name, got NoneType"):
        generate_vineyard(None)
    with pytest.raises(VinescoutError, match="world must be a World, got NoneType"):
        plan_coverage(None, CoverageSpec())


def test_writing_a_world_onto_a_folder_names_the_folder(env1, tmp_path):
    with pytest.raises(IsADirectoryError) as exc:
        write_geojson(env1[0], tmp_path)
    assert exc.value.filename == str(tmp_path) and list(tmp_path.iterdir()) == []
