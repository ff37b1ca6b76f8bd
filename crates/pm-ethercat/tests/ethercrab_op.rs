//! ethercrab (an independent MainDevice) brings the ring to OP with DC
//! SYNC0, maps the PDOs through CoE, reads dictionary values over SDO,
//! enables the four drives and holds the platform with a joint PD loop
//! over 5000 cycles at 1 kHz, every LRW with the expected working counter
//! (4 SubDevices × (1 read + 2 write) = 12).
//!
//! The ring's exit line then gives the frame response time and the
//! allocation counts (frames must not allocate).

mod common;

use common::{RingProcess, Veth, field, privileged};
use core::time::Duration;
use ethercrab::subdevice_group::{CycleInfo, DcConfiguration, TxRxResponse};
use ethercrab::{DcSync, MainDevice, MainDeviceConfig, PduStorage, Timeouts, std::ethercat_now};
use pm_ethercat::config::RingConfig;
use pm_ethercat::datasheet::DriveDatasheet;
use std::time::Instant;

const MAX_SUBDEVICES: usize = 8;
const PDI_LEN: usize = 128;
static PDU_STORAGE: PduStorage<16, { PduStorage::element_size(1100) }> = PduStorage::new();

/// Working-counter errors, each cycle's positions, the final statuswords.
type Run = (usize, Vec<[i32; 4]>, [u16; 4]);

const CYCLE: Duration = Duration::from_millis(1);
const CYCLES: usize = 5000;

fn le_i32(b: &[u8], at: usize) -> i32 {
    i32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

#[test]
fn ethercrab_reaches_op_with_dc_and_exchanges_5000_cycles() {
    if !privileged("ethercrab_reaches_op_with_dc_and_exchanges_5000_cycles") {
        return;
    }
    let veth = Veth::new();
    let ring = RingProcess::start(&veth, &[]);
    let defaults = RingConfig::default();
    let datasheet = DriveDatasheet::default();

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
        MainDeviceConfig {
            dc_static_sync_iterations: 2000,
            ..MainDeviceConfig::default()
        },
    );
    let iface = veth.master_end.clone();
    std::thread::spawn(move || {
        let task = ethercrab::std::tx_rx_task(&iface, tx, rx).expect("raw socket");
        let _ = smol::block_on(task);
    });

    let result: Result<Run, String> = smol::block_on(async {
        let mut group = maindevice
            .init_single_group::<MAX_SUBDEVICES, PDI_LEN>(ethercat_now)
            .await
            .map_err(|e| format!("init: {e:?}"))?;
        assert_eq!(group.len(), 4, "four SubDevices");
        for (i, mut sd) in group.iter_mut(&maindevice).enumerate() {
            let id = sd.identity();
            assert_eq!(id.vendor_id, defaults.identity.vendor_id);
            assert_eq!(id.product_id, defaults.identity.product_code);
            assert_eq!(id.serial, defaults.identity.serial_base + i as u32);
            assert_eq!(sd.name(), defaults.identity.name);
            assert_eq!(
                sd.alias_address(),
                i as u16 + 1,
                "limb number as station alias"
            );
            sd.set_dc_sync(DcSync::Sync0);
        }
        // SDO reads (expedited) of dictionary values, in PRE-OP.
        for sd in group.iter(&maindevice) {
            let vendor: u32 = sd.sdo_read(0x1018, 1).await.map_err(|e| format!("{e:?}"))?;
            assert_eq!(vendor, defaults.identity.vendor_id);
            let rated: u32 = sd.sdo_read(0x6076, 0).await.map_err(|e| format!("{e:?}"))?;
            assert_eq!(rated, (datasheet.rated_torque_nm * 1000.0).round() as u32);
            let device_type: u32 = sd.sdo_read(0x1000, 0).await.map_err(|e| format!("{e:?}"))?;
            assert_eq!(device_type & 0xFFFF, 402, "CiA 402 profile");
            // Sync mode SYNC0 (the drive then wants SYNC0 before OP).
            sd.sdo_write(0x1C32, 1, 2u16)
                .await
                .map_err(|e| format!("{e:?}"))?;
            // An unknown object is an abort, not a hang.
            assert!(sd.sdo_read::<u32>(0x5555, 0).await.is_err());
        }
        let group = group
            .into_pre_op_pdi(&maindevice)
            .await
            .map_err(|e| format!("pre-op pdi: {e:?}"))?;
        for sd in group.iter(&maindevice) {
            let io = sd.io_raw();
            assert_eq!(io.inputs().len(), 17, "TxPDO from 0x1A00 via CoE");
            assert_eq!(io.outputs().len(), 5, "RxPDO from 0x1600 via CoE");
        }
        // Let the clocks settle on the reference (FRMW of 0x0910).
        for _ in 0..200 {
            group
                .tx_rx_sync_system_time(&maindevice)
                .await
                .map_err(|e| format!("sync: {e:?}"))?;
        }
        let group = group
            .configure_dc_sync(
                &maindevice,
                DcConfiguration {
                    start_delay: Duration::from_millis(50),
                    sync0_period: CYCLE,
                    sync0_shift: CYCLE / 2,
                },
            )
            .await
            .map_err(|e| format!("dc: {e:?}"))?;
        let group = group
            .into_safe_op(&maindevice)
            .await
            .map_err(|e| format!("safe-op: {e:?}"))?;
        let group = group
            .request_into_op(&maindevice)
            .await
            .map_err(|e| format!("op: {e:?}"))?;
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let now = Instant::now();
            let r = group
                .tx_rx_dc(&maindevice)
                .await
                .map_err(|e| format!("tx_rx: {e:?}"))?;
            if r.all_op() {
                break;
            }
            assert!(now < deadline, "OP not reached: {:?}", r.subdevice_states);
            smol::Timer::at(now + r.extra.next_cycle_wait).await;
        }
        // 5000 cycles: enable (shutdown, switch on, enable operation),
        // then a joint PD loop around the start lengths.
        let mut wkc_errors = 0;
        let mut history = Vec::with_capacity(CYCLES);
        let mut start: Option<[i32; 4]> = None;
        let mut holds: [Option<f64>; 4] = [None; 4];
        let f_step = datasheet.force_per_permille();
        for cycle in 0..CYCLES {
            let now = Instant::now();
            let controlword: u16 = match cycle {
                0..=49 => 0x06,
                50..=99 => 0x07,
                _ => 0x0F,
            };
            let mut positions = [0i32; 4];
            let mut velocities = [0i32; 4];
            let mut limb_forces_mn = [0i32; 4];
            for (i, sd) in group.iter(&maindevice).enumerate() {
                let io = sd.io_raw();
                let inputs = io.inputs();
                positions[i] = le_i32(inputs, 2);
                velocities[i] = le_i32(inputs, 6);
                limb_forces_mn[i] = le_i32(inputs, 13);
            }
            let s0 = *start.get_or_insert(positions);
            for (i, sd) in group.iter(&maindevice).enumerate() {
                let err = datasheet.length_from_increments(s0[i])
                    - datasheet.length_from_increments(positions[i]);
                let rate = datasheet.rate_from_velocity(velocities[i]);
                // Braked, the load cell reads the static load the brake
                // holds: the feed-forward of the PD loop (N).
                let hold = *holds[i].get_or_insert(f64::from(limb_forces_mn[i]) / 1000.0);
                let force = hold + 5_000.0 * err - 100.0 * rate;
                let torque = (force / f_step).round() as i16;
                let mut io = sd.io_raw_mut();
                let out = io.outputs();
                out[0..2].copy_from_slice(&controlword.to_le_bytes());
                out[2..4].copy_from_slice(&torque.to_le_bytes());
                out[4] = 10; // cyclic synchronous torque
            }
            history.push(positions);
            let TxRxResponse {
                working_counter,
                extra: CycleInfo {
                    next_cycle_wait, ..
                },
                ..
            } = group
                .tx_rx_dc(&maindevice)
                .await
                .map_err(|e| format!("cycle {cycle}: {e:?}"))?;
            if working_counter != 12 {
                wkc_errors += 1;
            }
            smol::Timer::at(now + next_cycle_wait).await;
        }
        let mut statuswords = [0u16; 4];
        for (i, sd) in group.iter(&maindevice).enumerate() {
            let inputs = sd.io_raw();
            statuswords[i] = u16::from_le_bytes([inputs.inputs()[0], inputs.inputs()[1]]);
        }
        group
            .into_safe_op(&maindevice)
            .await
            .map_err(|e| format!("back to safe-op: {e:?}"))?;
        Ok((wkc_errors, history, statuswords))
    });
    let exit = ring.stop();
    println!("{exit}");
    let (wkc_errors, history, statuswords) = result.expect("ethercrab run");
    for (k, p) in history.iter().enumerate().step_by(250) {
        println!("cycle {k}: positions {p:?}");
    }
    for sw in statuswords {
        assert_eq!(sw & 0x6F, 0x27, "operation enabled, statusword {sw:#06x}");
    }
    assert_eq!(wkc_errors, 0, "working-counter errors");
    // Braked (before enable) nothing moves; enabled, the PD loop holds the
    // limbs within 1 mm of where they started.
    let first = history[0];
    assert!(
        history[..100].iter().all(|p| *p == first),
        "moved while braked"
    );
    let worst_mm = history
        .iter()
        .flat_map(|p| {
            p.iter()
                .zip(first.iter())
                .map(|(a, b)| (f64::from(*a - *b) * datasheet.length_per_increment()).abs() * 1e3)
        })
        .fold(0.0, f64::max);
    println!("worst limb excursion under the PD hold: {worst_mm:.3} mm");
    assert!(worst_mm < 1.0, "worst excursion {worst_mm} mm");
    assert!(
        history.iter().skip(200).any(|p| *p != first),
        "the plant never moved"
    );
    assert_eq!(field(&exit, "frame_allocations"), Some(0.0), "{exit}");
    assert_eq!(field(&exit, "malformed"), Some(0.0), "{exit}");
}
