//! Kinematic calibration (issue 10): geometric errors — base and platform
//! joint positions and limb length offsets — from measured lengths and an
//! external pose measurement (vision sensor, laser tracker), by
//! Levenberg–Marquardt with faer.
//!
//! ## Model
//! 28 parameters: `b_i` (base joint, `B-xyz`), `ᴬa_i` (platform joint,
//! `A-uvw`), and a length offset `o_i` per limb:
//! `d_i = |p + R ᴬa_i − b_i| + o_i` (SPEC §2 with per-joint geometry), the
//! pose `(p, R)` of the measured `X` (eq 1). Its Jacobian is analytic:
//! `∂d_i/∂b_i = −s_iᵀ`, `∂d_i/∂ᴬa_i = s_iᵀ R`, `∂d_i/∂o_i = 1`.
//!
//! ## Identifiability
//! The identification Jacobian at the nominal geometry is column-scaled and
//! factored by a column-pivoted QR (faer); its singular values are
//! reported. Parameters outside the numerical rank (`|R_jj|/|R_00| ≤ 1e-8`)
//! cannot be found from the data: they are named and kept at their nominal
//! values, and the others absorb them.

use faer::Mat;
use pm_core::pose::pose;
use pm_core::{JointVector, LIMBS, Params, Real, TaskVector, Vec3};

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

/// Why calibration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// A pose is invalid (eq 1) or a limb degenerate.
    #[error("measurement {0}: invalid pose or degenerate limb")]
    Pose(usize),
    /// Fewer equations than parameters, or no measurement.
    #[error("{0} measurements are too few")]
    TooFew(usize),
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

    /// The parameters as a vector: `b_1..b_4`, `a_1..a_4`, `o`.
    #[must_use]
    pub fn to_vec(&self) -> Vec<Real> {
        let mut v = Vec::with_capacity(GEOMETRIC);
        self.base.iter().for_each(|b| v.extend(b.iter()));
        self.platform.iter().for_each(|a| v.extend(a.iter()));
        v.extend(self.offsets.iter());
        v
    }

    /// The inverse of [`Self::to_vec`] (`v` has [`GEOMETRIC`] entries).
    #[must_use]
    pub fn from_slice(v: &[Real]) -> Self {
        let at = |k: usize| Vec3::new(v[3 * k], v[3 * k + 1], v[3 * k + 2]);
        Self {
            base: core::array::from_fn(at),
            platform: core::array::from_fn(|i| at(LIMBS + i)),
            offsets: JointVector::from_fn(|i, _| v[6 * LIMBS + i]),
        }
    }

    /// Lengths at pose `x` and their Jacobian rows (4 × 28) in
    /// [`Self::to_vec`] order; `None` for an invalid pose.
    #[must_use]
    pub fn lengths(&self, x: &TaskVector) -> Option<(JointVector, [[Real; GEOMETRIC]; LIMBS])> {
        let pose = pose(x).ok()?;
        let mut d = JointVector::zeros();
        let mut jac = [[0.0; GEOMETRIC]; LIMBS];
        for i in 0..LIMBS {
            let u = pose.position + pose.rotation * self.platform[i] - self.base[i];
            let n = u.norm();
            if !(n > 1e-9) {
                return None;
            }
            let s = u / n;
            d[i] = n + self.offsets[i];
            let sr = s.transpose() * pose.rotation;
            for c in 0..3 {
                jac[i][3 * i + c] = -s[c];
                jac[i][3 * (LIMBS + i) + c] = sr[c];
            }
            jac[i][6 * LIMBS + i] = 1.0;
        }
        Some((d, jac))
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

/// The result of [`calibrate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The calibrated geometry.
    pub geometry: Geometry,
    /// Singular values of the column-scaled identification Jacobian at the
    /// nominal geometry, largest first.
    pub singular_values: Vec<Real>,
    /// Numerical rank.
    pub rank: usize,
    /// Parameters that cannot be found from the data (kept nominal).
    pub unidentifiable: Vec<String>,
    /// RMS length residual before and after (m).
    pub residual_rms: (Real, Real),
    /// LM iterations.
    pub iterations: usize,
}

fn stacked(
    geometry: &Geometry,
    data: &[PoseMeasurement],
) -> Result<(Mat<Real>, Vec<Real>), CalibrationError> {
    let mut jac = Mat::<Real>::zeros(LIMBS * data.len(), GEOMETRIC);
    let mut r = vec![0.0; LIMBS * data.len()];
    for (k, m) in data.iter().enumerate() {
        let (d, j) = geometry.lengths(&m.task).ok_or(CalibrationError::Pose(k))?;
        for i in 0..LIMBS {
            r[LIMBS * k + i] = d[i] - m.lengths[i];
            for (c, v) in j[i].iter().enumerate() {
                jac[(LIMBS * k + i, c)] = *v;
            }
        }
    }
    Ok((jac, r))
}

fn rms(r: &[Real]) -> Real {
    (r.iter().map(|v| v * v).sum::<Real>() / r.len().max(1) as Real).sqrt()
}

/// Calibrates the geometry from `data`, starting at `nominal` (module docs):
/// identifiability by column-pivoted QR, then Levenberg–Marquardt on the
/// identifiable parameters (at most 50 iterations, step below 1e-14 m).
///
/// # Errors
/// [`CalibrationError`] for too few measurements or an invalid pose.
pub fn calibrate(
    nominal: &Geometry,
    data: &[PoseMeasurement],
) -> Result<Calibration, CalibrationError> {
    if LIMBS * data.len() < GEOMETRIC {
        return Err(CalibrationError::TooFew(data.len()));
    }
    let (j0, r0) = stacked(nominal, data)?;
    let n = j0.nrows();
    // Columns that vanish to rounding (e.g. `a2.y`: the SPR limbs stay
    // perpendicular to v) keep scale 1, so they pivot last.
    let raw: Vec<Real> = (0..GEOMETRIC).map(|c| j0.col(c).norm_l2()).collect();
    let largest = raw.iter().copied().fold(0.0, Real::max);
    let norms: Vec<Real> = raw
        .iter()
        .map(|&x| if x > 1e-10 * largest { x } else { 1.0 })
        .collect();
    let scaled = Mat::<Real>::from_fn(n, GEOMETRIC, |i, j| j0[(i, j)] / norms[j]);
    let singular_values = scaled.singular_values().unwrap_or_default();
    let qr = scaled.col_piv_qr();
    let rr = qr.thin_R();
    let perm = qr.P().arrays().0.to_vec();
    let r00 = rr[(0, 0)].abs().max(Real::MIN_POSITIVE);
    let rank = (0..GEOMETRIC)
        .take_while(|&j| rr[(j, j)].abs() / r00 > 1e-8)
        .count();
    let free = perm[..rank].to_vec();
    let names = geometric_names();
    let unidentifiable = perm[rank..].iter().map(|&j| names[j].clone()).collect();
    let mut theta = nominal.to_vec();
    let mut r = r0.clone();
    let mut cost = r.iter().map(|v| v * v).sum::<Real>();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for _ in 0..50 {
        iterations += 1;
        let (j, _) = stacked(&Geometry::from_slice(&theta), data)?;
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
        use faer::linalg::solvers::Solve;
        let step = chol.solve(&jtr);
        let mut trial = theta.clone();
        for (c, &p) in free.iter().enumerate() {
            trial[p] -= step[(c, 0)];
        }
        let (_, r_trial) = stacked(&Geometry::from_slice(&trial), data)?;
        let c_trial = r_trial.iter().map(|v| v * v).sum::<Real>();
        let size = (0..rank).map(|c| step[(c, 0)].abs()).fold(0.0, Real::max);
        if c_trial <= cost {
            theta = trial;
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
    Ok(Calibration {
        geometry: Geometry::from_slice(&theta),
        singular_values,
        rank,
        unidentifiable,
        residual_rms: (rms(&r0), rms(&r)),
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn poses(rng: &mut ChaCha8Rng, count: usize) -> Vec<TaskVector> {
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

    #[test]
    fn nominal_geometry_reproduces_inverse_kinematics_and_its_jacobian() {
        let params = Params::paper();
        let g = Geometry::nominal(&params);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for x in poses(&mut rng, 50) {
            let ik = pm_core::inverse_kinematics::inverse_kinematics(&params, &x).expect("ik");
            let (d, jac) = g.lengths(&x).expect("lengths");
            assert!((d - ik.lengths).amax() < 1e-14);
            let v = g.to_vec();
            for p in 0..GEOMETRIC {
                let h = 1e-6;
                let (mut up, mut dn) = (v.clone(), v.clone());
                up[p] += h;
                dn[p] -= h;
                let fd = (Geometry::from_slice(&up).lengths(&x).expect("+").0
                    - Geometry::from_slice(&dn).lengths(&x).expect("-").0)
                    / (2.0 * h);
                for i in 0..LIMBS {
                    assert!((fd[i] - jac[i][p]).abs() < 1e-8, "∂d{i}/∂{p}");
                }
            }
        }
    }

    #[test]
    fn seeded_millimetre_errors_are_recovered_to_1e_8_m() {
        let params = Params::paper();
        let nominal = Geometry::nominal(&params);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        // ±1 mm on every parameter except the four the data cannot see to
        // first order (asserted below): limbs 1 and 3 stay in x = 0 (b.x),
        // limbs 2 and 4 perpendicular to v (a.y).
        let blind = ["b1.x", "b3.x", "a2.y", "a4.y"];
        let names = geometric_names();
        let truth = Geometry::from_slice(
            &nominal
                .to_vec()
                .iter()
                .zip(&names)
                .map(|(v, n)| {
                    let e = rng.random_range(-1e-3..1e-3);
                    if blind.contains(&n.as_str()) {
                        *v
                    } else {
                        v + e
                    }
                })
                .collect::<Vec<_>>(),
        );
        let measure = |x: &TaskVector| PoseMeasurement {
            task: *x,
            lengths: truth.lengths(x).expect("pose").0,
        };
        let data: Vec<_> = poses(&mut rng, 60).iter().map(measure).collect();
        let cal = calibrate(&nominal, &data).expect("calibrate");
        let mut found = cal.unidentifiable.clone();
        found.sort();
        let mut expected = blind.map(String::from).to_vec();
        expected.sort();
        assert_eq!(found, expected);
        assert_eq!(cal.rank, GEOMETRIC - 4);
        assert!(cal.residual_rms.0 > 1e-4, "the errors are visible");
        assert!(cal.residual_rms.1 < 1e-10, "{:?}", cal.residual_rms);
        // Held-out poses: the calibrated model predicts the true lengths.
        let fresh = poses(&mut rng, 100);
        let worst = fresh
            .iter()
            .map(|x| {
                (cal.geometry.lengths(x).expect("c").0 - truth.lengths(x).expect("t").0).amax()
            })
            .fold(0.0, Real::max);
        assert!(worst < 1e-8, "held-out length error {worst:e}");
        // The parameters themselves.
        let err = cal
            .geometry
            .to_vec()
            .iter()
            .zip(truth.to_vec())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, Real::max);
        assert!(err < 1e-8, "parameter error {err:e}");
        eprintln!(
            "calibration: rank {} of {GEOMETRIC}, σ {:.2e}..{:.2e}, unidentifiable {:?}, residual {:.2e} -> {:.2e} m, held-out {worst:.2e} m",
            cal.rank,
            cal.singular_values.first().copied().unwrap_or(0.0),
            cal.singular_values.last().copied().unwrap_or(0.0),
            cal.unidentifiable,
            cal.residual_rms.0,
            cal.residual_rms.1
        );
    }
}
