//! # pm-py: the native module `pmech._native` of the Python package `pmech`
//!
//! Thin pyo3 bindings over pm-core, one Python name per Rust name. The
//! Python package (`python/pmech`) re-exports everything defined here; its
//! hand-written stub `python/pmech/_native.pyi` carries the same signatures
//! and is checked against this module by mypy's stubtest.
//!
//! ## Layout (one file per pm-core module)
//! * `errors`: the exception hierarchy (`PmechError` and its subclasses),
//!   the mapping from pm-core errors, and the panic / GIL guard that every
//!   vectorised loop runs under.
//! * `array`: the numpy boundary (strict float64 / shape / C-contiguity
//!   checks in, fresh arrays out).
//! * `params`, `pose`, `inverse_kinematics`, `jacobian`,
//!   `forward_kinematics`, `dynamics`, `distribution`, `control`: the bindings of the
//!   pm-core modules of the same names, each with a `register` function
//!   that `native` calls; `simulation`: pm-sim's paper scenario; `plant`:
//!   pm-sim's plant as a stepped object (`Plant`, `PlantBatch`); `path`:
//!   pm-sim's CAM tool-path planner (`plan_path`). A new
//!   module gets a file of the same name and one line here.
//!
//! ## Conventions
//! * Functions take `(3,)` / `(4,)` / `(4, 3)` items or `(N, …)` stacks of
//!   them and return results with the same leading axis.
//! * Vectorised calls release the GIL and stop at the first failing row
//!   (the exception's `row` attribute names it).

mod array;
mod calibration;
mod control;
mod distribution;
mod dynamics;
mod errors;
mod forward_kinematics;
mod identification;
mod inverse_kinematics;
mod jacobian;
mod live;
mod params;
mod path;
mod plant;
mod pose;
mod simulation;
mod sweep;

use pyo3::prelude::*;

/// Native part of pmech: pyo3 bindings of pm-core (kinematics,
/// dynamics, force distribution) and pm-sim (the paper's scenario). Import the
/// package ``pmech`` instead of this module.
#[pymodule]
#[pyo3(name = "_native")]
fn native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    params::register(m)?;
    pose::register(m)?;
    inverse_kinematics::register(m)?;
    jacobian::register(m)?;
    forward_kinematics::register(m)?;
    dynamics::register(m)?;
    distribution::register(m)?;
    simulation::register(m)?;
    plant::register(m)?;
    control::register(m)?;
    sweep::register(m)?;
    live::register(m)?;
    identification::register(m)?;
    calibration::register(m)?;
    path::register(m)?;
    Ok(())
}
