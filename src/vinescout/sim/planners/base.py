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
import re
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
    ``local_map`` the map the decision was made on, if any (for plots);
    ``speed_limit`` a cap (m/s, >= 0) on the drone's speed until the planner's next
    answer, None for none (a planner that knows where it has not looked can slow down
    for it: ``vinescout.sim.guard``).
    """

    status: PlanStatus
    route: np.ndarray | None = None
    kind: str = ""
    info: dict = field(default_factory=dict)
    local_map: object | None = None
    speed_limit: float | None = None

    def __post_init__(self) -> None:
        v = self.speed_limit
        if v is not None and not (isinstance(v, numbers.Real) and not isinstance(v, bool)
                                  and not math.isnan(v) and v >= 0):
            raise VinescoutError(f"PlanResult: speed_limit must be None or a number >= 0 (m/s), "
                                 f"got {v!r}")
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
    max_accel: float = 2.0  # m/s^2 the drone accelerates and brakes at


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


_SPEC = re.compile(r"\s*([A-Za-z_][\w-]*)\s*(?:\((.*)\))?\s*")
_KEY = re.compile(r"[A-Za-z_]\w*")


def parse_planner(spec: str) -> tuple[str, dict]:
    """``"WM(smooth=true;hold_to_base_s=0.5)"`` -> ``("WM", {"smooth": True, "hold_to_base_s": 0.5})``.

    A planner with constructor options as one word, for the command line and the results
    file: options are ``key=value`` separated by ``;`` (a comma separates planners in a
    list), values ``true``, ``false``, ``none`` or a number. A bare name has no options.
    """
    if not isinstance(spec, str):
        raise VinescoutError(f"a planner is a name such as 'WM' or 'WM(smooth=true)', got {spec!r}")
    m = _SPEC.fullmatch(spec)
    if m is None:
        raise VinescoutError(f"planner {spec!r}: expected NAME or NAME(key=value;...), e.g. 'WM(smooth=true)'")
    name, body = m.group(1), m.group(2)
    options: dict = {}
    for item in ([] if body is None or not body.strip() else body.split(";")):
        key, eq, text = (part.strip() for part in item.partition("="))
        if not eq or not _KEY.fullmatch(key) or not text:
            raise VinescoutError(f"planner {spec!r}: option {item.strip()!r} is not key=value")
        if key in options:
            raise VinescoutError(f"planner {spec!r}: option {key!r} is given twice")
        options[key] = _option_value(spec, key, text)
    return name, options


def _option_value(spec: str, key: str, text: str):
    words = {"true": True, "false": False, "none": None}
    if text.lower() in words:
        return words[text.lower()]
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        raise VinescoutError(f"planner {spec!r}: option {key}={text!r}: expected true, false, none or a number"
                             ) from None


def planner_spec(name: str, options: dict) -> str:
    """The canonical word of a planner and its options (keys sorted): one planner, one
    spelling, so that a results file keys its rows the same whatever the user typed."""
    if not options:
        return name
    def word(v) -> str:
        if isinstance(v, float) and v.is_integer():
            v = int(v)  # 3.0 and 3 are one value to a planner: one spelling, one row key
        return "none" if v is None else ("true" if v is True else "false" if v is False else repr(v))
    return f"{name}(" + ";".join(f"{k}={word(options[k])}" for k in sorted(options)) + ")"


def check_planner(spec: str) -> str:
    """The canonical ``planner_spec`` of ``spec`` once a planner has been made from it: an
    unknown name, option or value is refused here, before any flight, naming the spec."""
    name, options = parse_planner(spec)
    make_planner(name, **options)
    return planner_spec(name, options)


def make_planner(name: str, **options) -> Planner:
    """A fresh planner by registered name (options go to its constructor); ``name`` may
    carry options as ``parse_planner`` reads them (``"WM(smooth=true)"``)."""
    if isinstance(name, str) and "(" in name:
        base, given = parse_planner(name)
        both = sorted(set(given) & set(options))
        if both:
            raise VinescoutError(f"planner {name!r}: option(s) {both} given in the name and as keywords")
        return PLANNERS.make(base, **given, **options)
    return PLANNERS.make(name, **options)


def check_options(planner: str, *, positive: dict | None = None, non_negative: dict | None = None,
                  off_or_non_negative: dict | None = None, counts: dict | None = None,
                  switches: dict | None = None) -> None:
    """Refuse a planner's options outside their range, all problems in one error:
    ``positive`` finite numbers > 0, ``non_negative`` finite numbers >= 0,
    ``off_or_non_negative`` the same or None (the option off), ``counts`` whole numbers >= 0,
    ``switches`` True or False (not 1, not "yes")."""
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
    problems += [f"{k} must be true or false, got {v!r}" for k, v in (switches or {}).items()
                 if not isinstance(v, bool)]
    if problems:
        raise VinescoutError(f"planner {planner!r}: " + "; ".join(problems))
