/*
 * Example: run the learned gain schedule along the recorded measurements of
 * omnispin_sliding_example_inputs.h from a reset state, and print one line per step: the
 * status, then the four gains as the hexadecimal bit patterns of their doubles (exact, and the
 * same text on every target). The first line gives the sizes of the state and the workspace
 * on this target. On the host it prints to stdout; built with -DOMNISPIN_SEMIHOSTING
 * (Cortex-M7 under qemu) through semihosting.
 */
#include "omnispin_example_output.h"
#include "omnispin_sliding.h"
#include "omnispin_sliding_example_inputs.h"

int main(void)
{
    static omnispin_sliding_state state;
    static omnispin_sliding_workspace work;
    char line[32 + 17 * OMNISPIN_SLIDING_N_GAINS];
    double gains[OMNISPIN_SLIDING_N_GAINS];
    int t, i, failures = 0;
    char* out = line;

    out = put_hex(out, (uint64_t)sizeof state, 8);
    *out++ = ' ';
    out = put_hex(out, (uint64_t)sizeof work, 8);
    *out = '\0';
    EMIT("sizes ");
    EMIT(line);
    EMIT("\n");
    omnispin_sliding_reset(&state);
    for (t = 0; t < OMNISPIN_SLIDING_EXAMPLE_STEPS; ++t) {
        const int status = omnispin_sliding_step(&state, &work,
                                                 omnispin_sliding_example_measurements[t], gains);
        failures += status < 0;
        out = line;
        *out++ = 's';
        *out++ = ' ';
        out = put_hex(out, (uint64_t)(uint32_t)status, 8);
        for (i = 0; i < OMNISPIN_SLIDING_N_GAINS; ++i) {
            out = put_double(out, gains[i]);
        }
        *out++ = '\n';
        *out = '\0';
        EMIT(line);
    }
    EMIT(failures == 0 ? "done\n" : "done with errors\n");
    return failures == 0 ? 0 : 1;
}
