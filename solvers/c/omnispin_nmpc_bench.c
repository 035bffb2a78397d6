/* Timing of the NMPC inside C (host only: POSIX clock_gettime). */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "omnispin_nmpc.h"

void omnispin_nmpc_time_sequence(omnispin_nmpc_state *state, omnispin_nmpc_workspace *work,
                                 const double *x_hats, const double *references, int k,
                                 double *seconds, double *wrenches, int *status) {
    int i;
    struct timespec t0, t1;
    for (i = 0; i < k; ++i) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        status[i] = omnispin_nmpc_solve(state, work, x_hats + (long)i * OMNISPIN_NMPC_N_X,
                                        references + (long)i * (OMNISPIN_NMPC_N_P -
                                                                OMNISPIN_NMPC_N_X),
                                        wrenches + (long)i * OMNISPIN_NMPC_N_U);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        seconds[i] = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    }
}
