//! The daemon's state machine.
//!
//! ```text
//!            first valid feedback        drives echo a command
//!   Init ───────────────────────▶ Ready ───────────────────────▶ Running
//!     │                             │                              │
//!     │ signal / hand-shake timeout │                              ├──▶ SafeStop  end of trajectory, signal,
//!     └─────────────▶ (exit)  ◀─────┘                              │              feedback timeout, rejected
//!                                                                  │              frames, drives stopped
//!     ▲                                                            └──▶ Fault     controller fault, drive
//!     │                                                                           fault, start-pose mismatch,
//!     │                                                                           IPC failure
//!     └──── REQUEST_CLEAR_FAULT (allow_clear_fault, fresh valid feedback) ◀── SafeStop / Fault
//! ```
//!
//! ## Steering requests (`pm/<prefix>/request`, `[remote]`)
//! * `REQUEST_STOP`: always allowed; Running (or Init, Ready) → SafeStop
//!   (reason `request`).
//! * `REQUEST_ENABLE`: with `[remote] start = "on-request"` the daemon
//!   stays in Ready after the hand-shake, sending disabled commands, until
//!   an accepted enable; refused with `not-allowed` unless
//!   `allow_enable`, with `wrong-state` outside Init/Ready or with
//!   `start = "auto"`.
//! * `REQUEST_CLEAR_FAULT`: refused with `not-allowed` unless
//!   `allow_clear_fault`, with `wrong-state` outside SafeStop/Fault or when
//!   the cause is not gone (the cycle's feedback frame must be valid and
//!   free of drive faults). Accepted: [`StateMachine::reset`] → Init →
//!   Ready at once (the drives are there), the controller reset, the
//!   hand-shake again, the trajectory from its start (an external
//!   reference: holding the pose where the platform stopped). With
//!   `allow_clear_fault` a stopped daemon does not exit after its linger
//!   cycles: it keeps sending the safe command, waiting for a clear,
//!   until SIGINT/SIGTERM.
//!
//! * **Init**: ports open, no feedback yet; disabled commands only.
//! * **Ready**: valid feedback frames arrive; the daemon sends disabled
//!   commands (enable clear, the safe command) until a feedback frame echoes
//!   one of them (`command_sequence`): both directions are connected, and no
//!   frame of the run can be lost to a late subscription.
//! * **Running**: one controller step and one enabled command per feedback
//!   frame.
//! * Rejected feedback frames beyond the threshold lead to SafeStop from
//!   Init and Ready too: drives that deliver nothing usable (out of
//!   stroke, say) are not waited for.
//! * **SafeStop** and **Fault**: the safe command with every drive's enable
//!   cleared (the drives brake). Both latch: no event leaves them but
//!   [`StateMachine::reset`] (a new process, or an accepted
//!   `REQUEST_CLEAR_FAULT`). A fault overrides a safe stop; nothing
//!   overrides a fault.

use core::fmt;

/// A daemon state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum State {
    /// Ports open, waiting for the drives.
    Init = 0,
    /// Drives seen, hand-shake under way.
    Ready = 1,
    /// Controlling.
    Running = 2,
    /// Safe stop (latched).
    SafeStop = 3,
    /// Fault (latched).
    Fault = 4,
}

impl State {
    /// Lower-case name, as recorded in `/controller.state`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Init => "init",
            Self::Ready => "ready",
            Self::Running => "running",
            Self::SafeStop => "safe-stop",
            Self::Fault => "fault",
        }
    }

    /// Whether the state is SafeStop or Fault.
    #[must_use]
    pub const fn stopped(self) -> bool {
        matches!(self, Self::SafeStop | Self::Fault)
    }

    /// The state of a wire value (`state as u32`, as in
    /// [`crate::frames::DaemonStatus::state`]); `None` for an unknown one.
    #[must_use]
    pub const fn from_wire(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::Init),
            1 => Some(Self::Ready),
            2 => Some(Self::Running),
            3 => Some(Self::SafeStop),
            4 => Some(Self::Fault),
            _ => None,
        }
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why the daemon left Running (or never got there).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum StopReason {
    /// The trajectory ran to its end (SafeStop).
    Completed = 1,
    /// SIGINT or SIGTERM (SafeStop).
    Signal = 2,
    /// No feedback for the configured number of periods (SafeStop).
    FeedbackTimeout = 3,
    /// Too many rejected feedback frames in a row (SafeStop).
    RejectedFrames = 4,
    /// The drives braked while Running, or did not open their brakes
    /// within `[drives] release_timeout_s` of being enabled (SafeStop).
    DrivesStopped = 5,
    /// The controller returned a fault (Fault).
    Controller = 6,
    /// The measured start pose is too far from the reference (Fault).
    StartPose = 7,
    /// A drive reported a fault (Fault).
    DriveFault = 8,
    /// An iceoryx2 operation failed in the loop (Fault).
    Ipc = 9,
    /// The force sensor (limb 4's load cell) repeated the same value
    /// bit for bit for `watchdog.stuck_force_periods` frames while the
    /// drives were released (SafeStop).
    StuckSensor = 10,
    /// A steering client's `REQUEST_STOP` (SafeStop).
    Request = 11,
    /// The joint or tool-tip tracking error passed its limit
    /// (`watchdog.following_error_m`, `following_error_tool_m`; Fault).
    FollowingError = 12,
    /// A limb sat at its force limit for `watchdog.saturation_s` without
    /// the reference demanding it (Fault).
    Saturation = 13,
}

impl StopReason {
    /// Lower-case name.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::Signal => "signal",
            Self::FeedbackTimeout => "feedback-timeout",
            Self::RejectedFrames => "rejected-frames",
            Self::DrivesStopped => "drives-stopped",
            Self::Controller => "controller-fault",
            Self::StartPose => "start-pose",
            Self::DriveFault => "drive-fault",
            Self::Ipc => "ipc",
            Self::StuckSensor => "stuck-sensor",
            Self::Request => "request",
            Self::FollowingError => "following-error",
            Self::Saturation => "saturation",
        }
    }

    /// The reason of a wire value (`reason as u32`, as in
    /// [`crate::frames::DaemonStatus::reason`]); `None` for 0 (none) or an
    /// unknown one.
    #[must_use]
    pub const fn from_wire(value: u32) -> Option<Self> {
        Some(match value {
            1 => Self::Completed,
            2 => Self::Signal,
            3 => Self::FeedbackTimeout,
            4 => Self::RejectedFrames,
            5 => Self::DrivesStopped,
            6 => Self::Controller,
            7 => Self::StartPose,
            8 => Self::DriveFault,
            9 => Self::Ipc,
            10 => Self::StuckSensor,
            11 => Self::Request,
            12 => Self::FollowingError,
            13 => Self::Saturation,
            _ => return None,
        })
    }

    /// Whether this reason is a fault (else a safe stop).
    #[must_use]
    pub const fn is_fault(self) -> bool {
        matches!(
            self,
            Self::Controller
                | Self::StartPose
                | Self::DriveFault
                | Self::Ipc
                | Self::FollowingError
                | Self::Saturation
        )
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The `state` text of a recording's `/controller` (and of the live
/// view's): the state's name, and once stopped the reason in parentheses,
/// e.g. `safe-stop (completed)`.
#[must_use]
pub fn state_label(state: State, reason: Option<StopReason>) -> String {
    match reason {
        Some(reason) => format!("{state} ({reason})"),
        None => state.name().to_owned(),
    }
}

/// The state and, once stopped, why (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateMachine {
    state: State,
    reason: Option<StopReason>,
}

impl Default for StateMachine {
    fn default() -> Self {
        Self::new()
    }
}

impl StateMachine {
    /// In [`State::Init`].
    #[must_use]
    pub const fn new() -> Self {
        Self {
            state: State::Init,
            reason: None,
        }
    }

    /// The current state.
    #[must_use]
    pub const fn state(&self) -> State {
        self.state
    }

    /// Why it stopped, once stopped.
    #[must_use]
    pub const fn reason(&self) -> Option<StopReason> {
        self.reason
    }

    /// Init → Ready (the drives were seen); ignored elsewhere.
    pub fn drives_seen(&mut self) {
        if self.state == State::Init {
            self.state = State::Ready;
        }
    }

    /// Ready → Running (hand-shake done); ignored elsewhere.
    pub fn handshake_done(&mut self) {
        if self.state == State::Ready {
            self.state = State::Running;
        }
    }

    /// → SafeStop or Fault, by `reason`'s kind. A stop latches: a safe stop
    /// of a stopped machine is ignored, a fault overrides a safe stop,
    /// nothing overrides a fault. Returns whether the state changed.
    pub fn stop(&mut self, reason: StopReason) -> bool {
        let next = if reason.is_fault() {
            State::Fault
        } else {
            State::SafeStop
        };
        let change = match self.state {
            State::Fault => false,
            State::SafeStop => next == State::Fault,
            _ => true,
        };
        if change {
            self.state = next;
            self.reason = Some(reason);
        }
        change
    }

    /// Back to Init (the operator's reset, or a new run).
    pub fn reset(&mut self) {
        *self = Self::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_values_read_back() {
        for s in [
            State::Init,
            State::Ready,
            State::Running,
            State::SafeStop,
            State::Fault,
        ] {
            assert_eq!(State::from_wire(s as u32), Some(s));
        }
        assert_eq!(State::from_wire(5), None);
    }

    /// `from_wire` inverts the `#[repr(u32)]` discriminants, and the
    /// names are distinct (so `state_label` tells every reason apart).
    #[test]
    fn stop_reasons_read_back_from_the_wire() {
        let reasons: Vec<StopReason> = (0..64).filter_map(StopReason::from_wire).collect();
        assert_eq!(reasons.len(), 13);
        for r in &reasons {
            assert_eq!(StopReason::from_wire(*r as u32), Some(*r));
        }
        let mut names: Vec<_> = reasons.iter().map(|r| r.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), 13);
        assert_eq!(StopReason::from_wire(0), None);
        assert_eq!(
            state_label(State::SafeStop, Some(StopReason::Completed)),
            "safe-stop (completed)"
        );
        assert_eq!(state_label(State::Running, None), "running");
    }

    #[test]
    fn the_normal_path_and_latching() {
        let mut m = StateMachine::new();
        m.handshake_done();
        assert_eq!(m.state(), State::Init, "Running needs Ready first");
        m.drives_seen();
        m.handshake_done();
        assert_eq!(m.state(), State::Running);
        assert!(m.stop(StopReason::FeedbackTimeout));
        assert_eq!(m.state(), State::SafeStop);
        assert!(!m.stop(StopReason::Completed), "a safe stop latches");
        assert_eq!(m.reason(), Some(StopReason::FeedbackTimeout));
        assert!(
            m.stop(StopReason::Controller),
            "a fault overrides a safe stop"
        );
        assert_eq!(m.state(), State::Fault);
        assert!(!m.stop(StopReason::DriveFault), "a fault latches");
        m.drives_seen();
        assert_eq!(m.state(), State::Fault);
        m.reset();
        assert_eq!(m.state(), State::Init);
        assert_eq!(m.reason(), None);
    }
}
