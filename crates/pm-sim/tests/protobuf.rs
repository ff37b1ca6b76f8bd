//! The protobuf encoding of recordings (`Encoding::Protobuf`): one run
//! recorded both ways reads back the same, value for value, from a smaller
//! file; the descriptors, decoded independently with
//! prost-types, against the JSON Schemas and Foxglove's field numbers;
//! Foxglove's own prost types decode `/tf` and `/scene`; non-finite values
//! and files cut short.

use std::path::{Path, PathBuf};

use pm_core::Params;
use pm_core::control::hybrid::HybridMode;
use pm_sim::record::RunRecorder;
use pm_sim::recording::protobuf::file_descriptor_set;
use pm_sim::recording::{
    Compression, ControllerSample, Encoding, FrameTransform, Quaternion, Recorder, RecorderOptions,
    Recording, SceneUpdate, TaskSample, Time, Topic, Vector3,
};
use pm_sim::scenario::{ControllerKind, GainSet, Preset, RunResult, Scenario, paper_scenario, run};
use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FileDescriptorSet};
use serde_json::Value;

fn options(encoding: Encoding) -> RecorderOptions {
    RecorderOptions {
        encoding,
        ..RecorderOptions::default()
    }
}

/// `a` and `b` message for message by their `Debug` text, which prints
/// every `f64` to the shortest text that reads back the same (so equal
/// text is equal values, `NaN` equal to `NaN`, `-0.0` unequal to `0.0`).
fn assert_same<M: core::fmt::Debug>(topic: &str, a: &[M], b: &[M]) {
    assert_eq!(a.len(), b.len(), "{topic}: message counts");
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        let (x, y) = (format!("{x:?}"), format!("{y:?}"));
        assert_eq!(x, y, "{topic}: message {k} differs");
    }
}

fn assert_recordings_equal(a: &Recording, b: &Recording) {
    assert_same("/task", &a.task, &b.task);
    assert_same("/joints", &a.joints, &b.joints);
    assert_same("/forces", &a.forces, &b.forces);
    assert_same("/controller", &a.controller, &b.controller);
    assert_same("/loop", &a.loop_stats, &b.loop_stats);
    assert_same("/tf", &a.tf, &b.tf);
    assert_same(
        "/reference_rejections",
        &a.reference_rejections,
        &b.reference_rejections,
    );
    assert_same("/parameters", &a.parameters, &b.parameters);
    assert_same("/tcp", &a.tcp, &b.tcp);
    assert_same("/contour", &a.contour, &b.contour);
    assert_same("/estimates", &a.estimates, &b.estimates);
    assert_same("/scene", &a.scene, &b.scene);
    assert_eq!(a.metadata, b.metadata);
    assert_eq!(a.other_topics, b.other_topics);
}

fn file_size(path: &Path) -> u64 {
    std::fs::metadata(path).expect("metadata").len()
}

/// Runs `scenario` once, recording it to every file of `files` with its
/// options at the same time (so every file holds the very same samples).
fn record_at_once(scenario: &Scenario, files: &[(PathBuf, RecorderOptions)]) -> RunResult {
    let mut recorders: Vec<_> = files
        .iter()
        .map(|(path, opts)| RunRecorder::create_with_options(path, scenario, opts).expect("create"))
        .collect();
    let result = run(scenario, |s| {
        for r in &mut recorders {
            r.record(s);
        }
    })
    .expect("run");
    for r in recorders {
        r.finish(&result.metrics).expect("finish");
    }
    result
}

/// The bytes of every message's data in the MCAP file at `path` (the
/// encoding's own size: no record headers, indexes or compression), read
/// with the `mcap` crate's reader, not ours.
fn payload_bytes(path: &Path) -> u64 {
    let bytes = std::fs::read(path).expect("read file");
    mcap::MessageStream::new(&bytes)
        .expect("mcap stream")
        .map(|m| m.expect("message").data.len() as u64)
        .sum()
}

/// One run of the adaptive law (every channel pm-sim writes, `/estimates`
/// too) on the realistic plant, recorded in both encodings at once, with
/// zstd chunks (the default) and without.
///
/// Every channel reads back equal. The messages themselves are 2.9×
/// smaller in protobuf (a double is 9 bytes, not its name and up to 17
/// digits; but this law's NaN gains cost 9 bytes each, where JSON leaves
/// them out);
/// the uncompressed file 2.5× (MCAP's record headers and message indexes
/// are the same in both); with zstd 1.3×: both files then carry the same
/// information, the doubles' mantissas, which no lossless encoding
/// shrinks much further (docs/foxglove.md, *Compact encoding*, has the
/// numbers and the bound).
#[test]
fn one_run_in_both_encodings_reads_back_equal_and_protobuf_is_smaller() {
    let mut scenario = paper_scenario(
        ControllerKind::Adaptive,
        HybridMode::WrenchConsistent,
        Preset::Realistic,
        GainSet::Default,
        Params::paper(),
        1,
    )
    .expect("scenario");
    scenario.duration = 1.0;
    let dir = tempfile::tempdir().expect("temp dir");
    let files = [
        (Encoding::Json, Compression::Zstd),
        (Encoding::Protobuf, Compression::Zstd),
        (Encoding::Json, Compression::None),
        (Encoding::Protobuf, Compression::None),
    ]
    .map(|(encoding, compression)| {
        let path = dir.path().join(format!("{encoding}-{compression:?}.mcap"));
        let opts = RecorderOptions {
            compression,
            ..options(encoding)
        };
        (path, opts)
    });
    let result = record_at_once(&scenario, &files);
    let paths = files.map(|(path, _)| path);

    let from_json = Recording::read(&paths[0]).expect("read json");
    assert_eq!(from_json.task.len(), result.samples.len());
    assert!(!from_json.estimates.is_empty() && !from_json.scene.is_empty());
    for path in &paths[1..] {
        let other = Recording::read(path).expect("read");
        assert_recordings_equal(&from_json, &other);
    }

    let sizes = paths.iter().map(|p| file_size(p)).collect::<Vec<_>>();
    let payloads = paths.iter().map(|p| payload_bytes(p)).collect::<Vec<_>>();
    assert_eq!(
        payloads[0], payloads[2],
        "json payload depends on compression"
    );
    assert_eq!(
        payloads[1], payloads[3],
        "protobuf payload depends on compression"
    );
    let payload = payloads[0] as f64 / payloads[1] as f64;
    println!(
        "message bytes per s: json/protobuf {} / {} ({payload:.2}x)",
        payloads[0], payloads[1]
    );
    assert!(
        payload >= 2.8,
        "protobuf messages only {payload:.2}x smaller"
    );
    let zstd = sizes[0] as f64 / sizes[1] as f64;
    let uncompressed = sizes[2] as f64 / sizes[3] as f64;
    println!(
        "bytes per s at 1 kHz: json/protobuf zstd {} / {} ({zstd:.2}x), uncompressed {} / {} ({uncompressed:.2}x)",
        sizes[0], sizes[1], sizes[2], sizes[3]
    );
    assert!(
        uncompressed >= 2.4,
        "uncompressed protobuf only {uncompressed:.2}x smaller"
    );
    assert!(zstd >= 1.25, "zstd protobuf only {zstd:.2}x smaller");
}

/// The paper's run (§6: the BP-PID on the ideal plant), 2 s recorded in
/// both encodings: its messages are at least 3× smaller in protobuf
/// (issue 24's bar; 3.20× over the 60 s run of docs/foxglove.md), and read
/// back the same.
#[test]
fn the_paper_run_s_messages_are_three_times_smaller_in_protobuf() {
    let mut scenario = paper_scenario(
        ControllerKind::BpNetwork,
        HybridMode::WrenchConsistent,
        Preset::Ideal,
        GainSet::Default,
        Params::paper(),
        1,
    )
    .expect("scenario");
    scenario.duration = 2.0;
    let dir = tempfile::tempdir().expect("temp dir");
    let files = Encoding::ALL.map(|e| (dir.path().join(format!("{e}.mcap")), options(e)));
    record_at_once(&scenario, &files);
    let paths = files.map(|(path, _)| path);
    let [json, protobuf] = paths.each_ref().map(|p| payload_bytes(p));
    let ratio = json as f64 / protobuf as f64;
    println!(
        "paper run, message bytes per s: json/protobuf {} / {} ({ratio:.2}x)",
        json / 2,
        protobuf / 2
    );
    assert!(ratio >= 3.0, "protobuf messages only {ratio:.2}x smaller");
    assert_recordings_equal(
        &Recording::read(&paths[0]).expect("read json"),
        &Recording::read(&paths[1]).expect("read protobuf"),
    );
}

/// Values JSON cannot carry (it writes `null`, read back as NaN) come
/// back from protobuf bit for bit: NaN, both infinities, `-0.0`.
#[test]
fn non_finite_values_and_negative_zero_read_back_bit_for_bit() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("odd.mcap");
    let mut recorder =
        Recorder::create_with_options(&path, &options(Encoding::Protobuf)).expect("create");
    let task = TaskSample {
        t: 0.25,
        z: f64::NAN,
        alpha: f64::INFINITY,
        beta: f64::NEG_INFINITY,
        z_d: -0.0,
        e_z: f64::MIN_POSITIVE,
        e_alpha: f64::MAX,
        ..TaskSample::default()
    };
    let controller =
        ControllerSample::new(0.25, "bpnn", "wrench_consistent", "running".into(), None);
    let tf = FrameTransform {
        timestamp: Time {
            sec: u32::MAX,
            nsec: 999_999_999,
        },
        parent_frame_id: "base".into(),
        child_frame_id: "ü platform".into(),
        translation: Vector3 {
            x: -0.0,
            y: f64::NAN,
            z: 1.0,
        },
        rotation: Quaternion {
            w: 1.0,
            ..Quaternion::default()
        },
    };
    recorder.write(250_000_000, &task).expect("task");
    recorder
        .write(250_000_000, &controller)
        .expect("controller");
    recorder.write(250_000_000, &tf).expect("tf");
    recorder.finish().expect("finish");
    let recording = Recording::read(&path).expect("read");
    let bits = |t: &TaskSample| {
        [
            t.t, t.z, t.alpha, t.beta, t.z_d, t.alpha_d, t.e_z, t.e_alpha,
        ]
        .map(f64::to_bits)
    };
    assert_eq!(recording.task.len(), 1);
    assert_eq!(bits(&recording.task[0]), bits(&task));
    assert_same("/controller", &recording.controller, &[controller]);
    assert!(recording.controller[0].kp_z.is_nan());
    assert_same("/tf", &recording.tf, &[tf]);
    assert_eq!(
        recording.tf[0].translation.x.to_bits(),
        (-0.0_f64).to_bits()
    );
}

/// A killed writer's protobuf file reads, like a JSON one, up to its last
/// complete chunk.
#[test]
fn a_protobuf_file_cut_short_salvages_its_complete_chunks() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("cut.mcap");
    let opts = RecorderOptions {
        flush_interval_ns: 10_000_000,
        ..options(Encoding::Protobuf)
    };
    let mut recorder = Recorder::create_with_options(&path, &opts).expect("create");
    let written: Vec<TaskSample> = (0..5000)
        .map(|k| TaskSample {
            t: f64::from(k) * 1e-3,
            z: 0.7 + f64::from(k) * 1e-6,
            ..TaskSample::default()
        })
        .collect();
    for (k, s) in (0_u64..).zip(&written) {
        recorder.write(k * 1_000_000, s).expect("write");
    }
    recorder.finish().expect("finish");
    let bytes = std::fs::read(&path).expect("read");
    let salvaged = Recording::salvage_bytes(&bytes[..bytes.len() / 2]).expect("salvage");
    assert!(salvaged.damage.is_some());
    let n = salvaged.recording.task.len();
    assert!(1000 < n && n < 4000, "{n} messages salvaged");
    assert_eq!(salvaged.recording.task, written[..n]);
}

/// The protobuf type the JSON Schema `property` is to have (the mapping of
/// `pm_sim::recording::protobuf::pm_descriptor_set`, stated again).
fn expected_type(property: &Value) -> (Type, Label) {
    let (items, label) = match property["type"].as_str() {
        Some("array") => (&property["items"], Label::Repeated),
        _ => (property, Label::Optional),
    };
    let t = match (items["type"].as_str(), items["format"].as_str()) {
        (Some("number"), _) => Type::Double,
        (Some("integer"), Some("uint32")) => Type::Uint32,
        (Some("integer"), Some("int32")) => Type::Int32,
        (Some("integer"), Some("uint64")) => Type::Uint64,
        (Some("integer"), Some("int64")) => Type::Int64,
        (Some("boolean"), _) => Type::Bool,
        (Some("string"), _) => Type::String,
        (Some("object"), _) => Type::Message,
        other => panic!("no protobuf type for {other:?}"),
    };
    (t, label)
}

/// `message` has one field per property of `schema`, in order, numbered
/// from 1, with the property's name and type; nested messages likewise.
fn check_pm_message(message: &DescriptorProto, schema: &Value, path: &str) -> usize {
    let properties = schema["properties"].as_object().expect("properties");
    assert_eq!(message.field.len(), properties.len(), "{path}: field count");
    let mut leaves = 0;
    for ((property, sub), (number, field)) in properties.iter().zip((1..).zip(&message.field)) {
        let at = format!("{path}.{property}");
        assert_eq!(field.name(), property, "{at}: name");
        assert_eq!(field.number(), number, "{at}: number");
        let (t, label) = expected_type(sub);
        assert_eq!((field.r#type(), field.label()), (t, label), "{at}: type");
        if t == Type::Message {
            let nested_name = field.type_name().rsplit('.').next().expect("type name");
            let nested = message
                .nested_type
                .iter()
                .find(|n| n.name() == nested_name)
                .unwrap_or_else(|| panic!("{at}: nested type {nested_name}"));
            leaves += check_pm_message(nested, sub, &at);
        } else {
            leaves += 1;
        }
    }
    leaves
}

fn decode_set(topic: Topic) -> FileDescriptorSet {
    let bytes = file_descriptor_set(topic).expect("descriptor set");
    FileDescriptorSet::decode(bytes.as_slice()).expect("a FileDescriptorSet")
}

/// The message `full_name` (`package.Name`) of `set`.
fn find<'a>(set: &'a FileDescriptorSet, full_name: &str) -> &'a DescriptorProto {
    let (package, name) = full_name.rsplit_once('.').expect("package");
    set.file
        .iter()
        .filter(|f| f.package() == package)
        .flat_map(|f| &f.message_type)
        .find(|m| m.name() == name)
        .unwrap_or_else(|| panic!("{full_name} not in the set"))
}

#[test]
fn pm_descriptors_have_one_field_per_json_schema_property() {
    let mut checked = 0;
    for topic in Topic::ALL {
        if topic.schema_name().starts_with("foxglove.") {
            continue;
        }
        let set = decode_set(topic);
        assert_eq!(set.file.len(), 1, "{}", topic.name());
        let file = &set.file[0];
        assert_eq!(file.syntax(), "proto3");
        assert!(file.dependency.is_empty());
        let message = find(&set, topic.schema_name());
        let leaves = check_pm_message(message, &topic.json_schema(), topic.schema_name());
        if topic == Topic::Estimates {
            // θ̂'s 34 structured parameters and t, in nested messages.
            assert_eq!(leaves, 35);
        }
        checked += 1;
    }
    assert_eq!(checked, Topic::COUNT - 2);
}

/// Foxglove's published field numbers (foxglove-sdk
/// `schemas/proto/foxglove/*.proto`).
#[test]
fn foxglove_descriptors_are_foxglove_s() {
    let fields = |m: &DescriptorProto| -> Vec<(String, i32, String)> {
        m.field
            .iter()
            .map(|f| (f.name().to_owned(), f.number(), f.type_name().to_owned()))
            .collect()
    };
    let owned = |v: &[(&str, i32, &str)]| -> Vec<(String, i32, String)> {
        v.iter()
            .map(|&(n, k, t)| (n.to_owned(), k, t.to_owned()))
            .collect()
    };
    let tf = decode_set(Topic::Tf);
    assert_eq!(
        fields(find(&tf, "foxglove.FrameTransform")),
        owned(&[
            ("timestamp", 1, ".google.protobuf.Timestamp"),
            ("parent_frame_id", 2, ""),
            ("child_frame_id", 3, ""),
            ("translation", 4, ".foxglove.Vector3"),
            ("rotation", 5, ".foxglove.Quaternion"),
        ])
    );
    let timestamp = fields(find(&tf, "google.protobuf.Timestamp"));
    assert_eq!(timestamp, owned(&[("seconds", 1, ""), ("nanos", 2, "")]));
    let scene = decode_set(Topic::Scene);
    assert_eq!(
        fields(find(&scene, "foxglove.SceneUpdate")),
        owned(&[
            ("deletions", 1, ".foxglove.SceneEntityDeletion"),
            ("entities", 2, ".foxglove.SceneEntity"),
        ])
    );
    let entity: Vec<(String, i32)> = fields(find(&scene, "foxglove.SceneEntity"))
        .into_iter()
        .map(|(n, k, _)| (n, k))
        .collect();
    let expected = [
        "timestamp",
        "frame_id",
        "id",
        "lifetime",
        "frame_locked",
        "metadata",
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ];
    assert_eq!(
        entity,
        (1..)
            .zip(expected)
            .map(|(k, n)| (n.to_owned(), k))
            .collect::<Vec<_>>()
    );
    let line = find(&scene, "foxglove.LinePrimitive");
    let indices = line
        .field
        .iter()
        .find(|f| f.name() == "indices")
        .expect("indices");
    assert_eq!((indices.number(), indices.r#type()), (8, Type::Fixed32));
}

/// Every field of the Rust `FrameTransform` and `SceneUpdate` (their JSON
/// Schemas), nested ones too, is a field of Foxglove's descriptor, with
/// `{sec, nsec}` for the `google.protobuf` time types' `{seconds, nanos}`.
#[test]
fn rust_foxglove_types_fit_foxglove_s_descriptors() {
    fn check(set: &FileDescriptorSet, message: &str, schema: &Value, count: &mut usize) {
        let m = find(set, message);
        for (property, sub) in schema["properties"].as_object().expect("properties") {
            let name = match (message, property.as_str()) {
                ("google.protobuf.Timestamp" | "google.protobuf.Duration", "sec") => "seconds",
                ("google.protobuf.Timestamp" | "google.protobuf.Duration", "nsec") => "nanos",
                (_, p) => p,
            };
            let field = m
                .field
                .iter()
                .find(|f| f.name() == name)
                .unwrap_or_else(|| panic!("{message} has no field {name}"));
            *count += 1;
            let items = if sub["type"] == "array" {
                assert_eq!(field.label(), Label::Repeated, "{message}.{name}");
                &sub["items"]
            } else {
                sub
            };
            if items["type"] == "object" {
                check(set, field.type_name().trim_start_matches('.'), items, count);
            }
        }
    }
    let mut count = 0;
    check(
        &decode_set(Topic::Tf),
        "foxglove.FrameTransform",
        &Topic::Tf.json_schema(),
        &mut count,
    );
    check(
        &decode_set(Topic::Scene),
        "foxglove.SceneUpdate",
        &Topic::Scene.json_schema(),
        &mut count,
    );
    assert!(count > 60, "{count} fields checked");
}

/// The recorded `/tf` and `/scene` bytes decode with Foxglove's own
/// (prost-generated) types to the values written.
#[test]
fn foxglove_s_own_types_decode_tf_and_scene() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("fox.mcap");
    let mut recorder =
        Recorder::create_with_options(&path, &options(Encoding::Protobuf)).expect("create");
    let x = pm_core::TaskVector::new(0.7, 0.1, -0.2);
    let ns = 1_234_567_890;
    let pose = pm_core::pose::pose(&x).expect("pose");
    let tf = FrameTransform::platform_in_base(Time::from_nanos(ns), &pose);
    let scene = SceneUpdate::mechanism(
        Time::from_nanos(ns),
        &Params::paper(),
        &pm_core::tool::Tool::default(),
        &x,
    )
    .expect("scene");
    recorder.write(ns, &tf).expect("tf");
    recorder.write(ns, &scene).expect("scene");
    recorder.finish().expect("finish");
    let bytes = std::fs::read(&path).expect("read");
    let mut seen = 0;
    for message in mcap::MessageStream::new(&bytes).expect("mcap") {
        let message = message.expect("message");
        let data = &message.data[..];
        match message.channel.topic.as_str() {
            "/tf" => {
                let fox = foxglove::schemas::FrameTransform::decode(data).expect("decode");
                let stamp = fox.timestamp.expect("timestamp");
                assert_eq!((stamp.sec(), stamp.nsec()), (1, 234_567_890));
                assert_eq!(fox.parent_frame_id, tf.parent_frame_id);
                assert_eq!(fox.child_frame_id, tf.child_frame_id);
                let t = fox.translation.expect("translation");
                assert_eq!(
                    [t.x, t.y, t.z],
                    [tf.translation.x, tf.translation.y, tf.translation.z]
                );
                let r = fox.rotation.expect("rotation");
                let q = &tf.rotation;
                assert_eq!([r.x, r.y, r.z, r.w], [q.x, q.y, q.z, q.w]);
                seen += 1;
            }
            "/scene" => {
                let fox = foxglove::schemas::SceneUpdate::decode(data).expect("decode");
                assert_eq!(fox.entities.len(), scene.entities.len());
                for (f, e) in fox.entities.iter().zip(&scene.entities) {
                    assert_eq!(f.id, e.id);
                    assert_eq!(f.frame_id, e.frame_id);
                    assert_eq!(f.frame_locked, e.frame_locked);
                    assert_eq!(f.spheres.len(), e.spheres.len());
                    assert_eq!(f.texts.len(), e.texts.len());
                    assert_eq!(f.lines.len(), e.lines.len());
                    for (fl, el) in f.lines.iter().zip(&e.lines) {
                        assert_eq!(fl.r#type, el.r#type as i32);
                        assert_eq!(fl.thickness, el.thickness);
                        let points: Vec<[f64; 3]> =
                            fl.points.iter().map(|p| [p.x, p.y, p.z]).collect();
                        let expected: Vec<[f64; 3]> =
                            el.points.iter().map(|p| [p.x, p.y, p.z]).collect();
                        assert_eq!(points, expected);
                        let c = fl.color.as_ref().expect("color");
                        assert_eq!(
                            [c.r, c.g, c.b, c.a],
                            [el.color.r, el.color.g, el.color.b, el.color.a]
                        );
                    }
                    for (ft, et) in f.texts.iter().zip(&e.texts) {
                        assert_eq!(ft.text, et.text);
                        assert_eq!(ft.font_size, et.font_size);
                    }
                }
                seen += 1;
            }
            _ => {}
        }
    }
    assert_eq!(seen, 2);
}
