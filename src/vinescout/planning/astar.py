"""A* on an 8-connected cost grid: the planner behind local replanning and global routing.

Semantics (DESIGN "Conventions"): moving from a cell to one of its 8 neighbours costs the
step length in cells (1 or sqrt(2)) plus ``cell_cost`` of the cell entered; ``inf`` cells
are not traversable and a diagonal step needs both orthogonal neighbours finite (no
corner cutting). Metric S is ``cell_costs(classes, "S")`` (zeros, inf obstacles), metric W
``cell_costs(classes, "W")`` (paper Table 2). The heuristic, octile distance plus the
smallest cell cost times the Chebyshev distance, is admissible and consistent, so the
returned cost is optimal; ties are broken by (h, cell index), so results are reproducible.

Why numba and not a C extension: the local planner runs at up to 50 Hz on 40x40 maps, so
the search loop must be compiled, but a C/C++/Cython extension would add a build step and
a compiler to every install, while numba is already a dependency. NOTES ("Planning and
simulation") measured an array-heap numba A* at about 0.09 ms per 40x40 plan and 22 ms
on 400x400, against 3.3 ms / 500 ms for plain-Python heapq and 0.10-0.13 ms / 19 ms for
the C++ pyastar2d. This kernel plans the five 40x40 fixtures in 0.02-0.07 ms (median,
validation included: on par with pyastar2d) and a 400x400 vineyard in 8-11 ms (pyastar2d
is 1.2-1.7x faster there). pyastar2d solves an easier problem, though (diagonals priced
without sqrt(2), corners cut, no tie order), so its paths are not optimal, nor always
legal, under this metric (``python benchmarks/bench_astar.py`` shows both, on a machine
shared with other work, so take the numbers as indicative). The price of numba is the
first call: JIT compilation takes about 1.3-1.6 s, or about 0.2-0.3 s to load the on-disk
cache (``cache=True``) in a fresh process. Call ``warmup()`` at start-up to pay it before
a control loop with a deadline; the benchmark reports it next to the per-plan times.
"""

from __future__ import annotations

import math
import operator
import time
from dataclasses import dataclass

import numpy as np

from vinescout.planning import _astar_kernel

__all__ = ["AStarResult", "astar", "effective_branching_factor", "warmup"]


@dataclass(frozen=True, eq=False)
class AStarResult:
    """Outcome of one A* query.

    ``path``: (N, 2) int array of (row, col) from start to goal inclusive, or None when
    the goal is unreachable. ``cost``: path cost (0 when start == goal, inf when
    unreachable). ``expanded``: nodes taken off the open list, the goal included (so >= 1).
    ``generated``: distinct nodes ever put on the open list, the start included.
    """

    path: np.ndarray | None
    cost: float
    expanded: int
    generated: int

    @property
    def found(self) -> bool:
        return self.path is not None

    @property
    def depth(self) -> int | None:
        """Solution depth d: number of steps on the path (None when unreachable)."""
        return None if self.path is None else len(self.path) - 1


_SUM_LIMIT = 1e300
"""Largest worst-case path cost accepted (float64 overflows at 1.8e308)."""


def _check_cell(name: str, p: object, shape: tuple[int, int], cost: np.ndarray) -> tuple[int, int]:
    try:
        r, c = p  # type: ignore[misc]
        if isinstance(r, (bool, np.bool_)) or isinstance(c, (bool, np.bool_)):
            raise TypeError
        r, c = operator.index(r), operator.index(c)
    except (TypeError, ValueError):
        raise ValueError(f"astar: {name} must be a (row, col) pair of integers, got {p!r}") from None
    if not (0 <= r < shape[0] and 0 <= c < shape[1]):
        raise ValueError(f"astar: {name} ({r}, {c}) is outside the {shape[0]}x{shape[1]} grid")
    if cost[r, c] == np.inf:
        raise ValueError(f"astar: {name} ({r}, {c}) is on a non-traversable (inf) cell")
    return r, c


def _check_grid(cell_cost: object) -> tuple[np.ndarray, float]:
    a = cell_cost if isinstance(cell_cost, np.ndarray) else np.asarray(cell_cost)
    if a.dtype.kind != "f":
        raise ValueError(f"astar: cell_cost must be a real floating-point array, got dtype {a.dtype}")
    if a.ndim != 2:
        raise ValueError(f"astar: cell_cost must be 2-D, got shape {a.shape}")
    if a.size == 0:
        raise ValueError(f"astar: cell_cost is empty (shape {a.shape})")
    if (a.shape[0] + 2) * (a.shape[1] + 2) >= 2**31:
        raise ValueError(f"astar: cell_cost of shape {a.shape} is too large (the kernel indexes cells with int32)")
    a = np.ascontiguousarray(a, dtype=np.float64)
    cmin = float(a.min())  # one pass: NaN propagates, -inf and negatives show as < 0
    if math.isnan(cmin):
        raise ValueError("astar: cell_cost contains NaN")
    if cmin < 0:
        raise ValueError(f"astar: cell_cost must be >= 0 (or inf), found {cmin}")
    # a path enters at most every cell once, paying its cost plus a step of <= sqrt 2:
    # refuse grids whose costs could sum past the float range (the sum would read as
    # inf, i.e. "unreachable", for a goal that is reachable)
    fmax = float(np.max(a, where=np.isfinite(a), initial=0.0))
    if (fmax + math.sqrt(2.0)) * a.size > _SUM_LIMIT:
        raise ValueError(f"astar: cell costs up to {fmax:.3g} over {a.size} cells can sum past the floating-point "
                         f"range (limit {_SUM_LIMIT:.0e}); scale the costs down")
    return a, cmin


def astar(cell_cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> AStarResult:
    """Cheapest 8-connected path from ``start`` to ``goal`` (both (row, col)).

    ``cell_cost`` is a 2-D float array of entry costs >= 0, ``np.inf`` = not traversable;
    it is neither modified nor kept. Raises ValueError, naming the argument, on a
    non-float or complex dtype, a non 2-D or empty grid, NaN or negative costs, or a
    start/goal that is not a pair of integers, is outside the grid or is on an inf cell.
    An unreachable goal is not an error: the result has ``path=None``, ``cost=inf``.
    """
    a, cmin = _check_grid(cell_cost)
    shape = a.shape
    sr, sc = _check_cell("start", start, shape, a)
    gr, gc = _check_cell("goal", goal, shape, a)
    ncols = shape[1]
    # cmin is also the lower bound the heuristic needs; it is finite since start is.
    path, cost, expanded, generated = _astar_kernel.search(
        a.reshape(-1), shape[0], ncols, sr * ncols + sc, gr * ncols + gc, cmin
    )
    if path.shape[0] == 0:
        return AStarResult(None, math.inf, int(expanded), int(generated))
    return AStarResult(path, float(cost), int(expanded), int(generated))


def _geometric_sum(b: float, d: int) -> float:
    s = 0.0
    for _ in range(d):  # Horner: b + b^2 + ... + b^d
        s = (s + 1.0) * b
    return s


def effective_branching_factor(n: AStarResult | int, d: int | None = None) -> float:
    """Effective branching factor b*: the root of N = b* + b*^2 + ... + b*^d (paper, Routing).

    Call with an ``AStarResult`` (N = ``expanded``, d = path steps) or with N and d. The
    paper's N, "nodes generated during the expansion", can be read either way; expanded
    nodes are what the search time follows, and ``effective_branching_factor(r.generated,
    r.depth)`` gives the other reading. The right-hand side is strictly increasing in b* > 0, so for N > 0 and d >= 1 the root
    is unique; it is found by bisection-safe Brent iteration on a bracket that needs no
    overflow guard. Degenerate cases:

    - unreachable goal (no path, so no depth): nan;
    - d = 0 (start == goal): the sum is empty, no b* explains N > 0: nan;
    - N = 0: 0.0 (nothing was expanded);
    - 0 < N < d: a root in (0, 1) — a search cannot do that (it expands every cell of the
      path), but the equation still has one, and it is returned; N = d gives exactly 1.
    """
    from scipy.optimize import brentq

    if isinstance(n, AStarResult):
        if n.depth is None:
            return math.nan
        n, d = n.expanded, n.depth
    elif d is None:
        raise ValueError("effective_branching_factor: give d with a node count N")
    if isinstance(n, bool) or isinstance(d, bool):
        raise ValueError("effective_branching_factor: N and d must be numbers, not bools")
    n_f = float(n)
    d_i = operator.index(d)
    if not (math.isfinite(n_f) and n_f >= 0 and d_i >= 0):
        raise ValueError(f"effective_branching_factor: need finite N >= 0 and d >= 0, got N={n}, d={d}")
    if d_i == 0:
        return math.nan
    if n_f == 0:
        return 0.0
    if d_i == 1:
        return n_f
    if n_f == d_i:
        return 1.0
    # b^d <= sum <= d * b^d for b >= 1, and b <= sum for any b, bound the root:
    if n_f > d_i:
        lo, hi = 1.0, n_f ** (1.0 / d_i)
    else:
        lo, hi = 0.0, 1.0
    root = brentq(lambda b: _geometric_sum(b, d_i) - n_f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return float(root)


def warmup() -> float:
    """Compile (or load from cache) the search kernel; returns the seconds it took.

    The first ``astar`` call in a process otherwise pays this; call it before a loop with
    a deadline.
    """
    t0 = time.perf_counter()
    astar(np.zeros((3, 3)), (0, 0), (2, 2))
    return time.perf_counter() - t0
