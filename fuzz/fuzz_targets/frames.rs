//! Frame decoding and validation: any bytes as a feedback, command, pose
//! and reference frame. Invariant: `validate` never panics, and an
//! accepted frame is of this wire version, finite and (feedback) in stroke.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pm_core::Params;
use pm_daemon::frames::{
    DriveCommand, DriveFeedback, PoseFeedback, ReferenceInput, WIRE_VERSION, check_age,
    check_sequence,
};
use pm_fuzz::Input;

fuzz_target!(|data: &[u8]| {
    let mut i = Input::new(data);
    let version = if i.byte() < 200 {
        WIRE_VERSION
    } else {
        i.u32()
    };
    let f = DriveFeedback {
        version,
        reserved: i.u32(),
        sequence: i.u64(),
        timestamp_ns: i.u64(),
        period_ns: i.u64(),
        command_sequence: i.u64(),
        commands_missed: i.u64(),
        commands_rejected: i.u64(),
        length: i.reals(0.3, 1.2),
        rate: i.reals(-2.0, 2.0),
        force: i.reals(-3000.0, 3000.0),
        status: [i.u32(), i.u32(), i.u32(), i.u32()],
    };
    let p = Params::paper();
    if f.validate(&p).is_ok() {
        assert_eq!(f.version, WIRE_VERSION);
        assert!(
            f.length
                .iter()
                .chain(&f.rate)
                .chain(&f.force)
                .all(|v| v.is_finite())
        );
        let v = p.values();
        assert!(
            f.length
                .iter()
                .all(|d| (v.stroke_min..=v.stroke_max).contains(d))
        );
    }
    let c = DriveCommand {
        version,
        enable: i.u32(),
        sequence: i.u64(),
        reply_to: i.u64(),
        timestamp_ns: i.u64(),
        force: i.reals(-3000.0, 3000.0),
        mode: [i.u32() % 5, i.u32() % 5, i.u32(), i.u32() % 5],
    };
    if c.validate().is_ok() {
        assert!(c.force.iter().all(|v| v.is_finite()));
    }
    let pose = PoseFeedback {
        version,
        valid: i.u32() % 3,
        sequence: i.u64(),
        timestamp_ns: i.u64(),
        rotation: i.reals(-1.0, 1.0),
        height: i.real(0.3, 1.2),
    };
    if pose.validate().is_ok() {
        assert_eq!(pose.vision_pose().is_some(), pose.valid == 1);
    }
    let r = ReferenceInput {
        version,
        reserved: 0,
        sequence: i.u64(),
        timestamp_ns: i.u64(),
        position: i.reals(-1.0, 1.0),
        velocity: i.reals(-3.0, 3.0),
        acceleration: i.reals(-50.0, 50.0),
    };
    if r.validate().is_ok() {
        let r = r.reference();
        assert!(r.position.iter().all(|v| v.is_finite()));
    }
    let (a, b) = (i.u64(), i.u64());
    let _ = check_sequence(Some(a), b);
    let _ = check_age(a, b, i.u64());
});
