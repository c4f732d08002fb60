/* One simulated arm and its agent stepped together in C: the collector's B = 1 hot loop (docs/arm.md,
 * "The fused loop").
 *
 * Each step does, in the order of the Python loop it replaces (curiotorch/collector.py with
 * ArmEnv._step_shared and AgentCore.step_into), on the same buffers and with the same functions:
 *   the guard's check that S(t) lies in [0, 1]    (curiotorch/guard.py; csrc/unit_range.h)
 *   the agent's step on S(t)                       (csrc/agent_step.c's agent_step, through its address)
 *   the action's motor command                     (ArmEnv._command)
 *   one control period of physics                  (Stepper._advance_one: substeps mj_step calls, the
 *                                                   sensors off but in the last, the warm start zeroed)
 *   the read-out of S(t + 1)                       (csrc/arm_readout.c, compiled into this library)
 * so the numbers are the Python loop's, bit for bit (tests/test_fused_loop.py). The loop stops, and says
 * why, where the Python loop would do something else: a sensation outside [0, 1] (the guard repairs it), an
 * agent step that refuses its input, an action the env refuses, a read-out with a non-finite value; the
 * caller then takes that step through the Python path. The caller also stops it before a step that
 * reconfigures the robot (the schedule's change steps).
 *
 * MuJoCo's functions come as addresses from the library the mujoco package loaded (no link flags); only
 * the model and data struct layouts come from its headers, which are part of this library's cache key.
 */
#include <stdint.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "arm_readout.h"
#include "unit_range.h"

typedef int64_t (*agent_step_fn)(const void *ctx, const float *values, const uint8_t *present,
                                 const uint8_t *available, int64_t t, float *out_f, float *out_q,
                                 int64_t *out_i);
typedef void (*mj_step_fn)(const mjModel *m, mjData *d);

#define ARM_LOOP_VERSION 1

typedef struct {
    /* the agent: its step function and ctx, the env's (constant) presence and action mask, its rows */
    agent_step_fn agent_step;
    const void *agent_ctx;
    const uint8_t *present, *available; /* [C], [MA] */
    int64_t C, MA, t0;                  /* label slots, action slots, the agent's t at step 0 */
    float *out_f, *out_q;               /* the first row's outputs (OutputRows: f [3, 1], q [1, MA]) */
    int64_t *out_i;                     /* [2, 1]: action (env slot), winner */
    int64_t f_row, q_row, i_row;        /* the rows' strides, in elements */
    /* the env: physics */
    mj_step_fn mj_step;
    const mjModel *model;
    mjData *data;
    int64_t substeps;
    int32_t loud, quiet;                /* disableflags of the last substep, added bits before it */
    /* the env: commands */
    double *cmd;                        /* [motors] held motor commands (Stepper.cmd[0]) */
    const int64_t *act_motor;           /* [MA] motor of each action slot */
    const double *act_cmd;              /* [MA] its command */
    const double *cmd_to_ctrl;          /* [motors, nu] */
    int64_t motors, any_action;
    /* the env: read-out */
    const readout_plan *plan;           /* the read-out's plan (csrc/arm_readout.h) */
    const double *normals;              /* nk normals per step, step s at normals + s * nk */
    int64_t nk;
    float *sens, *raw;                  /* [n + 1, C]: row 0 holds S(t); step s writes row s + 1 */
} arm_loop;

int64_t arm_loop_size(void) { return (int64_t)sizeof(arm_loop); }
int64_t arm_loop_version(void) { return ARM_LOOP_VERSION; }

enum { DONE = 0, OUTSIDE_UNIT = 1, AGENT_REFUSED = 2, BAD_ACTION = 3, BAD_READOUT = 4 };

/* Runs up to n steps. Returns the status (the enum above); *done is the number of steps completed, and the
 * status concerns step *done: OUTSIDE_UNIT and AGENT_REFUSED before anything of it ran, BAD_ACTION after its
 * agent step (its action in out_i's row), BAD_READOUT after its physics (its read-out not written). */
int64_t arm_loop_run(const arm_loop *c, int64_t n, int64_t *done) {
    const mjModel *m = c->model;
    mjData *d = c->data;
    int *flags = (int *)&m->opt.disableflags; /* as Stepper._advance_one sets it through the bindings */
    const int64_t C = c->C, nu = m->nu, nv = m->nv;
    int64_t status = DONE, s = 0;
    for (; s < n; s++) {
        const float *values = c->sens + s * C;
        if (first_outside_unit_of(values, C)) { status = OUTSIDE_UNIT; break; }
        float *f = c->out_f + s * c->f_row, *q = c->out_q + s * c->q_row;
        int64_t *i = c->out_i + s * c->i_row;
        if (c->agent_step(c->agent_ctx, values, c->present, c->available, c->t0 + s, f, q, i)) {
            status = AGENT_REFUSED;
            break;
        }
        const int64_t a = i[0];
        if (0 <= a && a < c->MA && c->available[a]) {
            c->cmd[c->act_motor[a]] = c->act_cmd[a];
        } else if (!(a == -1 && !c->any_action)) { /* NO_ACTION with no motor attached: no command */
            status = BAD_ACTION;
            break;
        }
        for (int64_t u = 0; u < nu; u++) { /* ctrl = cmd @ cmd_to_ctrl (one motor per actuator) */
            double acc = 0.0;
            for (int64_t k = 0; k < c->motors; k++) acc += c->cmd[k] * c->cmd_to_ctrl[k * nu + u];
            d->ctrl[u] = acc;
        }
        memset(d->qacc_warmstart, 0, (size_t)nv * sizeof(mjtNum));
        if (c->substeps > 1) {
            *flags = c->loud | c->quiet;
            for (int64_t k = 0; k < c->substeps - 1; k++) c->mj_step(m, d);
            *flags = c->loud;
        }
        c->mj_step(m, d);
        if (arm_readout(c->plan, d->sensordata, m->nsensordata, c->normals + s * c->nk, c->nk,
                        c->sens + (s + 1) * C, c->raw + (s + 1) * C)) {
            status = BAD_READOUT;
            break;
        }
    }
    *done = s;
    return status;
}
