//! The plant: the exact dynamic model (SPEC §4) driven through four drives,
//! with friction, sensors and a cutting load. Our SimMechanics.
//!
//! ## State
//! `x = [X (3), Ẋ (3), f_a (4)]`: task coordinates, their rates, and each
//! drive's actual force `f_a` (the output of its force loop).
//!
//! ## Per limb
//! * **Drive**: the command `u` (held over the sample period) is limited to
//!   `±force_limit`, and the drive's force follows it through a first-order
//!   lag `T_a ḟ_a = sat(u) − f_a` (`T_a = 0`: `f_a = sat(u)` at once).
//! * **Friction** in the screw and joints, opposing the limb rate:
//!   `f_fr = c_v ḋ + F_c tanh(ḋ / v_s)` (viscous plus Coulomb, smoothed over
//!   `v_s` so the right-hand side stays smooth for the integrators): the law
//!   of [`pm_core::friction`], which the identification and the
//!   controller's compensation use too.
//! * A plant whose friction is not its table's (issue 37, the plant only:
//!   the controller and the identification keep the law above): a Stribeck
//!   curve on the Coulomb term, `F(ḋ) = F_c + (F_s − F_c) exp(−(ḋ/v_st)²)`
//!   ([`Stribeck`]), and coefficients that drift during the run, scaled
//!   linearly from `from` to `to` ([`FrictionDrift`]). Without either the
//!   law is the shared one, bit for bit. (Pre-sliding, a bristle state, is
//!   not modelled.)
//! * The force that reaches the mechanism along `s_i` is `τ_i = f_a − f_fr`;
//!   that is what limb 4's load cell measures.
//!
//! Then `Ẍ = M⁻¹ (J_0ᵀ τ − C Ẋ − N)` of the exact model, with the plant's own
//! parameters (which may differ from the controller's: payload error) and
//! the cutting wrench at time t.
//!
//! ## Sensors (seeded: a run repeats bit for bit)
//! * encoders: `d` quantised to `encoder_resolution` (0: exact);
//! * rates: the drives' velocity estimate, modelled as `ḋ` plus white noise;
//! * limb 4's force: `τ_4` plus white noise and an offset;
//! * vision (paper §5): the rotation `R` perturbed by a small random
//!   rotation `Rot(x, n_α) Rot(y, n_β)` and the height with noise.
//!
//! [`sampled`]: the plant as a sampled controller sees it (measurement,
//! held command, computation delay), the one stepped API of the scenario
//! runner and of `pmech.Plant`.

pub mod sampled;

use crate::integrators::{AdaptiveOptions, DormandPrince5, FixedStep, System};
use core::cell::RefCell;
use core::num::NonZeroUsize;
use nalgebra::SVector;
use pm_core::control::hybrid::{Measurement, VisionPose};
use pm_core::dynamics::{BodyJacobians, Model, Wrench, body_jacobians, forward_dynamics};
use pm_core::friction::LimbFriction;
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::inverse_jacobian;
use pm_core::pose::pose;
use pm_core::{DynamicsError, JointVector, Mat3, Params, Real, TaskVector, Vec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Length of the plant state `[X, Ẋ, f_a]`.
pub const STATE: usize = 10;
/// The plant state vector.
pub type State = SVector<Real, STATE>;

/// The drives (per limb, identical).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveConfig {
    /// Force-loop time constant `T_a` (s; 0 = ideal drive).
    pub time_constant: Real,
    /// Force limit of the drive (N).
    pub force_limit: Real,
}

/// Friction per limb (the same on every limb), by the law of
/// [`pm_core::friction`] without an offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionConfig {
    /// Viscous coefficient `c_v` (N·s/m).
    pub viscous: Real,
    /// Coulomb force `F_c` (N).
    pub coulomb: Real,
    /// Smoothing velocity `v_s` of the Coulomb term (m/s, > 0).
    pub smoothing_velocity: Real,
    /// A Stribeck curve on the Coulomb term (`None`: `F_c` at every speed).
    pub stribeck: Option<Stribeck>,
    /// A drift of the coefficients during the run (`None`: constant).
    pub drift: Option<FrictionDrift>,
}

/// A Stribeck curve (module docs): the breakaway force at rest is
/// `F_s = static_ratio · F_c` and falls to `F_c` over the Stribeck velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stribeck {
    /// `F_s / F_c` (≥ 1).
    pub static_ratio: Real,
    /// The Stribeck velocity `v_st` (m/s, > 0).
    pub velocity: Real,
}

/// Friction that drifts during a run (module docs): the viscous and
/// Coulomb coefficients times `from + (to − from) min(t / duration, 1)`,
/// `t` the plant's time since its first sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionDrift {
    /// The scale at t = 0 (≥ 0).
    pub from: Real,
    /// The scale from `duration` on (≥ 0).
    pub to: Real,
    /// The ramp's length (s, > 0).
    pub duration: Real,
}

impl FrictionConfig {
    /// The scale of the coefficients at the plant's time `t` (s): 1
    /// without a drift.
    #[must_use]
    pub fn scale_at(&self, t: Real) -> Real {
        self.drift.map_or(1.0, |d| {
            d.from + (d.to - d.from) * (t / d.duration).clamp(0.0, 1.0)
        })
    }

    /// The plant's friction force opposing the limb rate `rate` (m/s) at
    /// its time `t` (s, module docs): the shared law of [`Self::limb`]
    /// without a Stribeck curve or a drift.
    #[must_use]
    pub fn force(&self, rate: Real, t: Real) -> Real {
        let law = self.limb();
        let base = match self.stribeck {
            None => law.force(rate, self.smoothing_velocity),
            Some(st) => {
                let breakaway = self.coulomb
                    * (1.0 + (st.static_ratio - 1.0) * libm::exp(-(rate / st.velocity).powi(2)));
                self.viscous * rate + breakaway * libm::tanh(rate / self.smoothing_velocity)
            }
        };
        match self.drift {
            None => base,
            Some(_) => self.scale_at(t) * base,
        }
    }

    /// One limb's friction as the shared law's parameters (`f_0 = 0`).
    #[must_use]
    pub fn limb(&self) -> LimbFriction {
        LimbFriction {
            viscous: self.viscous,
            coulomb: self.coulomb,
            offset: 0.0,
        }
    }

    /// Viscous and Coulomb friction scaled by `factor` (e.g. 1.3: a plant
    /// whose friction is 30 % above the controller's model).
    #[must_use]
    pub fn scaled(self, factor: Real) -> Self {
        Self {
            viscous: self.viscous * factor,
            coulomb: self.coulomb * factor,
            ..self
        }
    }
}

/// Sensor models.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorConfig {
    /// Encoder resolution (m; 0 = exact).
    pub encoder_resolution: Real,
    /// Standard deviation of the rate estimate's noise (m/s).
    pub rate_noise: Real,
    /// Standard deviation of limb 4's force-sensor noise (N).
    pub force_noise: Real,
    /// Constant offset of limb 4's force sensor (N).
    pub force_offset: Real,
    /// Standard deviation of the vision sensor's angle noise (rad).
    pub vision_angle_noise: Real,
    /// Standard deviation of the vision sensor's height noise (m).
    pub vision_height_noise: Real,
    /// Seed of the sensor noise.
    pub seed: u64,
}

/// An external wrench profile on the platform at A (base frame): a milling
/// force with its tooth-passing harmonic,
/// `f(t) = f_mean (1 + a sin(2π f_tooth t))`, applied at the tool tip, a
/// distance `tool_length` below A along the platform's −w axis (so it also
/// exerts a moment about A).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CuttingLoad {
    /// Mean cutting force in the base frame (N).
    pub mean_force: Vec3,
    /// Relative amplitude `a` of the tooth-passing harmonic.
    pub harmonic: Real,
    /// Tooth-passing frequency (Hz): spindle speed × teeth / 60.
    pub tooth_frequency: Real,
    /// Distance from A to the tool tip along −w (m).
    pub tool_length: Real,
}

impl CuttingLoad {
    /// A finishing cut: 150 N of thrust along +z (the workpiece pushes the
    /// tool back up), 60 N of feed force along x, a 40 % harmonic at 400 Hz
    /// (6000 rpm, 4 teeth), the tool tip 0.15 m below A.
    #[must_use]
    pub fn finishing() -> Self {
        Self {
            mean_force: Vec3::new(60.0, 0.0, 150.0),
            harmonic: 0.4,
            tooth_frequency: 400.0,
            tool_length: 0.15,
        }
    }

    /// The wrench at time `t` for the platform rotation `rotation`.
    #[must_use]
    pub fn wrench(&self, t: Real, rotation: &Mat3) -> Wrench {
        let scale =
            1.0 + self.harmonic * libm::sin(2.0 * core::f64::consts::PI * self.tooth_frequency * t);
        let force = self.mean_force * scale;
        let arm = rotation * Vec3::new(0.0, 0.0, -self.tool_length);
        Wrench {
            force,
            moment: arm.cross(&force),
        }
    }
}

/// How the plant is integrated over one sample period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Integration {
    /// A fixed-step method with `substeps` steps per period.
    Fixed {
        /// The method.
        method: FixedStep,
        /// Steps per sample period.
        substeps: NonZeroUsize,
    },
    /// Dormand–Prince 5(4) with error control.
    Adaptive {
        /// Relative tolerance.
        rtol: Real,
        /// Absolute tolerance.
        atol: Real,
    },
}

/// Everything about the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantConfig {
    /// The plant's true parameters.
    pub params: Params,
    /// Drives.
    pub drive: DriveConfig,
    /// Friction.
    pub friction: FrictionConfig,
    /// Sensors.
    pub sensors: SensorConfig,
    /// Optional cutting load.
    pub cutting: Option<CuttingLoad>,
    /// Integration over a sample period.
    pub integration: Integration,
    /// Optional change of the platform's payload during the run (a tool
    /// change).
    pub payload_step: Option<PayloadStep>,
}

/// A payload added to the platform at a time (a tool change): from the
/// first sample period that starts at or after `time`, the platform's mass
/// is `m + mass` and its inertia about A is scaled by `(m + mass) / m` (the
/// payload distributed as the platform is, its centre of mass at A, as
/// [`crate::scenario::payload_params`] scales them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadStep {
    /// When (s).
    pub time: Real,
    /// Added mass (kg; negative removes, the platform's mass must stay
    /// positive).
    pub mass: Real,
}

impl PayloadStep {
    /// The model after the step.
    ///
    /// # Errors
    /// [`PlantError::InvalidConfig`] (`payload_step`) for a non-finite time
    /// or mass, or a platform mass that would not stay positive.
    pub fn apply(&self, params: &Params) -> Result<Params, PlantError> {
        let mut v = *params.values();
        let scale = (v.platform_mass + self.mass) / v.platform_mass;
        if !(self.time.is_finite() && self.mass.is_finite() && scale > 0.0) {
            return Err(PlantError::InvalidConfig("payload_step"));
        }
        v.platform_mass += self.mass;
        v.platform_inertia *= scale;
        Params::new(v).map_err(|_| PlantError::InvalidConfig("payload_step"))
    }
}

/// Why the plant could not advance.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The dynamics failed (the platform left the representable workspace,
    /// a limb degenerated, or the state became non-finite).
    #[error("plant dynamics: {0}")]
    Dynamics(#[from] DynamicsError),
    /// The adaptive integrator could not reach the end of the period.
    #[error("adaptive integration failed: {0}")]
    Integration(&'static str),
    /// A configuration value is out of range.
    #[error("plant configuration `{0}` is out of range")]
    InvalidConfig(&'static str),
    /// A drive command that is not finite (NaN or infinite).
    #[error("the drive command is not finite")]
    NonFiniteCommand,
}

/// True limb lengths, rates and transmitted forces `(d, ḋ, τ)` (m, m/s, N).
pub type Joints = (JointVector, JointVector, JointVector);

/// The plant's right-hand side for a held command over one period.
struct Dynamics<'a> {
    config: &'a PlantConfig,
    /// The true parameters over this period (the payload step's after it).
    params: &'a Params,
    command: JointVector,
    /// The dynamics at the evaluated state, rebuilt in place by every
    /// evaluation ([`BodyJacobians::update`]; no 1.7 kB value copied out).
    /// A cell because an evaluation has `&self`; none is reentrant.
    body: RefCell<BodyJacobians>,
}

/// Force transmitted to the mechanism per limb at the plant's time `t`,
/// `τ = f_a − f_fr(ḋ, t)`.
fn transmitted(
    config: &PlantConfig,
    f_a: &JointVector,
    rates: &JointVector,
    t: Real,
) -> JointVector {
    let fr = &config.friction;
    JointVector::from_fn(|i, _| f_a[i] - fr.force(rates[i], t))
}

impl<'a> Dynamics<'a> {
    fn new(config: &'a PlantConfig, params: &'a Params, command: JointVector) -> Self {
        Self {
            config,
            params,
            command,
            body: RefCell::new(BodyJacobians::ZERO),
        }
    }
}

fn split(x: &State) -> (TaskVector, TaskVector, JointVector) {
    (
        x.fixed_rows::<3>(0).into_owned(),
        x.fixed_rows::<3>(3).into_owned(),
        x.fixed_rows::<4>(6).into_owned(),
    )
}

impl System<STATE> for Dynamics<'_> {
    type Error = PlantError;

    fn derivative(&self, t: Real, x: &State) -> Result<State, PlantError> {
        let (task, task_rate, f_a) = split(x);
        let params = self.params;
        let limbs = inverse_kinematics(params, &task).map_err(DynamicsError::from)?;
        let mut bj = self.body.borrow_mut();
        bj.update(params, &limbs, Model::Exact);
        let rates = bj.inverse_jacobian * task_rate;
        let tau = transmitted(self.config, &f_a, &rates, t);
        let wrench = match &self.config.cutting {
            Some(c) => c.wrench(t, &limbs.pose.rotation),
            None => Wrench::zero(),
        };
        let acceleration = forward_dynamics(&bj, &task_rate, &tau, &wrench)?;
        let limit = self.config.drive.force_limit;
        let target = self.command.map(|u| u.clamp(-limit, limit));
        let drive_rate = if self.config.drive.time_constant > 0.0 {
            (target - f_a) * self.config.drive.time_constant.recip()
        } else {
            JointVector::zeros()
        };
        let mut dx = State::zeros();
        dx.fixed_rows_mut::<3>(0).copy_from(&task_rate);
        dx.fixed_rows_mut::<3>(3).copy_from(&acceleration);
        dx.fixed_rows_mut::<4>(6).copy_from(&drive_rate);
        Ok(dx)
    }
}

/// The true parameters at `time`: `nominal`, or `stepped`'s after its time
/// (a period that starts at it counts as after).
fn params_at<'a>(
    stepped: &'a Option<(Real, Params)>,
    nominal: &'a Params,
    time: Real,
) -> &'a Params {
    match stepped {
        Some((at, after)) if time >= at - 1e-12 => after,
        _ => nominal,
    }
}

/// What an encoder of resolution `resolution` (m; 0: exact) reads for the
/// lengths `lengths`: each quantised to the nearest multiple.
#[must_use]
pub fn encoder_reading(lengths: &JointVector, resolution: Real) -> JointVector {
    if resolution > 0.0 {
        lengths.map(|d| (d / resolution).round() * resolution)
    } else {
        *lengths
    }
}

/// The plant: configuration, state, time, the noise generator and the
/// adaptive integrator's memory.
#[derive(Debug, Clone)]
pub struct Plant {
    config: PlantConfig,
    state: State,
    time: Real,
    rng: ChaCha8Rng,
    adaptive: Option<DormandPrince5<STATE>>,
    /// The payload step's time and the parameters after it.
    stepped: Option<(Real, Params)>,
}

impl Plant {
    /// A plant at rest at `x`, drives holding the forces `f_a` (N).
    ///
    /// # Errors
    /// [`PlantError::InvalidConfig`] for out-of-range settings;
    /// [`PlantError::Dynamics`] if `x` is not a valid pose.
    pub fn new(config: PlantConfig, x: &TaskVector, f_a: &JointVector) -> Result<Self, PlantError> {
        let nonneg = |v: Real| v.is_finite() && v >= 0.0;
        let c = &config;
        if !nonneg(c.drive.time_constant) {
            return Err(PlantError::InvalidConfig("drive.time_constant"));
        }
        if !(c.drive.force_limit.is_finite() && c.drive.force_limit > 0.0) {
            return Err(PlantError::InvalidConfig("drive.force_limit"));
        }
        if !(nonneg(c.friction.viscous) && nonneg(c.friction.coulomb)) {
            return Err(PlantError::InvalidConfig("friction"));
        }
        if !(c.friction.smoothing_velocity.is_finite() && c.friction.smoothing_velocity > 0.0) {
            return Err(PlantError::InvalidConfig("friction.smoothing_velocity"));
        }
        if let Some(st) = c.friction.stribeck
            && !(st.static_ratio.is_finite()
                && st.static_ratio >= 1.0
                && st.velocity.is_finite()
                && st.velocity > 0.0)
        {
            return Err(PlantError::InvalidConfig("friction.stribeck"));
        }
        if let Some(d) = c.friction.drift
            && !(nonneg(d.from) && nonneg(d.to) && d.duration.is_finite() && d.duration > 0.0)
        {
            return Err(PlantError::InvalidConfig("friction.drift"));
        }
        let s = &c.sensors;
        if ![
            s.encoder_resolution,
            s.rate_noise,
            s.force_noise,
            s.vision_angle_noise,
            s.vision_height_noise,
        ]
        .into_iter()
        .all(nonneg)
            || !s.force_offset.is_finite()
        {
            return Err(PlantError::InvalidConfig("sensors"));
        }
        let adaptive = match c.integration {
            Integration::Adaptive { rtol, atol } => Some(
                DormandPrince5::new(AdaptiveOptions::with_tolerances(rtol, atol))
                    .map_err(|_| PlantError::InvalidConfig("integration"))?,
            ),
            Integration::Fixed { .. } => None,
        };
        inverse_kinematics(&c.params, x).map_err(DynamicsError::from)?;
        let stepped = match &c.payload_step {
            Some(p) => Some((p.time, p.apply(&c.params)?)),
            None => None,
        };
        let mut state = State::zeros();
        state.fixed_rows_mut::<3>(0).copy_from(x);
        state.fixed_rows_mut::<4>(6).copy_from(f_a);
        Ok(Self {
            rng: ChaCha8Rng::seed_from_u64(config.sensors.seed),
            config,
            state,
            time: 0.0,
            adaptive,
            stepped,
        })
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &PlantConfig {
        &self.config
    }

    /// The true parameters now: the configuration's, or after a
    /// [`PayloadStep`] that is due, the stepped ones.
    #[must_use]
    pub fn params(&self) -> &Params {
        params_at(&self.stepped, &self.config.params, self.time)
    }

    /// Simulation time (s).
    #[must_use]
    pub fn time(&self) -> Real {
        self.time
    }

    /// True task coordinates `X`.
    #[must_use]
    pub fn task(&self) -> TaskVector {
        split(&self.state).0
    }

    /// True task rates `Ẋ`.
    #[must_use]
    pub fn task_rate(&self) -> TaskVector {
        split(&self.state).1
    }

    /// Drive forces `f_a` (N).
    #[must_use]
    pub fn drive_forces(&self) -> JointVector {
        split(&self.state).2
    }

    /// True limb lengths and rates (m, m/s).
    ///
    /// # Errors
    /// [`PlantError::Dynamics`] if the state is not a valid pose.
    pub fn joints(&self) -> Result<(JointVector, JointVector), PlantError> {
        let (task, rate, _) = split(&self.state);
        let limbs = inverse_kinematics(self.params(), &task).map_err(DynamicsError::from)?;
        Ok((limbs.lengths, inverse_jacobian(&limbs) * rate))
    }

    /// Forces transmitted to the mechanism, `τ = f_a − f_fr` (N).
    ///
    /// # Errors
    /// As [`Self::joints`].
    pub fn transmitted_forces(&self) -> Result<JointVector, PlantError> {
        Ok(self.joint_forces()?.2)
    }

    /// [`Self::joints`] and [`Self::transmitted_forces`] from one inverse
    /// kinematics: `(lengths, rates, τ)`.
    ///
    /// # Errors
    /// As [`Self::joints`].
    pub fn joint_forces(&self) -> Result<Joints, PlantError> {
        let (lengths, rates) = self.joints()?;
        Ok((
            lengths,
            rates,
            transmitted(&self.config, &self.drive_forces(), &rates, self.time),
        ))
    }

    /// Total energy of the mechanism, kinetic plus gravitational (J).
    ///
    /// # Errors
    /// As [`Self::joints`].
    pub fn mechanical_energy(&self) -> Result<Real, PlantError> {
        let (task, rate, _) = split(&self.state);
        let params = self.params();
        let limbs = inverse_kinematics(params, &task).map_err(DynamicsError::from)?;
        let bj = body_jacobians(params, &limbs, Model::Exact);
        Ok(pm_core::dynamics::kinetic_energy(&bj, &rate)
            + pm_core::dynamics::potential_energy(params, &limbs))
    }

    /// The right-hand side `ẋ = f(t, x)` at the current state and time under
    /// the held command `command` (what the integrators evaluate).
    ///
    /// # Errors
    /// As [`Self::advance`].
    pub fn derivative(&self, command: &JointVector) -> Result<State, PlantError> {
        let dynamics = Dynamics::new(&self.config, self.params(), *command);
        dynamics.derivative(self.time, &self.state)
    }

    fn gaussian(&mut self, sigma: Real) -> Real {
        if sigma > 0.0 {
            let n: Real = StandardNormal.sample(&mut self.rng);
            sigma * n
        } else {
            0.0
        }
    }

    /// What the sensors deliver now (draws sensor noise).
    ///
    /// # Errors
    /// As [`Self::joints`].
    pub fn measure(&mut self) -> Result<Measurement, PlantError> {
        Ok(self.measure_with_truth()?.0)
    }

    /// [`Self::measure`] and the true `(lengths, rates, τ)` of
    /// [`Self::joint_forces`] it was made from, from one inverse kinematics.
    ///
    /// # Errors
    /// As [`Self::joints`].
    pub fn measure_with_truth(&mut self) -> Result<(Measurement, Joints), PlantError> {
        let (task, _, _) = split(&self.state);
        let truth = self.joint_forces()?;
        let (lengths, rates, tau) = truth;
        let s = self.config.sensors;
        let lengths = encoder_reading(&lengths, s.encoder_resolution);
        let mut noisy_rates = rates;
        for r in noisy_rates.iter_mut() {
            *r += self.gaussian(s.rate_noise);
        }
        let force = tau[3] + s.force_offset + self.gaussian(s.force_noise);
        let (na, nb) = (
            self.gaussian(s.vision_angle_noise),
            self.gaussian(s.vision_height_noise),
        );
        let nbeta = self.gaussian(s.vision_angle_noise);
        let true_pose = pose(&task).map_err(DynamicsError::from)?;
        let perturbation = pose(&TaskVector::new(0.0, na, nbeta))
            .map_err(DynamicsError::from)?
            .rotation;
        let measurement = Measurement {
            lengths,
            rates: noisy_rates,
            force,
            vision: Some(VisionPose {
                rotation: true_pose.rotation * perturbation,
                height: task[0] + nb,
            }),
        };
        Ok((measurement, truth))
    }

    /// Integrates one sample period `ts` with the command `command` held
    /// (zero-order hold). With an ideal drive (`T_a = 0`) the drive force
    /// jumps to the limited command at the start of the period.
    ///
    /// # Errors
    /// [`PlantError`]; the state is then unchanged.
    pub fn advance(&mut self, command: &JointVector, ts: Real) -> Result<(), PlantError> {
        let mut start = self.state;
        if self.config.drive.time_constant == 0.0 {
            let limit = self.config.drive.force_limit;
            start
                .fixed_rows_mut::<4>(6)
                .copy_from(&command.map(|u| u.clamp(-limit, limit)));
        }
        let params = params_at(&self.stepped, &self.config.params, self.time);
        let dynamics = Dynamics::new(&self.config, params, *command);
        let (t0, t1) = (self.time, self.time + ts);
        let next = match (&self.config.integration, &mut self.adaptive) {
            (Integration::Fixed { method, substeps }, _) => {
                method.integrate(&dynamics, t0, &start, t1, *substeps)?
            }
            (Integration::Adaptive { .. }, Some(solver)) => solver
                .integrate(&dynamics, t0, &start, t1)
                .map_err(|e| match e {
                    crate::integrators::AdaptiveError::System(p) => p,
                    _ => PlantError::Integration("step size underflow or step cap"),
                })?,
            (Integration::Adaptive { .. }, None) => {
                return Err(PlantError::InvalidConfig("integration"));
            }
        };
        if next.iter().any(|v| !v.is_finite()) {
            return Err(PlantError::Dynamics(DynamicsError::NotFinite));
        }
        self.state = next;
        self.time = t1;
        Ok(())
    }
}
