"""Plain data of the closed loop: drone state, commands, events, episode config and result.

Everything here is a frozen value; the episode loop (``sim.episode``) is the only place
that advances time.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from enum import Enum

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose
from vinescout.world.model import DRONE_RADIUS


@dataclass(frozen=True)
class DroneState:
    """True state of the drone at time ``t``: position (m), yaw (rad), velocity (m/s)."""

    t: float
    x: float
    y: float
    z: float
    yaw: float
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    yaw_rate: float = 0.0

    @property
    def pose(self) -> Pose:
        return Pose(self.x, self.y, self.z, self.yaw)

    @property
    def speed(self) -> float:
        return math.hypot(self.vx, self.vy)


@dataclass(frozen=True)
class VelocityCommand:
    """What the tracker asks of a backend: horizontal velocity, altitude and yaw setpoints.

    Velocity is the common ground of a point-mass model and a cascaded multirotor
    controller (velocity -> attitude -> moments), so both backends take the same command.
    """

    vx: float
    vy: float
    z: float
    yaw: float


class EndReason(str, Enum):
    """Why an episode stopped (the end rule)."""

    COMPLETE = "complete"  # every waypoint reached
    PATH_END = "path_end"  # the last waypoint reached, some on the way missed
    COLLISION = "collision"  # the footprint touched a row, post or barrel
    STUCK = "stuck"  # no new waypoint for the planner's stuck timeout (beyond its recovery)
    BATTERY = "battery"  # the whole battery was flown
    GEOFENCE = "geofence"  # the drone left the field (by more than the geofence margin)
    GAVE_UP = "gave_up"  # the planner declared it cannot go on
    ERROR = "error"  # the planner or backend raised


WAYPOINTS_AHEAD = 2
"""Waypoints after the target that also count when the drone comes within reach of them
(``sim.episode``): one missed on the way does not stop the count, but a later one that a
closed tour passes near its start does not count early. A planner that skips a waypoint
it cannot reach stays within this window."""


@dataclass(frozen=True)
class Event:
    """Something that happened at time ``t`` at (x, y): a frame, a replan, a collision, ..."""

    t: float
    kind: str
    x: float
    y: float
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"t": round(self.t, 4), "kind": self.kind, "x": round(self.x, 4), "y": round(self.y, 4), **self.info}


EVENT_KINDS = ("waypoint", "replan", "no_plan", "collision", "stuck", "geofence", "give_up", "end")


MAX_CONTROL_HZ = 1000.0
"""Highest control rate accepted (the Crazyflie's controller runs at 500 Hz-1 kHz)."""
MAX_EPISODE_STEPS = 5_000_000
"""Most control steps one episode may take (a day of flight at 50 Hz is 4.3 million); each
step keeps a trajectory row, so this bounds an episode's memory (~1 GB)."""
MAX_CRUISE_SPEED = 10.0
"""Fastest cruise accepted, m/s: a Crazyflie-class drone flies a few m/s at most."""


LATER_FIELDS = {"pose_noise_tau_s": 0.0}
"""``EpisodeConfig`` fields added after results files were written, with their defaults."""


@dataclass(frozen=True)
class EpisodeConfig:
    """The rules of one closed-loop flight (defaults: the paper's setting, see README).

    Reached: a waypoint counts once the drone's centre comes within ``reach_radius`` of it
    (the paper's 30 cm for R; the same rule for every planner). Navigating planners aim at
    the waypoint after the furthest one reached, and a waypoint counts for them if it is
    that target or one of the two after it (a waypoint passed at more than the radius
    stays missed; a closed tour does not end at its start); for R, in any order. Stuck: no new waypoint for the planner's stuck
    timeout. End: the last waypoint, a collision, stuck, leaving the field by more than
    ``geofence_margin``, or ``battery_s``. Local maps are kept every
    ``record_maps_every_s`` (for animations) and, with ``record_replan_maps``, at every
    replan (what a mission viewer shows). Pose: the planner flies on an estimate off by
    ``pose_noise_xy`` m and ``pose_noise_yaw`` rad (standard deviations), drawn afresh at
    every estimate or, with ``pose_noise_tau_s`` > 0, drifting with that correlation time
    (``vinescout.sim.pose_error``).
    """

    control_hz: float = 50.0
    max_replan_hz: float = 50.0
    cruise_speed: float = 1.0
    max_accel: float = 2.0
    max_yaw_rate: float = math.radians(200.0)
    lookahead: float = 0.2
    reach_radius: float = 0.3
    battery_s: float = 360.0
    exploring_s: float = 300.0
    footprint_radius: float = DRONE_RADIUS
    pose_noise_xy: float = 0.0
    pose_noise_yaw: float = 0.0
    pose_noise_tau_s: float = 0.0
    tof_noise: bool = True
    geofence_margin: float = 1.0
    path_window_m: float = 12.0
    record_maps_every_s: float | None = None
    record_replan_maps: bool = False

    def __post_init__(self) -> None:
        problems = []
        for name in ("control_hz", "max_replan_hz", "cruise_speed", "max_accel", "max_yaw_rate", "lookahead",
                     "reach_radius", "battery_s", "exploring_s", "footprint_radius", "path_window_m",
                     "geofence_margin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                problems.append(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("pose_noise_xy", "pose_noise_yaw", "pose_noise_tau_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                problems.append(f"{name} must be a finite number >= 0, got {v!r}")
        if not problems and self.pose_noise_tau_s > 0 and self.pose_noise_xy == 0 and self.pose_noise_yaw == 0:
            problems.append(f"pose_noise_tau_s ({self.pose_noise_tau_s:g} s) is the correlation time of a pose "
                            "error, but there is none: set pose_noise_xy or pose_noise_yaw too")
        r = self.record_maps_every_s
        if r is not None and not (math.isfinite(r) and r > 0):
            problems.append(f"record_maps_every_s must be > 0 or None, got {r!r}")
        if self.battery_s > 24 * 3600:
            problems.append(f"battery_s must be at most 86400 s (one day of flight), got {self.battery_s}")
        if not problems:
            if self.control_hz > MAX_CONTROL_HZ:
                problems.append(f"control_hz must be at most {MAX_CONTROL_HZ:g} Hz (the Crazyflie's own control "
                                f"loop rate), got {self.control_hz:g}")
            elif self.battery_s * self.control_hz > MAX_EPISODE_STEPS:
                problems.append(f"battery_s x control_hz = {self.battery_s * self.control_hz:,.0f} control steps, "
                                f"more than MAX_EPISODE_STEPS ({MAX_EPISODE_STEPS:,}; "
                                "vinescout.sim.types.MAX_EPISODE_STEPS): lower one of them")
            if self.max_replan_hz > self.control_hz:
                problems.append(f"max_replan_hz ({self.max_replan_hz:g}) must not exceed control_hz "
                                f"({self.control_hz:g}): the loop asks the planner at most once per control step")
            if self.cruise_speed > MAX_CRUISE_SPEED:
                problems.append(f"cruise_speed must be at most {MAX_CRUISE_SPEED:g} m/s (beyond a nano-drone's "
                                f"reach; m/s, not km/h), got {self.cruise_speed:g}")
        if problems:
            raise VinescoutError("EpisodeConfig: " + "; ".join(problems))

    @property
    def dt(self) -> float:
        return 1.0 / self.control_hz

    def to_dict(self) -> dict:
        return asdict(self)

    def identity(self) -> dict:
        """``to_dict()`` less the fields added after results files were written, where they
        hold their defaults (``LATER_FIELDS``): what a results file's config hash is made
        of, so that a file written before them still resumes."""
        d = self.to_dict()
        for name, default in LATER_FIELDS.items():
            if d.get(name) == default:
                del d[name]
        return d


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """One flown episode: trajectory, events, per-waypoint reach times and metrics.

    ``trajectory`` is (T, 6): t, x, y, z, yaw, speed at the control rate. ``reached_t``
    holds the time each waypoint was first reached (NaN if never).
    """

    planner: str
    backend: str
    seed: int
    trajectory: np.ndarray
    events: tuple[Event, ...]
    waypoints: np.ndarray
    reached_t: np.ndarray
    end_reason: EndReason
    replans: int
    no_plans: int
    frames: int
    config: EpisodeConfig
    collision_with: str | None = None
    error: str | None = None
    maps: tuple = ()
    timings_s: dict = field(default_factory=dict)

    @property
    def waypoints_total(self) -> int:
        return int(len(self.waypoints))

    @property
    def waypoints_reached(self) -> int:
        return int(np.isfinite(self.reached_t).sum())

    @property
    def waypoints_reached_exploring(self) -> int:
        """Reached within the exploring share of the battery (paper: 5 of 6 min)."""
        return int((self.reached_t <= self.config.exploring_s).sum())

    @property
    def flight_time_s(self) -> float:
        return float(self.trajectory[-1, 0]) if len(self.trajectory) else 0.0

    @property
    def collided(self) -> bool:
        return self.end_reason is EndReason.COLLISION

    @property
    def blocked(self) -> bool:
        return self.end_reason is EndReason.STUCK

    @property
    def distance_m(self) -> float:
        xy = self.trajectory[:, 1:3]
        return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0

    def metrics(self) -> dict:
        return {
            "planner": self.planner,
            "backend": self.backend,
            "seed": self.seed,
            "waypoints_total": self.waypoints_total,
            "waypoints_reached": self.waypoints_reached,
            "waypoints_reached_pct": round(100.0 * self.waypoints_reached / max(1, self.waypoints_total), 2),
            "waypoints_reached_exploring": self.waypoints_reached_exploring,
            "collided": self.collided,
            "collision_with": self.collision_with,
            "blocked": self.blocked,
            "end_reason": self.end_reason.value,
            "flight_time_s": round(self.flight_time_s, 3),
            "distance_m": round(self.distance_m, 3),
            "replans": self.replans,
            "no_plans": self.no_plans,
            "frames": self.frames,
            "error": self.error,
        }
