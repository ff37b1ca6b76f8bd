//! The SII EEPROM: its image (ETG.1000.6 §5.4, ETG.2010 "SII") and the
//! EEPROM interface at 0x0500–0x050F through which a master reads it.
//!
//! ## The image
//! Words 0x0000–0x0007: the ESC configuration area (PDI control, sync
//! impulse length, station alias, CRC-8 checksum); 0x0008–0x000F: the
//! identity (vendor ID, product code, revision, serial number);
//! 0x0018–0x001C: the standard mailbox (receive SM0 at 0x1000, send SM1
//! at 0x1080, 128 bytes each; protocols: CoE); 0x003E–0x003F: size and
//! version; from 0x0040 the categories Strings (10), General (30), FMMU
//! (40), SyncManager (41), TxPDO (50), RxPDO (51), then the end marker
//! 0xFFFF.
//!
//! The General category clears the complete-access bit (CoE details
//! 0x0D: SDO, PDO assign, PDO configuration), so a master such as SOEM
//! reads the PDO configuration subindex by subindex; the ring does not
//! serve complete access.
//!
//! ## The interface
//! A write of a command to 0x0502 runs it at once (the busy bit is never
//! seen set): *read* fills the 8 data bytes at 0x0508 from the word
//! address at 0x0504 (bit 6 of the status says 8 bytes), *write* stores
//! the word at 0x0508 if the write-enable bit is set (in RAM only: the
//! image is rebuilt at each start), *reload* reloads the configuration
//! area. A command the ESC does not know sets the command-error bit (13).

use crate::coe::{PdoEntry, RX_PDO, TX_PDO};
use crate::registers::{self, RegisterFile};

/// Image size (bytes): 2 KiB, a 16 kbit EEPROM.
pub const SII_BYTES: usize = 2048;
/// Standard receive mailbox (SM0, master → SubDevice): start.
pub const MAILBOX_OUT_START: u16 = 0x1000;
/// Standard send mailbox (SM1, SubDevice → master): start.
pub const MAILBOX_IN_START: u16 = 0x1080;
/// Both mailboxes' size (bytes).
pub const MAILBOX_SIZE: u16 = 128;
/// Outputs buffer (SM2) start.
pub const OUTPUTS_START: u16 = 0x1100;
/// Inputs buffer (SM3) start.
pub const INPUTS_START: u16 = 0x1180;
/// SyncManager control bytes (ETG.1000.4 Table 58): mailbox write, mailbox
/// read, buffered write with watchdog, buffered read.
pub const SM_CONTROL: [u8; 4] = [0x26, 0x22, 0x64, 0x20];
/// Sync impulse length (SII word 2, in 10 ns): 10 µs.
const SYNC_IMPULSE: u16 = 1000;
/// PDI control (SII word 0, low byte): 0x05, SPI.
pub const PDI_TYPE: u8 = 0x05;
/// CoE details of the General category: SDO (bit 0), PDO assign (bit 2),
/// PDO configuration (bit 3); no SDO information, no complete access.
pub const COE_DETAILS: u8 = 0x0D;

/// The strings of the Strings category, by index (1-based on the wire).
const STRINGS: [&str; 14] = [
    "",          // 1: the device name, the same for the four (order index: what masters show)
    "PM drives", // 2: group
    "PM CiA 402 servo drive, cyclic synchronous torque (emulated)", // 3: long name
    "Outputs",   // 4
    "Inputs",    // 5
    "Controlword", // 6
    "Target torque", // 7
    "Modes of operation", // 8
    "Statusword", // 9
    "Position actual value", // 10
    "Velocity actual value", // 11
    "Torque actual value", // 12
    "Modes of operation display", // 13
    "Limb force", // 14
];

/// The SII string index of a PDO entry's name (0: none).
fn entry_name(index: u16) -> u8 {
    match index {
        0x6040 => 6,
        0x6071 => 7,
        0x6060 => 8,
        0x6041 => 9,
        0x6064 => 10,
        0x606C => 11,
        0x6077 => 12,
        0x6061 => 13,
        crate::coe::LIMB_FORCE => 14,
        _ => 0,
    }
}

/// What the image says about one SubDevice.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SiiIdentity<'a> {
    /// Vendor ID.
    pub vendor_id: u32,
    /// Product code.
    pub product_code: u32,
    /// Revision.
    pub revision: u32,
    /// Serial number.
    pub serial: u32,
    /// Device name (string 1).
    pub name: &'a str,
    /// Configured station alias (word 4).
    pub alias: u16,
}

/// An SII image.
#[derive(Clone)]
pub struct Sii {
    image: [u8; SII_BYTES],
}

impl core::fmt::Debug for Sii {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Sii").finish_non_exhaustive()
    }
}

/// CRC-8 of the configuration area (ETG.1000.6: polynomial x⁸+x²+x+1,
/// start 0xFF, over words 0–6).
#[must_use]
pub fn crc8(bytes: &[u8]) -> u8 {
    let mut crc: u8 = 0xFF;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

struct Writer {
    image: [u8; SII_BYTES],
    at: usize,
}

impl Writer {
    fn byte(&mut self, b: u8) {
        if let Some(x) = self.image.get_mut(self.at) {
            *x = b;
        }
        self.at += 1;
    }
    fn word(&mut self, w: u16) {
        for b in w.to_le_bytes() {
            self.byte(b);
        }
    }
    fn pad(&mut self) {
        if self.at % 2 == 1 {
            self.byte(0);
        }
    }
    /// Starts a category; returns where its word length goes.
    fn category(&mut self, kind: u16) -> usize {
        self.word(kind);
        let at = self.at;
        self.word(0);
        at
    }
    fn close(&mut self, length_at: usize) {
        self.pad();
        let words = ((self.at - length_at - 2) / 2) as u16;
        for (i, b) in words.to_le_bytes().into_iter().enumerate() {
            if let Some(x) = self.image.get_mut(length_at + i) {
                *x = b;
            }
        }
    }
}

fn pdo_category(w: &mut Writer, kind: u16, index: u16, sm: u8, name: u8, entries: &[PdoEntry]) {
    let at = w.category(kind);
    w.word(index);
    w.byte(entries.len() as u8);
    w.byte(sm);
    w.byte(0); // DC sync
    w.byte(name);
    w.word(0); // flags
    for e in entries {
        w.word(e.index);
        w.byte(e.subindex);
        w.byte(entry_name(e.index));
        w.byte(e.data_type);
        w.byte(e.bits);
        w.word(0);
    }
    w.close(at);
}

impl Sii {
    /// The image of one drive: `identity`, the default PDO mapping
    /// ([`RX_PDO`], [`TX_PDO`]) and the SyncManagers sized for it.
    #[must_use]
    pub fn new(identity: &SiiIdentity<'_>) -> Self {
        let mut w = Writer {
            image: [0xFF; SII_BYTES],
            at: 0,
        };
        // Configuration area.
        w.word(u16::from(PDI_TYPE));
        w.word(0); // PDI configuration
        w.word(SYNC_IMPULSE);
        w.word(0); // extended PDI configuration
        w.word(identity.alias);
        w.word(0);
        w.word(0);
        let crc = crc8(&w.image[..14]);
        w.word(u16::from(crc));
        // Identity.
        for v in [
            identity.vendor_id,
            identity.product_code,
            identity.revision,
            identity.serial,
        ] {
            w.word(v as u16);
            w.word((v >> 16) as u16);
        }
        // Delays and bootstrap mailbox (none).
        for _ in 0x10..0x18 {
            w.word(0);
        }
        w.word(MAILBOX_OUT_START);
        w.word(MAILBOX_SIZE);
        w.word(MAILBOX_IN_START);
        w.word(MAILBOX_SIZE);
        w.word(0x0004); // mailbox protocols: CoE
        for _ in 0x1D..0x3E {
            w.word(0);
        }
        w.word(((SII_BYTES * 8 / 1024) - 1) as u16); // size: kbit − 1
        w.word(1); // version
        // Strings.
        let at = w.category(10);
        w.byte(STRINGS.len() as u8);
        for (i, s) in STRINGS.iter().enumerate() {
            let s = if i == 0 { identity.name } else { s };
            let bytes = s.as_bytes();
            let n = bytes.len().min(255);
            w.byte(n as u8);
            for &b in bytes.iter().take(n) {
                w.byte(b);
            }
        }
        w.close(at);
        // General.
        let at = w.category(30);
        for b in [2, 0, 1, 3, 0, COE_DETAILS, 0, 0, 0, 1, 0, 0, 0, 0, 2, 0] {
            w.byte(b);
        }
        w.word(0x0011); // physical ports 0, 1: MII
        w.word(0);
        for _ in 0..12 {
            w.byte(0);
        }
        w.close(at);
        // FMMU usage: outputs, inputs, SyncManager status, unused.
        let at = w.category(40);
        for b in [1, 2, 3, 0] {
            w.byte(b);
        }
        w.close(at);
        // SyncManagers.
        let at = w.category(41);
        let rx_bytes = crate::coe::pdo_bytes(&RX_PDO);
        let tx_bytes = crate::coe::pdo_bytes(&TX_PDO);
        for (i, (start, len)) in [
            (MAILBOX_OUT_START, MAILBOX_SIZE),
            (MAILBOX_IN_START, MAILBOX_SIZE),
            (OUTPUTS_START, rx_bytes),
            (INPUTS_START, tx_bytes),
        ]
        .into_iter()
        .enumerate()
        {
            w.word(start);
            w.word(len);
            w.byte(SM_CONTROL[i]);
            w.byte(0);
            w.byte(1); // enable
            w.byte(i as u8 + 1); // type: mbx out, mbx in, outputs, inputs
        }
        w.close(at);
        pdo_category(&mut w, 50, 0x1A00, 3, 5, &TX_PDO);
        pdo_category(&mut w, 51, 0x1600, 2, 4, &RX_PDO);
        w.word(0xFFFF);
        Self { image: w.image }
    }

    /// The word at `address` (0xFFFF beyond the image: a blank EEPROM).
    #[must_use]
    pub fn word(&self, address: u32) -> u16 {
        let i = address as usize * 2;
        match self.image.get(i..i + 2) {
            Some(b) => u16::from_le_bytes([b[0], b[1]]),
            None => 0xFFFF,
        }
    }

    /// Loads the configuration area into the registers (at power-up and
    /// on a reload command): PDI control, ESC configuration, station alias.
    pub fn load_configuration(&self, regs: &mut RegisterFile) {
        let w0 = self.word(0).to_le_bytes();
        regs.set_u8(registers::PDI_CONTROL, w0[0]);
        regs.set_u8(registers::ESC_CONFIG, w0[1]);
        regs.set_u16(registers::STATION_ALIAS, self.word(4));
    }

    /// Runs the command a master just wrote to 0x0502 (module docs).
    pub fn command(&mut self, regs: &mut RegisterFile) {
        const READ_8: u16 = 1 << 6;
        const WRITE_ENABLE: u16 = 1;
        const COMMAND_ERROR: u16 = 1 << 13;
        let control = regs.u16(registers::EEPROM_CONTROL);
        let address = regs.u32(registers::EEPROM_ADDRESS);
        let mut status = READ_8 | (control & WRITE_ENABLE);
        match (control >> 8) & 0x7 {
            0 => {}
            1 => {
                for i in 0..4u16 {
                    regs.set_u16(
                        registers::EEPROM_DATA + 2 * i,
                        self.word(address.wrapping_add(u32::from(i))),
                    );
                }
            }
            2 if control & WRITE_ENABLE != 0 => {
                let i = address as usize * 2;
                let data = regs.u16(registers::EEPROM_DATA).to_le_bytes();
                match self.image.get_mut(i..i + 2) {
                    Some(b) => b.copy_from_slice(&data),
                    None => status |= COMMAND_ERROR,
                }
            }
            4 => self.load_configuration(regs),
            _ => status |= COMMAND_ERROR,
        }
        regs.set_u16(registers::EEPROM_CONTROL, status);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image() -> Sii {
        Sii::new(&SiiIdentity {
            vendor_id: 0x7E57_0402,
            product_code: 0x402,
            revision: 1,
            serial: 3,
            name: "PM limb drive",
            alias: 3,
        })
    }

    /// Walks the categories as a master does; returns (type, start word, words).
    fn categories(sii: &Sii) -> Vec<(u16, u32, u16)> {
        let mut out = Vec::new();
        let mut at = 0x40;
        loop {
            let kind = sii.word(at);
            if kind == 0xFFFF {
                break;
            }
            let len = sii.word(at + 1);
            out.push((kind, at + 2, len));
            at += 2 + u32::from(len);
        }
        out
    }

    #[test]
    fn checksum_is_the_etg_example() {
        // One byte by hand: 0xFF shifted through x⁸+x²+x+1 eight times.
        assert_eq!(crc8(&[0x00]), 0xF3);
        let sii = image();
        let area: Vec<u8> = (0..7).flat_map(|w| sii.word(w).to_le_bytes()).collect();
        assert_eq!(sii.word(7) as u8, crc8(&area));
    }

    #[test]
    fn identity_mailbox_and_categories() {
        let sii = image();
        assert_eq!(
            u32::from(sii.word(8)) | u32::from(sii.word(9)) << 16,
            0x7E57_0402
        );
        assert_eq!(sii.word(0x0E), 3);
        assert_eq!(sii.word(0x18), 0x1000);
        assert_eq!(sii.word(0x1C), 4);
        let kinds: Vec<u16> = categories(&sii).iter().map(|c| c.0).collect();
        assert_eq!(kinds, [10, 30, 40, 41, 50, 51]);
        // String 1 is the device name.
        let (_, start, _) = categories(&sii)[0];
        let bytes: Vec<u8> = (start..start + 20)
            .flat_map(|w| sii.word(w).to_le_bytes())
            .collect();
        assert_eq!(bytes[0] as usize, STRINGS.len());
        let n = bytes[1] as usize;
        assert_eq!(&bytes[2..2 + n], b"PM limb drive");
        assert_eq!(sii.word(4), 3, "station alias");
        assert_eq!(sii.word(10_000), 0xFFFF);
    }

    #[test]
    fn interface_reads_eight_bytes_and_refuses_unknown_commands() {
        let mut sii = image();
        let mut regs = RegisterFile::default();
        regs.set_u32(registers::EEPROM_ADDRESS, 8);
        regs.set_u16(registers::EEPROM_CONTROL, 0x0100);
        sii.command(&mut regs);
        assert_eq!(regs.u32(registers::EEPROM_DATA), 0x7E57_0402);
        assert_eq!(regs.u16(registers::EEPROM_CONTROL) & 0x8700, 0);
        regs.set_u16(registers::EEPROM_CONTROL, 0x0700);
        sii.command(&mut regs);
        assert_ne!(regs.u16(registers::EEPROM_CONTROL) & (1 << 13), 0);
        // A write without write enable is refused too; with it, stored.
        regs.set_u32(registers::EEPROM_ADDRESS, 4);
        regs.set_u16(registers::EEPROM_DATA, 0x1234);
        regs.set_u16(registers::EEPROM_CONTROL, 0x0200);
        sii.command(&mut regs);
        assert_eq!(sii.word(4), 3, "unchanged without write enable");
        regs.set_u16(registers::EEPROM_CONTROL, 0x0201);
        sii.command(&mut regs);
        assert_eq!(sii.word(4), 0x1234);
    }
}
