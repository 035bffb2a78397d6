/*
 * The smallest program that flies the compensator: one call on an input the compiler cannot
 * see. Linked for the Cortex-M7 within the flash and RAM budget (omnispin_gp_budget.ld) to
 * measure what the solver, its model data and the C library functions it needs occupy.
 */
#include "omnispin_gp.h"

volatile double omnispin_gp_footprint_input[OMNISPIN_GP_WRENCH];

int main(void)
{
    omnispin_gp_settings settings;
    omnispin_gp_state state;
    omnispin_gp_info info;
    double wrench[OMNISPIN_GP_WRENCH], delta_w[OMNISPIN_GP_WRENCH];
    int j;
    omnispin_gp_default_settings(&settings);
    omnispin_gp_reset(&state);
    for (j = 0; j < OMNISPIN_GP_WRENCH; ++j) {
        wrench[j] = omnispin_gp_footprint_input[j];
    }
    return omnispin_gp_compensate(&settings, &state, wrench, delta_w, &info) < 0;
}
