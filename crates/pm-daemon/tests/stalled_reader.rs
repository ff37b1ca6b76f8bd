//! A slow or stalled monitor never slows the loop (issue 13): the daemon
//! runs 4 s at 1 kHz four times, without a reader (twice, for the noise),
//! with a `pm/<prefix>/cycle` subscriber that does not read for 3 s of the
//! run, and with one that reads every 600 ms (its 256-frame buffer holds
//! 256 ms). The overruns with a reader stay within the baselines' noise;
//! the stalled subscriber holds exactly the newest [`CYCLE_BUFFER`] frames
//! (the daemon overwrote the oldest rather than wait); the slow one lost
//! frames, the loop none; the loop allocated nothing. The figures are printed (run with
//! `--nocapture`).

mod common;

use common::{daemon, daemon_metadata, dir_with_config, unique};
use core::sync::atomic::{AtomicBool, Ordering};
use core::time::Duration;
use pm_daemon::frames::CycleFrame;
use pm_daemon::services::{CYCLE_BUFFER, MonitorPorts, create_node};
use pm_sim::recording::Recording;
use std::collections::BTreeMap;
use std::sync::Arc;

const CONFIG: &str = "[run]\nrate_hz = 1000\nduration_s = 4.0\n\
    [realtime]\nfifo_priority = 10\n\
    [watchdog]\nfeedback_timeout_periods = 1000\nmax_frame_age_periods = 1000\n\
    [drives]\ncommand_timeout_s = 10.0\n";

#[derive(Clone, Copy, PartialEq, Eq)]
enum Reader {
    None,
    Stalled,
    Slow,
}

struct Figures {
    meta: BTreeMap<String, String>,
    /// Frames the reader got (the stalled one: at the end).
    received: Vec<CycleFrame>,
}

fn run(name: &str, reader: Reader) -> Figures {
    let (dir, cfg) = dir_with_config(CONFIG);
    let names = unique(name);
    let (node, _) = create_node("test-reader", Some(&names.domain)).unwrap();
    let stalled =
        (reader == Reader::Stalled).then(|| MonitorPorts::open(&node, &names.prefix).unwrap());
    let done = Arc::new(AtomicBool::new(false));
    let slow = (reader == Reader::Slow).then(|| {
        let (domain, prefix, done) = (
            names.domain.clone(),
            names.prefix.clone(),
            Arc::clone(&done),
        );
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let (node, _) = create_node("test-slow-reader", Some(&domain)).unwrap();
            let monitor = MonitorPorts::open(&node, &prefix).unwrap();
            ready_tx.send(()).unwrap();
            let mut got = Vec::new();
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(600));
                while let Some(s) = monitor.cycle.receive().unwrap() {
                    got.push(*s);
                }
            }
            got
        });
        ready_rx.recv().unwrap();
        handle
    });
    let out = dir.path().join("run.mcap");
    let mut daemon = daemon(&cfg, &names, &out, &[]);
    daemon.wait_line("state: running");
    let mut received = Vec::new();
    if let Some(m) = &stalled {
        // Read once, 3 s into the 4 s run (the frames live in the
        // daemon's shared memory: read them while it runs).
        std::thread::sleep(Duration::from_secs(3));
        while let Some(s) = m.cycle.receive().unwrap() {
            received.push(*s);
        }
    }
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
    done.store(true, Ordering::Relaxed);
    if let Some(h) = slow {
        received = h.join().unwrap();
    }
    let meta = daemon_metadata(&Recording::read(&out).unwrap());
    Figures { meta, received }
}

fn number(f: &Figures, key: &str) -> u64 {
    f.meta[key].parse().unwrap()
}

#[test]
fn a_stalled_or_slow_reader_leaves_the_loop_statistics_unchanged() {
    let runs = [
        ("baseline", Reader::None),
        ("stalled", Reader::Stalled),
        ("slow", Reader::Slow),
        ("baseline-again", Reader::None),
    ]
    .map(|(name, reader)| (name, run(name, reader)));
    for (name, f) in &runs {
        println!(
            "{name:>15}: cycles {} overruns {} jitter p50/p99/max {}/{}/{} ns, latency p99 {} ns, \
             skipped {}, loop allocations {}, frames read {}",
            f.meta["cycles"],
            f.meta["overruns"],
            f.meta["jitter_p50_ns"],
            f.meta["jitter_p99_ns"],
            f.meta["jitter_max_ns"],
            f.meta["latency_p99_ns"],
            f.meta["skipped_frames"],
            f.meta["loop_allocations"],
            f.received.len()
        );
        assert_eq!(f.meta["reason"], "completed", "{name}");
        assert_eq!(f.meta["loop_allocations"], "0", "{name}");
    }
    let baseline = number(&runs[0].1, "overruns").max(number(&runs[3].1, "overruns"));
    // A reader that held the loop up would cost an overrun for every cycle
    // of its stall (the stalled one: ~3000); bursts of this shared VM cost
    // a few dozen in any run, with a reader or without (43 seen once).
    let slack = 100 + 2 * baseline;
    for (name, f) in &runs[1..3] {
        let overruns = number(f, "overruns");
        assert!(
            overruns <= baseline + slack,
            "{name}: {overruns} overruns, baselines at most {baseline}"
        );
    }
    // The stalled subscriber kept the newest CYCLE_BUFFER frames, in order,
    // from well into the run: it overflowed, the loop went on. (The loop
    // runs on while it drains them: a frame or two more may arrive.)
    let stalled = &runs[1].1;
    assert!(
        (CYCLE_BUFFER..=CYCLE_BUFFER + 4).contains(&stalled.received.len()),
        "{}",
        stalled.received.len()
    );
    for w in stalled.received.windows(2) {
        assert_eq!(w[1].sequence, w[0].sequence + 1);
    }
    assert!(
        stalled.received[0].sequence > 2000,
        "{:?}",
        stalled.received[0]
    );
    // The slow reader lost frames between its reads; the loop handled every
    // feedback frame: a cycle each, or counted as skipped when a VM stall
    // of the daemon delivered two at once (seen: 3963 cycles + 52 skipped
    // on a 4 s run; that the reader did not cause the stall is the overrun
    // bound's job, against the baselines).
    let slow = &runs[2].1;
    let cycles = number(slow, "cycles") as usize;
    let skipped = number(slow, "skipped_frames") as usize;
    assert!(
        cycles + skipped >= 4000,
        "{cycles} cycles, {skipped} skipped"
    );
    assert!(
        slow.received.len() < cycles - 1000,
        "{} of {cycles}",
        slow.received.len()
    );
    assert!(
        slow.received.len() >= 4 * CYCLE_BUFFER,
        "{}",
        slow.received.len()
    );
    assert!(
        slow.received
            .windows(2)
            .all(|w| w[1].sequence > w[0].sequence)
    );
}
