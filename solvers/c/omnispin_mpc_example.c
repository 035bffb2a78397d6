/*
 * Example: run the Monospinner MPC along the recorded estimates of
 * omnispin_mpc_example_inputs.h from a reset state (zero reference), and print one line per
 * step: the status, then the command u and the last planned input as the hexadecimal bit
 * patterns of the doubles (exact, and the same text on every target). On the host it prints
 * to stdout; built with -DOMNISPIN_SEMIHOSTING (Cortex-M7 under qemu) through semihosting.
 */
#include "omnispin_example_output.h"
#include "omnispin_mpc.h"
#include "omnispin_mpc_example_inputs.h"

int main(void)
{
    static omnispin_mpc_state state;
    static omnispin_mpc_workspace work;
    static const double reference[OMNISPIN_MPC_N_X] = {0.0};
    char line[64];
    double u;
    int t, failures = 0;

    omnispin_mpc_reset(&state);
    for (t = 0; t < OMNISPIN_MPC_EXAMPLE_STEPS; ++t) {
        char* out = line;
        const int status =
            omnispin_mpc_step(&state, &work, omnispin_mpc_example_inputs[t], reference, &u);
        failures += status < 0;
        *out++ = 's';
        *out++ = ' ';
        out = put_hex(out, (uint64_t)(uint32_t)status, 8);
        out = put_double(out, u);
        out = put_double(out, state.U[OMNISPIN_MPC_N_HORIZON - 1]);
        *out++ = '\n';
        *out = '\0';
        EMIT(line);
    }
    EMIT(failures == 0 ? "done\n" : "done with errors\n");
    return failures == 0 ? 0 : 1;
}
