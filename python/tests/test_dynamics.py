"""Dynamics (pm_core::dynamics) against independent references: M symmetric
positive definite, C and N from finite differences of M and V (Christoffel
symbols, ∂V/∂X), the wrench through J_p, inverse∘forward dynamics, the
SPEC §6 statics; vectorised = scalar; the error paths."""

from __future__ import annotations

import numpy as np
import pmech
import pytest
from reference import HOME

P = pmech.Params.paper()
MODELS = ["paper", "exact"]
POSES = np.array([[0.7, 0.0, 0.0], [0.71, 0.3, -0.2], [0.69, -0.45, 0.4], [0.72, 0.1, 0.5]])
RNG = np.random.default_rng(6)
VELOCITIES = RNG.normal(scale=0.5, size=POSES.shape)
ACCELERATIONS = RNG.normal(scale=2.0, size=POSES.shape)
H = 1e-6


def mass_partials(x: np.ndarray, model: str) -> np.ndarray:
    """∂M/∂x_i (3, 3, 3) by central differences of the binding's M."""
    steps = np.eye(3) * H
    plus = pmech.mass_matrix(P, np.ascontiguousarray(x + steps), model)
    minus = pmech.mass_matrix(P, np.ascontiguousarray(x - steps), model)
    return (plus - minus) / (2 * H)


@pytest.mark.parametrize("model", MODELS)
def test_mass_matrix_is_symmetric_positive_definite(model):
    m = pmech.mass_matrix(P, POSES, model)
    assert m.shape == (len(POSES), 3, 3)
    np.testing.assert_allclose(m, np.transpose(m, (0, 2, 1)), rtol=0, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(m) > 0)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("row", range(len(POSES)))
def test_coriolis_is_the_christoffel_contraction(model, row):
    x, v = POSES[row], VELOCITIES[row]
    dm = mass_partials(x, model)  # dm[i] = ∂M/∂x_i
    mdot = np.einsum("ijk,i->jk", dm, v)
    expected = mdot @ v - 0.5 * np.einsum("kij,i,j->k", dm, v, v)
    np.testing.assert_allclose(pmech.coriolis_vector(P, x, v, model), expected, rtol=1e-6, atol=1e-6)
    c = pmech.coriolis_matrix(P, x, v, model)
    np.testing.assert_allclose(c @ v, expected, rtol=1e-6, atol=1e-6)
    skew = mdot - 2 * c  # Property 2
    np.testing.assert_allclose(skew, -skew.T, atol=1e-5)


@pytest.mark.parametrize("model", MODELS)
def test_gravity_is_the_gradient_of_the_potential(model):
    for x in POSES:
        steps = np.eye(3) * H
        grad = (pmech.potential_energy(P, x + steps) - pmech.potential_energy(P, x - steps)) / (2 * H)
        np.testing.assert_allclose(pmech.generalized_gravity(P, x, model), grad, rtol=1e-7, atol=1e-6)


def test_wrench_enters_through_the_platform_jacobian():
    wrench = np.array([10.0, -20.0, 150.0, 3.0, -4.0, 5.0])
    for x in POSES:
        jp = pmech.platform_jacobian(x).stacked()
        loaded = pmech.generalized_gravity(P, x, "exact", wrench)
        np.testing.assert_allclose(loaded, pmech.generalized_gravity(P, x, "exact") - jp.T @ wrench, atol=1e-10)


@pytest.mark.parametrize("model", MODELS)
def test_task_force_is_m_xddot_plus_c_xdot_plus_n(model):
    wrench = np.array([0.0, 0.0, -150.0, 1.0, 0.0, 0.0])
    f = pmech.task_force(P, POSES, VELOCITIES, ACCELERATIONS, model, wrench)
    m = pmech.mass_matrix(P, POSES, model)
    expected = (
        np.einsum("nij,nj->ni", m, ACCELERATIONS)
        + pmech.coriolis_vector(P, POSES, VELOCITIES, model)
        + pmech.generalized_gravity(P, POSES, model, wrench)
    )
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("model", MODELS)
def test_reference_task_force_is_m_xddot_d_plus_c_xdot_d_plus_n(model):
    wrench = np.array([0.0, 0.0, -150.0, 1.0, 0.0, 0.0])
    reference_velocity = VELOCITIES[::-1] * 0.7
    f = pmech.reference_task_force(P, POSES, VELOCITIES, reference_velocity, ACCELERATIONS, model, wrench)
    m = pmech.mass_matrix(P, POSES, model)
    c = pmech.coriolis_matrix(P, POSES, VELOCITIES, model)
    expected = (
        np.einsum("nij,nj->ni", m, ACCELERATIONS)
        + np.einsum("nij,nj->ni", c, reference_velocity)
        + pmech.generalized_gravity(P, POSES, model, wrench)
    )
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-9)
    # With Ẋ_d = Ẋ it is the inverse dynamics.
    same = pmech.reference_task_force(P, POSES, VELOCITIES, VELOCITIES, ACCELERATIONS, model, wrench)
    np.testing.assert_allclose(same, pmech.task_force(P, POSES, VELOCITIES, ACCELERATIONS, model, wrench), rtol=1e-12, atol=1e-9)
    with pytest.raises(ValueError, match="reference_acceleration"):
        pmech.reference_task_force(P, POSES, VELOCITIES, reference_velocity, ACCELERATIONS[:1], model)
    nan = np.array([np.nan, 0.0, 0.0])
    with pytest.raises(pmech.DynamicsError):
        pmech.reference_task_force(P, POSES[0], VELOCITIES[0], nan, ACCELERATIONS[0], model)


@pytest.mark.parametrize("model", MODELS)
def test_forward_dynamics_inverts_inverse_dynamics(model):
    f = pmech.task_force(P, POSES, VELOCITIES, ACCELERATIONS, model)
    tau = pmech.minimum_norm(P, POSES, f)
    back = pmech.forward_dynamics(P, POSES, VELOCITIES, tau, model)
    np.testing.assert_allclose(back, ACCELERATIONS, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("model", MODELS)
def test_kinetic_energy_is_the_quadratic_form(model):
    m = pmech.mass_matrix(P, POSES, model)
    t = pmech.kinetic_energy(P, POSES, VELOCITIES, model)
    np.testing.assert_allclose(t, 0.5 * np.einsum("ni,nij,nj->n", VELOCITIES, m, VELOCITIES), rtol=1e-12)


def test_models_differ_only_by_the_spr_spin():
    """At rest, or for a pure height motion (no ω_p), the two models agree."""
    np.testing.assert_allclose(pmech.mass_matrix(P, HOME, "paper")[0, 0], pmech.mass_matrix(P, HOME, "exact")[0, 0])
    x = POSES[1]
    assert not np.array_equal(pmech.mass_matrix(P, x, "paper"), pmech.mass_matrix(P, x, "exact"))
    np.testing.assert_array_equal(pmech.generalized_gravity(P, x, "paper"), pmech.generalized_gravity(P, x, "exact"))


def test_spec_statics():
    """SPEC §6: at X = [0.7, 0, 0] at rest every limb holds 42.855988 N."""
    for model in MODELS:
        tau = pmech.minimum_norm(P, HOME, pmech.task_force(P, HOME, np.zeros(3), np.zeros(3), model))
        np.testing.assert_allclose(tau, np.full(4, 42.855988), atol=5e-7)


def test_vectorised_equals_scalar():
    wrench = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    tau = np.array([40.0, 45.0, 41.0, 44.0])
    taus = np.tile(tau, (len(POSES), 1))
    batched = {
        "M": pmech.mass_matrix(P, POSES, "exact"),
        "C": pmech.coriolis_matrix(P, POSES, VELOCITIES, "exact"),
        "Cv": pmech.coriolis_vector(P, POSES, VELOCITIES),
        "N": pmech.generalized_gravity(P, POSES, "paper", wrench),
        "F": pmech.task_force(P, POSES, VELOCITIES, ACCELERATIONS, "exact", wrench),
        "A": pmech.forward_dynamics(P, POSES, VELOCITIES, taus, "exact", wrench),
        "T": pmech.kinetic_energy(P, POSES, VELOCITIES, "exact"),
        "V": pmech.potential_energy(P, POSES),
    }
    for k, (x, v, a) in enumerate(zip(POSES, VELOCITIES, ACCELERATIONS)):
        single = {
            "M": pmech.mass_matrix(P, x, "exact"),
            "C": pmech.coriolis_matrix(P, x, v, "exact"),
            "Cv": pmech.coriolis_vector(P, x, v),
            "N": pmech.generalized_gravity(P, x, "paper", wrench),
            "F": pmech.task_force(P, x, v, a, "exact", wrench),
            "A": pmech.forward_dynamics(P, x, v, tau, "exact", wrench),
            "T": pmech.kinetic_energy(P, x, v, "exact"),
            "V": pmech.potential_energy(P, x),
        }
        for name, value in single.items():
            np.testing.assert_array_equal(batched[name][k], value, err_msg=name)
    assert isinstance(single["T"], float) and isinstance(single["V"], float)
    assert batched["T"].shape == (len(POSES),)


def test_default_model_is_paper():
    x, v = POSES[1], VELOCITIES[1]
    np.testing.assert_array_equal(pmech.mass_matrix(P, x), pmech.mass_matrix(P, x, "paper"))
    np.testing.assert_array_equal(pmech.coriolis_vector(P, x, v), pmech.coriolis_vector(P, x, v, model="paper"))


def test_errors():
    z = np.zeros(3)
    with pytest.raises(ValueError, match='^model must be "paper" or "exact", got "bogus"$'):
        pmech.mass_matrix(P, HOME, "bogus")  # type: ignore[arg-type]
    with pytest.raises(pmech.DynamicsError, match="^input is not finite$"):
        pmech.task_force(P, HOME, np.array([np.nan, 0, 0]), z)
    # N(X) is not checked in pm-core: a non-finite wrench gives a non-finite N
    assert not np.all(np.isfinite(pmech.generalized_gravity(P, HOME, wrench=np.array([0, 0, np.inf, 0, 0, 0.0]))))
    with pytest.raises(pmech.DynamicsError, match="^input is not finite$"):
        pmech.forward_dynamics(P, HOME, z, np.array([1.0, np.inf, 0.0, 0.0]))
    with pytest.raises(pmech.DynamicsError, match="^kinematics: ") as err:
        pmech.mass_matrix(P, np.array([0.7, np.pi / 2, 0.0]))
    assert err.value.row is None
    bad = POSES.copy()
    bad[2, 0] = np.nan
    with pytest.raises(pmech.DynamicsError, match="^row 2: kinematics: input is not finite") as err:
        pmech.coriolis_vector(P, bad, VELOCITIES)
    assert err.value.row == 2
    with pytest.raises(ValueError, match=r"^tau must have shape \(4, 4\) to match x"):
        pmech.forward_dynamics(P, POSES, VELOCITIES, np.zeros(4))
    with pytest.raises(ValueError, match=r"^wrench must have shape \(6,\), got \(2, 6\)"):
        pmech.generalized_gravity(P, HOME, wrench=np.zeros((2, 6)))
    with pytest.raises(TypeError, match=r"^wrench must be a numpy.ndarray of float64 with shape \(6,\), got list"):
        pmech.task_force(P, HOME, z, z, wrench=[0.0] * 6)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^wrench must have dtype float64"):
        pmech.forward_dynamics(P, HOME, z, np.zeros(4), wrench=np.zeros(6, dtype=np.float32))
