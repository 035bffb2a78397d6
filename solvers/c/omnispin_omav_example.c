/*
 * Example: run the Omav's flight code along the recorded measurements and references of
 * omnispin_omav_example_inputs.h from a reset state, and print one line per step: the status,
 * then the allocation's bits and the 18 actuator commands as the hexadecimal bit patterns of
 * their doubles (exact, and the same text on every target). The first line gives the sizes of
 * the state and the workspace on this target. On the host it prints to stdout; built with
 * -DOMNISPIN_SEMIHOSTING (Cortex-M7 under qemu) through semihosting.
 * With OMNISPIN_OMAV_WITH_GP (omnispin_omav_config.h, a package written with a GP model) each
 * period runs in two halves with the GP compensation of omnispin_gp.h between them (5.15).
 */
#include "omnispin_example_output.h"
#include "omnispin_omav.h"
#include "omnispin_omav_example_inputs.h"
#ifdef OMNISPIN_OMAV_WITH_GP
#include "omnispin_gp.h"

/* One period in two halves, W_cmd = W_des + dW between them. */
static int compensated_step(omnispin_omav_state* state, omnispin_omav_workspace* work,
                            omnispin_gp_state* gp_state, const omnispin_gp_settings* gp_settings,
                            const double* measurement, const double* reference, double* u,
                            int* allocation)
{
    double w_des[OMNISPIN_GP_WRENCH], dw[OMNISPIN_GP_WRENCH];
    int i;
    const int status = omnispin_omav_control(state, work, measurement, reference, w_des);
    if (status != OMNISPIN_OMAV_OK) {
        (void)omnispin_omav_allocate(state, work, w_des, u, allocation); /* holds u */
        return status;
    }
    (void)omnispin_gp_compensate(gp_settings, gp_state, w_des, dw, 0); /* dW finite always */
    for (i = 0; i < OMNISPIN_GP_WRENCH; ++i) w_des[i] += dw[i];
    return omnispin_omav_allocate(state, work, w_des, u, allocation);
}
#endif

int main(void)
{
    static omnispin_omav_state state;
    static omnispin_omav_workspace work;
#ifdef OMNISPIN_OMAV_WITH_GP
    static omnispin_gp_state gp_state;
    static omnispin_gp_settings gp_settings;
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
#ifdef OMNISPIN_OMAV_WITH_GP
    omnispin_gp_default_settings(&gp_settings);
    omnispin_gp_reset(&gp_state);
#endif
    for (t = 0; t < OMNISPIN_OMAV_EXAMPLE_STEPS; ++t) {
#ifdef OMNISPIN_OMAV_WITH_GP
        const int status = compensated_step(&state, &work, &gp_state, &gp_settings,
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
