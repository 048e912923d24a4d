"""R, random: straight segments of random heading, as long as the ToF allows (paper Table 5).

Each segment: a heading uniform in [-pi, pi]; the drone turns to it on the spot (its
ToF looks forward), then reads the closest range ``d`` of the planner's zone row in the
next frame and flies a length uniform in [0, min(d, 4 m)] (``d`` less the drone's own
half-width and a tracking margin: the range is measured from its centre), cut where it would
leave the field (the field's bounds are its geofence: outside it the ToF sees nothing
and a random walk would drift away for good). It never targets a waypoint and only ends
with the battery or a collision; a waypoint counts when the drone passes within the
episode's reach radius (30 cm, the paper's rule for R).
"""

from __future__ import annotations

import math

import numpy as np

from vinescout.sensing.tof import ToFSensor
from vinescout.sim.planners.base import KEEP, MissionInfo, Observation, PlanResult, PlanStatus, register_planner


@register_planner("R")
class RandomPlanner:
    name = "R"
    stuck_timeout_s: float | None = None
    targets_waypoints = False

    def __init__(self, max_length: float = 4.0, row: int = 3, margin: float = 0.05) -> None:
        self.max_length = max_length
        self.row = row
        self.margin = margin

    def reset(self, mission: MissionInfo, rng: np.random.Generator) -> PlanResult:
        self.rng = rng
        self.altitude = mission.altitude
        self.bounds = mission.static_world.bounds
        self.body = mission.footprint_radius + self.margin
        self.phase = "turn"
        return self._turn_from(mission.global_path[0, 0], mission.global_path[0, 1])

    def _turn_from(self, x: float, y: float) -> PlanResult:
        self.heading = float(self.rng.uniform(-math.pi, math.pi))
        self.phase = "turn"
        return PlanResult(PlanStatus.NEW, np.array([[x, y, self.altitude, self.heading]]), kind="random_turn",
                          info={"heading": round(self.heading, 4)})

    def _to_fence(self, x: float, y: float, margin: float = 0.1) -> float:
        """Distance along the heading to the field's boundary (less a margin), >= 0."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        x0, y0, x1, y1 = self.bounds
        t = math.inf
        for p, d, lo, hi in ((x, c, x0, x1), (y, s, y0, y1)):
            if d > 1e-12:
                t = min(t, (hi - margin - p) / d)
            elif d < -1e-12:
                t = min(t, (lo + margin - p) / d)
        return max(t, 0.0)

    def update(self, obs: Observation) -> PlanResult:
        if not obs.route_done:
            return KEEP
        if self.phase == "move":
            return self._turn_from(obs.pose.x, obs.pose.y)
        if obs.frame is None:  # turned: wait for a frame looking the new way
            return KEEP
        row = ToFSensor.row(obs.frame, self.row)
        valid = row[np.isfinite(row)]
        d = float(valid.min()) if len(valid) else self.max_length
        x, y = obs.pose.x, obs.pose.y
        free = min(d - self.body, self.max_length, self._to_fence(x, y))
        length = float(self.rng.uniform(0.0, max(free, 0.0)))
        end = (x + length * math.cos(self.heading), y + length * math.sin(self.heading))
        self.phase = "move"
        route = np.array([[x, y, self.altitude, self.heading], [end[0], end[1], self.altitude, self.heading]])
        return PlanResult(PlanStatus.NEW, route, kind="random", info={"length": round(length, 3), "d": round(d, 3)})
