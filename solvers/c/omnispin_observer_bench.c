/* Timing of the wrench observer inside C (host only: POSIX clock_gettime). */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "omnispin_observer.h"

void omnispin_observer_time_sequence(omnispin_observer_state *state,
                                     omnispin_observer_workspace *work,
                                     const double *wrenches_des, const double *estimates, int k,
                                     double *wrench_out, int *status, double *seconds) {
    int i;
    struct timespec t0, t1;
    for (i = 0; i < k; ++i) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        status[i] = omnispin_observer_step(
            state, work, wrenches_des + (long)i * OMNISPIN_OBSERVER_WRENCH,
            estimates + (long)i * OMNISPIN_OBSERVER_N_ESTIMATE,
            wrench_out + (long)i * OMNISPIN_OBSERVER_WRENCH);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        seconds[i] = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    }
}
