"""Time the A* planner on the five local-map fixtures (metrics W, S) and a 400x400 field.

    python benchmarks/bench_astar.py [--repeat 200] [--global-repeat 10] [--json out.json]

Three planners, each on the same grids:

- ``numba``: ``vinescout.planning.astar.astar`` (validation included in the time);
- ``heapq``: a plain-Python A* written below with the same semantics, heuristic and tie
  order, so it must return the same cost and expand the same nodes (checked);
- ``pyastar2d`` (C++): weights ``1 + cost`` as float32 (it wants weights >= 1). It prices
  a diagonal step with the cell weight alone (no sqrt(2)) and cuts corners, so its paths
  are re-priced under our metric and their corner cuts counted: not optimal, sometimes not
  even legal, under the paper's metric.

Times are per plan, median and p99 over the repeats (p99 of few samples is their max),
compile excluded; the first call's time (numba: cache load or JIT compile) is reported
on its own, plus a cold compile in a fresh process with an empty cache. The paper's
onboard numbers (STM32 @168 MHz) are < 170 ms per plan, with W up to 12x the time of S.
"""

from __future__ import annotations

import argparse
import gc
import heapq
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from typing import Callable

import numpy as np

from vinescout.grid import CellClass, safety_ring
from vinescout.planning.astar import astar, effective_branching_factor, warmup
from vinescout.planning.costs import cell_costs
from vinescout.sensing.local_fixtures import FIXTURES
from vinescout.world.barrels import place_barrels
from vinescout.world.raster import rasterize, world_grid
from vinescout.world.vineyard import generate_vineyard

try:
    import pyastar2d
except ImportError:  # optional extra "bench"
    pyastar2d = None

SQRT2 = math.sqrt(2.0)
NEIGHBOURS = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
              (-1, -1, SQRT2), (-1, 1, SQRT2), (1, -1, SQRT2), (1, 1, SQRT2)]


# ------------------------------------------------------------------ reference planners


def heapq_astar(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> tuple[float, int]:
    """Plain-Python A*: same edges, heuristic and (f, h, index) order as ours; lazy deletion.

    Returns (cost, expanded).
    """
    n, m = cost.shape
    c = cost.tolist()
    cmin = float(cost.min())
    gr, gc = goal
    kd = SQRT2 - 1.0

    def h(r: int, q: int) -> float:
        dr, dc = abs(r - gr), abs(q - gc)
        big = max(dr, dc)
        return big + kd * min(dr, dc) + cmin * big

    g = {start: 0.0}
    closed: set[tuple[int, int]] = set()
    h0 = h(*start)
    heap = [(h0, h0, start[0] * m + start[1], start)]
    expanded = 0
    while heap:
        _, _, _, u = heapq.heappop(heap)
        if u in closed:
            continue
        closed.add(u)
        expanded += 1
        if u == goal:
            return g[u], expanded
        ur, uc = u
        gu = g[u]
        for dr, dc, step in NEIGHBOURS:
            vr, vc = ur + dr, uc + dc
            if not (0 <= vr < n and 0 <= vc < m):
                continue
            v = (vr, vc)
            cv = c[vr][vc]
            if cv == math.inf or v in closed:
                continue
            if dr and dc and (c[ur][vc] == math.inf or c[vr][uc] == math.inf):
                continue
            ng = gu + step + cv
            if ng < g.get(v, math.inf):
                g[v] = ng
                hv = h(vr, vc)
                heapq.heappush(heap, (ng + hv, hv, vr * m + vc, v))
    return math.inf, expanded


def price(cost: np.ndarray, path: np.ndarray | None) -> tuple[float, int]:
    """(cost under our metric, number of corner-cutting steps) of a path."""
    if path is None:
        return math.inf, 0
    total, cuts = 0.0, 0
    for (r0, c0), (r1, c1) in zip(path[:-1].tolist(), path[1:].tolist()):
        if r1 != r0 and c1 != c0 and not (np.isfinite(cost[r0, c1]) and np.isfinite(cost[r1, c0])):
            cuts += 1
        total += math.hypot(r1 - r0, c1 - c0) + float(cost[r1, c1])
    return total, cuts


# ------------------------------------------------------------------ the 400x400 field


def field_classes(barrel_percent: float = 2.0, seed: int = 7) -> np.ndarray:
    """Env 3 (40x40 m) rasterized conservatively at 0.1 m with random 1 m^2 barrels:
    obstacle, the 2-cell safety ring, free elsewhere."""
    world = generate_vineyard("env3")
    world = place_barrels(world, barrel_percent, np.zeros((0, 2)), np.random.default_rng(seed))
    grid = world_grid(world)
    obs = rasterize(world, grid)
    classes = np.full(obs.shape, CellClass.FREE, dtype=np.uint8)
    classes[safety_ring(obs, 2)] = CellClass.SAFETY
    classes[obs] = CellClass.OBSTACLE
    return classes


def nearest_free(classes: np.ndarray, rc: tuple[int, int]) -> tuple[int, int]:
    rr, cc = np.nonzero(classes == CellClass.FREE)
    k = np.argmin((rr - rc[0]) ** 2 + (cc - rc[1]) ** 2)
    return int(rr[k]), int(cc[k])


# ------------------------------------------------------------------ timing


def time_calls(fn: Callable[[], object], repeat: int) -> np.ndarray:
    """Per-call wall times in ms, with the garbage collector paused (as ``timeit`` does)."""
    out = np.empty(repeat)
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        for i in range(repeat):
            t0 = time.perf_counter_ns()
            fn()
            out[i] = (time.perf_counter_ns() - t0) * 1e-6
    finally:
        if was_enabled:
            gc.enable()
    return out


def stats(ms: np.ndarray) -> dict[str, float]:
    return {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)), "n": int(len(ms))}


def cold_compile_s() -> float | None:
    """First-call time in a fresh interpreter with an empty numba cache (a true JIT compile)."""
    code = (
        "import time; from vinescout.planning.astar import warmup; print(warmup())"
    )
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        try:
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120, check=True)
            return float(out.stdout.strip().splitlines()[-1])
        except (subprocess.SubprocessError, ValueError, IndexError):
            return None


def bench_case(name: str, metric: str, classes: np.ndarray, start, goal, repeat: int, slow_repeat: int) -> dict:
    cost = cell_costs(classes, metric)
    res = astar(cost, start, goal)
    row: dict = {
        "case": name, "metric": metric, "cost": res.cost, "expanded": res.expanded,
        "generated": res.generated, "depth": res.depth,
        "b_star": effective_branching_factor(res),
        "numba": stats(time_calls(lambda: astar(cost, start, goal), repeat)),
    }
    hq_cost, hq_expanded = heapq_astar(cost, start, goal)
    if not (math.isclose(hq_cost, res.cost, rel_tol=1e-9) and hq_expanded == res.expanded):
        raise AssertionError(f"{name}/{metric}: heapq ({hq_cost}, {hq_expanded}) != numba ({res.cost}, {res.expanded})")
    row["heapq"] = stats(time_calls(lambda: heapq_astar(cost, start, goal), slow_repeat))
    if pyastar2d is not None:
        weights = (1.0 + cost).astype(np.float32)
        p = pyastar2d.astar_path(weights, start, goal, allow_diagonal=True)
        pc, cuts = price(cost, p)
        row["pyastar2d"] = stats(time_calls(lambda: pyastar2d.astar_path(weights, start, goal, allow_diagonal=True), repeat))
        row["pyastar2d_cost_our_metric"] = pc
        row["pyastar2d_corner_cuts"] = cuts
        row["pyastar2d_excess_pct"] = 100.0 * (pc - res.cost) / res.cost if res.cost > 0 else 0.0
    return row


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=200, help="plans per local case for numba and pyastar2d")
    ap.add_argument("--global-repeat", type=int, default=10, help="plans per 400x400 case for numba and pyastar2d")
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    ap.add_argument("--no-cold", action="store_true", help="skip the fresh-process compile timing")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    warmup()  # first astar call in this process
    first_call_s = time.perf_counter() - t0
    cold_s = None if args.no_cold else cold_compile_s()

    rows = []
    for key in sorted(FIXTURES):
        fx = FIXTURES[key]()
        for metric in ("W", "S"):
            rows.append(bench_case(f"local {key}", metric, fx.classes, fx.start, fx.goal,
                                   args.repeat, max(3, min(args.repeat, 20))))
    barrel_percent, seed = 2.0, 7
    field = field_classes(barrel_percent, seed)
    queries = {
        "field corner->corner": ((5, 5), (394, 394)),
        "field aisle->aisle": ((60, 200), (300, 210)),
    }
    placed = {}
    for qname, (s, g) in queries.items():
        s, g = nearest_free(field, s), nearest_free(field, g)
        placed[qname] = {"start": s, "goal": g}
        for metric in ("W", "S"):
            rows.append(bench_case(qname, metric, field, s, g, args.global_repeat, max(1, min(args.global_repeat, 2))))

    report = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "numba_first_call_s": first_call_s,
        "numba_cold_compile_s": cold_s,
        "config": {
            "repeat": args.repeat, "global_repeat": args.global_repeat,
            "field": {"size_cells": list(field.shape), "barrel_percent": barrel_percent, "seed": seed,
                      "queries": placed},
        },
        "rows": rows,
    }
    print_report(report)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return report


def print_report(rep: dict) -> None:
    cold = rep["numba_cold_compile_s"]
    print(f"numba first call in this process: {rep['numba_first_call_s'] * 1e3:.0f} ms"
          + (f"; cold JIT compile (empty cache): {cold * 1e3:.0f} ms" if cold is not None else ""))
    has_py = "pyastar2d" in rep["rows"][0]
    head = (f"{'case':22s} {'m':1s} {'numba med/p99 ms':>17s} {'heapq med ms':>12s} {'hq/nb':>6s}"
            + (f" {'pya2d med/p99 ms':>17s} {'pa/nb':>6s} {'pa cost+%':>9s} {'cuts':>4s}" if has_py else "")
            + f" {'expanded':>8s} {'d':>4s} {'b*':>6s}")
    print(head)
    print("-" * len(head))
    for r in rep["rows"]:
        nb, hq = r["numba"], r["heapq"]
        line = (f"{r['case']:22s} {r['metric']:1s} {nb['median_ms']:8.3f}/{nb['p99_ms']:<8.3f} "
                f"{hq['median_ms']:12.2f} {hq['median_ms'] / nb['median_ms']:6.1f}")
        if has_py:
            pa = r["pyastar2d"]
            line += (f" {pa['median_ms']:8.3f}/{pa['p99_ms']:<8.3f} {pa['median_ms'] / nb['median_ms']:6.2f}"
                     f" {r['pyastar2d_excess_pct']:8.1f}% {r['pyastar2d_corner_cuts']:4d}")
        line += f" {r['expanded']:8d} {r['depth']:4d} {r['b_star']:6.3f}"
        print(line)
    if has_py:
        print("pa cost+%: pyastar2d's path re-priced under our metric vs the optimum; below 0 only"
              " by corner cuts ('cuts'), which are illegal here")
    print("\nW / S per case (same planner, numba):")
    by = {(r["case"], r["metric"]): r for r in rep["rows"]}
    for case in dict.fromkeys(r["case"] for r in rep["rows"]):
        w, s = by[(case, "W")], by[(case, "S")]
        print(f"  {case:22s} time x{w['numba']['median_ms'] / s['numba']['median_ms']:5.2f}   "
              f"expanded x{w['expanded'] / s['expanded']:5.2f}   b* W {w['b_star']:.4f} S {s['b_star']:.4f}")
    print("(paper, STM32 onboard: W up to 12x the time of S)")


if __name__ == "__main__":
    main()
