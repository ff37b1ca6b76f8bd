//! Task-space dynamics `F_X = M Ẍ + C Ẋ + N` (eq 23) in the paper's or the
//! exact model (SPEC §4, pm_core::dynamics).
//!
//! Where pm-core takes the body Jacobians (`&BodyJacobians`), the Python
//! function takes what they are computed from (`params, x, model`) and runs
//! `body_jacobians(&params, &inverse_kinematics(&params, &x)?, model)`. An
//! IK failure is reported as a `DynamicsError` (pm-core's
//! `DynamicsError::Kinematics`).

use numpy::PyArrayDyn;
use pm_core::dynamics::{self as core_dynamics, BodyJacobians, Model, Wrench};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::{DynamicsError, JointVector, Params, TaskVector, Vec3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::array::{Batch, read, read_like, read_one, write, write_scalars};
use crate::errors::map_items;
use crate::params::PyParams;

/// The model named `name`: `"paper"` or `"exact"`.
pub(crate) fn model(name: &str) -> PyResult<Model> {
    match name {
        "paper" => Ok(Model::Paper),
        "exact" => Ok(Model::Exact),
        _ => Err(PyValueError::new_err(format!(
            "model must be \"paper\" or \"exact\", got {name:?}"
        ))),
    }
}

/// The name of `model` (the inverse of [`model`]).
pub(crate) const fn model_name(model: Model) -> &'static str {
    match model {
        Model::Paper => "paper",
        Model::Exact => "exact",
    }
}

/// The wrench `[f; n]` from a `(6,)` array, or no load for `None`.
fn wrench(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Wrench> {
    let Some(obj) = obj else {
        return Ok(Wrench::zero());
    };
    let w = read_one::<6, 1>("wrench", obj)?;
    Ok(Wrench {
        force: Vec3::new(w[0], w[1], w[2]),
        moment: Vec3::new(w[3], w[4], w[5]),
    })
}

/// The body Jacobians of the pose `x` (IK first).
fn jacobians(
    params: &Params,
    x: &TaskVector,
    model: Model,
) -> Result<BodyJacobians, DynamicsError> {
    let limbs = inverse_kinematics(params, x)?;
    Ok(core_dynamics::body_jacobians(params, &limbs, model))
}

/// Reads `x` and the arguments that must match it (`(name, obj)`, each
/// `(3,)` or `(N, 3)` like `x`): per row, x and the others in order.
fn read_rows(
    x: &Bound<'_, PyAny>,
    others: &[(&str, &Bound<'_, PyAny>)],
) -> PyResult<(Batch<TaskVector>, Vec<Vec<TaskVector>>)> {
    let x = read::<3, 1>("x", x)?;
    let mut columns = Vec::with_capacity(others.len());
    for (name, obj) in others {
        columns.push(read_like::<3, 1, _>(name, obj, "x", &x)?.items);
    }
    let rows = (0..x.items.len())
        .map(|i| columns.iter().map(|c| c[i]).collect())
        .collect();
    Ok((x, rows))
}

/// Runs `f` on the body Jacobians of every row of `x` and that row's other
/// task vectors; returns whether `x` was a batch.
fn per_row<T: Send>(
    params: &Bound<'_, PyParams>,
    x: &Bound<'_, PyAny>,
    others: &[(&str, &Bound<'_, PyAny>)],
    model_name: &str,
    f: impl Fn(&BodyJacobians, &[TaskVector]) -> Result<T, DynamicsError> + Send + Sync,
) -> PyResult<(bool, Vec<T>)> {
    let py = x.py();
    let params = params.get().0;
    let model = model(model_name)?;
    let (x, rows) = read_rows(x, others)?;
    let items: Vec<(TaskVector, Vec<TaskVector>)> = x.items.iter().copied().zip(rows).collect();
    let values = map_items(py, &items, x.batched, |(x, others)| {
        f(&jacobians(&params, x, model)?, others)
    })?;
    Ok((x.batched, values))
}

/// The task-space mass matrix M(X) (eq 23; the Hessian of the kinetic
/// energy in Ẋ, symmetric positive definite) (pm_core::dynamics::mass_matrix).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     model: ``"paper"`` (eq 14 limb rates, the controller's model) or
///         ``"exact"`` (true angular velocities, the plant's).
///
/// Returns:
///     M: (3, 3) or (N, 3, 3), in kg, kg·m, kg·m².
///
/// Raises:
///     DynamicsError: IK of x fails.
#[pyfunction]
#[pyo3(signature = (params, x, model="paper"))]
fn mass_matrix<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    model: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (batched, values) = per_row(params, x, &[], model, |bj, _| {
        Ok(core_dynamics::mass_matrix(bj))
    })?;
    write(x.py(), batched, &values)
}

/// The Christoffel-form Coriolis matrix C(X, Ẋ) (eq 23; Ṁ − 2C is
/// skew-symmetric) (pm_core::dynamics::coriolis_matrix).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     xdot: task velocity Ẋ, same shape as x (m/s, rad/s).
///     model: ``"paper"`` or ``"exact"``.
///
/// Returns:
///     C: (3, 3) or (N, 3, 3).
///
/// Raises:
///     DynamicsError: IK of x fails.
#[pyfunction]
#[pyo3(signature = (params, x, xdot, model="paper"))]
fn coriolis_matrix<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    xdot: &Bound<'py, PyAny>,
    model: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (batched, values) = per_row(params, x, &[("xdot", xdot)], model, |bj, v| {
        Ok(core_dynamics::coriolis_matrix(bj, &v[0]))
    })?;
    write(x.py(), batched, &values)
}

/// The Coriolis and centrifugal force C(X, Ẋ) Ẋ (eq 23)
/// (pm_core::dynamics::coriolis_vector).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     xdot: task velocity Ẋ, same shape as x (m/s, rad/s).
///     model: ``"paper"`` or ``"exact"``.
///
/// Returns:
///     C Ẋ: (3,) or (N, 3), in N, N·m, N·m.
///
/// Raises:
///     DynamicsError: IK of x fails.
#[pyfunction]
#[pyo3(signature = (params, x, xdot, model="paper"))]
fn coriolis_vector<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    xdot: &Bound<'py, PyAny>,
    model: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (batched, values) = per_row(params, x, &[("xdot", xdot)], model, |bj, v| {
        Ok(core_dynamics::coriolis_vector(bj, &v[0]))
    })?;
    write(x.py(), batched, &values)
}

/// N(X) = ∂V/∂X − J_pᵀ [f_e; n_e] (eq 23–24 with SPEC §4's sign: the limbs
/// push to hold the platform up) (pm_core::dynamics::generalized_gravity).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     model: ``"paper"`` or ``"exact"``.
///     wrench: float64 array (6,) = [f_e (N); n_e (N·m)], the external
///         wrench on the platform at A, base frame, for every row; None for
///         no load.
///
/// Returns:
///     N: (3,) or (N, 3), in N, N·m, N·m.
///
/// Raises:
///     DynamicsError: IK of x fails.
#[pyfunction]
#[pyo3(signature = (params, x, model="paper", wrench=None))]
fn generalized_gravity<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    model: &str,
    wrench: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let w = self::wrench(wrench)?;
    let (batched, values) = per_row(params, x, &[], model, |bj, _| {
        Ok(core_dynamics::generalized_gravity(bj, &w))
    })?;
    write(x.py(), batched, &values)
}

/// Inverse dynamics in task space (eq 23): F_X = M Ẍ + C Ẋ + N
/// (pm_core::dynamics::task_force).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     xdot: task velocity Ẋ, same shape as x.
///     xddot: task acceleration Ẍ, same shape as x (m/s², rad/s²).
///     model: ``"paper"`` or ``"exact"``.
///     wrench: (6,) external wrench [f_e; n_e] for every row, or None.
///
/// Returns:
///     F_X: (3,) or (N, 3), in N, N·m, N·m.
///
/// Raises:
///     DynamicsError: IK of x fails; xdot, xddot or the wrench is not finite.
#[pyfunction]
#[pyo3(signature = (params, x, xdot, xddot, model="paper", wrench=None))]
fn task_force<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    xdot: &Bound<'py, PyAny>,
    xddot: &Bound<'py, PyAny>,
    model: &str,
    wrench: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let w = self::wrench(wrench)?;
    let others = [("xdot", xdot), ("xddot", xddot)];
    let (batched, values) = per_row(params, x, &others, model, |bj, v| {
        core_dynamics::task_force(bj, &v[0], &v[1], &w)
    })?;
    write(x.py(), batched, &values)
}

/// Eq 33's model force at a reference: F = M(X) Ẍ_d + C(X, Ẋ) Ẋ_d + N(X),
/// at the pose x with its velocity Ẋ, for the reference velocity and
/// acceleration (pm_core::dynamics::reference_task_force, one pass).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     xdot: task velocity Ẋ at x, same shape as x.
///     reference_velocity: Ẋ_d, same shape as x.
///     reference_acceleration: Ẍ_d, same shape as x (m/s², rad/s²).
///     model: ``"paper"`` or ``"exact"``.
///     wrench: (6,) external wrench [f_e; n_e] for every row, or None.
///
/// Returns:
///     F: (3,) or (N, 3), in N, N·m, N·m.
///
/// Raises:
///     DynamicsError: IK of x fails; a velocity, the acceleration or the
///         wrench is not finite.
#[pyfunction]
#[pyo3(signature = (params, x, xdot, reference_velocity, reference_acceleration, model="paper", wrench=None))]
fn reference_task_force<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    xdot: &Bound<'py, PyAny>,
    reference_velocity: &Bound<'py, PyAny>,
    reference_acceleration: &Bound<'py, PyAny>,
    model: &str,
    wrench: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let w = self::wrench(wrench)?;
    let others = [
        ("xdot", xdot),
        ("reference_velocity", reference_velocity),
        ("reference_acceleration", reference_acceleration),
    ];
    let (batched, values) = per_row(params, x, &others, model, |bj, v| {
        core_dynamics::reference_task_force(bj, &v[0], &v[1], &v[2], &w)
    })?;
    write(x.py(), batched, &values)
}

/// Forward dynamics: Ẍ = M⁻¹ (J_0ᵀ τ − C Ẋ − N) (eq 23, 25), by Cholesky
/// (pm_core::dynamics::forward_dynamics).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     xdot: task velocity Ẋ, same shape as x.
///     tau: actuator forces (N), (4,) or (N, 4) matching x.
///     model: ``"paper"`` or ``"exact"``.
///     wrench: (6,) external wrench [f_e; n_e] for every row, or None.
///
/// Returns:
///     Ẍ: (3,) or (N, 3), in m/s², rad/s².
///
/// Raises:
///     DynamicsError: IK of x fails; an input is not finite; M is not
///         numerically positive definite.
#[pyfunction]
#[pyo3(signature = (params, x, xdot, tau, model="paper", wrench=None))]
fn forward_dynamics<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    xdot: &Bound<'py, PyAny>,
    tau: &Bound<'py, PyAny>,
    model: &str,
    wrench: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = x.py();
    let w = self::wrench(wrench)?;
    let p = params.get().0;
    let model = self::model(model)?;
    let (xs, rows) = read_rows(x, &[("xdot", xdot)])?;
    let taus = read_like::<4, 1, _>("tau", tau, "x", &xs)?;
    let items: Vec<(TaskVector, TaskVector, JointVector)> = xs
        .items
        .iter()
        .zip(rows)
        .zip(taus.items)
        .map(|((x, v), tau)| (*x, v[0], tau))
        .collect();
    let values = map_items(py, &items, xs.batched, |(x, xdot, tau)| {
        core_dynamics::forward_dynamics(&jacobians(&p, x, model)?, xdot, tau, &w)
    })?;
    write(py, xs.batched, &values)
}

/// Kinetic energy T = ½ Ẋᵀ M Ẋ (J) (pm_core::dynamics::kinetic_energy).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     xdot: task velocity Ẋ, same shape as x.
///     model: ``"paper"`` or ``"exact"``.
///
/// Returns:
///     T (J): a float, or (N,).
///
/// Raises:
///     DynamicsError: IK of x fails.
#[pyfunction]
#[pyo3(signature = (params, x, xdot, model="paper"))]
fn kinetic_energy<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    xdot: &Bound<'py, PyAny>,
    model: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let (batched, values) = per_row(params, x, &[("xdot", xdot)], model, |bj, v| {
        Ok(core_dynamics::kinetic_energy(bj, &v[0]))
    })?;
    write_scalars(x.py(), batched, values)
}

/// Potential energy V = −Σ m gᵀ r (J), relative to the base centre (the
/// same in both models) (pm_core::dynamics::potential_energy).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///
/// Returns:
///     V (J): a float, or (N,).
///
/// Raises:
///     DynamicsError: IK of x fails.
#[pyfunction]
fn potential_energy<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let py = x.py();
    let p = params.get().0;
    let x = read::<3, 1>("x", x)?;
    let values = map_items(py, &x.items, x.batched, |x| {
        inverse_kinematics(&p, x)
            .map(|l| core_dynamics::potential_energy(&p, &l))
            .map_err(DynamicsError::from)
    })?;
    write_scalars(py, x.batched, values)
}

/// Adds the dynamics functions.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(mass_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(coriolis_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(coriolis_vector, m)?)?;
    m.add_function(wrap_pyfunction!(generalized_gravity, m)?)?;
    m.add_function(wrap_pyfunction!(task_force, m)?)?;
    m.add_function(wrap_pyfunction!(reference_task_force, m)?)?;
    m.add_function(wrap_pyfunction!(forward_dynamics, m)?)?;
    m.add_function(wrap_pyfunction!(kinetic_energy, m)?)?;
    m.add_function(wrap_pyfunction!(potential_energy, m)?)?;
    Ok(())
}
