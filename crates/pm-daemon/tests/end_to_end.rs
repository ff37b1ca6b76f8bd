//! End to end: the daemon and its emulator child, two real processes over
//! real iceoryx2 services, run the paper trajectory; the recording read
//! back tracks as `pm_sim::scenario::run` predicts for the same preset.
//!
//! ## Tolerance across processes
//! The emulator integrates the plant over `[t_k, t_{k+1})` with the command
//! computed from frame k, exactly as the simulator does, as long as that
//! command arrives within the period.
//! * **Lock-step** (`drives.lockstep`: the drives' clock waits for each
//!   command): the recorded joint errors equal the simulator's sample by
//!   sample, to 1e-9 m (in practice bit for bit), whatever the scheduling.
//! * **Real time**: a late command (the daemon was descheduled; this VM
//!   stalls processes for up to ~100 ms now and then) is replaced by the
//!   previous one for that period, a disturbance the controller corrects.
//!   With no command missed the errors are again the simulator's to 1e-9 m;
//!   with up to [`MAX_MISSED`] missed, the RMS joint error over [1 s, T] of
//!   every limb stays within [`REAL_TIME_TOLERANCE`] of the simulator's
//!   (0.12–0.17 µm on the ideal preset; measured 0.17–3.6 µm with 10–35
//!   commands missed under load). One stall of a hundred periods (seen on
//!   this VM) holds a stale command for 100 ms and costs millimetres: no
//!   bound holds then, the run reports its missed commands and this test
//!   says so instead of comparing.

mod common;

use common::{daemon, daemon_metadata, daemon_with_pipes, dir_with_config, unique};
use pm_core::Params;
use pm_core::control::hybrid::HybridMode;
use pm_sim::metrics::Metrics;
use pm_sim::recording::{Recording, SCENE_PERIOD_NS, Time};
use pm_sim::scenario::{ControllerKind, GainSet, Preset, paper_scenario, run};

const DURATION: f64 = 2.0;
/// The defaults, but SCHED_FIFO where allowed (so that other load cannot
/// starve the two processes) and watchdogs that tolerate this VM's stalls:
/// this test is about tracking; the watchdogs have their own tests.
/// Largest RMS joint-error difference to the simulator in real time (m).
const REAL_TIME_TOLERANCE: f64 = 20e-6;
/// Missed commands up to which [`REAL_TIME_TOLERANCE`] is asserted.
const MAX_MISSED: u64 = 100;
/// `[drives]` comes last, so a test can append to it.
const CONFIG: &str = "[realtime]\nfifo_priority = 10\n\
    [watchdog]\nfeedback_timeout_periods = 1000\nmax_frame_age_periods = 1000\n\
    [drives]\ncommand_timeout_s = 10.0\n";

struct Run {
    recording: Recording,
    meta: std::collections::BTreeMap<String, String>,
    output: String,
}

fn run_daemon(name: &str, extra: &str) -> Run {
    run_config(name, &format!("{CONFIG}{extra}"))
}

fn run_config(name: &str, text: &str) -> Run {
    let (dir, config) = dir_with_config(text);
    let names = unique(name);
    let out = dir.path().join("run.mcap");
    let duration = DURATION.to_string();
    let mut daemon = daemon(&config, &names, &out, &["--duration", &duration]);
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
    let output = daemon.output();
    assert!(output.contains("reason: completed"), "{output}");
    assert!(
        output.contains("emulator: exit"),
        "the child was stopped: {output}"
    );
    let recording = Recording::read(&out).expect("a finished recording");
    let meta = daemon_metadata(&recording);
    assert_eq!(meta["reason"], "completed");
    assert_eq!(
        meta["loop_allocations"], "0",
        "the loop allocated: {meta:?}"
    );
    assert_eq!(meta["dropped_records"], "0");
    assert!(!recording.loop_stats.is_empty() && !recording.tf.is_empty());
    Run {
        recording,
        meta,
        output,
    }
}

fn simulator() -> pm_sim::scenario::RunResult {
    let mut scenario = paper_scenario(
        ControllerKind::BpNetwork,
        HybridMode::WrenchConsistent,
        Preset::Ideal,
        GainSet::Default,
        Params::paper(),
        1,
    )
    .unwrap();
    scenario.duration = DURATION;
    run(&scenario, |_| {}).unwrap()
}

/// Joint errors of the Running cycles, and their RMS over [1 s, T].
fn joint_errors(recording: &Recording) -> (Vec<(f64, [f64; 4])>, [f64; 4]) {
    let running: Vec<(f64, [f64; 4])> = recording
        .joints
        .iter()
        .filter(|j| j.t < DURATION - 1e-9)
        .map(|j| (j.t, [j.e1, j.e2, j.e3, j.e4]))
        .collect();
    assert!(running.len() > 1500, "{} running samples", running.len());
    let mut sum = [0.0; 4];
    let mut n = 0.0;
    for (_, e) in running.iter().filter(|(t, _)| *t >= 1.0 - 1e-9) {
        for (s, e) in sum.iter_mut().zip(e) {
            *s += e * e;
        }
        n += 1.0;
    }
    (running, sum.map(|s| (s / n).sqrt()))
}

fn assert_equal_samples(running: &[(f64, [f64; 4])], sim: &pm_sim::scenario::RunResult) {
    assert_eq!(running.len(), sim.samples.len());
    for ((t, e), s) in running.iter().zip(&sim.samples) {
        assert!((t - s.t).abs() < 1e-12);
        let sim_e = s.lengths_d - s.lengths;
        for (a, b) in e.iter().zip(sim_e.iter()) {
            assert!((a - b).abs() < 1e-9, "t = {t}: {a} vs {b}");
        }
    }
}

/// The metrics the daemon recorded are pm-sim's, of the same samples.
fn assert_recorded_metrics(recording: &Recording, rms: &[f64; 4]) {
    let metrics = recording
        .metadata
        .iter()
        .find(|m| m.name == "metrics")
        .expect("metrics metadata");
    let metrics: Metrics = serde_json::from_str(&metrics.entries["json"]).unwrap();
    assert!(metrics.stable, "{metrics:?}");
    for (a, b) in metrics.joint_rms_1_5.iter().zip(rms) {
        assert!((a - b).abs() <= 1e-12 + 1e-9 * b, "{a} vs {b}");
    }
}

/// `/scene` comes once per [`SCENE_PERIOD_NS`] of trajectory time (the
/// first controller step of each 20 ms), stamped with its cycle's time, and
/// draws the limbs of the controller's pose estimate: as long as the
/// measured lengths of that cycle, to forward kinematics' convergence.
fn assert_scene(recording: &Recording) {
    // Log times count from the run's first step (a lead-in's, t < 0).
    let origin = recording.task.first().map_or(0.0, |s| s.t.min(0.0));
    let slots: std::collections::BTreeSet<u64> = recording
        .task
        .iter()
        .map(|s| Time::since(s.t, origin).as_nanos() / SCENE_PERIOD_NS)
        .collect();
    assert_eq!(recording.scene.len(), slots.len());
    let mut worst: f64 = 0.0;
    for scene in &recording.scene {
        let stamp = &scene.entities[0].timestamp;
        let joints = recording
            .joints
            .iter()
            .find(|j| Time::since(j.t, origin) == *stamp)
            .expect("the scene's cycle has /joints");
        let limbs = scene.entities.iter().filter(|e| e.id.starts_with("limb"));
        for (limb, d) in limbs.zip([joints.d1, joints.d2, joints.d3, joints.d4]) {
            let [b, a] = [&limb.lines[0].points[0], &limb.lines[0].points[1]];
            let drawn = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2) + (a.z - b.z).powi(2)).sqrt();
            worst = worst.max((drawn - d).abs());
        }
    }
    println!(
        "/scene: {} scenes, drawn limbs within {worst:.1e} m of /joints",
        recording.scene.len()
    );
    assert!(
        worst < 1e-9,
        "drawn limbs {worst} m from the measured lengths"
    );
}

#[test]
fn lockstep_run_across_processes_equals_the_simulator() {
    let run = run_daemon("e2e-lockstep", "lockstep = true\n");
    assert_eq!(run.meta["drive_commands_missed"], "0");
    let sim = simulator();
    let (running, rms) = joint_errors(&run.recording);
    assert_equal_samples(&running, &sim);
    assert_recorded_metrics(&run.recording, &rms);
    assert_scene(&run.recording);
}

/// Drives that take 50 periods to release their brakes (the emulator's
/// `--release-delay-s`, as real CiA 402 drives): the daemon enables them
/// with its hold forces and starts the trajectory at the first released
/// frame, so the run itself is unchanged: in lock-step it is still the
/// simulator's, sample by sample.
#[test]
fn a_slow_brake_release_delays_the_start_not_the_run() {
    let run = run_daemon(
        "e2e-release",
        "lockstep = true\nemulator_release_delay_s = 0.05\n",
    );
    let sim = simulator();
    let (running, rms) = joint_errors(&run.recording);
    assert_equal_samples(&running, &sim);
    assert_recorded_metrics(&run.recording, &rms);
    // Ready at the first frame, Running 50 + 1 frames after the echo.
    let cycle = |state: &str| {
        run.output
            .lines()
            .find(|l| l.starts_with(state))
            .and_then(|l| l.split("at cycle ").nth(1))
            .and_then(|r| r.split_whitespace().next())
            .and_then(|n| n.parse::<u64>().ok())
            .unwrap_or_else(|| panic!("no {state:?} line: {}", run.output))
    };
    let waited = cycle("state: running") - cycle("state: ready");
    assert!(
        (51..=60).contains(&waited),
        "{waited} cycles: {}",
        run.output
    );
}

/// `[realtime] wait = "spin"`: the busy-polling loop, in lock-step, is the
/// simulator's run sample by sample, allocation-free, and says how it
/// waited.
#[test]
fn the_spinning_loop_equals_the_simulator() {
    let text = format!("{CONFIG}lockstep = true\n").replacen(
        "[realtime]\n",
        "[realtime]\nwait = \"spin\"\n",
        1,
    );
    let run = run_config("e2e-spin", &text);
    assert_eq!(run.meta["wait"], "spin");
    let (running, rms) = joint_errors(&run.recording);
    assert_equal_samples(&running, &simulator());
    assert_recorded_metrics(&run.recording, &rms);
}

#[test]
#[ignore = "real time on a shared VM: a 100 ms scheduling stall during the start-up transient holds a \
            stale command and can push a limb out of stroke; run by hand with \
            `cargo test -p pm-daemon --test end_to_end -- --ignored` (the lockstep test above covers \
            the cross-process path deterministically)"]
fn real_time_run_across_processes_tracks_like_the_simulator() {
    let run = run_daemon("e2e-real-time", "");
    let sim = simulator();
    let (running, rms) = joint_errors(&run.recording);
    let sim_rms = sim.metrics.joint_rms_1_5;
    let missed: u64 = run.meta["drive_commands_missed"].parse().unwrap();
    let skipped: u64 = run.meta["skipped_frames"].parse().unwrap();
    println!("joint RMS [1,2] s: daemon {rms:?}, simulator {sim_rms:?}");
    println!("commands missed {missed}, frames skipped {skipped}");
    if missed == 0 && skipped == 0 {
        assert_equal_samples(&running, &sim);
    }
    if missed <= MAX_MISSED {
        for (d, s) in rms.iter().zip(&sim_rms) {
            assert!(
                (d - s).abs() <= REAL_TIME_TOLERANCE,
                "daemon {rms:?} vs simulator {sim_rms:?} \
                 ({missed} commands missed, {skipped} frames skipped)"
            );
        }
    } else {
        println!("{missed} commands missed: the machine stalled the run; RMS not compared");
    }
    assert_recorded_metrics(&run.recording, &rms);
}

/// With its stdout and stderr closed (`pm-daemon | head` after `head` quit, a
/// dead `tee`), the daemon and its emulator child, which inherits them, run
/// to the end: exit 0, and a whole recording that equals the simulator. (With
/// `println!` the first line panicked the daemon, exit 101, no recording.)
#[test]
fn a_closed_console_loses_nothing() {
    let (dir, config) = dir_with_config(&format!("{CONFIG}lockstep = true\n"));
    let names = unique("e2e-closed");
    let out = dir.path().join("run.mcap");
    let duration = DURATION.to_string();
    let mut child = daemon_with_pipes(&config, &names, &out, &["--duration", &duration]);
    // The read ends closed: every write to the console fails with EPIPE.
    drop(child.stdout.take());
    drop(child.stderr.take());
    assert_eq!(child.wait().unwrap().code(), Some(0));
    let recording = Recording::read(&out).expect("a finished recording");
    let meta = daemon_metadata(&recording);
    assert_eq!(
        (meta["reason"].as_str(), meta["dropped_records"].as_str()),
        ("completed", "0")
    );
    let (running, _) = joint_errors(&recording);
    assert_equal_samples(&running, &simulator());
}
