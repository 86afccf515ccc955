"""The OCP's compiled pieces equal their SX definitions in value, Jacobian and Lagrangian Hessian."""

import casadi as ca
import numpy as np
import pytest
from conftest import random_states

from dragaware.ocp.compiled import grid_point, interval_step, point_function, step_with_length, with_derivatives
from dragaware.vehicle import CRAZYFLIE_PAPER


def _value_jacobian_hessian(f, args, n_out_rows, rng):
    """f's outputs, their Jacobian and the Hessian of a random weighting of them, at numeric args."""
    syms = [ca.MX.sym(f"a{i}", *np.shape(a)) for i, a in enumerate(args)]
    out = ca.vertcat(*f(*syms)) if f.n_out() > 1 else f(*syms)
    w = ca.vertcat(*[ca.vec(s) for s in syms])
    lam = ca.DM(rng.normal(size=(n_out_rows, 1)))
    g = ca.Function("g", syms, [out, ca.jacobian(out, w), ca.hessian(ca.dot(lam, out), w)[0]])
    return [np.array(r) for r in g(*args)]


@pytest.mark.parametrize("which", ["step", "point"])
def test_compiled_equals_sx_with_derivatives(which):
    rng = np.random.default_rng(3)
    x = random_states(rng, 1)[:, 0]
    if which == "step":
        sx, compiled = step_with_length(CRAZYFLIE_PAPER, 2), interval_step(CRAZYFLIE_PAPER, 2, True)
        args, rows = [x, CRAZYFLIE_PAPER.hover_rotor_speed * rng.uniform(0.7, 1.3, 4), 0.0098], 17
    else:
        sx, compiled = point_function(CRAZYFLIE_PAPER), grid_point(CRAZYFLIE_PAPER, True)
        args, rows = [x], 4
    assert isinstance(compiled, ca.Function) and compiled.is_a("External")
    ref = _value_jacobian_hessian(sx, args, rows, np.random.default_rng(5))
    got = _value_jacobian_hessian(compiled, args, rows, np.random.default_rng(5))
    for r, g in zip(ref, got):
        assert np.allclose(g, r, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(r).max()))


def test_uncompiled_is_the_sx_function_and_bad_option_is_refused():
    f = step_with_length(CRAZYFLIE_PAPER, 2)
    assert with_derivatives(f, False) is f
    with pytest.raises(ValueError, match="compiled"):
        with_derivatives(f, "yes")


def test_a_numerical_error_is_solved_again_with_mumps_defaults(monkeypatch):
    from dragaware.ocp import transcription as tr_mod

    calls = []

    def fake_solve(opti, opts):
        calls.append(dict(opts))
        message = "Error_In_Step_Computation" if len(calls) == 1 else "Solve_Succeeded"
        return None, {"success": len(calls) > 1, "iterations": 7, "solve_time_s": 1.5, "message": message}

    monkeypatch.setattr(tr_mod, "_solve", fake_solve)
    opti = ca.Opti()
    x = opti.variable()
    fake = tr_mod.Transcription(opti, CRAZYFLIE_PAPER, None, x, x, x, x, np.ones(1), 1.0)
    _, status = tr_mod.solve_with_ipopt(fake, x**2, 1.0)
    assert [c["mumps_pivtol"] for c in calls] == [tr_mod.IPOPT_OPTIONS["mumps_pivtol"], 1e-6]
    assert calls[1]["mumps_scaling"] == 77 and status["success"] and status["iterations"] == 14
    assert status["solve_time_s"] == 3.0 and "Error_In_Step_Computation" in status["retried"]
