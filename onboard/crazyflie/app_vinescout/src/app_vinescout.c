/* vinescout local router as a Crazyflie app (firmware app API): at each ToF frame, read
 * zone row 4, plan from the current pose toward the next waypoint when the global path is
 * blocked, and fly the detour with the high-level commander.
 *
 * Not built in the vinescout repository (it needs the crazyflie-firmware checkout); see
 * docs/onboard.md for the build. Two things are the user's to fill in: read_tof_row()
 * (the VL53L5CX deck driver) and the global path ahead (the mission's waypoints). */
#include <math.h>
#include <stdbool.h>

#include "FreeRTOS.h"
#include "task.h"

#include "app.h"
#include "crtp_commander_high_level.h"
#include "debug.h"
#include "log.h"

#include "vs_onboard.h"

#define DEBUG_MODULE "VINESCOUT"
#define FRAME_PERIOD_MS 67   /* the ToF's 15 Hz */
#define SPEED_M_S 1.0f
#define WAYPOINT_STRIDE 5    /* send every 5th cell (0.5 m) to the commander */

static vs_work_t work;       /* ~13 KB: static, not on the task's stack */
static vs_plan_t plan;

/* Fill ranges[8] (m) with zone row 4 of the VL53L5CX, column 0 leftmost seen from behind:
 * NaN where the zone status is invalid, INFINITY where no target was detected. Return
 * false when no new frame is ready. */
static bool read_tof_row(float ranges[VS_ZONES]) {
    (void)ranges;
    return false;  /* replace with the deck driver */
}

/* The global path ahead in world coordinates (at most VS_MAX_PATH_POINTS corners) and the
 * next waypoint: from the mission the drone flies. */
static float path_ahead[VS_MAX_PATH_POINTS][2];
static int n_path_ahead;
static float next_waypoint[2];

static logVarId_t id_x, id_y, id_yaw;

static bool path_blocked(void) {
    /* the global path's cells are GLOBAL_PATH unless an obstacle or its ring covers them:
     * replan when any obstacle lies on the straight line ahead of the drone */
    for (int c = 0; c < VS_MAP_N; c++)
        if (plan.classes[VS_SOURCE_ROW * VS_MAP_N + c] == VS_OBSTACLE) return true;
    return false;
}

void appMain(void) {
    id_x = logGetVarId("stateEstimate", "x");
    id_y = logGetVarId("stateEstimate", "y");
    id_yaw = logGetVarId("stateEstimate", "yaw");  /* degrees */
    vs_config_t cfg = vs_default_config(VS_METRIC_W);
    TickType_t last = xTaskGetTickCount();
    for (;;) {
        vTaskDelayUntil(&last, M2T(FRAME_PERIOD_MS));
        vs_frame_t frame;
        if (!read_tof_row(frame.ranges) || n_path_ahead < 1) continue;
        float yaw = logGetFloat(id_yaw) * (float)M_PI / 180.0f;
        frame.pose.x = logGetFloat(id_x);
        frame.pose.y = logGetFloat(id_y);
        frame.pose.cos_yaw = cosf(yaw);
        frame.pose.sin_yaw = sinf(yaw);
        frame.path = (const float (*)[2])path_ahead;
        frame.n_path = n_path_ahead;
        frame.target[0] = next_waypoint[0];
        frame.target[1] = next_waypoint[1];
        if (vs_build_map(&frame, cfg.map_side, plan.classes) != VS_OK || !path_blocked()) continue;
        uint8_t dst[2];
        plan.pose = frame.pose;
        int st = vs_destination(plan.classes, &frame.pose, frame.target, dst);
        if (st == VS_OK) st = vs_search(&work, &cfg, dst[0], dst[1], &plan);
        if (st != VS_OK) {
            DEBUG_PRINT("plan: status %d\n", st);  /* no route or bad input: hold position */
            continue;
        }
        float prev[4], wp[4];
        vs_waypoint(&plan, 0, prev);
        for (int i = WAYPOINT_STRIDE; ; i += WAYPOINT_STRIDE) {
            if (i > plan.n_cells - 1) i = plan.n_cells - 1;
            vs_waypoint(&plan, i, wp);
            float d = sqrtf((wp[0] - prev[0]) * (wp[0] - prev[0]) + (wp[1] - prev[1]) * (wp[1] - prev[1]));
            float t = d / SPEED_M_S;
            crtpCommanderHighLevelGoTo(wp[0], wp[1], wp[2], wp[3], t, false);
            vTaskDelay(M2T((uint32_t)(t * 1000.0f)));
            prev[0] = wp[0]; prev[1] = wp[1];
            if (i == plan.n_cells - 1) break;
        }
    }
}
