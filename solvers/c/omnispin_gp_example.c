/*
 * Example: run the compensator along the recorded command sequence of
 * omnispin_gp_example_inputs.h from a reset state with the default settings, and print one
 * line per step: status, iterations, then dW (6), sigma and beta as the hexadecimal bit
 * patterns of the doubles (exact, and the same text on every target). On the host it prints
 * to stdout; built with -DOMNISPIN_SEMIHOSTING (Cortex-M7 under qemu) through semihosting.
 */
#include "omnispin_example_output.h"
#include "omnispin_gp.h"
#include "omnispin_gp_example_inputs.h"

int main(void)
{
    omnispin_gp_settings settings;
    omnispin_gp_state state;
    omnispin_gp_info info;
    double delta_w[OMNISPIN_GP_WRENCH];
    char line[256];
    int t, j, failures = 0;

    omnispin_gp_default_settings(&settings);
    omnispin_gp_reset(&state);
    for (t = 0; t < OMNISPIN_GP_EXAMPLE_STEPS; ++t) {
        char* out = line;
        const int status =
            omnispin_gp_compensate(&settings, &state, omnispin_gp_example_inputs[t], delta_w, &info);
        failures += status < 0;
        *out++ = 's';
        *out++ = ' ';
        out = put_hex(out, (uint64_t)(uint32_t)status, 8);
        *out++ = ' ';
        out = put_hex(out, (uint64_t)(uint32_t)info.iterations, 8);
        for (j = 0; j < OMNISPIN_GP_WRENCH; ++j) {
            out = put_double(out, delta_w[j]);
        }
        out = put_double(out, info.sigma);
        out = put_double(out, info.beta);
        *out++ = '\n';
        *out = '\0';
        EMIT(line);
    }
    EMIT(failures == 0 ? "done\n" : "done with errors\n");
    return failures == 0 ? 0 : 1;
}
