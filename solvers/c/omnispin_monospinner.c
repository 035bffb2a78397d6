/* The Monospinner's flight code: the C wrapper of the generated estimator, controller and
 * thrust limit. See omnispin_monospinner.h. C99, no dynamic memory, a fixed amount of work per
 * call. */
#include "omnispin_monospinner.h"

#include <math.h>
#include <stddef.h>

#include "monospinner_flight_step.h"

static const double omnispin_monospinner_params[OMNISPIN_MONOSPINNER_N_PARAMS] =
    OMNISPIN_MONOSPINNER_PARAMS;
static const double omnispin_monospinner_initial_state[OMNISPIN_MONOSPINNER_N_STATE] =
    OMNISPIN_MONOSPINNER_INITIAL_STATE;

static int all_finite(const double *x, int n) {
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) return 0;
    }
    return 1;
}

static void clear_work(omnispin_monospinner_workspace *work) {
    int i;
    for (i = 0; i < OMNISPIN_MONOSPINNER_SZ_ARG; ++i) work->arg[i] = 0;
    for (i = 0; i < OMNISPIN_MONOSPINNER_SZ_RES; ++i) work->res[i] = 0;
}

void omnispin_monospinner_reset(omnispin_monospinner_state *state) {
    int i;
    for (i = 0; i < OMNISPIN_MONOSPINNER_N_STATE; ++i) {
        state->x[i] = omnispin_monospinner_initial_state[i];
    }
}

double omnispin_monospinner_held_command(const omnispin_monospinner_state *state) {
    const double f = OMNISPIN_MONOSPINNER_F_BAR + state->x[OMNISPIN_MONOSPINNER_U_PREV];
    if (!isfinite(f)) return OMNISPIN_MONOSPINNER_F_BAR;
    if (f < 0.0) return 0.0;
    if (f > OMNISPIN_MONOSPINNER_F_MAX) return OMNISPIN_MONOSPINNER_F_MAX;
    return f;
}

/* OMNISPIN_MONOSPINNER_NONFINITE_INPUT for NaN/Inf, OUT_OF_RANGE for an entry above the input
 * limit in magnitude, else OK. */
static int input_status(const double *x, int n) {
    int i, status = OMNISPIN_MONOSPINNER_OK;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) return OMNISPIN_MONOSPINNER_NONFINITE_INPUT;
        if (fabs(x[i]) > OMNISPIN_MONOSPINNER_INPUT_LIMIT) {
            status = OMNISPIN_MONOSPINNER_OUT_OF_RANGE;
        }
    }
    return status;
}

int omnispin_monospinner_move_reference(omnispin_monospinner_state *state, const double *offset) {
    int i, code;
    if (state == NULL || offset == NULL) return OMNISPIN_MONOSPINNER_INVALID_ARGUMENT;
    code = input_status(offset, 3);
    if (code != OMNISPIN_MONOSPINNER_OK) return code;
    for (i = 0; i < 3; ++i) state->x[OMNISPIN_MONOSPINNER_POSITION + i] += offset[i];
    return OMNISPIN_MONOSPINNER_OK;
}

/* The estimator and the controller start again from their initial states; the command sent
 * last (u_prev) is kept: it is what the motor was told. */
static void recover(omnispin_monospinner_state *state) {
    const double u_prev = state->x[OMNISPIN_MONOSPINNER_U_PREV];
    omnispin_monospinner_reset(state);
    state->x[OMNISPIN_MONOSPINNER_U_PREV] = u_prev;
}

/* Command what the state holds (after a reset if it is not finite); a state that gave a
 * non-finite result is not used again: its estimator and controller restart. */
static int fail(omnispin_monospinner_state *state, double *f_com, int code) {
    if (!all_finite(state->x, OMNISPIN_MONOSPINNER_N_STATE)) omnispin_monospinner_reset(state);
    *f_com = omnispin_monospinner_held_command(state);
    if (code == OMNISPIN_MONOSPINNER_NUMERICAL_FAILURE) recover(state);
    return code;
}

int omnispin_monospinner_step(omnispin_monospinner_state *state,
                              omnispin_monospinner_workspace *work, const double *z,
                              double *f_com) {
    int i, code;
    if (f_com == NULL) return OMNISPIN_MONOSPINNER_INVALID_ARGUMENT;
    if (state == NULL || work == NULL) {
        *f_com = OMNISPIN_MONOSPINNER_F_BAR;
        return OMNISPIN_MONOSPINNER_INVALID_ARGUMENT;
    }
    if (z == NULL) return fail(state, f_com, OMNISPIN_MONOSPINNER_INVALID_ARGUMENT);
    code = input_status(z, OMNISPIN_MONOSPINNER_N_Z);
    if (code != OMNISPIN_MONOSPINNER_OK) return fail(state, f_com, code);
    clear_work(work);
    work->arg[0] = z;
    work->arg[1] = state->x;
    work->arg[2] = omnispin_monospinner_params;
    work->res[0] = &work->f_com;
    work->res[1] = work->state_next;
    work->res[2] = work->estimate;
    work->res[3] = &work->u;
    if (monospinner_flight_step(work->arg, work->res, work->iw, work->w, 0) != 0) {
        return fail(state, f_com, OMNISPIN_MONOSPINNER_SOLVER_FAILURE);
    }
    if (!isfinite(work->f_com) || !all_finite(work->state_next, OMNISPIN_MONOSPINNER_N_STATE)) {
        return fail(state, f_com, OMNISPIN_MONOSPINNER_NUMERICAL_FAILURE);
    }
    for (i = 0; i < OMNISPIN_MONOSPINNER_N_STATE; ++i) state->x[i] = work->state_next[i];
    *f_com = work->f_com;
    return OMNISPIN_MONOSPINNER_OK;
}
