"""The camera study (``vinescout reproduce camera``): the mission's own numbers for the
mission's own lens, the variants differing by the camera alone, resume, refusals."""

from __future__ import annotations

import dataclasses
import json

import pytest
from typer.testing import CliRunner

from vinescout.experiments.camera import (COLUMNS, CameraStudySpec, geometry, run_camera_study, summarize,
                                          table_markdown)
from vinescout.experiments.results_file import SweepError
from vinescout.mission.pests import PestSpec
from vinescout.mission.run import MissionConfig, run_mission
from vinescout.world.vineyard import BlockLayout, VineyardSpec

BLOCK = VineyardSpec(width=20.0, height=20.0, headland=2.0, name="block")
CFG = MissionConfig(layout=BlockLayout(blocks_x=2, blocks_y=1, block=BLOCK, alley=2.5, name="pair"),
                    barrel_percent=0.0, pests=PestSpec(hotspots=3, lookalike_plants=2, beetles_min=20, beetles_max=40))
OWN = CFG.rig[0].hfov_deg  # the mission's own lens (20 deg)
NARROW = 10.39
SPEC = CameraStudySpec(hfovs=(NARROW, OWN), fps=(6.8, 3.4), seeds=1, mission=CFG)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("camera")
    return out, run_camera_study(SPEC, out, workers=1, progress=False)


def _row(rows, hfov, fps, seed=0):
    (r,) = [r for r in rows if float(r["hfov_deg"]) == hfov and float(r["fps"]) == fps and int(r["seed"]) == seed]
    return r


def test_the_missions_own_lens_gives_the_missions_own_numbers(study):
    _, report = study
    mission = run_mission(CFG, workers=1)
    m = mission.report
    assert m["frames"]["frames_empty_sampled"] == CFG.detection.empty_frames * m["sorties"]
    r = _row(report.rows, OWN, 6.8)
    placed = [d["score"] for s in mission.sorties for d in s.detections if "hotspot" in d]
    assert float(r["popillia_score_mean"]) == pytest.approx(sum(placed) / len(placed), abs=1e-4)  # the same frames
    assert int(r["sorties_complete"]) == int(r["areas"]) == m["areas"]  # no re-flight: the same flights
    for col in ("hotspots_true", "hotspots_found", "hotspots_false", "hotspots_reported"):
        assert int(r[col]) == m[col], col
    for col in ("frames", "frames_with_beetles", "popillia_in_view", "popillia_detected"):
        assert int(r[col]) == m["frames"][col], col
    assert float(r["recall"]) == pytest.approx(m["recall"], abs=1e-4)


def test_variants_differ_by_the_camera_alone(study):
    _, report = study
    assert len(report.rows) == 4 and set(report.rows[0]) == set(COLUMNS)
    narrow, wide = _row(report.rows, NARROW, 6.8), _row(report.rows, OWN, 6.8)
    # same flights and frame instants: a wider lens on the same axis sees a superset
    assert narrow["frames"] == wide["frames"]
    assert int(wide["popillia_in_view"]) > int(narrow["popillia_in_view"])
    assert int(wide["frames_with_beetles"]) >= int(narrow["frames_with_beetles"])
    # half the frame rate: half the frame instants (to one per flight and camera)
    slow = _row(report.rows, OWN, 3.4)
    n, k = int(wide["frames"]), int(slow["frames"])
    assert abs(k - n / 2) <= 2 * int(wide["areas"]) * len(CFG.rig)
    cam = CFG.rig[0]
    along, band = cam.extent_m(1.1)
    assert float(wide["band_cm"]) == pytest.approx(band * 100, abs=0.05)
    assert float(wide["along_cm"]) == pytest.approx(along * 100, abs=0.05)
    assert geometry(dataclasses.replace(cam, hfov_deg=NARROW))["beetle_px"] == pytest.approx(16.0, abs=0.05)
    assert float(narrow["beetle_px"]) == pytest.approx(16.0, abs=0.05)


def test_a_study_resumes_and_refuses_another_configuration(study):
    out, first = study
    before = (out / "camera.csv").read_text()
    more = run_camera_study(dataclasses.replace(SPEC, seeds=2), out, workers=1, progress=False)
    assert (more.done_before, more.ran) == (1, 1)
    assert (out / "camera.csv").read_text().startswith(before)  # seed 0 kept as it was, seed 1 appended
    assert sorted({int(r["seed"]) for r in more.rows}) == [0, 1] and len(more.rows) == 8
    m1 = run_mission(dataclasses.replace(CFG, seed=1), workers=1).report  # seed 1 is the mission's seed 1
    r1 = _row(more.rows, OWN, 6.8, seed=1)
    assert (int(r1["hotspots_found"]), int(r1["popillia_detected"])) == (m1["hotspots_found"],
                                                                           m1["frames"]["popillia_detected"])
    assert int(r1["hotspots_true"]) == m1["hotspots_true"]
    again = run_camera_study(dataclasses.replace(SPEC, seeds=2), out, workers=1, progress=False)
    assert (again.done_before, again.ran) == (2, 0)
    # the config's own seed is not part of the study (its seeds are 0 .. N-1), its other settings are
    assert dataclasses.replace(SPEC, mission=dataclasses.replace(CFG, seed=9)).config_hash() == SPEC.config_hash()
    other = dataclasses.replace(SPEC, mission=dataclasses.replace(CFG, min_detections=2))
    with pytest.raises(SweepError, match="another mission configuration"):
        run_camera_study(other, out, workers=1, progress=False)


@pytest.mark.parametrize("cells, words", [
    ({"recall": "1.5"}, "recall must be at most 1"), ({"hotspots_found": "-1"}, "hotspots_found must be a whole"),
    ({"hotspots_found": "99"}, "hotspots_found 99 is more than hotspots_true"),
])
def test_a_hand_edited_study_row_is_refused_by_line(study, tmp_path, cells, words):
    import csv

    out, _ = study
    rows = list(csv.DictReader((out / "camera.csv").read_text().splitlines()))
    rows[1].update(cells)
    with (tmp_path / "camera.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(SweepError, match=f"camera.csv:3: {words}"):
        run_camera_study(SPEC, tmp_path, workers=1, progress=False)


def test_the_table_marks_the_best_lens(study):
    _, report = study
    md = table_markdown(report.rows, SPEC)
    variants = summarize(report.rows)
    assert [(v.hfov_deg, v.fps) for v in variants] == [(NARROW, 3.4), (NARROW, 6.8), (OWN, 3.4), (OWN, 6.8)]
    assert md.count("**best**") == 1
    top = max(v.mean("recall") for v in variants)
    best_line = next(line for line in md.splitlines() if "**best**" in line)
    assert f"{top:.3f}" in best_line


@pytest.mark.parametrize("kw, words", [
    ({"hfovs": (0.0,)}, "hfov_deg must be > 0"), ({"hfovs": (200.0,)}, "hfov_deg must be > 0"),
    ({"hfovs": (18.0, 18.0)}, "hfovs must not repeat"), ({"fps": (float("nan"),)}, "fps must be one or more finite"),
    ({"fps": (0.0,)}, "fps must be > 0"), ({"seeds": 0}, "seeds must be a count"), ({"hfovs": ()}, "hfovs must be"),
    ({"hfovs": tuple(range(1, 60)), "fps": (1.0, 2.0)}, "more than the limit"),
])
def test_bad_specs_name_the_problem(kw, words):
    with pytest.raises(SweepError, match=words):
        CameraStudySpec(**kw)


def test_a_foreign_results_file_is_refused(tmp_path):
    (tmp_path / "camera.csv").write_text("a,b\n1,2\n")
    with pytest.raises(SweepError, match="not a vinescout camera results file"):
        run_camera_study(SPEC, tmp_path, workers=1, progress=False)


def test_cli_refuses_bad_lists_with_exit_2(tmp_path):
    from vinescout.cli import app

    for args, words in ((["--hfovs", "ten"], "--hfovs: expected comma-separated float"),
                        (["--hfovs", "0"], "hfov_deg must be > 0"), (["--seeds", "0"], "seeds must be a count"),
                        (["--workers", "0"], "--workers must be >= 1")):
        res = CliRunner().invoke(app, ["reproduce", "camera", *args, "--out", str(tmp_path / "o")])
        assert res.exit_code == 2, (args, res.output)
        assert words in res.output, (args, res.output)
        assert not (tmp_path / "o" / "camera.csv").exists()


def test_the_default_lens_is_the_recorded_studys_best():
    """docs/results/camera.csv is the study of the default mission (camera.json says which);
    the default rig's lens and rate are its best on the selection seeds 0-5. Changing the
    default mission or the lens without running the study again fails here."""
    import csv
    import json
    from pathlib import Path

    from vinescout.experiments.camera import best
    from vinescout.sensing.camera import DEFAULT_HFOV_DEG, DEFAULT_RIG

    results = Path(__file__).resolve().parents[2] / "docs" / "results"
    rows = list(csv.DictReader((results / "camera.csv").open(encoding="utf-8")))
    top = best(summarize([r for r in rows if int(r["seed"]) < 6]))
    assert all((c.hfov_deg, c.fps) == (top.hfov_deg, top.fps) == (DEFAULT_HFOV_DEG, 6.8) for c in DEFAULT_RIG)
    assert len(top.rows) == 6

    def varied_out(mission: dict) -> dict:
        return {**mission, "rig": [{**c, "hfov_deg": None, "fps": None} for c in mission["rig"]], "seed": None}

    recorded = json.loads((results / "camera.json").read_text(encoding="utf-8"))["spec"]["mission"]
    default = MissionConfig()
    now = {**default.to_dict(), "episode": default.episode.identity()}  # rules added since, at their defaults, out
    assert varied_out(recorded) == varied_out(json.loads(json.dumps(now)))


def test_cli_runs_a_study_from_a_mission_config(tmp_path, monkeypatch):
    from vinescout.cli import app
    from vinescout.detection.runtime import resolve_model
    from vinescout.provenance import file_sha256
    from vinescout.world import vineyard

    monkeypatch.setitem(vineyard.BLOCK_PRESETS, "pair", CFG.layout)  # a registered layout, as a user's would be
    cfg = tmp_path / "m.toml"
    cfg.write_text('[mission]\nlayout = "pair"\nbarrel_percent = 0.0\n'
                   '[pests]\nhotspots = 3\nlookalike_plants = 2\nbeetles_min = 20\nbeetles_max = 40\n')
    out = tmp_path / "study"
    res = CliRunner().invoke(app, ["reproduce", "camera", "--config", str(cfg), "--hfovs", "20", "--seeds", "1",
                                   "--workers", "1", "--no-progress", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "1 seeds: 0 already done, 1 run now" in res.output and "| 20 **best** | 6.8 |" in res.output
    assert {p.name for p in out.iterdir()} == {"camera.csv", "camera.md", "camera.png", "camera.json"}
    assert (out / "camera.png").read_bytes()[:4] == b"\x89PNG"
    inputs = json.loads((out / "camera.json").read_text())["provenance"]["inputs"]  # the config and the detector
    assert inputs["config"] == {"path": str(cfg), "bytes": cfg.stat().st_size, "sha256": file_sha256(cfg)}
    model = resolve_model(CFG.detection.model)
    assert inputs["model"] == {"path": str(model), "bytes": model.stat().st_size, "sha256": file_sha256(model)}
