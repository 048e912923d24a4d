"""One sortie end to end: fly, film, detect, locate. A cluster of beetles is put where the
drone's side camera must pass it; the chain camera -> frame -> detector -> ray must put
the detections back on those beetles."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from vinescout.mission.explore import DetectionSettings, SortieTask, fly_sortie, poses_at, sub_plan
from vinescout.mission.pests import Infestation
from vinescout.planning.coverage import plan_coverage
from vinescout.sensing.camera import DEFAULT_RIG
from vinescout.sim.types import EpisodeConfig
from vinescout.world import generate_vineyard


def _cluster_beside(world, plan, n=12, z=1.0):
    """Beetles on the canopy face next to a waypoint in the middle of the first aisle."""
    wp = plan.waypoints[len(plan.waypoints) // 6, :2]
    row = min(world.rows, key=lambda r: r.centerline.distance(shapely.Point(wp)))
    c = np.asarray(row.centerline.interpolate(row.centerline.project(shapely.Point(wp))).coords[0])
    u = np.subtract(row.end, row.start) / row.centerline.length
    normal = np.sign(np.dot(wp - c, [-u[1], u[0]])) * np.array([-u[1], u[0]])
    along = np.linspace(-0.3, 0.3, n)
    xy = c + along[:, None] * u + normal * row.canopy_width / 2
    return Infestation(
        plant_xy=c[None], plant_row=np.array([world.rows.index(row)]), plant_species=("popillia_japonica",),
        beetle_plant=np.zeros(n, np.int64), beetle_xyz=np.column_stack([xy, np.full(n, z)]),
        beetle_normal=np.column_stack([np.tile(normal, (n, 1)), np.zeros(n)]), beetle_length_m=np.full(n, 0.011),
        beetle_angle_deg=np.linspace(0, 330, n))


def _task(world, plan, pests, planner="B", first=0):
    return SortieTask(0, 0, 0, world, plan, first, planner, "kinematic", 3, EpisodeConfig(), pests,
                      world.obstacle_union, shapely.union_all([r.footprint for r in world.rows]), DEFAULT_RIG,
                      DetectionSettings(empty_frames=6))


@pytest.fixture(scope="module")
def flown():
    world = generate_vineyard("env2")
    plan = plan_coverage(world)
    pests = _cluster_beside(world, plan)
    return world, plan, pests, fly_sortie(_task(world, plan, pests))


def test_beetles_passed_at_camera_height_are_seen_detected_and_put_back_on_the_canopy(flown):
    world, plan, pests, r = flown
    assert r.complete
    assert r.frames["popillia_in_view"] > 0
    located = [d for d in r.detections if d["label"] == "popillia_japonica" and d["x"] is not None]
    assert located, r.frames
    xy = np.array([(d["x"], d["y"]) for d in located])
    dist = np.linalg.norm(xy[:, None] - pests.beetle_xyz[None, :, :2], axis=2).min(axis=1)
    assert dist.max() < 0.01  # within a centimetre of a real beetle, on its canopy face
    assert r.thumbnails and all(d["frame"] in r.thumbnails for d in located)


def test_beetles_above_the_camera_band_are_not_seen(flown):
    world, plan, _, _ = flown
    high = _cluster_beside(world, plan, z=1.5)
    r = fly_sortie(_task(world, plan, high))
    assert r.frames["popillia_in_view"] == 0 and not [d for d in r.detections if not d["empty_frame"]]


def test_a_row_between_camera_and_beetles_hides_them(flown):
    world, plan, pests, _ = flown
    flipped = Infestation(pests.plant_xy, pests.plant_row, pests.plant_species, pests.beetle_plant,
                          pests.beetle_xyz, -pests.beetle_normal, pests.beetle_length_m, pests.beetle_angle_deg)
    r = fly_sortie(_task(world, plan, flipped))  # the same beetles on the face turned away from the aisle
    assert r.frames["popillia_in_view"] == 0


def test_a_row_between_the_camera_and_a_face_turned_toward_it_hides_it(flown):
    """Beetles on the face of the second row out from the aisle, the face that looks toward
    the drone, pass the facing test and lie within the camera's 4 m; only the row in
    between hides them (line of sight)."""
    world, plan, pests, _ = flown
    c, n = pests.plant_xy[0], pests.beetle_normal[0, :2]
    aisle = c + n * 1.4  # the flown aisle's midline beside the cluster
    second = [r for r in world.rows if abs(r.centerline.distance(shapely.Point(aisle)) - 4.2) < 0.05]
    assert second, "no second row out from the aisle beside the cluster"
    row = second[0]
    cb = np.asarray(row.centerline.interpolate(row.centerline.project(shapely.Point(aisle))).coords[0])
    m = np.sign(np.dot(aisle - cb, n)) * n  # outward normal of its face toward the drone
    xy = pests.beetle_xyz[:, :2] - pests.beetle_xyz[0, :2] + cb + m * row.canopy_width / 2
    hidden = Infestation(pests.plant_xy, pests.plant_row, pests.plant_species, pests.beetle_plant,
                         np.column_stack([xy, pests.beetle_xyz[:, 2]]), np.column_stack([np.tile(m, (len(xy), 1)),
                                                                                         np.zeros(len(xy))]),
                         pests.beetle_length_m, pests.beetle_angle_deg)
    assert abs(float(np.dot(aisle - xy[0], m))) == pytest.approx(4.2 - row.canopy_width / 2, abs=0.05)  # 3.9 m: in range
    r = fly_sortie(_task(world, plan, hidden))
    assert r.frames["popillia_in_view"] == 0


def test_empty_frames_are_sampled_and_counted(flown):
    r = flown[3]
    assert r.frames["frames_empty_sampled"] == 6
    assert r.frames["frames"] >= r.frames["frames_with_beetles"] + r.frames["frames_empty_sampled"]


def test_a_re_flight_starts_at_its_waypoint(flown):
    world, plan, pests, _ = flown
    k = len(plan.waypoints) // 2
    part = sub_plan(plan, k)
    assert np.array_equal(part.waypoints, plan.waypoints[k:])
    assert np.array_equal(part.path[part.waypoint_index], plan.waypoints[k:])
    r = fly_sortie(_task(world, plan, pests, first=k))
    assert r.first_waypoint == k and len(r.reached_t) == len(plan.waypoints) - k
    assert np.linalg.norm(r.trajectory[0, 1:3] - plan.waypoints[k, :2]) < 0.05


def test_poses_interpolate_yaw_across_the_wrap():
    traj = np.array([[0.0, 0, 0, 1, np.pi - 0.1], [1.0, 1, 0, 1, -np.pi + 0.1]])
    p = poses_at(traj, np.array([0.5]))
    assert abs(abs(np.angle(np.exp(1j * p[0, 3]))) - np.pi) < 1e-9


def test_detections_are_placed_from_the_pose_estimate_not_the_truth(flown):
    world, plan, pests, exact = flown
    import dataclasses

    noisy_task = dataclasses.replace(_task(world, plan, pests), episode=EpisodeConfig(pose_noise_xy=0.05))
    noisy = fly_sortie(noisy_task)
    located = [d for d in noisy.detections if d["label"] == "popillia_japonica" and d["x"] is not None]
    assert located
    xy = np.array([(d["x"], d["y"]) for d in located])
    err = np.linalg.norm(xy[:, None] - pests.beetle_xyz[None, :, :2], axis=2).min(axis=1)
    assert err.max() > 0.005  # 5 cm of pose noise shows in where the beetles are put


def test_a_drifting_camera_pose_error_is_one_slow_process():
    """With a correlation time the camera's error is one process over its frame times:
    frames 0.15 s apart are off by nearly the same vector (white errors change by about
    sqrt(2) of their spread from one frame to the next); none without noise or drift."""
    from vinescout.mission.explore import _drift

    times = np.arange(0.0, 300.0, 1 / 6.8)
    e = _drift(times, EpisodeConfig(pose_noise_xy=0.05, pose_noise_yaw=0.01, pose_noise_tau_s=10.0),
               np.random.default_rng(0))
    assert e.shape == (len(times), 3)
    assert np.std(e[:, 0]) == pytest.approx(0.05, rel=0.3)
    assert np.std(np.diff(e[:, 0])) < 0.2 * np.std(e[:, 0])
    assert _drift(times, EpisodeConfig(pose_noise_xy=0.05), np.random.default_rng(0)) is None


def test_detections_are_placed_from_the_drifting_estimate_when_it_drifts(flown):
    """Each located frame's pose is the true one plus the camera's drift at that frame
    (blind B flies the same route whatever the noise, and the images are the same)."""
    world, plan, pests, exact = flown
    import dataclasses

    from vinescout.mission.explore import _drift
    from vinescout.sensing import camera as cam_model

    episode = EpisodeConfig(pose_noise_xy=0.05, pose_noise_tau_s=5.0)
    task = dataclasses.replace(_task(world, plan, pests), episode=episode)
    r = fly_sortie(task)
    truth = {d["frame"]: np.array(d["pose"]) for d in exact.detections}
    assert {d["frame"] for d in r.detections} == truth.keys() and truth
    for d in r.detections:
        c, k = (int(v) for v in d["frame"].split("c")[1].split("f"))
        cam = DEFAULT_RIG[c]
        times = cam_model.frame_times(0.0, float(exact.trajectory[-1, 0]), cam.fps)
        e = _drift(times, episode, np.random.default_rng([task.seed, task.area, task.sortie, c, 1, 11]))[k]
        assert np.allclose(np.array(d["pose"]) - truth[d["frame"]], [e[0], e[1], 0.0, e[2]], atol=2e-3), d["frame"]
