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
//! from two such passes.
//!
//! ## Sign of N (SPEC §4)
//! `N = ∂V/∂X − J_pᵀ [f_e; n_e] = −Σ m J_vᵀ g − J_vpᵀ f_e − J_wpᵀ n_e`. The
//! paper prints the gravity part with the opposite sign; with this one the
//! limbs push (τ > 0) to hold the platform up.

use crate::error::DynamicsError;
use crate::inverse_kinematics::LimbGeometry;
use crate::jacobian::{
    InverseJacobian, PlatformJacobian, platform_jacobian, platform_jacobian_rate,
    platform_joint_jacobian,
};
use crate::{JointVector, LIMBS, Mat3, Params, Real, TaskVector, Vec3};
use nalgebra::{Cholesky, RowVector3};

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
/// `ω = angular · Ẋ`, both base frame. In [`BodyJacobians::rates`] the same
/// type holds their time derivatives `J̇` along a task velocity.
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

/// One rigid body at a pose: mass, rotated inertia, velocity Jacobians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Mass (kg).
    pub mass: Real,
    /// Inertia about the centre of mass in the base frame, `R_b I R_bᵀ` (kg·m²).
    pub inertia: Mat3,
    /// Velocity Jacobians of the centre of mass and the body.
    pub jacobian: BodyJacobian,
}

/// Everything the dynamics needs at one pose, for one model: the limb
/// geometry, `J_p`, `J_0`, and per body its mass, rotated inertia and
/// velocity Jacobians. Build it once per pose with [`body_jacobians`]; every
/// dynamics function reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyJacobians {
    /// The model these Jacobians belong to.
    pub model: Model,
    /// Limb geometry at the pose.
    pub limbs: LimbGeometry,
    /// `J_vp`, `J_wp` (eq 4).
    pub platform: PlatformJacobian,
    /// `J_0` (eq 3).
    pub inverse_jacobian: InverseJacobian,
    /// `J_ai` (eq 12–13), per limb.
    pub joint_jacobians: [Mat3; LIMBS],
    /// The nine bodies, in the order of the module docs.
    pub bodies: [Body; BODIES],
    /// `J_si = (J_ai − s_i J_di)/d_i`, so that `ṡ_i = J_si Ẋ`, per limb.
    pub direction_jacobians: [Mat3; LIMBS],
    gravity: Vec3,
    lower_com: Real,
    upper_com: Real,
}

/// Per-limb quantities shared by the Jacobians and their rates.
struct LimbTerms {
    s: Vec3,
    d: Real,
    /// `J_ai` (3×3).
    ja: Mat3,
    /// `J_di = s_iᵀ J_ai` (1×3).
    jd: RowVector3<Real>,
    /// `J_si = (J_ai − s J_di)/d` (3×3).
    js: Mat3,
}

/// Whether limb `limb` (0-based) is an SPR limb (limbs 2 and 4, SPEC §2),
/// whose body frame's x axis is `v`; the RPU limbs' is `e_x` (SPEC §4).
#[must_use]
pub fn is_spr(limb: usize) -> bool {
    limb % 2 == 1
}

fn limb_terms(bj_limbs: &LimbGeometry, platform: &PlatformJacobian, i: usize) -> LimbTerms {
    let s = bj_limbs.directions[i];
    let d = bj_limbs.lengths[i];
    let ja = platform_joint_jacobian(bj_limbs, platform, i);
    let jd = s.transpose() * ja;
    let js = (ja - s * jd) / d;
    LimbTerms { s, d, ja, jd, js }
}

/// Limb body frame `R_b = [x, z × x, z]` with z = `s` (SPEC §4).
#[must_use]
pub fn limb_frame(s: &Vec3, x: &Vec3) -> Mat3 {
    Mat3::from_columns(&[*x, s.cross(x), *s])
}

/// Mass, inertia and velocity Jacobians of the nine bodies at the pose of
/// `limbs`, for `model`.
#[must_use]
pub fn body_jacobians(params: &Params, limbs: &LimbGeometry, model: Model) -> BodyJacobians {
    let v = params.values();
    let platform = platform_jacobian(&limbs.pose);
    let rot = limbs.pose.rotation;
    let v_axis = limbs.pose.v_axis();
    // Built element by element (no zero-filled struct to overwrite).
    let terms: [LimbTerms; LIMBS] = core::array::from_fn(|i| limb_terms(limbs, &platform, i));
    let limb_bodies: [[Body; 2]; LIMBS] = core::array::from_fn(|i| {
        let t = &terms[i];
        let perp = t.s.cross_matrix() * t.js;
        let frame_x = if is_spr(i) { v_axis } else { Vec3::x() };
        let frame_angular = if is_spr(i) {
            perp + t.s * (t.s.transpose() * platform.angular)
        } else {
            perp
        };
        let angular = match model {
            Model::Exact => frame_angular,
            Model::Paper => perp,
        };
        let frame = limb_frame(&t.s, &frame_x);
        [
            Body {
                mass: v.lower_mass,
                inertia: frame * v.lower_inertia * frame.transpose(),
                jacobian: BodyJacobian {
                    linear: t.js * v.lower_com,
                    angular,
                    frame_angular,
                },
            },
            Body {
                mass: v.upper_mass,
                inertia: frame * v.upper_inertia * frame.transpose(),
                jacobian: BodyJacobian {
                    linear: t.s * t.jd + t.js * (t.d - v.upper_com),
                    angular,
                    frame_angular,
                },
            },
        ]
    });
    let platform_body = Body {
        mass: v.platform_mass,
        inertia: rot * v.platform_inertia * rot.transpose(),
        jacobian: BodyJacobian {
            linear: platform.linear,
            angular: platform.angular,
            frame_angular: platform.angular,
        },
    };
    BodyJacobians {
        model,
        limbs: *limbs,
        platform,
        inverse_jacobian: InverseJacobian::from_rows(&terms.each_ref().map(|t| t.jd)),
        joint_jacobians: terms.each_ref().map(|t| t.ja),
        bodies: core::array::from_fn(|b| match b {
            0 => platform_body,
            _ => limb_bodies[(b - 1) / 2][(b - 1) % 2],
        }),
        direction_jacobians: terms.each_ref().map(|t| t.js),
        gravity: v.gravity,
        lower_com: v.lower_com,
        upper_com: v.upper_com,
    }
}

impl BodyJacobians {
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
            let t = LimbTerms {
                s: limbs.directions[i],
                d: limbs.lengths[i],
                ja: self.joint_jacobians[i],
                jd: self.inverse_jacobian.row(i).into_owned(),
                js: self.direction_jacobians[i],
            };
            let a = limbs.platform_offsets[i];
            let a_dot = w_p.cross(&a);
            let ja_dot =
                jpd.linear - a_dot.cross_matrix() * jp.angular - a.cross_matrix() * jpd.angular;
            let v_a = t.ja * u;
            let d_dot = t.s.dot(&v_a);
            let s_dot = (v_a - t.s * d_dot) / t.d;
            let jd_dot = s_dot.transpose() * t.ja + t.s.transpose() * ja_dot;
            let js_dot = (ja_dot - s_dot * t.jd - t.s * jd_dot) / t.d - t.js * (d_dot / t.d);
            let perp_dot = s_dot.cross_matrix() * t.js + t.s.cross_matrix() * js_dot;
            let frame_dot = if is_spr(i) {
                let sw = t.s.transpose() * jp.angular;
                let sw_dot = s_dot.transpose() * jp.angular + t.s.transpose() * jpd.angular;
                perp_dot + s_dot * sw + t.s * sw_dot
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
                linear: s_dot * t.jd
                    + t.s * jd_dot
                    + t.js * d_dot
                    + js_dot * (t.d - self.upper_com),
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
/// The angular part is summed per rotating group (the two sublimbs of a
/// limb share `J_ω`): `Σ_g J_ωgᵀ (I_g J_ωg)`.
#[must_use]
pub fn mass_matrix(bj: &BodyJacobians) -> Mat3 {
    let mut m = Mat3::zeros();
    for body in &bj.bodies {
        let j = &body.jacobian.linear;
        m += j.tr_mul(j) * body.mass;
    }
    for (angular, _, inertia_jacobian) in &rotating_groups(bj) {
        m += angular.tr_mul(inertia_jacobian);
    }
    m
}

/// Rotating groups: the platform, and each limb's two sublimbs, which share
/// their angular velocity and body frame. Per group: `(J_ω, J_ω,frame,
/// I_B J_ω)` with `I_B` the group's summed rotated inertia.
fn rotating_groups(bj: &BodyJacobians) -> [(Mat3, Mat3, Mat3); 1 + LIMBS] {
    let mut groups = [(ZERO3, ZERO3, ZERO3); 1 + LIMBS];
    let p = &bj.bodies[0];
    groups[0] = (
        p.jacobian.angular,
        p.jacobian.frame_angular,
        p.inertia * p.jacobian.angular,
    );
    for i in 0..LIMBS {
        let (lower, upper) = (&bj.bodies[1 + 2 * i], &bj.bodies[2 + 2 * i]);
        let j = &lower.jacobian;
        groups[1 + i] = (
            j.angular,
            j.frame_angular,
            (lower.inertia + upper.inertia) * j.angular,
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
    for (body, jd) in bj.bodies.iter().zip(rates.iter()) {
        b += jd.linear.transpose() * (body.jacobian.linear * body.mass);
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
#[must_use]
pub fn coriolis_vector(bj: &BodyJacobians, xdot: &TaskVector) -> TaskVector {
    let v = xdot;
    let limbs = &bj.limbs;
    let jp = &bj.platform;
    let jpd = platform_jacobian_rate(&limbs.pose, v);
    let w_p = jp.angular * v;
    let acc_p = jpd.linear * v;
    let alpha_p = jpd.angular * v;
    let platform = &bj.bodies[0];
    let iw = platform.inertia * w_p;
    let mut c = jp.linear.transpose() * (acc_p * platform.mass)
        + jp.angular.transpose() * (platform.inertia * alpha_p + w_p.cross(&iw));
    for i in 0..LIMBS {
        let (s, d, a) = (
            limbs.directions[i],
            limbs.lengths[i],
            limbs.platform_offsets[i],
        );
        let v_a = bj.joint_jacobians[i] * v;
        let d_dot = s.dot(&v_a);
        let s_dot = (v_a - s * d_dot) / d;
        let acc_a = acc_p + alpha_p.cross(&a) + w_p.cross(&w_p.cross(&a));
        let d_bias = s_dot.dot(&v_a) + s.dot(&acc_a);
        let s_bias = (acc_a - s_dot * (2.0 * d_dot) - s * d_bias) / d;
        let (lower, upper) = (&bj.bodies[1 + 2 * i], &bj.bodies[2 + 2 * i]);
        let upper_bias = s_dot * (2.0 * d_dot) + s * d_bias + s_bias * (d - bj.upper_com);
        c += lower.jacobian.linear.transpose() * (s_bias * (bj.lower_com * lower.mass))
            + upper.jacobian.linear.transpose() * (upper_bias * upper.mass);
        // The two sublimbs rotate together: one group, summed inertia.
        let inertia = lower.inertia + upper.inertia;
        let w_perp = s.cross(&s_dot);
        let perp_bias = s.cross(&s_bias);
        let spin = is_spr(i).then(|| {
            let sw = s.dot(&w_p);
            let sw_bias = s_dot.dot(&w_p) + s.dot(&alpha_p);
            (s * sw, s_dot * sw + s * sw_bias)
        });
        let j = &lower.jacobian;
        match (bj.model, spin) {
            (Model::Exact, Some((w_spin, spin_bias))) => {
                let w = w_perp + w_spin;
                c += j.angular.transpose()
                    * (inertia * (perp_bias + spin_bias) + w.cross(&(inertia * w)));
            }
            (Model::Paper, Some((w_spin, _))) => {
                let (w, w_f) = (w_perp, w_perp + w_spin);
                let iw = inertia * w;
                c += j.angular.transpose()
                    * (inertia * perp_bias + w_f.cross(&iw) - inertia * w_f.cross(&w))
                    + j.frame_angular.transpose() * w.cross(&iw)
                    + bj.direction_jacobians[i].transpose() * (iw.cross(&s_dot) * 2.0);
            }
            (_, None) => {
                c += j.angular.transpose()
                    * (inertia * perp_bias + w_perp.cross(&(inertia * w_perp)));
            }
        }
    }
    c
}

/// The product `C(X, Ẋ) y` of the Christoffel matrix with any task vector
/// (eq 33's `C(X, Ẋ) Ẋ_d`), equal to `coriolis_matrix(bj, xdot) * y`. The
/// Christoffel form `Σ_jk Γ_ijk Ẋ_k y_j` is symmetric and bilinear in
/// `(Ẋ, y)`, so by polarisation it is
/// `¼ (Γ(Ẋ + y) − Γ(Ẋ − y))` with `Γ(v) = C(X, v) v` ([`coriolis_vector`]):
/// two velocity-level passes instead of the three `∂M/∂X_k`.
#[must_use]
pub fn coriolis_product(bj: &BodyJacobians, xdot: &TaskVector, y: &TaskVector) -> TaskVector {
    (coriolis_vector(bj, &(xdot + y)) - coriolis_vector(bj, &(xdot - y))) * 0.25
}

/// `N(X) = ∂V/∂X − J_pᵀ [f_e; n_e]` (eq 23–24 with SPEC §4's sign):
/// gravity `−Σ m J_vᵀ g` minus the external wrench mapped to task space.
#[must_use]
pub fn generalized_gravity(bj: &BodyJacobians, wrench: &Wrench) -> TaskVector {
    let mut n = TaskVector::zeros();
    for body in &bj.bodies {
        n -= body.jacobian.linear.transpose() * bj.gravity * body.mass;
    }
    n - bj.platform.linear.transpose() * wrench.force
        - bj.platform.angular.transpose() * wrench.moment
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

/// Inverse dynamics in task space (eq 23): `F_X = M Ẍ + C Ẋ + N`.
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
    Ok(mass_matrix(bj) * xddot + coriolis_vector(bj, xdot) + generalized_gravity(bj, wrench))
}

/// Forward dynamics: `Ẍ = M⁻¹ (J_0ᵀ τ − C Ẋ − N)` (eq 23, 25) by Cholesky.
///
/// # Errors
/// [`DynamicsError::NotFinite`] for a non-finite input;
/// [`DynamicsError::MassMatrixNotPositiveDefinite`] if Cholesky fails.
pub fn forward_dynamics(
    bj: &BodyJacobians,
    xdot: &TaskVector,
    tau: &JointVector,
    wrench: &Wrench,
) -> Result<TaskVector, DynamicsError> {
    if !finite(xdot.as_slice()) || !finite(tau.as_slice()) || !wrench.is_finite() {
        return Err(DynamicsError::NotFinite);
    }
    let rhs = bj.inverse_jacobian.transpose() * tau
        - coriolis_vector(bj, xdot)
        - generalized_gravity(bj, wrench);
    let chol =
        Cholesky::new(mass_matrix(bj)).ok_or(DynamicsError::MassMatrixNotPositiveDefinite)?;
    Ok(chol.solve(&rhs))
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
