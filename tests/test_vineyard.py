"""The vineyard generator and the paper's presets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vinescout.world.vineyard import PRESETS, VineyardSpec, generate_vineyard, preset, row_offsets


@pytest.mark.parametrize("name,side", [("env1", 10.0), ("env2", 20.0), ("env3", 40.0), ("field", 200.0)])
def test_preset_sizes(name: str, side: float) -> None:
    w = generate_vineyard(name)
    assert w.bounds == (0.0, 0.0, side, side)
    assert w.name == name and w.row_spacing == PRESETS[name].row_spacing
    assert w.barrels == () and w.hotspots == ()
    assert w.meta["spec"]["width"] == side


def test_preset_lookup() -> None:
    assert preset("ENV3") is PRESETS["env3"]
    with pytest.raises(ValueError, match="unknown preset 'env9'"):
        preset("env9")
    assert generate_vineyard(PRESETS["env2"]) == generate_vineyard("env2")


@pytest.mark.parametrize("name", ["env1", "env2", "env3", "field"])
def test_row_count_spacing_and_centring(name: str) -> None:
    spec = PRESETS[name]
    w = generate_vineyard(spec)
    ys = np.array([r.start[1] for r in w.rows])
    assert len(w.rows) == math.floor(spec.height / spec.row_spacing)
    assert np.allclose(np.diff(ys), spec.row_spacing)
    assert ys[0] == pytest.approx(spec.height - ys[-1])  # centred across the block
    for r in w.rows:
        assert r.start[1] == r.end[1]
        assert r.start[0] == pytest.approx(spec.headland) and r.end[0] == pytest.approx(spec.width - spec.headland)
        assert r.canopy_width == spec.canopy_width and r.height == spec.canopy_height
        assert r.footprint.bounds[1] >= 0 and r.footprint.bounds[3] <= spec.height


def test_env3_counts() -> None:
    w = generate_vineyard("env3")
    assert len(w.rows) == 14
    n_posts_per_row = len(w.posts) // len(w.rows)
    assert n_posts_per_row * len(w.rows) == len(w.posts)
    xs = sorted({p.x for p in w.posts})
    assert xs[0] == 2.0 and xs[-1] == 38.0 and max(np.diff(xs)) <= PRESETS["env3"].post_spacing + 1e-9
    assert all(p.radius == 0.05 for p in w.posts)


@pytest.mark.parametrize("theta", [0.3, math.pi / 4, -1.0, math.pi / 2])
def test_orientation_rotates_and_keeps_row_spacing(theta: float) -> None:
    spec = VineyardSpec(width=30.0, height=20.0, orientation=theta)
    flat, rot = generate_vineyard(VineyardSpec(width=30.0, height=20.0)), generate_vineyard(spec)
    assert len(rot.rows) == len(flat.rows) and len(rot.posts) == len(flat.posts)
    d = np.array([math.cos(theta), math.sin(theta)])
    normal = np.array([-d[1], d[0]])
    for r in rot.rows:
        v = np.subtract(r.end, r.start)
        assert np.allclose(v / np.linalg.norm(v), d)
        assert np.linalg.norm(v) == pytest.approx(30.0 - 2 * spec.headland)
    offsets = np.array([np.dot(r.start, normal) for r in rot.rows])
    assert np.allclose(np.diff(offsets), spec.row_spacing)
    # rotated about the block centre; bounds are the rotated block's box and hold every row
    centres = np.array([np.add(r.start, r.end) / 2 for r in rot.rows])
    assert np.allclose(centres.mean(axis=0), (15.0, 10.0))
    xmin, ymin, xmax, ymax = rot.bounds
    c, s = abs(math.cos(theta)), abs(math.sin(theta))
    assert xmax - xmin == pytest.approx(30 * c + 20 * s) and ymax - ymin == pytest.approx(30 * s + 20 * c)
    for r in rot.rows:
        fx0, fy0, fx1, fy1 = r.footprint.bounds
        assert fx0 >= xmin - 1e-9 and fy0 >= ymin - 1e-9 and fx1 <= xmax + 1e-9 and fy1 <= ymax + 1e-9


def test_row_offsets_single_row() -> None:
    assert row_offsets(VineyardSpec(width=10.0, height=3.0, row_spacing=2.8)).tolist() == pytest.approx([1.5])


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"width": 0.0}, "width"),
        ({"height": -5.0}, "height"),
        ({"row_spacing": 0.5, "canopy_width": 0.6}, "row_spacing"),
        ({"canopy_width": 0.0}, "canopy_width"),
        ({"headland": 20.0}, "headland"),
        ({"headland": -1.0}, "headland"),
        ({"post_spacing": 0.0}, "post_spacing"),
        ({"post_radius": -0.01}, "post_radius"),
    ],
)
def test_invalid_spec_errors(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"invalid .*{field}"):
        VineyardSpec(**kwargs)


def test_block_too_narrow_for_a_row() -> None:
    with pytest.raises(ValueError, match="holds no row"):
        generate_vineyard(VineyardSpec(width=10.0, height=2.0, row_spacing=2.8))


# --- rows filling a field polygon ----------------------------------------------------------

import shapely  # noqa: E402
from shapely.geometry import Polygon  # noqa: E402

from vinescout.world.model import WorldError  # noqa: E402
from vinescout.world.vineyard import MAX_OBJECTS, MIN_ROW_LENGTH, vineyard_in_field  # noqa: E402


@pytest.mark.parametrize("theta", [0.0, 0.4])
def test_rows_fill_a_holed_concave_field_with_their_headland(theta: float) -> None:
    field = Polygon([(0, 0), (40, 0), (40, 20), (20, 20), (20, 40), (0, 40)], [[(8, 6), (14, 6), (14, 12), (8, 12)]])
    spec = VineyardSpec(orientation=theta, headland=1.5)
    w = vineyard_in_field(field, spec, name="plot")
    assert w.boundary.equals(field) and w.bounds == (0.0, 0.0, 40.0, 40.0) and not w.is_box
    canopies = shapely.union_all([r.footprint for r in w.rows])
    assert canopies.distance(field.exterior) >= spec.headland - 1e-6
    assert canopies.distance(field.interiors[0]) >= spec.headland - 1e-6
    d = np.array([math.cos(theta), math.sin(theta)])
    for r in w.rows:
        v = np.subtract(r.end, r.start)
        assert np.linalg.norm(v) >= MIN_ROW_LENGTH and np.allclose(v / np.linalg.norm(v), d)
    offsets = np.unique(np.round([np.dot(r.start, (-d[1], d[0])) for r in w.rows], 6))
    assert np.allclose(np.diff(offsets), spec.row_spacing)
    assert len(w.rows) > len(offsets)  # the hole and the notch cut some lines in two
    assert all(field.covers(shapely.Point(p.x, p.y)) for p in w.posts)


def test_a_field_too_small_for_a_row_is_refused() -> None:
    with pytest.raises(WorldError, match="holds no row"):
        vineyard_in_field(Polygon([(0, 0), (0.5, 0), (0.5, 0.5), (0, 0.5)]))
    with pytest.raises(WorldError, match="not a valid polygon"):
        vineyard_in_field(Polygon([(0, 0), (4, 4), (4, 0), (0, 4)]))


def test_runaway_layouts_are_refused_before_generating() -> None:
    with pytest.raises(WorldError, match=r"MAX_OBJECTS \(200,000\)"):
        generate_vineyard(VineyardSpec(width=2000.0, height=2000.0, post_spacing=1.0))
    with pytest.raises(WorldError, match="more than MAX_OBJECTS"):
        generate_vineyard(VineyardSpec(width=10.0, height=1e7, row_spacing=0.7, canopy_width=0.1, headland=1.0))
    assert MAX_OBJECTS >= 10 * len(generate_vineyard("field").posts)


@pytest.mark.parametrize("field, value", [("width", math.inf), ("height", math.nan), ("orientation", math.inf),
                                          ("canopy_height", 0.0), ("post_spacing", math.nan), ("width", True)])
def test_non_finite_spec_values_are_refused(field: str, value: float) -> None:
    with pytest.raises(WorldError, match=rf"invalid .*{field}"):
        VineyardSpec(**{field: value})
