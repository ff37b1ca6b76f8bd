//! The controllers as stepped objects (pm_core::control::hybrid): a mutable
//! `HybridConfig` (the four Rust constructors, every field as a property)
//! and a `HybridController` stepped one sample at a time, plus the paper's
//! reference trajectory (pm_core::trajectory, eq 44).
//!
//! A `HybridController` copies its configuration when it is built, so a
//! later change of the `HybridConfig` object affects only controllers built
//! after it. Setters check types and shapes; the value ranges are checked by
//! pm-core when a controller is built (`ControlError` naming the field).

use numpy::{PyArrayDyn, PyArrayMethods};
use pm_core::control::bp_network::Amplification;
use pm_core::control::drive::DriveModel;
use pm_core::control::friction::FrictionCompensation;
use pm_core::control::hybrid::{
    Command, DesiredForces, HybridConfig, HybridController, HybridMode, Measurement, PoseSource,
    PositionLaw, VisionPose,
};
use pm_core::control::observer::ObserverConfig;
use pm_core::distribution::ForceBounds;
use pm_core::friction::LimbFriction;
use pm_core::trajectory::{Reference, paper_trajectory as core_paper_trajectory};
use pm_core::{JointVector, Mat3, TaskVector};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::array::{read_one, repr_fields, write};
use crate::dynamics::{model, model_name};
use crate::errors::to_py_err;
use crate::forward_kinematics::PyFkOptions;
use crate::params::PyParams;
use crate::simulation::choose;

pub(crate) const MODES: [(&str, HybridMode); 2] = [
    ("wrench-consistent", HybridMode::WrenchConsistent),
    ("paper-selection", HybridMode::PaperSelection),
];
const POSE_SOURCES: [(&str, PoseSource); 2] = [
    ("forward-kinematics", PoseSource::ForwardKinematics),
    ("vision", PoseSource::Vision),
];

/// A (4, 3) float64 array of per-limb `[c_v, F_c, f_0]` as pm-core's
/// limb frictions (rows limbs 1–4).
fn limb_frictions(friction: &Bound<'_, PyAny>) -> PyResult<[LimbFriction; 4]> {
    let m = read_one::<4, 3>("friction", friction)?;
    Ok(core::array::from_fn(|i| LimbFriction {
        viscous: m[(i, 0)],
        coulomb: m[(i, 1)],
        offset: m[(i, 2)],
    }))
}

fn name_of<T: PartialEq>(value: T, choices: &[(&'static str, T)]) -> &'static str {
    choices
        .iter()
        .find(|(_, v)| *v == value)
        .map_or("?", |(n, _)| n)
}

/// Configuration of a hybrid force/position controller
/// (pm_core::control::hybrid::HybridConfig). Build one with
/// ``HybridConfig.proposed(params)`` (the BP-network PID, the default
/// design), ``conventional`` (the joint PID baseline), ``paper_proposed`` or
/// ``paper_conventional`` (the paper's printed numbers, §6 and eq 45), then
/// change any property. Ranges are checked when a ``HybridController`` is
/// built from it.
#[pyclass(module = "pmech", name = "HybridConfig", eq)]
#[derive(Clone, PartialEq)]
pub(crate) struct PyHybridConfig(pub(crate) HybridConfig);

fn config_error(py: Python<'_>, e: &pm_core::control::ControlError) -> PyErr {
    to_py_err(py, e, None)
}

impl PyHybridConfig {
    fn networks(&mut self) -> PyResult<&mut [pm_core::control::bp_network::BpPidConfig; 3]> {
        match &mut self.0.position {
            PositionLaw::BpNetwork(n) => Ok(n),
            PositionLaw::JointPid(_) => Err(PyValueError::new_err(
                "this configuration's position law is the joint PID: use pid_gains",
            )),
            PositionLaw::Adaptive(_) => Err(PyValueError::new_err(
                "this configuration's position law is the adaptive law: it has no BP networks",
            )),
        }
    }

    fn friction_compensation(&mut self) -> PyResult<&mut FrictionCompensation> {
        self.0.friction.as_mut().ok_or_else(|| {
            PyValueError::new_err(
                "this configuration has no friction feed-forward: set friction first",
            )
        })
    }

    fn pid(&mut self) -> PyResult<&mut pm_core::control::pid::PidConfig<3>> {
        match &mut self.0.position {
            PositionLaw::JointPid(p) => Ok(p),
            PositionLaw::BpNetwork(_) => Err(PyValueError::new_err(
                "this configuration's position law is the BP network: use amplification",
            )),
            PositionLaw::Adaptive(_) => Err(PyValueError::new_err(
                "this configuration's position law is the adaptive law: it has no PID gains",
            )),
        }
    }
}

#[pymethods]
impl PyHybridConfig {
    /// The proposed controller, default design: BP-network PIDs around the
    /// pole-placement gains (ω = 40 rad/s), learning rate 0.01
    /// (HybridConfig::proposed).
    ///
    /// Raises:
    ///     ControlError: the design pose is degenerate for params.
    #[staticmethod]
    fn proposed(py: Python<'_>, params: &PyParams) -> PyResult<Self> {
        HybridConfig::proposed(params.0)
            .map(Self)
            .map_err(|e| config_error(py, &e))
    }

    /// The conventional baseline, default design: a joint PID on limbs 1–3
    /// at 30 rad/s (HybridConfig::conventional).
    ///
    /// Raises:
    ///     ControlError: the design pose is degenerate for params.
    #[staticmethod]
    fn conventional(py: Python<'_>, params: &PyParams) -> PyResult<Self> {
        HybridConfig::conventional(params.0)
            .map(Self)
            .map_err(|e| config_error(py, &e))
    }

    /// The adaptive law, default design at 80 rad/s
    /// (HybridConfig::adaptive, pm_core::control::adaptive): the model's
    /// feed-forward and the limbs' friction adapted online from params and
    /// ``friction`` ((4, 3) rows [viscous N·s/m, Coulomb N, offset N] per
    /// limb; None: zero friction), projected onto physical bodies.
    ///
    /// Raises:
    ///     TypeError, ValueError: friction is not a float64 (4, 3) array.
    ///     ControlError: the design pose is degenerate for params.
    #[staticmethod]
    #[pyo3(signature = (params, friction=None))]
    fn adaptive(
        py: Python<'_>,
        params: &PyParams,
        friction: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let friction = friction
            .map(limb_frictions)
            .transpose()?
            .unwrap_or_default();
        HybridConfig::adaptive(params.0, &friction)
            .map(Self)
            .map_err(|e| config_error(py, &e))
    }

    /// The proposed controller with the paper's numbers (§6): K = diag(8700,
    /// 300, 70), zero initial weights, K_v = 120. Unstable on this model;
    /// kept so that it can be shown (HybridConfig::paper_proposed).
    #[staticmethod]
    fn paper_proposed(params: &PyParams) -> Self {
        Self(HybridConfig::paper_proposed(params.0))
    }

    /// The conventional baseline with the paper's numbers (eq 45): Kp = 1100,
    /// Ki = 20, Kd = 20, K_v = 120 (HybridConfig::paper_conventional).
    #[staticmethod]
    fn paper_conventional(params: &PyParams) -> Self {
        Self(HybridConfig::paper_conventional(params.0))
    }

    /// An independent copy.
    fn copy(&self) -> Self {
        self.clone()
    }

    /// The controller's own parameter copy (may differ from the plant's).
    #[getter]
    fn get_params(&self) -> PyParams {
        PyParams(self.0.params)
    }

    #[setter]
    fn set_params(&mut self, params: &PyParams) {
        self.0.params = params.0;
    }

    /// The controller's dynamic model: ``"paper"`` (default) or ``"exact"``.
    #[getter]
    fn get_model(&self) -> &'static str {
        model_name(self.0.model)
    }

    #[setter]
    fn set_model(&mut self, name: &str) -> PyResult<()> {
        self.0.model = model(name)?;
        Ok(())
    }

    /// Sample period T_s (s; the paper's 1 ms).
    #[getter]
    fn get_sample_time(&self) -> f64 {
        self.0.sample_time
    }

    #[setter]
    fn set_sample_time(&mut self, ts: f64) {
        self.0.sample_time = ts;
    }

    /// Combination of the two laws (eq 38–39): ``"wrench-consistent"``
    /// (default: J_0ᵀΓ = u_p exactly) or ``"paper-selection"`` (eq 39).
    #[getter]
    fn get_mode(&self) -> &'static str {
        name_of(self.0.mode, &MODES)
    }

    #[setter]
    fn set_mode(&mut self, name: &str) -> PyResult<()> {
        self.0.mode = choose("mode", name, &MODES)?;
        Ok(())
    }

    /// The position feedback: ``"bp-network"`` (three BP-network PIDs in
    /// task space, eq 36), ``"joint-pid"`` (PID on limbs 1–3) or
    /// ``"adaptive"`` (the adapted model's feed-forward and a PD on the
    /// reference-velocity error). Read-only: choose it with the constructor.
    #[getter]
    fn position_law(&self) -> &'static str {
        match self.0.position {
            PositionLaw::BpNetwork(_) => "bp-network",
            PositionLaw::JointPid(_) => "joint-pid",
            PositionLaw::Adaptive(_) => "adaptive",
        }
    }

    /// The BP networks' amplification (eq 36) as per-term gains: (3, 3),
    /// rows z, α, β, columns k_p, k_i, k_d (the gains reached when the
    /// network outputs 1; the default design puts the neutral output 0.5 at
    /// the pole-placement gains). The paper's single factor K reads as the
    /// equivalent [K, K/T_s, K·T_s]. Setting it stores per-term gains.
    ///
    /// Raises:
    ///     ValueError: the position law is the joint PID.
    #[getter]
    fn get_amplification<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let ts = self.0.sample_time;
        let rows = self.networks()?.map(|n| {
            let f = n.amplification.factors(ts);
            nalgebra::Vector3::new(f[0], f[1] / ts, f[2] * ts)
        });
        write(py, false, &[Mat3::from_columns(&rows).transpose()])
    }

    #[setter]
    fn set_amplification(&mut self, gains: &Bound<'_, PyAny>) -> PyResult<()> {
        let g = read_one::<3, 3>("amplification", gains)?;
        for (j, n) in self.networks()?.iter_mut().enumerate() {
            n.amplification = Amplification::PerTerm {
                k_p: g[(j, 0)],
                k_i: g[(j, 1)],
                k_d: g[(j, 2)],
            };
        }
        Ok(())
    }

    /// The BP networks' learning rates η (z, α, β): (3,).
    ///
    /// Raises:
    ///     ValueError: the position law is the joint PID.
    #[getter]
    fn get_learning_rate<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let rates = self.networks()?.map(|n| n.learning_rate);
        write(py, false, &[TaskVector::from(rates)])
    }

    #[setter]
    fn set_learning_rate(&mut self, rates: &Bound<'_, PyAny>) -> PyResult<()> {
        let r = read_one::<3, 1>("learning_rate", rates)?;
        for (j, n) in self.networks()?.iter_mut().enumerate() {
            n.learning_rate = r[j];
        }
        Ok(())
    }

    /// The joint PID's gains: (3, 3), rows limbs 1–3, columns Kp (N/m),
    /// Ki (N/(m·s)), Kd (N·s/m).
    ///
    /// Raises:
    ///     ValueError: the position law is the BP network.
    #[getter]
    fn get_pid_gains<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let g = self.pid()?.gains;
        write(py, false, &[Mat3::from_columns(&[g.kp, g.ki, g.kd])])
    }

    #[setter]
    fn set_pid_gains(&mut self, gains: &Bound<'_, PyAny>) -> PyResult<()> {
        let g = read_one::<3, 3>("pid_gains", gains)?;
        let pid = self.pid()?;
        pid.gains.kp = g.column(0).into_owned();
        pid.gains.ki = g.column(1).into_owned();
        pid.gains.kd = g.column(2).into_owned();
        Ok(())
    }

    /// Model feed-forward M Ẍ_d + C Ẋ_d + N (eq 33) on or off.
    #[getter]
    fn get_feed_forward(&self) -> bool {
        self.0.feed_forward
    }

    #[setter]
    fn set_feed_forward(&mut self, on: bool) {
        self.0.feed_forward = on;
    }

    /// Limb 4's force law (eq 37, made stable): proportional gain K_v
    /// (dimensionless, default 0.5; the paper's 120 is unstable here).
    #[getter]
    fn get_force_kv(&self) -> f64 {
        self.0.force_law.kv
    }

    #[setter]
    fn set_force_kv(&mut self, kv: f64) {
        self.0.force_law.kv = kv;
    }

    /// Limb 4's force law: integral gain K_i (1/s, default 50).
    #[getter]
    fn get_force_ki(&self) -> f64 {
        self.0.force_law.ki
    }

    #[setter]
    fn set_force_ki(&mut self, ki: f64) {
        self.0.force_law.ki = ki;
    }

    /// Desired-force distribution: None for the minimum-norm forces (the
    /// paper's), or per-limb bounds as a (2, 4) array [min; max] (N) for the
    /// minimum-norm forces inside them.
    #[getter]
    fn get_force_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<Bound<'py, PyArrayDyn<f64>>>> {
        match self.0.desired_forces {
            DesiredForces::MinimumNorm => Ok(None),
            DesiredForces::Bounded(b) => {
                let m = nalgebra::SMatrix::<f64, 2, 4>::from_rows(&[
                    b.min.transpose(),
                    b.max.transpose(),
                ]);
                write(py, false, &[m]).map(Some)
            }
        }
    }

    #[setter]
    fn set_force_bounds(&mut self, bounds: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        self.0.desired_forces = match bounds {
            None => DesiredForces::MinimumNorm,
            Some(b) => {
                let b = read_one::<2, 4>("force_bounds", b)?;
                DesiredForces::Bounded(ForceBounds {
                    min: b.row(0).transpose(),
                    max: b.row(1).transpose(),
                })
            }
        };
        Ok(())
    }

    /// Command saturation |Γ_i| ≤ force_limit_i (N): (4,).
    #[getter]
    fn get_force_limit<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, false, &[self.0.force_limit])
    }

    #[setter]
    fn set_force_limit(&mut self, limit: &Bound<'_, PyAny>) -> PyResult<()> {
        self.0.force_limit = read_one::<4, 1>("force_limit", limit)?;
        Ok(())
    }

    /// Optional slew-rate limit (N/s), or None.
    #[getter]
    fn get_slew_rate(&self) -> Option<f64> {
        self.0.slew_rate
    }

    #[setter]
    fn set_slew_rate(&mut self, rate: Option<f64>) {
        self.0.slew_rate = rate;
    }

    /// Where X comes from: ``"forward-kinematics"`` (default, from the four
    /// lengths) or ``"vision"`` (the vision sensor's rotation and height,
    /// eq 2; ``step`` then needs ``vision``).
    #[getter]
    fn get_pose_source(&self) -> &'static str {
        name_of(self.0.pose_source, &POSE_SOURCES)
    }

    #[setter]
    fn set_pose_source(&mut self, name: &str) -> PyResult<()> {
        self.0.pose_source = choose("pose_source", name, &POSE_SOURCES)?;
        Ok(())
    }

    /// Forward-kinematics settings (FkOptions).
    #[getter]
    fn get_fk(&self) -> PyFkOptions {
        PyFkOptions(self.0.fk)
    }

    #[setter]
    fn set_fk(&mut self, fk: &PyFkOptions) {
        self.0.fk = fk.0;
    }

    /// Tolerance of the vision rotation check (task_from_rotation_height).
    #[getter]
    fn get_vision_tolerance(&self) -> f64 {
        self.0.vision_tolerance
    }

    #[setter]
    fn set_vision_tolerance(&mut self, tolerance: f64) {
        self.0.vision_tolerance = tolerance;
    }

    /// Warm start of the first forward kinematics after construction or
    /// ``reset``: [z, α, β], (3,).
    #[getter]
    fn get_initial_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, false, &[self.0.initial_pose])
    }

    #[setter]
    fn set_initial_pose(&mut self, x: &Bound<'_, PyAny>) -> PyResult<()> {
        self.0.initial_pose = read_one::<3, 1>("initial_pose", x)?;
        Ok(())
    }

    /// The friction feed-forward's friction (pm_core::control::friction), from
    /// the controller's own params (a params file's ``[[friction]]``, never
    /// the plant's): a (4, 3) array, rows limbs 1–4, columns viscous c_v
    /// (N·s/m), Coulomb F_c (N), offset f_0 (N) of the law
    /// c_v ḋ + F_c tanh(ḋ / v_s) + f_0; or None (off, the default). Setting
    /// an array keeps ``friction_smoothing`` and
    /// ``friction_measured_weight`` (1 mm/s and 0 when it was off).
    #[getter]
    fn get_friction<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArrayDyn<f64>>>> {
        self.0
            .friction
            .map(|f| {
                let m = nalgebra::SMatrix::<f64, 4, 3>::from_fn(|i, j| {
                    let l = f.limbs[i];
                    [l.viscous, l.coulomb, l.offset][j]
                });
                write(py, false, &[m])
            })
            .transpose()
    }

    #[setter]
    fn set_friction(&mut self, friction: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        self.0.friction = match friction {
            None => None,
            Some(f) => {
                let limbs = limb_frictions(f)?;
                Some(match self.0.friction {
                    Some(old) => FrictionCompensation { limbs, ..old },
                    None => FrictionCompensation::new(limbs),
                })
            }
        };
        Ok(())
    }

    /// The friction feed-forward's Coulomb smoothing velocity v_s (m/s, ≥ 0;
    /// 0 for sign).
    ///
    /// Raises:
    ///     ValueError: the friction feed-forward is off (``friction`` None).
    #[getter]
    fn get_friction_smoothing(&mut self) -> PyResult<f64> {
        Ok(self.friction_compensation()?.smoothing_velocity)
    }

    #[setter]
    fn set_friction_smoothing(&mut self, v: f64) -> PyResult<()> {
        self.friction_compensation()?.smoothing_velocity = v;
        Ok(())
    }

    /// The friction feed-forward's weight w of the measured limb rate against
    /// the desired one (0–1; 0: desired rates only).
    ///
    /// Raises:
    ///     ValueError: the friction feed-forward is off (``friction`` None).
    #[getter]
    fn get_friction_measured_weight(&mut self) -> PyResult<f64> {
        Ok(self.friction_compensation()?.measured_weight)
    }

    #[setter]
    fn set_friction_measured_weight(&mut self, w: f64) -> PyResult<()> {
        self.friction_compensation()?.measured_weight = w;
        Ok(())
    }

    /// The controller's model of its drives: force-loop time constant T_a
    /// (s, ≥ 0; 0: ideal drives, the default) (pm_core::control::drive).
    #[getter]
    fn get_drive_time_constant(&self) -> f64 {
        self.0.drive.time_constant
    }

    #[setter]
    fn set_drive_time_constant(&mut self, t: f64) {
        self.0.drive.time_constant = t;
    }

    /// The controller's model of its drives: whole sample periods between a
    /// measurement and its command's hold (0–4; default 0).
    #[getter]
    fn get_drive_delay(&self) -> u32 {
        self.0.drive.delay
    }

    #[setter]
    fn set_drive_delay(&mut self, periods: u32) {
        self.0.drive.delay = periods;
    }

    /// Lead (T_a + h) d/dt on the feed-forward through the drives' lag (and
    /// delay), on or off (default).
    #[getter]
    fn get_lag_compensation(&self) -> bool {
        self.0.lag_compensation
    }

    #[setter]
    fn set_lag_compensation(&mut self, on: bool) {
        self.0.lag_compensation = on;
    }

    /// Prediction one drive delay ahead, on or off (default).
    #[getter]
    fn get_delay_compensation(&self) -> bool {
        self.0.delay_compensation
    }

    #[setter]
    fn set_delay_compensation(&mut self, on: bool) {
        self.0.delay_compensation = on;
    }

    /// The disturbance observer's bandwidth ω_o (rad/s, > 0), or None (off,
    /// the default) (pm_core::control::observer). Setting a bandwidth keeps
    /// the estimate's clamp (pm-core's default when it was off).
    #[getter]
    fn get_observer_bandwidth(&self) -> Option<f64> {
        self.0.observer.map(|o| o.bandwidth)
    }

    #[setter]
    fn set_observer_bandwidth(&mut self, bandwidth: Option<f64>) {
        self.0.observer = bandwidth.map(|w| match self.0.observer {
            Some(o) => ObserverConfig { bandwidth: w, ..o },
            None => ObserverConfig::new(w),
        });
    }

    /// This configuration for a machine whose drives have the force-loop lag
    /// ``drive_time_constant`` (s) and ``drive_delay`` periods of delay, and
    /// whose limbs' friction the controller knows as ``friction`` ((4, 3),
    /// as the ``friction`` property; None: no friction feed-forward), with
    /// every compensation on: friction feed-forward, lag lead, delay
    /// prediction, disturbance observer at pm-core's default bandwidth
    /// (HybridConfig::compensated).
    ///
    /// Raises:
    ///     TypeError, ValueError: friction is not a float64 (4, 3) array.
    #[pyo3(signature = (drive_time_constant, drive_delay, friction=None))]
    fn compensated(
        &self,
        drive_time_constant: f64,
        drive_delay: u32,
        friction: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let drive = DriveModel {
            time_constant: drive_time_constant,
            delay: drive_delay,
        };
        let friction = friction.map(limb_frictions).transpose()?;
        Ok(Self(self.0.compensated(drive, friction)))
    }

    /// This configuration with its default gains re-designed at the
    /// closed-loop bandwidth ``omega`` (rad/s) (HybridConfig::with_bandwidth:
    /// the joint PID's triple pole, or the BP networks' amplification scaled
    /// term by term; a literal amplification, as the paper's, is left
    /// alone).
    ///
    /// Raises:
    ///     ControlError: omega not finite and positive, or parameters whose
    ///         design pose is degenerate.
    fn with_bandwidth(&self, py: Python<'_>, omega: f64) -> PyResult<Self> {
        self.0
            .with_bandwidth(omega)
            .map(Self)
            .map_err(|e| config_error(py, &e))
    }

    fn __repr__(&self) -> String {
        format!(
            "HybridConfig(position_law={:?}, mode={:?}, model={:?}, sample_time={})",
            self.position_law(),
            self.get_mode(),
            self.get_model(),
            self.0.sample_time
        )
    }
}

/// What one sample computed (pm_core::control::hybrid::Status), as numpy
/// arrays. Returned in ``Command.status``; not constructible from Python.
#[pyclass(module = "pmech", name = "ControllerStatus", frozen)]
pub(crate) struct PyStatus {
    /// X used this sample (m, rad, rad): (3,).
    #[pyo3(get)]
    task: Py<PyArrayDyn<f64>>,
    /// Ẋ = J_f ḋ (eq 7): (3,).
    #[pyo3(get)]
    task_rate: Py<PyArrayDyn<f64>>,
    /// e = X_d − X: (3,).
    #[pyo3(get)]
    task_error: Py<PyArrayDyn<f64>>,
    /// Forward-kinematics iterations (0 with the vision pose source).
    #[pyo3(get)]
    fk_iterations: usize,
    /// |d(X) − d_measured| (m).
    #[pyo3(get)]
    fk_residual: f64,
    /// M Ẍ_d + C Ẋ_d + N (eq 33): (3,).
    #[pyo3(get)]
    feed_forward: Py<PyArrayDyn<f64>>,
    /// The position feedback u_fb: (3,).
    #[pyo3(get)]
    feedback: Py<PyArrayDyn<f64>>,
    /// u_p = feed_forward + feedback: (3,).
    #[pyo3(get)]
    position_force: Py<PyArrayDyn<f64>>,
    /// Desired actuator forces τ_d (N): (4,).
    #[pyo3(get)]
    desired_forces: Py<PyArrayDyn<f64>>,
    /// Internal preload of τ_d along the null space of J_0ᵀ (N).
    #[pyo3(get)]
    preload: f64,
    /// The bounded distribution was infeasible (minimum norm used).
    #[pyo3(get)]
    distribution_infeasible: bool,
    /// Limb 4's force law output u_f (N).
    #[pyo3(get)]
    force_law: f64,
    /// Limb 4's force error (N).
    #[pyo3(get)]
    force_error: f64,
    /// The networks' gains [Kp, Ki, Kd] per coordinate (rows z, α, β):
    /// (3, 3), zeros for the joint PID.
    #[pyo3(get)]
    network_gains: Py<PyArrayDyn<f64>>,
    /// Which limbs' commands were saturated.
    #[pyo3(get)]
    saturated: [bool; 4],
    /// The slew-rate limit acted.
    #[pyo3(get)]
    slew_limited: bool,
    /// Friction feed-forward f̂_fr per limb (N), added to Γ; zeros when off:
    /// (4,).
    #[pyo3(get)]
    friction_feed_forward: Py<PyArrayDyn<f64>>,
    /// Lead through the drives' lag and delay, (T_a + h) τ̇_m + T_a ḟ_fr,
    /// per limb (N), added to Γ; zeros when off: (4,).
    #[pyo3(get)]
    drive_lead: Py<PyArrayDyn<f64>>,
    /// The disturbance observer's estimate d̂ (task force: N, N·m, N·m),
    /// added to u_p; zeros when off: (3,).
    #[pyo3(get)]
    disturbance: Py<PyArrayDyn<f64>>,
    /// The adaptive law's estimates θ̂ after this sample's update: (34,),
    /// the structured parameters (pm_core::regressor: platform mass and
    /// inertia, the sublimbs', then viscous, Coulomb, offset per limb);
    /// None for the other laws.
    #[pyo3(get)]
    estimates: Option<Py<PyArrayDyn<f64>>>,
}

#[pymethods]
impl PyStatus {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "ControllerStatus",
            &[
                ("task_error", self.task_error.bind(py).as_any()),
                ("desired_forces", self.desired_forces.bind(py).as_any()),
                (
                    "fk_iterations",
                    &self.fk_iterations.into_pyobject(py)?.into_any(),
                ),
            ],
        )
    }
}

/// One sample's command (pm_core::control::hybrid::Command). Returned by
/// ``HybridController.step``; not constructible from Python.
#[pyclass(module = "pmech", name = "Command", frozen)]
pub(crate) struct PyCommand {
    /// The drive commands Γ (N), limbs 1–4: (4,). Always finite.
    #[pyo3(get)]
    forces: Py<PyArrayDyn<f64>>,
    /// Everything the sample computed.
    #[pyo3(get)]
    status: Py<PyStatus>,
}

#[pymethods]
impl PyCommand {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields("Command", &[("forces", self.forces.bind(py).as_any())])
    }
}

fn task<'py>(py: Python<'py>, v: &TaskVector) -> PyResult<Py<PyArrayDyn<f64>>> {
    Ok(write(py, false, core::slice::from_ref(v))?.unbind())
}

fn joint<'py>(py: Python<'py>, v: &JointVector) -> PyResult<Py<PyArrayDyn<f64>>> {
    Ok(write(py, false, core::slice::from_ref(v))?.unbind())
}

impl PyCommand {
    fn new(py: Python<'_>, c: &Command) -> PyResult<Self> {
        let s = &c.status;
        let gains = Mat3::from_columns(&s.network_gains).transpose();
        let status = PyStatus {
            task: task(py, &s.task)?,
            task_rate: task(py, &s.task_rate)?,
            task_error: task(py, &s.task_error)?,
            fk_iterations: s.fk_iterations,
            fk_residual: s.fk_residual,
            feed_forward: task(py, &s.feed_forward)?,
            feedback: task(py, &s.feedback)?,
            position_force: task(py, &s.position_force)?,
            desired_forces: joint(py, &s.desired_forces)?,
            preload: s.preload,
            distribution_infeasible: s.distribution_infeasible,
            force_law: s.force_law,
            force_error: s.force_error,
            network_gains: write(py, false, &[gains])?.unbind(),
            saturated: s.saturated,
            slew_limited: s.slew_limited,
            friction_feed_forward: joint(py, &s.friction_feed_forward)?,
            drive_lead: joint(py, &s.drive_lead)?,
            disturbance: task(py, &s.disturbance)?,
            estimates: s
                .estimates
                .map(|e| write(py, false, core::slice::from_ref(&e)).map(Bound::unbind))
                .transpose()?,
        };
        Ok(Self {
            forces: joint(py, &c.forces)?,
            status: Py::new(py, status)?,
        })
    }
}

/// The hybrid force/position controller (pm_core::control::hybrid), stepped
/// one sample at a time. It copies ``config`` (later changes to that object
/// do not reach it).
///
/// Raises:
///     ControlError: a configuration value out of range (the message names
///         the field).
#[pyclass(module = "pmech", name = "HybridController")]
pub(crate) struct PyHybridController(HybridController);

#[pymethods]
impl PyHybridController {
    // Documented in the class docstring: Python shows that for the constructor.
    #[new]
    fn new(py: Python<'_>, config: &PyHybridConfig) -> PyResult<Self> {
        HybridController::new(config.0)
            .map(Self)
            .map_err(|e| config_error(py, &e))
    }

    /// A copy of the validated configuration.
    #[getter]
    fn config(&self) -> PyHybridConfig {
        PyHybridConfig(*self.0.config())
    }

    /// Back to the state right after construction, bit for bit.
    fn reset(&mut self) {
        self.0.reset();
    }

    /// Stops (True) or restarts the adaptive law's update, its estimates
    /// still acting; returns False (nothing done) for the other laws.
    fn set_adaptation_frozen(&mut self, frozen: bool) -> bool {
        self.0.set_adaptation_frozen(frozen)
    }

    /// Returns the adaptive law's estimates to their start values, the rest
    /// of the state kept; returns False (nothing done) for the other laws.
    fn reset_adaptation(&mut self) -> bool {
        self.0.reset_adaptation()
    }

    /// One sample period: the measurement taken at this sample and the
    /// reference (X_d, Ẋ_d, Ẍ_d) for it.
    ///
    /// Args:
    ///     lengths: measured limb lengths d (m), (4,).
    ///     rates: measured limb rates ḋ (m/s), (4,).
    ///     force: limb 4's force reading (N).
    ///     x_d: desired [z, α, β], (3,).
    ///     xd_dot: desired velocity, (3,); zeros if None.
    ///     xd_ddot: desired acceleration, (3,); zeros if None.
    ///     vision: None, or (rotation (3, 3), height) from the vision sensor
    ///         (needed when ``config.pose_source == "vision"``).
    ///
    /// Returns:
    ///     Command: the drive forces and the sample's status.
    ///
    /// Raises:
    ///     ControllerFault: the sample produced no command (a non-finite
    ///         input, a length out of stroke, FK failure, an unreachable
    ///         reference, singular limbs); the controller's state is as
    ///         before the call.
    #[pyo3(signature = (lengths, rates, force, x_d, xd_dot=None, xd_ddot=None, vision=None))]
    #[allow(
        clippy::too_many_arguments,
        reason = "the fields of Measurement and Reference, flattened"
    )]
    fn step(
        &mut self,
        py: Python<'_>,
        lengths: &Bound<'_, PyAny>,
        rates: &Bound<'_, PyAny>,
        force: f64,
        x_d: &Bound<'_, PyAny>,
        xd_dot: Option<&Bound<'_, PyAny>>,
        xd_ddot: Option<&Bound<'_, PyAny>>,
        vision: Option<(Bound<'_, PyAny>, f64)>,
    ) -> PyResult<PyCommand> {
        let optional = |name, v: Option<&Bound<'_, PyAny>>| {
            v.map_or(Ok(TaskVector::zeros()), |v| read_one::<3, 1>(name, v))
        };
        let vision = match vision {
            None => None,
            Some((rotation, height)) => Some(VisionPose {
                rotation: read_one::<3, 3>("vision rotation", &rotation)?,
                height,
            }),
        };
        let measurement = Measurement {
            lengths: read_one::<4, 1>("lengths", lengths)?,
            rates: read_one::<4, 1>("rates", rates)?,
            force,
            vision,
        };
        let reference = Reference {
            position: read_one::<3, 1>("x_d", x_d)?,
            velocity: optional("xd_dot", xd_dot)?,
            acceleration: optional("xd_ddot", xd_ddot)?,
        };
        let command = self
            .0
            .step(&measurement, &reference)
            .map_err(|f| to_py_err(py, &f, None))?;
        PyCommand::new(py, &command)
    }

    fn __repr__(&self) -> String {
        format!(
            "HybridController({})",
            PyHybridConfig(*self.0.config()).__repr__()
        )
    }
}

/// A reference (X_d, Ẋ_d, Ẍ_d) (pm_core::trajectory::Reference). Returned
/// by ``paper_trajectory``; not constructible from Python.
#[pyclass(module = "pmech", name = "Reference", frozen)]
pub(crate) struct PyReference {
    /// X_d = [z, α, β] (m, rad, rad): (3,) or (N, 3).
    #[pyo3(get)]
    position: Py<PyArrayDyn<f64>>,
    /// Ẋ_d: (3,) or (N, 3).
    #[pyo3(get)]
    velocity: Py<PyArrayDyn<f64>>,
    /// Ẍ_d: (3,) or (N, 3).
    #[pyo3(get)]
    acceleration: Py<PyArrayDyn<f64>>,
}

#[pymethods]
impl PyReference {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "Reference",
            &[
                ("position", self.position.bind(py).as_any()),
                ("velocity", self.velocity.bind(py).as_any()),
                ("acceleration", self.acceleration.bind(py).as_any()),
            ],
        )
    }
}

/// The paper's trajectory (eq 44) at time t: z = 0.7 + 0.02 sin 2t,
/// α = (π/6) sin 2t, β = (π/6) cos 2t, with exact derivatives
/// (pm_core::trajectory::paper_trajectory).
///
/// Args:
///     t: a float, or a float64 array (N,) of times (s).
///
/// Returns:
///     Reference with (3,) or (N, 3) arrays.
///
/// Raises:
///     ValueError: t is not finite.
#[pyfunction]
fn paper_trajectory(py: Python<'_>, t: &Bound<'_, PyAny>) -> PyResult<PyReference> {
    let (batched, times) = match t.extract::<f64>() {
        Ok(v) if t.cast::<numpy::PyUntypedArray>().is_err() => (false, vec![v]),
        _ => {
            let array = t.cast::<numpy::PyArray1<f64>>().map_err(|_| {
                PyTypeError::new_err("t must be a float or a float64 array of shape (N,)")
            })?;
            let view = array.readonly();
            let times = view
                .as_slice()
                .map_err(|_| PyValueError::new_err("t must be C-contiguous"))?;
            (true, times.to_vec())
        }
    };
    if let Some(bad) = times.iter().find(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "t must be finite, got {bad}"
        )));
    }
    let refs: Vec<Reference> = times.iter().map(|&t| core_paper_trajectory(t)).collect();
    let stack = |f: fn(&Reference) -> TaskVector| -> PyResult<Py<PyArrayDyn<f64>>> {
        let items: Vec<TaskVector> = refs.iter().map(f).collect();
        Ok(write(py, batched, &items)?.unbind())
    };
    Ok(PyReference {
        position: stack(|r| r.position)?,
        velocity: stack(|r| r.velocity)?,
        acceleration: stack(|r| r.acceleration)?,
    })
}

/// Adds the controller classes and `paper_trajectory`.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyHybridConfig>()?;
    m.add_class::<PyHybridController>()?;
    m.add_class::<PyCommand>()?;
    m.add_class::<PyStatus>()?;
    m.add_class::<PyReference>()?;
    m.add_function(wrap_pyfunction!(paper_trajectory, m)?)?;
    Ok(())
}
