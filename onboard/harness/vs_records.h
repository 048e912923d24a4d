/* Fixed-layout test vectors and results, shared by the native library that Python calls,
 * the native sanitizer build and the emulated MCU (vinescout.onboard.vectors packs and
 * unpacks them with numpy). Every field is 4-byte aligned: no padding. */
#ifndef VS_RECORDS_H
#define VS_RECORDS_H

#include <stdint.h>
#include "vs_onboard.h"

enum { VS_REC_FRAME = 0, VS_REC_CLASSES = 1 };

typedef struct {
    uint32_t kind;                      /* VS_REC_FRAME: whole frame; VS_REC_CLASSES: search only */
    uint32_t metric;
    float costs[4];                     /* global path, free, unknown, safety */
    float altitude;
    float ranges[VS_ZONES];
    float pose[4];                      /* x, y, cos yaw, sin yaw */
    float target[2];
    int32_t n_path;
    float path[VS_MAX_PATH_POINTS][2];
    uint8_t classes[VS_CELLS];          /* VS_REC_CLASSES: the map to plan on */
    int32_t goal[2];                    /* VS_REC_CLASSES: (row, col) */
    int32_t map_side;
} vs_rec_in_t;

typedef struct {
    int32_t status;
    float cost;
    uint32_t expanded, generated, open_peak;
    int32_t n_cells;
    int32_t destination[2];
    uint32_t ticks_map, ticks_search;   /* clock ticks of the two phases (0 without a clock) */
    uint8_t classes[VS_CELLS];
    uint8_t cells[VS_MAX_PLAN][2];
    float waypoints[VS_MAX_PLAN][4];
} vs_rec_out_t;

/* Run one record; `clock` (may be NULL) returns a tick counter that counts up. */
int vs_run_record(vs_work_t *work, vs_plan_t *plan, const vs_rec_in_t *in, vs_rec_out_t *out,
                  uint32_t (*clock)(void));

/* sizeof of the records, for the Python side to check its layout. */
uint32_t vs_rec_in_size(void);
uint32_t vs_rec_out_size(void);
uint32_t vs_work_size(void);
uint32_t vs_plan_size(void);

#endif
