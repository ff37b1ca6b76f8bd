//! The hybrid controller against independent references: the inverse
//! dynamics (feed-forward check), the wrench balance of each mode, the
//! discrete force-loop analysis, a closed loop on a test-local plant, and
//! its fault paths.

mod common;

use pm_core::control::force::{ForceErrorTiming, ForceLaw, ForceLawConfig};
use pm_core::control::hybrid::{
    DesiredForces, Fault, HybridConfig, HybridController, HybridMode, Measurement, PoseSource,
};
use pm_core::distribution::{ForceBounds, minimum_norm};
use pm_core::dynamics::{Model, Wrench, body_jacobians, task_force};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::inverse_jacobian;
use pm_core::trajectory::{Reference, paper_trajectory};
use pm_core::{JointVector, KinematicsError, Params, TaskVector};
use rand::Rng;

fn configs(p: Params) -> [(&'static str, HybridConfig); 2] {
    [
        ("proposed", HybridConfig::proposed(p).unwrap()),
        ("conventional", HybridConfig::conventional(p).unwrap()),
    ]
}

/// A measurement of the exact state (x, ẋ) with limb 4 reading `force`.
fn exact_measurement(p: &Params, x: &TaskVector, xd: &TaskVector, force: f64) -> Measurement {
    let l = inverse_kinematics(p, x).unwrap();
    Measurement {
        lengths: l.lengths,
        rates: inverse_jacobian(&l) * xd,
        force,
        vision: None,
    }
}

#[test]
fn on_the_reference_the_first_command_is_the_inverse_dynamics_force() {
    let p = Params::paper();
    let mut rng = common::rng(50);
    for _ in 0..100 {
        let r = Reference {
            position: common::pose_in_workspace(&p, &mut rng),
            velocity: common::velocity(&mut rng),
            acceleration: common::velocity(&mut rng) * 5.0,
        };
        let bj = body_jacobians(
            &p,
            &inverse_kinematics(&p, &r.position).unwrap(),
            Model::Paper,
        );
        let f = task_force(&bj, &r.velocity, &r.acceleration, &Wrench::zero()).unwrap();
        let tau = minimum_norm(&bj.inverse_jacobian, &f).unwrap();
        for (name, config) in configs(p) {
            for mode in [HybridMode::WrenchConsistent, HybridMode::PaperSelection] {
                let mut c = HybridController::new(HybridConfig {
                    mode,
                    initial_pose: r.position,
                    ..config
                })
                .unwrap();
                let m = exact_measurement(&p, &r.position, &r.velocity, tau[3]);
                let command = c.step(&m, &r).unwrap();
                let err = (command.forces - tau).amax();
                assert!(
                    err <= 1e-9 * (1.0 + tau.amax()),
                    "{name} {mode:?}: {:?} vs {tau:?}",
                    command.forces
                );
            }
        }
    }
}

#[test]
fn wrench_consistent_mode_balances_the_position_law_and_paper_mode_does_not() {
    let p = Params::paper();
    let mut rng = common::rng(51);
    for (name, config) in configs(p) {
        for trial in 0..200 {
            let x = common::pose_in_workspace(&p, &mut rng);
            let r = paper_trajectory(rng.random_range(0.0..5.0));
            // A limb-4 force reading off its desired value.
            let force = rng.random_range(-200.0..200.0);
            let m = exact_measurement(&p, &x, &common::velocity(&mut rng), force);
            for mode in [HybridMode::WrenchConsistent, HybridMode::PaperSelection] {
                let mut c = HybridController::new(HybridConfig {
                    mode,
                    initial_pose: x,
                    ..config
                })
                .unwrap();
                let Ok(cmd) = c.step(&m, &r) else { continue };
                if cmd.status.saturated.iter().any(|s| *s) {
                    continue;
                }
                let j0 = inverse_jacobian(&inverse_kinematics(&p, &cmd.status.task).unwrap());
                let balance = j0.transpose() * cmd.forces - cmd.status.position_force;
                assert_eq!(cmd.forces[3], cmd.status.force_law, "{name} {mode:?}");
                match mode {
                    HybridMode::WrenchConsistent => {
                        assert!(
                            balance.amax() <= 1e-9 * (1.0 + cmd.status.position_force.amax()),
                            "{name} #{trial}: {balance:?}"
                        );
                    }
                    HybridMode::PaperSelection => {
                        // The literal law is off by (u_f − τ_d4) times limb 4's column.
                        let expected = j0.row(3).transpose()
                            * (cmd.status.force_law - cmd.status.desired_forces[3]);
                        assert!(
                            (balance - expected).amax()
                                <= 1e-9 * (1.0 + cmd.status.position_force.amax())
                        );
                        assert!(
                            (cmd.forces.fixed_rows::<3>(0)
                                - cmd.status.desired_forces.fixed_rows::<3>(0))
                            .amax()
                                == 0.0
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn default_controllers_track_the_paper_trajectory_on_a_test_plant() {
    let p = Params::paper();
    for (name, config) in configs(p) {
        for mode in [HybridMode::WrenchConsistent, HybridMode::PaperSelection] {
            let mut c = HybridController::new(HybridConfig { mode, ..config }).unwrap();
            let t = common::track_paper_trajectory(&mut c, p, 5.0);
            assert!(t.completed, "{name} {mode:?} failed");
            let worst = t.joint_rms.iter().fold(0.0_f64, |a, b| a.max(*b));
            assert!(worst <= 1e-5, "{name} {mode:?}: worst joint RMS {worst:e}");
            assert!(t.peak_force <= 2000.0);
        }
    }
}

#[test]
fn paper_gains_do_not_track_on_this_model() {
    let p = Params::paper();
    for config in [
        HybridConfig::paper_proposed(p),
        HybridConfig::paper_conventional(p),
    ] {
        let mut c = HybridController::new(config).unwrap();
        let t = common::track_paper_trajectory(&mut c, p, 2.0);
        let worst = t.joint_rms.iter().fold(0.0_f64, |a, b| a.max(*b));
        assert!(!t.completed || worst > 1e-3, "paper gains tracked: {t:?}");
    }
}

#[test]
fn vision_pose_source_gives_the_same_command_as_forward_kinematics() {
    let p = Params::paper();
    let mut plant = common::TestPlant::at_rest(p, TaskVector::new(0.71, 0.2, -0.3));
    plant.xdot = TaskVector::new(0.01, 0.3, -0.2);
    let r = paper_trajectory(0.3);
    let base = HybridConfig::proposed(p).unwrap();
    let mut fk = HybridController::new(base).unwrap();
    let mut vision = HybridController::new(HybridConfig {
        pose_source: PoseSource::Vision,
        ..base
    })
    .unwrap();
    let m = plant.measurement();
    let (a, b) = (fk.step(&m, &r).unwrap(), vision.step(&m, &r).unwrap());
    assert!((a.forces - b.forces).amax() < 1e-6 * a.forces.amax());
    assert_eq!(b.status.fk_iterations, 0);
    let mut blind = HybridController::new(HybridConfig {
        pose_source: PoseSource::Vision,
        ..base
    })
    .unwrap();
    assert_eq!(
        blind.step(&Measurement { vision: None, ..m }, &r),
        Err(Fault::VisionMissing)
    );
}

#[test]
fn bad_measurements_and_references_are_faults_that_leave_the_state_alone() {
    let p = Params::paper();
    let x = TaskVector::new(0.7, 0.1, 0.1);
    let good = exact_measurement(&p, &x, &TaskVector::zeros(), 40.0);
    let r = Reference::hold(x);
    for (name, config) in configs(p) {
        let mut c = HybridController::new(config).unwrap();
        let mut reference_run = HybridController::new(config).unwrap();
        let mut bad = Vec::new();
        let mut m = good;
        m.lengths[0] = f64::NAN;
        bad.push((m, r, Fault::NonFiniteMeasurement));
        m = good;
        m.force = f64::INFINITY;
        bad.push((m, r, Fault::NonFiniteMeasurement));
        m = good;
        m.lengths[2] = 1.2;
        bad.push((
            m,
            r,
            Fault::Measurement(KinematicsError::OutOfStroke {
                limb: 3,
                length: 1.2,
            }),
        ));
        let mut nan_ref = r;
        nan_ref.acceleration[1] = f64::NAN;
        bad.push((good, nan_ref, Fault::NonFiniteReference));
        // A reference 30 cm below the stroke (limb lengths about 0.24 m): no
        // law may chase it.
        let below = Reference::hold(TaskVector::new(0.3, 0.0, 0.0));
        let shortest = inverse_kinematics(&p, &below.position).unwrap().lengths;
        assert!(shortest.max() < p.values().stroke_min, "{shortest}");
        bad.push((
            good,
            below,
            Fault::Reference(KinematicsError::OutOfStroke {
                limb: 1,
                length: shortest[0],
            }),
        ));
        for (m, r, fault) in bad {
            assert_eq!(c.step(&m, &r), Err(fault), "{name}");
        }
        // One encoder 2 mm off: four lengths that fit no pose.
        let mut inconsistent = good;
        inconsistent.lengths[1] += 2e-3;
        assert!(matches!(
            c.step(&inconsistent, &r),
            Err(Fault::Measurement(
                KinematicsError::InconsistentLengths { .. }
            ))
        ));
        // After the faults the controller behaves exactly as one that never saw them.
        for _ in 0..20 {
            assert_eq!(c.step(&good, &r), reference_run.step(&good, &r), "{name}");
        }
    }
    // A reference whose inverse kinematics fails is a fault for every law.
    for (name, config) in configs(p) {
        let mut c = HybridController::new(config).unwrap();
        let unreachable = Reference::hold(TaskVector::new(0.7, 1.5705, 0.0));
        assert!(
            matches!(c.step(&good, &unreachable), Err(Fault::Reference(_))),
            "{name}"
        );
    }
}

#[test]
fn reset_makes_runs_bit_identical() {
    let p = Params::paper();
    for (_, config) in configs(p) {
        let mut c = HybridController::new(config).unwrap();
        let run = |c: &mut HybridController| {
            let mut plant = common::TestPlant::at_rest(p, paper_trajectory(0.0).position);
            let mut out = Vec::new();
            for k in 0..300 {
                let cmd = c
                    .step(&plant.measurement(), &paper_trajectory(k as f64 * 1e-3))
                    .unwrap();
                assert!(plant.advance(&cmd.forces, 1e-3, 1));
                out.push(cmd.forces);
            }
            out
        };
        let first = run(&mut c);
        c.reset();
        let second = run(&mut c);
        assert!(first.iter().zip(&second).all(|(a, b)| {
            a.iter()
                .zip(b.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits())
        }));
    }
}

#[test]
fn saturation_slew_limit_and_bounded_distribution() {
    let p = Params::paper();
    let x = TaskVector::new(0.7, 0.0, 0.0);
    let mut config = HybridConfig::proposed(p).unwrap();
    config.force_limit = JointVector::repeat(30.0);
    let mut c = HybridController::new(config).unwrap();
    let cmd = c
        .step(
            &exact_measurement(&p, &x, &TaskVector::zeros(), 40.0),
            &Reference::hold(x),
        )
        .unwrap();
    assert!(cmd.forces.amax() <= 30.0 && cmd.status.saturated.iter().all(|s| *s));

    config = HybridConfig::proposed(p).unwrap();
    config.slew_rate = Some(1000.0);
    let mut c = HybridController::new(config).unwrap();
    let m = exact_measurement(&p, &x, &TaskVector::zeros(), 40.0);
    let first = c.step(&m, &Reference::hold(x)).unwrap();
    let pushed = Reference::hold(TaskVector::new(0.72, 0.0, 0.0));
    let second = c.step(&m, &pushed).unwrap();
    assert!(second.status.slew_limited);
    assert!((second.forces - first.forces).amax() <= 1000.0 * 1e-3 + 1e-12);

    // A 60 N floor on the SPR limbs: τ_d = the closed-form preloaded forces.
    config = HybridConfig::proposed(p).unwrap();
    let mut floor = ForceBounds::symmetric(1000.0);
    floor.min[1] = 60.0;
    floor.min[3] = 60.0;
    config.desired_forces = DesiredForces::Bounded(floor);
    let mut c = HybridController::new(config).unwrap();
    let cmd = c.step(&m, &Reference::hold(x)).unwrap();
    assert!((cmd.status.desired_forces[1] - 60.0).abs() < 1e-6 && cmd.status.preload > 0.0);
    config.desired_forces = DesiredForces::Bounded(ForceBounds {
        min: JointVector::repeat(60.0),
        max: JointVector::repeat(1000.0),
    });
    let mut c = HybridController::new(config).unwrap();
    assert!(
        c.step(&m, &Reference::hold(x))
            .unwrap()
            .status
            .distribution_infeasible
    );
}

#[test]
fn invalid_configuration_is_rejected_by_name() {
    use pm_core::control::ControlError::InvalidConfig;
    let p = Params::paper();
    let base = HybridConfig::proposed(p).unwrap();
    let cases: [(HybridConfig, &str); 4] = [
        (
            HybridConfig {
                sample_time: 0.0,
                ..base
            },
            "sample_time",
        ),
        (
            HybridConfig {
                force_limit: JointVector::repeat(-1.0),
                ..base
            },
            "force_limit",
        ),
        (
            HybridConfig {
                slew_rate: Some(f64::NAN),
                ..base
            },
            "slew_rate",
        ),
        (
            HybridConfig {
                force_law: ForceLawConfig {
                    kv: f64::NAN,
                    ..ForceLawConfig::default()
                },
                ..base
            },
            "force_law.kv",
        ),
    ];
    for (config, name) in cases {
        assert_eq!(
            HybridController::new(config).unwrap_err(),
            InvalidConfig { name }
        );
    }
}

/// The force loop in isolation: limb 4's drive applies the command after a
/// first-order lag `a = e^{−T_s/T_a}` (a = 0: ideal), the sensor reads the
/// applied force minus a constant friction.
fn force_loop(config: ForceLawConfig, a: f64, friction: f64, steps: usize) -> Vec<f64> {
    let mut law = ForceLaw::new(config).unwrap();
    let (mut applied, mut errors) = (0.0, Vec::new());
    for k in 0..steps {
        let desired = 50.0 + 10.0 * (k as f64 * 1e-3 * 2.0).sin();
        let Ok(out) = law.step(desired, applied - friction, 1e-3) else {
            // Overflowed: the law refuses to return a non-finite force.
            errors.push(f64::INFINITY);
            break;
        };
        applied = a * applied + (1.0 - a) * out.output;
        errors.push(desired - (applied - friction));
    }
    errors
}

fn settles(errors: &[f64]) -> bool {
    let tail = &errors[errors.len() - 200..];
    tail.iter().all(|e| e.is_finite() && e.abs() < 1.0)
}

#[test]
fn force_loop_stability_bounds_match_the_analysis() {
    let p_only = |kv, timing| ForceLawConfig {
        kv,
        ki: 0.0,
        timing,
        integral_limit: 10.0,
    };
    for timing in [ForceErrorTiming::Literal, ForceErrorTiming::DelayAligned] {
        // Ideal actuator: pole at −K_v.
        assert!(
            force_loop(p_only(0.9, timing), 0.0, 0.0, 3000)
                .iter()
                .all(|e| e.abs() < 100.0)
        );
        let diverging = force_loop(p_only(1.1, timing), 0.0, 0.0, 3000);
        assert!(diverging.last().unwrap().abs() > 1e6 || !diverging.last().unwrap().is_finite());
    }
    // First-order drive lag: stable iff K_v < (1 + a)/(1 − a).
    let a = (-1e-3_f64 / 5e-3).exp();
    let bound = (1.0 + a) / (1.0 - a);
    let below = force_loop(
        p_only(0.95 * bound, ForceErrorTiming::Literal),
        a,
        0.0,
        20_000,
    );
    assert!(below.iter().all(|e| e.is_finite() && e.abs() < 1e3));
    let above = force_loop(
        p_only(1.05 * bound, ForceErrorTiming::Literal),
        a,
        0.0,
        20_000,
    );
    assert!(above.last().unwrap().abs() > 1e6 || !above.last().unwrap().is_finite());
    // The paper's K_v = 120 diverges within a few samples.
    let paper = force_loop(ForceLawConfig::paper(), 0.0, 0.0, 10);
    assert!(paper[9].abs() > 1e6);
    // The default removes 20 N of friction (integral action) with either actuator.
    for lag in [0.0, a] {
        assert!(settles(&force_loop(
            ForceLawConfig::default(),
            lag,
            20.0,
            3000
        )));
        assert!(!settles(&force_loop(
            ForceLawConfig {
                ki: 0.0,
                ..ForceLawConfig::default()
            },
            lag,
            20.0,
            3000
        )));
    }
}
