"""The float32 mode of the Python planner: float32 arithmetic, close to float64."""

from __future__ import annotations

import numpy as np

from vinescout.planning.astar import astar
from vinescout.planning.costs import cell_costs
from vinescout.sensing.local_fixtures import FIXTURES


def _plain_astar32(cost: np.ndarray, start, goal) -> float:
    """A textbook A* in numpy float32 scalars with the kernel's key (f, h, cell): its cost."""
    import heapq

    n0, n1 = cost.shape
    f = np.float32
    c32 = cost.astype(f)
    cmin = c32.min()
    sq2 = f(np.sqrt(2.0))
    kd = sq2 - f(1.0)

    def h(r, c):
        dr, dc = abs(r - goal[0]), abs(c - goal[1])
        big, small = f(max(dr, dc)), f(min(dr, dc))
        return big + kd * small + cmin * big

    g = {start: f(0.0)}
    closed = set()
    heap = [(h(*start), h(*start), start[0] * n1 + start[1], start)]
    while heap:
        _, _, _, u = heapq.heappop(heap)
        if u in closed:
            continue
        closed.add(u)
        if u == goal:
            return float(g[u])
        r, c = u
        for dr, dc in [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)]:
            v = (r + dr, c + dc)
            if not (0 <= v[0] < n0 and 0 <= v[1] < n1) or not np.isfinite(c32[v]):
                continue
            if dr and dc and not (np.isfinite(c32[r + dr, c]) and np.isfinite(c32[r, c + dc])):
                continue
            ng = (g[u] + (sq2 if dr and dc else f(1.0))) + c32[v]
            if v not in closed and ng < g.get(v, f(np.inf)):
                g[v] = ng
                hv = h(*v)
                heapq.heappush(heap, (ng + hv, hv, v[0] * n1 + v[1], v))
    return float("inf")


def test_float32_search_is_float32_arithmetic():
    for name, make in FIXTURES.items():
        fx = make()
        for metric in ("W", "S"):
            cost = cell_costs(fx.classes, metric)
            r = astar(cost, fx.start, fx.goal, float32=True)
            assert r.cost == _plain_astar32(cost, fx.start, fx.goal), (name, metric)
            assert float(np.float32(r.cost)) == r.cost
            r64 = astar(cost, fx.start, fx.goal)
            assert abs(r.cost - r64.cost) <= 1e-5 * r64.cost


def test_float32_is_opt_in():
    fx = FIXTURES["E"]()
    cost = cell_costs(fx.classes, "W")
    r = astar(cost, fx.start, fx.goal)
    assert float(np.float32(r.cost)) != r.cost  # float64 by default
