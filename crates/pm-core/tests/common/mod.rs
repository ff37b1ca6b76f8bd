//! Seeded random poses and motions shared by the integration tests.
#![allow(dead_code)]

use pm_core::inverse_kinematics::{check_stroke, inverse_kinematics};
use pm_core::{Params, Real, TaskVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A seeded generator (same sequence on every machine).
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A random pose whose four lengths are inside the stroke: z in [0.5, 0.9] m,
/// α, β in [−0.8, 0.8] rad (beyond the paper's ±π/6), rejection-sampled.
pub fn pose_in_workspace(params: &Params, rng: &mut ChaCha8Rng) -> TaskVector {
    loop {
        let x = TaskVector::new(
            rng.random_range(0.5..0.9),
            rng.random_range(-0.8..0.8),
            rng.random_range(-0.8..0.8),
        );
        if let Ok(l) = inverse_kinematics(params, &x)
            && check_stroke(params, &l.lengths).is_ok()
        {
            return x;
        }
    }
}

/// A random task velocity with |ż| ≤ 0.2 m/s and |α̇|, |β̇| ≤ 2 rad/s.
pub fn velocity(rng: &mut ChaCha8Rng) -> TaskVector {
    TaskVector::new(
        rng.random_range(-0.2..0.2),
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
    )
}

/// Distance of the pose's lengths to the nearer stroke limit (m).
pub fn stroke_margin(params: &Params, x: &TaskVector) -> Real {
    let v = params.values();
    let l = inverse_kinematics(params, x).unwrap().lengths;
    l.iter()
        .map(|d| (d - v.stroke_min).min(v.stroke_max - d))
        .fold(Real::INFINITY, Real::min)
}
