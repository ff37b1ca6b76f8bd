//! Scripted bus faults (`[[fault]]` of the ring's configuration): lost,
//! short, corrupt, duplicated and late replies, a drive that faults or
//! falls silent, a pulled cable; so that a master's supervision can be
//! tested over a real wire. The plan, its validation, and the state
//! machine that, given the ring's time and a frame, decides what becomes
//! of it; socket-free ([`crate::ring::Ring::exchange`] and
//! [`crate::run`] apply it).
//!
//! ## Timing
//! Every fault's `start_ms` counts from the *anchor*: the first SYNC0 at
//! which all four drives were in CiA 402 operation enabled (after that
//! SYNC0's state machines ran), so a fault falls at the same point of a
//! controlled run whatever the master's start-up took. Until then no
//! fault acts; a master that never enables all four drives sees none.
//!
//! ## Kinds
//! | kind | `count` | what the wire shows |
//! |---|---|---|
//! | `lose-frame` | frames (0: for good) | the next `count` frames that carry process data (an LRD, LWR or LRW datagram) get no reply; no SubDevice sees them (outputs not written, the SM watchdog not retriggered) |
//! | `unanswered` | frames (0: for good) | for the next `count` process-data frames SubDevice `limb` processes no datagram: the reply's working counters are short |
//! | `corrupt` | replies (0: for good) | the next `count` replies (of any frame) have byte 1 of the EtherCAT header ORed with 0x07: the 11-bit length field claims ≥ 1792 bytes, past the end of any Ethernet frame |
//! | `duplicate` | replies (0: for good) | the next `count` replies are sent twice |
//! | `drive-fault` | does not apply | at the first SYNC0 at or after `start_ms`, drive `limb` faults (CiA 402 transition 13) with 0x603F = `code` |
//! | `silent-drive` | does not apply (for good) | from `start_ms` on SubDevice `limb` processes no datagram of any frame; it gets no process data, so its SM watchdog expires as the ring models it |
//! | `link-down` | ms (0: for good) | for `count` ms from `start_ms` nothing is received or answered; SYNC0 and the watchdogs run on |
//! | `slow` | ms (0: for good) | for `count` ms from `start_ms` every reply leaves `delay_us` late (the SYNC0 clock keeps its time: [`DelayQueue`]) |
//!
//! A SubDevice that processes no datagram (`unanswered`, `silent-drive`)
//! reads, writes and counts nothing, but still increments the address of
//! auto-increment and broadcast datagrams, so its neighbours keep their
//! ring positions. Faults act together: a frame lost or dropped by one
//! (`link-down` first, then `lose-frame` in file order) is not counted by
//! another; of several `unanswered`, `corrupt` or `duplicate` faults the
//! first in file order that still has frames takes the frame; of several
//! `slow` ones the longest delay counts.
//!
//! ## Events
//! The first frame (or, for `drive-fault`, SYNC0) a fault touches makes
//! it *applied*: one [`FaultEvent`] (`ring: event=fault kind=… `) to
//! print, and the exit line's `faults` count.

use crate::frame::{ETHERNET_HEADER, Request};
use crate::ring::LIMBS;

/// At most this many `[[fault]]` entries.
pub const MAX_FAULTS: usize = 64;
/// The largest `start_ms` and `count` (a day).
pub const MAX_MS: i64 = 86_400_000;
/// The largest `delay_us` of `slow` (100 ms).
pub const MAX_DELAY_US: i64 = 100_000;
/// The default `code` of `drive-fault` (0x603F: device hardware).
pub const DEFAULT_CODE: u16 = 0x5000;

/// A fault's kind (TOML: kebab-case; module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// Process-data frames get no reply.
    LoseFrame,
    /// One SubDevice ignores process-data frames.
    Unanswered,
    /// Replies with a broken EtherCAT length.
    Corrupt,
    /// Replies sent twice.
    Duplicate,
    /// One drive faults once.
    DriveFault,
    /// One SubDevice stops answering for good.
    SilentDrive,
    /// Nothing received or answered for a while.
    LinkDown,
    /// Replies sent late.
    Slow,
}

impl FaultKind {
    /// Its TOML name.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::LoseFrame => "lose-frame",
            Self::Unanswered => "unanswered",
            Self::Corrupt => "corrupt",
            Self::Duplicate => "duplicate",
            Self::DriveFault => "drive-fault",
            Self::SilentDrive => "silent-drive",
            Self::LinkDown => "link-down",
            Self::Slow => "slow",
        }
    }

    /// Whether it concerns one drive (`limb` required).
    const fn per_drive(self) -> bool {
        matches!(
            self,
            Self::Unanswered | Self::DriveFault | Self::SilentDrive
        )
    }

    /// Whether `count` means nothing to it.
    const fn uncounted(self) -> bool {
        matches!(self, Self::DriveFault | Self::SilentDrive)
    }
}

/// One `[[fault]]` table as written (TOML integers; [`plan`] checks them).
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// The kind.
    pub kind: FaultKind,
    /// ms after the anchor (module docs); default 0.
    #[serde(default)]
    pub start_ms: i64,
    /// Frames, replies or ms (module docs), 0: for good; default 1.
    pub count: Option<i64>,
    /// 1–4: the drive of `unanswered`, `drive-fault`, `silent-drive`.
    pub limb: Option<i64>,
    /// `drive-fault`'s 0x603F error code; default 0x5000.
    pub code: Option<i64>,
    /// `slow`'s reply delay (µs), required there.
    pub delay_us: Option<i64>,
}

/// One validated fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusFault {
    /// The kind.
    pub kind: FaultKind,
    /// ms after the anchor.
    pub start_ms: u64,
    /// Frames, replies or ms; 0: for good (also for the uncounted kinds).
    pub count: u64,
    /// The drive (1–4) of a per-drive kind.
    pub limb: Option<u8>,
    /// `drive-fault`'s error code.
    pub code: u16,
    /// `slow`'s delay (µs); 0 for the other kinds.
    pub delay_us: u64,
}

/// A `[[fault]]` value out of range; names its key (`fault[i].key`, `i`
/// from 0 in file order).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {why}")]
pub struct FaultError {
    /// The key, `fault[i].key`.
    pub key: String,
    /// What is wrong.
    pub why: &'static str,
}

/// Checks `specs` and makes the plan.
///
/// # Errors
/// [`FaultError`] naming the first bad key.
pub fn plan(specs: &[FaultSpec]) -> Result<Vec<BusFault>, FaultError> {
    if specs.len() > MAX_FAULTS {
        return Err(FaultError {
            key: "fault".into(),
            why: "at most 64 entries",
        });
    }
    specs.iter().enumerate().map(|(i, s)| check(i, s)).collect()
}

fn check(i: usize, s: &FaultSpec) -> Result<BusFault, FaultError> {
    let bad = |key: &str, why: &'static str| FaultError {
        key: format!("fault[{i}].{key}"),
        why,
    };
    let kind = s.kind;
    if !(0..=MAX_MS).contains(&s.start_ms) {
        return Err(bad("start_ms", "must be 0–86400000 ms"));
    }
    let count = match s.count {
        None if kind.uncounted() => 0,
        None => 1,
        Some(0) => 0,
        Some(_) if kind.uncounted() => {
            return Err(bad(
                "count",
                "does not apply to drive-fault and silent-drive (leave it out)",
            ));
        }
        Some(c) if (1..=MAX_MS).contains(&c) => c,
        Some(_) => return Err(bad("count", "must be 0–86400000")),
    };
    let limb = match s.limb {
        Some(_) if !kind.per_drive() => {
            return Err(bad(
                "limb",
                "only for unanswered, drive-fault and silent-drive",
            ));
        }
        Some(l) if (1..=LIMBS as i64).contains(&l) => Some(l as u8),
        Some(_) => return Err(bad("limb", "must be 1–4")),
        None if kind.per_drive() => return Err(bad("limb", "missing (1–4)")),
        None => None,
    };
    let code = match s.code {
        None => DEFAULT_CODE,
        Some(_) if kind != FaultKind::DriveFault => {
            return Err(bad("code", "only for drive-fault"));
        }
        Some(c) if (1..=0xFFFF).contains(&c) => c as u16,
        Some(_) => return Err(bad("code", "must be 0x0001–0xFFFF")),
    };
    let delay_us = match s.delay_us {
        None if kind == FaultKind::Slow => return Err(bad("delay_us", "missing (1–100000 µs)")),
        None => 0,
        Some(_) if kind != FaultKind::Slow => return Err(bad("delay_us", "only for slow")),
        Some(d) if (1..=MAX_DELAY_US).contains(&d) => d as u64,
        Some(_) => return Err(bad("delay_us", "must be 1–100000 µs")),
    };
    Ok(BusFault {
        kind,
        start_ms: s.start_ms as u64,
        count: count as u64,
        limb,
        code,
        delay_us,
    })
}

/// What to do with a received frame before the SubDevices see it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Before {
    /// Lost: nothing processes or answers it.
    Drop,
    /// Processed, but not by the SubDevices of bit `i` (limb `i + 1`).
    Process {
        /// The silent SubDevices.
        skip: u8,
    },
}

/// How a reply leaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Delivery {
    /// The reply's length.
    pub len: usize,
    /// How many times it is sent (1, or 2 for `duplicate`).
    pub copies: u8,
    /// How late (ns; `slow`).
    pub delay_ns: u64,
}

/// One fault's first touch, to print ([`core::fmt::Display`]: `ring:
/// event=fault kind=<kind> fault=<i> at_ms=<ms after the anchor> …`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultEvent {
    /// Its index in the plan (`fault[i]`).
    pub index: usize,
    /// The fault.
    pub fault: BusFault,
    /// When it touched its first frame (ns after the anchor).
    pub after_anchor_ns: u64,
}

impl core::fmt::Display for FaultEvent {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let b = &self.fault;
        write!(
            f,
            "ring: event=fault kind={} fault={} start_ms={} at_ms={:.3}",
            b.kind.name(),
            self.index,
            b.start_ms,
            self.after_anchor_ns as f64 / 1e6
        )?;
        if !b.kind.uncounted() {
            write!(f, " count={}", b.count)?;
        }
        if let Some(limb) = b.limb {
            write!(f, " limb={limb}")?;
        }
        if b.kind == FaultKind::DriveFault {
            write!(f, " code={:#06x}", b.code)?;
        }
        if b.kind == FaultKind::Slow {
            write!(f, " delay_us={}", b.delay_us)?;
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct Armed {
    fault: BusFault,
    /// Frames or replies taken.
    used: u64,
    /// When it was applied (local time).
    touched: Option<u64>,
}

/// The faults of a run and where each stands (module docs).
#[derive(Debug, Clone, Default)]
pub struct BusFaults {
    armed: Vec<Armed>,
    anchor: Option<u64>,
    /// Applied, not yet taken by [`BusFaults::next_event`] (bit per fault).
    pending: u64,
    applied: u64,
}

impl BusFaults {
    /// The faults of `plan` (from [`plan`]: at most [`MAX_FAULTS`]; any
    /// beyond are left out), none started.
    #[must_use]
    pub fn new(plan: &[BusFault]) -> Self {
        Self {
            armed: plan
                .iter()
                .take(MAX_FAULTS)
                .map(|&fault| Armed {
                    fault,
                    used: 0,
                    touched: None,
                })
                .collect(),
            ..Self::default()
        }
    }

    /// The anchor (local time, ns), once set.
    #[must_use]
    pub fn anchor(&self) -> Option<u64> {
        self.anchor
    }

    /// Faults applied so far.
    #[must_use]
    pub fn applied(&self) -> u64 {
        self.applied
    }

    /// The state after a SYNC0 at local time `now`: sets the anchor at the
    /// first one with `all_enabled` (all four in operation enabled).
    pub fn after_sync0(&mut self, now: u64, all_enabled: bool) {
        if self.anchor.is_none() && all_enabled && !self.armed.is_empty() {
            self.anchor = Some(now);
        }
    }

    /// At a SYNC0 at local time `now`, before the drives run: the error
    /// code of each drive (limb 1 first) that a `drive-fault` faults now.
    pub fn drive_faults(&mut self, now: u64) -> [Option<u16>; LIMBS] {
        let mut out = [None; LIMBS];
        for i in 0..self.armed.len() {
            let a = self.armed[i];
            if a.fault.kind == FaultKind::DriveFault && a.touched.is_none() && self.due(&a, now) {
                let limb = a.fault.limb.and_then(|l| usize::from(l).checked_sub(1));
                if let Some(slot) = limb.and_then(|l| out.get_mut(l)) {
                    *slot = Some(a.fault.code);
                }
                self.touch(i, now);
            }
        }
        out
    }

    /// A received frame at local time `now`: `request` is what it asks
    /// ([`crate::frame::inspect`]; `None`: not an EtherCAT request).
    pub fn before(&mut self, now: u64, request: Option<Request>) -> Before {
        if self.anchor.is_none() {
            return Before::Process { skip: 0 };
        }
        if let Some(i) = self.find(now, |k| k == FaultKind::LinkDown) {
            if request.is_some() {
                self.touch(i, now);
            }
            return Before::Drop;
        }
        let Some(request) = request else {
            return Before::Process { skip: 0 };
        };
        if request.process_data
            && let Some(i) = self.find(now, |k| k == FaultKind::LoseFrame)
        {
            self.take(i, now);
            return Before::Drop;
        }
        let mut skip = 0u8;
        for i in 0..self.armed.len() {
            let a = self.armed[i];
            let bit = a
                .fault
                .limb
                .and_then(|l| l.checked_sub(1))
                .and_then(|s| 1u8.checked_shl(u32::from(s)))
                .unwrap_or(0);
            let applies = match a.fault.kind {
                FaultKind::SilentDrive => true,
                FaultKind::Unanswered => request.process_data && skip & bit == 0,
                _ => false,
            };
            if applies && self.active(&a, now) {
                skip |= bit;
                self.take(i, now);
            }
        }
        Before::Process { skip }
    }

    /// The reply (`reply`, the whole Ethernet frame) to a frame received
    /// at local time `now`: corrupted in place if a `corrupt` fault takes
    /// it, and how it leaves.
    pub fn after(&mut self, now: u64, reply: &mut [u8]) -> Delivery {
        let mut delivery = Delivery {
            len: reply.len(),
            copies: 1,
            delay_ns: 0,
        };
        if self.anchor.is_none() {
            return delivery;
        }
        if let Some(i) = self.find(now, |k| k == FaultKind::Corrupt) {
            if let Some(b) = reply.get_mut(ETHERNET_HEADER + 1) {
                *b |= 0x07;
            }
            self.take(i, now);
        }
        if let Some(i) = self.find(now, |k| k == FaultKind::Duplicate) {
            delivery.copies = 2;
            self.take(i, now);
        }
        for i in 0..self.armed.len() {
            let a = self.armed[i];
            if a.fault.kind == FaultKind::Slow && self.active(&a, now) {
                delivery.delay_ns = delivery.delay_ns.max(a.fault.delay_us.saturating_mul(1000));
                self.take(i, now);
            }
        }
        delivery
    }

    /// The next applied fault not yet reported, if any.
    pub fn next_event(&mut self) -> Option<FaultEvent> {
        if self.pending == 0 {
            return None;
        }
        let index = self.pending.trailing_zeros() as usize;
        self.pending &= !(1u64 << index);
        let a = self.armed.get(index)?;
        Some(FaultEvent {
            index,
            fault: a.fault,
            after_anchor_ns: a
                .touched
                .unwrap_or(0)
                .saturating_sub(self.anchor.unwrap_or(0)),
        })
    }

    /// The local time `fault` starts at, once anchored.
    fn start(&self, fault: &BusFault) -> Option<u64> {
        Some(
            self.anchor?
                .saturating_add(fault.start_ms.saturating_mul(1_000_000)),
        )
    }

    fn due(&self, a: &Armed, now: u64) -> bool {
        self.start(&a.fault).is_some_and(|s| now >= s)
    }

    /// Whether `a` acts on a frame at `now` (module docs, `count`).
    fn active(&self, a: &Armed, now: u64) -> bool {
        let Some(start) = self.start(&a.fault) else {
            return false;
        };
        if now < start {
            return false;
        }
        let count = a.fault.count;
        match a.fault.kind {
            FaultKind::DriveFault => false,
            FaultKind::SilentDrive => true,
            FaultKind::LinkDown | FaultKind::Slow => {
                count == 0 || now < start.saturating_add(count.saturating_mul(1_000_000))
            }
            FaultKind::LoseFrame
            | FaultKind::Unanswered
            | FaultKind::Corrupt
            | FaultKind::Duplicate => count == 0 || a.used < count,
        }
    }

    /// The first active fault of a kind that `kind` accepts.
    fn find(&self, now: u64, kind: impl Fn(FaultKind) -> bool) -> Option<usize> {
        self.armed
            .iter()
            .position(|a| kind(a.fault.kind) && self.active(a, now))
    }

    /// Fault `i` takes one frame at `now`.
    fn take(&mut self, i: usize, now: u64) {
        if let Some(a) = self.armed.get_mut(i) {
            a.used = a.used.saturating_add(1);
        }
        self.touch(i, now);
    }

    /// Fault `i` touched a frame (or SYNC0) at `now`: applied the first time.
    fn touch(&mut self, i: usize, now: u64) {
        if let Some(a) = self.armed.get_mut(i)
            && a.touched.is_none()
        {
            a.touched = Some(now);
            self.applied += 1;
            self.pending |= 1u64 << i;
        }
    }
}

/// Replies that wait for their due time (`slow`), in order, in a buffer
/// allocated once: pushing and popping allocate nothing. A reply that
/// finds it full is lost (the caller counts it).
#[derive(Debug, Clone)]
pub struct DelayQueue {
    slots: Vec<Slot>,
    data: Vec<u8>,
    head: usize,
    len: usize,
}

#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    due: u64,
    len: usize,
    copies: u8,
    received: Option<u64>,
}

/// A reply taken from a [`DelayQueue`].
#[derive(Debug, Clone, Copy)]
pub struct Late<'a> {
    /// The frame.
    pub frame: &'a [u8],
    /// How many times to send it.
    pub copies: u8,
    /// The request's receive time (`CLOCK_REALTIME`, ns), if known.
    pub received: Option<u64>,
}

impl DelayQueue {
    /// The largest frame a slot holds.
    pub const SLOT_BYTES: usize = 2048;

    /// A queue of `capacity` replies.
    #[must_use]
    pub fn new(capacity: usize) -> Self {
        Self {
            slots: vec![Slot::default(); capacity],
            data: vec![0; capacity * Self::SLOT_BYTES],
            head: 0,
            len: 0,
        }
    }

    /// Queues `frame`, due at `due`; `false` (not queued) if full or the
    /// frame too long.
    pub fn push(&mut self, due: u64, frame: &[u8], copies: u8, received: Option<u64>) -> bool {
        let capacity = self.slots.len();
        if self.len >= capacity || frame.len() > Self::SLOT_BYTES {
            return false;
        }
        let at = (self.head + self.len) % capacity;
        let Some(room) = self
            .data
            .get_mut(at * Self::SLOT_BYTES..at * Self::SLOT_BYTES + frame.len())
        else {
            return false;
        };
        room.copy_from_slice(frame);
        self.slots[at] = Slot {
            due,
            len: frame.len(),
            copies,
            received,
        };
        self.len += 1;
        true
    }

    /// The due time of the oldest queued reply.
    #[must_use]
    pub fn next_due(&self) -> Option<u64> {
        (self.len > 0).then(|| self.slots[self.head].due)
    }

    /// The oldest reply if it is due at `now`.
    pub fn pop_due(&mut self, now: u64) -> Option<Late<'_>> {
        if self.next_due()? > now {
            return None;
        }
        let slot = self.slots[self.head];
        let at = self.head * Self::SLOT_BYTES;
        self.head = (self.head + 1) % self.slots.len();
        self.len -= 1;
        Some(Late {
            frame: self.data.get(at..at + slot.len)?,
            copies: slot.copies,
            received: slot.received,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const PD: Option<Request> = Some(Request { process_data: true });
    const MAILBOX: Option<Request> = Some(Request {
        process_data: false,
    });

    fn spec(kind: FaultKind) -> FaultSpec {
        FaultSpec {
            kind,
            start_ms: 10,
            count: None,
            limb: None,
            code: None,
            delay_us: None,
        }
    }

    fn faults(specs: &[FaultSpec]) -> BusFaults {
        BusFaults::new(&plan(specs).expect("valid plan"))
    }

    /// Anchored at 5 ms (the first SYNC0 with all four enabled), after
    /// SYNC0s at 3 and 4 ms that were not.
    fn anchored(specs: &[FaultSpec]) -> BusFaults {
        let mut f = faults(specs);
        f.after_sync0(3 * MS, false);
        f.after_sync0(4 * MS, false);
        f.after_sync0(5 * MS, true);
        f.after_sync0(6 * MS, true);
        assert_eq!(f.anchor(), Some(5 * MS));
        f
    }

    fn frame() -> [u8; 64] {
        let mut f = [0u8; 64];
        f[12..14].copy_from_slice(&0x88A4u16.to_be_bytes());
        f[14..16].copy_from_slice(&(0x1000u16 | 40).to_le_bytes());
        f
    }

    fn keyed(specs: &[FaultSpec]) -> String {
        plan(specs).err().map(|e| e.to_string()).unwrap_or_default()
    }

    #[test]
    fn validation_names_the_key() {
        let ok = spec(FaultKind::LoseFrame);
        let mut s = [ok.clone(), ok.clone(), ok.clone()];
        s[2] = FaultSpec {
            limb: Some(5),
            ..spec(FaultKind::Unanswered)
        };
        assert_eq!(keyed(&s), "fault[2].limb: must be 1–4");
        s[2].limb = None;
        assert!(
            keyed(&s).starts_with("fault[2].limb: missing"),
            "{}",
            keyed(&s)
        );
        s[2] = FaultSpec {
            limb: Some(1),
            ..spec(FaultKind::Corrupt)
        };
        assert!(keyed(&s).starts_with("fault[2].limb: only for"));
        s[1] = FaultSpec {
            start_ms: -1,
            ..ok.clone()
        };
        assert!(keyed(&s).starts_with("fault[1].start_ms:"));
        for (bad, key) in [
            (
                FaultSpec {
                    count: Some(-2),
                    ..ok.clone()
                },
                "fault[0].count:",
            ),
            (
                FaultSpec {
                    count: Some(3),
                    limb: Some(2),
                    ..spec(FaultKind::SilentDrive)
                },
                "fault[0].count:",
            ),
            (
                FaultSpec {
                    code: Some(0x1_0000),
                    limb: Some(2),
                    ..spec(FaultKind::DriveFault)
                },
                "fault[0].code: must be",
            ),
            (
                FaultSpec {
                    code: Some(1),
                    ..ok.clone()
                },
                "fault[0].code: only for",
            ),
            (spec(FaultKind::Slow), "fault[0].delay_us: missing"),
            (
                FaultSpec {
                    delay_us: Some(0),
                    ..spec(FaultKind::Slow)
                },
                "fault[0].delay_us: must be",
            ),
            (
                FaultSpec {
                    delay_us: Some(5),
                    ..ok.clone()
                },
                "fault[0].delay_us: only for",
            ),
        ] {
            let e = keyed(core::slice::from_ref(&bad));
            assert!(e.starts_with(key), "{bad:?}: {e}");
        }
        assert_eq!(keyed(&vec![ok; 65]), "fault: at most 64 entries");
        let p = plan(&[FaultSpec {
            limb: Some(3),
            ..spec(FaultKind::DriveFault)
        }])
        .expect("valid");
        assert_eq!((p[0].count, p[0].code, p[0].limb), (0, 0x5000, Some(3)));
        assert_eq!(
            plan(&[spec(FaultKind::Duplicate)]).expect("valid")[0].count,
            1
        );
    }

    #[test]
    fn nothing_before_the_anchor_and_start_counts_from_it() {
        let mut f = faults(&[spec(FaultKind::LoseFrame)]);
        // Long after 10 ms of ring time, but no anchor yet.
        assert_eq!(f.before(50 * MS, PD), Before::Process { skip: 0 });
        f.after_sync0(100 * MS, false);
        assert_eq!(f.before(150 * MS, PD), Before::Process { skip: 0 });
        f.after_sync0(200 * MS, true);
        assert_eq!(f.before(209 * MS, PD), Before::Process { skip: 0 });
        assert_eq!(f.before(210 * MS, PD), Before::Drop);
        assert_eq!(f.applied(), 1);
        let e = f.next_event().expect("event");
        assert_eq!((e.index, e.after_anchor_ns), (0, 10 * MS));
        assert_eq!(
            e.to_string(),
            "ring: event=fault kind=lose-frame fault=0 start_ms=10 at_ms=10.000 count=1"
        );
        assert_eq!(f.next_event(), None);
        // A later all-enabled SYNC0 does not move the anchor.
        f.after_sync0(300 * MS, true);
        assert_eq!(f.anchor(), Some(200 * MS));
        // A plan without faults never anchors.
        let mut none = BusFaults::new(&[]);
        none.after_sync0(MS, true);
        assert_eq!(none.anchor(), None);
    }

    #[test]
    fn lose_frame_takes_only_process_data_frames() {
        let mut f = anchored(&[FaultSpec {
            count: Some(3),
            ..spec(FaultKind::LoseFrame)
        }]);
        let t = 15 * MS;
        assert_eq!(f.before(t, MAILBOX), Before::Process { skip: 0 });
        assert_eq!(f.before(t, None), Before::Process { skip: 0 });
        for _ in 0..3 {
            assert_eq!(f.before(t, PD), Before::Drop);
        }
        assert_eq!(f.before(t, PD), Before::Process { skip: 0 });
        assert_eq!(f.applied(), 1);
        // count = 0: for good.
        let mut f = anchored(&[FaultSpec {
            count: Some(0),
            ..spec(FaultKind::LoseFrame)
        }]);
        for k in 0..1000 {
            assert_eq!(f.before(t + k * MS, PD), Before::Drop);
        }
    }

    #[test]
    fn unanswered_skips_one_subdevice_for_count_frames() {
        let mut f = anchored(&[FaultSpec {
            count: Some(2),
            limb: Some(2),
            ..spec(FaultKind::Unanswered)
        }]);
        let t = 15 * MS;
        assert_eq!(f.before(t, MAILBOX), Before::Process { skip: 0 });
        assert_eq!(f.before(t, PD), Before::Process { skip: 0b10 });
        assert_eq!(f.before(t, PD), Before::Process { skip: 0b10 });
        assert_eq!(f.before(t, PD), Before::Process { skip: 0 });
        assert!(
            f.next_event()
                .is_some_and(|e| e.to_string().ends_with("count=2 limb=2"))
        );
    }

    #[test]
    fn silent_drive_is_for_good_and_every_frame() {
        let mut f = anchored(&[FaultSpec {
            limb: Some(4),
            ..spec(FaultKind::SilentDrive)
        }]);
        assert_eq!(f.before(14 * MS, PD), Before::Process { skip: 0 });
        for k in 0..100 {
            let r = if k % 2 == 0 { PD } else { MAILBOX };
            assert_eq!(
                f.before(15 * MS + k * MS, r),
                Before::Process { skip: 0b1000 }
            );
        }
        assert_eq!(f.applied(), 1);
        let e = f.next_event().expect("event").to_string();
        assert_eq!(
            e,
            "ring: event=fault kind=silent-drive fault=0 start_ms=10 at_ms=10.000 limb=4"
        );
    }

    #[test]
    fn corrupt_breaks_the_ethercat_length() {
        let mut f = anchored(&[spec(FaultKind::Corrupt)]);
        let mut r = frame();
        assert_eq!(f.after(14 * MS, &mut r).copies, 1);
        assert_eq!(r, frame());
        f.after(15 * MS, &mut r);
        let len = u16::from_le_bytes([r[14], r[15]]);
        assert_eq!(len >> 12, 1, "still type 1");
        assert!(usize::from(len & 0x07FF) >= 1792, "{len:#x}");
        assert_eq!(r[..14], frame()[..14]);
        assert_eq!(r[16..], frame()[16..]);
        // One only.
        let mut s = frame();
        f.after(16 * MS, &mut s);
        assert_eq!(s, frame());
        // A frame too short for the header is left alone, no panic.
        let mut short = [0u8; 15];
        let _ = anchored(&[spec(FaultKind::Corrupt)]).after(15 * MS, &mut short);
        assert_eq!(short, [0; 15]);
    }

    #[test]
    fn duplicate_sends_count_replies_twice() {
        let mut f = anchored(&[FaultSpec {
            count: Some(2),
            ..spec(FaultKind::Duplicate)
        }]);
        let mut r = frame();
        let copies: Vec<u8> = (0..4).map(|_| f.after(15 * MS, &mut r).copies).collect();
        assert_eq!(copies, [2, 2, 1, 1]);
        assert_eq!(r, frame());
    }

    #[test]
    fn drive_fault_happens_once_at_start() {
        let mut f = anchored(&[FaultSpec {
            limb: Some(3),
            code: Some(0x2310),
            ..spec(FaultKind::DriveFault)
        }]);
        assert_eq!(f.drive_faults(14 * MS), [None; 4]);
        assert_eq!(f.drive_faults(15 * MS), [None, None, Some(0x2310), None]);
        assert_eq!(f.drive_faults(16 * MS), [None; 4]);
        // Frames are not touched.
        assert_eq!(f.before(16 * MS, PD), Before::Process { skip: 0 });
        let e = f.next_event().expect("event").to_string();
        assert!(e.ends_with("limb=3 code=0x2310"), "{e}");
        assert_eq!(f.applied(), 1);
    }

    #[test]
    fn link_down_drops_everything_for_count_ms() {
        let mut f = anchored(&[
            FaultSpec {
                count: Some(50),
                ..spec(FaultKind::LinkDown)
            },
            FaultSpec {
                start_ms: 0,
                count: Some(0),
                ..spec(FaultKind::Duplicate)
            },
        ]);
        assert_eq!(f.before(14 * MS, MAILBOX), Before::Process { skip: 0 });
        for r in [PD, MAILBOX, None] {
            assert_eq!(f.before(15 * MS, r), Before::Drop);
            assert_eq!(f.before(64 * MS + MS / 2, r), Before::Drop);
        }
        assert_eq!(f.before(65 * MS, PD), Before::Process { skip: 0 });
        // The duplicate was applied before, the link-down after.
        assert_eq!(f.applied(), 1);
        let mut r = frame();
        assert_eq!(f.after(65 * MS, &mut r).copies, 2);
        assert_eq!(f.next_event().map(|e| e.index), Some(0));
        assert_eq!(f.next_event().map(|e| e.index), Some(1));
    }

    #[test]
    fn slow_delays_replies_for_count_ms() {
        let mut f = anchored(&[FaultSpec {
            count: Some(100),
            delay_us: Some(600),
            ..spec(FaultKind::Slow)
        }]);
        let mut r = frame();
        assert_eq!(f.after(14 * MS, &mut r).delay_ns, 0);
        assert_eq!(f.after(15 * MS, &mut r).delay_ns, 600_000);
        assert_eq!(f.after(114 * MS, &mut r).delay_ns, 600_000);
        assert_eq!(f.after(115 * MS, &mut r).delay_ns, 0);
        assert!(
            f.next_event()
                .is_some_and(|e| e.to_string().ends_with("count=100 delay_us=600"))
        );
    }

    #[test]
    fn a_lost_frame_is_not_counted_by_another_fault() {
        let mut f = anchored(&[
            FaultSpec {
                count: Some(1),
                ..spec(FaultKind::LoseFrame)
            },
            FaultSpec {
                count: Some(1),
                limb: Some(1),
                ..spec(FaultKind::Unanswered)
            },
        ]);
        assert_eq!(f.before(15 * MS, PD), Before::Drop);
        assert_eq!(f.before(15 * MS, PD), Before::Process { skip: 1 });
        assert_eq!(f.before(15 * MS, PD), Before::Process { skip: 0 });
    }

    #[test]
    fn the_delay_queue_keeps_order_and_capacity() {
        let mut q = DelayQueue::new(2);
        assert_eq!(q.next_due(), None);
        assert!(q.push(10, &[1, 2, 3], 1, Some(7)));
        assert!(q.push(20, &[4], 2, None));
        assert!(!q.push(30, &[5], 1, None), "full");
        assert!(!DelayQueue::new(1).push(0, &[0; 2049], 1, None), "too long");
        assert_eq!(q.next_due(), Some(10));
        assert!(q.pop_due(9).is_none());
        let a = q.pop_due(10).expect("due");
        assert_eq!(
            (a.frame, a.copies, a.received),
            (&[1u8, 2, 3][..], 1, Some(7))
        );
        assert!(q.push(30, &[6, 7], 1, None), "room again");
        let b = q.pop_due(100).expect("due");
        assert_eq!((b.frame, b.copies), (&[4u8][..], 2));
        let c = q.pop_due(100).expect("due");
        assert_eq!(c.frame, &[6u8, 7][..]);
        assert!(q.pop_due(u64::MAX).is_none());
        // A queue without slots refuses, never panics.
        let mut empty = DelayQueue::new(0);
        assert!(!empty.push(0, &[1], 1, None));
        assert!(empty.pop_due(u64::MAX).is_none());
    }
}
