//! The controller's model of its drives, and the two compensations it
//! allows: the drive-lag lead and the computation-delay prediction.
//!
//! ## The drive model ([`DriveModel`])
//! A command `u` computed from the measurement at `t_k` is held over
//! `[t_{k+n}, t_{k+n+1})`, `n` = [`DriveModel::delay`] whole sample periods
//! (the computation and transport delay: the realistic plant and the
//! daemon's emulator have `n = 1`), and each drive's force follows it
//! through a first-order lag, `T_a ḟ_a = u − f_a` (`T_a` =
//! [`DriveModel::time_constant`]). The defaults are the ideal drives of the
//! paper (`T_a = 0`, `n = 0`), for which both compensations are identities.
//!
//! ## Drive-lag compensation (a lead)
//! The inverse of the lag is `u = f + T_a ḟ`: to make the drive force equal
//! a feed-forward `f(t)`, command `f + T_a ḟ`. It is applied to the
//! feed-forward only (the feedback closes its own loop through the lag):
//! * the model feed-forward, distributed to the limbs by minimum norm,
//!   `τ_m = (J_0ᵀ)⁺ (M Ẍ_d + C Ẋ_d + N)` (eq 33, 25), is differentiated by
//!   the backward difference over one sample,
//!   `τ̇_m ≈ (τ_m(t_k) − τ_m(t_{k−1})) / T_s` (half a sample late: an error
//!   of `T_a T_s/2 τ̈_m`, below 10⁻² N on the paper trajectory);
//! * the friction feed-forward's derivative is analytic along the
//!   reference, `ḟ_fr = ∂f_fr/∂ḋ · d̈_d` ([`super::friction`]), so the
//!   steep Coulomb band at a reversal gets its exact lead.
//!
//! The lead is per limb (joint space), because the lag acts on each drive's
//! force: leading the task force instead would miss `T_a (d/dt (J_0ᵀ)⁺) u`,
//! about 1 N on the paper trajectory.
//!
//! ## Delay compensation (a prediction one delay ahead)
//! With `h = n T_s`, the command should be the one for `t_k + h`:
//! * the feedback sees the error predicted at `t_k + h`: reference
//!   `X_d + h Ẋ_d + ½ h² Ẍ_d`, state `X + h Ẋ + ½ h² Ẍ_d` (the measured
//!   velocity, the desired acceleration for both), so the predicted error is
//!   `e + h ė` with `ė = Ẋ_d − Ẋ` (for the joint PID the same on the
//!   lengths: `d_d + h ḋ_d` against `d + h ḋ`);
//! * the model feed-forward is advanced by the same lead form,
//!   `τ_m + h τ̇_m` (so with both compensations the lead is
//!   `(T_a + h) τ̇_m`);
//! * the friction feed-forward is evaluated at the rate predicted at
//!   `t_k + h`, `ḋ + h d̈_d` ([`super::friction`]): a time shift, exact for
//!   the steep Coulomb term where a linear lead is not.
//!
//! What neither can undo: the zero-order hold's half sample (the command is
//! a staircase), and the noise the prediction's `h Ẋ` adds (`h σ_Ẋ`, 10⁻⁷ m
//! for the realistic preset).

use super::ControlError;
use crate::Real;

/// The largest [`DriveModel::delay`] the controller models (periods).
pub const MAX_DELAY: u32 = 4;

/// The controller's model of its drives (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveModel {
    /// Force-loop time constant `T_a` (s, ≥ 0; 0 = ideal drive).
    pub time_constant: Real,
    /// Whole sample periods between a measurement and the hold period of
    /// the command computed from it (0 ..= [`MAX_DELAY`]).
    pub delay: u32,
}

impl DriveModel {
    /// The paper's ideal drives: no lag, no delay.
    pub const IDEAL: Self = Self {
        time_constant: 0.0,
        delay: 0,
    };

    /// `Ok(())` if `T_a` is finite and `≥ 0` and `delay ≤` [`MAX_DELAY`].
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] named `drive`.
    pub fn validate(&self) -> Result<(), ControlError> {
        if self.time_constant.is_finite() && self.time_constant >= 0.0 && self.delay <= MAX_DELAY {
            Ok(())
        } else {
            Err(ControlError::InvalidConfig { name: "drive" })
        }
    }

    /// The delay as a time, `h = n T_s` (s).
    #[must_use]
    pub fn delay_time(&self, ts: Real) -> Real {
        Real::from(self.delay) * ts
    }

    /// The drive force at the end of a period `ts` and its mean over the
    /// period, from `start` under the held command `command` (exact for the
    /// first-order lag): `f_1 = u + (f_0 − u) e^{−T_s/T_a}`,
    /// `f̄ = u + (f_0 − u) (T_a/T_s)(1 − e^{−T_s/T_a})`; `(u, u)` for an
    /// ideal drive.
    #[must_use]
    pub fn hold(&self, start: Real, command: Real, ts: Real) -> (Real, Real) {
        if self.time_constant > 0.0 {
            let decay = libm::exp(-ts / self.time_constant);
            let mean_factor = self.time_constant / ts * (1.0 - decay);
            (
                command + (start - command) * decay,
                command + (start - command) * mean_factor,
            )
        } else {
            (command, command)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 ms force loop and a one-sample delay.
    const LAGGED: DriveModel = DriveModel {
        time_constant: 2e-3,
        delay: 1,
    };

    #[test]
    fn hold_matches_a_fine_integration_of_the_lag() {
        let drive = LAGGED;
        let (f0, u, ts) = (10.0, 50.0, 1e-3);
        // Crank–Nicolson with 10^5 substeps (second order): end value and
        // the trapezoidal mean.
        let n = 100_000;
        let dt = ts / f64::from(n);
        let (mut f, mut integral) = (f0, 0.0);
        for _ in 0..n {
            let r = dt / (2.0 * drive.time_constant);
            let next = (f * (1.0 - r) + 2.0 * r * u) / (1.0 + r);
            integral += 0.5 * (f + next) * dt;
            f = next;
        }
        let (end, mean) = drive.hold(f0, u, ts);
        assert!((end - f).abs() < 1e-5, "{end} vs {f}");
        assert!(
            (mean - integral / ts).abs() < 1e-5,
            "{mean} vs {}",
            integral / ts
        );
        assert_eq!(DriveModel::IDEAL.hold(f0, u, ts), (u, u));
    }

    #[test]
    fn invalid_models_are_refused() {
        assert!(LAGGED.validate().is_ok());
        for bad in [
            DriveModel {
                time_constant: -1e-3,
                delay: 0,
            },
            DriveModel {
                time_constant: f64::INFINITY,
                delay: 0,
            },
            DriveModel {
                time_constant: 0.0,
                delay: MAX_DELAY + 1,
            },
        ] {
            assert_eq!(
                bad.validate(),
                Err(ControlError::InvalidConfig { name: "drive" })
            );
        }
        assert_eq!(LAGGED.delay_time(1e-3), 1e-3);
    }
}
