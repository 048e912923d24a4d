"""Time the kinematic closed loop: simulated seconds per wall second, and where they go.

    python benchmarks/bench_sim.py [--repeat 3] [--planners W] [--no-reference] [--json out.json]
    python benchmarks/bench_sim.py --write-test-reference tests/data/episode_env1_b10_W_seed0.npz

Env 3 (40 x 40 m, 14 rows, coverage plan), kinematic backend, seed 0, planner W, with
no barrels (the whole mission: about 304 simulated seconds, 4559 ToF frames, 15196
control steps) and with 10 % barrels (there the drone hits a barrel after 12.8 s).

For each episode:

- speed: simulated seconds per wall second of the whole ``run_episode`` call (reset
  included), best of ``--repeat`` (of more for a short episode: 2 s of runs at least),
  the process pinned to one core;
- shares of the loop's time (``EpisodeResult.timings_s``): sensing (the ToF frame),
  mapping (the local map; the loop has no key for it, so the planner's
  ``local_map_from_frame`` is wrapped with a timer here), planning (the rest of the
  planner: blocked-path test, A*, path window), dynamics (tracker and backend step),
  collision, and the loop itself; and each part per frame or per step;
- baseline, in the same run: the same episode on the pre-optimisation code paths, i.e.
  the numpy implementations kept as the oracles of ``tests/test_sim_speed_equivalence.py``
  (polyline raster, safety ring, local map, blocked-path test, ToF fan and frame, tracker,
  backend step, exhaustive footprint test), patched in for that run. The two
  trajectories and event logs must be identical (checked); the speed ratio is printed.

Then the hot functions one by one at one pose of the Env 3 mission, against the same
numpy references: median microseconds per call and the ratio.

The first episode of a process also loads the compiled kernels from numba's cache (or
compiles them, a few seconds, when the cache is empty); it is timed on its own and left
out of the speeds.

Machine: 2 cores (x86-64, AVX-512), shared with other work, so timings vary by 10-20 %
from run to run. Measured there, Env 3 without barrels, planner W: 47x real time on the
baseline paths, 310x now (per ToF frame: sensing 0.26 -> 0.021 ms, mapping 0.50 ->
0.020 ms, the rest of planning 0.45 -> 0.12 ms, of which about 0.1 ms is the planner's
``geometry.polyline_window`` call; per control step: tracker and dynamics 44 -> 6.6 us,
collision 11 -> 1.0 us); with 10 % barrels 50x -> 340x.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import sys
import time
from pathlib import Path
from unittest import mock

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the numpy references live with the tests that check them

from tests import test_sim_speed_equivalence as ref  # noqa: E402
from vinescout.geometry import Pose, polyline_window, world_to_body  # noqa: E402
from vinescout.grid import CellClass, polyline_cells  # noqa: E402
from vinescout.mission.scenario import ScenarioConfig, build_scenario  # noqa: E402
from vinescout.planning.local import path_blocked  # noqa: E402
from vinescout.sensing import localmap  # noqa: E402
from vinescout.sensing.localmap import LocalMap, LocalMapSpec, build_local_map  # noqa: E402
from vinescout.sensing.tof import ToFFrame, ToFSensor, ToFSpec, ZoneStatus  # noqa: E402
from vinescout.sim import episode  # noqa: E402
from vinescout.sim.backends.kinematic import FootprintChecker, KinematicBackend  # noqa: E402
from vinescout.sim.episode import run_episode  # noqa: E402
from vinescout.sim.planners import local_astar  # noqa: E402
from vinescout.sim.tracker import RouteTracker  # noqa: E402
from vinescout.sim.types import DroneState, EpisodeConfig  # noqa: E402

# ------------------------------------------------------------------ the reference paths


def _ref_build_local_map(ranges8, pose, global_path_xy=None, *, spec=LocalMapSpec(), tof=ToFSpec()) -> LocalMap:
    classes = ref.build_local_map_np(ranges8, pose, global_path_xy, spec=spec, tof=tof)
    classes.setflags(write=False)
    return LocalMap(classes, spec.grid, pose, spec)


def _ref_path_blocked(local_map, global_path_xy, include_safety=False) -> bool:
    body = world_to_body(local_map.pose, np.asarray(global_path_xy, dtype=float)[:, :2])
    cells = ref.polyline_cells_np(local_map.grid, body)
    if len(cells) == 0:
        return False
    cls = local_map.classes[cells[:, 0], cells[:, 1]]
    bad = cls == CellClass.OBSTACLE
    if include_safety:
        bad |= cls == CellClass.SAFETY
    return bool(bad.any())


def _ref_scan(self: ToFSensor, scene, pose: Pose) -> ToFFrame:
    meas, status = ref.scan_np(self, scene, pose, self.rng)
    return ToFFrame(meas, status, pose)


def _ref_row(frame: ToFFrame, index: int = 3, no_target: float = np.inf) -> np.ndarray:
    d = frame.distances[index].copy()
    d[frame.status[index] == ZoneStatus.NO_TARGET] = no_target
    d[frame.status[index] == ZoneStatus.INVALID] = np.nan
    return d


def _ref_step(self: KinematicBackend, cmd, dt: float) -> DroneState:
    self.state = ref.step_np(self.state, cmd, dt, self.config)
    return self.state


@contextlib.contextmanager
def reference_paths():
    """Every replaced hot path swapped back to its numpy version, for one episode."""
    with contextlib.ExitStack() as stack:
        for obj, name, value in (
            (localmap, "build_local_map", _ref_build_local_map),  # what local_map_from_frame calls
            (local_astar, "path_blocked", _ref_path_blocked),
            (ToFSensor, "true_ranges", ref.true_ranges_np),
            (ToFSensor, "scan", _ref_scan),
            (ToFSensor, "row", staticmethod(_ref_row)),
            (episode, "RouteTracker", ref.RouteTrackerNp),
            (KinematicBackend, "step", _ref_step),
            (FootprintChecker, "_index", lambda self, h: None),
            (FootprintChecker, "hit", FootprintChecker._hit_all),
        ):
            stack.enter_context(mock.patch.object(obj, name, value))
        yield


@contextlib.contextmanager
def mapping_clock(acc: list[float]):
    """Time spent in the local-map planners' ``local_map_from_frame``, summed into acc[0]."""
    inner = local_astar.local_map_from_frame

    def timed(*a, **k):
        t0 = time.perf_counter()
        try:
            return inner(*a, **k)
        finally:
            acc[0] += time.perf_counter() - t0

    with mock.patch.object(local_astar, "local_map_from_frame", timed):
        yield


# ------------------------------------------------------------------ episodes


def fly(sc, planner: str, reference: bool) -> dict:
    acc = [0.0]
    with contextlib.ExitStack() as stack:
        if reference:
            stack.enter_context(reference_paths())
        stack.enter_context(mapping_clock(acc))
        t0 = time.perf_counter()
        r = run_episode(sc.world, sc.plan, planner, seed=0)
        wall = time.perf_counter() - t0
    sim_s = float(r.trajectory[-1, 0])
    steps = len(r.trajectory) - 1
    t = dict(r.timings_s)
    parts = {"sensing": t["sensing"], "mapping": acc[0], "planning": t["planning"] - acc[0],
             "dynamics": t["dynamics"], "collision": t["collision"]}
    parts["loop"] = t["total"] - sum(parts.values())
    return {"result": r, "wall_s": wall, "sim_s": sim_s, "speed": sim_s / wall, "frames": r.frames, "steps": steps,
            "loop_s": t["total"], "parts_s": parts, "end": r.end_reason.value, "replans": r.replans}


def best_of(sc, planner: str, reference: bool, repeat: int, min_total_s: float = 2.0) -> dict:
    """The fastest of ``repeat`` episodes, more for a short one (until ``min_total_s`` of
    wall time, at most 100): on a shared machine the best run is the least disturbed."""
    runs = [fly(sc, planner, reference)]
    while len(runs) < repeat or (sum(d["wall_s"] for d in runs) < min_total_s and len(runs) < 100):
        runs.append(fly(sc, planner, reference))
    best = min(runs, key=lambda d: d["wall_s"])
    best["runs"] = len(runs)
    return best


def same_episode(a, b) -> bool:
    return (np.array_equal(a.trajectory, b.trajectory) and a.events == b.events
            and np.array_equal(a.reached_t, b.reached_t, equal_nan=True) and a.end_reason == b.end_reason)


def print_episode(name: str, new: dict, old: dict | None) -> None:
    print(f"\n{name}: {new['sim_s']:.2f} simulated s, {new['frames']} frames, {new['steps']} steps, "
          f"end {new['end']}, {new['replans']} replans")
    rows = [("now", new)] + ([("baseline", old)] if old else [])
    print(f"  {'':9s} {'sim-s/wall-s':>12s} {'wall s':>7s}   " + "  ".join(f"{k:>9s}" for k in new["parts_s"]))
    for label, d in rows:
        shares = "  ".join(f"{100 * v / d['loop_s']:8.1f}%" for v in d["parts_s"].values())
        print(f"  {label:9s} {d['speed']:11.1f}x {d['wall_s']:7.3f}   {shares}   (best of {d['runs']})")
    for label, d in rows:
        p, nf, ns = d["parts_s"], max(d["frames"], 1), max(d["steps"], 1)
        print(f"  {label:9s} per frame: sensing {1e3 * p['sensing'] / nf:.3f} ms,"
              f" mapping {1e3 * p['mapping'] / nf:.3f} ms,"
              f" planning {1e3 * p['planning'] / nf:.3f} ms; per step: dynamics {1e6 * p['dynamics'] / ns:.1f} us,"
              f" collision {1e6 * p['collision'] / ns:.1f} us, loop {1e6 * p['loop'] / ns:.1f} us")
    if old:
        print(f"  speed-up x{new['speed'] / old['speed']:.2f}; identical trajectory and events: "
              f"{'yes' if new['identical'] else 'NO'}")


# ------------------------------------------------------------------ hot functions


def per_call_us(fn, n: int) -> float:
    fn()
    t = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter_ns()
        fn()
        t[i] = time.perf_counter_ns() - t0
    return float(np.median(t)) * 1e-3


def hot_functions(sc, n: int) -> list[tuple[str, float, float]]:
    path = sc.plan.path
    k = 1200
    pose = Pose(*path[k])
    config = EpisodeConfig()
    be = KinematicBackend()
    be.reset(sc.world, pose, config, ToFSpec(), np.random.default_rng(0))
    be.state = DroneState(0.0, pose.x + 0.02, pose.y - 0.03, pose.z, pose.yaw + 0.1, 0.9, 0.1)
    frame = be.scan()
    span = path[k - 20:k + 40]  # the local map's path: last to next waypoint
    ahead = polyline_window(path, float(np.linalg.norm(np.diff(path[:k + 1, :2], axis=0), axis=1).sum()), 12.0)
    lm = build_local_map(ToFSensor.row(frame), pose, span)
    grid = LocalMapSpec().grid
    body = world_to_body(pose, span[:, :2])
    rows = []

    def pair(name, fast, slow, reps=n):
        rows.append((name, per_call_us(fast, reps), per_call_us(slow, max(reps // 4, 50))))

    pair(f"polyline_cells ({len(span)} vertices)", lambda: polyline_cells(grid, body),
         lambda: ref.polyline_cells_np(grid, body))
    pair(f"path_blocked ({len(ahead)}-vertex window)", lambda: path_blocked(lm, ahead),
         lambda: _ref_path_blocked(lm, ahead))
    r4 = ToFSensor.row(frame)
    pair("build_local_map", lambda: build_local_map(r4, pose, span), lambda: _ref_build_local_map(r4, pose, span))
    sensor, scene = be.sensor, be.scene
    pair("ToF true ranges (576 rays)", lambda: sensor.true_ranges(scene, pose),
         lambda: ref.true_ranges_np(sensor, scene, pose))
    pair("ToF frame (scan)", lambda: sensor.scan(scene, pose), lambda: _ref_scan(sensor, scene, pose))
    fast_t, slow_t = RouteTracker(path, 1.0, 0.2), ref.RouteTrackerNp(path, 1.0, 0.2)
    for t in (fast_t, slow_t):  # mid-route
        t.progress, t._k = float(fast_t.cum[k]), k
    st = be.state
    pair("tracker command", lambda: fast_t.command(st), lambda: slow_t.command(st), 5 * n)
    cmd = fast_t.command(st)

    def step_new():
        be.state = st
        return be.step(cmd, config.dt)

    def step_old():
        be.state = st
        return _ref_step(be, cmd, config.dt)

    pair("backend step", step_new, step_old, 5 * n)
    pair("collision check", lambda: be.checker.hit(st.x, st.y), lambda: be.checker._hit_all(st.x, st.y), 5 * n)
    return rows


# ------------------------------------------------------------------ the test's reference


def write_test_reference(path: Path) -> None:
    """Record the trajectory ``tests/test_sim_speed_equivalence.py`` compares with, on the
    reference paths: Env 1, 10 % barrels, planner W, seed 0; x, y, yaw at every 10th
    control step and the last, and the episode's outcome."""
    sc = build_scenario(ScenarioConfig("env1", 10.0, 0))
    with reference_paths():
        r = run_episode(sc.world, sc.plan, "W", seed=0)
    tr = r.trajectory
    idx = np.unique(np.r_[np.arange(0, len(tr), 10), len(tr) - 1])
    np.savez_compressed(path, step=idx.astype(np.int32), xy_yaw=tr[idx][:, [1, 2, 4]], n_steps=np.int32(len(tr)),
                        end_reason=np.array(r.end_reason.value), replans=np.int32(r.replans),
                        no_plans=np.int32(r.no_plans), frames=np.int32(r.frames), reached_t=r.reached_t)
    print(f"wrote {path}: {len(tr)} steps, end {r.end_reason.value}, {r.replans} replans")


# ------------------------------------------------------------------ main


def pin_one_core() -> str:
    if hasattr(os, "sched_setaffinity"):
        cpu = max(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu} of {os.cpu_count()}"
    return f"not pinned ({os.cpu_count()} CPUs)"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="episodes per case and code path (best is kept)")
    ap.add_argument("--planners", nargs="+", default=["W"], help="planners to fly (W, S, R, B, ...)")
    ap.add_argument("--no-reference", action="store_true", help="skip the pre-optimisation baseline episodes")
    ap.add_argument("--calls", type=int, default=2000, help="calls per hot-function timing")
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    ap.add_argument("--write-test-reference", metavar="NPZ", type=Path,
                    help="only record the equivalence test's trajectory on the reference paths")
    args = ap.parse_args(argv)
    if args.write_test_reference:
        write_test_reference(args.write_test_reference)
        return {}

    core = pin_one_core()
    print(f"{platform.platform()}, Python {platform.python_version()}, {core}")
    scenarios = {b: build_scenario(ScenarioConfig("env3", b, 0)) for b in (0.0, 10.0)}
    t0 = time.perf_counter()
    fly(scenarios[0.0], "W", False)
    print(f"first episode in this process (kernels loaded from numba's cache or compiled): "
          f"{time.perf_counter() - t0:.2f} s")

    report: dict = {"machine": platform.platform(), "cpu": core, "episodes": []}
    for planner in args.planners:
        for barrels, sc in scenarios.items():
            new = best_of(sc, planner, False, args.repeat)
            old = None
            if not args.no_reference:
                old = best_of(sc, planner, True, args.repeat)
                new["identical"] = same_episode(new["result"], old["result"])
            print_episode(f"Env 3, {barrels:.0f} % barrels, planner {planner}", new, old)
            report["episodes"].append({
                "env": "env3", "barrel_percent": barrels, "planner": planner,
                **{f"{label}_{k}": v for label, d in (("now", new), ("baseline", old)) if d
                   for k, v in d.items() if k != "result"},
            })
    if not args.no_reference and not all(e["now_identical"] for e in report["episodes"]):
        raise SystemExit("the optimised paths changed an episode")

    rows = hot_functions(scenarios[10.0], args.calls)
    print("\nhot functions, Env 3 with barrels (median us per call; numpy = the pre-optimisation code):")
    print(f"  {'':36s} {'now':>9s} {'numpy':>9s} {'ratio':>7s}")
    for name, fast, slow in rows:
        print(f"  {name:36s} {fast:9.2f} {slow:9.2f} {slow / fast:6.1f}x")
    report["hot_functions_us"] = {name: {"now": fast, "numpy": slow} for name, fast, slow in rows}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return report


if __name__ == "__main__":
    main()
