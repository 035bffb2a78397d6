/* The Omav's Kalman-filter wrench observer (the thesis's future work after Part B1): the
 * flight API.
 *
 * One call of omnispin_observer_step per control period takes the desired wrench W_des of the
 * controller and the state estimate of the period (as omnispin_omav_control gives them),
 * predicts the filter over the last period with the wrench command sent then (and, in a
 * package written with a GP model, the learned mismatch (5.12) in the process model, its
 * variance (5.13) as process noise), corrects it with the estimate's velocity and body rates,
 * and returns W_des minus the estimated external wrench: W_des - (R^T d_F, d_M). The
 * arithmetic is CasADi's generated code of omnispin.symbolic.omav_observer.wrench_observer
 * (omav_wrench_observer.c), the compensator block the toolbox's closed loop flies; the noise
 * levels and the vehicle are in the generated omnispin_observer_config.h. No dynamic memory,
 * no loops of data-dependent length. Initialise a state with omnispin_observer_reset before
 * its first call.
 *
 * A period with the Omav's flight code (omnispin_omav.h) and the GP compensation
 * (omnispin_gp.h) after the observer:
 *
 *     omnispin_omav_control(&flight, &fw, measurement, reference, w_des);
 *     omnispin_observer_step(&observer, &ow, w_des, fw.estimate, w);
 *     omnispin_gp_compensate(&gp_settings, &gp_state, w, dw, 0);   w += dw;
 *     omnispin_observer_sent(&observer, w);    the command the prediction must know
 *     omnispin_omav_allocate(&flight, &fw, w, u, &allocation);
 *
 * Without a compensation after it, omnispin_observer_sent is not needed: the step records its
 * own output as the command sent.
 */
#ifndef OMNISPIN_OBSERVER_H
#define OMNISPIN_OBSERVER_H

#include "omnispin_observer_config.h"

/* Length of a wrench (F_x, F_y, F_z, M_x, M_y, M_z) [N, N m], body frame. */
#define OMNISPIN_OBSERVER_WRENCH 6

/* Status codes. */
#define OMNISPIN_OBSERVER_OK 0                   /* the filter ran; W_des minus the estimate */
#define OMNISPIN_OBSERVER_NONFINITE_INPUT (-1)   /* NaN/Inf in an input: filter restarted */
#define OMNISPIN_OBSERVER_SOLVER_FAILURE (-2)    /* the generated function returned an error */
#define OMNISPIN_OBSERVER_INVALID_ARGUMENT (-3)  /* a NULL pointer argument */
#define OMNISPIN_OBSERVER_NUMERICAL_FAILURE (-4) /* a non-finite filter result: restarted */
/* an input entry above OMNISPIN_OBSERVER_INPUT_LIMIT in magnitude: filter restarted */
#define OMNISPIN_OBSERVER_OUT_OF_RANGE (-5)

/* Carried from call to call (layout omnispin.symbolic.omav_observer.OBSERVER_STATE): the
 * filter's mean z = (v^E, omega^B, d_F^E, d_M^B) and covariance (column-major), the wrench
 * command sent last, whether the filter has started. */
typedef struct {
    double x[OMNISPIN_OBSERVER_N_STATE];
} omnispin_observer_state;

/* Work memory of one call (must not be shared by concurrent calls). */
typedef struct {
    const double *arg[OMNISPIN_OBSERVER_SZ_ARG];
    double *res[OMNISPIN_OBSERVER_SZ_RES];
    long long int iw[OMNISPIN_OBSERVER_SZ_IW];
    double w[OMNISPIN_OBSERVER_SZ_W];
    double state_next[OMNISPIN_OBSERVER_N_STATE];
    double wrench[OMNISPIN_OBSERVER_WRENCH];
} omnispin_observer_workspace;

/* Not started: the first call starts the filter at the estimate with zero external wrench. */
void omnispin_observer_reset(omnispin_observer_state *state);

/* One control period.
 * wrench_des: the controller's desired wrench [N, N m], body frame;
 * estimate: OMNISPIN_OBSERVER_N_ESTIMATE values, the state estimate of this period: position,
 *   velocity (E), attitude R (B to E, column-major), body rates (omnispin_omav_workspace's
 *   estimate);
 * wrench_out: out, W_des minus the estimated external wrench (W_des while the filter starts);
 *   always finite.
 * Returns a status code. On OMNISPIN_OBSERVER_NONFINITE_INPUT, OMNISPIN_OBSERVER_OUT_OF_RANGE,
 * OMNISPIN_OBSERVER_SOLVER_FAILURE and OMNISPIN_OBSERVER_NUMERICAL_FAILURE the filter restarts
 * at the next call and nothing is subtracted: wrench_out is W_des if it is finite, else the
 * command sent last. OMNISPIN_OBSERVER_INVALID_ARGUMENT: nothing for a NULL wrench_out, else
 * W_des if it is given and finite, else the command the state holds, else zero. */
int omnispin_observer_step(omnispin_observer_state *state, omnispin_observer_workspace *work,
                           const double *wrench_des, const double *estimate,
                           double *wrench_out);

/* The wrench command sent this period when a compensation follows the observer (W_cmd =
 * wrench_out + dW): the next prediction uses it. A non-finite command is refused
 * (OMNISPIN_OBSERVER_NONFINITE_INPUT, the state kept). */
int omnispin_observer_sent(omnispin_observer_state *state, const double *wrench_cmd);

/* The estimated external wrench (d_F^E [N] in E, d_M^B [N m] in B); zero before the filter
 * has started. */
void omnispin_observer_external_wrench(const omnispin_observer_state *state, double *wrench);

/* The K calls of a sequence (K x 6 desired wrenches, K x OMNISPIN_OBSERVER_N_ESTIMATE
 * estimates, row after row): wrench_out (K x 6), status (K) and seconds per call timed inside
 * C (host only: omnispin_observer_bench.c). */
void omnispin_observer_time_sequence(omnispin_observer_state *state,
                                     omnispin_observer_workspace *work,
                                     const double *wrenches_des, const double *estimates, int k,
                                     double *wrench_out, int *status, double *seconds);

#endif /* OMNISPIN_OBSERVER_H */
