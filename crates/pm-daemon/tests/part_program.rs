//! A part program on the controller PC (issue 36): the daemon plans CL
//! data before it enables the drives, runs it against the emulator, sends
//! the X/Y axes' setpoints on `pm/<prefix>/axes`, and takes the operator's
//! feed override and feed hold from a steering client. Checked against
//! pm-sim's run of the same program, and against what the override must
//! not break, computed here: the tip jerk by third differences of the
//! executed path positions, the axes' velocity by differences of their
//! positions, the drives' commands inside their limit.

mod common;

use common::{daemon, daemon_metadata, dir_with_config, drain_all, unique};
use core::time::Duration;
use pm_daemon::clock::monotonic_ns;
use pm_daemon::config::{Config, TrajectorySource};
use pm_daemon::frames::{
    AxesSetpoint, CycleFrame, DaemonStatus, HOLD_HELD, HOLD_NONE, HOLD_STOPPING,
    PARAM_FEED_OVERRIDE, ParameterUpdate, REQUEST_FEED_HOLD, REQUEST_FEED_RESUME, RejectionReason,
    Request, WIRE_VERSION,
};
use pm_daemon::services::{MonitorPorts, SteeringPorts, create_node, send};
use pm_sim::recording::Recording;
use std::path::PathBuf;
use std::time::Instant;

fn program(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/paths")
        .join(name)
}

const BASE: &str = "[realtime]\nfifo_priority = 10\n\
    [watchdog]\nfeedback_timeout_periods = 1000\nmax_frame_age_periods = 1000\n";

#[test]
fn a_cldata_program_runs_end_to_end_on_the_realistic_emulator_beside_pm_sim() {
    let file = program("flank_wall.cl");
    let (dir, cfg) = dir_with_config(&format!(
        "{BASE}[drives]\npreset = \"realistic\"\n[reference]\nsource = \"path\"\nfile = {:?}\n",
        file.to_str().unwrap()
    ));
    let names = unique("program");
    let out = dir.path().join("run.mcap");
    let mut d = daemon(&cfg, &names, &out, &[]);
    let code = d.exit_code();
    let output = d.output();
    assert_eq!(code, 0, "{output}");
    assert!(output.contains("part program"), "{output}");
    let rec = Recording::read(&out).expect("recording");
    let meta = daemon_metadata(&rec);
    assert_eq!(meta["loop_allocations"], "0", "{meta:?}");
    let contour = |key: &str| meta[key].parse::<f64>().unwrap();
    let (rms, max) = (contour("path_contour_rms_m"), contour("path_contour_max_m"));
    // The plan's duration governs the run ([run] duration_s is 5 s): the
    // motion's 5.21 s and the settle time.
    let TrajectorySource::Path(p) = Config::load(&cfg).unwrap().trajectory().unwrap() else {
        panic!("a part program");
    };
    let planned = p.plan.motion.duration();
    let last = rec.path.last().expect("/path").t;
    assert!(
        (last - planned - pm_sim::path::run::SETTLE_TIME).abs() < 0.01,
        "{last} vs {planned}"
    );
    assert!(
        rec.path
            .iter()
            .all(|s| s.hold == HOLD_NONE && s.feed_override == 100.0)
    );
    let metrics = rec
        .metadata
        .iter()
        .find(|m| m.name == "metrics")
        .map(|m| m.entries["json"].clone())
        .unwrap();
    assert!(metrics.contains("\"saturated_samples\":0"), "{metrics}");
    // pm-sim's run of the same program on the same plant and seed.
    let scenario = pm_sim::path::run::path_scenario(
        pm_sim::sweep::Controller::Bpnn,
        pm_sim::sweep::PresetName::Realistic,
        None,
        1,
    )
    .unwrap();
    let sim = pm_sim::path::run::run_plan(
        &scenario,
        &p.plan,
        &pm_sim::path::run::FeedRun::default(),
        |_, _| {},
    )
    .unwrap();
    let r = &sim.report;
    println!(
        "flank_wall.cl, realistic: daemon (the controller's pose estimate) contour RMS {:.2} µm, \
         max {:.2} µm; pm-sim (the true pose) RMS {:.2} µm, max {:.2} µm",
        rms * 1e6,
        max * 1e6,
        r.contour_rms * 1e6,
        r.contour_max * 1e6
    );
    assert!(
        rms < 1.5 * r.contour_rms + 1e-6,
        "{rms} vs {}",
        r.contour_rms
    );
    assert!(
        max < 1.5 * r.contour_max + 5e-6,
        "{max} vs {}",
        r.contour_max
    );
}

fn update(sequence: u64, percent: f64) -> ParameterUpdate {
    let mut u = ParameterUpdate::new(sequence, monotonic_ns(), PARAM_FEED_OVERRIDE);
    u.feed_override = percent;
    u
}

fn request(kind: u32, sequence: u64) -> Request {
    Request {
        version: WIRE_VERSION,
        kind,
        sequence,
        timestamp_ns: monotonic_ns(),
    }
}

/// Runs `flank_wall.cl` on the ideal emulator with an operator that sets
/// the override to 50 % at 1 s and 150 % at 2 s, holds at 2.6 s and
/// resumes once held for 0.4 s; returns the axes' setpoints, the
/// recording and the program.
fn operated_run() -> (
    Vec<AxesSetpoint>,
    Recording,
    std::sync::Arc<pm_daemon::config::Program>,
    String,
) {
    let file = program("flank_wall.cl");
    let (dir, cfg) = dir_with_config(&format!(
        "{BASE}[reference]\nsource = \"path\"\nfile = {:?}\n",
        file.to_str().unwrap()
    ));
    let TrajectorySource::Path(p) = Config::load(&cfg).unwrap().trajectory().unwrap() else {
        panic!("a part program");
    };
    let names = unique("operator");
    let (node, _) = create_node("test-operator", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let steering = SteeringPorts::open(&node, &names.prefix).unwrap();
    let out = dir.path().join("run.mcap");
    let mut d = daemon(&cfg, &names, &out, &[]);
    d.wait_line("state: running");
    let (mut axes, mut frames) = (Vec::new(), Vec::<CycleFrame>::new());
    let mut step = 0;
    let mut held_since: Option<f64> = None;
    let deadline = Instant::now() + Duration::from_secs(60);
    while step < 4 {
        assert!(Instant::now() < deadline, "the operator's steps: {step}");
        drain_all(&monitor.axes, &mut axes);
        drain_all(&monitor.cycle, &mut frames);
        let t = frames.last().map_or(f64::NEG_INFINITY, |f| f.t);
        match step {
            0 if t >= 1.0 => send(&steering.parameters, update(1, 50.0)).unwrap(),
            1 if t >= 2.0 => send(&steering.parameters, update(2, 150.0)).unwrap(),
            2 if t >= 2.6 => send(&steering.request, request(REQUEST_FEED_HOLD, 1)).unwrap(),
            3 => {
                let held = axes.last().is_some_and(|a| a.hold == HOLD_HELD);
                if held && held_since.is_none() {
                    held_since = Some(t);
                }
                if held_since.is_some_and(|h| t >= h + 0.4) {
                    send(&steering.request, request(REQUEST_FEED_RESUME, 2)).unwrap();
                } else {
                    std::thread::sleep(Duration::from_millis(2));
                    continue;
                }
            }
            _ => {
                std::thread::sleep(Duration::from_millis(2));
                continue;
            }
        }
        step += 1;
    }
    // Every setpoint to the end (a subscriber that stops reading loses the
    // oldest).
    while d.wait_exit_timeout(Duration::from_millis(2)).is_none() {
        assert!(Instant::now() < deadline, "the run did not end");
        drain_all(&monitor.axes, &mut axes);
    }
    drain_all(&monitor.axes, &mut axes);
    let code = d.exit_code();
    let output = d.output();
    assert_eq!(code, 0, "{output}");
    let rec = Recording::read(&out).expect("recording");
    (axes, rec, p, output)
}

#[test]
fn feed_override_and_hold_from_a_client_keep_the_limits_and_the_path() {
    let (axes, rec, p, output) = operated_run();
    let plan = &p.plan;
    let h = plan.motion.sample_time;
    assert!(axes.len() > 5000, "{} axes setpoints", axes.len());
    // The overrides are in the recording's /parameters, in effect.
    let overrides: Vec<f64> = rec.parameters.iter().map(|s| s.feed_override).collect();
    assert_eq!(overrides, [50.0, 150.0], "{output}");
    // The hold: moving, stopping, held, moving again; standing still on
    // the path while held.
    let states: Vec<u32> = axes.iter().map(|a| a.hold).fold(Vec::new(), |mut v, s| {
        if v.last() != Some(&s) {
            v.push(s);
        }
        v
    });
    assert_eq!(states, [HOLD_NONE, HOLD_STOPPING, HOLD_HELD, HOLD_NONE]);
    let held: Vec<&AxesSetpoint> = axes.iter().filter(|a| a.hold == HOLD_HELD).collect();
    assert!(held.len() >= 400, "{} held cycles", held.len());
    assert!(held.iter().all(|a| a.s == held[0].s && a.feed == 0.0));
    // Within the jerk-limited stop's distance from the speed and the rate
    // at the request.
    let first = axes.iter().position(|a| a.hold == HOLD_STOPPING).unwrap();
    let start = &axes[first];
    let stop_distance = p.feed.stop_distance(start.feed, start.feed_rate);
    let travelled: f64 = axes[first..]
        .iter()
        .take_while(|a| a.hold != HOLD_HELD)
        .map(|a| a.feed * h)
        .sum();
    println!(
        "hold from {:.2} mm/s at the rate {:.2}: {:.3} mm to stand (jerk-limited stop {:.3} mm)",
        start.feed * 1e3,
        start.feed_rate,
        travelled * 1e3,
        stop_distance * 1e3
    );
    assert!(
        travelled <= stop_distance * 1.01 + start.feed * h,
        "{travelled} vs {stop_distance}"
    );
    // Held on the path: the tip (the controller's estimate) within 1 µm
    // of the geometry once settled.
    let held_t = held[0].t;
    let contour_held = rec
        .path
        .iter()
        .filter(|s| s.hold == HOLD_HELD && s.t > held_t + 0.1)
        .map(|s| s.contour)
        .fold(0.0, f64::max);
    println!("contour while held {:.3} µm", contour_held * 1e6);
    assert!(contour_held > 0.0 && contour_held <= 1e-6, "{contour_held}");
    // The override acted: plan time ran at half the rate, then faster.
    let rate_at = |t: f64| axes.iter().find(|a| a.t >= t).unwrap().feed_rate;
    assert!((rate_at(1.8) - 0.5).abs() < 1e-9, "{}", rate_at(1.8));
    assert!(rate_at(2.5) > 1.2, "{}", rate_at(2.5));
    // Consecutive setpoints (no missed cycle): the tip jerk by third
    // differences of the executed path positions, and the axes' velocity
    // by differences of their positions.
    let mut jerk: f64 = 0.0;
    let mut velocity: f64 = 0.0;
    for w in axes.windows(4) {
        if w.windows(2).any(|p| p[1].sequence != p[0].sequence + 1) {
            continue;
        }
        let tips: Vec<_> = w.iter().map(|a| plan.path.sample(a.s).tip[0]).collect();
        let j = (tips[3] - 3.0 * tips[2] + 3.0 * tips[1] - tips[0]) / (h * h * h);
        jerk = jerk.max(j.norm());
        for k in 0..2 {
            let fd = (w[2].position[k] - w[0].position[k]) / (2.0 * h);
            velocity = velocity.max((fd - w[1].velocity[k]).abs());
        }
    }
    println!(
        "tip jerk by differences {jerk:.2} m/s³ of {:.0}; axes velocity against differences {velocity:.2e} m/s",
        plan.motion.jerk_limit
    );
    assert!(jerk <= plan.motion.jerk_limit * 1.05, "{jerk}");
    // Central differences over 2 ms miss g''' ṡ³ h²/6 (about 1e-5 m/s at
    // the smoothed corners, g''' ~ 1/w², w = 0.44 mm): a wrong velocity
    // (without the rate, say) is off by the feed itself, 1e-2 m/s.
    assert!(velocity < 1e-4, "{velocity}");
    // The commands inside the drives' limit all along.
    let peak = rec
        .forces
        .iter()
        .map(|f| f.f1.abs().max(f.f2.abs()).max(f.f3.abs()).max(f.f4.abs()))
        .filter(|f| f.is_finite())
        .fold(0.0, f64::max);
    println!("peak command {peak:.1} N");
    assert!(peak < 2000.0 - 1.0, "{peak}");
}

#[test]
fn feed_override_and_hold_without_a_part_program_are_refused() {
    let (dir, cfg) = dir_with_config(&format!("{BASE}[run]\nduration_s = 2.0\n"));
    let names = unique("nopath");
    let (node, _) = create_node("test-nopath", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let steering = SteeringPorts::open(&node, &names.prefix).unwrap();
    let out = dir.path().join("run.mcap");
    let mut d = daemon(&cfg, &names, &out, &[]);
    d.wait_line("state: running");
    send(&steering.parameters, update(1, 50.0)).unwrap();
    send(&steering.request, request(REQUEST_FEED_HOLD, 1)).unwrap();
    let mut seen: Vec<DaemonStatus> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    let no_path = RejectionReason::NoPath as u32;
    loop {
        drain_all(&monitor.status, &mut seen);
        if seen.iter().any(|s| {
            s.parameter_rejection.reason == no_path && s.request_rejection.reason == no_path
        }) {
            break;
        }
        assert!(Instant::now() < deadline, "{:?}", seen.last());
        std::thread::sleep(Duration::from_millis(5));
    }
    let s = seen.last().unwrap();
    assert_eq!(s.parameter_rejection.index, PARAM_FEED_OVERRIDE);
    assert_eq!(s.request_rejection.index, REQUEST_FEED_HOLD);
    assert_eq!(d.exit_code(), 0, "{}", d.output());
}

#[test]
fn a_program_the_planner_refuses_exits_2_naming_the_file_and_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let cl = dir.path().join("far.cl");
    // The second point is 0.5 m below the workspace.
    std::fs::write(
        &cl,
        "MULTAX/ON\nFEDRAT/1000.0,MMPM\nGOTO/0,0,0,0,0,1\nGOTO/10,0,-500,0,0,1\n",
    )
    .unwrap();
    let cfg = dir.path().join("daemon.toml");
    std::fs::write(
        &cfg,
        format!(
            "[reference]\nsource = \"path\"\nfile = {:?}\n",
            cl.to_str().unwrap()
        ),
    )
    .unwrap();
    let names = unique("refused");
    let out = dir.path().join("run.mcap");
    let mut d = daemon(&cfg, &names, &out, &[]);
    assert_eq!(d.exit_code(), 2, "{}", d.output());
    let output = d.output();
    assert!(
        output.contains("configuration key `reference.file`")
            && output.contains(&format!("{}:4:", cl.display())),
        "{output}"
    );
    assert!(!output.contains("drive emulator started"), "{output}");
    // Without a file.
    std::fs::write(&cfg, "[reference]\nsource = \"path\"\n").unwrap();
    let mut d = daemon(&cfg, &names, &out, &[]);
    assert_eq!(d.exit_code(), 2, "{}", d.output());
    assert!(d.output().contains("reference.file"), "{}", d.output());
}

/// The default run (eq 44) enters through the lead-in: no saturated
/// command at start-up on either preset, where the paper's entry
/// saturates.
#[test]
fn the_default_run_starts_without_saturation_on_both_presets() {
    for preset in ["ideal", "realistic"] {
        for entry in ["lead-in", "paper"] {
            let (dir, cfg) = dir_with_config(&format!(
                "{BASE}[run]\nduration_s = 1.0\n[drives]\npreset = \"{preset}\"\n\
                 [reference]\nentry = \"{entry}\"\n"
            ));
            let names = unique("entry");
            let out = dir.path().join("run.mcap");
            let mut d = daemon(&cfg, &names, &out, &[]);
            assert_eq!(d.exit_code(), 0, "{}", d.output());
            let rec = Recording::read(&out).expect("recording");
            // JSON (a 1 s run has no [1, T] window: those numbers are null).
            let metrics: serde_json::Value = serde_json::from_str(
                &rec.metadata
                    .iter()
                    .find(|m| m.name == "metrics")
                    .unwrap()
                    .entries["json"],
            )
            .unwrap();
            let saturated = metrics["saturated_samples"].as_u64().unwrap();
            let peak = metrics["peak_force"]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(serde_json::Value::as_f64)
                .fold(0.0_f64, f64::max);
            let first = rec.task.first().unwrap().t;
            println!(
                "{preset}, {entry}: first step at t = {first:.3} s, saturated samples {saturated}, peak |Γ| {peak:.0} N"
            );
            if entry == "lead-in" {
                assert!(first < -0.5, "{first}");
                assert_eq!(saturated, 0, "{preset}");
            } else {
                assert!(first.abs() < 1e-12, "{first}");
                assert!(saturated > 0, "{preset}");
            }
        }
    }
}
