//! Stage (b): the jerk limit, and the motion in time.
//!
//! ## The jerk filter
//! Stage (a)'s motion `s_a(t)` (piecewise constant `s̈`), planned with
//! `|t'| |s̈| ≤ A_b` at every grid point, is averaged over a window `T`:
//! `s(t) = (1/T) ∫_{t−T}^{t} s_a(τ) dτ`, so that
//! `ṡ = (s_a(t) − s_a(t − T)) / T`, `s̈ = (ṡ_a(t) − ṡ_a(t − T)) / T` and
//! `s⃛ = (s̈_a(t) − s̈_a(t − T)) / T`, all in closed form: `|s⃛| ≤ 2 A / T`
//! for `|s̈_a| ≤ A`, and the motion starts and ends at rest (it lasts `T`
//! longer). `T = 2 A_b / (J / 2)` gives the tangential part of the tip
//! jerk `t⃛ = t' s⃛ + 3 t'' ṡ s̈ + t''' ṡ³` about half the limit J.
//! `A_b` is stage (a)'s tip acceleration limit, or `√(F J)` if less (the
//! peak acceleration of a jerk-limited ramp to the fastest programmed feed
//! F); it is then halved, at most three times, while that shortens the
//! motion (a shorter window spends less time crawling through the
//! slow-downs it has to average).
//!
//! ## Never breaking stage (a)'s bounds
//! An average of admissible states need not be admissible (a corner's
//! slow-down is averaged with the faster motion around it), so every
//! sample of the filtered motion (at the controller's period) and the
//! motion as it crosses every grid point (a slow-down can be narrower than
//! a sample's travel) are checked against stage (a)'s constraints at their
//! exact path position (feed, joint speeds, tip acceleration, the forces
//! through the model and pm-core's closed-form bounded distribution) and
//! against the tip jerk limit. Where one fails, stage (a) is planned again
//! with lower caps and filtered again, until every check passes (at most
//! 60 rounds):
//! * too fast for the speed limits or for stage (a)'s maximal curve at its
//!   s: `ṡ ≤ max(√x_allowed, |s' − s| / T)` on the grid points s' within
//!   the larger of `T √x_allowed` and one grid interval, so that stage (a)
//!   spends about 2 T there and the window's mean speed is the allowed one;
//! * otherwise (forces, jerk, acceleration at an allowed speed): ×0.8 on
//!   `ṡ²` and `|s̈|` at the grid points the failing window averaged.
//!
//! The caps start with `ṡ³ |t'''| ≤ J / 4` at every grid point.

use super::geometry::SmoothPath;
use super::reader::{ReadError, Reason};
use super::topp::{Caps, Problem, Profile, Workspace, plan_capped};
use pm_core::distribution::{ForceBounds, bounded};
use pm_core::dynamics::{Model, Wrench, body_jacobians, task_force};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::trajectory::Reference;
use pm_core::{Params, Real};
use std::borrow::Cow;

/// The default tip jerk limit (m/s³): a finishing machine tool's path
/// jerk, 50 m/s³.
pub const DEFAULT_TIP_JERK: Real = 50.0;

/// The smallest cap on |s̈| stage (b) sets (m/s²).
const MIN_ACCELERATION_CAP: Real = 1e-3;

/// The most samples a motion may have (a day at 1 kHz).
const MAX_SAMPLES: Real = 8.64e7;

/// Rounds of re-planning stage (b) tries before it gives up.
const MAX_ROUNDS: usize = 60;

/// The path's state at one time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PathState {
    /// Time (s).
    pub t: Real,
    /// Path position (m).
    pub s: Real,
    /// `ṡ` (m/s).
    pub speed: Real,
    /// `s̈` (m/s²).
    pub acceleration: Real,
    /// `s⃛` (m/s³).
    pub jerk: Real,
}

/// Stage (a)'s motion in time (piecewise constant `s̈`), for the filter:
/// grid positions `s` (m), times (s), `x = ṡ²` (m²/s²) and `u = s̈` on
/// each interval (m/s², the last unused), borrowed from a [`Profile`] by
/// the planner or owned by a [`crate::lead_in::LeadIn`].
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Timed<'a> {
    s: Cow<'a, [Real]>,
    time: Cow<'a, [Real]>,
    x: Cow<'a, [Real]>,
    u: Cow<'a, [Real]>,
    /// `∫₀^{t_i} s_a dt` at each grid time.
    integral: Vec<Real>,
}

impl<'a> Timed<'a> {
    /// Stage (a)'s `profile`.
    fn of(profile: &'a Profile) -> Self {
        Self::new(
            Cow::Borrowed(&profile.s),
            Cow::Borrowed(&profile.time),
            Cow::Borrowed(&profile.x),
            Cow::Borrowed(&profile.u),
        )
    }

    /// The motion through the grid `s`, `time`, `x = ṡ²`, `u = s̈` (at
    /// least two points, the same length each, `time` increasing from 0:
    /// the caller's to keep).
    pub(crate) fn new(
        s: Cow<'a, [Real]>,
        time: Cow<'a, [Real]>,
        x: Cow<'a, [Real]>,
        u: Cow<'a, [Real]>,
    ) -> Self {
        let n = s.len();
        let mut integral = vec![0.0; n];
        for i in 0..n - 1 {
            let h = time[i + 1] - time[i];
            let v = x[i].sqrt();
            integral[i + 1] = integral[i] + s[i] * h + 0.5 * v * h * h + u[i] * h * h * h / 6.0;
        }
        Self {
            s,
            time,
            x,
            u,
            integral,
        }
    }

    /// `[∫s, s, ṡ, s̈]` at `t`: at rest at `s = 0` before 0, at rest at
    /// the last point after the last time.
    pub(crate) fn at(&self, t: Real) -> [Real; 4] {
        let (s, time, x, u) = (&*self.s, &*self.time, &*self.x, &*self.u);
        let n = s.len();
        let end = time[n - 1];
        if t <= 0.0 {
            return [0.0, 0.0, 0.0, 0.0];
        }
        let last = s[n - 1];
        if t >= end {
            return [self.integral[n - 1] + last * (t - end), last, 0.0, 0.0];
        }
        let i = time
            .partition_point(|&ti| ti <= t)
            .saturating_sub(1)
            .min(n - 2);
        let tau = t - time[i];
        let (v, u) = (x[i].sqrt(), u[i]);
        [
            self.integral[i] + s[i] * tau + 0.5 * v * tau * tau + u * tau * tau * tau / 6.0,
            s[i] + v * tau + 0.5 * u * tau * tau,
            v + u * tau,
            u,
        ]
    }
}

/// The planned motion: stage (a)'s maximal curve, the capped profile the
/// filter ran on, and the jerk-limited samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// Stage (a) without caps: the maximal path-speed curve.
    pub maximal: Profile,
    /// Stage (a) with stage (b)'s caps.
    pub capped: Profile,
    /// The filter window T (s).
    pub window: Real,
    /// The sample period (s).
    pub sample_time: Real,
    /// The samples, from rest to rest.
    pub samples: Vec<PathState>,
    /// Rounds of re-planning stage (b) took.
    pub rounds: usize,
    /// The tip jerk limit it kept (m/s³).
    pub jerk_limit: Real,
}

/// Stage (b)'s settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JerkSettings {
    /// Tip jerk limit J (m/s³).
    pub tip_jerk: Real,
    /// Output sample period (s): the controller's.
    pub sample_time: Real,
}

impl Default for JerkSettings {
    fn default() -> Self {
        Self {
            tip_jerk: DEFAULT_TIP_JERK,
            sample_time: pm_core::control::hybrid::DEFAULT_SAMPLE_TIME,
        }
    }
}

/// The jerk filter (module docs): stage (a)'s motion `timed` averaged
/// over `window` (s), at `t` (s).
pub(crate) fn filtered(timed: &Timed<'_>, window: Real, t: Real) -> PathState {
    let [qa, sa, va, aa] = timed.at(t);
    let [qb, sb, vb, ab] = timed.at(t - window);
    PathState {
        t,
        s: (qa - qb) / window,
        speed: (sa - sb) / window,
        acceleration: (va - vb) / window,
        jerk: (aa - ab) / window,
    }
}

/// What a sample of a motion does at its path position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Check {
    /// Tip speed (m/s) and the feed there.
    pub feed: (Real, Real),
    /// Largest `|ḋ_i|` (m/s).
    pub joint_speed: Real,
    /// Tangential tip acceleration `|t'| |s̈|` (m/s²).
    pub tip_acceleration: Real,
    /// Tip jerk `|t⃛|` (m/s³).
    pub tip_jerk: Real,
    /// The model's drive forces by the bounded distribution inside the
    /// planner's bounds, or `None` if no forces inside them exist.
    pub forces: Option<pm_core::JointVector>,
}

/// The planner's bounds at a grid point's speed range, as stage (a) has
/// them (friction's range tightens them).
fn bounds_at(problem: &Problem, q1: &TaskVector4, x_cap: Real) -> ForceBounds {
    let limits = &problem.limits;
    let mut bounds = limits.force;
    if let Some((table, vs)) = limits.friction {
        let sdot = if x_cap.is_finite() { x_cap.sqrt() } else { 0.0 };
        for i in 0..4 {
            let (f0, f1) = (table[i].force(0.0, vs), table[i].force(q1[i] * sdot, vs));
            bounds.min[i] += f0.max(f1);
            bounds.max[i] -= f0.min(f1);
        }
    }
    bounds
}

type TaskVector4 = pm_core::JointVector;

/// Checks the state `state` of a motion on `path` (module docs).
///
/// # Errors
/// A message if the pose is out of reach.
pub fn check(
    path: &SmoothPath,
    params: &Params,
    problem: &Problem,
    state: &PathState,
) -> Result<Check, String> {
    let p = path.sample(state.s);
    let [x, x1, x2] = p.task;
    let limbs = inverse_kinematics(params, &x).map_err(|e| e.to_string())?;
    let bj = body_jacobians(params, &limbs, Model::Paper);
    let j0 = bj.inverse_jacobian;
    let (v, a, j) = (state.speed, state.acceleration, state.jerk);
    let xd = x1 * v;
    let xdd = x2 * (v * v) + x1 * a;
    let f = task_force(&bj, &xd, &xdd, &Wrench::zero()).map_err(|e| e.to_string())?;
    let q1 = j0 * x1;
    // The grid point's speed range for the friction bound: the nearest.
    let k = ((state.s / path.length()) * (problem.points.len() - 1) as Real).round() as usize;
    let x_cap = problem.points[k.min(problem.points.len() - 1)].x_cap;
    let bounds = bounds_at(problem, &q1, x_cap);
    let jerk = p.tip[1] * j + p.tip[2] * (3.0 * v * a) + p.tip[3] * (v * v * v);
    Ok(Check {
        feed: (
            p.tip[1].norm() * v,
            path.feed_at(state.s) * problem.limits.feed_scale,
        ),
        joint_speed: (q1 * v).amax(),
        tip_acceleration: p.tip[1].norm() * a.abs(),
        tip_jerk: jerk.norm(),
        forces: bounded(&j0, &f, &bounds).ok().map(|d| d.forces),
    })
}

impl Check {
    /// Whether every limit holds, within a relative `1e-6` (and 1e-9
    /// absolute) for rounding.
    #[must_use]
    pub fn passes(&self, problem: &Problem, tip_jerk: Real) -> bool {
        let ok = |value: Real, limit: Real| value <= limit * (1.0 + 1e-6) + 1e-9;
        let l = &problem.limits;
        ok(self.feed.0, self.feed.1)
            && ok(self.joint_speed, l.joint_speed)
            && l.tip_acceleration
                .is_none_or(|acc| ok(self.tip_acceleration, acc))
            && ok(self.tip_jerk, tip_jerk)
            && self.forces.is_some()
    }
}

/// Stages (a) and (b) on `problem` (module docs).
///
/// # Errors
/// Those of stage (a); [`Reason::Workspace`] if stage (b) finds no
/// admissible motion in its rounds, naming where it last failed.
pub fn plan_motion(
    problem: &Problem,
    path: &SmoothPath,
    params: &Params,
    settings: &JerkSettings,
) -> Result<Motion, ReadError> {
    let bad = |why: &str| ReadError::setting(path.file(), why);
    if !(settings.tip_jerk.is_finite() && settings.tip_jerk > 0.0) {
        return Err(bad("the tip jerk limit must be finite and > 0"));
    }
    if !(settings.sample_time.is_finite() && settings.sample_time > 0.0) {
        return Err(bad("the sample time must be finite and > 0"));
    }
    let mut ws = Workspace::default();
    let maximal = plan_capped(problem, path, None, &mut ws)?;
    // The tip acceleration stage (b) allows, A_b: the limit, or less where
    // a jerk-limited ramp to the fastest programmed feed F would not reach
    // it (a ramp's peak acceleration is √(F J)); then halved while that
    // shortens the motion (a shorter window crawls through the corners'
    // slow-downs for less time), at most three times.
    let top_feed = problem
        .points
        .iter()
        .map(|p| path.feed_at(p.path.s) * problem.limits.feed_scale)
        .fold(0.0, Real::max);
    let ramp = (top_feed * settings.tip_jerk).sqrt();
    let mut acc = problem
        .limits
        .tip_acceleration
        .map_or(ramp, |a| a.min(ramp))
        .max(1e-6);
    let mut best = filtered_motion(problem, path, params, settings, &maximal, acc, &mut ws)?;
    for _ in 0..3 {
        if best.duration() <= 1.05 * maximal.duration() + best.window {
            break;
        }
        acc *= 0.5;
        match filtered_motion(problem, path, params, settings, &maximal, acc, &mut ws) {
            Ok(m) if m.duration() < best.duration() => best = m,
            _ => break,
        }
    }
    Ok(best)
}

/// Stage (b) for the tip acceleration `acc` (A_b, m/s²): the window
/// `T = 4 A_b / J`, the caps, the rounds (module docs).
fn filtered_motion(
    problem: &Problem,
    path: &SmoothPath,
    params: &Params,
    settings: &JerkSettings,
    maximal: &Profile,
    acc: Real,
    ws: &mut Workspace,
) -> Result<Motion, ReadError> {
    let n = problem.points.len();
    let jerk = settings.tip_jerk;
    let mut caps = Caps::none(n);
    for (c, p) in caps.x.iter_mut().zip(&problem.points) {
        let t3 = p.path.tip[3].norm();
        if t3 > 0.0 {
            *c = (0.25 * jerk / t3).powf(2.0 / 3.0);
        }
    }
    for (c, p) in caps.u.iter_mut().zip(&problem.points) {
        let t1 = p.path.tip[1].norm();
        if t1 > 0.0 {
            *c = acc / t1;
        }
    }
    let window = (2.0 * acc / (0.5 * jerk)).max(settings.sample_time);
    let mut last_failure = 0.0;
    for round in 0..MAX_ROUNDS {
        let capped = plan_capped(problem, path, Some(&caps), ws)?;
        let timed = Timed::of(&capped);
        let total = capped.duration() + window;
        if !(total.is_finite() && total / settings.sample_time < MAX_SAMPLES) {
            return Err(ReadError {
                file: path.file().to_owned(),
                line: 0,
                reason: Reason::Workspace {
                    s: 0.0,
                    why: format!("the motion would last {total:.3e} s"),
                },
            });
        }
        let count = (total / settings.sample_time).ceil() as usize + 1;
        let samples: Vec<PathState> = (0..count)
            .map(|k| filtered(&timed, window, k as Real * settings.sample_time))
            .collect();
        // Every sample, and the motion as it crosses every grid point (a
        // corner's slow-down can be narrower than a sample's travel).
        let crossings = problem
            .points
            .iter()
            .map(|p| crossing(&timed, window, &samples, p.path.s));
        let mut failed = false;
        let mut lower_x = vec![Real::INFINITY; n];
        let mut shrink_x = vec![false; n];
        let mut lower_u = vec![0.0_f64; n];
        for state in samples.iter().copied().chain(crossings) {
            let c = check(path, params, problem, &state);
            if c.as_ref().is_ok_and(|c| c.passes(problem, jerk)) {
                continue;
            }
            failed = true;
            last_failure = state.s;
            // Lower caps: too fast for the speed limits or stage (a)'s
            // maximal curve at the state's s, ṡ² capped at what they allow
            // around s (below); else, at the grid points the window
            // averaged, ×0.8 on ṡ² for the forces or the jerk, and ×0.8 on
            // |s̈| for the acceleration, the jerk or the forces.
            let allowed = allowed_x(problem, path, params, maximal, state.s);
            let too_fast = state.speed * state.speed > allowed * (1.0 + 1e-6);
            let (acc_ok, other_ok) = c.as_ref().map_or((false, false), |c| {
                let l = &problem.limits;
                (
                    l.tip_acceleration
                        .is_none_or(|a| c.tip_acceleration <= a * (1.0 + 1e-6) + 1e-9),
                    c.forces.is_some() && c.tip_jerk <= jerk * (1.0 + 1e-6) + 1e-9,
                )
            });
            let (lo, hi) = (timed.at(state.t - window)[1], timed.at(state.t)[1]);
            let first = problem.points.partition_point(|p| p.path.s < lo);
            let end = problem.points.partition_point(|p| p.path.s <= hi);
            let region = first..end.max(first);
            let u_max = region
                .clone()
                .map(|i| capped.u[i].abs())
                .fold(0.0, Real::max)
                .max(MIN_ACCELERATION_CAP);
            if too_fast {
                // Around s, ṡ ≤ max(√allowed, |s' − s| / T) out to the
                // larger of T √allowed and one grid interval: stage (a) then
                // spends about 2 T there, so that a window of T sees the
                // allowed speed on average (a dip narrower than a grid
                // interval included); further out, later rounds cap where
                // the window still averages too fast.
                let spacing = path.length() / (n - 1) as Real;
                let reach = (window * allowed.sqrt()).max(1.01 * spacing);
                let first = problem
                    .points
                    .partition_point(|p| p.path.s < state.s - reach);
                let end = problem
                    .points
                    .partition_point(|p| p.path.s <= state.s + reach);
                for (x, p) in lower_x[first..end]
                    .iter_mut()
                    .zip(&problem.points[first..end])
                {
                    let v = (p.path.s - state.s).abs() / window;
                    *x = x.min(allowed.max(v * v));
                }
            }
            for i in region {
                if !too_fast && !other_ok {
                    shrink_x[i] = true;
                }
                if !(acc_ok && other_ok) {
                    lower_u[i] = lower_u[i].max(u_max);
                }
            }
        }
        // Once per round, however many states of a window failed.
        for i in 0..n {
            if lower_x[i].is_finite() {
                caps.x[i] = caps.x[i].min(lower_x[i] * 0.98);
            }
            if shrink_x[i] {
                caps.x[i] = 0.8 * caps.x[i].min(capped.x[i]);
            }
            if lower_u[i] > 0.0 {
                caps.u[i] = (0.8 * caps.u[i].min(lower_u[i])).max(MIN_ACCELERATION_CAP);
            }
        }
        if !failed {
            return Ok(Motion {
                maximal: maximal.clone(),
                capped,
                window,
                sample_time: settings.sample_time,
                samples,
                rounds: round + 1,
                jerk_limit: jerk,
            });
        }
    }
    Err(ReadError {
        file: path.file().to_owned(),
        line: path.line_at(last_failure),
        reason: Reason::Workspace {
            s: last_failure,
            why: "no jerk-limited motion within the limits".into(),
        },
    })
}

/// The state of the filtered motion when it crosses `s` (bisection in time
/// between the two samples around it; `s(t)` does not decrease).
fn crossing(timed: &Timed<'_>, window: Real, samples: &[PathState], s: Real) -> PathState {
    let k = samples.partition_point(|st| st.s < s);
    let Some(after) = samples.get(k) else {
        return samples
            .last()
            .copied()
            .unwrap_or(filtered(timed, window, 0.0));
    };
    if k == 0 || after.s == s {
        return *after;
    }
    let (mut a, mut b) = (samples[k - 1].t, after.t);
    for _ in 0..40 {
        let m = 0.5 * (a + b);
        if filtered(timed, window, m).s < s {
            a = m;
        } else {
            b = m;
        }
    }
    filtered(timed, window, b)
}

/// The largest `ṡ²` at `s` that the feed, the joint speeds and stage
/// (a)'s maximal curve (linear between its grid points) allow.
pub(crate) fn allowed_x(
    problem: &Problem,
    path: &SmoothPath,
    params: &Params,
    maximal: &Profile,
    s: Real,
) -> Real {
    let p = path.sample(s);
    let mut x = Real::INFINITY;
    let t1 = p.tip[1].norm();
    if t1 > 0.0 {
        x = x.min((path.feed_at(s) * problem.limits.feed_scale / t1).powi(2));
    }
    if let Ok(limbs) = inverse_kinematics(params, &p.task[0]) {
        let j0 = body_jacobians(params, &limbs, Model::Paper).inverse_jacobian;
        let q1 = (j0 * p.task[1]).amax();
        if q1 > 0.0 {
            x = x.min((problem.limits.joint_speed / q1).powi(2));
        }
    }
    let k = maximal
        .s
        .partition_point(|&g| g < s)
        .clamp(1, maximal.s.len() - 1);
    let (s0, s1) = (maximal.s[k - 1], maximal.s[k]);
    let u = if s1 > s0 {
        ((s - s0) / (s1 - s0)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    x.min(maximal.x[k - 1] + (maximal.x[k] - maximal.x[k - 1]) * u)
}

impl Motion {
    /// The duration from rest to rest (s).
    #[must_use]
    pub fn duration(&self) -> Real {
        self.samples.last().map_or(0.0, |s| s.t)
    }

    /// The path state at time `t` (s): the sample at or before it,
    /// advanced by its jerk; held at the last after the end.
    #[must_use]
    pub fn state(&self, t: Real) -> PathState {
        let Some(last) = self.samples.last() else {
            return PathState {
                t,
                s: 0.0,
                speed: 0.0,
                acceleration: 0.0,
                jerk: 0.0,
            };
        };
        if t >= last.t {
            return PathState {
                t,
                speed: 0.0,
                acceleration: 0.0,
                jerk: 0.0,
                ..*last
            };
        }
        let mut k = ((t / self.sample_time).floor().max(0.0) as usize).min(self.samples.len() - 1);
        // `t / h` can round below the time of the sample `t` is at: take
        // that sample itself, not the one before pushed on by its jerk.
        if self.samples.get(k + 1).is_some_and(|next| next.t <= t) {
            k += 1;
        }
        let p = self.samples[k];
        let tau = t - p.t;
        PathState {
            t,
            s: p.s
                + p.speed * tau
                + 0.5 * p.acceleration * tau * tau
                + p.jerk * tau * tau * tau / 6.0,
            speed: p.speed + p.acceleration * tau + 0.5 * p.jerk * tau * tau,
            acceleration: p.acceleration + p.jerk * tau,
            jerk: p.jerk,
        }
    }

    /// The head's reference at time `t` (s): `X_d = X(s)`, `Ẋ_d = X' ṡ`,
    /// `Ẍ_d = X'' ṡ² + X' s̈`.
    #[must_use]
    pub fn reference(&self, path: &SmoothPath, t: Real) -> Reference {
        path_reference(path, &self.state(t))
    }
}

/// The head's reference at the path state `st`: `X_d = X(s)`,
/// `Ẋ_d = X' ṡ`, `Ẍ_d = X'' ṡ² + X' s̈`.
#[must_use]
pub fn path_reference(path: &SmoothPath, st: &PathState) -> Reference {
    sample_reference(&path.sample(st.s.clamp(0.0, path.length())), st)
}

/// [`path_reference`] from the path's sample `p` at `st.s` (a caller that
/// needs the sample for more, the X/Y axes say, samples the path once).
#[must_use]
pub fn sample_reference(p: &super::geometry::PathSample, st: &PathState) -> Reference {
    let [x, x1, x2] = p.task;
    Reference {
        position: x,
        velocity: x1 * st.speed,
        acceleration: x2 * (st.speed * st.speed) + x1 * st.acceleration,
    }
}
