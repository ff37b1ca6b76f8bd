//! Run metrics (the `--metrics-json` file). SI units, in the JSON as
//! everywhere (m, rad, N, s; the printed tables show the tool-tip figures
//! in µm and µrad); arrays over limbs are indexed by limb 1–4, arrays over
//! task coordinates by (z, α, β). Windows are named after the paper's 5 s
//! run: `0_5` is the whole run `[0, T]`, `1_5` is `[1 s, T]` (after the
//! start-up transient).
//!
//! Windows are on the reference's clock: a lead-in from rest before
//! `t = 0` ([`crate::lead_in`]; its samples carry `t < 0`) is in no window
//! and does not count towards the settling time, and the last second is
//! that of `[0, T]`; it counts towards the totals of the run: `samples`,
//! `peak_force`, `saturated_samples`, `distribution_infeasible_samples`
//! and the finiteness that `stable` asks for. `duration` is `T`, where the
//! run ended on that clock.
//!
//! The tool-tip figures (SPEC §7) compare the true pose with the reference
//! at the tip of the scenario's tool ([`pm_core::tool::tool_tracking`]).
//! A machine-tool test (circle, cone: [`crate::machine_test`]) adds a
//! [`ContourReport`] over its whole revolutions after the ramp.

use crate::scenario::{Sample, Scenario};
use pm_core::tool::{Tool, tool_tracking};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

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
    /// The end `T` of the run on the reference's clock (s), a lead-in
    /// before 0 not counted; shorter than requested if the run stopped.
    pub duration: f64,
    /// Samples simulated, a lead-in's included.
    pub samples: usize,
    /// RMS joint error `d − d_d` over the whole run (m).
    pub joint_rms_0_5: [f64; 4],
    /// RMS joint error over `[1 s, T]` (m).
    pub joint_rms_1_5: [f64; 4],
    /// Largest |joint error| over `[1 s, T]` (m).
    pub joint_max_1_5: [f64; 4],
    /// RMS joint error over `[3 s, T]` (m): after an adaptation's
    /// transient. `None` (`null` in JSON) for a run that does not reach
    /// 3 s.
    pub joint_rms_3_5: Option<[f64; 4]>,
    /// RMS joint error over the last second `[T − 1 s, T]` (m).
    pub joint_rms_last_second: [f64; 4],
    /// RMS of `Γ − τ_d` over `[1 s, T]` (N); limbs 1–3 are the position-
    /// controlled ones, limb 4's entry is its force-law correction.
    pub force_err_rms_1_5: [f64; 4],
    /// Largest |Γ| over the run, a lead-in's included (N).
    pub peak_force: [f64; 4],
    /// RMS of Γ over `[1 s, T]` (N).
    pub force_rms_1_5: [f64; 4],
    /// RMS internal preload of `τ_d` (its component along the null space,
    /// N) over `[1 s, T]`.
    pub preload_rms_1_5: f64,
    /// RMS task error over `[1 s, T]` (m, rad, rad).
    pub task_rms_1_5: [f64; 3],
    /// Length `L` of the tool the tool-tip figures are of (m, SPEC §7).
    pub tool_length: f64,
    /// RMS tool-tip error `|t(X) − t(X_d)|` over `[1 s, T]` (m, SPEC §7).
    pub tcp_rms_1_5: f64,
    /// Largest tool-tip error over `[1 s, T]` (m).
    pub tcp_max_1_5: f64,
    /// RMS tool-axis error, the angle between `R e_z` and `R_d e_z`, over
    /// `[1 s, T]` (rad, SPEC §7).
    pub tool_axis_rms_1_5: f64,
    /// Largest tool-axis error over `[1 s, T]` (rad).
    pub tool_axis_max_1_5: f64,
    /// Samples at which any limb's command was saturated (a lead-in's
    /// included).
    pub saturated_samples: usize,
    /// Samples at which the bounded distribution was infeasible (minimum
    /// norm used instead).
    pub distribution_infeasible_samples: usize,
    /// First time `t ≥ 0` after which every joint error stays within
    /// [`SETTLING_BAND`] (s); `None` if it never does.
    pub settling_time: Option<f64>,
    /// The run completed and its joint errors over the last second stayed
    /// within [`STABLE_BAND`].
    pub stable: bool,
    /// A machine-tool test's contour report (absent for other runs, and
    /// from the JSON then).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contour: Option<ContourReport>,
}

/// One sample of a machine-tool test against the reference tip path
/// (SPEC §7; [`crate::machine_test::ContourPath::point`] makes it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContourPoint {
    /// Time (s).
    pub t: f64,
    /// The reference's phase `φ_d(t)` on the path (rad).
    pub phase_d: f64,
    /// Phase `φ` of the path point nearest the actual tip (rad).
    pub phase: f64,
    /// Contour error: distance from the actual tip to that point (m).
    pub contour: f64,
    /// The contour error's signed component along the path's outward
    /// normal in its plane (m): the radial deviation of a circularity test.
    pub deviation: f64,
    /// Tool-tip tracking error `|t(X) − t(X_d)|` (m).
    pub tracking: f64,
}

/// The whole revolutions of a test after its ramp: `[start, end)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RevolutionWindow {
    /// First time of the window, the end of the ramp (s).
    pub start: f64,
    /// End of the last whole revolution (s).
    pub end: f64,
    /// Revolutions in the window.
    pub revolutions: usize,
}

impl RevolutionWindow {
    /// Whether a sample at `t` lies in `[start, end)` (with the sample
    /// times' 1e-12 s tolerance).
    #[must_use]
    pub fn contains(&self, t: f64) -> bool {
        in_window(t, self.start) && t < self.end - 1e-12
    }
}

/// A machine-tool test's figures over its whole revolutions after the ramp
/// (SPEC §7): tool-tip tracking error and contour error (m), RMS and max.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContourReport {
    /// `circle` or `cone`.
    pub test: String,
    /// `ccw` or `cw`.
    pub direction: String,
    /// Window start (s).
    pub window_start: f64,
    /// Window end (s, exclusive).
    pub window_end: f64,
    /// Whole revolutions in the window.
    pub revolutions: usize,
    /// Samples in the window.
    pub samples: usize,
    /// RMS tool-tip tracking error (m).
    pub tracking_rms: f64,
    /// Largest tool-tip tracking error (m).
    pub tracking_max: f64,
    /// RMS contour error (m).
    pub contour_rms: f64,
    /// Largest contour error (m).
    pub contour_max: f64,
    /// Most inward signed normal deviation (m).
    pub deviation_min: f64,
    /// Most outward signed normal deviation (m).
    pub deviation_max: f64,
}

impl ContourReport {
    /// The report of `points` inside `window` for the test named `test`
    /// run in `direction`.
    #[must_use]
    pub fn new(
        test: &str,
        direction: &str,
        window: RevolutionWindow,
        points: &[ContourPoint],
    ) -> Self {
        let inside: Vec<&ContourPoint> = points.iter().filter(|p| window.contains(p.t)).collect();
        let mut rms = Rms::<2>::new();
        let mut max = [0.0; 2];
        let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in &inside {
            let e = [p.tracking, p.contour];
            rms.push(e);
            fold_max_abs(&mut max, &e);
            low = low.min(p.deviation);
            high = high.max(p.deviation);
        }
        let [tracking_rms, contour_rms] = rms.value();
        Self {
            test: test.into(),
            direction: direction.into(),
            window_start: window.start,
            window_end: window.end,
            revolutions: window.revolutions,
            samples: inside.len(),
            tracking_rms,
            tracking_max: max[0],
            contour_rms,
            contour_max: max[1],
            deviation_min: low,
            deviation_max: high,
        }
    }

    /// The window the report covers.
    #[must_use]
    pub const fn window(&self) -> RevolutionWindow {
        RevolutionWindow {
            start: self.window_start,
            end: self.window_end,
            revolutions: self.revolutions,
        }
    }
}

impl core::fmt::Display for ContourReport {
    /// In µm, as a circularity test prints it.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let um = 1e6;
        writeln!(
            f,
            "{} {}: {} revolution(s) over [{:.3}, {:.3}) s, {} samples",
            self.test,
            self.direction,
            self.revolutions,
            self.window_start,
            self.window_end,
            self.samples
        )?;
        writeln!(
            f,
            "  tool-tip tracking error: RMS {:.3} µm, max {:.3} µm",
            self.tracking_rms * um,
            self.tracking_max * um
        )?;
        writeln!(
            f,
            "  contour deviation:       RMS {:.3} µm, max {:.3} µm (normal deviation {:+.3} .. {:+.3} µm)",
            self.contour_rms * um,
            self.contour_max * um,
            self.deviation_min * um,
            self.deviation_max * um
        )
    }
}

/// A running root mean square: squares summed in push order (so the
/// result is the same, bit for bit, whatever the length of the run).
#[derive(Debug, Clone, Copy)]
struct Rms<const N: usize> {
    sum: [f64; N],
    n: usize,
}

impl<const N: usize> Rms<N> {
    const fn new() -> Self {
        Self {
            sum: [0.0; N],
            n: 0,
        }
    }

    fn push(&mut self, r: [f64; N]) {
        for (s, x) in self.sum.iter_mut().zip(r) {
            *s += x * x;
        }
        self.n += 1;
    }

    /// `sqrt(Σ x² / n)`; NaN for no samples.
    fn value(&self) -> [f64; N] {
        if self.n == 0 {
            return [f64::NAN; N];
        }
        self.sum.map(|s| (s / self.n as f64).sqrt())
    }
}

/// Folds `|r|` into the running maxima `m` (a NaN entry leaves it alone).
fn fold_max_abs<const N: usize>(m: &mut [f64; N], r: &[f64; N]) {
    for (m, x) in m.iter_mut().zip(r) {
        *m = m.max(x.abs());
    }
}

fn joint_error(s: &Sample) -> [f64; 4] {
    (s.lengths - s.lengths_d).into()
}

/// `[tip error (m), tool-axis error (rad)]` of a sample; NaN where a pose
/// is invalid (a diverged run).
fn tool_error(tool: &Tool, s: &Sample) -> [f64; 2] {
    tool_tracking(tool, &s.task, &s.reference.position)
        .map_or([f64::NAN; 2], |t| [t.tip_error, t.axis_error])
}

/// Whether a sample at `t` lies in the window `[t0, T]` (with a 1e-12 s
/// tolerance for the sample times' rounding).
fn in_window(t: f64, t0: f64) -> bool {
    t >= t0 - 1e-12
}

/// The start of the "last second" window of a run whose last sample is at
/// `t_last`: `T − 1 s` with `T = t_last + Ts`.
fn last_second_start(t_last: f64, ts: f64) -> f64 {
    t_last + ts - 1.0
}

/// The run's metrics, accumulated one sample at a time in bounded memory:
/// running sums, maxima and counts, the settling time, and a ring buffer of
/// the joint errors of the last second (its capacity, `⌈1 s / Ts⌉ + 2`
/// samples, is fixed at construction and never grows). [`compute_metrics`]
/// is this accumulator run over a slice.
///
/// Samples are expected in time order, at most one per `Ts` (as a run or
/// the daemon produces them); then [`MetricsAccumulator::finish`] returns
/// exactly what [`compute_metrics`] returns for the same samples. If more
/// samples than the capacity fall inside one second, the oldest of them
/// leave the ring buffer (the last-second check then covers the most
/// recent `capacity` samples).
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    controller: &'static str,
    mode: &'static str,
    preset: &'static str,
    sample_time: f64,
    samples: usize,
    first_t: Option<f64>,
    last_t: Option<f64>,
    joint_0_5: Rms<4>,
    joint_1_5: Rms<4>,
    joint_max_1_5: [f64; 4],
    joint_3_5: Rms<4>,
    force_err_1_5: Rms<4>,
    peak_force: [f64; 4],
    force_1_5: Rms<4>,
    preload_1_5: Rms<1>,
    task_1_5: Rms<3>,
    tool: Tool,
    tool_1_5: Rms<2>,
    tool_max_1_5: [f64; 2],
    saturated: usize,
    infeasible: usize,
    finite: bool,
    any_outside: bool,
    last_outside: bool,
    after_last_outside: Option<f64>,
    recent: VecDeque<(f64, [f64; 4])>,
    recent_capacity: usize,
}

impl MetricsAccumulator {
    /// An empty accumulator for a run of `scenario` (its labels and sample
    /// time `Ts`, which fixes the ring buffer's capacity).
    #[must_use]
    pub fn new(scenario: &Scenario) -> Self {
        let ts = scenario.controller.sample_time;
        // `as` saturates (and maps NaN to 0); Ts is validated positive.
        let recent_capacity = ((1.0 / ts).ceil() as usize).saturating_add(2);
        Self {
            controller: scenario.labels.controller,
            mode: scenario.labels.mode,
            preset: scenario.labels.preset,
            sample_time: ts,
            samples: 0,
            first_t: None,
            last_t: None,
            joint_0_5: Rms::new(),
            joint_1_5: Rms::new(),
            joint_max_1_5: [0.0; 4],
            joint_3_5: Rms::new(),
            force_err_1_5: Rms::new(),
            peak_force: [0.0; 4],
            force_1_5: Rms::new(),
            preload_1_5: Rms::new(),
            task_1_5: Rms::new(),
            tool: scenario.tool,
            tool_1_5: Rms::new(),
            tool_max_1_5: [0.0; 2],
            saturated: 0,
            infeasible: 0,
            finite: true,
            any_outside: false,
            last_outside: false,
            after_last_outside: None,
            recent: VecDeque::with_capacity(recent_capacity),
            recent_capacity,
        }
    }

    /// Adds the next sample of the run (module docs: a lead-in's sample,
    /// `t < 0`, counts only towards the run's totals).
    pub fn push(&mut self, s: &Sample) {
        let e = joint_error(s);
        let command: [f64; 4] = s.command.into();
        self.samples += 1;
        self.last_t = Some(s.t);
        fold_max_abs(&mut self.peak_force, &command);
        self.saturated += usize::from(s.status.saturated.iter().any(|x| *x));
        self.infeasible += usize::from(s.status.distribution_infeasible);
        self.finite &= e.iter().all(|x| x.is_finite());
        if !in_window(s.t, 0.0) {
            return;
        }
        self.first_t.get_or_insert(s.t);
        self.joint_0_5.push(e);
        if in_window(s.t, 1.0) {
            self.joint_1_5.push(e);
            fold_max_abs(&mut self.joint_max_1_5, &e);
            self.force_err_1_5
                .push((s.command - s.desired_forces).into());
            self.force_1_5.push(command);
            self.preload_1_5.push([s.status.preload]);
            self.task_1_5.push((s.reference.position - s.task).into());
            let tool = tool_error(&self.tool, s);
            self.tool_1_5.push(tool);
            fold_max_abs(&mut self.tool_max_1_5, &tool);
        }
        if in_window(s.t, 3.0) {
            self.joint_3_5.push(e);
        }
        if e.iter().any(|x| !(x.abs() <= SETTLING_BAND)) {
            self.any_outside = true;
            self.last_outside = true;
        } else if self.last_outside {
            self.last_outside = false;
            self.after_last_outside = Some(s.t);
        }
        // The last second's window only moves forward: what leaves it now
        // never comes back.
        let t0 = last_second_start(s.t, self.sample_time);
        while self.recent.front().is_some_and(|(t, _)| !in_window(*t, t0)) {
            self.recent.pop_front();
        }
        if self.recent.len() >= self.recent_capacity {
            self.recent.pop_front();
        }
        self.recent.push_back((s.t, e));
    }

    /// Samples the ring buffer of the last second currently retains (at
    /// most `⌈1 s / Ts⌉ + 2`, however long the run): the accumulator's only
    /// memory that depends on the samples.
    #[must_use]
    pub fn retained(&self) -> usize {
        self.recent.len()
    }

    /// The metrics of the samples pushed so far (module docs); `completed`
    /// says whether the run reached its end.
    #[must_use]
    pub fn finish(&self, completed: bool) -> Metrics {
        let end = self.last_t.map_or(0.0, |t| t + self.sample_time);
        let mut last_second = [0.0; 4];
        let mut last_second_rms = Rms::<4>::new();
        if let Some(t) = self.last_t {
            let t0 = last_second_start(t, self.sample_time);
            for (_, e) in self.recent.iter().filter(|(t, _)| in_window(*t, t0)) {
                fold_max_abs(&mut last_second, e);
                last_second_rms.push(*e);
            }
        }
        let settling_time = if !self.any_outside {
            self.first_t
        } else if self.last_outside {
            None
        } else {
            self.after_last_outside
        };
        Metrics {
            controller: self.controller.into(),
            mode: self.mode.into(),
            preset: self.preset.into(),
            duration: end,
            samples: self.samples,
            joint_rms_0_5: self.joint_0_5.value(),
            joint_rms_1_5: self.joint_1_5.value(),
            joint_max_1_5: self.joint_max_1_5,
            joint_rms_3_5: (self.joint_3_5.n > 0).then(|| self.joint_3_5.value()),
            joint_rms_last_second: last_second_rms.value(),
            force_err_rms_1_5: self.force_err_1_5.value(),
            peak_force: self.peak_force,
            force_rms_1_5: self.force_1_5.value(),
            preload_rms_1_5: self.preload_1_5.value()[0],
            task_rms_1_5: self.task_1_5.value(),
            tool_length: self.tool.length(),
            tcp_rms_1_5: self.tool_1_5.value()[0],
            tcp_max_1_5: self.tool_max_1_5[0],
            tool_axis_rms_1_5: self.tool_1_5.value()[1],
            tool_axis_max_1_5: self.tool_max_1_5[1],
            saturated_samples: self.saturated,
            distribution_infeasible_samples: self.infeasible,
            settling_time,
            stable: completed && self.finite && last_second.iter().all(|e| *e <= STABLE_BAND),
            contour: None,
        }
    }
}

/// Metrics of `samples` (module docs); `completed` says whether the run
/// reached its end. The samples are pushed through a
/// [`MetricsAccumulator`].
#[must_use]
pub fn compute_metrics(samples: &[Sample], scenario: &Scenario, completed: bool) -> Metrics {
    let mut acc = MetricsAccumulator::new(scenario);
    for s in samples {
        acc.push(s);
    }
    acc.finish(completed)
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
            "tool tip [1,T] (L = {:.3} m): RMS {:.3} µm, max {:.3} µm | tool axis RMS {:.3} µrad, max {:.3} µrad",
            m.tool_length,
            m.tcp_rms_1_5 * 1e6,
            m.tcp_max_1_5 * 1e6,
            m.tool_axis_rms_1_5 * 1e6,
            m.tool_axis_max_1_5 * 1e6
        )?;
        writeln!(
            f,
            "settling (10 µm): {} | saturated samples: {} | stable: {}",
            m.settling_time
                .map_or("never".into(), |t| format!("{t:.3} s")),
            m.saturated_samples,
            m.stable
        )?;
        match &m.contour {
            Some(c) => write!(f, "{c}"),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::RunParams;

    #[test]
    fn a_run_shorter_than_three_seconds_round_trips_through_json() {
        let scenario = RunParams {
            duration: 2.0,
            ..RunParams::default()
        }
        .scenario()
        .unwrap();
        let result = crate::scenario::run(&scenario, |_| {}).unwrap();
        let m = &result.metrics;
        assert_eq!(m.joint_rms_3_5, None);
        assert!(m.joint_rms_1_5.iter().all(|x| x.is_finite() && *x > 0.0));
        let json = serde_json::to_string(m).unwrap();
        assert!(json.contains("\"joint_rms_3_5\":null"), "{json}");
        let back: Metrics = serde_json::from_str(&json).unwrap();
        assert_eq!(&back, m);
    }
}
