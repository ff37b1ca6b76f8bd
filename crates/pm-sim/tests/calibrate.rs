//! `pm-sim calib-poses` and `pm-sim calibrate` as real processes: a
//! simulated set with seeded errors in, a params file out that the library
//! reads back; a real pm-sim MCAP recording; bad input → a clear error and a
//! non-zero exit, never a panic.

use pm_core::{Params, Real};
use pm_sim::calibration::{
    GEOMETRIC, Geometry, calibration_poses, fk_errors, geometric_names, simulate,
};
use pm_sim::params_file::ParamsFile;
use pm_sim::scenario::Preset;
use std::path::Path;
use std::process::{Command, Output, Stdio};

fn pm_sim(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("pm-sim runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The true geometry from `calib-poses`' printed table (`| name | nominal | true |`).
fn printed_truth(stdout: &str) -> Geometry {
    let names = geometric_names();
    let values: Vec<Real> = names
        .iter()
        .map(|n| {
            let line = stdout
                .lines()
                .find(|l| l.starts_with(&format!("| {n} |")))
                .unwrap_or_else(|| panic!("{n} printed"));
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            cells[3].parse().expect("a number")
        })
        .collect();
    assert_eq!(values.len(), GEOMETRIC);
    Geometry::from_slice(&values).expect("28 values")
}

#[test]
fn simulated_set_calibrates_into_a_params_file_that_predicts_held_out_poses() {
    let dir = tempfile::tempdir().expect("tempdir");
    let made = pm_sim(
        &["calib-poses", "--out", "set.csv", "--seed", "4"],
        dir.path(),
    );
    assert!(made.status.success(), "{}", text(&made.stderr));
    let truth = printed_truth(&text(&made.stdout));
    let out = pm_sim(&["calibrate", "set.csv", "--out", "cal.toml"], dir.path());
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(stdout.contains("rank 24 of 28"), "{stdout}");
    for blind in ["b1.x", "b3.x", "a2.y", "a4.y"] {
        let row = stdout
            .lines()
            .find(|l| l.starts_with(&format!("| {blind} | ")))
            .unwrap_or_else(|| panic!("{blind} in {stdout}"));
        assert!(row.ends_with("| — | no |"), "{row}");
    }
    let file = ParamsFile::read(dir.path().join("cal.toml")).expect("params file");
    let record = file.calibration.as_ref().expect("[calibration]");
    assert_eq!(record.measurements, 160);
    assert_eq!(
        record.parameter.iter().filter(|p| !p.identifiable).count(),
        4
    );
    // The file's geometry, on fresh poses of the true machine (true poses,
    // encoder lengths): far better than the nominal one.
    let nominal = Geometry::nominal(&Params::paper());
    let fresh = calibration_poses(80, 99);
    let held: Vec<_> = simulate(&truth, &fresh, Preset::Realistic, 7)
        .expect("set")
        .into_iter()
        .zip(&fresh)
        .map(|(mut m, x)| {
            m.task = *x;
            m
        })
        .collect();
    let before = fk_errors(&nominal, &held).expect("before");
    let after = fk_errors(&file.geometry(), &held).expect("after");
    for c in 0..3 {
        assert!(
            after.rms[c] * 10.0 < before.rms[c],
            "{before:?} vs {after:?}"
        );
    }
    // A second calibration from the calibrated file changes little.
    let again = pm_sim(
        &["calibrate", "set.csv", "--nominal", "cal.toml"],
        dir.path(),
    );
    assert!(again.status.success(), "{}", text(&again.stderr));
    assert!(text(&again.stdout).contains("rank 24 of 28"));
}

/// `pm-sim calibrate … | head -1`: the reader leaves after the first line,
/// the command goes on and writes the same params file as with its stdout
/// read. (`println!` panicked at the next line, before the file was written.)
#[test]
fn a_closed_stdout_does_not_stop_a_command() {
    let dir = tempfile::tempdir().expect("tempdir");
    let made = pm_sim(&["calib-poses", "--out", "set.csv"], dir.path());
    assert!(made.status.success(), "{}", text(&made.stderr));
    let read = pm_sim(&["calibrate", "set.csv", "--out", "read.toml"], dir.path());
    assert!(read.status.success(), "{}", text(&read.stderr));
    let mut child = Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["calibrate", "set.csv", "--out", "closed.toml"])
        .current_dir(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("pm-sim runs");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("pm-sim ends");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let file = |name: &str| std::fs::read_to_string(dir.path().join(name)).expect(name);
    assert_eq!(file("closed.toml"), file("read.toml"));
}

#[test]
fn a_pm_sim_recording_is_a_measurement_set() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = pm_sim(
        &["paper", "--preset", "realistic", "--out", "run.mcap"],
        dir.path(),
    );
    assert!(run.status.success(), "{}", text(&run.stderr));
    let out = pm_sim(&["calibrate", "run.mcap", "--every", "20"], dir.path());
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    // The lead-in's 538 samples and 5 s at 1 kHz, every 20th pair (278),
    // 4 in 5 used: the plant is the nominal machine, so the nominal
    // geometry already fits.
    assert!(
        stdout.contains("222 measurements (55 held out)"),
        "{stdout}"
    );
    assert!(stdout.contains("residual RMS 0.000e0"), "{stdout}");
}

#[test]
fn bad_input_is_a_clear_error_and_a_failure_exit() {
    let dir = tempfile::tempdir().expect("tempdir");
    let write =
        |name: &str, body: &str| std::fs::write(dir.path().join(name), body).expect("write");
    let header = "z,alpha,beta,d1,d2,d3,d4\n";
    write(
        "malformed.csv",
        &format!("{header}0.7,0.1,0.2,0.7,0.7,0.7\n"),
    );
    write("nan.csv", &format!("{header}0.7,0.1,0.2,0.7,NaN,0.7,0.7\n"));
    write("header.csv", "z,alpha,d1\n0.7,0.1,0.7\n");
    write("few.csv", &format!("{header}0.7,0.1,0.2,0.7,0.7,0.7,0.7\n"));
    write("broken.mcap", "not an mcap file");
    write("set.txt", header);
    write("bad.toml", "[geometry]\nbase_radius = 1\n");
    let cases: [(&[&str], &str); 9] = [
        (&["calibrate", "missing.csv"], "missing.csv"),
        (&["calibrate", "malformed.csv"], "line: 2"),
        (&["calibrate", "nan.csv"], "d2 is not finite"),
        (&["calibrate", "header.csv"], "header must be"),
        (&["calibrate", "few.csv"], "too few"),
        (&["calibrate", "broken.mcap"], "broken.mcap"),
        (&["calibrate", "set.txt"], "expected .csv or .mcap"),
        (
            &["calibrate", "few.csv", "--nominal", "bad.toml"],
            "bad.toml",
        ),
        (&["calib-poses", "--out", "x.csv", "--error=-1"], "--error"),
    ];
    for (args, needle) in cases {
        let out = pm_sim(args, dir.path());
        let stderr = text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    let negative = pm_sim(&["calibrate", "few.csv", "--sigma-angle=-1"], dir.path());
    assert_eq!(negative.status.code(), Some(1));
}
