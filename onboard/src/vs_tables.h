/* Constant tables of the local map geometry (flash), generated into vs_tables.c. */
#ifndef VS_TABLES_H
#define VS_TABLES_H

#include <stdint.h>

extern const float vs_cell_m, vs_origin_x, vs_origin_y;
extern const float vs_cos_el, vs_far_reach, vs_max_range;
extern const float vs_near_limit, vs_near_accuracy, vs_far_accuracy_rel, vs_band_scale;
/* Per zone j, entries [ptr[j], ptr[j+1]): cells the wedge touches, sorted by dmin, with
 * the distance interval [dmin, dmax] of the cell's part inside the wedge (m). */
extern const uint16_t vs_obst_ptr[9], vs_obst_cell[];
extern const float vs_obst_dmin[], vs_obst_dmax[];
/* Per zone j: cells whose centre lies in the wedge, sorted by centre distance (m). */
extern const uint16_t vs_free_ptr[9], vs_free_cell[];
extern const float vs_free_dist[];

#endif
