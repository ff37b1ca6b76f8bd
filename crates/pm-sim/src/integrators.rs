//! Explicit Runge–Kutta integrators over a small [`System`] trait.
//!
//! * [`FixedStep`]: one step of a fixed-size method, or `n` equal steps over an
//!   interval: Bogacki–Shampine 3(2) (the paper's ode3/ode23 at 1 ms), the
//!   classic fourth-order Runge–Kutta method, and the fifth-order
//!   Dormand–Prince solution used without error control.
//! * [`DormandPrince5`]: the adaptive Dormand–Prince 5(4) pair with error
//!   control, integrating exactly to a given end time and remembering its step
//!   size between calls, so a simulator can call it once per control period.
//!
//! Everything works on fixed-size `nalgebra` vectors ([`SVector<f64, N>`]) and
//! allocates nothing: the stages live in arrays on the stack.
//!
//! ## Calling pattern of a sampled-data plant
//! A plant whose input is held (zero-order hold) over the control period sets
//! the held input between calls (it owns it; `&mut` access outside the
//! integrator) and exposes its dynamics through [`System::derivative`], which
//! takes `&self`: within one call the right-hand side is a function of
//! `(t, x)` only. Because the input may change between calls, no integrator
//! carries a derivative evaluation (a "first same as last" stage) from one call
//! into the next: every call starts by evaluating `f(t0, x0)`.

use core::num::NonZeroUsize;

use nalgebra::SVector;

/// A first-order ODE system `ẋ = f(t, x)` with an `N`-dimensional state.
///
/// `derivative` takes `&self`: it must be a pure function of `(t, x)` and of
/// the system's current parameters and held inputs, which the caller changes
/// between integrator calls, never inside one. Its failure (e.g. a singular
/// mass matrix) is returned as `Self::Error` and propagated unchanged by every
/// integrator.
///
/// Closures `Fn(f64, &SVector<f64, N>) -> Result<SVector<f64, N>, E>` implement
/// the trait:
///
/// ```
/// use core::convert::Infallible;
/// use nalgebra::Vector1;
/// use pm_sim::integrators::FixedStep;
/// // ẏ = −y, one RK4 step of 0.1 from y = 1.
/// let decay = |_t: f64, y: &Vector1<f64>| Ok::<_, Infallible>(-y);
/// let y = FixedStep::Rk4.step(&decay, 0.0, &Vector1::new(1.0), 0.1)?;
/// assert!((y[0] - (-0.1f64).exp()).abs() < 1e-7);
/// # Ok::<(), Infallible>(())
/// ```
pub trait System<const N: usize> {
    /// Why an evaluation of the right-hand side failed.
    type Error;

    /// The time derivative `ẋ = f(t, x)`.
    ///
    /// # Errors
    /// Whatever the system reports; the integrators propagate it unchanged.
    fn derivative(&self, t: f64, x: &SVector<f64, N>) -> Result<SVector<f64, N>, Self::Error>;
}

impl<F, E, const N: usize> System<N> for F
where
    F: Fn(f64, &SVector<f64, N>) -> Result<SVector<f64, N>, E> + ?Sized,
{
    type Error = E;

    fn derivative(&self, t: f64, x: &SVector<f64, N>) -> Result<SVector<f64, N>, E> {
        self(t, x)
    }
}

/// The Butcher tableau `(c, A, b)` of an explicit `S`-stage method (strictly
/// lower-triangular `A`).
struct Tableau<const S: usize> {
    c: [f64; S],
    a: [[f64; S]; S],
    b: [f64; S],
}

/// Bogacki–Shampine 3(2), third-order solution (the three stages it needs).
///
/// P. Bogacki, L. F. Shampine, "A 3(2) pair of Runge–Kutta formulas",
/// Appl. Math. Lett. 2(4), 321–325 (1989); MATLAB's `ode23` and Simulink's
/// fixed-step `ode3`:
///
/// ```text
///  0   |
///  1/2 | 1/2
///  3/4 | 0    3/4
/// -----+----------------
///      | 2/9  1/3  4/9
/// ```
///
/// The pair's fourth stage `f(t + h, y₁)` (first same as last) and its
/// second-order weights `(7/24, 1/4, 1/3, 1/8)` only serve error estimation,
/// which the fixed-step method does not do.
const BS3: Tableau<3> = Tableau {
    c: [0.0, 1.0 / 2.0, 3.0 / 4.0],
    a: [
        [0.0, 0.0, 0.0],
        [1.0 / 2.0, 0.0, 0.0],
        [0.0, 3.0 / 4.0, 0.0],
    ],
    b: [2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0],
};

/// The classic fourth-order Runge–Kutta method (Kutta 1901; Hairer, Nørsett,
/// Wanner, *Solving ODEs I*, Table II.1.2):
///
/// ```text
///  0   |
///  1/2 | 1/2
///  1/2 | 0    1/2
///  1   | 0    0    1
/// -----+--------------------
///      | 1/6  1/3  1/3  1/6
/// ```
const RK4: Tableau<4> = Tableau {
    c: [0.0, 1.0 / 2.0, 1.0 / 2.0, 1.0],
    a: [
        [0.0, 0.0, 0.0, 0.0],
        [1.0 / 2.0, 0.0, 0.0, 0.0],
        [0.0, 1.0 / 2.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ],
    b: [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0],
};

/// Dormand–Prince 5(4), fifth-order solution (its first six stages).
///
/// J. R. Dormand, P. J. Prince, "A family of embedded Runge–Kutta formulae",
/// J. Comput. Appl. Math. 6(1), 19–26 (1980); Hairer, Nørsett, Wanner,
/// *Solving ODEs I*, Table II.5.2; MATLAB's `ode45`:
///
/// ```text
///  0    |
///  1/5  | 1/5
///  3/10 | 3/40        9/40
///  4/5  | 44/45      −56/15       32/9
///  8/9  | 19372/6561 −25360/2187  64448/6561  −212/729
///  1    | 9017/3168  −355/33      46732/5247   49/176   −5103/18656
///  1    | 35/384      0           500/1113     125/192  −2187/6784    11/84
/// ------+--------------------------------------------------------------------------
///  b    | 35/384      0           500/1113     125/192  −2187/6784    11/84     0
///  b̂    | 5179/57600  0           7571/16695   393/640  −92097/339200 187/2100  1/40
/// ```
///
/// The seventh row equals `b`, so the seventh stage is `f(t + h, y₁)` (first
/// same as last); it enters only the error estimate ([`DP5_ERROR`]).
const DP5: Tableau<6> = Tableau {
    c: [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0],
    a: [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
        ],
    ],
    b: [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
};

/// Dormand–Prince error weights `e = b − b̂` over all seven stages: the local
/// error estimate of a step is `h Σ eᵢ kᵢ` (the fifth-order solution minus the
/// embedded fourth-order one).
const DP5_ERROR: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// The stages `k₁ … k_S` of one step of an explicit method, `k₁` given.
fn stages<Sys, const N: usize, const S: usize>(
    tableau: &Tableau<S>,
    system: &Sys,
    t: f64,
    x: &SVector<f64, N>,
    h: f64,
    k1: SVector<f64, N>,
) -> Result<[SVector<f64, N>; S], Sys::Error>
where
    Sys: System<N> + ?Sized,
{
    let mut k = [SVector::<f64, N>::zeros(); S];
    k[0] = k1;
    for i in 1..S {
        let mut xi = *x;
        for (kj, &aij) in k.iter().zip(&tableau.a[i]).take(i) {
            if aij != 0.0 {
                xi += kj * (h * aij);
            }
        }
        k[i] = system.derivative(t + tableau.c[i] * h, &xi)?;
    }
    Ok(k)
}

/// `x + h Σ wᵢ kᵢ`.
fn combine<const N: usize, const S: usize>(
    x: &SVector<f64, N>,
    h: f64,
    weights: &[f64; S],
    k: &[SVector<f64, N>; S],
) -> SVector<f64, N> {
    let mut out = *x;
    for (ki, &wi) in k.iter().zip(weights) {
        if wi != 0.0 {
            out += ki * (h * wi);
        }
    }
    out
}

/// A fixed-step explicit Runge–Kutta method.
///
/// Each step evaluates the derivative [`FixedStep::evaluations_per_step`]
/// times, the first at `(t, x)`; nothing is carried between steps (see the
/// module docs on sampled-data plants). The tableaux and their sources are in
/// the variant docs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FixedStep {
    /// Bogacki–Shampine 3(2), propagating the third-order solution
    /// (MATLAB/Simulink `ode3`, the paper's fixed-step solver at 1 ms):
    /// `c = (0, 1/2, 3/4)`, `a₂₁ = 1/2`, `a₃₂ = 3/4`, `b = (2/9, 1/3, 4/9)`
    /// (Bogacki & Shampine, Appl. Math. Lett. 2(4), 1989). Order 3, 3
    /// evaluations per step.
    BogackiShampine3,
    /// The classic Runge–Kutta method: `c = (0, 1/2, 1/2, 1)`,
    /// `b = (1/6, 1/3, 1/3, 1/6)` (Hairer–Nørsett–Wanner I, Table II.1.2).
    /// Order 4, 4 evaluations per step.
    Rk4,
    /// The fifth-order solution of the Dormand–Prince 5(4) pair without error
    /// control (Dormand & Prince, J. Comput. Appl. Math. 6(1), 1980;
    /// Hairer–Nørsett–Wanner I, Table II.5.2). Order 5, 6 evaluations per step.
    DormandPrince5,
}

impl FixedStep {
    /// The order `p` of the method: the global error over a fixed interval is
    /// `O(hᵖ)`.
    #[must_use]
    pub const fn order(self) -> u32 {
        match self {
            Self::BogackiShampine3 => 3,
            Self::Rk4 => 4,
            Self::DormandPrince5 => 5,
        }
    }

    /// Derivative evaluations per step.
    #[must_use]
    pub const fn evaluations_per_step(self) -> usize {
        match self {
            Self::BogackiShampine3 => 3,
            Self::Rk4 => 4,
            Self::DormandPrince5 => 6,
        }
    }

    /// One step of size `h` from `(t, x)`; returns the state at `t + h`.
    ///
    /// # Errors
    /// The first error of `system.derivative`, unchanged.
    pub fn step<Sys, const N: usize>(
        self,
        system: &Sys,
        t: f64,
        x: &SVector<f64, N>,
        h: f64,
    ) -> Result<SVector<f64, N>, Sys::Error>
    where
        Sys: System<N> + ?Sized,
    {
        let k1 = system.derivative(t, x)?;
        Ok(match self {
            Self::BogackiShampine3 => combine(x, h, &BS3.b, &stages(&BS3, system, t, x, h, k1)?),
            Self::Rk4 => combine(x, h, &RK4.b, &stages(&RK4, system, t, x, h, k1)?),
            Self::DormandPrince5 => combine(x, h, &DP5.b, &stages(&DP5, system, t, x, h, k1)?),
        })
    }

    /// `steps` equal steps from `(t0, x0)` to `t1`; returns the state at `t1`.
    ///
    /// The step times are `t0 + k (t1 − t0) / steps`, the last one exactly
    /// `t1`, so no round-off accumulates in the time.
    ///
    /// # Errors
    /// The first error of `system.derivative`, unchanged.
    pub fn integrate<Sys, const N: usize>(
        self,
        system: &Sys,
        t0: f64,
        x0: &SVector<f64, N>,
        t1: f64,
        steps: NonZeroUsize,
    ) -> Result<SVector<f64, N>, Sys::Error>
    where
        Sys: System<N> + ?Sized,
    {
        let n = steps.get();
        let span = t1 - t0;
        let time = |k: usize| {
            if k == n {
                t1
            } else {
                t0 + span * (k as f64 / n as f64)
            }
        };
        let mut x = *x0;
        for k in 0..n {
            let (ta, tb) = (time(k), time(k + 1));
            x = self.step(system, ta, &x, tb - ta)?;
        }
        Ok(x)
    }
}

/// Settings of [`DormandPrince5`]. Build with [`AdaptiveOptions::with_tolerances`]
/// or [`Default`] and adjust the public fields; [`DormandPrince5::new`]
/// validates them.
///
/// A step is accepted when the RMS over the components of
/// `errᵢ / (atolᵢ + rtol · max(|xᵢ|, |x_newᵢ|))` is at most 1 (Hairer,
/// Nørsett, Wanner I, eq. II.4.11); the next step size is
/// `h · clamp(safety · err^(−1/5), min_factor, max_factor)`, and never grows
/// right after a rejection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveOptions<const N: usize> {
    /// Relative tolerance (dimensionless), `≥ 0`.
    pub rtol: f64,
    /// Absolute tolerance per state component (in that component's unit),
    /// each `≥ 0`; where a component's `atol` is 0, `rtol` must be positive.
    pub atol: SVector<f64, N>,
    /// Safety factor on the optimal step size, in `(0, 1]` (default 0.9).
    pub safety: f64,
    /// Smallest step-size ratio between two attempts, in `(0, 1]`
    /// (default 0.2).
    pub min_factor: f64,
    /// Largest step-size ratio between two attempts, `≥ 1` (default 10).
    pub max_factor: f64,
    /// Largest step size (s), `> 0`, may be infinite (default).
    pub max_step: f64,
    /// Smallest step size (s), `≥ 0` (default 0). Steps are in any case never
    /// smaller than `16 ε max(|t|, |t_end|)`, below which `t + h` no longer
    /// moves reliably; an attempt below either bound fails with
    /// [`AdaptiveError::StepSizeTooSmall`].
    pub min_step: f64,
    /// Most step attempts (accepted or rejected) in one call of
    /// [`DormandPrince5::integrate`] (default 100 000).
    pub max_steps: NonZeroUsize,
}

impl<const N: usize> AdaptiveOptions<N> {
    /// The defaults with the given relative tolerance and the same absolute
    /// tolerance on every component.
    #[must_use]
    pub fn with_tolerances(rtol: f64, atol: f64) -> Self {
        Self {
            rtol,
            atol: SVector::repeat(atol),
            ..Self::default()
        }
    }
}

impl<const N: usize> Default for AdaptiveOptions<N> {
    /// `rtol = 1e-6`, `atol = 1e-9` on every component, safety 0.9, factors
    /// `[0.2, 10]`, no step-size bounds, 100 000 attempts per call.
    fn default() -> Self {
        Self {
            rtol: 1e-6,
            atol: SVector::repeat(1e-9),
            safety: 0.9,
            min_factor: 0.2,
            max_factor: 10.0,
            max_step: f64::INFINITY,
            min_step: 0.0,
            max_steps: const { NonZeroUsize::new(100_000).unwrap() },
        }
    }
}

/// Which field of [`AdaptiveOptions`] is out of range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum InvalidOptions {
    /// `rtol` negative or not finite.
    #[error("rtol must be finite and >= 0")]
    Rtol,
    /// An `atol` component negative or not finite, or zero while `rtol` is 0.
    #[error("atol must be finite and >= 0 in every component, and > 0 where rtol is 0")]
    Atol,
    /// `safety` outside `(0, 1]`.
    #[error("safety must lie in (0, 1]")]
    Safety,
    /// `min_factor` outside `(0, 1]` or `max_factor` below 1 or infinite.
    #[error("min_factor must lie in (0, 1] and max_factor in [1, inf)")]
    Factors,
    /// `max_step` not positive (or NaN).
    #[error("max_step must be > 0")]
    MaxStep,
    /// `min_step` negative, not finite, or above `max_step`.
    #[error("min_step must be finite, >= 0 and <= max_step")]
    MinStep,
}

/// Why [`DormandPrince5::integrate`] stopped short of the end time.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AdaptiveError<E> {
    /// `system.derivative` failed; its error, unchanged.
    #[error("the system's derivative failed")]
    System(#[source] E),
    /// The end time is before the start time, or either is not finite.
    #[error("cannot integrate from t = {t0} to t = {t1}")]
    InvalidInterval {
        /// Start time (s).
        t0: f64,
        /// End time (s).
        t1: f64,
    },
    /// The error control asked for a step below the smallest allowed one
    /// (stiffness, a singularity, or a non-finite derivative near `t`).
    #[error("step size {h:e} s at t = {t} s is below the smallest allowed step")]
    StepSizeTooSmall {
        /// Time of the last accepted step (s).
        t: f64,
        /// The rejected step size (s).
        h: f64,
    },
    /// [`AdaptiveOptions::max_steps`] attempts did not reach the end time.
    #[error("{max_steps} step attempts did not reach the end time (stopped at t = {t} s)")]
    TooManySteps {
        /// Time of the last accepted step (s).
        t: f64,
        /// The limit that was hit.
        max_steps: usize,
    },
}

/// Work counters of a [`DormandPrince5`], cumulative over its calls.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AdaptiveStats {
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected step attempts.
    pub rejected: u64,
    /// Derivative evaluations.
    pub evaluations: u64,
}

/// The adaptive Dormand–Prince 5(4) method with error control (MATLAB's
/// `ode45`; tableau in the [`FixedStep::DormandPrince5`] docs), propagating the
/// fifth-order solution (local extrapolation).
///
/// [`DormandPrince5::integrate`] reaches its end time exactly (the last step is
/// shortened to land on it) and remembers the step size the controller
/// proposed, so consecutive calls over `[t, t + Ts]` continue where the last
/// one left off. Within one call the last stage of an accepted step is reused
/// as the first of the next (first same as last: 6 evaluations per accepted
/// step); each call starts with a fresh `f(t0, x0)`, and the first call also
/// spends one evaluation choosing the initial step size (Hairer, Nørsett,
/// Wanner I, §II.4, "starting step size").
///
/// ```
/// use core::convert::Infallible;
/// use nalgebra::Vector1;
/// use pm_sim::integrators::{AdaptiveOptions, DormandPrince5};
/// let decay = |_t: f64, y: &Vector1<f64>| Ok::<_, Infallible>(-y);
/// let mut solver = DormandPrince5::new(AdaptiveOptions::with_tolerances(1e-8, 1e-10))?;
/// let mut y = Vector1::new(1.0);
/// for k in 0..10 {
///     // One control period of 0.1 s per call.
///     y = solver.integrate(&decay, 0.1 * k as f64, &y, 0.1 * (k + 1) as f64)?;
/// }
/// assert!((y[0] - (-1.0f64).exp()).abs() < 1e-7);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DormandPrince5<const N: usize> {
    options: AdaptiveOptions<N>,
    step_size: Option<f64>,
    stats: AdaptiveStats,
}

impl<const N: usize> DormandPrince5<N> {
    /// A solver with validated options, no step size yet and zeroed counters.
    ///
    /// # Errors
    /// [`InvalidOptions`] naming the first field out of range.
    pub fn new(options: AdaptiveOptions<N>) -> Result<Self, InvalidOptions> {
        let o = &options;
        if !(o.rtol.is_finite() && o.rtol >= 0.0) {
            return Err(InvalidOptions::Rtol);
        }
        if !o
            .atol
            .iter()
            .all(|&a| a.is_finite() && a >= 0.0 && (a > 0.0 || o.rtol > 0.0))
        {
            return Err(InvalidOptions::Atol);
        }
        if !(o.safety > 0.0 && o.safety <= 1.0) {
            return Err(InvalidOptions::Safety);
        }
        if !(o.min_factor > 0.0
            && o.min_factor <= 1.0
            && o.max_factor >= 1.0
            && o.max_factor.is_finite())
        {
            return Err(InvalidOptions::Factors);
        }
        if !(o.max_step > 0.0) {
            return Err(InvalidOptions::MaxStep);
        }
        if !(o.min_step.is_finite() && o.min_step >= 0.0 && o.min_step <= o.max_step) {
            return Err(InvalidOptions::MinStep);
        }
        Ok(Self {
            options,
            step_size: None,
            stats: AdaptiveStats::default(),
        })
    }

    /// The validated options.
    #[must_use]
    pub const fn options(&self) -> &AdaptiveOptions<N> {
        &self.options
    }

    /// The step size (s) the next call will try first: `None` before the
    /// first successful call.
    #[must_use]
    pub const fn step_size(&self) -> Option<f64> {
        self.step_size
    }

    /// Work done so far, over all calls.
    #[must_use]
    pub const fn stats(&self) -> AdaptiveStats {
        self.stats
    }

    /// Integrates from `(t0, x0)` to exactly `t1 ≥ t0`; returns the state at
    /// `t1` (`x0` itself when `t1 == t0`).
    ///
    /// # Errors
    /// * [`AdaptiveError::System`]: the first error of `system.derivative`;
    /// * [`AdaptiveError::InvalidInterval`]: `t1 < t0` or a non-finite time;
    /// * [`AdaptiveError::StepSizeTooSmall`], [`AdaptiveError::TooManySteps`]:
    ///   the error control could not reach `t1`.
    ///
    /// After an error the remembered step size is the one of the last
    /// successful call.
    pub fn integrate<Sys>(
        &mut self,
        system: &Sys,
        t0: f64,
        x0: &SVector<f64, N>,
        t1: f64,
    ) -> Result<SVector<f64, N>, AdaptiveError<Sys::Error>>
    where
        Sys: System<N> + ?Sized,
    {
        if !(t0.is_finite() && t1.is_finite() && t1 >= t0) {
            return Err(AdaptiveError::InvalidInterval { t0, t1 });
        }
        if t1 == t0 {
            return Ok(*x0);
        }
        let o = self.options;
        let floor = o.min_step.max(16.0 * f64::EPSILON * t0.abs().max(t1.abs()));
        let mut k1 = self.evaluate(system, t0, x0)?;
        let mut h = match self.step_size {
            Some(h) => h,
            None => self.initial_step(system, t0, x0, &k1, t1 - t0)?,
        }
        .min(o.max_step);
        let (mut t, mut x) = (t0, *x0);
        let mut just_rejected = false;
        for _ in 0..o.max_steps.get() {
            if !(h >= floor) {
                return Err(AdaptiveError::StepSizeTooSmall { t, h });
            }
            let remaining = t1 - t;
            // Land on t1 rather than leave a sliver of less than 1 % of a step.
            let last = h * 1.01 >= remaining;
            let h_try = if last { remaining } else { h };

            let k = stages(&DP5, system, t, &x, h_try, k1).map_err(AdaptiveError::System)?;
            self.stats.evaluations += 5;
            let x_new = combine(&x, h_try, &DP5.b, &k);
            let k7 = self.evaluate(system, t + h_try, &x_new)?;
            let err = self.error_norm(&x, &x_new, h_try, &k, &k7);

            // err^(-1/5) is the optimal ratio for an error estimate of order 4.
            let optimal = o.safety * err.powf(-0.2);
            if err <= 1.0 {
                self.stats.accepted += 1;
                let grow = if just_rejected { 1.0 } else { o.max_factor };
                let h_next = (h_try * optimal.clamp(o.min_factor, grow)).min(o.max_step);
                if last {
                    // A shortened last step says little about the step the
                    // dynamics allow: keep the larger of the two proposals.
                    self.step_size = Some(h_next.max(h));
                    return Ok(x_new);
                }
                t += h_try;
                x = x_new;
                k1 = k7;
                h = h_next;
                just_rejected = false;
            } else {
                // Also reached when err is NaN (a non-finite derivative).
                self.stats.rejected += 1;
                let shrink = if optimal.is_nan() {
                    o.min_factor
                } else {
                    optimal.clamp(o.min_factor, 1.0)
                };
                h = h_try * shrink;
                just_rejected = true;
            }
        }
        Err(AdaptiveError::TooManySteps {
            t,
            max_steps: o.max_steps.get(),
        })
    }

    fn evaluate<Sys>(
        &mut self,
        system: &Sys,
        t: f64,
        x: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, AdaptiveError<Sys::Error>>
    where
        Sys: System<N> + ?Sized,
    {
        self.stats.evaluations += 1;
        system.derivative(t, x).map_err(AdaptiveError::System)
    }

    /// The weighted RMS norm of the local error estimate `h Σ eᵢ kᵢ`.
    fn error_norm(
        &self,
        x: &SVector<f64, N>,
        x_new: &SVector<f64, N>,
        h: f64,
        k: &[SVector<f64, N>; 6],
        k7: &SVector<f64, N>,
    ) -> f64 {
        let mut estimate = k7 * (h * DP5_ERROR[6]);
        for (ki, &ei) in k.iter().zip(&DP5_ERROR) {
            if ei != 0.0 {
                estimate += ki * (h * ei);
            }
        }
        let o = &self.options;
        let scaled = SVector::<f64, N>::from_fn(|i, _| {
            estimate[i] / (o.atol[i] + o.rtol * x[i].abs().max(x_new[i].abs()))
        });
        weighted_rms(&scaled)
    }

    /// Hairer–Nørsett–Wanner I, §II.4 "starting step size", for an error
    /// estimate of order 4; costs one evaluation.
    fn initial_step<Sys>(
        &mut self,
        system: &Sys,
        t0: f64,
        x0: &SVector<f64, N>,
        f0: &SVector<f64, N>,
        span: f64,
    ) -> Result<f64, AdaptiveError<Sys::Error>>
    where
        Sys: System<N> + ?Sized,
    {
        let o = self.options;
        let scale = SVector::<f64, N>::from_fn(|i, _| o.atol[i] + o.rtol * x0[i].abs());
        let d0 = weighted_rms(&x0.component_div(&scale));
        let d1 = weighted_rms(&f0.component_div(&scale));
        let h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        }
        .min(span)
        .min(o.max_step);
        let f1 = self.evaluate(system, t0 + h0, &(x0 + f0 * h0))?;
        let d2 = weighted_rms(&(f1 - f0).component_div(&scale)) / h0;
        let d = d1.max(d2);
        let h1 = if d <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d).powf(0.2)
        };
        Ok((100.0 * h0).min(h1))
    }
}

/// `sqrt(mean(vᵢ²))`; NaN if any component is NaN.
fn weighted_rms<const N: usize>(v: &SVector<f64, N>) -> f64 {
    if N == 0 {
        return 0.0;
    }
    (v.norm_squared() / N as f64).sqrt()
}

#[cfg(test)]
mod tests {
    //! Order conditions of the tableaux (Butcher's conditions up to order 5,
    //! Hairer–Nørsett–Wanner I, Table II.2.2), independent of any ODE.
    use super::*;
    use nalgebra::{SMatrix, SVector};

    /// The conditions `Φ(τ) = 1/γ(τ)` for all rooted trees τ of order ≤ 5,
    /// with the simplifying assumption `c = A 1` checked first.
    fn satisfied_order<const S: usize>(c: &[f64; S], a: &[[f64; S]; S], b: &[f64; S]) -> u32 {
        let a = SMatrix::<f64, S, S>::from_fn(|i, j| a[i][j]);
        let b = SVector::<f64, S>::from_column_slice(b);
        let c = SVector::<f64, S>::from_column_slice(c);
        assert!((a * SVector::<f64, S>::repeat(1.0) - c).amax() < 1e-14);
        let p = |v: &SVector<f64, S>, k: i32| v.map(|x| x.powi(k));
        let ac = a * c;
        let conditions: [(u32, f64, f64); 17] = [
            (1, b.sum(), 1.0),
            (2, b.dot(&c), 1.0 / 2.0),
            (3, b.dot(&p(&c, 2)), 1.0 / 3.0),
            (3, b.dot(&ac), 1.0 / 6.0),
            (4, b.dot(&p(&c, 3)), 1.0 / 4.0),
            (4, b.dot(&c.component_mul(&ac)), 1.0 / 8.0),
            (4, b.dot(&(a * p(&c, 2))), 1.0 / 12.0),
            (4, b.dot(&(a * ac)), 1.0 / 24.0),
            (5, b.dot(&p(&c, 4)), 1.0 / 5.0),
            (5, b.dot(&p(&c, 2).component_mul(&ac)), 1.0 / 10.0),
            (5, b.dot(&c.component_mul(&(a * p(&c, 2)))), 1.0 / 15.0),
            (5, b.dot(&c.component_mul(&(a * ac))), 1.0 / 30.0),
            (5, b.dot(&ac.component_mul(&ac)), 1.0 / 20.0),
            (5, b.dot(&(a * p(&c, 3))), 1.0 / 20.0),
            (5, b.dot(&(a * c.component_mul(&ac))), 1.0 / 40.0),
            (5, b.dot(&(a * a * p(&c, 2))), 1.0 / 60.0),
            (5, b.dot(&(a * a * ac)), 1.0 / 120.0),
        ];
        let mut order = 5;
        for (q, value, expected) in conditions {
            if (value - expected).abs() > 1e-14 {
                order = order.min(q - 1);
            }
        }
        order
    }

    #[test]
    fn bogacki_shampine_is_order_three() {
        assert_eq!(satisfied_order(&BS3.c, &BS3.a, &BS3.b), 3);
    }

    #[test]
    fn rk4_is_order_four() {
        assert_eq!(satisfied_order(&RK4.c, &RK4.a, &RK4.b), 4);
    }

    /// The full seven-stage Dormand–Prince tableau with weights `w`.
    fn dp5_full(w: [f64; 7]) -> ([f64; 7], [[f64; 7]; 7], [f64; 7]) {
        let mut c = [1.0; 7];
        c[..6].copy_from_slice(&DP5.c);
        let mut a = [[0.0; 7]; 7];
        for (row, dp) in a.iter_mut().zip(&DP5.a) {
            row[..6].copy_from_slice(dp);
        }
        a[6][..6].copy_from_slice(&DP5.b);
        (c, a, w)
    }

    #[test]
    fn dormand_prince_solution_is_order_five_and_embedded_order_four() {
        let mut b = [0.0; 7];
        b[..6].copy_from_slice(&DP5.b);
        let (c, a, w) = dp5_full(b);
        assert_eq!(satisfied_order(&c, &a, &w), 5);
        let b_hat: [f64; 7] = core::array::from_fn(|i| b[i] - DP5_ERROR[i]);
        let (c, a, w) = dp5_full(b_hat);
        assert_eq!(satisfied_order(&c, &a, &w), 4);
        let printed_b_hat = [
            5179.0 / 57600.0,
            0.0,
            7571.0 / 16695.0,
            393.0 / 640.0,
            -92097.0 / 339200.0,
            187.0 / 2100.0,
            1.0 / 40.0,
        ];
        for (x, y) in b_hat.iter().zip(&printed_b_hat) {
            assert!((x - y).abs() < 1e-16);
        }
    }
}
