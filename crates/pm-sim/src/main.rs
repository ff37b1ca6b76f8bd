//! `pm-sim`: run the paper's scenario from the command line.
//!
//! ```text
//! cargo run --release -p pm-sim -- paper --controller bpnn --out run.mcap
//! cargo run --release -p pm-sim -- paper --trajectory circle --direction cw --polar-csv cw.csv
//! cargo run --release -p pm-sim -- table
//! cargo run --release -p pm-sim -- accuracy --params params.toml
//! cargo run --release -p pm-sim -- sweep examples/sweep_map.toml --out results.csv
//! cargo run --release -p pm-sim -- excite --out run.mcap
//! cargo run --release -p pm-sim -- identify run.mcap --out params.toml
//! cargo run --release -p pm-sim -- calib-poses --out poses.csv
//! cargo run --release -p pm-sim -- calibrate poses.csv --out params.toml
//! ```

use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use pm_core::Params;
use pm_core::control::hybrid::{HybridMode, PoseSource, PositionLaw};
use pm_sim::lead_in::Entry;
use pm_sim::machine_test::run_test;
use pm_sim::metrics::ContourPoint;
use pm_sim::params_file::ParamsFile;
use pm_sim::plant::CuttingLoad;
use pm_sim::record::{RunRecorder, write_figure_csv};
use pm_sim::recording::{Encoding, RecorderOptions};
use pm_sim::scenario::{
    Compensations, ControllerKind, GainSet, Preset, RunResult, Sample, Scenario, payload_params,
    run,
};
use pm_sim::{say, say_err};
use std::path::PathBuf;
use std::process::ExitCode;

mod cli {
    pub mod machine_test;
    pub mod path;
}
use cli::machine_test::{MachineTestArgs, TrajectoryArg};

#[derive(Parser)]
#[command(
    name = "pm-sim",
    version,
    about = "Simulator of the 2RPU-2SPR tilting head (the paper's §6 and beyond)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The paper's scenario: trajectory eq 44, 5 s at 1 ms, one controller.
    Paper(PaperArgs),
    /// Force capability over a workspace grid (z, α, β) as CSV: the largest
    /// cutting force along −z and moment about x the drives hold, with and
    /// without the redundant limb 4, beside σ_min and cond(J_0).
    Capability {
        /// Output CSV file.
        #[arg(long)]
        out: PathBuf,
        /// Grid points per coordinate.
        #[arg(long, default_value_t = 11)]
        points: usize,
        /// Actuator force limit (N).
        #[arg(long, default_value_t = 2000.0)]
        limit: f64,
    },
    /// A sweep or Monte Carlo (grid axes and seeded draws over the paper
    /// scenario, see pm_sim::sweep) in parallel, into a resumable CSV: runs
    /// already in the output are skipped.
    Sweep(SweepArgs),
    /// Run the identification excitation (a Fourier series chosen for the
    /// conditioning of the base regressor) and record it for `identify`.
    Excite(ExciteArgs),
    /// Identify the model's base parameters from a recording and write a
    /// params file (TOML) that `paper --params` loads.
    Identify(IdentifyArgs),
    /// Coverage of identify's σ: seeded excitation runs on a preset, the
    /// fraction per base parameter with |estimate − true| ≤ 3σ.
    IdentifyCoverage(CoverageArgs),
    /// A CAM program (CSV CL points or APT CLDATA): plan it time-optimal
    /// under the drives' force bounds, jerk-limited, and run it; reports
    /// the contour deviation at the tip, the cycle time, the peak forces
    /// and where the feed was limited.
    Path(cli::path::PathArgs),
    /// Kinematic calibration: the joint geometry from measured lengths and
    /// external poses (a .csv set or a .mcap recording); prints the
    /// parameter table and the held-out FK error before and after, and
    /// writes the calibrated geometry into a params file.
    Calibrate(CalibrateArgs),
    /// A simulated calibration set: a machine with seeded geometric errors
    /// measured at seeded poses by a preset's sensors, as CSV for
    /// `calibrate`; prints the seeded errors.
    CalibPoses(CalibPosesArgs),
    /// Every controller × mode × preset, plus a +20 % payload case: a
    /// markdown table of the metrics.
    Table {
        /// Gain set for every run.
        #[arg(long, value_enum, default_value_t = Gains::Default)]
        gains: Gains,
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The controllers' params file (model and `[[friction]]` table)
        /// for every run.
        #[arg(long)]
        params: Option<PathBuf>,
        /// How every run enters eq 44 (as `paper --entry`).
        #[arg(long, value_enum, default_value_t = EntryArg::LeadIn)]
        entry: EntryArg,
    },
    /// The machine-tool accuracy study on the realistic preset: both
    /// controllers with every compensation, each one switched off in turn
    /// and none, on the nominal machine and with +20 % payload and the
    /// plant's friction ×1.3 (a markdown table).
    Accuracy {
        /// The controller's params file with its `[[friction]]` table
        /// (e.g. what `identify` wrote from a realistic excitation run).
        #[arg(long)]
        params: PathBuf,
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

#[derive(clap::Args)]
struct SweepArgs {
    /// The sweep spec (TOML).
    spec: PathBuf,
    /// Output CSV (created, or resumed).
    #[arg(long)]
    out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Run at most this many of the missing runs, then stop.
    #[arg(long)]
    limit: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn sweep(args: &SweepArgs) -> Result<(), String> {
    let text =
        std::fs::read_to_string(&args.spec).map_err(|e| format!("{}: {e}", args.spec.display()))?;
    let spec = pm_sim::sweep::SweepSpec::from_toml(&text)
        .map_err(|e| format!("{}: {e}", args.spec.display()))?;
    let options = pm_sim::sweep::CsvOptions {
        threads: args.threads,
        limit: args.limit,
        progress: !args.quiet,
    };
    let started = std::time::Instant::now();
    let s = pm_sim::sweep::run_to_csv(&spec, &args.out, &options).map_err(|e| e.to_string())?;
    let wall = started.elapsed().as_secs_f64();
    say!(
        "{}: {} runs in the spec, {} already done, {} run now in {wall:.1} s ({:.1} runs/s): {} ok, {} unstable, {} error; {} missing",
        args.out.display(),
        s.total,
        s.skipped,
        s.ran(),
        s.ran() as f64 / wall,
        s.ok,
        s.unstable,
        s.error,
        s.total - s.skipped - s.ran()
    );
    for u in &s.unwritten {
        eprintln!(
            "error: run {}: its row was not written: {}",
            u.id, u.message
        );
    }
    if s.unwritten.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{}: {} rows not written (listed above); a resume runs them again",
            args.out.display(),
            s.unwritten.len()
        ))
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum Controller {
    /// The paper's proposal: BP-network PID in task space with inertia feed-forward.
    Bpnn,
    /// The conventional baseline: fixed-gain PID on limbs 1-3's lengths.
    Pid,
    /// Adaptive: the model and friction adapted online (Slotine–Li style, regressor at the reference).
    Adaptive,
}

#[derive(Clone, Copy, ValueEnum)]
enum Mode {
    /// Limb 4 force-controlled, limbs 1-3 keep J_0ᵀΓ equal to the position law (default).
    WrenchConsistent,
    /// The paper's literal selection matrices (eq 39).
    PaperSelection,
}

#[derive(Clone, Copy, ValueEnum)]
enum PresetArg {
    /// The paper's simulation: ideal drives, no friction, exact sensors.
    Ideal,
    /// Drive lag, friction, encoder/rate/force noise, one-sample delay.
    Realistic,
}

#[derive(Clone, Copy, ValueEnum)]
enum Method {
    /// Bogacki–Shampine 3 (the paper's ode3).
    Bs3,
    /// Classic Runge–Kutta 4.
    Rk4,
    /// Dormand–Prince 5 (fixed step).
    Dp5,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum Distribution {
    /// (J_0ᵀ)⁺ u_p, the paper's choice.
    MinimumNorm,
    /// The clarabel QP: min ½|τ|² + ½μ|τ − τ_prev|², J_0ᵀτ = u_p, floor ≤ τ ≤ 2000 N.
    Qp,
}

/// How a run enters its reference (pm_sim::lead_in).
#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum EntryArg {
    /// From rest through a jerk-limited lead-in before t = 0 (2 m/s², 50 m/s³ at the tool tip).
    LeadIn,
    /// As the paper: at rest at X_d(0), the reference's velocity at t = 0 as a step.
    Paper,
}

impl EntryArg {
    fn entry(self) -> Entry {
        match self {
            Self::LeadIn => Entry::default(),
            Self::Paper => Entry::Paper,
        }
    }
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum Gains {
    /// The documented pole-placement design and the stable force law.
    Default,
    /// The paper's numbers as printed (eq 45, K = diag(8700, 300, 70), K_v = 120).
    Paper,
}

#[derive(clap::Args)]
struct PaperArgs {
    /// Which controller.
    #[arg(long, value_enum, default_value_t = Controller::Bpnn)]
    controller: Controller,
    /// How the position and force laws are combined.
    #[arg(long, value_enum, default_value_t = Mode::WrenchConsistent)]
    mode: Mode,
    /// Plant preset.
    #[arg(long, value_enum, default_value_t = PresetArg::Ideal)]
    preset: PresetArg,
    /// Gain set.
    #[arg(long, value_enum, default_value_t = Gains::Default)]
    gains: Gains,
    /// Simulated time (s) (default: 5 s for the paper's trajectory, the
    /// ramp and --revolutions for a machine-tool test).
    #[arg(long)]
    duration: Option<f64>,
    /// Seed of the sensor noise (same seed, same run, bit for bit).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Plant platform mass as a multiple of the controller's (1.2 = +20 % payload).
    #[arg(long, default_value_t = 1.0)]
    payload: f64,
    /// Apply a finishing-cut milling load (150 N thrust, 60 N feed, 400 Hz tooth harmonic).
    #[arg(long)]
    cutting: bool,
    /// Take the platform pose from the (noisy) vision sensor, eq 2, instead of forward kinematics.
    #[arg(long)]
    vision: bool,
    /// Source of the desired forces τ_d: the controller's minimum-norm
    /// distribution, or the clarabel QP with --floor and --smoothness.
    #[arg(long, value_enum, default_value_t = Distribution::MinimumNorm)]
    distribution: Distribution,
    /// Preload floor on every limb for the QP (N): τ_d ≥ floor (default: −2000 N, no floor).
    #[arg(long)]
    floor: Option<f64>,
    /// QP smoothness weight μ towards the previous cycle's τ_d.
    #[arg(long, default_value_t = 0.0)]
    smoothness: f64,
    /// Write the run to this MCAP file (Foxglove-ready).
    #[arg(long)]
    out: Option<PathBuf>,
    /// The MCAP file's encoding: `json` (JSON Schema), or `protobuf`,
    /// the messages 3.2× smaller, the file a quarter (docs/foxglove.md,
    /// Compact encoding).
    #[arg(long, default_value_t = Encoding::Json)]
    encoding: Encoding,
    /// The controller's model from this params file (e.g. written by
    /// `identify`), and its `[[friction]]` table for the friction feed-forward.
    #[arg(long)]
    params: Option<PathBuf>,
    /// The controller's compensations of the machine: `all`, `none`, or a
    /// list of friction, lag, delay, observer (default: all on the
    /// realistic preset, none on the ideal one; never with --gains paper).
    #[arg(long, value_parser = parse_compensations)]
    compensate: Option<Compensations>,
    /// Disturbance observer bandwidth (rad/s).
    #[arg(long)]
    observer_bandwidth: Option<f64>,
    /// Closed-loop bandwidth ω of the default gain design (rad/s).
    #[arg(long)]
    bandwidth: Option<f64>,
    /// The plant's viscous and Coulomb friction as a multiple of the
    /// preset's (1.3: 30 % above what the controller's params file says).
    #[arg(long, default_value_t = 1.0)]
    friction_scale: f64,
    /// The plant's friction drifts during the run: its scale goes linearly
    /// from --friction-scale to this over --friction-drift-s (issue 37).
    #[arg(long)]
    friction_drift: Option<f64>,
    /// The friction drift's ramp (s).
    #[arg(long, default_value_t = pm_sim::sweep::DEFAULT_FRICTION_DRIFT_S)]
    friction_drift_s: f64,
    /// A Stribeck curve on the plant's Coulomb friction: the breakaway
    /// force as a multiple of the Coulomb force (≥ 1).
    #[arg(long)]
    stribeck: Option<f64>,
    /// The Stribeck velocity (m/s).
    #[arg(long, default_value_t = pm_sim::sweep::DEFAULT_STRIBECK_VELOCITY)]
    stribeck_velocity: f64,
    /// A tool change: this mass (kg) added to the plant's platform at
    /// --payload-step-time (the controller is not told).
    #[arg(long)]
    payload_step: Option<f64>,
    /// When the payload step happens (s).
    #[arg(long, default_value_t = pm_sim::sweep::DEFAULT_PAYLOAD_STEP_TIME)]
    payload_step_time: f64,
    /// The BP networks' learning rate η instead of the paper's 0.01
    /// (`--controller bpnn`; 0 freezes the networks).
    #[arg(long)]
    learning_rate: Option<f64>,
    /// Write the metrics as JSON to this file.
    #[arg(long)]
    metrics_json: Option<PathBuf>,
    /// Write the data of the paper's Figs 6-17 as CSV to this file.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// The reference: the paper's trajectory (eq 44) or a machine-tool
    /// test (SPEC §7), reported with its contour error.
    #[arg(long, value_enum, default_value_t = TrajectoryArg::Paper)]
    trajectory: TrajectoryArg,
    /// How the run enters the reference: `lead-in` starts at rest before
    /// t = 0 and reaches X_d(0), Ẋ_d(0), Ẍ_d(0) at t = 0 (none needed for
    /// the machine-tool tests, which start at rest); `paper` starts at rest
    /// at X_d(0), as the paper does (a force step on eq 44).
    #[arg(long, value_enum, default_value_t = EntryArg::LeadIn)]
    entry: EntryArg,
    #[command(flatten)]
    test: MachineTestArgs,
}

fn parse_compensations(text: &str) -> Result<Compensations, String> {
    Compensations::parse(text)
}

fn plant_params(payload: f64) -> Result<Params, String> {
    payload_params(payload).map_err(|e| format!("--payload {payload}: {e}"))
}

/// A table row's scenario, built as `paper` and the sweep build theirs.
fn build(
    kind: ControllerKind,
    mode: HybridMode,
    preset: Preset,
    gains: GainSet,
    payload: f64,
    seed: u64,
    params: Option<&std::path::Path>,
) -> Result<Scenario, String> {
    use pm_sim::sweep;
    sweep::RunParams {
        controller: match kind {
            ControllerKind::BpNetwork => sweep::Controller::Bpnn,
            ControllerKind::Pid => sweep::Controller::Pid,
            ControllerKind::Adaptive => sweep::Controller::Adaptive,
        },
        mode: match mode {
            HybridMode::WrenchConsistent => sweep::Mode::WrenchConsistent,
            HybridMode::PaperSelection => sweep::Mode::PaperSelection,
        },
        preset: match preset {
            Preset::Ideal => sweep::PresetName::Ideal,
            Preset::Realistic => sweep::PresetName::Realistic,
        },
        gains: match gains {
            GainSet::Default => sweep::Gains::Default,
            GainSet::Paper => sweep::Gains::Paper,
        },
        seed,
        payload,
        params: params.map(|p| p.to_string_lossy().into_owned()),
        ..sweep::RunParams::default()
    }
    .scenario()
    .map_err(|e| e.to_string())
}

fn describe_stop(result: &RunResult) -> Option<String> {
    result.stopped.map(|s| s.to_string())
}

fn paper(args: &PaperArgs) -> Result<(), String> {
    use pm_sim::sweep;
    // The run's knobs are the sweep's (one place builds a run from them);
    // the CLI adds the cutting load, vision and the QP distribution.
    let run_params = sweep::RunParams {
        controller: match args.controller {
            Controller::Bpnn => sweep::Controller::Bpnn,
            Controller::Pid => sweep::Controller::Pid,
            Controller::Adaptive => sweep::Controller::Adaptive,
        },
        mode: match args.mode {
            Mode::WrenchConsistent => sweep::Mode::WrenchConsistent,
            Mode::PaperSelection => sweep::Mode::PaperSelection,
        },
        preset: match args.preset {
            PresetArg::Ideal => sweep::PresetName::Ideal,
            PresetArg::Realistic => sweep::PresetName::Realistic,
        },
        gains: match args.gains {
            Gains::Default => sweep::Gains::Default,
            Gains::Paper => sweep::Gains::Paper,
        },
        seed: args.seed,
        payload: args.payload,
        bandwidth: args.bandwidth,
        friction_scale: (args.friction_scale != 1.0).then_some(args.friction_scale),
        friction_drift: args.friction_drift,
        friction_drift_s: args.friction_drift_s,
        stribeck_ratio: args.stribeck,
        stribeck_velocity: args.stribeck_velocity,
        entry: args.entry.entry().name().to_owned(),
        compensate: args.compensate.map(Compensations::name),
        observer_bandwidth: args.observer_bandwidth,
        params: args
            .params
            .as_ref()
            .map(|p| p.to_string_lossy().into_owned()),
        payload_step_mass: args.payload_step,
        payload_step_time: args.payload_step_time,
        ..sweep::RunParams::default()
    };
    let mut scenario = run_params.scenario().map_err(|e| e.to_string())?;
    if let Some(eta) = args.learning_rate {
        let PositionLaw::BpNetwork(networks) = &mut scenario.controller.position else {
            return Err("--learning-rate needs --controller bpnn".into());
        };
        networks.iter_mut().for_each(|n| n.learning_rate = eta);
    }
    scenario.tool = args.test.tool()?;
    let test = args.test.test(args.trajectory, &scenario.plant.params)?;
    scenario.duration = args.test.duration(
        test.as_ref(),
        args.duration,
        scenario.controller.sample_time,
    )?;
    if args.cutting {
        scenario.plant.cutting = Some(CuttingLoad::finishing());
    }
    if args.vision {
        scenario.controller.pose_source = PoseSource::Vision;
    }
    if args.distribution == Distribution::Qp {
        let mut bounds = pm_core::distribution::ForceBounds::symmetric(2000.0);
        if let Some(floor) = args.floor {
            bounds.min = pm_core::JointVector::repeat(floor);
        }
        let mut weights = pm_sim::optimal::QpWeights::minimum_norm();
        weights.smoothness = args.smoothness;
        scenario.qp = Some(pm_sim::optimal::QpDistributor { bounds, weights });
    }
    let mut recorder = match &args.out {
        Some(p) => {
            let options = RecorderOptions {
                encoding: args.encoding,
                ..RecorderOptions::default()
            };
            Some(
                RunRecorder::create_with_options(p, &scenario, &options)
                    .map_err(|e| format!("{}: {e}", p.display()))?,
            )
        }
        None => None,
    };
    let steps = (scenario.duration / scenario.controller.sample_time).round() as u64;
    let bar = ProgressBar::new(steps);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} samples ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    let mut observe = |s: &Sample, contour: Option<&ContourPoint>| {
        if let Some(r) = recorder.as_mut() {
            r.record(s);
            if let Some(p) = contour {
                r.record_contour(p);
            }
        }
        // Shown only for runs longer than a second of wall time.
        if started.elapsed().as_secs_f64() > 1.0 {
            bar.set_position((s.t / scenario.controller.sample_time) as u64);
        }
    };
    let (result, points) = match &test {
        None => (run(&scenario, |s| observe(s, None)), Vec::new()),
        Some(t) => match run_test(&scenario, t, |s, p| observe(s, Some(p))) {
            Ok(r) => (Ok(r.result), r.points),
            Err(e) => (Err(e), Vec::new()),
        },
    };
    let result = result.map_err(|e| e.to_string())?;
    bar.finish_and_clear();
    args.test.write_polar(&result.metrics, &points)?;
    if let Some(r) = recorder {
        let summary = r.finish(&result.metrics).map_err(|e| e.to_string())?;
        if let Some(p) = &args.out {
            say!("wrote {} ({} messages)", p.display(), summary.messages);
        }
    }
    if let Some(p) = &args.metrics_json {
        let json = serde_json::to_string_pretty(&result.metrics).map_err(|e| e.to_string())?;
        std::fs::write(p, json + "\n").map_err(|e| format!("{}: {e}", p.display()))?;
    }
    if let Some(p) = &args.csv {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(p).map_err(|e| format!("{}: {e}", p.display()))?,
        );
        write_figure_csv(&mut f, &result.samples).map_err(|e| format!("{}: {e}", p.display()))?;
    }
    pm_sim::console::text(&result.metrics.to_string());
    if let Some(why) = describe_stop(&result) {
        say!("{why}");
    }
    Ok(())
}

#[derive(clap::Args)]
struct ExciteArgs {
    /// Plant preset.
    #[arg(long, value_enum, default_value_t = PresetArg::Ideal)]
    preset: PresetArg,
    /// Simulated time (s).
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Plant platform mass and inertia as a multiple of the paper's.
    #[arg(long, default_value_t = 1.0)]
    payload: f64,
    /// Random candidates the excitation is chosen from.
    #[arg(long, default_value_t = 8)]
    candidates: u64,
    /// The controller: `bpnn` for identification (the proposed controller),
    /// `adaptive` to record its estimates (`/estimates`) along the
    /// excitation.
    #[arg(long, value_enum, default_value_t = Controller::Bpnn)]
    controller: Controller,
    /// The adaptive law's rate γ instead of the default 4 (its adaptation
    /// gain scaled by γ / 4; γ = 1 is the better estimator).
    #[arg(long)]
    adaptation_rate: Option<f64>,
    /// The plant's fixed-step method instead of the preset's (e.g. `dp5`
    /// for a reference recording whose local integration error is below
    /// identification's 1e-6).
    #[arg(long, value_enum)]
    integrator: Option<Method>,
    /// Integration steps per 1 ms period (with `--integrator`).
    #[arg(long, default_value_t = 1)]
    substeps: usize,
    /// The MCAP file to write.
    #[arg(long)]
    out: PathBuf,
    /// Its encoding, as `paper --encoding` (`identify` reads both).
    #[arg(long, default_value_t = Encoding::Json)]
    encoding: Encoding,
}

fn excite(args: &ExciteArgs) -> Result<(), String> {
    let preset = match args.preset {
        PresetArg::Ideal => Preset::Ideal,
        PresetArg::Realistic => Preset::Realistic,
    };
    let (excitation, condition) = pm_sim::excitation::design(&Params::paper(), 1, args.candidates)
        .ok_or("no feasible excitation candidate")?;
    let kind = match args.controller {
        Controller::Bpnn => ControllerKind::BpNetwork,
        Controller::Pid => ControllerKind::Pid,
        Controller::Adaptive => ControllerKind::Adaptive,
    };
    let mut scenario = pm_sim::excitation::excitation_scenario(
        kind,
        preset,
        plant_params(args.payload)?,
        args.seed,
        args.duration,
    )
    .map_err(|e| e.to_string())?;
    if let Some(rate) = args.adaptation_rate {
        use pm_core::control::adaptive::DEFAULT_ADAPTATION_RATE;
        use pm_core::control::hybrid::PositionLaw;
        let PositionLaw::Adaptive(a) = &mut scenario.controller.position else {
            return Err("--adaptation-rate needs --controller adaptive".into());
        };
        if !(rate.is_finite() && rate > 0.0) {
            return Err(format!("--adaptation-rate {rate}: must be positive"));
        }
        a.gain *= rate / DEFAULT_ADAPTATION_RATE;
    }
    if let Some(method) = args.integrator {
        use pm_sim::integrators::FixedStep;
        scenario.plant.integration = pm_sim::plant::Integration::Fixed {
            method: match method {
                Method::Bs3 => FixedStep::BogackiShampine3,
                Method::Rk4 => FixedStep::Rk4,
                Method::Dp5 => FixedStep::DormandPrince5,
            },
            substeps: core::num::NonZeroUsize::new(args.substeps)
                .ok_or("--substeps must be ≥ 1")?,
        };
    }
    let (result, summary) = pm_sim::excitation::record_excitation(
        &excitation,
        &scenario,
        &args.out,
        &RecorderOptions {
            encoding: args.encoding,
            ..RecorderOptions::default()
        },
    )
    .map_err(|e| format!("{}: {e}", args.out.display()))?;
    say!(
        "excitation: period {} s, {} harmonics, cond(base regressor) = {condition:.1}",
        excitation.period,
        pm_sim::excitation::HARMONICS
    );
    say!(
        "wrote {} ({} messages)",
        args.out.display(),
        summary.messages
    );
    if let Some(why) = describe_stop(&result) {
        say!("{why}");
    }
    Ok(())
}

#[derive(clap::Args)]
struct IdentifyArgs {
    /// The recording (pm-sim or pm-daemon MCAP).
    recording: PathBuf,
    /// The params file to write.
    #[arg(long)]
    out: PathBuf,
    /// Nominal model (geometry, and the values that cannot be identified); default: the paper's.
    #[arg(long)]
    nominal: Option<PathBuf>,
    /// Zero-phase low-pass cutoff (Hz).
    #[arg(long, default_value_t = 20.0)]
    cutoff: f64,
    /// Use the lengths and rates unfiltered.
    #[arg(long)]
    no_filter: bool,
    /// Samples from a measurement to the force that acts (computation delay plus drive lag).
    #[arg(long, default_value_t = 0)]
    delay: usize,
    /// The drives' force-loop time constant (s; the realistic preset's is 0.002).
    #[arg(long, default_value_t = 0.0)]
    drive_lag: f64,
    /// Take Ẋ from the recorded rates instead of differentiating the lengths.
    #[arg(long)]
    measured_rates: bool,
    /// Stack the momentum form over each hold period instead of the
    /// differentiated equations (exact under the zero-order hold; with
    /// `--measured-rates` on a noise-free recording).
    #[arg(long)]
    momentum: bool,
    /// Leave out the equations near a sample where a limb moves slower
    /// than this (m/s; differentiated form): the Coulomb term of a noisy
    /// rate is biased near a reversal.
    #[arg(long)]
    min_rate: Option<f64>,
    /// Seconds dropped at each end.
    #[arg(long, default_value_t = 1.0)]
    trim: f64,
    /// Keep every n-th sample.
    #[arg(long, default_value_t = 5)]
    decimation: usize,
    /// Parallel filtering: low-pass the stacked regressor and task force at this cutoff (Hz).
    #[arg(long)]
    parallel_cutoff: Option<f64>,
    /// Coulomb smoothing velocity of the friction model (m/s).
    #[arg(long, default_value_t = 1e-3)]
    smoothing: f64,
    /// Physically consistent estimate: the weighted least squares
    /// constrained to physical bodies (each pseudo-inertia PSD, friction
    /// ≥ 0; a semidefinite program) instead of the inertias projected to
    /// the nearest PSD ones afterwards.
    #[arg(long)]
    consistent: bool,
}

fn identify(args: &IdentifyArgs) -> Result<(), String> {
    use pm_sim::identification::{DataOptions, Formulation, identify};
    let nominal = match &args.nominal {
        Some(p) => ParamsFile::read(p).map_err(|e| e.to_string())?.params,
        None => Params::paper(),
    };
    let recording = pm_sim::recording::Recording::read(&args.recording)
        .map_err(|e| format!("{}: {e}", args.recording.display()))?;
    let options = DataOptions {
        cutoff: (!args.no_filter).then_some(args.cutoff),
        delay: args.delay,
        drive_time_constant: args.drive_lag,
        measured_rates: args.measured_rates,
        trim: args.trim,
        decimation: args.decimation,
        parallel_cutoff: args.parallel_cutoff,
        formulation: if args.momentum {
            Formulation::Momentum
        } else {
            Formulation::Differentiated
        },
        min_rate: args.min_rate,
    };
    let started = std::time::Instant::now();
    let mut id =
        identify(&recording, &nominal, &options, args.smoothing).map_err(|e| e.to_string())?;
    if args.consistent {
        id = pm_sim::identification::consistent::consistent(&id, &nominal)
            .map_err(|e| e.to_string())?;
    }
    let elapsed = started.elapsed();
    say!(
        "{} samples, {} equations, rank {} of {} structured parameters, cond {:.1}, {:.0} ms",
        id.samples,
        id.estimate.rows,
        id.base.rank,
        id.base.names.len(),
        id.estimate.condition,
        elapsed.as_secs_f64() * 1e3
    );
    say!("| base parameter | estimate | σ |");
    say!("|---|---|---|");
    for j in 0..id.base.rank {
        say!(
            "| {} | {:.6e} | {:.2e} |",
            id.base.describe(j),
            id.estimate.values[j],
            id.estimate.std_dev[j]
        );
    }
    let none = id.base.unidentifiable();
    if !none.is_empty() {
        say!("not identifiable: {}", none.join(", "));
    }
    if let Some(c) = &id.consistency {
        say!(
            "consistent: {}; Δχ² {:.4} over the least squares, lower sublimb mass {:.6} kg, {} Newton steps",
            if c.unconstrained_physical {
                "the least-squares bodies are physical (unchanged)"
            } else {
                "constraints active"
            },
            c.data_cost,
            c.lower_mass,
            c.newton_steps
        );
    }
    ParamsFile::identified(&id, &nominal)
        .map_err(|e| e.to_string())?
        .write(&args.out)
        .map_err(|e| e.to_string())?;
    say!("wrote {}", args.out.display());
    Ok(())
}

/// `identify-coverage --consistent`: per estimate, the ±3σ coverage and
/// the normalised errors over every run and base parameter, and the runs
/// whose bodies are physical.
fn consistency_study(options: &pm_sim::coverage::CoverageOptions) -> Result<(), String> {
    use pm_sim::coverage::ConsistencyRun;
    let (names, runs) = pm_sim::coverage::consistency_study(options).map_err(|e| e.to_string())?;
    say!(
        "| estimate | runs with a model | within ±3σ | median abs(err)/σ | RMS err/σ | max abs(err)/σ | runs physical |"
    );
    say!("|---|---|---|---|---|---|---|");
    type Pick = fn(&ConsistencyRun) -> (Option<&[f64]>, bool);
    let rows: [(&str, Pick); 3] = [
        ("least squares", |r| {
            (
                Some(r.comparison.least_squares.as_slice()),
                r.comparison.least_squares_physical,
            )
        }),
        ("projected (params file)", |r| {
            (
                r.comparison.projected.as_deref(),
                r.comparison.projected_physical,
            )
        }),
        ("consistent (SDP)", |r| {
            (
                Some(r.comparison.consistent.as_slice()),
                r.comparison.consistent_physical,
            )
        }),
    ];
    for (label, pick) in rows {
        let with_model: Vec<&[f64]> = runs.iter().filter_map(|r| pick(r).0).collect();
        let mut z: Vec<f64> = runs
            .iter()
            .filter_map(|r| pick(r).0.map(|e| r.normalised_errors(e)))
            .flatten()
            .collect();
        z.sort_by(f64::total_cmp);
        let cells = z.len().max(1) as f64;
        let inside = z.iter().filter(|&&v| v <= options.sigmas).count() as f64;
        let rms = (z.iter().map(|v| v * v).sum::<f64>() / cells).sqrt();
        let physical = runs.iter().filter(|r| pick(r).1).count();
        say!(
            "| {label} | {} | {:.1} % | {:.3} | {:.3} | {:.2} | {physical} of {} |",
            with_model.len(),
            100.0 * inside / cells,
            z.get(z.len() / 2).copied().unwrap_or(f64::NAN),
            rms,
            z.last().copied().unwrap_or(f64::NAN),
            runs.len()
        );
    }
    // How far each method moves the estimate: the largest change of any
    // base parameter (in σ) from the least squares.
    let shift = |pick: fn(&ConsistencyRun) -> Option<&[f64]>| {
        runs.iter()
            .filter_map(|r| pick(r).map(|e| (e, r)))
            .flat_map(|(e, r)| {
                e.iter()
                    .zip(&r.comparison.least_squares)
                    .zip(&r.std_dev)
                    .map(|((a, b), s)| (a - b).abs() / s)
            })
            .fold(0.0, f64::max)
    };
    say!(
        "{} base parameters; largest departure from the least squares: projected {:.3}σ, consistent {:.3}σ",
        names.len(),
        shift(|r| r.comparison.projected.as_deref()),
        shift(|r| Some(r.comparison.consistent.as_slice()))
    );
    Ok(())
}

#[derive(clap::Args)]
struct CoverageArgs {
    /// Number of seeded runs (seeds 1..).
    #[arg(long, default_value_t = 50)]
    seeds: u64,
    /// Simulated time per run (s).
    #[arg(long, default_value_t = 20.0)]
    duration: f64,
    /// Plant preset.
    #[arg(long, value_enum, default_value_t = PresetArg::Realistic)]
    preset: PresetArg,
    /// Identify from the true recorded lengths and rates instead of the drive sensors'.
    #[arg(long)]
    true_joints: bool,
    /// Zero-phase low-pass cutoff of the lengths (Hz).
    #[arg(long, default_value_t = 100.0)]
    cutoff: f64,
    /// Keep every n-th sample.
    #[arg(long, default_value_t = 1)]
    decimation: usize,
    /// Parallel filtering of the stacked equations (Hz); 0: off.
    #[arg(long, default_value_t = 10.0)]
    parallel_cutoff: f64,
    /// Stack the momentum form over each hold period.
    #[arg(long)]
    momentum: bool,
    /// Leave out the equations near a limb slower than this (m/s); 0: none.
    #[arg(long, default_value_t = 0.01)]
    min_rate: f64,
    /// Compare the least squares, its projected model (the params file of
    /// `identify`) and the physically consistent estimate (`identify
    /// --consistent`) on the same runs instead.
    #[arg(long)]
    consistent: bool,
}

fn identify_coverage(args: &CoverageArgs) -> Result<(), String> {
    let mut options = pm_sim::coverage::CoverageOptions::realistic(args.seeds, args.duration);
    options.sensors = !args.true_joints;
    options.data.cutoff = Some(args.cutoff);
    options.data.decimation = args.decimation;
    options.data.parallel_cutoff = (args.parallel_cutoff > 0.0).then_some(args.parallel_cutoff);
    if args.momentum {
        options.data.formulation = pm_sim::identification::Formulation::Momentum;
    }
    options.data.min_rate = (args.min_rate > 0.0).then_some(args.min_rate);
    if matches!(args.preset, PresetArg::Ideal) {
        options.preset = Preset::Ideal;
        options.data.delay = 0;
        options.data.drive_time_constant = 0.0;
    }
    if args.consistent {
        return consistency_study(&options);
    }
    let c = pm_sim::coverage::coverage(&options).map_err(|e| e.to_string())?;
    say!("| base parameter | within ±3σ | median abs(err)/σ | max abs(err)/σ | within ±3σ_white |");
    say!("|---|---|---|---|---|");
    for (j, name) in c.names.iter().enumerate() {
        let mut z: Vec<f64> = c.runs.iter().map(|r| r.normalised_errors()[j]).collect();
        z.sort_by(f64::total_cmp);
        let white = c
            .runs
            .iter()
            .filter(|r| (r.estimate[j] - r.truth[j]).abs() <= 3.0 * r.std_dev_white[j])
            .count();
        say!(
            "| {name} | {:.0} % | {:.2} | {:.2} | {:.0} % |",
            100.0 * c.per_parameter[j],
            z[z.len() / 2],
            z[z.len() - 1],
            100.0 * white as f64 / c.runs.len() as f64
        );
    }
    say!(
        "overall: {:.1} % of {} runs × {} base parameters within ±3σ (bar 95 %)",
        100.0 * c.overall,
        c.runs.len(),
        c.names.len()
    );
    Ok(())
}

#[derive(clap::Args)]
struct CalibrateArgs {
    /// The measurements: a CSV set (`z,alpha,beta,d1,d2,d3,d4`) or a pm-sim / pm-daemon MCAP.
    input: PathBuf,
    /// The params file to write (the nominal one plus a `[calibration]` table).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Nominal model and geometry (its `[calibration]` if it has one); default: the paper's.
    #[arg(long)]
    nominal: Option<PathBuf>,
    /// From a recording, keep every n-th pose.
    #[arg(long, default_value_t = 50)]
    every: usize,
    /// Hold out every n-th measurement for the before/after FK check (0: none).
    #[arg(long, default_value_t = 5)]
    holdout: usize,
    /// σ of a measured length (m); default: the realistic preset's encoder (1 µm/√12).
    #[arg(long)]
    sigma_length: Option<f64>,
    /// σ of the measured height (m); default: the realistic preset's vision (2e-5).
    #[arg(long)]
    sigma_height: Option<f64>,
    /// σ of a measured angle (rad); default: the realistic preset's vision (1e-4).
    #[arg(long)]
    sigma_angle: Option<f64>,
}

fn calibrate(args: &CalibrateArgs) -> Result<(), String> {
    use pm_sim::calibration::{Noise, calibrate, fk_errors};
    use pm_sim::params_file::CalibrationRecord;
    let mut file = match &args.nominal {
        Some(p) => ParamsFile::read(p).map_err(|e| e.to_string())?,
        None => ParamsFile::of(Params::paper()),
    };
    let nominal = file.geometry();
    let data = pm_sim::pose_set::read(&args.input, args.every).map_err(|e| e.to_string())?;
    let held = |k: usize| args.holdout > 0 && k % args.holdout == args.holdout - 1;
    let (fit, check): (Vec<_>, Vec<_>) = data.iter().enumerate().partition(|(k, _)| !held(*k));
    let fit: Vec<_> = fit.into_iter().map(|(_, m)| *m).collect();
    let check: Vec<_> = check.into_iter().map(|(_, m)| *m).collect();
    let realistic = Noise::of_preset(Preset::Realistic);
    let noise = Noise {
        length: args.sigma_length.unwrap_or(realistic.length),
        height: args.sigma_height.unwrap_or(realistic.height),
        angle: args.sigma_angle.unwrap_or(realistic.angle),
    };
    let cal = calibrate(&file.params, &nominal, &fit, &noise).map_err(|e| e.to_string())?;
    say!(
        "{} measurements ({} held out), rank {} of {}, singular values {:.3e} .. {:.3e} (identifiable), χ²/dof {:.3}, residual RMS {:.3e} -> {:.3e} m, {} iterations",
        fit.len(),
        check.len(),
        cal.rank,
        cal.singular_values.len(),
        cal.singular_values.first().copied().unwrap_or(0.0),
        cal.singular_values
            .get(cal.rank.saturating_sub(1))
            .copied()
            .unwrap_or(0.0),
        cal.chi2_dof,
        cal.residual_rms.0,
        cal.residual_rms.1,
        cal.iterations
    );
    pm_sim::console::text(&cal.table(&nominal).to_string());
    if !cal.unidentifiable.is_empty() {
        say!(
            "not identifiable (kept nominal): {}",
            cal.unidentifiable.join(", ")
        );
    }
    if !check.is_empty() {
        let before = fk_errors(&nominal, &check).map_err(|e| e.to_string())?;
        let after = fk_errors(&cal.geometry, &check).map_err(|e| e.to_string())?;
        say!("held-out FK error against the measured pose (z m, α rad, β rad):");
        say!("| model | RMS z | RMS α | RMS β | max z | max α | max β |");
        say!("|---|---|---|---|---|---|---|");
        for (name, e) in [("nominal", before), ("calibrated", after)] {
            say!(
                "| {name} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} |",
                e.rms[0],
                e.rms[1],
                e.rms[2],
                e.max[0],
                e.max[1],
                e.max[2]
            );
        }
    }
    if let Some(out) = &args.out {
        file.calibration = Some(CalibrationRecord::new(
            &cal,
            &nominal,
            &args.input.display().to_string(),
        ));
        file.write(out).map_err(|e| e.to_string())?;
        say!("wrote {}", out.display());
    }
    Ok(())
}

#[derive(clap::Args)]
struct CalibPosesArgs {
    /// The CSV set to write.
    #[arg(long)]
    out: PathBuf,
    /// Measurements.
    #[arg(long, default_value_t = 200)]
    count: usize,
    /// Seed of the poses, the errors and the sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Seeded error: uniform in ±this on every geometric parameter (m).
    #[arg(long, default_value_t = 1e-3)]
    error: f64,
    /// Sensors: `realistic` (1 µm encoder, vision 20 µm / 0.1 mrad) or `ideal` (exact).
    #[arg(long, value_enum, default_value_t = PresetArg::Realistic)]
    preset: PresetArg,
}

fn calib_poses(args: &CalibPosesArgs) -> Result<(), String> {
    use pm_sim::calibration::{Geometry, calibration_poses, geometric_names, perturbed, simulate};
    if !(args.error.is_finite() && args.error >= 0.0) {
        return Err(format!(
            "--error must be finite and ≥ 0, got {}",
            args.error
        ));
    }
    if args.count == 0 {
        return Err("--count must be at least 1".into());
    }
    let nominal = Geometry::nominal(&Params::paper());
    let truth = perturbed(&nominal, args.error, args.seed, &[]);
    let poses = calibration_poses(args.count, args.seed.wrapping_add(1));
    let preset = match args.preset {
        PresetArg::Ideal => Preset::Ideal,
        PresetArg::Realistic => Preset::Realistic,
    };
    let data =
        simulate(&truth, &poses, preset, args.seed.wrapping_add(2)).map_err(|e| e.to_string())?;
    pm_sim::pose_set::write(&args.out, &data).map_err(|e| e.to_string())?;
    say!("| parameter | nominal (m) | true (m) |");
    say!("|---|---|---|");
    for ((name, n), t) in geometric_names()
        .iter()
        .zip(nominal.to_array())
        .zip(truth.to_array())
    {
        say!("| {name} | {n:+.9} | {t:+.9} |");
    }
    say!("wrote {} ({} measurements)", args.out.display(), data.len());
    Ok(())
}

fn table(
    gains: Gains,
    seed: u64,
    params: Option<&std::path::Path>,
    entry: Entry,
) -> Result<(), String> {
    let gains = if gains == Gains::Paper {
        GainSet::Paper
    } else {
        GainSet::Default
    };
    say!(
        "| controller | mode | preset | payload | worst joint RMS [1,5] (m) | worst joint max [1,5] (m) | tip RMS [1,5] (µm) | tip max [1,5] (µm) | worst force err RMS 1-3 (N) | peak abs(Γ) (N) | saturated | stable |"
    );
    say!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut cases = Vec::new();
    for preset in [Preset::Ideal, Preset::Realistic] {
        for kind in [ControllerKind::BpNetwork, ControllerKind::Pid] {
            for mode in [HybridMode::WrenchConsistent, HybridMode::PaperSelection] {
                cases.push((kind, mode, preset, 1.0));
            }
        }
    }
    for preset in [Preset::Ideal, Preset::Realistic] {
        for kind in [ControllerKind::BpNetwork, ControllerKind::Pid] {
            cases.push((kind, HybridMode::WrenchConsistent, preset, 1.2));
        }
    }
    // The network's adaptation on and off (η = 0 freezes the initial gains).
    let mut runs: Vec<(Scenario, bool)> = Vec::new();
    for (kind, mode, preset, payload) in cases {
        runs.push((
            build(kind, mode, preset, gains, payload, seed, params)?,
            false,
        ));
    }
    for preset in [Preset::Ideal, Preset::Realistic] {
        for payload in [1.0, 1.2] {
            let mut s = build(
                ControllerKind::BpNetwork,
                HybridMode::WrenchConsistent,
                preset,
                gains,
                payload,
                seed,
                params,
            )?;
            if let PositionLaw::BpNetwork(networks) = &mut s.controller.position {
                networks.iter_mut().for_each(|n| n.learning_rate = 0.0);
            }
            runs.push((s, true));
        }
    }
    for (scenario, frozen) in runs {
        let scenario = Scenario { entry, ..scenario };
        let payload =
            scenario.plant.params.values().platform_mass / Params::paper().values().platform_mass;
        let result = run(&scenario, |_| {}).map_err(|e| e.to_string())?;
        let m = &result.metrics;
        let worst = |v: &[f64]| v.iter().fold(0.0_f64, |a, b| a.max(*b));
        say!(
            "| {}{} | {} | {} | {:+.0} % | {:.3e} | {:.3e} | {:.2} | {:.2} | {:.3e} | {:.1} | {} | {} |",
            m.controller,
            if frozen { " (η = 0)" } else { "" },
            m.mode,
            m.preset,
            (payload - 1.0) * 100.0,
            worst(&m.joint_rms_1_5),
            worst(&m.joint_max_1_5),
            m.tcp_rms_1_5 * 1e6,
            m.tcp_max_1_5 * 1e6,
            worst(&m.force_err_rms_1_5[..3]),
            worst(&m.peak_force),
            m.saturated_samples,
            if m.stable {
                "yes".to_string()
            } else {
                format!(
                    "no ({})",
                    describe_stop(&result).unwrap_or_else(|| "diverged".into())
                )
            }
        );
    }
    Ok(())
}

fn accuracy(params: &std::path::Path, seed: u64) -> Result<(), String> {
    use pm_sim::accuracy::{cases, run_cases, table};
    ParamsFile::read(params).map_err(|e| e.to_string())?;
    let cases = cases(&params.to_string_lossy(), seed);
    let outcomes = run_cases(&cases).map_err(|e| e.to_string())?;
    pm_sim::console::text(&table(&cases, &outcomes));
    Ok(())
}

fn capability(out: &PathBuf, points: usize, limit: f64) -> Result<(), String> {
    use pm_core::distribution::ForceBounds;
    use pm_core::dynamics::Wrench;
    use pm_core::inverse_kinematics::{check_stroke, inverse_kinematics};
    use pm_core::jacobian::{conditioning, inverse_jacobian};
    use pm_sim::optimal::force_capability;
    use std::io::Write;
    if points < 2 {
        return Err("--points must be at least 2".into());
    }
    let p = Params::paper();
    let bounds = ForceBounds::symmetric(limit);
    let directions = [
        Wrench {
            force: nalgebra::Vector3::new(0.0, 0.0, -1.0),
            moment: nalgebra::Vector3::zeros(),
        },
        Wrench {
            force: nalgebra::Vector3::zeros(),
            moment: nalgebra::Vector3::new(1.0, 0.0, 0.0),
        },
    ];
    let file = std::fs::File::create(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut w = std::io::BufWriter::new(file);
    let io = |e: std::io::Error| e.to_string();
    writeln!(
        w,
        "z,alpha,beta,sigma_min,condition,force_z_4,force_z_3,moment_x_4,moment_x_3"
    )
    .map_err(io)?;
    let grid = |lo: f64, hi: f64, k: usize| lo + (hi - lo) * k as f64 / (points - 1) as f64;
    let half = core::f64::consts::PI / 6.0;
    let mut rows = 0;
    for i in 0..points {
        for j in 0..points {
            for k in 0..points {
                let x = pm_core::TaskVector::new(
                    grid(0.68, 0.72, i),
                    grid(-half, half, j),
                    grid(-half, half, k),
                );
                let Ok(limbs) = inverse_kinematics(&p, &x) else {
                    continue;
                };
                if check_stroke(&p, &limbs.lengths).is_err() {
                    continue;
                }
                let c = conditioning(&inverse_jacobian(&limbs));
                let mut cap = [f64::NAN; 4];
                for (d, direction) in directions.iter().enumerate() {
                    for (r, without) in [false, true].into_iter().enumerate() {
                        cap[2 * d + r] = force_capability(&p, &limbs, direction, &bounds, without)
                            .map_or(f64::NAN, |c| c.scale);
                    }
                }
                writeln!(
                    w,
                    "{},{},{},{},{},{},{},{},{}",
                    x[0],
                    x[1],
                    x[2],
                    c.sigma_min,
                    c.condition_number(),
                    cap[0],
                    cap[1],
                    cap[2],
                    cap[3]
                )
                .map_err(io)?;
                rows += 1;
            }
        }
    }
    w.flush().map_err(io)?;
    say!("wrote {} ({rows} poses)", out.display());
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match &cli.command {
        Command::Paper(args) => paper(args),
        Command::Table {
            gains,
            seed,
            params,
            entry,
        } => table(*gains, *seed, params.as_deref(), entry.entry()),
        Command::Accuracy { params, seed } => accuracy(params, *seed),
        Command::Sweep(args) => sweep(args),
        Command::Excite(args) => excite(args),
        Command::Identify(args) => identify(args),
        Command::IdentifyCoverage(args) => identify_coverage(args),
        Command::Calibrate(args) => calibrate(args),
        Command::CalibPoses(args) => calib_poses(args),
        Command::Path(args) => cli::path::path(args),
        Command::Capability { out, points, limit } => capability(out, *points, *limit),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say_err!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
