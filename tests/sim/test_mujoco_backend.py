"""The MuJoCo backend: hover and cruise of the controlled rigid body, closed-loop flights
(a waypoint square, a barrel passed with W), the ToF through ``mj_multiRay`` against the
analytic sensor model, and contact naming. Closed-loop flights use the episode defaults,
as the kinematic backend does.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from tests.sim.conftest import aisle_world, straight_plan
from vinescout.geometry import Pose, lookahead_yaw
from vinescout.planning.coverage import CoveragePlan, CoverageSpec
from vinescout.sensing.tof import RayScene, ToFSensor, ToFSpec, ZoneStatus
from vinescout.sim import DroneBackend, EndReason, EpisodeConfig, VelocityCommand, make_backend, run_episode
from vinescout.sim.backends.mujoco import MAX_GEOMS, MujocoBackend
from vinescout.world.model import BARREL_RADIUS, Circle, VineRow, World

pytest.importorskip("mujoco")  # the backend module itself imports without it

DT = 0.02
FLY = EpisodeConfig()


def _reset(world: World, pose: Pose, config: EpisodeConfig = EpisodeConfig(tof_noise=False)) -> MujocoBackend:
    be = MujocoBackend()
    be.reset(world, pose, config, ToFSpec(), np.random.default_rng(0))
    return be


def _fly(be: MujocoBackend, cmd: VelocityCommand, seconds: float) -> np.ndarray:
    """States (t, x, y, z, yaw, vx, vy, vz) at the control rate under a constant command."""
    out = []
    for _ in range(int(round(seconds / DT))):
        s = be.step(cmd, DT)
        out.append((s.t, s.x, s.y, s.z, s.yaw, s.vx, s.vy, s.vz))
    return np.array(out)


def square_plan(side: float = 4.0, step: float = 0.1, gap: float = 0.6) -> tuple[CoveragePlan, np.ndarray]:
    """Counter-clockwise round a side x side square from the middle of its bottom edge,
    ending ``gap`` short of the start (four corners); waypoints every side/2 and at the end."""
    h = side / 2
    corners = np.array([[h, 0.0], [side, 0.0], [side, side], [0.0, side], [0.0, 0.0], [h - gap, 0.0]])
    pts = [corners[0]]
    for a, b in zip(corners[:-1], corners[1:]):
        n = max(1, int(round(np.linalg.norm(b - a) / step)))
        pts += [a + (b - a) * (i / n) for i in range(1, n + 1)]
    xy = np.array(pts)
    path = np.column_stack([xy, np.ones(len(xy)), lookahead_yaw(xy)])
    idx = np.unique(np.r_[np.arange(0, len(xy), int(round(h / step))), len(xy) - 1])
    return CoveragePlan(path[idx].copy(), path, idx, (), 0, 0, 0, CoverageSpec()), corners


def test_registered_and_a_drone_backend():
    be = make_backend("mujoco")
    assert isinstance(be, MujocoBackend) and isinstance(be, DroneBackend) and be.name == "mujoco"


# --- (1) hover and cruise ------------------------------------------------------------------

def test_hover_holds_position_altitude_and_yaw():
    be = _reset(World((-5, -5, 5, 5)), Pose(1.0, 2.0, 1.0, 0.7))
    tr = _fly(be, VelocityCommand(0.0, 0.0, 1.0, 0.7), 2.0)
    assert tr[-1, 0] == pytest.approx(2.0)
    assert np.hypot(tr[:, 1] - 1.0, tr[:, 2] - 2.0).max() < 0.02
    assert np.abs(tr[:, 3] - 1.0).max() < 0.02
    assert np.abs(tr[:, 4] - 0.7).max() < 0.01
    assert be.collision() is None


def test_recovers_from_a_push():
    """A sideways, downward push: the drone stops and climbs back (catches sign errors
    that a drone at rest never exercises)."""
    be = _reset(World((-5, -5, 5, 5)), Pose(0.0, 0.0, 1.0, 0.0))
    be.data.qvel[:3] = (0.3, -0.4, -0.3)
    tr = _fly(be, VelocityCommand(0.0, 0.0, 1.0, 0.0), 6.0)
    assert tr[:, 3].min() > 0.9
    end = tr[-1]
    assert math.hypot(end[5], end[6]) < 0.03 and abs(end[3] - 1.0) < 0.01 and abs(end[4]) < 0.01
    assert np.hypot(tr[:, 1], tr[:, 2]).max() < 0.6  # it brakes rather than drifting off


def test_tracks_cruise_speed_with_small_overshoot_and_holds_altitude():
    be = _reset(World((-5, -5, 20, 5)), Pose(0.0, 0.0, 1.0, 0.0))
    tr = _fly(be, VelocityCommand(1.0, 0.0, 1.0, 0.0), 8.0)
    vx = tr[:, 5]
    assert vx.max() < 1.08  # measured 1.05
    assert tr[np.argmax(vx >= 0.9), 0] < 1.8  # measured 1.4 s to 90 %
    assert np.abs(vx[-100:] - 1.0).max() < 0.01  # the drag is fed forward
    assert np.abs(tr[:, 2]).max() < 0.01 and np.abs(tr[:, 3] - 1.0).max() < 0.02
    stop = _fly(be, VelocityCommand(0.0, 0.0, 1.0, 0.0), 6.0)
    assert stop[:, 5].min() > -0.08 and abs(stop[-1, 5]) < 0.01


# --- (2) closed loop: a waypoint square with B ---------------------------------------------

def test_flies_a_waypoint_square_with_blind():
    plan, corners = square_plan()
    r = run_episode(World((-3, -3, 7, 7)), plan, "B", backend="mujoco", config=FLY)
    assert r.end_reason is EndReason.COMPLETE and r.backend == "mujoco", r.metrics()
    assert r.waypoints_reached == r.waypoints_total == 9 and not r.collided
    line = shapely.LineString(corners)
    xte = max(line.distance(shapely.Point(x, y)) for x, y in r.trajectory[:, 1:3])
    assert xte < 0.5  # measured 0.39 m, at the corners (1 m/s into a 90 deg turn)
    assert np.abs(r.trajectory[:, 3] - 1.0).max() < 0.05
    assert r.flight_time_s < 35.0  # measured 25 s for 14 m: slow yaw at the corners


# --- (3) closed loop: W passes a barrel ----------------------------------------------------

def test_local_astar_passes_a_barrel_without_contact():
    world = aisle_world(barrels=((5.0, 1.85),))
    r = run_episode(world, straight_plan(0.5, 12.5, 1.4, spacing=3.0), "W", backend="mujoco", config=FLY)
    assert r.end_reason is EndReason.COMPLETE and r.collision_with is None, r.metrics()
    assert r.replans >= 1
    tr = r.trajectory
    clearance = np.hypot(tr[:, 1] - 5.0, tr[:, 2] - 1.85).min() - BARREL_RADIUS
    assert clearance > 0.15  # measured 0.30 m from the barrel's surface to the centre
    assert tr[:, 2].min() > 0.3 + 0.065  # clear of row 0's canopy (its edge at y = 0.3)


# --- (4) ToF through mj_multiRay -----------------------------------------------------------

TOF_POSES = [Pose(3.0, 1.4, 1.0, 0.0), Pose(3.0, 1.0, 1.0, 0.3), Pose(6.0, 1.4, 1.0, 2.5), Pose(4.2, 0.8, 0.4, 0.5),
             Pose(3.0, 2.2, 1.6, -0.7)]


@pytest.mark.parametrize("pose", TOF_POSES)
def test_tof_agrees_with_the_analytic_sensor(pose):
    world = aisle_world(barrels=((5.0, 1.85),))
    world = World(world.bounds, world.rows, (Circle(7.0, 0.0, 0.05, 1.8), Circle(7.0, 2.8, 0.05, 1.8)),
                  world.barrels)
    be = _reset(world, pose)
    frame = be.scan()
    ref = ToFSensor(ToFSpec(), rng=None)
    true = ref.true_ranges(RayScene.from_world(world), pose)
    expect = ref.scan(RayScene.from_world(world), pose)
    np.testing.assert_array_equal(frame.status, expect.status)
    valid = frame.status == ZoneStatus.VALID
    assert valid.sum() >= 30
    assert np.abs(frame.distances[valid] - true[valid]).max() < 0.01
    assert np.isnan(frame.distances[~valid]).all()
    assert frame.pose == be.state.pose


def test_tof_rays_tilt_with_the_body():
    """Pitched nose-down by 20 deg in an empty world, the zones see the ground at the range
    of their steepest sub-ray, rotated with the body; at 1 m the level drone sees the
    ground within 4 m in its two bottom rows only."""
    be = _reset(World((-5, -5, 5, 5)), Pose(0.0, 0.0, 1.0, 0.0))
    pitch = math.radians(20.0)
    be.data.qpos[3:7] = (math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0)  # +pitch about body y: nose down
    frame = be.scan()
    s = ToFSensor(ToFSpec())
    el, az = np.meshgrid(s._el, s._az, indexing="ij")
    dz = -np.sin(pitch) * np.cos(el) * np.cos(az) + np.cos(pitch) * np.sin(el)  # world z of each sub-ray
    d = np.where(dz < 0, 1.0 / np.maximum(-dz, 1e-12), np.inf)
    d[d > 4.0] = np.inf
    expect = d.reshape(8, 3, 8, 3).min(axis=(1, 3))
    seen = np.isfinite(expect)
    np.testing.assert_array_equal(frame.status == ZoneStatus.VALID, seen)
    assert np.abs(frame.distances[seen] - expect[seen]).max() < 1e-6
    level = _reset(World((-5, -5, 5, 5)), Pose(0.0, 0.0, 1.0, 0.0)).scan()
    assert (level.status[:6] == ZoneStatus.NO_TARGET).all() and (level.status[6:] == ZoneStatus.VALID).all()
    assert seen.sum() > 32


def test_tof_noise_follows_the_sensor_spec_and_the_seed():
    world = aisle_world()
    pose = Pose(3.0, 1.4, 1.0, 0.4)
    frames = []
    for _ in range(2):
        be = MujocoBackend()
        be.reset(world, pose, EpisodeConfig(), ToFSpec(), np.random.default_rng(7))
        frames.append(be.scan())
    np.testing.assert_array_equal(frames[0].distances, frames[1].distances)  # same seed, same frame
    true = ToFSensor(ToFSpec()).true_ranges(RayScene.from_world(world), pose)
    valid = frames[0].status == ZoneStatus.VALID
    z = (frames[0].distances[valid] - true[valid]) / ToFSpec().sigma(true[valid])
    assert valid.sum() >= 40 and 0.6 < z.std() < 1.4 and abs(z.mean()) < 0.5 and np.abs(z).max() < 5


# --- (5) contacts --------------------------------------------------------------------------

def test_collision_names_the_obstacle():
    world = World((-1, -1, 15, 4), rows=(VineRow((0.0, 0.0), (14.0, 0.0), 0.6), VineRow((0.0, 2.8), (14.0, 2.8), 0.6)),
                  posts=(Circle(7.0, 2.8, 0.05, 1.8), Circle(10.0, 1.4, 0.05, 1.8)),
                  barrels=(Circle(5.0, 1.85, BARREL_RADIUS, 1.2),))
    for pose, expect in [(Pose(5.0, 1.85, 1.0), "barrel 0"), (Pose(5.0 - BARREL_RADIUS - 0.045, 1.85, 1.0), "barrel 0"),
                         (Pose(3.0, 2.8 - 0.3 - 0.04, 1.0), "row 1"), (Pose(10.04, 1.4, 1.0), "post 1"),
                         (Pose(12.0, 1.4, 0.005), "ground"), (Pose(3.0, 1.4, 1.0), None),
                         (Pose(5.0 - BARREL_RADIUS - 0.08, 1.85, 1.0), None)]:
        assert _reset(world, pose).collision() == expect, pose


def test_flying_into_a_barrel_is_a_contact():
    world = aisle_world(barrels=((5.0, 1.4),))
    r = run_episode(world, straight_plan(0.5, 12.5, 1.4), "B", backend="mujoco", config=FLY)
    assert r.end_reason is EndReason.COLLISION and r.collision_with == "barrel 0"
    # the rotors reach 6.5 cm ahead along the diagonals; the frame leads a little less
    assert 5.0 - BARREL_RADIUS - 0.07 <= r.trajectory[-1, 1] <= 5.0 - BARREL_RADIUS - 0.03


def test_a_graze_within_one_control_step_counts():
    """At 5 m/s a rotor tip brushes a post mid-step and the drone is deflected clear by
    the step's end: the contact still counts."""
    world = World((-1, -1, 3, 3), posts=(Circle(0.0, 0.0, 0.05, 1.8),))
    be = _reset(world, Pose(-(0.05 + 0.0325 + 0.019 - 0.004), -0.1, 1.0))
    be.data.qvel[1] = 5.0
    s = be.step(VelocityCommand(0.0, 5.0, 1.0, 0.0), DT)
    assert s.y > -0.02  # past the point of contact
    assert be.collision() == "post 0"
    assert _reset(world, Pose(s.x, s.y, s.z, s.yaw)).collision() is None  # clear where it ended


def test_a_world_beyond_the_geom_limit_is_refused():
    barrels = tuple(Circle(0.5 * (i % 200), 0.5 * (i // 200), 0.1, 1.0) for i in range(MAX_GEOMS))
    with pytest.raises(ValueError, match=f"MAX_GEOMS = {MAX_GEOMS}"):
        _reset(World((-1, -1, 101, 101), barrels=barrels), Pose(0.0, 0.0, 1.0))
