"""A* on an 8-connected cost grid: the planner behind local replanning and global routing.

Semantics (docs/architecture.md, "Conventions"): moving from a cell to one of its 8 neighbours costs the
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
the C++ pyastar2d. This kernel (a bucket queue in front of a small heap, see
``_astar_kernel``) plans the five 40x40 fixtures in 0.013-0.035 ms (median, validation
included) and a 400x400 vineyard in 4-7 ms: 0.46-0.80x the time of pyastar2d in the same
run. pyastar2d solves an easier problem, though (diagonals priced without sqrt(2),
corners cut, no tie order), so its paths are not optimal, nor always legal, under this
metric (``python benchmarks/bench_astar.py`` shows both, on a machine shared with other
work, so take the numbers as indicative). The price of numba is the first call: JIT
compilation takes about 3.5 s, or about 0.2 s to load the on-disk cache (``cache=True``)
in a fresh process. Call ``warmup()`` at start-up to pay it before
a control loop with a deadline; the benchmark reports it next to the per-plan times.
"""

from __future__ import annotations

import math
import operator
import time
from dataclasses import dataclass

import numpy as np

from vinescout.errors import VinescoutError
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


_SUM_LIMIT = _astar_kernel.SUM_LIMIT
"""Largest worst-case path cost accepted (float64 overflows at 1.8e308)."""


def _cell_index(name: str, p: object, shape: tuple[int, int]) -> tuple[int, int]:
    if type(p) is tuple and len(p) == 2 and type(p[0]) is int and type(p[1]) is int:
        r, c = p  # the common case, without the general conversions below
    else:
        try:
            r, c = p  # type: ignore[misc]
            if isinstance(r, (bool, np.bool_)) or isinstance(c, (bool, np.bool_)):
                raise TypeError
            r, c = operator.index(r), operator.index(c)
        except (TypeError, ValueError):
            raise VinescoutError(f"astar: {name} must be a (row, col) pair of integers, got {p!r}") from None
    if not (0 <= r < shape[0] and 0 <= c < shape[1]):
        raise VinescoutError(f"astar: {name} ({r}, {c}) is outside the {shape[0]}x{shape[1]} grid")
    return r, c


def _inf_cell_message(name: str, r: int, c: int) -> str:
    return f"astar: {name} ({r}, {c}) is on a non-traversable (inf) cell"


def _check_cell(name: str, p: object, shape: tuple[int, int], cost: np.ndarray) -> tuple[int, int]:
    r, c = _cell_index(name, p, shape)
    if cost[r, c] == np.inf:
        raise VinescoutError(_inf_cell_message(name, r, c))
    return r, c


def _as_grid(cell_cost: object) -> np.ndarray:
    """The grid as a C-contiguous float64 array, after the checks that need no pass over it."""
    a = cell_cost
    if type(a) is np.ndarray and a.dtype is _F64 and a.ndim == 2 and a.size and a.flags.c_contiguous:
        if (a.shape[0] + 2) * (a.shape[1] + 2) < 2**31:
            return a  # the common case, without the conversions below
    a = cell_cost if isinstance(cell_cost, np.ndarray) else np.asarray(cell_cost)
    if a.dtype.kind != "f":
        raise VinescoutError(f"astar: cell_cost must be a real floating-point array, got dtype {a.dtype}")
    if a.ndim != 2:
        raise VinescoutError(f"astar: cell_cost must be 2-D, got shape {a.shape}")
    if a.size == 0:
        raise VinescoutError(f"astar: cell_cost is empty (shape {a.shape})")
    if (a.shape[0] + 2) * (a.shape[1] + 2) >= 2**31:
        raise VinescoutError(f"astar: cell_cost of shape {a.shape} is too large (the kernel indexes cells with int32)")
    return np.ascontiguousarray(a, dtype=np.float64)


_F64 = np.dtype(np.float64)

_NAN_MESSAGE = "astar: cell_cost contains NaN"


def _negative_message(cmin: float) -> str:
    return f"astar: cell_cost must be >= 0 (or inf), found {cmin}"


def _overflow_message(fmax: float, size: int) -> str:
    return (f"astar: cell costs up to {fmax:.3g} over {size} cells can sum past the floating-point "
            f"range (limit {_SUM_LIMIT:.0e}); scale the costs down")


def _check_values(a: np.ndarray) -> float:
    """Raise on NaN, negative costs, or costs that could sum past the float range; return the minimum."""
    cmin = float(a.min())  # one pass: NaN propagates, -inf and negatives show as < 0
    if math.isnan(cmin):
        raise VinescoutError(_NAN_MESSAGE)
    if cmin < 0:
        raise VinescoutError(_negative_message(cmin))
    # a path enters at most every cell once, paying its cost plus a step of <= sqrt 2:
    # refuse grids whose costs could sum past the float range (the sum would read as
    # inf, i.e. "unreachable", for a goal that is reachable)
    fmax = float(np.max(a, where=np.isfinite(a), initial=0.0))
    if (fmax + math.sqrt(2.0)) * a.size > _SUM_LIMIT:
        raise VinescoutError(_overflow_message(fmax, a.size))
    return cmin


_spare: list[np.ndarray] = []
"""Kernel workspaces kept between calls: allocating fresh pages and touching them for the
first time costs more than the search itself on a small grid (and about a tenth of it
on 400x400). A call takes one (``list.pop`` and ``append`` are atomic, so two threads
never share one) and puts it back if it is at most ``_KEEP_BYTES`` (about 64 bytes a
cell: grids up to about 1000x1000)."""
_KEEP_BYTES = 64 * 2**20


_sizes: dict[tuple[int, int], tuple[int, int]] = {}
"""First try per grid shape (at most 64 shapes): (workspace length, ``cap`` = cells + 1)."""


def _search_again(a: np.ndarray, start: int, goal: int, like: float = 0.0) -> tuple:
    """The kernel with room for every entry the search can make (after a ``FULL``)."""
    nrows, ncols = a.shape
    cap = 8 * nrows * ncols + 1  # every entry relaxes one of the 8 edges out of an expanded cell
    ws = np.empty(_astar_kernel.workspace_size(nrows, ncols, cap))
    return _astar_kernel.search(a, start, goal, ws, cap, like), ws


def _raise_for(status: int, stats: tuple[float, float], size: int, start: tuple[int, int],
               goal: tuple[int, int]) -> None:
    k = _astar_kernel
    cmin, fmax = stats
    if status == k.NAN:
        raise VinescoutError(_NAN_MESSAGE)
    if status == k.NEGATIVE:
        raise VinescoutError(_negative_message(cmin))
    if status == k.OVERFLOW:
        raise VinescoutError(_overflow_message(fmax, size))
    if status == k.START_INF:
        raise VinescoutError(_inf_cell_message("start", *start))
    if status == k.GOAL_INF:
        raise VinescoutError(_inf_cell_message("goal", *goal))
    raise RuntimeError(f"astar: kernel status {status}")  # pragma: no cover


def astar(cell_cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int], *,
          float32: bool = False) -> AStarResult:
    """Cheapest 8-connected path from ``start`` to ``goal`` (both (row, col)).

    ``cell_cost`` is a 2-D float array of entry costs >= 0, ``np.inf`` = not traversable;
    it is neither modified nor kept. Raises ValueError, naming the argument, on a
    non-float or complex dtype, a non 2-D or empty grid, NaN or negative costs, or a
    start/goal that is not a pair of integers, is outside the grid or is on an inf cell.
    An unreachable goal is not an error: the result has ``path=None``, ``cost=inf``.

    ``float32=True``: the costs are rounded to float32 and the search runs in float32
    arithmetic (``_astar_kernel.search``), the reference for the C planner in ``onboard/``.
    """
    a = _as_grid(cell_cost)
    like = 0.0
    if float32:
        a = a.astype(np.float32).astype(np.float64)
        like = np.float32(0.0)
    shape = a.shape
    try:
        sr, sc = _cell_index("start", start, shape)
        gr, gc = _cell_index("goal", goal, shape)
    except ValueError:
        # report the first error in the documented order: the grid's values, then the
        # start, then the goal
        _check_values(a)
        _check_cell("start", start, shape, a)
        _check_cell("goal", goal, shape, a)
        raise
    # the kernel checks the values in its first pass over the grid, in the same order
    k = _astar_kernel
    nrows, ncols = shape
    s, t = sr * ncols + sc, gr * ncols + gc
    sizes = _sizes.get(shape)
    if sizes is None:
        if len(_sizes) >= 64:
            _sizes.clear()
        cap = nrows * ncols + 1  # entries on the open list: enough unless many are superseded
        sizes = _sizes[shape] = (k.workspace_size(nrows, ncols, cap), cap)
    n, cap = sizes
    try:
        ws = _spare.pop()
        if ws.size < n:
            ws = np.empty(n)
    except IndexError:
        ws = np.empty(n)
    status, path, cost, expanded, generated = k.search(a, s, t, ws, cap, like) if float32 else k.search(a, s, t, ws, cap)
    if status == k.FULL:  # more entries than cap (superseded ones included)
        (status, path, cost, expanded, generated), ws = _search_again(a, s, t, like)
    if ws.nbytes <= _KEEP_BYTES:
        _spare.append(ws)
    if status != k.OK:
        _raise_for(status, (float(ws[0]), float(ws[1])), a.size, (sr, sc), (gr, gc))
    # (the kernel's numbers come back as Python int and float already)
    return AStarResult(path if path.shape[0] else None, cost, expanded, generated)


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
        raise VinescoutError("effective_branching_factor: give d with a node count N")
    if isinstance(n, bool) or isinstance(d, bool):
        raise VinescoutError("effective_branching_factor: N and d must be numbers, not bools")
    n_f = float(n)
    d_i = operator.index(d)
    if not (math.isfinite(n_f) and n_f >= 0 and d_i >= 0):
        raise VinescoutError(f"effective_branching_factor: need finite N >= 0 and d >= 0, got N={n}, d={d}")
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
