"""Wall time of the default mission (``vinescout mission``), stage by stage.

    python benchmarks/bench_mission.py [--workers 2] [--baseline-workers 1] [--json out.json]

Runs the default mission (200 x 200 m, 25 blocks, 25 drones with WM, 2 % barrels, 20
infested and 20 look-alike plants, two side cameras and the int8 demo detector) with
``--workers`` processes, then again with ``--baseline-workers`` (the named baseline: one
process, everything in turn) unless it is 0, and prints per stage the wall time, the
CPU time spent inside the sorties (flight, frame geometry, frame rendering, detector),
the simulated drone-seconds per wall second, and the ratio of the two runs. The
project's bar is the default mission in under 120 s on 2 cores. Both runs must give the
same report (the mission is deterministic for a seed); the script checks it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections import Counter

from vinescout.mission.run import MissionConfig, run_mission

BAR_S = 120.0


def machine() -> str:
    load = ", load %.2f %.2f %.2f" % os.getloadavg() if hasattr(os, "getloadavg") else ""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs{load}; Python {platform.python_version()}"


def once(workers: int) -> dict:
    t0 = time.perf_counter()
    m = run_mission(MissionConfig(), workers=workers)
    wall = time.perf_counter() - t0
    inside = Counter()
    for r in m.sorties:
        inside.update(r.timings_s)
    flown = sum(r.metrics.get("flight_time_s", 0.0) for r in m.sorties)
    stable = {k: v for k, v in m.report.items() if k not in ("wall_time_s", "timings_s", "per_area")}
    return {"workers": workers, "wall_s": round(wall, 2), "stages_s": m.report["timings_s"],
            "inside_sorties_cpu_s": {k: round(v, 2) for k, v in inside.items()},
            "simulated_drone_s": round(flown, 1), "drone_s_per_wall_s": round(flown / wall, 1),
            "frames": m.report["frames"]["frames"], "frames_rendered": m.report["frames"]["frames_with_beetles"]
            + m.report["frames"]["frames_empty_sampled"], "report": stable}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--baseline-workers", type=int, default=1)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    print(f"machine: {machine()}")
    runs = [once(a.workers)] + ([once(a.baseline_workers)] if a.baseline_workers else [])
    for r in runs:
        print(f"\n{r['workers']} worker(s): {r['wall_s']:.1f} s wall "
              f"({'within' if r['wall_s'] <= BAR_S else 'OVER'} the {BAR_S:.0f} s bar), "
              f"{r['drone_s_per_wall_s']:.0f} simulated drone-s per wall s, {r['frames']} camera frames of which "
              f"{r['frames_rendered']} rendered and detected")
        print("  stages (wall s): " + ", ".join(f"{k} {v:.2f}" for k, v in r["stages_s"].items()))
        print("  inside the sorties (CPU s, all workers): "
              + ", ".join(f"{k} {v:.1f}" for k, v in r["inside_sorties_cpu_s"].items()))
    if len(runs) == 2:
        fast, base = runs
        print(f"\nspeed-up of {fast['workers']} workers over the {base['workers']}-worker baseline: "
              f"{base['wall_s'] / fast['wall_s']:.2f}x (flights stage {base['stages_s']['flights'] / fast['stages_s']['flights']:.2f}x)")
        same = fast["report"] == base["report"]
        print(f"same report from both runs: {same}")
        if not same:
            return 1
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            json.dump({"machine": machine(), "runs": runs}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
