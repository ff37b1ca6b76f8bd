//! `pm-daemon`: the controller PC's loop, and (`pm-daemon emulator`) the
//! drive emulator.
//!
//! ```text
//! cargo run --release -p pm-daemon                         # emulator child, paper trajectory, 5 s at 1 kHz
//! cargo run --release -p pm-daemon -- --rate 10000 --duration 2 --out run.mcap
//! cargo run --release -p pm-daemon -- --config daemon.toml --drives external
//! cargo run --release -p pm-daemon -- emulator --prefix lab    # drives for an external daemon
//! cargo run --release -p pm-daemon -- monitor --foxglove 127.0.0.1:8765 --prefix lab  # live view
//! ```
//!
//! Exit codes: 0 the run completed (or was stopped by SIGINT/SIGTERM);
//! 2 bad configuration or arguments; 3 safe stop (watchdog, rejected frames,
//! drives stopped); 4 fault; 5 start-up failure (services, a daemon already
//! running under the prefix, no drives, recording file; for `monitor`: the
//! WebSocket server, the services, no daemon within `--wait`).

use clap::{Args, Parser, Subcommand};
use core::sync::atomic::{AtomicBool, Ordering};
use core::time::Duration;
use pm_core::TaskVector;
use pm_core::control::hybrid::HybridConfig;
use pm_daemon::alloc_count::CountingAllocator;
use pm_daemon::config::{Config, ConfigError, DriveSource, PresetName, TrajectorySource, Wait};
use pm_daemon::daemon::{Daemon, Outcome};
use pm_daemon::emulator::{
    EmulatorConfig, FaultKind, FaultPlan, FaultSpec, InjectKind, run_emulator,
};
use pm_daemon::frames::REJECTION_NAMES;
use pm_daemon::process::ChildProcess;
use pm_daemon::realtime::{RealtimeRequest, apply};
use pm_daemon::record::{WriterConfig, spawn};
use pm_daemon::relay::{Relay, RelaySummary};
use pm_daemon::services::{DaemonPorts, create_node};
use pm_daemon::state::{State, StopReason};
use pm_sim::metrics::Metrics;
use pm_sim::setup::compensations_in;
use pm_sim::{say, say_err};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const EXIT_CONFIG: u8 = 2;
const EXIT_SAFE_STOP: u8 = 3;
const EXIT_FAULT: u8 = 4;
const EXIT_STARTUP: u8 = 5;

#[derive(Parser)]
#[command(
    name = "pm-daemon",
    version,
    about = "Real-time control loop of the 2RPU-2SPR tilting head over iceoryx2",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Sub>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Subcommand)]
enum Sub {
    /// Play the four drives with the pm-sim plant in real time.
    Emulator(EmulatorArgs),
    /// Serve a running daemon's services live to Foxglove (WebSocket), as a
    /// separate monitor process.
    #[cfg(feature = "foxglove")]
    Monitor(MonitorArgs),
}

#[cfg(feature = "foxglove")]
#[derive(Args)]
struct MonitorArgs {
    /// Address of the Foxglove WebSocket server (`host:port`; loopback by
    /// default, e.g. 0.0.0.0:8765 opens it to the network; port 0: any free one).
    #[arg(long, value_name = "HOST:PORT", default_value = "127.0.0.1:8765")]
    foxglove: std::net::SocketAddr,
    /// Service prefix of the daemon.
    #[arg(long, default_value = "default")]
    prefix: String,
    /// iceoryx2 domain of the daemon.
    #[arg(long)]
    domain: Option<String>,
    /// The daemon's TOML configuration, for its `[tool]` (the tip /tcp follows).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Cycles sent per second of trajectory time (Hz); every cycle is read.
    #[arg(long, default_value_t = pm_daemon::live_view::DEFAULT_SEND_RATE_HZ)]
    send_rate: f64,
    /// How long to wait for the daemon to appear (s).
    #[arg(long, default_value_t = 60.0)]
    wait: f64,
}

#[derive(Args)]
struct RunArgs {
    /// TOML configuration file (every key optional; see the crate docs).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Trajectory length (s); overrides run.duration_s.
    #[arg(long)]
    duration: Option<f64>,
    /// Drive cycle rate (Hz); overrides run.rate_hz.
    #[arg(long)]
    rate: Option<u32>,
    /// Service prefix (services are pm/<prefix>/...); overrides services.prefix.
    #[arg(long)]
    prefix: Option<String>,
    /// iceoryx2 domain (prefix of its files); overrides services.domain.
    #[arg(long)]
    domain: Option<String>,
    /// Start the emulator as a child, or wait for external drives; overrides drives.source.
    #[arg(long, value_enum)]
    drives: Option<DriveSource>,
    /// Emulator plant preset; overrides drives.preset.
    #[arg(long, value_enum)]
    preset: Option<PresetName>,
    /// MCAP recording file; overrides recording.path.
    #[arg(long, value_name = "FILE.mcap")]
    out: Option<PathBuf>,
    /// Do not record.
    #[arg(long)]
    no_record: bool,
}

#[derive(Args)]
struct EmulatorArgs {
    /// Service prefix.
    #[arg(long, default_value = "default")]
    prefix: String,
    /// iceoryx2 domain (prefix of its files).
    #[arg(long)]
    domain: Option<String>,
    /// Drive cycle rate (Hz).
    #[arg(long, default_value_t = 1000)]
    rate: u32,
    /// Plant preset.
    #[arg(long, value_enum, default_value_t = PresetName::Ideal)]
    preset: PresetName,
    /// Sensor-noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Brake after this long without a command (s; whole periods, at
    /// least one).
    #[arg(long, default_value_t = 0.05)]
    command_timeout_s: f64,
    /// Time from the first enabling command until the brakes are open
    /// (s; whole periods; 0: at the next tick), as a real drive's enable
    /// and brake release.
    #[arg(long, default_value_t = 0.0)]
    release_delay_s: f64,
    /// Exit when this process is no longer the parent.
    #[arg(long)]
    parent_pid: Option<u32>,
    /// Exit after this long in any case (s).
    #[arg(long, default_value_t = 3600.0)]
    max_duration: f64,
    /// SCHED_FIFO priority (1–99) of the emulator's loop; a refusal is a warning.
    #[arg(long)]
    fifo_priority: Option<i32>,
    /// Lock the emulator's memory (mlockall); a refusal is a warning.
    #[arg(long)]
    lock_memory: bool,
    /// Lock-step: each tick waits for the command of the previous frame
    /// (simulation in the loop, not real time).
    #[arg(long)]
    lockstep: bool,
    /// Corrupt feedback frames after the release (tests).
    #[arg(long, value_enum)]
    inject: Option<InjectKind>,
    /// First corrupted frame, counted from the release.
    #[arg(long, default_value_t = 100)]
    inject_start: u64,
    /// Frames corrupted.
    #[arg(long, default_value_t = 1)]
    inject_count: u64,
    /// The pose the drives start braked at, `z,alpha,beta` (m, rad, rad):
    /// the reference's first point (default: that of `--config`'s
    /// reference, else the default configuration's, the start of the paper
    /// trajectory's lead-in).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    start: Option<Vec<f64>>,
    /// The daemon's configuration whose reference's first pose the drives
    /// start braked at (a part program is planned for it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Fault plan (TOML, see the emulator module docs): drop, delay,
    /// duplicate, reorder, corrupt, freeze a drive, stick the force
    /// sensor, jump an encoder, stop publishing.
    #[arg(long, value_name = "FILE")]
    fault_plan: Option<PathBuf>,
}

/// The plan of `--fault-plan` plus the one fault of `--inject`.
fn fault_plan(args: &EmulatorArgs) -> Result<FaultPlan, String> {
    let mut plan = match &args.fault_plan {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
            FaultPlan::from_toml(&text).map_err(|e| format!("{}: {e}", path.display()))?
        }
        None => FaultPlan::default(),
    };
    if let Some(kind) = args.inject {
        plan.fault.push(FaultSpec {
            kind: FaultKind::Corrupt,
            start: args.inject_start,
            count: args.inject_count,
            limb: 1,
            periods: 0,
            jump_m: 0.0,
            force_n: 0.0,
            corruption: Some(kind),
        });
    }
    Ok(plan)
}

fn install_signal_handler() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
        say_err!("warning: cannot install the SIGINT/SIGTERM handler: {e}");
    }
    stop
}

fn emulator(args: &EmulatorArgs) -> ExitCode {
    if !pm_daemon::config::valid_prefix(&args.prefix) {
        say_err!(
            "pm-daemon emulator: --prefix {:?} is not a valid prefix",
            args.prefix
        );
        return ExitCode::from(EXIT_CONFIG);
    }
    if let Some(d) = &args.domain
        && !(pm_daemon::config::valid_prefix(d) && d.len() <= 32)
    {
        say_err!("pm-daemon emulator: --domain {d:?} is not a valid domain");
        return ExitCode::from(EXIT_CONFIG);
    }
    if !(1..=pm_daemon::config::MAX_RATE_HZ).contains(&args.rate) {
        say_err!(
            "pm-daemon emulator: --rate {} must be 1–20000 Hz",
            args.rate
        );
        return ExitCode::from(EXIT_CONFIG);
    }
    if !(args.command_timeout_s.is_finite()
        && args.command_timeout_s > 0.0
        && args.command_timeout_s <= pm_daemon::config::MAX_HANDSHAKE_S)
    {
        say_err!(
            "pm-daemon emulator: --command-timeout-s {} must be finite, positive and at most 3600 s",
            args.command_timeout_s
        );
        return ExitCode::from(EXIT_CONFIG);
    }
    if !(args.release_delay_s.is_finite()
        && (0.0..=pm_daemon::config::MAX_HANDSHAKE_S).contains(&args.release_delay_s))
    {
        say_err!(
            "pm-daemon emulator: --release-delay-s {} must be finite, in 0–3600 s",
            args.release_delay_s
        );
        return ExitCode::from(EXIT_CONFIG);
    }
    let faults = match fault_plan(args) {
        Ok(p) => p,
        Err(e) => {
            say_err!("pm-daemon emulator: {e}");
            return ExitCode::from(EXIT_CONFIG);
        }
    };
    let start = match args.start.as_deref() {
        // The default configuration's first pose: the paper trajectory's
        // lead-in's.
        None => match args
            .config
            .as_deref()
            .map_or_else(|| Ok(Config::default()), Config::load)
            .and_then(|c| c.validate().map(|()| c))
            .and_then(|c| c.trajectory())
        {
            Ok(t) => t.start(),
            Err(e) => {
                say_err!("pm-daemon emulator: {e}");
                return ExitCode::from(EXIT_CONFIG);
            }
        },
        Some(&[z, alpha, beta]) => TaskVector::new(z, alpha, beta),
        Some(other) => {
            say_err!(
                "pm-daemon emulator: --start needs z,alpha,beta, got {} values",
                other.len()
            );
            return ExitCode::from(EXIT_CONFIG);
        }
    };
    let stop = install_signal_handler();
    for warning in apply(&RealtimeRequest {
        lock_memory: args.lock_memory,
        cpu: None,
        fifo_priority: args.fifo_priority,
    }) {
        say_err!("emulator warning: {warning}");
    }
    let config = EmulatorConfig {
        prefix: args.prefix.clone(),
        domain: args.domain.clone(),
        rate_hz: args.rate,
        preset: args.preset.preset(),
        seed: args.seed,
        command_timeout_s: args.command_timeout_s,
        parent_pid: args.parent_pid,
        max_duration_s: args.max_duration,
        lockstep: args.lockstep,
        faults,
        start,
        release_delay_s: args.release_delay_s,
    };
    match run_emulator(&config, &stop) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            say_err!("pm-daemon emulator: {e}");
            ExitCode::from(EXIT_STARTUP)
        }
    }
}

#[cfg(feature = "foxglove")]
fn monitor(args: &MonitorArgs) -> ExitCode {
    use pm_daemon::live_view::{MonitorConfig, MonitorEnd, run_monitor};
    if !pm_daemon::config::valid_prefix(&args.prefix) {
        say_err!(
            "pm-daemon monitor: --prefix {:?} is not a valid prefix",
            args.prefix
        );
        return ExitCode::from(EXIT_CONFIG);
    }
    if let Some(d) = &args.domain
        && !(pm_daemon::config::valid_prefix(d) && d.len() <= 32)
    {
        say_err!("pm-daemon monitor: --domain {d:?} is not a valid domain");
        return ExitCode::from(EXIT_CONFIG);
    }
    if !(args.send_rate.is_finite() && args.send_rate > 0.0) {
        say_err!(
            "pm-daemon monitor: --send-rate {} must be a positive rate (Hz)",
            args.send_rate
        );
        return ExitCode::from(EXIT_CONFIG);
    }
    let drawing = args
        .config
        .as_ref()
        .map_or_else(|| Ok(Config::default()), |p| Config::load(p))
        .and_then(|c| {
            let scenario = c.scenario()?;
            Ok((c.tool()?, scenario.controller.params, scenario.labels))
        });
    let (tool, params, labels) = match drawing {
        Ok(t) => t,
        Err(e) => {
            say_err!("pm-daemon monitor: {e}");
            return ExitCode::from(EXIT_CONFIG);
        }
    };
    let config = MonitorConfig {
        prefix: args.prefix.clone(),
        domain: args.domain.clone(),
        host: args.foxglove.ip().to_string(),
        port: args.foxglove.port(),
        send_rate_hz: args.send_rate,
        tool,
        params,
        labels,
        wait_s: args.wait,
    };
    let stop = install_signal_handler();
    let listening = |port: u16| {
        say!(
            "pm-daemon monitor: serving pm/{}/ to Foxglove on ws://{}:{port} at {} Hz",
            config.prefix,
            args.foxglove.ip(),
            config.send_rate_hz
        );
    };
    match run_monitor(&config, &stop, listening) {
        Ok(o) => {
            let why = match o.end {
                MonitorEnd::DaemonEnded => "the daemon ended",
                _ => "stopped",
            };
            say!(
                "pm-daemon monitor: {why}; {} cycle frames read, {} sent",
                o.frames,
                o.sent
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            say_err!("pm-daemon monitor: {e}");
            ExitCode::from(EXIT_STARTUP)
        }
    }
}

fn load_config(args: &RunArgs) -> Result<Config, ConfigError> {
    let mut c = match &args.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    if let Some(d) = args.duration {
        c.run.duration_s = d;
    }
    if let Some(r) = args.rate {
        c.run.rate_hz = r;
    }
    if let Some(p) = &args.prefix {
        c.services.prefix.clone_from(p);
    }
    if let Some(d) = &args.domain {
        c.services.domain = Some(d.clone());
    }
    if let Some(d) = args.drives {
        c.drives.source = d;
    }
    if let Some(p) = args.preset {
        c.drives.preset = p;
    }
    if let Some(o) = &args.out {
        c.recording.path.clone_from(o);
    }
    if args.no_record {
        c.recording.enabled = false;
    }
    c.validate()?;
    Ok(c)
}

fn emulator_args(c: &Config, start: &TaskVector) -> Vec<String> {
    let handshake = c.drives.handshake_timeout_s;
    let mut args: Vec<String> = vec![
        "emulator".into(),
        "--prefix".into(),
        c.services.prefix.clone(),
        "--rate".into(),
        c.run.rate_hz.to_string(),
        "--preset".into(),
        c.drives.preset.name().into(),
        "--seed".into(),
        c.drives.seed.to_string(),
        "--command-timeout-s".into(),
        c.drives.command_timeout_s.to_string(),
        "--release-delay-s".into(),
        c.drives.emulator_release_delay_s.to_string(),
        "--parent-pid".into(),
        std::process::id().to_string(),
        "--max-duration".into(),
        (c.run.duration_s + handshake + 60.0).to_string(),
        "--start".into(),
        format!("{},{},{}", start[0], start[1], start[2]),
    ];
    if let Some(d) = &c.services.domain {
        args.extend(["--domain".into(), d.clone()]);
    }
    if c.drives.lockstep {
        args.push("--lockstep".into());
    }
    if let Some(p) = c.realtime.fifo_priority {
        args.extend(["--fifo-priority".into(), p.to_string()]);
    }
    if c.realtime.lock_memory {
        args.push("--lock-memory".into());
    }
    args
}

/// Waits for the first feedback frame, giving up early if the emulator
/// child exits.
fn wait_for_drives(
    ports: &DaemonPorts,
    child: &mut Option<ChildProcess>,
    config: &Config,
) -> Result<(), String> {
    let until =
        std::time::Instant::now() + Duration::from_secs_f64(config.drives.handshake_timeout_s);
    loop {
        if ports.feedback.has_samples().unwrap_or(false) {
            return Ok(());
        }
        if let Some(c) = child.as_mut()
            && let Some(status) = c.exited()
        {
            return Err(format!(
                "the drive emulator exited before publishing ({status})"
            ));
        }
        if std::time::Instant::now() > until {
            return Err(format!(
                "no feedback on pm/{}/feedback within drives.handshake_timeout_s = {} s",
                config.services.prefix, config.drives.handshake_timeout_s
            ));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Which compensations the controller runs, with the drive model and
/// observer they use.
fn describe_controller(c: &HybridConfig) -> String {
    let observer = c.observer.map_or(String::new(), |o| {
        format!(", observer {} rad/s", o.bandwidth)
    });
    format!(
        "controller compensations: {} (drive model T_a {} s, delay {} periods{observer})",
        compensations_in(c).name(),
        c.drive.time_constant,
        c.drive.delay
    )
}

fn metadata(
    c: &Config,
    controller: &HybridConfig,
    o: &Outcome,
    relayed: &RelaySummary,
) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_owned(), v);
    };
    put("compensate", compensations_in(controller).name());
    put("recording_encoding", c.recording.encoding.name().into());
    put(
        "wait",
        match c.realtime.wait {
            Wait::Event => "event",
            Wait::Spin => "spin",
        }
        .into(),
    );
    put(
        "drive_time_constant_s",
        controller.drive.time_constant.to_string(),
    );
    put("drive_delay_periods", controller.drive.delay.to_string());
    put(
        "observer_bandwidth",
        controller
            .observer
            .map_or("off".into(), |o| o.bandwidth.to_string()),
    );
    put("state", o.state.name().into());
    put("reason", o.reason.map_or("none", StopReason::name).into());
    if let Some(trip) = &o.trip {
        put("trip", trip.to_string());
    }
    put("prefix", c.services.prefix.clone());
    put("rate_hz", c.run.rate_hz.to_string());
    put("preset", c.drives.preset.name().into());
    put("cycles", o.cycles.to_string());
    put("steps", o.steps.to_string());
    put("overruns", o.stats.overruns.to_string());
    put("skipped_frames", o.stats.skipped_frames.to_string());
    put("dropped_records", o.dropped_records.to_string());
    put("loop_allocations", o.loop_allocations.to_string());
    let st = &o.status;
    put("relay_dropped", st.relay_dropped.to_string());
    put("relay_cycles", relayed.cycles.to_string());
    put("relay_statuses", relayed.statuses.to_string());
    put("relay_steering", relayed.steering.to_string());
    put("steering_dropped", relayed.steering_dropped.to_string());
    // The EtherCAT gateway's bus, when one ran the drives (docs/gateway.md).
    if let Some(b) = &relayed.bus {
        let triple = |v: [u64; 3]| format!("{} {} {}", v[0], v[1], v[2]);
        put("bus_cycles", b.cycles.to_string());
        put(
            "bus_working_counter_short",
            b.working_counter_short.to_string(),
        );
        put("bus_same_cycle", b.same_cycle.to_string());
        put("bus_frames_sent_received_unmatched", triple(b.frames));
        put("bus_latency_ns_p50_p99_max", triple(b.latency_ns));
        put("bus_jitter_ns_p50_p99_max", triple(b.jitter_ns));
        put(
            "bus_stop",
            format!("{} {} {:#06x}", b.stop, b.stop_limb, b.stop_code),
        );
        put("bus_cyclic_allocations", b.allocations[0].to_string());
    }
    put("reference_accepted", st.reference_accepted.to_string());
    put("reference_rejected", st.reference_rejected.to_string());
    for (name, count) in REJECTION_NAMES.iter().zip(o.rejected) {
        put(&format!("rejected_{name}"), count.to_string());
    }
    for (name, h) in [
        ("jitter", &o.stats.jitter),
        ("compute", &o.stats.compute),
        ("latency", &o.stats.latency),
    ] {
        let [p50, p99, max] = h.summary();
        put(&format!("{name}_p50_ns"), p50.to_string());
        put(&format!("{name}_p99_ns"), p99.to_string());
        put(&format!("{name}_max_ns"), max.to_string());
    }
    if let Some(f) = &o.last_feedback {
        put("drive_commands_missed", f.commands_missed.to_string());
        put("drive_commands_rejected", f.commands_rejected.to_string());
    }
    m
}

fn daemon(args: &RunArgs) -> ExitCode {
    let config = match load_config(args) {
        Ok(c) => c,
        Err(e) => {
            say_err!("pm-daemon: {e}");
            return ExitCode::from(EXIT_CONFIG);
        }
    };
    // A part program is planned here, before anything starts: a refusal
    // (file, line, reason) is a configuration error.
    let trajectory = match config.trajectory() {
        Ok(t) => t,
        Err(e) => {
            say_err!("pm-daemon: {e}");
            return ExitCode::from(EXIT_CONFIG);
        }
    };
    match run_daemon(&config, trajectory) {
        Ok(code) => code,
        Err(e) => {
            say_err!("pm-daemon: {e}");
            ExitCode::from(EXIT_STARTUP)
        }
    }
}

fn run_daemon(config: &Config, trajectory: TrajectorySource) -> Result<ExitCode, String> {
    let stop = install_signal_handler();
    let prefix = &config.services.prefix;
    let (node, cleanup) =
        create_node("pm-daemon", config.services.domain.as_deref()).map_err(|e| e.to_string())?;
    if cleanup.dead_nodes > 0 {
        say!(
            "removed the stale resources of {} dead iceoryx2 node(s) ({} failed)",
            cleanup.removed,
            cleanup.failed
        );
    }
    let ports = DaemonPorts::open(&node, prefix).map_err(|e| e.to_string())?;
    // Before the loop's real-time settings: the relay keeps the default
    // scheduler and every CPU.
    let (relay, link) = Relay::spawn(prefix, config.services.domain.as_deref())
        .map_err(|e| format!("relay: {e}"))?;
    say!(
        "pm-daemon: services pm/{prefix}/{{command,feedback,pose}} (loop), \
         pm/{prefix}/{{status,cycle,monitor/*,reference,parameters,request}} (relay), rate {} Hz, duration {} s",
        config.run.rate_hz,
        config.run.duration_s
    );
    let scenario = config.scenario().map_err(|e| e.to_string())?;
    if let TrajectorySource::Path(p) = &trajectory {
        let plan = &p.plan;
        say!(
            "pm-daemon: part program {}: {} CL points, {:.1} mm, planned {:.3} s (time-optimal {:.3} s), feed override {:.0} %",
            plan.path.file(),
            plan.path.knots().len(),
            plan.path.length() * 1e3,
            plan.motion.duration(),
            plan.motion.maximal.duration(),
            p.feed_override * 100.0
        );
    }
    say!("pm-daemon: {}", describe_controller(&scenario.controller));
    let r = &config.recording;
    let ts = scenario.controller.sample_time;
    let (records, writer) = spawn(WriterConfig {
        path: r.enabled.then(|| r.path.clone()),
        scenario,
        capacity: r.queue_capacity,
        encoding: r.encoding,
        program: match &trajectory {
            TrajectorySource::Path(p) => Some(p.clone()),
            _ => None,
        },
        origin: -(trajectory.lead_in_samples(ts) as f64) * ts,
    })
    .map_err(|e| format!("recording: {e}"))?;
    let mut child = match config.drives.source {
        DriveSource::External => None,
        DriveSource::Emulator => {
            let exe = std::env::current_exe().map_err(|e| format!("own executable: {e}"))?;
            let child = ChildProcess::spawn(&exe, &emulator_args(config, &trajectory.start()))
                .map_err(|e| format!("cannot start the drive emulator: {e}"))?;
            say!("pm-daemon: drive emulator started, pid {}", child.pid());
            Some(child)
        }
    };
    wait_for_drives(&ports, &mut child, config)?;
    // Connect to the pose publisher now, not in the first Running cycle.
    let _ = ports.pose.has_samples();
    let rt = &config.realtime;
    for warning in apply(&RealtimeRequest {
        lock_memory: rt.lock_memory,
        cpu: rt.cpu,
        fifo_priority: rt.fifo_priority,
    }) {
        say_err!("warning: {warning}");
    }
    let daemon = Daemon::new(
        config,
        scenario.controller,
        trajectory,
        ports,
        link,
        Some(records),
        &stop,
    )
    .map_err(|e| format!("controller: {e}"))?;
    let (outcome, records) = daemon.run();
    let relayed = relay.finish();
    if let Some(r) = records {
        r.finish(metadata(config, &scenario.controller, &outcome, &relayed));
    }
    let written = writer.join().map_err(|_| "the recording thread panicked")?;
    if let Some(c) = child {
        c.stop(Duration::from_secs(3));
    }
    report(config, &outcome, &written);
    let interrupted = stop.load(Ordering::Relaxed);
    Ok(ExitCode::from(match (outcome.state, outcome.reason) {
        (
            State::SafeStop,
            Some(StopReason::Completed | StopReason::Signal | StopReason::Request),
        ) => 0,
        (State::SafeStop, _) => EXIT_SAFE_STOP,
        (State::Fault, _) => EXIT_FAULT,
        // Interrupted during the hand-shake: nothing ran, nothing failed.
        _ if interrupted => 0,
        _ => EXIT_STARTUP,
    }))
}

fn report(config: &Config, o: &Outcome, written: &pm_daemon::record::WriterResult) {
    say!(
        "pm-daemon: final state {} ({}) after {} cycles, {} controller steps",
        o.state,
        o.reason
            .map_or("hand-shake not completed", StopReason::name),
        o.cycles,
        o.steps
    );
    if let Some(drives) = o.period_mismatch {
        say!(
            "pm-daemon: the drives' period is {drives} ns, the daemon's {} ns ([run] rate_hz = {}): \
             refused",
            config.period_ns(),
            config.run.rate_hz
        );
    }
    if let Some(trip) = &o.trip {
        say!("supervision: {trip}");
    }
    pm_sim::console::text(&o.stats.report());
    let rejected: Vec<String> = REJECTION_NAMES
        .iter()
        .zip(o.rejected)
        .map(|(n, c)| format!("{n} {c}"))
        .collect();
    say!("rejected feedback frames: {}", rejected.join(", "));
    say!(
        "dropped records: {} | allocations in the loop thread: {}",
        o.dropped_records,
        o.loop_allocations
    );
    if let Some(f) = &o.last_feedback {
        say!(
            "drives: commands missed {}, commands rejected {}",
            f.commands_missed,
            f.commands_rejected
        );
    }
    if written.console_dropped > 0 {
        say!(
            "console lines left out (stdout did not keep up): {}",
            written.console_dropped
        );
    }
    print_tracking(&written.metrics);
    if let Some(p) = &written.path {
        say!(
            "part program: contour deviation at the tip RMS {:.2} µm, max {:.2} µm; tracking RMS {:.2} µm, max {:.2} µm \
             (the controller's pose estimate, {} cycles, {} held)",
            p.contour_rms * 1e6,
            p.contour_max * 1e6,
            p.tracking_rms * 1e6,
            p.tracking_max * 1e6,
            p.samples,
            p.held
        );
    }
    match &written.file {
        Ok(s) => say!(
            "recording: {} ({} messages)",
            config.recording.path.display(),
            s.messages
        ),
        Err(e) if config.recording.enabled => say_err!("recording failed: {e}"),
        Err(_) => {}
    }
}

fn print_tracking(m: &Metrics) {
    pm_sim::console::text(&format!("tracking: {m}"));
}

fn main() -> ExitCode {
    #[cfg(feature = "alloc-probe")]
    pm_daemon::alloc_count::probe::arm_from_env();
    let cli = Cli::parse();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    match &cli.command {
        Some(Sub::Emulator(args)) => emulator(args),
        #[cfg(feature = "foxglove")]
        Some(Sub::Monitor(args)) => monitor(args),
        None => daemon(&cli.run),
    }
}
