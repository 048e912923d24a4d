"""Quality of the Table 5 oracle: its 5 s of OR-Tools against a long search.

    python benchmarks/bench_oracle.py [--seeds 5] [--battery-s 300] [--long-s 30] [--json out.json]

The ``oracle`` row of ``vinescout reproduce waypoints`` is the most waypoints a route
within the battery visits in any order (``planning.orienteering.most_visits``, guided
local search for ``ORACLE_TIME_LIMIT_S``). Its count is one a route achieves; this asks
how many more a search ``--long-s`` long finds, per layout of Env 3 at ``--density`` %
barrels. The battery is shorter than the sweep's 360 s by default (300 s), so that not
every waypoint fits and the count is what the search decides. Guided local search uses
its whole time limit; what it finds in that time depends on the machine and its load:
the machine is printed. The default run takes about 5 x 40 s on one core.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

from vinescout.experiments.waypoints import ORACLE_TIME_LIMIT_S, oracle_distances
from vinescout.planning.orienteering import most_visits
from vinescout.provenance import run_record


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--density", type=float, default=10.0)
    ap.add_argument("--battery-s", type=float, default=300.0, help="route budget at 1 m/s")
    ap.add_argument("--long-s", type=float, default=30.0, help="time of the long search")
    ap.add_argument("--json", default=None, help="write the rows and the machine here")
    a = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; "
          f"default search {ORACLE_TIME_LIMIT_S:g} s, long search {a.long_s:g} s, budget {a.battery_s:g} m")
    rows = []
    for seed in range(a.seeds):
        d = oracle_distances(3, a.density, seed)
        t0 = time.perf_counter()
        short = most_visits(d, a.battery_s, 0, time_limit_s=ORACLE_TIME_LIMIT_S)
        t1 = time.perf_counter()
        long = most_visits(d, a.battery_s, 0, time_limit_s=a.long_s)
        t2 = time.perf_counter()
        rows.append({"seed": seed, "waypoints": len(d), "default": short.count, "long": long.count,
                     "default_m": round(short.length_m, 2), "long_m": round(long.length_m, 2),
                     "default_s": round(t1 - t0, 2), "long_s": round(t2 - t1, 2)})
        r = rows[-1]
        print(f"seed {seed}: {r['default']}/{r['waypoints']} in {r['default_s']} s ({r['default_m']} m), "
              f"long search {r['long']} in {r['long_s']} s ({r['long_m']} m): "
              f"{r['long'] - r['default']:+d} waypoint(s)")
    more = sum(r["long"] - r["default"] for r in rows)
    print(f"over {len(rows)} layouts the long search found {more:+d} waypoint(s) in all "
          f"({sum(r['default'] for r in rows)} by the default search)")
    if a.json:
        from vinescout.io import atomic_write_json

        atomic_write_json(a.json, {"rows": rows, **run_record(vars(a), packages=("numpy", "scipy", "ortools"))})


if __name__ == "__main__":
    main()
