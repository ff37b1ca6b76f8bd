//! The drive emulator: the four drives played by the pm-sim plant, in real
//! time, over the same services as real drives.
//!
//! ## The cycle (the emulator owns the clock)
//! At each absolute deadline `start + k · T_s` (`clock_nanosleep`,
//! [`crate::clock::sleep_until`]):
//! 1. drain the command subscriber; keep the newest valid command (bad
//!    version, non-finite force, undefined mode or an old sequence:
//!    rejected and counted);
//! 2. brake logic (below);
//! 3. if released, integrate the plant over `[t_{k−1}, t_k)` with the newest
//!    command held (with the `realistic` preset's one-sample computation
//!    delay, with the one before), and count the tick as *missed* if that
//!    command was not computed from frame `k − 1`;
//! 4. read the sensors and publish frame `k` ([`DriveFeedback`], then
//!    [`PoseFeedback`]), then notify the daemon's listener.
//!
//! A daemon that answers every frame within the period therefore drives the
//! plant exactly as `pm_sim::scenario::run` does: the command computed from
//! the measurement at `t_k` acts over `[t_k, t_{k+1})`. In
//! [`EmulatorConfig::lockstep`] mode the drives' clock waits for each
//! command, so that holds whatever the scheduling (a test mode: real
//! drives never wait).
//!
//! ## Brake
//! The drives start braked, holding the platform at rest at
//! [`EmulatorConfig::start`]: `X_d(0)` of the daemon's reference (the
//! simulator's start; the paper trajectory's unless told otherwise). They
//! release on the first command that enables all four limbs in force
//! mode, after [`EmulatorConfig::release_delay_s`] (a real drive's enable
//! and brake release, in whole ticks; 0 by default) during which they
//! still report [`STATUS_BRAKED`]. The brake opens at a tick and torque
//! acts from the next one: the first released frame reads the platform
//! still at rest where it was, so the daemon, which starts its
//! trajectory time at that frame (docs/daemon.md, "Hand-shake"), steps
//! first on the simulator's first measurement. They brake again when
//! a command clears the enable (the daemon's safe stop), when no command has
//! arrived for `command_timeout_s` (in whole ticks; the drives' own watchdog:
//! the daemon died or hangs), or when the plant fails. Braked, the limbs are
//! locked: the plant is frozen at rest where it was, the feedback reports
//! [`STATUS_BRAKED`] and zero rates (in lock-step the rates as the sensors
//! read them, [`EmulatorConfig::lockstep`]). Each brake and release is printed as a
//! line `emulator: event=… seq=…` on stdout, through a
//! [`Console`] thread so that a stdout nobody reads never holds up the
//! drives' clock.
//!
//! ## Fault injection (tests)
//! A [`FaultPlan`] (TOML) drops, delays, duplicates, reorders or corrupts
//! chosen feedback frames after the release, freezes a drive, sticks the
//! force sensor, jumps an encoder or stops publishing, so the daemon's
//! checks and watchdogs can be exercised over real services. The first
//! frame of each fault prints `emulator: event=fault kind=… seq=…`.

use crate::clock::{monotonic_ns, sleep_until, whole_periods};
use crate::frames::{
    DriveCommand, DriveFeedback, PoseFeedback, STATUS_BRAKED, STATUS_ENABLED, STATUS_FAULT,
    STATUS_LIMITED, WIRE_VERSION, check_sequence,
};
use crate::record::CONSOLE_LINES;
use crate::services::{DrivePorts, create_node, send};
use core::sync::atomic::{AtomicBool, Ordering};
use pm_core::control::hybrid::Measurement;
use pm_core::{JointVector, Params, Real, TaskVector};
use pm_sim::console::Console;
use pm_sim::plant::{Plant, PlantConfig};
use pm_sim::scenario::static_forces;
use pm_sim::scenario::{Preset, plant_preset};

/// How a feedback frame is corrupted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InjectKind {
    /// Limb 1's rate becomes NaN.
    Nan,
    /// The frame repeats the sequence number of the last frame before the
    /// corrupted ones.
    Repeat,
    /// The frame carries a sequence number 5 older than that.
    Old,
    /// Limb 1's length becomes 10 m (out of stroke).
    Stroke,
    /// The frame's version becomes 99.
    Version,
}

/// What a [`FaultSpec`] does to the feedback of the frames it covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// The frames are not published (lost on the bus).
    Drop,
    /// Each frame is published `periods` ticks late, in order (a backlog
    /// that flushes in a burst when the window ends).
    Delay,
    /// Each frame is published twice.
    Duplicate,
    /// Pairs of frames are swapped: `k + 1` is published before `k`.
    Reorder,
    /// The frames are corrupted as [`FaultSpec::corruption`] says.
    Corrupt,
    /// Limb `limb`'s length, rate and force stay at their values of the
    /// window's first frame (a frozen drive: its encoder and estimate no
    /// longer update).
    FreezeDrive,
    /// Limb 4's force sensor repeats its value of the window's first frame.
    StickForce,
    /// Limb `limb`'s length reads `jump_m` off (an encoder that jumped).
    JumpEncoder,
    /// Nothing is published any more (the drives' bus died).
    StopPublishing,
    /// Limb `limb`'s drive adds `force_n` to its command (a drive whose
    /// current loop ran away, or a collision on that limb), within the
    /// drive's force limit: the controller no longer holds that limb, and
    /// the three others saturate fighting it (the daemon's following-error
    /// limit and saturation watchdog, crate::supervision).
    RunawayDrive,
}

impl FaultKind {
    /// The plan's name of the kind.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Drop => "drop",
            Self::Delay => "delay",
            Self::Duplicate => "duplicate",
            Self::Reorder => "reorder",
            Self::Corrupt => "corrupt",
            Self::FreezeDrive => "freeze-drive",
            Self::StickForce => "stick-force",
            Self::JumpEncoder => "jump-encoder",
            Self::StopPublishing => "stop-publishing",
            Self::RunawayDrive => "runaway-drive",
        }
    }
}

const fn forever() -> u64 {
    u64::MAX
}

const fn first_limb() -> usize {
    1
}

/// One fault of a [`FaultPlan`]: `kind` on `count` frames from the
/// `start`-th frame after the release (0 = the first frame after it).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// What happens.
    pub kind: FaultKind,
    /// First frame affected, counted from the release.
    #[serde(default)]
    pub start: u64,
    /// Frames affected (default: all from `start` on).
    #[serde(default = "forever")]
    pub count: u64,
    /// The limb (1–4) of `freeze-drive`, `jump-encoder` and
    /// `runaway-drive`.
    #[serde(default = "first_limb")]
    pub limb: usize,
    /// The delay of `delay` (periods).
    #[serde(default)]
    pub periods: u64,
    /// The jump of `jump-encoder` (m).
    #[serde(default)]
    pub jump_m: Real,
    /// The force `runaway-drive` adds to the limb's command (N).
    #[serde(default)]
    pub force_n: Real,
    /// The corruption of `corrupt`.
    #[serde(default)]
    pub corruption: Option<InjectKind>,
}

impl FaultSpec {
    fn covers(&self, n: u64) -> bool {
        n >= self.start && n - self.start < self.count
    }
}

/// The emulator's fault plan (TOML, `pm-daemon emulator --fault-plan
/// FILE`): a list of `[[fault]]` tables, applied in order to each frame
/// after the drives released (a braked drive publishes honestly).
///
/// ```toml
/// [[fault]]
/// kind = "drop"          # drop, delay, duplicate, reorder, corrupt, freeze-drive,
///                        # stick-force, jump-encoder, stop-publishing, runaway-drive
/// start = 100            # frames after the release
/// count = 5              # frames affected (default: all from start on)
/// # limb = 2             # freeze-drive, jump-encoder, runaway-drive (1–4)
/// # force_n = 4000.0     # runaway-drive
/// # periods = 3          # delay
/// # jump_m = 0.002       # jump-encoder
/// # corruption = "nan"   # corrupt: nan, repeat, old, stroke, version
/// ```
#[derive(Debug, Clone, PartialEq, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultPlan {
    /// The faults.
    #[serde(default)]
    pub fault: Vec<FaultSpec>,
}

/// Why a fault plan is unusable.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FaultPlanError {
    /// Not TOML of the plan's schema (the message names key and line).
    #[error("fault plan: {0}")]
    Parse(String),
    /// A fault's field is out of range.
    #[error("fault plan: fault {index} ({kind}): {why}")]
    Invalid {
        /// Index of the `[[fault]]` (from 0).
        index: usize,
        /// Its kind.
        kind: &'static str,
        /// What is wrong.
        why: &'static str,
    },
}

impl FaultPlan {
    /// Parses and checks a plan.
    ///
    /// # Errors
    /// [`FaultPlanError`].
    pub fn from_toml(text: &str) -> Result<Self, FaultPlanError> {
        let plan: Self = toml::from_str(text).map_err(|e| FaultPlanError::Parse(e.to_string()))?;
        for (index, f) in plan.fault.iter().enumerate() {
            let bad = |why| {
                Err(FaultPlanError::Invalid {
                    index,
                    kind: f.kind.name(),
                    why,
                })
            };
            match f.kind {
                FaultKind::FreezeDrive | FaultKind::JumpEncoder | FaultKind::RunawayDrive
                    if !(1..=4).contains(&f.limb) =>
                {
                    return bad("limb must be 1–4");
                }
                FaultKind::RunawayDrive if !f.force_n.is_finite() => {
                    return bad("force_n must be finite");
                }
                FaultKind::JumpEncoder if !f.jump_m.is_finite() => {
                    return bad("jump_m must be finite");
                }
                FaultKind::Delay if !(1..=1000).contains(&f.periods) => {
                    return bad("periods must be 1–1000");
                }
                FaultKind::Corrupt if f.corruption.is_none() => {
                    return bad("corruption is required");
                }
                _ => {}
            }
        }
        Ok(plan)
    }
}

/// The emulator's settings.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// Service prefix.
    pub prefix: String,
    /// iceoryx2 domain ([`crate::services::domain_config`]).
    pub domain: Option<String>,
    /// Drive cycle rate (Hz).
    pub rate_hz: u32,
    /// pm-sim plant preset.
    pub preset: Preset,
    /// Sensor-noise seed.
    pub seed: u64,
    /// Time without a command after which the drives brake (s), counted
    /// in whole ticks ([`whole_periods`]).
    pub command_timeout_s: Real,
    /// Exit when this process is no longer our parent (the daemon that
    /// started us died).
    pub parent_pid: Option<u32>,
    /// Exit after this long in any case (s): a bound for tests.
    pub max_duration_s: Real,
    /// The fault plan (empty: honest drives).
    pub faults: FaultPlan,
    /// Lock-step (simulation in the loop, not real time): once released,
    /// a tick waits (polling at a tenth of the period, up to the command
    /// timeout) until the command computed from the previous frame has
    /// arrived, so no command is ever missed and a run equals
    /// `pm_sim::scenario::run` whatever the scheduling. So that it does
    /// with sensor noise too, braked frames read the sensors of a copy of
    /// the plant (each the plant's next reading, the noise not drawn; the
    /// rates as read, not zero) and the first released frame, the one the
    /// controller first steps on, is the first real reading: the run's
    /// noise sequence starts there, as the simulator's.
    pub lockstep: bool,
    /// The pose the drives start braked at, at rest.
    pub start: TaskVector,
    /// Time from the first enabling command until the brakes are open
    /// (s), in whole ticks ([`whole_periods`] of at least one tick when
    /// positive; 0: at the next tick); every enabling command meanwhile
    /// continues it, a disabling one cancels it.
    pub release_delay_s: Real,
}

/// What an emulator run did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EmulatorSummary {
    /// Frames published.
    pub frames: u64,
    /// Ticks at which the command was not computed from the previous frame.
    pub commands_missed: u64,
    /// Commands rejected.
    pub commands_rejected: u64,
    /// Deadlines missed by more than a period (ticks skipped).
    pub overruns: u64,
    /// Brake engagements.
    pub brakes: u64,
}

/// Why the emulator could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmulatorError {
    /// iceoryx2 setup failed (or drives already publish under the prefix).
    #[error(transparent)]
    Service(#[from] crate::services::ServiceError),
    /// The plant could not be built.
    #[error("plant: {0}")]
    Plant(#[from] pm_sim::plant::PlantError),
    /// The start pose has no static forces.
    #[error("the start pose cannot be held")]
    StartPose,
    /// The console thread could not be started.
    #[error("console thread: {0}")]
    Console(std::io::Error),
}

struct Drives {
    config: PlantConfig,
    plant: Plant,
    braked: bool,
    faulted: bool,
    delay: bool,
    pending: JointVector,
    command: Option<DriveCommand>,
    last_command_sequence: Option<u64>,
    silent: u64,
    summary: EmulatorSummary,
    released_at: u64,
    /// Ticks an enabling command has been waiting for the brakes to open.
    releasing: u64,
    /// [`EmulatorConfig::release_delay_s`] in ticks.
    release_ticks: u64,
    /// [`EmulatorConfig::lockstep`].
    lockstep: bool,
    /// The console, on a thread of its own: a stdout nobody reads must not
    /// hold up the drives' clock.
    console: Console,
}

impl Drives {
    fn brake(&mut self, why: &str, sequence: u64) {
        if self.braked {
            return;
        }
        self.braked = true;
        self.summary.brakes += 1;
        if let Ok(p) = Plant::new(self.config, &self.plant.task(), &self.plant.drive_forces()) {
            self.plant = p;
        }
        pm_sim::say_to!(
            self.console,
            "emulator: event=brake reason={why} seq={sequence} last_command_reply_to={} \
             silent_periods={}",
            self.command.map_or(-1, |c| i128::from(c.reply_to)),
            self.silent
        );
    }

    fn release(&mut self, sequence: u64) {
        self.braked = false;
        self.released_at = sequence;
        self.pending = self.plant.drive_forces();
        pm_sim::say_to!(self.console, "emulator: event=release seq={sequence}");
    }

    /// Whether the newest command was computed from frame `sequence − 1`.
    fn answered(&self, sequence: u64) -> bool {
        self.command.is_some_and(|c| c.reply_to + 1 == sequence)
    }

    /// Takes the newest valid command; returns whether one arrived.
    fn receive(&mut self, ports: &DrivePorts) -> bool {
        let mut fresh = false;
        while let Ok(Some(sample)) = ports.command.receive() {
            let c: DriveCommand = *sample;
            if c.validate().is_err()
                || check_sequence(self.last_command_sequence, c.sequence).is_err()
            {
                self.summary.commands_rejected += 1;
                continue;
            }
            self.last_command_sequence = Some(c.sequence);
            self.command = Some(c);
            fresh = true;
        }
        fresh
    }

    /// Steps 2–3 of the cycle for frame `sequence`.
    /// `runaway` is added to the command's forces
    /// ([`FaultKind::RunawayDrive`]).
    fn tick(&mut self, fresh: bool, sequence: u64, timeout: u64, ts: Real, runaway: JointVector) {
        self.silent = if fresh { 0 } else { self.silent + 1 };
        let command = self.command;
        if self.braked {
            let enabling = fresh && !self.faulted && command.is_some_and(|c| c.runs());
            self.releasing = if enabling { self.releasing + 1 } else { 0 };
            if self.releasing > self.release_ticks {
                // The brakes open now; torque acts from the next tick.
                self.releasing = 0;
                self.release(sequence);
            }
            return;
        } else if self.silent > timeout {
            self.brake("command-timeout", sequence);
            return;
        } else if fresh && !command.is_some_and(|c| c.runs()) {
            self.brake("disabled", sequence);
            return;
        }
        let Some(c) = command else { return };
        if c.reply_to + 1 != sequence {
            self.summary.commands_missed += 1;
        }
        // The plant saturates the sum at its drives' limit.
        let force = JointVector::from(c.force) + runaway;
        let applied = if self.delay { self.pending } else { force };
        self.pending = force;
        if self.plant.advance(&applied, ts).is_err() {
            self.faulted = true;
            self.brake("plant-failure", sequence);
        }
    }

    fn frame(&mut self, sequence: u64, period_ns: u64) -> (DriveFeedback, PoseFeedback) {
        let now = monotonic_ns();
        let reading = if self.braked && self.lockstep {
            self.plant.clone().measure()
        } else {
            self.plant.measure()
        };
        let m = reading.unwrap_or(Measurement {
            lengths: JointVector::repeat(Real::NAN),
            rates: JointVector::repeat(Real::NAN),
            force: Real::NAN,
            vision: None,
        });
        let mut force: [f64; 4] = self
            .plant
            .transmitted_forces()
            .unwrap_or(JointVector::repeat(Real::NAN))
            .into();
        force[3] = m.force;
        let limit = self.config.drive.force_limit;
        let status: [u32; 4] = core::array::from_fn(|i| {
            let mut s = if self.braked {
                STATUS_BRAKED
            } else {
                STATUS_ENABLED
            };
            if self.faulted {
                s |= STATUS_FAULT;
            }
            if !self.braked && self.command.is_some_and(|c| c.force[i].abs() > limit) {
                s |= STATUS_LIMITED;
            }
            s
        });
        // Locked limbs do not move; in lock-step the reading stays the
        // simulator's (EmulatorConfig::lockstep).
        let rate = if self.braked && !self.lockstep {
            [0.0; 4]
        } else {
            m.rates.into()
        };
        let feedback = DriveFeedback {
            version: WIRE_VERSION,
            reserved: 0,
            sequence,
            timestamp_ns: now,
            period_ns,
            command_sequence: self.command.map_or(0, |c| c.sequence),
            commands_missed: self.summary.commands_missed,
            commands_rejected: self.summary.commands_rejected,
            length: m.lengths.into(),
            rate,
            force,
            status,
        };
        let pose = match m.vision {
            Some(v) => PoseFeedback {
                version: WIRE_VERSION,
                valid: 1,
                sequence,
                timestamp_ns: now,
                rotation: core::array::from_fn(|i| v.rotation[(i / 3, i % 3)]),
                height: v.height,
            },
            None => PoseFeedback {
                version: WIRE_VERSION,
                valid: 0,
                sequence,
                timestamp_ns: now,
                rotation: [0.0; 9],
                height: 0.0,
            },
        };
        (feedback, pose)
    }
}

fn corrupt(f: &mut DriveFeedback, kind: InjectKind, before: u64) {
    match kind {
        InjectKind::Nan => f.rate[0] = Real::NAN,
        InjectKind::Repeat => f.sequence = before,
        InjectKind::Old => f.sequence = before.saturating_sub(5),
        InjectKind::Stroke => f.length[0] = 10.0,
        InjectKind::Version => f.version = 99,
    }
}

/// What happens to one frame on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Delivery {
    Publish,
    Drop,
    Duplicate,
    Delay(u64),
    /// Keep it, publish it after the next frame.
    Hold,
}

/// The fault plan's state over a run.
struct Faults {
    plan: FaultPlan,
    /// The first frame of each fault's window (freeze, stick).
    captured: Vec<Option<DriveFeedback>>,
    /// A frame held back by `reorder`.
    held: Option<(DriveFeedback, PoseFeedback)>,
    /// Frames delayed by `delay`, with the tick they go out, in order.
    backlog: std::collections::VecDeque<(u64, DriveFeedback, PoseFeedback)>,
}

impl Faults {
    fn new(plan: FaultPlan) -> Self {
        let n = plan.fault.len();
        Self {
            plan,
            captured: vec![None; n],
            held: None,
            backlog: std::collections::VecDeque::with_capacity(1024),
        }
    }

    /// Applies the plan to the frame `f` of tick `sequence`; returns its
    /// delivery. Frames are counted from the release (`released_at`).
    fn apply(
        &mut self,
        f: &mut DriveFeedback,
        braked: bool,
        released_at: u64,
        console: &mut Console,
    ) -> Delivery {
        let mut delivery = Delivery::Publish;
        if braked || f.sequence <= released_at {
            return delivery;
        }
        let n = f.sequence - released_at - 1;
        for (i, spec) in self.plan.fault.iter().enumerate() {
            if !spec.covers(n) {
                continue;
            }
            if n == spec.start {
                pm_sim::say_to!(
                    console,
                    "emulator: event=fault kind={} seq={} frames={}",
                    spec.kind.name(),
                    f.sequence,
                    spec.count
                );
            }
            let first = *self.captured[i].get_or_insert(*f);
            let limb = spec.limb.clamp(1, 4) - 1;
            match spec.kind {
                FaultKind::Drop | FaultKind::StopPublishing => delivery = Delivery::Drop,
                FaultKind::Delay => delivery = Delivery::Delay(spec.periods),
                FaultKind::Duplicate => delivery = Delivery::Duplicate,
                FaultKind::Reorder if (n - spec.start).is_multiple_of(2) => {
                    delivery = Delivery::Hold
                }
                FaultKind::Reorder => {}
                FaultKind::Corrupt => {
                    if let Some(kind) = spec.corruption {
                        corrupt(f, kind, released_at + spec.start);
                    }
                }
                FaultKind::FreezeDrive => {
                    f.length[limb] = first.length[limb];
                    f.rate[limb] = first.rate[limb];
                    f.force[limb] = first.force[limb];
                }
                FaultKind::StickForce => f.force[3] = first.force[3],
                FaultKind::JumpEncoder => f.length[limb] += spec.jump_m,
                // Acts on the drives' forces ([`Self::runaway`]), not on
                // the frame.
                FaultKind::RunawayDrive => {}
            }
        }
        delivery
    }

    /// The forces the plan's `runaway-drive` faults add to the drives'
    /// commands over the tick that ends in frame `sequence` (counted from
    /// the release as [`Self::apply`] counts frames).
    fn runaway(&self, sequence: u64, braked: bool, released_at: u64) -> JointVector {
        let mut push = JointVector::zeros();
        if braked || sequence <= released_at {
            return push;
        }
        let n = sequence - released_at - 1;
        for spec in &self.plan.fault {
            if spec.kind == FaultKind::RunawayDrive && spec.covers(n) {
                push[spec.limb.clamp(1, 4) - 1] += spec.force_n;
            }
        }
        push
    }

    /// Puts the frames of tick `tick` on the bus; returns how many went.
    fn deliver(
        &mut self,
        ports: &DrivePorts,
        tick: u64,
        frame: (DriveFeedback, PoseFeedback),
        delivery: Delivery,
    ) -> usize {
        let mut out: [Option<(DriveFeedback, PoseFeedback)>; 3] = [None; 3];
        match delivery {
            Delivery::Drop => {}
            Delivery::Hold => {
                // A second hold in a row: the first goes out now.
                out[0] = self.held.replace(frame);
            }
            Delivery::Delay(d) => self.backlog.push_back((tick + d, frame.0, frame.1)),
            Delivery::Publish | Delivery::Duplicate if !self.backlog.is_empty() => {
                // Behind the backlog, in order.
                self.backlog.push_back((tick, frame.0, frame.1));
            }
            Delivery::Publish => {
                out[0] = Some(frame);
                out[1] = self.held.take();
            }
            Delivery::Duplicate => {
                out[0] = Some(frame);
                out[1] = Some(frame);
                out[2] = self.held.take();
            }
        }
        let mut sent = 0;
        while self.backlog.front().is_some_and(|(at, _, _)| *at <= tick) {
            if let Some((_, f, p)) = self.backlog.pop_front() {
                sent += publish(ports, f, p);
            }
        }
        for (f, p) in out.into_iter().flatten() {
            sent += publish(ports, f, p);
        }
        sent
    }
}

/// Lost frames are the daemon's to detect (sequence gaps, watchdog).
fn publish(ports: &DrivePorts, feedback: DriveFeedback, pose: PoseFeedback) -> usize {
    let _ = send(&ports.feedback, feedback);
    let _ = send(&ports.pose, pose);
    1
}

/// Runs the emulator until `stop` is set, the parent process is gone or
/// `max_duration_s` passed.
///
/// # Errors
/// [`EmulatorError`] if it cannot start.
pub fn run_emulator(
    config: &EmulatorConfig,
    stop: &AtomicBool,
) -> Result<EmulatorSummary, EmulatorError> {
    let (node, _) = create_node("pm-drive-emulator", config.domain.as_deref())?;
    let ports = DrivePorts::open(&node, &config.prefix)?;
    let params = Params::paper();
    let plant_config = plant_preset(config.preset, params, config.seed);
    let start = config.start;
    let hold = static_forces(&plant_config.params, &start).map_err(|_| EmulatorError::StartPose)?;
    let mut drives = Drives {
        config: plant_config,
        plant: Plant::new(plant_config, &start, &hold)?,
        braked: true,
        faulted: false,
        delay: config.preset == Preset::Realistic,
        pending: hold,
        command: None,
        last_command_sequence: None,
        silent: 0,
        summary: EmulatorSummary::default(),
        released_at: 0,
        releasing: 0,
        release_ticks: if config.release_delay_s > 0.0 {
            u64::from(whole_periods(config.release_delay_s, config.rate_hz))
        } else {
            0
        },
        lockstep: config.lockstep,
        console: Console::spawn(CONSOLE_LINES).map_err(EmulatorError::Console)?,
    };
    let period_ns = crate::clock::NANOS_PER_SEC / u64::from(config.rate_hz.max(1));
    let ts = 1.0 / Real::from(config.rate_hz.max(1));
    let timeout = u64::from(whole_periods(config.command_timeout_s, config.rate_hz));
    let end = monotonic_ns().saturating_add((config.max_duration_s * 1e9) as u64);
    pm_sim::say_to!(
        drives.console,
        "emulator: ready prefix={} rate_hz={} preset={} pid={}",
        config.prefix,
        config.rate_hz,
        config.preset.name(),
        std::process::id()
    );
    let mut faults = Faults::new(config.faults.clone());
    let mut next = monotonic_ns() + period_ns;
    let mut sequence = 0u64;
    while !stop.load(Ordering::Relaxed) {
        if config
            .parent_pid
            .is_some_and(|p| std::os::unix::process::parent_id() != p)
        {
            pm_sim::say_to!(drives.console, "emulator: parent process gone, exiting");
            break;
        }
        if monotonic_ns() > end {
            pm_sim::say_to!(drives.console, "emulator: max duration reached, exiting");
            break;
        }
        sleep_until(next);
        sequence += 1;
        let fresh = drives.receive(&ports);
        if config.lockstep && !drives.braked && !drives.answered(sequence) {
            drives.silent = if fresh { 0 } else { drives.silent + 1 };
            if drives.silent <= timeout {
                // Hold the clock: this tick happens when the command comes.
                sequence -= 1;
                next += period_ns / 10;
                continue;
            }
        }
        let runaway = faults.runaway(sequence, drives.braked, drives.released_at);
        drives.tick(fresh, sequence, timeout, ts, runaway);
        let (mut feedback, pose) = drives.frame(sequence, period_ns);
        let delivery = faults.apply(
            &mut feedback,
            drives.braked,
            drives.released_at,
            &mut drives.console,
        );
        if faults.deliver(&ports, sequence, (feedback, pose), delivery) > 0 {
            let _ = ports.feedback_notifier.notify();
        }
        drives.summary.frames += 1;
        next += period_ns;
        let now = monotonic_ns();
        if now > next {
            let behind = (now - next) / period_ns + 1;
            drives.summary.overruns += behind;
            next += behind * period_ns;
        }
    }
    let s = drives.summary;
    pm_sim::say_to!(
        drives.console,
        "emulator: exit frames={} commands_missed={} commands_rejected={} overruns={} brakes={}",
        s.frames,
        s.commands_missed,
        s.commands_rejected,
        s.overruns,
        s.brakes
    );
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_runaway_fault_pushes_only_its_limb_in_its_window_after_the_release() {
        let plan = FaultPlan::from_toml(
            "[[fault]]\nkind = \"runaway-drive\"\nlimb = 3\nforce_n = 700.0\nstart = 2\ncount = 3\n",
        )
        .unwrap();
        let faults = Faults::new(plan);
        let released_at = 10;
        let pushed: Vec<Real> = (10..18)
            .map(|k| faults.runaway(k, false, released_at)[2])
            .collect();
        // Frames n = k − 11: n = 2, 3, 4 are k = 13, 14, 15.
        assert_eq!(pushed, [0.0, 0.0, 0.0, 700.0, 700.0, 700.0, 0.0, 0.0]);
        assert_eq!(faults.runaway(14, true, released_at), JointVector::zeros());
        assert_eq!(faults.runaway(14, false, released_at)[0], 0.0);
        for bad in [
            "[[fault]]\nkind = \"runaway-drive\"\nlimb = 5\nforce_n = 1.0\n",
            "[[fault]]\nkind = \"runaway-drive\"\nforce_n = nan\n",
        ] {
            assert!(FaultPlan::from_toml(bad).is_err(), "{bad}");
        }
    }
}
