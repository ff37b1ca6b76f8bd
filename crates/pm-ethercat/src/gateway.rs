//! `pm-ethercat gateway`: the daemon's drives over EtherCAT. The gateway
//! is the MainDevice of the ring ([`crate::master`]) and speaks the
//! daemon's drive-facing iceoryx2 services as `pm-daemon emulator` does
//! (`pm_daemon::services::DrivePorts`), so `pm-daemon --drives external`
//! runs on it unchanged.
//!
//! ## One bus cycle (the bus owns the clock)
//! At each wake-up (ethercrab's `next_cycle_wait`, aligned to the DC
//! SYNC0 phase; `clock_nanosleep` to the absolute time):
//! 1. drain the command subscriber; keep the newest valid command (as
//!    the emulator: bad version, non-finite, undefined mode or an old
//!    sequence are rejected and counted);
//! 2. compute each drive's outputs ([`Gateway::outputs`]): the CiA 402
//!    controlword towards what the command asks ([`crate::cia402::Goal`])
//!    and the target torque of its force through the scale table
//!    ([`crate::datasheet`]);
//! 3. exchange the process data (one frame: FRMW of the DC reference's
//!    time, LRW of the process image, the AL state checks);
//! 4. with the expected working counter (3 per drive), turn the inputs
//!    into a [`DriveFeedback`] ([`Gateway::feedback`]) and publish it,
//!    then notify the daemon's listener. The daemon's command computed
//!    from it goes out in the next cycle's exchange: feedback on the bus
//!    to command on the bus is one cycle.
//!
//! ## What the daemon sees
//! Lengths, rates from the drives' position and velocity; limbs 1–3's
//! forces from their torque actual value, limb 4's from its load cell
//! (the emulator's convention). A limb is reported braked
//! ([`STATUS_BRAKED`]) until its drive has been in operation enabled for
//! the datasheet's brake release delay, so the daemon's hand-shake waits
//! for the brakes (docs/daemon.md, "Hand-shake"), and again from the
//! moment it leaves operation enabled.
//!
//! ## The daemon's commands on the drives
//! * force mode, all enabled: operation enabled, target torque of the
//!   force (quantised to the drive's ‰ step, saturated at 0x6072);
//! * `hold` (its safe stop): the hold forces as target torque, and
//!   "disable operation" (transition 5): the drive keeps that torque
//!   until its brake has closed, then is switched on without torque;
//! * `zero-force`: CiA 402 quick stop (transition 11; the drive's 0x605A
//!   option code says how it stops, the ring's default 6 stops at once in
//!   torque mode and stays in quick stop active);
//! * no command for `command_timeout_periods` cycles while enabled: the
//!   last command is held until then, then quick stop (the emulator's
//!   command timeout); a fresh enabling command enables again.
//!
//! ## Supervision (docs/robustness.md, the EtherCAT fault table)
//! * working counter short (or the exchange failed): that cycle's
//!   feedback is not published; `working_counter_limit` in a row → the
//!   gateway stops the drives (quick stop, latched);
//! * a drive in fault: its 0x603F code by name on the console, the limb
//!   reported faulted; the others quick-stop;
//! * a drive that leaves operation enabled while the daemon runs it, or
//!   a SubDevice that leaves OP: reported braked (the daemon's
//!   `drives-stopped`), all drives stopped;
//! * frames that match no PDU (duplicates, late replies) are counted and
//!   dropped by the frame loop: the gateway recovers
//!   ([`crate::master::BusIo`]).
//!
//! Link loss is the drives' own SyncManager watchdog: without process
//! data they fault (0x8130) and brake within its time.

use crate::cia402::{Goal, State, controlword_towards, error_name, state_of, status};
use crate::gateway_config::GatewayConfig;
use crate::master::{DRIVES, Inputs, MODE_CST, Outputs};
use pm_daemon::frames::{
    BusStatus, DriveCommand, DriveFeedback, DriveMode, STATUS_BRAKED, STATUS_ENABLED, STATUS_FAULT,
    STATUS_LIMITED, WIRE_VERSION, check_sequence,
};
use pm_daemon::stats::Histogram;

/// The working counter of one exchange with every drive answering: each
/// drive reads its outputs (+2) and writes its inputs (+1) of the LRW.
pub const EXPECTED_WORKING_COUNTER: u16 = 3 * DRIVES as u16;

/// Why the gateway stopped the drives (latched).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusStop {
    /// `working_counter_limit` exchanges in a row without the expected
    /// working counter.
    WorkingCounter,
    /// A drive reported a fault: the limb (1–4) and its 0x603F code.
    DriveFault(usize, u16),
    /// A drive left operation enabled while the daemon ran it: the limb
    /// and the state it went to.
    LeftOperation(usize, State),
    /// A SubDevice left OP.
    LeftOp,
    /// A drive asked to enable kept showing another mode of operation than
    /// cyclic synchronous torque (0x6061) for [`MODE_CHECK_CYCLES`]: the
    /// limb and the mode.
    Mode(usize, i8),
}

/// Cycles a drive asked to enable may show another mode than CST (0x6061)
/// before the gateway stops (the mode is written in every RxPDO, so a
/// drive follows within a few cycles or not at all).
pub const MODE_CHECK_CYCLES: u32 = 10;

impl BusStop {
    /// The stop as `pm_daemon::frames::BusStatus` carries it: (kind, limb,
    /// code).
    #[must_use]
    pub fn wire(&self) -> (u32, u32, u32) {
        let limb = |l: usize| u32::try_from(l).unwrap_or(0);
        match *self {
            Self::WorkingCounter => (1, 0, 0),
            Self::DriveFault(l, code) => (2, limb(l), u32::from(code)),
            Self::LeftOperation(l, _) => (3, limb(l), 0),
            Self::LeftOp => (4, 0, 0),
            Self::Mode(l, mode) => (5, limb(l), u32::from(mode as u8)),
        }
    }

    /// The short form of the exit line's `stop=` field (no spaces).
    #[must_use]
    pub fn label(&self) -> String {
        match self {
            Self::WorkingCounter => "working-counter".into(),
            Self::DriveFault(limb, code) => format!("drive-fault/limb{limb}/{code:#06x}"),
            Self::LeftOperation(limb, _) => format!("left-operation-enabled/limb{limb}"),
            Self::LeftOp => "subdevice-left-op".into(),
            Self::Mode(limb, mode) => format!("wrong-mode/limb{limb}/{mode}"),
        }
    }
}

impl core::fmt::Display for BusStop {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::WorkingCounter => f.write_str("working-counter"),
            Self::DriveFault(limb, code) => write!(
                f,
                "drive-fault limb={limb} code={code:#06x} ({})",
                error_name(*code)
            ),
            Self::LeftOperation(limb, state) => {
                write!(f, "left-operation-enabled limb={limb} state={state:?}")
            }
            Self::LeftOp => f.write_str("subdevice-left-op"),
            Self::Mode(limb, mode) => write!(
                f,
                "wrong-mode limb={limb} mode={mode} (0x6061; cyclic synchronous torque is {MODE_CST})"
            ),
        }
    }
}

/// One drive as the gateway tracks it.
#[derive(Debug, Clone, Copy, Default)]
struct Limb {
    /// The last state its statusword showed.
    state: Option<State>,
    /// The cycle it entered operation enabled.
    enabled_at: Option<u64>,
    /// Cycles of `hold` while it was still in operation enabled.
    holding: u32,
    /// Cycles it was asked to enable while showing another mode than CST.
    wrong_mode: u32,
}

/// What a run did (the exit line and the status).
#[derive(Debug, Clone, Default)]
pub struct GatewayStats {
    /// Bus cycles.
    pub cycles: u64,
    /// Feedback frames published.
    pub published: u64,
    /// Exchanges with a short working counter (or that failed).
    pub working_counter_short: u64,
    /// Exchanges in a bus cycle that had one already (not published).
    pub same_cycle: u64,
    /// Commands accepted.
    pub commands: u64,
    /// Commands rejected.
    pub commands_rejected: u64,
    /// Cycles the drives were released without a command computed from
    /// the previous feedback.
    pub commands_missed: u64,
    /// Command timeouts (quick stops for want of a command).
    pub command_timeouts: u64,
    /// Feedback on the bus (the LRW's reply received) to the command
    /// computed from it on the bus (the next LRW sent), ns.
    pub latency: Histogram,
    /// `|Δt − T|` of consecutive exchanges' send times, ns.
    pub jitter: Histogram,
    /// Cycles with a fresh command (a daemon connected and commanding).
    pub commanded_cycles: u64,
    /// Heap allocations in the cyclic path in those cycles.
    pub cyclic_allocations: u64,
    /// Heap allocations in the cyclic path in every cycle after OP (the
    /// daemon's ports connecting and leaving included, crate::gateway_run).
    pub allocations: u64,
}

/// The gateway's logic between the bus and the daemon's services: no
/// socket, no services (those are the caller's), so it is tested alone.
#[derive(Debug)]
pub struct Gateway {
    config: GatewayConfig,
    limbs: [Limb; DRIVES],
    command: Option<DriveCommand>,
    last_command_sequence: Option<u64>,
    /// Cycles since the last fresh command.
    silent: u64,
    timed_out: bool,
    stop: Option<BusStop>,
    short_run: u32,
    release_cycles: u64,
    /// The brake's engage delay in cycles.
    engage_cycles: u32,
    /// The cycle counter (= the feedback's `sequence`).
    cycle: u64,
    /// The sequence of the last published feedback.
    last_published: Option<u64>,
    /// The last inputs with a good working counter.
    last_inputs: [Inputs; DRIVES],
    /// The stats.
    pub stats: GatewayStats,
}

impl Gateway {
    /// A gateway for `config` (validated).
    #[must_use]
    pub fn new(config: GatewayConfig) -> Self {
        let ms_per_cycle = 1000.0 / f64::from(config.bus.cycle_hz.max(1));
        let release_cycles =
            (f64::from(config.drive.brake_release_delay_ms) / ms_per_cycle).ceil() as u64;
        let engage_cycles =
            (f64::from(config.drive.brake_engage_delay_ms) / ms_per_cycle).ceil() as u32;
        Self {
            config,
            limbs: [Limb::default(); DRIVES],
            command: None,
            last_command_sequence: None,
            silent: 0,
            timed_out: false,
            stop: None,
            short_run: 0,
            release_cycles,
            engage_cycles,
            cycle: 0,
            last_published: None,
            last_inputs: [Inputs::default(); DRIVES],
            stats: GatewayStats::default(),
        }
    }

    /// The latched stop, if any.
    #[must_use]
    pub fn stopped(&self) -> Option<BusStop> {
        self.stop
    }

    /// Takes a command from the daemon; returns whether it was accepted.
    pub fn receive(&mut self, c: &DriveCommand) -> bool {
        if c.validate().is_err() || check_sequence(self.last_command_sequence, c.sequence).is_err()
        {
            self.stats.commands_rejected += 1;
            return false;
        }
        self.last_command_sequence = Some(c.sequence);
        self.command = Some(*c);
        self.stats.commands += 1;
        self.silent = 0;
        if c.runs() {
            self.timed_out = false;
        }
        true
    }

    fn released(&self, limb: &Limb) -> bool {
        limb.state == Some(State::OperationEnabled)
            && limb
                .enabled_at
                .is_some_and(|at| self.cycle >= at + self.release_cycles)
    }

    /// Step 2 of the cycle: each drive's outputs for the next exchange
    /// (module docs); `fresh` says whether a command arrived since the
    /// last cycle.
    pub fn outputs(&mut self, fresh: bool) -> [Outputs; DRIVES] {
        if !fresh {
            self.silent += 1;
        }
        let enabled = self
            .limbs
            .iter()
            .any(|l| l.state == Some(State::OperationEnabled));
        let timeout = u64::from(self.config.bus.command_timeout_periods);
        if enabled && !self.timed_out && self.silent > timeout {
            self.timed_out = true;
            self.stats.command_timeouts += 1;
        }
        let d = &self.config.drive;
        let max = i32::from(d.max_torque_permille);
        let torque = |force: f64| {
            let p = i32::from(d.permille_from_force(force)).clamp(-max, max);
            p as i16
        };
        let command = self.command;
        let engage_cycles = self.engage_cycles;
        core::array::from_fn(|i| {
            let limb = &mut self.limbs[i];
            let state = limb.state.unwrap_or(State::NotReadyToSwitchOn);
            let (goal, force) = match command {
                _ if self.stop.is_some() || self.timed_out => (Goal::QuickStop, 0.0),
                None => (Goal::Disabled, 0.0),
                Some(c) if c.runs() => {
                    limb.holding = 0;
                    (Goal::Enabled, c.force[i])
                }
                Some(c) => match DriveMode::from_wire(c.mode[i]) {
                    // One cycle of the hold torque in operation enabled,
                    // then "disable operation": the drive keeps that
                    // torque until its brake has closed; then "disable
                    // voltage".
                    Some(DriveMode::Hold)
                        if (limb.holding == 0 && state == State::OperationEnabled)
                            || (limb.holding > 0 && limb.holding <= 1 + engage_cycles) =>
                    {
                        limb.holding += 1;
                        let goal = if limb.holding > 1 {
                            Goal::SwitchedOn
                        } else {
                            Goal::Enabled
                        };
                        (goal, c.force[i])
                    }
                    Some(DriveMode::Hold) => (Goal::Disabled, 0.0),
                    Some(DriveMode::ZeroForce) => (Goal::QuickStop, 0.0),
                    _ => (Goal::Disabled, 0.0),
                },
            };
            Outputs {
                controlword: controlword_towards(state, goal),
                target_torque: torque(force),
                mode: MODE_CST,
            }
        })
    }

    /// Step 4 of the cycle: the exchange's inputs (one per drive,
    /// [`decode_inputs`]) with its working counter, received at
    /// `timestamp_ns`, in bus cycle `bus_cycle` (the DC system time in
    /// whole periods: the drives' clock, so that the daemon's time is
    /// the bus's even when an exchange came late and a period passed
    /// without one). Returns the feedback to publish, or `None` when the
    /// working counter was short (or `inputs` is `None`: the exchange
    /// failed) or a second exchange fell in the same bus cycle.
    pub fn feedback(
        &mut self,
        inputs: Option<[Inputs; DRIVES]>,
        working_counter: u16,
        all_op: bool,
        bus_cycle: u64,
        timestamp_ns: u64,
    ) -> Option<DriveFeedback> {
        self.stats.cycles += 1;
        if self.last_published.is_some_and(|last| bus_cycle <= last) {
            self.stats.same_cycle += 1;
            return None;
        }
        self.cycle = bus_cycle;
        let Some(inputs) = inputs.filter(|_| working_counter == EXPECTED_WORKING_COUNTER) else {
            self.stats.working_counter_short += 1;
            self.short_run += 1;
            if self.short_run >= self.config.bus.working_counter_limit && self.stop.is_none() {
                self.stop = Some(BusStop::WorkingCounter);
            }
            return None;
        };
        self.short_run = 0;
        self.last_inputs = inputs;
        if !all_op && self.stop.is_none() {
            self.stop = Some(BusStop::LeftOp);
        }
        let running = self.command.is_some_and(|c| c.runs()) && !self.timed_out;
        let d = self.config.drive;
        let mut f = DriveFeedback {
            version: WIRE_VERSION,
            reserved: 0,
            sequence: self.cycle,
            timestamp_ns,
            period_ns: self.config.bus.period_ns(),
            command_sequence: self.last_command_sequence.unwrap_or(0),
            commands_missed: 0,
            commands_rejected: self.stats.commands_rejected,
            length: [0.0; DRIVES],
            rate: [0.0; DRIVES],
            force: [0.0; DRIVES],
            status: [0; DRIVES],
        };
        let mut all_released = true;
        for (i, x) in inputs.iter().enumerate() {
            let state = state_of(x.statusword);
            let was_released = self.released(&self.limbs[i]);
            let limb = &mut self.limbs[i];
            if state == Some(State::OperationEnabled) {
                limb.enabled_at.get_or_insert(self.cycle);
            } else {
                limb.enabled_at = None;
            }
            limb.state = state;
            limb.wrong_mode = if running && x.mode != MODE_CST {
                limb.wrong_mode + 1
            } else {
                0
            };
            if limb.wrong_mode > MODE_CHECK_CYCLES && self.stop.is_none() {
                self.stop = Some(BusStop::Mode(i + 1, x.mode));
            }
            if matches!(state, Some(State::Fault | State::FaultReactionActive))
                && !matches!(self.stop, Some(BusStop::DriveFault(..)))
            {
                self.stop = Some(BusStop::DriveFault(i + 1, x.error_code));
            } else if running
                && was_released
                && state != Some(State::OperationEnabled)
                && self.stop.is_none()
            {
                self.stop = Some(BusStop::LeftOperation(
                    i + 1,
                    state.unwrap_or(State::NotReadyToSwitchOn),
                ));
            }
            let released = self.released(&self.limbs[i]) && self.stop.is_none();
            all_released &= released;
            let mut s = if released { 0 } else { STATUS_BRAKED };
            if state == Some(State::OperationEnabled) {
                s |= STATUS_ENABLED;
            }
            if matches!(self.stop, Some(BusStop::DriveFault(limb, _)) if limb == i + 1)
                || matches!(state, Some(State::Fault | State::FaultReactionActive))
            {
                s |= STATUS_FAULT;
            }
            if x.statusword & status::INTERNAL_LIMIT != 0 {
                s |= STATUS_LIMITED;
            }
            f.status[i] = s;
            f.length[i] = d.length_from_increments(x.position);
            f.rate[i] = if released {
                d.rate_from_velocity(x.velocity)
            } else {
                0.0
            };
            f.force[i] = if i == DRIVES - 1 {
                f64::from(x.limb_force_mn) / 1000.0
            } else {
                d.force_from_permille(x.torque)
            };
        }
        if all_released
            && running
            && let (Some(c), Some(last)) = (self.command, self.last_published)
            && c.reply_to != last
        {
            self.stats.commands_missed += 1;
        }
        f.commands_missed = self.stats.commands_missed;
        self.last_published = Some(f.sequence);
        self.stats.published += 1;
        Some(f)
    }

    /// The status for `pm/<prefix>/bus/status`, numbered `sequence`, with
    /// the frame loop's counters `io`.
    #[must_use]
    pub fn status(&self, sequence: u64, io: &crate::master::IoCounters) -> BusStatus {
        let s = &self.stats;
        let (stop, stop_limb, stop_code) = self.stop.map_or((0, 0, 0), |b| b.wire());
        BusStatus {
            version: WIRE_VERSION,
            stop,
            sequence,
            timestamp_ns: pm_daemon::clock::monotonic_ns(),
            stop_limb,
            stop_code,
            cycles: s.cycles,
            published: s.published,
            working_counter_short: s.working_counter_short,
            same_cycle: s.same_cycle,
            commands: [s.commands, s.commands_rejected],
            commands_missed: [s.commands_missed, s.command_timeouts],
            frames: [io.sent, io.received, io.unmatched],
            latency_ns: s.latency.summary(),
            jitter_ns: s.jitter.summary(),
            allocations: [s.cyclic_allocations, s.allocations],
            statusword: self.last_inputs.map(|x| u32::from(x.statusword)),
            error_code: self.last_inputs.map(|x| u32::from(x.error_code)),
        }
    }

    /// The bus cycle (ns).
    #[must_use]
    pub fn period_ns(&self) -> u64 {
        self.config.bus.period_ns()
    }

    /// The command in effect, if any.
    #[must_use]
    pub fn command(&self) -> Option<&DriveCommand> {
        self.command.as_ref()
    }
}

/// The four drives' inputs, each decoded from its slice of the process
/// image in ring order ([`Inputs::decode`]); `None` if one is short or
/// there are not four.
#[must_use]
pub fn decode_inputs(mut inputs: impl Iterator<Item = Option<Inputs>>) -> Option<[Inputs; DRIVES]> {
    let mut out = [Inputs::default(); DRIVES];
    for x in &mut out {
        *x = inputs.next()??;
    }
    inputs.next().is_none().then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cia402::PowerStateMachine;

    /// Four drive-side state machines (the ring's) behind the gateway's
    /// logic, one transition per cycle: an independent implementation
    /// of the other half.
    struct Bench {
        gateway: Gateway,
        drives: [PowerStateMachine; DRIVES],
        torque: [i16; DRIVES],
        bus_cycle: u64,
    }

    impl Bench {
        fn new() -> Self {
            let mut drives = [PowerStateMachine::default(); DRIVES];
            for d in &mut drives {
                d.step(0, 6);
            }
            Self {
                gateway: Gateway::new(GatewayConfig::default()),
                drives,
                torque: [0; DRIVES],
                bus_cycle: 0,
            }
        }

        fn cycle(&mut self, command: Option<DriveCommand>) -> Option<DriveFeedback> {
            let fresh = command.is_some_and(|c| self.gateway.receive(&c));
            let out = self.gateway.outputs(fresh);
            for (d, o) in self.drives.iter_mut().zip(&out) {
                d.step(o.controlword, 6);
            }
            self.torque = out.map(|o| o.target_torque);
            let inputs = self.drives.map(|d| Inputs {
                statusword: d.statusword(),
                mode: MODE_CST,
                ..Inputs::default()
            });
            self.bus_cycle += 1;
            self.gateway.feedback(
                Some(inputs),
                EXPECTED_WORKING_COUNTER,
                true,
                self.bus_cycle,
                0,
            )
        }
    }

    fn command(sequence: u64, reply_to: u64, mode: DriveMode, force: f64) -> DriveCommand {
        DriveCommand {
            version: WIRE_VERSION,
            enable: if mode == DriveMode::Force { 0b1111 } else { 0 },
            sequence,
            reply_to,
            timestamp_ns: 0,
            force: [force; DRIVES],
            mode: [mode as u32; DRIVES],
        }
    }

    #[test]
    fn the_drives_report_braked_until_enabled_for_the_release_delay() {
        let mut b = Bench::new();
        // Disabled commands: the drives stay switch on disabled, braked.
        for k in 1..=5 {
            let f = b
                .cycle(Some(command(k, k - 1, DriveMode::Hold, 100.0)))
                .unwrap();
            assert!(f.status.iter().all(|s| s & STATUS_BRAKED != 0));
            assert!(
                b.drives
                    .iter()
                    .all(|d| d.state() == State::SwitchOnDisabled)
            );
        }
        // Enable: 3 transitions, then 20 cycles of brake release (20 ms
        // at 1 kHz).
        let mut released_at = None;
        for k in 6..60 {
            let f = b
                .cycle(Some(command(k, k - 1, DriveMode::Force, 100.0)))
                .unwrap();
            if f.status.iter().all(|s| s & STATUS_BRAKED == 0) {
                released_at.get_or_insert(k);
            }
        }
        let enabled_at = 6 + 3 - 1; // the third exchange's inputs show OE
        assert_eq!(released_at, Some(enabled_at + 20));
        let step = GatewayConfig::default().drive.force_per_permille();
        assert_eq!(b.torque[0], (100.0 / step).round() as i16);
        assert_eq!(b.gateway.stats.commands_missed, 0);
    }

    #[test]
    fn a_silent_daemon_gets_a_quick_stop_after_the_timeout_and_a_fresh_command_enables_again() {
        let mut b = Bench::new();
        for k in 1..40 {
            b.cycle(Some(command(k, k - 1, DriveMode::Force, 0.0)));
        }
        assert_eq!(b.drives[0].state(), State::OperationEnabled);
        // 50 silent cycles hold the last command; the 51st quick-stops.
        for _ in 0..50 {
            b.cycle(None);
            assert_eq!(b.drives[0].state(), State::OperationEnabled);
        }
        b.cycle(None);
        assert_eq!(b.drives[0].state(), State::QuickStopActive);
        assert_eq!(b.gateway.stats.command_timeouts, 1);
        for k in 100..110 {
            b.cycle(Some(command(k, k - 1, DriveMode::Force, 0.0)));
        }
        assert_eq!(b.drives[0].state(), State::OperationEnabled);
    }

    #[test]
    fn hold_keeps_the_torque_one_cycle_then_disables_operation_and_zero_force_quick_stops() {
        let mut b = Bench::new();
        for k in 1..40 {
            b.cycle(Some(command(k, k - 1, DriveMode::Force, 0.0)));
        }
        b.cycle(Some(command(40, 39, DriveMode::Hold, 500.0)));
        assert_eq!(b.drives[0].state(), State::OperationEnabled);
        let step = GatewayConfig::default().drive.force_per_permille();
        assert_eq!(b.torque[0], (500.0 / step).round() as i16);
        b.cycle(Some(command(41, 40, DriveMode::Hold, 500.0)));
        assert_eq!(b.drives[0].state(), State::SwitchedOn);
        assert_eq!(b.torque[0], (500.0 / step).round() as i16, "torque kept");
        // Switched on, the hold torque written, for the brake's engage
        // delay (10 ms at 1 kHz); then disable voltage.
        for k in 42..52 {
            b.cycle(Some(command(k, k - 1, DriveMode::Hold, 500.0)));
            assert_eq!(b.drives[0].state(), State::SwitchedOn, "cycle {k}");
        }
        b.cycle(Some(command(52, 51, DriveMode::Hold, 500.0)));
        assert_eq!(b.drives[0].state(), State::SwitchOnDisabled);
        assert_eq!(b.torque[0], 0);
        let mut c = Bench::new();
        for k in 1..40 {
            c.cycle(Some(command(k, k - 1, DriveMode::Force, 0.0)));
        }
        c.cycle(Some(command(40, 39, DriveMode::ZeroForce, 0.0)));
        assert_eq!(c.drives[0].state(), State::QuickStopActive);
        assert_eq!(c.torque, [0; DRIVES]);
    }

    #[test]
    fn short_working_counters_publish_nothing_and_stop_the_drives_at_the_limit() {
        let mut b = Bench::new();
        for k in 1..40 {
            b.cycle(Some(command(k, k - 1, DriveMode::Force, 0.0)));
        }
        for n in 1..=3 {
            b.bus_cycle += 1;
            let f = b.gateway.feedback(None, 9, true, b.bus_cycle, 0);
            assert!(f.is_none());
            assert_eq!(
                b.gateway.stopped(),
                (n == 3).then_some(BusStop::WorkingCounter)
            );
        }
        let out = b.gateway.outputs(false);
        assert!(
            out.iter()
                .all(|o| o.controlword == 0x02 && o.target_torque == 0)
        );
    }

    #[test]
    fn a_second_exchange_in_one_bus_cycle_is_not_published_and_a_skipped_cycle_shows() {
        let mut b = Bench::new();
        let f = b.cycle(None).unwrap();
        let inputs = [Inputs::default(); DRIVES];
        let again = b
            .gateway
            .feedback(Some(inputs), EXPECTED_WORKING_COUNTER, true, f.sequence, 0);
        assert!(again.is_none());
        assert_eq!(b.gateway.stats.same_cycle, 1);
        let later = b
            .gateway
            .feedback(
                Some(inputs),
                EXPECTED_WORKING_COUNTER,
                true,
                f.sequence + 3,
                0,
            )
            .unwrap();
        assert_eq!(later.sequence, f.sequence + 3, "the daemon sees the gap");
    }

    #[test]
    fn a_drive_that_does_not_show_cst_is_stopped_after_the_mode_check() {
        let mut b = Bench::new();
        b.cycle(Some(command(1, 0, DriveMode::Force, 0.0)));
        let inputs = [Inputs {
            mode: 8,
            ..Inputs::default()
        }; DRIVES];
        for k in 0..=MODE_CHECK_CYCLES {
            assert_eq!(b.gateway.stopped(), None, "cycle {k}");
            b.bus_cycle += 1;
            b.gateway
                .feedback(Some(inputs), EXPECTED_WORKING_COUNTER, true, b.bus_cycle, 0);
        }
        assert_eq!(b.gateway.stopped(), Some(BusStop::Mode(1, 8)));
        assert!(BusStop::Mode(1, 8).to_string().contains("0x6061"));
    }

    #[test]
    fn the_inputs_decode_from_four_slices_and_nothing_else() {
        let image = [7u8; 4 * crate::master::TX_BYTES];
        let slices = || image.chunks(crate::master::TX_BYTES).map(Inputs::decode);
        let four = decode_inputs(slices()).unwrap();
        assert_eq!(four[3].statusword, 0x0707);
        assert!(decode_inputs(slices().take(3)).is_none());
        assert!(decode_inputs(slices().chain(core::iter::once(Some(four[0])))).is_none());
        assert!(
            decode_inputs(image.chunks(10).map(Inputs::decode)).is_none(),
            "short"
        );
    }

    #[test]
    fn a_fault_is_named_and_reported_and_a_bad_command_is_rejected() {
        let mut b = Bench::new();
        for k in 1..40 {
            b.cycle(Some(command(k, k - 1, DriveMode::Force, 0.0)));
        }
        b.drives[2].fault();
        let f = b
            .cycle(Some(command(40, 39, DriveMode::Force, 0.0)))
            .unwrap();
        assert_ne!(f.status[2] & STATUS_FAULT, 0);
        assert!(matches!(
            b.gateway.stopped(),
            Some(BusStop::DriveFault(3, _))
        ));
        let mut nan = command(41, 40, DriveMode::Force, 0.0);
        nan.force[1] = f64::NAN;
        assert!(!b.gateway.receive(&nan));
        assert!(
            !b.gateway.receive(&command(5, 4, DriveMode::Force, 0.0)),
            "old"
        );
        assert_eq!(b.gateway.stats.commands_rejected, 2);
        assert!(
            BusStop::DriveFault(3, 0x8130)
                .to_string()
                .contains("life guard")
        );
    }
}
