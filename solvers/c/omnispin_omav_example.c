/*
 * Example: run the Omav's flight code along the recorded measurements and references of
 * omnispin_omav_example_inputs.h from a reset state, and print one line per step: the status,
 * then the allocation's bits and the 18 actuator commands as the hexadecimal bit patterns of
 * their doubles (exact, and the same text on every target). The first line gives the sizes of
 * the state and the workspace on this target. On the host it prints to stdout; built with
 * -DOMNISPIN_SEMIHOSTING (Cortex-M7 under qemu) through semihosting.
 * With OMNISPIN_OMAV_WITH_GP or OMNISPIN_OMAV_WITH_OBSERVER (omnispin_omav_config.h, a package
 * written with a GP model or a wrench observer) each period runs in two halves with, between
 * them, the wrench observer of omnispin_observer.h subtracting the external wrench from W_des
 * and then the GP compensation of omnispin_gp.h (5.15).
 */
#include "omnispin_example_output.h"
#include "omnispin_omav.h"
#include "omnispin_omav_example_inputs.h"
#ifdef OMNISPIN_OMAV_WITH_GP
#include "omnispin_gp.h"
#endif
#ifdef OMNISPIN_OMAV_WITH_OBSERVER
#include "omnispin_observer.h"
#endif
#if defined(OMNISPIN_OMAV_WITH_GP) || defined(OMNISPIN_OMAV_WITH_OBSERVER)
#define OMNISPIN_OMAV_EXAMPLE_HALVES 1

/* What runs between the halves, and its state. */
typedef struct {
#ifdef OMNISPIN_OMAV_WITH_GP
    omnispin_gp_state gp_state;
    omnispin_gp_settings gp_settings;
#endif
#ifdef OMNISPIN_OMAV_WITH_OBSERVER
    omnispin_observer_state observer;
    omnispin_observer_workspace observer_work;
#endif
    int unused; /* C has no empty structs */
} between_halves;

static void reset_between(between_halves* between)
{
#ifdef OMNISPIN_OMAV_WITH_GP
    omnispin_gp_default_settings(&between->gp_settings);
    omnispin_gp_reset(&between->gp_state);
#endif
#ifdef OMNISPIN_OMAV_WITH_OBSERVER
    omnispin_observer_reset(&between->observer);
#endif
    between->unused = 0;
}

/* One period in two halves: W_cmd = W_des - (R^T d_F, d_M) + dW between them (every output
 * of the observer and the compensation is finite, whatever their status). */
static int compensated_step(omnispin_omav_state* state, omnispin_omav_workspace* work,
                            between_halves* between, const double* measurement,
                            const double* reference, double* u, int* allocation)
{
    double w[6];
    int i;
    const int status = omnispin_omav_control(state, work, measurement, reference, w);
    if (status != OMNISPIN_OMAV_OK) {
        (void)omnispin_omav_allocate(state, work, w, u, allocation); /* holds u */
        return status;
    }
#ifdef OMNISPIN_OMAV_WITH_OBSERVER
    {
        double w_des[6];
        for (i = 0; i < 6; ++i) w_des[i] = w[i];
        (void)omnispin_observer_step(&between->observer, &between->observer_work, w_des,
                                     work->estimate, w);
    }
#endif
#ifdef OMNISPIN_OMAV_WITH_GP
    {
        double dw[OMNISPIN_GP_WRENCH];
        (void)omnispin_gp_compensate(&between->gp_settings, &between->gp_state, w, dw, 0);
        for (i = 0; i < OMNISPIN_GP_WRENCH; ++i) w[i] += dw[i];
    }
#endif
#ifdef OMNISPIN_OMAV_WITH_OBSERVER
    (void)omnispin_observer_sent(&between->observer, w);
#endif
    return omnispin_omav_allocate(state, work, w, u, allocation);
}
#endif

int main(void)
{
    static omnispin_omav_state state;
    static omnispin_omav_workspace work;
#ifdef OMNISPIN_OMAV_EXAMPLE_HALVES
    static between_halves between;
#endif
    char line[32 + 17 * (1 + OMNISPIN_OMAV_N_U)];
    double u[OMNISPIN_OMAV_N_U];
    int t, i, allocation, failures = 0;
    char* out = line;

    out = put_hex(out, (uint64_t)sizeof state, 8);
    *out++ = ' ';
    out = put_hex(out, (uint64_t)sizeof work, 8);
    *out = '\0';
    EMIT("sizes ");
    EMIT(line);
    EMIT("\n");
    omnispin_omav_reset(&state);
#ifdef OMNISPIN_OMAV_EXAMPLE_HALVES
    reset_between(&between);
#endif
    for (t = 0; t < OMNISPIN_OMAV_EXAMPLE_STEPS; ++t) {
#ifdef OMNISPIN_OMAV_EXAMPLE_HALVES
        const int status = compensated_step(&state, &work, &between,
                                            omnispin_omav_example_measurements[t],
                                            omnispin_omav_example_references[t], u, &allocation);
#else
        const int status = omnispin_omav_step(&state, &work, omnispin_omav_example_measurements[t],
                                              omnispin_omav_example_references[t], u, &allocation);
#endif
        failures += status < 0;
        out = line;
        *out++ = 's';
        *out++ = ' ';
        out = put_hex(out, (uint64_t)(uint32_t)status, 8);
        out = put_double(out, (double)allocation);
        for (i = 0; i < OMNISPIN_OMAV_N_U; ++i) {
            out = put_double(out, u[i]);
        }
        *out++ = '\n';
        *out = '\0';
        EMIT(line);
    }
    EMIT(failures == 0 ? "done\n" : "done with errors\n");
    return failures == 0 ? 0 : 1;
}
