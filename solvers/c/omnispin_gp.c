/*
 * GP-compensated wrench command: the solver of omnispin_gp.h.
 *
 * Thesis Part B1: posterior mean and variance (5.12)-(5.13) of independent GPs with the
 * squared-exponential ARD kernel (5.14); the compensation problem (5.15)-(5.18) solved by a
 * projected Levenberg-Marquardt iteration with at most max_iterations model evaluations after
 * the warm start; the acceptance rule of section 5.3; the uncertainty filter (5.19)-(5.20).
 * The Python reference implementation is omnispin.solvers.compensation (same algorithm, same
 * order of decisions); tests check that both agree to 1e-12.
 */
#include "omnispin_gp.h"

#include <math.h>
#include <stddef.h>

#include "omnispin_gp_model.h"

#define NW OMNISPIN_GP_WRENCH
#define NP OMNISPIN_GP_N_POINTS
#define NO OMNISPIN_GP_N_OUTPUTS
#define MMAX OMNISPIN_GP_LOCAL_POINTS_MAX
/* The local variance never conditions on more than the model's points: its arrays' size. */
#define MSIZE (MMAX < NP ? MMAX : NP)

/* One iterate of the solver: dW on the modelled components and what the model says there. */
typedef struct {
    double d[NO];      /* dW on the modelled components */
    double r[NO];      /* residual mu(W_des + dW) + dW of (5.17) */
    double jr[NO][NO]; /* d r / d d */
    double cost;       /* |r|^2, (5.18) */
    double f;          /* cost + regularization; +Inf when not finite */
    double k[NO][NP];  /* kernel vectors k_l(W_des + dW, X), reused by the variance */
} iterate;

void omnispin_gp_default_settings(omnispin_gp_settings* settings)
{
    int j;
    static const double wmin[NW] = OMNISPIN_GP_DEFAULT_WRENCH_MIN;
    static const double wmax[NW] = OMNISPIN_GP_DEFAULT_WRENCH_MAX;
    if (settings == NULL) {
        return;
    }
    settings->filter_gain = OMNISPIN_GP_DEFAULT_FILTER_GAIN;
    settings->sigmoid_slope = OMNISPIN_GP_DEFAULT_SIGMOID_SLOPE;
    settings->sigma_threshold = OMNISPIN_GP_DEFAULT_SIGMA_THRESHOLD;
    settings->accept_cost = OMNISPIN_GP_DEFAULT_ACCEPT_COST;
    settings->gradient_tolerance = OMNISPIN_GP_DEFAULT_GRADIENT_TOLERANCE;
    settings->damping = OMNISPIN_GP_DEFAULT_DAMPING;
    settings->regularization = OMNISPIN_GP_DEFAULT_REGULARIZATION;
    settings->wrench_limit = OMNISPIN_GP_DEFAULT_WRENCH_LIMIT;
    for (j = 0; j < NW; ++j) {
        settings->wrench_min[j] = wmin[j];
        settings->wrench_max[j] = wmax[j];
    }
    settings->max_iterations = OMNISPIN_GP_DEFAULT_MAX_ITERATIONS;
    settings->use_bounds = OMNISPIN_GP_DEFAULT_USE_BOUNDS;
    settings->variance_mode = OMNISPIN_GP_DEFAULT_VARIANCE_MODE;
    settings->local_points = OMNISPIN_GP_DEFAULT_LOCAL_POINTS;
}

int omnispin_gp_check_settings(const omnispin_gp_settings* s)
{
    int j;
    if (s == NULL) {
        return OMNISPIN_GP_INVALID_SETTINGS;
    }
    if (!(s->filter_gain >= 0.0 && s->filter_gain < 1.0) ||
        !(s->sigmoid_slope > 0.0 && isfinite(s->sigmoid_slope)) ||
        !(s->sigma_threshold >= 0.0 && isfinite(s->sigma_threshold)) ||
        !(s->accept_cost > 0.0 && isfinite(s->accept_cost)) ||
        !(s->gradient_tolerance >= 0.0 && isfinite(s->gradient_tolerance)) ||
        !(s->damping > 0.0 && s->damping <= 1e6) ||
        !(s->regularization >= 0.0 && s->regularization <= 1e6) ||
        !(s->wrench_limit > 0.0 && s->wrench_limit <= 1e150) ||
        s->max_iterations < 0 || s->max_iterations > 100 ||
        (s->use_bounds != 0 && s->use_bounds != 1)) {
        return OMNISPIN_GP_INVALID_SETTINGS;
    }
    if (s->variance_mode == OMNISPIN_GP_VARIANCE_EXACT) {
        if (!OMNISPIN_GP_HAVE_CHOLESKY) {
            return OMNISPIN_GP_INVALID_SETTINGS;
        }
    } else if (s->variance_mode == OMNISPIN_GP_VARIANCE_LOCAL) {
        if (s->local_points < 1 || s->local_points > MMAX) {
            return OMNISPIN_GP_INVALID_SETTINGS;
        }
    } else {
        return OMNISPIN_GP_INVALID_SETTINGS;
    }
    if (s->use_bounds) {
        for (j = 0; j < NW; ++j) {
            if (!(isfinite(s->wrench_min[j]) && isfinite(s->wrench_max[j]) &&
                  s->wrench_min[j] <= s->wrench_max[j])) {
                return OMNISPIN_GP_INVALID_SETTINGS;
            }
        }
    }
    return OMNISPIN_GP_ACCEPTED;
}

void omnispin_gp_reset(omnispin_gp_state* state)
{
    int j;
    if (state == NULL) {
        return;
    }
    for (j = 0; j < NW; ++j) {
        state->delta_w[j] = 0.0;
    }
}

/*
 * Kernel vectors, posterior mean (5.12) and its Jacobian at xi, in three passes over the
 * points (squared distances, exponentials, sums) so that nothing is live across the calls
 * of exp.
 */
static void evaluate(const double xi[NW], double mu[NO], double jac[NO][NW], double k[NO][NP])
{
    int i, j, l;
    for (i = 0; i < NP; ++i) {
        double d2[NW];
        for (j = 0; j < NW; ++j) {
            const double d = xi[j] - omnispin_gp_X[i][j];
            d2[j] = d * d;
        }
        for (l = 0; l < NO; ++l) {
            double r = 0.0;
            for (j = 0; j < NW; ++j) {
                r += omnispin_gp_inv_lengthscale2[l][j] * d2[j];
            }
            k[l][i] = -0.5 * r;
        }
    }
    for (l = 0; l < NO; ++l) {
        const double sf2 = omnispin_gp_signal_variance[l];
        for (i = 0; i < NP; ++i) {
            k[l][i] = sf2 * exp(k[l][i]);
        }
    }
    for (l = 0; l < NO; ++l) {
        double acc[NW] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, sum = 0.0;
        for (i = 0; i < NP; ++i) {
            const double c = omnispin_gp_alpha[l][i] * k[l][i];
            sum += c;
            for (j = 0; j < NW; ++j) {
                acc[j] += c * (xi[j] - omnispin_gp_X[i][j]);
            }
        }
        mu[l] = sum + omnispin_gp_mean[l];
        for (j = 0; j < NW; ++j) {
            jac[l][j] = -omnispin_gp_inv_lengthscale2[l][j] * acc[j];
        }
    }
}

static int all_finite(const double x[NW])
{
    int j;
    for (j = 0; j < NW; ++j) {
        if (!isfinite(x[j])) {
            return 0;
        }
    }
    return 1;
}

int omnispin_gp_mean_jacobian(const double xi[NW], double mean[NO], double jacobian[NO * NW])
{
    double jac[NO][NW], k[NO][NP];
    int j, l;
    if (!all_finite(xi)) {
        for (l = 0; l < NO; ++l) {
            mean[l] = 0.0;
            for (j = 0; j < NW; ++j) {
                jacobian[l * NW + j] = 0.0;
            }
        }
        return OMNISPIN_GP_NONFINITE_INPUT;
    }
    evaluate(xi, mean, jac, k);
    for (l = 0; l < NO; ++l) {
        for (j = 0; j < NW; ++j) {
            jacobian[l * NW + j] = jac[l][j];
        }
    }
    return OMNISPIN_GP_ACCEPTED;
}

/* Variance (5.13) from the stored Cholesky factor (column-major packed): sf2 + sn2 - |L^-1 k|^2 */
static double variance_exact(int l, const double k[NP])
{
#if OMNISPIN_GP_HAVE_CHOLESKY
    double v[NP], sum = 0.0;
    const double* column = omnispin_gp_cholesky[l];
    int i, j;
    for (i = 0; i < NP; ++i) {
        v[i] = k[i];
    }
    for (j = 0; j < NP; ++j) {
        const double vj = v[j] / column[0];
        sum += vj * vj;
        for (i = j + 1; i < NP; ++i) {
            v[i] -= column[i - j] * vj;
        }
        column += NP - j;
    }
    return omnispin_gp_signal_variance[l] + omnispin_gp_noise_variance[l] - sum;
#else
    (void)l;
    (void)k;
    return omnispin_gp_signal_variance[l] + omnispin_gp_noise_variance[l];
#endif
}

/*
 * Variance (5.13) conditioned only on the m points with the largest k_l (ties: lower index):
 * an upper bound of the exact variance (conditioning on less data never lowers it).
 */
static double variance_local(int l, const double k[NP], int m)
{
    /* zero-initialised: GCC cannot see that only the first count entries are read */
    int idx[MSIZE] = {0}, count = 0, a, b, p, j;
    double val[MSIZE] = {0.0}, chol[MSIZE * (MSIZE + 1) / 2], v[MSIZE], sum = 0.0;
    const double sf2 = omnispin_gp_signal_variance[l];
    const double prior = sf2 + omnispin_gp_noise_variance[l];
    int i;
    if (m > NP) {
        m = NP;
    }
    for (i = 0; i < NP; ++i) {
        const double kv = k[i];
        if (count == m && !(kv > val[m - 1])) {
            continue;
        }
        p = count < m ? count : m - 1;
        while (p > 0 && val[p - 1] < kv) {
            val[p] = val[p - 1];
            idx[p] = idx[p - 1];
            --p;
        }
        val[p] = kv;
        idx[p] = i;
        if (count < m) {
            ++count;
        }
    }
    for (a = 1; a < m; ++a) { /* ascending index order */
        const int key = idx[a];
        b = a;
        while (b > 0 && idx[b - 1] > key) {
            idx[b] = idx[b - 1];
            --b;
        }
        idx[b] = key;
    }
    /* Row-major packed lower Cholesky factor of K_SS + sn2 I, built row by row. */
    for (a = 0; a < m; ++a) {
        double* row = chol + a * (a + 1) / 2;
        for (b = 0; b <= a; ++b) {
            const double* rowb = chol + b * (b + 1) / 2;
            double s;
            if (a == b) {
                s = prior;
            } else {
                double r = 0.0;
                for (j = 0; j < NW; ++j) {
                    const double d = omnispin_gp_X[idx[a]][j] - omnispin_gp_X[idx[b]][j];
                    r += omnispin_gp_inv_lengthscale2[l][j] * (d * d);
                }
                s = sf2 * exp(-0.5 * r);
            }
            for (j = 0; j < b; ++j) {
                s -= row[j] * rowb[j];
            }
            if (a == b) {
                if (!(s > 0.0)) {
                    return prior; /* not positive definite in floating point: no information */
                }
                row[a] = sqrt(s);
            } else {
                row[b] = s / rowb[b];
            }
        }
    }
    for (a = 0; a < m; ++a) {
        const double* row = chol + a * (a + 1) / 2;
        double s = k[idx[a]];
        for (j = 0; j < a; ++j) {
            s -= row[j] * v[j];
        }
        v[a] = s / row[a];
        sum += v[a] * v[a];
    }
    return prior - sum;
}

static double variance_of(int l, const double k[NP], int mode, int local_points)
{
    return mode == OMNISPIN_GP_VARIANCE_LOCAL ? variance_local(l, k, local_points)
                                              : variance_exact(l, k);
}

int omnispin_gp_variance(const double xi[NW], int variance_mode, int local_points,
                         double variance[NO])
{
    double mu[NO], jac[NO][NW], k[NO][NP];
    int l, status = OMNISPIN_GP_ACCEPTED;
    if ((variance_mode == OMNISPIN_GP_VARIANCE_EXACT && !OMNISPIN_GP_HAVE_CHOLESKY) ||
        (variance_mode == OMNISPIN_GP_VARIANCE_LOCAL &&
         (local_points < 1 || local_points > MMAX)) ||
        (variance_mode != OMNISPIN_GP_VARIANCE_EXACT &&
         variance_mode != OMNISPIN_GP_VARIANCE_LOCAL)) {
        status = OMNISPIN_GP_INVALID_SETTINGS;
    } else if (!all_finite(xi)) {
        status = OMNISPIN_GP_NONFINITE_INPUT;
    }
    if (status != OMNISPIN_GP_ACCEPTED) {
        for (l = 0; l < NO; ++l) {
            variance[l] = omnispin_gp_signal_variance[l] + omnispin_gp_noise_variance[l];
        }
        return status;
    }
    evaluate(xi, mu, jac, k);
    for (l = 0; l < NO; ++l) {
        variance[l] = variance_of(l, k[l], variance_mode, local_points);
    }
    return OMNISPIN_GP_ACCEPTED;
}

static double clip(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

/* Evaluate the iterate at dW = d (modelled components). */
static void evaluate_iterate(const omnispin_gp_settings* s, const double wdes[NW],
                             const double d[NO], iterate* it)
{
    double xi[NW], mu[NO], jac[NO][NW], reg = 0.0;
    int c, e;
    for (c = 0; c < NW; ++c) {
        xi[c] = wdes[c];
    }
    for (c = 0; c < NO; ++c) {
        it->d[c] = d[c];
        xi[omnispin_gp_output_index[c]] += d[c];
    }
    evaluate(xi, mu, jac, it->k);
    it->cost = 0.0;
    for (c = 0; c < NO; ++c) {
        const double w = xi[omnispin_gp_output_index[c]];
        it->r[c] = mu[c] + d[c];
        it->cost += it->r[c] * it->r[c];
        reg += w * w;
        for (e = 0; e < NO; ++e) {
            it->jr[c][e] = jac[c][omnispin_gp_output_index[e]] + (c == e ? 1.0 : 0.0);
        }
    }
    it->f = it->cost + s->regularization * reg;
    if (!isfinite(it->f)) {
        it->f = INFINITY;
    }
}

/* Solve (H + lambda I) x = b for symmetric positive definite H (NO x NO); 0 on failure. */
static int solve_damped(double h[NO][NO], double lambda, const double b[NO], double x[NO])
{
    double l[NO][NO];
    int i, j, q;
    for (i = 0; i < NO; ++i) {
        for (j = 0; j <= i; ++j) {
            double s = h[i][j] + (i == j ? lambda : 0.0);
            for (q = 0; q < j; ++q) {
                s -= l[i][q] * l[j][q];
            }
            if (i == j) {
                if (!(s > 0.0) || !isfinite(s)) {
                    return 0;
                }
                l[i][i] = sqrt(s);
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    for (i = 0; i < NO; ++i) {
        double s = b[i];
        for (q = 0; q < i; ++q) {
            s -= l[i][q] * x[q];
        }
        x[i] = s / l[i][i];
    }
    for (i = NO - 1; i >= 0; --i) {
        double s = x[i];
        for (q = i + 1; q < NO; ++q) {
            s -= l[q][i] * x[q];
        }
        x[i] = s / l[i][i];
    }
    for (i = 0; i < NO; ++i) {
        if (!isfinite(x[i])) {
            return 0;
        }
    }
    return 1;
}

static void finish(omnispin_gp_info* info, int status, int iterations, double cost, double sigma,
                   double beta, const double dstar[NW])
{
    int j;
    if (info == NULL) {
        return;
    }
    info->status = status;
    info->iterations = iterations;
    info->cost = cost;
    info->sigma = sigma;
    info->beta = beta;
    for (j = 0; j < NW; ++j) {
        info->delta_w_star[j] = dstar[j];
    }
}

int omnispin_gp_compensate(const omnispin_gp_settings* s, omnispin_gp_state* state,
                           const double wrench_des[NW], double delta_w[NW],
                           omnispin_gp_info* info)
{
    iterate buffers[2];
    iterate *cur = &buffers[0], *cand = &buffers[1], *swap;
    double wdes[NW], prev[NW]; /* copies: delta_w may overlap wrench_des or the state */
    double lo[NO], hi[NO], d[NO], g[NO], h[NO][NO], step[NO], dstar[NW];
    double lambda, sigma = 0.0, beta = 0.0, z;
    int c, e, j, l, iterations = 0, status;

    for (j = 0; j < NW; ++j) {
        dstar[j] = 0.0;
    }
    if (delta_w == NULL) {
        finish(info, OMNISPIN_GP_INVALID_SETTINGS, 0, 0.0, 0.0, 0.0, dstar);
        return OMNISPIN_GP_INVALID_SETTINGS;
    }
    if (state == NULL || wrench_des == NULL ||
        omnispin_gp_check_settings(s) != OMNISPIN_GP_ACCEPTED) {
        for (j = 0; j < NW; ++j) {
            delta_w[j] = 0.0;
        }
        omnispin_gp_reset(state);
        finish(info, OMNISPIN_GP_INVALID_SETTINGS, 0, 0.0, 0.0, 0.0, dstar);
        return OMNISPIN_GP_INVALID_SETTINGS;
    }
    for (j = 0; j < NW; ++j) {
        wdes[j] = wrench_des[j];
        prev[j] = state->delta_w[j];
    }
    for (j = 0; j < NW; ++j) {
        delta_w[j] = 0.0;
    }
    status = OMNISPIN_GP_ACCEPTED;
    for (j = 0; j < NW; ++j) {
        if (!isfinite(wdes[j]) || !isfinite(prev[j])) {
            status = OMNISPIN_GP_NONFINITE_INPUT;
        }
    }
    if (status == OMNISPIN_GP_ACCEPTED) {
        for (j = 0; j < NW; ++j) {
            if (fabs(wdes[j]) > s->wrench_limit || fabs(prev[j]) > s->wrench_limit) {
                status = OMNISPIN_GP_OUT_OF_RANGE;
            }
        }
    }
    if (status != OMNISPIN_GP_ACCEPTED) {
        omnispin_gp_reset(state);
        finish(info, status, 0, 0.0, 0.0, 0.0, dstar);
        return status;
    }

    /* Box on dW: W_min <= W_des + dW <= W_max, widened to contain dW = 0. */
    for (c = 0; c < NO; ++c) {
        const int m = omnispin_gp_output_index[c];
        if (s->use_bounds) {
            lo[c] = s->wrench_min[m] - wdes[m];
            hi[c] = s->wrench_max[m] - wdes[m];
            lo[c] = lo[c] < 0.0 ? lo[c] : 0.0;
            hi[c] = hi[c] > 0.0 ? hi[c] : 0.0;
        } else {
            lo[c] = -INFINITY;
            hi[c] = INFINITY;
        }
        d[c] = clip(prev[m], lo[c], hi[c]);
    }

    /* Projected Levenberg-Marquardt on (5.18), warm-started at dW_prev. */
    evaluate_iterate(s, wdes, d, cur);
    lambda = s->damping;
    while (iterations < s->max_iterations) {
        double gmax = 0.0;
        for (c = 0; c < NO; ++c) {
            double gc = s->regularization * (wdes[omnispin_gp_output_index[c]] + cur->d[c]);
            for (e = 0; e < NO; ++e) {
                gc += cur->jr[e][c] * cur->r[e];
            }
            g[c] = gc;
            if ((cur->d[c] <= lo[c] && gc > 0.0) || (cur->d[c] >= hi[c] && gc < 0.0)) {
                gc = 0.0;
            }
            gc = fabs(gc);
            gmax = gc > gmax ? gc : gmax;
        }
        if (!(gmax > s->gradient_tolerance)) {
            break;
        }
        for (c = 0; c < NO; ++c) {
            for (e = 0; e < NO; ++e) {
                double hce = c == e ? s->regularization : 0.0;
                for (l = 0; l < NO; ++l) {
                    hce += cur->jr[l][c] * cur->jr[l][e];
                }
                h[c][e] = hce;
            }
            g[c] = -g[c];
        }
        ++iterations;
        if (!solve_damped(h, lambda, g, step)) {
            lambda *= 10.0;
            continue;
        }
        for (c = 0; c < NO; ++c) {
            d[c] = clip(cur->d[c] + step[c], lo[c], hi[c]);
        }
        evaluate_iterate(s, wdes, d, cand);
        if (cand->f < cur->f) {
            swap = cur;
            cur = cand;
            cand = swap;
            lambda *= 0.1;
        } else {
            lambda *= 10.0;
        }
    }

    /* Acceptance rule of section 5.3. */
    if (cur->cost < s->accept_cost) {
        status = OMNISPIN_GP_ACCEPTED;
    } else {
        for (c = 0; c < NO; ++c) {
            d[c] = 0.0;
        }
        evaluate_iterate(s, wdes, d, cand);
        if (cand->f <= cur->f) {
            swap = cur;
            cur = cand;
            cand = swap;
            status = OMNISPIN_GP_ZERO;
        } else {
            status = OMNISPIN_GP_BEST_EFFORT;
        }
    }
    for (c = 0; c < NO; ++c) {
        dstar[omnispin_gp_output_index[c]] = cur->d[c];
    }

    /* Uncertainty filter (5.19)-(5.20), sigma = largest posterior std at W_des + dW*. */
    for (l = 0; l < NO; ++l) {
        const double var = variance_of(l, cur->k[l], s->variance_mode, s->local_points);
        const double sd = var > 0.0 ? sqrt(var) : 0.0;
        sigma = sd > sigma ? sd : sigma;
    }
    z = s->sigmoid_slope * (sigma - s->sigma_threshold);
    if (z >= 0.0) {
        beta = 1.0 / (1.0 + exp(-z));
    } else {
        const double ez = exp(z);
        beta = ez / (1.0 + ez);
    }
    for (c = 0; c < NO; ++c) {
        const int m = omnispin_gp_output_index[c];
        const double filtered =
            s->filter_gain * beta * prev[m] + (1.0 - beta) * cur->d[c];
        delta_w[m] = clip(filtered, lo[c], hi[c]);
    }
    for (j = 0; j < NW; ++j) {
        if (!isfinite(delta_w[j]) || !isfinite(dstar[j])) {
            status = OMNISPIN_GP_NUMERICAL_FAILURE;
        }
    }
    if (!isfinite(sigma) || !isfinite(beta) || !isfinite(cur->cost)) {
        status = OMNISPIN_GP_NUMERICAL_FAILURE;
    }
    if (status == OMNISPIN_GP_NUMERICAL_FAILURE) {
        for (j = 0; j < NW; ++j) {
            delta_w[j] = 0.0;
            dstar[j] = 0.0;
        }
        omnispin_gp_reset(state);
        finish(info, status, iterations, 0.0, 0.0, 0.0, dstar);
        return status;
    }
    for (j = 0; j < NW; ++j) {
        state->delta_w[j] = delta_w[j];
    }
    finish(info, status, iterations, cur->cost, sigma, beta, dstar);
    return status;
}

void omnispin_gp_run(const omnispin_gp_settings* settings, omnispin_gp_state* state,
                     const double* wrench_des, int n, double* delta_w, int* status,
                     int* iterations, double* sigma, double* beta)
{
    omnispin_gp_info info;
    int t;
    for (t = 0; t < n; ++t) {
        const ptrdiff_t row = (ptrdiff_t)NW * t; /* no int overflow for long sequences */
        const int code = omnispin_gp_compensate(settings, state, wrench_des + row,
                                                delta_w + row, &info);
        if (status != NULL) {
            status[t] = code;
        }
        if (iterations != NULL) {
            iterations[t] = info.iterations;
        }
        if (sigma != NULL) {
            sigma[t] = info.sigma;
        }
        if (beta != NULL) {
            beta[t] = info.beta;
        }
    }
}
