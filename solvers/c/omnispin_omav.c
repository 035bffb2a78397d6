/* The Omav's flight code: the C wrapper of the generated estimator, geometric controller and
 * allocation. See omnispin_omav.h. C99, no dynamic memory, a fixed amount of work per call. */
#include "omnispin_omav.h"

#include <math.h>
#include <stddef.h>

#include "omav_flight_step.h"

static const double omnispin_omav_params[OMNISPIN_OMAV_N_PARAMS] = OMNISPIN_OMAV_PARAMS;
static const double omnispin_omav_initial_state[OMNISPIN_OMAV_N_STATE] =
    OMNISPIN_OMAV_INITIAL_STATE;

static int all_finite(const double *x, int n) {
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) return 0;
    }
    return 1;
}

/* OMNISPIN_OMAV_NONFINITE_INPUT for NaN/Inf, OMNISPIN_OMAV_OUT_OF_RANGE for an entry above
 * the input limit in magnitude, else OMNISPIN_OMAV_OK. */
static int input_status(const double *x, int n) {
    int i, status = OMNISPIN_OMAV_OK;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) return OMNISPIN_OMAV_NONFINITE_INPUT;
        if (fabs(x[i]) > OMNISPIN_OMAV_INPUT_LIMIT) status = OMNISPIN_OMAV_OUT_OF_RANGE;
    }
    return status;
}

void omnispin_omav_reset(omnispin_omav_state *state) {
    int i;
    for (i = 0; i < OMNISPIN_OMAV_N_STATE; ++i) state->x[i] = omnispin_omav_initial_state[i];
}

static void held(const omnispin_omav_state *state, double *u) {
    int i;
    for (i = 0; i < OMNISPIN_OMAV_N_U; ++i) u[i] = state->x[OMNISPIN_OMAV_U + i];
}

/* The estimator and the controller start again from their initial states; the allocator's
 * state and the commands sent last are kept: they are what the actuators were told. */
static void recover(omnispin_omav_state *state) {
    int i;
    for (i = 0; i < OMNISPIN_OMAV_ALLOCATOR; ++i) state->x[i] = omnispin_omav_initial_state[i];
}

/* Command what the state holds (after a reset if it is not finite); a state that gave a
 * non-finite result is not used again: its estimator and controller restart. */
static int fail(omnispin_omav_state *state, double *u, int code) {
    if (!all_finite(state->x, OMNISPIN_OMAV_N_STATE)) omnispin_omav_reset(state);
    held(state, u);
    if (code == OMNISPIN_OMAV_NUMERICAL_FAILURE) recover(state);
    return code;
}

int omnispin_omav_control(omnispin_omav_state *state, omnispin_omav_workspace *work,
                          const double *measurement, const double *reference,
                          double *wrench_des) {
    int i, code;
    if (state == NULL || work == NULL) return OMNISPIN_OMAV_INVALID_ARGUMENT;
    work->pending = 0;
    if (measurement == NULL || reference == NULL) return OMNISPIN_OMAV_INVALID_ARGUMENT;
    code = input_status(measurement, OMNISPIN_OMAV_N_MEASUREMENT);
    if (code == OMNISPIN_OMAV_OK) code = input_status(reference, OMNISPIN_OMAV_N_REFERENCE);
    if (code != OMNISPIN_OMAV_OK) return code;
    for (i = 0; i < OMNISPIN_OMAV_SZ_ARG; ++i) work->arg[i] = 0;
    for (i = 0; i < OMNISPIN_OMAV_SZ_RES; ++i) work->res[i] = 0;
    work->arg[0] = measurement;
    work->arg[1] = reference;
    work->arg[2] = state->x;
    work->arg[3] = omnispin_omav_params;
    work->res[0] = work->wrench_des;
    work->res[1] = work->estimate;
    work->res[2] = work->state_half;
    if (omav_flight_control(work->arg, work->res, work->iw, work->w, 0) != 0) {
        return OMNISPIN_OMAV_SOLVER_FAILURE;
    }
    if (!all_finite(work->wrench_des, 6) ||
        !all_finite(work->state_half, OMNISPIN_OMAV_N_STATE)) {
        if (all_finite(state->x, OMNISPIN_OMAV_N_STATE)) {
            recover(state);
        } else {
            omnispin_omav_reset(state);
        }
        return OMNISPIN_OMAV_NUMERICAL_FAILURE;
    }
    if (wrench_des != NULL) {
        for (i = 0; i < 6; ++i) wrench_des[i] = work->wrench_des[i];
    }
    work->pending = 1;
    return OMNISPIN_OMAV_OK;
}

int omnispin_omav_allocate(omnispin_omav_state *state, omnispin_omav_workspace *work,
                           const double *wrench_cmd, double *u, int *allocation) {
    int i, pending, code;
    if (allocation != NULL) *allocation = 0;
    if (u == NULL) return OMNISPIN_OMAV_INVALID_ARGUMENT;
    if (state == NULL || work == NULL) {
        for (i = 0; i < OMNISPIN_OMAV_N_U; ++i) {
            u[i] = omnispin_omav_initial_state[OMNISPIN_OMAV_U + i];
        }
        return OMNISPIN_OMAV_INVALID_ARGUMENT;
    }
    pending = work->pending;
    work->pending = 0;
    if (!pending || wrench_cmd == NULL) return fail(state, u, OMNISPIN_OMAV_INVALID_ARGUMENT);
    code = input_status(wrench_cmd, 6);
    if (code != OMNISPIN_OMAV_OK) return fail(state, u, code);
    for (i = 0; i < OMNISPIN_OMAV_SZ_ARG; ++i) work->arg[i] = 0;
    for (i = 0; i < OMNISPIN_OMAV_SZ_RES; ++i) work->res[i] = 0;
    work->arg[0] = wrench_cmd;
    work->arg[1] = work->state_half;
    work->arg[2] = omnispin_omav_params;
    work->res[0] = work->u;
    work->res[1] = &work->status;
    work->res[2] = work->state_next;
    if (omav_flight_allocate(work->arg, work->res, work->iw, work->w, 0) != 0) {
        return fail(state, u, OMNISPIN_OMAV_SOLVER_FAILURE);
    }
    if (!all_finite(work->u, OMNISPIN_OMAV_N_U) ||
        !all_finite(work->state_next, OMNISPIN_OMAV_N_STATE)) {
        return fail(state, u, OMNISPIN_OMAV_NUMERICAL_FAILURE);
    }
    for (i = 0; i < OMNISPIN_OMAV_N_STATE; ++i) state->x[i] = work->state_next[i];
    for (i = 0; i < OMNISPIN_OMAV_N_U; ++i) u[i] = work->u[i];
    if (allocation != NULL) *allocation = (int)work->status;
    return OMNISPIN_OMAV_OK;
}

int omnispin_omav_step(omnispin_omav_state *state, omnispin_omav_workspace *work,
                       const double *measurement, const double *reference, double *u,
                       int *allocation) {
    int i, code;
    if (allocation != NULL) *allocation = 0;
    if (u == NULL) return OMNISPIN_OMAV_INVALID_ARGUMENT;
    if (state == NULL || work == NULL) {
        for (i = 0; i < OMNISPIN_OMAV_N_U; ++i) {
            u[i] = omnispin_omav_initial_state[OMNISPIN_OMAV_U + i];
        }
        return OMNISPIN_OMAV_INVALID_ARGUMENT;
    }
    code = omnispin_omav_control(state, work, measurement, reference, NULL);
    if (code != OMNISPIN_OMAV_OK) return fail(state, u, code);
    return omnispin_omav_allocate(state, work, work->wrench_des, u, allocation);
}
