/* vinescout onboard local router (see vs_onboard.h). Every function mirrors a piece of
 * the Python planner in float32 mode, operation for operation, so that the results are
 * bit-identical: sensing/localmap.py (map), _kernels._raster (global path cells),
 * planning/local.py _project_destination32 (destination), planning/_astar_kernel.py
 * (search order: f, then h, then cell index). */
#include "vs_onboard.h"
#include "vs_tables.h"

#define N VS_MAP_N
#define OBST_FLAG 0x80u  /* obstacle mark while the map is painted */
#define SRC_CLASS 5u     /* the drone's cell during a search when it is an obstacle */

static const float VS_INF = __builtin_inff();
static const int8_t DR[8] = {-1, 1, 0, 0, -1, -1, 1, 1};
static const int8_t DC[8] = {0, 0, -1, 1, -1, 1, -1, 1};

static int is_nan(float x) { return x != x; }
static int is_finite(float x) { return x == x && x != VS_INF && x != -VS_INF; }
static int is_finite_d(double x) { return x == x && x - x == 0.0; }

/* floor of a value known to lie well inside the int32 range (clamped for safety) */
static int32_t floor_f(float x) {
    if (!(x > -1.0e9f)) x = -1.0e9f;
    if (!(x < 1.0e9f)) x = 1.0e9f;
    int32_t i = (int32_t)x;
    return ((float)i > x) ? i - 1 : i;
}

static int64_t floor_d(double x) {
    if (!(x > -1.0e15)) x = -1.0e15;
    if (!(x < 1.0e15)) x = 1.0e15;
    int64_t i = (int64_t)x;
    return ((double)i > x) ? i - 1 : i;
}

static int64_t ceil_d(double x) {
    int64_t i = floor_d(x);
    return ((double)i < x) ? i + 1 : i;
}

vs_config_t vs_default_config(int metric) {
    vs_config_t c;
    c.map_side = VS_MAP_N;
    c.metric = metric;
    c.costs.global_path = 0.0f;
    c.costs.free = 25.0f;
    c.costs.unknown = 50.0f;
    c.costs.safety = 75.0f;
    c.altitude = 1.0f;
    return c;
}

static int pose_ok(const vs_pose_t *p) {
    if (!is_finite(p->x) || !is_finite(p->y) || !is_finite(p->cos_yaw) || !is_finite(p->sin_yaw)) return 0;
    if (p->x > VS_MAX_COORD || p->x < -VS_MAX_COORD || p->y > VS_MAX_COORD || p->y < -VS_MAX_COORD) return 0;
    float n = p->cos_yaw * p->cos_yaw + p->sin_yaw * p->sin_yaw - 1.0f;
    return n <= 1.0e-3f && n >= -1.0e-3f;
}

/* ---------------------------------------------------------------- global path raster */

/* Paint the supercover of the body-frame polyline (mirrors _kernels._raster with rot:
 * the body transform and the scaling to cell units in float32, the Liang-Barsky clip and
 * the grid-line crossings in double). */
static void to_units(const float xy[2], const vs_pose_t *pose, double *u, double *v) {
    const float c = pose->cos_yaw, s = pose->sin_yaw;
    float dx = xy[0] - pose->x;
    float dy = xy[1] - pose->y;
    float x = c * dx + s * dy;
    float y = -s * dx + c * dy;
    *u = (double)((x - vs_origin_x) / vs_cell_m);
    *v = (double)((y - vs_origin_y) / vs_cell_m);
}

static void paint_path(const float (*xy)[2], int n, const vs_pose_t *pose, uint8_t *cf) {
    const double fnc = (double)N, fnr = (double)N;
    int nseg = n > 1 ? n - 1 : n;
    for (int i = 0; i < nseg; i++) {
        int j = n > 1 ? i + 1 : i;
        double x0, y0, x1, y1;  /* recomputed per segment: no per-point buffer on the stack */
        to_units(xy[i], pose, &x0, &y0);
        to_units(xy[j], pose, &x1, &y1);
        if (!(is_finite_d(x0) && is_finite_d(y0) && is_finite_d(x1) && is_finite_d(y1))) continue;
        double dx = x1 - x0, dy = y1 - y0;
        double t0 = 0.0, t1 = 1.0;
        int keep = 1;
        for (int ax = 0; ax < 2; ax++) {
            double p0 = ax == 0 ? x0 : y0;
            double da = ax == 0 ? dx : dy;
            double hi = ax == 0 ? fnc : fnr;
            for (int side = 0; side < 2; side++) {
                double q, pk;
                if (side == 0) { q = p0; pk = -1.0 * da; }
                else { q = hi - p0; pk = 1.0 * da; }
                if (pk == 0.0) {
                    if (q < 0.0) keep = 0;
                } else {
                    double r = q / pk;
                    if (pk < 0.0) { if (r > t0) t0 = r; }
                    else if (r < t1) t1 = r;
                }
            }
        }
        if (!(keep && t0 <= t1)) continue;
        double ax_ = x0 + t0 * dx, ay_ = y0 + t0 * dy;
        double bx = x0 + t1 * dx, by = y0 + t1 * dy;
        double ddx = bx - ax_, ddy = by - ay_;
        double lo = ax_ < bx ? ax_ : bx, hi = ax_ < bx ? bx : ax_;
        int64_t fx = floor_d(lo) + 1;
        int64_t cx = ceil_d(hi) - fx;
        if (cx < 0 || ddx == 0.0) cx = 0;
        lo = ay_ < by ? ay_ : by;
        hi = ay_ < by ? by : ay_;
        int64_t fy = floor_d(lo) + 1;
        int64_t cy = ceil_d(hi) - fy;
        if (cy < 0 || ddy == 0.0) cy = 0;
        if (cx > N + 2) cx = N + 2;  /* cannot happen after the clip; bounds the loop */
        if (cy > N + 2) cy = N + 2;
        int64_t ix = 0, iy = 0, kx, ky;
        double tx = 0.0, ty = 0.0, prev = 0.0, cur, tm;
        if (cx > 0) { kx = ddx > 0.0 ? fx : fx + cx - 1; tx = ((double)kx - ax_) / ddx; }
        if (cy > 0) { ky = ddy > 0.0 ? fy : fy + cy - 1; ty = ((double)ky - ay_) / ddy; }
        for (int64_t step = 0; step < cx + cy + 3; step++) {
            if (step == 0) tm = 0.0;
            else if (step == 1) tm = 1.0;
            else {
                if (ix < cx && (iy >= cy || tx <= ty)) {
                    cur = tx;
                    ix++;
                    if (ix < cx) { kx = ddx > 0.0 ? fx + ix : fx + cx - 1 - ix; tx = ((double)kx - ax_) / ddx; }
                } else if (iy < cy) {
                    cur = ty;
                    iy++;
                    if (iy < cy) { ky = ddy > 0.0 ? fy + iy : fy + cy - 1 - iy; ty = ((double)ky - ay_) / ddy; }
                } else {
                    cur = 1.0;
                }
                tm = (cur + prev) / 2.0;
                prev = cur;
            }
            int64_t col = floor_d(ax_ + tm * ddx);
            int64_t row = floor_d(ay_ + tm * ddy);
            if (col < 0) col = 0;
            if (col > N - 1) col = N - 1;
            if (row < 0) row = 0;
            if (row > N - 1) row = N - 1;
            uint8_t *q = &cf[row * N + col];
            *q = (uint8_t)((*q & OBST_FLAG) | VS_GLOBAL_PATH);
        }
    }
}

/* ---------------------------------------------------------------- local map */

int vs_build_map(const vs_frame_t *frame, int map_side, uint8_t classes[VS_CELLS]) {
    if (!frame || !classes) return VS_ERR_ARG;
    if (map_side != VS_MAP_N) return VS_ERR_MAP_SIZE;
    for (int j = 0; j < VS_ZONES; j++) {
        float r = frame->ranges[j];
        if (!is_nan(r) && r != VS_INF && !(r >= 0.0f && r <= vs_max_range)) return VS_ERR_RANGE;
    }
    if (!pose_ok(&frame->pose)) return VS_ERR_POSE;
    if (!frame->path || frame->n_path < 1 || frame->n_path > VS_MAX_PATH_POINTS) return VS_ERR_PATH;
    for (int i = 0; i < frame->n_path; i++)
        for (int k = 0; k < 2; k++) {
            float p = frame->path[i][k];
            if (is_finite(p) && (p > VS_MAX_COORD || p < -VS_MAX_COORD)) return VS_ERR_PATH;
        }
    for (int q = 0; q < VS_CELLS; q++) classes[q] = VS_UNKNOWN;
    /* obstacle: any zone whose band [rh - e, rh + e] meets the cell's distance interval;
     * free: centre in the zone and nearer than its horizontal range */
    for (int j = 0; j < VS_ZONES; j++) {
        float rj = frame->ranges[j];
        float reach;
        if (is_finite(rj)) {
            float rh = rj * vs_cos_el;
            float acc = rj < vs_near_limit ? vs_near_accuracy : vs_far_accuracy_rel * rj;
            float e = vs_band_scale * acc * vs_cos_el;
            float near = rh - e, far = rh + e;
            for (int i = vs_obst_ptr[j]; i < vs_obst_ptr[j + 1]; i++) {
                if (!(vs_obst_dmin[i] <= far)) break;
                if (vs_obst_dmax[i] >= near) classes[vs_obst_cell[i]] |= OBST_FLAG;
            }
            reach = rh;
        } else {
            reach = rj == VS_INF ? vs_far_reach : -VS_INF;
        }
        for (int i = vs_free_ptr[j]; i < vs_free_ptr[j + 1]; i++) {
            if (!(vs_free_dist[i] < reach)) break;
            uint8_t *q = &classes[vs_free_cell[i]];
            *q = (uint8_t)((*q & OBST_FLAG) | VS_FREE);
        }
    }
    paint_path(frame->path, frame->n_path, &frame->pose, classes);
    /* safety ring: Chebyshev distance <= 2 of an obstacle; then the obstacles */
    for (int q = 0; q < VS_CELLS; q++) {
        if (!(classes[q] & OBST_FLAG)) continue;
        int qr = q / N, qc = q % N;
        int r0 = qr - 2 < 0 ? 0 : qr - 2, r1 = qr + 2 > N - 1 ? N - 1 : qr + 2;
        int c0 = qc - 2 < 0 ? 0 : qc - 2, c1 = qc + 2 > N - 1 ? N - 1 : qc + 2;
        for (int rr = r0; rr <= r1; rr++)
            for (int cc = c0; cc <= c1; cc++) {
                uint8_t *p = &classes[rr * N + cc];
                *p = (uint8_t)((*p & OBST_FLAG) | VS_SAFETY);
            }
    }
    for (int q = 0; q < VS_CELLS; q++)
        if (classes[q] & OBST_FLAG) classes[q] = VS_OBSTACLE;
    return VS_OK;
}

/* ---------------------------------------------------------------- destination */

static int nearest(const uint8_t *cls, int row, int col, int only_obstacle, uint8_t out[2]) {
    int32_t best = -1;
    for (int q = 0; q < VS_CELLS; q++) {
        uint8_t k = cls[q];
        int blocked = only_obstacle ? k == VS_OBSTACLE : (k == VS_OBSTACLE || k == VS_SAFETY);
        if (blocked) continue;
        int32_t dr = q / N - row, dc = q % N - col;
        int32_t d2 = dr * dr + dc * dc;
        if (best < 0 || d2 < best) {
            best = d2;
            out[0] = (uint8_t)(q / N);
            out[1] = (uint8_t)(q % N);
        }
    }
    return best >= 0;
}

int vs_destination(const uint8_t classes[VS_CELLS], const vs_pose_t *pose, const float target[2], uint8_t out[2]) {
    if (!classes || !pose || !target || !out) return VS_ERR_ARG;
    if (!pose_ok(pose)) return VS_ERR_POSE;
    if (!is_finite(target[0]) || !is_finite(target[1])) return VS_ERR_TARGET;
    float dx = target[0] - pose->x, dy = target[1] - pose->y;
    if (dx > 2 * VS_MAX_COORD || dx < -2 * VS_MAX_COORD || dy > 2 * VS_MAX_COORD || dy < -2 * VS_MAX_COORD)
        return VS_ERR_TARGET;
    const float c = pose->cos_yaw, s = pose->sin_yaw, cell = vs_cell_m;
    float p[2] = {c * dx + s * dy, -s * dx + c * dy};
    const float lo[2] = {vs_origin_x, vs_origin_y};
    const float hi[2] = {vs_origin_x + (float)N * cell, vs_origin_y + (float)N * cell};
    const float eps = 1.0e-4f * cell;
    const float src[2] = {vs_origin_x + ((float)VS_SOURCE_COL + 0.5f) * cell,
                          vs_origin_y + ((float)VS_SOURCE_ROW + 0.5f) * cell};
    if (!(lo[0] <= p[0] && p[0] < hi[0] && lo[1] <= p[1] && p[1] < hi[1])) {
        float d[2] = {p[0] - src[0], p[1] - src[1]};
        float t = 1.0f;
        for (int k = 0; k < 2; k++) {
            float x;
            if (d[k] > 0) { x = (hi[k] - eps - src[k]) / d[k]; if (x < t) t = x; }
            else if (d[k] < 0) { x = (lo[k] + eps - src[k]) / d[k]; if (x < t) t = x; }
        }
        if (t < 0.0f) t = 0.0f;
        p[0] = src[0] + t * d[0];
        p[1] = src[1] + t * d[1];
    }
    int col = floor_f((p[0] - vs_origin_x) / cell), row = floor_f((p[1] - vs_origin_y) / cell);
    col = col < 0 ? 0 : (col > N - 1 ? N - 1 : col);
    row = row < 0 ? 0 : (row > N - 1 ? N - 1 : row);
    uint8_t k = classes[row * N + col];
    if (k != VS_OBSTACLE && k != VS_SAFETY) { out[0] = (uint8_t)row; out[1] = (uint8_t)col; return VS_OK; }
    if (nearest(classes, row, col, 0, out)) return VS_OK;
    if (k != VS_OBSTACLE) { out[0] = (uint8_t)row; out[1] = (uint8_t)col; return VS_OK; }
    if (nearest(classes, row, col, 1, out)) return VS_OK;
    return VS_ERR_NO_CELL;
}

/* ---------------------------------------------------------------- A* */

/* The heuristic of a cell: octile distance to the goal plus cmin times the Chebyshev
 * distance (consistent, as in the reference). Recomputed where needed rather than stored
 * with each open-list entry: that keeps an entry at 6 bytes. */
typedef struct { int32_t goal_row, goal_col; float cmin, kd; } heur_t;

static float heuristic(const heur_t *hc, uint32_t v) {
    int32_t dr = (int32_t)(v / N) - hc->goal_row, dc = (int32_t)(v % N) - hc->goal_col;
    dr = dr < 0 ? -dr : dr;
    dc = dc < 0 ? -dc : dc;
    int32_t big = dr > dc ? dr : dc, small = dr > dc ? dc : dr;
    return (float)big + hc->kd * (float)small + hc->cmin * (float)big;
}

/* queue order: f, then h (the deeper node), then cell index */
static int before(const heur_t *hc, float fa, uint32_t a, float fb, uint32_t b) {
    if (fa != fb) return fa < fb;
    float ha = heuristic(hc, a), hb = heuristic(hc, b);
    if (ha != hb) return ha < hb;
    return a < b;
}

static void sift_down(vs_work_t *w, const heur_t *hc, uint32_t size, uint32_t i, float f, uint16_t node) {
    for (;;) {
        uint32_t c = VS_HEAP_D * i + 1;
        if (c >= size) break;
        uint32_t end = c + VS_HEAP_D < size ? c + VS_HEAP_D : size;
        for (uint32_t k = c + 1; k < end; k++)
            if (before(hc, w->of[k], w->on[k], w->of[c], w->on[c])) c = k;
        if (!before(hc, w->of[c], w->on[c], f, node)) break;
        w->of[i] = w->of[c];
        w->on[i] = w->on[c];
        i = c;
    }
    w->of[i] = f;
    w->on[i] = node;
}

static void sift_up(vs_work_t *w, const heur_t *hc, uint32_t i, float f, uint16_t node) {
    while (i > 0) {
        uint32_t p = (i - 1) / VS_HEAP_D;
        if (!before(hc, f, node, w->of[p], w->on[p])) break;
        w->of[i] = w->of[p];
        w->on[i] = w->on[p];
        i = p;
    }
    w->of[i] = f;
    w->on[i] = node;
}

static int costs_ok(const vs_costs_t *c) {
    const float v[4] = {c->global_path, c->free, c->unknown, c->safety};
    for (int i = 0; i < 4; i++)
        if (!is_finite(v[i]) || v[i] < 0.0f || v[i] > VS_MAX_COST) return 0;
    return v[0] <= v[1] && v[1] <= v[2] && v[2] <= v[3];
}

int vs_search(vs_work_t *w, const vs_config_t *cfg, int goal_row, int goal_col, vs_plan_t *plan) {
    if (!w || !cfg || !plan) return VS_ERR_ARG;
    if (cfg->map_side != VS_MAP_N) return VS_ERR_MAP_SIZE;
    if (cfg->metric != VS_METRIC_W && cfg->metric != VS_METRIC_S) return VS_ERR_ARG;
    if (!costs_ok(&cfg->costs)) return VS_ERR_COSTS;
    if (goal_row < 0 || goal_row >= N || goal_col < 0 || goal_col >= N) return VS_ERR_TARGET;
    uint8_t *cls = plan->classes;
    for (int q = 0; q < VS_CELLS; q++)
        if (cls[q] > VS_OBSTACLE) return VS_ERR_ARG;
    /* entry cost per class; the drone's cell, if an obstacle, gets its own class so that
     * the drone can back off from an obstacle seen within its own cell */
    float lut[6];
    int w_metric = cfg->metric == VS_METRIC_W;
    lut[VS_GLOBAL_PATH] = w_metric ? cfg->costs.global_path : 0.0f;
    lut[VS_FREE] = w_metric ? cfg->costs.free : 0.0f;
    lut[VS_UNKNOWN] = w_metric ? cfg->costs.unknown : 0.0f;
    lut[VS_SAFETY] = w_metric ? cfg->costs.safety : 0.0f;
    lut[VS_OBSTACLE] = VS_INF;
    lut[SRC_CLASS] = w_metric ? cfg->costs.safety : 0.0f;
    const uint32_t s = VS_SOURCE_ROW * N + VS_SOURCE_COL, t = (uint32_t)(goal_row * N + goal_col);
    uint8_t src_class = cls[s];
    if (src_class == VS_OBSTACLE) cls[s] = SRC_CLASS;
    int status = VS_OK;
    uint32_t expanded = 0, generated = 1, size = 0, peak = 1;
    if (lut[cls[t]] == VS_INF) { status = VS_ERR_TARGET; goto done; }
    float cmin = VS_INF;
    for (int q = 0; q < VS_CELLS; q++) {
        float x = lut[cls[q]];
        if (x < cmin) cmin = x;
        w->g[q] = VS_INF;
    }
    const float sq2 = 1.41421356237309515f;
    const heur_t hc = {goal_row, goal_col, cmin, sq2 - 1.0f};
    plan->n_cells = 0;
    plan->cost = VS_INF;
    plan->source[0] = VS_SOURCE_ROW;
    plan->source[1] = VS_SOURCE_COL;
    plan->destination[0] = (uint8_t)goal_row;
    plan->destination[1] = (uint8_t)goal_col;
    plan->altitude = cfg->altitude;
    {
        float h0 = heuristic(&hc, s);
        w->g[s] = 0.0f;
        sift_up(w, &hc, 0, h0, (uint16_t)s);
        size = 1;
    }
    int found = 0;
    float gt = VS_INF;
    while (size > 0) {
        uint32_t u = w->on[0];
        size--;
        if (size > 0) sift_down(w, &hc, size, 0, w->of[size], w->on[size]);
        float gu = w->g[u];
        if (gu == -VS_INF) continue;  /* a superseded entry of a closed cell */
        w->g[u] = -VS_INF;
        expanded++;
        if (u == t) { found = 1; gt = gu; break; }
        int32_t ur = (int32_t)(u / N), uc = (int32_t)(u % N);
        /* orthogonal neighbours traversable: a diagonal needs both of its own */
        int on_ = ur > 0 && lut[cls[u - N]] != VS_INF;
        int os_ = ur < N - 1 && lut[cls[u + N]] != VS_INF;
        int ow_ = uc > 0 && lut[cls[u - 1]] != VS_INF;
        int oe_ = uc < N - 1 && lut[cls[u + 1]] != VS_INF;
        const int ok[8] = {on_, os_, ow_, oe_, on_ && ow_, on_ && oe_, os_ && ow_, os_ && oe_};
        float g1 = gu + 1.0f, g2 = gu + sq2;
        for (int k = 0; k < 8; k++) {
            if (!ok[k]) continue;
            uint32_t v = (uint32_t)((int32_t)u + DR[k] * N + DC[k]);
            float cv = lut[cls[v]];
            float ng = (k < 4 ? g1 : g2) + cv;
            float gv = w->g[v];
            if (!(ng < gv)) continue;  /* also: closed (-inf) and impassable (inf) cells */
            if (gv == VS_INF) generated++;
            w->g[v] = ng;
            w->parent[v] = (uint8_t)k;
            float f = ng + heuristic(&hc, v);
            if (size == VS_OPEN_CAP) { status = VS_ERR_OPEN_FULL; goto done; }
            sift_up(w, &hc, size, f, (uint16_t)v);
            size++;
            if (size > peak) peak = size;
        }
    }
    if (!found) { status = VS_NO_ROUTE; goto done; }
    {
        int32_t len = 1;
        for (uint32_t v = t; v != s; len++) v = (uint32_t)((int32_t)v - DR[w->parent[v]] * N - DC[w->parent[v]]);
        if (len > VS_MAX_PLAN) { status = VS_ERR_PLAN_LONG; goto done; }
        uint32_t v = t;
        for (int32_t i = len - 1; i >= 0; i--) {
            plan->cells[i][0] = (uint8_t)(v / N);
            plan->cells[i][1] = (uint8_t)(v % N);
            if (v != s) v = (uint32_t)((int32_t)v - DR[w->parent[v]] * N - DC[w->parent[v]]);
        }
        plan->n_cells = len;
        plan->cost = gt;
    }
done:
    cls[s] = src_class;
    plan->expanded = expanded;
    plan->generated = generated;
    plan->open_peak = peak;
    return status;
}

int vs_plan_frame(vs_work_t *w, const vs_config_t *cfg, const vs_frame_t *frame, vs_plan_t *plan) {
    if (!w || !cfg || !frame || !plan) return VS_ERR_ARG;
    int st = vs_build_map(frame, cfg->map_side, plan->classes);
    if (st != VS_OK) return st;
    uint8_t dst[2];
    st = vs_destination(plan->classes, &frame->pose, frame->target, dst);
    if (st != VS_OK) return st;
    plan->pose = frame->pose;
    return vs_search(w, cfg, dst[0], dst[1], plan);
}

/* ---------------------------------------------------------------- waypoints */

float vs_atan2f(float y, float x) {
    const float pi = 3.14159265358979f, pi_2 = 1.57079632679490f, pi_4 = 0.785398163397448f;
    float ax = x < 0 ? -x : x, ay = y < 0 ? -y : y;
    if (ax == 0.0f && ay == 0.0f) return 0.0f;
    int swap = ay > ax;
    float z = swap ? ax / ay : ay / ax;  /* in [0, 1] */
    float base = 0.0f;
    if (z > 0.41421356f) { base = pi_4; z = (z - 1.0f) / (z + 1.0f); }  /* now |z| <= tan(pi/8) */
    float z2 = z * z;
    float p = 1.0f / 15.0f;
    p = p * -z2 + 1.0f / 13.0f;
    p = p * -z2 + 1.0f / 11.0f;
    p = p * -z2 + 1.0f / 9.0f;
    p = p * -z2 + 1.0f / 7.0f;
    p = p * -z2 + 1.0f / 5.0f;
    p = p * -z2 + 1.0f / 3.0f;
    p = p * -z2 + 1.0f;
    float a = base + z * p;
    if (swap) a = pi_2 - a;
    if (x < 0) a = pi - a;
    return y < 0 ? -a : a;
}

static void world_point(const vs_plan_t *plan, int i, float *x, float *y) {
    float bx = 0.0f, by = 0.0f;
    if (i > 0) {
        bx = vs_origin_x + ((float)plan->cells[i][1] + 0.5f) * vs_cell_m;
        by = vs_origin_y + ((float)plan->cells[i][0] + 0.5f) * vs_cell_m;
    }
    const vs_pose_t *p = &plan->pose;
    *x = p->x + p->cos_yaw * bx - p->sin_yaw * by;
    *y = p->y + p->sin_yaw * bx + p->cos_yaw * by;
}

int vs_waypoint(const vs_plan_t *plan, int i, float out[4]) {
    if (!plan || !out) return VS_ERR_ARG;
    int n = plan->n_cells;
    if (i < 0 || i >= n) return VS_ERR_ARG;
    float x, y;
    world_point(plan, i, &x, &y);
    out[0] = x;
    out[1] = y;
    out[2] = plan->altitude;
    float yaw = vs_atan2f(plan->pose.sin_yaw, plan->pose.cos_yaw);
    for (int k = i < n - 1 ? i : n - 2; k >= 0 && k < n - 1; k++) {
        int j = k + VS_YAW_LOOKAHEAD < n - 1 ? k + VS_YAW_LOOKAHEAD : n - 1;
        float x0, y0, x1, y1;
        world_point(plan, k, &x0, &y0);
        world_point(plan, j, &x1, &y1);
        if (x1 != x0 || y1 != y0) { yaw = vs_atan2f(y1 - y0, x1 - x0); break; }
    }
    out[3] = yaw;
    return VS_OK;
}
