"""Hotspot map: merging detections into hotspots and scoring against the truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vinescout.mission.hotspots import merge_detections, score_hotspots


def test_detections_of_one_plant_merge_and_far_ones_do_not():
    rng = np.random.default_rng(0)
    plant_a = np.array([10.0, 5.0]) + rng.normal(0, 0.15, (12, 2))
    plant_b = np.array([30.0, 5.0]) + rng.normal(0, 0.15, (5, 2))
    m = merge_detections(np.vstack([plant_a, plant_b]), radius=1.0)
    assert len(m) == 2
    order = np.argsort(m.xy[:, 0])
    assert m.detections[order].tolist() == [12, 5]
    np.testing.assert_allclose(m.xy[order[0]], plant_a.mean(axis=0))
    assert set(m.members[:12]) == {m.members[0]} and m.members[12] != m.members[0]


def test_merging_chains_and_weights_by_score():
    xy = np.array([[0.0, 0.0], [0.9, 0.0], [1.8, 0.0], [5.0, 0.0]])
    m = merge_detections(xy, np.array([1.0, 1.0, 2.0, 0.5]), radius=1.0)
    assert len(m) == 2  # 0 - 0.9 - 1.8 chain into one
    big = int(np.argmax(m.detections))
    assert m.detections[big] == 3 and m.score[big] == 4.0
    assert m.xy[big, 0] == pytest.approx((0.0 + 0.9 + 2 * 1.8) / 4.0)


def test_score_rules():
    true = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    reported = np.array([[1.5, 0.0], [0.5, 0.5], [10.0, 2.5], [40.0, 0.0]])
    s = score_hotspots(true, reported, match_radius=2.0)
    assert (s.true, s.reported, s.found, s.false) == (3, 4, 1, 2)
    assert s.recall == pytest.approx(1 / 3) and s.precision == pytest.approx(0.5)
    assert score_hotspots(np.array([[0.0, 0.0]]), np.array([[2.0, 0.0]])).found == 1  # exactly 2 m counts
    assert score_hotspots(np.zeros((0, 2)), np.zeros((0, 2))).recall == 1.0
    assert score_hotspots(true, np.zeros((0, 2))).recall == 0.0
    # nothing reported: nothing false, precision 1 (the tractor stays home, no false trip)
    assert score_hotspots(true, np.zeros((0, 2))).precision == 1.0
    assert score_hotspots(np.zeros((0, 2)), reported).precision == 0.0  # all false when there is nothing to find


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), max_size=30),
       st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), max_size=30))
def test_score_equals_brute_force(true, reported):
    t, r = np.array(true).reshape(-1, 2), np.array(reported).reshape(-1, 2)
    s = score_hotspots(t, r)
    found = sum(any(math.dist(a, b) <= 2.0 for b in r) for a in t)
    false = sum(not any(math.dist(a, b) <= 2.0 for b in t) for a in r)
    assert (s.found, s.false) == (found, false)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match=r"detections\[1\] is not finite"):
        merge_detections(np.array([[0.0, 0.0], [np.nan, 1.0]]))
    with pytest.raises(ValueError, match="radius"):
        merge_detections(np.zeros((2, 2)), radius=0.0)
    for bad in ([1.0, np.nan], [1.0, -0.5], [1.0]):  # a score weights the centre: NaN, negative or missing is refused
        with pytest.raises(ValueError, match="scores must be 2 finite values >= 0"):
            merge_detections(np.zeros((2, 2)), np.array(bad))
    with pytest.raises(ValueError, match="shape"):
        score_hotspots(np.zeros((3, 3)), np.zeros((1, 2)))
