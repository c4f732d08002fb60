/* The simulated arm's sensor read-out (docs/arm.md), in plain C: sensordata -> raw and normalised values.
 *
 * The same steps as the numpy read-out (curiotorch/envs/arm/readout.py: Readout.read_numpy), in the same
 * order and with numpy's semantics (np.minimum and np.maximum return their second operand on ties and
 * propagate NaN; np.remainder's sign rules), so both give the same bits; tests/test_native.py checks it
 * along a whole reconfiguring run. The one exception is the heading's arctan2: numpy has its own SIMD arctan2, which differs from libm's atan2 in
 * the last bit of ~7 % of angles; a heading is floored to whole degrees, so the two differ only when an
 * angle lies within ~1e-13 degrees of a rounding boundary.
 */
#include <math.h>
#include <stdint.h>

#include "arm_readout.h"

static double np_minimum(double a, double b) { return (a < b || isnan(a)) ? a : b; }
static double np_maximum(double a, double b) { return (a > b || isnan(a)) ? a : b; }
static float np_minimumf(float a, float b) { return (a < b || isnan(a)) ? a : b; }
static float np_maximumf(float a, float b) { return (a > b || isnan(a)) ? a : b; }

/* np.remainder(a, b) (Python's %: the sign of b; an exact 0 is +0 for b > 0) */
static double np_remainder(double a, double b) {
    double mod = fmod(a, b);
    if (mod != 0.0) {
        if ((b < 0) != (mod < 0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    return mod;
}

/* Returns 0, or 1 + the index (robot * nvalues + value) of the first non-finite value; raw/norm are then
 * unspecified. sd rows are sd_stride doubles apart, normals rows normal_stride apart. */
int64_t arm_readout(const readout_plan *p, const double *sd, int64_t sd_stride, const double *normals,
                    int64_t normal_stride, float *norm, float *raw) {
    const int64_t G = p->G, nl = p->nl, nh = p->nh, nm = p->nm, ns = p->ns, K = p->K, C = p->C;
    const int64_t nlh = nl + nh, nv = nl + nh + nm + ns;
    double *g = p->g, *v = p->vals;
    for (int64_t b = 0; b < p->B; b++) {
        const double *sdb = sd + b * sd_stride;
        for (int64_t j = 0; j < G; j++) g[j] = sdb[p->g_cols[j]];
        if (K > 0) { /* g += normals @ noise_mat */
            const double *z = normals + b * normal_stride;
            for (int64_t j = 0; j < G; j++) {
                double acc = 0.0;
                for (int64_t k = 0; k < K; k++) acc += z[k] * p->noise_mat[k * G + j];
                g[j] = g[j] + acc;
            }
        }
        for (int64_t h = 0; h < nh; h++) g[nl + h] = atan2(g[nl + h], g[nlh + h]); /* heading, rad */
        for (int64_t i = 0; i < nlh; i++) { /* affine, floor (round-to-nearest via +0.5), mod n, clip */
            double x = (p->lh_abs && p->lh_abs[i]) ? fabs(g[i]) : g[i];
            x = x * p->lh_scale[i];
            x = x + p->lh_offset[i];
            if (p->lh_floor && !(p->lh_none && p->lh_none[i])) x = floor(x);
            if (i >= nl) x = np_remainder(x, p->lh_hi[i] + 1.0); /* heading: n counts per turn */
            x = np_minimum(x, p->lh_hi[i]);
            v[i] = np_maximum(x, p->lh_lo[i]);
        }
        for (int64_t m = 0; m < nm; m++) v[nlh + m] = fabs(g[nlh + nh + m]) > p->mov_thr[m] ? 1.0 : 0.0;
        for (int64_t s = 0; s < ns; s++) v[nlh + nm + s] = p->speed_vals[s];
        for (int64_t i = 0; i < nv; i++)
            if (!isfinite(v[i])) return 1 + b * nv + i;
        float *rb = raw + b * C, *nb = norm + b * C;
        for (int64_t c = 0; c < C; c++) rb[c] = 0.0f;
        for (int64_t i = 0; i < nv; i++) rb[p->all_slots[i]] = (float)v[i];
        for (int64_t c = 0; c < C; c++) { /* (raw - lo) * (1 / span), clipped to [0, 1] */
            float x = rb[c] - p->norm_lo[c];
            x = x * p->norm_scale[c];
            if (p->norm_clip) x = np_maximumf(np_minimumf(x, 1.0f), 0.0f);
            nb[c] = x;
        }
    }
    return 0;
}
