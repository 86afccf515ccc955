"""The closed-loop step's lane form (dragaware/sim/lanes.py) computes what the scalar step computes,
bit for bit, lane by lane: on the inputs of real flights, on perturbed ones, and where inputs are
zero, negative, huge or not finite (the masks that replace branches must keep the scalar values;
a NaN is a NaN in both, its payload bits aside)."""

import ctypes

import numpy as np
import pytest

from dragaware import spline
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.sim.backends import DRIVER_CFLAGS, compiled_path, generated_source
from dragaware.sim.closed_loop import PAPER_CLOSED_LOOP, ClosedLoop
from dragaware.sim.lanes import LANES, lane_source
from dragaware.sim.rollout import MotorNoise, rollout

HARNESS = """
int scalar_steps(long long n, const double* const* in, double* const* out, const int* size_in, const int* size_out) {
  const casadi_real* arg[N_IN]; casadi_real* res[N_OUT];
  for (long long i = 0; i < n; ++i) {
    for (int j = 0; j < N_IN; ++j) arg[j] = in[j] + i * size_in[j];
    for (int j = 0; j < N_OUT; ++j) res[j] = out[j] + i * size_out[j];
    if (casadi_f0(arg, res, 0, 0, 0)) return 1;
  }
  return 0;
}
int lane_steps(long long n, const double* const* in, double* const* out, const int* size_in, const int* size_out) {
  double a[N_IN][64 * LANES], r[N_OUT][64 * LANES];
  const casadi_real* arg[N_IN]; casadi_real* res[N_OUT];
  for (int j = 0; j < N_IN; ++j) arg[j] = a[j];
  for (int j = 0; j < N_OUT; ++j) res[j] = r[j];
  for (long long i = 0; i + LANES <= n; i += LANES) {
    for (int j = 0; j < N_IN; ++j)
      for (int l = 0; l < LANES; ++l)
        for (int e = 0; e < size_in[j]; ++e) a[j][e * LANES + l] = in[j][(i + l) * size_in[j] + e];
    STEP_LANES(arg, res);
    for (int j = 0; j < N_OUT; ++j)
      for (int l = 0; l < LANES; ++l)
        for (int e = 0; e < size_out[j]; ++e) out[j][(i + l) * size_out[j] + e] = r[j][e * LANES + l];
  }
  return 0;
}
"""


def _compiled(f, stem: str):
    """A library with f (casadi_f0), its lane form and HARNESS: scalar_steps and lane_steps over rows."""
    generated = generated_source(f)
    source = (f"#include <string.h>\n#define N_IN {f.n_in()}\n#define N_OUT {f.n_out()}\n" + generated
              + lane_source(generated, "casadi_f0", "STEP_LANES") + HARNESS)
    return ctypes.CDLL(str(compiled_path(source, stem, DRIVER_CFLAGS)))


def _library(loop: ClosedLoop):
    f = loop.step_function(7)
    return _compiled(f, "lanes_test"), f


def _flight_inputs(loop: ClosedLoop, n_sets: int = 6):
    """(x, coef, tau, noise) of every sample of noisy flights of min-snap references."""
    kf = [sample_keyframes(SamplerConfig.test_set(), 8100, i) for i in range(n_sets)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    d = spline.time_allocation(pts, 2.0)
    from dragaware.planners import planning_problem

    C = spline.vector_to_coefficients(planning_problem(pts, yaw, d).c0, d.shape[1])
    flights = rollout(C, d, loop, MotorNoise(200.0, 5))
    schedule = loop.schedule(d)
    noise = MotorNoise(200.0, 5).draw(n_sets, schedule.tau.shape[1])
    coef = C.reshape(n_sets, d.shape[1], -1)
    x, c, t, w = [], [], [], []
    for b in range(n_sets):
        n = int(flights.n_flown[b])
        x.append(flights.states[b, :n])
        c.append(coef[b, schedule.segment[b, :n]])
        t.append(schedule.tau[b, :n, None])
        w.append(noise[b, :n])
    return [np.concatenate(a) for a in (x, c, t, w)]


def _run(lib, f, name, inputs):
    n = (len(inputs[0]) // LANES) * LANES
    inputs = [np.ascontiguousarray(a[:n], dtype=np.float64) for a in inputs]
    outputs = [np.full((n, f.nnz_out(j)), np.nan) for j in range(f.n_out())]
    P = ctypes.c_void_p
    size_in = (ctypes.c_int * f.n_in())(*[f.nnz_in(j) for j in range(f.n_in())])
    size_out = (ctypes.c_int * f.n_out())(*[f.nnz_out(j) for j in range(f.n_out())])
    assert getattr(lib, name)(ctypes.c_longlong(n), (P * f.n_in())(*[a.ctypes.data for a in inputs]),
                              (P * f.n_out())(*[a.ctypes.data for a in outputs]), size_in, size_out) == 0
    return outputs


def _same_as_casadi(f, inputs, lanes, rows):
    """The lanes against CasADi's own evaluator (strict IEEE double, no fused operations) at ``rows``."""
    for r in rows:
        want = f(*[a[r] for a in inputs])
        want = want if isinstance(want, (tuple, list)) else [want]
        _same([np.asarray(w, float).ravel()[None] for w in want], [v[r][None] for v in lanes])


def _same(scalar, lanes):
    for s, v in zip(scalar, lanes):
        assert np.array_equal(np.isnan(s), np.isnan(v))
        numbers = ~np.isnan(s)  # a NaN's payload bits may differ; every other bit, signed zeros too, may not
        assert np.array_equal(s[numbers].view(np.int64), v[numbers].view(np.int64))


def _loops():
    from dragaware.control import get_controller
    from dragaware.uncertainty import Perturbation

    return {"paper": PAPER_CLOSED_LOOP, "se3-drag": ClosedLoop(controller=get_controller("se3-drag")),
            "wind, rk4": Perturbation(wind_m_s=(2.0, -1.0, 0.5)).loop(ClosedLoop(integrator="rk4", substeps=3))}


@pytest.mark.parametrize("name", ["paper", "se3-drag", "wind, rk4"])
def test_the_lane_form_is_the_scalar_step_bit_for_bit(name):
    loop = _loops()[name]
    lib, f = _library(loop)
    x, c, t, w = _flight_inputs(loop)
    rng = np.random.default_rng(3)
    cases = [(x, c, t, w)]
    # perturbed states: other attitudes, rates and rotor speeds than a flight visits
    cases.append((x * (1 + 0.3 * rng.standard_normal(x.shape)), c, t, w * 5))
    # zeros, negatives, huge and non-finite entries, one per row, where branches and masks decide
    odd = x.copy()
    specials = np.array([0.0, -0.0, -1.0, 1e300, -1e300, np.inf, -np.inf, np.nan])
    rows = np.arange(len(odd))
    odd[rows, rows % odd.shape[1]] = specials[rows % len(specials)]
    cases.append((odd, c, t, w))
    for inputs in cases:
        lanes = _run(lib, f, "lane_steps", inputs)
        _same(_run(lib, f, "scalar_steps", inputs), lanes)
    _same_as_casadi(f, cases[0], lanes=_run(lib, f, "lane_steps", cases[0]), rows=range(0, len(x) - LANES, 97))


def test_the_adjoint_steps_lane_form_is_bit_for_bit():
    from dragaware.sim.adjoint import adjoint_step

    loop = PAPER_CLOSED_LOOP
    f = adjoint_step(loop, 7)
    x, c, t, _ = _flight_inputs(loop, 3)
    rng = np.random.default_rng(4)
    n = len(x)
    inputs = [x, c, t, np.full((n, 1), 0.3), rng.normal(0, 1e-2, (n, 17)), rng.choice([0.0, 1.0, 7.0], (n, 1))]
    lib = _compiled(f, "lanes_adjoint_test")
    lanes = _run(lib, f, "lane_steps", inputs)
    _same(_run(lib, f, "scalar_steps", inputs), lanes)
    _same_as_casadi(f, inputs, lanes, rows=range(0, n - LANES, 37))


def test_a_flights_gradient_does_not_depend_on_the_flights_beside_it():
    """The lane drivers fly four flights at a time: each flight's value and gradient are those it
    has alone, bit for bit, whatever shares its lanes (crashes and lengths differ between them)."""
    from dragaware.planners import planning_problem
    from dragaware.sim.adjoint import flight_gradients

    kf = [sample_keyframes(SamplerConfig.test_set(), 8101, i) for i in range(7)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    d = spline.time_allocation(pts, 2.0 + np.arange(7)[:, None] * 0.8)  # different lengths, some fast enough to crash
    C = planning_problem(pts, yaw, d).c0
    fg = flight_gradients(PAPER_CLOSED_LOOP, 7)
    whole = fg(C, d, 0.1)
    for i in range(7):
        one = fg(C[i:i + 1], d[i:i + 1], 0.1)
        assert one.value[0] == whole.value[i] and one.crashed[0] == whole.crashed[i]
        np.testing.assert_array_equal(one.gradient[0], whole.gradient[i])
    flights = rollout(spline.vector_to_coefficients(C, d.shape[1]), d, PAPER_CLOSED_LOOP, None, (0.1,))
    np.testing.assert_array_equal(flights.labels[:, 0], whole.value)  # the simulator's value, bit for bit


def test_every_sx_operation_a_controller_may_use_keeps_its_scalar_value():
    """Operations the built-in loops do not use (a user's controller may) run lane by lane as the
    scalar statement itself; the mask forms meet every special value."""
    import casadi as ca

    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    outs = [ca.tanh(x), ca.exp(y), ca.log(x), ca.fmod(x, y), ca.floor(x), ca.power(x, y), ca.atan2(x, y), ca.if_else(x < y, x, y),
            x <= y, x == y, x != y, ca.logic_and(x, y), ca.logic_or(x, y), ca.logic_not(x), ca.fmin(x, y), ca.fmax(x, y),
            ca.sign(x), ca.fabs(y), ca.sqrt(x), x / y, 2 * x - y, ca.SX(np.nan) + x, ca.SX(np.inf) * y, ca.erf(x), ca.asinh(y)]
    f = ca.Function("ops", [ca.vertcat(x, y), ca.SX.sym("u", 1), ca.SX.sym("v", 1), ca.SX.sym("w", 1)],
                    [ca.vertcat(*outs), ca.vertcat(x * y)])
    lib = _compiled(f, "lanes_ops_test")
    specials = np.array([0.0, -0.0, 1.0, -1.0, 0.5, -2.5, 1e-310, 1e300, -1e300, np.inf, -np.inf, np.nan])
    xy = np.array([(a, b) for a in specials for b in specials] * 2)
    xy[len(xy) // 2:] = np.random.default_rng(0).normal(0, 3, (len(xy) - len(xy) // 2, 2))
    ones = np.zeros((len(xy), 1))
    inputs = [xy, ones, ones, ones]
    _same(_run(lib, f, "scalar_steps", inputs), _run(lib, f, "lane_steps", inputs))


def test_a_statement_that_is_not_an_assignment_is_refused():
    generated = "static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {\n" \
                "  casadi_real a0;\n  if (casadi_f1(arg, res, iw, w, 0)) return 1;\n  return 0;\n}"
    with pytest.raises(ValueError, match="no lane form"):
        lane_source(generated, "casadi_f0", "STEP_LANES")


def test_a_flight_alone_flies_as_it_does_among_others():
    """A group of one flight takes the scalar step, a larger one the lanes: the same bits either way."""
    from dragaware.planners import planning_problem

    kf = [sample_keyframes(SamplerConfig.test_set(), 8102, i) for i in range(6)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    d = spline.time_allocation(pts, 2.0 + np.arange(6)[:, None] * 0.8)
    C = spline.vector_to_coefficients(planning_problem(pts, yaw, d).c0, d.shape[1])
    for noise in (None, MotorNoise(300.0, 9)):
        whole = rollout(C, d, PAPER_CLOSED_LOOP, noise, (0.0, 0.5))
        for i in range(6):
            alone = rollout(C[i:i + 1], d[i:i + 1], PAPER_CLOSED_LOOP,
                            None if noise is None else MotorNoise(300.0, 9, flight_index=[i]), (0.0, 0.5))
            np.testing.assert_array_equal(alone.labels[0], whole.labels[i])
            np.testing.assert_array_equal(alone.states[0], whole.states[i, :alone.states.shape[1]])
            assert alone.crashed[0] == whole.crashed[i]
