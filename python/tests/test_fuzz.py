"""Random inputs never crash the interpreter or escape as anything but the
documented exceptions: NaN, inf, huge and tiny values, random shapes,
dtypes and layouts. Hypothesis runs derandomized, so CI is repeatable."""

from __future__ import annotations

import numpy as np
import pmech
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from reference import HOME

P = pmech.Params.paper()
EXPECTED = (pmech.PmechError, TypeError, ValueError)
FUZZ = settings(
    max_examples=150, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)

# Mostly the mechanism's scale (to get past the first checks), sometimes anything.
values = st.one_of(
    st.floats(-1.5, 1.5),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-308, 5e-324, 1e308, -1e308, np.pi / 2, 0.7]),
)


def items(shape: tuple[int, ...]):
    """(shape) or (N, *shape) float64 arrays of fuzzed values."""
    batched = st.integers(0, 6).map(lambda n: (n, *shape))
    return hnp.arrays(np.float64, st.one_of(st.just(shape), batched), elements=values)


def anything():
    """Arrays of random shape, dtype and layout, and a few non-arrays."""
    dtypes = st.sampled_from([np.float64, np.float32, np.int64, np.bool_, np.complex128, np.dtype(">f8")])
    arrays = hnp.arrays(dtypes, hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=5))
    strided = hnp.arrays(np.float64, st.sampled_from([(6,), (8, 6), (3, 8)])).map(lambda a: a[..., ::2])
    others = st.sampled_from([None, 0.7, "x", [0.7, 0.0, 0.0], (1, 2, 3), object()])
    return st.one_of(arrays, strided, others)


def call(f, *args):
    """f(*args), allowing only the documented exceptions."""
    try:
        return f(*args)
    except EXPECTED:
        return None


def lead(a: np.ndarray, item: tuple[int, ...]) -> tuple[int, ...]:
    return a.shape[: a.ndim - len(item)]


@FUZZ
@given(items((3,)))
def test_pose_functions(x):
    for f, item in [(pmech.ik, (4,)), (pmech.inverse_jacobian, (4, 3)), (pmech.joint_jacobian, (4, 6))]:
        out = call(f, P, x)
        if out is not None:
            assert out.shape == (*lead(x, (3,)), *item)
    geometry = call(pmech.inverse_kinematics, P, x)
    if geometry is not None:
        assert geometry.directions.shape == (*lead(x, (3,)), 4, 3)
    for f in (pmech.pose, pmech.platform_jacobian):
        call(f, x)


@FUZZ
@given(items((3,)), st.data())
def test_pose_and_rate(x, data):
    xdot = data.draw(hnp.arrays(np.float64, x.shape, elements=values))
    out = call(pmech.acceleration_bias, P, x, xdot)
    if out is not None:
        assert out.shape == (*lead(x, (3,)), 4)
    out = call(pmech.inverse_jacobian_rate, P, x, xdot)
    if out is not None:
        assert out.shape == (*lead(x, (3,)), 4, 3)
    call(pmech.platform_jacobian_rate, x, xdot)


@FUZZ
@given(items((4, 3)))
def test_jacobian_functions(j0):
    out = call(pmech.forward_jacobian, j0)
    if out is not None:
        assert out.shape == (*lead(j0, (4, 3)), 3, 4)
    c = call(pmech.conditioning, j0)
    if c is not None:
        c.condition_number()


@FUZZ
@given(items((3, 3)), st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True))
def test_task_from_rotation_height(rotation, height, tolerance):
    h = height if rotation.ndim == 2 else np.full(rotation.shape[0], height)
    out = call(pmech.task_from_rotation_height, rotation, h, tolerance)
    if out is not None:
        assert np.all(np.isfinite(out))


@FUZZ
@given(items((4,)), st.one_of(st.just(HOME), hnp.arrays(np.float64, (3,), elements=values)))
def test_forward_kinematics(lengths, initial):
    fk = call(pmech.forward_kinematics, P, lengths, initial)
    if fk is not None:
        assert np.all(np.isfinite(fk.task))
        assert np.all(np.abs(fk.residual_norm()) <= 1e-6)
    call(pmech.check_stroke, P, lengths)


@FUZZ
@given(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-5, 500),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(allow_nan=True, allow_infinity=True),
)
def test_forward_kinematics_options(step_tolerance, max_iterations, residual_tolerance, initial_damping):
    options = call(
        lambda: pmech.FkOptions(
            step_tolerance=step_tolerance,
            max_iterations=max_iterations,
            residual_tolerance=residual_tolerance,
            initial_damping=initial_damping,
        )
    )
    assert (options is None) == (max_iterations < 0)
    if options is not None:
        fk = call(pmech.forward_kinematics, P, pmech.ik(P, np.array([0.7, 0.3, -0.2])), HOME, options)
        if fk is not None:
            assert fk.residual_norm() <= residual_tolerance


def test_seeded_batches_with_bad_rows():
    """Large batches of plausible poses salted with NaN, inf, huge values and
    alpha at +-pi/2: the error names the first bad row, found independently."""
    rng = np.random.default_rng(40)
    for _ in range(20):
        n = int(rng.integers(1, 20_000))
        x = np.column_stack([rng.uniform(0.6, 0.8, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)])
        for _ in range(int(rng.integers(0, 4))):
            x[rng.integers(n), rng.integers(3)] = rng.choice([np.nan, np.inf, -np.inf, 1e308, np.pi / 2])
        with np.errstate(invalid="ignore"):
            bad = ~np.all(np.isfinite(x), axis=1) | (np.cos(x[:, 1]) < pmech.COS_ALPHA_MIN)
        try:
            d = pmech.ik(P, x)
        except pmech.KinematicsError as e:
            assert bad.any() and e.row == int(np.argmax(bad)), (e, np.flatnonzero(bad))
        else:
            assert not bad.any()
            assert d.shape == (n, 4)


@FUZZ
@given(anything())
def test_any_argument(value):
    for f in (pmech.pose, pmech.platform_jacobian, pmech.forward_jacobian, pmech.conditioning):
        call(f, value)
    for f in (pmech.ik, pmech.inverse_kinematics, pmech.inverse_jacobian, pmech.check_stroke):
        call(f, P, value)
    call(pmech.forward_kinematics, P, value, HOME)
    call(pmech.forward_kinematics, P, pmech.ik(P, HOME), value)
    call(pmech.task_from_rotation_height, value, 0.7, 1e-9)
    call(pmech.task_from_rotation_height, np.eye(3), value, 1e-9)


FIELDS = list(P.values())


@FUZZ
@given(st.sampled_from(FIELDS), st.one_of(values, anything()))
def test_params(name, value):
    params = call(lambda: pmech.Params(**{**P.values(), name: value}))
    if params is not None:
        assert params == pmech.Params(**params.values())
