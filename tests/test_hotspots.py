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


def test_lookalike_detections_vote_at_the_hotspot_of_their_nearest_pest_detection():
    from vinescout.mission.hotspots import lookalike_votes

    pest = np.array([[0.0, 0.0], [0.5, 0.0], [10.0, 0.0]])
    hm = merge_detections(pest, radius=1.0)
    order = hm.members  # hotspot of each pest detection
    other = np.array([[1.2, 0.0],    # 0.7 m from (0.5, 0): votes at the first hotspot
                      [-0.9, 0.1],   # 0.91 m from (0, 0): first hotspot
                      [10.0, 0.99],  # second hotspot
                      [5.0, 0.0],    # farther than 1 m from every pest detection: no vote
                      [11.5, 0.0]])  # 1.5 m: no vote
    votes = lookalike_votes(hm, pest, other, radius=1.0)
    assert votes[order[0]] == 2 and votes[order[2]] == 1 and votes.sum() == 3
    assert lookalike_votes(hm, pest, np.zeros((0, 2))).tolist() == [0, 0]
    with pytest.raises(ValueError, match="3 pest detections for a hotspot map merged from 2"):
        lookalike_votes(merge_detections(pest[:2]), pest, other)
    with pytest.raises(ValueError, match="radius"):
        lookalike_votes(hm, pest, other, radius=0.0)


def _det(label: str, x: float, y: float = 0.0) -> dict:
    return {"label": label, "x": x, "y": y, "score": 0.5}


def test_a_hotspot_outvoted_by_lookalikes_is_not_reported():
    from vinescout.mission.run import MissionConfig, hotspot_map

    pop, cet = "popillia_japonica", "cetonia_aurata"
    dets = ([_det(pop, 0.0)] + [_det(cet, 0.1 * k) for k in range(1, 4)]  # 1 Popillia among 4: a look-alike plant
            + [_det(pop, 20.0), _det(cet, 20.2)]  # a tie: reported (a missed pest costs more than a stop)
            + [_det(pop, 40.0), _det(pop, 40.1), _det(cet, 40.3)]  # a Popillia majority
            + [_det(cet, 60.0), {"label": pop, "x": None, "y": None, "score": 0.9}])  # no pest there; unplaced
    hm, keep, votes = hotspot_map(MissionConfig(), dets)
    by_x = {round(float(x)): (bool(k), int(v)) for (x, _), k, v in zip(hm.xy, keep, votes)}
    assert by_x == {0: (False, 3), 20: (True, 1), 40: (True, 1)}
    _, keep_all, _ = hotspot_map(MissionConfig(species_vote=0.0), dets)
    assert keep_all.all()
    _, keep_strict, _ = hotspot_map(MissionConfig(species_vote=0.6), dets)
    assert keep_strict.tolist() == [False, False, True]
    _, keep_two, _ = hotspot_map(MissionConfig(min_detections=2), dets)
    assert keep_two.sum() == 1
    for bad in (-0.1, 1.5, float("nan"), "half", True):
        with pytest.raises(Exception, match="species_vote must be a share from 0 to 1"):
            MissionConfig(species_vote=bad)


def test_a_cluster_of_zero_scores_sits_at_its_plain_centroid():
    """Weights of 0 (a detector that reports no confidence) must not put the hotspot at
    the origin: such a cluster falls back to the unweighted centroid."""
    m = merge_detections(np.array([[10.0, 4.0], [10.5, 4.0], [30.0, 8.0]]), np.array([0.0, 0.0, 0.8]))
    order = np.argsort(m.xy[:, 0])
    np.testing.assert_allclose(m.xy[order], [[10.25, 4.0], [30.0, 8.0]])
    assert m.detections[order].tolist() == [2, 1] and m.score[order].tolist() == [0.0, 0.8]
