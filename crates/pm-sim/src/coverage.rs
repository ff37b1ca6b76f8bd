//! Coverage of identification's standard deviations (issue 10): over seeded
//! excitation runs on a preset, the fraction of runs in which every true
//! base parameter lies within `±k σ` of its estimate.
//!
//! Each run is the designed excitation ([`crate::excitation::design`]) on
//! the preset with the seed's sensor noise, recorded to a real MCAP file,
//! read back and identified ([`crate::identification::identify`]). pm-sim
//! records the true lengths and rates; with [`CoverageOptions::sensors`]
//! the `/joints` lengths and rates are replaced by what the preset's drive
//! sensors deliver ([`apply_drive_sensors`]: the encoder's quantisation and
//! the rate noise), as a recording of a real machine would hold them.
//!
//! Every run is identified on one base-parameter set, the nominal model's
//! ([`study_base`]: structural, chosen from the model alone, not from a
//! recording), and the per-parameter figures are over that set: a run
//! whose identification reports another set is an error
//! ([`CoverageError::BaseSet`]), not a row of mixed combinations.

use crate::excitation::{Excitation, design, excitation_scenario, record_excitation};
use crate::identification::consistent::{Comparison, compare};
use crate::identification::{
    BaseParameters, DataOptions, Identification, IdentificationError, LimbFrictions, identify,
    structured_map, structured_names, structured_parameters,
};
use crate::plant::SensorConfig;
use crate::recording::{RecorderOptions, Recording};
use crate::scenario::{ControllerKind, Preset, plant_preset};
use pm_core::friction::LimbFriction;
use pm_core::{Params, Real};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

/// What a coverage study runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoverageOptions {
    /// Plant preset.
    pub preset: Preset,
    /// Plant platform mass and inertia as a multiple of the paper's.
    pub payload: Real,
    /// Seeds `first_seed..first_seed + seeds`.
    pub first_seed: u64,
    /// Number of runs.
    pub seeds: u64,
    /// Simulated time per run (s).
    pub duration: Real,
    /// Replace the recorded lengths and rates by the drive sensors'
    /// ([`apply_drive_sensors`]).
    pub sensors: bool,
    /// How the recordings are turned into samples.
    pub data: DataOptions,
    /// Coulomb smoothing velocity of the friction model (m/s).
    pub smoothing_velocity: Real,
    /// Width of the interval in σ (3 for the bar).
    pub sigmas: Real,
}

impl CoverageOptions {
    /// The study: `seeds` runs of `duration` s on the realistic
    /// preset with its drive sensors, the data options matched to it
    /// (one-sample delay, 2 ms drive lag, lengths filtered at 100 Hz for
    /// the differentiation, the equations at 10 Hz (parallel filtering),
    /// every sample, the equations within one filter length of a limb
    /// slower than 10 mm/s left out (the Coulomb term's errors in
    /// variables)), ±3σ.
    #[must_use]
    pub fn realistic(seeds: u64, duration: Real) -> Self {
        Self {
            preset: Preset::Realistic,
            payload: 1.0,
            first_seed: 1,
            seeds,
            duration,
            sensors: true,
            data: DataOptions {
                cutoff: Some(100.0),
                delay: 1,
                drive_time_constant: 2e-3,
                decimation: 1,
                parallel_cutoff: Some(10.0),
                min_rate: Some(0.01),
                ..DataOptions::default()
            },
            smoothing_velocity: 1e-3,
            sigmas: 3.0,
        }
    }
}

/// Why a coverage study failed.
#[derive(Debug, thiserror::Error)]
pub enum CoverageError {
    /// No feasible excitation, or the scenario could not be built or run.
    #[error("run with seed {seed}: {what}")]
    Run {
        /// Seed of the run.
        seed: u64,
        /// What failed.
        what: String,
    },
    /// Identification failed.
    #[error("identification of seed {seed}: {source}")]
    Identification {
        /// Seed of the run.
        seed: u64,
        /// The error.
        source: IdentificationError,
    },
    /// An option is out of range.
    #[error("option `{0}` is out of range")]
    Option(&'static str),
    /// A run was identified on another base-parameter set than the study's.
    #[error("run with seed {seed}: identified on another base-parameter set than the study's")]
    BaseSet {
        /// Seed of the run.
        seed: u64,
    },
}

/// The base-parameter set of a study: the structured parameterisation's on
/// the nominal model ([`BaseParameters::analyse`], what [`identify`] uses),
/// the same for every run.
///
/// # Errors
/// [`CoverageError::Identification`] (seed `options.first_seed`) if the
/// analysis fails.
pub fn study_base(options: &CoverageOptions) -> Result<BaseParameters, CoverageError> {
    BaseParameters::analyse(
        &Params::paper(),
        Some(&structured_map()),
        structured_names(),
        options.smoothing_velocity,
    )
    .map_err(|source| CoverageError::Identification {
        seed: options.first_seed,
        source,
    })
}

/// `Ok` if `id` was identified on `base`'s set.
fn check_base(id: &Identification, base: &BaseParameters, seed: u64) -> Result<(), CoverageError> {
    if id.base.independent == base.independent && id.base.dependent == base.dependent {
        Ok(())
    } else {
        Err(CoverageError::BaseSet { seed })
    }
}

/// One run's estimate against the truth.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedOutcome {
    /// Seed.
    pub seed: u64,
    /// Estimated base parameters.
    pub estimate: Vec<Real>,
    /// Their reported standard deviations.
    pub std_dev: Vec<Real>,
    /// The white-residual ones ([`crate::identification::Estimate::std_dev_white`]).
    pub std_dev_white: Vec<Real>,
    /// The plant's true base parameters.
    pub truth: Vec<Real>,
}

impl SeedOutcome {
    /// `|est − true| / σ` per base parameter.
    #[must_use]
    pub fn normalised_errors(&self) -> Vec<Real> {
        self.estimate
            .iter()
            .zip(&self.truth)
            .zip(&self.std_dev)
            .map(|((e, t), s)| (e - t).abs() / s.max(Real::MIN_POSITIVE))
            .collect()
    }
}

/// The result of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// Each base parameter of the study's set ([`study_base`]) as a
    /// combination ([`BaseParameters::describe`]).
    pub names: Vec<String>,
    /// Per base parameter, the fraction of runs with `|est − true| ≤ kσ`.
    pub per_parameter: Vec<Real>,
    /// The fraction over all runs and base parameters.
    pub overall: Real,
    /// Every run.
    pub runs: Vec<SeedOutcome>,
}

/// Replaces `recording`'s `/joints` lengths and rates by what `sensors`
/// deliver: lengths quantised to the encoder resolution, rates with seeded
/// Gaussian noise (the model of [`crate::plant::Plant::measure`]; the
/// errors `e_i` are kept).
pub fn apply_drive_sensors(recording: &mut Recording, sensors: &SensorConfig) {
    let q = sensors.encoder_resolution;
    let quantise = |d: Real| if q > 0.0 { (d / q).round() * q } else { d };
    let mut rng = ChaCha8Rng::seed_from_u64(sensors.seed ^ 0x5e45_0125);
    let mut noise = || {
        let n: Real = StandardNormal.sample(&mut rng);
        n * sensors.rate_noise
    };
    for j in &mut recording.joints {
        (j.d1, j.d2, j.d3, j.d4) = (
            quantise(j.d1),
            quantise(j.d2),
            quantise(j.d3),
            quantise(j.d4),
        );
        j.v1 += noise();
        j.v2 += noise();
        j.v3 += noise();
        j.v4 += noise();
    }
}

/// One run of a study: record, read back, identify, and the truth.
///
/// # Errors
/// [`CoverageError`] naming the seed.
pub fn run_seed(
    excitation: &Excitation,
    options: &CoverageOptions,
    seed: u64,
) -> Result<(Identification, Vec<Real>), CoverageError> {
    let fail = |what: String| CoverageError::Run { seed, what };
    let plant =
        crate::scenario::payload_params(options.payload).map_err(|e| fail(e.to_string()))?;
    let scenario = excitation_scenario(
        ControllerKind::BpNetwork,
        options.preset,
        plant,
        seed,
        options.duration,
    )
    .map_err(|e| fail(e.to_string()))?;
    let path = std::env::temp_dir().join(format!(
        "pm-coverage-{}-{seed}-{}.mcap",
        std::process::id(),
        options.first_seed
    ));
    let run = record_excitation(excitation, &scenario, &path, &RecorderOptions::default());
    let read = run.map_err(|e| e.to_string()).and_then(|(result, _)| {
        Recording::read(&path)
            .map(|r| (result, r))
            .map_err(|e| e.to_string())
    });
    // The file is scratch; a failure to remove it loses nothing.
    let _ = std::fs::remove_file(&path);
    let (result, mut recording) = read.map_err(fail)?;
    if let Some(stop) = result.stopped {
        return Err(fail(stop.to_string()));
    }
    let config = plant_preset(options.preset, plant, seed);
    if options.sensors {
        apply_drive_sensors(&mut recording, &config.sensors);
    }
    let id = identify(
        &recording,
        &Params::paper(),
        &options.data,
        options.smoothing_velocity,
    )
    .map_err(|source| CoverageError::Identification { seed, source })?;
    let friction: LimbFrictions = [LimbFriction {
        viscous: config.friction.viscous,
        coulomb: config.friction.coulomb,
        offset: 0.0,
    }; pm_core::LIMBS];
    let truth = id
        .base
        .base_values(&structured_parameters(&plant, &friction));
    Ok((id, truth))
}

/// The study (module docs), runs in parallel.
///
/// # Errors
/// [`CoverageError::Option`] for no seeds or a non-positive width;
/// [`CoverageError::Run`] if no excitation is feasible or a run fails;
/// [`CoverageError::BaseSet`] if a run was identified on another set than
/// [`study_base`]; the first failing run's error otherwise.
pub fn coverage(options: &CoverageOptions) -> Result<Coverage, CoverageError> {
    if options.seeds == 0 {
        return Err(CoverageError::Option("seeds"));
    }
    if !(options.sigmas.is_finite() && options.sigmas > 0.0) {
        return Err(CoverageError::Option("sigmas"));
    }
    let (excitation, _) = design(&Params::paper(), 1, 8).ok_or_else(|| CoverageError::Run {
        seed: options.first_seed,
        what: "no feasible excitation".into(),
    })?;
    let base = study_base(options)?;
    let seeds: Vec<u64> = (options.first_seed..options.first_seed + options.seeds).collect();
    let results: Vec<_> = seeds
        .par_iter()
        .map(|&seed| {
            let (id, truth) = run_seed(&excitation, options, seed)?;
            check_base(&id, &base, seed)?;
            Ok((seed, (id, truth)))
        })
        .collect::<Result<_, CoverageError>>()?;
    let names = (0..base.rank).map(|j| base.describe(j)).collect::<Vec<_>>();
    let runs: Vec<SeedOutcome> = results
        .into_iter()
        .map(|(seed, (id, truth))| SeedOutcome {
            seed,
            estimate: id.estimate.values,
            std_dev: id.estimate.std_dev,
            std_dev_white: id.estimate.std_dev_white,
            truth,
        })
        .collect();
    let mut inside = vec![0usize; names.len()];
    for r in &runs {
        for (j, z) in r.normalised_errors().iter().enumerate() {
            if *z <= options.sigmas {
                inside[j] += 1;
            }
        }
    }
    let n = runs.len() as Real;
    let per_parameter: Vec<Real> = inside.iter().map(|&c| c as Real / n).collect();
    let overall = inside.iter().sum::<usize>() as Real / (n * names.len() as Real);
    Ok(Coverage {
        names,
        per_parameter,
        overall,
        runs,
    })
}

/// One run of [`consistency_study`]: the truth, the least squares' σ and
/// the three estimates.
#[derive(Debug, Clone, PartialEq)]
pub struct ConsistencyRun {
    /// Seed.
    pub seed: u64,
    /// The plant's true base parameters.
    pub truth: Vec<Real>,
    /// The least squares' reported standard deviations.
    pub std_dev: Vec<Real>,
    /// Least squares, projected and consistent estimates
    /// ([`crate::identification::consistent::compare`]).
    pub comparison: Comparison,
}

impl ConsistencyRun {
    /// `|est − true| / σ` per base parameter of one of the estimates.
    #[must_use]
    pub fn normalised_errors(&self, estimate: &[Real]) -> Vec<Real> {
        estimate
            .iter()
            .zip(&self.truth)
            .zip(&self.std_dev)
            .map(|((e, t), s)| (e - t).abs() / s.max(Real::MIN_POSITIVE))
            .collect()
    }
}

/// The coverage study's runs (same excitation, seeds and data options as
/// [`coverage`]) with each identification compared three ways: least
/// squares, its projected params-file model and the physically consistent
/// estimate (issue 20). Returns the base parameters' names and the runs.
///
/// The names are those of the study's base-parameter set ([`study_base`]).
///
/// # Errors
/// As [`coverage`]; [`CoverageError::Identification`] also if the
/// comparison fails.
pub fn consistency_study(
    options: &CoverageOptions,
) -> Result<(Vec<String>, Vec<ConsistencyRun>), CoverageError> {
    if options.seeds == 0 {
        return Err(CoverageError::Option("seeds"));
    }
    let (excitation, _) = design(&Params::paper(), 1, 8).ok_or_else(|| CoverageError::Run {
        seed: options.first_seed,
        what: "no feasible excitation".into(),
    })?;
    let base = study_base(options)?;
    let seeds: Vec<u64> = (options.first_seed..options.first_seed + options.seeds).collect();
    let runs: Vec<ConsistencyRun> = seeds
        .par_iter()
        .map(|&seed| {
            let (id, truth) = run_seed(&excitation, options, seed)?;
            check_base(&id, &base, seed)?;
            let comparison = compare(&id, &Params::paper())
                .map_err(|source| CoverageError::Identification { seed, source })?;
            Ok(ConsistencyRun {
                seed,
                truth,
                std_dev: id.estimate.std_dev,
                comparison,
            })
        })
        .collect::<Result<_, CoverageError>>()?;
    let names = (0..base.rank).map(|j| base.describe(j)).collect();
    Ok((names, runs))
}
