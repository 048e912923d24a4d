"""Kinematic backend (default): a point mass with acceleration and yaw-rate limits.

The velocity follows the command with a bounded acceleration, the yaw turns toward its
setpoint at a bounded rate, the altitude is held. Collisions are exact: the drone's
footprint (a disc of the Crazyflie's size) against the true rows, posts and barrels.
The ToF frame comes from the project's VL53L5CX model (``sensing.tof``).
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from vinescout.geometry import Pose, wrap_angle
from vinescout.sensing.tof import RayScene, ToFFrame, ToFSensor, ToFSpec
from vinescout.sim.backends.base import register_backend
from vinescout.sim.types import DroneState, EpisodeConfig, VelocityCommand
from vinescout.world.model import World


class FootprintChecker:
    """Whether a disc of radius ``r`` at (x, y) touches any obstacle, and which one.

    Posts and barrels are exact circles (centre distance against the summed radii);
    canopies are polygons, tested against their union grown by ``r`` and prepared once,
    so a test is one point-in-polygon query plus one vectorised distance check.
    """

    def __init__(self, world: World, radius: float) -> None:
        self.radius = radius
        circles = [*world.posts, *world.barrels]
        self._labels = [f"post {i}" for i in range(len(world.posts))] + [f"barrel {i}" for i in range(len(world.barrels))]
        self._cx = np.array([c.x for c in circles], dtype=float)
        self._cy = np.array([c.y for c in circles], dtype=float)
        self._cr2 = (np.array([c.radius for c in circles], dtype=float) + radius) ** 2
        rows = [r.footprint for r in world.rows]
        self._rows = rows
        self._grown = shapely.union_all([g.buffer(radius, quad_segs=16) for g in rows]) if rows else None
        if self._grown is not None:
            shapely.prepare(self._grown)

    def hit(self, x: float, y: float) -> str | None:
        if len(self._cx):
            inside = (self._cx - x) ** 2 + (self._cy - y) ** 2 <= self._cr2
            if inside.any():
                return self._labels[int(np.argmax(inside))]
        if self._grown is not None and shapely.intersects_xy(self._grown, x, y):
            p = shapely.Point(x, y)
            d = [g.distance(p) for g in self._rows]
            return f"row {int(np.argmin(d))}"
        return None


@register_backend("kinematic")
class KinematicBackend:
    name = "kinematic"

    def reset(self, world: World, pose: Pose, config: EpisodeConfig, tof: ToFSpec,
              rng: np.random.Generator) -> DroneState:
        self.config = config
        self.scene = RayScene.from_world(world)
        self.sensor = ToFSensor(tof, rng if config.tof_noise else None)
        self.checker = FootprintChecker(world, config.footprint_radius)
        self.state = DroneState(0.0, pose.x, pose.y, pose.z, float(wrap_angle(pose.yaw)))
        return self.state

    def step(self, cmd: VelocityCommand, dt: float) -> DroneState:
        s, c = self.state, self.config
        dvx, dvy = cmd.vx - s.vx, cmd.vy - s.vy
        dv = math.hypot(dvx, dvy)
        amax = c.max_accel * dt
        if dv > amax:
            dvx, dvy = dvx * amax / dv, dvy * amax / dv
        vx, vy = s.vx + dvx, s.vy + dvy
        dyaw = float(wrap_angle(cmd.yaw - s.yaw))
        rmax = c.max_yaw_rate * dt
        dyaw = max(-rmax, min(rmax, dyaw))
        self.state = DroneState(
            s.t + dt, s.x + 0.5 * (s.vx + vx) * dt, s.y + 0.5 * (s.vy + vy) * dt, cmd.z,
            float(wrap_angle(s.yaw + dyaw)), vx, vy, 0.0, dyaw / dt,
        )
        return self.state

    def scan(self) -> ToFFrame:
        return self.sensor.scan(self.scene, self.state.pose)

    def collision(self) -> str | None:
        return self.checker.hit(self.state.x, self.state.y)
