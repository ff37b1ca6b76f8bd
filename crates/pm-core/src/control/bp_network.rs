//! The BP-neural-network PID tuner of one task coordinate (paper §5.1,
//! eq 36, Fig 3). The hybrid controller holds three, for z, α and β.
//!
//! ## Network (Fig 3)
//! A 4-8-3 perceptron without layer biases (the constant input is the bias):
//! * inputs `x(k) = [s_r r(k), s_y y(k), s_e e(k), 1]` (reference,
//!   measurement, error `e = r − y`, bias), with the per-coordinate input
//!   scales `s = `[`BpPidConfig::input_scale`] (the paper feeds unscaled
//!   values, `s = 1`);
//! * hidden layer `h = tanh(W_h x)`, `W_h` 8×4 ([`HiddenWeights`]);
//! * output layer `[Kp, Ki, Kd] = g(W_o h)`, `W_o` 3×8 ([`OutputWeights`]),
//!   through the non-negative sigmoid `g(x) = (1 + tanh x)/2 = eˣ/(eˣ + e⁻ˣ)`,
//!   so every gain is in `(0, 1)`.
//!
//! ## Control law (eq 36)
//! The incremental PID
//! `u(k) = sat(u(k−1) + Δu(k))`,
//! `Δu(k) = a_p Kp (e(k) − e(k−1)) + a_i Ki e(k) + a_d Kd (e(k) − 2e(k−1) + e(k−2))`,
//! with `e(−1) = e(−2) = 0` and `u(−1) = 0` after `new`/`reset`. The
//! amplification factors `[a_p, a_i, a_d]` ([`Amplification::factors`]) are
//! either the paper's single `K` for all three terms ([`Amplification::Single`],
//! paper: `K = diag(8700, 300, 70)` over (z, α, β), [`PAPER_AMPLIFICATION`]),
//! or per-term continuous-time gains ([`Amplification::PerTerm`]).
//!
//! **Why per-term.** Read as a discretised PID `u = P e + I ∫e dt + D ė`
//! (backward differences, `Δu = P Δe + I T_s e + (D/T_s) Δ²e`), the single-K
//! law has `P = Kp·K`, `I = Ki·K/T_s` and `D = Kd·K·T_s`: at `T_s = 1 ms` the
//! integral action is 10⁶ times the derivative one, far too much integral
//! for a 20 kg axis with the network's gains near 0.5. `PerTerm { k_p, k_i,
//! k_d }` gives `P = Kp·k_p`, `I = Ki·k_i`, `D = Kd·k_d` at every sample
//! time.
//!
//! **Anti-windup.** The incremental form has no integrator state: the
//! integral lives in `u` itself, so saturating the *stored* `u(k)` to
//! `[u_min, u_max]` ([`BpPidConfig::output_min`], `output_max`) is the
//! anti-windup. While saturated, `u` cannot run away beyond the bound, and
//! the first increment of the opposite sign moves it off the bound at once.
//! Infinite bounds (the default) disable the clamp.
//!
//! ## Online training (back-propagation, Liu Jinkun's BP-PID)
//! Performance index `E(k) = ½ e(k)²`, the error that the previous sample's
//! command `u(k−1)` produced (`½ e(k+1)²` seen from the sample that chose
//! it). With the plant Jacobian replaced by its sign,
//! `∂y(k)/∂u(k−1) ≈ sgn` ([`BpPidConfig::plant_sign`]) and `∂u(k−1)/∂W ≈
//! ∂Δu(k−1)/∂W` (the usual truncation), gradient descent with momentum is
//! `W(k) = W(k−1) + η e(k) sgn ∂Δu(k−1)/∂W(k−1) + μ (W(k−1) − W(k−2))`.
//! Each [`BpPid::step`] first applies this update with the gradient it stored
//! at the previous sample (so the first step after `new`/`reset` does not
//! train), then evaluates the network and the PID with the new weights and
//! stores `∂Δu(k)/∂W` for the next sample.
//!
//! The gradient ([`BpPid::gradient`]) is the exact derivative of the
//! increment: with `c = [a_p Δe, a_i e, a_d Δ²e]`,
//! `∂Δu/∂W_o[l, j] = c_l g'(n_l) h_j` (`n = W_o h`, `g' = (1 − tanh²)/2`) and
//! `∂Δu/∂W_h[j, i] = (Σ_l c_l g'(n_l) W_o[l, j]) (1 − h_j²) x_i`, the true
//! derivatives of tanh and `g`. Differences from the textbook code: it
//! trains on `e(k)` with the gradient of the *current* increment (one sample
//! early) and evaluates `g'` at the sigmoid's output instead of its input;
//! both are approximations this module does not make. Like the textbook it
//! trains on the unsaturated increment also while `u` is clamped.
//!
//! ## All-zero weights are a fixed point (the paper's start)
//! With `W_h = 0` and `W_o = 0`: `h = tanh(0) = 0`, so `∂Δu/∂W_o = c g' h = 0`;
//! and `∂Δu/∂W_h` carries the factor `W_o = 0`. Every gradient is exactly
//! zero, the momentum term `μ (W(k−1) − W(k−2))` stays zero, and the weights
//! never move: the network outputs `Kp = Ki = Kd = g(0) = 0.5` for ever and
//! the "BP-network PID" is a fixed-gain PID. [`WeightInit::Zeros`] keeps the
//! paper's start for comparison; the default is a seeded random start.
//!
//! ## Defaults and why
//! * `η = 0.25`, `μ = 0.05`, weights uniform in `±0.5`: the values of Liu
//!   Jinkun's BP-PID example (*Advanced PID Control and MATLAB Simulation*,
//!   the formulation the paper follows), tuned there for signals of order 1.
//!   A weight changes by `η e sgn ∂Δu/∂W` per sample, which scales like
//!   `η e² a`: keep `η e² a ≪ 1` at the expected error and amplification.
//! * Seed [`DEFAULT_SEED`]: any fixed value; it only has to be the same in
//!   every run.
//! * Plant sign `+1`: a positive force on a coordinate increases it.
//!
//! ```
//! use pm_core::control::bp_network::{Amplification, BpPid, BpPidConfig};
//! let mut tuner = BpPid::new(BpPidConfig::new(Amplification::Single(1.0)))?;
//! let out = tuner.step(1.0, 0.2, 1e-3)?; // r = 1, y = 0.2, T_s = 1 ms
//! assert!(out.kp > 0.0 && out.kp < 1.0);
//! assert_eq!(out.increment, out.p + out.i + out.d);
//! # Ok::<(), pm_core::control::ControlError>(())
//! ```

use super::rng::SplitMix64;
use super::{ControlError, check_limits, check_sample_time, saturate};
use crate::Real;
use crate::math::tanh;
use nalgebra::{SMatrix, SVector, Vector3, Vector4};

/// Network inputs: `[r, y, e, 1]` (Fig 3).
pub const INPUTS: usize = 4;
/// Hidden neurons (Fig 3, eq 36: "eight hidden layers").
pub const HIDDEN: usize = 8;
/// Network outputs: `[Kp, Ki, Kd]`.
pub const OUTPUTS: usize = 3;

/// Input-to-hidden weights `W_h` (8×4): `h = tanh(W_h x)`; column 3 (the bias
/// input) holds the hidden biases.
pub type HiddenWeights = SMatrix<Real, HIDDEN, INPUTS>;
/// Hidden-to-output weights `W_o` (3×8): `[Kp, Ki, Kd] = g(W_o h)`.
pub type OutputWeights = SMatrix<Real, OUTPUTS, HIDDEN>;
/// Hidden-layer activations `h` (8).
type HiddenVector = SVector<Real, HIDDEN>;

/// The paper's amplification `K = diag(8700, 300, 70)` over (z, α, β)
/// (SPEC §5, eq 36), for [`Amplification::Single`]. Units: force per metre
/// of error for z (N/m), moment per radian for α, β (N·m/rad).
pub const PAPER_AMPLIFICATION: [Real; 3] = [8700.0, 300.0, 70.0];
/// Default learning rate η (module docs, *Defaults*).
pub const DEFAULT_LEARNING_RATE: Real = 0.25;
/// Default momentum μ (module docs, *Defaults*).
pub const DEFAULT_MOMENTUM: Real = 0.05;
/// Default half-width of the uniform weight initialisation.
pub const DEFAULT_INIT_HALF_WIDTH: Real = 0.5;
/// Default seed of [`WeightInit::SeededUniform`] (an arbitrary fixed value:
/// the equation number).
pub const DEFAULT_SEED: u64 = 36;

/// The network's weights; also the shape of their gradient
/// ([`BpPid::gradient`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetworkWeights {
    /// `W_h` (8×4), input to hidden.
    pub hidden: HiddenWeights,
    /// `W_o` (3×8), hidden to output.
    pub output: OutputWeights,
}

impl NetworkWeights {
    /// All weights zero (the paper's start; a fixed point of training, see
    /// the module docs).
    #[must_use]
    pub fn zeros() -> Self {
        Self {
            hidden: HiddenWeights::zeros(),
            output: OutputWeights::zeros(),
        }
    }

    /// Weights drawn uniformly from `[−half_width, half_width)` by
    /// [`SplitMix64`] seeded with `seed`: `W_h` row by row, then `W_o` row by
    /// row. The same seed gives bit-identical weights on every machine.
    #[must_use]
    pub fn seeded_uniform(seed: u64, half_width: Real) -> Self {
        let mut rng = SplitMix64::new(seed);
        let hidden = HiddenWeights::from_row_iterator(core::iter::repeat_with(|| {
            rng.next_symmetric(half_width)
        }));
        let output = OutputWeights::from_row_iterator(core::iter::repeat_with(|| {
            rng.next_symmetric(half_width)
        }));
        Self { hidden, output }
    }

    /// `true` if every weight is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        // Over the contiguous storage with `&`, not `&&`: no per-element
        // branch, and it vectorises.
        let finite = |w: &[Real]| w.iter().fold(true, |ok, w| ok & w.is_finite());
        finite(self.hidden.as_slice()) & finite(self.output.as_slice())
    }
}

/// How the network's gains `[Kp, Ki, Kd] ∈ (0, 1)³` are amplified into the
/// increment (eq 36; module docs, *Why per-term*).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Amplification {
    /// The paper's literal law: one factor `K` for all three terms,
    /// `Δu = K (Kp Δe + Ki e + Kd Δ²e)` (units of u per unit of e). The
    /// sample time does not enter: it is baked into `K`.
    Single(Real),
    /// Per-term continuous-time gains reached when the network outputs 1:
    /// `Δu = Kp k_p Δe + Ki k_i T_s e + Kd (k_d/T_s) Δ²e`, the backward-
    /// difference form of `u = Kp k_p e + Ki k_i ∫e dt + Kd k_d ė`.
    PerTerm {
        /// Proportional gain `k_p` (u per unit e, e.g. N/m).
        k_p: Real,
        /// Integral gain `k_i` (u per unit e per second, e.g. N/(m·s)).
        k_i: Real,
        /// Derivative gain `k_d` (u·s per unit e, e.g. N·s/m).
        k_d: Real,
    },
}

impl Amplification {
    /// The factors `[a_p, a_i, a_d]` multiplying `[Kp Δe, Ki e, Kd Δ²e]` at
    /// sample time `ts` (s): `[K, K, K]` for `Single(K)`,
    /// `[k_p, k_i ts, k_d/ts]` for `PerTerm`.
    #[must_use]
    pub fn factors(&self, ts: Real) -> Vector3<Real> {
        match *self {
            Self::Single(k) => Vector3::repeat(k),
            Self::PerTerm { k_p, k_i, k_d } => Vector3::new(k_p, k_i * ts, k_d / ts),
        }
    }

    /// Every gain finite and `≥ 0`.
    fn is_valid(&self) -> bool {
        let ok = |k: Real| k.is_finite() && k >= 0.0;
        match *self {
            Self::Single(k) => ok(k),
            Self::PerTerm { k_p, k_i, k_d } => ok(k_p) && ok(k_i) && ok(k_d),
        }
    }
}

/// The sign of the plant Jacobian `∂y/∂u` used by training (the textbook's
/// `sgn(∂y/∂u)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlantSign {
    /// `+1`: increasing u increases y (a push along a coordinate moves it
    /// that way). The default.
    #[default]
    Positive,
    /// `−1`: increasing u decreases y.
    Negative,
}

impl PlantSign {
    /// `+1.0` or `−1.0`.
    #[must_use]
    pub fn value(self) -> Real {
        match self {
            Self::Positive => 1.0,
            Self::Negative => -1.0,
        }
    }
}

/// Initial weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WeightInit {
    /// All zero, as in the paper (§6). Training never moves them (module
    /// docs): the gains stay at 0.5.
    Zeros,
    /// [`NetworkWeights::seeded_uniform`]`(seed, half_width)`.
    SeededUniform {
        /// Seed of the [`SplitMix64`] generator.
        seed: u64,
        /// Half-width of the uniform interval (finite, `≥ 0`).
        half_width: Real,
    },
}

impl WeightInit {
    /// The weights this initialisation produces.
    #[must_use]
    pub fn weights(&self) -> NetworkWeights {
        match *self {
            Self::Zeros => NetworkWeights::zeros(),
            Self::SeededUniform { seed, half_width } => {
                NetworkWeights::seeded_uniform(seed, half_width)
            }
        }
    }
}

/// Configuration of one coordinate's tuner; validated by [`BpPid::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BpPidConfig {
    /// Amplification of the network's gains (eq 36).
    pub amplification: Amplification,
    /// Learning rate η (finite, `≥ 0`; 0 freezes the weights).
    pub learning_rate: Real,
    /// Momentum μ (in `[0, 1)`).
    pub momentum: Real,
    /// Sign of the plant Jacobian `∂y/∂u` used by training.
    pub plant_sign: PlantSign,
    /// Initial weights (restored by [`BpPid::reset`]).
    pub init: WeightInit,
    /// Scales `[s_r, s_y, s_e]` applied to the reference, measurement and
    /// error before they enter the network (finite; 1/unit of the
    /// coordinate). The bias input is always 1.
    pub input_scale: Vector3<Real>,
    /// Lower bound `u_min` of the output (units of u; may be `−∞`).
    pub output_min: Real,
    /// Upper bound `u_max` of the output (units of u; may be `+∞`;
    /// `output_min < output_max`).
    pub output_max: Real,
}

impl BpPidConfig {
    /// The defaults (module docs, *Defaults*) with the given amplification:
    /// η = [`DEFAULT_LEARNING_RATE`], μ = [`DEFAULT_MOMENTUM`], plant sign
    /// `+1`, weights uniform in ±[`DEFAULT_INIT_HALF_WIDTH`] from
    /// [`DEFAULT_SEED`], unit input scales, no output limits.
    #[must_use]
    pub fn new(amplification: Amplification) -> Self {
        Self {
            amplification,
            learning_rate: DEFAULT_LEARNING_RATE,
            momentum: DEFAULT_MOMENTUM,
            plant_sign: PlantSign::Positive,
            init: WeightInit::SeededUniform {
                seed: DEFAULT_SEED,
                half_width: DEFAULT_INIT_HALF_WIDTH,
            },
            input_scale: Vector3::repeat(1.0),
            output_min: Real::NEG_INFINITY,
            output_max: Real::INFINITY,
        }
    }

    /// The paper's setting for one coordinate (§6): `Single(k)` (one entry of
    /// [`PAPER_AMPLIFICATION`]) and zero initial weights; the rest as
    /// [`Self::new`] (the paper gives no η, μ or limits).
    #[must_use]
    pub fn paper(k: Real) -> Self {
        Self {
            init: WeightInit::Zeros,
            ..Self::new(Amplification::Single(k))
        }
    }

    /// `Ok(())` if every field is in its documented range.
    fn validate(&self) -> Result<(), ControlError> {
        let invalid = |name| Err(ControlError::InvalidConfig { name });
        if !self.amplification.is_valid() {
            return invalid("amplification");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate >= 0.0) {
            return invalid("learning_rate");
        }
        if !(self.momentum >= 0.0 && self.momentum < 1.0) {
            return invalid("momentum");
        }
        if let WeightInit::SeededUniform { half_width, .. } = self.init
            && !(half_width.is_finite() && half_width >= 0.0)
        {
            return invalid("init");
        }
        if !self.input_scale.iter().all(|s| s.is_finite()) {
            return invalid("input_scale");
        }
        check_limits(self.output_min, self.output_max, "output_limits")
    }
}

/// One sample's result of the tuner, every term exposed for logging.
/// `p`, `i`, `d` are the terms of the increment (not positional terms: the
/// gains change every sample).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BpPidOutput {
    /// Network gain `Kp ∈ (0, 1)`.
    pub kp: Real,
    /// Network gain `Ki ∈ (0, 1)`.
    pub ki: Real,
    /// Network gain `Kd ∈ (0, 1)`.
    pub kd: Real,
    /// Proportional increment `a_p Kp (e(k) − e(k−1))` (units of u).
    pub p: Real,
    /// Integral increment `a_i Ki e(k)` (units of u).
    pub i: Real,
    /// Derivative increment `a_d Kd (e(k) − 2e(k−1) + e(k−2))` (units of u).
    pub d: Real,
    /// `Δu(k) = p + i + d`, before saturation (eq 36).
    pub increment: Real,
    /// `u(k) = sat(u(k−1) + Δu(k))`, in `[output_min, output_max]` (eq 36).
    pub output: Real,
    /// `true` if the saturation changed `u(k−1) + Δu(k)`.
    pub saturated: bool,
}

/// The network evaluated at one sample, with what its gradient needs.
struct Evaluation {
    output: BpPidOutput,
    /// Network input `x`.
    input: Vector4<Real>,
    /// Hidden activations `h = tanh(W_h x)`.
    hidden: HiddenVector,
    /// `tanh n` of the output-layer pre-activations `n = W_o h` (both the
    /// sigmoid and its derivative are functions of it).
    gain_tanh: Vector3<Real>,
    /// `c = [a_p Δe, a_i e, a_d Δ²e]`: `Δu = c · g(n)`.
    terms: Vector3<Real>,
}

/// The non-negative sigmoid `g(x) = (1 + tanh x)/2`, from `t = tanh x`.
fn sigmoid(t: Real) -> Real {
    0.5 * (1.0 + t)
}

/// `g'(x) = (1 − tanh² x)/2`, the true derivative of [`sigmoid`], from
/// `t = tanh x`.
fn sigmoid_derivative(t: Real) -> Real {
    0.5 * (1.0 - t * t)
}

/// The BP-network PID tuner of one coordinate (module docs): validated
/// configuration, initial and current weights, momentum memory, the stored
/// gradient and the error/output history. Fixed size (about 2.5 KiB), no
/// allocation.
///
/// The current weights `W(k−1)`, the momentum memory `W(k−2)` and the set
/// the next training writes into live in three slots that rotate by index
/// (`WeightSlots`): a training step copies no weights. Equality compares
/// the state (configuration, the two weight sets, gradient, histories), not
/// the scratch slot.
#[derive(Debug, Clone)]
pub struct BpPid {
    config: BpPidConfig,
    initial: NetworkWeights,
    slots: WeightSlots,
    /// `∂Δu(k−1)/∂W` as its two outer products' factors, consumed by the
    /// next step's training; `None` right after `new`, `reset` or
    /// `set_weights`.
    pending_gradient: Option<Gradient>,
    /// `e(k−1)`.
    previous_error: Real,
    /// `e(k−2)`.
    error_before: Real,
    /// `u(k−1)`.
    previous_output: Real,
}

impl PartialEq for BpPid {
    fn eq(&self, other: &Self) -> bool {
        self.config == other.config
            && self.initial == other.initial
            && self.slots.current() == other.slots.current()
            && self.slots.previous() == other.slots.previous()
            && self.pending_gradient == other.pending_gradient
            && self.previous_error == other.previous_error
            && self.error_before == other.error_before
            && self.previous_output == other.previous_output
    }
}

/// Three weight sets rotating by index: the current `W(k−1)`, the momentum
/// memory `W(k−2)` and a scratch that [`Self::train`] fills; [`Self::rotate`]
/// makes the scratch current and the current the memory without copying.
#[derive(Debug, Clone)]
struct WeightSlots {
    slots: [NetworkWeights; 3],
    /// Index of `W(k−1)`.
    current: usize,
    /// Index of `W(k−2)`.
    previous: usize,
}

impl WeightSlots {
    /// `W(k−1) = W(k−2) = weights` (no momentum yet).
    fn new(weights: &NetworkWeights) -> Self {
        Self {
            slots: [*weights; 3],
            current: 0,
            previous: 1,
        }
    }

    fn current(&self) -> &NetworkWeights {
        &self.slots[self.current]
    }

    fn previous(&self) -> &NetworkWeights {
        &self.slots[self.previous]
    }

    fn scratch_index(&self) -> usize {
        3 - self.current - self.previous
    }

    fn scratch(&self) -> &NetworkWeights {
        &self.slots[self.scratch_index()]
    }

    /// One training step with momentum into the scratch slot (module docs):
    /// `W + rate · ∂Δu/∂W + momentum · (W − W(k−2))`, element by element,
    /// the gradient's entries formed from its factors on the way. Returns
    /// whether every new weight is finite.
    fn train(&mut self, gradient: &Gradient, rate: Real, momentum: Real) -> bool {
        let indices = [self.current, self.previous, self.scratch_index()];
        let Ok([w, p, out]) = self.slots.get_disjoint_mut(indices) else {
            // Unreachable: the three indices are distinct by construction.
            return false;
        };
        let step = |w: Real, g: Real, p: Real| w + g * rate + (w - p) * momentum;
        let hidden = train_layer(
            (&w.hidden, &p.hidden, &mut out.hidden),
            &gradient.hidden_delta,
            &gradient.input,
            step,
        );
        let output = train_layer(
            (&w.output, &p.output, &mut out.output),
            &gradient.output_delta,
            &gradient.hidden,
            step,
        );
        hidden & output
    }

    /// The scratch becomes `W(k−1)`, `W(k−1)` becomes `W(k−2)`.
    fn rotate(&mut self) {
        let scratch = self.scratch_index();
        self.previous = self.current;
        self.current = scratch;
    }
}

/// One layer of [`WeightSlots::train`]: `out = step(w, δ_r x_c, p)` entry by
/// entry, the gradient `δ xᵀ` formed from its factors on the way (column by
/// column, the storage order). Returns whether every new weight is finite.
fn train_layer<const R: usize, const C: usize>(
    (w, p, out): (
        &SMatrix<Real, R, C>,
        &SMatrix<Real, R, C>,
        &mut SMatrix<Real, R, C>,
    ),
    delta: &SVector<Real, R>,
    x: &SVector<Real, C>,
    step: impl Fn(Real, Real, Real) -> Real,
) -> bool {
    let mut finite = true;
    for c in 0..C {
        for r in 0..R {
            let v = step(w[(r, c)], delta[r] * x[c], p[(r, c)]);
            finite &= v.is_finite();
            out[(r, c)] = v;
        }
    }
    finite
}

impl BpPid {
    /// A tuner in its initial state: weights from `config.init`, zero error
    /// history, `u(−1) = 0`.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] naming the first field out of its
    /// documented range ([`BpPidConfig`]).
    pub fn new(config: BpPidConfig) -> Result<Self, ControlError> {
        config.validate()?;
        let initial = config.init.weights();
        Ok(Self {
            config,
            initial,
            slots: WeightSlots::new(&initial),
            pending_gradient: None,
            previous_error: 0.0,
            error_before: 0.0,
            previous_output: 0.0,
        })
    }

    /// The validated configuration.
    #[must_use]
    pub fn config(&self) -> &BpPidConfig {
        &self.config
    }

    /// The current weights.
    #[must_use]
    pub fn weights(&self) -> &NetworkWeights {
        self.slots.current()
    }

    /// Back to the state right after [`Self::new`], bit for bit.
    pub fn reset(&mut self) {
        self.slots = WeightSlots::new(&self.initial);
        self.pending_gradient = None;
        self.previous_error = 0.0;
        self.error_before = 0.0;
        self.previous_output = 0.0;
    }

    /// New learning rate η and amplification between two samples. The
    /// incremental form (eq 36) is **bumpless** by construction: the output
    /// `u(k)` is state, the next sample adds an increment made with the new
    /// amplification, and η only scales the next training step. Weights,
    /// histories and output are kept.
    ///
    /// # Errors
    /// [`ControlError::InvalidConfig`] (`amplification`,
    /// `learning_rate`) as [`Self::new`]; nothing changes then.
    pub fn retune(
        &mut self,
        learning_rate: Real,
        amplification: Amplification,
    ) -> Result<(), ControlError> {
        let config = BpPidConfig {
            learning_rate,
            amplification,
            ..self.config
        };
        config.validate()?;
        self.config = config;
        Ok(())
    }

    /// Replaces the current weights (e.g. a warm start from trained
    /// weights), clears the momentum memory and the stored gradient (the
    /// next step does not train), keeps the error and output history.
    /// [`Self::reset`] still restores `config.init`'s weights.
    ///
    /// # Errors
    /// [`ControlError::NonFiniteInput`] if a weight is not finite (nothing
    /// changes).
    pub fn set_weights(&mut self, weights: &NetworkWeights) -> Result<(), ControlError> {
        if !weights.is_finite() {
            return Err(ControlError::NonFiniteInput);
        }
        self.slots = WeightSlots::new(weights);
        self.pending_gradient = None;
        Ok(())
    }

    /// What the *current* weights give for this sample, without training
    /// and without changing any state. [`Self::step`] trains first, so its
    /// output equals this one only when it has nothing to train (first step,
    /// `η = 0`, zero error).
    ///
    /// # Errors
    /// As [`Self::step`].
    pub fn evaluate(
        &self,
        reference: Real,
        measurement: Real,
        ts: Real,
    ) -> Result<BpPidOutput, ControlError> {
        Ok(self
            .evaluate_with(self.slots.current(), reference, measurement, ts)?
            .output)
    }

    /// `∂Δu(k)/∂W` of the increment [`Self::evaluate`] returns, with respect
    /// to every weight (same shape as [`NetworkWeights`]; formulas in the
    /// module docs). This is what the next step's training uses.
    ///
    /// # Errors
    /// As [`Self::step`].
    pub fn gradient(
        &self,
        reference: Real,
        measurement: Real,
        ts: Real,
    ) -> Result<NetworkWeights, ControlError> {
        let weights = self.slots.current();
        let evaluation = self.evaluate_with(weights, reference, measurement, ts)?;
        let gradient = Gradient::new(weights, &evaluation);
        if gradient.is_finite() {
            Ok(gradient.weights())
        } else {
            Err(ControlError::NonFiniteResult)
        }
    }

    /// One sample (eq 36): train on `e(k) = reference − measurement` with the
    /// gradient stored at the previous sample, evaluate the network and the
    /// incremental PID with the new weights, store `∂Δu(k)/∂W`, shift the
    /// history. `reference` and `measurement` are `r(k)`, `y(k)` in the
    /// coordinate's units (m or rad); `ts` is the sample time (s).
    ///
    /// # Errors
    /// * [`ControlError::InvalidSampleTime`]: `ts` not finite and positive;
    /// * [`ControlError::NonFiniteInput`]: `reference` or `measurement` not
    ///   finite;
    /// * [`ControlError::NonFiniteResult`]: finite inputs overflowed.
    ///
    /// On error the state is unchanged.
    pub fn step(
        &mut self,
        reference: Real,
        measurement: Real,
        ts: Real,
    ) -> Result<BpPidOutput, ControlError> {
        check_inputs(reference, measurement, ts)?;
        let error = reference - measurement;
        // Trained weights (none before the first gradient), written into
        // the scratch slot; the state changes only after every check.
        // The current weights are finite: every way in (`new`, `reset`,
        // `set_weights`, a rotation after this check) checks them.
        let trained = self.pending_gradient.is_some();
        let (weights, weights_finite) = match &self.pending_gradient {
            Some(gradient) => {
                let rate = self.config.learning_rate * error * self.config.plant_sign.value();
                let finite = self.slots.train(gradient, rate, self.config.momentum);
                (self.slots.scratch(), finite)
            }
            None => (self.slots.current(), true),
        };
        let evaluation = self.evaluate_with(weights, reference, measurement, ts)?;
        let gradient = Gradient::new(weights, &evaluation);
        if !(weights_finite && gradient.is_finite()) {
            return Err(ControlError::NonFiniteResult);
        }
        if trained {
            self.slots.rotate();
        }
        self.pending_gradient = Some(gradient);
        self.error_before = self.previous_error;
        self.previous_error = error;
        self.previous_output = evaluation.output.output;
        Ok(evaluation.output)
    }

    /// Forward pass and incremental PID with `weights` and the current
    /// history; the result is finite or an error. Inlined: its result is
    /// then built in place instead of moved out of the `Result`.
    #[inline(always)]
    fn evaluate_with(
        &self,
        weights: &NetworkWeights,
        reference: Real,
        measurement: Real,
        ts: Real,
    ) -> Result<Evaluation, ControlError> {
        check_inputs(reference, measurement, ts)?;
        let error = reference - measurement;
        let scale = &self.config.input_scale;
        let input = Vector4::new(
            scale.x * reference,
            scale.y * measurement,
            scale.z * error,
            1.0,
        );
        let hidden = (weights.hidden * input).map(tanh);
        let gain_tanh = (weights.output * hidden).map(tanh);
        let [kp, ki, kd]: [Real; 3] = gain_tanh.map(sigmoid).into();
        let (e1, e2) = (self.previous_error, self.error_before);
        let differences = Vector3::new(error - e1, error, error - 2.0 * e1 + e2);
        let terms = self
            .config
            .amplification
            .factors(ts)
            .component_mul(&differences);
        let (p, i, d) = (terms.x * kp, terms.y * ki, terms.z * kd);
        let increment = p + i + d;
        let unsaturated = self.previous_output + increment;
        let output = saturate(unsaturated, self.config.output_min, self.config.output_max);
        let output = BpPidOutput {
            kp,
            ki,
            kd,
            p,
            i,
            d,
            increment,
            output,
            saturated: output != unsaturated,
        };
        let finite = [error, p, i, d, increment, output.output]
            .iter()
            .chain(input.iter())
            .all(|v| v.is_finite());
        if finite {
            Ok(Evaluation {
                output,
                input,
                hidden,
                gain_tanh,
                terms,
            })
        } else {
            Err(ControlError::NonFiniteResult)
        }
    }
}

/// `Ok(())` for a finite reference and measurement and a valid sample time.
fn check_inputs(reference: Real, measurement: Real, ts: Real) -> Result<(), ControlError> {
    check_sample_time(ts)?;
    if reference.is_finite() && measurement.is_finite() {
        Ok(())
    } else {
        Err(ControlError::NonFiniteInput)
    }
}

/// `∂Δu/∂W` by back-propagation (module docs), kept as the factors of its
/// two outer products: `∂Δu/∂W_h = δ_h xᵀ`, `∂Δu/∂W_o = δ_o hᵀ` with
/// `δ_o = c ∘ g'(n)` and `δ_h = (W_oᵀ δ_o) ∘ (1 − h²)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gradient {
    hidden_delta: HiddenVector,
    input: Vector4<Real>,
    output_delta: Vector3<Real>,
    hidden: HiddenVector,
}

impl Gradient {
    /// The gradient of the increment of `evaluation`, made with `weights`.
    fn new(weights: &NetworkWeights, evaluation: &Evaluation) -> Self {
        let output_delta = evaluation
            .terms
            .component_mul(&evaluation.gain_tanh.map(sigmoid_derivative));
        let hidden_delta = (weights.output.transpose() * output_delta)
            .component_mul(&evaluation.hidden.map(|h| 1.0 - h * h));
        Self {
            hidden_delta,
            input: evaluation.input,
            output_delta,
            hidden: evaluation.hidden,
        }
    }

    /// The gradient itself, in the shape of the weights.
    fn weights(&self) -> NetworkWeights {
        NetworkWeights {
            hidden: self.hidden_delta * self.input.transpose(),
            output: self.output_delta * self.hidden.transpose(),
        }
    }

    /// `true` if every entry of [`Self::weights`] is finite, without forming
    /// them, for the gradient of an evaluation that passed its checks
    /// (`BpPid::evaluate_with`). Such an evaluation has a finite `c` (its
    /// products `p, i, d` with the gains in `[0, 1]` are finite, and a gain
    /// of exactly 0 turns an infinite factor into NaN), so `δ_o = c ∘ g'(n)`
    /// is finite (`0 ≤ g' ≤ ½`), and `|h_j| ≤ 1` (a NaN in `h` reaches every
    /// gain through `W_o h`). Then `δ_o hᵀ` is finite and only `δ_h xᵀ` can
    /// overflow: an outer product `a bᵀ` of finite vectors is finite exactly
    /// when its largest entry `|a|_∞ |b|_∞` is (every other entry is at most
    /// that one in magnitude, and it is an entry itself); a non-finite
    /// `δ_h` makes that product NaN or infinite (`|x|_∞ ≥ 1`: the bias input).
    fn is_finite(&self) -> bool {
        // Largest magnitude, or NaN if an entry is not finite (`0·x` is
        // NaN for ±∞ and NaN, and a NaN maximum fails every later `>`).
        let amax = |v: &[Real]| {
            v.iter().fold(0.0, |m: Real, x| {
                let larger = if x.abs() > m { x.abs() } else { m };
                larger + 0.0 * x
            })
        };
        (amax(self.hidden_delta.as_slice()) * amax(self.input.as_slice())).is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::{
        Amplification, BpPid, BpPidConfig, Gradient, HiddenVector, NetworkWeights, Real, WeightInit,
    };
    use crate::control::rng::SplitMix64;
    use nalgebra::{Vector3, Vector4};

    #[test]
    fn gradient_finiteness_from_the_factors_equals_that_of_the_weights() {
        let big = Real::MAX.sqrt() * 2.0;
        let specials = [
            0.0,
            -1.5,
            3e-300,
            1e200,
            Real::MAX * 0.45,
            big,
            -big,
            Real::INFINITY,
            Real::NAN,
        ];
        let mut cases = 0;
        for (k, &a) in specials.iter().enumerate() {
            for &b in &specials {
                for slot in 0..2 {
                    // Special values in the hidden part's factors; the
                    // output part as an evaluation leaves it (finite δ_o,
                    // |h| ≤ 1, the bias input 1).
                    let mut g = Gradient {
                        hidden_delta: HiddenVector::from_fn(|j, _| 0.1 * j as Real - 0.3),
                        input: Vector4::new(0.7, -0.2, 1e-3, 1.0),
                        output_delta: Vector3::new(2.0, -1.0, 1e300),
                        hidden: HiddenVector::from_fn(|j, _| 0.125 * j as Real - 0.5),
                    };
                    match slot {
                        0 => (g.hidden_delta[k % 8], g.input[k % 3]) = (a, b),
                        _ => (g.hidden_delta[k % 8], g.hidden_delta[(k + 3) % 8]) = (a, b),
                    }
                    assert_eq!(g.is_finite(), g.weights().is_finite(), "{a} {b} in {slot}");
                    cases += 1;
                }
            }
        }
        assert_eq!(cases, 162);
    }

    /// The shortcut's premise, on real evaluations: weights and inputs of
    /// every magnitude up to overflow; wherever the evaluation passes its
    /// checks, the factor test agrees with the formed gradient. Both
    /// outcomes must occur.
    #[test]
    fn evaluations_that_pass_have_gradients_whose_finiteness_the_factors_tell() {
        let mut rng = SplitMix64::new(7);
        let magnitude = |rng: &mut SplitMix64| {
            let exponent = (rng.next_symmetric(1.0) * 300.0).round() as i32;
            rng.next_symmetric(1.0) * (10.0 as Real).powi(exponent)
        };
        let (mut finite, mut overflowing) = (0, 0);
        for _ in 0..20_000 {
            let scale = 10.0_f64.powi((rng.next_symmetric(1.0) * 150.0).round() as i32);
            let mut weights = NetworkWeights::seeded_uniform(rng.next_u64(), 1.0);
            weights.hidden *= scale;
            weights.output *= 1.0 / scale.sqrt();
            let config = BpPidConfig {
                init: WeightInit::Zeros,
                ..BpPidConfig::new(Amplification::Single(magnitude(&mut rng).abs()))
            };
            let Ok(mut tuner) = BpPid::new(config) else {
                continue;
            };
            if tuner.set_weights(&weights).is_err() {
                continue;
            }
            let (r, y) = (magnitude(&mut rng), magnitude(&mut rng));
            let Ok(evaluation) = tuner.evaluate_with(&weights, r, y, 1e-3) else {
                continue;
            };
            let gradient = Gradient::new(&weights, &evaluation);
            let formed = gradient.weights().is_finite();
            assert_eq!(gradient.is_finite(), formed, "r {r}, y {y}, scale {scale}");
            if formed {
                finite += 1;
            } else {
                overflowing += 1;
            }
        }
        assert!(
            finite > 1_000 && overflowing > 100,
            "{finite} finite, {overflowing} overflowing"
        );
    }
}
