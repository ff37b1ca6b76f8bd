//! The daemon's configuration: a TOML file (every key optional, unknown
//! keys rejected), command-line overrides, then one validation pass whose
//! errors name the offending key.
//!
//! ## Watchdog defaults
//! The defaults (250 periods without feedback, 500 without a command at the
//! drives: 0.25 s and 0.5 s at 1 kHz) are loose on purpose: the development
//! VMs this stack is built on stall a process for 100 ms and more a few
//! times a minute (also under `SCHED_FIFO`, more so without it while other
//! builds run), and `cargo run -p pm-daemon` must get through its 5 s. On a real-time controller PC (PREEMPT_RT, isolated CPU)
//! set `feedback_timeout_periods` and `max_frame_age_periods` to 3–5 and
//! the drives' timeout to about twice that.
//!
//! ```toml
//! [run]
//! duration_s = 5.0          # length of the trajectory (s)
//! rate_hz = 1000            # drive cycle rate (Hz), 1–20000
//!
//! [services]
//! prefix = "default"        # services are pm/<prefix>/...
//! # domain = "lab1_"        # iceoryx2 domain (file prefix); unset: iceoryx2's default
//!
//! [drives]
//! source = "emulator"       # "emulator": start the drive emulator as a child; "external": wait for drives
//! preset = "ideal"          # emulator plant: "ideal" or "realistic" (pm-sim presets)
//! seed = 1                  # emulator sensor-noise seed
//! handshake_timeout_s = 10.0
//! command_timeout_s = 0.05  # the emulator brakes after this long without a command (s; whole periods, at least one)
//! lockstep = false          # emulator ticks wait for each command (simulation in the loop, not real time)
//! release_timeout_s = 1.0   # once running, the longest wait for the drives to report their brakes open (s); the trajectory's time starts at the first released frame
//! emulator_release_delay_s = 0.0  # the emulator's enable and brake release time (s; whole periods), as a real drive's
//!
//! [controller]
//! kind = "bpnn"             # "bpnn" (BP-network PID, the paper's), "pid" (joint PID) or "adaptive"
//! gains = "default"         # "default" (pm-core design) or "paper" (eq 45 as printed)
//! mode = "wrench-consistent"  # or "paper-selection" (eq 39 literally)
//! force_limit_n = 2000.0    # command saturation per limb (N)
//! pose_source = "forward-kinematics"  # or "vision"
//! # params = "params.toml"  # the controller's model: a params file (pm-sim identify), relative to the working directory; unset: the paper's
//! # Compensations of the machine (pm-core control::{friction, drive, observer}), as `pm-sim paper`'s options:
//! # compensate = "all"      # "all", "none", or a list of friction, lag, delay, observer; unset: the preset's ("all" realistic, "none" ideal)
//! # drive_time_constant_s = 0.002  # the controller's model of its drives: force-loop lag T_a (s); unset: the preset's (realistic 2 ms, ideal 0)
//! # drive_delay_periods = 1 # ... and whole periods from a measurement to its command's hold (0–4); unset: the preset's (realistic 1, ideal 0)
//! # bandwidth = 80.0        # closed-loop bandwidth ω of the default gain design (rad/s); unset: 80 (bpnn), 30 (pid)
//! # observer_bandwidth = 150.0  # disturbance observer bandwidth ω_o (rad/s); unset: 150
//! # friction_measured_weight = 0.0  # weight of the measured limb rate in the friction feed-forward (0–1); unset: 0
//! # friction_smoothing_m_s = 0.001  # its Coulomb smoothing velocity v_s (m/s); unset: 1 mm/s
//!
//! [reference]
//! source = "paper"          # "paper" (eq 44), "circle" or "cone" (SPEC §7, [reference.test]), "path" (a part program, [reference.path]) or "external" (pm/<prefix>/reference)
//! # file = "part.cl"        # source = "path": the program, CSV CL points or APT CLDATA (SPEC §8), relative to the working directory
//! entry = "lead-in"         # "lead-in": a jerk-limited lead-in from rest before t = 0 into a reference that moves at 0 (eq 44); "paper": straight in, the paper's force step
//! # Checks of every external sample (crate::steering); a refused one is
//! # reported on the status and the last accepted position is held.
//! max_velocity = [0.08, 2.1, 2.1]      # |Ẋ_d| per coordinate (m/s, rad/s, rad/s)
//! max_acceleration = [0.16, 4.2, 4.2]  # |Ẍ_d| per coordinate (m/s², rad/s², rad/s²)
//! stroke_margin_m = 0.01               # IK(X_d) must stay this far inside the stroke (m)
//! continuity_tolerance = [1e-4, 1e-3, 1e-3]  # allowed step beyond max_velocity·Δt (m, rad, rad)
//! # max_age_ms = 20                    # refuse a sample stamped longer ago than this (`stale`; default: no limit)
//!
//! [reference.test]          # the machine-tool tests (SPEC §7, pm_sim::machine_test); errors quote SI values
//! direction = "ccw"         # "ccw" or "cw" (the circle seen from +x, the cone from +z)
//! radius_m = 0.02           # the circle's radius
//! tilt_deg = 15.0           # the cone's tilt of the tool axis from z
//! height_m = 0.9            # the tip height: the circle's centre, the cone's tip plane
//! feed_m_min = 2.0          # the tip feed after the ramp
//! ramp_s = 0.5              # from rest to the feed (a quintic ramp of the tip speed)
//!
//! [reference.path]          # source = "path": `pm-sim path`'s planner options (pm_sim::path::PlanOptions); the plan's duration is the run's
//! tolerance_um = 5.0        # smoothing tolerance ε (µm)
//! tip_jerk = 50.0           # tip jerk limit (m/s³)
//! tip_acceleration = 3.0    # tip acceleration along the path (m/s²)
//! joint_speed = 0.5         # limb speed limit (m/s)
//! force_bound = 1800.0      # the planner's force bound per limb (N)
//! rapid_m_min = 12.0        # rapid feed (m/min)
//! # grid = 2000             # grid points (default: by the smoothing)
//! feed_acceleration = 1.0   # tip acceleration of a feed override change or hold at the top speed (m/s²)
//! feed_override = 100.0     # the feed override at the start (%, 0–150); a client changes it live
//!
//! [tool]
//! length_m = 0.2            # the tool whose tip the metrics and the recording's /tcp follow (SPEC §7)
//!
//! [remote]
//! start = "auto"            # "auto": run after the hand-shake; "on-request": wait in Ready for REQUEST_ENABLE
//! allow_enable = false      # may a client's REQUEST_ENABLE start the run (with start = "on-request")
//! allow_clear_fault = false # may a client's REQUEST_CLEAR_FAULT bring SafeStop/Fault back to Ready
//! # REQUEST_STOP (SafeStop) is always allowed.
//!
//! [watchdog]
//! feedback_timeout_periods = 250 # no feedback for this many periods → SafeStop
//! max_frame_age_periods = 250    # a frame older than this is rejected as stale
//! max_consecutive_rejected = 3   # this many rejected frames in a row → SafeStop
//! safe_command = "hold"          # "hold" (static forces, limited) or "zero-force"
//! hold_force_limit_n = 500.0
//! start_tolerance = 0.001        # |X − X_d(0)| allowed when going Running (m, rad)
//! stuck_force_periods = 0        # limb 4's force bit-identical this many periods while released → SafeStop (0: off)
//! following_error_m = 0.005      # max |d − d_d| per limb once running → Fault following-error (m; 0: off)
//! following_error_tool_m = 0.02  # max tool-tip error |t(X) − t(X_d)| at [tool] → Fault following-error (m; 0: off)
//! saturation_s = 0.05            # a limb at its force limit this long, the reference not demanding it → Fault saturation (s; 0: off)
//!
//! [recording]
//! enabled = true
//! path = "pm-daemon.mcap"
//! queue_capacity = 16384    # records buffered between the loop and the writer thread
//! every = 1                 # record every n-th cycle
//! encoding = "json"         # or "protobuf": a quarter smaller (docs/foxglove.md)
//!
//! [realtime]
//! lock_memory = false       # mlockall
//! # cpu = 1                 # pin the loop thread
//! # fifo_priority = 80      # SCHED_FIFO priority, 1–99
//! wait = "event"            # or "spin": busy-poll the feedback (a core of its own)
//! ```
//!
//! ## The controller's compensations
//! [`Config::scenario`] builds the controller as `pm-sim paper` does for
//! the same options, through [`pm_sim::setup::configure_controller`]: the
//! params file's model, the gain design's `bandwidth`, the
//! `observer_bandwidth`, then `compensate` with the drive model
//! (`drive_time_constant_s`, `drive_delay_periods`) and the params file's
//! `[[friction]]` table (`ParamsFile::known_friction`: the controller's own
//! friction, identified or nominal, never the emulator plant's). The
//! friction feed-forward runs only with such a table and `friction` in
//! `compensate`; `friction_measured_weight` and `friction_smoothing_m_s`
//! configure it and are refused without it. With `gains = "paper"` no
//! compensation runs, and `compensate` (other than `"none"`) and
//! `bandwidth` are refused. The start-up printout and the recording's
//! `daemon` metadata (`compensate`, `drive_time_constant_s`,
//! `drive_delay_periods`, `observer_bandwidth`) say which run.

use pm_core::control::ControlError;
use pm_core::control::drive::DriveModel;
use pm_core::control::friction::FrictionCompensation;
use pm_core::control::hybrid::{HybridMode, PoseSource};
use pm_core::control::observer::ObserverConfig;
use pm_core::tool::{DEFAULT_TOOL_LENGTH, Tool};
use pm_core::trajectory::{
    DEFAULT_CIRCLE_RADIUS, DEFAULT_FEED, DEFAULT_RAMP_TIME, DEFAULT_TEST_HEIGHT, Direction,
    Reference, paper_trajectory,
};
use pm_core::{Real, TaskVector, TrajectoryError};
use pm_sim::lead_in::LeadIn;
use pm_sim::machine_test::{MachineTest, TestKind, TestSettings};
use pm_sim::params_file::ParamsFile;
use pm_sim::recording::Encoding;
use pm_sim::scenario::{Compensations, ControllerKind, GainSet, Preset, Scenario, paper_scenario};
use pm_sim::setup::{ControllerOptions, SetupError, configure_controller};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Why the configuration is unusable. The message names the key.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read configuration {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML of this schema (unknown key, wrong type).
    #[error("configuration {}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The TOML parser's message, which names the key and line.
        message: String,
    },
    /// The file a key names is unusable (unreadable, malformed, or not a
    /// valid model).
    #[error("configuration key `{key}`: {source}")]
    File {
        /// The dotted key, e.g. `controller.params`.
        key: &'static str,
        /// Why the file is unusable (names its path and key).
        #[source]
        source: pm_sim::params_file::ParamsFileError,
    },
    /// A value is out of range.
    #[error("configuration key `{key}` = {value}: {why}")]
    Invalid {
        /// The dotted key, e.g. `run.rate_hz`.
        key: &'static str,
        /// The value as given.
        value: String,
        /// What it must be.
        why: &'static str,
    },
    /// A machine-tool test (`[reference] source = "circle"` or `"cone"`)
    /// the head cannot run: a setting out of range (its SI value quoted),
    /// or a point out of reach.
    #[error("configuration key `{key}`: {source}")]
    Trajectory {
        /// The dotted key, e.g. `reference.test.radius_m`.
        key: &'static str,
        /// pm-core's refusal.
        #[source]
        source: TrajectoryError,
    },
    /// A part program (`[reference] source = "path"`) the planner refuses:
    /// the message names the program's file, the line and the reason.
    #[error("configuration key `reference.file`: {0}")]
    Program(#[source] pm_sim::path::ReadError),
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Run {
    /// Trajectory length (s).
    pub duration_s: Real,
    /// Drive cycle rate (Hz).
    pub rate_hz: u32,
}

impl Default for Run {
    fn default() -> Self {
        Self {
            duration_s: 5.0,
            rate_hz: 1000,
        }
    }
}

/// `[services]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Services {
    /// Service name prefix: `pm/<prefix>/...`.
    pub prefix: String,
    /// iceoryx2 domain: the prefix of iceoryx2's own files, isolating
    /// everything (nodes, services, dead-node cleanup) from other domains;
    /// unset: iceoryx2's default.
    pub domain: Option<String>,
}

impl Default for Services {
    fn default() -> Self {
        Self {
            prefix: "default".into(),
            domain: None,
        }
    }
}

/// Where the drives come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum DriveSource {
    /// Start the drive emulator as a child process.
    Emulator,
    /// Wait for drives that publish on the services.
    External,
}

/// Emulator plant preset (pm-sim's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum PresetName {
    /// Ideal drives, no friction, exact sensors.
    Ideal,
    /// Drive lag, friction, sensor noise, one-sample delay.
    Realistic,
}

impl PresetName {
    /// The pm-sim preset.
    #[must_use]
    pub const fn preset(self) -> Preset {
        match self {
            Self::Ideal => Preset::Ideal,
            Self::Realistic => Preset::Realistic,
        }
    }

    /// `"ideal"` or `"realistic"`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        self.preset().name()
    }
}

/// `[drives]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Drives {
    /// Emulator or external drives.
    pub source: DriveSource,
    /// Emulator plant preset.
    pub preset: PresetName,
    /// Emulator sensor-noise seed.
    pub seed: u64,
    /// Longest wait for the drives' first frames and the hand-shake (s).
    pub handshake_timeout_s: Real,
    /// Time without a command after which the emulator brakes (s), in
    /// whole periods at its rate, at least one
    /// ([`crate::clock::whole_periods`]). Set in time, not periods, so
    /// that a stale command acts for the same time at every rate
    /// (docs/robustness.md, "Following-error limit, saturation watchdog,
    /// command timeout in time").
    pub command_timeout_s: Real,
    /// Run the emulator in lock-step (each tick waits for the command of
    /// the previous frame): simulation in the loop, not real time.
    pub lockstep: bool,
    /// Once Running, the longest wait for the drives to report every
    /// brake open (s): meanwhile the daemon enables them with its hold
    /// forces and its trajectory time stays at 0; it starts at the first
    /// released frame (docs/daemon.md, "Hand-shake"). Past it, SafeStop
    /// `drives-stopped`.
    pub release_timeout_s: Real,
    /// The emulator's enable and brake release time (s, whole periods;
    /// 0: at the next tick), `pm-daemon emulator --release-delay-s`.
    pub emulator_release_delay_s: Real,
}

impl Default for Drives {
    fn default() -> Self {
        Self {
            source: DriveSource::Emulator,
            preset: PresetName::Ideal,
            seed: 1,
            handshake_timeout_s: 10.0,
            command_timeout_s: 0.05,
            lockstep: false,
            release_timeout_s: 1.0,
            emulator_release_delay_s: 0.0,
        }
    }
}

/// Controller choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// BP-network PID in task space (the paper's proposal).
    Bpnn,
    /// Fixed-gain joint PID (the conventional baseline).
    Pid,
    /// The adaptive law (pm-core `control::adaptive`): the model and the
    /// friction adapted online, starting from `params`' model and table.
    Adaptive,
}

/// Gain set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Gains {
    /// pm-core's documented design.
    Default,
    /// The paper's numbers as printed.
    Paper,
}

/// Hybrid combination.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// `J_0ᵀ Γ = u_p` exactly.
    WrenchConsistent,
    /// The paper's selection matrices.
    PaperSelection,
}

/// Pose source of the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseSourceName {
    /// Forward kinematics from the lengths.
    ForwardKinematics,
    /// The vision pose (eq 2).
    Vision,
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Controller {
    /// Which controller.
    pub kind: Kind,
    /// Which gain set.
    pub gains: Gains,
    /// Hybrid combination.
    pub mode: Mode,
    /// Command saturation per limb (N).
    pub force_limit_n: Real,
    /// Where X comes from.
    pub pose_source: PoseSourceName,
    /// The controller's model from this params file
    /// ([`pm_sim::params_file`]); `None`: the paper's. The emulator's plant
    /// keeps the true model.
    pub params: Option<PathBuf>,
    /// Which compensations run ([`Compensations::parse`]: `"all"`,
    /// `"none"`, or a list of friction, lag, delay, observer); `None`: the
    /// drives' preset's default ([`Compensations::default_for`]).
    pub compensate: Option<String>,
    /// The controller's model of its drives: force-loop time constant
    /// `T_a` (s, ≥ 0); `None`: the preset's ([`Preset::drive_model`]).
    pub drive_time_constant_s: Option<Real>,
    /// The controller's model of its drives: whole periods between a
    /// measurement and its command's hold (0 ..=
    /// [`pm_core::control::drive::MAX_DELAY`]); `None`: the preset's.
    pub drive_delay_periods: Option<u32>,
    /// Closed-loop bandwidth ω of the default gain design (rad/s, > 0);
    /// `None`: the design's default.
    pub bandwidth: Option<Real>,
    /// Disturbance observer bandwidth `ω_o` (rad/s, > 0); `None`: pm-core's
    /// default.
    pub observer_bandwidth: Option<Real>,
    /// Weight `w` of the measured limb rate in the friction feed-forward
    /// (0 ..= 1); `None`: 0 (desired rates only).
    pub friction_measured_weight: Option<Real>,
    /// Coulomb smoothing velocity `v_s` of the friction feed-forward (m/s,
    /// ≥ 0); `None`: 1 mm/s.
    pub friction_smoothing_m_s: Option<Real>,
}

impl Default for Controller {
    fn default() -> Self {
        Self {
            kind: Kind::Bpnn,
            gains: Gains::Default,
            mode: Mode::WrenchConsistent,
            force_limit_n: pm_core::control::hybrid::DEFAULT_FORCE_LIMIT,
            pose_source: PoseSourceName::ForwardKinematics,
            params: None,
            compensate: None,
            drive_time_constant_s: None,
            drive_delay_periods: None,
            bandwidth: None,
            observer_bandwidth: None,
            friction_measured_weight: None,
            friction_smoothing_m_s: None,
        }
    }
}

impl Controller {
    /// pm-sim's controller kind.
    #[must_use]
    pub const fn controller_kind(&self) -> ControllerKind {
        match self.kind {
            Kind::Bpnn => ControllerKind::BpNetwork,
            Kind::Pid => ControllerKind::Pid,
            Kind::Adaptive => ControllerKind::Adaptive,
        }
    }

    /// pm-sim's gain set.
    #[must_use]
    pub const fn gain_set(&self) -> GainSet {
        match self.gains {
            Gains::Default => GainSet::Default,
            Gains::Paper => GainSet::Paper,
        }
    }

    /// pm-core's hybrid mode.
    #[must_use]
    pub const fn hybrid_mode(&self) -> HybridMode {
        match self.mode {
            Mode::WrenchConsistent => HybridMode::WrenchConsistent,
            Mode::PaperSelection => HybridMode::PaperSelection,
        }
    }
}

/// Reference source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferenceSource {
    /// The paper's trajectory (eq 44), timed by the feedback sequence.
    Paper,
    /// The head's circle of `[reference.test]` (SPEC §7), timed alike.
    Circle,
    /// The head's cone of `[reference.test]` (SPEC §7), timed alike.
    Cone,
    /// The freshest frame on `pm/<prefix>/reference` (hold the start pose
    /// until one arrives).
    External,
    /// A part program (`[reference] file`, CSV CL points or APT CLDATA,
    /// SPEC §8), planned with `[reference.path]` before the drives are
    /// enabled; its feed override and hold are the operator's
    /// (`pm_sim::path::feed`).
    Path,
}

/// `[reference]`: the source, and the limits every external sample is
/// checked against ([`crate::steering::check_reference`]).
///
/// The default limits are twice the paper trajectory's envelope (eq 44:
/// `|ż| ≤ 0.04 m/s`, `|α̇|, |β̇| ≤ π/3 rad/s`, `|z̈| ≤ 0.08 m/s²`,
/// `|α̈|, |β̈| ≤ 2π/3 rad/s²`), rounded up: the paper's own trajectory,
/// streamed, passes with a factor two of margin.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceConfig {
    /// Where the reference comes from.
    pub source: ReferenceSource,
    /// Largest `|Ẋ_d|` per coordinate (m/s, rad/s, rad/s).
    pub max_velocity: [Real; 3],
    /// Largest `|Ẍ_d|` per coordinate (m/s², rad/s², rad/s²).
    pub max_acceleration: [Real; 3],
    /// Every limb length of `IK(X_d)` must lie this far inside the stroke (m).
    pub stroke_margin_m: Real,
    /// Step of `X_d` from the last accepted sample allowed beyond
    /// `max_velocity · Δt` (m, rad, rad).
    pub continuity_tolerance: [Real; 3],
    /// The reference's time-to-live: a sample whose `timestamp_ns` is
    /// more than this before (or after) the cycle's clock is refused as
    /// `stale` (ms; `None`: no limit). The planner and the daemon share
    /// the host's `CLOCK_MONOTONIC`.
    pub max_age_ms: Option<Real>,
    /// `[reference.test]`: the settings of the circle and the cone.
    pub test: TestConfig,
    /// The part program of `source = "path"`, relative to the working
    /// directory.
    pub file: Option<PathBuf>,
    /// How the run enters a reference that moves at its start (eq 44):
    /// a jerk-limited lead-in from rest before t = 0, or as the paper does
    /// (`pm_sim::lead_in`).
    pub entry: EntryName,
    /// `[reference.path]`: `pm-sim path`'s planner options, and the feed
    /// override the program starts with.
    pub path: PathConfig,
}

/// `[reference] entry`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EntryName {
    /// A jerk-limited lead-in from rest before t = 0 (the default).
    LeadIn,
    /// At rest at `X_d(0)`, straight into the reference (the paper's force
    /// step).
    Paper,
}

impl EntryName {
    /// pm-sim's entry, with the lead-in's default limits.
    #[must_use]
    pub fn entry(self) -> pm_sim::lead_in::Entry {
        match self {
            Self::LeadIn => pm_sim::lead_in::Entry::default(),
            Self::Paper => pm_sim::lead_in::Entry::Paper,
        }
    }
}

/// `[reference.path]`: the planner's options as `pm-sim path` takes them
/// (`pm_sim::path::PlanOptions`: `tolerance_um`, `tip_jerk`,
/// `tip_acceleration`, `joint_speed`, `force_bound`, `rapid_m_min`, `grid`,
/// `feed_acceleration`), and `feed_override` (%, 0–150) at the start.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PathConfig {
    /// The planner's options.
    #[serde(flatten)]
    pub options: pm_sim::path::PlanOptions,
    /// The feed override at the start (%).
    pub feed_override: Real,
}

impl Default for PathConfig {
    fn default() -> Self {
        Self {
            options: pm_sim::path::PlanOptions::default(),
            feed_override: 100.0,
        }
    }
}

/// A planned part program (`[reference] source = "path"`): the plan, what
/// a feed override may do along it, and the override it starts with.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    /// The plan.
    pub plan: pm_sim::path::Plan,
    /// The feed override's limits along it.
    pub feed: pm_sim::path::feed::FeedPlan,
    /// The override at the start (1: 100 %).
    pub feed_override: Real,
}

/// A machine-tool test's sense of travel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DirectionName {
    /// Counter-clockwise (the circle seen from +x, the cone from +z).
    Ccw,
    /// Clockwise.
    Cw,
}

/// `[reference.test]`: the settings of `source = "circle"` and `"cone"`
/// (SPEC §7, [`pm_sim::machine_test::TestSettings`]), in the units a
/// machine-tool test states them; the defaults are the SPEC's.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TestConfig {
    /// Sense of travel.
    pub direction: DirectionName,
    /// The circle's radius (m).
    pub radius_m: Real,
    /// The cone's tilt of the tool axis from z (degrees).
    pub tilt_deg: Real,
    /// The tip height (m).
    pub height_m: Real,
    /// The tip feed after the ramp (m/min).
    pub feed_m_min: Real,
    /// The ramp from rest to the feed (s).
    pub ramp_s: Real,
}

impl Default for TestConfig {
    fn default() -> Self {
        Self {
            direction: DirectionName::Ccw,
            radius_m: DEFAULT_CIRCLE_RADIUS,
            tilt_deg: 15.0,
            height_m: DEFAULT_TEST_HEIGHT,
            feed_m_min: DEFAULT_FEED * 60.0,
            ramp_s: DEFAULT_RAMP_TIME,
        }
    }
}

impl TestConfig {
    /// The settings in SI units.
    #[must_use]
    pub fn settings(&self) -> TestSettings {
        TestSettings {
            direction: match self.direction {
                DirectionName::Ccw => Direction::Ccw,
                DirectionName::Cw => Direction::Cw,
            },
            radius: self.radius_m,
            tilt: self.tilt_deg.to_radians(),
            height: self.height_m,
            feed: self.feed_m_min / 60.0,
            ramp_time: self.ramp_s,
        }
    }
}

/// The key of `[reference.test]` that a [`TrajectoryError`] is about.
fn test_key(e: &TrajectoryError) -> &'static str {
    let name = match e {
        TrajectoryError::NotFinite { name } | TrajectoryError::OutOfRange { name, .. } => name,
        _ => "",
    };
    match name {
        "radius" => "reference.test.radius_m",
        "tilt" => "reference.test.tilt_deg",
        "height" => "reference.test.height_m",
        "feed" => "reference.test.feed_m_min",
        "ramp_time" => "reference.test.ramp_s",
        _ => "reference.test",
    }
}

/// Where the daemon's reference comes from, resolved from `[reference]`
/// ([`Config::trajectory`]).
#[derive(Debug, Clone, PartialEq)]
pub enum TrajectorySource {
    /// The paper's trajectory (eq 44), entered through this lead-in
    /// (`pm_sim::lead_in`; empty with `entry = "paper"`).
    Paper(LeadIn),
    /// A machine-tool test, validated for the controller's model.
    Test(MachineTest),
    /// `pm/<prefix>/reference`.
    External,
    /// A planned part program; its reference follows the feed override
    /// and hold, the daemon's state ([`crate::daemon`]).
    Path(std::sync::Arc<Program>),
}

impl TrajectorySource {
    /// The reference at trajectory time `t` (s); `None` for an external
    /// source, whose samples the daemon receives, and a part program,
    /// whose reference is the feed's.
    #[must_use]
    pub fn reference(&self, t: Real) -> Option<Reference> {
        match self {
            Self::Paper(lead_in) => Some(lead_in.reference(&paper_trajectory, t)),
            Self::Test(test) => Some(test.reference(t)),
            Self::External | Self::Path(_) => None,
        }
    }

    /// The pose the run starts from at rest: the test's first point, else
    /// the paper trajectory's (where an external planner starts too).
    #[must_use]
    pub fn start(&self) -> TaskVector {
        match self {
            Self::Test(test) => test.reference(0.0).position,
            Self::Path(p) => p.plan.motion.reference(&p.plan.path, 0.0).position,
            Self::Paper(lead_in) => lead_in.start(&paper_trajectory),
            Self::External => paper_trajectory(0.0).position,
        }
    }

    /// The lead-in's samples before t = 0 at the period `ts` (s): the
    /// first sample is at `−k ts`, as in pm-sim's runs.
    #[must_use]
    pub fn lead_in_samples(&self, ts: Real) -> u64 {
        match self {
            Self::Paper(lead_in) => (lead_in.duration() / ts).ceil() as u64,
            _ => 0,
        }
    }
}

/// `[tool]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ToolConfig {
    /// Tool length L (m, SPEC §7).
    pub length_m: Real,
}

impl Default for ToolConfig {
    fn default() -> Self {
        Self {
            length_m: DEFAULT_TOOL_LENGTH,
        }
    }
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self {
            source: ReferenceSource::Paper,
            max_velocity: [0.08, 2.1, 2.1],
            max_acceleration: [0.16, 4.2, 4.2],
            stroke_margin_m: 0.01,
            continuity_tolerance: [1e-4, 1e-3, 1e-3],
            max_age_ms: None,
            test: TestConfig::default(),
            file: None,
            entry: EntryName::LeadIn,
            path: PathConfig::default(),
        }
    }
}

/// `[remote] start`: when the run starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Start {
    /// Running as soon as the hand-shake is done (the default).
    Auto,
    /// Stay in Ready, sending disabled commands, until an accepted
    /// `REQUEST_ENABLE` (which needs `allow_enable`).
    OnRequest,
}

/// `[remote]`: what a steering client may ask of the daemon
/// (`pm/<prefix>/request`, [`crate::steering::decide_request`]).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Remote {
    /// When the run starts.
    pub start: Start,
    /// A client may enable the drives (`REQUEST_ENABLE`).
    pub allow_enable: bool,
    /// A client may clear a SafeStop or Fault (`REQUEST_CLEAR_FAULT`).
    pub allow_clear_fault: bool,
}

impl Default for Remote {
    fn default() -> Self {
        Self {
            start: Start::Auto,
            allow_enable: false,
            allow_clear_fault: false,
        }
    }
}

/// The safe command of SafeStop and Fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SafeCommand {
    /// The static forces holding the last estimated pose, limited to
    /// `hold_force_limit_n`, then brake.
    Hold,
    /// Zero force, then brake.
    ZeroForce,
}

/// `[watchdog]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Watchdog {
    /// No feedback for this many periods → SafeStop.
    pub feedback_timeout_periods: u32,
    /// A frame older than this many periods on arrival is rejected.
    pub max_frame_age_periods: u32,
    /// This many rejected frames in a row → SafeStop.
    pub max_consecutive_rejected: u32,
    /// The safe command.
    pub safe_command: SafeCommand,
    /// Force limit of the hold command (N).
    pub hold_force_limit_n: Real,
    /// Largest `|X − X_d(0)|` (m, rad) allowed when going Running.
    pub start_tolerance: Real,
    /// Periods with limb 4's force bit-identical, drives released,
    /// after which the load cell counts as stuck → SafeStop; 0: off. Off
    /// by default because the `ideal` emulator's exact sensor repeats
    /// itself at rest; on a real load cell (noise in the last bits) 20–50.
    pub stuck_force_periods: u32,
    /// Largest joint tracking error `max_i |d_i − d_d,i|` once Running
    /// (m); beyond it, Fault `following-error`; 0: off
    /// ([`crate::supervision`]).
    pub following_error_m: Real,
    /// Largest tool-tip error `|t(X) − t(X_d)|` at `[tool]` once Running
    /// (m); beyond it, Fault `following-error`; 0: off.
    pub following_error_tool_m: Real,
    /// Longest time a limb may sit at its force limit without the
    /// reference demanding it (s); beyond it, Fault `saturation`; 0: off.
    pub saturation_s: Real,
}

impl Default for Watchdog {
    fn default() -> Self {
        Self {
            feedback_timeout_periods: 250,
            max_frame_age_periods: 250,
            max_consecutive_rejected: 3,
            safe_command: SafeCommand::Hold,
            hold_force_limit_n: 500.0,
            start_tolerance: 1e-3,
            stuck_force_periods: 0,
            following_error_m: 5e-3,
            following_error_tool_m: 0.02,
            saturation_s: 0.05,
        }
    }
}

/// `[recording]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordingConfig {
    /// Record at all.
    pub enabled: bool,
    /// The MCAP file.
    pub path: PathBuf,
    /// Records buffered between the loop and the writer thread.
    pub queue_capacity: usize,
    /// Record every n-th cycle.
    pub every: u32,
    /// Message and schema encoding: `"json"` or `"protobuf"`.
    pub encoding: Encoding,
}

impl Default for RecordingConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            path: "pm-daemon.mcap".into(),
            queue_capacity: 16384,
            every: 1,
            encoding: Encoding::Json,
        }
    }
}

/// `[realtime]`.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Realtime {
    /// `mlockall`.
    pub lock_memory: bool,
    /// Pin the loop thread to this CPU.
    pub cpu: Option<usize>,
    /// `SCHED_FIFO` priority of the loop thread (1–99).
    pub fifo_priority: Option<i32>,
    /// How the loop waits for the drives' feedback.
    pub wait: Wait,
}

/// How the loop waits for the drives' feedback frame (`[realtime] wait`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Wait {
    /// Sleep on the feedback service's event (the listener's socket)
    /// until the frame or the deadline: no CPU spent waiting, the kernel's
    /// wake-up latency on every cycle.
    #[default]
    Event,
    /// Busy-poll the feedback subscriber until the frame or the deadline:
    /// no wake-up latency, a whole CPU spent. For a core of its own
    /// (`cpu`, isolated from the scheduler with `isolcpus`/`nohz_full`);
    /// on a shared core it starves everything else of that core.
    Spin,
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// `[run]`.
    pub run: Run,
    /// `[services]`.
    pub services: Services,
    /// `[drives]`.
    pub drives: Drives,
    /// `[controller]`.
    pub controller: Controller,
    /// `[reference]`.
    pub reference: ReferenceConfig,
    /// `[remote]`.
    pub remote: Remote,
    /// `[watchdog]`.
    pub watchdog: Watchdog,
    /// `[recording]`.
    pub recording: RecordingConfig,
    /// `[realtime]`.
    pub realtime: Realtime,
    /// `[tool]`.
    pub tool: ToolConfig,
}

/// Largest drive cycle rate (Hz).
pub const MAX_RATE_HZ: u32 = 20_000;

/// Longest run (s): 30 days. Longer ones would overflow the derived
/// deadlines (issue 12's fuzzing found `1e300` panicking at start-up).
pub const MAX_DURATION_S: Real = 30.0 * 86_400.0;

/// Longest hand-shake wait (s).
pub const MAX_HANDSHAKE_S: Real = 3600.0;

/// Largest recording queue (records, about 1 kB each): the queue is
/// allocated whole at start-up.
pub const MAX_QUEUE_CAPACITY: usize = 1 << 20;

/// Whether `prefix` makes valid service names: 1–64 characters of
/// `[A-Za-z0-9_-]`.
#[must_use]
pub fn valid_prefix(prefix: &str) -> bool {
    (1..=64).contains(&prefix.len())
        && prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

impl Config {
    /// Parses TOML text (`path` only names it in errors). Not validated.
    ///
    /// # Errors
    /// [`ConfigError::Parse`].
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// Reads and parses a TOML file. Not validated.
    ///
    /// # Errors
    /// [`ConfigError::Read`] or [`ConfigError::Parse`].
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    /// The controller's model: `controller.params` read through
    /// [`pm_sim::params_file::ParamsFile`], or the paper's.
    ///
    /// # Errors
    /// [`ConfigError::File`] naming `controller.params`.
    pub fn controller_params(&self) -> Result<pm_core::Params, ConfigError> {
        Ok(self
            .controller_file()?
            .map_or(pm_core::Params::paper(), |f| f.params))
    }

    /// `controller.params` read, if set.
    fn controller_file(&self) -> Result<Option<ParamsFile>, ConfigError> {
        self.controller
            .params
            .as_ref()
            .map(|p| {
                ParamsFile::read(p).map_err(|source| ConfigError::File {
                    key: "controller.params",
                    source,
                })
            })
            .transpose()
    }

    /// The tool of `[tool]`.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming `tool.length_m`.
    pub fn tool(&self) -> Result<Tool, ConfigError> {
        Tool::new(self.tool.length_m).map_err(|_| ConfigError::Invalid {
            key: "tool.length_m",
            value: self.tool.length_m.to_string(),
            why: "must be finite and positive (m)",
        })
    }

    /// The reference source of `[reference]`: a test is built for the
    /// tool of `[tool]` and checked against the controller's model.
    ///
    /// # Errors
    /// [`ConfigError::Trajectory`] naming the `[reference.test]` key, and
    /// those of [`Self::tool`] and [`Self::controller_params`].
    pub fn trajectory(&self) -> Result<TrajectorySource, ConfigError> {
        let kind = match self.reference.source {
            ReferenceSource::Paper => {
                let lead_in = match self.reference.entry.entry() {
                    pm_sim::lead_in::Entry::LeadIn(limits) => {
                        LeadIn::for_reference(&paper_trajectory, &self.tool()?, &limits).map_err(
                            |_| ConfigError::Invalid {
                                key: "reference.entry",
                                value: "\"lead-in\"".into(),
                                why: "gives no lead-in for the tool of [tool]",
                            },
                        )?
                    }
                    pm_sim::lead_in::Entry::Paper => LeadIn::none(),
                };
                return Ok(TrajectorySource::Paper(lead_in));
            }
            ReferenceSource::External => return Ok(TrajectorySource::External),
            ReferenceSource::Path => return self.program().map(TrajectorySource::Path),
            ReferenceSource::Circle => TestKind::Circle,
            ReferenceSource::Cone => TestKind::Cone,
        };
        MachineTest::new(
            kind,
            &self.reference.test.settings(),
            self.tool()?,
            &self.controller_params()?,
        )
        .map(TrajectorySource::Test)
        .map_err(|source| ConfigError::Trajectory {
            key: test_key(&source),
            source,
        })
    }

    /// Reads and plans the part program of `[reference] file` with
    /// `[reference.path]` for the controller's params file (its model and
    /// friction) at the daemon's period, then what a feed override may do
    /// along it (`pm_sim::path::feed::FeedPlan`).
    ///
    /// # Errors
    /// [`ConfigError::Program`] naming the program's file, line and
    /// reason; [`ConfigError::Invalid`] for `reference.file` unset or
    /// `reference.path.feed_override` out of range; [`ConfigError::File`]
    /// naming `controller.params`.
    pub fn program(&self) -> Result<std::sync::Arc<Program>, ConfigError> {
        let r = &self.reference;
        let Some(file) = &r.file else {
            return Err(ConfigError::Invalid {
                key: "reference.file",
                value: "(unset)".into(),
                why: "must name the part program with source = \"path\"",
            });
        };
        let fraction = r.path.feed_override / 100.0;
        if !(0.0..=pm_sim::path::feed::MAX_OVERRIDE).contains(&fraction) {
            return Err(ConfigError::Invalid {
                key: "reference.path.feed_override",
                value: r.path.feed_override.to_string(),
                why: "must be 0–150 (%)",
            });
        }
        let params_file = self.controller_file()?;
        let ts = 1.0 / Real::from(self.run.rate_hz.max(1));
        let (params, settings, feed) = r.path.options.settings(params_file.as_ref(), ts);
        let program = pm_sim::path::read_program(file).map_err(ConfigError::Program)?;
        let plan = pm_sim::path::plan_program(&program, &params, &settings)
            .map_err(ConfigError::Program)?;
        let feed = pm_sim::path::feed::FeedPlan::new(&plan, &params, &feed)
            .map_err(ConfigError::Program)?;
        Ok(std::sync::Arc::new(Program {
            plan,
            feed,
            feed_override: fraction,
        }))
    }

    /// The drive cycle period (ns).
    #[must_use]
    pub fn period_ns(&self) -> u64 {
        crate::clock::NANOS_PER_SEC / u64::from(self.run.rate_hz.max(1))
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the first bad key, or
    /// [`ConfigError::File`] if `controller.params` is unusable.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn bad(key: &'static str, value: impl ToString, why: &'static str) -> ConfigError {
            ConfigError::Invalid {
                key,
                value: value.to_string(),
                why,
            }
        }
        let positive = |v: Real| v.is_finite() && v > 0.0;
        if !positive(self.run.duration_s) {
            return Err(bad(
                "run.duration_s",
                self.run.duration_s,
                "must be finite and positive (s)",
            ));
        }
        if self.run.duration_s > MAX_DURATION_S {
            return Err(bad(
                "run.duration_s",
                self.run.duration_s,
                "must be at most 30 days (2592000 s)",
            ));
        }
        if !(1..=MAX_RATE_HZ).contains(&self.run.rate_hz) {
            return Err(bad("run.rate_hz", self.run.rate_hz, "must be 1–20000 (Hz)"));
        }
        if !valid_prefix(&self.services.prefix) {
            return Err(bad(
                "services.prefix",
                format!("{:?}", self.services.prefix),
                "must be 1–64 characters of A-Z a-z 0-9 _ -",
            ));
        }
        if let Some(d) = &self.services.domain
            && !(valid_prefix(d) && d.len() <= 32)
        {
            return Err(bad(
                "services.domain",
                format!("{d:?}"),
                "must be 1–32 characters of A-Z a-z 0-9 _ -",
            ));
        }
        if !positive(self.drives.handshake_timeout_s) {
            return Err(bad(
                "drives.handshake_timeout_s",
                self.drives.handshake_timeout_s,
                "must be finite and positive (s)",
            ));
        }
        if self.drives.handshake_timeout_s > MAX_HANDSHAKE_S {
            return Err(bad(
                "drives.handshake_timeout_s",
                self.drives.handshake_timeout_s,
                "must be at most 3600 s",
            ));
        }
        if !positive(self.drives.command_timeout_s)
            || self.drives.command_timeout_s > MAX_HANDSHAKE_S
        {
            return Err(bad(
                "drives.command_timeout_s",
                self.drives.command_timeout_s,
                "must be finite, positive and at most 3600 s",
            ));
        }
        if !positive(self.drives.release_timeout_s)
            || self.drives.release_timeout_s > MAX_HANDSHAKE_S
        {
            return Err(bad(
                "drives.release_timeout_s",
                self.drives.release_timeout_s,
                "must be finite, positive and at most 3600 s",
            ));
        }
        if !(self.drives.emulator_release_delay_s.is_finite()
            && (0.0..=MAX_HANDSHAKE_S).contains(&self.drives.emulator_release_delay_s))
        {
            return Err(bad(
                "drives.emulator_release_delay_s",
                self.drives.emulator_release_delay_s,
                "must be finite, in 0–3600 s",
            ));
        }
        if !positive(self.controller.force_limit_n) {
            return Err(bad(
                "controller.force_limit_n",
                self.controller.force_limit_n,
                "must be finite and positive (N)",
            ));
        }
        self.validate_reference()?;
        let w = &self.watchdog;
        if w.feedback_timeout_periods == 0 {
            return Err(bad(
                "watchdog.feedback_timeout_periods",
                0,
                "must be at least 1",
            ));
        }
        if w.max_frame_age_periods == 0 {
            return Err(bad(
                "watchdog.max_frame_age_periods",
                0,
                "must be at least 1",
            ));
        }
        if w.max_consecutive_rejected == 0 {
            return Err(bad(
                "watchdog.max_consecutive_rejected",
                0,
                "must be at least 1",
            ));
        }
        if !(w.hold_force_limit_n.is_finite() && w.hold_force_limit_n >= 0.0) {
            return Err(bad(
                "watchdog.hold_force_limit_n",
                w.hold_force_limit_n,
                "must be finite and non-negative (N)",
            ));
        }
        for (key, value) in [
            ("watchdog.following_error_m", w.following_error_m),
            ("watchdog.following_error_tool_m", w.following_error_tool_m),
            ("watchdog.saturation_s", w.saturation_s),
        ] {
            if !(value.is_finite() && (0.0..=MAX_HANDSHAKE_S).contains(&value)) {
                return Err(bad(
                    key,
                    value,
                    "must be finite, 0 (off) or positive, at most 3600",
                ));
            }
        }
        if !positive(w.start_tolerance) {
            return Err(bad(
                "watchdog.start_tolerance",
                w.start_tolerance,
                "must be finite and positive (m, rad)",
            ));
        }
        let r = &self.recording;
        if r.queue_capacity == 0 {
            return Err(bad("recording.queue_capacity", 0, "must be at least 1"));
        }
        if r.queue_capacity > MAX_QUEUE_CAPACITY {
            return Err(bad(
                "recording.queue_capacity",
                r.queue_capacity,
                "must be at most 1048576 records",
            ));
        }
        if r.every == 0 {
            return Err(bad("recording.every", 0, "must be at least 1"));
        }
        if r.enabled && r.path.as_os_str().is_empty() {
            return Err(bad("recording.path", "\"\"", "must name a file"));
        }
        if let Some(p) = self.realtime.fifo_priority
            && !(1..=99).contains(&p)
        {
            return Err(bad("realtime.fifo_priority", p, "must be 1–99"));
        }
        let scenario = self.scenario()?;
        // Whatever the keys combine to, the controller's own validation.
        pm_core::control::hybrid::HybridController::new(scenario.controller).map_err(|e| {
            ConfigError::Invalid {
                key: "controller",
                value: e.to_string(),
                why: "is refused by the controller's validation",
            }
        })?;
        // A part program is planned once, by `trajectory()` when the
        // daemon starts (a refusal exits as a configuration error).
        if self.reference.source != ReferenceSource::Path {
            self.trajectory()?;
        } else if self.reference.file.is_none() {
            return Err(bad(
                "reference.file",
                "(unset)",
                "must name the part program with source = \"path\"",
            ));
        }
        Ok(())
    }
}

impl Config {
    fn validate_reference(&self) -> Result<(), ConfigError> {
        let r = &self.reference;
        let positive = |v: &[Real; 3]| v.iter().all(|x| x.is_finite() && *x > 0.0);
        let invalid = |key, value: &dyn core::fmt::Debug, why| ConfigError::Invalid {
            key,
            value: format!("{value:?}"),
            why,
        };
        if !positive(&r.max_velocity) {
            return Err(invalid(
                "reference.max_velocity",
                &r.max_velocity,
                "must be three finite positive values",
            ));
        }
        if !positive(&r.max_acceleration) {
            return Err(invalid(
                "reference.max_acceleration",
                &r.max_acceleration,
                "must be three finite positive values",
            ));
        }
        if !r
            .continuity_tolerance
            .iter()
            .all(|x| x.is_finite() && *x >= 0.0)
        {
            return Err(invalid(
                "reference.continuity_tolerance",
                &r.continuity_tolerance,
                "must be three finite non-negative values",
            ));
        }
        if !(r.stroke_margin_m.is_finite() && (0.0..0.1).contains(&r.stroke_margin_m)) {
            return Err(invalid(
                "reference.stroke_margin_m",
                &r.stroke_margin_m,
                "must be finite, at least 0 and below 0.1 m",
            ));
        }
        if let Some(age) = r.max_age_ms
            && !(age.is_finite() && age > 0.0)
        {
            return Err(invalid(
                "reference.max_age_ms",
                &age,
                "must be finite and positive",
            ));
        }
        Ok(())
    }
}

impl Config {
    /// The scenario the daemon runs (module docs, *The controller's
    /// compensations*): pm-sim's paper scenario for `[controller] kind`,
    /// `mode`, `gains` and `[drives] preset` (whose plant the emulator
    /// runs, with `[drives] seed`), the controller configured through
    /// [`configure_controller`] with the `[controller]` keys, at sample
    /// time `1 / [run] rate_hz`, with `force_limit_n` and `pose_source`,
    /// for `[run] duration_s`.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the first bad `[controller]` key of
    /// the compensations, or [`ConfigError::File`] if `controller.params`
    /// is unusable.
    pub fn scenario(&self) -> Result<Scenario, ConfigError> {
        let c = &self.controller;
        let preset = self.drives.preset.preset();
        let invalid = |key, value: String, why| ConfigError::Invalid { key, value, why };
        let compensate = c
            .compensate
            .as_deref()
            .map(|text| {
                Compensations::parse(text).map_err(|_| {
                    invalid(
                        "controller.compensate",
                        format!("{text:?}"),
                        "must be \"all\", \"none\", or a list of friction, lag, delay, observer, each once",
                    )
                })
            })
            .transpose()?;
        let nominal = preset.drive_model();
        let drive = DriveModel {
            time_constant: c.drive_time_constant_s.unwrap_or(nominal.time_constant),
            delay: c.drive_delay_periods.unwrap_or(nominal.delay),
        };
        // The values are checked by pm-core's own validation, one key at a time.
        let ideal = DriveModel::IDEAL;
        if let Some(t) = c.drive_time_constant_s
            && (DriveModel {
                time_constant: t,
                ..ideal
            })
            .validate()
            .is_err()
        {
            return Err(invalid(
                "controller.drive_time_constant_s",
                t.to_string(),
                "must be finite and non-negative (s)",
            ));
        }
        if let Some(n) = c.drive_delay_periods
            && (DriveModel { delay: n, ..ideal }).validate().is_err()
        {
            return Err(invalid(
                "controller.drive_delay_periods",
                n.to_string(),
                "must be 0–4 (periods)",
            ));
        }
        if let Some(w) = c.observer_bandwidth
            && ObserverConfig::new(w).validate().is_err()
        {
            return Err(invalid(
                "controller.observer_bandwidth",
                w.to_string(),
                "must be finite and positive (rad/s)",
            ));
        }
        let file = self.controller_file()?;
        let gains = c.gain_set();
        let mut scenario = paper_scenario(
            c.controller_kind(),
            c.hybrid_mode(),
            preset,
            gains,
            pm_core::Params::paper(),
            self.drives.seed,
        )
        .map_err(|_| {
            invalid(
                "controller.gains",
                format!("{:?}", c.gains),
                "has no gain design for the paper's parameters",
            )
        })?;
        let options = ControllerOptions {
            params: file.as_ref(),
            bandwidth: c.bandwidth,
            observer_bandwidth: c.observer_bandwidth,
            compensate,
            drive: Some(drive),
        };
        // The sample time first: the default design depends on it.
        scenario.controller.sample_time = 1.0 / Real::from(self.run.rate_hz.max(1));
        let mut controller =
            configure_controller(scenario.controller, preset, gains, &options).map_err(|e| match e {
                SetupError::CompensateWithPaperGains => invalid(
                    "controller.compensate",
                    format!("{:?}", c.compensate.as_deref().unwrap_or_default()),
                    "must be \"none\" with gains = \"paper\" (the paper's gains run without compensation)",
                ),
                SetupError::BandwidthWithPaperGains => invalid(
                    "controller.bandwidth",
                    c.bandwidth.unwrap_or(Real::NAN).to_string(),
                    "is a knob of the default gain design, not of gains = \"paper\"",
                ),
                SetupError::Bandwidth(_, ControlError::InvalidConfig { name: "params" }) => {
                    invalid(
                        "controller.params",
                        format!("{:?}", c.params.as_deref().unwrap_or(Path::new(""))),
                        "gives no gain design at the design pose (for controller.bandwidth)",
                    )
                }
                _ => invalid(
                    "controller.bandwidth",
                    c.bandwidth.unwrap_or(Real::NAN).to_string(),
                    "must be finite and positive (rad/s)",
                ),
            })?;
        self.configure_friction(&mut controller.friction)?;
        controller.force_limit = pm_core::JointVector::repeat(c.force_limit_n);
        controller.pose_source = match c.pose_source {
            PoseSourceName::ForwardKinematics => PoseSource::ForwardKinematics,
            PoseSourceName::Vision => PoseSource::Vision,
        };
        scenario.controller = controller;
        scenario.duration = self.run.duration_s;
        scenario.tool = self.tool()?;
        scenario.entry = self.reference.entry.entry();
        Ok(scenario)
    }

    /// `friction_measured_weight` and `friction_smoothing_m_s` into the
    /// friction feed-forward `friction` (the params file's table), each
    /// checked by pm-core's validation.
    fn configure_friction(
        &self,
        friction: &mut Option<FrictionCompensation>,
    ) -> Result<(), ConfigError> {
        type Set = fn(&mut FrictionCompensation, Real);
        let c = &self.controller;
        if let Some(f) = friction
            && f.validate().is_err()
        {
            return Err(ConfigError::Invalid {
                key: "controller.params",
                value: format!("{:?}", c.params.as_deref().unwrap_or(Path::new(""))),
                why: "its [[friction]] table must be finite, with viscous and coulomb ≥ 0",
            });
        }
        let settings: [(&'static str, Option<Real>, Set, &'static str); 2] = [
            (
                "controller.friction_measured_weight",
                c.friction_measured_weight,
                |f, w| f.measured_weight = w,
                "must be 0–1",
            ),
            (
                "controller.friction_smoothing_m_s",
                c.friction_smoothing_m_s,
                |f, v| f.smoothing_velocity = v,
                "must be finite and non-negative (m/s)",
            ),
        ];
        for (key, value, set, why) in settings {
            let Some(value) = value else { continue };
            let invalid = |why| ConfigError::Invalid {
                key,
                value: value.to_string(),
                why,
            };
            let Some(f) = friction.as_mut() else {
                return Err(invalid(
                    "configures the friction feed-forward, which runs only with a [[friction]] \
                     table in controller.params and `friction` in controller.compensate",
                ));
            };
            set(f, value);
            if f.validate().is_err() {
                return Err(invalid(why));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_limits_are_checked() {
        let c = Config::from_toml(
            "[reference]\nmax_velocity = [0.1, -1.0, 1.0]\n",
            Path::new("x.toml"),
        )
        .unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("`reference.max_velocity`"), "{e}");
        let c = Config::from_toml(
            "[remote]\nstart = \"on-request\"\nallow_enable = true\n",
            Path::new("x.toml"),
        )
        .unwrap();
        c.validate().unwrap();
        assert_eq!(c.remote.start, Start::OnRequest);
        assert!(Config::from_toml("[remote]\nstart = \"later\"\n", Path::new("x.toml")).is_err());
    }

    /// The compensation keys: defaults of the preset, the params file's
    /// friction table, each value checked with an error naming its key.
    #[test]
    fn the_reference_time_to_live_is_positive() {
        let check = |age: &str| {
            Config::from_toml(
                &format!("[reference]\nmax_age_ms = {age}\n"),
                Path::new("x.toml"),
            )
            .unwrap()
            .validate()
        };
        assert!(check("20.0").is_ok());
        for bad in ["0.0", "-5.0", "nan"] {
            let err = check(bad).unwrap_err().to_string();
            assert!(err.contains("reference.max_age_ms"), "{bad}: {err}");
        }
    }

    #[test]
    fn the_wait_is_the_event_or_a_spin() {
        let parse = |toml: &str| Config::from_toml(toml, Path::new("x.toml"));
        assert_eq!(parse("").unwrap().realtime.wait, Wait::Event);
        let spin = parse("[realtime]\nwait = \"spin\"\n").unwrap();
        assert_eq!(spin.realtime.wait, Wait::Spin);
        let err = parse("[realtime]\nwait = \"sleep\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("sleep") && err.contains("spin"), "{err}");
    }

    #[test]
    fn the_adaptive_kind_starts_from_the_params_file() {
        use pm_core::control::hybrid::PositionLaw;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.toml");
        let mut file = ParamsFile::of(pm_core::Params::paper());
        file.friction[1].viscous = 33.0;
        file.write(&path).unwrap();
        let text = format!("[controller]\nkind = \"adaptive\"\nparams = {path:?}\n");
        let c = Config::from_toml(&text, Path::new("x.toml")).unwrap();
        c.validate().unwrap();
        let scenario = c.scenario().unwrap();
        let PositionLaw::Adaptive(law) = scenario.controller.position else {
            panic!("{:?}", scenario.controller.position)
        };
        // θ's viscous friction of limb 2 (pm_core::regressor's layout).
        let viscous = pm_core::regressor::STRUCTURED_FRICTION_OFFSET + 3;
        assert_eq!(law.initial[viscous], 33.0);
        assert_eq!(scenario.labels.controller, "adaptive");
    }

    #[test]
    fn compensation_keys_configure_the_controller() {
        use pm_sim::setup::compensations_in;
        let parse = |toml: &str| Config::from_toml(toml, Path::new("x.toml")).unwrap();
        let error = |toml: &str| parse(toml).validate().unwrap_err().to_string();
        let realistic = "[drives]\npreset = \"realistic\"\n";
        let c = parse(realistic).scenario().unwrap().controller;
        assert_eq!(compensations_in(&c).name(), "lag,delay,observer");
        assert_eq!(c.drive, Preset::Realistic.drive_model());
        let ideal = parse("").scenario().unwrap().controller;
        assert_eq!(compensations_in(&ideal), Compensations::NONE);

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.toml");
        let mut file = ParamsFile::of(pm_core::Params::paper());
        file.friction[2].coulomb = 12.0;
        file.write(&path).unwrap();
        let with_file = format!(
            "{realistic}[controller]\nparams = {path:?}\nfriction_measured_weight = 0.25\n\
             friction_smoothing_m_s = 0.002\ndrive_delay_periods = 2\nobserver_bandwidth = 90.0\n"
        );
        let c = parse(&with_file).scenario().unwrap().controller;
        assert_eq!(compensations_in(&c), Compensations::ALL);
        let f = c.friction.unwrap();
        assert_eq!(
            (f.limbs, f.measured_weight, f.smoothing_velocity),
            (file.friction, 0.25, 2e-3)
        );
        assert_eq!((c.drive.delay, c.drive.time_constant), (2, 2e-3));
        assert_eq!(c.observer.unwrap().bandwidth, 90.0);
        assert_eq!(c.sample_time, 1e-3);

        for (toml, key) in [
            (
                "[controller]\ncompensate = \"friction,fast\"\n",
                "controller.compensate",
            ),
            (
                "[controller]\ngains = \"paper\"\ncompensate = \"lag\"\n",
                "controller.compensate",
            ),
            (
                "[controller]\ngains = \"paper\"\nbandwidth = 50.0\n",
                "controller.bandwidth",
            ),
            ("[controller]\nbandwidth = -5.0\n", "controller.bandwidth"),
            (
                "[controller]\nobserver_bandwidth = 0.0\n",
                "controller.observer_bandwidth",
            ),
            (
                "[controller]\ndrive_time_constant_s = -1e-3\n",
                "controller.drive_time_constant_s",
            ),
            (
                "[controller]\ndrive_delay_periods = 5\n",
                "controller.drive_delay_periods",
            ),
            // No friction table: the weight has nothing to configure.
            (
                "[controller]\nfriction_measured_weight = 0.5\n",
                "controller.friction_measured_weight",
            ),
        ] {
            let e = error(toml);
            assert!(e.contains(&format!("`{key}`")), "{toml}: {e}");
        }
        let e = error(&with_file.replace("0.25", "1.5"));
        assert!(
            e.contains("`controller.friction_measured_weight`") && e.contains("0–1"),
            "{e}"
        );
        let e = error(&with_file.replace("0.002", "-0.002"));
        assert!(e.contains("`controller.friction_smoothing_m_s`"), "{e}");
        // `none` with the paper's gains is what they run anyway.
        parse("[controller]\ngains = \"paper\"\ncompensate = \"none\"\n")
            .validate()
            .unwrap();
    }

    #[test]
    fn machine_tests_are_built_and_their_keys_named() {
        let parse = |text: &str| Config::from_toml(text, Path::new("x.toml")).unwrap();
        let c = parse("[reference]\nsource = \"cone\"\n[reference.test]\ndirection = \"cw\"\n");
        let Ok(TrajectorySource::Test(test)) = c.trajectory() else {
            panic!("a cone");
        };
        assert_eq!(test.kind(), TestKind::Cone);
        assert_eq!(test.path().direction(), Direction::Cw);
        let start = c.trajectory().unwrap().start();
        assert!(
            (start
                - TaskVector::new(
                    0.9 - 0.2 * 15f64.to_radians().cos(),
                    0.0,
                    15f64.to_radians()
                ))
            .amax()
                < 1e-15
        );
        // The paper trajectory moves at 0: a lead-in by default, none with
        // the paper's entry.
        let TrajectorySource::Paper(lead_in) = parse("").trajectory().unwrap() else {
            panic!("the paper trajectory by default");
        };
        assert!(lead_in.duration() > 0.1, "{}", lead_in.duration());
        let TrajectorySource::Paper(none) = parse("[reference]\nentry = \"paper\"\n")
            .trajectory()
            .unwrap()
        else {
            panic!("the paper trajectory");
        };
        assert!(none.is_empty());
        assert_eq!(
            parse("").trajectory().unwrap().start(),
            lead_in.start(&paper_trajectory)
        );
        for (text, key) in [
            (
                "[reference]\nsource = \"circle\"\n[reference.test]\nradius_m = -1.0\n",
                "`reference.test.radius_m`",
            ),
            (
                "[reference]\nsource = \"cone\"\n[reference.test]\ntilt_deg = 60.0\n",
                "`reference.test`",
            ),
            (
                "[reference]\nsource = \"cone\"\n[reference.test]\nfeed_m_min = 0.0\n",
                "`reference.test.feed_m_min`",
            ),
            ("[tool]\nlength_m = 0.0\n", "`tool.length_m`"),
        ] {
            let e = parse(text).validate().unwrap_err().to_string();
            assert!(e.contains(key), "{text}: {e}");
        }
        // A setting of the other test is not checked.
        parse("[reference]\nsource = \"circle\"\n[reference.test]\ntilt_deg = 95.0\n")
            .validate()
            .unwrap();
        assert!(
            Config::from_toml("[reference.test]\nradius = 1.0\n", Path::new("x.toml")).is_err()
        );
    }

    #[test]
    fn empty_file_is_the_default_and_valid() {
        let c = Config::from_toml("", Path::new("x.toml")).unwrap();
        assert_eq!(c, Config::default());
        c.validate().unwrap();
    }

    #[test]
    fn unknown_keys_are_named() {
        let e = Config::from_toml("[run]\nrate = 5\n", Path::new("x.toml")).unwrap_err();
        assert!(e.to_string().contains("rate"), "{e}");
    }

    #[test]
    fn out_of_range_values_name_the_key() {
        let c = Config::from_toml("[run]\nrate_hz = 0\n", Path::new("x.toml")).unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("`run.rate_hz`"), "{e}");
        let c = Config::from_toml("[services]\nprefix = \"a/b\"\n", Path::new("x.toml")).unwrap();
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("services.prefix")
        );
    }
}
