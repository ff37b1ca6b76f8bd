//! Excitation trajectories for dynamic identification (issue 10): a finite
//! Fourier series in z, α, β,
//! `X(t) = X_0 + Σ_{k=1..H} a_k sin(k ω t) + b_k cos(k ω t)`, `ω = 2π/T`,
//! with exact derivatives, chosen among seeded random candidates for the
//! smallest condition number of the structured base regressor
//! ([`crate::identification`]) on the trajectory, inside the stroke (with a
//! margin) and the drives' force limit.

use crate::identification::{
    BaseParameters, MotionSample, stack, structured_map, structured_names,
};
use crate::lead_in::Entry;
use crate::record::RunRecorder;
use crate::recording::{FileSummary, RecorderOptions, RecordingError};
use crate::scenario::{
    ControllerKind, GainSet, Preset, RunResult, Scenario, SimError, paper_scenario,
    run_with_reference,
};
use pm_core::control::hybrid::HybridMode;
use pm_core::distribution::minimum_norm;
use pm_core::dynamics::{Model, Wrench, body_jacobians, task_force};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::trajectory::Reference;
use pm_core::{JointVector, Params, Real, TaskVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Harmonics of the series.
pub const HARMONICS: usize = 5;

/// A Fourier-series excitation (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excitation {
    /// Base period `T` (s).
    pub period: Real,
    /// Centre `X_0`.
    pub centre: TaskVector,
    /// Sine coefficients `a_k`, k = 1..H.
    pub sine: [TaskVector; HARMONICS],
    /// Cosine coefficients `b_k`.
    pub cosine: [TaskVector; HARMONICS],
}

impl Excitation {
    /// `(X, Ẋ, Ẍ)` at time `t`.
    #[must_use]
    pub fn reference(&self, t: Real) -> Reference {
        let w = 2.0 * core::f64::consts::PI / self.period;
        let mut r = Reference::hold(self.centre);
        for k in 0..HARMONICS {
            let kw = (k + 1) as Real * w;
            let (s, c) = libm::sincos(kw * t);
            let (a, b) = (self.sine[k], self.cosine[k]);
            r.position += a * s + b * c;
            r.velocity += (a * c - b * s) * kw;
            r.acceleration -= (a * s + b * c) * (kw * kw);
        }
        r
    }

    /// A seeded random candidate: period 5 s (0.2–1 Hz), amplitudes per
    /// harmonic `A/k` with A = 12 mm in z and 0.2 rad in α and β.
    #[must_use]
    pub fn random(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let amplitude = TaskVector::new(0.012, 0.2, 0.2);
        let mut coefficient = |k: usize| {
            TaskVector::from_fn(|i, _| amplitude[i] / (k + 1) as Real * rng.random_range(-1.0..1.0))
        };
        let sine = core::array::from_fn(&mut coefficient);
        let cosine = core::array::from_fn(&mut coefficient);
        Self {
            period: 5.0,
            centre: TaskVector::new(0.7, 0.0, 0.0),
            sine,
            cosine,
        }
    }

    /// Samples of one period, every `T/points`, with the minimum-norm drive
    /// forces of `params`' exact model; `None` if a pose is invalid, a
    /// length is within `margin` (m) of the stroke or a force beyond
    /// `force_limit` (N).
    #[must_use]
    pub fn feasible_samples(
        &self,
        params: &Params,
        points: usize,
        margin: Real,
        force_limit: Real,
    ) -> Option<Vec<MotionSample>> {
        let v = params.values();
        let mut out = Vec::with_capacity(points);
        for k in 0..points {
            let t = self.period * k as Real / points as Real;
            let r = self.reference(t);
            let limbs = inverse_kinematics(params, &r.position).ok()?;
            if limbs
                .lengths
                .iter()
                .any(|d| *d < v.stroke_min + margin || *d > v.stroke_max - margin)
            {
                return None;
            }
            let bj = body_jacobians(params, &limbs, Model::Exact);
            let f = task_force(&bj, &r.velocity, &r.acceleration, &Wrench::zero()).ok()?;
            let tau: JointVector = minimum_norm(&bj.inverse_jacobian, &f).ok()?;
            if tau.amax() > force_limit {
                return None;
            }
            out.push(MotionSample {
                t,
                task: r.position,
                rate: r.velocity,
                acceleration: r.acceleration,
                forces: tau,
            });
        }
        Some(out)
    }

    /// Condition number of the column-scaled structured base regressor over
    /// one period (200 samples); `None` if infeasible (as
    /// [`Self::feasible_samples`] with a 30 mm margin and 1600 N, 80 % of
    /// the drives' limit).
    #[must_use]
    pub fn condition(&self, params: &Params, base: &BaseParameters) -> Option<Real> {
        let samples = self.feasible_samples(params, 200, 0.03, 1600.0)?;
        let (w, _) = stack(params, &samples, 1e-3, Some(&structured_map())).ok()?;
        let w1 = base.base_columns(&w);
        let scaled = faer::Mat::<Real>::from_fn(w1.nrows(), w1.ncols(), |i, j| {
            w1[(i, j)] / w1.col(j).norm_l2().max(Real::MIN_POSITIVE)
        });
        let s = scaled.singular_values().ok()?;
        match (s.first(), s.last()) {
            (Some(&hi), Some(&lo)) if lo > 0.0 => Some(hi / lo),
            _ => None,
        }
    }
}

/// The best-conditioned feasible excitation among `candidates` seeded
/// random ones (seeds `seed..seed + candidates`), with its condition number;
/// `None` if none is feasible.
#[must_use]
pub fn design(params: &Params, seed: u64, candidates: u64) -> Option<(Excitation, Real)> {
    let base =
        BaseParameters::analyse(params, Some(&structured_map()), structured_names(), 1e-3).ok()?;
    (seed..seed + candidates)
        .filter_map(|s| {
            let e = Excitation::random(s);
            e.condition(params, &base).map(|c| (e, c))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// The identification run: controller `kind` (the proposed controller,
/// `ControllerKind::BpNetwork`, for identification; the adaptive law to
/// watch its estimates converge) with default gains, `WrenchConsistent`,
/// no compensation, on `preset` with plant parameters `plant`, tracking
/// `excitation` for `duration` s; run it with
/// [`crate::scenario::run_with_reference`] and `excitation.reference`.
///
/// Without compensation because the identification is what gives the
/// controller its friction table, and because a disturbance observer feeds
/// the rate sensors' noise back into the commands: the forces then
/// correlate with the measurement errors, the classic bias of closed-loop
/// identification (the ±3σ coverage of `coverage_study_at_reduced_size`
/// falls from 96 % to 83 % with the realistic preset's default controller).
///
/// With the paper's entry ([`Entry::Paper`]): at rest at the excitation's
/// first point at `t = 0`, no lead-in; identification trims the start
/// transient anyway, and its coverage figures were established so (with
/// the lead-in the coverage study's reduced run gives 94 % against its
/// 95 % bar, a change of data, not of method).
///
/// # Errors
/// As [`paper_scenario`].
pub fn excitation_scenario(
    kind: ControllerKind,
    preset: Preset,
    plant: Params,
    seed: u64,
    duration: Real,
) -> Result<Scenario, SimError> {
    let mut s = paper_scenario(
        kind,
        HybridMode::WrenchConsistent,
        preset,
        GainSet::Default,
        plant,
        seed,
    )?;
    s.duration = duration;
    s.entry = Entry::Paper;
    s.controller = crate::scenario::configure_compensation(
        s.controller,
        preset.drive_model(),
        None,
        crate::scenario::Compensations::NONE,
    );
    Ok(s)
}

/// Why [`record_excitation`] failed.
#[derive(Debug, thiserror::Error)]
pub enum ExcitationRunError {
    /// The MCAP file could not be written.
    #[error("recording: {0}")]
    Recording(#[from] RecordingError),
    /// The simulation could not run.
    #[error("{0}")]
    Run(#[from] SimError),
}

/// Runs `excitation` on `scenario` (an [`excitation_scenario`]), recorded
/// to the MCAP file `path`: the run's result (with its stop, if any) and
/// the file's summary. The one way pm-sim's `excite`, the coverage study,
/// the tests and the bench make an identification recording.
///
/// # Errors
/// [`ExcitationRunError`] if the file cannot be written or the run cannot start.
pub fn record_excitation(
    excitation: &Excitation,
    scenario: &Scenario,
    path: &std::path::Path,
    options: &RecorderOptions,
) -> Result<(RunResult, FileSummary), ExcitationRunError> {
    let mut recorder = RunRecorder::create_with_options(path, scenario, options)?;
    let result = run_with_reference(
        scenario,
        |t| excitation.reference(t),
        |s| recorder.record(s),
    )?;
    let summary = recorder.finish(&result.metrics)?;
    Ok((result, summary))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_central_differences() {
        let e = Excitation::random(3);
        let h = 1e-5;
        for k in 0..40 {
            let t = k as Real * 0.13;
            let (r, p, m) = (e.reference(t), e.reference(t + h), e.reference(t - h));
            assert!(((p.position - m.position) / (2.0 * h) - r.velocity).amax() < 1e-8);
            assert!(((p.velocity - m.velocity) / (2.0 * h) - r.acceleration).amax() < 1e-7);
        }
    }

    #[test]
    fn design_picks_the_best_feasible_candidate() {
        let params = Params::paper();
        let (best, cond) = design(&params, 1, 8).expect("a feasible candidate");
        let base =
            BaseParameters::analyse(&params, Some(&structured_map()), structured_names(), 1e-3)
                .expect("base");
        for s in 1..9 {
            if let Some(c) = Excitation::random(s).condition(&params, &base) {
                assert!(cond <= c);
            }
        }
        assert!(best.feasible_samples(&params, 200, 0.03, 1600.0).is_some());
        assert!(cond.is_finite() && cond > 1.0);
    }
}
