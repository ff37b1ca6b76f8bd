//! The controller building blocks (`control::bp_network`, `control::pid`)
//! checked against independent references: central finite differences of
//! the network's increment, a plain re-implementation of eq 36 with the
//! exponential form of the sigmoid, closed-form PID responses, and
//! simulated plants in the test itself.

use core::f64::consts::PI;
use nalgebra::{SVector, Vector3};
use pm_core::control::ControlError;
use pm_core::control::bp_network::{
    Amplification, BpPid, BpPidConfig, HIDDEN, INPUTS, NetworkWeights, OUTPUTS, PlantSign,
    WeightInit,
};
use pm_core::control::pid::{DerivativeMode, IncrementalPid, Pid, PidConfig, PidGains};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TS: f64 = 1e-3;

fn seeded(seed: u64, half_width: f64, amplification: Amplification) -> BpPidConfig {
    BpPidConfig {
        init: WeightInit::SeededUniform { seed, half_width },
        ..BpPidConfig::new(amplification)
    }
}

fn bits(w: &NetworkWeights) -> Vec<u64> {
    w.hidden
        .iter()
        .chain(w.output.iter())
        .map(|v| v.to_bits())
        .collect()
}

fn max_abs(w: &NetworkWeights) -> f64 {
    w.hidden
        .iter()
        .chain(w.output.iter())
        .fold(0.0_f64, |m, v| m.max(v.abs()))
}

/// A first-order lag `y(k+1) = a y(k) + (1 − a) u(k)` (unit DC gain).
struct FirstOrder {
    y: f64,
    a: f64,
}

impl FirstOrder {
    fn advance(&mut self, u: f64) {
        self.y = self.a * self.y + (1.0 - self.a) * u;
    }
}

/// Tracks `r(k) = sin(2π k / period)` with `tuner` on a first-order lag for
/// `periods` periods; returns the mean squared error over the first and the
/// last period.
fn track_sine(tuner: &mut BpPid, period: usize, periods: usize) -> (f64, f64) {
    let mut plant = FirstOrder { y: 0.0, a: 0.95 };
    let n = period * periods;
    let (mut first, mut last) = (0.0, 0.0);
    for k in 0..n {
        let r = (2.0 * PI * k as f64 / period as f64).sin();
        let e = r - plant.y;
        let out = tuner.step(r, plant.y, TS).unwrap();
        if k < period {
            first += e * e;
        }
        if k >= n - period {
            last += e * e;
        }
        plant.advance(out.output);
    }
    (first / period as f64, last / period as f64)
}

// ---------------------------------------------------------------- BP network

/// Plain re-implementation of Fig 3 / eq 36 with `g(x) = eˣ/(eˣ + e⁻ˣ)`.
fn reference_increment(w: &NetworkWeights, x: [f64; INPUTS], c: [f64; OUTPUTS]) -> f64 {
    let mut h = [0.0; HIDDEN];
    for (j, hj) in h.iter_mut().enumerate() {
        let s: f64 = (0..INPUTS).map(|i| w.hidden[(j, i)] * x[i]).sum();
        *hj = s.tanh();
    }
    (0..OUTPUTS)
        .map(|l| {
            let s: f64 = (0..HIDDEN).map(|j| w.output[(l, j)] * h[j]).sum();
            c[l] * s.exp() / (s.exp() + (-s).exp())
        })
        .sum()
}

#[test]
fn bp_output_matches_a_plain_implementation_of_eq_36() {
    let scale = Vector3::new(0.5, 2.0, 3.0);
    let config = BpPidConfig {
        input_scale: scale,
        ..seeded(11, 0.8, Amplification::Single(7.0))
    };
    let mut tuner = BpPid::new(config).unwrap();
    let samples = [(0.3, -0.1), (0.5, 0.2), (-0.2, 0.4), (0.9, 0.1)];
    let mut errors = [0.0; 2]; // e(k−1), e(k−2)
    for (k, &(r, y)) in samples.iter().enumerate() {
        let w = *tuner.weights();
        let before = tuner.evaluate(r, y, TS).unwrap();
        let e = r - y;
        let x = [scale.x * r, scale.y * y, scale.z * e, 1.0];
        let c = [
            7.0 * (e - errors[0]),
            7.0 * e,
            7.0 * (e - 2.0 * errors[0] + errors[1]),
        ];
        let expected = reference_increment(&w, x, c);
        assert!(
            (before.increment - expected).abs() <= 1e-13 * (1.0 + expected.abs()),
            "sample {k}: {} vs {expected}",
            before.increment
        );
        assert_eq!(before.increment, before.p + before.i + before.d);
        for gain in [before.kp, before.ki, before.kd] {
            assert!(gain > 0.0 && gain < 1.0);
        }
        tuner.step(r, y, TS).unwrap();
        errors = [e, errors[0]];
    }
}

#[test]
fn per_term_amplification_reproduces_the_single_k_law() {
    // Single(K) is PerTerm with k_p = K, k_i = K/T_s, k_d = K·T_s (issue 4).
    let k = 300.0;
    let ts = 2e-3;
    let mut single = BpPid::new(seeded(5, 0.5, Amplification::Single(k))).unwrap();
    let mut per_term = BpPid::new(seeded(
        5,
        0.5,
        Amplification::PerTerm {
            k_p: k,
            k_i: k / ts,
            k_d: k * ts,
        },
    ))
    .unwrap();
    for n in 0..200 {
        let r = 0.1 * (n as f64 * 0.05).sin();
        let y = 0.08 * (n as f64 * 0.05 - 0.3).sin();
        let a = single.step(r, y, ts).unwrap();
        let b = per_term.step(r, y, ts).unwrap();
        for (u, v) in [(a.p, b.p), (a.i, b.i), (a.d, b.d), (a.output, b.output)] {
            assert!(
                (u - v).abs() <= 1e-9 * (1.0 + u.abs()),
                "step {n}: {u} vs {v}"
            );
        }
    }
}

/// Central differences of the increment against [`BpPid::gradient`] for
/// every one of the 56 weights.
fn check_gradient(config: BpPidConfig, history: &[(f64, f64)], r: f64, y: f64, ts: f64) {
    let mut tuner = BpPid::new(config).unwrap();
    for &(hr, hy) in history {
        tuner.step(hr, hy, ts).unwrap();
    }
    let gradient = tuner.gradient(r, y, ts).unwrap();
    let scale = max_abs(&gradient);
    assert!(scale > 1e-3, "degenerate case: gradient {scale}");
    let base = *tuner.weights();
    let increment = |w: &NetworkWeights| {
        let mut probe = tuner.clone();
        probe.set_weights(w).unwrap();
        probe.evaluate(r, y, ts).unwrap().increment
    };
    let h = 1e-5;
    let mut worst = 0.0_f64;
    for idx in 0..HIDDEN * INPUTS + OUTPUTS * HIDDEN {
        let (mut plus, mut minus) = (base, base);
        let analytic = if idx < HIDDEN * INPUTS {
            plus.hidden[idx] += h;
            minus.hidden[idx] -= h;
            gradient.hidden[idx]
        } else {
            plus.output[idx - HIDDEN * INPUTS] += h;
            minus.output[idx - HIDDEN * INPUTS] -= h;
            gradient.output[idx - HIDDEN * INPUTS]
        };
        let numeric = (increment(&plus) - increment(&minus)) / (2.0 * h);
        let relative = (numeric - analytic).abs() / scale;
        worst = worst.max(relative);
        assert!(
            relative <= 1e-7,
            "weight {idx}: analytic {analytic}, numeric {numeric}"
        );
    }
    eprintln!("worst relative gradient error {worst:e}");
}

#[test]
fn bp_gradient_matches_central_differences() {
    let history = [(0.4, -0.3), (0.1, 0.5), (-0.6, 0.2)];
    check_gradient(
        seeded(1, 0.7, Amplification::Single(1.0)),
        &history,
        0.8,
        -0.4,
        TS,
    );
    check_gradient(
        seeded(
            2,
            1.0,
            Amplification::PerTerm {
                k_p: 2.0,
                k_i: 500.0,
                k_d: 3e-3,
            },
        ),
        &history,
        -0.5,
        0.3,
        TS,
    );
    let mut scaled = seeded(3, 0.5, Amplification::Single(8700.0));
    scaled.input_scale = Vector3::new(1.0 / 0.7, 1.0 / 0.7, 100.0);
    check_gradient(
        scaled,
        &[(0.70, 0.695), (0.701, 0.697), (0.702, 0.6995)],
        0.703,
        0.7001,
        TS,
    );
}

#[test]
fn zero_weights_are_a_fixed_point_of_training() {
    let final_weights = |init: WeightInit| {
        let mut tuner = BpPid::new(BpPidConfig {
            init,
            ..BpPidConfig::new(Amplification::Single(1.0))
        })
        .unwrap();
        let mut plant = FirstOrder { y: 0.0, a: 0.9 };
        for k in 0..2000 {
            let r = (k as f64 * 0.01).sin() + 0.5;
            if matches!(init, WeightInit::Zeros) {
                let g = tuner.gradient(r, plant.y, TS).unwrap();
                assert!(
                    g.hidden.iter().chain(g.output.iter()).all(|v| *v == 0.0),
                    "step {k}: non-zero gradient"
                );
            }
            let out = tuner.step(r, plant.y, TS).unwrap();
            if matches!(init, WeightInit::Zeros) {
                assert_eq!((out.kp, out.ki, out.kd), (0.5, 0.5, 0.5), "step {k}");
            }
            plant.advance(out.output);
        }
        *tuner.weights()
    };
    assert_eq!(final_weights(WeightInit::Zeros), NetworkWeights::zeros());
    // The same run from a seeded start does train (so the check above can fail).
    let start = WeightInit::SeededUniform {
        seed: 7,
        half_width: 0.5,
    };
    let trained = final_weights(start);
    let moved = bits(&trained) != bits(&start.weights());
    assert!(moved, "seeded weights did not move: the run does not train");
}

#[test]
fn seeded_init_is_reproducible() {
    let a = NetworkWeights::seeded_uniform(123, 0.5);
    let b = NetworkWeights::seeded_uniform(123, 0.5);
    let c = NetworkWeights::seeded_uniform(124, 0.5);
    assert_eq!(bits(&a), bits(&b));
    let same = bits(&a)
        .iter()
        .zip(bits(&c).iter())
        .filter(|(x, y)| x == y)
        .count();
    assert_eq!(same, 0, "different seeds share {same} weights");
    for w in a.hidden.iter().chain(a.output.iter()) {
        assert!((-0.5..0.5).contains(w));
    }
    // The half-width only scales the draws (a power-of-two scale is exact).
    let wide = NetworkWeights::seeded_uniform(123, 1.0);
    assert_eq!(
        bits(
            &(NetworkWeights {
                hidden: wide.hidden * 0.5,
                output: wide.output * 0.5,
            })
        ),
        bits(&a)
    );
    // The same seed through the tuner gives the same start.
    let tuner = BpPid::new(seeded(123, 0.5, Amplification::Single(1.0))).unwrap();
    assert_eq!(bits(tuner.weights()), bits(&a));
    assert_eq!(WeightInit::Zeros.weights(), NetworkWeights::zeros());
}

#[test]
fn training_reduces_the_tracking_error() {
    for seed in 0..4 {
        let learning = seeded(seed, 0.5, Amplification::Single(1.0));
        let frozen = BpPidConfig {
            learning_rate: 0.0,
            ..learning
        };
        let reversed = BpPidConfig {
            plant_sign: PlantSign::Negative,
            ..learning
        };
        let mut frozen = BpPid::new(frozen).unwrap();
        let start = bits(frozen.weights());
        let (_, frozen_last) = track_sine(&mut frozen, 200, 20);
        assert_eq!(bits(frozen.weights()), start, "η = 0 changed the weights");

        let (_, learned_last) = track_sine(&mut BpPid::new(learning).unwrap(), 200, 20);
        let (_, reversed_last) = track_sine(&mut BpPid::new(reversed).unwrap(), 200, 20);
        assert!(
            learned_last < 0.5 * frozen_last,
            "seed {seed}: learning {learned_last:e} vs frozen {frozen_last:e}"
        );
        // Training along the wrong Jacobian sign makes it worse: the
        // direction of the update matters, not just that the gains change.
        assert!(
            reversed_last > 2.0 * frozen_last,
            "seed {seed}: reversed sign {reversed_last:e} vs frozen {frozen_last:e}"
        );
    }
}

fn flat(w: &NetworkWeights) -> Vec<f64> {
    w.hidden.iter().chain(w.output.iter()).copied().collect()
}

#[test]
fn training_step_is_the_delayed_gradient_with_momentum() {
    // W(k) = W(k−1) + η e(k) sgn ∂Δu(k−1)/∂W + μ (W(k−1) − W(k−2)), with the
    // gradient taken from the public `gradient` at the sample before.
    for (sign, momentum) in [
        (PlantSign::Positive, 0.0),
        (PlantSign::Positive, 0.3),
        (PlantSign::Negative, 0.3),
    ] {
        let eta = 0.7;
        let config = BpPidConfig {
            plant_sign: sign,
            momentum,
            learning_rate: eta,
            ..seeded(9, 0.5, Amplification::Single(2.0))
        };
        let mut tuner = BpPid::new(config).unwrap();
        let samples = [(0.3, 0.1), (0.5, -0.2), (-0.4, 0.1), (0.2, 0.6), (0.9, 0.1)];
        let mut w_before_last = *tuner.weights();
        let mut stored: Option<NetworkWeights> = None;
        for (k, &(r, y)) in samples.iter().enumerate() {
            let before = tuner.clone();
            let w_last = *tuner.weights();
            tuner.step(r, y, TS).unwrap();
            let w_now = *tuner.weights();
            let expected: Vec<f64> = match &stored {
                None => flat(&w_last),
                Some(g) => {
                    let rate = eta * (r - y) * sign.value();
                    flat(&w_last)
                        .iter()
                        .zip(flat(g))
                        .zip(flat(&w_before_last))
                        .map(|((w, g), w2)| w + rate * g + momentum * (w - w2))
                        .collect()
                }
            };
            for (a, e) in flat(&w_now).iter().zip(&expected) {
                assert!(
                    (a - e).abs() <= 1e-14 * (1.0 + e.abs()),
                    "step {k}: {a} vs {e}"
                );
            }
            if k > 0 {
                assert_ne!(flat(&w_now), flat(&w_last), "step {k} did not train");
            }
            let mut probe = before;
            probe.set_weights(&w_now).unwrap();
            stored = Some(probe.gradient(r, y, TS).unwrap());
            w_before_last = w_last;
        }
    }
}

#[test]
fn bp_output_clamp_is_the_anti_windup() {
    let config = BpPidConfig {
        learning_rate: 0.0,
        output_min: -10.0,
        output_max: 10.0,
        ..seeded(4, 0.5, Amplification::Single(1.0))
    };
    let mut clamped = BpPid::new(config).unwrap();
    let mut free = BpPid::new(BpPidConfig {
        output_min: f64::NEG_INFINITY,
        output_max: f64::INFINITY,
        ..config
    })
    .unwrap();
    // A constant error of 1 for 300 samples: the free output winds up far
    // beyond the bound, the clamped one sits on it.
    let mut last = None;
    for _ in 0..300 {
        let c = clamped.step(1.0, 0.0, TS).unwrap();
        let f = free.step(1.0, 0.0, TS).unwrap();
        assert!(c.output <= 10.0);
        assert_eq!(c.increment, f.increment, "same history, same increment");
        last = Some((c, f));
    }
    let (c, f) = last.unwrap();
    assert!(c.saturated && c.output == 10.0, "{c:?}");
    assert!(f.output > 30.0, "free output {}", f.output);
    // The error reverses: the clamped output leaves the bound at once.
    let c = clamped.step(-1.0, 0.0, TS).unwrap();
    let f = free.step(-1.0, 0.0, TS).unwrap();
    assert!(c.increment < 0.0 && !c.saturated, "{c:?}");
    assert_eq!(c.output, 10.0 + c.increment);
    assert!(
        f.output > 10.0,
        "the free output is still wound up: {}",
        f.output
    );
}

#[test]
fn bp_reset_gives_bit_identical_reruns() {
    let run = |tuner: &mut BpPid| -> Vec<u64> {
        let mut plant = FirstOrder { y: 0.0, a: 0.9 };
        let mut log = Vec::new();
        for k in 0..500 {
            let r = (k as f64 * 0.02).sin();
            let out = tuner.step(r, plant.y, TS).unwrap();
            log.extend([out.kp, out.ki, out.kd, out.p, out.i, out.d, out.output].map(f64::to_bits));
            plant.advance(out.output);
        }
        log.extend(bits(tuner.weights()));
        log
    };
    let mut tuner = BpPid::new(seeded(21, 0.5, Amplification::Single(3.0))).unwrap();
    let fresh = tuner.clone();
    let first = run(&mut tuner);
    assert_ne!(tuner, fresh);
    tuner.reset();
    assert_eq!(tuner, fresh);
    assert_eq!(run(&mut tuner), first);
}

#[test]
fn bp_rejects_non_finite_inputs_without_changing_state() {
    let mut tuner = BpPid::new(seeded(1, 0.5, Amplification::Single(1.0))).unwrap();
    tuner.step(0.5, 0.1, TS).unwrap();
    let before = tuner.clone();
    for (r, y) in [
        (f64::NAN, 0.0),
        (0.0, f64::INFINITY),
        (f64::NEG_INFINITY, 0.0),
    ] {
        assert_eq!(tuner.step(r, y, TS), Err(ControlError::NonFiniteInput));
        assert_eq!(tuner.evaluate(r, y, TS), Err(ControlError::NonFiniteInput));
        assert!(tuner.gradient(r, y, TS).is_err());
    }
    for ts in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            tuner.step(0.5, 0.1, ts),
            Err(ControlError::InvalidSampleTime { .. })
        ));
    }
    // Finite inputs whose difference overflows: e = +∞.
    assert_eq!(
        tuner.step(f64::MAX, -f64::MAX, TS),
        Err(ControlError::NonFiniteResult)
    );
    let mut bad = *tuner.weights();
    bad.output[(1, 2)] = f64::NAN;
    assert_eq!(tuner.set_weights(&bad), Err(ControlError::NonFiniteInput));
    assert_eq!(tuner, before);
}

#[test]
fn bp_config_is_validated() {
    let ok = BpPidConfig::new(Amplification::Single(1.0));
    let cases: [(BpPidConfig, &str); 9] = [
        (
            BpPidConfig {
                amplification: Amplification::Single(-1.0),
                ..ok
            },
            "amplification",
        ),
        (
            BpPidConfig {
                amplification: Amplification::PerTerm {
                    k_p: 1.0,
                    k_i: f64::NAN,
                    k_d: 0.0,
                },
                ..ok
            },
            "amplification",
        ),
        (
            BpPidConfig {
                learning_rate: -0.1,
                ..ok
            },
            "learning_rate",
        ),
        (
            BpPidConfig {
                learning_rate: f64::INFINITY,
                ..ok
            },
            "learning_rate",
        ),
        (
            BpPidConfig {
                momentum: 1.0,
                ..ok
            },
            "momentum",
        ),
        (
            BpPidConfig {
                init: WeightInit::SeededUniform {
                    seed: 0,
                    half_width: f64::NAN,
                },
                ..ok
            },
            "init",
        ),
        (
            BpPidConfig {
                input_scale: Vector3::new(1.0, f64::NAN, 1.0),
                ..ok
            },
            "input_scale",
        ),
        (
            BpPidConfig {
                output_min: 1.0,
                output_max: 1.0,
                ..ok
            },
            "output_limits",
        ),
        (
            BpPidConfig {
                output_max: f64::NAN,
                ..ok
            },
            "output_limits",
        ),
    ];
    for (config, name) in cases {
        assert_eq!(
            BpPid::new(config),
            Err(ControlError::InvalidConfig { name })
        );
    }
    assert!(BpPid::new(BpPidConfig::paper(8700.0)).is_ok());
    assert_eq!(
        *BpPid::new(BpPidConfig::paper(8700.0)).unwrap().weights(),
        NetworkWeights::zeros()
    );
}

proptest! {
    /// Finite inputs of any magnitude give finite numbers or
    /// `NonFiniteResult` (state unchanged), never a NaN.
    #[test]
    fn bp_never_outputs_nan(
        seed in any::<u64>(),
        exponents in proptest::collection::vec((-1.0f64..1.0, -300i32..300, -1.0f64..1.0, -300i32..300), 1..60),
        ts_exp in -6i32..1,
    ) {
        let ts = 10f64.powi(ts_exp);
        let mut tuner = BpPid::new(BpPidConfig {
            output_min: -1e6,
            output_max: 1e6,
            ..seeded(seed, 0.5, Amplification::PerTerm { k_p: 1e3, k_i: 1e2, k_d: 10.0 })
        }).unwrap();
        for (a, ea, b, eb) in exponents {
            let (r, y) = (a * 10f64.powi(ea), b * 10f64.powi(eb));
            let before = tuner.clone();
            match tuner.step(r, y, ts) {
                Ok(out) => {
                    for v in [out.kp, out.ki, out.kd, out.p, out.i, out.d, out.increment, out.output] {
                        prop_assert!(v.is_finite());
                    }
                    prop_assert!(tuner.weights().is_finite());
                }
                Err(e) => {
                    prop_assert_eq!(e, ControlError::NonFiniteResult);
                    prop_assert_eq!(&tuner, &before);
                }
            }
        }
    }
}

#[test]
fn bp_moderate_inputs_never_fail() {
    // Inputs up to 1e6 over many steps with training: always Ok.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut tuner = BpPid::new(seeded(3, 0.5, Amplification::Single(8700.0))).unwrap();
    for _ in 0..20_000 {
        let r = rng.random_range(-1e6..1e6);
        let y = rng.random_range(-1e6..1e6);
        let out = tuner.step(r, y, TS).unwrap();
        assert!(out.output.is_finite());
    }
}

// ----------------------------------------------------------------------- PID

type V4 = SVector<f64, 4>;

fn seq(rng: &mut ChaCha8Rng, n: usize) -> Vec<(V4, V4, V4)> {
    (0..n)
        .map(|_| {
            let r = V4::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let y = V4::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let rate = V4::from_fn(|_, _| rng.random_range(-5.0..5.0));
            (r, y, rate)
        })
        .collect()
}

#[test]
fn positional_pid_matches_closed_forms() {
    let (kp, ki, kd, ts) = (3.0, 2.0, 0.5, 0.01);
    let mut pid = Pid::<1>::new(PidConfig::new(PidGains::uniform(kp, ki, kd))).unwrap();
    let e = 0.4;
    // Constant error: u(k) = Kp e + Ki T_s e (k + 1), no derivative.
    for k in 0..100 {
        let out = pid
            .step(&SVector::from([e]), &SVector::from([0.0]), ts)
            .unwrap();
        let expected = kp * e + ki * ts * e * (k + 1) as f64;
        assert!((out.output[0] - expected).abs() < 1e-12, "k {k}");
        assert_eq!(out.d[0], 0.0);
    }
    // Ramp e(k) = c k T_s: d = Kd c from the second sample on.
    pid.reset();
    let c = 1.5;
    for k in 0..50 {
        let ek = c * k as f64 * ts;
        let out = pid
            .step(&SVector::from([ek]), &SVector::from([0.0]), ts)
            .unwrap();
        let d = if k == 0 { 0.0 } else { kd * c };
        assert!((out.d[0] - d).abs() < 1e-12, "k {k}: {}", out.d[0]);
        let integral = ki * ts * c * ts * (k * (k + 1) / 2) as f64;
        assert!((out.i[0] - integral).abs() < 1e-12);
        assert!((out.output[0] - (kp * ek + integral + d)).abs() < 1e-12);
    }
}

#[test]
fn derivative_filter_is_a_discrete_first_order_lag() {
    let (kd, ts, tf, c) = (2.0, 0.01, 0.05, 3.0);
    let mut config = PidConfig::new(PidGains::uniform(0.0, 0.0, kd));
    config.derivative_time_constant = tf;
    let mut pid = Pid::<1>::new(config).unwrap();
    let pole = tf / (tf + ts);
    for k in 0..200 {
        let e = c * k as f64 * ts;
        let out = pid
            .step(&SVector::from([e]), &SVector::from([0.0]), ts)
            .unwrap();
        // Raw derivative 0 at k = 0, Kd c after: d(k) = Kd c (1 − pole^k).
        let expected = kd * c * (1.0 - pole.powi(k));
        assert!(
            (out.d[0] - expected).abs() < 1e-12,
            "k {k}: {} vs {expected}",
            out.d[0]
        );
    }
}

#[test]
fn derivative_on_measurement_has_no_reference_kick() {
    let gains = PidGains::uniform(0.0, 0.0, 1.0);
    let mut on_error = Pid::<1>::new(PidConfig::new(gains)).unwrap();
    let mut on_measurement = Pid::<1>::new(PidConfig {
        derivative: DerivativeMode::OnMeasurement,
        ..PidConfig::new(gains)
    })
    .unwrap();
    let ts = 0.01;
    let y = SVector::from([0.2]);
    for r in [0.0, 0.0, 1.0, 1.0] {
        let r = SVector::from([r]);
        let a = on_error.step(&r, &y, ts).unwrap();
        let b = on_measurement.step(&r, &y, ts).unwrap();
        assert_eq!(b.d[0], 0.0);
        if r[0] == 1.0 && a.d[0] != 0.0 {
            assert!((a.d[0] - 1.0 / ts).abs() < 1e-9, "kick {}", a.d[0]);
        }
    }
    // With a constant reference both are −Kd ẏ.
    on_error.reset();
    on_measurement.reset();
    for k in 0..10 {
        let r = SVector::from([0.5]);
        let y = SVector::from([0.1 * k as f64]);
        let a = on_error.step(&r, &y, ts).unwrap();
        let b = on_measurement.step(&r, &y, ts).unwrap();
        assert!((a.d[0] - b.d[0]).abs() < 1e-9);
    }
}

#[test]
fn incremental_pid_equals_positional_pid_without_saturation() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let gains = PidGains {
        kp: V4::new(1100.0, 3.0, 0.5, 10.0),
        ki: V4::new(20.0, 1.0, 0.0, 300.0),
        kd: V4::new(20.0, 0.1, 2.0, 0.0),
    };
    let samples = seq(&mut rng, 2000);
    for mode in [DerivativeMode::OnError, DerivativeMode::OnMeasurement] {
        for tf in [0.0, 0.02] {
            for with_rate in [false, true] {
                let config = PidConfig {
                    derivative: mode,
                    derivative_time_constant: tf,
                    ..PidConfig::new(gains)
                };
                let mut positional = Pid::new(config).unwrap();
                let mut incremental = IncrementalPid::new(config).unwrap();
                for (k, (r, y, rate)) in samples.iter().enumerate() {
                    let ts = if k % 3 == 0 { 1e-3 } else { 2e-3 };
                    let (a, b) = if with_rate {
                        (
                            positional.step_with_rate(r, y, rate, ts).unwrap(),
                            incremental.step_with_rate(r, y, rate, ts).unwrap(),
                        )
                    } else {
                        (
                            positional.step(r, y, ts).unwrap(),
                            incremental.step(r, y, ts).unwrap(),
                        )
                    };
                    let scale = a.p.abs().max() + a.i.abs().max() + a.d.abs().max() + 1.0;
                    let gap = (a.output - b.output).abs().max();
                    assert!(
                        gap <= 1e-10 * scale,
                        "{mode:?} tf {tf} rate {with_rate} step {k}: gap {gap}"
                    );
                    assert_eq!(b.increment, b.p + b.i + b.d);
                }
            }
        }
    }
}

#[test]
fn positional_anti_windup_stops_the_integral_while_saturated() {
    let config = PidConfig {
        output_min: SVector::from([-1.0, -1.0]),
        output_max: SVector::from([1.0, 1.0]),
        ..PidConfig::new(PidGains::uniform(0.55, 1.0, 0.0))
    };
    let mut pid = Pid::<2>::new(config).unwrap();
    let ts = 0.1;
    // Channel 0 saturates high, channel 1 low; a constant error of ±1.
    let (r, y) = (SVector::from([1.0, -1.0]), SVector::zeros());
    let mut held = None;
    for k in 0..200 {
        let out = pid.step(&r, &y, ts).unwrap();
        assert!(out.output.iter().all(|u| u.abs() <= 1.0));
        if out.saturated == [true, true] {
            let i = *pid.integral();
            match held {
                None => held = Some(i),
                Some(h) => assert_eq!(i, h, "step {k}: the integral kept growing"),
            }
        }
    }
    let held = held.expect("never saturated");
    // Without anti-windup the integral would be Ki T_s e · 200 = 20; with it,
    // it stops within one increment (Ki T_s e = 0.1) of filling the
    // headroom 1 − Kp e = 0.45.
    assert!(held[0] >= 0.45 && held[0] <= 0.55 + 1e-12, "{held}");
    assert!(held[1] <= -0.45 && held[1] >= -0.55 - 1e-12, "{held}");
    // The error reverses: the output leaves saturation at once.
    let out = pid.step(&-r, &y, ts).unwrap();
    assert_eq!(out.saturated, [false, false]);
    assert!(
        out.output[0] < 0.5 && out.output[1] > -0.5,
        "{}",
        out.output
    );
}

#[test]
fn incremental_anti_windup_leaves_saturation_at_once() {
    let config = PidConfig {
        output_min: SVector::from([-1.0]),
        output_max: SVector::from([1.0]),
        ..PidConfig::new(PidGains::uniform(0.5, 1.0, 0.0))
    };
    let mut pid = IncrementalPid::<1>::new(config).unwrap();
    let ts = 0.1;
    for _ in 0..200 {
        let out = pid
            .step(&SVector::from([1.0]), &SVector::zeros(), ts)
            .unwrap();
        assert!(out.output[0] <= 1.0);
    }
    assert_eq!(pid.output()[0], 1.0);
    let out = pid
        .step(&SVector::from([-1.0]), &SVector::zeros(), ts)
        .unwrap();
    // Δu = Kp (−1 − 1) + Ki T_s (−1) = −1.1: straight off the bound.
    assert!((out.increment[0] + 1.1).abs() < 1e-12);
    assert!((out.output[0] + 0.1).abs() < 1e-12 && out.saturated == [false]);
}

#[test]
fn pid_reset_rejects_and_validation() {
    let config = PidConfig::new(PidGains::<4>::paper_joint());
    assert_eq!(config.gains.kp, V4::repeat(1100.0));
    assert_eq!(config.gains.ki, V4::repeat(20.0));
    assert_eq!(config.gains.kd, V4::repeat(20.0));
    let mut pid = Pid::new(config).unwrap();
    let mut inc = IncrementalPid::new(config).unwrap();
    let (fresh, fresh_inc) = (pid.clone(), inc.clone());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let samples = seq(&mut rng, 300);
    let run = |pid: &mut Pid<4>, inc: &mut IncrementalPid<4>| -> Vec<u64> {
        samples
            .iter()
            .flat_map(|(r, y, _)| {
                let a = pid.step(r, y, TS).unwrap();
                let b = inc.step(r, y, TS).unwrap();
                a.output
                    .iter()
                    .chain(b.output.iter())
                    .map(|v| v.to_bits())
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let first = run(&mut pid, &mut inc);
    pid.reset();
    inc.reset();
    assert_eq!((&pid, &inc), (&fresh, &fresh_inc));
    assert_eq!(run(&mut pid, &mut inc), first);

    let before = (pid.clone(), inc.clone());
    let nan = V4::new(0.0, f64::NAN, 0.0, 0.0);
    let ok = V4::zeros();
    assert_eq!(pid.step(&nan, &ok, TS), Err(ControlError::NonFiniteInput));
    assert_eq!(inc.step(&ok, &nan, TS), Err(ControlError::NonFiniteInput));
    assert_eq!(
        pid.step_with_rate(&ok, &ok, &nan, TS),
        Err(ControlError::NonFiniteInput)
    );
    assert_eq!(
        pid.step(&ok, &ok, 0.0),
        Err(ControlError::InvalidSampleTime { ts: 0.0 })
    );
    // Finite but overflowing: r − y = +∞.
    let huge = V4::repeat(f64::MAX);
    assert_eq!(
        pid.step(&huge, &-huge, TS),
        Err(ControlError::NonFiniteResult)
    );
    assert_eq!(
        inc.step(&huge, &-huge, TS),
        Err(ControlError::NonFiniteResult)
    );
    assert_eq!((&pid, &inc), (&before.0, &before.1));

    let bad_gain = PidConfig::new(PidGains {
        ki: V4::new(1.0, -1.0, 0.0, 0.0),
        ..config.gains
    });
    assert_eq!(
        Pid::new(bad_gain),
        Err(ControlError::InvalidConfig { name: "gains" })
    );
    let bad_limits = PidConfig {
        output_min: V4::repeat(1.0),
        output_max: V4::repeat(1.0),
        ..config
    };
    assert_eq!(
        IncrementalPid::new(bad_limits),
        Err(ControlError::InvalidConfig {
            name: "output_limits"
        })
    );
    let bad_tf = PidConfig {
        derivative_time_constant: -1.0,
        ..config
    };
    assert_eq!(
        Pid::new(bad_tf),
        Err(ControlError::InvalidConfig {
            name: "derivative_time_constant"
        })
    );
}

#[test]
fn control_error_displays() {
    let cases = [
        ControlError::NonFiniteInput,
        ControlError::InvalidSampleTime { ts: -1.0 },
        ControlError::InvalidConfig { name: "momentum" },
        ControlError::NonFiniteResult,
    ];
    for e in cases {
        let text = e.to_string();
        assert!(!text.is_empty());
        let _: &dyn core::error::Error = &e;
    }
    assert!(
        ControlError::InvalidConfig { name: "momentum" }
            .to_string()
            .contains("momentum")
    );
}

#[test]
fn network_input_vector_is_r_y_e_bias() {
    // Only the bias column of W_h non-zero: the gains ignore r, y and e.
    let mut w = NetworkWeights::zeros();
    w.output.fill(0.3);
    w.hidden.set_column(3, &SVector::repeat(0.7));
    let config = BpPidConfig {
        input_scale: Vector3::new(2.0, 3.0, 5.0),
        ..BpPidConfig::new(Amplification::Single(1.0))
    };
    let mut tuner = BpPid::new(config).unwrap();
    tuner.set_weights(&w).unwrap();
    let a = tuner.evaluate(0.1, 0.9, TS).unwrap();
    let b = tuner.evaluate(-3.0, 2.0, TS).unwrap();
    assert_eq!((a.kp, a.ki, a.kd), (b.kp, b.ki, b.kd));
    let g = |s: f64| s.exp() / (s.exp() + (-s).exp());
    assert!((a.kp - g(8.0 * 0.3 * 0.7f64.tanh())).abs() < 1e-15);
    // Only column i non-zero: the gains follow input i = [s_r r, s_y y, s_e e].
    let (r, y) = (0.25, -0.1);
    for (column, input) in [(0, 2.0 * r), (1, 3.0 * y), (2, 5.0 * (r - y))] {
        w.hidden.fill(0.0);
        w.hidden.set_column(column, &SVector::repeat(1.0));
        tuner.set_weights(&w).unwrap();
        let out = tuner.evaluate(r, y, TS).unwrap();
        let expected = g(8.0 * 0.3 * f64::tanh(input));
        assert!((out.ki - expected).abs() < 1e-15, "column {column}");
    }
}
