/* Closed-loop rollout driver: flies each flight through all its samples with the generated step
 * function (x, coef, tau, noise) -> (x_next, sample), at the segment and local time that the
 * closed loop's schedule gives each sample (ClosedLoop.schedule, computed once in Python).
 * The bookkeeping mirrors dragaware/sim/flyers.py::PythonFlyer step for step; the tests check
 * the two agree.
 * Flights fly LANES at a time through STEP_LANES, the step's lane form (dragaware/sim/lanes.py:
 * every lane computes what the scalar step computes for it, bit for bit), in lockstep sample by
 * sample; a lane whose flight has ended (or a spare lane of the last group) keeps computing on
 * its last inputs and is ignored; a group of a single flight goes through the scalar step STEP_FN
 * instead. Groups are independent, so they run in parallel (OpenMP); a flight's result depends on
 * nothing but its own inputs. Prepended at build time: the generated
 * functions, STEP_LANES, the #defines STEP_FN, N_STATE, N_SAMPLE, IDX_TRACKING, IDX_EFFORT,
 * IDX_POSITION_ERROR, IDX_SATURATED, MAX_RHO, MAX_COEF, and crash_rule.c
 * (backends.compile_driver). */
#include <math.h>
#include <string.h>

int dragaware_rollout(long long n_flights, int threads, int m, int n_coef, const double* coef,
                      const int* segment, const double* local_time, const long long* n_total, const double* x0,
                      const double* noise, long long k_max, double speed_limit, double rate_limit,
                      int n_rho, const double* rho, double* labels, double* position_error, double* saturated,
                      long long* n_flown, unsigned char* crashed, double* states, double* samples) {
  if (n_rho > MAX_RHO) return 2;
  if (n_coef > MAX_COEF) return 3;
  long long n_groups = (n_flights + LANES - 1) / LANES;
  #pragma omp parallel num_threads(threads)
  {
    double in_x[N_STATE * LANES], in_coef[MAX_COEF * LANES], in_tau[LANES], in_noise[4 * LANES];
    double out_x[N_STATE * LANES], out_smp[N_SAMPLE * LANES];
    const casadi_real* arg[4] = {in_x, in_coef, in_tau, in_noise};
    casadi_real* res[2] = {out_x, out_smp};
    double x[LANES][N_STATE], smp[N_SAMPLE], last_cost[LANES][MAX_RHO], last_pos[LANES];
    /* a group of one flight: the scalar step (the same bits, a quarter of the work) */
    const casadi_real* one_arg[SZ_ARG];
    casadi_real* one_res[SZ_RES];
    casadi_int iw[SZ_IW > 0 ? SZ_IW : 1];
    casadi_real w[SZ_W > 0 ? SZ_W : 1];
    double one_x[N_STATE], one_smp[N_SAMPLE];
    static const double zero_noise[4] = {0, 0, 0, 0};
    long long g;
    #pragma omp for schedule(dynamic, 4)
    for (g = 0; g < n_groups; ++g) {
      long long first = g * LANES, k_end = 0;
      int n_lanes = (int)(n_flights - first < LANES ? n_flights - first : LANES), live[LANES];
      memset(in_noise, 0, sizeof(in_noise));
      for (int l = 0; l < LANES; ++l) {
        long long b = first + (l < n_lanes ? l : 0);  /* a spare lane flies a copy of the first */
        memcpy(x[l], x0 + b * N_STATE, sizeof(x[l]));
        live[l] = l < n_lanes && n_total[b] > 0;
        if (l < n_lanes) {
          for (int r = 0; r < n_rho; ++r) { labels[b * n_rho + r] = 0.0; last_cost[l][r] = UNFLOWN_SAMPLE_COST; }
          last_pos[l] = UNFLOWN_SAMPLE_COST;
          position_error[b] = 0.0; saturated[b] = 0.0; n_flown[b] = 0; crashed[b] = 0;
          if (n_total[b] > k_end) k_end = n_total[b];
        }
      }
      for (long long k = 0; k < k_end; ++k) {
        if (n_lanes == 1) {
          one_arg[0] = x[0]; one_arg[1] = coef + (first * m + segment[first * k_max + k]) * n_coef;
          one_arg[2] = local_time + first * k_max + k; one_arg[3] = noise ? noise + (first * k_max + k) * 4 : zero_noise;
          one_res[0] = one_x; one_res[1] = one_smp;
          STEP_FN(one_arg, one_res, iw, w, 0);
          for (int j = 0; j < N_STATE; ++j) out_x[j * LANES] = one_x[j];
          for (int j = 0; j < N_SAMPLE; ++j) out_smp[j * LANES] = one_smp[j];
        } else {
          for (int l = 0; l < LANES; ++l) {
            long long b = first + (l < n_lanes ? l : 0);
            long long kk = k < n_total[b] ? k : n_total[b] - 1;  /* an ended flight repeats its last inputs */
            if (kk < 0) kk = 0;
            const double* c = coef + (b * m + segment[b * k_max + kk]) * n_coef;
            for (int j = 0; j < N_STATE; ++j) in_x[j * LANES + l] = x[l][j];
            for (int j = 0; j < n_coef; ++j) in_coef[j * LANES + l] = c[j];
            in_tau[l] = local_time[b * k_max + kk];
            if (noise) for (int j = 0; j < 4; ++j) in_noise[j * LANES + l] = noise[(b * k_max + kk) * 4 + j];
          }
          STEP_LANES(arg, res);
        }
        int any_live = 0;
        for (int l = 0; l < n_lanes; ++l) {
          if (!live[l]) continue;
          long long b = first + l;
          double* lab = labels + b * n_rho;
          for (int j = 0; j < N_SAMPLE; ++j) smp[j] = out_smp[j * LANES + l];
          int finite = all_finite(x[l], N_STATE) && all_finite(smp, N_SAMPLE);
          int unsafe = !finite || beyond_limits(x[l], speed_limit, rate_limit);
          if (finite) {
            for (int r = 0; r < n_rho; ++r) {
              last_cost[l][r] = smp[IDX_TRACKING] + rho[r] * smp[IDX_EFFORT];
              lab[r] += last_cost[l][r];
            }
            last_pos[l] = smp[IDX_POSITION_ERROR];
            position_error[b] += last_pos[l];
            saturated[b] += smp[IDX_SATURATED];
            if (states) memcpy(states + (b * k_max + k) * N_STATE, x[l], sizeof(x[l]));
            if (samples) memcpy(samples + (b * k_max + k) * N_SAMPLE, smp, sizeof(smp));
            n_flown[b] += 1;
          }
          if (unsafe) {
            double remaining = (double)(n_total[b] - n_flown[b]);
            for (int r = 0; r < n_rho; ++r) lab[r] += last_cost[l][r] * remaining;
            position_error[b] += last_pos[l] * remaining;
            crashed[b] = 1;
            live[l] = 0;
            continue;
          }
          for (int j = 0; j < N_STATE; ++j) x[l][j] = out_x[j * LANES + l];
          live[l] = k + 1 < n_total[b];
          any_live |= live[l];
        }
        if (!any_live) break;
      }
      for (int l = 0; l < n_lanes; ++l) {
        long long b = first + l;
        saturated[b] /= (n_flown[b] > 0 ? (double)n_flown[b] : 1.0);
      }
    }
  }
  return 0;
}
