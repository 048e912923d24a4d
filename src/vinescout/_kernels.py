"""Compiled kernels of the closed loop's hot paths (private; call the public functions).

* ``supercover``: the cells of a polyline (``grid.polyline_cells``), optionally after a
  world -> body transform (``planning.local.global_path_cells``), and ``classes_at_any``,
  whether one of them has a given class (``planning.local.path_blocked``);
* ``chebyshev_ring``: the safety ring (``grid.safety_ring``);
* ``local_map_classes``: one local map from one ToF row (``sensing.localmap``);
* ``fan_ranges``: the exact ray cast of a fan of rays (``sensing.tof.cast_fan``);
* ``frame_from_ranges``: a frame's statuses and range noise (``sensing.tof.ToFSensor.scan``);
* ``project_window``, ``point_at``: the tracker's closest route point and carrot
  (``sim.tracker.RouteTracker``).

Each kernel does the floating-point operations of the numpy code it replaces, in the same
order and with the same operands (numba applies no fast-math and does not contract a
multiply and an add into an FMA), so the results are bit-identical; the tests compare
them with that numpy code, kept there as oracles. Trigonometric functions stay in numpy
at the call sites (numpy's vectorised ``sin``/``cos`` need not round like libm's).
``error_model="numpy"``: a float division by zero gives inf/NaN as in numpy instead of
raising.

The modules that call these kernels import this one on first use, so importing them does
not import numba. ``cache=True`` keeps the compiled code on disk: the first call in a new
process loads it (about 0.1 s for all of them) instead of compiling (a few seconds).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_INF = np.inf


# ------------------------------------------------------------------ polyline raster


@njit(cache=True, error_model="numpy")
def _raster(xy, rot, px, py, c, s, ox, oy, cell, nr, nc):
    """Flat indices (row * nc + col, with repeats) of the supercover of the polyline
    ``xy[:, :2]``, and how many. Mirrors the former numpy ``grid.polyline_cells`` (the
    tests' oracle) step by step:

    1. points to continuous (col, row) units: ``(p - origin) / cell`` (after the body
       transform ``world_to_body`` when ``rot``); a non-finite point breaks the line;
    2. each segment is Liang-Barsky-clipped to [0, nc] x [0, nr];
    3. the parameters t of its grid-line crossings, with 0 and 1, sorted; the cells are
       those of the clipped ends and of the midpoints of consecutive t.

    The crossings of one axis are generated in increasing t (k ascending when the segment
    goes up that axis, descending otherwise: rounding keeps ``(k - a) / d`` monotone in
    k), so merging the two axes' sequences gives numpy's sort.
    """
    n = xy.shape[0] if nr > 0 and nc > 0 else 0  # no cell to draw in an empty grid
    u = np.empty(n)
    v = np.empty(n)
    for i in range(n):
        x = xy[i, 0]
        y = xy[i, 1]
        if rot:
            dx = x - px
            dy = y - py
            x = c * dx + s * dy
            y = -s * dx + c * dy
        u[i] = (x - ox) / cell
        v[i] = (y - oy) / cell
    cap = 4 * n + 16
    buf = np.empty(cap, dtype=np.int64)
    m = 0
    last = -1
    fnc = float(nc)
    fnr = float(nr)
    nseg = n - 1 if n > 1 else n
    for i in range(nseg):
        j = i + 1 if n > 1 else i
        x0 = u[i]
        y0 = v[i]
        x1 = u[j]
        y1 = v[j]
        if not (np.isfinite(x0) and np.isfinite(y0) and np.isfinite(x1) and np.isfinite(y1)):
            continue
        # -- Liang-Barsky: -d t <= p0 and d t <= hi - p0, per axis
        dx = x1 - x0
        dy = y1 - y0
        t0 = 0.0
        t1 = 1.0
        keep = True
        for ax in range(2):
            p0 = x0 if ax == 0 else y0
            da = dx if ax == 0 else dy
            hi = fnc if ax == 0 else fnr
            for side in range(2):
                if side == 0:
                    q = p0
                    pk = -1.0 * da
                else:
                    q = hi - p0
                    pk = 1.0 * da
                if pk == 0.0:
                    if q < 0.0:
                        keep = False
                else:
                    r = q / pk
                    if pk < 0.0:
                        if r > t0:
                            t0 = r
                    elif r < t1:
                        t1 = r
        if not (keep and t0 <= t1):
            continue
        ax_ = x0 + t0 * dx
        ay_ = y0 + t0 * dy
        bx = x0 + t1 * dx
        by = y0 + t1 * dy
        ddx = bx - ax_
        ddy = by - ay_
        # -- grid-line crossings per axis: first index and count
        lo = min(ax_, bx)
        hi = max(ax_, bx)
        fx = np.int64(math.floor(lo)) + 1
        cx = max(np.int64(math.ceil(hi)) - fx, 0)
        if ddx == 0.0:
            cx = 0
        lo = min(ay_, by)
        hi = max(ay_, by)
        fy = np.int64(math.floor(lo)) + 1
        cy = max(np.int64(math.ceil(hi)) - fy, 0)
        if ddy == 0.0:
            cy = 0
        # room for the two ends and cx + cy + 1 midpoints
        need = m + cx + cy + 3
        if need > cap:
            cap = max(2 * cap, need)
            nb = np.empty(cap, dtype=np.int64)
            nb[:m] = buf[:m]
            buf = nb
        # -- the cells: ends (t = 0, 1), then midpoints of consecutive sorted t
        ix = 0
        iy = 0
        tx = 0.0
        ty = 0.0
        if cx > 0:
            kx = fx if ddx > 0.0 else fx + cx - 1
            tx = (float(kx) - ax_) / ddx
        if cy > 0:
            ky = fy if ddy > 0.0 else fy + cy - 1
            ty = (float(ky) - ay_) / ddy
        prev = 0.0
        for step in range(cx + cy + 3):
            if step == 0:
                tm = 0.0
            elif step == 1:
                tm = 1.0
            else:
                if ix < cx and (iy >= cy or tx <= ty):
                    cur = tx
                    ix += 1
                    if ix < cx:
                        kx = fx + ix if ddx > 0.0 else fx + cx - 1 - ix
                        tx = (float(kx) - ax_) / ddx
                elif iy < cy:
                    cur = ty
                    iy += 1
                    if iy < cy:
                        ky = fy + iy if ddy > 0.0 else fy + cy - 1 - iy
                        ty = (float(ky) - ay_) / ddy
                else:
                    cur = 1.0
                tm = (cur + prev) / 2.0
                prev = cur
            col = np.int64(math.floor(ax_ + tm * ddx))
            row = np.int64(math.floor(ay_ + tm * ddy))
            col = min(max(col, 0), nc - 1)  # points on the far border stay in
            row = min(max(row, 0), nr - 1)
            f = row * nc + col
            if f != last:
                buf[m] = f
                m += 1
                last = f
    return buf, m


@njit(cache=True, error_model="numpy")
def supercover(xy, rot, px, py, c, s, ox, oy, cell, nr, nc):
    """Unique cells (K, 2) as (row, col), sorted like ``np.unique(..., axis=0)``.

    ``xy`` (N, >=2) C-contiguous float64: metric points in the grid's frame, or world
    points when ``rot`` (then body = R(-yaw) (p - (px, py)) with c, s = cos, sin yaw).
    """
    buf, m = _raster(xy, rot, px, py, c, s, ox, oy, cell, nr, nc)
    flat = np.unique(buf[:m])
    out = np.empty((len(flat), 2), dtype=np.int64)
    for i in range(len(flat)):
        r = flat[i] // nc
        out[i, 0] = r
        out[i, 1] = flat[i] - r * nc
    return out


@njit(cache=True)
def classes_at_any(classes, xy, rot, px, py, c, s, ox, oy, cell, value):
    """Whether any cell of the polyline has class ``value`` (``path_blocked``'s test)."""
    nr, nc = classes.shape
    buf, m = _raster(xy, rot, px, py, c, s, ox, oy, cell, nr, nc)
    for i in range(m):
        r = buf[i] // nc
        if classes[r, buf[i] - r * nc] == value:
            return True
    return False


# ------------------------------------------------------------------ safety ring


@njit(cache=True)
def _grow(occ, cells):
    """Boolean dilation of ``occ`` by a (2 cells + 1)^2 square (outside counts as empty):
    a row pass then a column pass, each marking the spans around set cells."""
    n0, n1 = occ.shape
    h = np.zeros((n0, n1), dtype=np.bool_)
    for i in range(n0):
        for j in range(n1):
            if occ[i, j]:
                for k in range(max(j - cells, 0), min(j + cells, n1 - 1) + 1):
                    h[i, k] = True
    g = np.zeros((n0, n1), dtype=np.bool_)
    for i in range(n0):
        lo = max(i - cells, 0)
        hi = min(i + cells, n0 - 1)
        for j in range(n1):
            if h[i, j]:
                for k in range(lo, hi + 1):
                    g[k, j] = True
    return g


@njit(cache=True)
def chebyshev_ring(occ, cells):
    """Cells within ``cells`` (Chebyshev) of a set cell of ``occ``, set ones excluded."""
    g = _grow(occ, cells)
    n0, n1 = occ.shape
    for i in range(n0):
        for j in range(n1):
            if occ[i, j]:
                g[i, j] = False
    return g


# ------------------------------------------------------------------ local map


@njit(cache=True, error_model="numpy")
def local_map_classes(r, acc, ce, band_scale, far_reach, obst_ptr, obst_cell, obst_dmin, obst_dmax,
                      free_ptr, free_cell, free_dist, n, safety_cells,
                      path, px, py, c, s, ox, oy, cell, k_global, k_free, k_unknown, k_safety, k_obstacle):
    """Classes (n, n) uint8 of one local map; mirrors ``build_local_map``'s numpy code:

        rh = r cos(el) and e = band_scale * accuracy(r) * cos(el) where r is finite
        obstacle = any zone j with dmin[j] <= rh + e and dmax[j] >= rh - e
        reach = rh, or max_range cos(el) for no target, or -inf for an invalid zone
        free = (zone >= 0) & (dist < reach[zone])
        classes: unknown, then free, global path, safety ring, obstacle painted over.

    ``r`` (Z,) slant ranges (NaN invalid, inf no target), ``acc`` (Z,) the accuracy bound
    at ``r`` (any value where ``r`` is not finite), ``ce`` cos(row elevation),
    ``far_reach`` = max_range * ce. The cached geometry comes as per-zone lists (CSR,
    ``*_ptr`` offsets): the cells each wedge touches sorted by ``dmin`` with their
    [dmin, dmax], and the cells centred in each zone sorted by ``dist``; a sorted list
    ends its zone's test at the first cell past the bound. ``path`` (N, >=2) world
    polyline (N may be 0) drawn as global path after the body transform at (px, py, c, s)
    into the grid (ox, oy, cell). A NaN bound fails every comparison, as in numpy.
    """
    nz = r.shape[0]
    nn = n * n
    of = np.zeros(nn, dtype=np.bool_)
    cf = np.full(nn, k_unknown, dtype=np.uint8)
    hits = np.empty(nn, dtype=np.int64)  # the obstacle cells, each once
    nh = 0
    for j in range(nz):
        rj = r[j]
        if np.isfinite(rj):
            rh = rj * ce
            e = band_scale * acc[j] * ce
            near = rh - e
            far = rh + e
            for i in range(obst_ptr[j], obst_ptr[j + 1]):
                if not obst_dmin[i] <= far:
                    break
                if obst_dmax[i] >= near:
                    q = obst_cell[i]
                    if not of[q]:
                        of[q] = True
                        hits[nh] = q
                        nh += 1
            reach = rh
        else:
            reach = far_reach if rj == _INF else -_INF
        for i in range(free_ptr[j], free_ptr[j + 1]):
            if not free_dist[i] < reach:
                break
            cf[free_cell[i]] = k_free
    if path.shape[0] > 0:
        buf, m = _raster(path, True, px, py, c, s, ox, oy, cell, n, n)
        for i in range(m):
            cf[buf[i]] = k_global
    if safety_cells > 0:  # every cell within the Chebyshev distance of an obstacle cell
        for h in range(nh):
            q = hits[h]
            qr = q // n
            qc = q - qr * n
            for rr in range(max(qr - safety_cells, 0), min(qr + safety_cells, n - 1) + 1):
                for cc in range(max(qc - safety_cells, 0), min(qc + safety_cells, n - 1) + 1):
                    cf[rr * n + cc] = k_safety
    for h in range(nh):
        cf[hits[h]] = k_obstacle
    return cf.reshape((n, n))


# ------------------------------------------------------------------ ToF ray cast


@njit(cache=True, error_model="numpy")
def fan_ranges(cxy, cr, ch, pn, po, ph, plo, phi, ox, oy, ux, uy, s, z, max_range, sub, eps):
    """Slant ranges of every (pitch e, yaw a) ray from (ox, oy, z), min-reduced over
    ``sub`` x ``sub`` blocks: (E // sub, A // sub). Mirrors ``cast_fan``'s numpy code:
    ``RayScene.cull`` within ``max_range``, the footprint intervals per yaw (``ux``, ``uy``
    = cos, sin of the yaws), the height windows per pitch (``s`` = tan of the pitches,
    ``eps`` the level threshold), the first hit, the ground, the slant scale and range cut.

    A footprint whose interval is empty for a yaw, or lies behind the origin, cannot give
    that yaw a hit (the hit interval is a subset of it), so it is skipped.
    """
    M = cr.shape[0]
    P = ph.shape[0]
    K = po.shape[1] if P > 0 else 0
    A = ux.shape[0]
    E = s.shape[0]
    # -- cull: box-to-point distance within reach (hypot >= max(gx, gy) also when
    #    rounded, so the cheap test first drops only what hypot drops)
    keep = np.empty(M + P, dtype=np.int64)
    nq = 0
    for i in range(M):
        r = cr[i]
        x = cxy[i, 0]
        y = cxy[i, 1]
        gx = max(max(ox - (x + r), (x - r) - ox), 0.0)
        gy = max(max(oy - (y + r), (y - r) - oy), 0.0)
        if gx <= max_range and gy <= max_range and math.hypot(gx, gy) <= max_range:
            keep[nq] = i
            nq += 1
    for i in range(P):
        gx = max(max(ox - phi[i, 0], plo[i, 0] - ox), 0.0)
        gy = max(max(oy - phi[i, 1], plo[i, 1] - oy), 0.0)
        if gx <= max_range and gy <= max_range and math.hypot(gx, gy) <= max_range:
            keep[nq] = M + i
            nq += 1
    # -- footprint intervals per yaw, only the non-empty ones in front
    tin = np.empty((A, nq))
    tout = np.empty((A, nq))
    hq = np.empty((A, nq), dtype=np.int64)  # obstacle slot (into keep) of each interval
    cnt = np.zeros(A, dtype=np.int64)
    pnum = np.empty((P, K))  # offset - n . o: independent of the yaw
    for i in range(P):
        for k in range(K):
            pnum[i, k] = po[i, k] - (pn[i, k, 0] * ox + pn[i, k, 1] * oy)
    for a in range(A):
        vx = ux[a]
        vy = uy[a]
        for qi in range(nq):
            q = keep[qi]
            if q < M:
                dx = ox - cxy[q, 0]
                dy = oy - cxy[q, 1]
                b = vx * dx + vy * dy
                rr = cr[q]
                disc = b * b - (dx * dx + dy * dy - rr * rr)
                if disc < 0.0:
                    continue
                sq = math.sqrt(max(disc, 0.0))
                t_in = -b - sq
                t_out = -b + sq
            else:
                p = q - M
                ti = -_INF
                to = _INF
                outside = False
                for k in range(K):
                    nd = pn[p, k, 0] * vx + pn[p, k, 1] * vy
                    num = pnum[p, k]
                    if nd < 0.0:
                        ti = max(ti, num / nd)
                    elif nd > 0.0:
                        to = min(to, num / nd)
                    elif num < 0.0:
                        outside = True
                if outside:
                    continue
                t_in = ti
                t_out = to
            if t_in <= t_out and t_out >= 0.0:
                j = cnt[a]
                tin[a, j] = t_in
                tout[a, j] = t_out
                hq[a, j] = qi
                cnt[a] = j + 1
    # -- height windows per pitch and obstacle; ground; slant scale
    h = np.empty(nq)
    for qi in range(nq):
        q = keep[qi]
        h[qi] = ch[q] if q < M else ph[q - M]
    wa = np.empty((E, nq))
    wb = np.empty((E, nq))
    ground = np.empty(E)
    scale = np.empty(E)
    for e in range(E):
        se = s[e]
        t0 = -z / se
        up = se > eps
        down = se < -eps
        for qi in range(nq):
            th = (h[qi] - z) / se
            if up:
                wa[e, qi] = t0
                wb[e, qi] = th
            elif down:
                wa[e, qi] = th
                wb[e, qi] = t0
            elif z >= 0.0 and z <= h[qi]:
                wa[e, qi] = -_INF
                wb[e, qi] = _INF
            else:
                wa[e, qi] = _INF
                wb[e, qi] = -_INF
        ground[e] = t0 if (down and z >= 0.0) else _INF
        scale[e] = math.sqrt(1.0 + se * se)
    # -- first hit per ray, reduced per block
    out = np.full((E // sub, A // sub), _INF)
    for e in range(E):
        for a in range(A):
            best = _INF
            for j in range(cnt[a]):
                qi = hq[a, j]
                lo = max(max(tin[a, j], wa[e, qi]), 0.0)
                hi = min(tout[a, j], wb[e, qi])
                if lo <= hi and lo < best:
                    best = lo
            best = min(best, ground[e])
            d = best * scale[e]
            if d <= max_range and d < out[e // sub, a // sub]:
                out[e // sub, a // sub] = d
    return out


@njit(cache=True)
def frame_from_ranges(true, z, sigma, noisy, min_range, max_range, k_valid, k_no_target, k_invalid):
    """(measured ranges, statuses) of one frame from its true ranges; mirrors ``ToFSensor.scan``:

        status = VALID, NO_TARGET where not finite, INVALID where below the minimum range
        meas = clip(true + z * sigma, min_range, max_range) where VALID (``true`` itself
        when not ``noisy``), NaN elsewhere.

    ``z`` standard normal draws and ``sigma`` the noise scale at ``true``, both shaped
    like ``true`` (read only when ``noisy``).
    """
    n0, n1 = true.shape
    meas = np.empty((n0, n1))
    status = np.empty((n0, n1), dtype=np.uint8)
    for i in range(n0):
        for j in range(n1):
            t = true[i, j]
            st = k_valid
            if not np.isfinite(t):
                st = k_no_target
            if t < min_range:
                st = k_invalid
            status[i, j] = st
            if st != k_valid:
                meas[i, j] = np.nan
            elif noisy:
                meas[i, j] = min(max(t + z[i, j] * sigma[i, j], min_range), max_range)
            else:
                meas[i, j] = t
    return meas, status


# ------------------------------------------------------------------ route tracking


@njit(cache=True, error_model="numpy")
def project_window(seg, cum, k0, progress, window, x, y):
    """The arc length of the closest point to (x, y) on the route within ``window`` ahead
    of ``progress`` (segments ``k0`` .. the one where ``progress + window`` falls), and
    its segment, the first one on a tie.

    ``seg`` (N - 1, 5): start x, y, direction dx, dy and dx^2 + dy^2 per segment; ``cum``
    (N,) the arc length at each vertex. Mirrors the numpy ``RouteTracker._project``:
    u = ((x, y) - a) . d / |d|^2 clipped to [0, 1] (0 on a zero-length segment), squared
    distance to a + u d, ``argmin``, then cum + u |d|.
    """
    n = cum.shape[0]
    k1 = np.searchsorted(cum, progress + window, side="right")
    k1 = max(k0 + 1, min(k1, n - 1))
    best = np.inf
    j = k0
    uj = 0.0
    L2j = 0.0
    for i in range(k0, k1):
        ax = seg[i, 0]
        ay = seg[i, 1]
        dx = seg[i, 2]
        dy = seg[i, 3]
        L2 = seg[i, 4]
        if L2 > 0:
            u = ((x - ax) * dx + (y - ay) * dy) / L2
            u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
        else:
            u = 0.0
        ex = ax + u * dx - x
        ey = ay + u * dy - y
        d2 = ex * ex + ey * ey
        if d2 < best:
            best = d2
            j = i
            uj = u
            L2j = L2
    return cum[j] + uj * math.sqrt(L2j), j


@njit(cache=True, error_model="numpy")
def point_at(route, cum, s):
    """(x, y, yaw) at arc length ``s`` of a route (N >= 2, s below its length): linear
    between the vertices around ``s`` (``searchsorted`` right), the segment start's yaw."""
    n = route.shape[0]
    k = max(0, min(np.searchsorted(cum, s, side="right") - 1, n - 2))
    L = cum[k + 1] - cum[k]
    u = 0.0 if L <= 0 else (s - cum[k]) / L
    return (route[k, 0] + u * (route[k + 1, 0] - route[k, 0]), route[k, 1] + u * (route[k + 1, 1] - route[k, 1]),
            route[k, 3])
