/*
 * Host timing of the compensator: the wall-clock time of every call along a command
 * sequence (CLOCK_MONOTONIC around each call), for `omnispin bench compensation`.
 */
#define _POSIX_C_SOURCE 199309L
#include <stddef.h>
#include <time.h>

#include "omnispin_gp.h"

void omnispin_gp_time_sequence(const omnispin_gp_settings* settings, omnispin_gp_state* state,
                               const double* wrench_des, int n, double* seconds,
                               int* iterations);

void omnispin_gp_time_sequence(const omnispin_gp_settings* settings, omnispin_gp_state* state,
                               const double* wrench_des, int n, double* seconds,
                               int* iterations)
{
    omnispin_gp_info info;
    double delta_w[OMNISPIN_GP_WRENCH];
    struct timespec t0, t1;
    int t;
    for (t = 0; t < n; ++t) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        omnispin_gp_compensate(settings, state, wrench_des + (ptrdiff_t)OMNISPIN_GP_WRENCH * t,
                               delta_w, &info);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        seconds[t] = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
        iterations[t] = info.iterations;
    }
}
