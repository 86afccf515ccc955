"""IPOPT's compiled objective (dragaware/learned/network_objective.c): value, gradient and Hessian
against CasADi's AD on the model's own graph and against torch's, and the planner built on it
against the planner on CasADi's graph."""

import casadi as ca
import numpy as np
import pytest
import torch

from dragaware.learned.model import TrackingCostModel
from dragaware.planners.ipopt import IpoptPlanner
from dragaware.planners.penalty import FunctionPenalty
from dragaware.planners.problem import planning_problem
from dragaware.planners.verdict import objective

N_C = 96


def random_model(activation: str, hidden: list[int], seed: int) -> TrackingCostModel:
    rng = np.random.default_rng(seed)
    sizes = [N_C] + hidden + [1]
    weights = [(rng.normal(size=(o, i)) * np.sqrt(2.0 / i), rng.normal(size=o) * 0.3) for i, o in zip(sizes, sizes[1:])]
    return TrackingCostModel(weights, rng.normal(size=N_C), np.exp(rng.normal(size=N_C)), 0.5, 0.8, activation)


def reference(model, smoothing, c0, N, H, weight, J0):
    """(value, gradient, Hessian) functions of z by CasADi's AD on the model's MX graph."""
    g = model.casadi_function(None, smoothing)
    z = ca.MX.sym("z", N.shape[1])
    c = ca.DM(c0) + ca.mtimes(ca.DM(N), z)
    f = (ca.bilin(ca.DM(H), c, c) + weight * g(c)) / J0
    return ca.Function("ref", [z], [f, ca.gradient(f, z), ca.hessian(f, z)[0]])


def compiled(model, smoothing, c0, N, H, weight, J0):
    obj = model.subspace_objective(N.shape[1], smoothing)
    obj.bind(c0, N, H, weight, J0)
    z = ca.MX.sym("z", N.shape[1])
    f = obj.function(z)
    return ca.Function("compiled", [z], [f, ca.gradient(f, z), ca.hessian(f, z)[0]])


def subspace(K: int, seed: int):
    rng = np.random.default_rng(seed)
    N = np.linalg.qr(rng.normal(size=(N_C, K)))[0] if K < N_C else np.eye(N_C)
    M = rng.normal(size=(N_C, N_C))
    return rng.normal(size=N_C), N, M @ M.T / N_C


@pytest.mark.parametrize("activation,smoothing", [("relu", 100.0), ("relu", 20.0), ("relu", None), ("softplus", None),
                                                  ("tanh", None)])
@pytest.mark.parametrize("K", [16, 13, N_C])
def test_value_gradient_hessian_equal_casadi_ad_on_the_models_graph(activation, smoothing, K):
    model = random_model(activation, [40, 24, 8], seed=K)
    c0, N, H = subspace(K, seed=K + 1)
    c0 = model.input_mean + 0.3 * model.input_std * np.random.default_rng(K).normal(size=N_C)
    weight, J0 = 3.0, 7.0
    ref, got = reference(model, smoothing, c0, N, H, weight, J0), compiled(model, smoothing, c0, N, H, weight, J0)
    rng = np.random.default_rng(2)
    for z in [np.zeros(K), rng.normal(size=K) * 0.5, rng.normal(size=K) * 3.0]:
        for r, o in zip(ref(z), got(z)):
            r, o = np.array(r), np.array(o)
            np.testing.assert_allclose(o, r, rtol=1e-11, atol=1e-12 * np.abs(r).max())


def test_hessian_equals_torchs_on_the_rebuilt_network():
    model = random_model("tanh", [32, 16], seed=5)
    c0, N, H = subspace(16, seed=6)
    got = compiled(model, None, c0, N, H, 2.0, 3.0)
    W = [(torch.from_numpy(W), torch.from_numpy(b)) for W, b in model.weights]

    def f(z):
        c = torch.from_numpy(c0) + torch.from_numpy(N) @ z
        x = (c - torch.from_numpy(model.input_mean)) / torch.from_numpy(model.input_std)
        for k, (Wk, bk) in enumerate(W):
            x = Wk @ x + bk
            if k < len(W) - 1:
                x = torch.tanh(x)
        g = torch.exp(x[0] * model.output_std + model.output_mean)
        return (c @ torch.from_numpy(H) @ c + 2.0 * g) / 3.0

    z = np.random.default_rng(7).normal(size=16)
    expect = torch.autograd.functional.hessian(f, torch.from_numpy(z)).numpy()
    np.testing.assert_allclose(np.array(got(z)[2]), expect, rtol=1e-11, atol=1e-13 * np.abs(expect).max())


def test_subnormal_arithmetic_is_left_as_the_caller_had_it():
    model = random_model("relu", [16], seed=8)
    c0, N, H = subspace(16, seed=9)
    got = compiled(model, 100.0, c0, N, H, 1.0, 1.0)
    got(np.zeros(16))  # the library flushes subnormals during its calls only
    assert np.float64(1e-308) / 10 != 0


def test_two_models_of_one_dimension_each_evaluate_their_own_network():
    a, b = random_model("relu", [20], seed=10), random_model("relu", [12, 6], seed=11)
    c0, N, H = subspace(16, seed=12)
    z = np.full(16, 0.1)
    fa = float(compiled(a, 100.0, c0, N, H, 1.0, 1.0)(z)[0])
    fb = float(compiled(b, 100.0, c0, N, H, 1.0, 1.0)(z)[0])
    fa_again = float(compiled(a, 100.0, c0, N, H, 1.0, 1.0)(z)[0])
    assert fa == fa_again != fb
    assert fb == pytest.approx(float(reference(b, 100.0, c0, N, H, 1.0, 1.0)(z)[0]), rel=1e-12)


@pytest.mark.parametrize("form", ["reduced", "full"])
def test_ipopt_on_the_compiled_objective_reaches_the_optimum_of_ipopt_on_casadis_graph(form):
    """From min-snap the two reach the same optimum where IPOPT's path is not sensitive to the last
    bits (the reduced form here); started at the graph's optimum, the compiled objective stays there
    (the same stationary point of the same function) or, where the graph's solve stopped at IPOPT's
    acceptable level, goes on down."""
    from dragaware.api import load_model
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.learned.sampling import SamplerConfig

    model = load_model(None)
    pts, yaw, durations = evaluation_sets(3, 9300, SamplerConfig.test_set())
    problem = planning_problem(pts, yaw, durations)
    weight, smoothed = 1000.0, FunctionPenalty(model.casadi_function(None, 100.0))
    on_graph = IpoptPlanner(smoothed.g, problem.m, form=form, max_iter=200)
    on_compiled = IpoptPlanner(None, problem.m, form=form, max_iter=200,
                               objective=model.subspace_objective(problem.N.shape[2] if form == "reduced" else N_C, 100.0))
    C_graph, info_graph = on_graph.solve(problem, smoothed, weight)
    J_graph = objective(problem, smoothed, weight, C_graph)[0]
    assert info_graph["success"].all()
    if form == "reduced":
        C_comp, info_comp = on_compiled.solve(problem, smoothed, weight)
        assert info_comp["success"].all()
        np.testing.assert_allclose(objective(problem, smoothed, weight, C_comp)[0], J_graph, rtol=1e-6)
    C_stay, info_stay = on_compiled.solve(problem, smoothed, weight, C_graph)
    J_stay = objective(problem, smoothed, weight, C_stay)[0]
    assert info_stay["success"].all()
    assert (J_stay <= J_graph * (1 + 1e-12)).all()  # where the graph's solve stopped at an acceptable point it goes on down
    np.testing.assert_allclose(J_stay, J_graph, rtol=1e-6)
    assert np.abs(problem.A @ C_stay[..., None] - problem.b[..., None]).max() < 1e-8


def test_without_a_compiler_ipopt_plans_on_casadis_graph_with_a_warning(monkeypatch, tmp_path):
    import dragaware as da
    from dragaware.api import load_model
    from dragaware.learned import network_objective

    pts = np.array([[0.0, 0, 1], [1.0, 0.5, 1.2], [2.0, 0, 1.0], [2.5, 1.0, 1.1]])
    expect = da.plan(pts, planner="ipopt", verify=False)
    monkeypatch.setenv("CC", "no-such-compiler")
    monkeypatch.setenv("DRAGAWARE_CACHE", str(tmp_path))
    network_objective._library.cache_clear()
    model = load_model(None)  # the one da.plan uses (cached): its compiled objectives forgotten for this test
    monkeypatch.setattr(model, "_subspace_objectives", {}, raising=False)
    try:
        with pytest.warns(RuntimeWarning, match="CasADi's graph"):
            got = da.plan(pts, planner="ipopt", verify=False)
    finally:
        network_objective._library.cache_clear()
    np.testing.assert_allclose(got.vector(), expect.vector(), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("activation", ["relu", "softplus", "tanh"])
def test_compiled_pgd_takes_the_numpy_loop_s_steps(activation):
    """The same rule in C and in NumPy: the same iterates to rounding, until a trial step lands on
    the line search's boundary within rounding and the two take different steps from then on (late,
    and by little: then the objectives still agree)."""
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.planners.pgd import solve_pgd

    model = random_model(activation, [48, 32, 8], seed=21)
    pts, yaw, durations = evaluation_sets(6, 9400, SamplerConfig.test_set())
    problem = planning_problem(pts, yaw, durations)
    model.input_mean, model.input_std = problem.c0.mean(axis=0), problem.c0.std(axis=0) + 1e-3

    class NumpyOnly:  # the model without its compiled objective: PGD's NumPy loop
        value, value_and_grad = model.value, model.value_and_grad
        value_and_tape, grad_from_tape = model.value_and_tape, model.grad_from_tape

    for weight in (1.0, 300.0):
        C, info = solve_pgd(problem, model, weight)
        C_np, info_np = solve_pgd(problem, NumpyOnly(), weight)
        scale = np.abs(info_np["path"]).max()
        np.testing.assert_allclose(info["path"][:6], info_np["path"][:6], rtol=0, atol=1e-9 * scale)
        J, J_np = objective(problem, model, weight, C)[0], objective(problem, model, weight, C_np)[0]
        np.testing.assert_allclose(J, J_np, rtol=1e-6)
        assert (info["success"] == info_np["success"]).all()


def test_compiled_pgd_gives_the_same_bits_on_any_number_of_threads():
    """The compiled PGD shares the sets out over threads, each set one thread's work from start to end:
    one thread and two give the same iterates and objectives, bit for bit."""
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.planners.pgd import _compiled

    model = random_model("relu", [48, 32, 8], seed=22)
    pts, yaw, durations = evaluation_sets(9, 9401, SamplerConfig.test_set())
    problem = planning_problem(pts, yaw, durations)
    model.input_mean, model.input_std = problem.c0.mean(axis=0), problem.c0.std(axis=0) + 1e-3
    compiled = _compiled(model, problem)
    out = {}
    for threads in (1, 2):
        step = np.full(problem.B, 1e-3)
        path, J = compiled.pgd(problem.c0, problem.H, problem.P, step, 300.0, 12, threads=threads)
        out[threads] = (path, J, step)
    for a, b in zip(out[1], out[2]):
        np.testing.assert_array_equal(a, b)
    assert np.ptp(out[1][0][-1], axis=0).max() > 0  # the sets moved, each its own way
