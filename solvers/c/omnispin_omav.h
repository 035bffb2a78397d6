/* The Omav's flight code (thesis Part B1, (5.4)-(5.8)): the flight API.
 *
 * One call of omnispin_omav_step per control period takes the sensor data (gyro,
 * accelerometer, the latest motion-capture pose and whether it is new) and the reference
 * sample of the trajectory, runs the estimator (motion capture fused with the IMU), the
 * geometric controller (5.4)-(5.7) and the pseudo-inverse allocation (5.8) with the servos'
 * rate limit, and returns the 18 actuator commands: 12 rotor thrusts [N], 6 tilt angles [rad].
 * The arithmetic is CasADi's generated code of omnispin.symbolic.omav_loop.flight_step
 * (omav_flight_step.c), the composition the toolbox's closed loop flies; the vehicle's
 * parameters, gains and filter constants are in the generated omnispin_omav_config.h. No
 * dynamic memory, no loops of data-dependent length. Initialise a state with
 * omnispin_omav_reset before its first call.
 */
#ifndef OMNISPIN_OMAV_H
#define OMNISPIN_OMAV_H

#include "omnispin_omav_config.h"

/* Status codes. */
#define OMNISPIN_OMAV_OK 0                   /* the commands of the new inputs */
#define OMNISPIN_OMAV_NONFINITE_INPUT (-1)   /* NaN/Inf in an input: commands held */
#define OMNISPIN_OMAV_SOLVER_FAILURE (-2)    /* the generated function returned an error */
#define OMNISPIN_OMAV_INVALID_ARGUMENT (-3)  /* a NULL pointer, or allocate without control */
#define OMNISPIN_OMAV_NUMERICAL_FAILURE (-4) /* a non-finite result: commands held */
/* an input entry above OMNISPIN_OMAV_INPUT_LIMIT in magnitude: commands held */
#define OMNISPIN_OMAV_OUT_OF_RANGE (-5)

/* Bits of *allocation (OMNISPIN_OMAV_OK only): the wrench asked for was not achieved within
 * the actuator bounds, a tilt was limited by the servos' rate. */
#define OMNISPIN_OMAV_SATURATED 1
#define OMNISPIN_OMAV_RATE_LIMITED 2

/* Carried from call to call (layout FlightStep.state): the estimator's predicted pose, the
 * controller's integrals, the allocator's previous tilts, the commands sent last. */
typedef struct {
    double x[OMNISPIN_OMAV_N_STATE];
} omnispin_omav_state;

/* Work memory of one call (must not be shared by concurrent calls). */
typedef struct {
    const double *arg[OMNISPIN_OMAV_SZ_ARG];
    double *res[OMNISPIN_OMAV_SZ_RES];
    long long int iw[OMNISPIN_OMAV_SZ_IW];
    double w[OMNISPIN_OMAV_SZ_W];
    double state_half[OMNISPIN_OMAV_N_STATE]; /* the state after omnispin_omav_control */
    double state_next[OMNISPIN_OMAV_N_STATE];
    double u[OMNISPIN_OMAV_N_U];
    double wrench_des[6]; /* the controller's desired wrench W_des, body frame */
    double estimate[OMNISPIN_OMAV_N_ESTIMATE]; /* the estimator's estimate of this period */
    double status;
    int pending; /* 1 from a successful omnispin_omav_control to its omnispin_omav_allocate */
} omnispin_omav_workspace;

/* The initial state (OMNISPIN_OMAV_INITIAL_STATE: the estimator at the initial pose, no
 * integrals, no previous tilt, the commands idle thrust at zero tilt). */
void omnispin_omav_reset(omnispin_omav_state *state);

/* One control period: omnispin_omav_control, then omnispin_omav_allocate of its W_des.
 * measurement: OMNISPIN_OMAV_N_MEASUREMENT values: gyro [rad/s] and accelerometer [m/s^2]
 *   (body frame), motion-capture position [m] and attitude (R, B to E, column-major), 1 if
 *   that pose is new since the previous call, else 0;
 * reference: OMNISPIN_OMAV_N_REFERENCE values: position, velocity, acceleration (E), attitude
 *   R_D (column-major), body rate and its derivative (D);
 * u: out, the 18 actuator commands, always finite and inside the actuator bounds;
 * allocation: out (may be NULL), the allocation's bits (OMNISPIN_OMAV_SATURATED, ...).
 * Returns a status code. On OMNISPIN_OMAV_NONFINITE_INPUT and OMNISPIN_OMAV_OUT_OF_RANGE the
 * state is kept and u is the commands it holds, those sent last (a state that is itself not
 * finite is reset first); on OMNISPIN_OMAV_NUMERICAL_FAILURE u is those commands and the
 * estimator and the controller restart from their initial states (the allocator's state and
 * the commands sent last are kept), so that a state blown up by earlier inputs is not used
 * again; OMNISPIN_OMAV_INVALID_ARGUMENT: for a NULL input the commands the state holds, for a
 * NULL state or workspace the reset state's, nothing for a NULL u. */
int omnispin_omav_step(omnispin_omav_state *state, omnispin_omav_workspace *work,
                       const double *measurement, const double *reference, double *u,
                       int *allocation);

/* The period in two halves, for a compensation of the desired wrench between them (e.g. the
 * GP compensation of omnispin_gp.h, (5.15): W_cmd = W_des + dW):
 * omnispin_omav_control runs the estimator and the controller and gives W_des (wrench_des,
 * 6 values, may be NULL); it leaves the state as it was (the next one waits in work), but on
 * OMNISPIN_OMAV_NUMERICAL_FAILURE, when the estimator and the controller restart.
 * Returns OMNISPIN_OMAV_OK, or OMNISPIN_OMAV_NONFINITE_INPUT, OMNISPIN_OMAV_OUT_OF_RANGE,
 * OMNISPIN_OMAV_NUMERICAL_FAILURE, OMNISPIN_OMAV_INVALID_ARGUMENT (NULL state, workspace or
 * input), with nothing pending. */
int omnispin_omav_control(omnispin_omav_state *state, omnispin_omav_workspace *work,
                          const double *measurement, const double *reference,
                          double *wrench_des);

/* omnispin_omav_allocate allocates the wrench command (6 values) after a successful
 * omnispin_omav_control of this period and only then commits the period's state; u and
 * allocation as for omnispin_omav_step. Without a pending omnispin_omav_control, or with a
 * NULL wrench command: OMNISPIN_OMAV_INVALID_ARGUMENT and the commands held; a non-finite
 * command or one out of range: OMNISPIN_OMAV_NONFINITE_INPUT or OMNISPIN_OMAV_OUT_OF_RANGE,
 * the commands held and the period discarded (the state as before omnispin_omav_control). */
int omnispin_omav_allocate(omnispin_omav_state *state, omnispin_omav_workspace *work,
                           const double *wrench_cmd, double *u, int *allocation);

/* The K calls of sequences of measurements and references (K x N_MEASUREMENT and
 * K x N_REFERENCE, row after row): commands (K x N_U), status (K) and seconds per call timed
 * inside C (host only: omnispin_omav_bench.c). */
void omnispin_omav_time_sequence(omnispin_omav_state *state, omnispin_omav_workspace *work,
                                 const double *measurements, const double *references, int k,
                                 double *u, int *status, double *seconds);

#endif /* OMNISPIN_OMAV_H */
