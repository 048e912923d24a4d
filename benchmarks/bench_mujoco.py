"""Real-time factor of a closed-loop episode on the MuJoCo backend, against the kinematic one.

    python benchmarks/bench_mujoco.py [--repeat 3] [--lookahead 0.2] [--barrels 0] [--json out.json]

One episode of Env 3 (0 % barrels by default), planner W, seed 0, flown by each backend
with the same world, coverage plan and episode config. The real-time factor is simulated
seconds over wall seconds of the episode loop (median of ``--repeat`` runs; the MuJoCo
model is compiled before the loop starts and timed on its own). Printed per backend:
the factor, the ratio MuJoCo / kinematic, how the episode ended, and the share of the
loop's time spent in physics (``step``), ray casting (``scan``), planning, contact
checks and the rest (tracker, bookkeeping).

The lookahead defaults to the episode's (0.2 m).
Target: the MuJoCo episode at least 20x faster than real time.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import mujoco
import numpy as np

from vinescout.mission.scenario import ScenarioConfig, build_scenario
from vinescout.sim import EpisodeConfig, run_episode
from vinescout.sim.backends.mujoco import world_mjcf

TARGET_RTF = 20.0
PARTS = (("physics", "dynamics"), ("ray casting", "sensing"), ("planning", "planning"), ("contacts", "collision"))


def fly(world, plan, backend: str, config: EpisodeConfig, repeat: int) -> dict:
    """Median-timed episode: outcome, real-time factor and time shares of the loop."""
    run_episode(world, plan, "W", backend=backend, config=EpisodeConfig(battery_s=2.0))  # JIT and caches
    runs = [run_episode(world, plan, "W", backend=backend, config=config, seed=0) for _ in range(repeat)]
    totals = [r.timings_s["total"] for r in runs]
    r = runs[int(np.argsort(totals)[len(totals) // 2])]
    tm = r.timings_s
    shares = {name: tm[key] / tm["total"] for name, key in PARTS}
    shares["other"] = 1.0 - sum(shares.values())
    return {
        "end_reason": r.end_reason.value, "waypoints": f"{r.waypoints_reached}/{r.waypoints_total}",
        "collision_with": r.collision_with, "flight_s": r.flight_time_s, "wall_s": tm["total"],
        "rtf": r.flight_time_s / tm["total"], "shares": shares, "timings_s": tm,
    }


def build_time(world, repeat: int = 5) -> float:
    """Seconds to write and compile the MuJoCo model of ``world`` (median)."""
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        mujoco.MjModel.from_xml_string(world_mjcf(world))
        t.append(time.perf_counter() - t0)
    return float(np.median(t))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--lookahead", type=float, default=EpisodeConfig().lookahead)
    ap.add_argument("--barrels", type=float, default=0.0, help="barrel percentage of Env 3")
    ap.add_argument("--json", type=str, default=None)
    args = ap.parse_args()

    sc = build_scenario(ScenarioConfig(env="env3", barrel_percent=args.barrels, seed=0))
    config = EpisodeConfig(lookahead=args.lookahead)
    results = {name: fly(sc.world, sc.plan, name, config, args.repeat) for name in ("kinematic", "mujoco")}
    t_build = build_time(sc.world)

    print(f"Env 3, {len(sc.world.barrels)} barrels, {len(sc.plan.waypoints)} waypoints, planner W, seed 0, "
          f"lookahead {args.lookahead} m; MuJoCo {mujoco.__version__}, model build {t_build * 1e3:.1f} ms")
    head = f"{'backend':10s} {'end':9s} {'wps':>6s} {'sim s':>7s} {'wall s':>7s} {'RTF':>6s}"
    print(head + "".join(f" {name:>12s}" for name, _ in PARTS) + f" {'other':>7s}")
    for name, r in results.items():
        print(f"{name:10s} {r['end_reason']:9s} {r['waypoints']:>6s} {r['flight_s']:7.1f} {r['wall_s']:7.2f} "
              f"{r['rtf']:5.1f}x" + "".join(f" {100 * r['shares'][p]:11.1f}%" for p, _ in PARTS)
              + f" {100 * r['shares']['other']:6.1f}%")
    mj, kin = results["mujoco"]["rtf"], results["kinematic"]["rtf"]
    print(f"MuJoCo real-time factor {mj:.1f}x = {mj / kin:.2f} of the kinematic backend's {kin:.1f}x; "
          f"target >= {TARGET_RTF:.0f}x: {'met' if mj >= TARGET_RTF else 'NOT met'}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": platform.platform(), "lookahead": args.lookahead, "barrels": len(sc.world.barrels),
                       "model_build_s": t_build, "results": results}, f, indent=2)


if __name__ == "__main__":
    main()
