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
//! * [`run`]: the planned program on a pm-sim scenario with the contour
//!   deviation at the tip, cycle time, peak forces and where the feed
//!   was limited.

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
