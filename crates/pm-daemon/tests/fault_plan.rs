//! The emulator's fault plan over real processes (issue 12): each fault of
//! the drives' bus and sensors, what the daemon must do about it, how fast
//! (counted in periods from the recording, never wall time), and that the
//! recording shows both the fault and the reaction.
//!
//! | fault | reaction |
//! |---|---|
//! | drop 5 frames | ignored: a gap of 5 in `/joints`, run completes |
//! | stop publishing | SafeStop `feedback-timeout` after exactly the timeout |
//! | delay 2 periods (10 frames) | accepted, each an overrun (latency ≥ 2 T) |
//! | delay 60 periods, age limit 40 | rejected `stale`, SafeStop `rejected-frames` |
//! | duplicate 10 frames | 10 rejected `sequence`, run completes |
//! | reorder 10 frames | 5 rejected `sequence`, run completes |
//! | corrupt (NaN) 2 frames | 2 rejected `not-finite`, run completes |
//! | freeze limb 2 | Fault `controller-fault` (inconsistent lengths) |
//! | stick the force sensor | SafeStop `stuck-sensor` after its 20 periods |
//! | jump encoder 3 by 2 mm | Fault `controller-fault` on that frame |
//!
//! Every run sets `stuck_force_periods = 20`, so each run without a stuck
//! sensor is also the detector's negative control. 200 Hz, as in
//! `faults.rs` (the VM stalls).

mod common;

use common::{
    Proc, daemon, daemon_metadata, dir_with_config, emulator_with_faults, running_time, unique,
};
use pm_sim::recording::Recording;
use std::collections::BTreeMap;

const RATE: u32 = 200;
const TS: f64 = 1.0 / RATE as f64;
const FIFO: &str = "10";
/// The first faulty frame, counted from the release.
const START: u64 = 100;

struct Run {
    code: i32,
    rec: Recording,
    meta: BTreeMap<String, String>,
    out: String,
    /// Trajectory time of the fault's first frame (s).
    t_fault: f64,
}

/// The `seq=` number of a line.
fn seq(line: &str) -> u64 {
    let s = line.split("seq=").nth(1).unwrap();
    s.split_whitespace().next().unwrap().parse().unwrap()
}

/// Runs a 2 s trajectory against drives with the one `fault`
/// (`[[fault]]` fields) from frame [`START`], with `watchdog` settings.
fn run(name: &str, fault: &str, watchdog: &str) -> Run {
    let (dir, cfg) = dir_with_config(&format!(
        "[run]\nrate_hz = {RATE}\nduration_s = 2.0\n[realtime]\nfifo_priority = {FIFO}\n\
         [drives]\nsource = \"external\"\n\
         [watchdog]\nstuck_force_periods = 20\n{watchdog}\n"
    ));
    let names = unique(name);
    let out = dir.path().join("run.mcap");
    let emu = emulator_with_faults(
        &names,
        dir.path(),
        RATE,
        FIFO,
        &format!("[[fault]]\nstart = {START}\n{fault}\n"),
    );
    let mut d = daemon(&cfg, &names, &out, &[]);
    let code = d.exit_code();
    let output = d.output();
    let running = d.wait_line("state: running");
    let start: u64 = running
        .split("feedback sequence ")
        .nth(1)
        .unwrap()
        .trim_end_matches(')')
        .split(')')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let fault = seq(&emu.wait_line("event=fault"));
    let release = seq(&emu.wait_line("event=release"));
    assert_eq!(fault, release + 1 + START, "{}", emu.output());
    let rec = Recording::read(&out).expect("a finished recording");
    let meta = daemon_metadata(&rec);
    drop(emu);
    let r = Run {
        code,
        rec,
        meta,
        out: output,
        t_fault: running_time(&running) + (fault - start) as f64 * TS,
    };
    // The fault table of docs/robustness.md (`-- --nocapture`).
    let to_stop = r
        .rec
        .controller
        .iter()
        .any(|c| c.state.starts_with("safe-stop") || c.state.starts_with("fault"))
        .then(|| r.periods_to_stop());
    println!(
        "fault-table: {name} exit={} reason={} periods_to_stop={to_stop:?} rejected={:?} \
         skipped={} overruns={}",
        r.code,
        r.meta["reason"],
        [
            "version",
            "not-finite",
            "out-of-stroke",
            "sequence",
            "stale"
        ]
        .map(|k| r.count(&format!("rejected_{k}"))),
        r.meta["skipped_frames"],
        r.meta["overruns"],
    );
    r
}

impl Run {
    /// The trajectory time and state of the first stopped record.
    fn stop(&self) -> (f64, String) {
        let c = self
            .rec
            .controller
            .iter()
            .find(|c| c.state.starts_with("safe-stop") || c.state.starts_with("fault"))
            .expect("a stop record");
        (c.t, c.state.clone())
    }

    /// Periods from the fault's first frame to the stop.
    fn periods_to_stop(&self) -> f64 {
        ((self.stop().0 - self.t_fault) / TS).round()
    }

    fn count(&self, key: &str) -> u64 {
        self.meta[key].parse().unwrap()
    }

    /// Times of the recorded feedback frames.
    fn joint_times(&self) -> Vec<f64> {
        self.rec.joints.iter().map(|j| j.t).collect()
    }
}

fn near(a: f64, b: f64) -> bool {
    (a - b).abs() < TS / 4.0
}

#[test]
fn dropped_frames_are_ignored_and_show_as_a_gap() {
    let r = run("drop", "kind = \"drop\"\ncount = 5", "");
    assert_eq!(r.code, 0, "{}", r.out);
    let times = r.joint_times();
    for k in 0..5 {
        let t = r.t_fault + k as f64 * TS;
        assert!(!times.iter().any(|&s| near(s, t)), "frame at {t} recorded");
    }
    assert!(times.iter().any(|&s| near(s, r.t_fault - TS)));
    assert!(times.iter().any(|&s| near(s, r.t_fault + 5.0 * TS)));
    assert!(r.count("skipped_frames") >= 5, "{:?}", r.meta);
}

#[test]
fn a_bus_that_stops_publishing_brings_safe_stop_after_the_timeout() {
    let r = run(
        "stop-pub",
        "kind = \"stop-publishing\"",
        // Not tighter: the loaded VM stalls a process for up to ~150 ms.
        "feedback_timeout_periods = 60",
    );
    assert_eq!(r.code, 3, "{}", r.out);
    let (t, state) = r.stop();
    assert!(state.contains("feedback-timeout"), "{state}");
    // The watchdog counts its own deadlines: the stop is exactly the
    // timeout after the last frame, which is the one before the fault.
    // The last frame before the fault; after the stop the drives brake,
    // and braked drives publish again.
    let last = r
        .joint_times()
        .into_iter()
        .filter(|&s| s < r.t_fault + TS / 2.0)
        .fold(f64::MIN, f64::max);
    assert!(near(last, r.t_fault - TS), "{last} vs {}", r.t_fault);
    assert_eq!(((t - last) / TS).round(), 60.0);
}

#[test]
fn delayed_frames_within_the_age_limit_are_used_and_counted_as_overruns() {
    let r = run(
        "delay-ok",
        "kind = \"delay\"\nperiods = 2\ncount = 10",
        // Generous: only the 2-period delay is meant to show, not VM stalls.
        "max_frame_age_periods = 100",
    );
    assert_eq!(r.code, 0, "{}", r.out);
    let period_ns = (TS * 1e9) as u64;
    let late: Vec<_> = r
        .rec
        .loop_stats
        .iter()
        // Cycles with a frame (a watchdog wake-up has no latency).
        .filter(|l| l.latency_ns > 0)
        .filter(|l| l.t > r.t_fault - TS / 4.0 && l.t < r.t_fault + 8.5 * TS)
        .collect();
    assert!(late.len() >= 8, "{late:?}");
    // A cycle the VM stalled (its own period off by half a period) is
    // late for reasons of its own; the others show the 2-period delay.
    let steady: Vec<_> = late
        .iter()
        .filter(|l| l.jitter_ns.unsigned_abs() < period_ns / 2)
        .collect();
    assert!(steady.len() >= 5, "{late:?}");
    // Delayed by 2 periods, less the emulator's own tick jitter (0.66 ms
    // seen): more than 1.5 periods, where an on-time frame has less than 1.
    for l in &steady {
        assert!(l.latency_ns >= 2 * period_ns - period_ns / 2, "{l:?}");
    }
    assert!(r.count("overruns") >= 9, "{:?}", r.meta);
}

#[test]
fn frames_delayed_beyond_the_age_limit_are_rejected_and_bring_safe_stop() {
    let r = run(
        "delay-stale",
        "kind = \"delay\"\nperiods = 60\ncount = 10",
        // Not tighter: a loaded VM stalls the daemon's start-up by more
        // than 3 periods, and stale frames of the hand-shake stop it too.
        "max_frame_age_periods = 40",
    );
    assert_eq!(r.code, 3, "{}", r.out);
    assert_eq!(r.meta["reason"], "rejected-frames");
    assert!(r.count("rejected_stale") >= 3, "{:?}", r.meta);
    assert!(r.out.contains("ns old, the limit is"), "{}", r.out);
}

#[test]
fn duplicated_frames_are_rejected_one_each() {
    let r = run("dup", "kind = \"duplicate\"\ncount = 10", "");
    assert_eq!(r.code, 0, "{}", r.out);
    assert_eq!(r.count("rejected_sequence"), 10, "{:?}", r.meta);
}

#[test]
fn reordered_frames_are_rejected_one_per_swapped_pair() {
    let r = run("reorder", "kind = \"reorder\"\ncount = 10", "");
    assert_eq!(r.code, 0, "{}", r.out);
    assert_eq!(r.count("rejected_sequence"), 5, "{:?}", r.meta);
    assert!(
        r.out.contains("is older than the previous frame"),
        "{}",
        r.out
    );
}

#[test]
fn corrupted_frames_from_the_plan_are_rejected_and_counted() {
    let r = run(
        "corrupt",
        "kind = \"corrupt\"\ncorruption = \"nan\"\ncount = 2",
        "",
    );
    assert_eq!(r.code, 0, "{}", r.out);
    assert_eq!(r.count("rejected_not-finite"), 2, "{:?}", r.meta);
}

#[test]
fn a_frozen_drive_is_a_fault_within_two_periods() {
    let r = run("freeze", "kind = \"freeze-drive\"\nlimb = 2", "");
    assert_eq!(r.code, 4, "{}", r.out);
    let (_, state) = r.stop();
    assert!(state.contains("controller-fault"), "{state}");
    assert!(r.out.contains("inconsistent"), "{}", r.out);
    let periods = r.periods_to_stop();
    assert!((0.0..=2.0).contains(&periods), "{periods} periods");
}

#[test]
fn a_stuck_force_sensor_brings_safe_stop_after_its_periods() {
    let r = run("stick", "kind = \"stick-force\"", "");
    assert_eq!(r.code, 3, "{}", r.out);
    let (_, state) = r.stop();
    assert!(state.contains("stuck-sensor"), "{state}");
    // The first stuck frame still carries the true value; the stop comes
    // 20 periods later (later only if that frame was skipped under load).
    let periods = r.periods_to_stop();
    assert!((20.0..=23.0).contains(&periods), "{periods} periods");
    // The recording shows the sensor flat from the fault on.
    let flat: Vec<f64> = r
        .rec
        .forces
        .iter()
        .filter(|f| f.t > r.t_fault - TS / 4.0 && f.t < r.t_fault + 19.5 * TS)
        .map(|f| f.f4_meas)
        // (A watchdog wake-up records no measurement: NaN.)
        .filter(|v| !v.is_nan())
        .collect();
    assert!(flat.len() >= 15, "{flat:?}");
    assert!(flat.iter().all(|v| v.to_bits() == flat[0].to_bits()));
}

#[test]
fn a_jumped_encoder_is_a_fault_on_its_first_frame() {
    let r = run(
        "jump",
        "kind = \"jump-encoder\"\nlimb = 3\njump_m = 0.002",
        "",
    );
    assert_eq!(r.code, 4, "{}", r.out);
    let (_, state) = r.stop();
    assert!(state.contains("controller-fault"), "{state}");
    assert_eq!(r.periods_to_stop(), 0.0);
    let jumped = r
        .rec
        .joints
        .iter()
        .find(|j| near(j.t, r.t_fault))
        .expect("the jumped frame is recorded");
    let at = |t: f64| r.rec.joints.iter().find(|j| near(j.t, t)).unwrap().d3;
    // Against the quadratic extrapolation of the three frames before it
    // (the lead-in accelerates there).
    let expected =
        3.0 * at(r.t_fault - TS) - 3.0 * at(r.t_fault - 2.0 * TS) + at(r.t_fault - 3.0 * TS);
    let step = jumped.d3 - expected;
    assert!((step - 0.002).abs() < 1e-5, "limb 3 stepped {step} m");
}

#[test]
fn a_bad_fault_plan_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.toml");
    std::fs::write(&plan, "[[fault]]\nkind = \"jump-encoder\"\nlimb = 7\n").unwrap();
    let mut p = Proc::spawn(
        &["emulator", "--fault-plan", plan.to_str().unwrap()],
        dir.path(),
    );
    assert_eq!(p.exit_code(), 2, "{}", p.output());
    assert!(p.output().contains("limb must be 1–4"), "{}", p.output());
    std::fs::write(&plan, "[[fault]]\nkind = \"melt\"\n").unwrap();
    let mut p = Proc::spawn(
        &["emulator", "--fault-plan", plan.to_str().unwrap()],
        dir.path(),
    );
    assert_eq!(p.exit_code(), 2, "{}", p.output());
    assert!(p.output().contains("melt"), "{}", p.output());
}

/// The largest |e_i| of each recorded `/joints` sample from the fault on.
fn joint_errors_after(r: &Run) -> Vec<(f64, f64)> {
    r.rec
        .joints
        .iter()
        .filter(|j| j.t > r.t_fault - TS / 4.0)
        .map(|j| {
            (
                j.t,
                [j.e1, j.e2, j.e3, j.e4]
                    .map(f64::abs)
                    .into_iter()
                    .fold(0.0, f64::max),
            )
        })
        .collect()
}

/// Every recorded length stays inside the stroke (SPEC: 0.45–1.05 m).
fn in_stroke(rec: &Recording) -> bool {
    rec.joints.iter().all(|j| {
        [j.d1, j.d2, j.d3, j.d4]
            .iter()
            .all(|d| (0.45..=1.05).contains(d))
    })
}

#[test]
fn a_runaway_drive_is_stopped_by_the_following_error_limit_within_a_cycle() {
    // Limb 1's drive pushes 4 kN on top of its command (the plant holds it
    // at its 2 kN limit): the controller loses that limb. The saturation
    // watchdog off, so the following-error limit is what stops it.
    let r = run(
        "runaway-fe",
        "kind = \"runaway-drive\"\nlimb = 1\nforce_n = 4000.0",
        "saturation_s = 0.0",
    );
    assert_eq!(r.code, 4, "{}", r.out);
    let (t_stop, state) = r.stop();
    assert!(state.contains("following-error"), "{state}");
    assert!(r.out.contains("supervision: limb "), "{}", r.out);
    assert!(r.meta["trip"].contains("following error"), "{:?}", r.meta);
    // The recording shows the error growing past the 5 mm limit: every
    // sample before the stop within it, the stop's sample beyond it. The
    // safe command is that cycle's command (reaction within one cycle).
    let errors = joint_errors_after(&r);
    let before: Vec<f64> = errors
        .iter()
        .filter(|e| e.0 < t_stop - TS / 4.0)
        .map(|e| e.1)
        .collect();
    assert!(!before.is_empty(), "{errors:?}");
    assert!(before.iter().all(|e| *e <= 5e-3), "{errors:?}");
    assert!(
        before.last().unwrap() > &1e-4,
        "the error grows: {errors:?}"
    );
    let at_stop = errors
        .iter()
        .find(|e| near(e.0, t_stop))
        .expect("the stop's sample");
    assert!(at_stop.1 > 5e-3, "{errors:?}");
    let stop_command = r.rec.forces.iter().find(|f| near(f.t, t_stop)).unwrap();
    let hold_limit = 500.0;
    for f in [
        stop_command.f1,
        stop_command.f2,
        stop_command.f3,
        stop_command.f4,
    ] {
        assert!(
            f.abs() <= hold_limit,
            "the stop cycle's command is the hold: {f}"
        );
    }
    assert!(in_stroke(&r.rec));
    println!("fault-table: runaway-fe error at stop {:.6} m", at_stop.1);
}

#[test]
fn an_unstable_loop_is_stopped_by_the_saturation_watchdog_after_its_time() {
    // A loop made unstable as an overloaded PC makes it (a bandwidth of
    // 400 rad/s at 200 Hz: ω T = 2), with the following-error limits off:
    // the commands swing between the force limits, which the reference
    // does not demand. (A runaway drive does not show it: the controller,
    // not knowing which limb fails, spreads its correction over all four
    // and none reaches its limit before the stroke's end.)
    let (dir, cfg) = dir_with_config(&format!(
        "[run]\nrate_hz = {RATE}\nduration_s = 2.0\n[realtime]\nfifo_priority = {FIFO}\n\
         [drives]\nsource = \"external\"\n\
         [watchdog]\nfollowing_error_m = 0.0\nfollowing_error_tool_m = 0.0\nsaturation_s = 0.05\n\
         [controller]\nbandwidth = 400.0\n"
    ));
    let names = unique("unstable");
    let out = dir.path().join("run.mcap");
    let _emu = common::emulator(&names, dir.path(), RATE, FIFO, &[]);
    let mut d = daemon(&cfg, &names, &out, &[]);
    let code = d.exit_code();
    let rec = Recording::read(&out).expect("a finished recording");
    let r = Run {
        code,
        meta: daemon_metadata(&rec),
        rec,
        out: d.output(),
        t_fault: 0.0,
    };
    assert_eq!(r.code, 4, "{}", r.out);
    let (t_stop, state) = r.stop();
    assert!(state.contains("saturation"), "{state}");
    assert!(r.meta["trip"].contains("saturated for"), "{:?}", r.meta);
    // 0.05 s at 200 Hz is 10 periods: 10 recorded commands of one limb at
    // its limit, and the 11th period's (saturated too) trips the watchdog
    // and goes out as the hold instead.
    let limb = r.meta["trip"]
        .split_whitespace()
        .nth(1)
        .and_then(|l| l.parse::<usize>().ok())
        .expect("the trip names its limb");
    let at_limit = |f: &pm_sim::recording::ForceSample| {
        [f.f1, f.f2, f.f3, f.f4][limb - 1].abs() >= 2000.0 - 1e-9
    };
    let before: Vec<_> = r
        .rec
        .forces
        .iter()
        .filter(|f| f.t < t_stop - TS / 4.0)
        .collect();
    let stretch = before.iter().rev().take_while(|f| at_limit(f)).count();
    assert_eq!(
        stretch, 10,
        "periods of limb {limb} at its limit before the stop"
    );
    assert!(in_stroke(&r.rec));
    println!("fault-table: unstable-sat limb {limb} at its limit {stretch} periods, then the stop");
}

#[test]
fn a_stalled_daemon_is_braked_by_the_drives_command_timeout_in_time() {
    // The controller PC stalls (SIGSTOP of the daemon for 0.4 s, as an
    // overloaded machine would) while the drives go on: the emulator's
    // command timeout, set in time (0.05 s, 10 periods at 200 Hz), brakes
    // them right after that silence, the platform never leaves its
    // stroke, and the daemon, resumed, stops on the braked drives.
    let (dir, cfg) = dir_with_config(&format!(
        "[run]\nrate_hz = {RATE}\nduration_s = 2.0\n[realtime]\nfifo_priority = {FIFO}\n\
         [drives]\nsource = \"external\"\n"
    ));
    let names = unique("stall");
    let out = dir.path().join("run.mcap");
    let emu = common::emulator(
        &names,
        dir.path(),
        RATE,
        FIFO,
        &["--command-timeout-s", "0.05"],
    );
    let mut d = daemon(&cfg, &names, &out, &[]);
    d.wait_line("state: running");
    std::thread::sleep(core::time::Duration::from_millis(500));
    let pid = d.pid().to_string();
    let signal = |s: &str| {
        assert!(
            std::process::Command::new("kill")
                .args([s, &pid])
                .status()
                .expect("kill")
                .success()
        );
    };
    signal("-STOP");
    std::thread::sleep(core::time::Duration::from_millis(400));
    signal("-CONT");
    let code = d.exit_code();
    let brake = emu.wait_line("event=brake reason=command-timeout");
    let silent: u64 = brake
        .split("silent_periods=")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{brake}"));
    // 10 silent periods (0.05 s) are allowed, the 11th brakes, as the
    // SIGKILL test of faults.rs counts them.
    assert_eq!(silent, 11, "braked after 0.05 s of silence: {brake}");
    let rec = Recording::read(&out).expect("a finished recording");
    let meta = daemon_metadata(&rec);
    assert_ne!(meta["reason"], "completed", "{}", d.output());
    assert_ne!(meta["reason"], "rejected-frames", "{}", d.output());
    assert!(in_stroke(&rec));
    println!(
        "fault-table: stall exit={code} reason={} brake after {silent} silent periods",
        meta["reason"]
    );
}
