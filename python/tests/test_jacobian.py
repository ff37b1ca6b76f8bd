"""Jacobians against finite differences and numpy's linear algebra."""

from __future__ import annotations

import numpy as np
import pmech
import pytest
from reference import numeric_jacobian, random_poses, reference_lengths, reference_position, rotation

POSES = random_poses(np.random.default_rng(10), 25)


def vee(skew: np.ndarray) -> np.ndarray:
    return np.array([skew[2, 1], skew[0, 2], skew[1, 0]])


@pytest.mark.parametrize("x", POSES)
def test_inverse_jacobian_is_derivative_of_lengths(params, x):
    j0 = pmech.inverse_jacobian(params, x)
    assert j0.shape == (4, 3)
    np.testing.assert_allclose(j0, numeric_jacobian(reference_lengths, x), rtol=0, atol=1e-8)
    np.testing.assert_allclose(j0, numeric_jacobian(lambda y: pmech.ik(params, y), x), rtol=0, atol=1e-8)


@pytest.mark.parametrize("x", POSES)
def test_platform_jacobian_is_derivative_of_pose(x):
    jp = pmech.platform_jacobian(x)
    np.testing.assert_allclose(jp.linear, numeric_jacobian(reference_position, x), rtol=0, atol=1e-8)
    r = rotation(x[1], x[2])
    dr = numeric_jacobian(lambda y: rotation(y[1], y[2]), x)  # (3, 3, 3): dR/dx_j in [..., j]
    omega = np.column_stack([vee(dr[:, :, j] @ r.T) for j in range(3)])
    np.testing.assert_allclose(jp.angular, omega, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(jp.stacked(), np.vstack([jp.linear, jp.angular]))


@pytest.mark.parametrize("x", POSES[:10])
def test_inverse_jacobian_is_jq_jp(params, x):
    jq = pmech.joint_jacobian(params, x)
    assert jq.shape == (4, 6)
    np.testing.assert_allclose(jq @ pmech.platform_jacobian(x).stacked(), pmech.inverse_jacobian(params, x), atol=1e-14)


def test_platform_jacobian_rate_is_time_derivative():
    rng = np.random.default_rng(11)
    h = 1e-6
    for x in POSES[:10]:
        xdot = rng.normal(size=3)
        rate = pmech.platform_jacobian_rate(x, xdot)
        plus, minus = pmech.platform_jacobian(x + h * xdot), pmech.platform_jacobian(x - h * xdot)
        np.testing.assert_allclose(rate.linear, (plus.linear - minus.linear) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(rate.angular, (plus.angular - minus.angular) / (2 * h), atol=1e-7)


def test_acceleration_bias_is_second_derivative_of_lengths(params):
    """q(t) = d(x + t xdot): q'' at t = 0 is J_0 * 0 + bias (eq 5)."""
    rng = np.random.default_rng(12)
    h = 1e-4
    for x in POSES:
        xdot = rng.normal(scale=0.5, size=3)
        bias = pmech.acceleration_bias(params, x, xdot)
        second = (reference_lengths(x + h * xdot) - 2 * reference_lengths(x) + reference_lengths(x - h * xdot)) / h**2
        np.testing.assert_allclose(bias, second, rtol=0, atol=2e-6)


def test_inverse_jacobian_rate(params):
    """J_0'(x, xdot) = d/dt J_0(x + t xdot), and J_0' xdot = acceleration_bias."""
    rng = np.random.default_rng(13)
    h = 1e-6
    for x in POSES:
        xdot = rng.normal(scale=0.5, size=3)
        rate = pmech.inverse_jacobian_rate(params, x, xdot)
        assert rate.shape == (4, 3)
        numeric = (pmech.inverse_jacobian(params, x + h * xdot) - pmech.inverse_jacobian(params, x - h * xdot)) / (
            2 * h
        )
        np.testing.assert_allclose(rate, numeric, rtol=0, atol=1e-7)
        np.testing.assert_allclose(rate @ xdot, pmech.acceleration_bias(params, x, xdot), rtol=0, atol=1e-13)


def test_forward_jacobian_is_left_inverse(params):
    j0 = pmech.inverse_jacobian(params, POSES)
    jf = pmech.forward_jacobian(j0)
    assert jf.shape == (len(POSES), 3, 4)
    np.testing.assert_allclose(jf, np.linalg.pinv(j0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(jf @ j0, np.broadcast_to(np.eye(3), (len(POSES), 3, 3)), atol=1e-13)


def test_conditioning_is_singular_values(params):
    j0 = pmech.inverse_jacobian(params, POSES)
    c = pmech.conditioning(j0)
    sv = np.linalg.svd(j0, compute_uv=False)
    np.testing.assert_allclose(c.sigma_min, sv.min(axis=1), rtol=1e-12)
    np.testing.assert_allclose(c.sigma_max, sv.max(axis=1), rtol=1e-12)
    np.testing.assert_allclose(c.condition_number(), sv.max(axis=1) / sv.min(axis=1), rtol=1e-11)
    one = pmech.conditioning(j0[0])
    assert isinstance(one.sigma_min, float) and isinstance(one.condition_number(), float)


def test_singular_jacobian(params):
    j0 = pmech.inverse_jacobian(params, POSES[0])
    j0[:, 2] = 0.0  # lose a column: rank 2
    with pytest.raises(pmech.KinematicsError, match="J_0 is singular"):
        pmech.forward_jacobian(j0)
    c = pmech.conditioning(j0)
    assert c.sigma_min == 0.0
    assert c.condition_number() == np.inf


def test_conditioning_along_paper_trajectory(params):
    """SIGMA_MIN_SINGULAR's doc: along eq 44, sigma_min stays above 0.21."""
    t = np.linspace(0.0, 5.0, 2001)
    x = np.column_stack([0.7 + 0.02 * np.sin(2 * t), np.pi / 6 * np.sin(2 * t), np.pi / 6 * np.cos(2 * t)])
    c = pmech.conditioning(pmech.inverse_jacobian(params, x))
    assert c.sigma_min.shape == (2001,)
    assert c.sigma_min.min() > 0.21
