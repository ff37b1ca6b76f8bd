//! An external planner streams the reference over `pm/<prefix>/reference`
//! (`[reference] source = "external"`): the daemon holds the start pose
//! until a sample arrives, then tracks the freshest sample (every sample
//! checked: the steering module; here a smooth lift that passes).

mod common;

use common::{WAIT, daemon, dir_with_config, lift, unique};
use core::time::Duration;
use pm_core::TaskVector;
use pm_core::trajectory::paper_trajectory;
use pm_daemon::clock::monotonic_ns;
use pm_daemon::frames::ReferenceInput;
use pm_daemon::services::{PlannerPorts, create_node, send};
use pm_sim::recording::Recording;
use std::time::Instant;

#[test]
fn the_daemon_tracks_a_streamed_reference() {
    let (dir, cfg) = dir_with_config(
        "[run]\nrate_hz = 200\nduration_s = 2.0\n[reference]\nsource = \"external\"\n\
         [realtime]\nfifo_priority = 10\n",
    );
    let names = unique("reference");
    let (node, _) = create_node("test-planner", Some(&names.domain)).unwrap();
    let planner = PlannerPorts::open(&node, &names.prefix).unwrap();
    let out = dir.path().join("run.mcap");
    let mut daemon = daemon(&cfg, &names, &out, &[]);
    daemon.wait_line("state: running");
    // A smooth 5 mm lift of the start pose over 0.5 s, then held, streamed
    // until the run ends.
    let start = paper_trajectory(0.0).position;
    let target = start + TaskVector::new(0.005, 0.0, 0.0);
    let mut sequence = 0;
    let until = Instant::now() + WAIT;
    let t0 = monotonic_ns();
    while daemon.wait_exit_timeout(Duration::from_millis(5)).is_none() {
        assert!(Instant::now() < until, "the run did not end");
        sequence += 1;
        let now = monotonic_ns();
        let r = lift(0.005, 0.5, (now - t0) as f64 * 1e-9);
        send(&planner.reference, ReferenceInput::new(sequence, now, &r)).unwrap();
    }
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
    let rec = Recording::read(&out).unwrap();
    assert!(
        rec.reference_rejections.is_empty(),
        "{:?}",
        rec.reference_rejections
    );
    let last = rec.task.last().expect("task samples");
    assert!((last.z_d - target[0]).abs() < 1e-12, "{last:?}");
    assert!(
        (last.z - target[0]).abs() < 1e-4,
        "settled at the streamed height: {last:?}"
    );
}
