//! Reference trajectories: desired task position, velocity and acceleration
//! `(X_d, Ẋ_d, Ẍ_d)` as the controllers consume them.

use crate::{Real, TaskVector};
use core::f64::consts::PI;

/// A reference sample: `X_d`, `Ẋ_d`, `Ẍ_d` (m, rad; per s; per s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Desired task coordinates `X_d = [z, α, β]`.
    pub position: TaskVector,
    /// Desired velocity `Ẋ_d`.
    pub velocity: TaskVector,
    /// Desired acceleration `Ẍ_d`.
    pub acceleration: TaskVector,
}

impl Reference {
    /// Holding still at `x`.
    #[must_use]
    pub fn hold(x: TaskVector) -> Self {
        Self {
            position: x,
            velocity: TaskVector::zeros(),
            acceleration: TaskVector::zeros(),
        }
    }
}

/// The paper's trajectory (eq 44) at time `t` (s):
/// `α = π/6 sin 2t`, `β = π/6 cos 2t`, `z = 0.7 + 0.02 sin 2t`, with its
/// exact first and second derivatives.
#[must_use]
pub fn paper_trajectory(t: Real) -> Reference {
    let (s, c) = libm::sincos(2.0 * t);
    let a = PI / 6.0;
    Reference {
        position: TaskVector::new(0.7 + 0.02 * s, a * s, a * c),
        velocity: TaskVector::new(0.04 * c, 2.0 * a * c, -2.0 * a * s),
        acceleration: TaskVector::new(-0.08 * s, -4.0 * a * s, -4.0 * a * c),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_central_differences() {
        let h = 1e-5;
        for k in 0..50 {
            let t = f64::from(k) * 0.1;
            let (r, plus, minus) = (
                paper_trajectory(t),
                paper_trajectory(t + h),
                paper_trajectory(t - h),
            );
            assert!(((plus.position - minus.position) / (2.0 * h) - r.velocity).amax() < 1e-8);
            assert!(((plus.velocity - minus.velocity) / (2.0 * h) - r.acceleration).amax() < 1e-8);
        }
    }
}
