//! Online adaptive position law: the model feed-forward's parameters
//! adapted along the motion (Slotine & Li 1987, with the regressor at the
//! reference as in Sadegh & Horowitz 1990), on the structured parameters θ
//! of [`crate::regressor`] (the platform, one lower and one upper sublimb,
//! per-limb friction: what a params file holds), projected onto physically
//! meaningful values after every update.
//!
//! ## The law
//! With `e = X_d − X`, the reference velocity `Ẋ_r = Ẋ_d + Λ e` and the
//! reference-velocity error `s = Ẋ_r − Ẋ = ė + Λ e` (task space):
//!
//! * task force `u_p = Y_b(X_d, Ẋ_d, Ẍ_d) θ̂_b + K_D s` (eq 33's
//!   feed-forward with the adapted bodies, PD-like feedback on `s`),
//! * drive-side friction `f̂_fr,i = c_v,i v_i + F_c,i tanh(v_i / v_s) + f_0,i`
//!   from the adapted friction θ̂_f ([`super::friction`]'s law and rate
//!   `v`),
//! * adaptation `dθ̂/dt = Γ Y_Sᵀ s`, then the projection below,
//!
//! where `Y_S = Y S` ([`crate::regressor::structured_regressor`]) is the
//! structured regressor of the exact model evaluated on the **reference**
//! `(X_d, Ẋ_d, Ẍ_d)`, `Y_b` its body columns and `J_0(X_d)ᵀ Φ(ḋ_d)` its
//! friction columns. `K_D`, `Λ` diagonal. Slotine–Li's regressor
//! `Y(X, Ẋ, Ẋ_r, Ẍ_r)` would need the Coriolis matrix's bilinear form,
//! which a parallel mechanism's projected dynamics do not give in closed
//! form; the desired-compensation form uses `Y` at the reference, which is
//! noise-free and known ahead (the measured rates' noise then enters the
//! update only through `s`, unbiased), and is stable for gains that
//! dominate the model's variation along the tracking error (Sadegh &
//! Horowitz, *Stability and robustness analysis of a class of adaptive
//! controllers for robotic manipulators*, IJRR 9(3), 1990).
//!
//! ## The gain design ([`AdaptiveConfig::design`])
//! `K_D = 3 ω M_jj` and `Λ = ω` per task coordinate (`M` the paper model's
//! mass matrix at the design pose, as [`super::gains`]): the proportional
//! and derivative gains of the triple-pole PID design at `ω`,
//! `k_p = K_D Λ = 3 M ω²`, `k_d = 3 M ω`; the adaptation takes the
//! integral's place. The adaptation gain is diagonal,
//! `Γ_jj = γ σ_j²` with `σ_j` the parameter's scale (its start value's
//! magnitude, at least [`ParameterScale`]'s floor of its kind): a
//! parameter error of one scale that makes a task force of magnitude `F`
//! at the reference decays with a rate near `γ F² / K_D`, so `γ`
//! ([`DEFAULT_ADAPTATION_RATE`]) sets how
//! fast the dominant, well-excited parameters adapt and the weakly
//! excited ones adapt in proportion to the force they make.
//!
//! A body's six inertia entries adapt in the coordinates of its
//! second-moment matrix `Σ = ½ tr(I) 1 − I` (the projection's
//! coordinates, below): their slots of [`AdaptiveConfig::gain`] are the
//! diagonal gain on `(Σ_xx, Σ_xy, Σ_xz, Σ_yy, Σ_yz, Σ_zz)`, the update is
//! `dΣ/dt = Γ_Σ Y_Σᵀ s` with `Y_Σ` the regressor's columns in those
//! coordinates (`I = tr(Σ) 1 − Σ` is linear), and the design makes `Γ_Σ`
//! isotropic in the Frobenius norm, `g_b (1, ½, ½, 1, ½, 1)` (an
//! off-diagonal entry counts twice in `‖Σ‖_F`), with
//! `g_b = γ · INERTIA_RATE_FACTOR · s_b²`, `s_b` the body's start
//! `tr Σ` (at least [`ParameterScale::inertia`]). Then the eigenvalue
//! clipping of the projection is the exact nearest point in the
//! Lyapunov function's metric `Γ⁻¹`, which a projection needs to never
//! increase the parameter error. A diagonal gain on the entries of `I`
//! (this law's first version) made the clipping an oblique projection:
//! with the limbs' slender sublimbs, whose true `Σ` has two eigenvalues
//! of 10⁻⁵–3·10⁻⁴ kg·m² against 0.08, on the boundary of the set, it
//! biased the limbs' spin inertia by 8 % along the identification's
//! excitation (module tests, `tests/adaptive_convergence.rs`).
//! [`DEFAULT_ADAPTATION_RATE`] puts the platform's mass (its weight,
//! 125 N, on z) near 20 /s. The inertias make torque only through the
//! angular accelerations (about 1 rad/s² on eq 44, where the masses carry
//! `g`), so at the same γ they would adapt at ~10⁻³ /s, i.e. not at all
//! within a run; the platform's inertia gain carries
//! [`INERTIA_RATE_FACTOR`] = 10³. The sublimbs' do not: what changes in
//! service (a tool, a fixture, a spindle) sits on the platform, the limbs
//! come identified from the params file, and adapting them as fast lets
//! them soak up the platform's change along directions their projection
//! then fights (the limbs' spin inertia ends 29–46 % off along the
//! excitation, against 0.1 % with factor 1).
//! Measured on the ideal plant with a +50 % payload (worst-limb joint RMS
//! over [3, 5] s, `tests/adaptive_law.rs`): 1.77·10⁻⁶ m, the same law
//! started from the true model 1.64·10⁻⁶ m; with the sublimbs' factor
//! 10³ too, 1.01·10⁻⁶ and 9.0·10⁻⁷ m (tracking gains what estimation
//! loses). In the first version (diagonal gains on `I`'s entries, all
//! bodies ×10³) the platform factor gave 1: 1.4·10⁻⁶ m, 10²: 9.8·10⁻⁷,
//! 10³: 6.3·10⁻⁷, 10⁴: 8.4·10⁻⁷, and γ was not the lever: 0.25–4 gave
//! 1.4–1.6·10⁻⁶ m, 16 gave 4.9·10⁻⁶ and 64 7.2·10⁻⁵ (the mass then adapts
//! faster than the 80 rad/s loop).
//!
//! As an estimator, a slower adaptation is better: along the
//! identification's excitation with a +50 % payload (ideal plant,
//! `tests/adaptive_convergence.rs`), γ = 1 brings every identifiable base
//! parameter within 3.4 % of the truth in 150 s; the default γ = 4
//! leaves platform.ixx's combination 6.3 % off after 600 s (the
//! estimates then follow the sampled-data residual).
//!
//! ## The projection (after every update)
//! 1. a box `θ_min ≤ θ̂ ≤ θ_max` ([`AdaptiveConfig::lower`],
//!    [`AdaptiveConfig::upper`]; by default the start ± [`DEFAULT_RANGE`]
//!    scales, and unbounded (±∞) for the inertia entries, which step 3
//!    bounds), which bounds the estimates whatever the noise;
//! 2. masses at least [`MASS_FLOOR`] of their start value, viscous and
//!    Coulomb friction non-negative (offsets are free), the upper
//!    sublimb's centre of mass on the limb within
//!    [`AdaptiveConfig::com_reach`] of `A_i` (SPEC: `0 ≤ e_2 ≤
//!    stroke_min`, first moment `−m_2 e_2`), so a small mass estimate does
//!    not carry a first moment that only a huge inertia could make
//!    consistent;
//! 3. each body's pseudo-inertia `J = [[Σ, h], [hᵀ, m]] ⪰ 0`
//!    (`Σ = ½ tr(I_O) 1 − I_O`, `h = m c`; Wensing, Kim & Slotine 2017) —
//!    physically consistent inertia: with `m > 0` that is
//!    `Σ_c = Σ − h hᵀ / m ⪰ 0` (the second moments about the centre of
//!    mass), kept in `{Σ_c ⪰ INERTIA_FLOOR · 1, tr Σ_c ≤ T_b}` with
//!    `T_b` = [`AdaptiveConfig::inertia_bound`] (by default
//!    `(1 + DEFAULT_RANGE) s_b`): the nearest point in the Frobenius norm,
//!    by projecting `Σ_c`'s eigenvalues onto `{λ ≥ floor, Σ λ ≤ T_b}`
//!    (exact for a set that only constrains the eigenvalues). The
//!    platform: `h = 0`; the upper sublimb: `h = (0, 0, m_2 c_z)`, mass
//!    and first moment kept; the lower sublimb, whose mass never enters:
//!    `Σ` itself, which is what a mass large enough needs. The
//!    eigen-decomposition runs only for a body outside its set.
//!
//! Steps 1–2 act on the other coordinates than step 3 (with the default
//! unbounded inertia box), so for the platform and the lower sublimb the
//! whole projection is the exact nearest point in the `Γ⁻¹` metric; the
//! upper sublimb's step 3 keeps the mass and first moment that step 2
//! left, nearest for those. A finite inertia box, if configured, applies
//! first, and step 3 may then move an entry beyond it: never beyond
//! `tr Σ_c ≤ T_b`, i.e. every `|I_c,jk| ≤ 2 T_b`. Masses, first moments
//! and friction always end inside their boxes.
//!
//! ## Freeze and reset
//! [`AdaptiveLaw::set_frozen`] stops the update (the estimates keep
//! acting); [`AdaptiveLaw::reset`] returns to the start values.

use super::ControlError;
use super::friction::{DEFAULT_SMOOTHING_VELOCITY, FrictionCompensation};
use super::gains::design_mass_matrix;
use crate::friction::LimbFriction;
use crate::regressor::{
    STRUCTURED, STRUCTURED_FRICTION_OFFSET, StructuredRegressor, StructuredVector,
    structured_parameters,
};
use crate::{LIMBS, Mat3, Params, Real, TaskVector, Vec3};

/// Default adaptation rate γ (module docs, *The gain design*).
pub const DEFAULT_ADAPTATION_RATE: Real = 4.0;
/// Factor on the adaptation gain of the inertia entries (module docs, *The
/// gain design*).
pub const INERTIA_RATE_FACTOR: Real = 1e3;
/// First θ entry of each body's six inertia entries `(xx, xy, xz, yy, yz,
/// zz)`: the platform, the lower and the upper sublimb.
const INERTIA_AT: [usize; 3] = [1, 8, 16];
/// Whether slot `k` of a body's six is on the diagonal.
const DIAGONAL: [bool; 6] = [true, false, false, true, false, true];
/// Default half-width of the box around the start values, in scales.
pub const DEFAULT_RANGE: Real = 5.0;
/// Smallest mass, as a fraction of the start value.
pub const MASS_FLOOR: Real = 0.01;
/// Smallest eigenvalue of a body's `Σ_c = Σ − h hᵀ/m` (kg·m²).
pub const INERTIA_FLOOR: Real = 1e-9;

/// Floors of the parameter scales `σ_j` by kind (module docs): a start
/// value smaller than these (a zero product of inertia, a zero offset)
/// still adapts at a useful rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParameterScale {
    /// Masses (kg).
    pub mass: Real,
    /// First moments (kg·m).
    pub first_moment: Real,
    /// Inertias (kg·m²).
    pub inertia: Real,
    /// Viscous friction (N·s/m).
    pub viscous: Real,
    /// Coulomb friction and offsets (N).
    pub force: Real,
}

impl ParameterScale {
    /// The defaults: 0.1 kg, 0.02 kg·m, 0.005 kg·m², 5 N·s/m, 2 N.
    pub const DEFAULT: Self = Self {
        mass: 0.1,
        first_moment: 0.02,
        inertia: 5e-3,
        viscous: 5.0,
        force: 2.0,
    };

    /// The floor of θ's entry `j`.
    #[must_use]
    pub fn floor(&self, j: usize) -> Real {
        match j {
            0 | 14 => self.mass,
            7 | 15 => self.first_moment,
            _ if j < STRUCTURED_FRICTION_OFFSET => self.inertia,
            _ if (j - STRUCTURED_FRICTION_OFFSET).is_multiple_of(3) => self.viscous,
            _ => self.force,
        }
    }

    /// The scales `σ_j = max(|θ_j|, floor_j)` of start values `theta`.
    #[must_use]
    pub fn scales(&self, theta: &StructuredVector) -> StructuredVector {
        StructuredVector::from_fn(|j, _| theta[j].abs().max(self.floor(j)))
    }
}

/// Configuration of the adaptive law (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveConfig {
    /// Feedback gain `K_D` per task coordinate (N·s/m, N·m·s/rad; > 0).
    pub damping: TaskVector,
    /// `Λ` per task coordinate (1/s; > 0).
    pub lambda: TaskVector,
    /// Diagonal of the adaptation gain `Γ` (≥ 0; 0 keeps an entry fixed);
    /// a body's six inertia slots are its gain on the entries of `Σ`
    /// (module docs, *The gain design*).
    pub gain: StructuredVector,
    /// Start values θ̂(0): the controller's own model and friction table.
    pub initial: StructuredVector,
    /// Box of the projection, lower end (not NaN; −∞ for unbounded).
    pub lower: StructuredVector,
    /// Box of the projection, upper end (not NaN; +∞ for unbounded).
    pub upper: StructuredVector,
    /// Largest `tr Σ_c` per body, the platform, the lower and the upper
    /// sublimb (kg·m²; at least `3 ·` [`INERTIA_FLOOR`]): the bound of the
    /// inertias (module docs, *The projection*).
    pub inertia_bound: [Real; 3],
    /// Coulomb smoothing `v_s` of the regressor and the feed-forward (m/s).
    pub smoothing_velocity: Real,
    /// Weight of the measured rate in the friction feed-forward
    /// ([`FrictionCompensation::measured_weight`]); the regressor always
    /// uses the desired rates.
    pub measured_weight: Real,
    /// Farthest the upper sublimb's centre of mass may sit from `A_i`
    /// along the limb (m; > 0): SPEC's `0 ≤ e_2 ≤ stroke_min`, so the
    /// projection keeps its first moment in `[−m_2 · reach, 0]`.
    pub com_reach: Real,
    /// Start with the update stopped.
    pub frozen: bool,
}

impl AdaptiveConfig {
    /// The default design at bandwidth `omega` (rad/s; module docs) from
    /// the controller's model `params` and friction table `friction`:
    /// γ = [`DEFAULT_ADAPTATION_RATE`], scales [`ParameterScale::DEFAULT`],
    /// box ± [`DEFAULT_RANGE`] scales, `v_s` =
    /// [`DEFAULT_SMOOTHING_VELOCITY`], desired rates only.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] for a non-positive bandwidth
    /// (`bandwidth`) or a degenerate design pose (`params`).
    pub fn design(
        params: &Params,
        friction: &[LimbFriction; LIMBS],
        omega: Real,
    ) -> Result<Self, ControlError> {
        if !(omega.is_finite() && omega > 0.0) {
            return Err(ControlError::InvalidConfig { name: "bandwidth" });
        }
        let (m, _) = design_mass_matrix(params)?;
        let initial = structured_parameters(params, friction);
        let scales = ParameterScale::DEFAULT.scales(&initial);
        let mut gain = scales.component_mul(&scales) * DEFAULT_ADAPTATION_RATE;
        let mut lower = initial - scales * DEFAULT_RANGE;
        let mut upper = initial + scales * DEFAULT_RANGE;
        let mut inertia_bound = [0.0; 3];
        for (b, at) in INERTIA_AT.into_iter().enumerate() {
            let trace = second_moments(&initial, at, upper_axial(&initial, at)).trace();
            let s = trace.max(ParameterScale::DEFAULT.inertia);
            // The platform carries what changes in service (module docs).
            let factor = if b == 0 { INERTIA_RATE_FACTOR } else { 1.0 };
            let g = DEFAULT_ADAPTATION_RATE * factor * s * s;
            for (k, diagonal) in DIAGONAL.into_iter().enumerate() {
                gain[at + k] = if diagonal { g } else { 0.5 * g };
                lower[at + k] = Real::NEG_INFINITY;
                upper[at + k] = Real::INFINITY;
            }
            inertia_bound[b] = (1.0 + DEFAULT_RANGE) * s;
        }
        Ok(Self {
            damping: TaskVector::from_fn(|j, _| 3.0 * omega * m[(j, j)]),
            lambda: TaskVector::repeat(omega),
            gain,
            initial,
            lower,
            upper,
            inertia_bound,
            smoothing_velocity: DEFAULT_SMOOTHING_VELOCITY,
            measured_weight: 0.0,
            com_reach: params.values().stroke_min,
            frozen: false,
        })
    }

    /// This configuration with its feedback re-designed at `omega`
    /// (`K_D`, `Λ`; the adaptation and the box are kept).
    ///
    /// # Errors
    /// As [`Self::design`].
    pub fn with_bandwidth(self, params: &Params, omega: Real) -> Result<Self, ControlError> {
        if !(omega.is_finite() && omega > 0.0) {
            return Err(ControlError::InvalidConfig { name: "bandwidth" });
        }
        let (m, _) = design_mass_matrix(params)?;
        Ok(Self {
            damping: TaskVector::from_fn(|j, _| 3.0 * omega * m[(j, j)]),
            lambda: TaskVector::repeat(omega),
            ..self
        })
    }

    /// `Ok(())` if every field is in its documented range and the start
    /// values lie in the box.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] named `adaptive`.
    pub fn validate(&self) -> Result<(), ControlError> {
        let finite = |v: &[Real]| v.iter().all(|x| x.is_finite());
        let ok = self.damping.iter().all(|k| k.is_finite() && *k > 0.0)
            && self.lambda.iter().all(|l| l.is_finite() && *l > 0.0)
            && self.gain.iter().all(|g| g.is_finite() && *g >= 0.0)
            && finite(self.initial.as_slice())
            && !self
                .lower
                .iter()
                .chain(self.upper.iter())
                .any(|v| v.is_nan())
            && self
                .inertia_bound
                .iter()
                .all(|b| b.is_finite() && *b >= 3.0 * INERTIA_FLOOR)
            && (0..STRUCTURED)
                .all(|j| self.lower[j] <= self.initial[j] && self.initial[j] <= self.upper[j])
            && self.initial[0] > 0.0
            && self.initial[14] > 0.0
            && self.smoothing_velocity.is_finite()
            && self.smoothing_velocity >= 0.0
            && (0.0..=1.0).contains(&self.measured_weight)
            && self.com_reach.is_finite()
            && self.com_reach > 0.0;
        if ok {
            Ok(())
        } else {
            Err(ControlError::InvalidConfig { name: "adaptive" })
        }
    }
}

/// The adaptive law's state: the estimates θ̂.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveLaw {
    config: AdaptiveConfig,
    estimates: StructuredVector,
    frozen: bool,
}

impl AdaptiveLaw {
    /// The law at its start values.
    ///
    /// # Errors
    /// [`AdaptiveConfig::validate`]'s.
    pub fn new(config: AdaptiveConfig) -> Result<Self, ControlError> {
        config.validate()?;
        let mut law = Self {
            config,
            estimates: config.initial,
            frozen: config.frozen,
        };
        // The start values projected (a params file's inertia may sit on
        // the boundary), so the estimates are always in the set.
        law.estimates = law.project(law.estimates);
        Ok(law)
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &AdaptiveConfig {
        &self.config
    }

    /// The current estimates θ̂.
    #[must_use]
    pub fn estimates(&self) -> &StructuredVector {
        &self.estimates
    }

    /// Whether the update is stopped.
    #[must_use]
    pub fn frozen(&self) -> bool {
        self.frozen
    }

    /// Stops (`true`) or restarts the update; the estimates keep acting.
    pub fn set_frozen(&mut self, frozen: bool) {
        self.frozen = frozen;
    }

    /// Back to the start values and the configured freeze.
    pub fn reset(&mut self) {
        *self = Self {
            estimates: self.project(self.config.initial),
            frozen: self.config.frozen,
            ..*self
        };
    }

    /// The reference-velocity error `s = ė + Λ e` for the error `e` and its
    /// rate `e_rate`.
    #[must_use]
    pub fn sliding(&self, e: &TaskVector, e_rate: &TaskVector) -> TaskVector {
        e_rate + self.config.lambda.component_mul(e)
    }

    /// The feedback `K_D s`.
    #[must_use]
    pub fn feedback(&self, s: &TaskVector) -> TaskVector {
        self.config.damping.component_mul(s)
    }

    /// The bodies' feed-forward `Y_b θ̂_b` of the structured regressor `y`
    /// at the reference (task force).
    #[must_use]
    pub fn feed_forward(&self, y: &StructuredRegressor) -> TaskVector {
        y.fixed_columns::<STRUCTURED_FRICTION_OFFSET>(0)
            * self.estimates.fixed_rows::<STRUCTURED_FRICTION_OFFSET>(0)
    }

    /// The friction feed-forward's configuration with the current friction
    /// estimates.
    #[must_use]
    pub fn friction(&self) -> FrictionCompensation {
        let t = &self.estimates;
        let c = STRUCTURED_FRICTION_OFFSET;
        FrictionCompensation {
            limbs: [0, 1, 2, 3].map(|i| LimbFriction {
                viscous: t[c + 3 * i],
                coulomb: t[c + 3 * i + 1],
                offset: t[c + 3 * i + 2],
            }),
            smoothing_velocity: self.config.smoothing_velocity,
            measured_weight: self.config.measured_weight,
        }
    }

    /// One update over `ts` (s): `θ̂ ← P(θ̂ + ts Γ Yᵀ s)` (module docs);
    /// nothing while frozen.
    ///
    /// # Errors
    /// [`ControlError::NonFiniteInput`] for a non-finite `y` or `s`,
    /// [`ControlError::InvalidSampleTime`]; the estimates are unchanged.
    pub fn update(
        &mut self,
        y: &StructuredRegressor,
        s: &TaskVector,
        ts: Real,
    ) -> Result<(), ControlError> {
        super::check_sample_time(ts)?;
        if !(y.iter().all(|v| v.is_finite()) && s.iter().all(|v| v.is_finite())) {
            return Err(ControlError::NonFiniteInput);
        }
        if self.frozen {
            return Ok(());
        }
        let gradient = y.transpose() * s;
        let mut step = self.config.gain.component_mul(&gradient) * ts;
        for at in INERTIA_AT {
            // In Σ's coordinates (module docs): Y_Σᵀ s = Bᵀ Yᵀ s for
            // I = B Σ, the step there, and back through B.
            let r = |k: usize| gradient[at + k];
            let r_sigma = [r(3) + r(5), -r(1), -r(2), r(0) + r(5), -r(4), r(0) + r(3)];
            let d: [Real; 6] = core::array::from_fn(|k| self.config.gain[at + k] * r_sigma[k] * ts);
            let d_inertia = [d[3] + d[5], -d[1], -d[2], d[0] + d[5], -d[4], d[0] + d[3]];
            for (k, v) in d_inertia.into_iter().enumerate() {
                step[at + k] = v;
            }
        }
        let next = self.project(self.estimates + step);
        if !next.iter().all(|v| v.is_finite()) {
            return Err(ControlError::NonFiniteResult);
        }
        self.estimates = next;
        Ok(())
    }

    /// The projection onto the box and the physical set (module docs).
    fn project(&self, mut t: StructuredVector) -> StructuredVector {
        let c = &self.config;
        for j in 0..STRUCTURED {
            t[j] = t[j].clamp(c.lower[j], c.upper[j]);
        }
        t[0] = t[0].max(MASS_FLOOR * c.initial[0]);
        t[14] = t[14].max(MASS_FLOOR * c.initial[14]);
        t[15] = t[15].clamp(-t[14] * c.com_reach, 0.0);
        for i in 0..LIMBS {
            let f = STRUCTURED_FRICTION_OFFSET + 3 * i;
            t[f] = t[f].max(0.0);
            t[f + 1] = t[f + 1].max(0.0);
        }
        // Platform (h = 0), lower sublimb (Σ), upper (Schur complement).
        for (b, at) in INERTIA_AT.into_iter().enumerate() {
            let axial = upper_axial(&t, at);
            consistent_inertia(&mut t, at, axial, c.inertia_bound[b]);
        }
        t
    }
}

/// The symmetric inertia of θ's six entries from `at`.
fn inertia(t: &StructuredVector, at: usize) -> Mat3 {
    let p = |k: usize| t[at + k];
    Mat3::new(p(0), p(1), p(2), p(1), p(3), p(4), p(2), p(4), p(5))
}

/// The `h hᵀ / m` of the body at `at`: `(m_2 c_z)² / m_2` on z for the
/// upper sublimb, 0 for the others.
fn upper_axial(t: &StructuredVector, at: usize) -> Real {
    if at == INERTIA_AT[2] {
        t[15] * t[15] / t[14]
    } else {
        0.0
    }
}

/// `Σ_c = ½ tr(I) 1 − I − a e_z e_zᵀ` of the inertia at θ's entries
/// `at..at + 6`.
fn second_moments(t: &StructuredVector, at: usize, axial: Real) -> Mat3 {
    let i = inertia(t, at);
    let mut sigma = Mat3::identity() * (0.5 * i.trace()) - i;
    sigma[(2, 2)] -= axial;
    sigma
}

/// The nearest point (Euclidean) of `l` in `{λ ≥ INERTIA_FLOOR, Σ λ ≤
/// bound}` (`bound ≥ 3 · INERTIA_FLOOR`): clipped at the floor, then, if
/// the sum is too large, every entry above the floor lowered by one
/// amount τ (the projection onto a capped simplex).
fn project_eigenvalues(l: [Real; 3], bound: Real) -> [Real; 3] {
    let clipped = l.map(|v| v.max(INERTIA_FLOOR));
    if clipped.iter().sum::<Real>() <= bound {
        return clipped;
    }
    let mut sorted = l;
    sorted.sort_unstable_by(|a, b| b.total_cmp(a));
    // The k largest stay above the floor: τ from Σ_{i<k} (λ_i − τ) +
    // (3 − k) floor = bound, valid if the k-th stays above and the next
    // falls below.
    let mut tau = 0.0;
    let mut head = 0.0;
    for k in 1..=3 {
        head += sorted[k - 1];
        tau = (head + (3 - k) as Real * INERTIA_FLOOR - bound) / k as Real;
        if k == 3 || sorted[k] - tau <= INERTIA_FLOOR {
            break;
        }
    }
    l.map(|v| (v - tau).max(INERTIA_FLOOR))
}

/// Makes the inertia at θ's entries `at..at + 6` consistent (module docs,
/// step 3): `Σ_c = Σ − a e_z e_zᵀ` with `Σ = ½ tr(I) 1 − I` moved to the
/// nearest matrix with eigenvalues at least [`INERTIA_FLOOR`] and trace at
/// most `bound`, if it is not there already.
fn consistent_inertia(t: &mut StructuredVector, at: usize, axial: Real, bound: Real) {
    let sigma = second_moments(t, at, axial);
    let shifted = sigma - Mat3::identity() * INERTIA_FLOOR;
    if sigma.trace() <= bound && shifted.cholesky().is_some() {
        return;
    }
    let eig = sigma.symmetric_eigen();
    let l = eig.eigenvalues;
    let projected = project_eigenvalues([l[0], l[1], l[2]], bound);
    let mut sigma = eig.eigenvectors
        * Mat3::from_diagonal(&Vec3::from(projected))
        * eig.eigenvectors.transpose();
    sigma[(2, 2)] += axial;
    // I = tr(Σ) 1 − Σ inverts Σ = ½ tr(I) 1 − I.
    let i = Mat3::identity() * sigma.trace() - sigma;
    let entries = [
        i[(0, 0)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 1)],
        i[(1, 2)],
        i[(2, 2)],
    ];
    for (k, v) in entries.into_iter().enumerate() {
        t[at + k] = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::regressor::STRUCTURED_FRICTION_OFFSET as F;

    fn law() -> AdaptiveLaw {
        let friction = [LimbFriction {
            viscous: 40.0,
            coulomb: 15.0,
            offset: 0.0,
        }; LIMBS];
        AdaptiveLaw::new(AdaptiveConfig::design(&Params::paper(), &friction, 80.0).unwrap())
            .unwrap()
    }

    /// The eigenvalues of a body's 4×4 pseudo-inertia, computed directly.
    fn pseudo_inertia_min_eigenvalue(m: Real, h: [Real; 3], i: &Mat3) -> Real {
        let sigma = Mat3::identity() * (0.5 * i.trace()) - i;
        let mut j = nalgebra::Matrix4::<Real>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&sigma);
        for k in 0..3 {
            j[(k, 3)] = h[k];
            j[(3, k)] = h[k];
        }
        j[(3, 3)] = m;
        j.symmetric_eigen().eigenvalues.min()
    }

    #[test]
    fn the_projection_makes_every_body_physical() {
        let mut l = law();
        // An update that drives everything negative: masses, friction,
        // inertias (a large negative s along a large regressor).
        let y = StructuredRegressor::from_fn(|r, j| if (r + j) % 2 == 0 { 50.0 } else { -30.0 });
        for _ in 0..200 {
            l.update(&y, &TaskVector::new(-1.0, 2.0, -3.0), 1e-3)
                .unwrap();
        }
        let t = *l.estimates();
        assert!(t[0] >= MASS_FLOOR * l.config().initial[0] && t[14] > 0.0);
        for i in 0..LIMBS {
            assert!(t[F + 3 * i] >= 0.0 && t[F + 3 * i + 1] >= 0.0);
        }
        // Masses, first moments and friction inside their boxes; each
        // body's second moments about its centre of mass within their
        // trace bound (so every |I_c,jk| ≤ 2 T_b, module docs).
        let c = l.config();
        let mut inertia_checked = 0;
        for (b, at) in INERTIA_AT.into_iter().enumerate() {
            let sigma_c = second_moments(&t, at, upper_axial(&t, at));
            assert!(sigma_c.trace() <= c.inertia_bound[b] * (1.0 + 1e-12));
            let i_c = Mat3::identity() * sigma_c.trace() - sigma_c;
            assert!(i_c.amax() <= 2.0 * c.inertia_bound[b] * (1.0 + 1e-12));
            inertia_checked += 1;
        }
        for j in (0..STRUCTURED).filter(|j| !INERTIA_AT.iter().any(|&at| (at..at + 6).contains(j)))
        {
            let (lo, hi) = (c.lower[j], c.upper[j]);
            assert!(
                lo - 1e-12 <= t[j] && t[j] <= hi + 1e-12,
                "θ[{j}] = {}",
                t[j]
            );
        }
        assert_eq!(inertia_checked, 3);
        assert!(-t[14] * l.config().com_reach <= t[15] && t[15] <= 0.0);
        let tol = -1e-12;
        assert!(pseudo_inertia_min_eigenvalue(t[0], [0.0; 3], &inertia(&t, 1)) >= tol);
        assert!(pseudo_inertia_min_eigenvalue(t[14], [0.0, 0.0, t[15]], &inertia(&t, 16)) >= tol);
        // The lower sublimb, whose mass never enters: Σ ⪰ 0 (a mass large
        // enough then makes it physical).
        let i = inertia(&t, 8);
        let sigma = Mat3::identity() * (0.5 * i.trace()) - i;
        assert!(sigma.symmetric_eigen().eigenvalues.min() >= tol);
        // The update moved the estimates (the test is not vacuous).
        assert!((t - l.config().initial).amax() > 1e-3);
    }

    #[test]
    fn consistent_values_are_left_alone_and_freeze_and_reset_work() {
        let mut l = law();
        assert_eq!(l.estimates(), &l.config().initial);
        let y = StructuredRegressor::repeat(1.0);
        let s = TaskVector::new(1e-3, 0.0, 0.0);
        l.set_frozen(true);
        l.update(&y, &s, 1e-3).unwrap();
        assert_eq!(l.estimates(), &l.config().initial);
        l.set_frozen(false);
        l.update(&y, &s, 1e-3).unwrap();
        // dθ = ts G Yᵀ s, for a small step that stays consistent, with G
        // built here as a matrix: Γ's diagonal, and for each body's
        // inertia B Γ_Σ Bᵀ, B the matrix of I = tr(Σ) 1 − Σ.
        let g = &l.config().gain;
        let mut big = nalgebra::SMatrix::<Real, STRUCTURED, STRUCTURED>::from_diagonal(g);
        // B's columns: Σ_xx adds to I_yy, I_zz; Σ_xy gives −I_xy; ...
        let b = nalgebra::SMatrix::<Real, 6, 6>::from_row_slice(&[
            0., 0., 0., 1., 0., 1., //
            0., -1., 0., 0., 0., 0., //
            0., 0., -1., 0., 0., 0., //
            1., 0., 0., 0., 0., 1., //
            0., 0., 0., 0., -1., 0., //
            1., 0., 0., 1., 0., 0., //
        ]);
        for at in INERTIA_AT {
            let gamma = nalgebra::SMatrix::<Real, 6, 6>::from_diagonal(&g.fixed_rows::<6>(at));
            big.fixed_view_mut::<6, 6>(at, at)
                .copy_from(&(b * gamma * b.transpose()));
        }
        let expected = l.config().initial + big * (y.transpose() * s) * 1e-3;
        assert!((l.estimates() - expected).amax() < 1e-15);
        assert!((l.estimates() - l.config().initial).amax() > 1e-9);
        l.reset();
        assert_eq!(l.estimates(), &l.config().initial);
    }

    #[test]
    fn bad_input_is_refused_and_leaves_the_estimates() {
        let mut l = law();
        let y = StructuredRegressor::repeat(1.0);
        let before = *l.estimates();
        assert_eq!(
            l.update(&y, &TaskVector::new(Real::NAN, 0.0, 0.0), 1e-3),
            Err(ControlError::NonFiniteInput)
        );
        assert!(l.update(&y, &TaskVector::zeros(), 0.0).is_err());
        assert_eq!(l.estimates(), &before);
        let mut c = *l.config();
        c.lambda[1] = 0.0;
        assert!(AdaptiveLaw::new(c).is_err());
        let mut c = *l.config();
        c.initial[3] = c.upper[3] + 1.0;
        assert!(AdaptiveLaw::new(c).is_err());
    }

    /// Second moments `Σ` (6 slots of a body) of a random symmetric
    /// matrix with eigenvalues in `range`.
    fn random_sigma(rng: &mut crate::control::rng::SplitMix64, range: (Real, Real)) -> Mat3 {
        let a = Mat3::from_fn(|_, _| rng.next_symmetric(1.0));
        let q = a.qr().q();
        let l = Vec3::from_fn(|_, _| range.0 + (range.1 - range.0) * rng.next_unit());
        q * Mat3::from_diagonal(&l) * q.transpose()
    }

    /// The θ of `base` with the platform's inertia from `sigma`.
    fn with_platform_sigma(base: &StructuredVector, sigma: &Mat3) -> StructuredVector {
        let i = Mat3::identity() * sigma.trace() - sigma;
        let mut t = *base;
        for (k, (r, c)) in [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
            .into_iter()
            .enumerate()
        {
            t[1 + k] = i[(r, c)];
        }
        t
    }

    /// `‖a − b‖²` in the metric `Γ⁻¹` on the platform's inertia block
    /// (Σ coordinates, `Γ_Σ` diagonal).
    fn platform_distance(
        gain: &StructuredVector,
        a: &StructuredVector,
        b: &StructuredVector,
    ) -> Real {
        let sa = second_moments(a, 1, 0.0);
        let sb = second_moments(b, 1, 0.0);
        let d = sa - sb;
        [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
            .into_iter()
            .enumerate()
            .map(|(k, (r, c))| d[(r, c)] * d[(r, c)] / gain[1 + k])
            .sum()
    }

    #[test]
    fn the_inertia_projection_is_the_nearest_point_in_the_lyapunov_metric() {
        // Independent of how the projection is computed: its optimality
        // condition ⟨x − P x, y − P x⟩_{Γ⁻¹} ≤ 0 for every y of the set, and
        // hence ‖P x − y‖ ≤ ‖x − y‖ (the parameter error never grows), on
        // random infeasible x and random feasible y.
        let l = law();
        let c = *l.config();
        let gain = c.gain;
        let bound = c.inertia_bound[0];
        let mut rng = crate::control::rng::SplitMix64::new(7);
        let (mut outside, mut checked) = (0, 0);
        for _ in 0..300 {
            let x = with_platform_sigma(
                &c.initial,
                &random_sigma(&mut rng, (-0.5 * bound, 0.7 * bound)),
            );
            let p = l.project(x);
            let sp = second_moments(&p, 1, 0.0);
            let eig = sp.symmetric_eigen().eigenvalues;
            assert!(eig.min() >= INERTIA_FLOOR - 1e-14, "{eig}");
            assert!(
                sp.trace() <= bound * (1.0 + 1e-12),
                "{} > {bound}",
                sp.trace()
            );
            if platform_distance(&gain, &x, &p) > 1e-18 {
                outside += 1;
            }
            for _ in 0..20 {
                let mut sy = random_sigma(&mut rng, (INERTIA_FLOOR, bound / 3.0));
                sy *= (bound / sy.trace()).min(1.0);
                let y = with_platform_sigma(&c.initial, &sy);
                let d_xp = second_moments(&x, 1, 0.0) - sp;
                let d_yp = sy - sp;
                let inner: Real = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
                    .into_iter()
                    .enumerate()
                    .map(|(k, (r, cc))| d_xp[(r, cc)] * d_yp[(r, cc)] / gain[1 + k])
                    .sum();
                assert!(inner <= 1e-12 * platform_distance(&gain, &x, &y), "{inner}");
                assert!(
                    platform_distance(&gain, &p, &y)
                        <= platform_distance(&gain, &x, &y) * (1.0 + 1e-12)
                );
                checked += 1;
            }
        }
        // Both kinds of infeasibility occurred (negative eigenvalues, too
        // large a trace), and the checks ran.
        assert!(outside >= 200, "{outside}");
        assert_eq!(checked, 6000);
    }

    #[test]
    fn the_eigenvalue_projection_meets_the_floor_and_the_cap() {
        // Closed-form cases of the capped simplex.
        let f = INERTIA_FLOOR;
        assert_eq!(project_eigenvalues([1.0, 2.0, 3.0], 10.0), [1.0, 2.0, 3.0]);
        assert_eq!(project_eigenvalues([-1.0, 2.0, 3.0], 10.0), [f, 2.0, 3.0]);
        // Sum 6 to 3: all lowered by 1.
        let p = project_eigenvalues([1.5, 1.0, 3.5], 3.0);
        assert!((p[0] - 0.5).abs() < 1e-9 && p[1] == f && (p[2] - 2.5).abs() < 1e-9);
        assert!((p.iter().sum::<Real>() - 3.0).abs() < 1e-12);
        // One dominant: only it moves, the others at the floor.
        let p = project_eigenvalues([10.0, -1.0, -2.0], 4.0);
        assert!((p[0] - (4.0 - 2.0 * f)).abs() < 1e-12 && p[1] == f && p[2] == f);
    }
}
