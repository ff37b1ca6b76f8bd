//! The ring's loop on a raw socket: one thread that sleeps to the next
//! SYNC0's absolute deadline or until a frame arrives
//! (`pm_daemon::clock::wait_readable`, `ppoll` with a nanosecond
//! timeout), answers each frame at once and runs each SYNC0 when due.
//!
//! ## Response time (how it is measured)
//! Per answered frame: from the kernel's receive timestamp of the frame
//! (`SIOCGSTAMPNS`, taken when the veth or NIC driver hands it to the
//! stack) to the return of the `sendto` of the reply, both on
//! `CLOCK_REALTIME`, into a log-linear histogram (`pm_daemon::stats`);
//! the exit line reports p50, p99 and the maximum. It includes the
//! wake-up of the thread, the processing of every datagram by the four
//! SubDevices and the send; not the wire.
//!
//! ## Scripted bus faults
//! [`Ring::exchange`] says what becomes of each frame
//! ([`crate::bus_fault`]); a duplicated reply is sent twice in a row (the
//! second copy untimed), a late one (`slow`) waits in a [`DelayQueue`] of
//! [`LATE_REPLIES`] frames, allocated before the loop, which the loop
//! sends when due: it wakes for the earlier of the next SYNC0 and the
//! oldest late reply, so SYNC0 keeps its time. Its response time includes
//! the delay. A late reply that finds the queue full is lost (`lost`).
//! Each fault applied prints `ring: event=fault …` once, after the frame
//! or SYNC0 it touched (outside the allocation counts).
//!
//! ## Allocation
//! The loop thread counts its heap allocations
//! (`pm_daemon::alloc_count`, when the binary installs the counting
//! allocator) around each frame and each SYNC0 separately; the exit line
//! reports both (`frame_allocations`, `sync0_allocations`).

use crate::bus_fault::DelayQueue;
use crate::ring::{Ring, RingStats};
use crate::socket::{RawSocket, realtime_ns};
use core::sync::atomic::{AtomicBool, Ordering};
use pm_daemon::alloc_count::thread_allocations;
use pm_daemon::clock::{monotonic_ns, wait_readable};
use pm_daemon::stats::Histogram;
use std::io::Write;

/// Late replies (`slow`) that can wait at a time.
pub const LATE_REPLIES: usize = 64;

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// The ring's counters.
    pub stats: RingStats,
    /// Frame response times (ns): p50, p99, max.
    pub response_ns: [u64; 3],
    /// Frames with a response time.
    pub timed_frames: u64,
    /// Heap allocations while processing frames.
    pub frame_allocations: u64,
    /// Heap allocations in SYNC0 events.
    pub sync0_allocations: u64,
    /// Send errors.
    pub send_errors: u64,
}

impl RunSummary {
    /// The exit line (`ring: exit …`).
    #[must_use]
    pub fn line(&self) -> String {
        let s = &self.stats;
        format!(
            "ring: exit frames={} ignored={} malformed={} sync0={} overruns={} brakes={} \
             watchdog_expiries={} response_p50_us={:.1} response_p99_us={:.1} \
             response_max_us={:.1} timed_frames={} frame_allocations={} sync0_allocations={} \
             send_errors={} faults={} lost={}",
            s.frames,
            s.ignored,
            s.malformed,
            s.sync0,
            s.overruns,
            s.brakes,
            s.watchdog_expiries,
            self.response_ns[0] as f64 / 1e3,
            self.response_ns[1] as f64 / 1e3,
            self.response_ns[2] as f64 / 1e3,
            self.timed_frames,
            self.frame_allocations,
            self.sync0_allocations,
            self.send_errors,
            s.faults,
            s.lost,
        )
    }
}

/// Prints the fault events the ring has (module docs); a closed stdout
/// is ignored.
fn print_events(ring: &mut Ring) {
    while let Some(event) = ring.next_fault_event() {
        let _ = writeln!(std::io::stdout(), "{event}");
    }
}

/// Sends `frame` `copies` times; the first send's response time (from
/// `received`, `CLOCK_REALTIME`) into `response`. `false` on a send error.
fn send(
    socket: &RawSocket,
    frame: &[u8],
    copies: u8,
    received: Option<u64>,
    response: &mut Histogram,
) -> bool {
    let mut ok = true;
    for copy in 0..copies {
        match socket.send(frame) {
            Ok(()) if copy == 0 => {
                if let Some(rx) = received {
                    response.record(realtime_ns().saturating_sub(rx));
                }
            }
            Ok(()) => {}
            Err(_) => ok = false,
        }
    }
    ok
}

/// Runs `ring` on `socket` until `stop` is set or `max_duration_ns`
/// passed (module docs). The ring's local clock starts now.
pub fn run(
    ring: &mut Ring,
    socket: &RawSocket,
    stop: &AtomicBool,
    max_duration_ns: Option<u64>,
) -> RunSummary {
    let epoch = monotonic_ns();
    let end = max_duration_ns.map(|d| epoch.saturating_add(d));
    let mut response = Histogram::new();
    let mut buffer = [0u8; 2048];
    let mut late = DelayQueue::new(LATE_REPLIES);
    let mut frame_allocations = 0;
    let mut sync0_allocations = 0;
    let mut send_errors = 0;
    while !stop.load(Ordering::Relaxed) {
        let now = monotonic_ns();
        if end.is_some_and(|e| now >= e) {
            break;
        }
        // Late replies that are due.
        let before = thread_allocations();
        while let Some(reply) = late.pop_due(now.saturating_sub(epoch)) {
            if !send(
                socket,
                reply.frame,
                reply.copies,
                reply.received,
                &mut response,
            ) {
                send_errors += 1;
            }
        }
        frame_allocations += thread_allocations() - before;
        let deadline = epoch.saturating_add(ring.next_deadline());
        if now >= deadline {
            let before = thread_allocations();
            ring.tick(now - epoch);
            sync0_allocations += thread_allocations() - before;
            print_events(ring);
            continue;
        }
        // The earlier of the SYNC0 and the oldest late reply.
        let wake = |late: &DelayQueue| {
            late.next_due()
                .map_or(deadline, |d| deadline.min(epoch.saturating_add(d)))
        };
        // Wake at least every 50 ms to see `stop`.
        if !wait_readable(socket.raw_fd(), wake(&late).min(now + 50_000_000)) {
            continue;
        }
        // Drain what is queued, but never past the next wake-up.
        while monotonic_ns() < wake(&late) {
            let before = thread_allocations();
            let Ok(Some(received)) = socket.receive(&mut buffer) else {
                break;
            };
            if received.outgoing {
                continue;
            }
            let t = monotonic_ns().saturating_sub(epoch);
            if let Some(reply) = ring.exchange(&mut buffer, received.len, t) {
                let rx = socket.last_receive_time();
                match buffer.get(..reply.len) {
                    Some(frame) if reply.delay_ns > 0 => {
                        if !late.push(t.saturating_add(reply.delay_ns), frame, reply.copies, rx) {
                            ring.count_lost();
                        }
                    }
                    Some(frame) => {
                        if !send(socket, frame, reply.copies, rx, &mut response) {
                            send_errors += 1;
                        }
                    }
                    None => send_errors += 1,
                }
            }
            frame_allocations += thread_allocations() - before;
            print_events(ring);
        }
    }
    RunSummary {
        stats: ring.stats(),
        response_ns: response.summary(),
        timed_frames: response.count(),
        frame_allocations,
        sync0_allocations,
        send_errors,
    }
}
