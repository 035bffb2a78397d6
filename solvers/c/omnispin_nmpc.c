/* Real-time-iteration NMPC of the Omav: the C wrapper of the generated solver.
 * See omnispin_nmpc.h. C99, no dynamic memory, one bounded SQP step per call. */
#include "omnispin_nmpc.h"

#include <math.h>
#include <stddef.h>

#include "omav_nmpc_rti.h"

static const double omnispin_nmpc_wrench_min[OMNISPIN_NMPC_N_U] = OMNISPIN_NMPC_WRENCH_MIN;
static const double omnispin_nmpc_wrench_max[OMNISPIN_NMPC_N_U] = OMNISPIN_NMPC_WRENCH_MAX;
static const double omnispin_nmpc_hover[OMNISPIN_NMPC_N_U] = OMNISPIN_NMPC_HOVER_WRENCH;

static int all_finite(const double *x, int n) {
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) return 0;
    }
    return 1;
}

static double clip(double x, double low, double high) {
    return x < low ? low : (x > high ? high : x);
}

/* Offset of the wrench W_k in w (layout x0, W0[, m0], x1, W1[, m1], ..., xN). */
static int wrench_offset(int k) {
    return k * OMNISPIN_NMPC_N_NODE + OMNISPIN_NMPC_N_X;
}

void omnispin_nmpc_reset(omnispin_nmpc_state *state) {
    int i;
    for (i = 0; i < OMNISPIN_NMPC_N_W; ++i) {
        state->w[i] = 0.0;
        state->lam_x[i] = 0.0;
    }
    for (i = 0; i < OMNISPIN_NMPC_N_G; ++i) state->lam_g[i] = 0.0;
    for (i = 0; i < OMNISPIN_NMPC_N_U; ++i) {
        state->w[wrench_offset(0) + i] = omnispin_nmpc_hover[i];
    }
    state->warm = 0;
}

/* The cold start (generated omav_nmpc_cold_start, as the Python solver's): every node at
 * x_hat, W_k the reference's feedforward inside the box, m_k = mu(W_k); no multipliers.
 * Returns 0, or 1 if the generated function failed or gave a non-finite point. */
static int cold_start(omnispin_nmpc_state *state, omnispin_nmpc_workspace *work) {
    int i;
    for (i = 0; i < OMNISPIN_NMPC_SZ_ARG; ++i) work->arg[i] = 0;
    for (i = 0; i < OMNISPIN_NMPC_SZ_RES; ++i) work->res[i] = 0;
    work->arg[0] = work->p;
    work->res[0] = work->w_start;
    if (omav_nmpc_cold_start(work->arg, work->res, work->iw, work->w, 0) != 0 ||
        !all_finite(work->w_start, OMNISPIN_NMPC_N_W)) {
        return 1;
    }
    /* the multipliers stay: zero after a reset, the unfinished QP's after a QP failure */
    for (i = 0; i < OMNISPIN_NMPC_N_W; ++i) state->w[i] = work->w_start[i];
    state->warm = 1;
    return 0;
}

/* The fallback command: the previous W0 inside the box; then the warm start is dropped. */
static int fail(omnispin_nmpc_state *state, double *wrench, int code) {
    int i;
    double previous[OMNISPIN_NMPC_N_U];
    for (i = 0; i < OMNISPIN_NMPC_N_U; ++i) {
        double value = state->w[wrench_offset(0) + i];
        previous[i] = isfinite(value) ? value : omnispin_nmpc_hover[i];
    }
    omnispin_nmpc_reset(state);
    for (i = 0; i < OMNISPIN_NMPC_N_U; ++i) {
        wrench[i] = clip(previous[i], omnispin_nmpc_wrench_min[i], omnispin_nmpc_wrench_max[i]);
        state->w[wrench_offset(0) + i] = wrench[i];
    }
    return code;
}

/* A QP not solved: the fallback command, and the next call cold-starts the iterate but keeps
 * the unfinished QP's multipliers (when finite) as its active-set guess, so the active-set
 * search goes on across calls (with a cap below what a cold start needs, dropping them too
 * would fail every call from then on). */
static int qp_fail(omnispin_nmpc_state *state, const omnispin_nmpc_workspace *work,
                   double *wrench) {
    int i;
    int carry = all_finite(work->lam_x_out, OMNISPIN_NMPC_N_W) &&
                all_finite(work->lam_g_out, OMNISPIN_NMPC_N_G);
    fail(state, wrench, OMNISPIN_NMPC_QP_FAILURE);
    if (carry) {
        for (i = 0; i < OMNISPIN_NMPC_N_W; ++i) state->lam_x[i] = work->lam_x_out[i];
        for (i = 0; i < OMNISPIN_NMPC_N_G; ++i) state->lam_g[i] = work->lam_g_out[i];
    }
    return OMNISPIN_NMPC_QP_FAILURE;
}

int omnispin_nmpc_solve(omnispin_nmpc_state *state, omnispin_nmpc_workspace *work,
                        const double *x_hat, const double *reference, double *wrench) {
    int i, ret;
    if (wrench == NULL) return OMNISPIN_NMPC_INVALID_ARGUMENT;
    if (state == NULL) {
        for (i = 0; i < OMNISPIN_NMPC_N_U; ++i) wrench[i] = omnispin_nmpc_hover[i];
        return OMNISPIN_NMPC_INVALID_ARGUMENT;
    }
    if (work == NULL || x_hat == NULL || reference == NULL) {
        return fail(state, wrench, OMNISPIN_NMPC_INVALID_ARGUMENT);
    }
    if (!all_finite(x_hat, OMNISPIN_NMPC_N_X) ||
        !all_finite(reference, OMNISPIN_NMPC_N_P - OMNISPIN_NMPC_N_X)) {
        return fail(state, wrench, OMNISPIN_NMPC_NONFINITE_INPUT);
    }
    for (i = 0; i < OMNISPIN_NMPC_N_X; ++i) work->p[i] = x_hat[i];
    for (i = OMNISPIN_NMPC_N_X; i < OMNISPIN_NMPC_N_P; ++i) {
        work->p[i] = reference[i - OMNISPIN_NMPC_N_X];
    }
    if (!state->warm && cold_start(state, work) != 0) {
        return fail(state, wrench, OMNISPIN_NMPC_SOLVER_FAILURE);
    }
    for (i = 0; i < OMNISPIN_NMPC_SZ_ARG; ++i) work->arg[i] = 0;
    for (i = 0; i < OMNISPIN_NMPC_SZ_RES; ++i) work->res[i] = 0;
    /* the QP at the warm start: (w, p) -> (h, g, a, lba, uba, lbx, ubx, f) */
    work->arg[0] = state->w;
    work->arg[1] = work->p;
    work->res[0] = work->h;
    work->res[1] = work->g;
    work->res[2] = work->a;
    work->res[3] = work->lba;
    work->res[4] = work->uba;
    work->res[5] = work->lbx;
    work->res[6] = work->ubx;
    work->res[7] = &work->cost;
    ret = omav_nmpc_qp_data(work->arg, work->res, work->iw, work->w, 0);
    if (ret != 0) return fail(state, wrench, OMNISPIN_NMPC_SOLVER_FAILURE);
    if (!all_finite(work->h, OMNISPIN_NMPC_NNZ_H) || !all_finite(work->g, OMNISPIN_NMPC_N_W) ||
        !all_finite(work->a, OMNISPIN_NMPC_NNZ_A) || !all_finite(work->lba, OMNISPIN_NMPC_N_G)) {
        return fail(state, wrench, OMNISPIN_NMPC_NUMERICAL_FAILURE);
    }
    /* qrqp: (h, g, a, lba, uba, lbx, ubx, x0, lam_x0, lam_a0, q, p) -> (x, cost, lam_a, lam_x);
     * x0 NULL: the step starts at zero; the multipliers warm-start the active set */
    for (i = 0; i < OMNISPIN_NMPC_SZ_ARG; ++i) work->arg[i] = 0;
    for (i = 0; i < OMNISPIN_NMPC_SZ_RES; ++i) work->res[i] = 0;
    work->arg[0] = work->h;
    work->arg[1] = work->g;
    work->arg[2] = work->a;
    work->arg[3] = work->lba;
    work->arg[4] = work->uba;
    work->arg[5] = work->lbx;
    work->arg[6] = work->ubx;
    work->arg[8] = state->lam_x;
    work->arg[9] = state->lam_g;
    work->res[0] = work->dw;
    work->res[1] = &work->qp_cost;
    work->res[2] = work->lam_g_out;
    work->res[3] = work->lam_x_out;
    /* NaN until qrqp writes them (it does not if it fails before its first iteration) */
    for (i = 0; i < OMNISPIN_NMPC_N_W; ++i) work->lam_x_out[i] = NAN;
    for (i = 0; i < OMNISPIN_NMPC_N_G; ++i) work->lam_g_out[i] = NAN;
    ret = omav_nmpc_qp(work->arg, work->res, work->iw, work->w, 0);
    if (ret != 0) return qp_fail(state, work, wrench);
    if (!all_finite(work->dw, OMNISPIN_NMPC_N_W) ||
        !all_finite(work->lam_x_out, OMNISPIN_NMPC_N_W) ||
        !all_finite(work->lam_g_out, OMNISPIN_NMPC_N_G)) {
        return fail(state, wrench, OMNISPIN_NMPC_NUMERICAL_FAILURE);
    }
    for (i = 0; i < OMNISPIN_NMPC_N_W; ++i) {
        state->w[i] += work->dw[i];
        state->lam_x[i] = work->lam_x_out[i];
    }
    for (i = 0; i < OMNISPIN_NMPC_N_G; ++i) state->lam_g[i] = work->lam_g_out[i];
    for (i = 0; i < OMNISPIN_NMPC_N_U; ++i) {
        wrench[i] = clip(state->w[wrench_offset(0) + i], omnispin_nmpc_wrench_min[i],
                         omnispin_nmpc_wrench_max[i]);
    }
    return OMNISPIN_NMPC_OK;
}
