import itertools

import numpy as np
import pytest

from vinescout.planning import tour as tour_mod
from vinescout.planning.tour import held_karp, solve_fleet, solve_tour, tour_length


def brute_force(d: np.ndarray, depot: int) -> float:
    others = [i for i in range(len(d)) if i != depot]
    if not others:
        return 0.0
    perms = np.array(list(itertools.permutations(others)), dtype=np.int64)
    full = np.column_stack([np.full(len(perms), depot), perms, np.full(len(perms), depot)])
    return float(d[full[:, :-1], full[:, 1:]].sum(axis=1).min())


def random_matrix(rng, n: int, kind: str) -> np.ndarray:
    if kind == "euclidean":
        p = rng.uniform(0, 100, (n, 2))
        return np.linalg.norm(p[:, None] - p[None], axis=2)
    d = rng.uniform(1, 100, (n, n))  # asymmetric, not metric
    np.fill_diagonal(d, 0)
    return d


def check_tour(t: list[int], n: int, depot: int) -> None:
    assert t[0] == depot and sorted(t) == list(range(n))


@pytest.mark.parametrize("n", range(2, 10))
@pytest.mark.parametrize("kind", ["euclidean", "asymmetric"])
def test_solve_tour_equals_brute_force(n, kind):
    rng = np.random.default_rng(100 * n + len(kind))
    for _ in range(3):
        d = random_matrix(rng, n, kind)
        depot = int(rng.integers(n))
        t = solve_tour(d, depot)
        check_tour(t, n, depot)
        assert tour_length(d, t) == pytest.approx(brute_force(d, depot), rel=1e-12, abs=1e-12)


def test_ten_nodes_exact_without_ortools(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("small instances must not go to OR-Tools")

    monkeypatch.setattr(tour_mod, "_ortools_routes", refuse)
    rng = np.random.default_rng(5)
    d = random_matrix(rng, 10, "asymmetric")
    t = solve_tour(d, 3)
    check_tour(t, 10, 3)
    assert tour_length(d, t) == pytest.approx(brute_force(d, 3))
    check_tour(solve_tour(random_matrix(rng, 11, "euclidean")), 11, 0)


def test_ortools_path_finds_the_optimum_of_a_small_instance():
    rng = np.random.default_rng(9)
    d = random_matrix(rng, 9, "euclidean")
    t = solve_tour(d, 2, exact_max_nodes=0, time_limit_s=0.5)
    check_tour(t, 9, 2)
    # costs are whole centimetres: at most 5 mm of rounding per arc
    assert tour_length(d, t) <= brute_force(d, 2) + 9 * 0.005


def test_larger_instance_returns_every_node_once():
    rng = np.random.default_rng(1)
    d = random_matrix(rng, 40, "euclidean")
    t = solve_tour(d, 7, time_limit_s=0.3)
    check_tour(t, 40, 7)
    assert tour_length(d, t) <= tour_length(d, [7] + [i for i in range(40) if i != 7])


def test_one_and_two_nodes():
    assert solve_tour(np.zeros((1, 1))) == [0]
    assert solve_tour([[0, 3], [4, 0]], depot=1) == [1, 0]
    assert tour_length([[0, 3], [4, 0]], [1, 0]) == 7
    assert held_karp(np.zeros((1, 1))) == [0]


@pytest.mark.parametrize("matrix, depot, needle", [
    (np.zeros((2, 3)), 0, "square"),
    (np.zeros(4), 0, "square"),
    (np.zeros((0, 0)), 0, "empty"),
    ([[0, -1], [1, 0]], 0, "negative"),
    ([[0, np.nan], [1, 0]], 0, "non-finite"),
    ([[0, np.inf], [1, 0]], 0, "non-finite"),
    ([["a", "b"], ["c", "d"]], 0, "numeric"),
    (np.zeros((3, 3)), 3, "depot"),
    (np.zeros((3, 3)), -1, "depot"),
    (np.zeros((3, 3)), 1.0, "depot"),
    (np.zeros((3, 3)), True, "depot"),
    (np.full((3, 3), 1e16), 0, "overflow"),
])
def test_bad_inputs_are_refused(matrix, depot, needle):
    with pytest.raises(ValueError, match=needle):
        solve_tour(matrix, depot)


def test_limits_and_options_are_checked():
    with pytest.raises(ValueError, match="max_nodes=5"):
        solve_tour(np.zeros((6, 6)), max_nodes=5)
    with pytest.raises(ValueError, match="time_limit_s"):
        solve_tour(np.zeros((3, 3)), time_limit_s=0)
    with pytest.raises(ValueError, match="unknown first_solution"):
        solve_tour(np.zeros((3, 3)), first_solution="FASTEST")


def trips(route: tuple[int, ...], depot: int) -> list[list[int]]:
    out: list[list[int]] = [[]]
    for node in route[1:]:
        if node == depot:
            out.append([])
        else:
            out[-1].append(node)
    return out


def test_fleet_respects_capacity_and_visits_every_node_once():
    rng = np.random.default_rng(4)
    d = random_matrix(rng, 25, "euclidean")
    demands = rng.integers(1, 4, 25)
    sol = solve_fleet(d, 0, vehicles=3, capacity=6, demands=demands, time_limit_s=0.5)
    visited = sorted(n for r in sol.routes for n in r[1:] if n != 0)
    assert visited == list(range(1, 25))
    for r, loads in zip(sol.routes, sol.loads):
        assert r[0] == 0
        for trip, load in zip(trips(r, 0), loads):
            assert sum(int(demands[n]) for n in trip) == load <= 6
    assert sol.makespan == pytest.approx(max(tour_length(d, r) for r in sol.routes))


def test_fleet_refills_on_a_line_by_hand():
    # depot at 0, stops at 10 and 20 m, one stop per tank: 2 * 10 + 2 * 20
    x = np.array([0.0, 10.0, 20.0])
    d = np.abs(x[:, None] - x[None])
    sol = solve_fleet(d, 0, capacity=1, time_limit_s=0.2)
    assert sol.lengths[0] == pytest.approx(60.0)
    assert sorted(map(len, trips(sol.routes[0], 0))) == [1, 1]


def test_two_vehicles_split_two_far_clusters():
    p = np.array([[0, 0], [100, 0], [101, 0], [-100, 0], [-101, 0]], dtype=float)
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    sol = solve_fleet(d, 0, vehicles=2, time_limit_s=0.3)
    assert sorted(sorted(r[1:]) for r in sol.routes) == [[1, 2], [3, 4]]
    assert sol.makespan == pytest.approx(202.0)


def test_one_vehicle_without_capacity_is_solve_tour():
    rng = np.random.default_rng(8)
    d = random_matrix(rng, 8, "asymmetric")
    sol = solve_fleet(d, 0)
    assert sol.lengths[0] == pytest.approx(brute_force(d, 0))
    assert solve_fleet(np.zeros((1, 1)), vehicles=2).routes == ((0,), (0,))


@pytest.mark.parametrize("kw, needle", [
    ({"vehicles": 0}, "vehicles"), ({"capacity": 0}, "capacity"), ({"capacity": 1.5}, "whole numbers"),
    ({"demands": [1, 2]}, "demands has 2 values"), ({"demands": [0, -1, 1]}, "demands must be"),
    ({"capacity": 1, "demands": [0, 2, 1]}, "node 1 needs 2"),
])
def test_fleet_bad_inputs(kw, needle):
    with pytest.raises(ValueError, match=needle):
        solve_fleet(np.ones((3, 3)) - np.eye(3), **kw)


def test_greedy_descent_gives_the_same_tour_every_time_and_bad_names_are_refused():
    """A simulation that solves tours in its loop needs the same tour for the same matrix,
    whatever the machine's load: greedy descent stops at its first local optimum."""
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 100, (40, 2))
    d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    a = solve_tour(d, 0, time_limit_s=5.0, metaheuristic="GREEDY_DESCENT")
    b = solve_tour(d, 0, time_limit_s=5.0, metaheuristic="GREEDY_DESCENT")
    assert a == b and sorted(a) == list(range(40)) and a[0] == 0
    with pytest.raises(ValueError, match="metaheuristic"):
        solve_tour(d, 0, metaheuristic="TABU")
