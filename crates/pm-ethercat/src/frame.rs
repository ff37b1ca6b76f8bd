//! EtherCAT frames (ETG.1000.4 §5.3, IEC 61158-4-12): the Ethernet
//! header, the EtherCAT header and the datagrams, processed in place by
//! each SubDevice of the ring in turn, as the frame passes them.
//!
//! ## Datagrams and the working counter
//! | cmd | name | addressed | effect | WKC |
//! |---|---|---|---|---|
//! | 1/2/3 | APRD/APWR/APRW | ADP = 0 at the device (each device increments ADP) | read / write / read then write | +1 / +1 / +3 |
//! | 4/5/6 | FPRD/FPWR/FPRW | ADP = station address (or alias) | same | +1 / +1 / +3 |
//! | 7/8/9 | BRD/BWR/BRW | every device (ADP incremented) | read ORed in / write / both | +1 / +1 / +3 |
//! | 10/11/12 | LRD/LWR/LRW | logical address through the FMMUs | read / write / both | +1 / +1 / +1 read +2 write |
//! | 13 | ARMW | ADP = 0 reads, every other device writes | | +1 each |
//! | 14 | FRMW | ADP = station address reads, others write | | +1 each |
//!
//! A refused
//! access (a mailbox rule, [`crate::esc`]) leaves the working counter as
//! it is. Several datagrams per frame are processed in order; the reply
//! is the same frame with bit 1 of the first source-MAC byte set, as an
//! ESC's port 0 does (a master tells its own frame from the reply by it).
//!
//! A frame that is not EtherCAT (EtherType ≠ 0x88A4, type ≠ 1) is
//! ignored, a malformed one (lengths past its end) is dropped; both are
//! counted, neither is answered.

use crate::esc::SubDevice;

/// The EtherCAT EtherType.
pub const ETHERTYPE: u16 = 0x88A4;
/// Ethernet header length.
pub const ETHERNET_HEADER: usize = 14;
/// Datagram header length (before the data).
const DATAGRAM_HEADER: usize = 10;

/// What became of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Processed: send it back (its length).
    Reply(usize),
    /// Not EtherCAT (or one of our own replies): ignored.
    Ignored,
    /// EtherCAT but malformed: dropped.
    Malformed,
}

/// One datagram's position in the frame.
#[derive(Debug, Clone, Copy)]
struct Datagram {
    at: usize,
    len: usize,
}

/// The datagrams of an EtherCAT payload, checked to lie within it.
fn datagrams(frame: &[u8], out: &mut [Datagram; 64]) -> Option<usize> {
    let header = frame.get(ETHERNET_HEADER..ETHERNET_HEADER + 2)?;
    let h = u16::from_le_bytes([header[0], header[1]]);
    if h >> 12 != 1 {
        return None;
    }
    let end = ETHERNET_HEADER + 2 + usize::from(h & 0x07FF);
    if end > frame.len() {
        return None;
    }
    let mut at = ETHERNET_HEADER + 2;
    let mut n = 0;
    loop {
        let hdr = frame.get(at..at + DATAGRAM_HEADER)?;
        let lf = u16::from_le_bytes([hdr[6], hdr[7]]);
        let len = usize::from(lf & 0x07FF);
        if at + DATAGRAM_HEADER + len + 2 > end {
            return None;
        }
        *out.get_mut(n)? = Datagram { at, len };
        n += 1;
        at += DATAGRAM_HEADER + len + 2;
        if lf & 0x8000 == 0 {
            return Some(n);
        }
    }
}

/// What a well-formed EtherCAT request asks, before any SubDevice sees
/// it ([`inspect`]; for [`crate::bus_fault`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Request {
    /// It carries process data: an LRD, LWR or LRW datagram.
    pub process_data: bool,
}

/// `frame` is EtherType 0x88A4 and not one of our own replies.
fn is_request(frame: &[u8]) -> bool {
    // Our own replies (a packet socket also sees what it sent) have bit 1
    // of the first source-MAC byte set.
    frame
        .get(12..14)
        .is_some_and(|et| u16::from_be_bytes([et[0], et[1]]) == ETHERTYPE)
        && frame.get(6).is_some_and(|b| b & 0x02 == 0)
}

/// The request `frame` is, if [`process`] would answer it.
#[must_use]
pub fn inspect(frame: &[u8]) -> Option<Request> {
    if !is_request(frame) {
        return None;
    }
    let mut list = [Datagram { at: 0, len: 0 }; 64];
    let n = datagrams(frame, &mut list)?;
    let process_data = list[..n]
        .iter()
        .any(|d| frame.get(d.at).is_some_and(|c| (10..=12).contains(c)));
    Some(Request { process_data })
}

/// Processes one received Ethernet frame `frame` (its first `len` bytes
/// valid) through `devices` in ring order at local time `now` (ns),
/// in place.
pub fn process(frame: &mut [u8], len: usize, devices: &mut [SubDevice], now: u64) -> Outcome {
    process_skipping(frame, len, devices, 0, now)
}

/// As [`process`], but the SubDevices of the bits of `skip` (bit `i`:
/// `devices[i]`) process no datagram: they read, write and count
/// nothing, and only pass on the incremented address of auto-increment
/// and broadcast datagrams (a drive that stopped answering,
/// [`crate::bus_fault`]).
pub fn process_skipping(
    frame: &mut [u8],
    len: usize,
    devices: &mut [SubDevice],
    skip: u8,
    now: u64,
) -> Outcome {
    let Some(frame) = frame.get_mut(..len) else {
        return Outcome::Malformed;
    };
    if !is_request(frame) {
        return Outcome::Ignored;
    }
    let mut list = [Datagram { at: 0, len: 0 }; 64];
    let Some(n) = datagrams(frame, &mut list) else {
        return Outcome::Malformed;
    };
    for (i, device) in devices.iter_mut().enumerate() {
        let silent = u32::try_from(i)
            .ok()
            .and_then(|i| 1u8.checked_shl(i))
            .is_some_and(|bit| skip & bit != 0);
        for d in &list[..n] {
            if silent {
                pass(frame, *d);
            } else {
                execute(frame, *d, device, now);
            }
        }
    }
    if let Some(b) = frame.get_mut(6) {
        *b |= 0x02;
    }
    Outcome::Reply(len)
}

/// A silent SubDevice passes datagram `d` on: only the address of an
/// auto-increment or broadcast command (and ARMW) is incremented.
fn pass(frame: &mut [u8], d: Datagram) {
    let Some(header) = frame.get_mut(d.at..d.at + DATAGRAM_HEADER) else {
        return;
    };
    if matches!(header[0], 1..=3 | 7..=9 | 13) {
        let next = u16::from_le_bytes([header[2], header[3]])
            .wrapping_add(1)
            .to_le_bytes();
        header[2] = next[0];
        header[3] = next[1];
    }
}

fn execute(frame: &mut [u8], d: Datagram, device: &mut SubDevice, now: u64) {
    let Some(whole) = frame.get_mut(d.at..d.at + DATAGRAM_HEADER + d.len + 2) else {
        return;
    };
    let (header, rest) = whole.split_at_mut(DATAGRAM_HEADER);
    let (data, wkc_bytes) = rest.split_at_mut(d.len);
    let command = header[0];
    let adp = u16::from_le_bytes([header[2], header[3]]);
    let ado = u16::from_le_bytes([header[4], header[5]]);
    let logical = u32::from_le_bytes([header[2], header[3], header[4], header[5]]);
    let mut wkc: u16 = 0;
    let mut increment_adp = false;
    match command {
        1..=3 => {
            if adp == 0 {
                wkc = read_write(device, command - 1, ado, data, now);
            }
            increment_adp = true;
        }
        4..=6 if device.addressed(adp) => {
            wkc = read_write(device, command - 4, ado, data, now);
        }
        7 => {
            let mut buf = [0u8; 1500];
            if let Some(b) = buf.get_mut(..data.len())
                && device.read(ado, b, now)
            {
                for (x, y) in data.iter_mut().zip(b.iter()) {
                    *x |= *y;
                }
                wkc = 1;
            }
            increment_adp = true;
        }
        8 => {
            if device.write(ado, data, now) {
                wkc = 1;
            }
            increment_adp = true;
        }
        9 => {
            // BRW: read ORed in, then write what arrived.
            let mut arrived = [0u8; 1500];
            let mut buf = [0u8; 1500];
            if let (Some(a), Some(b)) = (arrived.get_mut(..data.len()), buf.get_mut(..data.len())) {
                a.copy_from_slice(data);
                if device.read(ado, b, now) {
                    for (x, y) in data.iter_mut().zip(b.iter()) {
                        *x |= *y;
                    }
                    wkc += 1;
                }
                if device.write(ado, a, now) {
                    wkc += 2;
                }
            }
            increment_adp = true;
        }
        10 => wkc = device.logical(logical, data, true, false, now),
        11 => wkc = device.logical(logical, data, false, true, now),
        12 => wkc = device.logical(logical, data, true, true, now),
        13 | 14 => {
            let reads = if command == 13 {
                adp == 0
            } else {
                device.addressed(adp)
            };
            let ok = if reads {
                device.read(ado, data, now)
            } else {
                device.write(ado, data, now)
            };
            wkc = u16::from(ok);
            increment_adp = command == 13;
        }
        _ => {}
    }
    if increment_adp {
        let next = adp.wrapping_add(1).to_le_bytes();
        header[2] = next[0];
        header[3] = next[1];
    }
    if wkc > 0 {
        let w = u16::from_le_bytes([wkc_bytes[0], wkc_bytes[1]]).wrapping_add(wkc);
        wkc_bytes.copy_from_slice(&w.to_le_bytes());
    }
}

/// Read (`kind` 0), write (1) or read-then-write (2) at `ado`.
fn read_write(device: &mut SubDevice, kind: u8, ado: u16, data: &mut [u8], now: u64) -> u16 {
    match kind {
        0 => u16::from(device.read(ado, data, now)),
        1 => u16::from(device.write(ado, data, now)),
        _ => {
            let mut arrived = [0u8; 1500];
            let Some(a) = arrived.get_mut(..data.len()) else {
                return 0;
            };
            a.copy_from_slice(data);
            let mut wkc = 0;
            if device.read(ado, data, now) {
                wkc += 1;
            }
            if device.write(ado, a, now) {
                wkc += 2;
            }
            wkc
        }
    }
}
