"""Thinning keeps what a person sees: every dropped point within tolerance, ends kept."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from vinescout.viewer.downsample import decimate, decimation_step, simplify


def test_a_straight_aisle_keeps_its_two_ends():
    xy = np.column_stack([np.arange(0, 40.01, 0.1), np.full(401, 3.0)])
    assert simplify(xy, 0.02).tolist() == [0, 400]


def test_a_coverage_turn_keeps_its_corners():
    xy = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2]], dtype=float)
    assert simplify(xy, 0.01).tolist() == [0, 2, 4, 6]


def test_a_point_behind_a_segment_is_measured_to_its_end():
    # collinear but 5 m back past the start: the perpendicular distance (0) would drop it
    xy = np.array([[0, 0], [-5, 0], [10, 0]], dtype=float)
    assert simplify(xy, 1.0).tolist() == [0, 1, 2]
    xy = np.array([[0, 0], [15, 0], [10, 0]], dtype=float)
    assert simplify(xy, 1.0).tolist() == [0, 1, 2]


def test_a_loop_back_to_its_start_is_not_collapsed():
    xy = np.array([[0, 0], [5, 0], [5, 5], [0, 0]], dtype=float)
    assert simplify(xy, 0.1).tolist() == [0, 1, 2, 3]


# micrometre coordinates: shapely's own distance to a 1e-240 m segment is inf (the
# oracle's limit, not the thinning's)
_COORD = st.floats(-50, 50).map(lambda v: round(v, 6))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(_COORD, _COORD), min_size=0, max_size=60), st.floats(0.001, 5.0))
def test_every_dropped_point_lies_within_tolerance(points, tol):
    xy = np.array(points, dtype=float).reshape(-1, 2)
    keep = simplify(xy, tol)
    if len(xy) == 0:
        assert len(keep) == 0
        return
    assert keep[0] == 0 and keep[-1] == len(xy) - 1 and np.all(np.diff(keep) > 0)
    kept = xy[keep]
    line = LineString(kept) if len(kept) > 1 else Point(kept[0])
    for p in xy:
        assert line.distance(Point(p)) <= tol + 1e-9


def test_decimation_fits_the_budget_and_keeps_the_last_sample():
    assert decimation_step(39_000, 60_000) == 1
    assert decimation_step(120_001, 60_000) == 3
    idx = decimate(10, 4)
    assert idx.tolist() == [0, 4, 8, 9]
    assert decimate(0, 3).tolist() == []
    with pytest.raises(ValueError):
        decimation_step(10, 0)


def test_a_vanishingly_short_segment_is_measured_without_dividing_by_zero():
    import warnings

    xy = np.array([[0.0, 0.0], [0.0, 5.0], [1e-240, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the squared length underflowed to 0: 0 / 0
        assert simplify(xy, 1.0).tolist() == [0, 1, 2]
