"""The pages in headless Chromium, used as a person would: the page loads from disk
with no console error, every layer switches on and off and the map changes with it,
the slider moves the drones and brings up the selected drone's local map, a hotspot
click shows its detections, the screenshot is not blank, and text from the folder's
files is shown as text, never run."""

from __future__ import annotations

import io
import json

import pytest

from vinescout.viewer import PageServer, build_page

from .conftest import ORIGIN, copy_folder

VIEWPORT = {"width": 1280, "height": 800}


@pytest.fixture(scope="module")
def pages(tmp_path_factory, mission_folder, geo_folder, flight_folder):
    root = tmp_path_factory.mktemp("browser")
    out = {}
    for name, src in (("mission", mission_folder), ("geo", geo_folder), ("flight", flight_folder)):
        folder = copy_folder(src, root / name)
        out[name] = build_page(folder).path
    return out


class Opened:
    """A page open in a new tab, with the console errors and uncaught exceptions it raised."""

    def __init__(self, browser, url: str) -> None:
        self.page = browser.new_page(viewport=VIEWPORT)
        self.errors: list[str] = []
        self.page.on("console", lambda m: self.errors.append(f"console.{m.type}: {m.text}")
                     if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))
        self.page.on("requestfailed", lambda r: self.errors.append(f"request failed: {r.url}"))
        self.page.goto(url)
        self.page.wait_for_selector("body[data-ready='1']", timeout=20_000)

    def js(self, expr: str, arg=None):
        return self.page.evaluate(expr, arg)

    def map_shot(self) -> bytes:
        return self.page.locator("#map").screenshot()

    def drawn(self) -> None:
        """Wait until the replay has drawn the time the slider shows."""
        self.page.wait_for_function("() => { const s = window.vinescoutViewer.state; return s.drawnT === s.t; }")

    def close(self) -> None:
        self.page.close()


@pytest.fixture
def open_page(browser):
    opened: list[Opened] = []

    def _open(path_or_url) -> Opened:
        url = path_or_url if isinstance(path_or_url, str) else path_or_url.as_uri()
        o = Opened(browser, url)
        opened.append(o)
        return o

    yield _open
    for o in opened:
        o.close()


def _colours(png: bytes) -> tuple[int, float]:
    """Distinct colours of a screenshot and the share of pixels unlike its corner's."""
    Image = pytest.importorskip("PIL.Image", reason="pillow is needed to read screenshots")
    img = Image.open(io.BytesIO(png)).convert("RGB")
    counts = img.getcolors(maxcolors=img.width * img.height)
    bg = img.getpixel((0, 0))
    same = next(n for n, c in counts if c == bg)
    return len(counts), 1 - same / (img.width * img.height)


def test_mission_page_loads_from_disk_without_errors_and_is_not_blank(open_page, pages):
    o = open_page(pages["mission"])
    assert o.errors == []
    assert o.page.title().startswith("small")
    n_colours, drawn = _colours(o.map_shot())
    assert n_colours > 20 and drawn > 0.2, "the map looks blank"
    assert o.page.locator("#report-table tr").count() >= 10
    assert "hotspots true / found / false" in o.page.inner_text("#report-table")


def test_every_layer_switches_off_and_on(open_page, pages):
    o = open_page(pages["mission"])
    names = o.js("Object.keys(window.vinescoutViewer.layers)")
    assert set(names) >= {"Field and rows", "Barrels", "Planned paths", "Flown paths", "Replans",
                          "Collisions and stops", "Hotspots: true", "Hotspots: found", "Hotspots: false",
                          "Look-alike plants", "Detections", "Tractor route", "Drones (replay)"}
    shown = "n => window.vinescoutViewer.map.hasLayer(window.vinescoutViewer.layers[n])"
    size = "n => window.vinescoutViewer.layers[n].getLayers().length"
    data = o.js("window.vinescoutViewer.data")
    may_be_empty = {"Hotspots: false": sum(h["kind"] == "false" for h in data["hotspots"]),
                    "Collisions and stops": sum(e[1] >= 2 for e in data["events"]["rows"])}
    for name in names:
        assert o.js(size, name) or may_be_empty.get(name) == 0, f"layer {name!r} holds nothing"
        box = o.page.get_by_label(name, exact=True)
        was = o.js(shown, name)
        assert box.is_checked() == was
        before = o.map_shot()
        box.click()
        assert o.js(shown, name) is (not was), name
        if o.js(size, name):
            assert o.map_shot() != before, f"switching {name!r} changed nothing on the map"
        box.click()
        assert o.js(shown, name) is was
    assert o.errors == []


def test_the_slider_moves_the_drones_and_shows_the_local_map(open_page, pages):
    o = open_page(pages["mission"])
    o.drawn()
    start = o.js("window.vinescoutViewer.dronePositions()")
    before = o.map_shot()
    slider = o.page.locator("#time")
    box = slider.bounding_box()
    o.page.mouse.click(box["x"] + 0.4 * box["width"], box["y"] + box["height"] / 2)
    o.drawn()
    t = o.js("window.vinescoutViewer.state.t")
    assert 0.25 * o.js("window.vinescoutViewer.endTime") < t
    moved = o.js("window.vinescoutViewer.dronePositions()")
    assert sum(moved[k] != start[k] for k in start) == len(start), "not every flying drone moved"
    assert o.map_shot() != before
    assert f"t {t:.1f} of" in o.page.inner_text("#time-label")
    # the keyboard moves it too, as on any range input
    slider.focus()
    o.page.keyboard.press("End")
    o.drawn()
    assert o.js("window.vinescoutViewer.state.t") == pytest.approx(o.js("window.vinescoutViewer.endTime"))
    # pick the drone with the most replans: its local map, in the paper's colours
    drone = o.js("""() => { const d = window.vinescoutViewer.data; let best = null, n = -1;
        d.sorties.forEach(s => { if (s.maps.length > n) { n = s.maps.length; best = s; } });
        return best.drone; }""")
    o.page.select_option("#drone", str(drone))
    o.page.mouse.click(box["x"] + 0.3 * box["width"], box["y"] + box["height"] / 2)
    o.drawn()
    assert o.js("window.vinescoutViewer.state.drone") == drone
    assert o.js("window.vinescoutViewer.state.mapIndex") >= 0
    assert f"drone {drone}, area" in o.page.inner_text("#localmap-caption")
    colours = o.js("""() => { const c = document.getElementById('localmap'), x = c.getContext('2d');
        const p = x.getImageData(0, 0, c.width, c.height).data, seen = {};
        for (let i = 0; i < p.length; i += 4) { const k = '#' + [p[i], p[i+1], p[i+2]].map(v =>
            v.toString(16).padStart(2, '0')).join(''); seen[k] = (seen[k] || 0) + 1; }
        return seen; }""")
    paper = set(o.js("window.vinescoutViewer.data.classColors"))
    share = sum(n for c, n in colours.items() if c in paper) / sum(colours.values())
    assert share > 0.8 and len(paper & set(colours)) >= 3, colours
    assert o.errors == []


def test_clicking_a_hotspot_shows_its_detections(open_page, pages):
    o = open_page(pages["mission"])
    found = o.page.locator("path.vs-hotspot-found")
    assert found.count() >= 1
    found.first.click()
    details = o.page.locator("#details-body")
    assert "reported hotspot" in details.inner_text()
    cards = details.locator(".det")
    assert cards.count() >= 1
    img = cards.first.locator("img")
    assert img.evaluate("i => i.complete && i.naturalWidth > 0"), "the frame thumbnail did not load"
    assert "popillia japonica" in cards.first.inner_text()
    # a true hotspot that was found leads to the same detections
    ring = o.page.locator("path.vs-true-found").first
    ring.click(position={"x": 1, "y": ring.bounding_box()["height"] / 2})  # on the ring, as one clicks it
    assert "infested plant" in details.inner_text() and details.locator(".det img").count() >= 1
    assert o.errors == []


def test_wgs84_mission_draws_on_lat_lon(open_page, pages):
    o = open_page(pages["geo"])
    assert o.errors == []
    centre = o.js("(() => { const c = window.vinescoutViewer.map.getCenter(); return [c.lat, c.lng]; })()")
    assert abs(centre[0] - ORIGIN[0]) < 0.01 and abs(centre[1] - ORIGIN[1]) < 0.01
    assert o.js("window.vinescoutViewer.map.options.crs === L.CRS.EPSG3857")
    assert _colours(o.map_shot())[1] > 0.2


def test_flight_page_replays_its_drone(open_page, pages):
    o = open_page(pages["flight"])
    assert o.errors == []
    assert o.js("window.vinescoutViewer.map.options.crs === L.CRS.Simple")
    assert "Hotspots: true" not in o.js("Object.keys(window.vinescoutViewer.layers)")
    start = o.js("window.vinescoutViewer.dronePositions()")
    o.js("window.vinescoutViewer.setTime(window.vinescoutViewer.endTime / 2)")
    o.drawn()
    assert o.js("window.vinescoutViewer.dronePositions()") != start
    assert "keeps no local maps" in o.page.inner_text("#localmap-caption")
    assert "end" in o.page.inner_text("#report-table")


def test_served_page_works_like_the_file(open_page, pages):
    with PageServer(pages["mission"].parent, port=0).start() as server:
        o = open_page(server.url)
        assert o.errors == []
        assert o.js("window.vinescoutViewer.data.sorties.length") >= 1


def _rewrite(path, edit) -> None:
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))


def test_text_from_the_folder_is_shown_as_text_never_run(tmp_path, open_page, mission_folder):
    """Tooltips and popups hold strings from the folder's files, and Leaflet inserts a
    string as HTML: a folder someone hands over must not run script in the page."""
    folder = copy_folder(mission_folder, tmp_path / "hostile")
    bad = {k: f"<img class=\"vs-injected\" src=x onerror=\"document.title='PWNED {k}'\">"
           for k in ("species", "event", "end", "tractor")}

    def lookalike(doc):
        f = next(f for f in doc["features"] if f["properties"]["kind"] == "lookalike_plant")
        f["properties"].update(plant=2, species=bad["species"])

    def event(doc):
        e = next(e for e in doc["sorties"][0]["events"] if e["kind"] == "replan")
        doc["sorties"][0]["events"] = [{"t": e["t"], "kind": "replan", "x": e["x"], "y": e["y"],
                                        "route": bad["event"]}]

    def end(doc):
        doc["sorties"][0]["end"] = bad["end"]

    def tractor(doc):
        next(f for f in doc["features"] if f["properties"]["kind"] == "route")["properties"]["tractor"] = bad["tractor"]

    _rewrite(folder / "hotspots.geojson", lookalike)
    _rewrite(folder / "events.json", event)
    _rewrite(folder / "trajectories.json", end)
    _rewrite(folder / "tractor_route.geojson", tractor)
    o = open_page(build_page(folder).path)
    title = o.page.title()
    shown = o.js("""() => { const m = window.vinescoutViewer.map, all = [], out = [];
        m.eachLayer(l => all.push(l));
        all.forEach(l => {
          if (l.getTooltip && l.getTooltip()) { l.openTooltip(); out.push(l.getTooltip().getElement().textContent); }
          if (l.getPopup && l.getPopup()) {
            l.openPopup();
            out.push(l.getPopup().getElement().querySelector(".leaflet-popup-content").textContent);
          }
        });
        return out; }""")
    o.page.wait_for_timeout(300)  # an injected image's onerror would have run by now
    assert o.page.title() == title and "PWNED" not in title
    assert o.js("document.querySelectorAll('.vs-injected, [onerror]').length") == 0
    assert f"look-alike plant 2: {bad['species']}" in shown
    assert any(t.startswith("replan at t ") and t.endswith(f"): route {bad['event']}") for t in shown)
    assert any(t.startswith("drone ") and t.endswith(f" sortie 0 ({bad['end']})") for t in shown)
    assert any(t.startswith(f"tractor {bad['tractor']}: ") for t in shown)
    assert o.errors == []
