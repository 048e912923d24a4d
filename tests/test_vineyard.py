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
