//! Dynamics checked against independent references: a plain kinetic-energy
//! code path (body velocities by finite differences of body positions and
//! frames), the Lagrange equations by finite differences, energy
//! conservation under RK4, the SPEC §6 statics, and the two models against
//! each other.

mod common;

use nalgebra::{Matrix3, Vector3};
use pm_core::distribution::minimum_norm;
use pm_core::dynamics::{
    BODIES, BodyJacobians, Model, Wrench, body_jacobians, coriolis_matrix, coriolis_product,
    coriolis_vector, forward_dynamics, generalized_gravity, joint_space_dynamics, kinetic_energy,
    mass_matrix, mass_matrix_rate, potential_energy, reference_task_force, task_force,
};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::{acceleration_bias, inverse_jacobian, inverse_jacobian_rate};
use pm_core::{JointVector, ParamValues, Params, TaskVector};

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// Position of every body's centre of mass and its frame, straight from the
/// SPEC §4 definitions (platform; per limb lower then upper sublimb).
fn body_poses(p: &Params, x: &TaskVector) -> [(V3, M3); BODIES] {
    let v = p.values();
    let l = inverse_kinematics(p, x).unwrap();
    let mut out = [(V3::zeros(), M3::identity()); BODIES];
    out[0] = (l.pose.position, l.pose.rotation);
    let v_axis = l.pose.rotation * V3::y();
    for i in 0..4 {
        let (b, s, d) = (l.base_points[i], l.directions[i], l.lengths[i]);
        let fx = if i % 2 == 0 { V3::x() } else { v_axis };
        let frame = M3::from_columns(&[fx, s.cross(&fx), s]);
        out[1 + 2 * i] = (b + s * v.lower_com, frame);
        out[2 + 2 * i] = (b + s * (d - v.upper_com), frame);
    }
    out
}

/// Fourth-order central difference of `f` along `u` at step h.
fn ddt<T, F>(f: F, h: f64) -> T
where
    F: Fn(f64) -> T,
    T: core::ops::Sub<Output = T> + core::ops::Add<Output = T> + core::ops::Mul<f64, Output = T>,
{
    (f(-2.0 * h) - f(2.0 * h) + (f(h) - f(-h)) * 8.0) * (1.0 / (12.0 * h))
}

fn vee(w: &M3) -> V3 {
    V3::new(
        w[(2, 1)] - w[(1, 2)],
        w[(0, 2)] - w[(2, 0)],
        w[(1, 0)] - w[(0, 1)],
    ) * 0.5
}

/// Kinetic energy by the plain path: `Σ ½ m v² + ½ ωᵀ I_B ω` with velocities
/// from finite differences of the body poses along `xd`. Exact model: ω of
/// the body frame. Paper model: limbs get `s × ṡ` (eq 14, no spin).
fn plain_kinetic_energy(p: &Params, model: Model, x: &TaskVector, xd: &TaskVector) -> f64 {
    let h = 3e-4;
    let v = p.values();
    let poses = body_poses(p, x);
    let mut t = 0.0;
    for (b, &(_, frame)) in poses.iter().enumerate() {
        let (m, inertia) = match b {
            0 => (v.platform_mass, v.platform_inertia),
            b if b % 2 == 1 => (v.lower_mass, v.lower_inertia),
            _ => (v.upper_mass, v.upper_inertia),
        };
        let vel = ddt(|e| body_poses(p, &(x + xd * e))[b].0, h);
        let omega = if b == 0 || model == Model::Exact {
            vee(&(ddt(|e| body_poses(p, &(x + xd * e))[b].1, h) * frame.transpose()))
        } else {
            let s = frame.column(2).into_owned();
            s.cross(&ddt(
                |e| body_poses(p, &(x + xd * e))[b].1.column(2).into_owned(),
                h,
            ))
        };
        let ib = frame * inertia * frame.transpose();
        t += 0.5 * m * vel.norm_squared() + 0.5 * omega.dot(&(ib * omega));
    }
    t
}

fn plain_potential(p: &Params, x: &TaskVector) -> f64 {
    let v = p.values();
    let poses = body_poses(p, x);
    let masses = [v.platform_mass, v.lower_mass, v.upper_mass];
    (0..BODIES)
        .map(|b| -masses[if b == 0 { 0 } else { 2 - b % 2 }] * v.gravity.dot(&poses[b].0))
        .sum()
}

fn bodies(p: &Params, x: &TaskVector, m: Model) -> pm_core::dynamics::BodyJacobians {
    body_jacobians(p, &inverse_kinematics(p, x).unwrap(), m)
}

fn rel(a: &M3, b: &M3) -> f64 {
    (a - b).amax() / b.amax()
}

#[test]
fn spec_statics_home_pose_forces_are_equal_and_positive() {
    let p = Params::paper();
    for model in [Model::Paper, Model::Exact] {
        let bj = bodies(&p, &TaskVector::new(0.7, 0.0, 0.0), model);
        let n = generalized_gravity(&bj, &Wrench::zero());
        let tau = minimum_norm(&bj.inverse_jacobian, &n).unwrap();
        for t in tau.iter() {
            assert!((t - 42.855988).abs() < 5e-7, "{model:?}: {tau:?}");
        }
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_at_1000_poses() {
    let p = Params::paper();
    let mut rng = common::rng(20);
    for _ in 0..1000 {
        let x = common::pose_in_workspace(&p, &mut rng);
        for model in [Model::Paper, Model::Exact] {
            let m = mass_matrix(&bodies(&p, &x, model));
            assert!((m - m.transpose()).amax() < 1e-15 * m.amax());
            assert!(m.symmetric_eigenvalues().min() > 0.0);
        }
    }
}

#[test]
fn mass_matrix_is_the_hessian_of_the_plain_kinetic_energy() {
    let p = Params::paper();
    let mut rng = common::rng(21);
    for _ in 0..40 {
        let x = common::pose_in_workspace(&p, &mut rng);
        for model in [Model::Paper, Model::Exact] {
            // T is quadratic in Ẋ: polarisation gives its Hessian exactly.
            let t = |u: TaskVector| plain_kinetic_energy(&p, model, &x, &u);
            let e = [TaskVector::x(), TaskVector::y(), TaskVector::z()];
            let mut hessian = M3::zeros();
            for i in 0..3 {
                for j in 0..3 {
                    hessian[(i, j)] = t(e[i] + e[j]) - t(e[i]) - t(e[j]);
                }
            }
            let m = mass_matrix(&bodies(&p, &x, model));
            assert!(
                rel(&m, &hessian) < 1e-10,
                "{model:?}: {:e}",
                rel(&m, &hessian)
            );
        }
    }
}

#[test]
fn paper_and_exact_models_differ_by_parts_per_million_and_agree_without_axial_inertia() {
    let p = Params::paper();
    let mut zero_axial = ParamValues::paper();
    zero_axial.lower_inertia[(2, 2)] = 0.0;
    zero_axial.upper_inertia[(2, 2)] = 0.0;
    let pz = Params::new(zero_axial).unwrap();
    let mut rng = common::rng(22);
    let mut largest: f64 = 0.0;
    for _ in 0..200 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let (xd, xdd) = (common::velocity(&mut rng), common::velocity(&mut rng) * 5.0);
        let f = |p: &Params, m| task_force(&bodies(p, &x, m), &xd, &xdd, &Wrench::zero()).unwrap();
        let (fp, fe) = (f(&p, Model::Paper), f(&p, Model::Exact));
        largest = largest.max((fp - fe).amax() / fe.amax());
        let (fpz, fez) = (f(&pz, Model::Paper), f(&pz, Model::Exact));
        assert!(
            (fpz - fez).amax() <= 1e-13 * fez.amax(),
            "{fpz:?} vs {fez:?}"
        );
    }
    assert!(
        largest > 1e-9 && largest < 1e-4,
        "largest relative difference {largest:e}"
    );
}

#[test]
fn mass_matrix_rate_matches_finite_differences() {
    let p = Params::paper();
    let mut rng = common::rng(23);
    for _ in 0..200 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let u = common::velocity(&mut rng);
        for model in [Model::Paper, Model::Exact] {
            let fd = ddt(|t| mass_matrix(&bodies(&p, &(x + u * t), model)), 1e-4);
            let m_dot = mass_matrix_rate(&bodies(&p, &x, model), &u);
            assert!((m_dot - fd).amax() < 1e-8 * (1.0 + fd.amax()), "{model:?}");
        }
    }
}

#[test]
fn mdot_minus_2c_is_skew_symmetric() {
    let p = Params::paper();
    let mut rng = common::rng(24);
    for _ in 0..300 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let xd = common::velocity(&mut rng);
        for model in [Model::Paper, Model::Exact] {
            let m_dot = ddt(|t| mass_matrix(&bodies(&p, &(x + xd * t), model)), 1e-4);
            let c = coriolis_matrix(&bodies(&p, &x, model), &xd);
            let k = m_dot - c * 2.0;
            assert!(
                (k + k.transpose()).amax() <= 1e-6 * (1.0 + m_dot.amax()),
                "{model:?}"
            );
        }
    }
}

/// The paper's parameters plus products of inertia in every body (no body
/// axis a principal axis), so that no term of the velocity-level Coriolis
/// form vanishes by symmetry.
fn skewed_inertia_params() -> Params {
    let mut v = ParamValues::paper();
    let off = |m: &mut M3, a: f64, b: f64, c: f64| {
        m[(0, 1)] = a;
        m[(1, 0)] = a;
        m[(0, 2)] = b;
        m[(2, 0)] = b;
        m[(1, 2)] = c;
        m[(2, 1)] = c;
    };
    off(&mut v.platform_inertia, 0.01, -0.02, 0.015);
    off(&mut v.lower_inertia, 0.002, 0.001, -0.001);
    off(&mut v.upper_inertia, -0.003, 0.001, 0.001);
    Params::new(v).unwrap()
}

#[test]
fn a_reused_workspace_equals_fresh_body_jacobians_bit_for_bit() {
    // Every field must be rewritten by `update`: one workspace carried
    // through random poses, both models and two parameter sets (so masses,
    // inertias and the model change too) must equal a fresh build each time.
    let sets = [Params::paper(), skewed_inertia_params()];
    let mut rng = common::rng(24);
    let mut ws = BodyJacobians::ZERO;
    for k in 0..400 {
        let p = &sets[k % 2];
        let model = if k % 3 == 0 {
            Model::Paper
        } else {
            Model::Exact
        };
        let limbs = inverse_kinematics(p, &common::pose_in_workspace(p, &mut rng)).unwrap();
        ws.update(p, &limbs, model);
        assert_eq!(ws, body_jacobians(p, &limbs, model), "update {k}");
    }
    assert_ne!(ws, BodyJacobians::ZERO);
}

#[test]
fn velocity_level_form_equals_christoffel_contraction_in_both_models() {
    let mut rng = common::rng(25);
    for p in [Params::paper(), skewed_inertia_params()] {
        for _ in 0..500 {
            let x = common::pose_in_workspace(&p, &mut rng);
            let xd = common::velocity(&mut rng);
            for model in [Model::Paper, Model::Exact] {
                let bj = bodies(&p, &x, model);
                let kane = coriolis_vector(&bj, &xd);
                let christoffel = coriolis_matrix(&bj, &xd) * xd;
                assert!(
                    (kane - christoffel).amax() <= 1e-12 * (1.0 + christoffel.amax()),
                    "{model:?}: {kane} vs {christoffel}"
                );
            }
        }
    }
}

#[test]
fn coriolis_product_equals_christoffel_matrix_times_any_vector() {
    let mut rng = common::rng(27);
    for p in [Params::paper(), skewed_inertia_params()] {
        for _ in 0..500 {
            let x = common::pose_in_workspace(&p, &mut rng);
            let (xd, y) = (common::velocity(&mut rng), common::velocity(&mut rng));
            for model in [Model::Paper, Model::Exact] {
                let bj = bodies(&p, &x, model);
                let c = coriolis_matrix(&bj, &xd);
                let scale = 1.0 + c.amax() * (xd.amax() + y.amax());
                for u in [y, y * 1e-3, xd, TaskVector::zeros()] {
                    let product = coriolis_product(&bj, &xd, &u);
                    assert!(
                        (product - c * u).amax() <= 1e-12 * scale,
                        "{model:?}: {product} vs {}",
                        c * u
                    );
                }
            }
        }
    }
}

/// The one-pass inverse dynamics (`M Ẍ` folded into the Coriolis pass's
/// accelerations) against the mass matrix and the Christoffel matrix
/// formed from `M`'s partial derivatives, with gravity and a wrench.
#[test]
fn one_pass_inverse_dynamics_equals_mass_matrix_christoffel_matrix_and_gravity() {
    let mut rng = common::rng(28);
    let mut checked = 0;
    for p in [Params::paper(), skewed_inertia_params()] {
        for _ in 0..300 {
            let x = common::pose_in_workspace(&p, &mut rng);
            let (xd, y) = (common::velocity(&mut rng), common::velocity(&mut rng));
            let a = common::velocity(&mut rng) * 5.0;
            let w = Wrench {
                force: V3::new(50.0, -20.0, -300.0),
                moment: V3::new(5.0, 2.0, -1.0),
            };
            for model in [Model::Paper, Model::Exact] {
                let bj = bodies(&p, &x, model);
                let (m, c, n) = (
                    mass_matrix(&bj),
                    coriolis_matrix(&bj, &xd),
                    generalized_gravity(&bj, &w),
                );
                let scale = 1.0 + m.amax() * a.amax() + c.amax() * y.amax() + n.amax();
                let reference = reference_task_force(&bj, &xd, &y, &a, &w).unwrap();
                let expected = m * a + c * y + n;
                assert!(
                    (reference - expected).amax() <= 1e-12 * scale,
                    "{model:?}: {reference} vs {expected}"
                );
                let own = task_force(&bj, &xd, &a, &w).unwrap();
                let expected = m * a + c * xd + n;
                assert!(
                    (own - expected).amax() <= 1e-12 * (scale + c.amax() * xd.amax()),
                    "{model:?}: {own} vs {expected}"
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 1200);
}

#[test]
fn lagrange_residual_vanishes_along_random_motions() {
    let p = Params::paper();
    let mut rng = common::rng(26);
    for _ in 0..12 {
        let x0 = common::pose_in_workspace(&p, &mut rng);
        let (v, a) = (common::velocity(&mut rng), common::velocity(&mut rng) * 5.0);
        let x_at = |t: f64| x0 + v * t + a * (0.5 * t * t);
        let xd_at = |t: f64| v + a * t;
        for model in [Model::Paper, Model::Exact] {
            let t_plain = |x: &TaskVector, xd: &TaskVector| plain_kinetic_energy(&p, model, x, xd);
            // ∂T/∂Ẋ by polarisation (T is quadratic in Ẋ).
            let momentum = |x: &TaskVector, xd: &TaskVector| {
                let e = [TaskVector::x(), TaskVector::y(), TaskVector::z()];
                TaskVector::from_fn(|i, _| {
                    t_plain(x, &(xd + e[i])) - t_plain(x, xd) - t_plain(x, &e[i])
                })
            };
            let dp_dt = ddt(|t| momentum(&x_at(t), &xd_at(t)), 1e-4);
            let h = 1e-4;
            let dt_dx = TaskVector::from_fn(|k, _| {
                let mut e = TaskVector::zeros();
                e[k] = 1.0;
                ddt(|s| t_plain(&(x0 + e * s), &v), h)
            });
            let dv_dx = TaskVector::from_fn(|k, _| {
                let mut e = TaskVector::zeros();
                e[k] = 1.0;
                ddt(|s| plain_potential(&p, &(x0 + e * s)), h)
            });
            let f = task_force(&bodies(&p, &x0, model), &v, &a, &Wrench::zero()).unwrap();
            let residual = dp_dt - dt_dx + dv_dx - f;
            assert!(
                residual.amax() <= 1e-6 * f.amax(),
                "{model:?}: residual {residual:?} for F = {f:?}"
            );
        }
    }
}

#[test]
fn potential_energy_gradient_is_the_gravity_part_of_n() {
    let p = Params::paper();
    let mut rng = common::rng(27);
    for _ in 0..200 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let n = generalized_gravity(&bodies(&p, &x, Model::Exact), &Wrench::zero());
        let grad = TaskVector::from_fn(|k, _| {
            let mut e = TaskVector::zeros();
            e[k] = 1.0;
            ddt(
                |s| potential_energy(&p, &inverse_kinematics(&p, &(x + e * s)).unwrap()),
                1e-4,
            )
        });
        assert!((n - grad).amax() < 1e-8 * n.amax());
        assert!(
            (potential_energy(&p, &inverse_kinematics(&p, &x).unwrap()) - plain_potential(&p, &x))
                .abs()
                < 1e-12
        );
    }
}

#[test]
fn external_wrench_enters_as_virtual_work() {
    // δW = f·δp + n·δθ must equal −N_ext·δX for every virtual displacement.
    let p = Params::paper();
    let mut rng = common::rng(28);
    for _ in 0..100 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let u = common::velocity(&mut rng);
        let w = Wrench {
            force: V3::new(120.0, -80.0, -400.0),
            moment: V3::new(15.0, -7.0, 3.0),
        };
        let bj = bodies(&p, &x, Model::Exact);
        let n_ext = generalized_gravity(&bj, &w) - generalized_gravity(&bj, &Wrench::zero());
        let pose_at = |t: f64| inverse_kinematics(&p, &(x + u * t)).unwrap().pose;
        let v_p = ddt(|t| pose_at(t).position, 1e-4);
        let omega = vee(&(ddt(|t| pose_at(t).rotation, 1e-4) * pose_at(0.0).rotation.transpose()));
        let power = w.force.dot(&v_p) + w.moment.dot(&omega);
        assert!((power + n_ext.dot(&u)).abs() < 1e-7 * (1.0 + power.abs()));
    }
}

/// Classic RK4 on (X, Ẋ) under conservative limb forces: a linear spring
/// per limb about `d0` with stiffness `k` and offset `tau0`,
/// `τ = tau0 − k (d − d0)`, potential `Σ ½ k (d − d0)² − tau0·d`
/// (test-local, so the check does not rest on the simulator's integrators).
/// Returns the total energy at the start and at the end.
fn rk4_energy(
    p: &Params,
    x0: TaskVector,
    v0: TaskVector,
    springs: (JointVector, JointVector, f64),
    steps: usize,
    h: f64,
) -> (f64, f64) {
    let (tau0, d0, k) = springs;
    let acc = |x: &TaskVector, v: &TaskVector| {
        let l = inverse_kinematics(p, x).unwrap();
        let tau = tau0 - (l.lengths - d0) * k;
        forward_dynamics(
            &body_jacobians(p, &l, Model::Exact),
            v,
            &tau,
            &Wrench::zero(),
        )
        .unwrap()
    };
    let energy = |x: &TaskVector, v: &TaskVector| {
        let l = inverse_kinematics(p, x).unwrap();
        let stretch = l.lengths - d0;
        kinetic_energy(&body_jacobians(p, &l, Model::Exact), v)
            + potential_energy(p, &l)
            + 0.5 * k * stretch.norm_squared()
            - tau0.dot(&l.lengths)
    };
    let (mut x, mut v) = (x0, v0);
    let e0 = energy(&x, &v);
    for _ in 0..steps {
        let (k1x, k1v) = (v, acc(&x, &v));
        let (k2x, k2v) = (
            v + k1v * (h / 2.0),
            acc(&(x + k1x * (h / 2.0)), &(v + k1v * (h / 2.0))),
        );
        let (k3x, k3v) = (
            v + k2v * (h / 2.0),
            acc(&(x + k2x * (h / 2.0)), &(v + k2v * (h / 2.0))),
        );
        let (k4x, k4v) = (v + k3v * h, acc(&(x + k3x * h), &(v + k3v * h)));
        x += (k1x + k2x * 2.0 + k3x * 2.0 + k4x) * (h / 6.0);
        v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
    }
    (e0, energy(&x, &v))
}

#[test]
fn exact_model_conserves_kinetic_energy_without_gravity_or_forces() {
    let mut values = ParamValues::paper();
    values.gravity = V3::zeros();
    let p = Params::new(values).unwrap();
    let mut rng = common::rng(29);
    for _ in 0..2 {
        let x0 = common::pose_in_workspace(&p, &mut rng);
        let v0 = common::velocity(&mut rng) * 0.1;
        let none = (JointVector::zeros(), JointVector::zeros(), 0.0);
        let (e0, e1) = rk4_energy(&p, x0, v0, none, 20_000, 1e-4);
        assert!(((e1 - e0) / e0).abs() <= 1e-8, "drift {:e}", (e1 - e0) / e0);
    }
}

#[test]
fn exact_model_conserves_total_energy_with_gravity_and_limb_springs() {
    let p = Params::paper();
    let x0 = TaskVector::new(0.7, 0.1, -0.1);
    // Spring forces that hold the start pose statically (stiff enough to be
    // stable): the platform oscillates about it under the initial velocity.
    let bj = bodies(&p, &x0, Model::Exact);
    let tau0 = minimum_norm(
        &bj.inverse_jacobian,
        &generalized_gravity(&bj, &Wrench::zero()),
    )
    .unwrap();
    let d0 = bj.limbs.lengths;
    let v0 = TaskVector::new(0.01, 0.3, -0.3);
    let (e0, e1) = rk4_energy(&p, x0, v0, (tau0, d0, 2.0e4), 20_000, 1e-4);
    let kinetic0 = kinetic_energy(&bj, &v0);
    assert!(
        ((e1 - e0) / kinetic0).abs() <= 1e-8,
        "drift {:e} of T0",
        (e1 - e0) / kinetic0
    );
}

#[test]
fn forward_dynamics_inverts_inverse_dynamics() {
    let p = Params::paper();
    let mut rng = common::rng(30);
    for _ in 0..1000 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let (xd, xdd) = (common::velocity(&mut rng), common::velocity(&mut rng) * 5.0);
        let w = Wrench {
            force: V3::new(50.0, -20.0, -300.0),
            moment: V3::new(5.0, 2.0, -1.0),
        };
        for model in [Model::Paper, Model::Exact] {
            let bj = bodies(&p, &x, model);
            let f = task_force(&bj, &xd, &xdd, &w).unwrap();
            let tau = minimum_norm(&bj.inverse_jacobian, &f).unwrap();
            let back = forward_dynamics(&bj, &xd, &tau, &w).unwrap();
            assert!((back - xdd).amax() <= 1e-9 * (1.0 + xdd.amax()));
        }
    }
}

#[test]
fn joint_space_dynamics_gives_the_minimum_norm_forces() {
    let p = Params::paper();
    let mut rng = common::rng(31);
    for _ in 0..300 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let (xd, xdd) = (common::velocity(&mut rng), common::velocity(&mut rng) * 5.0);
        let bj = bodies(&p, &x, Model::Exact);
        let limbs = inverse_kinematics(&p, &x).unwrap();
        let j0 = inverse_jacobian(&limbs);
        let (qd, qdd) = (j0 * xd, j0 * xdd + acceleration_bias(&limbs, &xd));
        let js = joint_space_dynamics(&bj, &xd, &Wrench::zero()).unwrap();
        let tau_q = js.mass * qdd + js.coriolis * qd + js.gravity;
        let f = task_force(&bj, &xd, &xdd, &Wrench::zero()).unwrap();
        let tau = minimum_norm(&j0, &f).unwrap();
        assert!((tau_q - tau).amax() <= 1e-9 * (1.0 + tau.amax()));
        assert!((js.mass - js.mass.transpose()).amax() < 1e-12 * js.mass.amax());
    }
}

#[test]
fn j0_rate_matrix_matches_bias_and_finite_differences() {
    let p = Params::paper();
    let mut rng = common::rng(32);
    for _ in 0..300 {
        let x = common::pose_in_workspace(&p, &mut rng);
        let xd = common::velocity(&mut rng);
        let limbs = inverse_kinematics(&p, &x).unwrap();
        let rate = inverse_jacobian_rate(&limbs, &xd);
        assert!(
            (rate * xd - acceleration_bias(&limbs, &xd)).amax() < 1e-12 * (1.0 + xd.norm_squared())
        );
        let fd = ddt(
            |t| inverse_jacobian(&inverse_kinematics(&p, &(x + xd * t)).unwrap()),
            1e-4,
        );
        assert!((rate - fd).amax() < 1e-8 * (1.0 + fd.amax()));
    }
}

#[test]
fn non_finite_inputs_are_errors() {
    let p = Params::paper();
    let bj = bodies(&p, &TaskVector::new(0.7, 0.0, 0.0), Model::Exact);
    let nan = TaskVector::new(f64::NAN, 0.0, 0.0);
    let ok = TaskVector::zeros();
    use pm_core::DynamicsError::NotFinite;
    assert_eq!(task_force(&bj, &nan, &ok, &Wrench::zero()), Err(NotFinite));
    assert_eq!(task_force(&bj, &ok, &nan, &Wrench::zero()), Err(NotFinite));
    let bad_wrench = Wrench {
        force: V3::new(0.0, f64::INFINITY, 0.0),
        moment: V3::zeros(),
    };
    assert_eq!(task_force(&bj, &ok, &ok, &bad_wrench), Err(NotFinite));
    for (v, y, a) in [(nan, ok, ok), (ok, nan, ok), (ok, ok, nan)] {
        assert_eq!(
            reference_task_force(&bj, &v, &y, &a, &Wrench::zero()),
            Err(NotFinite)
        );
    }
    assert_eq!(
        reference_task_force(&bj, &ok, &ok, &ok, &bad_wrench),
        Err(NotFinite)
    );
    assert_eq!(
        forward_dynamics(&bj, &ok, &JointVector::repeat(f64::NAN), &Wrench::zero()),
        Err(NotFinite)
    );
    assert_eq!(
        joint_space_dynamics(&bj, &nan, &Wrench::zero()),
        Err(NotFinite)
    );
}
