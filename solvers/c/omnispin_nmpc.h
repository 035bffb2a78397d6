/* Real-time-iteration NMPC of the Omav (omnispin.solvers.omav_nmpc): the flight API.
 *
 * One call of omnispin_nmpc_solve performs one Gauss-Newton SQP step of the multiple-shooting
 * tracking problem from the warm start in the state: the QP of the step at the warm start
 * (generated omav_nmpc_qp_data), solved by qrqp (generated omav_nmpc_qp, at most
 * OMNISPIN_NMPC_QP_MAX_ITER active-set iterations), and returns the first wrench command.
 * Sizes and bounds come from the generated omnispin_nmpc_config.h, the cold start from the
 * generated omav_nmpc_cold_start (the Python solver's cold start). No dynamic
 * memory: the caller owns the state and the workspace (the generated code keeps no state
 * between calls, but the workspace must not be shared by concurrent calls). Initialise a
 * state with omnispin_nmpc_reset before its first call.
 */
#ifndef OMNISPIN_NMPC_H
#define OMNISPIN_NMPC_H

#include "omnispin_nmpc_config.h"

/* Status codes. */
#define OMNISPIN_NMPC_OK 0                  /* one SQP step taken, finite result */
#define OMNISPIN_NMPC_NONFINITE_INPUT (-1)  /* NaN/Inf in the state or the reference */
#define OMNISPIN_NMPC_SOLVER_FAILURE (-2)   /* the generated QP data returned an error */
#define OMNISPIN_NMPC_INVALID_ARGUMENT (-3)  /* a NULL pointer argument */
#define OMNISPIN_NMPC_NUMERICAL_FAILURE (-4) /* a non-finite QP, step or multipliers */
/* qrqp did not solve the QP: it stopped at OMNISPIN_NMPC_QP_MAX_ITER iterations or found no
 * search direction. The step is discarded. */
#define OMNISPIN_NMPC_QP_FAILURE (-5)

/* Warm start carried from call to call. */
typedef struct {
    double w[OMNISPIN_NMPC_N_W];         /* decision variables (x0, W0[, m0], ..., xN) */
    double lam_x[OMNISPIN_NMPC_N_W];     /* bound multipliers */
    double lam_g[OMNISPIN_NMPC_N_G];     /* constraint multipliers */
    int warm;                            /* 0: cold start at the next call */
} omnispin_nmpc_state;

/* Work memory of one solve (large: keep it static or on the heap of the caller). */
typedef struct {
    const double *arg[OMNISPIN_NMPC_SZ_ARG];
    double *res[OMNISPIN_NMPC_SZ_RES];
    long long int iw[OMNISPIN_NMPC_SZ_IW];
    double w[OMNISPIN_NMPC_SZ_W];
    double p[OMNISPIN_NMPC_N_P];
    /* the QP of the step dw: 1/2 dw' h dw + g' dw, lba <= a dw <= uba, lbx <= dw <= ubx */
    double h[OMNISPIN_NMPC_NNZ_H];
    double g[OMNISPIN_NMPC_N_W];
    double a[OMNISPIN_NMPC_NNZ_A];
    double lba[OMNISPIN_NMPC_N_G];
    double uba[OMNISPIN_NMPC_N_G];
    double lbx[OMNISPIN_NMPC_N_W];
    double ubx[OMNISPIN_NMPC_N_W];
    double dw[OMNISPIN_NMPC_N_W];
    double w_start[OMNISPIN_NMPC_N_W]; /* the cold start */
    double lam_x_out[OMNISPIN_NMPC_N_W];
    double lam_g_out[OMNISPIN_NMPC_N_G];
    double cost;    /* objective at the warm start */
    double qp_cost; /* the QP's objective at dw */
} omnispin_nmpc_workspace;

/* Forget the warm start: the next call cold-starts; until then the fallback command is the
 * hover wrench. */
void omnispin_nmpc_reset(omnispin_nmpc_state *state);

/* One real-time iteration.
 * x_hat: the state (p, v, q (w, x, y, z), omega), OMNISPIN_NMPC_N_X values;
 * reference: the N + 1 reference samples (p, v, a, R column-major, omega, omega_dot) at
 *   t + k h, OMNISPIN_NMPC_N_REF values each, node after node;
 * wrench: out, the wrench command W0 (F^B, M^B), always finite and inside the box.
 * Returns a status code; on an error the wrench is the previous command (clipped; the hover
 * wrench after a reset) and the warm start is reset, except that after
 * OMNISPIN_NMPC_QP_FAILURE (a QP not solved within the iteration cap) the unfinished QP's
 * multipliers are kept for the next call's cold start; a NULL argument gives
 * OMNISPIN_NMPC_INVALID_ARGUMENT (the hover wrench without a state; nothing is written for a
 * NULL wrench). A cold start puts every node at x_hat, every wrench W_k at the feedforward
 * wrench of the reference sample d_k inside the box, and every learned mismatch m_k at mu(W_k)
 * (omav_nmpc_cold_start; a failure of it gives OMNISPIN_NMPC_SOLVER_FAILURE). */
int omnispin_nmpc_solve(omnispin_nmpc_state *state, omnispin_nmpc_workspace *work,
                        const double *x_hat, const double *reference, double *wrench);

/* Seconds of every call along a sequence of K states and references, timed inside C. */
void omnispin_nmpc_time_sequence(omnispin_nmpc_state *state, omnispin_nmpc_workspace *work,
                                 const double *x_hats, const double *references, int k,
                                 double *seconds, double *wrenches, int *status);

#endif /* OMNISPIN_NMPC_H */
