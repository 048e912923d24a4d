"""Fleet assignment: sorties fit the battery, and the makespan is the brute-force optimum."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vinescout.mission.fleet import Sortie, assign_sorties, split_sorties


def _brute_makespan(d, drones, swap):
    best = float("inf")
    for assign in itertools.product(range(drones), repeat=len(d)):
        loads = [0.0] * drones
        counts = [0] * drones
        for j, k in enumerate(assign):
            loads[k] += d[j]
            counts[k] += 1
        best = min(best, max(l + swap * max(c - 1, 0) for l, c in zip(loads, counts)))
    return best


def test_areas_too_long_for_one_battery_are_cut_into_equal_sorties():
    s = split_sorties([250.0, 600.0, 0.0], [20.0, 30.0, 10.0], 300.0)
    assert [(x.area, x.parts) for x in s] == [(0, 1), (1, 3), (1, 3), (1, 3), (2, 1)]
    assert all(x.duration_s <= 300.0 + 1e-9 for x in s)
    assert sum(x.flight_s for x in s if x.area == 1) == pytest.approx(600.0)


@pytest.mark.parametrize("seed", range(6))
def test_assignment_is_optimal_on_small_fleets(seed):
    rng = np.random.default_rng(seed)
    n, drones, swap = int(rng.integers(2, 7)), int(rng.integers(1, 4)), float(rng.choice([0.0, 60.0]))
    sorties = [Sortie(i, 0, 1, float(rng.uniform(50, 300)), float(rng.uniform(0, 40))) for i in range(n)]
    plan = assign_sorties(sorties, drones, swap_s=swap)
    best = _brute_makespan([s.duration_s for s in sorties], drones, swap)
    assert plan.optimal and plan.makespan_s == pytest.approx(best, abs=0.02)
    assert len(plan.drone_of) == n and all(0 <= d < drones for d in plan.drone_of)
    assert plan.makespan_s == pytest.approx(max(plan.busy_s()))


def test_one_drone_per_area_and_idle_extra_drones():
    sorties = split_sorties([290.0] * 4, [5.0] * 4, 300.0)
    plan = assign_sorties(sorties, 4)
    assert sorted(plan.drone_of) == [0, 1, 2, 3] and plan.makespan_s == pytest.approx(295.0)
    more = assign_sorties(sorties, 10)
    assert more.makespan_s == pytest.approx(295.0) and len(set(more.drone_of)) == 4
    one = assign_sorties(sorties, 1, swap_s=60.0)
    assert one.makespan_s == pytest.approx(4 * 295.0 + 3 * 60.0)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="round trip"):
        split_sorties([100.0], [400.0], 300.0)
    with pytest.raises(ValueError, match="one value per area"):
        split_sorties([100.0], [], 300.0)
    with pytest.raises(ValueError, match="drones"):
        assign_sorties([], 0)
    from vinescout.mission.fleet import MAX_DRONES

    with pytest.raises(ValueError, match=f"drones must be a whole number from 1 to {MAX_DRONES}"):
        assign_sorties(split_sorties([100.0], [5.0], 300.0), MAX_DRONES + 1)  # refused, not a list per drone
    with pytest.raises(ValueError, match="finite"):
        split_sorties([float("nan")], [1.0], 300.0)


def test_a_budget_too_small_to_search_still_gives_a_plan_and_says_it_is_not_proven():
    """50 sorties on 25 drones (the every-aisle mission) with almost no search budget: the
    longest-first assignment stands, never an exception; the same inputs give the same
    plan (the budget is deterministic, not wall-clock)."""
    rng = np.random.default_rng(3)
    sorties = [Sortie(i, 0, 1, float(rng.uniform(150, 300)), float(rng.uniform(5, 60))) for i in range(50)]
    plan = assign_sorties(sorties, 25, swap_s=60.0, time_limit_s=1e-9)
    assert len(plan.drone_of) == 50 and set(plan.drone_of) <= set(range(25))
    assert plan.makespan_s == pytest.approx(max(plan.busy_s()))
    assert plan.lower_bound_s <= plan.makespan_s + 1e-9
    durations = sorted((s.duration_s for s in sorties), reverse=True)
    # longest-first on 2 sorties per drone pairs the i-th longest with the i-th shortest
    assert plan.makespan_s <= max(durations[i] + durations[49 - i] for i in range(25)) + 60.0 + 1e-6
    again = assign_sorties(sorties, 25, swap_s=60.0, time_limit_s=1e-9)
    assert again.drone_of == plan.drone_of
    full = assign_sorties(sorties, 25, swap_s=60.0, time_limit_s=2.0)
    assert full.makespan_s <= plan.makespan_s + 1e-9
    assert assign_sorties(sorties, 25, swap_s=60.0, time_limit_s=2.0).drone_of == full.drone_of


def test_the_round_trip_is_charged_once_and_a_whole_number_of_batteries_is_not_rounded_up():
    """transit_s is the round trip (base -> area -> base), taken once from each battery;
    a flight that is a whole number of batteries' worth up to float rounding (0.1 x 3 x 1000
    is 300.00000000000006 s) needs exactly that many sorties, not one more."""
    assert [x.parts for x in split_sorties([200.0], [100.0], 300.0)] == [1]
    assert [x.parts for x in split_sorties([201.0], [100.0], 300.0)] == [2, 2]
    tiny_excess = 0.1 * 3 * 1000  # 300.00000000000006
    assert tiny_excess > 300.0 and tiny_excess / 100.0 > 3.0
    assert len(split_sorties([tiny_excess], [0.0], 100.0)) == 3


def test_an_optimal_plan_proves_its_makespan():
    """When the solver proves optimality, its bound is the makespan itself: the swap after a
    drone's last sortie is not part of the span (one drone, two 100 s sorties, 60 s swap: 260 s)."""
    plan = assign_sorties([Sortie(0, 0, 1, 100.0, 0.0), Sortie(1, 0, 1, 100.0, 0.0)], 1, swap_s=60.0)
    assert plan.optimal and plan.makespan_s == pytest.approx(260.0)
    assert plan.lower_bound_s == pytest.approx(plan.makespan_s, abs=0.01)
