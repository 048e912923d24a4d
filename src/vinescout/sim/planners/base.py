"""The planner interface of the closed loop, and the registry of planners by name.

A planner sees what a real drone would: its (estimated) pose, the latest ToF frame, the
mission known before take-off (static map, global path, waypoints) and how far along
its current route it is. It answers with a ``PlanResult``: keep flying, fly this new
route, or "no plan". Planners may keep state between calls (memory, recovery).

Adding a planner is one class in one file::

    @register_planner("mine")
    class Mine:
        name = "mine"
        stuck_timeout_s = 20.0
        def reset(self, mission, rng): ...
        def update(self, obs): ...
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol, runtime_checkable

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose
from vinescout.sensing.tof import ToFFrame, ToFSpec
from vinescout.sim.registry import Registry
from vinescout.world.model import DRONE_RADIUS, World


class PlanStatus(str, Enum):
    KEEP = "keep"  # go on with the current route
    NEW = "new"  # fly ``PlanResult.route`` from now on
    NO_PLAN = "no_plan"  # no route found: hold position (the paper's blockage)
    GIVE_UP = "give_up"  # the planner cannot go on: the episode ends


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planner's answer, planner-neutral.

    ``route`` (N, 4) world-frame x, y, z, yaw to fly through in order (with NEW);
    ``kind`` labels it for the event log (``global``, ``detour``, ``random``, ...);
    ``info`` carries planner-specific numbers (A* cost, nodes expanded, ...);
    ``local_map`` the map the decision was made on, if any (for plots).
    """

    status: PlanStatus
    route: np.ndarray | None = None
    kind: str = ""
    info: dict = field(default_factory=dict)
    local_map: object | None = None

    def __post_init__(self) -> None:
        if self.status is PlanStatus.NEW:
            r = np.asarray(self.route, dtype=float) if self.route is not None else None
            if r is None or r.ndim != 2 or r.shape[1] != 4 or len(r) == 0 or not np.isfinite(r).all():
                raise VinescoutError(f"PlanResult(NEW) needs a finite (N, 4) route, got "
                                 f"{None if r is None else r.shape}")


KEEP = PlanResult(PlanStatus.KEEP)


@dataclass(frozen=True, eq=False)
class MissionInfo:
    """What a planner knows before the flight: never the unexpected barrels."""

    static_world: World
    global_path: np.ndarray  # (N, 4) dense coverage path
    waypoints: np.ndarray  # (M, 4) inspection waypoints
    waypoint_index: np.ndarray  # (M,) index of each waypoint in global_path
    tof: ToFSpec
    altitude: float
    reach_radius: float
    battery_s: float
    footprint_radius: float = DRONE_RADIUS  # the drone's half-width with propellers


@dataclass(frozen=True, eq=False)
class Observation:
    """One call's input. ``frame`` is None when the call is not due to a new ToF frame."""

    t: float
    pose: Pose
    frame: ToFFrame | None
    next_waypoint: int  # the waypoint to aim at: the one after the furthest reached (M at the end)
    reached: np.ndarray  # (M,) bool
    route: np.ndarray  # (N, 4) the route being flown
    route_progress: float  # arc length flown along ``route`` (m)
    route_done: bool  # the end of ``route`` has been reached (and its yaw)
    route_along: np.ndarray | None = None  # arc length of each ``route`` vertex (m), if known


@runtime_checkable
class Planner(Protocol):
    """The closed loop's planner contract (see the module docstring)."""

    name: str
    stuck_timeout_s: float | None  # None: never ends as stuck (R wanders until the battery ends)
    # Optional: ``targets_waypoints = False`` for a planner that does not aim at the
    # waypoints (R); the episode then does not end when the last one is passed.

    def reset(self, mission: MissionInfo, rng: np.random.Generator) -> PlanResult: ...

    def update(self, obs: Observation) -> PlanResult: ...


PLANNERS = Registry("planner", tuple(f"vinescout.sim.planners.{m}" for m in
                                     ("blind", "random_walk", "local_astar", "memory", "memory_order", "reactive")))


def register_planner(name: str):
    """Class decorator: make a planner available by ``name`` (CLI and sweeps)."""
    return PLANNERS.register(name)


def planner_names() -> list[str]:
    return PLANNERS.names()


def make_planner(name: str, **options) -> Planner:
    """A fresh planner by registered name (options go to its constructor)."""
    return PLANNERS.make(name, **options)


def check_options(planner: str, *, positive: dict | None = None, non_negative: dict | None = None,
                  off_or_non_negative: dict | None = None, counts: dict | None = None) -> None:
    """Refuse a planner's numeric options outside their range, all problems in one error:
    ``positive`` finite numbers > 0, ``non_negative`` finite numbers >= 0,
    ``off_or_non_negative`` the same or None (the option off), ``counts`` whole numbers >= 0."""
    def real(v) -> bool:
        return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)

    problems = [f"{k} must be a finite number > 0, got {v!r}" for k, v in (positive or {}).items()
                if not (real(v) and v > 0)]
    problems += [f"{k} must be a finite number >= 0, got {v!r}" for k, v in (non_negative or {}).items()
                 if not (real(v) and v >= 0)]
    problems += [f"{k} must be a finite number >= 0 or None, got {v!r}"
                 for k, v in (off_or_non_negative or {}).items() if v is not None and not (real(v) and v >= 0)]
    problems += [f"{k} must be a whole number >= 0, got {v!r}" for k, v in (counts or {}).items()
                 if not (isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= 0)]
    if problems:
        raise VinescoutError(f"planner {planner!r}: " + "; ".join(problems))
