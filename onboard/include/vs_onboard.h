/* vinescout onboard local router: one ToF frame -> local map -> A* (metric W or S) ->
 * world-frame waypoints. C99, freestanding: no heap, no stdio, no libm; every buffer is a
 * compile-time size and lives in caller-owned structs. float32 arithmetic throughout,
 * except the global path's grid-line crossings (double, as in the reference). The
 * results equal vinescout's Python planner in float32 mode bit for bit (classes, path
 * cells, cost): see docs/onboard.md. Build with -ffp-contract=off (a fused multiply-add
 * rounds differently). */
#ifndef VS_ONBOARD_H
#define VS_ONBOARD_H

#include <stdint.h>

#define VS_MAP_N 40                      /* map side in cells (4 m at 0.1 m) */
#define VS_CELLS (VS_MAP_N * VS_MAP_N)
#define VS_ZONES 8                       /* zones of the ToF row */
#define VS_SOURCE_ROW (VS_MAP_N / 2)     /* the drone's cell: middle of the rear edge */
#define VS_SOURCE_COL 0
#define VS_MAX_PATH_POINTS 32            /* points of the global path ahead */
#define VS_MAX_PLAN 256                  /* cells of one plan */
#ifndef VS_OPEN_CAP
#define VS_OPEN_CAP 800                  /* open-list entries (superseded ones included) */
#endif
#ifndef VS_HEAP_D
#define VS_HEAP_D 2                      /* children per open-list heap node */
#endif
#define VS_YAW_LOOKAHEAD 5               /* yaw toward the path point this many ahead */
#define VS_MAX_COORD 1.0e5f              /* |world coordinate| accepted (m) */
#define VS_MAX_COST 1.0e6f               /* class cost accepted */

enum vs_status {
    VS_OK = 0,
    VS_NO_ROUTE = 1,        /* valid input, no route in the local map (not an error) */
    VS_ERR_ARG = -1,        /* NULL pointer or unknown metric */
    VS_ERR_MAP_SIZE = -2,   /* map side other than VS_MAP_N */
    VS_ERR_RANGE = -3,      /* a range that is not NaN, +inf or in [0, max range] */
    VS_ERR_POSE = -4,       /* non-finite pose, |cos^2 + sin^2 - 1| > 1e-3, or too far */
    VS_ERR_PATH = -5,       /* no path points, more than VS_MAX_PATH_POINTS, or too far */
    VS_ERR_TARGET = -6,     /* non-finite or too far target; goal cell on an obstacle */
    VS_ERR_COSTS = -7,      /* costs negative, non-finite, > VS_MAX_COST or out of order */
    VS_ERR_OPEN_FULL = -8,  /* more than VS_OPEN_CAP open-list entries */
    VS_ERR_PLAN_LONG = -9,  /* a route of more than VS_MAX_PLAN cells */
    VS_ERR_NO_CELL = -10    /* every cell of the map is an obstacle */
};

enum vs_metric { VS_METRIC_W = 0, VS_METRIC_S = 1 };

/* Cell classes (paper Table 2), cheapest first: the values of vinescout.grid.CellClass. */
enum vs_class { VS_GLOBAL_PATH = 0, VS_FREE = 1, VS_UNKNOWN = 2, VS_SAFETY = 3, VS_OBSTACLE = 4 };

/* World pose: position (m) and the yaw's cosine and sine (the caller computes them once:
 * the planner then needs no libm and its result does not depend on one). */
typedef struct { float x, y, cos_yaw, sin_yaw; } vs_pose_t;

/* Entry cost per class for metric W (obstacles are always impassable). */
typedef struct { float global_path, free, unknown, safety; } vs_costs_t;

typedef struct {
    int map_side;        /* must be VS_MAP_N: guards against a mismatched build */
    int metric;          /* VS_METRIC_W or VS_METRIC_S */
    vs_costs_t costs;    /* W's class costs; S ignores them */
    float altitude;      /* z of the waypoints (m) */
} vs_config_t;

typedef struct {
    float ranges[VS_ZONES];  /* slant ranges of ToF row 4 (m), column 0 leftmost;
                                NaN: invalid zone (unknown), +inf: no target in range */
    vs_pose_t pose;
    const float (*path)[2];  /* the global path ahead, world (x, y); NaN points break it */
    int n_path;              /* 1 .. VS_MAX_PATH_POINTS */
    float target[2];         /* the next waypoint, world (x, y) */
} vs_frame_t;

/* One plan. cells[i] = (row, col) from the drone's cell to the destination. */
typedef struct {
    uint8_t classes[VS_CELLS];        /* classes[row * VS_MAP_N + col], enum vs_class */
    uint8_t cells[VS_MAX_PLAN][2];
    uint8_t source[2], destination[2];
    int32_t n_cells;
    float cost;
    uint32_t expanded, generated;     /* nodes closed (goal included) / ever opened */
    uint32_t open_peak;               /* largest open list seen */
    vs_pose_t pose;
    float altitude;
} vs_plan_t;

/* Search workspace (caller-owned so that the planner is reentrant). */
typedef struct {
    float g[VS_CELLS];                /* cost so far; -inf once closed */
    uint8_t parent[VS_CELLS];         /* move (0..7) that reached the cell */
    float of[VS_OPEN_CAP];            /* open list: a heap of (f, cell) */
    uint16_t on[VS_OPEN_CAP];
} vs_work_t;

/* The paper's Table 2 costs (0, 25, 50, 75) and a config for `metric`. */
vs_config_t vs_default_config(int metric);

/* The local map of one frame into classes[]. */
int vs_build_map(const vs_frame_t *frame, int map_side, uint8_t classes[VS_CELLS]);

/* Destination cell for a world target: its own cell inside the map, else the last point
 * of the segment drone -> target inside it; if that is an obstacle or safety cell, the
 * nearest (Euclidean) cell that is neither, else the nearest non-obstacle cell; ties go
 * to the first in row-major order. */
int vs_destination(const uint8_t classes[VS_CELLS], const vs_pose_t *pose, const float target[2],
                   uint8_t out[2]);

/* A* from the drone's cell to (goal_row, goal_col) on plan->classes (which must be
 * filled); the drone's own cell counts as traversable. VS_OK or VS_NO_ROUTE, or an error. */
int vs_search(vs_work_t *work, const vs_config_t *config, int goal_row, int goal_col, vs_plan_t *plan);

/* The whole frame: vs_build_map, vs_destination, vs_search. */
int vs_plan_frame(vs_work_t *work, const vs_config_t *config, const vs_frame_t *frame, vs_plan_t *plan);

/* Waypoint i (0 .. n_cells-1) of a plan: world x, y, z and yaw (rad) toward the cell
 * VS_YAW_LOOKAHEAD ahead (the last keeps the one before; a one-cell plan keeps the
 * drone's yaw). The first waypoint is the drone's position. */
int vs_waypoint(const vs_plan_t *plan, int i, float out[4]);

/* atan2 without libm (|error| < 2e-7 rad), for the waypoints' yaw. */
float vs_atan2f(float y, float x);

#endif
