/* Bad input gives an error code, never undefined behaviour: run natively under
 * -fsanitize=address,undefined (tests/onboard). Prints one line per failed check. */
#include <stdio.h>
#include <string.h>
#include "vs_onboard.h"

static vs_work_t work;
static vs_plan_t plan;
static int failures;

#define EXPECT(expr, want)                                                              \
    do {                                                                                \
        int got_ = (expr);                                                              \
        if (got_ != (want)) {                                                           \
            printf("FAIL %s:%d: %s = %d, want %d\n", __FILE__, __LINE__, #expr, got_, want); \
            failures++;                                                                 \
        }                                                                               \
    } while (0)

static float path[2][2] = {{0.0f, 0.0f}, {6.0f, 0.0f}};

static vs_frame_t good_frame(void) {
    vs_frame_t f;
    for (int j = 0; j < VS_ZONES; j++) f.ranges[j] = 1.5f;
    f.pose.x = 0.0f; f.pose.y = 0.0f; f.pose.cos_yaw = 1.0f; f.pose.sin_yaw = 0.0f;
    f.path = (const float (*)[2])path;
    f.n_path = 2;
    f.target[0] = 3.0f; f.target[1] = 0.0f;
    return f;
}

int main(void) {
    const float nan = __builtin_nanf(""), inf = __builtin_inff();
    vs_config_t cfg = vs_default_config(VS_METRIC_W);
    vs_frame_t f = good_frame();
    EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_OK);
    /* ranges: NaN is an invalid zone (valid input), +inf no target; others are errors */
    f.ranges[2] = nan; f.ranges[3] = inf;
    EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_OK);
    const float bad_ranges[] = {-0.1f, -inf, 4.5f, 1e30f};
    for (unsigned i = 0; i < sizeof bad_ranges / sizeof *bad_ranges; i++) {
        f = good_frame(); f.ranges[5] = bad_ranges[i];
        EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_RANGE);
    }
    /* pose: not finite, not a rotation, or off any field */
    const float bad_pose[][4] = {{nan, 0, 1, 0}, {0, inf, 1, 0}, {0, 0, nan, 0}, {0, 0, 0.5f, 0.5f}, {0, 0, 1.01f, 0}, {0, 0, 0, 0},
                                 {2e5f, 0, 1, 0}, {0, -2e5f, 1, 0}};
    for (unsigned i = 0; i < sizeof bad_pose / sizeof *bad_pose; i++) {
        f = good_frame();
        f.pose.x = bad_pose[i][0]; f.pose.y = bad_pose[i][1];
        f.pose.cos_yaw = bad_pose[i][2]; f.pose.sin_yaw = bad_pose[i][3];
        EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_POSE);
    }
    /* path: zero points, too many, NULL, a point off any field; NaN points only break it */
    f = good_frame(); f.n_path = 0; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_PATH);
    f = good_frame(); f.n_path = VS_MAX_PATH_POINTS + 1; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_PATH);
    f = good_frame(); f.path = 0; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_PATH);
    f = good_frame(); path[1][0] = 3e5f; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_PATH);
    path[1][0] = nan; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_OK);
    path[1][0] = inf; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_OK);
    path[1][0] = 6.0f;
    /* a path far outside the map, and a single point: valid, nothing to draw or one cell */
    {
        static float far[2][2] = {{5e4f, 5e4f}, {-5e4f, 5e4f}};
        f = good_frame(); f.path = (const float (*)[2])far; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_OK);
        f.n_path = 1; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_OK);
    }
    /* target */
    f = good_frame(); f.target[0] = nan; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_TARGET);
    f = good_frame(); f.target[1] = -inf; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_TARGET);
    f = good_frame(); f.target[0] = 1e30f; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_TARGET);
    f = good_frame(); f.target[0] = 9e4f; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_OK);
    /* map size other than the compiled one; metric; costs */
    f = good_frame();
    cfg.map_side = 41; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_MAP_SIZE);
    cfg.map_side = 0; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_MAP_SIZE);
    cfg = vs_default_config(7); EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_ARG);
    cfg = vs_default_config(VS_METRIC_W); cfg.costs.free = nan; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_COSTS);
    cfg = vs_default_config(VS_METRIC_W); cfg.costs.free = -1.0f; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_COSTS);
    cfg = vs_default_config(VS_METRIC_W); cfg.costs.unknown = 100.0f; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_COSTS);
    cfg = vs_default_config(VS_METRIC_W); cfg.costs.safety = inf; EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_ERR_COSTS);
    cfg = vs_default_config(VS_METRIC_W);
    /* NULL pointers */
    EXPECT(vs_plan_frame(0, &cfg, &f, &plan), VS_ERR_ARG);
    EXPECT(vs_plan_frame(&work, 0, &f, &plan), VS_ERR_ARG);
    EXPECT(vs_plan_frame(&work, &cfg, 0, &plan), VS_ERR_ARG);
    EXPECT(vs_plan_frame(&work, &cfg, &f, 0), VS_ERR_ARG);
    EXPECT(vs_build_map(&f, VS_MAP_N, 0), VS_ERR_ARG);
    EXPECT(vs_waypoint(0, 0, 0), VS_ERR_ARG);
    /* search on a given map: goal outside, goal on an obstacle, a class out of range,
     * every cell an obstacle (the drone's own cell still counts as traversable) */
    memset(plan.classes, VS_FREE, sizeof plan.classes);
    EXPECT(vs_search(&work, &cfg, 40, 0, &plan), VS_ERR_TARGET);
    EXPECT(vs_search(&work, &cfg, -1, 0, &plan), VS_ERR_TARGET);
    plan.classes[5 * VS_MAP_N + 5] = VS_OBSTACLE;
    EXPECT(vs_search(&work, &cfg, 5, 5, &plan), VS_ERR_TARGET);
    plan.classes[7] = 9;
    EXPECT(vs_search(&work, &cfg, 5, 6, &plan), VS_ERR_ARG);
    memset(plan.classes, VS_OBSTACLE, sizeof plan.classes);
    EXPECT(vs_search(&work, &cfg, VS_SOURCE_ROW, VS_SOURCE_COL, &plan), VS_OK);
    EXPECT(plan.n_cells, 1);
    {
        uint8_t dst[2];
        vs_pose_t p = {0, 0, 1, 0};
        const float t[2] = {3, 0};
        EXPECT(vs_destination(plan.classes, &p, t, dst), VS_ERR_NO_CELL);
    }
    /* waypoint index */
    f = good_frame();
    EXPECT(vs_plan_frame(&work, &cfg, &f, &plan), VS_OK);
    float wp[4];
    EXPECT(vs_waypoint(&plan, -1, wp), VS_ERR_ARG);
    EXPECT(vs_waypoint(&plan, plan.n_cells, wp), VS_ERR_ARG);
    EXPECT(vs_waypoint(&plan, plan.n_cells - 1, wp), VS_OK);
    printf("%s: %d failed\n", failures ? "FAIL" : "ok", failures);
    return failures != 0;
}
