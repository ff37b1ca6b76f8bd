//! Task-space dynamics `F_X = M(X) Ẍ + C(X, Ẋ) Ẋ + N(X)` (eq 23) of the
//! nine bodies, in two models (SPEC §4).
//!
//! ## Bodies and their velocities
//! Body 0 is the platform (mass `m_a`, inertia `I_p`, centre of mass at A).
//! For limb i (0-based here, limb i+1 in the docs) body `1 + 2i` is the lower
//! sublimb (mass `m_1`, centre `r_1i = b_i + e_1 s_i`, eq 10) and `2 + 2i` the
//! upper one (mass `m_2`, centre `r_2i = b_i + (d_i − e_2) s_i`, eq 11). With
//! `J_ai = J_vp − [a_i]× J_wp` (eq 12–13), `J_di = s_iᵀ J_ai` (row i of
//! `J_0`) and `J_si = (J_ai − s_i J_di)/d_i` (so `ṡ_i = J_si Ẋ`):
//! * `v_1i = e_1 J_si Ẋ` (eq 15), `v_2i = (s_i J_di + (d_i − e_2) J_si) Ẋ` (eq 16–17);
//! * the limb's angular velocity perpendicular to its axis,
//!   `s_i × ṡ_i = [s_i]× J_si Ẋ`, which equals eq 14's `s_i × v_ai / d_i`;
//! * the SPR limbs (2 and 4) also spin about their axis with the platform:
//!   `(ω_p · s_i) s_i` (SPEC §4).
//!
//! ## The two models
//! Both have the kinetic energy `T = Σ ½ m |v|² + ½ ωᵀ I_B ω` and the same
//! potential `V = −Σ m gᵀ r`; inertias rotate with their body frames
//! (`I_B = R_b I R_bᵀ`; platform: `A-uvw`; RPU limb: x = e_x, z = s_i;
//! SPR limb: x = v, z = s_i; y = z × x). They differ only in the ω that
//! enters T:
//! * [`Model::Exact`]: the true angular velocity (spin included), the ground
//!   truth a plant must follow;
//! * [`Model::Paper`]: eq 14's `s_i × v_ai / d_i` for every limb (no spin),
//!   the model of the paper's controller.
//!
//! `M` is the Hessian of T in `Ẋ`; [`coriolis_matrix`] is its Christoffel
//! form, so `Ṁ − 2C` is skew-symmetric (Property 2). The paper's eq 24 is a
//! Newton–Euler factorisation; for the exact model its contraction `C Ẋ`
//! equals the Christoffel one (Kane form); for the paper model eq 24 is not
//! skew-consistent. [`coriolis_vector`] computes the Christoffel `C Ẋ` of
//! either model at velocity level (Kane form plus the correction of eq 14's
//! non-holonomic limb velocity), and [`coriolis_product`] any `C(X, Ẋ) y`
//! from the same pass over two velocities.
//!
//! ## Inverse dynamics in one pass
//! [`task_force`] and [`reference_task_force`] need no mass matrix for
//! `M Ẍ`: `Ẍ` enters the platform's acceleration bias (`J̇_vp v + J_vp Ẍ`,
//! `J̇_wp v + J_wp Ẍ`); every body's bias the Coriolis pass derives from it
//! (eq 18's `J̇_ai v`, `J̇_di v`, `J̇_si v`, the angular `J̇_ω v`) is linear
//! in it and becomes the body's full acceleration `J Ẍ + J̇ v`, so the
//! pass's `Jᵀ (m a)` and `J_ωᵀ I α` sums are `M Ẍ + C v` (the Newton–Euler
//! form of eq 23). Gravity and the external wrench join the same sums
//! (`N`), and [`forward_dynamics`] carries the limb forces (`− J_0ᵀ τ`)
//! the same way.
//!
//! ## Sign of N (SPEC §4)
//! `N = ∂V/∂X − J_pᵀ [f_e; n_e] = −Σ m J_vᵀ g − J_vpᵀ f_e − J_wpᵀ n_e`. The
//! paper prints the gravity part with the opposite sign; with this one the
//! limbs push (τ > 0) to hold the platform up.

use crate::error::DynamicsError;
use crate::inverse_kinematics::LimbGeometry;
use crate::jacobian::{
    InverseJacobian, PlatformJacobian, cross_columns, platform_jacobian, platform_jacobian_rate,
    platform_joint_jacobian,
};
use crate::math::SpdFactor;
use crate::{JointVector, LIMBS, Mat3, Params, Real, TaskVector, Vec3};
use nalgebra::RowVector3;

/// Number of rigid bodies: the platform and two sublimbs per limb.
pub const BODIES: usize = 1 + 2 * LIMBS;

/// Which limb angular velocity enters the kinetic energy (SPEC §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Model {
    /// Eq 14 for every limb (no spin of the SPR limbs about their axes): the
    /// paper's controller model.
    #[default]
    Paper,
    /// True angular velocities (the SPR limbs spin at `ω_p · s_i`): the
    /// plant's ground truth.
    Exact,
}

/// External wrench on the platform at A, base frame (the cutting load).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    /// Force `f_e` (N).
    pub force: Vec3,
    /// Moment `n_e` about A (N·m).
    pub moment: Vec3,
}

impl Wrench {
    /// No load.
    #[must_use]
    pub fn zero() -> Self {
        Self::default()
    }

    fn is_finite(&self) -> bool {
        self.force
            .iter()
            .chain(self.moment.iter())
            .all(|v| v.is_finite())
    }
}

/// Velocity Jacobians of one body: `v = linear · Ẋ` (centre of mass) and
/// `ω = angular · Ẋ`, both base frame. [`BodyJacobians::rates`] returns
/// their time derivatives `J̇` along a task velocity in this type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyJacobian {
    /// Linear-velocity Jacobian of the centre of mass (3×3).
    pub linear: Mat3,
    /// Angular-velocity Jacobian used in the kinetic energy of the model (3×3).
    pub angular: Mat3,
    /// Angular-velocity Jacobian of the body *frame* (the true one; the
    /// inertia rotates with it). Equal to `angular` except for the SPR limbs
    /// in [`Model::Paper`].
    pub frame_angular: Mat3,
}

const ZERO3: Mat3 = Mat3::from_array_storage(nalgebra::ArrayStorage([[0.0; 3]; 3]));

impl BodyJacobian {
    const ZERO: Self = Self {
        linear: ZERO3,
        angular: ZERO3,
        frame_angular: ZERO3,
    };
}

/// Everything the dynamics needs at one pose, for one model: the limb
/// geometry, `J_p`, `J_0`, and per rotating group (the platform; each limb,
/// whose two sublimbs share their angular velocity and frame) its angular
/// Jacobian and summed rotated inertia. Build it once per pose with
/// [`body_jacobians`]; every dynamics function reads it.
///
/// The sublimbs' linear Jacobians are not stored: with
/// `J_di = s_iᵀ J_ai` (row i of `J_0`) and `J_si`, they are `e_1 J_si`
/// (eq 15) and `s_i J_di + (d_i − e_2) J_si` (eq 16–17).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyJacobians {
    /// The model these Jacobians belong to.
    pub model: Model,
    /// Limb geometry at the pose.
    pub limbs: LimbGeometry,
    /// `J_vp`, `J_wp` (eq 4).
    pub platform: PlatformJacobian,
    /// `J_0` (eq 3); row i is `J_di = s_iᵀ J_ai`.
    pub inverse_jacobian: InverseJacobian,
    /// `J_si = (J_ai − s_i J_di)/d_i`, so that `ṡ_i = J_si Ẋ`, per limb.
    pub direction_jacobians: [Mat3; LIMBS],
    /// Per limb, the angular-velocity Jacobian of the model shared by its
    /// two sublimbs: `[s_i]× J_si` (eq 14's `s_i × ṡ_i`), plus the spin
    /// `s_i s_iᵀ J_wp` of the SPR limbs in [`Model::Exact`].
    pub limb_angular: [Mat3; LIMBS],
    /// Platform inertia about A in the base frame, `R I_p Rᵀ` (kg·m²).
    pub platform_inertia: Mat3,
    /// Per limb, the summed inertia of its two sublimbs in the base frame,
    /// `R_b (I_1 + I_2) R_bᵀ` (kg·m²; each about its own centre of mass,
    /// which is what the angular kinetic energy `½ ωᵀ I_B ω` needs).
    pub limb_inertias: [Mat3; LIMBS],
    /// Masses `[m_a, m_1, m_2]` (kg).
    masses: [Real; 3],
    gravity: Vec3,
    lower_com: Real,
    upper_com: Real,
}

/// Whether limb `limb` (0-based) is an SPR limb (limbs 2 and 4, SPEC §2),
/// whose body frame's x axis is `v`; the RPU limbs' is `e_x` (SPEC §4).
#[must_use]
pub fn is_spr(limb: usize) -> bool {
    limb % 2 == 1
}

/// Limb body frame `R_b = [x, z × x, z]` with z = `s` (SPEC §4).
#[must_use]
pub fn limb_frame(s: &Vec3, x: &Vec3) -> Mat3 {
    Mat3::from_columns(&[*x, s.cross(x), *s])
}

/// The symmetric `Aᵀ B` for a product known to be symmetric (a Gram or
/// congruence `Jᵀ (I J)` with symmetric `I`): the upper triangle, mirrored.
fn symmetric_tr_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let d = |i: usize, j: usize| a.column(i).dot(&b.column(j));
    let (m01, m02, m12) = (d(0, 1), d(0, 2), d(1, 2));
    Mat3::new(d(0, 0), m01, m02, m01, d(1, 1), m12, m02, m12, d(2, 2))
}

/// `R I Rᵀ`, symmetric by construction.
fn rotate_inertia(r: &Mat3, inertia: &Mat3) -> Mat3 {
    symmetric_tr_mul(&r.transpose(), &(inertia * r.transpose()))
}

/// `s_iᵀ J_wp`: the SPR limb's spin `ω_p · s_i` per unit `Ẋ` (SPEC §4).
fn spin_row(s: &Vec3, platform: &PlatformJacobian) -> RowVector3<Real> {
    s.transpose() * platform.angular
}

/// Mass, inertia and velocity Jacobians of the nine bodies at the pose of
/// `limbs`, for `model`, grouped as [`BodyJacobians`] documents. A loop
/// that builds them every cycle keeps one and calls
/// [`BodyJacobians::update`] instead (no 1.7 kB result to copy out).
#[must_use]
pub fn body_jacobians(params: &Params, limbs: &LimbGeometry, model: Model) -> BodyJacobians {
    let mut bj = BodyJacobians::ZERO;
    bj.update(params, limbs, model);
    bj
}

const ZERO_VEC3: Vec3 = Vec3::from_array_storage(nalgebra::ArrayStorage([[0.0; 3]; 1]));

impl BodyJacobians {
    /// All zeros (no pose; every mass zero): storage for [`Self::update`],
    /// the caller-owned workspace of a loop.
    pub const ZERO: Self = Self {
        model: Model::Paper,
        limbs: LimbGeometry {
            pose: crate::pose::Pose {
                task: ZERO_VEC3,
                rotation: ZERO3,
                position: ZERO_VEC3,
            },
            lengths: JointVector::from_array_storage(nalgebra::ArrayStorage([[0.0; LIMBS]; 1])),
            directions: [ZERO_VEC3; LIMBS],
            base_points: [ZERO_VEC3; LIMBS],
            platform_offsets: [ZERO_VEC3; LIMBS],
        },
        platform: PlatformJacobian {
            linear: ZERO3,
            angular: ZERO3,
        },
        inverse_jacobian: InverseJacobian::from_array_storage(nalgebra::ArrayStorage(
            [[0.0; LIMBS]; 3],
        )),
        direction_jacobians: [ZERO3; LIMBS],
        limb_angular: [ZERO3; LIMBS],
        platform_inertia: ZERO3,
        limb_inertias: [ZERO3; LIMBS],
        masses: [0.0; 3],
        gravity: ZERO_VEC3,
        lower_com: 0.0,
        upper_com: 0.0,
    };

    /// Rebuild in place at the pose of `limbs`, for `model`: afterwards
    /// `self` equals [`body_jacobians`]`(params, limbs, model)`. Every
    /// field is written where it lies.
    pub fn update(&mut self, params: &Params, limbs: &LimbGeometry, model: Model) {
        let v = params.values();
        let v_axis = limbs.pose.v_axis();
        let sublimb_inertia = v.lower_inertia + v.upper_inertia;
        self.model = model;
        self.limbs = *limbs;
        self.platform = platform_jacobian(&limbs.pose);
        self.platform_inertia = rotate_inertia(&limbs.pose.rotation, &v.platform_inertia);
        self.masses = [v.platform_mass, v.lower_mass, v.upper_mass];
        self.gravity = v.gravity;
        self.lower_com = v.lower_com;
        self.upper_com = v.upper_com;
        for i in 0..LIMBS {
            let s = limbs.directions[i];
            let ja = platform_joint_jacobian(limbs, &self.platform, i);
            let jd = s.transpose() * ja;
            // One division per limb, not nine (a division costs several products).
            let js = (ja - s * jd) * limbs.lengths[i].recip();
            let perp = cross_columns(&s, &js);
            let spr = is_spr(i);
            self.limb_angular[i] = if spr && model == Model::Exact {
                perp + s * spin_row(&s, &self.platform)
            } else {
                perp
            };
            let frame_x = if spr { v_axis } else { Vec3::x() };
            self.limb_inertias[i] = rotate_inertia(&limb_frame(&s, &frame_x), &sublimb_inertia);
            self.inverse_jacobian.set_row(i, &jd);
            self.direction_jacobians[i] = js;
        }
    }

    /// The angular-velocity Jacobian of limb `limb`'s body *frame* (the true
    /// one, spin included; the inertia rotates with it): [`Self::limb_angular`]
    /// except for the SPR limbs in [`Model::Paper`].
    fn limb_frame_angular(&self, limb: usize) -> Mat3 {
        let angular = self.limb_angular[limb];
        if is_spr(limb) && self.model == Model::Paper {
            let s = self.limbs.directions[limb];
            angular + s * spin_row(&s, &self.platform)
        } else {
            angular
        }
    }

    /// Mass and linear-velocity Jacobian of every body's centre of mass, in
    /// the order of the module docs (eq 12–17).
    fn linear_jacobians(&self) -> [(Real, Mat3); BODIES] {
        let [m_a, m_1, m_2] = self.masses;
        let mut out = [(m_a, self.platform.linear); BODIES];
        for i in 0..LIMBS {
            let (s, d) = (self.limbs.directions[i], self.limbs.lengths[i]);
            let js = self.direction_jacobians[i];
            let jd = self.inverse_jacobian.row(i);
            out[1 + 2 * i] = (m_1, js * self.lower_com);
            out[2 + 2 * i] = (m_2, s * jd + js * (d - self.upper_com));
        }
        out
    }

    /// Time derivatives `J̇` of every body's Jacobians when the mechanism
    /// moves with task velocity `u` (linear in `u`; with `u = e_k` they are
    /// the partial derivatives `∂J/∂X_k`).
    #[must_use]
    pub fn rates(&self, u: &TaskVector) -> [BodyJacobian; BODIES] {
        let limbs = &self.limbs;
        let jp = &self.platform;
        let jpd = platform_jacobian_rate(&limbs.pose, u);
        let w_p = jp.angular * u;
        let mut out = [BodyJacobian::ZERO; BODIES];
        out[0] = BodyJacobian {
            linear: jpd.linear,
            angular: jpd.angular,
            frame_angular: jpd.angular,
        };
        for i in 0..LIMBS {
            let (s, d) = (limbs.directions[i], limbs.lengths[i]);
            let ja = platform_joint_jacobian(limbs, jp, i);
            let jd = self.inverse_jacobian.row(i).into_owned();
            let js = self.direction_jacobians[i];
            let a = limbs.platform_offsets[i];
            let a_dot = w_p.cross(&a);
            let ja_dot =
                jpd.linear - a_dot.cross_matrix() * jp.angular - a.cross_matrix() * jpd.angular;
            let v_a = ja * u;
            let d_dot = s.dot(&v_a);
            let s_dot = (v_a - s * d_dot) / d;
            let jd_dot = s_dot.transpose() * ja + s.transpose() * ja_dot;
            let js_dot = (ja_dot - s_dot * jd - s * jd_dot) / d - js * (d_dot / d);
            let perp_dot = s_dot.cross_matrix() * js + s.cross_matrix() * js_dot;
            let frame_dot = if is_spr(i) {
                let sw = s.transpose() * jp.angular;
                let sw_dot = s_dot.transpose() * jp.angular + s.transpose() * jpd.angular;
                perp_dot + s_dot * sw + s * sw_dot
            } else {
                perp_dot
            };
            let angular = match self.model {
                Model::Exact => frame_dot,
                Model::Paper => perp_dot,
            };
            out[1 + 2 * i] = BodyJacobian {
                linear: js_dot * self.lower_com,
                angular,
                frame_angular: frame_dot,
            };
            out[2 + 2 * i] = BodyJacobian {
                linear: s_dot * jd + s * jd_dot + js * d_dot + js_dot * (d - self.upper_com),
                angular,
                frame_angular: frame_dot,
            };
        }
        out
    }

    /// The pose's task coordinates.
    #[must_use]
    pub fn task(&self) -> TaskVector {
        self.limbs.pose.task
    }
}

/// Inertia matrix `M(X)` (eq 24, 3×3, symmetric positive definite):
/// `Σ_b m_b J_vbᵀ J_vb + J_ωbᵀ I_b J_ωb`.
///
/// Per limb, with `s_iᵀ J_si = 0` (`J_si` projects onto the plane normal to
/// `s_i`), the two sublimbs' linear parts (eq 15–17) are
/// `(m_1 e_1² + m_2 (d_i − e_2)²) J_siᵀ J_si + m_2 J_diᵀ J_di`; the angular
/// part is summed per rotating group (the two sublimbs share `J_ω`):
/// `J_ωᵀ (I_1 + I_2)_B J_ω`.
#[must_use]
pub fn mass_matrix(bj: &BodyJacobians) -> Mat3 {
    let [m_a, m_1, m_2] = bj.masses;
    let jp = &bj.platform;
    let mut m = symmetric_tr_mul(&jp.linear, &jp.linear) * m_a
        + symmetric_tr_mul(&jp.angular, &(bj.platform_inertia * jp.angular));
    let lower = m_1 * bj.lower_com * bj.lower_com;
    for i in 0..LIMBS {
        let js = &bj.direction_jacobians[i];
        let jd = bj.inverse_jacobian.row(i);
        let upper = bj.limbs.lengths[i] - bj.upper_com;
        let angular = &bj.limb_angular[i];
        m += symmetric_tr_mul(js, js) * (lower + m_2 * upper * upper)
            + jd.tr_mul(&jd) * m_2
            + symmetric_tr_mul(angular, &(bj.limb_inertias[i] * angular));
    }
    m
}

/// Rotating groups: the platform, and each limb's two sublimbs, which share
/// their angular velocity and body frame. Per group: `(J_ω, J_ω,frame,
/// I_B J_ω)` with `I_B` the group's summed rotated inertia.
fn rotating_groups(bj: &BodyJacobians) -> [(Mat3, Mat3, Mat3); 1 + LIMBS] {
    let mut groups = [(ZERO3, ZERO3, ZERO3); 1 + LIMBS];
    let jw = bj.platform.angular;
    groups[0] = (jw, jw, bj.platform_inertia * jw);
    for i in 0..LIMBS {
        let angular = bj.limb_angular[i];
        groups[1 + i] = (
            angular,
            bj.limb_frame_angular(i),
            bj.limb_inertias[i] * angular,
        );
    }
    groups
}

/// `Ṁ` along `u` given the groups of [`rotating_groups`]: `B + Bᵀ` with
/// `B = Σ_bodies m J̇_vᵀ J_v + Σ_groups (J̇_ωᵀ (I J_ω) + J_ωᵀ [ω_f]× (I J_ω))`.
fn mass_matrix_rate_with(
    bj: &BodyJacobians,
    groups: &[(Mat3, Mat3, Mat3); 1 + LIMBS],
    u: &TaskVector,
) -> Mat3 {
    let rates = bj.rates(u);
    let mut b = Mat3::zeros();
    for ((mass, linear), jd) in bj.linear_jacobians().iter().zip(rates.iter()) {
        b += jd.linear.transpose() * (linear * *mass);
    }
    for (g, (angular, frame_angular, inertia_jacobian)) in groups.iter().enumerate() {
        // Body 0 for the platform, the lower sublimb for a limb group.
        let angular_rate = rates[if g == 0 { 0 } else { 2 * g - 1 }].angular;
        let w = frame_angular * u;
        let w_ij = Mat3::from_columns(&[
            w.cross(&inertia_jacobian.column(0).into_owned()),
            w.cross(&inertia_jacobian.column(1).into_owned()),
            w.cross(&inertia_jacobian.column(2).into_owned()),
        ]);
        b += angular_rate.transpose() * inertia_jacobian + angular.transpose() * w_ij;
    }
    b + b.transpose()
}

/// `Ṁ` along a task velocity `u`: `Σ m (J̇_vᵀJ_v + J_vᵀJ̇_v) + J̇_ωᵀ I J_ω +
/// J_ωᵀ I J̇_ω + J_ωᵀ ([ω_f]× I − I [ω_f]×) J_ω`, ω_f the body frame's true
/// angular velocity (the inertia rotates with it). With `u = e_k` this is
/// `∂M/∂X_k`.
///
/// Computed as `B + Bᵀ`, `B = Σ m J̇_vᵀ J_v + Σ (J̇_ωᵀ A + J_ωᵀ [ω_f]× A)`,
/// `A = I J_ω`, with the two sublimbs of a limb as one rotating group
/// (equal `J_ω` and frame, summed inertia).
#[must_use]
pub fn mass_matrix_rate(bj: &BodyJacobians, u: &TaskVector) -> Mat3 {
    mass_matrix_rate_with(bj, &rotating_groups(bj), u)
}

/// The partial derivatives `[∂M/∂z, ∂M/∂α, ∂M/∂β]`.
#[must_use]
pub fn mass_matrix_partials(bj: &BodyJacobians) -> [Mat3; 3] {
    let groups = rotating_groups(bj);
    [
        mass_matrix_rate_with(bj, &groups, &TaskVector::x()),
        mass_matrix_rate_with(bj, &groups, &TaskVector::y()),
        mass_matrix_rate_with(bj, &groups, &TaskVector::z()),
    ]
}

/// Coriolis/centrifugal matrix `C(X, Ẋ)` in the Christoffel form,
/// `C_ij = Σ_k ½ (∂M_ij/∂X_k + ∂M_ik/∂X_j − ∂M_jk/∂X_i) Ẋ_k`, written as
/// `C = ½ (Ṁ + A − Aᵀ)` with column j of `A` = `(∂M/∂X_j) Ẋ`. Hence
/// `Ṁ − 2C = Aᵀ − A` is skew-symmetric (paper Property 2).
#[must_use]
pub fn coriolis_matrix(bj: &BodyJacobians, xdot: &TaskVector) -> Mat3 {
    let partials = mass_matrix_partials(bj);
    let m_dot = partials[0] * xdot[0] + partials[1] * xdot[1] + partials[2] * xdot[2];
    let a = Mat3::from_columns(&[partials[0] * xdot, partials[1] * xdot, partials[2] * xdot]);
    (m_dot + a - a.transpose()) * 0.5
}

/// The vector `C(X, Ẋ) Ẋ` (equal to `coriolis_matrix(bj, xdot) * xdot`),
/// at velocity level in one pass over the bodies, for both models.
///
/// With `v = Ẋ`, every body's bias `J̇ v` comes from the limb accelerations
/// of eq 18 (`J̇_ai v = J̇_vp v + (J̇_wp v) × a_i + ω_p × (ω_p × a_i)`,
/// `J̇_di v = ṡ_i·v_ai + s_i·J̇_ai v`, `J̇_si v = (J̇_ai v − 2 ṡ_i ḋ_i − s_i J̇_di v)/d_i`),
/// never a 3×3 `J̇`. `C Ẋ = Ṁ Ẋ − ½ ∂(ẊᵀMẊ)/∂X`, which per rotating body
/// (angular Jacobian `J` of the model, frame Jacobian `F`, `ω = J v`,
/// `ω_f = F v`) is
/// `Jᵀ (I J̇v + ω_f × Iω − I(ω_f × ω)) + Fᵀ(ω × Iω) + Σ_j e_j (Iω)·Δ_j` with
/// `Δ_j = Σ_k (∂_k J_j − ∂_j J_k) v_k`:
/// * a true angular velocity (`J = F`: the platform, every body of
///   [`Model::Exact`], the RPU limbs): `Δ_j = ω × J_j`, and the sum
///   collapses to the Newton–Euler / Kane form `Jᵀ (I J̇v + ω × Iω)`
///   (SPEC §4);
/// * eq 14's `ω = s × ṡ` of the SPR limbs in [`Model::Paper`]:
///   `∂_k(s × ∂_j s) − ∂_j(s × ∂_k s) = 2 ∂_k s × ∂_j s`, so
///   `Δ_j = 2 ṡ × J_s,j` and the row is `2 J_sᵀ ((Iω) × ṡ)`.
///
/// The two sublimbs' linear terms `m_1 J_v1ᵀ J̇_v1 v + m_2 J_v2ᵀ J̇_v2 v` are
/// gathered as `J_siᵀ (…) + J_diᵀ (…)` (their Jacobians of eq 15–17); with
/// `J_ω = [s_i]× J_si` (eq 14, plus `s_i s_iᵀ J_wp` for an SPR limb's spin)
/// the angular terms `J_ωᵀ y` join the same `J_siᵀ` product as
/// `J_siᵀ (y × s_i)`, and the `J_wpᵀ` and `J_diᵀ` (= `J_0ᵀ`) products are
/// applied once for all bodies.
#[must_use]
pub fn coriolis_vector(bj: &BodyJacobians, xdot: &TaskVector) -> TaskVector {
    coriolis_pass::<One>(bj, xdot, None)
}

/// The product `C(X, Ẋ) y` of the Christoffel matrix with any task vector
/// (eq 33's `C(X, Ẋ) Ẋ_d`), equal to `coriolis_matrix(bj, xdot) * y`, in
/// one velocity-level pass. The Christoffel form `Σ_jk Γ_ijk Ẋ_k y_j` is
/// the symmetric bilinear form of the quadratic `Γ(v) = C(X, v) v`
/// ([`coriolis_vector`]): the same pass with every product of two
/// velocity-linear factors `f(v, v)` replaced by `½ (f(Ẋ, y) + f(y, Ẋ))`
/// (the polarisation `¼ (Γ(Ẋ + y) − Γ(Ẋ − y))`, without its two passes).
/// Everything linear after those products (the biases' sums, `J_sᵀ`,
/// `J_wpᵀ`, `J_0ᵀ`) is done once.
#[must_use]
pub fn coriolis_product(bj: &BodyJacobians, xdot: &TaskVector, y: &TaskVector) -> TaskVector {
    coriolis_pass::<Two>(bj, &[*xdot, *y], None)
}

/// The task velocities of a Coriolis pass: one ([`coriolis_vector`], the
/// quadratic form) or two ([`coriolis_product`], its symmetric bilinear
/// form).
trait Velocities {
    /// One value per velocity.
    type Each<T>;
    /// `f` of each velocity's value.
    fn map<T, U>(each: &Self::Each<T>, f: impl Fn(&T) -> U) -> Self::Each<U>;
    /// [`limb_motion`] of limb `i` for each velocity (not through
    /// [`Self::map`]: a closure called twice is not inlined).
    fn limb_motions(
        bj: &BodyJacobians,
        i: usize,
        platform: &Self::Each<PlatformMotion>,
    ) -> Self::Each<LimbMotion>;
    /// A product of two velocity-linear factors: `f(a, a)` for one velocity,
    /// `½ (f(a, b) + f(b, a))` for two.
    fn sym<T, R>(each: &Self::Each<T>, f: impl Fn(&T, &T) -> R) -> R
    where
        R: core::ops::Add<Output = R> + core::ops::Mul<Real, Output = R>;
}

/// One task velocity.
enum One {}
/// Two task velocities.
enum Two {}

impl Velocities for One {
    type Each<T> = T;
    #[inline(always)]
    fn map<T, U>(each: &T, f: impl Fn(&T) -> U) -> U {
        f(each)
    }
    #[inline(always)]
    fn limb_motions(bj: &BodyJacobians, i: usize, platform: &PlatformMotion) -> LimbMotion {
        limb_motion(bj, i, platform)
    }
    #[inline(always)]
    fn sym<T, R>(each: &T, f: impl Fn(&T, &T) -> R) -> R
    where
        R: core::ops::Add<Output = R> + core::ops::Mul<Real, Output = R>,
    {
        f(each, each)
    }
}

impl Velocities for Two {
    type Each<T> = [T; 2];
    #[inline(always)]
    fn map<T, U>([a, b]: &[T; 2], f: impl Fn(&T) -> U) -> [U; 2] {
        [f(a), f(b)]
    }
    #[inline(always)]
    fn limb_motions(bj: &BodyJacobians, i: usize, [p, q]: &[PlatformMotion; 2]) -> [LimbMotion; 2] {
        [limb_motion(bj, i, p), limb_motion(bj, i, q)]
    }
    #[inline(always)]
    fn sym<T, R>([a, b]: &[T; 2], f: impl Fn(&T, &T) -> R) -> R
    where
        R: core::ops::Add<Output = R> + core::ops::Mul<Real, Output = R>,
    {
        (f(a, b) + f(b, a)) * 0.5
    }
}

/// The platform's velocity-linear quantities for one task velocity.
struct PlatformMotion {
    v: TaskVector,
    /// `(J̇_vp, J̇_wp)` along `v`.
    rate: PlatformJacobian,
    /// `v_p = J_vp v`.
    linear: Vec3,
    /// `ω_p = J_wp v`.
    angular: Vec3,
    /// `I_p ω_p` (base frame).
    momentum: Vec3,
}

/// A limb's velocity-linear quantities for one task velocity.
struct LimbMotion {
    /// `v_ai`.
    v_a: Vec3,
    /// `ḋ_i`.
    d_dot: Real,
    /// `ṡ_i`.
    s_dot: Vec3,
    /// `ω_p`.
    w_p: Vec3,
    /// Spin rate `s_i·ω_p`.
    spin: Real,
    /// The model's angular velocity ω of the limb.
    w: Vec3,
    /// Its frame's angular velocity ω_f.
    w_f: Vec3,
    /// `I_B ω` of the limb's summed inertia.
    iw: Vec3,
}

/// Limb `i`'s [`LimbMotion`] for the platform motion `p`.
#[inline(always)]
fn limb_motion(bj: &BodyJacobians, i: usize, p: &PlatformMotion) -> LimbMotion {
    let (s, d, a) = (
        bj.limbs.directions[i],
        bj.limbs.lengths[i],
        bj.limbs.platform_offsets[i],
    );
    let v_a = p.linear + p.angular.cross(&a);
    let d_dot = s.dot(&v_a);
    let s_dot = (v_a - s * d_dot) * d.recip();
    let spin = s.dot(&p.angular);
    let w_perp = s.cross(&s_dot);
    let w_f = if is_spr(i) { w_perp + s * spin } else { w_perp };
    let w = if bj.model == Model::Exact {
        w_f
    } else {
        w_perp
    };
    LimbMotion {
        v_a,
        d_dot,
        s_dot,
        w_p: p.angular,
        spin,
        w,
        w_f,
        iw: bj.limb_inertias[i] * w,
    }
}

/// The velocity-independent terms a Coriolis pass can carry along: gravity
/// and the external wrench (`N`), with the limb forces `τ` of
/// [`forward_dynamics`] (`− J_0ᵀ τ`) or the task acceleration `Ẍ` of
/// [`task_force`] and [`reference_task_force`] (`M Ẍ`; module docs,
/// *Inverse dynamics in one pass*).
struct Loads<'a> {
    wrench: &'a Wrench,
    tau: Option<&'a JointVector>,
    acceleration: Option<&'a TaskVector>,
}

/// The platform's weight plus the external force, `m_a g + f_e` (mapped
/// by `J_vpᵀ`; `N` subtracts it).
fn platform_load(bj: &BodyJacobians, wrench: &Wrench) -> Vec3 {
    bj.gravity * bj.masses[0] + wrench.force
}

/// Gravity of limb `i`'s two sublimbs (eq 15–17) as the pass's per-limb
/// loads: the force mapped by `J_siᵀ`, `g (m_1 e_1 + m_2 (d_i − e_2))`,
/// and the axial one mapped by `J_diᵀ`, `m_2 (s_i·g)` (both with the sign
/// of a weight: `N` subtracts them).
fn limb_weight(bj: &BodyJacobians, i: usize) -> (Vec3, Real) {
    let [_, m_1, m_2] = bj.masses;
    let (s, d) = (bj.limbs.directions[i], bj.limbs.lengths[i]);
    let weight = m_1 * bj.lower_com + m_2 * (d - bj.upper_com);
    (bj.gravity * weight, m_2 * s.dot(&bj.gravity))
}

/// [`coriolis_vector`] (one velocity) or [`coriolis_product`] (two); with
/// `loads`, `M Ẍ + C(X, v) v + N − J_0ᵀ τ` in the same pass (the loads join
/// the pass's force sums before their Jacobians map them once; `Loads`).
fn coriolis_pass<V: Velocities>(
    bj: &BodyJacobians,
    v: &V::Each<TaskVector>,
    loads: Option<Loads<'_>>,
) -> TaskVector {
    let [m_a, m_1, m_2] = bj.masses;
    let limbs = &bj.limbs;
    let jp = &bj.platform;
    let inertia = &bj.platform_inertia;
    let platform = V::map(v, |v| {
        let angular = jp.angular * v;
        PlatformMotion {
            v: *v,
            rate: platform_jacobian_rate(&limbs.pose, v),
            linear: jp.linear * v,
            angular,
            momentum: inertia * angular,
        }
    });
    let mut acc_p = V::sym(&platform, |p, q| p.rate.linear * q.v);
    let mut alpha_p = V::sym(&platform, |p, q| p.rate.angular * q.v);
    if let Some(a) = loads.as_ref().and_then(|l| l.acceleration) {
        acc_p += jp.linear * a;
        alpha_p += jp.angular * a;
    }
    // Moments through J_wpᵀ (the platform's, the SPR limbs' spin) and the
    // limbs' axial forces through J_0ᵀ, each applied once at the end.
    let mut moment = inertia * alpha_p + V::sym(&platform, |p, q| p.angular.cross(&q.momentum));
    let mut platform_force = acc_p * m_a;
    let mut axial = JointVector::zeros();
    if let Some(l) = &loads {
        platform_force -= platform_load(bj, l.wrench);
        moment -= l.wrench.moment;
        if let Some(tau) = l.tau {
            axial -= tau;
        }
    }
    let mut c = jp.linear.transpose() * platform_force;
    let lower = m_1 * bj.lower_com;
    for i in 0..LIMBS {
        let (s, d, a) = (
            limbs.directions[i],
            limbs.lengths[i],
            limbs.platform_offsets[i],
        );
        let spr = is_spr(i);
        // The two sublimbs rotate together: one group, summed inertia.
        let inertia = &bj.limb_inertias[i];
        let motion = V::limb_motions(bj, i, &platform);
        let acc_a = acc_p
            + alpha_p.cross(&a)
            + V::sym(&platform, |p, q| p.angular.cross(&q.angular.cross(&a)));
        let d_bias = V::sym(&motion, |m, n| m.s_dot.dot(&n.v_a)) + s.dot(&acc_a);
        let stretch = V::sym(&motion, |m, n| m.s_dot * (2.0 * n.d_dot));
        let s_bias = (acc_a - stretch - s * d_bias) * d.recip();
        let upper = d - bj.upper_com;
        let upper_bias = stretch + s * d_bias + s_bias * upper;
        // Everything that goes through J_siᵀ: the sublimbs' linear terms,
        // and the angular ones, as `([s]× J_s)ᵀ y = J_sᵀ (y × s)`.
        let mut direction = s_bias * (lower * bj.lower_com) + upper_bias * (m_2 * upper);
        axial[i] += m_2 * s.dot(&upper_bias);
        if loads.is_some() {
            let (weight, axial_weight) = limb_weight(bj, i);
            direction -= weight;
            axial[i] -= axial_weight;
        }
        let perp_bias = s.cross(&s_bias);
        let w_iw = V::sym(&motion, |m, n| m.w.cross(&n.iw));
        match (bj.model, spr) {
            (Model::Exact, true) => {
                // J_ω = [s]× J_s + s (sᵀ J_wp).
                let spin_bias = V::sym(&motion, |m, n| m.s_dot * n.spin)
                    + s * (V::sym(&motion, |m, n| m.s_dot.dot(&n.w_p)) + s.dot(&alpha_p));
                let y = inertia * (perp_bias + spin_bias) + w_iw;
                direction += y.cross(&s);
                moment += s * s.dot(&y);
            }
            (Model::Paper, true) => {
                // J_ω = [s]× J_s; the frame's is J_ω + s (sᵀ J_wp).
                let y = inertia * perp_bias + V::sym(&motion, |m, n| m.w_f.cross(&n.iw))
                    - inertia * V::sym(&motion, |m, n| m.w_f.cross(&n.w))
                    + w_iw;
                direction += y.cross(&s) + V::sym(&motion, |m, n| m.iw.cross(&n.s_dot)) * 2.0;
                moment += s * s.dot(&w_iw);
            }
            (_, false) => direction += (inertia * perp_bias + w_iw).cross(&s),
        }
        c += bj.direction_jacobians[i].transpose() * direction;
    }
    c + jp.angular.transpose() * moment + bj.inverse_jacobian.transpose() * axial
}

/// `N(X) = ∂V/∂X − J_pᵀ [f_e; n_e]` (eq 23–24 with SPEC §4's sign):
/// gravity `−Σ m J_vᵀ g` minus the external wrench mapped to task space.
/// Per limb the two sublimbs' gravity (eq 15–17) is
/// `J_siᵀ g (m_1 e_1 + m_2 (d_i − e_2)) + J_diᵀ m_2 (s_i·g)`.
#[must_use]
pub fn generalized_gravity(bj: &BodyJacobians, wrench: &Wrench) -> TaskVector {
    let mut n = bj.platform.linear.transpose() * platform_load(bj, wrench)
        + bj.platform.angular.transpose() * wrench.moment;
    for i in 0..LIMBS {
        let (weight, axial_weight) = limb_weight(bj, i);
        n += bj.direction_jacobians[i].transpose() * weight
            + bj.inverse_jacobian.row(i).transpose() * axial_weight;
    }
    -n
}

/// Potential energy `V = −Σ m gᵀ r` (J), relative to the base centre.
#[must_use]
pub fn potential_energy(params: &Params, limbs: &LimbGeometry) -> Real {
    let v = params.values();
    let mut mgr = v.platform_mass * v.gravity.dot(&limbs.pose.position);
    for i in 0..LIMBS {
        let (b, s, d) = (limbs.base_points[i], limbs.directions[i], limbs.lengths[i]);
        mgr += v.lower_mass * v.gravity.dot(&(b + s * v.lower_com));
        mgr += v.upper_mass * v.gravity.dot(&(b + s * (d - v.upper_com)));
    }
    -mgr
}

/// Kinetic energy `T = ½ Ẋᵀ M Ẋ` (J).
#[must_use]
pub fn kinetic_energy(bj: &BodyJacobians, xdot: &TaskVector) -> Real {
    0.5 * xdot.dot(&(mass_matrix(bj) * xdot))
}

fn finite(v: &[Real]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Inverse dynamics in task space (eq 23): `F_X = M Ẍ + C Ẋ + N`, in one
/// [`coriolis_vector`] pass carrying `Ẍ`, gravity and the wrench (module
/// docs, *Inverse dynamics in one pass*): no mass matrix is formed.
///
/// # Errors
/// [`DynamicsError::NotFinite`] if `xdot`, `xddot` or the wrench is not finite.
pub fn task_force(
    bj: &BodyJacobians,
    xdot: &TaskVector,
    xddot: &TaskVector,
    wrench: &Wrench,
) -> Result<TaskVector, DynamicsError> {
    if !finite(xdot.as_slice()) || !finite(xddot.as_slice()) || !wrench.is_finite() {
        return Err(DynamicsError::NotFinite);
    }
    let loads = Loads {
        wrench,
        tau: None,
        acceleration: Some(xddot),
    };
    Ok(coriolis_pass::<One>(bj, xdot, Some(loads)))
}

/// Eq 33's model force at the reference, `M(X) Ẍ_d + C(X, Ẋ) Ẋ_d + N(X)`:
/// the measured pose and velocity `Ẋ`, the reference velocity and
/// acceleration. One [`coriolis_product`] pass carrying `Ẍ_d`, gravity
/// and the wrench (module docs, *Inverse dynamics in one pass*): no mass
/// matrix is formed.
///
/// # Errors
/// [`DynamicsError::NotFinite`] if a velocity, the acceleration or the
/// wrench is not finite.
pub fn reference_task_force(
    bj: &BodyJacobians,
    xdot: &TaskVector,
    reference_velocity: &TaskVector,
    reference_acceleration: &TaskVector,
    wrench: &Wrench,
) -> Result<TaskVector, DynamicsError> {
    let inputs = [xdot, reference_velocity, reference_acceleration];
    if !inputs.iter().all(|v| finite(v.as_slice())) || !wrench.is_finite() {
        return Err(DynamicsError::NotFinite);
    }
    let loads = Loads {
        wrench,
        tau: None,
        acceleration: Some(reference_acceleration),
    };
    Ok(coriolis_pass::<Two>(
        bj,
        &[*xdot, *reference_velocity],
        Some(loads),
    ))
}

/// Forward dynamics: `Ẍ = M⁻¹ (J_0ᵀ τ − C Ẋ − N)` (eq 23, 25) by an
/// `L D Lᵀ` Cholesky solve ([`SpdFactor`]),
/// the right-hand side in one pass ([`coriolis_vector`]'s, carrying `τ`,
/// gravity and the wrench along).
///
/// # Errors
/// [`DynamicsError::NotFinite`] for a non-finite input;
/// [`DynamicsError::MassMatrixNotPositiveDefinite`] if a pivot of `M`'s
/// factorisation is not positive.
pub fn forward_dynamics(
    bj: &BodyJacobians,
    xdot: &TaskVector,
    tau: &JointVector,
    wrench: &Wrench,
) -> Result<TaskVector, DynamicsError> {
    if !finite(xdot.as_slice()) || !finite(tau.as_slice()) || !wrench.is_finite() {
        return Err(DynamicsError::NotFinite);
    }
    let loads = Loads {
        wrench,
        tau: Some(tau),
        acceleration: None,
    };
    let rhs = -coriolis_pass::<One>(bj, xdot, Some(loads));
    let factor =
        SpdFactor::new(&mass_matrix(bj)).ok_or(DynamicsError::MassMatrixNotPositiveDefinite)?;
    Ok(factor.solve(&rhs))
}

/// Joint-space dynamics `τ = M_q q̈ + C_q q̇ + N_q` (eq 27), for consistent
/// joint motions `q̇ = J_0 Ẋ`, `q̈ = J_0 Ẍ + J̇_0 Ẋ`, giving the minimum-norm
/// actuator forces of the task force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSpaceDynamics {
    /// `M_q = J_fᵀ M J_f` (4×4, eq 28; `(J_0ᵀ)⁺ = J_fᵀ`).
    pub mass: nalgebra::Matrix4<Real>,
    /// `C_q = J_fᵀ (C − M J_f J̇_0) J_f` (4×4). The paper's eq 28 writes
    /// `J̇_0⁺`; with SPEC §3's left inverse, `J̇_f J_0 = −J_f J̇_0`, so on
    /// consistent `q̇` the two agree and this form needs no `J̇_f`.
    pub coriolis: nalgebra::Matrix4<Real>,
    /// `N_q = J_fᵀ N` (4-vector, N).
    pub gravity: JointVector,
}

/// Joint-space dynamics at the pose of `bj` and task velocity `xdot` (eq 27–28
/// written with the left pseudo-inverse, SPEC §3).
///
/// # Errors
/// [`DynamicsError::NotFinite`] for a non-finite input;
/// [`DynamicsError::Kinematics`] if `J_0` is singular.
pub fn joint_space_dynamics(
    bj: &BodyJacobians,
    xdot: &TaskVector,
    wrench: &Wrench,
) -> Result<JointSpaceDynamics, DynamicsError> {
    if !finite(xdot.as_slice()) || !wrench.is_finite() {
        return Err(DynamicsError::NotFinite);
    }
    let jf = crate::jacobian::forward_jacobian(&bj.inverse_jacobian)?;
    let m = mass_matrix(bj);
    let c = coriolis_matrix(bj, xdot);
    let j0_dot = crate::jacobian::inverse_jacobian_rate(&bj.limbs, xdot);
    Ok(JointSpaceDynamics {
        mass: jf.transpose() * m * jf,
        coriolis: jf.transpose() * (c - m * jf * j0_dot) * jf,
        gravity: jf.transpose() * generalized_gravity(bj, wrench),
    })
}
