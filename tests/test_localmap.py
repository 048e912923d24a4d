"""Back-projection of the ToF row onto the 40x40 body-frame local map."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, box

from vinescout.geometry import Pose, body_to_world
from vinescout.planning.costs import cell_costs
from vinescout.planning.local import path_blocked
from vinescout.grid import CellClass
from vinescout.grid import GridSpec, polyline_mask
from vinescout.sensing.localmap import LocalMapSpec, _geometry, build_local_map
from vinescout.sensing.tof import RayScene, ToFSensor, ToFSpec, cast_rays
from vinescout.world import BARREL_RADIUS, Circle, VineRow, World

BOUNDS = (-20.0, -20.0, 20.0, 20.0)
POSE = Pose(0.0, 0.0, 1.0, 0.0)
TOF = ToFSpec()


def row_ranges(world: World, pose: Pose = POSE, spec: ToFSpec = TOF) -> np.ndarray:
    sensor = ToFSensor(spec)
    return sensor.row(sensor.scan(RayScene.from_world(world), pose), 3)


def wall(x_front: float, y0: float = -8.0, y1: float = 8.0) -> World:
    return World(BOUNDS, rows=(VineRow((x_front + 0.1, y0), (x_front + 0.1, y1), 0.2, 3.0),))


def centres(spec: LocalMapSpec = LocalMapSpec()) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.meshgrid(np.arange(spec.n), np.arange(spec.n), indexing="ij")
    xy = spec.grid.to_metric(np.stack([rows, cols], axis=-1))
    return xy[..., 0], xy[..., 1]


def test_grid_layout():
    spec = LocalMapSpec()
    m = build_local_map(np.full(8, np.nan), POSE, spec=spec)
    assert m.classes.shape == (40, 40) and m.classes.dtype == np.uint8
    assert m.source_cell == (20, 0)
    assert tuple(m.grid.to_cell((0.05, 0.05))) == (20, 0)
    assert tuple(m.grid.to_cell((3.95, -1.95))) == (0, 39)
    assert np.all(m.classes == CellClass.UNKNOWN)  # all zones invalid: nothing known


def test_wall_in_front():
    m = build_local_map(row_ranges(wall(1.9)), POSE)
    x, y = centres()
    c = m.classes
    # the wall face lies in cells of col 19 (x in [1.9, 2.0)); inside the view it is obstacle
    in_view = np.abs(y[:, 19]) < 1.9 * math.tan(math.radians(22.5)) - 0.1
    assert np.all(c[in_view, 19] == CellClass.OBSTACLE)
    # free only in front of the wall, and some free straight ahead of the drone
    assert np.all(x[c == CellClass.FREE] < 1.9)
    assert c[20, 10] == CellClass.FREE
    # beyond the wall (and its band and safety ring) nothing is known
    band = 0.11 * 1.9 / math.cos(math.radians(20))
    beyond = x > 1.9 + band + 0.3
    assert np.all(c[beyond] == CellClass.UNKNOWN)
    # outside the field of view: unknown
    assert c[39, 5] == CellClass.UNKNOWN and c[0, 5] == CellClass.UNKNOWN
    # safety ring in front of the obstacle
    assert c[20, 19 - int(math.ceil(band / 0.1)) - 1] == CellClass.SAFETY


def test_gap_between_zones():
    r = np.array([2.0, 2.0, 2.0, np.inf, np.inf, 2.0, 2.0, 2.0])
    m = build_local_map(r, POSE)
    c = m.classes
    assert c[20, 35] == CellClass.FREE  # straight ahead through the gap, up to 4 m
    assert c[21, 39] == CellClass.FREE
    # the gap's wedge (+-5.6 deg) at 2 m is not obstacle, its neighbours' arcs are
    assert c[20, 20] in (CellClass.FREE, CellClass.SAFETY)
    x, y = centres()
    ang = np.degrees(np.arctan2(y, x))
    rng = np.hypot(x, y)
    side = (np.abs(ang) > 8) & (np.abs(ang) < 20) & (np.abs(rng - 2.0) < 0.05)
    assert np.all(c[side] == CellClass.OBSTACLE)
    behind = (np.abs(ang) > 8) & (np.abs(ang) < 20) & (rng > 2.9)
    assert np.all(c[behind] == CellClass.UNKNOWN)
    # an invalid zone is unknown, not free
    r2 = r.copy()
    r2[3] = np.nan
    c2 = build_local_map(r2, POSE).classes
    wedge3 = (ang > 0.2) & (ang < 5.4) & (rng > 0.5) & (rng < 1.5)
    assert np.all(c2[wedge3] == CellClass.UNKNOWN)


def _chebyshev_ring(obst: np.ndarray, k: int) -> np.ndarray:
    rr, cc = np.nonzero(obst)
    ring = np.zeros_like(obst)
    for r, c in zip(rr, cc):
        ring[max(r - k, 0) : r + k + 1, max(c - k, 0) : c + k + 1] = True
    return ring & ~obst


def test_class_precedence_and_safety_ring():
    r = np.array([1.2, 1.5, 2.0, 2.5, np.inf, 0.9, np.nan, 3.0])
    # a global path straight ahead, then sweeping across the obstacles and into unknown space
    path = np.array([[0.0, 0.05], [3.0, 0.05], [2.5, 1.5], [1.0, 1.9], [1.0, -1.9], [3.9, -1.0]])
    m = build_local_map(r, POSE, path)
    bare = build_local_map(r, POSE)
    c, cb = m.classes, bare.classes
    obst = cb == CellClass.OBSTACLE
    np.testing.assert_array_equal(c == CellClass.OBSTACLE, obst)  # path never overrides
    np.testing.assert_array_equal(cb == CellClass.SAFETY, _chebyshev_ring(obst, 2))
    np.testing.assert_array_equal(c == CellClass.SAFETY, cb == CellClass.SAFETY)
    on_path = polyline_mask(LocalMapSpec().grid, path)
    gp = c == CellClass.GLOBAL_PATH
    np.testing.assert_array_equal(gp, on_path & ~obst & (cb != CellClass.SAFETY))
    assert np.any(gp & (cb == CellClass.UNKNOWN)) and np.any(gp & (cb == CellClass.FREE))
    # everything that is not path keeps its class
    np.testing.assert_array_equal(c[~gp], cb[~gp])


def test_global_path_rotated_pose():
    pose = Pose(5.0, 5.0, 1.0, math.pi / 2)  # looking north: body left is world west
    west = np.array([[4.95, 5.0], [4.95, 8.0]])  # 3 m ahead, 5 cm to the left
    m = build_local_map(np.full(8, np.inf), pose, west)
    cells = set(map(tuple, np.argwhere(m.classes == CellClass.GLOBAL_PATH)))
    assert cells == {(20, col) for col in range(31)}
    east = np.array([[5.05, 5.0], [5.05, 7.0]])  # 2 m ahead, 5 cm to the right
    m2 = build_local_map(np.full(8, np.inf), pose, east)
    assert set(map(tuple, np.argwhere(m2.classes == CellClass.GLOBAL_PATH))) == {(19, c) for c in range(21)}
    # a path behind the drone does not show up
    m3 = build_local_map(np.full(8, np.inf), pose, np.array([[5.0, 4.0], [5.0, 1.0]]))
    assert not np.any(m3.classes == CellClass.GLOBAL_PATH)
    # round trip between the map and the world
    cells = np.array([[20, 0], [0, 39], [39, 10]])
    np.testing.assert_array_equal(m.from_world(m.to_world(cells)), cells)
    np.testing.assert_allclose(m.to_world(np.array([[20, 10]])), [[4.95, 6.05]])


def test_rasterize_is_exact_supercover():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-5, 45, size=(12, 2))
    mask = polyline_mask(GridSpec((0.0, 0.0), (40, 40), 1.0), pts)
    line = LineString(pts)
    touched = np.zeros_like(mask)
    for r in range(40):
        for c in range(40):
            inter = line.intersection(box(c, r, c + 1, r + 1))
            touched[r, c] = inter.length > 1e-9
    np.testing.assert_array_equal(mask, touched)


def test_cell_wedge_distance_intervals_exact():
    """The cached per-zone [dmin, dmax] of each cell's part inside the zone wedge match a
    dense sampling of that part (so the obstacle marking is exact, not sampled)."""
    spec, tof = LocalMapSpec(), TOF
    g = _geometry(spec, tof)
    half = math.radians(tof.zone_width_deg) / 2
    s = (np.arange(41) + 0.0) / 40 * 0.1
    ox, oy = np.meshgrid(s, s)
    rng = np.random.default_rng(0)
    for idx in rng.choice(1600, 120, replace=False):
        r, c = divmod(int(idx), 40)
        px = c * 0.1 + ox.ravel()
        py = r * 0.1 - 2.0 + oy.ravel()
        a = np.arctan2(py, px)
        d = np.hypot(px, py)
        for j, az in enumerate(tof.zone_azimuths()):
            inside = np.abs(a - az) <= half
            if inside.any():
                assert g["dmin"][j, idx] <= d[inside].min() + 1e-9
                assert g["dmax"][j, idx] >= d[inside].max() - 1e-9
                assert g["dmin"][j, idx] >= d[inside].min() - 0.01
                assert g["dmax"][j, idx] <= d[inside].max() + 0.01
            else:
                # empty or only a sliver thinner than the sampling step
                assert not np.isfinite(g["dmin"][j, idx]) or g["dmax"][j, idx] - g["dmin"][j, idx] < 0.02


def test_conservative_coverage_of_visible_surfaces():
    """Every surface point a zone can see at its measured range falls in an obstacle cell."""
    rng = np.random.default_rng(11)
    tof = TOF
    half = math.radians(tof.zone_width_deg) / 2
    el = tof.zone_elevations()[3]
    for _ in range(15):
        barrels = tuple(Circle(float(rng.uniform(0.8, 3.5)), float(rng.uniform(-1.5, 1.5)),
                               float(rng.uniform(0.05, BARREL_RADIUS)), 1.5) for _ in range(3))
        world = World(BOUNDS, barrels=barrels)
        scene = RayScene.from_world(world)
        r = row_ranges(world)
        m = build_local_map(r, POSE)
        for j, az in enumerate(tof.zone_azimuths()):
            if not np.isfinite(r[j]):
                continue
            a = az + np.linspace(-half, half, 301)
            d = cast_rays(scene, np.zeros((1, 2)), a, 4.0, z=1.0, pitch=el)
            e = tof.accuracy(r[j])
            seen = np.isfinite(d) & (np.abs(d - r[j]) <= e)
            assert seen.any()
            hx = d[seen] * math.cos(el) * np.cos(a[seen])
            hy = d[seen] * math.cos(el) * np.sin(a[seen])
            cells = m.grid.to_cell(np.stack([hx, hy], axis=1))
            cells = cells[m.grid.contains(cells)]
            assert np.all(m.classes[cells[:, 0], cells[:, 1]] == CellClass.OBSTACLE)


def test_costs_blocked_and_validation():
    r = np.array([2.0] * 8)
    m = build_local_map(r, POSE, np.array([[0.0, 0.05], [4.0, 0.05]]))
    w = cell_costs(m.classes, "W")
    assert w.shape == (40, 40)
    assert np.all(np.isinf(w[m.classes == CellClass.OBSTACLE]))
    assert np.all(w[m.classes == CellClass.GLOBAL_PATH] == 0)
    s = cell_costs(m.classes, "S")
    assert np.all(s[m.classes != CellClass.OBSTACLE] == 0)
    ahead = lambda x0, x1: body_to_world(POSE, np.array([[x0, 0.05], [x1, 0.05]]))  # noqa: E731
    assert path_blocked(m, ahead(0.0, 3.95))
    assert not path_blocked(m, ahead(0.0, 0.95))
    assert not path_blocked(m, ahead(4.5, 9.0))  # outside the map: unknown, not blocked
    with pytest.raises(ValueError):
        build_local_map(np.ones(7), POSE)
    with pytest.raises(ValueError):
        m.classes[0, 0] = 0  # read-only


def test_plot_local_map_png(tmp_path):
    from vinescout.viz.localmap import plot_local_map, save_local_map

    r = np.array([1.2, 1.5, 2.0, 2.5, np.inf, 0.9, np.nan, 3.0])
    m = build_local_map(r, POSE, np.array([[0.0, 0.05], [4.0, 0.05]]))
    local = np.array([[20, 0], [22, 5], [25, 15], [20, 39]])
    ax = plot_local_map(m, local_path=local, global_path=np.array([[20, 0], [20, 39]]), title="t")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"obstacle", "safety area", "free", "unknown", "global path", "source", "destination"} <= set(labels)
    out = save_local_map(tmp_path / "sub" / "lm.png", m, local_path=local)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_from_frame_in_a_vineyard_aisle():
    from vinescout.sensing.localmap import local_map_from_frame
    from vinescout.world import generate_vineyard

    # a barrel in the aisle 1.5 m ahead of a drone flying east along it
    world = generate_vineyard("env3")
    y = 3.2  # aisle centre between the first two rows (1.8 m and 4.6 m)
    world = world.with_barrels((Circle(11.5 + BARREL_RADIUS, y, BARREL_RADIUS, 1.2),))
    sensor = ToFSensor(TOF, np.random.default_rng(0))
    frame = sensor.scan(RayScene.from_world(world), Pose(10.0, y, 1.0, 0.0))
    path = np.array([[2.0, y], [38.0, y]])
    m = local_map_from_frame(frame, path)
    ref = build_local_map(sensor.row(frame, 3), frame.pose, path)
    np.testing.assert_array_equal(m.classes, ref.classes)
    assert path_blocked(m, path)
    assert m.classes[20, 0] == CellClass.GLOBAL_PATH
    assert np.all(m.classes[20, 14:17] == CellClass.OBSTACLE)  # 1.5 m +- the 11 % band


def test_waypoints_and_nonfinite_path_points():
    wp = np.array([[0.0, 0.05, 1.0, 0.0], [2.0, 0.05, 1.0, 0.0], [np.nan, np.nan, 1.0, 0.0], [3.0, 0.05, 1.0, 0.0]])
    m = build_local_map(np.full(8, np.inf), POSE, wp)
    cells = set(map(tuple, np.argwhere(m.classes == CellClass.GLOBAL_PATH)))
    assert cells == {(20, c) for c in range(21)}  # the segments touching the NaN are dropped


def test_spec_cell_count_is_rounded_and_bad_specs_are_refused():
    """A 2.3 m map of 0.1 m cells has 23 cells a side although 2.3 / 0.1 is 22.999...: the
    count is rounded, not truncated (a truncated count shrinks the map by a row and a
    column and moves the drone's cell). A negative safety margin, size, cell or band is
    refused."""
    spec = LocalMapSpec(size=2.3, cell=0.1)
    assert spec.n == 23 and spec.grid.shape == (23, 23) and spec.source_cell == (11, 0)
    assert build_local_map(np.full(8, np.inf), POSE, spec=spec).classes.shape == (23, 23)
    for bad in ({"safety_cells": -1}, {"size": 0.0}, {"cell": -0.1}, {"band_scale": -0.5}):
        with pytest.raises(ValueError, match="LocalMapSpec"):
            LocalMapSpec(**bad)


def test_cell_wedge_distance_intervals_exact_for_a_sensor_ahead_of_the_body_origin():
    """With the ToF mounted ``mount_x`` ahead of the body origin, distances are measured
    from the sensor, not from the origin: each cell centre's cached distance is its
    distance to (mount_x, 0), and the per-zone [dmin, dmax] bound a dense sampling of the
    cell's part inside the wedge, including the cells of column 0 that the sensor sits
    in or beside (0 for the two whose shared edge holds it)."""
    tof = ToFSpec(mount_x=0.05)
    spec = LocalMapSpec()
    g = _geometry(spec, tof)
    x, y = centres(spec)
    np.testing.assert_allclose(g["dist"], np.hypot(x - 0.05, y).ravel(), atol=1e-12)
    half = math.radians(tof.zone_width_deg) / 2
    s = np.arange(41) / 40 * 0.1
    ox, oy = np.meshgrid(s, s)
    rng = np.random.default_rng(1)
    cells = np.r_[np.arange(0, 1600, 40), rng.choice(1600, 60, replace=False)]  # column 0, then any
    for idx in cells:
        r, c = divmod(int(idx), 40)
        px = c * 0.1 - 0.05 + ox.ravel()
        py = r * 0.1 - 2.0 + oy.ravel()
        a = np.arctan2(py, px)
        d = np.hypot(px, py)
        for j, az in enumerate(tof.zone_azimuths()):
            inside = (np.abs(a - az) <= half) & (px >= 0)
            if inside.any() and np.ptp(a[inside]) > 0.02:
                assert g["dmin"][j, idx] <= d[inside].min() + 1e-9
                assert d[inside].max() - 1e-9 <= g["dmax"][j, idx] <= d[inside].max() + 0.01
                if idx not in (19 * 40, 20 * 40):  # the samples miss the apex in the sensor's cells
                    assert g["dmin"][j, idx] >= d[inside].min() - 0.01
    # the sensor lies on the edge between cells (19, 0) and (20, 0): every wedge starts in both
    np.testing.assert_array_equal(g["dmin"][:, [19 * 40, 20 * 40]], 0.0)


def test_free_space_of_a_no_target_zone_is_the_horizontal_max_range():
    """A zone that saw nothing is free up to the maximum range back-projected to the
    horizontal, max_range * cos(elevation): for the top row (19.7 deg up) that is 3.77 m,
    and the cells of the view between 3.77 m and 4 m stay unknown."""
    tof = ToFSpec()
    spec = LocalMapSpec(row=0)
    reach = tof.max_range * math.cos(tof.zone_elevations()[0])
    m = build_local_map(np.full(8, np.inf), POSE, spec=spec, tof=tof)
    x, y = centres(spec)
    d = np.hypot(x, y)
    in_view = _geometry(spec, tof)["zone"].reshape(40, 40) >= 0
    np.testing.assert_array_equal(m.classes == CellClass.FREE, in_view & (d < reach))
    assert np.any(in_view & (d >= reach) & (d < tof.max_range))


def test_from_frame_uses_the_specs_row_and_sensor():
    """``local_map_from_frame`` back-projects the row ``spec.row`` with the ``tof`` given:
    a barrel 2.5 m ahead, 1.2 m tall, is in row 3 (2.8 deg up) but under row 2 (8.4 deg
    up), and a 3 m sensor's empty zones are free to 3 m, not to the default 4 m."""
    from vinescout.sensing.localmap import local_map_from_frame

    world = World(BOUNDS, barrels=(Circle(2.5, 0.0, BARREL_RADIUS, 1.2),))
    tof = ToFSpec(max_range=3.0)
    frame = ToFSensor(tof).scan(RayScene.from_world(world), POSE)
    for row in (2, 3):
        spec = LocalMapSpec(row=row)
        m = local_map_from_frame(frame, spec=spec, tof=tof)
        np.testing.assert_array_equal(m.classes, build_local_map(ToFSensor.row(frame, row), POSE, spec=spec,
                                                                 tof=tof).classes)
        assert np.any(m.classes == CellClass.OBSTACLE) == (row == 3)
    x, y = centres()
    m2 = local_map_from_frame(frame, spec=LocalMapSpec(row=2), tof=tof)
    assert np.all(np.hypot(x, y)[m2.classes == CellClass.FREE] < 3.0)


def test_float32_map_keeps_the_specs_band_scale():
    """The float32 reference build scales the obstacle band by ``band_scale`` as the
    float64 one does: for these ranges the two maps agree cell for cell at band scales
    0, 1 and 2, and the three maps differ."""
    r = np.array([1.2, 1.5, 2.0, 2.5, np.inf, 0.9, np.nan, 3.0])
    maps = []
    for band in (0.0, 1.0, 2.0):
        spec = LocalMapSpec(band_scale=band)
        m32 = build_local_map(r, POSE, spec=spec, float32=True)
        np.testing.assert_array_equal(m32.classes, build_local_map(r, POSE, spec=spec).classes)
        maps.append(m32.classes)
    assert not np.array_equal(maps[0], maps[1]) and not np.array_equal(maps[1], maps[2])


def test_a_path_without_y_is_refused():
    """A global path must hold (x, y) points: a single column is refused with the argument
    named, not read past its end by the compiled raster."""
    with pytest.raises(ValueError, match="global_path_xy"):
        build_local_map(np.full(8, np.inf), POSE, np.zeros((3, 1)))
