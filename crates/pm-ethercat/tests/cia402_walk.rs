//! Every transition of the CiA 402 power state machine's table, walked
//! over the bus by ethercrab through the controlword in OP (transitions
//! 2–12 and 16), the SyncManager watchdog (13, 14: process data stops)
//! and a fault reset (15). The state after each command is checked
//! against the standard's statusword patterns, written out here.
//!
//! In every state but operation enabled the master commands a large
//! target torque (800 ‰ of the rated torque, about 1.1 kN on a limb) and
//! the position must not change by a single increment: torque outside
//! operation enabled moves nothing.

mod common;

use common::{RingProcess, Veth, privileged};
use core::time::Duration;
use ethercrab::{
    MainDevice, MainDeviceConfig, PduStorage, SubDeviceGroup, Timeouts, std::ethercat_now,
};

static PDU_STORAGE: PduStorage<16, { PduStorage::element_size(1100) }> = PduStorage::new();

/// IEC 61800-7-201 Table 32: (mask, value) of each state's statusword.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum S {
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    Fault,
}

fn state_of(sw: u16) -> Option<S> {
    if sw & 0x4F == 0x40 {
        Some(S::SwitchOnDisabled)
    } else if sw & 0x6F == 0x21 {
        Some(S::ReadyToSwitchOn)
    } else if sw & 0x6F == 0x23 {
        Some(S::SwitchedOn)
    } else if sw & 0x6F == 0x27 {
        Some(S::OperationEnabled)
    } else if sw & 0x6F == 0x07 {
        Some(S::QuickStopActive)
    } else if sw & 0x4F == 0x08 {
        Some(S::Fault)
    } else {
        None
    }
}

const SHUTDOWN: u16 = 0x06;
const SWITCH_ON: u16 = 0x07;
const ENABLE: u16 = 0x0F;
const DISABLE_VOLTAGE: u16 = 0x00;
const QUICK_STOP: u16 = 0x02;
const FAULT_RESET: u16 = 0x80;
const BIG_TORQUE: i16 = 800;

type Group = SubDeviceGroup<8, 128, ethercrab::DefaultLock, ethercrab::subdevice_group::Op>;

struct Bus<'a> {
    maindevice: &'a MainDevice<'a>,
    group: &'a Group,
    holds: [i16; 4],
}

impl Bus<'_> {
    /// `cycles` cycles of `controlword` to every drive, with the hold
    /// torque if it enables them, else the big torque; returns each
    /// drive's (statusword, position) after the last.
    async fn run(&self, controlword: u16, cycles: usize) -> [(u16, i32); 4] {
        let mut last = [(0u16, 0i32); 4];
        for _ in 0..cycles {
            for (i, sd) in self.group.iter(self.maindevice).enumerate() {
                let mut io = sd.io_raw_mut();
                let torque = if controlword == ENABLE {
                    self.holds[i]
                } else {
                    BIG_TORQUE
                };
                let out = io.outputs();
                out[0..2].copy_from_slice(&controlword.to_le_bytes());
                out[2..4].copy_from_slice(&torque.to_le_bytes());
                out[4] = 10;
            }
            let r = self.group.tx_rx(self.maindevice).await.expect("tx_rx");
            assert_eq!(r.working_counter, 12, "working counter");
            for (i, sd) in self.group.iter(self.maindevice).enumerate() {
                let io = sd.io_raw();
                let inp = io.inputs();
                last[i] = (
                    u16::from_le_bytes([inp[0], inp[1]]),
                    i32::from_le_bytes([inp[2], inp[3], inp[4], inp[5]]),
                );
            }
            smol::Timer::after(Duration::from_millis(1)).await;
        }
        last
    }

    /// Sends `controlword` for 80 cycles and checks that every drive
    /// shows `want`; unless `want` is operation enabled, nothing may move
    /// over the last 60 (after the 20 that cover the holding brake's
    /// engage delay, 10 ms, during which the last enabled torque acts).
    async fn expect(&self, controlword: u16, want: S, transition: u8) {
        let before = self.run(controlword, 20).await;
        let after = self.run(controlword, 60).await;
        for (i, ((sw, pos), (_, pos0))) in after.iter().zip(before.iter()).enumerate() {
            assert_eq!(
                state_of(*sw),
                Some(want),
                "transition {transition}: limb {} statusword {sw:#06x}",
                i + 1
            );
            if want != S::OperationEnabled {
                assert_eq!(pos, pos0, "transition {transition}: limb {} moved", i + 1);
            }
        }
    }
}

#[test]
fn every_cia402_transition_over_the_bus_and_no_torque_outside_operation_enabled() {
    if !privileged("every_cia402_transition_over_the_bus") {
        return;
    }
    let veth = Veth::new();
    let ring = RingProcess::start(&veth, &[]);
    let (tx, rx, pdu_loop) = PDU_STORAGE.try_split().expect("split once");
    let maindevice = MainDevice::new(
        pdu_loop,
        Timeouts {
            wait_loop_delay: Duration::from_millis(2),
            state_transition: Duration::from_secs(10),
            pdu: Duration::from_millis(200),
            mailbox_response: Duration::from_millis(2000),
            ..Timeouts::default()
        },
        MainDeviceConfig::default(),
    );
    let iface = veth.master_end.clone();
    std::thread::spawn(move || {
        let task = ethercrab::std::tx_rx_task(&iface, tx, rx).expect("raw socket");
        let _ = smol::block_on(task);
    });
    let datasheet = pm_ethercat::datasheet::DriveDatasheet::default();
    smol::block_on(async {
        let group = maindevice
            .init_single_group::<8, 128>(ethercat_now)
            .await
            .expect("init");
        let group: Group = group.into_op(&maindevice).await.expect("OP");
        // The static loads the brakes hold, from the load cells.
        let mut holds = [0i16; 4];
        let probe = Bus {
            maindevice: &maindevice,
            group: &group,
            holds,
        };
        // Transition 1 happened at power-up: switch on disabled.
        let first = probe.run(DISABLE_VOLTAGE, 5).await;
        for (i, sd) in group.iter(&maindevice).enumerate() {
            let io = sd.io_raw();
            let inp = io.inputs();
            let mn = i32::from_le_bytes([inp[13], inp[14], inp[15], inp[16]]);
            holds[i] = datasheet.permille_from_force(f64::from(mn) / 1000.0);
            assert_eq!(state_of(first[i].0), Some(S::SwitchOnDisabled));
        }
        let bus = Bus {
            maindevice: &maindevice,
            group: &group,
            holds,
        };
        use S::*;
        let walk: [(u16, S, u8); 24] = [
            (SHUTDOWN, ReadyToSwitchOn, 2),
            (SWITCH_ON, SwitchedOn, 3),
            (ENABLE, OperationEnabled, 4),
            (SWITCH_ON, SwitchedOn, 5),
            (SHUTDOWN, ReadyToSwitchOn, 6),
            (DISABLE_VOLTAGE, SwitchOnDisabled, 7),
            (SHUTDOWN, ReadyToSwitchOn, 2),
            (QUICK_STOP, SwitchOnDisabled, 7),
            (SHUTDOWN, ReadyToSwitchOn, 2),
            (SWITCH_ON, SwitchedOn, 3),
            (ENABLE, OperationEnabled, 4),
            (SHUTDOWN, ReadyToSwitchOn, 8),
            (SWITCH_ON, SwitchedOn, 3),
            (ENABLE, OperationEnabled, 4),
            (DISABLE_VOLTAGE, SwitchOnDisabled, 9),
            (SHUTDOWN, ReadyToSwitchOn, 2),
            (SWITCH_ON, SwitchedOn, 3),
            (QUICK_STOP, SwitchOnDisabled, 10),
            (SHUTDOWN, ReadyToSwitchOn, 2),
            (SWITCH_ON, SwitchedOn, 3),
            (DISABLE_VOLTAGE, SwitchOnDisabled, 10),
            (SHUTDOWN, ReadyToSwitchOn, 2),
            (SWITCH_ON, SwitchedOn, 3),
            (ENABLE, OperationEnabled, 4),
        ];
        for (cw, want, t) in walk {
            bus.expect(cw, want, t).await;
        }
        bus.expect(QUICK_STOP, QuickStopActive, 11).await;
        bus.expect(ENABLE, OperationEnabled, 16).await;
        bus.expect(QUICK_STOP, QuickStopActive, 11).await;
        bus.expect(DISABLE_VOLTAGE, SwitchOnDisabled, 12).await;
        // 13, 14: process data stops for longer than the SyncManager
        // watchdog (100 ms): the SubDevices drop to SAFE-OP with 0x001B,
        // the drives fault.
        smol::Timer::after(Duration::from_millis(400)).await;
        for sd in group.iter(&maindevice) {
            let al: u16 = sd.register_read(0x0130u16).await.expect("AL status");
            assert_eq!(al, 0x14, "SAFE-OP with the error indication");
            let code: u16 = sd.register_read(0x0134u16).await.expect("AL status code");
            assert_eq!(code, 0x001B, "sync manager watchdog");
            let sw: u16 = sd.sdo_read(0x6041, 0).await.expect("statusword");
            assert_eq!(state_of(sw), Some(Fault), "statusword {sw:#06x}");
            let error: u16 = sd.sdo_read(0x603F, 0).await.expect("error code");
            assert_eq!(error, 0x8130);
            // Acknowledge and request OP again.
            let _: u16 = sd
                .register_write(0x0120u16, 0x0018u16)
                .await
                .expect("AL control");
        }
        let faulted = bus.run(DISABLE_VOLTAGE, 20).await;
        for (sw, _) in faulted {
            assert_eq!(state_of(sw), Some(Fault), "fault held without reset");
        }
        // 15: fault reset.
        bus.expect(FAULT_RESET, SwitchOnDisabled, 15).await;
        for sd in group.iter(&maindevice) {
            let error: u16 = sd.sdo_read(0x603F, 0).await.expect("error code");
            assert_eq!(error, 0, "fault reset clears 0x603F");
        }
        let _ = group.into_safe_op(&maindevice).await;
    });
    let exit = ring.stop();
    println!("{exit}");
    assert_eq!(
        common::field(&exit, "watchdog_expiries"),
        Some(4.0),
        "{exit}"
    );
}
