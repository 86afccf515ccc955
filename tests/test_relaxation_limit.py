"""The relaxation-limit experiment's bookkeeping: an unconverged spline solve and its retry."""

from types import SimpleNamespace

import pytest

import dragaware.ocp.relaxed as relaxed
from dragaware.experiments import relaxation_limit as exp


def _row(rho, value, success):
    return {"rho": rho, "value": value, "gap": 0.0, "paper_objective": value, "success": success,
            "iterations": 10 if success else 3000, "time_s": 1.0,
            "message": "Solve_Succeeded" if success else "Maximum_Iterations_Exceeded"}


def _result():
    """V_F = 2; the spline solve at rho = 1e3 stopped at its iteration limit, at 6 V_G."""
    return {"set": 0, "full": {"value": 2.0, "success": True, "iterations": 1, "time_s": 1.0}, "rho_star": 10.0,
            "grid": [_row(1e2, 1.0, True), _row(1e3, 1.5, True)],
            "spline": [_row(1e2, 3.0, True), _row(1e3, 9.0, False)], "l1": [_row(20.0, 2.0, True)]}


@pytest.mark.parametrize("retry_converges", [True, False])
def test_an_unconverged_spline_solve_is_retried_from_the_grid_solution(monkeypatch, retry_converges):
    starts, chains = [], []

    def fake_solve(points, yaw, rho, reference, warm_start, max_iter):
        starts.append((rho, reference, warm_start))
        return SimpleNamespace(objective={"value": 2.25, "objective": 2.0, "parts": {"gap": 0.1}},
                               status={"success": retry_converges, "iterations": 70, "solve_time_s": 0.5,
                                       "message": "Solve_Succeeded" if retry_converges else "Maximum_Iterations_Exceeded"})

    def fake_chain(points, yaw, rhos, max_iter, down_to=0.0):
        chains.append(down_to)
        return None, None, {1e2: "grid at 1e2", 1e3: "grid at 1e3"}

    monkeypatch.setattr(relaxed, "solve_relaxed", fake_solve)
    monkeypatch.setattr(exp, "_grid_chain", fake_chain)
    result = _result()
    before = exp.checks(result)
    assert exp.needs_retry(result) and before["all_converged"] is False
    assert before["P4_min_VS_over_VG"] == 3.0 and before["VS_over_VF_at_max_rho"] == 4.5

    out = exp.retry_unconverged(0, None, None, result, rhos=(1e2, 1e3))
    assert chains == [1e3] and starts == [(1e3, "spline", "grid at 1e3")]  # only the failed rho, from the grid
    assert "retry" not in result["spline"][1]  # the input is left as it was
    assert out["spline"][1]["retry"]["start"] == "the grid solution at this rho" and not exp.needs_retry(out)
    assert out["spline"][1]["value"] == 9.0  # the row keeps its own figures
    after = exp.checks(out)
    assert after["spline_retries"] == 1
    if retry_converges:  # V_S at 1e3 is the retry's: 2.25 / 1.5
        assert after["all_converged"] is True and after["P4_min_VS_over_VG"] == 1.5
        assert after["VS_over_VF_at_max_rho"] == 1.125
    else:  # nothing better to report: the last iterate stands, marked
        assert after["all_converged"] is False and after["P4_min_VS_over_VG"] == 3.0
    assert exp.retry_unconverged(0, None, None, out, rhos=(1e2, 1e3)) == out and len(starts) == 1  # done once


def test_a_converged_set_needs_no_retry(monkeypatch):
    monkeypatch.setattr(exp, "_grid_chain", lambda *a, **k: pytest.fail("nothing to retry"))
    result = _result()
    result["spline"][1] = _row(1e3, 9.0, True)
    assert not exp.needs_retry(result)
    assert exp.retry_unconverged(0, None, None, result) == result
    assert exp.checks(result)["spline_retries"] == 0
