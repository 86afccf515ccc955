import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from rotorpy.trajectories.minsnap import MinSnap

from conftest import examples, meets_constraints, normalised_columns, random_keyframes
from dragaware import spline
from dragaware.planners.minsnap import minsnap_coefficients


def test_minsnap_equals_rotorpy_on_dense_samples():
    rng = np.random.default_rng(0)
    pts, yaw = random_keyframes(rng, 25, n_points=rng.integers(2, 7))
    worst = 0.0
    for p, y in zip(pts, yaw):
        d = spline.time_allocation(p, 2.0)
        C = minsnap_coefficients(p, y, d)
        ref = MinSnap(p, y, v_max=1e4, yaw_rate_max=1e4, v_avg=2.0, verbose=False)
        tk = spline.knot_times(d)
        np.testing.assert_allclose(tk, ref.t_keyframes, rtol=1e-12)
        ts = np.linspace(0, tk[-1], 800)
        for order, key, ykey in ((0, "x", "yaw"), (1, "x_dot", "yaw_dot"), (2, "x_ddot", None)):
            ours = spline.evaluate(C, tk, ts, order)
            theirs = np.array([ref.update(t)[key] for t in ts])
            worst = max(worst, np.abs(ours[:, :3] - theirs).max())
            if ykey:
                worst = max(worst, np.abs(ours[:, 3] - np.array([ref.update(t)[ykey] for t in ts])).max())
    assert worst <= 1e-6, worst


def _kkt_ok(pts, yaw, v_avg):
    d = spline.time_allocation(pts, v_avg)
    C = minsnap_coefficients(pts, yaw, d)
    c = spline.coefficients_to_vector(C)
    ok, An, _ = meets_constraints(c, pts, yaw, d)
    assert ok
    # stationarity: the gradient 2 H c has no component in the null space of A (KKT), in the same
    # normalised time, where A is well conditioned
    _, s, vt = np.linalg.svd(An)
    null = vt[np.sum(s > 1e-10 * s[0]):].T
    assert null.shape[1] == 4 * (2 * (len(pts) - 1) - 2)
    if null.shape[1]:
        g = normalised_columns(d) * (2 * spline.snap_cost_matrix(d) @ c)
        assert np.abs(null.T @ g).max() <= 1e-8 * np.abs(g).max()


@settings(max_examples=examples(60), deadline=None)
@given(
    n=st.integers(2, 6),
    seed=st.integers(0, 2**32 - 1),
    v_avg=st.floats(0.5, 4.0),
    spacing=st.floats(0.05, 5.0),
)
@example(n=2, seed=449, v_avg=4.0, spacing=0.05)  # a 15 ms segment, found by a CI run
def test_every_plan_meets_constraints_and_kkt(n, seed, v_avg, spacing):
    rng = np.random.default_rng(seed)
    pts, yaw = random_keyframes(rng, 1, n_points=n, spacing=(spacing, spacing * 1.5), yaw_range=3.0)
    _kkt_ok(pts[0], yaw[0], v_avg)


def test_batched_solve_equals_one_by_one():
    rng = np.random.default_rng(1)
    pts, yaw = random_keyframes(rng, 50)
    d = spline.time_allocation(pts, 2.0)
    batched = minsnap_coefficients(pts, yaw, d)
    single = np.stack([minsnap_coefficients(p, y, dd) for p, y, dd in zip(pts, yaw, d)])
    np.testing.assert_allclose(batched, single, rtol=1e-10, atol=1e-10)


def test_vector_ordering_roundtrip_and_counts():
    C = np.arange(3 * 4 * 8, dtype=float).reshape(3, 4, 8)
    c = spline.coefficients_to_vector(C)
    assert c[8] == C[1, 0, 0] and c[24] == C[0, 1, 0]  # (variable > segment > power)
    np.testing.assert_array_equal(spline.vector_to_coefficients(c, 3), C)
    A, _ = spline.constraint_system(np.zeros((4, 3)) + np.arange(4)[:, None], np.zeros(4), np.ones(3))
    assert A.shape == (80, 96) and np.linalg.matrix_rank(A) == 80
