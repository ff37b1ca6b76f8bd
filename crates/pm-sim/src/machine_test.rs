//! The machine-tool tests (SPEC §7) as scenarios: the head's circle and its
//! cone (pm-core [`CircleTest`], [`ConeTest`]) run through
//! [`crate::scenario::run_with_reference`], with the contour error of the
//! tool tip against the reference tip path.
//!
//! * [`MachineTest`]: either test, built from [`TestSettings`] (the SPEC's
//!   defaults) for a tool and a machine; what `pm-sim paper --trajectory`,
//!   `pmech.simulate_paper(trajectory=…)` and the daemon's
//!   `[reference] source` run.
//! * [`ContourPath`]: the contour error, the distance from the actual tip
//!   to the nearest point of the closed reference path, found on a dense
//!   sampling of the path ([`ContourPath::SAMPLES`] points) and refined by
//!   a safeguarded Newton iteration on `(t(φ) − q) · t'(φ) = 0` between the
//!   nearest sample's neighbours; with its signed component along the
//!   path's outward normal in its plane (the radial deviation of a
//!   circularity test).
//! * [`run_test`]: a run of a test, every sample's [`ContourPoint`], and
//!   the [`ContourReport`] over the whole revolutions after the ramp in
//!   the run's metrics.
//! * [`write_polar_csv`]: the circularity plot's data, deviation against
//!   phase (`python -m pmech.figures` draws it).

use crate::metrics::{ContourPoint, ContourReport, RevolutionWindow};
use crate::scenario::{RunResult, Sample, Scenario, SimError, run_with_reference};
use core::f64::consts::TAU;
use pm_core::tool::{Tool, tool_tracking};
use pm_core::trajectory::{
    CircleConfig, CircleTest, ConeConfig, ConeTest, DEFAULT_CIRCLE_RADIUS, DEFAULT_CONE_TILT,
    DEFAULT_FEED, DEFAULT_RAMP_TIME, DEFAULT_TEST_HEIGHT, Direction, FeedRamp, Reference, TipPath,
};
use pm_core::{Params, Real, TrajectoryError, Vec3};
use std::io::Write;

/// Which machine-tool test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TestKind {
    /// The head's circle in the y–z plane (ISO 230-4 style).
    Circle,
    /// The head's cone (NAS 979 / ISO 10791-7 style).
    Cone,
}

impl TestKind {
    /// `"circle"` or `"cone"`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Circle => "circle",
            Self::Cone => "cone",
        }
    }
}

/// The settings of either test (SI units); each test reads the ones it
/// has. [`TestSettings::default`] is the SPEC's (§7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestSettings {
    /// Sense of travel (the circle seen from +x, the cone from +z).
    pub direction: Direction,
    /// The circle's radius ρ (m).
    pub radius: Real,
    /// The cone's tilt θ (rad).
    pub tilt: Real,
    /// The tip height h: the circle's centre, the cone's tip plane (m).
    pub height: Real,
    /// The tip feed after the ramp (m/s).
    pub feed: Real,
    /// The ramp from rest to the feed (s).
    pub ramp_time: Real,
}

impl Default for TestSettings {
    /// ρ = 20 mm, θ = 15°, h = 0.9 m, 2 m/min after a 0.5 s ramp,
    /// counter-clockwise.
    fn default() -> Self {
        Self {
            direction: Direction::Ccw,
            radius: DEFAULT_CIRCLE_RADIUS,
            tilt: DEFAULT_CONE_TILT,
            height: DEFAULT_TEST_HEIGHT,
            feed: DEFAULT_FEED,
            ramp_time: DEFAULT_RAMP_TIME,
        }
    }
}

/// A validated machine-tool test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MachineTest {
    /// The head's circle.
    Circle(CircleTest),
    /// The head's cone.
    Cone(ConeTest),
}

impl MachineTest {
    /// The test `kind` with `settings` for `tool` on the machine `params`.
    ///
    /// # Errors
    /// [`TrajectoryError`] naming the setting that is out of range, or the
    /// first point out of the head's reach.
    pub fn new(
        kind: TestKind,
        settings: &TestSettings,
        tool: Tool,
        params: &Params,
    ) -> Result<Self, TrajectoryError> {
        let feed = FeedRamp {
            feed: settings.feed,
            ramp_time: settings.ramp_time,
        };
        Ok(match kind {
            TestKind::Circle => Self::Circle(CircleTest::new(
                params,
                CircleConfig {
                    radius: settings.radius,
                    height: settings.height,
                    feed,
                    direction: settings.direction,
                    tool,
                },
            )?),
            TestKind::Cone => Self::Cone(ConeTest::new(
                params,
                ConeConfig {
                    tilt: settings.tilt,
                    height: settings.height,
                    feed,
                    direction: settings.direction,
                    tool,
                },
            )?),
        })
    }

    /// The test's path and time law.
    #[must_use]
    pub fn path(&self) -> &dyn TipPath {
        match self {
            Self::Circle(c) => c,
            Self::Cone(c) => c,
        }
    }

    /// Which test.
    #[must_use]
    pub const fn kind(&self) -> TestKind {
        match self {
            Self::Circle(_) => TestKind::Circle,
            Self::Cone(_) => TestKind::Cone,
        }
    }

    /// The reference at time `t` (s).
    #[must_use]
    pub fn reference(&self, t: Real) -> Reference {
        self.path().reference(t)
    }

    /// A run's length for the ramp and `revolutions` whole revolutions
    /// after it, rounded up to whole samples of `sample_time` (s).
    #[must_use]
    pub fn duration(&self, revolutions: usize, sample_time: Real) -> Real {
        let p = self.path();
        let t = p.feed().ramp_time + revolutions as Real * p.revolution_time();
        (t / sample_time - 1e-9).ceil() * sample_time
    }

    /// The whole revolutions after the ramp in a run whose samples end at
    /// `end` (s): `[T_r, T_r + n P)` for the largest such `n ≥ 1`, or
    /// `None` if the run does not complete one.
    #[must_use]
    pub fn window(&self, end: Real) -> Option<RevolutionWindow> {
        let p = self.path();
        let (start, period) = (p.feed().ramp_time, p.revolution_time());
        let n = ((end - start) / period + 1e-9).floor();
        (n >= 1.0).then_some(RevolutionWindow {
            start,
            end: start + n * period,
            revolutions: n as usize,
        })
    }
}

/// The point of a reference tip path nearest to a tip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// Its phase φ in `[0, 2π)` (rad).
    pub phase: Real,
    /// The distance from the tip (m).
    pub distance: Real,
    /// The offset's signed component along the path's outward normal in
    /// its plane (m; positive outside the closed path).
    pub deviation: Real,
}

/// A test's reference tip path, sampled for nearest-point queries (module
/// docs).
#[derive(Debug, Clone)]
pub struct ContourPath {
    test: MachineTest,
    points: Vec<Vec3>,
}

impl ContourPath {
    /// Samples of the path, equally spaced in φ.
    pub const SAMPLES: usize = 2048;

    /// The reference tip path of `test`.
    #[must_use]
    pub fn new(test: MachineTest) -> Self {
        let points = (0..Self::SAMPLES)
            .map(|k| test.path().tip(Self::phase_of(k)).value)
            .collect();
        Self { test, points }
    }

    fn phase_of(k: usize) -> Real {
        TAU * k as Real / ContourPath::SAMPLES as Real
    }

    /// The path point nearest `tip` (B frame, m).
    #[must_use]
    pub fn nearest(&self, tip: &Vec3) -> Nearest {
        let path = self.test.path();
        let best = self
            .points
            .iter()
            .map(|p| (p - tip).norm_squared())
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(0, |(k, _)| k);
        let step = TAU / Self::SAMPLES as Real;
        let mut phi = Self::phase_of(best);
        // g(φ) = (t(φ) − q)·t'(φ) = ½ d|t − q|²/dφ changes sign at the
        // nearest point, between the best sample's neighbours.
        let g = |phi: Real| {
            let p = path.tip(phi);
            (p.value - tip).dot(&p.d1)
        };
        let (mut lo, mut hi) = (phi - step, phi + step);
        if g(lo) <= 0.0 && g(hi) >= 0.0 {
            for _ in 0..60 {
                let p = path.tip(phi);
                let r = p.value - tip;
                let gv = r.dot(&p.d1);
                if gv < 0.0 {
                    lo = phi;
                } else {
                    hi = phi;
                }
                let slope = p.d1.norm_squared() + r.dot(&p.d2);
                let newton = phi - gv / slope;
                let next = if slope > 0.0 && newton > lo && newton < hi {
                    newton
                } else {
                    0.5 * (lo + hi)
                };
                let moved = (next - phi).abs();
                phi = next;
                if moved <= 1e-15 {
                    break;
                }
            }
        }
        let p = path.tip(phi);
        let offset = tip - p.value;
        let tangent = p.d1.normalize();
        let inward = (p.d2 - tangent * p.d2.dot(&tangent)).normalize();
        Nearest {
            phase: phi.rem_euclid(TAU),
            distance: offset.norm(),
            deviation: -offset.dot(&inward),
        }
    }

    /// The contour point of a run's sample: the tip of `tool` at the true
    /// pose against the path and against the reference's tip.
    #[must_use]
    pub fn point(&self, tool: &Tool, s: &Sample) -> ContourPoint {
        let phase_d = self.test.path().phase(s.t)[0].rem_euclid(TAU);
        match tool_tracking(tool, &s.task, &s.reference.position) {
            Ok(t) => {
                let n = self.nearest(&t.tip);
                ContourPoint {
                    t: s.t,
                    phase_d,
                    phase: n.phase,
                    contour: n.distance,
                    deviation: n.deviation,
                    tracking: t.tip_error,
                }
            }
            Err(_) => ContourPoint {
                t: s.t,
                phase_d,
                phase: Real::NAN,
                contour: Real::NAN,
                deviation: Real::NAN,
                tracking: Real::NAN,
            },
        }
    }
}

/// A machine-tool test's run.
#[derive(Debug, Clone)]
pub struct TestRun {
    /// The run; its metrics hold the [`ContourReport`] if the run
    /// completed a whole revolution after the ramp.
    pub result: RunResult,
    /// Every sample's contour point.
    pub points: Vec<ContourPoint>,
}

/// Runs `scenario` tracking `test`, with the test's tool (which replaces
/// the scenario's, so the metrics and the contour are of one tip);
/// `observe` sees every sample and its contour point as they are made.
///
/// # Errors
/// As [`crate::scenario::run`].
pub fn run_test(
    scenario: &Scenario,
    test: &MachineTest,
    mut observe: impl FnMut(&Sample, &ContourPoint),
) -> Result<TestRun, SimError> {
    let scenario = Scenario {
        tool: test.path().tool(),
        ..*scenario
    };
    let contour = ContourPath::new(*test);
    let mut points = Vec::new();
    let mut result = run_with_reference(
        &scenario,
        |t| test.reference(t),
        |s| {
            let p = contour.point(&scenario.tool, s);
            observe(s, &p);
            points.push(p);
        },
    )?;
    let end = result
        .samples
        .last()
        .map(|s| s.t + scenario.controller.sample_time);
    if let Some(window) = end.and_then(|e| test.window(e)) {
        result.metrics.contour = Some(ContourReport::new(
            test.kind().name(),
            test.path().direction().name(),
            window,
            &points,
        ));
    }
    Ok(TestRun { result, points })
}

/// The polar data of a circularity plot as CSV: one row per contour point
/// inside the report's window, with the test and direction, time (s), the
/// reference's and the nearest point's phase (rad), contour error, signed
/// normal deviation and tip tracking error (m).
///
/// # Errors
/// I/O errors of `out`.
pub fn write_polar_csv(
    out: &mut impl Write,
    report: &ContourReport,
    points: &[ContourPoint],
) -> std::io::Result<()> {
    writeln!(
        out,
        "test,direction,t,phase_d,phase,contour,deviation,tracking"
    )?;
    let window = report.window();
    for p in points.iter().filter(|p| window.contains(p.t)) {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{}",
            report.test,
            report.direction,
            p.t,
            p.phase_d,
            p.phase,
            p.contour,
            p.deviation,
            p.tracking
        )?;
    }
    Ok(())
}
