"""The compiled and plain-float fast paths of the closed loop give exactly the results of
the numpy code they replaced.

Each oracle below is that earlier numpy implementation (only its floating-point warnings
silenced); the comparisons are bit-exact (``assert_array_equal``, ``==``), on random
inputs chosen to hit the edge cases (grid lines and corners, borders, non-finite points,
zero-length segments, level and near-level rays, points on contact circles, ...). The
last test flies a whole closed-loop episode and compares it with a trajectory recorded
with the numpy code (``tests/data/episode_env1_b10_W_seed0.npz``), so a speed-up that
changes behaviour anywhere in the loop fails. Where the loop's own rules change (episode,
planners), record it again on these oracles:
``python benchmarks/bench_sim.py --write-test-reference tests/data/episode_env1_b10_W_seed0.npz``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from vinescout.geometry import Pose, body_to_world, world_to_body, wrap_angle
from vinescout.grid import CellClass, GridSpec, polyline_cells, polyline_mask, safety_ring
from vinescout.planning.local import global_path_cells, path_blocked
from vinescout.sensing.localmap import LocalMap, LocalMapSpec, _geometry, build_local_map
from vinescout.sensing.tof import (
    RayScene,
    ToFSensor,
    ToFSpec,
    _as_scene,
    _first_hit,
    _footprint_intervals,
    _ground,
    _height_window,
    cast_fan,
)
from vinescout.sim.backends.kinematic import FootprintChecker, KinematicBackend
from vinescout.sim.tracker import BLIND_STOP, RouteTracker, carrot, turn_speed
from vinescout.sim.types import DroneState, EpisodeConfig, VelocityCommand

DATA = Path(__file__).parent / "data"


# ------------------------------------------------------------------ numpy oracles


def _clip_segments_np(p0, p1, hi):
    d = p1 - p0
    t0 = np.zeros(len(p0))
    t1 = np.ones(len(p0))
    keep = np.ones(len(p0), dtype=bool)
    for ax in range(2):
        for q, sgn in ((p0[:, ax], -1.0), (hi[ax] - p0[:, ax], 1.0)):
            pk = sgn * d[:, ax]
            with np.errstate(divide="ignore", invalid="ignore"):
                r = q / pk
            par = pk == 0
            keep &= ~(par & (q < 0))
            t0 = np.where(~par & (pk < 0), np.maximum(t0, r), t0)
            t1 = np.where(~par & (pk > 0), np.minimum(t1, r), t1)
    keep &= t0 <= t1
    return p0 + t0[:, None] * d, p0 + t1[:, None] * d, keep


def polyline_cells_np(grid: GridSpec, xy: np.ndarray) -> np.ndarray:
    """The vectorised numpy supercover that ``grid.polyline_cells`` replaced."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    with np.errstate(invalid="ignore", over="ignore"):
        pts = (pts - np.asarray(grid.origin)) / grid.cell
    nr, nc = grid.shape
    ok = np.isfinite(pts).all(axis=1)
    with np.errstate(invalid="ignore", over="ignore"):
        a, b, keep = _clip_segments_np(pts[:-1], pts[1:], (nc, nr))
    keep &= ok[:-1] & ok[1:]
    a, b = a[keep], b[keep]
    if not len(a):
        return np.zeros((0, 2), dtype=np.int64)
    m = len(a)
    d = b - a
    ts = [np.zeros(m), np.ones(m)]
    segs = [np.arange(m), np.arange(m)]
    for ax in range(2):
        lo = np.minimum(a[:, ax], b[:, ax])
        hi = np.maximum(a[:, ax], b[:, ax])
        first = np.floor(lo).astype(np.int64) + 1
        cnt = np.maximum(np.ceil(hi).astype(np.int64) - first, 0)
        cnt[d[:, ax] == 0] = 0
        if cnt.sum() == 0:
            continue
        sid = np.repeat(np.arange(m), cnt)
        k = first[sid] + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        ts.append((k - a[sid, ax]) / d[sid, ax])
        segs.append(sid)
    t = np.concatenate(ts)
    sid = np.concatenate(segs)
    order = np.lexsort((t, sid))
    t, sid = t[order], sid[order]
    same = sid[1:] == sid[:-1]
    tm = np.concatenate([(t[1:] + t[:-1])[same] / 2.0, np.zeros(m), np.ones(m)])
    sm = np.concatenate([sid[1:][same], np.arange(m), np.arange(m)])
    p = a[sm] + tm[:, None] * d[sm]
    col = np.clip(np.floor(p[:, 0]).astype(np.int64), 0, nc - 1)
    row = np.clip(np.floor(p[:, 1]).astype(np.int64), 0, nr - 1)
    return np.unique(np.stack([row, col], axis=1), axis=0)


def safety_ring_np(occupied: np.ndarray, cells: int = 2) -> np.ndarray:
    occupied = np.asarray(occupied, dtype=bool)
    if cells <= 0 or not occupied.any():
        return np.zeros_like(occupied)
    grown = binary_dilation(occupied, structure=np.ones((2 * cells + 1, 2 * cells + 1), dtype=bool))
    return grown & ~occupied


# ------------------------------------------------------------------ polyline raster


def _random_polyline(rng: np.random.Generator, grid: GridSpec) -> np.ndarray:
    """Points in and around ``grid``, many of them on grid lines, corners and borders
    (exact in grid units: the test grids have power-of-two cells and origins)."""
    nr, nc = grid.shape
    x0, y0 = grid.origin
    n = int(rng.choice([1, 2, 2, 3, 5, 12, 60]))
    u = rng.uniform(-0.3 * nc, 1.3 * nc, n)
    v = rng.uniform(-0.3 * nr, 1.3 * nr, n)
    kind = rng.integers(0, 8, n)
    u = np.where(kind == 1, np.round(u), u)  # on a vertical grid line
    v = np.where(kind == 2, np.round(v), v)  # on a horizontal grid line
    u, v = np.where(kind == 3, np.round(u), u), np.where(kind == 3, np.round(v), v)  # on a corner
    u = np.where(kind == 4, rng.choice([0.0, float(nc)], n), u)  # on the left/right border
    v = np.where(kind == 5, rng.choice([0.0, float(nr)], n), v)  # on the bottom/top border
    if n > 1 and rng.random() < 0.3:  # a repeated point
        i = int(rng.integers(1, n))
        u[i], v[i] = u[i - 1], v[i - 1]
    if n > 1 and rng.random() < 0.3:  # axis-parallel along a grid line
        i = int(rng.integers(1, n))
        u[i] = u[i - 1] = np.round(u[i - 1])
    if n > 1 and rng.random() < 0.2:  # an exact diagonal through corners
        i = int(rng.integers(1, n))
        u[i - 1], v[i - 1] = np.round(u[i - 1]), np.round(v[i - 1])
        k = float(rng.integers(-5, 6))
        u[i], v[i] = u[i - 1] + k, v[i - 1] + k * rng.choice([-1.0, 1.0])
    xy = np.stack([x0 + u * grid.cell, y0 + v * grid.cell], axis=1)
    if rng.random() < 0.1:
        xy[int(rng.integers(0, n))] = rng.choice([np.nan, np.inf, -np.inf])
    return xy


GRIDS = [GridSpec((0.0, -2.0), (40, 40), 0.125), GridSpec((0.0, 0.0), (10, 10), 1.0),
         GridSpec((-3.0, 2.5), (7, 13), 0.5), GridSpec((0.0, 0.0), (1, 1), 1.0),
         GridSpec((1.0, 1.0), (3, 50), 0.25)]


@pytest.mark.parametrize("gi", range(len(GRIDS)))
def test_polyline_cells_equal_the_numpy_supercover(gi):
    grid = GRIDS[gi]
    rng = np.random.default_rng(100 + gi)
    for _ in range(1500):
        xy = _random_polyline(rng, grid)
        np.testing.assert_array_equal(polyline_cells(grid, xy), polyline_cells_np(grid, xy), err_msg=repr(xy))


def test_polyline_cells_on_the_local_map_grid_and_odd_cells():
    """The local map's 0.1 m cells (not exact in binary) and arbitrary metric inputs."""
    rng = np.random.default_rng(7)
    grids = [LocalMapSpec().grid, GridSpec((0.3, -1.7), (23, 31), 0.07), GridSpec((-1e3, -1e3), (400, 400), 5.0)]
    for grid in grids:
        for _ in range(1500):
            xy = _random_polyline(rng, grid)
            xy = xy + rng.normal(0.0, 1e-3, xy.shape) * (rng.random() < 0.5)
            np.testing.assert_array_equal(polyline_cells(grid, xy), polyline_cells_np(grid, xy), err_msg=repr(xy))
    # dense paths as the planner sees them: thousands of 10 cm steps
    t = np.linspace(0.0, 60.0, 3001)
    xy = np.stack([2.0 * np.sin(t / 3.0) + 0.1 * t, 1.5 * np.cos(t / 2.0)], axis=1)
    for grid in grids[:2]:
        np.testing.assert_array_equal(polyline_cells(grid, xy), polyline_cells_np(grid, xy))


def test_polyline_cells_degenerate_inputs():
    g = GridSpec((0.0, 0.0), (10, 10), 1.0)
    for xy in (np.zeros((0, 2)), np.array([[3.0, 4.0]]), np.array([[10.0, 10.0]]), np.array([[np.nan, 1.0]]),
               np.array([[1e300, 1.0], [-1e300, 2.0]]), np.array([[0.0, 0.0], [10.0, 10.0]]),
               np.array([[10.0, 0.0], [0.0, 10.0]]), np.array([[5.0, -1.0], [5.0, 11.0]]),
               np.array([[-1.0, 10.0], [11.0, 10.0]]), np.array([[2.0, 2.0], [2.0, 2.0], [np.inf, 3.0], [4.0, 4.0]])):
        np.testing.assert_array_equal(polyline_cells(g, xy), polyline_cells_np(g, xy), err_msg=repr(xy))
    assert polyline_cells(g, [[0.5, 0.5], [2.5, 0.5]]).dtype == np.int64


def test_global_path_cells_equal_body_transform_then_supercover():
    """The fused world -> body transform is ``world_to_body`` to the last bit."""
    rng = np.random.default_rng(3)
    spec = LocalMapSpec()
    classes = np.full((spec.n, spec.n), CellClass.FREE, dtype=np.uint8)
    for _ in range(800):
        pose = Pose(float(rng.uniform(-50, 50)), float(rng.uniform(-50, 50)), 1.0, float(rng.uniform(-7, 7)))
        n = int(rng.integers(1, 150))
        body = np.cumsum(rng.normal(0.0, 0.1, (n, 2)), axis=0) + rng.uniform([-1, -3], [3, 3])
        world = body_to_world(pose, body)
        path4 = np.column_stack([world, np.ones(n), rng.uniform(-3, 3, n)])
        lm = LocalMap(classes, spec.grid, pose, spec)
        want = polyline_cells_np(spec.grid, world_to_body(pose, world))
        np.testing.assert_array_equal(global_path_cells(lm, world), want)
        np.testing.assert_array_equal(global_path_cells(lm, path4), want)


def test_path_blocked_equals_the_cell_lookup():
    rng = np.random.default_rng(4)
    spec = LocalMapSpec()
    for _ in range(400):
        classes = rng.choice(np.array([0, 1, 2, 3, 4], dtype=np.uint8), (spec.n, spec.n), p=[.2, .5, .2, .07, .03])
        pose = Pose(float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5)), 1.0, float(rng.uniform(-4, 4)))
        n = int(rng.integers(0, 60))
        body = np.cumsum(rng.normal(0.0, 0.15, (n, 2)), axis=0) + rng.uniform([0, -1], [2, 1])
        world = body_to_world(pose, body).reshape(-1, 2)
        lm = LocalMap(classes, spec.grid, pose, spec)
        cells = polyline_cells_np(spec.grid, world_to_body(pose, world)) if n else np.zeros((0, 2), int)
        cls = classes[cells[:, 0], cells[:, 1]]
        assert path_blocked(lm, world) == bool((cls == CellClass.OBSTACLE).any())
        assert path_blocked(lm, world, include_safety=True) == bool(np.isin(cls, (3, 4)).any())


def test_polyline_mask_is_the_cells():
    g = GridSpec((0.0, 0.0), (12, 9), 0.5)
    xy = np.array([[0.1, 0.2], [3.9, 5.7], [1.0, 1.0]])
    mask = np.zeros(g.shape, bool)
    c = polyline_cells_np(g, xy)
    mask[c[:, 0], c[:, 1]] = True
    np.testing.assert_array_equal(polyline_mask(g, xy), mask)


# ------------------------------------------------------------------ safety ring


def test_safety_ring_equals_scipy_dilation():
    rng = np.random.default_rng(5)
    for _ in range(300):
        shape = tuple(int(v) for v in rng.integers(1, 45, 2))
        occ = rng.random(shape) < rng.choice([0.0, 0.002, 0.02, 0.2, 0.9])
        for cells in (0, 1, 2, 3, 7):
            np.testing.assert_array_equal(safety_ring(occ, cells), safety_ring_np(occ, cells))
    assert safety_ring(np.zeros((0, 4), bool), 2).shape == (0, 4)


# ------------------------------------------------------------------ local map


def build_local_map_np(ranges8, pose, global_path_xy=None, *, spec=LocalMapSpec(), tof=ToFSpec()) -> np.ndarray:
    """The classes of the numpy ``build_local_map`` that the compiled pass replaced."""
    r = np.asarray(ranges8, dtype=float).reshape(-1)
    g = _geometry(spec, tof)
    el = float(tof.zone_elevations()[spec.row])
    ce = math.cos(el)
    finite = np.isfinite(r)
    rh = np.where(finite, r * ce, np.nan)
    e = np.where(finite, spec.band_scale * tof.accuracy(np.where(finite, r, 0.0)) * ce, 0.0)
    with np.errstate(invalid="ignore"):
        near = (rh - e)[:, None]
        far = (rh + e)[:, None]
        obst = ((g["dmin"] <= far) & (g["dmax"] >= near)).any(axis=0)
    reach = np.where(finite, rh, np.where(np.isposinf(r), tof.max_range * ce, -np.inf))
    zone = g["zone"]
    free = (zone >= 0) & (g["dist"] < reach[np.maximum(zone, 0)])
    n = spec.n
    obst = obst.reshape(n, n)
    free = free.reshape(n, n)
    safety = safety_ring_np(obst, spec.safety_cells)
    classes = np.full((n, n), CellClass.UNKNOWN, dtype=np.uint8)
    classes[free] = CellClass.FREE
    if global_path_xy is not None and len(global_path_xy):
        gp = np.asarray(global_path_xy, dtype=float)
        gp = gp.reshape(-1, gp.shape[-1])[:, :2]
        cells = polyline_cells_np(spec.grid, world_to_body(pose, gp))
        classes[cells[:, 0], cells[:, 1]] = CellClass.GLOBAL_PATH
    classes[safety] = CellClass.SAFETY
    classes[obst] = CellClass.OBSTACLE
    return classes


def _random_ranges(rng: np.random.Generator, tof: ToFSpec, spec: LocalMapSpec) -> np.ndarray:
    r = rng.uniform(tof.min_range, tof.max_range, tof.n_zones)
    kind = rng.integers(0, 6, tof.n_zones)
    r = np.where(kind == 0, np.nan, r)
    r = np.where(kind == 1, np.inf, r)
    r = np.where(kind == 2, rng.uniform(0.02, 0.3, tof.n_zones), r)  # near: the fixed accuracy
    # ranges whose band edge lands on a cell distance of the cached geometry
    g = _geometry(spec, tof)
    ce = g["cos_el"]
    d = g["dist"][rng.integers(0, spec.n ** 2, tof.n_zones)] / ce
    return np.where(kind == 3, d, r)


@pytest.mark.parametrize("spec, tof", [
    (LocalMapSpec(), ToFSpec()),
    (LocalMapSpec(safety_cells=0, band_scale=0.0), ToFSpec()),
    (LocalMapSpec(size=3.0, cell=0.15, safety_cells=3, row=4, band_scale=2.0), ToFSpec(mount_x=0.05)),
])
def test_local_map_equals_the_numpy_build(spec, tof):
    rng = np.random.default_rng(11)
    for i in range(400):
        r = _random_ranges(rng, tof, spec)
        pose = Pose(float(rng.uniform(-20, 20)), float(rng.uniform(-20, 20)), 1.0, float(rng.uniform(-4, 4)))
        n = int(rng.choice([0, 1, 2, 40, 120]))
        body = np.cumsum(rng.normal(0.0, 0.1, (n, 2)), axis=0) + rng.uniform([-0.5, -2.5], [2.0, 2.5])
        path = body_to_world(pose, body).reshape(-1, 2)
        if i % 3 == 1:  # 4-DoF waypoints
            path = np.column_stack([path, np.ones(n), np.zeros(n)])
        if i % 7 == 2 and n > 2:
            path[int(rng.integers(0, n))] = np.nan
        lm = build_local_map(r, pose, path if n or i % 2 else None, spec=spec, tof=tof)
        np.testing.assert_array_equal(lm.classes, build_local_map_np(r, pose, path, spec=spec, tof=tof),
                                      err_msg=f"ranges {r!r}")
        assert lm.classes.dtype == np.uint8 and not lm.classes.flags.writeable


# ------------------------------------------------------------------ ToF


def cast_fan_np(scene, origin, yaws, pitches, max_range=4.0, z=1.0) -> np.ndarray:
    """The separable numpy ``cast_fan`` that the compiled pass replaced."""
    scene = _as_scene(scene)
    o = np.asarray(origin, dtype=float).reshape(1, 2)
    yaws = np.asarray(yaws, dtype=float).reshape(-1)
    s = np.tan(np.asarray(pitches, dtype=float).reshape(-1))
    sc = scene.cull(o[0], o[0], max_range)
    t_in, t_out, h = _footprint_intervals(sc, o, yaws)
    a, b = _height_window(np.float64(z), s[:, None], h[None, :])
    hit = _first_hit(t_in[None], t_out[None], a[:, None], b[:, None])
    best = np.minimum(hit, _ground(np.float64(z), s)[:, None])
    d = best * np.sqrt(1.0 + s * s)[:, None]
    return np.where(d <= max_range, d, np.inf)


def true_ranges_np(sensor: ToFSensor, scene, pose: Pose) -> np.ndarray:
    spec = sensor.spec
    origin = body_to_world(pose, np.array([spec.mount_x, 0.0]))
    d = cast_fan_np(scene, origin, pose.yaw + sensor._az, sensor._el, spec.max_range, z=pose.z + spec.mount_z)
    n, k = spec.n_zones, spec.subrays
    return d.reshape(n, k, n, k).min(axis=(1, 3))


def scan_np(sensor: ToFSensor, scene, pose: Pose, rng: np.random.Generator | None):
    """(distances, status) of the numpy ``ToFSensor.scan``."""
    spec = sensor.spec
    true = true_ranges_np(sensor, scene, pose)
    status = np.full(true.shape, 0, dtype=np.uint8)
    status[~np.isfinite(true)] = 1
    status[true < spec.min_range] = 2
    valid = status == 0
    meas = np.where(valid, true, np.nan)
    if rng is not None:
        noise = rng.standard_normal(true.shape) * spec.sigma(np.where(valid, true, 0.0))
        meas = np.where(valid, np.clip(true + noise, spec.min_range, spec.max_range), np.nan)
    return meas, status


def _scenes():
    from shapely.geometry import Polygon

    from vinescout.mission.scenario import ScenarioConfig, build_scenario

    world = build_scenario(ScenarioConfig("env1", 10.0, 0)).world
    rng = np.random.default_rng(2)
    polys = [Polygon([(0, 0), (2, 0), (2, 2), (1, 0.5), (0, 2)]),  # non-convex: triangulated
             Polygon([(3, -1), (4, -1.5), (4.5, 0), (3.2, 0.4)]),
             Polygon([(-2, -2), (-1, -2), (-1, -1), (-2, -1)], [[(-1.8, -1.8), (-1.2, -1.8), (-1.5, -1.2)]])]
    xyrh = zip(rng.uniform(-3, 5, 12), rng.uniform(-3, 3, 12), rng.uniform(0.02, 0.6, 12), rng.uniform(0.1, 2.5, 12))
    circles = [(float(x), float(y), float(r), float(h)) for x, y, r, h in xyrh]
    return [(RayScene.from_world(world), world.bounds),
            (RayScene.from_parts(polys, [1.8, 0.5, 3.0], circles), (-4.0, -4.0, 6.0, 4.0)),
            (RayScene.from_parts([], [], circles[:3]), (-4.0, -4.0, 6.0, 4.0)),
            (RayScene.from_parts(polys[:1], [1.0]), (-1.0, -1.0, 3.0, 3.0)),
            (RayScene.from_parts(), (0.0, 0.0, 1.0, 1.0))]


def test_cast_fan_equals_the_numpy_fan():
    rng = np.random.default_rng(12)
    for scene, (x0, y0, x1, y1) in _scenes():
        for _ in range(150):
            o = np.array([rng.uniform(x0 - 1, x1 + 1), rng.uniform(y0 - 1, y1 + 1)])
            yaws = rng.uniform(-4, 4, int(rng.integers(1, 30)))
            pitches = np.concatenate([rng.uniform(-0.8, 0.8, int(rng.integers(1, 12))), [0.0, 1e-13, -1e-13]])
            z = float(rng.choice([0.0, -0.1, 0.3, 1.0, 2.9, rng.uniform(0, 3)]))
            mr = float(rng.choice([4.0, 1.5, 8.0]))
            np.testing.assert_array_equal(cast_fan(scene, o, yaws, pitches, mr, z),
                                          cast_fan_np(scene, o, yaws, pitches, mr, z))


@pytest.mark.parametrize("spec", [ToFSpec(), ToFSpec(subrays=1), ToFSpec(mount_x=0.05, mount_z=0.1, subrays=2)])
def test_sensor_frames_equal_the_numpy_scan(spec):
    rng = np.random.default_rng(13)
    for scene, (x0, y0, x1, y1) in _scenes()[:2]:
        for noisy in (False, True):
            seed = int(rng.integers(0, 2**31))
            sensor = ToFSensor(spec, np.random.default_rng(seed) if noisy else None)
            oracle_rng = np.random.default_rng(seed) if noisy else None
            for _ in range(120):
                pose = Pose(float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)), float(rng.uniform(0.05, 2.5)),
                            float(rng.uniform(-4, 4)))
                np.testing.assert_array_equal(sensor.true_ranges(scene, pose), true_ranges_np(sensor, scene, pose))
                frame = sensor.scan(scene, pose)
                meas, status = scan_np(sensor, scene, pose, oracle_rng)
                np.testing.assert_array_equal(frame.distances, meas)
                np.testing.assert_array_equal(frame.status, status)
                assert frame.status.dtype == np.uint8 and frame.pose is pose
                row = frame.distances[3].copy()
                row[frame.status[3] == 1] = np.inf
                row[frame.status[3] == 2] = np.nan
                np.testing.assert_array_equal(ToFSensor.row(frame), row)


# ------------------------------------------------------------------ tracker and dynamics


class RouteTrackerNp:
    """The numpy ``RouteTracker`` that the float version replaced."""

    def __init__(self, route, cruise_speed, lookahead, gain=2.0, seen_half_angle=math.radians(22.5)):
        r = np.asarray(route, dtype=float)
        self.route = r
        seg = np.linalg.norm(np.diff(r[:, :2], axis=0), axis=1) if len(r) > 1 else np.zeros(0)
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.cum[-1])
        self.progress = 0.0
        self._k = 0
        self.cruise = cruise_speed
        self.lookahead = lookahead
        self.gain = gain
        self.seen_half_angle = seen_half_angle

    def _point(self, s):
        r, cum = self.route, self.cum
        if s >= self.length or len(r) == 1:
            return float(r[-1, 0]), float(r[-1, 1]), float(r[-1, 3])
        k = max(0, min(int(np.searchsorted(cum, s, side="right")) - 1, len(r) - 2))
        L = cum[k + 1] - cum[k]
        u = 0.0 if L <= 0 else (s - cum[k]) / L
        return (float(r[k, 0] + u * (r[k + 1, 0] - r[k, 0])), float(r[k, 1] + u * (r[k + 1, 1] - r[k, 1])),
                float(r[k, 3]))

    def _project(self, x, y, window=1.0):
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

    def done(self, state, pos_tol=0.08, yaw_tol=0.15):
        ex, ey, eyaw = self._point(self.length)
        return (self.length - self.progress <= pos_tol and math.hypot(state.x - ex, state.y - ey) <= pos_tol
                and abs(float(wrap_angle(eyaw - state.yaw))) <= yaw_tol)

    def command(self, state):
        self._project(state.x, state.y)
        cx, cy, cyaw, passed = carrot(self._point, self.progress, self.lookahead, self.length, state.x, state.y)
        if passed > self.progress:
            self.progress = passed
            self._k = max(0, min(int(np.searchsorted(self.cum, passed, side="right")) - 1, len(self.route) - 2))
        dx, dy = cx - state.x, cy - state.y
        dist = math.hypot(dx, dy)
        speed = min(self.cruise, self.gain * (self.length - self.progress + dist))
        speed = min(speed, turn_speed(self._point, self.progress, self.cruise))
        yaw = cyaw
        if dist > 1e-3:
            travel = math.atan2(dy, dx)
            if abs(float(wrap_angle(travel - cyaw))) > math.pi / 4:
                yaw = travel
            yaw_err = abs(float(wrap_angle(travel - state.yaw)))
            half, stop = self.seen_half_angle, BLIND_STOP
            speed *= float(np.clip((stop - yaw_err) / (stop - half), 0.0, 1.0))
            vx, vy = speed * dx / dist, speed * dy / dist
        else:
            vx = vy = 0.0
        z = float(self.route[min(self._k + 1, len(self.route) - 1), 2])
        return VelocityCommand(vx, vy, z, yaw)


def step_np(s: DroneState, cmd: VelocityCommand, dt: float, c: EpisodeConfig) -> DroneState:
    """The numpy-wrapped ``KinematicBackend.step``."""
    dvx, dvy = cmd.vx - s.vx, cmd.vy - s.vy
    dv = math.hypot(dvx, dvy)
    amax = c.max_accel * dt
    if dv > amax:
        dvx, dvy = dvx * amax / dv, dvy * amax / dv
    vx, vy = s.vx + dvx, s.vy + dvy
    dyaw = float(wrap_angle(cmd.yaw - s.yaw))
    rmax = c.max_yaw_rate * dt
    dyaw = max(-rmax, min(rmax, dyaw))
    return DroneState(s.t + dt, s.x + 0.5 * (s.vx + vx) * dt, s.y + 0.5 * (s.vy + vy) * dt, cmd.z,
                      float(wrap_angle(s.yaw + dyaw)), vx, vy, 0.0, dyaw / dt)


def _random_route(rng: np.random.Generator) -> np.ndarray:
    n = int(rng.choice([1, 2, 3, 8, 40, 300]))
    step = rng.normal(0.0, float(rng.choice([0.02, 0.1, 0.5])), (n, 2))
    step[rng.random(n) < 0.1] = 0.0  # repeated points: zero-length segments
    xy = np.cumsum(step, axis=0) + rng.uniform(-5, 5, 2)
    if rng.random() < 0.3:  # a path that doubles back on itself
        xy = np.vstack([xy, xy[::-1]])
    yaw = rng.uniform(-math.pi, math.pi, len(xy)) if rng.random() < 0.5 else np.full(len(xy), float(rng.uniform(-7, 7)))
    return np.column_stack([xy, rng.uniform(0.8, 1.2, len(xy)), yaw])


def test_tracker_and_dynamics_equal_the_numpy_versions():
    rng = np.random.default_rng(14)
    config = EpisodeConfig()
    backend = KinematicBackend()
    backend.config = config
    for _ in range(150):
        route = _random_route(rng)
        args = (route, float(rng.uniform(0.3, 1.5)), float(rng.choice([0.0, 0.2, 0.5])))
        fast, slow = RouteTracker(*args), RouteTrackerNp(*args)
        np.testing.assert_array_equal(fast.cum, slow.cum)
        assert fast.length == slow.length
        x, y = route[0, :2] + rng.normal(0.0, 0.3, 2)
        state = DroneState(0.0, float(x), float(y), 1.0, float(rng.uniform(-7, 7)), float(rng.normal()), 0.0)
        for _ in range(400):
            assert fast.done(state) == slow.done(state)
            cmd = fast.command(state)
            assert cmd == slow.command(state)
            assert (fast.progress, fast._k) == (slow.progress, slow._k)
            backend.state = state
            nxt = backend.step(cmd, config.dt)
            assert nxt == step_np(state, cmd, config.dt, config)
            state = nxt


def test_footprint_checker_equals_testing_everything():
    from shapely.geometry import Point

    from vinescout.world.model import Circle, VineRow, World

    rng = np.random.default_rng(15)
    rows = tuple(VineRow((0.0, 2.8 * i), (14.0, 2.8 * i + float(rng.uniform(-1, 1))), 0.6) for i in range(3))
    rows += (VineRow((3.0, -2.0), (8.0, 7.0), 0.4),)  # a diagonal one
    posts = tuple(Circle(float(x), float(y), 0.05, 1.8) for x, y in zip(rng.uniform(0, 14, 20), rng.uniform(-1, 7, 20)))
    barrels = tuple(Circle(float(x), float(y), 0.56, 1.2) for x, y in zip(rng.uniform(0, 14, 8), rng.uniform(-1, 7, 8)))
    worlds = [World((-1.0, -3.0, 15.0, 9.0), rows, posts, barrels), World((0.0, 0.0, 5.0, 5.0), (), posts[:3]),
              World((0.0, 0.0, 5.0, 5.0), rows[:1])]
    for world in worlds:
        fc = FootprintChecker(world, 0.065)
        pts = [rng.uniform([-2, -4], [16, 10], (3000, 2))]
        for c in (*world.posts, *world.barrels):  # on and around the contact circle
            a = rng.uniform(-math.pi, math.pi, 40)
            rr = (c.radius + 0.065) * (1.0 + rng.choice([-1e-9, -1e-15, 0.0, 1e-15, 1e-9, 1e-3], 40))
            pts.append(np.column_stack([c.x + rr * np.cos(a), c.y + rr * np.sin(a)]))
        if fc._grown is not None:  # on and around the grown canopies' outline
            ring = np.asarray(fc._grown.exterior.coords if hasattr(fc._grown, "exterior")
                              else [q for g in fc._grown.geoms for q in g.exterior.coords])
            pts.append(ring + rng.normal(0.0, 1e-6, ring.shape) * rng.integers(0, 2, (len(ring), 1)))
        for x, y in np.vstack(pts).tolist():
            assert fc.hit(x, y) == fc._hit_all(x, y), (x, y)
        assert fc.hit(float("nan"), 1.0) is None
    # the exhaustive test itself is the shapely definition
    fc = FootprintChecker(worlds[0], 0.065)
    for x, y in rng.uniform([-2, -4], [16, 10], (300, 2)).tolist():
        touching = any(o.distance(Point(x, y)) <= 0.065 - 1e-4 for o in worlds[0].obstacles())
        if touching:
            assert fc.hit(x, y) is not None


# ------------------------------------------------------------------ the whole loop


def test_closed_loop_episode_matches_the_recorded_trajectory():
    """Env 1, 10 % barrels, planner W, seed 0: trajectory recorded with the numpy code
    paths (x, y, yaw at every 10th control step and the last), and its outcome."""
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.sim.episode import run_episode

    ref = np.load(DATA / "episode_env1_b10_W_seed0.npz")
    sc = build_scenario(ScenarioConfig("env1", 10.0, 0))
    r = run_episode(sc.world, sc.plan, "W", seed=0)
    assert len(r.trajectory) == int(ref["n_steps"])
    np.testing.assert_allclose(r.trajectory[ref["step"]][:, [1, 2, 4]], ref["xy_yaw"], rtol=0, atol=1e-9)
    assert r.end_reason.value == str(ref["end_reason"])
    assert (r.replans, r.no_plans, r.frames) == (int(ref["replans"]), int(ref["no_plans"]), int(ref["frames"]))
    np.testing.assert_array_equal(r.reached_t, ref["reached_t"])
