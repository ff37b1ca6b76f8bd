//! The machine-tool tests (SPEC §7) as scenarios: the contour error against
//! closed forms (the distance to a circle; offsets along an ellipse's
//! normal), its difference from the tracking error, the run's report over
//! whole revolutions, and the CLI's outputs read back independently.

mod common;

use core::f64::consts::TAU;
use pm_core::Params;
use pm_core::control::hybrid::HybridMode;
use pm_core::tool::Tool;
use pm_core::trajectory::Direction;
use pm_core::{Real, Vec3};
use pm_sim::machine_test::{ContourPath, MachineTest, TestKind, TestSettings, run_test};
use pm_sim::scenario::{ControllerKind, GainSet, Preset, Scenario, paper_scenario};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::process::Command;

fn test(kind: TestKind, direction: Direction) -> MachineTest {
    let settings = TestSettings {
        direction,
        ..TestSettings::default()
    };
    MachineTest::new(kind, &settings, Tool::default(), &Params::paper()).unwrap()
}

fn rng() -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(19)
}

/// Any point's distance to the circle of radius ρ about `[0, 0, h]` in the
/// plane x = 0 is `√(x² + (r − ρ)²)`, `r` its distance from the circle's
/// axis; the deviation is `r − ρ` for a point in the plane.
#[test]
fn the_circle_contour_is_the_distance_to_the_circle() {
    let path = ContourPath::new(test(TestKind::Circle, Direction::Ccw));
    let (rho, h) = (0.02, 0.9);
    let mut rng = rng();
    for _ in 0..2000 {
        let q = Vec3::new(
            rng.random_range(-1e-4..1e-4),
            rng.random_range(-0.03..0.03),
            h + rng.random_range(-0.03..0.03),
        );
        let r = (q.y.powi(2) + (q.z - h).powi(2)).sqrt();
        if r < 0.005 {
            continue;
        }
        let want = (q.x.powi(2) + (r - rho).powi(2)).sqrt();
        let n = path.nearest(&q);
        assert!((n.distance - want).abs() < 1e-12, "{q}: {n:?} vs {want}");
        assert!((n.deviation - (r - rho)).abs() < 1e-12, "{q}: {n:?}");
        // SPEC §7's φ: t = [0, ρ sin φ, h + ρ cos φ].
        let phi = q.y.atan2(q.z - h).rem_euclid(TAU);
        let dphi = (n.phase - phi + TAU / 2.0).rem_euclid(TAU) - TAU / 2.0;
        assert!(dphi.abs() < 1e-9, "{q}: {} vs {phi}", n.phase);
    }
}

/// A point offset from the ellipse along its in-plane normal by `d` (less
/// than the radius of curvature) has that point as its nearest, at
/// distance `|d|` and deviation `d`; an offset along the plane's normal
/// adds distance but no deviation.
#[test]
fn the_cone_contour_is_the_offset_along_the_ellipse_normal() {
    let t = test(TestKind::Cone, Direction::Cw);
    let path = ContourPath::new(t);
    let mut rng = rng();
    for _ in 0..2000 {
        let phi = rng.random_range(0.0..TAU);
        let d = rng.random_range(-5e-4..5e-4);
        let w = rng.random_range(-5e-4..5e-4);
        let p = t.path().tip(phi);
        let tangent = p.d1.normalize();
        let outward = tangent.cross(&Vec3::z());
        let q = p.value + outward * d + Vec3::z() * w;
        let n = path.nearest(&q);
        assert!(
            (n.distance - (d * d + w * w).sqrt()).abs() < 1e-12,
            "{phi} {d} {w}: {n:?}"
        );
        assert!((n.deviation - d).abs() < 1e-12, "{phi} {d}: {n:?}");
        let dphi = (n.phase - phi + TAU / 2.0).rem_euclid(TAU) - TAU / 2.0;
        assert!(dphi.abs() < 1e-8, "{phi}: {}", n.phase);
    }
}

/// A tip that lags its reference along the path has a tracking error of
/// the lag but no contour error: the contour is not the tracking error.
#[test]
fn a_tip_lagging_along_the_path_has_no_contour_error() {
    for kind in [TestKind::Circle, TestKind::Cone] {
        let t = test(kind, Direction::Ccw);
        let path = ContourPath::new(t);
        for k in 0..100 {
            let phi = TAU * Real::from(k) / 100.0;
            let (reference, lagging) = (t.path().tip(phi).value, t.path().tip(phi - 0.01).value);
            assert!((reference - lagging).norm() > 1e-4);
            let n = path.nearest(&lagging);
            assert!(n.distance < 1e-12, "{kind:?} {phi}: {n:?}");
        }
    }
}

fn scenario(preset: Preset) -> Scenario {
    paper_scenario(
        ControllerKind::BpNetwork,
        HybridMode::WrenchConsistent,
        preset,
        GainSet::Default,
        Params::paper(),
        3,
    )
    .unwrap()
}

#[test]
fn a_run_reports_its_whole_revolutions_after_the_ramp() {
    let t = test(TestKind::Circle, Direction::Cw);
    let mut s = scenario(Preset::Realistic);
    let ts = s.controller.sample_time;
    s.duration = t.duration(1, ts);
    let period = t.path().revolution_time();
    assert!((s.duration - 0.5 - period).abs() < ts);
    let mut seen = 0;
    let run = run_test(&s, &t, |sample, p| {
        assert_eq!(sample.t, p.t);
        seen += 1;
    })
    .unwrap();
    let r = &run.result;
    assert!(r.stopped.is_none() && r.metrics.stable);
    assert_eq!(seen, r.samples.len());
    let c = r.metrics.contour.as_ref().expect("a contour report");
    assert_eq!((c.test.as_str(), c.direction.as_str()), ("circle", "cw"));
    assert_eq!((c.window_start, c.revolutions), (0.5, 1));
    assert!((c.window_end - 0.5 - period).abs() < 1e-12);
    let inside: Vec<_> = run
        .points
        .iter()
        .filter(|p| p.t >= 0.5 - 1e-12 && p.t < c.window_end - 1e-12)
        .collect();
    assert_eq!(c.samples, inside.len());
    assert_eq!(c.samples, (period / ts).ceil() as usize);
    let rms = |f: fn(&&pm_sim::metrics::ContourPoint) -> f64| {
        (inside.iter().map(|p| f(p).powi(2)).sum::<f64>() / inside.len() as f64).sqrt()
    };
    assert!((c.contour_rms - rms(|p| p.contour)).abs() < 1e-15);
    assert!((c.tracking_rms - rms(|p| p.tracking)).abs() < 1e-15);
    // The reference tip is on the path: the contour error never exceeds
    // the tracking error.
    for p in &run.points {
        assert!(p.contour <= p.tracking + 1e-12, "{p:?}");
    }
    assert!(c.contour_max <= c.tracking_max + 1e-12 && c.contour_max > 0.0);
    assert!(c.deviation_min <= c.deviation_max);
    // The run's tool-tip metrics are of the same tip.
    assert!(r.metrics.tcp_max_1_5 > 0.0 && r.metrics.tcp_max_1_5 <= c.tracking_max + 1e-12);
    // A run that ends within the first revolution has no report.
    s.duration = 2.0;
    let short = run_test(&s, &t, |_, _| {}).unwrap();
    assert!(short.result.metrics.contour.is_none());
}

#[test]
fn the_cli_runs_both_tests_and_writes_their_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let (json, csv, mcap) = (
        dir.path().join("m.json"),
        dir.path().join("polar.csv"),
        dir.path().join("run.mcap"),
    );
    let out = Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["paper", "--trajectory", "circle", "--direction", "cw"])
        .arg("--metrics-json")
        .arg(&json)
        .arg("--polar-csv")
        .arg(&csv)
        .arg("--out")
        .arg(&mcap)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("circle cw: 1 revolution(s)"), "{stdout}");
    assert!(stdout.contains("contour deviation"), "{stdout}");
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let c = &metrics["contour"];
    for key in [
        "tracking_rms",
        "tracking_max",
        "contour_rms",
        "contour_max",
        "window_start",
        "window_end",
    ] {
        assert!(c[key].is_f64(), "{key}: {c}");
    }
    assert!(metrics["tcp_max_1_5"].is_f64());
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("test,direction,t,phase_d,phase,contour,deviation,tracking")
    );
    assert_eq!(lines.count() as u64, c["samples"].as_u64().unwrap());
    let recording = pm_sim::recording::Recording::read(&mcap).unwrap();
    assert_eq!(recording.tcp.len(), recording.task.len());
    assert_eq!(recording.contour.len(), recording.task.len());

    let cone = Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["paper", "--trajectory", "cone", "--tilt-deg", "10"])
        .output()
        .unwrap();
    assert!(
        cone.status.success(),
        "{}",
        String::from_utf8_lossy(&cone.stderr)
    );
    assert!(String::from_utf8_lossy(&cone.stdout).contains("cone ccw: 1 revolution(s)"));

    for (args, message) in [
        (
            &["--trajectory", "circle", "--duration", "1"][..],
            "--duration",
        ),
        (&["--trajectory", "circle", "--radius", "0"][..], "`radius`"),
        (
            &["--trajectory", "cone", "--tilt-deg", "60"][..],
            "out of reach",
        ),
        (&["--polar-csv", "x.csv"][..], "--polar-csv"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_pm-sim"))
            .arg("paper")
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(message), "{args:?}: {err}");
    }
}
