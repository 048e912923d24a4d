"""The oracle's two parts: grid shortest paths (against networkx) and the most waypoints
within a budget (exact answers by hand and by enumeration, OR-Tools against them)."""

from __future__ import annotations

import itertools
import math

import networkx as nx
import numpy as np
import pytest

from vinescout.planning.orienteering import grid_distances, most_visits


def _nx_distances(blocked: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """The same graph built edge by edge: 8 neighbours, diagonal only past two free sides."""
    h, w = blocked.shape
    g = nx.Graph()
    for r in range(h):
        for c in range(w):
            if blocked[r, c]:
                continue
            g.add_node((r, c))
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                rr, cc = r + dr, c + dc
                if not (0 <= rr < h and 0 <= cc < w) or blocked[rr, cc]:
                    continue
                if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                    continue
                g.add_edge((r, c), (rr, cc), weight=math.sqrt(2) if dr and dc else 1.0)
    out = np.full((len(cells), len(cells)), np.inf)
    for i, a in enumerate(map(tuple, cells)):
        if a not in g:
            continue
        lengths = nx.single_source_dijkstra_path_length(g, a)
        for j, b in enumerate(map(tuple, cells)):
            out[i, j] = lengths.get(b, np.inf)
    np.fill_diagonal(out, 0.0)
    return out


@pytest.mark.parametrize("seed", range(4))
def test_grid_distances_match_networkx_on_random_grids(seed):
    rng = np.random.default_rng(seed)
    blocked = rng.random((14, 17)) < 0.3
    cells = np.argwhere(~blocked)[rng.choice(int((~blocked).sum()), 6, replace=False)]
    cells = np.vstack([cells, np.argwhere(blocked)[:1]])  # a blocked cell reaches nothing
    got = grid_distances(blocked, 0.1, cells)
    want = _nx_distances(blocked, cells) * 0.1
    assert np.array_equal(np.isinf(got), np.isinf(want))
    fin = np.isfinite(want)
    assert np.allclose(got[fin], want[fin], rtol=0, atol=1e-9)
    assert np.isinf(got[-1, :-1]).all() and np.isinf(got[:-1, -1]).all()


def test_a_diagonal_step_never_cuts_an_obstacle_corner():
    # two free cells touching only at a corner, the two cells beside the step blocked
    blocked = np.array([[False, True], [True, False]])
    d = grid_distances(blocked, 1.0, np.array([[0, 0], [1, 1]]))
    assert np.isinf(d[0, 1])
    d = grid_distances(np.zeros((2, 2), dtype=bool), 1.0, np.array([[0, 0], [1, 1]]))
    assert d[0, 1] == pytest.approx(math.sqrt(2))


def _line(xs) -> np.ndarray:
    x = np.asarray(xs, dtype=float)
    return np.abs(x[:, None] - x[None, :])


def test_most_visits_on_a_line_by_hand():
    # start at 0; nodes at 1, 2, 3 east and -1 west. 4 m: east to 3 is 3 m, then -1 is 4 more;
    # west first (1) and back east to 3 (4) is 5 m: so 4 nodes (0, 1, 2, 3) or (0, -1, 1, 2: 1+2+1=4)
    d = _line([0, 1, 2, 3, -1])
    v = most_visits(d, 4.0)
    assert v.count == 4 and v.exact and v.order == (0, 1, 2, 3) and v.length_m == 3.0  # the shorter of the two
    assert most_visits(d, 5.0).count == 5 and most_visits(d, 5.0).length_m == pytest.approx(5.0)
    assert most_visits(d, 0.5).order == (0,)
    # the same on OR-Tools' side (exact search switched off)
    for budget, count in ((4.0, 4), (5.0, 5), (0.5, 1), (2.0, 3)):
        v = most_visits(d, budget, exact_max_nodes=1, time_limit_s=0.5)
        assert (v.count, v.exact) == (count, False) and v.length_m <= budget + 1e-9
        assert v.arrival_m[0] == 0.0 and v.arrival_m[-1] == pytest.approx(v.length_m)


def _brute(d: np.ndarray, budget: float) -> int:
    n = len(d)
    for k in range(n - 1, 0, -1):
        for perm in itertools.permutations(range(1, n), k):
            order = (0, *perm)
            if sum(d[a, b] for a, b in zip(order, order[1:])) <= budget:
                return k + 1
    return 1


@pytest.mark.parametrize("seed", range(5))
def test_ortools_finds_as_many_as_enumeration_on_small_instances(seed):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 10, (8, 2))
    d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    budget = float(rng.uniform(8, 20))
    best = _brute(d, budget)
    ex = most_visits(d, budget)
    assert ex.exact and ex.count == best
    v = most_visits(d, budget, exact_max_nodes=1, time_limit_s=0.5)
    assert v.count == best and v.length_m <= budget + 1e-6
    assert sorted(set(v.order)) == sorted(v.order) and v.order[0] == 0


def test_unreachable_nodes_are_never_visited():
    d = _line([0, 1, 2])
    d[:, 2] = d[2, :] = np.inf
    d[2, 2] = 0.0
    for kw in ({}, {"exact_max_nodes": 1, "time_limit_s": 0.3}):
        v = most_visits(d, 100.0, **kw)
        assert v.order == (0, 1)


@pytest.mark.parametrize("bad, words", [
    ({"distances": np.zeros((2, 3))}, "square"),
    ({"distances": -np.ones((2, 2))}, ">= 0"),
    ({"budget_m": -1.0}, "budget_m"),
    ({"budget_m": math.inf}, "budget_m"),
    ({"start": 5}, "start"),
    ({"time_limit_s": 0}, "time_limit_s"),
])
def test_bad_arguments_are_refused_by_name(bad, words):
    kw = {"distances": _line([0, 1]), "budget_m": 1.0, **bad}
    with pytest.raises(ValueError, match=words):
        most_visits(**kw)
