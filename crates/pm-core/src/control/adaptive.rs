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
//! [`DEFAULT_ADAPTATION_RATE`] puts the platform's mass (its weight,
//! 125 N, on z) near 20 /s. The inertias make torque only through the
//! angular accelerations (about 1 rad/s² on eq 44, where the masses carry
//! `g`), so at the same γ they would adapt at ~10⁻³ /s, i.e. not at all
//! within a run; the platform's inertia gains carry
//! [`INERTIA_RATE_FACTOR`] = 10³. The sublimbs' do not: what changes in
//! service (a tool, a fixture, a spindle) sits on the platform, the limbs
//! come identified from the params file, and adapted as fast they soak up
//! the platform's change along combinations the projection then clips
//! (their slender bodies' `Σ` has two eigenvalues of 10⁻⁵–3·10⁻⁴ kg·m²
//! against 0.08, on the boundary of the physical set): along the
//! identification's excitation the limbs' spin inertia then ends 8–46 %
//! off, against 0.1 % at factor 1 (`tests/adaptive_convergence.rs`).
//! Measured on the ideal plant with a +50 % payload (worst-limb joint RMS
//! over [3, 5] s, `tests/adaptive_law.rs`): 6.3·10⁻⁷ m, the same law
//! started from the true model 5.9·10⁻⁷ m. With every body's inertia at
//! the platform's factor f (the first version): f = 1: 1.4·10⁻⁶ m, 10²:
//! 9.8·10⁻⁷, 10³: 6.3·10⁻⁷, 10⁴: 8.4·10⁻⁷. γ itself is not the lever:
//! 0.25–4 give 1.4–1.6·10⁻⁶ m, 16 gives 4.9·10⁻⁶ and 64 7.2·10⁻⁵ (the
//! mass then adapts faster than the 80 rad/s loop).
//!
//! Tried and rejected: adapting each body's inertia in the coordinates of
//! `Σ` with a Frobenius-isotropic gain, which makes the eigenvalue
//! clipping below the exact nearest point in the Lyapunov metric `Γ⁻¹`:
//! the products of inertia then adapt ~10³ times faster than here and
//! follow the sampled-data residual; 1.8·10⁻⁶ m on the bar above (from the
//! true model 1.6·10⁻⁶ m) and base parameters at best 3.4 % off along the
//! excitation, against 1.1 % here.
//!
//! As an estimator, a slower adaptation is better: along the
//! identification's excitation with a +50 % payload (ideal plant,
//! `tests/adaptive_convergence.rs`), γ = 1 brings every identifiable base
//! parameter with a nonzero truth within 1.2 % of it in 150 s.
//!
//! ## The projection (after every update)
//! 1. a box `θ_min ≤ θ̂ ≤ θ_max` ([`AdaptiveConfig::lower`],
//!    [`AdaptiveConfig::upper`]; by default the start ± [`DEFAULT_RANGE`]
//!    scales), which bounds the estimates whatever the noise;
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
//!    `Σ − h hᵀ / m ⪰ 0`, enforced by clipping that matrix's eigenvalues at
//!    [`INERTIA_FLOOR`] (the platform: `h = 0`; the upper sublimb:
//!    `h = (0, 0, m_2 c_z)`, mass and first moment kept; the lower
//!    sublimb, whose mass never enters: `Σ ⪰ 0`, which is what a mass
//!    large enough needs). The eigen-decomposition runs only for a body
//!    whose Cholesky test fails.
//!
//! The steps run in this order and once (not an exact projection onto the
//! intersection): physical consistency comes last because it is the
//! constraint that matters, so an inertia entry may end beyond its box —
//! bounded: with `M` the largest bound of the body's six boxed entries,
//! `|Σ| ≤ 4.5 M`, each clipped eigenvalue moves by at most that, and an
//! entry of `I = tr(Σ) 1 − Σ` by at most four times it, so `|I_jk| ≤ 18 M`
//! (plus `m_2 · reach²` for the upper sublimb's axial term). Masses, first
//! moments and friction always end inside their boxes.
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
use crate::{LIMBS, Mat3, Params, Real, TaskVector};

/// Default adaptation rate γ (module docs, *The gain design*).
pub const DEFAULT_ADAPTATION_RATE: Real = 4.0;
/// Factor on the adaptation gain of the inertia entries (module docs, *The
/// gain design*).
pub const INERTIA_RATE_FACTOR: Real = 1e3;
/// θ's inertia entries: the platform's, the lower and the upper sublimb's
/// six each.
const INERTIA_ENTRIES: [core::ops::Range<usize>; 3] = [1..7, 8..14, 16..22];
/// Default half-width of the box around the start values, in scales.
pub const DEFAULT_RANGE: Real = 5.0;
/// Smallest mass, as a fraction of the start value.
pub const MASS_FLOOR: Real = 0.01;
/// Smallest eigenvalue of a body's `Σ − h hᵀ/m` (kg·m²).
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
    /// Diagonal of the adaptation gain `Γ` (≥ 0; 0 keeps an entry fixed).
    pub gain: StructuredVector,
    /// Start values θ̂(0): the controller's own model and friction table.
    pub initial: StructuredVector,
    /// Box of the projection, lower end.
    pub lower: StructuredVector,
    /// Box of the projection, upper end.
    pub upper: StructuredVector,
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
        // The platform carries what changes in service (module docs).
        for j in INERTIA_ENTRIES[0].clone() {
            gain[j] *= INERTIA_RATE_FACTOR;
        }
        Ok(Self {
            damping: TaskVector::from_fn(|j, _| 3.0 * omega * m[(j, j)]),
            lambda: TaskVector::repeat(omega),
            gain,
            initial,
            lower: initial - scales * DEFAULT_RANGE,
            upper: initial + scales * DEFAULT_RANGE,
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
            && finite(self.lower.as_slice())
            && finite(self.upper.as_slice())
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
        let step = self.config.gain.component_mul(&(y.transpose() * s)) * ts;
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
        // Platform (h = 0), lower sublimb (Σ ⪰ 0), upper (Schur complement).
        consistent_inertia(&mut t, 1, 0.0);
        consistent_inertia(&mut t, 8, 0.0);
        let axial = t[15] * t[15] / t[14];
        consistent_inertia(&mut t, 16, axial);
        t
    }
}

/// The symmetric inertia of θ's six entries from `at`.
fn inertia(t: &StructuredVector, at: usize) -> Mat3 {
    let p = |k: usize| t[at + k];
    Mat3::new(p(0), p(1), p(2), p(1), p(3), p(4), p(2), p(4), p(5))
}

/// Makes the inertia at θ's entries `at..at + 6` consistent: `Σ − a e_z e_zᵀ
/// ⪰ INERTIA_FLOOR` with `Σ = ½ tr(I) 1 − I` (module docs), by clipping
/// that matrix's eigenvalues if its Cholesky test fails.
fn consistent_inertia(t: &mut StructuredVector, at: usize, axial: Real) {
    let i = inertia(t, at);
    let mut sigma = Mat3::identity() * (0.5 * i.trace()) - i;
    sigma[(2, 2)] -= axial;
    let shifted = sigma - Mat3::identity() * INERTIA_FLOOR;
    if shifted.cholesky().is_some() {
        return;
    }
    let eig = sigma.symmetric_eigen();
    let clipped = eig.eigenvalues.map(|l| l.max(INERTIA_FLOOR));
    let mut sigma = eig.eigenvectors * Mat3::from_diagonal(&clipped) * eig.eigenvectors.transpose();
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
        // Masses, first moments and friction inside their boxes; inertia
        // entries within the bound of the module docs: 18 M (+ the upper
        // sublimb's axial term m_2 reach²), M the body's largest box bound.
        let c = l.config();
        let mut inertia_checked = 0;
        for range in INERTIA_ENTRIES {
            let m = range
                .clone()
                .map(|j| c.lower[j].abs().max(c.upper[j].abs()))
                .fold(0.0, Real::max);
            let axial = if range.start == 16 {
                t[14] * c.com_reach * c.com_reach
            } else {
                0.0
            };
            for j in range {
                inertia_checked += 1;
                assert!(t[j].abs() <= 18.0 * m + axial + 1e-9, "θ[{j}] = {}", t[j]);
            }
        }
        for j in (0..STRUCTURED).filter(|j| !INERTIA_ENTRIES.iter().any(|r| r.contains(j))) {
            let (lo, hi) = (c.lower[j], c.upper[j]);
            assert!(
                lo - 1e-12 <= t[j] && t[j] <= hi + 1e-12,
                "θ[{j}] = {}",
                t[j]
            );
        }
        assert_eq!(inertia_checked, 18);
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
        // dθ = ts Γ Yᵀ s, for a small step that stays consistent.
        let expected = l.config().initial + l.config().gain * (1e-3 * 1e-3);
        assert!((l.estimates() - expected).amax() < 1e-15);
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
}
