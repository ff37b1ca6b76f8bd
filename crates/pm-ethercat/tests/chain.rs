//! The whole chain on one machine: `pm-daemon --drives external` ⇄
//! iceoryx2 ⇄ `pm-ethercat gateway` ⇄ veth (a namespace) ⇄ `pm-ethercat
//! ring`, the paper trajectory at 1 kHz on the realistic plant, against
//! the same daemon on its drive emulator.
//!
//! The chain's delay from a measurement to the torque it causes is two
//! periods: the drives sample at SYNC0, the next exchange reads it, the
//! daemon answers within that cycle, the exchange after carries the
//! command, the drives latch it at its SYNC0 (the gateway's feedback to
//! command latency, about one cycle, is asserted below). So the daemon's
//! controller runs with `drive_delay_periods = 2` here, and 1 (the
//! realistic preset's) on the emulator.
//!
//! A run that stalled is reported and run again, at most [`ATTEMPTS`]
//! times; the test fails if no run was clean, and the first clean run
//! must meet the bar. Stalled: the daemon never saw more than
//! [`MAX_SKIPPED`] feedback periods, or the ring's thread missed a SYNC0
//! (`overruns` on its exit line). On the 2-core development VM the
//! hypervisor stalls every process for up to 10 ms at times (the
//! gateway's jitter maximum); the ring's plant, unlike the emulator's,
//! goes on in real time through such a stall with the torque last
//! latched, and one stall costs up to 10× the run's error (docs/gateway.md,
//! "Figures"); a run without an overrun has been within 1.1× of the
//! emulator in every one seen.

mod common;

use common::{RingProcess, Veth, daemon_binary, field, gateway, privileged};
use core::time::Duration;
use std::process::Command;

/// Trajectory length (s): the RMS is over [1, T].
const DURATION: &str = "2";
/// Feedback periods a clean run may miss.
const MAX_SKIPPED: u64 = 10;
/// Runs of the chain at most.
const ATTEMPTS: usize = 12;

/// What a daemon run printed that the test checks.
#[derive(Debug)]
struct DaemonRun {
    code: Option<i32>,
    worst_rms: f64,
    skipped: u64,
    allocations: u64,
    output: String,
    /// The recording's `daemon` metadata.
    meta: std::collections::BTreeMap<String, String>,
}

fn number_after(text: &str, key: &str) -> Option<u64> {
    let rest = &text[text.find(key)? + key.len()..];
    rest.split(|c: char| !c.is_ascii_digit())
        .find(|s| !s.is_empty())?
        .parse()
        .ok()
}

fn daemon_run(config: &str, prefix: &str) -> DaemonRun {
    let dir = std::env::temp_dir().join(format!("pm-chain-{prefix}"));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("daemon.toml");
    std::fs::write(&path, config).unwrap();
    let out = Command::new(daemon_binary())
        .arg("--config")
        .arg(&path)
        .args([
            "--prefix",
            prefix,
            "--duration",
            DURATION,
            "--out",
            "run.mcap",
        ])
        .current_dir(&dir)
        .output()
        .expect("run pm-daemon");
    let meta = pm_sim::recording::Recording::read(dir.join("run.mcap"))
        .ok()
        .and_then(|r| r.metadata.into_iter().find(|m| m.name == "daemon"))
        .map(|m| m.entries)
        .unwrap_or_default();
    let _ = std::fs::remove_dir_all(&dir);
    let output =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    let worst_rms = output
        .lines()
        .find(|l| l.starts_with("joint RMS [1,T] (m)"))
        .map_or(f64::NAN, |l| {
            l.split_whitespace()
                .filter_map(|v| v.parse::<f64>().ok())
                .fold(0.0, f64::max)
        });
    DaemonRun {
        code: out.status.code(),
        worst_rms,
        skipped: number_after(&output, "skipped feedback frames ").unwrap_or(u64::MAX),
        allocations: number_after(&output, "allocations in the loop thread: ").unwrap_or(u64::MAX),
        output,
        meta,
    }
}

/// The daemon's configuration: `drives` appended to `[drives]`, then
/// `rest`.
fn config(drives: &str, rest: &str) -> String {
    format!(
        "[drives]\npreset = \"realistic\"\nhandshake_timeout_s = 60.0\n{drives}\
         [realtime]\nfifo_priority = 50\n{rest}"
    )
}

#[test]
fn the_daemon_runs_the_paper_trajectory_over_the_gateway_within_twice_the_emulators_error() {
    if !privileged("the_daemon_runs_the_paper_trajectory_over_the_gateway") {
        return;
    }
    let tag = std::process::id();
    // The emulator's figure (the same preset, its own one-period delay).
    let emulator = (0..ATTEMPTS)
        .map(|k| daemon_run(&config("", ""), &format!("chainemu{tag}{k}")))
        .inspect(|r| {
            eprintln!(
                "emulator run: worst RMS {:.3e} m, skipped {}",
                r.worst_rms, r.skipped
            )
        })
        .find(|r| r.skipped <= MAX_SKIPPED)
        .expect("no clean emulator run");
    assert_eq!(emulator.code, Some(0), "{}", emulator.output);
    let mut attempts = Vec::new();
    for k in 0..ATTEMPTS {
        let veth = Veth::new();
        let ring = RingProcess::start(&veth, &["--preset", "realistic"]);
        let prefix = format!("chain{tag}{k}");
        let gateway = gateway(&veth, &prefix);
        let chain = daemon_run(
            &config(
                "source = \"external\"\n",
                "[controller]\ndrive_delay_periods = 2\n",
            ),
            &prefix,
        );
        let (gateway_code, lines) = gateway.finish(Duration::ZERO);
        let ring_exit = ring.stop();
        let exit = lines
            .iter()
            .find(|l| l.starts_with("gateway: exit"))
            .cloned()
            .unwrap_or_default();
        eprintln!(
            "chain run {k}: worst RMS {:.3e} m (emulator {:.3e} m, ratio {:.2}), skipped {}\n{exit}\n{ring_exit}",
            chain.worst_rms,
            emulator.worst_rms,
            chain.worst_rms / emulator.worst_rms,
            chain.skipped
        );
        let clean = chain.skipped <= MAX_SKIPPED && field(&ring_exit, "overruns") == Some(0.0);
        attempts.push((chain, exit, gateway_code, clean));
        if clean {
            break;
        }
    }
    let (chain, exit, gateway_code, _) = attempts
        .into_iter()
        .find(|(_, _, _, clean)| *clean)
        .expect("no clean run of the chain in the attempts above");
    assert_eq!(chain.code, Some(0), "{}", chain.output);
    assert!(
        chain.output.contains("reason: completed"),
        "{}",
        chain.output
    );
    assert_eq!(chain.allocations, 0, "{}", chain.output);
    assert_eq!(
        gateway_code,
        Some(0),
        "SIGTERM ends the gateway cleanly: {exit}"
    );
    assert_eq!(field(&exit, "cyclic_allocations"), Some(0.0), "{exit}");
    assert!(
        field(&exit, "commanded_cycles").is_some_and(|n| n >= 2000.0),
        "{exit}"
    );
    assert_eq!(field(&exit, "commands_rejected"), Some(0.0), "{exit}");
    assert_eq!(field(&exit, "working_counter_short"), Some(0.0), "{exit}");
    // The feedback's numbering follows SYNC0 (crate::gateway_run).
    assert!(
        field(&exit, "same_cycle").is_some_and(|n| n <= MAX_SKIPPED as f64),
        "{exit}"
    );
    // Feedback on the bus to its command on the bus: one cycle.
    let p50 = field(&exit, "latency_p50_us").unwrap_or(f64::NAN);
    assert!(
        (500.0..=1000.0).contains(&p50),
        "latency p50 {p50} µs: {exit}"
    );
    // The gateway's bus status, in the daemon's recording.
    let bus = |key: &str| {
        chain
            .meta
            .get(key)
            .unwrap_or_else(|| panic!("no {key} in the metadata: {:?}", chain.meta))
            .clone()
    };
    let latency: Vec<f64> = bus("bus_latency_ns_p50_p99_max")
        .split(' ')
        .filter_map(|v| v.parse().ok())
        .collect();
    assert!(
        latency.len() == 3 && (500e3..=1000e3).contains(&latency[0]),
        "{latency:?}"
    );
    assert_eq!(bus("bus_cyclic_allocations"), "0");
    assert_eq!(bus("bus_stop"), "0 0 0x0000");
    assert!(bus("bus_cycles").parse::<u64>().is_ok_and(|c| c >= 2000));
    assert!(
        !emulator.meta.contains_key("bus_cycles"),
        "no gateway, no bus status"
    );
    let ratio = chain.worst_rms / emulator.worst_rms;
    assert!(
        ratio <= 2.0,
        "worst joint RMS [1, {DURATION}] s: chain {:.3e} m, emulator {:.3e} m (×{ratio:.2})",
        chain.worst_rms,
        emulator.worst_rms
    );
}
