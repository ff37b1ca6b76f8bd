//! Bad configuration: a clear error naming the key, exit code 2, before
//! any service is touched.

mod common;

use common::{Proc, dir_with_config};

fn rejected(toml: &str) -> String {
    let (dir, cfg) = dir_with_config(toml);
    let mut p = Proc::spawn(&["--config", cfg.to_str().unwrap()], dir.path());
    assert_eq!(p.exit_code(), 2, "{}", p.output());
    p.output()
}

#[test]
fn out_of_range_value_names_its_key() {
    let out = rejected("[run]\nrate_hz = 0\n");
    assert!(
        out.contains("`run.rate_hz`") && out.contains("1–20000"),
        "{out}"
    );
    let out = rejected("[watchdog]\nmax_consecutive_rejected = 0\n");
    assert!(out.contains("`watchdog.max_consecutive_rejected`"), "{out}");
    let out = rejected("[services]\nprefix = \"a/b\"\n");
    assert!(out.contains("`services.prefix`"), "{out}");
}

#[test]
fn unknown_key_and_wrong_type_are_named() {
    let out = rejected("[watchdog]\nfeedback_timeout = 3\n");
    assert!(out.contains("unknown field `feedback_timeout`"), "{out}");
    let out = rejected("[controller]\nkind = \"fuzzy\"\n");
    assert!(out.contains("kind") && out.contains("fuzzy"), "{out}");
    let out = rejected("[run]\nduration_s = \"long\"\n");
    assert!(out.contains("duration_s"), "{out}");
}

#[test]
fn missing_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = Proc::spawn(&["--config", "/nonexistent/daemon.toml"], dir.path());
    assert_eq!(p.exit_code(), 2);
    assert!(
        p.output()
            .contains("cannot read configuration /nonexistent/daemon.toml")
    );
}

#[test]
fn command_line_overrides_are_validated_too() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = Proc::spawn(&["--duration=-1"], dir.path());
    assert_eq!(p.exit_code(), 2, "{}", p.output());
    assert!(p.output().contains("`run.duration_s`"), "{}", p.output());
}

/// Regression (found by `tests/proptest_inputs.rs`): a huge but finite
/// `drives.handshake_timeout_s` passed validation and then panicked in
/// `Duration::from_secs_f64`; a huge `recording.queue_capacity` aborted
/// on allocating the queue. Both are now bounded and named.
#[test]
fn huge_timeouts_and_queues_are_rejected_by_name_not_a_panic() {
    let out = rejected("[drives]\nhandshake_timeout_s = 1e20\n");
    assert!(out.contains("`drives.handshake_timeout_s`"), "{out}");
    let out = rejected("[run]\nduration_s = 1e300\n");
    assert!(out.contains("`run.duration_s`"), "{out}");
    let out = rejected("[recording]\nqueue_capacity = 1000000000000\n");
    assert!(out.contains("`recording.queue_capacity`"), "{out}");
}

/// `text` (a params file) with its first `mass` (the platform's) set to `value`.
fn with_platform_mass(text: &str, value: &str) -> String {
    let mut done = false;
    text.lines()
        .map(|l| {
            if !done && l.starts_with("mass = ") {
                done = true;
                format!("mass = {value}")
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// `controller.params`: a missing or malformed params file stops the daemon
/// before any service with an error naming the key and the file's fault.
#[test]
fn unusable_params_file_is_named_by_its_key() {
    let out = rejected("[controller]\nparams = \"no-such-params.toml\"\n");
    assert!(
        out.contains("`controller.params`") && out.contains("no-such-params.toml"),
        "{out}"
    );
    // Malformed: a wrong type for a key of the params file, named.
    let (dir, cfg) = dir_with_config("[controller]\nparams = \"bad.toml\"\n");
    let text = pm_sim::params_file::ParamsFile::of(pm_core::Params::paper()).to_toml();
    let text = with_platform_mass(&text, "\"heavy\"");
    assert!(text.contains("\"heavy\""), "{text}");
    std::fs::write(dir.path().join("bad.toml"), text).unwrap();
    let mut p = Proc::spawn(&["--config", cfg.to_str().unwrap()], dir.path());
    assert_eq!(p.exit_code(), 2, "{}", p.output());
    let out = p.output();
    assert!(
        out.contains("`controller.params`") && out.contains("bad.toml") && out.contains("mass"),
        "{out}"
    );
}

/// A valid params file is the controller's model; without the key it is
/// the paper's.
#[test]
fn params_file_sets_the_controllers_model() {
    use pm_daemon::config::{Config, ConfigError};
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("payload.toml");
    let heavy = pm_sim::scenario::payload_params(1.2).unwrap();
    pm_sim::params_file::ParamsFile::of(heavy)
        .write(&file)
        .unwrap();
    let text = format!("[controller]\nparams = {:?}\n", file.display().to_string());
    let config = Config::from_toml(&text, std::path::Path::new("d.toml")).unwrap();
    config.validate().unwrap();
    let model = config.controller_params().unwrap();
    assert_eq!(model, heavy);
    assert_ne!(model, pm_core::Params::paper());
    let default = Config::from_toml("", std::path::Path::new("d.toml")).unwrap();
    assert_eq!(
        default.controller_params().unwrap(),
        pm_core::Params::paper()
    );
    // A model the params file rejects (negative mass) is a typed error.
    std::fs::write(
        &file,
        with_platform_mass(
            &pm_sim::params_file::ParamsFile::of(heavy).to_toml(),
            "-1.0",
        ),
    )
    .unwrap();
    assert!(matches!(
        config.validate(),
        Err(ConfigError::File {
            key: "controller.params",
            ..
        })
    ));
}

/// `[recording] encoding`: `"json"` (the default) or `"protobuf"`; a typo
/// is refused with both names.
#[test]
fn recording_encoding_is_json_or_protobuf() {
    use pm_daemon::config::Config;
    use pm_sim::recording::Encoding;
    let path = std::path::Path::new("d.toml");
    let default = Config::from_toml("", path).unwrap();
    assert_eq!(default.recording.encoding, Encoding::Json);
    let protobuf = Config::from_toml("[recording]\nencoding = \"protobuf\"\n", path).unwrap();
    assert_eq!(protobuf.recording.encoding, Encoding::Protobuf);
    let error = Config::from_toml("[recording]\nencoding = \"protobuff\"\n", path)
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("protobuff") && error.contains("\"json\" or \"protobuf\""),
        "{error}"
    );
}
