/* Learned gain schedule of the Omav's aerial sliding (thesis Part C, sections 3.3 and 3.6):
 * the flight API.
 *
 * One call of omnispin_sliding_step per control period takes the six measurements of section
 * 4.1 as the flight computer has them, low-pass filters the noisy ones (pitch rate, friction
 * and normal force), evaluates the trained policy network on them, low-pass filters and
 * slew-limits its output, and returns the stiffness (7.6) and damping (7.7) of the two adapted
 * axes for the impedance controller (7.8): the translational gain along the surface normal and
 * the pitch gain, mass-normalised (K_des = M diag(k), D_des = M diag(d)). The network and the
 * filters are CasADi's generated code of omnispin.symbolic.impedance.gain_schedule
 * (sliding_gain_schedule.c), the function the toolbox's simulators fly; the parameters (filter
 * gains, slew limit, gain ranges, damping ratio) are in the generated omnispin_sliding_config.h.
 * No dynamic memory, no loops of data-dependent length. Initialise a state with
 * omnispin_sliding_reset before its first call.
 */
#ifndef OMNISPIN_SLIDING_H
#define OMNISPIN_SLIDING_H

#include "omnispin_sliding_config.h"

/* Status codes. */
#define OMNISPIN_SLIDING_OK 0                   /* gains of the new measurement */
#define OMNISPIN_SLIDING_NONFINITE_INPUT (-1)   /* NaN/Inf in the measurement: gains held */
#define OMNISPIN_SLIDING_SOLVER_FAILURE (-2)    /* the generated function returned an error */
#define OMNISPIN_SLIDING_INVALID_ARGUMENT (-3)  /* a NULL pointer argument */
#define OMNISPIN_SLIDING_NUMERICAL_FAILURE (-4) /* a non-finite result: gains held */

/* Carried from call to call (layout omnispin.symbolic.impedance.SCHEDULE_STATE): the input
 * filters (pitch rate, friction, normal force), then the filtered normalised gains. */
typedef struct {
    double x[OMNISPIN_SLIDING_N_STATE];
} omnispin_sliding_state;

/* Work memory of one call (must not be shared by concurrent calls). */
typedef struct {
    const double *arg[OMNISPIN_SLIDING_SZ_ARG];
    double *res[OMNISPIN_SLIDING_SZ_RES];
    long long int iw[OMNISPIN_SLIDING_SZ_IW];
    double w[OMNISPIN_SLIDING_SZ_W];
    double state_next[OMNISPIN_SLIDING_N_STATE];
    double gains[OMNISPIN_SLIDING_N_GAINS];
    double pi[OMNISPIN_SLIDING_N_ACTION]; /* the policy's unfiltered output */
} omnispin_sliding_workspace;

/* Filters at zero, the filtered gains at OMNISPIN_SLIDING_INITIAL_ACTION (the middle of each
 * range, as the toolbox's simulators start). */
void omnispin_sliding_reset(omnispin_sliding_state *state);

/* One control period.
 * measurement: pitch rate [rad/s], pitch error [rad], position error and velocity along the
 *   sliding direction [m, m/s], friction force opposing the slide [N], normal force [N]
 *   (OMNISPIN_SLIDING_N_MEASUREMENT values, unfiltered);
 * gains: out, k_normal, k_pitch [1/s^2], d_normal, d_pitch [1/s]; always finite and inside
 *   the ranges of (7.6).
 * Returns a status code. On OMNISPIN_SLIDING_NONFINITE_INPUT and
 * OMNISPIN_SLIDING_NUMERICAL_FAILURE the state is kept and the gains are those it holds (a
 * state that is itself not finite is reset first); OMNISPIN_SLIDING_INVALID_ARGUMENT: for a
 * NULL measurement the gains the state holds, for a NULL state or workspace the reset state's
 * gains (OMNISPIN_SLIDING_INITIAL_GAINS), nothing for NULL gains. */
int omnispin_sliding_step(omnispin_sliding_state *state, omnispin_sliding_workspace *work,
                          const double *measurement, double *gains);

/* The K calls of a sequence of measurements (K x OMNISPIN_SLIDING_N_MEASUREMENT, row after
 * row): gains (K x OMNISPIN_SLIDING_N_GAINS), status (K) and seconds per call timed inside C
 * (host only: omnispin_sliding_bench.c). */
void omnispin_sliding_time_sequence(omnispin_sliding_state *state,
                                    omnispin_sliding_workspace *work, const double *measurements,
                                    int k, double *gains, int *status, double *seconds);

#endif /* OMNISPIN_SLIDING_H */
