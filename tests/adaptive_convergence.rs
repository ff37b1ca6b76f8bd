//! Workspace-level: the adaptive law's second bar (issue 20). Along the
//! identification's exciting trajectory (`pm_sim::excitation::design`,
//! seed 1, the best of 8 candidates) with a +50 % payload the controller
//! is not told of:
//! * noise-free (ideal plant), the estimates of the identifiable base
//!   parameters (`BaseParameters::analyse` on the structured set, the
//!   identification's own reduction) converge to within 5 % of the truth;
//! * with the realistic sensors, drives and friction, the estimates stay
//!   bounded and every body physically consistent at every sample.
//!
//! The truth is the plant's: the paper's limbs, the platform ×1.5, the
//! plant's friction. Base parameters whose truth is zero (products of
//! inertia, friction on the ideal plant) have no relative error; they are
//! bounded in absolute terms.

use nalgebra::Matrix4;
use pm_core::control::adaptive::{AdaptiveConfig, DEFAULT_ADAPTATION_RATE};
use pm_core::control::friction::DEFAULT_SMOOTHING_VELOCITY;
use pm_core::control::hybrid::PositionLaw;
use pm_core::regressor::{STRUCTURED_FRICTION_OFFSET, StructuredVector, structured_parameters};
use pm_core::{LIMBS, Mat3, Params, Real};
use pm_sim::excitation::design;
use pm_sim::identification::{BaseParameters, structured_map, structured_names};
use pm_sim::scenario::{payload_params, run_with_reference};
use pm_sim::sweep::{Controller, PresetName, RunParams};

const PAYLOAD: Real = 1.5;

/// One run along the excitation: the base parameters' truth, their
/// estimates once a second, and how many samples' bodies were checked
/// physical.
struct Track {
    names: Vec<String>,
    truth: Vec<Real>,
    /// `(t, base values)`, one per second.
    estimates: Vec<(Real, Vec<Real>)>,
    physical_samples: usize,
}

/// The smallest eigenvalue of a body's 4×4 pseudo-inertia `[[Σ, h], [hᵀ,
/// m]]` from θ's inertia entries at `at`, its mass `m` and first moment
/// `h_z` (Wensing, Kim & Slotine 2017), computed directly.
fn pseudo_inertia_min(t: &StructuredVector, at: usize, m: Real, h_z: Real) -> Real {
    let i = Mat3::new(
        t[at],
        t[at + 1],
        t[at + 2],
        t[at + 1],
        t[at + 3],
        t[at + 4],
        t[at + 2],
        t[at + 4],
        t[at + 5],
    );
    let sigma = Mat3::identity() * (0.5 * i.trace()) - i;
    let mut j = Matrix4::<Real>::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&sigma);
    j[(2, 3)] = h_z;
    j[(3, 2)] = h_z;
    j[(3, 3)] = m;
    j.symmetric_eigen().eigenvalues.min()
}

/// Every body of `t` physical (pseudo-inertia PSD; the lower sublimb,
/// whose mass never enters, `Σ ⪰ 0` with a unit mass), friction
/// non-negative.
fn physical(t: &StructuredVector) -> bool {
    let tol = -1e-12;
    pseudo_inertia_min(t, 1, t[0], 0.0) >= tol
        && pseudo_inertia_min(t, 8, 1.0, 0.0) >= tol
        && pseudo_inertia_min(t, 16, t[14], t[15]) >= tol
        && (0..LIMBS).all(|i| {
            let f = STRUCTURED_FRICTION_OFFSET + 3 * i;
            t[f] >= 0.0 && t[f + 1] >= 0.0
        })
}

/// The adaptive law on `preset` along the excitation for `duration` s,
/// started from the paper's model with the plant's own friction table
/// (what an identified params file gives), its adaptation gain times
/// `gain_factor`.
fn track(preset: PresetName, gain_factor: Real, duration: Real) -> Track {
    let (excitation, _) = design(&Params::paper(), 1, 8).expect("a feasible excitation");
    let base = BaseParameters::analyse(
        &Params::paper(),
        Some(&structured_map()),
        structured_names(),
        DEFAULT_SMOOTHING_VELOCITY,
    )
    .expect("base parameters");
    let mut scenario = RunParams {
        controller: Controller::Adaptive,
        payload: PAYLOAD,
        preset,
        duration,
        ..RunParams::default()
    }
    .scenario()
    .expect("scenario");
    // As an identification excitation runs (pm_sim::excitation): at rest at
    // its first point at t = 0, the paper's entry, no lead-in.
    scenario.entry = pm_sim::lead_in::Entry::Paper;
    let friction = [scenario.plant.friction.limb(); LIMBS];
    let mut configured = 0;
    if let PositionLaw::Adaptive(a) = &mut scenario.controller.position {
        let fresh = AdaptiveConfig::design(&Params::paper(), &friction, 80.0).expect("design");
        *a = AdaptiveConfig {
            damping: a.damping,
            lambda: a.lambda,
            measured_weight: a.measured_weight,
            gain: fresh.gain * gain_factor,
            ..fresh
        };
        configured += 1;
    }
    assert_eq!(configured, 1, "the adaptive configuration was not reached");
    let truth = structured_parameters(&payload_params(PAYLOAD).expect("plant"), &friction);
    let mut estimates = Vec::new();
    let mut physical_samples = 0;
    let result = run_with_reference(
        &scenario,
        |t| excitation.reference(t),
        |s| {
            let theta = s
                .status
                .estimates
                .expect("the adaptive law reports its estimates");
            assert!(theta.iter().all(|v| v.is_finite()), "t = {}", s.t);
            assert!(physical(&theta), "t = {}: {theta:?}", s.t);
            physical_samples += 1;
            if ((s.t * 1e3).round() as u64).is_multiple_of(1000) {
                estimates.push((s.t, base.base_values(theta.as_slice())));
            }
        },
    )
    .expect("run");
    assert!(result.stopped.is_none(), "{:?}", result.stopped);
    Track {
        names: (0..base.rank)
            .map(|i| base.names[base.independent[i]].clone())
            .collect(),
        truth: base.base_values(truth.as_slice()),
        estimates,
        physical_samples,
    }
}

impl Track {
    /// Indices of the base parameters whose truth is not zero.
    fn nonzero(&self) -> Vec<usize> {
        (0..self.truth.len())
            .filter(|&i| self.truth[i].abs() > 1e-9)
            .collect()
    }

    /// Relative error of base parameter `i` in `values`.
    fn relative(&self, values: &[Real], i: usize) -> Real {
        (values[i] - self.truth[i]).abs() / self.truth[i].abs()
    }

    /// Prints the relative errors of the nonzero ones at `times`.
    fn print(&self, label: &str, times: &[Real]) {
        println!("{label}");
        for (t, values) in &self.estimates {
            if times.iter().any(|x| (x - t).abs() < 1e-9) {
                let row: Vec<String> = self
                    .nonzero()
                    .into_iter()
                    .map(|i| {
                        format!(
                            "{} {:.2} %",
                            self.names[i],
                            100.0 * self.relative(values, i)
                        )
                    })
                    .collect();
                println!("  t = {t:5.1} s: {}", row.join(", "));
            }
        }
    }
}

#[test]
fn noise_free_the_identifiable_base_parameters_converge_within_five_percent() {
    // γ = 1, a quarter of the default (module docs: a slower adaptation is
    // the better estimator; the default's tracking rate leaves
    // platform.ixx's combination 6 % off after 600 s).
    let factor = 0.25;
    assert!((DEFAULT_ADAPTATION_RATE * factor - 1.0).abs() < 1e-12);
    let track = track(PresetName::Ideal, factor, 150.0);
    track.print(
        "ideal plant, +50 % payload, γ = 1",
        &[0.0, 10.0, 50.0, 100.0, 149.0],
    );
    let nonzero = track.nonzero();
    assert!(nonzero.len() >= 8, "{:?}", track.names);
    let (_, first) = &track.estimates[0];
    let (t_end, last) = track.estimates.last().expect("estimates");
    assert!(*t_end >= 149.0);
    // The payload moved the truth well away from the start.
    let start_worst = nonzero
        .iter()
        .map(|&i| track.relative(first, i))
        .fold(0.0, Real::max);
    assert!(start_worst > 0.2, "{start_worst}");
    for &i in &nonzero {
        let e = track.relative(last, i);
        assert!(e < 0.05, "{}: {:.2} % off", track.names[i], 100.0 * e);
    }
    // The zero ones: no friction on the ideal plant (N, N·s/m) and no
    // products of inertia (kg·m²) appear.
    let zero_worst = (0..track.truth.len())
        .filter(|i| !nonzero.contains(i))
        .map(|i| (last[i] - track.truth[i]).abs())
        .fold(0.0, Real::max);
    println!("largest error of a zero base parameter: {zero_worst:.2e}");
    assert!(zero_worst < 0.05, "{zero_worst}");
    assert_eq!(track.physical_samples, 150_000);
}

#[test]
fn with_the_realistic_sensors_the_estimates_stay_bounded_and_physical() {
    // Default γ, every compensation of the preset (the disturbance
    // observer among them, which takes part of the payload's force off
    // the adaptation), encoder quantisation, rate and force noise, drive
    // lag, delay.
    let track = track(PresetName::Realistic, 1.0, 60.0);
    track.print(
        "realistic plant, +50 % payload, default γ",
        &[0.0, 10.0, 30.0, 59.0],
    );
    let nonzero = track.nonzero();
    // Bounded: every one within 60 % of the truth at every second (the
    // start is up to 30 % off; the platform's inertias pass 50 % in the
    // first second's transient).
    let mut checked = 0;
    for (t, values) in &track.estimates {
        for &i in &nonzero {
            let e = track.relative(values, i);
            assert!(
                e < 0.6,
                "t = {t} s, {}: {:.1} % off",
                track.names[i],
                100.0 * e
            );
            checked += 1;
        }
    }
    assert!(checked >= 60 * nonzero.len(), "{checked}");
    // Bounded over time as well: no estimate still running away at the
    // end (its change over the last 20 s within 10 % of the truth).
    let n = track.estimates.len();
    let (late, end) = (&track.estimates[n - 21].1, &track.estimates[n - 1].1);
    for &i in &nonzero {
        let drift = (end[i] - late[i]).abs() / track.truth[i].abs();
        assert!(
            drift < 0.1,
            "{} drifts {:.1} %",
            track.names[i],
            100.0 * drift
        );
    }
    assert_eq!(track.physical_samples, 60_000);
}
