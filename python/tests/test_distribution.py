"""Force distribution (pm_core::distribution): J_0ᵀ τ = F_X, the null space,
the bounds, the SPEC §6 statics; vectorised = scalar; the error paths."""

from __future__ import annotations

import numpy as np
import pmech
import pytest
from reference import HOME

P = pmech.Params.paper()
POSES = np.array([[0.7, 0.0, 0.0], [0.71, 0.3, -0.2], [0.69, -0.2, 0.2]])
FORCES = np.array([[300.0, 5.0, -4.0], [150.0, 20.0, 10.0], [400.0, 10.0, 5.0]])
LIMIT = np.full(4, 2000.0)


def test_minimum_norm_solves_and_is_orthogonal_to_the_null_space():
    tau = pmech.minimum_norm(P, POSES, FORCES)
    j0 = pmech.inverse_jacobian(P, POSES)
    n = pmech.null_space(P, POSES)
    np.testing.assert_allclose(np.einsum("nij,ni->nj", j0, tau), FORCES, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(np.einsum("nij,ni->nj", j0, n), 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, rtol=1e-14)
    assert np.all(n[:, 3] >= 0)
    np.testing.assert_allclose(np.einsum("ni,ni->n", tau, n), 0, atol=1e-9)
    # the Moore-Penrose solution, independently
    for k, x in enumerate(POSES):
        np.testing.assert_allclose(tau[k], np.linalg.pinv(j0[k].T) @ FORCES[k], rtol=1e-10)


def test_spec_statics():
    """SPEC §6: every limb 42.855988 N at X = [0.7, 0, 0] at rest."""
    tau = pmech.minimum_norm(P, HOME, pmech.generalized_gravity(P, HOME))
    np.testing.assert_allclose(tau, np.full(4, 42.855988), atol=5e-7)
    unbounded = pmech.bounded(P, HOME, pmech.generalized_gravity(P, HOME), -LIMIT, LIMIT)
    np.testing.assert_allclose(unbounded.forces, tau, atol=1e-12)
    assert unbounded.preload == 0.0


def test_bounded_meets_the_limits_with_the_smallest_preload():
    floor = np.full(4, 5.0)
    d = pmech.bounded(P, POSES, FORCES, floor, LIMIT)
    j0 = pmech.inverse_jacobian(P, POSES)
    np.testing.assert_allclose(np.einsum("nij,ni->nj", j0, d.forces), FORCES, rtol=1e-12, atol=1e-9)
    assert np.all(d.forces >= floor - 1e-9) and np.all(d.forces <= LIMIT + 1e-9)
    tau0 = pmech.minimum_norm(P, POSES, FORCES)
    np.testing.assert_allclose(d.forces, tau0 + d.preload[:, None] * d.null_space, atol=1e-9)
    np.testing.assert_array_equal(d.null_space, pmech.null_space(P, POSES))
    # the smallest preload: none where τ_0 is inside, else some limb sits on its floor
    assert d.preload[0] == 0.0 and np.all(d.preload[1:] < 0)
    assert np.all(np.min(np.abs(d.forces[1:] - floor), axis=1) < 1e-9)
    assert d.preload.shape == (len(POSES),)
    assert repr(pmech.bounded(P, HOME, FORCES[0], floor, LIMIT)).startswith("Distribution(forces=array([")


def test_vectorised_equals_scalar():
    floor = np.full(4, 5.0)
    tau = pmech.minimum_norm(P, POSES, FORCES)
    n = pmech.null_space(P, POSES)
    d = pmech.bounded(P, POSES, FORCES, floor, LIMIT)
    for k, (x, f) in enumerate(zip(POSES, FORCES)):
        np.testing.assert_array_equal(pmech.minimum_norm(P, x, f), tau[k])
        np.testing.assert_array_equal(pmech.null_space(P, x), n[k])
        one = pmech.bounded(P, x, f, floor, LIMIT)
        np.testing.assert_array_equal(one.forces, d.forces[k])
        assert isinstance(one.preload, float) and one.preload == d.preload[k]


def test_errors():
    f = FORCES[0]
    collide = r"^limits of limb \d \(preload >= .* N\) and limb \d \(preload <= .* N\) collide$"
    with pytest.raises(pmech.DistributionError, match=collide):
        pmech.bounded(P, HOME, f, np.full(4, 100.0), np.full(4, 120.0))
    with pytest.raises(pmech.DistributionError, match="^limb 3 has min > max$"):
        pmech.bounded(P, HOME, f, np.array([0.0, 0.0, 10.0, 0.0]), np.array([1.0, 1.0, 1.0, 1.0]) * 5)
    with pytest.raises(pmech.DistributionError, match="^task force or bounds not finite$"):
        pmech.minimum_norm(P, HOME, np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(pmech.DistributionError, match="^task force or bounds not finite$"):
        pmech.bounded(P, HOME, f, np.full(4, -np.inf), LIMIT)
    with pytest.raises(pmech.DistributionError, match="^kinematics: "):
        pmech.minimum_norm(P, np.array([0.7, np.pi / 2, 0.0]), f)
    with pytest.raises(pmech.KinematicsError):
        pmech.null_space(P, np.array([0.7, np.pi / 2, 0.0]))
    bad = FORCES.copy()
    bad[1, 2] = np.inf
    with pytest.raises(pmech.DistributionError, match="^row 1: ") as err:
        pmech.bounded(P, POSES, bad, -LIMIT, LIMIT)
    assert err.value.row == 1
    with pytest.raises(ValueError, match=r"^task_force must have shape \(3, 3\) to match x"):
        pmech.minimum_norm(P, POSES, f)
    with pytest.raises(ValueError, match=r"^min must have shape \(4,\), got \(3, 4\)"):
        pmech.bounded(P, POSES, FORCES, np.zeros((3, 4)), LIMIT)
