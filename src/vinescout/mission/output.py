"""A mission's output folder, written as one set (all files or none).

=========================  ==========================================================
file                       what it holds
=========================  ==========================================================
report.json                the numbers (``report``: areas, drones, waypoints_reached_pct,
                           collisions, hotspots_true/found/false, tractor_distance_m,
                           tractor_hours, full_coverage_hours, hours_saved,
                           wall_time_s, ``per_area`` detail, ``warnings``), the config,
                           seed and provenance
hotspots.geojson           reported hotspots (Point; detections, score, matched,
                           area) and the true hotspots and look-alike plants
                           (``kind`` true_hotspot / lookalike_plant)
tractor_route.geojson      the tractor route(s) (LineString) and the visits in order
drone_paths.geojson        per sortie the planned coverage path and the flown path
                           (LineString; drone, area, sortie, end reason)
world.geojson              the field as flown: rows, posts, barrels (readable by ``--world``)
trajectories.json          per sortie the flown trajectory at 5 Hz:
                           ``columns`` t, x, y, z, yaw and ``rows``
events.json                per sortie: replans, no-plans, collisions, stuck, end
                           (t, kind, x, y and the planner's details)
local_maps.json            the local map at every replan: t, drone pose (x, y, yaw),
                           ``classes`` (40 x 40 uint8 cell classes, base64, row-major,
                           row 0 the map's near edge) and the route flown from it
detections.json            every detection: sortie, camera, frame, t, label, score,
                           box (pixels, x0 y0 x1 y1), world x/y (null when its ray met
                           no canopy), the drone pose, the hotspot it joined; and
                           ``thumbnails``: frame id -> JPEG (base64) with the boxes drawn
mission.png                field, drone paths, hotspots, tractor route
index.html                 the viewer's page of the folder, built after the set is written
=========================  ==========================================================

Coordinates are local metres (x east, y north; ``properties.frame`` "local-xy-m") unless
the field has a geographic origin (``--origin LAT,LON`` or a WGS84 field file): then
every GeoJSON is RFC 7946 longitude/latitude and says so in ``properties``, while the
JSON files stay in local metres with the origin recorded in ``report.json``.
"""

from __future__ import annotations

import base64
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from vinescout.io import write_output_set
from vinescout.mission.hotspots import match_hotspots
from vinescout.world.geojson import FRAME, world_to_geojson

SCHEMA_VERSION = 1


def _feature(gtype: str, coords: Any, **props: Any) -> dict:
    return {"type": "Feature", "geometry": {"type": gtype, "coordinates": coords}, "properties": props}


def _collection(features: list[dict], fmt: str) -> dict:
    return {"type": "FeatureCollection",
            "properties": {"frame": FRAME, "units": "m", "axes": "x east, y north", "format": fmt,
                           "version": SCHEMA_VERSION},
            "features": features}


def _line(xy: np.ndarray) -> list:
    return np.round(np.asarray(xy, dtype=float)[:, :2], 3).tolist()


def tractor_route_collection(plan: Any, hotspot_props: list[dict], skipped_xy: np.ndarray | None = None) -> dict:
    """A ``planning.tractor.TractorPlan`` as GeoJSON (local metres): one LineString per
    tractor, the visited hotspots as Points in visiting order with ``hotspot_props[k]``
    of input hotspot k, the unreachable ones left out, and the entrance."""
    feats: list[dict] = []
    for v, (path, length, t) in enumerate(zip(plan.paths, plan.lengths_m, plan.times_s)):
        if len(path) < 2:
            continue
        feats.append(_feature("LineString", _line(path), kind="route", tractor=v, length_m=round(length, 3),
                              time_h=round(t / 3600, 4), stops=sum(1 for n in plan.routes[v][1:] if n)))
    for visit in plan.visits():
        k = visit["hotspot"]
        feats.append(_feature("Point", [round(float(c), 4) for c in visit["xy"]], kind="hotspot",
                              order=visit["order"], tractor=visit["tractor"], trip=visit["trip"],
                              **hotspot_props[k], aisle_point=np.round(visit["aisle_point"], 4).tolist(),
                              offset_m=round(visit["offset_m"], 4), aisle=visit["aisle"]))
    if skipped_xy is not None:
        for k in plan.skipped:
            feats.append(_feature("Point", [round(float(c), 4) for c in skipped_xy[k]], kind="unreachable",
                                  extra=True, **hotspot_props[k]))
    feats.append(_feature("Point", np.round(plan.points.snapped[0], 4).tolist(), kind="entrance", extra=True))
    return _collection(feats, "vinescout-route")


def hotspots_collection(result: Any) -> dict:
    rep = result.reported_xy
    truth = result.pests.hotspots_xy
    found, false = match_hotspots(truth, rep, match_radius=result.config.match_radius_m)
    keep = np.flatnonzero(result.reported)
    from vinescout.mission.areas import area_of_points

    r_area = area_of_points(list(result.areas), rep)
    t_area = area_of_points(list(result.areas), truth)
    feats = []
    for j, k in enumerate(keep):
        feats.append(_feature("Point", [round(float(c), 3) for c in rep[j]], kind="hotspot", id=int(k),
                              detections=int(result.hotspots.detections[k]),
                              lookalike_detections=int(result.lookalike_votes[k]),
                              score=round(float(result.hotspots.score[k]), 4), matched=bool(not false[j]),
                              area=int(r_area[j])))
    plants = result.pests.plant_records()
    t_idx = 0
    for p in plants:
        if p["hotspot"]:
            feats.append(_feature("Point", [p["x"], p["y"]], kind="true_hotspot", extra=True, plant=p["plant"],
                                  beetles=p["beetles"], found=bool(found[t_idx]), area=int(t_area[t_idx])))
            t_idx += 1
        else:
            feats.append(_feature("Point", [p["x"], p["y"]], kind="lookalike_plant", extra=True,
                                  plant=p["plant"], species=p["species"], beetles=p["beetles"]))
    return _collection(feats, "vinescout-hotspots")


def drone_paths_collection(result: Any) -> dict:
    feats = []
    for r in result.sorties:
        area = result.areas[r.area]
        start = int(area.plan.waypoint_index[r.first_waypoint])
        feats.append(_feature("LineString", _line(area.plan.path[start:]), kind="path", planned=True, drone=r.drone,
                              area=r.area, sortie=r.sortie))
        if len(r.trajectory) > 1:
            feats.append(_feature("LineString", _line(r.trajectory[:, 1:3]), kind="path", planned=False,
                                  drone=r.drone, area=r.area, sortie=r.sortie, end=r.end_reason,
                                  flight_time_s=r.metrics.get("flight_time_s")))
    return _collection(feats, "vinescout-drone-paths")


def _sortie_key(r: Any) -> dict:
    return {"area": r.area, "sortie": r.sortie, "drone": r.drone, "first_waypoint": r.first_waypoint}


def viewer_data(result: Any) -> dict[str, dict]:
    trajectories = {"columns": ["t", "x", "y", "z", "yaw"], "rate_hz": 5.0,
                    "sorties": [{**_sortie_key(r), "end": r.end_reason,
                                 "rows": np.round(r.trajectory, 3).tolist()} for r in result.sorties]}
    events = {"sorties": [{**_sortie_key(r), "events": r.events} for r in result.sorties]}
    maps = {"shape": [40, 40], "dtype": "uint8", "classes": {
        "0": "global_path", "1": "free", "2": "unknown", "3": "safety", "4": "obstacle"},
        "sorties": [{**_sortie_key(r), "maps": [
            {"t": m["t"], "pose": m["pose"], "classes": base64.b64encode(np.ascontiguousarray(m["classes"]).tobytes())
             .decode("ascii"), "shape": list(m["classes"].shape), "route": m["route"].tolist()} for m in r.maps]}
            for r in result.sorties]}
    detections = {"detections": [d for r in result.sorties for d in r.detections],
                  "thumbnails": {k: v for r in result.sorties for k, v in r.thumbnails.items()}}
    return {"trajectories.json": trajectories, "events.json": events, "local_maps.json": maps,
            "detections.json": detections}


def _geo(obj: dict, frame: Any) -> dict:
    if frame is None:
        return obj
    from vinescout.world.geo import geojson_to_lonlat

    return geojson_to_lonlat(obj, frame)


def write_mission(out: str | os.PathLike, result: Any, record: dict) -> list[Path]:
    """Write the folder (see the module docstring); ``record`` is the run's config and provenance."""
    from vinescout.viewer.page import PAGE_NAME
    from vinescout.viz.mission import plot_mission
    from vinescout.world.geo import world_frame

    frame = world_frame(result.world)
    report = {"report": result.report, **record, "schema_version": SCHEMA_VERSION,
              "origin": None if frame is None else frame.to_dict()}
    texts = {
        "report.json": json.dumps(report, indent=2, allow_nan=False),
        "hotspots.geojson": json.dumps(_geo(hotspots_collection(result), frame), allow_nan=False),
        "tractor_route.geojson": json.dumps(_geo(tractor_route_collection(
            result.tractor, [{"hotspot": i} for i in range(len(result.reported_xy))], result.reported_xy), frame),
            allow_nan=False),
        "drone_paths.geojson": json.dumps(_geo(drone_paths_collection(result), frame), allow_nan=False),
        "world.geojson": json.dumps(world_to_geojson(result.world, lonlat=frame is not None), allow_nan=False),
    }
    for name, obj in viewer_data(result).items():
        texts[name] = json.dumps(obj, allow_nan=False)
    fig = plot_mission(result)
    writers = {name: (lambda p, t=text: p.write_text(t + "\n", encoding="utf-8")) for name, text in texts.items()}
    writers["mission.png"] = lambda p: fig.savefig(p, format="png", dpi=110, bbox_inches="tight")
    # the page (index.html) is built from the set after it is written (vinescout.viewer.build_page): the old
    # page goes with the old set, so that a page failing to build never shows the previous mission
    return write_output_set(out, writers, optional=(PAGE_NAME,))
