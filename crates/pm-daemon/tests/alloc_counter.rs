//! The allocation counter sees the loop thread (issue 39): every
//! "0 allocations" bar of the suite reads `loop_allocations`, which
//! `pm_daemon::alloc_count::thread_allocations` makes, and which reads 0
//! where the counting allocator is not installed. With the test-only
//! feature `alloc-probe` (this test requires it:
//! `cargo test -p pm-daemon --features alloc-probe --test alloc_counter`),
//! `PM_DAEMON_ALLOC_PROBE=1` makes the loop thread allocate once per
//! queued cycle record: the shipped binary's count must then move by at
//! least one per Running cycle recorded, and stay 0 with the probe
//! disarmed, in the same build.

mod common;

use common::{daemon_args, daemon_metadata, dir_with_config, exe, unique};
use pm_sim::recording::Recording;
use std::process::Command;

/// SCHED_FIFO where allowed and watchdogs that tolerate a loaded machine:
/// this test is about counting, not timing.
const CONFIG: &str = "[realtime]\nfifo_priority = 10\n\
    [watchdog]\nfeedback_timeout_periods = 1000\nmax_frame_age_periods = 1000\n\
    [drives]\ncommand_timeout_s = 10.0\n";

/// `loop_allocations` of a 0.5 s run with the probe armed or not, and the
/// Running cycles the recording holds.
fn run(armed: bool) -> (u64, u64) {
    let (dir, config) = dir_with_config(CONFIG);
    let names = unique(if armed { "probe-armed" } else { "probe-off" });
    let out = dir.path().join("run.mcap");
    let output = Command::new(exe())
        .args(daemon_args(&config, &names, &out, &["--duration", "0.5"]))
        .current_dir(dir.path())
        .env(
            pm_daemon::alloc_count::probe::ENV,
            if armed { "1" } else { "0" },
        )
        .output()
        .expect("run pm-daemon");
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{text}");
    let recording = Recording::read(&out).expect("a finished recording");
    let meta = daemon_metadata(&recording);
    assert_eq!(meta["reason"], "completed", "{meta:?}");
    let running = recording
        .controller
        .iter()
        .filter(|c| c.state == "running")
        .count() as u64;
    (meta["loop_allocations"].parse().unwrap(), running)
}

#[test]
fn the_count_moves_when_the_loop_thread_allocates() {
    let (allocations, running) = run(true);
    println!("probe armed: loop_allocations {allocations}, {running} Running cycles recorded");
    assert!(running >= 400, "{running} Running cycles");
    // One allocation per record queued from the first Running cycle on
    // (the first one's may precede the count's start).
    assert!(
        allocations + 1 >= running,
        "the counter missed the loop thread's allocations: {allocations} counted, \
         {running} made"
    );
}

#[test]
fn the_count_is_zero_when_the_probe_is_disarmed() {
    let (allocations, running) = run(false);
    println!("probe disarmed: loop_allocations {allocations}, {running} Running cycles recorded");
    assert!(running >= 400, "{running} Running cycles");
    assert_eq!(allocations, 0);
}
