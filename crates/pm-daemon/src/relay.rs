//! The relay: the loop thread's only link to monitors and steering
//! clients (issue 22).
//!
//! A process that connects to an iceoryx2 port makes iceoryx2 set up the
//! connection inside the peer's next `send` or `receive`, and that
//! allocates. So the loop owns only the drive-facing ports
//! ([`crate::services::DaemonPorts`]). Every port a monitor or a steering
//! client can reach belongs to this module's thread
//! ([`crate::services::RelayPorts`]), which runs at normal priority (it is
//! spawned before the loop thread takes its real-time settings) and on its
//! own iceoryx2 node:
//!
//! ```text
//!            drives ──feedback──▶ ┌──────┐ ──command──▶ drives
//!                                 │ loop │
//!   ┌───────────────────────────▶ └──────┘ ──┐  lock-free SPSC queues
//!   │ references, parameters,                 │  cycle frames (+ the feedback
//!   │ requests                                │  used and the command sent),
//!   │                                         ▼  statuses
//! ┌─┴───────────────────────────────────────────┐
//! │ relay thread: status, cycle, monitor/feedback, monitor/command, axes,
//! │ reference, parameters, request              │◀── monitors, steering clients
//! └─────────────────────────────────────────────┘
//! ```
//!
//! * The queues are [`rtrb`] ring buffers, allocated once when the relay is
//!   spawned; a push or pop is wait-free and allocates nothing. The loop
//!   never waits for the relay: a frame that does not fit its full queue
//!   is dropped and counted ([`LoopLink::dropped`],
//!   `DaemonStatus::relay_dropped`); a steering sample that does not fit
//!   the loop's inbound queue is dropped and counted by the relay
//!   (`DaemonStatus::steering_dropped`; a reference also shows as a gap,
//!   `reference_lost`).
//! * The loop wakes the relay after each cycle, once its command is out
//!   ([`LoopLink::wake`]: `Thread::unpark`, a futex wake without
//!   allocation, outside the timed part). The relay also wakes on its own
//!   every [`RELAY_POLL`], so steering requests still flow while the loop
//!   waits (a hand-shake without feedback).
//! * A steering sample therefore reaches the loop at most one cycle later
//!   than when the loop read the services itself: the relay moves it
//!   after the cycle in which it arrived, the loop reads it at the start
//!   of the next.
//! * An iceoryx2 receive error in the relay is reported to the loop
//!   ([`LoopLink::failed`]), which stops with `StopReason::Ipc` as it did
//!   for its own ports; a failed send to monitors is lost, as before.

use crate::frames::{
    AxesSetpoint, BusStatus, CycleFrame, DaemonStatus, DriveCommand, DriveFeedback,
    ParameterUpdate, ReferenceInput, Request,
};
use crate::services::{RelayPorts, ServiceError, Sub, create_node, send};
use core::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use core::time::Duration;
use rtrb::{Consumer, Producer, RingBuffer};
use std::sync::Arc;
use std::thread::{JoinHandle, Thread};

/// Cycles the loop→relay queue holds: a second of a 1 kHz loop, so a relay
/// stalled by the machine for less than that loses nothing.
pub const CYCLE_QUEUE: usize = 1024;
/// Statuses the loop→relay queue holds (10 Hz, plus one per refusal).
pub const STATUS_QUEUE: usize = 64;
/// Samples each relay→loop steering queue holds (four times a service's
/// subscriber buffer).
pub const STEERING_QUEUE: usize = 4 * crate::services::SUBSCRIBER_BUFFER;
/// The relay's own wake-up period when the loop does not wake it.
pub const RELAY_POLL: Duration = Duration::from_millis(5);

/// One cycle for monitors: the cycle frame, the feedback frame the loop
/// used and the command it sent (as sent, with its timestamp).
#[derive(Debug, Clone, Copy)]
pub struct CycleOut {
    /// `pm/<prefix>/cycle`.
    pub frame: CycleFrame,
    /// `pm/<prefix>/monitor/feedback`.
    pub feedback: Option<DriveFeedback>,
    /// `pm/<prefix>/monitor/command`.
    pub command: Option<DriveCommand>,
    /// `pm/<prefix>/axes` (a part program's cycles).
    pub axes: Option<AxesSetpoint>,
}

/// What the relay and the loop share besides the queues.
#[derive(Debug, Default)]
struct Shared {
    /// Set by [`Relay::finish`]: publish what is queued, then exit.
    stop: AtomicBool,
    /// An iceoryx2 receive of the relay failed.
    failed: AtomicBool,
    /// Steering samples dropped for a full inbound queue.
    steering_dropped: AtomicU64,
}

/// The loop's end of the relay: queues out (cycles, statuses) and in
/// (references, parameter updates, requests). Every method is wait-free
/// and allocation-free.
#[derive(Debug)]
pub struct LoopLink {
    cycles: Producer<CycleOut>,
    statuses: Producer<DaemonStatus>,
    references: Consumer<ReferenceInput>,
    parameters: Consumer<ParameterUpdate>,
    requests: Consumer<Request>,
    relay: Thread,
    shared: Arc<Shared>,
    dropped: u64,
}

impl LoopLink {
    /// Queues this cycle for monitors (a full queue drops it, counted).
    pub fn push_cycle(&mut self, cycle: CycleOut) {
        if self.cycles.push(cycle).is_err() {
            self.dropped += 1;
        }
    }

    /// Queues a status for monitors (a full queue drops it, counted).
    pub fn push_status(&mut self, status: DaemonStatus) {
        if self.statuses.push(status).is_err() {
            self.dropped += 1;
        }
    }

    /// Wakes the relay to publish what is queued and fetch steering input.
    pub fn wake(&self) {
        self.relay.unpark();
    }

    /// The next reference sample, in arrival order.
    pub fn reference(&mut self) -> Option<ReferenceInput> {
        self.references.pop().ok()
    }

    /// The next parameter update, in arrival order.
    pub fn parameters(&mut self) -> Option<ParameterUpdate> {
        self.parameters.pop().ok()
    }

    /// The next request, in arrival order.
    pub fn request(&mut self) -> Option<Request> {
        self.requests.pop().ok()
    }

    /// Frames (cycles and statuses) dropped for a full queue.
    #[must_use]
    pub const fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Steering samples the relay dropped for a full queue.
    #[must_use]
    pub fn steering_dropped(&self) -> u64 {
        self.shared.steering_dropped.load(Ordering::Relaxed)
    }

    /// Whether an iceoryx2 receive of the relay failed.
    #[must_use]
    pub fn failed(&self) -> bool {
        self.shared.failed.load(Ordering::Relaxed)
    }
}

/// What the relay did over its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RelaySummary {
    /// The EtherCAT gateway's latest status, if one ran the drives
    /// (`pm/<prefix>/bus/status`).
    pub bus: Option<BusStatus>,
    /// Cycle frames published.
    pub cycles: u64,
    /// Statuses published.
    pub statuses: u64,
    /// Steering samples handed to the loop.
    pub steering: u64,
    /// Steering samples dropped for a full queue.
    pub steering_dropped: u64,
}

/// The relay thread ([module docs](self)). Dropping it without
/// [`Relay::finish`] (a start-up that failed after the spawn) stops and
/// joins the thread the same way.
#[derive(Debug)]
pub struct Relay {
    handle: Option<JoinHandle<RelaySummary>>,
    shared: Arc<Shared>,
}

/// The relay thread's ends of the queues.
struct RelayEnds {
    cycles: Consumer<CycleOut>,
    statuses: Consumer<DaemonStatus>,
    references: Producer<ReferenceInput>,
    parameters: Producer<ParameterUpdate>,
    requests: Producer<Request>,
}

impl Relay {
    /// Spawns the relay thread, which creates its own node (`pm-daemon-relay`
    /// in `domain`) and opens the monitor- and steering-facing services of
    /// `prefix`. Returns once the ports are open. Call it before the loop
    /// thread applies its real-time settings, so the relay keeps the
    /// default scheduler and CPU set.
    ///
    /// # Errors
    /// [`ServiceError`] if the node or a port cannot be made (another
    /// daemon's relay holds the publishers, say); a thread that cannot be
    /// spawned is [`ServiceError::Ipc`].
    pub fn spawn(prefix: &str, domain: Option<&str>) -> Result<(Self, LoopLink), ServiceError> {
        let (cycles_in, cycles_out) = RingBuffer::new(CYCLE_QUEUE);
        let (statuses_in, statuses_out) = RingBuffer::new(STATUS_QUEUE);
        let (references_in, references_out) = RingBuffer::new(STEERING_QUEUE);
        let (parameters_in, parameters_out) = RingBuffer::new(STEERING_QUEUE);
        let (requests_in, requests_out) = RingBuffer::new(STEERING_QUEUE);
        let shared = Arc::new(Shared::default());
        let ends = RelayEnds {
            cycles: cycles_out,
            statuses: statuses_out,
            references: references_in,
            parameters: parameters_in,
            requests: requests_in,
        };
        let (ready, opened) = std::sync::mpsc::sync_channel(1);
        let prefix = prefix.to_owned();
        let domain = domain.map(str::to_owned);
        let thread_shared = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name("pm-relay".into())
            .spawn(move || {
                let ports = create_node("pm-daemon-relay", domain.as_deref())
                    .and_then(|(node, _)| RelayPorts::open(&node, &prefix).map(|p| (node, p)));
                match ports {
                    Ok((_node, ports)) => {
                        let _ = ready.send(Ok(()));
                        relay(&ports, ends, &thread_shared)
                    }
                    Err(e) => {
                        let _ = ready.send(Err(e));
                        RelaySummary::default()
                    }
                }
            })
            .map_err(|e| ServiceError::Ipc {
                what: "relay thread".into(),
                detail: e.to_string(),
            })?;
        let outcome = opened.recv().unwrap_or_else(|_| {
            Err(ServiceError::Ipc {
                what: "relay thread".into(),
                detail: "ended before opening its ports".into(),
            })
        });
        if let Err(e) = outcome {
            let _ = handle.join();
            return Err(e);
        }
        let link = LoopLink {
            cycles: cycles_in,
            statuses: statuses_in,
            references: references_out,
            parameters: parameters_out,
            requests: requests_out,
            relay: handle.thread().clone(),
            shared: Arc::clone(&shared),
            dropped: 0,
        };
        Ok((
            Self {
                handle: Some(handle),
                shared,
            },
            link,
        ))
    }

    /// Publishes what the loop queued last and ends the thread (call after
    /// the loop ended: its final status is then published).
    #[must_use]
    pub fn finish(mut self) -> RelaySummary {
        self.stop()
    }

    fn stop(&mut self) -> RelaySummary {
        self.shared.stop.store(true, Ordering::Release);
        self.handle.take().map_or_else(RelaySummary::default, |h| {
            h.thread().unpark();
            h.join().unwrap_or_default()
        })
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}

/// Moves every sample `subscriber` holds into `queue`; a full queue drops
/// the sample (counted). Returns the samples moved, or `Err` on a receive
/// error.
fn forward<T: core::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend>(
    subscriber: &Sub<T>,
    queue: &mut Producer<T>,
    shared: &Shared,
) -> Result<u64, ()> {
    let mut moved = 0;
    while let Some(sample) = subscriber.receive().map_err(|_| ())? {
        if queue.push(*sample).is_ok() {
            moved += 1;
        } else {
            shared.steering_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
    Ok(moved)
}

/// The relay thread's loop ([module docs](self)).
fn relay(ports: &RelayPorts, mut ends: RelayEnds, shared: &Shared) -> RelaySummary {
    let mut summary = RelaySummary::default();
    loop {
        // Read before draining: what the loop queued before `finish` is
        // then published by this last pass.
        let stopping = shared.stop.load(Ordering::Acquire);
        while let Ok(c) = ends.cycles.pop() {
            let _ = send(&ports.cycle, c.frame);
            if let Some(f) = c.feedback {
                let _ = send(&ports.feedback, f);
            }
            if let Some(command) = c.command {
                let _ = send(&ports.command, command);
            }
            if let Some(axes) = c.axes {
                let _ = send(&ports.axes, axes);
            }
            summary.cycles += 1;
        }
        while let Ok(status) = ends.statuses.pop() {
            let _ = send(&ports.status, status);
            summary.statuses += 1;
        }
        let moved = forward(&ports.reference, &mut ends.references, shared)
            .and_then(|a| Ok(a + forward(&ports.parameters, &mut ends.parameters, shared)?))
            .and_then(|a| Ok(a + forward(&ports.request, &mut ends.requests, shared)?));
        match moved {
            Ok(n) => summary.steering += n,
            Err(()) => shared.failed.store(true, Ordering::Relaxed),
        }
        while let Ok(Some(sample)) = ports.bus.receive() {
            summary.bus = Some(*sample);
        }
        if stopping {
            break;
        }
        std::thread::park_timeout(RELAY_POLL);
    }
    summary.steering_dropped = shared.steering_dropped.load(Ordering::Relaxed);
    summary
}
