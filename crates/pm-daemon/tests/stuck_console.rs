//! A console that nobody reads loses no record: the daemon's stdout is a
//! pipe the test holds but does not read for the whole run, while a
//! steering client has every cycle's reference sample refused, one console
//! line each (~3700 lines of ~65 bytes: the 64 KB a pipe buffers holds
//! ~1000, the console's queue 1024). The recorder prints through its own
//! console thread (`pm_sim::console::Console`), so the full pipe holds up
//! that thread only: no record is dropped from a record queue of only
//! 0.3 s (`/loop` has every cycle), every refusal is in the recording, and
//! the lines that did not fit the console's queue are counted. (With the
//! recorder printing itself, it blocked on the pipe and the loop dropped
//! the records of the rest of the run: 1610 of 3011 cycles.)

mod common;

use common::{WAIT, daemon_metadata, daemon_with_pipes, dir_with_config, lift, unique};
use core::time::Duration;
use pm_daemon::clock::monotonic_ns;
use pm_daemon::frames::{DaemonStatus, ReferenceInput};
use pm_daemon::services::{MonitorPorts, SteeringPorts, create_node, send};
use pm_daemon::state::State;
use pm_sim::recording::Recording;
use std::io::Read;
use std::time::Instant;

const CONFIG: &str = "[run]\nrate_hz = 1000\nduration_s = 4.0\n\
    [realtime]\nfifo_priority = 10\n\
    [watchdog]\nfeedback_timeout_periods = 1000\nmax_frame_age_periods = 1000\n\
    [drives]\ncommand_timeout_s = 10.0\n\
    [reference]\nsource = \"external\"\n\
    [recording]\nqueue_capacity = 300\n";

#[test]
fn a_console_nobody_reads_loses_no_record() {
    let (dir, cfg) = dir_with_config(CONFIG);
    let names = unique("console");
    let out = dir.path().join("run.mcap");
    // The ports first: a port that connects to a running loop costs it
    // iceoryx2's connection set-up (allocations, once per connection).
    let (node, _) = create_node("test-console", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let steering = SteeringPorts::open(&node, &names.prefix).unwrap();
    let mut child = daemon_with_pipes(&cfg, &names, &out, &[]);
    let mut stdout = child.stdout.take().unwrap();
    drop(child.stderr.take());
    let until = Instant::now() + WAIT;
    let mut last: Option<DaemonStatus> = None;
    let mut sequence = 0;
    // Until the run is over: a wrong-version sample every 0.5 ms while
    // Running (the daemon refuses one per cycle).
    while child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < until, "the run did not end");
        while let Some(s) = monitor.status.receive().unwrap() {
            last = Some(*s);
        }
        let state = last.map(|s| s.state);
        if state == Some(State::Running as u32) {
            sequence += 1;
            let mut frame = ReferenceInput::new(sequence, monotonic_ns(), &lift(0.0, 1.0, 0.0));
            frame.version = 9;
            send(&steering.reference, frame).unwrap();
        } else if state.is_some_and(|s| s > State::Running as u32) {
            break;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    // The run is over; now read the console, so the daemon can exit.
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        stdout.read_to_string(&mut text).map(|_| text)
    });
    let status = child.wait().unwrap();
    let text = reader.join().unwrap().unwrap();
    assert_eq!(status.code(), Some(0), "{text}");
    let rec = Recording::read(&out).expect("a finished recording");
    let meta = daemon_metadata(&rec);
    assert_eq!(meta["reason"], "completed", "{meta:?}");
    assert_eq!(meta["dropped_records"], "0", "{meta:?}");
    // Thousands of steering events queued by the loop, none allocated.
    assert_eq!(meta["loop_allocations"], "0", "{meta:?}");
    let refused = meta["reference_rejected"].parse::<usize>().unwrap();
    let left_out = meta["console_lines_dropped"].parse::<usize>().unwrap();
    let printed = text.matches("refused reference sample").count();
    let recorded = rec.reference_rejections.len();
    println!(
        "{sequence} samples sent, {refused} refused, {recorded} recorded; {printed} printed, \
         {left_out} console lines left out"
    );
    // No record lost: `/loop` has every cycle from the first recorded to the
    // last one the loop ran.
    let cycles: Vec<u64> = rec.loop_stats.iter().map(|l| l.cycle).collect();
    assert!(
        cycles.windows(2).all(|w| w[1] == w[0] + 1),
        "a gap in /loop"
    );
    assert_eq!(
        cycles.last().copied(),
        meta["cycles"].parse().ok(),
        "{meta:?}"
    );
    // Every refusal is recorded, however many a cycle had (the test process
    // is not real time: some cycles have none, some several).
    assert_eq!(recorded, refused);
    assert!(left_out > 0 && printed < recorded, "{left_out} {printed}");
    assert!(
        text.contains(&format!(
            "console lines left out (stdout did not keep up): {left_out}"
        )),
        "{text}"
    );
}
