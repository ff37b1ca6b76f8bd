//! A task-space disturbance observer, as machine-tool drives have: it
//! estimates the lumped task force the controller's model misses (a
//! friction residual, a cutting force, a payload) from the forces the
//! drives applied and the motion they produced, and the position law adds
//! the estimate to `u_p` (eq 33).
//!
//! ## The estimate
//! Over the period `[t_{k−1}, t_k)` the drives applied the command computed
//! `n + 1` samples before `t_k` ([`super::drive::DriveModel::delay`] `= n`),
//! through their lag; the observer runs the same drive model on the
//! commands it is given, so the mean drive force over the period, `f̄_a`, is
//! exact for the model ([`super::drive::DriveModel::hold`]). The raw
//! disturbance is what the true plant absorbed beyond the model:
//!
//! `d_k = J_0ᵀ (f̄_a − f̂_fr(ḋ̄)) − (M(X) Ẍ̄ + C(X, Ẋ) Ẋ + N(X))`,
//!
//! with `Ẍ̄ = (Ẋ_k − Ẋ_{k−1}) / T_s` the period's mean acceleration,
//! `ḋ̄ = (ḋ_k + ḋ_{k−1}) / 2` its mean limb rate, `f̂_fr` the controller's
//! friction law when friction compensation is on (else 0: the observer then
//! estimates the whole friction), and `M`, `C`, `N` the controller's model
//! at the current pose (a pose-dependent error of half a sample's motion).
//! The plant obeys `J_0ᵀ (f_a − f_fr) = M Ẍ + C Ẋ + N_true` (SPEC §4, the
//! cutting wrench inside `N_true`), so `d` is `(M_true − M) Ẍ + (N_true − N)
//! + J_0ᵀ (f_fr − f̂_fr)`: what the position law must add.
//!
//! A first-order low-pass (the DOB's Q filter) of bandwidth `ω_o`
//! ([`ObserverConfig::bandwidth`]) gives the estimate,
//! `d̂_k = d̂_{k−1} + (1 − e^{−ω_o T_s}) (d_k − d̂_{k−1})`, clamped to
//! `±`[`ObserverConfig::limit`]. The noise it passes is the rate sensors'
//! differentiated: `σ_Ẍ ≈ √2 σ_Ẋ / T_s`, times `M`, times
//! `√((1 − e^{−ω_o T_s}) / 2)`; for the realistic preset's 0.1 mm/s and
//! `ω_o` = 60 rad/s about 0.4 N on z.
//!
//! ## Start, faults
//! The estimate stays 0 until `n + 1` commands are known and one period has
//! been seen; the drive-force estimate starts at the first applied command
//! (the drive assumed settled). A sample whose command is not
//! [`DisturbanceObserver::record`]ed (a fault) leaves the observer out of
//! step with the drives: [`super::hybrid::HybridController::reset`] after a
//! fault, as for every other state.

use super::ControlError;
use super::drive::{DriveModel, MAX_DELAY};
use super::friction::{FrictionCompensation, friction_forces};
use crate::jacobian::InverseJacobian;
use crate::{JointVector, Mat3, Real, TaskVector};

/// Configuration of the disturbance observer (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverConfig {
    /// Q-filter bandwidth `ω_o` (rad/s, > 0).
    pub bandwidth: Real,
    /// Clamp of the estimate per task coordinate (N, N·m, N·m; > 0).
    pub limit: TaskVector,
}

/// Default observer bandwidth (rad/s): chosen on the realistic plant
/// (docs/accuracy.md, *Gains for the compensated loop*): above it the
/// differentiated rate noise costs more than the faster rejection gains.
pub const DEFAULT_OBSERVER_BANDWIDTH: Real = 150.0;

/// Default clamp of the estimate: 300 N on z, 100 N·m on α and β (about a
/// tenth of the drives' task-force capability at the design pose).
pub const DEFAULT_OBSERVER_LIMIT: [Real; 3] = [300.0, 100.0, 100.0];

impl ObserverConfig {
    /// An observer of bandwidth `bandwidth` with the default clamp.
    #[must_use]
    pub fn new(bandwidth: Real) -> Self {
        Self {
            bandwidth,
            limit: TaskVector::from(DEFAULT_OBSERVER_LIMIT),
        }
    }

    /// `Ok(())` for a finite positive bandwidth and positive limits.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] named `observer`.
    pub fn validate(&self) -> Result<(), ControlError> {
        if self.bandwidth.is_finite() && self.bandwidth > 0.0 && self.limit.iter().all(|l| *l > 0.0)
        {
            Ok(())
        } else {
            Err(ControlError::InvalidConfig { name: "observer" })
        }
    }
}

/// What the observer needs of one sample (all from the controller's model
/// at the measured pose).
#[derive(Debug, Clone, Copy)]
pub struct ObserverInputs<'a> {
    /// `J_0(X)`.
    pub inverse_jacobian: &'a InverseJacobian,
    /// `M(X)`.
    pub mass: &'a Mat3,
    /// `C(X, Ẋ) Ẋ`.
    pub coriolis: &'a TaskVector,
    /// `N(X)` (no external wrench).
    pub gravity: &'a TaskVector,
    /// Measured `Ẋ`.
    pub task_rate: &'a TaskVector,
    /// Measured `ḋ`.
    pub rates: &'a JointVector,
    /// The friction law the compensation uses, if it is on.
    pub friction: Option<&'a FrictionCompensation>,
}

const SLOTS: usize = MAX_DELAY as usize + 1;

/// The observer's state (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct DisturbanceObserver {
    config: ObserverConfig,
    drive: DriveModel,
    /// `commands[j]` = the command of `j + 1` samples ago.
    commands: [JointVector; SLOTS],
    recorded: usize,
    drive_force: Option<JointVector>,
    previous: Option<(TaskVector, JointVector)>,
    estimate: TaskVector,
}

impl DisturbanceObserver {
    /// A fresh observer for drives `drive`.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] (`observer`, `drive`).
    pub fn new(config: ObserverConfig, drive: DriveModel) -> Result<Self, ControlError> {
        config.validate()?;
        drive.validate()?;
        Ok(Self {
            config,
            drive,
            commands: [JointVector::zeros(); SLOTS],
            recorded: 0,
            drive_force: None,
            previous: None,
            estimate: TaskVector::zeros(),
        })
    }

    /// Back to the state right after [`Self::new`].
    pub fn reset(&mut self) {
        *self = Self {
            config: self.config,
            drive: self.drive,
            commands: [JointVector::zeros(); SLOTS],
            recorded: 0,
            drive_force: None,
            previous: None,
            estimate: TaskVector::zeros(),
        };
    }

    /// The current estimate `d̂` (task force).
    #[must_use]
    pub fn estimate(&self) -> TaskVector {
        self.estimate
    }

    /// The estimate after the sample `inputs` at period `ts` (module docs).
    /// Inputs are finite (the controller checks them first); a non-finite
    /// result is discarded and the state left as it was.
    ///
    /// # Errors
    /// [`ControlError::NonFiniteResult`].
    pub fn update(
        &mut self,
        inputs: &ObserverInputs<'_>,
        ts: Real,
    ) -> Result<TaskVector, ControlError> {
        let n = self.drive.delay as usize;
        let mut next = self.clone();
        if let Some((rate0, rates0)) = self.previous
            && self.recorded > n
        {
            let command = self.commands[n];
            let start = self.drive_force.unwrap_or(command);
            let mut end = JointVector::zeros();
            let mut mean = JointVector::zeros();
            for i in 0..4 {
                (end[i], mean[i]) = self.drive.hold(start[i], command[i], ts);
            }
            let friction = inputs.friction.map_or(JointVector::zeros(), |f| {
                friction_forces(f, &((inputs.rates + rates0) * 0.5))
            });
            let acceleration = (inputs.task_rate - rate0) / ts;
            let raw = inputs.inverse_jacobian.transpose() * (mean - friction)
                - (inputs.mass * acceleration + inputs.coriolis + inputs.gravity);
            let gain = 1.0 - libm::exp(-self.config.bandwidth * ts);
            let filtered = self.estimate + (raw - self.estimate) * gain;
            next.estimate = TaskVector::from_fn(|j, _| {
                super::saturate(filtered[j], -self.config.limit[j], self.config.limit[j])
            });
            next.drive_force = Some(end);
        }
        next.previous = Some((*inputs.task_rate, *inputs.rates));
        if !next.estimate.iter().all(|v| v.is_finite()) {
            return Err(ControlError::NonFiniteResult);
        }
        *self = next;
        Ok(self.estimate)
    }

    /// Records the command sent to the drives this sample (after every
    /// limit).
    pub fn record(&mut self, command: &JointVector) {
        self.commands.copy_within(0..SLOTS - 1, 1);
        self.commands[0] = *command;
        self.recorded = self.recorded.saturating_add(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Params;
    use crate::dynamics::{
        Model, Wrench, body_jacobians, coriolis_product, generalized_gravity, mass_matrix,
    };
    use crate::inverse_kinematics::inverse_kinematics;

    #[test]
    fn a_constant_wrench_is_found_with_the_filters_time_constant() {
        // A plant held still at the home pose by a command that is the
        // gravity forces plus a constant extra limb force: the observer
        // must converge to J_0ᵀ of the extra force, after the delay and at
        // the rate 1 − e^{−ω_o T_s} per sample.
        let params = Params::paper();
        let limbs = inverse_kinematics(&params, &TaskVector::new(0.7, 0.0, 0.0)).expect("ik");
        let bj = body_jacobians(&params, &limbs, Model::Paper);
        let (m, n) = (mass_matrix(&bj), generalized_gravity(&bj, &Wrench::zero()));
        let zero = TaskVector::zeros();
        let c = coriolis_product(&bj, &zero, &zero);
        let tau = crate::distribution::minimum_norm(&bj.inverse_jacobian, &n).expect("tau");
        let extra = JointVector::new(5.0, -3.0, 2.0, 1.0);
        let expected = bj.inverse_jacobian.transpose() * extra;
        let (ts, bandwidth) = (1e-3, 50.0);
        let mut obs = DisturbanceObserver::new(
            ObserverConfig::new(bandwidth),
            DriveModel {
                time_constant: 2e-3,
                delay: 1,
            },
        )
        .expect("obs");
        let rates = JointVector::zeros();
        let inputs = ObserverInputs {
            inverse_jacobian: &bj.inverse_jacobian,
            mass: &m,
            coriolis: &c,
            gravity: &n,
            task_rate: &zero,
            rates: &rates,
            friction: None,
        };
        let mut history = [0.0; 400];
        for h in &mut history {
            let d = obs.update(&inputs, ts).expect("update");
            *h = (d - expected).norm() / expected.norm();
            obs.record(&(tau + extra));
        }
        // Samples 0 and 1 have no applied command yet (delay 1).
        assert_eq!(history[0], 1.0);
        assert_eq!(history[1], 1.0);
        let g = 1.0 - (-bandwidth * ts).exp();
        for (k, h) in history.iter().enumerate().skip(2) {
            let expected_left = (1.0 - g).powi(k as i32 - 1);
            assert!(
                (h - expected_left).abs() < 1e-9,
                "sample {k}: {h} vs {expected_left}"
            );
        }
        obs.reset();
        assert_eq!(obs.estimate(), TaskVector::zeros());
    }

    #[test]
    fn invalid_configs_are_refused() {
        for bad in [
            ObserverConfig::new(0.0),
            ObserverConfig::new(f64::NAN),
            ObserverConfig {
                limit: TaskVector::new(1.0, 0.0, 1.0),
                ..ObserverConfig::new(10.0)
            },
        ] {
            assert_eq!(
                DisturbanceObserver::new(bad, DriveModel::IDEAL),
                Err(ControlError::InvalidConfig { name: "observer" })
            );
        }
    }
}
