//! The paper's simulation (§6) from Python (pm_sim::scenario): one run of
//! `paper_scenario` + `run`, the same scenario as the `pm-sim paper` command
//! with the same options, with the GIL released.

use numpy::PyArrayDyn;
use pm_core::control::hybrid::PositionLaw;
use pm_core::{JointVector, TaskVector};
use pm_sim::params_file::{ParamsFile, ParamsFileError};
use pm_sim::scenario::{
    Compensations, ControllerKind, GainSet, Preset, RunResult, paper_scenario, run,
};
use pm_sim::setup::{ControllerOptions, SetupError, configure_controller, scale_plant_friction};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

use crate::array::{repr_fields, write, write_scalars};
use crate::control::{MODES, PyHybridConfig};
use crate::errors::{ParamsError, PmechError, guarded, to_py_err};

/// One run of the simulator as arrays, one row per controller period
/// (pm_sim::scenario::RunResult). Returned by ``simulate_paper`` (and, with
/// the same names, by ``read_mcap``); not constructible from Python.
#[pyclass(module = "pmech", name = "SimulationResult", frozen)]
pub(crate) struct PySimulationResult {
    /// Sample times (s): (N,).
    #[pyo3(get)]
    t: Py<PyAny>,
    /// True task coordinates X = [z, α, β] (m, rad, rad): (N, 3).
    #[pyo3(get)]
    task: Py<PyArrayDyn<f64>>,
    /// The reference X_d (eq 44): (N, 3).
    #[pyo3(get)]
    task_d: Py<PyArrayDyn<f64>>,
    /// True limb lengths d (m): (N, 4).
    #[pyo3(get)]
    lengths: Py<PyArrayDyn<f64>>,
    /// Desired lengths d_d = IK(X_d) (m): (N, 4).
    #[pyo3(get)]
    lengths_d: Py<PyArrayDyn<f64>>,
    /// Commanded forces Γ (N): (N, 4).
    #[pyo3(get)]
    command: Py<PyArrayDyn<f64>>,
    /// Desired forces τ_d (N): (N, 4).
    #[pyo3(get)]
    desired_forces: Py<PyArrayDyn<f64>>,
    /// Limb 4's force reading (N): (N,).
    #[pyo3(get)]
    measured_force: Py<PyAny>,
    /// The controller's friction feed-forward f̂_fr (N; zeros when off):
    /// (N, 4).
    #[pyo3(get)]
    friction_feed_forward: Py<PyArrayDyn<f64>>,
    /// The controller's lead through the drives' lag and delay (N; zeros
    /// when off): (N, 4).
    #[pyo3(get)]
    drive_lead: Py<PyArrayDyn<f64>>,
    /// The disturbance observer's estimate d̂ (N, N·m, N·m; zeros when
    /// off): (N, 3).
    #[pyo3(get)]
    disturbance: Py<PyArrayDyn<f64>>,
    /// The run's metrics (pm_sim::metrics::Metrics), the same dict as the
    /// JSON of ``pm-sim paper --metrics-json``.
    #[pyo3(get)]
    metrics: Py<PyAny>,
    /// Why the run stopped early (a controller fault, the plant leaving its
    /// valid state), or None if it ran to the end.
    #[pyo3(get)]
    stopped: Option<String>,
}

#[pymethods]
impl PySimulationResult {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let samples = self.task.bind(py).len()?;
        repr_fields(
            "SimulationResult",
            &[
                ("samples", &samples.into_pyobject(py)?.into_any()),
                ("metrics", self.metrics.bind(py)),
                ("stopped", &self.stopped.clone().into_pyobject(py)?),
            ],
        )
    }
}

impl PySimulationResult {
    fn new(py: Python<'_>, result: &RunResult) -> PyResult<Self> {
        let s = &result.samples;
        let tasks = |f: fn(&pm_sim::scenario::Sample) -> TaskVector| -> Vec<TaskVector> {
            s.iter().map(f).collect()
        };
        let joints = |f: fn(&pm_sim::scenario::Sample) -> JointVector| -> Vec<JointVector> {
            s.iter().map(f).collect()
        };
        let json = serde_json::to_string(&result.metrics)
            .map_err(|e| PmechError::new_err(format!("internal error in pm-py (a bug): {e}")))?;
        let metrics = py.import("json")?.call_method1("loads", (json,))?;
        Ok(Self {
            t: write_scalars(py, true, s.iter().map(|s| s.t).collect())?.unbind(),
            task: write(py, true, &tasks(|s| s.task))?.unbind(),
            task_d: write(py, true, &tasks(|s| s.reference.position))?.unbind(),
            lengths: write(py, true, &joints(|s| s.lengths))?.unbind(),
            lengths_d: write(py, true, &joints(|s| s.lengths_d))?.unbind(),
            command: write(py, true, &joints(|s| s.command))?.unbind(),
            desired_forces: write(py, true, &joints(|s| s.desired_forces))?.unbind(),
            measured_force: write_scalars(py, true, s.iter().map(|s| s.measured_force).collect())?
                .unbind(),
            friction_feed_forward: write(py, true, &joints(|s| s.status.friction_feed_forward))?
                .unbind(),
            drive_lead: write(py, true, &joints(|s| s.status.drive_lead))?.unbind(),
            disturbance: write(py, true, &tasks(|s| s.status.disturbance))?.unbind(),
            metrics: metrics.unbind(),
            stopped: result.stopped.map(|s| s.to_string()),
        })
    }
}

/// `name` as one of `choices` (`(name, value)`), or a ValueError naming `what`.
pub(crate) fn choose<T: Copy>(what: &str, name: &str, choices: &[(&str, T)]) -> PyResult<T> {
    choices
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, v)| *v)
        .ok_or_else(|| {
            let names: Vec<String> = choices.iter().map(|(n, _)| format!("{n:?}")).collect();
            PyValueError::new_err(format!(
                "{what} must be one of {}, got {name:?}",
                names.join(", ")
            ))
        })
}

/// The plant's parameters for a payload factor: the paper's, with the
/// platform mass and inertia scaled (as `pm-sim paper --payload`).
/// Runs the paper's scenario (§6: trajectory eq 44 at 1 ms) with the GIL
/// released (pm_sim::scenario::paper_scenario and run). The same options
/// give the same run as ``pm-sim paper`` (bit for bit, same metrics).
///
/// Args:
///     controller: ``"bpnn"`` (the paper's BP-network PID, the default) or
///         ``"pid"`` (the conventional joint PID).
///     mode: ``"wrench-consistent"`` (default) or ``"paper-selection"``
///         (eq 39).
///     preset: ``"ideal"`` (the paper's model) or ``"realistic"`` (drive
///         lag, friction, sensor noise, computation delay).
///     gains: ``"default"`` (the documented design, the default) or
///         ``"paper"`` (eq 45).
///     duration: simulated time (s).
///     seed: seed of the sensor noise.
///     payload: plant platform mass and inertia as a multiple of the
///         controller's (1.2 = +20 % payload).
///     controller_config: a HybridConfig to run instead of the one that
///         controller, mode, gains and the controller options below name
///         (which must then be left out): how to change a gain. The metrics
///         are labelled with its position law and mode.
///     compensate: the controller's compensations of the machine:
///         ``"all"``, ``"none"``, or a comma-separated list of friction,
///         lag, delay, observer (default: all on the realistic preset, none
///         on the ideal one; never with the paper's gains).
///     params: a params file (path): the controller's model and its
///         ``[[friction]]`` table for the friction feed-forward.
///     friction_scale: the plant's viscous and Coulomb friction as a
///         multiple of the preset's (≥ 0).
///     bandwidth: closed-loop bandwidth ω of the default gain design
///         (rad/s).
///     observer_bandwidth: the disturbance observer's bandwidth (rad/s).
///
/// Returns:
///     SimulationResult.
///
/// Raises:
///     ValueError: an unknown option name, controller_config together with
///         controller, mode, gains or a controller option, compensate that
///         does not parse, bandwidth or compensation with the paper's
///         gains, a friction_scale that is negative or not finite.
///     OSError: the params file cannot be read.
///     ParamsError: a payload that gives invalid parameters, a params file
///         that is malformed or not a valid model.
///     ControlError: a bandwidth the gain design refuses.
///     SimulationError: the run cannot start (e.g. duration not positive,
///         an observer bandwidth that is not positive).
#[pyfunction]
#[pyo3(signature = (
    controller=None,
    mode=None,
    preset="ideal",
    gains=None,
    duration=5.0,
    seed=1,
    payload=1.0,
    controller_config=None,
    compensate=None,
    params=None,
    friction_scale=1.0,
    bandwidth=None,
    observer_bandwidth=None,
))]
#[allow(clippy::too_many_arguments)]
fn simulate_paper(
    py: Python<'_>,
    controller: Option<&str>,
    mode: Option<&str>,
    preset: &str,
    gains: Option<&str>,
    duration: f64,
    seed: u64,
    payload: f64,
    controller_config: Option<&PyHybridConfig>,
    compensate: Option<&str>,
    params: Option<std::path::PathBuf>,
    friction_scale: f64,
    bandwidth: Option<f64>,
    observer_bandwidth: Option<f64>,
) -> PyResult<PySimulationResult> {
    let controller_options = compensate.is_some()
        || params.is_some()
        || bandwidth.is_some()
        || observer_bandwidth.is_some();
    if controller_config.is_some()
        && (controller.is_some() || mode.is_some() || gains.is_some() || controller_options)
    {
        return Err(PyValueError::new_err(
            "controller_config replaces controller, mode, gains, compensate, params, bandwidth \
             and observer_bandwidth: pass one or the other",
        ));
    }
    let kind = match controller_config.map(|c| c.0.position) {
        Some(PositionLaw::BpNetwork(_)) => ControllerKind::BpNetwork,
        Some(PositionLaw::JointPid(_)) => ControllerKind::Pid,
        None => choose(
            "controller",
            controller.unwrap_or("bpnn"),
            &[
                ("bpnn", ControllerKind::BpNetwork),
                ("pid", ControllerKind::Pid),
            ],
        )?,
    };
    let mode = match controller_config {
        Some(c) => c.0.mode,
        None => choose("mode", mode.unwrap_or("wrench-consistent"), &MODES)?,
    };
    let preset = choose(
        "preset",
        preset,
        &[("ideal", Preset::Ideal), ("realistic", Preset::Realistic)],
    )?;
    let gains = choose(
        "gains",
        gains.unwrap_or("default"),
        &[("default", GainSet::Default), ("paper", GainSet::Paper)],
    )?;
    let plant_params =
        pm_sim::scenario::payload_params(payload).map_err(|e| to_py_err(py, &e, None))?;
    let mut scenario = paper_scenario(kind, mode, preset, gains, plant_params, seed)
        .map_err(|e| to_py_err(py, &e, None))?;
    scenario.duration = duration;
    let file = params
        .map(|p| ParamsFile::read(&p).map_err(|e| params_file_err(&e)))
        .transpose()?;
    let compensate = compensate
        .map(|c| {
            Compensations::parse(c).map_err(|e| PyValueError::new_err(format!("compensate: {e}")))
        })
        .transpose()?;
    let options = ControllerOptions {
        params: file.as_ref(),
        bandwidth,
        observer_bandwidth,
        compensate,
        drive: None,
    };
    scenario.controller = match controller_config {
        Some(config) => config.0,
        None => configure_controller(scenario.controller, preset, gains, &options)
            .map_err(|e| setup_err(py, e))?,
    };
    scale_plant_friction(&mut scenario.plant, friction_scale).map_err(|e| setup_err(py, e))?;
    let result =
        guarded(py, true, || run(&scenario, |_| {}))?.map_err(|e| to_py_err(py, &e, None))?;
    PySimulationResult::new(py, &result)
}

/// A params file that cannot be used: `OSError` if it cannot be read,
/// else `ParamsError` (pm-sim's message names the file and the key).
fn params_file_err(e: &ParamsFileError) -> PyErr {
    match e {
        ParamsFileError::Io { .. } => PyOSError::new_err(e.to_string()),
        _ => ParamsError::new_err(e.to_string()),
    }
}

/// A refused option: `ControlError` for a gain design that fails, else
/// `ValueError`.
fn setup_err(py: Python<'_>, e: SetupError) -> PyErr {
    match e {
        SetupError::Bandwidth(_, c) => to_py_err(py, &c, None),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// Adds `simulate_paper` and its result class.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySimulationResult>()?;
    m.add_function(wrap_pyfunction!(simulate_paper, m)?)?;
    Ok(())
}
