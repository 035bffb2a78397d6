/*
 * Example: run the Monospinner's flight code along the recorded measurements of
 * omnispin_monospinner_example_inputs.h from a reset state, and print one line per step: the
 * status, then the thrust command and the state after the step as the hexadecimal bit patterns
 * of their doubles (exact, and the same text on every target). The first line gives the sizes
 * of the state and the workspace on this target. On the host it prints to stdout; built with
 * -DOMNISPIN_SEMIHOSTING (Cortex-M7 under qemu) through semihosting.
 */
#include "omnispin_example_output.h"
#include "omnispin_monospinner.h"
#include "omnispin_monospinner_example_inputs.h"

int main(void)
{
    static omnispin_monospinner_state state;
    static omnispin_monospinner_workspace work;
    char line[32 + 17 * (1 + OMNISPIN_MONOSPINNER_N_STATE)];
    double f_com;
    int t, i, failures = 0;
    char* out = line;

    out = put_hex(out, (uint64_t)sizeof state, 8);
    *out++ = ' ';
    out = put_hex(out, (uint64_t)sizeof work, 8);
    *out = '\0';
    EMIT("sizes ");
    EMIT(line);
    EMIT("\n");
    omnispin_monospinner_reset(&state);
    for (t = 0; t < OMNISPIN_MONOSPINNER_EXAMPLE_STEPS; ++t) {
        const int status = omnispin_monospinner_step(&state, &work,
                                                     omnispin_monospinner_example_z[t], &f_com);
        failures += status < 0;
        out = line;
        *out++ = 's';
        *out++ = ' ';
        out = put_hex(out, (uint64_t)(uint32_t)status, 8);
        out = put_double(out, f_com);
        for (i = 0; i < OMNISPIN_MONOSPINNER_N_STATE; ++i) {
            out = put_double(out, state.x[i]);
        }
        *out++ = '\n';
        *out = '\0';
        EMIT(line);
    }
    EMIT(failures == 0 ? "done\n" : "done with errors\n");
    return failures == 0 ? 0 : 1;
}
