//! The wire types: every frame that crosses a process boundary, and their
//! validation. The daemon, the drive emulator and the tests share this one
//! definition.
//!
//! ## Layout rules
//! Every frame is `#[repr(C)]`, `Copy`, made of fixed-size plain fields
//! (integers, `f64`, arrays of them), so it lives in iceoryx2's shared memory
//! as is ([`ZeroCopySend`], with an explicit type name that both sides must
//! agree on). Arrays over limbs are in limb order 1–4 (SPEC §2), arrays over
//! task coordinates in `(z, α, β)` order (SPEC §1). Units are SI.
//!
//! * `version`: [`WIRE_VERSION`]; a frame of another version is rejected.
//! * `sequence`: numbers the frames of one publisher from 0, +1 per frame.
//!   A receiver accepts only increasing sequences ([`check_sequence`]).
//! * `timestamp_ns`: `CLOCK_MONOTONIC` of the publishing host
//!   ([`crate::clock::monotonic_ns`]) when the frame was made. The daemon and
//!   the emulator run on one host, so the two clocks are the same clock.
//!
//! ## Layout changes
//! A frame whose layout changes gets a new type name (`…::v2`): iceoryx2
//! refuses to open a service whose payload type name differs from its
//! creator's, so a client built against the old layout fails to connect
//! instead of misreading the new one. [`WIRE_VERSION`] stays the version of
//! the common header fields.
//! * `pm::DaemonStatus::v2` (issue 13): the steering counters and
//!   rejections.
//! * `pm::ParameterUpdate::v2` (issue 19): the friction group
//!   ([`PARAM_FRICTION`]: [`ParameterUpdate::friction_enabled`],
//!   [`ParameterUpdate::friction`], [`ParameterUpdate::friction_smoothing`],
//!   [`ParameterUpdate::friction_measured_weight`]) appended after
//!   `force_limit`.
//! * `pm::CycleFrame::v2` (issue 20): [`CycleFrame::estimates`], the
//!   adaptive law's θ̂, appended after `latency_ns`.
//! * `pm::CycleFrame::v3` (issue 22): [`CycleFrame::commanded`] and a
//!   reserved word appended; a cycle without a command has
//!   `commanded = 0` and zero `command_force` (NaN before).
//! * `pm::CycleFrame::v4` (issue 24, the live view's `/controller`):
//!   `reserved` became [`CycleFrame::reason`], and the controller's
//!   [`CycleFrame::task_rate`], [`CycleFrame::desired_force`],
//!   [`CycleFrame::gains`], [`CycleFrame::friction_feed_forward`],
//!   [`CycleFrame::drive_lead`] and [`CycleFrame::disturbance`] were
//!   appended: a cycle frame now carries every value the recording
//!   writes for its cycle.
//! * `pm::DaemonStatus::v3` (issue 22): [`DaemonStatus::reference_lost`]
//!   appended after `request_rejection`.
//! * `pm::DaemonStatus::v4` (issue 22, the relay): [`DaemonStatus::relay_dropped`]
//!   and [`DaemonStatus::steering_dropped`] appended after `reference_lost`.
//! * `pm::BusStatus::v1` (issue 34): new, the EtherCAT gateway's status.
//!
//! ## Sign conventions
//! Forces are along each limb's unit direction `s_i`, positive pushing the
//! platform away from the base (SPEC §2); rates are `ḋ_i`, positive
//! extending.

use iceoryx2::prelude::ZeroCopySend;
use pm_core::control::hybrid::{Measurement, VisionPose};
use pm_core::regressor::STRUCTURED;
use pm_core::trajectory::Reference;
use pm_core::{JointVector, Mat3, Params, TaskVector};

/// Version of every frame layout in this module; bump on any change.
pub const WIRE_VERSION: u32 = 1;

/// Drive status bit: the drive's power stage is enabled and follows the
/// commanded force.
pub const STATUS_ENABLED: u32 = 1 << 0;
/// Drive status bit: the holding brake is engaged (the limb is locked).
pub const STATUS_BRAKED: u32 = 1 << 1;
/// Drive status bit: the drive reports a fault (it brakes and needs a reset).
pub const STATUS_FAULT: u32 = 1 << 2;
/// Drive status bit: the commanded force exceeded the drive's limit.
pub const STATUS_LIMITED: u32 = 1 << 3;

/// All four limbs in a [`DriveCommand::enable`] mask.
pub const ENABLE_ALL: u32 = 0b1111;

/// `pm/<prefix>/feedback`: what the four drives measured at one tick of the
/// drive cycle, published by the drives (the emulator) once per period.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pm::DriveFeedback::v1")]
pub struct DriveFeedback {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// Reserved, zero (keeps the `u64`s aligned without implicit padding).
    pub reserved: u32,
    /// Frame number (drive cycle tick), +1 per period.
    pub sequence: u64,
    /// When the sensors were read (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// The drive cycle period (ns): the drives own the cycle clock.
    pub period_ns: u64,
    /// `sequence` of the last command the drives accepted (0 before any):
    /// the daemon's half of the hand-shake.
    pub command_sequence: u64,
    /// Ticks at which the drives, enabled, had no command computed from the
    /// previous feedback frame (the command came late or not at all).
    pub commands_missed: u64,
    /// Commands the drives rejected (bad version, non-finite, old sequence).
    pub commands_rejected: u64,
    /// Limb lengths `d_i` from the encoders (m).
    pub length: [f64; 4],
    /// Limb rates `ḋ_i` from the drives' velocity estimate (m/s).
    pub rate: [f64; 4],
    /// Force delivered along each limb (N): limb 4's is its load cell, the
    /// force-controlled limb's sensor; limbs 1–3 report their drive's
    /// estimate.
    pub force: [f64; 4],
    /// Per-limb status bits (`STATUS_*`).
    pub status: [u32; 4],
}

/// `pm/<prefix>/pose`: the vision sensor's platform pose (paper §5), with
/// the `sequence` of the [`DriveFeedback`] frame of the same tick.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pm::PoseFeedback::v1")]
pub struct PoseFeedback {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// 1 if the sensor saw the platform, 0 if not (the other fields are then
    /// meaningless).
    pub valid: u32,
    /// Sequence of the feedback frame taken at the same tick.
    pub sequence: u64,
    /// When the image was taken (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// Rotation `R` (base from platform), row-major.
    pub rotation: [f64; 9],
    /// Height z of the platform centre A (m).
    pub height: f64,
}

/// How a drive uses its [`DriveCommand`] force.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum DriveMode {
    /// Track the commanded force.
    Force = 1,
    /// Safe stop, holding: the command carries the static forces that hold
    /// the current pose, limited in magnitude; the drive engages its brake.
    Hold = 2,
    /// Safe stop, torque off: zero force; the drive engages its brake.
    ZeroForce = 3,
}

impl DriveMode {
    /// The mode with this wire value.
    #[must_use]
    pub const fn from_wire(value: u32) -> Option<Self> {
        match value {
            1 => Some(Self::Force),
            2 => Some(Self::Hold),
            3 => Some(Self::ZeroForce),
            _ => None,
        }
    }
}

/// `pm/<prefix>/command`: the forces for the four drives, published by the
/// daemon once per feedback frame. The service admits exactly one
/// publisher ([`crate::services`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pm::DriveCommand::v1")]
pub struct DriveCommand {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// Bit i set: limb i+1 enabled ([`ENABLE_ALL`] to run). Clear: the
    /// drive brakes.
    pub enable: u32,
    /// Frame number, +1 per command; a daemon starts at its start time in
    /// ns, so that a restarted daemon's commands are newer than its
    /// predecessor's.
    pub sequence: u64,
    /// `sequence` of the feedback frame this command was computed from.
    pub reply_to: u64,
    /// When the command was sent (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// Commanded force `Γ_i` (N).
    pub force: [f64; 4],
    /// Per-limb [`DriveMode`] wire value.
    pub mode: [u32; 4],
}

/// `pm/<prefix>/reference`: one reference sample `(X_d, Ẋ_d, Ẍ_d)`, so that
/// an external planner can stream a trajectory.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pm::ReferenceInput::v1")]
pub struct ReferenceInput {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Frame number, +1 per sample.
    pub sequence: u64,
    /// The time the sample is for (`CLOCK_MONOTONIC`, ns): the daemon's
    /// continuity check allows `max_velocity · Δt` between two samples'
    /// timestamps, so a planner stamps its trajectory's time (its
    /// deadline), not the moment a late send happened to go out, or a
    /// stalled client would widen the allowed step.
    pub timestamp_ns: u64,
    /// `X_d = [z, α, β]` (m, rad, rad).
    pub position: [f64; 3],
    /// `Ẋ_d` (per s).
    pub velocity: [f64; 3],
    /// `Ẍ_d` (per s²).
    pub acceleration: [f64; 3],
}

/// `pm/<prefix>/bus/status`: the EtherCAT gateway's (`pm-ethercat
/// gateway`) bus statistics, published about every 100 bus cycles and
/// once more on exit (history 1). The daemon's relay keeps the latest and
/// the recording's metadata carries it (`bus_*`). All times in ns.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("pm::BusStatus::v1")]
pub struct BusStatus {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// Why the gateway stopped the drives: 0 not, 1 working counter, 2 a
    /// drive fault, 3 a drive left operation enabled, 4 a SubDevice left
    /// OP, 5 a drive not in cyclic synchronous torque
    /// (`pm_ethercat::gateway::BusStop::wire`).
    pub stop: u32,
    /// Frame number, +1 per status.
    pub sequence: u64,
    /// When the status was made (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// The stop's limb (1–4; 0: none or all).
    pub stop_limb: u32,
    /// The stop's code: the drive's 0x603F, or the mode it showed.
    pub stop_code: u32,
    /// Bus cycles.
    pub cycles: u64,
    /// Feedback frames published.
    pub published: u64,
    /// Exchanges with a short working counter (or that failed).
    pub working_counter_short: u64,
    /// Exchanges in a bus cycle that had one already.
    pub same_cycle: u64,
    /// Commands accepted, rejected.
    pub commands: [u64; 2],
    /// Released cycles without a command computed from the previous
    /// feedback; command timeouts.
    pub commands_missed: [u64; 2],
    /// Frames sent, received (matched), unmatched.
    pub frames: [u64; 3],
    /// Feedback on the bus to its command on the bus: p50, p99, max (ns).
    pub latency_ns: [u64; 3],
    /// `|Δt − T|` of consecutive exchanges: p50, p99, max (ns).
    pub jitter_ns: [u64; 3],
    /// Heap allocations in the cyclic path: in cycles the daemon
    /// answered, in every cycle.
    pub allocations: [u64; 2],
    /// Each drive's last statusword (0x6041), limbs 1–4.
    pub statusword: [u32; 4],
    /// Each drive's last error code (0x603F).
    pub error_code: [u32; 4],
}

/// `pm/<prefix>/status`: the daemon's state and loop statistics, published
/// at about 10 Hz and once more on exit.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("pm::DaemonStatus::v4")]
pub struct DaemonStatus {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// [`crate::state::State`] wire value.
    pub state: u32,
    /// Frame number, +1 per status.
    pub sequence: u64,
    /// When the status was made (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// [`crate::state::StopReason`] wire value (0 while none).
    pub reason: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Loop cycles so far (feedback frames processed plus watchdog wake-ups).
    pub cycles: u64,
    /// Sequence of the last accepted feedback frame.
    pub feedback_sequence: u64,
    /// Cycles whose command reached the drives later than one period after
    /// their feedback was sampled.
    pub overruns: u64,
    /// Feedback frames that were never processed (a newer one was taken).
    pub skipped_frames: u64,
    /// Rejected feedback frames: wrong version, non-finite, out of stroke,
    /// repeated or old sequence, too old.
    pub rejected: [u64; 5],
    /// Records the recording thread could not take (queue full).
    pub dropped_records: u64,
    /// Heap allocations by the loop thread since the loop started.
    pub loop_allocations: u64,
    /// Period jitter (|period − nominal|) p50, p99, max (ns).
    pub jitter_ns: [u64; 3],
    /// Compute time per cycle p50, p99, max (ns).
    pub compute_ns: [u64; 3],
    /// Feedback-to-command latency p50, p99, max (ns).
    pub latency_ns: [u64; 3],
    /// Reference samples accepted from `pm/<prefix>/reference`.
    pub reference_accepted: u64,
    /// Reference samples refused.
    pub reference_rejected: u64,
    /// The latest refused reference sample.
    pub reference_rejection: Rejection,
    /// `sequence` of the parameter update in effect (0: the configuration's).
    pub parameter_sequence: u64,
    /// The cycle at whose start it took effect.
    pub parameter_cycle: u64,
    /// Parameter updates refused.
    pub parameter_rejected: u64,
    /// The latest refused parameter update.
    pub parameter_rejection: Rejection,
    /// `sequence` of the latest request handled (accepted or refused).
    pub request_sequence: u64,
    /// The latest refused request (its `sequence` equals
    /// `request_sequence` when that request was refused).
    pub request_rejection: Rejection,
    /// Reference samples lost before the daemon read them (the service's
    /// buffer overflowed, dropping the oldest): counted from the gaps in
    /// the samples' sequence numbers, which a planner counts up by one.
    pub reference_lost: u64,
    /// Cycle frames and statuses the loop could not hand to the relay
    /// thread (its queue was full: the relay fell behind); the loop never
    /// waits for it ([`crate::relay`]).
    pub relay_dropped: u64,
    /// Steering samples (references, parameter updates, requests) the
    /// relay could not hand to the loop (its queue was full). A dropped
    /// reference also shows as a gap in [`Self::reference_lost`].
    pub steering_dropped: u64,
}

/// Why the daemon refused a reference sample, a parameter update or a
/// request ([`Rejection::reason`]); wire values from 1, 0 meaning none.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
#[non_exhaustive]
pub enum RejectionReason {
    /// Wrong layout version or an undefined enumerated value.
    Version = 1,
    /// Sequence not newer than the last accepted one.
    Sequence = 2,
    /// A NaN or an infinity.
    NotFinite = 3,
    /// The reference pose has no inverse kinematics.
    Unreachable = 4,
    /// The reference pose needs a limb length outside the stroke (less
    /// the configured margin); [`Rejection::index`] is the limb, 1–4.
    OutOfStroke = 5,
    /// `|Ẋ_d|` above the configured limit; index is the coordinate 0–2.
    VelocityLimit = 6,
    /// `|Ẍ_d|` above the configured limit; index is the coordinate 0–2.
    AccelerationLimit = 7,
    /// The reference jumps from the last accepted sample by more than the
    /// velocity limit allows in the time between them.
    Discontinuous = 8,
    /// A parameter out of its valid range (the controller's own
    /// validation); index is the [`ParameterUpdate`] group bit.
    InvalidParameter = 9,
    /// The daemon's configuration does not allow this request from a
    /// client (`[remote]`).
    NotAllowed = 10,
    /// The request does not apply in the daemon's current state (enable
    /// while running, clear while no fault, ...).
    WrongState = 11,
    /// A reference sample stamped longer ago (or later) than
    /// `[reference] max_age_ms` against the cycle's clock; value is its
    /// age (ms, negative: from the future), limit the configured age.
    Stale = 12,
    /// A feed override, hold or resume with a reference that is not a
    /// part program (`[reference] source = "path"`).
    NoPath = 13,
}

impl RejectionReason {
    /// Every reason, in wire order.
    pub const ALL: [Self; 13] = [
        Self::Version,
        Self::Sequence,
        Self::NotFinite,
        Self::Unreachable,
        Self::OutOfStroke,
        Self::VelocityLimit,
        Self::AccelerationLimit,
        Self::Discontinuous,
        Self::InvalidParameter,
        Self::NotAllowed,
        Self::WrongState,
        Self::Stale,
        Self::NoPath,
    ];

    /// The reason with this wire value.
    #[must_use]
    pub fn from_wire(value: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|r| *r as u32 == value)
    }

    /// Its name in logs, recordings and the Python package.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Version => "version",
            Self::Sequence => "sequence",
            Self::NotFinite => "not-finite",
            Self::Unreachable => "unreachable",
            Self::OutOfStroke => "out-of-stroke",
            Self::VelocityLimit => "velocity-limit",
            Self::AccelerationLimit => "acceleration-limit",
            Self::Discontinuous => "discontinuous",
            Self::InvalidParameter => "invalid-parameter",
            Self::NotAllowed => "not-allowed",
            Self::WrongState => "wrong-state",
            Self::Stale => "stale",
            Self::NoPath => "no-path",
        }
    }
}

/// The latest refusal of one kind of client input, latched in
/// [`DaemonStatus`] until the next one (so that a monitor polling the
/// status at its 10 Hz sees every rejection's latest instance, and the
/// count tells it how many it missed). Of the reference samples a cycle
/// refuses it is the first (the cause; the rest are recorded).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("pm::Rejection::v1")]
pub struct Rejection {
    /// `sequence` of the refused frame.
    pub sequence: u64,
    /// [`RejectionReason`] wire value (0: nothing refused yet).
    pub reason: u32,
    /// Which limb (1–4), coordinate (0–2) or parameter group the reason is
    /// about; 0 where it does not apply.
    pub index: u32,
    /// The offending value (SI units), NaN where it does not apply.
    pub value: f64,
    /// The limit it broke, NaN where it does not apply.
    pub limit: f64,
}

/// [`ParameterUpdate::groups`] bit: [`ParameterUpdate::force_kv`] and
/// [`ParameterUpdate::force_ki`] (the force law of limb 4).
pub const PARAM_FORCE_LAW: u32 = 1 << 0;
/// Group bit: [`ParameterUpdate::pid_gains`] (the conventional joint PID).
pub const PARAM_PID_GAINS: u32 = 1 << 1;
/// Group bit: [`ParameterUpdate::learning_rate`] and
/// [`ParameterUpdate::amplification`] (the BP-network PID).
pub const PARAM_BP_NETWORK: u32 = 1 << 2;
/// Group bit: [`ParameterUpdate::force_min`], [`ParameterUpdate::force_max`]
/// (the bounded force distribution; both zero: minimum norm).
pub const PARAM_DISTRIBUTION: u32 = 1 << 3;
/// Group bit: [`ParameterUpdate::force_limit`] (command saturation).
pub const PARAM_FORCE_LIMIT: u32 = 1 << 4;
/// Group bit: the friction feed-forward (pm-core `control::friction`):
/// [`ParameterUpdate::friction_enabled`] (0: off, the other values are
/// then ignored), [`ParameterUpdate::friction`],
/// [`ParameterUpdate::friction_smoothing`],
/// [`ParameterUpdate::friction_measured_weight`].
pub const PARAM_FRICTION: u32 = 1 << 5;
/// Group bit: [`ParameterUpdate::feed_override`], the feed override of a
/// part program (`[reference] source = "path"`, `pm_sim::path::feed`).
pub const PARAM_FEED_OVERRIDE: u32 = 1 << 6;
/// Every defined group bit.
pub const PARAM_ALL: u32 = 0b111_1111;

/// `pm/<prefix>/parameters`: a change of the controller's tunable
/// parameters, from a client to the daemon. Only the groups whose bit is set
/// in `groups` are changed; the rest of the frame is ignored. The daemon
/// validates the whole update against the controller's own validation,
/// applies it between two cycles (bumpless: the command does not jump), or
/// refuses all of it ([`DaemonStatus::parameter_rejection`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pm::ParameterUpdate::v3")]
pub struct ParameterUpdate {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// Which groups change (`PARAM_*` bits).
    pub groups: u32,
    /// Frame number, increasing.
    pub sequence: u64,
    /// When the update was made (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// Force law `K_v` (dimensionless).
    pub force_kv: f64,
    /// Force law `K_i` (1/s).
    pub force_ki: f64,
    /// Joint PID gains, row per limb 1–3: `[K_p, K_i, K_d]`.
    pub pid_gains: [[f64; 3]; 3],
    /// BP-network learning rate η.
    pub learning_rate: f64,
    /// BP-network output amplification, row per coordinate (z, α, β):
    /// `[K_p, K_i, K_d]` ranges.
    pub amplification: [[f64; 3]; 3],
    /// Lower force bound per limb (N).
    pub force_min: [f64; 4],
    /// Upper force bound per limb (N).
    pub force_max: [f64; 4],
    /// Command saturation per limb (N, > 0).
    pub force_limit: [f64; 4],
    /// The friction feed-forward on (1) or off (0); any other value is
    /// refused as an undefined value ([`RejectionReason::Version`]).
    pub friction_enabled: u32,
    /// Reserved, zero (keeps the `f64`s aligned without implicit padding).
    pub reserved: u32,
    /// The controller's friction per limb 1–4: `[c_v, F_c, f_0]`, viscous
    /// (N·s/m, ≥ 0), Coulomb (N, ≥ 0) and offset (N), of the law
    /// `c_v ḋ + F_c tanh(ḋ / v_s) + f_0` (pm-core `friction`).
    pub friction: [[f64; 3]; 4],
    /// Coulomb smoothing velocity `v_s` (m/s, ≥ 0; 0 for `sign`).
    pub friction_smoothing: f64,
    /// Weight `w` of the measured limb rate against the desired one (0–1).
    pub friction_measured_weight: f64,
    /// The feed override of a part program (%, 0–150), applied along the
    /// path within the planner's limits (`pm_sim::path::feed`).
    pub feed_override: f64,
}

impl ParameterUpdate {
    /// An update of `groups` (none: 0) with every value zero, for the
    /// sender to fill in the groups' values.
    #[must_use]
    pub fn new(sequence: u64, timestamp_ns: u64, groups: u32) -> Self {
        Self {
            version: WIRE_VERSION,
            groups,
            sequence,
            timestamp_ns,
            force_kv: 0.0,
            force_ki: 0.0,
            pid_gains: [[0.0; 3]; 3],
            learning_rate: 0.0,
            amplification: [[0.0; 3]; 3],
            force_min: [0.0; 4],
            force_max: [0.0; 4],
            force_limit: [0.0; 4],
            friction_enabled: 0,
            reserved: 0,
            friction: [[0.0; 3]; 4],
            friction_smoothing: 0.0,
            friction_measured_weight: 0.0,
            feed_override: 0.0,
        }
    }
}

/// [`Request::kind`]: enable the drives (leave Ready for Running) when the
/// daemon waits for it (`[remote] start = "on-request"`).
pub const REQUEST_ENABLE: u32 = 1;
/// [`Request::kind`]: clear a latched SafeStop or Fault and go back to
/// Ready (the hand-shake repeats; the trajectory restarts).
pub const REQUEST_CLEAR_FAULT: u32 = 2;
/// [`Request::kind`]: stop (SafeStop), always allowed.
pub const REQUEST_STOP: u32 = 3;
/// [`Request::kind`]: feed hold: stop the part program's motion on the
/// path, jerk-limited, and hold there (the drives stay enabled); always
/// allowed with a part program.
pub const REQUEST_FEED_HOLD: u32 = 4;
/// [`Request::kind`]: resume the part program from a feed hold; always
/// allowed with a part program.
pub const REQUEST_FEED_RESUME: u32 = 5;

/// `pm/<prefix>/request`: a client's request to change the daemon's state.
/// Whether a client may enable or clear is the daemon's configuration's
/// decision (`[remote]`); the answer is in
/// [`DaemonStatus::request_sequence`] and
/// [`DaemonStatus::request_rejection`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pm::Request::v1")]
pub struct Request {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// `REQUEST_*`.
    pub kind: u32,
    /// Frame number, increasing.
    pub sequence: u64,
    /// When the request was made (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
}

/// [`AxesSetpoint::hold`]'s values, pm-sim's: `HOLD_NONE` (moving),
/// `HOLD_STOPPING` (a feed hold is stopping the motion), `HOLD_HELD`.
pub use pm_sim::path::feed::{HOLD_HELD, HOLD_NONE, HOLD_STOPPING};

/// `pm/<prefix>/axes`: the machine's X/Y axes' setpoint for the drive
/// period the head's command of this cycle answers, while a part program
/// runs (`[reference] source = "path"`, SPEC §8: the tip is
/// `g + t_head(X)`, `g = [g_x, g_y, 0]` in the B frame). Published by the
/// relay right after the cycle, one per cycle; the X/Y axes' controller
/// takes `sequence` to line it up with the head's drives.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pm::AxesSetpoint::v1")]
pub struct AxesSetpoint {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// `HOLD_*`: the feed hold's state.
    pub hold: u32,
    /// `sequence` of the feedback frame the cycle answered: the drive
    /// period this setpoint is for.
    pub sequence: u64,
    /// When the cycle's command was sent (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// Trajectory time t (s).
    pub t: f64,
    /// The path position `s` (m).
    pub s: f64,
    /// `[g_x, g_y]` (m, B frame).
    pub position: [f64; 2],
    /// `g' ṡ` (m/s).
    pub velocity: [f64; 2],
    /// `g'' ṡ² + g' s̈` (m/s²).
    pub acceleration: [f64; 2],
    /// The tip feed of the reference `|t'| ṡ` (m/s).
    pub feed: f64,
    /// The feed override asked for (%).
    pub feed_override: f64,
    /// The rate of plan time `r = dτ/dt` (1: the plan's timing).
    pub feed_rate: f64,
}

/// `pm/<prefix>/cycle`: what the daemon saw and did in one loop cycle,
/// published every cycle for monitors (never read by the loop; a slow or
/// absent reader loses frames, the loop never waits).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pm::CycleFrame::v4")]
pub struct CycleFrame {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// [`crate::state::State`] wire value after the cycle.
    pub state: u32,
    /// The daemon's cycle number (as in [`DaemonStatus::cycles`]).
    pub sequence: u64,
    /// When the command was sent (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// Trajectory time `t` (s).
    pub t: f64,
    /// `sequence` of the feedback frame used (0: none, a watchdog wake-up).
    pub feedback_sequence: u64,
    /// `sequence` of the command sent.
    pub command_sequence: u64,
    /// `sequence` of the parameter update in effect (0: the configuration's).
    pub parameter_sequence: u64,
    /// Measured lengths `d_i` (m).
    pub lengths: [f64; 4],
    /// Measured rates `ḋ_i` (m/s).
    pub rates: [f64; 4],
    /// Measured forces (N).
    pub measured_force: [f64; 4],
    /// Commanded forces `Γ_i` (N); zero in a cycle without a command
    /// ([`Self::commanded`] 0).
    pub command_force: [f64; 4],
    /// Reference lengths `d_d,i` (m): the inverse kinematics of `X_d`.
    pub reference_lengths: [f64; 4],
    /// `X_d` (m, rad, rad). In a cycle without a control step (a watchdog
    /// wake-up, the hand-shake): the external reference in effect, or with
    /// the paper trajectory the last pose, held.
    pub reference_position: [f64; 3],
    /// `Ẋ_d`.
    pub reference_velocity: [f64; 3],
    /// `Ẍ_d`.
    pub reference_acceleration: [f64; 3],
    /// The controller's pose estimate `X` (forward kinematics).
    pub task: [f64; 3],
    /// Period jitter of this cycle (ns, signed: late positive).
    pub jitter_ns: i64,
    /// Compute time of this cycle (ns).
    pub compute_ns: u64,
    /// Feedback-to-command latency of this cycle (ns).
    pub latency_ns: u64,
    /// The adaptive law's estimates θ̂ after this cycle's update, in
    /// `pm_core::regressor::structured_index`'s layout (the platform's mass
    /// and inertia, the lower and the upper sublimb, per-limb friction);
    /// NaN with another position law or in a cycle without a control step.
    pub estimates: [f64; STRUCTURED],
    /// 1 if the daemon sent a command this cycle, 0 if not (a watchdog
    /// wake-up without feedback, the hand-shake, a stop).
    pub commanded: u32,
    /// Why the daemon stopped, once stopped (`StopReason as u32`, as in
    /// [`DaemonStatus::reason`]); 0 before.
    pub reason: u32,
    /// The controller's task-rate estimate `Ẋ` (m/s, rad/s). This and the
    /// fields below are NaN in a cycle without a control step.
    pub task_rate: [f64; 3],
    /// The desired actuator forces `τ_d` of the force distribution (N).
    pub desired_force: [f64; 4],
    /// The BP networks' gains `[Kp, Ki, Kd]` of z, α and β, in that
    /// order (zero with the joint PID and the adaptive law).
    pub gains: [f64; 9],
    /// The friction feed-forward `f̂_fr` per limb (N).
    pub friction_feed_forward: [f64; 4],
    /// The drive-lag lead term per limb (N).
    pub drive_lead: [f64; 4],
    /// The disturbance observer's estimate (N, N·m, N·m).
    pub disturbance: [f64; 3],
}

/// A frame's layout as a client in another language mirrors it (issue
/// 22: a `ctypes.Structure`, a C struct): iceoryx2's type name, which a
/// client must give for the service to open, the size and alignment, and
/// every field's byte offset (nested frames, such as a
/// [`DaemonStatus`]'s [`Rejection`]s, as one field).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireLayout {
    /// The Rust type's name, e.g. `CycleFrame`.
    pub name: &'static str,
    /// iceoryx2's payload type name, e.g. `pm::CycleFrame::v2`.
    pub type_name: &'static str,
    /// `size_of` (bytes).
    pub size: usize,
    /// `align_of` (bytes).
    pub alignment: usize,
    /// `(field, offset_of)` in declaration order.
    pub fields: &'static [(&'static str, usize)],
}

macro_rules! wire_layout {
    ($ty:ident { $($field:ident),* $(,)? }) => {
        WireLayout {
            name: stringify!($ty),
            // SAFETY: reading the name the derive gave; the layout is the
            // `#[repr(C)]` struct's, which this table describes.
            type_name: unsafe { <$ty as ZeroCopySend>::type_name() },
            size: core::mem::size_of::<$ty>(),
            alignment: core::mem::align_of::<$ty>(),
            fields: &[$((stringify!($field), core::mem::offset_of!($ty, $field))),*],
        }
    };
}

/// The layouts of the frames a monitor or steering client reads or
/// writes (docs/clients.md mirrors them; `pmech._native.wire_layouts`
/// returns this table for the test that checks the mirrors).
#[must_use]
#[expect(
    unsafe_code,
    reason = "ZeroCopySend::type_name is unsafe only to implement by hand; here it reads the derive's name"
)]
pub fn wire_layouts() -> [WireLayout; 5] {
    [
        wire_layout!(CycleFrame {
            version,
            state,
            sequence,
            timestamp_ns,
            t,
            feedback_sequence,
            command_sequence,
            parameter_sequence,
            lengths,
            rates,
            measured_force,
            command_force,
            reference_lengths,
            reference_position,
            reference_velocity,
            reference_acceleration,
            task,
            jitter_ns,
            compute_ns,
            latency_ns,
            estimates,
            commanded,
            reason,
            task_rate,
            desired_force,
            gains,
            friction_feed_forward,
            drive_lead,
            disturbance,
        }),
        wire_layout!(DaemonStatus {
            version,
            state,
            sequence,
            timestamp_ns,
            reason,
            reserved,
            cycles,
            feedback_sequence,
            overruns,
            skipped_frames,
            rejected,
            dropped_records,
            loop_allocations,
            jitter_ns,
            compute_ns,
            latency_ns,
            reference_accepted,
            reference_rejected,
            reference_rejection,
            parameter_sequence,
            parameter_cycle,
            parameter_rejected,
            parameter_rejection,
            request_sequence,
            request_rejection,
            reference_lost,
            relay_dropped,
            steering_dropped,
        }),
        wire_layout!(Rejection {
            sequence,
            reason,
            index,
            value,
            limit,
        }),
        wire_layout!(DriveCommand {
            version,
            enable,
            sequence,
            reply_to,
            timestamp_ns,
            force,
            mode,
        }),
        wire_layout!(AxesSetpoint {
            version,
            hold,
            sequence,
            timestamp_ns,
            t,
            s,
            position,
            velocity,
            acceleration,
            feed,
            feed_override,
            feed_rate,
        }),
    ]
}

/// Why a frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FrameError {
    /// The frame's layout version is not [`WIRE_VERSION`].
    #[error("wire version {found}, expected {expected}")]
    Version {
        /// The frame's version.
        found: u32,
        /// [`WIRE_VERSION`].
        expected: u32,
    },
    /// A field holds a NaN or an infinity.
    #[error("field `{field}` is not finite")]
    NotFinite {
        /// The field's name.
        field: &'static str,
    },
    /// A limb length lies outside the stroke of the parameters.
    #[error("limb {limb} length {length} m is out of stroke")]
    OutOfStroke {
        /// Limb number, 1–4.
        limb: usize,
        /// The length (m).
        length: f64,
    },
    /// The sequence number repeats the previous frame's.
    #[error("sequence {found} repeats the previous frame")]
    RepeatedSequence {
        /// The frame's sequence.
        found: u64,
    },
    /// The sequence number is older than the previous frame's.
    #[error("sequence {found} is older than the previous frame's {previous}")]
    OldSequence {
        /// The previous accepted sequence.
        previous: u64,
        /// The frame's sequence.
        found: u64,
    },
    /// The frame is older than allowed.
    #[error("frame is {age_ns} ns old, the limit is {limit_ns} ns")]
    Stale {
        /// Its age (ns).
        age_ns: u64,
        /// The limit (ns).
        limit_ns: u64,
    },
    /// An enumerated field has no defined meaning.
    #[error("field `{field}` has the undefined value {value}")]
    Undefined {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: u32,
    },
}

impl FrameError {
    /// Index of this error in [`DaemonStatus::rejected`]: version (and
    /// undefined values), non-finite, out of stroke, sequence, stale.
    #[must_use]
    pub const fn counter(&self) -> usize {
        match self {
            Self::Version { .. } | Self::Undefined { .. } => 0,
            Self::NotFinite { .. } => 1,
            Self::OutOfStroke { .. } => 2,
            Self::RepeatedSequence { .. } | Self::OldSequence { .. } => 3,
            Self::Stale { .. } => 4,
        }
    }
}

/// Names of the [`DaemonStatus::rejected`] counters, in order.
pub const REJECTION_NAMES: [&str; 5] = [
    "version",
    "not-finite",
    "out-of-stroke",
    "sequence",
    "stale",
];

fn check_version(version: u32) -> Result<(), FrameError> {
    if version == WIRE_VERSION {
        Ok(())
    } else {
        Err(FrameError::Version {
            found: version,
            expected: WIRE_VERSION,
        })
    }
}

fn check_finite(field: &'static str, values: &[f64]) -> Result<(), FrameError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(FrameError::NotFinite { field })
    }
}

/// Accepts `found` after the previously accepted `previous` (`None`: the
/// first frame) only if it is newer.
///
/// # Errors
/// [`FrameError::RepeatedSequence`] or [`FrameError::OldSequence`].
pub fn check_sequence(previous: Option<u64>, found: u64) -> Result<(), FrameError> {
    match previous {
        Some(p) if found == p => Err(FrameError::RepeatedSequence { found }),
        Some(p) if found < p => Err(FrameError::OldSequence { previous: p, found }),
        _ => Ok(()),
    }
}

/// Accepts a frame stamped `timestamp_ns` at time `now_ns` if it is at most
/// `limit_ns` old (a frame stamped in the future by up to the limit counts
/// as fresh).
///
/// # Errors
/// [`FrameError::Stale`].
pub fn check_age(timestamp_ns: u64, now_ns: u64, limit_ns: u64) -> Result<(), FrameError> {
    let age_ns = now_ns.saturating_sub(timestamp_ns);
    if age_ns <= limit_ns {
        Ok(())
    } else {
        Err(FrameError::Stale { age_ns, limit_ns })
    }
}

impl DriveFeedback {
    /// Checks what can be checked of the frame alone: version, every value
    /// finite, every length inside the stroke of `params`.
    ///
    /// # Errors
    /// The first [`FrameError`] found, in that order.
    pub fn validate(&self, params: &Params) -> Result<(), FrameError> {
        check_version(self.version)?;
        check_finite("length", &self.length)?;
        check_finite("rate", &self.rate)?;
        check_finite("force", &self.force)?;
        let v = params.values();
        match self
            .length
            .iter()
            .position(|&d| d < v.stroke_min || d > v.stroke_max)
        {
            Some(i) => Err(FrameError::OutOfStroke {
                limb: i + 1,
                length: self.length[i],
            }),
            None => Ok(()),
        }
    }

    /// Whether any limb has status bit `bit`.
    #[must_use]
    pub fn any_status(&self, bit: u32) -> bool {
        self.status.iter().any(|s| s & bit != 0)
    }

    /// The controller's [`Measurement`] of this frame (limb 4's force is its
    /// sensor), with the vision pose if given.
    #[must_use]
    pub fn measurement(&self, vision: Option<VisionPose>) -> Measurement {
        Measurement {
            lengths: JointVector::from(self.length),
            rates: JointVector::from(self.rate),
            force: self.force[3],
            vision,
        }
    }
}

impl PoseFeedback {
    /// Checks version, validity flag and finiteness.
    ///
    /// # Errors
    /// The first [`FrameError`] found.
    pub fn validate(&self) -> Result<(), FrameError> {
        check_version(self.version)?;
        if self.valid > 1 {
            return Err(FrameError::Undefined {
                field: "valid",
                value: self.valid,
            });
        }
        check_finite("rotation", &self.rotation)?;
        check_finite("height", &[self.height])
    }

    /// The controller's [`VisionPose`], `None` if the sensor saw nothing.
    #[must_use]
    pub fn vision_pose(&self) -> Option<VisionPose> {
        (self.valid == 1).then(|| VisionPose {
            rotation: Mat3::from_row_slice(&self.rotation),
            height: self.height,
        })
    }
}

impl DriveCommand {
    /// Checks version, finite forces and defined modes.
    ///
    /// # Errors
    /// The first [`FrameError`] found.
    pub fn validate(&self) -> Result<(), FrameError> {
        check_version(self.version)?;
        check_finite("force", &self.force)?;
        match self
            .mode
            .iter()
            .find(|m| DriveMode::from_wire(**m).is_none())
        {
            Some(&value) => Err(FrameError::Undefined {
                field: "mode",
                value,
            }),
            None => Ok(()),
        }
    }

    /// Whether every limb is enabled in force mode: the drives follow
    /// [`Self::force`]; anything else makes them brake.
    #[must_use]
    pub fn runs(&self) -> bool {
        self.enable == ENABLE_ALL && self.mode.iter().all(|m| *m == DriveMode::Force as u32)
    }
}

impl ReferenceInput {
    /// The frame of a reference sample.
    #[must_use]
    pub fn new(sequence: u64, timestamp_ns: u64, reference: &Reference) -> Self {
        Self {
            version: WIRE_VERSION,
            reserved: 0,
            sequence,
            timestamp_ns,
            position: reference.position.into(),
            velocity: reference.velocity.into(),
            acceleration: reference.acceleration.into(),
        }
    }

    /// Checks version and finiteness.
    ///
    /// # Errors
    /// The first [`FrameError`] found.
    pub fn validate(&self) -> Result<(), FrameError> {
        check_version(self.version)?;
        check_finite("position", &self.position)?;
        check_finite("velocity", &self.velocity)?;
        check_finite("acceleration", &self.acceleration)
    }

    /// The controller's [`Reference`].
    #[must_use]
    pub fn reference(&self) -> Reference {
        Reference {
            position: TaskVector::from(self.position),
            velocity: TaskVector::from(self.velocity),
            acceleration: TaskVector::from(self.acceleration),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pm_core::inverse_kinematics::inverse_kinematics;

    fn feedback() -> DriveFeedback {
        let params = Params::paper();
        let limbs = inverse_kinematics(&params, &TaskVector::new(0.7, 0.1, 0.2)).unwrap();
        DriveFeedback {
            version: WIRE_VERSION,
            reserved: 0,
            sequence: 7,
            timestamp_ns: 1000,
            period_ns: 1_000_000,
            command_sequence: 0,
            commands_missed: 0,
            commands_rejected: 0,
            length: limbs.lengths.into(),
            rate: [0.0; 4],
            force: [40.0; 4],
            status: [STATUS_ENABLED; 4],
        }
    }

    #[test]
    fn feedback_checks_each_field() {
        let params = Params::paper();
        assert_eq!(feedback().validate(&params), Ok(()));
        let mut f = feedback();
        f.version = 0;
        assert!(matches!(
            f.validate(&params),
            Err(FrameError::Version { found: 0, .. })
        ));
        let mut f = feedback();
        f.rate[2] = f64::NAN;
        assert_eq!(
            f.validate(&params),
            Err(FrameError::NotFinite { field: "rate" })
        );
        let mut f = feedback();
        f.length[1] = 10.0;
        assert_eq!(
            f.validate(&params),
            Err(FrameError::OutOfStroke {
                limb: 2,
                length: 10.0
            })
        );
    }

    #[test]
    fn sequences_must_increase() {
        assert_eq!(check_sequence(None, 0), Ok(()));
        assert_eq!(check_sequence(Some(3), 5), Ok(()));
        assert_eq!(
            check_sequence(Some(3), 3),
            Err(FrameError::RepeatedSequence { found: 3 })
        );
        assert_eq!(
            check_sequence(Some(3), 2),
            Err(FrameError::OldSequence {
                previous: 3,
                found: 2
            })
        );
    }

    #[test]
    fn age_limit_is_inclusive() {
        assert_eq!(check_age(100, 150, 50), Ok(()));
        assert_eq!(check_age(200, 150, 50), Ok(()));
        assert_eq!(
            check_age(100, 151, 50),
            Err(FrameError::Stale {
                age_ns: 51,
                limit_ns: 50
            })
        );
    }

    #[test]
    fn command_modes_and_enable() {
        let mut c = DriveCommand {
            version: WIRE_VERSION,
            enable: ENABLE_ALL,
            sequence: 1,
            reply_to: 0,
            timestamp_ns: 0,
            force: [1.0; 4],
            mode: [DriveMode::Force as u32; 4],
        };
        assert_eq!(c.validate(), Ok(()));
        assert!(c.runs());
        c.enable = 0b0111;
        assert!(!c.runs());
        c.mode[0] = 9;
        assert_eq!(
            c.validate(),
            Err(FrameError::Undefined {
                field: "mode",
                value: 9
            })
        );
    }

    /// The frames that cross the boundary have no implicit padding: each
    /// is the sum of its fields (a layout change shows here first).
    #[test]
    fn parameter_update_has_no_padding() {
        let header = 2 * size_of::<u32>() + 2 * size_of::<u64>();
        let values = (2 + 9 + 1 + 9 + 3 * 4) * size_of::<f64>();
        let friction = 2 * size_of::<u32>() + (12 + 2) * size_of::<f64>();
        let feed = size_of::<f64>();
        assert_eq!(
            size_of::<ParameterUpdate>(),
            header + values + friction + feed
        );
    }

    #[test]
    fn reference_round_trips() {
        let r = pm_core::trajectory::paper_trajectory(0.3);
        assert_eq!(ReferenceInput::new(1, 2, &r).reference(), r);
    }
}
