//! The package's exception hierarchy and the one place where a pm-core error
//! or a Rust panic becomes a Python exception.
//!
//! ```text
//! ValueError
//! └── PmechError            every failure reported by pm-core (and internal errors)
//!     ├── ParamsError       pm_core::ParamsError: Params(...) rejected a value
//!     ├── KinematicsError   pm_core::KinematicsError: pose, IK, Jacobians, FK
//!     ├── DynamicsError     pm_core::DynamicsError: M, C, N, task force, forward dynamics
//!     ├── DistributionError pm_core::DistributionError: minimum-norm and bounded τ
//!     ├── SimulationError   pm_sim::scenario::SimError, pm_core::TrajectoryError: a run that cannot start
//!     ├── ControlError      pm_core::control::ControlError: a controller configuration out of range
//!     ├── ControllerFault   pm_core::control::hybrid::Fault: a sample that produced no command
//!     ├── PlantError        pm_sim::plant::PlantError: a plant that cannot start or advance
//!     └── CalibrationError  pm_sim::calibration::CalibrationError: a calibration set that cannot be used
//! ```
//!
//! A later binding adds its own subclass here with one
//! `create_exception!`, one [`CoreError`] impl and one line in [`register`].
//! Wrong argument types, dtypes and shapes are *not* pm-core errors: they
//! raise the built-in `TypeError` / `ValueError` (see [`crate::array`]).

use core::convert::Infallible;
use core::fmt::Display;
use core::panic::AssertUnwindSafe;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pyo3::create_exception!(
    pmech,
    PmechError,
    PyValueError,
    "Base class of every error the pmech package reports (a subclass of ValueError).\n\n\
     The message is pm-core's own. ``row`` is the index of the first failing row of a\n\
     vectorised call, or None for a single-pose call."
);
pyo3::create_exception!(
    pmech,
    ParamsError,
    PmechError,
    "A parameter set that does not describe a physical machine (pm_core::ParamsError):\n\
     a value that is not finite, not positive, an inertia that is not symmetric positive\n\
     (semi)definite, an empty stroke, a centre-of-mass offset off the limb."
);
pyo3::create_exception!(
    pmech,
    KinematicsError,
    PmechError,
    "Failure of a kinematic computation (pm_core::KinematicsError): a non-finite input,\n\
     a tilt at the representation limit, a degenerate limb, a length outside the stroke,\n\
     a rotation not of the mechanism's form, a singular J_0, forward kinematics that does\n\
     not converge or lengths that fit no pose."
);

pyo3::create_exception!(
    pmech,
    DynamicsError,
    PmechError,
    "Failure of a dynamics computation (pm_core::DynamicsError): the kinematics\n\
     underneath failed, an input (velocity, acceleration, force, wrench) is not finite,\n\
     or the mass matrix M(X) is not numerically positive definite."
);
pyo3::create_exception!(
    pmech,
    DistributionError,
    PmechError,
    "Failure of a force distribution (pm_core::DistributionError): a non-finite task\n\
     force or bound, a limb with min > max, a singular J_0, or limits that no internal\n\
     preload meets (the message names the two limbs whose limits collide)."
);
pyo3::create_exception!(
    pmech,
    SimulationError,
    PmechError,
    "A simulation that cannot start (pm_sim::scenario::SimError): an invalid controller\n\
     or plant configuration, a duration that is not finite and positive, or a machine-tool\n\
     test out of range or out of reach (pm_core::TrajectoryError). A run that\n\
     goes unstable is not an error: see SimulationResult.stopped and metrics['stable']."
);

pyo3::create_exception!(
    pmech,
    ControlError,
    PmechError,
    "A controller configuration out of range (pm_core::control::ControlError): the\n\
     message names the HybridConfig field (sample_time, force_limit, fk, a network's\n\
     amplification, ...)."
);
pyo3::create_exception!(
    pmech,
    ControllerFault,
    PmechError,
    "A controller sample that produced no command (pm_core::control::hybrid::Fault): a\n\
     non-finite measurement or reference, a length out of stroke, forward kinematics\n\
     that fails, a missing or inconsistent vision pose, an unreachable reference, singular\n\
     limbs 1-3. The controller's state is as it was before the sample."
);

pyo3::create_exception!(
    pmech,
    PlantError,
    PmechError,
    "A plant that cannot start or advance (pm_sim::plant::PlantError): a drive command\n\
     that is not finite, a start pose that is not valid, or a plant that left its valid\n\
     state (the platform out of the representable workspace, a degenerate limb, a\n\
     non-finite state): the end of an episode, not of the interpreter."
);

pyo3::create_exception!(
    pmech,
    CalibrationError,
    PmechError,
    "A calibration set that cannot be used (pm_sim::calibration::CalibrationError): too\n\
     few measurements, a value that is not finite, a negative noise level, a pose that is\n\
     not valid (eq 1) or a degenerate limb; ``row`` names the measurement."
);

/// Adds the exception classes to the module and gives the base class its
/// default `row = None`.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let base = py.get_type::<PmechError>();
    base.setattr("row", py.None())?;
    m.add("PmechError", base)?;
    m.add("ParamsError", py.get_type::<ParamsError>())?;
    m.add("KinematicsError", py.get_type::<KinematicsError>())?;
    m.add("DynamicsError", py.get_type::<DynamicsError>())?;
    m.add("DistributionError", py.get_type::<DistributionError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("ControlError", py.get_type::<ControlError>())?;
    m.add("ControllerFault", py.get_type::<ControllerFault>())?;
    m.add("CalibrationError", py.get_type::<CalibrationError>())?;
    m.add("PlantError", py.get_type::<PlantError>())?;
    Ok(())
}

/// A pm-core error type and the Python exception class it becomes.
pub(crate) trait CoreError: Display + Send {
    /// A new exception of the matching class carrying `message`.
    fn exception(message: String) -> PyErr;
}

impl CoreError for pm_core::ParamsError {
    fn exception(message: String) -> PyErr {
        ParamsError::new_err(message)
    }
}

impl CoreError for pm_core::KinematicsError {
    fn exception(message: String) -> PyErr {
        KinematicsError::new_err(message)
    }
}

impl CoreError for pm_core::DynamicsError {
    fn exception(message: String) -> PyErr {
        DynamicsError::new_err(message)
    }
}

impl CoreError for pm_core::DistributionError {
    fn exception(message: String) -> PyErr {
        DistributionError::new_err(message)
    }
}

impl CoreError for pm_sim::scenario::SimError {
    fn exception(message: String) -> PyErr {
        SimulationError::new_err(message)
    }
}

/// A machine-tool test that cannot run: the simulation cannot start.
impl CoreError for pm_core::TrajectoryError {
    fn exception(message: String) -> PyErr {
        SimulationError::new_err(message)
    }
}

impl CoreError for pm_core::control::ControlError {
    fn exception(message: String) -> PyErr {
        ControlError::new_err(message)
    }
}

impl CoreError for pm_sim::calibration::CalibrationError {
    fn exception(message: String) -> PyErr {
        CalibrationError::new_err(message)
    }
}

impl CoreError for pm_sim::plant::PlantError {
    fn exception(message: String) -> PyErr {
        PlantError::new_err(message)
    }
}

impl CoreError for pm_core::control::hybrid::Fault {
    fn exception(message: String) -> PyErr {
        ControllerFault::new_err(message)
    }
}

/// For the pm-core functions that cannot fail (e.g. `conditioning`).
impl CoreError for Infallible {
    fn exception(message: String) -> PyErr {
        PmechError::new_err(message)
    }
}

/// The exception for `error`; for a vectorised call, `row` is the index of
/// the failing row: the message is prefixed with it and the exception's
/// `row` attribute holds it.
pub(crate) fn to_py_err<E: CoreError>(py: Python<'_>, error: &E, row: Option<usize>) -> PyErr {
    match row {
        None => E::exception(error.to_string()),
        Some(row) => {
            let err = E::exception(format!("row {row}: {error}"));
            match err.value(py).setattr("row", row) {
                Ok(()) => err,
                Err(setattr_failed) => setattr_failed,
            }
        }
    }
}

/// An internal error (a bug): a panic caught before it reached Python.
fn internal_error(payload: &(dyn core::any::Any + Send)) -> PyErr {
    let what = payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_owned());
    PmechError::new_err(format!(
        "internal error in pm-py (a bug, please report): {what}"
    ))
}

/// Runs `f` with the GIL released if `release` (for vectorised calls) and
/// turns a panic into a [`PmechError`] instead of letting it reach Python.
pub(crate) fn guarded<R: Send>(
    py: Python<'_>,
    release: bool,
    f: impl FnOnce() -> R + Send,
) -> PyResult<R> {
    let run = move || std::panic::catch_unwind(AssertUnwindSafe(f));
    let outcome = if release { py.detach(run) } else { run() };
    outcome.map_err(|payload| internal_error(payload.as_ref()))
}

/// Applies `f` to every item, in order, stopping at the first error, with
/// the GIL released for a vectorised call (`batched`); the error names the
/// failing row when `batched`.
pub(crate) fn map_items<T, U, E>(
    py: Python<'_>,
    items: &[T],
    batched: bool,
    f: impl Fn(&T) -> Result<U, E> + Send + Sync,
) -> PyResult<Vec<U>>
where
    T: Sync,
    U: Send,
    E: CoreError,
{
    let outcome = guarded(py, batched, || {
        items
            .iter()
            .enumerate()
            .map(|(i, item)| f(item).map_err(|e| (i, e)))
            .collect::<Result<Vec<U>, (usize, E)>>()
    })?;
    outcome.map_err(|(row, e)| to_py_err(py, &e, batched.then_some(row)))
}
