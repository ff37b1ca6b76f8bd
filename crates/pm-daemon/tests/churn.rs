//! Clients come and go, the loop does not notice (issue 22): the daemon
//! runs 4 s at 1 kHz three times: without clients (twice, for the
//! spread), and while eight monitor processes and a steering client
//! process connect, read and leave over and over. Each connection is a new
//! iceoryx2 node with new ports (as a new process would be): a monitor
//! reads the cycle frames, the status and the relay's feedback and command
//! copies for 40–120 ms, then drops everything; the steering client opens
//! the steering publishers, sends a few requests (clear-fault while
//! Running: refused, so harmless, but each one travels relay → loop →
//! status) and leaves.
//!
//! Bars: the loop allocated nothing in every run, the relay dropped
//! nothing, and the churn run's overruns are within the baselines' spread
//! (the bound of `stalled_reader.rs`). The clients prove they did their
//! part: every monitor connected at least [`MIN_CONNECTIONS`] times and read
//! cycle frames each time; the daemon handled the steering client's
//! requests. The children are this test binary itself, re-executed with
//! the ignored test [`churn_child`] (real processes; the figures are
//! printed with `--nocapture`).

mod common;

use common::{daemon, daemon_metadata, dir_with_config, unique};
use core::time::Duration;
use pm_daemon::clock::monotonic_ns;
use pm_daemon::frames::{REQUEST_CLEAR_FAULT, Request, WIRE_VERSION};
use pm_daemon::services::{MonitorPorts, SteeringPorts, create_node, send};
use pm_sim::recording::Recording;
use std::collections::BTreeMap;
use std::process::{Child, Command, Stdio};
use std::time::Instant;

const CONFIG: &str = "[run]\nrate_hz = 1000\nduration_s = 4.0\n\
    [realtime]\nfifo_priority = 10\n\
    [watchdog]\nfeedback_timeout_periods = 1000\nmax_frame_age_periods = 1000\n\
    [drives]\ncommand_timeout_s = 10.0\n";
/// Monitor processes of the churn run (the services admit 8 subscribers).
const MONITORS: usize = 8;
/// Connections each monitor must have made during the run.
const MIN_CONNECTIONS: u64 = 5;
/// Requests per steering connection.
const REQUESTS: u64 = 3;

/// The role of a child process (environment `PM_CHURN_ROLE`).
const ROLE: &str = "PM_CHURN_ROLE";

/// One child's work: connect, read or send, leave, until `PM_CHURN_MS`
/// milliseconds have passed; prints `churn: connections N frames M`.
/// Ignored: only [`clients_connecting_and_leaving_cost_the_loop_nothing`]
/// runs it, in child processes.
#[test]
#[ignore = "a child process of clients_connecting_and_leaving_cost_the_loop_nothing"]
fn churn_child() {
    let role = std::env::var(ROLE).unwrap();
    let domain = std::env::var("PM_CHURN_DOMAIN").unwrap();
    let prefix = std::env::var("PM_CHURN_PREFIX").unwrap();
    let ms: u64 = std::env::var("PM_CHURN_MS").unwrap().parse().unwrap();
    let seed: u64 = std::env::var("PM_CHURN_SEED").unwrap().parse().unwrap();
    let until = Instant::now() + Duration::from_millis(ms);
    let (mut connections, mut frames) = (0_u64, 0_u64);
    let mut k = seed;
    while Instant::now() < until {
        // A small LCG spreads the children's rhythms.
        k = k.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
        let hold = Duration::from_millis(40 + (k >> 33) % 80);
        let (node, _) = create_node(&format!("churn-{role}-{seed}"), Some(&domain)).unwrap();
        match role.as_str() {
            "monitor" => {
                let m = MonitorPorts::open(&node, &prefix).unwrap();
                let end = Instant::now() + hold;
                let mut read = 0;
                while Instant::now() < end {
                    while let Some(s) = m.cycle.receive().unwrap() {
                        assert!(s.sequence > 0);
                        read += 1;
                    }
                    while m.status.receive().unwrap().is_some() {}
                    while m.feedback.receive().unwrap().is_some() {}
                    while m.command.receive().unwrap().is_some() {}
                    std::thread::sleep(Duration::from_millis(10));
                }
                if read > 0 {
                    connections += 1;
                    frames += read;
                }
            }
            "steering" => {
                let s = SteeringPorts::open(&node, &prefix).unwrap();
                for _ in 0..REQUESTS {
                    let now = monotonic_ns();
                    let request = Request {
                        version: WIRE_VERSION,
                        kind: REQUEST_CLEAR_FAULT,
                        sequence: now,
                        timestamp_ns: now,
                    };
                    send(&s.request, request).unwrap();
                    frames += 1;
                    std::thread::sleep(hold / 4);
                }
                connections += 1;
            }
            other => panic!("unknown role {other}"),
        }
        drop(node);
        std::thread::sleep(Duration::from_millis(15));
    }
    println!("churn: connections {connections} frames {frames}");
}

/// Starts a child of `role` for `ms` milliseconds.
fn child(role: &str, names: &common::Names, ms: u64, seed: u64) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "churn_child", "--ignored", "--nocapture"])
        .args(["--test-threads", "1"])
        .env(ROLE, role)
        .env("PM_CHURN_DOMAIN", &names.domain)
        .env("PM_CHURN_PREFIX", &names.prefix)
        .env("PM_CHURN_MS", ms.to_string())
        .env("PM_CHURN_SEED", seed.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// `(connections, frames)` a child printed, after it exited 0.
fn child_figures(c: Child) -> (u64, u64) {
    let out = c.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The harness prints `test churn_child ... ` before the child's line.
    let line = text
        .split("churn: connections")
        .nth(1)
        .unwrap_or_else(|| panic!("no figures in {text}"));
    let n: Vec<u64> = line
        .lines()
        .next()
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    assert_eq!(n.len(), 2, "{text}");
    (n[0], n[1])
}

struct Run {
    meta: BTreeMap<String, String>,
    /// `(connections, frames)` of each monitor, then the steering client.
    clients: Vec<(u64, u64)>,
}

fn run(name: &str, churn: bool) -> Run {
    let (dir, cfg) = dir_with_config(CONFIG);
    let names = unique(name);
    let out = dir.path().join("run.mcap");
    let mut d = daemon(&cfg, &names, &out, &[]);
    d.wait_line("state: running");
    let mut children = Vec::new();
    if churn {
        // Most of the 4 s run: the clients start after the loop runs and
        // stop before it ends.
        for i in 0..MONITORS {
            children.push(child("monitor", &names, 3000, 11 + i as u64));
        }
        children.push(child("steering", &names, 3000, 99));
    }
    let clients = children.into_iter().map(child_figures).collect();
    assert_eq!(d.exit_code(), 0, "{}", d.output());
    let meta = daemon_metadata(&Recording::read(&out).unwrap());
    Run { meta, clients }
}

fn number(r: &Run, key: &str) -> u64 {
    r.meta[key]
        .parse()
        .unwrap_or_else(|_| panic!("{key}: {}", r.meta[key]))
}

#[test]
fn clients_connecting_and_leaving_cost_the_loop_nothing() {
    let started = Instant::now();
    let runs = [
        ("baseline", false),
        ("churn", true),
        ("baseline-again", false),
    ]
    .map(|(name, churn)| (name, run(name, churn)));
    for (name, r) in &runs {
        println!(
            "{name:>15}: cycles {} overruns {} latency p50/p99 {}/{} ns, loop allocations {}, \
             relay dropped {} (steering {}), relayed steering {}, clients {:?}",
            r.meta["cycles"],
            r.meta["overruns"],
            r.meta["latency_p50_ns"],
            r.meta["latency_p99_ns"],
            r.meta["loop_allocations"],
            r.meta["relay_dropped"],
            r.meta["steering_dropped"],
            r.meta["relay_steering"],
            r.clients
        );
        assert_eq!(r.meta["reason"], "completed", "{name}");
        assert_eq!(number(r, "loop_allocations"), 0, "{name}");
        assert_eq!(number(r, "relay_dropped"), 0, "{name}");
        assert_eq!(number(r, "steering_dropped"), 0, "{name}");
    }
    let churn = &runs[1].1;
    let (monitors, steering) = churn.clients.split_at(MONITORS);
    for (i, &(connections, frames)) in monitors.iter().enumerate() {
        assert!(
            connections >= MIN_CONNECTIONS && frames >= connections,
            "monitor {i}: {connections} connections, {frames} frames"
        );
    }
    let (connections, sent) = steering[0];
    assert!(connections >= MIN_CONNECTIONS, "steering: {connections}");
    // Every request reached the loop through the relay (each is refused
    // and recorded; the relay counts what it handed over).
    assert_eq!(number(churn, "relay_steering"), sent, "{:?}", churn.meta);
    assert_eq!(number(&runs[0].1, "relay_steering"), 0);
    let baseline = number(&runs[0].1, "overruns").max(number(&runs[2].1, "overruns"));
    let slack = 100 + 2 * baseline;
    let overruns = number(churn, "overruns");
    assert!(
        overruns <= baseline + slack,
        "churn: {overruns} overruns, baselines at most {baseline}"
    );
    println!("three runs in {:.1} s", started.elapsed().as_secs_f64());
}

/// A subscriber of `T` on the service `leaf` as it is (raw iceoryx2, the
/// way another program would try).
fn raw_subscriber<T: core::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + 'static>(
    node: &iceoryx2::prelude::Node<pm_daemon::services::Ipc>,
    prefix: &str,
    leaf: &str,
) -> Result<(), iceoryx2::port::subscriber::SubscriberCreateError> {
    use iceoryx2::prelude::ServiceName;
    let name = ServiceName::new(&pm_daemon::services::service_name(prefix, leaf)).unwrap();
    let service = node
        .service_builder(&name)
        .publish_subscribe::<T>()
        .open()
        .expect("the service exists while the daemon runs");
    service.subscriber_builder().create().map(drop)
}

#[test]
fn the_loop_s_services_refuse_a_second_subscriber() {
    use iceoryx2::port::subscriber::SubscriberCreateError::ExceedsMaxSupportedSubscribers;
    use pm_daemon::frames::{DriveCommand, DriveFeedback, PoseFeedback};
    let (dir, cfg) = dir_with_config("[run]\nrate_hz = 200\nduration_s = 2.0\n");
    let names = unique("point-to-point");
    let out = dir.path().join("run.mcap");
    let mut d = daemon(&cfg, &names, &out, &[]);
    d.wait_line("state: running");
    let (node, _) = create_node("stray", Some(&names.domain)).unwrap();
    let p = &names.prefix;
    assert_eq!(
        raw_subscriber::<DriveCommand>(&node, p, "command"),
        Err(ExceedsMaxSupportedSubscribers)
    );
    assert_eq!(
        raw_subscriber::<DriveFeedback>(&node, p, "feedback"),
        Err(ExceedsMaxSupportedSubscribers)
    );
    assert_eq!(
        raw_subscriber::<PoseFeedback>(&node, p, "pose"),
        Err(ExceedsMaxSupportedSubscribers)
    );
    // The relay's copies are open to it.
    assert_eq!(
        raw_subscriber::<DriveCommand>(&node, p, "monitor/command"),
        Ok(())
    );
    // pm-daemon's own monitor ports name the copies, so they connect.
    assert!(MonitorPorts::open(&node, p).is_ok());
    drop(node);
    assert_eq!(d.exit_code(), 0, "{}", d.output());
    let meta = daemon_metadata(&Recording::read(&out).unwrap());
    assert_eq!(meta["loop_allocations"], "0", "{meta:?}");
    assert_eq!(meta["reason"], "completed");
}
