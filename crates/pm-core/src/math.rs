//! Elementary functions of the control laws, cheaper than libm's where a
//! cycle evaluates many of them: [`tanh`] (the BP networks' activations,
//! Fig 3, and the Coulomb shape of [`crate::friction`]), and the 3×3
//! symmetric positive-definite factorisation [`SpdFactor`] of the forward
//! dynamics.

use crate::{Mat3, Real, Vec3};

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

/// The square-root-free Cholesky factorisation `A = L D Lᵀ` of a
/// symmetric positive-definite 3×3 `A` (Golub & Van Loan, *Matrix
/// Computations*, §4.1), unrolled, with the pivots' reciprocals kept: three
/// divisions to factor, none to solve (a division costs several products).
/// What the forward dynamics solves eq 23's `M Ẍ = F` with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpdFactor {
    /// `L`'s strict lower triangle `[l₁₀, l₂₀, l₂₁]` (unit diagonal).
    lower: [Real; 3],
    /// `1 / D_kk`.
    inverse_pivots: [Real; 3],
}

impl SpdFactor {
    /// The factor of `a` (its lower triangle is read); `None` unless every
    /// pivot `D_kk` is positive, so a NaN, an indefinite or a singular `a`
    /// is refused as Cholesky's test would refuse it.
    #[must_use]
    pub fn new(a: &Mat3) -> Option<Self> {
        // A pivot that is not positive (NaN included) ends the factorisation.
        let pivot = |d: Real| (d > 0.0).then_some(d);
        let r0 = pivot(a[(0, 0)])?.recip();
        let (a10, a20) = (a[(1, 0)], a[(2, 0)]);
        let (l10, l20) = (a10 * r0, a20 * r0);
        let r1 = pivot(a[(1, 1)] - l10 * a10)?.recip();
        let a21 = a[(2, 1)] - l20 * a10;
        let l21 = a21 * r1;
        let r2 = pivot(a[(2, 2)] - l20 * a20 - l21 * a21)?.recip();
        Some(Self {
            lower: [l10, l20, l21],
            inverse_pivots: [r0, r1, r2],
        })
    }

    /// `A⁻¹ b`: `L y = b`, then `D Lᵀ x = y`.
    #[must_use]
    pub fn solve(&self, b: &Vec3) -> Vec3 {
        let [l10, l20, l21] = self.lower;
        let [r0, r1, r2] = self.inverse_pivots;
        let y1 = b[1] - l10 * b[0];
        let y2 = b[2] - l20 * b[0] - l21 * y1;
        let x2 = y2 * r2;
        let x1 = y1 * r1 - l21 * x2;
        let x0 = b[0] * r0 - l10 * x1 - l20 * x2;
        Vec3::new(x0, x1, x2)
    }
}

/// Test matrices: the `k`-th of a deterministic sequence of symmetric
/// positive-definite `G Gᵀ + 10^{−(k mod 8)} I` (`G` uniform in [−1, 1)),
/// condition numbers up to about 10⁸.
#[cfg(test)]
pub(crate) fn test_spd_matrix(rng: &mut crate::control::rng::SplitMix64, k: i32) -> Mat3 {
    let g = Mat3::from_fn(|_, _| rng.next_symmetric(1.0));
    g * g.transpose() + Mat3::identity() * 10f64.powi(-(k % 8))
}

#[cfg(test)]
mod tests {
    use super::{SpdFactor, tanh, test_spd_matrix};
    use crate::control::rng::SplitMix64;
    use crate::{Mat3, Vec3};

    #[test]
    fn spd_factor_solves_as_lu_and_refuses_what_is_not_positive_definite() {
        // The reference is nalgebra's partial-pivoting LU.
        let mut rng = SplitMix64::new(31);
        let mut worst: f64 = 0.0;
        for k in 0..20_000 {
            let a = test_spd_matrix(&mut rng, k);
            let b = Vec3::from_fn(|_, _| rng.next_symmetric(1.0)) * 10f64.powi(k % 5);
            let f = SpdFactor::new(&a).expect("positive definite");
            let x = f.solve(&b);
            let lu = a.lu().solve(&b).expect("regular");
            // Backward-stable solves agree to cond(A)·ε relative.
            let cond = a.norm() * a.try_inverse().unwrap().norm();
            worst = worst.max((x - lu).norm() / (lu.norm() * cond * f64::EPSILON));
        }
        assert!(worst < 10.0, "worst {worst} cond·ε");
        let indefinite = Mat3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert_eq!(SpdFactor::new(&indefinite), None);
        assert_eq!(SpdFactor::new(&Mat3::zeros()), None);
        let mut rank_two = Mat3::identity();
        rank_two[(2, 2)] = 0.0;
        assert_eq!(SpdFactor::new(&rank_two), None);
        let mut nan = Mat3::identity();
        nan[(1, 1)] = f64::NAN;
        assert_eq!(SpdFactor::new(&nan), None);
        assert_eq!(SpdFactor::new(&(-Mat3::identity())), None);
    }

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
