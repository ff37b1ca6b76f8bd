//! Round trip of one feedback frame and its command, over iceoryx2 (the
//! daemon's services, each direction woken by an event) and over a Unix
//! datagram socket pair (a frame-sized datagram each way), in the same run,
//! between two threads of one process.
//!
//! ```text
//! cargo run --release -p pm-daemon --example roundtrip -- 20000
//! ```

use core::time::Duration;
use iceoryx2::prelude::*;
use pm_daemon::clock::{monotonic_ns, wait_readable};
use pm_daemon::frames::{DriveCommand, DriveFeedback, DriveMode, ENABLE_ALL, WIRE_VERSION};
use pm_daemon::services::{DaemonPorts, DrivePorts, create_node, drain, send};
use pm_daemon::stats::Histogram;
use std::os::unix::net::UnixDatagram;

/// Waits for an event on `listener` (with a generous deadline) and
/// consumes its notifications.
#[expect(unsafe_code, reason = "the listener's fd is only polled")]
fn wait(listener: &iceoryx2::port::listener::Listener<ipc::Service>) {
    // SAFETY: the fd lives as long as the listener; it is only polled.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let _ = wait_readable(fd, monotonic_ns() + 1_000_000_000);
    let _ = listener.try_wait_all(|_| {});
}

fn feedback(sequence: u64) -> DriveFeedback {
    DriveFeedback {
        version: WIRE_VERSION,
        reserved: 0,
        sequence,
        timestamp_ns: monotonic_ns(),
        period_ns: 1_000_000,
        command_sequence: 0,
        commands_missed: 0,
        commands_rejected: 0,
        length: [0.7; 4],
        rate: [0.0; 4],
        force: [40.0; 4],
        status: [1; 4],
    }
}

fn iceoryx2_round_trips(n: u64, prefix: &str) -> Histogram {
    let daemon_prefix = prefix.to_owned();
    let daemon = std::thread::spawn(move || {
        let (node, _) = create_node("roundtrip-daemon", None).expect("node");
        let ports = DaemonPorts::open(&node, &daemon_prefix).expect("daemon ports");
        let back = node
            .service_builder(
                &ServiceName::new(&format!("pm/{daemon_prefix}/command")).expect("name"),
            )
            .event()
            .open_or_create()
            .expect("event");
        let notifier = back.notifier_builder().create().expect("notifier");
        for _ in 0..n {
            let frame = loop {
                if let Ok((Some(f), _)) = drain(&ports.feedback) {
                    break f;
                }
                wait(&ports.feedback_listener);
            };
            let command = DriveCommand {
                version: WIRE_VERSION,
                enable: ENABLE_ALL,
                sequence: frame.sequence,
                reply_to: frame.sequence,
                timestamp_ns: monotonic_ns(),
                force: frame.force,
                mode: [DriveMode::Force as u32; 4],
            };
            send(&ports.command, command).expect("send");
            notifier.notify().expect("notify");
        }
    });
    let (node, _) = create_node("roundtrip-drives", None).expect("node");
    let ports = DrivePorts::open(&node, prefix).expect("drive ports");
    let back = node
        .service_builder(&ServiceName::new(&format!("pm/{prefix}/command")).expect("name"))
        .event()
        .open_or_create()
        .expect("event");
    let listener = back.listener_builder().create().expect("listener");
    // Let the daemon thread connect before the clock starts.
    std::thread::sleep(Duration::from_millis(200));
    let mut h = Histogram::new();
    for k in 1..=n {
        let t0 = monotonic_ns();
        send(&ports.feedback, feedback(k)).expect("send");
        ports.feedback_notifier.notify().expect("notify");
        loop {
            if let Ok((Some(c), _)) = drain(&ports.command)
                && c.reply_to == k
            {
                break;
            }
            wait(&listener);
        }
        h.record(monotonic_ns() - t0);
    }
    daemon.join().expect("daemon thread");
    h
}

fn socket_round_trips(n: u64) -> Histogram {
    let (a, b) = UnixDatagram::pair().expect("socket pair");
    let echo = std::thread::spawn(move || {
        let mut buf = [0u8; size_of::<DriveFeedback>()];
        for _ in 0..n {
            b.recv(&mut buf).expect("recv");
            b.send(&[0u8; size_of::<DriveCommand>()]).expect("send");
        }
    });
    let frame = [1u8; size_of::<DriveFeedback>()];
    let mut buf = [0u8; size_of::<DriveCommand>()];
    let mut h = Histogram::new();
    for _ in 0..n {
        let t0 = monotonic_ns();
        a.send(&frame).expect("send");
        a.recv(&mut buf).expect("recv");
        h.record(monotonic_ns() - t0);
    }
    echo.join().expect("echo thread");
    h
}

fn main() {
    set_log_level(LogLevel::Error);
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20_000);
    let prefix = format!("roundtrip-{}", std::process::id());
    let ice = iceoryx2_round_trips(n, &prefix);
    let uds = socket_round_trips(n);
    let us = |ns: u64| ns as f64 / 1000.0;
    for (name, h) in [("iceoryx2", &ice), ("unix socket", &uds)] {
        let [p50, p99, max] = h.summary();
        println!(
            "{name:<12} round trip p50 {:7.1} µs  p99 {:7.1} µs  max {:8.1} µs  (n = {})",
            us(p50),
            us(p99),
            us(max),
            h.count()
        );
    }
    println!(
        "ratio iceoryx2 / unix socket: p50 {:.2}, p99 {:.2} ({} B feedback, {} B command)",
        ice.quantile(0.5) as f64 / uds.quantile(0.5) as f64,
        ice.quantile(0.99) as f64 / uds.quantile(0.99) as f64,
        size_of::<DriveFeedback>(),
        size_of::<DriveCommand>()
    );
}
