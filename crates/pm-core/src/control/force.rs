//! Joint-space force control of the redundant limb (paper §5.2, eq 37):
//! `u_f = τ_d + K_v (τ_d − τ)`, made stable for a sampled force sensor.
//!
//! ## Why the literal law diverges
//! A sampled controller reads the force that its *previous* command
//! produced. With an ideal actuator (`τ(k) = u_f(k−1)`) and the literal
//! error `e(k) = τ_d(k) − τ(k)`:
//! `e(k) = −K_v e(k−1) + Δτ_d(k)` with `Δτ_d(k) = τ_d(k) − τ_d(k−1)` —
//! a discrete loop with its pole at `−K_v`, unstable for `|K_v| ≥ 1`. The
//! paper's `K_v = 120` diverges within a few samples. (In the paper's
//! continuous Simulink model the loop is algebraic, `u = τ_d + K_v(τ_d − u)`
//! solves to `u = τ_d`, and `K_v` has no effect at all.) The constant
//! `Δτ_d` forcing also leaves a tracking error of `Δτ_d/(1 + K_v)`.
//!
//! ## What this module does instead
//! * **Delay-aligned error** ([`ForceErrorTiming::DelayAligned`], default):
//!   compare the measurement with the force that was *asked for* when the
//!   measured force was commanded, `e(k) = τ_d(k−1) − τ(k)`. The `Δτ_d`
//!   forcing disappears; with an ideal actuator `e(k) = −K_v e(k−1) −
//!   K_i T_s Σ e + f` for a disturbance `f` (friction, sensor offset).
//! * **Integral action** `K_i ∫ e dt` (clamped to `±integral_limit` as
//!   anti-windup) removes a constant disturbance such as ball-screw friction.
//!
//! `u_f(k) = τ_d(k) + K_v e(k) + K_i I(k)`, `I(k) = sat(I(k−1) + T_s e(k))`.
//!
//! ## Stability (ideal actuator, one-sample sensing)
//! The closed loop's characteristic polynomial is
//! `z² + (K_v − 1 + K_i T_s) z − K_v = 0`. Its roots lie inside the unit
//! circle iff `|K_v| < 1`, `K_i T_s > 0` and `K_i T_s < 2 (1 − K_v)` (Jury;
//! with `K_i = 0` the root `z = 1` belongs to the unused integrator and the
//! error alone has its pole at `−K_v`).
//! The defaults `K_v = 0.5`, `K_i = 50 s⁻¹` at `T_s = 1 ms` give poles at
//! 0.967 and −0.517: the disturbance decays with a 30 ms time constant.
//! With a drive whose force follows its command through a first-order lag
//! `a = e^{−T_s/T_a}` (and `K_i = 0`), the pole moves to `a − (1 − a) K_v`,
//! stable for `−1 < K_v < (1 + a)/(1 − a)`. Tests check both bounds.

use super::{ControlError, check_sample_time, saturate};
use crate::Real;

/// Which force error the law uses (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ForceErrorTiming {
    /// `e(k) = τ_d(k) − τ(k)`: eq 37 as printed.
    Literal,
    /// `e(k) = τ_d(k−1) − τ(k)`: the measurement against the force asked
    /// for when it was commanded. Default.
    #[default]
    DelayAligned,
}

/// Gains of the force law; validated by [`ForceLaw::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceLawConfig {
    /// Proportional gain `K_v` (dimensionless; `|K_v| < 1` for stability).
    pub kv: Real,
    /// Integral gain `K_i` (1/s, `≥ 0`).
    pub ki: Real,
    /// Error timing.
    pub timing: ForceErrorTiming,
    /// Bound on `|I|` (N·s), the integral's anti-windup (finite, `> 0`).
    pub integral_limit: Real,
}

impl Default for ForceLawConfig {
    /// `K_v = 0.5`, `K_i = 50 s⁻¹`, delay-aligned, `|I| ≤ 10 N·s` (so the
    /// integral can correct up to 500 N).
    fn default() -> Self {
        Self {
            kv: 0.5,
            ki: 50.0,
            timing: ForceErrorTiming::DelayAligned,
            integral_limit: 10.0,
        }
    }
}

impl ForceLawConfig {
    /// The paper's eq 37 with `K_v = 120` (eq 45), literal timing, no
    /// integral: unstable on a sampled sensor (module docs).
    #[must_use]
    pub fn paper() -> Self {
        Self {
            kv: 120.0,
            ki: 0.0,
            timing: ForceErrorTiming::Literal,
            integral_limit: 10.0,
        }
    }
}

/// One sample of the force law, every term exposed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceLawOutput {
    /// Force error `e(k)` (N).
    pub error: Real,
    /// Proportional term `K_v e` (N).
    pub p: Real,
    /// Integral term `K_i I` (N).
    pub i: Real,
    /// `u_f = τ_d + p + i` (N).
    pub output: Real,
}

/// The force law's state: the integral and the previous desired force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceLaw {
    config: ForceLawConfig,
    integral: Real,
    previous_desired: Option<Real>,
    /// `e(k)` of the last sample (0 before any).
    previous_error: Real,
}

impl ForceLaw {
    /// A law with zero integral and no history.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] for a non-finite `kv`, a negative or
    /// non-finite `ki`, or a non-positive `integral_limit`.
    pub fn new(config: ForceLawConfig) -> Result<Self, ControlError> {
        if !config.kv.is_finite() {
            return Err(ControlError::InvalidConfig {
                name: "force_law.kv",
            });
        }
        if !(config.ki.is_finite() && config.ki >= 0.0) {
            return Err(ControlError::InvalidConfig {
                name: "force_law.ki",
            });
        }
        if !(config.integral_limit.is_finite() && config.integral_limit > 0.0) {
            return Err(ControlError::InvalidConfig {
                name: "force_law.integral_limit",
            });
        }
        Ok(Self {
            config,
            integral: 0.0,
            previous_desired: None,
            previous_error: 0.0,
        })
    }

    /// The validated configuration.
    #[must_use]
    pub fn config(&self) -> &ForceLawConfig {
        &self.config
    }

    /// Back to the state right after [`Self::new`].
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.previous_desired = None;
        self.previous_error = 0.0;
    }

    /// New `K_v`, `K_i` between two samples, **bumpless**, with the
    /// desired force of the last sample changed by `desired_step` (a new
    /// force distribution; 0 otherwise): the integral absorbs the
    /// difference, `K_i' I' = K_i I + (K_v − K_v') e(k) − desired_step`, so
    /// that the new law on the last sample gives the last output. Exact
    /// while `K_i' > 0` and `|I'|` within `integral_limit`; with `K_i' = 0`
    /// the integral keeps its value and the output steps by the
    /// difference; a clamped `I'` leaves the excess as a step. From the next
    /// sample on the new gains act: the output differs from that of a law
    /// that always had them by a constant (while the integral is not
    /// clamped).
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] as [`Self::new`]; the state is then
    /// unchanged.
    pub fn retune(&mut self, kv: Real, ki: Real, desired_step: Real) -> Result<(), ControlError> {
        let config = ForceLawConfig {
            kv,
            ki,
            ..self.config
        };
        Self::new(config)?;
        if !desired_step.is_finite() {
            return Err(ControlError::NonFiniteInput);
        }
        let old = self.config;
        let e = self.previous_error;
        if ki > 0.0 {
            let limit = old.integral_limit;
            let absorbed = (old.ki * self.integral + (old.kv - kv) * e - desired_step) / ki;
            if !absorbed.is_finite() {
                return Err(ControlError::NonFiniteResult);
            }
            self.integral = saturate(absorbed, -limit, limit);
        }
        self.config = config;
        Ok(())
    }

    /// One sample: desired force `desired = τ_d(k)` and measured force
    /// `measured = τ(k)` of the limb (N), sample time `ts` (s). At the first
    /// sample the delay-aligned error uses `τ_d(k)` for `τ_d(k−1)`.
    ///
    /// # Errors
    /// [`ControlError::NonFiniteInput`], [`ControlError::InvalidSampleTime`];
    /// the state is then unchanged.
    pub fn step(
        &mut self,
        desired: Real,
        measured: Real,
        ts: Real,
    ) -> Result<ForceLawOutput, ControlError> {
        check_sample_time(ts)?;
        if !(desired.is_finite() && measured.is_finite()) {
            return Err(ControlError::NonFiniteInput);
        }
        let reference = match self.config.timing {
            ForceErrorTiming::Literal => desired,
            ForceErrorTiming::DelayAligned => self.previous_desired.unwrap_or(desired),
        };
        let error = reference - measured;
        let limit = self.config.integral_limit;
        let integral = saturate(self.integral + error * ts, -limit, limit);
        let p = self.config.kv * error;
        let i = self.config.ki * integral;
        let output = desired + p + i;
        if !output.is_finite() {
            return Err(ControlError::NonFiniteResult);
        }
        self.integral = integral;
        self.previous_desired = Some(desired);
        self.previous_error = error;
        Ok(ForceLawOutput {
            error,
            p,
            i,
            output,
        })
    }
}
