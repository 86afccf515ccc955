"""The paper code's planner: accelerated projected gradient with the lowest-residual pick, checked
against the closed-form optimum of a quadratic penalty (a KKT solve)."""

import numpy as np
import pytest

from dragaware import spline
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.planners import ZeroPenalty, planning_problem
from dragaware.planners.accelerated_pgd import AcceleratedPGDOptions, solve_accelerated_pgd


@pytest.fixture(scope="module")
def problem():
    kf = [sample_keyframes(SamplerConfig.test_set(), 5, i) for i in range(6)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    return planning_problem(pts, yaw, spline.time_allocation(pts, 2.0))


class Quadratic:
    """g(c) = |c - target|^2."""

    def __init__(self, target):
        self.target = target

    def value(self, C, durations=None):
        return ((C - self.target) ** 2).sum(axis=1)

    def value_and_grad(self, C, durations=None):
        return self.value(C), 2.0 * (C - self.target)


def _optimum(problem, target, w):
    """min c'Hc + w |c - target|^2 s.t. A c = b, per set, from its KKT system."""
    out = []
    for H, A, b, t in zip(problem.H, problem.A, problem.b, target):
        n, m = H.shape[0], A.shape[0]
        K = np.block([[2 * H + 2 * w * np.eye(n), A.T], [A, np.zeros((m, m))]])
        out.append(np.linalg.solve(K, np.concatenate([2 * w * t, b]))[:n])
    return np.stack(out)


@pytest.mark.parametrize("w", [1.0, 1000.0])
def test_reaches_the_optimum_of_a_quadratic_penalty_and_stays_feasible(problem, w):
    rng = np.random.default_rng(0)
    target = problem.c0 + np.einsum("bij,bj->bi", problem.N, 3.0 * rng.normal(size=(problem.B, problem.N.shape[2])))
    g = Quadratic(target)

    def J(C):
        return problem.snap(C) + w * g.value(C)

    c_star = _optimum(problem, target, w)
    C, info = solve_accelerated_pgd(problem, g, w)
    gain = J(problem.c0) - J(c_star)
    assert np.all(gain > 0)
    np.testing.assert_array_less((J(C) - J(c_star)) / gain, 1e-6)
    assert np.abs(np.einsum("bij,bj->bi", problem.A, C) - problem.b).max() <= 1e-8 * np.abs(problem.b).max()
    # the pick: the iterate of 1..100 with the lowest residual
    assert info["path"].shape[0] == 101 and np.all(info["picked"] >= 1)
    np.testing.assert_array_equal(C, info["path"][info["picked"], np.arange(problem.B)])
    np.testing.assert_array_equal(info["residual"][info["picked"] - 1, np.arange(problem.B)], np.nanmin(info["residual"], axis=0))
    last, _ = solve_accelerated_pgd(problem, g, w, AcceleratedPGDOptions(pick="last"))
    np.testing.assert_array_equal(last, info["path"][-1])


def test_min_snap_is_a_fixed_point(problem):
    C, info = solve_accelerated_pgd(problem, ZeroPenalty(), 0.0, AcceleratedPGDOptions(iterations=5))
    np.testing.assert_allclose(C, problem.c0, rtol=0, atol=1e-9 * np.abs(problem.c0).max())
    assert np.nanmax(info["residual"]) <= 1e-6 * np.abs(problem.c0).max()


def test_options_are_checked():
    with pytest.raises(ValueError, match="lowest-residual"):
        AcceleratedPGDOptions(pick="best")
    with pytest.raises(ValueError, match="positive integer"):
        AcceleratedPGDOptions(iterations=0)


def test_the_code_order_matrix_reads_the_code_s_training_arrays_in_our_order():
    """The paper's data collection saves RotorPy's x_poly (m, 3, 8) and yaw_poly (m, 1, 8), highest
    power first, flattened; the matrix turns that vector into ours."""
    from dragaware.experiments.weight_one import code_order_matrix

    rng = np.random.default_rng(3)
    C = rng.normal(size=(3, 4, 8))  # ours: segment, variable, power from the constant up
    x_poly, yaw_poly = np.flip(C[:, :3, :], axis=2), np.flip(C[:, 3:, :], axis=2)
    saved = np.concatenate([x_poly.ravel(), yaw_poly.ravel()])
    M = code_order_matrix(3)
    np.testing.assert_array_equal(M @ saved, spline.coefficients_to_vector(C))
    np.testing.assert_array_equal(M.T @ M, np.eye(96))  # a permutation


def test_iterates_that_leave_the_finite_numbers_are_never_picked(problem):
    """A penalty that overflows a step away from its start (as a network far outside its data):
    no set hands out a non-finite plan; one with no finite iterate gets min-snap back, unsuccessful."""
    a = 300.0 / (problem.c0**2).sum(axis=1).max()  # exp(a |c0|^2) <= e^300: finite at the start only

    class Steep:
        def value(self, C, durations=None):
            return np.exp(a * (C**2).sum(axis=1))

        def value_and_grad(self, C, durations=None):
            v = self.value(C)
            return v, 2 * a * v[:, None] * C

    with np.errstate(over="ignore", invalid="ignore"):
        C, info = solve_accelerated_pgd(problem, Steep(), 1.0, AcceleratedPGDOptions(iterations=10))
    assert np.isfinite(C).all()
    np.testing.assert_array_equal(info["success"], np.isfinite(info["residual"]).any(axis=0))
    np.testing.assert_array_equal(C[~info["success"]], problem.c0[~info["success"]])
    assert not np.isfinite(info["path"]).all()  # the iterates did overflow
