//! The dynamic regressor: the actuator-side task force is linear in the
//! inertial and friction parameters, `J_0ᵀ f_a = Y(X, Ẋ, Ẍ) π` (eq 23, 25
//! with the plant's limb friction added), for dynamic identification.
//!
//! ## The parameter vector π ([`PARAMS`] = 102 entries)
//! For each of the nine bodies (order of [`crate::dynamics`]: platform, then
//! lower and upper sublimb of limbs 1–4) ten *standard* parameters about a
//! point fixed in the body, in the body's frame (SPEC §4):
//! `[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz]`, the mass,
//! the first moment `m c` (c the centre of mass from the reference point) and
//! the inertia about the reference point (not the centre of mass), which is
//! what makes the force linear in π.
//! * platform: reference point A, frame `A-uvw`;
//! * lower sublimb i: reference point the base joint `B_i` (fixed, so its
//!   mass never enters: that column is zero), limb frame;
//! * upper sublimb i: reference point the platform joint `A_i`, limb frame.
//!
//! Then per limb three friction and offset parameters ([`FRICTION_PARAMS`]),
//! `[c_v, F_c, f_0]`: the drive force needed on top of the mechanism's is
//! `c_v ḋ + F_c φ(ḋ) + f_0`, `φ(v) = tanh(v / v_s)` (the plant's smoothed
//! Coulomb law; `v_s = 0` gives `sign v`), `f_0` a constant force offset:
//! the law of [`crate::friction`], the one the plant and the controller's
//! compensation use.
//!
//! ## How it is computed
//! Each body's Newton–Euler wrench about its reference point O, in its frame
//! (primes), is linear in its ten parameters (Khalil & Dombre, *Modeling,
//! Identification and Control of Robots*, §9.3):
//! `f' = m (a_O' − g') + (ω̇'× + ω'×ω'×) (m c)`,
//! `n' = I_O ω̇' + ω' × I_O ω' + (m c) × (a_O' − g')`,
//! and enters the task force through the body's partial velocities,
//! `F += J_Oᵀ R f' + J_ωᵀ R n'` (virtual work). The body accelerations come
//! from the platform's and the limbs' kinematics here, independently of
//! [`crate::dynamics`], against which the tests check `Y π = F_X`.

use crate::dynamics::{BODIES, is_spr, limb_frame};
use crate::error::DynamicsError;
use crate::friction::LimbFriction;
use crate::friction::coulomb_shape;
use crate::inverse_kinematics::LimbGeometry;
use crate::jacobian::{inverse_jacobian, platform_jacobian, platform_jacobian_rate};
use crate::{JointVector, LIMBS, Mat3, Params, Real, TaskVector, Vec3};
use nalgebra::{SMatrix, SVector};

/// Standard parameters per body: mass, first moment (3), inertia (6).
pub const BODY_PARAMS: usize = 10;
/// Friction and offset parameters per limb: `[c_v, F_c, f_0]`.
pub const FRICTION_PARAMS: usize = 3;
/// Index of the first friction parameter in π.
pub const FRICTION_OFFSET: usize = BODIES * BODY_PARAMS;
/// Length of π: 9 bodies × 10 + 4 limbs × 3.
pub const PARAMS: usize = FRICTION_OFFSET + LIMBS * FRICTION_PARAMS;

/// The regressor `Y` (3 × [`PARAMS`]): task force (N, N·m) per unit parameter.
pub type Regressor = SMatrix<Real, 3, PARAMS>;
/// A parameter vector π (module docs for the layout and units).
pub type ParamVector = SVector<Real, PARAMS>;

/// Names of the ten standard parameters of one body, in π order.
pub const BODY_PARAM_NAMES: [&str; BODY_PARAMS] = [
    "m", "mx", "my", "mz", "ixx", "ixy", "ixz", "iyy", "iyz", "izz",
];
/// Names of the nine bodies, in π order.
pub const BODY_NAMES: [&str; BODIES] = [
    "platform", "lower1", "upper1", "lower2", "upper2", "lower3", "upper3", "lower4", "upper4",
];
/// Names of the three friction parameters of one limb, in π order.
pub const FRICTION_PARAM_NAMES: [&str; FRICTION_PARAMS] = ["viscous", "coulomb", "offset"];

/// Motion of one body's reference point and frame.
#[derive(Debug, Clone, Copy)]
struct BodyMotion {
    /// Body frame in the base frame.
    rotation: Mat3,
    /// Velocity of the reference point.
    velocity: Vec3,
    /// Angular velocity (true, spin included).
    angular: Vec3,
    /// Acceleration of the reference point.
    acceleration: Vec3,
    /// Angular acceleration.
    angular_acceleration: Vec3,
}

/// Body motions for task velocity `xdot` and acceleration `xddot`.
fn body_motions(
    limbs: &LimbGeometry,
    xdot: &TaskVector,
    xddot: &TaskVector,
) -> [BodyMotion; BODIES] {
    let jp = platform_jacobian(&limbs.pose);
    let jpd = platform_jacobian_rate(&limbs.pose, xdot);
    let v_a = jp.linear * xdot;
    let w_p = jp.angular * xdot;
    let acc_a = jp.linear * xddot + jpd.linear * xdot;
    let wd_p = jp.angular * xddot + jpd.angular * xdot;
    let rot = limbs.pose.rotation;
    let mut out = [BodyMotion {
        rotation: rot,
        velocity: v_a,
        angular: w_p,
        acceleration: acc_a,
        angular_acceleration: wd_p,
    }; BODIES];
    let v_axis = limbs.pose.v_axis();
    for i in 0..LIMBS {
        let a = limbs.platform_offsets[i];
        let (s, d) = (limbs.directions[i], limbs.lengths[i]);
        // Platform joint: u = d s, u̇ and ü from the rigid platform.
        let u_dot = v_a + w_p.cross(&a);
        let u_ddot = acc_a + wd_p.cross(&a) + w_p.cross(&w_p.cross(&a));
        let d_dot = s.dot(&u_dot);
        let s_dot = (u_dot - s * d_dot) / d;
        let d_ddot = s_dot.dot(&u_dot) + s.dot(&u_ddot);
        let s_ddot = (u_ddot - s * d_ddot - s_dot * (2.0 * d_dot)) / d;
        let mut w = s.cross(&s_dot);
        let mut wd = s.cross(&s_ddot);
        let frame_x = if is_spr(i) {
            let spin = w_p.dot(&s);
            let spin_dot = wd_p.dot(&s) + w_p.dot(&s_dot);
            w += s * spin;
            wd += s * spin_dot + s_dot * spin;
            v_axis
        } else {
            Vec3::x()
        };
        let rotation = limb_frame(&s, &frame_x);
        out[1 + 2 * i] = BodyMotion {
            rotation,
            velocity: Vec3::zeros(),
            angular: w,
            acceleration: Vec3::zeros(),
            angular_acceleration: wd,
        };
        out[2 + 2 * i] = BodyMotion {
            rotation,
            velocity: u_dot,
            angular: w,
            acceleration: u_ddot,
            angular_acceleration: wd,
        };
    }
    out
}

/// `L(w)` with `I w = L(w) [I_xx, I_xy, I_xz, I_yy, I_yz, I_zz]`.
fn inertia_map(w: &Vec3) -> SMatrix<Real, 3, 6> {
    #[rustfmt::skip]
    let l = SMatrix::<Real, 3, 6>::new(
        w.x, w.y, w.z, 0.0, 0.0, 0.0,
        0.0, w.x, 0.0, w.y, w.z, 0.0,
        0.0, 0.0, w.x, 0.0, w.y, w.z,
    );
    l
}

/// The body's wrench regressor (6×10): `[f'; n'] = W [m, m c, I_O]`.
fn wrench_regressor(acc: &Vec3, w: &Vec3, wd: &Vec3) -> SMatrix<Real, 6, BODY_PARAMS> {
    let mut out = SMatrix::<Real, 6, BODY_PARAMS>::zeros();
    out.fixed_view_mut::<3, 1>(0, 0).copy_from(acc);
    let wx = w.cross_matrix();
    out.fixed_view_mut::<3, 3>(0, 1)
        .copy_from(&(wd.cross_matrix() + wx * wx));
    out.fixed_view_mut::<3, 3>(3, 1)
        .copy_from(&(-acc.cross_matrix()));
    out.fixed_view_mut::<3, 6>(3, 4)
        .copy_from(&(inertia_map(wd) + wx * inertia_map(w)));
    out
}

/// The regressor `Y(X, Ẋ, Ẍ)` at the pose of `limbs` (module docs): for
/// every π, `Y π` is the task force `J_0ᵀ f_a` the drives must deliver for
/// the motion, with the exact model (SPEC §4) of the bodies described by π,
/// gravity `gravity` (base frame, m/s²), and limb friction with Coulomb
/// smoothing velocity `smoothing_velocity` (m/s, 0 for `sign`).
///
/// # Errors
/// [`DynamicsError::NotFinite`] if `xdot`, `xddot`, `gravity` or
/// `smoothing_velocity` is not finite, or `smoothing_velocity < 0`.
pub fn regressor(
    limbs: &LimbGeometry,
    xdot: &TaskVector,
    xddot: &TaskVector,
    gravity: &Vec3,
    smoothing_velocity: Real,
) -> Result<Regressor, DynamicsError> {
    let finite = |v: &[Real]| v.iter().all(|x| x.is_finite());
    let valid = finite(xdot.as_slice())
        && finite(xddot.as_slice())
        && finite(gravity.as_slice())
        && smoothing_velocity.is_finite()
        && smoothing_velocity >= 0.0;
    if !valid {
        return Err(DynamicsError::NotFinite);
    }
    let motion = body_motions(limbs, xdot, xddot);
    // Partial velocities: the motions for Ẋ = e_k (only velocities are used).
    let zero = TaskVector::zeros();
    let partials = [
        body_motions(limbs, &TaskVector::x(), &zero),
        body_motions(limbs, &TaskVector::y(), &zero),
        body_motions(limbs, &TaskVector::z(), &zero),
    ];
    let mut y = Regressor::zeros();
    for (b, m) in motion.iter().enumerate() {
        let rt = m.rotation.transpose();
        let w = wrench_regressor(
            &(rt * (m.acceleration - gravity)),
            &(rt * m.angular),
            &(rt * m.angular_acceleration),
        );
        for (k, p) in partials.iter().enumerate() {
            let mut jk = SVector::<Real, 6>::zeros();
            jk.fixed_rows_mut::<3>(0).copy_from(&(rt * p[b].velocity));
            jk.fixed_rows_mut::<3>(3).copy_from(&(rt * p[b].angular));
            y.fixed_view_mut::<1, BODY_PARAMS>(k, b * BODY_PARAMS)
                .copy_from(&(jk.transpose() * w));
        }
    }
    let j0 = inverse_jacobian(limbs);
    let rates: JointVector = j0 * xdot;
    for i in 0..LIMBS {
        let c = FRICTION_OFFSET + i * FRICTION_PARAMS;
        let shape = [rates[i], coulomb_shape(rates[i], smoothing_velocity), 1.0];
        for k in 0..3 {
            for (n, s) in shape.iter().enumerate() {
                y[(k, c + n)] = j0[(i, k)] * s;
            }
        }
    }
    Ok(y)
}

/// Standard parameters of one body from its mass `m`, centre of mass `c`
/// (from the reference point, body frame) and inertia `I_c` about the
/// centre of mass: `[m, m c, I_c + m (|c|² 1 − c cᵀ)]` (parallel axes).
#[must_use]
pub fn body_parameters(mass: Real, com: &Vec3, inertia: &Mat3) -> [Real; BODY_PARAMS] {
    let io = inertia + (Mat3::identity() * com.norm_squared() - com * com.transpose()) * mass;
    [
        mass,
        mass * com.x,
        mass * com.y,
        mass * com.z,
        io[(0, 0)],
        io[(0, 1)],
        io[(0, 2)],
        io[(1, 1)],
        io[(1, 2)],
        io[(2, 2)],
    ]
}

/// The standard parameter vector π of a model and per-limb friction:
/// platform centre of mass at A, lower sublimb's at `e_1 s_i` from `B_i`,
/// upper sublimb's at `−e_2 s_i` from `A_i` (eq 10–11).
#[must_use]
pub fn standard_parameters(params: &Params, friction: &[LimbFriction; LIMBS]) -> ParamVector {
    let v = params.values();
    let mut pi = ParamVector::zeros();
    let mut put = |body: usize, p: [Real; BODY_PARAMS]| {
        for (n, x) in p.into_iter().enumerate() {
            pi[body * BODY_PARAMS + n] = x;
        }
    };
    put(
        0,
        body_parameters(v.platform_mass, &Vec3::zeros(), &v.platform_inertia),
    );
    for i in 0..LIMBS {
        put(
            1 + 2 * i,
            body_parameters(
                v.lower_mass,
                &Vec3::new(0.0, 0.0, v.lower_com),
                &v.lower_inertia,
            ),
        );
        put(
            2 + 2 * i,
            body_parameters(
                v.upper_mass,
                &Vec3::new(0.0, 0.0, -v.upper_com),
                &v.upper_inertia,
            ),
        );
    }
    for (i, f) in friction.iter().enumerate() {
        let c = FRICTION_OFFSET + i * FRICTION_PARAMS;
        pi[c] = f.viscous;
        pi[c + 1] = f.coulomb;
        pi[c + 2] = f.offset;
    }
    pi
}

/// Length of the structured parameter vector θ: what a [`Params`] and a
/// friction table can hold (module docs of [`structured_index`]).
pub const STRUCTURED: usize = 7 + 7 + 8 + LIMBS * FRICTION_PARAMS;
/// Index in θ of the first friction parameter (limb 1's `c_v`).
pub const STRUCTURED_FRICTION_OFFSET: usize = 22;
/// The structured regressor `Y S` (3 × [`STRUCTURED`]).
pub type StructuredRegressor = SMatrix<Real, 3, STRUCTURED>;
/// A structured parameter vector θ ([`structured_index`] for the layout).
pub type StructuredVector = SVector<Real, STRUCTURED>;

/// The structure `π = S θ` of a model a [`Params`] can describe: the entry
/// of θ that π's entry `k` equals, or `None` where π's entry is zero or
/// never enters (the lower sublimbs' masses: their columns of `Y` are
/// zero). S selects (each row at most one 1), so this is all of it.
///
/// θ ([`STRUCTURED`] = 34 entries):
/// * 0–6: the platform's mass and its inertia about A
///   `[m, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz]` (its centre of mass at A: no
///   first moment);
/// * 7–13: one lower sublimb shared by the four limbs, `m_1 e_1` and its
///   inertia about `B_i` (its mass never enters: the reference point is
///   fixed);
/// * 14–21: one upper sublimb shared by the four, `m_2`, `m_2 c_z`
///   (`c_z = −e_2`) and its inertia about `A_i`;
/// * 22–33: per limb `[c_v, F_c, f_0]`.
#[must_use]
pub const fn structured_index(k: usize) -> Option<usize> {
    if k >= PARAMS {
        return None;
    }
    if k >= FRICTION_OFFSET {
        return Some(STRUCTURED_FRICTION_OFFSET + (k - FRICTION_OFFSET));
    }
    let (body, n) = (k / BODY_PARAMS, k % BODY_PARAMS);
    let lower = body % 2 == 1;
    match (body, n) {
        (0, 0) => Some(0),
        (0, 4..) => Some(1 + n - 4),
        (0, _) => None,
        (_, 3) if lower => Some(7),
        (_, 4..) if lower => Some(8 + n - 4),
        (_, 0) if !lower => Some(14),
        (_, 3) if !lower => Some(15),
        (_, 4..) if !lower => Some(16 + n - 4),
        _ => None,
    }
}

/// The structured regressor `Y S` of a regressor `y` ([`structured_index`]).
#[must_use]
pub fn structured_regressor(y: &Regressor) -> StructuredRegressor {
    let mut out = StructuredRegressor::zeros();
    for k in 0..PARAMS {
        if let Some(j) = structured_index(k) {
            for r in 0..3 {
                out[(r, j)] += y[(r, k)];
            }
        }
    }
    out
}

/// θ of a model and its limb friction, with `π = S θ` equal to
/// [`standard_parameters`] (each θ entry read off limb 1's bodies, which
/// the other limbs' equal).
#[must_use]
pub fn structured_parameters(
    params: &Params,
    friction: &[LimbFriction; LIMBS],
) -> StructuredVector {
    let pi = standard_parameters(params, friction);
    let mut theta = StructuredVector::zeros();
    // Bodies 0–2 (platform, limb 1's sublimbs) and the friction hold every
    // θ entry; later limbs map onto the same ones.
    for k in (0..3 * BODY_PARAMS).chain(FRICTION_OFFSET..PARAMS) {
        if let Some(j) = structured_index(k) {
            theta[j] = pi[k];
        }
    }
    theta
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ParamValues;
    use crate::dynamics::{Model, Wrench, body_jacobians, task_force};
    use crate::inverse_kinematics::inverse_kinematics;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_motion(rng: &mut ChaCha8Rng) -> (TaskVector, TaskVector, TaskVector) {
        let x = TaskVector::new(
            rng.random_range(0.55..0.85),
            rng.random_range(-0.6..0.6),
            rng.random_range(-0.6..0.6),
        );
        let xd = TaskVector::from_fn(|_, _| rng.random_range(-1.5..1.5));
        let xdd = TaskVector::from_fn(|_, _| rng.random_range(-8.0..8.0));
        (x, xd, xdd)
    }

    /// A model with generic (non-diagonal, non-axisymmetric) inertias, so
    /// every inertia column and the frame conventions are exercised.
    fn generic_params() -> Params {
        let mut v = ParamValues::paper();
        let sym = |d: [Real; 3], o: [Real; 3]| {
            Mat3::new(d[0], o[0], o[1], o[0], d[1], o[2], o[1], o[2], d[2])
        };
        v.platform_inertia = sym([0.08, 0.11, 0.17], [0.004, -0.006, 0.003]);
        v.lower_inertia = sym([0.028, 0.021, 0.006], [0.002, -0.001, 0.0015]);
        v.upper_inertia = sym([0.026, 0.019, 0.005], [-0.0015, 0.001, 0.002]);
        Params::new(v).expect("valid generic model")
    }

    #[test]
    fn structured_parameters_rebuild_the_standard_ones() {
        // π = S θ entry by entry, for a model with generic inertias and
        // friction, and Y S θ = Y π at random motions.
        let params = generic_params();
        let friction = [0, 1, 2, 3].map(|i| LimbFriction {
            viscous: 30.0 + i as Real,
            coulomb: 12.0 - i as Real,
            offset: 0.5 * i as Real - 0.7,
        });
        let pi = standard_parameters(&params, &friction);
        let theta = structured_parameters(&params, &friction);
        // The lower sublimbs' masses are the one exception: never in θ,
        // their columns are zero (checked below).
        let lower_mass = |k: usize| {
            k < FRICTION_OFFSET && k.is_multiple_of(BODY_PARAMS) && (k / BODY_PARAMS) % 2 == 1
        };
        for k in 0..PARAMS {
            let rebuilt = structured_index(k).map_or(0.0, |j| theta[j]);
            if !lower_mass(k) {
                assert_eq!(rebuilt, pi[k], "π[{k}]");
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..20 {
            let (x, xd, xdd) = random_motion(&mut rng);
            let limbs = inverse_kinematics(&params, &x).unwrap();
            let y = regressor(&limbs, &xd, &xdd, &params.values().gravity, 1e-3).unwrap();
            for k in (0..PARAMS).filter(|&k| lower_mass(k)) {
                assert_eq!(y.column(k).amax(), 0.0);
            }
            let direct = y * pi;
            let structured = structured_regressor(&y) * theta;
            assert!((direct - structured).amax() < 1e-9 * direct.amax().max(1.0));
        }
        assert_eq!(structured_index(PARAMS), None);
    }

    #[test]
    fn regressor_times_parameters_is_the_exact_task_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let friction = [LimbFriction::default(); LIMBS];
        for params in [Params::paper(), generic_params()] {
            let pi = standard_parameters(&params, &friction);
            for _ in 0..500 {
                let (x, xd, xdd) = random_motion(&mut rng);
                let limbs = inverse_kinematics(&params, &x).expect("pose");
                let bj = body_jacobians(&params, &limbs, Model::Exact);
                let f = task_force(&bj, &xd, &xdd, &Wrench::zero()).expect("force");
                let y =
                    regressor(&limbs, &xd, &xdd, &params.values().gravity, 0.0).expect("regressor");
                let err = (y * pi - f).amax();
                assert!(err <= 1e-9, "|Yπ − F| = {err:e} at {x:?}");
            }
        }
    }

    #[test]
    fn friction_and_offset_columns_are_the_limb_forces_mapped_by_j0() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let params = Params::paper();
        let friction = [
            LimbFriction {
                viscous: 40.0,
                coulomb: 15.0,
                offset: 2.0,
            },
            LimbFriction {
                viscous: 30.0,
                coulomb: 10.0,
                offset: -1.0,
            },
            LimbFriction {
                viscous: 45.0,
                coulomb: 12.0,
                offset: 0.5,
            },
            LimbFriction {
                viscous: 35.0,
                coulomb: 18.0,
                offset: 3.0,
            },
        ];
        let pi = standard_parameters(&params, &friction);
        for vs in [0.0, 1e-3] {
            for _ in 0..200 {
                let (x, xd, xdd) = random_motion(&mut rng);
                let limbs = inverse_kinematics(&params, &x).expect("pose");
                let bj = body_jacobians(&params, &limbs, Model::Exact);
                let f = task_force(&bj, &xd, &xdd, &Wrench::zero()).expect("force");
                let rates = bj.inverse_jacobian * xd;
                let tau_fr = JointVector::from_fn(|i, _| {
                    let fr = &friction[i];
                    let phi = if vs > 0.0 {
                        (rates[i] / vs).tanh()
                    } else {
                        rates[i].signum()
                    };
                    fr.viscous * rates[i] + fr.coulomb * phi + fr.offset
                });
                let expected = f + bj.inverse_jacobian.transpose() * tau_fr;
                let y =
                    regressor(&limbs, &xd, &xdd, &params.values().gravity, vs).expect("regressor");
                let err = (y * pi - expected).amax();
                assert!(err <= 1e-9, "|Yπ − F| = {err:e}");
            }
        }
    }

    #[test]
    fn the_fixed_lower_sublimb_mass_never_enters() {
        let params = Params::paper();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (x, xd, xdd) = random_motion(&mut rng);
        let limbs = inverse_kinematics(&params, &x).expect("pose");
        let y = regressor(&limbs, &xd, &xdd, &params.values().gravity, 0.0).expect("y");
        for i in 0..LIMBS {
            assert_eq!(y.column((1 + 2 * i) * BODY_PARAMS).amax(), 0.0);
        }
        assert!(y.column(0).amax() > 1.0);
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let params = Params::paper();
        let limbs = inverse_kinematics(&params, &TaskVector::new(0.7, 0.0, 0.0)).expect("pose");
        let g = params.values().gravity;
        let z = TaskVector::zeros();
        let nan = TaskVector::new(Real::NAN, 0.0, 0.0);
        assert_eq!(
            regressor(&limbs, &nan, &z, &g, 0.0),
            Err(DynamicsError::NotFinite)
        );
        assert_eq!(
            regressor(&limbs, &z, &nan, &g, 0.0),
            Err(DynamicsError::NotFinite)
        );
        assert_eq!(
            regressor(&limbs, &z, &z, &g, -1.0),
            Err(DynamicsError::NotFinite)
        );
    }
}
