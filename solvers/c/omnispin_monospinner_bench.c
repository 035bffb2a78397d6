/* Timing of the Monospinner's flight code inside C (host only: POSIX clock_gettime). */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "omnispin_monospinner.h"

void omnispin_monospinner_time_sequence(omnispin_monospinner_state *state,
                                        omnispin_monospinner_workspace *work, const double *z,
                                        int k, double *f_com, int *status, double *seconds) {
    int i;
    struct timespec t0, t1;
    for (i = 0; i < k; ++i) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        status[i] = omnispin_monospinner_step(state, work, z + (long)i * OMNISPIN_MONOSPINNER_N_Z,
                                              f_com + i);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        seconds[i] = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    }
}
