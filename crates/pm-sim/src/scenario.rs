//! The paper's simulation (§6): trajectory eq 44, parameters eq 43, 5 s at
//! 1 ms, either controller, either hybrid mode, on the `ideal` or the
//! `realistic` plant.
//!
//! ## Presets
//! * **ideal** — the paper's Simulink model: ideal drives (the command is the
//!   force), no friction, exact sensors, exact parameters in the controller,
//!   no computation delay, Bogacki–Shampine 3 at 1 ms (ode3). The drive
//!   limit is 2000 N, the controller's saturation.
//! * **realistic** — values a machine-tool lab would measure, each a round
//!   figure of its class:
//!   drive force loop `T_a = 2 ms` (a servo drive's current loop closes in
//!   well under 1 ms; the screw and coupling compliance make the force at
//!   the limb lag by a few ms); viscous friction 40 N·s/m and Coulomb 15 N
//!   per limb (a preloaded ball screw and the passive joints), smoothed over
//!   1 mm/s; a 1 µm linear-scale encoder; 0.1 mm/s rate noise (a drive's
//!   velocity estimate); a 2 kN load cell with 1 N noise and 2 N offset
//!   (0.05 % and 0.1 % of range); vision noise 0.1 mrad and 20 µm; a
//!   one-sample computation delay; integration by Bogacki–Shampine 3 with
//!   four substeps (the drive lag makes the right-hand side stiffer).
//!
//! ## The controller on each preset
//! On **ideal** the controller is the paper's (no compensation: its drives
//! are ideal and it knows no friction). On **realistic** the default
//! controller is configured for the machine ([`Compensations::ALL`]): it
//! knows the drives as a datasheet gives them ([`Preset::drive_model`]:
//! the 2 ms force loop and the one-sample delay), leads its feed-forward
//! through them, predicts one delay ahead and runs the disturbance
//! observer; its friction feed-forward uses the friction of its own params
//! file ([`configure_compensation`]; none without one). `--compensate none`
//! (CLI) or [`Compensations::NONE`] gives the paper's controller there too;
//! the paper's gain set ([`GainSet::Paper`]) never compensates.
//!
//! ## Delay and hold
//! The command computed from the measurement at `t_k` is held over
//! `[t_k, t_k + T_s)` (zero-order hold), or with the computation delay over
//! `[t_{k+1}, t_{k+2})`; before the first command the drives hold the
//! static forces of the initial pose.

use crate::identification::LimbFrictions;
use crate::integrators::FixedStep;
use crate::lead_in::{Entry, LeadIn, LeadInError};
use crate::metrics::{Metrics, compute_metrics};
use crate::plant::sampled::SampledPlant;
use crate::plant::{
    DriveConfig, FrictionConfig, Integration, PlantConfig, PlantError, SensorConfig,
};
use core::num::NonZeroUsize;
use pm_core::control::ControlError;
use pm_core::control::drive::DriveModel;
use pm_core::control::hybrid::{Fault, HybridConfig, HybridController, HybridMode};
use pm_core::distribution::minimum_norm;
use pm_core::dynamics::{Model, Wrench, body_jacobians, generalized_gravity};
use pm_core::friction::LimbFriction;
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::tool::Tool;
use pm_core::trajectory::{Reference, paper_trajectory};
use pm_core::{JointVector, Params, Real, TaskVector};

/// Plant preset (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Preset {
    /// The paper's idealised simulation.
    Ideal,
    /// Drive lag, friction, sensor noise, computation delay.
    Realistic,
}

/// The realistic preset's drive force-loop time constant `T_a` (s).
pub const REALISTIC_DRIVE_LAG: Real = 2e-3;

impl Preset {
    /// `"ideal"` or `"realistic"`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Ideal => "ideal",
            Self::Realistic => "realistic",
        }
    }

    /// Whether the preset has the one-sample computation delay.
    #[must_use]
    pub const fn delay(self) -> bool {
        matches!(self, Self::Realistic)
    }

    /// The drives as a controller configured for this preset knows them
    /// (its datasheet: force-loop lag and computation delay).
    #[must_use]
    pub const fn drive_model(self) -> DriveModel {
        match self {
            Self::Ideal => DriveModel::IDEAL,
            Self::Realistic => DriveModel {
                time_constant: REALISTIC_DRIVE_LAG,
                delay: 1,
            },
        }
    }
}

/// Which of the controller's compensations of the machine are on
/// (pm-core `control::{friction, drive, observer}`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[expect(
    clippy::struct_excessive_bools,
    reason = "four independent switches, named as the CLI names them"
)]
pub struct Compensations {
    /// Friction feed-forward from the controller's own friction table.
    pub friction: bool,
    /// The drive-lag lead on the feed-forward.
    pub lag: bool,
    /// The prediction one computation delay ahead.
    pub delay: bool,
    /// The disturbance observer.
    pub observer: bool,
}

impl Compensations {
    /// Every compensation.
    pub const ALL: Self = Self {
        friction: true,
        lag: true,
        delay: true,
        observer: true,
    };
    /// None: the paper's controller.
    pub const NONE: Self = Self {
        friction: false,
        lag: false,
        delay: false,
        observer: false,
    };
    /// The names, in the order of [`Self::parse`]'s list.
    pub const NAMES: [&'static str; 4] = ["friction", "lag", "delay", "observer"];

    /// The preset's default (module docs): all on realistic, none on ideal.
    #[must_use]
    pub const fn default_for(preset: Preset) -> Self {
        match preset {
            Preset::Ideal => Self::NONE,
            Preset::Realistic => Self::ALL,
        }
    }

    fn flags(self) -> [bool; 4] {
        [self.friction, self.lag, self.delay, self.observer]
    }

    /// Parses `all`, `none`, or a comma-separated list of [`Self::NAMES`]
    /// (`friction,observer`), each at most once.
    ///
    /// # Errors
    /// A message naming the unknown or repeated entry.
    pub fn parse(text: &str) -> Result<Self, String> {
        match text.trim() {
            "all" => return Ok(Self::ALL),
            "none" => return Ok(Self::NONE),
            _ => {}
        }
        let mut flags = [false; 4];
        for part in text.split(',').map(str::trim) {
            let i = Self::NAMES.iter().position(|n| *n == part).ok_or_else(|| {
                format!(
                    "unknown compensation `{part}` (all, none, or a list of {})",
                    Self::NAMES.join(", ")
                )
            })?;
            if flags[i] {
                return Err(format!("compensation `{part}` named twice"));
            }
            flags[i] = true;
        }
        let [friction, lag, delay, observer] = flags;
        Ok(Self {
            friction,
            lag,
            delay,
            observer,
        })
    }

    /// `all`, `none`, or the list [`Self::parse`] reads back.
    #[must_use]
    pub fn name(self) -> String {
        match self.flags() {
            [true, true, true, true] => "all".into(),
            [false, false, false, false] => "none".into(),
            flags => Self::NAMES
                .iter()
                .zip(flags)
                .filter(|(_, on)| *on)
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(","),
        }
    }
}

/// `config` with exactly the compensations `set` for drives `drive` and the
/// controller's own friction table `friction` (a params file's; `None`: the
/// controller knows no friction, so no friction feed-forward whatever
/// `set` says): pm-core's `HybridConfig::compensated` (which also decides
/// that the observer runs in the `WrenchConsistent` mode only) with the
/// compensations not in `set` switched off. Every compensation field is
/// set, so applying it again replaces the earlier choice; an observer
/// already configured keeps its settings.
#[must_use]
pub fn configure_compensation(
    config: HybridConfig,
    drive: DriveModel,
    friction: Option<&LimbFrictions>,
    set: Compensations,
) -> HybridConfig {
    let all = config.compensated(drive, friction.copied());
    HybridConfig {
        friction: all.friction.filter(|_| set.friction),
        lag_compensation: set.lag,
        delay_compensation: set.delay,
        observer: all.observer.filter(|_| set.observer),
        ..all
    }
}

/// Which controller runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    /// The paper's proposal: BP-network PID in task space.
    BpNetwork,
    /// The conventional baseline: joint PID.
    Pid,
    /// The adaptive law (pm-core `control::adaptive`).
    Adaptive,
}

impl ControllerKind {
    /// `"bpnn"`, `"pid"` or `"adaptive"`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::BpNetwork => "bpnn",
            Self::Pid => "pid",
            Self::Adaptive => "adaptive",
        }
    }
}

/// Which gain set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GainSet {
    /// The documented defaults (pm-core `control::gains`, `control::force`).
    Default,
    /// The paper's numbers (eq 45, §6), as printed.
    Paper,
}

/// One run's complete description.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scenario {
    /// Run length (s).
    pub duration: Real,
    /// The controller, with its own parameter copy and sample time.
    pub controller: HybridConfig,
    /// The plant.
    pub plant: PlantConfig,
    /// One-sample computation delay.
    pub delay: bool,
    /// Start at rest at this pose instead of at the entry's first pose
    /// (the lead-in's, or `X_d(0)`).
    pub initial: Option<TaskVector>,
    /// How the run enters its reference: through a jerk-limited lead-in
    /// from rest before `t = 0` (the default), or as the paper does
    /// ([`crate::lead_in`]).
    pub entry: Entry,
    /// Take `τ_d` from the clarabel QP instead of the controller's own
    /// distribution.
    pub qp: Option<crate::optimal::QpDistributor>,
    /// Labels for the metrics.
    pub labels: Labels,
    /// The tool whose tip the metrics and the recording follow (SPEC §7).
    pub tool: Tool,
}

/// Names that identify a run in its metrics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Labels {
    /// Controller name.
    pub controller: &'static str,
    /// Hybrid mode name.
    pub mode: &'static str,
    /// Preset name.
    pub preset: &'static str,
}

/// `"wrench-consistent"` or `"paper-selection"`.
#[must_use]
pub const fn mode_name(mode: HybridMode) -> &'static str {
    match mode {
        HybridMode::WrenchConsistent => "wrench-consistent",
        HybridMode::PaperSelection => "paper-selection",
    }
}

/// The plant of a preset with parameters `params`.
#[must_use]
pub fn plant_preset(preset: Preset, params: Params, seed: u64) -> PlantConfig {
    match preset {
        Preset::Ideal => PlantConfig {
            params,
            drive: DriveConfig {
                time_constant: 0.0,
                force_limit: 2000.0,
            },
            friction: FrictionConfig {
                viscous: 0.0,
                coulomb: 0.0,
                smoothing_velocity: 1e-3,
                stribeck: None,
                drift: None,
            },
            sensors: SensorConfig {
                encoder_resolution: 0.0,
                rate_noise: 0.0,
                force_noise: 0.0,
                force_offset: 0.0,
                vision_angle_noise: 0.0,
                vision_height_noise: 0.0,
                seed,
            },
            cutting: None,
            integration: Integration::Fixed {
                method: FixedStep::BogackiShampine3,
                substeps: NonZeroUsize::MIN,
            },
            payload_step: None,
        },
        Preset::Realistic => PlantConfig {
            params,
            drive: DriveConfig {
                time_constant: REALISTIC_DRIVE_LAG,
                force_limit: 2000.0,
            },
            friction: FrictionConfig {
                viscous: 40.0,
                coulomb: 15.0,
                smoothing_velocity: 1e-3,
                stribeck: None,
                drift: None,
            },
            sensors: SensorConfig {
                encoder_resolution: 1e-6,
                rate_noise: 1e-4,
                force_noise: 1.0,
                force_offset: 2.0,
                vision_angle_noise: 1e-4,
                vision_height_noise: 2e-5,
                seed,
            },
            cutting: None,
            integration: Integration::Fixed {
                method: FixedStep::BogackiShampine3,
                substeps: NonZeroUsize::new(4).unwrap_or(NonZeroUsize::MIN),
            },
            payload_step: None,
        },
    }
}

/// The paper's scenario (module docs) for a controller, mode, preset and
/// gain set; the controller knows the paper's parameters, the plant has
/// `plant_params` (pass `Params::paper()` for no payload error).
///
/// # Errors
/// [`SimError::Config`] if the default gain design fails for the parameters.
pub fn paper_scenario(
    kind: ControllerKind,
    mode: HybridMode,
    preset: Preset,
    gains: GainSet,
    plant_params: Params,
    seed: u64,
) -> Result<Scenario, SimError> {
    let params = Params::paper();
    let mut base = match (kind, gains) {
        (ControllerKind::BpNetwork, GainSet::Default) => {
            HybridConfig::proposed(params).map_err(SimError::Config)?
        }
        (ControllerKind::Pid, GainSet::Default) => {
            HybridConfig::conventional(params).map_err(SimError::Config)?
        }
        (ControllerKind::BpNetwork, GainSet::Paper) => HybridConfig::paper_proposed(params),
        (ControllerKind::Pid, GainSet::Paper) => HybridConfig::paper_conventional(params),
        // The paper's parameters know no friction: the law starts from none.
        (ControllerKind::Adaptive, GainSet::Default) => {
            HybridConfig::adaptive(params, &[LimbFriction::default(); 4])
                .map_err(SimError::Config)?
        }
        // The paper has no adaptive law, so no gains of its own for it.
        (ControllerKind::Adaptive, GainSet::Paper) => {
            return Err(SimError::Config(ControlError::InvalidConfig {
                name: "gains",
            }));
        }
    };
    base.mode = mode;
    if gains == GainSet::Default {
        base = configure_compensation(
            base,
            preset.drive_model(),
            None,
            Compensations::default_for(preset),
        );
    }
    Ok(Scenario {
        duration: 5.0,
        controller: base,
        plant: plant_preset(preset, plant_params, seed),
        delay: preset.delay(),
        initial: None,
        entry: Entry::default(),
        qp: None,
        labels: Labels {
            controller: kind.name(),
            mode: mode_name(mode),
            preset: preset.name(),
        },
        tool: Tool::default(),
    })
}

/// Why a run could not start (a run that goes unstable still returns a
/// result, with `stable = false`).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The controller configuration is invalid.
    #[error("controller configuration: {0}")]
    Config(pm_core::control::ControlError),
    /// The plant configuration or initial state is invalid.
    #[error("plant: {0}")]
    Plant(PlantError),
    /// The duration is not finite and positive.
    #[error("duration {0} s is not finite and positive")]
    Duration(Real),
    /// No lead-in into the reference could be built.
    #[error("{0}")]
    LeadIn(LeadInError),
}

/// One sample of a run: what the figures and the recording need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time on the reference's clock (s): negative during a lead-in.
    pub t: Real,
    /// True task coordinates `X`.
    pub task: TaskVector,
    /// True task rates `Ẋ`.
    pub task_rate: TaskVector,
    /// The reference.
    pub reference: Reference,
    /// True limb lengths `d` (m).
    pub lengths: JointVector,
    /// True limb rates `ḋ` (m/s).
    pub rates: JointVector,
    /// Desired lengths `d_d = IK(X_d)` (m).
    pub lengths_d: JointVector,
    /// Command `Γ` computed at this sample (N).
    pub command: JointVector,
    /// Desired forces `τ_d` (N).
    pub desired_forces: JointVector,
    /// Forces transmitted to the mechanism (N).
    pub transmitted: JointVector,
    /// Limb 4's force reading (N).
    pub measured_force: Real,
    /// The controller's status.
    pub status: pm_core::control::hybrid::Status,
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Every sample, one per controller period, the lead-in's (`t < 0`)
    /// first.
    pub samples: Vec<Sample>,
    /// The metrics.
    pub metrics: Metrics,
    /// Why the run stopped early, if it did.
    pub stopped: Option<Stop>,
}

/// Why a run stopped before its end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// The controller faulted at this time.
    Fault(Real, Fault),
    /// The plant left its valid state at this time.
    Plant(Real, PlantError),
}

/// The paper's parameters with the platform's mass and inertia scaled by
/// `payload` (1.2 = a +20 % payload the controller does not know about).
///
/// # Errors
/// [`pm_core::ParamsError`] for a non-positive or non-finite `payload`.
pub fn payload_params(payload: Real) -> Result<Params, pm_core::ParamsError> {
    with_payload(&Params::paper(), payload)
}

/// `params` with the platform's mass and inertia scaled by `payload` (the
/// plant of a payload the controller does not know about; 1.0 gives
/// `params` back).
///
/// # Errors
/// [`pm_core::ParamsError`] for a non-positive or non-finite `payload`.
pub fn with_payload(params: &Params, payload: Real) -> Result<Params, pm_core::ParamsError> {
    let mut v = *params.values();
    v.platform_mass *= payload;
    v.platform_inertia *= payload;
    Params::new(v)
}

impl core::fmt::Display for Stop {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Fault(t, fault) => {
                write!(f, "stopped at t = {t:.3} s: controller fault: {fault}")
            }
            Self::Plant(t, e) => write!(f, "stopped at t = {t:.3} s: {e}"),
        }
    }
}

/// Minimum-norm limb forces (N) holding `x` at rest against gravity with
/// the exact model of `params` (SPEC §4, §6): what the drives hold before
/// the first command (here and in the daemon's emulator) and the daemon's
/// `hold` safe command.
///
/// # Errors
/// [`PlantError::Dynamics`] if `x` is not a valid pose.
pub fn static_forces(params: &Params, x: &TaskVector) -> Result<JointVector, PlantError> {
    let limbs = inverse_kinematics(params, x).map_err(|e| PlantError::Dynamics(e.into()))?;
    let bj = body_jacobians(params, &limbs, Model::Exact);
    minimum_norm(
        &bj.inverse_jacobian,
        &generalized_gravity(&bj, &Wrench::zero()),
    )
    .map_err(|_| PlantError::Dynamics(pm_core::DynamicsError::NotFinite))
}

/// Runs a scenario. `observe` sees every sample as it is produced (a
/// recorder, a progress bar).
///
/// # Errors
/// [`SimError`] if the run cannot start; instability is reported in the
/// result, not as an error.
pub fn run(scenario: &Scenario, observe: impl FnMut(&Sample)) -> Result<RunResult, SimError> {
    run_with_reference(scenario, paper_trajectory, observe)
}

/// [`run`] tracking `trajectory(t)` instead of the paper's trajectory (e.g.
/// an identification excitation).
///
/// ## Entry
/// With [`Entry::LeadIn`] the run starts at rest at the lead-in's first
/// pose ([`LeadIn::start`], or `scenario.initial`) on the first sample at
/// or before `−t_L` (`t = −k T_s`), follows the lead-in up to `t = 0`
/// ([`LeadIn::reference`]; empty for a reference at rest at 0) and the
/// reference from 0 for `scenario.duration`: samples before 0 carry
/// negative `t`, the metrics' windows are on the reference's clock
/// ([`crate::metrics`]). With [`Entry::Paper`] it starts at rest at
/// `scenario.initial` or `trajectory(0)` at `t = 0`.
///
/// # Errors
/// As [`run`]; [`SimError::LeadIn`] if the lead-in cannot be built.
pub fn run_with_reference(
    scenario: &Scenario,
    trajectory: impl Fn(Real) -> Reference,
    mut observe: impl FnMut(&Sample),
) -> Result<RunResult, SimError> {
    if !(scenario.duration.is_finite() && scenario.duration > 0.0) {
        return Err(SimError::Duration(scenario.duration));
    }
    let mut controller = HybridController::new(scenario.controller).map_err(SimError::Config)?;
    let ts = scenario.controller.sample_time;
    let lead_in = match scenario.entry {
        Entry::LeadIn(limits) => {
            LeadIn::for_reference(&trajectory, &scenario.tool, &limits).map_err(SimError::LeadIn)?
        }
        Entry::Paper => LeadIn::none(),
    };
    let start = scenario
        .initial
        .unwrap_or_else(|| lead_in.start(&trajectory));
    // The lead-in's samples: the first at or before −t_L (0 without).
    let before = (lead_in.duration() / ts).ceil() as usize;
    // The plant's clock starts at the first sample: a payload step stays
    // at its time on the reference's.
    let mut plant_config = scenario.plant;
    if let Some(step) = plant_config.payload_step.as_mut() {
        step.time += before as Real * ts;
    }
    let mut plant = SampledPlant::new(
        plant_config,
        ts,
        scenario.delay,
        &start,
        &TaskVector::zeros(),
    )
    .map_err(SimError::Plant)?;
    let steps = before + (scenario.duration / ts).round() as usize;
    let mut samples = Vec::with_capacity(steps);
    let mut qp = scenario.qp;
    let mut stopped = None;
    for k in 0..steps {
        let t = (k as Real - before as Real) * ts;
        let reference = lead_in.reference(&trajectory, t);
        // The sensors, and the true joints they were made from (logged).
        let (measurement, (lengths, rates, transmitted)) = match plant.measure_with_truth() {
            Ok(m) => m,
            Err(e) => {
                stopped = Some(Stop::Plant(t, e));
                break;
            }
        };
        let stepped = match qp.as_mut() {
            Some(q) => controller.step_with(&measurement, &reference, q),
            None => controller.step(&measurement, &reference),
        };
        let command = match stepped {
            Ok(c) => c,
            Err(f) => {
                stopped = Some(Stop::Fault(t, f));
                break;
            }
        };
        let Ok(desired) = inverse_kinematics(&scenario.controller.params, &reference.position)
        else {
            stopped = Some(Stop::Plant(t, PlantError::InvalidConfig("state")));
            break;
        };
        let sample = Sample {
            t,
            task: plant.plant().task(),
            task_rate: plant.plant().task_rate(),
            reference,
            lengths,
            rates,
            lengths_d: desired.lengths,
            command: command.forces,
            desired_forces: command.status.desired_forces,
            transmitted,
            measured_force: measurement.force,
            status: command.status,
        };
        observe(&sample);
        samples.push(sample);
        if let Err(e) = plant.advance(&command.forces) {
            stopped = Some(Stop::Plant(t + ts, e));
            break;
        }
    }
    let metrics = compute_metrics(
        &samples,
        scenario,
        stopped.is_none() && samples.len() == steps,
    );
    Ok(RunResult {
        samples,
        metrics,
        stopped,
    })
}
