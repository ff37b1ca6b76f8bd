//! `pm-ethercat`: the EtherCAT gateway (`pm-ethercat gateway`), the
//! ring's scan (`pm-ethercat scan`) and the software EtherCAT ring
//! (`pm-ethercat ring`).
//!
//! Exit codes: 0 stopped by SIGINT/SIGTERM or `--max-duration`; 2 bad
//! arguments or configuration (the message names the key); 3 the
//! gateway stopped the drives (a bus fault: its reason on the exit line);
//! 5 start-up failure (no such interface, no permission for a raw
//! socket, a ring that is not the configured one, a refused state, a
//! start pose that cannot be held).

use clap::{Parser, Subcommand, ValueEnum};
use core::sync::atomic::{AtomicBool, Ordering};
use pm_core::TaskVector;
use pm_daemon::alloc_count::CountingAllocator;
use pm_daemon::realtime::{RealtimeRequest, apply};
use pm_ethercat::config::RingConfig;
use pm_ethercat::gateway_config::GatewayConfig;
use pm_ethercat::gateway_run::GatewayOptions;
use pm_ethercat::ring::Ring;
use pm_ethercat::socket::RawSocket;
use pm_sim::scenario::Preset;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const EXIT_CONFIG: u8 = 2;
const EXIT_BUS_STOP: u8 = 3;
const EXIT_STARTUP: u8 = 5;

#[derive(Parser)]
#[command(
    name = "pm-ethercat",
    about = "A software EtherCAT ring of four CiA 402 drives"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Four emulated CiA 402 drives with the pm-sim plant behind one raw socket.
    Ring(RingArgs),
    /// The daemon's drives over EtherCAT: brings the ring to OP and speaks
    /// the daemon's drive services under `--prefix`.
    Gateway(GatewayArgs),
    /// Scans the ring: drives, identities, names, states, mappings.
    Scan(ScanArgs),
}

#[derive(clap::Args)]
struct GatewayArgs {
    /// The network interface of the ring (raw socket; needs CAP_NET_RAW).
    #[arg(long)]
    interface: String,
    /// The daemon's service prefix (`pm/<prefix>/…`).
    #[arg(long, default_value = "default")]
    prefix: String,
    /// iceoryx2 domain.
    #[arg(long)]
    domain: Option<String>,
    /// Configuration (TOML: [bus], [drive] scale table, [identity], [encoder]).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Write the bus traffic as pcapng.
    #[arg(long, value_name = "FILE")]
    capture: Option<PathBuf>,
    /// Stop after this long (s).
    #[arg(long)]
    max_duration: Option<f64>,
    /// SCHED_FIFO priority (1–99) of the bus thread; a refusal is a warning.
    #[arg(long)]
    fifo_priority: Option<i32>,
    /// Pin the bus thread to this CPU; a refusal is a warning.
    #[arg(long)]
    cpu: Option<usize>,
    /// Lock the gateway's memory (mlockall); a refusal is a warning.
    #[arg(long)]
    lock_memory: bool,
}

#[derive(clap::Args)]
struct ScanArgs {
    /// The network interface of the ring.
    #[arg(long)]
    interface: String,
    /// The configuration whose identity and scale the scan checks.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
}

fn gateway_config(path: Option<&PathBuf>) -> Result<GatewayConfig, ExitCode> {
    match path {
        Some(p) => GatewayConfig::load(p).map_err(|e| {
            eprintln!("pm-ethercat: {e}");
            ExitCode::from(EXIT_CONFIG)
        }),
        None => Ok(GatewayConfig::default()),
    }
}

fn max_duration(seconds: Option<f64>) -> Result<Option<u64>, ExitCode> {
    match seconds {
        None => Ok(None),
        Some(s) if s.is_finite() && s > 0.0 => Ok(Some((s * 1e9) as u64)),
        Some(s) => {
            eprintln!("pm-ethercat: --max-duration {s} must be positive");
            Err(ExitCode::from(EXIT_CONFIG))
        }
    }
}

fn signal_flag() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
        eprintln!("pm-ethercat: warning: no SIGINT/SIGTERM handler: {e}");
    }
    stop
}

fn gateway(args: &GatewayArgs) -> ExitCode {
    let config = match gateway_config(args.config.as_ref()) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let max_duration_ns = match max_duration(args.max_duration) {
        Ok(d) => d,
        Err(code) => return code,
    };
    let options = GatewayOptions {
        interface: args.interface.clone(),
        prefix: args.prefix.clone(),
        domain: args.domain.clone(),
        max_duration_ns,
        capture: args.capture.clone(),
        realtime: RealtimeRequest {
            lock_memory: args.lock_memory,
            cpu: args.cpu,
            fifo_priority: args.fifo_priority,
        },
    };
    let stop = signal_flag();
    let mut say = |line: &str| pm_sim::say!("{line}");
    match pm_ethercat::gateway_run::run(&config, &options, &stop, &mut say) {
        Ok(summary) => {
            pm_sim::say!("{}", summary.line());
            if summary.stop.is_some() {
                ExitCode::from(EXIT_BUS_STOP)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("pm-ethercat gateway: {e}");
            ExitCode::from(EXIT_STARTUP)
        }
    }
}

fn scan(args: &ScanArgs) -> ExitCode {
    let config = match gateway_config(args.config.as_ref()) {
        Ok(c) => c,
        Err(code) => return code,
    };
    match pm_ethercat::gateway_run::scan(&config, &args.interface) {
        Ok(report) => {
            pm_sim::say!("{report}");
            if report.lines().any(|l| l.starts_with("check: four drives")) {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(EXIT_STARTUP)
            }
        }
        Err(e) => {
            eprintln!("pm-ethercat scan: {e}");
            ExitCode::from(EXIT_STARTUP)
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum PresetArg {
    Ideal,
    Realistic,
}

#[derive(clap::Args)]
struct RingArgs {
    /// The network interface (raw socket, EtherType 0x88A4; needs CAP_NET_RAW).
    #[arg(long)]
    interface: String,
    /// Configuration (TOML: [drive] datasheet, [identity], [timing]).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The pm-sim plant preset.
    #[arg(long, value_enum, default_value = "ideal")]
    preset: PresetArg,
    /// Sensor-noise seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The pose the drives start braked at, `z,alpha,beta` (m, rad, rad;
    /// default: the daemon's default first pose, the start of the paper
    /// trajectory's lead-in, as `pm-daemon emulator`).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    start: Option<Vec<f64>>,
    /// Stop after this long (s).
    #[arg(long)]
    max_duration: Option<f64>,
    /// SCHED_FIFO priority (1–99) of the ring's thread; a refusal is a warning.
    #[arg(long)]
    fifo_priority: Option<i32>,
    /// Pin the ring's thread to this CPU (an isolated one on a controller
    /// PC); a refusal is a warning.
    #[arg(long)]
    cpu: Option<usize>,
    /// Lock the ring's memory (mlockall); a refusal is a warning.
    #[arg(long)]
    lock_memory: bool,
}

fn ring(args: &RingArgs) -> ExitCode {
    let config = match &args.config {
        Some(path) => match RingConfig::load(path) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("pm-ethercat ring: {e}");
                return ExitCode::from(EXIT_CONFIG);
            }
        },
        None => RingConfig::default(),
    };
    let start = match args.start.as_deref() {
        // The daemon's default first pose: the paper trajectory's lead-in's.
        None => match pm_daemon::config::Config::default().trajectory() {
            Ok(t) => t.start(),
            Err(e) => {
                eprintln!("pm-ethercat ring: {e}");
                return ExitCode::from(EXIT_CONFIG);
            }
        },
        Some(&[z, alpha, beta]) if [z, alpha, beta].iter().all(|v| v.is_finite()) => {
            TaskVector::new(z, alpha, beta)
        }
        Some(other) => {
            eprintln!(
                "pm-ethercat ring: --start needs three finite values z,alpha,beta, got {other:?}"
            );
            return ExitCode::from(EXIT_CONFIG);
        }
    };
    let max_duration_ns = match max_duration(args.max_duration) {
        Ok(d) => d,
        Err(code) => return code,
    };
    let preset = match args.preset {
        PresetArg::Ideal => Preset::Ideal,
        PresetArg::Realistic => Preset::Realistic,
    };
    let mut ring = match Ring::new(&config, preset, args.seed, &start) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("pm-ethercat ring: {e}");
            return ExitCode::from(EXIT_STARTUP);
        }
    };
    let socket = match RawSocket::open(&args.interface) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("pm-ethercat ring: interface {}: {e}", args.interface);
            return ExitCode::from(EXIT_STARTUP);
        }
    };
    let stop = signal_flag();
    for warning in apply(&RealtimeRequest {
        lock_memory: args.lock_memory,
        cpu: args.cpu,
        fifo_priority: args.fifo_priority,
    }) {
        eprintln!("pm-ethercat ring: warning: {warning}");
    }
    println!(
        "ring: ready interface={} subdevices=4 preset={} vendor_id={:#010x} pid={}",
        args.interface,
        preset.name(),
        config.identity.vendor_id,
        std::process::id()
    );
    let summary = pm_ethercat::run::run(&mut ring, &socket, &stop, max_duration_ns);
    println!("{}", summary.line());
    ExitCode::SUCCESS
}

fn main() -> ExitCode {
    // iceoryx2 warns on every notification a departed daemon misses.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { EXIT_CONFIG } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match &cli.command {
        Command::Ring(args) => ring(args),
        Command::Gateway(args) => gateway(args),
        Command::Scan(args) => scan(args),
    }
}
