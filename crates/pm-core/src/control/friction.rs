//! Friction compensation: a feed-forward of each limb's friction from the
//! controller's own friction parameters (a params file's `[[friction]]`
//! table, identified or nominal; never the plant's), by the law of
//! [`crate::friction`] that the plant and the identification regressor use:
//!
//! `f̂_fr,i = c_v,i v_i + F_c,i tanh(v_i / v_s) + f_0,i`.
//!
//! ## Which rate
//! The rate `v_i` the law is evaluated at blends the desired and the
//! measured limb rate, `v = (1 − w) ḋ_d + w ḋ + h d̈_d`, with
//! * `ḋ_d = J_0(X_d) Ẋ_d` and `d̈_d = J_0(X_d) Ẍ_d + J̇_0(X_d) Ẋ_d` from the
//!   reference (eq 3–6),
//! * `w` = [`FrictionCompensation::measured_weight`] (default 0: desired
//!   rates only),
//! * `h` the prediction horizon of the delay compensation
//!   ([`super::drive`]; 0 when it is off): the rate the limb will have when
//!   the command acts.
//!
//! ## Through a velocity reversal
//! With `w = 0` the Coulomb term changes sign when the *reference* reverses,
//! smoothly over the band `|ḋ_d| ≲ 2 v_s` (at the paper trajectory's limb
//! accelerations, 0.2–0.8 m/s², that takes 3–10 ms): noise-free and known
//! ahead, so the drive-lag lead ([`super::drive`]) can shape it; while the
//! limb tracks, the actual reversal happens within the tracking error of the
//! reference's, and the feedback absorbs the difference. With `w > 0` the
//! measured rate's noise `σ_v` enters near a reversal as a force noise of
//! up to `w F_c σ_v / v_s` (1.5 N for the realistic preset's 0.1 mm/s at
//! `w = 1`), and a limb that sticks while the reference moves gets less
//! Coulomb push than it needs; the blend is for plants whose tracking error
//! is large compared with `v_s / ω`, where the desired rate's reversal is
//! early or late.

use super::ControlError;
use crate::friction::LimbFriction;
use crate::{JointVector, LIMBS, Real};

/// Configuration of the friction feed-forward (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionCompensation {
    /// Per limb `c_v`, `F_c`, `f_0`: the controller's own values.
    pub limbs: [LimbFriction; LIMBS],
    /// Coulomb smoothing velocity `v_s` (m/s, ≥ 0; 0 for `sign`), the one
    /// the identification assumed (its `--smoothing`, default 1 mm/s).
    pub smoothing_velocity: Real,
    /// Weight `w ∈ [0, 1]` of the measured rate against the desired one.
    pub measured_weight: Real,
}

/// The default Coulomb smoothing velocity (m/s): the identification's and
/// the simulator's plant presets' 1 mm/s.
pub const DEFAULT_SMOOTHING_VELOCITY: Real = 1e-3;

impl FrictionCompensation {
    /// Compensation of `limbs` on the desired rates (`w = 0`) with the
    /// default smoothing velocity.
    #[must_use]
    pub fn new(limbs: [LimbFriction; LIMBS]) -> Self {
        Self {
            limbs,
            smoothing_velocity: DEFAULT_SMOOTHING_VELOCITY,
            measured_weight: 0.0,
        }
    }

    /// `Ok(())` if every limb's friction is valid ([`LimbFriction::is_valid`]),
    /// `v_s ≥ 0` and finite, and `0 ≤ w ≤ 1`.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] named `friction`.
    pub fn validate(&self) -> Result<(), ControlError> {
        let ok = self.limbs.iter().all(LimbFriction::is_valid)
            && self.smoothing_velocity.is_finite()
            && self.smoothing_velocity >= 0.0
            && (0.0..=1.0).contains(&self.measured_weight);
        if ok {
            Ok(())
        } else {
            Err(ControlError::InvalidConfig { name: "friction" })
        }
    }
}

/// One sample's friction feed-forward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionFeedForward {
    /// The rates the law was evaluated at, `v` (m/s; module docs).
    pub rates: JointVector,
    /// `f̂_fr(v)` (N), added to the drive commands.
    pub forces: JointVector,
    /// Its time derivative along the reference, `∂f̂_fr/∂ḋ · d̈_d` (N/s),
    /// for the drive-lag lead.
    pub rate_of_change: JointVector,
}

/// The friction feed-forward (module docs): desired rates `desired_rates`
/// (`ḋ_d`), measured `measured_rates` (`ḋ`), desired limb accelerations
/// `desired_accelerations` (`d̈_d`), horizon `horizon` (`h`, s).
#[must_use]
pub fn friction_feed_forward(
    config: &FrictionCompensation,
    desired_rates: &JointVector,
    measured_rates: &JointVector,
    desired_accelerations: &JointVector,
    horizon: Real,
) -> FrictionFeedForward {
    let w = config.measured_weight;
    let vs = config.smoothing_velocity;
    let rates = desired_rates * (1.0 - w) + measured_rates * w + desired_accelerations * horizon;
    FrictionFeedForward {
        rates,
        forces: JointVector::from_fn(|i, _| config.limbs[i].force(rates[i], vs)),
        rate_of_change: JointVector::from_fn(|i, _| {
            config.limbs[i].slope(rates[i], vs) * desired_accelerations[i]
        }),
    }
}

/// Limb friction `f̂_fr(ḋ)` of `config`'s law at `rates` (N): what the
/// disturbance observer ([`super::observer`]) takes off the drive forces.
#[must_use]
pub fn friction_forces(config: &FrictionCompensation, rates: &JointVector) -> JointVector {
    JointVector::from_fn(|i, _| config.limbs[i].force(rates[i], config.smoothing_velocity))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn realistic() -> FrictionCompensation {
        FrictionCompensation::new(
            [LimbFriction {
                viscous: 40.0,
                coulomb: 15.0,
                offset: 0.5,
            }; LIMBS],
        )
    }

    #[test]
    fn blend_and_horizon_shift_the_rate() {
        let mut c = realistic();
        let (d, m, a) = (
            JointVector::repeat(0.01),
            JointVector::repeat(0.03),
            JointVector::repeat(2.0),
        );
        let ff = friction_feed_forward(&c, &d, &m, &a, 0.0);
        assert_eq!(ff.rates, d);
        c.measured_weight = 0.5;
        let ff = friction_feed_forward(&c, &d, &m, &a, 1e-3);
        assert!((ff.rates - JointVector::repeat(0.022)).amax() < 1e-15);
        let expected = 40.0 * 0.022 + 15.0 * (0.022_f64 / 1e-3).tanh() + 0.5;
        assert!((ff.forces[2] - expected).abs() < 1e-12);
        assert_eq!(ff.forces, friction_forces(&c, &ff.rates));
    }

    #[test]
    fn rate_of_change_matches_a_finite_difference_along_a_reversal() {
        // ḋ_d(t) = a t through zero: the feed-forward's time derivative.
        let c = realistic();
        let a = JointVector::new(0.8, -0.3, 0.2, 0.5);
        let dt = 1e-7;
        for k in -20..=20 {
            let t = f64::from(k) * 1e-3;
            let at = |t: f64| friction_feed_forward(&c, &(a * t), &(a * t), &a, 0.0);
            let fd = (at(t + dt).forces - at(t - dt).forces) / (2.0 * dt);
            let analytic = at(t).rate_of_change;
            assert!(
                (fd - analytic).amax() <= 1e-5 * analytic.amax(),
                "t {t}: {fd} vs {analytic}"
            );
        }
    }

    #[test]
    fn invalid_values_are_refused() {
        let ok = realistic();
        assert!(ok.validate().is_ok());
        for bad in [
            FrictionCompensation {
                measured_weight: 1.5,
                ..ok
            },
            FrictionCompensation {
                smoothing_velocity: -1e-3,
                ..ok
            },
            FrictionCompensation {
                smoothing_velocity: f64::NAN,
                ..ok
            },
            FrictionCompensation {
                limbs: [LimbFriction {
                    viscous: -1.0,
                    ..ok.limbs[0]
                }; LIMBS],
                ..ok
            },
        ] {
            assert_eq!(
                bad.validate(),
                Err(ControlError::InvalidConfig { name: "friction" })
            );
        }
    }
}
