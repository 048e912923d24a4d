"""Route tracking: pure pursuit on a world-frame polyline, as the onboard controller does.

The tracker keeps the arc length flown along the current route (monotone, projected
in a short window ahead so a route that passes near itself does not jump), aims at a
carrot ``lookahead`` metres further, and commands the cruise speed toward it, slowing
down for the route's end and while the yaw is far from the direction of travel (the
ToF looks forward, so the drone turns before it moves sideways: ``heading_speed_factor``),
and never above the planner's cap (``speed_cap``, from ``PlanResult.speed_limit``; at 0
the drone brakes where it is and turns to the route's yaw).

It runs at the control rate on a window of a few segments, where numpy's per-call
overhead would cost more than the arithmetic itself: the closest point of the window and
the carrot are compiled loops (``vinescout._kernels.project_window`` and ``point_at``),
the rest plain float arithmetic. The operations are those of the array version
(``(x - a) . d / |d|^2`` clipped to [0, 1], the first closest segment, the insertion
point of ``searchsorted``, ...), so the commands are the same to the last bit.
"""

from __future__ import annotations

import math

import numpy as np

from vinescout.grid import _kernels
from vinescout.sensing.tof import ToFSpec
from vinescout.sim.types import DroneState, VelocityCommand

_PI = math.pi
_TWO_PI = 2 * math.pi


def _wrap(a: float) -> float:
    """``geometry.wrap_angle`` for one float: to [-pi, pi) (Python's float % rounds as numpy's)."""
    return (a + _PI) % _TWO_PI - _PI


CORNER_SPAN = 0.3
"""Metres between the three route points whose turn sets the corner speed; two spans
(0.6 m) cover the braking distance from 1 m/s at 2 m/s^2 plus the carrot."""
CORNER_FLOOR = 0.25
"""Fraction of the cruise speed kept through the sharpest turn."""


def corner_speed(p0: tuple, p1: tuple, p2: tuple, cruise: float) -> float:
    """Speed cap for the turn p0 -> p1 -> p2 ahead: ``cruise`` times the cosine of the turn
    angle (not below ``CORNER_FLOOR``). A point mass that must turn 90 deg at 1 m/s with
    2 m/s^2 swings ~0.25 m wide of the route, enough to touch a barrel the route clears
    by 0.16 m; slowing first keeps it on the route, as a multirotor's planner does."""
    ax, ay = p1[0] - p0[0], p1[1] - p0[1]
    bx, by = p2[0] - p1[0], p2[1] - p1[1]
    na, nb = math.hypot(ax, ay), math.hypot(bx, by)
    if na < 1e-6 or nb < 1e-6:
        return cruise
    c = (ax * bx + ay * by) / (na * nb)
    return cruise * max(CORNER_FLOOR, c)


def turn_speed(point, progress: float, cruise: float) -> float:
    """``corner_speed`` of the route's turn over the next two ``CORNER_SPAN``s."""
    return corner_speed(point(progress), point(progress + CORNER_SPAN), point(progress + 2 * CORNER_SPAN), cruise)


def carrot(point, progress: float, lookahead: float, length: float, x: float, y: float) -> tuple:
    """(x, y, yaw, passed) of the pursuit point ``lookahead`` along the route from
    ``progress``; where the route folds back (a spike to a waypoint) so that it lies on the
    drone, further on. ``passed`` is the arc length of the last route point found on the
    drone (``progress`` if none): the part of the route the drone has flown even though the
    closest-point projection, which sees the fold's two legs as one, has not moved past it."""
    ahead = lookahead
    passed = progress
    cx, cy, cyaw = point(progress + ahead)
    while math.hypot(cx - x, cy - y) < 0.5 * lookahead and progress + ahead < length:
        passed = progress + ahead
        ahead += lookahead
        cx, cy, cyaw = point(progress + ahead)
    return cx, cy, cyaw, passed


BLIND_STOP = math.radians(60.0)
"""Angle between the heading and the direction of travel at which the drone stops moving
and only turns. A closed-loop sweep (Env 1-3 at 10 % barrels, 10 layouts each, WM) chose
it: with the speed falling as the cosine of that angle (moving sideways at 0.7 of cruise
at 45 deg) the drone slid around row ends and barrel flanks it could not see and hit 6
barrels in 30 flights; stopping at 75 deg, 2; at 60 deg, none."""


def heading_speed_factor(yaw_err: float, seen_half_angle: float, stop: float = BLIND_STOP) -> float:
    """Fraction of the speed allowed when the direction of travel is ``yaw_err`` rad off
    the heading: 1 while it lies in the ToF's field of view (``seen_half_angle``, half
    the horizontal field), falling linearly to 0 at ``stop``, 0 beyond. Moving where the
    sensor does not look is moving into space that no frame has checked."""
    if yaw_err <= seen_half_angle:
        return 1.0
    if yaw_err >= stop:
        return 0.0
    return (stop - yaw_err) / (stop - seen_half_angle)


class RouteTracker:
    def __init__(self, route: np.ndarray, cruise_speed: float, lookahead: float, gain: float = 2.0,
                 seen_half_angle: float = math.radians(ToFSpec.fov_deg) / 2.0) -> None:
        r = np.asarray(route, dtype=float)
        self.route = r
        d = np.diff(r[:, :2], axis=0) if len(r) > 1 else np.zeros((0, 2))
        seg = np.linalg.norm(d, axis=1) if len(r) > 1 else np.zeros(0)
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.cum[-1])
        self.progress = 0.0
        self.speed_cap = math.inf  # the planner's cap (``PlanResult.speed_limit``)
        self._k = 0  # segment index of ``progress``
        self.cruise = cruise_speed
        self.lookahead = lookahead
        self.gain = gain
        self.seen_half_angle = seen_half_angle  # half the ToF's horizontal field of view
        # for the compiled per-step work: the route, and per segment its start,
        # direction and squared length
        self._n = len(r)
        self._r = np.ascontiguousarray(r)
        self._seg = np.empty((len(d), 5))
        self._seg[:, :2] = r[:-1, :2]
        self._seg[:, 2:4] = d
        self._seg[:, 4] = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
        self._end = (float(r[-1, 0]), float(r[-1, 1]), float(r[-1, 3])) if len(r) else None

    def _point(self, s: float) -> tuple[float, float, float]:
        """(x, y, yaw) at arc length ``s`` (clamped to the route)."""
        if s >= self.length or self._n == 1:
            return self._end
        return _kernels().point_at(self._r, self.cum, s)

    def _project(self, x: float, y: float, window: float = 1.0) -> None:
        """Advance ``progress`` to the closest route point within ``window`` ahead."""
        if self._n < 2:
            return
        s, j = _kernels().project_window(self._seg, self.cum, self._k, self.progress, window, x, y)
        if s > self.progress:
            self.progress = s
            self._k = j

    def done(self, state: DroneState, pos_tol: float = 0.08, yaw_tol: float = 0.15) -> bool:
        """At the route's end, at its final yaw."""
        ex, ey, eyaw = self._end
        return (self.length - self.progress <= pos_tol and math.hypot(state.x - ex, state.y - ey) <= pos_tol
                and abs(_wrap(eyaw - state.yaw)) <= yaw_tol)

    def command(self, state: DroneState) -> VelocityCommand:
        x, y = state.x, state.y
        self._project(x, y)
        cx, cy, cyaw, passed = carrot(self._point, self.progress, self.lookahead, self.length, x, y)
        if passed > self.progress:
            # past a fold: without this the carrot flips between the spike's tip and the
            # leg after it as the drone creeps, and the yaw (hence the speed) flips with it
            self.progress = passed
            self._k = max(0, min(int(np.searchsorted(self.cum, passed, side="right")) - 1, self._n - 2))
        dx, dy = cx - x, cy - y
        dist = math.hypot(dx, dy)
        # cruise, then a proportional approach to the end of the route, slower into turns
        speed = min(self.cruise, self.speed_cap, self.gain * (self.length - self.progress + dist))
        speed = min(speed, turn_speed(self._point, self.progress, self.cruise))
        yaw = cyaw
        if self.speed_cap <= 0.0:
            # told to stop: brake where it is and take the route's yaw, not the direction
            # of the few centimetres to the route (which would turn the sensor at random)
            vx = vy = 0.0
        elif dist > 1e-3:
            travel = math.atan2(dy, dx)
            # The route's yaw looks a few steps ahead; where it points far from the way
            # the drone must go now, turn to the direction of travel instead, so the
            # forward-looking ToF sees where the drone moves (and no turn deadlocks).
            if abs(_wrap(travel - cyaw)) > math.pi / 4:
                yaw = travel
            # move at the speed the current heading allows: where the ToF looks, at
            # speed; sideways slowly; backwards not
            yaw_err = abs(_wrap(travel - state.yaw))
            speed *= heading_speed_factor(yaw_err, self.seen_half_angle)
            vx, vy = speed * dx / dist, speed * dy / dist
        else:
            vx = vy = 0.0
        z = float(self.route[min(self._k + 1, self._n - 1), 2])
        return VelocityCommand(vx, vy, z, yaw)
