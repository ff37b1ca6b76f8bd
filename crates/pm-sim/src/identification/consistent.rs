//! Physically consistent identification (issue 20): the weighted
//! least-squares estimate of the structured parameters θ constrained so
//! that every body is physical, a semidefinite program.
//!
//! ## Physical consistency
//! A body's standard parameters about a point O (mass m, first moment
//! `h = m c`, inertia `I_O`) are those of a mass distribution exactly when
//! its *pseudo-inertia* `J = [[Σ, h], [hᵀ, m]]`, `Σ = ½ tr(I_O) 1 − I_O`
//! (the second moment `∫ p pᵀ dm`), is positive semidefinite (Wensing, Kim
//! & Slotine 2017, "Linear matrix inequalities for physically consistent
//! inertial parameter identification", IEEE RA-L 3(1)). J is linear in the
//! parameters, so `J ⪰ 0` is a linear matrix inequality. It implies
//! `m ≥ 0` and, for `m > 0`, the triangle inequalities of the principal
//! moments about the centre of mass, which is stronger than the inertia
//! being positive semidefinite (the nearest-PSD projection of
//! [`super::params_from_structured`] only asks for the latter).
//!
//! ## The program
//! Variables `x = (θ, m_1)`: the 34 structured parameters and the lower
//! sublimb's mass, which never enters the dynamics (its reference point
//! `B_i` is fixed) but is the `m` entry of its pseudo-inertia; it is a free
//! variable, so the lower sublimb's inequality says "some mass makes it
//! physical", and the regularisation below keeps it at the nominal mass
//! unless a constraint needs another one (the params file then holds that
//! mass). Minimise
//! `‖R (B θ − β̂)‖² / σ̂² + λ ‖Nᵀ S⁻¹ (x − x_0)‖²` subject to
//! * `J_platform(m, 0, I_A) ⪰ ½ δ diag(1, 1, 1, 0)`, so that the platform's
//!   inertia (`tr(Σ) 1 − Σ`) has eigenvalues ≥ δ =
//!   [`super::PLATFORM_INERTIA_FLOOR`] (a `Params` needs it definite), `J_lower(m_1, (0, 0, m_1 e_1), I_B) ⪰ 0`,
//!   `J_upper(m_2, (0, 0, −m_2 e_2), I_A) ⪰ 0` (4 × 4 each; the bodies'
//!   first moments as [`super::structured_parameters`] writes them);
//! * viscous and Coulomb friction ≥ 0 per limb;
//! * the model's own bounds (`pm_core::Params::new`): each centre of mass on
//!   its limb, `0 ≤ e ≤ stroke_min`, i.e. `0 ≤ m_1 e_1 ≤ stroke_min m_1`
//!   and `0 ≤ m_2 e_2 ≤ stroke_min m_2` (linear).
//!
//! The data term is the unconstrained estimate's own: β = B θ the base
//! parameters ([`super::BaseParameters::base_values`]), β̂ the weighted
//! least-squares estimate and R its triangular factor
//! ([`super::Estimate::weighted_r`]), so `‖W_w β − b_w‖² = ‖R (β − β̂)‖² +
//! const`: the objective is the weighted residual's increase in units of
//! its white variance σ̂² (a Δχ²). The data fix only B θ; the null space of
//! B (and m_1) is fixed by the constraints and the regularisation toward
//! the nominal `x_0`: S the nominal magnitudes (relative deviations), N an
//! orthonormal basis of the null space of `B S`, and λ = 10⁻⁴ times the
//! smallest nonzero squared singular value of `R B S / σ̂`, so that moving
//! an unidentifiable direction costs far less than moving the weakest
//! identified one. The regulariser acts on the null space only, so the
//! unconstrained minimiser x̂ has exactly `B x̂ = β̂`; when x̂ is physical
//! it is the answer, bit for bit the least-squares base parameters.
//!
//! ## Solver
//! A primal log-barrier interior-point method (Boyd & Vandenberghe,
//! *Convex Optimization*, 2004, §11.3 and §11.6 for the generalised
//! inequalities): minimise `t f(x) − Σ_b log det J_b(x) − Σ_k log g_k(x)`
//! by damped Newton steps from a strictly feasible start (the nominal
//! model), `t ← 10 t` until the duality-gap bound `ν / t` (ν = 4 per
//! pseudo-inertia + 1 per linear inequality) is below 10⁻⁶ `max(1, f)` (f in Δχ²: far below one σ; the pseudo-inertias'
//! smallest eigenvalues, computed by cancellation near the boundary, limit a
//! primal barrier method to about that).
//! Every iterate is strictly feasible, so the answer's pseudo-inertias are
//! positive definite and the projection in
//! [`super::params_from_structured`] leaves its inertias unchanged.
//! clarabel (already used by [`crate::optimal`]) has a PSD cone only behind
//! its `sdp` feature, which links a system BLAS and LAPACK into pm-sim and
//! the Python wheel; this problem is 35 variables and three 4 × 4 blocks,
//! for which a dense Newton method in nalgebra is small and exact.

use super::{
    Identification, IdentificationError, LimbFrictions, PLATFORM_INERTIA_FLOOR, STRUCTURED,
    structured_parameters,
};
use nalgebra::{DMatrix, DVector, Matrix4};
use pm_core::regressor::FRICTION_PARAMS;
use pm_core::{LIMBS, Mat3, Params, Real, Vec3};

/// Decision variables: θ and the lower sublimb's mass (module docs).
const VARIABLES: usize = STRUCTURED + 1;
/// Index of the lower sublimb's mass in the variables.
const LOWER_MASS: usize = STRUCTURED;
/// Regularisation weight relative to the weakest identified direction.
const REGULARISATION: Real = 1e-4;
/// Relative duality-gap bound at which the barrier method stops.
const GAP_TOLERANCE: Real = 1e-6;
/// Factor by which the barrier weight t grows between centerings.
const BARRIER_GROWTH: Real = 10.0;
/// Newton steps allowed in all.
const MAX_NEWTON_STEPS: usize = 2000;
/// Newton steps allowed per centering.
const CENTERING_STEPS: usize = 50;
/// Newton decrement δ (`δ² = −∇ᵀ Δ`) at which a centering stops.
const NEWTON_TOLERANCE: Real = 1e-6;

/// How the consistent estimate departs from the unconstrained one.
#[derive(Debug, Clone, PartialEq)]
pub struct Consistency {
    /// The unconstrained weighted least-squares base parameters β̂.
    pub unconstrained: Vec<Real>,
    /// The lower sublimb's mass that makes it physical (kg; the nominal
    /// unless a constraint needed another).
    pub lower_mass: Real,
    /// Increase of the weighted residual over the unconstrained fit, in
    /// units of its white variance (Δχ²; 0 when no constraint is active).
    pub data_cost: Real,
    /// Whether the unconstrained minimiser was already physical (then the
    /// estimate is exactly the least-squares one).
    pub unconstrained_physical: bool,
    /// Newton steps of the barrier method (0 when unconstrained-physical).
    pub newton_steps: usize,
}

/// The pseudo-inertia `J = [[½ tr(I_O) 1 − I_O, h], [hᵀ, m]]` (4 × 4,
/// kg·m², kg·m, kg) of a body with mass `mass`, first moment `h = m c` and
/// inertia `inertia` about its reference point, all in one frame (module
/// docs; Wensing, Kim & Slotine 2017, eq. 8). Positive semidefinite exactly
/// when the parameters are those of a mass distribution.
#[must_use]
pub fn pseudo_inertia(mass: Real, first_moment: &Vec3, inertia: &Mat3) -> Matrix4<Real> {
    let sigma = Mat3::identity() * (0.5 * inertia.trace()) - inertia;
    let mut j = Matrix4::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&sigma);
    j.fixed_view_mut::<3, 1>(0, 3).copy_from(first_moment);
    j.fixed_view_mut::<1, 3>(3, 0)
        .copy_from(&first_moment.transpose());
    j[(3, 3)] = mass;
    j
}

/// The three bodies' pseudo-inertias (platform about A, lower sublimb about
/// `B_i`, upper sublimb about `A_i`, limb frame) of a structured θ and a
/// lower sublimb's mass.
///
/// # Errors
/// [`IdentificationError::Option`] if `theta` is not [`STRUCTURED`] long.
pub fn body_pseudo_inertias(
    theta: &[Real],
    lower_mass: Real,
) -> Result<[Matrix4<Real>; 3], IdentificationError> {
    if theta.len() != STRUCTURED {
        return Err(IdentificationError::Option("theta length"));
    }
    Ok(pseudo_inertias(theta, lower_mass))
}

/// [`body_pseudo_inertias`] of a θ of the right length.
fn pseudo_inertias(theta: &[Real], lower_mass: Real) -> [Matrix4<Real>; 3] {
    let sym = |p: &[Real]| Mat3::new(p[0], p[1], p[2], p[1], p[3], p[4], p[2], p[4], p[5]);
    let axial = |h: Real| Vec3::new(0.0, 0.0, h);
    [
        pseudo_inertia(theta[0], &Vec3::zeros(), &sym(&theta[1..7])),
        pseudo_inertia(lower_mass, &axial(theta[7]), &sym(&theta[8..14])),
        pseudo_inertia(theta[14], &axial(theta[15]), &sym(&theta[16..22])),
    ]
}

/// Relative tolerance of [`is_physical`]: each pseudo-inertia's smallest
/// eigenvalue may be this much of its largest below zero (rounding).
pub const PHYSICAL_TOLERANCE: Real = 1e-9;

/// Whether a structured θ with a lower sublimb's mass describes physical
/// bodies: each of the three pseudo-inertias ([`body_pseudo_inertias`])
/// positive semidefinite to [`PHYSICAL_TOLERANCE`] (its eigenvalues), and
/// every limb's viscous and Coulomb friction ≥ 0.
///
/// # Errors
/// [`IdentificationError::Option`] if `theta` is not [`STRUCTURED`] long.
pub fn is_physical(theta: &[Real], lower_mass: Real) -> Result<bool, IdentificationError> {
    let bodies = body_pseudo_inertias(theta, lower_mass)?.iter().all(|j| {
        let e = j.symmetric_eigenvalues();
        e.min() >= -PHYSICAL_TOLERANCE * e.amax()
    });
    let friction = (0..LIMBS).all(|i| {
        let c = 22 + i * FRICTION_PARAMS;
        theta[c] >= 0.0 && theta[c + 1] >= 0.0
    });
    Ok(bodies && friction)
}

/// The three estimates of one identification side by side (issue 20's
/// comparison): base parameters of the least squares, of the model that
/// [`super::params_from_structured`] makes of it (the params file of a
/// plain `pm-sim identify`: inertias projected to the nearest PSD ones)
/// and of the consistent estimate ([`consistent`]), and whether each is
/// physical ([`is_physical`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Least-squares base parameters β̂ (r).
    pub least_squares: Vec<Real>,
    /// Base parameters of the projected model (r); `None` when the
    /// projection gives no valid model (e.g. a centre of mass off its limb:
    /// the projection mends only the inertias).
    pub projected: Option<Vec<Real>>,
    /// Consistent base parameters (r).
    pub consistent: Vec<Real>,
    /// Whether the least-squares θ (nominal lower mass) is physical.
    pub least_squares_physical: bool,
    /// Whether the projected model is physical (false without one).
    pub projected_physical: bool,
    /// Whether the consistent θ (its lower mass) is physical.
    pub consistent_physical: bool,
}

/// [`Comparison`] of a least-squares identification on `nominal`.
///
/// # Errors
/// [`IdentificationError::Consistent`] as [`consistent`];
/// [`IdentificationError::Option`] for a θ of the wrong length.
pub fn compare(id: &Identification, nominal: &Params) -> Result<Comparison, IdentificationError> {
    let projected = match super::params_from_structured(&id.theta, nominal) {
        Ok((model, friction)) => {
            let theta = structured_parameters(&model, &friction);
            let physical = is_physical(&theta, model.values().lower_mass)?;
            Some((id.base.base_values(&theta), physical))
        }
        Err(IdentificationError::Model(_)) => None,
        Err(e) => return Err(e),
    };
    let c = consistent(id, nominal)?;
    let lower_mass = c
        .consistency
        .as_ref()
        .map_or(nominal.values().lower_mass, |k| k.lower_mass);
    Ok(Comparison {
        least_squares: id.estimate.values.clone(),
        projected_physical: projected.as_ref().is_some_and(|p| p.1),
        projected: projected.map(|p| p.0),
        consistent: c.estimate.values.clone(),
        least_squares_physical: is_physical(&id.theta, nominal.values().lower_mass)?,
        consistent_physical: is_physical(&c.theta, lower_mass)?,
    })
}

/// The consistent counterpart of an identification (module docs): θ and
/// the base values ([`super::Estimate::values`]) of the semidefinite
/// program's solution, the standard deviations those of the unconstrained
/// estimate, and [`Identification::consistency`] set.
///
/// # Errors
/// [`IdentificationError::Consistent`] if the nominal model is not strictly
/// physical (no interior start) or the barrier method does not converge.
pub fn consistent(
    id: &Identification,
    nominal: &Params,
) -> Result<Identification, IdentificationError> {
    let fail = |what: String| IdentificationError::Consistent(what);
    let base = &id.base;
    let r = base.rank;
    let est = &id.estimate;
    if est.weighted_r.nrows() != r || est.weighted_r.ncols() != r || est.values.len() != r {
        return Err(fail("estimate and base parameters differ in size".into()));
    }
    let stroke_min = nominal.values().stroke_min;
    let mut x0 = structured_parameters(nominal, &LimbFrictions::default());
    x0.push(nominal.values().lower_mass);
    // B (r × VARIABLES): β = B x; m_1 enters no base parameter.
    let b_map = DMatrix::<Real>::from_fn(r, VARIABLES, |i, j| {
        if j == base.independent[i] {
            1.0
        } else {
            base.dependent
                .iter()
                .position(|&d| d == j)
                .map_or(0.0, |c| base.combination[(i, c)])
        }
    });
    let s = scales(&x0);
    // R / σ̂ (r × r): the data term in units of the white variance.
    let sigma = est.residual_sigma.max(Real::MIN_POSITIVE);
    let rw = DMatrix::<Real>::from_fn(r, r, |i, j| est.weighted_r[(i, j)] / sigma);
    let bs = &b_map * DMatrix::from_diagonal(&DVector::from_column_slice(&s));
    let svd = bs.clone().svd(true, true);
    let v_t = svd
        .v_t
        .as_ref()
        .ok_or_else(|| fail("SVD of the base map".into()))?;
    let smax = svd.singular_values.max();
    let order: Vec<usize> = {
        let mut o: Vec<usize> = (0..svd.singular_values.len()).collect();
        o.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
        o
    };
    let row_rank = order
        .iter()
        .filter(|&&k| svd.singular_values[k] > 1e-10 * smax)
        .count();
    if row_rank != r {
        return Err(fail(format!("base map of rank {row_rank}, not {r}")));
    }
    // Null space of B S: the orthogonal complement of its row space.
    let row_space = DMatrix::<Real>::from_fn(VARIABLES, r, |i, k| v_t[(order[k], i)]);
    let null = null_space(&row_space);
    let data = &rw * &bs;
    let weakest = data
        .clone()
        .singular_values()
        .iter()
        .copied()
        .fold(Real::INFINITY, Real::min);
    let lambda = REGULARISATION * weakest * weakest;
    // Objective rows A (z = S⁻¹ (x − x̂)): f = ‖A z‖².
    let n_null = null.ncols();
    let a = DMatrix::<Real>::from_fn(r + n_null, VARIABLES, |i, j| {
        if i < r {
            data[(i, j)]
        } else {
            lambda.sqrt() * null[(j, i - r)]
        }
    });
    // x̂ = x_0 + S (B S)⁺ (β̂ − B x_0): B x̂ = β̂, null part nominal.
    let beta_hat = DVector::from_column_slice(&est.values);
    let x0v = DVector::from_column_slice(&x0);
    let correction = bs
        .clone()
        .pseudo_inverse(1e-12 * smax)
        .map_err(|e| fail(e.into()))?
        * (&beta_hat - &b_map * &x0v);
    let x_hat = &x0v + DVector::from_fn(VARIABLES, |i, _| s[i] * correction[i]);
    let problem = Problem::new(a, &x_hat, &s, stroke_min);
    let z_hat = DVector::zeros(VARIABLES);
    let (z, newton_steps, unconstrained_physical) = if problem.feasible(&z_hat) {
        (z_hat, 0, true)
    } else {
        let start = start_point(&x0, x_hat.as_slice());
        let z0 = DVector::from_fn(VARIABLES, |i, _| (start[i] - x_hat[i]) / s[i]);
        if !problem.feasible(&z0) {
            return Err(fail(
                "the nominal model is not strictly physical (no interior start)".into(),
            ));
        }
        let (z, steps) = problem.solve(z0).map_err(fail)?;
        (z, steps, false)
    };
    let x = DVector::from_fn(VARIABLES, |i, _| x_hat[i] + s[i] * z[i]);
    let theta: Vec<Real> = x.as_slice()[..STRUCTURED].to_vec();
    let values = base.base_values(&theta);
    let data_cost = {
        let d = &rw * (DVector::from_column_slice(&values) - &beta_hat);
        d.norm_squared()
    };
    let mut out = id.clone();
    out.consistency = Some(Consistency {
        unconstrained: est.values.clone(),
        lower_mass: x[LOWER_MASS],
        data_cost,
        unconstrained_physical,
        newton_steps,
    });
    out.estimate.values = values;
    out.theta = theta;
    Ok(out)
}

/// Magnitudes S of the variables for the regularisation: each nominal
/// value's magnitude; for a zero nominal, its body's largest diagonal
/// inertia (products of inertia), 1 otherwise (friction, identified).
fn scales(x0: &[Real]) -> Vec<Real> {
    let largest = |p: &[Real]| p[0].abs().max(p[3].abs()).max(p[5].abs());
    let bodies = [
        (1..7, largest(&x0[1..7])),
        (8..14, largest(&x0[8..14])),
        (16..22, largest(&x0[16..22])),
    ];
    (0..VARIABLES)
        .map(|j| {
            if x0[j] != 0.0 {
                return x0[j].abs();
            }
            bodies
                .iter()
                .find(|(range, _)| range.contains(&j))
                .map_or(1.0, |(_, m)| if *m > 0.0 { *m } else { 1.0 })
        })
        .collect()
}

/// An orthonormal basis of the complement of the orthonormal columns
/// `basis` (n × r) in Rⁿ, by Gram–Schmidt on the unit vectors.
fn null_space(basis: &DMatrix<Real>) -> DMatrix<Real> {
    let n = basis.nrows();
    let mut cols: Vec<DVector<Real>> = (0..basis.ncols())
        .map(|k| basis.column(k).into_owned())
        .collect();
    let known = cols.len();
    for e in 0..n {
        let mut v = DVector::<Real>::zeros(n);
        v[e] = 1.0;
        for _ in 0..2 {
            for c in &cols {
                let p = c.dot(&v);
                v -= c * p;
            }
        }
        let norm = v.norm();
        if norm > 1e-6 {
            cols.push(v / norm);
        }
    }
    DMatrix::from_columns(&cols[known..])
}

/// A strictly feasible start: the nominal bodies and lower mass, the
/// friction of the unconstrained estimate where positive (else a small
/// positive value), the offsets as estimated.
fn start_point(x0: &[Real], x_hat: &[Real]) -> Vec<Real> {
    let mut start = x0.to_vec();
    for i in 0..LIMBS {
        let c = 22 + i * FRICTION_PARAMS;
        for k in [c, c + 1] {
            start[k] = if x_hat[k] > 0.0 {
                x_hat[k]
            } else {
                1e-6 * x_hat[k].abs().max(1.0)
            };
        }
        start[c + 2] = x_hat[c + 2];
    }
    start
}

/// The barrier problem in `z = S⁻¹ (x − x̂)`: minimise `‖A z‖²` subject to
/// `F_b0 + Σ_j z_j F_bj ≻ 0` (the three pseudo-inertias) and `c_k · z + d_k
/// > 0` (the linear inequalities).
struct Problem {
    /// Objective rows.
    a: DMatrix<Real>,
    /// `F_b0` and `F_bj` per block.
    blocks: Vec<(Matrix4<Real>, Vec<Matrix4<Real>>)>,
    /// `(c_k, d_k)` per linear inequality.
    linear: Vec<(DVector<Real>, Real)>,
}

impl Problem {
    /// The program of the module docs around x̂ with magnitudes `s`.
    fn new(a: DMatrix<Real>, x_hat: &DVector<Real>, s: &[Real], stroke_min: Real) -> Self {
        let at = |x: &[Real]| pseudo_inertias(&x[..STRUCTURED], x[LOWER_MASS]);
        let base = at(x_hat.as_slice());
        let units: Vec<[Matrix4<Real>; 3]> = (0..VARIABLES)
            .map(|j| {
                let mut e = vec![0.0; VARIABLES];
                e[j] = s[j];
                at(&e)
            })
            .collect();
        let floor = Matrix4::from_diagonal(&nalgebra::Vector4::new(1.0, 1.0, 1.0, 0.0))
            * (0.5 * PLATFORM_INERTIA_FLOOR);
        let blocks = (0..3)
            .map(|b| {
                let f0 = if b == 0 { base[b] - floor } else { base[b] };
                (f0, units.iter().map(|u| u[b]).collect())
            })
            .collect();
        // Rows of x ≥ 0 form, then mapped to z.
        let mut rows: Vec<Vec<(usize, Real)>> = Vec::new();
        for i in 0..LIMBS {
            let c = 22 + i * FRICTION_PARAMS;
            rows.push(vec![(c, 1.0)]);
            rows.push(vec![(c + 1, 1.0)]);
        }
        rows.push(vec![(7, 1.0)]);
        rows.push(vec![(LOWER_MASS, stroke_min), (7, -1.0)]);
        rows.push(vec![(15, -1.0)]);
        rows.push(vec![(14, stroke_min), (15, 1.0)]);
        let linear = rows
            .iter()
            .map(|row| {
                let mut c = DVector::zeros(VARIABLES);
                let mut d = 0.0;
                for &(j, v) in row {
                    c[j] += v * s[j];
                    d += v * x_hat[j];
                }
                (c, d)
            })
            .collect();
        Self { a, blocks, linear }
    }

    /// Barrier parameter ν: 4 per block, 1 per linear inequality.
    fn nu(&self) -> Real {
        (4 * self.blocks.len() + self.linear.len()) as Real
    }

    /// The blocks at z.
    fn block_values(&self, z: &DVector<Real>) -> Vec<Matrix4<Real>> {
        self.blocks
            .iter()
            .map(|(f0, fj)| {
                fj.iter()
                    .zip(z.iter())
                    .fold(*f0, |acc, (f, &zj)| acc + f * zj)
            })
            .collect()
    }

    /// The barrier `−Σ log det − Σ log`, `None` outside the interior.
    fn barrier(&self, z: &DVector<Real>) -> Option<Real> {
        let mut phi = 0.0;
        for j in self.block_values(z) {
            let l = j.cholesky()?;
            phi -= 2.0 * l.l().diagonal().iter().map(|d| d.ln()).sum::<Real>();
        }
        for (c, d) in &self.linear {
            let g = c.dot(z) + d;
            if !(g > 0.0) {
                return None;
            }
            phi -= g.ln();
        }
        Some(phi)
    }

    /// Whether z is strictly feasible.
    fn feasible(&self, z: &DVector<Real>) -> bool {
        self.barrier(z).is_some()
    }

    /// `f(z) = ‖A z‖²`.
    fn objective(&self, z: &DVector<Real>) -> Real {
        (&self.a * z).norm_squared()
    }

    /// The barrier method from a strictly feasible `z` (module docs);
    /// returns the solution and the Newton steps taken.
    fn solve(&self, mut z: DVector<Real>) -> Result<(DVector<Real>, usize), String> {
        let n = z.len();
        let gram = self.a.transpose() * &self.a;
        let nu = self.nu();
        let mut t = nu / self.objective(&z).max(Real::MIN_POSITIVE);
        let mut steps = 0;
        loop {
            // Centering: damped Newton on t f + φ, which is self-concordant,
            // so the step 1/(1 + δ) (δ the Newton decrement) stays inside and
            // decreases it, and full steps converge quadratically once
            // δ < 1/4 (Boyd & Vandenberghe §9.6): no value comparisons,
            // which lose their precision when t f is large.
            for _ in 0..CENTERING_STEPS {
                let (grad, hess) = self.derivatives(&z, &gram, t);
                let d = DVector::from_fn(n, |i, _| hess[(i, i)].max(Real::MIN_POSITIVE).sqrt());
                let scaled = DMatrix::from_fn(n, n, |i, j| hess[(i, j)] / (d[i] * d[j]));
                // Near the boundary the barrier's Hessian is nearly rank
                // deficient in rounding: a ridge of 1e-12 and up relative to
                // its unit diagonal then keeps the factorisation.
                let chol = [0.0, 1e-12, 1e-10, 1e-8]
                    .iter()
                    .find_map(|&ridge| {
                        (&scaled + DMatrix::<Real>::identity(n, n) * ridge).cholesky()
                    })
                    .ok_or_else(|| "Newton system not positive definite".to_owned())?;
                let step = -chol.solve(&grad.component_div(&d)).component_div(&d);
                let decrement = (-grad.dot(&step)).max(0.0).sqrt();
                steps += 1;
                if steps > MAX_NEWTON_STEPS {
                    return Err(format!("no convergence in {MAX_NEWTON_STEPS} Newton steps"));
                }
                if decrement < NEWTON_TOLERANCE {
                    break;
                }
                let mut alpha = if decrement > 0.25 {
                    1.0 / (1.0 + decrement)
                } else {
                    1.0
                };
                let mut trial = &z + &step * alpha;
                let mut halvings = 0;
                while !self.feasible(&trial) {
                    // Only rounding can leave the Dikin ellipsoid.
                    halvings += 1;
                    if halvings > 60 {
                        return Err("Newton step leaves the interior".into());
                    }
                    alpha *= 0.5;
                    trial = &z + &step * alpha;
                }
                z = trial;
            }
            let f = self.objective(&z);
            if nu / t <= GAP_TOLERANCE * f.max(1.0) {
                return Ok((z, steps));
            }
            t *= BARRIER_GROWTH;
        }
    }

    /// Gradient and Hessian of `t f + φ` at z.
    fn derivatives(
        &self,
        z: &DVector<Real>,
        gram: &DMatrix<Real>,
        t: Real,
    ) -> (DVector<Real>, DMatrix<Real>) {
        let n = z.len();
        let mut grad = gram * z * (2.0 * t);
        let mut hess = gram * (2.0 * t);
        for ((_, fj), j) in self.blocks.iter().zip(self.block_values(z)) {
            // Interior points only reach here, so J is invertible.
            let inv = j.try_inverse().unwrap_or_else(Matrix4::zeros);
            let g: Vec<Matrix4<Real>> = fj.iter().map(|f| inv * f).collect();
            for p in 0..n {
                grad[p] -= g[p].trace();
                for q in p..n {
                    let v = (g[p] * g[q]).trace();
                    hess[(p, q)] += v;
                    if q != p {
                        hess[(q, p)] += v;
                    }
                }
            }
        }
        for (c, d) in &self.linear {
            let gk = c.dot(z) + d;
            grad -= c / gk;
            hess += c * c.transpose() / (gk * gk);
        }
        (grad, hess)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identification::{
        BaseParameters, estimate, random_motions, stack, structured_map, structured_names,
    };
    use faer::Mat;
    use pm_core::ParamValues;
    use pm_core::friction::LimbFriction;
    use pm_core::inverse_kinematics::inverse_kinematics;
    use pm_core::jacobian::inverse_jacobian;
    use pm_core::regressor::{body_parameters, regressor, standard_parameters};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::Distribution;

    /// Smallest eigenvalue of each body's pseudo-inertia of a model's
    /// values, relative to the largest, from its standard parameters
    /// (pm_core's parallel axes, independently of the solver).
    fn relative_min_eigenvalues(v: &ParamValues) -> Vec<Real> {
        let axial = |e: Real| Vec3::new(0.0, 0.0, e);
        [
            body_parameters(v.platform_mass, &Vec3::zeros(), &v.platform_inertia),
            body_parameters(v.lower_mass, &axial(v.lower_com), &v.lower_inertia),
            body_parameters(v.upper_mass, &axial(-v.upper_com), &v.upper_inertia),
        ]
        .iter()
        .map(|p| {
            let i = Mat3::new(p[4], p[5], p[6], p[5], p[7], p[8], p[6], p[8], p[9]);
            let j = pseudo_inertia(p[0], &Vec3::new(p[1], p[2], p[3]), &i);
            let e = j.symmetric_eigenvalues();
            e.min() / e.amax()
        })
        .collect()
    }

    #[test]
    fn pseudo_inertia_is_the_second_moment_of_point_masses() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut m, mut h, mut io) = (0.0, Vec3::zeros(), Mat3::zeros());
        let mut second = Matrix4::zeros();
        for _ in 0..7 {
            let mk: Real = rng.random_range(0.1..2.0);
            let p = Vec3::from_fn(|_, _| rng.random_range(-0.5..0.5));
            m += mk;
            h += p * mk;
            io += (Mat3::identity() * p.norm_squared() - p * p.transpose()) * mk;
            let q = nalgebra::Vector4::new(p.x, p.y, p.z, 1.0);
            second += q * q.transpose() * mk;
        }
        let j = pseudo_inertia(m, &h, &io);
        assert!((j - second).amax() < 1e-14, "{j} vs {second}");
        // A positive definite inertia that breaks the triangle inequality
        // (Izz > Ixx + Iyy) is not physical: J says so.
        let bad = pseudo_inertia(
            1.0,
            &Vec3::zeros(),
            &Mat3::from_diagonal(&Vec3::new(1.0, 1.0, 2.5)),
        );
        assert!(bad.symmetric_eigenvalues().min() < 0.0);
    }

    /// The barrier method on a problem with a closed-form answer: the
    /// symmetric 4 × 4 matrix nearest (Frobenius) to an indefinite one
    /// within the PSD cone is its eigenvalue clipping (Higham 1988).
    /// `f(X) − f* ≥ ‖X − X*‖²`, so the gap bound gives the tolerance.
    #[test]
    fn barrier_method_finds_the_nearest_psd_matrix() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let y = {
            let g = Matrix4::<Real>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            (g + g.transpose()) * 0.5
        };
        let eig = y.symmetric_eigen();
        assert!(eig.eigenvalues.min() < -0.1 && eig.eigenvalues.max() > 0.1);
        let clipped = eig.eigenvectors
            * Matrix4::from_diagonal(&eig.eigenvalues.map(|l| l.max(0.0)))
            * eig.eigenvectors.transpose();
        // z: the 10 upper-triangle entries of X − Y.
        let pairs: Vec<(usize, usize)> = (0..4).flat_map(|i| (i..4).map(move |j| (i, j))).collect();
        let basis: Vec<Matrix4<Real>> = pairs
            .iter()
            .map(|&(i, j)| {
                let mut e = Matrix4::zeros();
                e[(i, j)] = 1.0;
                e[(j, i)] = 1.0;
                e
            })
            .collect();
        let a = DMatrix::from_fn(10, 10, |r, c| {
            if r != c {
                0.0
            } else if pairs[c].0 == pairs[c].1 {
                1.0
            } else {
                Real::sqrt(2.0)
            }
        });
        let problem = Problem {
            a,
            blocks: vec![(y, basis)],
            linear: Vec::new(),
        };
        // Start at X = 2 I (strictly inside).
        let start = Matrix4::identity() * 2.0 - y;
        let z0 = DVector::from_fn(10, |k, _| start[pairs[k]]);
        let (z, steps) = problem.solve(z0).expect("solved");
        let x = pairs.iter().zip(z.iter()).fold(y, |acc, (&(i, j), &v)| {
            let mut d = Matrix4::zeros();
            d[(i, j)] = v;
            d[(j, i)] = v;
            acc + d
        });
        let f = problem.objective(&z);
        let err = (x - clipped).norm();
        eprintln!("nearest PSD: {steps} Newton steps, ‖X − X*‖ = {err:.2e}, f = {f:.4}");
        assert!(err <= 2.0 * (GAP_TOLERANCE * f.max(1.0)).sqrt(), "{err:e}");
        assert!(x.symmetric_eigenvalues().min() > 0.0);
    }

    fn friction_truth() -> LimbFrictions {
        [LimbFriction {
            viscous: 40.0,
            coulomb: 15.0,
            offset: 2.0,
        }; LIMBS]
    }

    /// Random motions, their forces from a plant's π plus Gaussian noise of
    /// `noise` N (task force), and the least-squares identification on the
    /// paper's nominal.
    fn identification(
        plant: &Params,
        motions: usize,
        noise: Real,
        seed: u64,
    ) -> (Identification, Mat<Real>, Mat<Real>) {
        let nominal = Params::paper();
        let map = structured_map();
        let base = BaseParameters::analyse(&nominal, Some(&map), structured_names(), 1e-3)
            .expect("analysis");
        let pi = standard_parameters(plant, &friction_truth());
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut samples = random_motions(motions, seed);
        for s in &mut samples {
            let limbs = inverse_kinematics(plant, &s.task).expect("pose");
            let y = regressor(
                &limbs,
                &s.rate,
                &s.acceleration,
                &plant.values().gravity,
                1e-3,
            )
            .expect("y");
            let f = y * pi
                + pm_core::TaskVector::from_fn(|_, _| {
                    let n: Real = rand_distr::StandardNormal.sample(&mut rng);
                    n * noise
                });
            s.forces =
                pm_core::distribution::minimum_norm(&inverse_jacobian(&limbs), &f).expect("forces");
        }
        let (w, b) = stack(&nominal, &samples, 1e-3, Some(&map)).expect("stack");
        let w1 = base.base_columns(&w);
        let est = estimate(&w1, &b).expect("estimate");
        let theta_nominal = structured_parameters(&nominal, &LimbFrictions::default());
        let theta = base.complete(&est.values, &theta_nominal);
        let id = Identification {
            base,
            estimate: est,
            theta,
            samples: motions,
            consistency: None,
        };
        (id, w1, b)
    }

    /// `‖W_w β − b_w‖²` with the estimate's per-coordinate weights, from
    /// the stacked rows (not from R).
    fn weighted_residual(
        w1: &Mat<Real>,
        b: &Mat<Real>,
        est: &crate::identification::Estimate,
        beta: &[Real],
    ) -> Real {
        let weight: Vec<Real> = est.residual_rms.iter().map(|r| 1.0 / r).collect();
        let fit = w1 * Mat::<Real>::from_fn(beta.len(), 1, |i, _| beta[i]);
        (0..b.nrows())
            .map(|i| ((b[(i, 0)] - fit[(i, 0)]) * weight[i % 3]).powi(2))
            .sum()
    }

    /// Closed form: noise-free data from a physical θ (+20 % payload,
    /// friction): the least-squares estimate is the truth, no constraint
    /// is active, and the consistent base parameters are the least-squares
    /// ones to 1e-9 relative and the truth's to 1e-6 (floor 1e-3 for the
    /// zero ones: products of inertia, offsets... here 2 N).
    #[test]
    fn physical_data_leave_the_least_squares_estimate_unchanged() {
        let plant = crate::scenario::payload_params(1.2).expect("payload");
        let (id, _, _) = identification(&plant, 300, 0.0, 4);
        let c = consistent(&id, &Params::paper()).expect("consistent");
        let info = c.consistency.as_ref().expect("consistency");
        let truth = id
            .base
            .base_values(&structured_parameters(&plant, &friction_truth()));
        for (j, (a, t)) in c.estimate.values.iter().zip(&truth).enumerate() {
            assert!(
                (a - t).abs() <= 1e-6 * t.abs().max(1e-3),
                "{}: {a} vs true {t}",
                id.base.describe(j)
            );
        }
        assert!(is_physical(&c.theta, info.lower_mass).expect("theta"));
        for (j, (a, b)) in c
            .estimate
            .values
            .iter()
            .zip(&id.estimate.values)
            .enumerate()
        {
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1e-3),
                "{}: {a} vs {b}",
                id.base.describe(j)
            );
        }
        assert!(info.unconstrained_physical && info.newton_steps == 0);
        assert!(
            relative_min_eigenvalues(c.model(&Params::paper()).expect("model").0.values())
                .iter()
                .all(|&e| e >= -1e-9)
        );
    }

    /// A short, noisy record whose least-squares bodies are not physical:
    /// the consistent answer is, its weighted residual is not below the
    /// least-squares one (a constrained optimum) but close, its Δχ² is
    /// the residual's increase (R's identity), and the params projection
    /// leaves its inertias as they are.
    #[test]
    fn unphysical_least_squares_is_made_physical_at_a_small_cost() {
        let plant = Params::paper();
        let mut found = None;
        for seed in 1..40 {
            let (id, w1, b) = identification(&plant, 40, 30.0, seed);
            let raw = relative_min_eigenvalues(&unprojected(
                &id.theta,
                Params::paper().values().lower_mass,
            ));
            if raw.iter().any(|&e| e < -1e-6) {
                found = Some((id, w1, b, raw));
                break;
            }
        }
        let (id, w1, b, raw) = found.expect("a seed with unphysical least squares");
        let c = consistent(&id, &Params::paper()).expect("consistent");
        let info = c.consistency.as_ref().expect("consistency");
        assert!(!info.unconstrained_physical);
        let (model, friction) = c.model(&Params::paper()).expect("model");
        let eig = relative_min_eigenvalues(model.values());
        eprintln!(
            "least squares min eig {raw:?}; consistent {eig:?}, Δχ² {:.4}, {} Newton steps",
            info.data_cost, info.newton_steps
        );
        assert!(eig.iter().all(|&e| e >= -1e-9), "{eig:?}");
        assert!(
            friction
                .iter()
                .all(|f| f.viscous >= 0.0 && f.coulomb >= 0.0)
        );
        let ls = weighted_residual(&w1, &b, &id.estimate, &id.estimate.values);
        let cons = weighted_residual(&w1, &b, &id.estimate, &c.estimate.values);
        let sigma2 = id.estimate.residual_sigma.powi(2);
        assert!(cons >= ls * (1.0 - 1e-12), "{cons} vs {ls}");
        // The truth is feasible, so the optimum's Δχ² is at most the truth's
        // (the regulariser is zero at the truth: it is the nominal's bodies).
        let truth = id
            .base
            .base_values(&structured_parameters(&plant, &friction_truth()));
        let at_truth = (weighted_residual(&w1, &b, &id.estimate, &truth) - ls) / sigma2;
        let increase = (cons - ls) / sigma2;
        eprintln!(
            "Δχ²: consistent {increase:.4} (reported {:.4}), truth {at_truth:.4}",
            info.data_cost
        );
        assert!(
            increase <= at_truth + 1e-6 * at_truth.max(1.0),
            "{increase} vs {at_truth}"
        );
        assert!(
            (increase - info.data_cost).abs() <= 1e-6 * ls / sigma2,
            "{increase} vs {}",
            info.data_cost
        );
        // Accuracy: the consistent estimate is (up to the regulariser) the
        // projection of β̂ onto the convex set of physical base parameters
        // in the data's metric ‖W_w ·‖, and the truth lies in that set, so
        // it is no farther from the truth than β̂ (projection onto a convex
        // set is non-expansive). Stated bar: at most 1 % farther.
        let distance = |beta: &[Real]| {
            let d: Vec<Real> = beta.iter().zip(&truth).map(|(a, t)| a - t).collect();
            weighted_residual(&w1, &Mat::zeros(b.nrows(), 1), &id.estimate, &d).sqrt()
        };
        let projected = compare(&id, &Params::paper())
            .expect("comparison")
            .projected
            .map(|p| distance(&p));
        let (d_ls, d_c) = (distance(&id.estimate.values), distance(&c.estimate.values));
        eprintln!(
            "distance to the truth ‖W_w (β − β_true)‖: least squares {d_ls:.4}, consistent {d_c:.4}, projected {projected:?} (None: no valid model)"
        );
        assert!(d_c <= 1.01 * d_ls, "{d_c} vs {d_ls}");
        // params_from_structured's projection is a no-op on the answer.
        let direct = unprojected(&c.theta, info.lower_mass);
        for (a, b) in [
            (model.values().platform_inertia, direct.platform_inertia),
            (model.values().lower_inertia, direct.lower_inertia),
            (model.values().upper_inertia, direct.upper_inertia),
        ] {
            assert!((a - b).amax() <= 1e-12 * b.amax(), "{a} vs {b}");
        }
    }

    /// The model values a θ describes without any projection (centre-of-mass
    /// inertias by the parallel-axis theorem), unvalidated.
    fn unprojected(theta: &[Real], lower_mass: Real) -> ParamValues {
        let sym = |p: &[Real]| Mat3::new(p[0], p[1], p[2], p[1], p[3], p[4], p[2], p[4], p[5]);
        let axial = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, 0.0));
        let mut v = *Params::paper().values();
        v.platform_mass = theta[0];
        v.platform_inertia = sym(&theta[1..7]);
        v.lower_mass = lower_mass;
        v.lower_com = theta[7] / lower_mass;
        v.lower_inertia = sym(&theta[8..14]) - axial * (theta[7] * theta[7] / lower_mass);
        v.upper_mass = theta[14];
        v.upper_com = -theta[15] / theta[14];
        v.upper_inertia = sym(&theta[16..22]) - axial * (theta[15] * theta[15] / theta[14]);
        v
    }
}
