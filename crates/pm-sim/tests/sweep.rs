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

fn pm_sim(args: &[&str], cwd: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

/// The CSV's rows as maps from column name to cell text.
fn csv_rows(path: &std::path::Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            assert_eq!(rec.len(), header.len(), "{rec:?}");
            header
                .iter()
                .cloned()
                .zip(rec.iter().map(String::from))
                .collect()
        })
        .collect()
}

/// The metrics JSON flattened by hand (independently of `pm_sim::sweep`):
/// arrays as `name_1` …, `null` as an empty cell.
fn flat_json(
    name: &str,
    v: &serde_json::Value,
    out: &mut std::collections::BTreeMap<String, String>,
) {
    use serde_json::Value;
    match v {
        Value::Object(m) => m.iter().for_each(|(k, x)| flat_json(k, x, out)),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                flat_json(&format!("{name}_{}", i + 1), x, out);
            }
        }
        Value::Null => {
            out.insert(name.into(), String::new());
        }
        Value::String(s) => {
            out.insert(name.into(), s.clone());
        }
        x => {
            out.insert(name.into(), x.to_string());
        }
    }
}

/// The sweep CSV cell of a metric: `metric_` prefixed where the metric's
/// name is also a parameter's.
fn metric_cell<'a>(row: &'a std::collections::BTreeMap<String, String>, name: &str) -> &'a str {
    row.get(&format!("metric_{name}"))
        .or_else(|| row.get(name))
        .unwrap_or_else(|| panic!("no column for metric {name}"))
}

#[test]
fn every_cell_is_the_runs_metrics_json_for_runs_stopped_early_and_complete() {
    // On the realistic plant, 3.5 s: the paper's gains leave the stroke at
    // 0.47 s; a 2 t payload step at 1.5 s stops the run at 1.66 s, at 3.2 s
    // it stops at 3.40 s (past 3 s: joint_rms_3_5 has values); at 9 s it
    // never happens and the run completes.
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("mixed.toml");
    std::fs::write(
        &spec,
        "[base]\npreset = \"realistic\"\nduration = 3.5\npayload_step_mass = 2000.0\n\
         [grid]\ngains = [\"default\", \"paper\"]\npayload_step_time = [1.5, 3.2, 9.0]\n",
    )
    .unwrap();
    let out = pm_sim(
        &["sweep", "--quiet", "--out", "mixed.csv", "mixed.toml"],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = csv_rows(&dir.path().join("mixed.csv"));
    assert_eq!(rows.len(), 6);
    let mut stops = Vec::new();
    for row in &rows {
        let json = dir.path().join(format!("{}.json", row["id"]));
        let args = [
            "paper",
            "--preset",
            "realistic",
            "--duration",
            "3.5",
            "--gains",
            &row["gains"],
            "--payload-step",
            &row["payload_step_mass"],
            "--payload-step-time",
            &row["payload_step_time"],
            "--metrics-json",
            json.to_str().unwrap(),
        ];
        let run = pm_sim(&args, dir.path());
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let value: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let mut metrics = std::collections::BTreeMap::new();
        flat_json("", &value, &mut metrics);
        assert!(metrics.len() >= 47, "{metrics:?}");
        for (name, want) in &metrics {
            if want.is_empty() && !row.contains_key(name) {
                // A metric the run does not have (`null`): every cell of
                // its columns is empty (`joint_rms_3_5_1` … `_4`).
                let cells: Vec<&String> = row
                    .iter()
                    .filter(|(k, _)| {
                        k.strip_prefix(name.as_str())
                            .and_then(|rest| rest.strip_prefix('_'))
                            .is_some_and(|n| n.parse::<usize>().is_ok())
                    })
                    .map(|(_, v)| v)
                    .collect();
                assert_eq!(cells.len(), 4, "{name}");
                assert!(cells.iter().all(|c| c.is_empty()), "{name}: {cells:?}");
                continue;
            }
            let got = metric_cell(row, name);
            if want.is_empty() || got.is_empty() {
                assert_eq!(got, want, "{name} of run {}", row["id"]);
            } else if let (Ok(a), Ok(b)) = (got.parse::<f64>(), want.parse::<f64>()) {
                assert_eq!(
                    a.to_bits(),
                    b.to_bits(),
                    "{name} of run {}: {got} {want}",
                    row["id"]
                );
            } else {
                assert_eq!(got, want, "{name} of run {}", row["id"]);
            }
        }
        stops.push((
            metric_cell(row, "duration").parse::<f64>().unwrap(),
            row["joint_rms_3_5_1"].is_empty(),
        ));
    }
    stops.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Each kind of run is there: stopped before 0.5 s (twice with the
    // paper's gains ... and with the step at 9 s), between 1 and 3 s, after
    // 3 s, and complete.
    let kinds = |lo: f64, hi: f64| stops.iter().filter(|s| s.0 >= lo && s.0 < hi).count();
    assert!(kinds(0.0, 0.5) >= 1, "{stops:?}");
    assert_eq!(kinds(1.0, 3.0), 1, "{stops:?}");
    assert_eq!(kinds(3.0, 3.49), 1, "{stops:?}");
    assert_eq!(kinds(3.49, 3.6), 1, "{stops:?}");
    for (t, empty) in &stops {
        assert_eq!(*empty, *t < 3.0, "{stops:?}");
    }
}

#[test]
fn a_half_done_file_resumes_to_the_rows_of_one_uninterrupted_sweep() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("s.toml"),
        "[base]\nduration = 3.1\n[grid]\ngains = [\"default\", \"paper\"]\nseed = [1, 2]\n",
    )
    .unwrap();
    let ok = |args: &[&str]| {
        let o = pm_sim(args, dir.path());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    ok(&["sweep", "--quiet", "--out", "whole.csv", "s.toml"]);
    ok(&[
        "sweep", "--quiet", "--limit", "2", "--out", "part.csv", "s.toml",
    ]);
    let said = ok(&["sweep", "--quiet", "--out", "part.csv", "s.toml"]);
    assert!(
        said.contains("4 runs in the spec, 2 already done, 2 run now"),
        "{said}"
    );
    let sorted = |name: &str| {
        let mut lines: Vec<String> = std::fs::read_to_string(dir.path().join(name))
            .unwrap()
            .lines()
            .map(String::from)
            .collect();
        lines.sort();
        lines
    };
    let whole = sorted("whole.csv");
    assert_eq!(whole.len(), 5);
    assert_eq!(whole, sorted("part.csv"));
}

#[test]
fn a_file_of_another_columns_version_is_refused_before_any_run() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), "[base]\nduration = 0.1\n").unwrap();
    // Today's header, as the sweep writes it, with the optional metric
    // joint_rms_3_5 as the one column of the version that had the defect.
    let o = pm_sim(
        &[
            "sweep", "--quiet", "--limit", "0", "--out", "new.csv", "s.toml",
        ],
        dir.path(),
    );
    assert!(o.status.success());
    let header = std::fs::read_to_string(dir.path().join("new.csv")).unwrap();
    let old = header.replace(
        "joint_rms_3_5_1,joint_rms_3_5_2,joint_rms_3_5_3,joint_rms_3_5_4",
        "joint_rms_3_5",
    );
    assert_ne!(old, header);
    std::fs::write(dir.path().join("old.csv"), &old).unwrap();
    let o = pm_sim(
        &["sweep", "--quiet", "--out", "old.csv", "s.toml"],
        dir.path(),
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("\"joint_rms_3_5\" in the file, \"joint_rms_3_5_1\" in this version"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("old.csv")).unwrap(),
        old
    );
}

/// `examples/NAME` with every grid axis cut to its first and last value
/// and at most two random draws, at its full duration.
fn reduced(name: &str, params: Option<&std::path::Path>) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name);
    let mut spec: toml::Table = std::fs::read_to_string(path).unwrap().parse().unwrap();
    if let Some(toml::Value::Table(grid)) = spec.get_mut("grid") {
        for (_, axis) in grid.iter_mut() {
            if let toml::Value::Array(values) = axis {
                let ends = [values[0].clone(), values[values.len() - 1].clone()];
                *values = ends.into_iter().collect();
                values.dedup();
            }
        }
    }
    if let Some(toml::Value::Table(random)) = spec.get_mut("random") {
        random.insert("draws".into(), toml::Value::Integer(2));
    }
    if let (Some(p), Some(toml::Value::Table(base))) = (params, spec.get_mut("base")) {
        base.insert(
            "params".into(),
            toml::Value::String(p.display().to_string()),
        );
    }
    spec.to_string()
}

#[test]
fn the_documented_specs_run_at_full_duration_on_a_reduced_grid() {
    let dir = tempfile::tempdir().unwrap();
    // The compensated spec's params file: the model's own parameters and a
    // friction table, written here (the docs identify it from a run).
    let params = dir.path().join("real.toml");
    let plant = pm_sim::scenario::plant_preset(
        pm_sim::scenario::Preset::Realistic,
        pm_core::Params::paper(),
        1,
    );
    let mut file = pm_sim::params_file::ParamsFile::of(pm_core::Params::paper());
    file.friction = [pm_core::friction::LimbFriction {
        viscous: plant.friction.viscous,
        coulomb: plant.friction.coulomb,
        offset: 0.0,
    }; pm_core::LIMBS];
    file.write(&params).unwrap();
    for (name, runs) in [
        ("sweep_map.toml", 8),
        ("sweep_monte_carlo.toml", 4),
        ("sweep_force_loop.toml", 4),
        ("sweep_compensated.toml", 8),
    ] {
        let spec = dir.path().join(name);
        let with = (name == "sweep_compensated.toml").then_some(params.as_path());
        std::fs::write(&spec, reduced(name, with)).unwrap();
        let csv = dir.path().join(format!("{name}.csv"));
        let o = pm_sim(
            &[
                "sweep",
                "--quiet",
                "--out",
                csv.to_str().unwrap(),
                spec.to_str().unwrap(),
            ],
            dir.path(),
        );
        let said = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{name}: {said} {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(
            said.contains(&format!("{runs} runs in the spec")),
            "{name}: {said}"
        );
        let rows = csv_rows(&csv);
        assert_eq!(rows.len(), runs, "{name}");
        // No run could not start; the runs that completed reached 3 s and
        // so have every per-limb cell of joint_rms_3_5.
        for row in &rows {
            assert_ne!(row["status"], "error", "{name}: {row:?}");
            let long = metric_cell(row, "duration").parse::<f64>().unwrap() >= 3.0;
            assert_eq!(!row["joint_rms_3_5_4"].is_empty(), long, "{name}: {row:?}");
        }
    }
}

#[test]
fn docs_sweeps_md_names_every_column() {
    let doc = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/sweeps.md"),
    )
    .unwrap();
    let columns = pm_sim::sweep::columns();
    assert!(doc.contains(&format!("the same {} columns", columns.len())));
    for c in &columns {
        // A per-limb or per-coordinate column by its family (`name_*`,
        // `name_1` … `_4`).
        let family = c.trim_end_matches(|ch: char| ch.is_ascii_digit());
        let listed = doc.contains(&format!("`{c}`"))
            || (family.ends_with('_') && doc.contains(&format!("`{family}*`")))
            || (family.ends_with('_') && doc.contains(&format!("`{family}1`")));
        assert!(listed, "docs/sweeps.md does not name the column {c}");
    }
}
