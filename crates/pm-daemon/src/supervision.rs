//! Supervision of a running loop beyond the frames' own checks (issue 40):
//! the following-error limit and the saturation watchdog, which stop a
//! loop that has gone unstable (an overloaded controller PC missing its
//! cycles, say) before a limb reaches its end stop.
//!
//! Both are evaluated on every Running cycle after the controller's step,
//! from that cycle's feedback, reference and status; a trip stops the
//! daemon as a **Fault** with its own reason, and the command of that very
//! cycle is already the safe one (it replaces the step's command: reaction
//! within one cycle). Both are allocation-free and cost an inverse
//! kinematics per cycle (the saturation watchdog's demand, a second one,
//! an inverse dynamics and a distribution, only while a limb is
//! saturated).
//!
//! * **Following error** (`[watchdog] following_error_m`, `following_error_tool_m`):
//!   the joint tracking error `max_i |d_i − d_d,i|`, measured lengths
//!   against the inverse kinematics of the reference, and the tool-tip
//!   error `|t(X) − t(X_d)|` (SPEC §7, the estimated pose against the
//!   reference at the tip of `[tool]`), as a drive's or a CNC's
//!   following-error limit. `0` turns a limit off.
//! * **Saturation** (`[watchdog] saturation_s`): a limb whose command has
//!   sat at its force limit for longer than this while the reference does
//!   not demand it: the reference's own inverse dynamics, `M(X_d) Ẍ_d +
//!   C(X_d, Ẋ_d) Ẋ_d + N(X_d)` (eq 23 on the controller's model, at the
//!   reference alone: a state that has run away must not raise the
//!   demand), distributed by minimum norm (eq 28) at `X_d`, is within that
//!   limb's limit. A reference that
//!   does demand the limit (a path too fast for the drives) saturates
//!   without tripping; the following-error limit still bounds where that
//!   leads. Counted in drive periods (feedback sequence), so frames that
//!   an overloaded loop skipped count as the time they are. `0` turns it
//!   off.

use crate::state::StopReason;
use pm_core::control::hybrid::Status;
use pm_core::distribution::minimum_norm;
use pm_core::dynamics::{Model, Wrench, body_jacobians, task_force};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::inverse_jacobian;
use pm_core::tool::{Tool, tool_tracking};
use pm_core::trajectory::Reference;
use pm_core::{JointVector, Params, Real, TaskVector};

/// The limits of [`Supervisor`] (from `[watchdog]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest joint tracking error `max_i |d_i − d_d,i|` (m); 0: off.
    pub following_error_m: Real,
    /// Largest tool-tip error `|t(X) − t(X_d)|` (m); 0: off.
    pub following_error_tool_m: Real,
    /// Periods a limb may stay saturated without the reference demanding
    /// it; 0: off.
    pub saturation_periods: u64,
    /// The dynamics model of the reference's demand (the controller's).
    pub model: Model,
    /// The tool of the tip error.
    pub tool: Tool,
}

/// What tripped, with the figure that did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trip {
    /// The joint error of `limb` (0–3) was `error` (m).
    Joint {
        /// Limb index 0–3.
        limb: usize,
        /// Its error `d − d_d` (m).
        error: Real,
    },
    /// The tool-tip error was `error` (m).
    Tool {
        /// `|t(X) − t(X_d)|` (m).
        error: Real,
    },
    /// `limb` (0–3) has been saturated for `periods` periods without the
    /// reference demanding it.
    Saturation {
        /// Limb index 0–3.
        limb: usize,
        /// Periods at the limit.
        periods: u64,
    },
}

impl Trip {
    /// The daemon's stop reason for this trip.
    #[must_use]
    pub const fn reason(self) -> StopReason {
        match self {
            Self::Joint { .. } | Self::Tool { .. } => StopReason::FollowingError,
            Self::Saturation { .. } => StopReason::Saturation,
        }
    }
}

impl core::fmt::Display for Trip {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Joint { limb, error } => {
                write!(f, "limb {} following error {error:.6} m", limb + 1)
            }
            Self::Tool { error } => write!(f, "tool-tip following error {error:.6} m"),
            Self::Saturation { limb, periods } => write!(
                f,
                "limb {} saturated for {periods} periods without the reference demanding it",
                limb + 1
            ),
        }
    }
}

/// The state of the saturation watchdog: the feedback sequence at which
/// each limb's current saturation began.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Supervisor {
    saturated_since: [Option<u64>; 4],
}

/// What the supervision reads of one Running cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// The feedback's sequence (drive periods).
    pub sequence: u64,
    /// The measured limb lengths `d` (m).
    pub lengths: JointVector,
    /// The reference of the step.
    pub reference: Reference,
    /// The estimated pose `X` ([`Status::task`]).
    pub task: TaskVector,
    /// Limbs whose command was saturated ([`Status::saturated`]).
    pub saturated: [bool; 4],
}

impl Cycle {
    /// The cycle of a step with feedback `sequence`, `lengths`, at the
    /// reference `reference`, that gave `status`.
    #[must_use]
    pub const fn new(
        sequence: u64,
        lengths: JointVector,
        reference: Reference,
        status: &Status,
    ) -> Self {
        Self {
            sequence,
            lengths,
            reference,
            task: status.task,
            saturated: status.saturated,
        }
    }
}

impl Supervisor {
    /// Checks one Running cycle (module docs) against `limits`, with the
    /// controller's model `params` and saturation `force_limit`. `None`
    /// if nothing tripped.
    pub fn check(
        &mut self,
        limits: &Limits,
        params: &Params,
        cycle: &Cycle,
        force_limit: &JointVector,
    ) -> Option<Trip> {
        following(limits, params, cycle)
            .or_else(|| self.saturation(limits, params, cycle, force_limit))
    }

    fn saturation(
        &mut self,
        limits: &Limits,
        params: &Params,
        cycle: &Cycle,
        force_limit: &JointVector,
    ) -> Option<Trip> {
        if limits.saturation_periods == 0 || !cycle.saturated.iter().any(|s| *s) {
            self.saturated_since = [None; 4];
            return None;
        }
        let demanded = demand(params, limits.model, &cycle.reference)
            .map(|tau| core::array::from_fn::<bool, 4, _>(|i| !(tau[i].abs() < force_limit[i])));
        for limb in 0..4 {
            // A demand that cannot be computed (a singular pose) counts as
            // no demand: the watchdog stays armed.
            let undemanded = cycle.saturated[limb] && !demanded.is_some_and(|d| d[limb]);
            if !undemanded {
                self.saturated_since[limb] = None;
                continue;
            }
            let since = *self.saturated_since[limb].get_or_insert(cycle.sequence);
            let periods = cycle.sequence.saturating_sub(since) + 1;
            if periods > limits.saturation_periods {
                return Some(Trip::Saturation { limb, periods });
            }
        }
        None
    }
}

/// The following-error limits (module docs). An inverse kinematics of the
/// reference that fails (the reference checks refuse such a reference
/// before it is stepped) skips the joint limit; a tip error that cannot be
/// computed trips the tool limit.
fn following(limits: &Limits, params: &Params, cycle: &Cycle) -> Option<Trip> {
    if limits.following_error_m > 0.0
        && let Ok(desired) = inverse_kinematics(params, &cycle.reference.position)
    {
        let error = cycle.lengths - desired.lengths;
        // A NaN error must trip: iamax may not pick it, so look for it.
        let limb = error
            .iter()
            .position(|e| e.is_nan())
            .unwrap_or_else(|| error.iamax());
        // `!(e <= limit)` trips on a NaN error as well.
        if !(error[limb].abs() <= limits.following_error_m) {
            return Some(Trip::Joint {
                limb,
                error: error[limb],
            });
        }
    }
    if limits.following_error_tool_m > 0.0 {
        let error = tool_tracking(&limits.tool, &cycle.task, &cycle.reference.position)
            .map_or(Real::NAN, |t| t.tip_error);
        if !(error <= limits.following_error_tool_m) {
            return Some(Trip::Tool { error });
        }
    }
    None
}

/// The limb forces the reference demands (module docs): its inverse
/// dynamics on `model`, distributed by minimum norm (eq 28) at `X_d`.
fn demand(params: &Params, model: Model, reference: &Reference) -> Option<JointVector> {
    let limbs = inverse_kinematics(params, &reference.position).ok()?;
    let bj = body_jacobians(params, &limbs, model);
    let force = task_force(
        &bj,
        &reference.velocity,
        &reference.acceleration,
        &Wrench::zero(),
    )
    .ok()?;
    minimum_norm(&inverse_jacobian(&limbs), &force).ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use pm_core::trajectory::paper_trajectory;

    fn limits() -> Limits {
        Limits {
            following_error_m: 1e-3,
            following_error_tool_m: 2e-3,
            saturation_periods: 5,
            model: Model::Exact,
            tool: Tool::default(),
        }
    }

    fn cycle(sequence: u64, lengths: JointVector, x: TaskVector) -> Cycle {
        Cycle {
            sequence,
            lengths,
            reference: Reference::hold(x),
            task: x,
            saturated: [false; 4],
        }
    }

    #[test]
    fn a_joint_error_beyond_the_limit_trips_and_names_its_limb() {
        let p = Params::paper();
        let x = paper_trajectory(0.3).position;
        let d = inverse_kinematics(&p, &x).unwrap().lengths;
        let lim = JointVector::repeat(2000.0);
        let mut s = Supervisor::default();
        assert_eq!(s.check(&limits(), &p, &cycle(1, d, x), &lim), None);
        let mut off = d;
        off[2] -= 0.9e-3;
        assert_eq!(s.check(&limits(), &p, &cycle(2, off, x), &lim), None);
        off[2] -= 0.2e-3;
        let trip = s.check(&limits(), &p, &cycle(3, off, x), &lim);
        match trip {
            Some(Trip::Joint { limb: 2, error }) => assert!((error + 1.1e-3).abs() < 1e-12),
            other => panic!("{other:?}"),
        }
        assert_eq!(trip.unwrap().reason(), StopReason::FollowingError);
        // A NaN length trips too, wherever it is; a limit of 0 is off.
        let mut nan = d;
        nan[3] = Real::NAN;
        assert!(matches!(
            s.check(&limits(), &p, &cycle(4, nan, x), &lim),
            Some(Trip::Joint { limb: 3, .. })
        ));
        let none = Limits {
            following_error_m: 0.0,
            ..limits()
        };
        assert_eq!(s.check(&none, &p, &cycle(5, off, x), &lim), None);
    }

    #[test]
    fn the_tool_tip_error_trips_beyond_its_limit_with_the_measured_lengths_exact() {
        // A tilt error δ of the estimated pose while the measured lengths
        // are the reference's exactly (so only the tool limit can trip):
        // the tip error is linear in δ for small δ, so 0.9 and 1.1 of the
        // limit are found by scaling one probe.
        let p = Params::paper();
        let x = paper_trajectory(0.0).position;
        let d = inverse_kinematics(&p, &x).unwrap().lengths;
        let lim = JointVector::repeat(2000.0);
        let l = limits();
        let tilted = |delta: Real| Cycle {
            task: x + TaskVector::new(0.0, delta, 0.0),
            ..cycle(1, d, x)
        };
        let probe = 1e-5;
        let per_radian = tool_tracking(&l.tool, &tilted(probe).task, &x)
            .unwrap()
            .tip_error
            / probe;
        // At least the tool's own lever L (the platform centre moves too).
        assert!(per_radian >= l.tool.length(), "{per_radian}");
        let mut s = Supervisor::default();
        let below = 0.9 * l.following_error_tool_m / per_radian;
        assert_eq!(s.check(&l, &p, &tilted(below), &lim), None);
        let above = 1.1 * l.following_error_tool_m / per_radian;
        match s.check(&l, &p, &tilted(above), &lim) {
            Some(Trip::Tool { error }) => {
                assert!(
                    (error / l.following_error_tool_m - 1.1).abs() < 0.01,
                    "{error}"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn saturation_trips_after_its_periods_unless_the_reference_demands_it() {
        let p = Params::paper();
        let x = paper_trajectory(0.0).position;
        let d = inverse_kinematics(&p, &x).unwrap().lengths;
        let l = Limits {
            following_error_m: 0.0,
            following_error_tool_m: 0.0,
            ..limits()
        };
        let lim = JointVector::repeat(2000.0);
        // Limb 2 saturated; the reference holds still, so it demands the
        // platform's weight, far below 2 kN on every limb.
        let at = |k: u64, saturated: bool, reference: Reference| Cycle {
            saturated: [false, saturated, false, false],
            reference,
            ..cycle(k, d, x)
        };
        let weight = Reference::hold(x);
        assert!(demand(&p, Model::Exact, &weight).unwrap().amax() < 1000.0);
        let mut s = Supervisor::default();
        for k in 10..15 {
            assert_eq!(s.check(&l, &p, &at(k, true, weight), &lim), None, "{k}");
        }
        let trip = s.check(&l, &p, &at(15, true, weight), &lim);
        assert_eq!(
            trip,
            Some(Trip::Saturation {
                limb: 1,
                periods: 6
            })
        );
        assert_eq!(trip.unwrap().reason(), StopReason::Saturation);
        // A cycle off the limit re-arms it; skipped frames count as time.
        let mut s = Supervisor::default();
        assert_eq!(s.check(&l, &p, &at(10, true, weight), &lim), None);
        assert_eq!(s.check(&l, &p, &at(11, false, weight), &lim), None);
        assert_eq!(s.check(&l, &p, &at(12, true, weight), &lim), None);
        assert!(s.check(&l, &p, &at(17, true, weight), &lim).is_some());
        // A reference whose own force needs limb 2's limit never trips: an
        // upward acceleration (the demand is affine in Ẍ_d at rest).
        let accelerating = |a: Real| Reference {
            acceleration: TaskVector::new(a, 0.0, 0.0),
            ..Reference::hold(x)
        };
        let rest = demand(&p, Model::Exact, &weight).unwrap()[1];
        let per_unit = demand(&p, Model::Exact, &accelerating(1.0)).unwrap()[1] - rest;
        let heavy = accelerating((2100.0 * rest.signum() - rest) / per_unit);
        assert!(demand(&p, Model::Exact, &heavy).unwrap()[1].abs() > 2000.0);
        let mut s = Supervisor::default();
        for k in 0..100 {
            assert_eq!(s.check(&l, &p, &at(k, true, heavy), &lim), None, "{k}");
        }
        // Off: never.
        let off = Limits {
            saturation_periods: 0,
            ..l
        };
        let mut s = Supervisor::default();
        for k in 0..100 {
            assert_eq!(s.check(&off, &p, &at(k, true, weight), &lim), None, "{k}");
        }
    }
}
