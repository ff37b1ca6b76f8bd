//! `/scene` (`foxglove.SceneUpdate`): the drawing against the kinematics it
//! comes from, its ids, frames and colours, the schema the recorder
//! registers against Foxglove's published one (vendored in
//! `tests/foxglove/`, which must also reject a malformed scene), the rate
//! of a real run's scenes, and the repository's Foxglove layout
//! (`docs/foxglove/layout.json`) against the recording's schemas.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::python;
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::pose::pose;
use pm_core::tool::{Tool, tool_tip};
use pm_core::{LIMBS, Params, TaskVector, Vec3};
use pm_sim::recording::scene::{Color, SceneEntity};
use pm_sim::recording::{
    BASE_FRAME, FrameTransform, PLATFORM_FRAME, Recording, SCENE_PERIOD_NS, SceneUpdate, Time,
    Topic,
};
use rand::{Rng, SeedableRng};
use serde_json::{Value, json};

/// The SPEC §6 test poses and seeded random ones across the workspace.
fn poses() -> Vec<TaskVector> {
    let mut poses = vec![
        TaskVector::new(0.7, 0.0, 0.0),
        TaskVector::new(0.7, 0.3, -0.2),
        TaskVector::new(0.72, core::f64::consts::FRAC_PI_6, 0.0),
        TaskVector::new(0.7, 0.0, core::f64::consts::FRAC_PI_6),
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(24);
    for _ in 0..40 {
        poses.push(TaskVector::new(
            rng.random_range(0.6..0.8),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
        ));
    }
    poses
}

fn tool() -> Tool {
    Tool::new(0.25).expect("a valid tool")
}

fn scene(x: &TaskVector) -> SceneUpdate {
    SceneUpdate::mechanism(Time::from_secs_f64(1.5), &Params::paper(), &tool(), x)
        .expect("a reachable pose")
}

fn entity<'a>(scene: &'a SceneUpdate, id: &str) -> &'a SceneEntity {
    let found: Vec<&SceneEntity> = scene.entities.iter().filter(|e| e.id == id).collect();
    assert_eq!(found.len(), 1, "entity {id}");
    found[0]
}

fn vec3(x: f64, y: f64, z: f64) -> Vec3 {
    Vec3::new(x, y, z)
}

/// `p` in the platform frame mapped into the base frame by `tf`.
fn through(tf: &FrameTransform, p: &Vec3) -> Vec3 {
    let q = &tf.rotation;
    let q =
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z));
    let t = &tf.translation;
    q * p + vec3(t.x, t.y, t.z)
}

/// Each limb is drawn from its base joint to its platform joint as inverse
/// kinematics gives them, and the drawn segment is as long as the limb
/// length inverse kinematics computes; limbs 1 and 3 stay in x = 0 (SPEC §2).
#[test]
fn limbs_are_drawn_between_the_inverse_kinematics_joint_points() {
    let params = Params::paper();
    for x in poses() {
        let limbs = inverse_kinematics(&params, &x).expect("reachable");
        let scene = scene(&x);
        for i in 0..LIMBS {
            let limb = entity(&scene, &format!("limb{}", i + 1));
            assert_eq!(limb.frame_id, BASE_FRAME);
            assert_eq!(limb.lines.len(), 1);
            let line = &limb.lines[0];
            assert_eq!(line.points.len(), 2, "{x:?}");
            let [b, a] = [&line.points[0], &line.points[1]].map(|p| vec3(p.x, p.y, p.z));
            assert_eq!(b, limbs.base_points[i], "limb {} at {x:?}", i + 1);
            let a_ik = limbs.pose.position + limbs.platform_offsets[i];
            assert!((a - a_ik).amax() < 1e-15, "limb {} at {x:?}", i + 1);
            let drawn = (a - b).norm();
            assert!(
                (drawn - limbs.lengths[i]).abs() < 1e-12,
                "limb {} at {x:?}: drawn {drawn}, IK {}",
                i + 1,
                limbs.lengths[i]
            );
            if i % 2 == 0 {
                assert!(a.x.abs() < 1e-15 && b.x.abs() < 1e-15, "{a:?} {b:?}");
            }
        }
    }
}

/// The platform's joints and the tool, drawn in the platform frame, land
/// through the sample's `/tf` on the limbs' upper ends and on the tool tip
/// `t = p + L R e_z` (SPEC §7); the base's joints are the `b_i`.
#[test]
fn platform_frame_drawing_meets_the_limbs_and_the_tool_tip() {
    let params = Params::paper();
    for x in poses() {
        let scene = scene(&x);
        let p = pose(&x).expect("pose");
        let tf = FrameTransform::platform_in_base(Time::from_secs_f64(1.5), &p);
        let platform = entity(&scene, "platform");
        assert_eq!(platform.frame_id, PLATFORM_FRAME);
        let base = entity(&scene, "base");
        for i in 0..LIMBS {
            let limb = &entity(&scene, &format!("limb{}", i + 1)).lines[0];
            let end = &limb.points[1];
            let joint = &platform.spheres[i].pose.position;
            let joint = through(&tf, &vec3(joint.x, joint.y, joint.z));
            assert!((joint - vec3(end.x, end.y, end.z)).amax() < 1e-12, "{x:?}");
            let b = &base.spheres[i].pose.position;
            assert_eq!(vec3(b.x, b.y, b.z), params.base_points()[i]);
        }
        let tool_entity = entity(&scene, "tool");
        assert_eq!(tool_entity.frame_id, PLATFORM_FRAME);
        let arrow = &tool_entity.arrows[0];
        let o = &arrow.pose.orientation;
        let along = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            o.w, o.x, o.y, o.z,
        )) * Vec3::x();
        let tail = &arrow.pose.position;
        let point = vec3(tail.x, tail.y, tail.z) + along * (arrow.shaft_length + arrow.head_length);
        let tip = tool_tip(&tool(), &p);
        assert!((through(&tf, &point) - tip).amax() < 1e-12, "{x:?}");
    }
}

/// Every message has the same entities, ids and frames in the same order,
/// each stamped with the message's time; the platform and tool are placed
/// at that time's `/tf`, not locked to later ones.
#[test]
fn entities_are_stable_and_stamped() {
    let stamp = Time::from_secs_f64(1.5);
    let shape = |s: &SceneUpdate| -> Vec<(String, String, bool)> {
        s.entities
            .iter()
            .map(|e| (e.id.clone(), e.frame_id.clone(), e.frame_locked))
            .collect()
    };
    let all = poses();
    let first = shape(&scene(&all[0]));
    let want: Vec<(String, String, bool)> = [
        ("base", BASE_FRAME, true),
        ("platform", PLATFORM_FRAME, false),
        ("tool", PLATFORM_FRAME, false),
        ("limb1", BASE_FRAME, true),
        ("limb2", BASE_FRAME, true),
        ("limb3", BASE_FRAME, true),
        ("limb4", BASE_FRAME, true),
    ]
    .iter()
    .map(|(id, frame, locked)| ((*id).to_owned(), (*frame).to_owned(), *locked))
    .collect();
    assert_eq!(first, want);
    for x in &all {
        let s = scene(x);
        assert_eq!(shape(&s), first);
        assert!(s.deletions.is_empty());
        for e in &s.entities {
            assert_eq!(e.timestamp, stamp, "{}", e.id);
            assert_eq!((e.lifetime.sec, e.lifetime.nsec), (0, 0), "{}", e.id);
        }
    }
    // A pose that is no pose has no scene.
    assert!(
        SceneUpdate::mechanism(
            stamp,
            &Params::paper(),
            &tool(),
            &TaskVector::new(f64::NAN, 0.0, 0.0)
        )
        .is_err()
    );
}

/// WCAG relative luminance of an sRGB colour.
fn luminance(c: &Color) -> f64 {
    let linear = |v: f64| {
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * linear(c.r) + 0.7152 * linear(c.g) + 0.0722 * linear(c.b)
}

fn hex(c: &Color) -> String {
    let byte = |v: f64| (v * 255.0).round() as u8;
    format!("#{:02x}{:02x}{:02x}", byte(c.r), byte(c.g), byte(c.b))
}

/// Every colour of the scene is opaque and contrasts at least 3:1 (WCAG
/// 2.1 for graphical objects) with both backdrops of Foxglove's 3D panel,
/// light `#ececec` and dark `#121217`; each limb has a colour of its own,
/// shared by its line, its two joints and its label.
#[test]
fn colours_read_on_light_and_dark_themes() {
    let s = scene(&TaskVector::new(0.7, 0.1, -0.1));
    let mut colours: Vec<(String, &Color)> = Vec::new();
    for e in &s.entities {
        colours.extend(e.spheres.iter().map(|p| (e.id.clone(), &p.color)));
        colours.extend(e.cylinders.iter().map(|p| (e.id.clone(), &p.color)));
        colours.extend(e.lines.iter().map(|p| (e.id.clone(), &p.color)));
        colours.extend(e.arrows.iter().map(|p| (e.id.clone(), &p.color)));
        colours.extend(e.texts.iter().map(|p| (e.id.clone(), &p.color)));
        assert!(e.cubes.is_empty() && e.triangles.is_empty() && e.models.is_empty());
    }
    assert_eq!(colours.len(), 4 + 4 + 4 + 2 + 4 + 1);
    let backdrop = |h: f64| {
        luminance(&Color {
            r: h,
            g: h,
            b: h,
            a: 1.0,
        })
    };
    let light = backdrop(f64::from(0xec_u8) / 255.0);
    let dark = luminance(&Color {
        r: f64::from(0x12_u8) / 255.0,
        g: f64::from(0x12_u8) / 255.0,
        b: f64::from(0x17_u8) / 255.0,
        a: 1.0,
    });
    for (id, c) in &colours {
        let l = luminance(c);
        assert_eq!(c.a, 1.0, "{id}");
        let on_light = (light + 0.05) / (l + 0.05);
        let on_dark = (l + 0.05) / (dark + 0.05);
        assert!(on_light >= 3.0, "{id} {}: {on_light:.2} on light", hex(c));
        assert!(on_dark >= 3.0, "{id} {}: {on_dark:.2} on dark", hex(c));
    }
    let limb_colours: BTreeSet<String> = (0..LIMBS)
        .map(|i| {
            let line = hex(&entity(&s, &format!("limb{}", i + 1)).lines[0].color);
            assert_eq!(hex(&entity(&s, "base").spheres[i].color), line);
            assert_eq!(hex(&entity(&s, "platform").spheres[i].color), line);
            let label = &entity(&s, "base").texts[i];
            assert_eq!(
                (hex(&label.color), label.text.as_str()),
                (line.clone(), &*(i + 1).to_string())
            );
            line
        })
        .collect();
    assert_eq!(limb_colours.len(), LIMBS);
}

fn foxglove_schema() -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/foxglove/SceneUpdate.json");
    serde_json::from_slice(&std::fs::read(path).expect("vendored schema")).expect("JSON")
}

/// A JSON Schema node's type: `type`, or `integer` for Foxglove's enums
/// (`oneOf` numeric constants, as its parser reads them).
fn kind(node: &Value) -> String {
    match (&node["type"], node["oneOf"].as_array()) {
        (Value::String(t), _) => t.clone(),
        (Value::Null, Some(alternatives)) if alternatives.iter().all(|a| a["const"].is_u64()) => {
            "integer".into()
        }
        _ => panic!("unexpected schema node {node}"),
    }
}

/// Walks `ours` and Foxglove's `theirs` together: the same properties in
/// the same order, of the same types, everything Foxglove requires
/// required but the numbers (which the recordings' one rule lets a message
/// leave out when not finite; a scene never does: a diverged sample has
/// none, and every scene written validates against Foxglove's schema in
/// the tests), the same content encodings.
fn compare(ours: &Value, theirs: &Value, path: &str, fields: &mut usize) {
    assert_eq!(kind(ours), kind(theirs), "{path}");
    assert_eq!(ours["contentEncoding"], theirs["contentEncoding"], "{path}");
    match kind(theirs).as_str() {
        "object" => {
            let names = |s: &Value| -> Vec<String> {
                s["properties"]
                    .as_object()
                    .expect("properties")
                    .keys()
                    .cloned()
                    .collect()
            };
            assert_eq!(names(ours), names(theirs), "{path}");
            let required: BTreeSet<&str> = ours["required"]
                .as_array()
                .expect("required")
                .iter()
                .filter_map(Value::as_str)
                .collect();
            for r in theirs["required"].as_array().into_iter().flatten() {
                let name = r.as_str().expect("name");
                if ours["properties"][name]["type"] != "number" {
                    assert!(required.contains(name), "{path}.{r}");
                }
            }
            for name in names(theirs) {
                compare(
                    &ours["properties"][&name],
                    &theirs["properties"][&name],
                    &format!("{path}.{name}"),
                    fields,
                );
            }
        }
        "array" => compare(
            &ours["items"],
            &theirs["items"],
            &format!("{path}[]"),
            fields,
        ),
        _ => *fields += 1,
    }
}

/// The schema the recorder registers for `/scene` (derived from the Rust
/// types) is Foxglove's published one, field for field.
#[test]
fn scene_schema_is_foxglove_published_schema() {
    let theirs = foxglove_schema();
    let ours = Topic::Scene.json_schema();
    assert_eq!(theirs["title"], "foxglove.SceneUpdate");
    assert_eq!(ours["title"], theirs["title"]);
    assert_eq!(Topic::Scene.schema_name(), "foxglove.SceneUpdate");
    let mut fields = 0;
    compare(&ours, &theirs, "SceneUpdate", &mut fields);
    // Every leaf of every primitive type, counted on the published schema.
    assert_eq!(fields, 146, "leaf fields compared");
}

/// Runs tests/validate_json.py: per instance, `None` if Foxglove's
/// published schema accepts it, else the error.
fn validate_with_published_schema(instances: &[Value]) -> Vec<Option<String>> {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("instances.json");
    std::fs::write(&file, serde_json::to_vec(instances).expect("json")).expect("write");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(python())
        .arg(root.join("tests/validate_json.py"))
        .arg(root.join("tests/foxglove/SceneUpdate.json"))
        .arg(&file)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "validate_json.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("results")
}

/// Foxglove's schema accepts the scene as written and rejects it with a
/// misspelled field, a string for a number, a boolean as a string, a line
/// type that does not exist or a primitive list left out.
#[test]
fn published_schema_rejects_a_malformed_scene() {
    let good = serde_json::to_value(scene(&TaskVector::new(0.7, 0.3, -0.2))).expect("json");
    let broken = |edit: fn(&mut Value)| {
        let mut v = good.clone();
        edit(&mut v);
        v
    };
    let instances = [
        good.clone(),
        broken(|v| {
            let e = v["entities"][0].as_object_mut().expect("entity");
            let frame = e.remove("frame_id").expect("frame_id");
            e.insert("frameid".into(), frame);
        }),
        broken(|v| v["entities"][0]["spheres"][0]["pose"]["position"]["x"] = json!("0.2")),
        broken(|v| v["entities"][1]["frame_locked"] = json!("false")),
        broken(|v| v["entities"][3]["lines"][0]["type"] = json!(3)),
        broken(|v| {
            v["entities"][2]
                .as_object_mut()
                .expect("entity")
                .remove("models");
        }),
    ];
    let results = validate_with_published_schema(&instances);
    assert_eq!(results.len(), instances.len());
    assert_eq!(results[0], None, "the scene as written");
    let why = [
        "'frame_id' is a required property",
        "'0.2' is not of type 'number'",
        "'false' is not of type 'boolean'",
        "3 is not valid",
        "'models' is a required property",
    ];
    for (i, (result, why)) in results[1..].iter().zip(why).enumerate() {
        let error = result.as_deref().unwrap_or("accepted");
        assert!(error.contains(why), "malformed scene {}: {error}", i + 1);
    }
}

/// A real run's `/scene` comes every [`SCENE_PERIOD_NS`] of simulation time
/// (every 20th 1 ms sample), and each draws the limbs as long as `/joints`
/// says the plant's limbs are at that sample.
#[test]
fn a_run_records_the_scene_at_50_hz_with_the_plant_limbs() {
    use pm_core::control::hybrid::HybridMode;
    use pm_sim::scenario::{ControllerKind, GainSet, Preset, paper_scenario, run};
    let mut scenario = paper_scenario(
        ControllerKind::BpNetwork,
        HybridMode::WrenchConsistent,
        Preset::Realistic,
        GainSet::Default,
        Params::paper(),
        1,
    )
    .expect("scenario");
    scenario.duration = 0.5;
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("run.mcap");
    let mut recorder = pm_sim::record::RunRecorder::create(&path, &scenario).expect("create");
    let result = run(&scenario, |s| recorder.record(s)).expect("run");
    recorder.finish(&result.metrics).expect("finish");
    let recording = Recording::read(&path).expect("read");
    let n = recording.joints.len();
    assert_eq!(n, result.samples.len());
    let step = (SCENE_PERIOD_NS / 1_000_000) as usize;
    assert_eq!(recording.scene.len(), n.div_ceil(step));
    for (k, scene) in recording.scene.iter().enumerate() {
        let stamp = &scene.entities[0].timestamp;
        assert_eq!(stamp.as_nanos(), k as u64 * SCENE_PERIOD_NS);
        let joints = &recording.joints[k * step];
        // Log time runs from the first sample, the lead-in's (t < 0).
        let origin = recording.joints[0].t.min(0.0);
        assert!(origin < 0.0);
        assert_eq!(Time::from_secs_f64(joints.t - origin), *stamp);
        for (i, d) in [joints.d1, joints.d2, joints.d3, joints.d4]
            .iter()
            .enumerate()
        {
            let line = &entity(scene, &format!("limb{}", i + 1)).lines[0];
            let [b, a] = [&line.points[0], &line.points[1]].map(|p| vec3(p.x, p.y, p.z));
            assert!(((a - b).norm() - d).abs() < 1e-12, "t = {}", joints.t);
        }
    }
}

fn layout_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/foxglove/layout.json")
}

/// The type of the field at `path` (`/topic.field.sub`) in the recording's
/// schemas, or why there is none; a bare `/topic` is `"topic"`.
fn resolve(path: &str) -> Result<String, String> {
    let (topic, fields) = match path.split_once('.') {
        Some((topic, fields)) => (topic, Some(fields)),
        None => (path, None),
    };
    let topic = Topic::from_name(topic).ok_or_else(|| format!("{path}: no topic {topic}"))?;
    let Some(fields) = fields else {
        return Ok("topic".into());
    };
    let mut node = topic.json_schema();
    for field in fields.split('.') {
        node = node["properties"][field].clone();
        if node.is_null() {
            return Err(format!("{path}: no field {field}"));
        }
    }
    node["type"]
        .as_str()
        .map(str::to_owned)
        .ok_or_else(|| format!("{path}: untyped"))
}

/// Every string of the layout that names a topic (`/…`, as a value or as a
/// key) or a frame (`frame:…` keys, `followTf`, `frameId`), with where.
fn references(v: &Value, at: &str, topics: &mut Vec<(String, String)>, frames: &mut Vec<String>) {
    match v {
        Value::String(s) if s.starts_with('/') => topics.push((at.to_owned(), s.clone())),
        Value::Object(map) => {
            for (key, value) in map {
                if key.starts_with('/') {
                    topics.push((format!("{at}.{key}"), key.clone()));
                }
                if let Some(frame) = key.strip_prefix("frame:") {
                    frames.push(frame.to_owned());
                }
                if key == "followTf" || key == "frameId" {
                    frames.push(value.as_str().expect("a frame name").to_owned());
                }
                references(value, &format!("{at}.{key}"), topics, frames);
            }
        }
        Value::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                references(item, &format!("{at}[{i}]"), topics, frames);
            }
        }
        _ => {}
    }
}

/// The panels of a layout's mosaic tree (`first`/`second` splits, panel
/// ids at the leaves).
fn panels(node: &Value, out: &mut Vec<String>) {
    match node {
        Value::String(id) => out.push(id.clone()),
        Value::Object(split) => {
            assert!(split["direction"] == "row" || split["direction"] == "column");
            panels(&split["first"], out);
            panels(&split["second"], out);
        }
        other => panic!("not a layout node: {other}"),
    }
}

/// `docs/foxglove/layout.json` (Foxglove's layout export format) refers
/// only to topics, fields and frames the recordings have: a renamed field
/// or topic fails here, not in someone's Foxglove. Its plots show what the
/// docs promise, each limb in its `/scene` colour.
#[test]
fn layout_refers_only_to_recorded_topics_fields_and_frames() {
    // The resolver itself finds what is missing.
    assert_eq!(resolve("/joints.e1").as_deref(), Ok("number"));
    assert_eq!(resolve("/scene").as_deref(), Ok("topic"));
    assert!(resolve("/joints.e5").is_err());
    assert!(resolve("/jonts.e1").is_err());
    assert!(resolve("/tcp.tip_error.x").is_err());

    let layout: Value =
        serde_json::from_slice(&std::fs::read(layout_path()).expect("layout")).expect("JSON");
    for key in [
        "configById",
        "layout",
        "globalVariables",
        "userNodes",
        "playbackConfig",
    ] {
        assert!(layout.get(key).is_some(), "layout without {key}");
    }
    let configs = layout["configById"].as_object().expect("configById");
    let mut ids = Vec::new();
    panels(&layout["layout"], &mut ids);
    let mut in_tree: Vec<&str> = ids.iter().map(String::as_str).collect();
    in_tree.sort_unstable();
    let mut configured: Vec<&str> = configs.keys().map(String::as_str).collect();
    configured.sort_unstable();
    assert_eq!(in_tree, configured, "every panel placed and configured");

    let (mut topics, mut frames) = (Vec::new(), Vec::new());
    references(&layout, "", &mut topics, &mut frames);
    for (at, path) in &topics {
        let kind = resolve(path).unwrap_or_else(|e| panic!("{at}: {e}"));
        if at.contains(".paths[") {
            assert!(
                kind == "number" || kind == "integer",
                "{at}: {path} is {kind}"
            );
        }
    }
    for frame in &frames {
        assert!(
            [BASE_FRAME, PLATFORM_FRAME].contains(&frame.as_str()),
            "frame {frame}"
        );
    }
    assert!(frames.iter().any(|f| f == BASE_FRAME) && frames.iter().any(|f| f == PLATFORM_FRAME));

    let three_d: Vec<&Value> = configs
        .iter()
        .filter(|(id, _)| id.starts_with("3D!"))
        .map(|(_, c)| c)
        .collect();
    assert_eq!(three_d.len(), 1);
    assert_eq!(three_d[0]["topics"]["/scene"]["visible"], true);
    assert_eq!(three_d[0]["followTf"], BASE_FRAME);

    let series: Vec<(&str, &str)> = configs
        .iter()
        .filter(|(id, _)| id.starts_with("Plot!"))
        .flat_map(|(_, c)| c["paths"].as_array().expect("paths"))
        .map(|p| {
            (
                p["value"].as_str().expect("value"),
                p["color"].as_str().unwrap_or(""),
            )
        })
        .collect();
    let s = scene(&TaskVector::new(0.7, 0.0, 0.0));
    for i in 1..=LIMBS {
        let colour = hex(&entity(&s, &format!("limb{i}")).lines[0].color);
        for path in [format!("/joints.e{i}"), format!("/forces.f{i}")] {
            assert!(
                series.contains(&(path.as_str(), colour.as_str())),
                "{path} in {colour}: {series:?}"
            );
        }
    }
    assert!(series.iter().any(|(p, _)| *p == "/tcp.tip_error"));
}
