//! Property tests of the daemon's input checks (issue 12), at small counts
//! in the normal suite; the long coverage-guided runs are the fuzz targets
//! in `fuzz/` (`scripts/fuzz.sh`).
//!
//! * A frame of any bit pattern: `validate` never panics, and a frame it
//!   accepts is of this wire version, finite, and in stroke; the sequence
//!   and age checks hold for any pair of numbers.
//! * A configuration of any text: parsing and validation never panic, and
//!   a configuration they accept can be started without a panic or an
//!   absurd allocation (every derived duration and the recording queue).

use core::time::Duration;
use pm_core::Params;
use pm_daemon::config::Config;
use pm_daemon::frames::{
    DriveCommand, DriveFeedback, FrameError, PoseFeedback, ReferenceInput, WIRE_VERSION, check_age,
    check_sequence,
};
use pm_daemon::record::Record;
use proptest::prelude::*;
use std::path::Path;

/// Any `f64` bit pattern, with plausible values weighted in.
fn real() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => any::<u64>().prop_map(f64::from_bits),
        3 => 0.3f64..1.2,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
    ]
}

fn version() -> impl Strategy<Value = u32> {
    prop_oneof![3 => Just(WIRE_VERSION), 1 => any::<u32>()]
}

fn feedback() -> impl Strategy<Value = DriveFeedback> {
    (
        (version(), any::<u32>(), any::<[u64; 6]>()),
        proptest::array::uniform4(real()),
        proptest::array::uniform4(real()),
        proptest::array::uniform4(real()),
        any::<[u32; 4]>(),
    )
        .prop_map(
            |((version, reserved, u), length, rate, force, status)| DriveFeedback {
                version,
                reserved,
                sequence: u[0],
                timestamp_ns: u[1],
                period_ns: u[2],
                command_sequence: u[3],
                commands_missed: u[4],
                commands_rejected: u[5],
                length,
                rate,
                force,
                status,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn feedback_validation_of_any_bits(f in feedback()) {
        let p = Params::paper();
        let v = p.values();
        match f.validate(&p) {
            Ok(()) => {
                prop_assert_eq!(f.version, WIRE_VERSION);
                for x in f.length.iter().chain(&f.rate).chain(&f.force) {
                    prop_assert!(x.is_finite());
                }
                for d in f.length {
                    prop_assert!((v.stroke_min..=v.stroke_max).contains(&d));
                }
                let m = f.measurement(None);
                prop_assert!(m.lengths.iter().all(|x| x.is_finite()) && m.force.is_finite());
            }
            Err(e) => prop_assert!(e.counter() < 5, "{e}"),
        }
    }

    #[test]
    fn command_pose_and_reference_validation_of_any_bits(
        (ver, enable, seq, force, mode) in (version(), any::<u32>(), any::<[u64; 3]>(),
            proptest::array::uniform4(real()), any::<[u32; 4]>()),
        (valid, rotation, height) in (0u32..3, proptest::array::uniform9(real()), real()),
        (position, velocity, acceleration) in (proptest::array::uniform3(real()),
            proptest::array::uniform3(real()), proptest::array::uniform3(real())),
    ) {
        let c = DriveCommand {
            version: ver, enable, sequence: seq[0], reply_to: seq[1], timestamp_ns: seq[2],
            force, mode,
        };
        if c.validate().is_ok() {
            prop_assert!(c.force.iter().all(|x| x.is_finite()));
            prop_assert!(c.mode.iter().all(|m| (1..=3).contains(m)));
        }
        let pose = PoseFeedback {
            version: ver, valid, sequence: seq[0], timestamp_ns: seq[1], rotation, height,
        };
        if pose.validate().is_ok() {
            prop_assert!(pose.valid <= 1 && height.is_finite());
            prop_assert_eq!(pose.vision_pose().is_some(), pose.valid == 1);
        }
        let r = ReferenceInput {
            version: ver, reserved: 0, sequence: seq[0], timestamp_ns: seq[1],
            position, velocity, acceleration,
        };
        if r.validate().is_ok() {
            let r = r.reference();
            prop_assert!(r.position.iter().chain(&r.velocity).chain(&r.acceleration)
                .all(|x| x.is_finite()));
        }
    }

    #[test]
    fn sequence_and_age_checks_of_any_numbers(
        previous in proptest::option::of(any::<u64>()),
        found in any::<u64>(),
        (stamp, now, limit) in any::<(u64, u64, u64)>(),
    ) {
        match check_sequence(previous, found) {
            Ok(()) => prop_assert!(previous.is_none_or(|p| found > p)),
            Err(FrameError::RepeatedSequence { .. }) => prop_assert_eq!(previous, Some(found)),
            Err(FrameError::OldSequence { previous: p, .. }) => prop_assert!(found < p),
            Err(e) => prop_assert!(false, "unexpected {e}"),
        }
        prop_assert_eq!(check_age(stamp, now, limit).is_ok(), now.saturating_sub(stamp) <= limit);
    }
}

/// A TOML value of any type, the hostile ones weighted in.
fn toml_value() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<i64>().prop_map(|v| v.to_string()),
        (0u32..30000).prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        Just("nan".to_owned()),
        Just("inf".to_owned()),
        Just("-inf".to_owned()),
        Just("1e300".to_owned()),
        Just("true".to_owned()),
        "[a-z/ -]{0,70}".prop_map(|s| format!("{s:?}")),
        Just("\"external\"".to_owned()),
        Just("\"realistic\"".to_owned()),
        Just("\"zero-force\"".to_owned()),
        Just("[1, 2]".to_owned()),
        Just("{ a = 1 }".to_owned()),
    ]
}

const KEYS: &[(&str, &str)] = &[
    ("run", "duration_s"),
    ("run", "rate_hz"),
    ("services", "prefix"),
    ("services", "domain"),
    ("drives", "source"),
    ("drives", "preset"),
    ("drives", "seed"),
    ("drives", "handshake_timeout_s"),
    ("drives", "command_timeout_s"),
    ("drives", "lockstep"),
    ("controller", "kind"),
    ("controller", "force_limit_n"),
    ("controller", "pose_source"),
    ("reference", "source"),
    ("watchdog", "feedback_timeout_periods"),
    ("watchdog", "max_frame_age_periods"),
    ("watchdog", "max_consecutive_rejected"),
    ("watchdog", "safe_command"),
    ("watchdog", "hold_force_limit_n"),
    ("watchdog", "start_tolerance"),
    ("recording", "enabled"),
    ("recording", "path"),
    ("recording", "queue_capacity"),
    ("recording", "every"),
    ("recording", "encoding"),
    ("realtime", "cpu"),
    ("realtime", "fifo_priority"),
    ("run", "no_such_key"),
];

fn config_text() -> impl Strategy<Value = String> {
    prop_oneof![
        // Well-formed TOML of the schema's keys with any values.
        4 => proptest::collection::vec((0..KEYS.len(), toml_value()), 0..8).prop_map(|kv| {
            let mut text = String::new();
            for (k, v) in kv {
                let (table, key) = KEYS[k];
                text += &format!("[{table}]\n{key} = {v}\n");
            }
            text
        }),
        // Anything at all.
        1 => ".{0,200}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn configuration_of_any_text(text in config_text()) {
        let Ok(c) = Config::from_toml(&text, Path::new("p.toml")) else { return Ok(()) };
        if c.validate().is_err() {
            return Ok(());
        }
        // What start-up derives from an accepted configuration.
        prop_assert!(c.period_ns() > 0);
        let handshake = Duration::try_from_secs_f64(c.drives.handshake_timeout_s);
        prop_assert!(handshake.is_ok(), "{text}");
        let emulator_bound = c.run.duration_s + c.drives.handshake_timeout_s + 60.0;
        prop_assert!(Duration::try_from_secs_f64(emulator_bound).is_ok(), "{text}");
        let steps = c.run.duration_s * f64::from(c.run.rate_hz);
        prop_assert!(steps < 1e15, "{text}");
        let queue = c.recording.queue_capacity.saturating_mul(size_of::<Record>());
        prop_assert!(queue <= 4 << 30, "{text}: queue of {queue} bytes");
    }
}
