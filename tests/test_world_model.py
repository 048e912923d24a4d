"""The World model: the field polygon beside its bounds, and values it refuses."""

from __future__ import annotations

import math

import pytest
from shapely.geometry import MultiPolygon, Polygon, box

from vinescout.errors import VinescoutError
from vinescout.world.model import Circle, VineRow, World, WorldError
from vinescout.world.vineyard import generate_vineyard

HOLED_L = Polygon([(0, 0), (30, 0), (30, 15), (15, 15), (15, 30), (0, 30)], [[(4, 4), (10, 4), (10, 9.5), (4, 9.5)]])


def test_a_world_without_a_boundary_is_the_box_of_its_bounds() -> None:
    w = World((1.0, 2.0, 5.0, 4.0))
    assert w.is_box and w.boundary.equals(box(1, 2, 5, 4)) and w.area == 8.0
    assert w == World((1.0, 2.0, 5.0, 4.0), boundary=Polygon([(5, 4), (1, 4), (1, 2), (5, 2)]))  # one canonical box
    assert hash(w) == hash(World((1.0, 2.0, 5.0, 4.0)))
    assert generate_vineyard("env3").is_box


def test_is_free_knows_the_outline_and_the_holes() -> None:
    w = World((0.0, 0.0, 30.0, 30.0), boundary=HOLED_L, posts=(Circle(2.0, 2.0, 0.5, 1.8),))
    assert not w.is_box and w.area == pytest.approx(30 * 15 + 15 * 15 - 6 * 5.5)
    assert w.is_free(12.0, 2.0) and w.is_free(2.0, 25.0)
    assert not w.is_free(7.0, 7.0)  # in the hole
    assert not w.is_free(25.0, 25.0)  # in the notch, inside the bounds
    assert not w.is_free(2.2, 2.0) and not w.is_free(3.0, 2.0, clearance=0.6)  # the post
    assert w.boundary.exterior.is_ccw and not w.boundary.interiors[0].is_ccw  # RFC 7946 winding


@pytest.mark.parametrize("make, words", [
    (lambda: World((0, 0, 30, 30), boundary=HOLED_L.buffer(1.0)), ["bounding box", "is not World.bounds"]),
    (lambda: World((0, 0, 1, 1), boundary=box(0, 0, 1, 1).exterior), ["Polygon or MultiPolygon", "LinearRing"]),
    (lambda: World((0, 0, 20, 10), boundary=MultiPolygon([box(0, 0, 12, 10), box(8, 0, 20, 10)])),
     ["not a valid polygon"]),
    (lambda: World((0, 0, math.inf, 1)), ["World.bounds[2]", "finite"]),
    (lambda: World((0, 0, 2e8, 1)), ["World.bounds[2]", "MAX_COORDINATE"]),
    (lambda: World((0, 0, 1, 1), row_spacing=math.nan), ["World.row_spacing"]),
    (lambda: VineRow((0, 0), (1, 1e300), 0.5), ["VineRow.end y", "MAX_COORDINATE"]),
    (lambda: VineRow((0, 0), (1, 1), -0.5), ["VineRow.canopy_width", ">= 0"]),
    (lambda: Circle(0, 0, 0.1, math.nan), ["Circle.height"]),
    (lambda: Circle("a", 0, 0.1, 1.0), ["Circle.x", "'a'"]),
])
def test_values_that_cannot_describe_a_field_are_refused(make, words: list[str]) -> None:
    with pytest.raises(WorldError) as info:
        make()
    assert isinstance(info.value, VinescoutError)
    for w in words:
        assert w in str(info.value), str(info.value)
