//! Actuator force distribution for a task force: the point of redundant
//! actuation (SPEC §3–4, eq 25).
//!
//! Four actuators hold three task coordinates, so `J_0ᵀ τ = F_X` has a
//! one-dimensional family of solutions `τ = τ_0 + λ n`:
//! * `τ_0 = (J_0ᵀ)⁺ F_X = J_0 (J_0ᵀ J_0)⁻¹ F_X`, the minimum-norm solution
//!   (Moore–Penrose, the paper's choice), [`minimum_norm`];
//! * `n`, the unit null-space direction of `J_0ᵀ` ([`null_space`]): an
//!   internal preload λ n that moves nothing. Sign convention: `n_4 ≥ 0`,
//!   i.e. a positive preload pushes harder on the redundant limb 4.
//!
//! Since `τ_0 ⟂ n`, `|τ|² = |τ_0|² + λ²`: the minimum-norm solution inside
//! per-limb bounds is the admissible λ closest to zero. [`bounded`] finds it
//! in closed form (an interval intersection over the four limbs); no
//! iterative solver.

use crate::error::{DistributionError, KinematicsError};
use crate::jacobian::{ForwardJacobian, InverseJacobian, forward_jacobian};
use crate::{JointVector, LIMBS, Real, TaskVector, Vec3};

/// Per-limb force limits (N): `min_i ≤ τ_i ≤ max_i`. A positive `min` is a
/// preload floor (keeps a ball screw out of backlash).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceBounds {
    /// Lower limits (N).
    pub min: JointVector,
    /// Upper limits (N).
    pub max: JointVector,
}

impl ForceBounds {
    /// `±limit` on every limb.
    #[must_use]
    pub fn symmetric(limit: Real) -> Self {
        Self {
            min: JointVector::repeat(-limit),
            max: JointVector::repeat(limit),
        }
    }
}

/// A distributed actuator force `τ = τ_0 + λ n`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distribution {
    /// Actuator forces τ (N), limbs 1–4; `J_0ᵀ τ = F_X`.
    pub forces: JointVector,
    /// The internal preload λ (N) added along [`Distribution::null_space`].
    pub preload: Real,
    /// The unit null-space direction `n` used.
    pub null_space: JointVector,
}

/// Null-space components smaller than this are treated as zero: the limb
/// takes no part in the internal preload.
const NULL_COMPONENT_EPS: Real = 1e-12;

/// The unit vector `n` with `J_0ᵀ n = 0`, `n_4 ≥ 0` (generalised cross
/// product: `n_i = (−1)^i det(J_0 without row i)`, normalised).
///
/// # Errors
/// [`KinematicsError::SingularJacobian`] if `J_0` has lost rank (then the
/// null space is more than one-dimensional).
pub fn null_space(j0: &InverseJacobian) -> Result<JointVector, KinematicsError> {
    // The four minors as triple products of J_0's rows r_k, sharing two
    // cross products: det(r_a, r_b, r_c) = r_a · (r_b × r_c) = r_c · (r_a × r_b).
    let row = |k: usize| Vec3::new(j0[(k, 0)], j0[(k, 1)], j0[(k, 2)]);
    let (r0, r1, r2, r3) = (row(0), row(1), row(2), row(3));
    let (c23, c01) = (r2.cross(&r3), r0.cross(&r1));
    let mut n = JointVector::new(r1.dot(&c23), -r0.dot(&c23), r3.dot(&c01), -r2.dot(&c01));
    let norm = n.norm();
    if !(norm > 1e-12 * (1.0 + j0.norm_squared() * j0.norm())) {
        return Err(KinematicsError::SingularJacobian { sigma_min: 0.0 });
    }
    if n[3] < 0.0 {
        n = -n;
    }
    Ok(n / norm)
}

/// Minimum-norm actuator forces `τ_0 = (J_0ᵀ)⁺ F_X = J_fᵀ F_X` (N), the
/// paper's Moore–Penrose choice: [`minimum_norm_with`] of
/// [`forward_jacobian`]`(j0)`.
///
/// # Errors
/// [`DistributionError::NotFinite`] for a non-finite force, or a finite one
/// so large that the forces overflow; [`DistributionError::Kinematics`] for
/// a singular `J_0`.
pub fn minimum_norm(
    j0: &InverseJacobian,
    task_force: &TaskVector,
) -> Result<JointVector, DistributionError> {
    if task_force.iter().any(|v| !v.is_finite()) {
        return Err(DistributionError::NotFinite);
    }
    minimum_norm_with(&forward_jacobian(j0)?, task_force)
}

/// [`minimum_norm`] from an already computed `J_f = J_0⁺` (e.g.
/// [`crate::forward_kinematics::ForwardKinematics::forward_jacobian`]):
/// `τ_0 = J_fᵀ F_X` (N).
///
/// # Errors
/// [`DistributionError::NotFinite`] for a non-finite force, or a finite one
/// so large that the forces overflow.
pub fn minimum_norm_with(
    jf: &ForwardJacobian,
    task_force: &TaskVector,
) -> Result<JointVector, DistributionError> {
    if task_force.iter().any(|v| !v.is_finite()) {
        return Err(DistributionError::NotFinite);
    }
    let tau = jf.transpose() * task_force;
    // A huge finite force can overflow in the product.
    if tau.iter().any(|v| !v.is_finite()) {
        return Err(DistributionError::NotFinite);
    }
    Ok(tau)
}

/// The minimum-norm τ with `J_0ᵀ τ = F_X` and `bounds.min ≤ τ ≤ bounds.max`.
///
/// # Errors
/// [`DistributionError::NotFinite`], [`DistributionError::EmptyBounds`],
/// [`DistributionError::Kinematics`] (singular `J_0`), and
/// [`DistributionError::Infeasible`] naming the two limbs whose limits
/// collide.
pub fn bounded(
    j0: &InverseJacobian,
    task_force: &TaskVector,
    bounds: &ForceBounds,
) -> Result<Distribution, DistributionError> {
    if bounds
        .min
        .iter()
        .chain(bounds.max.iter())
        .any(|v| !v.is_finite())
    {
        return Err(DistributionError::NotFinite);
    }
    if let Some(i) = (0..LIMBS).find(|&i| bounds.min[i] > bounds.max[i]) {
        return Err(DistributionError::EmptyBounds { limb: i + 1 });
    }
    let tau0 = minimum_norm(j0, task_force)?;
    let n = null_space(j0)?;
    let (mut lo, mut lo_limb) = (Real::NEG_INFINITY, 0);
    let (mut hi, mut hi_limb) = (Real::INFINITY, 0);
    for i in 0..LIMBS {
        let (below, above) = (bounds.min[i] - tau0[i], bounds.max[i] - tau0[i]);
        let (from, to) = if n[i] > NULL_COMPONENT_EPS {
            (below / n[i], above / n[i])
        } else if n[i] < -NULL_COMPONENT_EPS {
            (above / n[i], below / n[i])
        } else if below <= 0.0 && above >= 0.0 {
            continue;
        } else {
            return Err(DistributionError::Infeasible {
                lower_limb: i + 1,
                upper_limb: i + 1,
                lambda_min: Real::INFINITY,
                lambda_max: Real::NEG_INFINITY,
            });
        };
        if from > lo {
            (lo, lo_limb) = (from, i + 1);
        }
        if to < hi {
            (hi, hi_limb) = (to, i + 1);
        }
    }
    let slack = 1e-12 * (1.0 + lo.abs().max(hi.abs()).min(1e12));
    if lo > hi + slack {
        return Err(DistributionError::Infeasible {
            lower_limb: lo_limb,
            upper_limb: hi_limb,
            lambda_min: lo,
            lambda_max: hi,
        });
    }
    let preload = 0.0_f64.max(lo).min(hi.max(lo));
    Ok(Distribution {
        forces: tau0 + n * preload,
        preload,
        null_space: n,
    })
}
