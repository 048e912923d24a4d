"""VL53L5CX model: zone geometry, exact ray casting, statuses and noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from vinescout.geometry import Pose
from vinescout.sensing.tof import RayScene, ToFSensor, ToFSpec, ZoneStatus, cast_fan, cast_rays, zone_directions
from vinescout.world import BARREL_RADIUS, Circle, VineRow, World, generate_vineyard

BOUNDS = (-10.0, -10.0, 10.0, 10.0)
CENTRE = ToFSpec(subrays=1)


def wall_world(x_front: float, height: float = 3.0, thickness: float = 0.2) -> World:
    """A long wall perpendicular to +x whose front face is at ``x_front``."""
    xc = x_front + thickness / 2
    return World(BOUNDS, rows=(VineRow((xc, -8.0), (xc, 8.0), thickness, height),))


def test_zone_directions_layout():
    d = zone_directions(ToFSpec())
    assert d.shape == (8, 8, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    assert np.all(d[:4, :, 2] > 0) and np.all(d[4:, :, 2] < 0)  # row 0 is the top row
    assert np.all(d[:, :4, 1] > 0) and np.all(d[:, 4:, 1] < 0)  # col 0 is the leftmost
    # the 4th row from the top looks 2.8125 deg up
    np.testing.assert_allclose(np.degrees(np.arcsin(d[3, :, 2])), 2.8125)
    # corner of the azimuth/elevation grid: the datasheet's ~63 deg diagonal
    h = math.radians(22.5)
    diag = 2 * math.degrees(math.acos(math.cos(h) * math.cos(h)))
    assert abs(diag - ToFSpec().fov_diagonal_deg) < 0.5


def test_wall_distances_exact():
    sensor = ToFSensor(CENTRE)  # noise-free, zone centres
    frame = sensor.scan(RayScene.from_world(wall_world(1.9)), Pose(0.0, 0.0, 1.0, 0.0))
    expected = 1.9 / zone_directions(CENTRE)[..., 0]  # slant range to the plane x = 1.9
    assert np.all(frame.status == ZoneStatus.VALID)
    np.testing.assert_allclose(frame.distances, expected, rtol=1e-12)


def test_wall_distances_rotated_pose():
    sensor = ToFSensor(CENTRE)
    # wall faces +x at x = 1.9; drone at (1.9 - 1.5, 0) looking at it with yaw 0, then
    # the same geometry rotated: wall along x at y = 2.0 and drone looking north.
    w = World(BOUNDS, rows=(VineRow((-8.0, 2.1), (8.0, 2.1), 0.2, 3.0),))
    frame = sensor.scan(w, Pose(0.3, 0.5, 1.0, math.pi / 2))
    np.testing.assert_allclose(frame.distances, 1.5 / zone_directions(CENTRE)[..., 0], rtol=1e-9)


def test_circle_distances_exact():
    scene = RayScene.from_parts(circles=[(3.0, 0.5, 0.2, 2.0)])
    o = np.array([[0.0, 0.0], [0.0, 0.4], [0.0, 0.75]])
    a = np.array([math.atan2(0.5, 3.0), 0.0, 0.0])
    d = cast_rays(scene, o, a, 4.0, z=1.0)
    assert d[0] == pytest.approx(math.hypot(3.0, 0.5) - 0.2, abs=1e-12)
    assert d[1] == pytest.approx(3.0 - math.sqrt(0.2**2 - 0.1**2), abs=1e-12)
    assert d[2] == math.inf  # passes 0.25 m from the centre: misses


def test_pitch_and_top_face():
    # a low box (0.5 m) from x = 1 to 10: a ray descending at 20 deg passes over its front
    # edge (z = 0.64 there) and lands on its top
    box = Polygon([(1, -1), (10, -1), (10, 1), (1, 1)])
    scene = RayScene.from_parts([box], [0.5])
    p = math.radians(-20)
    d = cast_rays(scene, np.zeros((1, 2)), np.zeros(1), 4.0, z=1.0, pitch=p)
    assert d[0] == pytest.approx(0.5 / math.sin(-p), abs=1e-12)
    # level ray at 1 m passes over it; at 0.3 m hits its front face
    assert cast_rays(scene, np.zeros((1, 2)), np.zeros(1), 4.0, z=1.0)[0] == math.inf
    assert cast_rays(scene, np.zeros((1, 2)), np.zeros(1), 4.0, z=0.3)[0] == pytest.approx(1.0)
    # rising ray from 0.3 m: at x = 1 it is at 0.3 + tan(10 deg) = 0.476 < 0.5: front face
    d = cast_rays(scene, np.zeros((1, 2)), np.zeros(1), 4.0, z=0.3, pitch=math.radians(10))
    assert d[0] == pytest.approx(1.0 / math.cos(math.radians(10)))


def test_ground_hit_and_max_range():
    empty = World(BOUNDS)
    o = np.zeros((1, 2))
    p = math.radians(-30)
    assert cast_rays(empty, o, np.zeros(1), 4.0, z=1.0, pitch=p)[0] == pytest.approx(2.0)
    assert cast_rays(empty, o, np.zeros(1), 4.0, z=1.0, pitch=math.radians(-10))[0] == math.inf  # 5.76 m


def test_row4_never_sees_ground_at_1m():
    for spec in (CENTRE, ToFSpec()):
        frame = ToFSensor(spec).scan(World(BOUNDS), Pose(0.0, 0.0, 1.0, 0.3))
        assert np.all(frame.status[:4] == ZoneStatus.NO_TARGET)  # rows looking up
        assert np.all(frame.status[3] == ZoneStatus.NO_TARGET)
        # bottom row (19.7 deg down) sees the ground at 1 / sin(el)
        assert np.all(frame.status[7] == ZoneStatus.VALID)
    frame = ToFSensor(CENTRE).scan(World(BOUNDS), Pose(0.0, 0.0, 1.0, 0.0))
    np.testing.assert_allclose(frame.distances[7], 1.0 / math.sin(math.radians(19.6875)))


def test_short_barrel_invisible_to_upper_rows_tall_barrel_seen():
    pose = Pose(0.0, 0.0, 1.0, 0.0)
    front = 1.5
    for spec in (CENTRE, ToFSpec()):
        sensor = ToFSensor(spec)
        short = World(BOUNDS, barrels=(Circle(front + BARREL_RADIUS, 0.0, BARREL_RADIUS, 0.8),))
        tall = World(BOUNDS, barrels=(Circle(front + BARREL_RADIUS, 0.0, BARREL_RADIUS, 1.2),))
        fs, ft = sensor.scan(short, pose), sensor.scan(tall, pose)
        assert np.all(fs.status[:4] == ZoneStatus.NO_TARGET)
        assert np.all(np.isnan(sensor.row(fs, 3)) | np.isinf(sensor.row(fs, 3)))
        assert np.all(ft.status[3, 3:5] == ZoneStatus.VALID)  # centre zones of row 4 see it
        assert abs(ft.distances[3, 3] - front) < 0.05
        assert ft.status[0, 3] == ZoneStatus.NO_TARGET  # top row passes over 1.2 m
        assert np.any(fs.status[6:, 3] == ZoneStatus.VALID)  # the short one is seen low down


def test_no_target_beyond_max_range():
    sensor = ToFSensor(CENTRE, np.random.default_rng(0))
    far = sensor.scan(wall_world(4.5), Pose(0.0, 0.0, 1.0, 0.0))
    assert np.all(far.status[:6] == ZoneStatus.NO_TARGET)  # rows 6, 7 see the ground
    assert np.all(np.isnan(far.distances[:6]))
    row = sensor.row(far, 3)
    assert np.all(np.isposinf(row))
    near = ToFSensor(CENTRE).scan(wall_world(3.9), Pose(0.0, 0.0, 1.0, 0.0))
    assert np.all(near.status[3, 2:6] == ZoneStatus.VALID)
    assert np.all(near.status[3, [0, 7]] == ZoneStatus.NO_TARGET)  # 3.9 / cos 19.7 deg > 4 m


def test_invalid_when_too_close():
    sensor = ToFSensor(CENTRE)
    frame = sensor.scan(wall_world(0.01), Pose(0.0, 0.0, 1.0, 0.0))
    assert np.all(frame.status[3, 2:6] == ZoneStatus.INVALID)
    assert np.all(np.isnan(sensor.row(frame, 3)[2:6]))


def test_noise_statistics_match_spec():
    spec = CENTRE
    rng = np.random.default_rng(12345)
    sensor = ToFSensor(spec, rng)
    for x, sigma_of in ((1.9, lambda d: 0.11 * d / 2), (0.1, lambda d: 0.015 / 2 + 0 * d)):
        scene = RayScene.from_world(wall_world(x))
        pose = Pose(0.0, 0.0, 1.0, 0.0)
        true = ToFSensor(spec).scan(scene, pose).distances[2:6]
        meas = np.stack([sensor.scan(scene, pose).distances[2:6] for _ in range(400)])
        z = (meas - true) / sigma_of(true)
        assert abs(z.mean()) < 0.05
        assert abs(z.std() - 1.0) < 0.05


def test_nonconvex_polygon_is_exact():
    # an L-shaped footprint; a ray down the notch must pass through it
    L = Polygon([(2, -1), (4, -1), (4, 1), (3, 1), (3, 0), (2, 0)])
    scene = RayScene.from_parts([L], [2.0])
    o = np.array([[0.0, 0.5], [0.0, -0.5]])
    d = cast_rays(scene, o, np.zeros(2), 4.0, z=1.0)
    np.testing.assert_allclose(d, [3.0, 2.0])


def test_fan_matches_single_rays():
    world = generate_vineyard("env2")
    barrels = (Circle(5.0, 3.6, BARREL_RADIUS, 0.9), Circle(6.5, 2.6, BARREL_RADIUS, 1.2))
    scene = RayScene.from_world(world.with_barrels(barrels))
    origin = np.array([4.0, 3.2])
    yaws = np.linspace(-1.2, 1.2, 37)
    pitches = np.linspace(-0.6, 0.6, 11)
    fan = cast_fan(scene, origin, yaws, pitches, 4.0, z=1.0)
    P, Y = np.meshgrid(pitches, yaws, indexing="ij")
    single = cast_rays(scene, origin[None], Y.ravel(), 4.0, z=1.0, pitch=P.ravel()).reshape(P.shape)
    np.testing.assert_array_equal(fan, single)
    assert np.isfinite(fan).any() and np.isinf(fan).any()


def test_multipolygon_footprint():
    from shapely.geometry import MultiPolygon, box

    mp = MultiPolygon([box(2, -1, 2.5, -0.1), box(3, 0.1, 3.5, 1)])
    scene = RayScene.from_parts([mp], [2.0])
    d = cast_rays(scene, np.array([[0.0, -0.5], [0.0, 0.5], [0.0, 0.0]]), np.zeros(3), 4.0)
    np.testing.assert_allclose(d, [2.0, 3.0, np.inf])


def test_polygon_hits_match_shapely():
    """Level rays against random convex and non-convex footprints: same first hit as a
    shapely line intersection."""
    from shapely import affinity
    from shapely.geometry import LineString, Point

    rng = np.random.default_rng(5)
    shapes = []
    for _ in range(12):
        b = Polygon([(0, 0), (rng.uniform(0.2, 1.5), 0), (rng.uniform(0.2, 1.5), rng.uniform(0.2, 1.5)),
                     (0, rng.uniform(0.2, 1.5))])
        if rng.random() < 0.5:  # carve a notch: non-convex
            b = b.difference(Polygon([(0.1, 0.1), (0.5, 0.1), (0.5, 2), (0.1, 2)]))
        b = affinity.rotate(b, rng.uniform(0, 360), origin=(0, 0))
        shapes.append(affinity.translate(b, *rng.uniform(-3, 3, 2)))
    scene = RayScene.from_parts(shapes, [2.0] * len(shapes))
    union = shapely.union_all(shapes)
    angles = np.linspace(-np.pi, np.pi, 181, endpoint=False)
    origin = np.array([0.0, 0.0])
    if union.contains(Point(0, 0)):
        return
    d = cast_rays(scene, origin[None], angles, 6.0, z=1.0)
    for a, got in zip(angles, d):
        seg = LineString([(0, 0), (6 * math.cos(a), 6 * math.sin(a))])
        hit = seg.intersection(union)
        want = math.inf if hit.is_empty else shapely.distance(Point(0, 0), hit)
        assert got == pytest.approx(want, abs=1e-9)
