"""The whole mission on a small 2 x 2 block field: the report's contract, its numbers
against the files it writes, determinism, the fleet, and faults."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from vinescout.mission.hotspots import score_hotspots
from vinescout.mission.output import write_mission
from vinescout.mission.run import EXPLORED_WARN_PCT, MissionConfig, MissionError, run_mission
from vinescout.planning.tractor import point_distances

from .conftest import SMALL

CONTRACT = ("areas", "drones", "waypoints_reached_pct", "collisions", "hotspots_true", "hotspots_found",
            "hotspots_false", "tractor_distance_m", "tractor_hours", "full_coverage_hours", "hours_saved",
            "wall_time_s")


def _stable(report: dict) -> dict:
    """The report without what depends on the machine's speed."""
    out = {k: v for k, v in report.items() if k not in ("wall_time_s", "timings_s")}
    out["per_area"] = [{**a, "sorties": [{k: v for k, v in s.items() if k != "timings_s"} for s in a["sorties"]]}
                       for a in report["per_area"]]
    return out


def test_report_holds_the_contract(small_mission):
    r = small_mission.report
    for key in CONTRACT:
        assert key in r, key
    assert r["areas"] == 4 and r["drones"] == 4 and isinstance(r["per_area"], list) and len(r["per_area"]) == 4
    assert r["hotspots_true"] == 4
    assert 0 <= r["hotspots_found"] <= r["hotspots_true"]
    assert r["hours_saved"] == pytest.approx(r["full_coverage_hours"] - r["tractor_hours"], abs=1e-3)
    assert r["tractor_hours"] == pytest.approx(r["tractor_distance_m"] / 0.2 / 3600, rel=1e-3)
    assert sum(a["hotspots_true"] for a in r["per_area"]) == r["hotspots_true"]
    assert sum(a["waypoints"] for a in r["per_area"]) == r["waypoints_total"]


def test_numbers_follow_from_the_truth_and_the_detections(small_mission):
    m = small_mission
    s = score_hotspots(m.pests.hotspots_xy, m.reported_xy, match_radius=2.0)
    assert (s.found, s.false, s.reported) == (m.report["hotspots_found"], m.report["hotspots_false"],
                                              m.report["hotspots_reported"])
    pest = [d for r in m.sorties for d in r.detections if d["label"] == "popillia_japonica" and d["x"] is not None]
    assert m.report["popillia_detections"] == len(pest) == int(m.hotspots.detections.sum())
    # every merged hotspot is reported, below min_detections or outvoted by look-alikes: nothing dropped unsaid
    r = m.report
    assert r["hotspots_reported"] + r["hotspots_below_min_detections"] + r["hotspots_outvoted"] == len(m.hotspots)
    assert np.array_equal(m.reported_xy, m.hotspots.xy[m.reported])
    assert r["lookalike_detections_at_hotspots"] == int(m.lookalike_votes.sum())
    assert r["lookalike_detections_at_hotspots"] <= r["detections"] - r["popillia_detections"]
    # the tractor visits exactly the reported hotspots, on the row graph
    assert len(m.tractor.kept) + len(m.tractor.skipped) == len(m.reported_xy)


def test_same_seed_same_report_other_seed_other_truth(small_world, small_mission):
    again = run_mission(SMALL, small_world, workers=1)
    assert _stable(again.report) == _stable(small_mission.report)
    other = run_mission(dataclasses.replace(SMALL, seed=1), small_world, workers=1)
    assert not np.array_equal(other.pests.hotspots_xy, small_mission.pests.hotspots_xy)


def test_the_output_folder_agrees_with_the_report(tmp_path, small_mission):
    paths = write_mission(tmp_path, small_mission, {"config": {}, "seed": 0})
    names = {p.name for p in paths}
    assert {"report.json", "hotspots.geojson", "tractor_route.geojson", "drone_paths.geojson", "mission.png",
            "trajectories.json", "events.json", "local_maps.json", "detections.json", "world.geojson"} <= names
    rep = json.loads((tmp_path / "report.json").read_text())["report"]
    assert _stable(rep) == _stable(small_mission.report)
    hs = json.loads((tmp_path / "hotspots.geojson").read_text())
    kinds = [f["properties"]["kind"] for f in hs["features"]]
    assert kinds.count("hotspot") == rep["hotspots_reported"]
    spots = [f["properties"] for f in hs["features"] if f["properties"]["kind"] == "hotspot"]
    assert all(p["detections"] >= small_mission.config.species_vote * (p["detections"] + p["lookalike_detections"])
               for p in spots)
    assert kinds.count("true_hotspot") == rep["hotspots_true"]
    assert sum(f["properties"]["found"] for f in hs["features"] if f["properties"]["kind"] == "true_hotspot") \
        == rep["hotspots_found"]
    assert hs["properties"]["frame"] == "local-xy-m"
    traj = json.loads((tmp_path / "trajectories.json").read_text())
    assert len(traj["sorties"]) == rep["sorties"]
    assert all(np.all(np.diff(np.asarray(s["rows"])[:, 0]) > 0) for s in traj["sorties"])
    maps = json.loads((tmp_path / "local_maps.json").read_text())
    events = json.loads((tmp_path / "events.json").read_text())["sorties"]
    for s_map, s_ev in zip(maps["sorties"], events):  # every kept map is that of a replan (rejoins have none)
        replans = {round(e["t"], 3) for e in s_ev["events"] if e["kind"] == "replan" and e["route"] != "rejoin"}
        assert {m["t"] for m in s_map["maps"]} == replans
    import base64

    m0 = next(m for s in maps["sorties"] for m in s["maps"])
    assert len(base64.b64decode(m0["classes"])) == 40 * 40
    route = json.loads((tmp_path / "tractor_route.geojson").read_text())
    lines = [f for f in route["features"] if f["properties"]["kind"] == "route"]
    assert sum(f["properties"]["length_m"] for f in lines) == pytest.approx(rep["tractor_distance_m"], abs=0.1)


def test_a_geographic_origin_puts_every_geojson_in_lon_lat(tmp_path, small_mission):
    from vinescout.world.geo import parse_origin

    frame = parse_origin("45.07,7.68")
    world = dataclasses.replace(small_mission.world, meta={**small_mission.world.meta, "geo": frame.to_dict()})
    write_mission(tmp_path, dataclasses.replace(small_mission, world=world), {"config": {}})
    for name in ("hotspots.geojson", "tractor_route.geojson", "drone_paths.geojson", "world.geojson"):
        obj = json.loads((tmp_path / name).read_text())
        assert obj["properties"]["frame"] == "wgs84", name
        xy = np.array([c for f in obj["features"] for c in np.asarray(f["geometry"]["coordinates"]).reshape(-1, 2)])
        assert np.all(np.abs(xy[:, 0] - 7.68) < 0.01) and np.all(np.abs(xy[:, 1] - 45.07) < 0.01), name
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["origin"]["lat0"] == 45.07
    from vinescout.world.geojson import read_geojson

    back = read_geojson(tmp_path / "world.geojson")  # the field comes back where it was, in metres
    a = np.array([r.start for r in back.rows])
    b = np.array([r.start for r in small_mission.world.rows])
    assert np.abs(a - b).max() < 1e-6


def test_fewer_drones_share_the_areas_and_more_stay_idle(small_world):
    two = run_mission(dataclasses.replace(SMALL, drones=2, pests=dataclasses.replace(SMALL.pests, hotspots=0)),
                      small_world, workers=1)
    assert two.report["drones"] == 2 and sorted(np.bincount(two.fleet.drone_of)) == [2, 2]
    assert {r.drone for r in two.sorties} == {0, 1}
    # no hotspot: the tractor stays home
    assert two.report["hotspots_reported"] == 0 and two.report["tractor_hours"] == 0
    assert two.report["hours_saved"] == two.report["full_coverage_hours"]
    six = run_mission(dataclasses.replace(SMALL, drones=6, reflights=0,
                                          pests=dataclasses.replace(SMALL.pests, hotspots=0)), small_world, workers=1)
    assert any("2 of 6 drones stay idle" in w for w in six.report["warnings"])


def test_a_crashed_sortie_is_re_flown_and_what_is_left_is_listed(small_world):
    blind = dataclasses.replace(SMALL, planner="B", barrel_percent=5.0, reflights=1,
                                pests=dataclasses.replace(SMALL.pests, hotspots=0, lookalike_plants=0))
    m = run_mission(blind, small_world, workers=1)
    crashed = [r for r in m.sorties if r.sortie == 0 and r.end_reason == "collision"]
    assert crashed, "B at 5 % barrels should crash somewhere"
    for r in crashed:
        again = [s for s in m.sorties if s.area == r.area and s.sortie == 1]
        assert len(again) == 1
        got = np.flatnonzero(np.isfinite(r.reached_t))
        assert again[0].first_waypoint == (int(got.max()) + 1 if len(got) else 0)
    # every waypoint is either reached or listed as unexplored
    for a, reached in zip(m.report["per_area"], m.reached):
        listed = sum(b - a_ + 1 for a_, b in a["unexplored_waypoints"])
        assert listed == a["waypoints"] - a["waypoints_reached"] == int((~reached).sum())
    assert m.report["unexplored_waypoints"] == sum(int((~r).sum()) for r in m.reached)
    low = m.report["waypoints_reached_pct"] < EXPLORED_WARN_PCT
    assert low == any("of the waypoints were explored" in w for w in m.report["warnings"])


def test_a_mostly_unexplored_field_is_a_warning_not_hours_saved():
    """Hours saved hold for what the drones saw: below 90 % explored the mission says so."""
    from types import SimpleNamespace

    from vinescout.mission.run import _exploration_notes

    crashed = [SimpleNamespace(end_reason="collision"), SimpleNamespace(end_reason="battery")]
    low = _exploration_notes([np.array([True] * 8 + [False] * 2), np.array([True] * 9 + [False] * 1)], crashed)
    assert len(low) == 1 and "85.0 % of the waypoints were explored (3 of 20 not; 1 collisions in 2 sorties)" in low[0]
    assert _exploration_notes([np.array([True] * 9 + [False])], crashed) == []


def test_settings_are_checked():
    for kwargs, match in (({"drones": 0}, "drones"), ({"seed": -1}, "seed"), ({"barrel_percent": 80}, "barrel"),
                          ({"merge_radius_m": float("nan")}, "merge_radius_m"), ({"rig": ()}, "rig"),
                          ({"species_vote": 2.0}, "species_vote"),
                          ({"drones": 10**8}, r"drones must be a whole number from 1 to 5000 \(vinescout.mission.fleet"
                                              r".MAX_DRONES"),
                          ({"min_detections": 0}, "min_detections must be a whole number >= 1, got 0")):
        with pytest.raises(MissionError, match=match):
            MissionConfig(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    ({"speed": 0}, "speed must be a positive number of m/s, got 0"),
    ({"speed": float("nan")}, "speed"),
    ({"speed": 1e-300}, "from 0.01 to 30"),
    ({"treatment_s": 1e300}, "from 0 to 86400"),
    ({"treatment_s": -1}, "treatment_s"),
    ({"tractors": 0}, "tractors must be a whole number from 1 to 100"),
    ({"tractors": 10**5}, "MAX_TRACTORS"),
    ({"capacity": 0}, "capacity"),
    ({"entrance": "middle"}, "entrance must be one of sw, se, nw, ne"),
    ({"time_limit_s": 0}, "time_limit_s"),
])
def test_tractor_settings_are_checked_when_made(kwargs, match):
    """Before any flight, not after the last one."""
    from vinescout.mission.run import TractorSettings

    with pytest.raises(MissionError, match=f"tractor: .*{match}"):
        TractorSettings(**kwargs)


def test_tractor_distances_are_on_the_row_graph(small_mission):
    t = small_mission.tractor
    if len(t.kept):
        from vinescout.planning.tractor import row_graph

        d = point_distances(row_graph(small_mission.world), t.points)
        route = t.routes[0]
        assert sum(d[a, b] for a, b in zip(route, list(route[1:]) + [route[0]])) == \
            pytest.approx(small_mission.report["tractor_distance_m"], abs=0.1)


def test_a_dask_cluster_flies_the_same_mission(small_world, small_mission):
    """The sorties run where --scheduler says (a loopback cluster here) with the same result."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        remote = run_mission(SMALL, small_world, scheduler=cluster.scheduler_address)
    assert _stable(remote.report) == _stable(small_mission.report)


def test_local_processes_fly_the_same_mission(small_world, small_mission):
    assert _stable(run_mission(SMALL, small_world, workers=2).report) == _stable(small_mission.report)


def test_the_report_says_how_much_canopy_the_cameras_can_see(small_mission):
    cam = small_mission.report["camera"]
    assert cam["canopy_distance_m"] == pytest.approx(1.1)
    left = cam["cameras"][0]
    # a 20 deg, 320x240 portrait camera 1.1 m from the canopy: 29.1 cm of the row by 38.8 cm
    # of height around 1 m, frames 14.7 cm apart at 1 m/s (so the whole row length, twice)
    assert left["patch_cm"] == [29.1, 38.8] and left["band_m"] == [0.806, 1.194]
    assert left["row_length_framed_pct"] == 100.0
    frames = small_mission.report["frames"]["frames"]
    faces = 2 * sum(r.centerline.length * r.height for r in small_mission.world.rows)
    assert cam["canopy_imaged_pct_at_most"] == pytest.approx(100 * frames * 0.291 * 0.388 / faces, rel=0.01)


def test_false_hotspots_are_extrapolated_to_every_frame():
    """Only a sample of the empty frames is detected on: 2 Popillia false alarms on 500 of
    100 000 empty frames make 400 false hotspots on a flight that sees every frame. The 2
    sampled ones are in the map already and are replaced; 10 true and 3 false reported
    give a precision of 10 / (10 + 1 + 400). With two detections needed, isolated false
    alarms make no hotspot and nothing is extrapolated."""
    from types import SimpleNamespace

    from vinescout.mission.run import _false_hotspots_all_frames

    frames = {"frames_empty_sampled": 500, "popillia_false_alarms_on_empty": 2, "false_alarm_detections_on_empty": 5}
    total = SimpleNamespace(reported=13, false=3)
    out = _false_hotspots_all_frames(frames, 100_000, total, 1)
    assert out["false_hotspots_expected_all_frames"] == 400.0
    assert out["precision_expected_all_frames"] == pytest.approx(10 / 411, abs=1e-4)
    lo, hi = out["false_hotspots_expected_all_frames_ci95"]  # exact binomial interval of 2 in 500, x 100 000
    assert lo == pytest.approx(48.5, abs=0.1) and hi == pytest.approx(1437.4, abs=0.1)
    none = _false_hotspots_all_frames({**frames, "popillia_false_alarms_on_empty": 0}, 100_000, total, 1)
    assert none["false_hotspots_expected_all_frames"] == 0.0  # none seen, yet up to 3.7 in 500 frames
    assert none["false_hotspots_expected_all_frames_ci95"] == [0.0, pytest.approx(735.1, abs=0.1)]
    assert set(_false_hotspots_all_frames(frames, 100_000, total, 2).values()) == {None}
    assert set(_false_hotspots_all_frames({**frames, "frames_empty_sampled": 0}, 100_000, total, 1).values()) == {None}


def test_the_report_extrapolates_its_own_sample(small_mission):
    r = small_mission.report
    f = r["frames"]
    assert f["popillia_false_alarms_on_empty"] <= f["false_alarm_detections_on_empty"]
    want = f["popillia_false_alarms_on_empty"] / f["frames_empty_sampled"] * (f["frames"] - f["frames_with_beetles"])
    assert r["false_hotspots_expected_all_frames"] == pytest.approx(want, abs=0.05)
    assert 0 <= r["precision_expected_all_frames"] <= r["precision"] or r["hotspots_reported"] == 0


def test_a_bad_model_is_refused_before_anything_flies(tmp_path):
    """A model path that is not a vinescout detector fails at once, not in the first worker
    after the field is built and the flights have begun."""
    from vinescout.detection.errors import ModelError
    from vinescout.mission.explore import DetectionSettings

    bad = tmp_path / "m.onnx"
    bad.write_bytes(b"not onnx")
    said: list[str] = []
    for model, words in ((str(bad), "m.onnx: not an ONNX model"), ("demo-tiny", "model file not found: demo-tiny")):
        with pytest.raises(ModelError, match=words):
            run_mission(dataclasses.replace(SMALL, detection=DetectionSettings(model=model)), log=said.append)
    assert said == []


def test_thin_and_outvoted_hotspots_are_counted_and_kept_out_of_the_geojson(small_mission):
    """min_detections 2: a hotspot of 2 Popillia and 1 look-alike detection is reported, one
    of 2 Popillia and 3 look-alikes is outvoted, a lone Popillia detection is too thin."""
    from vinescout.mission.output import hotspots_collection
    from vinescout.mission.run import hotspot_counts, hotspot_map

    cfg = dataclasses.replace(small_mission.config, min_detections=2)
    (x0, y0), (x1, y1), (x2, y2) = small_mission.pests.hotspots_xy[:3]

    def det(label, x, y):
        return {"label": label, "x": float(x), "y": float(y), "score": 0.5}

    pop, cet = "popillia_japonica", "cetonia_aurata"
    dets = [det(pop, x0, y0), det(pop, x0 + 0.1, y0), det(cet, x0 + 0.2, y0),
            det(pop, x1, y1), det(pop, x1 + 0.1, y1)] + [det(cet, x1 + 0.1 * k, y1 + 0.1) for k in range(3)] \
        + [det(pop, x2, y2)]
    hm, keep, votes = hotspot_map(cfg, dets)
    assert hotspot_counts(cfg, hm, keep, votes) == {"hotspots_below_min_detections": 1, "hotspots_outvoted": 1,
                                                    "lookalike_detections_at_hotspots": 4}
    result = dataclasses.replace(small_mission, config=cfg, hotspots=hm, reported_xy=hm.xy[keep], reported=keep,
                                 lookalike_votes=votes)
    spots = [f["properties"] for f in hotspots_collection(result)["features"] if f["properties"]["kind"] == "hotspot"]
    assert [(p["detections"], p["lookalike_detections"], p["matched"]) for p in spots] == [(2, 1, True)]
