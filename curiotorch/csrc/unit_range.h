/* The sensation guard's fast check (curiotorch/guard.py), shared by the agent's kernel (csrc/agent_step.c,
 * which exports it as first_outside_unit) and the arm's fused loop (csrc/arm_loop.c). */
#ifndef CURIOTORCH_UNIT_RANGE_H
#define CURIOTORCH_UNIT_RANGE_H
#include <stdint.h>

/* 1 + the index of the first value of x[0..n) outside [0, 1] (NaN included), or 0. */
static inline int64_t first_outside_unit_of(const float *x, int64_t n) {
    for (int64_t i = 0; i < n; i++)
        if (!(x[i] >= 0.0f && x[i] <= 1.0f)) return 1 + i;
    return 0;
}

#endif
