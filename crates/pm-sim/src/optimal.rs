//! Optimal force distribution and force capability with clarabel (an
//! interior-point conic solver). Off the real-time path: these allocate.
//!
//! ## Optimal distribution (a QP)
//! `min ½ τᵀ W τ + ½ μ |τ − τ_prev|²` subject to `J_0ᵀ τ = F_X` and
//! `τ_min ≤ τ ≤ τ_max`. With `W = I`, `μ = 0` this is pm-core's closed-form
//! bounded distribution (the minimum-norm τ inside the bounds), which the
//! tests check to 1e-6.
//!
//! ## Force capability (an LP)
//! The largest external wrench `λ w` (λ ≥ 0, `w = [f; n]` at A, base frame)
//! that the actuators hold statically within their limits at a pose:
//! `max λ` subject to `J_0ᵀ τ = ∂V/∂X − λ J_pᵀ w` (SPEC §4's N with the
//! load) and `τ_min ≤ τ ≤ τ_max`. With limb 4 removed (its force fixed at
//! zero: a passive SPR chain transmits no axial force) the same LP tells
//! what the redundant limb buys.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::Matrix4;
use pm_core::control::hybrid::ForceDistributor;
use pm_core::distribution::ForceBounds;
use pm_core::dynamics::{Wrench, body_jacobians, generalized_gravity};
use pm_core::inverse_kinematics::LimbGeometry;
use pm_core::jacobian::InverseJacobian;
use pm_core::{JointVector, Params, Real, TaskVector};

/// Why an optimisation gave no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptimalError {
    /// No τ satisfies the constraints (the limits cannot hold the load).
    #[error("infeasible: no actuator forces within the limits balance the task force")]
    Infeasible,
    /// The capability is unbounded (a direction the mechanism does not feel).
    #[error("unbounded: the mechanism holds any load in this direction")]
    Unbounded,
    /// An input is not finite, or `W` is not symmetric positive semidefinite.
    #[error("invalid input: {0}")]
    InvalidInput(&'static str),
    /// The solver stopped without a usable answer.
    #[error("solver stopped: {0}")]
    Solver(String),
}

/// Settings of [`optimal_distribution`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpWeights {
    /// Weight matrix `W` (symmetric positive semidefinite; `I` = minimum norm).
    pub weight: Matrix4<Real>,
    /// Smoothness weight μ towards `previous` (0 = none).
    pub smoothness: Real,
    /// The previous cycle's forces `τ_prev` (N).
    pub previous: JointVector,
}

impl QpWeights {
    /// `W = I`, no smoothness: the minimum-norm distribution inside bounds.
    #[must_use]
    pub fn minimum_norm() -> Self {
        Self {
            weight: Matrix4::identity(),
            smoothness: 0.0,
            previous: JointVector::zeros(),
        }
    }
}

fn finite(values: impl IntoIterator<Item = Real>) -> bool {
    values.into_iter().all(Real::is_finite)
}

/// Rows `[τ ≤ max; −τ ≤ −min]` in clarabel's `A x + s = b, s ≥ 0` form for
/// the first four variables of an `n`-variable problem.
fn bound_rows(n: usize, bounds: &ForceBounds) -> (Vec<Vec<Real>>, Vec<Real>) {
    let mut rows = Vec::with_capacity(8);
    let mut b = Vec::with_capacity(8);
    for i in 0..4 {
        let mut r = vec![0.0; n];
        r[i] = 1.0;
        rows.push(r);
        b.push(bounds.max[i]);
    }
    for i in 0..4 {
        let mut r = vec![0.0; n];
        r[i] = -1.0;
        rows.push(r);
        b.push(-bounds.min[i]);
    }
    (rows, b)
}

fn dense(rows: &[Vec<Real>], n: usize) -> CscMatrix<Real> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for c in 0..n {
        for (r, row) in rows.iter().enumerate() {
            if row[c] != 0.0 {
                rowval.push(r);
                nzval.push(row[c]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows.len(), n, colptr, rowval, nzval)
}

fn solve(
    p: &CscMatrix<Real>,
    q: &[Real],
    a: &CscMatrix<Real>,
    b: &[Real],
    cones: &[SupportedConeT<Real>],
) -> Result<Vec<Real>, OptimalError> {
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .map_err(|e| OptimalError::Solver(e.to_string()))?;
    let mut solver = DefaultSolver::new(p, q, a, b, cones, settings)
        .map_err(|e| OptimalError::Solver(e.to_string()))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(solver.solution.x.clone()),
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Err(OptimalError::Infeasible)
        }
        SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
            Err(OptimalError::Unbounded)
        }
        other => Err(OptimalError::Solver(format!("{other:?}"))),
    }
}

/// The optimal τ (module docs, QP) for the task force `task_force`.
///
/// # Errors
/// [`OptimalError::Infeasible`] when the bounds cannot be met (exactly when
/// pm-core's `bounded` reports `Infeasible`), [`OptimalError::InvalidInput`]
/// for non-finite data or an asymmetric or indefinite `W`.
pub fn optimal_distribution(
    j0: &InverseJacobian,
    task_force: &TaskVector,
    bounds: &ForceBounds,
    weights: &QpWeights,
) -> Result<JointVector, OptimalError> {
    if !finite(
        j0.iter()
            .chain(task_force.iter())
            .chain(bounds.min.iter())
            .chain(bounds.max.iter())
            .copied(),
    ) {
        return Err(OptimalError::InvalidInput(
            "non-finite J_0, force or bounds",
        ));
    }
    let w = weights.weight;
    if !finite(w.iter().copied()) || (w - w.transpose()).amax() > 1e-12 * w.amax().max(1.0) {
        return Err(OptimalError::InvalidInput("W must be finite and symmetric"));
    }
    if w.symmetric_eigenvalues().min() < -1e-12 * w.amax().max(1.0) {
        return Err(OptimalError::InvalidInput(
            "W must be positive semidefinite",
        ));
    }
    let mu = weights.smoothness;
    if !(mu.is_finite() && mu >= 0.0 && finite(weights.previous.iter().copied())) {
        return Err(OptimalError::InvalidInput(
            "smoothness must be finite and >= 0",
        ));
    }
    let hessian = w + Matrix4::identity() * mu;
    // clarabel reads the upper triangle of P.
    let upper: Vec<Vec<Real>> = (0..4)
        .map(|r| {
            (0..4)
                .map(|c| if c >= r { hessian[(r, c)] } else { 0.0 })
                .collect()
        })
        .collect();
    let p = dense(&upper, 4);
    let q: Vec<Real> = (weights.previous * -mu).iter().copied().collect();
    let mut rows: Vec<Vec<Real>> = (0..3)
        .map(|k| (0..4).map(|i| j0[(i, k)]).collect())
        .collect();
    let mut b: Vec<Real> = task_force.iter().copied().collect();
    let (bound_a, bound_b) = bound_rows(4, bounds);
    rows.extend(bound_a);
    b.extend(bound_b);
    let a = dense(&rows, 4);
    let cones = [
        SupportedConeT::ZeroConeT(3),
        SupportedConeT::NonnegativeConeT(8),
    ];
    let x = solve(&p, &q, &a, &b, &cones)?;
    Ok(JointVector::new(x[0], x[1], x[2], x[3]))
}

/// A force-capability answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capability {
    /// Largest multiple λ of the wrench direction that can be held.
    pub scale: Real,
    /// The actuator forces that hold it (N).
    pub forces: JointVector,
}

/// Largest `λ ≥ 0` such that the external wrench `λ · direction` (at A,
/// base frame) is held statically at the pose `limbs` within `bounds`, with
/// gravity (module docs, LP). `without_limb4` fixes τ_4 = 0.
///
/// # Errors
/// [`OptimalError::Infeasible`] if even λ = 0 (gravity alone) cannot be
/// held; [`OptimalError::Unbounded`] if the direction loads no actuator;
/// [`OptimalError::InvalidInput`] for non-finite input.
pub fn force_capability(
    params: &Params,
    limbs: &LimbGeometry,
    direction: &Wrench,
    bounds: &ForceBounds,
    without_limb4: bool,
) -> Result<Capability, OptimalError> {
    if !finite(
        direction
            .force
            .iter()
            .chain(direction.moment.iter())
            .copied(),
    ) {
        return Err(OptimalError::InvalidInput("non-finite direction"));
    }
    let bj = body_jacobians(params, limbs, pm_core::dynamics::Model::Exact);
    let gravity = generalized_gravity(&bj, &Wrench::zero());
    // J_pᵀ w: the task-space load per unit λ (N with the load is gravity − λ·this).
    let load = bj.platform.linear.transpose() * direction.force
        + bj.platform.angular.transpose() * direction.moment;
    let j0 = bj.inverse_jacobian;
    let mut bounds = *bounds;
    if without_limb4 {
        bounds.min[3] = 0.0;
        bounds.max[3] = 0.0;
    }
    // Variables [τ1..τ4, λ]; J_0ᵀ τ + λ J_pᵀ w = ∂V/∂X.
    let n = 5;
    let mut rows: Vec<Vec<Real>> = (0..3)
        .map(|k| {
            let mut r: Vec<Real> = (0..4).map(|i| j0[(i, k)]).collect();
            r.push(load[k]);
            r
        })
        .collect();
    let mut b: Vec<Real> = gravity.iter().copied().collect();
    let (bound_a, bound_b) = bound_rows(n, &bounds);
    rows.extend(bound_a);
    b.extend(bound_b);
    let mut lambda_row = vec![0.0; n];
    lambda_row[4] = -1.0;
    rows.push(lambda_row);
    b.push(0.0);
    let a = dense(&rows, n);
    let p = CscMatrix::zeros((n, n));
    let q = [0.0, 0.0, 0.0, 0.0, -1.0];
    let cones = [
        SupportedConeT::ZeroConeT(3),
        SupportedConeT::NonnegativeConeT(9),
    ];
    let x = solve(&p, &q, &a, &b, &cones)?;
    Ok(Capability {
        scale: x[4],
        forces: JointVector::new(x[0], x[1], x[2], x[3]),
    })
}

/// The QP as the controller's source of `τ_d` (through
/// `HybridController::step_with`), remembering the previous cycle's `τ_d`
/// for the smoothness term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpDistributor {
    /// Per-limb limits.
    pub bounds: ForceBounds,
    /// `W`, μ, and (updated every cycle) `τ_prev`.
    pub weights: QpWeights,
}

impl ForceDistributor for QpDistributor {
    fn distribute(
        &mut self,
        j0: &InverseJacobian,
        task_force: &TaskVector,
        minimum: &JointVector,
    ) -> Option<JointVector> {
        if self.weights.smoothness > 0.0 && self.weights.previous == JointVector::zeros() {
            self.weights.previous = *minimum;
        }
        let tau = optimal_distribution(j0, task_force, &self.bounds, &self.weights).ok()?;
        self.weights.previous = tau;
        Some(tau)
    }
}
