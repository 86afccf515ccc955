/* Flight gradient driver (reverse mode): flies each flight through its samples like
 * rollout_driver.c (noiseless, same schedule, same crash rule), keeping its states, then walks the
 * samples backwards with the adjoint step (x, coef, tau, sqrt_rho, lambda, weight) -> (adj_x,
 * adj_coef), the derivatives of lambda' x_next + weight |r|^2 at that sample. weight is 1 for every
 * counted sample; the last counted sample of a crashed flight carries the remaining samples too (the
 * crash rule extrapolates its cost). Returns per flight the cost (as the rollout labels it), the
 * position error, the crash flag, d cost / d coef for every segment (m x n_coef, added over its
 * samples) and d cost / d x0.
 * Flights go LANES at a time through the lane forms STEP_LANES and ADJ_LANES of the two functions
 * (dragaware/sim/lanes.py: each lane computes what the scalar function computes for it, bit for bit),
 * in lockstep forwards and backwards; a lane outside its flight's counted samples computes on
 * stand-in inputs and is ignored (its lambda stays 0); a group of a single flight goes through the
 * scalar functions STEP_FN and ADJ_FN instead. Prepended at build time: the generated functions,
 * their lane forms, the #defines STEP_FN, ADJ_FN, N_STATE, N_SAMPLE, IDX_TRACKING, IDX_EFFORT,
 * IDX_POSITION_ERROR, MAX_COEF, and crash_rule.c. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

int dragaware_adjoint(long long n_flights, int threads, int m, int n_coef, const double* coef, const int* segment,
                      const double* local_time, const long long* n_total, long long k_max, const double* x0,
                      double speed_limit, double rate_limit, double rho, double* value, double* position_error,
                      unsigned char* crashed, double* grad_coef, double* grad_x0) {
  int failed = 0;
  const double sqrt_rho = sqrt(rho);
  if (n_coef > MAX_COEF) return 3;
  long long n_groups = (n_flights + LANES - 1) / LANES;
  #pragma omp parallel num_threads(threads) reduction(|:failed)
  {
    /* xs[(k * LANES + l) * N_STATE]: lane l's state before sample k */
    double* xs = (double*)malloc(sizeof(double) * N_STATE * LANES * (k_max + 1));
    unsigned char* counted = (unsigned char*)malloc((k_max > 0 ? k_max : 1) * LANES);
    double in_x[N_STATE * LANES], in_coef[MAX_COEF * LANES], in_tau[LANES], in_noise[4 * LANES];
    double in_rho[LANES], in_lam[N_STATE * LANES], in_w[LANES];
    double out_x[N_STATE * LANES], out_smp[N_SAMPLE * LANES], out_adj_x[N_STATE * LANES], out_adj_c[MAX_COEF * LANES];
    const casadi_real* step_arg[4] = {in_x, in_coef, in_tau, in_noise};
    casadi_real* step_res[2] = {out_x, out_smp};
    const casadi_real* adj_arg[6] = {in_x, in_coef, in_tau, in_rho, in_lam, in_w};
    casadi_real* adj_res[2] = {out_adj_x, out_adj_c};
    double smp[N_SAMPLE], lam[LANES][N_STATE];
    /* a group of one flight: the scalar functions (the same bits, a quarter of the work) */
    const casadi_real* one_arg[SZ_ARG];
    casadi_real* one_res[SZ_RES];
    casadi_int iw[SZ_IW > 0 ? SZ_IW : 1];
    double* w = (double*)malloc(sizeof(double) * (SZ_W > 0 ? SZ_W : 1));
    double one_a[N_STATE > MAX_COEF ? N_STATE : MAX_COEF], one_b[N_SAMPLE > MAX_COEF ? N_SAMPLE : MAX_COEF];
    static const double zero_noise[4] = {0, 0, 0, 0};
    double cost[LANES], pos[LANES], last_cost[LANES], last_pos[LANES];
    long long flown[LANES], last_counted[LANES], extra[LANES];
    long long g;
    if (!xs || !counted || !w) failed = 1;
    memset(in_noise, 0, sizeof(in_noise));
    for (int l = 0; l < LANES; ++l) in_rho[l] = sqrt_rho;
    #pragma omp for schedule(dynamic, 1)
    for (g = 0; g < n_groups; ++g) {
      if (failed) continue;
      long long first = g * LANES, k_end = 0;
      int n_lanes = (int)(n_flights - first < LANES ? n_flights - first : LANES), live[LANES];
      for (int l = 0; l < LANES; ++l) {
        long long b = first + (l < n_lanes ? l : 0);  /* a spare lane flies a copy of the first */
        memcpy(xs + l * N_STATE, x0 + b * N_STATE, sizeof(double) * N_STATE);
        cost[l] = 0.0; pos[l] = 0.0; last_cost[l] = UNFLOWN_SAMPLE_COST; last_pos[l] = UNFLOWN_SAMPLE_COST;
        flown[l] = 0; last_counted[l] = -1; extra[l] = 0;
        live[l] = l < n_lanes && n_total[b] > 0;
        if (l < n_lanes) { crashed[b] = 0; if (n_total[b] > k_end) k_end = n_total[b]; }
      }
      /* forwards: every lane's states, sample by sample */
      for (long long k = 0; k < k_end; ++k) {
        for (int l = 0; l < LANES; ++l) counted[k * LANES + l] = 0;
        if (n_lanes == 1) {
          one_arg[0] = xs + k * LANES * N_STATE; one_arg[1] = coef + (first * m + segment[first * k_max + k]) * n_coef;
          one_arg[2] = local_time + first * k_max + k; one_arg[3] = zero_noise;
          one_res[0] = one_a; one_res[1] = one_b;
          if (STEP_FN(one_arg, one_res, iw, w, 0)) { failed = 1; break; }
          for (int j = 0; j < N_STATE; ++j) out_x[j * LANES] = one_a[j];
          for (int j = 0; j < N_SAMPLE; ++j) out_smp[j * LANES] = one_b[j];
        } else {
          for (int l = 0; l < LANES; ++l) {
            long long b = first + (l < n_lanes ? l : 0);
            long long kk = k < n_total[b] ? k : n_total[b] - 1;
            if (kk < 0) kk = 0;
            const double* c = coef + (b * m + segment[b * k_max + kk]) * n_coef;
            const double* x = xs + (k * LANES + l) * N_STATE;
            for (int j = 0; j < N_STATE; ++j) in_x[j * LANES + l] = x[j];
            for (int j = 0; j < n_coef; ++j) in_coef[j * LANES + l] = c[j];
            in_tau[l] = local_time[b * k_max + kk];
          }
          STEP_LANES(step_arg, step_res);
        }
        for (int l = 0; l < LANES; ++l) {
          double* next = xs + ((k + 1) * LANES + l) * N_STATE;
          for (int j = 0; j < N_STATE; ++j) next[j] = out_x[j * LANES + l];
        }
        int any_live = 0;
        for (int l = 0; l < n_lanes; ++l) {
          if (!live[l]) continue;
          long long b = first + l;
          const double* x = xs + (k * LANES + l) * N_STATE;
          for (int j = 0; j < N_SAMPLE; ++j) smp[j] = out_smp[j * LANES + l];
          int finite = all_finite(x, N_STATE) && all_finite(smp, N_SAMPLE);
          int unsafe = !finite || beyond_limits(x, speed_limit, rate_limit);
          if (finite) {
            last_cost[l] = smp[IDX_TRACKING] + rho * smp[IDX_EFFORT];
            cost[l] += last_cost[l];
            last_pos[l] = smp[IDX_POSITION_ERROR];
            pos[l] += last_pos[l];
            last_counted[l] = k;
            counted[k * LANES + l] = 1;
            flown[l] += 1;
          }
          if (unsafe) {
            extra[l] = n_total[b] - flown[l];
            cost[l] += last_cost[l] * (double)extra[l];
            pos[l] += last_pos[l] * (double)extra[l];
            crashed[b] = 1;
            live[l] = 0;
            continue;
          }
          live[l] = k + 1 < n_total[b];
          any_live |= live[l];
        }
        if (!any_live) { k_end = k + 1; break; }
      }
      long long k_back = -1;  /* the latest counted sample of any lane: where the walk back starts */
      for (int l = 0; l < n_lanes; ++l) {
        long long b = first + l;
        value[b] = cost[l];
        position_error[b] = pos[l];
        memset(grad_coef + b * m * n_coef, 0, sizeof(double) * m * n_coef);
        if (last_counted[l] > k_back) k_back = last_counted[l];
      }
      memset(lam, 0, sizeof(lam));
      /* backwards: a sample that was not counted (non-finite) carries no cost; after a flight's
         last counted one nothing is counted, so nothing flows back from there */
      for (long long k = k_back; k >= 0 && !failed; --k) {
        if (n_lanes == 1) {
          double weight = counted[k * LANES] ? 1.0 + (k == last_counted[0] ? (double)extra[0] : 0.0) : 0.0;
          one_arg[0] = xs + k * LANES * N_STATE; one_arg[1] = coef + (first * m + segment[first * k_max + k]) * n_coef;
          one_arg[2] = local_time + first * k_max + k; one_arg[3] = &sqrt_rho; one_arg[4] = lam[0]; one_arg[5] = &weight;
          one_res[0] = one_a; one_res[1] = one_b;
          if (ADJ_FN(one_arg, one_res, iw, w, 0)) { failed = 1; break; }
          double* g_seg = grad_coef + (first * m + segment[first * k_max + k]) * n_coef;
          for (int i = 0; i < n_coef; ++i) g_seg[i] += one_b[i];
          memcpy(lam[0], one_a, sizeof(lam[0]));
          continue;
        }
        for (int l = 0; l < LANES; ++l) {
          long long b = first + (l < n_lanes ? l : 0);
          long long kk = k < n_total[b] ? k : n_total[b] - 1;
          if (kk < 0) kk = 0;
          int active = l < n_lanes && k <= last_counted[l];
          const double* c = coef + (b * m + segment[b * k_max + kk]) * n_coef;
          const double* x = xs + ((active ? k : 0) * LANES + l) * N_STATE;  /* a finite stand-in when idle */
          for (int j = 0; j < N_STATE; ++j) { in_x[j * LANES + l] = x[j]; in_lam[j * LANES + l] = lam[l][j]; }
          for (int j = 0; j < n_coef; ++j) in_coef[j * LANES + l] = c[j];
          in_tau[l] = local_time[b * k_max + kk];
          in_w[l] = active && counted[k * LANES + l] ? 1.0 + (k == last_counted[l] ? (double)extra[l] : 0.0) : 0.0;
        }
        ADJ_LANES(adj_arg, adj_res);
        for (int l = 0; l < n_lanes; ++l) {
          if (k > last_counted[l]) continue;
          long long b = first + l;
          double* g_seg = grad_coef + (b * m + segment[b * k_max + k]) * n_coef;
          for (int i = 0; i < n_coef; ++i) g_seg[i] += out_adj_c[i * LANES + l];
          for (int j = 0; j < N_STATE; ++j) lam[l][j] = out_adj_x[j * LANES + l];
        }
      }
      for (int l = 0; l < n_lanes; ++l) memcpy(grad_x0 + (first + l) * N_STATE, lam[l], sizeof(lam[l]));
    }
    free(xs);
    free(counted);
    free(w);
  }
  return failed;
}
