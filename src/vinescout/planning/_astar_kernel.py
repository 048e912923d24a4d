"""Compiled A* search loop (private; call ``vinescout.planning.astar.astar``).

``search`` takes a C-contiguous 2-D float64 cost grid and start/goal cells inside it. It
first copies the grid into one with an inf border (so the neighbour loop needs no bounds
tests) and finds what validation needs (any NaN, the smallest cost, the largest finite
cost). A bad grid, a start or goal on an inf cell, or a workspace too small for the
search is reported by a status code, so that the caller raises the error (or retries
with more room).

The open list is a bucket queue in front of a binary heap. A node's key is (f, h, node):
smaller f first, then smaller h (the deeper node, which ends ties on the many equal-f
nodes of an open grid sooner), then smaller flat index, so the order is total and the
same grid always gives the same path. Buckets split the f axis into intervals of width
``span / _K``, where ``span = 2 sqrt(2) + cmax + cmin`` bounds how far above the f of the
node being expanded a new f can lie (step + entered cell cost + the rise of the
heuristic, at most sqrt(2) + cmin per step). Only the lowest non-empty bucket is kept in
the binary heap, ordered by the full key; the later ones are unordered linked lists in a
pool, ``_NB`` = 2 ``_K`` of them in a ring (so a new key never wraps onto a bucket still
in use), found through an occupancy bitmap. Since f -> bucket is monotone, every key in a
later bucket is larger than every key in the heap, so nodes come off in exactly the
order of one heap over the whole open list (f values of a consistent heuristic never
decrease along the search, up to rounding; a key that rounds below the current bucket
just joins the heap). Most insertions are thus an O(1) append and heaps stay small.

A better path to an open node pushes a new entry and leaves the old one behind (lazy
deletion): an entry whose f is no longer ``g[v] + h`` is dropped when its bucket is
opened, and a node is closed on its first pop (``g = -inf`` marks it closed, which also
makes every later relaxation of it fail), so a leftover popped later is skipped. This
does not change the expansion order: a node's newest entry has a key no larger than its
older ones, and equal keys are the same entry for the order.

Each expansion first tests all 8 relaxations without a branch (whether one succeeds is
close to a coin toss on the search front, so a branch per neighbour mispredicts often)
and then walks the set bits of the result. The heap's root is left in place while its
node is expanded, and the first entry the expansion puts on the heap takes its slot
with a single sift-down (on a tie of f the new, deeper node usually is the next minimum
and stays at the root); a pop happens only if nothing was pushed.

All memory comes from one float64 workspace the caller passes in and may reuse across
calls (allocating and first touching fresh pages cost more than the search of a small
grid): about 64 bytes a cell with ``cap`` = cells + 1 entries each for the heap and the
pool. Status ``FULL`` says that was not enough, which never happens with ``cap`` = 8 cells
+ 1 (every entry is a relaxation of one of the 8 edges out of an expanded cell, or the
start).

Every computed index goes through ``_ix`` (a cast to unsigned), which drops numba's test
for a negative index and its wraparound: they cost about a fifth of the search time, and
no index here is negative. The heap's sift loops are written out inside ``search`` on
purpose: as helper functions taking the arrays they cost about twice as much, since
every call of a numba function with array arguments increments and decrements their
reference counts; only scalar helpers (``_before``, ``_ctz``) are separate (inlined)
functions. No ``fastmath``: every f, g and h is the same float64 expression,
evaluated in the same order, as in a plain A*.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic, overload

SQRT2 = float(np.sqrt(2.0))
_INF_BITS = 0x7FF0000000000000

# 8-neighbourhood, orthogonal moves first; the order only matters for the (documented)
# determinism, since ties in the queue are broken by node index anyway.
_DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
_DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)
_STEP = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2], dtype=np.float64)

_K = 2048
"""Buckets per ``span`` of f."""
_NB = 2 * _K
"""Buckets in the ring (a power of two)."""
NWORDS = _NB // 64
"""Length of the uint64 bucket-occupancy bitmap (at the end of the workspace)."""

OK, NAN, NEGATIVE, OVERFLOW, START_INF, GOAL_INF, FULL = range(7)
"""Status codes returned by ``search``."""

_HEADER = 2
"""Workspace elements before the per-cell arrays."""

SUM_LIMIT = 1e300
"""Largest worst-case path cost accepted (float64 overflows at 1.8e308)."""


def workspace_size(nrows: int, ncols: int, cap: int) -> int:
    """Length of the float64 workspace ``search`` needs for a grid and ``cap`` entries.

    Layout: cmin and fmax (written for the caller's error messages), then per padded cell
    its cost and g, then per entry the heap's f and h and the pool's f and h (float64);
    then, viewed as int32, per padded cell the parent, per entry the heap's node and the
    pool's node and link, and ``_NB`` bucket heads; then ``NWORDS`` uint64 of bitmap.
    """
    npad = (nrows + 2) * (ncols + 2)
    return _HEADER + 2 * npad + 4 * cap + (npad + 3 * cap + _NB + 1) // 2 + NWORDS


@intrinsic
def _ctz(typingctx, x):
    """Number of trailing zero bits of a non-zero uint64."""
    if x != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))

    return types.uint64(types.uint64), codegen


_ix = np.uint64
"""Wraps every computed index: with an unsigned index numba skips the test for a negative
one and its wraparound (a cast, not a call: an inlined helper would compile slower)."""


def _r(x, like):
    """``x`` rounded to the precision of ``like``: float32 mode rounds every g, h and f to
    float32 (a float64 sum or product of float32 values, rounded once to float32, is the
    float32 operation's result, since 53 >= 2 * 24 + 2 bits), float64 mode leaves it alone."""
    return x


@overload(_r, inline="always")
def _r_impl(x, like):
    if isinstance(like, types.Float) and like.bitwidth == 32:
        return lambda x, like: np.float64(np.float32(x))
    return lambda x, like: x


@njit(cache=True, inline="always")
def _before(fa: float, ha: float, a: int, fb: float, hb: float, b: int) -> bool:
    """Queue order: f, then h, then node index."""
    if fa != fb:
        return fa < fb
    if ha != hb:
        return ha < hb
    return a < b


@njit(cache=True)
def search(cost, start, goal, ws, cap, like=0.0):
    """A* from flat index ``start`` to ``goal`` on the 2-D C-contiguous grid ``cost``.

    Edge u -> v costs step(u, v) + cost[v]; a diagonal step needs both orthogonal
    neighbours finite. Heuristic: octile distance + ``cmin`` * Chebyshev distance, where
    ``cmin`` is the smallest cell cost. Both terms drop by at most step(u, v) and
    ``cmin`` <= cost[v] along an edge, so it is consistent and a closed node never needs
    reopening.

    ``ws``: float64 workspace of at least ``workspace_size(*cost.shape, cap)`` elements;
    its contents on entry do not matter. On return ``ws[0]`` is ``cmin`` and ``ws[1]``
    ``fmax``, the largest finite cost (0 if none), unless a NaN was found.

    Returns ``(status, path, cost, expanded, generated)``. ``status`` is ``OK`` or an
    error found before searching: ``NAN``, ``NEGATIVE`` (``cmin`` < 0), ``OVERFLOW``
    (``(fmax + sqrt 2) * cells > SUM_LIMIT``), ``START_INF``, ``GOAL_INF``, checked in
    that order; or ``FULL`` when ``cap`` entries did not suffice (start again with more).
    With ``OK``: path as (N, 2) int64 rows/cols from start to goal (shape (0, 2) and cost
    inf when unreachable), ``expanded`` = nodes popped from the open list (the goal
    included), ``generated`` = nodes ever put on it.

    ``like``: a float32 scalar selects float32 mode (costs must then be float32 values):
    every g, h and f is rounded to float32 after each operation and sqrt 2 is its float32
    value, the arithmetic of the C planner in ``onboard/`` (same key order, so the same
    path); omitted or float64, the search is the plain float64 one.
    """
    inf = np.inf
    nrows, ncols = cost.shape
    w = ncols + 2  # padded row stride
    npad = (nrows + 2) * w
    head2 = ws[:2]
    o = _HEADER
    pc = ws[o : o + npad]
    g = ws[o + npad : o + 2 * npad]  # -inf once closed
    o += 2 * npad
    hf = ws[o : o + cap]
    hh = ws[o + cap : o + 2 * cap]
    pf = ws[o + 2 * cap : o + 3 * cap]
    ph = ws[o + 3 * cap : o + 4 * cap]
    o += 4 * cap
    nint = (npad + 3 * cap + _NB + 1) // 2
    iv = ws[o : o + nint].view(np.int32)
    o += nint
    occ = ws[o : o + NWORDS].view(np.uint64)
    parent = iv[:npad]
    hn = iv[npad : npad + cap]
    pn = iv[npad + cap : npad + 2 * cap]
    pnext = iv[npad + 2 * cap : npad + 3 * cap]
    head = iv[npad + 3 * cap : npad + 3 * cap + _NB]  # valid where the bit in occ is set

    # padded copy, and the statistics validation needs, from the bit patterns (integer
    # min/max vectorize; float ones would need fastmath): for values with the sign bit
    # clear, the int64 order of the bits is the float order, and NaNs lie above inf; a set
    # sign bit (a negative value, -0.0 or a negative NaN) takes the float loop instead
    for i in range(w):
        pc[_ix(i)] = inf
        pc[_ix(npad - w + i)] = inf
    n = nrows * ncols
    cbits = cost.view(np.int64).reshape(n)
    bmin = np.int64(_INF_BITS)
    bmax = np.int64(0)
    bfin = np.int64(0)  # largest finite value's bits (0.0 when there is none)
    for i in range(n):
        x = cbits[i]
        bmin = min(bmin, x)
        bmax = max(bmax, x)
        bfin = max(bfin, x if x < _INF_BITS else 0)
    for r in range(nrows):
        base = (r + 1) * w + 1
        pc[_ix(base - 1)] = inf
        pc[_ix(base + ncols)] = inf
        dst = pc[base : base + ncols]  # row views indexed by the counter: vectorizes
        row = cost[r]
        for c in range(ncols):
            dst[c] = row[c]
    if bmin >= 0:
        hbits = head2.view(np.int64)
        hbits[0] = bmin
        hbits[1] = bfin
        cmin = head2[0]
        fmax = head2[1]
        nan = bmax > _INF_BITS
    else:
        cmin = inf
        fmax = 0.0
        nan = False
        for r in range(nrows):
            for c in range(ncols):
                x = cost[r, c]
                cmin = x if x < cmin else cmin
                nan |= x != x
                fmax = x if (x > fmax and x < inf) else fmax
        head2[0] = cmin
        head2[1] = fmax
    if nan:
        return NAN, np.empty((0, 2), dtype=np.int64), inf, 0, 0
    if cmin < 0:
        return NEGATIVE, np.empty((0, 2), dtype=np.int64), inf, 0, 0
    # a path enters at most every cell once, paying its cost plus a step of <= sqrt 2
    if (fmax + SQRT2) * (nrows * ncols) > SUM_LIMIT:
        return OVERFLOW, np.empty((0, 2), dtype=np.int64), inf, 0, 0
    sr = start // ncols
    sc = start - sr * ncols
    gr = goal // ncols
    gc = goal - gr * ncols
    if cost[sr, sc] == inf:
        return START_INF, np.empty((0, 2), dtype=np.int64), inf, 0, 0
    if cost[gr, gc] == inf:
        return GOAL_INF, np.empty((0, 2), dtype=np.int64), inf, 0, 0
    for i in range(npad):
        g[_ix(i)] = inf
    for i in range(NWORDS):
        occ[_ix(i)] = 0

    off = np.empty(8, dtype=np.int64)  # local, not in ws: stores to ws cannot change it
    for k in range(8):
        off[_ix(k)] = _DR[_ix(k)] * w + _DC[_ix(k)]
    sq2 = _r(SQRT2, like)
    kd = _r(sq2 - 1.0, like)
    inv = _K / (2.0 * SQRT2 + fmax + cmin)  # buckets per unit of f
    mask = _NB - 1
    ones = np.uint64(0xFFFFFFFFFFFFFFFF)

    s = (sr + 1) * w + sc + 1
    t = (gr + 1) * w + gc + 1
    dr = abs(sr - gr)
    dc = abs(sc - gc)
    big = max(dr, dc)
    h0 = _r(_r(big + _r(kd * min(dr, dc), like), like) + _r(cmin * big, like), like)
    g[_ix(s)] = 0.0
    hf[0] = h0
    hh[0] = h0
    hn[0] = s
    size = 1  # entries in the heap
    cur = np.int64(h0 * inv)  # the bucket the heap holds
    nlisted = 0  # entries in later buckets
    free = -1  # pool free list
    top = 0  # pool slots [0, top) have been handed out
    expanded = 0
    generated = 1
    found = False
    gt = inf

    while True:
        if size == 0:
            if nlisted == 0:
                break
            # next occupied bucket after cur: all listed entries lie in (cur, cur + _NB)
            sl = (cur + 1) & mask
            wi = sl >> 6
            word = occ[_ix(wi)] & (ones << np.uint64(sl & 63))
            while word == 0:
                wi = (wi + 1) & (NWORDS - 1)
                word = occ[_ix(wi)]
            sl = (wi << 6) + np.int64(_ctz(word))
            occ[_ix(wi)] = word & ~(np.uint64(1) << np.uint64(sl & 63))
            cur += (sl - cur) & mask
            e = head[_ix(sl)]
            while e >= 0:
                nxt = pnext[_ix(e)]
                v = pn[_ix(e)]
                f = pf[_ix(e)]
                hx = ph[_ix(e)]
                nlisted -= 1
                if _r(g[_ix(v)] + hx, like) == f:  # neither closed nor superseded
                    if size == cap:
                        return FULL, np.empty((0, 2), dtype=np.int64), inf, expanded, generated
                    i = size
                    size += 1
                    while i > 0:
                        p = (i - 1) >> 1
                        if _before(f, hx, v, hf[_ix(p)], hh[_ix(p)], hn[_ix(p)]):
                            hf[_ix(i)] = hf[_ix(p)]
                            hh[_ix(i)] = hh[_ix(p)]
                            hn[_ix(i)] = hn[_ix(p)]
                            i = p
                        else:
                            break
                    hf[_ix(i)] = f
                    hh[_ix(i)] = hx
                    hn[_ix(i)] = v
                pnext[_ix(e)] = free
                free = e
                e = nxt
            continue

        # the root is the next node; its slot is left to the first entry this expansion
        # pushes onto the heap (one sift-down instead of a pop and a push: on a tie of f
        # the new, deeper node is usually the next minimum and stays at the root)
        u = hn[0]
        gu = g[_ix(u)]
        hole = True
        if gu != -inf:  # else a leftover entry of a closed node
            g[_ix(u)] = -inf
            expanded += 1
            if u == t:
                found = True
                gt = gu
                break
            ur = u // w - 1
            uc = u - (ur + 1) * w - 1
            # which of the 8 relaxations succeed, without a branch per neighbour
            # (whether one does is close to a coin toss on the search front)
            pn_ = pc[_ix(u - w)]
            ps_ = pc[_ix(u + w)]
            pw_ = pc[_ix(u - 1)]
            pe_ = pc[_ix(u + 1)]
            fn_ = pn_ != inf
            fs_ = ps_ != inf
            fw_ = pw_ != inf
            fe_ = pe_ != inf
            g1 = _r(gu + 1.0, like)
            g2 = _r(gu + sq2, like)
            todo = (
                np.uint64(_r(g1 + pn_, like) < g[_ix(u - w)])
                | (np.uint64(_r(g1 + ps_, like) < g[_ix(u + w)]) << np.uint64(1))
                | (np.uint64(_r(g1 + pw_, like) < g[_ix(u - 1)]) << np.uint64(2))
                | (np.uint64(_r(g1 + pe_, like) < g[_ix(u + 1)]) << np.uint64(3))
                | (np.uint64((_r(g2 + pc[_ix(u - w - 1)], like) < g[_ix(u - w - 1)]) & fn_ & fw_) << np.uint64(4))
                | (np.uint64((_r(g2 + pc[_ix(u - w + 1)], like) < g[_ix(u - w + 1)]) & fn_ & fe_) << np.uint64(5))
                | (np.uint64((_r(g2 + pc[_ix(u + w - 1)], like) < g[_ix(u + w - 1)]) & fs_ & fw_) << np.uint64(6))
                | (np.uint64((_r(g2 + pc[_ix(u + w + 1)], like) < g[_ix(u + w + 1)]) & fs_ & fe_) << np.uint64(7))
            )
            while todo != 0:
                k = np.int64(_ctz(todo))
                todo &= todo - np.uint64(1)
                v = u + off[_ix(k)]
                ng = _r((g1 if k < 4 else g2) + pc[_ix(v)], like)  # the same sum as above
                gv = g[_ix(v)]
                if gv == inf:
                    generated += 1
                g[_ix(v)] = ng
                parent[_ix(v)] = u
                dr = abs(ur + _DR[_ix(k)] - gr)
                dc = abs(uc + _DC[_ix(k)] - gc)
                big = max(dr, dc)
                hx = _r(_r(big + _r(kd * min(dr, dc), like), like) + _r(cmin * big, like), like)  # recomputing beats storing it
                f = _r(ng + hx, like)
                b = np.int64(f * inv)
                if b <= cur:
                    if hole:
                        hole = False
                        i = 0
                        while True:
                            c = 2 * i + 1
                            if c >= size:
                                break
                            r = c + 1
                            if r < size and _before(hf[_ix(r)], hh[_ix(r)], hn[_ix(r)], hf[_ix(c)], hh[_ix(c)], hn[_ix(c)]):
                                c = r
                            if _before(hf[_ix(c)], hh[_ix(c)], hn[_ix(c)], f, hx, v):
                                hf[_ix(i)] = hf[_ix(c)]
                                hh[_ix(i)] = hh[_ix(c)]
                                hn[_ix(i)] = hn[_ix(c)]
                                i = c
                            else:
                                break
                    else:
                        if size == cap:
                            return FULL, np.empty((0, 2), dtype=np.int64), inf, expanded, generated
                        i = size
                        size += 1
                        while i > 0:
                            p = (i - 1) >> 1
                            if _before(f, hx, v, hf[_ix(p)], hh[_ix(p)], hn[_ix(p)]):
                                hf[_ix(i)] = hf[_ix(p)]
                                hh[_ix(i)] = hh[_ix(p)]
                                hn[_ix(i)] = hn[_ix(p)]
                                i = p
                            else:
                                break
                    hf[_ix(i)] = f
                    hh[_ix(i)] = hx
                    hn[_ix(i)] = v
                else:
                    if free >= 0:
                        e = free
                        free = pnext[_ix(e)]
                    elif top < cap:
                        e = top
                        top += 1
                    else:
                        return FULL, np.empty((0, 2), dtype=np.int64), inf, expanded, generated
                    pf[_ix(e)] = f
                    ph[_ix(e)] = hx
                    pn[_ix(e)] = v
                    sl = b & mask
                    wi = sl >> 6
                    bit = np.uint64(1) << np.uint64(sl & 63)
                    if occ[_ix(wi)] & bit:
                        pnext[_ix(e)] = head[_ix(sl)]
                    else:
                        occ[_ix(wi)] |= bit
                        pnext[_ix(e)] = -1
                    head[_ix(sl)] = e
                    nlisted += 1
        if hole:  # pop the root: sift the last entry down from it
            size -= 1
            if size > 0:
                f = hf[_ix(size)]
                hx = hh[_ix(size)]
                node = hn[_ix(size)]
                i = 0
                while True:
                    c = 2 * i + 1
                    if c >= size:
                        break
                    r = c + 1
                    if r < size and _before(hf[_ix(r)], hh[_ix(r)], hn[_ix(r)], hf[_ix(c)], hh[_ix(c)], hn[_ix(c)]):
                        c = r
                    if _before(hf[_ix(c)], hh[_ix(c)], hn[_ix(c)], f, hx, node):
                        hf[_ix(i)] = hf[_ix(c)]
                        hh[_ix(i)] = hh[_ix(c)]
                        hn[_ix(i)] = hn[_ix(c)]
                        i = c
                    else:
                        break
                hf[_ix(i)] = f
                hh[_ix(i)] = hx
                hn[_ix(i)] = node

    if not found:
        return OK, np.empty((0, 2), dtype=np.int64), inf, expanded, generated
    length = 1
    v = t
    while v != s:
        v = parent[_ix(v)]
        length += 1
    path = np.empty((length, 2), dtype=np.int64)
    v = t
    for i in range(length - 1, -1, -1):
        r = v // w
        path[i, 0] = r - 1
        path[i, 1] = v - r * w - 1
        v = parent[_ix(v)]
    return OK, path, gt, expanded, generated
