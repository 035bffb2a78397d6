/* The Omav's wrench observer: the C wrapper of the generated extended Kalman filter. See
 * omnispin_observer.h. C99, no dynamic memory, a fixed amount of work per call. */
#include "omnispin_observer.h"

#include <math.h>
#include <stddef.h>

#include "omav_wrench_observer.h"

static const double omnispin_observer_params[OMNISPIN_OBSERVER_N_PARAMS] =
    OMNISPIN_OBSERVER_PARAMS;
/* the time input of the generated block, which the observer does not use */
static const double omnispin_observer_time = 0.0;

static int all_finite(const double *x, int n) {
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) return 0;
    }
    return 1;
}

/* OMNISPIN_OBSERVER_NONFINITE_INPUT for NaN/Inf, OMNISPIN_OBSERVER_OUT_OF_RANGE for an entry
 * above the input limit in magnitude, else OMNISPIN_OBSERVER_OK. */
static int input_status(const double *x, int n) {
    int i, status = OMNISPIN_OBSERVER_OK;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) return OMNISPIN_OBSERVER_NONFINITE_INPUT;
        if (fabs(x[i]) > OMNISPIN_OBSERVER_INPUT_LIMIT) status = OMNISPIN_OBSERVER_OUT_OF_RANGE;
    }
    return status;
}

void omnispin_observer_reset(omnispin_observer_state *state) {
    int i;
    for (i = 0; i < OMNISPIN_OBSERVER_N_STATE; ++i) state->x[i] = 0.0;
}

/* Restart the filter (as the generated block does on a non-finite result) and pass W_des
 * through, or hold the command sent last if W_des is not finite. */
static int restart(omnispin_observer_state *state, const double *wrench_des, double *wrench_out,
                   int code) {
    int i;
    const int pass = wrench_des != NULL && all_finite(wrench_des, OMNISPIN_OBSERVER_WRENCH);
    if (!all_finite(state->x + OMNISPIN_OBSERVER_W_PREV, OMNISPIN_OBSERVER_WRENCH)) {
        omnispin_observer_reset(state);
    }
    for (i = 0; i < OMNISPIN_OBSERVER_WRENCH; ++i) {
        wrench_out[i] = pass ? wrench_des[i] : state->x[OMNISPIN_OBSERVER_W_PREV + i];
    }
    for (i = 0; i < OMNISPIN_OBSERVER_W_PREV; ++i) state->x[i] = 0.0;
    for (i = 0; i < OMNISPIN_OBSERVER_WRENCH; ++i) {
        state->x[OMNISPIN_OBSERVER_W_PREV + i] = wrench_out[i];
        state->x[OMNISPIN_OBSERVER_W_LAG + i] = wrench_out[i];
    }
    state->x[OMNISPIN_OBSERVER_STARTED] = 0.0;
    return code;
}

int omnispin_observer_step(omnispin_observer_state *state, omnispin_observer_workspace *work,
                           const double *wrench_des, const double *estimate,
                           double *wrench_out) {
    int i, code;
    if (wrench_out == NULL) return OMNISPIN_OBSERVER_INVALID_ARGUMENT;
    if (state == NULL || work == NULL) {
        const int pass = wrench_des != NULL && all_finite(wrench_des, OMNISPIN_OBSERVER_WRENCH);
        for (i = 0; i < OMNISPIN_OBSERVER_WRENCH; ++i) {
            wrench_out[i] = pass ? wrench_des[i]
                            : state != NULL && isfinite(state->x[OMNISPIN_OBSERVER_W_PREV + i])
                                ? state->x[OMNISPIN_OBSERVER_W_PREV + i]
                                : 0.0;
        }
        return OMNISPIN_OBSERVER_INVALID_ARGUMENT;
    }
    if (!all_finite(state->x, OMNISPIN_OBSERVER_N_STATE)) {
        return restart(state, wrench_des, wrench_out, OMNISPIN_OBSERVER_NUMERICAL_FAILURE);
    }
    if (wrench_des == NULL || estimate == NULL) {
        return restart(state, wrench_des, wrench_out, OMNISPIN_OBSERVER_INVALID_ARGUMENT);
    }
    code = input_status(wrench_des, OMNISPIN_OBSERVER_WRENCH);
    if (code == OMNISPIN_OBSERVER_OK) code = input_status(estimate, OMNISPIN_OBSERVER_N_ESTIMATE);
    if (code != OMNISPIN_OBSERVER_OK) return restart(state, wrench_des, wrench_out, code);
    for (i = 0; i < OMNISPIN_OBSERVER_SZ_ARG; ++i) work->arg[i] = 0;
    for (i = 0; i < OMNISPIN_OBSERVER_SZ_RES; ++i) work->res[i] = 0;
    work->arg[0] = wrench_des;
    work->arg[1] = estimate;
    work->arg[2] = &omnispin_observer_time;
    work->arg[3] = state->x;
    work->arg[4] = omnispin_observer_params;
    work->res[0] = work->wrench;
    work->res[1] = work->state_next;
    if (omav_wrench_observer(work->arg, work->res, work->iw, work->w, 0) != 0) {
        return restart(state, wrench_des, wrench_out, OMNISPIN_OBSERVER_SOLVER_FAILURE);
    }
    if (!all_finite(work->wrench, OMNISPIN_OBSERVER_WRENCH) ||
        !all_finite(work->state_next, OMNISPIN_OBSERVER_N_STATE)) {
        return restart(state, wrench_des, wrench_out, OMNISPIN_OBSERVER_NUMERICAL_FAILURE);
    }
    for (i = 0; i < OMNISPIN_OBSERVER_N_STATE; ++i) state->x[i] = work->state_next[i];
    for (i = 0; i < OMNISPIN_OBSERVER_WRENCH; ++i) wrench_out[i] = work->wrench[i];
    /* the generated block restarts the filter itself when its result is not finite */
    return state->x[OMNISPIN_OBSERVER_STARTED] > 0.5 ? OMNISPIN_OBSERVER_OK
                                                     : OMNISPIN_OBSERVER_NUMERICAL_FAILURE;
}

int omnispin_observer_sent(omnispin_observer_state *state, const double *wrench_cmd) {
    int i;
    if (state == NULL || wrench_cmd == NULL) return OMNISPIN_OBSERVER_INVALID_ARGUMENT;
    i = input_status(wrench_cmd, OMNISPIN_OBSERVER_WRENCH);
    if (i != OMNISPIN_OBSERVER_OK) return i;
    for (i = 0; i < OMNISPIN_OBSERVER_WRENCH; ++i) {
        state->x[OMNISPIN_OBSERVER_W_PREV + i] = wrench_cmd[i];
    }
    return OMNISPIN_OBSERVER_OK;
}

void omnispin_observer_external_wrench(const omnispin_observer_state *state, double *wrench) {
    int i;
    if (wrench == NULL) return;
    for (i = 0; i < OMNISPIN_OBSERVER_WRENCH; ++i) {
        wrench[i] = state != NULL ? state->x[OMNISPIN_OBSERVER_D + i] : 0.0;
    }
}
