//! Issue 13, the daemon side, with real processes (the daemon and its
//! emulator child) and real iceoryx2 ports in the test process: cycle
//! frames for monitors, and the steering services (reference checks,
//! parameter updates, requests).

mod common;

use common::{WAIT, daemon, dir_with_config, drain_all, lift, unique};
use core::time::Duration;
use pm_core::control::bp_network::Amplification;
use pm_core::control::hybrid::{HybridConfig, HybridController, Measurement, PositionLaw};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::trajectory::{Reference, paper_trajectory};
use pm_core::{JointVector, Params};
use pm_daemon::clock::monotonic_ns;
use pm_daemon::config::Config;
use pm_daemon::frames::{
    CycleFrame, DaemonStatus, DriveCommand, PARAM_BP_NETWORK, PARAM_FORCE_LAW, PARAM_FRICTION,
    PARAM_PID_GAINS, ParameterUpdate, REQUEST_CLEAR_FAULT, REQUEST_ENABLE, REQUEST_STOP,
    ReferenceInput, RejectionReason, Request, WIRE_VERSION,
};
use pm_daemon::services::{MonitorPorts, SteeringPorts, create_node, send};
use pm_daemon::state::{State, StopReason};
use pm_sim::recording::Recording;
use pm_sim::recording::messages::ControllerSample;
use std::collections::BTreeMap;
use std::time::Instant;

/// 200 Hz: timing is not the point here; SCHED_FIFO where allowed.
const BASE: &str = "[run]\nrate_hz = 200\n[realtime]\nfifo_priority = 10\n\
    [watchdog]\nfeedback_timeout_periods = 1000\nmax_frame_age_periods = 1000\n";

/// What a monitor read during a run.
struct Monitored {
    frames: Vec<CycleFrame>,
    commands: Vec<DriveCommand>,
    statuses: Vec<DaemonStatus>,
}

/// A 1 s run of the daemon with `cfg`, recorded to `out`, its cycle,
/// command and status services read every 10 ms by a monitor in this
/// process until the daemon exits (with code 0).
fn monitored_run(cfg: &std::path::Path, names: &common::Names, out: &std::path::Path) -> Monitored {
    let (node, _) = create_node("test-monitor", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let mut daemon = daemon(cfg, names, out, &["--duration", "1.0"]);
    let mut m = Monitored {
        frames: Vec::new(),
        commands: Vec::new(),
        statuses: Vec::new(),
    };
    let until = Instant::now() + WAIT;
    loop {
        let exited = daemon
            .wait_exit_timeout(Duration::from_millis(10))
            .is_some();
        assert!(Instant::now() < until, "the run did not end");
        drain_all(&monitor.cycle, &mut m.frames);
        drain_all(&monitor.command, &mut m.commands);
        drain_all(&monitor.status, &mut m.statuses);
        if exited {
            break;
        }
    }
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
    m
}

/// Every cycle frame of a run, read every 10 ms: sequences increase by one
/// (the 256-frame buffer covers the reader's gaps), and each frame's
/// command is the command the drives received (an independent
/// subscriber of `pm/<prefix>/command`).
#[test]
fn cycle_frames_number_every_cycle_and_match_the_commands() {
    let (dir, cfg) = dir_with_config(&format!("{BASE}[recording]\nenabled = false\n"));
    let names = unique("cycle");
    let out = dir.path().join("run.mcap");
    let Monitored {
        frames,
        commands,
        statuses,
    } = monitored_run(&cfg, &names, &out);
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
    let (mut matched, mut stepped) = (0, 0);
    for f in &running {
        // A cycle without a command says so, with zero forces.
        assert_eq!(f.commanded == 1, f.command_sequence != 0, "{f:?}");
        if f.commanded == 0 {
            assert_eq!(f.command_force, [0.0; 4]);
        }
        if let Some(c) = by_sequence.get(&f.command_sequence) {
            assert_eq!(c.force, f.command_force, "cycle {}", f.sequence);
            assert_eq!(c.reply_to, f.feedback_sequence);
            assert_eq!(c.timestamp_ns, f.timestamp_ns);
            matched += 1;
        }
        // A watchdog wake-up (no feedback in time: a VM stall) has no
        // step, so no measurement, latency or compute time to check.
        if f.feedback_sequence == 0 {
            continue;
        }
        stepped += 1;
        // The reference lengths are tracked: after the start-up transient
        // (the 200 Hz loop saturates at first), within 2 mm of the measured.
        for i in 0..4 {
            assert!(
                f.t < 0.2 || (f.reference_lengths[i] - f.lengths[i]).abs() < 2e-3,
                "{f:?}"
            );
        }
        assert!(f.latency_ns > 0 && f.compute_ns > 0, "{f:?}");
        // The BP-network PID has no estimates.
        assert!(f.estimates.iter().all(|v| v.is_nan()), "{f:?}");
    }
    assert!(
        stepped >= running.len() - 20,
        "{stepped} of {}",
        running.len()
    );
    assert!(
        matched >= running.len() - 20,
        "{matched} of {}",
        running.len()
    );
    let last = statuses.last().expect("statuses");
    assert!(last.cycles >= frames.last().unwrap().sequence, "{last:?}");
}

/// The adaptive law (`[controller] kind = "adaptive"`): its estimates θ̂
/// in every stepped cycle frame, NaN in a cycle without a step, and the
/// same values on the recording's `/estimates` at the same time; the
/// estimates move (the law adapts in the daemon).
#[test]
fn adaptive_estimates_reach_the_cycle_frames_and_the_recording() {
    let (dir, cfg) = dir_with_config(&format!("{BASE}[controller]\nkind = \"adaptive\"\n"));
    let names = unique("estimates");
    let out = dir.path().join("run.mcap");
    let frames = monitored_run(&cfg, &names, &out).frames;
    let recording = Recording::read(&out).expect("recording");
    let recorded: BTreeMap<i64, [f64; 34]> = recording
        .estimates
        .iter()
        .map(|e| ((e.t * 1e6).round() as i64, e.theta().into()))
        .collect();
    assert!(recorded.len() >= 150, "{} /estimates", recorded.len());
    let (mut stepped, mut matched) = (0, 0);
    for f in &frames {
        if f.feedback_sequence == 0 || f.state != State::Running as u32 {
            continue;
        }
        assert!(f.estimates.iter().all(|v| v.is_finite()), "{f:?}");
        stepped += 1;
        if let Some(r) = recorded.get(&((f.t * 1e6).round() as i64)) {
            assert_eq!(r, &f.estimates, "t = {}", f.t);
            matched += 1;
        }
    }
    assert!(
        stepped >= 150 && matched >= 100,
        "{stepped} stepped, {matched} matched"
    );
    let (first, last) = (&recording.estimates[0], recording.estimates.last().unwrap());
    let moved = (first.theta() - last.theta()).amax();
    assert!(moved > 1e-6, "the estimates did not move: {moved}");
}

/// A parameter update of `groups` with the frame's other values zero.
fn update(sequence: u64, groups: u32) -> ParameterUpdate {
    ParameterUpdate::new(sequence, monotonic_ns(), groups)
}

/// The steering services against a running daemon (BP-network PID,
/// external reference, 200 Hz, a 50 ms time-to-live): a streamed smooth lift
/// is followed; eight bad samples are each refused with their reason and index, seen in the
/// status and in the recording; a PID gain change is applied at a cycle
/// boundary: new amplification and force law (status, cycle frames and
/// `/parameters` agree on the cycle)
/// with the command continuous across it; two bad updates are refused.
#[test]
fn references_are_checked_and_parameters_change_at_a_cycle_boundary() {
    let (dir, cfg) = dir_with_config(&format!(
        "{BASE}[drives]\nsource = \"external\"\n[reference]\nsource = \"external\"\nmax_age_ms = 50.0\n"
    ));
    let names = unique("steer");
    let (node, _) = create_node("test-steering", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let steering = SteeringPorts::open(&node, &names.prefix).unwrap();
    // The drives drop 5 feedback frames 1.5 s after the release: cycles without a
    // control step (watchdog wake-ups) in the middle of the lift.
    let _emulator = common::emulator_with_faults(
        &names,
        dir.path(),
        200,
        "10",
        "[[fault]]\nkind = \"drop\"\nstart = 300\ncount = 5\n",
    );
    let out = dir.path().join("run.mcap");
    let mut daemon = daemon(&cfg, &names, &out, &["--duration", "2.5"]);
    daemon.wait_line("state: running");
    // The daemon's controller: the default design at its 200 Hz.
    let proposed = HybridConfig {
        sample_time: 1.0 / 200.0,
        ..HybridConfig::proposed(Params::paper()).unwrap()
    };
    let PositionLaw::BpNetwork(networks) = proposed
        .with_bandwidth(proposed.default_bandwidth())
        .unwrap()
        .position
    else {
        unreachable!()
    };
    let mut new_gains = [[0.0; 3]; 3];
    for (row, n) in new_gains.iter_mut().zip(&networks) {
        let Amplification::PerTerm { k_p, k_i, k_d } = n.amplification else {
            unreachable!()
        };
        *row = [1.3 * k_p, 2.0 * k_i, 0.8 * k_d];
    }
    // (reason, index) expected for each bad sample, by its sequence.
    let mut expected: BTreeMap<u64, (RejectionReason, Option<u32>)> = BTreeMap::new();
    // Refused in the same cycle as the sample before them: counted and recorded; the
    // status latches that cycle's first refusal (the cause).
    let mut follow_ups: Vec<u64> = Vec::new();
    let (mut frames, mut statuses) = (Vec::new(), Vec::new());
    let (mut sequence, mut last_good, mut bad_sent, mut updates_sent) = (0, 0, 0, 0);
    let mut skipped = false;
    let t0 = monotonic_ns();
    let until = Instant::now() + WAIT;
    while daemon.wait_exit_timeout(Duration::from_millis(5)).is_none() {
        assert!(Instant::now() < until, "the run did not end");
        drain_all(&monitor.cycle, &mut frames);
        drain_all(&monitor.status, &mut statuses);
        let now = monotonic_ns();
        let t = (now - t0) as f64 * 1e-9;
        sequence += 1;
        // Once, two numbers skipped: two samples the daemon counts as lost.
        if t >= 1.4 && !skipped {
            skipped = true;
            sequence += 2;
        }
        let mut frame = ReferenceInput::new(sequence, now, &lift(0.005, 0.5, t));
        let slot = ((t - 0.6) / 0.08).floor();
        let mut burst = None;
        if (0.0..9.0).contains(&slot) && slot as usize == bad_sent {
            bad_sent += 1;
            let (reason, index) = match slot as usize {
                0 => {
                    frame.version = 9;
                    (RejectionReason::Version, Some(0))
                }
                1 => {
                    frame.velocity[2] = f64::NAN;
                    (RejectionReason::NotFinite, Some(5))
                }
                2 => {
                    frame.velocity[1] = 3.0;
                    (RejectionReason::VelocityLimit, Some(1))
                }
                3 => {
                    frame.acceleration[0] = 0.5;
                    (RejectionReason::AccelerationLimit, Some(0))
                }
                4 => {
                    frame.position[0] = 1.3;
                    (RejectionReason::OutOfStroke, None)
                }
                5 => {
                    frame.position[0] += 0.005;
                    (RejectionReason::Discontinuous, Some(0))
                }
                6 => {
                    frame.sequence = last_good;
                    (RejectionReason::Sequence, Some(0))
                }
                7 => {
                    // Stamped 1 s ago: a stalled planner's sample.
                    frame.timestamp_ns = now - 1_000_000_000;
                    (RejectionReason::Stale, Some(0))
                }
                _ => {
                    // A burst: a jump, and at once a sample of the wrong version.
                    frame.position[0] += 0.005;
                    sequence += 1;
                    let mut next = ReferenceInput::new(sequence, now, &lift(0.005, 0.5, t));
                    next.version = 9;
                    follow_ups.push(sequence);
                    burst = Some(next);
                    (RejectionReason::Discontinuous, Some(0))
                }
            };
            expected.insert(frame.sequence, (reason, index));
        } else {
            last_good = sequence;
        }
        send(&steering.reference, frame).unwrap();
        if let Some(next) = burst {
            send(&steering.reference, next).unwrap();
        }
        let at = [0.25, 1.5, 1.7];
        if updates_sent < 3 && t >= at[updates_sent] {
            updates_sent += 1;
            let u = match updates_sent {
                1 => ParameterUpdate {
                    learning_rate: 0.005,
                    amplification: new_gains,
                    force_kv: 0.3,
                    force_ki: 80.0,
                    ..update(1, PARAM_BP_NETWORK | PARAM_FORCE_LAW)
                },
                // Joint-PID gains for the BP-network controller.
                2 => ParameterUpdate {
                    pid_gains: [[1.0; 3]; 3],
                    ..update(2, PARAM_PID_GAINS)
                },
                _ => ParameterUpdate {
                    force_kv: 0.5,
                    force_ki: -1.0,
                    ..update(3, PARAM_FORCE_LAW)
                },
            };
            send(&steering.parameters, u).unwrap();
        }
    }
    drain_all(&monitor.cycle, &mut frames);
    drain_all(&monitor.status, &mut statuses);
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
    assert_eq!((bad_sent, updates_sent), (9, 3), "the run ended early");

    // A cycle without a control step reports the reference in effect, not the pose.
    let wake_ups: Vec<usize> = (1..frames.len())
        .filter(|&k| frames[k].feedback_sequence == 0 && frames[k].state == State::Running as u32)
        .collect();
    assert!(!wake_ups.is_empty(), "no watchdog wake-up in the run");
    for &k in &wake_ups {
        let (frame, before) = (&frames[k], &frames[k - 1]);
        assert_eq!(
            frame.sequence,
            before.sequence + 1,
            "frames lost around {k}"
        );
        assert_eq!(
            frame.reference_position, before.reference_position,
            "{frame:?}"
        );
    }

    // Every bad sample was refused with its reason and index.
    let seen: BTreeMap<u64, (u32, u32)> = statuses
        .iter()
        .map(|s| {
            let r = s.reference_rejection;
            (r.sequence, (r.reason, r.index))
        })
        .collect();
    for (seq, (reason, index)) in &expected {
        let (r, i) = seen
            .get(seq)
            .unwrap_or_else(|| panic!("sample {seq} ({reason:?}) not refused: {seen:?}"));
        assert_eq!(*r, *reason as u32, "sample {seq}");
        if let Some(index) = index {
            assert_eq!(i, index, "sample {seq}");
        }
    }
    let last = statuses.last().unwrap();
    assert_eq!(last.reference_rejected, 10, "{last:?}");
    // The two skipped, and the number the `Sequence` sample replaced by an old one.
    assert_eq!(last.reference_lost, 3, "{last:?}");
    assert!(last.reference_accepted > 300, "{last:?}");

    // The gain change: status, cycle frames and recording agree.
    let applied = statuses
        .iter()
        .find(|s| s.parameter_sequence == 1)
        .expect("update 1 applied");
    let cycle = applied.parameter_cycle;
    let at = frames
        .iter()
        .position(|f| f.sequence == cycle)
        .expect("frame");
    let around: Vec<(u64, u64)> = frames[at - 2..at + 3]
        .iter()
        .map(|f| (f.sequence, f.parameter_sequence))
        .collect();
    assert_eq!(frames[at - 1].parameter_sequence, 0, "{cycle}: {around:?}");
    assert_eq!(frames[at].parameter_sequence, 1, "{cycle}: {around:?}");
    let step = |j: usize| {
        (0..4)
            .map(|i| (frames[j].command_force[i] - frames[j - 1].command_force[i]).abs())
            .fold(0.0, f64::max)
    };
    // The test streams the reference on its own clock (a sample every ~5 ms, not in
    // lockstep with the loop), so a cycle now and then tracks a sample a period old:
    // the command's usual cycle-to-cycle step has spikes of 10-16 N, whose height
    // varies. The switch may land on one, so it is bounded as in `test_live.py`: no more
    // than twice the largest of the 20 steps before, plus 0.5 N. (That the switching
    // cycle's command is the untouched controller's to 1e-9 N is proved in pm-core,
    // `controller_retune_is_bumpless_at_the_switch`.)
    let usual = (at - 20..at).map(step).fold(0.0, f64::max);
    let across = step(at).max(step(at + 1));
    println!("|ΔΓ| across the switch {across:.4} N, the 20 cycles before at most {usual:.4} N");
    assert!(across <= 2.0 * usual + 0.5, "{across} vs {usual}");
    assert_eq!(last.parameter_sequence, 1);
    assert_eq!(last.parameter_rejected, 2);
    assert_eq!(last.parameter_rejection.sequence, 3);
    assert_eq!(last.parameter_rejection.index, PARAM_FORCE_LAW);

    let rec = Recording::read(&out).unwrap();
    let p = &rec.parameters;
    assert_eq!(p.len(), 3, "{p:?}");
    assert_eq!(
        (p[0].sequence, p[0].cycle, p[0].outcome.as_str()),
        (1, cycle, "applied")
    );
    assert_eq!(
        (p[0].amp_kp_alpha, p[0].force_kv, p[0].learning_rate),
        (new_gains[1][0], 0.3, 0.005)
    );
    assert_eq!(
        (p[1].outcome.as_str(), p[1].index),
        ("invalid-parameter", PARAM_PID_GAINS)
    );
    assert_eq!(p[1].amp_kd_beta, new_gains[2][2], "values in effect");
    assert_eq!(
        (p[2].outcome.as_str(), p[2].index),
        ("invalid-parameter", PARAM_FORCE_LAW)
    );
    let recorded: Vec<u64> = rec
        .reference_rejections
        .iter()
        .map(|r| r.sequence)
        .collect();
    let mut refused: Vec<u64> = expected.keys().chain(&follow_ups).copied().collect();
    refused.sort_unstable();
    assert_eq!(recorded, refused);
    // The platform followed the lift.
    let end = rec.task.last().unwrap();
    let target = pm_core::trajectory::paper_trajectory(0.0).position[0] + 0.005;
    assert!(
        (end.z_d - target).abs() < 1e-12 && (end.z - target).abs() < 5e-4,
        "{end:?}"
    );
}

/// The friction law `c_v v + F_c tanh(v / v_s) + f_0` per limb (written
/// here, not pm-core's), `law` rows `[c_v, F_c, f_0]`.
fn friction_law(law: &[[f64; 3]; 4], smoothing: f64, v: &JointVector) -> JointVector {
    JointVector::from_fn(|i, _| {
        let [c_v, f_c, f_0] = law[i];
        c_v * v[i] + f_c * (v[i] / smoothing).tanh() + f_0
    })
}

/// Desired limb rates of the paper trajectory at `t`, by central
/// differences of its inverse kinematics (not through `J_0`).
fn desired_rates(t: f64) -> JointVector {
    let h = 1e-6;
    let lengths = |t| {
        inverse_kinematics(&Params::paper(), &paper_trajectory(t).position)
            .unwrap()
            .lengths
    };
    (lengths(t + h) - lengths(t - h)) / (2.0 * h)
}

/// The friction group over the wire (issue 19), on the paper trajectory
/// at 200 Hz: an update switching the feed-forward on with a table, a
/// smoothing velocity and a measured-rate weight is applied at a cycle
/// boundary; one with a negative Coulomb force is refused by the
/// controller's validation with the friction group's bit; one switching
/// it off is applied. A twin controller without friction, fed every
/// cycle's measurement and reference from the cycle frames, gives the
/// daemon's command up to the switching cycle; from the cycle after it
/// the two differ by exactly the friction law at `v = (1 − w) ḋ_d + w ḋ`
/// (computed here), and after the switch-off by nothing again. The
/// recording's `/parameters` carries the table in effect.
#[test]
fn a_friction_update_adds_the_friction_law_from_the_next_cycle() {
    // At 200 Hz the default design (80 rad/s) saturates limbs 1 and 3 now and then,
    // which hides the feed-forward; 30 rad/s does not. The law pushes on
    // an ideal plant that has no friction: the joint error reaches 7.2 mm
    // within 0.1 s of switching it on (measured), which the default 5 mm
    // following-error limit rightly stops; this test is of the command's
    // arithmetic, so the limits are off.
    let (dir, cfg) = dir_with_config(&format!(
        "{BASE}following_error_m = 0.0\nfollowing_error_tool_m = 0.0\n\
         [controller]\nbandwidth = 30.0\n"
    ));
    let names = unique("friction");
    let (node, _) = create_node("test-steering", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let steering = SteeringPorts::open(&node, &names.prefix).unwrap();
    let out = dir.path().join("run.mcap");
    let mut daemon = daemon(&cfg, &names, &out, &["--duration", "2.0"]);
    let law = [
        [30.0, 10.0, 1.5],
        [45.0, 20.0, -2.0],
        [20.0, 5.0, 0.5],
        [60.0, 12.0, 3.0],
    ];
    let (smoothing, weight) = (2e-3, 0.5);
    let on = ParameterUpdate {
        friction_enabled: 1,
        friction: law,
        friction_smoothing: smoothing,
        friction_measured_weight: weight,
        ..update(1, PARAM_FRICTION)
    };
    let mut bad = on;
    bad.sequence = 2;
    bad.friction[1][1] = -1.0;
    let updates = [on, bad, update(3, PARAM_FRICTION)];
    let (mut frames, mut statuses, mut sent) = (Vec::new(), Vec::new(), 0);
    let until = Instant::now() + WAIT;
    while daemon.wait_exit_timeout(Duration::from_millis(5)).is_none() {
        assert!(Instant::now() < until, "the run did not end");
        drain_all(&monitor.cycle, &mut frames);
        drain_all(&monitor.status, &mut statuses);
        let running = frames
            .last()
            .filter(|f: &&CycleFrame| f.state == State::Running as u32);
        if let Some(f) = running
            && sent < updates.len()
            && f.t >= [0.5, 0.8, 1.2][sent]
        {
            send(&steering.parameters, updates[sent]).unwrap();
            sent += 1;
        }
    }
    drain_all(&monitor.cycle, &mut frames);
    drain_all(&monitor.status, &mut statuses);
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
    assert_eq!(sent, 3, "the run ended early");
    for w in frames.windows(2) {
        assert_eq!(w[1].sequence, w[0].sequence + 1, "a cycle frame was lost");
    }
    let last = statuses.last().unwrap();
    let r = last.parameter_rejection;
    assert_eq!((last.parameter_sequence, last.parameter_rejected), (3, 1));
    assert_eq!(
        (r.sequence, r.reason, r.index),
        (2, RejectionReason::InvalidParameter as u32, PARAM_FRICTION)
    );
    let switch = |sequence| {
        frames
            .iter()
            .find(|f| f.parameter_sequence == sequence)
            .expect("applied")
            .sequence
    };
    let (on_cycle, off_cycle) = (switch(1), switch(3));

    // The twin: the daemon's own controller configuration, without the update.
    let config = Config::load(&cfg).unwrap().scenario().unwrap().controller;
    // The paper trajectory, through its lead-in (pm_sim::lead_in).
    let trajectory = Config::load(&cfg).unwrap().trajectory().unwrap();
    assert!(config.friction.is_none());
    let mut twin = HybridController::new(config).unwrap();
    let mut with_friction: Vec<(f64, JointVector)> = Vec::new();
    let mut without = 0;
    let mut worst = 0.0_f64;
    for f in frames
        .iter()
        .filter(|f| f.state == State::Running as u32 && f.feedback_sequence != 0)
    {
        let reference = Reference {
            position: f.reference_position.into(),
            velocity: f.reference_velocity.into(),
            acceleration: f.reference_acceleration.into(),
        };
        assert_eq!(
            reference,
            trajectory.reference(f.t).unwrap(),
            "cycle {}",
            f.sequence
        );
        let measurement = Measurement {
            lengths: f.lengths.into(),
            rates: f.rates.into(),
            force: f.measured_force[3],
            vision: None,
        };
        let expected = twin.step(&measurement, &reference).unwrap().forces;
        let difference = JointVector::from(f.command_force) - expected;
        if (on_cycle + 1..=off_cycle).contains(&f.sequence) {
            let v = desired_rates(f.t) * (1.0 - weight) + JointVector::from(f.rates) * weight;
            let friction = friction_law(&law, smoothing, &v);
            let off_by = (difference - friction).amax();
            worst = worst.max(off_by);
            // The difference quotient's error (1e-10 m/s) through tanh's slope F_c / v_s.
            assert!(off_by < 1e-5, "cycle {}: {difference:?}", f.sequence);
            with_friction.push((f.t, friction));
        } else {
            // The force law's integral absorbs each switch (bumpless), to rounding.
            assert!(
                difference.amax() < 1e-9,
                "cycle {}: {difference:?}",
                f.sequence
            );
            without += 1;
        }
    }
    println!(
        "friction on at cycle {on_cycle}, off at {off_cycle}: {} cycles with the law \
         (worst {worst:.2e} N off it), {without} without",
        with_friction.len()
    );
    assert!(
        with_friction.len() > 100 && without > 150,
        "{} {without}",
        with_friction.len()
    );

    let rec = pm_sim::recording::Recording::read(&out).unwrap();
    let p = &rec.parameters;
    assert_eq!(p.len(), 3, "{p:?}");
    assert_eq!((p[0].outcome.as_str(), p[0].cycle), ("applied", on_cycle));
    assert_eq!(
        (
            p[0].friction_enabled,
            p[0].friction_coulomb_2,
            p[0].friction_offset_4
        ),
        (1, 20.0, 3.0)
    );
    assert_eq!(
        (p[0].friction_smoothing, p[0].friction_measured_weight),
        (smoothing, weight)
    );
    assert_eq!(
        (p[1].outcome.as_str(), p[1].index, p[1].friction_viscous_3),
        ("invalid-parameter", PARAM_FRICTION, 20.0),
        "refused: the values in effect"
    );
    assert_eq!(
        (p[2].outcome.as_str(), p[2].friction_enabled),
        ("applied", 0)
    );
    assert!(p[2].friction_coulomb_1.is_nan());
    // The recorded /controller feed-forward is the same law, cycle by cycle.
    // A missed cycle (a VM stall) is recorded at the time its feedback was
    // due, the time of the stepped cycle after it, without a status (NaN):
    // the stepped cycle's row is the one with a feed-forward.
    let mut matched = 0;
    for (t, friction) in &with_friction {
        let stepped = |c: &&ControllerSample| c.t == *t && !c.friction_f1.is_nan();
        if let Some(c) = rec.controller.iter().find(stepped) {
            let recorded = [c.friction_f1, c.friction_f2, c.friction_f3, c.friction_f4];
            assert!(
                (JointVector::from(recorded) - friction).amax() < 1e-5,
                "t {t}: {recorded:?} vs {friction:?}"
            );
            matched += 1;
        }
    }
    assert_eq!(matched, with_friction.len());
}

/// Polls the status until `until` holds for one (bounded by [`WAIT`]).
fn wait_status(
    monitor: &MonitorPorts,
    seen: &mut Vec<DaemonStatus>,
    what: &str,
    until: impl Fn(&DaemonStatus) -> bool,
) -> DaemonStatus {
    let deadline = Instant::now() + WAIT;
    loop {
        let from = seen.len();
        drain_all(&monitor.status, seen);
        if let Some(s) = seen[from..].iter().find(|s| until(s)) {
            return *s;
        }
        assert!(
            Instant::now() < deadline,
            "no status with {what}: {:?}",
            seen.last()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn request(kind: u32, sequence: u64) -> Request {
    Request {
        version: WIRE_VERSION,
        kind,
        sequence,
        timestamp_ns: monotonic_ns(),
    }
}

/// `[remote]` closed (the default): enable and clear are refused with
/// `not-allowed`; stop is always allowed and ends the run in SafeStop
/// (reason `request`, exit code 0).
#[test]
fn requests_are_refused_unless_the_configuration_allows_them() {
    let (dir, cfg) = dir_with_config(&format!("{BASE}[recording]\nenabled = false\n"));
    let names = unique("closed");
    let (node, _) = create_node("test-steering", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let steering = SteeringPorts::open(&node, &names.prefix).unwrap();
    let out = dir.path().join("run.mcap");
    let mut daemon = daemon(&cfg, &names, &out, &["--duration", "30"]);
    daemon.wait_line("state: running");
    let mut seen = Vec::new();
    for (kind, sequence) in [(REQUEST_ENABLE, 1), (REQUEST_CLEAR_FAULT, 2)] {
        send(&steering.request, request(kind, sequence)).unwrap();
        let s = wait_status(&monitor, &mut seen, "the refusal", |s| {
            s.request_sequence == sequence
        });
        let r = s.request_rejection;
        assert_eq!(
            (r.sequence, r.reason, r.index),
            (sequence, RejectionReason::NotAllowed as u32, kind)
        );
        assert_eq!(s.state, State::Running as u32);
    }
    send(&steering.request, request(REQUEST_STOP, 3)).unwrap();
    let s = wait_status(&monitor, &mut seen, "the stop", |s| s.request_sequence == 3);
    assert_eq!(
        (s.state, s.reason),
        (State::SafeStop as u32, StopReason::Request as u32)
    );
    assert_eq!(s.request_rejection.sequence, 2, "the stop was not refused");
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
    assert!(
        daemon.output().contains("reason: request"),
        "{}",
        daemon.output()
    );
}

/// `[remote] start = "on-request"` with enable and clear allowed: the
/// daemon waits in Ready (drives braked) until an enable, runs, stops on
/// request, waits in SafeStop instead of exiting, refuses an enable there
/// (`wrong-state`) and a parameter update (`wrong-state`), clears back to
/// Ready and runs again after a second enable, where the update is
/// accepted; SIGTERM ends it.
#[test]
fn enable_on_request_and_clear_after_a_safe_stop() {
    let (dir, cfg) = dir_with_config(&format!(
        "{BASE}[reference]\nsource = \"external\"\n[recording]\nenabled = false\n\
         [remote]\nstart = \"on-request\"\nallow_enable = true\nallow_clear_fault = true\n"
    ));
    let names = unique("open");
    let (node, _) = create_node("test-steering", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let steering = SteeringPorts::open(&node, &names.prefix).unwrap();
    let out = dir.path().join("run.mcap");
    let mut daemon = daemon(&cfg, &names, &out, &["--duration", "60"]);
    let mut seen = Vec::new();
    let ready = wait_status(&monitor, &mut seen, "Ready for 0.5 s", |s| {
        s.state == State::Ready as u32 && s.cycles >= 100
    });
    assert_eq!(ready.state, State::Ready as u32);
    assert!(
        !daemon.output().contains("state: running"),
        "{}",
        daemon.output()
    );
    let mut cycle = Vec::new();
    drain_all(&monitor.cycle, &mut cycle);
    assert!(!cycle.is_empty(), "cycle frames in Ready");
    assert!(
        cycle.iter().all(|f| f.state == State::Ready as u32),
        "no Running cycle before the enable"
    );
    let steps: [(u32, u64, Option<RejectionReason>, State); 6] = [
        (
            REQUEST_CLEAR_FAULT,
            1,
            Some(RejectionReason::WrongState),
            State::Ready,
        ),
        (REQUEST_ENABLE, 2, None, State::Running),
        (REQUEST_STOP, 3, None, State::SafeStop),
        (
            REQUEST_ENABLE,
            4,
            Some(RejectionReason::WrongState),
            State::SafeStop,
        ),
        (REQUEST_CLEAR_FAULT, 5, None, State::Ready),
        (REQUEST_ENABLE, 6, None, State::Running),
    ];
    for (kind, sequence, refused, state) in steps {
        // Let the state settle (the drives release or brake) first.
        std::thread::sleep(Duration::from_millis(300));
        send(&steering.request, request(kind, sequence)).unwrap();
        let s = wait_status(&monitor, &mut seen, "the answer", |s| {
            s.request_sequence == sequence && s.state == state as u32
        });
        match refused {
            Some(reason) => assert_eq!(
                (s.request_rejection.sequence, s.request_rejection.reason),
                (sequence, reason as u32)
            ),
            None => assert_ne!(s.request_rejection.sequence, sequence),
        }
        if state == State::SafeStop && refused.is_none() {
            // Stopped, a parameter update is refused (it could not take
            // effect when it says).
            let u = ParameterUpdate {
                force_kv: 0.3,
                force_ki: 80.0,
                ..update(1, PARAM_FORCE_LAW)
            };
            send(&steering.parameters, u).unwrap();
            let s = wait_status(&monitor, &mut seen, "the parameter refusal", |s| {
                s.parameter_rejection.sequence == 1
            });
            assert_eq!(
                (s.parameter_rejection.reason, s.parameter_rejection.index),
                (RejectionReason::WrongState as u32, State::SafeStop as u32)
            );
        }
    }
    // Running again, and still running after a while (the hand-shake and
    // the start-pose check passed).
    std::thread::sleep(Duration::from_millis(500));
    let s = wait_status(&monitor, &mut seen, "running", |s| s.request_sequence == 6);
    assert_eq!(s.state, State::Running as u32, "{s:?}");
    // Running again, the same update is accepted (a refused sequence does
    // not count as the last one).
    let u = ParameterUpdate {
        force_kv: 0.3,
        force_ki: 80.0,
        ..update(1, PARAM_FORCE_LAW)
    };
    send(&steering.parameters, u).unwrap();
    wait_status(&monitor, &mut seen, "the update applied", |s| {
        s.parameter_sequence == 1
    });
    let runs = daemon.output().matches("state: running").count();
    assert_eq!(runs, 2, "{}", daemon.output());
    assert!(daemon.term());
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
}

/// A real Fault, then a clear: external drives (the emulator with a fault
/// plan) jump limb 3's encoder by 2 mm for 3 frames 1 s after each
/// release; the controller faults (inconsistent lengths); a clear (allowed) brings the
/// daemon back to Ready and Running, holding the pose where it stopped;
/// a stop and SIGTERM end it before the fault repeats.
#[test]
fn clear_after_a_fault() {
    let (dir, cfg) = dir_with_config(&format!(
        "{BASE}[drives]\nsource = \"external\"\n[reference]\nsource = \"external\"\n\
         [recording]\nenabled = false\n[remote]\nallow_clear_fault = true\n"
    ));
    let names = unique("clear");
    let (node, _) = create_node("test-steering", Some(&names.domain)).unwrap();
    let monitor = MonitorPorts::open(&node, &names.prefix).unwrap();
    let steering = SteeringPorts::open(&node, &names.prefix).unwrap();
    let _emulator = common::emulator_with_faults(
        &names,
        dir.path(),
        200,
        "10",
        "[[fault]]\nkind = \"jump-encoder\"\nlimb = 3\njump_m = 0.002\nstart = 200\ncount = 3\n",
    );
    let out = dir.path().join("run.mcap");
    let mut daemon = daemon(&cfg, &names, &out, &["--duration", "60"]);
    let mut seen = Vec::new();
    let fault = wait_status(&monitor, &mut seen, "the fault", |s| {
        s.state == State::Fault as u32
    });
    assert_eq!(fault.reason, StopReason::Controller as u32, "{fault:?}");
    // Still there after its linger cycles: waiting for a clear.
    std::thread::sleep(Duration::from_millis(300));
    assert!(daemon.wait_exit_timeout(Duration::ZERO).is_none());
    send(&steering.request, request(REQUEST_CLEAR_FAULT, 1)).unwrap();
    let s = wait_status(&monitor, &mut seen, "running again", |s| {
        s.request_sequence == 1 && s.state == State::Running as u32
    });
    assert_ne!(s.request_rejection.sequence, 1, "{s:?}");
    // The held pose is where the platform stopped: the start-pose check
    // passed, and the run goes on.
    std::thread::sleep(Duration::from_millis(300));
    send(&steering.request, request(REQUEST_STOP, 2)).unwrap();
    let s = wait_status(&monitor, &mut seen, "the stop", |s| s.request_sequence == 2);
    assert_eq!(
        (s.state, s.reason),
        (State::SafeStop as u32, StopReason::Request as u32)
    );
    assert_eq!(daemon.output().matches("state: running").count(), 2);
    assert!(daemon.term());
    assert_eq!(daemon.exit_code(), 0, "{}", daemon.output());
}
