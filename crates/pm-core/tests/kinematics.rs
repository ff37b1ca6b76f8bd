//! Kinematics checked against independent references: the SPEC §6 test
//! vectors, finite differences of the inverse kinematics, geometric
//! identities of SPEC §2, and inverse∘forward round trips.

mod common;

use core::f64::consts::PI;
use nalgebra::{Matrix3, SVD};
use pm_core::forward_kinematics::{FkOptions, forward_kinematics, forward_kinematics_from};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::{
    acceleration_bias, conditioning, forward_jacobian, inverse_jacobian, joint_jacobian,
    platform_jacobian,
};
use pm_core::pose::pose;
use pm_core::{JointVector, KinematicsError, Params, TaskVector};

fn lengths(params: &Params, x: &TaskVector) -> JointVector {
    inverse_kinematics(params, x).unwrap().lengths
}

#[test]
fn spec_test_vectors_to_1e_9() {
    let p = Params::paper();
    let cases = [
        (
            [0.7, 0.0, 0.0],
            [
                0.713667289428,
                0.713667289428,
                0.713667289428,
                0.713667289428,
            ],
        ),
        (
            [0.7, 0.3, -0.2],
            [
                0.805530316297,
                0.810930417277,
                0.689674409190,
                0.678391435265,
            ],
        ),
        (
            [0.72, PI / 6.0, 0.0],
            [
                0.946025809782,
                0.842924077245,
                0.749940716137,
                0.842924077245,
            ],
        ),
        (
            [0.7, 0.0, PI / 6.0],
            [
                0.713667289428,
                0.538690964512,
                0.713667289428,
                0.874521557909,
            ],
        ),
    ];
    for (x, d) in cases {
        let got = lengths(&p, &TaskVector::from(x));
        let err = (got - JointVector::from(d)).amax();
        assert!(err < 1e-9, "X = {x:?}: got {got:?}, error {err:e}");
    }
}

#[test]
fn spec_identities_rpu_limbs_in_x0_plane_spr_limbs_perpendicular_to_v() {
    let p = Params::paper();
    let mut rng = common::rng(2);
    for _ in 0..1000 {
        let l = inverse_kinematics(&p, &common::pose_in_workspace(&p, &mut rng)).unwrap();
        let v = l.pose.v_axis();
        for i in [0, 2] {
            let a = l.base_points[i];
            let tip = a + l.directions[i] * l.lengths[i];
            assert!(a.x.abs() < 1e-15 && tip.x.abs() < 1e-14 && l.directions[i].x.abs() < 1e-14);
        }
        for i in [1, 3] {
            assert!(l.directions[i].dot(&v).abs() < 1e-14);
        }
    }
}

#[test]
fn platform_jacobian_matches_finite_differences_of_the_pose() {
    let p = Params::paper();
    let mut rng = common::rng(3);
    let h = 1e-6;
    for _ in 0..1000 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let xd = common::velocity(&mut rng);
        let (plus, minus) = (pose(&(x + xd * h)).unwrap(), pose(&(x - xd * h)).unwrap());
        let v_fd = (plus.position - minus.position) / (2.0 * h);
        // ω from Ṙ Rᵀ = [ω]×.
        let r = pose(&x).unwrap().rotation;
        let w_hat: Matrix3<f64> = (plus.rotation - minus.rotation) / (2.0 * h) * r.transpose();
        let w_fd = nalgebra::Vector3::new(w_hat[(2, 1)], w_hat[(0, 2)], w_hat[(1, 0)]);
        let jp = platform_jacobian(&pose(&x).unwrap());
        let scale = 1.0 + xd.amax();
        assert!((jp.linear * xd - v_fd).amax() < 1e-8 * scale);
        assert!((jp.angular * xd - w_fd).amax() < 1e-8 * scale);
    }
}

#[test]
fn j0_matches_central_differences_of_inverse_kinematics_at_1000_poses() {
    let p = Params::paper();
    let mut rng = common::rng(4);
    let h = 1e-5;
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let j0 = inverse_jacobian(&inverse_kinematics(&p, &x).unwrap());
        for k in 0..3 {
            let mut e = TaskVector::zeros();
            e[k] = h;
            // Fourth-order central difference.
            let fd = (lengths(&p, &(x - e * 2.0)) - lengths(&p, &(x + e * 2.0))
                + (lengths(&p, &(x + e)) - lengths(&p, &(x - e))) * 8.0)
                / (12.0 * h);
            let col = j0.column(k);
            let rel = (col - fd).norm() / col.norm().max(1e-3);
            worst = worst.max(rel);
        }
    }
    assert!(worst <= 1e-7, "worst relative error {worst:e}");
}

#[test]
fn j0_is_jq_times_jp_and_jf_is_its_left_inverse() {
    let p = Params::paper();
    let mut rng = common::rng(5);
    for _ in 0..200 {
        let l = inverse_kinematics(&p, &common::pose_in_workspace(&p, &mut rng)).unwrap();
        let j0 = inverse_jacobian(&l);
        let product = joint_jacobian(&l) * platform_jacobian(&l.pose).stacked();
        assert!((j0 - product).amax() < 1e-14);
        let jf = forward_jacobian(&j0).unwrap();
        assert!((jf * j0 - Matrix3::identity()).amax() < 1e-12);
        // The Moore-Penrose conditions that a left inverse must satisfy.
        let proj = j0 * jf;
        assert!((proj - proj.transpose()).amax() < 1e-12);
        assert!((proj * proj - proj).amax() < 1e-12);
        // Conditioning against nalgebra's SVD (an independent algorithm).
        let svd = SVD::new(j0, false, false).singular_values;
        let c = conditioning(&j0);
        assert!((c.sigma_min - svd.min()).abs() < 1e-12 && (c.sigma_max - svd.max()).abs() < 1e-12);
    }
}

#[test]
fn acceleration_bias_matches_finite_differences_along_random_motions() {
    let p = Params::paper();
    let mut rng = common::rng(6);
    let h = 1e-5;
    for _ in 0..500 {
        // X(t) = x0 + v t + ½ a t²: d/dt (J_0 Ẋ) at t = 0 is J̇_0 Ẋ + J_0 a.
        let x0 = common::pose_in_workspace(&p, &mut rng);
        let v = common::velocity(&mut rng);
        let a = common::velocity(&mut rng) * 5.0;
        let qd = |t: f64| {
            let x = x0 + v * t + a * (0.5 * t * t);
            inverse_jacobian(&inverse_kinematics(&p, &x).unwrap()) * (v + a * t)
        };
        let qdd_fd = (qd(h) - qd(-h)) / (2.0 * h);
        let l = inverse_kinematics(&p, &x0).unwrap();
        let qdd = inverse_jacobian(&l) * a + acceleration_bias(&l, &v);
        let err = (qdd - qdd_fd).amax() / (1.0 + qdd.amax());
        assert!(err < 1e-8, "relative error {err:e}");
    }
}

#[test]
fn forward_of_inverse_is_identity_at_1000_poses_including_the_stroke_edge() {
    let p = Params::paper();
    let mut rng = common::rng(7);
    let opts = FkOptions::default();
    let mut near_edge = 0;
    let mut tried = 0;
    while tried < 1000 || near_edge < 50 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let margin = common::stroke_margin(&p, &x);
        if tried >= 1000 && margin > 0.01 {
            continue;
        }
        tried += 1;
        if margin <= 0.01 {
            near_edge += 1;
        }
        // Start from a perturbed guess, as a control loop's previous cycle.
        let guess = x + common::velocity(&mut rng) * 0.01;
        let fk = forward_kinematics(&p, &lengths(&p, &x), &guess, &opts).unwrap();
        assert!(
            (fk.task() - x).amax() <= 1e-10,
            "X = {x:?}, got {:?}",
            fk.task()
        );
        assert!(fk.residual_norm() < 1e-12);
        // J_f from the last iterate is the left inverse of J_0 at the true
        // pose, and what forward_jacobian gives at the solution.
        let j0_true = inverse_jacobian(&inverse_kinematics(&p, &x).unwrap());
        assert!((fk.forward_jacobian * j0_true - Matrix3::identity()).amax() < 1e-9);
        let jf = forward_jacobian(&inverse_jacobian(&fk.limbs)).unwrap();
        assert_eq!(fk.forward_jacobian, jf);
    }
}

#[test]
fn forward_kinematics_from_a_start_geometry_is_the_same_solve_and_checks_it() {
    let p = Params::paper();
    let mut rng = common::rng(9);
    let opts = FkOptions::default();
    for _ in 0..200 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let guess = x + common::velocity(&mut rng) * 0.01;
        let d = lengths(&p, &x);
        let start = inverse_kinematics(&p, &guess).unwrap();
        assert_eq!(
            forward_kinematics_from(&p, &d, &start, &opts).unwrap(),
            forward_kinematics(&p, &d, &guess, &opts).unwrap()
        );
    }
    let home = TaskVector::new(0.7, 0.0, 0.0);
    let d = lengths(&p, &TaskVector::new(0.72, 0.1, -0.1));
    let mut start = inverse_kinematics(&p, &home).unwrap();
    start.lengths[2] = f64::NAN;
    assert_eq!(
        forward_kinematics_from(&p, &d, &start, &opts).unwrap_err(),
        KinematicsError::NotFinite
    );
    // The lengths are checked first, as in forward_kinematics.
    let mut out = d;
    out[0] = 10.0;
    assert!(matches!(
        forward_kinematics_from(&p, &out, &start, &opts).unwrap_err(),
        KinematicsError::OutOfStroke { .. }
    ));
}

#[test]
fn forward_kinematics_of_inconsistent_lengths_reaches_the_least_squares_optimum() {
    // Lengths off by a millimetre (a sensor error): the solution is where
    // the gradient J_0ᵀ r of ½|r|² vanishes. Rejecting steps whose cost
    // change is below the cost's rounding left it at 1e-11; the step
    // tolerance (1e-13) bounds it at about 1e-13.
    let p = Params::paper();
    let mut rng = common::rng(10);
    let opts = FkOptions {
        residual_tolerance: 1.0,
        ..FkOptions::default()
    };
    let home = TaskVector::new(0.7, 0.0, 0.0);
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let noise = common::velocity(&mut rng) * 1e-3;
        let mut d = lengths(&p, &x);
        d[0] += noise[0];
        d[1] -= noise[1];
        d[3] += noise[2];
        let fk = forward_kinematics(&p, &d, &home, &opts).unwrap();
        let gradient = inverse_jacobian(&fk.limbs).transpose() * fk.residual;
        worst = worst.max(gradient.amax());
    }
    assert!(worst < 1e-12, "largest |J_0ᵀ r| at the solution: {worst:e}");
}

#[test]
fn forward_kinematics_converges_from_far_away_guesses() {
    let p = Params::paper();
    let mut rng = common::rng(8);
    let opts = FkOptions::default();
    let far = [
        TaskVector::new(0.7, 0.0, 0.0),
        TaskVector::new(0.55, 0.7, -0.7),
        TaskVector::new(0.88, -0.7, 0.7),
    ];
    for _ in 0..300 {
        let x = common::pose_in_workspace(&p, &mut rng);
        for guess in &far {
            let fk = forward_kinematics(&p, &lengths(&p, &x), guess, &opts).unwrap();
            assert!((fk.task() - x).amax() <= 1e-10, "X = {x:?} from {guess:?}");
        }
    }
}

#[test]
fn forward_kinematics_rejects_bad_lengths_with_typed_errors() {
    let p = Params::paper();
    let opts = FkOptions::default();
    let home = TaskVector::new(0.7, 0.0, 0.0);
    let good = lengths(&p, &TaskVector::new(0.7, 0.3, -0.2));
    let fk = |d: JointVector| forward_kinematics(&p, &d, &home, &opts);

    let mut nan = good;
    nan[2] = f64::NAN;
    assert_eq!(fk(nan).unwrap_err(), KinematicsError::NotFinite);

    let mut long = good;
    long[1] = 2.0;
    assert_eq!(
        fk(long).unwrap_err(),
        KinematicsError::OutOfStroke {
            limb: 2,
            length: 2.0
        }
    );

    // One encoder off by 1 mm: the four lengths fit no pose.
    let mut inconsistent = good;
    inconsistent[3] += 1e-3;
    match fk(inconsistent).unwrap_err() {
        KinematicsError::InconsistentLengths { residual, .. } => {
            assert!(residual > 1e-4 && residual < 1e-3)
        }
        e => panic!("unexpected {e:?}"),
    }

    // Within the stroke but unreachable: the RPU pair far apart, the SPR pair
    // at the other extreme.
    let unreachable = JointVector::new(0.46, 1.04, 1.04, 0.46);
    assert!(matches!(
        fk(unreachable).unwrap_err(),
        KinematicsError::InconsistentLengths { .. } | KinematicsError::NotConverged { .. }
    ));

    let mut bad_guess = home;
    bad_guess[1] = f64::INFINITY;
    assert_eq!(
        forward_kinematics(&p, &good, &bad_guess, &opts).unwrap_err(),
        KinematicsError::NotFinite
    );
}
