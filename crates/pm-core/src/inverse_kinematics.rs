//! Inverse kinematics: limb lengths, directions and joint points for a pose
//! (SPEC §2, paper §3).
//!
//! For limb i, `d_i = |p + R·ᴬa_i − b_i|` and `s_i = (p + R·ᴬa_i − b_i)/d_i`.
//! As in the paper's Jacobian (eq 3), `a_i` denotes `R·ᴬa_i`, the platform
//! joint relative to A expressed in the base frame.

use crate::error::KinematicsError;
use crate::pose::{Pose, pose};
use crate::{JointVector, LIMBS, Params, Real, TaskVector, Vec3};

/// Shortest limb length treated as non-degenerate (m); any real pose is
/// orders of magnitude longer.
const MIN_LENGTH: Real = 1e-9;

/// Everything inverse kinematics knows about one pose: the input to the
/// Jacobians and the dynamics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimbGeometry {
    /// The platform pose (eq 1), including its task coordinates.
    pub pose: Pose,
    /// Limb lengths `d_i` (m).
    pub lengths: JointVector,
    /// Unit limb directions `s_i`, from `B_i` towards `A_i` (base frame).
    pub directions: [Vec3; LIMBS],
    /// Base joint centres `b_i` (base frame, m).
    pub base_points: [Vec3; LIMBS],
    /// Platform joints relative to A, `a_i = R·ᴬa_i` (base frame, m).
    pub platform_offsets: [Vec3; LIMBS],
}

/// Limb geometry of the pose `x = [z, α, β]`.
///
/// Does not check the stroke: call [`check_stroke`] on `lengths` where the
/// machine's limits matter (forward kinematics and the controllers do).
///
/// # Errors
/// Those of [`pose`], and [`KinematicsError::DegenerateLimb`] if a limb has
/// zero length.
pub fn inverse_kinematics(
    params: &Params,
    x: &TaskVector,
) -> Result<LimbGeometry, KinematicsError> {
    let pose = pose(x)?;
    let mut lengths = JointVector::zeros();
    let mut directions = [Vec3::zeros(); LIMBS];
    let mut platform_offsets = [Vec3::zeros(); LIMBS];
    let base_points = *params.base_points();
    for i in 0..LIMBS {
        let a = pose.rotation * params.platform_points()[i];
        let chord = pose.position + a - base_points[i];
        let d = chord.norm();
        if d.is_nan() || d < MIN_LENGTH {
            return Err(KinematicsError::DegenerateLimb { limb: i + 1 });
        }
        lengths[i] = d;
        directions[i] = chord * d.recip();
        platform_offsets[i] = a;
    }
    Ok(LimbGeometry {
        pose,
        lengths,
        directions,
        base_points,
        platform_offsets,
    })
}

/// Checks that every length is finite and inside
/// `[stroke_min, stroke_max]` of `params`.
///
/// # Errors
/// [`KinematicsError::NotFinite`] for a NaN or infinite length, otherwise
/// [`KinematicsError::OutOfStroke`] naming the first limb outside the stroke.
pub fn check_stroke(params: &Params, lengths: &JointVector) -> Result<(), KinematicsError> {
    if lengths.iter().any(|d| !d.is_finite()) {
        return Err(KinematicsError::NotFinite);
    }
    let v = params.values();
    match lengths
        .iter()
        .position(|&d| d < v.stroke_min || d > v.stroke_max)
    {
        Some(i) => Err(KinematicsError::OutOfStroke {
            limb: i + 1,
            length: lengths[i],
        }),
        None => Ok(()),
    }
}
