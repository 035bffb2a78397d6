/* Timing of the Monospinner MPC inside C (host only: POSIX clock_gettime). */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "omnispin_mpc.h"

void omnispin_mpc_time_sequence(omnispin_mpc_state *state, omnispin_mpc_workspace *work,
                                const double *estimates, int k, double *seconds, double *u,
                                int *status) {
    static const double zero[OMNISPIN_MPC_N_X] = {0.0};
    int i;
    struct timespec t0, t1;
    for (i = 0; i < k; ++i) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        status[i] = omnispin_mpc_step(state, work, estimates + (long)i * OMNISPIN_MPC_N_X, zero,
                                      u + i);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        seconds[i] = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    }
}
