/* One step of the curious agent (paper §2.2, Figure 2) for B robots, in plain C.
 *
 * This is the "native" backend of curiotorch.agent.CuriousAgent: the same equations as the torch modules
 * (perception.py, curiosity.py, learning.py, activation.py), in the same order, on the same state tensors
 * (the agent's torch buffers, written in place), float32 like the agent's default dtype. The torch modules
 * stay the reference: tests/test_native.py checks that both give the same bits on every output, step
 * by step, for both derivatives and every activation. At B = 1 the
 * torch path spends ~130 µs in ~74 dispatched tensor ops on a few dozen numbers; this takes ~2 µs.
 *
 * Built by curiotorch/native.py with the system C compiler (-O2 -ffp-contract=off: every product and sum
 * rounded on its own, as written). Where the torch modules use curiotorch/portable.py (exp, sigmoid, the
 * float64 multiply-add), this uses its C twin portable.h, the same operations in the same order, so both
 * backends give the same bits on every CPU. Robots are independent: robot b's numbers depend only on
 * robot b's state, so a batch gives exactly what the same robots give one by one.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "portable.h"
#include "splitmix.h"
#include "unit_range.h"

enum { LINEAR = 0, SIGMOID = 1, TANH = 2 };
/* motivations (motivation.py): the Wundt curve, scaled novelty, none, learning progress */
enum { WUNDT = 0, NOVELTY = 1, NONE = 2, PROGRESS = 3 };

typedef struct {
    int64_t B, C, MA;        /* robots; env label slots; env action slots */
    int64_t L, M, K;         /* the agent's labels, actions (vocabulary order) and SOM neurons */
    const int64_t *lgather;  /* [L] vocabulary label -> env slot (>= C: no slot, counts as absent) */
    const int64_t *agather;  /* [M] vocabulary action -> env slot (>= MA: no slot, unavailable) */
    float *prev;             /* [B, L] S(t-1), masked (perception) */
    uint8_t *prev_present;   /* [B, L] labels present at t-1 */
    int64_t *prev_action;    /* [B] a(t-1) in vocabulary order, -1: none */
    float *som_w;            /* [B, K, L] SOM weights */
    float *som_n;            /* [B, K] habituating efficacies N_i */
    const float *rate;       /* [K, K] lr * h(c, i) */
    const float *recovery;   /* [K, K] (beta*N0 - S(c, i)) / tau */
    const uint64_t *keys;    /* [B] SplitMix64 stream keys (activation.py) */
    float *qw;               /* [B, L, M] perceptron weights */
    float *last;             /* [B, M] in_a(S(t-1)) under the current weights */
    float *scratch;          /* [5 * max(L, M)] floats */
    float *err_fast;         /* [B] PROGRESS: fast average of the quantisation error (else unused) */
    float *err_slow;         /* [B] PROGRESS: slow average */
    uint8_t *err_started;    /* [B] PROGRESS: the averages hold a first error */
    double epsilon;
    float decay;             /* 1 - beta/tau */
    float alpha, gamma, tolerance;
    float wundt_slope[2], wundt_offset[2], wundt_height[2];
    float scale;             /* NOVELTY, PROGRESS: reward scale */
    float rate_fast, rate_slow; /* PROGRESS: the averages' rates */
    int32_t activation, stepwise, motivation;
} agent_ctx;

/* Layout version of agent_ctx: native.py's AgentCtx mirrors it and checks size and version before use. */
#define AGENT_CTX_VERSION 3
int64_t agent_ctx_size(void) { return (int64_t)sizeof(agent_ctx); }
int64_t agent_ctx_version(void) { return AGENT_CTX_VERSION; }

static const uint64_t DRAWS_PER_STEP = 1ull << 20;

/* Draw j of step t of a stream (rng.py: CounterRNG): U(t * DRAWS_PER_STEP + j), splitmix.h. */
static double uniform(uint64_t key, int64_t t, int64_t j) {
    return splitmix64_uniform(key, (uint64_t)t * DRAWS_PER_STEP + (uint64_t)j);
}

static float sigmoidf(float x) { return portable_sigmoidf(x); } /* learning.py: portable.sigmoid */

/* Output activation g (learning.py: activate). */
static float activate(float x, int kind) {
    if (kind == SIGMOID) return sigmoidf(x);
    if (kind == TANH) return portable_tanhf(x); /* learning.py: portable.tanh */
    return 0.5f + 0.5f * x; /* (in + 1) / 2 */
}

/* Analytic g' (learning.py: activate_derivative). */
static float derivative(float x, int kind) {
    if (kind == SIGMOID) {
        float s = sigmoidf(x);
        return s * (1.0f - s);
    }
    if (kind == TANH) {
        float th = portable_tanhf(x);
        return 1.0f - th * th;
    }
    return 0.5f;
}

/* in_a = sum_n s_n w_na for every action (learning.py: net_input). */
static void net_input(const float *s, const float *w, int64_t L, int64_t M, float *out) {
    for (int64_t a = 0; a < M; a++) out[a] = 0.0f;
    for (int64_t n = 0; n < L; n++) {
        const float sn = s[n];
        const float *row = w + n * M;
        for (int64_t a = 0; a < M; a++) out[a] = out[a] + sn * row[a];
    }
}

/* 1 + the index of the first non-finite value of x[0..n), or 0 when all are finite. */
int64_t first_nonfinite(const float *x, int64_t n) {
    for (int64_t i = 0; i < n; i++)
        if (!isfinite(x[i])) return 1 + i;
    return 0;
}

/* Returns 0, or 1 + the flat index (robot * C + slot) of the first non-finite value (nothing changed then).
 * out_f: [3, B] novelty, reward, TD error; out_q: [B, MA] Q per env action slot (NaN where unavailable);
 * out_i: [2, B] action (env slot, -1: none), SOM winner. */
int64_t agent_step(const agent_ctx *c, const float *values, const uint8_t *present, const uint8_t *available,
                   int64_t t, float *out_f, float *out_q, int64_t *out_i) {
    const int64_t B = c->B, C = c->C, MA = c->MA, L = c->L, M = c->M, K = c->K;
    const int64_t bad = first_nonfinite(values, B * C);
    if (bad) return bad;
    const int kind = c->activation;
    const float nan = NAN;
    const int64_t width = L > M ? L : M; /* of each scratch row */
    float *s = c->scratch, *e = s + width, *in_next = e + width, *qm_buf = in_next + width, *q = qm_buf + width;
    uint8_t m[L > 0 ? L : 1], avail[M > 0 ? M : 1];

    for (int64_t b = 0; b < B; b++) {
        const float *vb = values + b * C;
        const uint8_t *pb = present + b * C, *ab = available + b * MA;
        float *prev = c->prev + b * L, *w = c->som_w + b * K * L, *n = c->som_n + b * K;
        float *qw = c->qw + b * L * M, *last = c->last + b * M;
        uint8_t *pp = c->prev_present + b * L;

        /* S(t) in vocabulary order, masked by presence */
        for (int64_t i = 0; i < L; i++) {
            const int64_t slot = c->lgather[i];
            m[i] = slot < C ? pb[slot] : 0;
            s[i] = (slot < C ? vb[slot] : 0.0f) * (float)m[i];
        }
        for (int64_t a = 0; a < M; a++) {
            const int64_t slot = c->agather[a];
            avail[a] = slot < MA ? ab[slot] : 0;
        }

        /* Perception (§2.2): E(t) = S(t) - S(t-1) over labels present at both */
        for (int64_t i = 0; i < L; i++) e[i] = (s[i] - prev[i]) * (float)(pp[i] & m[i]);

        /* Curiosity (§2.2): winner c = argmin_i ||E - w_i||^2 (lowest index on ties), novelty N_c before
         * habituation; tau dN/dt = beta[N0 - N] - S; w_i += lr h(c, i) (E - w_i) */
        int64_t winner = 0;
        float best_d2 = INFINITY;
        for (int64_t k = 0; k < K; k++) {
            double acc = 0.0; /* squares summed in label order in double, rounded once (curiosity.py) */
            const float *wk = w + k * L;
            for (int64_t i = 0; i < L; i++) {
                const float d = e[i] - wk[i];
                acc += (double)(d * d);
            }
            const float d2 = (float)acc;
            if (d2 < best_d2 || k == 0) best_d2 = d2, winner = k;
        }
        const float novelty = n[winner];
        const float *rec = c->recovery + winner * K, *rate = c->rate + winner * K;
        for (int64_t k = 0; k < K; k++) {
            n[k] = n[k] * c->decay + rec[k];
            float *wk = w + k * L;
            for (int64_t i = 0; i < L; i++) wk[i] = portable_mul_addf(rate[k], e[i] - wk[i], wk[i]); /* mul_add */
        }
        /* Motivation (§2.2, motivation.py): R(t) from N(t) and the quantisation error e(t) = best_d2 */
        float reward = 0.0f; /* NONE */
        if (c->motivation == WUNDT) /* R = F+max sig(rho+(sN - F+min)) - F-max sig(rho-(sN - F-min)) */
            reward = sigmoidf(portable_mul_addf(novelty, c->wundt_slope[0], c->wundt_offset[0])) * c->wundt_height[0] +
                     sigmoidf(portable_mul_addf(novelty, c->wundt_slope[1], c->wundt_offset[1])) * c->wundt_height[1];
        else if (c->motivation == NOVELTY) /* R = scale N */
            reward = novelty * c->scale;
        else if (c->motivation == PROGRESS) { /* R = scale (e_slow - e_fast), both averages start at e */
            float fast = best_d2, slow = best_d2;
            if (c->err_started[b]) {
                fast = c->err_fast[b] + c->rate_fast * (best_d2 - c->err_fast[b]);
                slow = c->err_slow[b] + c->rate_slow * (best_d2 - c->err_slow[b]);
            }
            c->err_fast[b] = fast, c->err_slow[b] = slow, c->err_started[b] = 1;
            reward = c->scale * (slow - fast);
        }

        /* Learning (§2.2): Q-update of a(t-1) taken in S(t-1), with R(t) and S(t) */
        float td_out = nan;
        net_input(s, qw, L, M, in_next);
        if (t > 0) {
            const int64_t taken = c->prev_action[b];
            float best = -INFINITY;
            for (int64_t a = 0; a < M; a++) {
                const float qa = activate(in_next[a], kind) + (avail[a] ? 0.0f : -INFINITY);
                if (qa > best) best = qa;
            }
            if (best == -INFINITY) best = 0.0f; /* no action available at S(t): max over nothing is 0 */
            const float target = portable_mul_addf(best, c->gamma, reward); /* T = R + gamma max_a' Q(S', a') */
            float td_taken = 0.0f;
            if (taken >= 0 && taken < M) {
                const float in_prev = last[taken], q_prev = activate(in_prev, kind);
                const float x = target - q_prev; /* X = T - Q(S, a) */
                float slope;
                const float delta = in_next[taken] - in_prev;
                if (c->stepwise && fabsf(delta) >= c->tolerance) /* the paper's stepwise g' */
                    slope = (activate(in_next[taken], kind) - q_prev) / delta;
                else
                    slope = derivative(in_prev, kind);
                const float step = x * slope * c->alpha;
                for (int64_t i = 0; i < L; i++) qw[i * M + taken] = qw[i * M + taken] + prev[i] * step;
                td_taken = x;
            }
            td_out = taken >= 0 ? td_taken : nan;
            net_input(s, qw, L, M, in_next); /* in(S(t)) after the update */
        }
        for (int64_t a = 0; a < M; a++) {
            last[a] = in_next[a];
            q[a] = activate(in_next[a], kind);
        }

        /* Activation (§2.2): epsilon-greedy among the available actions, ties broken by random keys */
        int64_t action = -1;
        if (M > 0) {
            const uint64_t key = c->keys[b];
            float mx = -INFINITY;
            for (int64_t a = 0; a < M; a++) {
                const float qm = q[a] + (avail[a] ? 0.0f : -INFINITY);
                qm_buf[a] = qm;
                if (qm > mx) mx = qm;
            }
            const int explore = uniform(key, t, 0) < c->epsilon;
            double best_key = -1.0;
            for (int64_t a = 0; a < M; a++) {
                if (!avail[a] || !(explore || qm_buf[a] == mx)) continue;
                const double k = uniform(key, t, 1 + a);
                if (k > best_key) best_key = k, action = a;
            }
        }
        c->prev_action[b] = action;

        /* outputs in the env's slot order */
        out_f[b] = novelty;
        out_f[B + b] = reward;
        out_f[2 * B + b] = td_out;
        float *qb = out_q + b * MA;
        for (int64_t j = 0; j < MA; j++) qb[j] = nan;
        for (int64_t a = 0; a < M; a++) {
            const int64_t slot = c->agather[a];
            if (slot < MA && ab[slot]) qb[slot] = q[a];
        }
        out_i[b] = action >= 0 ? c->agather[action] : -1;
        out_i[B + b] = winner;

        /* remember S(t) */
        memcpy(prev, s, (size_t)L * sizeof(float));
        memcpy(pp, m, (size_t)L);
    }
    return 0;
}

/* 1 + the index of the first value of x[0..n) outside [0, 1] (NaN included), or 0: the guard's fast check
 * (curiotorch/guard.py). */
int64_t first_outside_unit(const float *x, int64_t n) { return first_outside_unit_of(x, n); }

/* portable.h over arrays, for tests/test_portable.py (which compares them with curiotorch/portable.py).
 * kind 0: y = expf(x), 1: y = sigmoidf(x), 2: y = mul_addf(x, b, c), 3: y = tanhf(x); x, b, c, y: n floats. */
void portable_f32(int32_t kind, const float *x, const float *b, const float *c, float *y, int64_t n) {
    for (int64_t i = 0; i < n; i++)
        y[i] = kind == 0   ? portable_expf(x[i])
               : kind == 1 ? portable_sigmoidf(x[i])
               : kind == 2 ? portable_mul_addf(x[i], b[i], c[i])
                           : portable_tanhf(x[i]);
}

/* portable_exp over n doubles, for tests/test_portable.py. */
void portable_f64(const double *x, double *y, int64_t n) {
    for (int64_t i = 0; i < n; i++) y[i] = portable_exp(x[i]);
}
