"""B, blind: follows the pre-planned path and ignores the ToF (paper Table 5)."""

from __future__ import annotations

import numpy as np

from vinescout.sim.planners.base import KEEP, MissionInfo, Observation, PlanResult, PlanStatus, register_planner


@register_planner("B")
class BlindPlanner:
    name = "B"
    stuck_timeout_s: float | None = 20.0

    def __init__(self, stuck_timeout_s: float | None = 20.0) -> None:
        self.stuck_timeout_s = stuck_timeout_s

    def reset(self, mission: MissionInfo, rng: np.random.Generator) -> PlanResult:
        return PlanResult(PlanStatus.NEW, mission.global_path, kind="global")

    def update(self, obs: Observation) -> PlanResult:
        return KEEP
