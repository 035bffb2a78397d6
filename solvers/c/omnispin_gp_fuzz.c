/*
 * Fuzzing driver of the compensator (host, built with -fsanitize=address,undefined).
 *
 * usage: omnispin_gp_fuzz CASES SEED
 *
 * Calls omnispin_gp_compensate on CASES random inputs: wrenches near and far from the training
 * data, huge values, and components replaced by NaN, +-Inf, +-1e30, +-DBL_MAX and denormals;
 * random (also non-finite) states and random valid (and some invalid) settings. Checks that
 * every output is finite, the iteration count stays within the cap, a non-finite input gives
 * dW = 0 with OMNISPIN_GP_NONFINITE_INPUT, invalid settings give dW = 0 with
 * OMNISPIN_GP_INVALID_SETTINGS, beta is in [0, 1] and dW respects the box. Prints one line of
 * counts; exit status 1 on any violation.
 */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "omnispin_gp.h"
#include "omnispin_gp_fuzz_points.h" /* omnispin_gp_fuzz_X, omnispin_gp_fuzz_outputs */

static uint64_t rng_state;

static uint64_t next_u64(void)
{
    uint64_t z = (rng_state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static double uniform(void) { return (double)(next_u64() >> 11) * (1.0 / 9007199254740992.0); }

static int below(int n) { return (int)(next_u64() % (uint64_t)n); }

static double normal(void)
{
    const double u = uniform() + 1e-300, v = uniform();
    return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v);
}

static double special(void)
{
    switch (below(16)) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -INFINITY;
    case 3: return 1e30;
    case 4: return -1e30;
    case 5: return DBL_MAX;
    case 6: return -DBL_MAX;
    case 7: return DBL_MIN;
    case 8: return 4.9406564584124654e-324; /* smallest denormal */
    case 9: return -1e-310;                 /* denormal */
    case 10: return 0.0;
    case 11: return -0.0;
    case 12: return 1e150;
    case 13: return -2e6;
    case 14: return 1e-300;
    default: return -NAN;
    }
}

static long reported = 0;

/* Print the first violations (what broke, and the inputs) to stderr. */
static void report(const char* what, long t, int status, const double* wrench,
                   const omnispin_gp_settings* s)
{
    int j;
    if (reported++ >= 10) {
        return;
    }
    fprintf(stderr, "case %ld: %s (status %d, bounds %d, variance %d, regularization %g)\n  W =",
            t, what, status, s->use_bounds, s->variance_mode, s->regularization);
    for (j = 0; j < OMNISPIN_GP_WRENCH; ++j) {
        fprintf(stderr, " %.17g", wrench[j]);
    }
    fprintf(stderr, "\n");
}

static int finite_all(const double* x, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) {
            return 0;
        }
    }
    return 1;
}

static void random_settings(omnispin_gp_settings* s)
{
    int j;
    omnispin_gp_default_settings(s);
    if (below(5) != 0) {
        return;
    }
    s->filter_gain = uniform() * 0.999999;
    s->sigmoid_slope = pow(10.0, -3.0 + 6.0 * uniform());
    s->sigma_threshold = 10.0 * uniform();
    s->max_iterations = below(21);
    s->regularization = below(3) == 0 ? 0.0 : pow(10.0, -4.0 + 4.0 * uniform());
    s->damping = pow(10.0, -12.0 + 12.0 * uniform());
    s->wrench_limit = below(2) ? 1e6 : 1e150;
    s->gradient_tolerance = below(2) ? 0.0 : 1e-6;
    s->use_bounds = below(2);
    for (j = 0; j < OMNISPIN_GP_WRENCH; ++j) {
        const double centre = 10.0 * normal(), half = 5.0 * uniform();
        s->wrench_min[j] = centre - half;
        s->wrench_max[j] = centre + half;
    }
    s->variance_mode = OMNISPIN_GP_HAVE_CHOLESKY && below(2) ? OMNISPIN_GP_VARIANCE_EXACT
                                                             : OMNISPIN_GP_VARIANCE_LOCAL;
    s->local_points = 1 + below(OMNISPIN_GP_LOCAL_POINTS_MAX);
    if (below(50) == 0) { /* invalid */
        s->filter_gain = below(2) ? (double)NAN : 1.5;
    }
}

int main(int argc, char** argv)
{
    long cases, t, violations = 0, counts[7] = {0, 0, 0, 0, 0, 0, 0};
    int max_seen = 0;
    omnispin_gp_settings settings;
    omnispin_gp_state state;
    omnispin_gp_info info;
    double wrench[OMNISPIN_GP_WRENCH], delta_w[OMNISPIN_GP_WRENCH];

    if (argc != 3) {
        fprintf(stderr, "usage: %s CASES SEED\n", argv[0]);
        return 2;
    }
    cases = atol(argv[1]);
    rng_state = (uint64_t)strtoull(argv[2], NULL, 10);
    omnispin_gp_reset(&state);
    for (t = 0; t < cases; ++t) {
        int j, status, nonfinite, valid, kind = below(10);
        const int row = below(OMNISPIN_GP_N_POINTS);
        random_settings(&settings);
        valid = omnispin_gp_check_settings(&settings) == OMNISPIN_GP_ACCEPTED;
        for (j = 0; j < OMNISPIN_GP_WRENCH; ++j) {
            const double scale = j < 3 ? 1.0 : 0.1;
            if (kind < 5) {
                wrench[j] = omnispin_gp_fuzz_X[row][j] + scale * normal();
            } else if (kind < 7) {
                wrench[j] = 1e3 * (2.0 * uniform() - 1.0);
            } else if (kind < 8) {
                wrench[j] = (below(2) ? 1.0 : -1.0) * pow(10.0, 300.0 * uniform());
            } else {
                wrench[j] = below(3) == 0 ? special() : omnispin_gp_fuzz_X[row][j] + normal();
            }
        }
        switch (below(10)) {
        case 0:
            for (j = 0; j < OMNISPIN_GP_WRENCH; ++j) {
                state.delta_w[j] = normal();
            }
            break;
        case 1:
            state.delta_w[below(OMNISPIN_GP_WRENCH)] = special();
            break;
        default:
            break; /* keep the previous step's state (a warm-started sequence) */
        }
        nonfinite = !finite_all(wrench, OMNISPIN_GP_WRENCH) ||
                    !finite_all(state.delta_w, OMNISPIN_GP_WRENCH);
        status = omnispin_gp_compensate(&settings, &state, wrench, delta_w, &info);
        if (status < -4 || status > 2) {
            ++violations;
            report("unknown status", t, status, wrench, &settings);
            continue;
        }
        ++counts[status + 4];
        max_seen = info.iterations > max_seen ? info.iterations : max_seen;
        if (!finite_all(delta_w, OMNISPIN_GP_WRENCH) || !finite_all(state.delta_w, 6) ||
            !isfinite(info.sigma) || !isfinite(info.beta) || !isfinite(info.cost) ||
            !finite_all(info.delta_w_star, OMNISPIN_GP_WRENCH) || info.status != status ||
            info.iterations < 0 || !(info.beta >= 0.0 && info.beta <= 1.0) ||
            !(info.sigma >= 0.0)) {
            ++violations;
            report("non-finite or out-of-range output", t, status, wrench, &settings);
        }
        if (!valid) {
            if (status != OMNISPIN_GP_INVALID_SETTINGS) {
                ++violations;
                report("invalid settings accepted", t, status, wrench, &settings);
            }
            for (j = 0; j < OMNISPIN_GP_WRENCH; ++j) {
                violations += delta_w[j] != 0.0;
            }
            omnispin_gp_reset(&state);
            continue;
        }
        if (info.iterations > settings.max_iterations) {
            ++violations;
            report("iteration cap exceeded", t, status, wrench, &settings);
        }
        if (nonfinite) {
            int nonzero = status != OMNISPIN_GP_NONFINITE_INPUT;
            for (j = 0; j < OMNISPIN_GP_WRENCH; ++j) {
                nonzero += delta_w[j] != 0.0 || state.delta_w[j] != 0.0;
            }
            if (nonzero) {
                violations += nonzero;
                report("non-finite input not rejected", t, status, wrench, &settings);
            }
        }
        if (status >= 0 && settings.use_bounds) {
            for (j = 0; j < OMNISPIN_GP_N_OUTPUTS; ++j) {
                const int m = omnispin_gp_fuzz_outputs[j];
                double lo = settings.wrench_min[m] - wrench[m];
                double hi = settings.wrench_max[m] - wrench[m];
                lo = lo < 0.0 ? lo : 0.0;
                hi = hi > 0.0 ? hi : 0.0;
                if (!(delta_w[m] >= lo && delta_w[m] <= hi)) {
                    ++violations;
                    report("box violated", t, status, wrench, &settings);
                }
            }
        }
    }
    printf("cases %ld violations %ld max_iterations %d numerical_failure %ld invalid_settings %ld "
           "out_of_range %ld nonfinite_input %ld accepted %ld best_effort %ld zero %ld\n",
           cases, violations, max_seen, counts[0], counts[1], counts[2], counts[3], counts[4],
           counts[5], counts[6]);
    return violations == 0 ? 0 : 1;
}
