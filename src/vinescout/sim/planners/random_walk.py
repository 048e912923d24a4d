"""R, random: straight segments of random heading, as long as the ToF allows (paper Table 5).

Each segment: a heading uniform in [-pi, pi]; the drone turns to it on the spot (its
ToF looks forward), then reads the closest range ``d`` of the planner's zone row in the
next frame and flies a length uniform in [0, min(d, 4 m)]. It never targets a
waypoint and only ends with the battery or a collision; a waypoint counts when the
drone passes within the episode's reach radius (30 cm, the paper's rule for R).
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

    def __init__(self, max_length: float = 4.0, row: int = 3) -> None:
        self.max_length = max_length
        self.row = row

    def reset(self, mission: MissionInfo, rng: np.random.Generator) -> PlanResult:
        self.rng = rng
        self.altitude = mission.altitude
        self.phase = "turn"
        return self._turn_from(mission.global_path[0, 0], mission.global_path[0, 1])

    def _turn_from(self, x: float, y: float) -> PlanResult:
        self.heading = float(self.rng.uniform(-math.pi, math.pi))
        self.phase = "turn"
        return PlanResult(PlanStatus.NEW, np.array([[x, y, self.altitude, self.heading]]), kind="random_turn",
                          info={"heading": round(self.heading, 4)})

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
        length = float(self.rng.uniform(0.0, min(d, self.max_length)))
        x, y = obs.pose.x, obs.pose.y
        end = (x + length * math.cos(self.heading), y + length * math.sin(self.heading))
        self.phase = "move"
        route = np.array([[x, y, self.altitude, self.heading], [end[0], end[1], self.altitude, self.heading]])
        return PlanResult(PlanStatus.NEW, route, kind="random", info={"length": round(length, 3), "d": round(d, 3)})
