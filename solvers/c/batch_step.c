/* Batched loop-step runner: advances many independent flights of one step Function.
 *
 * Filled in by omnispin.solvers.batch.BatchStep, which replaces the @NAME@ markers:
 *   @LANES@  flights evaluated per vector instruction
 *   @NX@ @NP@ @NW@ @NY@  sizes of the state, parameters, noise and record of one flight
 *   @NOISE@  the draw calls of the noise groups (see draw_group below)
 *   @BODY@   the step Function's instructions as a lane-parallel loop (codegen.simd_body),
 *            or a loop over the lanes calling CasADi's C of the step, inserted at the
 *            GENERATED marker above the step
 *
 * The step is x_next, y, ok = step(x, p, w, k): state, parameters, standard normal samples
 * and the tick counter in; next state, record and a health flag out. A flight whose next
 * state is not finite or whose flag is 0 is stopped: its state is frozen, its records are
 * NaN from then on and alive[i] becomes 0.
 *
 * Noise is counter based: normal j of group g at sample s of flight i is the Box-Muller
 * transform of SplitMix64 hashes of (key_i ^ salt_g) + 2 (pairs_g s + j/2); a flight's
 * noise does not depend on how flights are batched or how a run is split into calls.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#define LANES @LANES@
#define NX @NX@
#define NP @NP@
#define NW @NW@
#define NY @NY@
#define TWO_PI 6.283185307179586

static inline uint64_t mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/* One Box-Muller pair per lane. The sine is taken from the cosine so that the loop needs
   only the vector log and cos of libmvec. */
__attribute__((noinline)) static void pair(const uint64_t *restrict key, uint64_t c,
                                           double *restrict a, double *restrict b) {
#pragma omp simd simdlen(LANES)
  for (int l = 0; l < LANES; ++l) {
    uint64_t h1 = mix64(key[l] + c), h2 = mix64(key[l] + c + 1);
    double u1 = ((double)(int64_t)(h1 >> 11) + 0.5) * 0x1.0p-53;
    double u2 = ((double)(int64_t)(h2 >> 11) + 0.5) * 0x1.0p-53;
    double r = sqrt(-2.0 * log(u1));
    double cs = cos(TWO_PI * u2);
    double sn = sqrt(fmax(1.0 - cs * cs, 0.0));
    a[l] = r * cs;
    b[l] = r * (u2 < 0.5 ? sn : -sn);
  }
}

/* Rows first..first+count-1 of w (lane-major) get the normals of sample s of one group. */
static void draw_group(const uint64_t *restrict key, uint64_t s, int first, int count,
                       double *restrict w) {
  double spare[LANES];
  int pairs = (count + 1) / 2;
  uint64_t c = 2 * (uint64_t)pairs * s;
  for (int j = 0; j < pairs; ++j) {
    double *a = w + (first + 2 * j) * LANES;
    double *b = 2 * j + 1 < count ? w + (first + 2 * j + 1) * LANES : spare;
    pair(key, c + 2 * (uint64_t)j, a, b);
  }
}

@GENERATED@

static void step(const double *restrict in0, const double *restrict in1,
                 const double *restrict in2, const double *restrict in3,
                 double *restrict out0, double *restrict out1, double *restrict out2) {
@BODY@
}

static inline int64_t nonfinite(double v) {
  uint64_t b;
  memcpy(&b, &v, sizeof b);
  return (b & 0x7FF0000000000000ULL) == 0x7FF0000000000000ULL;
}

/* Advances n flights by n_ticks steps from tick0; arrays are row-major per flight.
   rec (n_records x n x width) receives (x, y) after every stride-th step, or y alone when
   with_state is 0 (width NX + NY or NY). */
void omnispin_batch_run(int64_t n, int64_t n_ticks, int64_t tick0, int64_t stride,
                        int64_t with_state, double *state, const double *par,
                        const uint64_t *keys, const uint64_t *salts, int32_t *alive,
                        double *rec) {
  int64_t nxr = with_state ? NX : 0, width = nxr + NY;
  int64_t nb = (n + LANES - 1) / LANES;
#pragma omp parallel for schedule(dynamic, 1)
  for (int64_t b = 0; b < nb; ++b) {
    double x[(NX ? NX : 1) * LANES], xn[(NX ? NX : 1) * LANES];
    double p[(NP ? NP : 1) * LANES], w[(NW ? NW : 1) * LANES], y[(NY ? NY : 1) * LANES];
    double kk[LANES], okf[LANES];
    int64_t ok[LANES];
    for (int l = 0; l < LANES; ++l) {
      int64_t i = b * LANES + l;
      if (i >= n) i = n - 1;
      for (int k = 0; k < NX; ++k) x[k * LANES + l] = state[i * NX + k];
      for (int k = 0; k < NP; ++k) p[k * LANES + l] = par[i * NP + k];
      ok[l] = alive[i];
    }
@KEYS@
    for (int64_t k = 0; k < n_ticks; ++k) {
      int64_t t = tick0 + k;
@NOISE@
      for (int l = 0; l < LANES; ++l) kk[l] = (double)t;
      step(x, p, w, kk, xn, y, okf);
#pragma omp simd
      for (int l = 0; l < LANES; ++l) {
        int64_t nf = okf[l] == 0.0;
        for (int j = 0; j < NX; ++j) nf |= nonfinite(xn[j * LANES + l]);
        ok[l] = ok[l] & !nf;
      }
      for (int j = 0; j < NX; ++j) {
#pragma omp simd
        for (int l = 0; l < LANES; ++l)
          if (ok[l]) x[j * LANES + l] = xn[j * LANES + l];
      }
      if (stride > 0 && (k + 1) % stride == 0) {
        int64_t ri = (k + 1) / stride - 1;
        for (int l = 0; l < LANES; ++l) {
          int64_t i = b * LANES + l;
          if (i >= n) break;
          double *dst = rec + (ri * n + i) * width;
          for (int j = 0; j < nxr; ++j) dst[j] = x[j * LANES + l];
          for (int j = 0; j < NY; ++j) dst[nxr + j] = ok[l] ? y[j * LANES + l] : NAN;
        }
      }
    }
    for (int l = 0; l < LANES; ++l) {
      int64_t i = b * LANES + l;
      if (i >= n) break;
      for (int k = 0; k < NX; ++k) state[i * NX + k] = x[k * LANES + l];
      alive[i] = (int32_t)ok[l];
    }
  }
}
