//! Run metrics (the `--metrics-json` file). SI units; arrays over limbs are
//! indexed by limb 1–4, arrays over task coordinates by (z, α, β). Windows
//! are named after the paper's 5 s run: `0_5` is the whole run `[0, T]`,
//! `1_5` is `[1 s, T]` (after the start-up transient).

use crate::scenario::{Sample, Scenario};
use serde::{Deserialize, Serialize};

/// Joint error band for [`Metrics::settling_time`] (m).
pub const SETTLING_BAND: f64 = 1e-5;
/// Largest joint error over the last second for a run to count as stable
/// (m): bounded well inside the stroke. A run that diverges leaves it (or
/// faults, or leaves the stroke) within the 5 s; a friction-limited run with
/// millimetre errors is poor tracking, not instability.
pub const STABLE_BAND: f64 = 5e-3;

/// The metrics of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Controller name (`bpnn`, `pid`).
    pub controller: String,
    /// Hybrid mode (`wrench-consistent`, `paper-selection`).
    pub mode: String,
    /// Plant preset (`ideal`, `realistic`).
    pub preset: String,
    /// Simulated time (s); shorter than requested if the run stopped.
    pub duration: f64,
    /// Samples simulated.
    pub samples: usize,
    /// RMS joint error `d − d_d` over the whole run (m).
    pub joint_rms_0_5: [f64; 4],
    /// RMS joint error over `[1 s, T]` (m).
    pub joint_rms_1_5: [f64; 4],
    /// Largest |joint error| over `[1 s, T]` (m).
    pub joint_max_1_5: [f64; 4],
    /// RMS of `Γ − τ_d` over `[1 s, T]` (N); limbs 1–3 are the position-
    /// controlled ones, limb 4's entry is its force-law correction.
    pub force_err_rms_1_5: [f64; 4],
    /// Largest |Γ| over the run (N).
    pub peak_force: [f64; 4],
    /// RMS of Γ over `[1 s, T]` (N).
    pub force_rms_1_5: [f64; 4],
    /// RMS internal preload of `τ_d` (its component along the null space,
    /// N) over `[1 s, T]`.
    pub preload_rms_1_5: f64,
    /// RMS task error over `[1 s, T]` (m, rad, rad).
    pub task_rms_1_5: [f64; 3],
    /// Samples at which any limb's command was saturated.
    pub saturated_samples: usize,
    /// Samples at which the bounded distribution was infeasible (minimum
    /// norm used instead).
    pub distribution_infeasible_samples: usize,
    /// First time after which every joint error stays within
    /// [`SETTLING_BAND`] (s); `None` if it never does.
    pub settling_time: Option<f64>,
    /// The run completed and its joint errors over the last second stayed
    /// within [`STABLE_BAND`].
    pub stable: bool,
}

fn rms<const N: usize>(rows: impl Iterator<Item = [f64; N]>) -> [f64; N] {
    let (mut sum, mut n) = ([0.0; N], 0usize);
    for r in rows {
        for i in 0..N {
            sum[i] += r[i] * r[i];
        }
        n += 1;
    }
    if n == 0 {
        return [f64::NAN; N];
    }
    sum.map(|s| (s / n as f64).sqrt())
}

fn max_abs<const N: usize>(rows: impl Iterator<Item = [f64; N]>) -> [f64; N] {
    let mut m = [0.0_f64; N];
    for r in rows {
        for i in 0..N {
            m[i] = m[i].max(r[i].abs());
        }
    }
    m
}

fn joint_error(s: &Sample) -> [f64; 4] {
    (s.lengths - s.lengths_d).into()
}

/// Metrics of `samples` (module docs); `completed` says whether the run
/// reached its end.
#[must_use]
pub fn compute_metrics(samples: &[Sample], scenario: &Scenario, completed: bool) -> Metrics {
    let ts = scenario.controller.sample_time;
    let after = |t0: f64| samples.iter().filter(move |s| s.t >= t0 - 1e-12);
    let end = samples.last().map_or(0.0, |s| s.t + ts);
    let settling_time = {
        let last_outside = samples
            .iter()
            .rposition(|s| joint_error(s).iter().any(|e| !(e.abs() <= SETTLING_BAND)));
        match last_outside {
            None => samples.first().map(|s| s.t),
            Some(i) if i + 1 < samples.len() => Some(samples[i + 1].t),
            Some(_) => None,
        }
    };
    let last_second = max_abs(after(end - 1.0).map(joint_error));
    let finite = samples
        .iter()
        .all(|s| joint_error(s).iter().all(|e| e.is_finite()));
    Metrics {
        controller: scenario.labels.controller.into(),
        mode: scenario.labels.mode.into(),
        preset: scenario.labels.preset.into(),
        duration: end,
        samples: samples.len(),
        joint_rms_0_5: rms(samples.iter().map(joint_error)),
        joint_rms_1_5: rms(after(1.0).map(joint_error)),
        joint_max_1_5: max_abs(after(1.0).map(joint_error)),
        force_err_rms_1_5: rms(after(1.0).map(|s| (s.command - s.desired_forces).into())),
        peak_force: max_abs(samples.iter().map(|s| s.command.into())),
        force_rms_1_5: rms(after(1.0).map(|s| s.command.into())),
        preload_rms_1_5: rms(after(1.0).map(|s| [s.status.preload]))[0],
        task_rms_1_5: rms(after(1.0).map(|s| (s.reference.position - s.task).into())),
        saturated_samples: samples
            .iter()
            .filter(|s| s.status.saturated.iter().any(|x| *x))
            .count(),
        distribution_infeasible_samples: samples
            .iter()
            .filter(|s| s.status.distribution_infeasible)
            .count(),
        settling_time,
        stable: completed && finite && last_second.iter().all(|e| *e <= STABLE_BAND),
    }
}

/// The metrics as the table the CLIs print (`pm-sim paper`, `pm-daemon`).
impl core::fmt::Display for Metrics {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let m = self;
        let row =
            |f: &mut core::fmt::Formatter<'_>, label: &str, v: &[f64; 4]| -> core::fmt::Result {
                write!(f, "{label:<23}")?;
                for x in v {
                    write!(f, " {x:10.3e}")?;
                }
                writeln!(f)
            };
        writeln!(
            f,
            "controller {} | mode {} | preset {} | {:.3} s, {} samples",
            m.controller, m.mode, m.preset, m.duration, m.samples
        )?;
        writeln!(
            f,
            "                           limb 1     limb 2     limb 3     limb 4"
        )?;
        row(f, "joint RMS [0,T] (m)", &m.joint_rms_0_5)?;
        row(f, "joint RMS [1,T] (m)", &m.joint_rms_1_5)?;
        row(f, "joint max [1,T] (m)", &m.joint_max_1_5)?;
        row(f, "force err RMS [1,T] (N)", &m.force_err_rms_1_5)?;
        row(f, "peak |Γ| (N)", &m.peak_force)?;
        row(f, "RMS |Γ| [1,T] (N)", &m.force_rms_1_5)?;
        writeln!(
            f,
            "RMS internal preload of τ_d [1,T]: {:.3} N | samples with an infeasible distribution: {}",
            m.preload_rms_1_5, m.distribution_infeasible_samples
        )?;
        writeln!(
            f,
            "task RMS [1,T]: z {:.3e} m, alpha {:.3e} rad, beta {:.3e} rad",
            m.task_rms_1_5[0], m.task_rms_1_5[1], m.task_rms_1_5[2]
        )?;
        writeln!(
            f,
            "settling (10 µm): {} | saturated samples: {} | stable: {}",
            m.settling_time
                .map_or("never".into(), |t| format!("{t:.3} s")),
            m.saturated_samples,
            m.stable
        )
    }
}
