//! `pm-sim path FILE`: plan a CAM program (CSV CL points or APT CLDATA)
//! and run it (pm_sim::path).

use clap::ValueEnum;
use pm_sim::params_file::ParamsFile;
use pm_sim::path::feed::FeedScript;
use pm_sim::path::run::{
    FeedRun, PathReport, path_scenario, run_plan, write_profile_csv, write_samples_csv,
};
use pm_sim::path::{PlanOptions, plan_program, read_program};
use pm_sim::record::RunRecorder;
use pm_sim::recording::{Encoding, RecorderOptions};
use pm_sim::say;
use pm_sim::sweep::{Controller, PresetName};
use std::path::PathBuf;

/// Which plant.
#[derive(Clone, Copy, ValueEnum)]
pub enum PathPreset {
    /// The paper's simulation: ideal drives, no friction, exact sensors.
    Ideal,
    /// Drive lag, friction, encoder/rate/force noise, one-sample delay.
    Realistic,
}

/// Which controller.
#[derive(Clone, Copy, ValueEnum)]
pub enum PathController {
    /// The paper's BP-network PID in task space.
    Bpnn,
    /// The joint PID baseline.
    Pid,
}

/// `pm-sim path` options.
#[derive(clap::Args)]
pub struct PathArgs {
    /// The program: CL points as `.csv` (x,y,z,i,j,k,feed; mm, mm/min) or
    /// APT CLDATA (any other extension), in the part frame of SPEC §8.
    pub file: PathBuf,
    /// Plant preset.
    #[arg(long, value_enum, default_value_t = PathPreset::Ideal)]
    pub preset: PathPreset,
    /// Which controller follows the plan.
    #[arg(long, value_enum, default_value_t = PathController::Bpnn)]
    pub controller: PathController,
    /// The controller's params file (model and `[[friction]]` table): the
    /// planner's model and friction too.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Smoothing tolerance ε (µm).
    #[arg(long, default_value_t = PlanOptions::default().tolerance_um)]
    pub tolerance_um: f64,
    /// Tip jerk limit (m/s³).
    #[arg(long, default_value_t = PlanOptions::default().tip_jerk)]
    pub tip_jerk: f64,
    /// Tip acceleration limit along the path (m/s²).
    #[arg(long, default_value_t = PlanOptions::default().tip_acceleration)]
    pub tip_acceleration: f64,
    /// Joint (limb) speed limit (m/s).
    #[arg(long, default_value_t = PlanOptions::default().joint_speed)]
    pub joint_speed: f64,
    /// The planner's force bound per limb (N): the drives' 2000 N less the
    /// feedback margin.
    #[arg(long, default_value_t = PlanOptions::default().force_bound)]
    pub force_bound: f64,
    /// Machine rapid feed for RAPID moves (m/min).
    #[arg(long, default_value_t = PlanOptions::default().rapid_m_min)]
    pub rapid_m_min: f64,
    /// Grid points of the parametrisation (default: by the smoothing).
    #[arg(long)]
    pub grid: Option<usize>,
    /// Plan only: print the plan, do not run it.
    #[arg(long)]
    pub plan_only: bool,
    /// Write the run to this MCAP file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the report (and the run's metrics) as JSON to this file.
    #[arg(long)]
    pub metrics_json: Option<PathBuf>,
    /// Write the run's samples (time, s, feed, X/Y axes, tips, contour) as CSV.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write stage (a)'s maximal feed against s with the active limit as CSV.
    #[arg(long)]
    pub profile_csv: Option<PathBuf>,
    /// Feed override during the run: `T:PERCENT,...` (s, 0–150 %), e.g.
    /// `1.0:50,2.5:150`; applied along the path within the planner's
    /// limits (pm_sim::path::feed).
    #[arg(long = "override", value_name = "T:PERCENT,...")]
    pub feed_override: Option<String>,
    /// Feed holds during the run: `T_HOLD:T_RESUME,...` (s).
    #[arg(long, value_name = "T_HOLD:T_RESUME,...")]
    pub hold: Option<String>,
    /// The tangential tip acceleration of an override change or a hold
    /// at the plan's top speed (m/s²).
    #[arg(long, default_value_t = PlanOptions::default().feed_acceleration)]
    pub feed_acceleration: f64,
}

fn write_file(
    path: &PathBuf,
    f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), String> {
    let file = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    f(&mut w).map_err(|e| format!("{}: {e}", path.display()))
}

/// Runs `pm-sim path`.
///
/// # Errors
/// A message naming what failed: the program (file, line, reason), the
/// params file, an output.
pub fn path(args: &PathArgs) -> Result<(), String> {
    let script = FeedScript {
        overrides: args
            .feed_override
            .as_deref()
            .map(FeedScript::parse_overrides)
            .transpose()
            .map_err(|e| format!("--override: {e}"))?
            .unwrap_or_default(),
        holds: args
            .hold
            .as_deref()
            .map(FeedScript::parse_holds)
            .transpose()
            .map_err(|e| format!("--hold: {e}"))?
            .unwrap_or_default(),
    };
    let options = PlanOptions {
        tolerance_um: args.tolerance_um,
        tip_jerk: args.tip_jerk,
        tip_acceleration: args.tip_acceleration,
        joint_speed: args.joint_speed,
        force_bound: args.force_bound,
        rapid_m_min: args.rapid_m_min,
        grid: args.grid,
        feed_acceleration: args.feed_acceleration,
    };
    let program = read_program(&args.file).map_err(|e| e.to_string())?;
    let file = args
        .params
        .as_ref()
        .map(|p| ParamsFile::read(p).map_err(|e| format!("{}: {e}", p.display())))
        .transpose()?;
    let (params, settings, feed_settings) =
        options.settings(file.as_ref(), pm_core::control::hybrid::DEFAULT_SAMPLE_TIME);
    let feed = FeedRun {
        script,
        settings: feed_settings,
    };
    let plan = plan_program(&program, &params, &settings).map_err(|e| e.to_string())?;
    if let Some(p) = &args.profile_csv {
        write_file(p, |w| write_profile_csv(w, &plan))?;
    }
    say!(
        "planned {} ({} grid points): {:.3} s time-optimal, {:.3} s jerk-limited ({} rounds)",
        plan.path.file(),
        plan.problem.points.len(),
        plan.motion.maximal.duration(),
        plan.motion.duration(),
        plan.motion.rounds
    );
    if args.plan_only {
        return Ok(());
    }
    let scenario = path_scenario(
        match args.controller {
            PathController::Bpnn => Controller::Bpnn,
            PathController::Pid => Controller::Pid,
        },
        match args.preset {
            PathPreset::Ideal => PresetName::Ideal,
            PathPreset::Realistic => PresetName::Realistic,
        },
        args.params
            .as_ref()
            .map(|p| p.to_string_lossy().into_owned())
            .as_deref(),
        args.seed,
    )
    .map_err(|e| e.to_string())?;
    let mut recorder = match &args.out {
        Some(p) => Some(
            RunRecorder::create_with_options(
                p,
                &scenario,
                &RecorderOptions {
                    encoding: Encoding::Json,
                    ..RecorderOptions::default()
                },
            )
            .map_err(|e| format!("{}: {e}", p.display()))?,
        ),
        None => None,
    };
    let run = run_plan(&scenario, &plan, &feed, |s, p| {
        if let Some(r) = recorder.as_mut() {
            r.record(s);
            r.record_path(p);
        }
    })
    .map_err(|e| e.to_string())?;
    if let Some(r) = recorder {
        let summary = r.finish(&run.result.metrics).map_err(|e| e.to_string())?;
        if let Some(p) = &args.out {
            say!("wrote {} ({} messages)", p.display(), summary.messages);
        }
    }
    if let Some(p) = &args.csv {
        write_file(p, |w| write_samples_csv(w, &run.points))?;
    }
    if let Some(p) = &args.metrics_json {
        #[derive(serde::Serialize)]
        struct Out<'a> {
            path: &'a PathReport,
            run: &'a pm_sim::metrics::Metrics,
        }
        let json = serde_json::to_string_pretty(&Out {
            path: &run.report,
            run: &run.result.metrics,
        })
        .map_err(|e| e.to_string())?;
        std::fs::write(p, json + "\n").map_err(|e| format!("{}: {e}", p.display()))?;
    }
    pm_sim::console::text(&run.report.to_string());
    if let Some(s) = run.result.stopped {
        say!("{s}");
    }
    Ok(())
}
