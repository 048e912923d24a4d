"""The top-view plot: shapes as collections (one per kind), field outlines with holes."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, PolyCollection
from shapely.geometry import Polygon

from vinescout.planning.coverage import plan_coverage
from vinescout.viz.world import plot_world
from vinescout.world.model import BARREL_HEIGHT, BARREL_RADIUS, Circle
from vinescout.world.vineyard import generate_vineyard, vineyard_in_field


def test_many_barrels_are_one_collection_not_one_patch_each() -> None:
    world = generate_vineyard("env2")
    xy = np.random.default_rng(0).uniform(0.5, 19.5, size=(20_000, 2))
    world = world.with_barrels(tuple(Circle(float(x), float(y), BARREL_RADIUS, BARREL_HEIGHT) for x, y in xy))
    fig, ax = plot_world(world)
    assert len(ax.patches) == 0
    circles = [c for c in ax.collections if isinstance(c, EllipseCollection)]
    assert sorted(len(c.get_offsets()) for c in circles) == sorted([len(world.posts), 20_000])
    canopies = [c for c in ax.collections if isinstance(c, PolyCollection) and not isinstance(c, EllipseCollection)]
    assert len(canopies) == 1 and len(canopies[0].get_paths()) == len(world.rows)


def test_a_holed_field_is_drawn_with_its_outline_shaded_outside() -> None:
    field = Polygon([(0, 0), (30, 0), (30, 15), (15, 15), (15, 30), (0, 30)], [[(4, 4), (10, 4), (10, 9.5), (4, 9.5)]])
    world = vineyard_in_field(field)
    fig, ax = plot_world(world, plan_coverage(world), title="")
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())

    def grey(x: float, y: float) -> bool:
        px, py = ax.transData.transform((x, y))
        return bool(np.all(img[int(img.shape[0] - py), int(px), :3] == 217))  # the shade, 0.85 grey

    assert grey(7.0, 7.0) and grey(25.0, 25.0)  # the hole and the notch
    assert not grey(2.0, 25.0) and not grey(12.0, 1.0)  # the field
    with pytest.raises(TypeError):
        plot_world(world, None, ax, "")  # type: ignore[misc]  # options are keywords
