"""Compiled A* search loop (private; call ``vinescout.planning.astar.astar``).

Everything here assumes validated input: a C-contiguous float64 cost vector with no NaN
and no negative entry, start and goal inside the grid on finite cells. The grid is first
copied into one with an inf border, so the neighbour loop needs no bounds tests. The open
list is an indexed binary min-heap (node -> heap slot) whose keys (f, h, node) sit in
parallel arrays next to the node ids, so sifting reads contiguous memory; each node is in
it at most once and a better path found later is a decrease-key, not a duplicate push.
The heap never grows past the number of cells, and all memory is allocated once per call,
up front (45 bytes per cell).

The heap's sift loops are written out inside ``search`` on purpose: as helper functions
taking the arrays they cost about twice as much, since every call of a numba function
with array arguments increments and decrements their reference counts; only the scalar
comparison ``_before`` is a separate (inlined) function.

Ordering is total and independent of insertion order: smaller f first, then smaller h
(the deeper node, which ends ties on the many equal-f nodes of an open grid sooner),
then smaller flat index. So the same grid always gives the same path.
"""

from __future__ import annotations

import numpy as np
from numba import njit

SQRT2 = float(np.sqrt(2.0))

# 8-neighbourhood, orthogonal moves first; the order only matters for the (documented)
# determinism, since ties in the heap are broken by node index anyway.
_DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
_DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)
_STEP = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2], dtype=np.float64)


@njit(cache=True, inline="always")
def _before(fa: float, ha: float, a: int, fb: float, hb: float, b: int) -> bool:
    """Heap order: f, then h, then node index."""
    if fa != fb:
        return fa < fb
    if ha != hb:
        return ha < hb
    return a < b


@njit(cache=True)
def search(
    cost: np.ndarray, nrows: int, ncols: int, start: int, goal: int, cmin: float
) -> tuple[np.ndarray, float, int, int]:
    """A* from flat index ``start`` to ``goal`` on a row-major ``nrows x ncols`` grid.

    Edge u -> v costs step(u, v) + cost[v]; a diagonal step needs both orthogonal
    neighbours finite. Heuristic: octile distance + ``cmin`` * Chebyshev distance, where
    ``cmin`` (>= 0) is a lower bound on every finite cell cost. Both terms drop by at most
    step(u, v) and ``cmin`` <= cost[v] along an edge, so it is consistent and a closed node
    never needs reopening.

    Returns ``(path, cost, expanded, generated)``: path as (N, 2) int64 rows/cols from
    start to goal (shape (0, 2) and cost inf when unreachable), ``expanded`` = nodes popped
    from the open list (the goal included), ``generated`` = nodes ever put on it.
    """
    w = ncols + 2  # padded row stride
    npad = (nrows + 2) * w
    pc = np.full(npad, np.inf)
    for r in range(nrows):
        base = (r + 1) * w + 1
        src = r * ncols
        for c in range(ncols):
            pc[base + c] = cost[src + c]
    g = np.full(npad, np.inf)
    parent = np.empty(npad, dtype=np.int32)
    pos = np.full(npad, -1, dtype=np.int32)  # heap slot, -1 = not in the open list
    closed = np.zeros(npad, dtype=np.uint8)
    cap = nrows * ncols
    hf = np.empty(cap)
    hh = np.empty(cap)
    hn = np.empty(cap, dtype=np.int32)
    off = np.empty(8, dtype=np.int64)
    for k in range(8):
        off[k] = _DR[k] * w + _DC[k]
    kd = SQRT2 - 1.0

    gr = goal // ncols
    gc = goal - gr * ncols
    sr = start // ncols
    sc = start - sr * ncols
    s = (sr + 1) * w + sc + 1
    t = (gr + 1) * w + gc + 1
    dr = abs(sr - gr)
    dc = abs(sc - gc)
    big = max(dr, dc)
    h0 = big + kd * min(dr, dc) + cmin * big
    g[s] = 0.0
    hf[0] = h0
    hh[0] = h0
    hn[0] = s
    pos[s] = 0
    size = 1
    expanded = 0
    generated = 1
    found = False

    while size > 0:
        u = hn[0]
        pos[u] = -1
        size -= 1
        if size > 0:
            f = hf[size]
            hx = hh[size]
            node = hn[size]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                r = c + 1
                if r < size and _before(hf[r], hh[r], hn[r], hf[c], hh[c], hn[c]):
                    c = r
                if _before(hf[c], hh[c], hn[c], f, hx, node):
                    hf[i] = hf[c]
                    hh[i] = hh[c]
                    hn[i] = hn[c]
                    pos[hn[i]] = i
                    i = c
                else:
                    break
            hf[i] = f
            hh[i] = hx
            hn[i] = node
            pos[node] = i
        closed[u] = 1
        expanded += 1
        if u == t:
            found = True
            break
        ur = u // w - 1
        uc = u - (ur + 1) * w - 1
        gu = g[u]
        for k in range(8):
            v = u + off[k]
            if closed[v]:
                continue
            cv = pc[v]
            if cv == np.inf:
                continue
            if k >= 4 and (pc[u + _DC[k]] == np.inf or pc[u + _DR[k] * w] == np.inf):
                continue  # no corner cutting
            ng = gu + _STEP[k] + cv
            if ng < g[v]:
                g[v] = ng
                parent[v] = u
                dr = abs(ur + _DR[k] - gr)
                dc = abs(uc + _DC[k] - gc)
                big = max(dr, dc)
                hx = big + kd * min(dr, dc) + cmin * big  # recomputing beats storing it
                i = pos[v]
                if i < 0:
                    i = size
                    size += 1
                    generated += 1
                f = ng + hx
                while i > 0:
                    p = (i - 1) >> 1
                    if _before(f, hx, v, hf[p], hh[p], hn[p]):
                        hf[i] = hf[p]
                        hh[i] = hh[p]
                        hn[i] = hn[p]
                        pos[hn[i]] = i
                        i = p
                    else:
                        break
                hf[i] = f
                hh[i] = hx
                hn[i] = v
                pos[v] = i

    if not found:
        return np.empty((0, 2), dtype=np.int64), np.inf, expanded, generated
    length = 1
    v = t
    while v != s:
        v = parent[v]
        length += 1
    path = np.empty((length, 2), dtype=np.int64)
    v = t
    for i in range(length - 1, -1, -1):
        r = v // w
        path[i, 0] = r - 1
        path[i, 1] = v - r * w - 1
        v = parent[v]
    return path, g[t], expanded, generated
