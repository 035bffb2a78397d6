/* Timing of the Omav's flight code inside C (host only: POSIX clock_gettime). */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "omnispin_omav.h"

void omnispin_omav_time_sequence(omnispin_omav_state *state, omnispin_omav_workspace *work,
                                 const double *measurements, const double *references, int k,
                                 double *u, int *status, double *seconds) {
    int i;
    struct timespec t0, t1;
    for (i = 0; i < k; ++i) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        status[i] = omnispin_omav_step(state, work,
                                       measurements + (long)i * OMNISPIN_OMAV_N_MEASUREMENT,
                                       references + (long)i * OMNISPIN_OMAV_N_REFERENCE,
                                       u + (long)i * OMNISPIN_OMAV_N_U, NULL);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        seconds[i] = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    }
}
