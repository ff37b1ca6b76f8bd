//! clarabel's QP and LP against closed forms: pm-core's bounded
//! distribution, and a symmetric pose whose capability is known.

use nalgebra::{Matrix4, Vector3};
use pm_core::distribution::{ForceBounds, bounded, minimum_norm};
use pm_core::dynamics::{Model, Wrench, body_jacobians, generalized_gravity};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::inverse_jacobian;
use pm_core::{DistributionError, JointVector, Params, TaskVector};
use pm_sim::optimal::{OptimalError, QpWeights, force_capability, optimal_distribution};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn qp_with_identity_weight_matches_the_closed_form_bounded_distribution() {
    let p = Params::paper();
    let mut rng = ChaCha8Rng::seed_from_u64(80);
    let (mut feasible, mut infeasible) = (0, 0);
    for _ in 0..300 {
        let x = TaskVector::new(
            rng.random_range(0.62..0.78),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
        );
        let j0 = inverse_jacobian(&inverse_kinematics(&p, &x).unwrap());
        let f = TaskVector::new(
            rng.random_range(0.0..400.0),
            rng.random_range(-60.0..60.0),
            rng.random_range(-60.0..60.0),
        );
        let mut bounds = ForceBounds::symmetric(rng.random_range(80.0..400.0));
        for i in 0..4 {
            if rng.random_bool(0.3) {
                bounds.min[i] = rng.random_range(0.0..60.0);
            }
        }
        match (
            bounded(&j0, &f, &bounds),
            optimal_distribution(&j0, &f, &bounds, &QpWeights::minimum_norm()),
        ) {
            (Ok(closed), Ok(qp)) => {
                feasible += 1;
                assert!(
                    (closed.forces - qp).amax() <= 1e-6 * (1.0 + closed.forces.amax()),
                    "{:?} vs {qp:?}",
                    closed.forces
                );
            }
            (Err(DistributionError::Infeasible { .. }), Err(OptimalError::Infeasible)) => {
                infeasible += 1
            }
            (a, b) => panic!("closed form {a:?}, QP {b:?}"),
        }
    }
    assert!(
        feasible > 60 && infeasible > 10,
        "{feasible} feasible, {infeasible} infeasible"
    );
}

#[test]
fn weights_and_smoothness_shape_the_solution() {
    let p = Params::paper();
    let j0 = inverse_jacobian(&inverse_kinematics(&p, &TaskVector::new(0.7, 0.2, -0.1)).unwrap());
    let f = TaskVector::new(200.0, 10.0, -5.0);
    let bounds = ForceBounds::symmetric(2000.0);
    let tau0 = minimum_norm(&j0, &f).unwrap();
    // A heavy weight on limb 4 moves load off it.
    let mut w = QpWeights::minimum_norm();
    w.weight = Matrix4::from_diagonal(&nalgebra::Vector4::new(1.0, 1.0, 1.0, 100.0));
    let heavy = optimal_distribution(&j0, &f, &bounds, &w).unwrap();
    assert!(heavy[3].abs() < tau0[3].abs());
    assert!((j0.transpose() * heavy - f).amax() < 1e-6);
    // A strong pull towards the previous forces keeps a preload that the
    // minimum-norm solution would drop.
    let n = pm_core::distribution::null_space(&j0).unwrap();
    let mut s = QpWeights::minimum_norm();
    s.smoothness = 1e6;
    s.previous = tau0 + n * 80.0;
    let smooth = optimal_distribution(&j0, &f, &bounds, &s).unwrap();
    assert!((smooth - s.previous).amax() < 1e-3, "{smooth:?}");
    // Invalid weights.
    let mut bad = QpWeights::minimum_norm();
    bad.weight[(0, 1)] = 1.0;
    assert!(matches!(
        optimal_distribution(&j0, &f, &bounds, &bad),
        Err(OptimalError::InvalidInput(_))
    ));
    bad = QpWeights::minimum_norm();
    bad.weight[(2, 2)] = -1.0;
    assert!(matches!(
        optimal_distribution(&j0, &f, &bounds, &bad),
        Err(OptimalError::InvalidInput(_))
    ));
    assert!(matches!(
        optimal_distribution(
            &j0,
            &TaskVector::new(f64::NAN, 0.0, 0.0),
            &bounds,
            &QpWeights::minimum_norm()
        ),
        Err(OptimalError::InvalidInput(_))
    ));
}

#[test]
fn home_pose_capability_along_minus_z_has_the_closed_form_answer() {
    // At home every limb has the same z-component j_z = J_0[i, z] and the
    // α and β rows balance by symmetry, so the LP optimum puts every limb at
    // its limit: λ = 4 j_z τ_max − G_z; with limb 4 removed, the β row forces
    // limb 2 to zero too and λ = 2 j_z τ_max − G_z.
    let p = Params::paper();
    let limbs = inverse_kinematics(&p, &TaskVector::new(0.7, 0.0, 0.0)).unwrap();
    let bj = body_jacobians(&p, &limbs, Model::Exact);
    let g_z = generalized_gravity(&bj, &Wrench::zero())[0];
    let j_z = bj.inverse_jacobian[(0, 0)];
    let limit = 2000.0;
    let down = Wrench {
        force: Vector3::new(0.0, 0.0, -1.0),
        moment: Vector3::zeros(),
    };
    let all = force_capability(&p, &limbs, &down, &ForceBounds::symmetric(limit), false).unwrap();
    assert!(
        (all.scale - (4.0 * j_z * limit - g_z)).abs() < 1e-4,
        "{all:?}"
    );
    assert!((all.forces - JointVector::repeat(limit)).amax() < 1e-4);
    let three = force_capability(&p, &limbs, &down, &ForceBounds::symmetric(limit), true).unwrap();
    assert!(
        (three.scale - (2.0 * j_z * limit - g_z)).abs() < 1e-4,
        "{three:?}"
    );
    assert!(
        three.forces[1].abs() < 1e-4 && three.forces[3].abs() < 1e-6,
        "{three:?}"
    );
    // Gravity alone exceeding tiny limits: infeasible.
    assert_eq!(
        force_capability(&p, &limbs, &down, &ForceBounds::symmetric(10.0), false),
        Err(OptimalError::Infeasible)
    );
}

#[test]
fn the_qp_drives_the_simulated_controller_and_equals_minimum_norm_without_limits() {
    use pm_core::control::hybrid::HybridMode;
    use pm_sim::optimal::QpDistributor;
    use pm_sim::scenario::{ControllerKind, GainSet, Preset, paper_scenario, run};
    let mut s = paper_scenario(
        ControllerKind::BpNetwork,
        HybridMode::WrenchConsistent,
        Preset::Ideal,
        GainSet::Default,
        Params::paper(),
        1,
    )
    .unwrap();
    s.duration = 1.5;
    let reference = run(&s, |_| {}).unwrap();
    s.qp = Some(QpDistributor {
        bounds: ForceBounds::symmetric(1e5),
        weights: QpWeights::minimum_norm(),
    });
    let qp = run(&s, |_| {}).unwrap();
    assert_eq!(reference.samples.len(), qp.samples.len());
    for (a, b) in reference.samples.iter().zip(&qp.samples) {
        assert!(
            (a.desired_forces - b.desired_forces).amax() <= 1e-6 * (1.0 + a.desired_forces.amax()),
            "t = {}",
            a.t
        );
    }
    // A floor of 0 N (every limb pushes) needs an internal preload.
    s.qp = Some(QpDistributor {
        bounds: ForceBounds {
            min: JointVector::zeros(),
            max: JointVector::repeat(2000.0),
        },
        weights: QpWeights::minimum_norm(),
    });
    let floored = run(&s, |_| {}).unwrap();
    assert!(floored.metrics.preload_rms_1_5 > 1.0);
    let after = floored
        .samples
        .iter()
        .filter(|x| x.t >= 1.0 && !x.status.distribution_infeasible);
    assert!(after.clone().count() > 100);
    for x in after {
        assert!(x.desired_forces.min() >= -1e-6, "{:?}", x.desired_forces);
    }
}
