//! Kinematic calibration (issue 10): geometric errors — base and platform
//! joint positions and limb length offsets — from measured lengths and an
//! external pose measurement (vision sensor, laser tracker), by weighted
//! Levenberg–Marquardt with faer.
//!
//! ## Model
//! 28 parameters: `b_i` (base joint, `B-xyz`), `ᴬa_i` (platform joint,
//! `A-uvw`), and a length offset `o_i` per limb:
//! `d_i = |p + R ᴬa_i − b_i| + o_i` (SPEC §2 with per-joint geometry), the
//! pose `(p, R)` of the measured `X` (eq 1). Its Jacobian is analytic:
//! `∂d_i/∂b_i = −s_iᵀ`, `∂d_i/∂ᴬa_i = s_iᵀ R`, `∂d_i/∂o_i = 1`, and in the
//! task coordinates `∂d_i/∂X = s_iᵀ (J_vp − [R ᴬa_i]× J_wp)` (row i of
//! `J_0`, eq 3–4, with the calibrated joints).
//!
//! ## Joint axes: not parameters, and why
//! The directions of the joint axes (the RPU limbs' base R axes ∥ x, their U
//! joints' axes ∥ x and ∥ v, the SPR limbs' platform R axes ∥ v; SPEC §2)
//! do not enter this model, so a ±0.5° axis error is not a parameter here.
//! With the platform pose measured, each limb's length is the distance
//! between its two joint centres, whichever way the axes point: the
//! actuator's line runs through the R/S centre at the base and the U/R
//! centre at the platform (axes through the joint centre: the centre is a
//! point of both bodies it joins). An axis' direction decides only *which*
//! poses the mechanism can reach — the identities "limbs 1 and 3 stay in
//! x = 0, limbs 2 and 4 perpendicular to v" are its constraints. The external
//! measurement already gives the pose, so the constraint adds nothing to a
//! length; its column in the identification Jacobian is identically zero.
//! Seeing an axis error takes the parasitic motion it causes (`p_x ≠ 0`,
//! `R12 ≠ 0`; a 0.5° tilt of limb 1's R axis about z puts the platform
//! joint of eq-1 poses up to 4.5 mm off the limb's plane over the
//! calibration poses, a test shows), which the task coordinates
//! `X = [z, α, β]` of eq 1–2 discard: a full 6-D pose sensor and a constraint model (with this overconstrained
//! mechanism's joint compliance, since with a tilted axis the rigid
//! constraints no longer agree) would be needed. A misaligned sensor frame
//! (a small rotation of the whole base or platform frame) is a rigid motion
//! of all `b_i` (or all `ᴬa_i`) and is already inside the 28 parameters.
//!
//! ## Identifiability
//! The identification Jacobian at the nominal geometry is column-scaled and
//! factored by a column-pivoted QR (faer); its singular values are
//! reported. Parameters outside the numerical rank (`|R_jj|/|R_00| ≤ 1e-8`)
//! cannot be found from the data: they are named and kept at their nominal
//! values, and the others absorb them. Rank 24 of 28 for poses spread over
//! the workspace: `b1.x`, `b3.x` (limbs 1 and 3 stay in x = 0) and `a2.y`,
//! `a4.y` (limbs 2 and 4 stay perpendicular to v).
//!
//! ## Noise and weights
//! A measurement `k` has its lengths read with standard deviation `σ_d`
//! (an encoder of resolution q: `σ_d = q/√12`) and its pose with `σ_z`,
//! `σ_α = σ_β = σ_θ` ([`Noise`]). Linearised, the residual `d(X_k) − d_k`
//! then has covariance `C_k = σ_d² I + J_0 diag(σ_z², σ_θ², σ_θ²) J_0ᵀ`
//! (4×4: the pose error is shared by the four limbs); LM minimises
//! `Σ_k r_kᵀ C_k⁻¹ r_k` (each `C_k` at the estimate, by repeated passes; whitened by its
//! Cholesky factor). The estimate's covariance is `(J̃ᵀ J̃)⁻¹` of the
//! whitened Jacobian `J̃` on the identifiable columns; its diagonal gives
//! each parameter's σ, and `χ²/dof` of the whitened residual checks the
//! noise model (≈ 1 when it is right).
//!
//! ## What uses the calibrated geometry
//! [`Params`] holds one radius per joint square, so it cannot hold
//! per-joint centres or offsets: the controllers and the daemon keep the
//! params file's `[geometry]` radii. The calibrated joints live in the file's
//! `[calibration]` table (`crate::params_file`), and [`Geometry`] carries
//! its own lengths ([`Geometry::lengths`]) and forward kinematics
//! ([`Geometry::forward_kinematics`]), which `pm-sim calibrate` uses for its
//! before/after report ([`fk_errors`]).

use faer::Mat;
use faer::linalg::solvers::Solve;
use nalgebra::{Cholesky, Matrix4, Matrix4x3};
use pm_core::jacobian::platform_jacobian;
use pm_core::pose::{pose, task_from_rotation_height};
use pm_core::{JointVector, LIMBS, Mat3, Params, Real, TaskVector, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::plant::{Plant, SensorConfig, encoder_reading};
use crate::scenario::{Preset, plant_preset};

/// Number of geometric parameters.
pub const GEOMETRIC: usize = 7 * LIMBS;

/// Per-joint geometry (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Base joint centres `b_i` (m, `B-xyz`).
    pub base: [Vec3; LIMBS],
    /// Platform joint centres `ᴬa_i` (m, `A-uvw`).
    pub platform: [Vec3; LIMBS],
    /// Length offsets `o_i` (m).
    pub offsets: JointVector,
}

/// The lengths of a [`Geometry`] at a pose and their derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimbLengths {
    /// `d_i` (m).
    pub lengths: JointVector,
    /// `∂d_i/∂θ` (4 × 28, [`Geometry::to_array`] order).
    pub wrt_geometry: [[Real; GEOMETRIC]; LIMBS],
    /// `∂d_i/∂X` (4 × 3): `J_0` of this geometry (eq 3–4).
    pub wrt_task: Matrix4x3<Real>,
}

/// Why calibration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// A pose is invalid (eq 1) or a limb degenerate.
    #[error("measurement {0}: invalid pose or degenerate limb")]
    Pose(usize),
    /// Fewer equations than parameters, or no measurement.
    #[error("{0} measurements are too few")]
    TooFew(usize),
    /// A measured value is not finite.
    #[error("measurement {0}: a value is not finite")]
    NotFinite(usize),
    /// A noise level is negative or not finite.
    #[error("noise levels must be finite and non-negative")]
    Noise,
    /// Forward kinematics did not converge for a measurement.
    #[error("measurement {0}: forward kinematics did not converge")]
    ForwardKinematics(usize),
}

impl Geometry {
    /// The geometry of a model (SPEC §2 table), no offsets.
    #[must_use]
    pub fn nominal(params: &Params) -> Self {
        Self {
            base: *params.base_points(),
            platform: *params.platform_points(),
            offsets: JointVector::zeros(),
        }
    }

    /// The parameters as an array: `b_1..b_4`, `a_1..a_4`, `o`.
    #[must_use]
    pub fn to_array(&self) -> [Real; GEOMETRIC] {
        let mut v = [0.0; GEOMETRIC];
        for i in 0..LIMBS {
            v[3 * i..3 * i + 3].copy_from_slice(self.base[i].as_slice());
            v[3 * (LIMBS + i)..3 * (LIMBS + i) + 3].copy_from_slice(self.platform[i].as_slice());
            v[6 * LIMBS + i] = self.offsets[i];
        }
        v
    }

    /// The inverse of [`Self::to_array`].
    #[must_use]
    pub fn from_array(v: &[Real; GEOMETRIC]) -> Self {
        let at = |k: usize| Vec3::new(v[3 * k], v[3 * k + 1], v[3 * k + 2]);
        Self {
            base: core::array::from_fn(at),
            platform: core::array::from_fn(|i| at(LIMBS + i)),
            offsets: JointVector::from_fn(|i, _| v[6 * LIMBS + i]),
        }
    }

    /// [`Self::from_array`] of a slice; `None` unless it has [`GEOMETRIC`]
    /// entries.
    #[must_use]
    pub fn from_slice(v: &[Real]) -> Option<Self> {
        v.try_into().ok().map(Self::from_array)
    }

    /// Lengths at pose `x` and their Jacobians; `None` for an invalid pose
    /// or a degenerate limb.
    #[must_use]
    pub fn lengths(&self, x: &TaskVector) -> Option<LimbLengths> {
        let pose = pose(x).ok()?;
        let jp = platform_jacobian(&pose);
        let mut out = LimbLengths {
            lengths: JointVector::zeros(),
            wrt_geometry: [[0.0; GEOMETRIC]; LIMBS],
            wrt_task: Matrix4x3::zeros(),
        };
        for i in 0..LIMBS {
            let ra = pose.rotation * self.platform[i];
            let u = pose.position + ra - self.base[i];
            let n = u.norm();
            if !(n > 1e-9) {
                return None;
            }
            let s = u / n;
            out.lengths[i] = n + self.offsets[i];
            let sr = s.transpose() * pose.rotation;
            let jac = &mut out.wrt_geometry[i];
            for c in 0..3 {
                jac[3 * i + c] = -s[c];
                jac[3 * (LIMBS + i) + c] = sr[c];
            }
            jac[6 * LIMBS + i] = 1.0;
            let row = s.transpose() * (jp.linear - ra.cross_matrix() * jp.angular);
            out.wrt_task.set_row(i, &row);
        }
        Some(out)
    }

    /// Forward kinematics of this geometry: the `X` whose lengths fit
    /// `lengths` best in least squares, by Gauss–Newton from `initial`
    /// (at most 50 steps, until a step is below 1e-13); `None` if it fails
    /// (SPEC §3; for the nominal geometry the same solution as pm-core's
    /// `forward_kinematics`).
    #[must_use]
    pub fn forward_kinematics(
        &self,
        lengths: &JointVector,
        initial: &TaskVector,
    ) -> Option<TaskVector> {
        let mut x = *initial;
        for _ in 0..50 {
            let l = self.lengths(&x)?;
            let j = l.wrt_task;
            let step =
                Cholesky::new(j.transpose() * j)?.solve(&(j.transpose() * (l.lengths - lengths)));
            x -= step;
            if step.amax() < 1e-13 {
                return x.iter().all(|v| v.is_finite()).then_some(x);
            }
        }
        None
    }
}

/// Names of the 28 parameters, e.g. `b2.y`, `a4.z`, `o1`.
#[must_use]
pub fn geometric_names() -> Vec<String> {
    let mut names = Vec::with_capacity(GEOMETRIC);
    for kind in ["b", "a"] {
        for i in 1..=LIMBS {
            for c in ["x", "y", "z"] {
                names.push(format!("{kind}{i}.{c}"));
            }
        }
    }
    names.extend((1..=LIMBS).map(|i| format!("o{i}")));
    names
}

/// A measurement: the pose from the external sensor and the four lengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseMeasurement {
    /// Measured task coordinates.
    pub task: TaskVector,
    /// Measured limb lengths (m).
    pub lengths: JointVector,
}

/// Standard deviations of the measurements (module docs, "Noise and
/// weights").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// Of each measured length `σ_d` (m).
    pub length: Real,
    /// Of the measured height `σ_z` (m).
    pub height: Real,
    /// Of each measured angle `σ_θ` (rad).
    pub angle: Real,
}

/// Weights stay finite for exact data: `σ_d` is at least this (m).
const LENGTH_FLOOR: Real = 1e-12;

impl Noise {
    /// The noise of a plant's sensors: `σ_d = q/√12` of the encoder
    /// resolution q, the vision sensor's height and angle noise.
    #[must_use]
    pub fn of_sensors(sensors: &SensorConfig) -> Self {
        Self {
            length: sensors.encoder_resolution / Real::sqrt(12.0),
            height: sensors.vision_height_noise,
            angle: sensors.vision_angle_noise,
        }
    }

    /// The noise of a preset's sensors ([`Self::of_sensors`]).
    #[must_use]
    pub fn of_preset(preset: Preset) -> Self {
        Self::of_sensors(&plant_preset(preset, Params::paper(), 0).sensors)
    }

    fn valid(&self) -> bool {
        [self.length, self.height, self.angle]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0)
    }

    /// `L⁻¹` of the Cholesky factor of `C_k` (module docs) for a pose
    /// Jacobian `j`.
    fn whitening(&self, j: &Matrix4x3<Real>) -> Option<Matrix4<Real>> {
        let sd = self.length.max(LENGTH_FLOOR);
        let pose = Mat3::from_diagonal(&Vec3::new(
            self.height * self.height,
            self.angle * self.angle,
            self.angle * self.angle,
        ));
        let c = Matrix4::identity() * (sd * sd) + j * pose * j.transpose();
        Cholesky::new(c)?.l().try_inverse()
    }
}

/// The result of [`calibrate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The calibrated geometry.
    pub geometry: Geometry,
    /// Standard deviation of each parameter ([`Geometry::to_array`] order);
    /// `None` for the unidentifiable ones.
    pub std_dev: Vec<Option<Real>>,
    /// Singular values of the column-scaled identification Jacobian at the
    /// nominal geometry, largest first.
    pub singular_values: Vec<Real>,
    /// Numerical rank.
    pub rank: usize,
    /// Parameters that cannot be found from the data (kept nominal).
    pub unidentifiable: Vec<String>,
    /// RMS length residual before and after (m).
    pub residual_rms: (Real, Real),
    /// `χ²/dof` of the whitened residual at the solution.
    pub chi2_dof: Real,
    /// LM iterations.
    pub iterations: usize,
    /// Measurements used.
    pub measurements: usize,
}

impl Calibration {
    /// A markdown table: parameter, nominal, estimate, σ (m), identifiable.
    #[must_use]
    pub fn table(&self, nominal: &Geometry) -> String {
        let mut out = String::from(
            "| parameter | nominal (m) | estimate (m) | σ (m) | identifiable |\n|---|---|---|---|---|\n",
        );
        let rows = geometric_names()
            .into_iter()
            .zip(nominal.to_array())
            .zip(self.geometry.to_array())
            .zip(&self.std_dev);
        for (((name, n), e), s) in rows {
            let (sigma, yes) = s.map_or(("—".to_owned(), "no"), |s| (format!("{s:.2e}"), "yes"));
            out += &format!("| {name} | {n:+.9} | {e:+.9} | {sigma} | {yes} |\n");
        }
        out
    }
}

/// The stacked whitened Jacobian and residual, and the raw residual.
struct Stacked {
    jacobian: Mat<Real>,
    whitened: Vec<Real>,
    raw: Vec<Real>,
}

fn stacked(
    geometry: &Geometry,
    data: &[PoseMeasurement],
    whiten: &[Matrix4<Real>],
) -> Result<Stacked, CalibrationError> {
    let mut jac = Mat::<Real>::zeros(LIMBS * data.len(), GEOMETRIC);
    let mut r = vec![0.0; LIMBS * data.len()];
    let mut raw = vec![0.0; LIMBS * data.len()];
    for (k, (m, w)) in data.iter().zip(whiten).enumerate() {
        let l = geometry.lengths(&m.task).ok_or(CalibrationError::Pose(k))?;
        let e = l.lengths - m.lengths;
        let we = w * e;
        for i in 0..LIMBS {
            raw[LIMBS * k + i] = e[i];
            r[LIMBS * k + i] = we[i];
            for c in 0..GEOMETRIC {
                jac[(LIMBS * k + i, c)] =
                    (0..LIMBS).map(|q| w[(i, q)] * l.wrt_geometry[q][c]).sum();
            }
        }
    }
    Ok(Stacked {
        jacobian: jac,
        whitened: r,
        raw,
    })
}

fn rms(r: &[Real]) -> Real {
    (r.iter().map(|v| v * v).sum::<Real>() / r.len().max(1) as Real).sqrt()
}

fn sum_sq(r: &[Real]) -> Real {
    r.iter().map(|v| v * v).sum()
}

/// Column-pivoted QR of the column-scaled `j`: singular values, rank and
/// the pivot order (module docs, "Identifiability").
fn identifiability(j: &Mat<Real>) -> (Vec<Real>, usize, Vec<usize>) {
    let n = j.nrows();
    // Columns that vanish to rounding (e.g. `a2.y`: the SPR limbs stay
    // perpendicular to v) keep scale 1, so they pivot last.
    let raw: Vec<Real> = (0..GEOMETRIC).map(|c| j.col(c).norm_l2()).collect();
    let largest = raw.iter().copied().fold(0.0, Real::max);
    let norms: Vec<Real> = raw
        .iter()
        .map(|&x| if x > 1e-10 * largest { x } else { 1.0 })
        .collect();
    let scaled = Mat::<Real>::from_fn(n, GEOMETRIC, |i, c| j[(i, c)] / norms[c]);
    let singular_values = scaled.singular_values().unwrap_or_default();
    let qr = scaled.col_piv_qr();
    let rr = qr.thin_R();
    let perm = qr.P().arrays().0.to_vec();
    let r00 = rr[(0, 0)].abs().max(Real::MIN_POSITIVE);
    let rank = (0..GEOMETRIC)
        .take_while(|&c| rr[(c, c)].abs() / r00 > 1e-8)
        .count();
    (singular_values, rank, perm)
}

/// Weighting passes of [`calibrate`] at most.
const WEIGHT_PASSES: usize = 4;

/// The whitening `L⁻¹` of every measurement at `geometry`.
fn whitening(
    geometry: &Geometry,
    data: &[PoseMeasurement],
    noise: &Noise,
) -> Result<Vec<Matrix4<Real>>, CalibrationError> {
    data.iter()
        .enumerate()
        .map(|(k, m)| {
            geometry
                .lengths(&m.task)
                .and_then(|l| noise.whitening(&l.wrt_task))
                .ok_or(CalibrationError::Pose(k))
        })
        .collect()
}

/// Levenberg–Marquardt (Marquardt scaling) on the parameters `free` of
/// `theta` for fixed weights: at most 50 iterations, until a step is below
/// 1e-14 m. Returns the iterations.
fn levenberg_marquardt(
    theta: &mut [Real; GEOMETRIC],
    data: &[PoseMeasurement],
    whiten: &[Matrix4<Real>],
    free: &[usize],
) -> Result<usize, CalibrationError> {
    let rank = free.len();
    let n = LIMBS * data.len();
    let mut r = stacked(&Geometry::from_array(theta), data, whiten)?.whitened;
    let mut cost = sum_sq(&r);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for _ in 0..50 {
        iterations += 1;
        let j = stacked(&Geometry::from_array(theta), data, whiten)?.jacobian;
        let jf = Mat::<Real>::from_fn(n, rank, |i, c| j[(i, free[c])]);
        let jtj = jf.transpose() * &jf;
        let jtr = jf.transpose() * Mat::<Real>::from_fn(n, 1, |i, _| r[i]);
        let damped = Mat::<Real>::from_fn(rank, rank, |a, b| {
            jtj[(a, b)] + if a == b { lambda * jtj[(a, a)] } else { 0.0 }
        });
        let Ok(chol) = damped.llt(faer::Side::Lower) else {
            lambda *= 10.0;
            continue;
        };
        let step = chol.solve(&jtr);
        let mut trial = *theta;
        for (c, &p) in free.iter().enumerate() {
            trial[p] -= step[(c, 0)];
        }
        let r_trial = stacked(&Geometry::from_array(&trial), data, whiten)?.whitened;
        let c_trial = sum_sq(&r_trial);
        let size = (0..rank).map(|c| step[(c, 0)].abs()).fold(0.0, Real::max);
        if c_trial <= cost {
            *theta = trial;
            r = r_trial;
            cost = c_trial;
            lambda = (lambda / 10.0).max(1e-12);
        } else {
            lambda *= 10.0;
        }
        if size < 1e-14 {
            break;
        }
    }
    Ok(iterations)
}

/// Calibrates the geometry of a machine designed as `design` from `data`
/// with measurement noise `noise`, starting at `start` (the design's
/// [`Geometry::nominal`], or an earlier calibration; module docs):
/// identifiability by column-pivoted QR at the design geometry, where the
/// unidentifiable columns vanish exactly (an earlier estimate's millimetres
/// would make them small but not zero, and column scaling would then pass
/// them off as identifiable), then weighted Levenberg–Marquardt on the
/// identifiable parameters from `start` (at most 50 iterations, step below
/// 1e-14 m); the others keep their `start` values. The weights `C_k` are
/// those of the estimate: each pass recomputes them at the previous pass'
/// result, until it moves less than 1e-12 m (at most 4 passes), so the
/// result does not depend on `start`.
///
/// # Errors
/// [`CalibrationError`] for too few measurements, a non-finite value, bad
/// noise levels or an invalid pose.
pub fn calibrate(
    design: &Params,
    start: &Geometry,
    data: &[PoseMeasurement],
    noise: &Noise,
) -> Result<Calibration, CalibrationError> {
    if !noise.valid() {
        return Err(CalibrationError::Noise);
    }
    if let Some(k) = data.iter().position(|m| {
        m.task
            .iter()
            .chain(m.lengths.iter())
            .any(|v| !v.is_finite())
    }) {
        return Err(CalibrationError::NotFinite(k));
    }
    if LIMBS * data.len() < GEOMETRIC {
        return Err(CalibrationError::TooFew(data.len()));
    }
    let unit = vec![Matrix4::identity(); data.len()];
    let j_design = stacked(&Geometry::nominal(design), data, &unit)?.jacobian;
    let (singular_values, rank, perm) = identifiability(&j_design);
    let n = j_design.nrows();
    let free = perm[..rank].to_vec();
    let names = geometric_names();
    let unidentifiable = perm[rank..].iter().map(|&j| names[j].clone()).collect();
    let raw0 = stacked(start, data, &unit)?.raw;
    let mut theta = start.to_array();
    let mut iterations = 0;
    let mut whiten = Vec::new();
    for _ in 0..WEIGHT_PASSES {
        whiten = whitening(&Geometry::from_array(&theta), data, noise)?;
        let before = theta;
        iterations += levenberg_marquardt(&mut theta, data, &whiten, &free)?;
        let moved = theta
            .iter()
            .zip(before)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, Real::max);
        if moved < 1e-12 {
            break;
        }
    }
    let sub = |j: &Mat<Real>| Mat::<Real>::from_fn(n, rank, |i, c| j[(i, free[c])]);
    let geometry = Geometry::from_array(&theta);
    let Stacked {
        jacobian: j,
        whitened: r,
        raw,
    } = stacked(&geometry, data, &whiten)?;
    let cost = sum_sq(&r);
    let jf = sub(&j);
    let mut std_dev = vec![None; GEOMETRIC];
    if let Ok(chol) = (jf.transpose() * &jf).llt(faer::Side::Lower) {
        let cov = chol.solve(Mat::<Real>::identity(rank, rank));
        for (c, &p) in free.iter().enumerate() {
            std_dev[p] = Some(cov[(c, c)].max(0.0).sqrt());
        }
    }
    Ok(Calibration {
        geometry,
        std_dev,
        singular_values,
        rank,
        unidentifiable,
        residual_rms: (rms(&raw0), rms(&raw)),
        chi2_dof: cost / (n - rank).max(1) as Real,
        iterations,
        measurements: data.len(),
    })
}

/// Forward-kinematics pose error of a geometry over measurements: RMS and
/// largest `|X_fk − X|` per task coordinate (m, rad, rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkErrors {
    /// RMS per coordinate.
    pub rms: TaskVector,
    /// Largest per coordinate.
    pub max: TaskVector,
}

/// FK of `geometry` from each measurement's lengths, started at its
/// measured pose, against that pose ([`FkErrors`]): on held-out poses, the
/// model's error after (calibrated) or before (nominal) calibration.
///
/// # Errors
/// [`CalibrationError::TooFew`] for no measurement;
/// [`CalibrationError::ForwardKinematics`] where FK fails.
pub fn fk_errors(
    geometry: &Geometry,
    data: &[PoseMeasurement],
) -> Result<FkErrors, CalibrationError> {
    if data.is_empty() {
        return Err(CalibrationError::TooFew(0));
    }
    let mut sq = TaskVector::zeros();
    let mut max = TaskVector::zeros();
    for (k, m) in data.iter().enumerate() {
        let x = geometry
            .forward_kinematics(&m.lengths, &m.task)
            .ok_or(CalibrationError::ForwardKinematics(k))?;
        let e = (x - m.task).abs();
        sq += e.component_mul(&e);
        max = max.sup(&e);
    }
    Ok(FkErrors {
        rms: (sq / data.len() as Real).map(Real::sqrt),
        max,
    })
}

/// `count` seeded poses spread over the workspace used for calibration:
/// `z ∈ [0.6, 0.8]` m, `α, β ∈ [−0.5, 0.5]` rad.
#[must_use]
pub fn calibration_poses(count: usize, seed: u64) -> Vec<TaskVector> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            TaskVector::new(
                rng.random_range(0.6..0.8),
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
            )
        })
        .collect()
}

/// `nominal` with a seeded error uniform in `±amplitude` (m) on every
/// parameter except those named in `keep` (no error for an amplitude that
/// is not finite and positive).
#[must_use]
pub fn perturbed(nominal: &Geometry, amplitude: Real, seed: u64, keep: &[&str]) -> Geometry {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut v = nominal.to_array();
    for (p, name) in v.iter_mut().zip(geometric_names()) {
        let e = if amplitude > 0.0 && amplitude.is_finite() {
            rng.random_range(-amplitude..amplitude)
        } else {
            0.0
        };
        if !keep.contains(&name.as_str()) {
            *p += e;
        }
    }
    Geometry::from_array(&v)
}

/// What a machine of geometry `truth` measures at `poses` with the sensors
/// of `preset` (seeded by `seed`): each length read by the encoder
/// ([`encoder_reading`]) and the pose by the plant's vision sensor
/// ([`Plant::measure`]: `R` perturbed, height with noise), turned into `X`
/// by eq 2.
///
/// # Errors
/// [`CalibrationError::Pose`] for a pose the plant or `truth` rejects.
pub fn simulate(
    truth: &Geometry,
    poses: &[TaskVector],
    preset: Preset,
    seed: u64,
) -> Result<Vec<PoseMeasurement>, CalibrationError> {
    poses
        .iter()
        .enumerate()
        .map(|(k, x)| {
            let config = plant_preset(preset, Params::paper(), seed.wrapping_add(k as u64));
            let sensors = config.sensors;
            let mut plant = Plant::new(config, x, &JointVector::zeros())
                .map_err(|_| CalibrationError::Pose(k))?;
            let vision = plant
                .measure()
                .ok()
                .and_then(|m| m.vision)
                .ok_or(CalibrationError::Pose(k))?;
            let tolerance = 10.0 * sensors.vision_angle_noise + 1e-9;
            let task = task_from_rotation_height(&vision.rotation, vision.height, tolerance)
                .map_err(|_| CalibrationError::Pose(k))?;
            let lengths = truth.lengths(x).ok_or(CalibrationError::Pose(k))?.lengths;
            Ok(PoseMeasurement {
                task,
                lengths: encoder_reading(&lengths, sensors.encoder_resolution),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use pm_core::forward_kinematics::{FkOptions, forward_kinematics};

    /// The four parameters the data cannot see (module docs).
    const BLIND: [&str; 4] = ["b1.x", "b3.x", "a2.y", "a4.y"];

    #[test]
    fn nominal_geometry_reproduces_inverse_kinematics_and_its_jacobians() {
        let params = Params::paper();
        let g = Geometry::nominal(&params);
        let truth = perturbed(&g, 1e-3, 5, &[]);
        for x in calibration_poses(50, 2) {
            let ik = pm_core::inverse_kinematics::inverse_kinematics(&params, &x).expect("ik");
            let l = g.lengths(&x).expect("lengths");
            assert!((l.lengths - ik.lengths).amax() < 1e-14);
            let v = truth.to_array();
            let lt = truth.lengths(&x).expect("lengths");
            let h = 1e-6;
            for p in 0..GEOMETRIC {
                let (mut up, mut dn) = (v, v);
                up[p] += h;
                dn[p] -= h;
                let at =
                    |w: &[Real; GEOMETRIC]| Geometry::from_array(w).lengths(&x).expect("±").lengths;
                let fd = (at(&up) - at(&dn)) / (2.0 * h);
                for i in 0..LIMBS {
                    assert!((fd[i] - lt.wrt_geometry[i][p]).abs() < 1e-8, "∂d{i}/∂{p}");
                }
            }
            for c in 0..3 {
                let mut e = TaskVector::zeros();
                e[c] = h;
                let fd = (truth.lengths(&(x + e)).expect("+").lengths
                    - truth.lengths(&(x - e)).expect("-").lengths)
                    / (2.0 * h);
                assert!((fd - lt.wrt_task.column(c)).amax() < 1e-8, "∂d/∂X{c}");
            }
        }
    }

    /// The joint-axes argument of the module docs, in numbers: limb 1's
    /// base R joint keeps it in the plane through `b_1` normal to its axis.
    /// With the axis ∥ x every eq-1 pose satisfies that; tilted by 0.5°
    /// about z, eq-1 poses leave the platform joint millimetres off the
    /// plane: an axis error moves the reachable poses (what a 6-D pose
    /// sensor would see), while the length stays `|p + R a_1 − b_1|`.
    #[test]
    fn a_tilted_joint_axis_changes_the_reachable_poses_not_the_length_model() {
        let params = Params::paper();
        let g = Geometry::nominal(&params);
        let tilt = 0.5_f64.to_radians();
        let axes = [Vec3::x(), Vec3::new(tilt.cos(), tilt.sin(), 0.0)];
        let off_plane = axes.map(|n| {
            calibration_poses(200, 6)
                .iter()
                .map(|x| {
                    let p = pose(x).expect("pose");
                    (p.position + p.rotation * g.platform[0] - g.base[0])
                        .dot(&n)
                        .abs()
                })
                .fold(0.0, Real::max)
        });
        assert!(off_plane[0] < 1e-15, "nominal axis: {:e}", off_plane[0]);
        assert!(off_plane[1] > 5e-4, "tilted axis: {:e}", off_plane[1]);
        eprintln!(
            "0.5° tilt of limb 1's R axis: up to {:.2e} m off its plane",
            off_plane[1]
        );
    }

    #[test]
    fn forward_kinematics_inverts_the_lengths_and_agrees_with_pm_core() {
        let params = Params::paper();
        let nominal = Geometry::nominal(&params);
        let truth = perturbed(&nominal, 1e-3, 9, &[]);
        let home = TaskVector::new(0.7, 0.0, 0.0);
        for x in calibration_poses(40, 3) {
            let d = truth.lengths(&x).expect("d").lengths;
            let back = truth.forward_kinematics(&d, &home).expect("fk");
            assert!((back - x).amax() < 1e-12, "{back} vs {x}");
            // Inconsistent lengths (a perturbed machine read by the nominal
            // model): the least-squares solution of pm-core's FK.
            let ours = nominal.forward_kinematics(&d, &home).expect("fk");
            let options = FkOptions {
                residual_tolerance: 1.0,
                ..FkOptions::default()
            };
            let core = forward_kinematics(&params, &d, &home, &options).expect("core fk");
            // Residuals of a millimetre: pm-core stopped short of the
            // solution (1.8e-10 apart) until its step acceptance allowed for
            // the rounding of |r|²; both now meet to 1e-13.
            assert!(
                (ours - core.task()).amax() < 1e-12,
                "{ours} vs {}",
                core.task()
            );
        }
    }

    #[test]
    fn seeded_millimetre_errors_are_recovered_to_1e_8_m() {
        let params = Params::paper();
        let nominal = Geometry::nominal(&params);
        // ±1 mm on every parameter except the four the data cannot see to
        // first order (asserted below).
        let truth = perturbed(&nominal, 1e-3, 11, &BLIND);
        let data = simulate(&truth, &calibration_poses(60, 12), Preset::Ideal, 0).expect("data");
        let cal = calibrate(&params, &nominal, &data, &Noise::of_preset(Preset::Ideal))
            .expect("calibrate");
        let mut found = cal.unidentifiable.clone();
        found.sort();
        let mut expected = BLIND.map(String::from).to_vec();
        expected.sort();
        assert_eq!(found, expected);
        assert_eq!(cal.rank, GEOMETRIC - 4);
        assert!(cal.residual_rms.0 > 1e-4, "the errors are visible");
        assert!(cal.residual_rms.1 < 1e-10, "{:?}", cal.residual_rms);
        // Held-out poses: the calibrated model predicts the true lengths.
        let fresh = calibration_poses(100, 13);
        let worst = fresh
            .iter()
            .map(|x| {
                (cal.geometry.lengths(x).expect("c").lengths - truth.lengths(x).expect("t").lengths)
                    .amax()
            })
            .fold(0.0, Real::max);
        assert!(worst < 1e-8, "held-out length error {worst:e}");
        // The parameters themselves.
        let err = cal
            .geometry
            .to_array()
            .iter()
            .zip(truth.to_array())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, Real::max);
        assert!(err < 1e-8, "parameter error {err:e}");
        for (name, s) in geometric_names().iter().zip(&cal.std_dev) {
            assert_eq!(s.is_none(), BLIND.contains(&name.as_str()), "{name}");
        }
        eprintln!(
            "calibration: rank {} of {GEOMETRIC}, singular values {:.2e}..{:.2e} (identifiable), unidentifiable {:?}, residual {:.2e} -> {:.2e} m, held-out {worst:.2e} m, parameters {err:.2e} m",
            cal.rank,
            cal.singular_values.first().copied().unwrap_or(0.0),
            cal.singular_values[cal.rank - 1],
            cal.unidentifiable,
            cal.residual_rms.0,
            cal.residual_rms.1
        );
    }

    #[test]
    fn realistic_noise_calibration_beats_the_nominal_model_on_held_out_poses() {
        let params = Params::paper();
        let nominal = Geometry::nominal(&params);
        let truth = perturbed(&nominal, 1e-3, 21, &BLIND);
        let noise = Noise::of_preset(Preset::Realistic);
        let data =
            simulate(&truth, &calibration_poses(200, 22), Preset::Realistic, 100).expect("data");
        let cal = calibrate(&params, &nominal, &data, &noise).expect("calibrate");
        assert_eq!(cal.rank, GEOMETRIC - 4);
        // The noise model fits: χ²/dof near 1.
        assert!(
            (0.7..1.4).contains(&cal.chi2_dof),
            "χ²/dof {}",
            cal.chi2_dof
        );
        // Each estimate within 4σ of the truth, and the σ small.
        let names = geometric_names();
        let mut worst_z: Real = 0.0;
        for ((name, s), (e, t)) in names
            .iter()
            .zip(&cal.std_dev)
            .zip(cal.geometry.to_array().iter().zip(truth.to_array()))
        {
            if let Some(s) = s {
                assert!(*s < 1e-4, "{name}: σ {s:e}");
                worst_z = worst_z.max((e - t).abs() / s);
            }
        }
        assert!(worst_z < 4.0, "worst |error|/σ {worst_z}");
        // The weights are the estimate's: a fit started there stays there.
        let again = calibrate(&params, &cal.geometry, &data, &noise).expect("again");
        let moved = again
            .geometry
            .to_array()
            .iter()
            .zip(cal.geometry.to_array())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, Real::max);
        assert!(moved < 1e-9, "restart moved {moved:e}");
        // Held-out poses: true poses, lengths read by the encoder.
        let held: Vec<_> = simulate(&truth, &calibration_poses(100, 23), Preset::Realistic, 500)
            .expect("held")
            .iter()
            .zip(calibration_poses(100, 23))
            .map(|(m, x)| PoseMeasurement {
                task: x,
                lengths: m.lengths,
            })
            .collect();
        let before = fk_errors(&nominal, &held).expect("before");
        let after = fk_errors(&cal.geometry, &held).expect("after");
        for c in 0..3 {
            assert!(
                after.rms[c] * 10.0 < before.rms[c],
                "coordinate {c}: {before:?} vs {after:?}"
            );
            assert!(
                after.max[c] * 5.0 < before.max[c],
                "coordinate {c}: {before:?} vs {after:?}"
            );
        }
        eprintln!(
            "noisy calibration: χ²/dof {:.3}, worst |e|/σ {worst_z:.2}, σ {:.2e}..{:.2e} m, FK RMS before {:.3e} m {:.3e} {:.3e} rad, after {:.3e} m {:.3e} {:.3e} rad; max before {:.3e} {:.3e} {:.3e}, after {:.3e} {:.3e} {:.3e}",
            cal.chi2_dof,
            cal.std_dev
                .iter()
                .flatten()
                .copied()
                .fold(Real::INFINITY, Real::min),
            cal.std_dev.iter().flatten().copied().fold(0.0, Real::max),
            before.rms[0],
            before.rms[1],
            before.rms[2],
            after.rms[0],
            after.rms[1],
            after.rms[2],
            before.max[0],
            before.max[1],
            before.max[2],
            after.max[0],
            after.max[1],
            after.max[2],
        );
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let params = Params::paper();
        let nominal = Geometry::nominal(&params);
        let mut data =
            simulate(&nominal, &calibration_poses(10, 1), Preset::Ideal, 0).expect("data");
        let noise = Noise::of_preset(Preset::Realistic);
        assert_eq!(
            calibrate(&params, &nominal, &data[..6], &noise),
            Err(CalibrationError::TooFew(6))
        );
        let bad = Noise {
            height: -1.0,
            ..noise
        };
        assert_eq!(
            calibrate(&params, &nominal, &data, &bad),
            Err(CalibrationError::Noise)
        );
        data[3].lengths[2] = Real::NAN;
        assert_eq!(
            calibrate(&params, &nominal, &data, &noise),
            Err(CalibrationError::NotFinite(3))
        );
        data[3].lengths[2] = 0.7;
        data[4].task[1] = 2.0; // |α| beyond the valid range of eq 1
        assert_eq!(
            calibrate(&params, &nominal, &data, &noise),
            Err(CalibrationError::Pose(4))
        );
        assert_eq!(fk_errors(&nominal, &[]), Err(CalibrationError::TooFew(0)));
    }
}
