"""Route tracking: pure pursuit on a world-frame polyline, as the onboard controller does.

The tracker keeps the arc length flown along the current route (monotone, projected
in a short window ahead so a route that passes near itself does not jump), aims at a
carrot ``lookahead`` metres further, and commands the cruise speed toward it, slowing
down for the route's end and while the yaw is far from the direction of travel (the
ToF looks forward, so the drone turns before it moves sideways).
"""

from __future__ import annotations

import math

import numpy as np

from vinescout.geometry import wrap_angle
from vinescout.sim.types import DroneState, VelocityCommand


class RouteTracker:
    def __init__(self, route: np.ndarray, cruise_speed: float, lookahead: float, gain: float = 2.0) -> None:
        r = np.asarray(route, dtype=float)
        self.route = r
        seg = np.linalg.norm(np.diff(r[:, :2], axis=0), axis=1) if len(r) > 1 else np.zeros(0)
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.cum[-1])
        self.progress = 0.0
        self._k = 0  # segment index of ``progress``
        self.cruise = cruise_speed
        self.lookahead = lookahead
        self.gain = gain

    def _point(self, s: float) -> tuple[float, float, float]:
        """(x, y, yaw) at arc length ``s`` (clamped to the route)."""
        r, cum = self.route, self.cum
        if s >= self.length or len(r) == 1:
            return float(r[-1, 0]), float(r[-1, 1]), float(r[-1, 3])
        k = max(0, min(int(np.searchsorted(cum, s, side="right")) - 1, len(r) - 2))
        L = cum[k + 1] - cum[k]
        u = 0.0 if L <= 0 else (s - cum[k]) / L
        return (float(r[k, 0] + u * (r[k + 1, 0] - r[k, 0])), float(r[k, 1] + u * (r[k + 1, 1] - r[k, 1])),
                float(r[k, 3]))

    def _project(self, x: float, y: float, window: float = 1.0) -> None:
        """Advance ``progress`` to the closest route point within ``window`` ahead."""
        r, cum = self.route, self.cum
        if len(r) < 2:
            return
        k0 = self._k
        k1 = int(np.searchsorted(cum, self.progress + window, side="right"))
        k1 = max(k0 + 1, min(k1, len(r) - 1))
        a = r[k0:k1, :2]
        d = r[k0 + 1:k1 + 1, :2] - a
        L2 = np.einsum("ij,ij->i", d, d)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(L2 > 0, ((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / L2, 0.0)
        u = np.clip(u, 0.0, 1.0)
        px, py = a[:, 0] + u * d[:, 0], a[:, 1] + u * d[:, 1]
        j = int(np.argmin((px - x) ** 2 + (py - y) ** 2))
        s = float(cum[k0 + j] + u[j] * math.sqrt(L2[j]))
        if s > self.progress:
            self.progress = s
            self._k = k0 + j

    def done(self, state: DroneState, pos_tol: float = 0.08, yaw_tol: float = 0.15) -> bool:
        """At the route's end, at its final yaw."""
        ex, ey, eyaw = self._point(self.length)
        return (self.length - self.progress <= pos_tol and math.hypot(state.x - ex, state.y - ey) <= pos_tol
                and abs(float(wrap_angle(eyaw - state.yaw))) <= yaw_tol)

    def command(self, state: DroneState) -> VelocityCommand:
        self._project(state.x, state.y)
        cx, cy, cyaw = self._point(self.progress + self.lookahead)
        dx, dy = cx - state.x, cy - state.y
        dist = math.hypot(dx, dy)
        # cruise, then a proportional approach to the end of the route
        speed = min(self.cruise, self.gain * (self.length - self.progress + dist))
        yaw = cyaw
        if dist > 1e-3:
            travel = math.atan2(dy, dx)
            # The route's yaw looks a few steps ahead; where it points far from the way
            # the drone must go now, turn to the direction of travel instead, so the
            # forward-looking ToF sees where the drone moves (and no turn deadlocks).
            if abs(float(wrap_angle(travel - cyaw))) > math.pi / 4:
                yaw = travel
            # move at the speed the current heading allows: sideways slowly, backwards not
            yaw_err = abs(float(wrap_angle(travel - state.yaw)))
            speed *= max(0.0, math.cos(min(yaw_err, math.pi / 2)))
            vx, vy = speed * dx / dist, speed * dy / dist
        else:
            vx = vy = 0.0
        z = float(self.route[min(self._k + 1, len(self.route) - 1), 2])
        return VelocityCommand(vx, vy, z, yaw)
