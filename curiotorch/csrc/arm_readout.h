/* The arm's read-out plan and function (csrc/arm_readout.c), shared with the fused loop (csrc/arm_loop.c).
 * The layout is mirrored by curiotorch/envs/arm/readout.py's CPlan. */
#ifndef CURIOTORCH_ARM_READOUT_H
#define CURIOTORCH_ARM_READOUT_H
#include <stdint.h>

typedef struct readout_plan {
    int64_t B, C;             /* robots; label slots */
    int64_t G, nl, nh, nm, ns; /* gathered columns [linear | heading x | heading y | moving]; values per kind */
    int64_t K;                /* noise sources (0: noiseless) */
    const int64_t *g_cols;    /* [G] sensordata columns */
    const double *noise_mat;  /* [K, G] std of source k on column j, else 0 */
    const double *lh_scale, *lh_offset, *lh_lo, *lh_hi; /* [nl + nh] */
    const uint8_t *lh_none;   /* [nl + nh] not floored, or NULL (all floored) */
    const double *mov_thr;    /* [nm] rad/s */
    const double *speed_vals; /* [ns] */
    const int64_t *all_slots; /* [nl + nh + nm + ns] slot of each value */
    const float *norm_lo, *norm_scale; /* [C] float32 */
    double *g;                /* scratch [G] */
    double *vals;             /* scratch [nl + nh + nm + ns] */
    int32_t lh_floor, norm_clip;
    const uint8_t *lh_abs;    /* [nl + nh] the value's magnitude (a strain), or NULL (none) */
} readout_plan;

int64_t arm_readout(const readout_plan *p, const double *sd, int64_t sd_stride, const double *normals,
                    int64_t normal_stride, float *norm, float *raw);

#endif
