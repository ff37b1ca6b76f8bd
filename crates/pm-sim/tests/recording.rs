//! MCAP recording: Rust write → Rust read, the same file through the
//! independent Python `mcap` package (tests/read_mcap.py, with JSON Schema
//! validation, and `/scene` against Foxglove's published SceneUpdate
//! schema), files cut short by a killed writer or by truncation, and the
//! schemas against Foxglove's rules and its well-known FrameTransform.

mod common;

use common::python;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::pose::pose;
use pm_core::tool::Tool;
use pm_core::{JointVector, Params, TaskVector};
use pm_sim::recording::{
    ContourSample, ControllerSample, EstimatesSample, ForceSample, FrameTransform, JointSample,
    LoopSample, Message, Recorder, RecorderOptions, Recording, RecordingError, SceneUpdate,
    TaskSample, TcpSample, Time, Topic, json_schema,
};
use serde_json::{Value, json};

/// Everything a test run writes, per channel, with log times.
#[derive(Debug, Default)]
struct Written {
    task: Vec<(u64, TaskSample)>,
    joints: Vec<(u64, JointSample)>,
    forces: Vec<(u64, ForceSample)>,
    controller: Vec<(u64, ControllerSample)>,
    loop_stats: Vec<(u64, LoopSample)>,
    tf: Vec<(u64, FrameTransform)>,
    tcp: Vec<(u64, TcpSample)>,
    contour: Vec<(u64, ContourSample)>,
    estimates: Vec<(u64, EstimatesSample)>,
    scene: Vec<(u64, SceneUpdate)>,
}

impl Written {
    fn messages<M: Clone>(v: &[(u64, M)]) -> Vec<M> {
        v.iter().map(|(_, m)| m.clone()).collect()
    }
}

/// Step `k` (1 ms steps) of the paper's trajectory (eq 44) as if tracked with
/// a small error: every channel's message at that step.
struct Step {
    log_time: u64,
    task: TaskSample,
    joints: JointSample,
    forces: ForceSample,
    controller: ControllerSample,
    loop_stats: LoopSample,
    tf: FrameTransform,
    tcp: TcpSample,
    contour: ContourSample,
    estimates: EstimatesSample,
    scene: SceneUpdate,
}

/// Steps per `/scene` message: its period over the 1 ms step.
const SCENE_STEPS: u64 = pm_sim::recording::SCENE_PERIOD_NS / 1_000_000;

fn step(params: &Params, k: u64) -> Step {
    let t = k as f64 * 1e-3;
    let (s, c) = (2.0 * t).sin_cos();
    let third = core::f64::consts::FRAC_PI_6;
    let x_d = TaskVector::new(0.7 + 0.02 * s, third * s, third * c);
    let x = x_d + TaskVector::new(1e-5 * c, -2e-4 * s, 3e-4 * c);
    let x_dot = TaskVector::new(0.04 * c, 2.0 * third * c, -2.0 * third * s);
    let limbs = inverse_kinematics(params, &x).expect("reachable pose");
    let limbs_d = inverse_kinematics(params, &x_d).expect("reachable pose");
    let rates = JointVector::new(0.01 * c, -0.02 * s, 0.03 * c, -0.04 * s);
    let tau = JointVector::new(40.0 + s, 45.0 - c, 41.0 + 2.0 * s, 44.0);
    let gamma = tau + JointVector::repeat(0.5 * c);
    let measured = gamma * 0.99;
    let log_time = Time::from_secs_f64(t).as_nanos();
    Step {
        log_time,
        task: TaskSample::new(t, &x, &x_d, &x_dot),
        joints: JointSample::new(t, &limbs.lengths, &limbs_d.lengths, &rates),
        forces: ForceSample::new(t, &gamma, &tau, &measured),
        controller: ControllerSample {
            t,
            controller: "bpnn".into(),
            mode: "wrench_consistent".into(),
            state: if k == 0 { "starting" } else { "running" }.into(),
            kp_z: 8700.0 * (0.5 + 0.1 * s),
            ki_z: 8700.0 * 0.01,
            kd_z: 8700.0 * 0.02,
            kp_alpha: 300.0 * 0.4,
            ki_alpha: 300.0 * 0.02,
            kd_alpha: 300.0 * (0.1 + 0.01 * c),
            kp_beta: 70.0 * 0.3,
            ki_beta: 70.0 * 0.05,
            kd_beta: 70.0 * 0.2,
            friction_f1: 40.0 * 0.01 * c + 15.0,
            friction_f2: -15.0 * s,
            friction_f3: 16.5,
            friction_f4: -14.0 + c,
            drive_lead_f1: 0.2 * s,
            drive_lead_f2: -0.1 * c,
            drive_lead_f3: 0.0,
            drive_lead_f4: 0.05,
            disturbance_z: 3.0 + s,
            disturbance_alpha: -0.4 * c,
            disturbance_beta: 0.25,
        },
        loop_stats: LoopSample {
            t,
            cycle: k,
            period_ns: 1_000_000 + (k % 7) * 1000,
            jitter_ns: (k % 7) as i64 * 1000 - 3000,
            compute_ns: 20_000 + k % 13,
            latency_ns: 35_000 + k % 11,
            overruns: k / 500,
        },
        tf: FrameTransform::platform_in_base(Time::from_nanos(log_time), &pose(&x).expect("pose")),
        tcp: TcpSample::new(t, &Tool::default(), &x, &x_d),
        contour: ContourSample {
            t,
            phase_d: 2.0 * t,
            phase: 2.0 * t - 1e-4 * c,
            contour: 3e-6 * (1.0 + s * s),
            deviation: -2e-6 * s,
        },
        estimates: EstimatesSample::new(
            t,
            &pm_core::regressor::StructuredVector::from_fn(|j, _| (j + 1) as f64 * (1.0 + 0.1 * s)),
        ),
        scene: SceneUpdate::mechanism(Time::from_nanos(log_time), params, &Tool::default(), &x)
            .expect("reachable pose"),
    }
}

/// Steps `range` of [`step`], per channel (`/controller` and `/estimates`
/// every 10th step, `/scene` every [`SCENE_STEPS`]th).
fn generate(range: core::ops::Range<u64>) -> Written {
    let params = Params::paper();
    let mut written = Written::default();
    for k in range {
        let s = step(&params, k);
        let t = s.log_time;
        if k % 10 == 0 {
            written.controller.push((t, s.controller));
            written.estimates.push((t, s.estimates));
        }
        if k.is_multiple_of(SCENE_STEPS) {
            written.scene.push((t, s.scene));
        }
        written.task.push((t, s.task));
        written.joints.push((t, s.joints));
        written.forces.push((t, s.forces));
        written.loop_stats.push((t, s.loop_stats));
        written.tf.push((t, s.tf));
        written.tcp.push((t, s.tcp));
        written.contour.push((t, s.contour));
    }
    written
}

/// Writes the steps of `written` (generated from step 0) through `recorder`
/// in time order, calling `after_step` with the step number after each;
/// `/scene` when [`Recorder::is_due`] says so, which must be every
/// [`SCENE_STEPS`]th step.
fn write_steps(
    recorder: &mut Recorder,
    written: &Written,
    mut after_step: impl FnMut(&mut Recorder, usize),
) {
    for k in 0..written.task.len() {
        let (t, task) = &written.task[k];
        recorder.write(*t, task).expect("write");
        recorder.write(*t, &written.joints[k].1).expect("write");
        recorder.write(*t, &written.forces[k].1).expect("write");
        if k % 10 == 0 {
            recorder
                .write(*t, &written.controller[k / 10].1)
                .expect("write");
            recorder
                .write(*t, &written.estimates[k / 10].1)
                .expect("write");
        }
        recorder.write(*t, &written.loop_stats[k].1).expect("write");
        recorder.write(*t, &written.tf[k].1).expect("write");
        recorder.write(*t, &written.tcp[k].1).expect("write");
        recorder.write(*t, &written.contour[k].1).expect("write");
        let due = recorder.is_due(Topic::Scene, *t);
        assert_eq!(due, (k as u64).is_multiple_of(SCENE_STEPS), "step {k}");
        if due {
            let scene = &written.scene[k / SCENE_STEPS as usize].1;
            recorder.write(*t, scene).expect("write");
        }
        after_step(recorder, k);
    }
}

fn metrics() -> BTreeMap<String, String> {
    BTreeMap::from([
        (
            "joint_rms_1_5".to_string(),
            "[1e-6, 2e-6, 3e-6, 4e-6]".to_string(),
        ),
        ("stable".to_string(), "true".to_string()),
    ])
}

fn assert_recording_equals(recording: &Recording, written: &Written) {
    assert_eq!(recording.task, Written::messages(&written.task));
    assert_eq!(recording.joints, Written::messages(&written.joints));
    assert_eq!(recording.forces, Written::messages(&written.forces));
    assert_eq!(recording.controller, Written::messages(&written.controller));
    assert_eq!(recording.loop_stats, Written::messages(&written.loop_stats));
    assert_eq!(recording.tf, Written::messages(&written.tf));
    assert_eq!(recording.tcp, Written::messages(&written.tcp));
    assert_eq!(recording.contour, Written::messages(&written.contour));
    assert_eq!(recording.estimates, Written::messages(&written.estimates));
    assert_eq!(recording.scene, Written::messages(&written.scene));
}

#[test]
fn rust_round_trip_keeps_every_value() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("run.mcap");
    let options = RecorderOptions {
        chunk_size: 64 * 1024,
        ..RecorderOptions::default()
    };
    let mut recorder = Recorder::create_with_options(&path, &options).expect("create");
    let written = generate(0..2000);
    write_steps(&mut recorder, &written, |_, _| {});
    recorder
        .write_metadata("metrics", metrics())
        .expect("metadata");
    let summary = recorder.finish().expect("finish");

    let recording = Recording::read(&path).expect("read");
    assert_recording_equals(&recording, &written);
    assert_eq!(recording.metadata.len(), 1);
    assert_eq!(recording.metadata[0].name, "metrics");
    assert_eq!(recording.metadata[0].entries, metrics());
    assert!(recording.other_topics.is_empty());
    for topic in Topic::ALL {
        assert_eq!(
            summary.messages_per_topic[topic as usize],
            recording.len(topic) as u64,
            "{topic:?}"
        );
    }
    assert_eq!(recording.scene.len(), 100);
    assert_eq!(summary.messages, 2000 * 7 + 2 * 200 + 100);
    assert!(summary.chunks > 3, "{summary:?}");
    assert_eq!(summary.metadata, 1);
}

fn topic_expectation<M: Message>(messages: &[(u64, M)], count: usize) -> (String, Value) {
    let messages: Vec<Value> = messages
        .iter()
        .map(|(log_time, m)| json!({"log_time": log_time, "data": m}))
        .collect();
    (
        M::TOPIC.name().to_string(),
        json!({"schema": M::TOPIC.schema_name(), "count": count, "messages": messages}),
    )
}

/// What tests/read_mcap.py is to expect besides the messages.
struct Expect {
    /// A finished file (else read linearly up to the damage).
    complete: bool,
    /// The metadata records of a finished file.
    metadata: Value,
    /// Compare `/tf` with `/task` (both written every step).
    check_pose: bool,
}

/// Runs tests/read_mcap.py on `file`, expecting the first
/// `counts(topic, written)` messages written per topic; returns its report.
fn read_with_python(
    file: &Path,
    written: &Written,
    counts: impl Fn(Topic, usize) -> usize,
    expect: &Expect,
) -> Value {
    let topics: serde_json::Map<String, Value> = [
        topic_expectation(&written.task, counts(Topic::Task, written.task.len())),
        topic_expectation(&written.joints, counts(Topic::Joints, written.joints.len())),
        topic_expectation(&written.forces, counts(Topic::Forces, written.forces.len())),
        topic_expectation(
            &written.controller,
            counts(Topic::Controller, written.controller.len()),
        ),
        topic_expectation(
            &written.loop_stats,
            counts(Topic::Loop, written.loop_stats.len()),
        ),
        topic_expectation(&written.tf, counts(Topic::Tf, written.tf.len())),
        // The daemon's steering topics: registered, empty in a simulation.
        topic_expectation::<pm_sim::recording::ReferenceRejectionSample>(&[], 0),
        topic_expectation::<pm_sim::recording::ParameterSample>(&[], 0),
        topic_expectation(&written.tcp, counts(Topic::Tcp, written.tcp.len())),
        topic_expectation(
            &written.contour,
            counts(Topic::Contour, written.contour.len()),
        ),
        topic_expectation(
            &written.estimates,
            counts(Topic::Estimates, written.estimates.len()),
        ),
        topic_expectation(&written.scene, counts(Topic::Scene, written.scene.len())),
        // `pm-sim path`'s topic: registered, empty in this run.
        topic_expectation::<pm_sim::recording::PathSample>(&[], 0),
    ]
    .into_iter()
    .collect();
    let expect = json!({
        "complete": expect.complete,
        "topics": topics,
        "metadata": expect.metadata,
        "check_pose": expect.check_pose,
        "tool_length": Tool::default().length(),
        "published": {"/scene": foxglove_scene_schema()},
    });
    let expect_path = file.with_extension("expect.json");
    std::fs::write(&expect_path, serde_json::to_vec(&expect).expect("json")).expect("write");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_mcap.py");
    let out = Command::new(python())
        .arg(&script)
        .arg(file)
        .arg(&expect_path)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "read_mcap.py failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).expect("report");
    println!("python report: {report}");
    report
}

/// Foxglove's published SceneUpdate JSON Schema, vendored (MIT).
fn foxglove_scene_schema() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/foxglove/SceneUpdate.json")
}

/// Expectations for a file cut short.
const TRUNCATED: Expect = Expect {
    complete: false,
    metadata: Value::Null,
    check_pose: true,
};

#[test]
fn python_mcap_reads_and_validates_the_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("run.mcap");
    let mut recorder = Recorder::create(&path).expect("create");
    let written = generate(0..1500);
    write_steps(&mut recorder, &written, |_, _| {});
    recorder
        .write_metadata("metrics", metrics())
        .expect("metadata");
    recorder.finish().expect("finish");
    let expect = Expect {
        complete: true,
        metadata: json!({"metrics": metrics()}),
        check_pose: true,
    };
    let report = read_with_python(&path, &written, |_, n| n, &expect);
    assert_eq!(report["validated"], json!(1500 * 7 + 2 * 150 + 75));
    assert_eq!(report["published_validated"], json!(75));
    assert_eq!(report["absent"], json!(0));
    assert_eq!(report["counts"]["/controller"], json!(150));
}

/// JSON has no NaN: non-finite values are left out of the message (the
/// schema requires every field but the numbers), read back as NaN by the
/// Rust reader; Python's `jsonschema` validates the message as written.
#[test]
fn non_finite_values_are_left_out_of_json_and_nan_when_read() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("nan.mcap");
    let mut recorder = Recorder::create(&path).expect("create");
    let diverged = TaskSample {
        t: 0.25,
        z: f64::NAN,
        alpha: f64::INFINITY,
        beta: f64::NEG_INFINITY,
        ..TaskSample::default()
    };
    recorder.write(250_000_000, &diverged).expect("write");
    recorder.finish().expect("finish");

    let read = Recording::read(&path).expect("read");
    let back = &read.task[0];
    assert!(back.z.is_nan() && back.alpha.is_nan() && back.beta.is_nan());
    assert_eq!(back.t, 0.25);
    assert_eq!(back.e_z, 0.0);
    let raw = serde_json::to_value(&diverged).expect("json");
    for absent in ["z", "alpha", "beta"] {
        assert!(raw.get(absent).is_none(), "{absent} in {raw}");
    }
    assert_eq!(raw["e_z"], json!(0.0));
    // A `null` (files written before the rule) reads as NaN too; a field
    // that is not a number may not be left out.
    let old: TaskSample = serde_json::from_value(json!({"t": 0.5, "z": null})).expect("null");
    assert!(old.z.is_nan() && old.alpha.is_nan() && old.t == 0.5);
    let no_name = serde_json::from_value::<pm_sim::recording::ControllerSample>(json!({"t": 0.5}));
    assert!(
        no_name.is_err_and(|e| e.to_string().contains("missing field `controller`")),
        "a missing string field"
    );
    // A pose that is no pose has no tool tip: every `/tcp` value but t is NaN.
    let home = TaskVector::new(0.7, 0.0, 0.0);
    let lost = TcpSample::new(
        0.25,
        &Tool::default(),
        &TaskVector::new(f64::NAN, 0.0, 0.0),
        &home,
    );
    assert_eq!(lost.t, 0.25);
    assert!(
        [
            lost.x,
            lost.y,
            lost.z,
            lost.x_d,
            lost.y_d,
            lost.z_d,
            lost.tip_error,
            lost.axis_error
        ]
        .iter()
        .all(|v| v.is_nan()),
        "{lost:?}"
    );

    let written = Written {
        task: vec![(250_000_000, diverged)],
        ..Written::default()
    };
    let expect = Expect {
        complete: true,
        metadata: json!({}),
        check_pose: false,
    };
    let report = read_with_python(&path, &written, |_, n| n, &expect);
    assert_eq!(report["absent"], json!(3));
}

/// The child half of `killed_writer_leaves_a_file_readable_to_its_last_chunk`:
/// runs only when started by it (with `PM_SIM_KILL_TEST_FILE` set).
#[test]
#[ignore = "helper process, started by killed_writer_leaves_a_file_readable_to_its_last_chunk"]
fn kill_test_child_writer() {
    let Some(path) = std::env::var_os("PM_SIM_KILL_TEST_FILE") else {
        return;
    };
    // Chunks reach the file only on flush(): 3 flushed batches of 100 steps,
    // then 50 steps that are still in memory when the process is killed.
    let options = RecorderOptions {
        chunk_size: 1 << 30,
        flush_interval_ns: u64::MAX,
        ..RecorderOptions::default()
    };
    let mut recorder = Recorder::create_with_options(&path, &options).expect("create");
    write_steps(&mut recorder, &generate(0..350), |recorder, k| {
        if (k + 1) % 100 == 0 && k < 300 {
            recorder.flush().expect("flush");
        }
    });
    println!("PM_SIM_CHILD_READY");
    // Wait, without a timer, to be killed; the parent never closes stdin.
    let _ = std::io::stdin().lines().next();
}

#[test]
fn killed_writer_leaves_a_file_readable_to_its_last_chunk() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("killed.mcap");
    let mut child = Command::new(std::env::current_exe().expect("test binary"))
        .args([
            "--exact",
            "kill_test_child_writer",
            "--ignored",
            "--nocapture",
        ])
        .env("PM_SIM_KILL_TEST_FILE", &path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn child");
    let stdout = child.stdout.take().expect("child stdout");
    let ready = BufReader::new(stdout)
        .lines()
        .map_while(Result::ok)
        .any(|line| line.contains("PM_SIM_CHILD_READY"));
    assert!(ready, "the child did not get ready");
    child.kill().expect("kill the child"); // SIGKILL: no destructor runs
    let status = child.wait().expect("wait");
    assert!(!status.success());

    // The strict reader refuses the file; salvage recovers the flushed steps.
    assert!(matches!(
        Recording::read(&path),
        Err(RecordingError::Mcap(_))
    ));
    let salvaged = Recording::salvage(&path).expect("salvage");
    let recording = &salvaged.recording;
    println!(
        "killed writer: {} of 350 steps survive ({} /task, {} /controller), damage: {:?}",
        recording.task.len(),
        recording.task.len(),
        recording.controller.len(),
        salvaged.damage
    );
    assert!(salvaged.damage.is_some());
    assert_recording_equals(recording, &generate(0..300));

    let report = read_with_python(
        &path,
        &generate(0..350),
        |topic, _| match topic {
            Topic::Controller | Topic::Estimates => 30,
            Topic::Scene => 15,
            _ => 300,
        },
        &TRUNCATED,
    );
    assert_eq!(report["counts"]["/task"], json!(300));
    assert!(report["error"].is_string());
}

/// Cutting a finished file anywhere loses exactly the chunks not wholly
/// before the cut: checked against the chunk boundaries in the file's own
/// summary (an index independent of the linear reading).
#[test]
fn truncated_copies_yield_every_complete_chunk() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("full.mcap");
    let options = RecorderOptions {
        chunk_size: 1 << 30,
        flush_interval_ns: u64::MAX,
        ..RecorderOptions::default()
    };
    let steps_per_chunk = 40;
    let mut recorder = Recorder::create_with_options(&path, &options).expect("create");
    let written = generate(0..400);
    write_steps(&mut recorder, &written, |recorder, k| {
        if (k + 1) % steps_per_chunk == 0 {
            recorder.flush().expect("flush");
        }
    });
    let summary = recorder.finish().expect("finish");
    let bytes = std::fs::read(&path).expect("read");
    let index = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("has one");
    let chunk_ends: Vec<usize> = index
        .chunk_indexes
        .iter()
        .map(|c| (c.chunk_start_offset + c.chunk_length) as usize)
        .collect();
    // The first chunk holds the schemas and channels only.
    assert_eq!(chunk_ends.len() as u32, summary.chunks);
    assert_eq!(chunk_ends.len(), 1 + 400 / steps_per_chunk);

    let mut cuts = Vec::new();
    for pair in chunk_ends.windows(2) {
        let (end, next_end) = (pair[0], pair[1]);
        cuts.extend([end - 1, end, end + 1, (end + next_end) / 2, next_end - 1]);
    }
    for cut in cuts {
        let complete_chunks = chunk_ends.iter().filter(|&&end| end <= cut).count();
        let steps = steps_per_chunk * complete_chunks.saturating_sub(1);
        let salvaged = Recording::salvage_bytes(&bytes[..cut]).expect("salvage");
        assert!(salvaged.damage.is_some(), "cut at {cut}");
        assert_eq!(salvaged.recording.task.len(), steps, "cut at {cut}");
        assert_eq!(
            salvaged.recording.task,
            Written::messages(&written.task[..steps]),
            "cut at {cut}"
        );
        assert_eq!(salvaged.recording.controller.len(), steps.div_ceil(10));
        assert_eq!(salvaged.recording.estimates.len(), steps.div_ceil(10));
        assert_eq!(
            salvaged.recording.scene.len(),
            steps.div_ceil(SCENE_STEPS as usize)
        );
    }

    // The same for Python at a cut in the middle of the sixth data chunk.
    let cut = (chunk_ends[5] + chunk_ends[6]) / 2;
    let truncated = dir.path().join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..cut]).expect("write");
    let steps = 5 * steps_per_chunk;
    let report = read_with_python(
        &truncated,
        &written,
        |topic, _| match topic {
            Topic::Controller | Topic::Estimates => steps / 10,
            Topic::Scene => steps / SCENE_STEPS as usize,
            _ => steps,
        },
        &TRUNCATED,
    );
    println!(
        "truncated at byte {cut} of {}: {} of 400 steps survive",
        bytes.len(),
        report["counts"]["/task"]
    );
}

#[test]
fn dropping_an_unfinished_recorder_finishes_the_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("dropped.mcap");
    {
        let mut recorder = Recorder::create(&path).expect("create");
        write_steps(&mut recorder, &generate(0..10), |_, _| {});
    }
    let bytes = std::fs::read(&path).expect("read");
    assert!(mcap::Summary::read(&bytes).expect("summary").is_some());
    assert_eq!(
        Recording::from_bytes(&bytes).expect("complete").task.len(),
        10
    );
}

#[test]
fn creating_in_a_missing_directory_names_the_path() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("missing/run.mcap");
    match Recorder::create(&path) {
        Err(RecordingError::Io { path: p, .. }) => assert_eq!(p, path),
        other => panic!("expected an I/O error, got {other:?}"),
    }
}

/// A file of another writer: a known topic with a foreign schema is refused,
/// an unknown topic is counted and skipped.
#[test]
fn foreign_channels_are_refused_or_skipped() {
    let write = |topic: &str, schema: &str| {
        let mut out = std::io::Cursor::new(Vec::new());
        {
            let mut writer = mcap::Writer::new(&mut out).expect("writer");
            let schema_id = writer
                .add_schema(schema, "jsonschema", b"{}")
                .expect("schema");
            let channel = writer
                .add_channel(schema_id, topic, "json", &BTreeMap::new())
                .expect("channel");
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: 0,
                log_time: 0,
                publish_time: 0,
            };
            writer
                .write_to_known_channel(&header, b"{\"x\": 1}")
                .expect("write");
            writer.finish().expect("finish");
        }
        out.into_inner()
    };
    match Recording::from_bytes(&write("/task", "other.Task")) {
        Err(RecordingError::ChannelMismatch {
            topic,
            expected,
            schema,
            ..
        }) => {
            assert_eq!(
                (topic.as_str(), expected, schema.as_str()),
                ("/task", "pm.Task", "other.Task")
            );
        }
        other => panic!("expected ChannelMismatch, got {other:?}"),
    }
    let recording = Recording::from_bytes(&write("/imu", "sensor.Imu")).expect("read");
    assert!(recording.is_empty());
    assert_eq!(
        recording.other_topics,
        BTreeMap::from([("/imu".to_string(), 1)])
    );
    assert!(matches!(
        Recording::from_bytes(&write("/task", "pm.Task")),
        Err(RecordingError::Json { .. })
    ));
}

/// The shape of a JSON Schema as (property path, type) pairs.
fn shape(schema: &Value, prefix: &str, out: &mut Vec<(String, String)>) {
    let properties = schema["properties"].as_object().expect("properties");
    for (name, field) in properties {
        let path = format!("{prefix}{name}");
        let kind = field["type"].as_str().unwrap_or("<none>").to_string();
        out.push((path.clone(), kind.clone()));
        if kind == "object" {
            shape(field, &format!("{path}."), out);
        }
    }
}

/// `/tf` has the field layout of Foxglove's well-known schema
/// (foxglove-sdk schemas/jsonschema/FrameTransform.json), typed alike.
#[test]
fn frame_transform_schema_has_foxglove_layout() {
    let mut got = Vec::new();
    shape(&json_schema::<FrameTransform>(), "", &mut got);
    let foxglove = [
        ("timestamp", "object"),
        ("timestamp.sec", "integer"),
        ("timestamp.nsec", "integer"),
        ("parent_frame_id", "string"),
        ("child_frame_id", "string"),
        ("translation", "object"),
        ("translation.x", "number"),
        ("translation.y", "number"),
        ("translation.z", "number"),
        ("rotation", "object"),
        ("rotation.x", "number"),
        ("rotation.y", "number"),
        ("rotation.z", "number"),
        ("rotation.w", "number"),
    ];
    let want: Vec<(String, String)> = foxglove
        .iter()
        .map(|(p, t)| (p.to_string(), t.to_string()))
        .collect();
    assert_eq!(got, want);
    assert_eq!(Topic::Tf.schema_name(), "foxglove.FrameTransform");
}

/// Every channel: named scalars only (no arrays), all documented, the names
/// the daemon and the Python package rely on.
#[test]
fn signal_schemas_are_named_documented_scalars() {
    let expected_fields: [(Topic, &[&str]); 7] = [
        (
            Topic::Task,
            &[
                "t",
                "z",
                "alpha",
                "beta",
                "z_d",
                "alpha_d",
                "beta_d",
                "e_z",
                "e_alpha",
                "e_beta",
                "z_dot",
                "alpha_dot",
                "beta_dot",
            ],
        ),
        (
            Topic::Joints,
            &[
                "t", "d1", "d2", "d3", "d4", "d1_d", "d2_d", "d3_d", "d4_d", "e1", "e2", "e3",
                "e4", "v1", "v2", "v3", "v4",
            ],
        ),
        (
            Topic::Forces,
            &[
                "t", "f1", "f2", "f3", "f4", "f1_d", "f2_d", "f3_d", "f4_d", "f1_meas", "f2_meas",
                "f3_meas", "f4_meas",
            ],
        ),
        (
            Topic::Controller,
            &[
                "t",
                "controller",
                "mode",
                "state",
                "kp_z",
                "ki_z",
                "kd_z",
                "kp_alpha",
                "ki_alpha",
                "kd_alpha",
                "kp_beta",
                "ki_beta",
                "kd_beta",
                "friction_f1",
                "friction_f2",
                "friction_f3",
                "friction_f4",
                "drive_lead_f1",
                "drive_lead_f2",
                "drive_lead_f3",
                "drive_lead_f4",
                "disturbance_z",
                "disturbance_alpha",
                "disturbance_beta",
            ],
        ),
        (
            Topic::Loop,
            &[
                "t",
                "cycle",
                "period_ns",
                "jitter_ns",
                "compute_ns",
                "latency_ns",
                "overruns",
            ],
        ),
        (
            Topic::Tcp,
            &[
                "t",
                "x",
                "y",
                "z",
                "x_d",
                "y_d",
                "z_d",
                "tip_error",
                "axis_error",
            ],
        ),
        (
            Topic::Contour,
            &["t", "phase_d", "phase", "contour", "deviation"],
        ),
    ];
    for (topic, fields) in expected_fields {
        let schema = topic.json_schema();
        assert_eq!(schema["title"], topic.schema_name());
        let properties = schema["properties"].as_object().expect("properties");
        let names: Vec<&str> = properties.keys().map(String::as_str).collect();
        assert_eq!(names, fields, "{topic:?}");
        for (name, field) in properties {
            let kind = field["type"].as_str().expect("one scalar type");
            assert!(
                ["number", "integer", "string"].contains(&kind),
                "{topic:?}.{name}: {kind}"
            );
            assert!(field["description"].as_str().is_some_and(|d| !d.is_empty()));
        }
        // Every field required but the numbers (left out without a value).
        let required: Vec<&str> = schema["required"]
            .as_array()
            .expect("required")
            .iter()
            .map(|r| r.as_str().expect("a name"))
            .collect();
        let not_numbers: Vec<&str> = properties
            .iter()
            .filter(|(_, f)| f["type"] != "number")
            .map(|(name, _)| name.as_str())
            .collect();
        assert_eq!(required, not_numbers, "{topic:?}");
        assert_eq!(schema["additionalProperties"], json!(false), "{topic:?}");
    }
    for topic in Topic::ALL {
        assert_eq!(Topic::from_name(topic.name()), Some(topic));
    }
    assert_eq!(Topic::from_name("/nope"), None);
}

/// The quaternion of `platform_in_base` rotates like `R = Rot(x, α) Rot(y, β)`
/// and equals `q_x(α) q_y(β)` (SPEC §1).
#[test]
fn frame_transform_is_the_platform_pose() {
    let x = TaskVector::new(0.72, 0.4, -0.3);
    let p = pose(&x).expect("pose");
    let tf = FrameTransform::platform_in_base(Time::from_secs_f64(1.25), &p);
    assert_eq!(
        tf.timestamp,
        Time {
            sec: 1,
            nsec: 250_000_000
        }
    );
    assert_eq!(
        (tf.parent_frame_id.as_str(), tf.child_frame_id.as_str()),
        ("base", "platform")
    );
    assert_eq!(
        [tf.translation.x, tf.translation.y, tf.translation.z],
        [p.position[0], p.position[1], p.position[2]]
    );
    let (a, b) = (x[1] / 2.0, x[2] / 2.0);
    let q = &tf.rotation;
    let want = [
        a.sin() * b.cos(),
        a.cos() * b.sin(),
        a.sin() * b.sin(),
        a.cos() * b.cos(),
    ];
    let sign = if q.w >= 0.0 { 1.0 } else { -1.0 };
    for (got, want) in [q.x, q.y, q.z, q.w].into_iter().zip(want) {
        assert!((got - sign * want).abs() < 1e-14, "{q:?}");
    }
    let unit =
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z));
    let v = nalgebra::Vector3::new(0.3, -0.2, 0.5);
    assert!((unit * v - p.rotation * v).amax() < 1e-14);
}

#[test]
fn time_conversions() {
    assert_eq!(
        Time::from_secs_f64(1.5),
        Time {
            sec: 1,
            nsec: 500_000_000
        }
    );
    assert_eq!(Time::from_secs_f64(1e-3).as_nanos(), 1_000_000);
    assert_eq!(Time::from_secs_f64(-1.0).as_nanos(), 0);
    assert_eq!(Time::from_secs_f64(f64::NAN).as_nanos(), 0);
    assert_eq!(
        Time::from_nanos(4_999_999_999),
        Time {
            sec: 4,
            nsec: 999_999_999
        }
    );
    assert_eq!(
        Time::from_nanos(123_456_789_012).as_nanos(),
        123_456_789_012
    );
    assert_eq!(Time::from_nanos(u64::MAX).sec, u32::MAX);
}

/// `/estimates`' field paths are the structured parameters' names (less
/// the `.inertia` level), each θ entry in its own field, and the sample
/// reads back to the same θ.
#[test]
fn estimates_fields_are_the_structured_parameters() {
    use pm_core::regressor::{STRUCTURED, StructuredVector};
    let names = pm_sim::identification::structured_names();
    assert_eq!(names.len(), STRUCTURED);
    let mut leaves = Vec::new();
    shape(&json_schema::<EstimatesSample>(), "", &mut leaves);
    let numbers: Vec<&String> = leaves
        .iter()
        .filter(|(path, kind)| kind == "number" && path != "t")
        .map(|(path, _)| path)
        .collect();
    assert_eq!(numbers.len(), STRUCTURED);
    for (j, name) in names.iter().enumerate() {
        let mut theta = StructuredVector::zeros();
        theta[j] = 1.0;
        let sample = EstimatesSample::new(0.5, &theta);
        assert_eq!(sample.theta(), theta);
        let value = serde_json::to_value(&sample).expect("json");
        let set: Vec<&&String> = numbers
            .iter()
            .filter(|path| {
                let v = path.split('.').fold(&value, |v, key| &v[key]);
                v.as_f64() == Some(1.0)
            })
            .collect();
        assert_eq!(set.len(), 1, "θ[{j}] in {set:?}");
        assert_eq!(&set[0].replace(".inertia", ""), name, "θ[{j}]");
    }
}
