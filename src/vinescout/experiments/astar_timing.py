"""A* time per plan on the five irregular local-map obstacles, W against S (paper Fig.
"onboard computing time": W needs up to 12x the time of S on the 168 MHz STM32).

Here the same kernel runs on the host CPU; what transfers to the MCU are the node
counts and the effective branching factor b*, which fix the work per plan.
"""

from __future__ import annotations

import statistics
import time

from vinescout.errors import VinescoutError
from vinescout.planning.astar import astar, effective_branching_factor, warmup
from vinescout.planning.costs import cell_costs
from vinescout.sensing.local_fixtures import FIXTURES


def astar_timing(repeats: int = 200) -> list[dict]:
    """Per fixture: median and p95 microseconds per plan for W and S, nodes, b*, ratios."""
    if not (isinstance(repeats, int) and 1 <= repeats <= 100_000):
        raise VinescoutError(f"repeats must be an integer in [1, 100000], got {repeats!r}")
    warmup()
    rows = []
    for name, build in FIXTURES.items():
        fx = build()
        row: dict = {"fixture": name, "description": fx.description}
        for metric in ("W", "S"):
            costs = cell_costs(fx.classes, metric)
            res = astar(costs, fx.start, fx.goal)
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                astar(costs, fx.start, fx.goal)
                times.append(time.perf_counter() - t0)
            times.sort()
            row[metric] = {
                "median_us": round(statistics.median(times) * 1e6, 2),
                "p95_us": round(times[min(len(times) - 1, int(0.95 * len(times)))] * 1e6, 2),
                "expanded": res.expanded,
                "cells": int(len(res.path)) if res.path is not None else 0,
                "cost": round(res.cost, 3),
                "b_star": round(effective_branching_factor(res), 4),
            }
        row["time_ratio_W_S"] = round(row["W"]["median_us"] / row["S"]["median_us"], 2)
        row["nodes_ratio_W_S"] = round(row["W"]["expanded"] / row["S"]["expanded"], 2)
        rows.append(row)
    return rows


def astar_timing_markdown(rows: list[dict], machine: str) -> str:
    lines = ["# A* time per plan: W against S on the five irregular obstacles", "",
             f"Host: {machine}. Paper (STM32F405 at 168 MHz): W up to 12x the time of S.", "",
             "| fixture | W median / p95 [us] | S median / p95 [us] | W / S time | W / S nodes | nodes W / S | b* W / S |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        w, s = r["W"], r["S"]
        lines.append(f"| {r['fixture']} | {w['median_us']:.1f} / {w['p95_us']:.1f} | {s['median_us']:.1f} / "
                     f"{s['p95_us']:.1f} | {r['time_ratio_W_S']:.2f}x | {r['nodes_ratio_W_S']:.2f}x | "
                     f"{w['expanded']} / {s['expanded']} | {w['b_star']:.3f} / {s['b_star']:.3f} |")
    return "\n".join(lines) + "\n"
