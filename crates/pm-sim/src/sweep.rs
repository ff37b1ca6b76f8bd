//! Sweeps and Monte Carlo over the paper scenario (issue 11): a base run
//! plus grid axes and seeded random draws, run in parallel on rayon into a
//! resumable CSV (`pm-sim sweep`), or one run at a time for a cluster
//! (`pmech.sweep` with Dask).
//!
//! ## The spec (TOML, or the same structure as JSON)
//! ```toml
//! [base]                 # one run's parameters (RunParams); omitted = default
//! preset = "realistic"
//! duration = 5.0
//! [grid]                 # axes: every combination, in alphabetical axis order, last fastest
//! bandwidth = [20.0, 40.0, 60.0]
//! controller = ["bpnn", "pid"]
//! [random]               # draws: each grid point with each draw
//! draws = 10
//! seed = 7
//! [random.axes]
//! payload = { uniform = [0.9, 1.3] }
//! coulomb = { normal = [15.0, 3.0] }
//! seed = { integers = [0, 4294967295] }   # sensor-noise seeds
//! ```
//!
//! ## Reproducibility
//! A run is determined by its [`RunParams`] alone (the sensor noise by its
//! `seed`, the networks' initial weights by the controller's own seeds), so
//! it gives bit-identical metrics on any thread or process. Draw `i` takes
//! its values from ChaCha8 seeded with `random.seed` on stream `i`, so a
//! draw does not depend on the number of draws or on the grid (every grid
//! point sees the same draws: common random numbers). Every row of the
//! output carries the run's full parameters, so any run can be repeated
//! from its row.
//!
//! ## Outcome of a run ([`Status`])
//! * `ok`: the run reached its end and is stable in the sense of
//!   [`Metrics::stable`]: finite, and every joint error over the last second
//!   within [`crate::metrics::STABLE_BAND`] (5 mm).
//! * `unstable`: the run stopped early (a controller fault, the plant leaving
//!   its valid state: the reason says which and when), its joint errors
//!   became non-finite, they left the 5 mm band in the last second, or the
//!   force loop of limb 4 is in a limit cycle: the RMS of its correction
//!   `Γ_4 − τ_d4` over `[1 s, T]` exceeds [`FORCE_LOOP_BAND`] (runs longer
//!   than 1 s). (A force loop
//!   past its stability boundary, `K_v ≥ 1` on the ideal plant, rattles
//!   between the drive limits while limbs 1–3 still hold the pose, so the
//!   joint errors alone miss it.)
//! * `error`: the run could not start (an invalid configuration, e.g. a
//!   negative drive lag) or panicked; the reason carries the message.
//!
//! None of these stops a sweep.
//!
//! ## Columns
//! One definition ([`columns`]), shared by the CSV writer, the resumable
//! reader and `pmech.sweep`: `id` (a hash of the run's parameters,
//! [`run_id`]), `index` (its place in the expansion), `status`, `reason`,
//! the parameters ([`RunParams`], one column each), then the metrics of the
//! `--metrics-json` file flattened (`joint_rms_1_5_1` … `_4` per limb,
//! `task_rms_1_5_1` … `_3` for z, α, β); metric names that are also
//! parameter names get the prefix `metric_` (`metric_duration` is the
//! simulated time). The columns come from the types, not from any run's
//! values: an optional metric always has its cells, empty when the run has
//! no value (`joint_rms_3_5_1` … `_4` for a run shorter than 3 s,
//! `settling_time` for one that never settles, a non-finite value of a
//! diverged run, every metric of a run that could not start).
//!
//! ## Output
//! One CSV row per run, flushed as it finishes. Resuming skips the runs
//! whose id is in the file already; a file whose header is not today's
//! columns is refused before any run, naming the first column that
//! differs. A row that cannot be written (an I/O failure) is reported with
//! its run id ([`Summary::unwritten`]) and the sweep goes on; a resume runs
//! it again.

use crate::metrics::Metrics;
use crate::params_file::ParamsFile;
use crate::plant::PayloadStep;
use crate::scenario::{
    Compensations, ControllerKind, GainSet, Preset, Scenario, SimError, Stop, paper_scenario,
    payload_params, run,
};
use crate::setup::{ControllerOptions, SetupError, configure_controller, scale_plant_friction};
use core::panic::AssertUnwindSafe;
use pm_core::Real;
use pm_core::control::hybrid::HybridMode;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::io::{Read, Seek};
use std::path::Path;
use std::sync::Mutex;

/// Largest RMS of limb 4's force-law correction `Γ_4 − τ_d4` over
/// `[1 s, T]` for a stable force loop (N): a quarter of the 2 kN drive
/// limit. The stable loop corrects friction and the sensor offset (28 N RMS
/// on the realistic preset); a limit cycle swings between the limits
/// (1600–1900 N RMS at `K_v` = 1.1–8).
pub const FORCE_LOOP_BAND: Real = 500.0;

/// The default ramp of a friction drift (s): a shift's worth of change in
/// a minute (issue 37: ×0.7 → ×1.3 over 60 s).
pub const DEFAULT_FRICTION_DRIFT_S: Real = 60.0;

/// The default Stribeck velocity (m/s): 2 mm/s, a ball screw's.
pub const DEFAULT_STRIBECK_VELOCITY: Real = 2e-3;

/// Default time of a payload step (s): mid-run of the paper's 5 s.
pub const DEFAULT_PAYLOAD_STEP_TIME: Real = 2.5;

/// Most runs one spec may expand to.
pub const MAX_RUNS: usize = 10_000_000;

/// Which controller (`ControllerKind`, by its name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Controller {
    /// The BP-network PID (`ControllerKind::BpNetwork`).
    #[default]
    Bpnn,
    /// The joint PID (`ControllerKind::Pid`).
    Pid,
    /// The adaptive law (`ControllerKind::Adaptive`).
    Adaptive,
}

/// The hybrid mode (`HybridMode`, by its `mode_name`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// `HybridMode::WrenchConsistent`.
    #[default]
    WrenchConsistent,
    /// `HybridMode::PaperSelection`.
    PaperSelection,
}

/// The plant preset (`Preset`, by its name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PresetName {
    /// `Preset::Ideal`.
    #[default]
    Ideal,
    /// `Preset::Realistic`.
    Realistic,
}

/// The gain set (`GainSet`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Gains {
    /// `GainSet::Default`.
    #[default]
    Default,
    /// `GainSet::Paper`.
    Paper,
}

/// Everything that determines one run: the paper scenario
/// ([`paper_scenario`]) with these knobs. `None` keeps the preset's or the
/// gain set's value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunParams {
    /// Controller.
    pub controller: Controller,
    /// Hybrid mode.
    pub mode: Mode,
    /// Plant preset.
    pub preset: PresetName,
    /// Gain set.
    pub gains: Gains,
    /// Simulated time (s).
    pub duration: Real,
    /// Controller sample period `T_s` (s).
    pub sample_time: Real,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Plant platform mass and inertia over the controller's (payload error).
    pub payload: Real,
    /// Closed-loop bandwidth ω of the default gain design (rad/s; the
    /// design's defaults are 80 task-space, 30 joint-space).
    pub bandwidth: Option<Real>,
    /// Force-law gain `K_v` of limb 4 (eq 37).
    pub kv: Option<Real>,
    /// Force-law integral gain `K_i` (1/s).
    pub force_ki: Option<Real>,
    /// Drive force-loop time constant `T_a` (s; the actuator lag).
    pub drive_lag: Option<Real>,
    /// Viscous friction per limb (N·s/m).
    pub viscous: Option<Real>,
    /// Coulomb friction per limb (N).
    pub coulomb: Option<Real>,
    /// The plant's viscous and Coulomb friction as a multiple of the
    /// preset's (or of `viscous`, `coulomb`).
    pub friction_scale: Option<Real>,
    /// The plant's friction drifting during the run (issue 37): its scale
    /// goes linearly from `friction_scale` (1 unset) to this over
    /// `friction_drift_s` (`plant::FrictionDrift`); `None`: constant.
    pub friction_drift: Option<Real>,
    /// The drift's ramp (s).
    pub friction_drift_s: Real,
    /// A Stribeck curve on the plant's Coulomb friction: the breakaway
    /// force at rest as a multiple of the Coulomb force (≥ 1,
    /// `plant::Stribeck`); `None`: none.
    pub stribeck_ratio: Option<Real>,
    /// Its Stribeck velocity (m/s).
    pub stribeck_velocity: Real,
    /// How the run enters eq 44: `lead-in` (a jerk-limited lead-in from
    /// rest before t = 0) or `paper` (the paper's force step;
    /// `lead_in::Entry::parse`).
    pub entry: String,
    /// The controller's compensations (`all`, `none`, or a list of
    /// friction, lag, delay, observer; `scenario::Compensations::parse`);
    /// default: the preset's.
    pub compensate: Option<String>,
    /// Disturbance observer bandwidth (rad/s).
    pub observer_bandwidth: Option<Real>,
    /// The controller's params file (model and `[[friction]]` table), as
    /// `pm-sim paper --params`.
    pub params: Option<String>,
    /// Mass added to the plant's platform at [`Self::payload_step_time`]
    /// (kg; a tool change, `plant::PayloadStep`); `None`: no step.
    pub payload_step_mass: Option<Real>,
    /// When the payload step happens (s).
    pub payload_step_time: Real,
}

impl Default for RunParams {
    /// The paper's 5 s run: BP-network PID, wrench-consistent, ideal plant,
    /// default gains, 1 ms, seed 1, no payload error.
    fn default() -> Self {
        Self {
            controller: Controller::default(),
            mode: Mode::default(),
            preset: PresetName::default(),
            gains: Gains::default(),
            duration: 5.0,
            sample_time: pm_core::control::hybrid::DEFAULT_SAMPLE_TIME,
            seed: 1,
            payload: 1.0,
            bandwidth: None,
            kv: None,
            force_ki: None,
            drive_lag: None,
            viscous: None,
            coulomb: None,
            friction_scale: None,
            friction_drift: None,
            friction_drift_s: DEFAULT_FRICTION_DRIFT_S,
            stribeck_ratio: None,
            stribeck_velocity: DEFAULT_STRIBECK_VELOCITY,
            entry: crate::lead_in::Entry::default().name().to_owned(),
            compensate: None,
            observer_bandwidth: None,
            params: None,
            payload_step_mass: None,
            payload_step_time: DEFAULT_PAYLOAD_STEP_TIME,
        }
    }
}

/// Why a run's scenario could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    /// The payload gives invalid plant parameters.
    #[error("payload {0}: {1}")]
    Payload(Real, pm_core::ParamsError),
    /// The scenario could not be built.
    #[error("{0}")]
    Sim(#[from] SimError),
    /// The controller or plant options give no configuration
    /// (`pm_sim::setup`: a bandwidth or compensation with the paper's
    /// gains, a gain design that fails, a bad friction scale).
    #[error("{0}")]
    Setup(#[from] SetupError),
    /// `compensate` does not parse.
    #[error("compensate: {0}")]
    Compensate(String),
    /// `entry` does not parse.
    #[error("entry: {0}")]
    Entry(String),
    /// `params` cannot be read.
    #[error("params: {0}")]
    Params(String),
}

impl RunParams {
    /// The scenario of this run.
    ///
    /// # Errors
    /// [`BuildError`] for values that give no scenario; values the plant or
    /// controller reject (a negative lag) fail later, in [`run`].
    pub fn scenario(&self) -> Result<Scenario, BuildError> {
        let kind = match self.controller {
            Controller::Bpnn => ControllerKind::BpNetwork,
            Controller::Pid => ControllerKind::Pid,
            Controller::Adaptive => ControllerKind::Adaptive,
        };
        let mode = match self.mode {
            Mode::WrenchConsistent => HybridMode::WrenchConsistent,
            Mode::PaperSelection => HybridMode::PaperSelection,
        };
        let preset = match self.preset {
            PresetName::Ideal => Preset::Ideal,
            PresetName::Realistic => Preset::Realistic,
        };
        let gains = match self.gains {
            Gains::Default => GainSet::Default,
            Gains::Paper => GainSet::Paper,
        };
        let plant =
            payload_params(self.payload).map_err(|e| BuildError::Payload(self.payload, e))?;
        let mut s = paper_scenario(kind, mode, preset, gains, plant, self.seed)?;
        s.duration = self.duration;
        s.controller.sample_time = self.sample_time;
        let file = match &self.params {
            Some(p) => Some(ParamsFile::read(p).map_err(|e| BuildError::Params(e.to_string()))?),
            None => None,
        };
        let compensate = match &self.compensate {
            Some(text) => Some(Compensations::parse(text).map_err(BuildError::Compensate)?),
            None => None,
        };
        let options = ControllerOptions {
            params: file.as_ref(),
            bandwidth: self.bandwidth,
            observer_bandwidth: self.observer_bandwidth,
            compensate,
            drive: None,
        };
        s.controller = configure_controller(s.controller, preset, gains, &options)?;
        if let Some(kv) = self.kv {
            s.controller.force_law.kv = kv;
        }
        if let Some(ki) = self.force_ki {
            s.controller.force_law.ki = ki;
        }
        if let Some(lag) = self.drive_lag {
            s.plant.drive.time_constant = lag;
        }
        if let Some(v) = self.viscous {
            s.plant.friction.viscous = v;
        }
        if let Some(c) = self.coulomb {
            s.plant.friction.coulomb = c;
        }
        match self.friction_drift {
            // The scale is the drift's start: the coefficients stay the
            // preset's and the drift scales them in time.
            Some(to) => {
                s.plant.friction.drift = Some(crate::plant::FrictionDrift {
                    from: self.friction_scale.unwrap_or(1.0),
                    to,
                    duration: self.friction_drift_s,
                });
            }
            None => {
                if let Some(f) = self.friction_scale {
                    scale_plant_friction(&mut s.plant, f)?;
                }
            }
        }
        s.entry = crate::lead_in::Entry::parse(&self.entry).map_err(BuildError::Entry)?;
        s.plant.friction.stribeck =
            self.stribeck_ratio
                .map(|static_ratio| crate::plant::Stribeck {
                    static_ratio,
                    velocity: self.stribeck_velocity,
                });
        s.plant.payload_step = self.payload_step_mass.map(|mass| PayloadStep {
            time: self.payload_step_time,
            mass,
        });
        Ok(s)
    }
}

/// A random axis: how draw `i` picks its value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Draw {
    /// Uniform on `[lo, hi)`.
    Uniform([Real; 2]),
    /// Normal with `[mean, standard deviation]`.
    Normal([Real; 2]),
    /// An integer uniform on `[lo, hi]` (e.g. sensor seeds).
    Integers([u64; 2]),
    /// One of these values, equally likely.
    Choice(Vec<Value>),
}

/// Seeded random draws (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomSpec {
    /// Number of draws.
    pub draws: usize,
    /// Base seed of the draws.
    #[serde(default)]
    pub seed: u64,
    /// What is drawn, by parameter name.
    #[serde(default)]
    pub axes: Map<String, Value>,
}

/// A sweep: base run, grid axes, random draws (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// The base run.
    #[serde(default)]
    pub base: RunParams,
    /// Grid axes: parameter name → the values it takes.
    #[serde(default)]
    pub grid: Map<String, Value>,
    /// Random draws.
    #[serde(default)]
    pub random: Option<RandomSpec>,
}

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The spec is malformed (unknown key, wrong type, empty axis).
    #[error("sweep spec: {0}")]
    Spec(String),
    /// The output file exists but is not a sweep CSV of this version.
    #[error("{path}: {message}")]
    Output {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// Reading or writing the output failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Pool(String),
}

impl SweepSpec {
    /// Parses a TOML spec.
    ///
    /// # Errors
    /// [`SweepError::Spec`] with the parser's message.
    pub fn from_toml(text: &str) -> Result<Self, SweepError> {
        toml::from_str(text).map_err(|e| SweepError::Spec(e.to_string()))
    }

    /// Parses a JSON spec (the same structure).
    ///
    /// # Errors
    /// [`SweepError::Spec`] with the parser's message.
    pub fn from_json(text: &str) -> Result<Self, SweepError> {
        serde_json::from_str(text).map_err(|e| SweepError::Spec(e.to_string()))
    }
}

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// Place in the expansion.
    pub index: usize,
    /// [`run_id`] of the parameters.
    pub id: String,
    /// The parameters.
    pub params: RunParams,
}

/// Stable id of a run: FNV-1a (64 bit) of its parameters' JSON, in hex.
/// Equal parameters give equal ids in any build of this version.
#[must_use]
pub fn run_id(params: &RunParams) -> String {
    let json = serde_json::to_string(params).unwrap_or_default();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in json.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn with_values(base: &Value, values: &[(&str, Value)]) -> Result<RunParams, SweepError> {
    let mut v = base.clone();
    if let Value::Object(m) = &mut v {
        for (k, x) in values {
            m.insert((*k).to_owned(), x.clone());
        }
    }
    serde_json::from_value(v).map_err(|e| {
        let shown: Vec<String> = values.iter().map(|(k, x)| format!("{k} = {x}")).collect();
        SweepError::Spec(format!("{} ({e})", shown.join(", ")))
    })
}

fn draw(rng: &mut ChaCha8Rng, name: &str, spec: &Draw) -> Result<Value, SweepError> {
    let bad = |m: &str| SweepError::Spec(format!("random axis {name}: {m}"));
    Ok(match spec {
        Draw::Uniform([lo, hi]) => {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(bad("uniform needs finite lo <= hi"));
            }
            Value::from(lo + (hi - lo) * rng.random::<Real>())
        }
        Draw::Normal([mean, sd]) => {
            let d = Normal::new(*mean, *sd).map_err(|e| bad(&e.to_string()))?;
            Value::from(d.sample(rng))
        }
        Draw::Integers([lo, hi]) => {
            if lo > hi {
                return Err(bad("integers needs lo <= hi"));
            }
            Value::from(rng.random_range(*lo..=*hi))
        }
        Draw::Choice(values) => {
            if values.is_empty() {
                return Err(bad("choice of nothing"));
            }
            values[rng.random_range(0..values.len())].clone()
        }
    })
}

/// Every run of `spec`, in order (module docs); a run that repeats an
/// earlier one's parameters is dropped.
///
/// # Errors
/// [`SweepError::Spec`] for an unknown parameter, a value of the wrong type,
/// an empty axis, an axis both on the grid and drawn, or more than
/// [`MAX_RUNS`] runs.
pub fn expand(spec: &SweepSpec) -> Result<Vec<Run>, SweepError> {
    let base = serde_json::to_value(&spec.base).map_err(|e| SweepError::Spec(e.to_string()))?;
    let mut axes: Vec<(&str, &Vec<Value>)> = Vec::new();
    for (k, v) in &spec.grid {
        match v {
            Value::Array(values) if !values.is_empty() => axes.push((k, values)),
            _ => {
                return Err(SweepError::Spec(format!(
                    "grid axis {k}: a non-empty array of values"
                )));
            }
        }
    }
    axes.sort_by(|a, b| a.0.cmp(b.0));
    let mut draws: Vec<(&str, Draw)> = Vec::new();
    let (n_draws, draw_seed) = match &spec.random {
        Some(r) => {
            for (k, v) in &r.axes {
                if spec.grid.contains_key(k) {
                    return Err(SweepError::Spec(format!(
                        "{k} is both a grid axis and a random axis"
                    )));
                }
                let d: Draw = serde_json::from_value(v.clone())
                    .map_err(|e| SweepError::Spec(format!("random axis {k}: {e}")))?;
                draws.push((k, d));
            }
            draws.sort_by(|a, b| a.0.cmp(b.0));
            (r.draws, r.seed)
        }
        None => (1, 0),
    };
    let grid_points = axes
        .iter()
        .try_fold(1usize, |n, (_, v)| n.checked_mul(v.len()));
    let total = grid_points.and_then(|g| g.checked_mul(n_draws));
    let total = match total {
        Some(t) if t <= MAX_RUNS => t,
        _ => {
            return Err(SweepError::Spec(format!(
                "more than {MAX_RUNS} runs; split the sweep"
            )));
        }
    };
    // The draws, once: draw i is the same at every grid point.
    let mut drawn: Vec<Vec<(&str, Value)>> = Vec::with_capacity(n_draws);
    for i in 0..n_draws {
        let mut rng = ChaCha8Rng::seed_from_u64(draw_seed);
        rng.set_stream(i as u64);
        let mut values = Vec::with_capacity(draws.len());
        for (k, d) in &draws {
            values.push((*k, draw(&mut rng, k, d)?));
        }
        drawn.push(values);
    }
    let mut runs = Vec::with_capacity(total);
    let mut seen = std::collections::HashSet::with_capacity(total);
    let grid_points = grid_points.unwrap_or(1);
    for g in 0..grid_points {
        let mut rest = g;
        let mut point: Vec<(&str, Value)> = vec![("", Value::Null); axes.len()];
        for (slot, (k, v)) in point.iter_mut().zip(&axes).rev() {
            *slot = (k, v[rest % v.len()].clone());
            rest /= v.len();
        }
        for d in &drawn {
            let values: Vec<(&str, Value)> = point.iter().chain(d).cloned().collect();
            let params = with_values(&base, &values)?;
            let id = run_id(&params);
            if seen.insert(id.clone()) {
                runs.push(Run {
                    index: runs.len(),
                    id,
                    params,
                });
            }
        }
    }
    Ok(runs)
}

/// How a run ended (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// Completed and stable.
    Ok,
    /// Stopped early, non-finite, or outside the stability band.
    Unstable,
    /// Could not start, or panicked.
    Error,
}

impl Status {
    /// `ok`, `unstable` or `error`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Ok => "ok",
            Self::Unstable => "unstable",
            Self::Error => "error",
        }
    }
}

/// The outcome of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The run.
    pub run: Run,
    /// How it ended.
    pub status: Status,
    /// Why it is not `ok` (empty if it is).
    pub reason: String,
    /// Its metrics (`None` for an `error`).
    pub metrics: Option<Metrics>,
}

/// Why a run is unstable (module docs), or `None` if it is not.
fn unstable_reason(metrics: &Metrics, stopped: Option<Stop>) -> Option<String> {
    if let Some(s) = stopped {
        return Some(s.to_string());
    }
    if metrics.stable {
        let f = metrics.force_err_rms_1_5[3];
        // NaN: a run shorter than 1 s has no [1 s, T] window.
        return (f > FORCE_LOOP_BAND).then(|| {
            format!("force loop: limb 4's correction {f:.0} N RMS over [1 s, T], above {FORCE_LOOP_BAND} N (a limit cycle)")
        });
    }
    let finite = [metrics.joint_rms_0_5, metrics.joint_max_1_5]
        .iter()
        .flatten()
        .all(|e| e.is_finite());
    Some(if finite {
        format!(
            "joint error above {} m in the last second",
            crate::metrics::STABLE_BAND
        )
    } else {
        "non-finite joint error".into()
    })
}

/// Runs one run of a sweep; never panics and never fails (module docs).
#[must_use]
pub fn execute(run: &Run) -> Outcome {
    let attempt = std::panic::catch_unwind(AssertUnwindSafe(|| {
        let scenario = run.params.scenario().map_err(|e| e.to_string())?;
        run_scenario(&scenario)
    }));
    let (status, reason, metrics) = match attempt {
        Ok(Ok((m, stopped))) => match unstable_reason(&m, stopped) {
            None => (Status::Ok, String::new(), Some(m)),
            Some(why) => (Status::Unstable, why, Some(m)),
        },
        Ok(Err(e)) => (Status::Error, e, None),
        Err(p) => {
            let what = p
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            (Status::Error, format!("panic: {what}"), None)
        }
    };
    Outcome {
        run: run.clone(),
        status,
        reason,
        metrics,
    }
}

fn run_scenario(scenario: &Scenario) -> Result<(Metrics, Option<Stop>), String> {
    let r = run(scenario, |_| {}).map_err(|e| e.to_string())?;
    Ok((r.metrics, r.stopped))
}

/// A value of a CSV row or a Python dict.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    /// No value (`None`, or a metric that does not exist for this run).
    Empty,
    /// A flag.
    Bool(bool),
    /// A non-negative integer.
    UInt(u64),
    /// An integer.
    Int(i64),
    /// A float.
    Float(f64),
    /// A name or message.
    Text(String),
}

impl Cell {
    /// The cell of a JSON scalar (`null` is [`Cell::Empty`]); `None` for an
    /// array or object.
    fn from_json(v: &Value) -> Option<Self> {
        Some(match v {
            Value::Null => Self::Empty,
            Value::Bool(b) => Self::Bool(*b),
            Value::Number(n) => n
                .as_u64()
                .map(Self::UInt)
                .or_else(|| n.as_i64().map(Self::Int))
                .unwrap_or_else(|| Self::Float(n.as_f64().unwrap_or(f64::NAN))),
            Value::String(s) => Self::Text(s.clone()),
            Value::Array(_) | Value::Object(_) => return None,
        })
    }

    /// The CSV text: floats in Rust's shortest round-trip form (`{:?}`),
    /// so a CSV reader gets the same bits back.
    #[must_use]
    pub fn to_csv(&self) -> String {
        match self {
            Self::Empty => String::new(),
            Self::Bool(b) => b.to_string(),
            Self::UInt(x) => x.to_string(),
            Self::Int(x) => x.to_string(),
            Self::Float(x) => format!("{x:?}"),
            Self::Text(s) => s.clone(),
        }
    }
}

/// `(name, cell)` for every leaf of `shape` (module docs, "Columns"),
/// taking each cell from the same place in `value`: object fields by their
/// key, arrays as `name_1` … `name_N`. A `null` (or missing) part of
/// `value` gives an empty cell for every leaf of `shape` under it, so the
/// cells depend on the shape alone, never on which values are present.
///
/// # Errors
/// A part of `value` that does not fit `shape` (a field with no column, an
/// array of another length, an object where a scalar belongs), named.
fn flatten_like(
    name: &str,
    shape: &Value,
    value: &Value,
    out: &mut Vec<(String, Cell)>,
) -> Result<(), String> {
    match shape {
        Value::Object(fields) => {
            let given = match value {
                Value::Object(m) => Some(m),
                Value::Null => None,
                _ => return Err(format!("{name}: a value where fields belong")),
            };
            if let Some(extra) = given.and_then(|m| m.keys().find(|k| !fields.contains_key(*k))) {
                return Err(format!("{extra}: a value with no sweep column"));
            }
            for (k, s) in fields {
                let v = given.and_then(|m| m.get(k)).unwrap_or(&Value::Null);
                flatten_like(k, s, v, out)?;
            }
        }
        Value::Array(items) => {
            let given = match value {
                Value::Array(v) if v.len() == items.len() => Some(v),
                Value::Null => None,
                _ => return Err(format!("{name}: not {} values", items.len())),
            };
            for (i, s) in items.iter().enumerate() {
                let v = given.map_or(&Value::Null, |v| &v[i]);
                flatten_like(&format!("{name}_{}", i + 1), s, v, out)?;
            }
        }
        _ => {
            let cell = Cell::from_json(value).ok_or_else(|| format!("{name}: not a scalar"))?;
            out.push((name.to_owned(), cell));
        }
    }
    Ok(())
}

/// The metrics a sweep row has columns for: every field of [`Metrics`],
/// each optional one present (`joint_rms_3_5` per limb, `settling_time`),
/// values irrelevant. Written out field by field, so that a new field of
/// `Metrics` does not compile until it is placed here. A sweep runs the
/// paper trajectory, which has no machine-test [`Metrics::contour`]: it has
/// no columns, and a run that had one would be a row of status `error`
/// (its reason names the field).
fn metrics_shape() -> Metrics {
    Metrics {
        controller: String::new(),
        mode: String::new(),
        preset: String::new(),
        duration: 0.0,
        samples: 0,
        joint_rms_0_5: [0.0; 4],
        joint_rms_1_5: [0.0; 4],
        joint_max_1_5: [0.0; 4],
        joint_rms_3_5: Some([0.0; 4]),
        joint_rms_last_second: [0.0; 4],
        force_err_rms_1_5: [0.0; 4],
        peak_force: [0.0; 4],
        force_rms_1_5: [0.0; 4],
        preload_rms_1_5: 0.0,
        task_rms_1_5: [0.0; 3],
        tool_length: 0.0,
        tcp_rms_1_5: 0.0,
        tcp_max_1_5: 0.0,
        tool_axis_rms_1_5: 0.0,
        tool_axis_max_1_5: 0.0,
        saturated_samples: 0,
        distribution_infeasible_samples: 0,
        settling_time: Some(0.0),
        stable: false,
        contour: None,
    }
}

/// The one definition of a sweep row's columns (module docs, "Columns"):
/// the JSON shapes of the parameters and of the metrics, and the names
/// they give.
struct Layout {
    /// [`RunParams`]' fields (every one a scalar or `null`).
    params: Value,
    /// [`metrics_shape`].
    metrics: Value,
    /// `id`, `index`, `status`, `reason`, the parameters, the metrics.
    names: Vec<String>,
}

/// The fixed leading columns.
const HEAD: [&str; 4] = ["id", "index", "status", "reason"];

fn layout() -> &'static Layout {
    static LAYOUT: std::sync::LazyLock<Layout> = std::sync::LazyLock::new(|| {
        let json = |v: Result<Value, serde_json::Error>| v.unwrap_or(Value::Null);
        let params = json(serde_json::to_value(RunParams::default()));
        let metrics = json(serde_json::to_value(metrics_shape()));
        let mut names: Vec<String> = HEAD.map(String::from).into();
        for (shape, rename) in [(&params, false), (&metrics, true)] {
            let mut cells = Vec::new();
            // A shape flattened against itself always fits.
            let _ = flatten_like("", shape, shape, &mut cells);
            for (k, _) in cells {
                let clash = rename && names.contains(&k);
                names.push(if clash { format!("metric_{k}") } else { k });
            }
        }
        Layout {
            params,
            metrics,
            names,
        }
    });
    &LAYOUT
}

/// The columns of a sweep's rows (module docs, "Columns"): the same for
/// every run, whatever it measured.
#[must_use]
pub fn columns() -> Vec<String> {
    layout().names.clone()
}

impl Outcome {
    /// The row, in the order of [`columns`]. A run whose parameters or
    /// metrics do not fit the columns (which the suite shows cannot happen
    /// for the paper scenario) is a row of status `error` with empty
    /// metrics, the reason naming the misfit, so that the run is kept and
    /// can be repeated from its row.
    #[must_use]
    pub fn row(&self) -> Vec<Cell> {
        let l = layout();
        let mut cells = Vec::with_capacity(l.names.len());
        let fitted = to_json(&self.run.params)
            .and_then(|p| flatten_like("", &l.params, &p, &mut cells))
            .and_then(|()| match &self.metrics {
                Some(m) => to_json(m).and_then(|m| flatten_like("", &l.metrics, &m, &mut cells)),
                None => flatten_like("", &l.metrics, &Value::Null, &mut cells),
            });
        let (status, reason) = match fitted {
            Ok(()) => (self.status, self.reason.clone()),
            Err(misfit) => {
                cells.clear();
                // The parameters alone, then empty metrics: the shape
                // flattened against null always fits.
                let _ = to_json(&self.run.params)
                    .and_then(|p| flatten_like("", &l.params, &p, &mut cells));
                cells.resize(l.names.len() - HEAD.len(), (String::new(), Cell::Empty));
                (
                    Status::Error,
                    format!("outside the sweep columns: {misfit}"),
                )
            }
        };
        let mut row = vec![
            Cell::Text(self.run.id.clone()),
            Cell::UInt(self.run.index as u64),
            Cell::Text(status.name().into()),
            Cell::Text(reason),
        ];
        row.extend(cells.into_iter().map(|(_, c)| c));
        row
    }
}

fn to_json(v: &impl Serialize) -> Result<Value, String> {
    serde_json::to_value(v).map_err(|e| e.to_string())
}

/// Runs every run on a rayon pool of `threads` threads (`None`: all cores)
/// and returns the outcomes in the order of `runs`; `done` is called after
/// each run (from the worker thread).
///
/// # Errors
/// [`SweepError::Pool`] if the pool cannot be built.
pub fn execute_all(
    runs: &[Run],
    threads: Option<usize>,
    done: impl Fn(&Outcome) + Sync,
) -> Result<Vec<Outcome>, SweepError> {
    pool(threads)?.install(|| {
        Ok(runs
            .par_iter()
            .map(|r| {
                let o = execute(r);
                done(&o);
                o
            })
            .collect())
    })
}

fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool, SweepError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| SweepError::Pool(e.to_string()))
}

/// Options of [`run_to_csv`].
#[derive(Debug, Clone, Default)]
pub struct CsvOptions {
    /// Worker threads (`None`: all cores).
    pub threads: Option<usize>,
    /// Run at most this many of the missing runs (then stop; resume later).
    pub limit: Option<usize>,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// A run that finished but whose row could not be written (module docs,
/// "Output").
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unwritten {
    /// The run's id.
    pub id: String,
    /// Why the row was not written.
    pub message: String,
}

/// What [`run_to_csv`] did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Summary {
    /// Runs in the spec.
    pub total: usize,
    /// Runs found in the output already, skipped.
    pub skipped: usize,
    /// Runs `ok` in this call.
    pub ok: usize,
    /// Runs `unstable` in this call.
    pub unstable: usize,
    /// Runs `error` in this call.
    pub error: usize,
    /// Runs of this call whose rows could not be written (the sweep went
    /// on), in the order they finished.
    pub unwritten: Vec<Unwritten>,
}

impl Summary {
    /// Runs made in this call.
    #[must_use]
    pub const fn ran(&self) -> usize {
        self.ok + self.unstable + self.error
    }

    /// Counts one run of this status.
    pub const fn count(&mut self, status: Status) {
        match status {
            Status::Ok => self.ok += 1,
            Status::Unstable => self.unstable += 1,
            Status::Error => self.error += 1,
        }
    }
}

/// The ids already in `path` (a sweep CSV with `header`), after cutting a
/// partial last line (an interrupted write) so that appending stays valid.
fn existing_ids(
    path: &Path,
    header: &[String],
) -> Result<std::collections::HashSet<String>, SweepError> {
    let bad = |message: String| SweepError::Output {
        path: path.display().to_string(),
        message,
    };
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)?;
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes)?;
    if bytes.last().is_some_and(|b| *b != b'\n') {
        let keep = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
        bytes.truncate(keep);
        file.set_len(keep as u64)?;
        file.seek(std::io::SeekFrom::End(0))?;
    }
    let mut ids = std::collections::HashSet::new();
    if bytes.is_empty() {
        return Ok(ids);
    }
    let mut reader = csv::Reader::from_reader(bytes.as_slice());
    let found: Vec<String> = reader
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .map(String::from)
        .collect();
    if let Some(differs) = header_difference(&found, header) {
        return Err(bad(format!(
            "its header is not this version's sweep columns ({differs}); write to a new file"
        )));
    }
    for record in reader.records() {
        let record = record.map_err(|e| bad(e.to_string()))?;
        ids.insert(record.get(0).unwrap_or_default().to_owned());
    }
    Ok(ids)
}

/// Where the header `found` first differs from `header`: the column's
/// place and both names, or the count when one is a prefix of the other.
fn header_difference(found: &[String], header: &[String]) -> Option<String> {
    let at = found.iter().zip(header).position(|(f, h)| f != h);
    match at {
        Some(i) => Some(format!(
            "column {} is {:?} in the file, {:?} in this version",
            i + 1,
            found[i],
            header[i]
        )),
        None if found.len() != header.len() => Some(format!(
            "the file has {} columns, this version {}",
            found.len(),
            header.len()
        )),
        None => None,
    }
}

/// A sweep CSV opened for appending (module docs): created with its header,
/// or resumed after cutting a partial last line. The one writer of the
/// format, used by [`run_to_csv`] and by the Python package (whose Dask
/// runs come back one by one).
#[derive(Debug)]
pub struct CsvOutput {
    writer: csv::Writer<std::fs::File>,
    done: std::collections::HashSet<String>,
}

impl CsvOutput {
    /// Opens `path` (creating it with the header of [`columns`]).
    ///
    /// # Errors
    /// [`SweepError::Output`] for a file that is not a sweep CSV of this
    /// version; [`SweepError::Io`] otherwise.
    pub fn open(path: &Path) -> Result<Self, SweepError> {
        let header = columns();
        let done = if path.exists() {
            existing_ids(path, &header)?
        } else {
            std::collections::HashSet::new()
        };
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)?;
        let fresh = file.metadata()?.len() == 0;
        let mut writer = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(file);
        if fresh {
            writer
                .write_record(&header)
                .and_then(|()| writer.flush().map_err(csv::Error::from))
                .map_err(|e| std::io::Error::other(e.to_string()))?;
        }
        Ok(Self { writer, done })
    }

    /// Whether the file holds the run with this id.
    #[must_use]
    pub fn holds(&self, id: &str) -> bool {
        self.done.contains(id)
    }

    /// Appends the outcome's row and flushes it to the file.
    ///
    /// # Errors
    /// The I/O failure.
    pub fn append(&mut self, outcome: &Outcome) -> Result<(), SweepError> {
        self.append_row(&outcome.run.id, &outcome.row())
    }

    /// Appends the outcome's row and counts it in `summary`: its status, or,
    /// when the row cannot be written, the run's id and the failure in
    /// [`Summary::unwritten`], so that a sweep goes on past it.
    pub fn record(&mut self, outcome: &Outcome, summary: &mut Summary) {
        summary.count(outcome.status);
        if let Err(e) = self.append(outcome) {
            summary.unwritten.push(Unwritten {
                id: outcome.run.id.clone(),
                message: e.to_string(),
            });
        }
    }

    /// Appends a row (in the order of [`columns`]) of the run `id` and
    /// flushes it to the file.
    ///
    /// # Errors
    /// [`SweepError::Output`] if the row has the wrong number of cells; the
    /// I/O failure.
    pub fn append_row(&mut self, id: &str, row: &[Cell]) -> Result<(), SweepError> {
        let width = columns().len();
        if row.len() != width {
            return Err(SweepError::Output {
                path: "sweep CSV".into(),
                message: format!("a row of {} cells, the columns are {width}", row.len()),
            });
        }
        let cells: Vec<String> = row.iter().map(Cell::to_csv).collect();
        self.writer
            .write_record(&cells)
            .and_then(|()| self.writer.flush().map_err(csv::Error::from))
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        self.done.insert(id.to_owned());
        Ok(())
    }
}

/// Runs the missing runs of `spec` into the CSV at `path` (module docs):
/// creates it with its header, or resumes it, skipping the runs it holds;
/// each row is flushed as its run finishes, so an interrupted sweep keeps
/// every finished run.
///
/// # Errors
/// [`SweepError`] for a bad spec, an output that is not a sweep CSV of this
/// version, or an I/O failure. Failed runs are rows, not errors.
pub fn run_to_csv(
    spec: &SweepSpec,
    path: &Path,
    options: &CsvOptions,
) -> Result<Summary, SweepError> {
    let runs = expand(spec)?;
    let output = CsvOutput::open(path)?;
    let mut todo: Vec<Run> = runs
        .iter()
        .filter(|r| !output.holds(&r.id))
        .cloned()
        .collect();
    let skipped = runs.len() - todo.len();
    if let Some(limit) = options.limit {
        todo.truncate(limit);
    }
    let bar = if options.progress {
        indicatif::ProgressBar::new(todo.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs ({per_sec}, {elapsed}, eta {eta}) {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let state = Mutex::new((output, Summary::default()));
    execute_all(&todo, options.threads, |o| {
        let mut guard = state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let (out, summary) = &mut *guard;
        out.record(o, summary);
        bar.set_message(format!(
            "{} unstable, {} error, {} unwritten",
            summary.unstable,
            summary.error,
            summary.unwritten.len()
        ));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let (_, summary) = state
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    Ok(Summary {
        total: runs.len(),
        skipped,
        ..summary
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use pm_core::Params;
    use pm_core::control::bp_network::Amplification;
    use pm_core::control::gains::joint_space_design;
    use pm_core::control::hybrid::PositionLaw;

    fn spec(text: &str) -> SweepSpec {
        SweepSpec::from_toml(text).unwrap()
    }

    #[test]
    fn names_agree_with_the_scenario() {
        for (c, k) in [
            (Controller::Bpnn, ControllerKind::BpNetwork),
            (Controller::Pid, ControllerKind::Pid),
            (Controller::Adaptive, ControllerKind::Adaptive),
        ] {
            assert_eq!(serde_json::to_value(c).unwrap(), k.name());
        }
        for (p, k) in [
            (PresetName::Ideal, Preset::Ideal),
            (PresetName::Realistic, Preset::Realistic),
        ] {
            assert_eq!(serde_json::to_value(p).unwrap(), k.name());
        }
        for (m, k) in [
            (Mode::WrenchConsistent, HybridMode::WrenchConsistent),
            (Mode::PaperSelection, HybridMode::PaperSelection),
        ] {
            assert_eq!(
                serde_json::to_value(m).unwrap(),
                crate::scenario::mode_name(k)
            );
        }
    }

    #[test]
    fn the_default_run_is_the_paper_scenario() {
        let s = RunParams::default().scenario().unwrap();
        let p = paper_scenario(
            ControllerKind::BpNetwork,
            HybridMode::WrenchConsistent,
            Preset::Ideal,
            GainSet::Default,
            Params::paper(),
            1,
        )
        .unwrap();
        assert_eq!(s, p);
    }

    #[test]
    fn bandwidth_redesigns_both_controllers() {
        // The default bandwidth changes nothing; another one matches the
        // design called directly (PID) or scales the networks' gains by the
        // triple pole's powers of ω (k_p ∝ ω², k_i ∝ ω³, k_d ∝ ω).
        let at = |c: Controller, w: Option<f64>| {
            RunParams {
                controller: c,
                bandwidth: w,
                ..RunParams::default()
            }
            .scenario()
            .unwrap()
        };
        assert_eq!(
            at(Controller::Bpnn, Some(80.0)).controller,
            at(Controller::Bpnn, None).controller
        );
        let pid = at(Controller::Pid, Some(60.0));
        let PositionLaw::JointPid(p) = pid.controller.position else {
            panic!("pid")
        };
        assert_eq!(p.gains, joint_space_design(&Params::paper(), 60.0).unwrap());
        let (PositionLaw::BpNetwork(hi), PositionLaw::BpNetwork(lo)) = (
            at(Controller::Bpnn, Some(160.0)).controller.position,
            at(Controller::Bpnn, None).controller.position,
        ) else {
            panic!("bpnn")
        };
        for (h, l) in hi.iter().zip(&lo) {
            let (
                Amplification::PerTerm {
                    k_p: p1,
                    k_i: i1,
                    k_d: d1,
                },
                Amplification::PerTerm {
                    k_p: p0,
                    k_i: i0,
                    k_d: d0,
                },
            ) = (h.amplification, l.amplification)
            else {
                panic!("per term")
            };
            assert!((p1 / p0 - 4.0).abs() < 1e-12);
            assert!((i1 / i0 - 8.0).abs() < 1e-12);
            assert!((d1 / d0 - 2.0).abs() < 1e-12);
        }
        let paper = RunParams {
            gains: Gains::Paper,
            bandwidth: Some(40.0),
            ..RunParams::default()
        };
        assert_eq!(
            paper.scenario().unwrap_err(),
            BuildError::Setup(SetupError::BandwidthWithPaperGains)
        );
    }

    #[test]
    fn expansion_is_the_product_in_axis_order_with_common_draws() {
        let s = spec(
            r#"
            [base]
            duration = 0.1
            [grid]
            payload = [1.0, 1.2]
            controller = ["bpnn", "pid", "bpnn"]
            [random]
            draws = 3
            seed = 9
            [random.axes]
            coulomb = { uniform = [10.0, 20.0] }
            seed = { integers = [0, 1000] }
            "#,
        );
        let runs = expand(&s).unwrap();
        // 2 payloads × 2 distinct controllers × 3 draws (the repeated
        // "bpnn" is the same run and is dropped).
        assert_eq!(runs.len(), 12);
        assert!(runs.iter().enumerate().all(|(i, r)| r.index == i));
        assert!(runs.iter().all(|r| r.params.duration == 0.1));
        // Axes alphabetical (controller, payload), last fastest, draws innermost.
        assert_eq!(runs[0].params.controller, Controller::Bpnn);
        assert_eq!(runs[3].params.payload, 1.2);
        assert_eq!(runs[6].params.controller, Controller::Pid);
        // Draw i is the same at every grid point and inside its range.
        for r in &runs {
            let same = &runs[r.index % 3];
            assert_eq!(r.params.coulomb, same.params.coulomb);
            assert_eq!(r.params.seed, same.params.seed);
            let c = r.params.coulomb.unwrap();
            assert!((10.0..20.0).contains(&c) && r.params.seed <= 1000);
        }
        assert_ne!(runs[0].params.coulomb, runs[1].params.coulomb);
        // A draw does not depend on the number of draws.
        let mut more = s.clone();
        more.random.as_mut().unwrap().draws = 5;
        assert_eq!(expand(&more).unwrap()[..3], runs[..3]);
        // Ids are distinct and a function of the parameters alone.
        let ids: std::collections::HashSet<_> = runs.iter().map(|r| &r.id).collect();
        assert_eq!(ids.len(), runs.len());
        assert_eq!(run_id(&runs[4].params.clone()), runs[4].id);
    }

    #[test]
    fn bad_specs_are_typed_errors() {
        for (text, what) in [
            ("[grid]\npayloadd = [1.0]", "payloadd"),
            ("[grid]\npayload = []", "payload"),
            ("[grid]\npayload = 1.0", "payload"),
            ("[grid]\ncontroller = [\"lqr\"]", "lqr"),
            ("[base]\nduration = \"long\"", "duration"),
            (
                "[grid]\nseed = [1]\n[random]\ndraws = 1\n[random.axes]\nseed = { integers = [0, 1] }",
                "seed",
            ),
            (
                "[random]\ndraws = 1\n[random.axes]\npayload = { uniform = [2.0, 1.0] }",
                "payload",
            ),
            (
                "[random]\ndraws = 1\n[random.axes]\npayload = { beta = [2.0, 1.0] }",
                "payload",
            ),
            (
                "[grid]\na = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\nb = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n[random]\ndraws = 1000000",
                "runs",
            ),
            ("[sweep]\nx = 1", "sweep"),
        ] {
            let e = SweepSpec::from_toml(text).and_then(|s| expand(&s));
            match e {
                Err(SweepError::Spec(m)) => assert!(m.contains(what), "{text}: {m}"),
                other => panic!("{text}: {other:?}"),
            }
        }
    }

    #[test]
    fn failed_and_unstable_runs_are_outcomes_not_crashes() {
        let runs = expand(&spec(
            r#"
            [base]
            duration = 0.2
            [grid]
            gains = ["default", "paper"]
            drive_lag = [0.0, -1.0]
            "#,
        ))
        .unwrap();
        let out = execute_all(&runs, Some(2), |_| {}).unwrap();
        let by = |g: Gains, lag: f64| {
            out.iter()
                .find(|o| o.run.params.gains == g && o.run.params.drive_lag == Some(lag))
                .unwrap()
        };
        assert_eq!(by(Gains::Default, 0.0).status, Status::Ok);
        // The paper's gains leave the stroke within 0.19 s (docs/simulator.md).
        let paper = by(Gains::Paper, 0.0);
        assert_eq!(paper.status, Status::Unstable, "{}", paper.reason);
        assert!(
            paper.reason.starts_with("stopped at t = "),
            "{}",
            paper.reason
        );
        assert!(!paper.metrics.as_ref().unwrap().stable);
        let bad = by(Gains::Default, -1.0);
        assert_eq!(bad.status, Status::Error);
        assert!(bad.reason.contains("drive.time_constant"), "{}", bad.reason);
        assert!(bad.metrics.is_none());
        assert_eq!(bad.row().len(), columns().len());
        assert_eq!(out[0].row().len(), columns().len());
    }

    fn rows(path: &Path) -> Vec<Vec<String>> {
        let mut r = csv::Reader::from_path(path).unwrap();
        let mut rows: Vec<Vec<String>> = r
            .records()
            .map(|x| x.unwrap().iter().map(String::from).collect())
            .collect();
        rows.sort();
        rows
    }

    #[test]
    fn resume_runs_only_what_is_missing_and_matches_an_uninterrupted_sweep() {
        let dir = tempfile::tempdir().unwrap();
        // Crosses the stability boundary: the paper's gains diverge.
        let s = spec(
            r#"
            [base]
            duration = 0.2
            [grid]
            gains = ["default", "paper"]
            controller = ["bpnn", "pid"]
            [random]
            draws = 2
            [random.axes]
            seed = { integers = [0, 99] }
            "#,
        );
        let whole = dir.path().join("whole.csv");
        let full = run_to_csv(
            &s,
            &whole,
            &CsvOptions {
                threads: Some(1),
                ..CsvOptions::default()
            },
        )
        .unwrap();
        assert_eq!((full.total, full.skipped, full.ran()), (8, 0, 8));
        assert_eq!((full.ok, full.unstable, full.error), (4, 4, 0));

        let part = dir.path().join("part.csv");
        let first = run_to_csv(
            &s,
            &part,
            &CsvOptions {
                threads: Some(2),
                limit: Some(3),
                progress: false,
            },
        )
        .unwrap();
        assert_eq!((first.skipped, first.ran()), (0, 3));
        // An interrupted write leaves a partial last line.
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&part)
            .unwrap();
        std::io::Write::write_all(&mut f, b"0123456789abcdef,4,o").unwrap();
        drop(f);
        let second = run_to_csv(
            &s,
            &part,
            &CsvOptions {
                threads: Some(2),
                ..CsvOptions::default()
            },
        )
        .unwrap();
        assert_eq!((second.skipped, second.ran()), (3, 5));
        let third = run_to_csv(&s, &part, &CsvOptions::default()).unwrap();
        assert_eq!((third.skipped, third.ran()), (8, 0));
        // Same rows, bit for bit (floats in round-trip form), on 1 or 2
        // threads, in one go or resumed.
        let (a, b) = (rows(&whole), rows(&part));
        assert_eq!(a.len(), 8);
        assert_eq!(a, b);
        let ids: std::collections::HashSet<_> =
            expand(&s).unwrap().into_iter().map(|r| r.id).collect();
        assert_eq!(ids, b.iter().map(|r| r[0].clone()).collect());
        let status = columns().iter().position(|c| c == "status").unwrap();
        let reason = columns().iter().position(|c| c == "reason").unwrap();
        for r in &b {
            assert_eq!(r[status] == "unstable", r.contains(&"paper".to_string()));
            assert_eq!(r[reason].is_empty(), r[status] == "ok");
        }
    }

    #[test]
    fn a_foreign_or_malformed_output_is_refused_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let s = spec("[base]\nduration = 0.01");
        for (name, text) in [
            ("foreign.csv", "a,b,c\n1,2,3\n"),
            ("short.csv", &format!("{}\nx,1\n", columns().join(","))),
        ] {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            let e = run_to_csv(&s, &p, &CsvOptions::default()).unwrap_err();
            assert!(matches!(e, SweepError::Output { .. }), "{e}");
            assert_eq!(std::fs::read_to_string(&p).unwrap(), text);
        }
    }

    #[test]
    fn the_force_loops_boundary_is_found() {
        // Ideal drives, one-sample force sensing: the loop's pole is at
        // −K_v (pm_core::control::force), stable iff |K_v| < 1.
        let runs = expand(&spec(
            "[base]\nduration = 1.5\n[grid]\nkv = [0.5, 0.9, 1.1, 2.0]",
        ))
        .unwrap();
        let out = execute_all(&runs, None, |_| {}).unwrap();
        let status: Vec<Status> = out.iter().map(|o| o.status).collect();
        assert_eq!(
            status,
            [Status::Ok, Status::Ok, Status::Unstable, Status::Unstable]
        );
        assert!(out[2].reason.starts_with("force loop"), "{}", out[2].reason);
    }

    #[test]
    fn columns_are_params_then_metrics_without_clashes() {
        let c = columns();
        let unique: std::collections::HashSet<_> = c.iter().collect();
        assert_eq!(unique.len(), c.len());
        for name in [
            "id",
            "status",
            "payload",
            "bandwidth",
            "joint_rms_1_5_4",
            "task_rms_1_5_3",
            "stable",
            "metric_duration",
        ] {
            assert!(c.iter().any(|x| x == name), "{name} in {c:?}");
        }
        // Every optional metric has its cells: 4 for joint_rms_3_5.
        for name in ["joint_rms_3_5_1", "joint_rms_3_5_4", "settling_time"] {
            assert!(c.iter().any(|x| x == name), "{name} in {c:?}");
        }
        assert!(!c.iter().any(|x| x == "joint_rms_3_5" || x == "contour"));
    }

    #[test]
    fn the_metrics_shape_has_every_optional_metric_present() {
        // A `null` in the shape would be one column where a value has
        // several: the defect of a shape taken from a run's values.
        let shape = serde_json::to_value(metrics_shape()).unwrap();
        let mut cells = Vec::new();
        flatten_like("", &shape, &shape, &mut cells).unwrap();
        let empty: Vec<&String> = cells
            .iter()
            .filter(|(_, c)| *c == Cell::Empty)
            .map(|(k, _)| k)
            .collect();
        assert!(empty.is_empty(), "{empty:?}");
        assert_eq!(cells.len() + HEAD.len() + params_width(), columns().len());
    }

    fn params_width() -> usize {
        serde_json::to_value(RunParams::default())
            .unwrap()
            .as_object()
            .unwrap()
            .len()
    }

    fn outcome(metrics: Option<Metrics>) -> Outcome {
        Outcome {
            run: Run {
                id: "0123456789abcdef".into(),
                index: 7,
                params: RunParams {
                    bandwidth: Some(50.0),
                    ..RunParams::default()
                },
            },
            status: Status::Ok,
            reason: String::new(),
            metrics,
        }
    }

    #[test]
    fn a_row_has_the_same_cells_whatever_the_run_measured() {
        let at = |name: &str, row: &[Cell]| {
            row[columns().iter().position(|c| c == name).unwrap()].clone()
        };
        let mut m = metrics_shape();
        m.joint_rms_3_5 = None;
        m.settling_time = None;
        m.joint_rms_0_5 = [1.0, 2.0, 3.0, f64::NAN];
        let short = outcome(Some(m.clone())).row();
        m.joint_rms_3_5 = Some([4.0, 5.0, 6.0, 7.0]);
        m.settling_time = Some(0.25);
        let long = outcome(Some(m)).row();
        let none = outcome(None).row();
        for row in [&short, &long, &none] {
            assert_eq!(row.len(), columns().len());
        }
        assert_eq!(at("joint_rms_3_5_1", &short), Cell::Empty);
        assert_eq!(at("joint_rms_3_5_4", &short), Cell::Empty);
        assert_eq!(at("settling_time", &short), Cell::Empty);
        assert_eq!(at("joint_rms_3_5_1", &long), Cell::Float(4.0));
        assert_eq!(at("joint_rms_3_5_4", &long), Cell::Float(7.0));
        assert_eq!(at("settling_time", &long), Cell::Float(0.25));
        // The cells after the optional ones are not shifted.
        assert_eq!(at("joint_rms_0_5_3", &long), Cell::Float(3.0));
        assert_eq!(at("joint_rms_0_5_4", &long), Cell::Empty); // non-finite
        assert_eq!(at("stable", &long), Cell::Bool(false));
        assert_eq!(at("bandwidth", &none), Cell::Float(50.0));
        assert_eq!(at("kv", &none), Cell::Empty);
        assert_eq!(at("stable", &none), Cell::Empty);
        assert_eq!(at("status", &long), Cell::Text("ok".into()));
    }

    #[test]
    fn metrics_outside_the_columns_make_an_error_row_that_keeps_the_run() {
        let mut m = metrics_shape();
        m.contour = Some(crate::metrics::ContourReport::new(
            "circle",
            "ccw",
            crate::metrics::RevolutionWindow {
                start: 0.0,
                end: 1.0,
                revolutions: 1,
            },
            &[],
        ));
        let row = outcome(Some(m)).row();
        let c = columns();
        let at = |name: &str| row[c.iter().position(|x| x == name).unwrap()].clone();
        assert_eq!(row.len(), c.len());
        assert_eq!(at("status"), Cell::Text("error".into()));
        let Cell::Text(reason) = at("reason") else {
            panic!("reason")
        };
        assert!(reason.contains("contour"), "{reason}");
        assert_eq!(at("bandwidth"), Cell::Float(50.0));
        assert_eq!(at("id"), Cell::Text("0123456789abcdef".into()));
        assert_eq!(at("stable"), Cell::Empty);
    }

    #[test]
    fn a_header_of_another_version_is_refused_naming_the_first_difference() {
        let dir = tempfile::tempdir().unwrap();
        let s = spec("[base]\nduration = 0.01");
        let mut renamed = columns();
        renamed[10] = "old_name".into();
        let mut shorter = columns();
        shorter.pop();
        for (header, what) in [
            (
                renamed,
                format!("column 11 is \"old_name\" in the file, {:?}", columns()[10]),
            ),
            (
                shorter,
                format!("the file has {} columns", columns().len() - 1),
            ),
        ] {
            let p = dir.path().join("old.csv");
            let text = format!("{}\n", header.join(","));
            std::fs::write(&p, &text).unwrap();
            let e = run_to_csv(&s, &p, &CsvOptions::default()).unwrap_err();
            assert!(e.to_string().contains(&what), "{e}");
            assert_eq!(std::fs::read_to_string(&p).unwrap(), text);
        }
    }

    #[test]
    fn a_row_that_cannot_be_written_is_reported_and_the_sweep_goes_on() {
        // /dev/full accepts the open and fails every write (ENOSPC).
        let full = Path::new("/dev/full");
        let s = spec("[base]\nduration = 0.01\n[grid]\nseed = [1, 2, 3]");
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("o.csv");
        let mut output = CsvOutput::open(&p).unwrap();
        // Swap the file for /dev/full under the writer: every row fails.
        output.writer = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(std::fs::OpenOptions::new().write(true).open(full).unwrap());
        let runs = expand(&s).unwrap();
        let mut summary = Summary::default();
        for o in execute_all(&runs, Some(1), |_| {}).unwrap() {
            output.record(&o, &mut summary);
        }
        assert_eq!(summary.ok, 3);
        let ids: Vec<&str> = summary.unwritten.iter().map(|u| u.id.as_str()).collect();
        let want: Vec<&str> = runs.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(ids, want);
        assert!(!output.holds(&runs[0].id));
    }
}
