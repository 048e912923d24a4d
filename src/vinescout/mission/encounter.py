"""One obstacle encounter, end to end on plain data: the drone is on its coverage path a
short way before a barrel that blocks it; one ToF frame is simulated, back-projected into
the local map, and the local planner replans with metrics W and S.

This is what the closed simulation loop does at every frame, frozen at one instant so it
can be inspected and plotted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from vinescout.geometry import Pose
from vinescout.planning.astar import effective_branching_factor
from vinescout.planning.coverage import CoveragePlan
from vinescout.planning.local import LocalPlan, path_blocked, replan
from vinescout.sensing.localmap import LocalMap, local_map_from_frame
from vinescout.sensing.tof import RayScene, ToFFrame, ToFSensor, ToFSpec
from vinescout.world.model import World


@dataclass(frozen=True)
class Encounter:
    pose: Pose
    frame: ToFFrame
    local_map: LocalMap
    target_xy: np.ndarray
    blocked: bool
    plans: dict[str, LocalPlan | None]
    path_index: int

    def summary(self) -> dict:
        out: dict = {
            "pose": {"x": round(self.pose.x, 3), "y": round(self.pose.y, 3), "yaw": round(self.pose.yaw, 4)},
            "path_blocked": self.blocked,
            "row4_ranges_m": [None if not np.isfinite(r) else round(float(r), 3) for r in ToFSensor.row(self.frame)],
        }
        for metric, p in self.plans.items():
            out[metric] = None if p is None else {
                "cost": round(p.cost, 3),
                "cells": int(len(p.cells)),
                "expanded": p.expanded,
                "effective_branching_factor": round(effective_branching_factor(p.expanded, len(p.cells) - 1), 4),
                "destination": list(p.destination),
            }
        return out


def first_blocking_barrel(world: World, plan: CoveragePlan) -> int | None:
    """Index in ``plan.path`` of the first point inside a barrel footprint, or None."""
    if not world.barrels:
        return None
    barrels = shapely.union_all([b.footprint for b in world.barrels])
    inside = shapely.contains_xy(barrels, plan.path[:, 0], plan.path[:, 1])
    hits = np.flatnonzero(inside)
    return int(hits[0]) if len(hits) else None


def encounter(
    world: World,
    plan: CoveragePlan,
    path_index: int,
    standoff: float = 1.5,
    tof: ToFSpec = ToFSpec(),
    rng: np.random.Generator | None = None,
    metrics: tuple[str, ...] = ("W", "S"),
) -> Encounter:
    """The drone ``standoff`` metres (along the path) before ``plan.path[path_index]``."""
    xy = plan.path[:, :2]
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    i = int(np.searchsorted(along, along[path_index] - standoff))
    i = min(max(i, 0), len(xy) - 1)
    x, y, z, yaw = plan.path[i]
    pose = Pose(float(x), float(y), float(z), float(yaw))
    frame = ToFSensor(tof, rng).scan(RayScene.from_world(world), pose)
    ahead = plan.path[i:]
    local = local_map_from_frame(frame, ahead, tof=tof)
    later = np.flatnonzero(plan.waypoint_index > path_index)
    target = plan.waypoints[later[0], :2] if len(later) else plan.path[-1, :2]
    plans = {m: replan(local, target, metric=m) for m in metrics}
    return Encounter(pose, frame, local, target, path_blocked(local, ahead), plans, i)


def encounter_global_cells(enc: Encounter, plan: CoveragePlan) -> np.ndarray:
    """The coverage path ahead, in local-map cells ordered along the path (for plots)."""
    body_cells = enc.local_map.from_world(plan.path[enc.path_index :, :2])
    inside = enc.local_map.grid.contains(body_cells)
    stop = len(inside) if inside.all() else int(np.argmin(inside))
    return body_cells[:stop]
