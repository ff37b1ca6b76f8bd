//! Faults over real processes and services: a killed emulator, a killed
//! daemon, corrupted feedback frames, a second daemon, a stale service after
//! `kill -9`. Every assertion counts cycles or sequence numbers (the
//! recording's trajectory time is `sequence · T_s`), never wall time.
//!
//! The processes run under SCHED_FIFO where allowed ([`FIFO`]). These runs
//! use 200 Hz: on this VM a process can stall for tens of ms,
//! and at 200 Hz the 16-frame subscriber buffer spans 80 ms, so every
//! injected frame is still checked; the paper trajectory still tracks at
//! that rate.

mod common;

use common::{
    WAIT, daemon, daemon_metadata, dir_with_config, emulator, kill9_pid, unique, wait_gone,
};
use core::time::Duration;
use pm_daemon::frames::{STATUS_BRAKED, WIRE_VERSION};
use pm_daemon::services::{DaemonPorts, MonitorPorts, create_node};
use pm_daemon::state::State;
use pm_sim::recording::Recording;
use std::path::PathBuf;
use std::time::Instant;

const RATE: u32 = 200;
const TS: f64 = 1.0 / RATE as f64;
/// SCHED_FIFO priority for the processes under test, so that other load
/// on the machine cannot starve them (refused without privileges: then a
/// warning, and the tests rely on their loose limits).
const FIFO: &str = "10";

/// A 30 s run at [`RATE`] with drives from `source`, plus `extra` TOML.
fn config(source: &str, extra: &str) -> (tempfile::TempDir, PathBuf) {
    dir_with_config(&format!(
        "[run]\nrate_hz = {RATE}\nduration_s = 30.0\n[realtime]\nfifo_priority = {FIFO}\n\
         [drives]\nsource = \"{source}\"\n{extra}"
    ))
}

#[test]
fn killed_emulator_brings_the_daemon_to_safe_stop_within_3_periods() {
    let (dir, cfg) = config(
        "external",
        "[watchdog]\nfeedback_timeout_periods = 3\nmax_frame_age_periods = 1000\n",
    );
    let names = unique("kill-emu");
    let out = dir.path().join("run.mcap");
    let mut emu = emulator(&names, dir.path(), RATE, FIFO, &[]);
    let mut d = daemon(&cfg, &names, &out, &[]);
    d.wait_line("state: running");
    emu.kill9();
    assert_eq!(d.exit_code(), 3, "{}", d.output());
    assert!(
        d.output().contains("reason: feedback-timeout"),
        "{}",
        d.output()
    );

    let rec = Recording::read(&out).expect("finished recording");
    let stop = rec
        .controller
        .iter()
        .find(|c| c.state.starts_with("safe-stop"))
        .expect("a safe-stop record");
    assert!(stop.state.contains("feedback-timeout"), "{}", stop.state);
    let last_feedback = rec
        .joints
        .iter()
        .filter(|j| j.t < stop.t - 1e-9)
        .map(|j| j.t)
        .fold(f64::NEG_INFINITY, f64::max);
    let periods = ((stop.t - last_feedback) / TS).round();
    assert!(
        (1.0..=3.0).contains(&periods),
        "safe stop {periods} periods after the last feedback"
    );
    let meta = daemon_metadata(&rec);
    assert_eq!(meta["reason"], "feedback-timeout");
}

#[test]
fn killed_daemon_makes_the_emulator_brake_within_its_timeout() {
    let (dir, cfg) = config("external", "");
    let names = unique("kill-daemon");
    let out = dir.path().join("run.mcap");
    // A short timeout: held, the last force moves the platform, and it must
    // stay in stroke for the restart below.
    let mut emu = emulator(
        &names,
        dir.path(),
        RATE,
        FIFO,
        &["--command-timeout-s", "0.02"],
    );
    let mut d = daemon(&cfg, &names, &out, &[]);
    d.wait_line("state: running");
    emu.wait_line("event=release");
    // Let the platform move well away from X_d(0) (α̇_d(0) ≈ 1 rad/s), so
    // that the restarted daemon's start-pose check below must fault.
    std::thread::sleep(Duration::from_millis(300));
    d.kill9();
    let line = emu.wait_line("event=brake");
    assert!(line.contains("reason=command-timeout"), "{line}");
    assert!(
        line.contains("silent_periods=5"),
        "brakes on the first tick past 4 silent periods: {line}"
    );

    // The frames after the brake: braked, at rest, lengths frozen. The
    // drives' feedback is point to point and nobody relays it now: read it
    // as the next daemon's loop would (the node's creation removed the dead
    // daemon's ports, freeing the one subscriber slot), then leave.
    let (node, _) = create_node("test-monitor", Some(&names.domain)).unwrap();
    let stand_in = DaemonPorts::open(&node, &names.prefix).unwrap();
    let until = Instant::now() + WAIT;
    let mut frames = Vec::new();
    while frames.len() < 5 {
        assert!(Instant::now() < until, "no feedback frames");
        while let Some(s) = stand_in.feedback.receive().unwrap() {
            frames.push(*s);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(stand_in);
    for f in &frames {
        assert!(f.status.iter().all(|s| s & STATUS_BRAKED != 0), "{f:?}");
        assert_eq!(f.rate, [0.0; 4]);
        assert_eq!(f.length, frames[0].length);
    }
    // A restarted daemon's commands are newer than the dead one's, so the
    // drives take them and the hand-shake completes; the platform is braked
    // mid-trajectory, away from X_d(0), so the start-pose check of the
    // first Running cycle faults (a check that only runs after the
    // hand-shake).
    let out2 = dir.path().join("restart.mcap");
    let mut restarted = daemon(&cfg, &names, &out2, &[]);
    assert_eq!(restarted.exit_code(), 4, "{}", restarted.output());
    assert!(
        restarted.output().contains("reason: start-pose"),
        "{}",
        restarted.output()
    );
    assert!(emu.term());
    assert_eq!(emu.exit_code(), 0, "{}", emu.output());
    assert!(emu.output().contains("emulator: exit"));
    drop(node);
}

/// Runs 2 s with `count` frames of `kind` injected after 100 frames.
fn injected(
    kind: &str,
    count: u64,
    name: &str,
) -> (i32, std::collections::BTreeMap<String, String>, String) {
    let (dir, cfg) = config(
        "external",
        "[watchdog]\nmax_consecutive_rejected = 3\nmax_frame_age_periods = 1000\n",
    );
    let names = unique(name);
    let out = dir.path().join("run.mcap");
    let count = count.to_string();
    let _emu = emulator(
        &names,
        dir.path(),
        RATE,
        FIFO,
        &[
            "--inject",
            kind,
            "--inject-start",
            "100",
            "--inject-count",
            &count,
        ],
    );
    let mut d = daemon(&cfg, &names, &out, &["--duration", "2"]);
    let code = d.exit_code();
    let rec = Recording::read(&out).expect("finished recording");
    (code, daemon_metadata(&rec), d.output())
}

#[test]
fn nan_frames_below_the_threshold_are_rejected_and_counted() {
    let (code, meta, out) = injected("nan", 2, "nan");
    assert_eq!(code, 0, "{out}");
    assert_eq!(meta["rejected_not-finite"], "2", "{meta:?}");
    assert!(out.contains("field `rate` is not finite"), "{out}");
}

#[test]
fn repeated_sequence_frames_are_rejected_and_counted() {
    let (code, meta, out) = injected("repeat", 2, "repeat");
    assert_eq!(code, 0, "{out}");
    assert_eq!(meta["rejected_sequence"], "2", "{meta:?}");
    assert!(out.contains("repeats the previous frame"), "{out}");
}

#[test]
fn old_sequence_and_wrong_version_frames_are_rejected_and_counted() {
    let (code, meta, out) = injected("old", 2, "old");
    assert_eq!(code, 0, "{out}");
    assert_eq!(meta["rejected_sequence"], "2", "{meta:?}");
    let (code, meta, out) = injected("version", 1, "version");
    assert_eq!(code, 0, "{out}");
    assert_eq!(meta["rejected_version"], "1", "{meta:?}");
}

#[test]
fn out_of_stroke_frames_beyond_the_threshold_bring_safe_stop() {
    let (code, meta, out) = injected("stroke", 2, "stroke-few");
    assert_eq!(code, 0, "{out}");
    assert_eq!(meta["rejected_out-of-stroke"], "2", "{meta:?}");
    let (code, meta, out) = injected("stroke", 20, "stroke-many");
    assert_eq!(code, 3, "{out}");
    assert_eq!(meta["reason"], "rejected-frames", "{meta:?}");
    let rejected: u64 = meta["rejected_out-of-stroke"].parse().unwrap();
    assert!(rejected >= 3, "{meta:?}");
}

#[test]
fn a_second_daemon_with_the_same_prefix_refuses_to_start() {
    let (dir, cfg) = config("emulator", "");
    let names = unique("second");
    let out = dir.path().join("first.mcap");
    let mut first = daemon(&cfg, &names, &out, &[]);
    first.wait_line("state: running");

    // The running daemon's status service (history 1) reports Running.
    let (node, _) = create_node("test-monitor", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let until = Instant::now() + WAIT;
    let status = loop {
        if let Some(s) = monitor.status.receive().unwrap()
            && s.state == State::Running as u32
        {
            break *s;
        }
        assert!(Instant::now() < until, "no Running status");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(status.version, WIRE_VERSION);
    assert!(status.cycles > 0 && status.latency_ns[2] > 0, "{status:?}");
    drop(monitor);
    drop(node);

    let out2 = dir.path().join("second.mcap");
    let mut second = daemon(&cfg, &names, &out2, &["--drives", "external"]);
    assert_eq!(second.exit_code(), 5, "{}", second.output());
    assert!(
        second.output().contains("already commands the drives"),
        "{}",
        second.output()
    );
    // The first one is unaffected, and SIGTERM finishes its recording.
    assert!(first.term());
    assert_eq!(first.exit_code(), 0, "{}", first.output());
    assert!(
        first.output().contains("reason: signal"),
        "{}",
        first.output()
    );
    let rec = Recording::read(&out).expect("a finished recording after SIGTERM");
    assert_eq!(daemon_metadata(&rec)["reason"], "signal");
}

#[test]
fn stale_services_of_killed_processes_are_cleaned_up_at_the_next_start() {
    let (dir, cfg) = config("emulator", "");
    let names = unique("stale");
    let out = dir.path().join("killed.mcap");
    let mut first = daemon(&cfg, &names, &out, &[]);
    let started = first.wait_line("drive emulator started, pid");
    let emulator_pid: u32 = started.rsplit(' ').next().unwrap().parse().unwrap();
    first.wait_line("state: running");
    // Long enough for the recorder to write out a chunk (1 s of log time).
    std::thread::sleep(Duration::from_millis(2500));
    // Both die at once (a crash): nobody removes their iceoryx2 resources,
    // and the dead daemon still holds the command service's one publisher.
    kill9_pid(emulator_pid);
    first.kill9();
    wait_gone(emulator_pid);

    let salvaged = Recording::salvage(&out).expect("an MCAP file");
    assert!(
        salvaged.damage.is_some(),
        "a killed writer leaves no footer"
    );
    assert!(
        !salvaged.recording.joints.is_empty(),
        "complete chunks read back"
    );
    // The figure of docs/robustness.md (`-- --nocapture`).
    let r = &salvaged.recording;
    let last_t = r.joints.last().map_or(0.0, |j| j.t);
    println!(
        "sigkill-salvage: {} messages survive ({} /joints, last t = {last_t:.3} s; killed 2.5 s wall after Running)",
        r.task.len()
            + r.joints.len()
            + r.forces.len()
            + r.controller.len()
            + r.loop_stats.len()
            + r.tf.len(),
        r.joints.len(),
    );

    let out2 = dir.path().join("next.mcap");
    let mut next = daemon(&cfg, &names, &out2, &["--duration", "0.5"]);
    assert_eq!(next.exit_code(), 0, "{}", next.output());
    assert!(
        next.output()
            .contains("removed the stale resources of 3 dead iceoryx2 node(s)"),
        "{}",
        next.output()
    );
}

/// Drives on another cycle (an emulator at 100 Hz for a daemon at 200 Hz)
/// are refused before anything is enabled: exit 5, both periods named.
#[test]
fn drives_on_another_period_are_refused_naming_both() {
    let (dir, cfg) = config("external", "");
    let names = unique("period");
    let out = dir.path().join("run.mcap");
    let _emu = emulator(&names, dir.path(), RATE / 2, FIFO, &[]);
    let mut d = daemon(&cfg, &names, &out, &[]);
    assert_eq!(d.exit_code(), 5, "{}", d.output());
    let output = d.output();
    assert!(
        output.contains("the drives' period is 10000000 ns, the daemon's 5000000 ns"),
        "{output}"
    );
    assert!(!output.contains("state: running"), "{output}");
}
