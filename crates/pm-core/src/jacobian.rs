//! Velocity Jacobians (eq 3–4), the acceleration bias `J̇_0 Ẋ` (eq 5–6), the
//! forward Jacobian `J_f = J_0⁺` (eq 7, left inverse per SPEC §3) and the
//! conditioning of `J_0`.
//!
//! ## Conventions
//! * `J_p = [J_vp; J_wp]` (6×3) maps `Ẋ` to the platform twist
//!   `[v_p; ω_p]` at A, base frame.
//! * `J_q` (4×6), row i = `[s_iᵀ, (a_i × s_i)ᵀ]`, maps that twist to `q̇`.
//! * `J_0 = J_q J_p` (4×3): `q̇ = J_0 Ẋ`. Its columns have mixed units
//!   (m/m for z, m/rad for α, β), so its singular values and condition number
//!   are those of this particular scaling; they are a singularity *indicator*,
//!   not a unit-free dexterity index.
//! * `J_0` has full column rank away from singularities, so
//!   `J_0⁺ = (J_0ᵀ J_0)⁻¹ J_0ᵀ` and `J_0⁺ J_0 = I₃` (SPEC §3; the paper's
//!   right-inverse formula and `J_0 J_0⁺ = I` cannot hold for a 4×3 matrix).

use crate::error::KinematicsError;
use crate::inverse_kinematics::LimbGeometry;
use crate::pose::Pose;
use crate::{JointVector, LIMBS, Mat3, Real, TaskVector, Vec3};
use nalgebra::{Cholesky, Matrix3x4, Matrix4x3, SMatrix, SymmetricEigen};

/// `J_0` (4×3): `q̇ = J_0 Ẋ` (eq 3).
pub type InverseJacobian = Matrix4x3<Real>;
/// `J_f = J_0⁺` (3×4): `Ẋ = J_f q̇` for consistent `q̇` (eq 7).
pub type ForwardJacobian = Matrix3x4<Real>;
/// `J_p` (6×3), `J_q` (4×6) as stacked matrices.
pub type PlatformJacobianMatrix = SMatrix<Real, 6, 3>;
/// `J_q` (4×6).
pub type JointJacobian = SMatrix<Real, 4, 6>;

/// `J_vp` and `J_wp` (eq 4): platform linear velocity of A and angular
/// velocity, both in the base frame, per unit `Ẋ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatformJacobian {
    /// `J_vp = [[0,0,0], [−tan α, −z sec²α, 0], [1,0,0]]`: `v_p = J_vp Ẋ`.
    pub linear: Mat3,
    /// `J_wp = [[0,1,0], [0,0,cos α], [0,0,sin α]]`: `ω_p = J_wp Ẋ`.
    pub angular: Mat3,
}

impl PlatformJacobian {
    /// The stacked 6×3 `J_p = [J_vp; J_wp]`.
    #[must_use]
    pub fn stacked(&self) -> PlatformJacobianMatrix {
        let mut j = PlatformJacobianMatrix::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.linear);
        j.fixed_view_mut::<3, 3>(3, 0).copy_from(&self.angular);
        j
    }
}

/// `J_vp`, `J_wp` of a pose (eq 4).
#[must_use]
pub fn platform_jacobian(pose: &Pose) -> PlatformJacobian {
    let z = pose.task[0];
    let (sa, ca) = pose.sin_cos_alpha();
    let sec2 = 1.0 / (ca * ca);
    #[rustfmt::skip]
    let linear = Mat3::new(
        0.0,      0.0,        0.0,
        -sa / ca, -z * sec2,  0.0,
        1.0,      0.0,        0.0,
    );
    #[rustfmt::skip]
    let angular = Mat3::new(
        0.0, 1.0, 0.0,
        0.0, 0.0, ca,
        0.0, 0.0, sa,
    );
    PlatformJacobian { linear, angular }
}

/// Time derivatives of the platform Jacobians along `ẋ`: `(J̇_vp, J̇_wp)`
/// (the lower block of eq 6's middle factor).
#[must_use]
pub fn platform_jacobian_rate(pose: &Pose, xdot: &TaskVector) -> PlatformJacobian {
    let z = pose.task[0];
    let (zd, ad) = (xdot[0], xdot[1]);
    let (sa, ca) = pose.sin_cos_alpha();
    let sec2 = 1.0 / (ca * ca);
    let tan = sa / ca;
    let mut linear = Mat3::zeros();
    linear[(1, 0)] = -sec2 * ad;
    linear[(1, 1)] = -(zd * sec2 + 2.0 * z * sec2 * tan * ad);
    let mut angular = Mat3::zeros();
    angular[(1, 2)] = -sa * ad;
    angular[(2, 2)] = ca * ad;
    PlatformJacobian { linear, angular }
}

/// `J_q` (eq 3): row i = `[s_iᵀ, (a_i × s_i)ᵀ]`.
#[must_use]
pub fn joint_jacobian(limbs: &LimbGeometry) -> JointJacobian {
    let mut j = JointJacobian::zeros();
    for i in 0..LIMBS {
        let s = limbs.directions[i];
        let m = limbs.platform_offsets[i].cross(&s);
        j.fixed_view_mut::<1, 3>(i, 0).copy_from(&s.transpose());
        j.fixed_view_mut::<1, 3>(i, 3).copy_from(&m.transpose());
    }
    j
}

/// Jacobian of platform joint i's velocity: `v_ai = J_ai Ẋ` with
/// `J_ai = J_vp − [a_i]× J_wp` (eq 12–13 with eq 4 folded in).
#[must_use]
pub fn platform_joint_jacobian(limbs: &LimbGeometry, jp: &PlatformJacobian, limb: usize) -> Mat3 {
    jp.linear - cross_columns(&limbs.platform_offsets[limb], &jp.angular)
}

/// `[a]× J`, column by column (`a × J_k`: 18 products instead of 27).
#[inline]
pub(crate) fn cross_columns(a: &Vec3, j: &Mat3) -> Mat3 {
    Mat3::from_columns(&[
        a.cross(&j.column(0).into_owned()),
        a.cross(&j.column(1).into_owned()),
        a.cross(&j.column(2).into_owned()),
    ])
}

/// `J_0 = J_q J_p` (4×3, eq 3–4): `q̇ = J_0 Ẋ`. Row i is `s_iᵀ J_ai`, which
/// is how it is computed (same result, fewer flops).
#[must_use]
pub fn inverse_jacobian(limbs: &LimbGeometry) -> InverseJacobian {
    let jp = platform_jacobian(&limbs.pose);
    let mut j0 = InverseJacobian::zeros();
    for i in 0..LIMBS {
        let row = limbs.directions[i].transpose() * platform_joint_jacobian(limbs, &jp, i);
        j0.set_row(i, &row);
    }
    j0
}

/// The acceleration bias `J̇_0 Ẋ` (eq 5–6), so that `q̈ = J_0 Ẍ + J̇_0 Ẋ`.
///
/// Computed from `d̈_i = ṡ_i·v_ai + s_i·v̇_ai` with `Ẍ = 0`:
/// `(|v_ai|² − ḋ_i²)/d_i + s_i·(J̇_vp Ẋ + (J̇_wp Ẋ) × a_i + ω_p × (ω_p × a_i))`
/// (eq 18). A non-finite `xdot` gives a non-finite result.
#[must_use]
pub fn acceleration_bias(limbs: &LimbGeometry, xdot: &TaskVector) -> JointVector {
    let jp = platform_jacobian(&limbs.pose);
    let jpd = platform_jacobian_rate(&limbs.pose, xdot);
    let v_p = jp.linear * xdot;
    let w_p = jp.angular * xdot;
    let a_p_bias = jpd.linear * xdot;
    let alpha_p_bias = jpd.angular * xdot;
    let mut bias = JointVector::zeros();
    for i in 0..LIMBS {
        let a = limbs.platform_offsets[i];
        let s = limbs.directions[i];
        let v_a = v_p + w_p.cross(&a);
        let d_dot = s.dot(&v_a);
        let acc_a = a_p_bias + alpha_p_bias.cross(&a) + w_p.cross(&w_p.cross(&a));
        bias[i] = (v_a.norm_squared() - d_dot * d_dot) / limbs.lengths[i] + s.dot(&acc_a);
    }
    bias
}

/// Singular values of `J_0` that matter for singularity checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conditioning {
    /// Smallest singular value of `J_0` (zero at a singularity).
    pub sigma_min: Real,
    /// Largest singular value of `J_0`.
    pub sigma_max: Real,
}

impl Conditioning {
    /// `σ_max / σ_min` (∞ at a singularity).
    #[must_use]
    pub fn condition_number(&self) -> Real {
        if self.sigma_min > 0.0 {
            self.sigma_max / self.sigma_min
        } else {
            Real::INFINITY
        }
    }
}

/// Singular values of `J_0` from the eigenvalues of `J_0ᵀ J_0` (3×3).
#[must_use]
pub fn conditioning(j0: &InverseJacobian) -> Conditioning {
    let eig = SymmetricEigen::new(j0.transpose() * j0).eigenvalues;
    let sv = |l: Real| libm::sqrt(l.max(0.0));
    Conditioning {
        sigma_min: sv(eig.min()),
        sigma_max: sv(eig.max()),
    }
}

/// Smallest `σ_min(J_0)` below which [`forward_jacobian`] reports a
/// singularity. Along the paper trajectory `σ_min` stays above 0.21.
pub const SIGMA_MIN_SINGULAR: Real = 1e-9;

/// `J_f = J_0⁺ = (J_0ᵀ J_0)⁻¹ J_0ᵀ` (eq 7 with SPEC §3's left inverse), so
/// that `J_f J_0 = I₃` and `Ẋ = J_f q̇` for every consistent `q̇ = J_0 Ẋ`.
///
/// # Errors
/// [`KinematicsError::SingularJacobian`] if `σ_min(J_0) <`
/// [`SIGMA_MIN_SINGULAR`] or `J_0ᵀ J_0` is not numerically positive definite.
pub fn forward_jacobian(j0: &InverseJacobian) -> Result<ForwardJacobian, KinematicsError> {
    Ok(gram_cholesky(j0)?.solve(&j0.transpose()))
}

/// Cholesky factor of `J_0ᵀ J_0` after the rank check of
/// [`forward_jacobian`]. Cheap on the common path: `σ_min² ≥ 1/tr((J_0ᵀJ_0)⁻¹)`
/// (as `tr(G⁻¹) = Σ 1/λ_i ≥ 1/λ_min`), so only when that bound is below the
/// threshold are the singular values computed.
///
/// # Errors
/// As [`forward_jacobian`].
pub fn gram_cholesky(
    j0: &InverseJacobian,
) -> Result<Cholesky<Real, nalgebra::U3>, KinematicsError> {
    let singular = || KinematicsError::SingularJacobian {
        sigma_min: conditioning(j0).sigma_min,
    };
    let chol = Cholesky::new(j0.transpose() * j0).ok_or_else(singular)?;
    check_rank(j0, chol)
}

/// `tr(A⁻¹) = |L⁻¹|_F²` for `A = L Lᵀ` (`A⁻¹ = L⁻ᵀ L⁻¹`), from the lower
/// triangle of `l`, with `L⁻¹` in closed form: three divisions, where
/// `Cholesky::inverse` solves three columns (eighteen). Only
/// [`check_rank`]'s threshold reads it, so its rounding never reaches a
/// result.
fn inverse_trace(l: &Mat3) -> Real {
    let (m00, m11, m22) = (l[(0, 0)].recip(), l[(1, 1)].recip(), l[(2, 2)].recip());
    let m10 = -l[(1, 0)] * m00 * m11;
    let m21 = -l[(2, 1)] * m11 * m22;
    let m20 = -(l[(2, 0)] * m00 + l[(2, 1)] * m10) * m22;
    m00 * m00 + m11 * m11 + m22 * m22 + m10 * m10 + m21 * m21 + m20 * m20
}

/// [`gram_cholesky`]'s rank check of an existing Cholesky factor `chol` of
/// `J_0ᵀ J_0` (e.g. the last undamped iteration's in
/// [`crate::forward_kinematics`]); returns it if `J_0` is not singular.
///
/// # Errors
/// As [`forward_jacobian`].
pub(crate) fn check_rank(
    j0: &InverseJacobian,
    chol: Cholesky<Real, nalgebra::U3>,
) -> Result<Cholesky<Real, nalgebra::U3>, KinematicsError> {
    let bound = 1.0 / inverse_trace(chol.l_dirty());
    if bound >= SIGMA_MIN_SINGULAR * SIGMA_MIN_SINGULAR {
        return Ok(chol);
    }
    let sigma_min = conditioning(j0).sigma_min;
    if sigma_min >= SIGMA_MIN_SINGULAR {
        Ok(chol)
    } else {
        Err(KinematicsError::SingularJacobian { sigma_min })
    }
}

/// `J̇_0` as a matrix along `xdot` (eq 6): row i is
/// `ṡ_iᵀ J_ai + s_iᵀ J̇_ai`, with `J̇_ai = J̇_vp − [ȧ_i]× J_wp − [a_i]× J̇_wp`,
/// `ȧ_i = ω_p × a_i` and `ṡ_i = (v_ai − ḋ_i s_i)/d_i`. `J̇_0 · xdot`
/// equals [`acceleration_bias`]; needed where `J̇_0` multiplies something
/// else (the joint-space dynamics, eq 28).
#[must_use]
pub fn inverse_jacobian_rate(limbs: &LimbGeometry, xdot: &TaskVector) -> InverseJacobian {
    let jp = platform_jacobian(&limbs.pose);
    let jpd = platform_jacobian_rate(&limbs.pose, xdot);
    let w_p = jp.angular * xdot;
    let mut rate = InverseJacobian::zeros();
    for i in 0..LIMBS {
        let (a, s, d) = (
            limbs.platform_offsets[i],
            limbs.directions[i],
            limbs.lengths[i],
        );
        let ja = platform_joint_jacobian(limbs, &jp, i);
        let ja_dot =
            jpd.linear - w_p.cross(&a).cross_matrix() * jp.angular - a.cross_matrix() * jpd.angular;
        let v_a = ja * xdot;
        let s_dot = (v_a - s * s.dot(&v_a)) / d;
        rate.set_row(i, &(s_dot.transpose() * ja + s.transpose() * ja_dot));
    }
    rate
}

#[cfg(test)]
mod tests {
    use super::inverse_trace;
    use crate::control::rng::SplitMix64;
    use crate::math::test_spd_matrix;
    use nalgebra::Cholesky;

    #[test]
    fn inverse_trace_from_the_factor_equals_the_inverses_trace() {
        // Reference: the explicit inverse.
        let mut rng = SplitMix64::new(32);
        let mut worst: f64 = 0.0;
        for k in 0..10_000 {
            let a = test_spd_matrix(&mut rng, k);
            let inverse = a.try_inverse().unwrap();
            let cond = a.norm() * inverse.norm();
            let t = inverse_trace(Cholesky::new(a).unwrap().l_dirty());
            worst =
                worst.max((t - inverse.trace()).abs() / inverse.trace() / (cond * f64::EPSILON));
        }
        assert!(worst < 10.0, "worst {worst} cond·ε");
    }
}
