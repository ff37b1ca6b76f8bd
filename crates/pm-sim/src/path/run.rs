//! A planned program run on a pm-sim scenario, with what a machine-tool
//! user asks of it: the contour deviation at the tool tip, the cycle time,
//! the peak force per limb against its bound, and where the feed was
//! limited and by what ([`PathReport`]).
//!
//! ## The tip, the axes and the contour
//! The X/Y axes are ideal kinematic axes: at time t they are at the
//! planned `g(s_d(t))`, so the actual tip is `g(s_d) + t_head(X)` with
//! `t_head = p + L R e_z` of the true pose (SPEC §7–8). The contour
//! deviation is the distance from that tip to the smoothed reference tip
//! path, nearest point searched within [`CONTOUR_WINDOW`] of path length
//! either side of the reference's `s_d(t)` (an open path can come back
//! near itself: a zig-zag's next pass is not the contour), on a table of
//! the path every [`CONTOUR_TABLE_STEP`] refined by Newton's method on
//! `(t(s) − q) · t'(s) = 0`. It is reported over the whole run (rest to
//! rest, then the hold).

use super::Plan;
use super::feed::{FeedPlan, FeedSample, FeedScript, FeedSettings, TraceError, trace};
use super::motion::{PathState, path_reference};
use crate::scenario::{RunResult, Sample, Scenario, SimError, run_with_reference};
use pm_core::tool::tool_tip;
use pm_core::{Real, TaskVector, Vec3};

/// The contour search's half-window along the path (m).
pub const CONTOUR_WINDOW: Real = 2e-3;

/// The contour table's spacing along the path (m).
pub const CONTOUR_TABLE_STEP: Real = 20e-6;

/// The time the run holds the last point after the motion ends (s).
pub const SETTLE_TIME: Real = 0.1;

/// Per-sample results of a run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PathPoint {
    /// Time (s).
    pub t: Real,
    /// The reference's path position `s_d` (m).
    pub s: Real,
    /// Tip speed of the reference (m/s).
    pub feed: Real,
    /// The X/Y axes `[g_x, g_y]` (m, B frame).
    pub axes: [Real; 2],
    /// The actual tip (B frame, m).
    pub tip: [Real; 3],
    /// The reference tip (B frame, m).
    pub tip_d: [Real; 3],
    /// Tip tracking error (m).
    pub tracking: Real,
    /// Contour deviation (m).
    pub contour: Real,
    /// The feed override asked for (%).
    pub feed_override: Real,
    /// The rate of plan time `r` ([`super::feed`]; 1: the plan's timing).
    pub feed_rate: Real,
    /// Feed hold: 0 none, 1 stopping, 2 held.
    pub hold: u32,
}

/// A feed hold of a scripted run, as it happened.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct HoldReport {
    /// When the hold was asked for (s).
    pub t: Real,
    /// The tip speed then (m/s).
    pub speed: Real,
    /// The rate of plan time then.
    pub rate: Real,
    /// The tip's travel along the path until it stood (m).
    pub distance: Real,
    /// The jerk-limited stop's distance from that speed (m,
    /// [`super::feed::FeedPlan::stop_distance`]).
    pub stop_distance: Real,
    /// When the reference stood (s).
    pub t_held: Real,
    /// The largest contour deviation of the actual tip while held, from
    /// [`super::feed::FeedPlan::window`] after the stop on (m).
    pub contour_held: Real,
}

/// The feed override's and hold's part of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FeedReport {
    /// R, the rate limit (1/s).
    pub rate: Real,
    /// T, the rate's window (s).
    pub window: Real,
    /// The share of the plan's samples where a change waits.
    pub blocked_share: Real,
    /// The run's motion, rest to rest (s).
    pub duration: Real,
    /// The holds.
    pub holds: Vec<HoldReport>,
}

/// The feed limit over a stretch of the path.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Stretch {
    /// What limited the feed (`feed`, `joint_speed`, `tip_acceleration`,
    /// `force`, `jerk`, `none`).
    pub limit: String,
    /// Path length where it starts and ends (m).
    pub s_start: Real,
    /// End (m).
    pub s_end: Real,
    /// The source line at its start.
    pub line: usize,
}

/// What `pm-sim path` reports.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PathReport {
    /// The program file.
    pub file: String,
    /// CL points read.
    pub points: usize,
    /// Path length (m).
    pub length: Real,
    /// Grid points of the parametrisation.
    pub grid: usize,
    /// The smoothing's tip and axis deviation (m, rad) and half-width (m).
    pub smoothing: super::geometry::Deviation,
    /// Stage (a)'s time-optimal duration (s).
    pub duration_optimal: Real,
    /// The cycle time of the jerk-limited motion, rest to rest (s).
    pub cycle_time: Real,
    /// Contour deviation at the tip, RMS (m).
    pub contour_rms: Real,
    /// Contour deviation at the tip, max (m).
    pub contour_max: Real,
    /// Tip tracking error, RMS (m).
    pub tracking_rms: Real,
    /// Tip tracking error, max (m).
    pub tracking_max: Real,
    /// Peak |desired force| per limb (N).
    pub peak_force: [Real; 4],
    /// The planner's force bound per limb (largest magnitude, N).
    pub force_bound: [Real; 4],
    /// Largest tip jerk of the planned motion (m/s³) and its limit.
    pub tip_jerk: [Real; 2],
    /// Where the feed was limited (stage (a)'s maximal curve).
    pub limited: Vec<Stretch>,
    /// The scripted feed override and holds, if any.
    pub feed: Option<FeedReport>,
    /// Whether the run completed without a fault.
    pub completed: bool,
}

/// A run of a plan.
#[derive(Debug, Clone)]
pub struct PathRun {
    /// The scenario's run.
    pub result: RunResult,
    /// Every sample's tip, axes and contour.
    pub points: Vec<PathPoint>,
    /// The summary.
    pub report: PathReport,
}

/// The smoothed tip path on a table, for the contour (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ContourTable {
    step: Real,
    tips: Vec<Vec3>,
}

impl ContourTable {
    /// The table of `plan`'s tip path.
    #[must_use]
    pub fn new(plan: &Plan) -> Self {
        let len = plan.path.length();
        let n = (len / CONTOUR_TABLE_STEP).ceil() as usize + 1;
        let step = len / (n - 1) as Real;
        let tips = (0..n)
            .map(|k| plan.path.sample(k as Real * step).tip[0])
            .collect();
        Self { step, tips }
    }

    /// The contour deviation of the tip `q` near the path position `s_d`
    /// (module docs; NaN for a NaN tip).
    #[must_use]
    pub fn distance(&self, plan: &Plan, q: &Vec3, s_d: Real) -> Real {
        let n = self.tips.len();
        let lo = ((s_d - CONTOUR_WINDOW) / self.step).floor().max(0.0) as usize;
        let hi = (((s_d + CONTOUR_WINDOW) / self.step).ceil() as usize).min(n - 1);
        let Some(best) = (lo..=hi).min_by(|&a, &b| {
            (self.tips[a] - q)
                .norm_squared()
                .total_cmp(&(self.tips[b] - q).norm_squared())
        }) else {
            return Real::NAN;
        };
        let (a, b) = (
            best.saturating_sub(1) as Real * self.step,
            (best + 1).min(n - 1) as Real * self.step,
        );
        let mut s = best as Real * self.step;
        let mut d = (self.tips[best] - q).norm();
        for _ in 0..4 {
            let p = plan.path.sample(s);
            let r = p.tip[0] - q;
            d = d.min(r.norm());
            let slope = p.tip[1].norm_squared() + r.dot(&p.tip[2]);
            if !(slope > 0.0) {
                break;
            }
            s = (s - r.dot(&p.tip[1]) / slope).clamp(a, b);
        }
        d.min((plan.path.sample(s).tip[0] - q).norm())
    }
}

impl ContourTable {
    /// The path point at time `t` of the feed sample `f` with the head at
    /// the pose `task` (the true pose in pm-sim, the controller's estimate
    /// in the daemon): the axes, the tip `g(s_d) + t_head(X)` against the
    /// reference's, tracking and contour (module docs).
    #[must_use]
    pub fn point(&self, plan: &Plan, t: Real, f: &FeedSample, task: &TaskVector) -> PathPoint {
        let st = f.state;
        let s = st.s.clamp(0.0, plan.path.length());
        let p = plan.path.sample(s);
        let tip = match pm_core::pose::pose(task) {
            Ok(pose) => p.axes + tool_tip(&plan.path.tool(), &pose),
            Err(_) => Vec3::repeat(Real::NAN),
        };
        let tip_d = p.tip[0];
        PathPoint {
            t,
            s,
            feed: p.tip[1].norm() * st.speed,
            axes: [p.axes.x, p.axes.y],
            tip: tip.into(),
            tip_d: tip_d.into(),
            tracking: (tip - tip_d).norm(),
            contour: self.distance(plan, &tip, s),
            feed_override: f.override_fraction * 100.0,
            feed_rate: f.rate[0],
            hold: f.hold,
        }
    }
}

fn rms(values: impl Iterator<Item = Real>) -> Real {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    if n == 0 {
        0.0
    } else {
        (sum / n as Real).sqrt()
    }
}

/// A scripted feed for [`run_plan`]: what the operator does, and the
/// override's profile.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FeedRun {
    /// The overrides and holds.
    pub script: FeedScript,
    /// The override's acceleration and jerk.
    pub settings: FeedSettings,
}

/// Why a plan could not run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The scenario's.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The feed override's limits could not be planned.
    #[error(transparent)]
    Feed(#[from] super::ReadError),
    /// The script never lets the motion end.
    #[error(transparent)]
    Trace(#[from] TraceError),
}

/// Runs `scenario` on the plan's reference (its tool replaced by the
/// plan's; duration the motion, slowed or held by `feed`'s script, plus
/// [`SETTLE_TIME`]); `observe` sees every sample with its path point.
/// Without a script the motion is the plan's own (a [`super::feed::Feed`]
/// at 100 % gives it sample for sample).
///
/// # Errors
/// As [`crate::scenario::run`]; the feed's.
pub fn run_plan(
    scenario: &Scenario,
    plan: &Plan,
    feed: &FeedRun,
    mut observe: impl FnMut(&Sample, &PathPoint),
) -> Result<PathRun, RunError> {
    let ts = scenario.controller.sample_time;
    let scripted = feed.script != FeedScript::default();
    let (feed_plan, trace) = if scripted {
        let fp = FeedPlan::new(plan, &scenario.controller.params, &feed.settings)?;
        let tr = trace(&plan.motion, &fp, &feed.script)?;
        (Some(fp), tr)
    } else {
        let n = (plan.motion.duration() / ts).round() as usize + 1;
        let tr = (0..n)
            .map(|k| FeedSample {
                state: plan.motion.state(k as Real * ts),
                rate: [1.0, 0.0, 0.0],
                override_fraction: 1.0,
                hold: 0,
            })
            .collect();
        (None, tr)
    };
    let motion_time = (trace.len() - 1) as Real * ts;
    let scenario = Scenario {
        tool: plan.path.tool(),
        duration: ((motion_time + SETTLE_TIME) / ts).ceil() * ts,
        initial: None,
        ..*scenario
    };
    let at = |t: Real| -> FeedSample {
        let k = (t / ts).round().max(0.0) as usize;
        match trace.get(k) {
            Some(f) => f.to_owned(),
            None => {
                let last = trace[trace.len() - 1];
                FeedSample {
                    state: PathState {
                        t,
                        speed: 0.0,
                        acceleration: 0.0,
                        jerk: 0.0,
                        ..last.state
                    },
                    ..last
                }
            }
        }
    };
    let table = ContourTable::new(plan);
    let mut points = Vec::new();
    let result = run_with_reference(
        &scenario,
        |t| path_reference(&plan.path, &at(t).state),
        |sample| {
            let point = table.point(plan, sample.t, &at(sample.t), &sample.task);
            observe(sample, &point);
            points.push(point);
        },
    )?;
    let mut peak = [0.0; 4];
    for s in &result.samples {
        for (i, p) in peak.iter_mut().enumerate() {
            *p = Real::max(*p, s.desired_forces[i].abs());
        }
    }
    let bounds = plan.problem.limits.force;
    let max_jerk = plan
        .motion
        .samples
        .iter()
        .filter_map(|st| {
            super::motion::check(&plan.path, &scenario.controller.params, &plan.problem, st).ok()
        })
        .map(|c| c.tip_jerk)
        .fold(0.0, Real::max);
    let limited = super::limited_stretches(&plan.motion.maximal)
        .into_iter()
        .map(|(limit, a, b)| Stretch {
            limit: limit.to_owned(),
            s_start: a,
            s_end: b,
            line: plan.path.line_at(a),
        })
        .collect();
    let report = PathReport {
        file: plan.path.file().to_owned(),
        points: plan.path.knots().len(),
        length: plan.path.length(),
        grid: plan.problem.points.len(),
        smoothing: plan.path.deviation(),
        duration_optimal: plan.motion.maximal.duration(),
        cycle_time: plan.motion.duration(),
        contour_rms: rms(points.iter().map(|p| p.contour)),
        contour_max: points.iter().map(|p| p.contour).fold(0.0, Real::max),
        tracking_rms: rms(points.iter().map(|p| p.tracking)),
        tracking_max: points.iter().map(|p| p.tracking).fold(0.0, Real::max),
        peak_force: peak,
        force_bound: core::array::from_fn(|i| bounds.min[i].abs().max(bounds.max[i].abs())),
        tip_jerk: [max_jerk, plan.motion.jerk_limit],
        limited,
        feed: feed_plan.map(|fp| feed_report(plan, &fp, &feed.script, &points, motion_time)),
        completed: result.stopped.is_none(),
    };
    Ok(PathRun {
        result,
        points,
        report,
    })
}

fn feed_report(
    plan: &Plan,
    fp: &FeedPlan,
    script: &FeedScript,
    points: &[PathPoint],
    duration: Real,
) -> FeedReport {
    let ts = plan.motion.sample_time;
    let holds = script
        .holds
        .iter()
        .filter_map(|&(t_hold, t_resume)| {
            let first = points.iter().position(|p| p.t >= t_hold)?;
            let start = points[first];
            let held = points[first..]
                .iter()
                .position(|p| p.hold == 2)
                .map_or(points.len() - 1, |k| first + k);
            let distance: Real = points[first..held].iter().map(|p| p.feed * ts).sum();
            let settled = points[held].t + fp.window();
            let contour_held = points[held..]
                .iter()
                .filter(|p| p.t >= settled && p.t < t_resume && p.hold == 2)
                .map(|p| p.contour)
                .fold(0.0, Real::max);
            Some(HoldReport {
                t: t_hold,
                speed: start.feed,
                rate: start.feed_rate,
                distance,
                stop_distance: fp.stop_distance(start.feed, start.feed_rate),
                t_held: points[held].t,
                contour_held,
            })
        })
        .collect();
    FeedReport {
        rate: fp.rate(),
        window: fp.window(),
        blocked_share: fp.blocked_share(),
        duration,
        holds,
    }
}

impl PathReport {
    /// The share of the path length each limit class held the feed
    /// (fractions of the length, by class name; a stretch reaches to the
    /// next one's start, so the shares add up to 1).
    #[must_use]
    pub fn shares(&self) -> Vec<(String, Real)> {
        let mut out: Vec<(String, Real)> = Vec::new();
        let ends = self
            .limited
            .iter()
            .skip(1)
            .map(|s| s.s_start)
            .chain([self.length]);
        for (s, end) in self.limited.iter().zip(ends) {
            let len = (end - s.s_start).max(0.0) / self.length.max(1e-300);
            match out.iter_mut().find(|(n, _)| *n == s.limit) {
                Some(e) => e.1 += len,
                None => out.push((s.limit.clone(), len)),
            }
        }
        out
    }
}

impl core::fmt::Display for PathReport {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        writeln!(
            f,
            "{}: {} CL points, {:.1} mm, grid {}",
            self.file,
            self.points,
            self.length * 1e3,
            self.grid
        )?;
        writeln!(
            f,
            "smoothing: tip {:.2} µm, axis {:.2} µrad (half-width {:.1} µm)",
            self.smoothing.tip * 1e6,
            self.smoothing.axis * 1e6,
            self.smoothing.half_width * 1e6
        )?;
        writeln!(
            f,
            "cycle time {:.3} s (time-optimal without the jerk limit {:.3} s)",
            self.cycle_time, self.duration_optimal
        )?;
        writeln!(
            f,
            "contour deviation at the tip: RMS {:.2} µm, max {:.2} µm (tracking RMS {:.2} µm, max {:.2} µm)",
            self.contour_rms * 1e6,
            self.contour_max * 1e6,
            self.tracking_rms * 1e6,
            self.tracking_max * 1e6
        )?;
        for i in 0..4 {
            writeln!(
                f,
                "limb {}: peak desired force {:.1} N of ±{:.0} N",
                i + 1,
                self.peak_force[i],
                self.force_bound[i]
            )?;
        }
        writeln!(
            f,
            "tip jerk: peak {:.2} m/s³ of {:.2} m/s³",
            self.tip_jerk[0], self.tip_jerk[1]
        )?;
        let shares: Vec<String> = self
            .shares()
            .iter()
            .filter(|(_, v)| *v > 0.0)
            .map(|(n, v)| format!("{n} {:.1} %", v * 100.0))
            .collect();
        writeln!(
            f,
            "feed limited by (share of the path): {}",
            shares.join(", ")
        )?;
        // The stretches where something other than the programmed feed
        // limited it (a lone grid point at rest, `none`, is not one).
        for s in self
            .limited
            .iter()
            .filter(|s| !matches!(s.limit.as_str(), "feed" | "none"))
        {
            writeln!(
                f,
                "  {} from {:.2} to {:.2} mm (line {})",
                s.limit,
                s.s_start * 1e3,
                s.s_end * 1e3,
                s.line
            )?;
        }
        if let Some(feed) = &self.feed {
            writeln!(
                f,
                "feed override: rate limit {:.2} /s, window {:.3} s, a change waits on {:.1} % of the plan; motion {:.3} s",
                feed.rate,
                feed.window,
                feed.blocked_share * 100.0,
                feed.duration
            )?;
            for h in &feed.holds {
                writeln!(
                    f,
                    "  hold at {:.3} s from {:.1} mm/s: stood at {:.3} s after {:.3} mm (jerk-limited stop {:.3} mm), contour while held {:.3} µm",
                    h.t,
                    h.speed * 1e3,
                    h.t_held,
                    h.distance * 1e3,
                    h.stop_distance * 1e3,
                    h.contour_held * 1e6
                )?;
            }
        }
        if !self.completed {
            writeln!(f, "the run stopped early")?;
        }
        Ok(())
    }
}

/// The scenario a program runs on: the paper scenario of `controller` on
/// `preset` with the default gains and the controller's params file
/// `params` (its model and friction table; `crate::sweep::RunParams`
/// builds it as `pm-sim paper` does), the desired forces from pm-core's
/// closed-form bounded distribution inside the drives' limit
/// (`DEFAULT_FORCE_LIMIT`, 2000 N; the planner keeps
/// [`super::topp::DEFAULT_FEEDBACK_MARGIN`] below it for the feedback).
///
/// # Errors
/// [`crate::sweep::BuildError`] as the sweep's.
pub fn path_scenario(
    controller: crate::sweep::Controller,
    preset: crate::sweep::PresetName,
    params: Option<&str>,
    seed: u64,
) -> Result<Scenario, crate::sweep::BuildError> {
    let mut scenario = crate::sweep::RunParams {
        controller,
        preset,
        seed,
        params: params.map(str::to_owned),
        ..crate::sweep::RunParams::default()
    }
    .scenario()?;
    scenario.controller.desired_forces = pm_core::control::hybrid::DesiredForces::Bounded(
        pm_core::distribution::ForceBounds::symmetric(
            pm_core::control::hybrid::DEFAULT_FORCE_LIMIT,
        ),
    );
    Ok(scenario)
}

/// The planner's model and limits for a controller with the params file
/// `file` (its model, and its friction table with the controller's
/// smoothing velocity), else the paper's model without friction; the
/// other limits `limits`'s.
#[must_use]
pub fn machine_limits(
    file: Option<&crate::params_file::ParamsFile>,
    limits: super::topp::Limits,
) -> (pm_core::Params, super::topp::Limits) {
    match file {
        Some(f) => (
            f.params,
            super::topp::Limits {
                friction: f
                    .known_friction()
                    .map(|t| (*t, pm_core::control::friction::DEFAULT_SMOOTHING_VELOCITY)),
                ..limits
            },
        ),
        None => (pm_core::Params::paper(), limits),
    }
}

/// Stage (a)'s maximal curve as CSV for the figure of feed against path
/// length: `s` (m), `feed_max` (the tip speed of the maximal curve, m/s),
/// `feed_programmed` (m/s), `limit` (the active class), and the
/// jerk-limited motion's tip speed at the same s, `feed` (m/s).
///
/// # Errors
/// I/O errors of `out`.
pub fn write_profile_csv(out: &mut impl std::io::Write, plan: &Plan) -> std::io::Result<()> {
    writeln!(out, "s,feed_max,feed_programmed,limit,feed")?;
    let m = &plan.motion;
    let samples = &m.samples;
    let mut k = 0;
    for (i, p) in plan.problem.points.iter().enumerate() {
        let s = p.path.s;
        while k + 1 < samples.len() && samples[k + 1].s <= s {
            k += 1;
        }
        let feed = samples.get(k).map_or(0.0, |st| st.speed) * p.path.tip[1].norm();
        writeln!(
            out,
            "{},{},{},{},{}",
            s,
            m.maximal.x[i].sqrt() * p.path.tip[1].norm(),
            plan.path.feed_at(s),
            m.maximal.active[i].class(),
            feed
        )?;
    }
    Ok(())
}

/// A run's samples as CSV: time (s), `s_d` (m), reference feed (m/s),
/// the X/Y axes `g_x, g_y`, the actual and reference tips (m, B frame),
/// tracking and contour (m).
///
/// # Errors
/// I/O errors of `out`.
pub fn write_samples_csv(
    out: &mut impl std::io::Write,
    points: &[PathPoint],
) -> std::io::Result<()> {
    writeln!(
        out,
        "t,s,feed,g_x,g_y,tip_x,tip_y,tip_z,tip_d_x,tip_d_y,tip_d_z,tracking,contour"
    )?;
    for p in points {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            p.t,
            p.s,
            p.feed,
            p.axes[0],
            p.axes[1],
            p.tip[0],
            p.tip[1],
            p.tip[2],
            p.tip_d[0],
            p.tip_d[1],
            p.tip_d[2],
            p.tracking,
            p.contour
        )?;
    }
    Ok(())
}
