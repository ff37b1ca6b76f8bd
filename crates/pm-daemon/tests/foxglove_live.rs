//! Issue 24, the live view: `pm-daemon monitor --foxglove` serves the
//! recording's topics and schemas, its messages are the recorder's for the
//! same cycle, and a Foxglove WebSocket client written for the test
//! (`foxglove_client.py`, Python `websockets` + `jsonschema`) receives
//! /joints live from a daemon with its emulator child.
#![cfg(feature = "foxglove")]

mod common;

use common::{Proc, WAIT, daemon, dir_with_config, python, unique};
use pm_core::control::hybrid::Status;
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::regressor::{STRUCTURED, StructuredVector};
use pm_core::trajectory::Reference;
use pm_core::{JointVector, Real, TaskVector, Vec3};
use pm_daemon::config::Config;
use pm_daemon::frames::{CycleFrame, DriveCommand, DriveFeedback, WIRE_VERSION};
use pm_daemon::live_view::{CycleMessages, SERVED, channel, cycle_messages};
use pm_daemon::record::{CycleTiming, Record, WriterConfig, spawn};
use pm_daemon::state::{State, StopReason};
use pm_sim::recording::{MESSAGE_ENCODING, Recording, SCHEMA_ENCODING, Topic};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// The served channels are the recording's: each topic's name, schema name,
/// schema encoding, JSON schema and message encoding come from [`Topic`]
/// and the recorder's constants, and the topics left out are exactly the
/// ones a cycle frame cannot fill (steering events, pm-sim's contour).
#[test]
fn the_channels_are_the_recordings_topics() {
    let ctx = foxglove::Context::new();
    for topic in SERVED {
        let c = channel(&ctx, topic).unwrap();
        assert_eq!(c.topic(), topic.name());
        assert_eq!(c.message_encoding(), MESSAGE_ENCODING);
        assert_eq!(MESSAGE_ENCODING, "json");
        let schema = c.schema().expect("a schema");
        assert_eq!(schema.name, topic.schema_name());
        assert_eq!(schema.encoding, SCHEMA_ENCODING);
        assert_eq!(SCHEMA_ENCODING, "jsonschema");
        let data: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(data, topic.json_schema(), "{}", topic.name());
    }
    let left_out: Vec<Topic> = Topic::ALL
        .into_iter()
        .filter(|t| !SERVED.contains(t))
        .collect();
    assert_eq!(
        left_out,
        [
            Topic::ReferenceRejections,
            Topic::Parameters,
            Topic::Contour,
            Topic::Path
        ]
    );
}

fn json(m: &impl Serialize) -> serde_json::Value {
    serde_json::to_value(m).unwrap()
}

/// A cycle of the default configuration's BP-PID with feedback and a
/// command (and, to fill every field, estimates θ̂ and compensation
/// terms), as the loop would hand it to the recorder and publish it as a
/// cycle frame: every value distinct and finite.
fn one_cycle() -> (Record, CycleFrame) {
    let config = Config::default();
    let scenario = config.scenario().unwrap();
    let reference = Reference {
        position: TaskVector::new(0.75, 0.05, -0.03),
        velocity: TaskVector::new(0.01, 0.2, -0.1),
        acceleration: TaskVector::new(0.0, 1.0, 0.5),
    };
    let task = TaskVector::new(0.7502, 0.0497, -0.0304);
    let lengths_d = inverse_kinematics(&scenario.controller.params, &reference.position)
        .unwrap()
        .lengths;
    let lengths = inverse_kinematics(&scenario.controller.params, &task)
        .unwrap()
        .lengths;
    let theta = StructuredVector::from_fn(|i, _| 0.5 + i as Real);
    let nan3 = TaskVector::repeat(Real::NAN);
    let status = Status {
        task,
        task_rate: TaskVector::new(0.011, 0.19, -0.09),
        task_error: reference.position - task,
        fk_iterations: 3,
        fk_residual: 1e-12,
        feed_forward: nan3,
        feedback: nan3,
        position_force: nan3,
        desired_forces: JointVector::new(105.0, 115.0, 125.0, 135.0),
        preload: 0.0,
        distribution_infeasible: false,
        force_law: 0.0,
        force_error: 0.0,
        network_gains: [
            Vec3::new(1.1, 2.1, 3.1),
            Vec3::new(1.2, 2.2, 3.2),
            Vec3::new(1.3, 2.3, 3.3),
        ],
        saturated: [false; 4],
        slew_limited: false,
        friction_feed_forward: JointVector::new(4.1, -4.2, 4.3, -4.4),
        drive_lead: JointVector::new(0.51, 0.52, -0.53, 0.54),
        disturbance: TaskVector::new(6.1, -0.62, 0.63),
        estimates: Some(theta),
    };
    let feedback = DriveFeedback {
        version: WIRE_VERSION,
        reserved: 0,
        sequence: 1234,
        timestamp_ns: 99,
        period_ns: 1_000_000,
        command_sequence: 1233,
        commands_missed: 0,
        commands_rejected: 0,
        length: lengths.into(),
        rate: [0.01, -0.02, 0.03, -0.04],
        force: [110.0, 120.0, 130.0, 140.0],
        status: [0; 4],
    };
    let command = DriveCommand {
        version: WIRE_VERSION,
        enable: 0b1111,
        sequence: 1234,
        reply_to: 1234,
        timestamp_ns: 100,
        force: [111.0, 121.0, 131.0, 141.0],
        mode: [0; 4],
    };
    let timing = CycleTiming {
        period_ns: 1_000_250,
        jitter_ns: 250,
        compute_ns: 30_000,
        latency_ns: 40_000,
        overruns: 2,
    };
    let t = 1.234;
    let record = Record {
        cycle: 1300,
        t,
        state: State::Running,
        reason: None,
        feedback: Some(feedback),
        rejected: None,
        reference,
        command: Some(command),
        status: Some(status),
        fault: None,
        timing,
        path: None,
    };
    let frame = CycleFrame {
        version: WIRE_VERSION,
        state: State::Running as u32,
        sequence: 1300,
        timestamp_ns: 100,
        t,
        feedback_sequence: feedback.sequence,
        command_sequence: command.sequence,
        parameter_sequence: 0,
        lengths: feedback.length,
        rates: feedback.rate,
        measured_force: feedback.force,
        command_force: command.force,
        reference_lengths: lengths_d.into(),
        reference_position: reference.position.into(),
        reference_velocity: reference.velocity.into(),
        reference_acceleration: reference.acceleration.into(),
        task: task.into(),
        jitter_ns: timing.jitter_ns,
        compute_ns: timing.compute_ns,
        latency_ns: timing.latency_ns,
        estimates: theta.into(),
        commanded: 1,
        reason: 0,
        task_rate: status.task_rate.into(),
        desired_force: status.desired_forces.into(),
        gains: [1.1, 2.1, 3.1, 1.2, 2.2, 3.2, 1.3, 2.3, 3.3],
        friction_feed_forward: status.friction_feed_forward.into(),
        drive_lead: status.drive_lead.into(),
        disturbance: status.disturbance.into(),
    };
    (record, frame)
}

/// The recorder's messages for `record`: written by the daemon's recording
/// thread (`pm_daemon::record`) to an MCAP file and read back.
fn recorded(record: &Record, dir: &Path) -> Recording {
    let path = dir.join("one.mcap");
    let scenario = Config::default().scenario().unwrap();
    let (mut sender, writer) = spawn(WriterConfig {
        path: Some(path.clone()),
        scenario,
        capacity: 4,
        encoding: pm_sim::recording::Encoding::Json,
        program: None,
        origin: 0.0,
    })
    .unwrap();
    sender.try_send(record);
    assert_eq!(sender.dropped(), 0);
    sender.finish(BTreeMap::new());
    writer.join().unwrap().file.unwrap();
    Recording::read(&path).unwrap()
}

/// A cycle frame converts to the very messages (as JSON, NaN left out)
/// the recorder writes for the same cycle: a second, independent path
/// (the recording thread, through an MCAP file) to the same values.
#[test]
fn a_cycle_frame_converts_to_the_recorders_messages() {
    let dir = tempfile::tempdir().unwrap();
    let (record, frame) = one_cycle();
    let r = recorded(&record, dir.path());
    let tool = Config::default().tool().unwrap();
    let scenario = Config::default().scenario().unwrap();
    let (params, labels) = (scenario.controller.params, scenario.labels);
    assert_eq!(labels.controller, "bpnn");
    let m: CycleMessages =
        cycle_messages(&frame, &params, &tool, &labels, 1_000_000, 2, 0.0).unwrap();
    assert_eq!(m.log_time_ns, 1_234_000_000);
    assert_eq!([r.task.len(), r.joints.len(), r.forces.len()], [1, 1, 1]);
    assert_eq!(json(m.task.as_ref().unwrap()), json(&r.task[0]));
    assert_eq!(json(m.joints.as_ref().unwrap()), json(&r.joints[0]));
    assert_eq!(json(&m.forces), json(&r.forces[0]));
    assert_eq!(json(&m.controller), json(&r.controller[0]));
    assert_eq!(json(m.tcp.as_ref().unwrap()), json(&r.tcp[0]));
    assert_eq!(json(m.tf.as_ref().unwrap()), json(&r.tf[0]));
    assert_eq!(json(m.estimates.as_ref().unwrap()), json(&r.estimates[0]));
    assert_eq!(json(&m.looped), json(&r.loop_stats[0]));
    assert_eq!(r.scene.len(), 1);
    assert_eq!(json(m.scene.as_ref().unwrap()), json(&r.scene[0]));
    // Every value is there (none left out): the frame carries them all.
    for (topic, message) in [
        (Topic::Task, json(m.task.as_ref().unwrap())),
        (Topic::Forces, json(&m.forces)),
        (Topic::Controller, json(&m.controller)),
    ] {
        let schema = topic.json_schema();
        let properties = schema["properties"].as_object().unwrap();
        let missing: Vec<_> = properties
            .keys()
            .filter(|k| message.get(k.as_str()).is_none())
            .collect();
        assert!(missing.is_empty(), "{topic:?}: fields left out {missing:?}");
    }
    assert_eq!(json(&m.controller)["kd_beta"], 3.3);
    assert_eq!(json(&m.task.unwrap())["alpha_dot"], 0.19);

    // A stopped daemon's state text, with its reason, as the recorder's.
    let stopped = Record {
        state: State::SafeStop,
        reason: Some(StopReason::Completed),
        status: None,
        ..record
    };
    let frame = CycleFrame {
        state: State::SafeStop as u32,
        reason: StopReason::Completed as u32,
        task_rate: [Real::NAN; 3],
        desired_force: [Real::NAN; 4],
        gains: [Real::NAN; 9],
        friction_feed_forward: [Real::NAN; 4],
        drive_lead: [Real::NAN; 4],
        disturbance: [Real::NAN; 3],
        ..frame
    };
    let dir = tempfile::tempdir().unwrap();
    let r = recorded(&stopped, dir.path());
    let m = cycle_messages(&frame, &params, &tool, &labels, 1_000_000, 2, 0.0).unwrap();
    assert_eq!(json(&m.controller), json(&r.controller[0]));
    assert_eq!(json(&m.forces), json(&r.forces[0]));
    assert_eq!(m.controller.state, "safe-stop (completed)");
    assert!(
        json(&m.controller).get("kp_z").is_none(),
        "a NaN gain is left out"
    );
}

/// What the recorder leaves out, the live view leaves out: the hand-shake
/// states, /joints without feedback, /task without a control step, and
/// /estimates of a law without them.
#[test]
fn cycles_the_recorder_skips_are_skipped() {
    let (_, frame) = one_cycle();
    let tool = Config::default().tool().unwrap();
    let scenario = Config::default().scenario().unwrap();
    let (params, labels) = (scenario.controller.params, scenario.labels);
    for state in [State::Init, State::Ready] {
        let f = CycleFrame {
            state: state as u32,
            ..frame
        };
        assert!(cycle_messages(&f, &params, &tool, &labels, 1_000_000, 0, 0.0).is_none());
    }
    let watchdog = CycleFrame {
        feedback_sequence: 0,
        estimates: [Real::NAN; STRUCTURED],
        commanded: 0,
        command_force: [0.0; 4],
        ..frame
    };
    let m = cycle_messages(&watchdog, &params, &tool, &labels, 1_000_000, 0, 0.0).unwrap();
    assert!(m.joints.is_none() && m.task.is_none() && m.tf.is_none() && m.tcp.is_none());
    assert!(m.estimates.is_none() && m.scene.is_none());
    // No command: the forces left out, as the recorder writes them (the frame says 0).
    assert!(json(&m.forces).get("f1").is_none());
    let stopped = CycleFrame {
        state: State::SafeStop as u32,
        ..frame
    };
    let m = cycle_messages(&stopped, &params, &tool, &labels, 1_000_000, 0, 0.0).unwrap();
    assert!(m.joints.is_some() && m.task.is_none());
}

/// The bar: a daemon (emulator child, 500 Hz) and the monitor on a free
/// loopback port; the Python client negotiates the SDK's subprotocol, sees
/// /joints, /task and /forces advertised with the recording's schemas,
/// subscribes to /joints and validates 100 messages against the advertised
/// schema, with limb lengths in the stroke and times increasing; then the
/// daemon ends and the monitor with it, exit code 0.
#[test]
fn a_foxglove_client_receives_joints_live() {
    let python = python();
    // 500 Hz with a lenient watchdog: a debug build on a loaded machine.
    let (dir, cfg) = dir_with_config(
        "[run]\nrate_hz = 500\n[watchdog]\nfeedback_timeout_periods = 1000\n\
         max_frame_age_periods = 1000\n[recording]\nenabled = false\n",
    );
    let names = unique("fox");
    // Started first: it waits for the daemon's services.
    let mut monitor = Proc::spawn(
        &[
            "monitor",
            "--foxglove",
            "127.0.0.1:0",
            "--prefix",
            &names.prefix,
            "--domain",
            &names.domain,
        ],
        dir.path(),
    );
    let line = monitor.wait_line("ws://");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .unwrap()
        .to_owned();
    let out = dir.path().join("unused.mcap");
    let mut daemon = daemon(&cfg, &names, &out, &["--duration", "6"]);
    let client = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/foxglove_client.py");
    // Foxglove's published SceneUpdate schema, vendored by pm-sim's tests.
    let published =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../pm-sim/tests/foxglove/SceneUpdate.json");
    let report = Command::new(python)
        .arg(&client)
        .args([&url, "100"])
        .arg(&published)
        .output()
        .expect("run foxglove_client.py");
    let stdout = String::from_utf8_lossy(&report.stdout);
    assert!(
        report.status.success(),
        "client failed:\n{stdout}\n{}\nmonitor:\n{}\ndaemon:\n{}",
        String::from_utf8_lossy(&report.stderr),
        monitor.output(),
        daemon.output()
    );
    let report: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or_default()).unwrap();
    assert_eq!(report["subprotocol"], "foxglove.sdk.v1");
    assert!(report["joints"].as_u64().unwrap() >= 100, "{report}");
    assert!(report["scenes"].as_u64().unwrap() >= 5, "{report}");
    assert!(report["controllers"].as_u64().unwrap() >= 20, "{report}");
    // Every message of every served channel validated against its
    // advertised schema, the cycles without a command's included.
    println!("live view: {report}");
    for topic in ["/joints", "/forces", "/controller", "/loop", "/scene"] {
        assert!(
            report["validated"][topic].as_u64().is_some_and(|n| n > 0),
            "{topic}: {report}"
        );
    }
    assert_eq!(daemon.wait_exit().code(), Some(0), "{}", daemon.output());
    let ended = monitor.wait_exit_timeout(WAIT);
    assert_eq!(
        ended.and_then(|s| s.code()),
        Some(0),
        "{}",
        monitor.output()
    );
    assert!(
        monitor.output().contains("the daemon ended"),
        "{}",
        monitor.output()
    );
}
