"""W and S: the paper's local routing in the loop (A* on the 4x4 m body-frame ToF map).

At every ToF frame the 4th zone row is back-projected into a fresh local map (no
memory, as in the paper) with the global path ahead marked. If an obstacle cell lies on
the route being flown, A* (metric W or S) plans from the drone to the next waypoint
projected into the map, and the drone flies that detour; when the detour ends, it
rejoins the global path at its closest point between the last and the next waypoint.
"No route" holds the drone in place and retries at the next frame. The paper's W and S fly
A*'s cells as they are; ``smooth=True`` (an option of every local planner) flies them
string-pulled.

``flow=True`` (every local planner, off) flies a detour and its rejoin as one route: the
detour's cells, then the global path on from the vertex ahead of the detour's end. The
tracker slows to a stop at the end of whatever route it flies, and the rejoin route starts
from standing: in Env 3 at 10 % barrels string-pulled, guarded WM spent ~10 s of its 360 s
braking into detour ends. The rule "an obstacle on the route being flown -> replan" then
also watches the path beyond the detour, so the drone replans at most frames near barrels.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vinescout.geometry import polyline_window
from vinescout.planning.costs import METRIC_W, CostScheme
from vinescout.planning.local import path_blocked, replan
from vinescout.sensing.localmap import LocalMap, LocalMapSpec, local_map_from_frame
from vinescout.sim.planners.base import (KEEP, MissionInfo, Observation, PlanResult, PlanStatus, check_options,
                                         register_planner)


class LocalAStarPlanner:
    """Local routing with one metric; subclasses fix the name and metric."""

    name = "local"
    metric = "W"
    stuck_timeout_s: float | None = 20.0

    def __init__(self, scheme: CostScheme = METRIC_W, map_spec: LocalMapSpec = LocalMapSpec(),
                 window_m: float = 12.0, *, smooth: bool = False, flow: bool = False) -> None:
        check_options(self.name, switches={"smooth": smooth, "flow": flow})
        self.smooth = smooth  # fly string-pulled detours (planning.smoothing), not the grid's steps
        self.flow = flow  # a detour goes on into the route it rejoins, not to a stop at its end
        self.scheme = scheme
        self.map_spec = map_spec
        self.window_m = window_m

    def reset(self, mission: MissionInfo, rng: np.random.Generator) -> PlanResult:
        self.mission = mission
        self.mode = "global"
        return PlanResult(PlanStatus.NEW, mission.global_path, kind="global")

    # -- pieces a subclass may change -------------------------------------------------------

    def _path_span(self, next_wp: int) -> tuple[int, int]:
        """Global-path index range from the last reached to a little past the next waypoint."""
        wi = self.mission.waypoint_index
        last = len(wi) - 1
        lo = int(wi[max(min(next_wp, last) - 1, 0)])
        hi = int(wi[min(next_wp + 1, last)])
        return lo, hi

    def local_map(self, obs: Observation) -> LocalMap:
        lo, hi = self._path_span(obs.next_waypoint)
        frame = dataclasses.replace(obs.frame, pose=obs.pose)  # the planner works on its estimate
        return local_map_from_frame(frame, self.mission.global_path[lo:hi + 1], spec=self.map_spec,
                                    tof=self.mission.tof)

    def _nearest_on_span(self, obs: Observation, xy: np.ndarray) -> int:
        """Index of the global path's vertex nearest ``xy`` between the last and the next waypoint."""
        lo, hi = self._path_span(obs.next_waypoint)
        return lo + int(np.argmin(((self.mission.global_path[lo:hi + 1, :2] - xy) ** 2).sum(axis=1)))

    def _rejoin(self, obs: Observation) -> PlanResult:
        """Back onto the global path at its closest point between last and next waypoint."""
        gp = self.mission.global_path
        j = self._nearest_on_span(obs, obs.pose.xy)
        here = np.array([[obs.pose.x, obs.pose.y, gp[j, 2], gp[j, 3]]])
        self.mode = "global"
        return PlanResult(PlanStatus.NEW, np.vstack([here, gp[j:]]), kind="rejoin", info={"path_index": j})

    def _onward(self, obs: Observation, end: np.ndarray) -> np.ndarray:
        """The route a detour ending at ``end`` rejoins (``flow``): the global path on from
        its vertex nearest ``end`` between the last and the next waypoint, or from the
        vertex after it where ``end`` lies past that one, so the route does not fold back."""
        gp = self.mission.global_path
        j = self._nearest_on_span(obs, end)
        if j + 1 < len(gp) and (np.hypot(*(gp[j, :2] - end)) < 1e-6
                                or float(np.dot(gp[j + 1, :2] - gp[j, :2], end - gp[j, :2])) > 0.0):
            j += 1
        return gp[j:]

    def _detour(self, obs: Observation, lm: LocalMap) -> PlanResult:
        wp = self.mission.waypoints
        return self._plan_to(obs, lm, wp[min(obs.next_waypoint, len(wp) - 1), :2])

    def _plan_to(self, obs: Observation, lm: LocalMap, target: np.ndarray, **info) -> PlanResult:
        """A* from the drone to ``target`` (world xy) projected into the local map."""
        p = replan(lm, target, metric=self.metric, scheme=self.scheme, altitude=self.mission.altitude,
                   smooth=self.smooth)
        if p is None:
            self.mode = "hold"
            return PlanResult(PlanStatus.NO_PLAN, kind="no_route", local_map=lm)
        self.mode = "detour"
        route = np.vstack([p.waypoints, self._onward(obs, p.waypoints[-1, :2])]) if self.flow else p.waypoints
        return PlanResult(PlanStatus.NEW, route, kind="detour", local_map=lm,
                          info={"metric": p.metric, "cost": round(p.cost, 3), "expanded": p.expanded,
                                "cells": int(len(p.cells)), **info})

    # -- the loop's entry point -------------------------------------------------------------

    def update(self, obs: Observation) -> PlanResult:
        if obs.frame is None:
            return self._between_frames(obs)
        return self._navigate(obs, self.local_map(obs))

    def _between_frames(self, obs: Observation) -> PlanResult:
        """No new frame: rejoin the global path when a detour has been flown."""
        if obs.route_done and self.mode == "detour":
            return self._rejoin(obs)
        return KEEP

    def _navigate(self, obs: Observation, lm: LocalMap) -> PlanResult:
        """The paper's rule on a fresh map: replan when an obstacle lies on the route."""
        if self.mode == "hold":
            return self._detour(obs, lm)
        if obs.route_done and self.mode == "detour":
            return self._rejoin(obs)
        ahead = polyline_window(obs.route, obs.route_progress, self.window_m, obs.route_along)
        # from where the drone is onto the route: off the route (after a turn, a gust, a
        # grazing pass) pure pursuit flies that line, not the route's own cells
        here = np.array([[obs.pose.x, obs.pose.y, *ahead[0, 2:]]])
        if path_blocked(lm, np.vstack([here, ahead])):
            return self._detour(obs, lm)
        return PlanResult(PlanStatus.KEEP, local_map=lm)


@register_planner("W")
class WeightedPlanner(LocalAStarPlanner):
    name = "W"
    metric = "W"


@register_planner("S")
class ShortestPlanner(LocalAStarPlanner):
    name = "S"
    metric = "S"
