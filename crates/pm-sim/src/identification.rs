//! Dynamic identification (issue 10) with faer: base parameters by a
//! column-pivoted QR of the model's stacked regressor, and their weighted
//! least-squares estimate, with standard deviations, from a recording.
//!
//! ## Two parameterisations
//! * **standard**: pm-core's π ([`pm_core::regressor`], 102 entries: nine
//!   bodies × 10, four limbs × 3 friction/offset);
//! * **structured** ([`STRUCTURED`] = 30 entries): what a
//!   [`pm_core::ParamValues`] can hold — the platform's mass and inertia about
//!   A (its centre of mass at A), one lower sublimb (`m_1 e_1` and its inertia
//!   about `B_i`) and one upper sublimb (`m_2`, `m_2 e_2`, inertia about `A_i`)
//!   shared by all four limbs, and viscous, Coulomb and offset per limb.
//!   `π = S θ` with a constant S ([`structured_map`]), so the structured
//!   regressor is `Y S`.
//!
//! ## Base parameters
//! Chosen from the model alone, never from a recording (the numerical
//! method of Gautier, *J. Robotic Systems* 8(4), 1991): the regressor is
//! stacked at 400 random motions of the nominal model (poses, rates and
//! accelerations from a fixed seed, [`random_motions`]); its columns are
//! scaled to unit norm and factored `W P = Q R` by Householder QR with
//! **tie-tolerant column pivoting**: at step k the remaining columns' norms
//! below row k are computed afresh and, of those within
//! [`PIVOT_TIE_TOLERANCE`] (relative) of the largest, the one with the
//! lowest index is taken. Columns that the mechanism makes equal (every
//! unit-norm column at the first step; `lower.ixx` and `upper.ixx`, which
//! enter only as their sum) differ by rounding alone, about 1e-15, and
//! plain pivoting would choose among them by their last bits, so by the
//! rounding of inverse kinematics and the regressor; this choice is the
//! same on every run, machine and build ([`BaseParameters::tie_spread`] and
//! [`BaseParameters::tie_gap`] report the margins). The numerical rank r is
//! the number of `|R_jj| > RANK_TOLERANCE · |R_00|`. The first r pivoted
//! columns are the independent set P1, the others P2, both in index order
//! (the pivot order within P1 follows the data, the set does not; R below
//! is then the unpivoted QR factor of `[W_1 W_2]` in that order); P2 are
//! combinations `W_2 = W_1 R_11⁻¹ R_12`, so each base parameter is
//! `β_j = θ_{P1[j]} + Σ_k K_jk θ_{P2[k]}`, `K = D_1⁻¹ R_11⁻¹ R_12 D_2`
//! (D the column norms), and `Y θ = Y_1 β` for every θ.
//!
//! ## Estimation from a recording
//! Measured lengths (`/joints`), low-pass filtered forward and backward
//! (zero phase; 4th-order Butterworth as two biquads), forward kinematics,
//! central differences for `Ẋ` and `Ẍ`; the commanded forces (`/forces`)
//! averaged over the two hold periods the second difference spans (the
//! zero-order hold, shifted by the computation delay) and filtered by the
//! same filter. Rows `J_0ᵀ f = Y_1 β` are stacked and solved by QR, then
//! re-solved with each task coordinate's rows weighted by the inverse of
//! its residual RMS.
//!
//! ## Standard deviations
//! The residuals are not white: the zero-phase filter, the differentiation
//! and the model's small errors (hold, delay, integration) correlate them
//! over many samples, so the textbook `σ̂² (W_wᵀ W_w)⁻¹` is too optimistic
//! ([`crate::coverage`]: 13 % of the true values within its ±3σ over 50
//! seeded 20 s runs on the realistic preset). The covariance is instead the batch-means
//! sandwich (a HAC estimator, e.g. Flegal & Jones 2010 for the batch size)
//! `(WᵀW)⁻¹ (Σ_b g_b g_bᵀ) (WᵀW)⁻¹ · B/(B − 1)`, `g_b = Σ_{rows k of
//! block b} w_kᵀ e_k` over B blocks of consecutive samples, each
//! [`BATCH_TIMES`] times the residuals' integrated autocorrelation time
//! long (at least one sample, at most a [`MIN_BATCHES`]-th of the record),
//! so that the blocks' sums are nearly independent.

pub mod consistent;

use crate::recording::Recording;
use faer::Mat;
use faer::linalg::solvers::SolveLstsqCore;
use pm_core::KinematicsError;
use pm_core::forward_kinematics::{FkOptions, ForwardKinematics, forward_kinematics};
use pm_core::inverse_kinematics::{LimbGeometry, inverse_kinematics};
use pm_core::jacobian::inverse_jacobian;
use pm_core::regressor::{
    BODY_NAMES, BODY_PARAM_NAMES, FRICTION_OFFSET, FRICTION_PARAM_NAMES, FRICTION_PARAMS, PARAMS,
    ParamVector, Regressor, regressor, structured_index,
};
use pm_core::{JointVector, LIMBS, Mat3, ParamValues, Params, Real, TaskVector, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Length of a batch of the σ estimate in integrated autocorrelation
/// times of the residuals (module docs).
pub const BATCH_TIMES: Real = 10.0;
/// Fewest batches of the σ estimate (module docs).
pub const MIN_BATCHES: usize = 20;

/// Smallest eigenvalue (kg·m²) of an identified platform inertia: a
/// `Params` needs it definite ([`params_from_structured`] projects to it,
/// [`consistent::consistent`] constrains it).
pub const PLATFORM_INERTIA_FLOOR: Real = 1e-6;

/// Relative threshold on `|R_jj|` (unit-norm columns) for the numerical rank.
pub const RANK_TOLERANCE: Real = 1e-8;
/// Relative tolerance of the base parameters' pivoting (module docs, *Base
/// parameters*): columns whose remaining norm is within this of the
/// largest are tied, and the lowest index among them is taken.
pub const PIVOT_TIE_TOLERANCE: Real = 1e-10;
pub use pm_core::regressor::STRUCTURED;

/// Why identification failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentificationError {
    /// The recording lacks data or its topics do not line up.
    #[error("recording: {0}")]
    Recording(String),
    /// Forward kinematics or the regressor failed at a sample.
    #[error("sample at t = {t:.4} s: {what}")]
    Sample {
        /// Time of the sample (s).
        t: Real,
        /// What failed.
        what: String,
    },
    /// Too few equations for the parameters.
    #[error("{rows} equations for {params} parameters")]
    TooFewRows {
        /// Stacked equations.
        rows: usize,
        /// Base parameters.
        params: usize,
    },
    /// An option is out of range.
    #[error("option `{0}` is out of range")]
    Option(&'static str),
    /// The identified values do not form a valid model.
    #[error("identified model: {0}")]
    Model(#[from] pm_core::ParamsError),
    /// The physically consistent estimate ([`consistent::consistent`])
    /// failed: no strictly physical start, or no convergence.
    #[error("consistent estimate: {0}")]
    Consistent(String),
}

/// Names of the 102 standard parameters, e.g. `platform.ixx`, `limb3.viscous`.
#[must_use]
pub fn standard_names() -> Vec<String> {
    let mut names = Vec::with_capacity(PARAMS);
    for body in BODY_NAMES {
        for p in BODY_PARAM_NAMES {
            names.push(format!("{body}.{p}"));
        }
    }
    for i in 0..LIMBS {
        for p in FRICTION_PARAM_NAMES {
            names.push(format!("limb{}.{p}", i + 1));
        }
    }
    names
}

/// Names of the structured parameters θ (module docs).
#[must_use]
pub fn structured_names() -> Vec<String> {
    let inertia = ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"];
    let mut names = vec!["platform.m".to_owned()];
    names.extend(inertia.iter().map(|p| format!("platform.{p}")));
    names.push("lower.mz".into());
    names.extend(inertia.iter().map(|p| format!("lower.{p}")));
    names.push("upper.m".into());
    names.push("upper.mz".into());
    names.extend(inertia.iter().map(|p| format!("upper.{p}")));
    for i in 0..LIMBS {
        for p in FRICTION_PARAM_NAMES {
            names.push(format!("limb{}.{p}", i + 1));
        }
    }
    names
}

/// The map S (102 × [`STRUCTURED`]) with `π = S θ` (module docs), from
/// [`pm_core::regressor::structured_index`].
#[must_use]
pub fn structured_map() -> Mat<Real> {
    Mat::from_fn(PARAMS, STRUCTURED, |k, j| {
        if structured_index(k) == Some(j) {
            1.0
        } else {
            0.0
        }
    })
}

/// Friction and offset of the four limbs, as in θ.
pub type LimbFrictions = [pm_core::friction::LimbFriction; LIMBS];

/// θ of a model and its limb friction: the structured counterpart of
/// [`pm_core::regressor::standard_parameters`], `π = S θ`.
#[must_use]
pub fn structured_parameters(params: &Params, friction: &LimbFrictions) -> Vec<Real> {
    pm_core::regressor::structured_parameters(params, friction)
        .as_slice()
        .to_vec()
}

/// The model a structured θ describes, with the lower sublimb's mass (which
/// never enters the dynamics: its reference point is fixed) taken from
/// `nominal`: `e_1 = (m_1 e_1)/m_1`, `I_1 = I_B − m_1 e_1² diag(1, 1, 0)`,
/// `e_2 = −(m_2 c_z)/m_2`, `I_2 = I_A − m_2 e_2² diag(1, 1, 0)`; geometry,
/// stroke and gravity from `nominal`.
///
/// # Errors
/// [`IdentificationError::Model`] if the values are not a valid model (e.g.
/// a negative mass or an inertia that is not positive).
pub fn params_from_structured(
    theta: &[Real],
    nominal: &Params,
) -> Result<(Params, LimbFrictions), IdentificationError> {
    if theta.len() != STRUCTURED {
        return Err(IdentificationError::Option("theta length"));
    }
    let sym = |p: &[Real]| Mat3::new(p[0], p[1], p[2], p[1], p[3], p[4], p[2], p[4], p[5]);
    let axial = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, 0.0));
    let mut v: ParamValues = *nominal.values();
    v.platform_mass = theta[0];
    v.platform_inertia = sym(&theta[1..7]);
    let m1 = v.lower_mass;
    let h1 = theta[7];
    v.lower_com = if m1 > 0.0 { h1 / m1 } else { 0.0 };
    v.lower_inertia = sym(&theta[8..14]) - axial * (v.lower_com * h1);
    v.upper_mass = theta[14];
    let h2 = -theta[15];
    v.upper_com = if v.upper_mass > 0.0 {
        h2 / v.upper_mass
    } else {
        0.0
    };
    v.upper_inertia = sym(&theta[16..22]) - axial * (v.upper_com * h2);
    // Weakly identified entries (the sublimbs' tiny axial inertias and their
    // products) can leave an inertia slightly indefinite within its σ: take
    // the nearest positive semidefinite one (eigenvalues clipped; the
    // platform's to PLATFORM_INERTIA_FLOOR for definiteness).
    v.platform_inertia = nearest_psd(&v.platform_inertia, PLATFORM_INERTIA_FLOOR);
    v.lower_inertia = nearest_psd(&v.lower_inertia, 0.0);
    v.upper_inertia = nearest_psd(&v.upper_inertia, 0.0);
    let params = Params::new(v)?;
    let mut friction = LimbFrictions::default();
    for (i, f) in friction.iter_mut().enumerate() {
        let c = 22 + i * FRICTION_PARAMS;
        f.viscous = theta[c];
        f.coulomb = theta[c + 1];
        f.offset = theta[c + 2];
    }
    Ok((params, friction))
}

/// The symmetric matrix nearest to `m` (Frobenius) with eigenvalues ≥ `floor`;
/// `m` itself (symmetrised) if it already has them.
fn nearest_psd(m: &Mat3, floor: Real) -> Mat3 {
    let sym = (m + m.transpose()) * 0.5;
    let eig = nalgebra::SymmetricEigen::new(sym);
    if eig.eigenvalues.iter().all(|&l| l >= floor) {
        return sym;
    }
    let clipped = eig.eigenvalues.map(|l| l.max(floor));
    eig.eigenvectors * Mat3::from_diagonal(&clipped) * eig.eigenvectors.transpose()
}

/// One motion sample and the drive forces that produced it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSample {
    /// Time (s).
    pub t: Real,
    /// `X`.
    pub task: TaskVector,
    /// `Ẋ`.
    pub rate: TaskVector,
    /// `Ẍ`.
    pub acceleration: TaskVector,
    /// Drive forces along the limbs (N).
    pub forces: JointVector,
}

/// Stacks `Y S` (S = `map`, or the identity for `None`) and `J_0ᵀ f` over
/// `samples`: rows `3k..3k+3` are sample k's z, α, β equations.
///
/// # Errors
/// [`IdentificationError::Sample`] if a sample's pose or motion is invalid.
pub fn stack(
    params: &Params,
    samples: &[MotionSample],
    smoothing_velocity: Real,
    map: Option<&Mat<Real>>,
) -> Result<(Mat<Real>, Mat<Real>), IdentificationError> {
    let cols = map.map_or(PARAMS, |s| s.ncols());
    let mut w = Mat::<Real>::zeros(3 * samples.len(), cols);
    let mut b = Mat::<Real>::zeros(3 * samples.len(), 1);
    let gravity = params.values().gravity;
    for (k, s) in samples.iter().enumerate() {
        let fail = |what: String| IdentificationError::Sample { t: s.t, what };
        let limbs = inverse_kinematics(params, &s.task).map_err(|e| fail(e.to_string()))?;
        let y: Regressor = regressor(
            &limbs,
            &s.rate,
            &s.acceleration,
            &gravity,
            smoothing_velocity,
        )
        .map_err(|e| fail(e.to_string()))?;
        let j0 = inverse_jacobian(&limbs);
        put_rows(&mut w, &mut b, k, &y, &(j0.transpose() * s.forces), map);
    }
    Ok((w, b))
}

/// Random motions in the workspace for the base-parameter analysis.
#[must_use]
pub fn random_motions(count: usize, seed: u64) -> Vec<MotionSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|k| MotionSample {
            t: k as Real,
            task: TaskVector::new(
                rng.random_range(0.55..0.85),
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.6..0.6),
            ),
            rate: TaskVector::from_fn(|_, _| rng.random_range(-1.5..1.5)),
            acceleration: TaskVector::from_fn(|_, _| rng.random_range(-8.0..8.0)),
            forces: JointVector::zeros(),
        })
        .collect()
}

/// The base parameters of a parameterisation (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct BaseParameters {
    /// Names of the original parameters.
    pub names: Vec<String>,
    /// Numerical rank r.
    pub rank: usize,
    /// Indices of the independent parameters (P1, r entries).
    pub independent: Vec<usize>,
    /// Indices of the others (P2).
    pub dependent: Vec<usize>,
    /// `K` (r × |P2|): `β = θ[P1] + K θ[P2]`.
    pub combination: Mat<Real>,
    /// `|R_jj| / |R_00|` of the scaled factorisation, in pivot order.
    pub pivots: Vec<Real>,
    /// Over the first `rank` pivot steps, the largest relative shortfall
    /// `1 − |x_j|/max` of a column counted as tied (module docs: rounding,
    /// about 1e-15, where the tie is structural).
    pub tie_spread: Real,
    /// Over the same steps, the smallest shortfall of a column not counted
    /// as tied: how far the choice is from [`PIVOT_TIE_TOLERANCE`].
    pub tie_gap: Real,
}

impl BaseParameters {
    /// From a stacked regressor `w` whose columns are the parameters `names`.
    ///
    /// # Errors
    /// [`IdentificationError::TooFewRows`] if `w` has fewer rows than columns.
    pub fn from_stacked(w: &Mat<Real>, names: Vec<String>) -> Result<Self, IdentificationError> {
        let (n, p) = (w.nrows(), w.ncols());
        if n < p || names.len() != p {
            return Err(IdentificationError::TooFewRows { rows: n, params: p });
        }
        let norms: Vec<Real> = (0..p).map(|c| w.col(c).norm_l2()).collect();
        let scale = norms
            .iter()
            .copied()
            .fold(0.0, Real::max)
            .max(Real::MIN_POSITIVE);
        // Structurally zero columns stay zero (scale 1) and pivot last.
        let d: Vec<Real> = norms
            .iter()
            .map(|&x| if x > 1e-14 * scale { x } else { 1.0 })
            .collect();
        let (r, perm, ties) = tie_tolerant_qr(Mat::<Real>::from_fn(n, p, |i, j| w[(i, j)] / d[j]));
        let r00 = r[(0, 0)].abs().max(Real::MIN_POSITIVE);
        let pivots: Vec<Real> = (0..p).map(|j| r[(j, j)].abs() / r00).collect();
        let rank = pivots.iter().take_while(|&&x| x > RANK_TOLERANCE).count();
        let (tie_spread, tie_gap) = ties[..rank]
            .iter()
            .fold((0.0, 1.0), |(s, g): (Real, Real), &(ts, tg)| {
                (s.max(ts), g.min(tg))
            });
        // The sets in index order: the pivot order within the independent
        // set follows the data (other motions order its columns otherwise),
        // the set does not, and the combinations depend on the set alone.
        let mut independent = perm[..rank].to_vec();
        independent.sort_unstable();
        let mut dependent = perm[rank..].to_vec();
        dependent.sort_unstable();
        // K_s = R11⁻¹ R12 from the unpivoted QR of [W_1 W_2] in that order,
        // by back substitution, then unscale.
        let order: Vec<usize> = independent.iter().chain(&dependent).copied().collect();
        let r = Mat::<Real>::from_fn(n, p, |i, j| w[(i, order[j])] / d[order[j]])
            .qr()
            .thin_R()
            .to_owned();
        let mut k = Mat::<Real>::zeros(rank, p - rank);
        for c in 0..p - rank {
            for i in (0..rank).rev() {
                let mut acc = r[(i, rank + c)];
                for j in i + 1..rank {
                    acc -= r[(i, j)] * k[(j, c)];
                }
                k[(i, c)] = acc / r[(i, i)];
            }
        }
        for i in 0..rank {
            for c in 0..p - rank {
                let v = k[(i, c)] * d[dependent[c]] / d[independent[i]];
                k[(i, c)] = if v.abs() > 1e-9 { v } else { 0.0 };
            }
        }
        Ok(Self {
            names,
            rank,
            independent,
            dependent,
            combination: k,
            pivots,
            tie_spread,
            tie_gap,
        })
    }

    /// Base parameters of the standard (`map = None`) or a mapped
    /// parameterisation of `params`' geometry, from 400 random motions.
    ///
    /// # Errors
    /// As [`stack`].
    pub fn analyse(
        params: &Params,
        map: Option<&Mat<Real>>,
        names: Vec<String>,
        smoothing_velocity: Real,
    ) -> Result<Self, IdentificationError> {
        let (w, _) = stack(params, &random_motions(400, 1), smoothing_velocity, map)?;
        Self::from_stacked(&w, names)
    }

    /// `β = θ[P1] + K θ[P2]`.
    #[must_use]
    pub fn base_values(&self, theta: &[Real]) -> Vec<Real> {
        (0..self.rank)
            .map(|i| {
                theta[self.independent[i]]
                    + self
                        .dependent
                        .iter()
                        .enumerate()
                        .map(|(c, &j)| self.combination[(i, c)] * theta[j])
                        .sum::<Real>()
            })
            .collect()
    }

    /// The columns P1 of a stacked regressor.
    #[must_use]
    pub fn base_columns(&self, w: &Mat<Real>) -> Mat<Real> {
        Mat::from_fn(w.nrows(), self.rank, |i, j| w[(i, self.independent[j])])
    }

    /// Base parameter `j` as a readable combination, e.g.
    /// `upper1.m + 0.339 upper1.mz`.
    #[must_use]
    pub fn describe(&self, j: usize) -> String {
        let mut s = self.names[self.independent[j]].clone();
        for (c, &d) in self.dependent.iter().enumerate() {
            let k = self.combination[(j, c)];
            if k != 0.0 {
                let sign = if k < 0.0 { '-' } else { '+' };
                s.push_str(&format!(" {sign} {:.6} {}", k.abs(), self.names[d]));
            }
        }
        s
    }

    /// Original parameters that enter no base parameter (their columns are
    /// zero: they cannot be identified at all).
    #[must_use]
    pub fn unidentifiable(&self) -> Vec<&str> {
        self.dependent
            .iter()
            .enumerate()
            .filter(|(c, _)| (0..self.rank).all(|i| self.combination[(i, *c)] == 0.0))
            .map(|(_, &d)| self.names[d].as_str())
            .collect()
    }

    /// One θ reproducing base values `beta`, the rest at `nominal`: each
    /// base parameter's change from its nominal value goes to the member of
    /// its combination with the largest nominal contribution that enters no
    /// other combination (so a tiny nominal value, e.g. an axial inertia, is
    /// not asked to absorb it), else to its independent parameter.
    #[must_use]
    pub fn complete(&self, beta: &[Real], nominal: &[Real]) -> Vec<Real> {
        let mut theta = nominal.to_vec();
        let at_nominal = self.base_values(nominal);
        for i in 0..self.rank {
            let mut target = (self.independent[i], 1.0);
            let mut best = nominal[self.independent[i]].abs();
            for (c, &d) in self.dependent.iter().enumerate() {
                let k = self.combination[(i, c)];
                let alone = (0..self.rank).all(|r| r == i || self.combination[(r, c)] == 0.0);
                if k != 0.0 && alone && (k * nominal[d]).abs() > best {
                    best = (k * nominal[d]).abs();
                    target = (d, k);
                }
            }
            theta[target.0] += (beta[i] - at_nominal[i]) / target.1;
        }
        theta
    }
}

/// Householder QR with tie-tolerant column pivoting (module docs, *Base
/// parameters*) of `a` (n × p, n ≥ p, overwritten): at step k the
/// remaining columns' norms below row k are computed afresh, and of those
/// within [`PIVOT_TIE_TOLERANCE`] (relative) of the largest, the one with
/// the lowest original index is taken. Returns R (p × p, upper
/// triangular, in pivot order), the pivot order (original indices) and per
/// step the largest relative shortfall `1 − |x_j|/max` among the tied
/// columns and the smallest among the others.
fn tie_tolerant_qr(mut a: Mat<Real>) -> (Mat<Real>, Vec<usize>, Vec<(Real, Real)>) {
    let (n, p) = (a.nrows(), a.ncols());
    let mut perm: Vec<usize> = (0..p).collect();
    let mut v = vec![0.0; n];
    let mut ties = Vec::with_capacity(p);
    for k in 0..p {
        let below = |a: &Mat<Real>, j: usize| -> Real {
            (k..n).map(|i| a[(i, j)] * a[(i, j)]).sum::<Real>().sqrt()
        };
        let residual: Vec<Real> = (k..p).map(|j| below(&a, j)).collect();
        let largest = residual.iter().copied().fold(0.0, Real::max);
        let floor = (1.0 - PIVOT_TIE_TOLERANCE) * largest;
        let pick = (k..p)
            .filter(|&j| residual[j - k] >= floor)
            .min_by_key(|&j| perm[j])
            .unwrap_or(k);
        let gaps = residual
            .iter()
            .map(|&x| 1.0 - x / largest.max(Real::MIN_POSITIVE));
        let (spread, gap) = gaps.fold((0.0, 1.0), |(s, g), x| {
            if x <= PIVOT_TIE_TOLERANCE {
                (x.max(s), g)
            } else {
                (s, x.min(g))
            }
        });
        ties.push((spread, gap));
        if pick != k {
            for i in 0..n {
                let t = a[(i, k)];
                a[(i, k)] = a[(i, pick)];
                a[(i, pick)] = t;
            }
            perm.swap(k, pick);
        }
        // The reflection H = I − 2 v vᵀ/(vᵀv) with H x = α e_k, α = −sign(x_k) |x|.
        let norm = residual[pick - k];
        if norm == 0.0 {
            continue;
        }
        let alpha = if a[(k, k)] < 0.0 { norm } else { -norm };
        for i in k..n {
            v[i] = a[(i, k)];
        }
        v[k] -= alpha;
        let vv: Real = (k..n).map(|i| v[i] * v[i]).sum();
        for j in k..p {
            let dot: Real = (k..n).map(|i| v[i] * a[(i, j)]).sum();
            let f = 2.0 * dot / vv;
            for i in k..n {
                a[(i, j)] -= f * v[i];
            }
        }
    }
    let r = Mat::<Real>::from_fn(p, p, |i, j| if i <= j { a[(i, j)] } else { 0.0 });
    (r, perm, ties)
}

/// A weighted least-squares estimate of base parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The estimates β̂, in [`BaseParameters::independent`] order.
    pub values: Vec<Real>,
    /// Their standard deviations (batch-means sandwich, module docs).
    pub std_dev: Vec<Real>,
    /// The textbook `σ̂² (WᵀW)⁻¹` ones, which assume white residuals (for
    /// comparison: too small when the residuals are correlated).
    pub std_dev_white: Vec<Real>,
    /// Integrated autocorrelation time of the residuals (samples).
    pub correlation_samples: Real,
    /// Samples per batch of the σ estimate.
    pub batch_samples: usize,
    /// Residual RMS per task coordinate (N, N·m, N·m) of the unweighted fit.
    pub residual_rms: [Real; 3],
    /// Stacked equations.
    pub rows: usize,
    /// Condition number of the weighted, column-scaled base regressor.
    pub condition: Real,
    /// R (r × r, upper triangular) of the QR factorisation of the weighted
    /// base regressor `W_w`, so that `‖W_w β − b_w‖² = ‖R (β − β̂)‖² +
    /// ‖W_w β̂ − b_w‖²` for every β (the data term of
    /// [`consistent::consistent`]).
    pub weighted_r: Mat<Real>,
    /// σ̂ of the weighted fit, `‖W_w β̂ − b_w‖ / √(n − r)` (about 1: the rows
    /// are weighted by their residual RMS).
    pub residual_sigma: Real,
}

/// Solves `W_1 β = b` by QR, then with rows weighted per task coordinate
/// (module docs), giving β̂ and its standard deviations.
///
/// # Errors
/// [`IdentificationError::TooFewRows`] if there are fewer rows than
/// base parameters.
pub fn estimate(w1: &Mat<Real>, b: &Mat<Real>) -> Result<Estimate, IdentificationError> {
    let (n, r) = (w1.nrows(), w1.ncols());
    if n <= r {
        return Err(IdentificationError::TooFewRows { rows: n, params: r });
    }
    let solve = |a: &Mat<Real>, rhs: &Mat<Real>| -> Mat<Real> {
        let mut x = rhs.clone();
        a.qr()
            .solve_lstsq_in_place_with_conj(faer::Conj::No, x.as_mut());
        x.subrows(0, r).to_owned()
    };
    let x0 = solve(w1, b);
    let res0 = b - w1 * &x0;
    let mut rms = [0.0; 3];
    let mut scale = [0.0; 3];
    for (i, v) in res0.col(0).iter().enumerate() {
        rms[i % 3] += v * v;
        scale[i % 3] += b[(i, 0)] * b[(i, 0)];
    }
    let rows_per = (n / 3).max(1) as Real;
    for c in 0..3 {
        rms[c] = (rms[c] / rows_per).sqrt();
        scale[c] = (scale[c] / rows_per).sqrt();
    }
    let weight: Vec<Real> = (0..3)
        .map(|c| 1.0 / rms[c].max(1e-12 * scale[c]).max(Real::MIN_POSITIVE))
        .collect();
    let ww = Mat::<Real>::from_fn(n, r, |i, j| w1[(i, j)] * weight[i % 3]);
    let bw = Mat::<Real>::from_fn(n, 1, |i, _| b[(i, 0)] * weight[i % 3]);
    let x = solve(&ww, &bw);
    let res = &bw - &ww * &x;
    let sigma2 = res.col(0).squared_norm_l2() / (n - r) as Real;
    // Column-scaled R for the covariance and the condition number.
    let d: Vec<Real> = (0..r)
        .map(|j| ww.col(j).norm_l2().max(Real::MIN_POSITIVE))
        .collect();
    let scaled = Mat::<Real>::from_fn(n, r, |i, j| ww[(i, j)] / d[j]);
    let rr = scaled.qr().thin_R().to_owned();
    // R⁻¹ by back substitution; cov = σ² D⁻¹ R⁻¹ R⁻ᵀ D⁻¹.
    let mut rinv = Mat::<Real>::zeros(r, r);
    for c in 0..r {
        for i in (0..=c).rev() {
            let mut acc = if i == c { 1.0 } else { 0.0 };
            for j in i + 1..=c {
                acc -= rr[(i, j)] * rinv[(j, c)];
            }
            rinv[(i, c)] = acc / rr[(i, i)];
        }
    }
    let std_dev_white = (0..r)
        .map(|i| (sigma2 * rinv.row(i).squared_norm_l2()).sqrt() / d[i])
        .collect();
    let samples = n / 3;
    let residuals: Vec<Real> = res.col(0).iter().copied().collect();
    let correlation_samples = integrated_autocorrelation(&residuals);
    let batch_samples = ((BATCH_TIMES * correlation_samples).ceil() as usize)
        .clamp(1, (samples / MIN_BATCHES).max(1));
    // Per batch, u_b = (AᵀA)⁻¹ g_b in the scaled variables, A = QR.
    let mut spread = vec![0.0; r];
    let mut batches = 0usize;
    let mut g = Mat::<Real>::zeros(r, 1);
    for start in (0..samples).step_by(batch_samples) {
        let end = (start + batch_samples).min(samples);
        for v in g.col_mut(0).iter_mut() {
            *v = 0.0;
        }
        for row in 3 * start..3 * end {
            let e = res[(row, 0)];
            for j in 0..r {
                g[(j, 0)] += scaled[(row, j)] * e;
            }
        }
        let u = &rinv * (rinv.transpose() * &g);
        for j in 0..r {
            spread[j] += u[(j, 0)] * u[(j, 0)];
        }
        batches += 1;
    }
    let correction = if batches > 1 {
        batches as Real / (batches - 1) as Real
    } else {
        1.0
    };
    let std_dev = (0..r)
        .map(|i| (spread[i] * correction).sqrt() / d[i])
        .collect();
    let singular = scaled.singular_values().unwrap_or_default();
    let condition = match (singular.first(), singular.last()) {
        (Some(&hi), Some(&lo)) if lo > 0.0 => hi / lo,
        _ => Real::INFINITY,
    };
    let weighted_r =
        Mat::<Real>::from_fn(r, r, |i, j| if j >= i { rr[(i, j)] * d[j] } else { 0.0 });
    Ok(Estimate {
        values: x.col(0).iter().copied().collect(),
        std_dev,
        std_dev_white,
        correlation_samples,
        batch_samples,
        residual_rms: rms,
        rows: n,
        condition,
        weighted_r,
        residual_sigma: sigma2.sqrt(),
    })
}

/// Integrated autocorrelation time (in samples) of residuals stacked three
/// per sample (z, α, β rows): `1 + 2 Σ_l ρ(l)` with ρ the three
/// coordinates' mean normalised autocorrelation at a lag of l samples,
/// summed while it stays above 0.05 (and for at most a tenth of the
/// samples).
#[must_use]
pub fn integrated_autocorrelation(residuals: &[Real]) -> Real {
    let samples = residuals.len() / 3;
    let energy: [Real; 3] = core::array::from_fn(|c| {
        (0..samples)
            .map(|k| residuals[3 * k + c] * residuals[3 * k + c])
            .sum()
    });
    let mut tau = 1.0;
    for lag in 1..(samples / 10).max(1) {
        let rho = (0..3)
            .filter(|&c| energy[c] > 0.0)
            .map(|c| {
                (0..samples - lag)
                    .map(|k| residuals[3 * k + c] * residuals[3 * (k + lag) + c])
                    .sum::<Real>()
                    / energy[c]
            })
            .sum::<Real>()
            / 3.0;
        if rho < 0.05 {
            break;
        }
        tau += 2.0 * rho;
    }
    tau
}

/// How a recording is turned into motion samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DataOptions {
    /// Zero-phase low-pass cutoff (Hz); `None`: no filter.
    pub cutoff: Option<Real>,
    /// Samples between the measurement and the start of the hold of its
    /// command (0: ideal; 1: the realistic preset's computation delay).
    pub delay: usize,
    /// The drives' force-loop time constant (s; 0: ideal drives).
    pub drive_time_constant: Real,
    /// Take `Ẋ` from the drives' measured rates (`/joints` v1…v4) instead
    /// of differentiating the lengths. In closed loop the rate noise also
    /// drives the command (derivative action), so measured rates bias the
    /// estimate; the default differentiates the lengths.
    pub measured_rates: bool,
    /// Time discarded at the start and the end (s): the start transient
    /// and the filter's edges.
    pub trim: Real,
    /// Keep every n-th sample.
    pub decimation: usize,
    /// Parallel filtering: a zero-phase low-pass cutoff (Hz) applied to
    /// the stacked equations, every regressor column and the task force
    /// per task coordinate, before decimation, instead of to the forces.
    /// Filtering the force alone is inconsistent with a regressor that is
    /// nonlinear in the filtered motion (the Coulomb term's `tanh(ḋ/v_s)`
    /// above all); filtering both sides of `J_0ᵀ f = Y π` is exact.
    pub parallel_cutoff: Option<Real>,
    /// Which equations are stacked ([`Formulation`]).
    pub formulation: Formulation,
    /// Leave out the equations near samples at which a limb moves slower
    /// than this (m/s): near a reversal the Coulomb term `tanh(ḋ/v_s)` of
    /// a noisy rate is biased (errors in variables). With parallel
    /// filtering, every filtered row within one filter length
    /// (`1/parallel_cutoff`) of such a sample is left out.
    /// Differentiated form only.
    pub min_rate: Option<Real>,
}

/// The equations stacked from a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Formulation {
    /// `Y(X, Ẋ, Ẍ) π = J_0ᵀ f` at every sample, `Ẍ` by central
    /// differences and `f` averaged over the hold periods the differences
    /// span ([`samples_from_recording`]). Under the zero-order hold the
    /// acceleration jumps at every sample, which leaves an `O(h²)` error
    /// no stencil removes.
    #[default]
    Differentiated,
    /// The momentum form over each hold period ([`momentum_rows`]):
    /// `[P π]_{t_k}^{t_{k+1}} + ∫ (Y(X, Ẋ, 0) − Ṁ Ẋ) π dt = ∫ J_0ᵀ f dt`,
    /// `P π = M(X) Ẋ`. Needs no acceleration; inside a period the motion
    /// is smooth (constant command), so a cubic Hermite interpolation of
    /// `X`, `Ẋ` and Gauss quadrature are accurate to `O(h⁴)`. Exact up to
    /// that with exact rates (`measured_rates` on a noise-free recording).
    Momentum,
}

impl Default for DataOptions {
    fn default() -> Self {
        Self {
            cutoff: Some(20.0),
            delay: 0,
            drive_time_constant: 0.0,
            measured_rates: false,
            trim: 1.0,
            decimation: 5,
            parallel_cutoff: None,
            formulation: Formulation::Differentiated,
            min_rate: None,
        }
    }
}

/// Forward-backward 4th-order Butterworth low-pass (two RBJ biquads, Q =
/// 0.5412 and 1.3066) of `x` sampled at `rate`; the ends are padded by odd
/// reflection so a linear trend passes unchanged.
#[must_use]
pub fn zero_phase_lowpass(x: &[Real], cutoff: Real, rate: Real) -> Vec<Real> {
    let n = x.len();
    if n < 3 {
        return x.to_vec();
    }
    let pad = (3.0 * rate / cutoff).ceil() as usize;
    let pad = pad.min(n - 1);
    let mut y = Vec::with_capacity(n + 2 * pad);
    y.extend((1..=pad).rev().map(|k| 2.0 * x[0] - x[k]));
    y.extend_from_slice(x);
    y.extend((1..=pad).map(|k| 2.0 * x[n - 1] - x[n - 1 - k]));
    let w0 = 2.0 * core::f64::consts::PI * cutoff / rate;
    let (sw, cw) = libm::sincos(w0);
    for q in [0.541_196_100_146_197, 1.306_562_964_876_376_5] {
        let alpha = sw / (2.0 * q);
        let a0 = 1.0 + alpha;
        let b0 = (1.0 - cw) / 2.0 / a0;
        let b1 = (1.0 - cw) / a0;
        let a1 = -2.0 * cw / a0;
        let a2 = (1.0 - alpha) / a0;
        for pass in 0..2 {
            if pass == 1 {
                y.reverse();
            }
            let (mut x1, mut x2) = (y[0], y[0]);
            let (mut y1, mut y2) = (y[0], y[0]);
            for v in &mut y {
                let x0 = *v;
                let out = b0 * x0 + b1 * x1 + b0 * x2 - a1 * y1 - a2 * y2;
                (x2, x1, y2, y1) = (x1, x0, y1, out);
                *v = out;
            }
            if pass == 1 {
                y.reverse();
            }
        }
    }
    y[pad..pad + n].to_vec()
}

/// A recording on its uniform grid, before the equations: poses from the
/// (filtered) lengths, rates, and the force over every hold period.
struct Measured {
    /// Sample times (s).
    t: Vec<Real>,
    /// Sample period (s).
    h: Real,
    /// `X` per sample.
    task: Vec<TaskVector>,
    /// `Ẋ` per sample (measured, or Richardson differences of `X`).
    rate: Vec<TaskVector>,
    /// The command held over period `j = [t_j, t_{j+1}]` (`n + 1` entries:
    /// the sample `j − delay`'s).
    command: Vec<JointVector>,
    /// The drive force at the start of period j (the first-order lag's
    /// state; the command itself for ideal drives).
    start: Vec<JointVector>,
    /// `e^{−h/T}` of the drive lag (0 for ideal drives).
    decay: Real,
    /// First sample and one past the last of the equations (`trim`).
    kept: core::ops::Range<usize>,
}

impl Measured {
    /// The drive force `s` periods (0 ≤ s ≤ 1) into period `j`:
    /// `u + (f_j − u) e^{−s h/T}`.
    fn force(&self, j: usize, s: Real) -> JointVector {
        let u = self.command[j];
        if self.decay == 0.0 {
            u
        } else {
            u + (self.start[j] - u) * libm::pow(self.decay, s)
        }
    }

    /// Mean of [`Measured::force`] over period j.
    fn period_mean(&self, j: usize) -> JointVector {
        let u = self.command[j];
        if self.decay == 0.0 {
            u
        } else {
            // (1/h)∫₀ʰ e^{−τ/T} dτ = (T/h)(1 − e^{−h/T}), with T/h = −1/ln(decay).
            u + (self.start[j] - u) * ((1.0 - self.decay) / -libm::log(self.decay))
        }
    }
}

/// A forward-kinematics solver with the signature of pm-core's
/// [`forward_kinematics`], which [`identify`] uses; [`identify_with`] takes
/// another (the tests compare the identification on a reference solver).
pub type ForwardKinematicsFn = fn(
    &Params,
    &JointVector,
    &TaskVector,
    &FkOptions,
) -> Result<ForwardKinematics, KinematicsError>;

/// [`Measured`] from a recording's `/joints` and `/forces`, the poses by `solve`.
fn measured(
    recording: &Recording,
    params: &Params,
    options: &DataOptions,
    solve: ForwardKinematicsFn,
) -> Result<Measured, IdentificationError> {
    let joints = &recording.joints;
    let forces = &recording.forces;
    let n = joints.len().min(forces.len());
    if n < 10 {
        return Err(IdentificationError::Recording(format!(
            "{} joint and {} force samples",
            joints.len(),
            forces.len()
        )));
    }
    if options.decimation == 0 {
        return Err(IdentificationError::Option("decimation"));
    }
    let h = (joints[n - 1].t - joints[0].t) / (n - 1) as Real;
    if !(h.is_finite() && h > 0.0) {
        return Err(IdentificationError::Recording("sample times".into()));
    }
    for k in 0..n {
        if (joints[k].t - forces[k].t).abs() > 1e-9
            || (joints[k].t - joints[0].t - k as Real * h).abs() > 1e-6
        {
            return Err(IdentificationError::Recording(format!(
                "sample {k} is not on the uniform 1/{:.0} s grid of /joints and /forces",
                1.0 / h
            )));
        }
    }
    let mut lengths: [Vec<Real>; LIMBS] = [
        joints[..n].iter().map(|j| j.d1).collect(),
        joints[..n].iter().map(|j| j.d2).collect(),
        joints[..n].iter().map(|j| j.d3).collect(),
        joints[..n].iter().map(|j| j.d4).collect(),
    ];
    // The force over each hold period [t_j, t_{j+1}]: the command of sample
    // j − delay, held (zero-order hold), through the drive's first-order lag
    // `T ḟ = u − f` integrated exactly: `f_{j+1} = e^{−h/T} f_j + (1 − e^{−h/T}) u_j`.
    let tau = options.drive_time_constant;
    if !(tau.is_finite() && tau >= 0.0) {
        return Err(IdentificationError::Option("drive_time_constant"));
    }
    let decay = if tau > 0.0 { libm::exp(-h / tau) } else { 0.0 };
    let recorded = |k: usize| {
        let f = &forces[k.min(n - 1)];
        JointVector::new(f.f1, f.f2, f.f3, f.f4)
    };
    let command: Vec<JointVector> = (0..=n)
        .map(|j| recorded(j.saturating_sub(options.delay)))
        .collect();
    let mut start = Vec::with_capacity(n + 1);
    let mut actual = command[0];
    for u in &command {
        start.push(actual);
        actual = actual * decay + u * (1.0 - decay);
    }
    let mut rates: [Vec<Real>; LIMBS] = [
        joints[..n].iter().map(|j| j.v1).collect(),
        joints[..n].iter().map(|j| j.v2).collect(),
        joints[..n].iter().map(|j| j.v3).collect(),
        joints[..n].iter().map(|j| j.v4).collect(),
    ];
    if let Some(fc) = options.cutoff {
        if !(fc.is_finite() && fc > 0.0 && fc < 0.5 / h) {
            return Err(IdentificationError::Option("cutoff"));
        }
        for i in 0..LIMBS {
            lengths[i] = zero_phase_lowpass(&lengths[i], fc, 1.0 / h);
            rates[i] = zero_phase_lowpass(&rates[i], fc, 1.0 / h);
        }
    }
    let mut task = Vec::with_capacity(n);
    let mut rate = Vec::with_capacity(n);
    let fk_options = FkOptions {
        residual_tolerance: 1e-3,
        ..FkOptions::default()
    };
    let mut guess = TaskVector::new(0.7, 0.0, 0.0);
    for k in 0..n {
        let d = JointVector::from_fn(|i, _| lengths[i][k]);
        let fk =
            solve(params, &d, &guess, &fk_options).map_err(|e| IdentificationError::Sample {
                t: joints[k].t,
                what: e.to_string(),
            })?;
        guess = fk.task();
        task.push(guess);
        let jf =
            pm_core::jacobian::forward_jacobian(&inverse_jacobian(&fk.limbs)).map_err(|e| {
                IdentificationError::Sample {
                    t: joints[k].t,
                    what: e.to_string(),
                }
            })?;
        rate.push(jf * JointVector::from_fn(|i, _| rates[i][k]));
    }
    if !options.measured_rates {
        // Richardson-extrapolated central differences of X, O(h⁴).
        for k in 2..n - 2 {
            let d1 = (task[k + 1] - task[k - 1]) / (2.0 * h);
            let d2 = (task[k + 2] - task[k - 2]) / (4.0 * h);
            rate[k] = (d1 * 4.0 - d2) / 3.0;
        }
    }
    let skip = ((options.trim / h).ceil() as usize).max(4 + options.delay);
    if 2 * skip + 1 >= n {
        return Err(IdentificationError::Recording(format!(
            "{n} samples leave nothing after trimming {} s at each end",
            options.trim
        )));
    }
    Ok(Measured {
        t: joints[..n].iter().map(|j| j.t).collect(),
        h,
        task,
        rate,
        command,
        start,
        decay,
        kept: skip..n - skip,
    })
}

/// Motion samples from a recording's `/joints` and `/forces` (module docs;
/// [`Formulation::Differentiated`]).
///
/// # Errors
/// [`IdentificationError::Recording`] for missing or misaligned topics;
/// [`IdentificationError::Sample`] where forward kinematics fails;
/// [`IdentificationError::Option`] for a non-positive cutoff or decimation.
pub fn samples_from_recording(
    recording: &Recording,
    params: &Params,
    options: &DataOptions,
) -> Result<Vec<MotionSample>, IdentificationError> {
    samples_with(recording, params, options, forward_kinematics)
}

/// [`samples_from_recording`] with the poses by `solve`.
fn samples_with(
    recording: &Recording,
    params: &Params,
    options: &DataOptions,
    solve: ForwardKinematicsFn,
) -> Result<Vec<MotionSample>, IdentificationError> {
    let m = measured(recording, params, options, solve)?;
    let (n, h) = (m.t.len(), m.h);
    // The rate difference over [t_{k−1}, t_{k+1}] averages periods k−1 and
    // k, the one over [t_{k−2}, t_{k+2}] periods k−2..k+1; Richardson's
    // (4 D_h − D_2h)/3 of both sides cancels the h² term of each.
    let mut held: [Vec<Real>; LIMBS] = core::array::from_fn(|i| {
        (0..n)
            .map(|k| {
                let at = |j: usize| m.period_mean(j.min(n))[i];
                let (m2, m1) = (k.saturating_sub(2), k.saturating_sub(1));
                (7.0 * (at(m1) + at(k)) - (at(m2) + at(k + 1))) / 12.0
            })
            .collect()
    });
    if let (Some(fc), None) = (options.cutoff, options.parallel_cutoff) {
        for column in &mut held {
            *column = zero_phase_lowpass(column, fc, 1.0 / h);
        }
    }
    Ok(m.kept
        .clone()
        .step_by(options.decimation)
        .map(|k| {
            let d1 = (m.rate[k + 1] - m.rate[k - 1]) / (2.0 * h);
            let d2 = (m.rate[k + 2] - m.rate[k - 2]) / (4.0 * h);
            MotionSample {
                t: m.t[k],
                task: m.task[k],
                rate: m.rate[k],
                acceleration: (d1 * 4.0 - d2) / 3.0,
                forces: JointVector::from_fn(|i, _| held[i][k]),
            }
        })
        .collect())
}

/// The momentum regressor `P(X, Ẋ)`, `P π = M(X) Ẋ`: the regressor's
/// inertial part with `Ẍ = Ẋ` at rest, without gravity and friction.
fn momentum_regressor(limbs: &LimbGeometry, rate: &TaskVector) -> Regressor {
    let zero = TaskVector::zeros();
    // `regressor` only fails on non-finite input, checked by the caller.
    let mut p =
        regressor(limbs, &zero, rate, &Vec3::zeros(), 0.0).unwrap_or_else(|_| Regressor::zeros());
    p.columns_mut(FRICTION_OFFSET, PARAMS - FRICTION_OFFSET)
        .fill(0.0);
    p
}

/// Stacked equations `W`, `b` and the time of each 3-row block.
pub type StackedRows = (Mat<Real>, Mat<Real>, Vec<Real>);

/// Gauss–Legendre points per sub-interval of a hold period.
const GAUSS: [Real; 2] = [0.5 - 0.288_675_134_594_812_9, 0.5 + 0.288_675_134_594_812_9];
/// Sub-intervals of a hold period in which a limb's rate passes through
/// the Coulomb smoothing band (the `tanh` is steep there).
const REVERSAL_SUBINTERVALS: usize = 16;

/// The rows of [`Formulation::Momentum`] over the hold periods of a
/// recording: for each period `[t_k, t_{k+1}]`, divided by `h`,
/// `(P(X_{k+1}, Ẋ_{k+1}) − P(X_k, Ẋ_k)) π / h + mean(Y(X, Ẋ, 0) − Ṁ Ẋ) π
/// = mean(J_0ᵀ f)`, the means by Gauss quadrature on a cubic Hermite
/// interpolation of `X`, `Ẋ` inside the period (where the command is
/// constant and the motion smooth) and the exact drive-lag force; `Ṁ Ẋ`
/// is the derivative of `P(·, Ẋ)` along `Ẋ` (4-point stencil). Stacked
/// like [`stack`] (`map`); returns the rows and the periods' start times.
///
/// # Errors
/// Those of the recording's preprocessing; [`IdentificationError::Sample`]
/// where a pose is unreachable or a rate not finite.
pub fn momentum_rows(
    recording: &Recording,
    params: &Params,
    options: &DataOptions,
    smoothing_velocity: Real,
    map: Option<&Mat<Real>>,
) -> Result<StackedRows, IdentificationError> {
    momentum_rows_with(
        recording,
        params,
        options,
        smoothing_velocity,
        map,
        forward_kinematics,
    )
}

/// [`momentum_rows`] with the poses by `solve`.
fn momentum_rows_with(
    recording: &Recording,
    params: &Params,
    options: &DataOptions,
    smoothing_velocity: Real,
    map: Option<&Mat<Real>>,
    solve: ForwardKinematicsFn,
) -> Result<StackedRows, IdentificationError> {
    use rayon::prelude::*;
    let m = measured(recording, params, options, solve)?;
    let periods: Vec<usize> = m.kept.clone().step_by(options.decimation).collect();
    let equations = periods
        .par_iter()
        .map(|&k| period_equation(&m, k, params, smoothing_velocity))
        .collect::<Result<Vec<_>, _>>()?;
    let cols = map.map_or(PARAMS, |s| s.ncols());
    let mut w = Mat::<Real>::zeros(3 * periods.len(), cols);
    let mut b = Mat::<Real>::zeros(3 * periods.len(), 1);
    for (row, (y, f)) in equations.iter().enumerate() {
        put_rows(&mut w, &mut b, row, y, f, map);
    }
    Ok((w, b, periods.iter().map(|&k| m.t[k]).collect()))
}

/// One period's equation of [`momentum_rows`]: the regressor row block
/// and the mean task force over `[t_k, t_{k+1}]`.
fn period_equation(
    m: &Measured,
    k: usize,
    params: &Params,
    smoothing_velocity: Real,
) -> Result<(Regressor, TaskVector), IdentificationError> {
    let h = m.h;
    let gravity = params.values().gravity;
    let fail = |what: String| IdentificationError::Sample { t: m.t[k], what };
    let limbs_at = |x: &TaskVector| inverse_kinematics(params, x).map_err(|e| fail(e.to_string()));
    let (x0, x1) = (m.task[k], m.task[k + 1]);
    let (v0, v1) = (m.rate[k] * h, m.rate[k + 1] * h);
    if !(v0.iter().chain(v1.iter()).all(|v| v.is_finite())) {
        return Err(fail("rate not finite".into()));
    }
    let (limbs0, limbs1) = (limbs_at(&x0)?, limbs_at(&x1)?);
    let mut y =
        (momentum_regressor(&limbs1, &m.rate[k + 1]) - momentum_regressor(&limbs0, &m.rate[k])) / h;
    let mut f = TaskVector::zeros();
    // Hermite interpolation of X and Ẋ at s ∈ [0, 1] of the period.
    let hermite = |s: Real| {
        let (s2, s3) = (s * s, s * s * s);
        let x = x0 * (2.0 * s3 - 3.0 * s2 + 1.0)
            + v0 * (s3 - 2.0 * s2 + s)
            + x1 * (3.0 * s2 - 2.0 * s3)
            + v1 * (s3 - s2);
        let v = (x0 * (6.0 * s2 - 6.0 * s)
            + v0 * (3.0 * s2 - 4.0 * s + 1.0)
            + x1 * (6.0 * s - 6.0 * s2)
            + v1 * (3.0 * s2 - 2.0 * s))
            / h;
        (x, v)
    };
    // Ṁ Ẋ: d/dε P(X + ε Ẋ, Ẋ) at 0 by the 4-point stencil, ε = h/2.
    let e = 0.5 * h;
    for g in GAUSS {
        let (x, v) = hermite(g);
        let limbs = limbs_at(&x)?;
        let mut row_y = regressor(
            &limbs,
            &v,
            &TaskVector::zeros(),
            &gravity,
            smoothing_velocity,
        )
        .map_err(|e| fail(e.to_string()))?;
        let p_at = |c: Real| -> Result<Regressor, IdentificationError> {
            Ok(momentum_regressor(&limbs_at(&(x + v * (c * e)))?, &v))
        };
        let mdot = ((p_at(1.0)? - p_at(-1.0)?) * 8.0 - (p_at(2.0)? - p_at(-2.0)?)) / (12.0 * e);
        row_y -= mdot;
        y += row_y * 0.5;
        f += inverse_jacobian(&limbs).transpose() * m.force(k, g) * 0.5;
    }
    // Where a limb's rate passes through the Coulomb band the friction
    // columns (J_0ᵀ [ḋ, tanh(ḋ/v_s), 1], steep in ḋ) are integrated again on
    // sub-intervals, J_0 linear between the ends of the period.
    let (j0, j1) = (inverse_jacobian(&limbs0), inverse_jacobian(&limbs1));
    let (d0, d1) = (j0 * m.rate[k], j1 * m.rate[k + 1]);
    let band = 20.0 * smoothing_velocity;
    if (0..LIMBS).any(|i| d0[i] * d1[i] <= 0.0 || d0[i].abs().min(d1[i].abs()) < band) {
        y.columns_mut(FRICTION_OFFSET, PARAMS - FRICTION_OFFSET)
            .fill(0.0);
        let parts = REVERSAL_SUBINTERVALS;
        let weight = 1.0 / (GAUSS.len() * parts) as Real;
        for part in 0..parts {
            for g in GAUSS {
                let s = (part as Real + g) / parts as Real;
                let (_, v) = hermite(s);
                let j = j0 * (1.0 - s) + j1 * s;
                let rates = j * v;
                for i in 0..LIMBS {
                    let c = FRICTION_OFFSET + i * FRICTION_PARAMS;
                    let shape = [
                        rates[i],
                        pm_core::friction::coulomb_shape(rates[i], smoothing_velocity),
                        1.0,
                    ];
                    for r in 0..3 {
                        for (n, sh) in shape.iter().enumerate() {
                            y[(r, c + n)] += j[(i, r)] * sh * weight;
                        }
                    }
                }
            }
        }
    }
    Ok((y, f))
}

/// Writes one sample's 3 equations `y (S)`, `f` into rows `3 row..3 row + 3`.
fn put_rows(
    w: &mut Mat<Real>,
    b: &mut Mat<Real>,
    row: usize,
    y: &Regressor,
    f: &TaskVector,
    map: Option<&Mat<Real>>,
) {
    for r in 0..3 {
        b[(3 * row + r, 0)] = f[r];
        match map {
            None => {
                for c in 0..PARAMS {
                    w[(3 * row + r, c)] = y[(r, c)];
                }
            }
            Some(m) => {
                for c in 0..m.ncols() {
                    let mut acc = 0.0;
                    for p in 0..PARAMS {
                        let sp = m[(p, c)];
                        if sp != 0.0 {
                            acc += y[(r, p)] * sp;
                        }
                    }
                    w[(3 * row + r, c)] = acc;
                }
            }
        }
    }
}

/// Everything [`identify`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    /// The base parameters of the structured parameterisation.
    pub base: BaseParameters,
    /// Their estimate (for a consistent identification, the base values
    /// of its θ with the unconstrained estimate's standard deviations).
    pub estimate: Estimate,
    /// A structured θ with those base values (the rest at the nominal's,
    /// or fixed by the constraints of a consistent identification).
    pub theta: Vec<Real>,
    /// Motion samples used.
    pub samples: usize,
    /// `None` for the least-squares estimate; how the physically
    /// consistent one ([`consistent::consistent`]) departs from it.
    pub consistency: Option<consistent::Consistency>,
}

impl Identification {
    /// The identified model and limb friction ([`params_from_structured`]
    /// on `nominal`, with the lower sublimb's mass of a consistent
    /// identification).
    ///
    /// # Errors
    /// [`IdentificationError::Model`] if the estimate is not a valid model.
    pub fn model(&self, nominal: &Params) -> Result<(Params, LimbFrictions), IdentificationError> {
        match &self.consistency {
            None => params_from_structured(&self.theta, nominal),
            Some(c) => {
                let values = ParamValues {
                    lower_mass: c.lower_mass,
                    ..*nominal.values()
                };
                params_from_structured(&self.theta, &Params::new(values)?)
            }
        }
    }
}

/// Identifies the structured parameters from a recording: samples
/// ([`samples_from_recording`]), base parameters of the structured
/// parameterisation on `nominal`'s geometry, WLS ([`estimate`]), and a θ
/// with those base values ([`BaseParameters::complete`]).
///
/// # Errors
/// Those of the steps.
pub fn identify(
    recording: &Recording,
    nominal: &Params,
    options: &DataOptions,
    smoothing_velocity: Real,
) -> Result<Identification, IdentificationError> {
    identify_with(
        recording,
        nominal,
        options,
        smoothing_velocity,
        forward_kinematics,
    )
}

/// [`identify`] with the poses of the recorded lengths by `solve` instead
/// of pm-core's [`forward_kinematics`].
///
/// # Errors
/// As [`identify`].
pub fn identify_with(
    recording: &Recording,
    nominal: &Params,
    options: &DataOptions,
    smoothing_velocity: Real,
    solve: ForwardKinematicsFn,
) -> Result<Identification, IdentificationError> {
    let map = structured_map();
    let base =
        BaseParameters::analyse(nominal, Some(&map), structured_names(), smoothing_velocity)?;
    let every = DataOptions {
        decimation: if options.parallel_cutoff.is_some() {
            1
        } else {
            options.decimation
        },
        ..*options
    };
    let (w, b, times, slow) = match options.formulation {
        Formulation::Differentiated => {
            let samples = samples_with(recording, nominal, &every, solve)?;
            let (w, b) = stack(nominal, &samples, smoothing_velocity, Some(&map))?;
            let slow = match options.min_rate {
                Some(band) => slow_samples(nominal, &samples, band)?,
                None => vec![false; samples.len()],
            };
            (w, b, samples.iter().map(|s| s.t).collect::<Vec<_>>(), slow)
        }
        Formulation::Momentum => {
            let (w, b, times) = momentum_rows_with(
                recording,
                nominal,
                &every,
                smoothing_velocity,
                Some(&map),
                solve,
            )?;
            let n = times.len();
            (w, b, times, vec![false; n])
        }
    };
    let (w1, b, samples) = match options.parallel_cutoff {
        None => {
            let keep: Vec<usize> = (0..times.len()).filter(|&k| !slow[k]).collect();
            let (w, b) = select_rows(&base.base_columns(&w), &b, &keep);
            (w, b, keep.len())
        }
        Some(fc) => parallel_filter(
            &base.base_columns(&w),
            &b,
            &times,
            &slow,
            fc,
            options.decimation,
        )?,
    };
    let estimate = estimate(&w1, &b)?;
    let theta_nominal = structured_parameters(nominal, &LimbFrictions::default());
    let theta = base.complete(&estimate.values, &theta_nominal);
    Ok(Identification {
        base,
        estimate,
        theta,
        samples,
        consistency: None,
    })
}

/// [`DataOptions::parallel_cutoff`]: every column of `w` and `b` filtered
/// per task coordinate ([`zero_phase_lowpass`] at `cutoff` Hz), one
/// cutoff period dropped at each end (the filter's edges), then every
/// `decimation`-th sample's rows; returns them and the sample count.
fn parallel_filter(
    w: &Mat<Real>,
    b: &Mat<Real>,
    times: &[Real],
    slow: &[bool],
    cutoff: Real,
    decimation: usize,
) -> Result<(Mat<Real>, Mat<Real>, usize), IdentificationError> {
    let m = times.len();
    let h = if m > 1 {
        (times[m - 1] - times[0]) / (m - 1) as Real
    } else {
        0.0
    };
    if !(cutoff.is_finite() && cutoff > 0.0 && h > 0.0 && cutoff < 0.5 / h) {
        return Err(IdentificationError::Option("parallel_cutoff"));
    }
    let rate = 1.0 / h;
    let filtered = |column: &dyn Fn(usize) -> Real| -> [Vec<Real>; 3] {
        core::array::from_fn(|c| {
            let x: Vec<Real> = (0..m).map(|k| column(3 * k + c)).collect();
            zero_phase_lowpass(&x, cutoff, rate)
        })
    };
    let edge = (rate / cutoff).ceil() as usize;
    // Rows within one filter length of a slow sample are left out.
    let mut last_slow: Option<usize> = None;
    let mut near_slow = vec![false; m];
    for k in 0..m {
        if slow[k] {
            last_slow = Some(k);
        }
        near_slow[k] = last_slow.is_some_and(|j| k - j <= edge);
    }
    let mut next_slow: Option<usize> = None;
    for k in (0..m).rev() {
        if slow[k] {
            next_slow = Some(k);
        }
        near_slow[k] |= next_slow.is_some_and(|j| j - k <= edge);
    }
    let kept: Vec<usize> = (edge..m.saturating_sub(edge))
        .step_by(decimation)
        .filter(|&k| !near_slow[k])
        .collect();
    let mut wf = Mat::<Real>::zeros(3 * kept.len(), w.ncols());
    let mut bf = Mat::<Real>::zeros(3 * kept.len(), 1);
    for j in 0..w.ncols() {
        let col = filtered(&|i| w[(i, j)]);
        for (r, &k) in kept.iter().enumerate() {
            for c in 0..3 {
                wf[(3 * r + c, j)] = col[c][k];
            }
        }
    }
    let col = filtered(&|i| b[(i, 0)]);
    for (r, &k) in kept.iter().enumerate() {
        for c in 0..3 {
            bf[(3 * r + c, 0)] = col[c][k];
        }
    }
    Ok((wf, bf, kept.len()))
}

/// Samples at which a limb moves slower than `band` (m/s).
fn slow_samples(
    params: &Params,
    samples: &[MotionSample],
    band: Real,
) -> Result<Vec<bool>, IdentificationError> {
    if !(band.is_finite() && band >= 0.0) {
        return Err(IdentificationError::Option("min_rate"));
    }
    samples
        .iter()
        .map(|s| {
            let limbs =
                inverse_kinematics(params, &s.task).map_err(|e| IdentificationError::Sample {
                    t: s.t,
                    what: e.to_string(),
                })?;
            Ok((inverse_jacobian(&limbs) * s.rate)
                .iter()
                .any(|d| d.abs() < band))
        })
        .collect()
}

/// The 3-row blocks `keep` of `w` and `b`.
fn select_rows(w: &Mat<Real>, b: &Mat<Real>, keep: &[usize]) -> (Mat<Real>, Mat<Real>) {
    let wf = Mat::<Real>::from_fn(3 * keep.len(), w.ncols(), |i, j| {
        w[(3 * keep[i / 3] + i % 3, j)]
    });
    let bf = Mat::<Real>::from_fn(3 * keep.len(), 1, |i, _| b[(3 * keep[i / 3] + i % 3, 0)]);
    (wf, bf)
}

/// The standard π of a model as a `Vec` (for [`BaseParameters::base_values`]).
#[must_use]
pub fn standard_vec(pi: &ParamVector) -> Vec<Real> {
    pi.iter().copied().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use pm_core::friction::LimbFriction;
    use pm_core::regressor::standard_parameters;
    use rand_distr::Distribution;

    fn friction() -> LimbFrictions {
        [LimbFriction {
            viscous: 40.0,
            coulomb: 15.0,
            offset: 2.0,
        }; LIMBS]
    }

    #[test]
    fn base_regressor_reproduces_the_full_one_and_the_rank_is_reported() {
        let params = Params::paper();
        let base =
            BaseParameters::analyse(&params, None, standard_names(), 1e-3).expect("analysis");
        // A clear gap between the last kept and the first dropped pivot.
        let last = base.pivots[base.rank - 1];
        let next = base.pivots[base.rank];
        assert!(last > 1e-6 && next < 1e-12, "pivots {last:e} / {next:e}");
        // On fresh motions, Y π = Y_1 β for the true π and a random one.
        let (w, _) = stack(&params, &random_motions(50, 99), 1e-3, None).expect("stack");
        let w1 = base.base_columns(&w);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let random: Vec<Real> = (0..PARAMS).map(|_| rng.random_range(-1.0..1.0)).collect();
        for pi in [
            standard_vec(&standard_parameters(&params, &friction())),
            random,
        ] {
            let full = &w * Mat::<Real>::from_fn(PARAMS, 1, |i, _| pi[i]);
            let beta = base.base_values(&pi);
            let reduced = &w1 * Mat::<Real>::from_fn(base.rank, 1, |i, _| beta[i]);
            let err = (&full - &reduced).norm_max() / full.norm_max();
            assert!(err < 1e-9, "relative |Yπ − Y₁β| = {err:e}");
        }
        // The fixed lower sublimbs' masses enter nothing.
        let none = base.unidentifiable();
        for i in [1, 2, 3, 4] {
            assert!(none.contains(&format!("lower{i}.m").as_str()), "{none:?}");
        }
        assert!(base.rank < PARAMS);
    }

    #[test]
    fn structured_map_and_back_reproduce_the_model() {
        let params = Params::paper();
        let theta = structured_parameters(&params, &friction());
        let s = structured_map();
        let pi = standard_parameters(&params, &friction());
        // Every entry but the lower sublimbs' masses, which θ leaves out.
        let lower_masses = [1, 3, 5, 7].map(|b| b * pm_core::regressor::BODY_PARAMS);
        for p in (0..PARAMS).filter(|p| !lower_masses.contains(p)) {
            let v: Real = (0..STRUCTURED).map(|c| s[(p, c)] * theta[c]).sum();
            assert!((v - pi[p]).abs() < 1e-15, "π[{p}]");
        }
        let (back, fr) = params_from_structured(&theta, &params).expect("valid");
        let (a, b) = (back.values(), params.values());
        assert!((a.lower_com - b.lower_com).abs() < 1e-15);
        assert!((a.upper_com - b.upper_com).abs() < 1e-15);
        assert!((a.lower_inertia - b.lower_inertia).amax() < 1e-15);
        assert!((a.upper_inertia - b.upper_inertia).amax() < 1e-15);
        assert_eq!(fr, friction());
    }

    #[test]
    fn zero_phase_filter_passes_a_slow_sine_without_lag_and_kills_noise() {
        let rate = 1000.0;
        let x: Vec<Real> = (0..4000)
            .map(|k| {
                (2.0 * core::f64::consts::PI * 0.5 * k as Real / rate).sin()
                    + if k % 2 == 0 { 0.01 } else { -0.01 }
            })
            .collect();
        let y = zero_phase_lowpass(&x, 20.0, rate);
        for (k, yk) in y.iter().enumerate().take(3500).skip(500) {
            let clean = (2.0 * core::f64::consts::PI * 0.5 * k as Real / rate).sin();
            assert!((yk - clean).abs() < 1e-6, "k = {k}: {}", yk - clean);
        }
    }

    /// The σ estimate against Monte Carlo on a regression with a known
    /// answer: slowly varying regressors and AR(1) noise (φ = 0.9, white
    /// σ too small by √((1 + φ)/(1 − φ)) ≈ 4.4): the batch-means σ covers
    /// the truth within ±3σ about 99.7 % of the time, the white one does not.
    #[test]
    fn batch_means_sigma_covers_correlated_noise_and_the_white_one_does_not() {
        let (samples, params, runs) = (3000, 4, 200);
        let truth = [1.0, -2.0, 0.5, 3.0];
        let w = Mat::<Real>::from_fn(3 * samples, params, |i, j| {
            let t = (i / 3) as Real * 1e-3;
            let c = (i % 3) as Real;
            match j {
                0 => 1.0 + 0.1 * c,
                1 => libm::sin(2.0 * t + c),
                2 => libm::cos(3.1 * t + 0.5 * c),
                _ => libm::sin(0.7 * t) * (1.0 + c),
            }
        });
        let clean = &w * Mat::<Real>::from_fn(params, 1, |i, _| truth[i]);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut inside, mut inside_white, mut tau) = (0, 0, 0.0);
        for _ in 0..runs {
            let mut state = [0.0; 3];
            let b = Mat::<Real>::from_fn(3 * samples, 1, |i, _| {
                let n: Real = rand_distr::StandardNormal.sample(&mut rng);
                state[i % 3] = 0.9 * state[i % 3] + 0.01 * n;
                clean[(i, 0)] + state[i % 3]
            });
            let e = estimate(&w, &b).expect("estimate");
            tau += e.correlation_samples / runs as Real;
            for (j, t) in truth.iter().enumerate() {
                let err = (e.values[j] - t).abs();
                inside += usize::from(err <= 3.0 * e.std_dev[j]);
                inside_white += usize::from(err <= 3.0 * e.std_dev_white[j]);
            }
        }
        let total = (runs * params) as Real;
        let (cover, cover_white) = (inside as Real / total, inside_white as Real / total);
        eprintln!("coverage {cover:.3}, white {cover_white:.3}, τ {tau:.1} samples");
        // τ of AR(1): (1 + φ)/(1 − φ) = 19 samples.
        assert!((tau - 19.0).abs() < 4.0, "τ = {tau}");
        assert!(cover >= 0.97, "batch-means coverage {cover}");
        assert!(cover_white < 0.8, "white coverage {cover_white}");
    }

    #[test]
    fn exact_data_gives_the_true_base_parameters() {
        let params = Params::paper();
        let map = structured_map();
        let base =
            BaseParameters::analyse(&params, Some(&map), structured_names(), 1e-3).expect("ok");
        let theta = structured_parameters(&params, &friction());
        let pi = standard_parameters(&params, &friction());
        let mut samples = random_motions(200, 3);
        for s in &mut samples {
            let limbs = inverse_kinematics(&params, &s.task).expect("pose");
            let y = regressor(
                &limbs,
                &s.rate,
                &s.acceleration,
                &params.values().gravity,
                1e-3,
            )
            .expect("y");
            let f = y * pi;
            let j0 = inverse_jacobian(&limbs);
            s.forces = pm_core::distribution::minimum_norm(&j0, &f).expect("forces");
        }
        let (w, b) = stack(&params, &samples, 1e-3, Some(&map)).expect("stack");
        let est = estimate(&base.base_columns(&w), &b).expect("estimate");
        let truth = base.base_values(&theta);
        for (j, (e, t)) in est.values.iter().zip(&truth).enumerate() {
            assert!(
                (e - t).abs() <= 1e-8 * t.abs().max(1e-3),
                "{}: {e} vs {t}",
                base.describe(j)
            );
        }
    }

    /// The base set does not follow rounding (module docs, *Base
    /// parameters*): the stacked regressor perturbed at 1e-12 relative
    /// (far beyond any change of rounding in the regressor) or its rows
    /// reversed give the same independent and dependent parameters, for
    /// both parameterisations, and other random motions too for the
    /// structured one; where columns tie
    /// structurally (`lower.ixx` and `upper.ixx` enter only as their sum),
    /// the lower index is the independent one; and R is the QR factor of
    /// the pivoted columns (its diagonal against faer's unpivoted QR of them).
    #[test]
    fn base_set_is_structural_and_rounding_cannot_move_it() {
        let params = Params::paper();
        let map = structured_map();
        for (map, names) in [(Some(&map), structured_names()), (None, standard_names())] {
            let (w, _) = stack(&params, &random_motions(400, 1), 1e-3, map).expect("stack");
            let base = BaseParameters::from_stacked(&w, names.clone()).expect("base");
            eprintln!(
                "{} parameters: rank {}, tied within {:.1e}, the nearest untied {:.1e} below the largest",
                names.len(),
                base.rank,
                base.tie_spread,
                base.tie_gap
            );
            assert!(base.tie_spread < 1e-12, "{:e}", base.tie_spread);
            assert!(
                base.tie_gap > 1e3 * PIVOT_TIE_TOLERANCE,
                "{:e}",
                base.tie_gap
            );
            let mut rng = ChaCha8Rng::seed_from_u64(17);
            let perturbed = Mat::<Real>::from_fn(w.nrows(), w.ncols(), |i, j| {
                w[(i, j)] * (1.0 + 1e-12 * rng.random_range(-1.0..1.0))
            });
            let reversed =
                Mat::<Real>::from_fn(w.nrows(), w.ncols(), |i, j| w[(w.nrows() - 1 - i, j)]);
            let mut others = vec![perturbed, reversed];
            // Other motions choose the same set for the structured
            // parameterisation (what `identify` estimates); for the
            // standard π (rank 51 of 102) seed 2 or 3 chooses another,
            // equivalent one: there the fixed seed is what fixes the set.
            let seeds: &[u64] = if map.is_some() { &[2, 3] } else { &[] };
            for &seed in seeds {
                others.push(
                    stack(&params, &random_motions(400, seed), 1e-3, map)
                        .expect("stack")
                        .0,
                );
            }
            for other in &others {
                let b = BaseParameters::from_stacked(other, names.clone()).expect("base");
                assert_eq!(b.independent, base.independent);
                assert_eq!(b.dependent, base.dependent);
                assert!((&b.combination - &base.combination).norm_max() < 1e-6);
            }
            // The pivoted factorisation against faer's unpivoted QR of the
            // independent set: the volume the unit-norm columns span,
            // Π |R_jj|, does not depend on their order (R_00 = 1: every
            // column has unit norm, so the pivots are the |R_jj|).
            let scaled = Mat::<Real>::from_fn(w.nrows(), base.rank, |i, j| {
                let c = base.independent[j];
                w[(i, c)] / w.col(c).norm_l2()
            });
            let faer_r = scaled.qr().thin_R().to_owned();
            let theirs: Real = (0..base.rank).map(|j| faer_r[(j, j)].abs().ln()).sum();
            let ours: Real = base.pivots[..base.rank].iter().map(|x| x.ln()).sum();
            assert!(
                (ours - theirs).abs() <= 1e-9,
                "log-volume {ours} vs {theirs}"
            );
            let independent: Vec<&str> = base
                .independent
                .iter()
                .map(|&j| names[j].as_str())
                .collect();
            if map.is_some() {
                assert!(independent.contains(&"lower.ixx"), "{independent:?}");
                assert!(!independent.contains(&"upper.ixx"), "{independent:?}");
            }
        }
    }
}
