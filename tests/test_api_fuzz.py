"""Property-based fuzzing of the Python API's entry points with NumPy arrays of any dtype and shape
(masked ones too): each call returns a result or raises InputError, never another exception, and a
result is finite. The default profile (``make test``) runs 150 examples per entry point,
derandomized; ``DRAGAWARE_FUZZ=explore`` runs the long profile of test_cli_fuzz."""

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import dragaware as da
from dragaware.learned.model import TrackingCostModel

settings.register_profile("api-default", max_examples=150, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("api-explore", max_examples=int(os.environ.get("DRAGAWARE_FUZZ_EXAMPLES", "20000")),
                          deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
PROFILE = settings.get_profile("api-explore" if os.environ.get("DRAGAWARE_FUZZ") == "explore" else "api-default")

KF = np.array([[0.0, 0.0, 1.0], [1.5, 0.5, 1.2], [2.5, -0.5, 1.0], [3.5, 0.5, 1.5]])

dtypes = st.one_of(hnp.scalar_dtypes(), hnp.byte_string_dtypes(), hnp.unicode_string_dtypes(),
                   st.just(np.dtype(object)), hnp.nested_dtypes(max_itemsize=32))


def arrays(shape):
    """Arrays of any dtype with the given shape strategy, some of them masked."""
    plain = dtypes.flatmap(lambda dt: hnp.arrays(dt, shape))
    masked = st.tuples(plain, st.booleans()).map(lambda t: np.ma.masked_array(t[0], mask=np.full(t[0].shape, t[1])))
    return st.one_of(plain, plain, plain, masked)


def near(shape):
    """Shapes around ``shape``: itself, and others of 0 to 3 dimensions."""
    return st.one_of(st.just(shape), hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6))


def _accepted_or_input_error(call):
    try:
        result = call()
    except da.InputError:
        return None
    return result


@pytest.fixture(scope="module")
def model():
    return TrackingCostModel.load(da.bundled_model(0.0))


@settings(PROFILE)
@given(points=arrays(near((4, 3))))
def test_plan_points(points):
    plan = _accepted_or_input_error(lambda: da.plan(points))
    if plan is not None:
        assert np.isfinite(plan.coefficients).all()


@settings(PROFILE)
@given(yaw=arrays(near((4,))), v_avg=arrays(near(())))
def test_plan_yaw_and_speed(yaw, v_avg):
    _accepted_or_input_error(lambda: da.plan(KF, yaw=yaw))
    _accepted_or_input_error(lambda: da.plan(KF, v_avg=v_avg[()] if v_avg.ndim == 0 else v_avg))


@settings(PROFILE)
@given(C=arrays(near((2, 96))))
def test_model_predict(model, C):
    cost = _accepted_or_input_error(lambda: model.predict(C))
    if cost is not None:
        assert np.isfinite(cost).all() and (cost > 0).all()


@settings(PROFILE)
@given(kp=arrays(near((3,))), ka=arrays(near(())))
def test_gains(kp, ka):
    gains = _accepted_or_input_error(lambda: da.SE3Gains(kp_pos=kp, kp_att=ka[()] if ka.ndim == 0 else ka))
    if gains is not None:
        assert all(np.isfinite(g) and g > 0 for g in (*gains.kp_pos, gains.kp_att))


@settings(PROFILE)
@given(noise=arrays(near(())), seed=arrays(near(())))
def test_simulate_noise_and_seed(noise, seed):
    plan = da.plan(KF)
    scalar = lambda a: a[()] if a.ndim == 0 else a  # noqa: E731
    run = _accepted_or_input_error(lambda: da.simulate(plan, motor_noise=scalar(noise), seed=scalar(seed)))
    if run is not None:
        assert np.isfinite(run.position_error)
