//! Elementary functions of the control laws, cheaper than libm's where a
//! cycle evaluates many of them: [`tanh`] (the BP networks' activations,
//! Fig 3, and the Coulomb shape of [`crate::friction`]).

use crate::Real;

/// Numerator `P` of [`tanh`]'s rational form, highest power first (Cephes).
const TANH_P: [Real; 3] = [
    -9.643_991_794_250_522e-1,
    -9.928_772_310_019_186e1,
    -1.614_687_684_417_084_5e3,
];
/// Denominator `Q` (monic; leading 1 omitted), highest power first (Cephes).
const TANH_Q: [Real; 3] = [
    1.128_116_784_916_329_3e2,
    2.235_488_390_601_004_6e3,
    4.844_063_053_251_255e3,
];

/// Beyond this `|x|`, `tanh x` rounds to ±1 (libm's threshold).
const TANH_SATURATED: Real = 22.0;

/// `tanh x`, cheaper than libm's
/// (which goes through `expm1` for every argument): the form of Cody and
/// Waite (*Software Manual for the Elementary Functions*, 1980, ch. 13),
/// with the coefficients of Moshier's Cephes library:
/// * `|x| < 0.625`: `x + x s P(s)/Q(s)`, `s = x²` (a degree-3/3 rational
///   in `s`; no cancellation near 0);
/// * otherwise `±(1 − 2/(e^{2|x|} + 1))`, where the result is above 0.55,
///   so the subtraction loses nothing;
/// * `|x| ≥ 22`: exactly ±1 (what the formula rounds to there, without
///   the `exp`: the Coulomb shape of a limb moving at 22 `v_s` or faster);
///   a NaN stays NaN.
///
/// Relative difference from libm's `tanh` below `2ε` (`ε = 2⁻⁵²`; 1.8ε
/// measured over `[−25, 25]`, module tests); not bit-equal to it.
#[must_use]
pub fn tanh(x: Real) -> Real {
    let z = x.abs();
    if z < 0.625 {
        let s = x * x;
        let p = (TANH_P[0] * s + TANH_P[1]) * s + TANH_P[2];
        let q = ((s + TANH_Q[0]) * s + TANH_Q[1]) * s + TANH_Q[2];
        x + x * s * p / q
    } else if z < TANH_SATURATED {
        let t = 1.0 - 2.0 / (libm::exp(2.0 * z) + 1.0);
        if x < 0.0 { -t } else { t }
    } else if z.is_nan() {
        x
    } else {
        // `1 − tanh z < 2e^{−2z} < ε/2` from z ≈ 19.1 on: exactly ±1.
        if x < 0.0 { -1.0 } else { 1.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::tanh;

    #[test]
    fn tanh_is_within_two_epsilon_of_libm_and_keeps_its_limits() {
        let mut worst: f64 = 0.0;
        // Dense over [-25, 25] (both branches and their seam at 0.625),
        // then small arguments down to subnormal-free tiny ones.
        let grid = (-2_500_000..=2_500_000).map(|k| f64::from(k) * 1e-5);
        let tiny = (1..300).flat_map(|e| [1.37f64.powi(-e), -(1.37f64.powi(-e))]);
        for x in grid.chain(tiny) {
            let (t, r) = (tanh(x), libm::tanh(x));
            if r != 0.0 {
                worst = worst.max(((t - r) / r).abs() / f64::EPSILON);
            } else {
                assert_eq!(t, 0.0);
            }
            assert_eq!(tanh(-x), -t, "odd at {x}");
        }
        assert!(worst <= 2.0, "worst relative difference {worst} ε");
        assert_eq!(tanh(1e3), 1.0);
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        assert!(tanh(f64::NAN).is_nan());
    }
}
