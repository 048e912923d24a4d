"""Quality of the tractor's default tour: 2 s of OR-Tools against a long search.

    python benchmarks/bench_tour.py [--instances 5] [--hotspots 50] [--long-s 30] [--json out.json]

Each instance is ``--hotspots`` random hotspots on the vines of the 200 x 200 m ``field``
preset (as in ``vinescout reproduce tractor``), the entrance at its south-west corner,
row-graph distances. ``solve_tour`` with its defaults (PATH_CHEAPEST_ARC, guided local
search for 2 s) is compared with the best tour of a long search: guided local search for
``--long-s`` seconds from each first-solution strategy in ``--strategies`` (and the
default tour itself). The gap is (default - best) / best; the project's bar is 0.5 %.
Guided local search always uses its whole time limit, so the solve time is the limit
(plus building the model), and what it finds in that time depends on the machine and its
load: the machine is printed. The default run (5 instances, one 30 s search each) takes
about 5 x 32 s ~ 2.7 min on one core.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

from vinescout.experiments.tractor import random_hotspots
from vinescout.planning.tour import solve_tour, tour_length
from vinescout.planning.tractor import distance_matrix, row_graph
from vinescout.provenance import package_versions
from vinescout.world.vineyard import generate_vineyard

BAR_PCT = 0.5


def machine() -> str:
    load = ", load %.2f %.2f %.2f" % os.getloadavg() if hasattr(os, "getloadavg") else ""
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs{load}; {platform.platform()}; "
            f"Python {platform.python_version()}; ortools {package_versions(('ortools',))['ortools']}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--instances", type=int, default=5)
    ap.add_argument("--hotspots", type=int, default=50)
    ap.add_argument("--default-s", type=float, default=2.0, help="time limit of the default solve")
    ap.add_argument("--long-s", type=float, default=30.0, help="time limit of each long search")
    ap.add_argument("--strategies", type=str, default="PATH_CHEAPEST_ARC",
                    help="comma-separated first-solution strategies of the long searches")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=str, default=None)
    args = ap.parse_args(argv)

    print(f"machine: {machine()}")
    world = generate_vineyard("field")
    graph = row_graph(world)
    rows = []
    for k in range(args.instances):
        rng = np.random.default_rng([args.seed, args.hotspots, k])
        d, _ = distance_matrix(graph, random_hotspots(world, args.hotspots, rng))
        t0 = time.perf_counter()
        default = solve_tour(d, 0, time_limit_s=args.default_s)
        t_default = time.perf_counter() - t0
        default_m = tour_length(d, default)
        best_m, best_by = default_m, "default"
        for strategy in [t.strip() for t in args.strategies.split(",") if t.strip()]:
            t = solve_tour(d, 0, time_limit_s=args.long_s, first_solution=strategy)
            if tour_length(d, t) < best_m - 1e-9:
                best_m, best_by = tour_length(d, t), strategy
        gap = 100.0 * (default_m - best_m) / best_m
        rows.append({"instance": k, "default_m": round(default_m, 2), "best_m": round(best_m, 2), "best_by": best_by,
                     "gap_pct": round(gap, 3), "default_solve_s": round(t_default, 2)})
        print(f"instance {k}: default {default_m:8.1f} m in {t_default:.2f} s, best of {args.long_s:g} s searches "
              f"{best_m:8.1f} m ({best_by}), gap {gap:.3f} %", flush=True)
    worst = max(r["gap_pct"] for r in rows)
    ok = worst <= BAR_PCT
    print(f"worst gap {worst:.3f} % (bar {BAR_PCT} %): {'ok' if ok else 'TOO LARGE'}; mean gap "
          f"{np.mean([r['gap_pct'] for r in rows]):.3f} %")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"machine": machine(), "args": vars(args), "rows": rows, "worst_gap_pct": worst}, f, indent=2)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
