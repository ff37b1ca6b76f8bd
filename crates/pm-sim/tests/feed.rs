//! Feed override and feed hold on the S-shaped test program
//! (examples/paths/flank_wall.cl, issue 36), checked against what the
//! override must not break, computed here apart from the planner's own
//! check: the forces from the model's inverse dynamics through pm-core's
//! bounded distribution, the tip jerk from third differences of the
//! executed tip positions, and the head's reference against finite
//! differences of its own positions.

use pm_core::distribution::bounded;
use pm_core::dynamics::{Model, Wrench, body_jacobians, task_force};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::{Params, Real};
use pm_sim::path::feed::{Feed, FeedPlan, FeedScript, FeedSettings, MAX_OVERRIDE, trace};
use pm_sim::path::motion::path_reference;
use pm_sim::path::run::{FeedRun, path_scenario, run_plan};
use pm_sim::path::{Plan, PlanSettings, plan_program, read_program};
use pm_sim::sweep::{Controller, PresetName};

fn flank_wall() -> (Plan, Params) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paths");
    let program = read_program(&root.join("flank_wall.cl")).expect("reads");
    let params = Params::paper();
    let plan = plan_program(&program, &params, &PlanSettings::default()).expect("plans");
    (plan, params)
}

#[test]
fn at_full_feed_the_feed_gives_the_plan_sample_for_sample() {
    let (plan, params) = flank_wall();
    let fp = FeedPlan::new(&plan, &params, &FeedSettings::default()).expect("feed plan");
    let mut feed = Feed::new(&fp, 1.0).expect("feed");
    let m = &plan.motion;
    for (k, want) in m.samples.iter().enumerate() {
        let got = feed.state(m, want.t);
        assert_eq!(got, *want, "sample {k}");
        feed.advance(&fp);
    }
    assert!(feed.finished(m));
}

/// The tip path, tip speed and tip jerk of a trace, by differences of the
/// executed tip positions.
fn tip_jerk_by_differences(plan: &Plan, states: &[pm_sim::path::motion::PathState]) -> Real {
    let h = plan.motion.sample_time;
    let tips: Vec<_> = states
        .iter()
        .map(|st| plan.path.sample(st.s).tip[0])
        .collect();
    tips.windows(4)
        .map(|w| ((w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]) / (h * h * h)).norm())
        .fold(0.0, Real::max)
}

#[test]
fn an_override_of_100_50_150_keeps_the_force_and_jerk_limits_and_the_geometry() {
    let (plan, params) = flank_wall();
    let fp = FeedPlan::new(&plan, &params, &FeedSettings::default()).expect("feed plan");
    let script = FeedScript {
        overrides: FeedScript::parse_overrides("1.0:50,2.0:150").expect("parses"),
        holds: vec![],
    };
    let run = trace(&plan.motion, &fp, &script).expect("trace");
    let h = plan.motion.sample_time;
    let states: Vec<_> = run.iter().map(|f| f.state).collect();
    // The override acts: at 50 % plan time runs at half the rate, at 150 %
    // faster than the plan wherever the machine allows, never past 150 %.
    let mean_rate = |a: Real, b: Real| {
        let r: Vec<Real> = run
            .iter()
            .filter(|f| f.state.t >= a && f.state.t < b)
            .map(|f| f.rate[0])
            .collect();
        r.iter().sum::<Real>() / r.len() as Real
    };
    let (slow, fast) = (mean_rate(1.3, 1.9), mean_rate(2.3, 3.0));
    eprintln!(
        "rate at 50 %: {slow:.4}, at 150 %: {fast:.4}; motion {:.3} s (plan {:.3} s); changes wait on {:.1} %",
        states.last().unwrap().t,
        plan.motion.duration(),
        fp.blocked_share() * 100.0
    );
    assert!((slow - 0.5).abs() < 1e-3, "{slow}");
    assert!(fast > 1.2, "{fast}");
    assert!(run.iter().all(|f| f.rate[0] <= MAX_OVERRIDE + 1e-12));
    assert!(plan.path.length() - states.last().unwrap().s < 1e-12);
    // The tip jerk by third differences within the plan's limit.
    let jerk = tip_jerk_by_differences(&plan, &states);
    eprintln!(
        "tip jerk by differences {jerk:.2} m/s³ of {:.0}",
        plan.motion.jerk_limit
    );
    assert!(jerk <= plan.motion.jerk_limit * 1.02, "{jerk}");
    // The reference's velocity is the difference of its positions (the
    // composition X'(s) ṡ of the scaled path state is consistent).
    let refs: Vec<_> = states
        .iter()
        .map(|st| path_reference(&plan.path, st))
        .collect();
    let mut worst_velocity: Real = 0.0;
    for k in 1..refs.len() - 1 {
        let fd = (refs[k + 1].position - refs[k - 1].position) / (2.0 * h);
        worst_velocity = worst_velocity.max((fd - refs[k].velocity).amax());
    }
    eprintln!("reference velocity against central differences: {worst_velocity:.2e}");
    assert!(worst_velocity < 1e-4, "{worst_velocity}");
    // The forces of the executed reference, by the model and the bounded
    // distribution, inside the planner's bounds.
    let bounds = plan.problem.limits.force;
    let mut peak: Real = 0.0;
    for r in &refs {
        let limbs = inverse_kinematics(&params, &r.position).expect("reachable");
        let bj = body_jacobians(&params, &limbs, Model::Paper);
        let f = task_force(&bj, &r.velocity, &r.acceleration, &Wrench::zero()).expect("force");
        let d = bounded(&bj.inverse_jacobian, &f, &bounds).expect("forces within the bounds");
        peak = peak.max(d.forces.amax());
    }
    eprintln!("peak force {peak:.1} N of {:.0} N", bounds.max.max());
    // The feed never above the override's times the programmed feed.
    for (f, st) in run.iter().zip(&states) {
        let p = plan.path.sample(st.s);
        let feed = p.tip[1].norm() * st.speed;
        assert!(
            feed <= MAX_OVERRIDE * plan.path.feed_at(st.s) * (1.0 + 1e-6) + 1e-9,
            "{feed} at t = {}",
            f.state.t
        );
    }
}

#[test]
fn a_feed_hold_from_full_feed_stops_on_the_path_within_the_jerk_limited_distance_and_resumes() {
    let (plan, _) = flank_wall();
    let scenario = path_scenario(Controller::Bpnn, PresetName::Ideal, None, 1).expect("scenario");
    let feed = FeedRun {
        script: FeedScript {
            overrides: vec![],
            holds: FeedScript::parse_holds("2.5:3.2").expect("parses"),
        },
        settings: FeedSettings::default(),
    };
    let run = run_plan(&scenario, &plan, &feed, |_, _| {}).expect("runs");
    let report = run.report.feed.as_ref().expect("feed report");
    let hold = report.holds[0];
    eprintln!("{}", run.report);
    // From full feed: the plan's programmed feed there (1000 mm/min).
    assert!((hold.speed - 1.0 / 60.0).abs() < 1e-3, "{}", hold.speed);
    assert!(
        hold.distance <= hold.stop_distance * 1.01 && hold.distance >= 0.9 * hold.stop_distance,
        "{} against {}",
        hold.distance,
        hold.stop_distance
    );
    assert!(hold.t_held < 3.2);
    // Held on the path: the tip within 1 µm of the geometry.
    assert!(hold.contour_held <= 1e-6, "{}", hold.contour_held);
    assert!(hold.contour_held > 0.0, "the held samples were measured");
    // The reference stands still while held, and resumes to the end.
    let held: Vec<_> = run.points.iter().filter(|p| p.hold == 2).collect();
    assert!(held.len() > 300, "{}", held.len());
    assert!(held.iter().all(|p| p.s == held[0].s && p.feed == 0.0));
    let last = run.points.last().unwrap();
    assert!((last.s - plan.path.length()).abs() < 1e-12);
    assert!(run.report.completed);
    assert!(report.duration > plan.motion.duration() + 0.6);
}

#[test]
fn a_script_that_never_ends_or_is_malformed_is_refused() {
    let (plan, params) = flank_wall();
    let fp = FeedPlan::new(&plan, &params, &FeedSettings::default()).expect("feed plan");
    let stopped = FeedScript {
        overrides: vec![(1.0, 0.0)],
        holds: vec![],
    };
    assert_eq!(
        trace(&plan.motion, &fp, &stopped).unwrap_err().to_string(),
        "the script leaves the feed stopped after 1 s: the program never ends"
    );
    for (text, want) in [
        ("1:200", "the feed override must be 0 to 150 %, got 200 %"),
        ("1:NaN", "\"1:NaN\": expected T:PERCENT with a time ≥ 0 (s)"),
        ("2:50,1:60", "\"1:60\": the times must increase"),
        ("-1:50", "\"-1:50\": expected T:PERCENT with a time ≥ 0 (s)"),
    ] {
        assert_eq!(FeedScript::parse_overrides(text).unwrap_err(), want);
    }
    assert_eq!(
        FeedScript::parse_holds("2:1").unwrap_err(),
        "hold 2:1: the resume must come after the hold"
    );
    assert_eq!(
        FeedScript::parse_holds("1:3,2:4").unwrap_err(),
        "holds must not overlap"
    );
    assert_eq!(
        FeedScript::parse_holds("3:4,1:2").unwrap_err(),
        "\"1:2\": the times must increase"
    );
    let mut feed = Feed::new(&fp, 1.0).expect("feed");
    assert!(feed.set_override(Real::NAN).is_err());
    assert!(feed.set_override(1.6).is_err());
    assert_eq!(feed.override_fraction(), 1.0);
    assert!(
        FeedPlan::new(
            &plan,
            &params,
            &FeedSettings {
                acceleration: 0.0,
                jerk: None
            }
        )
        .is_err()
    );
}

#[test]
fn the_axes_derivatives_are_the_differences_of_the_axes() {
    // Richardson-extrapolated central differences (error O(d⁴)) of g(s).
    let (plan, _) = flank_wall();
    let len = plan.path.length();
    let g = |s: Real| plan.path.sample(s).axes;
    let d1 = |s: Real, d: Real| (g(s + d) - g(s - d)) / (2.0 * d);
    let d2 = |s: Real, d: Real| (g(s + d) - 2.0 * g(s) + g(s - d)) / (d * d);
    let tip = |s: Real| plan.path.sample(s).tip[0];
    let tip2 = |s: Real, d: Real| (tip(s + d) - 2.0 * tip(s) + tip(s - d)) / (d * d);
    let (mut worst1, mut worst2, mut tip_worst): (Real, Real, Real) = (0.0, 0.0, 0.0);
    for k in 1..200 {
        let s = len * k as Real / 200.0;
        let p = plan.path.sample(s);
        let d = 2e-5;
        let g1 = (4.0 * d1(s, d / 2.0) - d1(s, d)) / 3.0;
        let g2 = (4.0 * d2(s, d / 2.0) - d2(s, d)) / 3.0;
        worst1 = worst1.max((g1 - p.axes_derivatives[0]).norm());
        worst2 =
            worst2.max((g2 - p.axes_derivatives[1]).norm() / (1.0 + p.axes_derivatives[1].norm()));
        let t2 = (4.0 * tip2(s, d / 2.0) - tip2(s, d)) / 3.0;
        tip_worst = tip_worst.max((t2 - p.tip[2]).norm() / (1.0 + p.tip[2].norm()));
    }
    eprintln!(
        "g' against differences {worst1:.2e}, g'' {worst2:.2e}, the tip's t'' {tip_worst:.2e} (relative)"
    );
    // The differences themselves miss the smoothing's own t'' by
    // `tip_worst` (~1e-3): g'' is held to ten times that scale, far below
    // what a wrong term (of order 1) would give.
    assert!(worst1 < 1e-6, "{worst1}");
    assert!(worst2 < 1e-2 && tip_worst < 1e-2, "{worst2}, {tip_worst}");
}

#[test]
fn pm_sim_path_scripts_the_operator_and_refuses_a_bad_script() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paths");
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("run.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["path", root.join("flank_wall.cl").to_str().unwrap()])
        .args(["--override", "1.0:50,2.0:150", "--hold", "3.0:3.6"])
        .args(["--metrics-json", json.to_str().unwrap()])
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("hold at 3.000 s"), "{stdout}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let hold = &report["path"]["feed"]["holds"][0];
    let (distance, stop) = (
        hold["distance"].as_f64().unwrap(),
        hold["stop_distance"].as_f64().unwrap(),
    );
    assert!(
        distance <= stop * 1.01 && distance > 0.9 * stop,
        "{distance} vs {stop}"
    );
    assert!(hold["contour_held"].as_f64().unwrap() <= 1e-6, "{hold}");
    assert!(report["path"]["completed"].as_bool().unwrap());
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_pm-sim"))
        .args(["path", root.join("flank_wall.cl").to_str().unwrap()])
        .args(["--override", "1.0:170"])
        .output()
        .expect("runs");
    assert!(!bad.status.success());
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.contains("--override: the feed override must be 0 to 150 %, got 170 %"),
        "{stderr}"
    );
}
