//! The static forces that hold a pose at rest: gravity's generalized force
//! `N(X)` distributed over the four limbs with minimum norm (SPEC §4, §6),
//! as pm-sim's scenario holds its initial pose. The emulator's drives hold
//! these before the first command; the daemon's `hold` safe command sends
//! them, limited.

use pm_core::distribution::minimum_norm;
use pm_core::dynamics::{Model, Wrench, body_jacobians, generalized_gravity};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::{JointVector, Params, TaskVector};

/// Minimum-norm limb forces (N) holding `x` at rest against gravity with the
/// exact model of `params`; `None` if `x` is not a valid pose.
#[must_use]
pub fn static_forces(params: &Params, x: &TaskVector) -> Option<JointVector> {
    let limbs = inverse_kinematics(params, x).ok()?;
    let bj = body_jacobians(params, &limbs, Model::Exact);
    minimum_norm(
        &bj.inverse_jacobian,
        &generalized_gravity(&bj, &Wrench::zero()),
    )
    .ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn home_pose_matches_the_spec_test_vector() {
        let f = static_forces(&Params::paper(), &TaskVector::new(0.7, 0.0, 0.0)).unwrap();
        for i in 0..4 {
            assert!((f[i] - 42.855988).abs() < 1e-5, "{f}");
        }
    }
}
