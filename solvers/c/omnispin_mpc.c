/* Thrust-constrained linear MPC of the Monospinner: the projected fast gradient method in C.
 * See omnispin_mpc.h. C99, no dynamic memory, a fixed number of iterations per call.
 *
 * The iterations are those of omnispin.solvers.monospinner_mpc.fast_gradient_function (the
 * SX graph of the compiled batch), written as a loop: CasADi's generated code of that graph is
 * unrolled, one instruction per operation (19,135 for 20 iterations with 20 inputs),
 * and its loop construct (mapaccum) would copy the QP data once per iteration into work
 * memory. The tests check this loop against the SX graph. */
#include "omnispin_mpc.h"

#include <math.h>
#include <stddef.h>

#define N OMNISPIN_MPC_N_HORIZON

/* M = I - H/L (N x N) and G = F/L (N x n), column-major; the momentum beta. */
static const double omnispin_mpc_M[N * N] = OMNISPIN_MPC_M;
static const double omnispin_mpc_G[N * OMNISPIN_MPC_N_X] = OMNISPIN_MPC_G;

static int all_finite(const double *x, int n) {
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) return 0;
    }
    return 1;
}

static double clip(double x) {
    return x < OMNISPIN_MPC_U_MIN ? OMNISPIN_MPC_U_MIN
                                  : (x > OMNISPIN_MPC_U_MAX ? OMNISPIN_MPC_U_MAX : x);
}

void omnispin_mpc_reset(omnispin_mpc_state *state) {
    int i;
    for (i = 0; i < N; ++i) state->U[i] = 0.0;
}

/* The fallback command: the previous first input inside the bounds; the warm start is reset. */
static int fail(omnispin_mpc_state *state, double *u, int code) {
    double previous = isfinite(state->U[0]) ? clip(state->U[0]) : 0.0;
    omnispin_mpc_reset(state);
    *u = previous;
    return code;
}

int omnispin_mpc_step(omnispin_mpc_state *state, omnispin_mpc_workspace *work,
                      const double *estimate, const double *reference, double *u) {
    int i, j, it;
    if (u == NULL) return OMNISPIN_MPC_INVALID_ARGUMENT;
    if (state == NULL) {
        *u = 0.0;
        return OMNISPIN_MPC_INVALID_ARGUMENT;
    }
    if (work == NULL || estimate == NULL || reference == NULL) {
        return fail(state, u, OMNISPIN_MPC_INVALID_ARGUMENT);
    }
    if (!all_finite(estimate, OMNISPIN_MPC_N_X) || !all_finite(reference, OMNISPIN_MPC_N_X)) {
        return fail(state, u, OMNISPIN_MPC_NONFINITE_INPUT);
    }
    /* g = G x0 with x0 = estimate - reference */
    for (i = 0; i < N; ++i) work->g[i] = 0.0;
    for (j = 0; j < OMNISPIN_MPC_N_X; ++j) {
        double x0 = estimate[j] - reference[j];
        for (i = 0; i < N; ++i) work->g[i] += omnispin_mpc_G[i + j * N] * x0;
    }
    /* z_0 = y_0 = clip(warm start): the previous solution, shifted by one input when each
       input is held for one control period */
    for (i = 0; i < N; ++i) {
        int source = OMNISPIN_MPC_SHIFT ? (i + 1 < N ? i + 1 : N - 1) : i;
        work->z[i] = clip(state->U[source]);
        work->y[i] = work->z[i];
    }
    /* z_{k+1} = clip(M y_k - g), y_{k+1} = z_{k+1} + beta (z_{k+1} - z_k) */
    for (it = 0; it < OMNISPIN_MPC_ITERATIONS; ++it) {
        for (i = 0; i < N; ++i) work->z_next[i] = 0.0;
        for (j = 0; j < N; ++j) {
            for (i = 0; i < N; ++i) work->z_next[i] += omnispin_mpc_M[i + j * N] * work->y[j];
        }
        for (i = 0; i < N; ++i) {
            double next = clip(work->z_next[i] - work->g[i]);
            work->y[i] = next + OMNISPIN_MPC_BETA * (next - work->z[i]);
            work->z[i] = next;
        }
    }
    if (!all_finite(work->z, N)) return fail(state, u, OMNISPIN_MPC_NUMERICAL_FAILURE);
    for (i = 0; i < N; ++i) state->U[i] = work->z[i];
    *u = state->U[0];
    return OMNISPIN_MPC_OK;
}
