//! `pm-sim paper --trajectory circle|cone`: the machine-tool tests' options
//! (SPEC §7, pm_sim::machine_test), in the units a machine-tool test
//! states them (mm are m here, the tilt in degrees, the feed in m/min).

use clap::ValueEnum;
use pm_core::Params;
use pm_core::tool::{DEFAULT_TOOL_LENGTH, Tool};
use pm_core::trajectory::{
    DEFAULT_CIRCLE_RADIUS, DEFAULT_FEED, DEFAULT_RAMP_TIME, DEFAULT_TEST_HEIGHT, Direction,
};
use pm_sim::machine_test::{MachineTest, TestKind, TestSettings, write_polar_csv};
use pm_sim::metrics::{ContourPoint, Metrics};
use std::path::PathBuf;

/// The reference a run tracks.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TrajectoryArg {
    /// The paper's trajectory (eq 44).
    Paper,
    /// The head's circle in the y–z plane (SPEC §7, ISO 230-4 style).
    Circle,
    /// The head's cone (SPEC §7, NAS 979 style).
    Cone,
}

/// The sense of a test's travel.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DirectionArg {
    /// Counter-clockwise (the circle seen from +x, the cone from +z).
    Ccw,
    /// Clockwise.
    Cw,
}

/// The options of the machine-tool tests (SPEC §7 defaults).
#[derive(clap::Args)]
pub struct MachineTestArgs {
    /// Sense of travel of the circle or cone.
    #[arg(long, value_enum, default_value_t = DirectionArg::Ccw)]
    direction: DirectionArg,
    /// The circle's radius ρ (m).
    #[arg(long, default_value_t = DEFAULT_CIRCLE_RADIUS)]
    radius: f64,
    /// The cone's tilt θ of the tool axis from z (degrees).
    #[arg(long, default_value_t = 15.0)]
    tilt_deg: f64,
    /// The tip height h: the circle's centre, the cone's tip plane (m).
    #[arg(long, default_value_t = DEFAULT_TEST_HEIGHT)]
    height: f64,
    /// The tip feed after the ramp (m/min).
    #[arg(long, default_value_t = DEFAULT_FEED * 60.0)]
    feed_m_min: f64,
    /// The ramp from rest to the feed (s).
    #[arg(long, default_value_t = DEFAULT_RAMP_TIME)]
    ramp: f64,
    /// Whole revolutions after the ramp when --duration is not given.
    #[arg(long, default_value_t = 1)]
    revolutions: usize,
    /// Tool length L (m), for the tool-tip metrics of any trajectory.
    #[arg(long, default_value_t = DEFAULT_TOOL_LENGTH)]
    tool_length: f64,
    /// Write a test's contour deviation against phase (the circularity
    /// plot's data, SI units) as CSV to this file.
    #[arg(long)]
    polar_csv: Option<PathBuf>,
}

impl MachineTestArgs {
    /// The tool of `--tool-length`.
    pub fn tool(&self) -> Result<Tool, String> {
        Tool::new(self.tool_length).map_err(|e| format!("--tool-length: {e}"))
    }

    /// The test `trajectory` names (`None` for the paper's) on the
    /// machine `params`.
    pub fn test(
        &self,
        trajectory: TrajectoryArg,
        params: &Params,
    ) -> Result<Option<MachineTest>, String> {
        let kind = match trajectory {
            TrajectoryArg::Paper => {
                if self.polar_csv.is_some() {
                    return Err(
                        "--polar-csv: a machine-tool test's output (--trajectory circle or cone)"
                            .into(),
                    );
                }
                return Ok(None);
            }
            TrajectoryArg::Circle => TestKind::Circle,
            TrajectoryArg::Cone => TestKind::Cone,
        };
        let settings = TestSettings {
            direction: match self.direction {
                DirectionArg::Ccw => Direction::Ccw,
                DirectionArg::Cw => Direction::Cw,
            },
            radius: self.radius,
            tilt: self.tilt_deg.to_radians(),
            height: self.height,
            feed: self.feed_m_min / 60.0,
            ramp_time: self.ramp,
        };
        MachineTest::new(kind, &settings, self.tool()?, params)
            .map(Some)
            .map_err(|e| format!("--trajectory {}: {e}", kind.name()))
    }

    /// The run's length: `duration` if given (at least the ramp and one
    /// revolution for a test), else 5 s for the paper's trajectory and the
    /// ramp plus `--revolutions` for a test.
    pub fn duration(
        &self,
        test: Option<&MachineTest>,
        duration: Option<f64>,
        sample_time: f64,
    ) -> Result<f64, String> {
        let Some(test) = test else {
            return Ok(duration.unwrap_or(5.0));
        };
        if self.revolutions == 0 {
            return Err("--revolutions must be at least 1".into());
        }
        let shortest = test.duration(1, sample_time);
        match duration {
            None => Ok(test.duration(self.revolutions, sample_time)),
            Some(d) if d >= shortest - 1e-9 => Ok(d),
            Some(d) => Err(format!(
                "--duration {d} s: a {} test needs the ramp and one revolution, {shortest:.3} s",
                test.kind().name()
            )),
        }
    }

    /// Writes `--polar-csv` from a test's contour points.
    pub fn write_polar(&self, metrics: &Metrics, points: &[ContourPoint]) -> Result<(), String> {
        let Some(path) = &self.polar_csv else {
            return Ok(());
        };
        let report = metrics
            .contour
            .as_ref()
            .ok_or("--polar-csv: the run completed no revolution after the ramp")?;
        let file = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut out = std::io::BufWriter::new(file);
        write_polar_csv(&mut out, report, points)
            .and_then(|()| std::io::Write::flush(&mut out))
            .map_err(|e| format!("{}: {e}", path.display()))
    }
}
