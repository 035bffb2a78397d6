/* Thrust-constrained linear MPC of the Monospinner's hover (omnispin.solvers.monospinner_mpc):
 * the flight API.
 *
 * One call of omnispin_mpc_step solves the condensed box QP of the MPC,
 *     minimize 1/2 U^T H U + (F x0)^T U  subject to  U_MIN <= U <= U_MAX,
 * with OMNISPIN_MPC_ITERATIONS projected fast-gradient iterations (a fixed count: the work
 * per call is bounded), warm-started at the previous solution, and returns the first input,
 * the thrust command deviation u = f_com - f_bar (4.45). The QP's data and the sizes come from
 * the generated omnispin_mpc_config.h. No dynamic memory; the caller owns the state and the
 * workspace.
 */
#ifndef OMNISPIN_MPC_H
#define OMNISPIN_MPC_H

#include "omnispin_mpc_config.h"

/* Status codes. */
#define OMNISPIN_MPC_OK 0                   /* the iterations ran, finite result */
#define OMNISPIN_MPC_NONFINITE_INPUT (-1)   /* NaN/Inf in the estimate or the reference */
#define OMNISPIN_MPC_INVALID_ARGUMENT (-3)  /* a NULL pointer argument */
#define OMNISPIN_MPC_NUMERICAL_FAILURE (-4) /* a non-finite solution */

/* Warm start carried from call to call: the previous solution U (N inputs). */
typedef struct {
    double U[OMNISPIN_MPC_N_HORIZON];
} omnispin_mpc_state;

/* Work memory of one call. */
typedef struct {
    double g[OMNISPIN_MPC_N_HORIZON];      /* G x0 */
    double z[OMNISPIN_MPC_N_HORIZON];      /* iterate */
    double y[OMNISPIN_MPC_N_HORIZON];      /* extrapolated iterate */
    double z_next[OMNISPIN_MPC_N_HORIZON];
} omnispin_mpc_workspace;

/* Forget the warm start (U = 0: the hover thrust over the horizon). */
void omnispin_mpc_reset(omnispin_mpc_state *state);

/* One control step.
 * estimate, reference: deviations from the hover equilibrium in the state order (4.58),
 *   OMNISPIN_MPC_N_X values each (the MPC regulates x0 = estimate - reference);
 * u: out, the thrust command deviation, always finite and inside
 *   [OMNISPIN_MPC_U_MIN, OMNISPIN_MPC_U_MAX].
 * Returns a status code; on an error u is the previous first input (clipped; 0 after a reset)
 * and the warm start is reset. A NULL argument gives OMNISPIN_MPC_INVALID_ARGUMENT (u = 0, the
 * hover thrust, without a state; nothing is written for a NULL u). */
int omnispin_mpc_step(omnispin_mpc_state *state, omnispin_mpc_workspace *work,
                      const double *estimate, const double *reference, double *u);

/* Seconds of every call along a sequence of K estimates (zero reference), timed inside C. */
void omnispin_mpc_time_sequence(omnispin_mpc_state *state, omnispin_mpc_workspace *work,
                                const double *estimates, int k, double *seconds, double *u,
                                int *status);

#endif /* OMNISPIN_MPC_H */
