//! The ESC register file: the SubDevice's 8 KiB of memory as a master
//! sees it (ETG.1000.4 §6 and ETG.1000.6 §5, the register map every ESC
//! shares: ET1100 / LAN9252 datasheets, section "Register description").
//! 0x0000–0x0FFF are registers, 0x1000–0x1FFF the process RAM the
//! SyncManagers' buffers live in.
//!
//! This module only stores bytes and knows which of them a master may
//! write; what a write or read *does* (the AL state machine, the EEPROM
//! interface, the DC latch, mailbox buffer states) is the SubDevice's
//! ([`crate::esc`]).

/// Size of the ESC memory (registers and process RAM), bytes.
pub const MEMORY: usize = 0x2000;
/// Start of the process RAM.
pub const RAM_START: u16 = 0x1000;

/// ESC type (u8): 0x11, an ET1100-like ESC.
pub const TYPE: u16 = 0x0000;
/// Revision (u8).
pub const REVISION: u16 = 0x0001;
/// Build (u16).
pub const BUILD: u16 = 0x0002;
/// FMMUs supported (u8).
pub const FMMUS_SUPPORTED: u16 = 0x0004;
/// SyncManagers supported (u8).
pub const SMS_SUPPORTED: u16 = 0x0005;
/// RAM size (u8, KiB).
pub const RAM_SIZE: u16 = 0x0006;
/// Port descriptor (u8, 2 bits per port).
pub const PORT_DESCRIPTOR: u16 = 0x0007;
/// ESC features supported (u16): bit 2 DC, bit 3 64-bit DC.
pub const FEATURES: u16 = 0x0008;
/// Configured station address (u16).
pub const STATION_ADDRESS: u16 = 0x0010;
/// Configured station alias (u16, loaded from SII word 4).
pub const STATION_ALIAS: u16 = 0x0012;
/// DL control (u32): bit 24 enables alias addressing.
pub const DL_CONTROL: u16 = 0x0100;
/// DL status (u16): links, loops and communication per port.
pub const DL_STATUS: u16 = 0x0110;
/// AL control (u16).
pub const AL_CONTROL: u16 = 0x0120;
/// AL status (u16).
pub const AL_STATUS: u16 = 0x0130;
/// AL status code (u16).
pub const AL_STATUS_CODE: u16 = 0x0134;
/// PDI control (u8, from SII word 0).
pub const PDI_CONTROL: u16 = 0x0140;
/// ESC configuration (u8, from SII word 0's high byte).
pub const ESC_CONFIG: u16 = 0x0141;
/// ECAT event mask (u16).
pub const ECAT_EVENT_MASK: u16 = 0x0200;
/// AL event request (u32).
pub const AL_EVENT: u16 = 0x0220;
/// RX error counters (8 bytes).
pub const RX_ERRORS: u16 = 0x0300;
/// Watchdog divider (u16, in 40 ns units minus 2).
pub const WATCHDOG_DIVIDER: u16 = 0x0400;
/// PDI watchdog time (u16).
pub const WATCHDOG_PDI: u16 = 0x0410;
/// SyncManager (process data) watchdog time (u16, in divider units).
pub const WATCHDOG_SM: u16 = 0x0420;
/// SyncManager watchdog status (u16): bit 0 = 1 while not expired.
pub const WATCHDOG_SM_STATUS: u16 = 0x0440;
/// SyncManager watchdog expiry counter (u8).
pub const WATCHDOG_SM_COUNTER: u16 = 0x0442;
/// EEPROM configuration (u8) and PDI access state (u8).
pub const EEPROM_CONFIG: u16 = 0x0500;
/// EEPROM control/status (u16).
pub const EEPROM_CONTROL: u16 = 0x0502;
/// EEPROM address (u32, words).
pub const EEPROM_ADDRESS: u16 = 0x0504;
/// EEPROM data (8 bytes read, 2 written).
pub const EEPROM_DATA: u16 = 0x0508;
/// FMMU 0; FMMU n at `FMMU + 16 n`.
pub const FMMU: u16 = 0x0600;
/// SyncManager 0; SyncManager n at `SM + 8 n`.
pub const SM: u16 = 0x0800;
/// DC receive time, port 0 (u32); ports 1–3 follow.
pub const DC_RECEIVE_TIME_PORT0: u16 = 0x0900;
/// DC system time (u64).
pub const DC_SYSTEM_TIME: u16 = 0x0910;
/// DC receive time of the processing unit (u64).
pub const DC_RECEIVE_TIME_EPU: u16 = 0x0918;
/// DC system time offset (u64).
pub const DC_SYSTEM_TIME_OFFSET: u16 = 0x0920;
/// DC system time delay (u32).
pub const DC_SYSTEM_TIME_DELAY: u16 = 0x0928;
/// DC system time difference (u32, bit 31 sign).
pub const DC_SYSTEM_TIME_DIFFERENCE: u16 = 0x092C;
/// DC speed counter start (u16).
pub const DC_SPEED_COUNTER_START: u16 = 0x0930;
/// DC cyclic unit control (u8).
pub const DC_CYCLIC_UNIT_CONTROL: u16 = 0x0980;
/// DC activation (u8): bit 0 cyclic operation, bit 1 SYNC0, bit 2 SYNC1.
pub const DC_ACTIVATION: u16 = 0x0981;
/// DC SYNC0 status (u8).
pub const DC_SYNC0_STATUS: u16 = 0x098E;
/// DC start time of cyclic operation (u64; read: the next SYNC0).
pub const DC_START_TIME: u16 = 0x0990;
/// DC SYNC0 cycle time (u32, ns).
pub const DC_SYNC0_CYCLE: u16 = 0x09A0;
/// DC SYNC1 cycle time (u32, ns).
pub const DC_SYNC1_CYCLE: u16 = 0x09A4;

/// Number of FMMUs.
pub const FMMU_COUNT: u8 = 4;
/// Number of SyncManagers.
pub const SM_COUNT: u8 = 4;

/// The ranges a master may write (everything else is read-only: a
/// write there is accepted, counted in the working counter as an ESC
/// does, and changes nothing). End exclusive.
const WRITABLE: [(u16, u16); 19] = [
    (STATION_ADDRESS, 0x0014),
    (DL_CONTROL, 0x0104),
    (AL_CONTROL, 0x0122),
    (ECAT_EVENT_MASK, 0x0202),
    (RX_ERRORS, 0x0314),
    (WATCHDOG_DIVIDER, 0x0402),
    (WATCHDOG_PDI, 0x0412),
    (WATCHDOG_SM, 0x0422),
    (EEPROM_CONFIG, 0x0501),
    (EEPROM_CONTROL, 0x050C),
    (FMMU, 0x0640),
    (SM, 0x0820),
    (DC_RECEIVE_TIME_PORT0, 0x0904),
    (DC_SYSTEM_TIME, 0x0918),
    (DC_SYSTEM_TIME_OFFSET, 0x092C),
    (DC_SPEED_COUNTER_START, 0x0936),
    (DC_CYCLIC_UNIT_CONTROL, 0x0984),
    (DC_START_TIME, 0x09A8),
    (RAM_START, MEMORY as u16),
];

/// Whether the master may write the byte at `address` (SyncManager status
/// bytes, offset 5 of each SM, are the ESC's).
#[must_use]
pub fn writable(address: u16) -> bool {
    if (SM..SM + 8 * u16::from(SM_COUNT)).contains(&address) && (address - SM) % 8 == 5 {
        return false;
    }
    WRITABLE.iter().any(|&(a, b)| (a..b).contains(&address))
}

/// The ESC memory.
#[derive(Clone)]
pub struct RegisterFile {
    bytes: [u8; MEMORY],
}

impl core::fmt::Debug for RegisterFile {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("RegisterFile").finish_non_exhaustive()
    }
}

impl Default for RegisterFile {
    fn default() -> Self {
        Self { bytes: [0; MEMORY] }
    }
}

impl RegisterFile {
    /// The bytes `[address, address + len)`, or `None` outside the memory.
    #[must_use]
    pub fn slice(&self, address: u16, len: usize) -> Option<&[u8]> {
        self.bytes
            .get(usize::from(address)..usize::from(address).checked_add(len)?)
    }

    /// The bytes `[address, address + len)` to change, or `None` outside.
    pub fn slice_mut(&mut self, address: u16, len: usize) -> Option<&mut [u8]> {
        self.bytes
            .get_mut(usize::from(address)..usize::from(address).checked_add(len)?)
    }

    /// One byte (0 outside the memory).
    #[must_use]
    pub fn u8(&self, address: u16) -> u8 {
        self.bytes.get(usize::from(address)).copied().unwrap_or(0)
    }

    /// A little-endian u16 (0 outside).
    #[must_use]
    pub fn u16(&self, address: u16) -> u16 {
        self.slice(address, 2)
            .map_or(0, |b| u16::from_le_bytes([b[0], b[1]]))
    }

    /// A little-endian u32 (0 outside).
    #[must_use]
    pub fn u32(&self, address: u16) -> u32 {
        self.slice(address, 4)
            .map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// A little-endian u64 (0 outside).
    #[must_use]
    pub fn u64(&self, address: u16) -> u64 {
        let mut v = [0u8; 8];
        if let Some(b) = self.slice(address, 8) {
            v.copy_from_slice(b);
        }
        u64::from_le_bytes(v)
    }

    /// Stores bytes (ignored outside the memory).
    pub fn set(&mut self, address: u16, data: &[u8]) {
        if let Some(b) = self.slice_mut(address, data.len()) {
            b.copy_from_slice(data);
        }
    }

    /// Stores a u8.
    pub fn set_u8(&mut self, address: u16, v: u8) {
        self.set(address, &[v]);
    }

    /// Stores a little-endian u16.
    pub fn set_u16(&mut self, address: u16, v: u16) {
        self.set(address, &v.to_le_bytes());
    }

    /// Stores a little-endian u32.
    pub fn set_u32(&mut self, address: u16, v: u32) {
        self.set(address, &v.to_le_bytes());
    }

    /// Stores a little-endian u64.
    pub fn set_u64(&mut self, address: u16, v: u64) {
        self.set(address, &v.to_le_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_and_status_are_read_only() {
        for a in [
            TYPE,
            FEATURES,
            DL_STATUS,
            AL_STATUS,
            AL_STATUS_CODE,
            SM + 5,
            SM + 13,
        ] {
            assert!(!writable(a), "{a:#06x}");
        }
        for a in [
            STATION_ADDRESS,
            AL_CONTROL,
            SM + 4,
            SM + 6,
            FMMU,
            DC_SYNC0_CYCLE,
            0x1FFF,
        ] {
            assert!(writable(a), "{a:#06x}");
        }
    }

    #[test]
    fn access_outside_is_none_not_a_panic() {
        let mut r = RegisterFile::default();
        assert!(r.slice(0x1FFF, 2).is_none());
        r.set(0x1FFF, &[1, 2]);
        assert_eq!(r.u16(0x1FFF), 0);
        r.set_u16(0x0010, 0x1001);
        assert_eq!(r.u16(0x0010), 0x1001);
    }
}
