/*
 * Example: run the Omav's real-time-iteration NMPC along the recorded states and references
 * of omnispin_nmpc_example_inputs.h from a reset state, and print one line per step: the
 * status, then the wrench command W0 as the hexadecimal bit patterns of its six doubles (exact,
 * and the same text on every target). The first line gives the sizes of the solver state and
 * the workspace on this target. On the host it prints to stdout; built with
 * -DOMNISPIN_SEMIHOSTING (Cortex-M7 under qemu) through semihosting.
 */
#include "omnispin_example_output.h"
#include "omnispin_nmpc.h"
#include "omnispin_nmpc_example_inputs.h"

int main(void)
{
    static omnispin_nmpc_state state;
    static omnispin_nmpc_workspace work;
    char line[32 + 17 * OMNISPIN_NMPC_N_U];
    double wrench[OMNISPIN_NMPC_N_U];
    int t, i, failures = 0;
    char* out = line;

    out = put_hex(out, (uint64_t)sizeof state, 8);
    *out++ = ' ';
    out = put_hex(out, (uint64_t)sizeof work, 8);
    *out = '\0';
    EMIT("sizes ");
    EMIT(line);
    EMIT("\n");
    omnispin_nmpc_reset(&state);
    for (t = 0; t < OMNISPIN_NMPC_EXAMPLE_STEPS; ++t) {
        const int status = omnispin_nmpc_solve(&state, &work, omnispin_nmpc_example_states[t],
                                               omnispin_nmpc_example_references[t], wrench);
        failures += status < 0;
        out = line;
        *out++ = 's';
        *out++ = ' ';
        out = put_hex(out, (uint64_t)(uint32_t)status, 8);
        for (i = 0; i < OMNISPIN_NMPC_N_U; ++i) {
            out = put_double(out, wrench[i]);
        }
        *out++ = '\n';
        *out = '\0';
        EMIT(line);
    }
    EMIT(failures == 0 ? "done\n" : "done with errors\n");
    return failures == 0 ? 0 : 1;
}
