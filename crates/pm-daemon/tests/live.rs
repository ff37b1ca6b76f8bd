//! Issue 13, the daemon side, with real processes (the daemon and its
//! emulator child) and real iceoryx2 ports in the test process: cycle
//! frames for monitors, and the steering services (reference checks,
//! parameter updates, requests).

mod common;

use common::{WAIT, daemon, dir_with_config, unique};
use core::time::Duration;
use pm_daemon::frames::{CycleFrame, DaemonStatus, DriveCommand};
use pm_daemon::services::{MonitorPorts, Sub, create_node};
use std::collections::BTreeMap;
use std::time::Instant;

/// 200 Hz: timing is not the point here; SCHED_FIFO where allowed.
const BASE: &str = "[run]\nrate_hz = 200\n[realtime]\nfifo_priority = 10\n\
    [watchdog]\nfeedback_timeout_periods = 1000\nmax_frame_age_periods = 1000\n";

fn drain_all<T: Copy + core::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    sub: &Sub<T>,
    into: &mut Vec<T>,
) {
    while let Some(s) = sub.receive().unwrap() {
        into.push(*s);
    }
}

/// Every cycle frame of a run, read every 10 ms: sequences increase by one
/// (the 256-frame buffer covers the reader's gaps), and each frame's
/// command is the command the drives received (an independent
/// subscriber of `pm/<prefix>/command`).
#[test]
fn cycle_frames_number_every_cycle_and_match_the_commands() {
    let (dir, cfg) = dir_with_config(&format!("{BASE}[recording]\nenabled = false\n"));
    let names = unique("cycle");
    let (node, _) = create_node("test-monitor", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let out = dir.path().join("run.mcap");
    let mut daemon = daemon(&cfg, &names, &out, &["--duration", "1.0"]);
    let mut frames: Vec<CycleFrame> = Vec::new();
    let mut commands: Vec<DriveCommand> = Vec::new();
    let mut statuses: Vec<DaemonStatus> = Vec::new();
    let until = Instant::now() + WAIT;
    while daemon
        .wait_exit_timeout(Duration::from_millis(10))
        .is_none()
    {
        assert!(Instant::now() < until, "the run did not end");
        drain_all(&monitor.cycle, &mut frames);
        drain_all(&monitor.command, &mut commands);
        drain_all(&monitor.status, &mut statuses);
    }
    drain_all(&monitor.cycle, &mut frames);
    drain_all(&monitor.command, &mut commands);
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
    assert!(frames.len() >= 200, "{} frames", frames.len());
    for w in frames.windows(2) {
        assert_eq!(w[1].sequence, w[0].sequence + 1, "{:?}", (w[0], w[1]));
    }
    let by_sequence: BTreeMap<u64, DriveCommand> =
        commands.iter().map(|c| (c.sequence, *c)).collect();
    let running: Vec<&CycleFrame> = frames
        .iter()
        .filter(|f| f.state == pm_daemon::state::State::Running as u32)
        .collect();
    assert!(running.len() >= 190, "{} running frames", running.len());
    let mut matched = 0;
    for f in &running {
        if let Some(c) = by_sequence.get(&f.command_sequence) {
            assert_eq!(c.force, f.command_force, "cycle {}", f.sequence);
            assert_eq!(c.reply_to, f.feedback_sequence);
            assert_eq!(c.timestamp_ns, f.timestamp_ns);
            matched += 1;
        }
        // The reference lengths are tracked: after the start-up transient
        // (the 200 Hz loop saturates at first), within 2 mm of the measured.
        for i in 0..4 {
            assert!(
                f.t < 0.2 || (f.reference_lengths[i] - f.lengths[i]).abs() < 2e-3,
                "{f:?}"
            );
        }
        assert!(f.latency_ns > 0 && f.compute_ns > 0, "{f:?}");
    }
    assert!(
        matched >= running.len() - 20,
        "{matched} of {}",
        running.len()
    );
    let last = statuses.last().expect("statuses");
    assert!(last.cycles >= frames.last().unwrap().sequence, "{last:?}");
}
