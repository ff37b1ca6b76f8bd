//! The geometry of a program (SPEC §8): CL points moved from the part frame
//! to the base frame, linear moves between them with the tool vector
//! interpolated on the sphere, smoothed so that the parametrisation sees
//! continuous curvature, and split between the head (z, α, β) and the
//! machine's X/Y axes.
//!
//! ## The path parameter
//! A move from CL point a to b has the length
//! `ℓ = √(|t_b − t_a|² + (L θ)²)`, θ the angle between the two tool
//! vectors and L the tool length, so that a pure reorientation still moves
//! the parameter; along the move the tip is linear and the tool vector
//! turns at a constant rate (slerp), both linear in s. `s` runs from 0 to
//! the sum `S` of the moves' lengths.
//!
//! ## Smoothing
//! The programmed tip `t(s)` and tool-axis angles `(α, β)(s)` (of the
//! slerped tool vector) are convolved with the kernel
//! `K(u) = 315 / (256 w) (1 − (u/w)²)⁴` on `|u| < w`, which is three times
//! continuously differentiable on the real line: `f̃ = f * K` and
//! `f̃⁽ᵏ⁾ = f * K⁽ᵏ⁾` (k ≤ 3) are computed by Gauss–Legendre quadrature
//! over the pieces between the CL points, exact for the tip's linear
//! moves. Beyond the ends the path is continued by point reflection
//! (`f(−v) = 2 f(0) − f(v)`), so the smoothed path starts and ends at the
//! programmed points with zero curvature. A straight stretch longer than
//! `2w` is left as it is; corners are rounded within `w` of them. The
//! half-width w is the largest `w₀ / 2ᵏ` (`w₀` the larger of 20 ε and twice
//! the mean move, at most S/4) whose deviation
//! (the tip's distance from the linear moves at the same s, and L times
//! the angle between the tool axes, both sampled at every grid point and
//! CL point) is within the tolerance ε.
//!
//! ## The split (SPEC §8)
//! `t_B = o + diag(1, −1, −1) t_P`, `n_B = diag(−1, 1, 1) (i, j, k)/|…|`;
//! `α = atan2(−n_y, n_z)`, `β = asin(n_x)` (here smoothed as angles),
//! `z = t_z − L n_z` with `n_z = cos α cos β`, and the X/Y axes
//! `g_x = t_x − L n_x`, `g_y = t_y + z tan α − L n_y`.

use super::reader::{Program, ReadError, Reason};
use pm_core::tool::Tool;
use pm_core::{Real, TaskVector, Vec3};

/// The SPEC's work offset `o` (m, B frame, SPEC §8): the home tip point.
pub const DEFAULT_WORK_OFFSET: Vec3 = Vec3::new(0.0, 0.0, 0.9);

/// The default smoothing tolerance ε (m): 5 µm, half the accuracy bar.
pub const DEFAULT_TOLERANCE: Real = 5e-6;

/// Gauss–Legendre nodes and weights on `[−1, 1]`, 8 points (exact to
/// degree 15: the kernel's degree 8 times a linear move).
const GAUSS: [(Real, Real); 8] = [
    (-0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
    (-0.796_666_477_413_626_7, 0.222_381_034_453_374_48),
    (-0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_48),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
];

/// The kernel's normalisation: `∫ (1 − r²)⁴ dr = 256/315` over `[−1, 1]`.
const KERNEL_SCALE: Real = 315.0 / 256.0;

/// `[P, P', P'', P''']` of `P(r) = (1 − r²)⁴` (0 outside `|r| < 1`).
fn kernel_poly(r: Real) -> [Real; 4] {
    if r.abs() >= 1.0 {
        return [0.0; 4];
    }
    let r2 = r * r;
    let q = 1.0 - r2;
    [
        q * q * q * q,
        -8.0 * r * q * q * q,
        -8.0 * q * q * (1.0 - 7.0 * r2),
        48.0 * r * q * (3.0 - 7.0 * r2),
    ]
}

/// A programmed CL point in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Knot {
    /// Path parameter at the point (m).
    pub s: Real,
    /// Tool tip (B frame, m).
    pub tip: Vec3,
    /// Unit tool axis `n_B` (B frame).
    pub axis: Vec3,
    /// The feed of the move that ends here (m/s; the rapid feed for a
    /// rapid move).
    pub feed: Real,
    /// Source line.
    pub line: usize,
}

/// Settings of the geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometrySettings {
    /// Work offset `o` (B frame, m; SPEC §8).
    pub offset: Vec3,
    /// The tool.
    pub tool: Tool,
    /// Smoothing tolerance ε (m).
    pub tolerance: Real,
    /// The machine's rapid feed (m/s), for `RAPID` moves.
    pub rapid_feed: Real,
}

/// The machine's rapid limit (m/s): 12 m/min, the tip speed of the
/// paper's eq 44 (SPEC §7 calls it a rapid move).
pub const DEFAULT_RAPID_FEED: Real = 0.2;

impl Default for GeometrySettings {
    fn default() -> Self {
        Self {
            offset: DEFAULT_WORK_OFFSET,
            tool: Tool::default(),
            tolerance: DEFAULT_TOLERANCE,
            rapid_feed: DEFAULT_RAPID_FEED,
        }
    }
}

/// A point of the smoothed path with its s-derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample {
    /// Path parameter (m).
    pub s: Real,
    /// Tip `[t, t', t'', t''']` (B frame; m, 1, 1/m, 1/m²).
    pub tip: [Vec3; 4],
    /// Head coordinates `[X, X', X'']` (`X = [z, α, β]`).
    pub task: [TaskVector; 3],
    /// The X/Y axes' translation `g = [g_x, g_y, 0]` (B frame, m).
    pub axes: Vec3,
    /// Its derivatives along the path `[g', g'']` (1, 1/m).
    pub axes_derivatives: [Vec3; 2],
}

/// A smoothed path (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothPath {
    file: String,
    knots: Vec<Knot>,
    /// `[α, β]` at each knot.
    angles: Vec<[Real; 2]>,
    /// Of each move (the one ending at knot k ≥ 1; entry 0 unused): the
    /// angle between its tool vectors and its sine, for the slerp.
    turns: Vec<[Real; 2]>,
    length: Real,
    half_width: Real,
    tool: Tool,
    deviation: Deviation,
}

/// How far the smoothed path is from the programmed one.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Deviation {
    /// Largest tip distance from the linear moves at the same s (m).
    pub tip: Real,
    /// Largest angle between the smoothed and the slerped tool axis (rad).
    pub axis: Real,
    /// The kernel's half-width w (m).
    pub half_width: Real,
}

/// The slerp from `a` to `b` at `u` in `[0, 1]`, `[angle, sin angle]`
/// between them given.
fn slerp(a: &Vec3, b: &Vec3, [angle, sin]: [Real; 2], u: Real) -> Vec3 {
    if angle < 1e-12 {
        return (a + (b - a) * u).normalize();
    }
    (a * libm::sin((1.0 - u) * angle) + b * libm::sin(u * angle)) / sin
}

fn angles_of(n: &Vec3) -> [Real; 2] {
    [libm::atan2(-n.y, n.z), libm::asin(n.x.clamp(-1.0, 1.0))]
}

impl SmoothPath {
    /// The programmed path of `program` in the base frame, smoothed within
    /// `settings.tolerance` (module docs), with the deviation checked on a
    /// grid of `grid` points.
    ///
    /// # Errors
    /// [`ReadError`] with [`Reason::Malformed`] for settings out of range
    /// (line 0) or a program whose every point is the same.
    pub fn new(
        program: &Program,
        settings: &GeometrySettings,
        grid: usize,
    ) -> Result<Self, ReadError> {
        let bad = |why: &str| ReadError::setting(&program.file, why);
        if !(settings.tolerance.is_finite() && settings.tolerance > 0.0) {
            return Err(bad("the smoothing tolerance must be finite and > 0"));
        }
        if !(settings.rapid_feed.is_finite() && settings.rapid_feed > 0.0) {
            return Err(bad("the rapid feed must be finite and > 0"));
        }
        let l = settings.tool.length();
        let flip = Vec3::new(1.0, -1.0, -1.0);
        let mut knots: Vec<Knot> = Vec::with_capacity(program.points.len());
        for p in &program.points {
            let tip = settings.offset + p.tip.component_mul(&flip);
            let axis = Vec3::new(-p.axis.x, p.axis.y, p.axis.z);
            let s = match knots.last() {
                Some(k) => {
                    let theta = pm_core::tool::angle_between(&k.axis, &axis);
                    k.s + ((tip - k.tip).norm_squared() + (l * theta).powi(2)).sqrt()
                }
                None => 0.0,
            };
            // A repeated point adds no move.
            if knots.last().is_some_and(|k| s - k.s <= 1e-12) {
                continue;
            }
            knots.push(Knot {
                s,
                tip,
                axis,
                feed: p.feed.unwrap_or(settings.rapid_feed),
                line: p.line,
            });
        }
        let length = knots.last().map_or(0.0, |k| k.s);
        if knots.len() < 2 || !(length > 0.0) {
            return Err(ReadError {
                file: program.file.clone(),
                line: program.points.first().map_or(0, |p| p.line),
                reason: Reason::Malformed("the program does not move".into()),
            });
        }
        let angles = knots.iter().map(|k| angles_of(&k.axis)).collect();
        let turns = core::iter::once([0.0, 0.0])
            .chain(knots.windows(2).map(|m| {
                let angle = pm_core::tool::angle_between(&m[0].axis, &m[1].axis);
                [angle, libm::sin(angle)]
            }))
            .collect();
        let mut path = Self {
            file: program.file.clone(),
            knots,
            angles,
            turns,
            length,
            half_width: 0.0,
            tool: settings.tool,
            deviation: Deviation::default(),
        };
        let grid = grid.max(2);
        let mean_move = length / (path.knots.len() - 1) as Real;
        let mut w = (20.0 * settings.tolerance)
            .max(2.0 * mean_move)
            .min(0.25 * length);
        for _ in 0..60 {
            path.half_width = w;
            let d = path.measure_deviation(grid);
            if d.tip <= settings.tolerance && l * d.axis <= settings.tolerance {
                path.deviation = d;
                return Ok(path);
            }
            w *= 0.5;
        }
        Err(bad("no smoothing within the tolerance"))
    }

    fn measure_deviation(&self, grid: usize) -> Deviation {
        let mut d = Deviation {
            half_width: self.half_width,
            ..Deviation::default()
        };
        let ss = (0..grid)
            .map(|k| self.length * k as Real / (grid - 1) as Real)
            .chain(self.knots.iter().map(|k| k.s))
            .chain(self.knots.windows(2).flat_map(|m| {
                (1..4).map(move |q| m[0].s + (m[1].s - m[0].s) * Real::from(q) / 4.0)
            }));
        for s in ss {
            let (tip, axis) = self.programmed(s);
            let p = self.sample(s);
            d.tip = d.tip.max((p.tip[0] - tip).norm());
            let n = axis_of(&p.task[0]);
            d.axis = d.axis.max(pm_core::tool::angle_between(&n, &axis));
        }
        d
    }

    /// The file the path was read from.
    #[must_use]
    pub fn file(&self) -> &str {
        &self.file
    }

    /// The programmed points in the base frame.
    #[must_use]
    pub fn knots(&self) -> &[Knot] {
        &self.knots
    }

    /// The path's length `S` (m).
    #[must_use]
    pub const fn length(&self) -> Real {
        self.length
    }

    /// The tool.
    #[must_use]
    pub const fn tool(&self) -> Tool {
        self.tool
    }

    /// The smoothing's deviation from the programmed path.
    #[must_use]
    pub const fn deviation(&self) -> Deviation {
        self.deviation
    }

    /// The index of the move that contains `s` (the move ending at knot
    /// `k`, `1 ≤ k < knots`).
    fn segment(&self, s: Real) -> usize {
        let k = self.knots.partition_point(|k| k.s < s);
        k.clamp(1, self.knots.len() - 1)
    }

    /// The source line of the move that contains `s` (the `GOTO` that
    /// ends it); at or before the first CL point, that point's line.
    #[must_use]
    pub fn line_at(&self, s: Real) -> usize {
        match self.knots.first() {
            Some(first) if s <= first.s => first.line,
            _ => self.knots[self.segment(s)].line,
        }
    }

    /// The programmed feed at `s` (m/s): the smallest of the moves within
    /// the kernel's half-width (a blend takes the slower move's feed).
    #[must_use]
    pub fn feed_at(&self, s: Real) -> Real {
        let (a, b) = (
            self.segment(s - self.half_width),
            self.segment(s + self.half_width),
        );
        self.knots[a..=b]
            .iter()
            .map(|k| k.feed)
            .fold(Real::INFINITY, Real::min)
    }

    /// The programmed (unsmoothed) tip and tool axis at `s` in `[0, S]`:
    /// linear tip, slerped axis.
    #[must_use]
    pub fn programmed(&self, s: Real) -> (Vec3, Vec3) {
        let k = self.segment(s);
        let (a, b) = (&self.knots[k - 1], &self.knots[k]);
        let u = ((s - a.s) / (b.s - a.s)).clamp(0.0, 1.0);
        (
            a.tip + (b.tip - a.tip) * u,
            slerp(&a.axis, &b.axis, self.turns[k], u),
        )
    }

    /// `[t_x, t_y, t_z, α, β]` of the programmed path at any real `v`,
    /// point-reflected beyond the ends (module docs).
    fn raw(&self, v: Real) -> [Real; 5] {
        let at = |s: Real| {
            let (tip, axis) = self.programmed(s);
            let [a, b] = angles_of(&axis);
            [tip.x, tip.y, tip.z, a, b]
        };
        let reflect = |end: Real, v: Real| {
            let (e, m) = (at(end), at(2.0 * end - v));
            core::array::from_fn(|i| 2.0 * e[i] - m[i])
        };
        if v < 0.0 {
            reflect(0.0, v)
        } else if v > self.length {
            reflect(self.length, v)
        } else {
            at(v)
        }
    }

    /// The smoothed path at `s` (module docs) with its derivatives and the
    /// head/axes split.
    #[must_use]
    pub fn sample(&self, s: Real) -> PathSample {
        let w = self.half_width;
        let (lo, hi) = (s - w, s + w);
        // Breakpoints: the knots, reflected beyond the ends, in the window,
        // in order: three sorted runs merged as they are read (no buffer:
        // a sample allocates nothing, the daemon's loop takes them).
        let len = self.length;
        // The knots with `a < k.s < b`, by bisection (the knots are sorted).
        let within = |a: Real, b: Real| {
            let first = self.knots.partition_point(|k| k.s <= a);
            let end = self.knots.partition_point(|k| k.s < b);
            self.knots[first..end.max(first)].iter().map(|k| k.s)
        };
        let inner = within(lo, hi);
        let before = within(-hi, -lo).rev().map(|s| -s);
        let after = within(2.0 * len - hi, 2.0 * len - lo)
            .rev()
            .map(|s| 2.0 * len - s);
        let cuts = core::iter::once(lo)
            .chain(Merge::new(Merge::new(inner, before), after))
            .chain(core::iter::once(hi));
        // The derivatives integrate f − ℓ, ℓ(v) = f(s) + g (v − s) a line
        // through f(s) with the slope g of the move containing s: the
        // kernel's derivatives have no zeroth moment and K'', K''' no first,
        // so this changes f̃' by exactly g and f̃'', f̃''' not at all, and it
        // keeps the quadrature from cancelling f's size against w⁻⁴.
        let centre = self.raw(s);
        let k = self.segment(s);
        let (ka, kb) = (self.knots[k - 1].s, self.knots[k].s);
        let knot = |i: usize| {
            let (tip, [a, b]) = (self.knots[i].tip, self.angles[i]);
            [tip.x, tip.y, tip.z, a, b]
        };
        let (fa, fb) = (knot(k - 1), knot(k));
        let slope: [Real; 5] = core::array::from_fn(|c| (fb[c] - fa[c]) / (kb - ka));
        let mut acc = [[0.0; 5]; 4];
        acc[1] = slope;
        let mut previous = lo;
        for cut in cuts.skip(1) {
            let (a, b) = (previous, cut);
            previous = cut;
            if b - a <= 0.0 {
                continue;
            }
            let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
            for (x, wt) in GAUSS {
                let v = mid + half * x;
                let f = self.raw(v);
                let kp = kernel_poly((s - v) / w);
                for (order, value) in kp.iter().enumerate() {
                    let scale = wt * half * KERNEL_SCALE * value / w.powi(order as i32 + 1);
                    for c in 0..5 {
                        let r = if order == 0 {
                            f[c]
                        } else {
                            f[c] - centre[c] - slope[c] * (v - s)
                        };
                        acc[order][c] += scale * r;
                    }
                }
            }
        }
        let tip: [Vec3; 4] = core::array::from_fn(|o| Vec3::new(acc[o][0], acc[o][1], acc[o][2]));
        let (a, b) = (
            [acc[0][3], acc[1][3], acc[2][3]],
            [acc[0][4], acc[1][4], acc[2][4]],
        );
        let l = self.tool.length();
        let (sa, ca) = libm::sincos(a[0]);
        let (sb, cb) = libm::sincos(b[0]);
        // n_z = cos α cos β and its first two derivatives.
        let nz = ca * cb;
        let nz1 = -sa * cb * a[1] - ca * sb * b[1];
        let nz2 = -ca * cb * (a[1] * a[1] + b[1] * b[1]) + 2.0 * sa * sb * a[1] * b[1]
            - sa * cb * a[2]
            - ca * sb * b[2];
        let z = tip[0].z - l * nz;
        let task = [
            TaskVector::new(z, a[0], b[0]),
            TaskVector::new(tip[1].z - l * nz1, a[1], b[1]),
            TaskVector::new(tip[2].z - l * nz2, a[2], b[2]),
        ];
        let n = Vec3::new(sb, -sa * cb, nz);
        let axes = Vec3::new(tip[0].x - l * n.x, tip[0].y + z * (sa / ca) - l * n.y, 0.0);
        // g' and g'': n_x = sin β, n_y = −sin α cos β, and tan α.
        let (nx1, ny1) = (cb * b[1], -ca * cb * a[1] + sa * sb * b[1]);
        let nx2 = -sb * b[1] * b[1] + cb * b[2];
        let ny2 = sa * cb * (a[1] * a[1] + b[1] * b[1]) + 2.0 * ca * sb * a[1] * b[1]
            - ca * cb * a[2]
            + sa * sb * b[2];
        let tan = sa / ca;
        let tan1 = a[1] / (ca * ca);
        let tan2 = a[2] / (ca * ca) + 2.0 * sa * a[1] * a[1] / (ca * ca * ca);
        let (z1, z2) = (task[1].x, task[2].x);
        let axes_derivatives = [
            Vec3::new(
                tip[1].x - l * nx1,
                tip[1].y + z1 * tan + z * tan1 - l * ny1,
                0.0,
            ),
            Vec3::new(
                tip[2].x - l * nx2,
                tip[2].y + z2 * tan + 2.0 * z1 * tan1 + z * tan2 - l * ny2,
                0.0,
            ),
        ];
        PathSample {
            s,
            tip,
            task,
            axes,
            axes_derivatives,
        }
    }
}

/// The tool axis `R e_z = [sin β, −sin α cos β, cos α cos β]` of
/// `x = [z, α, β]` (eq 1).
#[must_use]
pub fn axis_of(x: &TaskVector) -> Vec3 {
    let (sa, ca) = libm::sincos(x.y);
    let (sb, cb) = libm::sincos(x.z);
    Vec3::new(sb, -sa * cb, ca * cb)
}

/// Two ascending runs of numbers merged in order, as they are read.
struct Merge<A: Iterator<Item = Real>, B: Iterator<Item = Real>> {
    a: core::iter::Peekable<A>,
    b: core::iter::Peekable<B>,
}

impl<A: Iterator<Item = Real>, B: Iterator<Item = Real>> Merge<A, B> {
    fn new(a: A, b: B) -> Self {
        Self {
            a: a.peekable(),
            b: b.peekable(),
        }
    }
}

impl<A: Iterator<Item = Real>, B: Iterator<Item = Real>> Iterator for Merge<A, B> {
    type Item = Real;

    fn next(&mut self) -> Option<Real> {
        match (self.a.peek(), self.b.peek()) {
            (Some(x), Some(y)) if y.total_cmp(x).is_lt() => self.b.next(),
            (Some(_), _) => self.a.next(),
            (None, _) => self.b.next(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kernel_has_unit_mass_and_its_derivatives_match_finite_differences() {
        // 8-point Gauss–Legendre is exact for the degree-8 polynomial.
        let mass: Real = GAUSS
            .iter()
            .map(|(x, w)| w * KERNEL_SCALE * kernel_poly(*x)[0])
            .sum();
        assert!((mass - 1.0).abs() < 1e-14, "{mass}");
        let h = 1e-6;
        for k in -9..=9 {
            let r = Real::from(k) / 10.0;
            let (m, c, p) = (kernel_poly(r - h), kernel_poly(r), kernel_poly(r + h));
            for o in 0..3 {
                let fd = (p[o] - m[o]) / (2.0 * h);
                assert!(
                    (fd - c[o + 1]).abs() < 1e-6,
                    "r {r} order {o}: {fd} vs {}",
                    c[o + 1]
                );
            }
        }
        assert_eq!(kernel_poly(1.0), [0.0; 4]);
    }

    #[test]
    fn the_slerp_keeps_unit_length_and_turns_at_a_constant_rate() {
        let a = Vec3::new(0.0, 0.0, 1.0);
        let b = Vec3::new(0.6, 0.0, 0.8);
        let angle = pm_core::tool::angle_between(&a, &b);
        for k in 0..=10 {
            let u = Real::from(k) / 10.0;
            let n = slerp(&a, &b, [angle, libm::sin(angle)], u);
            assert!((n.norm() - 1.0).abs() < 1e-15);
            assert!((pm_core::tool::angle_between(&a, &n) - u * angle).abs() < 1e-14);
        }
    }
}
