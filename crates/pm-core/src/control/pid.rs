//! Fixed-gain PID for `N` independent channels, in positional ([`Pid`]) and
//! incremental (velocity, [`IncrementalPid`]) form: the conventional
//! baseline of paper §6 (eq 45: four joints, `Kp = 1100`, `Ki = 20`,
//! `Kd = 20`, [`PidGains::paper_joint`]) and the continuous PID of eq 33.
//!
//! ## Positional form (eq 33, sampled)
//! With `e(k) = r(k) − y(k)` and sample time `T_s` (an argument of every
//! step, so it may vary):
//! * `p(k) = Kp e(k)`;
//! * `i(k) = i(k−1) + Ki T_s e(k)` (backward rectangle, `i(−1) = 0`), stored
//!   in output units so that a gain change never bumps the output;
//! * `d(k)` = the derivative term below;
//! * `u(k) = sat(p + i + d)` per channel to `[output_min, output_max]`.
//!
//! ## Derivative
//! [`DerivativeMode::OnError`] (default, the `ė` of eq 33):
//! `d_raw(k) = Kd (e(k) − e(k−1))/T_s`; [`DerivativeMode::OnMeasurement`]:
//! `d_raw(k) = −Kd (y(k) − y(k−1))/T_s`, which equals it for a constant
//! reference and has no kick when the reference jumps. At the first sample
//! after `new`/`reset` there is no previous sample and `d_raw = 0`. The
//! `step_with_rate` entry points take a measured error rate `ė` instead:
//! `d_raw = Kd ė` (e.g. from the limb-rate sensors; pass `−ẏ` for derivative
//! on measurement). An optional first-order filter
//! `T_f ḋ + d = d_raw`, discretised by backward Euler,
//! `d(k) = (T_f d(k−1) + T_s d_raw(k)) / (T_f + T_s)`, runs when
//! [`PidConfig::derivative_time_constant`] `T_f > 0`; with `T_f = 0`,
//! `d = d_raw`.
//!
//! ## Anti-windup
//! * [`Pid`]: **conditional integration** (clamping, as Simulink's PID
//!   block). A channel's integral keeps its value `i(k−1)` for a sample when
//!   the output with it, `p(k) + i(k−1) + d(k)`, is already at or beyond a
//!   bound *and* the integral's change `Ki T_s e(k)` would push further that
//!   way; otherwise it integrates. So the integral stops growing while the
//!   output is saturated (it may overshoot the headroom by one sample's
//!   change, which the saturation absorbs), and the output leaves saturation
//!   as soon as the error changes sign.
//! * [`IncrementalPid`]: the integral lives in the stored output itself,
//!   `u(k) = sat(u(k−1) + Δu(k))`; saturating the stored `u` is the
//!   anti-windup.
//!
//! ## Incremental (velocity) form
//! `Δu(k) = Kp (e(k) − e(k−1)) + Ki T_s e(k) + (d(k) − d(k−1))` with
//! `e(−1) = 0`, `d(−1) = 0`, `u(−1) = 0`. Unfiltered on the error, the last
//! term is `Kd (e(k) − 2e(k−1) + e(k−2))/T_s`, the second difference of
//! eq 36. Summed over the samples it telescopes to the positional law, so
//! both forms give the same output whenever neither saturates.
//!
//! ```
//! use nalgebra::Vector2;
//! use pm_core::control::pid::{Pid, PidConfig, PidGains};
//! let mut pid = Pid::<2>::new(PidConfig::new(PidGains::uniform(2.0, 1.0, 0.0)))?;
//! let out = pid.step(&Vector2::new(1.0, 0.0), &Vector2::new(0.5, 0.0), 0.1)?;
//! assert_eq!(out.p[0], 1.0); // Kp e = 2 · 0.5
//! assert_eq!(out.i[0], 0.05); // Ki T_s e = 1 · 0.1 · 0.5
//! # Ok::<(), pm_core::control::ControlError>(())
//! ```

use super::{ControlError, check_limits, check_sample_time, saturate};
use crate::Real;
use nalgebra::SVector;

/// What the derivative term differentiates (module docs, *Derivative*).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DerivativeMode {
    /// `Kd ė`, `ė` by backward difference of the error (eq 33). Default.
    #[default]
    OnError,
    /// `−Kd ẏ`, `ẏ` by backward difference of the measurement (no
    /// derivative kick on reference steps).
    OnMeasurement,
}

/// Per-channel gains (finite, `≥ 0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains<const N: usize> {
    /// Proportional gain `Kp` (output units per unit error).
    pub kp: SVector<Real, N>,
    /// Integral gain `Ki` (output units per unit error per second).
    pub ki: SVector<Real, N>,
    /// Derivative gain `Kd` (output units · s per unit error).
    pub kd: SVector<Real, N>,
}

impl<const N: usize> PidGains<N> {
    /// The same `kp`, `ki`, `kd` on every channel.
    #[must_use]
    pub fn uniform(kp: Real, ki: Real, kd: Real) -> Self {
        Self {
            kp: SVector::repeat(kp),
            ki: SVector::repeat(ki),
            kd: SVector::repeat(kd),
        }
    }

    /// Every gain finite and `≥ 0`.
    fn is_valid(&self) -> bool {
        self.kp
            .iter()
            .chain(self.ki.iter())
            .chain(self.kd.iter())
            .all(|k| k.is_finite() && *k >= 0.0)
    }
}

impl<const N: usize> PidGains<N> {
    /// The paper's joint-space baseline (eq 45): `Kp = 1100` N/m,
    /// `Ki = 20` N/(m·s), `Kd = 20` N·s/m on every limb (eq 45 lists four;
    /// the hybrid controller uses the three position-controlled ones).
    #[must_use]
    pub fn paper_joint() -> Self {
        Self::uniform(1100.0, 20.0, 20.0)
    }
}

/// Configuration shared by [`Pid`] and [`IncrementalPid`]; validated by
/// their `new`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidConfig<const N: usize> {
    /// The gains.
    pub gains: PidGains<N>,
    /// Per-channel lower output bound (may be `−∞`).
    pub output_min: SVector<Real, N>,
    /// Per-channel upper output bound (may be `+∞`; `output_min < output_max`).
    pub output_max: SVector<Real, N>,
    /// What the derivative differentiates when no rate is supplied.
    pub derivative: DerivativeMode,
    /// Derivative filter time constant `T_f` (s, finite, `≥ 0`; 0 = no
    /// filter).
    pub derivative_time_constant: Real,
}

impl<const N: usize> PidConfig<N> {
    /// `gains` with no output limits, derivative on the error, unfiltered.
    #[must_use]
    pub fn new(gains: PidGains<N>) -> Self {
        Self {
            gains,
            output_min: SVector::repeat(Real::NEG_INFINITY),
            output_max: SVector::repeat(Real::INFINITY),
            derivative: DerivativeMode::OnError,
            derivative_time_constant: 0.0,
        }
    }

    /// `Ok(())` if every field is in its documented range.
    fn validate(&self) -> Result<(), ControlError> {
        if !self.gains.is_valid() {
            return Err(ControlError::InvalidConfig { name: "gains" });
        }
        for (min, max) in self.output_min.iter().zip(self.output_max.iter()) {
            check_limits(*min, *max, "output_limits")?;
        }
        let tf = self.derivative_time_constant;
        if !(tf.is_finite() && tf >= 0.0) {
            return Err(ControlError::InvalidConfig {
                name: "derivative_time_constant",
            });
        }
        Ok(())
    }

    /// Per-channel saturation of `u`, and which channels it changed.
    fn saturate(&self, u: &SVector<Real, N>) -> (SVector<Real, N>, [bool; N]) {
        let output = u.zip_zip_map(&self.output_min, &self.output_max, saturate);
        let saturated = core::array::from_fn(|c| output[c] != u[c]);
        (output, saturated)
    }
}

/// One sample of [`Pid`], every term exposed for logging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidOutput<const N: usize> {
    /// Proportional term `Kp e(k)`.
    pub p: SVector<Real, N>,
    /// Integral term `i(k)` (after anti-windup).
    pub i: SVector<Real, N>,
    /// Derivative term `d(k)` (after the filter).
    pub d: SVector<Real, N>,
    /// `u(k) = sat(p + i + d)`.
    pub output: SVector<Real, N>,
    /// Channels where the saturation changed `p + i + d`.
    pub saturated: [bool; N],
}

/// One sample of [`IncrementalPid`]: the terms of the increment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IncrementOutput<const N: usize> {
    /// Proportional increment `Kp (e(k) − e(k−1))`.
    pub p: SVector<Real, N>,
    /// Integral increment `Ki T_s e(k)`.
    pub i: SVector<Real, N>,
    /// Derivative increment `d(k) − d(k−1)`.
    pub d: SVector<Real, N>,
    /// `Δu(k) = p + i + d`, before saturation.
    pub increment: SVector<Real, N>,
    /// `u(k) = sat(u(k−1) + Δu(k))`.
    pub output: SVector<Real, N>,
    /// Channels where the saturation changed `u(k−1) + Δu(k)`.
    pub saturated: [bool; N],
}

/// Derivative-term state shared by both forms.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Derivative<const N: usize> {
    previous_error: SVector<Real, N>,
    previous_measurement: SVector<Real, N>,
    /// `d(k−1)`, after the filter.
    term: SVector<Real, N>,
    /// `false` until the first sample has been seen.
    primed: bool,
}

impl<const N: usize> Derivative<N> {
    fn new() -> Self {
        Self {
            previous_error: SVector::zeros(),
            previous_measurement: SVector::zeros(),
            term: SVector::zeros(),
            primed: false,
        }
    }

    /// The state after this sample; its `term` is `d(k)` (module docs).
    fn next(
        &self,
        config: &PidConfig<N>,
        error: &SVector<Real, N>,
        measurement: &SVector<Real, N>,
        error_rate: Option<&SVector<Real, N>>,
        ts: Real,
    ) -> Self {
        let kd = &config.gains.kd;
        let raw = match error_rate {
            Some(rate) => kd.component_mul(rate),
            None if !self.primed => SVector::zeros(),
            None => match config.derivative {
                DerivativeMode::OnError => kd.component_mul(&(error - self.previous_error)) / ts,
                DerivativeMode::OnMeasurement => {
                    -kd.component_mul(&(measurement - self.previous_measurement)) / ts
                }
            },
        };
        let tf = config.derivative_time_constant;
        let term = if tf > 0.0 {
            (self.term * tf + raw * ts) / (tf + ts)
        } else {
            raw
        };
        Self {
            previous_error: *error,
            previous_measurement: *measurement,
            term,
            primed: true,
        }
    }

    fn is_finite(&self) -> bool {
        self.term.iter().all(|v| v.is_finite())
    }
}

/// `e = reference − measurement` if the inputs are finite and `ts` valid.
fn error_of<const N: usize>(
    reference: &SVector<Real, N>,
    measurement: &SVector<Real, N>,
    error_rate: Option<&SVector<Real, N>>,
    ts: Real,
) -> Result<SVector<Real, N>, ControlError> {
    check_sample_time(ts)?;
    let finite = |v: &SVector<Real, N>| v.iter().all(|x| x.is_finite());
    if !(finite(reference) && finite(measurement) && error_rate.is_none_or(finite)) {
        return Err(ControlError::NonFiniteInput);
    }
    let error = reference - measurement;
    if finite(&error) {
        Ok(error)
    } else {
        Err(ControlError::NonFiniteResult)
    }
}

/// `true` if every entry of every vector is finite.
fn all_finite<const N: usize>(vectors: &[&SVector<Real, N>]) -> bool {
    vectors.iter().all(|v| v.iter().all(|x| x.is_finite()))
}

/// Positional PID with conditional-integration anti-windup (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Pid<const N: usize> {
    config: PidConfig<N>,
    integral: SVector<Real, N>,
    derivative: Derivative<N>,
}

impl<const N: usize> Pid<N> {
    /// A controller with zero integral and no derivative history.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`]: a gain negative or not finite
    /// (`gains`), a channel with `output_min ≥ output_max` or a NaN bound
    /// (`output_limits`), a negative or non-finite `derivative_time_constant`.
    pub fn new(config: PidConfig<N>) -> Result<Self, ControlError> {
        config.validate()?;
        Ok(Self {
            config,
            integral: SVector::zeros(),
            derivative: Derivative::new(),
        })
    }

    /// The validated configuration.
    #[must_use]
    pub fn config(&self) -> &PidConfig<N> {
        &self.config
    }

    /// The integral term `i(k−1)` (output units).
    #[must_use]
    pub fn integral(&self) -> &SVector<Real, N> {
        &self.integral
    }

    /// Back to the state right after [`Self::new`], bit for bit.
    pub fn reset(&mut self) {
        self.integral = SVector::zeros();
        self.derivative = Derivative::new();
    }

    /// New gains between two samples, **bumpless**: the new gains applied to
    /// the last sample's error give the last sample's output. The last
    /// derivative term is scaled by `K_d'/K_d` per channel (the term is
    /// linear in `K_d`; a channel whose old `K_d` was 0 restarts its term at
    /// 0), and the integral absorbs the rest:
    /// `i' = i + (K_p − K_p') e(k) + (d(k) − d'(k))`. From the next sample on
    /// the new gains act, so the output differs from that of a controller
    /// that always had the new gains by a constant (while neither saturates
    /// nor stops integrating): the retune's integral offset.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] (`gains`) for a gain negative or not
    /// finite; the state is then unchanged.
    pub fn retune(&mut self, gains: PidGains<N>) -> Result<(), ControlError> {
        if !gains.is_valid() {
            return Err(ControlError::InvalidConfig { name: "gains" });
        }
        let old = self.config.gains;
        let e = self.derivative.previous_error;
        let term = SVector::from_fn(|c, _| {
            if old.kd[c] > 0.0 {
                self.derivative.term[c] * (gains.kd[c] / old.kd[c])
            } else {
                0.0
            }
        });
        let integral =
            self.integral + (old.kp - gains.kp).component_mul(&e) + (self.derivative.term - term);
        if !all_finite(&[&integral, &term]) {
            return Err(ControlError::NonFiniteResult);
        }
        self.integral = integral;
        self.derivative.term = term;
        self.config.gains = gains;
        Ok(())
    }

    /// One sample, derivative by backward difference (module docs).
    /// `reference`, `measurement`: `r(k)`, `y(k)` per channel; `ts`: sample
    /// time (s).
    ///
    /// # Errors
    /// * [`ControlError::InvalidSampleTime`]: `ts` not finite and positive;
    /// * [`ControlError::NonFiniteInput`]: an input not finite;
    /// * [`ControlError::NonFiniteResult`]: finite inputs overflowed.
    ///
    /// On error the state is unchanged.
    pub fn step(
        &mut self,
        reference: &SVector<Real, N>,
        measurement: &SVector<Real, N>,
        ts: Real,
    ) -> Result<PidOutput<N>, ControlError> {
        self.advance(reference, measurement, None, ts)
    }

    /// One sample with the error rate supplied: `d_raw = Kd ⊙ error_rate`
    /// (`error_rate` in error units per second), otherwise as
    /// [`Self::step`].
    ///
    /// # Errors
    /// As [`Self::step`].
    pub fn step_with_rate(
        &mut self,
        reference: &SVector<Real, N>,
        measurement: &SVector<Real, N>,
        error_rate: &SVector<Real, N>,
        ts: Real,
    ) -> Result<PidOutput<N>, ControlError> {
        self.advance(reference, measurement, Some(error_rate), ts)
    }

    fn advance(
        &mut self,
        reference: &SVector<Real, N>,
        measurement: &SVector<Real, N>,
        error_rate: Option<&SVector<Real, N>>,
        ts: Real,
    ) -> Result<PidOutput<N>, ControlError> {
        let error = error_of(reference, measurement, error_rate, ts)?;
        let gains = &self.config.gains;
        let derivative = self
            .derivative
            .next(&self.config, &error, measurement, error_rate, ts);
        let p = gains.kp.component_mul(&error);
        let d = derivative.term;
        let change = gains.ki.component_mul(&error) * ts;
        let integral = SVector::from_fn(|c, _| {
            let held = self.integral[c];
            let u = p[c] + held + d[c];
            let deeper_above = u >= self.config.output_max[c] && change[c] > 0.0;
            let deeper_below = u <= self.config.output_min[c] && change[c] < 0.0;
            if deeper_above || deeper_below {
                held
            } else {
                held + change[c]
            }
        });
        let (output, saturated) = self.config.saturate(&(p + integral + d));
        if !(derivative.is_finite() && all_finite(&[&p, &integral, &output])) {
            return Err(ControlError::NonFiniteResult);
        }
        self.integral = integral;
        self.derivative = derivative;
        Ok(PidOutput {
            p,
            i: integral,
            d,
            output,
            saturated,
        })
    }
}

/// Incremental (velocity) PID; the saturated stored output is the
/// anti-windup (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct IncrementalPid<const N: usize> {
    config: PidConfig<N>,
    /// `u(k−1)`.
    output: SVector<Real, N>,
    derivative: Derivative<N>,
}

impl<const N: usize> IncrementalPid<N> {
    /// A controller with `u(−1) = 0`, `e(−1) = 0`, no derivative history.
    ///
    /// # Errors
    /// As [`Pid::new`].
    pub fn new(config: PidConfig<N>) -> Result<Self, ControlError> {
        config.validate()?;
        Ok(Self {
            config,
            output: SVector::zeros(),
            derivative: Derivative::new(),
        })
    }

    /// The validated configuration.
    #[must_use]
    pub fn config(&self) -> &PidConfig<N> {
        &self.config
    }

    /// The last output `u(k−1)`.
    #[must_use]
    pub fn output(&self) -> &SVector<Real, N> {
        &self.output
    }

    /// Back to the state right after [`Self::new`], bit for bit.
    pub fn reset(&mut self) {
        self.output = SVector::zeros();
        self.derivative = Derivative::new();
    }

    /// One sample (module docs, *Incremental form*); arguments as
    /// [`Pid::step`].
    ///
    /// # Errors
    /// As [`Pid::step`]; on error the state is unchanged.
    pub fn step(
        &mut self,
        reference: &SVector<Real, N>,
        measurement: &SVector<Real, N>,
        ts: Real,
    ) -> Result<IncrementOutput<N>, ControlError> {
        self.advance(reference, measurement, None, ts)
    }

    /// One sample with the error rate supplied, as [`Pid::step_with_rate`].
    ///
    /// # Errors
    /// As [`Pid::step`].
    pub fn step_with_rate(
        &mut self,
        reference: &SVector<Real, N>,
        measurement: &SVector<Real, N>,
        error_rate: &SVector<Real, N>,
        ts: Real,
    ) -> Result<IncrementOutput<N>, ControlError> {
        self.advance(reference, measurement, Some(error_rate), ts)
    }

    fn advance(
        &mut self,
        reference: &SVector<Real, N>,
        measurement: &SVector<Real, N>,
        error_rate: Option<&SVector<Real, N>>,
        ts: Real,
    ) -> Result<IncrementOutput<N>, ControlError> {
        let error = error_of(reference, measurement, error_rate, ts)?;
        let gains = &self.config.gains;
        let derivative = self
            .derivative
            .next(&self.config, &error, measurement, error_rate, ts);
        let p = gains
            .kp
            .component_mul(&(error - self.derivative.previous_error));
        let i = gains.ki.component_mul(&error) * ts;
        let d = derivative.term - self.derivative.term;
        let increment = p + i + d;
        let (output, saturated) = self.config.saturate(&(self.output + increment));
        if !(derivative.is_finite() && all_finite(&[&increment, &output])) {
            return Err(ControlError::NonFiniteResult);
        }
        self.output = output;
        self.derivative = derivative;
        Ok(IncrementOutput {
            p,
            i,
            d,
            increment,
            output,
            saturated,
        })
    }
}
