/*
 * The compensator as a CasADi external function (host builds), so that CasADi graphs, e.g. a
 * batched closed-loop step, call this compiled solver:
 *
 *   omnispin_gp_step(wrench_des[6], state[6], params[3]) -> (wrench_cmd[6], state_next[6])
 *
 * state is dW_prev, params = (filter_gain, sigmoid_slope, sigma_threshold); the other
 * settings are the generated defaults. Load with casadi.external("omnispin_gp_step", LIB).
 * A non-finite wrench_des gives wrench_cmd = wrench_des (dW = 0) and state_next = 0.
 */
#include "omnispin_gp.h"

typedef long long int omnispin_gp_casadi_int;

static const omnispin_gp_casadi_int sparsity_6[10] = {6, 1, 0, 6, 0, 1, 2, 3, 4, 5};
static const omnispin_gp_casadi_int sparsity_3[7] = {3, 1, 0, 3, 0, 1, 2};

int omnispin_gp_step(const double** arg, double** res, omnispin_gp_casadi_int* iw, double* w,
                     int mem);
omnispin_gp_casadi_int omnispin_gp_step_n_in(void);
omnispin_gp_casadi_int omnispin_gp_step_n_out(void);
const omnispin_gp_casadi_int* omnispin_gp_step_sparsity_in(omnispin_gp_casadi_int i);
const omnispin_gp_casadi_int* omnispin_gp_step_sparsity_out(omnispin_gp_casadi_int i);
const char* omnispin_gp_step_name_in(omnispin_gp_casadi_int i);
const char* omnispin_gp_step_name_out(omnispin_gp_casadi_int i);
int omnispin_gp_step_work(omnispin_gp_casadi_int* sz_arg, omnispin_gp_casadi_int* sz_res,
                          omnispin_gp_casadi_int* sz_iw, omnispin_gp_casadi_int* sz_w);

int omnispin_gp_step(const double** arg, double** res, omnispin_gp_casadi_int* iw, double* w,
                     int mem)
{
    omnispin_gp_settings settings;
    omnispin_gp_state state;
    double delta_w[OMNISPIN_GP_WRENCH];
    int j;
    (void)iw;
    (void)w;
    (void)mem;
    omnispin_gp_default_settings(&settings);
    if (arg[2] != 0) {
        settings.filter_gain = arg[2][0];
        settings.sigmoid_slope = arg[2][1];
        settings.sigma_threshold = arg[2][2];
    }
    for (j = 0; j < OMNISPIN_GP_WRENCH; ++j) {
        state.delta_w[j] = arg[1] != 0 ? arg[1][j] : 0.0;
    }
    omnispin_gp_compensate(&settings, &state, arg[0], delta_w, 0);
    for (j = 0; j < OMNISPIN_GP_WRENCH; ++j) {
        if (res[0] != 0) {
            res[0][j] = arg[0][j] + delta_w[j];
        }
        if (res[1] != 0) {
            res[1][j] = delta_w[j];
        }
    }
    return 0;
}

omnispin_gp_casadi_int omnispin_gp_step_n_in(void) { return 3; }

omnispin_gp_casadi_int omnispin_gp_step_n_out(void) { return 2; }

const omnispin_gp_casadi_int* omnispin_gp_step_sparsity_in(omnispin_gp_casadi_int i)
{
    return i == 2 ? sparsity_3 : (i == 0 || i == 1 ? sparsity_6 : 0);
}

const omnispin_gp_casadi_int* omnispin_gp_step_sparsity_out(omnispin_gp_casadi_int i)
{
    return i == 0 || i == 1 ? sparsity_6 : 0;
}

const char* omnispin_gp_step_name_in(omnispin_gp_casadi_int i)
{
    return i == 0 ? "wrench_des" : (i == 1 ? "state" : (i == 2 ? "params" : 0));
}

const char* omnispin_gp_step_name_out(omnispin_gp_casadi_int i)
{
    return i == 0 ? "wrench_cmd" : (i == 1 ? "state_next" : 0);
}

int omnispin_gp_step_work(omnispin_gp_casadi_int* sz_arg, omnispin_gp_casadi_int* sz_res,
                          omnispin_gp_casadi_int* sz_iw, omnispin_gp_casadi_int* sz_w)
{
    if (sz_arg) *sz_arg = 3;
    if (sz_res) *sz_res = 2;
    if (sz_iw) *sz_iw = 0;
    if (sz_w) *sz_w = 0;
    return 0;
}
