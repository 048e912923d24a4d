"""The most waypoints a flight of bounded length can visit, in any order: a yardstick.

A coverage flight visits its waypoints in the plan's order; where barrels close an aisle
that order can cost far more than the field needs (a blocked aisle flown around through
its neighbour, then entered again from the far end). This module answers what any
drone could do at best: with every obstacle known, turning on the spot and flying at
cruise speed, how many waypoints lie on some route of at most ``budget_m`` from the
start, visited in whatever order suits. That is the orienteering problem (a travelling
salesman who may skip nodes), solved here with OR-Tools routing: each waypoint a node
that may be dropped at a penalty above any route length, a distance dimension capped at
the budget, guided local search for a time limit.

The result is a route that exists (its length is exact on the grid), so the count is
what a drone *could* reach; being heuristic, the best route may visit a few more. Up to
``EXACT_MAX_NODES`` nodes it is exact (every order tried), which the tests use to check
the solver.

Distances are shortest 8-connected paths on the occupancy grid (no corner cutting, a
diagonal step sqrt(2) cells), one Dijkstra per waypoint (``scipy.sparse.csgraph``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from vinescout.errors import VinescoutError

EXACT_MAX_NODES = 8
"""Up to this many nodes (start included) every visiting order is tried."""
MAX_NODES = 2000
"""Largest instance accepted (OR-Tools receives the n x n matrix as Python integers)."""
MAX_GRID_CELLS = 16_000_000
"""Largest grid :func:`grid_distances` builds a graph over (~0.2 GB of edges)."""
COST_SCALE = 100.0
"""Integer costs per metre for OR-Tools: centimetres."""


@dataclass(frozen=True)
class Visits:
    """A route from the start node through ``order`` (start first): its length and the
    distance flown on arriving at each node (metres), and whether it is proven best."""

    order: tuple[int, ...]
    arrival_m: tuple[float, ...]
    exact: bool

    @property
    def count(self) -> int:
        return len(self.order)

    @property
    def length_m(self) -> float:
        return self.arrival_m[-1]


def _visits(d: np.ndarray, order: tuple[int, ...], exact: bool) -> Visits:
    legs = [float(d[a, b]) for a, b in zip(order, order[1:])]
    return Visits(order, tuple(float(v) for v in np.cumsum([0.0, *legs])), exact)


def grid_distances(blocked: np.ndarray, cell_m: float, cells: np.ndarray) -> np.ndarray:
    """Shortest path lengths (m) between the given (row, col) cells over the free cells of
    ``blocked``: 8-connected, a diagonal step only where both cells beside it are free.
    ``inf`` where no path joins two cells; a blocked source cell reaches nothing."""
    import scipy.sparse as sparse
    from scipy.sparse.csgraph import dijkstra

    blocked = np.asarray(blocked, dtype=bool)
    if blocked.ndim != 2:
        raise VinescoutError(f"blocked must be a 2-D grid, got shape {blocked.shape}")
    if blocked.size > MAX_GRID_CELLS:
        raise VinescoutError(f"grid of {blocked.size} cells is more than MAX_GRID_CELLS ({MAX_GRID_CELLS})")
    if not (isinstance(cell_m, (int, float)) and math.isfinite(cell_m) and cell_m > 0):
        raise VinescoutError(f"cell_m must be a positive size in metres, got {cell_m!r}")
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    h, w = blocked.shape
    if len(cells) and (cells.min() < 0 or (cells[:, 0] >= h).any() or (cells[:, 1] >= w).any()):
        raise VinescoutError(f"cells must lie on the {h} x {w} grid")
    free = ~blocked
    idx = np.arange(h * w).reshape(h, w)
    src, dst, length = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r0, r1 = 0, h - dr
        c0, c1 = max(0, -dc), w - max(0, dc)
        ok = free[r0:r1, c0:c1] & free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        if dr and dc:  # no corner cutting
            ok &= free[r0 + dr:r1 + dr, c0:c1] & free[r0:r1, c0 + dc:c1 + dc]
        src.append(idx[r0:r1, c0:c1][ok])
        dst.append(idx[r0 + dr:r1 + dr, c0 + dc:c1 + dc][ok])
        length.append(np.full(int(ok.sum()), cell_m * (math.sqrt(2.0) if dr and dc else 1.0)))
    a, b, d = np.concatenate(src), np.concatenate(dst), np.concatenate(length)
    graph = sparse.csr_matrix((d, (a, b)), shape=(h * w, h * w))
    flat = cells[:, 0] * w + cells[:, 1]
    out = dijkstra(graph, directed=False, indices=flat)[:, flat]  # a blocked cell has no edge
    np.fill_diagonal(out, 0.0)
    return out


def most_visits(distances: np.ndarray, budget_m: float, start: int = 0, *, time_limit_s: float = 2.0,
                exact_max_nodes: int = EXACT_MAX_NODES) -> Visits:
    """The route from ``start`` (ending anywhere) that visits the most nodes within
    ``budget_m``; among routes with as many, the shortest found. ``distances[i, j]`` is the
    cost from i to j (``inf``: no way). Exact up to ``exact_max_nodes`` nodes, else
    OR-Tools for ``time_limit_s``."""
    d = np.asarray(distances, dtype=float)
    n = len(d)
    if d.ndim != 2 or d.shape != (n, n) or n == 0:
        raise VinescoutError(f"distances must be a non-empty square matrix, got shape {d.shape}")
    if n > MAX_NODES:
        raise VinescoutError(f"{n} nodes is more than MAX_NODES ({MAX_NODES})")
    if np.isnan(d).any() or (d < 0).any():
        raise VinescoutError("distances must be >= 0 (inf where there is no way), without NaN")
    if not (isinstance(start, (int, np.integer)) and 0 <= start < n):
        raise VinescoutError(f"start must be a node index in [0, {n}), got {start!r}")
    if not (isinstance(budget_m, (int, float)) and math.isfinite(budget_m) and budget_m >= 0):
        raise VinescoutError(f"budget_m must be a finite length >= 0, got {budget_m!r}")
    if not (isinstance(time_limit_s, (int, float)) and math.isfinite(time_limit_s) and time_limit_s > 0):
        raise VinescoutError(f"time_limit_s must be a positive number of seconds, got {time_limit_s!r}")
    start = int(start)
    if n <= exact_max_nodes:
        return _exact(d, budget_m, start)
    return _ortools(d, budget_m, start, time_limit_s)


def _exact(d: np.ndarray, budget: float, start: int) -> Visits:
    others = [i for i in range(len(d)) if i != start]
    for k in range(len(others), 0, -1):
        best, best_len = None, math.inf
        for perm in itertools.permutations(others, k):
            order = (start, *perm)
            length = float(sum(d[a, b] for a, b in zip(order, order[1:])))
            if length <= budget and length < best_len:
                best, best_len = order, length
        if best is not None:
            return _visits(d, best, True)
    return _visits(d, (start,), True)


def _ortools(d: np.ndarray, budget: float, start: int, time_limit_s: float) -> Visits:
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(d)
    cap = int(math.floor(budget * COST_SCALE))
    far = cap + 1  # an arc no route within the budget can take
    scaled = np.where(np.isfinite(d), np.minimum(np.round(d * COST_SCALE), far), far).astype(np.int64)
    # node n: a free end (every arc into it costs 0), so the route ends where it likes
    m = np.zeros((n + 1, n + 1), dtype=np.int64)
    m[:n, :n] = scaled
    cost = m.tolist()
    manager = pywrapcp.RoutingIndexManager(n + 1, 1, [start], [n])
    routing = pywrapcp.RoutingModel(manager)

    def arc(i: int, j: int) -> int:
        return cost[manager.IndexToNode(i)][manager.IndexToNode(j)]

    cb = routing.RegisterTransitCallback(arc)
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    routing.AddDimension(cb, 0, cap, True, "length")
    penalty = (cap + 1) * (n + 1)  # dropping one node costs more than any route is long
    for node in range(n):
        if node != start:
            routing.AddDisjunction([manager.NodeToIndex(node)], penalty)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(1, int(time_limit_s * 1000)))
    sol = routing.SolveWithParameters(params)
    if sol is None:  # the start alone is always a route; OR-Tools found nothing better
        return _visits(d, (start,), False)
    order, i = [], routing.Start(0)
    while not routing.IsEnd(i):
        order.append(manager.IndexToNode(i))
        i = sol.Value(routing.NextVar(i))
    visits = _visits(d, tuple(order), False)
    if not visits.length_m <= budget + visits.count / COST_SCALE:  # over by rounding at most
        raise RuntimeError(f"OR-Tools returned a route of {visits.length_m:.2f} m over the {budget:.2f} m budget")
    return visits
