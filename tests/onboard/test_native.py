"""The C planner built for this machine equals the Python planner in float32 mode on
every shared vector, also under AddressSanitizer and UBSan; bad input gives error codes."""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest

from tests.onboard.conftest import need
from vinescout.geometry import Pose
from vinescout.onboard.vectors import (OUT_DTYPE, differences, encounter_vectors, float64_agreement, from_output,
                                       pack)


def test_vectors_cover_the_issue(vectors):
    names = " ".join(v.name for v in vectors)
    assert sum(v.source == "fixture" for v in vectors) == 10  # A-E x W, S
    assert sum(v.source == "encounter" for v in vectors) >= 400  # a few hundred frames, each W and S
    for case in ("target ahead outside", "target on obstacle", "no route", "one-cell plan", "obstacle in drone cell"):
        assert case in names
    labels = {v.name.split()[3] for v in encounter_vectors()}
    assert labels == {"0%", "1%", "2%", "5%", "10%"}


def test_native_equals_python_float32_on_every_vector(vectors, refs32, native_out):
    bad = [(v.name, d) for v, o, r in zip(vectors, native_out, refs32) if (d := differences(from_output(o), r))]
    assert bad == []
    statuses = {int(s) for s in native_out["status"]}
    assert statuses == {0, 1}  # plans and the no-route case, no error on valid vectors
    one = next(o for v, o in zip(vectors, native_out) if "one-cell" in v.name)
    assert one["n_cells"] in (1, 2)


def test_edge_cases_behave(vectors, native_out):
    by = {v.name: from_output(o) for v, o in zip(vectors, native_out)}
    assert by["edge no route W"].status == 1 and by["edge no route S"].status == 1
    start = by["edge start is goal W"]
    assert start.status == 0 and len(start.cells) == 1 and start.cost == 0.0
    on = by["edge target on obstacle W"]
    assert on.classes[on.destination] not in (3, 4)  # moved off the obstacle and its ring
    outside = by["edge target ahead outside W"]
    assert outside.destination[1] == 39  # the far edge, on the segment to the target
    drone = by["edge obstacle in drone cell W"]
    assert drone.classes[20, 0] == 4 and drone.status == 0  # the drone backs out of it


def test_float64_planner_agrees_up_to_ties(vectors, refs32):
    frames = [i for i, v in enumerate(vectors) if v.source != "edge"]
    agg = float64_agreement([vectors[i] for i in frames], [refs32[i] for i in frames])
    assert agg["different"] == 0, agg["cases"]
    assert agg["max_cost_rel_diff"] <= 1e-5
    assert agg["same_path"] + agg["equal_cost_tie"] == len(frames)


def test_waypoints_and_yaw(vectors, refs32, native_out):
    for v, o, r in zip(vectors, native_out, refs32):
        if v.source == "encounter" and r.status == 0:
            c = from_output(o)
            assert np.allclose(c.waypoints[:, :2], r.waypoints[:, :2], atol=1e-3)
            assert np.allclose(c.waypoints[0, :2], v.record["pose"][:2], atol=1e-4)  # starts at the drone
            assert np.allclose(c.waypoints[:, 2], 1.0)


def test_atan2_without_libm():
    need("cc")
    from vinescout.onboard.build import native_library

    lib = native_library()
    for y, x in [(0.0, 1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, -1.0), (1e-3, -1.0), (-1e-3, -1.0), (3.0, 4.0),
                 (-2.5, 0.7), (0.41, 1.0), (1.0, 0.41), (7.0, -7.0)]:
        assert abs(lib.vs_atan2f(y, x) - math.atan2(y, x)) < 5e-7


def test_sanitized_runner_gives_the_same_results(vectors, native_out, tmp_path):
    need("cc")
    from vinescout.onboard.build import native_runner

    exe = native_runner(sanitize=True)
    pack(vectors).tofile(tmp_path / "in.bin")
    r = subprocess.run([str(exe), str(tmp_path / "in.bin"), str(tmp_path / "out.bin")], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr
    out = np.fromfile(tmp_path / "out.bin", dtype=OUT_DTYPE)
    assert out.tobytes() == native_out.tobytes()


def test_bad_input_gives_error_codes_under_sanitizers():
    need("cc")
    from vinescout.onboard.build import native_bad_input_test

    r = subprocess.run([str(native_bad_input_test())], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok: 0 failed"), r.stdout + r.stderr


def test_plan_frame_api():
    need("cc")
    from vinescout.onboard import plan_frame
    from vinescout.planning.local import replan
    from vinescout.sensing.localmap import build_local_map

    pose = Pose(3.0, -1.0, 1.0, 0.4)
    ranges = np.array([np.inf, 2.0, 1.4, 1.3, 1.35, np.nan, np.inf, 3.0])
    path = np.array([[3.0, -1.0], [3.0 + 6 * math.cos(0.4), -1.0 + 6 * math.sin(0.4)]])
    target = path[1]
    p = plan_frame(ranges, pose, path, target, "w")
    ref = replan(build_local_map(ranges, pose, path, float32=True), target, "W", float32=True)
    assert p.status == 0 and p.reason == "ok"
    assert np.array_equal(p.cells, ref.cells) and p.cost == ref.cost
    assert plan_frame(ranges, Pose(math.nan, 0.0), path, target).reason == "pose"
    assert plan_frame(np.full(8, -1.0), pose, path, target).reason == "range"
    assert plan_frame(ranges, pose, path[:0], target).reason == "path"
    with pytest.raises(ValueError, match="metric"):
        plan_frame(ranges, pose, path, target, "X")
    with pytest.raises(ValueError, match="at most 32"):
        plan_frame(ranges, pose, np.zeros((40, 2)), target)


def test_tables_are_current():
    from vinescout.onboard.build import onboard_dir
    from vinescout.onboard.tables import tables_c

    assert (onboard_dir() / "src" / "vs_tables.c").read_text(encoding="utf-8") == tables_c()
