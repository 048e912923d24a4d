"""Reading a mission folder or a flown-episode folder for the viewer, checked.

The page is only as good as the files it is built from, so every file is read and
checked here, before any HTML is written: a folder with a missing or cut-short file
ends as one ``ViewerInputError`` naming the file and what is wrong in it, never as a
blank page. Everything comes back in the field's local metres (x east, y north): the
GeoJSON files of a WGS84 mission are projected back through the origin recorded in
``report.json``, so the page builder handles one frame and projects once for display.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vinescout.io import read_json as read_input_json
from vinescout.errors import VinescoutError
from vinescout.world.geo import GEO_FRAME, LOCAL_FRAME, GeoError, GeoFrame
from vinescout.world.model import World

MISSION_FILES = ("report.json", "world.geojson", "drone_paths.geojson", "hotspots.geojson",
                 "tractor_route.geojson", "trajectories.json", "events.json", "local_maps.json", "detections.json")
"""What ``vinescout mission`` writes (besides mission.png) and the page is built from."""
FLIGHT_FILE = "episode.json"
"""What ``vinescout fly`` writes (besides its PNG and GIF)."""
SCHEMA_VERSION = 1
"""The mission output schema this viewer reads (``report.json`` ``schema_version``)."""
MAP_CELLS = 40
"""Side of a recorded local map in cells (4 m at 0.1 m)."""
MAX_FILE_BYTES = 512 * 2**20
"""Largest file of a folder read (512 MiB; a 25-area mission's local maps are some 10 MB).
Raise ``vinescout.viewer.load.MAX_FILE_BYTES`` for larger ones."""


class ViewerInputError(VinescoutError):
    """A folder the viewer cannot show: the message names the file and what is wrong."""


@dataclass(eq=False)
class Sortie:
    """One flight, keyed like every per-sortie record of the folder."""

    area: int
    sortie: int
    drone: int
    end: str
    track: np.ndarray
    """(N, 5): t (from the sortie's take-off), x, y, z, yaw."""
    planned: np.ndarray | None = None
    """(M, 2) planned coverage path from where the sortie started, metres."""
    events: list[dict] = field(default_factory=list)
    maps: list[dict] = field(default_factory=list)
    """Local maps at the replans: t, pose (x, y, yaw), classes (40, 40) uint8, route (K, 2) metres."""


@dataclass
class FolderData:
    """Everything the page shows, in local metres; ``frame`` set for a WGS84 run."""

    kind: str
    """``"mission"`` or ``"flight"``."""
    folder: Path
    world: World
    frame: GeoFrame | None
    sorties: list[Sortie]
    numbers: dict
    """The report's numbers (mission) or the episode's metrics (flight)."""
    swap_s: float = 0.0
    hotspots: list[dict] = field(default_factory=list)
    """Points: kind (hotspot / true_hotspot / lookalike_plant), x, y and their properties."""
    tractor_routes: list[dict] = field(default_factory=list)
    tractor_stops: list[dict] = field(default_factory=list)
    entrance: tuple[float, float] | None = None
    detections: list[dict] = field(default_factory=list)
    thumbnails: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    title: str = ""
    match_radius_m: float = 2.0
    """How near a reported hotspot must lie to a true one to count as found (the run's config)."""


# --- reading files ---------------------------------------------------------------------


def read_json(path: Path) -> Any:
    """A JSON file, or a ``ViewerInputError`` saying why not (missing, empty, cut short,
    larger than ``MAX_FILE_BYTES``, nested too deeply)."""
    return read_input_json(path, error=ViewerInputError, max_bytes=MAX_FILE_BYTES,
                           limit_name="vinescout.viewer.load.MAX_FILE_BYTES")


class _Check:
    """Typed access into one parsed file; each failure names the file and the place."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, where: str, what: str) -> ViewerInputError:
        return ViewerInputError(f"{self.path}: {where}: {what}" if where else f"{self.path}: {what}")

    def obj(self, v: Any, where: str) -> dict:
        if not isinstance(v, dict):
            raise self.fail(where, f"must be an object, got {_jtype(v)}")
        return v

    def key(self, d: dict, k: str, where: str) -> Any:
        if k not in d:
            raise self.fail(where, f"{k!r} is missing")
        return d[k]

    def list(self, v: Any, where: str) -> list:
        if not isinstance(v, list):
            raise self.fail(where, f"must be an array, got {_jtype(v)}")
        return v

    def int(self, v: Any, where: str) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(where, f"must be an integer, got {_short(v)}")
        return v

    def num(self, v: Any, where: str) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(where, f"must be a finite number, got {_short(v)}")
        return float(v)

    def str(self, v: Any, where: str) -> str:
        if not isinstance(v, str):
            raise self.fail(where, f"must be a string, got {_short(v)}")
        return v

    def table(self, rows: Any, width: int, where: str) -> np.ndarray:
        """An array of rows of ``width`` finite numbers as a float array."""
        rows = self.list(rows, where)
        try:
            a = np.asarray(rows, dtype=float)
        except (TypeError, ValueError):
            a = None
        if a is None or a.ndim != 2 or a.shape[1] != width:
            if not rows:
                return np.zeros((0, width))
            for i, r in enumerate(rows):
                if not isinstance(r, list) or len(r) != width:
                    raise self.fail(f"{where}[{i}]", f"must be an array of {width} numbers, got {_short(r)}")
                for j, v in enumerate(r):
                    self.num(v, f"{where}[{i}][{j}]")
            raise self.fail(where, f"must be rows of {width} numbers")
        bad = ~np.isfinite(a)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise self.fail(f"{where}[{i}][{j}]", "must be a finite number")
        return a


# --- mission folders -------------------------------------------------------------------


def folder_kind(folder: Path, kind: str | None = None) -> str:
    """``"mission"`` or ``"flight"``: what the folder holds, or what ``kind`` asks for."""
    if not folder.exists():
        raise ViewerInputError(f"{folder}: no such folder")
    if not folder.is_dir():
        raise ViewerInputError(f"{folder}: is a file, not a folder; give the --out folder of `vinescout mission` "
                               "or `vinescout fly`")
    if kind is not None:
        if kind not in ("mission", "flight"):
            raise ViewerInputError(f"unknown folder kind {kind!r}; known: mission, flight")
        return kind
    mission = [n for n in MISSION_FILES if (folder / n).exists()]
    flight = (folder / FLIGHT_FILE).exists()
    if mission and flight:
        raise ViewerInputError(f"{folder}: holds both a mission ({mission[0]}) and a flown episode ({FLIGHT_FILE}); "
                               "say which to show (--kind mission or --kind flight)")
    if mission:
        return "mission"
    if flight:
        return "flight"
    raise ViewerInputError(f"{folder}: holds neither a mission (report.json and the other files of `vinescout "
                           f"mission`) nor a flown episode ({FLIGHT_FILE} of `vinescout fly`)")


def load_folder(folder: str | Path, kind: str | None = None) -> FolderData:
    """The checked contents of a mission folder or a flown-episode folder."""
    folder = Path(folder)
    k = folder_kind(folder, kind)
    return load_mission(folder) if k == "mission" else load_flight(folder)


def load_mission(folder: Path) -> FolderData:
    """A ``vinescout mission`` output folder: every file of the set must be there and whole."""
    missing = [n for n in MISSION_FILES if not (folder / n).is_file()]
    if missing:
        raise ViewerInputError(f"{folder}: not a complete mission folder: {', '.join(missing)} "
                               f"{'is' if len(missing) == 1 else 'are'} missing (`vinescout mission --out "
                               f"{folder}` writes the whole set)")
    report_path = folder / "report.json"
    c = _Check(report_path)
    doc = c.obj(read_json(report_path), "")
    version = c.key(doc, "schema_version", "")
    if version != SCHEMA_VERSION:
        raise c.fail("schema_version", f"{_short(version)}; this viewer reads version {SCHEMA_VERSION}")
    numbers = c.obj(c.key(doc, "report", ""), "")
    for k in ("areas", "drones", "sorties", "waypoints_reached_pct", "collisions", "hotspots_true",
              "hotspots_found", "hotspots_false", "hotspots_reported", "tractor_distance_m", "tractor_hours",
              "full_coverage_hours", "hours_saved"):
        c.num(c.key(numbers, k, "report"), f"report.{k}")
    warnings = [str(w) for w in c.list(numbers.get("warnings", []), "report.warnings")]
    fleet = c.obj(numbers.get("fleet", {}), "report.fleet")
    swap_s = c.num(fleet.get("swap_s", 0.0), "report.fleet.swap_s")
    origin = doc.get("origin")
    frame = None
    if origin is not None:
        try:
            frame = GeoFrame.from_dict(origin, "origin")
        except GeoError as e:
            raise ViewerInputError(f"{report_path}: {e}") from None

    world = _mission_world(folder / "world.geojson", frame)
    sorties = _trajectories(folder / "trajectories.json")
    by_key = {(s.area, s.sortie): s for s in sorties}
    _drone_paths(folder / "drone_paths.geojson", frame, by_key)
    _events(folder / "events.json", by_key)
    _local_maps(folder / "local_maps.json", by_key)
    hotspots = _hotspots(folder / "hotspots.geojson", frame)
    routes, stops, entrance = _tractor(folder / "tractor_route.geojson", frame)
    detections, thumbs = _detections(folder / "detections.json", by_key)
    config = doc.get("config") if isinstance(doc.get("config"), dict) else {}
    radius = c.num(config.get("match_radius_m", 2.0), "config.match_radius_m")
    title = world.name or folder.name
    return FolderData("mission", folder, world, frame, sorties, numbers, swap_s, hotspots, routes, stops, entrance,
                      detections, thumbs, warnings, title, radius)


def _mission_world(path: Path, frame: GeoFrame | None) -> World:
    from vinescout.world.geojson import parse_geojson
    from vinescout.world.geo import world_frame

    obj = read_json(path)
    _frame_of(path, obj, frame)
    try:
        world = parse_geojson(obj, source=str(path), origin=frame)[0]
    except ValueError as e:
        msg = str(e)
        raise ViewerInputError(msg if str(path) in msg else f"{path}: {msg}") from None
    own = world_frame(world)
    if frame is not None and (own is None or not own.same_as(frame)):
        raise ViewerInputError(f"{path}: its geographic origin differs from report.json's")
    return world


def _frame_of(path: Path, obj: Any, frame: GeoFrame | None) -> dict:
    """The collection's top-level properties, after checking it is in the mission's frame."""
    c = _Check(path)
    c.obj(obj, "")
    if obj.get("type") != "FeatureCollection":
        raise c.fail("type", f"must be 'FeatureCollection', got {_short(obj.get('type'))}")
    c.list(c.key(obj, "features", ""), "features")
    props = obj.get("properties") if isinstance(obj.get("properties"), dict) else {}
    got = props.get("frame", LOCAL_FRAME)
    want = LOCAL_FRAME if frame is None else GEO_FRAME
    if got != want:
        where = "report.json has no origin" if frame is None else "report.json has a WGS84 origin"
        raise c.fail("properties.frame", f"{_short(got)}, but {where} (expected {want!r}): the files come from "
                     "different runs")
    return props


def _features(path: Path, frame: GeoFrame | None) -> list[tuple[str, dict, np.ndarray]]:
    """(geometry type, properties, positions in local metres) of each feature."""
    obj = read_json(path)
    _frame_of(path, obj, frame)
    c = _Check(path)
    out = []
    for i, f in enumerate(obj["features"]):
        where = f"features[{i}]"
        c.obj(f, where)
        g = c.obj(c.key(f, "geometry", where), f"{where}.geometry")
        props = c.obj(f.get("properties") or {}, f"{where}.properties")
        gtype = c.str(c.key(g, "type", f"{where}.geometry"), f"{where}.geometry.type")
        coords = c.key(g, "coordinates", f"{where}.geometry")
        if gtype == "Point":
            xy = c.table([coords], len(coords) if isinstance(coords, list) else 2, f"{where}.geometry.coordinates")
        elif gtype == "LineString":
            width = len(coords[0]) if isinstance(coords, list) and coords and isinstance(coords[0], list) else 2
            xy = c.table(coords, width, f"{where}.geometry.coordinates")
        else:
            raise c.fail(f"{where}.geometry.type", f"{gtype!r}; expected Point or LineString")
        if xy.shape[1] < 2:
            raise c.fail(f"{where}.geometry.coordinates", "positions need 2 numbers")
        xy = xy[:, :2]
        if frame is not None and len(xy):
            try:
                x, y = frame.to_local(xy[:, 0], xy[:, 1])
            except GeoError as e:
                raise c.fail(f"{where}.geometry.coordinates", str(e)) from None
            xy = np.column_stack([x, y])
        out.append((gtype, props, xy))
    return out


def _trajectories(path: Path) -> list[Sortie]:
    c = _Check(path)
    doc = c.obj(read_json(path), "")
    cols = c.key(doc, "columns", "")
    if cols != ["t", "x", "y", "z", "yaw"]:
        raise c.fail("columns", f"{_short(cols)}; expected ['t', 'x', 'y', 'z', 'yaw']")
    out = []
    seen = set()
    for i, s in enumerate(c.list(c.key(doc, "sorties", ""), "sorties")):
        where = f"sorties[{i}]"
        c.obj(s, where)
        key = _sortie_key(c, s, where)
        if key in seen:
            raise c.fail(where, f"area {key[0]} sortie {key[1]} appears twice")
        seen.add(key)
        track = c.table(c.key(s, "rows", where), 5, f"{where}.rows")
        if not len(track):
            raise c.fail(f"{where}.rows", "is empty: a sortie has at least its take-off sample")
        if np.any(np.diff(track[:, 0]) < 0):
            raise c.fail(f"{where}.rows", "times must not decrease")
        out.append(Sortie(key[0], key[1], c.int(c.key(s, "drone", where), f"{where}.drone"),
                          str(s.get("end", "")), track))
    if not out:
        raise c.fail("sorties", "is empty: the mission flew nothing")
    return out


def _sortie_key(c: _Check, s: dict, where: str) -> tuple[int, int]:
    return (c.int(c.key(s, "area", where), f"{where}.area"), c.int(c.key(s, "sortie", where), f"{where}.sortie"))


def _known(c: _Check, by_key: dict, key: tuple[int, int], where: str) -> Sortie:
    if key not in by_key:
        raise c.fail(where, f"area {key[0]} sortie {key[1]} is not in trajectories.json: the files come from "
                     "different runs")
    return by_key[key]


def _drone_paths(path: Path, frame: GeoFrame | None, by_key: dict) -> None:
    c = _Check(path)
    for i, (gtype, props, xy) in enumerate(_features(path, frame)):
        if props.get("kind") != "path" or gtype != "LineString" or props.get("planned") is not True:
            continue  # the flown paths are the trajectories, which also carry time
        key = (c.int(c.key(props, "area", f"features[{i}].properties"), f"features[{i}].properties.area"),
               c.int(c.key(props, "sortie", f"features[{i}].properties"), f"features[{i}].properties.sortie"))
        _known(c, by_key, key, f"features[{i}]").planned = xy


def _known_sorties(c: _Check, path: Path, by_key: dict):
    """(where, record, sortie) for each record of a per-sortie file's ``sorties`` list,
    each one checked to name a sortie the trajectories hold."""
    doc = c.obj(read_json(path), "")
    for i, s in enumerate(c.list(c.key(doc, "sorties", ""), "sorties")):
        where = f"sorties[{i}]"
        c.obj(s, where)
        yield where, s, _known(c, by_key, _sortie_key(c, s, where), where)


def _events(path: Path, by_key: dict) -> None:
    c = _Check(path)
    for where, s, sortie in _known_sorties(c, path, by_key):
        for j, e in enumerate(c.list(c.key(s, "events", where), f"{where}.events")):
            w = f"{where}.events[{j}]"
            c.obj(e, w)
            for k in ("t", "x", "y"):
                c.num(c.key(e, k, w), f"{w}.{k}")
            c.str(c.key(e, "kind", w), f"{w}.kind")
        sortie.events = s["events"]


def _local_maps(path: Path, by_key: dict) -> None:
    c = _Check(path)
    for where, s, sortie in _known_sorties(c, path, by_key):
        maps = []
        for j, m in enumerate(c.list(c.key(s, "maps", where), f"{where}.maps")):
            w = f"{where}.maps[{j}]"
            c.obj(m, w)
            shape = m.get("shape", [MAP_CELLS, MAP_CELLS])
            if shape != [MAP_CELLS, MAP_CELLS]:
                raise c.fail(f"{w}.shape", f"{_short(shape)}; expected [{MAP_CELLS}, {MAP_CELLS}]")
            try:
                raw = base64.b64decode(c.str(c.key(m, "classes", w), f"{w}.classes"), validate=True)
            except (binascii.Error, ValueError):
                raise c.fail(f"{w}.classes", "is not base64") from None
            classes = np.frombuffer(raw, dtype=np.uint8)
            if classes.size != MAP_CELLS * MAP_CELLS:
                raise c.fail(f"{w}.classes", f"holds {classes.size} cells, expected {MAP_CELLS * MAP_CELLS}")
            if classes.max(initial=0) > 4:
                raise c.fail(f"{w}.classes", f"cell class {int(classes.max())} is not one of 0-4")
            pose = c.table([c.key(m, "pose", w)], 3, f"{w}.pose")[0]
            route = c.table(m.get("route", []), 2, f"{w}.route")
            maps.append({"t": c.num(c.key(m, "t", w), f"{w}.t"), "pose": pose,
                         "classes": classes.reshape(MAP_CELLS, MAP_CELLS), "route": route})
        sortie.maps = maps


def _hotspots(path: Path, frame: GeoFrame | None) -> list[dict]:
    c = _Check(path)
    out = []
    for i, (gtype, props, xy) in enumerate(_features(path, frame)):
        kind = props.get("kind")
        if kind not in ("hotspot", "true_hotspot", "lookalike_plant"):
            continue
        if gtype != "Point":
            raise c.fail(f"features[{i}].geometry.type", f"a {kind} must be a Point, got {gtype!r}")
        if kind == "hotspot":
            c.int(c.key(props, "id", f"features[{i}].properties"), f"features[{i}].properties.id")
        out.append({**props, "x": float(xy[0, 0]), "y": float(xy[0, 1])})
    return out


def _tractor(path: Path, frame: GeoFrame | None) -> tuple[list[dict], list[dict], tuple[float, float] | None]:
    c = _Check(path)
    routes, stops, entrance = [], [], None
    for i, (gtype, props, xy) in enumerate(_features(path, frame)):
        kind = props.get("kind")
        if kind == "route" and gtype == "LineString":
            routes.append({**props, "xy": xy})
        elif kind == "hotspot" and gtype == "Point":
            c.int(c.key(props, "order", f"features[{i}].properties"), f"features[{i}].properties.order")
            stops.append({**props, "x": float(xy[0, 0]), "y": float(xy[0, 1])})
        elif kind == "entrance" and gtype == "Point":
            entrance = (float(xy[0, 0]), float(xy[0, 1]))
    return routes, sorted(stops, key=lambda s: (s.get("tractor", 0), s["order"])), entrance


def _detections(path: Path, by_key: dict) -> tuple[list[dict], dict[str, str]]:
    c = _Check(path)
    doc = c.obj(read_json(path), "")
    dets = c.list(c.key(doc, "detections", ""), "detections")
    for i, d in enumerate(dets):
        w = f"detections[{i}]"
        c.obj(d, w)
        _known(c, by_key, _sortie_key(c, d, w), w)
        c.num(c.key(d, "score", w), f"{w}.score")
        c.num(c.key(d, "t", w), f"{w}.t")
        c.str(c.key(d, "label", w), f"{w}.label")
        c.str(c.key(d, "frame", w), f"{w}.frame")
        for k in ("x", "y"):
            if d.get(k) is not None:
                c.num(d[k], f"{w}.{k}")
        if d.get("hotspot") is not None:
            c.int(d["hotspot"], f"{w}.hotspot")
    thumbs = c.obj(c.key(doc, "thumbnails", ""), "thumbnails")
    for k, v in thumbs.items():
        c.str(v, f"thumbnails[{k!r}]")
    return dets, thumbs


# --- flown-episode folders -------------------------------------------------------------


def load_flight(folder: Path) -> FolderData:
    """A ``vinescout fly`` output folder. The episode keeps its scenario's config, not its
    geometry, so the field and the coverage path are built again from that config (the
    same seed gives the same barrels); a rebuilt field that does not match the episode's
    summary is said in ``warnings``."""
    path = folder / FLIGHT_FILE
    c = _Check(path)
    doc = c.obj(read_json(path), "")
    scen = c.obj(c.key(doc, "scenario", ""), "scenario")
    cfg = c.obj(c.key(scen, "config", "scenario"), "scenario.config")
    summary = c.obj(scen.get("summary", {}), "scenario.summary")
    metrics = c.obj(c.key(doc, "metrics", ""), "metrics")
    traj = c.obj(c.key(doc, "trajectory", ""), "trajectory")
    cols = c.list(c.key(traj, "columns", "trajectory"), "trajectory.columns")
    if cols[:5] != ["t", "x", "y", "z", "yaw"]:
        raise c.fail("trajectory.columns", f"{_short(cols)}; expected t, x, y, z, yaw first")
    track = c.table(c.key(traj, "rows", "trajectory"), len(cols), "trajectory.rows")[:, :5]
    if not len(track):
        raise c.fail("trajectory.rows", "is empty")
    if np.any(np.diff(track[:, 0]) < 0):
        raise c.fail("trajectory.rows", "times must not decrease")
    events = c.list(c.key(doc, "events", ""), "events")
    for j, e in enumerate(events):
        w = f"events[{j}]"
        c.obj(e, w)
        for k in ("t", "x", "y"):
            c.num(c.key(e, k, w), f"{w}.{k}")
        c.str(c.key(e, "kind", w), f"{w}.kind")
    scenario = _rebuild_scenario(c, cfg, folder)
    from vinescout.world.geo import world_frame

    warnings = list(summary.get("warnings", [])) if isinstance(summary.get("warnings"), list) else []
    got = {"barrels": len(scenario.world.barrels), "rows": len(scenario.world.rows)}
    for k, v in got.items():
        if k in summary and summary[k] != v:
            warnings.append(f"the field rebuilt from the scenario config has {v} {k}, the flown one had "
                            f"{summary[k]}: obstacles drawn may differ from those flown")
    if "waypoints_total" in metrics and metrics["waypoints_total"] != len(scenario.plan.waypoints):
        warnings.append(f"the rebuilt coverage plan has {len(scenario.plan.waypoints)} waypoints, the flight had "
                        f"{metrics['waypoints_total']}")
    ep = doc.get("episode") if isinstance(doc.get("episode"), dict) else {}
    s = Sortie(0, 0, 0, str(metrics.get("end_reason", "")), track, np.asarray(scenario.plan.path)[:, :2], events)
    numbers = {**metrics, "planner": ep.get("planner", metrics.get("planner")),
               "backend": ep.get("backend", metrics.get("backend"))}
    return FolderData("flight", folder, scenario.world, world_frame(scenario.world), [s], numbers,
                      warnings=warnings, title=f"{scenario.world.name}: one flight")


def _rebuild_scenario(c: _Check, cfg: dict, folder: Path) -> Any:
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.planning.coverage import CoverageSpec
    from vinescout.world.vineyard import preset

    env = c.str(c.key(cfg, "env", "scenario.config"), "scenario.config.env")
    try:
        cov = CoverageSpec(**c.obj(cfg.get("coverage", {}), "scenario.config.coverage"))
        config = ScenarioConfig(env=env, barrel_percent=c.num(cfg.get("barrel_percent", 0.0),
                                                              "scenario.config.barrel_percent"),
                                seed=c.int(cfg.get("seed", 0), "scenario.config.seed"), coverage=cov)
    except (TypeError, ValueError) as e:
        raise c.fail("scenario.config", f"not a scenario config this version reads ({e})") from None
    world = None
    try:
        preset(env)
    except ValueError:  # not a preset: the --world file the flight was given
        from vinescout.world.geojson import read_geojson

        candidates = [Path(env), folder / Path(env).name]
        found = next((p for p in candidates if p.is_file()), None)
        if found is None:
            raise c.fail("scenario.config.env", f"the flight's field {env!r} is neither a preset nor a file found "
                         f"here or in {folder}: the page needs it to draw the field") from None
        world = read_geojson(found)
    try:
        return build_scenario(config, world=world)
    except ValueError as e:
        raise c.fail("scenario.config", f"cannot rebuild the scenario: {e}") from None


# --- helpers ---------------------------------------------------------------------------


def _jtype(v: Any) -> str:
    return {dict: "an object", list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(v), "a number" if isinstance(v, (int, float)) else type(v).__name__)


def _short(v: Any) -> str:
    text = json.dumps(v) if isinstance(v, (dict, list, str, int, float, bool, type(None))) else repr(v)
    return text if len(text) <= 60 else text[:57] + "..."
