"""The viewer page: one HTML file that holds Leaflet, the viewer's script and the run.

Opened from disk the page must work with no network, and browsers refuse ``fetch()``
from ``file://``, so everything is inlined: Leaflet's CSS (its images as data URIs) and
JavaScript from the package data, then the run's data as a ``<script
type="application/json">`` block. Positions are projected here, once: local-metre runs
go to Leaflet's ``CRS.Simple`` as ``[y, x]`` metres, WGS84 runs to ordinary
``[lat, lon]`` through the origin in ``report.json``; the page draws no base map.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from vinescout.viewer.downsample import PATH_TOLERANCE_M, TRACK_BUDGET, decimate, decimation_step, simplify
from vinescout.viewer.load import MAP_CELLS, FolderData, Sortie, load_folder

PAGE_NAME = "index.html"
PAGE_FORMAT = 1
"""Version of the data block's layout (``window.vinescoutViewer.data.format``)."""
MAP_SIZE_M = 4.0
"""Side of a local map in metres (40 cells of 0.1 m); the drone sits mid rear edge."""
EVENT_KINDS = ("replan", "no_plan", "collision", "stuck", "give_up", "geofence")
"""Events drawn as markers (waypoints reached and the end are drawn as the path itself)."""
_CORE_EVENT_KEYS = {"t", "kind", "x", "y"}


@dataclass(frozen=True)
class Page:
    """A written page and what it holds."""

    path: Path
    size_bytes: int
    kind: str
    notes: tuple[str, ...]
    warnings: tuple[str, ...]


class _Projection:
    """Local metres to the page's map coordinates: ``[y, x]`` in CRS.Simple, or
    ``[lat, lon]`` degrees for a WGS84 run (7 decimals, about a centimetre)."""

    def __init__(self, frame: Any) -> None:
        self.frame = frame
        self.decimals = 2 if frame is None else 7

    def ll(self, xy: Any) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if self.frame is None or not len(xy):
            out = xy[:, ::-1]
        else:
            lon, lat = self.frame.to_lonlat(xy[:, 0], xy[:, 1])
            out = np.column_stack([lat, lon])
        return np.round(out, self.decimals)

    def ll_list(self, xy: Any) -> list:
        return self.ll(xy).tolist()

    def point(self, x: float, y: float) -> list:
        return self.ll([[x, y]])[0].tolist()


def build_page(folder: str | Path, *, kind: str | None = None, out: str | Path | None = None) -> Page:
    """Write the page of a mission folder or a flown-episode folder (``folder/index.html``
    unless ``out`` names another file) and say what it holds; bad input is a
    ``ViewerInputError`` raised before anything is written."""
    from vinescout.io import atomic_write_text

    data = load_folder(folder, kind)
    page_data = build_data(data)
    text = render_html(page_data)
    path = Path(out) if out is not None else Path(folder) / PAGE_NAME
    atomic_write_text(path, text)
    return Page(path, len(text.encode("utf-8")), data.kind, tuple(page_data["notes"]),
                tuple(page_data["warnings"]))


def build_data(data: FolderData) -> dict:
    """The page's data block: plain JSON, every position in map coordinates."""
    proj = _Projection(data.frame)
    notes: list[str] = []
    sorties = data.sorties
    starts = mission_clock(sorties, data.swap_s)
    total = sum(len(s.track) for s in sorties)
    step = decimation_step(total, TRACK_BUDGET)
    if step > 1:
        notes.append(f"trajectories: 1 in {step} of {total} samples kept (budget {TRACK_BUDGET}), and each "
                     "sortie's last one")
    else:
        rate = _rate_hz(sorties)
        notes.append(f"trajectories: all {total} samples" + (f" ({rate:g} Hz)" if rate else ""))
    planned_in = planned_out = 0
    drones = sorted({s.drone for s in sorties})
    out_sorties = []
    for s, start in zip(sorties, starts):
        idx = decimate(len(s.track), step)
        tr = s.track[idx]
        ll = proj.ll(tr[:, 1:3])
        entry: dict[str, Any] = {
            "area": s.area, "sortie": s.sortie, "drone": s.drone, "end": s.end, "start": round(start, 3),
            "duration": round(float(s.track[-1, 0]) if len(s.track) else 0.0, 3),
            "t": np.round(tr[:, 0], 2).tolist(), "lat": ll[:, 0].tolist(), "lng": ll[:, 1].tolist(),
            "planned": [], "maps": [_map_entry(m, proj) for m in s.maps],
        }
        if s.planned is not None and len(s.planned):
            keep = simplify(s.planned, PATH_TOLERANCE_M)
            planned_in += len(s.planned)
            planned_out += len(keep)
            entry["planned"] = proj.ll_list(s.planned[keep])
        out_sorties.append(entry)
    if planned_in:
        notes.append(f"planned paths: {planned_in} points simplified to {planned_out} (Douglas-Peucker, "
                     f"{PATH_TOLERANCE_M * 100:g} cm)")
    n_maps = sum(len(s.maps) for s in sorties)
    if data.kind == "mission":
        notes.append(f"local maps: the folder keeps the map at each replan ({n_maps} maps), not every frame; the "
                     "panel shows the selected drone's map at the replan nearest the slider's time")
    else:
        notes.append("local maps: episode.json keeps none (a `vinescout fly` folder records the trajectory and "
                     "events only); the field and planned path are rebuilt from the scenario config")
    if len({s.drone for s in sorties}) < len(sorties):
        notes.append(f"mission clock: a drone with several sorties flies them one after another, {data.swap_s:g} s "
                     "battery swap between two")
    notes.append("positions: " + ("WGS84 longitude/latitude (no base map: the page works offline)"
                                  if data.frame is not None else "local metres, x east and y north (CRS.Simple)"))
    from vinescout.viz.localmap import CLASS_COLORS, CLASS_LABELS

    classes = sorted(CLASS_COLORS)
    return {
        "format": PAGE_FORMAT,
        "kind": data.kind,
        "title": data.title,
        "folder": str(data.folder),
        "geo": data.frame is not None,
        "origin": None if data.frame is None else data.frame.to_dict(),
        "bounds": _bounds(data, proj),
        "field": _field(data, proj),
        "drones": drones,
        "sorties": out_sorties,
        "events": _events(sorties, proj),
        "hotspots": _hotspots(data, proj),
        "tractor": _tractor(data, proj),
        "detections": _detections(data, proj),
        "thumbnails": data.thumbnails,
        "mapCells": MAP_CELLS,
        "classColors": [CLASS_COLORS[c] for c in classes],
        "classLabels": [CLASS_LABELS[c] for c in classes],
        "report": report_rows(data),
        "warnings": list(data.warnings),
        "notes": notes,
    }


def mission_clock(sorties: list[Sortie], swap_s: float) -> list[float]:
    """Start of each sortie on one clock for the whole fleet: a drone flies its sorties
    one after another (first flights before re-flights, then by area) with ``swap_s``
    between two, as the mission's makespan counts them."""
    order = sorted(range(len(sorties)), key=lambda i: (sorties[i].drone, sorties[i].sortie, sorties[i].area))
    busy: dict[int, float] = {}
    starts = [0.0] * len(sorties)
    for i in order:
        s = sorties[i]
        t0 = busy.get(s.drone)
        starts[i] = 0.0 if t0 is None else t0 + swap_s
        busy[s.drone] = starts[i] + (float(s.track[-1, 0]) if len(s.track) else 0.0)
    return starts


def _rate_hz(sorties: list[Sortie]) -> float | None:
    dts = [np.median(np.diff(s.track[:, 0])) for s in sorties if len(s.track) > 2]
    dt = float(np.median(dts)) if dts else 0.0
    return round(1.0 / dt, 1) if dt > 0 else None


def _bounds(data: FolderData, proj: _Projection) -> list:
    xmin, ymin, xmax, ymax = data.world.bounds
    pts = [[xmin, ymin], [xmax, ymax], [xmin, ymax], [xmax, ymin]]
    for s in data.sorties:
        if len(s.track):
            pts += [s.track[:, 1:3].min(axis=0).tolist(), s.track[:, 1:3].max(axis=0).tolist()]
    ll = proj.ll(pts)
    return [ll.min(axis=0).tolist(), ll.max(axis=0).tolist()]


def _field(data: FolderData, proj: _Projection) -> dict:
    from shapely.geometry import MultiPolygon

    w = data.world
    geom = w.boundary
    polys = list(geom.geoms) if isinstance(geom, MultiPolygon) else [geom]
    boundary = [[proj.ll_list(np.asarray(r.coords)[:, :2]) for r in (p.exterior, *p.interiors)] for p in polys]
    rows = [proj.ll_list([r.start, r.end]) for r in w.rows]
    posts = proj.ll_list([(c.x, c.y) for c in w.posts]) if w.posts else []
    barrels = []
    if w.barrels:
        ll = proj.ll([(c.x, c.y) for c in w.barrels])
        barrels = [[*p, round(c.radius, 3)] for p, c in zip(ll.tolist(), w.barrels)]
    return {"name": w.name, "boundary": boundary, "rows": rows,
            "canopy_m": round(float(np.mean([r.canopy_width for r in w.rows])), 3) if w.rows else 0.6,
            "posts": posts, "barrels": barrels}


def _map_entry(m: dict, proj: _Projection) -> dict:
    """One recorded local map: its classes as stored, its 4 x 4 m footprint on the map,
    and the route flown from it in the map's own cells (row = left, col = forward)."""
    x, y, yaw = (float(v) for v in m["pose"])
    c, s = math.cos(yaw), math.sin(yaw)
    half = MAP_SIZE_M / 2
    body = np.array([[0.0, -half], [MAP_SIZE_M, -half], [MAP_SIZE_M, half], [0.0, half]])
    world = np.column_stack([x + c * body[:, 0] - s * body[:, 1], y + s * body[:, 0] + c * body[:, 1]])
    route = np.asarray(m["route"], dtype=float).reshape(-1, 2)
    cell = MAP_SIZE_M / MAP_CELLS
    if len(route):
        dx, dy = route[:, 0] - x, route[:, 1] - y
        fwd, left = c * dx + s * dy, -s * dx + c * dy
        cells = np.round(np.column_stack([(left + half) / cell, fwd / cell]), 1).tolist()
    else:
        cells = []
    classes = np.ascontiguousarray(m["classes"], dtype=np.uint8)
    return {"t": round(float(m["t"]), 2), "pose": [round(x, 3), round(y, 3), round(yaw, 4)],
            "c": base64.b64encode(classes.tobytes()).decode("ascii"), "fp": proj.ll_list(world), "r": cells}


def _events(sorties: list[Sortie], proj: _Projection) -> dict:
    rows = []
    for i, s in enumerate(sorties):
        evs = [e for e in s.events if e.get("kind") in EVENT_KINDS]
        if not evs:
            continue
        ll = proj.ll([(e["x"], e["y"]) for e in evs])
        for e, p in zip(evs, ll.tolist()):
            rows.append([i, EVENT_KINDS.index(e["kind"]), round(float(e["t"]), 2), p[0], p[1], _event_info(e)])
    return {"kinds": list(EVENT_KINDS), "columns": ["sortie", "kind", "t", "lat", "lng", "info"], "rows": rows}


def _event_info(e: dict) -> str:
    parts = []
    for k, v in e.items():
        if k in _CORE_EVENT_KEYS or isinstance(v, (dict, list)):
            continue
        parts.append(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}")
    text = ", ".join(parts)
    return text if len(text) <= 120 else text[:117] + "..."


def _hotspots(data: FolderData, proj: _Projection) -> list[dict]:
    """Reported hotspots (found: a true one within the match radius; false: none),
    true hotspots (found or missed) and look-alike plants; a true hotspot lists the
    reported ones near it, so that clicking it also leads to the detections."""
    reported = [h for h in data.hotspots if h["kind"] == "hotspot"]
    radius = data.match_radius_m
    out = []
    for h in data.hotspots:
        entry = {"ll": proj.point(h["x"], h["y"]), "x": round(h["x"], 3), "y": round(h["y"], 3)}
        if h["kind"] == "hotspot":
            entry.update(kind="found" if h.get("matched") else "false", id=h["id"],
                         detections=h.get("detections"), score=h.get("score"), area=h.get("area"))
        elif h["kind"] == "true_hotspot":
            near = [r["id"] for r in reported if math.hypot(r["x"] - h["x"], r["y"] - h["y"]) <= radius]
            entry.update(kind="true", found=bool(h.get("found")), plant=h.get("plant"), beetles=h.get("beetles"),
                         area=h.get("area"), reported=near)
        else:
            entry.update(kind="lookalike", plant=h.get("plant"), species=h.get("species"),
                         beetles=h.get("beetles"))
        out.append(entry)
    return out


def _tractor(data: FolderData, proj: _Projection) -> dict:
    routes = [{"ll": proj.ll_list(r["xy"]), "tractor": r.get("tractor", 0), "length_m": r.get("length_m"),
               "time_h": r.get("time_h"), "stops": r.get("stops")} for r in data.tractor_routes]
    stops = [{"ll": proj.point(s["x"], s["y"]), "order": s["order"], "tractor": s.get("tractor", 0),
              "hotspot": s.get("hotspot")} for s in data.tractor_stops]
    entrance = None if data.entrance is None else proj.point(*data.entrance)
    return {"routes": routes, "stops": stops, "entrance": entrance}


def _detections(data: FolderData, proj: _Projection) -> list[dict]:
    index = {(s.area, s.sortie): i for i, s in enumerate(data.sorties)}
    out = []
    for d in data.detections:
        located = d.get("x") is not None and d.get("y") is not None
        out.append({"s": index[(d["area"], d["sortie"])], "t": round(float(d["t"]), 2), "label": d["label"],
                    "score": round(float(d["score"]), 3), "camera": d.get("camera"), "frame": d["frame"],
                    "hotspot": d.get("hotspot"), "box": d.get("box"),
                    "ll": proj.point(d["x"], d["y"]) if located else None})
    return out


_MISSION_ROWS = (
    ("areas / drones / sorties", ("areas", "drones", "sorties"), "{} / {} / {}"),
    ("waypoints reached", ("waypoints_reached_pct",), "{:.1f} %"),
    ("collisions", ("collisions",), "{}"),
    ("unexplored waypoints", ("unexplored_waypoints",), "{}"),
    ("hotspots true / found / false", ("hotspots_true", "hotspots_found", "hotspots_false"), "{} / {} / {}"),
    ("hotspots reported", ("hotspots_reported",), "{}"),
    ("recall / precision", ("recall", "precision"), "{:.2f} / {:.2f}"),
    ("detections (Popillia)", ("detections", "popillia_detections"), "{} ({})"),
    ("false alarms per empty frame", ("false_alarms_per_empty_frame",), "{:.3f}"),
    ("false hotspots, every frame detected", ("false_hotspots_expected_all_frames",), "about {:.0f}"),
    ("tractor route", ("tractor_distance_m", "tractor_hours"), "{:.0f} m, {:.2f} h"),
    ("full pass", ("full_coverage_hours",), "{:.2f} h"),
    ("hours saved", ("hours_saved",), "{:.2f} h"),
    ("run wall time", ("wall_time_s",), "{:.1f} s"),
)
_FLIGHT_ROWS = (
    ("planner / backend", ("planner", "backend"), "{} / {}"),
    ("waypoints reached", ("waypoints_reached", "waypoints_total", "waypoints_reached_pct"), "{} of {} ({:.0f} %)"),
    ("end", ("end_reason",), "{}"),
    ("collided with", ("collision_with",), "{}"),
    ("flight time", ("flight_time_s",), "{:.1f} s"),
    ("distance flown", ("distance_m",), "{:.1f} m"),
    ("replans / without a route", ("replans", "no_plans"), "{} / {}"),
)


def report_rows(data: FolderData) -> list[list[str]]:
    """The side panel's numbers as (label, text) rows; rows whose numbers are absent are left out."""
    n = data.numbers
    rows = []
    for label, keys, fmt in _MISSION_ROWS if data.kind == "mission" else _FLIGHT_ROWS:
        vals = [n.get(k) for k in keys]
        if any(v is None for v in vals):
            continue
        try:
            rows.append([label, fmt.format(*vals)])
        except (ValueError, TypeError):
            rows.append([label, " / ".join(str(v) for v in vals)])
    fleet = n.get("fleet") if isinstance(n.get("fleet"), dict) else {}
    if fleet.get("makespan_s") is not None:
        planned = fleet.get("planned_makespan_s", 0)
        rows.append(["fleet makespan", f"{fleet['makespan_s']:.0f} s (planned {planned:.0f} s)"])
    return rows


# --- HTML ------------------------------------------------------------------------------


def _static(name: str) -> str:
    return resources.files("vinescout.viewer").joinpath("static", *name.split("/")).read_text(encoding="utf-8")


def _static_bytes(name: str) -> bytes:
    return resources.files("vinescout.viewer").joinpath("static", *name.split("/")).read_bytes()


def leaflet_css() -> str:
    """Leaflet's stylesheet with its images inlined as data URIs (the page is one file)."""
    css = _static("leaflet/leaflet.css")
    for img in ("layers.png", "layers-2x.png", "marker-icon.png"):
        uri = "data:image/png;base64," + base64.b64encode(_static_bytes(f"leaflet/images/{img}")).decode("ascii")
        css = css.replace(f"url(images/{img})", f"url({uri})")
    return css


def _script_safe(text: str) -> str:
    """Text that cannot close the ``<script>`` element it is inlined into."""
    return text.replace("</", "<\\/")


def data_json(page_data: dict) -> str:
    """The data block's JSON, safe inside ``<script type="application/json">``."""
    text = json.dumps(page_data, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def render_html(page_data: dict) -> str:
    """The whole page as text."""
    template = _static("viewer.html")
    parts = {
        "{{TITLE}}": html.escape(str(page_data.get("title", "vinescout"))),
        "{{LEAFLET_LICENSE}}": html.escape(_static("leaflet/LICENSE").strip().splitlines()[0]),
        "{{LEAFLET_VERSION}}": html.escape(_static("leaflet/VERSION").split()[1]),
        "{{LEAFLET_CSS}}": leaflet_css(),
        "{{VIEWER_CSS}}": _static("viewer.css"),
        "{{DATA}}": data_json(page_data),
        "{{LEAFLET_JS}}": _script_safe(_static("leaflet/leaflet.js")),
        "{{VIEWER_JS}}": _script_safe(_static("viewer.js")),
    }
    missing = [k for k in parts if k not in template]
    if missing:
        raise RuntimeError(f"viewer.html lacks the placeholders {', '.join(missing)}")
    # one pass over the template: text put in (a field's name, say) is never scanned again
    return re.sub(r"\{\{[A-Z_]+\}\}", lambda m: parts.get(m.group(0), m.group(0)), template)
