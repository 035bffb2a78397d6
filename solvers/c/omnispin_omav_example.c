/*
 * Example: run the Omav's flight code along the recorded measurements and references of
 * omnispin_omav_example_inputs.h from a reset state, and print one line per step: the status,
 * then the allocation's bits and the 18 actuator commands as the hexadecimal bit patterns of
 * their doubles (exact, and the same text on every target). The first line gives the sizes of
 * the state and the workspace on this target. On the host it prints to stdout; built with
 * -DOMNISPIN_SEMIHOSTING (Cortex-M7 under qemu) through semihosting.
 */
#include "omnispin_example_output.h"
#include "omnispin_omav.h"
#include "omnispin_omav_example_inputs.h"

int main(void)
{
    static omnispin_omav_state state;
    static omnispin_omav_workspace work;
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
    for (t = 0; t < OMNISPIN_OMAV_EXAMPLE_STEPS; ++t) {
        const int status = omnispin_omav_step(&state, &work, omnispin_omav_example_measurements[t],
                                              omnispin_omav_example_references[t], u, &allocation);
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
