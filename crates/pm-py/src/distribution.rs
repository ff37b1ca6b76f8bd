//! Actuator force distribution for a task force (SPEC §3–4, eq 25,
//! pm_core::distribution): `J_0ᵀ τ = F_X` has the solutions
//! `τ = τ_0 + λ n`, with `τ_0` the minimum-norm one and `n` the unit
//! null-space direction of `J_0ᵀ`.
//!
//! Where pm-core takes `J_0`, the Python function takes `params, x` and
//! computes `J_0 = inverse_jacobian(params, x)`.

use numpy::PyArrayDyn;
use pm_core::distribution::{self as core_distribution, ForceBounds};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::{InverseJacobian, inverse_jacobian};
use pm_core::{DistributionError, JointVector, KinematicsError, Params, TaskVector};
use pyo3::prelude::*;

use crate::array::{read, read_like, read_one, repr_fields, write, write_scalars};
use crate::errors::map_items;
use crate::params::PyParams;

/// J_0 at the pose `x`.
fn j0(params: &Params, x: &TaskVector) -> Result<InverseJacobian, KinematicsError> {
    inverse_kinematics(params, x).map(|l| inverse_jacobian(&l))
}

/// A distributed actuator force τ = τ_0 + λ n for one pose or N of them
/// (pm_core::distribution::Distribution). Returned by ``bounded``; not
/// constructible from Python.
#[pyclass(module = "pmech", name = "Distribution", frozen)]
pub(crate) struct PyDistribution {
    /// Actuator forces τ (N), limbs 1–4, with J_0ᵀ τ = F_X: (4,) or (N, 4).
    #[pyo3(get)]
    forces: Py<PyArrayDyn<f64>>,
    /// The internal preload λ (N) along null_space: a float, or (N,).
    #[pyo3(get)]
    preload: Py<PyAny>,
    /// The unit null-space direction n used (n_4 ≥ 0): (4,) or (N, 4).
    #[pyo3(get)]
    null_space: Py<PyArrayDyn<f64>>,
}

#[pymethods]
impl PyDistribution {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "Distribution",
            &[
                ("forces", self.forces.bind(py).as_any()),
                ("preload", self.preload.bind(py)),
                ("null_space", self.null_space.bind(py).as_any()),
            ],
        )
    }
}

/// Reads `x` and a matching `task_force`, as pairs per row.
fn read_pairs(
    x: &Bound<'_, PyAny>,
    task_force: &Bound<'_, PyAny>,
) -> PyResult<(bool, Vec<(TaskVector, TaskVector)>)> {
    let x = read::<3, 1>("x", x)?;
    let f = read_like::<3, 1, _>("task_force", task_force, "x", &x)?;
    Ok((x.batched, x.items.into_iter().zip(f.items).collect()))
}

/// The minimum-norm actuator forces τ_0 = (J_0ᵀ)⁺ F_X = J_fᵀ F_X, the
/// paper's Moore–Penrose choice (pm_core::distribution::minimum_norm).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     task_force: F_X (N, N·m, N·m), same shape as x.
///
/// Returns:
///     τ_0 (N): (4,) or (N, 4).
///
/// Raises:
///     DistributionError: IK of x fails, J_0 is singular, or task_force is
///         not finite.
#[pyfunction]
fn minimum_norm<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    task_force: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = x.py();
    let p = params.get().0;
    let (batched, items) = read_pairs(x, task_force)?;
    let values = map_items(py, &items, batched, |(x, f)| {
        core_distribution::minimum_norm(&j0(&p, x)?, f)
    })?;
    write(py, batched, &values)
}

/// The unit vector n with J_0ᵀ n = 0 and n_4 ≥ 0: a positive preload
/// pushes harder on the redundant limb 4 (pm_core::distribution::null_space).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///
/// Returns:
///     n: (4,) or (N, 4).
///
/// Raises:
///     KinematicsError: IK of x fails, or J_0 has lost rank.
#[pyfunction]
fn null_space<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = x.py();
    let p = params.get().0;
    let x = read::<3, 1>("x", x)?;
    let values = map_items(py, &x.items, x.batched, |x| {
        core_distribution::null_space(&j0(&p, x)?)
    })?;
    write(py, x.batched, &values)
}

/// The minimum-norm τ with J_0ᵀ τ = F_X and min ≤ τ ≤ max, in closed form
/// (pm_core::distribution::bounded).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     task_force: F_X (N, N·m, N·m), same shape as x.
///     min: lower force limits (N), float64 (4,), for every row.
///     max: upper force limits (N), float64 (4,), for every row.
///
/// Returns:
///     Distribution with forces, preload and null_space.
///
/// Raises:
///     DistributionError: a non-finite input, min > max on a limb, IK of x
///         fails or J_0 is singular, or no preload meets every limit (the
///         message names the two limbs whose limits collide).
#[pyfunction]
fn bounded(
    params: &Bound<'_, PyParams>,
    x: &Bound<'_, PyAny>,
    task_force: &Bound<'_, PyAny>,
    min: &Bound<'_, PyAny>,
    max: &Bound<'_, PyAny>,
) -> PyResult<PyDistribution> {
    let py = x.py();
    let p = params.get().0;
    let bounds = ForceBounds {
        min: read_one::<4, 1>("min", min)?,
        max: read_one::<4, 1>("max", max)?,
    };
    let (batched, items) = read_pairs(x, task_force)?;
    let values = map_items(py, &items, batched, |(x, f)| {
        let j0 = j0(&p, x).map_err(DistributionError::from)?;
        core_distribution::bounded(&j0, f, &bounds)
    })?;
    let forces: Vec<JointVector> = values.iter().map(|d| d.forces).collect();
    let null: Vec<JointVector> = values.iter().map(|d| d.null_space).collect();
    Ok(PyDistribution {
        forces: write(py, batched, &forces)?.unbind(),
        preload: write_scalars(py, batched, values.iter().map(|d| d.preload).collect())?.unbind(),
        null_space: write(py, batched, &null)?.unbind(),
    })
}

/// Adds the distribution functions and their result class.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDistribution>()?;
    m.add_function(wrap_pyfunction!(minimum_norm, m)?)?;
    m.add_function(wrap_pyfunction!(null_space, m)?)?;
    m.add_function(wrap_pyfunction!(bounded, m)?)?;
    Ok(())
}
