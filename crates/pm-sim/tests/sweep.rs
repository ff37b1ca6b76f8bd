//! `pm-sim sweep` end to end: a real interruption (the process killed
//! mid-sweep) and a resume that runs only what is missing.

use core::time::Duration;
use std::process::{Command, Stdio};
use std::time::Instant;

fn data_lines(path: &std::path::Path) -> usize {
    std::fs::read_to_string(path)
        .map(|s| s.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

#[test]
fn a_killed_sweep_resumes_with_only_the_missing_runs() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("sweep.toml");
    let out = dir.path().join("out.csv");
    // 200 runs of 0.5 s: long enough to be killed part-way.
    std::fs::write(
        &spec,
        "[base]\nduration = 0.5\n[random]\ndraws = 200\n[random.axes]\nseed = { integers = [0, 1000000] }\n",
    )
    .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["sweep", "--threads", "1", "--quiet", "--out"])
        .arg(&out)
        .arg(&spec)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while data_lines(&out) < 3 && started.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = data_lines(&out);
    assert!(
        (3..200).contains(&before),
        "killed after {before} of 200 runs"
    );
    // Resume three more runs: the ones done are skipped, none is repeated.
    let resumed = Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["sweep", "--quiet", "--limit", "3", "--out"])
        .arg(&out)
        .arg(&spec)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&resumed.stdout);
    assert!(resumed.status.success(), "{stdout}");
    assert!(
        stdout.contains(&format!(
            "200 runs in the spec, {before} already done, 3 run now"
        )),
        "{stdout}"
    );
    assert!(
        stdout.contains(&format!("{} missing", 200 - before - 3)),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let ids: Vec<&str> = text.lines().skip(1).map(|l| &l[..16]).collect();
    let unique: std::collections::HashSet<_> = ids.iter().collect();
    assert_eq!(ids.len(), before + 3);
    assert_eq!(unique.len(), ids.len());
    assert!(text.lines().skip(1).all(|l| l.contains(",ok,")), "{text}");
}

#[test]
fn a_bad_spec_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("bad.toml");
    std::fs::write(&spec, "[grid]\nbandwith = [10.0]\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["sweep", "--out"])
        .arg(dir.path().join("o.csv"))
        .arg(&spec)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bandwith"), "{err}");
}
