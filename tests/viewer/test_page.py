"""The page file itself: one self-contained HTML file (Leaflet and the data inlined, no
network), its positions in the right frame, the replay clock, what was thinned."""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from vinescout.viewer import build_data, build_page, load_folder, render_html
from vinescout.viewer import page as page_mod
from vinescout.viewer.load import Sortie

from .conftest import ORIGIN, copy_folder

ROOT = Path(__file__).resolve().parents[2]


def page_data(html_text: str) -> dict:
    m = re.search(r'<script type="application/json" id="vs-data">(.*?)</script>', html_text, re.S)
    assert m, "no data block"
    return json.loads(m.group(1))


@pytest.fixture(scope="module")
def mission_page(tmp_path_factory, mission_folder):
    folder = copy_folder(mission_folder, tmp_path_factory.mktemp("page") / "m")
    page = build_page(folder)
    return page, page.path.read_text(encoding="utf-8")


def test_the_page_is_written_in_the_folder(mission_page, mission_folder):
    page, text = mission_page
    assert page.path.name == "index.html" and page.kind == "mission"
    assert page.size_bytes == len(text.encode("utf-8"))
    assert text.startswith("<!DOCTYPE html>")


def test_the_page_needs_no_network(mission_page):
    _, text = mission_page
    assert not re.search(r"""<(script|link|img|iframe)[^>]+(src|href)\s*=\s*["']?(https?:)?//""", text, re.I)
    assert not re.search(r"<link[^>]+stylesheet", text)  # the stylesheets are inlined too
    assert re.findall(r"<link[^>]*>", text) == ['<link rel="icon" href="data:,">']  # no favicon request
    assert "fetch(" not in resources.files("vinescout.viewer").joinpath("static/viewer.js").read_text()
    leaflet = resources.files("vinescout.viewer").joinpath("static/leaflet/leaflet.js").read_text()
    assert leaflet[:2000] in text, "Leaflet is not inlined"
    assert "url(images/" not in text, "Leaflet's CSS images are not inlined"


def test_leaflet_ships_with_its_licence_and_pinned_version():
    static = resources.files("vinescout.viewer").joinpath("static/leaflet")
    assert "BSD 2-Clause" in static.joinpath("LICENSE").read_text()
    version = static.joinpath("VERSION").read_text().split()
    script = (ROOT / "scripts" / "fetch_leaflet.py").read_text()
    assert f'LEAFLET_VERSION = "{version[1]}"' in script and version[2] in script
    assert f"Leaflet {version[1]}," in static.joinpath("leaflet.js").read_text()[:200]


def test_the_data_block_holds_the_run(mission_page, mission_folder):
    _, text = mission_page
    d = page_data(text)
    report = json.loads((mission_folder / "report.json").read_text())["report"]
    assert d["kind"] == "mission" and d["geo"] is False
    assert len(d["sorties"]) == report["sorties"]
    kinds = [h["kind"] for h in d["hotspots"]]
    assert kinds.count("found") == report["hotspots_found"] and kinds.count("false") == report["hotspots_false"]
    assert kinds.count("true") == report["hotspots_true"]
    assert ["hotspots true / found / false",
            f"{report['hotspots_true']} / {report['hotspots_found']} / {report['hotspots_false']}"] in d["report"]
    assert [s["order"] for s in d["tractor"]["stops"]] == list(range(1, len(d["tractor"]["stops"]) + 1))
    assert d["classColors"] == ["#8f3fbf", "#3cb043", "#2f6fd6", "#ff9f1c", "#d62828"]  # the paper's, by class
    found = [h for h in d["hotspots"] if h["kind"] == "found"]
    assert found and all(any(x["hotspot"] == h["id"] for x in d["detections"]) for h in found)
    assert all(x["frame"] in d["thumbnails"] for x in d["detections"])


def test_local_positions_are_y_x_metres(mission_page, mission_folder):
    _, text = mission_page
    d = page_data(text)
    traj = json.loads((mission_folder / "trajectories.json").read_text())["sorties"][0]["rows"]
    s = d["sorties"][0]
    assert s["lat"][5] == pytest.approx(traj[5][2], abs=0.006) and s["lng"][5] == pytest.approx(traj[5][1], abs=0.006)
    (lat0, lng0), (lat1, lng1) = d["bounds"]
    assert lat0 <= 0 <= lat1 and lng0 <= 0 and lng1 >= 42.5


def test_wgs84_positions_are_lat_lon_on_the_origin(tmp_path, geo_folder, mission_folder):
    folder = copy_folder(geo_folder, tmp_path / "g")
    d = page_data(build_page(folder).path.read_text())
    local = page_data(render_html(build_data(load_folder(mission_folder))))
    assert d["geo"] is True and d["origin"]["lat0"] == ORIGIN[0]
    (lat0, lng0), (lat1, lng1) = d["bounds"]
    assert lat0 < lat1 and lng0 < lng1
    assert abs(lat0 - ORIGIN[0]) < 0.01 and abs(lng0 - ORIGIN[1]) < 0.01
    # 42.5 m of field is about 3.8e-4 degrees of latitude
    assert (lat1 - lat0) * 111_132 == pytest.approx(local["bounds"][1][0] - local["bounds"][0][0], rel=0.01)
    # the same hotspots, where the local page has them
    for g, m in zip(d["hotspots"], local["hotspots"]):
        assert g["kind"] == m["kind"] and g["x"] == pytest.approx(m["x"], abs=1e-3)


def test_a_drones_second_sortie_starts_after_its_first_and_the_swap():
    def sortie(area, k, drone, duration):
        return Sortie(area, k, drone, "complete", np.array([[0.0, 0, 0, 1, 0], [duration, 1, 0, 1, 0]]))

    sorties = [sortie(0, 0, 0, 100.0), sortie(1, 0, 1, 80.0), sortie(0, 1, 0, 30.0), sortie(2, 0, 0, 50.0)]
    assert page_mod.mission_clock(sorties, 60.0) == [0.0, 0.0, 270.0, 160.0]


def test_trajectories_over_the_budget_are_thinned_and_the_page_says_so(monkeypatch, mission_folder):
    data = load_folder(mission_folder)
    total = sum(len(s.track) for s in data.sorties)
    monkeypatch.setattr(page_mod, "TRACK_BUDGET", total // 3)
    d = build_data(data)
    kept = sum(len(s["t"]) for s in d["sorties"])
    assert kept <= total // 3 + len(d["sorties"])
    assert any(n.startswith("trajectories: 1 in 4 of") for n in d["notes"])
    assert all(s["t"][-1] == pytest.approx(src.track[-1, 0], abs=0.01) for s, src in zip(d["sorties"], data.sorties))


def test_text_from_the_folder_cannot_break_out_of_the_page(mission_folder):
    d = build_data(load_folder(mission_folder))
    d["title"] = "</script ><script>alert(1)</script/>"  # an end tag needs no '>' right after its name
    d["warnings"] = ["{{VIEWER_JS}} </style>", "<!-- <script>"]
    text = render_html(d)
    assert text.count("<script>alert(1)") == 0 and text.lower().count("</script") == 3
    assert page_data(text)["title"] == d["title"] and page_data(text)["warnings"] == d["warnings"]
    assert "<title>&lt;/script &gt;&lt;script&gt;" in text  # the <title>, escaped


def test_a_flight_page_is_rebuilt_from_its_scenario(tmp_path, flight_folder):
    folder = copy_folder(flight_folder, tmp_path / "f")
    page = build_page(folder)
    d = page_data(page.path.read_text())
    ep = json.loads((folder / "episode.json").read_text())
    assert d["kind"] == "flight" and len(d["sorties"]) == 1 and not d["hotspots"]
    assert len(d["field"]["barrels"]) == ep["scenario"]["summary"]["barrels"]
    assert len(d["field"]["rows"]) == ep["scenario"]["summary"]["rows"]
    assert len(d["sorties"][0]["t"]) == len(ep["trajectory"]["rows"])
    assert len(d["sorties"][0]["planned"]) >= 2 and not page.warnings
    assert any("episode.json keeps none" in n for n in d["notes"])


def test_a_folder_with_both_runs_needs_kind(tmp_path, mission_folder, flight_folder):
    folder = copy_folder(mission_folder, tmp_path / "both")
    (folder / "episode.json").write_text((flight_folder / "episode.json").read_text())
    from vinescout.viewer import ViewerInputError

    with pytest.raises(ViewerInputError, match="--kind mission or --kind flight"):
        build_page(folder)
    assert build_page(folder, kind="flight").kind == "flight"


def test_building_a_page_loads_no_detector_and_no_cli(mission_folder, tmp_path):
    """The viewer is a top layer that reads files: it must not pull in the detector's
    runtime (onnxruntime, torch) or the command layer."""
    import subprocess
    import sys

    folder = copy_folder(mission_folder, tmp_path / "m")
    code = ("import json, sys; from vinescout.viewer import build_page; build_page(sys.argv[1]); "
            "print(json.dumps(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code, str(folder)], capture_output=True, text=True, check=True)
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    bad = [m for m in loaded if m.startswith(("vinescout.cli", "vinescout.detection", "onnxruntime", "torch"))]
    assert not bad, f"building a page imported {bad}"
