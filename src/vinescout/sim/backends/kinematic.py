"""Kinematic backend (default): a point mass with acceleration and yaw-rate limits.

The velocity follows the command with a bounded acceleration, the yaw turns toward its
setpoint at a bounded rate, the altitude is held. Collisions are exact: the drone's
footprint (a disc of the Crazyflie's size) against the true rows, posts and barrels.
The ToF frame comes from the project's VL53L5CX model (``sensing.tof``).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import shapely

from vinescout.geometry import Pose, wrap_angle
from vinescout.sensing.tof import RayScene, ToFFrame, ToFSensor, ToFSpec
from vinescout.sim.backends.base import register_backend
from vinescout.sim.types import DroneState, EpisodeConfig, VelocityCommand
from vinescout.world.model import World

_PI = math.pi
_TWO_PI = 2 * math.pi


def _wrap(a: float) -> float:
    """``geometry.wrap_angle`` of one float (Python's float % rounds as numpy's)."""
    return (a + _PI) % _TWO_PI - _PI


class FootprintChecker:
    """Whether a disc of radius ``r`` at (x, y) touches any obstacle, and which one.

    Posts and barrels are exact circles (centre distance against the summed radii);
    canopies are polygons, tested against their union grown by ``r`` and prepared once
    (when first needed), so a test is one point-in-polygon query plus one distance check
    per nearby circle.

    A bucket grid (``bucket`` metres) says, per bucket, which circles' reach discs and
    which rows' bounding boxes grown by ``r`` overlap it (padded by a margin far above
    rounding; the grown union lies inside those boxes): a point is only tested against
    those, circles in index order. Far from every row, as in an aisle, there is no
    polygon query at all. The answer is that of testing everything (``_hit_all``).
    """

    def __init__(self, world: World, radius: float, bucket: float = 0.5) -> None:
        self.radius = radius
        circles = [*world.posts, *world.barrels]
        self._labels = [f"post {i}" for i in range(len(world.posts))] + [f"barrel {i}" for i in range(len(world.barrels))]
        self._cx = np.array([c.x for c in circles], dtype=float)
        self._cy = np.array([c.y for c in circles], dtype=float)
        self._cr2 = (np.array([c.radius for c in circles], dtype=float) + radius) ** 2
        rows = [r.footprint for r in world.rows]
        self._rows = rows
        xs = [*(c.x for c in circles), *(v for g in rows if not g.is_empty for v in g.bounds[0::2])]
        ys = [*(c.y for c in circles), *(v for g in rows if not g.is_empty for v in g.bounds[1::2])]
        extent = max(max(xs) - min(xs), max(ys) - min(ys)) if xs else 0.0
        self._index(max(bucket, extent / 2048))  # at most ~2048^2 buckets over a large field

    def _index(self, h: float) -> None:
        """Buckets ``(floor(x / h), floor(y / h))``: circles as a dict of index-ordered
        candidate tuples, rows as a flag per bucket over the rows' grown bounding box."""
        self._h = h

        def pad(r: float) -> float:  # a reach, with room for rounding
            return r * (1.0 + 1e-6) + 1e-9

        def span(lo: float, hi: float) -> range:  # the bucket indices over [lo, hi]
            return range(math.floor(lo / h), math.floor(hi / h) + 1)

        cells: dict[tuple[int, int], list[int]] = {}
        cx, cy, cr2 = self._cx.tolist(), self._cy.tolist(), self._cr2.tolist()
        for k in range(len(cx)):
            r = pad(math.sqrt(cr2[k]))
            for i in span(cx[k] - r, cx[k] + r):
                for j in span(cy[k] - r, cy[k] + r):
                    cells.setdefault((i, j), []).append(k)
        self._circles = {key: tuple((k, cx[k], cy[k], cr2[k]) for k in ks) for key, ks in cells.items()}
        boxes = [g.bounds for g in self._rows if not g.is_empty]
        self._row_box = None
        if boxes:
            r = pad(self.radius)
            b = np.array(boxes, dtype=float) + np.array([-r, -r, r, r])
            i0, j0 = math.floor(b[:, 0].min() / h), math.floor(b[:, 1].min() / h)
            i1, j1 = math.floor(b[:, 2].max() / h), math.floor(b[:, 3].max() / h)
            near = np.zeros((i1 - i0 + 1, j1 - j0 + 1), dtype=bool)
            for x0, y0, x1, y1 in b.tolist():
                a, c = span(x0, x1), span(y0, y1)
                near[a.start - i0:a.stop - i0, c.start - j0:c.stop - j0] = True
            self._row_box = (i0, j0, near.shape[0], near.shape[1])
            self._near = near.ravel().tobytes()

    def hit(self, x: float, y: float) -> str | None:
        if not (math.isfinite(x) and math.isfinite(y)):
            return self._hit_all(x, y)
        i, j = math.floor(x / self._h), math.floor(y / self._h)
        circles = self._circles.get((i, j))
        if circles is not None:
            for k, cx, cy, cr2 in circles:  # ascending index: the first hit, as argmax
                dx, dy = cx - x, cy - y
                if dx * dx + dy * dy <= cr2:
                    return self._labels[k]
        if self._row_box is not None:
            i0, j0, ni, nj = self._row_box
            i, j = i - i0, j - j0
            if 0 <= i < ni and 0 <= j < nj and self._near[i * nj + j]:
                return self._hit_rows(x, y)
        return None

    @functools.cached_property
    def _grown(self) -> shapely.Geometry | None:
        """The canopies grown by the radius, one prepared geometry (made on first use: a
        drone that never comes near a row never needs it)."""
        if not self._rows:
            return None
        grown = shapely.union_all([g.buffer(self.radius, quad_segs=16) for g in self._rows])
        shapely.prepare(grown)
        return grown

    def _hit_rows(self, x: float, y: float) -> str | None:
        if self._grown is not None and shapely.intersects_xy(self._grown, x, y):
            p = shapely.Point(x, y)
            d = [g.distance(p) for g in self._rows]
            return f"row {int(np.argmin(d))}"
        return None

    def _hit_all(self, x: float, y: float) -> str | None:
        """Every obstacle tested (the definition the buckets shortcut)."""
        if len(self._cx):
            inside = (self._cx - x) ** 2 + (self._cy - y) ** 2 <= self._cr2
            if inside.any():
                return self._labels[int(np.argmax(inside))]
        return self._hit_rows(x, y)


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
        dyaw = _wrap(cmd.yaw - s.yaw)
        rmax = c.max_yaw_rate * dt
        dyaw = max(-rmax, min(rmax, dyaw))
        self.state = DroneState(
            s.t + dt, s.x + 0.5 * (s.vx + vx) * dt, s.y + 0.5 * (s.vy + vy) * dt, cmd.z,
            _wrap(s.yaw + dyaw), vx, vy, 0.0, dyaw / dt,
        )
        return self.state

    def scan(self) -> ToFFrame:
        return self.sensor.scan(self.scene, self.state.pose)

    def collision(self) -> str | None:
        return self.checker.hit(self.state.x, self.state.y)
