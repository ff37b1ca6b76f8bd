//! The gateway's EtherCAT MainDevice: ethercrab's protocol on a frame
//! loop of our own, the bring-up of the four drives and the scan.
//!
//! ## The frame loop (no allocation, no dying receive task)
//! ethercrab's `std::tx_rx_task` allocates a receive buffer on every
//! poll and ends on the first frame it cannot match (a duplicated or
//! unexpected reply: an open upstream issue), after which every PDU times
//! out. The gateway uses ethercrab's split storage instead
//! ([`PduTx`]/[`PduRx`]) and drives its futures with [`block_on`] on one
//! thread: poll the future; send every frame it queued on the raw socket
//! ([`crate::socket`]); wait for replies up to [`PUMP_WAIT_NS`] and hand
//! each to [`PduRx::receive_frame`] from a preallocated buffer. A frame
//! it cannot match is counted ([`IoCounters::unmatched`]) and dropped;
//! the loop goes on, and the PDU it did not answer times out or is
//! answered by its retry (docs/ethercat.md, fault table).
//!
//! ## Bring-up ([`bring_up`])
//! Scan; check the number of drives, each one's identity (0x1018 as the
//! SII reports it: vendor, product, revision) and its ring position (limb
//! k at position k − 1 with station alias k); map the PDOs through CoE
//! in PRE-OP ([`RX_MAPPING`], [`TX_MAPPING`]: 0x1C12/0x1C13 cleared,
//! 0x1600/0x1A00 written, assigned again); set cyclic synchronous torque
//! (0x6060 = 10) and SYNC0 sync mode (0x1C32:01 = 2); check the process
//! image's sizes; let the clocks settle; DC SYNC0 at the bus cycle; SAFE-OP,
//! OP. A refused transition reports each drive's AL state and AL status
//! code (register 0x0130, 0x0134).

use crate::cia402::{error_name, state_of};
use crate::coe::{LIMB_FORCE, PdoEntry, data_type};
use crate::gateway_config::GatewayConfig;
use crate::socket::RawSocket;
use core::future::Future;
use core::pin::pin;
use core::task::{Context, Poll, Waker};
use core::time::Duration;
use ethercrab::subdevice_group::{DcConfiguration, HasDc, Op, PreOp};
use ethercrab::{
    AlStatusCode, Command, DcSync, DefaultLock, MainDevice, MainDeviceConfig, PduRx, PduTx,
    SubDeviceGroup, Timeouts, std::ethercat_now,
};
use pm_daemon::clock::{monotonic_ns, wait_readable};

/// Most SubDevices the gateway's group holds.
pub const MAX_SUBDEVICES: usize = 8;
/// The process image's size (bytes).
pub const PDI_LEN: usize = 256;
/// The drives: limbs 1–4.
pub const DRIVES: usize = 4;
/// Longest wait for replies per pump (ns): the futures are polled again
/// after it, so that their timeouts run.
pub const PUMP_WAIT_NS: u64 = 200_000;

/// The ring's group in OP with DC.
pub type OpGroup = SubDeviceGroup<MAX_SUBDEVICES, PDI_LEN, DefaultLock, Op, HasDc>;
/// The group as scanned.
pub type PreOpGroup = SubDeviceGroup<MAX_SUBDEVICES, PDI_LEN, DefaultLock, PreOp>;

const fn mapped(index: u16, bits: u8, data_type: u8) -> PdoEntry {
    PdoEntry {
        index,
        subindex: 0,
        bits,
        data_type,
    }
}

/// The RxPDO the gateway maps (0x1600): controlword, target torque,
/// modes of operation.
pub const RX_MAPPING: [PdoEntry; 3] = [
    mapped(0x6040, 16, data_type::UINT16),
    mapped(0x6071, 16, data_type::INT16),
    mapped(0x6060, 8, data_type::INT8),
];

/// The TxPDO the gateway maps (0x1A00): statusword, position actual,
/// velocity actual, torque actual, modes of operation display, measured
/// limb force, error code.
pub const TX_MAPPING: [PdoEntry; 7] = [
    mapped(0x6041, 16, data_type::UINT16),
    mapped(0x6064, 32, data_type::INT32),
    mapped(0x606C, 32, data_type::INT32),
    mapped(0x6077, 16, data_type::INT16),
    mapped(0x6061, 8, data_type::INT8),
    mapped(LIMB_FORCE, 32, data_type::INT32),
    mapped(0x603F, 16, data_type::UINT16),
];

/// Bytes of [`RX_MAPPING`] per drive.
pub const RX_BYTES: usize = 5;
/// Bytes of [`TX_MAPPING`] per drive.
pub const TX_BYTES: usize = 19;

/// One drive's inputs ([`TX_MAPPING`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Inputs {
    /// 0x6041.
    pub statusword: u16,
    /// 0x6064 (increments).
    pub position: i32,
    /// 0x606C (increments/s).
    pub velocity: i32,
    /// 0x6077 (‰ of rated).
    pub torque: i16,
    /// 0x6061.
    pub mode: i8,
    /// The limb's load cell (mN).
    pub limb_force_mn: i32,
    /// 0x603F.
    pub error_code: u16,
}

impl Inputs {
    /// Decodes [`TX_BYTES`] bytes; `None` if shorter.
    #[must_use]
    pub fn decode(b: &[u8]) -> Option<Self> {
        let b: &[u8; TX_BYTES] = b.get(..TX_BYTES)?.try_into().ok()?;
        let i32_at = |k: usize| i32::from_le_bytes([b[k], b[k + 1], b[k + 2], b[k + 3]]);
        Some(Self {
            statusword: u16::from_le_bytes([b[0], b[1]]),
            position: i32_at(2),
            velocity: i32_at(6),
            torque: i16::from_le_bytes([b[10], b[11]]),
            mode: b[12] as i8,
            limb_force_mn: i32_at(13),
            error_code: u16::from_le_bytes([b[17], b[18]]),
        })
    }
}

/// One drive's outputs ([`RX_MAPPING`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Outputs {
    /// 0x6040.
    pub controlword: u16,
    /// 0x6071 (‰ of rated).
    pub target_torque: i16,
    /// 0x6060.
    pub mode: i8,
}

impl Outputs {
    /// Encodes into the first [`RX_BYTES`] bytes of `b` (nothing if shorter).
    pub fn encode(&self, b: &mut [u8]) {
        if let Some(b) = b.get_mut(..RX_BYTES) {
            b[0..2].copy_from_slice(&self.controlword.to_le_bytes());
            b[2..4].copy_from_slice(&self.target_torque.to_le_bytes());
            b[4] = self.mode as u8;
        }
    }
}

/// Cyclic synchronous torque (0x6060).
pub const MODE_CST: i8 = 10;

/// What the frame loop counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IoCounters {
    /// Frames sent.
    pub sent: u64,
    /// Frames that failed to send.
    pub send_errors: u64,
    /// EtherCAT frames received and matched to a PDU.
    pub received: u64,
    /// Frames received that matched no PDU in flight (a duplicate, a late
    /// reply after its timeout, a corrupt one): dropped.
    pub unmatched: u64,
}

/// The frame loop's half of ethercrab (module docs).
pub struct BusIo<'sto> {
    tx: PduTx<'sto>,
    rx: PduRx<'sto>,
    socket: RawSocket,
    buffer: [u8; 2048],
    /// The counters.
    pub counters: IoCounters,
    /// When the last frame went out (`CLOCK_MONOTONIC`, ns).
    pub last_send_ns: u64,
    /// When the last matched frame came in (ns).
    pub last_receive_ns: u64,
    /// The capture, if any: every frame sent and received.
    pub capture: Option<crate::capture::Capture>,
}

impl core::fmt::Debug for BusIo<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("BusIo")
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl<'sto> BusIo<'sto> {
    /// The frame loop on `socket` for ethercrab's `tx` and `rx`.
    #[must_use]
    pub fn new(tx: PduTx<'sto>, rx: PduRx<'sto>, socket: RawSocket) -> Self {
        Self {
            tx,
            rx,
            socket,
            buffer: [0; 2048],
            counters: IoCounters::default(),
            last_send_ns: 0,
            last_receive_ns: 0,
            capture: None,
        }
    }

    /// Sends every queued frame, then receives until `until_ns` or, once
    /// something was received, until the socket is empty.
    pub fn pump(&mut self, until_ns: u64) {
        while let Some(frame) = self.tx.next_sendable_frame() {
            let socket = &self.socket;
            let capture = &mut self.capture;
            let sent = frame.send_blocking(|bytes| {
                if let Some(c) = capture.as_mut() {
                    c.frame(bytes);
                }
                socket
                    .send(bytes)
                    .map(|()| bytes.len())
                    .map_err(|_| ethercrab::error::Error::SendFrame)
            });
            match sent {
                Ok(_) => {
                    self.counters.sent += 1;
                    self.last_send_ns = monotonic_ns();
                }
                Err(_) => self.counters.send_errors += 1,
            }
        }
        if !wait_readable(self.socket.raw_fd(), until_ns) {
            return;
        }
        while let Ok(Some(received)) = self.socket.receive(&mut self.buffer) {
            if received.outgoing {
                continue;
            }
            let Some(frame) = self.buffer.get(..received.len) else {
                continue;
            };
            if let Some(c) = self.capture.as_mut() {
                c.frame(frame);
            }
            match self.rx.receive_frame(frame) {
                Ok(ethercrab::ReceiveAction::Processed) => {
                    self.counters.received += 1;
                    self.last_receive_ns = monotonic_ns();
                }
                Ok(ethercrab::ReceiveAction::Ignored) => {}
                Err(_) => self.counters.unmatched += 1,
            }
        }
    }
}

/// Runs `future` to completion on this thread, pumping `io` between
/// polls (module docs). Allocation-free; ethercrab's timeouts run on
/// async-io's timer thread.
pub fn block_on<F: Future>(io: &mut BusIo<'_>, future: F) -> F::Output {
    let mut future = pin!(future);
    let mut cx = Context::from_waker(Waker::noop());
    loop {
        if let Poll::Ready(v) = future.as_mut().poll(&mut cx) {
            return v;
        }
        io.pump(monotonic_ns() + PUMP_WAIT_NS);
    }
}

/// The MainDevice's timeouts and settings.
#[must_use]
pub fn main_device_settings() -> (Timeouts, MainDeviceConfig) {
    (
        Timeouts {
            wait_loop_delay: Duration::from_millis(2),
            state_transition: Duration::from_secs(10),
            pdu: Duration::from_millis(100),
            mailbox_response: Duration::from_millis(2000),
            ..Timeouts::default()
        },
        MainDeviceConfig {
            dc_static_sync_iterations: 2000,
            ..MainDeviceConfig::default()
        },
    )
}

/// A start-up failure, with what a commissioning engineer needs to fix it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{stage}: {message}")]
pub struct BringUpError {
    /// The stage (`scan`, `identity`, `mapping`, `safe-op`, …).
    pub stage: &'static str,
    /// What went wrong.
    pub message: String,
}

fn fail<T>(stage: &'static str, message: impl Into<String>) -> Result<T, BringUpError> {
    Err(BringUpError {
        stage,
        message: message.into(),
    })
}

/// Scans the ring (INIT → PRE-OP) and checks the drives against
/// `config`: four, each with the configured identity, limb k at ring
/// position k − 1 with station alias k, CiA 402 with cyclic synchronous
/// torque.
///
/// # Errors
/// [`BringUpError`] naming the drive and what differs.
pub async fn scan_and_check<'sto>(
    md: &'sto MainDevice<'sto>,
    config: &GatewayConfig,
) -> Result<PreOpGroup, BringUpError> {
    let group = md
        .init_single_group::<MAX_SUBDEVICES, PDI_LEN>(ethercat_now)
        .await
        .or_else(|e| fail("scan", format!("{e}")))?;
    check(md, &group, config).await?;
    Ok(group)
}

/// The checks of [`scan_and_check`] on a scanned group.
async fn check<'sto>(
    md: &'sto MainDevice<'sto>,
    group: &PreOpGroup,
    config: &GatewayConfig,
) -> Result<(), BringUpError> {
    if group.len() != DRIVES {
        return fail(
            "scan",
            format!(
                "{} SubDevices on the ring, the head has {DRIVES} drives",
                group.len()
            ),
        );
    }
    let want = &config.identity;
    for (k, sd) in group.iter(md).enumerate() {
        let limb = k + 1;
        let id = sd.identity();
        if (id.vendor_id, id.product_id, id.revision)
            != (want.vendor_id, want.product_code, want.revision)
        {
            return fail(
                "identity",
                format!(
                    "limb {limb} (ring position {k}): vendor {:#010x} product {:#010x} revision {}, \
                     the configuration wants {:#010x} {:#010x} {}",
                    id.vendor_id,
                    id.product_id,
                    id.revision,
                    want.vendor_id,
                    want.product_code,
                    want.revision
                ),
            );
        }
        if usize::from(sd.alias_address()) != limb {
            return fail(
                "identity",
                format!(
                    "ring position {k} has station alias {}: limb {limb} must be there \
                     (alias = limb number); is the cabling in limb order?",
                    sd.alias_address()
                ),
            );
        }
        let device_type: u32 = sd
            .sdo_read(0x1000, 0)
            .await
            .or_else(|e| fail("identity", format!("limb {limb}: 0x1000: {e}")))?;
        if device_type & 0xFFFF != 402 {
            return fail(
                "identity",
                format!("limb {limb}: device type {device_type:#010x} is not a CiA 402 drive"),
            );
        }
        let modes: u32 = sd
            .sdo_read(0x6502, 0)
            .await
            .or_else(|e| fail("identity", format!("limb {limb}: 0x6502: {e}")))?;
        if modes & (1 << 9) == 0 {
            return fail(
                "identity",
                format!(
                    "limb {limb}: supported drive modes {modes:#010x} lack cyclic synchronous \
                     torque (bit 9)"
                ),
            );
        }
    }
    Ok(())
}

/// A future that is ready at `CLOCK_MONOTONIC` time `.0` (ns; [`block_on`]
/// polls it at least every [`PUMP_WAIT_NS`]).
struct Until(u64);

impl Future for Until {
    type Output = ();
    fn poll(self: core::pin::Pin<&mut Self>, _: &mut Context<'_>) -> Poll<()> {
        if monotonic_ns() >= self.0 {
            Poll::Ready(())
        } else {
            Poll::Pending
        }
    }
}

async fn write_mapping(
    sd: &ethercrab::SubDeviceRef<'_, &ethercrab::SubDevice>,
    assign: u16,
    pdo: u16,
    entries: &[PdoEntry],
) -> Result<(), ethercrab::error::Error> {
    sd.sdo_write(assign, 0, 0u8).await?;
    sd.sdo_write(pdo, 0, 0u8).await?;
    for (i, e) in entries.iter().enumerate() {
        sd.sdo_write(pdo, i as u8 + 1, e.code()).await?;
    }
    sd.sdo_write(pdo, 0, entries.len() as u8).await?;
    sd.sdo_write(assign, 1, pdo).await?;
    sd.sdo_write(assign, 0, 1u8).await?;
    Ok(())
}

/// Reads every drive's AL state and AL status code (registers 0x0130,
/// 0x0134) for an error message (the drives at configured `addresses`,
/// in limb order).
pub async fn al_report<'sto>(md: &'sto MainDevice<'sto>, addresses: &[u16]) -> String {
    let mut out = Vec::new();
    for (k, &a) in addresses.iter().enumerate() {
        let state: Result<u16, _> = Command::fprd(a, 0x0130).receive(md).await;
        let code: Result<u16, _> = Command::fprd(a, 0x0134).receive(md).await;
        out.push(match (state, code) {
            (Ok(s), Ok(c)) => format!(
                "limb {}: AL state {:#04x}{}, AL status code {c:#06x} ({})",
                k + 1,
                s & 0x0F,
                if s & 0x10 != 0 { " (error)" } else { "" },
                AlStatusCode::from(c)
            ),
            _ => format!("limb {}: no answer", k + 1),
        });
    }
    out.join("; ")
}

/// Brings the checked group to OP with DC SYNC0 at the bus cycle (module
/// docs).
///
/// # Errors
/// [`BringUpError`]; a refused transition names each drive's AL state and
/// status code.
pub async fn bring_up<'sto>(
    md: &'sto MainDevice<'sto>,
    mut group: PreOpGroup,
    config: &GatewayConfig,
) -> Result<OpGroup, BringUpError> {
    let addresses: Vec<u16> = group.iter(md).map(|sd| sd.configured_address()).collect();
    for mut sd in group.iter_mut(md) {
        sd.set_dc_sync(DcSync::Sync0);
    }
    for (k, sd) in group.iter(md).enumerate() {
        let limb = k + 1;
        let sd = &sd;
        let configure = async {
            write_mapping(sd, 0x1C12, 0x1600, &RX_MAPPING).await?;
            write_mapping(sd, 0x1C13, 0x1A00, &TX_MAPPING).await?;
            sd.sdo_write(0x6060, 0, MODE_CST).await?;
            sd.sdo_write(0x1C32, 1, 2u16).await?;
            Ok::<(), ethercrab::error::Error>(())
        };
        configure
            .await
            .or_else(|e| fail("mapping", format!("limb {limb}: {e}")))?;
    }
    let group = match group.into_pre_op_pdi(md).await {
        Ok(g) => g,
        Err(e) => {
            return fail(
                "mapping",
                format!("{e}: {}", al_report(md, &addresses).await),
            );
        }
    };
    for (k, sd) in group.iter(md).enumerate() {
        let io = sd.io_raw();
        if (io.outputs().len(), io.inputs().len()) != (RX_BYTES, TX_BYTES) {
            return fail(
                "mapping",
                format!(
                    "limb {}: process data {} bytes out, {} in; the mapping needs {RX_BYTES} and \
                     {TX_BYTES}",
                    k + 1,
                    io.outputs().len(),
                    io.inputs().len()
                ),
            );
        }
    }
    for _ in 0..200 {
        group
            .tx_rx_sync_system_time(md)
            .await
            .or_else(|e| fail("dc", format!("{e}")))?;
    }
    let period = Duration::from_nanos(config.bus.period_ns());
    let group = group
        .configure_dc_sync(
            md,
            DcConfiguration {
                start_delay: Duration::from_millis(50),
                sync0_period: period,
                sync0_shift: Duration::from_nanos(config.bus.sync0_shift_ns()),
            },
        )
        .await
        .or_else(|e| fail("dc", format!("{e}")))?;
    let group = match group.into_safe_op(md).await {
        Ok(g) => g,
        Err(e) => {
            return fail(
                "safe-op",
                format!("{e}: {}", al_report(md, &addresses).await),
            );
        }
    };
    let group = match group.request_into_op(md).await {
        Ok(g) => g,
        Err(e) => return fail("op", format!("{e}: {}", al_report(md, &addresses).await)),
    };
    let deadline = monotonic_ns() + 10_000_000_000;
    loop {
        let r = group
            .tx_rx_dc(md)
            .await
            .or_else(|e| fail("op", format!("{e}")))?;
        if r.all_op() {
            return Ok(group);
        }
        if monotonic_ns() > deadline {
            return fail(
                "op",
                format!("not in OP after 10 s: {}", al_report(md, &addresses).await),
            );
        }
        Until(monotonic_ns() + r.extra.next_cycle_wait.as_nanos() as u64).await;
    }
}

/// What `pm-ethercat scan` prints of one SubDevice.
async fn describe<'sto>(
    md: &'sto MainDevice<'sto>,
    sd: &ethercrab::SubDeviceRef<'_, &ethercrab::SubDevice>,
    position: usize,
) -> String {
    let id = sd.identity();
    let mut s = format!(
        "position {position}: address {:#06x}, alias {}, name \"{}\", vendor {:#010x}, product \
         {:#010x}, revision {}, serial {}",
        sd.configured_address(),
        sd.alias_address(),
        sd.name(),
        id.vendor_id,
        id.product_id,
        id.revision,
        id.serial
    );
    let state: Result<u16, _> = Command::fprd(sd.configured_address(), 0x0130)
        .receive(md)
        .await;
    let code: Result<u16, _> = Command::fprd(sd.configured_address(), 0x0134)
        .receive(md)
        .await;
    if let (Ok(state), Ok(code)) = (state, code) {
        s += &format!(
            "\n  AL state {:#04x} ({}), AL status code {}",
            state & 0x0F,
            match state & 0x0F {
                1 => "INIT",
                2 => "PRE-OP",
                3 => "BOOT",
                4 => "SAFE-OP",
                8 => "OP",
                _ => "?",
            },
            AlStatusCode::from(code)
        );
    }
    s += &format!(
        "\n  DC {:?}, propagation delay {} ns",
        sd.dc_support(),
        sd.propagation_delay()
    );
    if let Ok(t) = sd.sdo_read::<u32>(0x1000, 0).await {
        s += &format!(
            "\n  device type {t:#010x}{}",
            if t & 0xFFFF == 402 {
                " (CiA 402 drive)"
            } else {
                ""
            }
        );
    }
    if let Ok(sw) = sd.sdo_read::<u16>(0x6041, 0).await {
        s += &format!(
            "\n  statusword {sw:#06x}: {}",
            state_of(sw).map_or("undefined pattern".into(), |st| format!("{st:?}"))
        );
    }
    if let Ok(code) = sd.sdo_read::<u16>(0x603F, 0).await {
        s += &format!(", error code {code:#06x} ({})", error_name(code));
    }
    if let Ok(modes) = sd.sdo_read::<u32>(0x6502, 0).await {
        s += &format!(
            "\n  supported modes {modes:#010x}{}",
            if modes & (1 << 9) != 0 {
                " (cyclic synchronous torque)"
            } else {
                " (no cyclic synchronous torque)"
            }
        );
    }
    if let Ok(rated) = sd.sdo_read::<u32>(0x6076, 0).await {
        s += &format!(", rated torque {rated} mN·m");
    }
    for (assign, what) in [(0x1C12u16, "RxPDO"), (0x1C13, "TxPDO")] {
        let Ok(n) = sd.sdo_read::<u8>(assign, 0).await else {
            continue;
        };
        for i in 1..=n {
            let Ok(pdo) = sd.sdo_read::<u16>(assign, i).await else {
                continue;
            };
            let count = sd.sdo_read::<u8>(pdo, 0).await.unwrap_or(0);
            let mut entries = Vec::new();
            let mut bits = 0u32;
            for e in 1..=count {
                if let Ok(code) = sd.sdo_read::<u32>(pdo, e).await {
                    bits += code & 0xFF;
                    entries.push(format!(
                        "{:#06x}:{:02x} ({} bit)",
                        code >> 16,
                        (code >> 8) & 0xFF,
                        code & 0xFF
                    ));
                }
            }
            s += &format!(
                "\n  {what} {pdo:#06x}: {} = {} bytes",
                entries.join(", "),
                bits.div_ceil(8)
            );
        }
    }
    s
}

/// `pm-ethercat scan`: every SubDevice on the ring as a commissioning
/// engineer checks it first, then what [`scan_and_check`] says of them.
pub async fn scan_report<'sto>(md: &'sto MainDevice<'sto>, config: &GatewayConfig) -> String {
    let group = match md
        .init_single_group::<MAX_SUBDEVICES, PDI_LEN>(ethercat_now)
        .await
    {
        Ok(g) => g,
        Err(e) => return format!("scan: no ring: {e}"),
    };
    let mut out = format!("scan: {} SubDevices", group.len());
    for (k, sd) in group.iter(md).enumerate() {
        out += "\n";
        out += &describe(md, &sd, k).await;
    }
    let d = &config.drive;
    out += &format!(
        "\nscale: {:.4} N per ‰ of rated torque (the force quantisation), {:.3} nm per \
         increment, zero offset {} m, polarity {}",
        d.force_per_permille(),
        d.length_per_increment() * 1e9,
        d.zero_offset_m,
        d.polarity
    );
    out += &match check(md, &group, config).await {
        Ok(_) => "\ncheck: four drives as configured (identity, ring order, CiA 402, CST)".into(),
        Err(e) => format!("\ncheck: {e}"),
    };
    out
}
