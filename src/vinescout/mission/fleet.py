"""Fleet assignment: which drone flies which area, in how many sorties, so that the whole
field is explored as early as possible (a min-max problem).

An area's coverage flight that does not fit one battery (after the transit from the base
and back) is cut into equal sorties that do. Sorties are then assigned to the drones to
minimise the makespan: the time until the last drone lands, counting a battery swap
between two sorties of the same drone. With as many drones as areas each drone flies its
own area (the paper's setting); with fewer, some fly several; with more, some stay idle.
The assignment is identical-machines scheduling, solved with OR-Tools CP-SAT (optimal
for the fleet sizes of a mission within the time limit; the bound is reported).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from vinescout.errors import VinescoutError

MAX_SORTIES = 5000
"""Sorties one assignment accepts (a 200x200 m field has 25-50)."""
MAX_DRONES = MAX_SORTIES
"""Most drones one assignment (and one mission) accepts: a drone flies at least one sortie
or stays idle, so beyond ``MAX_SORTIES`` drones some could only stay idle, and the
schedule holds a list per drone (a mistyped 10^8 would exhaust memory)."""


@dataclass(frozen=True)
class Sortie:
    """One battery's flight: part ``part`` of ``parts`` of area ``area``."""

    area: int
    part: int
    parts: int
    flight_s: float  # coverage flying in this sortie
    transit_s: float  # base -> area and back

    @property
    def duration_s(self) -> float:
        return self.flight_s + self.transit_s


@dataclass(frozen=True)
class FleetPlan:
    sorties: tuple[Sortie, ...]
    drone_of: tuple[int, ...]  # per sortie
    drones: int
    makespan_s: float
    lower_bound_s: float
    optimal: bool
    swap_s: float

    def schedule(self) -> list[list[Sortie]]:
        """Sorties per drone, in flying order (longest first)."""
        out: list[list[Sortie]] = [[] for _ in range(self.drones)]
        for s, d in zip(self.sorties, self.drone_of):
            out[d].append(s)
        return [sorted(x, key=lambda s: -s.duration_s) for x in out]

    def busy_s(self) -> list[float]:
        return [sum(s.duration_s for s in x) + self.swap_s * max(len(x) - 1, 0) for x in self.schedule()]


def split_sorties(flight_s: Sequence[float], transit_s: Sequence[float], battery_s: float) -> list[Sortie]:
    """Each area's flight in as few equal sorties as fit ``battery_s`` with the round trip."""
    if len(flight_s) != len(transit_s):
        raise VinescoutError(f"flight_s and transit_s must have one value per area ({len(flight_s)} != {len(transit_s)})")
    if not (math.isfinite(battery_s) and battery_s > 0):
        raise VinescoutError(f"battery_s must be a finite duration > 0 s, got {battery_s}")
    out: list[Sortie] = []
    for i, (f, t) in enumerate(zip(flight_s, transit_s)):
        if not (math.isfinite(f) and f >= 0 and math.isfinite(t) and t >= 0):
            raise VinescoutError(f"area {i}: flight_s and transit_s must be finite and >= 0, got {f}, {t}")
        room = battery_s - t
        if room <= 0:
            raise VinescoutError(f"area {i}: the round trip from the base ({t:.0f} s) leaves no battery "
                             f"({battery_s:.0f} s) for exploring; move the base or split the field")
        parts = max(1, math.ceil(f / room - 1e-9))
        if len(out) + parts > MAX_SORTIES:
            raise VinescoutError(f"more than {MAX_SORTIES} sorties: the field is far too large for the battery")
        out += [Sortie(i, k, parts, f / parts, t) for k in range(parts)]
    return out


def assign_sorties(sorties: Sequence[Sortie], drones: int, *, swap_s: float = 60.0,
                   time_limit_s: float = 5.0, seed: int = 0) -> FleetPlan:
    """Sorties to drones minimising the makespan (CP-SAT, integer centiseconds)."""
    if not (isinstance(drones, int) and not isinstance(drones, bool) and 1 <= drones <= MAX_DRONES):
        raise VinescoutError(f"drones must be a whole number from 1 to {MAX_DRONES} (vinescout.mission.fleet."
                             f"MAX_DRONES: more drones than sorties stay idle), got {drones!r}")
    if not (math.isfinite(swap_s) and swap_s >= 0):
        raise VinescoutError(f"swap_s must be a finite duration >= 0 s, got {swap_s}")
    n = len(sorties)
    if n == 0:
        return FleetPlan((), (), drones, 0.0, 0.0, True, swap_s)
    from ortools.sat.python import cp_model

    # a swap follows every sortie but a drone's last: charge it to every sortie and take
    # one back per drone that flies (exact, and keeps the model linear)
    dur = [int(round((s.duration_s + swap_s) * 100)) for s in sorties]
    k = min(drones, n)  # more drones than sorties: the rest stay idle
    m = cp_model.CpModel()
    x = [[m.new_bool_var(f"x{j}_{d}") for d in range(k)] for j in range(n)]
    used = [m.new_bool_var(f"u{d}") for d in range(k)]
    for j in range(n):
        m.add_exactly_one(x[j])
    span = m.new_int_var(0, sum(dur), "span")
    for d in range(k):
        load = sum(dur[j] * x[j][d] for j in range(n))
        for j in range(n):
            m.add_implication(x[j][d], used[d])
        m.add(load - int(round(swap_s * 100)) * used[d] <= span)
    for d in range(k - 1):  # symmetry: drone d carries at least as much as drone d + 1
        m.add(sum(dur[j] * x[j][d] for j in range(n)) >= sum(dur[j] * x[j][d + 1] for j in range(n)))
    m.minimize(span)
    greedy = _longest_first(dur, k)
    for j in range(n):  # a feasible start: the search only improves on it
        for d in range(k):
            m.add_hint(x[j][d], greedy[j] == d)
    for d in range(k):
        m.add_hint(used[d], d in greedy)
    solver = cp_model.CpSolver()
    # a deterministic budget, so the same inputs give the same plan on any machine and
    # under any load; the wall-clock cap only guards against a pathological model
    solver.parameters.max_deterministic_time = float(time_limit_s)
    solver.parameters.max_time_in_seconds = 20.0 * float(time_limit_s)
    solver.parameters.num_workers = 1  # deterministic for a seed
    solver.parameters.random_seed = int(seed)
    status = solver.solve(m)
    if status in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        drone_of = tuple(next(d for d in range(k) if solver.value(x[j][d])) for j in range(n))
        bound, optimal = solver.best_objective_bound / 100.0, status == cp_model.OPTIMAL
    else:  # no solution within the budget: the longest-first assignment, not claimed optimal
        drone_of = tuple(greedy)
        bound, optimal = max(dur) / 100.0 - swap_s, False
    plan = FleetPlan(tuple(sorties), drone_of, drones, 0.0, bound, optimal, swap_s)
    return FleetPlan(plan.sorties, drone_of, drones, max(plan.busy_s()), plan.lower_bound_s, plan.optimal, swap_s)


def _longest_first(dur: Sequence[int], k: int) -> list[int]:
    """Graham's longest-processing-time assignment of durations to ``k`` drones, drones
    renumbered by decreasing load (the model's symmetry order)."""
    load = [0] * k
    drone = [0] * len(dur)
    for j in sorted(range(len(dur)), key=lambda j: -dur[j]):
        d = min(range(k), key=lambda d: load[d])
        drone[j] = d
        load[d] += dur[j]
    rank = {d: r for r, d in enumerate(sorted(range(k), key=lambda d: -load[d]))}
    return [rank[d] for d in drone]
