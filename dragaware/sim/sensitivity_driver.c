/* Flight sensitivities driver: flies each flight through its samples like rollout_driver.c
 * (noiseless, same schedule, same crash rule) and carries, beside the state x, its derivative
 * S = dx/dz (N_STATE x ND, column-major) with respect to ND directions z of the decision vector.
 * SENS_FN(x, S, coef, G, tau, sqrt_rho) -> (x_next, sample, r, S_next, R) is one sample: G (n_coef x ND)
 * the derivative of the segment's coefficients, r the residuals whose squares sum to the sample's
 * cost (effort residuals scaled by sqrt_rho), R = dr/dz (N_RESIDUAL x ND).
 * Per flight it returns the cost sum_k (tracking_k + rho effort_k) exactly as the rollout labels
 * it, the position error, the crash flag, the gradient 2 sum_k R_k' r_k and (when gn is not NULL)
 * the Gauss-Newton matrix 2 sum_k R_k' R_k. Where the crash rule extrapolates the last counted
 * sample over the remaining ones, its gradient and Gauss-Newton terms are extrapolated with it.
 * Prepended at build time: the generated SENS_FN and the #defines N_STATE, N_SAMPLE, N_RESIDUAL,
 * ND, IDX_TRACKING, IDX_EFFORT, IDX_POSITION_ERROR, SZ_ARG, SZ_RES, SZ_IW, SZ_W, and crash_rule.c. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

int dragaware_sensitivities(long long n_flights, int threads, int m, int n_coef, const double* coef,
                            const double* G, const int* segment, const double* local_time, const long long* n_total,
                            long long k_max, const double* x0, const double* S0, double speed_limit, double rate_limit,
                            double rho, double* value, double* position_error, unsigned char* crashed,
                            double* grad, double* gn) {
  int failed = 0;
  const double sqrt_rho = sqrt(rho);
  #pragma omp parallel num_threads(threads) reduction(|:failed)
  {
    const casadi_real* arg[SZ_ARG];
    casadi_real* res[SZ_RES];
    casadi_int iw[SZ_IW > 0 ? SZ_IW : 1];
    double* w = (double*)malloc(sizeof(double) * (SZ_W > 0 ? SZ_W : 1));
    double x[N_STATE], x_next[N_STATE], smp[N_SAMPLE], r[N_RESIDUAL];
    double S[N_STATE * ND], S_next[N_STATE * ND], R[N_RESIDUAL * ND];
    double g_k[ND], last_g[ND], gn_k[ND * ND], last_gn[ND * ND];
    long long b;
    if (!w) failed = 1;
    #pragma omp for schedule(dynamic, 1)
    for (b = 0; b < n_flights; ++b) {
      if (!w) continue;
      const int* seg_b = segment + b * k_max;
      const double* tau_b = local_time + b * k_max;
      const double* coef_b = coef + b * m * n_coef;
      const double* G_b = G + b * m * n_coef * ND;
      double* grad_b = grad + b * ND;
      double* gn_b = gn ? gn + b * ND * ND : NULL;
      double last_cost = UNFLOWN_SAMPLE_COST, last_pos = UNFLOWN_SAMPLE_COST, cost = 0.0, pos = 0.0;
      long long flown = 0;
      memset(grad_b, 0, sizeof(double) * ND);
      memset(last_g, 0, sizeof(last_g));
      if (gn_b) { memset(gn_b, 0, sizeof(double) * ND * ND); memset(last_gn, 0, sizeof(last_gn)); }
      crashed[b] = 0;
      memcpy(x, x0 + b * N_STATE, sizeof(x));
      memcpy(S, S0 + b * N_STATE * ND, sizeof(S));
      for (long long k = 0; k < n_total[b]; ++k) {
        arg[0] = x; arg[1] = S; arg[2] = coef_b + seg_b[k] * n_coef; arg[3] = G_b + seg_b[k] * n_coef * ND;
        arg[4] = tau_b + k; arg[5] = &sqrt_rho;
        res[0] = x_next; res[1] = smp; res[2] = r; res[3] = S_next; res[4] = R;
        if (SENS_FN(arg, res, iw, w, 0)) { failed = 1; break; }

        int finite = all_finite(x, N_STATE) && all_finite(smp, N_SAMPLE);
        int unsafe = !finite || beyond_limits(x, speed_limit, rate_limit);
        if (finite) {
          last_cost = smp[IDX_TRACKING] + rho * smp[IDX_EFFORT];
          cost += last_cost;
          last_pos = smp[IDX_POSITION_ERROR];
          pos += last_pos;
          for (int j = 0; j < ND; ++j) {
            double s = 0.0;
            for (int i = 0; i < N_RESIDUAL; ++i) s += R[i + N_RESIDUAL * j] * r[i];
            g_k[j] = 2.0 * s;
            grad_b[j] += g_k[j];
          }
          memcpy(last_g, g_k, sizeof(g_k));
          if (gn_b) {
            for (int j = 0; j < ND; ++j)
              for (int l = j; l < ND; ++l) {
                double s = 0.0;
                for (int i = 0; i < N_RESIDUAL; ++i) s += R[i + N_RESIDUAL * j] * R[i + N_RESIDUAL * l];
                gn_k[j * ND + l] = gn_k[l * ND + j] = 2.0 * s;
              }
            for (int i = 0; i < ND * ND; ++i) gn_b[i] += gn_k[i];
            memcpy(last_gn, gn_k, sizeof(gn_k));
          }
          flown += 1;
        }
        if (unsafe) {
          double remaining = (double)(n_total[b] - flown);
          cost += last_cost * remaining;
          pos += last_pos * remaining;
          for (int j = 0; j < ND; ++j) grad_b[j] += last_g[j] * remaining;
          if (gn_b) for (int i = 0; i < ND * ND; ++i) gn_b[i] += last_gn[i] * remaining;
          crashed[b] = 1;
          break;
        }
        memcpy(x, x_next, sizeof(x));
        memcpy(S, S_next, sizeof(S));
      }
      value[b] = cost;
      position_error[b] = pos;
    }
    free(w);
  }
  return failed;
}
