"""Closed-loop flight simulation: episode loop, drone backends, planners by name."""

from vinescout.sim.backends.base import BACKENDS, DroneBackend, make_backend, register_backend
from vinescout.sim.episode import run_episode
from vinescout.sim.planners.base import (
    PLANNERS,
    MissionInfo,
    Observation,
    Planner,
    PlanResult,
    PlanStatus,
    check_planner,
    make_planner,
    parse_planner,
    planner_names,
    register_planner,
)
from vinescout.sim.types import DroneState, EndReason, EpisodeConfig, EpisodeResult, Event, VelocityCommand

__all__ = [
    "BACKENDS", "DroneBackend", "make_backend", "register_backend", "run_episode",
    "PLANNERS", "MissionInfo", "Observation", "Planner", "PlanResult", "PlanStatus", "check_planner", "make_planner",
    "parse_planner", "planner_names", "register_planner",
    "DroneState", "EndReason", "EpisodeConfig", "EpisodeResult", "Event", "VelocityCommand",
]
