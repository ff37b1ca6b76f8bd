//! Limb friction: the one law that the plant (pm-sim), the identification
//! regressor ([`crate::regressor`]) and the controller's friction
//! compensation ([`crate::control::friction`]) share.
//!
//! The drive force a limb needs on top of the mechanism's, at limb rate
//! `ḋ` (m/s), is
//!
//! `f_fr(ḋ) = c_v ḋ + F_c φ(ḋ) + f_0`, with `φ(v) = tanh(v / v_s)`,
//!
//! viscous friction `c_v` (N·s/m), Coulomb friction `F_c` (N) smoothed over
//! the velocity `v_s` (m/s; `v_s = 0` gives `φ = sign`), and a constant
//! force offset `f_0` (N). Positive `f_fr` opposes a positive (extending)
//! rate: the force that reaches the mechanism is the drive force minus
//! `f_fr`.

use crate::Real;
use crate::math::tanh;

/// Friction and force offset of one limb (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LimbFriction {
    /// Viscous coefficient `c_v` (N·s/m).
    pub viscous: Real,
    /// Coulomb force `F_c` (N).
    pub coulomb: Real,
    /// Constant force offset `f_0` (N).
    pub offset: Real,
}

impl LimbFriction {
    /// `f_fr(rate) = c_v ḋ + F_c φ(ḋ) + f_0` (N; module docs) with Coulomb
    /// smoothing velocity `smoothing_velocity` (m/s, 0 for `sign`).
    #[must_use]
    pub fn force(&self, rate: Real, smoothing_velocity: Real) -> Real {
        // No Coulomb force (the ideal plant): no `tanh` to evaluate.
        let coulomb = if self.coulomb == 0.0 {
            0.0
        } else {
            self.coulomb * coulomb_shape(rate, smoothing_velocity)
        };
        self.viscous * rate + coulomb + self.offset
    }

    /// `∂f_fr/∂ḋ = c_v + F_c φ'(ḋ)` (N·s/m): what the drive-lag lead
    /// multiplies by the limb acceleration (`d f_fr/dt = ∂f_fr/∂ḋ · d̈`).
    #[must_use]
    pub fn slope(&self, rate: Real, smoothing_velocity: Real) -> Real {
        if self.coulomb == 0.0 {
            return self.viscous;
        }
        self.viscous + self.coulomb * coulomb_slope(rate, smoothing_velocity)
    }

    /// All three values finite, `c_v ≥ 0` and `F_c ≥ 0` (friction never
    /// pushes a limb along its motion).
    #[must_use]
    pub fn is_valid(&self) -> bool {
        self.viscous.is_finite()
            && self.coulomb.is_finite()
            && self.offset.is_finite()
            && self.viscous >= 0.0
            && self.coulomb >= 0.0
    }
}

/// Coulomb shape `φ(v)`: `tanh(v / v_s)` ([`crate::math::tanh`], within 2ε
/// of libm's), or `sign v` (0 at 0) for `v_s = 0`.
#[must_use]
pub fn coulomb_shape(v: Real, smoothing_velocity: Real) -> Real {
    if smoothing_velocity > 0.0 {
        tanh(v / smoothing_velocity)
    } else if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// `φ'(v) = (1 − tanh²(v / v_s)) / v_s` (s/m); 0 for `v_s = 0` (the sign's
/// derivative away from 0).
#[must_use]
pub fn coulomb_slope(v: Real, smoothing_velocity: Real) -> Real {
    if smoothing_velocity > 0.0 {
        let t = tanh(v / smoothing_velocity);
        (1.0 - t * t) / smoothing_velocity
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_is_the_derivative_of_the_force() {
        let f = LimbFriction {
            viscous: 40.0,
            coulomb: 15.0,
            offset: 2.0,
        };
        let vs = 1e-3;
        let h = 1e-8;
        for k in -40..=40 {
            let v = f64::from(k) * 1e-4;
            let fd = (f.force(v + h, vs) - f.force(v - h, vs)) / (2.0 * h);
            let s = f.slope(v, vs);
            assert!((fd - s).abs() <= 1e-5 * s.abs(), "v {v}: {fd} vs {s}");
        }
    }

    #[test]
    fn the_law_at_closed_form_points() {
        let f = LimbFriction {
            viscous: 40.0,
            coulomb: 15.0,
            offset: 2.0,
        };
        // Far from the band the Coulomb term is ±F_c; at rest only f_0 is left.
        assert!((f.force(0.1, 1e-3) - (4.0 + 15.0 + 2.0)).abs() < 1e-12);
        assert!((f.force(-0.1, 1e-3) - (-4.0 - 15.0 + 2.0)).abs() < 1e-12);
        assert_eq!(f.force(0.0, 1e-3), 2.0);
        assert_eq!(f.force(1e-9, 0.0), 2.0 + 15.0 + 4e-8);
        assert_eq!(f.slope(0.0, 1e-3), 40.0 + 15.0 / 1e-3);
        assert_eq!(f.slope(0.3, 0.0), 40.0);
        assert!(!LimbFriction { coulomb: -1.0, ..f }.is_valid());
        assert!(
            !LimbFriction {
                offset: f64::NAN,
                ..f
            }
            .is_valid()
        );
    }
}
