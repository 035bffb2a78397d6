/*
 * Example: run the Omav's pseudo-inverse allocation (5.8) (CasADi's generated
 * omav_pinv_allocation) with the vehicle's parameters of omav_pinv_allocation_params.h along the
 * recorded wrench commands of omnispin_allocation_example_inputs.h, and print one line per
 * call: the status (0, or -1 for a non-finite command), then the 18 actuator commands (12 rotor
 * thrusts, 6 tilts) as the hexadecimal bit patterns of their doubles. The first line gives the
 * sizes of the work arrays on this target. On the host it prints to stdout; built with
 * -DOMNISPIN_SEMIHOSTING (Cortex-M7 under qemu) through semihosting.
 */
#include "omnispin_example_output.h"
#include "omav_pinv_allocation.h"
#include "omav_pinv_allocation_params.h"
#include "omnispin_allocation_example_inputs.h"

#define N_U 18

int main(void)
{
    static const casadi_real* arg[OMNISPIN_ALLOCATION_SZ_ARG];
    static casadi_real* res[OMNISPIN_ALLOCATION_SZ_RES];
    static casadi_int iw[OMNISPIN_ALLOCATION_SZ_IW];
    static casadi_real w[OMNISPIN_ALLOCATION_SZ_W];
    char line[32 + 17 * N_U];
    double u[N_U], status;
    int t, i, failures = 0;
    char* out = line;

    out = put_hex(out, (uint64_t)(sizeof arg + sizeof res), 8);
    *out++ = ' ';
    out = put_hex(out, (uint64_t)(sizeof iw + sizeof w), 8);
    *out = '\0';
    EMIT("sizes ");
    EMIT(line);
    EMIT("\n");
    for (t = 0; t < OMNISPIN_ALLOCATION_EXAMPLE_STEPS; ++t) {
        arg[0] = omnispin_allocation_example_wrenches[t];
        arg[1] = omav_pinv_allocation_params;
        res[0] = u;
        res[1] = &status;
        failures += omav_pinv_allocation(arg, res, iw, w, 0) != 0;
        out = line;
        *out++ = 's';
        *out++ = ' ';
        out = put_hex(out, (uint64_t)(uint32_t)(int)status, 8);
        for (i = 0; i < N_U; ++i) {
            out = put_double(out, u[i]);
        }
        *out++ = '\n';
        *out = '\0';
        EMIT(line);
    }
    EMIT(failures == 0 ? "done\n" : "done with errors\n");
    return failures == 0 ? 0 : 1;
}
