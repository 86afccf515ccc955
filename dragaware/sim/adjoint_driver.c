/* Flight gradient driver (reverse mode): flies each flight through its samples like
 * rollout_driver.c (noiseless, same schedule, same crash rule), keeping its states, then walks the
 * samples backwards with ADJ_FN(x, coef, tau, sqrt_rho, lambda, weight) -> (adj_x, adj_coef), the
 * derivatives of lambda' x_next + weight |r|^2 at that sample. weight is 1 for every counted
 * sample; the last counted sample of a crashed flight carries the remaining samples too (the crash
 * rule extrapolates its cost). Returns per flight the cost (as the rollout labels it), the position
 * error, the crash flag, d cost / d coef for every segment (m x n_coef, added over its samples) and
 * d cost / d x0. Prepended at build time: the generated STEP_FN (the closed-loop step) and ADJ_FN,
 * and the #defines N_STATE, N_SAMPLE, IDX_TRACKING, IDX_EFFORT, IDX_POSITION_ERROR and the work sizes
 * SZ_ARG, SZ_RES, SZ_IW, SZ_W (the larger of the two functions'), and crash_rule.c. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

int dragaware_adjoint(long long n_flights, int threads, int m, int n_coef, const double* coef, const int* segment,
                      const double* local_time, const long long* n_total, long long k_max, const double* x0,
                      double speed_limit, double rate_limit, double rho, double* value, double* position_error,
                      unsigned char* crashed, double* grad_coef, double* grad_x0) {
  int failed = 0;
  const double sqrt_rho = sqrt(rho);
  static const double zero_noise[4] = {0, 0, 0, 0};
  #pragma omp parallel num_threads(threads) reduction(|:failed)
  {
    const casadi_real* arg[SZ_ARG];
    casadi_real* res[SZ_RES];
    casadi_int iw[SZ_IW > 0 ? SZ_IW : 1];
    double* w = (double*)malloc(sizeof(double) * (SZ_W > 0 ? SZ_W : 1));
    double* xs = (double*)malloc(sizeof(double) * N_STATE * (k_max + 1));
    unsigned char* counted = (unsigned char*)malloc(k_max > 0 ? k_max : 1);
    double smp[N_SAMPLE], lam[N_STATE], adj_x[N_STATE], adj_c[64];
    long long b;
    if (!w || !xs || !counted || n_coef > 64) failed = 1;
    #pragma omp for schedule(dynamic, 1)
    for (b = 0; b < n_flights; ++b) {
      if (failed) continue;
      const int* seg_b = segment + b * k_max;
      const double* tau_b = local_time + b * k_max;
      const double* coef_b = coef + b * m * n_coef;
      double* gc = grad_coef + b * m * n_coef;
      double cost = 0.0, pos = 0.0, last_cost = UNFLOWN_SAMPLE_COST, last_pos = UNFLOWN_SAMPLE_COST;
      long long flown = 0, k_end = n_total[b], last_counted = -1, extra = 0;
      crashed[b] = 0;
      memcpy(xs, x0 + b * N_STATE, sizeof(double) * N_STATE);
      for (long long k = 0; k < n_total[b]; ++k) {
        double* x = xs + k * N_STATE;
        arg[0] = x; arg[1] = coef_b + seg_b[k] * n_coef; arg[2] = tau_b + k; arg[3] = zero_noise;
        res[0] = xs + (k + 1) * N_STATE; res[1] = smp;
        counted[k] = 0;
        if (STEP_FN(arg, res, iw, w, 0)) { failed = 1; break; }
        int finite = all_finite(x, N_STATE) && all_finite(smp, N_SAMPLE);
        int unsafe = !finite || beyond_limits(x, speed_limit, rate_limit);
        if (finite) {
          last_cost = smp[IDX_TRACKING] + rho * smp[IDX_EFFORT];
          cost += last_cost;
          last_pos = smp[IDX_POSITION_ERROR];
          pos += last_pos;
          last_counted = k;
          counted[k] = 1;
          flown += 1;
        }
        if (unsafe) {
          extra = n_total[b] - flown;
          cost += last_cost * (double)extra;
          pos += last_pos * (double)extra;
          crashed[b] = 1;
          k_end = k + 1;
          break;
        }
      }
      value[b] = cost;
      position_error[b] = pos;
      memset(gc, 0, sizeof(double) * m * n_coef);
      memset(lam, 0, sizeof(lam));
      for (long long k = k_end - 1; k >= 0 && !failed; --k) {
        /* a sample that was not counted (non-finite) carries no cost; after the last counted one
           nothing is counted, so nothing flows back from there */
        if (k > last_counted) continue;
        double weight = counted[k] ? 1.0 + (k == last_counted ? (double)extra : 0.0) : 0.0;
        arg[0] = xs + k * N_STATE; arg[1] = coef_b + seg_b[k] * n_coef; arg[2] = tau_b + k; arg[3] = &sqrt_rho;
        arg[4] = lam; arg[5] = &weight;
        res[0] = adj_x; res[1] = adj_c;
        if (ADJ_FN(arg, res, iw, w, 0)) { failed = 1; break; }
        double* g_seg = gc + seg_b[k] * n_coef;
        for (int i = 0; i < n_coef; ++i) g_seg[i] += adj_c[i];
        memcpy(lam, adj_x, sizeof(lam));
      }
      memcpy(grad_x0 + b * N_STATE, lam, sizeof(lam));
    }
    free(w);
    free(xs);
    free(counted);
  }
  return failed;
}
