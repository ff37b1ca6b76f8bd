//! Forward kinematics from the four measured limb lengths (SPEC §3): damped
//! Gauss-Newton (Levenberg-Marquardt) on the least-squares residual
//! `r(X) = d(X) − d_measured`.
//!
//! Four lengths over-determine the three task coordinates, so a solution
//! comes with a residual: zero (to rounding) for lengths that belong to a
//! pose, non-zero when a sensor is wrong. [`forward_kinematics`] reports it
//! and rejects lengths whose residual exceeds
//! [`FkOptions::residual_tolerance`].
//!
//! ## Algorithm
//! Each iteration solves `(J_0ᵀJ_0 + λ·diag(J_0ᵀJ_0)) δ = −J_0ᵀ r` (Marquardt
//! scaling), accepts the step if it does not raise `|r|²` beyond the
//! rounding of `|r|²` (`8ε Σ |r_i| d_i`: near the solution of inconsistent
//! lengths a step lowers it by less than that) and stays a valid pose
//! (then `λ ← λ/10`, and 0 once below 10⁻¹⁵), otherwise rejects it (`λ ← max(10λ, λ_r)`,
//! [`REJECTED_STEP_DAMPING`] `λ_r = 10⁻³`). It stops when a step is shorter
//! than [`FkOptions::step_tolerance`] (∞-norm, m and rad).
//!
//! **Undamped first.** The default [`FkOptions::initial_damping`] is 0: the
//! iteration starts as Gauss-Newton, which converges quadratically for
//! consistent lengths, and turns into Levenberg-Marquardt only when a step
//! fails (or the Gram matrix does not factor). A control loop starts from
//! the previous sample's pose, within one sample's motion (≤ 10⁻³ m or rad
//! at 1 kHz on eq 44's trajectory) of the solution, where the undamped step
//! is the best one: 3 iterations there instead of the 5 that a start at
//! `λ = 10⁻³` needs (each damped step keeps a factor ≈ λ of the error).
//! When the last iteration is undamped, its Cholesky factor is the Gram
//! matrix's and gives `J_f` (after the rank check) without a second one.

use crate::error::KinematicsError;
use crate::inverse_kinematics::{LimbGeometry, check_stroke, inverse_kinematics};
use crate::jacobian::{ForwardJacobian, check_rank, conditioning, gram_cholesky, inverse_jacobian};
use crate::{JointVector, Mat3, Params, Real, TaskVector};
use nalgebra::Cholesky;

/// Settings of [`forward_kinematics`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkOptions {
    /// Stop when a step's ∞-norm is below this (m / rad). Default `1e-13`.
    pub step_tolerance: Real,
    /// Iteration cap (accepted and rejected steps). Default 60.
    pub max_iterations: usize,
    /// Largest admissible residual norm `|d(X) − d_measured|` at the solution
    /// (m). Default `1e-6` (a micrometre: encoder resolution class).
    pub residual_tolerance: Real,
    /// Marquardt damping λ of the first iteration (`≥ 0`). Default `0`:
    /// Gauss-Newton first (module docs, *Undamped first*); a rejected step
    /// raises λ to at least [`REJECTED_STEP_DAMPING`].
    pub initial_damping: Real,
}

impl Default for FkOptions {
    fn default() -> Self {
        Self {
            step_tolerance: 1e-13,
            max_iterations: 60,
            residual_tolerance: 1e-6,
            initial_damping: 0.0,
        }
    }
}

/// The least damping λ after a rejected step (module docs): the step that
/// failed is retried at `λ = max(10λ, λ_r)`, so an undamped start turns
/// into Levenberg-Marquardt at `λ_r`.
pub const REJECTED_STEP_DAMPING: Real = 1e-3;

/// A forward-kinematics solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForwardKinematics {
    /// Limb geometry at the solution; `limbs.pose.task` is the solution `X`.
    pub limbs: LimbGeometry,
    /// Residual `d(X) − d_measured` per limb (m).
    pub residual: JointVector,
    /// `J_f = J_0⁺` at the solution (eq 7, SPEC §3's left inverse), from the
    /// last iterate's `J_0` and the Cholesky factor of its rank check: what
    /// [`crate::jacobian::forward_jacobian`] of `J_0(X)` returns.
    pub forward_jacobian: ForwardJacobian,
    /// Iterations used.
    pub iterations: usize,
}

impl ForwardKinematics {
    /// The solution `X = [z, α, β]`.
    #[must_use]
    pub fn task(&self) -> TaskVector {
        self.limbs.pose.task
    }

    /// `|d(X) − d_measured|` (m).
    #[must_use]
    pub fn residual_norm(&self) -> Real {
        self.residual.norm()
    }
}

/// Task coordinates from measured limb lengths, starting at `initial`
/// (the previous cycle's solution in a control loop).
///
/// # Errors
/// * [`KinematicsError::NotFinite`]: a length or the initial guess is not finite;
/// * [`KinematicsError::OutOfStroke`]: a length outside the stroke (such a
///   length cannot be measured on the machine);
/// * errors of [`crate::pose::pose`] for an invalid initial guess;
/// * [`KinematicsError::NotConverged`]: no convergence within the cap
///   (unreachable lengths end here or in the next one);
/// * [`KinematicsError::SingularJacobian`]: the solution is singular;
/// * [`KinematicsError::InconsistentLengths`]: the least-squares residual
///   exceeds [`FkOptions::residual_tolerance`].
pub fn forward_kinematics(
    params: &Params,
    lengths: &JointVector,
    initial: &TaskVector,
    options: &FkOptions,
) -> Result<ForwardKinematics, KinematicsError> {
    check_stroke(params, lengths)?;
    iterate(
        params,
        lengths,
        inverse_kinematics(params, initial)?,
        options,
    )
}

/// [`forward_kinematics`] from the limb geometry of the start pose, as
/// [`inverse_kinematics`] returns it (a control loop's previous solution,
/// [`ForwardKinematics::limbs`]): the same iterates without the start's
/// inverse kinematics.
///
/// # Errors
/// As [`forward_kinematics`]; [`KinematicsError::NotFinite`] also for a
/// start geometry with a non-finite length.
pub fn forward_kinematics_from(
    params: &Params,
    lengths: &JointVector,
    start: &LimbGeometry,
    options: &FkOptions,
) -> Result<ForwardKinematics, KinematicsError> {
    check_stroke(params, lengths)?;
    if !start.lengths.iter().all(|d| d.is_finite()) {
        return Err(KinematicsError::NotFinite);
    }
    iterate(params, lengths, *start, options)
}

/// The iteration of the module docs from `limbs`, for checked `lengths`.
fn iterate(
    params: &Params,
    lengths: &JointVector,
    mut limbs: LimbGeometry,
    options: &FkOptions,
) -> Result<ForwardKinematics, KinematicsError> {
    let mut residual = limbs.lengths - lengths;
    let mut cost = residual.norm_squared();
    let mut lambda = options.initial_damping;
    for iteration in 1..=options.max_iterations {
        let j0 = inverse_jacobian(&limbs);
        let gram = j0.transpose() * j0;
        let gradient = j0.transpose() * residual;
        let damped = gram + Mat3::from_diagonal(&gram.diagonal()) * lambda;
        let Some(chol) = Cholesky::new(damped) else {
            if lambda == 0.0 {
                // Undamped and not numerically positive definite: damp.
                lambda = REJECTED_STEP_DAMPING;
                continue;
            }
            return Err(KinematicsError::SingularJacobian {
                sigma_min: conditioning(&j0).sigma_min,
            });
        };
        let step = -chol.solve(&gradient);
        if !(step.amax() > options.step_tolerance) {
            if step.iter().any(|v| !v.is_finite()) {
                return Err(KinematicsError::NotFinite);
            }
            // Undamped, `chol` is the Gram matrix's factor.
            let gram_factor = if lambda == 0.0 {
                check_rank(&j0, chol)?
            } else {
                gram_cholesky(&j0)?
            };
            return finish(limbs, residual, iteration, &j0, &gram_factor, options);
        }
        let rejected = (lambda * 10.0).max(REJECTED_STEP_DAMPING);
        // The rounding of |r|²: each `r_i = d_i(X) − d_i` carries the
        // inverse kinematics' rounding, a few ε·d_i, so |r|² is uncertain by
        // about `2 Σ |r_i| · 4ε d_i`. Near the solution of inconsistent
        // lengths (a residual of a millimetre) a step lowers |r|² by less
        // than that; rejecting it would damp the iteration into stopping
        // short (a gradient `J_0ᵀ r` of 10⁻¹¹ instead of 10⁻¹⁶).
        let rounding = 8.0 * Real::EPSILON * residual.abs().dot(&lengths.abs());
        match inverse_kinematics(params, &(limbs.pose.task + step)) {
            Ok(trial) => {
                let trial_residual = trial.lengths - lengths;
                let trial_cost = trial_residual.norm_squared();
                if trial_cost <= cost + rounding {
                    limbs = trial;
                    residual = trial_residual;
                    cost = trial_cost;
                    // Below 1e-15 the damping is rounding: undamped from there.
                    let next = lambda * 0.1;
                    lambda = if next < 1e-15 { 0.0 } else { next };
                } else {
                    lambda = rejected;
                }
            }
            Err(_) => lambda = rejected,
        }
    }
    Err(KinematicsError::NotConverged {
        iterations: options.max_iterations,
        residual: libm::sqrt(cost),
    })
}

fn finish(
    limbs: LimbGeometry,
    residual: JointVector,
    iterations: usize,
    j0: &crate::jacobian::InverseJacobian,
    gram_factor: &Cholesky<Real, nalgebra::U3>,
    options: &FkOptions,
) -> Result<ForwardKinematics, KinematicsError> {
    let forward_jacobian = gram_factor.solve(&j0.transpose());
    let norm = residual.norm();
    if !(norm <= options.residual_tolerance) {
        return Err(KinematicsError::InconsistentLengths {
            residual: norm,
            tolerance: options.residual_tolerance,
        });
    }
    Ok(ForwardKinematics {
        limbs,
        residual,
        forward_jacobian,
        iterations,
    })
}
