//! The paper's scenario end to end: the bar of the defaults, the behaviour
//! of the paper's gains, determinism, the plant's energy balance, and the
//! CLI's outputs read back by independent readers.

mod common;

use core::num::NonZeroUsize;
use nalgebra::Vector3;
use pm_core::control::hybrid::HybridMode;
use pm_core::{JointVector, ParamValues, Params, TaskVector};
use pm_sim::integrators::FixedStep;
use pm_sim::plant::{Integration, Plant};
use pm_sim::scenario::{
    ControllerKind, GainSet, Preset, RunResult, paper_scenario, plant_preset, run,
};
use std::process::Command;

fn paper_run(kind: ControllerKind, mode: HybridMode, preset: Preset, gains: GainSet) -> RunResult {
    let s = paper_scenario(kind, mode, preset, gains, Params::paper(), 7).unwrap();
    run(&s, |_| {}).unwrap()
}

fn worst(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |a, b| a.max(*b))
}

#[test]
fn proposed_controller_on_the_ideal_plant_meets_the_bar() {
    let r = paper_run(
        ControllerKind::BpNetwork,
        HybridMode::WrenchConsistent,
        Preset::Ideal,
        GainSet::Default,
    );
    let m = &r.metrics;
    // 5 s of eq 44 after the lead-in from rest (t < 0).
    let on_eq_44 = r.samples.iter().filter(|s| s.t >= 0.0).count();
    assert!(r.stopped.is_none() && m.stable && on_eq_44 == 5000);
    assert_eq!(m.samples, r.samples.len());
    assert!(worst(&m.joint_rms_1_5) <= 1e-5, "{m:?}");
    assert!(worst(&m.peak_force) <= 2000.0);
    // Limbs 1–3 take exactly the distribution's forces when limb 4 follows its desired force.
    assert!(worst(&m.force_err_rms_1_5[..3]) < 1e-6);
}

#[test]
fn every_default_controller_and_mode_is_stable_on_both_presets() {
    for preset in [Preset::Ideal, Preset::Realistic] {
        for kind in [ControllerKind::BpNetwork, ControllerKind::Pid] {
            for mode in [HybridMode::WrenchConsistent, HybridMode::PaperSelection] {
                let r = paper_run(kind, mode, preset, GainSet::Default);
                assert!(
                    r.metrics.stable,
                    "{kind:?} {mode:?} {preset:?}: {:?}",
                    r.metrics
                );
            }
        }
    }
}

#[test]
fn the_papers_gains_are_run_and_reported_as_unstable() {
    for kind in [ControllerKind::BpNetwork, ControllerKind::Pid] {
        let r = paper_run(
            kind,
            HybridMode::WrenchConsistent,
            Preset::Ideal,
            GainSet::Paper,
        );
        assert!(!r.metrics.stable, "{kind:?}: {:?}", r.metrics);
    }
}

#[test]
fn runs_repeat_bit_for_bit_and_seeds_matter() {
    let s = paper_scenario(
        ControllerKind::BpNetwork,
        HybridMode::WrenchConsistent,
        Preset::Realistic,
        GainSet::Default,
        Params::paper(),
        3,
    )
    .unwrap();
    let bits = |r: &RunResult| -> Vec<u64> {
        r.samples
            .iter()
            .flat_map(|x| x.command.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
            .collect()
    };
    let (a, b) = (run(&s, |_| {}).unwrap(), run(&s, |_| {}).unwrap());
    assert_eq!(bits(&a), bits(&b));
    let mut other = s;
    other.plant.sensors.seed = 4;
    assert_ne!(bits(&a), bits(&run(&other, |_| {}).unwrap()));
}

#[test]
fn plant_conserves_energy_without_gravity_friction_or_force_and_dissipates_with_friction() {
    let mut v = ParamValues::paper();
    v.gravity = Vector3::zeros();
    let params = Params::new(v).unwrap();
    let x0 = TaskVector::new(0.7, 0.1, -0.2);
    for (integration, tolerance) in [
        (
            Integration::Fixed {
                method: FixedStep::Rk4,
                substeps: NonZeroUsize::new(4).unwrap(),
            },
            1e-8,
        ),
        (
            Integration::Fixed {
                method: FixedStep::BogackiShampine3,
                substeps: NonZeroUsize::new(4).unwrap(),
            },
            1e-6,
        ),
        (
            Integration::Adaptive {
                rtol: 1e-10,
                atol: 1e-12,
            },
            1e-8,
        ),
    ] {
        let mut config = plant_preset(Preset::Ideal, params, 0);
        config.integration = integration;
        let mut plant = Plant::new(config, &x0, &JointVector::zeros()).unwrap();
        // Set it moving: one period of a push, then free flight.
        plant
            .advance(&JointVector::new(40.0, -30.0, -40.0, 30.0), 1e-3)
            .unwrap();
        let e0 = plant.mechanical_energy().unwrap();
        for _ in 0..2000 {
            plant.advance(&JointVector::zeros(), 1e-3).unwrap();
        }
        let drift = (plant.mechanical_energy().unwrap() - e0) / e0;
        assert!(
            drift.abs() < tolerance,
            "{integration:?}: relative drift {drift:e}"
        );
    }
    let mut config = plant_preset(Preset::Realistic, params, 0);
    config.drive.time_constant = 0.0;
    let mut plant = Plant::new(config, &x0, &JointVector::zeros()).unwrap();
    plant
        .advance(&JointVector::new(40.0, -30.0, -40.0, 30.0), 1e-3)
        .unwrap();
    let mut previous = plant.mechanical_energy().unwrap();
    for _ in 0..500 {
        plant.advance(&JointVector::zeros(), 1e-3).unwrap();
        let e = plant.mechanical_energy().unwrap();
        assert!(e <= previous + 1e-12, "friction must dissipate");
        previous = e;
    }
}

#[test]
fn cli_writes_metrics_json_csv_and_an_mcap_file_python_reads() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, json, csv) = (
        dir.path().join("run.mcap"),
        dir.path().join("m.json"),
        dir.path().join("fig.csv"),
    );
    let out = Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["paper", "--controller", "pid", "--duration", "1.5", "--out"])
        .arg(&mcap)
        .arg("--metrics-json")
        .arg(&json)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("joint RMS [1,T]"), "{stdout}");
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for key in [
        "joint_rms_0_5",
        "joint_rms_1_5",
        "joint_max_1_5",
        "force_err_rms_1_5",
        "peak_force",
    ] {
        assert_eq!(metrics[key].as_array().map(Vec::len), Some(4), "{key}");
    }
    assert_eq!(metrics["task_rms_1_5"].as_array().map(Vec::len), Some(3));
    assert_eq!(metrics["controller"], "pid");
    assert_eq!(metrics["mode"], "wrench-consistent");
    assert_eq!(metrics["preset"], "ideal");
    assert_eq!(metrics["stable"], true);
    // 1.5 s of eq 44 after the default lead-in from rest (t < 0).
    let lead_in = pm_sim::lead_in::LeadIn::new(
        &pm_core::trajectory::paper_trajectory(0.0),
        &pm_core::tool::Tool::default(),
        &pm_sim::lead_in::LeadInLimits::default(),
    )
    .unwrap();
    let lead = (lead_in.duration() / 1e-3).ceil() as usize;
    let csv_text = std::fs::read_to_string(&csv).unwrap();
    let times: Vec<f64> = csv_text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(times.iter().filter(|t| **t < 0.0).count(), lead);
    assert_eq!(times.len(), lead + 1500);
    assert_eq!(metrics["samples"], lead + 1500);
    let script = r#"
import json, sys
from mcap.reader import make_reader
counts, metrics = {}, None
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
        json.loads(message.data)
    for m in reader.iter_metadata():
        if m.name == "metrics":
            metrics = json.loads(m.metadata["json"])
print(json.dumps({"counts": counts, "metrics": metrics}))
"#;
    let py = Command::new(common::python())
        .arg("-c")
        .arg(script)
        .arg(&mcap)
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    for topic in ["/task", "/joints", "/forces", "/controller", "/tf"] {
        assert_eq!(report["counts"][topic], lead + 1500, "{topic}");
    }
    assert_eq!(report["metrics"], metrics);
}

#[test]
fn cli_rejects_bad_arguments_with_a_message() {
    let out = Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["paper", "--payload=-1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("payload"));
    let out = Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["paper", "--controller", "lqr"])
        .output()
        .unwrap();
    assert!(!out.status.success());
}

#[test]
fn compensation_sets_parse_print_and_configure_the_controller() {
    use pm_sim::scenario::{Compensations, configure_compensation};
    // Every one of the 16 sets prints to a name that parses back to it.
    let mut seen = std::collections::HashSet::new();
    for bits in 0..16u8 {
        let set = Compensations {
            friction: bits & 1 != 0,
            lag: bits & 2 != 0,
            delay: bits & 4 != 0,
            observer: bits & 8 != 0,
        };
        let name = set.name();
        assert_eq!(Compensations::parse(&name), Ok(set), "{name}");
        assert!(seen.insert(name));
    }
    assert_eq!(Compensations::parse(" all "), Ok(Compensations::ALL));
    assert_eq!(
        Compensations::parse("observer,friction").map(|c| c.name()),
        Ok("friction,observer".to_owned())
    );
    for bad in ["", "friction,,lag", "lag,lag", "inertia", "all,lag"] {
        assert!(Compensations::parse(bad).is_err(), "{bad:?}");
    }
    // The preset's defaults: the paper's controller on ideal, the machine's
    // on realistic; the observer never in PaperSelection mode.
    let s = |preset, mode| {
        paper_scenario(
            ControllerKind::BpNetwork,
            mode,
            preset,
            GainSet::Default,
            Params::paper(),
            1,
        )
        .unwrap()
        .controller
    };
    let ideal = s(Preset::Ideal, HybridMode::WrenchConsistent);
    assert!(!ideal.lag_compensation && !ideal.delay_compensation && ideal.observer.is_none());
    let real = s(Preset::Realistic, HybridMode::WrenchConsistent);
    assert!(real.lag_compensation && real.delay_compensation && real.observer.is_some());
    assert_eq!(real.drive, Preset::Realistic.drive_model());
    assert!(real.friction.is_none(), "no params file, no friction table");
    assert!(
        s(Preset::Realistic, HybridMode::PaperSelection)
            .observer
            .is_none()
    );
    let paper = paper_scenario(
        ControllerKind::BpNetwork,
        HybridMode::WrenchConsistent,
        Preset::Realistic,
        GainSet::Paper,
        Params::paper(),
        1,
    )
    .unwrap()
    .controller;
    assert!(!paper.lag_compensation && paper.observer.is_none());
    // A table switches the feed-forward on only where the set says so.
    let table = [pm_core::friction::LimbFriction {
        viscous: 40.0,
        coulomb: 15.0,
        offset: 0.0,
    }; 4];
    let drive = Preset::Realistic.drive_model();
    let on = configure_compensation(real, drive, Some(&table), Compensations::ALL);
    assert_eq!(on.friction.map(|f| f.limbs), Some(table));
    let off = configure_compensation(
        on,
        drive,
        Some(&table),
        Compensations::parse("lag").unwrap(),
    );
    assert!(off.friction.is_none() && off.observer.is_none() && !off.delay_compensation);
    assert!(off.lag_compensation);
}
