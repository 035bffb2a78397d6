/* The Monospinner's flight code (thesis Part A, (4.44)-(4.50)): the flight API.
 *
 * One call of omnispin_monospinner_step per control period takes the measurement z of (4.48)
 * as the flight computer has it (deviations from the hover equilibrium: the C-frame position
 * relative to the reference, roll and pitch of R^CL, the body rates, the motor-force estimate),
 * runs the estimator (the Kalman filter (4.49) or the constant-gain extended filter) fed z and
 * the command sent at the step before, the controller (the LQR (4.44), optionally with its
 * height integral) and the thrust limit (4.45), and returns the thrust command f_com in
 * [0, f_max] [N]. The arithmetic is CasADi's generated code of
 * omnispin.symbolic.monospinner_loop.flight_step (monospinner_flight_step.c), the function the
 * toolbox's closed loop flies; the design's matrices and bounds are in the generated
 * omnispin_monospinner_config.h. No dynamic memory, no loops of data-dependent length.
 * Initialise a state with omnispin_monospinner_reset before its first call.
 */
#ifndef OMNISPIN_MONOSPINNER_H
#define OMNISPIN_MONOSPINNER_H

#include "omnispin_monospinner_config.h"

/* Status codes. */
#define OMNISPIN_MONOSPINNER_OK 0                   /* the command of the new measurement */
#define OMNISPIN_MONOSPINNER_NONFINITE_INPUT (-1)   /* NaN/Inf in the input: command held */
#define OMNISPIN_MONOSPINNER_SOLVER_FAILURE (-2)    /* the generated function returned an error */
#define OMNISPIN_MONOSPINNER_INVALID_ARGUMENT (-3)  /* a NULL pointer argument */
#define OMNISPIN_MONOSPINNER_NUMERICAL_FAILURE (-4) /* a non-finite result: command held */
/* an input entry above OMNISPIN_MONOSPINNER_INPUT_LIMIT in magnitude: command held */
#define OMNISPIN_MONOSPINNER_OUT_OF_RANGE (-5)

/* Carried from call to call (layout FlightStep.state): the estimator's state (its first three
 * entries the C-frame position estimate), the command deviation u_prev = f_com - f_bar sent at
 * the step before, the controller's state (the height integral, if any). */
typedef struct {
    double x[OMNISPIN_MONOSPINNER_N_STATE];
} omnispin_monospinner_state;

/* Work memory of one call (must not be shared by concurrent calls). */
typedef struct {
    const double *arg[OMNISPIN_MONOSPINNER_SZ_ARG];
    double *res[OMNISPIN_MONOSPINNER_SZ_RES];
    long long int iw[OMNISPIN_MONOSPINNER_SZ_IW];
    double w[OMNISPIN_MONOSPINNER_SZ_W];
    double state_next[OMNISPIN_MONOSPINNER_N_STATE];
    double estimate[OMNISPIN_MONOSPINNER_N_ESTIMATE]; /* the state estimate, order (4.58) */
    double f_com;
    double u; /* the controller's unsaturated command deviation */
} omnispin_monospinner_workspace;

/* The initial state (OMNISPIN_MONOSPINNER_INITIAL_STATE: the blocks' initial states, u_prev = 0,
 * the hover thrust f_bar). */
void omnispin_monospinner_reset(omnispin_monospinner_state *state);

/* The command the state holds: clip(f_bar + u_prev, 0, f_max), f_bar if it is not finite. */
double omnispin_monospinner_held_command(const omnispin_monospinner_state *state);

/* The reference position moved: the C-frame position estimate jumps by offset [m]
 * (R^CE (s_ref,old - s_ref,new)), as the toolbox's estimators' move_reference. Returns
 * OMNISPIN_MONOSPINNER_OK, NONFINITE_INPUT or OUT_OF_RANGE (state unchanged) or
 * INVALID_ARGUMENT. */
int omnispin_monospinner_move_reference(omnispin_monospinner_state *state, const double *offset);

/* One control period.
 * z: the OMNISPIN_MONOSPINNER_N_Z measured deviations of (4.48), order s_x, s_y, s_z, phi,
 *   theta, p, q, r, f_P;
 * f_com: out, the thrust command [N]; always finite and inside [0, f_max].
 * Returns a status code. On OMNISPIN_MONOSPINNER_NONFINITE_INPUT and OUT_OF_RANGE the state
 * is kept and f_com is the command it holds, the last one sent (a state that is itself not
 * finite is reset first); on OMNISPIN_MONOSPINNER_NUMERICAL_FAILURE f_com is that command and
 * the estimator and the controller restart from their initial states (the command sent last
 * is kept), so that a state blown up by earlier inputs is not used again; OMNISPIN_MONOSPINNER_INVALID_ARGUMENT: for
 * a NULL z the command the state holds, for a NULL state or workspace the hover thrust,
 * nothing for a NULL f_com. */
int omnispin_monospinner_step(omnispin_monospinner_state *state,
                              omnispin_monospinner_workspace *work, const double *z,
                              double *f_com);

/* The K calls of a sequence of measurements (K x OMNISPIN_MONOSPINNER_N_Z, row after row):
 * commands (K), status (K) and seconds per call timed inside C (host only:
 * omnispin_monospinner_bench.c). */
void omnispin_monospinner_time_sequence(omnispin_monospinner_state *state,
                                        omnispin_monospinner_workspace *work, const double *z,
                                        int k, double *f_com, int *status, double *seconds);

#endif /* OMNISPIN_MONOSPINNER_H */
