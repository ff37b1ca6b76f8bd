//! Every message the daemon records validates against the schema its
//! channel registers (issue 39), in both encodings and on every kind of
//! cycle: running, without a command (missed cycles at 10 kHz, rejected
//! frames), stopped and faulted. A number without a value is left out of
//! a JSON message and NaN in protobuf (`pm_sim::recording::messages`,
//! *Missing and non-finite values*). Whole recordings are checked by
//! independent readers (`tests/validate_recording.py`: `jsonschema` for
//! JSON, `mcap-protobuf-support` for protobuf). pm-sim's writer is shown
//! the same way in `crates/pm-sim/tests/recording.rs` (diverged values
//! included) and the live view in `foxglove_live.rs`.

mod common;

use common::{daemon, dir_with_config, emulator_with_faults, python, unique};
use pm_sim::recording::Encoding;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Lenient watchdogs: missed cycles are what this test wants, not a stop.
/// Watchdogs that let a 10 kHz run on a loaded machine go on: the
/// supervision's trips (following error, saturation) have their own tests
/// (fault_plan.rs); this one is about the messages of missed cycles.
const WATCHDOG: &str = "[watchdog]\nfeedback_timeout_periods = 1000\n\
    max_frame_age_periods = 1000\nfollowing_error_m = 0.0\nfollowing_error_tool_m = 0.0\n\
    saturation_s = 0.0\n";

/// Validates `files` with `validate_recording.py`; its reports.
fn validate(files: &[PathBuf]) -> Vec<Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/validate_recording.py");
    let out = Command::new(python())
        .arg(&script)
        .args(files)
        .output()
        .expect("run validate_recording.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "messages fail their schemas:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("a report"))
        .collect()
}

fn count(report: &Value, topic: &str) -> u64 {
    report["validated"][topic].as_u64().unwrap_or(0)
}

/// Total messages of a report.
fn total(report: &Value) -> u64 {
    report["validated"]
        .as_object()
        .map_or(0, |m| m.values().filter_map(Value::as_u64).sum())
}

/// The daemon with its emulator child at 10 kHz for 1 s (a rate a loaded
/// machine misses cycles at), in each encoding: every message valid,
/// cycles without a command among them. A debug build on a loaded
/// machine may miss so many that the controller faults (exit 4) instead
/// of completing (exit 0): both are runs to validate.
#[test]
fn a_10_khz_run_with_missed_cycles_validates_in_both_encodings() {
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for encoding in Encoding::ALL {
        let (cfg_dir, cfg) = dir_with_config(&format!(
            "[run]\nrate_hz = 10000\n{WATCHDOG}[drives]\ncommand_timeout_s = 10.0\n\
             [recording]\nencoding = \"{encoding}\"\n"
        ));
        let out = dir.path().join(format!("10k.{encoding}.mcap"));
        // A loaded machine can stall a 10 kHz loop into a fault before
        // 1000 cycles: such a run is reported and run again (at most 3).
        for attempt in 1..=3 {
            let names = unique(&format!("schema10k-{encoding}-{attempt}"));
            let mut d = daemon(&cfg, &names, &out, &["--duration", "1"]);
            let code = d.exit_code();
            let output = d.output();
            let last = output
                .lines()
                .find(|l| l.starts_with("pm-daemon: final state"))
                .unwrap_or("no final state");
            println!("10 kHz, {encoding}, run {attempt}: exit {code}: {last}");
            assert!(code == 0 || code == 4, "exit {code}: {output}");
            if code == 0 {
                break;
            }
            assert!(attempt < 3, "no 10 kHz run completed in 3: {output}");
        }
        drop(cfg_dir);
        files.push(out);
    }
    let reports = validate(&files);
    for (encoding, r) in Encoding::ALL.iter().zip(&reports) {
        println!("{encoding}: {r}");
        assert!(count(r, "/forces") >= 1000, "{r}");
        assert!(count(r, "/controller") >= 1000, "{r}");
        assert!(count(r, "/loop") >= 1000 && count(r, "/joints") > 0, "{r}");
        // Cycles without a value: the hand-shake's and the stop's, and
        // the missed ones.
        let without = if *encoding == Encoding::Json {
            &r["absent"]
        } else {
            &r["nan"]
        };
        assert!(without.as_u64().is_some_and(|n| n > 0), "{r}");
        let states = r["states"].to_string();
        let stopped = states.contains("safe-stop") || states.contains("fault");
        assert!(states.contains("running") && stopped, "{r}");
    }
    println!(
        "10 kHz: {} + {} messages validated",
        total(&reports[0]),
        total(&reports[1])
    );
}

/// External drives with a fault plan: two NaN frames (rejected: cycles
/// without a command) and then a jumped encoder (the controller faults):
/// running, commandless, faulted and stopped cycles, every message valid
/// in both encodings.
#[test]
fn a_faulted_run_validates_in_both_encodings() {
    let plan = "[[fault]]\nkind = \"corrupt\"\nstart = 40\ncount = 2\ncorruption = \"nan\"\n\
                [[fault]]\nkind = \"jump-encoder\"\nstart = 80\ncount = 3\nlimb = 1\n\
                jump_m = 0.003\n";
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for encoding in Encoding::ALL {
        let (cfg_dir, cfg) = dir_with_config(&format!(
            "[run]\nrate_hz = 200\nduration_s = 2\n[drives]\nsource = \"external\"\n\
             {WATCHDOG}max_consecutive_rejected = 3\n[recording]\nencoding = \"{encoding}\"\n"
        ));
        let names = unique(&format!("schemafault-{encoding}"));
        let _emulator = emulator_with_faults(&names, cfg_dir.path(), 200, "10", plan);
        let out = dir.path().join(format!("fault.{encoding}.mcap"));
        let mut d = daemon(&cfg, &names, &out, &[]);
        assert_eq!(d.exit_code(), 4, "a fault: {}", d.output());
        files.push(out);
    }
    let reports = validate(&files);
    for r in &reports {
        println!("{r}");
        assert!(
            count(r, "/forces") >= 80 && count(r, "/controller") >= 80,
            "{r}"
        );
        let states = r["states"].to_string();
        assert!(
            states.contains("running") && states.contains("fault"),
            "{r}"
        );
    }
    println!(
        "faulted: {} + {} messages validated",
        total(&reports[0]),
        total(&reports[1])
    );
}
