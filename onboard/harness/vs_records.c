/* One test vector through the planner (freestanding, like the library). */
#include "vs_records.h"

uint32_t vs_rec_in_size(void) { return (uint32_t)sizeof(vs_rec_in_t); }
uint32_t vs_rec_out_size(void) { return (uint32_t)sizeof(vs_rec_out_t); }
uint32_t vs_work_size(void) { return (uint32_t)sizeof(vs_work_t); }
uint32_t vs_plan_size(void) { return (uint32_t)sizeof(vs_plan_t); }

int vs_run_record(vs_work_t *work, vs_plan_t *plan, const vs_rec_in_t *in, vs_rec_out_t *out,
                  uint32_t (*clock)(void)) {
    vs_config_t cfg = vs_default_config((int)in->metric);
    cfg.map_side = in->map_side;
    cfg.costs.global_path = in->costs[0];
    cfg.costs.free = in->costs[1];
    cfg.costs.unknown = in->costs[2];
    cfg.costs.safety = in->costs[3];
    cfg.altitude = in->altitude;
    vs_frame_t frame;
    for (int j = 0; j < VS_ZONES; j++) frame.ranges[j] = in->ranges[j];
    frame.pose.x = in->pose[0];
    frame.pose.y = in->pose[1];
    frame.pose.cos_yaw = in->pose[2];
    frame.pose.sin_yaw = in->pose[3];
    frame.path = (const float (*)[2])in->path;
    frame.n_path = in->n_path;
    frame.target[0] = in->target[0];
    frame.target[1] = in->target[1];
    uint8_t *o = (uint8_t *)out;
    for (uint32_t i = 0; i < sizeof *out; i++) o[i] = 0;
    out->cost = __builtin_inff();
    out->destination[0] = out->destination[1] = -1;
    int st;
    uint32_t t0 = clock ? clock() : 0, t1 = t0, t2;
    if (in->kind == VS_REC_FRAME) {
        st = vs_build_map(&frame, cfg.map_side, plan->classes);
        t1 = clock ? clock() : 0;
        uint8_t dst[2] = {0, 0};
        if (st == VS_OK) st = vs_destination(plan->classes, &frame.pose, frame.target, dst);
        plan->pose = frame.pose;
        if (st == VS_OK) st = vs_search(work, &cfg, dst[0], dst[1], plan);
    } else {
        for (int q = 0; q < VS_CELLS; q++) plan->classes[q] = in->classes[q];
        plan->pose = frame.pose;
        st = vs_search(work, &cfg, in->goal[0], in->goal[1], plan);
    }
    t2 = clock ? clock() : 0;
    out->status = st;
    out->ticks_map = t1 - t0;
    out->ticks_search = t2 - t1;
    for (int q = 0; q < VS_CELLS; q++) out->classes[q] = plan->classes[q];
    if (st == VS_OK || st == VS_NO_ROUTE) {
        out->expanded = plan->expanded;
        out->generated = plan->generated;
        out->open_peak = plan->open_peak;
        out->destination[0] = plan->destination[0];
        out->destination[1] = plan->destination[1];
    }
    if (st == VS_OK) {
        out->cost = plan->cost;
        out->n_cells = plan->n_cells;
        for (int i = 0; i < plan->n_cells; i++) {
            out->cells[i][0] = plan->cells[i][0];
            out->cells[i][1] = plan->cells[i][1];
            vs_waypoint(plan, i, out->waypoints[i]);
        }
    }
    return st;
}
