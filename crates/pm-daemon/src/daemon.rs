//! The daemon's loop: one cycle per drive feedback frame.
//!
//! ## Who owns the clock
//! The drives do. A real machine's drives sample their encoders and load
//! cells on the fieldbus cycle (EtherCAT distributed clocks, say), and the
//! emulator plays them, publishing a [`DriveFeedback`] on absolute
//! deadlines of its own. The daemon does not run a second free-running
//! clock, whose phase against the drives' would wander and add up to a
//! period of latency: it **wakes on the feedback** (an iceoryx2 event
//! service notifies its listener after each frame) and answers at once, so
//! the feedback-to-command latency is the daemon's compute time plus one
//! IPC hop. Its own clock serves as the watchdog only: it waits on the
//! listener with a deadline, the expected arrival plus half a period, and
//! each deadline passed without a frame counts a missed period.
//!
//! ## One cycle (read → update → write)
//! 1. Wait for the listener or the deadline; drain the feedback subscriber
//!    and keep the newest frame (older ones are counted as skipped).
//! 2. Check it: version, finite, in stroke ([`DriveFeedback::validate`]),
//!    sequence newer than the last ([`crate::frames::check_sequence`]), age
//!    at most `max_frame_age_periods` ([`crate::frames::check_age`]); the
//!    controller then checks forward kinematics (its residual) and faults
//!    if it fails. A rejected frame is counted by reason; after
//!    `max_consecutive_rejected` in a row while Running, SafeStop.
//! 3. Step the pm-core controller (Running) with the reference at
//!    `t = (sequence − start) · T_s`.
//! 4. Publish the command (or the safe command), queue the record, update
//!    the statistics, publish the status at about 10 Hz.
//!
//! Command sequence numbers start at the daemon's start time in ns and
//! count up by one: a daemon restarted against the same drives sends
//! commands newer than any its predecessor sent (it cannot have sent more
//! than one per nanosecond), so the drives accept them.
//!
//! From the first Running cycle on, nothing in the loop allocates (the
//! loop thread's allocation count is measured and reported,
//! [`crate::alloc_count`]) or does I/O besides the shared-memory ports and
//! the listener's socket: printing is the recording thread's job. Start-up
//! (configure) and the hand-shake may allocate: that is where iceoryx2
//! connects the ports. The loop owns only the drive-facing ports; monitors
//! and steering clients talk to the relay thread ([`crate::relay`]), which
//! hands their samples to the loop through lock-free queues, so a client
//! that connects or leaves in the middle of a run costs the loop nothing.

use crate::alloc_count::thread_allocations;
use crate::clock::{monotonic_ns, wait_readable};
use crate::config::{Config, SafeCommand, Start, TrajectorySource, Wait};
use crate::frames::{
    AxesSetpoint, CycleFrame, DaemonStatus, DriveCommand, DriveFeedback, DriveMode, ENABLE_ALL,
    FrameError, PARAM_FEED_OVERRIDE, ParameterUpdate, Rejection, RejectionReason, STATUS_BRAKED,
    STATUS_FAULT, WIRE_VERSION, check_age, check_sequence,
};
use crate::record::{CycleTiming, Record, RecordSender, SteeringEvent};
use crate::relay::{CycleOut, LoopLink};
use crate::services::{DaemonPorts, drain, send};
use crate::state::{State, StateMachine, StopReason};
use crate::stats::LoopStats;
use crate::steering::{
    ReferenceInEffect, RequestAction, check_reference, check_reference_age, decide_request,
    parameter_tuning, parameters_in_effect, rejection, retune_rejection,
};
use crate::supervision::{Cycle, Limits, Supervisor, Trip};
use core::sync::atomic::{AtomicBool, Ordering};
use iceoryx2::prelude::FileDescriptorBased;
use pm_core::control::hybrid::{Fault, HybridConfig, HybridController, Status};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::regressor::STRUCTURED;
use pm_core::trajectory::Reference;
use pm_core::{JointVector, Params, Real, TaskVector};
use pm_sim::path::feed::{Feed, FeedSample};
use pm_sim::path::geometry::PathSample;
use pm_sim::path::motion::sample_reference;
use pm_sim::path::run::SETTLE_TIME;
use pm_sim::scenario::static_forces;

/// Cycles the daemon keeps sending the safe command after it stopped,
/// so that the drives see it, before the loop ends.
pub const LINGER_CYCLES: u64 = 10;

/// The supervision's limits of `[watchdog]` and `[tool]`
/// ([`crate::supervision`]) with the controller's dynamics `model`; the
/// saturation time in whole periods (0 stays off).
fn supervision_limits(config: &Config, model: pm_core::dynamics::Model) -> Limits {
    let w = &config.watchdog;
    Limits {
        following_error_m: w.following_error_m,
        following_error_tool_m: w.following_error_tool_m,
        saturation_periods: if w.saturation_s > 0.0 {
            u64::from(crate::clock::whole_periods(
                w.saturation_s,
                config.run.rate_hz,
            ))
        } else {
            0
        },
        model,
        tool: config.tool().unwrap_or_default(),
    }
}

/// The feedback listener's file descriptor (a unix datagram socket in
/// iceoryx2 0.9), to wait on with a deadline.
#[expect(
    unsafe_code,
    reason = "iceoryx2's native_handle is unsafe only because the fd must not be closed; we only poll it"
)]
fn listener_fd(ports: &DaemonPorts) -> i32 {
    // SAFETY: the fd stays open as long as the listener, which the daemon
    // owns for its whole life; it is only passed to ppoll.
    unsafe { ports.feedback_listener.file_descriptor().native_handle() }
}

/// What one wake-up received.
struct Arrival {
    /// The newest valid frame.
    frame: Option<DriveFeedback>,
    /// The last rejected frame's sequence and error.
    rejected: Option<(u64, FrameError)>,
    /// When the loop woke (ns).
    wake_ns: u64,
}

/// The newest valid frame and the last rejection of one drain.
type ReceivedFrames = (Option<DriveFeedback>, Option<(u64, FrameError)>);

/// How a run ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Final state.
    pub state: State,
    /// Why, if it stopped (a hand-shake that never finished has none).
    pub reason: Option<StopReason>,
    /// The controller's fault, if any.
    pub fault: Option<Fault>,
    /// What tripped the following-error limit or the saturation watchdog,
    /// if one did ([`crate::supervision`]).
    pub trip: Option<Trip>,
    /// Loop cycles.
    pub cycles: u64,
    /// Running cycles (controller steps).
    pub steps: u64,
    /// The statistics.
    pub stats: LoopStats,
    /// Rejected frames by reason ([`crate::frames::REJECTION_NAMES`]).
    pub rejected: [u64; 5],
    /// Records dropped by the queue.
    pub dropped_records: u64,
    /// Allocations by the loop thread during the loop.
    pub loop_allocations: u64,
    /// The last feedback frame seen.
    pub last_feedback: Option<DriveFeedback>,
    /// The last status published.
    pub status: DaemonStatus,
    /// The drives' `period_ns`, if it differed from the daemon's period
    /// (the hand-shake refused them; exit 5).
    pub period_mismatch: Option<u64>,
}

/// The X/Y axes' setpoint of a part program's feed sample `f`, the path
/// sampled there `p`, in the cycle `frame` answering `feedback` (SPEC §8:
/// `g(s)`, `g' ṡ`, `g'' ṡ² + g' s̈`).
fn axes_setpoint(
    f: &FeedSample,
    p: &PathSample,
    frame: &CycleFrame,
    feedback: Option<&DriveFeedback>,
) -> AxesSetpoint {
    let st = &f.state;
    let [g1, g2] = p.axes_derivatives;
    let velocity = g1 * st.speed;
    let acceleration = g2 * (st.speed * st.speed) + g1 * st.acceleration;
    AxesSetpoint {
        version: WIRE_VERSION,
        hold: f.hold,
        sequence: feedback.map_or(0, |fb| fb.sequence),
        timestamp_ns: frame.timestamp_ns,
        t: frame.t,
        s: st.s,
        position: [p.axes.x, p.axes.y],
        velocity: [velocity.x, velocity.y],
        acceleration: [acceleration.x, acceleration.y],
        feed: p.tip[1].norm() * st.speed,
        feed_override: f.override_fraction * 100.0,
        feed_rate: f.rate[0],
    }
}

/// The daemon: configuration, ports, controller and the loop's state.
pub struct Daemon<'a> {
    config: &'a Config,
    trajectory: TrajectorySource,
    params: Params,
    period_ns: u64,
    ts: Real,
    steps: u64,
    /// The lead-in's samples before t = 0.
    before: u64,
    ports: DaemonPorts,
    link: LoopLink,
    listener_fd: i32,
    controller: HybridController,
    records: Option<RecordSender>,
    stop: &'a AtomicBool,
    stats: LoopStats,
    machine: StateMachine,
    fault: Option<Fault>,
    limits: Limits,
    supervisor: Supervisor,
    trip: Option<Trip>,
    cycle: u64,
    command_sequence: u64,
    status_sequence: u64,
    first_ready_command: Option<u64>,
    last_sequence: Option<u64>,
    last_used_sequence: Option<u64>,
    cycle_rejected: Option<(u64, FrameError)>,
    last_feedback: Option<DriveFeedback>,
    last_arrival_ns: u64,
    last_wake_ns: Option<u64>,
    missed: u64,
    consecutive_rejected: u32,
    rejected: [u64; 5],
    start_sequence: u64,
    /// The first frame on which the daemon enabled the drives (the wait
    /// for the brakes to open counts from it).
    release_from: Option<u64>,
    /// `[drives] release_timeout_s` in whole periods.
    release_timeout_periods: u64,
    /// The drives' period, when it was not the daemon's.
    period_mismatch: Option<u64>,
    last_task: TaskVector,
    reference: ReferenceInEffect,
    reference_accepted: u64,
    reference_rejected: u64,
    reference_rejection: Rejection,
    /// Reference samples lost to the buffer's overflow (sequence gaps).
    reference_lost: u64,
    /// The highest reference sequence received.
    reference_highest: Option<u64>,
    /// Whether this cycle queued a steering event.
    cycle_events: bool,
    /// Publish the status at the end of this cycle (a refusal happened).
    status_now: bool,
    stopped_cycles: u64,
    last_t: Real,
    allocations_at_start: u64,
    /// Limb 4's last force (bits) and the sequence of its first frame.
    force_repeats: (u64, u64),
    /// `sequence` of the parameter update in effect (0: the configuration's).
    parameter_sequence: u64,
    /// The cycle at whose start it took effect.
    parameter_cycle: u64,
    parameter_rejected: u64,
    parameter_rejection: Rejection,
    /// The last accepted request's sequence.
    request_last: Option<u64>,
    /// The last handled request's sequence.
    request_sequence: u64,
    request_rejection: Rejection,
    /// A `REQUEST_ENABLE` was accepted (`[remote] start = "on-request"`).
    enable_requested: bool,
    /// A part program's feed: override, hold and plan time (allocated
    /// here, advanced without allocation).
    feed: Option<Feed>,
    /// Control steps the feed has been advanced over since the start.
    feed_steps: u64,
    /// The feed sample of this cycle's step and the path sampled there,
    /// for the reference, the axes and the record (sampled once).
    feed_now: Option<(FeedSample, PathSample)>,
}

impl core::fmt::Debug for Daemon<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Daemon")
            .field("state", &self.machine.state())
            .field("cycle", &self.cycle)
            .finish_non_exhaustive()
    }
}

impl<'a> Daemon<'a> {
    /// Configure: the only place that allocates. `controller` must have
    /// `sample_time = 1 / rate`; `trajectory` is the reference source
    /// ([`Config::trajectory`]); `ports` are the drive-facing ports and
    /// `link` the relay's queues ([`crate::relay::Relay::spawn`]); `records`
    /// is the recording queue (if any); `stop` is set by the signal handler.
    ///
    /// # Errors
    /// The controller's configuration error.
    pub fn new(
        config: &'a Config,
        controller: HybridConfig,
        trajectory: TrajectorySource,
        ports: DaemonPorts,
        link: LoopLink,
        records: Option<RecordSender>,
        stop: &'a AtomicBool,
    ) -> Result<Self, pm_core::control::ControlError> {
        let period_ns = config.period_ns();
        let ts = controller.sample_time;
        let start = trajectory.start();
        let listener_fd = listener_fd(&ports);
        let limits = supervision_limits(config, controller.model);
        let feed = match &trajectory {
            TrajectorySource::Path(p) => Some(
                Feed::new(&p.feed, p.feed_override)
                    .map_err(|_| pm_core::control::ControlError::InvalidConfig { name: "feed" })?,
            ),
            _ => None,
        };
        // A part program ends when its plan time does (then SETTLE_TIME at
        // rest), however the operator's override and holds stretch it.
        // A lead-in's samples come before t = 0 (pm-sim's clock).
        let before = trajectory.lead_in_samples(ts);
        let steps = if feed.is_some() {
            u64::MAX
        } else {
            before + (config.run.duration_s / ts).round() as u64
        };
        Ok(Self {
            config,
            trajectory,
            params: controller.params,
            period_ns,
            ts,
            steps,
            before,
            ports,
            link,
            listener_fd,
            controller: HybridController::new(controller)?,
            records,
            stop,
            stats: LoopStats::new(period_ns),
            machine: StateMachine::new(),
            fault: None,
            limits,
            supervisor: Supervisor::default(),
            trip: None,
            cycle: 0,
            // Newer than anything a predecessor sent (module docs).
            command_sequence: monotonic_ns(),
            status_sequence: 0,
            first_ready_command: None,
            last_sequence: None,
            last_used_sequence: None,
            cycle_rejected: None,
            last_feedback: None,
            last_arrival_ns: 0,
            last_wake_ns: None,
            missed: 0,
            consecutive_rejected: 0,
            rejected: [0; 5],
            start_sequence: 0,
            release_from: None,
            release_timeout_periods: u64::from(crate::clock::whole_periods(
                config.drives.release_timeout_s,
                config.run.rate_hz,
            )),
            period_mismatch: None,
            last_task: start,
            reference: ReferenceInEffect::hold(start),
            reference_accepted: 0,
            reference_rejected: 0,
            reference_lost: 0,
            reference_highest: None,
            reference_rejection: Rejection::default(),
            cycle_events: false,
            status_now: false,
            stopped_cycles: 0,
            last_t: -(before as Real) * ts,
            allocations_at_start: 0,
            force_repeats: (0, 0),
            parameter_sequence: 0,
            parameter_cycle: 0,
            parameter_rejected: 0,
            parameter_rejection: Rejection::default(),
            request_last: None,
            request_sequence: 0,
            request_rejection: Rejection::default(),
            enable_requested: false,
            feed,
            feed_steps: 0,
            feed_now: None,
        })
    }

    /// Runs the loop until it stops (module docs): Init and Ready until the
    /// hand-shake is done or `handshake_timeout_s` passes, Running until the
    /// trajectory ends or a stop, then [`LINGER_CYCLES`] of safe commands.
    /// Hands back the recording queue for the run's final metadata.
    #[must_use]
    pub fn run(mut self) -> (Outcome, Option<RecordSender>) {
        let handshake_timeout_ns = (self.config.drives.handshake_timeout_s * 1e9).round() as u64;
        let handshake_deadline = monotonic_ns().saturating_add(handshake_timeout_ns);
        let status_every = u64::from((self.config.run.rate_hz / 10).max(1));
        loop {
            let state = self.machine.state();
            let signalled = self.stop.load(Ordering::Relaxed);
            // With `allow_clear_fault` a stopped daemon waits for a clear
            // (or a signal) instead of exiting.
            let may_clear = self.config.remote.allow_clear_fault && !signalled;
            if (state.stopped() && self.stopped_cycles >= LINGER_CYCLES && !may_clear)
                || self.period_mismatch.is_some()
            {
                break;
            }
            if !state.stopped() && self.link.failed() {
                self.machine.stop(StopReason::Ipc);
            }
            if !state.stopped() && signalled {
                // Enabling drives get the safe command too.
                if state == State::Running || self.release_from.is_some() {
                    self.machine.stop(StopReason::Signal);
                } else {
                    break;
                }
            }
            let deadline = match self.machine.state() {
                State::Init | State::Ready => handshake_deadline,
                _ => self
                    .last_arrival_ns
                    .saturating_add((self.missed + 1) * self.period_ns + self.period_ns / 2),
            };
            let frame = match self.wait_frame(deadline) {
                Ok(f) => f,
                Err(()) => {
                    self.machine.stop(StopReason::Ipc);
                    None
                }
            };
            match frame {
                Some(arrival) => self.on_arrival(&arrival),
                None if matches!(self.machine.state(), State::Init | State::Ready) => break,
                None => self.on_missed(),
            }
            if self.cycle.is_multiple_of(status_every) || self.status_now {
                self.status_now = false;
                self.publish_status();
            }
        }
        self.publish_status();
        let loop_allocations = self.loop_allocations();
        let outcome = Outcome {
            state: self.machine.state(),
            reason: self.machine.reason(),
            fault: self.fault,
            trip: self.trip,
            cycles: self.cycle,
            steps: self.stats.latency.count(),
            rejected: self.rejected,
            dropped_records: self.records.as_ref().map_or(0, RecordSender::dropped),
            loop_allocations,
            last_feedback: self.last_feedback,
            status: self.status(),
            stats: self.stats.clone(),
            period_mismatch: self.period_mismatch,
        };
        (outcome, self.records.take())
    }

    /// Drain first, then wait: a frame published between the last drain
    /// and the wait has already notified the listener, so nothing is lost.
    /// With `[realtime] wait = "spin"` the wait is a busy poll of the
    /// subscriber; the listener's notifications are then drained after the
    /// cycle's command is out ([`Self::drain_notifications`]).
    fn wait_frame(&mut self, deadline_ns: u64) -> Result<Option<Arrival>, ()> {
        let spin = self.config.realtime.wait == Wait::Spin;
        loop {
            let wake_ns = monotonic_ns();
            let (frame, rejected) = self.receive_frames(wake_ns)?;
            if frame.is_some() || rejected.is_some() {
                return Ok(Some(Arrival {
                    frame,
                    rejected,
                    wake_ns,
                }));
            }
            if monotonic_ns() >= deadline_ns {
                return Ok(None);
            }
            if spin {
                core::hint::spin_loop();
            } else if wait_readable(self.listener_fd, deadline_ns) {
                self.ports
                    .feedback_listener
                    .try_wait_all(|_| {})
                    .map_err(|_| ())?;
            }
        }
    }

    /// Receives every buffered frame, checks each in order (so that
    /// rejections are counted even for frames a newer one supersedes), and
    /// returns the newest valid frame and the last rejection.
    fn receive_frames(&mut self, now_ns: u64) -> Result<ReceivedFrames, ()> {
        let mut newest = None;
        let mut rejected = None;
        while let Some(sample) = self.ports.feedback.receive().map_err(|_| ())? {
            let f: DriveFeedback = *sample;
            match self.check(&f, now_ns) {
                Ok(()) => {
                    self.consecutive_rejected = 0;
                    self.last_sequence = Some(f.sequence);
                    newest = Some(f);
                }
                Err(e) => {
                    self.rejected[e.counter()] += 1;
                    self.consecutive_rejected += 1;
                    // Only Running stops on rejected frames: during the
                    // hand-shake the drives are braked, and the frames a
                    // loaded start-up finds buffered are stale (issue 12's
                    // fault tests found this); the hand-shake timeout
                    // bounds the wait for a valid one.
                    if self.machine.state() == State::Running
                        && self.consecutive_rejected
                            >= self.config.watchdog.max_consecutive_rejected
                    {
                        self.machine.stop(StopReason::RejectedFrames);
                    }
                    rejected = Some((f.sequence, e));
                }
            }
        }
        Ok((newest, rejected))
    }

    fn check(&self, f: &DriveFeedback, now_ns: u64) -> Result<(), FrameError> {
        f.validate(&self.params)?;
        check_sequence(self.last_sequence, f.sequence)?;
        check_age(
            f.timestamp_ns,
            now_ns,
            u64::from(self.config.watchdog.max_frame_age_periods) * self.period_ns,
        )
    }

    fn on_arrival(&mut self, arrival: &Arrival) {
        let wake_ns = arrival.wake_ns;
        let Some(f) = &arrival.frame else {
            let t = self.last_t;
            let reply_to = self.last_sequence.unwrap_or(0);
            let command = self.stopped_command(reply_to);
            self.finish_cycle(t, None, arrival.rejected, command, None, wake_ns, None);
            return;
        };
        if let Some(last) = self.last_used_sequence {
            self.stats.skipped_frames += f.sequence - last - 1;
        }
        self.last_used_sequence = Some(f.sequence);
        self.receive_parameters();
        self.receive_requests(f);
        self.cycle_rejected = arrival.rejected;
        self.last_feedback = Some(*f);
        self.last_arrival_ns = wake_ns;
        self.missed = 0;
        match self.machine.state() {
            State::Init | State::Ready => self.on_handshake_frame(f, wake_ns),
            State::Running => self.on_running_frame(f, wake_ns),
            State::SafeStop | State::Fault => {
                let command = self.stopped_command(f.sequence);
                let t = self.time_of(f.sequence);
                self.finish_cycle(t, Some(f), None, command, None, wake_ns, None);
            }
        }
        self.cycle_rejected = None;
    }

    fn on_handshake_frame(&mut self, f: &DriveFeedback, wake_ns: u64) {
        if f.period_ns != self.period_ns {
            // Drives on another cycle: nothing the controller computes
            // would be for their period (the loop ends; exit 5).
            self.period_mismatch = Some(f.period_ns);
            return;
        }
        self.machine.drives_seen();
        let echoed = self
            .first_ready_command
            .is_some_and(|first| f.command_sequence >= first);
        if echoed && !f.any_status(STATUS_FAULT) && !self.waiting_for_enable() {
            if f.any_status(STATUS_BRAKED) {
                self.await_release(f, wake_ns);
                return;
            }
            // The first released frame: the trajectory's time starts.
            self.machine.handshake_done();
            // From the first Running cycle of the process on (a clear does
            // not restart the count).
            if self.allocations_at_start == 0 {
                self.allocations_at_start = thread_allocations();
            }
            self.start_sequence = f.sequence;
            self.on_running_frame(f, wake_ns);
            return;
        }
        let command = self.safe_command(f.sequence);
        self.first_ready_command.get_or_insert(command.sequence);
        self.finish_before_run(f, Some(command), wake_ns);
    }

    /// The run's first trajectory time: `−t_L` with a lead-in, else 0
    /// (the time the cycles before the run carry).
    fn t_start(&self) -> Real {
        -(self.before as Real) * self.ts
    }

    fn time_of(&self, sequence: u64) -> Real {
        (sequence.saturating_sub(self.start_sequence) as Real - self.before as Real) * self.ts
    }

    /// The reference a cycle without a control step (hand-shake, watchdog
    /// wake-up, stopped without feedback) reports and records: the
    /// external reference in effect (nothing is received in such a
    /// cycle), or with the daemon's own trajectory (the paper's, a test),
    /// which has no time outside a step, the last pose held.
    fn reference_without_step(&self) -> Reference {
        match self.trajectory {
            TrajectorySource::Paper(_) | TrajectorySource::Test(_) | TrajectorySource::Path(_) => {
                Reference::hold(self.last_task)
            }
            TrajectorySource::External => self.reference.reference,
        }
    }

    /// A part program's feed at control step `k` (the feedback sequence
    /// since the start): advanced over every step since the last (a
    /// missed frame included), so that plan time follows the drives'
    /// clock; once plan time reaches the plan's end, the run ends
    /// [`SETTLE_TIME`] later.
    fn advance_feed(&mut self, k: u64) {
        let TrajectorySource::Path(program) = &self.trajectory else {
            return;
        };
        let Some(feed) = self.feed.as_mut() else {
            return;
        };
        let motion = &program.plan.motion;
        while self.feed_steps < k && !feed.finished(motion) {
            feed.advance(&program.feed);
            self.feed_steps += 1;
        }
        if feed.finished(motion) && self.steps == u64::MAX {
            self.steps = k + (SETTLE_TIME / self.ts).round() as u64;
        }
    }

    /// The reference of a step at `t`: the daemon's own trajectory's, or
    /// the external stream's (received now). With its own trajectory the
    /// loop discards what a planner sends, as it ignored the service
    /// before the relay, so the relay's queue never fills with samples
    /// nobody will read.
    fn reference_at(&mut self, t: Real) -> Reference {
        if let (TrajectorySource::Path(program), Some(feed)) = (&self.trajectory, &self.feed) {
            while self.link.reference().is_some() {}
            let sample = feed.sample(&program.plan.motion, t);
            let path = &program.plan.path;
            let p = path.sample(sample.state.s.clamp(0.0, path.length()));
            self.feed_now = Some((sample, p));
            return sample_reference(&p, &sample.state);
        }
        match self.trajectory.reference(t) {
            Some(reference) => {
                while self.link.reference().is_some() {}
                reference
            }
            None => {
                self.receive_references();
                self.reference.reference
            }
        }
    }

    /// Checks every buffered reference sample in order
    /// ([`crate::steering::check_reference`]); a refusal is counted,
    /// latched in the status (published at once) and recorded, and the
    /// position in effect is held. A cycle that refuses more than one
    /// sample (a client streaming faster than the loop) records each of
    /// them and counts them all; the status latches the cycle's first, the
    /// cause: after a refusal the position in effect is held, so what
    /// follows in the same cycle is mostly its consequence (discontinuous
    /// against the held position). A client thus finds the first refusal
    /// of its stream in the statuses it receives.
    fn receive_references(&mut self) {
        let mut refused = false;
        loop {
            let Some(input) = self.link.reference() else {
                return;
            };
            // Gaps in the numbering: samples the buffer's overflow dropped
            // (a sequence that goes back is refused below, not a gap).
            if let Some(highest) = self.reference_highest
                && input.sequence > highest + 1
            {
                self.reference_lost += input.sequence - highest - 1;
            }
            self.reference_highest = Some(
                self.reference_highest
                    .map_or(input.sequence, |h| h.max(input.sequence)),
            );
            let limits = &self.config.reference;
            match check_reference_age(&input, monotonic_ns(), limits)
                .and_then(|()| check_reference(&input, &self.reference, &self.params, limits))
            {
                Ok(r) => {
                    self.reference.accepted(&input, r);
                    self.reference_accepted += 1;
                }
                Err(rejection) => {
                    self.reference.refused();
                    self.reference_rejected += 1;
                    if !refused {
                        self.reference_rejection = rejection;
                        refused = true;
                    }
                    self.steering_event(SteeringEvent::ReferenceRefused(rejection));
                    self.status_now = true;
                }
            }
        }
    }

    /// Drains `pm/<prefix>/parameters` at the start of a cycle: each update
    /// is checked ([`crate::steering::parameter_tuning`]) and handed to the
    /// controller's [`HybridController::retune`], which applies it
    /// bumplessly at this cycle's step (in Init and Ready: at the run's
    /// first step). Refused with `wrong-state` in SafeStop and Fault.
    fn receive_parameters(&mut self) {
        loop {
            let Some(update) = self.link.parameters() else {
                return;
            };
            let last = (self.parameter_sequence > 0).then_some(self.parameter_sequence);
            let state = self.machine.state();
            let outcome = parameter_tuning(&update, last).and_then(|tuning| {
                // Stopped, the controller does not step, and a clear
                // resets it: an update would not take effect when it says.
                if state.stopped() {
                    return Err(rejection(
                        update.sequence,
                        RejectionReason::WrongState,
                        state as u32,
                        Real::NAN,
                        Real::NAN,
                    ));
                }
                let feed = self.feed_override_of(&update)?;
                self.controller
                    .retune(&tuning)
                    .map_err(|e| retune_rejection(&update, &e))?;
                if let (Some(fraction), Some(f)) = (feed, self.feed.as_mut()) {
                    // Checked by feed_override_of.
                    let _ = f.set_override(fraction);
                }
                Ok(())
            });
            match outcome {
                Ok(()) => {
                    self.parameter_sequence = update.sequence;
                    // This cycle's number (finish_cycle counts it from 1).
                    self.parameter_cycle = self.cycle + 1;
                }
                Err(rejection) => {
                    self.parameter_rejected += 1;
                    self.parameter_rejection = rejection;
                }
            }
            self.steering_event(SteeringEvent::Parameters {
                sequence: update.sequence,
                refused: outcome.err(),
                in_effect: parameters_in_effect(
                    self.controller.next_config(),
                    update.sequence,
                    self.feed.as_ref().map(|f| f.override_fraction() * 100.0),
                ),
            });
            self.status_now = true;
        }
    }

    /// The feed override of an update's [`PARAM_FEED_OVERRIDE`] group (1:
    /// 100 %), `None` without the group.
    ///
    /// # Errors
    /// [`RejectionReason::NoPath`] without a part program,
    /// [`RejectionReason::InvalidParameter`] (index the group bit, value
    /// the override, limit 150) outside 0–150 %.
    fn feed_override_of(&self, update: &ParameterUpdate) -> Result<Option<Real>, Rejection> {
        if update.groups & PARAM_FEED_OVERRIDE == 0 {
            return Ok(None);
        }
        let refuse = |reason| {
            rejection(
                update.sequence,
                reason,
                PARAM_FEED_OVERRIDE,
                update.feed_override,
                pm_sim::path::feed::MAX_OVERRIDE * 100.0,
            )
        };
        if self.feed.is_none() {
            return Err(refuse(RejectionReason::NoPath));
        }
        let fraction = update.feed_override / 100.0;
        if !(0.0..=pm_sim::path::feed::MAX_OVERRIDE).contains(&fraction) {
            return Err(refuse(RejectionReason::InvalidParameter));
        }
        Ok(Some(fraction))
    }

    /// Drains `pm/<prefix>/request` at the start of a cycle with feedback
    /// `f` and acts on each accepted request
    /// ([`crate::steering::decide_request`], the state machine's docs).
    fn receive_requests(&mut self, f: &DriveFeedback) {
        loop {
            let Some(request) = self.link.request() else {
                return;
            };
            let state = self.machine.state();
            let outcome = decide_request(
                &request,
                self.request_last,
                &self.config.remote,
                state,
                self.waiting_for_enable(),
                !f.any_status(STATUS_FAULT),
            );
            self.request_sequence = request.sequence;
            // Feed hold and resume need a part program.
            let outcome = outcome.and_then(|action| match action {
                RequestAction::FeedHold | RequestAction::FeedResume if self.feed.is_none() => {
                    Err(rejection(
                        request.sequence,
                        RejectionReason::NoPath,
                        request.kind,
                        Real::NAN,
                        Real::NAN,
                    ))
                }
                _ => Ok(action),
            });
            match outcome {
                Ok(action) => {
                    self.request_last = Some(request.sequence);
                    match action {
                        RequestAction::Stop => {
                            self.machine.stop(StopReason::Request);
                        }
                        RequestAction::Enable => self.enable_requested = true,
                        RequestAction::ClearFault => self.clear(),
                        RequestAction::FeedHold => {
                            if let Some(feed) = self.feed.as_mut() {
                                feed.hold();
                            }
                        }
                        RequestAction::FeedResume => {
                            if let Some(feed) = self.feed.as_mut() {
                                feed.resume();
                            }
                        }
                    }
                }
                Err(rejection) => self.request_rejection = rejection,
            }
            self.steering_event(SteeringEvent::Request {
                sequence: request.sequence,
                kind: request.kind,
                refused: outcome.err(),
            });
            self.status_now = true;
        }
    }

    /// Whether the daemon waits in Init/Ready for a `REQUEST_ENABLE`.
    fn waiting_for_enable(&self) -> bool {
        self.config.remote.start == Start::OnRequest
            && !self.enable_requested
            && matches!(self.machine.state(), State::Init | State::Ready)
    }

    /// An accepted `REQUEST_CLEAR_FAULT`: back to Ready with the
    /// controller reset; the hand-shake and the run start again (an
    /// external reference holds the pose where the platform stopped).
    fn clear(&mut self) {
        self.machine.reset();
        self.machine.drives_seen();
        self.controller.reset();
        self.fault = None;
        self.trip = None;
        self.supervisor = Supervisor::default();
        self.first_ready_command = None;
        self.release_from = None;
        self.stopped_cycles = 0;
        self.missed = 0;
        self.consecutive_rejected = 0;
        self.force_repeats = (0, 0);
        self.enable_requested = false;
        self.last_wake_ns = None;
        let sequence = self.reference.sequence;
        self.reference = ReferenceInEffect::hold(self.last_task);
        self.reference.sequence = sequence;
        // The program restarts from its beginning, as the trajectory does.
        if let (TrajectorySource::Path(p), Some(feed)) = (&self.trajectory, self.feed.as_mut()) {
            feed.restart(p.feed_override);
            self.feed_steps = 0;
            self.steps = u64::MAX;
        }
    }

    fn vision(&self, sequence: u64) -> Option<pm_core::control::hybrid::VisionPose> {
        match drain(&self.ports.pose) {
            Ok((Some(p), _)) if p.sequence == sequence && p.validate().is_ok() => p.vision_pose(),
            _ => None,
        }
    }

    /// A hand-shake frame after the echo, with a brake still closed:
    /// enable the drives with the hold forces, for at most
    /// `release_timeout_s` from the first such frame (then SafeStop
    /// `drives-stopped`).
    fn await_release(&mut self, f: &DriveFeedback, wake_ns: u64) {
        let from = *self.release_from.get_or_insert(f.sequence);
        if f.sequence - from > self.release_timeout_periods {
            self.machine.stop(StopReason::DrivesStopped);
            let command = self.stopped_command(f.sequence);
            self.finish_before_run(f, command, wake_ns);
            return;
        }
        let command = self.command(f.sequence, ENABLE_ALL, self.hold_forces(), DriveMode::Force);
        self.finish_before_run(f, Some(command), wake_ns);
    }

    /// A hand-shake cycle's end (no control step, no reference): at the
    /// run's first time ([`Self::t_start`]).
    fn finish_before_run(
        &mut self,
        f: &DriveFeedback,
        command: Option<DriveCommand>,
        wake_ns: u64,
    ) {
        self.finish_cycle(self.t_start(), Some(f), None, command, None, wake_ns, None);
    }

    fn on_running_frame(&mut self, f: &DriveFeedback, wake_ns: u64) {
        let braked = f.any_status(STATUS_BRAKED);
        let k = f.sequence - self.start_sequence;
        let t = self.time_of(f.sequence);
        self.last_t = t;
        if k >= self.steps {
            self.machine.stop(StopReason::Completed);
            let command = self.stopped_command(f.sequence);
            self.finish_cycle(t, Some(f), None, command, None, wake_ns, None);
            return;
        }
        if f.any_status(STATUS_FAULT) {
            self.machine.stop(StopReason::DriveFault);
        }
        if braked {
            self.machine.stop(StopReason::DrivesStopped);
        }
        self.check_force_sensor(f, braked);
        self.advance_feed(k);
        let reference = self.reference_at(t);
        if self.machine.state().stopped() {
            let command = self.stopped_command(f.sequence);
            self.finish_cycle(t, Some(f), None, command, None, wake_ns, Some(reference));
            return;
        }
        let measurement = f.measurement(self.vision(f.sequence));
        match self.controller.step(&measurement, &reference) {
            Ok(c) => {
                self.last_task = c.status.task;
                let off = (c.status.task - reference.position).amax();
                // The start-pose check first; then the supervision
                // (following error, saturation). Either stop sends the
                // safe command in this very cycle.
                let start_off = k == 0 && !(off <= self.config.watchdog.start_tolerance);
                let trip = if start_off {
                    None
                } else {
                    let cycle = Cycle::new(
                        f.sequence,
                        JointVector::from(f.length),
                        reference,
                        &c.status,
                    );
                    let force_limit = self.controller.config().force_limit;
                    self.supervisor
                        .check(&self.limits, &self.params, &cycle, &force_limit)
                };
                let stop = if start_off {
                    Some(StopReason::StartPose)
                } else {
                    trip.map(Trip::reason)
                };
                if let Some(reason) = stop {
                    self.trip = trip;
                    self.machine.stop(reason);
                    let command = self.stopped_command(f.sequence);
                    self.finish_cycle(
                        t,
                        Some(f),
                        None,
                        command,
                        Some(c.status),
                        wake_ns,
                        Some(reference),
                    );
                    return;
                }
                let command = self.command(f.sequence, ENABLE_ALL, c.forces, DriveMode::Force);
                self.finish_cycle(
                    t,
                    Some(f),
                    None,
                    Some(command),
                    Some(c.status),
                    wake_ns,
                    Some(reference),
                );
            }
            Err(fault) => {
                self.fault = Some(fault);
                self.machine.stop(StopReason::Controller);
                let command = self.stopped_command(f.sequence);
                self.finish_cycle(t, Some(f), None, command, None, wake_ns, Some(reference));
            }
        }
    }

    /// The stuck-sensor watchdog (`watchdog.stuck_force_periods`): a load
    /// cell that repeats its value bit for bit while the platform moves
    /// has stopped measuring. Counted in periods (feedback sequence), so
    /// frames skipped under load do not stretch it.
    fn check_force_sensor(&mut self, f: &DriveFeedback, braked: bool) {
        let limit = u64::from(self.config.watchdog.stuck_force_periods);
        let bits = f.force[3].to_bits();
        let (last, since) = self.force_repeats;
        if braked || bits != last {
            self.force_repeats = (bits, f.sequence);
        } else if limit > 0 && f.sequence - since >= limit {
            self.machine.stop(StopReason::StuckSensor);
        }
    }

    fn on_missed(&mut self) {
        self.missed += 1;
        if self.machine.state() == State::Running
            && self.missed >= u64::from(self.config.watchdog.feedback_timeout_periods)
        {
            self.machine.stop(StopReason::FeedbackTimeout);
        }
        let t = self.last_t + self.missed as Real * self.ts;
        let reply_to = self.last_sequence.unwrap_or(0);
        let command = self.stopped_command(reply_to);
        let now = monotonic_ns();
        self.finish_cycle(t, None, None, command, None, now, None);
    }

    /// The safe command: enable cleared, hold (static forces of the last
    /// estimated pose, limited) or zero force.
    fn safe_command(&mut self, reply_to: u64) -> DriveCommand {
        let (force, mode) = match self.config.watchdog.safe_command {
            SafeCommand::ZeroForce => (JointVector::zeros(), DriveMode::ZeroForce),
            SafeCommand::Hold => (self.hold_forces(), DriveMode::Hold),
        };
        self.command(reply_to, 0, force, mode)
    }

    /// The next command (its sequence counted up), computed from feedback
    /// `reply_to`, with the `enable` mask, `force` and one `mode` for all
    /// four drives; stamped when sent ([`Self::publish`]).
    fn command(
        &mut self,
        reply_to: u64,
        enable: u32,
        force: JointVector,
        mode: DriveMode,
    ) -> DriveCommand {
        self.command_sequence += 1;
        DriveCommand {
            version: WIRE_VERSION,
            enable,
            sequence: self.command_sequence,
            reply_to,
            timestamp_ns: 0,
            force: force.into(),
            mode: [mode as u32; 4],
        }
    }

    /// The static forces that hold the last estimated pose, limited to
    /// `watchdog.hold_force_limit_n` (zero where they cannot be computed).
    fn hold_forces(&self) -> JointVector {
        let limit = self.config.watchdog.hold_force_limit_n;
        static_forces(&self.params, &self.last_task)
            .ok()
            .unwrap_or_else(JointVector::zeros)
            .map(|v| v.clamp(-limit, limit))
    }

    /// The safe command if stopped, else none (hold the last command).
    fn stopped_command(&mut self, reply_to: u64) -> Option<DriveCommand> {
        self.machine
            .state()
            .stopped()
            .then(|| self.safe_command(reply_to))
    }

    /// Sends `command` to the drives, stamped with the time of sending;
    /// returns it as sent.
    fn publish(&mut self, command: &DriveCommand) -> DriveCommand {
        let mut c = *command;
        c.timestamp_ns = monotonic_ns();
        if send(&self.ports.command, c).is_err() {
            self.machine.stop(StopReason::Ipc);
        }
        c
    }

    #[expect(
        clippy::too_many_arguments,
        reason = "one cycle's facts, gathered in one place"
    )]
    fn finish_cycle(
        &mut self,
        t: Real,
        feedback: Option<&DriveFeedback>,
        rejected: Option<(u64, FrameError)>,
        command: Option<DriveCommand>,
        status: Option<Status>,
        wake_ns: u64,
        reference: Option<Reference>,
    ) {
        let sent = command.as_ref().map(|c| self.publish(c));
        let sent_ns = sent.map(|c| c.timestamp_ns);
        let mut timing = CycleTiming::default();
        let running = status.is_some();
        if let (Some(f), Some(sent)) = (feedback, sent_ns) {
            let period = self.last_wake_ns.map_or(self.period_ns, |w| wake_ns - w);
            timing = CycleTiming {
                period_ns: period,
                jitter_ns: period as i64 - self.period_ns as i64,
                compute_ns: sent - wake_ns,
                latency_ns: sent.saturating_sub(f.timestamp_ns),
                overruns: self.stats.overruns,
            };
            if running {
                if self.last_wake_ns.is_some() {
                    self.stats.jitter.record(timing.jitter_ns.unsigned_abs());
                }
                self.stats.compute.record(timing.compute_ns);
                self.stats.latency.record(timing.latency_ns);
                if timing.latency_ns > self.period_ns {
                    self.stats.overruns += 1;
                    timing.overruns = self.stats.overruns;
                }
            }
        }
        if feedback.is_some() {
            self.last_wake_ns = Some(wake_ns);
        }
        if self.machine.state().stopped() {
            self.stopped_cycles += 1;
        }
        self.cycle += 1;
        let reference = reference.unwrap_or_else(|| self.reference_without_step());
        self.publish_cycle(t, feedback, sent, status.as_ref(), &reference, &timing);
        let path = self.feed_now.take().map(|(f, _)| f);
        self.drain_notifications();
        let rejected = rejected.or(self.cycle_rejected);
        let mut record = self.record(t, feedback, rejected, command, status, timing);
        record.reference = reference;
        record.path = path;
        let every = u64::from(self.config.recording.every);
        let events = core::mem::take(&mut self.cycle_events);
        let always = !running || rejected.is_some() || events;
        self.send_record(&record, always || self.cycle.is_multiple_of(every));
    }

    /// Empties the feedback listener's socket when the loop spins (it never
    /// reads it then, and a full socket would make the drives' notify
    /// fail), outside the timed part; nothing with the event wait, which
    /// reads it.
    fn drain_notifications(&self) {
        if self.config.realtime.wait == Wait::Spin {
            let _ = self.ports.feedback_listener.try_wait_all(|_| {});
        }
    }

    /// Hands this cycle's [`CycleFrame`], with the feedback it used and
    /// the command it sent (`command`, as sent), to the relay for monitors,
    /// after the command went out (outside the timed part), and wakes the
    /// relay. A frame that does not fit the relay's queue is dropped and
    /// counted; the loop never waits for the relay or a reader.
    fn publish_cycle(
        &mut self,
        t: Real,
        feedback: Option<&DriveFeedback>,
        command: Option<DriveCommand>,
        status: Option<&Status>,
        reference: &Reference,
        timing: &CycleTiming,
    ) {
        let nan = [Real::NAN; 4];
        let reference_lengths =
            inverse_kinematics(&self.params, &reference.position).map_or(nan, |l| l.lengths.into());
        let frame = CycleFrame {
            version: WIRE_VERSION,
            state: self.machine.state() as u32,
            // Counted from 1 (this cycle included), as the status's `cycles`
            // and the recording's `cycle`.
            sequence: self.cycle,
            timestamp_ns: command.map_or_else(monotonic_ns, |c| c.timestamp_ns),
            t,
            feedback_sequence: feedback.map_or(0, |f| f.sequence),
            command_sequence: command.map_or(0, |c| c.sequence),
            parameter_sequence: self.parameter_sequence,
            lengths: feedback.map_or(nan, |f| f.length),
            rates: feedback.map_or(nan, |f| f.rate),
            measured_force: feedback.map_or(nan, |f| f.force),
            command_force: command.map_or([0.0; 4], |c| c.force),
            reference_lengths,
            reference_position: reference.position.into(),
            reference_velocity: reference.velocity.into(),
            reference_acceleration: reference.acceleration.into(),
            task: status.map_or(self.last_task, |s| s.task).into(),
            jitter_ns: timing.jitter_ns,
            compute_ns: timing.compute_ns,
            latency_ns: timing.latency_ns,
            estimates: status
                .and_then(|s| s.estimates)
                .map_or([Real::NAN; STRUCTURED], Into::into),
            commanded: u32::from(command.is_some()),
            reason: self.machine.reason().map_or(0, |r| r as u32),
            task_rate: status.map_or([Real::NAN; 3], |s| s.task_rate.into()),
            desired_force: status.map_or(nan, |s| s.desired_forces.into()),
            gains: status.map_or([Real::NAN; 9], |s| {
                let g = &s.network_gains;
                core::array::from_fn(|k| g[k / 3][k % 3])
            }),
            friction_feed_forward: status.map_or(nan, |s| s.friction_feed_forward.into()),
            drive_lead: status.map_or(nan, |s| s.drive_lead.into()),
            disturbance: status.map_or([Real::NAN; 3], |s| s.disturbance.into()),
        };
        // A part program's step: the X/Y axes' setpoint of its feed.
        let axes = self
            .feed_now
            .map(|(f, p)| axes_setpoint(&f, &p, &frame, feedback));
        self.link.push_cycle(CycleOut {
            frame,
            feedback: feedback.copied(),
            command,
            axes,
        });
        self.link.wake();
    }

    fn record(
        &self,
        t: Real,
        feedback: Option<&DriveFeedback>,
        rejected: Option<(u64, FrameError)>,
        command: Option<DriveCommand>,
        status: Option<Status>,
        timing: CycleTiming,
    ) -> Record {
        Record {
            cycle: self.cycle,
            t,
            state: self.machine.state(),
            reason: self.machine.reason(),
            feedback: feedback.copied(),
            rejected,
            reference: Reference::hold(self.last_task),
            command,
            status,
            fault: self.fault,
            timing,
            path: None,
        }
    }

    /// Queues a steering event for the recording thread; this cycle's
    /// record is then sent whatever the decimation, so that the event has
    /// its cycle and time.
    fn steering_event(&mut self, event: SteeringEvent) {
        self.cycle_events = true;
        if let Some(r) = self.records.as_mut() {
            r.try_send_event(event);
        }
    }

    fn send_record(&mut self, record: &Record, wanted: bool) {
        if wanted && let Some(r) = self.records.as_mut() {
            r.try_send(record);
        }
    }

    fn status(&self) -> DaemonStatus {
        DaemonStatus {
            version: WIRE_VERSION,
            state: self.machine.state() as u32,
            sequence: self.status_sequence,
            timestamp_ns: monotonic_ns(),
            reason: self.machine.reason().map_or(0, |r| r as u32),
            reserved: 0,
            cycles: self.cycle,
            feedback_sequence: self.last_sequence.unwrap_or(0),
            overruns: self.stats.overruns,
            skipped_frames: self.stats.skipped_frames,
            rejected: self.rejected,
            dropped_records: self.records.as_ref().map_or(0, RecordSender::dropped),
            loop_allocations: self.loop_allocations(),
            jitter_ns: self.stats.jitter.summary(),
            compute_ns: self.stats.compute.summary(),
            latency_ns: self.stats.latency.summary(),
            reference_accepted: self.reference_accepted,
            reference_rejected: self.reference_rejected,
            reference_rejection: self.reference_rejection,
            parameter_sequence: self.parameter_sequence,
            parameter_cycle: self.parameter_cycle,
            parameter_rejected: self.parameter_rejected,
            parameter_rejection: self.parameter_rejection,
            request_sequence: self.request_sequence,
            request_rejection: self.request_rejection,
            reference_lost: self.reference_lost,
            relay_dropped: self.link.dropped(),
            steering_dropped: self.link.steering_dropped(),
        }
    }

    /// Allocations by the loop thread since the first Running cycle.
    fn loop_allocations(&self) -> u64 {
        match self.machine.state() {
            State::Init | State::Ready => 0,
            _ => thread_allocations() - self.allocations_at_start,
        }
    }

    fn publish_status(&mut self) {
        self.status_sequence += 1;
        let status = self.status();
        // A status that does not fit the relay's queue is counted and lost;
        // the loop goes on.
        self.link.push_status(status);
        self.link.wake();
    }
}
