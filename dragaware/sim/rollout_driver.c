/* Closed-loop rollout driver: flies each flight through all its samples with the generated step
 * function STEP_FN(x, coef, tau, noise) -> (x_next, sample), at the segment and local time that
 * the closed loop's schedule gives each sample (ClosedLoop.schedule, computed once in Python).
 * The bookkeeping mirrors dragaware/sim/flyers.py::PythonFlyer step for step; the tests check
 * the two agree.
 * Flights are independent, so the outer loop runs in parallel (OpenMP); each flight's state stays
 * in cache for its whole flight. Prepended at build time: the generated STEP_FN and the #defines
 * N_STATE, N_SAMPLE, IDX_TRACKING, IDX_EFFORT, IDX_POSITION_ERROR, IDX_SATURATED, SZ_ARG, SZ_RES,
 * SZ_IW, SZ_W, MAX_RHO, and crash_rule.c (backends.compile_driver). */
#include <math.h>
#include <string.h>

int dragaware_rollout(long long n_flights, int threads, int m, int n_coef, const double* coef,
                      const int* segment, const double* local_time, const long long* n_total, const double* x0,
                      const double* noise, long long k_max, double speed_limit, double rate_limit,
                      int n_rho, const double* rho, double* labels, double* position_error, double* saturated,
                      long long* n_flown, unsigned char* crashed, double* states, double* samples) {
  int failed = 0;
  if (n_rho > MAX_RHO) return 2;
  #pragma omp parallel num_threads(threads) reduction(|:failed)
  {
    const casadi_real* arg[SZ_ARG];
    casadi_real* res[SZ_RES];
    casadi_int iw[SZ_IW > 0 ? SZ_IW : 1];
    casadi_real w[SZ_W > 0 ? SZ_W : 1];
    double x[N_STATE], x_next[N_STATE], smp[N_SAMPLE];
    static const double zero_noise[4] = {0, 0, 0, 0};
    long long b;
    #pragma omp for schedule(dynamic, 16)
    for (b = 0; b < n_flights; ++b) {
      const int* seg_b = segment + b * k_max;
      const double* tau_b = local_time + b * k_max;
      const double* coef_b = coef + b * m * n_coef;
      double last_cost[MAX_RHO], last_pos = UNFLOWN_SAMPLE_COST;
      double* lab = labels + b * n_rho;
      for (int r = 0; r < n_rho; ++r) { lab[r] = 0.0; last_cost[r] = UNFLOWN_SAMPLE_COST; }
      position_error[b] = 0.0; saturated[b] = 0.0; n_flown[b] = 0; crashed[b] = 0;
      memcpy(x, x0 + b * N_STATE, sizeof(x));
      for (long long k = 0; k < n_total[b]; ++k) {
        arg[0] = x; arg[1] = coef_b + seg_b[k] * n_coef; arg[2] = tau_b + k;
        arg[3] = noise ? noise + (b * k_max + k) * 4 : zero_noise;
        res[0] = x_next; res[1] = smp;
        if (STEP_FN(arg, res, iw, w, 0)) { failed = 1; break; }

        int finite = all_finite(x, N_STATE) && all_finite(smp, N_SAMPLE);
        int unsafe = !finite || beyond_limits(x, speed_limit, rate_limit);
        if (finite) {
          for (int r = 0; r < n_rho; ++r) {
            last_cost[r] = smp[IDX_TRACKING] + rho[r] * smp[IDX_EFFORT];
            lab[r] += last_cost[r];
          }
          last_pos = smp[IDX_POSITION_ERROR];
          position_error[b] += last_pos;
          saturated[b] += smp[IDX_SATURATED];
          if (states) memcpy(states + (b * k_max + k) * N_STATE, x, sizeof(x));
          if (samples) memcpy(samples + (b * k_max + k) * N_SAMPLE, smp, sizeof(smp));
          n_flown[b] += 1;
        }
        if (unsafe) {
          double remaining = (double)(n_total[b] - n_flown[b]);
          for (int r = 0; r < n_rho; ++r) lab[r] += last_cost[r] * remaining;
          position_error[b] += last_pos * remaining;
          crashed[b] = 1;
          break;
        }
        memcpy(x, x_next, sizeof(x));
      }
      saturated[b] /= (n_flown[b] > 0 ? (double)n_flown[b] : 1.0);
    }
  }
  return failed;
}
