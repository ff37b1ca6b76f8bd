//! The CiA 402 power state machine (IEC 61800-7-201 §6.3, "PDS FSA"): the
//! states, the statusword that shows them (0x6041), the commands of the
//! controlword (0x6040) and the standard's table of transitions 0–16.
//!
//! | # | from | to | event |
//! |---|---|---|---|
//! | 0 | start | not ready to switch on | power on (automatic) |
//! | 1 | not ready to switch on | switch on disabled | self-test done (automatic) |
//! | 2 | switch on disabled | ready to switch on | shutdown |
//! | 3 | ready to switch on | switched on | switch on |
//! | 4 | switched on | operation enabled | enable operation |
//! | 5 | operation enabled | switched on | disable operation |
//! | 6 | switched on | ready to switch on | shutdown |
//! | 7 | ready to switch on | switch on disabled | quick stop or disable voltage |
//! | 8 | operation enabled | ready to switch on | shutdown |
//! | 9 | operation enabled | switch on disabled | disable voltage |
//! | 10 | switched on | switch on disabled | quick stop or disable voltage |
//! | 11 | operation enabled | quick stop active | quick stop |
//! | 12 | quick stop active | switch on disabled | disable voltage, or automatic (quick stop option code 0–4) |
//! | 13 | any | fault reaction active | fault |
//! | 14 | fault reaction active | fault | automatic |
//! | 15 | fault | switch on disabled | fault reset (rising edge of bit 7) |
//! | 16 | quick stop active | operation enabled | enable operation (option code 5–8) |
//!
//! One transition per evaluation (per SYNC0 cycle): "switch on + enable
//! operation" from ready to switch on takes 3, then 4 one cycle later.

/// A state of the power drive system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Not ready to switch on (self-test).
    NotReadyToSwitchOn,
    /// Switch on disabled.
    SwitchOnDisabled,
    /// Ready to switch on.
    ReadyToSwitchOn,
    /// Switched on.
    SwitchedOn,
    /// Operation enabled: the only state in which torque acts.
    OperationEnabled,
    /// Quick stop active.
    QuickStopActive,
    /// Fault reaction active.
    FaultReactionActive,
    /// Fault.
    Fault,
}

/// Statusword bits (0x6041).
pub mod status {
    /// Ready to switch on.
    pub const READY_TO_SWITCH_ON: u16 = 1 << 0;
    /// Switched on.
    pub const SWITCHED_ON: u16 = 1 << 1;
    /// Operation enabled.
    pub const OPERATION_ENABLED: u16 = 1 << 2;
    /// Fault.
    pub const FAULT: u16 = 1 << 3;
    /// Voltage enabled.
    pub const VOLTAGE_ENABLED: u16 = 1 << 4;
    /// Quick stop (0: active).
    pub const QUICK_STOP: u16 = 1 << 5;
    /// Switch on disabled.
    pub const SWITCH_ON_DISABLED: u16 = 1 << 6;
    /// Remote (the controlword is obeyed).
    pub const REMOTE: u16 = 1 << 9;
    /// Internal limit active (the target torque was saturated).
    pub const INTERNAL_LIMIT: u16 = 1 << 11;
}

/// A command of the controlword (IEC 61800-7-201 Table 30).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// `0xxx x110`.
    Shutdown,
    /// `0xxx 0111` (also "disable operation").
    SwitchOn,
    /// `0xxx 1111`.
    EnableOperation,
    /// `0xxx xx0x`.
    DisableVoltage,
    /// `0xxx x01x`.
    QuickStop,
}

/// Decodes bits 0–3 of a controlword.
#[must_use]
pub const fn command(controlword: u16) -> Command {
    let so = controlword & 1 != 0;
    let ev = controlword & 2 != 0;
    let qs = controlword & 4 != 0;
    let eo = controlword & 8 != 0;
    match (ev, qs, so, eo) {
        (false, _, _, _) => Command::DisableVoltage,
        (true, false, _, _) => Command::QuickStop,
        (true, true, false, _) => Command::Shutdown,
        (true, true, true, false) => Command::SwitchOn,
        (true, true, true, true) => Command::EnableOperation,
    }
}

/// The state machine: its state and the last controlword (for the fault
/// reset's rising edge).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PowerStateMachine {
    state: State,
    last_controlword: u16,
}

impl Default for PowerStateMachine {
    /// Transition 0: powered on, not ready to switch on.
    fn default() -> Self {
        Self {
            state: State::NotReadyToSwitchOn,
            last_controlword: 0,
        }
    }
}

impl PowerStateMachine {
    /// The state.
    #[must_use]
    pub const fn state(&self) -> State {
        self.state
    }

    /// The statusword of the state (bits 0–6, remote set).
    #[must_use]
    pub const fn statusword(&self) -> u16 {
        use status::{
            FAULT, OPERATION_ENABLED as OE, QUICK_STOP as QS, READY_TO_SWITCH_ON as RTSO, REMOTE,
            SWITCH_ON_DISABLED as SOD, SWITCHED_ON as SO, VOLTAGE_ENABLED as VE,
        };
        match self.state {
            State::NotReadyToSwitchOn => 0,
            State::SwitchOnDisabled => REMOTE | VE | SOD,
            State::ReadyToSwitchOn => REMOTE | VE | QS | RTSO,
            State::SwitchedOn => REMOTE | VE | QS | RTSO | SO,
            State::OperationEnabled => REMOTE | VE | QS | RTSO | SO | OE,
            State::QuickStopActive => REMOTE | VE | RTSO | SO | OE,
            State::FaultReactionActive => REMOTE | VE | RTSO | SO | OE | FAULT,
            State::Fault => REMOTE | VE | FAULT,
        }
    }

    /// Transition 13: a fault (from any state but the fault states).
    pub fn fault(&mut self) -> Option<u8> {
        match self.state {
            State::FaultReactionActive | State::Fault => None,
            _ => {
                self.state = State::FaultReactionActive;
                Some(13)
            }
        }
    }

    /// Evaluates the controlword once (one SYNC0 cycle) with the quick
    /// stop option code `quick_stop_option` (0x605A); returns the number
    /// of the transition taken, if any.
    pub fn step(&mut self, controlword: u16, quick_stop_option: i16) -> Option<u8> {
        let reset_edge = controlword & 0x80 != 0 && self.last_controlword & 0x80 == 0;
        self.last_controlword = controlword;
        let c = command(controlword);
        let stays_in_quick_stop = (5..=8).contains(&quick_stop_option);
        let (to, transition) = match (self.state, c) {
            (State::NotReadyToSwitchOn, _) => (State::SwitchOnDisabled, 1),
            (State::FaultReactionActive, _) => (State::Fault, 14),
            (State::Fault, _) if reset_edge => (State::SwitchOnDisabled, 15),
            (State::Fault, _) => return None,
            (State::SwitchOnDisabled, Command::Shutdown) => (State::ReadyToSwitchOn, 2),
            (State::ReadyToSwitchOn, Command::SwitchOn | Command::EnableOperation) => {
                (State::SwitchedOn, 3)
            }
            (State::ReadyToSwitchOn, Command::QuickStop | Command::DisableVoltage) => {
                (State::SwitchOnDisabled, 7)
            }
            (State::SwitchedOn, Command::EnableOperation) => (State::OperationEnabled, 4),
            (State::SwitchedOn, Command::Shutdown) => (State::ReadyToSwitchOn, 6),
            (State::SwitchedOn, Command::QuickStop | Command::DisableVoltage) => {
                (State::SwitchOnDisabled, 10)
            }
            (State::OperationEnabled, Command::SwitchOn) => (State::SwitchedOn, 5),
            (State::OperationEnabled, Command::Shutdown) => (State::ReadyToSwitchOn, 8),
            (State::OperationEnabled, Command::DisableVoltage) => (State::SwitchOnDisabled, 9),
            (State::OperationEnabled, Command::QuickStop) => (State::QuickStopActive, 11),
            (State::QuickStopActive, Command::DisableVoltage) => (State::SwitchOnDisabled, 12),
            (State::QuickStopActive, _) if !stays_in_quick_stop => (State::SwitchOnDisabled, 12),
            (State::QuickStopActive, Command::EnableOperation) => (State::OperationEnabled, 16),
            _ => return None,
        };
        self.state = to;
        Some(transition)
    }
}

/// The state a statusword shows (IEC 61800-7-201 Table 32: bits 0–3,
/// 5 and 6 under the masks `0x4F` and `0x6F`); `None` for a pattern the
/// table does not define. The master's half of [`PowerStateMachine::statusword`].
#[must_use]
pub const fn state_of(statusword: u16) -> Option<State> {
    Some(match (statusword & 0x4F, statusword & 0x6F) {
        (0x00, _) => State::NotReadyToSwitchOn,
        (0x40, _) => State::SwitchOnDisabled,
        (_, 0x21) => State::ReadyToSwitchOn,
        (_, 0x23) => State::SwitchedOn,
        (_, 0x27) => State::OperationEnabled,
        (_, 0x07) => State::QuickStopActive,
        (0x0F, _) => State::FaultReactionActive,
        (0x08, _) => State::Fault,
        _ => return None,
    })
}

/// What a master wants of a drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Goal {
    /// Power off, brake closed ("disable voltage": transitions 7, 9, 10, 12).
    Disabled,
    /// Operation enabled (transitions 2, 3, 4 in turn; from quick stop
    /// active through switch on disabled).
    Enabled,
    /// Leave operation enabled to switched on ("disable operation",
    /// transition 5): the drive holds its last torque until its brake has
    /// closed.
    SwitchedOn,
    /// Quick stop (transition 11; 0x605A says how the drive stops).
    QuickStop,
}

/// Controlword "disable voltage".
pub const CONTROL_DISABLE_VOLTAGE: u16 = 0x00;
/// Controlword "quick stop".
pub const CONTROL_QUICK_STOP: u16 = 0x02;
/// Controlword "shutdown".
pub const CONTROL_SHUTDOWN: u16 = 0x06;
/// Controlword "switch on" (also "disable operation").
pub const CONTROL_SWITCH_ON: u16 = 0x07;
/// Controlword "enable operation".
pub const CONTROL_ENABLE_OPERATION: u16 = 0x0F;

/// The controlword that moves a drive in `state` one transition towards
/// `goal` (a master sends it every cycle; the drive takes one transition
/// per cycle). A drive in fault stays there ("disable voltage"): a fault
/// reset is an operator's decision, never automatic.
#[must_use]
pub const fn controlword_towards(state: State, goal: Goal) -> u16 {
    match (goal, state) {
        (_, State::Fault | State::FaultReactionActive | State::NotReadyToSwitchOn)
        | (Goal::Disabled, _) => CONTROL_DISABLE_VOLTAGE,
        (Goal::QuickStop, State::OperationEnabled | State::QuickStopActive) => CONTROL_QUICK_STOP,
        (Goal::QuickStop, _) => CONTROL_DISABLE_VOLTAGE,
        (Goal::Enabled | Goal::SwitchedOn, State::SwitchOnDisabled) => CONTROL_SHUTDOWN,
        (Goal::Enabled | Goal::SwitchedOn, State::QuickStopActive) => CONTROL_DISABLE_VOLTAGE,
        (Goal::SwitchedOn, _) => CONTROL_SWITCH_ON,
        (Goal::Enabled, State::ReadyToSwitchOn) => CONTROL_SWITCH_ON,
        (Goal::Enabled, State::SwitchedOn | State::OperationEnabled) => CONTROL_ENABLE_OPERATION,
    }
}

/// The name of a CiA 402 / CiA 301 error code (0x603F), for the
/// operator: the codes this ring and common servo drives report, else the
/// code's class (its high byte, CiA 301 Table 21).
#[must_use]
pub const fn error_name(code: u16) -> &'static str {
    match code {
        0x0000 => "no error",
        0x2310 => "continuous over-current",
        0x2320 => "short circuit at the motor side",
        0x3210 => "DC link over-voltage",
        0x3220 => "DC link under-voltage",
        0x4210 => "excess temperature, device",
        0x4310 => "excess temperature, drive",
        0x5000 => "device hardware (the plant failed)",
        0x5530 => "data storage (EEPROM)",
        0x7121 => "motor blocked",
        0x7305 => "incremental sensor 1 fault",
        0x8130 => "life guard or heartbeat error (process data lost: SyncManager watchdog)",
        0x8400 => "velocity speed controller",
        0x8611 => "following error",
        0xFF00..=0xFFFF => "device specific",
        _ => match code >> 8 {
            0x10 => "generic error",
            0x20..=0x23 => "current",
            0x30..=0x33 => "voltage",
            0x40..=0x43 => "temperature",
            0x50 => "device hardware",
            0x60..=0x63 => "device software",
            0x70..=0x73 => "additional modules",
            0x80..=0x86 => "monitoring",
            0x90 => "external error",
            _ => "unknown",
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHUTDOWN: u16 = 0x06;
    const SWITCH_ON: u16 = 0x07;
    const ENABLE: u16 = 0x0F;
    const DISABLE_VOLTAGE: u16 = 0x00;
    const QUICK_STOP: u16 = 0x02;

    /// The standard's statusword patterns (IEC 61800-7-201 Table 32),
    /// written out independently of `statusword`.
    fn pattern(state: State) -> (u16, u16) {
        match state {
            State::NotReadyToSwitchOn => (0x4F, 0x00),
            State::SwitchOnDisabled => (0x4F, 0x40),
            State::ReadyToSwitchOn => (0x6F, 0x21),
            State::SwitchedOn => (0x6F, 0x23),
            State::OperationEnabled => (0x6F, 0x27),
            State::QuickStopActive => (0x6F, 0x07),
            State::FaultReactionActive => (0x4F, 0x0F),
            State::Fault => (0x4F, 0x08),
        }
    }

    fn at(state: State) -> PowerStateMachine {
        PowerStateMachine {
            state,
            last_controlword: 0,
        }
    }

    #[test]
    fn the_master_reads_every_state_from_its_statusword() {
        use State::*;
        let all = [
            NotReadyToSwitchOn,
            SwitchOnDisabled,
            ReadyToSwitchOn,
            SwitchedOn,
            OperationEnabled,
            QuickStopActive,
            FaultReactionActive,
            Fault,
        ];
        for state in all {
            let (mask, value) = pattern(state);
            // With every bit outside the mask set or clear.
            for extra in [0u16, !mask] {
                let sw = value | extra & !mask;
                assert_eq!(state_of(sw), Some(state), "{sw:#06x}");
            }
            assert_eq!(state_of(at(state).statusword()), Some(state));
        }
        assert_eq!(state_of(0x01), None);
    }

    #[test]
    fn the_master_drives_the_drive_side_state_machine_to_each_goal() {
        use State::*;
        let starts = [
            SwitchOnDisabled,
            ReadyToSwitchOn,
            SwitchedOn,
            OperationEnabled,
            QuickStopActive,
        ];
        // (goal, where it ends, most cycles)
        let goals = [
            (Goal::Enabled, OperationEnabled, 4),
            (Goal::SwitchedOn, SwitchedOn, 3),
            (Goal::Disabled, SwitchOnDisabled, 1),
        ];
        let mut checked = 0;
        for start in starts {
            for (goal, end, most) in goals {
                // Quick stop option 6: stay in quick stop active.
                let mut drive = at(start);
                let mut cycles = 0;
                while state_of(drive.statusword()) != Some(end) {
                    let cw = controlword_towards(state_of(drive.statusword()).unwrap(), goal);
                    drive.step(cw, 6);
                    cycles += 1;
                    assert!(cycles <= most, "{start:?} → {goal:?}: {:?}", drive.state());
                }
                checked += 1;
            }
            let mut drive = at(start);
            let cw = controlword_towards(start, Goal::QuickStop);
            drive.step(cw, 6);
            let expect = if matches!(start, OperationEnabled | QuickStopActive) {
                QuickStopActive
            } else {
                SwitchOnDisabled
            };
            assert_eq!(drive.state(), expect, "{start:?} → quick stop");
        }
        assert_eq!(checked, 15);
        // A fault is never reset by the master.
        for goal in [Goal::Enabled, Goal::SwitchedOn, Goal::QuickStop] {
            let mut drive = at(Fault);
            drive.step(controlword_towards(Fault, goal), 6);
            assert_eq!(drive.state(), Fault);
        }
        assert_eq!(error_name(0x8130).split(' ').next(), Some("life"));
        assert_eq!(error_name(0x2311), "current");
    }

    #[test]
    fn every_transition_of_the_table() {
        use State::*;
        // (from, controlword, quick stop option, transition, to)
        let table: [(State, u16, i16, u8, State); 18] = [
            (NotReadyToSwitchOn, 0, 6, 1, SwitchOnDisabled),
            (SwitchOnDisabled, SHUTDOWN, 6, 2, ReadyToSwitchOn),
            (ReadyToSwitchOn, SWITCH_ON, 6, 3, SwitchedOn),
            (SwitchedOn, ENABLE, 6, 4, OperationEnabled),
            (OperationEnabled, SWITCH_ON, 6, 5, SwitchedOn),
            (SwitchedOn, SHUTDOWN, 6, 6, ReadyToSwitchOn),
            (ReadyToSwitchOn, QUICK_STOP, 6, 7, SwitchOnDisabled),
            (ReadyToSwitchOn, DISABLE_VOLTAGE, 6, 7, SwitchOnDisabled),
            (OperationEnabled, SHUTDOWN, 6, 8, ReadyToSwitchOn),
            (OperationEnabled, DISABLE_VOLTAGE, 6, 9, SwitchOnDisabled),
            (SwitchedOn, QUICK_STOP, 6, 10, SwitchOnDisabled),
            (SwitchedOn, DISABLE_VOLTAGE, 6, 10, SwitchOnDisabled),
            (OperationEnabled, QUICK_STOP, 6, 11, QuickStopActive),
            (QuickStopActive, DISABLE_VOLTAGE, 6, 12, SwitchOnDisabled),
            (QuickStopActive, QUICK_STOP, 2, 12, SwitchOnDisabled),
            (FaultReactionActive, ENABLE, 6, 14, Fault),
            (Fault, 0x80, 6, 15, SwitchOnDisabled),
            (QuickStopActive, ENABLE, 6, 16, OperationEnabled),
        ];
        for (from, cw, option, transition, to) in table {
            let mut m = at(from);
            assert_eq!(m.step(cw, option), Some(transition), "{from:?} {cw:#x}");
            assert_eq!(m.state(), to);
            let (mask, value) = pattern(to);
            assert_eq!(m.statusword() & mask, value, "{to:?}");
        }
        // 0: power on; 13: a fault from every non-fault state.
        assert_eq!(PowerStateMachine::default().state(), NotReadyToSwitchOn);
        for from in [
            NotReadyToSwitchOn,
            SwitchOnDisabled,
            ReadyToSwitchOn,
            SwitchedOn,
            OperationEnabled,
            QuickStopActive,
        ] {
            let mut m = at(from);
            assert_eq!(m.fault(), Some(13));
            assert_eq!(m.state(), FaultReactionActive);
        }
        assert_eq!(at(Fault).fault(), None);
    }

    #[test]
    fn commands_that_do_not_apply_change_nothing() {
        use State::*;
        for (from, cw) in [
            (SwitchOnDisabled, ENABLE),
            (SwitchOnDisabled, SWITCH_ON),
            (ReadyToSwitchOn, SHUTDOWN),
            (SwitchedOn, SWITCH_ON),
            (OperationEnabled, ENABLE),
            (QuickStopActive, QUICK_STOP),
        ] {
            let mut m = at(from);
            assert_eq!(m.step(cw, 6), None, "{from:?} {cw:#x}");
            assert_eq!(m.state(), from);
        }
        // A held fault-reset bit is no edge.
        let mut m = at(Fault);
        m.last_controlword = 0x80;
        assert_eq!(m.step(0x80, 6), None);
        assert_eq!(m.step(0x00, 6), None);
        assert_eq!(m.step(0x80, 6), Some(15));
    }
}
