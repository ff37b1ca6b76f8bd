//! Every bus fault of the ring's `[[fault]]` table (docs/ethercat.md,
//! "Scripted bus faults") injected during a run of the whole chain
//! (daemon ⇄ gateway ⇄ veth ⇄ ring, the paper trajectory at 1 kHz), and a
//! daemon that stalls: the documented reaction (docs/gateway.md,
//! "Supervision and stops"), within its time; the daemon's recording
//! readable, every command it sent finite.
//!
//! The faults start 1000 ms after the four drives were first in
//! operation enabled; the daemon's trajectory starts at the first released
//! frame, 20 ms (the brake release) later, so a fault acts at t ≈ 0.98 s
//! of the recording. The runs go one after the other (one test), so that
//! they do not load each other; every failure is collected and reported
//! together. A case that failed in a run where the ring's thread missed a
//! SYNC0 (a stall of the machine, `overruns` on its exit line; see
//! tests/chain.rs) is reported and run again, at most [`ATTEMPTS`] times.

mod common;

use common::{RingProcess, Veth, daemon_binary, field, gateway, privileged};
use core::time::Duration;
use pm_sim::recording::Recording;
use std::process::Command;

/// Where the faults act on the recording's time (s).
const FAULT_T: f64 = 0.98;
/// Runs of a case at most, while it fails in stalled runs.
const ATTEMPTS: usize = 3;

/// What one case expects.
struct Case {
    name: &'static str,
    /// The ring's `[[fault]]` tables.
    faults: &'static str,
    /// The daemon's exit code and its stop reason (empty: any).
    daemon: (i32, &'static str),
    /// The gateway's exit code and its `stop=` field's start.
    gateway: (i32, &'static str),
    /// The latest the daemon's stop may come after [`FAULT_T`] (s), for a
    /// case that stops (not checked for a stall, which is timed by the
    /// wall clock).
    reaction_s: f64,
    /// Stall the daemon (SIGSTOP) this long at 1 s of its run.
    stall_s: f64,
    /// Further checks of the gateway's exit line.
    check: fn(&str, &str) -> Result<(), String>,
}

fn at_least(key: &'static str, n: f64) -> impl Fn(&str) -> Result<(), String> {
    move |exit: &str| match field(exit, key) {
        Some(v) if v >= n => Ok(()),
        v => Err(format!("{key} = {v:?}, expected at least {n}")),
    }
}

fn none(_: &str, _: &str) -> Result<(), String> {
    Ok(())
}

const CASES: &[Case] = &[
    Case {
        name: "lose 3 frames",
        faults: "[[fault]]\nkind = \"lose-frame\"\nstart_ms = 1000\ncount = 3\n",
        daemon: (0, "completed"),
        gateway: (0, "none"),
        reaction_s: 0.0,
        stall_s: 0.0,
        check: |_, ring| at_least("lost", 3.0)(ring),
    },
    Case {
        name: "limb 2 leaves 2 datagrams unanswered",
        faults: "[[fault]]\nkind = \"unanswered\"\nstart_ms = 1000\ncount = 2\nlimb = 2\n",
        daemon: (0, "completed"),
        gateway: (0, "none"),
        reaction_s: 0.0,
        stall_s: 0.0,
        check: |exit, _| match field(exit, "working_counter_short") {
            Some(2.0) => Ok(()),
            v => Err(format!("working_counter_short = {v:?}, expected 2")),
        },
    },
    Case {
        name: "limb 2 leaves 10 datagrams unanswered",
        faults: "[[fault]]\nkind = \"unanswered\"\nstart_ms = 1000\ncount = 10\nlimb = 2\n",
        daemon: (3, "drives-stopped"),
        gateway: (3, "working-counter"),
        reaction_s: 0.02,
        stall_s: 0.0,
        check: none,
    },
    Case {
        name: "3 corrupt replies",
        faults: "[[fault]]\nkind = \"corrupt\"\nstart_ms = 1000\ncount = 3\n",
        daemon: (0, "completed"),
        gateway: (0, "none"),
        reaction_s: 0.0,
        stall_s: 0.0,
        check: |exit, _| at_least("frames_unmatched", 3.0)(exit),
    },
    Case {
        name: "10 duplicated replies (ethercrab's std task would end here)",
        faults: "[[fault]]\nkind = \"duplicate\"\nstart_ms = 1000\ncount = 10\n",
        daemon: (0, "completed"),
        gateway: (0, "none"),
        reaction_s: 0.0,
        stall_s: 0.0,
        check: |exit, _| at_least("frames_unmatched", 10.0)(exit),
    },
    Case {
        name: "drive 3 faults with 0x2310",
        faults: "[[fault]]\nkind = \"drive-fault\"\nstart_ms = 1000\nlimb = 3\ncode = 0x2310\n",
        daemon: (4, "drive-fault"),
        gateway: (3, "drive-fault/limb3/0x2310"),
        reaction_s: 0.01,
        stall_s: 0.0,
        check: none,
    },
    Case {
        name: "drive 4 stops answering",
        faults: "[[fault]]\nkind = \"silent-drive\"\nstart_ms = 1000\nlimb = 4\n",
        daemon: (3, "feedback-timeout"),
        gateway: (3, "working-counter"),
        reaction_s: 0.3,
        stall_s: 0.0,
        check: none,
    },
    Case {
        name: "link down 300 ms",
        faults: "[[fault]]\nkind = \"link-down\"\nstart_ms = 1000\ncount = 300\n",
        daemon: (3, "feedback-timeout"),
        gateway: (3, ""),
        reaction_s: 0.3,
        stall_s: 0.0,
        check: |_, ring| at_least("watchdog_expiries", 4.0)(ring),
    },
    Case {
        name: "a slow responder (300 µs late for 200 ms)",
        faults: "[[fault]]\nkind = \"slow\"\nstart_ms = 1000\ncount = 200\ndelay_us = 300\n",
        daemon: (0, "completed"),
        gateway: (0, "none"),
        reaction_s: 0.0,
        stall_s: 0.0,
        check: none,
    },
    Case {
        name: "the daemon stalls 0.3 s (late commands)",
        faults: "",
        // Resumed, it finds braked drives or stale frames: a safe stop.
        daemon: (3, ""),
        gateway: (0, "none"),
        reaction_s: 0.35,
        stall_s: 0.3,
        check: |exit, _| match field(exit, "command_timeouts") {
            Some(1.0) => Ok(()),
            v => Err(format!("command_timeouts = {v:?}, expected 1")),
        },
    },
];

/// Runs `case`; `Err` lists what did not hold, and whether the ring's
/// thread missed a SYNC0 in that run.
fn run(case: &Case, k: usize) -> Result<String, (Vec<String>, bool)> {
    let dir = tempfile::tempdir().unwrap();
    let ring_config = dir.path().join("ring.toml");
    std::fs::write(&ring_config, case.faults).unwrap();
    let veth = Veth::new();
    let ring = RingProcess::start(&veth, &["--config", ring_config.to_str().unwrap()]);
    let prefix = format!("gwfault{}x{k}", std::process::id());
    let gateway = gateway(&veth, &prefix);
    let daemon_config = dir.path().join("daemon.toml");
    std::fs::write(
        &daemon_config,
        "[drives]\nsource = \"external\"\nhandshake_timeout_s = 60.0\n\
         [controller]\ndrive_delay_periods = 2\n[realtime]\nfifo_priority = 50\n\
         [watchdog]\nfeedback_timeout_periods = 200\n",
    )
    .unwrap();
    let out = dir.path().join("run.mcap");
    let mut daemon = Command::new(daemon_binary())
        .arg("--config")
        .arg(&daemon_config)
        .args(["--prefix", &prefix, "--duration", "2", "--out"])
        .arg(&out)
        .current_dir(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start pm-daemon");
    if case.stall_s > 0.0 {
        // About 1 s into the run (start-up and release take ~0.5 s).
        std::thread::sleep(Duration::from_millis(1500));
        let pid = daemon.id().to_string();
        let _ = Command::new("kill").args(["-STOP", &pid]).status();
        std::thread::sleep(Duration::from_secs_f64(case.stall_s));
        let _ = Command::new("kill").args(["-CONT", &pid]).status();
    }
    let result = daemon_output(&mut daemon);
    let (gateway_code, lines) = gateway.finish(Duration::from_millis(300));
    let ring_exit = ring.stop();
    let exit = lines
        .iter()
        .find(|l| l.starts_with("gateway: exit"))
        .cloned()
        .unwrap_or_default();
    let events: Vec<&String> = lines.iter().filter(|l| l.contains("event=")).collect();
    let (code, output) = result;
    let mut bad = Vec::new();
    let reason = output
        .lines()
        .find(|l| l.starts_with("pm-daemon: final state"))
        .unwrap_or("no final state");
    let reason_ok = case.daemon.1.is_empty() || reason.contains(&format!("({})", case.daemon.1));
    if code != Some(case.daemon.0) || !reason_ok {
        bad.push(format!(
            "daemon: exit {code:?}, {reason}; expected exit {} ({})",
            case.daemon.0, case.daemon.1
        ));
    }
    // The gateway ends on SIGTERM: 0, or 3 after a bus stop.
    let stop = exit
        .split_whitespace()
        .find_map(|w| w.strip_prefix("stop="))
        .unwrap_or("?");
    if gateway_code != Some(case.gateway.0) || !stop.starts_with(case.gateway.1) {
        bad.push(format!(
            "gateway: exit {gateway_code:?}, stop={stop}; expected exit {} (stop={}…)",
            case.gateway.0, case.gateway.1
        ));
    }
    if let Err(e) = (case.check)(&exit, &ring_exit) {
        bad.push(e);
    }
    let mut reaction = String::from("-");
    match Recording::read(&out) {
        Err(e) => bad.push(format!("the recording does not read: {e}")),
        Ok(rec) => {
            if let Some(f) = rec
                .forces
                .iter()
                .find(|f| [f.f1, f.f2, f.f3, f.f4].iter().any(|v| v.is_infinite()))
            {
                bad.push(format!("a non-finite command at t = {}", f.t));
            }
            if case.daemon.0 != 0 && case.stall_s == 0.0 {
                let stop = rec
                    .controller
                    .iter()
                    .find(|c| c.state.starts_with("safe-stop") || c.state.starts_with("fault"));
                match stop {
                    Some(s) if s.t - FAULT_T <= case.reaction_s => {
                        reaction = format!("{:.0} ms", (s.t - FAULT_T) * 1e3);
                    }
                    Some(s) => bad.push(format!(
                        "the daemon stopped at t = {:.3} s, {:.0} ms after the fault (at most {:.0} ms)",
                        s.t,
                        (s.t - FAULT_T) * 1e3,
                        case.reaction_s * 1e3
                    )),
                    None => bad.push("no stop in /controller".into()),
                }
            }
        }
    }
    let summary = format!(
        "{}: daemon {reason}; gateway stop={stop}; reaction {reaction}; events {events:?}\n  {exit}\n  {ring_exit}",
        case.name
    );
    if bad.is_empty() {
        Ok(summary)
    } else {
        bad.push(summary);
        Err((bad, field(&ring_exit, "overruns") != Some(0.0)))
    }
}

fn daemon_output(child: &mut std::process::Child) -> (Option<i32>, String) {
    use std::io::Read;
    let mut out = String::new();
    if let Some(mut s) = child.stdout.take() {
        let _ = s.read_to_string(&mut out);
    }
    if let Some(mut s) = child.stderr.take() {
        let _ = s.read_to_string(&mut out);
    }
    let code = child.wait().ok().and_then(|s| s.code());
    (code, out)
}

#[test]
fn every_bus_fault_gets_its_documented_reaction() {
    if !privileged("every_bus_fault_gets_its_documented_reaction") {
        return;
    }
    let mut failures = Vec::new();
    for (k, case) in CASES.iter().enumerate() {
        for attempt in 1..=ATTEMPTS {
            match run(case, k * ATTEMPTS + attempt) {
                Ok(summary) => {
                    eprintln!("ok: {summary}");
                    break;
                }
                Err((bad, stalled)) if stalled && attempt < ATTEMPTS => {
                    eprintln!("stalled run {attempt}, again: {}", bad.join("\n  "));
                }
                Err((bad, _)) => {
                    eprintln!("FAILED: {}", bad.join("\n  "));
                    failures.push(format!("{}: {}", case.name, bad.join("; ")));
                    break;
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
