"""The mission's truth: infested plants, look-alikes, and beetles on the canopy faces."""

from __future__ import annotations

import numpy as np
import pytest

from vinescout.mission.pests import PestSpec, PestSpecError, generate_pests, infestation_from_world
from vinescout.world import Hotspot, generate_vineyard


@pytest.fixture(scope="module")
def env3():
    return generate_vineyard("env3")


def test_counts_species_and_only_popillia_are_hotspots(env3):
    inf = generate_pests(env3, PestSpec(hotspots=7, lookalike_plants=5), np.random.default_rng(1))
    assert len(inf.plant_xy) == 12
    assert inf.is_hotspot.sum() == 7
    assert set(np.array(inf.plant_species)[~inf.is_hotspot]) <= {"cetonia_aurata", "phyllopertha_horticola"}
    assert all(s == "popillia_japonica" for s in np.array(inf.plant_species)[inf.is_hotspot])
    counts = np.bincount(inf.beetle_plant, minlength=12)
    assert counts.min() >= 8 and counts.max() <= 30


def test_plants_are_two_metres_apart_and_on_their_rows(env3):
    inf = generate_pests(env3, PestSpec(hotspots=20, lookalike_plants=20), np.random.default_rng(2))
    d = np.linalg.norm(inf.plant_xy[:, None] - inf.plant_xy[None], axis=2) + np.eye(len(inf.plant_xy)) * 1e9
    assert d.min() >= 2.0
    for k, r in enumerate(inf.plant_row):
        assert env3.rows[r].centerline.distance(__import__("shapely").Point(inf.plant_xy[k])) < 1e-9


def test_beetles_sit_on_the_canopy_face_facing_out(env3):
    inf = generate_pests(env3, PestSpec(hotspots=5, lookalike_plants=0), np.random.default_rng(3))
    import shapely

    for i in range(len(inf)):
        row = env3.rows[inf.plant_row[inf.beetle_plant[i]]]
        p = shapely.Point(inf.beetle_xyz[i, :2])
        assert abs(row.centerline.distance(p) - row.canopy_width / 2) < 1e-6
        out = shapely.Point(inf.beetle_xyz[i, :2] + 0.05 * inf.beetle_normal[i, :2])
        assert row.centerline.distance(out) > row.centerline.distance(p)  # the normal points into the aisle
    assert (inf.beetle_xyz[:, 2] >= 0.6).all() and (inf.beetle_xyz[:, 2] <= 1.8).all()


def test_same_seed_same_truth(env3):
    a = generate_pests(env3, PestSpec(), np.random.default_rng(5))
    b = generate_pests(env3, PestSpec(), np.random.default_rng(5))
    assert a.plant_species == b.plant_species
    assert np.array_equal(a.beetle_xyz, b.beetle_xyz)


def test_world_hotspots_become_the_infested_plants(env3):
    w = env3.with_hotspots((Hotspot(10.0, env3.rows[3].start[1] + 0.4), Hotspot(30.0, env3.rows[8].start[1])))
    inf = infestation_from_world(w, PestSpec(lookalike_plants=3), np.random.default_rng(0))
    assert inf.is_hotspot.sum() == 2
    assert np.allclose(np.sort(inf.hotspots_xy[:, 0]), [10.0, 30.0])


def test_a_hotspot_far_from_every_vine_is_refused(env3):
    from dataclasses import replace

    w = replace(env3, rows=env3.rows[:2], posts=()).with_hotspots((Hotspot(20.0, 30.0),))
    with pytest.raises(PestSpecError, match="hotspot 0 .* from the nearest vine row"):
        infestation_from_world(w, PestSpec(), np.random.default_rng(0))


@pytest.mark.parametrize("kwargs, match", [
    ({"hotspots": -1}, "hotspots must be a whole number"),
    ({"beetles_min": 0}, "beetles_min must be >= 1"),
    ({"beetles_min": 5, "beetles_max": 3}, "beetles_max"),
    ({"spread_m": float("nan")}, "spread_m must be a finite number"),
    ({"hotspots": 10**6}, "MAX_PLANTS"),
    ({"hotspots": 10**8}, r"hotspots 100000000 \+ lookalike_plants 20 = 100000020 plants is more than MAX_PLANTS "
                          r"\(100000; vinescout.mission.pests.MAX_PLANTS\): at most 99980 hotspots with 20 look-alike"),
    ({"hotspots": 10**4, "beetles_max": 300}, r"\(hotspots 10000 \+ lookalike_plants 20\) x beetles_max 300"),
])
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(PestSpecError, match=match):
        PestSpec(**kwargs)


def test_more_plants_than_the_rows_hold_is_refused():
    with pytest.raises(PestSpecError, match="holds at most about"):
        generate_pests(generate_vineyard("env1"), PestSpec(hotspots=200), np.random.default_rng(0))


def test_beetles_above_the_canopy_are_refused(env3):
    """A height band past the canopy top would put beetles in the air, where the camera
    model still 'sees' them on a face; the band's top may equal the canopy height."""
    top = min(r.height for r in env3.rows)
    with pytest.raises(PestSpecError, match="above the canopy"):
        generate_pests(env3, PestSpec(min_height_m=3.0, max_height_m=4.0), np.random.default_rng(0))
    inf = generate_pests(env3, PestSpec(min_height_m=top, max_height_m=top), np.random.default_rng(0))
    assert np.all(inf.beetle_xyz[:, 2] == top)
