"""WM: W with a world-frame memory, stuck recovery and a base-station replan (beyond the paper).

The paper's W forgets everything between frames, so an obstacle wider than the 45 deg
field of view is only ever seen in part: close to a barrel the ToF sees a sliver of it
and A* routes around the sliver into the barrel's unseen flank, and noisy frames make
the detour flip sides. The paper names the remedies and leaves them open; WM adds them:

* memory: every frame's obstacle and free cells are accumulated in a world-frame grid
  (0.1 m cells, clamped log-odds) and projected into each new local map, together with
  the static map known before the flight (rows, posts). A zone that reads what the static
  map predicts adds no obstacle (a row seen at a grazing angle would otherwise paint its
  whole cone's arc in front of the canopy); only near ranges (<= 1.5 m) add obstacles.
  Global-path cells count as cheap only where they have been seen free, so a detour does
  not rejoin the path through unseen space.
* stuck recovery (the paper's proposal): no progress toward the next waypoint for
  ``stuck_after_s`` -> turn to a random heading and step forward into free space.
* base-station replan: still stuck after ``recoveries`` tries -> A* on the global map
  (static map + everything measured so far, never the true barrels) from the drone to
  the next waypoint; the drone flies that route with the same local checks. The map is
  planned on with obstacles grown by a cell, for the drone's width; where that closes
  every way, without the growth. Cells the drone has flown through are free in it
  whatever the measurements say: the growth (and a conservative hit) must not wall off
  a gap the drone has already passed.
* skip: still stuck after the base station's tries (the waypoint lies inside an
  unexpected obstacle, or behind one with no way round) -> aim at the next waypoint
  instead of ending the flight; the skipped one stays missed and the replan says so.

Two options trade the paper's rules for time, off by default (WM's Table 5 and mission
numbers are made with them off; WMO turns them on): ``hold_to_base_s``, a drone the
local A* leaves without a route for that long asks the base station at once instead of
waiting out the stuck rule and its random recoveries (the global map holds everything
the local one does, and more); ``base_scheme``, the base station's cell costs
(``BASE_STATION_COSTS``: distance first; by default the local map's, W).

``smooth`` (off, as in W) flies every detour and base-station route string-pulled
(``planning.smoothing``): straight where the line of sight keeps the route's cell classes
and its distance to measured obstacles, not in the grid's 45 deg steps, each of which
the tracker slows down for (W's metric, a fixed cost per cell entered, favours
diagonals). In Env 3 at 10 % it took WM from 73 % to 85 % of the waypoints on seeds 0-4
but not over 20 layouts (67 % both), where it won on 12 layouts (by 2-27) and lost on 5,
one of them by a collision: a shortcut through a 0.2 m slot between a row and a barrel
whose flank had not been measured (seed 9; docs/results/table5_env3_10pct_20seeds_smooth.md,
``--planners "WM(smooth=true),WMO(smooth=true)"``). Off until a shortcut also keeps off
space the ToF has not seen.

``guard`` (off) is that: the drone flies only as fast as it can stop within the
corridor it has checked (``vinescout.sim.guard``). The cells its footprint, grown by
5 cm, sweeps along the route over the next metre must have been seen, flown, looked at
(``WorldMemory.look``) or be on the static map, and the bare footprint must not meet a
cell measured occupied. Short of an unknown cell it stops and turns to look at it (once
per cell, ``look`` in the events); short of an occupied one it brakes, and the stuck
rule and the base station find the way round. With ``smooth`` in Env 3 at 10 % over 20
layouts it took WM to 78 % on seeds 0-4 and 69 % over the 20 (from 73 / 67 %), WMO
to 84 / 77 % (from 79 / 73 %), with no collision in the 40 episodes where
``smooth`` alone had two (docs/results/table5_env3_10pct_20seeds_guard.md,
``--planners "WM(smooth=true;guard=true),WMO(smooth=true;guard=true)"``). That is on
an exact pose: with 3 cm of pose noise, over 10 layouts, WM hit a barrel once and WMO
twice, where WM and WMO without the options hit none
(docs/results/table5_env3_10pct_noise3cm.md; the corridor and the memory sit where the
estimate puts them); with that error drifting over 1 s, three and four times
(docs/results/table5_env3_10pct_noise3cm_drift1s.md). Off by default, so that WM's and WMO's published numbers stay
those of the rules as the paper states them.

``flow`` (off; every local planner, ``sim.planners.local_astar``) flies a detour on into
the route it rejoins; on a base-station route, into that route (``_onward``). With
``smooth`` and ``guard`` in Env 3 at 10 % over 20 layouts it took WM to 80 % on seeds
0-4 and 74 % over the 20, WMO to 93 / 86 %, with no collision in the 40 episodes
(docs/results/table5_env3_10pct_20seeds_flow.md). Off, because with a 3 cm pose error it
hits a barrel the plain and the guarded WMO pass (``vinescout fly --env env3 --barrels 10
--seed 2 --pose-noise 0.03 --planner "WMO(flow=true)"``): not braking at detour ends, the
drone carries its speed into a route that turns sharply away from a barrel just ahead,
and the guard checks the route as drawn, not the line the drone's momentum follows.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.geometry import arc_lengths, body_to_world, lookahead_yaw, world_to_body, wrap_angle
from vinescout.grid import CellClass, GridSpec, polyline_mask, safety_ring
from vinescout.planning.astar import astar
from vinescout.planning.costs import CostScheme, cell_costs
from vinescout.planning.smoothing import obstacle_clearance, shortcut_path
from vinescout.sensing.localmap import LocalMap, build_local_map, local_map_from_frame
from vinescout.sensing.tof import RayScene, ToFSensor
from vinescout.sim.planners.base import (MissionInfo, Observation, PlanResult, PlanStatus, check_options,
                                         register_planner)
from vinescout.sim.guard import corridor_speed
from vinescout.sim.planners.local_astar import LocalAStarPlanner
from vinescout.sim.types import WAYPOINTS_AHEAD
from vinescout.world.raster import rasterize

BASE_STATION_COSTS = CostScheme(global_path=0.0, free=0.0, unknown=0.3, safety=3.0)
"""Cell costs of the base station's A* on the world grid, on top of each step's length.
There, unlike in the 4x4 m local map, unseen space is mostly an aisle between rows the
static map holds, open unless a barrel stands in it: a route pays 30 % more per metre
through it than through space seen free, not about 2x as with W's costs, which sent the drone on
~80 m ways round through aisles flown before (Env 3 at 10 %). Next to an obstacle a
metre costs 4x, so routes keep off barrels where the aisle allows."""


GUARD_MARGIN_M = 0.05
"""``guard``: the footprint's growth for the corridor and the braking distance's margin."""
GUARD_HORIZON_M = 1.0
"""``guard``: how far along the route the corridor is checked (braking from 1 m/s at
2 m/s^2 takes 0.25 m)."""
LOOK_BELOW_MPS = 0.5
"""``guard``: a cap below this (the first unknown cell within ~11 cm, 6 cm beyond the
margin) stops the drone to turn toward the cell, if it has not looked at it before. At
0.25 m/s (~7 cm) string-pulled WM still slid along the unseen flank of a barrel beside
it at 0.45 m/s into contact (Env 3 at 10 %, seeds 4 and 9)."""
LOOK_YAW_TOL = 0.15
"""``guard``: a look is done within this many rad of facing the cell (the tracker's own yaw tolerance)."""
LOOK_TIMEOUT_S = 2.0
"""``guard``: a look is given up after this long (a half turn at 200 deg/s takes ~1 s)."""
LOOK_REACH_M = 1.0
"""``guard``: how far a frame's cones count as looked at (``WorldMemory.look``)."""


class WorldMemory:
    """A world-frame occupancy grid in log-odds, updated from every local map.

    Hits come from the cells a measured range's arc crosses (no accuracy band: the band
    would be painted again at every distance and grow into a wall as the drone comes
    closer), misses from the cells seen free in front of a return. Each local cell is
    written to the world cell under its centre; a world cell one frame both hits and sees
    free counts as hit. The usual clamped log-odds update lets a cell that a noisy range
    marked once be cleared by the frames that see through it, and keeps a surface seen
    many times.
    """

    def __init__(self, bounds: tuple[float, float, float, float], cell: float = 0.1, margin: float = 4.0,
                 hit: float = 0.85, miss: float = 0.4, clamp: float = 4.0) -> None:
        x0, y0, x1, y1 = bounds
        self.grid = GridSpec.covering(x0 - margin, y0 - margin, x1 + margin, y1 + margin, cell)
        self.logodds = np.zeros(self.grid.shape, dtype=np.float32)
        self.seen = np.zeros(self.grid.shape, dtype=bool)
        self.flown = np.zeros(self.grid.shape, dtype=bool)  # cells the drone's centre has been in
        self._last_visit: np.ndarray | None = None
        # cells a frame's cone covered in front of its return, near the drone (``look``)
        self.looked = np.zeros(self.grid.shape, dtype=bool)
        self.hit, self.miss, self.clamp = hit, miss, clamp
        self._offsets: dict = {}
        self._cones: dict = {}

    def _flat(self, xy: np.ndarray) -> np.ndarray:
        """Flat indices of the distinct grid cells under the points (off-grid ones dropped)."""
        rc = self.grid.to_cell(xy).reshape(-1, 2)
        rc = rc[self.grid.contains(rc)]
        return np.unique(rc[:, 0] * self.grid.shape[1] + rc[:, 1])

    def _body_points(self, lm: LocalMap) -> np.ndarray:
        """Body-frame centres (n*n, 2) of the map's cells (kept per map geometry)."""
        key = (lm.grid.origin, lm.grid.shape, lm.grid.cell)
        if key not in self._offsets:
            n_r, n_c = lm.grid.shape
            rr, cc = np.meshgrid(np.arange(n_r), np.arange(n_c), indexing="ij")
            self._offsets[key] = lm.grid.to_metric(np.stack([rr.ravel(), cc.ravel()], axis=1))
        return self._offsets[key]

    def update(self, lm: LocalMap, obstacle: np.ndarray, free: np.ndarray) -> None:
        # cell index sets, not full-grid masks: a frame touches ~1600 of ~10^5 cells
        centres = self._body_points(lm)
        hit = self._flat(body_to_world(lm.pose, centres[obstacle.ravel()]))
        miss = self._flat(body_to_world(lm.pose, centres[free.ravel()]))
        miss = miss[~np.isin(miss, hit, assume_unique=True)]
        lo = self.logodds.reshape(-1)
        lo[hit] = np.minimum(lo[hit] + self.hit, self.clamp)
        lo[miss] = np.maximum(lo[miss] - self.miss, -self.clamp)
        seen = self.seen.reshape(-1)
        seen[hit] = True
        seen[miss] = True

    def look(self, lm: LocalMap, ranges: np.ndarray, fov: float, reach: float) -> None:
        """Mark the cells within ``reach`` that one zone row's cones (``ranges``, left to
        right over ``fov`` rad, NaN for invalid zones) covered in front of their returns.
        Wider than ``seen``: it holds the accuracy band in front of a return and the returns
        the static map explains, which the occupancy update leaves out; what is there is
        the surface measured, not something unseen."""
        n = len(ranges)
        key = (lm.grid.origin, lm.grid.shape, lm.grid.cell, fov, reach, n)
        if key not in self._cones:
            c = self._body_points(lm)
            dist = np.hypot(c[:, 0], c[:, 1])
            zone = np.floor((fov / 2 - np.arctan2(c[:, 1], c[:, 0])) / (fov / n)).astype(np.int64)
            inside = np.flatnonzero((c[:, 0] > 0) & (dist <= reach) & (zone >= 0) & (zone < n))
            self._cones[key] = (inside, zone[inside], dist[inside])
        idx, zone, dist = self._cones[key]
        r = np.asarray(ranges, dtype=float)[zone]
        front = ~np.isnan(r) & (dist <= np.nan_to_num(r, nan=0.0, posinf=np.inf))
        flat = self._flat(body_to_world(lm.pose, self._body_points(lm)[idx[front]]))
        self.looked.reshape(-1)[flat] = True

    def visit(self, xy: np.ndarray) -> None:
        """Mark the cell under the drone (and the straight line from the last mark)."""
        xy = np.asarray(xy, dtype=float)
        last = self._last_visit
        pts = xy[None] if last is None else last + np.linspace(0.0, 1.0, 5)[:, None] * (xy - last)
        rc = self.grid.to_cell(pts)
        rc = rc[self.grid.contains(rc)]
        self.flown[rc[:, 0], rc[:, 1]] = True
        self._last_visit = xy.copy()

    def obstacle_mask(self) -> np.ndarray:
        return self.logodds > 0

    def free_mask(self) -> np.ndarray:
        return self.seen & (self.logodds < 0)

    def _cells_under(self, lm: LocalMap) -> tuple[np.ndarray, np.ndarray]:
        """Grid cells under the local map's cell centres and which are on the grid (the
        last map's, kept: one frame samples several layers at one pose)."""
        key = (lm.pose, lm.grid.origin, lm.grid.shape, lm.grid.cell)
        if getattr(self, "_under_key", None) != key:
            centres = self._body_points(lm)
            rc = self.grid.to_cell(body_to_world(lm.pose, centres))
            self._under = (rc, self.grid.contains(rc))
            self._under_key = key
        return self._under

    def sample(self, lm: LocalMap, world_mask: np.ndarray) -> np.ndarray:
        """``world_mask`` (on this memory's grid) at the centres of the local map's cells."""
        rc, ok = self._cells_under(lm)
        out = np.zeros(len(rc), dtype=world_mask.dtype)
        out[ok] = world_mask[rc[ok, 0], rc[ok, 1]]
        return out.reshape(lm.grid.shape)

    def sample_obstacle(self, lm: LocalMap) -> np.ndarray:
        """``sample(lm, obstacle_mask())`` without thresholding the whole grid."""
        return self.sample(lm, self.logodds) > 0

    def sample_free(self, lm: LocalMap) -> np.ndarray:
        """``sample(lm, free_mask())`` without thresholding the whole grid."""
        return self.sample(lm, self.seen) & (self.sample(lm, self.logodds) < 0)


@register_planner("WM")
class MemoryPlanner(LocalAStarPlanner):
    name = "WM"
    metric = "W"
    stuck_timeout_s: float | None = None  # its own recovery decides: GIVE_UP when beyond it

    def __init__(self, *, stuck_after_s: float = 6.0, recoveries: int = 2, step_m: float = 0.8,
                 global_replans: int = 6, hit_range: float = 1.5, subgoal_m: float = 3.0,
                 base_scheme: CostScheme | None = None, hold_to_base_s: float | None = None,
                 smooth: bool = False, guard: bool = False, **kwargs) -> None:
        check_options(self.name, positive={"stuck_after_s": stuck_after_s, "step_m": step_m,
                                           "hit_range": hit_range, "subgoal_m": subgoal_m},
                      off_or_non_negative={"hold_to_base_s": hold_to_base_s},
                      counts={"recoveries": recoveries, "global_replans": global_replans}, switches={"guard": guard})
        if base_scheme is not None and not isinstance(base_scheme, CostScheme):
            raise VinescoutError(f"planner {self.name!r}: base_scheme must be a CostScheme or None, "
                                 f"got {type(base_scheme).__name__}")
        super().__init__(smooth=smooth, **kwargs)
        self.base_scheme = self.scheme if base_scheme is None else base_scheme
        self.hold_to_base_s = hold_to_base_s
        self.stuck_after_s = stuck_after_s
        self.recoveries = recoveries
        self.step_m = step_m
        self.global_replans = global_replans
        self.hit_range = hit_range
        self.subgoal_m = subgoal_m
        self.guard = guard
        self._arc_spec = dataclasses.replace(self.map_spec, band_scale=0.0)

    def reset(self, mission: MissionInfo, rng: np.random.Generator) -> PlanResult:
        self.rng = rng
        self.memory = WorldMemory(mission.static_world.bounds, self.map_spec.cell)
        # the static map known before the flight; outside the field is out of bounds
        g = self.memory.grid
        static = rasterize(mission.static_world, g, include_barrels=False)
        x0, y0, x1, y1 = mission.static_world.bounds
        cx, cy = g.to_metric(np.stack(np.meshgrid(np.arange(g.shape[0]), np.arange(g.shape[1]), indexing="ij"),
                                      axis=-1)).transpose(2, 0, 1)
        self.static = static | (cx < x0) | (cx > x1) | (cy < y0) | (cy > y1)
        # what the ToF would read of the static map alone, to tell its returns from new ones
        self._static_scene = RayScene.from_world(mission.static_world)
        self._static_sensor = ToFSensor(mission.tof, None)
        self._reset_progress(0.0, math.inf, -1)
        self.tries = 0
        self.global_tries = 0
        self.recovery_phase: str | None = None
        self.base_route: np.ndarray | None = None
        self.base_along = np.zeros(0)
        self.skip_to = 0  # the first waypoint not given up on (the events say which were)
        self.hold_since: float | None = None
        self.resume: tuple[np.ndarray, str] | None = None  # the route a look interrupted, and its mode
        self.looks: set[tuple[int, int]] = set()  # the cells looked at (each once)
        self.look_t = 0.0  # when the current look began
        return super().reset(mission, rng)

    # -- progress and stuck ---------------------------------------------------------------

    def _reset_progress(self, t: float, dist: float, wp: int) -> None:
        self.best_dist, self.best_t, self.progress_wp = dist, t, wp

    def _stuck(self, obs: Observation) -> bool:
        wps = self.mission.waypoints
        if obs.next_waypoint >= len(wps):
            return False
        d = float(np.hypot(*(wps[obs.next_waypoint, :2] - obs.pose.xy)))
        if obs.next_waypoint != self.progress_wp:
            self._reset_progress(obs.t, d, obs.next_waypoint)
            self.tries = self.global_tries = 0
            self.base_route = None
            return False
        if self.base_route is not None:  # a long way round moves away from the waypoint
            d = self._to_go(obs.pose.xy)
        if d < self.best_dist - 0.25:
            self._reset_progress(obs.t, d, obs.next_waypoint)
            return False
        return obs.t - self.best_t >= self.stuck_after_s

    def _nearest_on_base(self, xy: np.ndarray) -> int:
        r = self.base_route
        return int(np.argmin(((r[:, :2] - xy) ** 2).sum(axis=1)))

    def _to_go(self, xy: np.ndarray) -> float:
        """Arc length left on the base-station route from its point nearest the drone."""
        j = self._nearest_on_base(xy)
        return float(self.base_along[-1] - self.base_along[j])

    # -- the local map with memory ----------------------------------------------------------

    def local_map(self, obs: Observation) -> LocalMap:
        lo, hi = self._path_span(obs.next_waypoint)
        frame = dataclasses.replace(obs.frame, pose=obs.pose)
        fresh = local_map_from_frame(frame, None, spec=self.map_spec, tof=self.mission.tof)
        # hits only from ranges the sensor measures well and whose 5.6 deg cone is narrow
        # (at 1.5 m: sigma 8 cm, cone 15 cm); a far reading can be 0.4 m short and its arc
        # spans 0.4 m, and a few such blips would wall an aisle off
        row = ToFSensor.row(frame, self.map_spec.row)
        # A zone reports the closest target anywhere in its 5.6 deg cone, so a row seen at
        # a grazing angle puts the whole arc at that range in front of the canopy. The
        # static map already holds rows and posts: a zone that reads what the static map
        # predicts (within its accuracy) adds nothing; one that reads nearer saw something new.
        tof = self.mission.tof
        expect = self._static_sensor.true_ranges(self._static_scene, obs.pose)[self.map_spec.row]
        static_return = np.isfinite(row) & (row >= expect - 2.0 * tof.accuracy(np.minimum(expect, tof.max_range))
                                            - self.map_spec.cell)
        row = np.where(np.isfinite(row) & ((row > self.hit_range) | static_return), np.nan, row)
        arcs = build_local_map(row, frame.pose, None, spec=self._arc_spec, tof=self.mission.tof)
        fc = fresh.classes
        self.memory.update(fresh, arcs.classes == CellClass.OBSTACLE, fc == CellClass.FREE)
        self.memory.visit(obs.pose.xy)
        if self.guard:
            self.memory.look(fresh, ToFSensor.row(frame, self.map_spec.row), math.radians(tof.fov_deg), LOOK_REACH_M)
        static = self.memory.sample(fresh, self.static)
        # where the drone has flown is free, whatever a grazing arc or a conservative hit
        # painted there since: a drone wedged in a pocket can always back out along its trail
        flown = self.memory.sample(fresh, self.memory.flown)
        obstacle = ((fc == CellClass.OBSTACLE) | self.memory.sample_obstacle(fresh)) & ~flown | static
        free = self.memory.sample_free(fresh) | (fc == CellClass.FREE) | flown
        path = polyline_mask(fresh.grid, world_to_body(obs.pose, self.mission.global_path[lo:hi + 1, :2]))
        classes = np.full(fc.shape, CellClass.UNKNOWN, dtype=np.uint8)
        classes[free] = CellClass.FREE
        classes[path & free] = CellClass.GLOBAL_PATH  # cheap only where it has been seen free
        classes[safety_ring(obstacle, self.map_spec.safety_cells)] = CellClass.SAFETY
        classes[obstacle] = CellClass.OBSTACLE
        classes.setflags(write=False)
        return LocalMap(classes, fresh.grid, obs.pose, self.map_spec)

    def _detour(self, obs: Observation, lm: LocalMap) -> PlanResult:
        """As W, but aim at the waypoint's own cell unless it is an obstacle: waypoints
        lie off every barrel, and one next to a barrel sits in its safety ring, which
        the projection would otherwise leave for a cell that may be out of reach radius."""
        wps = self.mission.waypoints
        target = wps[min(obs.next_waypoint, len(wps) - 1), :2]
        if self.base_route is not None:  # a sub-goal a few metres along the way round
            j = self._nearest_on_base(obs.pose.xy)
            k = min(int(np.searchsorted(self.base_along, self.base_along[j] + self.subgoal_m)), len(self.base_route) - 1)
            return self._plan_to(obs, lm, self.base_route[k, :2], toward="base_route")
        cell = lm.from_world(target[None])[0]
        if lm.grid.contains(cell) and lm.classes[cell[0], cell[1]] == CellClass.SAFETY:
            classes = lm.classes.copy()
            classes[cell[0], cell[1]] = CellClass.FREE
            lm = dataclasses.replace(lm, classes=classes)
        return super()._detour(obs, lm)

    def _onward(self, obs: Observation, end: np.ndarray) -> np.ndarray:
        """On a base-station route, that route on from its vertex after ``end``."""
        if self.base_route is None:
            return super()._onward(obs, end)
        return self.base_route[self._nearest_on_base(end) + 1:]

    def _rejoin(self, obs: Observation) -> PlanResult:
        if self.base_route is None:
            return super()._rejoin(obs)
        j = self._nearest_on_base(obs.pose.xy)
        r = self.base_route
        here = np.array([[obs.pose.x, obs.pose.y, r[j, 2], r[j, 3]]])
        self.mode = "detour"
        return PlanResult(PlanStatus.NEW, np.vstack([here, r[j:]]), kind="rejoin", info={"base_route_index": j})

    # -- recovery and the base station ------------------------------------------------------

    def _recover(self, obs: Observation, lm: LocalMap) -> PlanResult:
        """The paper's proposal: a random heading, then a forward step into free space."""
        heading = float(self.rng.uniform(-math.pi, math.pi))
        self.recovery_phase = "turn"
        self.mode = "recovery"
        route = np.array([[obs.pose.x, obs.pose.y, self.mission.altitude, heading]])
        return PlanResult(PlanStatus.NEW, route, kind="recovery_turn", info={"heading": round(heading, 4)}, local_map=lm)

    def _recovery_step(self, obs: Observation, lm: LocalMap) -> PlanResult:
        """Forward along the heading, up to the first obstacle or safety cell (minus a margin)."""
        self.recovery_phase = None
        g = lm.grid
        xs = np.arange(0.05, self.step_m + 1e-9, g.cell / 2)
        cells = g.to_cell(np.stack([xs, np.zeros_like(xs)], axis=1))
        ok = g.contains(cells)
        blocked = np.zeros(len(xs), dtype=bool)
        blocked[ok] = np.isin(lm.classes[cells[ok, 0], cells[ok, 1]], (CellClass.OBSTACLE, CellClass.SAFETY))
        free_len = xs[np.argmax(blocked)] - 0.1 if blocked.any() else xs[-1]
        if free_len < 0.1:
            self.mode = "hold"
            return PlanResult(PlanStatus.NO_PLAN, kind="recovery_blocked", local_map=lm)
        end = body_to_world(obs.pose, np.array([free_len, 0.0]))
        route = np.array([[obs.pose.x, obs.pose.y, self.mission.altitude, obs.pose.yaw],
                          [end[0], end[1], self.mission.altitude, obs.pose.yaw]])
        self.mode = "detour"  # rejoin when it ends
        return PlanResult(PlanStatus.NEW, route, kind="recovery_step", info={"length": round(float(free_len), 3)},
                          local_map=lm)

    def _base_station_obstacles(self, grow: int) -> np.ndarray:
        """What the base station plans around: the static map and every measured obstacle,
        grown by ``grow`` cells, never over cells the drone has already flown through."""
        measured = self.static | self.memory.obstacle_mask()
        return (measured | safety_ring(measured, grow)) & ~(self.memory.flown & ~self.static)

    def _global_replan(self, obs: Observation, lm: LocalMap) -> PlanResult:
        """A* on the world grid: static map + measured obstacles, W costs."""
        mem = self.memory
        src = tuple(int(v) for v in mem.grid.to_cell(obs.pose.xy))
        wps = self.mission.waypoints
        dst = tuple(int(v) for v in mem.grid.to_cell(wps[min(obs.next_waypoint, len(wps) - 1), :2]))
        self.global_tries += 1
        # for the drone's 13 cm, not for a point: first with every obstacle grown by a cell
        # (gaps under ~0.3 m closed, the way round goes where the drone surely fits), then,
        # if that closes every way, as measured
        for grow in (1, 0):
            obstacle = self._base_station_obstacles(grow)
            costs = self._global_costs(obstacle, (src, dst))
            res = astar(costs, src, dst)
            if res.path is not None:
                break
        if res.path is None:
            self.mode = "hold"
            return PlanResult(PlanStatus.NO_PLAN, kind="global_no_route", local_map=lm)
        xy = mem.grid.to_metric(res.path)
        xy[0] = obs.pose.xy
        xy[-1] = wps[min(obs.next_waypoint, len(wps) - 1), :2]
        xy = self._smoothed(xy, costs, obstacle)
        route = np.column_stack([xy, np.full(len(xy), self.mission.altitude), lookahead_yaw(xy, 5, obs.pose.yaw)])
        self.mode = "detour"
        self.base_route = route
        self.base_along = arc_lengths(route)
        self._reset_progress(obs.t, float(self.base_along[-1]), obs.next_waypoint)
        return PlanResult(PlanStatus.NEW, route, kind="global_replan", local_map=lm,
                          info={"cost": round(float(res.cost), 3), "expanded": int(res.expanded),
                                "cells": int(len(res.path))})

    def _smoothed(self, xy: np.ndarray, costs: np.ndarray, obstacle: np.ndarray) -> np.ndarray:
        """A world-grid route string-pulled on the costs it was planned on (``smooth``);
        as it is otherwise."""
        if not self.smooth or len(xy) < 3:
            return xy
        return shortcut_path(xy, self.memory.grid, costs, obstacle_clearance(obstacle))

    def _global_costs(self, obstacle: np.ndarray, ends: tuple) -> np.ndarray:
        """W costs of the world grid for ``obstacle``; the ``ends`` (the drone's and the
        waypoint's own cells) are never refused."""
        mem = self.memory
        classes = np.full(mem.grid.shape, CellClass.UNKNOWN, dtype=np.uint8)
        classes[mem.free_mask() | mem.flown] = CellClass.FREE
        classes[safety_ring(obstacle, self.map_spec.safety_cells)] = CellClass.SAFETY
        classes[obstacle] = CellClass.OBSTACLE
        costs = cell_costs(classes, "W", self.base_scheme).copy()
        for c in ends:
            if not np.isfinite(costs[c]):
                costs[c] = self.base_scheme.safety
        return costs

    # -- the loop's entry point -------------------------------------------------------------

    def _skip(self, obs: Observation, lm: LocalMap, episode_next: int) -> PlanResult:
        """Every remedy failed for this waypoint (inside an unexpected obstacle, or behind
        one with no way round): aim at the next one instead of ending the flight, as far
        as the episode still counts it (``WAYPOINTS_AHEAD``); the skipped one stays missed."""
        k = obs.next_waypoint
        if k + 1 >= len(self.mission.waypoints) or k + 1 > episode_next + WAYPOINTS_AHEAD:
            return PlanResult(PlanStatus.GIVE_UP, kind="stuck", info={"next_waypoint": k})
        self.skip_to = k + 1
        self.base_route = None
        aimed = dataclasses.replace(obs, next_waypoint=k + 1)
        self._stuck(aimed)  # progress toward the new target starts now
        res = self._detour(aimed, lm)
        return PlanResult(res.status, res.route, kind="skip_waypoint", info={"skipped": k, **res.info},
                          local_map=lm)

    # -- the seen-corridor guard (``guard``) --------------------------------------------------

    def _corridor(self, xy: np.ndarray, route: np.ndarray, start: float,
                  along: np.ndarray) -> tuple[float, np.ndarray | None]:
        mem = self.memory

        def known(r: np.ndarray, c: np.ndarray) -> np.ndarray:
            return mem.seen[r, c] | mem.flown[r, c] | mem.looked[r, c] | self.static[r, c]

        return corridor_speed(known, mem.grid, xy, route, start, along, radius=self.mission.footprint_radius,
                              margin=GUARD_MARGIN_M, accel=self.mission.max_accel, horizon=GUARD_HORIZON_M)

    def _guarded(self, obs: Observation, res: PlanResult) -> PlanResult:
        """``res`` with the corridor's speed cap; a look first where the cap all but stops
        the drone short of a cell it could see by turning."""
        if res.status is PlanStatus.NEW:
            route, start, along = res.route, 0.0, arc_lengths(res.route)
        elif res.status is PlanStatus.KEEP:
            route, start = obs.route, obs.route_progress
            along = arc_lengths(route) if obs.route_along is None else obs.route_along
        else:
            return res
        v, cell = self._corridor(obs.pose.xy, route, start, along)
        while cell is not None and v < LOOK_BELOW_MPS and self.recovery_phase is None:
            key = tuple(int(c) for c in self.memory.grid.to_cell(cell))
            if key not in self.looks:
                self.looks.add(key)
                k = max(int(np.searchsorted(along, start, side="right")) - 1, 0)
                self.resume = (np.asarray(route)[k:], self.mode)
                self.mode = "look"
                self.look_t = obs.t
                heading = math.atan2(cell[1] - obs.pose.y, cell[0] - obs.pose.x)
                look = np.array([[obs.pose.x, obs.pose.y, self.mission.altitude, heading]])
                return PlanResult(PlanStatus.NEW, look, kind="look", local_map=res.local_map, speed_limit=0.0,
                                  info={"heading": round(heading, 4)})
            # looked at once and still not known (behind what the frame measured): it
            # stays unknown, the drone goes on at the pace the rest of the corridor allows
            self.memory.looked[key] = True
            v, cell = self._corridor(obs.pose.xy, route, start, along)
        return dataclasses.replace(res, speed_limit=min(v, self._clearance_speed(obs.pose.xy, route, start, along)))

    def _clearance_speed(self, xy: np.ndarray, route: np.ndarray, start: float, along: np.ndarray) -> float:
        """The cap that stops the bare footprint short of a cell known occupied: a local
        route may thread a slot narrower than the drone between two obstacle cells (their
        safety rings are a price, not a wall); the stuck rule and the base station, which
        plans on obstacles grown by a cell, find the way round instead."""
        mem = self.memory

        def clear(r: np.ndarray, c: np.ndarray) -> np.ndarray:
            return ~(((mem.logodds[r, c] > 0) & ~mem.flown[r, c]) | self.static[r, c])

        v, _ = corridor_speed(clear, mem.grid, xy, route, start, along, radius=self.mission.footprint_radius,
                              margin=0.0, accel=self.mission.max_accel, horizon=GUARD_HORIZON_M)
        return v

    def _resume_after_look(self, obs: Observation) -> PlanResult:
        route, mode = self.resume
        self.resume = None
        self.mode = mode
        # the nearest vertex of the route's first metre (it starts where the look began):
        # a route that folds back on itself (a spike to a waypoint) is not cut short
        first = max(int(np.searchsorted(arc_lengths(route), 1.0, side="right")), 1)
        j = int(np.argmin(((route[:first, :2] - obs.pose.xy) ** 2).sum(axis=1)))
        here = np.array([[obs.pose.x, obs.pose.y, route[j, 2], route[j, 3]]])
        return PlanResult(PlanStatus.NEW, np.vstack([here, route[j + 1:]]), kind="look_resume")

    def update(self, obs: Observation) -> PlanResult:
        if not self.guard:
            return self._update(obs)
        if self.mode == "look":
            if obs.frame is not None:
                self.local_map(obs)  # the frames of the turn are what it is for: they fill the memory
            # done when facing the cell: where the drone stops braking is its own (the
            # tracker, told to stop, no longer flies to the look's point)
            heading = float(obs.route[-1, 3])
            if abs(wrap_angle(obs.pose.yaw - heading)) > LOOK_YAW_TOL and obs.t - self.look_t < LOOK_TIMEOUT_S:
                return PlanResult(PlanStatus.KEEP, speed_limit=0.0)
            return self._guarded(obs, self._resume_after_look(obs))
        return self._guarded(obs, self._update(obs))

    def _update(self, obs: Observation) -> PlanResult:
        episode_next = obs.next_waypoint
        if self.skip_to > episode_next:  # aim past the waypoints given up on
            obs = dataclasses.replace(obs, next_waypoint=self.skip_to)
        if obs.frame is None:
            return self._between_frames(obs)
        lm = self.local_map(obs)
        if self.recovery_phase == "turn":
            return self._recovery_step(obs, lm) if obs.route_done else PlanResult(PlanStatus.KEEP, local_map=lm)
        if self._stuck(obs):
            self.best_t = obs.t  # give the remedy its own time
            self.hold_since = None
            if self.tries < self.recoveries:
                self.tries += 1
                return self._recover(obs, lm)
            if self.global_tries < self.global_replans:
                return self._global_replan(obs, lm)
            return self._skip(obs, lm, episode_next)
        res = self._navigate(obs, lm)
        if res.status is not PlanStatus.NO_PLAN:
            self.hold_since = None
            return res
        if self.hold_since is None:
            self.hold_since = obs.t
        if (self.hold_to_base_s is not None and obs.t - self.hold_since >= self.hold_to_base_s
                and self.global_tries < self.global_replans):
            self.hold_since = None
            return self._global_replan(obs, lm)
        return res
