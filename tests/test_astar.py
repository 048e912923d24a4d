"""A* against an independent Dijkstra (networkx), input validation, b*, and the fixtures."""

from __future__ import annotations

import dataclasses
import heapq
import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial import ConvexHull

from vinescout.grid import CellClass
from vinescout.planning.astar import AStarResult, astar, effective_branching_factor, warmup
from vinescout.planning.costs import cell_costs
from vinescout.sensing.local_fixtures import FIXTURES, START, fixture_map, fixture

INF = math.inf
SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ---------------------------------------------------------------- reference solver


def reference_cost(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Dijkstra over the same directed graph: u -> v costs step + cost[v], no corner cutting."""
    n, m = cost.shape
    fin = np.isfinite(cost)
    g = nx.DiGraph()
    g.add_nodes_from((r, c) for r in range(n) for c in range(m) if fin[r, c])
    for r in range(n):
        for c in range(m):
            if not fin[r, c]:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    vr, vc = r + dr, c + dc
                    if (dr, dc) == (0, 0) or not (0 <= vr < n and 0 <= vc < m) or not fin[vr, vc]:
                        continue
                    if dr and dc and not (fin[r, vc] and fin[vr, c]):
                        continue
                    g.add_edge((r, c), (vr, vc), weight=math.hypot(dr, dc) + float(cost[vr, vc]))
    try:
        return float(nx.dijkstra_path_length(g, start, goal))
    except nx.NetworkXNoPath:
        return INF


def path_cost(cost: np.ndarray, path: np.ndarray) -> float:
    """Sum of step costs along ``path``, asserting every step is legal."""
    total = 0.0
    for (r0, c0), (r1, c1) in zip(path[:-1].tolist(), path[1:].tolist()):
        dr, dc = r1 - r0, c1 - c0
        assert max(abs(dr), abs(dc)) == 1, f"not an 8-connected step: {(r0, c0)} -> {(r1, c1)}"
        if dr and dc:
            assert np.isfinite(cost[r0, c1]) and np.isfinite(cost[r1, c0]), f"corner cut at {(r0, c0)}"
        total += math.hypot(dr, dc) + float(cost[r1, c1])
    return total


def check_valid(cost: np.ndarray, res: AStarResult, start, goal) -> None:
    p = res.path
    assert p is not None
    assert p.ndim == 2 and p.shape[1] == 2 and np.issubdtype(p.dtype, np.integer)
    assert tuple(p[0].tolist()) == tuple(start) and tuple(p[-1].tolist()) == tuple(goal)
    assert np.isfinite(cost[p[:, 0], p[:, 1]]).all()
    assert len({tuple(q) for q in p.tolist()}) == len(p), "path revisits a cell"
    assert path_cost(cost, p) == pytest.approx(res.cost, rel=1e-9, abs=1e-9)


# ---------------------------------------------------------------- random problems


@st.composite
def problems(draw, min_side: int = 1, max_side: int = 25):
    rows = draw(st.integers(min_side, max_side))
    cols = draw(st.integers(min_side, max_side))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    p_obs = draw(st.sampled_from([0.0, 0.1, 0.25, 0.4, 0.55]))
    mode = draw(st.sampled_from(["S", "W", "uniform", "positive", "float32"]))
    if mode in ("S", "W"):
        classes = rng.integers(0, 4, size=(rows, cols)).astype(np.uint8)
        classes[rng.random((rows, cols)) < p_obs] = CellClass.OBSTACLE
        cost = cell_costs(classes, mode)
    else:
        lo = 5.0 if mode == "positive" else 0.0
        cost = rng.uniform(lo, 100.0, size=(rows, cols))
        if mode == "uniform":
            cost[rng.random((rows, cols)) < 0.2] = 0.0
        cost[rng.random((rows, cols)) < p_obs] = INF
        if mode == "float32":
            cost = cost.astype(np.float32)
    start = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    goal = start if draw(st.integers(0, 9)) == 0 else (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    for p in (start, goal):
        if not np.isfinite(cost[p]):
            cost[p] = 1.0
    return cost, start, goal


def check_against_reference(cost, start, goal) -> None:
    before = cost.copy()
    res = astar(cost, start, goal)
    np.testing.assert_array_equal(cost, before)  # input untouched
    ref = reference_cost(cost.astype(np.float64), start, goal)
    assert res.expanded > 0
    assert res.generated >= res.expanded
    if ref == INF:
        assert res.path is None and res.cost == INF and res.depth is None and not res.found
        return
    assert res.cost == pytest.approx(ref, rel=1e-9, abs=1e-9)
    check_valid(cost, res, start, goal)
    if start == goal:
        assert res.cost == 0.0 and res.path.shape == (1, 2) and res.depth == 0


@settings(SETTINGS, max_examples=150)
@given(problems())
def test_matches_dijkstra_small(problem) -> None:
    check_against_reference(*problem)


@settings(SETTINGS, max_examples=15)
@given(problems(min_side=40, max_side=40))
def test_matches_dijkstra_40x40(problem) -> None:
    check_against_reference(*problem)


@settings(SETTINGS, max_examples=100)
@given(
    hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=6),
        elements=st.sampled_from([0.0, 1.0, 25.0, 50.0, 75.0, INF]),
    ),
    st.data(),
)
def test_matches_dijkstra_tiny_shrinkable(cost, data) -> None:
    rows, cols = cost.shape
    start = (data.draw(st.integers(0, rows - 1)), data.draw(st.integers(0, cols - 1)))
    goal = (data.draw(st.integers(0, rows - 1)), data.draw(st.integers(0, cols - 1)))
    cost[start] = min(cost[start], 75.0)
    cost[goal] = min(cost[goal], 75.0)
    check_against_reference(cost, start, goal)


def ordered_astar(cost: np.ndarray, start, goal) -> tuple[list[list[int]] | None, int]:
    """Plain A* with the documented order (f, then h, then flat index) and lazy deletion."""
    n, m = cost.shape
    cmin = float(cost.min())
    kd = math.sqrt(2.0) - 1.0

    def h(r: int, c: int) -> float:
        dr, dc = abs(r - goal[0]), abs(c - goal[1])
        big = max(dr, dc)
        return big + kd * min(dr, dc) + cmin * big

    order = [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)]
    g, parent, closed = {start: 0.0}, {}, set()
    heap = [(h(*start), h(*start), start[0] * m + start[1], start)]
    expanded = 0
    while heap:
        *_, u = heapq.heappop(heap)
        if u in closed:
            continue
        closed.add(u)
        expanded += 1
        if u == goal:
            path = [list(u)]
            while u != start:
                u = parent[u]
                path.append(list(u))
            return path[::-1], expanded
        for dr, dc in order:
            v = (u[0] + dr, u[1] + dc)
            if not (0 <= v[0] < n and 0 <= v[1] < m) or v in closed or not np.isfinite(cost[v]):
                continue
            if dr and dc and not (np.isfinite(cost[u[0], v[1]]) and np.isfinite(cost[v[0], u[1]])):
                continue
            ng = g[u] + (1.0 if not (dr and dc) else math.sqrt(2.0)) + float(cost[v])
            if ng < g.get(v, INF):
                g[v], parent[v] = ng, u
                hv = h(*v)
                heapq.heappush(heap, (ng + hv, hv, v[0] * m + v[1], v))
    return None, expanded


@settings(SETTINGS, max_examples=60)
@given(problems())
def test_tie_order_is_the_documented_one(problem) -> None:
    """Same expansions and the very same path as a plain A* with the (f, h, index) order."""
    cost, start, goal = problem
    cost = cost.astype(np.float64)
    res = astar(cost, start, goal)
    path, expanded = ordered_astar(cost, start, goal)
    assert res.expanded == expanded
    assert (res.path is None and path is None) or res.path.tolist() == path


def test_start_equals_goal() -> None:
    res = astar(np.zeros((5, 5)), (2, 3), (2, 3))
    assert res.cost == 0.0 and res.path.tolist() == [[2, 3]] and res.expanded == 1


def test_unreachable_behind_wall() -> None:
    cost = np.zeros((7, 7))
    cost[:, 3] = INF
    res = astar(cost, (3, 0), (3, 6))
    assert res.path is None and res.cost == INF
    assert res.expanded == 21  # the whole left half, then the open list runs dry


def test_no_corner_cutting_through_diagonal_gap() -> None:
    cost = np.array([[0.0, INF], [INF, 0.0]])
    assert astar(cost, (0, 0), (1, 1)).path is None
    cost = np.array([[0.0, 0.0], [INF, 0.0]])
    res = astar(cost, (0, 0), (1, 1))
    assert res.path.tolist() == [[0, 0], [0, 1], [1, 1]] and res.cost == pytest.approx(2.0)


def test_diagonal_prices_sqrt2() -> None:
    res = astar(np.zeros((4, 4)), (0, 0), (3, 3))
    assert res.cost == pytest.approx(3 * math.sqrt(2)) and len(res.path) == 4


def test_deterministic_and_frozen() -> None:
    cost = cell_costs(fixture("A").classes, "S")
    a, b = astar(cost, START, (20, 39)), astar(cost, START, (20, 39))
    np.testing.assert_array_equal(a.path, b.path)
    assert (a.cost, a.expanded, a.generated) == (b.cost, b.expanded, b.generated)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.cost = 0.0  # type: ignore[misc]


def test_accepts_float32_and_nested_lists() -> None:
    grid = [[0.0, 1.0, 0.0], [0.0, INF, 0.0], [0.0, 0.0, 0.0]]
    r64 = astar(np.array(grid), (0, 0), (2, 2))
    assert astar(grid, (0, 0), (2, 2)).cost == r64.cost
    assert astar(np.array(grid, dtype=np.float32), (0, 0), (2, 2)).cost == pytest.approx(r64.cost)
    assert astar(np.array(grid), np.array([0, 0]), (np.int32(2), np.int64(2))).cost == r64.cost


def test_warmup_returns_seconds() -> None:
    from vinescout.planning import _astar_kernel

    t = warmup()
    assert t >= 0.0 and _astar_kernel.search.signatures  # compiled (or loaded from the cache)


# ---------------------------------------------------------------- bad input

G = np.zeros((40, 40))


def _with(value, at=(1, 1)):
    a = np.zeros((4, 4))
    a[at] = value
    return a


@pytest.mark.parametrize(
    ("cost", "start", "goal", "match"),
    [
        (np.zeros((4, 4), dtype=np.int64), (0, 0), (1, 1), r"cell_cost .*dtype int64"),
        (np.zeros((4, 4), dtype=bool), (0, 0), (1, 1), r"cell_cost .*dtype bool"),
        (np.zeros((4, 4), dtype=complex), (0, 0), (1, 1), r"cell_cost .*dtype complex128"),
        (np.zeros((4, 4), dtype=object), (0, 0), (1, 1), r"cell_cost .*dtype object"),
        (np.zeros(4), (0, 0), (1, 1), r"cell_cost must be 2-D"),
        (np.zeros((2, 2, 2)), (0, 0), (1, 1), r"cell_cost must be 2-D"),
        (np.zeros((0, 5)), (0, 0), (1, 1), r"cell_cost is empty"),
        (_with(np.nan), (0, 0), (3, 3), r"cell_cost contains NaN"),
        (_with(-1.0), (0, 0), (3, 3), r"cell_cost must be >= 0"),
        (_with(-INF), (0, 0), (3, 3), r"cell_cost must be >= 0"),
        (G, (0, 0, 0), (1, 1), r"astar: start must be a \(row, col\) pair of integers"),
        (G, (0,), (1, 1), r"astar: start must be a \(row, col\) pair"),
        (G, 5, (1, 1), r"astar: start must be a \(row, col\) pair"),
        (G, None, (1, 1), r"astar: start must be a \(row, col\) pair"),
        (G, (1.0, 2.0), (1, 1), r"astar: start must be a \(row, col\) pair"),
        (G, (True, 0), (1, 1), r"astar: start must be a \(row, col\) pair"),
        (G, "ab", (1, 1), r"astar: start must be a \(row, col\) pair"),
        (G, (0, 0), (1, 1.5), r"astar: goal must be a \(row, col\) pair"),
        (G, (0, 0), (3, 50), r"^astar: goal \(3, 50\) is outside the 40x40 grid$"),
        (G, (-1, 0), (3, 5), r"^astar: start \(-1, 0\) is outside the 40x40 grid$"),
        (np.zeros((3, 7)), (0, 0), (3, 0), r"astar: goal \(3, 0\) is outside the 3x7 grid"),
        (_with(INF, (0, 0)), (0, 0), (3, 3), r"astar: start \(0, 0\) is on a non-traversable \(inf\) cell"),
        (_with(INF, (3, 3)), (0, 0), (3, 3), r"astar: goal \(3, 3\) is on a non-traversable \(inf\) cell"),
    ],
)
def test_bad_input_raises(cost, start, goal, match) -> None:
    with pytest.raises(ValueError, match=match):
        astar(cost, start, goal)


# ---------------------------------------------------------------- effective branching factor


def test_branching_factor_known_values() -> None:
    assert effective_branching_factor(3, 1) == 3.0
    assert effective_branching_factor(6, 2) == pytest.approx(2.0, rel=1e-12)
    assert effective_branching_factor(14, 3) == pytest.approx(2.0, rel=1e-12)
    assert effective_branching_factor(3, 3) == 1.0
    assert effective_branching_factor(0, 5) == 0.0


def test_branching_factor_degenerate_cases() -> None:
    assert math.isnan(effective_branching_factor(5, 0))  # d = 0: empty sum
    b = effective_branching_factor(2, 5)  # N < d: a root below 1
    assert 0 < b < 1 and sum(b**k for k in range(1, 6)) == pytest.approx(2.0)
    unreachable = astar(np.array([[0.0, INF, 0.0]]), (0, 0), (0, 2))
    assert math.isnan(effective_branching_factor(unreachable))
    assert math.isnan(effective_branching_factor(astar(np.zeros((2, 2)), (0, 0), (0, 0))))
    with pytest.raises(ValueError, match="give d"):
        effective_branching_factor(10)
    with pytest.raises(ValueError, match="d >= 0"):
        effective_branching_factor(10, -1)
    with pytest.raises(ValueError, match="N >= 0"):
        effective_branching_factor(-1, 3)
    with pytest.raises(ValueError, match="finite N"):
        effective_branching_factor(math.inf, 3)


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 10**7), st.integers(1, 3000))
def test_branching_factor_solves_equation(n: int, d: int) -> None:
    b = effective_branching_factor(n, d)
    assert b > 0 and math.isfinite(b)
    total = 0.0
    for _ in range(d):
        total = (total + 1.0) * b
    assert total == pytest.approx(n, rel=1e-8)


def test_branching_factor_of_result_uses_expanded_and_depth() -> None:
    res = astar(cell_costs(fixture("B").classes, "W"), START, (20, 39))
    assert effective_branching_factor(res) == effective_branching_factor(res.expanded, res.depth)
    assert effective_branching_factor(res) > 1.0


# ---------------------------------------------------------------- fixtures


@pytest.fixture(scope="module", params=sorted(FIXTURES))
def fx(request):
    return FIXTURES[request.param]()


def test_fixture_map_is_well_formed(fx) -> None:
    cls = fx.classes
    assert cls.shape == (40, 40) and cls.dtype == np.uint8
    assert fx.start == (20, 0) and fx.goal[1] == 39 and fx.name and fx.description
    assert cls[fx.start] == CellClass.GLOBAL_PATH
    assert cls[fx.goal] in (CellClass.GLOBAL_PATH, CellClass.FREE, CellClass.UNKNOWN)
    obs = cls == CellClass.OBSTACLE
    # safety = within 2 cells (Chebyshev) of an obstacle, obstacles excluded
    pad = np.pad(obs, 2)
    near = np.zeros_like(obs)
    for dr in range(5):
        for dc in range(5):
            near |= pad[dr : dr + 40, dc : dc + 40]
    np.testing.assert_array_equal(cls == CellClass.SAFETY, near & ~obs)
    # free cells lie in the 45 degree wedge; there is shadow behind the obstacle
    rr, cc = np.nonzero(cls == CellClass.FREE)
    assert len(rr) > 0 and (np.abs(np.degrees(np.arctan2(rr - 20, cc))) <= 22.5 + 1e-9).all()
    wedge_unknown = (cls == CellClass.UNKNOWN) & (
        np.abs(np.degrees(np.arctan2(*np.mgrid[-20:20, 0:40]))) <= 22.5
    )
    assert wedge_unknown.any()
    # the global path is the row-20 line, wherever it is not obstacle or safety
    row = cls[20]
    assert ((row == CellClass.GLOBAL_PATH) | (row >= CellClass.SAFETY)).all()
    np.testing.assert_array_equal(fixture_map(obs), cls)


def test_fixture_blocks_the_global_path(fx) -> None:
    assert (fx.classes[20, fx.start[1] : fx.goal[1] + 1] == CellClass.OBSTACLE).any()


def test_fixture_obstacle_is_non_convex(fx) -> None:
    rr, cc = np.nonzero(fx.obstacles)
    corners = np.concatenate([np.stack([rr + a, cc + b], 1) for a in (0, 1) for b in (0, 1)])
    hull_area = ConvexHull(corners).volume
    assert len(rr) / hull_area < 0.8


def test_fixtures_are_distinct_and_fresh() -> None:
    maps = [FIXTURES[k]().classes for k in sorted(FIXTURES)]
    assert len(maps) == 5
    assert len({m.tobytes() for m in maps}) == 5
    a = fixture("a")
    a.classes[:] = 0
    assert fixture("A").classes.any()
    with pytest.raises(ValueError, match="unknown fixture"):
        fixture("Z")


def test_fixture_w_versus_s(fx) -> None:
    w_cost = cell_costs(fx.classes, "W")
    s_cost = cell_costs(fx.classes, "S")
    rw = astar(w_cost, fx.start, fx.goal)
    rs = astar(s_cost, fx.start, fx.goal)
    for res, cost in ((rw, w_cost), (rs, s_cost)):
        check_valid(cost, res, fx.start, fx.goal)
        assert not (fx.classes[res.path[:, 0], res.path[:, 1]] == CellClass.OBSTACLE).any()
    # W is optimal under W; S is optimal under S
    assert rw.cost <= path_cost(w_cost, rs.path) + 1e-9
    assert rs.cost <= path_cost(s_cost, rw.path) + 1e-9
    cw = fx.classes[rw.path[:, 0], rw.path[:, 1]]
    cs = fx.classes[rs.path[:, 0], rs.path[:, 1]]
    # W keeps off cells not known to be clear (unknown or safety) at least as well as S,
    # and off the safety ring strictly better; on its own, the unknown count can be higher
    # for W, which swings wide of the ring through unseen cells (unknown 50 < safety 75).
    assert (cw >= CellClass.UNKNOWN).sum() <= (cs >= CellClass.UNKNOWN).sum()
    assert (cw == CellClass.SAFETY).sum() < (cs == CellClass.SAFETY).sum()
    # the paper's observation: W expands more nodes than S
    assert rw.expanded > rs.expanded


def test_costs_that_could_overflow_are_refused_not_reported_unreachable() -> None:
    huge = np.full((5, 5), 1e308)  # a 4-step path sums past 1.8e308
    with pytest.raises(ValueError, match="sum past the floating-point range"):
        astar(huge, (0, 0), (4, 4))
    ok = np.full((5, 5), 1e290)
    r = astar(ok, (0, 0), (4, 4))
    assert r.found and np.isfinite(r.cost) and r.cost == pytest.approx(4 * (1e290 + math.sqrt(2)))


# ---------------------------------------------------------------- kernel structure
# The kernel keeps its open list in f-buckets in front of a small heap, reuses a workspace
# across calls, validates the grid in its first pass and retries with more room when the
# open list outgrows its first allocation. None of that may change a result.


def summed_as_searched(cost: np.ndarray, path: np.ndarray) -> float:
    """Path cost summed in the search's order, g = (g + step) + cost: equal to its cost exactly."""
    total = 0.0
    for (r0, c0), (r1, c1) in zip(path[:-1].tolist(), path[1:].tolist()):
        total = total + (1.0 if r0 == r1 or c0 == c1 else math.sqrt(2.0)) + float(cost[r1, c1])
    return total


def _random_grid(rng: np.random.Generator, rows: int, cols: int, mode: str, p_obs: float) -> np.ndarray:
    if mode in ("S", "W"):
        classes = rng.integers(0, 4, size=(rows, cols)).astype(np.uint8)
        classes[rng.random((rows, cols)) < p_obs] = CellClass.OBSTACLE
        return cell_costs(classes, mode)
    if mode == "integer":
        cost = rng.integers(0, 4, size=(rows, cols)).astype(np.float64)
    elif mode == "tiny":
        cost = rng.uniform(0.0, 1e-3, size=(rows, cols))
    elif mode == "huge":
        cost = rng.uniform(0.5, 1.0, size=(rows, cols)) * (1e300 / (4 * rows * cols))
    else:
        cost = rng.uniform(0.0, 100.0, size=(rows, cols))
    cost[rng.random((rows, cols)) < p_obs] = INF
    return cost


@pytest.mark.parametrize("seed", range(12))
def test_matches_dijkstra_and_the_documented_order_on_larger_grids(seed) -> None:
    """60-90 cells a side, random obstacles and costs: optimal cost (Dijkstra), and the very
    path, cost and expansion count of the plain A* with the documented order."""
    rng = np.random.default_rng(1000 + seed)
    rows, cols = (int(x) for x in rng.integers(60, 91, size=2))
    mode = ["S", "W", "uniform", "integer", "tiny", "huge"][seed % 6]
    cost = _random_grid(rng, rows, cols, mode, [0.0, 0.15, 0.3][seed % 3])
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    goal = (int(rng.integers(rows)), int(rng.integers(cols)))
    cost[start] = cost[goal] = 1.0
    res = astar(cost, start, goal)
    ref = reference_cost(cost, start, goal)
    path, expanded = ordered_astar(cost, start, goal)
    assert res.expanded == expanded
    if ref == INF:
        assert res.path is None and path is None
        return
    assert res.cost == pytest.approx(ref, rel=1e-9)
    assert res.path.tolist() == path
    assert res.cost == summed_as_searched(cost, res.path)
    check_valid(cost, res, start, goal)


@pytest.mark.parametrize("metric", ["W", "S"])
def test_fixtures_follow_the_documented_order(fx, metric) -> None:
    cost = cell_costs(fx.classes, metric)
    res = astar(cost, fx.start, fx.goal)
    path, expanded = ordered_astar(cost, fx.start, fx.goal)
    assert res.expanded == expanded and res.path.tolist() == path
    assert res.cost == summed_as_searched(cost, res.path)


def test_full_open_list_is_retried_with_room(monkeypatch) -> None:
    """An open list that outgrows the first workspace restarts with room for every entry."""
    import importlib

    from vinescout.planning import _astar_kernel

    astar_module = importlib.import_module("vinescout.planning.astar")  # the package exports the function
    cost = cell_costs(fixture("C").classes, "W")
    expected = astar(cost, START, (20, 39))
    n, _ = astar_module._sizes[cost.shape]
    # the kernel itself reports it ...
    ws = np.empty(n)
    assert _astar_kernel.search(cost, START[0] * 40, 20 * 40 + 39, ws, 8)[0] == _astar_kernel.FULL
    # ... and astar starts again with room
    monkeypatch.setitem(astar_module._sizes, cost.shape, (n, 8))
    res = astar(cost, START, (20, 39))
    assert (res.cost, res.expanded, res.generated) == (expected.cost, expected.expanded, expected.generated)
    np.testing.assert_array_equal(res.path, expected.path)


def test_workspace_reuse_across_shapes_does_not_leak() -> None:
    """Grids of other shapes in between (so the workspace is reused, stale) change nothing."""
    rng = np.random.default_rng(5)
    grids = [(_random_grid(rng, r, c, "uniform", 0.2), (0, 0), (r - 1, c - 1)) for r, c in
             [(50, 70), (3, 4), (70, 50), (1, 9), (40, 40)]]
    for cost, s, g in grids:
        cost[s] = cost[g] = 0.0
    first = [astar(*x) for x in grids]
    with pytest.raises(ValueError):
        astar(_with(np.nan), (0, 0), (3, 3))  # an error in between leaves nothing behind
    again = [astar(*x) for x in reversed(grids)][::-1]
    for a, b in zip(first, again):
        assert (a.cost, a.expanded, a.generated) == (b.cost, b.expanded, b.generated)
        assert (a.path is None and b.path is None) or a.path.tolist() == b.path.tolist()


def test_threads_get_their_own_workspace() -> None:
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(9)
    jobs = []
    for _ in range(16):
        cost = _random_grid(rng, 60, 60, "W", 0.1)
        cost[0, 0] = cost[59, 59] = 0.0
        jobs.append(cost)
    serial = [astar(c, (0, 0), (59, 59)) for c in jobs]
    with ThreadPoolExecutor(4) as pool:
        parallel = list(pool.map(lambda c: astar(c, (0, 0), (59, 59)), jobs))
    for a, b in zip(serial, parallel):
        assert (a.cost, a.expanded) == (b.cost, b.expanded)


@pytest.mark.parametrize(
    ("cost", "start", "goal", "match"),
    [
        # the grid's values are reported before a bad start or goal, the start before the goal
        (_with(np.nan), (9, 9), (3, 3), r"cell_cost contains NaN"),
        (_with(-2.0), "x", (3, 3), r"cell_cost must be >= 0 \(or inf\), found -2.0"),
        (_with(-np.nan), (0, 0), (3, 3), r"cell_cost contains NaN"),  # a NaN with its sign bit set
        (_with(-np.nan, (0, 0)), (0, 0), (3, 3), r"cell_cost contains NaN"),
        (_with(-1e-300), (0, 0), (3, 3), r"found -1e-300"),
        (_with(INF, (0, 0)), (0, 0), (3, 9), r"astar: start \(0, 0\) is on a non-traversable"),
        (_with(INF, (3, 3)), (0, 9), (3, 3), r"astar: start \(0, 9\) is outside"),
    ],
)
def test_error_order(cost, start, goal, match) -> None:
    with pytest.raises(ValueError, match=match):
        astar(cost, start, goal)


def test_negative_zero_is_a_valid_cost() -> None:
    cost = np.zeros((5, 5))
    cost[2, :4] = -0.0
    res = astar(cost, (0, 0), (4, 4))
    assert res.cost == astar(np.zeros((5, 5)), (0, 0), (4, 4)).cost == 4 * math.sqrt(2)


def test_non_contiguous_and_big_endian_grids() -> None:
    base = cell_costs(fixture("D").classes, "W")
    expected = astar(base, START, (20, 39))
    wide = np.zeros((40, 80))
    wide[:, ::2] = base
    for variant in (np.asfortranarray(base), wide[:, ::2], base.astype(">f8")):
        res = astar(variant, START, (20, 39))
        assert (res.cost, res.expanded) == (expected.cost, expected.expanded)
