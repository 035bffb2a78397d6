/*
 * Example: run the wrench observer along the recorded desired wrenches, estimates and sent
 * commands of omnispin_observer_example_inputs.h from a reset state, and print one line per
 * step: the status, then the wrench it returns and the external wrench it estimates (12
 * doubles) as the hexadecimal bit patterns of their doubles (exact, and the same text on every
 * target). After each step the recorded command is passed to omnispin_observer_sent, as a
 * flight computer does with a compensation after the observer. The first line gives the sizes
 * of the state and the workspace on this target. On the host it prints to stdout; built with
 * -DOMNISPIN_SEMIHOSTING (Cortex-M7 under qemu) through semihosting.
 */
#include "omnispin_example_output.h"
#include "omnispin_observer.h"
#include "omnispin_observer_example_inputs.h"

int main(void)
{
    static omnispin_observer_state state;
    static omnispin_observer_workspace work;
    char line[32 + 17 * 2 * OMNISPIN_OBSERVER_WRENCH];
    double wrench[OMNISPIN_OBSERVER_WRENCH], external[OMNISPIN_OBSERVER_WRENCH];
    int t, i, failures = 0;
    char* out = line;

    out = put_hex(out, (uint64_t)sizeof state, 8);
    *out++ = ' ';
    out = put_hex(out, (uint64_t)sizeof work, 8);
    *out = '\0';
    EMIT("sizes ");
    EMIT(line);
    EMIT("\n");
    omnispin_observer_reset(&state);
    for (t = 0; t < OMNISPIN_OBSERVER_EXAMPLE_STEPS; ++t) {
        const int status = omnispin_observer_step(&state, &work,
                                                  omnispin_observer_example_wrenches_des[t],
                                                  omnispin_observer_example_estimates[t], wrench);
        failures += status < 0;
        failures += omnispin_observer_sent(&state, omnispin_observer_example_wrenches_sent[t]) < 0;
        omnispin_observer_external_wrench(&state, external);
        out = line;
        *out++ = 's';
        *out++ = ' ';
        out = put_hex(out, (uint64_t)(uint32_t)status, 8);
        for (i = 0; i < OMNISPIN_OBSERVER_WRENCH; ++i) out = put_double(out, wrench[i]);
        for (i = 0; i < OMNISPIN_OBSERVER_WRENCH; ++i) out = put_double(out, external[i]);
        *out++ = '\n';
        *out = '\0';
        EMIT(line);
    }
    EMIT(failures == 0 ? "done\n" : "done with errors\n");
    return failures == 0 ? 0 : 1;
}
