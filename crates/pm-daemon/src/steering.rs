//! The checks of what a steering client sends (issue 13): reference
//! samples (`pm/<prefix>/reference`), parameter updates
//! (`pm/<prefix>/parameters`) and requests (`pm/<prefix>/request`). Pure
//! functions, no allocation: the loop calls them at a cycle boundary and
//! puts a refusal, a [`Rejection`], into its status.
//!
//! ## Reference samples ([`check_reference`])
//! In order, the first failure refusing the sample:
//! 1. version ([`RejectionReason::Version`]; value: the frame's version);
//! 2. sequence newer than the last accepted one ([`RejectionReason::Sequence`];
//!    value: the sequence, limit: the last accepted);
//! 3. every value finite ([`RejectionReason::NotFinite`]; index: position
//!    0–2, velocity 3–5, acceleration 6–8);
//! 4. inverse kinematics of `X_d` exists ([`RejectionReason::Unreachable`]);
//! 5. every limb length inside `[stroke_min + margin, stroke_max − margin]`
//!    ([`RejectionReason::OutOfStroke`]; index: limb 1–4, value: the length,
//!    limit: the bound it crossed);
//! 6. `|Ẋ_d,j| ≤ max_velocity_j` ([`RejectionReason::VelocityLimit`]; index:
//!    coordinate 0–2);
//! 7. `|Ẍ_d,j| ≤ max_acceleration_j` ([`RejectionReason::AccelerationLimit`]);
//! 8. continuity with the reference in effect (the last accepted sample, or
//!    the held start pose before any): `|X_d,j − X_last,j| ≤ max_velocity_j ·
//!    Δt + continuity_tolerance_j`, `Δt` the time between the two samples'
//!    timestamps (0 for the first sample, which must therefore start at
//!    the held pose; a planner reads it from the cycle frames'
//!    `reference_position`) ([`RejectionReason::Discontinuous`]; value: the
//!    step, limit: the allowed step).
//!
//! ## Parameter updates ([`parameter_tuning`])
//! Version, defined group bits (and a defined
//! [`ParameterUpdate::friction_enabled`]) and an increasing sequence are
//! checked here; the values by pm-core's own validation
//! ([`pm_core::control::hybrid::HybridController::retune`]): a group out of
//! range, or one that does not fit the running position law (PID gains for
//! the BP-network controller, BP-network settings for the PID), refuses the
//! whole update with [`RejectionReason::InvalidParameter`] and the group's
//! `PARAM_*` bit as index. The daemon drains the service at the start of a
//! cycle (a cycle boundary); an accepted update's command of that cycle is
//! the old parameters' (and, on the absorbed state, the new ones'), and the
//! new parameters act from the next cycle on ([`pm_core::control::tuning`]:
//! bumpless). In Init and Ready an update takes effect at the run's first
//! step; in SafeStop and Fault it is refused ([`RejectionReason::WrongState`],
//! index: the state), since the controller does not step and a clear
//! resets it.
//!
//! ## Requests ([`decide_request`])
//! Enable, clear and stop, as the state machine's docs describe
//! ([`crate::state`], *Steering requests*), with `[remote]` deciding what a
//! client may do. Feed hold and resume (issue 36) are always allowed, as a
//! CNC's buttons are; the daemon refuses them with
//! [`RejectionReason::NoPath`] when the reference is not a part program.
//!
//! ## The feed override ([`PARAM_FEED_OVERRIDE`])
//! A group of its own in the parameter update, 0–150 % (else
//! [`RejectionReason::InvalidParameter`] with the group bit as index and
//! the value), refused with [`RejectionReason::NoPath`] without a part
//! program; all or nothing with the controller's groups of the same update
//! (the controller's validation runs first). It takes effect along the path
//! from the next cycle (`pm_sim::path::feed`).
//!
//! **After a refusal** of a reference sample the daemon holds the position of the reference in
//! effect with zero velocity and acceleration ([`Reference::hold`]): a
//! sample refused in motion must not leave a velocity feed-forward acting
//! on a position that no longer moves. The position is continuous; the
//! next accepted sample is checked for continuity against the held
//! position and the last accepted sample's timestamp.

use crate::config::{ReferenceConfig, Remote};
use crate::frames::{
    PARAM_ALL, PARAM_BP_NETWORK, PARAM_DISTRIBUTION, PARAM_FEED_OVERRIDE, PARAM_FORCE_LAW,
    PARAM_FORCE_LIMIT, PARAM_FRICTION, PARAM_PID_GAINS, ParameterUpdate, REQUEST_CLEAR_FAULT,
    REQUEST_ENABLE, REQUEST_FEED_HOLD, REQUEST_FEED_RESUME, REQUEST_STOP, ReferenceInput,
    Rejection, RejectionReason, Request, WIRE_VERSION,
};
use crate::state::State;
use nalgebra::Vector3;
use pm_core::control::bp_network::Amplification;
use pm_core::control::friction::FrictionCompensation;
use pm_core::control::hybrid::{DesiredForces, HybridConfig, PositionLaw};
use pm_core::control::pid::PidGains;
use pm_core::control::tuning::{RetuneError, Tuning, TuningGroup};
use pm_core::distribution::ForceBounds;
use pm_core::friction::LimbFriction;
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::trajectory::Reference;
use pm_core::{JointVector, Params, Real, TaskVector};

/// A [`Rejection`] of the frame `sequence`.
#[must_use]
pub fn rejection(
    sequence: u64,
    reason: RejectionReason,
    index: u32,
    value: Real,
    limit: Real,
) -> Rejection {
    Rejection {
        sequence,
        reason: reason as u32,
        index,
        value,
        limit,
    }
}

/// The reference in effect, against which a new sample is checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceInEffect {
    /// The reference the controller tracks now.
    pub reference: Reference,
    /// `timestamp_ns` of the sample it came from (`None`: the held start
    /// pose).
    pub timestamp_ns: Option<u64>,
    /// `sequence` of the last accepted sample.
    pub sequence: Option<u64>,
}

impl ReferenceInEffect {
    /// Holding `position`, before any sample.
    #[must_use]
    pub fn hold(position: TaskVector) -> Self {
        Self {
            reference: Reference::hold(position),
            timestamp_ns: None,
            sequence: None,
        }
    }

    /// After `input` was refused: hold the position in effect (module docs).
    pub fn refused(&mut self) {
        self.reference = Reference::hold(self.reference.position);
    }

    /// After `input` was accepted as `reference`.
    pub fn accepted(&mut self, input: &ReferenceInput, reference: Reference) {
        self.reference = reference;
        self.timestamp_ns = Some(input.timestamp_ns);
        self.sequence = Some(input.sequence);
    }
}

/// Checks a reference sample's age at `now_ns` (the cycle's
/// `CLOCK_MONOTONIC`) against `limits.max_age_ms`, before
/// [`check_reference`]: a sample a stalled planner sent long ago must not
/// move the machine now.
///
/// # Errors
/// [`RejectionReason::Stale`] with the age (ms; negative for a time stamp
/// after `now_ns`) and the limit.
pub fn check_reference_age(
    input: &ReferenceInput,
    now_ns: u64,
    limits: &ReferenceConfig,
) -> Result<(), Rejection> {
    let Some(max_ms) = limits.max_age_ms else {
        return Ok(());
    };
    let age_ms = (i128::from(now_ns) - i128::from(input.timestamp_ns)) as Real * 1e-6;
    if age_ms.abs() > max_ms {
        return Err(rejection(
            input.sequence,
            RejectionReason::Stale,
            0,
            age_ms,
            max_ms,
        ));
    }
    Ok(())
}

/// Checks one reference sample against `limits` (module docs).
///
/// # Errors
/// The first check that fails, as a [`Rejection`].
pub fn check_reference(
    input: &ReferenceInput,
    in_effect: &ReferenceInEffect,
    params: &Params,
    limits: &ReferenceConfig,
) -> Result<Reference, Rejection> {
    let refuse = |reason, index: usize, value: Real, limit: Real| {
        rejection(input.sequence, reason, index as u32, value, limit)
    };
    if input.version != WIRE_VERSION {
        return Err(refuse(
            RejectionReason::Version,
            0,
            Real::from(input.version),
            Real::from(WIRE_VERSION),
        ));
    }
    if let Some(last) = in_effect.sequence
        && input.sequence <= last
    {
        return Err(refuse(
            RejectionReason::Sequence,
            0,
            input.sequence as Real,
            last as Real,
        ));
    }
    let values = input
        .position
        .iter()
        .chain(&input.velocity)
        .chain(&input.acceleration);
    if let Some(i) = values.clone().position(|v| !v.is_finite()) {
        let value = values.clone().nth(i).copied().unwrap_or(Real::NAN);
        return Err(refuse(RejectionReason::NotFinite, i, value, Real::NAN));
    }
    let reference = input.reference();
    let limbs = inverse_kinematics(params, &reference.position)
        .map_err(|_| refuse(RejectionReason::Unreachable, 0, Real::NAN, Real::NAN))?;
    let v = params.values();
    let (low, high) = (
        v.stroke_min + limits.stroke_margin_m,
        v.stroke_max - limits.stroke_margin_m,
    );
    for (i, d) in limbs.lengths.iter().enumerate() {
        if *d < low || *d > high {
            let limit = if *d < low { low } else { high };
            return Err(refuse(RejectionReason::OutOfStroke, i + 1, *d, limit));
        }
    }
    for j in 0..3 {
        if reference.velocity[j].abs() > limits.max_velocity[j] {
            return Err(refuse(
                RejectionReason::VelocityLimit,
                j,
                reference.velocity[j],
                limits.max_velocity[j],
            ));
        }
    }
    for j in 0..3 {
        if reference.acceleration[j].abs() > limits.max_acceleration[j] {
            return Err(refuse(
                RejectionReason::AccelerationLimit,
                j,
                reference.acceleration[j],
                limits.max_acceleration[j],
            ));
        }
    }
    let dt = in_effect
        .timestamp_ns
        .map_or(0.0, |t| input.timestamp_ns.saturating_sub(t) as Real * 1e-9);
    for j in 0..3 {
        let step = (reference.position[j] - in_effect.reference.position[j]).abs();
        let allowed = limits.max_velocity[j] * dt + limits.continuity_tolerance[j];
        if step > allowed {
            return Err(refuse(RejectionReason::Discontinuous, j, step, allowed));
        }
    }
    Ok(reference)
}

/// The [`ParameterUpdate`] group bit of a [`TuningGroup`].
#[must_use]
pub const fn group_bit(group: TuningGroup) -> u32 {
    match group {
        TuningGroup::ForceLaw => PARAM_FORCE_LAW,
        TuningGroup::PidGains => PARAM_PID_GAINS,
        TuningGroup::BpNetwork => PARAM_BP_NETWORK,
        TuningGroup::Distribution => PARAM_DISTRIBUTION,
        TuningGroup::ForceLimit => PARAM_FORCE_LIMIT,
        TuningGroup::Friction => PARAM_FRICTION,
    }
}

/// The [`Tuning`] of a parameter update whose previous accepted sequence
/// was `last`: version, sequence and group bits are checked here, the
/// values by the controller ([`pm_core::control::hybrid::HybridController::retune`]).
/// `force_min` and `force_max` all zero select the minimum-norm
/// distribution, anything else the bounded one.
///
/// The friction group ([`PARAM_FRICTION`]) switches the feed-forward off
/// (`friction_enabled` 0) or sets it to the frame's per-limb values,
/// smoothing velocity and measured-rate weight.
///
/// # Errors
/// [`RejectionReason::Version`] (wrong version, an undefined group bit:
/// index = the bits; a `friction_enabled` other than 0 or 1: index =
/// [`PARAM_FRICTION`], value = it), [`RejectionReason::Sequence`].
pub fn parameter_tuning(update: &ParameterUpdate, last: Option<u64>) -> Result<Tuning, Rejection> {
    let refuse = |reason, index, value: Real, limit: Real| {
        rejection(update.sequence, reason, index, value, limit)
    };
    if update.version != WIRE_VERSION {
        return Err(refuse(
            RejectionReason::Version,
            0,
            Real::from(update.version),
            Real::from(WIRE_VERSION),
        ));
    }
    if update.groups & !PARAM_ALL != 0 {
        return Err(refuse(
            RejectionReason::Version,
            update.groups & !PARAM_ALL,
            Real::NAN,
            Real::NAN,
        ));
    }
    let has = |bit| update.groups & bit != 0;
    if has(PARAM_FRICTION) && update.friction_enabled > 1 {
        return Err(refuse(
            RejectionReason::Version,
            PARAM_FRICTION,
            Real::from(update.friction_enabled),
            1.0,
        ));
    }
    if let Some(last) = last
        && update.sequence <= last
    {
        return Err(refuse(
            RejectionReason::Sequence,
            0,
            update.sequence as Real,
            last as Real,
        ));
    }
    let u = update;
    Ok(Tuning {
        force_law: has(PARAM_FORCE_LAW).then_some((u.force_kv, u.force_ki)),
        pid_gains: has(PARAM_PID_GAINS).then(|| PidGains {
            kp: Vector3::from_fn(|i, _| u.pid_gains[i][0]),
            ki: Vector3::from_fn(|i, _| u.pid_gains[i][1]),
            kd: Vector3::from_fn(|i, _| u.pid_gains[i][2]),
        }),
        network: has(PARAM_BP_NETWORK).then(|| {
            (
                u.learning_rate,
                u.amplification
                    .map(|[k_p, k_i, k_d]| Amplification::PerTerm { k_p, k_i, k_d }),
            )
        }),
        desired_forces: has(PARAM_DISTRIBUTION).then(|| {
            if u.force_min == [0.0; 4] && u.force_max == [0.0; 4] {
                DesiredForces::MinimumNorm
            } else {
                DesiredForces::Bounded(ForceBounds {
                    min: JointVector::from(u.force_min),
                    max: JointVector::from(u.force_max),
                })
            }
        }),
        force_limit: has(PARAM_FORCE_LIMIT).then(|| JointVector::from(u.force_limit)),
        friction: has(PARAM_FRICTION).then(|| {
            (u.friction_enabled == 1).then(|| FrictionCompensation {
                limbs: u.friction.map(|[viscous, coulomb, offset]| LimbFriction {
                    viscous,
                    coulomb,
                    offset,
                }),
                smoothing_velocity: u.friction_smoothing,
                measured_weight: u.friction_measured_weight,
            })
        }),
    })
}

/// The refusal of `update` by the controller.
#[must_use]
pub fn retune_rejection(update: &ParameterUpdate, e: &RetuneError) -> Rejection {
    rejection(
        update.sequence,
        RejectionReason::InvalidParameter,
        group_bit(e.group),
        Real::NAN,
        Real::NAN,
    )
}

/// Every tunable value of `config` and the feed override `feed_override`
/// (%, `None` without a part program: NaN and not in `groups`) as a
/// [`ParameterUpdate`] (`groups`: the groups that apply), for the
/// recording.
#[must_use]
pub fn parameters_in_effect(
    config: &HybridConfig,
    sequence: u64,
    feed_override: Option<Real>,
) -> ParameterUpdate {
    let nan3 = [[Real::NAN; 3]; 3];
    let (law_bit, pid_gains, learning_rate, amplification) = match &config.position {
        PositionLaw::JointPid(p) => (
            PARAM_PID_GAINS,
            core::array::from_fn(|i| [p.gains.kp[i], p.gains.ki[i], p.gains.kd[i]]),
            Real::NAN,
            nan3,
        ),
        PositionLaw::BpNetwork(n) => (
            PARAM_BP_NETWORK,
            nan3,
            n[0].learning_rate,
            n.map(|c| match c.amplification {
                Amplification::PerTerm { k_p, k_i, k_d } => [k_p, k_i, k_d],
                Amplification::Single(k) => [k; 3],
            }),
        ),
        // No group retunes the adaptive law.
        PositionLaw::Adaptive(_) => (0, nan3, Real::NAN, nan3),
    };
    let (force_min, force_max) = match config.desired_forces {
        DesiredForces::MinimumNorm => ([0.0; 4], [0.0; 4]),
        DesiredForces::Bounded(b) => (b.min.into(), b.max.into()),
    };
    let (friction_enabled, friction, friction_smoothing, friction_measured_weight) =
        match &config.friction {
            None => (0, [[Real::NAN; 3]; 4], Real::NAN, Real::NAN),
            Some(f) => (
                1,
                f.limbs.map(|l| [l.viscous, l.coulomb, l.offset]),
                f.smoothing_velocity,
                f.measured_weight,
            ),
        };
    ParameterUpdate {
        version: WIRE_VERSION,
        groups: PARAM_ALL & !(PARAM_PID_GAINS | PARAM_BP_NETWORK | PARAM_FEED_OVERRIDE)
            | law_bit
            | feed_override.map_or(0, |_| PARAM_FEED_OVERRIDE),
        sequence,
        timestamp_ns: 0,
        force_kv: config.force_law.kv,
        force_ki: config.force_law.ki,
        pid_gains,
        learning_rate,
        amplification,
        force_min,
        force_max,
        force_limit: config.force_limit.into(),
        friction_enabled,
        reserved: 0,
        friction,
        friction_smoothing,
        friction_measured_weight,
        feed_override: feed_override.unwrap_or(Real::NAN),
    }
}

/// What an accepted request does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RequestAction {
    /// Leave Ready for Running (`[remote] start = "on-request"`).
    Enable,
    /// Back from SafeStop/Fault to Ready.
    ClearFault,
    /// SafeStop.
    Stop,
    /// Feed hold (a part program).
    FeedHold,
    /// Resume from a feed hold.
    FeedResume,
}

/// Decides a request (the state machine's docs, *Steering requests*):
/// `last` is the last handled request's sequence, `waiting` whether the
/// daemon waits for an enable, `cause_gone` whether this cycle's feedback
/// frame is valid and free of drive faults.
///
/// # Errors
/// [`RejectionReason::Version`] (also an undefined kind: index = the
/// kind), [`RejectionReason::Sequence`], [`RejectionReason::NotAllowed`],
/// [`RejectionReason::WrongState`] (index: the state's wire value).
pub fn decide_request(
    request: &Request,
    last: Option<u64>,
    remote: &Remote,
    state: State,
    waiting: bool,
    cause_gone: bool,
) -> Result<RequestAction, Rejection> {
    let refuse = |reason, index, value: Real, limit: Real| {
        Err(rejection(request.sequence, reason, index, value, limit))
    };
    if request.version != WIRE_VERSION {
        return refuse(
            RejectionReason::Version,
            0,
            Real::from(request.version),
            Real::from(WIRE_VERSION),
        );
    }
    let action = match request.kind {
        REQUEST_ENABLE => RequestAction::Enable,
        REQUEST_CLEAR_FAULT => RequestAction::ClearFault,
        REQUEST_STOP => RequestAction::Stop,
        REQUEST_FEED_HOLD => RequestAction::FeedHold,
        REQUEST_FEED_RESUME => RequestAction::FeedResume,
        kind => return refuse(RejectionReason::Version, kind, Real::NAN, Real::NAN),
    };
    if let Some(last) = last
        && request.sequence <= last
    {
        return refuse(
            RejectionReason::Sequence,
            0,
            request.sequence as Real,
            last as Real,
        );
    }
    let wrong_state = || {
        refuse(
            RejectionReason::WrongState,
            state as u32,
            Real::NAN,
            Real::NAN,
        )
    };
    let not_allowed = || {
        refuse(
            RejectionReason::NotAllowed,
            request.kind,
            Real::NAN,
            Real::NAN,
        )
    };
    match action {
        RequestAction::Stop | RequestAction::FeedHold | RequestAction::FeedResume => Ok(action),
        RequestAction::Enable if !remote.allow_enable => not_allowed(),
        RequestAction::Enable if !waiting => wrong_state(),
        RequestAction::ClearFault if !remote.allow_clear_fault => not_allowed(),
        RequestAction::ClearFault if !(state.stopped() && cause_gone) => wrong_state(),
        RequestAction::Enable | RequestAction::ClearFault => Ok(action),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pm_core::trajectory::paper_trajectory;

    fn sample(sequence: u64, t: Real) -> ReferenceInput {
        let timestamp = (t * 1e9).round() as u64;
        ReferenceInput::new(sequence, timestamp, &paper_trajectory(t))
    }

    fn start() -> ReferenceInEffect {
        ReferenceInEffect::hold(paper_trajectory(0.0).position)
    }

    fn reason(r: Result<Reference, Rejection>) -> (RejectionReason, u32) {
        let e = r.expect_err("refused");
        (RejectionReason::from_wire(e.reason).unwrap(), e.index)
    }

    /// The paper trajectory streamed at 1 kHz passes every check (the
    /// default limits are twice its envelope).
    #[test]
    fn the_paper_trajectory_passes() {
        let (params, limits) = (Params::paper(), ReferenceConfig::default());
        let mut in_effect = start();
        for k in 0..5000 {
            let input = sample(k + 1, k as Real * 1e-3);
            let r = check_reference(&input, &in_effect, &params, &limits)
                .unwrap_or_else(|e| panic!("sample {k}: {e:?}"));
            assert_eq!(r, input.reference());
            in_effect.accepted(&input, r);
        }
    }

    #[test]
    fn each_check_refuses_with_its_reason_and_index() {
        let (params, limits) = (Params::paper(), ReferenceConfig::default());
        let s = start();
        let check = |input: &ReferenceInput| check_reference(input, &s, &params, &limits);
        let mut i = sample(1, 0.0);
        i.version = 7;
        assert_eq!(reason(check(&i)), (RejectionReason::Version, 0));
        let mut i = sample(1, 0.0);
        i.velocity[2] = Real::NAN;
        assert_eq!(reason(check(&i)), (RejectionReason::NotFinite, 5));
        let mut i = sample(1, 0.0);
        i.position = [3.0, 0.0, 0.0];
        assert_eq!(reason(check(&i)).0, RejectionReason::OutOfStroke);
        let mut i = sample(1, 0.0);
        i.position[0] = -5.0;
        assert!(matches!(
            reason(check(&i)).0,
            RejectionReason::Unreachable | RejectionReason::OutOfStroke
        ));
        let mut i = sample(1, 0.0);
        i.velocity[1] = 2.5;
        assert_eq!(reason(check(&i)), (RejectionReason::VelocityLimit, 1));
        let mut i = sample(1, 0.0);
        i.acceleration[0] = -0.2;
        let e = check(&i).unwrap_err();
        assert_eq!(e.reason, RejectionReason::AccelerationLimit as u32);
        assert_eq!((e.value, e.limit), (-0.2, 0.16));
        // A 5 mm step from the held start pose.
        let mut i = sample(1, 0.0);
        i.position[0] += 5e-3;
        let e = check(&i).unwrap_err();
        assert_eq!(e.reason, RejectionReason::Discontinuous as u32);
        assert!((e.value - 5e-3).abs() < 1e-12 && e.limit == 1e-4, "{e:?}");
    }

    /// The time-to-live: off by default (a sample 86 s old passes);
    /// with 20 ms, a sample 20 ms old passes, 20.001 ms old or 25 ms in
    /// the future is `stale` with its age and the limit.
    #[test]
    fn a_reference_older_than_its_time_to_live_is_stale() {
        let now: u64 = 100_000_000_000;
        let at = |stamp: u64| ReferenceInput::new(1, stamp, &paper_trajectory(0.0));
        let off = ReferenceConfig::default();
        assert!(check_reference_age(&at(now - 86_400_000_000_000 / 1000), now, &off).is_ok());
        let limits = ReferenceConfig {
            max_age_ms: Some(20.0),
            ..ReferenceConfig::default()
        };
        assert!(check_reference_age(&at(now - 20_000_000), now, &limits).is_ok());
        assert!(check_reference_age(&at(now), now, &limits).is_ok());
        let old = check_reference_age(&at(now - 20_001_000), now, &limits).unwrap_err();
        assert_eq!(old.reason, RejectionReason::Stale as u32);
        assert!(
            (old.value - 20.001).abs() < 1e-9 && old.limit == 20.0,
            "{old:?}"
        );
        let future = check_reference_age(&at(now + 25_000_000), now, &limits).unwrap_err();
        assert_eq!(future.reason, RejectionReason::Stale as u32);
        assert!((future.value + 25.0).abs() < 1e-9, "{future:?}");
        assert_eq!(RejectionReason::from_wire(12), Some(RejectionReason::Stale));
        assert_eq!(RejectionReason::Stale.name(), "stale");
    }

    /// Lowering the platform from the start height, the check refuses
    /// exactly where an independent look at the inverse kinematics puts a
    /// limb inside the margin, and names that limb and bound.
    #[test]
    fn out_of_stroke_names_the_limb_and_the_bound() {
        let (params, limits) = (Params::paper(), ReferenceConfig::default());
        let low = params.values().stroke_min + limits.stroke_margin_m;
        let mut found = false;
        for k in 0..4000 {
            let x = TaskVector::new(0.7 - k as Real * 1e-4, 0.3, 0.0);
            let Ok(limbs) = inverse_kinematics(&params, &x) else {
                break;
            };
            let i = ReferenceInput::new(1, 0, &Reference::hold(x));
            let r = check_reference(&i, &ReferenceInEffect::hold(x), &params, &limits);
            match limbs.lengths.iter().position(|d| *d < low) {
                None => assert!(r.is_ok(), "{x:?}: {r:?}"),
                Some(first) => {
                    let e = r.unwrap_err();
                    assert_eq!(e.reason, RejectionReason::OutOfStroke as u32);
                    assert_eq!(e.index as usize, first + 1);
                    assert_eq!((e.value, e.limit), (limbs.lengths[first], low));
                    found = true;
                    break;
                }
            }
        }
        assert!(found, "no pose crossed the margin");
    }

    #[test]
    fn sequences_increase_and_continuity_uses_the_timestamps() {
        let (params, limits) = (Params::paper(), ReferenceConfig::default());
        let mut s = start();
        let first = sample(5, 0.0);
        s.accepted(&first, first.reference());
        assert_eq!(
            reason(check_reference(&sample(5, 0.001), &s, &params, &limits)),
            (RejectionReason::Sequence, 0)
        );
        // 10 ms later, z may have moved up to 0.08 m/s · 10 ms + 0.1 mm.
        let mut later = sample(6, 0.010);
        later.position = first.position;
        later.position[0] += 0.0008 + 0.0001 - 1e-9;
        assert!(check_reference(&later, &s, &params, &limits).is_ok());
        later.position[0] += 2e-9;
        assert_eq!(
            reason(check_reference(&later, &s, &params, &limits)),
            (RejectionReason::Discontinuous, 0)
        );
        // A refusal in motion holds the position with zero velocity.
        let moving = sample(7, 0.5);
        s.accepted(&moving, moving.reference());
        s.refused();
        assert_eq!(s.reference, Reference::hold(moving.reference().position));
    }

    /// The friction group: on with the frame's values, off, or refused
    /// for an undefined flag; the values in effect read back as the same
    /// tuning.
    #[test]
    fn the_friction_group_round_trips() {
        let limb = |viscous, coulomb, offset| LimbFriction {
            viscous,
            coulomb,
            offset,
        };
        let f = FrictionCompensation {
            limbs: [
                limb(40.0, 15.0, -1.5),
                limb(35.0, 12.0, 0.0),
                limb(42.0, 16.0, 2.0),
                limb(0.0, 9.0, 0.5),
            ],
            smoothing_velocity: 2e-3,
            measured_weight: 0.25,
        };
        let mut config = HybridConfig::proposed(Params::paper()).unwrap();
        config.friction = Some(f);
        let mut u = parameters_in_effect(&config, 4, None);
        assert_ne!(u.groups & PARAM_FRICTION, 0);
        u.groups = PARAM_FRICTION;
        assert_eq!(parameter_tuning(&u, None).unwrap().friction, Some(Some(f)));
        config.friction = None;
        let off = parameters_in_effect(&config, 5, None);
        assert_eq!(off.friction_enabled, 0);
        assert!(off.friction_smoothing.is_nan() && off.friction[2][1].is_nan());
        let off = ParameterUpdate::new(5, 0, PARAM_FRICTION);
        assert_eq!(parameter_tuning(&off, None).unwrap().friction, Some(None));
        let mut bad = ParameterUpdate::new(6, 0, PARAM_FRICTION);
        bad.friction_enabled = 2;
        let e = parameter_tuning(&bad, None).unwrap_err();
        assert_eq!(
            (e.reason, e.index, e.value),
            (RejectionReason::Version as u32, PARAM_FRICTION, 2.0)
        );
        // Without the group's bit the flag is not read.
        bad.groups = PARAM_FORCE_LAW;
        assert_eq!(parameter_tuning(&bad, None).unwrap().friction, None);
    }

    #[test]
    fn requests_follow_the_remote_configuration() {
        let request = |kind, sequence| Request {
            version: WIRE_VERSION,
            kind,
            sequence,
            timestamp_ns: 0,
        };
        let closed = Remote::default();
        let open = Remote {
            start: crate::config::Start::OnRequest,
            allow_enable: true,
            allow_clear_fault: true,
        };
        let reason = |r: Result<RequestAction, Rejection>| {
            RejectionReason::from_wire(r.unwrap_err().reason).unwrap()
        };
        let stop = request(REQUEST_STOP, 1);
        assert_eq!(
            decide_request(&stop, None, &closed, State::Running, false, true),
            Ok(RequestAction::Stop)
        );
        let enable = request(REQUEST_ENABLE, 2);
        let clear = request(REQUEST_CLEAR_FAULT, 3);
        assert_eq!(
            reason(decide_request(
                &enable,
                None,
                &closed,
                State::Ready,
                true,
                true
            )),
            RejectionReason::NotAllowed
        );
        assert_eq!(
            reason(decide_request(
                &clear,
                None,
                &closed,
                State::SafeStop,
                false,
                true
            )),
            RejectionReason::NotAllowed
        );
        assert_eq!(
            decide_request(&enable, None, &open, State::Ready, true, true),
            Ok(RequestAction::Enable)
        );
        assert_eq!(
            reason(decide_request(
                &enable,
                None,
                &open,
                State::Running,
                false,
                true
            )),
            RejectionReason::WrongState
        );
        assert_eq!(
            reason(decide_request(
                &clear,
                None,
                &open,
                State::Running,
                false,
                true
            )),
            RejectionReason::WrongState
        );
        assert_eq!(
            reason(decide_request(
                &clear,
                None,
                &open,
                State::Fault,
                false,
                false
            )),
            RejectionReason::WrongState,
            "the cause is not gone"
        );
        assert_eq!(
            decide_request(&clear, None, &open, State::Fault, false, true),
            Ok(RequestAction::ClearFault)
        );
        assert_eq!(
            reason(decide_request(
                &clear,
                Some(3),
                &open,
                State::Fault,
                false,
                true
            )),
            RejectionReason::Sequence
        );
        let e = decide_request(&request(9, 4), None, &open, State::Fault, false, true).unwrap_err();
        assert_eq!((e.reason, e.index), (RejectionReason::Version as u32, 9));
    }
}
