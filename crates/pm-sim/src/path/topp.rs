//! The time-optimal parametrisation of a smoothed path, stage (a):
//! reachability (TOPP-RA, Pham & Pham, IEEE T-RO 2018) on a grid
//! `0 = s_0 < … < s_{N−1} = S` with `u = s̈` and `x = ṡ²` and
//! `x_{i+1} = x_i + 2 Δ_i u_i`.
//!
//! ## Constraints at each grid point
//! Every constraint is a half-plane `a_u u + a_x x ≤ g` of the point's
//! `(u, x)` plane ([`Row`], with what it stands for, [`Active`]):
//! * **feed**: `|t'|² x ≤ F²`, F the programmed feed (the rapid feed on
//!   `RAPID` moves, the slower move's in a blend);
//! * **joint speed**: `(q'_i)² x ≤ v²` with `q' = J_0 X'` (eq 3–4);
//! * **tip acceleration** along the path: `|t'| |u| ≤ A`;
//! * **forces**: with the controller's model (eq 23–25),
//!   `F_X = M X' u + (M X'' + C(X, X') X') x + N = a u + b x + c`, and the
//!   four drive forces `τ` with `J_0ᵀ τ = F_X` inside
//!   `[τ_min + f_max, τ_max − f_min]` where `[f_min, f_max]` is the range
//!   of the limb's friction (the params file's `c_v ḋ + F_c φ(ḋ) + f_0`)
//!   over the speeds `0 ≤ ṡ ≤ ṡ_max` the velocity rows allow: the drive
//!   force is the mechanism's plus the friction. The redundancy is used:
//!   `τ = J_fᵀ F_X + λ n` (eq 26–28, n the null space of `J_0ᵀ`) and λ is
//!   eliminated exactly (Fourier–Motzkin): a limb j with `n_j ≠ 0` bounds
//!   λ from below and above, and the forces exist iff every lower bound is
//!   below every upper bound, twelve half-planes (the facets of the
//!   zonotope `{J_0ᵀ τ : τ in its box}`) named by the two limbs
//!   ([`Active::Force`]); a limb with `n_j = 0` gives its own two.
//!
//! ## The passes
//! Backward: the controllable sets `K_{N−1} = {0}` (end at rest) and
//! `K_i = {x : ∃u, (u, x) admissible at i, x + 2Δ_i u ∈ K_{i+1}}`, each the
//! x-range of a convex polygon (the box `|u| ≤ U`, `0 ≤ x ≤ x_cap` clipped
//! by the point's rows and the two rows of `K_{i+1}`), computed exactly by
//! clipping. Forward from `x_0 = 0` (start at rest): the largest admissible
//! `u_i` that keeps `x_{i+1}` in `K_{i+1}`. The result is time-optimal for
//! the discretised problem (the paper's Theorem); its `ṡ(s)` is the
//! maximal path-speed curve a feed override scales below.

use super::geometry::{PathSample, SmoothPath};
use super::reader::{ReadError, Reason};
use pm_core::distribution::{ForceBounds, null_space};
use pm_core::dynamics::{Model, Wrench, body_jacobians, generalized_gravity, task_force};
use pm_core::friction::LimbFriction;
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::forward_jacobian;
use pm_core::{JointVector, Params, Real, TaskVector};

/// The default per-limb joint speed limit (m/s): a ball screw of 10 mm
/// lead at 3000 rpm.
pub const DEFAULT_JOINT_SPEED: Real = 0.5;

/// The default tip acceleration limit along the path (m/s²): 0.3 g, a
/// machine tool's feed axes.
pub const DEFAULT_TIP_ACCELERATION: Real = 3.0;

/// The default stroke margin (m): the planned path keeps this far inside
/// `[stroke_min, stroke_max]`.
pub const DEFAULT_STROKE_MARGIN: Real = 5e-3;

/// The default feedback margin (N) between the drives' limit
/// (`DEFAULT_FORCE_LIMIT`, 2000 N) and the planner's force bounds: 10 %
/// of the limit left to the feedback.
pub const DEFAULT_FEEDBACK_MARGIN: Real = 200.0;

/// `|u| ≤ U` closes the polygons where nothing else bounds u (m/s²).
const U_BOX: Real = 1e4;

/// The planner's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Bounds of each limb's drive force (N).
    pub force: ForceBounds,
    /// Per-limb speed limit `|ḋ_i| ≤ v` (m/s).
    pub joint_speed: Real,
    /// Tip acceleration along the path (m/s²); `None`: unlimited.
    pub tip_acceleration: Option<Real>,
    /// The drives' friction (the controller's params file's), with its
    /// Coulomb smoothing velocity (m/s).
    pub friction: Option<([LimbFriction; 4], Real)>,
    /// Stroke margin (m).
    pub stroke_margin: Real,
    /// The programmed feed's scale (1: as programmed): the largest feed
    /// override ([`super::feed::MAX_OVERRIDE`]) plans the maximal curve
    /// an override is held below.
    pub feed_scale: Real,
}

impl Default for Limits {
    /// ±(2000 − 200) N, 0.5 m/s, 3 m/s², no friction, 5 mm, the feed as
    /// programmed.
    fn default() -> Self {
        let limit = pm_core::control::hybrid::DEFAULT_FORCE_LIMIT - DEFAULT_FEEDBACK_MARGIN;
        Self {
            force: ForceBounds::symmetric(limit),
            joint_speed: DEFAULT_JOINT_SPEED,
            tip_acceleration: Some(DEFAULT_TIP_ACCELERATION),
            friction: None,
            stroke_margin: DEFAULT_STROKE_MARGIN,
            feed_scale: 1.0,
        }
    }
}

/// Which constraint a row stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Active {
    /// Nothing is tight.
    None,
    /// The programmed (or rapid) feed.
    Feed,
    /// Limb i's speed (1-based).
    JointSpeed(u8),
    /// The tip acceleration.
    TipAcceleration,
    /// Limbs j and k at their force bounds (1-based; j = k: one limb alone).
    Force(u8, u8),
    /// Stage (b)'s speed cap (the jerk limit's).
    JerkCap,
}

impl Active {
    /// A short name: `none`, `feed`, `joint_speed_2`, `tip_acceleration`,
    /// `force_1_4`.
    #[must_use]
    pub fn name(self) -> String {
        match self {
            Self::None => "none".into(),
            Self::Feed => "feed".into(),
            Self::JointSpeed(i) => format!("joint_speed_{i}"),
            Self::TipAcceleration => "tip_acceleration".into(),
            Self::Force(j, k) => format!("force_{j}_{k}"),
            Self::JerkCap => "jerk".into(),
        }
    }

    /// The class: `none`, `feed`, `joint_speed`, `tip_acceleration`,
    /// `force` or `jerk`.
    #[must_use]
    pub const fn class(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Feed => "feed",
            Self::JointSpeed(_) => "joint_speed",
            Self::TipAcceleration => "tip_acceleration",
            Self::Force(..) => "force",
            Self::JerkCap => "jerk",
        }
    }
}

/// A half-plane `a_u u + a_x x ≤ g` (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Coefficient of `u = s̈`.
    pub a_u: Real,
    /// Coefficient of `x = ṡ²`.
    pub a_x: Real,
    /// Bound.
    pub g: Real,
    /// What it stands for.
    pub kind: Active,
}

/// A grid point's data: the path there and its constraints.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPoint {
    /// The path at the point.
    pub path: PathSample,
    /// Its half-planes.
    pub rows: Vec<Row>,
    /// The largest x the velocity rows allow.
    pub x_cap: Real,
    /// The force coefficients `F_X = a u + b x + c` (N).
    pub force: [TaskVector; 3],
}

impl GridPoint {
    /// The range of `x = ṡ²` admissible at this point alone (some u
    /// satisfies every row), or `None` if none is.
    #[must_use]
    pub fn admissible_x(&self) -> Option<(Real, Real)> {
        x_range(
            self,
            (Real::INFINITY, U_BOX),
            None,
            &mut Workspace::default(),
        )
    }

    /// The range of `u = s̈` the rows admit at `x` (empty if `lo > hi`).
    #[must_use]
    pub fn u_range(&self, x: Real) -> (Real, Real) {
        let (mut lo, mut hi) = (-U_BOX, U_BOX);
        for r in &self.rows {
            let rhs = r.g - r.a_x * x;
            if r.a_u > 1e-300 {
                hi = hi.min(rhs / r.a_u);
            } else if r.a_u < -1e-300 {
                lo = lo.max(rhs / r.a_u);
            } else if rhs < 0.0 {
                return (U_BOX, -U_BOX);
            }
        }
        (lo, hi)
    }
}

/// The grid's constraints, built once for a path, a machine and limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// The grid points in order.
    pub points: Vec<GridPoint>,
    /// The limits used.
    pub limits: Limits,
}

fn workspace_error(path: &SmoothPath, s: Real, why: String) -> ReadError {
    ReadError {
        file: path.file().to_owned(),
        line: path.line_at(s),
        reason: Reason::Workspace { s, why },
    }
}

impl Problem {
    /// The constraints of `path` on a uniform grid of `grid` points
    /// (≥ 2) for the controller's model `params` (eq 23–28, the paper
    /// model) and `limits`. The workspace is checked along the smoothed
    /// path at every grid point and at every CL point's path position, in
    /// order of s: the limbs within the stroke less the margin, and the
    /// head held at rest within the force bounds (SPEC §8).
    ///
    /// # Errors
    /// [`Reason::Workspace`] naming the line and path length where the
    /// path first leaves the stroke less the margin, the force bounds
    /// cannot hold it at rest, or a pose is singular;
    /// [`Reason::Malformed`] (line 0) for limits out of range.
    pub fn new(
        path: &SmoothPath,
        params: &Params,
        limits: &Limits,
        grid: usize,
    ) -> Result<Self, ReadError> {
        let bad = |why: &str| ReadError::setting(path.file(), why);
        if !(limits.joint_speed.is_finite() && limits.joint_speed > 0.0) {
            return Err(bad("the joint speed limit must be finite and > 0"));
        }
        if limits
            .tip_acceleration
            .is_some_and(|a| !(a.is_finite() && a > 0.0))
        {
            return Err(bad("the tip acceleration limit must be finite and > 0"));
        }
        if !(limits.feed_scale.is_finite() && limits.feed_scale > 0.0) {
            return Err(bad("the feed scale must be finite and > 0"));
        }
        if !(0..4).all(|i| {
            limits.force.min[i].is_finite()
                && limits.force.max[i].is_finite()
                && limits.force.min[i] < limits.force.max[i]
        }) {
            return Err(bad("the force bounds must be finite with min < max"));
        }
        if !(limits.stroke_margin.is_finite() && limits.stroke_margin >= 0.0) {
            return Err(bad("the stroke margin must be finite and >= 0"));
        }
        let grid = grid.max(2);
        let v = params.values();
        let stroke = (
            v.stroke_min + limits.stroke_margin,
            v.stroke_max - limits.stroke_margin,
        );
        // The grid, and the CL points between grid points (checked, not
        // kept), in order along the path so the first refusal is the first
        // place the path leaves the workspace.
        let on_grid = |k: usize| path.length() * k as Real / (grid - 1) as Real;
        let mut points = Vec::with_capacity(grid);
        let mut knots = path.knots().iter().map(|k| k.s).peekable();
        for k in 0..grid {
            let s = on_grid(k);
            while let Some(c) = knots.next_if(|&c| c <= s) {
                if c < s {
                    grid_point(path, params, limits, stroke, c)?;
                }
            }
            points.push(grid_point(path, params, limits, stroke, s)?);
        }
        Ok(Self {
            points,
            limits: *limits,
        })
    }
}

/// The grid point at `s` (module docs), after the workspace checks: the
/// limbs within `stroke` (the stroke less the margin, m) and the head held
/// at rest within the force bounds.
fn grid_point(
    path: &SmoothPath,
    params: &Params,
    limits: &Limits,
    (lo, hi): (Real, Real),
    s: Real,
) -> Result<GridPoint, ReadError> {
    let p = path.sample(s);
    let [x, x1, x2] = p.task;
    let limbs =
        inverse_kinematics(params, &x).map_err(|e| workspace_error(path, s, e.to_string()))?;
    if let Some(i) = (0..4).find(|&i| !(limbs.lengths[i] >= lo && limbs.lengths[i] <= hi)) {
        return Err(workspace_error(
            path,
            s,
            format!(
                "limb {} length {:.6} m outside [{lo:.3}, {hi:.3}] m (stroke less {:.3} m)",
                i + 1,
                limbs.lengths[i],
                limits.stroke_margin
            ),
        ));
    }
    let bj = body_jacobians(params, &limbs, Model::Paper);
    let j0 = bj.inverse_jacobian;
    let zero = TaskVector::zeros();
    let wrench = Wrench::zero();
    let force_at = |xd: &TaskVector, xdd: &TaskVector| {
        task_force(&bj, xd, xdd, &wrench).map_err(|e| workspace_error(path, s, e.to_string()))
    };
    // N alone, then M X' and M X'' + C(X, X') X' as differences of
    // task_force's M Ẍ + C(X, Ẋ) Ẋ + N (eq 23).
    let c = generalized_gravity(&bj, &wrench);
    let a = force_at(&zero, &x1)? - c;
    let b = force_at(&x1, &x2)? - c;
    let jf = forward_jacobian(&j0).map_err(|e| workspace_error(path, s, e.to_string()))?;
    let n = null_space(&j0).map_err(|e| workspace_error(path, s, e.to_string()))?;
    let q1 = j0 * x1;
    let mut rows = Vec::with_capacity(24);
    // Velocity rows.
    let t1 = p.tip[1].norm();
    let feed = path.feed_at(s) * limits.feed_scale;
    rows.push(Row {
        a_u: 0.0,
        a_x: t1 * t1,
        g: feed * feed,
        kind: Active::Feed,
    });
    for i in 0..4 {
        rows.push(Row {
            a_u: 0.0,
            a_x: q1[i] * q1[i],
            g: limits.joint_speed * limits.joint_speed,
            kind: Active::JointSpeed(i as u8 + 1),
        });
    }
    let x_cap = rows
        .iter()
        .filter(|r| r.a_x > 0.0)
        .map(|r| r.g / r.a_x)
        .fold(Real::INFINITY, Real::min);
    if let Some(acc) = limits.tip_acceleration {
        for sign in [1.0, -1.0] {
            rows.push(Row {
                a_u: sign * t1,
                a_x: 0.0,
                g: acc,
                kind: Active::TipAcceleration,
            });
        }
    }
    // Friction's range over 0 ≤ ṡ ≤ ṡ_max tightens the bounds.
    let mut bounds = limits.force;
    if let Some((table, vs)) = limits.friction {
        let sdot = if x_cap.is_finite() { x_cap.sqrt() } else { 0.0 };
        for i in 0..4 {
            let (f0, f1) = (table[i].force(0.0, vs), table[i].force(q1[i] * sdot, vs));
            bounds.min[i] += f0.max(f1);
            bounds.max[i] -= f0.min(f1);
        }
    }
    // τ_0 = J_fᵀ F_X = A u + B x + C0.
    let (ta, tb, tc) = (jf.transpose() * a, jf.transpose() * b, jf.transpose() * c);
    force_rows(&mut rows, &n, &bounds, &ta, &tb, &tc);
    // At rest (u = x = 0) every row reads 0 ≤ g; only force rows can fail.
    if let Some(r) = rows.iter().find(|r| r.g < -1e-9) {
        let which = match r.kind {
            Active::Force(j, k) if j == k => format!("limb {j}"),
            Active::Force(j, k) => format!("limbs {j} and {k}"),
            other => other.name(),
        };
        return Err(workspace_error(
            path,
            s,
            format!("the force bounds cannot hold the head at rest ({which})"),
        ));
    }
    Ok(GridPoint {
        path: p,
        rows,
        x_cap,
        force: [a, b, c],
    })
}

/// The force half-planes (module docs): λ eliminated from
/// `min ≤ τ_0 + λ n ≤ max`, `τ_0 = A u + B x + C`.
fn force_rows(
    rows: &mut Vec<Row>,
    n: &JointVector,
    bounds: &ForceBounds,
    a: &JointVector,
    b: &JointVector,
    c: &JointVector,
) {
    // λ ≥ (β_lo − τ0_j)/n_j or λ ≤ (β_hi − τ0_j)/n_j as affine functions
    // (coefficient of u, of x, constant) of (u, x).
    let eps = 1e-9;
    let mut lower: Vec<(usize, [Real; 3])> = Vec::with_capacity(4);
    let mut upper: Vec<(usize, [Real; 3])> = Vec::with_capacity(4);
    for j in 0..4 {
        let nj = n[j];
        let affine = |bound: Real| [-a[j] / nj, -b[j] / nj, (bound - c[j]) / nj];
        if nj > eps {
            lower.push((j, affine(bounds.min[j])));
            upper.push((j, affine(bounds.max[j])));
        } else if nj < -eps {
            lower.push((j, affine(bounds.max[j])));
            upper.push((j, affine(bounds.min[j])));
        } else {
            let kind = Active::Force(j as u8 + 1, j as u8 + 1);
            rows.push(Row {
                a_u: a[j],
                a_x: b[j],
                g: bounds.max[j] - c[j],
                kind,
            });
            rows.push(Row {
                a_u: -a[j],
                a_x: -b[j],
                g: c[j] - bounds.min[j],
                kind,
            });
        }
    }
    for (j, l) in &lower {
        for (k, h) in &upper {
            if j == k {
                continue;
            }
            // l(u, x) ≤ h(u, x)
            let (p, q) = (j.min(k), j.max(k));
            rows.push(Row {
                a_u: l[0] - h[0],
                a_x: l[1] - h[1],
                g: h[2] - l[2],
                kind: Active::Force(*p as u8 + 1, *q as u8 + 1),
            });
        }
    }
}

/// A stage (a) result: the time-optimal `x = ṡ²` on the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Grid positions (m).
    pub s: Vec<Real>,
    /// `x_i = ṡ_i²` (m²/s²): the maximal path-speed curve squared.
    pub x: Vec<Real>,
    /// `u_i = s̈` on `[s_i, s_{i+1}]` (m/s²); the last is 0.
    pub u: Vec<Real>,
    /// The controllable sets' upper ends (m²/s²).
    pub controllable: Vec<Real>,
    /// The tightest constraint at each point.
    pub active: Vec<Active>,
    /// Time at each point (s).
    pub time: Vec<Real>,
}

impl Profile {
    /// The duration (s).
    #[must_use]
    pub fn duration(&self) -> Real {
        self.time.last().copied().unwrap_or(0.0)
    }
}

/// Clips the convex polygon `poly` to `a_u u + a_x x ≤ g` (into `out`).
fn clip(poly: &[[Real; 2]], row: [Real; 3], out: &mut Vec<[Real; 2]>) {
    out.clear();
    let [au, ax, g] = row;
    let scale = au.abs().max(ax.abs()).max(1e-300);
    let tol = 1e-12 * (g.abs() / scale).max(1.0);
    let f = |p: &[Real; 2]| (au * p[0] + ax * p[1] - g) / scale;
    for (k, p) in poly.iter().enumerate() {
        let q = &poly[(k + 1) % poly.len()];
        let (fp, fq) = (f(p), f(q));
        if fp <= tol {
            out.push(*p);
        }
        if (fp < -tol && fq > tol) || (fp > tol && fq < -tol) {
            let t = fp / (fp - fq);
            out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
        }
    }
}

/// Scratch space of [`plan`]: two polygons.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    a: Vec<[Real; 2]>,
    b: Vec<[Real; 2]>,
}

fn x_range(
    point: &GridPoint,
    (extra_cap, ucap): (Real, Real),
    next: Option<(Real, Real, Real)>,
    ws: &mut Workspace,
) -> Option<(Real, Real)> {
    let cap = point.x_cap.min(extra_cap).min(1e6);
    ws.a.clear();
    ws.a.extend([[-ucap, 0.0], [ucap, 0.0], [ucap, cap], [-ucap, cap]]);
    let rows = point.rows.iter().map(|r| [r.a_u, r.a_x, r.g]);
    let strip = next
        .into_iter()
        .flat_map(|(lo, hi, two_delta)| [[two_delta, 1.0, hi], [-two_delta, -1.0, -lo]]);
    for row in rows.chain(strip) {
        clip(&ws.a, row, &mut ws.b);
        core::mem::swap(&mut ws.a, &mut ws.b);
        if ws.a.is_empty() {
            return None;
        }
    }
    let lo = ws.a.iter().map(|p| p[1]).fold(Real::INFINITY, Real::min);
    let hi =
        ws.a.iter()
            .map(|p| p[1])
            .fold(Real::NEG_INFINITY, Real::max);
    Some((lo.max(0.0), hi.max(0.0)))
}

/// Stage (a) (module docs) on `problem`.
///
/// # Errors
/// [`Reason::Workspace`] naming the line and path length where no speed
/// is admissible (the force bounds cannot even hold the head at rest).
pub fn plan(
    problem: &Problem,
    path: &SmoothPath,
    ws: &mut Workspace,
) -> Result<Profile, ReadError> {
    plan_capped(problem, path, None, ws)
}

/// Stage (b)'s extra caps on each grid point: `x_i ≤ x[i]` and
/// `|u_i| ≤ u[i]` (tight ones are reported as [`Active::JerkCap`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Caps {
    /// Caps on `x = ṡ²` (m²/s²).
    pub x: Vec<Real>,
    /// Caps on `|u| = |s̈|` (m/s²).
    pub u: Vec<Real>,
}

impl Caps {
    /// No caps on `n` points.
    #[must_use]
    pub fn none(n: usize) -> Self {
        Self {
            x: vec![Real::INFINITY; n],
            u: vec![Real::INFINITY; n],
        }
    }
}

/// [`plan`] with stage (b)'s extra caps.
///
/// # Errors
/// As [`plan`].
pub fn plan_capped(
    problem: &Problem,
    path: &SmoothPath,
    caps: Option<&Caps>,
    ws: &mut Workspace,
) -> Result<Profile, ReadError> {
    let pts = &problem.points;
    let n = pts.len();
    let cap = |i: usize| {
        caps.and_then(|c| c.x.get(i))
            .copied()
            .unwrap_or(Real::INFINITY)
    };
    let ucap = |i: usize| {
        caps.and_then(|c| c.u.get(i))
            .copied()
            .unwrap_or(U_BOX)
            .min(U_BOX)
    };
    let s: Vec<Real> = pts.iter().map(|p| p.path.s).collect();
    let mut k_lo = vec![0.0; n];
    let mut k_hi = vec![0.0; n];
    // The last point: at rest, if rest is admissible there.
    if x_range(&pts[n - 1], (cap(n - 1), ucap(n - 1)), None, ws).is_none_or(|(lo, _)| lo > 0.0) {
        return Err(workspace_error(
            path,
            s[n - 1],
            "the force bounds cannot hold the head at rest".into(),
        ));
    }
    for i in (0..n - 1).rev() {
        let two_delta = 2.0 * (s[i + 1] - s[i]);
        let Some((lo, hi)) = x_range(
            &pts[i],
            (cap(i), ucap(i)),
            Some((k_lo[i + 1], k_hi[i + 1], two_delta)),
            ws,
        ) else {
            return Err(workspace_error(
                path,
                s[i],
                "no admissible path speed (the force bounds cannot hold the head)".into(),
            ));
        };
        k_lo[i] = lo;
        k_hi[i] = hi;
    }
    if k_lo[0] > 0.0 {
        return Err(workspace_error(
            path,
            0.0,
            "the path cannot start at rest".into(),
        ));
    }
    let mut x = vec![0.0; n];
    let mut u = vec![0.0; n];
    for i in 0..n - 1 {
        let two_delta = 2.0 * (s[i + 1] - s[i]);
        let xi = x[i];
        let (mut lo, mut hi) = (-ucap(i), ucap(i));
        for r in &pts[i].rows {
            let rhs = r.g - r.a_x * xi;
            if r.a_u > 1e-300 {
                hi = hi.min(rhs / r.a_u);
            } else if r.a_u < -1e-300 {
                lo = lo.max(rhs / r.a_u);
            }
        }
        hi = hi.min((k_hi[i + 1] - xi) / two_delta);
        lo = lo.max((k_lo[i + 1] - xi) / two_delta);
        let ui = if hi >= lo { hi } else { lo };
        x[i + 1] = (xi + two_delta * ui).clamp(k_lo[i + 1], k_hi[i + 1]);
        u[i] = (x[i + 1] - xi) / two_delta;
    }
    let active = (0..n)
        .map(|i| {
            let (c, uc) = (cap(i), ucap(i));
            if (c.is_finite() && x[i] >= c * (1.0 - 1e-6) && x[i] > 0.0)
                || (uc < U_BOX && u[i].abs() >= uc * (1.0 - 1e-6))
            {
                Active::JerkCap
            } else {
                tightest(&pts[i], u[i], x[i])
            }
        })
        .collect();
    let mut time = vec![0.0; n];
    for i in 0..n - 1 {
        let v = x[i].sqrt() + x[i + 1].sqrt();
        time[i + 1] = time[i]
            + if v > 0.0 {
                2.0 * (s[i + 1] - s[i]) / v
            } else {
                0.0
            };
    }
    Ok(Profile {
        s,
        x,
        u,
        controllable: k_hi,
        active,
        time,
    })
}

/// The row of `point` with the least slack at `(u, x)`, if within a
/// relative 1e-6 of tight.
fn tightest(point: &GridPoint, u: Real, x: Real) -> Active {
    point
        .rows
        .iter()
        .map(|r| {
            let scale =
                r.g.abs()
                    .max(r.a_u.abs() * u.abs() + r.a_x.abs() * x.abs())
                    .max(1e-12);
            ((r.g - r.a_u * u - r.a_x * x) / scale, r.kind)
        })
        .filter(|(slack, _)| *slack <= 1e-6)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map_or(Active::None, |(_, k)| k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_a_square_by_a_half_plane_keeps_the_right_corner() {
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let mut out = Vec::new();
        // u + x ≤ 1: the triangle below the diagonal.
        clip(&square, [1.0, 1.0, 1.0], &mut out);
        assert_eq!(out, vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
        // x ≤ 0.25: a strip.
        clip(&square, [0.0, 1.0, 0.25], &mut out);
        let top = out.iter().map(|p| p[1]).fold(0.0, Real::max);
        assert!((top - 0.25).abs() < 1e-15 && out.len() == 4, "{out:?}");
        // Nothing left.
        clip(&square, [0.0, 1.0, -1.0], &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn the_force_rows_hold_exactly_where_a_lambda_puts_every_force_in_its_box() {
        // Seeded affine τ_0 = A u + B x + C and a null vector n with mixed
        // signs and one zero: the rows against a fine scan of λ.
        let n = JointVector::new(0.7, -0.4, 0.0, 0.59);
        let bounds = ForceBounds {
            min: JointVector::new(-3.0, -2.0, -1.5, -2.5),
            max: JointVector::new(2.0, 3.0, 1.5, 2.5),
        };
        let a = JointVector::new(0.3, -0.2, 0.1, 0.4);
        let b = JointVector::new(-0.5, 0.6, 0.2, -0.1);
        let c = JointVector::new(0.4, -0.3, 0.2, 0.1);
        let mut rows = Vec::new();
        force_rows(&mut rows, &n, &bounds, &a, &b, &c);
        // Limb 3 alone two; the others one per ordered pair (a limb with
        // itself always holds).
        assert_eq!(rows.len(), 2 + 3 * 2);
        let mut agree = [0; 2];
        for iu in -20..=20 {
            for ix in 0..=20 {
                let (u, x) = (Real::from(iu) * 0.4, Real::from(ix) * 0.4);
                let tau0 = a * u + b * x + c;
                // λ scanned over ±40 in steps of 10⁻³ (here |τ_0| ≤ 8.4 and
                // |n_j| ≥ 0.4: a λ that works is within ±29).
                let exists = (-40_000..=40_000).any(|k| {
                    let tau = tau0 + n * (Real::from(k) * 1e-3);
                    (0..4).all(|i| tau[i] >= bounds.min[i] - 1e-9 && tau[i] <= bounds.max[i] + 1e-9)
                });
                let rows_hold = rows.iter().all(|r| r.a_u * u + r.a_x * x <= r.g + 1e-3);
                let rows_strict = rows.iter().all(|r| r.a_u * u + r.a_x * x <= r.g - 1e-3);
                // Away from the boundary (the scan's step) they agree.
                if rows_strict {
                    assert!(exists, "u {u} x {x}: rows hold, no λ");
                    agree[0] += 1;
                }
                if !rows_hold {
                    assert!(!exists, "u {u} x {x}: a λ, rows fail");
                    agree[1] += 1;
                }
            }
        }
        assert!(agree[0] > 20 && agree[1] > 20, "{agree:?}");
    }
}
