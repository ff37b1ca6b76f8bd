//! The gateway's process: the MainDevice on a raw socket, the bring-up,
//! the daemon's drive services and the cyclic loop of [`crate::gateway`]
//! on one thread (`pm-ethercat gateway`), and `pm-ethercat scan`.
//!
//! ## The bus cycle and the feedback's sequence
//! Each cycle wakes at ethercrab's `next_cycle_wait` after the previous
//! exchange's start (aligned to the DC SYNC0 phase). The feedback's
//! `sequence` numbers the SYNC0 whose sampled inputs the exchange read:
//! the DC system time of the exchange (read in every frame) minus the
//! SYNC0 phase (the reference SubDevice's next SYNC0 time, register
//! 0x0990, read once in OP), in whole periods. The exchange is due
//! `sync0_shift` before a SYNC0, so it keeps its number while it is up to
//! that early or late; a period without an exchange is a gap the daemon
//! sees, and a second exchange in one period is not published. (A first
//! version rounded the DC time about the first exchange's phase: when
//! that fell near a period's boundary, the jitter flipped numbers, 73
//! exchanges in 3 s were dropped as a period's second and the daemon's
//! time jittered by a period: worst joint RMS 7.7·10⁻⁴ m.)
//!
//! ## Status
//! Every [`STATUS_EVERY`] cycles and once on exit the gateway publishes
//! `pm/<prefix>/bus/status` (`pm_daemon::frames::BusStatus`, outside the
//! counted part): its counters, the latency and the jitter, the stop, each
//! drive's statusword and error code. The daemon's relay keeps the latest
//! and the recording's metadata carries it (`bus_*` keys).
//!
//! ## Allocation
//! After OP, the cyclic part of each cycle (commands in, outputs, the
//! exchange, the feedback out) is counted with the loop thread's
//! allocation counter (`pm_daemon::alloc_count`). `cyclic_allocations`
//! counts the cycles whose feedback a daemon answered (its command
//! computed from that frame arrived in the next cycle;
//! `commanded_cycles` of them): 0. `allocations` counts every cycle: iceoryx2 allocates when a daemon's
//! ports connect to the gateway's publisher and notifier (the first frames
//! after a daemon starts: about 90) and when they go (1), as it does on
//! the daemon's side during its hand-shake. The console lines of events (a
//! stop, a fault: a few per run) are printed outside the counted part.

use crate::gateway::{BusStop, Gateway, GatewayStats, decode_inputs};
use crate::gateway_config::GatewayConfig;
use crate::master::{
    BringUpError, BusIo, Inputs, OpGroup, al_report, block_on, bring_up, main_device_settings,
    scan_and_check, scan_report,
};
use crate::socket::RawSocket;
use core::sync::atomic::{AtomicBool, Ordering};
use ethercrab::{MainDevice, PduStorage, RetryBehaviour};
use pm_daemon::alloc_count::thread_allocations;
use pm_daemon::clock::{monotonic_ns, sleep_until};
use pm_daemon::frames::DriveCommand;
use pm_daemon::realtime::{RealtimeRequest, apply};
use pm_daemon::services::{BusPorts, DrivePorts, create_node, send};
use std::path::PathBuf;

/// Frames in flight at most.
const FRAMES: usize = 16;
/// The largest EtherCAT frame's payload.
const FRAME_LEN: usize = 1100;
static STORAGE: PduStorage<FRAMES, { PduStorage::element_size(FRAME_LEN) }> = PduStorage::new();

/// What the gateway is asked to do.
#[derive(Debug, Clone, Default)]
pub struct GatewayOptions {
    /// The network interface of the ring.
    pub interface: String,
    /// The daemon's service prefix.
    pub prefix: String,
    /// iceoryx2 domain.
    pub domain: Option<String>,
    /// Stop after this long (ns).
    pub max_duration_ns: Option<u64>,
    /// Write the bus traffic to this pcapng file.
    pub capture: Option<PathBuf>,
    /// The loop thread's real-time settings.
    pub realtime: RealtimeRequest,
}

/// Why the gateway could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GatewayError {
    /// The raw socket.
    #[error("interface {interface}: {source}")]
    Socket {
        /// The interface.
        interface: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The ring is not what the configuration says, or refused a state.
    #[error(transparent)]
    BringUp(#[from] BringUpError),
    /// The daemon's services.
    #[error("services: {0}")]
    Services(#[from] pm_daemon::services::ServiceError),
    /// The capture file.
    #[error("capture: {0}")]
    Capture(std::io::Error),
    /// ethercrab's storage was split already (one MainDevice per process).
    #[error("the PDU storage is in use")]
    Storage,
}

/// What a gateway run did.
#[derive(Debug, Clone)]
pub struct GatewaySummary {
    /// The gateway's counters.
    pub stats: GatewayStats,
    /// The latched stop, if any.
    pub stop: Option<BusStop>,
    /// The frame loop's counters.
    pub io: crate::master::IoCounters,
    /// Frames written to the capture (`None`: no capture).
    pub captured: Option<u64>,
    /// Frames the capture dropped.
    pub capture_dropped: u64,
}

impl GatewaySummary {
    /// The exit line (`gateway: exit …`).
    #[must_use]
    pub fn line(&self) -> String {
        let s = &self.stats;
        let [l50, l99, lmax] = s.latency.summary();
        let [j50, j99, jmax] = s.jitter.summary();
        format!(
            "gateway: exit cycles={} published={} working_counter_short={} same_cycle={} commands={} \
             commands_rejected={} commands_missed={} command_timeouts={} stop={} \
             latency_p50_us={:.1} latency_p99_us={:.1} latency_max_us={:.1} jitter_p50_us={:.1} \
             jitter_p99_us={:.1} jitter_max_us={:.1} frames_sent={} frames_received={} \
             frames_unmatched={} send_errors={} commanded_cycles={} cyclic_allocations={} \
             allocations={} captured={} capture_dropped={}",
            s.cycles,
            s.published,
            s.working_counter_short,
            s.same_cycle,
            s.commands,
            s.commands_rejected,
            s.commands_missed,
            s.command_timeouts,
            self.stop.as_ref().map_or("none".into(), BusStop::label),
            l50 as f64 / 1e3,
            l99 as f64 / 1e3,
            lmax as f64 / 1e3,
            j50 as f64 / 1e3,
            j99 as f64 / 1e3,
            jmax as f64 / 1e3,
            self.io.sent,
            self.io.received,
            self.io.unmatched,
            self.io.send_errors,
            s.commanded_cycles,
            s.cyclic_allocations,
            s.allocations,
            self.captured.map_or("-".into(), |n| n.to_string()),
            self.capture_dropped,
        )
    }
}

fn main_device(
    config: &GatewayConfig,
    interface: &str,
) -> Result<(MainDevice<'static>, BusIo<'static>), GatewayError> {
    let (tx, rx, pdu_loop) = STORAGE.try_split().map_err(|()| GatewayError::Storage)?;
    let socket = RawSocket::open(interface).map_err(|source| GatewayError::Socket {
        interface: interface.into(),
        source,
    })?;
    let (mut timeouts, mut settings) = main_device_settings();
    // A lost frame costs at most two cycles (and a retry) in OP.
    timeouts.pdu = core::time::Duration::from_nanos((2 * config.bus.period_ns()).max(2_000_000));
    settings.retry_behaviour = RetryBehaviour::Count(5);
    Ok((
        MainDevice::new(pdu_loop, timeouts, settings),
        BusIo::new(tx, rx, socket),
    ))
}

/// `pm-ethercat scan`: the report of [`crate::master::scan_report`].
///
/// # Errors
/// The socket or the storage.
pub fn scan(config: &GatewayConfig, interface: &str) -> Result<String, GatewayError> {
    let (md, mut io) = main_device(config, interface)?;
    Ok(block_on(&mut io, scan_report(&md, config)))
}

/// Runs the gateway until `stop` is set or `max_duration_ns` passed;
/// `say` prints a console line (outside the counted cyclic part).
///
/// # Errors
/// [`GatewayError`] if it cannot start.
pub fn run(
    config: &GatewayConfig,
    options: &GatewayOptions,
    stop: &AtomicBool,
    say: &mut dyn FnMut(&str),
) -> Result<GatewaySummary, GatewayError> {
    let (md, mut io) = main_device(config, &options.interface)?;
    if let Some(path) = &options.capture {
        io.capture = Some(
            crate::capture::Capture::start(path, &options.interface)
                .map_err(GatewayError::Capture)?,
        );
    }
    let group = block_on(&mut io, async {
        let group = scan_and_check(&md, config).await?;
        bring_up(&md, group, config).await
    })?;
    let (node, _) = create_node("pm-ethercat-gateway", options.domain.as_deref())?;
    let ports = DrivePorts::open(&node, &options.prefix)?;
    let bus = BusPorts::open(&node, &options.prefix)?;
    for w in apply(&options.realtime) {
        say(&format!("gateway: warning: {w}"));
    }
    let d = &config.drive;
    say(&format!(
        "gateway: ready interface={} prefix={} cycle_hz={} drives=4 state=OP \
         force_step_n={:.4} length_step_nm={:.3} pid={}",
        options.interface,
        options.prefix,
        config.bus.cycle_hz,
        d.force_per_permille(),
        d.length_per_increment() * 1e9,
        std::process::id()
    ));
    let mut gateway = Gateway::new(config.clone());
    let statuses = cycle_loop(
        &md,
        &group,
        &mut io,
        &ports,
        &bus,
        &mut gateway,
        options,
        stop,
        say,
    );
    let _ = send(&bus.status, gateway.status(statuses + 1, &io.counters));
    let capture = io.capture.take();
    let capture_dropped = capture.as_ref().map_or(0, crate::capture::Capture::dropped);
    let captured = capture.map(|c| c.finish().unwrap_or(0));
    Ok(GatewaySummary {
        stop: gateway.stopped(),
        stats: gateway.stats.clone(),
        io: io.counters,
        captured,
        capture_dropped,
    })
}

/// The phase of SYNC0 in the DC system time (ns, `< period`): the
/// reference SubDevice's (the first one's) next SYNC0 time, register
/// 0x0990, modulo the period; 0 if it cannot be read (then the
/// numbering is off by a phase, and the exit line's `same_cycle` shows
/// it).
fn sync0_phase(
    md: &MainDevice<'static>,
    io: &mut BusIo<'static>,
    addresses: &[u16],
    period: u64,
) -> u64 {
    let Some(&reference) = addresses.first() else {
        return 0;
    };
    let next: Result<u64, _> =
        block_on(io, ethercrab::Command::fprd(reference, 0x0990).receive(md));
    next.map_or(0, |t| t % period.max(1))
}

/// Takes the newest valid command; returns whether one was accepted.
fn receive_commands(ports: &DrivePorts, gateway: &mut Gateway) -> bool {
    let mut fresh = false;
    while let Ok(Some(sample)) = ports.command.receive() {
        let c: DriveCommand = *sample;
        fresh |= gateway.receive(&c);
    }
    fresh
}

#[expect(
    clippy::too_many_arguments,
    reason = "the loop's parts, each owned by the caller"
)]
/// The cyclic loop (module docs); returns the statuses it published.
fn cycle_loop(
    md: &MainDevice<'static>,
    group: &OpGroup,
    io: &mut BusIo<'static>,
    ports: &DrivePorts,
    bus: &BusPorts,
    gateway: &mut Gateway,
    options: &GatewayOptions,
    stop: &AtomicBool,
    say: &mut dyn FnMut(&str),
) -> u64 {
    let mut statuses = 0;
    let start = monotonic_ns();
    let end = options.max_duration_ns.map(|d| start.saturating_add(d));
    let period = gateway.period_ns();
    let mut next = monotonic_ns();
    let mut last_send: Option<u64> = None;
    let mut last_feedback: Option<(u64, u64)> = None;
    let mut reported: Option<BusStop> = None;
    let addresses: Vec<u16> = group.iter(md).map(|sd| sd.configured_address()).collect();
    let sync0_phase = sync0_phase(md, io, &addresses, period);
    // The DC system time in whole periods: the feedback's sequence.
    let mut bus_cycle = 0;
    // The previous cycle's allocations and the feedback it published.
    let mut previous_allocated = 0;
    let mut published: Option<u64>;
    while !stop.load(Ordering::Relaxed) && end.is_none_or(|e| monotonic_ns() < e) {
        sleep_until(next);
        let before = thread_allocations();
        let fresh = receive_commands(ports, gateway);
        let outputs = gateway.outputs(fresh);
        for (sd, o) in group.iter(md).zip(&outputs) {
            o.encode(sd.io_raw_mut().outputs());
        }
        // ethercrab's next_cycle_wait counts from the exchange's start.
        let exchange_start = monotonic_ns();
        let response = block_on(io, group.tx_rx_dc(md));
        let sent = io.last_send_ns;
        if let Some(prev) = last_send {
            gateway
                .stats
                .jitter
                .record((sent.saturating_sub(prev) as i64 - period as i64).unsigned_abs());
        }
        last_send = Some(sent);
        if let (Some((sequence, received)), Some(c)) = (last_feedback, gateway.command())
            && c.reply_to == sequence
        {
            gateway.stats.latency.record(sent.saturating_sub(received));
        }
        let (inputs, wkc, all_op, wait) = match &response {
            Ok(r) => {
                // The SYNC0 whose inputs this exchange read (module docs).
                bus_cycle = r.extra.dc_system_time.saturating_sub(sync0_phase) / period;
                (
                    decode_inputs(
                        group
                            .iter(md)
                            .map(|sd| Inputs::decode(sd.io_raw().inputs())),
                    ),
                    r.working_counter,
                    r.all_op(),
                    r.extra.next_cycle_wait.as_nanos() as u64,
                )
            }
            Err(_) => {
                bus_cycle += 1;
                (None, 0, true, period)
            }
        };
        published = last_feedback.map(|(sequence, _)| sequence);
        if let Some(f) = gateway.feedback(inputs, wkc, all_op, bus_cycle, io.last_receive_ns) {
            last_feedback = Some((f.sequence, io.last_receive_ns));
            if send(&ports.feedback, f).is_ok() {
                let _ = ports.feedback_notifier.notify();
            }
        }
        let allocated = thread_allocations() - before;
        gateway.stats.allocations += allocated;
        // A cycle counts once the daemon answered its feedback: the
        // command arrives in the next cycle (module docs).
        let answered = gateway
            .command()
            .is_some_and(|c| Some(c.reply_to) == published);
        if fresh && answered {
            gateway.stats.commanded_cycles += 1;
            gateway.stats.cyclic_allocations += previous_allocated;
        }
        previous_allocated = allocated;
        // Events, outside the counted part.
        if gateway.stopped() != reported {
            reported = gateway.stopped();
            if let Some(s) = reported {
                // A SubDevice out of OP says why in its AL status code
                // (a lost SYNC0 on a real drive: 0x002C, 0x0032).
                let al = if s == BusStop::LeftOp {
                    format!(" al=[{}]", block_on(io, al_report(md, &addresses)))
                } else {
                    String::new()
                };
                say(&format!(
                    "gateway: event=stop reason={s} cycle={}{al}",
                    gateway.stats.cycles
                ));
            }
        }
        if gateway.stats.cycles.is_multiple_of(STATUS_EVERY) {
            statuses += 1;
            let _ = send(&bus.status, gateway.status(statuses, &io.counters));
        }
        next = exchange_start + wait.min(2 * period);
    }
    statuses
}

/// Bus cycles between two statuses (`pm/<prefix>/bus/status`).
pub const STATUS_EVERY: u64 = 100;
