"""One obstacle encounter, end to end on plain data: the drone is on its coverage path a
short way before a barrel that blocks it; one ToF frame is simulated, back-projected into
the local map, and the local planner replans with metrics W and S.

The drone gets there by flying the closed loop (``vinescout.sim``); the encounter is that
loop frozen at one frame, so it can be inspected and plotted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose, arc_lengths
from vinescout.planning.astar import effective_branching_factor
from vinescout.planning.coverage import CoveragePlan
from vinescout.planning.local import LocalPlan, path_blocked, replan
from vinescout.sensing.localmap import LocalMap, local_map_from_frame
from vinescout.sensing.tof import ToFFrame, ToFSensor, ToFSpec
from vinescout.sim.episode import run_episode
from vinescout.sim.planners.base import KEEP, MissionInfo, Observation, PlanResult, PlanStatus
from vinescout.sim.types import EpisodeConfig
from vinescout.world.model import World


@dataclass(frozen=True, eq=False)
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


class _Approach:
    """Flies the coverage path blind until the drone is ``standoff`` metres (along the
    path) before ``path_index``, then stops the episode at that frame."""

    name = "approach"
    stuck_timeout_s = 60.0

    def __init__(self, along_stop: float) -> None:
        self.along_stop = along_stop
        self.captured: Observation | None = None

    def reset(self, mission: MissionInfo, rng: np.random.Generator) -> PlanResult:
        self.along = arc_lengths(mission.global_path)
        return PlanResult(PlanStatus.NEW, mission.global_path, kind="global")

    def update(self, obs: Observation) -> PlanResult:
        if obs.frame is not None and obs.route_progress >= self.along_stop:
            self.captured = obs
            return PlanResult(PlanStatus.GIVE_UP, kind="captured")
        return KEEP


def encounter(
    world: World,
    plan: CoveragePlan,
    path_index: int,
    standoff: float = 1.5,
    *,
    seed: int = 0,
    tof: ToFSpec = ToFSpec(),
    metrics: tuple[str, ...] = ("W", "S"),
    config: EpisodeConfig = EpisodeConfig(),
) -> Encounter:
    """The drone ``standoff`` metres (along the path) before ``plan.path[path_index]``.

    It gets there by flying the closed loop (``sim.run_episode``): the frame is the first
    15 Hz ToF frame taken at or past that point, with the seed's sensor noise; the local
    map and the detours of each metric are what W and S would compute from it.
    """
    if not (isinstance(standoff, (int, float)) and math.isfinite(standoff) and standoff > 0):
        raise VinescoutError(f"standoff must be a finite distance > 0 m, got {standoff!r}")
    along = arc_lengths(plan.path)
    if not 0 <= path_index < len(along):
        raise VinescoutError(f"path_index {path_index} is outside the path (0..{len(along) - 1})")
    stop = along[path_index] - standoff
    if stop < 0:
        raise VinescoutError(f"standoff {standoff:g} m is more than the {along[path_index]:.2f} m flown before "
                         "the obstacle; choose a smaller standoff")
    probe = _Approach(stop)
    res = run_episode(world, plan, probe, seed=seed, tof=tof, config=config)
    if probe.captured is None:
        raise VinescoutError(f"the drone did not reach {standoff:g} m before the obstacle (the flight ended: "
                         f"{res.end_reason.value}" + (f", {res.collision_with}" if res.collision_with else "")
                         + "); choose a larger standoff")
    obs = probe.captured
    frame = obs.frame
    i = int(np.searchsorted(along, obs.route_progress))
    i = min(max(i, 0), len(along) - 1)
    ahead = plan.path[i:]
    local = local_map_from_frame(frame, ahead, tof=tof)
    later = np.flatnonzero(plan.waypoint_index > path_index)
    target = plan.waypoints[later[0], :2] if len(later) else plan.path[-1, :2]
    plans = {m: replan(local, target, metric=m) for m in metrics}
    return Encounter(frame.pose, frame, local, target, path_blocked(local, ahead), plans, i)


def encounter_global_cells(enc: Encounter, plan: CoveragePlan) -> np.ndarray:
    """The coverage path ahead, in local-map cells ordered along the path (for plots)."""
    body_cells = enc.local_map.from_world(plan.path[enc.path_index :, :2])
    inside = enc.local_map.grid.contains(body_cells)
    stop = len(inside) if inside.all() else int(np.argmin(inside))
    return body_cells[:stop]
