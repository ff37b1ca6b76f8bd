//! `[reference] source = "circle"`: the daemon and its emulator child (in
//! lock-step, so the run is the simulator's whatever the scheduling) run
//! the head's circle from its first point; the recording's reference is
//! the test's, its joint errors and tool-tip metrics the simulator's, and
//! its `/tcp` the tool tip of the recorded pose.

mod common;

use common::{daemon, daemon_metadata, dir_with_config, unique};
use pm_core::Params;
use pm_core::control::hybrid::HybridMode;
use pm_core::tool::Tool;
use pm_core::trajectory::Direction;
use pm_sim::machine_test::{MachineTest, TestKind, TestSettings, run_test};
use pm_sim::metrics::Metrics;
use pm_sim::recording::{Recording, TcpSample};
use pm_sim::scenario::{ControllerKind, GainSet, Preset, paper_scenario};

const DURATION: f64 = 2.0;

const CONFIG: &str = "[reference]\nsource = \"circle\"\n\
    [reference.test]\ndirection = \"cw\"\nradius_m = 0.015\n\
    [tool]\nlength_m = 0.25\n\
    [realtime]\nfifo_priority = 10\n\
    [watchdog]\nfeedback_timeout_periods = 1000\nmax_frame_age_periods = 1000\n\
    [drives]\ncommand_timeout_s = 10.0\nlockstep = true\n";

#[test]
fn the_daemon_runs_the_circle_like_the_simulator() {
    let (dir, config) = dir_with_config(CONFIG);
    let names = unique("circle");
    let out = dir.path().join("run.mcap");
    let duration = DURATION.to_string();
    let mut proc = daemon(&config, &names, &out, &["--duration", &duration]);
    assert_eq!(proc.exit_code(), 0, "{}", proc.output());
    let output = proc.output();
    assert!(output.contains("reason: completed"), "{output}");
    assert!(output.contains("tool tip [1,T] (L = 0.250 m)"), "{output}");
    let recording = Recording::read(&out).expect("a finished recording");
    assert_eq!(daemon_metadata(&recording)["drive_commands_missed"], "0");

    let settings = TestSettings {
        direction: Direction::Cw,
        radius: 0.015,
        ..TestSettings::default()
    };
    let tool = Tool::new(0.25).unwrap();
    let test = MachineTest::new(TestKind::Circle, &settings, tool, &Params::paper()).unwrap();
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
    let sim = run_test(&scenario, &test, |_, _| {}).unwrap().result;

    let running: Vec<_> = recording
        .task
        .iter()
        .zip(&recording.tcp)
        .filter(|(task, _)| task.t < DURATION - 1e-9)
        .collect();
    assert_eq!(running.len(), sim.samples.len());
    assert_eq!(recording.tcp.len(), recording.task.len());
    for ((task, tcp), s) in running.iter().zip(&sim.samples) {
        assert!((task.t - s.t).abs() < 1e-12 && tcp.t == task.t);
        let r = test.reference(s.t).position;
        assert_eq!([task.z_d, task.alpha_d, task.beta_d], [r[0], r[1], r[2]]);
        // The daemon records its estimate of X: the truth to FK's tolerance.
        assert!((task.z - s.task[0]).abs() < 1e-9 && (task.alpha - s.task[1]).abs() < 1e-9);
        // The tip of the recorded pose, L = 0.25 m, on the 15 mm circle.
        let want = TcpSample::new(task.t, &tool, &[task.z, task.alpha, task.beta].into(), &r);
        assert_eq!(**tcp, want);
        assert!(
            ((tcp.y_d.powi(2) + (tcp.z_d - 0.9).powi(2)).sqrt() - 0.015).abs() < 1e-14,
            "{tcp:?}"
        );
    }
    let metrics = recording
        .metadata
        .iter()
        .find(|m| m.name == "metrics")
        .expect("metrics metadata");
    let metrics: Metrics = serde_json::from_str(&metrics.entries["json"]).unwrap();
    assert_eq!(metrics.tool_length, 0.25);
    let m = &sim.metrics;
    assert!(
        (metrics.tcp_rms_1_5 - m.tcp_rms_1_5).abs() < 1e-11,
        "{metrics:?} vs {m:?}"
    );
    assert!((metrics.tcp_max_1_5 - m.tcp_max_1_5).abs() < 1e-11);
    assert!(metrics.contour.is_none());
}
