"""Time the ToF model and the local map against a shapely baseline.

    python benchmarks/bench_sensing.py [--repeat 300] [--json out.json]

On Env 3 with 10 % barrels (160) and the drone in an aisle:

- ``scan``: one simulated VL53L5CX frame, zone-centre rays only (64 rays) and with the
  default 3x3 sub-rays per zone (576 rays), vectorised exact ray casting;
- baseline: the same 64 horizontal rays cast one by one with shapely (``LineString``
  intersected with the union of the obstacle footprints, nearest point kept), the
  obvious way to write it; the benchmark checks both agree within 1 mm on the 4th row;
- ``build_local_map``: back-projection of the 4th row into the 40x40 map, with a short
  and with a 3000-vertex global path.

Prints median and p99 per call in milliseconds and the baseline / vinescout ratio. The
paper's sensor runs at 15 Hz and its local map at up to 50 Hz: budgets of 67 ms and 20 ms.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import shapely

from vinescout.geometry import Pose
from vinescout.mission.scenario import ScenarioConfig, build_scenario
from vinescout.sensing.localmap import build_local_map
from vinescout.sensing.tof import RayScene, ToFSensor, ToFSpec


def timeit(fn, repeat: int) -> tuple[float, float]:
    fn()
    t = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        t[i] = time.perf_counter() - t0
    return float(np.median(t) * 1e3), float(np.percentile(t, 99) * 1e3)


def shapely_row(union: shapely.Geometry, pose: Pose, spec: ToFSpec) -> np.ndarray:
    """Baseline: the 4th-row zone-centre rays, horizontal, one shapely intersection each
    with the (precomputed) union of the obstacle footprints."""
    origin = shapely.Point(pose.x, pose.y)
    out = np.full(spec.n_zones, np.inf)
    for j, az in enumerate(spec.zone_azimuths()):
        a = pose.yaw + az
        ray = shapely.LineString([(pose.x, pose.y), (pose.x + spec.max_range * np.cos(a), pose.y + spec.max_range * np.sin(a))])
        hit = ray.intersection(union)
        if not hit.is_empty:
            out[j] = origin.distance(hit)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=300)
    ap.add_argument("--json", type=str, default=None)
    args = ap.parse_args()

    sc = build_scenario(ScenarioConfig(env="env3", barrel_percent=10.0, seed=0))
    world = sc.world
    pose = Pose(*sc.plan.path[200])
    scene = RayScene.from_world(world)
    centre = ToFSpec(subrays=1)
    results = {}

    s_centre = ToFSensor(centre)
    s_sub = ToFSensor(ToFSpec(), np.random.default_rng(0))
    results["scan_64_rays"] = timeit(lambda: s_centre.scan(scene, pose), args.repeat)
    results["scan_576_subrays"] = timeit(lambda: s_sub.scan(scene, pose), args.repeat)
    union = shapely.union_all(world.obstacles())
    results["shapely_8_rays"] = timeit(lambda: shapely_row(union, pose, centre), max(10, args.repeat // 10))
    results["scene_from_world"] = timeit(lambda: RayScene.from_world(world), max(10, args.repeat // 10))

    # the two ray casters agree (row 4 looks 2.8 deg up: a tiny slant correction)
    ours = s_centre.scan(scene, pose)
    row = ToFSensor.row(ours)
    el = centre.zone_elevations()[3]
    base = shapely_row(union, pose, centre)
    both = np.isfinite(row) & np.isfinite(base)
    assert np.allclose(row[both] * np.cos(el), base[both], atol=1e-3), (row, base)

    r4 = ToFSensor.row(s_sub.scan(scene, pose))
    short = sc.plan.path[200:240, :2]
    results["local_map_short_path"] = timeit(lambda: build_local_map(r4, pose, short), args.repeat)
    results["local_map_3000_vertex_path"] = timeit(lambda: build_local_map(r4, pose, sc.plan.path[:3000, :2]), args.repeat)

    print(f"Env 3, {len(world.barrels)} barrels, drone at ({pose.x:.2f}, {pose.y:.2f}) yaw {pose.yaw:.2f}")
    print(f"{'case':30s} {'median ms':>10s} {'p99 ms':>8s}")
    for k, (med, p99) in results.items():
        print(f"{k:30s} {med:10.3f} {p99:8.3f}")
    per_ray = (results["shapely_8_rays"][0] / 8) / (results["scan_64_rays"][0] / 64)
    print(f"shapely 8 rays / vinescout 64-ray frame: x{results['shapely_8_rays'][0] / results['scan_64_rays'][0]:.1f}; "
          f"per ray: x{per_ray:.0f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": platform.platform(), "results_ms": results}, f, indent=2)


if __name__ == "__main__":
    main()
