//! The integrators against problems with closed-form solutions: empirical
//! order of convergence, the stability polynomials of one step, the adaptive
//! method's tolerance and work, error propagation, and energy drift.

use core::cell::Cell;
use core::convert::Infallible;
use core::num::NonZeroUsize;

use nalgebra::{SVector, Vector1, Vector2};
use pm_sim::integrators::{
    AdaptiveError, AdaptiveOptions, DormandPrince5, FixedStep, InvalidOptions, System,
};

const METHODS: [FixedStep; 3] = [
    FixedStep::BogackiShampine3,
    FixedStep::Rk4,
    FixedStep::DormandPrince5,
];

/// A test problem: right-hand side, initial state, end time, exact solution.
trait Problem<const N: usize>: System<N, Error = Infallible> {
    const NAME: &'static str;
    const T_END: f64;
    fn initial(&self) -> SVector<f64, N>;
    fn exact(&self, t: f64) -> SVector<f64, N>;
}

/// ẏ = λ y, y(0) = 1: y = e^{λt}.
struct Exponential {
    lambda: f64,
}

impl System<1> for Exponential {
    type Error = Infallible;
    fn derivative(&self, _t: f64, y: &Vector1<f64>) -> Result<Vector1<f64>, Infallible> {
        Ok(y * self.lambda)
    }
}

impl Problem<1> for Exponential {
    const NAME: &'static str = "exponential";
    const T_END: f64 = 2.0;
    fn initial(&self) -> Vector1<f64> {
        Vector1::new(1.0)
    }
    fn exact(&self, t: f64) -> Vector1<f64> {
        Vector1::new((self.lambda * t).exp())
    }
}

/// ẍ = −ω² x, x(0) = 1, ẋ(0) = 0: x = cos ωt, ẋ = −ω sin ωt.
struct Harmonic {
    omega: f64,
}

impl System<2> for Harmonic {
    type Error = Infallible;
    fn derivative(&self, _t: f64, s: &Vector2<f64>) -> Result<Vector2<f64>, Infallible> {
        Ok(Vector2::new(s[1], -self.omega * self.omega * s[0]))
    }
}

impl Problem<2> for Harmonic {
    const NAME: &'static str = "harmonic oscillator";
    const T_END: f64 = 3.0;
    fn initial(&self) -> Vector2<f64> {
        Vector2::new(1.0, 0.0)
    }
    fn exact(&self, t: f64) -> Vector2<f64> {
        let w = self.omega;
        Vector2::new((w * t).cos(), -w * (w * t).sin())
    }
}

/// The nonlinear, non-autonomous ẏ = −2 t y², y(0) = 1: y = 1 / (1 + t²).
struct Rational;

impl System<1> for Rational {
    type Error = Infallible;
    fn derivative(&self, t: f64, y: &Vector1<f64>) -> Result<Vector1<f64>, Infallible> {
        Ok(Vector1::new(-2.0 * t * y[0] * y[0]))
    }
}

impl Problem<1> for Rational {
    const NAME: &'static str = "rational";
    const T_END: f64 = 1.0;
    fn initial(&self) -> Vector1<f64> {
        Vector1::new(1.0)
    }
    fn exact(&self, t: f64) -> Vector1<f64> {
        Vector1::new(1.0 / (1.0 + t * t))
    }
}

/// The logistic equation ẏ = y (1 − y), y(0) = 1/2: y = 1 / (1 + e^{−t}).
struct Logistic;

impl System<1> for Logistic {
    type Error = Infallible;
    fn derivative(&self, _t: f64, y: &Vector1<f64>) -> Result<Vector1<f64>, Infallible> {
        Ok(Vector1::new(y[0] * (1.0 - y[0])))
    }
}

impl Problem<1> for Logistic {
    const NAME: &'static str = "logistic";
    const T_END: f64 = 4.0;
    fn initial(&self) -> Vector1<f64> {
        Vector1::new(0.5)
    }
    fn exact(&self, t: f64) -> Vector1<f64> {
        Vector1::new(1.0 / (1.0 + (-t).exp()))
    }
}

fn steps(n: usize) -> NonZeroUsize {
    NonZeroUsize::new(n).expect("positive step count")
}

fn sci(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| format!("{v:.3e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Least-squares slope of log(error) against log(h).
fn fitted_order(h: &[f64], err: &[f64]) -> f64 {
    let xs: Vec<f64> = h.iter().map(|h| h.ln()).collect();
    let ys: Vec<f64> = err.iter().map(|e| e.ln()).collect();
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

/// The fitted order of `method` over `n0, 2 n0, 4 n0, 8 n0` steps.
fn measured_order<P: Problem<N>, const N: usize>(problem: &P, method: FixedStep, n0: usize) -> f64 {
    let x0 = problem.initial();
    let exact = problem.exact(P::T_END);
    let (mut hs, mut errs) = (Vec::new(), Vec::new());
    for n in [n0, 2 * n0, 4 * n0, 8 * n0] {
        let x = method
            .integrate(problem, 0.0, &x0, P::T_END, steps(n))
            .unwrap_or_else(|e| match e {});
        let err = (x - exact).amax();
        assert!(
            err > 1e-13,
            "{}: error {err:e} at n = {n} is round-off",
            P::NAME
        );
        hs.push(P::T_END / n as f64);
        errs.push(err);
    }
    let p = fitted_order(&hs, &errs);
    println!(
        "{:>20} {method:?}: order {p:.3}, errors {}",
        P::NAME,
        sci(&errs)
    );
    p
}

/// Asserts the fitted order of every method, `n0` (per method, in
/// [`METHODS`] order) chosen per problem so that the errors lie in the
/// asymptotic range and well above round-off.
fn assert_order<P: Problem<N>, const N: usize>(problem: &P, n0: [usize; 3]) {
    for (method, n0) in METHODS.into_iter().zip(n0) {
        let p = measured_order(problem, method, n0);
        let expected = f64::from(method.order());
        assert!(
            (p - expected).abs() <= 0.3,
            "{} with {method:?}: fitted order {p:.3}, expected {expected}",
            P::NAME
        );
    }
}

#[test]
fn fixed_step_order_on_exponential_decay() {
    assert_order(&Exponential { lambda: -1.5 }, [40, 20, 10]);
}

#[test]
fn fixed_step_order_on_harmonic_oscillator() {
    assert_order(&Harmonic { omega: 2.0 }, [40, 20, 20]);
}

#[test]
fn fixed_step_order_on_nonlinear_nonautonomous_ode() {
    assert_order(&Rational, [40, 20, 8]);
}

#[test]
fn fixed_step_order_on_logistic_equation() {
    assert_order(&Logistic, [40, 20, 10]);
}

/// One step on ẏ = λy multiplies y by the method's stability function
/// R(z), z = hλ: the Taylor polynomial of e^z of the method's order for the
/// 3- and 4-stage methods, plus z⁶/600 for Dormand–Prince's 6 stages.
#[test]
fn one_step_on_linear_ode_is_the_stability_polynomial() {
    let taylor = |z: f64, p: i32| {
        (0..=p)
            .map(|k| z.powi(k) / (1..=k).product::<i32>() as f64)
            .sum::<f64>()
    };
    for z in [-0.7, -0.3, 0.2, 1.1] {
        let lambda = 2.0;
        let h = z / lambda;
        let system = Exponential { lambda };
        for (method, r) in [
            (FixedStep::BogackiShampine3, taylor(z, 3)),
            (FixedStep::Rk4, taylor(z, 4)),
            (FixedStep::DormandPrince5, taylor(z, 5) + z.powi(6) / 600.0),
        ] {
            let y = method
                .step(&system, 0.0, &Vector1::new(1.0), h)
                .unwrap_or_else(|e| match e {});
            assert!(
                (y[0] - r).abs() <= 1e-15 * r.abs(),
                "{method:?} at z = {z}: {} vs {r}",
                y[0]
            );
        }
    }
}

#[test]
fn fixed_step_counts_its_evaluations() {
    let calls = Cell::new(0_usize);
    let counted = |_t: f64, y: &Vector1<f64>| {
        calls.set(calls.get() + 1);
        Ok::<_, Infallible>(-y)
    };
    for method in METHODS {
        calls.set(0);
        let _ = method.integrate(&counted, 0.0, &Vector1::new(1.0), 1.0, steps(7));
        assert_eq!(calls.get(), 7 * method.evaluations_per_step(), "{method:?}");
    }
}

fn solve_adaptive<P: Problem<N>, const N: usize>(problem: &P, tol: f64) -> (f64, u64) {
    let mut solver =
        DormandPrince5::new(AdaptiveOptions::with_tolerances(tol, tol)).expect("valid options");
    let x = solver
        .integrate(problem, 0.0, &problem.initial(), P::T_END)
        .expect("reaches the end");
    let err = (x - problem.exact(P::T_END)).amax();
    (err, solver.stats().accepted + solver.stats().rejected)
}

fn assert_adaptive_meets_tolerance<P: Problem<N>, const N: usize>(problem: &P) {
    // From tight to loose: each looser tolerance takes strictly fewer steps.
    let tolerances = [1e-11, 1e-9, 1e-7, 1e-5, 1e-3];
    let mut attempts_per_tol = Vec::new();
    for tol in tolerances {
        let (err, attempts) = solve_adaptive(problem, tol);
        println!(
            "{:>20} tol {tol:e}: error {err:.2e}, {attempts} step attempts",
            P::NAME
        );
        // Per-step control of the local error; the global error stays within
        // a small multiple of the tolerance on these well-conditioned problems.
        assert!(
            err <= 10.0 * tol,
            "{} at tol {tol:e}: error {err:e}",
            P::NAME
        );
        if let Some(&previous) = attempts_per_tol.last() {
            assert!(
                attempts < previous,
                "{}: tol {tol:e} took {attempts} attempts, a tighter one {previous}",
                P::NAME
            );
        }
        attempts_per_tol.push(attempts);
    }
    // With an error estimate of order 4 (local error ∝ h⁵), the step count
    // grows like tol^(−1/5) where the tolerance governs the step size.
    let tight = &tolerances[..3];
    let work: Vec<f64> = attempts_per_tol[..3].iter().map(|&n| n as f64).collect();
    let exponent = -fitted_order(tight, &work);
    println!("{:>20} steps ∝ tol^(−{exponent:.3})", P::NAME);
    assert!(
        (exponent - 0.2).abs() <= 0.07,
        "{}: steps ∝ tol^(−{exponent})",
        P::NAME
    );
}

#[test]
fn adaptive_meets_tolerance_on_exponential_decay() {
    assert_adaptive_meets_tolerance(&Exponential { lambda: -1.5 });
}

#[test]
fn adaptive_meets_tolerance_on_harmonic_oscillator() {
    assert_adaptive_meets_tolerance(&Harmonic { omega: 2.0 });
}

#[test]
fn adaptive_meets_tolerance_on_nonlinear_nonautonomous_ode() {
    assert_adaptive_meets_tolerance(&Rational);
}

#[test]
fn adaptive_meets_tolerance_on_logistic_equation() {
    assert_adaptive_meets_tolerance(&Logistic);
}

/// Over six decades of tolerance the work falls by far more than a factor 5
/// (a fifth-order method: steps ∝ tol^(−1/5), a factor 16 here).
#[test]
fn adaptive_takes_fewer_steps_for_looser_tolerances() {
    let problem = Harmonic { omega: 2.0 };
    let (_, tight) = solve_adaptive(&problem, 1e-10);
    let (_, loose) = solve_adaptive(&problem, 1e-4);
    assert!(loose * 5 < tight, "loose {loose} vs tight {tight} attempts");
}

/// Called once per control period, the solver lands on every period boundary,
/// keeps its accuracy, and its remembered step size saves work against a
/// fresh solver per period.
#[test]
fn adaptive_integrates_period_by_period_and_remembers_its_step() {
    let problem = Harmonic { omega: 2.0 };
    let options = AdaptiveOptions::with_tolerances(1e-9, 1e-9);
    let periods = 300;
    let ts = Harmonic::T_END / periods as f64;
    let mut solver = DormandPrince5::new(options).expect("valid options");
    assert_eq!(solver.step_size(), None);
    let mut fresh_evaluations = 0;
    let mut x = problem.initial();
    for k in 0..periods {
        let (t0, t1) = (k as f64 * ts, (k + 1) as f64 * ts);
        let mut fresh = DormandPrince5::new(options).expect("valid options");
        let _ = fresh
            .integrate(&problem, t0, &x, t1)
            .expect("reaches the end");
        fresh_evaluations += fresh.stats().evaluations;
        x = solver
            .integrate(&problem, t0, &x, t1)
            .expect("reaches the end");
        let h = solver.step_size().expect("a step size after a call");
        assert!(h > 0.0 && h.is_finite());
        let err = (x - problem.exact(t1)).amax();
        assert!(err < 1e-7, "period {k}: error {err:e}");
    }
    let stats = solver.stats();
    println!("period by period: {stats:?}; fresh solvers: {fresh_evaluations} evaluations");
    assert!(stats.evaluations < fresh_evaluations);
    // One call over the whole interval agrees with the periodic calls.
    let mut once = DormandPrince5::new(options).expect("valid options");
    let whole = once
        .integrate(&problem, 0.0, &problem.initial(), Harmonic::T_END)
        .expect("reaches the end");
    assert!((whole - x).amax() < 1e-7);
    assert!(once.stats().evaluations < stats.evaluations);
}

#[test]
fn adaptive_returns_the_start_state_on_an_empty_interval_and_rejects_a_backward_one() {
    let mut solver = DormandPrince5::new(AdaptiveOptions::default()).expect("valid options");
    let x0 = Vector1::new(3.0);
    assert_eq!(solver.integrate(&Rational, 1.0, &x0, 1.0), Ok(x0));
    assert_eq!(solver.stats().evaluations, 0);
    assert!(matches!(
        solver.integrate(&Rational, 1.0, &x0, 0.5),
        Err(AdaptiveError::InvalidInterval { t0: 1.0, t1: 0.5 })
    ));
    assert!(matches!(
        solver.integrate(&Rational, 0.0, &x0, f64::NAN),
        Err(AdaptiveError::InvalidInterval { .. })
    ));
}

#[test]
fn invalid_options_are_named() {
    let base = AdaptiveOptions::<2>::default();
    let cases = [
        (
            AdaptiveOptions {
                rtol: -1e-6,
                ..base
            },
            InvalidOptions::Rtol,
        ),
        (
            AdaptiveOptions {
                rtol: f64::NAN,
                ..base
            },
            InvalidOptions::Rtol,
        ),
        (
            AdaptiveOptions {
                atol: Vector2::new(1e-9, -1.0),
                ..base
            },
            InvalidOptions::Atol,
        ),
        (
            AdaptiveOptions {
                rtol: 0.0,
                atol: Vector2::new(1e-9, 0.0),
                ..base
            },
            InvalidOptions::Atol,
        ),
        (
            AdaptiveOptions {
                safety: 1.5,
                ..base
            },
            InvalidOptions::Safety,
        ),
        (
            AdaptiveOptions {
                min_factor: 0.0,
                ..base
            },
            InvalidOptions::Factors,
        ),
        (
            AdaptiveOptions {
                max_factor: 0.5,
                ..base
            },
            InvalidOptions::Factors,
        ),
        (
            AdaptiveOptions {
                max_step: 0.0,
                ..base
            },
            InvalidOptions::MaxStep,
        ),
        (
            AdaptiveOptions {
                min_step: -1.0,
                ..base
            },
            InvalidOptions::MinStep,
        ),
        (
            AdaptiveOptions {
                min_step: 2.0,
                max_step: 1.0,
                ..base
            },
            InvalidOptions::MinStep,
        ),
    ];
    for (options, expected) in cases {
        assert_eq!(
            DormandPrince5::new(options).err(),
            Some(expected),
            "{options:?}"
        );
    }
    assert!(DormandPrince5::new(AdaptiveOptions { rtol: 0.0, ..base }).is_ok());
}

/// The failure a system reports, with the time it failed at.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Singular {
    t: f64,
}

/// ẏ = −y until t = 0.5, then "singular mass matrix".
fn fails_after_half(t: f64, y: &Vector1<f64>) -> Result<Vector1<f64>, Singular> {
    if t > 0.5 { Err(Singular { t }) } else { Ok(-y) }
}

#[test]
fn derivative_errors_propagate_unchanged() {
    let y0 = Vector1::new(1.0);
    for method in METHODS {
        // One step straddling t = 0.5 fails at an inner stage.
        let err = method
            .step(&fails_after_half, 0.45, &y0, 0.1)
            .expect_err("fails");
        assert!(err.t > 0.5 && err.t <= 0.55, "{method:?}: {err:?}");
        let err = method
            .integrate(&fails_after_half, 0.0, &y0, 1.0, steps(100))
            .expect_err("fails");
        assert!(err.t > 0.5 && err.t <= 0.51, "{method:?}: {err:?}");
        assert!(method.step(&fails_after_half, 0.6, &y0, 0.1) == Err(Singular { t: 0.6 }));
    }
    let mut solver = DormandPrince5::new(AdaptiveOptions::default()).expect("valid options");
    match solver.integrate(&fails_after_half, 0.0, &y0, 1.0) {
        Err(AdaptiveError::System(Singular { t })) => assert!(t > 0.5 && t <= 1.0),
        other => panic!("expected the system's error, got {other:?}"),
    }
    assert_eq!(
        solver.integrate(&fails_after_half, 0.7, &y0, 1.0),
        Err(AdaptiveError::System(Singular { t: 0.7 }))
    );
    assert_eq!(solver.step_size(), None);
}

/// ẏ = y², y(0) = 1 blows up at t = 1 (y = 1/(1 − t)): the error control
/// shrinks the step towards the singularity until it underflows.
#[test]
fn step_size_underflow_is_a_typed_error() {
    let blow_up = |_t: f64, y: &Vector1<f64>| Ok::<_, Infallible>(Vector1::new(y[0] * y[0]));
    let mut solver =
        DormandPrince5::new(AdaptiveOptions::with_tolerances(1e-8, 1e-8)).expect("valid options");
    match solver.integrate(&blow_up, 0.0, &Vector1::new(1.0), 2.0) {
        Err(AdaptiveError::StepSizeTooSmall { t, h }) => {
            println!("underflow at t = {t}, h = {h:e}, {:?}", solver.stats());
            // The numerical solution's blow-up time differs from 1 by about
            // the tolerance.
            assert!((t - 1.0).abs() < 1e-6, "t = {t}");
            assert!(h < 16.0 * f64::EPSILON * 2.0);
        }
        other => panic!("expected StepSizeTooSmall, got {other:?}"),
    }
    // A user minimum step size is reached earlier.
    let options = AdaptiveOptions {
        min_step: 1e-6,
        ..AdaptiveOptions::with_tolerances(1e-8, 1e-8)
    };
    let mut solver = DormandPrince5::new(options).expect("valid options");
    match solver.integrate(&blow_up, 0.0, &Vector1::new(1.0), 2.0) {
        Err(AdaptiveError::StepSizeTooSmall { t, h }) => {
            assert!(t > 0.99 && t < 1.0 + 1e-6 && h < 1e-6, "t = {t}, h = {h:e}");
        }
        other => panic!("expected StepSizeTooSmall, got {other:?}"),
    }
}

/// A derivative that turns NaN (rather than failing) stalls the error
/// control at that point and ends in the same typed error, not in NaN.
#[test]
fn non_finite_derivative_ends_in_step_size_underflow() {
    let nan_after_half = |t: f64, y: &Vector1<f64>| {
        Ok::<_, Infallible>(if t > 0.5 { Vector1::new(f64::NAN) } else { -y })
    };
    let mut solver = DormandPrince5::new(AdaptiveOptions::default()).expect("valid options");
    match solver.integrate(&nan_after_half, 0.0, &Vector1::new(1.0), 1.0) {
        Err(AdaptiveError::StepSizeTooSmall { t, .. }) => assert!(t > 0.49 && t <= 0.5, "t = {t}"),
        other => panic!("expected StepSizeTooSmall, got {other:?}"),
    }
}

#[test]
fn step_budget_is_a_typed_error() {
    let options = AdaptiveOptions {
        max_steps: steps(20),
        ..AdaptiveOptions::with_tolerances(1e-10, 1e-10)
    };
    let mut solver = DormandPrince5::new(options).expect("valid options");
    let problem = Harmonic { omega: 2.0 };
    match solver.integrate(&problem, 0.0, &problem.initial(), 100.0) {
        Err(AdaptiveError::TooManySteps { t, max_steps: 20 }) => assert!(t > 0.0 && t < 100.0),
        other => panic!("expected TooManySteps, got {other:?}"),
    }
    let stats = solver.stats();
    assert_eq!(stats.accepted + stats.rejected, 20);
}

/// The pendulum θ̈ = −(g/L) sin θ conserves H = θ̇²/2 − (g/L) cos θ. RK4 is
/// not symplectic and loses energy steadily. Its leading local error (h⁵) is
/// a phase error; the amplitude shrinks by O(h⁶) per step (for the linear
/// oscillator `|R(iωh)|² = 1 − (ωh)⁶/72 + …`), so the drift over a fixed time
/// is O(T h⁵): it falls 32-fold per halving of h, and is negligible at 1 ms.
#[test]
fn rk4_energy_drift_on_a_pendulum() {
    const G_OVER_L: f64 = 9.807;
    let pendulum =
        |_t: f64, s: &Vector2<f64>| Ok::<_, Infallible>(Vector2::new(s[1], -G_OVER_L * s[0].sin()));
    let energy = |s: &Vector2<f64>| 0.5 * s[1] * s[1] - G_OVER_L * s[0].cos();
    // A large swing (2 rad, past 114°): far from the linear regime.
    let s0 = Vector2::new(2.0, 0.0);
    let h0 = energy(&s0);
    let t_end = 20.0;
    let drift = |n: usize| {
        let s = FixedStep::Rk4
            .integrate(&pendulum, 0.0, &s0, t_end, steps(n))
            .unwrap_or_else(|e| match e {});
        (energy(&s) - h0) / h0.abs()
    };
    let counts = [1000, 2000, 4000];
    let drifts: Vec<f64> = counts.iter().map(|&n| drift(n)).collect();
    let hs: Vec<f64> = counts.iter().map(|&n| t_end / n as f64).collect();
    let magnitudes: Vec<f64> = drifts.iter().map(|d| d.abs()).collect();
    let p = fitted_order(&hs, &magnitudes);
    println!(
        "RK4 pendulum relative energy change over {t_end} s: {}, order {p:.3}",
        sci(&drifts)
    );
    assert!(
        drifts.iter().all(|&d| d < 0.0),
        "RK4 should lose energy: {drifts:?}"
    );
    assert!((p - 5.0).abs() <= 0.3, "drift order {p}");
    // At the plant's 1 ms step the drift over 20 s is negligible.
    let at_1ms = drift(20_000);
    println!("at h = 1 ms: {at_1ms:.3e}");
    assert!(at_1ms.abs() < 1e-10, "drift {at_1ms:e}");
}
