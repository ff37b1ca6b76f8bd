//! Reference trajectories: desired task position, velocity and acceleration
//! `(X_d, Ẋ_d, Ẍ_d)` as the controllers consume them: the paper's
//! trajectory (eq 44) and the machine-tool tests of SPEC §7, the head's
//! circle ([`CircleTest`]) and cone ([`ConeTest`]).
//!
//! ## The machine-tool tests (SPEC §7)
//! Each test is a closed tool-tip path `t(φ)` (B frame, period 2π in φ)
//! with the task coordinates `X(φ)` that put the tip of the test's
//! [`Tool`] on it, in closed form with their first two φ-derivatives
//! ([`TipPath`]). Time enters only through the tip's travel `s(t)` along
//! the path ([`FeedRamp`]): from rest at the first point `φ = 0`, the tip
//! speed `ṡ` rises to the feed `F` over the ramp time `T_r` by the quintic
//! smoothstep `ṡ = F τ³ (10 − 15τ + 6τ²)`, `τ = t / T_r`, and stays at `F`:
//! the tip's acceleration and jerk are continuous, zero at both ends of
//! the ramp, and at most `1.875 F / T_r`. The phase is the point at that
//! travel, `φ(t) = S⁻¹(σ s(t))` with `S(φ) = ∫₀^φ |∂t/∂φ| dφ` the signed arc
//! length and `σ = ±1` the sense of the test's [`Direction`], so the tip
//! speed is exactly `ṡ` (the feed after the ramp) whatever the shape:
//! `φ̇ = σ ṡ / |t'|`, `φ̈ = σ s̈ / |t'| − ṡ² (t'·t'') / |t'|⁴`, and
//! `Ẋ = X' φ̇`, `Ẍ = X'' φ̇² + X' φ̈`, all exact.
//!
//! * **Circle.** `|t'| = ρ` is constant: `φ = σ s / ρ`, and after the ramp
//!   `φ̇ = F / ρ` (SPEC §7).
//! * **Cone.** The tip path is not a circle: with `z = h − L cos θ`,
//!   `t = [L sin θ cos φ, h tan θ sin φ, h]`, an ellipse in the plane
//!   `z = h` with semi-axes `a = L sin θ` (x) and `b = h tan θ` (y) (5.2 cm
//!   and 24.1 cm for the defaults). A constant `φ̇` would move the tip
//!   4.7 times faster across the ends of the minor axis than across those
//!   of the major one, so the phase follows the arc length instead:
//!   `S(φ) = b E(φ | 1 − a²/b²)`, the incomplete elliptic integral of the
//!   second kind (Carlson's symmetric forms), inverted by a safeguarded
//!   Newton iteration.

use crate::error::TrajectoryError;
use crate::inverse_kinematics::{check_stroke, inverse_kinematics};
use crate::tool::Tool;
use crate::{Params, Real, TaskVector, Vec3};
use core::f64::consts::{PI, TAU};

/// A reference sample: `X_d`, `Ẋ_d`, `Ẍ_d` (m, rad; per s; per s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Desired task coordinates `X_d = [z, α, β]`.
    pub position: TaskVector,
    /// Desired velocity `Ẋ_d`.
    pub velocity: TaskVector,
    /// Desired acceleration `Ẍ_d`.
    pub acceleration: TaskVector,
}

impl Reference {
    /// Holding still at `x`.
    #[must_use]
    pub fn hold(x: TaskVector) -> Self {
        Self {
            position: x,
            velocity: TaskVector::zeros(),
            acceleration: TaskVector::zeros(),
        }
    }
}

/// The paper's trajectory (eq 44) at time `t` (s):
/// `α = π/6 sin 2t`, `β = π/6 cos 2t`, `z = 0.7 + 0.02 sin 2t`, with its
/// exact first and second derivatives.
#[must_use]
pub fn paper_trajectory(t: Real) -> Reference {
    let (s, c) = libm::sincos(2.0 * t);
    let a = PI / 6.0;
    Reference {
        position: TaskVector::new(0.7 + 0.02 * s, a * s, a * c),
        velocity: TaskVector::new(0.04 * c, 2.0 * a * c, -2.0 * a * s),
        acceleration: TaskVector::new(-0.08 * s, -4.0 * a * s, -4.0 * a * c),
    }
}

/// The tip speed the machine-tool tests reach: 2 m/min (SPEC §7), in m/s.
pub const DEFAULT_FEED: Real = 2.0 / 60.0;

/// The tests' ramp from rest to the feed (s): long enough that the tip's
/// acceleration stays at `1.875 F / T_r = 0.125 m/s²` at the default feed.
pub const DEFAULT_RAMP_TIME: Real = 0.5;

/// The tip height `h` of both tests (m, SPEC §7): the home pose's tip.
pub const DEFAULT_TEST_HEIGHT: Real = 0.9;

/// The circle's radius `ρ` (m, SPEC §7).
pub const DEFAULT_CIRCLE_RADIUS: Real = 0.02;

/// The cone's tilt `θ` of the tool axis from the base's z axis (rad, SPEC
/// §7: 15°).
pub const DEFAULT_CONE_TILT: Real = PI / 12.0;

/// Path points checked for reach when a test is built (every 0.5°).
const REACH_CHECKS: usize = 720;

/// The sense of travel along a test path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// Counter-clockwise, seen from the positive side of the path plane's
    /// axis (the circle from +x: from +y towards +z, decreasing φ of
    /// SPEC §7's parametrisation; the cone from +z: from +x towards +y,
    /// increasing φ).
    Ccw,
    /// Clockwise: the other way round.
    Cw,
}

impl Direction {
    /// `"ccw"` or `"cw"`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Ccw => "ccw",
            Self::Cw => "cw",
        }
    }
}

/// The tip's travel along a path at one time: distance from the first
/// point (m), speed (m/s) and acceleration along the path (m/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Travel {
    /// Distance `s` travelled since the start (m).
    pub distance: Real,
    /// Tip speed `ṡ` (m/s).
    pub speed: Real,
    /// Tangential acceleration `s̈` (m/s²).
    pub acceleration: Real,
}

/// How the tip travels along a test path (module docs): at rest until
/// `t = 0`, then its speed rises to `feed` over `ramp_time` by the quintic
/// smoothstep and stays there. The tests validate both as finite and
/// positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedRamp {
    /// The feed `F`: tip speed after the ramp (m/s).
    pub feed: Real,
    /// The ramp time `T_r` (s).
    pub ramp_time: Real,
}

impl FeedRamp {
    /// The travel at time `t` (s): with `τ = t / T_r`,
    /// `s = F T_r (5τ⁴/2 − 3τ⁵ + τ⁶)`, `ṡ = F τ³ (10 − 15τ + 6τ²)`,
    /// `s̈ = 30 F τ² (1 − τ)² / T_r` on the ramp; `s = F (t − T_r / 2)`,
    /// `ṡ = F`, `s̈ = 0` after it; all zero before `t = 0`.
    #[must_use]
    pub fn travel(&self, t: Real) -> Travel {
        let (f, tr) = (self.feed, self.ramp_time);
        if !(t > 0.0) {
            return Travel {
                distance: 0.0,
                speed: 0.0,
                acceleration: 0.0,
            };
        }
        if t >= tr {
            return Travel {
                distance: f * (t - 0.5 * tr),
                speed: f,
                acceleration: 0.0,
            };
        }
        let u = t / tr;
        let (u2, u3) = (u * u, u * u * u);
        Travel {
            distance: f * tr * u2 * u2 * (2.5 - 3.0 * u + u2),
            speed: f * u3 * (10.0 - 15.0 * u + 6.0 * u2),
            acceleration: 30.0 * f * u2 * (1.0 - u) * (1.0 - u) / tr,
        }
    }
}

/// A point of a curve parametrised by φ with its first two derivatives:
/// the tip `t(φ)` (m, m/rad, m/rad²) or the task coordinates `X(φ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// The value at φ.
    pub value: Vec3,
    /// `∂/∂φ`.
    pub d1: Vec3,
    /// `∂²/∂φ²`.
    pub d2: Vec3,
}

/// A machine-tool test (SPEC §7): a closed tool-tip path of period 2π in φ,
/// the task coordinates on it, and the tip's travel along it (module docs).
/// Implemented by [`CircleTest`] and [`ConeTest`], which are validated
/// when built, so every method is total.
pub trait TipPath {
    /// The reference tip `t(φ)` and its φ-derivatives (B frame).
    fn tip(&self, phi: Real) -> PathPoint;
    /// The task coordinates `X(φ) = [z, α, β]` that put the test's tool tip
    /// at `t(φ)`, and their φ-derivatives.
    fn task(&self, phi: Real) -> PathPoint;
    /// The signed arc length `S(φ) = ∫₀^φ |t'| dφ` of the tip path (m).
    fn arc_length(&self, phi: Real) -> Real;
    /// The inverse of [`Self::arc_length`]: the φ at signed arc length
    /// `distance` (m).
    fn phase_at(&self, distance: Real) -> Real;
    /// The tip's travel law.
    fn feed(&self) -> FeedRamp;
    /// The sense of travel.
    fn direction(&self) -> Direction;
    /// `σ = dφ/ds`'s sign: `+1.0` if the test's direction increases φ.
    fn sense(&self) -> Real;
    /// The tool whose tip follows the path.
    fn tool(&self) -> Tool;

    /// Length of the closed path, `S(2π)` (m).
    fn perimeter(&self) -> Real {
        self.arc_length(TAU)
    }

    /// Time of one revolution at the feed (s).
    fn revolution_time(&self) -> Real {
        self.perimeter() / self.feed().feed
    }

    /// The phase at time `t`: `[φ, φ̇, φ̈]` (rad, rad/s, rad/s², module docs).
    fn phase(&self, t: Real) -> [Real; 3] {
        let travel = self.feed().travel(t);
        let sigma = self.sense();
        let phi = self.phase_at(sigma * travel.distance);
        let tip = self.tip(phi);
        let v = tip.d1.norm();
        let rate = sigma * travel.speed / v;
        let acceleration = sigma * travel.acceleration / v
            - travel.speed * travel.speed * tip.d1.dot(&tip.d2) / (v * v * v * v);
        [phi, rate, acceleration]
    }

    /// The reference at time `t` (s): `X_d = X(φ)`, `Ẋ_d = X' φ̇`,
    /// `Ẍ_d = X'' φ̇² + X' φ̈` (module docs); the first point held before
    /// `t = 0`.
    fn reference(&self, t: Real) -> Reference {
        let [phi, rate, acceleration] = self.phase(t);
        let x = self.task(phi);
        Reference {
            position: x.value,
            velocity: x.d1 * rate,
            acceleration: x.d2 * (rate * rate) + x.d1 * acceleration,
        }
    }
}

/// `Ok` if `value` is finite and in `(min, max)`, else the error naming it.
fn check_range(
    name: &'static str,
    value: Real,
    min: Real,
    max: Real,
) -> Result<(), TrajectoryError> {
    if !value.is_finite() {
        return Err(TrajectoryError::NotFinite { name });
    }
    if !(value > min && value < max) {
        return Err(TrajectoryError::OutOfRange {
            name,
            value,
            min,
            max,
        });
    }
    Ok(())
}

fn check_feed(feed: &FeedRamp) -> Result<(), TrajectoryError> {
    check_range("feed", feed.feed, 0.0, Real::INFINITY)?;
    check_range("ramp_time", feed.ramp_time, 0.0, Real::INFINITY)
}

/// `Ok` if every pose of `path` checked (every 0.5° of φ) is inside the
/// stroke of `params`.
fn check_reach(params: &Params, path: &impl TipPath) -> Result<(), TrajectoryError> {
    for k in 0..REACH_CHECKS {
        let phi = TAU * k as Real / REACH_CHECKS as Real;
        let x = path.task(phi).value;
        inverse_kinematics(params, &x)
            .and_then(|limbs| check_stroke(params, &limbs.lengths))
            .map_err(|error| TrajectoryError::Unreachable { phi, error })?;
    }
    Ok(())
}

/// The settings of the head's circle (SPEC §7, ISO 230-4 style, in the y–z
/// plane); [`CircleConfig::default`] is the SPEC's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircleConfig {
    /// Radius `ρ` of the tip's circle (m).
    pub radius: Real,
    /// Height `h` of its centre `[0, 0, h]` (m).
    pub height: Real,
    /// The tip's travel law (feed in m/s, ramp in s).
    pub feed: FeedRamp,
    /// Sense of travel, seen from +x.
    pub direction: Direction,
    /// The tool.
    pub tool: Tool,
}

impl Default for CircleConfig {
    /// SPEC §7: `ρ = 20 mm`, `h = 0.9 m`, feed 2 m/min
    /// ([`DEFAULT_FEED`]) after a [`DEFAULT_RAMP_TIME`] ramp, counter-
    /// clockwise, the default tool.
    fn default() -> Self {
        Self {
            radius: DEFAULT_CIRCLE_RADIUS,
            height: DEFAULT_TEST_HEIGHT,
            feed: FeedRamp {
                feed: DEFAULT_FEED,
                ramp_time: DEFAULT_RAMP_TIME,
            },
            direction: Direction::Ccw,
            tool: Tool::default(),
        }
    }
}

/// The head's circle (SPEC §7): tip `t = [0, ρ sin φ, h + ρ cos φ]`, put
/// there by `α = atan2(−t_y, t_z)`, `z = t_z − L cos α`, `β = 0`. Built
/// only by [`CircleTest::new`]; [`TipPath`] gives its reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircleTest {
    config: CircleConfig,
}

impl CircleTest {
    /// Validates `config` for the machine `params`.
    ///
    /// # Errors
    /// [`TrajectoryError::NotFinite`] or [`TrajectoryError::OutOfRange`] for
    /// a setting that is not finite, a height ≤ 0, a radius outside
    /// `(0, height)`, a feed or ramp time ≤ 0;
    /// [`TrajectoryError::Unreachable`] if a point of the circle needs a
    /// pose outside the stroke of `params`.
    pub fn new(params: &Params, config: CircleConfig) -> Result<Self, TrajectoryError> {
        check_range("height", config.height, 0.0, Real::INFINITY)?;
        check_range("radius", config.radius, 0.0, config.height)?;
        check_feed(&config.feed)?;
        let test = Self { config };
        check_reach(params, &test)?;
        Ok(test)
    }

    /// The validated settings.
    #[must_use]
    pub const fn config(&self) -> &CircleConfig {
        &self.config
    }
}

impl TipPath for CircleTest {
    fn tip(&self, phi: Real) -> PathPoint {
        let rho = self.config.radius;
        let (s, c) = libm::sincos(phi);
        PathPoint {
            value: Vec3::new(0.0, rho * s, self.config.height + rho * c),
            d1: Vec3::new(0.0, rho * c, -rho * s),
            d2: Vec3::new(0.0, -rho * s, -rho * c),
        }
    }

    fn task(&self, phi: Real) -> PathPoint {
        let (rho, h, l) = (
            self.config.radius,
            self.config.height,
            self.config.tool.length(),
        );
        let tip = self.tip(phi);
        let (u, w) = (tip.value.y, tip.value.z);
        let (w1, w2) = (tip.d1.z, tip.d2.z);
        let (s, c) = libm::sincos(phi);
        // α = atan2(−t_y, t_z): α' = −N / D with N = t_y' t_z − t_y t_z' and
        // D = t_y² + t_z², which for the circle are ρ² + ρ h cos φ and
        // h² + ρ² + 2 h ρ cos φ (≥ (h − ρ)² > 0); N' = −ρ h sin φ and
        // D' = −2 ρ h sin φ give α''.
        let alpha = libm::atan2(-u, w);
        let (d, n) = (u * u + w * w, rho * rho + rho * h * c);
        let a1 = -n / d;
        let a2 = rho * h * s * (d - 2.0 * n) / (d * d);
        let (sa, ca) = libm::sincos(alpha);
        PathPoint {
            value: Vec3::new(w - l * ca, alpha, 0.0),
            d1: Vec3::new(w1 + l * sa * a1, a1, 0.0),
            d2: Vec3::new(w2 + l * (ca * a1 * a1 + sa * a2), a2, 0.0),
        }
    }

    fn arc_length(&self, phi: Real) -> Real {
        self.config.radius * phi
    }

    fn phase_at(&self, distance: Real) -> Real {
        distance / self.config.radius
    }

    fn feed(&self) -> FeedRamp {
        self.config.feed
    }

    fn direction(&self) -> Direction {
        self.config.direction
    }

    fn sense(&self) -> Real {
        // Seen from +x (y right, z up), increasing φ runs from +z towards
        // +y: clockwise.
        match self.config.direction {
            Direction::Ccw => -1.0,
            Direction::Cw => 1.0,
        }
    }

    fn tool(&self) -> Tool {
        self.config.tool
    }
}

/// The settings of the head's cone (SPEC §7, NAS 979 / ISO 10791-7 style);
/// [`ConeConfig::default`] is the SPEC's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConeConfig {
    /// Tilt `θ` of the tool axis from the base's z axis (rad).
    pub tilt: Real,
    /// Height `h` of the tip (m).
    pub height: Real,
    /// The tip's travel law (feed in m/s, ramp in s).
    pub feed: FeedRamp,
    /// Sense of the precession, seen from +z.
    pub direction: Direction,
    /// The tool.
    pub tool: Tool,
}

impl Default for ConeConfig {
    /// SPEC §7: `θ = 15°`, `h = 0.9 m`, tip feed 2 m/min ([`DEFAULT_FEED`])
    /// after a [`DEFAULT_RAMP_TIME`] ramp, counter-clockwise, the default
    /// tool (`L = 0.2 m`).
    fn default() -> Self {
        Self {
            tilt: DEFAULT_CONE_TILT,
            height: DEFAULT_TEST_HEIGHT,
            feed: FeedRamp {
                feed: DEFAULT_FEED,
                ramp_time: DEFAULT_RAMP_TIME,
            },
            direction: Direction::Ccw,
            tool: Tool::default(),
        }
    }
}

/// The head's cone (SPEC §7): the tool axis
/// `n = R e_z = [sin θ cos φ, sin θ sin φ, cos θ]` precesses at the tilt θ,
/// `β = asin(n_x)`, `α = atan2(−n_y, n_z)`, and `z = h − L cos θ` keeps the
/// tip at height h, on the ellipse `[L sin θ cos φ, h tan θ sin φ, h]`
/// (module docs). Built only by [`ConeTest::new`]; [`TipPath`] gives its
/// reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConeTest {
    config: ConeConfig,
    /// Semi-axes `a = L sin θ` (x) and `b = h tan θ` (y) of the tip's
    /// ellipse (m).
    axes: [Real; 2],
    /// `S(2π)` (m).
    perimeter: Real,
}

impl ConeTest {
    /// Validates `config` for the machine `params`.
    ///
    /// # Errors
    /// [`TrajectoryError::NotFinite`] or [`TrajectoryError::OutOfRange`] for
    /// a setting that is not finite, a tilt outside `(0, π/2)`, a height,
    /// feed or ramp time ≤ 0; [`TrajectoryError::Unreachable`] if a point
    /// of the cone needs a pose outside the stroke of `params` (a tilt or
    /// height the head cannot reach).
    pub fn new(params: &Params, config: ConeConfig) -> Result<Self, TrajectoryError> {
        check_range("tilt", config.tilt, 0.0, PI / 2.0)?;
        check_range("height", config.height, 0.0, Real::INFINITY)?;
        check_feed(&config.feed)?;
        let (s, c) = libm::sincos(config.tilt);
        let axes = [config.tool.length() * s, config.height * s / c];
        let mut test = Self {
            config,
            axes,
            perimeter: 0.0,
        };
        test.perimeter = 4.0 * test.ellipse_scale() * complete_elliptic_e(test.parameter());
        check_reach(params, &test)?;
        Ok(test)
    }

    /// The validated settings.
    #[must_use]
    pub const fn config(&self) -> &ConeConfig {
        &self.config
    }

    /// The semi-axes `[a, b] = [L sin θ, h tan θ]` of the tip's ellipse
    /// in the plane `z = h` (m).
    #[must_use]
    pub const fn semi_axes(&self) -> [Real; 2] {
        self.axes
    }

    /// `b`: `|t'(φ)| = b √(1 − m sin² φ)`.
    const fn ellipse_scale(&self) -> Real {
        self.axes[1]
    }

    /// `m = 1 − a²/b²` (negative if `a > b`).
    fn parameter(&self) -> Real {
        let [a, b] = self.axes;
        1.0 - (a / b) * (a / b)
    }
}

impl TipPath for ConeTest {
    fn perimeter(&self) -> Real {
        self.perimeter
    }

    fn tip(&self, phi: Real) -> PathPoint {
        let ([a, b], h) = (self.axes, self.config.height);
        let (s, c) = libm::sincos(phi);
        PathPoint {
            value: Vec3::new(a * c, b * s, h),
            d1: Vec3::new(-a * s, b * c, 0.0),
            d2: Vec3::new(-a * c, -b * s, 0.0),
        }
    }

    fn task(&self, phi: Real) -> PathPoint {
        let (st, ct) = libm::sincos(self.config.tilt);
        let tt = st / ct;
        let (s, c) = libm::sincos(phi);
        let z = self.config.height - self.config.tool.length() * ct;
        // α = atan2(−sin θ sin φ, cos θ) = −atan(tan θ sin φ).
        let e = 1.0 + tt * tt * s * s;
        let alpha = libm::atan2(-st * s, ct);
        let a1 = -tt * c / e;
        let a2 = tt * s * (e + 2.0 * tt * tt * c * c) / (e * e);
        // β = asin(sin θ cos φ), cos β = √q.
        let q = 1.0 - st * st * c * c;
        let rq = libm::sqrt(q);
        let beta = libm::asin(st * c);
        let b1 = -st * s / rq;
        let b2 = -st * ct * ct * c / (q * rq);
        PathPoint {
            value: Vec3::new(z, alpha, beta),
            d1: Vec3::new(0.0, a1, b1),
            d2: Vec3::new(0.0, a2, b2),
        }
    }

    fn arc_length(&self, phi: Real) -> Real {
        self.ellipse_scale() * elliptic_e(phi, self.parameter())
    }

    fn phase_at(&self, distance: Real) -> Real {
        // Whole revolutions, then the remainder in [0, P) by Newton's
        // method on S(φ) − r, kept inside the bracket [lo, hi] (bisection
        // where a step would leave it). S is increasing with S' = |t'| ≥ a.
        let p = self.perimeter;
        let turns = libm::floor(distance / p);
        let r = distance - turns * p;
        let (mut lo, mut hi) = (0.0, TAU);
        let mut phi = TAU * r / p;
        for _ in 0..100 {
            let f = self.arc_length(phi) - r;
            if f < 0.0 {
                lo = phi;
            } else {
                hi = phi;
            }
            let newton = phi - f / self.tip(phi).d1.norm();
            let next = if newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            let step = next - phi;
            phi = next;
            if step.abs() <= 4.0 * Real::EPSILON * TAU {
                break;
            }
        }
        TAU * turns + phi
    }

    fn feed(&self) -> FeedRamp {
        self.config.feed
    }

    fn direction(&self) -> Direction {
        self.config.direction
    }

    fn sense(&self) -> Real {
        // Seen from +z (x right, y up), increasing φ runs from +x towards
        // +y: counter-clockwise.
        match self.config.direction {
            Direction::Ccw => 1.0,
            Direction::Cw => -1.0,
        }
    }

    fn tool(&self) -> Tool {
        self.config.tool
    }
}

/// Carlson's `R_F(x, y, z)` (x, y, z ≥ 0, at most one zero) by the
/// duplication theorem, to double precision (Carlson 1995, *Numerical
/// computation of real or complex elliptic integrals*).
fn carlson_rf(x: Real, y: Real, z: Real) -> Real {
    let (mut x, mut y, mut z) = (x, y, z);
    let mut mean = (x + y + z) / 3.0;
    for _ in 0..64 {
        let (sx, sy, sz) = (libm::sqrt(x), libm::sqrt(y), libm::sqrt(z));
        let lambda = sx * (sy + sz) + sy * sz;
        x = 0.25 * (x + lambda);
        y = 0.25 * (y + lambda);
        z = 0.25 * (z + lambda);
        mean = (x + y + z) / 3.0;
        let dev = ((mean - x).abs())
            .max((mean - y).abs())
            .max((mean - z).abs());
        if dev <= 1e-3 * mean {
            break;
        }
    }
    let (dx, dy) = ((mean - x) / mean, (mean - y) / mean);
    let dz = -(dx + dy);
    let e2 = dx * dy - dz * dz;
    let e3 = dx * dy * dz;
    (1.0 - e2 / 10.0 + e3 / 14.0 + e2 * e2 / 24.0 - 3.0 * e2 * e3 / 44.0) / libm::sqrt(mean)
}

/// Carlson's `R_D(x, y, z)` (x, y ≥ 0, at most one zero, z > 0), as
/// [`carlson_rf`].
fn carlson_rd(x: Real, y: Real, z: Real) -> Real {
    let (mut x, mut y, mut z) = (x, y, z);
    let (mut sum, mut scale) = (0.0, 1.0);
    let mut mean = (x + y + 3.0 * z) / 5.0;
    for _ in 0..64 {
        let (sx, sy, sz) = (libm::sqrt(x), libm::sqrt(y), libm::sqrt(z));
        let lambda = sx * (sy + sz) + sy * sz;
        sum += scale / (sz * (z + lambda));
        scale *= 0.25;
        x = 0.25 * (x + lambda);
        y = 0.25 * (y + lambda);
        z = 0.25 * (z + lambda);
        mean = (x + y + 3.0 * z) / 5.0;
        let dev = ((mean - x).abs())
            .max((mean - y).abs())
            .max((mean - z).abs());
        if dev <= 1e-3 * mean {
            break;
        }
    }
    let (dx, dy) = ((mean - x) / mean, (mean - y) / mean);
    let dz = -(dx + dy) / 3.0;
    let ea = dx * dy;
    let eb = dz * dz;
    let ec = ea - eb;
    let ed = ea - 6.0 * eb;
    let ee = ed + ec + ec;
    let series = 1.0
        + ed * (-3.0 / 14.0 + 9.0 / 88.0 * ed - 9.0 / 52.0 * dz * ee)
        + dz * (ee / 6.0 + dz * (-9.0 / 22.0 * ec + dz * 3.0 / 26.0 * ea));
    3.0 * sum + scale * series / (mean * libm::sqrt(mean))
}

/// The complete elliptic integral of the second kind `E(m)` (`m < 1`).
fn complete_elliptic_e(m: Real) -> Real {
    let y = 1.0 - m;
    carlson_rf(0.0, y, 1.0) - m / 3.0 * carlson_rd(0.0, y, 1.0)
}

/// The incomplete elliptic integral of the second kind
/// `E(φ | m) = ∫₀^φ √(1 − m sin² u) du` for any real φ (`m < 1`):
/// `E(φ + kπ) = E(φ) + 2k E(m)`, and on `|φ| ≤ π/2`
/// `E = s R_F(c², 1 − m s², 1) − m s³ R_D(c², 1 − m s², 1) / 3`.
fn elliptic_e(phi: Real, m: Real) -> Real {
    let k = libm::round(phi / PI);
    let (s, c) = libm::sincos(phi - k * PI);
    let y = 1.0 - m * s * s;
    let part = s * carlson_rf(c * c, y, 1.0) - m / 3.0 * s * s * s * carlson_rd(c * c, y, 1.0);
    2.0 * k * complete_elliptic_e(m) + part
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_central_differences() {
        let h = 1e-5;
        for k in 0..50 {
            let t = f64::from(k) * 0.1;
            let (r, plus, minus) = (
                paper_trajectory(t),
                paper_trajectory(t + h),
                paper_trajectory(t - h),
            );
            assert!(((plus.position - minus.position) / (2.0 * h) - r.velocity).amax() < 1e-8);
            assert!(((plus.velocity - minus.velocity) / (2.0 * h) - r.acceleration).amax() < 1e-8);
        }
    }
}
