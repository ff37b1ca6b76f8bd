//! Tool paths from CAM (issue 35, SPEC §8): cutter-location data in,
//! a time-optimal, jerk-limited motion of the head out, run in pm-sim.
//!
//! Planning is apart from following (STYLE 24): each step is a pure
//! function of its input with an error that names the file and the line.
//! * [`reader`]: CSV CL points and the APT CLDATA subset → [`Program`];
//! * [`geometry`]: part frame → base frame, linear moves with the tool
//!   vector slerped, smoothing within ε, the head/axes split →
//!   [`SmoothPath`];
//! * [`topp`]: stage (a), the time-optimal parametrisation by reachability
//!   under the feed, joint speeds, tip acceleration and the four drive
//!   forces with the redundancy used → [`Profile`] (the maximal
//!   path-speed curve);
//! * [`motion`]: stage (b), the tip jerk limit that never breaks stage
//!   (a)'s bounds, from rest to rest → [`Motion`], the samples the
//!   controller follows;
//! * [`feed`]: feed override and feed hold along a motion, in real time
//!   without re-planning → [`feed::Feed`];
//! * [`run`]: the planned program on a pm-sim scenario with the contour
//!   deviation at the tip, cycle time, peak forces and where the feed
//!   was limited.

pub mod feed;
pub mod geometry;
pub mod motion;
pub mod reader;
pub mod run;
pub mod topp;

pub use geometry::{GeometrySettings, SmoothPath};
pub use motion::{JerkSettings, Motion};
pub use reader::{ClPoint, Format, Program, ReadError, Reason, parse_program, read_program};
pub use topp::{Active, Limits, Problem, Profile};

use pm_core::{Params, Real};

/// Everything the planner needs besides the program and the machine.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanSettings {
    /// Frames, tool, smoothing tolerance, rapid feed.
    pub geometry: GeometrySettings,
    /// Stage (a)'s limits.
    pub limits: Limits,
    /// Stage (b)'s limit and the output period.
    pub jerk: JerkSettings,
    /// Grid points, [`MIN_GRID`] to [`MAX_GRID`]; `None`: one every half
    /// of the smoothing's half-width, at least 200 and at most
    /// [`MAX_GRID`].
    pub grid: Option<usize>,
}

/// The planner's options as `pm-sim path` takes them and the daemon's
/// `[reference.path]` table holds them, in the units a machine-tool user
/// states them (one set of names and defaults for both).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanOptions {
    /// Smoothing tolerance ε (µm).
    pub tolerance_um: Real,
    /// Tip jerk limit (m/s³).
    pub tip_jerk: Real,
    /// Tip acceleration limit along the path (m/s²).
    pub tip_acceleration: Real,
    /// Joint (limb) speed limit (m/s).
    pub joint_speed: Real,
    /// The planner's force bound per limb (N): the drives' 2000 N less
    /// the feedback margin.
    pub force_bound: Real,
    /// Machine rapid feed for RAPID moves (m/min).
    pub rapid_m_min: Real,
    /// Grid points (default: by the smoothing).
    pub grid: Option<usize>,
    /// The tangential tip acceleration of a feed override change or a
    /// hold at the plan's top speed (m/s², [`feed`]).
    pub feed_acceleration: Real,
}

impl Default for PlanOptions {
    fn default() -> Self {
        Self {
            tolerance_um: geometry::DEFAULT_TOLERANCE * 1e6,
            tip_jerk: motion::DEFAULT_TIP_JERK,
            tip_acceleration: topp::DEFAULT_TIP_ACCELERATION,
            joint_speed: topp::DEFAULT_JOINT_SPEED,
            force_bound: pm_core::control::hybrid::DEFAULT_FORCE_LIMIT
                - topp::DEFAULT_FEEDBACK_MARGIN,
            rapid_m_min: geometry::DEFAULT_RAPID_FEED * 60.0,
            grid: None,
            feed_acceleration: feed::DEFAULT_FEED_ACCELERATION,
        }
    }
}

impl PlanOptions {
    /// The planner's model, settings and the feed override's profile for
    /// the controller's params file `file` (its model and friction table,
    /// [`run::machine_limits`]) and the controller's period `sample_time`
    /// (s). Ranges are checked by the planner.
    #[must_use]
    pub fn settings(
        &self,
        file: Option<&crate::params_file::ParamsFile>,
        sample_time: Real,
    ) -> (Params, PlanSettings, feed::FeedSettings) {
        let limits = Limits {
            force: pm_core::distribution::ForceBounds::symmetric(self.force_bound),
            joint_speed: self.joint_speed,
            tip_acceleration: Some(self.tip_acceleration),
            ..Limits::default()
        };
        let (params, limits) = run::machine_limits(file, limits);
        let settings = PlanSettings {
            geometry: GeometrySettings {
                tolerance: self.tolerance_um * 1e-6,
                rapid_feed: self.rapid_m_min / 60.0,
                ..GeometrySettings::default()
            },
            limits,
            jerk: JerkSettings {
                tip_jerk: self.tip_jerk,
                sample_time,
            },
            grid: self.grid,
        };
        let feed = feed::FeedSettings {
            acceleration: self.feed_acceleration,
            ..feed::FeedSettings::default()
        };
        (params, settings, feed)
    }
}

/// A planned program.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The smoothed path.
    pub path: SmoothPath,
    /// Its grid and constraints.
    pub problem: Problem,
    /// Stages (a) and (b).
    pub motion: Motion,
}

/// The fewest grid points a plan takes: both ends and one between.
pub const MIN_GRID: usize = 3;
/// The most grid points a plan takes (a larger grid would only exhaust
/// the memory: each point holds its constraints' rows).
pub const MAX_GRID: usize = 200_000;

/// The grid size for `path` (see [`PlanSettings::grid`]).
#[must_use]
pub fn default_grid(path: &SmoothPath) -> usize {
    let w = path.deviation().half_width;
    ((path.length() / (0.5 * w)).ceil() as usize + 1).clamp(200, MAX_GRID)
}

/// Plans `program` for the controller's model `params` (module docs).
///
/// # Errors
/// [`ReadError`] naming the file, the line and the reason: settings out
/// of range (a grid outside [`MIN_GRID`]–[`MAX_GRID`] among them), a
/// path out of the workspace (less the stroke margin), no admissible
/// motion.
pub fn plan_program(
    program: &Program,
    params: &Params,
    settings: &PlanSettings,
) -> Result<Plan, ReadError> {
    if let Some(n) = settings.grid
        && !(MIN_GRID..=MAX_GRID).contains(&n)
    {
        return Err(ReadError::setting(
            &program.file,
            &format!("the grid must have {MIN_GRID} to {MAX_GRID} points, got {n}"),
        ));
    }
    let path = SmoothPath::new(program, &settings.geometry, settings.grid.unwrap_or(2000))?;
    let grid = settings.grid.unwrap_or_else(|| default_grid(&path));
    let problem = Problem::new(&path, params, &settings.limits, grid)?;
    let motion = motion::plan_motion(&problem, &path, params, &settings.jerk)?;
    Ok(Plan {
        path,
        problem,
        motion,
    })
}

/// The stretches of the path where each constraint class limited the
/// feed: `(class, s_start, s_end)` (m), merged over consecutive grid
/// points of stage (a)'s maximal curve.
#[must_use]
pub fn limited_stretches(profile: &Profile) -> Vec<(&'static str, Real, Real)> {
    let mut out: Vec<(&'static str, Real, Real)> = Vec::new();
    for (s, a) in profile.s.iter().zip(&profile.active) {
        let class = a.class();
        match out.last_mut() {
            Some(last) if last.0 == class => last.2 = *s,
            _ => out.push((class, *s, *s)),
        }
    }
    out
}
