//! Identification from real pm-sim MCAP recordings of an excitation run.

use pm_core::forward_kinematics::{FkOptions, ForwardKinematics, forward_kinematics};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::inverse_jacobian;
use pm_core::{JointVector, KinematicsError, Params, Real, TaskVector};
use pm_sim::excitation::{design, excitation_scenario, record_excitation};
use pm_sim::identification::{
    DataOptions, Formulation, Identification, LimbFrictions, identify, identify_with,
    structured_parameters,
};
use pm_sim::integrators::FixedStep;
use pm_sim::plant::Integration;
use pm_sim::recording::{RecorderOptions, Recording};
use pm_sim::scenario::{ControllerKind, Preset};

/// Runs the designed excitation on `preset` with plant parameters `plant`,
/// records it to an MCAP file and reads it back.
fn recorded_run(preset: Preset, plant: Params, seed: u64, duration: Real) -> Recording {
    recorded_run_with(preset, plant, seed, duration, None)
}

/// [`recorded_run`], the plant integrated by `integration` if given.
fn recorded_run_with(
    preset: Preset,
    plant: Params,
    seed: u64,
    duration: Real,
    integration: Option<Integration>,
) -> Recording {
    let (excitation, _) = design(&Params::paper(), 1, 8).expect("excitation");
    let mut scenario =
        excitation_scenario(ControllerKind::BpNetwork, preset, plant, seed, duration)
            .expect("scenario");
    if let Some(i) = integration {
        scenario.plant.integration = i;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("excite.mcap");
    let (result, _) =
        record_excitation(&excitation, &scenario, &path, &RecorderOptions::default()).expect("run");
    assert!(result.stopped.is_none(), "{:?}", result.stopped);
    Recording::read(&path).expect("read back")
}

/// Worst relative error of the base parameters against the truth, over
/// all and over the mass combination `platform.m + 4 upper.m`; against
/// 0.01 (kg, kg·m, kg·m², N·s/m, N) for those that are zero on this plant
/// (no friction, no offsets).
fn relative_errors(id: &Identification, truth_params: &Params) -> (Real, Real) {
    let truth = id.base.base_values(&structured_parameters(
        truth_params,
        &LimbFrictions::default(),
    ));
    let mut worst: Real = 0.0;
    let mut worst_mass: Real = 0.0;
    for (j, (e, t)) in id.estimate.values.iter().zip(&truth).enumerate() {
        let rel = (e - t).abs() / t.abs().max(1e-2);
        if id.base.describe(j).starts_with("platform.m ") {
            worst_mass = worst_mass.max(rel);
        }
        worst = worst.max(rel);
    }
    (worst, worst_mass)
}

/// Issue 10's noise-free bar: every base parameter to 1e-6 relative from
/// a recorded excitation run, with the momentum form (no acceleration, so
/// the zero-order hold's jumps of `Ẍ` at every sample do not enter); the
/// differentiated form on the same recording, for comparison, is limited
/// by those jumps (`O(h²)`). The plant is integrated by Dormand–Prince 5
/// with 4 steps per period: with the preset's Bogacki–Shampine 3 at one
/// step, its local error alone leaves 2.4e-5 (measured).
#[test]
fn noise_free_excitation_recovers_the_base_parameters() {
    let truth_params = Params::paper();
    let fine = Integration::Fixed {
        method: FixedStep::DormandPrince5,
        substeps: core::num::NonZeroUsize::new(4).expect("4"),
    };
    let recording = recorded_run_with(Preset::Ideal, truth_params, 1, 20.0, Some(fine));
    // No noise: unfiltered, the recorded (exact) rates.
    let options = DataOptions {
        cutoff: None,
        measured_rates: true,
        ..DataOptions::default()
    };
    let momentum = DataOptions {
        formulation: Formulation::Momentum,
        ..options
    };
    let id = identify(&recording, &truth_params, &momentum, 1e-3).expect("identify");
    let (worst, worst_mass) = relative_errors(&id, &truth_params);
    let differentiated = identify(&recording, &truth_params, &options, 1e-3).expect("identify");
    let (worst_d, worst_mass_d) = relative_errors(&differentiated, &truth_params);
    eprintln!(
        "noise-free, momentum form: worst relative error {worst:.2e}, masses {worst_mass:.2e}, cond {:.0}; \
         differentiated: worst {worst_d:.2e}, masses {worst_mass_d:.2e}",
        id.estimate.condition
    );
    assert!(worst <= 1e-6, "worst relative error {worst:e}");
    assert!(worst_mass <= 1e-6, "mass combination {worst_mass:e}");
    // The differentiated form's floor (measured 8.5e-4): what the momentum
    // form removes.
    assert!(worst_d > 10.0 * worst, "{worst_d:e} vs {worst:e}");
}

/// Issue 10's closed-loop bar on the ideal plant with a +20 % payload: the
/// proposed controller with the identified model tracks the paper
/// trajectory within 10 % of the one that knows the true model, and better
/// than the one with the nominal model.
#[test]
fn identified_model_tracks_like_the_true_one_under_payload() {
    let plant = pm_sim::scenario::payload_params(1.2).expect("payload");
    let recording = recorded_run(Preset::Ideal, plant, 1, 20.0);
    let options = DataOptions {
        cutoff: None,
        measured_rates: true,
        ..DataOptions::default()
    };
    let id = identify(&recording, &Params::paper(), &options, 1e-3).expect("identify");
    let (identified, _) = id.model(&Params::paper()).expect("valid model");
    let worst_rms = |controller: Params| {
        let mut s = pm_sim::scenario::paper_scenario(
            pm_sim::scenario::ControllerKind::BpNetwork,
            pm_core::control::hybrid::HybridMode::WrenchConsistent,
            Preset::Ideal,
            pm_sim::scenario::GainSet::Default,
            plant,
            1,
        )
        .expect("scenario");
        s.controller.params = controller;
        let r = pm_sim::scenario::run(&s, |_| {}).expect("run");
        r.metrics
            .joint_rms_1_5
            .iter()
            .fold(0.0_f64, |a, b| a.max(*b))
    };
    let (with_id, with_true, with_nominal) = (
        worst_rms(identified),
        worst_rms(plant),
        worst_rms(Params::paper()),
    );
    eprintln!(
        "worst joint RMS [1,5]: identified {with_id:.4e}, true {with_true:.4e}, nominal {with_nominal:.4e}"
    );
    assert!(with_id <= 1.1 * with_true, "{with_id:e} vs {with_true:e}");
    assert!(with_id < with_nominal, "{with_id:e} vs {with_nominal:e}");
}

/// The coverage study at reduced size (10 seeds of 10 s; the full one is
/// `pm-sim identify-coverage --seeds 50 --duration 20`, 98.0 % measured):
/// the 95 % of the true base parameters within ±3σ; the batch-means
/// σ covers the truth far more often than the white-residual σ; and
/// leaving out the equations near slow limbs is what reaches it (without,
/// the Coulomb term of the noisy rates near reversals biases the friction
/// of limb 4 in every seed).
#[test]
fn coverage_study_at_reduced_size() {
    use pm_sim::coverage::{CoverageOptions, coverage};
    let options = CoverageOptions::realistic(10, 10.0);
    let c = coverage(&options).expect("study");
    let white = c
        .runs
        .iter()
        .flat_map(|r| {
            (0..r.estimate.len())
                .map(move |j| (r.estimate[j] - r.truth[j]).abs() <= 3.0 * r.std_dev_white[j])
        })
        .filter(|&x| x)
        .count() as Real
        / (c.runs.len() * c.names.len()) as Real;
    let mut all_rows = options;
    all_rows.data.min_rate = None;
    let without = coverage(&all_rows).expect("study");
    eprintln!(
        "coverage ±3σ over {} runs: {:.3} (white σ {white:.3}; every row {:.3})",
        c.runs.len(),
        c.overall,
        without.overall
    );
    assert_eq!(c.runs.len(), 10);
    assert!(c.overall >= 0.95, "coverage {}", c.overall);
    assert!(c.overall > white + 0.2, "{} vs white {white}", c.overall);
    assert!(
        c.overall > without.overall,
        "{} vs {}",
        c.overall,
        without.overall
    );
}

/// The physically consistent estimate on realistic runs (issue 20; 2 seeds
/// of 10 s, the full comparison is `pm-sim identify-coverage --seeds 50
/// --duration 20 --consistent`): every run's bodies are physical
/// (`consistent::is_physical`: each pseudo-inertia's eigenvalues, friction
/// ≥ 0; the unit tests check the model's independently), and its base
/// parameters are no less
/// accurate than the least squares' beyond the stated factor 1.1 (RMS of
/// `|err|/σ` over runs and base parameters; the bar of the issue is "no
/// worse than the projected estimate").
#[test]
fn consistent_estimate_is_physical_on_realistic_runs() {
    use pm_sim::coverage::{CoverageOptions, consistency_study};
    let options = CoverageOptions::realistic(2, 10.0);
    let (names, runs) = consistency_study(&options).expect("study");
    assert_eq!(runs.len(), 2);
    let rms = |pick: &dyn Fn(&pm_sim::coverage::ConsistencyRun) -> Vec<Real>| {
        let z: Vec<Real> = runs
            .iter()
            .flat_map(|r| r.normalised_errors(&pick(r)))
            .collect();
        (z.iter().map(|v| v * v).sum::<Real>() / z.len() as Real).sqrt()
    };
    let ls = rms(&|r| r.comparison.least_squares.clone());
    let cons = rms(&|r| r.comparison.consistent.clone());
    eprintln!(
        "{} base parameters, RMS |err|/σ: least squares {ls:.3}, consistent {cons:.3}; physical: least squares {:?}, projected {:?}",
        names.len(),
        runs.iter()
            .map(|r| r.comparison.least_squares_physical)
            .collect::<Vec<_>>(),
        runs.iter()
            .map(|r| r.comparison.projected_physical)
            .collect::<Vec<_>>()
    );
    assert!(runs.iter().all(|r| r.comparison.consistent_physical));
    assert!(cons <= 1.1 * ls, "{cons} vs {ls}");
}

/// The other forward kinematics of
/// [`identification_does_not_follow_the_rounding_of_forward_kinematics`]:
/// undamped Gauss–Newton with the normal equations solved by nalgebra's LU
/// where pm-core's solver takes their Cholesky factor, `J_f` from the same
/// LU: the same iterations, poses that differ in the last bits.
fn forward_kinematics_on_lu(
    params: &Params,
    lengths: &JointVector,
    initial: &TaskVector,
    options: &FkOptions,
) -> Result<ForwardKinematics, KinematicsError> {
    let mut limbs = inverse_kinematics(params, initial)?;
    for iteration in 1..=options.max_iterations {
        let j0 = inverse_jacobian(&limbs);
        let residual = limbs.lengths - lengths;
        let factor = (j0.transpose() * j0).lu();
        let step = -factor
            .solve(&(j0.transpose() * residual))
            .ok_or(KinematicsError::SingularJacobian { sigma_min: 0.0 })?;
        if !(step.amax() > options.step_tolerance) {
            let forward_jacobian = factor
                .solve(&j0.transpose())
                .ok_or(KinematicsError::SingularJacobian { sigma_min: 0.0 })?;
            return Ok(ForwardKinematics {
                limbs,
                residual,
                forward_jacobian,
                iterations: iteration,
            });
        }
        limbs = inverse_kinematics(params, &(limbs.pose.task + step))?;
    }
    Err(KinematicsError::NotConverged {
        iterations: options.max_iterations,
        residual: 0.0,
    })
}

/// Issue 38's bar: a change of rounding in forward kinematics does not
/// change what the identification reports. One realistic recording (10 s,
/// the drive sensors' 1 µm lengths and noisy rates, the coverage study's
/// data options) identified with pm-core's forward kinematics and with the
/// one on LU above, whose poses differ from pm-core's in the last bits:
/// the same base-parameter set and names, every determined estimate within
/// 1e-9 relative, every estimate within 1e-7 of its σ, every σ within 1e-6.
#[test]
fn identification_does_not_follow_the_rounding_of_forward_kinematics() {
    use pm_sim::coverage::{CoverageOptions, apply_drive_sensors};
    let options = CoverageOptions::realistic(1, 10.0);
    let plant = Params::paper();
    let mut recording = recorded_run(Preset::Realistic, plant, 1, 10.0);
    let sensors = pm_sim::scenario::plant_preset(Preset::Realistic, plant, 1).sensors;
    apply_drive_sensors(&mut recording, &sensors);
    // The two solvers' poses of the recorded lengths: different, by rounding.
    let fk_options = FkOptions {
        residual_tolerance: 1e-3,
        ..FkOptions::default()
    };
    let (mut differ, mut worst) = (0usize, 0.0_f64);
    let mut guess = TaskVector::new(0.7, 0.0, 0.0);
    for j in &recording.joints {
        let d = JointVector::new(j.d1, j.d2, j.d3, j.d4);
        let a = forward_kinematics(&plant, &d, &guess, &fk_options).expect("fk");
        let b = forward_kinematics_on_lu(&plant, &d, &guess, &fk_options).expect("fk");
        let delta = (a.task() - b.task()).amax();
        differ += usize::from(delta > 0.0);
        worst = worst.max(delta);
        guess = a.task();
    }
    let ours = identify(&recording, &Params::paper(), &options.data, 1e-3).expect("identify");
    let reference = identify_with(
        &recording,
        &Params::paper(),
        &options.data,
        1e-3,
        forward_kinematics_on_lu,
    )
    .expect("identify");
    let names = |id: &Identification| -> Vec<String> {
        (0..id.base.rank).map(|j| id.base.describe(j)).collect()
    };
    let (a, b) = (&ours.estimate, &reference.estimate);
    let relative = |x: &[Real], y: &[Real], keep: &dyn Fn(usize) -> bool| {
        (0..x.len())
            .filter(|&j| keep(j))
            .map(|j| (x[j] - y[j]).abs() / y[j].abs())
            .fold(0.0_f64, Real::max)
    };
    // Relative to itself for every base parameter determined to better
    // than a third of its value (|β| > 3σ); one near zero (|β| < σ) is
    // compared with its σ instead: the rates and accelerations
    // differentiate the poses twice (h⁻² = 1e6), so 1e-15 in a pose is
    // 1e-9 in an acceleration, and relative to a value smaller than its σ
    // that says nothing about the identification.
    let determined = |j: usize| b.values[j].abs() > 3.0 * b.std_dev[j];
    let values = relative(&a.values, &b.values, &determined);
    let per_sigma = (0..a.values.len())
        .map(|j| (a.values[j] - b.values[j]).abs() / b.std_dev[j])
        .fold(0.0_f64, Real::max);
    let sigmas = relative(&a.std_dev, &b.std_dev, &|_| true);
    let count = (0..a.values.len()).filter(|&j| determined(j)).count();
    eprintln!(
        "poses differ at {differ} of {} samples (by ≤ {worst:.1e}); the {count} determined estimates \
         within {values:.1e} relative, every estimate within {per_sigma:.1e} σ, σ within {sigmas:.1e} relative",
        recording.joints.len()
    );
    assert!(differ > 0 && worst < 1e-13, "{differ} poses, {worst:e}");
    assert_eq!(ours.base, reference.base);
    assert_eq!(names(&ours), names(&reference));
    assert!(count >= 10, "{count} determined base parameters");
    assert!(values <= 1e-9, "estimates differ by {values:e}");
    assert!(per_sigma <= 1e-7, "estimates differ by {per_sigma:e} σ");
    assert!(sigmas <= 1e-6, "σ differ by {sigmas:e}");
}
