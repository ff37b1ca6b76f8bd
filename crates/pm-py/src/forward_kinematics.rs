//! Forward kinematics from the four measured limb lengths (SPEC §3,
//! pm_core::forward_kinematics): damped Gauss-Newton on the least-squares
//! residual, vectorised over rows of lengths with warm starts.

use numpy::PyArrayDyn;
use pm_core::forward_kinematics::{FkOptions, ForwardKinematics};
use pm_core::{JointVector, TaskVector};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::array::{read, repr_fields, write, write_counts, write_scalars};
use crate::errors::{guarded, to_py_err};
use crate::inverse_kinematics::PyLimbGeometry;
use crate::params::PyParams;

/// Settings of ``forward_kinematics`` (pm_core::forward_kinematics::FkOptions).
///
/// ``FkOptions()`` is pm-core's default (step_tolerance 1e-13,
/// max_iterations 60, residual_tolerance 1e-6, initial_damping 0: Gauss-Newton
/// first, damped from 1e-3 after a rejected step); pass
/// any field by keyword to change it. Immutable. pm-core does not validate
/// the values; whatever they are, a solution is only returned if its
/// residual is within residual_tolerance.
///
/// Raises:
///     ValueError: max_iterations is negative.
#[pyclass(module = "pmech", name = "FkOptions", frozen, eq)]
#[derive(PartialEq)]
pub(crate) struct PyFkOptions(pub(crate) FkOptions);

#[pymethods]
impl PyFkOptions {
    // Documented in the class docstring: Python shows that for the constructor.
    #[new]
    #[pyo3(signature = (
        *,
        step_tolerance = FkOptions::default().step_tolerance,
        max_iterations = i64::try_from(FkOptions::default().max_iterations).unwrap_or(i64::MAX),
        residual_tolerance = FkOptions::default().residual_tolerance,
        initial_damping = FkOptions::default().initial_damping
    ))]
    fn new(
        step_tolerance: f64,
        max_iterations: i64,
        residual_tolerance: f64,
        initial_damping: f64,
    ) -> PyResult<Self> {
        let max_iterations = usize::try_from(max_iterations).map_err(|_| {
            PyValueError::new_err(format!("max_iterations must be >= 0, got {max_iterations}"))
        })?;
        Ok(Self(FkOptions {
            step_tolerance,
            max_iterations,
            residual_tolerance,
            initial_damping,
        }))
    }

    /// Stop when a step's ∞-norm is below this (m / rad).
    #[getter]
    fn step_tolerance(&self) -> f64 {
        self.0.step_tolerance
    }

    /// Iteration cap (accepted and rejected steps).
    #[getter]
    fn max_iterations(&self) -> usize {
        self.0.max_iterations
    }

    /// Largest admissible residual norm |d(X) − d_measured| at the solution (m).
    #[getter]
    fn residual_tolerance(&self) -> f64 {
        self.0.residual_tolerance
    }

    /// Initial Marquardt damping λ.
    #[getter]
    fn initial_damping(&self) -> f64 {
        self.0.initial_damping
    }

    fn __repr__(&self) -> String {
        let o = &self.0;
        format!(
            "FkOptions(step_tolerance={:e}, max_iterations={}, residual_tolerance={:e}, \
             initial_damping={:e})",
            o.step_tolerance, o.max_iterations, o.residual_tolerance, o.initial_damping
        )
    }
}

/// A forward-kinematics solution for one row of lengths or N of them
/// (pm_core::forward_kinematics::ForwardKinematics). Not constructible
/// from Python.
#[pyclass(module = "pmech", name = "ForwardKinematics", frozen)]
pub(crate) struct PyForwardKinematics {
    /// Limb geometry at the solution; ``limbs.pose.task`` is the solution X.
    #[pyo3(get)]
    limbs: Py<PyLimbGeometry>,
    /// Residual d(X) − d_measured per limb (m): (4,) or (N, 4).
    #[pyo3(get)]
    residual: Py<PyArrayDyn<f64>>,
    /// Iterations used: an int, or an int64 (N,) array.
    #[pyo3(get)]
    iterations: Py<PyAny>,
    batched: bool,
    residual_norms: Vec<f64>,
}

#[pymethods]
impl PyForwardKinematics {
    /// The solution X = [z, α, β] (m, rad, rad): (3,) or (N, 3); the same
    /// array as ``limbs.pose.task``.
    #[getter]
    fn task(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.limbs.get().pose.get().task.clone_ref(py)
    }

    /// |d(X) − d_measured| (m): a float, or (N,).
    fn residual_norm<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        write_scalars(py, self.batched, self.residual_norms.clone())
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "ForwardKinematics",
            &[
                ("task", self.task(py).bind(py).as_any()),
                ("residual", self.residual.bind(py).as_any()),
                ("iterations", self.iterations.bind(py)),
            ],
        )
    }
}

/// Task coordinates from measured limb lengths, starting at ``initial``
/// (pm_core::forward_kinematics::forward_kinematics).
///
/// For an (N, 4) ``lengths``, an (N, 3) ``initial`` gives each row its own
/// start; a (3,) ``initial`` starts row 0 and every later row starts from
/// the previous row's solution (warm start, as in a control loop). The GIL
/// is released while solving N rows.
///
/// Args:
///     params: the model.
///     lengths: measured d_i (m): float64 (4,) or (N, 4).
///     initial: starting guess [z, α, β]: float64 (3,), or (N, 3) for (N, 4)
///         lengths.
///     options: FkOptions (None: the defaults).
///
/// Returns:
///     ForwardKinematics with task (3,)/(N, 3), residual, iterations and the
///     limb geometry at the solution.
///
/// Raises:
///     KinematicsError: a length or the guess is not finite, a length is
///         outside the stroke, the guess is not a valid pose, no convergence
///         within max_iterations, a singular solution, or lengths that fit no
///         pose (residual above residual_tolerance). For N rows it stops at
///         the first failing row (``row`` attribute).
#[pyfunction]
#[pyo3(signature = (params, lengths, initial, options = None))]
fn forward_kinematics(
    params: &Bound<'_, PyParams>,
    lengths: &Bound<'_, PyAny>,
    initial: &Bound<'_, PyAny>,
    options: Option<&Bound<'_, PyFkOptions>>,
) -> PyResult<PyForwardKinematics> {
    let py = lengths.py();
    let params = params.get().0;
    let options = options.map_or_else(FkOptions::default, |o| o.get().0);
    let lengths = read::<4, 1>("lengths", lengths)?;
    let initial = read::<3, 1>("initial", initial)?;
    let n = lengths.items.len();
    let per_row = match (lengths.batched, initial.batched) {
        (_, false) => false,
        (true, true) if initial.items.len() == n => true,
        _ => {
            let want = if lengths.batched {
                format!("(3,) or ({n}, 3)")
            } else {
                "(3,)".to_owned()
            };
            return Err(PyValueError::new_err(format!(
                "initial must have shape {want} to match lengths"
            )));
        }
    };
    let solve = |d: &JointVector, x0: &TaskVector| {
        pm_core::forward_kinematics::forward_kinematics(&params, d, x0, &options)
    };
    let outcome = guarded(py, lengths.batched, || {
        let mut solutions: Vec<ForwardKinematics> = Vec::with_capacity(n);
        for (row, d) in lengths.items.iter().enumerate() {
            let start = match (per_row, solutions.last()) {
                (true, _) => initial.items.get(row),
                (false, Some(previous)) => Some(&previous.limbs.pose.task),
                (false, None) => initial.items.first(),
            };
            // Unreachable: `initial` holds one item, or one per row.
            let Some(start) = start else {
                break;
            };
            match solve(d, start) {
                Ok(fk) => solutions.push(fk),
                Err(e) => return Err((row, e)),
            }
        }
        Ok(solutions)
    })?;
    let solutions =
        outcome.map_err(|(row, e)| to_py_err(py, &e, lengths.batched.then_some(row)))?;
    let batched = lengths.batched;
    let limbs: Vec<_> = solutions.iter().map(|s| s.limbs).collect();
    let residual: Vec<JointVector> = solutions.iter().map(|s| s.residual).collect();
    let iterations = solutions
        .iter()
        .map(|s| i64::try_from(s.iterations).unwrap_or(i64::MAX))
        .collect();
    Ok(PyForwardKinematics {
        limbs: Py::new(py, PyLimbGeometry::new(py, batched, &limbs)?)?,
        residual: write(py, batched, &residual)?.unbind(),
        iterations: write_counts(py, batched, iterations)?.unbind(),
        batched,
        residual_norms: solutions
            .iter()
            .map(ForwardKinematics::residual_norm)
            .collect(),
    })
}

/// Adds `FkOptions`, `ForwardKinematics` and `forward_kinematics`.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyFkOptions>()?;
    m.add_class::<PyForwardKinematics>()?;
    m.add_function(wrap_pyfunction!(forward_kinematics, m)?)?;
    Ok(())
}
