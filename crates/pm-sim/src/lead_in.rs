//! The entry from rest (issue 36): a jerk-limited lead-in before `t = 0`
//! for a reference whose first state moves.
//!
//! The paper's trajectory (eq 44) has a velocity at `t = 0` (`α̇ = π/3`
//! rad/s, a tool-tip speed of 0.92 m/s with the SPEC's 0.2 m tool) while
//! the platform starts at rest at `X_d(0)`: the first samples then command
//! a force step (`τ₁ ≈ 2088 N`, `τ₃ ≈ −1912 N`, at the 2 kN saturation).
//! The lead-in starts the run at rest `t_L` earlier and arrives at
//! `X_d(0)`, `Ẋ_d(0)`, `Ẍ_d(0)` exactly at `t = 0` with a bounded jerk;
//! from `t = 0` on the run follows the reference itself.
//!
//! ## The time warp
//! On `[−t_L, 0]` the reference is followed along its own path at a warped
//! time `σ(t)`: `X(t) = X_d(σ)`, `Ẋ = X_d'(σ) σ̇`,
//! `Ẍ = X_d''(σ) σ̇² + X_d'(σ) σ̈`, where `X_d' = Ẋ_d` and `X_d'' = Ẍ_d`
//! are the reference's own derivatives at `σ`. `σ̇` rises from 0 at `−t_L`
//! to 1 at 0 with `σ(0) = 0` and `σ̈(0) = 0`, so position, velocity and
//! acceleration are continuous at `t = 0`; the jerk is bounded, and like
//! the planner's it steps at the filter's corners (`σ⃛` is piecewise
//! constant: `A/T`, 0, `−A/T` up to `t = 0`, then 0). The reference is
//! evaluated at `σ ∈ [σ(−t_L), 0]`, negative times: it must be defined
//! there (eq 44 is, for every t); a reference that is not defined before
//! 0 needs a run without lead-in ([`Entry::Paper`]) or its own extension.
//!
//! ## σ from the planner's jerk filter
//! `σ` is the path motion of stage (b) of the tool-path planner
//! ([`crate::path::motion`]), with the same two functions: stage (a)'s
//! motion `ṡ_a` rises from 0 to 1 at the constant rate `A` over `1/A`,
//! then stays at 1 (the grid points `0`, `1/A`, `1/A + 2T`), and the
//! moving average over the window `T` gives `σ̇` from 0 to 1 with
//! `0 ≤ σ̈ ≤ A` (a trapezoid in time) and `|σ⃛| ≤ A / T`, at 1 with
//! `σ̈ = 0` at `t_L = 1/A + T` (and `σ⃛ = 0` after it); shifted so that
//! `σ(0) = 0`.
//!
//! ## A and T from the tool tip's limits
//! With `v = |ṫ(0)|` and `a = |ẗ(0)|` the reference's tool-tip speed and
//! acceleration at 0 (SPEC §7's tip of the scenario's tool), the tip's jerk
//! during the lead-in is `t⃛ = t_d''' σ̇³ + 3 t_d'' σ̇ σ̈ + t_d' σ⃛`. The
//! window is `T = 2 a_tip / J` and the ramp
//! `1/A = max(v / a_tip, 12 a / J, T)`, so that the tangential part
//! `v σ⃛ ≤ v A / T` stays within `J / 2` (the planner's share, its
//! `T = 4 A_b / J` for a filter that sees both signs of `s̈`), the
//! curvature part `3 a A` within `J / 4`, and the warp's tangential
//! acceleration `v σ̈ ≤ v A` within `a_tip` (on top of the reference's
//! own, scaled by `σ̇² ≤ 1`); the last quarter of `J` is left for the
//! reference's own tip jerk, and the ramp is at least one window long.
//! These bounds use the reference's state at 0 for all of
//! `[σ(−t_L), 0]`, a lead-in much shorter than the reference's own time
//! scale (for eq 44, σ spans 0.27 s of its 3.14 s period).
//!
//! With the defaults ([`DEFAULT_TIP_ACCELERATION`] 2 m/s²,
//! [`DEFAULT_TIP_JERK`] 50 m/s³) eq 44 gets `T = 0.08 s`, `1/A = 0.46 s`,
//! `t_L = 0.54 s`. A reference at rest at 0 (`Ẋ_d(0) = Ẍ_d(0) = 0`, as
//! the machine-tool tests and the planned tool paths are) needs no warp:
//! its lead-in is empty, `t_L = 0`.

use crate::path::motion::{DEFAULT_TIP_JERK, Timed, filtered};
use pm_core::pose::pose;
use pm_core::tool::{Tool, tool_tip};
use pm_core::trajectory::Reference;
use pm_core::{KinematicsError, Real, TaskVector, Vec3};
use std::borrow::Cow;

/// The default tool-tip acceleration limit of the lead-in (m/s²): 2 m/s²,
/// a machining centre's path acceleration (0.2 g), well inside the head's
/// drives at eq 44's pose.
pub const DEFAULT_TIP_ACCELERATION: Real = 2.0;

/// The lead-in's tool-tip limits (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeadInLimits {
    /// The warp's tangential tip acceleration `a_tip` (m/s²).
    pub tip_acceleration: Real,
    /// The tip jerk limit `J` (m/s³).
    pub tip_jerk: Real,
}

impl Default for LeadInLimits {
    /// [`DEFAULT_TIP_ACCELERATION`] and the planner's [`DEFAULT_TIP_JERK`].
    fn default() -> Self {
        Self {
            tip_acceleration: DEFAULT_TIP_ACCELERATION,
            tip_jerk: DEFAULT_TIP_JERK,
        }
    }
}

/// How a run enters its reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Entry {
    /// From rest through a [`LeadIn`] with these limits (empty for a
    /// reference at rest at 0).
    LeadIn(LeadInLimits),
    /// As the paper does: at rest at `X_d(0)`, straight into the
    /// reference at `t = 0` (a force step if it moves there).
    Paper,
}

impl Default for Entry {
    /// The lead-in with the default limits.
    fn default() -> Self {
        Self::LeadIn(LeadInLimits::default())
    }
}

impl Entry {
    /// The names [`Self::parse`] reads: `lead-in`, `paper`.
    pub const NAMES: [&'static str; 2] = ["lead-in", "paper"];

    /// `"lead-in"` or `"paper"`.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        match self {
            Self::LeadIn(_) => "lead-in",
            Self::Paper => "paper",
        }
    }

    /// `lead-in` (with the default limits) or `paper`.
    ///
    /// # Errors
    /// A message naming the choices for any other text.
    pub fn parse(text: &str) -> Result<Self, String> {
        match text.trim() {
            "lead-in" => Ok(Self::default()),
            "paper" => Ok(Self::Paper),
            other => Err(format!(
                "unknown entry `{other}` (one of {})",
                Self::NAMES.join(", ")
            )),
        }
    }
}

/// Why no lead-in could be built.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LeadInError {
    /// A limit is not finite and positive.
    #[error("lead-in {name} {value}: must be finite and > 0")]
    Limit {
        /// `tip_acceleration` or `tip_jerk`.
        name: &'static str,
        /// The value given.
        value: Real,
    },
    /// The reference's state at 0 is not finite.
    #[error("lead-in: the reference at t = 0 is not finite")]
    NotFinite,
    /// The reference's pose at 0 has no tool tip.
    #[error("lead-in: the reference at t = 0: {0}")]
    Pose(KinematicsError),
    /// The lead-in's times are not finite (limits far too small for the
    /// reference's speed).
    #[error("lead-in: a duration of {0} s")]
    Duration(Real),
}

/// The warped time at one time of the lead-in: `σ` (s), `σ̇`, `σ̈` (1/s),
/// `σ⃛` (1/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Warp {
    /// `σ` (s): the reference's time being followed.
    pub time: Real,
    /// `σ̇`.
    pub rate: Real,
    /// `σ̈` (1/s).
    pub acceleration: Real,
    /// `σ⃛` (1/s²).
    pub jerk: Real,
}

/// The stage (a) motion and filter of a non-empty lead-in.
#[derive(Debug, Clone, PartialEq)]
struct Ramp {
    /// `ṡ_a` from 0 to 1 over `1/A`, then 1.
    timed: Timed<'static>,
    /// The filter window `T` (s).
    window: Real,
    /// `1/A` (s).
    ramp_time: Real,
    /// `t_L = 1/A + T` (s).
    duration: Real,
    /// The filtered position at `t_L`, subtracted so that `σ(0) = 0`.
    offset: Real,
}

/// A jerk-limited lead-in from rest into a reference (module docs): built
/// once from the reference's state at 0 (allocates), evaluated without
/// allocating.
///
/// ```
/// use pm_sim::lead_in::{LeadIn, LeadInLimits};
/// use pm_core::tool::Tool;
/// use pm_core::trajectory::paper_trajectory;
/// let lead_in = LeadIn::new(&paper_trajectory(0.0), &Tool::default(), &LeadInLimits::default())?;
/// assert!(lead_in.duration() > 0.5 && lead_in.duration() < 0.6);
/// let rest = lead_in.reference(&paper_trajectory, -lead_in.duration());
/// assert_eq!(rest.velocity, pm_core::TaskVector::zeros());
/// # Ok::<(), pm_sim::lead_in::LeadInError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct LeadIn {
    ramp: Option<Ramp>,
}

impl LeadIn {
    /// No lead-in (`t_L = 0`): the paper's entry.
    #[must_use]
    pub const fn none() -> Self {
        Self { ramp: None }
    }

    /// The lead-in into a reference whose state at `t = 0` is `start`, for
    /// the tip of `tool` under `limits` (module docs); empty if `start` is
    /// at rest (zero velocity and acceleration).
    ///
    /// # Errors
    /// [`LeadInError::Limit`] for a limit that is not finite and positive,
    /// [`LeadInError::NotFinite`] for a non-finite `start`,
    /// [`LeadInError::Pose`] if its pose has no tip,
    /// [`LeadInError::Duration`] if the times overflow.
    pub fn new(start: &Reference, tool: &Tool, limits: &LeadInLimits) -> Result<Self, LeadInError> {
        let (a_tip, jerk) = (limits.tip_acceleration, limits.tip_jerk);
        for (name, value) in [("tip_acceleration", a_tip), ("tip_jerk", jerk)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(LeadInError::Limit { name, value });
            }
        }
        let finite = |v: &TaskVector| v.iter().all(|x| x.is_finite());
        if !(finite(&start.position) && finite(&start.velocity) && finite(&start.acceleration)) {
            return Err(LeadInError::NotFinite);
        }
        if start.velocity == TaskVector::zeros() && start.acceleration == TaskVector::zeros() {
            return Ok(Self::none());
        }
        let (v, a) = tip_speed_and_acceleration(tool, start)?;
        let window = 2.0 * a_tip / jerk;
        let ramp_time = (v / a_tip).max(12.0 * a / jerk).max(window);
        let duration = ramp_time + window;
        if !(duration.is_finite() && ramp_time.recip().is_finite()) {
            return Err(LeadInError::Duration(duration));
        }
        let rate = ramp_time.recip();
        let timed = Timed::new(
            Cow::Owned(vec![0.0, 0.5 * ramp_time, 0.5 * ramp_time + 2.0 * window]),
            Cow::Owned(vec![0.0, ramp_time, ramp_time + 2.0 * window]),
            Cow::Owned(vec![0.0, 1.0, 1.0]),
            Cow::Owned(vec![rate, 0.0, 0.0]),
        );
        let offset = filtered(&timed, window, duration).s;
        Ok(Self {
            ramp: Some(Ramp {
                timed,
                window,
                ramp_time,
                duration,
                offset,
            }),
        })
    }

    /// [`Self::new`] for `reference`'s state at 0.
    ///
    /// # Errors
    /// As [`Self::new`].
    pub fn for_reference<F: Fn(Real) -> Reference + ?Sized>(
        reference: &F,
        tool: &Tool,
        limits: &LeadInLimits,
    ) -> Result<Self, LeadInError> {
        Self::new(&reference(0.0), tool, limits)
    }

    /// The lead-in's duration `t_L` (s): it starts at `−t_L`; 0 if empty.
    #[must_use]
    pub fn duration(&self) -> Real {
        self.ramp.as_ref().map_or(0.0, |r| r.duration)
    }

    /// Whether there is no lead-in (`t_L = 0`).
    #[must_use]
    pub const fn is_empty(&self) -> bool {
        self.ramp.is_none()
    }

    /// The filter window `T` (s; 0 if empty).
    #[must_use]
    pub fn window(&self) -> Real {
        self.ramp.as_ref().map_or(0.0, |r| r.window)
    }

    /// The ramp time `1/A` of stage (a)'s speed (s; 0 if empty).
    #[must_use]
    pub fn ramp_time(&self) -> Real {
        self.ramp.as_ref().map_or(0.0, |r| r.ramp_time)
    }

    /// The warped time at `t` (s): `σ = t`, `σ̇ = 1` from 0 on; at rest at
    /// `σ(−t_L)` before `−t_L` (at 0 for an empty lead-in).
    #[must_use]
    pub fn warp(&self, t: Real) -> Warp {
        if t >= 0.0 {
            return Warp {
                time: t,
                rate: 1.0,
                acceleration: 0.0,
                jerk: 0.0,
            };
        }
        let Some(r) = &self.ramp else {
            return Warp {
                time: 0.0,
                rate: 0.0,
                acceleration: 0.0,
                jerk: 0.0,
            };
        };
        let st = filtered(&r.timed, r.window, t + r.duration);
        Warp {
            time: st.s - r.offset,
            rate: st.speed,
            acceleration: st.acceleration,
            jerk: st.jerk,
        }
    }

    /// The reference to follow at `t` (s): `reference(t)` from 0 on, the
    /// warped reference `X_d(σ)`, `Ẋ_d(σ) σ̇`, `Ẍ_d(σ) σ̇² + Ẋ_d(σ) σ̈`
    /// before (module docs), at rest at [`Self::start`] before `−t_L`.
    /// Calls `reference` once; allocates nothing.
    #[must_use]
    pub fn reference<F: Fn(Real) -> Reference + ?Sized>(
        &self,
        reference: &F,
        t: Real,
    ) -> Reference {
        if t >= 0.0 {
            return reference(t);
        }
        let w = self.warp(t);
        let r = reference(w.time);
        Reference {
            position: r.position,
            velocity: r.velocity * w.rate,
            acceleration: r.acceleration * (w.rate * w.rate) + r.velocity * w.acceleration,
        }
    }

    /// The pose the run starts at, at rest, at `−t_L`: `X_d(σ(−t_L))`
    /// (`X_d(0)` for an empty lead-in).
    #[must_use]
    pub fn start<F: Fn(Real) -> Reference + ?Sized>(&self, reference: &F) -> TaskVector {
        reference(self.warp(-self.duration()).time).position
    }
}

/// The tool tip's speed `|ṫ|` (m/s) and acceleration `|ẗ|` (m/s²) of
/// `start`: central differences of `t(X(h))` along its Taylor arc
/// `X(h) = X + Ẋ h + Ẍ h²/2`, exact up to the arc's third-order term
/// (`h` is 10⁻⁴ s, or less for a fast reference: they only size the
/// lead-in).
fn tip_speed_and_acceleration(tool: &Tool, start: &Reference) -> Result<(Real, Real), LeadInError> {
    let scale = 1.0_f64
        .max(start.velocity.amax())
        .max(start.acceleration.amax().sqrt());
    let h = 1e-4 / scale;
    let tip = |dt: Real| -> Result<Vec3, LeadInError> {
        let x = start.position + start.velocity * dt + start.acceleration * (0.5 * dt * dt);
        pose(&x)
            .map(|p| tool_tip(tool, &p))
            .map_err(LeadInError::Pose)
    };
    let (before, at, after) = (tip(-h)?, tip(0.0)?, tip(h)?);
    let speed = ((after - before) / (2.0 * h)).norm();
    let acceleration = ((after - 2.0 * at + before) / (h * h)).norm();
    Ok((speed, acceleration))
}

#[cfg(test)]
mod tests {
    use super::*;
    use pm_core::trajectory::paper_trajectory;

    fn eq44() -> LeadIn {
        LeadIn::new(
            &paper_trajectory(0.0),
            &Tool::default(),
            &LeadInLimits::default(),
        )
        .unwrap()
    }

    fn tip_at(lead_in: &LeadIn, t: Real) -> Vec3 {
        let x = lead_in.reference(&paper_trajectory, t).position;
        tool_tip(&Tool::default(), &pose(&x).unwrap())
    }

    #[test]
    fn it_starts_at_rest_and_arrives_on_the_reference_at_zero() {
        let lead_in = eq44();
        let t_l = lead_in.duration();
        assert!(t_l > 0.5 && t_l < 0.6, "{t_l}");
        let r0 = paper_trajectory(0.0);
        // 0⁻: the warp's formula, just before the reference takes over.
        let before = lead_in.reference(&paper_trajectory, -1e-14);
        for (got, want) in [
            (before.position, r0.position),
            (before.velocity, r0.velocity),
            (before.acceleration, r0.acceleration),
        ] {
            assert!((got - want).amax() <= 1e-12, "{got} vs {want}");
        }
        let w = lead_in.warp(-1e-14);
        assert!(w.time.abs() <= 1e-12 && (w.rate - 1.0).abs() <= 1e-12);
        assert!(w.acceleration.abs() <= 1e-12);
        // The jerk steps there, from the filter's −A/T to 0.
        let a_over_t = 1.0 / (lead_in.ramp_time() * lead_in.window());
        assert!((w.jerk + a_over_t).abs() <= 1e-9 * a_over_t, "{}", w.jerk);
        assert_eq!(lead_in.warp(0.0).jerk, 0.0);
        // At rest at −t_L and before it, at the start pose.
        let start = lead_in.start(&paper_trajectory);
        for t in [-t_l, -t_l - 1e-3, -t_l - 1.0] {
            let r = lead_in.reference(&paper_trajectory, t);
            assert_eq!(r.position, start);
            assert_eq!(r.velocity, TaskVector::zeros());
            assert_eq!(r.acceleration, TaskVector::zeros());
        }
        // From 0 on, the reference itself.
        assert_eq!(lead_in.reference(&paper_trajectory, 0.0), r0);
        assert_eq!(
            lead_in.reference(&paper_trajectory, 0.3),
            paper_trajectory(0.3)
        );
        // σ spans about a quarter of a second of eq 44 before 0.
        let sigma = lead_in.warp(-t_l).time;
        assert!(sigma > -0.3 && sigma < -0.25, "{sigma}");
    }

    /// Velocity and acceleration are the central differences of position
    /// and velocity over the whole lead-in and across both ends. Position
    /// and velocity are C³ and C² (σ⃛ is piecewise constant), so the
    /// velocity's differences at h = 1e-5 s are within `h² |X⃛| / 6` plus
    /// rounding (< 1e-8); the acceleration's at h = 1e-6 s within `h` times
    /// the jump of `Ẋ σ⃛` at the filter's corners (`|Ẋ| A / T` < 30 /s³):
    /// 1e-4.
    #[test]
    fn its_derivatives_are_the_finite_differences_of_its_position() {
        let lead_in = eq44();
        let t_l = lead_in.duration();
        let r = |t: Real| lead_in.reference(&paper_trajectory, t);
        let n = 2000;
        for k in 0..=n {
            let t = -t_l - 0.01 + (t_l + 0.02) * k as Real / n as Real;
            let h = 1e-5;
            let dv = (r(t + h).position - r(t - h).position) / (2.0 * h) - r(t).velocity;
            assert!(dv.amax() < 1e-8, "velocity at {t}: {dv}");
            let h = 1e-6;
            let da = (r(t + h).velocity - r(t - h).velocity) / (2.0 * h) - r(t).acceleration;
            assert!(da.amax() < 1e-4, "acceleration at {t}: {da}");
        }
    }

    /// The tool tip's jerk, third central differences of its position
    /// (h = 1 ms), stays within the limit over the whole lead-in, and its
    /// acceleration within `a_tip` plus the reference's own.
    #[test]
    fn the_tip_jerk_stays_within_the_limit() {
        let lead_in = eq44();
        let limits = LeadInLimits::default();
        let t_l = lead_in.duration();
        let h = 1e-3;
        let (mut jerk, mut acc) = (0.0_f64, 0.0_f64);
        let n = 4000;
        for k in 0..=n {
            let t = -t_l - 0.01 + (t_l + 0.02) * k as Real / n as Real;
            let p = |i: Real| tip_at(&lead_in, t + i * h);
            let j = (p(2.0) - p(1.0) * 2.0 + p(-1.0) * 2.0 - p(-2.0)) / (2.0 * h * h * h);
            let a = (p(1.0) - p(0.0) * 2.0 + p(-1.0)) / (h * h);
            jerk = jerk.max(j.norm());
            acc = acc.max(a.norm());
        }
        let own = {
            let (_, a) =
                tip_speed_and_acceleration(&Tool::default(), &paper_trajectory(0.0)).unwrap();
            a
        };
        assert!(jerk <= limits.tip_jerk, "tip jerk {jerk} m/s³");
        assert!(jerk >= 0.3 * limits.tip_jerk, "tip jerk {jerk} m/s³");
        assert!(
            acc <= limits.tip_acceleration + own,
            "tip acceleration {acc} m/s²"
        );
    }

    #[test]
    fn a_reference_at_rest_needs_no_lead_in() {
        let x = paper_trajectory(0.0).position;
        let lead_in = LeadIn::new(
            &Reference::hold(x),
            &Tool::default(),
            &LeadInLimits::default(),
        )
        .unwrap();
        assert!(lead_in.is_empty() && lead_in.duration() == 0.0);
        assert_eq!(lead_in.start(&paper_trajectory), x);
        assert_eq!(LeadIn::none().duration(), 0.0);
    }

    #[test]
    fn bad_inputs_are_refused() {
        let r = paper_trajectory(0.0);
        let tool = Tool::default();
        for (a, j, name) in [
            (Real::NAN, 50.0, "tip_acceleration"),
            (0.0, 50.0, "tip_acceleration"),
            (2.0, -1.0, "tip_jerk"),
            (2.0, Real::INFINITY, "tip_jerk"),
        ] {
            let limits = LeadInLimits {
                tip_acceleration: a,
                tip_jerk: j,
            };
            assert!(
                matches!(LeadIn::new(&r, &tool, &limits), Err(LeadInError::Limit { name: n, .. }) if n == name),
                "{a} {j}"
            );
        }
        let mut bad = r;
        bad.velocity[1] = Real::NAN;
        assert_eq!(
            LeadIn::new(&bad, &tool, &LeadInLimits::default()),
            Err(LeadInError::NotFinite)
        );
        let mut tilted = r;
        tilted.position[1] = 1.6;
        assert!(matches!(
            LeadIn::new(&tilted, &tool, &LeadInLimits::default()),
            Err(LeadInError::Pose(_))
        ));
        assert_eq!(Entry::parse("paper"), Ok(Entry::Paper));
        assert_eq!(Entry::parse("lead-in"), Ok(Entry::default()));
        assert!(Entry::parse("ramp").unwrap_err().contains("lead-in, paper"));
    }

    /// The paper's scenario with the default controller on both presets:
    /// no saturated sample over the lead-in and the first 0.1 s of eq 44,
    /// where the paper's entry saturates; over `[1, T]` both entries track
    /// alike.
    #[test]
    fn the_paper_run_starts_without_saturation() {
        use crate::scenario::{ControllerKind, GainSet, Preset, paper_scenario, run};
        use pm_core::Params;
        use pm_core::control::hybrid::HybridMode;
        let worst = |v: &[Real]| v.iter().fold(0.0_f64, |a, b| a.max(*b));
        for preset in [Preset::Ideal, Preset::Realistic] {
            let mut rms = Vec::new();
            for entry in [Entry::default(), Entry::Paper] {
                let mut s = paper_scenario(
                    ControllerKind::BpNetwork,
                    HybridMode::WrenchConsistent,
                    preset,
                    GainSet::Default,
                    Params::paper(),
                    1,
                )
                .unwrap();
                assert_eq!(s.entry, Entry::default(), "the default");
                s.entry = entry;
                let r = run(&s, |_| {}).unwrap();
                let ts = s.controller.sample_time;
                let early = r.samples.iter().filter(|x| x.t < 0.1 - 1e-12);
                let saturated = early.filter(|x| x.status.saturated.contains(&true)).count();
                let lead = r.samples.iter().filter(|x| x.t < 0.0).count();
                let m = &r.metrics;
                assert!(
                    r.stopped.is_none() && m.stable,
                    "{preset:?} {entry:?}: {m:?}"
                );
                assert_eq!(r.samples.len(), lead + 5000);
                match entry {
                    Entry::LeadIn(_) => {
                        assert_eq!(saturated, 0, "{preset:?}: {m:?}");
                        assert_eq!(lead, 538, "⌈t_L / T_s⌉");
                        let first = r.samples[0];
                        assert!(first.t < -0.537 && (first.t + lead as Real * ts).abs() < 1e-12);
                        assert_eq!(first.reference.velocity, TaskVector::zeros());
                        assert!(worst(&m.peak_force) < 1000.0, "{:?}", m.peak_force);
                    }
                    Entry::Paper => {
                        assert!(saturated > 0, "{preset:?}: {m:?}");
                        assert_eq!(lead, 0);
                    }
                }
                rms.push(worst(&m.joint_rms_1_5));
            }
            let (lead_in, paper) = (rms[0], rms[1]);
            assert!(
                lead_in.is_finite()
                    && paper.is_finite()
                    && lead_in < 3.0 * paper
                    && paper < 3.0 * lead_in,
                "{preset:?}: worst joint RMS [1,T] {lead_in:e} (lead-in) vs {paper:e} (paper)"
            );
            eprintln!(
                "{preset:?}: worst joint RMS [1,T] {lead_in:e} (lead-in) vs {paper:e} (paper)"
            );
        }
    }
}
