//! TOML configuration: any text. Invariant: parsing and validation never
//! panic, and an accepted configuration derives every start-up duration
//! and its recording queue without overflow.
#![no_main]

use core::time::Duration;
use libfuzzer_sys::fuzz_target;
use pm_daemon::config::Config;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = core::str::from_utf8(data) else {
        return;
    };
    let Ok(c) = Config::from_toml(text, Path::new("fuzz.toml")) else {
        return;
    };
    if c.validate().is_err() {
        return;
    }
    assert!(c.period_ns() > 0);
    assert!(Duration::try_from_secs_f64(c.drives.handshake_timeout_s).is_ok());
    let bound = c.run.duration_s + c.drives.handshake_timeout_s + 60.0;
    assert!(Duration::try_from_secs_f64(bound).is_ok());
    assert!(c.run.duration_s * f64::from(c.run.rate_hz) < 1e15);
    assert!(c.recording.queue_capacity <= pm_daemon::config::MAX_QUEUE_CAPACITY);
});
