"""Forward kinematics: FK(IK(x)) = x, warm starts, options, failures."""

from __future__ import annotations

import numpy as np
import pmech
import pytest
from reference import HOME, random_poses, reference_lengths


def test_round_trip_single(params):
    rng = np.random.default_rng(20)
    for x in random_poses(rng, 40):
        fk = pmech.forward_kinematics(params, reference_lengths(x), HOME)
        np.testing.assert_allclose(fk.task, x, rtol=0, atol=1e-10)
        assert fk.task.shape == (3,)
        assert fk.residual.shape == (4,)
        assert isinstance(fk.iterations, int) and 1 <= fk.iterations <= 60
        assert isinstance(fk.residual_norm(), float) and fk.residual_norm() < 1e-12
        np.testing.assert_array_equal(fk.task, fk.limbs.pose.task)
        np.testing.assert_allclose(fk.limbs.lengths - reference_lengths(x), fk.residual, atol=1e-15)


def test_round_trip_trajectory_warm_start(params):
    """(3,) initial: row k starts from row k-1's solution (a control loop)."""
    t = np.linspace(0.0, 5.0, 501)
    x = np.column_stack([0.7 + 0.02 * np.sin(2 * t), np.pi / 6 * np.sin(2 * t), np.pi / 6 * np.cos(2 * t)])
    d = pmech.ik(params, x)
    fk = pmech.forward_kinematics(params, d, x[0])
    np.testing.assert_allclose(fk.task, x, rtol=0, atol=1e-10)
    assert fk.iterations.shape == (501,) and fk.iterations.dtype == np.int64
    assert fk.residual_norm().shape == (501,)
    # Warm start equals chaining single calls by hand, bit for bit.
    start, chained = x[0], []
    for row in d[:20]:
        start = pmech.forward_kinematics(params, row, start).task
        chained.append(start)
    np.testing.assert_array_equal(fk.task[:20], np.array(chained))
    # A warm start needs fewer iterations than a cold one from HOME.
    cold = pmech.forward_kinematics(params, d, np.broadcast_to(HOME, x.shape).copy())
    np.testing.assert_allclose(cold.task, x, rtol=0, atol=1e-10)
    assert fk.iterations[1:].mean() < cold.iterations[1:].mean()


def test_per_row_initial_equals_single_calls(params):
    x = random_poses(np.random.default_rng(21), 30)
    d = pmech.ik(params, x)
    initial = x + 0.05
    fk = pmech.forward_kinematics(params, d, initial)
    for k in range(30):
        one = pmech.forward_kinematics(params, d[k], initial[k])
        np.testing.assert_array_equal(fk.task[k], one.task)
        np.testing.assert_array_equal(fk.residual[k], one.residual)
        assert fk.iterations[k] == one.iterations


def test_inconsistent_lengths(params):
    d = reference_lengths(np.array([0.7, 0.2, -0.1]))
    d[3] += 1e-3  # a sensor 1 mm off: no pose fits all four
    with pytest.raises(pmech.KinematicsError, match="measured lengths are inconsistent: residual"):
        pmech.forward_kinematics(params, d, HOME)
    loose = pmech.FkOptions(residual_tolerance=1e-2)
    fk = pmech.forward_kinematics(params, d, HOME, loose)
    assert 1e-4 < fk.residual_norm() < 1e-3


def test_options(params):
    default = pmech.FkOptions()
    assert default == pmech.FkOptions(
        step_tolerance=1e-13, max_iterations=60, residual_tolerance=1e-6, initial_damping=0.0
    )
    assert (default.step_tolerance, default.max_iterations) == (1e-13, 60)
    assert (default.residual_tolerance, default.initial_damping) == (1e-6, 0.0)
    assert "max_iterations=60" in repr(default)
    d = reference_lengths(np.array([0.75, 0.5, -0.5]))
    with pytest.raises(pmech.KinematicsError, match="did not converge in 2 iterations"):
        pmech.forward_kinematics(params, d, HOME, pmech.FkOptions(max_iterations=2))
    with pytest.raises(AttributeError):
        default.max_iterations = 3  # type: ignore[misc]


def test_failures_name_the_row(params):
    d = pmech.ik(params, random_poses(np.random.default_rng(22), 6))
    d[4, 2] = 0.2
    with pytest.raises(pmech.KinematicsError, match="^row 4: limb 3 length 0.2 m is outside the stroke") as e:
        pmech.forward_kinematics(params, d, HOME)
    assert e.value.row == 4
    with pytest.raises(pmech.KinematicsError, match="input is not finite"):
        pmech.forward_kinematics(params, d[0], np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(pmech.KinematicsError, match="tilt alpha"):
        pmech.forward_kinematics(params, d[0], np.array([0.7, 2.0, 0.0]))


def test_initial_shape_must_match(params):
    d = np.full((5, 4), 0.72)
    with pytest.raises(ValueError, match=r"initial must have shape \(3,\) or \(5, 3\) to match lengths"):
        pmech.forward_kinematics(params, d, np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"initial must have shape \(3,\) to match lengths"):
        pmech.forward_kinematics(params, d[0], np.zeros((5, 3)))


def test_empty_batch(params):
    fk = pmech.forward_kinematics(params, np.zeros((0, 4)), HOME)
    assert fk.task.shape == (0, 3) and fk.residual.shape == (0, 4) and fk.iterations.shape == (0,)
