/* Timing of the gain schedule inside C (host only: POSIX clock_gettime). */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "omnispin_sliding.h"

void omnispin_sliding_time_sequence(omnispin_sliding_state *state,
                                    omnispin_sliding_workspace *work, const double *measurements,
                                    int k, double *gains, int *status, double *seconds) {
    int i;
    struct timespec t0, t1;
    for (i = 0; i < k; ++i) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        status[i] = omnispin_sliding_step(state, work,
                                          measurements + (long)i * OMNISPIN_SLIDING_N_MEASUREMENT,
                                          gains + (long)i * OMNISPIN_SLIDING_N_GAINS);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        seconds[i] = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    }
}
