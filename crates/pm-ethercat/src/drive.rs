//! The CiA 402 drive behind each SubDevice (IEC 61800-7-201, ETG.6010):
//! at every SYNC0 it latches its outputs, runs the power state machine
//! ([`crate::cia402`]), turns the target torque into a limb force through
//! the datasheet ([`crate::datasheet`]), and samples its inputs.
//!
//! ## What the drive obeys
//! Only process data in Op: outside Op its controlword counts as 0
//! ("disable voltage"), so a drive that was enabled drops to switch on
//! disabled and brakes when its SubDevice leaves Op. Mode 10 (cyclic
//! synchronous torque) is the only mode of operation (0x6502 bit 9); in
//! another mode an enabled drive produces no torque and holds its brake.
//!
//! ## Torque and brake
//! In operation enabled, after the holding brake's release delay, the
//! target torque (0x6071, ‰ of the rated torque 0x6076) saturated at the
//! max torque (0x6072, setting statusword bit 11) is the motor torque,
//! and the limb force is `force_from_permille` of it: quantised to one
//! per-mille step by construction (the object is an integer). Leaving
//! operation enabled, the torque last applied acts until the brake's
//! engage delay has passed; then the drive is braked. A drive braked (or
//! not yet released) freezes the whole plant, as in the iceoryx2 emulator.
//!
//! ## Faults
//! The SyncManager watchdog's expiry (no process data; 0x603F = 0x8130)
//! or a plant failure (0x603F = 0x5000) is transition 13; fault reset
//! (transition 15) clears 0x603F.

use crate::cia402::{PowerStateMachine, State, status};
use crate::datasheet::DriveDatasheet;
use crate::esc::{AlState, SubDevice};
use pm_core::Real;

/// Error code of a lost process-data stream (CiA 301: life guard /
/// heartbeat error, the nearest standard code).
pub const ERROR_WATCHDOG: u16 = 0x8130;
/// Error code of a plant failure (device hardware).
pub const ERROR_PLANT: u16 = 0x5000;

/// What a drive does to its limb over the next cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    /// Limb force (N) of the applied torque.
    pub force: Real,
    /// The holding brake is closed (or not yet open).
    pub braked: bool,
}

/// What the drive's sensors report at a SYNC0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensors {
    /// Limb length (m).
    pub length: Real,
    /// Limb rate (m/s).
    pub rate: Real,
    /// The drive's actual force (N), reported as torque.
    pub drive_force: Real,
    /// The limb's load cell (N).
    pub limb_force: Real,
}

/// One drive.
#[derive(Debug, Clone)]
pub struct Drive {
    datasheet: DriveDatasheet,
    fsa: PowerStateMachine,
    enabled_at: Option<u64>,
    disabled_at: Option<u64>,
    torque: i16,
    limited: bool,
    error: u16,
    last_transition: Option<u8>,
}

impl Drive {
    /// A drive with datasheet `datasheet`, powered on (transition 0).
    #[must_use]
    pub fn new(datasheet: DriveDatasheet) -> Self {
        Self {
            datasheet,
            fsa: PowerStateMachine::default(),
            enabled_at: None,
            disabled_at: None,
            torque: 0,
            limited: false,
            error: 0,
            last_transition: None,
        }
    }

    /// The power state.
    #[must_use]
    pub fn state(&self) -> State {
        self.fsa.state()
    }

    /// The transition the last SYNC0 took, if any.
    #[must_use]
    pub fn last_transition(&self) -> Option<u8> {
        self.last_transition
    }

    /// A fault (transition 13) with CiA 301 error code `code`.
    pub fn fault(&mut self, code: u16) {
        if self.fsa.fault().is_some() {
            self.error = code;
        }
    }

    /// SYNC0 at local time `now` (ns): latches the outputs of `esc`, runs
    /// the state machine, and returns what acts on the limb until the
    /// next SYNC0.
    pub fn latch(&mut self, esc: &mut SubDevice, now: u64) -> Actuation {
        let op = esc.al_state() == AlState::Op;
        if op && let Some(out) = esc.outputs() {
            let mut buffer = [0u8; crate::coe::MAX_PDO_BYTES];
            let n = out.len().min(buffer.len());
            buffer[..n].copy_from_slice(&out[..n]);
            esc.od.unpack_outputs(&buffer[..n]);
        }
        let controlword = if op {
            esc.od.value(0x6040, 0) as u16
        } else {
            0
        };
        let quick_stop = esc.od.value(0x605A, 0) as u16 as i16;
        let before = self.fsa.state();
        self.last_transition = self.fsa.step(controlword, quick_stop);
        let after = self.fsa.state();
        if after == State::SwitchOnDisabled && before == State::Fault {
            self.error = 0;
        }
        if after == State::OperationEnabled && before != State::OperationEnabled {
            self.enabled_at = Some(now);
            self.disabled_at = None;
        }
        if after != State::OperationEnabled && before == State::OperationEnabled {
            self.enabled_at = None;
            self.disabled_at = Some(now);
        }
        let mode = esc.od.value(0x6060, 0) as u8 as i8;
        let ms = 1_000_000u64;
        let released = self.enabled_at.is_some_and(|t| {
            now.saturating_sub(t) >= u64::from(self.datasheet.brake_release_delay_ms) * ms
        });
        let engaging = self.disabled_at.is_some_and(|t| {
            now.saturating_sub(t) < u64::from(self.datasheet.brake_engage_delay_ms) * ms
        });
        let torque_on = after == State::OperationEnabled && mode == 10 && released;
        if torque_on {
            let max = self.datasheet.max_torque_permille.min(i16::MAX as u16) as i16;
            let target = esc.od.value(0x6071, 0) as u16 as i16;
            self.torque = target.clamp(-max, max);
            self.limited = target != self.torque;
        } else if !engaging {
            self.torque = 0;
            self.limited = false;
        }
        Actuation {
            force: self.datasheet.force_from_permille(self.torque),
            braked: !(torque_on || (engaging && self.disabled_at.is_some())),
        }
    }

    /// Samples `sensors` into the inputs (statusword, position, velocity,
    /// torque, mode display, limb force, error code) of `esc`; `braked`:
    /// the limb is locked (velocity and torque read 0).
    pub fn sample(&mut self, esc: &mut SubDevice, sensors: &Sensors, braked: bool) {
        let d = &self.datasheet;
        let mut sw = self.fsa.statusword();
        if self.limited {
            sw |= status::INTERNAL_LIMIT;
        }
        let mode = esc.od.value(0x6060, 0) as u8 as i8;
        let (velocity, torque) = if braked {
            (0, 0)
        } else {
            (
                d.velocity_from_rate(sensors.rate),
                d.permille_from_force(sensors.drive_force),
            )
        };
        let od = &mut esc.od;
        od.set_value(0x6041, 0, u32::from(sw));
        od.set_value(0x6061, 0, u32::from(mode as u8));
        od.set_value(0x6064, 0, d.increments_from_length(sensors.length) as u32);
        od.set_value(0x606C, 0, velocity as u32);
        od.set_value(0x6077, 0, u32::from(torque as u16));
        let millinewton = (sensors.limb_force * 1000.0).round();
        let mn = if millinewton.is_finite() {
            millinewton.clamp(Real::from(i32::MIN), Real::from(i32::MAX)) as i32
        } else {
            0
        };
        od.set_value(crate::coe::LIMB_FORCE, 0, mn as u32);
        od.set_value(0x603F, 0, u32::from(self.error));
        esc.write_inputs();
    }
}
