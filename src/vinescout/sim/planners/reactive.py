"""The paper's reactive baseline: navground's human-like behaviour (Guzzi et al., ICRA 2013).

At every ToF frame the heuristic picks, among headings around the direction to the next
waypoint, the one whose free move (up to ``horizon``) ends closest to it, and a speed
that keeps ``eta`` seconds from the first obstacle on that heading. The behaviour is
navground's ``HLBehavior``, fed only with what the sensor measured: each valid zone of
the ToF row the local map uses becomes one line segment, the chord of the zone's 5.625
degree arc at the measured horizontal range. Segments rather than discs because a chord
blocks exactly the headings that cross the zone at that range (a disc must be inflated
or repeated to cover the arc, and every disc radius moves the obstacle nearer than it
was measured), and adjacent zones at the same range join into one wall with no gap.
Zones without a target and invalid zones give nothing, and there is no memory between
frames: what has left the 45 degree view no longer exists for the heuristic. Headings are
searched only within the ToF's field of view (``HLParams.aperture``), so it moves only
where it has measured; when an obstacle fills the view close ahead, every such heading
is blocked and HL commands zero: the drone holds (NO_PLAN) in a local minimum.

The command becomes a two-point route along the commanded velocity, ``eta`` seconds
long: HL's speed rule keeps that end point inside the free distance, and the tracker's
approach gain then flies about the commanded speed until the next frame replaces it.
The route's yaw is the direction of motion, so the forward ToF looks where it goes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose, body_to_world
from vinescout.sensing.tof import ToFFrame, ToFSensor, ToFSpec
from vinescout.sim.planners.base import KEEP, MissionInfo, Observation, PlanResult, PlanStatus, register_planner

NEEDS_NAVGROUND = "planner 'reactive' needs navground (pip install 'vinescout[sim]')"


def navground_core():
    """``navground.core``, or an ImportError that says how to install it."""
    try:
        from navground import core
    except ImportError:
        raise ImportError(NEEDS_NAVGROUND) from None
    return core


@dataclass(frozen=True)
class HLParams:
    """HLBehavior settings (SI units).

    ``radius`` is the drone's footprint and ``safety_margin`` the clearance it keeps on
    top of it; ``horizon`` defaults to the ToF's range, beyond which nothing is known.
    ``aperture`` (rad, each side of the current heading) bounds the headings considered;
    it defaults to the ToF's half field of view, as HL picks its heading within the
    agent's field of vision: a heading outside it would be taken as free only because it
    was never measured. ``tau`` = 0 turns off HL's own velocity smoothing, since the
    loop's tracker and backend already limit acceleration.
    """

    radius: float = 0.065
    safety_margin: float = 0.15
    horizon: float | None = None
    aperture: float | None = None
    eta: float = 0.5
    tau: float = 0.0
    speed: float = 1.0
    resolution: int = 101

    def __post_init__(self) -> None:
        for name in ("radius", "safety_margin", "tau"):
            if not getattr(self, name) >= 0:
                raise VinescoutError(f"HLParams: {name} must be >= 0, got {getattr(self, name)}")
        if not (self.speed > 0 and self.eta > 0 and self.resolution >= 3):
            raise VinescoutError(f"HLParams: speed and eta must be > 0 and resolution >= 3, got {self}")
        if self.horizon is not None and not self.horizon > 0:
            raise VinescoutError(f"HLParams: horizon must be > 0, got {self.horizon}")
        if self.aperture is not None and not 0 < self.aperture <= math.pi:
            raise VinescoutError(f"HLParams: aperture must be in (0, pi], got {self.aperture}")


def make_behavior(params: HLParams = HLParams(), tof: ToFSpec = ToFSpec()):
    """A configured ``HLBehavior`` on omnidirectional kinematics (a multirotor is holonomic)."""
    core = navground_core()
    b = core.behaviors.HLBehavior(core.kinematics.OmnidirectionalKinematics(params.speed), params.radius)
    b.horizon = params.horizon if params.horizon is not None else tof.max_range
    b.safety_margin = params.safety_margin
    b.aperture = params.aperture if params.aperture is not None else math.radians(tof.fov_deg) / 2.0
    b.eta = params.eta
    b.tau = params.tau
    b.resolution = params.resolution
    b.optimal_speed = params.speed
    return b


def zone_segments(ranges: np.ndarray, pose: Pose, tof: ToFSpec = ToFSpec(), row: int = 3) -> np.ndarray:
    """World-frame chords (K, 2, 2) of the zone arcs that measured a target.

    ``ranges`` is one ToF row of slant ranges as ``ToFSensor.row`` gives it (NaN invalid,
    ``inf`` no target: both skipped). Each valid zone j gives the segment between the
    points at the measured horizontal range on its two edge azimuths, from the sensor's
    mounting point, so both ends lie exactly where the zone's return may be.
    """
    r = np.asarray(ranges, dtype=float).reshape(-1)
    if r.shape != (tof.n_zones,):
        raise VinescoutError(f"zone_segments: need {tof.n_zones} ranges, got shape {np.shape(ranges)}")
    valid = np.isfinite(r)
    rh = r[valid] * math.cos(float(tof.zone_elevations()[row]))
    az = tof.zone_azimuths()[valid]
    half = math.radians(tof.zone_width_deg) / 2.0
    origin = body_to_world(pose, np.array([tof.mount_x, 0.0]))
    ends = np.stack([pose.yaw + az + half, pose.yaw + az - half], axis=1)  # (K, 2) left, right
    return origin + rh[:, None, None] * np.stack([np.cos(ends), np.sin(ends)], axis=-1)


def frame_segments(frame: ToFFrame, pose: Pose, tof: ToFSpec = ToFSpec(), row: int = 3) -> np.ndarray:
    """``zone_segments`` of a frame's row, seen from ``pose`` (the planner's estimate)."""
    return zone_segments(ToFSensor.row(frame, row), pose, tof, row)


def hl_velocity(behavior, position: np.ndarray, yaw: float, target: np.ndarray, segments: np.ndarray,
                dt: float) -> np.ndarray:
    """HL's commanded world velocity (2,) toward ``target`` among ``segments`` (K, 2, 2),
    for a decision that holds ``dt`` seconds."""
    core = navground_core()
    behavior.position = np.asarray(position, dtype=float)
    behavior.orientation = float(yaw)
    behavior.target = core.Target.Point(np.asarray(target, dtype=float))
    behavior.environment_state.line_obstacles = [core.LineSegment(s[0], s[1]) for s in segments]
    behavior.environment_state.static_obstacles = []
    # navground answers in the agent's frame unless asked otherwise
    return np.asarray(behavior.compute_cmd(dt, core.Frame.absolute).velocity, dtype=float)


@register_planner("reactive")
class ReactivePlanner:
    """The reactive baseline in the loop: one HL decision per ToF frame, no memory."""

    name = "reactive"
    stuck_timeout_s: float | None = 20.0

    def __init__(self, params: HLParams = HLParams(), row: int = 3, min_speed: float = 0.02) -> None:
        navground_core()
        self.params = params
        self.row = row
        self.min_speed = min_speed

    def reset(self, mission: MissionInfo, rng: np.random.Generator) -> PlanResult:
        self.mission = mission
        self.behavior = make_behavior(self.params, mission.tof)
        # like every planner it starts on the global path; the first frame, due at once, replaces it
        return PlanResult(PlanStatus.NEW, mission.global_path, kind="global")

    def _route(self, pose: Pose, v: np.ndarray) -> np.ndarray:
        """Two points along ``v`` for ``eta`` seconds, the yaw along the motion."""
        z, yaw = self.mission.altitude, math.atan2(v[1], v[0])
        end = np.array([pose.x, pose.y]) + v * self.params.eta
        return np.array([[pose.x, pose.y, z, yaw], [end[0], end[1], z, yaw]])

    def update(self, obs: Observation) -> PlanResult:
        if obs.frame is None:
            return KEEP
        wp = self.mission.waypoints
        target = wp[min(obs.next_waypoint, len(wp) - 1), :2]
        seg = frame_segments(obs.frame, obs.pose, self.mission.tof, self.row)
        v = hl_velocity(self.behavior, np.array([obs.pose.x, obs.pose.y]), obs.pose.yaw, target, seg,
                        self.mission.tof.frame_period)
        speed = float(np.hypot(*v))
        info = {"speed": round(speed, 3), "segments": int(len(seg))}
        if speed < self.min_speed:
            return PlanResult(PlanStatus.NO_PLAN, kind="blocked", info=info)
        info["heading"] = round(math.atan2(v[1], v[0]), 4)
        return PlanResult(PlanStatus.NEW, self._route(obs.pose, v), kind="reactive", info=info)
