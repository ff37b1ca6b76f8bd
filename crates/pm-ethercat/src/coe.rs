//! CoE (CANopen over EtherCAT, ETG.1000.6 §5.6): the object dictionary of
//! one drive and its SDO server.
//!
//! ## The dictionary (CiA 301, CiA 402 / IEC 61800-7-201)
//! | index | sub | type | access | PDO | meaning |
//! |---|---|---|---|---|---|
//! | 0x1000 | 0 | UDINT | ro | | device type 0x00020192 (CiA 402 servo drive) |
//! | 0x1008 | 0 | VISIBLE_STRING | ro | | device name |
//! | 0x1018 | 1–4 | UDINT | ro | | identity: vendor, product, revision, serial |
//! | 0x1600 | 1–8 | UDINT | rw (PRE-OP, sub 0 = 0) | | RxPDO mapping |
//! | 0x1A00 | 1–8 | UDINT | rw (PRE-OP, sub 0 = 0) | | TxPDO mapping |
//! | 0x1C00 | 1–4 | USINT | ro | | SyncManager types 1, 2, 3, 4 |
//! | 0x1C12 | 1 | UINT | rw (PRE-OP) | | RxPDO assignment (0x1600) |
//! | 0x1C13 | 1 | UINT | rw (PRE-OP) | | TxPDO assignment (0x1A00) |
//! | 0x1C32, 0x1C33 | 1 | UINT | rw (PRE-OP) | | sync mode (0 free run, 2 SYNC0) |
//! | 0x1C32, 0x1C33 | 2 | UDINT | ro | | cycle time (ns, from 0x09A0) |
//! | 0x2000 | 0 | DINT | ro | Tx | **limb force** (the limb's load cell, mN) |
//! | 0x603F | 0 | UINT | ro | Tx | error code (0x8130: process data lost) |
//! | 0x6040 | 0 | UINT | rw | Rx | controlword |
//! | 0x6041 | 0 | UINT | ro | Tx | statusword |
//! | 0x605A | 0 | INT | rw | | quick stop option code (0–8) |
//! | 0x6060 | 0 | SINT | rw | Rx | modes of operation (10: cyclic synchronous torque) |
//! | 0x6061 | 0 | SINT | ro | Tx | modes of operation display |
//! | 0x6064 | 0 | DINT | ro | Tx | position actual value (increments) |
//! | 0x606C | 0 | DINT | ro | Tx | velocity actual value (increments/s) |
//! | 0x6071 | 0 | INT | rw | Rx | target torque (‰ of 0x6076) |
//! | 0x6072 | 0 | UINT | ro | | max torque (‰) |
//! | 0x6076 | 0 | UDINT | ro | | motor rated torque (mN·m) |
//! | 0x6077 | 0 | INT | ro | Tx | torque actual value (‰) |
//! | 0x6502 | 0 | UDINT | ro | | supported drive modes (bit 9: CST) |
//!
//! ## The SDO server
//! Upload and download, expedited and normal, and segmented for objects
//! longer than one mailbox; abort codes (CiA 301 Table 22) for an unknown
//! object (0x06020000) or subindex (0x06090011), a wrong length
//! (0x06070010/12/13), a read-only object (0x06010002), a PDO
//! configuration outside PRE-OP (0x08000022) or while sub 0 ≠ 0
//! (0x06010003), an object that cannot be mapped (0x06040041), a PDO too
//! long (0x06040042), a value out of range (0x06090030/31), a toggle bit
//! not alternated (0x05030000), an unknown command (0x05040001), and
//! complete access (0x06010000: not served, the SII says so).
//!
//! A request the SDO server cannot take gets a mailbox error reply
//! (ETG.1000.6 Table 30, [`mailbox_error`]) instead: 0x0002 for another
//! mailbox protocol (EoE, FoE, SoE), 0x0004 for another CoE service (SDO
//! information, emergency, PDOs by mailbox), 0x0006 for data too short
//! for its header, 0x0008 for a length beyond the mailbox.

use crate::esc::AlState;

/// Object index of the manufacturer-specific limb force (load cell, mN).
pub const LIMB_FORCE: u16 = 0x2000;
/// Most entries a PDO mapping object holds.
pub const MAX_MAPPED: usize = 8;
/// Largest PDO (bytes): the SyncManager buffers the SII reserves.
pub const MAX_PDO_BYTES: usize = 64;

/// CoE data type codes (ETG.1000.6 Table 64).
pub mod data_type {
    /// INTEGER8.
    pub const INT8: u8 = 0x02;
    /// INTEGER16.
    pub const INT16: u8 = 0x03;
    /// INTEGER32.
    pub const INT32: u8 = 0x04;
    /// UNSIGNED8.
    pub const UINT8: u8 = 0x05;
    /// UNSIGNED16.
    pub const UINT16: u8 = 0x06;
    /// UNSIGNED32.
    pub const UINT32: u8 = 0x07;
    /// VISIBLE_STRING.
    pub const STRING: u8 = 0x09;
}

/// One entry of a PDO mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoEntry {
    /// Object index (0: padding).
    pub index: u16,
    /// Subindex.
    pub subindex: u8,
    /// Length (bits).
    pub bits: u8,
    /// CoE data type code.
    pub data_type: u8,
}

impl PdoEntry {
    /// The mapping object's value `index << 16 | subindex << 8 | bits`.
    #[must_use]
    pub const fn code(&self) -> u32 {
        (self.index as u32) << 16 | (self.subindex as u32) << 8 | self.bits as u32
    }
}

const fn entry(index: u16, bits: u8, data_type: u8) -> PdoEntry {
    PdoEntry {
        index,
        subindex: 0,
        bits,
        data_type,
    }
}

/// The default RxPDO 0x1600: controlword, target torque, modes of operation.
pub const RX_PDO: [PdoEntry; 3] = [
    entry(0x6040, 16, data_type::UINT16),
    entry(0x6071, 16, data_type::INT16),
    entry(0x6060, 8, data_type::INT8),
];

/// The default TxPDO 0x1A00: statusword, position, velocity, torque, mode
/// display, limb force.
pub const TX_PDO: [PdoEntry; 6] = [
    entry(0x6041, 16, data_type::UINT16),
    entry(0x6064, 32, data_type::INT32),
    entry(0x606C, 32, data_type::INT32),
    entry(0x6077, 16, data_type::INT16),
    entry(0x6061, 8, data_type::INT8),
    entry(LIMB_FORCE, 32, data_type::INT32),
];

/// Bytes of a mapping (bits rounded up).
#[must_use]
pub fn pdo_bytes(entries: &[PdoEntry]) -> u16 {
    let bits: u32 = entries.iter().map(|e| u32::from(e.bits)).sum();
    bits.div_ceil(8) as u16
}

/// SDO abort codes (CiA 301 Table 22).
pub mod abort {
    /// Toggle bit not alternated.
    pub const TOGGLE: u32 = 0x0503_0000;
    /// Client/server command specifier not valid or unknown.
    pub const COMMAND: u32 = 0x0504_0001;
    /// Unsupported access to an object (complete access).
    pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
    /// Attempt to write a read-only object.
    pub const READ_ONLY: u32 = 0x0601_0002;
    /// Subindex cannot be written, sub 0 must be 0 for write access.
    pub const SUB0_NOT_ZERO: u32 = 0x0601_0003;
    /// Object does not exist.
    pub const NO_OBJECT: u32 = 0x0602_0000;
    /// Object cannot be mapped into the PDO.
    pub const NOT_MAPPABLE: u32 = 0x0604_0041;
    /// Number and length of the objects exceed the PDO length.
    pub const PDO_TOO_LONG: u32 = 0x0604_0042;
    /// Data type does not match, length does not match.
    pub const LENGTH: u32 = 0x0607_0010;
    /// Length too high.
    pub const LENGTH_HIGH: u32 = 0x0607_0012;
    /// Length too low.
    pub const LENGTH_LOW: u32 = 0x0607_0013;
    /// Subindex does not exist.
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    /// Value range exceeded.
    pub const RANGE: u32 = 0x0609_0030;
    /// Value too high.
    pub const TOO_HIGH: u32 = 0x0609_0031;
    /// Data cannot be transferred because of the present device state.
    pub const DEVICE_STATE: u32 = 0x0800_0022;
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Access {
    Ro,
    Rw,
    /// Writable in PRE-OP only (PDO and sync configuration).
    RwPreOp,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Map {
    No,
    Rx,
    Tx,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    index: u16,
    sub: u8,
    data_type: u8,
    access: Access,
    map: Map,
    value: u32,
}

const fn e(index: u16, sub: u8, data_type: u8, access: Access, map: Map, value: u32) -> Entry {
    Entry {
        index,
        sub,
        data_type,
        access,
        map,
        value,
    }
}

const fn size_of(data_type: u8) -> usize {
    match data_type {
        data_type::INT8 | data_type::UINT8 => 1,
        data_type::INT16 | data_type::UINT16 => 2,
        _ => 4,
    }
}

const ENTRIES: usize = 54;
const NAME_MAX: usize = 64;

/// The identity the dictionary reports (0x1008, 0x1018).
#[derive(Debug, Clone, Copy)]
pub struct DictionaryIdentity<'a> {
    /// Vendor ID.
    pub vendor_id: u32,
    /// Product code.
    pub product_code: u32,
    /// Revision.
    pub revision: u32,
    /// Serial number.
    pub serial: u32,
    /// Device name.
    pub name: &'a str,
    /// Rated torque (mN·m, 0x6076).
    pub rated_torque_mnm: u32,
    /// Max torque (‰, 0x6072).
    pub max_torque_permille: u16,
}

/// One drive's object dictionary (module docs): fixed-size, no heap.
#[derive(Debug, Clone)]
pub struct Dictionary {
    entries: [Entry; ENTRIES],
    len: usize,
    name: [u8; NAME_MAX],
    name_len: usize,
}

impl Dictionary {
    /// The dictionary with the default PDO mapping and assignment.
    #[must_use]
    pub fn new(id: &DictionaryIdentity<'_>) -> Self {
        use Access::{Ro, Rw, RwPreOp};
        use Map::{No, Rx, Tx};
        use data_type::{INT8, INT16, INT32, UINT8, UINT16, UINT32};
        let filler = e(0xFFFF, 0xFF, UINT8, Ro, No, 0);
        let mut entries = [filler; ENTRIES];
        let mut len = 0;
        let mut push = |x: Entry| {
            if let Some(slot) = entries.get_mut(len) {
                *slot = x;
                len += 1;
            }
        };
        push(e(0x1000, 0, UINT32, Ro, No, 0x0002_0192));
        push(e(0x1018, 0, UINT8, Ro, No, 4));
        push(e(0x1018, 1, UINT32, Ro, No, id.vendor_id));
        push(e(0x1018, 2, UINT32, Ro, No, id.product_code));
        push(e(0x1018, 3, UINT32, Ro, No, id.revision));
        push(e(0x1018, 4, UINT32, Ro, No, id.serial));
        for (index, pdo) in [(0x1600u16, &RX_PDO[..]), (0x1A00, &TX_PDO[..])] {
            push(e(index, 0, UINT8, RwPreOp, No, pdo.len() as u32));
            for sub in 1..=MAX_MAPPED {
                let v = pdo.get(sub - 1).map_or(0, PdoEntry::code);
                push(e(index, sub as u8, UINT32, RwPreOp, No, v));
            }
        }
        push(e(0x1C00, 0, UINT8, Ro, No, 4));
        for sub in 1..=4u8 {
            push(e(0x1C00, sub, UINT8, Ro, No, u32::from(sub)));
        }
        push(e(0x1C12, 0, UINT8, RwPreOp, No, 1));
        push(e(0x1C12, 1, UINT16, RwPreOp, No, 0x1600));
        push(e(0x1C13, 0, UINT8, RwPreOp, No, 1));
        push(e(0x1C13, 1, UINT16, RwPreOp, No, 0x1A00));
        for index in [0x1C32u16, 0x1C33] {
            push(e(index, 0, UINT8, Ro, No, 2));
            push(e(index, 1, UINT16, RwPreOp, No, 0));
            push(e(index, 2, UINT32, Ro, No, 0));
        }
        push(e(LIMB_FORCE, 0, INT32, Ro, Tx, 0));
        push(e(0x603F, 0, UINT16, Ro, Tx, 0));
        push(e(0x6040, 0, UINT16, Rw, Rx, 0));
        push(e(0x6041, 0, UINT16, Ro, Tx, 0));
        push(e(0x605A, 0, INT16, Rw, No, 6));
        push(e(0x6060, 0, INT8, Rw, Rx, 0));
        push(e(0x6061, 0, INT8, Ro, Tx, 0));
        push(e(0x6064, 0, INT32, Ro, Tx, 0));
        push(e(0x606C, 0, INT32, Ro, Tx, 0));
        push(e(0x6071, 0, INT16, Rw, Rx, 0));
        push(e(
            0x6072,
            0,
            UINT16,
            Ro,
            No,
            u32::from(id.max_torque_permille),
        ));
        push(e(0x6076, 0, UINT32, Ro, No, id.rated_torque_mnm));
        push(e(0x6077, 0, INT16, Ro, Tx, 0));
        push(e(0x6502, 0, UINT32, Ro, No, 1 << 9));
        let mut name = [0u8; NAME_MAX];
        let bytes = id.name.as_bytes();
        let name_len = bytes.len().min(NAME_MAX);
        name[..name_len].copy_from_slice(&bytes[..name_len]);
        Self {
            entries,
            len,
            name,
            name_len,
        }
    }

    fn find(&self, index: u16, sub: u8) -> Option<usize> {
        self.entries[..self.len]
            .iter()
            .position(|x| x.index == index && x.sub == sub)
    }

    fn exists(&self, index: u16) -> bool {
        index == 0x1008 || self.entries[..self.len].iter().any(|x| x.index == index)
    }

    /// The raw value of an entry (0 if it does not exist): what the drive
    /// reads of its own objects.
    #[must_use]
    pub fn value(&self, index: u16, sub: u8) -> u32 {
        self.find(index, sub)
            .and_then(|i| self.entries.get(i))
            .map_or(0, |x| x.value)
    }

    /// Sets an entry's raw value (the drive updating its actual values);
    /// ignored for an entry that does not exist.
    pub fn set_value(&mut self, index: u16, sub: u8, value: u32) {
        if let Some(x) = self.find(index, sub).and_then(|i| self.entries.get_mut(i)) {
            x.value = value;
        }
    }

    /// The PDO mapping in effect for a direction (`rx`: outputs), as
    /// assigned by 0x1C12/0x1C13 and mapped by 0x1600/0x1A00; written to
    /// `out`, the number of entries returned.
    pub fn mapping(&self, rx: bool, out: &mut [PdoEntry; MAX_MAPPED]) -> usize {
        let (assign, pdo): (u16, u16) = if rx {
            (0x1C12, 0x1600)
        } else {
            (0x1C13, 0x1A00)
        };
        if self.value(assign, 0) == 0 || self.value(assign, 1) != u32::from(pdo) {
            return 0;
        }
        let n = (self.value(pdo, 0) as usize).min(MAX_MAPPED);
        for (i, slot) in out.iter_mut().enumerate().take(n) {
            let code = self.value(pdo, i as u8 + 1);
            let index = (code >> 16) as u16;
            *slot = PdoEntry {
                index,
                subindex: (code >> 8) as u8,
                bits: code as u8,
                data_type: self
                    .find(index, (code >> 8) as u8)
                    .and_then(|k| self.entries.get(k))
                    .map_or(0, |x| x.data_type),
            };
        }
        n
    }

    /// Bytes of the mapping in effect for a direction.
    #[must_use]
    pub fn pdo_size(&self, rx: bool) -> u16 {
        let mut m = [entry(0, 0, 0); MAX_MAPPED];
        let n = self.mapping(rx, &mut m);
        pdo_bytes(&m[..n])
    }

    /// Packs the TxPDO's mapped values into `out` (the inputs buffer).
    pub fn pack_inputs(&self, out: &mut [u8]) {
        let mut m = [entry(0, 0, 0); MAX_MAPPED];
        let n = self.mapping(false, &mut m);
        let mut bit = 0usize;
        for x in &m[..n] {
            let v = if x.index == 0 {
                0
            } else {
                self.value(x.index, x.subindex)
            };
            for b in 0..usize::from(x.bits).min(32) {
                let at = bit + b;
                if let Some(byte) = out.get_mut(at / 8) {
                    let mask = 1u8 << (at % 8);
                    if (v >> b) & 1 == 1 {
                        *byte |= mask;
                    } else {
                        *byte &= !mask;
                    }
                }
            }
            bit += usize::from(x.bits);
        }
    }

    /// Unpacks the outputs buffer `data` into the RxPDO's mapped objects
    /// (sign-extended to the objects' types).
    pub fn unpack_outputs(&mut self, data: &[u8]) {
        let mut m = [entry(0, 0, 0); MAX_MAPPED];
        let n = self.mapping(true, &mut m);
        let mut bit = 0usize;
        for x in &m[..n] {
            let mut v = 0u32;
            for b in 0..usize::from(x.bits).min(32) {
                let at = bit + b;
                let set = data
                    .get(at / 8)
                    .is_some_and(|byte| byte >> (at % 8) & 1 == 1);
                v |= u32::from(set) << b;
            }
            if x.index != 0 {
                self.set_value(x.index, x.subindex, v);
            }
            bit += usize::from(x.bits);
        }
    }

    /// An SDO upload of one entry: its bytes (little-endian) into `out`,
    /// their number returned.
    ///
    /// # Errors
    /// An abort code (module docs).
    pub fn upload(&self, index: u16, sub: u8, out: &mut [u8; NAME_MAX]) -> Result<usize, u32> {
        if index == 0x1008 {
            return if sub == 0 {
                out[..self.name_len].copy_from_slice(&self.name[..self.name_len]);
                Ok(self.name_len)
            } else {
                Err(abort::NO_SUBINDEX)
            };
        }
        let Some(x) = self.find(index, sub).and_then(|i| self.entries.get(i)) else {
            return Err(if self.exists(index) {
                abort::NO_SUBINDEX
            } else {
                abort::NO_OBJECT
            });
        };
        let n = size_of(x.data_type);
        out[..n].copy_from_slice(&x.value.to_le_bytes()[..n]);
        Ok(n)
    }

    /// An SDO download of `data` to one entry in AL state `state`.
    ///
    /// # Errors
    /// An abort code (module docs); the dictionary is then unchanged.
    pub fn download(
        &mut self,
        index: u16,
        sub: u8,
        data: &[u8],
        state: AlState,
    ) -> Result<(), u32> {
        if index == 0x1008 {
            return Err(if sub == 0 {
                abort::READ_ONLY
            } else {
                abort::NO_SUBINDEX
            });
        }
        let Some(k) = self.find(index, sub) else {
            return Err(if self.exists(index) {
                abort::NO_SUBINDEX
            } else {
                abort::NO_OBJECT
            });
        };
        let x = self.entries[k];
        match x.access {
            Access::Ro => return Err(abort::READ_ONLY),
            Access::RwPreOp if state != AlState::PreOp => return Err(abort::DEVICE_STATE),
            _ => {}
        }
        let n = size_of(x.data_type);
        if data.len() > n {
            return Err(abort::LENGTH_HIGH);
        }
        if data.len() < n {
            return Err(abort::LENGTH_LOW);
        }
        let mut raw = [0u8; 4];
        raw[..n].copy_from_slice(data);
        let value = u32::from_le_bytes(raw);
        self.check(index, sub, value)?;
        self.entries[k].value = value;
        Ok(())
    }

    /// The value checks of a download (module docs).
    fn check(&self, index: u16, sub: u8, value: u32) -> Result<(), u32> {
        match (index, sub) {
            (0x1600 | 0x1A00, 0) => {
                let n = value as usize;
                if n > MAX_MAPPED {
                    return Err(abort::TOO_HIGH);
                }
                let mut bits = 0u32;
                for s in 1..=n {
                    let code = self.value(index, s as u8);
                    bits += code & 0xFF;
                    self.mappable(index == 0x1600, code)?;
                }
                if bits as usize > 8 * MAX_PDO_BYTES {
                    return Err(abort::PDO_TOO_LONG);
                }
                Ok(())
            }
            (0x1600 | 0x1A00 | 0x1C12 | 0x1C13, _) if sub > 0 && self.value(index, 0) != 0 => {
                Err(abort::SUB0_NOT_ZERO)
            }
            (0x1C12, 0) | (0x1C13, 0) if value > 1 => Err(abort::TOO_HIGH),
            (0x1C12, 1) if value != 0x1600 => Err(abort::RANGE),
            (0x1C13, 1) if value != 0x1A00 => Err(abort::RANGE),
            (0x1C32 | 0x1C33, 1) if !matches!(value, 0 | 2) => Err(abort::RANGE),
            (0x605A, _) if value as u16 as i16 > 8 || (value as u16 as i16) < 0 => {
                Err(abort::RANGE)
            }
            (0x6060, _) if !matches!(value as u8 as i8, 0 | 10) => Err(abort::RANGE),
            _ => Ok(()),
        }
    }

    /// Whether `code` (index, subindex, bits) may be mapped into the
    /// RxPDO (`rx`) or the TxPDO.
    fn mappable(&self, rx: bool, code: u32) -> Result<(), u32> {
        let index = (code >> 16) as u16;
        let sub = (code >> 8) as u8;
        let bits = code as u8;
        if index == 0 {
            return if bits > 0 {
                Ok(())
            } else {
                Err(abort::NOT_MAPPABLE)
            };
        }
        let x = self
            .find(index, sub)
            .and_then(|k| self.entries.get(k))
            .ok_or(abort::NOT_MAPPABLE)?;
        let direction_ok = matches!((x.map, rx), (Map::Rx, true) | (Map::Tx, false));
        if !direction_ok || usize::from(bits) != 8 * size_of(x.data_type) {
            return Err(abort::NOT_MAPPABLE);
        }
        Ok(())
    }
}

/// Mailbox error codes (ETG.1000.6 Table 30), the detail of a mailbox
/// error reply (mailbox type 0).
pub mod mailbox_error {
    /// The mailbox protocol (type) is not supported: EoE, FoE, SoE, VoE.
    pub const UNSUPPORTED_PROTOCOL: u16 = 0x0002;
    /// The service within the protocol is not supported: CoE services
    /// other than SDO (SDO information, emergency, PDOs by mailbox).
    pub const SERVICE_NOT_SUPPORTED: u16 = 0x0004;
    /// The data is too short for the service's header.
    pub const SIZE_TOO_SHORT: u16 = 0x0006;
    /// The length in the mailbox header exceeds the mailbox.
    pub const INVALID_SIZE: u16 = 0x0008;
}

/// The mailbox header's type field: CoE.
pub const MAILBOX_COE: u8 = 0x03;
/// Mailbox header length.
pub const MAILBOX_HEADER: usize = 6;

/// An SDO transfer in progress (segmented).
#[derive(Debug, Clone, Copy)]
struct Segmented {
    index: u16,
    sub: u8,
    upload: bool,
    toggle: bool,
    done: usize,
    total: usize,
    buffer: [u8; NAME_MAX],
}

/// The SDO server's state across mailbox requests.
#[derive(Debug, Clone, Default)]
pub struct SdoServer {
    transfer: Option<Segmented>,
    counter: u8,
}

/// What a mailbox request produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MailboxReply {
    /// A response of this many bytes (header included) to put in SM1.
    Response(usize),
    /// Nothing to answer.
    None,
}

fn put_u16(buf: &mut [u8], at: usize, v: u16) {
    if let Some(b) = buf.get_mut(at..at + 2) {
        b.copy_from_slice(&v.to_le_bytes());
    }
}

fn put_u32(buf: &mut [u8], at: usize, v: u32) {
    if let Some(b) = buf.get_mut(at..at + 4) {
        b.copy_from_slice(&v.to_le_bytes());
    }
}

impl SdoServer {
    fn next_counter(&mut self) -> u8 {
        // Counter 1–7 (0 is reserved for "no counter").
        self.counter = self.counter % 7 + 1;
        self.counter
    }

    /// Writes the mailbox and CoE headers of a response of `len` bytes
    /// after the mailbox header; returns the total.
    fn header(&mut self, out: &mut [u8], len: usize, kind: u8, service: u16) -> usize {
        put_u16(out, 0, len as u16);
        put_u16(out, 2, 0);
        if let Some(b) = out.get_mut(4) {
            *b = 0;
        }
        let counter = self.next_counter();
        if let Some(b) = out.get_mut(5) {
            *b = kind | counter << 4;
        }
        if kind == MAILBOX_COE {
            put_u16(out, 6, service << 12);
        }
        MAILBOX_HEADER + len
    }

    fn abort(&mut self, out: &mut [u8], index: u16, sub: u8, code: u32) -> MailboxReply {
        self.transfer = None;
        out.iter_mut().take(16).for_each(|b| *b = 0);
        if let Some(b) = out.get_mut(8) {
            *b = 0x80;
        }
        put_u16(out, 9, index);
        if let Some(b) = out.get_mut(11) {
            *b = sub;
        }
        put_u32(out, 12, code);
        // An abort is an "Abort SDO Transfer Request": CoE service 2 (SDO
        // request), not 3 (ETG.1000.6 Table 40); SOEM tells it by that.
        MailboxReply::Response(self.header(out, 10, MAILBOX_COE, 2))
    }

    /// A mailbox error reply (ETG.1000.6 Table 30) with `detail`, one of
    /// the codes of the `mailbox_error` module.
    fn mailbox_error(&mut self, out: &mut [u8], detail: u16) -> MailboxReply {
        put_u16(out, 6, 0x0001);
        put_u16(out, 8, detail);
        MailboxReply::Response(self.header(out, 4, 0x00, 0))
    }

    /// Serves one mailbox request `request` (from SM0) in AL state
    /// `state`, writing the response into `out` (the SM1 buffer, at least
    /// 16 bytes; its length bounds what one response carries).
    pub fn serve(
        &mut self,
        od: &mut Dictionary,
        request: &[u8],
        state: AlState,
        out: &mut [u8],
    ) -> MailboxReply {
        if request.len() < MAILBOX_HEADER || out.len() < 16 {
            return MailboxReply::None;
        }
        let length = usize::from(u16::from_le_bytes([request[0], request[1]]));
        let kind = request[5] & 0x0F;
        let Some(body) = request.get(MAILBOX_HEADER..MAILBOX_HEADER + length) else {
            return self.mailbox_error(out, mailbox_error::INVALID_SIZE);
        };
        if kind != MAILBOX_COE {
            return self.mailbox_error(out, mailbox_error::UNSUPPORTED_PROTOCOL);
        }
        if body.len() < 2 {
            return self.mailbox_error(out, mailbox_error::SIZE_TOO_SHORT);
        }
        let service = u16::from_le_bytes([body[0], body[1]]) >> 12;
        if service != 2 {
            // SDO information, emergencies, PDOs over the mailbox.
            return self.mailbox_error(out, mailbox_error::SERVICE_NOT_SUPPORTED);
        }
        let sdo = &body[2..];
        let Some(&command) = sdo.first() else {
            return self.mailbox_error(out, mailbox_error::SIZE_TOO_SHORT);
        };
        let ccs = command >> 5;
        let (index, sub) = match sdo.get(1..4) {
            Some(b) => (u16::from_le_bytes([b[0], b[1]]), b[2]),
            None => (0, 0),
        };
        match ccs {
            1 | 2 if sdo.len() < 8 => self.mailbox_error(out, mailbox_error::SIZE_TOO_SHORT),
            1 | 2 if command & 0x10 != 0 => self.abort(out, index, sub, abort::UNSUPPORTED_ACCESS),
            1 => self.download_initiate(od, sdo, index, sub, state, out),
            2 => self.upload_initiate(od, index, sub, out),
            0 => self.download_segment(od, sdo, state, out),
            3 => self.upload_segment(command, out),
            4 => {
                // The client aborted: forget the transfer, no answer.
                self.transfer = None;
                MailboxReply::None
            }
            _ => self.abort(out, index, sub, abort::COMMAND),
        }
    }

    fn ack_download(&mut self, out: &mut [u8], index: u16, sub: u8) -> MailboxReply {
        out.iter_mut().take(16).for_each(|b| *b = 0);
        if let Some(b) = out.get_mut(8) {
            *b = 0x60;
        }
        put_u16(out, 9, index);
        if let Some(b) = out.get_mut(11) {
            *b = sub;
        }
        MailboxReply::Response(self.header(out, 10, MAILBOX_COE, 3))
    }

    fn download_initiate(
        &mut self,
        od: &mut Dictionary,
        sdo: &[u8],
        index: u16,
        sub: u8,
        state: AlState,
        out: &mut [u8],
    ) -> MailboxReply {
        self.transfer = None;
        let command = sdo[0];
        let expedited = command & 0x02 != 0;
        let sized = command & 0x01 != 0;
        if expedited {
            let n = if sized {
                4 - usize::from((command >> 2) & 0x3)
            } else {
                // Size not indicated: as long as the object.
                let mut probe = [0u8; NAME_MAX];
                od.upload(index, sub, &mut probe).unwrap_or(4).min(4)
            };
            return match od.download(index, sub, &sdo[4..4 + n], state) {
                Ok(()) => self.ack_download(out, index, sub),
                Err(code) => self.abort(out, index, sub, code),
            };
        }
        let total = u32::from_le_bytes([sdo[4], sdo[5], sdo[6], sdo[7]]) as usize;
        let data = &sdo[8..];
        if total > NAME_MAX {
            return self.abort(out, index, sub, abort::LENGTH_HIGH);
        }
        if data.len() >= total {
            return match od.download(index, sub, &data[..total], state) {
                Ok(()) => self.ack_download(out, index, sub),
                Err(code) => self.abort(out, index, sub, code),
            };
        }
        let mut t = Segmented {
            index,
            sub,
            upload: false,
            toggle: false,
            done: data.len(),
            total,
            buffer: [0; NAME_MAX],
        };
        t.buffer[..data.len()].copy_from_slice(data);
        self.transfer = Some(t);
        self.ack_download(out, index, sub)
    }

    fn download_segment(
        &mut self,
        od: &mut Dictionary,
        sdo: &[u8],
        state: AlState,
        out: &mut [u8],
    ) -> MailboxReply {
        let command = sdo[0];
        let Some(mut t) = self.transfer.filter(|t| !t.upload) else {
            return self.abort(out, 0, 0, abort::COMMAND);
        };
        let toggle = command & 0x10 != 0;
        if toggle != t.toggle {
            return self.abort(out, t.index, t.sub, abort::TOGGLE);
        }
        let last = command & 0x01 != 0;
        let data = &sdo[1..];
        // Segments shorter than 7 bytes say how many of the 7 are unused.
        let n = if data.len() <= 7 {
            7usize
                .saturating_sub(usize::from((command >> 1) & 0x7))
                .min(data.len())
        } else {
            data.len()
        };
        if t.done + n > t.total {
            return self.abort(out, t.index, t.sub, abort::LENGTH_HIGH);
        }
        t.buffer[t.done..t.done + n].copy_from_slice(&data[..n]);
        t.done += n;
        t.toggle = !t.toggle;
        self.transfer = Some(t);
        if last {
            self.transfer = None;
            if let Err(code) = od.download(t.index, t.sub, &t.buffer[..t.done], state) {
                return self.abort(out, t.index, t.sub, code);
            }
        }
        out.iter_mut().take(16).for_each(|b| *b = 0);
        if let Some(b) = out.get_mut(8) {
            *b = 0x20 | u8::from(toggle) << 4;
        }
        MailboxReply::Response(self.header(out, 10, MAILBOX_COE, 3))
    }

    fn upload_initiate(
        &mut self,
        od: &Dictionary,
        index: u16,
        sub: u8,
        out: &mut [u8],
    ) -> MailboxReply {
        self.transfer = None;
        let mut value = [0u8; NAME_MAX];
        let n = match od.upload(index, sub, &mut value) {
            Ok(n) => n,
            Err(code) => return self.abort(out, index, sub, code),
        };
        out.iter_mut().take(16).for_each(|b| *b = 0);
        put_u16(out, 9, index);
        if let Some(b) = out.get_mut(11) {
            *b = sub;
        }
        if n <= 4 {
            if let Some(b) = out.get_mut(8) {
                *b = 0x43 | ((4 - n as u8) << 2);
            }
            if let Some(b) = out.get_mut(12..12 + n) {
                b.copy_from_slice(&value[..n]);
            }
            return MailboxReply::Response(self.header(out, 10, MAILBOX_COE, 3));
        }
        // Normal upload: size, then as much as one mailbox holds.
        if let Some(b) = out.get_mut(8) {
            *b = 0x41;
        }
        put_u32(out, 12, n as u32);
        let room = out.len().saturating_sub(16);
        let first = n.min(room);
        if let Some(b) = out.get_mut(16..16 + first) {
            b.copy_from_slice(&value[..first]);
        }
        if first < n {
            self.transfer = Some(Segmented {
                index,
                sub,
                upload: true,
                toggle: false,
                done: first,
                total: n,
                buffer: value,
            });
        }
        MailboxReply::Response(self.header(out, 10 + first, MAILBOX_COE, 3))
    }

    fn upload_segment(&mut self, command: u8, out: &mut [u8]) -> MailboxReply {
        let Some(mut t) = self.transfer.filter(|t| t.upload) else {
            return self.abort(out, 0, 0, abort::COMMAND);
        };
        let toggle = command & 0x10 != 0;
        if toggle != t.toggle {
            return self.abort(out, t.index, t.sub, abort::TOGGLE);
        }
        let room = out.len().saturating_sub(9);
        let n = (t.total - t.done).min(room);
        let last = t.done + n == t.total;
        out.iter_mut().take(16).for_each(|b| *b = 0);
        let unused = if n < 7 { (7 - n) as u8 } else { 0 };
        if let Some(b) = out.get_mut(8) {
            *b = u8::from(toggle) << 4 | unused << 1 | u8::from(last);
        }
        if let Some(b) = out.get_mut(9..9 + n) {
            b.copy_from_slice(&t.buffer[t.done..t.done + n]);
        }
        t.done += n;
        t.toggle = !t.toggle;
        self.transfer = if last { None } else { Some(t) };
        MailboxReply::Response(self.header(out, 3 + n.max(7), MAILBOX_COE, 3))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn od() -> Dictionary {
        Dictionary::new(&DictionaryIdentity {
            vendor_id: 0x7E57_0402,
            product_code: 0x402,
            revision: 1,
            serial: 2,
            name: "PM limb drive 2, with a name long enough to need segments",
            rated_torque_mnm: 1270,
            max_torque_permille: 3000,
        })
    }

    fn sdo(command: u8, index: u16, sub: u8, data: &[u8]) -> [u8; 64] {
        let mut m = [0u8; 64];
        let len = 10usize.max(2 + 8 + data.len().saturating_sub(4));
        m[0..2].copy_from_slice(&(len as u16).to_le_bytes());
        m[5] = MAILBOX_COE;
        m[6..8].copy_from_slice(&(2u16 << 12).to_le_bytes());
        m[8] = command;
        m[9..11].copy_from_slice(&index.to_le_bytes());
        m[11] = sub;
        m[12..12 + data.len()].copy_from_slice(data);
        m
    }

    fn abort_code(out: &[u8]) -> Option<u32> {
        (out[8] == 0x80).then(|| u32::from_le_bytes([out[12], out[13], out[14], out[15]]))
    }

    /// The detail of a mailbox error reply, if `out` is one.
    fn mailbox_error_detail(out: &[u8]) -> Option<u16> {
        (out[5] & 0x0F == 0 && out[6..8] == [1, 0]).then(|| u16::from_le_bytes([out[8], out[9]]))
    }

    #[test]
    fn requests_the_sdo_server_cannot_take_get_mailbox_errors() {
        let mut d = od();
        let mut s = SdoServer::default();
        let mut out = [0u8; 128];
        let mut serve = |request: &[u8]| {
            out.fill(0xAA);
            let r = s.serve(&mut d, request, AlState::PreOp, &mut out);
            let detail = mailbox_error_detail(&out);
            if detail.is_some() {
                assert_eq!(r, MailboxReply::Response(10), "header and 4 bytes");
            }
            (detail, out[8])
        };
        // SDO information (CoE service 8), as SOEM's ecx_readODlist sends it.
        let mut info = sdo(0x01, 0, 0, &[]);
        info[0] = 8;
        info[6..8].copy_from_slice(&(8u16 << 12).to_le_bytes());
        assert_eq!(serve(&info).0, Some(mailbox_error::SERVICE_NOT_SUPPORTED));
        // FoE (mailbox type 4).
        let mut foe = sdo(0x40, 0x1000, 0, &[]);
        foe[5] = 0x04;
        assert_eq!(serve(&foe).0, Some(mailbox_error::UNSUPPORTED_PROTOCOL));
        // An SDO request with 2 of its 8 bytes.
        let mut short = sdo(0x40, 0x1000, 0, &[]);
        short[0] = 4;
        assert_eq!(serve(&short).0, Some(mailbox_error::SIZE_TOO_SHORT));
        // A length beyond the mailbox.
        let mut long = sdo(0x40, 0x1000, 0, &[]);
        long[0..2].copy_from_slice(&200u16.to_le_bytes());
        assert_eq!(serve(&long).0, Some(mailbox_error::INVALID_SIZE));
        // And an ordinary upload still works afterwards.
        assert_eq!(
            serve(&sdo(0x40, 0x1000, 0, &[])),
            (None, 0x43),
            "expedited upload of 4 bytes"
        );
    }

    #[test]
    fn segmented_upload_through_a_small_mailbox() {
        let mut d = od();
        let mut server = SdoServer::default();
        let mut out = [0u8; 24]; // room for 8 data bytes in the first answer
        let r = server.serve(&mut d, &sdo(0x40, 0x1008, 0, &[]), AlState::PreOp, &mut out);
        assert!(matches!(r, MailboxReply::Response(_)));
        assert_eq!(out[8], 0x41, "normal upload, size indicated");
        let total = u32::from_le_bytes([out[12], out[13], out[14], out[15]]) as usize;
        let mut got = out[16..24].to_vec();
        let mut toggle = 0u8;
        loop {
            let mut req = sdo(0x60 | toggle << 4, 0, 0, &[]);
            req[0] = 10;
            server.serve(&mut d, &req, AlState::PreOp, &mut out);
            assert_eq!(out[8] & 0xE0, 0, "upload segment response");
            assert_eq!((out[8] >> 4) & 1, toggle);
            let len = usize::from(u16::from_le_bytes([out[0], out[1]])) - 3;
            let unused = usize::from((out[8] >> 1) & 7);
            let n = if len == 7 { 7 - unused } else { len };
            got.extend_from_slice(&out[9..9 + n]);
            toggle ^= 1;
            if out[8] & 1 == 1 {
                break;
            }
        }
        assert_eq!(got.len(), total);
        assert_eq!(
            got,
            b"PM limb drive 2, with a name long enough to need segments"
        );
        // A wrong toggle aborts.
        server.serve(&mut d, &sdo(0x40, 0x1008, 0, &[]), AlState::PreOp, &mut out);
        server.serve(&mut d, &sdo(0x70, 0, 0, &[]), AlState::PreOp, &mut out);
        assert_eq!(abort_code(&out), Some(abort::TOGGLE));
    }

    #[test]
    fn downloads_check_access_state_length_and_mapping() {
        let mut d = od();
        let mut s = SdoServer::default();
        let mut out = [0u8; 128];
        let mut code = |d: &mut Dictionary, cmd: u8, index: u16, sub: u8, data: &[u8], st| {
            s.serve(d, &sdo(cmd, index, sub, data), st, &mut out);
            abort_code(&out)
        };
        use AlState::{Op, PreOp};
        // Expedited 2 bytes (n = 2): 0x2B.
        assert_eq!(code(&mut d, 0x2B, 0x6040, 0, &[0x0F, 0], Op), None);
        assert_eq!(d.value(0x6040, 0), 0x0F);
        assert_eq!(
            code(&mut d, 0x2B, 0x6041, 0, &[0, 0], Op),
            Some(abort::READ_ONLY)
        );
        assert_eq!(
            code(&mut d, 0x23, 0x6040, 0, &[0; 4], Op),
            Some(abort::LENGTH_HIGH)
        );
        assert_eq!(
            code(&mut d, 0x2F, 0x6040, 0, &[0], Op),
            Some(abort::LENGTH_LOW)
        );
        assert_eq!(
            code(&mut d, 0x2B, 0x6040, 9, &[0, 0], Op),
            Some(abort::NO_SUBINDEX)
        );
        assert_eq!(
            code(&mut d, 0x2B, 0x7777, 0, &[0, 0], Op),
            Some(abort::NO_OBJECT)
        );
        assert_eq!(code(&mut d, 0x2F, 0x6060, 0, &[8], Op), Some(abort::RANGE));
        // PDO mapping: only in Pre-Op, entries only with sub 0 = 0, and
        // only mappable objects of the right direction and length.
        assert_eq!(
            code(&mut d, 0x2F, 0x1600, 0, &[0], Op),
            Some(abort::DEVICE_STATE)
        );
        assert_eq!(
            code(&mut d, 0x23, 0x1600, 1, &[0x10, 0, 0x40, 0x60], PreOp),
            Some(abort::SUB0_NOT_ZERO)
        );
        assert_eq!(code(&mut d, 0x2F, 0x1600, 0, &[0], PreOp), None);
        assert_eq!(d.pdo_size(true), 0);
        // 0x6041 (statusword) is a TxPDO object: refused in the RxPDO.
        assert_eq!(
            code(&mut d, 0x23, 0x1600, 1, &[0x10, 0, 0x41, 0x60], PreOp),
            None
        );
        assert_eq!(
            code(&mut d, 0x2F, 0x1600, 0, &[1], PreOp),
            Some(abort::NOT_MAPPABLE)
        );
        // Controlword with a wrong length: refused; right: accepted.
        assert_eq!(
            code(&mut d, 0x23, 0x1600, 1, &[0x08, 0, 0x40, 0x60], PreOp),
            None
        );
        assert_eq!(
            code(&mut d, 0x2F, 0x1600, 0, &[1], PreOp),
            Some(abort::NOT_MAPPABLE)
        );
        assert_eq!(
            code(&mut d, 0x23, 0x1600, 1, &[0x10, 0, 0x40, 0x60], PreOp),
            None
        );
        assert_eq!(code(&mut d, 0x2F, 0x1600, 0, &[1], PreOp), None);
        assert_eq!(d.pdo_size(true), 2);
        // Complete access is not served.
        assert_eq!(
            code(&mut d, 0x50, 0x1600, 0, &[], PreOp),
            Some(abort::UNSUPPORTED_ACCESS)
        );
    }

    #[test]
    fn pdo_packing_round_trips_through_the_mapping() {
        let mut d = od();
        d.set_value(0x6041, 0, 0x0237);
        d.set_value(0x6064, 0, (-123_456i32) as u32);
        d.set_value(LIMB_FORCE, 0, 42_000);
        let mut buf = [0u8; 17];
        d.pack_inputs(&mut buf);
        assert_eq!(&buf[0..2], &0x0237u16.to_le_bytes());
        assert_eq!(&buf[2..6], &(-123_456i32).to_le_bytes());
        assert_eq!(&buf[13..17], &42_000i32.to_le_bytes());
        d.unpack_outputs(&[0x0F, 0x00, 0x2C, 0x01, 10]);
        assert_eq!(d.value(0x6040, 0), 0x0F);
        assert_eq!(d.value(0x6071, 0) as u16 as i16, 300);
        assert_eq!(d.value(0x6060, 0) as u8 as i8, 10);
    }
}
