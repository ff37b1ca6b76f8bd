//! The EtherCAT gateway's logic per bus cycle (issue 34), without the
//! socket and the services: take the daemon's command, compute the four
//! drives' outputs (CiA 402 controlword, target torque through the scale
//! table) and encode them, decode the four drives' inputs from the
//! process image, turn them into the daemon's `DriveFeedback`
//! (`pm_ethercat::gateway`). The drives are in operation enabled, released,
//! the daemon answering every frame: the steady state of a run.

use criterion::{Criterion, criterion_group, criterion_main};
use pm_daemon::frames::{DriveCommand, DriveMode, ENABLE_ALL, WIRE_VERSION};
use pm_ethercat::cia402::PowerStateMachine;
use pm_ethercat::gateway::{EXPECTED_WORKING_COUNTER, Gateway, decode_inputs};
use pm_ethercat::gateway_config::GatewayConfig;
use pm_ethercat::master::{Inputs, MODE_CST, RX_BYTES, TX_BYTES};
use std::hint::black_box;

fn gateway_cycle(c: &mut Criterion) {
    let mut gateway = Gateway::new(GatewayConfig::default());
    let mut drives = [PowerStateMachine::default(); 4];
    let mut image_in = [0u8; 4 * TX_BYTES];
    let mut image_out = [0u8; 4 * RX_BYTES];
    let mut cycle = 0u64;
    let mut sequence = 1u64;
    let mut step = |gateway: &mut Gateway| {
        sequence += 1;
        let command = DriveCommand {
            version: WIRE_VERSION,
            enable: ENABLE_ALL,
            sequence,
            reply_to: cycle,
            timestamp_ns: 0,
            force: [812.5, -95.25, 640.0, 101.0],
            mode: [DriveMode::Force as u32; 4],
        };
        let fresh = gateway.receive(&command);
        let outputs = gateway.outputs(fresh);
        for (k, (o, d)) in outputs.iter().zip(&mut drives).enumerate() {
            o.encode(&mut image_out[k * RX_BYTES..]);
            d.step(o.controlword, 6);
            let b = &mut image_in[k * TX_BYTES..(k + 1) * TX_BYTES];
            b[0..2].copy_from_slice(&d.statusword().to_le_bytes());
            b[2..6].copy_from_slice(&(44_000_000 + k as i32 * 1000).to_le_bytes());
            b[12] = MODE_CST as u8;
        }
        cycle += 1;
        let inputs = decode_inputs(image_in.chunks(TX_BYTES).map(Inputs::decode));
        gateway.feedback(inputs, EXPECTED_WORKING_COUNTER, true, cycle, cycle)
    };
    // Enable and release (the CiA 402 sequence and the brake's 20 ms).
    for _ in 0..100 {
        step(&mut gateway);
    }
    assert!(step(&mut gateway).is_some_and(|f| f.status.iter().all(|s| *s == 1)));
    c.bench_function(
        "gateway: one bus cycle's logic (command → outputs, inputs → feedback)",
        |b| {
            b.iter(|| black_box(step(black_box(&mut gateway))));
        },
    );
}

criterion_group!(benches, gateway_cycle);
criterion_main!(benches);
