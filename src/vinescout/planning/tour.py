"""Closed tours through a distance matrix: exact for small instances, OR-Tools routing beyond.

The tractor's problem is a travelling-salesman tour from the field entrance through every
detected hotspot and back (and, with several tractors or a tank, a vehicle-routing
problem). Up to ``EXACT_MAX_NODES`` nodes the Held-Karp dynamic programme gives the
optimum in milliseconds; larger instances go to OR-Tools routing with guided local search
under a time limit. OR-Tools wants integer arc costs, so distances (metres) are rounded
to centimetres; the rounding can make a tour at most ``n`` x 5 mm longer than the one it
believes optimal. OR-Tools is imported inside the solvers so that importing
``vinescout.planning`` stays cheap.

Guided local search never stops on its own: it always spends the whole time limit
(NOTES "OR-Tools"), so the limit is the solve time. Its result can depend on how much
work fits into that time, i.e. on the machine and its load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vinescout.errors import VinescoutError

EXACT_MAX_NODES = 11
"""Up to this many nodes (depot included) tours are solved exactly (Held-Karp)."""
MAX_NODES = 2000
"""Largest instance accepted: the matrix is handed to OR-Tools as n^2 Python integers."""
COST_SCALE = 100.0
"""Integer costs per metre: centimetres."""
MAX_COST = 2**53 / 8
"""Largest scaled arc cost accepted (a sum of up to 2000 of them stays exact in int64)."""
METAHEURISTICS = ("GUIDED_LOCAL_SEARCH", "GREEDY_DESCENT")
"""Guided local search improves until the time limit (the default: best tours, but what it
finds depends on the machine's load); greedy descent stops at the first local optimum,
so the same matrix always gives the same tour (a simulation that solves tours in the
loop needs that)."""
FIRST_SOLUTIONS = ("PATH_CHEAPEST_ARC", "SAVINGS", "CHRISTOFIDES", "PARALLEL_CHEAPEST_INSERTION",
                   "LOCAL_CHEAPEST_INSERTION", "GLOBAL_CHEAPEST_ARC", "AUTOMATIC")


def solve_tour(
    distance_matrix: np.ndarray,
    depot: int = 0,
    *,
    time_limit_s: float = 2.0,
    first_solution: str = "PATH_CHEAPEST_ARC",
    exact_max_nodes: int = EXACT_MAX_NODES,
    max_nodes: int = MAX_NODES,
    metaheuristic: str = "GUIDED_LOCAL_SEARCH",
) -> list[int]:
    """The shortest closed tour from ``depot`` through every node, as node indices.

    The list starts at ``depot`` and holds each node once; the return to the depot is
    implied. Exact (Held-Karp) for up to ``exact_max_nodes`` nodes, else OR-Tools with
    ``first_solution`` and guided local search for ``time_limit_s`` seconds (or greedy
    descent, deterministic, with ``time_limit_s`` as a cap: ``METAHEURISTICS``). The matrix
    may be asymmetric (entry [i, j] is the cost of driving from i to j).
    """
    d = _check_matrix(distance_matrix, depot, max_nodes)
    depot = int(depot)
    if not (isinstance(time_limit_s, (int, float)) and math.isfinite(time_limit_s) and time_limit_s > 0):
        raise VinescoutError(f"time_limit_s must be a positive number of seconds, got {time_limit_s!r}")
    _check_strategy(first_solution)
    if metaheuristic not in METAHEURISTICS:
        raise VinescoutError(f"metaheuristic must be one of {', '.join(METAHEURISTICS)}, got {metaheuristic!r}")
    n = len(d)
    if n <= 2:
        return [depot] + [i for i in range(n) if i != depot]
    if n <= exact_max_nodes:
        return held_karp(d, depot)
    return _ortools_routes(d, depot, vehicles=1, time_limit_s=time_limit_s, first_solution=first_solution,
                           metaheuristic=metaheuristic)[0]


def tour_length(distance_matrix: np.ndarray, tour: list[int] | tuple[int, ...]) -> float:
    """Length of the closed tour (back to its first node) in the matrix's units."""
    d = np.asarray(distance_matrix, dtype=float)
    if len(tour) < 2:
        return 0.0
    idx = np.asarray(tour, dtype=int)
    return float(d[idx, np.roll(idx, -1)].sum())


def held_karp(distance_matrix: np.ndarray, depot: int = 0) -> list[int]:
    """The optimal closed tour by dynamic programming over subsets: O(2^n n^2), n <= ~16."""
    d = np.asarray(distance_matrix, dtype=float)
    n = len(d)
    others = [i for i in range(n) if i != depot]
    m = len(others)
    if m == 0:
        return [depot]
    sub = d[np.ix_(others, others)]  # sub[k, j]: from others[k] to others[j]
    full = (1 << m) - 1
    cost = np.full((1 << m, m), np.inf)
    parent = np.full((1 << m, m), -1, dtype=np.int64)
    for j in range(m):
        cost[1 << j, j] = d[depot, others[j]]
    for mask in range(1, full + 1):
        if mask & (mask - 1) == 0:
            continue  # single nodes were seeded above
        for j in range(m):
            bit = 1 << j
            if not mask & bit:
                continue
            prev = mask ^ bit
            cand = cost[prev] + sub[:, j]
            k = int(np.argmin(cand))
            cost[mask, j], parent[mask, j] = cand[k], k
    closing = cost[full] + d[others, depot]
    j = int(np.argmin(closing))
    order: list[int] = []
    mask = full
    while j >= 0:
        order.append(others[j])
        j, mask = int(parent[mask, j]), mask ^ (1 << j)
    return [depot] + order[::-1]


@dataclass(frozen=True)
class FleetSolution:
    """Routes of several vehicles from one depot, each refilled at the depot when empty.

    ``routes[v]`` starts at the depot and lists the nodes vehicle v visits in order; a
    depot index inside a route is a refill stop (the final return is implied). A vehicle
    that stays home has the route ``(depot,)``. ``lengths[v]`` is its closed route length
    and ``loads[v]`` the demand served on each of its trips.
    """

    routes: tuple[tuple[int, ...], ...]
    lengths: tuple[float, ...]
    loads: tuple[tuple[float, ...], ...]

    @property
    def makespan(self) -> float:
        """Length of the longest route: the time until the whole fleet is home, at one speed."""
        return max(self.lengths, default=0.0)


def solve_fleet(
    distance_matrix: np.ndarray,
    depot: int = 0,
    *,
    vehicles: int = 1,
    capacity: float | None = None,
    demands: np.ndarray | None = None,
    time_limit_s: float = 2.0,
    first_solution: str | None = None,
    span_weight: float = 100.0,
    max_nodes: int = MAX_NODES,
) -> FleetSolution:
    """Routes for ``vehicles`` vehicles through every node, each carrying ``capacity``.

    ``demands[i]`` (default 1 per node, 0 at the depot) is what node i uses of the tank;
    a vehicle returns to the depot to refill whenever its next stop would exceed
    ``capacity`` (None: unlimited). The cost is the total driven length plus
    ``span_weight`` times the longest route, so the fleet finishes early and does not
    drive needlessly. OR-Tools models it as vehicles, a capacity dimension and optional
    refill copies of the depot whose slack resets the load. With one vehicle and no
    capacity this is ``solve_tour`` (exact for small instances).
    """
    d = _check_matrix(distance_matrix, depot, max_nodes)
    depot, n = int(depot), len(d)
    if not (isinstance(vehicles, int) and not isinstance(vehicles, bool) and vehicles >= 1):
        raise VinescoutError(f"vehicles must be an integer >= 1, got {vehicles!r}")
    if not (isinstance(time_limit_s, (int, float)) and math.isfinite(time_limit_s) and time_limit_s > 0):
        raise VinescoutError(f"time_limit_s must be a positive number of seconds, got {time_limit_s!r}")
    if first_solution is None:
        first_solution = "PATH_CHEAPEST_ARC" if capacity is None else "PARALLEL_CHEAPEST_INSERTION"
    _check_strategy(first_solution)
    if not (math.isfinite(span_weight) and span_weight >= 0):
        raise VinescoutError(f"span_weight must be a finite number >= 0, got {span_weight!r}")
    dem = np.ones(n) if demands is None else np.asarray(demands, dtype=float).reshape(-1)
    if dem.shape != (n,):
        raise VinescoutError(f"demands has {dem.size} values for {n} nodes")
    if not np.all(np.isfinite(dem)) or np.any(dem < 0):
        raise VinescoutError("demands must be finite and >= 0")
    dem = dem.copy()
    dem[depot] = 0.0
    if capacity is not None:
        if not (math.isfinite(capacity) and capacity > 0):
            raise VinescoutError(f"capacity must be a positive number, got {capacity!r}")
        too_big = np.flatnonzero(dem > capacity)
        if len(too_big):
            i = int(too_big[0])
            raise VinescoutError(f"node {i} needs {dem[i]:g}, more than the capacity {capacity:g} of a full tank")
        if not np.allclose(dem, np.round(dem)) or capacity != round(capacity):
            raise VinescoutError("with a capacity, demands and capacity must be whole numbers (OR-Tools counts units)")
    others = [i for i in range(n) if i != depot]

    def _solution(routes: list[list[int]]) -> FleetSolution:
        lengths = tuple(tour_length(d, r) for r in routes)
        loads = []
        for r in routes:
            trips, cur = [], 0.0
            for node in r[1:]:
                if node == depot:
                    trips.append(cur)
                    cur = 0.0
                else:
                    cur += float(dem[node])
            trips.append(cur)
            loads.append(tuple(trips) if len(r) > 1 else ())
        return FleetSolution(tuple(tuple(r) for r in routes), lengths, tuple(loads))

    if not others:
        return _solution([[depot] for _ in range(vehicles)])
    if vehicles == 1 and (capacity is None or dem.sum() <= capacity):
        tour = solve_tour(d, depot, time_limit_s=time_limit_s, first_solution=first_solution, max_nodes=max_nodes)
        return _solution([tour])
    refills = 0 if capacity is None else max(0, int(math.ceil(dem.sum() / capacity)) - 1)
    routes = _ortools_routes(d, depot, vehicles=vehicles, time_limit_s=time_limit_s, first_solution=first_solution,
                             demands=dem, capacity=capacity, refills=refills, span_weight=span_weight)
    return _solution(routes)


# --- checks and the OR-Tools model -----------------------------------------------------


def _check_matrix(distance_matrix: np.ndarray, depot: int, max_nodes: int) -> np.ndarray:
    try:
        d = np.asarray(distance_matrix, dtype=float)
    except (TypeError, ValueError) as e:
        raise VinescoutError(f"distance matrix must be numeric: {e}") from None
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise VinescoutError(f"distance matrix must be square (n, n), got shape {d.shape}")
    n = d.shape[0]
    if n == 0:
        raise VinescoutError("distance matrix is empty: a tour needs at least the depot")
    if n > max_nodes:
        raise VinescoutError(f"{n} nodes is more than max_nodes={max_nodes}: split the field or raise the limit "
                         "(OR-Tools gets the whole matrix and slows down quadratically)")
    bad = ~np.isfinite(d)
    if bad.any():
        i, j = map(int, np.argwhere(bad)[0])
        raise VinescoutError(f"distance matrix has a non-finite entry {d[i, j]} at [{i}, {j}] (NaN or inf): "
                         "every node must be reachable from every other")
    if (d < 0).any():
        i, j = map(int, np.argwhere(d < 0)[0])
        raise VinescoutError(f"distance matrix has a negative entry {d[i, j]:g} at [{i}, {j}]")
    if d.max(initial=0.0) * COST_SCALE > MAX_COST:
        raise VinescoutError(f"distance matrix entries up to {d.max():g} m overflow the centimetre integer costs")
    if not (isinstance(depot, (int, np.integer)) and not isinstance(depot, bool) and 0 <= depot < n):
        raise VinescoutError(f"depot must be a node index in [0, {n - 1}], got {depot!r}")
    return d


def _check_strategy(name: str) -> None:
    if name not in FIRST_SOLUTIONS:
        raise VinescoutError(f"unknown first_solution {name!r}; choose one of {', '.join(FIRST_SOLUTIONS)}")


def _ortools_routes(
    d: np.ndarray,
    depot: int,
    *,
    vehicles: int,
    time_limit_s: float,
    first_solution: str,
    demands: np.ndarray | None = None,
    capacity: float | None = None,
    refills: int = 0,
    span_weight: float = 0.0,
    metaheuristic: str = "GUIDED_LOCAL_SEARCH",
) -> list[list[int]]:
    """Solve with OR-Tools routing; nodes n.. n+refills-1 are optional copies of the depot."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(d)
    node_of = list(range(n)) + [depot] * refills  # model node -> matrix node
    cost = np.rint(d[np.ix_(node_of, node_of)] * COST_SCALE).astype(np.int64)
    manager = pywrapcp.RoutingIndexManager(len(node_of), vehicles, depot)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(cost.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    if vehicles > 1 and span_weight > 0:
        horizon = int(cost.max(axis=1).sum()) + 1  # no route is longer: each node left once
        routing.AddDimension(transit, 0, horizon, True, "distance")
        routing.GetDimensionOrDie("distance").SetGlobalSpanCostCoefficient(int(round(span_weight)))
    if capacity is not None:
        k = int(round(capacity))
        units = [int(round(demands[m])) if i < n else -k for i, m in enumerate(node_of)]
        demand_cb = routing.RegisterUnaryTransitVector(units)
        routing.AddDimension(demand_cb, k, k, True, "load")
        load = routing.GetDimensionOrDie("load")
        for i in range(len(node_of)):
            if i >= n:
                routing.AddDisjunction([manager.NodeToIndex(i)], 0)  # a refill is optional
            elif i != depot:
                load.SlackVar(manager.NodeToIndex(i)).SetValue(0)  # only refills reset the load
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy, first_solution)
    params.local_search_metaheuristic = getattr(routing_enums_pb2.LocalSearchMetaheuristic, metaheuristic)
    params.time_limit.FromMilliseconds(max(1, int(round(time_limit_s * 1000))))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        tank = "" if capacity is None else f", capacity {capacity:g}"  # named only when one was given
        raise RuntimeError(f"OR-Tools found no solution within {time_limit_s:g} s "
                           f"({n} nodes, {vehicles} vehicles{tank}); raise the time limit")
    routes = []
    for v in range(vehicles):
        index = routing.Start(v)
        route: list[int] = []
        while not routing.IsEnd(index):
            route.append(node_of[manager.IndexToNode(index)])
            index = solution.Value(routing.NextVar(index))
        routes.append(_drop_idle_refills(route, depot))
    return routes


def _drop_idle_refills(route: list[int], depot: int) -> list[int]:
    """Remove refill stops that are back to back or at the very end (zero-length legs)."""
    out = [route[0]]
    for node in route[1:]:
        if node == depot and out[-1] == depot:
            continue
        out.append(node)
    while len(out) > 1 and out[-1] == depot:
        out.pop()
    return out
