//! The tool tip and the machine-tool test paths (SPEC §7) against
//! independent references: closed forms of the tip, the platform twist of
//! eq 4, central differences, a plain quadrature of the arc length, and the
//! stroke of every point.

mod common;

use core::f64::consts::{PI, TAU};
use pm_core::inverse_kinematics::{check_stroke, inverse_kinematics};
use pm_core::jacobian::platform_jacobian;
use pm_core::pose::pose;
use pm_core::tool::{Tool, angle_between, tool_axis, tool_tip, tool_tracking};
use pm_core::trajectory::{
    CircleConfig, CircleTest, ConeConfig, ConeTest, DEFAULT_FEED, DEFAULT_RAMP_TIME, Direction,
    FeedRamp, PathPoint, TipPath,
};
use pm_core::{KinematicsError, Params, Real, TaskVector, TrajectoryError, Vec3};
use rand::Rng;

fn tip_of(tool: &Tool, x: &TaskVector) -> Vec3 {
    tool_tip(tool, &pose(x).unwrap())
}

#[test]
fn the_home_tip_is_at_0_0_0_9() {
    let tip = tip_of(&Tool::default(), &TaskVector::new(0.7, 0.0, 0.0));
    assert!((tip - Vec3::new(0.0, 0.0, 0.9)).amax() < 1e-15, "{tip}");
}

/// At α = 0 a β rotation turns the tool about the platform's v axis = y
/// through A = [0, 0, z]: the tip moves on a circle of radius L about A,
/// a chord of 2 L sin(|δβ|/2), and the axis turns by |δβ|.
#[test]
fn a_pure_beta_rotation_moves_the_tip_on_a_circle_about_a() {
    let tool = Tool::new(0.25).unwrap();
    let l = tool.length();
    for beta in [-0.5, -1e-4, 0.0, 0.3] {
        let x = TaskVector::new(0.68, 0.0, beta);
        let want = Vec3::new(l * beta.sin(), 0.0, 0.68 + l * beta.cos());
        assert!((tip_of(&tool, &x) - want).amax() < 1e-15);
        for delta in [1e-7, -2e-3, 0.4] {
            let moved = TaskVector::new(0.68, 0.0, beta + delta);
            let t = tool_tracking(&tool, &moved, &x).unwrap();
            let chord = 2.0 * l * (delta.abs() / 2.0).sin();
            assert!((t.tip_error - chord).abs() < 1e-15, "{t:?}");
            assert!((t.axis_error - delta.abs()).abs() < 1e-15 * delta.abs().max(1.0));
        }
    }
}

/// `ṫ = v_p + ω_p × (L R e_z)` with the platform twist of eq 4 equals the
/// central difference of the tip along a random motion.
#[test]
fn the_tip_velocity_is_the_platform_twist_at_the_tip() {
    let params = Params::paper();
    let tool = Tool::default();
    let mut rng = common::rng(19);
    for _ in 0..200 {
        let x = common::pose_in_workspace(&params, &mut rng);
        let xdot = common::velocity(&mut rng);
        let p = pose(&x).unwrap();
        let j = platform_jacobian(&p);
        let arm = tool_axis(&p) * tool.length();
        let twist = j.linear * xdot + (j.angular * xdot).cross(&arm);
        let h = 1e-6;
        let fd = (tip_of(&tool, &(x + xdot * h)) - tip_of(&tool, &(x - xdot * h))) / (2.0 * h);
        assert!((fd - twist).amax() < 1e-8, "{fd} vs {twist}");
    }
}

#[test]
fn tool_tracking_errors_are_norms_and_angles() {
    let tool = Tool::default();
    let mut rng = common::rng(5);
    let params = Params::paper();
    for _ in 0..100 {
        let x = common::pose_in_workspace(&params, &mut rng);
        let dx = TaskVector::new(
            rng.random_range(-1e-4..1e-4),
            rng.random_range(-1e-3..1e-3),
            rng.random_range(-1e-3..1e-3),
        );
        let t = tool_tracking(&tool, &(x + dx), &x).unwrap();
        assert_eq!(t.tip, tip_of(&tool, &(x + dx)));
        assert_eq!(t.tip_desired, tip_of(&tool, &x));
        assert!((t.tip_error - (t.tip - t.tip_desired).norm()).abs() < 1e-18);
        // The axis error against the rotation between the two frames: the
        // angle of R_dᵀ R's third column from e_z.
        let (a, d) = (pose(&(x + dx)).unwrap(), pose(&x).unwrap());
        let relative = d.rotation.transpose() * a.rotation;
        let c = relative[(2, 2)].clamp(-1.0, 1.0);
        let s = (relative[(0, 2)].powi(2) + relative[(1, 2)].powi(2)).sqrt();
        assert!((t.axis_error - s.atan2(c)).abs() < 1e-15);
    }
    assert_eq!(
        tool_tracking(
            &tool,
            &TaskVector::new(Real::NAN, 0.0, 0.0),
            &TaskVector::zeros()
        ),
        Err(KinematicsError::NotFinite)
    );
}

#[test]
fn the_feed_ramp_is_smooth_and_reaches_the_feed() {
    let ramp = FeedRamp {
        feed: 0.05,
        ramp_time: 0.4,
    };
    let h = 1e-6;
    let mut peak: Real = 0.0;
    for k in -10..=1000 {
        let t = Real::from(k) * 1e-3;
        let (m, r, p) = (ramp.travel(t - h), ramp.travel(t), ramp.travel(t + h));
        assert!(
            ((p.distance - m.distance) / (2.0 * h) - r.speed).abs() < 1e-10,
            "t {t}"
        );
        assert!(
            ((p.speed - m.speed) / (2.0 * h) - r.acceleration).abs() < 1e-7,
            "t {t}"
        );
        peak = peak.max(r.acceleration);
    }
    assert!((peak - 1.875 * 0.05 / 0.4).abs() < 1e-6, "{peak}");
    assert_eq!(ramp.travel(-1.0).distance, 0.0);
    let after = ramp.travel(2.0);
    assert_eq!((after.speed, after.acceleration), (0.05, 0.0));
    assert!((after.distance - 0.05 * (2.0 - 0.2)).abs() < 1e-15);
}

fn circle(direction: Direction) -> CircleTest {
    CircleTest::new(
        &Params::paper(),
        CircleConfig {
            direction,
            ..CircleConfig::default()
        },
    )
    .unwrap()
}

fn cone(direction: Direction) -> ConeTest {
    ConeTest::new(
        &Params::paper(),
        ConeConfig {
            direction,
            ..ConeConfig::default()
        },
    )
    .unwrap()
}

fn tests() -> Vec<(&'static str, Box<dyn TipPath>)> {
    vec![
        ("circle ccw", Box::new(circle(Direction::Ccw))),
        ("circle cw", Box::new(circle(Direction::Cw))),
        ("cone ccw", Box::new(cone(Direction::Ccw))),
        ("cone cw", Box::new(cone(Direction::Cw))),
    ]
}

/// Times over the ramp and one revolution after it.
fn times(path: &dyn TipPath) -> impl Iterator<Item = Real> {
    let end = DEFAULT_RAMP_TIME + path.revolution_time();
    let n = 997;
    (0..=n).map(move |k| end * Real::from(k) / Real::from(n))
}

#[test]
fn derivatives_match_central_differences() {
    let h = 1e-5;
    for (name, path) in tests() {
        for t in times(path.as_ref()) {
            let (r, plus, minus) = (
                path.reference(t),
                path.reference(t + h),
                path.reference(t - h),
            );
            let v = (plus.position - minus.position) / (2.0 * h);
            let a = (plus.velocity - minus.velocity) / (2.0 * h);
            assert!(
                (v - r.velocity).amax() < 1e-8,
                "{name} t {t}: {v} vs {}",
                r.velocity
            );
            assert!(
                (a - r.acceleration).amax() < 1e-7,
                "{name} t {t}: {a} vs {}",
                r.acceleration
            );
        }
    }
}

#[test]
fn the_path_derivatives_match_central_differences_in_phi() {
    let h = 1e-5;
    for (name, path) in tests() {
        for k in 0..360 {
            let phi = TAU * Real::from(k) / 360.0;
            let curves: [fn(&dyn TipPath, Real) -> PathPoint; 2] =
                [|p, phi| p.tip(phi), |p, phi| p.task(phi)];
            for f in curves {
                let (c, plus, minus) = (
                    f(path.as_ref(), phi),
                    f(path.as_ref(), phi + h),
                    f(path.as_ref(), phi - h),
                );
                assert!(
                    ((plus.value - minus.value) / (2.0 * h) - c.d1).amax() < 1e-9,
                    "{name} {phi}"
                );
                assert!(
                    ((plus.d1 - minus.d1) / (2.0 * h) - c.d2).amax() < 1e-9,
                    "{name} {phi}"
                );
            }
        }
    }
}

/// The trait's closed-form tip is where the kinematic chain puts the tool
/// of `X(φ)`, and the tip speed along the run is the ramp's, the feed after
/// it (central differences of the chain's tip, not the trait's).
#[test]
fn the_tip_follows_the_path_at_the_feed() {
    let h = 1e-5;
    for (name, path) in tests() {
        let tool = path.tool();
        for k in 0..720 {
            let phi = TAU * Real::from(k) / 720.0;
            let chain = tip_of(&tool, &path.task(phi).value);
            assert!((chain - path.tip(phi).value).amax() < 1e-14, "{name} {phi}");
        }
        for t in times(path.as_ref()) {
            let tip = |t| tip_of(&tool, &path.reference(t).position);
            let speed = ((tip(t + h) - tip(t - h)) / (2.0 * h)).norm();
            let want = path.feed().travel(t).speed;
            assert!(
                (speed - want).abs() < 1e-9,
                "{name} t {t}: {speed} vs {want}"
            );
            if t > DEFAULT_RAMP_TIME + h {
                assert!((speed - DEFAULT_FEED).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn the_circle_lies_in_x_0_at_height_h_with_radius_rho() {
    for direction in [Direction::Ccw, Direction::Cw] {
        let c = circle(direction);
        let cfg = *c.config();
        let mut previous: Option<Real> = None;
        for t in times(&c) {
            let r = c.reference(t);
            let tip = tip_of(&cfg.tool, &r.position);
            assert!(tip.x.abs() < 1e-15 && r.position[2] == 0.0);
            let radius = (tip.y.powi(2) + (tip.z - cfg.height).powi(2)).sqrt();
            assert!((radius - cfg.radius).abs() < 1e-14, "t {t}: {radius}");
            // Seen from +x (y right, z up), counter-clockwise turns the
            // angle from +y towards +z positive.
            let angle = (tip.z - cfg.height).atan2(tip.y);
            if let Some(p) = previous {
                let step = (angle - p + PI).rem_euclid(TAU) - PI;
                let sign = if direction == Direction::Ccw {
                    1.0
                } else {
                    -1.0
                };
                assert!(step * sign >= 0.0, "{direction:?} t {t}: {step}");
            }
            previous = Some(angle);
        }
        let start = c.reference(0.0);
        assert_eq!(start.position, TaskVector::new(0.9 + 0.02 - 0.2, 0.0, 0.0));
        assert_eq!(
            (start.velocity, start.acceleration),
            (TaskVector::zeros(), TaskVector::zeros())
        );
        assert_eq!(c.reference(-1.0), start);
        assert!((c.perimeter() - TAU * 0.02).abs() < 1e-16);
        assert!((c.revolution_time() - TAU * 0.02 / DEFAULT_FEED).abs() < 1e-12);
    }
}

#[test]
fn the_cone_keeps_its_tilt_and_the_tip_at_height_h() {
    for direction in [Direction::Ccw, Direction::Cw] {
        let c = cone(direction);
        let cfg = *c.config();
        let [a, b] = c.semi_axes();
        let mut previous: Option<Real> = None;
        for t in times(&c) {
            let r = c.reference(t);
            let p = pose(&r.position).unwrap();
            let tilt = angle_between(&tool_axis(&p), &Vec3::z());
            assert!((tilt - cfg.tilt).abs() < 1e-14, "t {t}: {tilt}");
            let tip = tool_tip(&cfg.tool, &p);
            assert!((tip.z - cfg.height).abs() < 1e-14, "t {t}: {tip}");
            assert!(((tip.x / a).powi(2) + (tip.y / b).powi(2) - 1.0).abs() < 1e-13);
            // Seen from +z (x right, y up), counter-clockwise turns the
            // axis's azimuth positive.
            let n = tool_axis(&p);
            let azimuth = n.y.atan2(n.x);
            if let Some(q) = previous {
                let step = (azimuth - q + PI).rem_euclid(TAU) - PI;
                let sign = if direction == Direction::Ccw {
                    1.0
                } else {
                    -1.0
                };
                assert!(step * sign >= 0.0, "{direction:?} t {t}: {step}");
            }
            previous = Some(azimuth);
        }
        let start = c.reference(0.0).position;
        let z = 0.9 - 0.2 * cfg.tilt.cos();
        assert!(
            (start - TaskVector::new(z, 0.0, cfg.tilt)).amax() < 1e-15,
            "{start}"
        );
    }
}

/// The cone's arc length (Carlson's elliptic integral) against composite
/// Simpson on `|t'(φ)|`, its inverse, and the ellipse's perimeter.
#[test]
fn the_cone_arc_length_is_the_integral_of_the_tip_speed() {
    let c = cone(Direction::Ccw);
    let simpson = |phi: Real| {
        let n = 20_000;
        let dx = phi / Real::from(n);
        let f = |u: Real| c.tip(u).d1.norm();
        let mut sum = f(0.0) + f(phi);
        for k in 1..n {
            sum += f(Real::from(k) * dx) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        sum * dx / 3.0
    };
    for phi in [0.1, 1.0, PI / 2.0, 2.0, PI, 4.5, TAU, 9.0, -2.5] {
        let s = c.arc_length(phi);
        assert!(
            (s - simpson(phi)).abs() < 1e-12,
            "{phi}: {s} vs {}",
            simpson(phi)
        );
        assert!((c.phase_at(s) - phi).abs() < 1e-13, "{phi}");
    }
    assert!((c.perimeter() - simpson(TAU)).abs() < 1e-12);
    for k in -7..30 {
        let d = Real::from(k) * 0.137;
        assert!((c.arc_length(c.phase_at(d)) - d).abs() < 1e-14, "{d}");
    }
}

#[test]
fn every_point_is_inside_the_stroke() {
    let params = Params::paper();
    for (name, path) in tests() {
        for t in times(path.as_ref()) {
            let x = path.reference(t).position;
            let limbs = inverse_kinematics(&params, &x).unwrap();
            assert_eq!(
                check_stroke(&params, &limbs.lengths),
                Ok(()),
                "{name} t {t}"
            );
        }
    }
}

#[test]
fn settings_the_head_cannot_run_are_refused() {
    let params = Params::paper();
    let circle_with = |f: fn(&mut CircleConfig)| {
        let mut c = CircleConfig::default();
        f(&mut c);
        CircleTest::new(&params, c)
    };
    let cone_with = |f: fn(&mut ConeConfig)| {
        let mut c = ConeConfig::default();
        f(&mut c);
        ConeTest::new(&params, c)
    };
    assert!(matches!(
        circle_with(|c| c.radius = 0.0),
        Err(TrajectoryError::OutOfRange { name: "radius", .. })
    ));
    assert!(matches!(
        circle_with(|c| c.radius = 1.0),
        Err(TrajectoryError::OutOfRange { name: "radius", .. })
    ));
    assert!(matches!(
        circle_with(|c| c.feed.feed = -1.0),
        Err(TrajectoryError::OutOfRange { name: "feed", .. })
    ));
    assert!(matches!(
        circle_with(|c| c.feed.ramp_time = Real::NAN),
        Err(TrajectoryError::NotFinite { name: "ramp_time" })
    ));
    assert!(matches!(
        circle_with(|c| c.radius = 0.5),
        Err(TrajectoryError::Unreachable { .. })
    ));
    assert!(matches!(
        cone_with(|c| c.tilt = PI / 2.0),
        Err(TrajectoryError::OutOfRange { name: "tilt", .. })
    ));
    assert!(matches!(
        cone_with(|c| c.tilt = 0.0),
        Err(TrajectoryError::OutOfRange { name: "tilt", .. })
    ));
    assert!(matches!(
        cone_with(|c| c.height = Real::INFINITY),
        Err(TrajectoryError::NotFinite { name: "height" })
    ));
    // 60° of tilt is beyond the stroke.
    let e = cone_with(|c| c.tilt = PI / 3.0).unwrap_err();
    assert!(
        matches!(
            e,
            TrajectoryError::Unreachable {
                error: KinematicsError::OutOfStroke { .. },
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("out of reach"), "{e}");
}
