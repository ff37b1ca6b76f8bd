//! Default gain design: pole placement per decoupled axis from the
//! mass-matrix diagonal, and the paper's gains (eq 45, §6) for comparison.
//!
//! ## Why not the paper's numbers by default
//! * Eq 45's joint gains `Kp = 1100 N/m`, `Kd = 20 N·s/m` act on limbs whose
//!   joint-space masses at the home pose (diagonal of
//!   `J_123⁻ᵀ M J_123⁻¹`) are 57, 3.2 and 57 kg: `ω = √(Kp/m) ≈ 4.4 rad/s`
//!   and a damping ratio `Kd/(2√(Kp m)) ≈ 0.04` on limbs 1 and 3.
//! * The literal BP-PID law `Δu = K (Kp Δe + Ki e + Kd Δ²e)` with network
//!   outputs near 0.5 and `K = 8700` on z (17.1 kg) amounts to continuous
//!   gains `k_p = 4350 N/m`, `k_i = 4.35·10⁶ N/(m·s)`, `k_d = 4.35 N·s/m`:
//!   `m s³ + k_d s² + k_p s + k_i` has `k_d k_p < m k_i`, so it is unstable
//!   (Routh), by a factor of about 4000.
//!
//! ## The design used instead
//! For an axis of mass `m` under PID, `m s³ + k_d s² + k_p s + k_i = 0`;
//! placing the three poles at `−ω` gives `k_d = 3mω`, `k_p = 3mω²`,
//! `k_i = mω³` ([`triple_pole`]); Routh's margin is then
//! `k_d k_p / (m k_i) = 9`, so the loop stays stable when the true mass is
//! up to nine times the design mass. The masses are the diagonal of the
//! paper model's `M(X)` (task space; diagonal at the home pose) or the
//! limbs' apparent masses ([`joint_space_design`]) at the home pose
//! `[0.7, 0, 0]`.
//!
//! ## The default bandwidth
//! [`DEFAULT_BANDWIDTH`] = 80 rad/s (a 12th of the 1 kHz sampling rate),
//! chosen on the realistic plant (2 ms drive lag, friction, noise, a
//! one-sample delay) with the machine-tool compensations on
//! ([`super::friction`], [`super::drive`], [`super::observer`]): **half the
//! bandwidth at which that loop loses stability at the model's payload**
//! (150 rad/s degrades, 160 rad/s diverges). At 80 rad/s every case of a
//! 0.6–2× platform and plant friction ×1.0–1.3 tracks eq 44 to ≤ 1.2·10⁻⁵ m
//! worst-limb RMS (the map is in the project's `docs/accuracy.md`); a
//! platform 2.5–3× the model's is better served by 40 rad/s. It was 40 rad/s
//! before the compensations: the uncompensated loop on that plant is
//! friction-limited at every bandwidth (6.5·10⁻⁴ m at 40, 1.0·10⁻⁴ m at 80)
//! and stable to about 110 rad/s. On the ideal plant 80 rad/s tracks eq 44
//! to 3.5·10⁻⁸ m (2.8·10⁻⁷ m at 40).

use super::ControlError;
use super::pid::PidGains;
use crate::dynamics::{Model, body_jacobians, mass_matrix};
use crate::inverse_kinematics::inverse_kinematics;
use crate::{Mat3, Params, Real, TaskVector};
use nalgebra::Vector3;

/// Default closed-loop bandwidth ω of the task-space design (rad/s; module
/// docs for the choice).
pub const DEFAULT_BANDWIDTH: Real = 80.0;

/// The largest `ω T_s` of the default design: at sample times above
/// [`DEFAULT_BANDWIDTH`]'s 1 ms the default bandwidth drops to
/// `MAX_BANDWIDTH_SAMPLE_PRODUCT / T_s` (40 rad/s at 200 Hz, the design
/// that served there before 80 rad/s became the default; at 200 Hz the
/// 80 rad/s design saturates limbs 1 and 3 and a dropped frame makes it
/// diverge). [`default_bandwidth`] applies it.
pub const MAX_BANDWIDTH_SAMPLE_PRODUCT: Real = 0.2;

/// A design's default bandwidth `nominal` (rad/s; [`DEFAULT_BANDWIDTH`] or
/// [`JOINT_BANDWIDTH`]) at sample time `ts` (s): `nominal`, or
/// [`MAX_BANDWIDTH_SAMPLE_PRODUCT`]` / ts` if that is lower.
#[must_use]
pub fn default_bandwidth(nominal: Real, ts: Real) -> Real {
    nominal.min(MAX_BANDWIDTH_SAMPLE_PRODUCT / ts)
}

/// Default bandwidth of the joint-space design (rad/s). Lower than the
/// task-space one because the per-limb design ignores the coupling of limbs
/// 1 and 3 ([`joint_space_design`]): their common mode has a fifth of the
/// design mass, so its derivative loop crosses over near `15.5 ω`, which must
/// stay below `(π/2)/(3 ms) ≈ 520 rad/s` for a one-sample delay plus a 2 ms
/// drive lag. At 40 rad/s the realistic preset oscillates at 78 Hz; at 30 it
/// does not.
pub const JOINT_BANDWIDTH: Real = 30.0;

/// The pose the design linearises about: the centre of the paper trajectory.
pub const DESIGN_POSE: [Real; 3] = [0.7, 0.0, 0.0];

/// Continuous PID gains of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisGains {
    /// Proportional gain (force per unit error).
    pub kp: Real,
    /// Integral gain (force per unit error per second).
    pub ki: Real,
    /// Derivative gain (force·s per unit error).
    pub kd: Real,
}

/// Triple pole at `−omega` for an axis of mass `mass` (module docs).
#[must_use]
pub fn triple_pole(mass: Real, omega: Real) -> AxisGains {
    AxisGains {
        kp: 3.0 * mass * omega * omega,
        ki: mass * omega * omega * omega,
        kd: 3.0 * mass * omega,
    }
}

fn check_bandwidth(omega: Real) -> Result<(), ControlError> {
    if omega.is_finite() && omega > 0.0 {
        Ok(())
    } else {
        Err(ControlError::InvalidConfig { name: "bandwidth" })
    }
}

/// Task-space mass matrix of the paper model at [`DESIGN_POSE`].
pub(crate) fn design_mass_matrix(
    params: &Params,
) -> Result<(Mat3, crate::jacobian::InverseJacobian), ControlError> {
    let limbs = inverse_kinematics(params, &TaskVector::from(DESIGN_POSE))
        .map_err(|_| ControlError::InvalidConfig { name: "params" })?;
    let bj = body_jacobians(params, &limbs, Model::Paper);
    Ok((mass_matrix(&bj), bj.inverse_jacobian))
}

/// Per task coordinate (z, α, β): [`triple_pole`] on the diagonal of `M`.
///
/// # Errors
/// [`ControlError::InvalidConfig`] for a non-positive bandwidth (`bandwidth`)
/// or parameters whose design pose is degenerate (`params`).
pub fn task_space_design(params: &Params, omega: Real) -> Result<[AxisGains; 3], ControlError> {
    check_bandwidth(omega)?;
    let (m, _) = design_mass_matrix(params)?;
    Ok([
        triple_pole(m[(0, 0)], omega),
        triple_pole(m[(1, 1)], omega),
        triple_pole(m[(2, 2)], omega),
    ])
}

/// Per position-controlled limb (1–3): [`triple_pole`] on the diagonal of
/// the joint-space mass `J_123⁻ᵀ M J_123⁻¹` (`J_123`: rows 1–3 of `J_0`;
/// 57, 3.2 and 57 kg at home). Limbs 1 and 3 are strongly coupled
/// (off-diagonal −46 kg): their common (z) mode has 11 kg and their
/// differential (α) mode 103 kg, so the decoupled design is 5× stiff on the
/// first and 2× soft on the second; hence [`JOINT_BANDWIDTH`]. (Designing
/// on the apparent masses `1/(J_123 M⁻¹ J_123ᵀ)_ii` instead, 19.9 kg, makes
/// the α mode too soft: millimetre errors even on the ideal plant.)
///
/// # Errors
/// As [`task_space_design`]; also `params` if `J_123` is singular there.
pub fn joint_space_design(params: &Params, omega: Real) -> Result<PidGains<3>, ControlError> {
    check_bandwidth(omega)?;
    let (m, j0) = design_mass_matrix(params)?;
    let j123: Mat3 = j0.fixed_rows::<3>(0).into_owned();
    let inv = j123
        .try_inverse()
        .ok_or(ControlError::InvalidConfig { name: "params" })?;
    let mq = inv.transpose() * m * inv;
    let g = [0, 1, 2].map(|i| triple_pole(mq[(i, i)], omega));
    Ok(PidGains {
        kp: Vector3::new(g[0].kp, g[1].kp, g[2].kp),
        ki: Vector3::new(g[0].ki, g[1].ki, g[2].ki),
        kd: Vector3::new(g[0].kd, g[1].kd, g[2].kd),
    })
}
