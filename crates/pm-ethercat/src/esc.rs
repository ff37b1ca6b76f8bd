//! One emulated EtherCAT SubDevice (an ESC and the application behind
//! it): what each datagram does to its memory, the AL state machine, the
//! SyncManagers' mailbox and buffer rules, the FMMUs, the SyncManager
//! watchdog and the distributed clock (ETG.1000.4 §5 "DL services",
//! ETG.1000.6 §6.4 "AL state machine", ET1100 datasheet section II).
//!
//! The datagram walk over the ring and the working counter's rules per
//! command are in [`crate::frame`]; this module answers "may this device
//! read or write these bytes, and what happens then".
//!
//! ## AL state machine (ETG.1000.6 Table 9, 11)
//! Init ⇄ Pre-Op ⇄ Safe-Op ⇄ Op; from any state down to Init, Pre-Op or
//! Safe-Op. Init → Pre-Op needs SM0/SM1 set up as the SII's mailbox
//! (else 0x0016 invalid mailbox configuration); Pre-Op → Safe-Op needs
//! SM2/SM3 set up for the PDO mapping in effect (else 0x001D invalid
//! output / 0x001E invalid input configuration); Safe-Op → Op with sync
//! mode SYNC0 (0x1C32:01 = 2) needs SYNC0 active (else 0x0030 invalid DC
//! SYNC configuration). Other requested changes are refused with 0x0011
//! (invalid requested state change), Bootstrap with 0x0013 (not
//! supported), undefined states with 0x0012 (unknown requested state). A
//! refusal sets the error indication (AL status bit 4) and the code
//! (0x0134); a request with the acknowledge bit (AL control bit 4) clears
//! them, one without is ignored while the error is indicated.
//!
//! ## SyncManagers
//! SM0 (mailbox, master writes): writing its last byte fills it and the
//! CoE server answers into SM1 at once; a write while it is full is
//! refused (working counter unchanged). SM1 (mailbox, master reads): a
//! read while it is empty is refused; reading its last byte empties it.
//! Toggling SM1's repeat request (activate byte bit 1) puts the last
//! answer back and acknowledges (PDI control bit 1). Status byte bit 3
//! shows "mailbox full". SM2/SM3 (buffered) are plain memory here: the
//! ring's single thread never reads or writes them while a frame is
//! being processed, so the three-buffer exchange is not needed.
//!
//! ## SyncManager watchdog
//! Every write into SM2's buffer (with SM2's watchdog trigger bit 6)
//! restarts it; it runs for `0x0420 · (0x0400 + 2) · 40 ns`. When it
//! expires in Op the SubDevice drops to Safe-Op with error 0x001B and the
//! drive faults ([`crate::drive`]); 0x0440 bit 0 reads 0 and 0x0442
//! counts the expiries.
//!
//! ## Distributed clock
//! The local clock is the ring's monotonic clock in ns since start. A
//! write to 0x0900 latches each port's receive time (port 0 at
//! `t + position · 100 ns`, port 1, where the frame comes back, at
//! `t + (2 (N − 1) − position) · 100 ns`: a ring with 100 ns between
//! neighbours) and 0x0918. The system time (0x0910) reads `local +
//! offset (0x0920)`; a write to it is compared with the own system time
//! after adding the delay (0x0928), the difference shown in 0x092C
//! (sign in bit 31) and a quarter of it added to the offset (the ESC's
//! time control loop, so FRMW distribution converges). Writing 0x0981
//! with cyclic operation and SYNC0 (bits 0, 1) and a cycle time at 0x09A0
//! starts SYNC0 at the start time 0x0990 (or the first cycle after it
//! that is still ahead); 0x0990 then reads the next SYNC0.

use crate::coe::{Dictionary, DictionaryIdentity, MailboxReply, SdoServer};
use crate::registers::{self as reg, RegisterFile};
use crate::sii::{self, Sii, SiiIdentity};

/// An AL state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlState {
    /// Init (1).
    Init,
    /// Pre-Operational (2).
    PreOp,
    /// Bootstrap (3).
    Boot,
    /// Safe-Operational (4).
    SafeOp,
    /// Operational (8).
    Op,
}

impl AlState {
    /// The state's code in AL control/status.
    #[must_use]
    pub const fn code(self) -> u16 {
        match self {
            Self::Init => 1,
            Self::PreOp => 2,
            Self::Boot => 3,
            Self::SafeOp => 4,
            Self::Op => 8,
        }
    }

    /// The state of a code, if it is one.
    #[must_use]
    pub const fn from_code(code: u16) -> Option<Self> {
        match code {
            1 => Some(Self::Init),
            2 => Some(Self::PreOp),
            3 => Some(Self::Boot),
            4 => Some(Self::SafeOp),
            8 => Some(Self::Op),
            _ => None,
        }
    }
}

/// AL status codes (ETG.1000.6 Table 11).
pub mod al_status {
    /// Invalid requested state change.
    pub const INVALID_CHANGE: u16 = 0x0011;
    /// Unknown requested state.
    pub const UNKNOWN_STATE: u16 = 0x0012;
    /// Bootstrap not supported.
    pub const NO_BOOTSTRAP: u16 = 0x0013;
    /// Invalid mailbox configuration.
    pub const INVALID_MAILBOX: u16 = 0x0016;
    /// Sync manager watchdog.
    pub const SM_WATCHDOG: u16 = 0x001B;
    /// Invalid output configuration.
    pub const INVALID_OUTPUTS: u16 = 0x001D;
    /// Invalid input configuration.
    pub const INVALID_INPUTS: u16 = 0x001E;
    /// Invalid DC SYNC configuration.
    pub const INVALID_DC_SYNC: u16 = 0x0030;
}

/// Nanoseconds between neighbours for the emulated port receive times.
pub const HOP_NS: u64 = 100;

/// One SyncManager's configuration as the registers hold it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncManager {
    /// Physical start address.
    pub start: u16,
    /// Length (bytes).
    pub length: u16,
    /// Control byte.
    pub control: u8,
    /// Enabled (activate byte bit 0).
    pub enabled: bool,
}

impl SyncManager {
    fn last(&self) -> u16 {
        self.start.wrapping_add(self.length).wrapping_sub(1)
    }

    fn overlaps(&self, address: u16, len: usize) -> bool {
        if !self.enabled || self.length == 0 {
            return false;
        }
        let a = usize::from(address);
        let s = usize::from(self.start);
        a < s + usize::from(self.length) && s < a + len
    }
}

/// The identity of one SubDevice.
#[derive(Debug, Clone, Copy)]
pub struct Identity<'a> {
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
    /// Station alias (SII word 4, register 0x0012): the limb number.
    pub alias: u16,
    /// Rated torque (mN·m).
    pub rated_torque_mnm: u32,
    /// Max torque (‰).
    pub max_torque_permille: u16,
}

/// The distributed clock's state beyond its registers.
#[derive(Debug, Clone, Copy, Default)]
struct Clock {
    /// The next SYNC0 (system time), while SYNC0 runs.
    sync0_next: Option<u64>,
}

/// One SubDevice.
#[derive(Debug, Clone)]
pub struct SubDevice {
    regs: RegisterFile,
    sii: Sii,
    /// The object dictionary.
    pub od: Dictionary,
    sdo: SdoServer,
    position: u16,
    ring_len: u16,
    sm0_full: bool,
    sm1_full: bool,
    sm1_last_len: usize,
    clock: Clock,
    /// Local time of the last SM2 write (the watchdog's start).
    watchdog_from: u64,
    /// The watchdog expired (cleared when Op is entered again).
    watchdog_expired: bool,
}

fn u64_at(data: &[u8], offset: usize) -> u64 {
    let mut v = [0u8; 8];
    for (i, b) in v.iter_mut().enumerate() {
        *b = data.get(offset + i).copied().unwrap_or(0);
    }
    u64::from_le_bytes(v)
}

impl SubDevice {
    /// A SubDevice at ring position `position` of `ring_len`, in Init,
    /// its SII and dictionary made from `id`; `watchdog_ms` is the
    /// SyncManager watchdog's start value.
    #[must_use]
    pub fn new(id: &Identity<'_>, position: u16, ring_len: u16, watchdog_ms: u32) -> Self {
        let sii = Sii::new(&SiiIdentity {
            vendor_id: id.vendor_id,
            product_code: id.product_code,
            revision: id.revision,
            serial: id.serial,
            name: id.name,
            alias: id.alias,
        });
        let od = Dictionary::new(&DictionaryIdentity {
            vendor_id: id.vendor_id,
            product_code: id.product_code,
            revision: id.revision,
            serial: id.serial,
            name: id.name,
            rated_torque_mnm: id.rated_torque_mnm,
            max_torque_permille: id.max_torque_permille,
        });
        let mut regs = RegisterFile::default();
        regs.set_u8(reg::TYPE, 0x11);
        regs.set_u8(reg::REVISION, 0x02);
        regs.set_u16(reg::BUILD, 0x0001);
        regs.set_u8(reg::FMMUS_SUPPORTED, reg::FMMU_COUNT);
        regs.set_u8(reg::SMS_SUPPORTED, reg::SM_COUNT);
        regs.set_u8(reg::RAM_SIZE, 8);
        regs.set_u8(reg::PORT_DESCRIPTOR, 0x0F); // ports 0, 1: MII
        regs.set_u16(reg::FEATURES, 0x000C); // DC, 64-bit DC
        let last = position + 1 >= ring_len;
        // DL status: PDI operational, port 0 link + communication, port 1
        // link + communication (or closed at the end of the line), ports
        // 2 and 3 closed.
        let dl = if last { 0x5611 } else { 0x5A31 };
        regs.set_u16(reg::DL_STATUS, dl);
        regs.set_u16(reg::AL_STATUS, AlState::Init.code());
        regs.set_u16(reg::AL_CONTROL, AlState::Init.code());
        regs.set_u16(reg::WATCHDOG_DIVIDER, 0x09C2); // 100 µs
        regs.set_u16(reg::WATCHDOG_PDI, 0x03E8);
        regs.set_u16(reg::WATCHDOG_SM, (watchdog_ms * 10).min(0xFFFF) as u16);
        regs.set_u16(reg::WATCHDOG_SM_STATUS, 1);
        regs.set_u16(reg::EEPROM_CONTROL, 1 << 6);
        regs.set_u16(reg::DC_SPEED_COUNTER_START, 0x1000);
        sii.load_configuration(&mut regs);
        Self {
            regs,
            sii,
            od,
            sdo: SdoServer::default(),
            position,
            ring_len,
            sm0_full: false,
            sm1_full: false,
            sm1_last_len: 0,
            clock: Clock::default(),
            watchdog_from: 0,
            watchdog_expired: false,
        }
    }

    /// The register file (read-only view, for tests and the drive).
    #[must_use]
    pub fn registers(&self) -> &RegisterFile {
        &self.regs
    }

    /// The AL state.
    #[must_use]
    pub fn al_state(&self) -> AlState {
        AlState::from_code(self.regs.u16(reg::AL_STATUS) & 0x0F).unwrap_or(AlState::Init)
    }

    /// The configured station address.
    #[must_use]
    pub fn station_address(&self) -> u16 {
        self.regs.u16(reg::STATION_ADDRESS)
    }

    /// Whether a configured-address datagram to `adp` is for this device
    /// (the station address, or the alias when DL control bit 24 enables it).
    #[must_use]
    pub fn addressed(&self, adp: u16) -> bool {
        adp == self.station_address()
            || (self.regs.u32(reg::DL_CONTROL) & (1 << 24) != 0
                && adp == self.regs.u16(reg::STATION_ALIAS))
    }

    /// SyncManager `n` (0–3).
    #[must_use]
    pub fn sync_manager(&self, n: u8) -> SyncManager {
        let base = reg::SM + 8 * u16::from(n);
        SyncManager {
            start: self.regs.u16(base),
            length: self.regs.u16(base + 2),
            control: self.regs.u8(base + 4),
            enabled: self.regs.u8(base + 6) & 1 != 0,
        }
    }

    fn update_sm_status(&mut self) {
        for (n, full) in [(0u16, self.sm0_full), (1, self.sm1_full)] {
            let at = reg::SM + 8 * n + 5;
            let s = self.regs.u8(at);
            self.regs
                .set_u8(at, if full { s | 0x08 } else { s & !0x08 });
        }
    }

    /// Reads `out.len()` bytes from `address` for the master at local
    /// time `now`; `false` if the access is refused (an empty SM1).
    pub fn read(&mut self, address: u16, out: &mut [u8], now: u64) -> bool {
        let sm1 = self.sync_manager(1);
        if sm1.overlaps(address, out.len()) && !self.sm1_full {
            return false;
        }
        self.refresh(address, out.len(), now);
        for (i, b) in out.iter_mut().enumerate() {
            *b = address.checked_add(i as u16).map_or(0, |a| self.regs.u8(a));
        }
        let end = usize::from(address) + out.len();
        if sm1.overlaps(address, out.len()) && usize::from(sm1.last()) < end {
            self.sm1_full = false;
            self.update_sm_status();
            self.service_mailbox();
        }
        if (usize::from(address)..end).contains(&usize::from(reg::DC_SYNC0_STATUS)) {
            // SYNC0 status is cleared by reading it.
            self.regs.set_u8(reg::DC_SYNC0_STATUS, 0);
        }
        true
    }

    /// Dynamic registers brought up to date before a read.
    fn refresh(&mut self, address: u16, len: usize, now: u64) {
        let overlaps = |a: u16, n: usize| {
            let s = usize::from(address);
            let a = usize::from(a);
            s < a + n && a < s + len
        };
        if overlaps(reg::DC_SYSTEM_TIME, 8) {
            let t = self.system_time(now);
            self.regs.set_u64(reg::DC_SYSTEM_TIME, t);
        }
        if overlaps(reg::DC_START_TIME, 8)
            && let Some(next) = self.clock.sync0_next
        {
            self.regs.set_u64(reg::DC_START_TIME, next);
        }
    }

    /// The system time at local time `now` (ns).
    #[must_use]
    pub fn system_time(&self, now: u64) -> u64 {
        now.wrapping_add(self.regs.u64(reg::DC_SYSTEM_TIME_OFFSET))
    }

    /// Writes `data` at `address` for the master at local time `now`;
    /// `false` if the access is refused (a full SM0).
    pub fn write(&mut self, address: u16, data: &[u8], now: u64) -> bool {
        let sm0 = self.sync_manager(0);
        if sm0.overlaps(address, data.len()) && self.sm0_full {
            return false;
        }
        let old_sm1_activate = self.regs.u8(reg::SM + 8 + 6);
        for (i, &b) in data.iter().enumerate() {
            if let Some(a) = address.checked_add(i as u16)
                && reg::writable(a)
            {
                self.regs.set_u8(a, b);
            }
        }
        let start = usize::from(address);
        let end = start + data.len();
        let hit = |a: u16, n: usize| start < usize::from(a) + n && usize::from(a) < end;
        if hit(reg::AL_CONTROL, 2) {
            self.al_control(now);
        }
        if hit(reg::EEPROM_CONTROL, 2) {
            self.sii.command(&mut self.regs);
        }
        if hit(reg::DC_RECEIVE_TIME_PORT0, 4) {
            self.latch(now);
        }
        if hit(reg::DC_SYSTEM_TIME, 8) {
            let written = u64_at(data, usize::from(reg::DC_SYSTEM_TIME).saturating_sub(start));
            let wide = start <= usize::from(reg::DC_SYSTEM_TIME)
                && end >= usize::from(reg::DC_SYSTEM_TIME) + 8;
            self.time_control(written, wide, now);
        }
        if hit(reg::DC_ACTIVATION, 1) {
            self.activate_sync(now);
        }
        if hit(reg::SM, 8 * usize::from(reg::SM_COUNT)) {
            self.sm_registers_written(old_sm1_activate);
        }
        if sm0.overlaps(address, data.len()) && usize::from(sm0.last()) < end {
            self.sm0_full = true;
            self.update_sm_status();
            self.service_mailbox();
        }
        let sm2 = self.sync_manager(2);
        if sm2.overlaps(address, data.len()) && sm2.control & 0x40 != 0 {
            self.watchdog_from = now;
        }
        true
    }

    fn sm_registers_written(&mut self, old_sm1_activate: u8) {
        if !self.sync_manager(0).enabled {
            self.sm0_full = false;
        }
        if !self.sync_manager(1).enabled {
            self.sm1_full = false;
        }
        let activate = self.regs.u8(reg::SM + 8 + 6);
        if (activate ^ old_sm1_activate) & 0x02 != 0 {
            // Repeat request: the last answer again, then the acknowledge.
            if self.sm1_last_len > 0 {
                self.sm1_full = true;
            }
            let pdi = self.regs.u8(reg::SM + 8 + 7);
            self.regs
                .set_u8(reg::SM + 8 + 7, (pdi & !0x02) | (activate & 0x02));
        }
        self.update_sm_status();
    }

    /// Serves a full SM0 into an empty SM1 (module docs).
    fn service_mailbox(&mut self) {
        if !self.sm0_full || self.sm1_full {
            return;
        }
        let state = self.al_state();
        if state == AlState::Init || state == AlState::Boot {
            // No mailbox in Init: the request is dropped.
            self.sm0_full = false;
            self.update_sm_status();
            return;
        }
        let sm0 = self.sync_manager(0);
        let sm1 = self.sync_manager(1);
        let mut request = [0u8; sii::MAILBOX_SIZE as usize];
        let n = usize::from(sm0.length).min(request.len());
        if let Some(src) = self.regs.slice(sm0.start, n) {
            request[..n].copy_from_slice(src);
        }
        self.sm0_full = false;
        let m = usize::from(sm1.length).min(sii::MAILBOX_SIZE as usize);
        let mut response = [0u8; sii::MAILBOX_SIZE as usize];
        let reply = self
            .sdo
            .serve(&mut self.od, &request[..n], state, &mut response[..m]);
        if let MailboxReply::Response(len) = reply
            && sm1.enabled
        {
            self.regs.set(sm1.start, &response[..m]);
            self.sm1_full = true;
            self.sm1_last_len = len;
        }
        self.update_sm_status();
    }

    fn set_al(&mut self, state: AlState, error: Option<u16>) {
        let mut status = state.code();
        if let Some(code) = error {
            status |= 0x10;
            self.regs.set_u16(reg::AL_STATUS_CODE, code);
        }
        self.regs.set_u16(reg::AL_STATUS, status);
    }

    /// A write to AL control (module docs).
    fn al_control(&mut self, now: u64) {
        let control = self.regs.u16(reg::AL_CONTROL);
        let status = self.regs.u16(reg::AL_STATUS);
        let ack = control & 0x10 != 0;
        let current = self.al_state();
        if status & 0x10 != 0 {
            if !ack {
                return;
            }
            self.regs.set_u16(reg::AL_STATUS_CODE, 0);
            self.set_al(current, None);
        }
        let Some(requested) = AlState::from_code(control & 0x0F) else {
            self.set_al(current, Some(al_status::UNKNOWN_STATE));
            return;
        };
        use AlState::{Boot, Init, Op, PreOp, SafeOp};
        let result = match (current, requested) {
            (a, b) if a == b => Ok(()),
            (_, Boot) => Err(al_status::NO_BOOTSTRAP),
            (_, Init) => Ok(()),
            (Init, PreOp) => self.check_mailbox(),
            (SafeOp | Op, PreOp) => Ok(()),
            (PreOp, SafeOp) => self.check_process_data(),
            (Op, SafeOp) => Ok(()),
            (SafeOp, Op) => self.check_sync(),
            _ => Err(al_status::INVALID_CHANGE),
        };
        match result {
            Ok(()) => {
                if requested == Init {
                    self.sm0_full = false;
                    self.sm1_full = false;
                    self.sdo = SdoServer::default();
                    self.update_sm_status();
                }
                if requested == Op && current != Op {
                    self.watchdog_from = now;
                    self.watchdog_expired = false;
                    self.regs.set_u16(reg::WATCHDOG_SM_STATUS, 1);
                }
                self.set_al(requested, None);
            }
            Err(code) => self.set_al(current, Some(code)),
        }
    }

    fn check_mailbox(&self) -> Result<(), u16> {
        let sm0 = self.sync_manager(0);
        let sm1 = self.sync_manager(1);
        let ok = sm0.enabled
            && sm1.enabled
            && sm0.start == sii::MAILBOX_OUT_START
            && sm0.length == sii::MAILBOX_SIZE
            && sm0.control & 0x0F == 0x06
            && sm1.start == sii::MAILBOX_IN_START
            && sm1.length == sii::MAILBOX_SIZE
            && sm1.control & 0x0F == 0x02;
        if ok {
            Ok(())
        } else {
            Err(al_status::INVALID_MAILBOX)
        }
    }

    fn check_process_data(&self) -> Result<(), u16> {
        let check = |sm: SyncManager, size: u16, mode: u8, start: u16, code: u16| {
            let ok = if size == 0 {
                !sm.enabled || sm.length == 0
            } else {
                sm.enabled && sm.length == size && sm.control & 0x0F == mode && sm.start == start
            };
            if ok { Ok(()) } else { Err(code) }
        };
        check(
            self.sync_manager(2),
            self.od.pdo_size(true),
            0x04,
            sii::OUTPUTS_START,
            al_status::INVALID_OUTPUTS,
        )?;
        check(
            self.sync_manager(3),
            self.od.pdo_size(false),
            0x00,
            sii::INPUTS_START,
            al_status::INVALID_INPUTS,
        )
    }

    fn check_sync(&self) -> Result<(), u16> {
        let wants_sync0 = self.od.value(0x1C32, 1) == 2;
        if wants_sync0 && self.clock.sync0_next.is_none() {
            Err(al_status::INVALID_DC_SYNC)
        } else {
            Ok(())
        }
    }

    /// The DC latch of a write to 0x0900 (module docs).
    fn latch(&mut self, now: u64) {
        let p = u64::from(self.position);
        let n = u64::from(self.ring_len.max(1));
        let port0 = now + p * HOP_NS;
        self.regs.set_u32(reg::DC_RECEIVE_TIME_PORT0, port0 as u32);
        if self.position + 1 < self.ring_len {
            let port1 = now + (2 * (n - 1) - p) * HOP_NS;
            self.regs
                .set_u32(reg::DC_RECEIVE_TIME_PORT0 + 4, port1 as u32);
        }
        self.regs.set_u64(reg::DC_RECEIVE_TIME_EPU, port0);
    }

    /// A write of `written` to the system time (module docs); `wide`: all
    /// 64 bits were written, else the low 32.
    fn time_control(&mut self, written: u64, wide: bool, now: u64) {
        let own = self.system_time(now);
        let received = written.wrapping_add(u64::from(self.regs.u32(reg::DC_SYSTEM_TIME_DELAY)));
        let diff = if wide {
            received.wrapping_sub(own) as i64
        } else {
            i64::from((received as u32).wrapping_sub(own as u32) as i32)
        };
        let magnitude = diff.unsigned_abs().min(0x7FFF_FFFF) as u32;
        let sign = if diff > 0 { 1u32 << 31 } else { 0 };
        self.regs
            .set_u32(reg::DC_SYSTEM_TIME_DIFFERENCE, sign | magnitude);
        let offset = self.regs.u64(reg::DC_SYSTEM_TIME_OFFSET);
        self.regs.set_u64(
            reg::DC_SYSTEM_TIME_OFFSET,
            offset.wrapping_add((diff / 4) as u64),
        );
    }

    /// A write to DC activation (module docs).
    fn activate_sync(&mut self, now: u64) {
        let activation = self.regs.u8(reg::DC_ACTIVATION);
        let cycle = u64::from(self.regs.u32(reg::DC_SYNC0_CYCLE));
        if activation & 0x03 != 0x03 || cycle == 0 {
            self.clock.sync0_next = None;
            return;
        }
        let start = self.regs.u64(reg::DC_START_TIME);
        let t = self.system_time(now);
        let next = if start > t {
            start
        } else {
            start.saturating_add(((t - start) / cycle + 1).saturating_mul(cycle))
        };
        self.clock.sync0_next = Some(next);
        self.od.set_value(0x1C32, 2, cycle as u32);
        self.od.set_value(0x1C33, 2, cycle as u32);
    }

    /// The local time of the next SYNC0, if SYNC0 runs.
    #[must_use]
    pub fn next_sync0_local(&self) -> Option<u64> {
        let offset = self.regs.u64(reg::DC_SYSTEM_TIME_OFFSET);
        self.clock.sync0_next.map(|s| s.wrapping_sub(offset))
    }

    /// The SYNC0 cycle (ns), if SYNC0 runs.
    #[must_use]
    pub fn sync0_cycle(&self) -> Option<u64> {
        self.clock
            .sync0_next
            .map(|_| u64::from(self.regs.u32(reg::DC_SYNC0_CYCLE)))
    }

    /// A SYNC0 pulse happened at (or before) local time `now`: the next
    /// one is scheduled, skipping any that passed.
    pub fn sync0_pulse(&mut self, now: u64) {
        let cycle = u64::from(self.regs.u32(reg::DC_SYNC0_CYCLE)).max(1);
        let t = self.system_time(now);
        if let Some(next) = self.clock.sync0_next {
            let n = if t >= next { (t - next) / cycle + 1 } else { 1 };
            self.clock.sync0_next = Some(next.saturating_add(n.saturating_mul(cycle)));
            self.regs.set_u8(reg::DC_SYNC0_STATUS, 1);
        }
    }

    /// Checks the SyncManager watchdog at local time `now`; `true` if it
    /// has just expired (the SubDevice then is in Safe-Op with 0x001B).
    pub fn check_watchdog(&mut self, now: u64) -> bool {
        let sm2 = self.sync_manager(2);
        let time = u64::from(self.regs.u16(reg::WATCHDOG_SM));
        let divider = u64::from(self.regs.u16(reg::WATCHDOG_DIVIDER));
        let limit = time * (divider + 2) * 40;
        if self.al_state() != AlState::Op
            || self.watchdog_expired
            || time == 0
            || !sm2.enabled
            || sm2.control & 0x40 == 0
            || now.saturating_sub(self.watchdog_from) <= limit
        {
            return false;
        }
        self.watchdog_expired = true;
        self.regs.set_u16(reg::WATCHDOG_SM_STATUS, 0);
        let count = self.regs.u8(reg::WATCHDOG_SM_COUNTER);
        self.regs
            .set_u8(reg::WATCHDOG_SM_COUNTER, count.saturating_add(1));
        self.set_al(AlState::SafeOp, Some(al_status::SM_WATCHDOG));
        true
    }

    /// The outputs buffer (SM2's bytes), if SM2 is enabled.
    #[must_use]
    pub fn outputs(&self) -> Option<&[u8]> {
        let sm = self.sync_manager(2);
        if sm.enabled {
            self.regs.slice(sm.start, usize::from(sm.length))
        } else {
            None
        }
    }

    /// Packs the inputs (the TxPDO) into SM3's buffer.
    pub fn write_inputs(&mut self) {
        let sm = self.sync_manager(3);
        if !sm.enabled {
            return;
        }
        let mut buffer = [0u8; crate::coe::MAX_PDO_BYTES];
        let n = usize::from(sm.length).min(buffer.len());
        if let Some(src) = self.regs.slice(sm.start, n) {
            buffer[..n].copy_from_slice(src);
        }
        self.od.pack_inputs(&mut buffer[..n]);
        self.regs.set(sm.start, &buffer[..n]);
    }

    /// One logical datagram through the FMMUs: LRD (`read`), LWR
    /// (`write`) or LRW (both) over the logical bytes
    /// `[logical, logical + data.len())`. Returns the working counter
    /// increment: +1 if a read FMMU matched, +2 (LRW) or +1 (LWR) if a
    /// write FMMU did.
    pub fn logical(
        &mut self,
        logical: u32,
        data: &mut [u8],
        read: bool,
        write: bool,
        now: u64,
    ) -> u16 {
        let mut wrote = false;
        let mut did_read = false;
        // Writes first (with the data as it arrived), then reads.
        for pass in [true, false] {
            if (pass && !write) || (!pass && !read) {
                continue;
            }
            for f in 0..reg::FMMU_COUNT {
                let base = reg::FMMU + 16 * u16::from(f);
                if self.regs.u8(base + 12) & 1 == 0 {
                    continue;
                }
                let kind = self.regs.u8(base + 11);
                if (pass && kind & 0x02 == 0) || (!pass && kind & 0x01 == 0) {
                    continue;
                }
                let ls = u64::from(self.regs.u32(base));
                let len = u64::from(self.regs.u16(base + 4));
                let phys = self.regs.u16(base + 8);
                let lo = u64::from(logical).max(ls);
                let hi = (u64::from(logical) + data.len() as u64).min(ls + len);
                if lo >= hi {
                    continue;
                }
                let d0 = (lo - u64::from(logical)) as usize;
                let n = (hi - lo) as usize;
                let p = phys.wrapping_add((lo - ls) as u16);
                let Some(chunk) = data.get_mut(d0..d0 + n) else {
                    continue;
                };
                if pass {
                    wrote |= self.write(p, chunk, now);
                } else {
                    did_read |= self.read(p, chunk, now);
                }
            }
        }
        let mut wkc = 0;
        if did_read {
            wkc += 1;
        }
        if wrote {
            wkc += if read { 2 } else { 1 };
        }
        wkc
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device() -> SubDevice {
        SubDevice::new(
            &Identity {
                vendor_id: 0x7E57_0402,
                product_code: 0x402,
                revision: 1,
                serial: 1,
                name: "PM limb drive",
                alias: 1,
                rated_torque_mnm: 1270,
                max_torque_permille: 3000,
            },
            0,
            4,
            100,
        )
    }

    fn sm(d: &mut SubDevice, n: u16, start: u16, len: u16, control: u8) {
        let mut b = [0u8; 8];
        b[0..2].copy_from_slice(&start.to_le_bytes());
        b[2..4].copy_from_slice(&len.to_le_bytes());
        b[4] = control;
        b[6] = 1;
        assert!(d.write(reg::SM + 8 * n, &b, 0));
    }

    fn request(d: &mut SubDevice, state: u16) {
        assert!(d.write(reg::AL_CONTROL, &state.to_le_bytes(), 0));
    }

    #[test]
    fn al_state_machine_refuses_with_codes_and_needs_an_acknowledge() {
        let mut d = device();
        request(&mut d, 4);
        assert_eq!(d.registers().u16(reg::AL_STATUS), 0x11, "Init + error");
        assert_eq!(
            d.registers().u16(reg::AL_STATUS_CODE),
            al_status::INVALID_CHANGE
        );
        // Without the acknowledge the error stays, even for a valid request.
        sm(&mut d, 0, 0x1000, 128, 0x26);
        sm(&mut d, 1, 0x1080, 128, 0x22);
        request(&mut d, 2);
        assert_eq!(d.registers().u16(reg::AL_STATUS), 0x11);
        request(&mut d, 0x12);
        assert_eq!(d.al_state(), AlState::PreOp);
        assert_eq!(d.registers().u16(reg::AL_STATUS_CODE), 0);
        // SM2/SM3 not set up: invalid output configuration.
        request(&mut d, 4);
        assert_eq!(d.registers().u16(reg::AL_STATUS), 0x12);
        assert_eq!(
            d.registers().u16(reg::AL_STATUS_CODE),
            al_status::INVALID_OUTPUTS
        );
        sm(&mut d, 2, 0x1100, 5, 0x64);
        sm(&mut d, 3, 0x1180, 17, 0x20);
        request(&mut d, 0x14);
        assert_eq!(d.al_state(), AlState::SafeOp);
        request(&mut d, 3);
        assert_eq!(
            d.registers().u16(reg::AL_STATUS_CODE),
            al_status::NO_BOOTSTRAP
        );
        request(&mut d, 0x17);
        assert_eq!(
            d.registers().u16(reg::AL_STATUS_CODE),
            al_status::UNKNOWN_STATE
        );
        request(&mut d, 0x18);
        assert_eq!(d.al_state(), AlState::Op);
        request(&mut d, 1);
        assert_eq!(d.al_state(), AlState::Init);
    }

    #[test]
    fn init_to_preop_needs_the_sii_mailbox() {
        let mut d = device();
        sm(&mut d, 0, 0x1000, 64, 0x26);
        sm(&mut d, 1, 0x1080, 128, 0x22);
        request(&mut d, 2);
        assert_eq!(
            d.registers().u16(reg::AL_STATUS_CODE),
            al_status::INVALID_MAILBOX
        );
    }

    /// An SDO upload request of `index:sub` (ETG.1000.6 Table 41).
    fn upload(index: u16, sub: u8) -> [u8; 16] {
        let mut m = [0u8; 16];
        m[0] = 10; // length
        m[5] = 0x13; // counter 1, CoE
        m[6..8].copy_from_slice(&(2u16 << 12).to_le_bytes()); // SDO request
        m[8] = 0x40;
        m[9..11].copy_from_slice(&index.to_le_bytes());
        m[11] = sub;
        m
    }

    #[test]
    fn mailbox_rules_and_an_sdo_upload() {
        let mut d = device();
        sm(&mut d, 0, 0x1000, 128, 0x26);
        sm(&mut d, 1, 0x1080, 128, 0x22);
        request(&mut d, 2);
        let mut out = [0u8; 128];
        assert!(!d.read(0x1080, &mut out, 0), "SM1 empty: refused");
        let mut m = [0u8; 128];
        m[..16].copy_from_slice(&upload(0x1018, 1));
        assert!(d.write(0x1000, &m, 0));
        assert_eq!(d.registers().u8(reg::SM + 13) & 0x08, 0x08, "SM1 full");
        assert!(d.read(0x1080, &mut out, 0));
        assert_eq!(out[5] & 0x0F, 3, "CoE");
        assert_eq!(out[8], 0x43, "expedited upload of 4 bytes");
        assert_eq!(
            u32::from_le_bytes([out[12], out[13], out[14], out[15]]),
            0x7E57_0402
        );
        assert!(!d.read(0x1080, &mut out, 0), "read once: empty again");
        // Unknown object: abort 0x06020000.
        m[..16].copy_from_slice(&upload(0x5555, 0));
        assert!(d.write(0x1000, &m, 0));
        assert!(d.read(0x1080, &mut out, 0));
        assert_eq!(out[8], 0x80);
        assert_eq!(
            u32::from_le_bytes([out[12], out[13], out[14], out[15]]),
            0x0602_0000
        );
        // A request while the answer is unread waits; a third is refused.
        m[..16].copy_from_slice(&upload(0x1000, 0));
        assert!(d.write(0x1000, &m, 0));
        assert!(d.write(0x1000, &m, 0), "SM0 was served into SM1 at once");
        assert!(
            !d.write(0x1000, &m, 0),
            "SM1 still full: SM0 stays full, refused"
        );
    }

    #[test]
    fn dc_latch_offsets_and_sync0() {
        let mut d = SubDevice::new(
            &Identity {
                vendor_id: 1,
                product_code: 2,
                revision: 3,
                serial: 4,
                name: "x",
                alias: 2,
                rated_torque_mnm: 1,
                max_torque_permille: 1,
            },
            1,
            4,
            100,
        );
        assert!(d.write(reg::DC_RECEIVE_TIME_PORT0, &[0; 4], 1_000));
        let r = d.registers();
        assert_eq!(r.u32(reg::DC_RECEIVE_TIME_PORT0), 1_100);
        assert_eq!(
            r.u32(reg::DC_RECEIVE_TIME_PORT0 + 4),
            1_000 + 5 * HOP_NS as u32
        );
        assert_eq!(r.u64(reg::DC_RECEIVE_TIME_EPU), 1_100);
        assert!(d.write(reg::DC_SYSTEM_TIME_OFFSET, &5_000_000u64.to_le_bytes(), 0));
        let mut t = [0u8; 8];
        assert!(d.read(reg::DC_SYSTEM_TIME, &mut t, 2_000));
        assert_eq!(u64::from_le_bytes(t), 5_002_000);
        // SYNC0 at 1 ms from a start time in the past: the next cycle ahead.
        assert!(d.write(reg::DC_SYNC0_CYCLE, &1_000_000u32.to_le_bytes(), 0));
        assert!(d.write(reg::DC_START_TIME, &4_000_000u64.to_le_bytes(), 0));
        assert!(d.write(reg::DC_ACTIVATION, &[3], 2_000));
        assert_eq!(d.next_sync0_local(), Some(1_000_000));
        d.sync0_pulse(1_000_000);
        assert_eq!(d.next_sync0_local(), Some(2_000_000));
        // A written system time 400 ns ahead: the difference shows, a
        // quarter of it is corrected.
        assert!(d.write(reg::DC_SYSTEM_TIME, &5_002_400u64.to_le_bytes(), 2_000));
        assert_eq!(
            d.registers().u32(reg::DC_SYSTEM_TIME_DIFFERENCE),
            0x8000_0000 | 400
        );
        assert_eq!(d.system_time(2_000), 5_002_100);
    }
}
