//! The hybrid force/position controller (paper §5, eq 33–39, Fig 4), with
//! the BP-network PID of the paper or the conventional fixed-gain PID.
//!
//! ## One sample ([`HybridController::step`])
//! 1. **State.** `X` from the four measured lengths by forward kinematics,
//!    warm-started at the previous sample's `X` (or from the vision sensor's
//!    rotation and height, eq 2, [`PoseSource::Vision`]); `Ẋ = J_f ḋ`
//!    (eq 7).
//! 2. **Position law** (eq 33) in task space:
//!    `u_p = M(X) Ẍ_d + C(X, Ẋ) Ẋ_d + N(X) + u_fb + d̂`, with the controller's own
//!    model ([`HybridConfig::model`], the paper's by default) and its own
//!    parameter copy ([`HybridConfig::params`]). The feedback `u_fb` is
//!    * [`PositionLaw::BpNetwork`]: three BP-network PIDs (eq 36), one per
//!      task coordinate, on `e = X_d − X`;
//!    * [`PositionLaw::JointPid`]: the conventional baseline, a PID on the
//!      length errors `d_d − d` of limbs 1–3 (`d_d` from the inverse
//!      kinematics of `X_d`, the error rate from `J_0(X_d) Ẋ_d − ḋ`),
//!      entering as the task wrench `J_123ᵀ u_joint` those limbs exert.
//!
//!    With [`HybridConfig::delay_compensation`] the feedback sees the error
//!    predicted one drive delay ahead, `e + h ė` ([`super::drive`]); with
//!    [`HybridConfig::observer`], `d̂` is the disturbance observer's estimate
//!    of what the model misses ([`super::observer`]; else 0).
//! 3. **Desired forces** `τ_d` from `u_p` by the force distribution
//!    ([`DesiredForces`]): minimum norm (the paper's) or bounded. If the
//!    bounds cannot be met, the minimum-norm forces are used and
//!    [`Status::distribution_infeasible`] is set (the command saturation
//!    then limits them).
//! 4. **Force law** of limb 4 (eq 37, made stable: [`super::force`]):
//!    `u_f = τ_d4 + K_v e_f + K_i ∫ e_f`.
//! 5. **Combination** (eq 38–39, [`HybridMode`]):
//!    * `PaperSelection`: `Γ = S_rm (J_0⁺)ᵀ u_p + S_rf u_f` with
//!      `S_rm = diag(1, 1, 1, 0)`, `S_rf = e_4` (SPEC §5): limbs 1–3 take
//!      their share of the minimum-norm distribution, limb 4 takes `u_f`.
//!      Whenever `u_f ≠ τ_d4`, `J_0ᵀ Γ ≠ u_p`: the task force is wrong by
//!      `(u_f − τ_d4)` times limb 4's column.
//!    * `WrenchConsistent` (default): limb 4 takes `u_f` and limbs 1–3 solve
//!      `J_123ᵀ Γ_123 = u_p − j_4 u_f`, so `J_0ᵀ Γ = u_p` exactly.
//! 6. **Drive-side feed-forward** (0 unless configured): the limbs'
//!    friction `f̂_fr` from the controller's own friction parameters
//!    ([`HybridConfig::friction`], [`super::friction`]), and the lead
//!    through the drives' lag and delay on the feed-forward,
//!    `(T_a + h) τ̇_m + T_a ḟ_fr` ([`HybridConfig::lag_compensation`],
//!    [`super::drive`]), are added to `Γ` per limb: the position and force
//!    laws command the forces that reach the mechanism, the drives must also
//!    overcome friction and their own lag.
//! 7. **Limits.** An optional slew-rate limit, then saturation to
//!    `±force_limit` per limb.
//!
//! Anti-windup: the BP-PID's incremental output is clamped to its
//! configured range; the joint PID integrates conditionally; the force
//! law's integral is clamped; the observer's estimate is clamped.
//!
//! ## Failure
//! Any non-finite input, a measured length out of stroke, forward
//! kinematics that fails or finds inconsistent lengths, an unreachable
//! reference (its IK fails or a desired length is out of stroke, for either
//! position law) or a singular `J_0` gives a [`Fault`] and **no command**,
//! and leaves the controller's state as it was. The checks all run before any
//! state changes; the one fault that can follow (a non-finite command from
//! floating-point overflow, [`Fault::NonFiniteCommand`]) leaves the
//! tuners advanced by that sample, and a fault should be followed by
//! [`HybridController::reset`] anyway.
//!
//! Deterministic: [`HybridController::reset`] restores the state right
//! after construction, so two runs from a reset are bit-identical.

use super::adaptive::{AdaptiveConfig, AdaptiveLaw};
use super::bp_network::{Amplification, BpPid, BpPidConfig, PAPER_AMPLIFICATION, WeightInit};
use super::drive::DriveModel;
use super::force::{ForceLaw, ForceLawConfig};
use super::friction::{FrictionCompensation, friction_feed_forward};
use super::gains::{
    AxisGains, DEFAULT_BANDWIDTH, JOINT_BANDWIDTH, joint_space_design, task_space_design,
};
use super::observer::{
    DEFAULT_OBSERVER_BANDWIDTH, DisturbanceObserver, ObserverConfig, ObserverInputs,
};
use super::pid::{Pid, PidConfig, PidGains};
use super::tuning::{RetuneCause, RetuneError, Tuning, TuningGroup};
use super::{ControlError, saturate};
use crate::distribution::{ForceBounds, bounded, minimum_norm_with, null_space};
use crate::dynamics::{
    BodyJacobians, Model, Wrench, coriolis_product, coriolis_vector, generalized_gravity,
    mass_matrix, reference_task_force,
};
use crate::error::KinematicsError;
use crate::forward_kinematics::{FkOptions, forward_kinematics, forward_kinematics_from};
use crate::friction::LimbFriction;
use crate::inverse_kinematics::{LimbGeometry, check_stroke, inverse_kinematics};
use crate::jacobian::{InverseJacobian, acceleration_bias, forward_jacobian, inverse_jacobian};
use crate::pose::task_from_rotation_height;
use crate::regressor::{StructuredVector, regressor, structured_regressor};
use crate::trajectory::Reference;
use crate::{JointVector, Mat3, Params, Real, TaskVector};
use core::fmt;
use nalgebra::Vector3;

/// A vision sensor's platform pose (paper §5): rotation `R` (base from
/// platform) and height z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionPose {
    /// Measured rotation.
    pub rotation: Mat3,
    /// Measured height z (m).
    pub height: Real,
}

/// What the machine delivers each sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Limb lengths `d` from the encoders (m).
    pub lengths: JointVector,
    /// Limb rates `ḋ` (m/s).
    pub rates: JointVector,
    /// Measured force of the force-controlled limb 4 (N, positive pushes).
    pub force: Real,
    /// Optional vision measurement of the platform pose.
    pub vision: Option<VisionPose>,
}

/// How `Γ` is assembled from the position and force laws (eq 38–39).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HybridMode {
    /// The paper's literal selection `S_rm = diag(1,1,1,0)`, `S_rf = e_4`.
    PaperSelection,
    /// Limb 4 gets `u_f`; limbs 1–3 make `J_0ᵀ Γ = u_p` exactly. Default.
    #[default]
    WrenchConsistent,
}

/// Where the task coordinates `X` come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PoseSource {
    /// Forward kinematics from the four lengths (default).
    #[default]
    ForwardKinematics,
    /// The vision sensor's rotation and height (eq 2); a sample without a
    /// vision measurement is a [`Fault::VisionMissing`].
    Vision,
}

/// Source of the desired actuator forces `τ_d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DesiredForces {
    /// `(J_0ᵀ)⁺ u_p`, the paper's Moore–Penrose choice (default).
    MinimumNorm,
    /// The minimum-norm forces inside per-limb bounds.
    Bounded(ForceBounds),
}

/// A source of the desired actuator forces `τ_d` for the position law's task
/// force: [`DesiredForces`] (closed forms, no_std) or an external optimiser
/// passed to [`HybridController::step_with`].
pub trait ForceDistributor {
    /// `τ_d` with `J_0ᵀ τ_d = task_force` (N), or `None` when the
    /// distributor's constraints cannot be met (the controller then uses
    /// `minimum`, the minimum-norm forces, and sets
    /// [`Status::distribution_infeasible`]).
    fn distribute(
        &mut self,
        j0: &InverseJacobian,
        task_force: &TaskVector,
        minimum: &JointVector,
    ) -> Option<JointVector>;
}

impl ForceDistributor for DesiredForces {
    fn distribute(
        &mut self,
        j0: &InverseJacobian,
        task_force: &TaskVector,
        minimum: &JointVector,
    ) -> Option<JointVector> {
        match self {
            Self::MinimumNorm => Some(*minimum),
            Self::Bounded(b) => bounded(j0, task_force, b).ok().map(|d| d.forces),
        }
    }
}

/// The position law's feedback (module docs, step 2).
#[derive(Debug, Clone, Copy, PartialEq)]
#[expect(
    clippy::large_enum_variant,
    reason = "no allocator to box with; built once, never moved in the loop"
)]
pub enum PositionLaw {
    /// BP-network PID per task coordinate (z, α, β), the paper's proposal.
    BpNetwork([BpPidConfig; 3]),
    /// Fixed-gain PID on the lengths of limbs 1–3, the conventional baseline.
    JointPid(PidConfig<3>),
    /// The adaptive law ([`super::adaptive`]): the feed-forward's model and
    /// friction adapted online, PD-like feedback on `s = ė + Λ e`.
    Adaptive(AdaptiveConfig),
}

/// Configuration of a [`HybridController`]; validated by
/// [`HybridController::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridConfig {
    /// The controller's own parameter copy (may differ from the plant's).
    pub params: Params,
    /// The controller's dynamic model (default [`Model::Paper`]).
    pub model: Model,
    /// Sample period `T_s` (s; the paper: 1 ms).
    pub sample_time: Real,
    /// Combination of the two laws.
    pub mode: HybridMode,
    /// Position feedback.
    pub position: PositionLaw,
    /// Model feed-forward `M Ẍ_d + C Ẋ_d + N` on (default) or off.
    pub feed_forward: bool,
    /// Force law of limb 4.
    pub force_law: ForceLawConfig,
    /// Desired-force distribution.
    pub desired_forces: DesiredForces,
    /// Command saturation `|Γ_i| ≤ force_limit_i` (N, > 0).
    pub force_limit: JointVector,
    /// Optional slew-rate limit `|Γ(k) − Γ(k−1)| ≤ slew_rate T_s` (N/s, > 0).
    pub slew_rate: Option<Real>,
    /// Where `X` comes from.
    pub pose_source: PoseSource,
    /// Forward-kinematics settings (tolerances, residual check).
    pub fk: FkOptions,
    /// Tolerance of the vision rotation check (see
    /// [`crate::pose::task_from_rotation_height`]).
    pub vision_tolerance: Real,
    /// Warm start of the first forward kinematics after `new`/`reset`.
    pub initial_pose: TaskVector,
    /// Friction feed-forward from the controller's own friction parameters
    /// ([`super::friction`]); `None` (the paper's controller) by default.
    pub friction: Option<FrictionCompensation>,
    /// The controller's model of its drives' lag and delay
    /// ([`super::drive`]); [`DriveModel::IDEAL`] by default.
    pub drive: DriveModel,
    /// Lead `T_a d/dt` on the feed-forward through the drives' lag
    /// ([`super::drive`]); off by default.
    pub lag_compensation: bool,
    /// Prediction one drive delay ahead ([`super::drive`]); off by default.
    pub delay_compensation: bool,
    /// Disturbance observer ([`super::observer`]); `None` by default.
    pub observer: Option<ObserverConfig>,
}

/// Learning rate η of the proposed controller's networks. The textbook's
/// 0.25 ([`super::bp_network::DEFAULT_LEARNING_RATE`]) is far too fast here:
/// the error is in metres and radians and the increment in newtons, so the
/// training steps are large, and on the paper trajectory it drives z's
/// `Kd` to 6·10⁻⁴ and `Kp`, `Ki` to 1 within 0.4 s, then the loop diverges.
/// 0.05 still tracks (joint RMS 3.9·10⁻⁷ m over [1, 5] s in the pm-core
/// closed-loop test); 0.01 keeps a factor five of margin.
pub const NETWORK_LEARNING_RATE: Real = 0.01;
/// Half-width of the proposed controller's seeded initial weights: small,
/// so the networks start near the neutral output 0.5, i.e. near the
/// pole-placement design (the textbook's ±0.5 starts the gains anywhere in
/// 0.3–0.7 of their range, and the start-up transient saturates the drives).
pub const NETWORK_INIT_HALF_WIDTH: Real = 0.1;

/// Default command saturation per limb (N).
pub const DEFAULT_FORCE_LIMIT: Real = 2000.0;
/// Default sample time (s): the paper's 1 ms.
pub const DEFAULT_SAMPLE_TIME: Real = 1e-3;

impl HybridConfig {
    fn base(params: Params, position: PositionLaw) -> Self {
        Self {
            params,
            model: Model::Paper,
            sample_time: DEFAULT_SAMPLE_TIME,
            mode: HybridMode::WrenchConsistent,
            position,
            feed_forward: true,
            force_law: ForceLawConfig::default(),
            desired_forces: DesiredForces::MinimumNorm,
            force_limit: JointVector::repeat(DEFAULT_FORCE_LIMIT),
            slew_rate: None,
            pose_source: PoseSource::ForwardKinematics,
            fk: FkOptions::default(),
            vision_tolerance: 1e-3,
            initial_pose: TaskVector::from(super::gains::DESIGN_POSE),
            friction: None,
            drive: DriveModel::IDEAL,
            lag_compensation: false,
            delay_compensation: false,
            observer: None,
        }
    }

    /// This configuration with its default gains re-designed at bandwidth
    /// `omega` (rad/s): the joint PID gets [`joint_space_design`] at `omega`
    /// (as [`Self::conventional`] at [`JOINT_BANDWIDTH`]); the BP networks'
    /// per-term amplification becomes twice [`task_space_design`] at `omega`
    /// (as [`Self::proposed`] at [`DEFAULT_BANDWIDTH`]; a literal
    /// amplification, as the paper's, is left alone). The design replaces
    /// the gains, so applying it twice is applying the second.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] for a non-positive bandwidth
    /// (`bandwidth`) or parameters whose design pose is degenerate
    /// (`params`).
    pub fn with_bandwidth(mut self, omega: Real) -> Result<Self, ControlError> {
        match &mut self.position {
            PositionLaw::JointPid(pid) => pid.gains = joint_space_design(&self.params, omega)?,
            PositionLaw::BpNetwork(networks) => {
                let design = task_space_design(&self.params, omega)?;
                for (n, g) in networks.iter_mut().zip(design) {
                    if let Amplification::PerTerm { .. } = n.amplification {
                        n.amplification = network_amplification(&g);
                    }
                }
            }
            PositionLaw::Adaptive(a) => *a = a.with_bandwidth(&self.params, omega)?,
        }
        Ok(self)
    }

    /// The default design's bandwidth for this configuration's position
    /// law at its sample time (rad/s): [`super::gains::default_bandwidth`]
    /// of [`DEFAULT_BANDWIDTH`] (BP networks) or [`JOINT_BANDWIDTH`] (joint
    /// PID).
    #[must_use]
    pub fn default_bandwidth(&self) -> Real {
        let nominal = match self.position {
            PositionLaw::BpNetwork(_) | PositionLaw::Adaptive(_) => DEFAULT_BANDWIDTH,
            PositionLaw::JointPid(_) => JOINT_BANDWIDTH,
        };
        super::gains::default_bandwidth(nominal, self.sample_time)
    }

    /// This configuration for a machine whose drives are `drive` and whose
    /// limbs' friction the controller knows as `friction` (a params file's
    /// `[[friction]]`, identified or nominal; `None`: no friction
    /// feed-forward), with every compensation on: friction feed-forward on
    /// the desired rates, the drive-lag lead, the delay prediction, and the
    /// disturbance observer (the one configured, else at
    /// [`DEFAULT_OBSERVER_BANDWIDTH`]). The adaptive law estimates its
    /// friction itself (from the table it was built with), so `friction`
    /// is ignored for it.
    ///
    /// The observer only in [`HybridMode::WrenchConsistent`]: in
    /// [`HybridMode::PaperSelection`] the limb-4 force law's correction is a
    /// task-force error by design (module docs, step 5), which the observer
    /// takes for a disturbance and feeds back, so the two loops integrate
    /// the same error (realistic plant, joint PID without a friction table:
    /// worst joint RMS 9.3·10⁻⁴ m without the observer, 1.4·10⁻³ m with).
    #[must_use]
    pub fn compensated(self, drive: DriveModel, friction: Option<[LimbFriction; 4]>) -> Self {
        let observer = self
            .observer
            .unwrap_or(ObserverConfig::new(DEFAULT_OBSERVER_BANDWIDTH));
        let adaptive = matches!(self.position, PositionLaw::Adaptive(_));
        Self {
            friction: friction
                .filter(|_| !adaptive)
                .map(FrictionCompensation::new),
            drive,
            lag_compensation: true,
            delay_compensation: true,
            observer: (self.mode == HybridMode::WrenchConsistent).then_some(observer),
            ..self
        }
    }

    /// The proposed controller with the default design: BP-network PIDs
    /// with per-term amplification twice the pole-placement gains
    /// ([`super::gains`], ω = [`DEFAULT_BANDWIDTH`] = 80 rad/s), so a network output of 0.5 gives the
    /// designed gain and its range (0, 1) spans zero to twice it; seeded
    /// random weights within ±[`NETWORK_INIT_HALF_WIDTH`] (a different seed
    /// per coordinate); learning rate [`NETWORK_LEARNING_RATE`]; output
    /// clamps at ±[`task_force_limit`]; force law [`ForceLawConfig::default`].
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] (`params`) if the design pose is
    /// degenerate for `params`.
    pub fn proposed(params: Params) -> Result<Self, ControlError> {
        let design = task_space_design(&params, DEFAULT_BANDWIDTH)?;
        let limit = task_force_limit(&params, DEFAULT_FORCE_LIMIT)?;
        let networks = [0, 1, 2].map(|j| {
            let mut c = BpPidConfig::new(network_amplification(&design[j]));
            c.learning_rate = NETWORK_LEARNING_RATE;
            if let WeightInit::SeededUniform { seed, .. } = c.init {
                c.init = WeightInit::SeededUniform {
                    seed: seed + j as u64,
                    half_width: NETWORK_INIT_HALF_WIDTH,
                };
            }
            c.output_min = -limit[j];
            c.output_max = limit[j];
            c
        });
        Ok(Self::base(params, PositionLaw::BpNetwork(networks)))
    }

    /// The conventional baseline with the default design: joint PID from
    /// [`joint_space_design`] at [`JOINT_BANDWIDTH`] (30 rad/s), output clamps at
    /// ±[`DEFAULT_FORCE_LIMIT`].
    ///
    /// # Errors
    /// As [`Self::proposed`].
    pub fn conventional(params: Params) -> Result<Self, ControlError> {
        let mut pid = PidConfig::new(joint_space_design(&params, JOINT_BANDWIDTH)?);
        pid.output_min = Vector3::repeat(-DEFAULT_FORCE_LIMIT);
        pid.output_max = Vector3::repeat(DEFAULT_FORCE_LIMIT);
        Ok(Self::base(params, PositionLaw::JointPid(pid)))
    }

    /// The adaptive law ([`super::adaptive`]) with its default design
    /// ([`AdaptiveConfig::design`] at [`DEFAULT_BANDWIDTH`]), starting from
    /// the controller's model `params` and friction table `friction`; force
    /// law [`ForceLawConfig::default`]. Its friction feed-forward is its own
    /// (the adapted table), so [`Self::friction`] stays `None`.
    ///
    /// # Errors
    /// As [`Self::proposed`].
    pub fn adaptive(params: Params, friction: &[LimbFriction; 4]) -> Result<Self, ControlError> {
        let law = AdaptiveConfig::design(&params, friction, DEFAULT_BANDWIDTH)?;
        Ok(Self::base(params, PositionLaw::Adaptive(law)))
    }

    /// The proposed controller with the paper's numbers (§6): literal
    /// amplification `K = diag(8700, 300, 70)`, zero initial weights, eq 37
    /// with `K_v = 120`. Unstable on this model (see [`super::gains`] and
    /// [`super::force`]); kept so that it can be shown.
    #[must_use]
    pub fn paper_proposed(params: Params) -> Self {
        let networks = PAPER_AMPLIFICATION.map(BpPidConfig::paper);
        Self {
            force_law: ForceLawConfig::paper(),
            ..Self::base(params, PositionLaw::BpNetwork(networks))
        }
    }

    /// The conventional baseline with the paper's numbers (eq 45): joint PID
    /// `Kp = 1100`, `Ki = 20`, `Kd = 20`, `K_v = 120`.
    #[must_use]
    pub fn paper_conventional(params: Params) -> Self {
        Self {
            force_law: ForceLawConfig::paper(),
            ..Self::base(
                params,
                PositionLaw::JointPid(PidConfig::new(PidGains::paper_joint())),
            )
        }
    }
}

/// The default design's per-term amplification of one BP network: twice
/// the pole-placement gains `g`, so the network's neutral output 0.5 gives
/// the design and its range (0, 1) spans zero to twice it.
fn network_amplification(g: &AxisGains) -> Amplification {
    Amplification::PerTerm {
        k_p: 2.0 * g.kp,
        k_i: 2.0 * g.ki,
        k_d: 2.0 * g.kd,
    }
}

/// Task-force capability used as the BP-PID output clamp: at the design
/// pose, `Σ_i |J_0|_ij · limit` per task coordinate (N, N·m, N·m).
///
/// # Errors
/// [`ControlError::InvalidConfig`] (`params`) if the design pose is degenerate.
pub fn task_force_limit(params: &Params, limit: Real) -> Result<TaskVector, ControlError> {
    let limbs = inverse_kinematics(params, &TaskVector::from(super::gains::DESIGN_POSE))
        .map_err(|_| ControlError::InvalidConfig { name: "params" })?;
    let j0 = inverse_jacobian(&limbs);
    Ok(TaskVector::from_fn(|j, _| j0.column(j).abs().sum() * limit))
}

/// Why a sample produced no command.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Fault {
    /// A measured length, rate, force or vision value is NaN or infinite.
    NonFiniteMeasurement,
    /// The reference contains a NaN or infinity.
    NonFiniteReference,
    /// The measurement's kinematics failed: a length out of stroke, forward
    /// kinematics not converging, inconsistent lengths, a singular `J_0`.
    Measurement(KinematicsError),
    /// [`PoseSource::Vision`] is configured but the sample has no vision pose.
    VisionMissing,
    /// The vision rotation failed its check.
    Vision(KinematicsError),
    /// The reference pose is unreachable: its inverse kinematics failed or
    /// a desired length is outside the stroke.
    Reference(KinematicsError),
    /// Limbs 1–3 are singular, so `WrenchConsistent` cannot solve for them.
    SingularPositionLimbs,
    /// A building block rejected its input.
    Control(ControlError),
    /// The command came out non-finite (floating-point overflow).
    NonFiniteCommand,
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFiniteMeasurement => write!(f, "measurement is not finite"),
            Self::NonFiniteReference => write!(f, "reference is not finite"),
            Self::Measurement(e) => write!(f, "measurement rejected: {e}"),
            Self::VisionMissing => write!(f, "vision pose required but missing"),
            Self::Vision(e) => write!(f, "vision pose rejected: {e}"),
            Self::Reference(e) => write!(f, "reference rejected: {e}"),
            Self::SingularPositionLimbs => write!(f, "limbs 1-3 are singular"),
            Self::Control(e) => write!(f, "controller: {e}"),
            Self::NonFiniteCommand => write!(f, "command is not finite"),
        }
    }
}

impl core::error::Error for Fault {}

impl From<ControlError> for Fault {
    fn from(e: ControlError) -> Self {
        Self::Control(e)
    }
}

/// Everything a sample computed, for logging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status {
    /// Estimated task coordinates `X`.
    pub task: TaskVector,
    /// Estimated task velocity `Ẋ = J_f ḋ`.
    pub task_rate: TaskVector,
    /// Tracking error `X_d − X`.
    pub task_error: TaskVector,
    /// Forward-kinematics iterations (0 with vision).
    pub fk_iterations: usize,
    /// Forward-kinematics length residual norm (m).
    pub fk_residual: Real,
    /// Model feed-forward `M Ẍ_d + C Ẋ_d + N` (task force).
    pub feed_forward: TaskVector,
    /// Feedback task force `u_fb`.
    pub feedback: TaskVector,
    /// The position law's task force `u_p` (eq 33).
    pub position_force: TaskVector,
    /// Desired actuator forces `τ_d` (N).
    pub desired_forces: JointVector,
    /// Internal preload of `τ_d`: its component along the unit null-space
    /// direction `n` (N; 0 for minimum norm).
    pub preload: Real,
    /// The bounded distribution was infeasible; minimum norm was used.
    pub distribution_infeasible: bool,
    /// The force law's output `u_f` (N).
    pub force_law: Real,
    /// The force law's error `e_f` (N).
    pub force_error: Real,
    /// BP-network gains `[Kp, Ki, Kd]` per coordinate (zero for the PID).
    pub network_gains: [Vector3<Real>; 3],
    /// Limbs whose command was saturated.
    pub saturated: [bool; 4],
    /// The slew-rate limit changed the command.
    pub slew_limited: bool,
    /// Friction feed-forward `f̂_fr` per limb (N; 0 when off).
    pub friction_feed_forward: JointVector,
    /// Lead through the drives' lag and delay, `(T_a + h) τ̇_m + T_a ḟ_fr`
    /// (N; 0 when off).
    pub drive_lead: JointVector,
    /// The disturbance observer's estimate `d̂` added to `u_p` (task
    /// force; 0 when off).
    pub disturbance: TaskVector,
    /// The adaptive law's estimates θ̂ after this sample's update
    /// ([`crate::regressor::structured_index`] for the layout; `None` for
    /// the other laws).
    pub estimates: Option<StructuredVector>,
}

/// Actuator forces for the four drives, with the sample's status.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// `Γ` (N), limbs 1–4; always finite.
    pub forces: JointVector,
    /// What produced it.
    pub status: Status,
}

#[derive(Debug, Clone, PartialEq)]
#[expect(
    clippy::large_enum_variant,
    reason = "no allocator to box with; built once, never moved in the loop"
)]
enum Feedback {
    Networks([BpPid; 3]),
    Joint(Pid<3>),
    Adaptive(AdaptiveLaw),
}

/// The hybrid force/position controller (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct HybridController {
    config: HybridConfig,
    feedback: Feedback,
    force_law: ForceLaw,
    observer: Option<DisturbanceObserver>,
    /// The last sample's pose geometry (forward kinematics starts from it);
    /// `None` before the first step: it starts at `initial_pose` then.
    last_limbs: Option<LimbGeometry>,
    last_command: Option<JointVector>,
    /// The previous sample's minimum-norm model feed-forward `τ_m`, for the
    /// lead.
    last_model_forces: Option<JointVector>,
    /// A validated configuration to switch to after the next step.
    pending: Option<HybridConfig>,
    /// The step's dynamics at the measured pose, rebuilt in place every
    /// step ([`BodyJacobians::update`]; no 1.7 kB value copied out).
    body: Scratch<BodyJacobians>,
}

/// Storage a step overwrites before it reads it: no state, so it takes no
/// part in the controller's equality (two controllers in the same state
/// compare equal whatever their last pose was) and prints as its type.
#[derive(Clone)]
struct Scratch<T>(T);

impl<T> PartialEq for Scratch<T> {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl<T> core::fmt::Debug for Scratch<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("Scratch")
    }
}

fn all_finite(values: &[Real]) -> bool {
    values.iter().all(|v| v.is_finite())
}

impl HybridController {
    /// A controller in its initial state.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] naming the first invalid field.
    pub fn new(config: HybridConfig) -> Result<Self, ControlError> {
        let invalid = |name| Err(ControlError::InvalidConfig { name });
        if !(config.sample_time.is_finite() && config.sample_time > 0.0) {
            return invalid("sample_time");
        }
        if !config.force_limit.iter().all(|l| l.is_finite() && *l > 0.0) {
            return invalid("force_limit");
        }
        if let Some(rate) = config.slew_rate
            && !(rate.is_finite() && rate > 0.0)
        {
            return invalid("slew_rate");
        }
        if !(config.vision_tolerance.is_finite() && config.vision_tolerance > 0.0) {
            return invalid("vision_tolerance");
        }
        let fk = &config.fk;
        if !(fk.step_tolerance > 0.0
            && fk.residual_tolerance > 0.0
            && fk.initial_damping >= 0.0
            && fk.max_iterations > 0)
        {
            return invalid("fk");
        }
        if crate::pose::pose(&config.initial_pose).is_err() {
            return invalid("initial_pose");
        }
        if let DesiredForces::Bounded(b) = config.desired_forces
            && !(0..4).all(|i| b.min[i].is_finite() && b.max[i].is_finite() && b.min[i] <= b.max[i])
        {
            return invalid("desired_forces");
        }
        if let Some(f) = &config.friction {
            if matches!(config.position, PositionLaw::Adaptive(_)) {
                // The adaptive law's friction feed-forward is its own.
                return invalid("friction");
            }
            f.validate()?;
        }
        config.drive.validate()?;
        let observer = match config.observer {
            Some(o) => Some(DisturbanceObserver::new(o, config.drive)?),
            None => None,
        };
        let feedback = match config.position {
            PositionLaw::BpNetwork(c) => {
                Feedback::Networks([BpPid::new(c[0])?, BpPid::new(c[1])?, BpPid::new(c[2])?])
            }
            PositionLaw::JointPid(c) => Feedback::Joint(Pid::new(c)?),
            PositionLaw::Adaptive(c) => Feedback::Adaptive(AdaptiveLaw::new(c)?),
        };
        Ok(Self {
            feedback,
            force_law: ForceLaw::new(config.force_law)?,
            observer,
            last_limbs: None,
            last_command: None,
            last_model_forces: None,
            pending: None,
            body: Scratch(BodyJacobians::ZERO),
            config,
        })
    }

    /// Validates `tuning` against the running controller with the
    /// controller's own checks ([`Self::new`]'s), and, if all of it is
    /// valid, switches to it **bumplessly** at the next step: that step's
    /// command is the one the current parameters give, and the states are
    /// then adjusted so that the new parameters give the same command for
    /// that sample ([`super::tuning`]); from the step after on the new
    /// parameters act. A second `retune` before that step replaces the
    /// first. [`Self::reset`] drops a pending retune and keeps the
    /// parameters in effect. No allocation.
    ///
    /// # Errors
    /// [`RetuneError`] naming the first refused group; nothing changes.
    pub fn retune(&mut self, tuning: &Tuning) -> Result<(), RetuneError> {
        let refuse = |group, cause| Err(RetuneError { group, cause });
        let invalid = |group| {
            move |e| RetuneError {
                group,
                cause: RetuneCause::Invalid(e),
            }
        };
        let mut next = self.pending.unwrap_or(self.config);
        if let Some((kv, ki)) = tuning.force_law {
            next.force_law.kv = kv;
            next.force_law.ki = ki;
            ForceLaw::new(next.force_law).map_err(invalid(TuningGroup::ForceLaw))?;
        }
        if let Some(gains) = tuning.pid_gains {
            let PositionLaw::JointPid(pid) = &mut next.position else {
                return refuse(TuningGroup::PidGains, RetuneCause::NotApplicable);
            };
            pid.gains = gains;
            Pid::new(*pid).map_err(invalid(TuningGroup::PidGains))?;
        }
        if let Some((rate, amplification)) = tuning.network {
            let PositionLaw::BpNetwork(networks) = &mut next.position else {
                return refuse(TuningGroup::BpNetwork, RetuneCause::NotApplicable);
            };
            for (n, a) in networks.iter_mut().zip(amplification) {
                n.learning_rate = rate;
                n.amplification = a;
                BpPid::new(*n).map_err(invalid(TuningGroup::BpNetwork))?;
            }
        }
        if let Some(d) = tuning.desired_forces {
            next.desired_forces = d;
        }
        if let Some(l) = tuning.force_limit {
            next.force_limit = l;
        }
        if let Some(f) = tuning.friction {
            if f.is_some() && matches!(next.position, PositionLaw::Adaptive(_)) {
                return refuse(TuningGroup::Friction, RetuneCause::NotApplicable);
            }
            if let Some(f) = &f {
                f.validate().map_err(invalid(TuningGroup::Friction))?;
            }
            next.friction = f;
        }
        if let Err(e) = Self::new(next) {
            let group = match e {
                ControlError::InvalidConfig {
                    name: "desired_forces",
                } => TuningGroup::Distribution,
                _ => TuningGroup::ForceLimit,
            };
            return Err(invalid(group)(e));
        }
        self.pending = Some(next);
        Ok(())
    }

    /// Switches to `next` after a step (see [`Self::retune`]); `j0`,
    /// `task_force`, `minimum` and `desired4` are that step's.
    fn apply_retune(
        &mut self,
        next: &HybridConfig,
        j0: &InverseJacobian,
        task_force: &TaskVector,
        minimum: &JointVector,
        desired4: Real,
    ) -> Result<(), ControlError> {
        match (&mut self.feedback, &next.position) {
            (Feedback::Joint(pid), PositionLaw::JointPid(c)) => pid.retune(c.gains)?,
            (Feedback::Networks(networks), PositionLaw::BpNetwork(c)) => {
                for (n, c) in networks.iter_mut().zip(c) {
                    n.retune(c.learning_rate, c.amplification)?;
                }
            }
            // No group retunes the adaptive law (freeze and reset are
            // the controller's methods).
            (Feedback::Adaptive(_), PositionLaw::Adaptive(_)) => {}
            // retune never changes the law's kind.
            _ => return Err(ControlError::InvalidConfig { name: "position" }),
        }
        let mut distributor = next.desired_forces;
        let new4 = distributor
            .distribute(j0, task_force, minimum)
            .map_or(minimum[3], |f| f[3]);
        let step = if next.desired_forces == self.config.desired_forces {
            0.0
        } else {
            new4 - desired4
        };
        self.force_law
            .retune(next.force_law.kv, next.force_law.ki, step)?;
        self.config = *next;
        Ok(())
    }

    /// The validated configuration.
    #[must_use]
    pub fn config(&self) -> &HybridConfig {
        &self.config
    }

    /// The configuration the next step runs with: a pending
    /// [`Self::retune`]'s, else [`Self::config`].
    #[must_use]
    pub fn next_config(&self) -> &HybridConfig {
        self.pending.as_ref().unwrap_or(&self.config)
    }

    /// The adaptive law's estimates θ̂ (`None` for the other laws).
    #[must_use]
    pub fn adaptive_estimates(&self) -> Option<&StructuredVector> {
        match &self.feedback {
            Feedback::Adaptive(a) => Some(a.estimates()),
            _ => None,
        }
    }

    /// Stops (`true`) or restarts the adaptive law's update, keeping its
    /// estimates acting; `false` (nothing done) for the other laws.
    pub fn set_adaptation_frozen(&mut self, frozen: bool) -> bool {
        match &mut self.feedback {
            Feedback::Adaptive(a) => {
                a.set_frozen(frozen);
                true
            }
            _ => false,
        }
    }

    /// Returns the adaptive law's estimates to their start values (the
    /// rest of the state is kept); `false` (nothing done) for the other
    /// laws.
    pub fn reset_adaptation(&mut self) -> bool {
        match &mut self.feedback {
            Feedback::Adaptive(a) => {
                a.reset();
                true
            }
            _ => false,
        }
    }

    /// Back to the state right after [`Self::new`], bit for bit.
    pub fn reset(&mut self) {
        match &mut self.feedback {
            Feedback::Networks(n) => n.iter_mut().for_each(BpPid::reset),
            Feedback::Joint(p) => p.reset(),
            Feedback::Adaptive(a) => a.reset(),
        }
        self.force_law.reset();
        if let Some(o) = &mut self.observer {
            o.reset();
        }
        self.last_limbs = None;
        self.last_command = None;
        self.last_model_forces = None;
        self.pending = None;
    }

    /// One sample period (module docs): `measurement` taken at this sample,
    /// `reference` `(X_d, Ẋ_d, Ẍ_d)` for it; `τ_d` from
    /// [`HybridConfig::desired_forces`].
    ///
    /// # Errors
    /// A [`Fault`], and then no command (module docs, *Failure*).
    pub fn step(
        &mut self,
        measurement: &Measurement,
        reference: &Reference,
    ) -> Result<Command, Fault> {
        let mut distributor = self.config.desired_forces;
        self.step_with(measurement, reference, &mut distributor)
    }

    /// [`Self::step`] with `τ_d` from an external [`ForceDistributor`] (an
    /// optimiser off the no_std path, e.g. pm-sim's clarabel QP) instead of
    /// [`HybridConfig::desired_forces`].
    ///
    /// # Errors
    /// As [`Self::step`].
    pub fn step_with(
        &mut self,
        measurement: &Measurement,
        reference: &Reference,
        distributor: &mut impl ForceDistributor,
    ) -> Result<Command, Fault> {
        let c = &self.config;
        let ts = c.sample_time;
        let m = measurement;
        if !all_finite(m.lengths.as_slice())
            || !all_finite(m.rates.as_slice())
            || !m.force.is_finite()
        {
            return Err(Fault::NonFiniteMeasurement);
        }
        if let Some(v) = &m.vision
            && (!v.height.is_finite() || !all_finite(v.rotation.as_slice()))
        {
            return Err(Fault::NonFiniteMeasurement);
        }
        let r = reference;
        if !all_finite(r.position.as_slice())
            || !all_finite(r.velocity.as_slice())
            || !all_finite(r.acceleration.as_slice())
        {
            return Err(Fault::NonFiniteReference);
        }

        // 1. State, borrowed where the solver left it (not moved out).
        let fk;
        let seen;
        let (limbs, fk_jacobian, fk_iterations, fk_residual) = match c.pose_source {
            PoseSource::ForwardKinematics => {
                fk = match &self.last_limbs {
                    Some(start) => forward_kinematics_from(&c.params, &m.lengths, start, &c.fk),
                    None => forward_kinematics(&c.params, &m.lengths, &c.initial_pose, &c.fk),
                }
                .map_err(Fault::Measurement)?;
                let residual = fk.residual_norm();
                (
                    &fk.limbs,
                    Some(&fk.forward_jacobian),
                    fk.iterations,
                    residual,
                )
            }
            PoseSource::Vision => {
                check_stroke(&c.params, &m.lengths).map_err(Fault::Measurement)?;
                let v = m.vision.ok_or(Fault::VisionMissing)?;
                let x = task_from_rotation_height(&v.rotation, v.height, c.vision_tolerance)
                    .map_err(Fault::Vision)?;
                seen = inverse_kinematics(&c.params, &x).map_err(Fault::Vision)?;
                (&seen, None, 0, (seen.lengths - m.lengths).norm())
            }
        };
        let x = limbs.pose.task;
        self.body.0.update(&c.params, limbs, c.model);
        let bj = &self.body.0;
        let j0 = bj.inverse_jacobian;
        // J_f at the pose: forward kinematics has it from its last iterate.
        let jf = match fk_jacobian {
            Some(jf) => *jf,
            None => forward_jacobian(&j0).map_err(Fault::Measurement)?,
        };
        let xdot = jf * m.rates;

        // Delay compensation's horizon h and the feed-forward's lead time.
        let horizon = if c.delay_compensation {
            c.drive.delay_time(ts)
        } else {
            0.0
        };
        let lag = if c.lag_compensation {
            c.drive.time_constant
        } else {
            0.0
        };
        let lead_time = horizon + lag;

        // The reference must be reachable (in stroke) for every law; the
        // joint PID also tracks its lengths. Checked before any state changes.
        let desired = inverse_kinematics(&c.params, &r.position).map_err(Fault::Reference)?;
        check_stroke(&c.params, &desired.lengths).map_err(Fault::Reference)?;

        // 2a. Feed-forward (eq 33): the model's, or the adaptive law's
        // `Y_b(X_d, Ẋ_d, Ẍ_d) θ̂_b` with its structured regressor at the
        // reference.
        let adaptive = match &self.feedback {
            Feedback::Adaptive(law) => {
                let y = regressor(
                    &desired,
                    &r.velocity,
                    &r.acceleration,
                    &c.params.values().gravity,
                    law.config().smoothing_velocity,
                )
                .map_err(|_| Fault::NonFiniteReference)?;
                let y = structured_regressor(&y);
                Some((y, law.feed_forward(&y), law.friction()))
            }
            _ => None,
        };
        // `M` and `N` only for the observer, which needs them; without it
        // the model's feed-forward is one pass that forms no mass matrix.
        let model = self
            .observer
            .is_some()
            .then(|| (mass_matrix(bj), generalized_gravity(bj, &Wrench::zero())));
        let feed_forward = match (&adaptive, &model, c.feed_forward) {
            (Some((_, ff, _)), _, true) => *ff,
            (None, Some((mass, gravity)), true) => {
                mass * r.acceleration + coriolis_product(bj, &xdot, &r.velocity) + gravity
            }
            (None, None, true) => {
                reference_task_force(bj, &xdot, &r.velocity, &r.acceleration, &Wrench::zero())
                    .map_err(|_| Fault::NonFiniteCommand)?
            }
            (_, _, false) => TaskVector::zeros(),
        };
        // The friction law in effect: the adaptive law's estimates, else the
        // configured table.
        let friction_law = adaptive.as_ref().map(|(_, _, f)| *f).or(c.friction);
        // Limbs 1–3's part of J_0ᵀ (3×3) and limb 4's column.
        let j123t: Mat3 = j0.fixed_rows::<3>(0).transpose();
        let j4: TaskVector = j0.row(3).transpose();
        let j123t_lu = j123t.lu();
        if c.mode == HybridMode::WrenchConsistent && !j123t_lu.is_invertible() {
            return Err(Fault::SingularPositionLimbs);
        }
        let desired_j0 = (friction_law.is_some() || matches!(self.feedback, Feedback::Joint(_)))
            .then(|| inverse_jacobian(&desired));
        let desired_rates = desired_j0.map(|j| j * r.velocity);
        let joint_reference = match self.feedback {
            Feedback::Joint(_) => desired_rates.map(|v| (desired.lengths, v)),
            Feedback::Networks(_) | Feedback::Adaptive(_) => None,
        };
        // The lead's minimum-norm model forces τ_m.
        let model_forces = if lead_time > 0.0 {
            Some(minimum_norm_with(&jf, &feed_forward).map_err(|_| Fault::NonFiniteCommand)?)
        } else {
            None
        };

        // 2b. Feedback (state changes from here on).
        let mut network_gains = [Vector3::zeros(); 3];
        let feedback = match (&mut self.feedback, joint_reference) {
            (Feedback::Networks(networks), _) => {
                let mut u = TaskVector::zeros();
                // Reference and state predicted h ahead with the same
                // acceleration (module docs of `drive`).
                let ahead = r.acceleration * (0.5 * horizon * horizon);
                let r_pred = r.position + r.velocity * horizon + ahead;
                let x_pred = x + xdot * horizon + ahead;
                for (j, network) in networks.iter_mut().enumerate() {
                    let out = network.step(r_pred[j], x_pred[j], ts)?;
                    u[j] = out.output;
                    network_gains[j] = Vector3::new(out.kp, out.ki, out.kd);
                }
                u
            }
            (Feedback::Joint(pid), Some((d_d, v_d))) => {
                let d = (m.lengths + m.rates * horizon)
                    .fixed_rows::<3>(0)
                    .into_owned();
                let d_ref = (d_d + v_d * horizon).fixed_rows::<3>(0).into_owned();
                let rate_error = (v_d - m.rates).fixed_rows::<3>(0).into_owned();
                let out = pid.step_with_rate(&d_ref, &d, &rate_error, ts)?;
                j123t * out.output
            }
            (Feedback::Joint(_), None) => return Err(Fault::NonFiniteReference),
            (Feedback::Adaptive(law), _) => {
                // The error predicted h ahead as for the networks; the
                // shared acceleration term cancels in its rate.
                let e = (r.position - x) + (r.velocity - xdot) * horizon;
                let s = law.sliding(&e, &(r.velocity - xdot));
                let u = law.feedback(&s);
                if let Some((y, _, _)) = &adaptive {
                    law.update(y, &s, ts)?;
                }
                u
            }
        };

        // 2c. Disturbance observer.
        let disturbance = match (&mut self.observer, &model) {
            (Some(observer), Some((mass, gravity))) => observer.update(
                &ObserverInputs {
                    inverse_jacobian: &j0,
                    mass,
                    coriolis: &coriolis_vector(bj, &xdot),
                    gravity,
                    task_rate: &xdot,
                    rates: &m.rates,
                    friction: friction_law.as_ref(),
                },
                ts,
            )?,
            _ => TaskVector::zeros(),
        };
        let position_force = feed_forward + feedback + disturbance;

        // 3. Desired forces.
        let minimum =
            minimum_norm_with(&jf, &position_force).map_err(|_| Fault::NonFiniteCommand)?;
        let (desired_forces, distribution_infeasible) =
            match distributor.distribute(&j0, &position_force, &minimum) {
                Some(forces) => (forces, false),
                None => (minimum, true),
            };
        let preload = null_space(&j0).map_or(0.0, |n| n.dot(&desired_forces));

        // 4. Force law of limb 4.
        let force = self.force_law.step(desired_forces[3], m.force, ts)?;

        // 5. Combination.
        let mut forces = match c.mode {
            HybridMode::PaperSelection => {
                let mut g = desired_forces;
                g[3] = force.output;
                g
            }
            HybridMode::WrenchConsistent => {
                let g123 = j123t_lu
                    .solve(&(position_force - j4 * force.output))
                    .ok_or(Fault::SingularPositionLimbs)?;
                JointVector::new(g123[0], g123[1], g123[2], force.output)
            }
        };

        // 6. Drive-side feed-forward: friction and the lead.
        let friction = match (&friction_law, desired_rates, desired_j0) {
            (Some(f), Some(v_d), Some(j)) => {
                let a_d = j * r.acceleration + acceleration_bias(&desired, &r.velocity);
                Some(friction_feed_forward(f, &v_d, &m.rates, &a_d, horizon))
            }
            _ => None,
        };
        let friction_forces = friction.map_or(JointVector::zeros(), |f| f.forces);
        let mut drive_lead = match (model_forces, self.last_model_forces) {
            (Some(now), Some(before)) => (now - before) * (lead_time / ts),
            _ => JointVector::zeros(),
        };
        if let Some(f) = &friction {
            drive_lead += f.rate_of_change * lag;
        }
        forces += friction_forces + drive_lead;

        // 7. Limits.
        let mut slew_limited = false;
        if let (Some(rate), Some(previous)) = (c.slew_rate, self.last_command) {
            let step = rate * ts;
            for i in 0..4 {
                let limited = saturate(forces[i], previous[i] - step, previous[i] + step);
                slew_limited |= limited != forces[i];
                forces[i] = limited;
            }
        }
        let mut saturated = [false; 4];
        for i in 0..4 {
            let limited = saturate(forces[i], -c.force_limit[i], c.force_limit[i]);
            saturated[i] = limited != forces[i];
            forces[i] = limited;
        }
        if !all_finite(forces.as_slice()) {
            return Err(Fault::NonFiniteCommand);
        }
        self.last_limbs = Some(*limbs);
        self.last_command = Some(forces);
        self.last_model_forces = model_forces;
        if let Some(o) = &mut self.observer {
            o.record(&forces);
        }
        if let Some(next) = self.pending.take() {
            self.apply_retune(&next, &j0, &position_force, &minimum, desired_forces[3])?;
        }
        Ok(Command {
            forces,
            status: Status {
                task: x,
                task_rate: xdot,
                task_error: r.position - x,
                fk_iterations,
                fk_residual,
                feed_forward,
                feedback,
                position_force,
                desired_forces,
                preload,
                distribution_infeasible,
                force_law: force.output,
                force_error: force.error,
                network_gains,
                saturated,
                slew_limited,
                friction_feed_forward: friction_forces,
                drive_lead,
                disturbance,
                estimates: self.adaptive_estimates().copied(),
            },
        })
    }
}
