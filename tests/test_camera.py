"""The camera model: projection, rays, occlusion by rows, georeferencing onto canopy faces."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely

from vinescout.geometry import Pose
from vinescout.sensing.camera import (
    DEFAULT_RIG,
    CameraError,
    CameraSpec,
    apparent_length_px,
    check_rig,
    frame_times,
    georeference,
    imaged_fraction,
    line_of_sight,
    pixel_rays,
    project,
)
from vinescout.world.model import VineRow

# Two rows 2.8 m apart along x, canopy 0.6 m wide: the aisle midline is y = 0, the faces
# that look into it are y = +-1.1, the far faces y = +-1.7.
ROWS = [VineRow((-20.0, 1.4), (20.0, 1.4), 0.6).footprint, VineRow((-20.0, -1.4), (20.0, -1.4), 0.6).footprint]
WIDE = CameraSpec(hfov_deg=60.0)


def test_projection_round_trips_through_pixel_rays():
    rng = np.random.default_rng(0)
    pose = (1.0, -2.0, 1.0, 0.7)
    cam = CameraSpec(hfov_deg=40.0, yaw_deg=75.0, pitch_deg=-12.0)
    origin, axes_dirs = pixel_rays(cam, pose, [[160.0, 120.0]])
    pts = origin + axes_dirs[0] * rng.uniform(0.5, 3.0, (50, 1)) + rng.normal(0, 0.2, (50, 3))
    proj = project(cam, pose, pts)
    assert proj.in_frame.any()
    o, d = pixel_rays(cam, pose, proj.uv)
    rel = pts - o
    off_ray = np.linalg.norm(rel - (rel * d).sum(axis=1, keepdims=True) * d, axis=1)
    assert off_ray.max() < 1e-9
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    # depth is along the optical axis: the centre pixel's ray has depth == range
    (centre_dir,) = pixel_rays(cam, pose, [[160.0, 120.0]])[1]
    p = o + 2.0 * centre_dir
    assert project(cam, pose, [p]).depth[0] == pytest.approx(2.0)
    assert project(cam, pose, [p]).uv[0] == pytest.approx([160.0, 120.0])


def test_left_camera_looks_along_body_plus_y():
    cam = CameraSpec(yaw_deg=90.0)
    for yaw in (0.0, 1.0, -2.5):
        pose = Pose(3.0, 4.0, 1.0, yaw)
        left = np.array([3.0 - 2 * math.sin(yaw), 4.0 + 2 * math.cos(yaw), 1.0])
        right = np.array([3.0 + 2 * math.sin(yaw), 4.0 - 2 * math.cos(yaw), 1.0])
        ahead = np.array([3.0 + 2 * math.cos(yaw), 4.0 + 2 * math.sin(yaw), 1.0])
        pr = project(cam, pose, [left, right, ahead])
        assert pr.in_frame.tolist() == [True, False, False]
        assert pr.uv[0] == pytest.approx([160.0, 120.0])
        assert pr.depth[0] == pytest.approx(2.0)
    assert project(CameraSpec(yaw_deg=-90.0), (0, 0, 1, 0), [[0, -2, 1]]).in_frame[0]


def test_image_axes_u_right_v_down():
    cam = CameraSpec(hfov_deg=60.0, yaw_deg=0.0)  # looking along +x from the origin
    pr = project(cam, (0, 0, 1, 0), [[2, -0.1, 1], [2, 0.1, 1], [2, 0, 1.1], [2, 0, 0.9]])
    (ur, _), (ul, _), (_, vu), (_, vd) = pr.uv
    assert ur > 160 > ul  # body right (-y) is image right
    assert vu < 120 < vd  # up is image top


def test_a_portrait_camera_spans_the_canopy_height_with_its_width():
    """Turned a quarter turn (+90), the image's u axis points down the canopy and v along the
    row to the right; at -90 the other way round; 180 mirrors both. The frame's extent on the
    canopy swaps, the share of the row framed follows the horizontal one, and projection and
    rays stay each other's inverse."""
    land = CameraSpec(hfov_deg=60.0, yaw_deg=0.0)  # looking along +x from (0, 0, 1): body right is -y
    pts = [[2, 0, 1.1], [2, 0, 0.9], [2, -0.1, 1], [2, 0.1, 1]]  # up, down, right, left of the axis
    up, down, right, left = project(dataclasses.replace(land, roll_deg=90.0), (0, 0, 1, 0), pts).uv
    assert down[0] > 160 > up[0] and up[1] == pytest.approx(120) == down[1]
    assert right[1] < 120 < left[1] and right[0] == pytest.approx(160)
    up, down, right, left = project(dataclasses.replace(land, roll_deg=-90.0), (0, 0, 1, 0), pts).uv
    assert up[0] > 160 > down[0] and left[1] < 120 < right[1]
    up, down, right, left = project(dataclasses.replace(land, roll_deg=180.0), (0, 0, 1, 0), pts).uv
    assert up[1] > 120 > down[1] and left[0] > 160 > right[0]
    cam = CameraSpec(hfov_deg=10.0, roll_deg=90.0)
    assert cam.extent_m(1.1) == pytest.approx(cam.footprint_m(1.1)[::-1])
    assert CameraSpec(hfov_deg=10.0).extent_m(1.1) == pytest.approx(CameraSpec(hfov_deg=10.0).footprint_m(1.1))
    # the vertical view of the same pinhole: the frame's height at 1 m is 2 tan(vfov / 2)
    tall = CameraSpec(hfov_deg=20.0)
    assert tall.vfov_deg == pytest.approx(math.degrees(2 * math.atan(0.75 * math.tan(math.radians(10.0)))))
    assert tall.footprint_m(1.0)[1] == pytest.approx(2 * math.tan(math.radians(tall.vfov_deg) / 2))
    assert imaged_fraction(cam, 1.1, 1.0) == pytest.approx(cam.footprint_m(1.1)[1] * cam.fps)
    rng = np.random.default_rng(1)
    pose = (1.0, -2.0, 1.0, 0.7)
    o, d = pixel_rays(cam, pose, rng.uniform((0, 0), (320, 240), (20, 2)))
    pts = o + d * rng.uniform(0.5, 3.0, (20, 1))
    o2, d2 = pixel_rays(cam, pose, project(cam, pose, pts).uv)
    np.testing.assert_allclose(d2, d, atol=1e-12)


def test_points_behind_out_of_range_or_outside_the_view_are_not_in_frame():
    cam = CameraSpec(hfov_deg=30.0, yaw_deg=0.0)
    pose = (0, 0, 1, 0)
    pts = [[-1, 0, 1],            # behind
           [0.05, 0, 1],          # closer than min_range_m (0.1)
           [4.5, 0, 1],           # beyond max_range_m (4)
           [2, 2, 1],             # 45 deg off the axis, outside a 30 deg view
           [2, 0, 2.5],           # above the vertical view
           [2, 0.2, 1]]           # inside
    pr = project(cam, pose, pts)
    assert pr.in_frame.tolist() == [False, False, False, False, False, True]
    assert np.isnan(pr.uv[0]).all() and pr.depth[0] < 0


def test_apparent_length_halves_at_double_depth_and_the_default_lens_frames_a_beetle():
    cam = DEFAULT_RIG[0]
    a, b = apparent_length_px(cam, 1.1, 0.01), apparent_length_px(cam, 2.2, 0.01)
    assert b == pytest.approx(a / 2)
    assert apparent_length_px(cam, np.array([1.0, 2.0]), 0.02) == pytest.approx([cam.focal_px * 0.02, cam.focal_px * 0.01])
    assert a == pytest.approx(8.25, abs=0.01)  # the camera study's 20 deg lens: a 10 mm beetle at 1.1 m
    stock = CameraSpec(hfov_deg=54.0)  # the OV5647's stock lens at 320x240: a 10 mm beetle is ~3 px
    assert 2.5 < apparent_length_px(stock, 1.1, 0.01) < 3.5
    with pytest.raises(CameraError, match="depth"):
        apparent_length_px(cam, 0.0, 0.01)


def test_line_of_sight_blocked_by_a_row_clear_to_the_facing_face():
    cam_xy = (0.0, 0.0)
    pts = np.array([[0.3, 1.1],    # on the north row's face into this aisle
                    [-2.0, -1.1],  # on the south row's facing face, obliquely
                    [0.0, 1.7],    # the north row's far face: its own canopy is in between
                    [1.0, 4.2]])   # the next row's face, behind the north row
    seen = line_of_sight(ROWS, cam_xy, pts)
    assert seen.tolist() == [True, True, False, False]
    union = shapely.union_all(ROWS)
    assert line_of_sight(union, cam_xy, pts).tolist() == seen.tolist()
    assert line_of_sight(union, cam_xy, pts, target_clearance=0.0)[:2].tolist() == [False, False]  # touches the face
    assert line_of_sight([], cam_xy, pts).all()
    many = np.column_stack([np.linspace(-15, 15, 3000), np.full(3000, 1.1)])
    assert line_of_sight(union, cam_xy, many).all()


def test_georeference_returns_the_canopy_point_the_pixel_came_from():
    cam = WIDE
    pose = (2.0, 0.0, 1.0, 0.0)  # flying east along the aisle midline; the left camera faces the north row
    truth = np.array([[2.3, 1.1, 1.05], [1.6, 1.1, 0.9], [2.0, 1.1, 1.0]])
    pr = project(cam, pose, truth)
    assert pr.in_frame.all()
    xy = georeference(ROWS, cam, pose, pr.uv)
    assert np.abs(xy - truth[:, :2]).max() < 0.01
    right = CameraSpec(hfov_deg=60.0, yaw_deg=-90.0, name="right")
    south = np.array([[2.4, -1.1, 1.1]])
    assert np.abs(georeference(shapely.union_all(ROWS), right, pose, project(right, pose, south).uv) - south[:, :2]).max() < 0.01


def test_georeference_is_nan_when_the_ray_misses():
    pose = (2.0, 0.0, 1.0, 0.0)
    near_face = np.array([[160.0, 120.0]])
    assert np.isnan(georeference(ROWS, CameraSpec(yaw_deg=0.0), pose, near_face)).all()  # down the aisle: nothing in 4 m
    short = CameraSpec(max_range_m=1.0)
    assert np.isnan(georeference(ROWS, short, pose, near_face)).all()  # the face is 1.1 m away
    steep = CameraSpec(hfov_deg=60.0, pitch_deg=-60.0)
    assert np.isnan(georeference(ROWS, steep, pose, near_face)).all()  # the ray reaches the soil first
    mixed = georeference(ROWS, WIDE, pose, [[160.0, 120.0], [160.0, 120.0]])
    assert np.isfinite(mixed).all()


def test_frame_times_is_a_fixed_grid():
    t = frame_times(0.0, 1.0, 6.8)
    assert len(t) == 7 and t[0] == 0.0 and t[-1] <= 1.0
    assert np.allclose(np.diff(t), 1 / 6.8)
    long = frame_times(10.0, 310.0, 6.8)
    assert long[-1] == pytest.approx(10.0 + (len(long) - 1) / 6.8, abs=1e-12)
    assert len(frame_times(5.0, 5.0, 6.8)) == 1
    with pytest.raises(CameraError, match="t_end"):
        frame_times(1.0, 0.0, 6.8)
    with pytest.raises(CameraError, match="fps"):
        frame_times(0.0, 1.0, 0.0)


def test_default_rig_and_its_numbers():
    left, right = check_rig(DEFAULT_RIG)
    assert (left.yaw_deg, right.yaw_deg) == (90.0, -90.0) and left.portrait and right.portrait
    assert left.hfov_deg == right.hfov_deg == 20.0
    w, h = left.footprint_m(1.1)
    assert w / h == pytest.approx(320 / 240) and left.extent_m(1.1) == (h, w)
    assert h * left.fps / 2 == pytest.approx(0.99, abs=0.005)  # at 1 m/s each point of the row in ~2 frames
    assert imaged_fraction(left, 1.1, 1.9) == 1.0  # the whole row length up to ~2 m/s
    assert 0 < imaged_fraction(left, 1.1, 2.1) < 1  # and gaps faster
    with pytest.raises(CameraError, match="unique"):
        check_rig((left, left))


@pytest.mark.parametrize("field, value", [
    ("hfov_deg", 0.0), ("hfov_deg", float("nan")), ("hfov_deg", 180.0), ("width_px", 0), ("height_px", 2.5),
    ("pitch_deg", 95.0), ("fps", -1.0), ("min_range_m", -0.1), ("max_range_m", 0.05), ("yaw_deg", float("inf")),
    ("name", ""), ("roll_deg", 45.0), ("roll_deg", float("nan")),
])
def test_camera_spec_refuses_bad_values(field, value):
    with pytest.raises(CameraError, match=field):
        CameraSpec(**{field: value})


def test_inputs_of_the_wrong_shape_are_refused():
    with pytest.raises(CameraError, match="points_xyz"):
        project(WIDE, (0, 0, 1, 0), [[1.0, 2.0]])
    with pytest.raises(CameraError, match="pose"):
        project(WIDE, (0, 0, 1), [[1.0, 2.0, 1.0]])
    with pytest.raises(CameraError, match="uv"):
        pixel_rays(WIDE, (0, 0, 1, 0), [[float("nan"), 1.0]])
    with pytest.raises(CameraError, match="target_clearance"):
        line_of_sight(ROWS, (0, 0), [[0, 1.1]], target_clearance=-1)


def test_the_image_border_is_half_open():
    """Pixel u lies in [0, W) and v in [0, H): a point imaged exactly on the right or bottom
    edge is outside the frame (no pixel holds it), one on the left or top edge is inside."""
    cam = CameraSpec(hfov_deg=60.0, yaw_deg=0.0)
    f, d = cam.focal_px, 2.0
    # u = W/2 - f y / d (body right is image right), v = H/2 - f dz / d
    left_edge = [d, (cam.width_px / 2.0) * d / f, 1.0]
    right_edge = [d, -(cam.width_px / 2.0) * d / f, 1.0]
    top_edge = [d, 0.0, 1.0 + (cam.height_px / 2.0) * d / f]
    bottom_edge = [d, 0.0, 1.0 - (cam.height_px / 2.0) * d / f]
    pr = project(cam, (0, 0, 1, 0), [left_edge, right_edge, top_edge, bottom_edge])
    assert pr.uv[:, 0][:2] == pytest.approx([0.0, cam.width_px], abs=1e-9)
    assert pr.uv[:, 1][2:] == pytest.approx([0.0, cam.height_px], abs=1e-9)
    # on the edge to rounding: decide by the exact comparison the model states
    expect = [(0 <= u < cam.width_px) and (0 <= v < cam.height_px) for u, v in pr.uv]
    assert pr.in_frame.tolist() == expect
    pr2 = project(cam, (0, 0, 1, 0), [[d, -(cam.width_px / 2.0) * d / f - 1e-9, 1.0],
                                      [d, 0.0, 1.0 - (cam.height_px / 2.0) * d / f - 1e-9]])
    assert not pr2.in_frame.any()  # just past the right and bottom edges


def test_a_target_closer_than_the_clearance_is_seen_whatever_lies_behind_the_camera():
    """Within ``target_clearance`` of the camera nothing can stand between the two; the
    shortened segment must not flip round behind the camera into another row."""
    behind = [VineRow((-5.0, -0.35), (5.0, -0.35), 0.6).footprint]  # a row 5 cm behind the camera
    cam_xy = (0.0, 0.0)
    assert line_of_sight(behind, cam_xy, np.array([[0.0, 0.02]]), target_clearance=0.2).tolist() == [True]
    assert line_of_sight(behind, cam_xy, np.array([[0.0, -0.5]]), target_clearance=0.2).tolist() == [False]


def test_a_steep_ray_is_georeferenced_onto_a_face_close_by():
    """A camera 0.2 m from a face, pitched down so that the ray reaches the ground 0.3 m
    out horizontally: it still meets the face first, and the hit is where the face is."""
    face_y = 1.1
    pose = (0.0, face_y - 0.2, 0.3, 0.0)
    cam = CameraSpec(hfov_deg=30.0, pitch_deg=-45.0)  # left camera, ray centre meets the ground 0.3 m out
    xy = georeference(ROWS, cam, pose, [[160.0, 120.0]])
    assert xy[0] == pytest.approx([0.0, face_y], abs=1e-6)


def test_frame_times_survive_the_rounding_of_the_span():
    """(t_end - t_start) x fps can land a hair below a whole number (0.2 s to 0.6 s at
    10 fps is 3.9999999999999996 frame periods): the frame at t_end is still one."""
    t = frame_times(0.2, 0.6, 10.0)
    assert len(t) == 5 and t[-1] == pytest.approx(0.6)
    assert len(frame_times(0.2, 2.9, 10.0)) == 28
