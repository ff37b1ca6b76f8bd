//! The paper's simulation (§6) from Python (pm_sim::scenario): one run of
//! `paper_scenario` + `run`, the same scenario as the `pm-sim paper` command
//! with the same options, with the GIL released; or, with `trajectory`, a
//! machine-tool test (SPEC §7, pm_sim::machine_test::run_test).

use numpy::PyArrayDyn;
use pm_core::control::hybrid::PositionLaw;
use pm_core::tool::{Tool, tool_tracking};
use pm_core::trajectory::Direction;
use pm_core::{JointVector, Real, TaskVector, Vec3};
use pm_sim::lead_in::Entry;
use pm_sim::machine_test::{MachineTest, TestKind, TestSettings, run_test};
use pm_sim::metrics::ContourPoint;
use pm_sim::params_file::{ParamsFile, ParamsFileError};
use pm_sim::scenario::{
    Compensations, ControllerKind, GainSet, Preset, RunResult, paper_scenario, run,
};
use pm_sim::setup::{ControllerOptions, SetupError, configure_controller, scale_plant_friction};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

use crate::array::{repr_fields, write, write_scalars};
use crate::control::{MODES, PyHybridConfig};
use crate::errors::{ParamsError, PmechError, SimulationError, guarded, to_py_err};

/// One run of the simulator as arrays, one row per controller period
/// (pm_sim::scenario::RunResult). Returned by ``simulate_paper`` (and, with
/// the same names, by ``read_mcap``); not constructible from Python.
#[pyclass(module = "pmech", name = "SimulationResult", frozen)]
pub(crate) struct PySimulationResult {
    /// Sample times (s): (N,); negative during a lead-in (``entry``).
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
    /// The tool tip t = p + L R e_z of the true pose (B frame, m; SPEC
    /// §7): (N, 3).
    #[pyo3(get)]
    tip: Py<PyArrayDyn<f64>>,
    /// The reference's tool tip (m): (N, 3).
    #[pyo3(get)]
    tip_d: Py<PyArrayDyn<f64>>,
    /// Tool-tip error |t − t_d| (m): (N,).
    #[pyo3(get)]
    tip_error: Py<PyAny>,
    /// Tool-axis error, the angle between R e_z and R_d e_z (rad): (N,).
    #[pyo3(get)]
    axis_error: Py<PyAny>,
    /// A machine-tool test's reference phase φ_d(t) (rad): (N,); None for
    /// the paper's trajectory.
    #[pyo3(get)]
    phase_d: Option<Py<PyAny>>,
    /// Phase of the reference path's point nearest the tip (rad): (N,), or
    /// None.
    #[pyo3(get)]
    phase: Option<Py<PyAny>>,
    /// Contour error, the tip's distance to the reference path (m): (N,),
    /// or None.
    #[pyo3(get)]
    contour: Option<Py<PyAny>>,
    /// Its signed component along the path's outward normal (m): (N,), or
    /// None.
    #[pyo3(get)]
    deviation: Option<Py<PyAny>>,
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
    /// The arrays of `result`, its tool tip of `tool`, and a test's contour
    /// `points` (one per sample).
    fn new(
        py: Python<'_>,
        result: &RunResult,
        tool: &Tool,
        points: Option<&[ContourPoint]>,
    ) -> PyResult<Self> {
        let s = &result.samples;
        let nan = Vec3::repeat(Real::NAN);
        let tools: Vec<_> = s
            .iter()
            .map(|s| tool_tracking(tool, &s.task, &s.reference.position).ok())
            .collect();
        let tips = |f: fn(&pm_core::tool::ToolTracking) -> Vec3| -> Vec<Vec3> {
            tools.iter().map(|t| t.as_ref().map_or(nan, f)).collect()
        };
        let errors = |f: fn(&pm_core::tool::ToolTracking) -> Real| -> Vec<Real> {
            tools
                .iter()
                .map(|t| t.as_ref().map_or(Real::NAN, f))
                .collect()
        };
        let contour = |f: fn(&ContourPoint) -> Real| -> PyResult<Option<Py<PyAny>>> {
            points
                .map(|p| Ok(write_scalars(py, true, p.iter().map(f).collect())?.unbind()))
                .transpose()
        };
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
            tip: write(py, true, &tips(|t| t.tip))?.unbind(),
            tip_d: write(py, true, &tips(|t| t.tip_desired))?.unbind(),
            tip_error: write_scalars(py, true, errors(|t| t.tip_error))?.unbind(),
            axis_error: write_scalars(py, true, errors(|t| t.axis_error))?.unbind(),
            phase_d: contour(|p| p.phase_d)?,
            phase: contour(|p| p.phase)?,
            contour: contour(|p| p.contour)?,
            deviation: contour(|p| p.deviation)?,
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
/// released (pm_sim::scenario::paper_scenario and run), or with
/// ``trajectory="circle"`` or ``"cone"`` a machine-tool test (SPEC §7,
/// pm_sim::machine_test::run_test) whose contour report is
/// ``metrics["contour"]``. The same options give the same run as
/// ``pm-sim paper`` (bit for bit, same metrics).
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
///         controller, mode and gains name (which must then be left out):
///         how to change a gain. The metrics are labelled with its position
///         law and mode.
///     trajectory: ``"paper"`` (eq 44, the default), ``"circle"`` or
///         ``"cone"`` (SPEC §7).
///     direction: a test's sense, ``"ccw"`` (default) or ``"cw"`` (the
///         circle seen from +x, the cone from +z).
///     radius: the circle's radius ρ (m; None: 0.02).
///     tilt: the cone's tilt θ of the tool axis (rad; None: 15°).
///     height: the tests' tip height h (m; None: 0.9).
///     feed: the tests' tip feed after the ramp (m/s; None: 2 m/min).
///     ramp_time: the tests' ramp from rest to the feed (s; None: 0.5).
///     revolutions: a test's whole revolutions after the ramp when
///         duration is None.
///     tool_length: the tool length L of the tool-tip figures (m; None:
///         0.2).
///
/// The duration defaults to 5 s for the paper's trajectory and to the ramp
/// plus ``revolutions`` for a test.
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
///     entry: how the run enters the reference (pm_sim::lead_in):
///         ``"lead-in"`` (the default) starts at rest before t = 0 on a
///         jerk-limited lead-in (tool tip 2 m/s², 50 m/s³) that reaches
///         X_d(0), Ẋ_d(0), Ẍ_d(0) at t = 0, its samples at negative t
///         (0.538 s for eq 44; none for the tests, which start at rest);
///         ``"paper"`` starts at rest at X_d(0) at t = 0 as the paper does
///         (a force step on eq 44). ``pm-sim paper --entry``.
///
/// Returns:
///     SimulationResult.
///
/// Raises:
///     ValueError: an unknown option name (entry not ``"lead-in"`` or
///         ``"paper"`` among them), or controller_config together with
///         controller, mode or gains.
///     ParamsError: a payload or tool length that gives invalid parameters.
///     SimulationError: the run cannot start (e.g. duration not positive, a
///         test setting out of range or out of the head's reach, a test's
///         duration shorter than the ramp and one revolution).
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
    duration=None,
    seed=1,
    payload=1.0,
    controller_config=None,
    trajectory="paper",
    direction="ccw",
    radius=None,
    tilt=None,
    height=None,
    feed=None,
    ramp_time=None,
    revolutions=1,
    tool_length=None,
    compensate=None,
    params=None,
    friction_scale=1.0,
    bandwidth=None,
    observer_bandwidth=None,
    entry="lead-in",
))]
#[allow(clippy::too_many_arguments)]
fn simulate_paper(
    py: Python<'_>,
    controller: Option<&str>,
    mode: Option<&str>,
    preset: &str,
    gains: Option<&str>,
    duration: Option<f64>,
    seed: u64,
    payload: f64,
    controller_config: Option<&PyHybridConfig>,
    trajectory: &str,
    direction: &str,
    radius: Option<f64>,
    tilt: Option<f64>,
    height: Option<f64>,
    feed: Option<f64>,
    ramp_time: Option<f64>,
    revolutions: usize,
    tool_length: Option<f64>,
    compensate: Option<&str>,
    params: Option<std::path::PathBuf>,
    friction_scale: f64,
    bandwidth: Option<f64>,
    observer_bandwidth: Option<f64>,
    entry: &str,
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
        Some(PositionLaw::Adaptive(_)) => ControllerKind::Adaptive,
        None => choose(
            "controller",
            controller.unwrap_or("bpnn"),
            &[
                ("bpnn", ControllerKind::BpNetwork),
                ("pid", ControllerKind::Pid),
                ("adaptive", ControllerKind::Adaptive),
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
    if let Some(length) = tool_length {
        scenario.tool = Tool::new(length).map_err(|e| to_py_err(py, &e, None))?;
    }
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
    scenario.entry = choose(
        "entry",
        entry,
        &[("lead-in", Entry::default()), ("paper", Entry::Paper)],
    )?;
    let kind = choose(
        "trajectory",
        trajectory,
        &[
            ("paper", None),
            ("circle", Some(TestKind::Circle)),
            ("cone", Some(TestKind::Cone)),
        ],
    )?;
    let spec = TestSettings::default();
    let settings = TestSettings {
        direction: choose(
            "direction",
            direction,
            &[("ccw", Direction::Ccw), ("cw", Direction::Cw)],
        )?,
        radius: radius.unwrap_or(spec.radius),
        tilt: tilt.unwrap_or(spec.tilt),
        height: height.unwrap_or(spec.height),
        feed: feed.unwrap_or(spec.feed),
        ramp_time: ramp_time.unwrap_or(spec.ramp_time),
    };
    let Some(kind) = kind else {
        scenario.duration = duration.unwrap_or(5.0);
        let result =
            guarded(py, true, || run(&scenario, |_| {}))?.map_err(|e| to_py_err(py, &e, None))?;
        return PySimulationResult::new(py, &result, &scenario.tool, None);
    };
    let test = MachineTest::new(kind, &settings, scenario.tool, &scenario.plant.params)
        .map_err(|e| to_py_err(py, &e, None))?;
    let ts = scenario.controller.sample_time;
    if revolutions == 0 {
        return Err(PyValueError::new_err("revolutions must be at least 1"));
    }
    let shortest = test.duration(1, ts);
    scenario.duration = match duration {
        None => test.duration(revolutions, ts),
        Some(d) if d >= shortest - 1e-9 => d,
        Some(d) => {
            return Err(SimulationError::new_err(format!(
                "duration {d} s: a {} test needs the ramp and one revolution, {shortest:.3} s",
                kind.name()
            )));
        }
    };
    let run = guarded(py, true, || run_test(&scenario, &test, |_, _| {}))?
        .map_err(|e| to_py_err(py, &e, None))?;
    PySimulationResult::new(py, &run.result, &scenario.tool, Some(&run.points))
}

/// A params file that cannot be used: `OSError` if it cannot be read,
/// else `ParamsError` (pm-sim's message names the file and the key).
pub(crate) fn params_file_err(e: &ParamsFileError) -> PyErr {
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
