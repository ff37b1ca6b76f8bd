//! Feed override and feed hold on a planned motion (issue 36): what the
//! operator of a CNC turns and presses, applied along the path in real
//! time without re-planning and without allocation.
//!
//! ## Time scaling
//! The plan is a motion `s_p(τ)` in plan time τ (stage (b), [`Motion`]).
//! The operator's feed override `k` (0 to [`MAX_OVERRIDE`]) and feed hold
//! (`k = 0` until resumed) move plan time at the rate `r = dτ/dt`, so
//! `s(t) = s_p(τ(t))` and, with `v, a, j` the plan's `ṡ_p, s̈_p, s⃛_p` at τ,
//!
//! `ṡ = v r`, `s̈ = a r² + v ṙ`, `s⃛ = j r³ + 3 a r ṙ + v r̈`.
//!
//! The head stays on the geometry `X(s)` whatever `r` does: only the
//! timing changes. At `k = 1` throughout, `r = 1` and the motion is the
//! plan's sample for sample (plan time is counted in whole samples).
//!
//! ## The rate's profile
//! `r` follows the target (`k`, or 0 in a hold) as the planner's stage (b)
//! makes its jerk-limited motion: a rate-limited `r_a` (`|ṙ_a| ≤ R`)
//! averaged over a window `T`, here on the controller's samples:
//! `r_i = (1/N) Σ_{j<N} r_a(i − j)`, `N = T/h`, so that `|ṙ| ≤ R` and
//! `|r̈| ≤ 2R/T`. `R` is set so that at the plan's top tip speed `v_max`
//! the override's tangential acceleration `v_max R` is
//! [`FeedSettings::acceleration`], and `T` so that its jerk is
//! [`FeedSettings::jerk`] (a quarter of the plan's tip jerk limit, the
//! share stage (b) leaves free: it keeps the tangential jerk about J/2 and
//! `ṡ³|t'''|` below J/4). A hold from the steady tip speed `V` at the rate
//! `r` (the plan's tip speed `V/r`) therefore stops in the distance of a
//! jerk-limited stop with the acceleration `A = (V/r) R` and the jerk
//! `A/T`, `V (V/A + A/J)/2 = V (r/R + T)/2` ([`FeedPlan::stop_distance`]).
//!
//! ## What the override may not break
//! Computed once for the plan ([`FeedPlan::new`]), at every sample of the
//! plan:
//! * whether a change of `r` there keeps the plan's limits: the states
//!   with `r = 1` and `(ṙ, r̈)` at the four corners of `[−R, R] × [−2R/T,
//!   2R/T]` all pass stage (b)'s check (feed, joint speeds, tip
//!   acceleration and jerk, the four drive forces through the model and
//!   pm-core's bounded distribution). The checked quantities are affine in
//!   `(ṙ, r̈)` at a given `r` and the admissible sets convex, so the
//!   corners cover the box. Where a corner fails (a corner's braking at a
//!   force or acceleration limit), a change waits: an override change or a
//!   hold requested there takes effect once the window it would act over
//!   is clear of such samples;
//! * the largest `r` (1 to [`MAX_OVERRIDE`], by bisection) whose corner
//!   states pass and whose speed `r v` lies below the maximal path-speed
//!   curve of stage (a) planned for the largest override's feed
//!   ([`super::topp::Limits::feed_scale`]): the override never asks more
//!   than the machine's limits allow. A larger override is cut there,
//!   early enough for the rate limit: the cap on `r_a` is the least of
//!   these over the window ahead, relaxed backwards by `R h / k_max` per
//!   sample (plan time runs at most `k_max` times real time).
//!
//! Below 100 % the accelerations `a r²` and the jerk `j r³` only shrink, so
//! `r ≤ 1` is admissible wherever the plan is; the corner states at
//! `r = 1` bound those below it for the acceleration and the jerk. The
//! suite checks the executed states of override and hold runs against the
//! plan's limits independently (crates/pm-sim/tests/feed.rs).

use super::Plan;
use super::motion::{Motion, PathState, allowed_x, check};
use super::reader::ReadError;
use super::topp::{Limits, Problem, Profile, Workspace, plan_capped};
use pm_core::{Params, Real};

/// The largest feed override (150 %).
pub const MAX_OVERRIDE: Real = 1.5;

/// The default tangential tip acceleration of an override change or a
/// hold at the plan's top speed (m/s²): a third of the planner's default
/// tip acceleration ([`super::topp::DEFAULT_TIP_ACCELERATION`]), the room
/// stage (b)'s filter leaves on a straight.
pub const DEFAULT_FEED_ACCELERATION: Real = 1.0;

/// Bisection steps of the largest admissible `r` (resolution
/// `(k_max − 1) / 2⁶` ≈ 0.8 %).
const BISECTIONS: usize = 6;

/// The most samples the rate's window may have.
const MAX_WINDOW: usize = 10_000;

/// The feed override's and the hold's profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedSettings {
    /// The tangential tip acceleration of a change at the plan's top
    /// speed (m/s², > 0).
    pub acceleration: Real,
    /// Its tip jerk (m/s³, > 0); `None`: a quarter of the plan's tip jerk
    /// limit.
    pub jerk: Option<Real>,
}

impl Default for FeedSettings {
    fn default() -> Self {
        Self {
            acceleration: DEFAULT_FEED_ACCELERATION,
            jerk: None,
        }
    }
}

/// What an override may do along a plan (module docs), built once.
#[derive(Debug, Clone, PartialEq)]
pub struct FeedPlan {
    sample_time: Real,
    /// R (1/s).
    rate: Real,
    /// N (samples).
    window: usize,
    /// The look-ahead in plan samples: `k_max (N + 2)`.
    lookahead: usize,
    /// The cap on `r_a` at each plan sample.
    cap: Vec<Real>,
    /// `blocked[k]`: samples in `[0, k)` where a change would break a limit.
    blocked: Vec<u32>,
    /// The plan's top tip speed (m/s).
    top_speed: Real,
}

/// A state of `motion` at plan time τ with the rate `r`, `ṙ`, `r̈` (module
/// docs).
fn scaled(p: &PathState, t: Real, r: Real, r_dot: Real, r_ddot: Real) -> PathState {
    let (v, a, j) = (p.speed, p.acceleration, p.jerk);
    PathState {
        t,
        s: p.s,
        speed: v * r,
        acceleration: a * r * r + v * r_dot,
        jerk: j * r * r * r + 3.0 * a * r * r_dot + v * r_ddot,
    }
}

impl FeedPlan {
    /// The override's limits along `plan` for the controller's model
    /// `params` (module docs).
    ///
    /// # Errors
    /// [`ReadError`] (line 0) for settings out of range; the planner's
    /// errors of the largest override's maximal curve.
    pub fn new(plan: &Plan, params: &Params, settings: &FeedSettings) -> Result<Self, ReadError> {
        let file = plan.path.file();
        let bad = |why: &str| ReadError::setting(file, why);
        let motion = &plan.motion;
        let jerk = settings.jerk.unwrap_or(0.25 * motion.jerk_limit);
        if !(settings.acceleration.is_finite() && settings.acceleration > 0.0) {
            return Err(bad(
                "the feed override's acceleration must be finite and > 0",
            ));
        }
        if !(jerk.is_finite() && jerk > 0.0) {
            return Err(bad("the feed override's jerk must be finite and > 0"));
        }
        let h = motion.sample_time;
        let samples = &motion.samples;
        let top_speed = samples
            .iter()
            .map(|st| plan.path.sample(st.s).tip[1].norm() * st.speed)
            .fold(0.0, Real::max);
        let rate = if top_speed > 0.0 {
            settings.acceleration / top_speed
        } else {
            1.0 / h
        };
        let window = ((settings.acceleration / jerk / h).round() as usize).clamp(1, MAX_WINDOW);
        let curvature = 2.0 * rate / (window as Real * h);
        let limits = Limits {
            feed_scale: MAX_OVERRIDE * plan.problem.limits.feed_scale,
            ..plan.problem.limits
        };
        let fast = Problem::new(&plan.path, params, &limits, plan.problem.points.len())?;
        let fast_maximal = plan_capped(&fast, &plan.path, None, &mut Workspace::default())?;
        let passes = |problem: &Problem, maximal: &Profile, st: &PathState, r: Real| {
            let allowed = allowed_x(problem, &plan.path, params, maximal, st.s);
            let v = st.speed * r;
            if v * v > allowed * (1.0 + 1e-6) + 1e-12 {
                return false;
            }
            [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)]
                .iter()
                .all(|&(a, b)| {
                    let state = scaled(st, st.t, r, a * rate, b * curvature);
                    check(&plan.path, params, problem, &state)
                        .is_ok_and(|c| c.passes(problem, motion.jerk_limit))
                })
        };
        let n = samples.len();
        let mut largest = vec![1.0; n];
        let mut blocked = vec![0u32; n + 1];
        for (k, st) in samples.iter().enumerate() {
            let free = passes(&plan.problem, &motion.maximal, st, 1.0);
            blocked[k + 1] = blocked[k] + u32::from(!free);
            if !free {
                continue;
            }
            if passes(&fast, &fast_maximal, st, MAX_OVERRIDE) {
                largest[k] = MAX_OVERRIDE;
                continue;
            }
            let (mut lo, mut hi) = (1.0, MAX_OVERRIDE);
            for _ in 0..BISECTIONS {
                let mid = 0.5 * (lo + hi);
                if passes(&fast, &fast_maximal, st, mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            largest[k] = lo;
        }
        let lookahead = (MAX_OVERRIDE * (window + 2) as Real).ceil() as usize;
        // The least over the window ahead, then relaxed backwards at the
        // rate limit (module docs).
        let mut cap = sliding_min(&largest, lookahead);
        let relax = rate * h / MAX_OVERRIDE;
        for k in (0..n.saturating_sub(1)).rev() {
            cap[k] = cap[k].min(cap[k + 1] + relax);
        }
        Ok(Self {
            sample_time: h,
            rate,
            window,
            lookahead,
            cap,
            blocked,
            top_speed,
        })
    }

    /// R, the rate limit of `r` (1/s).
    #[must_use]
    pub const fn rate(&self) -> Real {
        self.rate
    }

    /// T, the window of the rate's average (s).
    #[must_use]
    pub fn window(&self) -> Real {
        self.window as Real * self.sample_time
    }

    /// The plan's top tip speed (m/s).
    #[must_use]
    pub const fn top_speed(&self) -> Real {
        self.top_speed
    }

    /// The cap on the override at plan sample `k` (1 to [`MAX_OVERRIDE`]).
    #[must_use]
    pub fn cap(&self, k: usize) -> Real {
        self.cap
            .get(k.min(self.cap.len().saturating_sub(1)))
            .copied()
            .unwrap_or(1.0)
    }

    /// Whether a change of the rate may start at plan sample `k`: no sample
    /// where it would break a limit in the window it acts over.
    #[must_use]
    pub fn free(&self, k: usize) -> bool {
        let n = self.blocked.len() - 1;
        let (a, b) = (k.min(n), (k + self.lookahead + 1).min(n));
        self.blocked[b] == self.blocked[a]
    }

    /// The share of the plan's samples where a change waits.
    #[must_use]
    pub fn blocked_share(&self) -> Real {
        let n = self.blocked.len() - 1;
        Real::from(self.blocked[n]) / (n.max(1) as Real)
    }

    /// The distance (m) of a hold from the steady tip speed `speed` (m/s)
    /// at the rate `r`: a jerk-limited stop with the acceleration
    /// `A = (speed / r) R` and the jerk `A / T`, `speed (speed/A + A/J) / 2`
    /// (module docs).
    #[must_use]
    pub fn stop_distance(&self, speed: Real, r: Real) -> Real {
        0.5 * speed * (r / self.rate + self.window())
    }
}

/// `out[k] = min(values[k..=k + len])`.
fn sliding_min(values: &[Real], len: usize) -> Vec<Real> {
    let n = values.len();
    let mut out = vec![0.0; n];
    let mut queue = std::collections::VecDeque::with_capacity(len + 2);
    for k in (0..n).rev() {
        while queue
            .back()
            .is_some_and(|&j: &usize| values[j] >= values[k])
        {
            queue.pop_back();
        }
        queue.push_back(k);
        while queue.front().is_some_and(|&j| j > k + len) {
            queue.pop_front();
        }
        out[k] = queue.front().map_or(values[k], |&j| values[j]);
    }
    out
}

/// Why an override was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FeedError {
    /// Not a number in `[0, MAX_OVERRIDE]`.
    #[error("the feed override must be 0 to 150 %, got {0} %")]
    Override(Real),
}

/// The override's and the hold's state along a plan: the caller-owned
/// workspace of a [`FeedPlan`] (allocated once, [`Feed::new`]; advancing
/// it allocates nothing).
#[derive(Debug, Clone, PartialEq)]
pub struct Feed {
    /// Plan time in samples (whole at 100 %: the plan's own samples).
    steps: Real,
    /// `r_a` of the last `N + 2` samples, a ring.
    history: Vec<Real>,
    /// The newest entry of `history`.
    head: usize,
    rate: [Real; 3],
    target: Real,
    hold: bool,
}

impl Feed {
    /// At the start of `plan` (at rest) with the override `fraction`
    /// (1: 100 %).
    ///
    /// # Errors
    /// [`FeedError::Override`] outside `[0, MAX_OVERRIDE]`.
    pub fn new(plan: &FeedPlan, fraction: Real) -> Result<Self, FeedError> {
        check_override(fraction)?;
        Ok(Self {
            steps: 0.0,
            history: vec![fraction; plan.window + 2],
            head: 0,
            rate: [fraction, 0.0, 0.0],
            target: fraction,
            hold: false,
        })
    }

    /// Back at the start of the plan (at rest) with the override
    /// `fraction`, no hold, without allocating; an override outside
    /// `[0, MAX_OVERRIDE]` keeps the one asked for before.
    pub fn restart(&mut self, fraction: Real) {
        if check_override(fraction).is_ok() {
            self.target = fraction;
        }
        self.history.fill(self.target);
        self.head = 0;
        self.steps = 0.0;
        self.rate = [self.target, 0.0, 0.0];
        self.hold = false;
    }

    /// Sets the override (1: 100 %); it takes effect along the rate's
    /// profile.
    ///
    /// # Errors
    /// [`FeedError::Override`] outside `[0, MAX_OVERRIDE]` (the override
    /// in effect stays).
    pub fn set_override(&mut self, fraction: Real) -> Result<(), FeedError> {
        check_override(fraction)?;
        self.target = fraction;
        Ok(())
    }

    /// The override asked for (1: 100 %).
    #[must_use]
    pub const fn override_fraction(&self) -> Real {
        self.target
    }

    /// Feed hold: stop on the path, jerk-limited.
    pub fn hold(&mut self) {
        self.hold = true;
    }

    /// Resume from a hold.
    pub fn resume(&mut self) {
        self.hold = false;
    }

    /// Whether a hold is asked for.
    #[must_use]
    pub const fn holding(&self) -> bool {
        self.hold
    }

    /// Whether a hold has stopped the motion.
    #[must_use]
    pub fn held(&self) -> bool {
        self.hold && self.rate[0] == 0.0
    }

    /// `[r, ṙ, r̈]` (1, 1/s, 1/s²).
    #[must_use]
    pub const fn rate(&self) -> [Real; 3] {
        self.rate
    }

    /// Plan time τ (s).
    #[must_use]
    pub fn plan_time(&self, motion: &Motion) -> Real {
        self.steps * motion.sample_time
    }

    /// Whether plan time has reached the motion's end.
    #[must_use]
    pub fn finished(&self, motion: &Motion) -> bool {
        self.plan_time(motion) >= motion.duration()
    }

    /// The path state now (at time `t`, s), the plan's at τ scaled by the
    /// rate (module docs).
    #[must_use]
    pub fn state(&self, motion: &Motion, t: Real) -> PathState {
        let p = motion.state(self.plan_time(motion));
        let [r, r_dot, r_ddot] = self.rate;
        scaled(&p, t, r, r_dot, r_ddot)
    }

    /// The feed sample now (at time `t`, s): the path state, the rate, the
    /// override and the hold.
    #[must_use]
    pub fn sample(&self, motion: &Motion, t: Real) -> FeedSample {
        FeedSample {
            state: self.state(motion, t),
            rate: self.rate,
            override_fraction: self.target,
            hold: match (self.hold, self.held()) {
                (_, true) => HOLD_HELD,
                (true, false) => HOLD_STOPPING,
                _ => HOLD_NONE,
            },
        }
    }

    fn past(&self, back: usize) -> Real {
        let len = self.history.len();
        self.history[(self.head + len - back % len) % len]
    }

    /// One sample on: the rate's next value toward the target within the
    /// rate limit, a change waiting where the plan has no room for it, the
    /// cap ahead kept; plan time advanced by the mean rate over the sample.
    pub fn advance(&mut self, plan: &FeedPlan) {
        let h = plan.sample_time;
        let k = self.steps.max(0.0) as usize;
        let goal = if self.hold { 0.0 } else { self.target };
        let now = self.past(0);
        let step = plan.rate * h;
        let mut next = now + (goal - now).clamp(-step, step);
        if next != now && !plan.free(k) {
            next = now;
        }
        let cap = plan.cap(k + MAX_OVERRIDE.ceil() as usize);
        if next > cap {
            next = cap.max(now - step);
        }
        let len = self.history.len();
        self.head = (self.head + 1) % len;
        self.history[self.head] = next;
        let n = plan.window;
        let mean = (0..n).map(|j| self.past(j)).sum::<Real>() / n as Real;
        let r_dot = (next - self.past(n)) / (n as Real * h);
        let r_ddot = ((next - now) - (self.past(n) - self.past(n + 1))) / (n as Real * h * h);
        // Whole samples at an unchanged rate of exactly 1 (module docs).
        let old = self.rate[0];
        self.steps += if old == 1.0 && mean == 1.0 {
            1.0
        } else {
            0.5 * (old + mean)
        };
        self.rate = [mean, r_dot, r_ddot];
    }
}

fn check_override(fraction: Real) -> Result<(), FeedError> {
    if (0.0..=MAX_OVERRIDE).contains(&fraction) {
        Ok(())
    } else {
        Err(FeedError::Override(fraction * 100.0))
    }
}

/// A scripted operator for a run in pm-sim (`pm-sim path --override
/// T:PERCENT,... --hold T:T,...`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FeedScript {
    /// `(t, fraction)`: the override from time t (s) on (1: 100 %).
    pub overrides: Vec<(Real, Real)>,
    /// `(t_hold, t_resume)` (s): feed holds.
    pub holds: Vec<(Real, Real)>,
}

/// [`FeedSample::hold`]: moving.
pub const HOLD_NONE: u32 = 0;
/// [`FeedSample::hold`]: a hold is stopping the motion.
pub const HOLD_STOPPING: u32 = 1;
/// [`FeedSample::hold`]: held on the path.
pub const HOLD_HELD: u32 = 2;

/// One sample of a scripted run's feed ([`trace`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedSample {
    /// The path state.
    pub state: PathState,
    /// `[r, ṙ, r̈]`.
    pub rate: [Real; 3],
    /// The override asked for (1: 100 %).
    pub override_fraction: Real,
    /// `HOLD_*`: moving, stopping in a hold, held.
    pub hold: u32,
}

impl FeedScript {
    /// Parses `--override`'s `T:PERCENT,...` (s, %).
    ///
    /// # Errors
    /// A message naming the entry: not two numbers, a time not finite and
    /// ≥ 0 or not increasing, an override outside 0–150 %.
    pub fn parse_overrides(text: &str) -> Result<Vec<(Real, Real)>, String> {
        let pairs = pairs(text, "T:PERCENT")?;
        for &(_, percent) in &pairs {
            check_override(percent / 100.0).map_err(|e| e.to_string())?;
        }
        Ok(pairs.into_iter().map(|(t, p)| (t, p / 100.0)).collect())
    }

    /// Parses `--hold`'s `T_HOLD:T_RESUME,...` (s).
    ///
    /// # Errors
    /// As [`Self::parse_overrides`]; a resume not after its hold.
    pub fn parse_holds(text: &str) -> Result<Vec<(Real, Real)>, String> {
        let pairs = pairs(text, "T_HOLD:T_RESUME")?;
        for &(a, b) in &pairs {
            if b <= a {
                return Err(format!("hold {a}:{b}: the resume must come after the hold"));
            }
        }
        if pairs.windows(2).any(|w| w[1].0 < w[0].1) {
            return Err("holds must not overlap".into());
        }
        Ok(pairs)
    }

    /// The override and the hold at time `t`.
    fn at(&self, t: Real) -> (Option<Real>, bool) {
        let over = self
            .overrides
            .iter()
            .take_while(|(at, _)| *at <= t)
            .last()
            .map(|(_, f)| *f);
        let hold = self.holds.iter().any(|&(a, b)| a <= t && t < b);
        (over, hold)
    }

    /// The last time something happens (s).
    fn last_event(&self) -> Real {
        let o = self.overrides.last().map_or(0.0, |o| o.0);
        let h = self.holds.last().map_or(0.0, |h| h.1);
        o.max(h)
    }
}

fn pairs(text: &str, form: &str) -> Result<Vec<(Real, Real)>, String> {
    let mut out: Vec<(Real, Real)> = Vec::new();
    for entry in text.split(',').map(str::trim).filter(|e| !e.is_empty()) {
        let parsed = entry.split_once(':').and_then(|(a, b)| {
            Some((
                a.trim().parse::<Real>().ok()?,
                b.trim().parse::<Real>().ok()?,
            ))
        });
        let Some((a, b)) = parsed.filter(|(a, b)| a.is_finite() && b.is_finite() && *a >= 0.0)
        else {
            return Err(format!("{entry:?}: expected {form} with a time ≥ 0 (s)"));
        };
        if out.last().is_some_and(|l| l.0 >= a) {
            return Err(format!("{entry:?}: the times must increase"));
        }
        out.push((a, b));
    }
    Ok(out)
}

/// Why a scripted feed cannot run.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TraceError {
    /// The script ends with the feed at 0 % or in a hold.
    #[error("the script leaves the feed stopped after {0} s: the program never ends")]
    NeverEnds(Real),
    /// The motion would last longer than the samples allowed.
    #[error("the scripted feed would run longer than {0} s")]
    TooLong(Real),
}

/// The feed of a run with `script` along `motion`, one sample per
/// `motion.sample_time` from t = 0 until plan time reaches the motion's
/// end (the last sample at rest there).
///
/// # Errors
/// [`TraceError`] if the script never lets the motion end.
pub fn trace(
    motion: &Motion,
    plan: &FeedPlan,
    script: &FeedScript,
) -> Result<Vec<FeedSample>, TraceError> {
    let last = script.last_event();
    let (final_override, final_hold) = script.at(Real::INFINITY);
    if final_hold || final_override == Some(0.0) {
        return Err(TraceError::NeverEnds(last));
    }
    let h = motion.sample_time;
    let slowest = script
        .overrides
        .iter()
        .map(|o| o.1)
        .filter(|f| *f > 0.0)
        .fold(1.0, Real::min);
    let limit = last + 2.0 * motion.duration() / slowest + 10.0;
    let mut feed = Feed::new(plan, 1.0).map_err(|_| TraceError::NeverEnds(0.0))?;
    let mut out = Vec::with_capacity((motion.duration() / h) as usize + 2);
    for i in 0.. {
        let t = i as Real * h;
        if t > limit {
            return Err(TraceError::TooLong(limit));
        }
        let (over, hold) = script.at(t);
        if let Some(f) = over {
            // The script's overrides are checked when parsed.
            let _ = feed.set_override(f);
        }
        if hold {
            feed.hold();
        } else {
            feed.resume();
        }
        out.push(feed.sample(motion, t));
        if feed.finished(motion) {
            break;
        }
        feed.advance(plan);
    }
    Ok(out)
}
