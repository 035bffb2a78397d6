/* Learned gain schedule of the Omav's aerial sliding: the C wrapper of the generated network
 * and filters. See omnispin_sliding.h. C99, no dynamic memory, a fixed amount of work per
 * call. */
#include "omnispin_sliding.h"

#include <math.h>
#include <stddef.h>

#include "sliding_gain_schedule.h"

static const double omnispin_sliding_params[OMNISPIN_SLIDING_N_PARAMS] =
    OMNISPIN_SLIDING_PARAMS;
static const double omnispin_sliding_initial_action[OMNISPIN_SLIDING_N_ACTION] =
    OMNISPIN_SLIDING_INITIAL_ACTION;
static const double omnispin_sliding_initial_gains[OMNISPIN_SLIDING_N_GAINS] =
    OMNISPIN_SLIDING_INITIAL_GAINS;

static int all_finite(const double *x, int n) {
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) return 0;
    }
    return 1;
}

static void clear_work(omnispin_sliding_workspace *work) {
    int i;
    for (i = 0; i < OMNISPIN_SLIDING_SZ_ARG; ++i) work->arg[i] = 0;
    for (i = 0; i < OMNISPIN_SLIDING_SZ_RES; ++i) work->res[i] = 0;
}

void omnispin_sliding_reset(omnispin_sliding_state *state) {
    int i;
    for (i = 0; i < OMNISPIN_SLIDING_N_FILTERS; ++i) state->x[i] = 0.0;
    for (i = 0; i < OMNISPIN_SLIDING_N_ACTION; ++i) {
        state->x[OMNISPIN_SLIDING_N_FILTERS + i] = omnispin_sliding_initial_action[i];
    }
}

/* The gains the state holds (generated sliding_held_gains): 0, or 1 if they are not finite. */
static int held(const omnispin_sliding_state *state, omnispin_sliding_workspace *work,
                double *gains) {
    clear_work(work);
    work->arg[0] = state->x;
    work->arg[1] = omnispin_sliding_params;
    work->res[0] = gains;
    if (sliding_held_gains(work->arg, work->res, work->iw, work->w, 0) != 0) return 1;
    return !all_finite(gains, OMNISPIN_SLIDING_N_GAINS);
}

/* Keep the state and command the gains it holds (after a reset if it is not finite or its
 * gains are not). */
static int fail(omnispin_sliding_state *state, omnispin_sliding_workspace *work,
                double *gains, int code) {
    if (!all_finite(state->x, OMNISPIN_SLIDING_N_STATE) || held(state, work, gains) != 0) {
        omnispin_sliding_reset(state);
        (void)held(state, work, gains);
    }
    return code;
}

int omnispin_sliding_step(omnispin_sliding_state *state, omnispin_sliding_workspace *work,
                          const double *measurement, double *gains) {
    int i;
    if (gains == NULL) return OMNISPIN_SLIDING_INVALID_ARGUMENT;
    if (state == NULL || work == NULL) {
        for (i = 0; i < OMNISPIN_SLIDING_N_GAINS; ++i) gains[i] = omnispin_sliding_initial_gains[i];
        return OMNISPIN_SLIDING_INVALID_ARGUMENT;
    }
    if (measurement == NULL) return fail(state, work, gains, OMNISPIN_SLIDING_INVALID_ARGUMENT);
    if (!all_finite(measurement, OMNISPIN_SLIDING_N_MEASUREMENT)) {
        return fail(state, work, gains, OMNISPIN_SLIDING_NONFINITE_INPUT);
    }
    clear_work(work);
    work->arg[0] = measurement;
    work->arg[1] = state->x;
    work->arg[2] = omnispin_sliding_params;
    work->res[0] = work->gains;
    work->res[1] = work->state_next;
    work->res[2] = work->pi;
    if (sliding_gain_schedule(work->arg, work->res, work->iw, work->w, 0) != 0) {
        return fail(state, work, gains, OMNISPIN_SLIDING_SOLVER_FAILURE);
    }
    if (!all_finite(work->gains, OMNISPIN_SLIDING_N_GAINS) ||
        !all_finite(work->state_next, OMNISPIN_SLIDING_N_STATE)) {
        return fail(state, work, gains, OMNISPIN_SLIDING_NUMERICAL_FAILURE);
    }
    for (i = 0; i < OMNISPIN_SLIDING_N_STATE; ++i) state->x[i] = work->state_next[i];
    for (i = 0; i < OMNISPIN_SLIDING_N_GAINS; ++i) gains[i] = work->gains[i];
    return OMNISPIN_SLIDING_OK;
}
