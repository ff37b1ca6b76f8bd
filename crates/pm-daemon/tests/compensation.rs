//! Issue 19's bar: the daemon against the emulator's `realistic` preset,
//! with every compensation and the controller's friction from a params
//! file (the paper's model and the preset's nominal friction, 40 N·s/m,
//! 15 N, no offset, per limb), tracks within twice the simulator's figure
//! for the same configuration: the worst limb's joint RMS over [1, 5] s of
//! a 5 s run at 1 kHz. In lock-step (`[drives] lockstep = true`) the run
//! is the simulator's: the same commands, sample by sample.
//!
//! The two figures are not measured alike: the simulator's errors are the
//! true lengths', the daemon's the encoders' (the realistic preset's 1 µm
//! linear scale: a quantisation of 1/√12 µm RMS, about half the
//! compensated error), so even the lock-step run's figure is larger
//! (module test output).
//!
//! Real time on this shared 2-core VM: a command that misses its period is
//! replaced by the previous one for that period (a disturbance the
//! controller corrects), and one scheduling stall of the daemon costs far
//! more than a factor two: a 9 ms stall (measured under load, with
//! SCHED_FIFO) holds a stale command for 9 periods and leaves a 40 µm
//! error peak that alone makes the RMS five times the simulator's. So the
//! bound is asserted on a run the machine did not stall (no period longer
//! than [`MAX_STALL_NS`], at most [`MAX_MISSED`] commands missed): a
//! stalled run is reported (its misses, longest period and factor) and
//! run again, up to [`ATTEMPTS`] runs in all, and the test fails if none
//! was clean — a regression that makes the loop stall fails it rather
//! than switching the check off. Measured (debug build, other builds
//! running, load average 4–5): undisturbed runs 1.5× the simulator;
//! stalled ones 4.5–6.5×.

mod common;

use common::{daemon, daemon_metadata, dir_with_config, unique};
use pm_core::Params;
use pm_core::control::hybrid::{HybridConfig, HybridMode};
use pm_core::friction::LimbFriction;
use pm_daemon::config::Config;
use pm_sim::metrics::Metrics;
use pm_sim::params_file::ParamsFile;
use pm_sim::recording::Recording;
use pm_sim::scenario::{
    Compensations, ControllerKind, GainSet, Preset, RunResult, paper_scenario, run,
};
use pm_sim::setup::{ControllerOptions, compensations_in, configure_controller};

const DURATION: f64 = 5.0;
/// The bound: the daemon's worst joint RMS over the simulator's.
const FACTOR: f64 = 2.0;
/// Missed commands up to which [`FACTOR`] is asserted in real time.
const MAX_MISSED: u64 = 20;
/// Longest loop period (jitter max, ns) up to which [`FACTOR`] is asserted.
const MAX_STALL_NS: u64 = 3_000_000;
/// Real-time runs at most, until one is not stalled.
const ATTEMPTS: usize = 3;
/// SCHED_FIFO where allowed, watchdogs that tolerate this VM's stalls;
/// `[drives]` comes last so that a test can append to it.
const CONFIG: &str = "[realtime]\nfifo_priority = 10\n\
    [watchdog]\nfeedback_timeout_periods = 1000\nmax_frame_age_periods = 1000\n";

/// The paper's model with the realistic preset's nominal friction.
fn params_file() -> ParamsFile {
    let mut file = ParamsFile::of(Params::paper());
    file.friction = [LimbFriction {
        viscous: 40.0,
        coulomb: 15.0,
        offset: 0.0,
    }; 4];
    file
}

/// The simulator's run of the configuration, built as `pm-sim paper
/// --preset realistic --compensate all --params FILE` builds it.
fn simulator(file: &ParamsFile) -> (HybridConfig, RunResult) {
    let mut scenario = paper_scenario(
        ControllerKind::BpNetwork,
        HybridMode::WrenchConsistent,
        Preset::Realistic,
        GainSet::Default,
        Params::paper(),
        1,
    )
    .unwrap();
    scenario.duration = DURATION;
    scenario.controller = configure_controller(
        scenario.controller,
        Preset::Realistic,
        GainSet::Default,
        &ControllerOptions {
            params: Some(file),
            compensate: Some(Compensations::ALL),
            ..ControllerOptions::default()
        },
    )
    .unwrap();
    let result = run(&scenario, |_| {}).unwrap();
    assert!(result.stopped.is_none() && result.metrics.stable);
    (scenario.controller, result)
}

fn worst(m: &Metrics) -> f64 {
    m.joint_rms_1_5.iter().copied().fold(0.0, f64::max)
}

struct DaemonRun {
    metrics: Metrics,
    missed: u64,
    meta: std::collections::BTreeMap<String, String>,
    /// `(t, Γ)` of every commanded cycle before the end of the trajectory.
    commands: Vec<(f64, [f64; 4])>,
}

/// The daemon with the params file, every compensation and `drives`
/// appended to `[drives]`; its controller configuration must be the
/// simulator's.
fn run_daemon(name: &str, drives: &str, file: &ParamsFile, expected: &HybridConfig) -> DaemonRun {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("params.toml");
    file.write(&params).unwrap();
    let text = format!(
        "{CONFIG}[controller]\nparams = {params:?}\ncompensate = \"all\"\n\
         [drives]\npreset = \"realistic\"\ncommand_timeout_s = 10.0\n{drives}"
    );
    let (_cfg_dir, config) = dir_with_config(&text);
    let same = Config::load(&config)
        .unwrap()
        .scenario()
        .unwrap()
        .controller;
    assert_eq!(
        &same, expected,
        "the daemon's controller is the simulator's"
    );
    let names = unique(name);
    let out = dir.path().join("run.mcap");
    let duration = DURATION.to_string();
    let mut daemon = daemon(&config, &names, &out, &["--duration", &duration]);
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
    let output = daemon.output();
    assert!(output.contains("reason: completed"), "{output}");
    assert!(
        output.contains("controller compensations: all (drive model T_a 0.002 s, delay 1 periods"),
        "{output}"
    );
    let recording = Recording::read(&out).expect("a finished recording");
    let meta = daemon_metadata(&recording);
    assert_eq!(meta["compensate"], "all");
    assert_eq!(meta["loop_allocations"], "0", "{meta:?}");
    let metrics = recording
        .metadata
        .iter()
        .find(|m| m.name == "metrics")
        .expect("metrics metadata");
    let metrics: Metrics = serde_json::from_str(&metrics.entries["json"]).unwrap();
    // The compensations' terms are recorded.
    let late: Vec<_> = recording.controller.iter().filter(|c| c.t > 1.0).collect();
    assert!(
        late.iter().any(|c| c.friction_f1.abs() > 10.0),
        "friction feed-forward"
    );
    assert!(late.iter().any(|c| c.disturbance_z != 0.0), "observer");
    assert!(late.iter().any(|c| c.drive_lead_f2 != 0.0), "lead");
    let commands = recording
        .forces
        .iter()
        .map(|f| (f.t, [f.f1, f.f2, f.f3, f.f4]))
        // A cycle without feedback (a watchdog wake-up) commands nothing.
        .filter(|(t, c)| *t < DURATION - 1e-9 && c.iter().all(|v| v.is_finite()))
        .collect();
    DaemonRun {
        metrics,
        missed: meta["drive_commands_missed"].parse().unwrap(),
        meta,
        commands,
    }
}

/// In real time, within [`FACTOR`] of the simulator (module docs); the
/// lock-step run equals it.
#[test]
fn the_compensated_daemon_tracks_like_the_simulator() {
    let file = params_file();
    let (config, sim) = simulator(&file);
    assert_eq!(compensations_in(&config), Compensations::ALL);
    let sim_worst = worst(&sim.metrics);

    let lockstep = run_daemon("comp-lockstep", "lockstep = true\n", &file, &config);
    let lock_worst = worst(&lockstep.metrics);
    println!(
        "worst joint RMS [1, 5] s: simulator {sim_worst:.4e} m, lock-step daemon {lock_worst:.4e} m"
    );
    assert_eq!(lockstep.missed, 0);
    assert_eq!(lockstep.commands.len(), sim.samples.len());
    for ((t, daemon), s) in lockstep.commands.iter().zip(&sim.samples) {
        assert!((t - s.t).abs() < 1e-12);
        for (d, s) in daemon.iter().zip(s.command.iter()) {
            assert!(
                (d - s).abs() < 1e-9,
                "t = {t}: lock-step {d} vs simulator {s}"
            );
        }
    }

    let mut stalls = Vec::new();
    for attempt in 1..=ATTEMPTS {
        let real = run_daemon("comp-real-time", "", &file, &config);
        let real_worst = worst(&real.metrics);
        let stall: u64 = real.meta["jitter_max_ns"].parse().unwrap();
        let report = format!(
            "real-time daemon, run {attempt} of at most {ATTEMPTS}: {real_worst:.4e} m \
             ({:.2}× the simulator), {} commands missed, {} frames skipped, jitter p99 {} ns, \
             longest period deviation {stall} ns",
            real_worst / sim_worst,
            real.missed,
            real.meta["skipped_frames"],
            real.meta["jitter_p99_ns"]
        );
        println!("{report}");
        assert!(real.metrics.stable, "{:?}", real.metrics);
        if real.missed <= MAX_MISSED && stall <= MAX_STALL_NS {
            assert!(
                real_worst <= FACTOR * sim_worst,
                "daemon {real_worst} vs simulator {sim_worst} ({} missed)",
                real.missed
            );
            println!("stalled runs before this clean one: {}", stalls.len());
            return;
        }
        println!(
            "the run stalled (more than {MAX_MISSED} commands missed or a period off by more \
             than {MAX_STALL_NS} ns): run again"
        );
        stalls.push(report);
    }
    panic!(
        "none of {ATTEMPTS} real-time runs was free of stalls, so the bound could not be \
         asserted:\n{}",
        stalls.join("\n")
    );
}
