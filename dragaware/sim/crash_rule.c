/* The closed loop's crash rule, shared by every compiled driver (prepended to each at build time,
 * after the generated functions and the #defines): a state is unsafe when it is not finite
 * (all_finite) or a world velocity component exceeds speed_limit (m/s) or a body rate component
 * rate_limit (rad/s) (beyond_limits), or when its sample (the command and the cost terms the
 * controller gives there) is not finite; see the crash rule in dragaware/sim/closed_loop.py. A
 * crashed flight's remaining samples are charged its last counted sample's cost; one that crashes
 * before any sample was counted is charged UNFLOWN_SAMPLE_COST per sample (#defined by
 * backends.compile_driver from dragaware/sim/closed_loop.py). */
#include <math.h>

static int all_finite(const double* v, int n) {
  for (int i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
  return 1;
}

static int beyond_limits(const double* x, double speed_limit, double rate_limit) {
  int beyond = 0;
  for (int i = 3; i < 6; ++i) beyond |= fabs(x[i]) > speed_limit;
  for (int i = 10; i < 13; ++i) beyond |= fabs(x[i]) > rate_limit;
  return beyond;
}
