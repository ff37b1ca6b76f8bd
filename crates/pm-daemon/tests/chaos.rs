//! Chaos (issue 22): seeded random fault plans, mixtures of the drive
//! emulator's faults at random times, against the real daemon, with the
//! same invariants checked on every run.
//!
//! ## The generator
//! A plan is a function of its seed alone (splitmix64, no dependency):
//! 1–4 faults, each of a random kind with random counts, limbs and
//! parameters within the ranges below, at random starts. The faults are
//! laid out one after the other: the first starts 20–50 frames after the
//! release, each next one 5–25 frames after the previous one's
//! *footprint* (its frames plus what they leave behind: a delay's backlog,
//! a reorder's held frame; for a stopping fault, its reaction bound plus
//! 10). So no two faults overlap, and the reaction to each is that of the
//! table (`fault_plan.rs` checks each alone): **overlaps are not generated**
//! (a stuck sensor over a stop of publishing, say, would make the outcome
//! a race). Benign kinds are drawn twice as often as stopping ones.
//!
//! A stale delay has at least 4 frames: the window's last delayed frame
//! goes out in one burst with the `periods` frames queued behind it, more
//! than the daemon's subscriber buffers (`SUBSCRIBER_BUFFER`, 16; the
//! oldest is overwritten), so it never reaches the daemon; with 3 frames
//! that one was the third stale frame, and the daemon rejected 2 and went
//! on (seeds 123 and 187 of the first 200-plan run, before this rule).
//!
//! ## The prediction
//! The earliest stopping fault decides the end: its state, reason and exit
//! code, and its reaction within its bound (periods after the fault's first
//! frame). Faults before it are benign and must leave the run alone (their
//! rejections counted exactly); faults after it start after its bound and
//! cannot change the latched outcome (they may or may not reach the drives
//! before the brake, so they are not checked). A plan without a stopping
//! fault completes (exit 0, `completed`).
//!
//! Settings (200 Hz, 2 s, SCHED_FIFO 10 where allowed, as `fault_plan.rs`):
//! `feedback_timeout_periods = 100`, `max_frame_age_periods = 40`,
//! `max_consecutive_rejected = 3`, `stuck_force_periods = 20`.
//!
//! | fault (generated) | reaction | periods after the fault's first frame |
//! |---|---|---|
//! | drop 1–10 frames | ignored; `skipped_frames` ≥ the drops | — |
//! | delay 1–5 periods × 1–20 frames | accepted | — |
//! | duplicate 1–8 frames | `count` rejected `sequence` | — |
//! | reorder 2–10 frames (even) | `count / 2` rejected `sequence` | — |
//! | corrupt 1–2 frames (nan, stroke, version, repeat, old) | rejected and counted by reason | — |
//! | stick the force sensor 5–15 frames | ignored (shorter than the 20) | — |
//! | corrupt 3–6 frames (nan, stroke, version) | SafeStop `rejected-frames` | exactly 2 (the third frame) |
//! | delay 45–55 periods × 4–10 frames | SafeStop `rejected-frames` (stale) | exactly `periods + 2` |
//! | stop publishing | SafeStop `feedback-timeout` | exactly 99 (the timeout after the last frame) |
//! | stick the force sensor for good | SafeStop `stuck-sensor` | 20 |
//! | jump an encoder ±0.5–5 mm, 2–10 frames | Fault `controller-fault` | 0 |
//! | freeze a drive for good | Fault `controller-fault` | 0–2 |
//!
//! Where the stop is on a frame or a watchdog wake-up, its period is the
//! recording's (the first stopped `/controller` sample's trajectory time
//! against the fault's first frame, as in `fault_plan.rs`), and a frame
//! the daemon never used (skipped under load: missing from `/joints`)
//! may delay a stop on a frame by that many periods, no more. A stop on
//! rejected frames records the time of the last *accepted* frame, so its
//! period is the rejected frame's sequence, which the daemon prints right
//! after the stop (`rejected feedback frame S`), plus the delay it
//! travelled with (an emulator frame `k` delayed by `d` goes out at tick
//! `k + d`).
//!
//! ## The invariants, on every run
//! 1. Every command is finite: each `/forces` sample's `f1..f4` are
//!    finite, or all NaN in a Running cycle without feedback (a watchdog
//!    wake-up or a rejected frame: no command is sent, the recorder writes
//!    NaN for "none"); the drives rejected no command (`daemon` metadata
//!    `drive_commands_rejected = 0`).
//! 2. The end state, reason and exit code are the prediction's; the
//!    reaction is within its bound; each fault before the stop reached the
//!    drives at its frame (`event=fault`), and its rejections are counted.
//! 3. The recording reads back (`Recording::read`), `/joints`, `/task`,
//!    `/forces` non-empty, one `/forces`, `/controller` and `/loop` sample
//!    per cycle with no cycle missing, no record dropped.
//! 4. `loop_allocations = 0`.
//!
//! The suite runs [`SUITE_SEEDS`] (every outcome but one, always the same
//! plans) and a fresh sample of [`SAMPLE_PLANS`] plans: consecutive seeds
//! from one derived from the commit (`git rev-parse HEAD`; the clock
//! where there is no git), so each commit's CI run meets plans no earlier
//! run met, in about 40 s. It prints the seeds and the command that
//! replays them. `bash scripts/chaos.sh [PLANS] [FIRST_SEED]` runs many
//! (the `#[ignore]`d test, `CHAOS_PLANS`, `CHAOS_SEED`), with the summary
//! in docs/robustness.md.

mod common;

use common::{daemon, daemon_metadata, dir_with_config, emulator_with_faults, unique};
use core::fmt::Write as _;
use pm_sim::recording::Recording;
use std::collections::BTreeMap;
use std::io::Write as _;

const RATE: u32 = 200;
const TS: f64 = 1.0 / RATE as f64;
const FIFO: &str = "10";
/// Trajectory steps of a run (2 s).
const STEPS: u64 = 400;
const FEEDBACK_TIMEOUT: u64 = 100;
const MAX_AGE: u64 = 40;
const STUCK: u64 = 20;
/// Extra frames after a stopping fault's bound before the next fault.
const MARGIN: u64 = 10;
/// The suite's plans: 4 faults ending in a jumped encoder, 4 benign
/// ones, a stale delay, a stop of publishing after a duplicate, a stuck
/// sensor after a drop: every outcome but a frozen drive.
const SUITE_SEEDS: [u64; 5] = [7, 12, 19, 21, 25];
/// Plans of the suite's fresh sample (about 3 s each).
const SAMPLE_PLANS: u64 = 12;

/// splitmix64: a small, seedable, well-mixed generator.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `lo..=hi`.
    fn range(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo + 1)
    }

    fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        items[self.next() as usize % items.len()]
    }
}

/// How `corrupt` spoils a frame, and the rejection it earns.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Corruption {
    Nan,
    Stroke,
    Version,
    Repeat,
    Old,
}

impl Corruption {
    const fn name(self) -> &'static str {
        match self {
            Self::Nan => "nan",
            Self::Stroke => "stroke",
            Self::Version => "version",
            Self::Repeat => "repeat",
            Self::Old => "old",
        }
    }

    /// The `rejected_…` counter of the daemon metadata.
    const fn counter(self) -> &'static str {
        match self {
            Self::Nan => "not-finite",
            Self::Stroke => "out-of-stroke",
            Self::Version => "version",
            Self::Repeat | Self::Old => "sequence",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    Drop {
        count: u64,
    },
    Delay {
        periods: u64,
        count: u64,
    },
    Duplicate {
        count: u64,
    },
    Reorder {
        count: u64,
    },
    Corrupt {
        corruption: Corruption,
        count: u64,
    },
    /// `None`: to the end of the run.
    StickForce {
        count: Option<u64>,
    },
    FreezeDrive {
        limb: u64,
    },
    JumpEncoder {
        limb: u64,
        jump_m: f64,
        count: u64,
    },
    StopPublishing,
}

/// How the period of a stop is read ([module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Clock {
    /// The recording's time of the stop; frames the daemon did not use
    /// may add their periods (`slack`).
    Recording { slack: bool },
    /// The rejected frame's sequence on the console, plus its delay.
    Console { delay: u64 },
}

/// The documented reaction to a stopping fault.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Reaction {
    code: i32,
    state: &'static str,
    reason: &'static str,
    /// Periods after the fault's first frame.
    min: u64,
    max: u64,
    clock: Clock,
}

impl Fault {
    /// The name in the per-kind summary (the emulator's kind, with the
    /// stopping variants of a benign kind told apart).
    fn label(self) -> &'static str {
        match self {
            Self::Drop { .. } => "drop",
            Self::Delay { periods, .. } if periods > MAX_AGE => "delay-stale",
            Self::Delay { .. } => "delay",
            Self::Duplicate { .. } => "duplicate",
            Self::Reorder { .. } => "reorder",
            Self::Corrupt { count, .. } if count >= 3 => "corrupt-3+",
            Self::Corrupt { .. } => "corrupt",
            Self::StickForce { count: Some(_) } => "stick-force-short",
            Self::StickForce { count: None } => "stick-force",
            Self::FreezeDrive { .. } => "freeze-drive",
            Self::JumpEncoder { .. } => "jump-encoder",
            Self::StopPublishing => "stop-publishing",
        }
    }

    /// `None` for a benign fault.
    fn reaction(self) -> Option<Reaction> {
        let safe_stop = |reason, min, max, clock| Reaction {
            code: 3,
            state: "safe-stop",
            reason,
            min,
            max,
            clock,
        };
        let fault = |min, max| Reaction {
            code: 4,
            state: "fault",
            reason: "controller-fault",
            min,
            max,
            clock: Clock::Recording { slack: true },
        };
        match self {
            Self::Corrupt { count, .. } if count >= 3 => Some(safe_stop(
                "rejected-frames",
                2,
                2,
                Clock::Console { delay: 0 },
            )),
            Self::Delay { periods, .. } if periods > MAX_AGE => Some(safe_stop(
                "rejected-frames",
                periods + 2,
                periods + 2,
                Clock::Console { delay: periods },
            )),
            Self::StopPublishing => Some(safe_stop(
                "feedback-timeout",
                FEEDBACK_TIMEOUT - 1,
                FEEDBACK_TIMEOUT - 1,
                Clock::Recording { slack: false },
            )),
            Self::StickForce { count: None } => Some(safe_stop(
                "stuck-sensor",
                STUCK,
                STUCK,
                Clock::Recording { slack: true },
            )),
            Self::JumpEncoder { .. } => Some(fault(0, 0)),
            Self::FreezeDrive { .. } => Some(fault(0, 2)),
            _ => None,
        }
    }

    /// Frames from the fault's start to the first frame another fault may
    /// use ([module docs](self)).
    fn footprint(self) -> u64 {
        if let Some(r) = self.reaction() {
            return r.max + MARGIN;
        }
        match self {
            Self::Delay { periods, count } => count + periods,
            Self::Reorder { count } => count + 1,
            Self::Drop { count }
            | Self::Duplicate { count }
            | Self::Corrupt { count, .. }
            | Self::StickForce { count: Some(count) } => count,
            Self::StickForce { count: None }
            | Self::FreezeDrive { .. }
            | Self::JumpEncoder { .. }
            | Self::StopPublishing => unreachable!("stopping faults have a reaction"),
        }
    }

    /// The rejections it earns (`rejected_…` counter, count).
    fn rejections(self) -> Option<(&'static str, u64)> {
        match self {
            Self::Duplicate { count } => Some(("sequence", count)),
            Self::Reorder { count } => Some(("sequence", count / 2)),
            Self::Corrupt { corruption, count } => Some((corruption.counter(), count)),
            _ => None,
        }
    }

    fn draw(rng: &mut Rng) -> Self {
        // Benign kinds twice (0–11), stopping kinds once (12–17).
        match rng.range(0, 17) / 2 {
            0 => Self::Drop {
                count: rng.range(1, 10),
            },
            1 => Self::Delay {
                periods: rng.range(1, 5),
                count: rng.range(1, 20),
            },
            2 => Self::Duplicate {
                count: rng.range(1, 8),
            },
            3 => Self::Reorder {
                count: 2 * rng.range(1, 5),
            },
            4 => Self::Corrupt {
                corruption: rng.pick(&[
                    Corruption::Nan,
                    Corruption::Stroke,
                    Corruption::Version,
                    Corruption::Repeat,
                    Corruption::Old,
                ]),
                count: rng.range(1, 2),
            },
            5 => Self::StickForce {
                count: Some(rng.range(5, 15)),
            },
            _ => match rng.range(0, 5) {
                0 => Self::Corrupt {
                    corruption: rng.pick(&[
                        Corruption::Nan,
                        Corruption::Stroke,
                        Corruption::Version,
                    ]),
                    count: rng.range(3, 6),
                },
                // Not 3 frames or fewer: the window's last frame goes out
                // with the backlog's burst ([module docs](self)).
                1 => Self::Delay {
                    periods: rng.range(45, 55),
                    count: rng.range(4, 10),
                },
                2 => Self::StopPublishing,
                3 => Self::StickForce { count: None },
                4 => Self::JumpEncoder {
                    limb: rng.range(1, 4),
                    jump_m: rng.pick(&[-1.0, 1.0]) * rng.range(5, 50) as f64 * 1e-4,
                    count: rng.range(2, 10),
                },
                _ => Self::FreezeDrive {
                    limb: rng.range(1, 4),
                },
            },
        }
    }

    /// The `[[fault]]` table at `start`.
    fn toml(self, start: u64) -> String {
        let kind = match self {
            Self::Drop { .. } => "drop",
            Self::Delay { .. } => "delay",
            Self::Duplicate { .. } => "duplicate",
            Self::Reorder { .. } => "reorder",
            Self::Corrupt { .. } => "corrupt",
            Self::StickForce { .. } => "stick-force",
            Self::FreezeDrive { .. } => "freeze-drive",
            Self::JumpEncoder { .. } => "jump-encoder",
            Self::StopPublishing => "stop-publishing",
        };
        let mut s = format!("[[fault]]\nkind = \"{kind}\"\nstart = {start}\n");
        match self {
            Self::Drop { count }
            | Self::Duplicate { count }
            | Self::Reorder { count }
            | Self::StickForce { count: Some(count) } => writeln!(s, "count = {count}"),
            Self::Delay { periods, count } => writeln!(s, "count = {count}\nperiods = {periods}"),
            Self::Corrupt { corruption, count } => {
                writeln!(s, "count = {count}\ncorruption = \"{}\"", corruption.name())
            }
            Self::FreezeDrive { limb } => writeln!(s, "limb = {limb}"),
            Self::JumpEncoder {
                limb,
                jump_m,
                count,
            } => writeln!(s, "count = {count}\nlimb = {limb}\njump_m = {jump_m:?}"),
            Self::StickForce { count: None } | Self::StopPublishing => Ok(()),
        }
        .unwrap();
        s
    }
}

/// A fault at `start` frames after the release.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Planned {
    start: u64,
    fault: Fault,
}

#[derive(Debug, Clone, PartialEq)]
struct Plan {
    seed: u64,
    faults: Vec<Planned>,
}

impl Plan {
    fn new(seed: u64) -> Self {
        let mut rng = Rng(seed);
        let n = rng.range(1, 4);
        let mut at = rng.range(20, 50);
        let faults = (0..n)
            .map(|_| {
                let fault = Fault::draw(&mut rng);
                let p = Planned { start: at, fault };
                at += fault.footprint() + rng.range(5, 25);
                p
            })
            .collect();
        Self { seed, faults }
    }

    fn toml(&self) -> String {
        self.faults.iter().map(|p| p.fault.toml(p.start)).collect()
    }

    /// The faults before the stopping one (benign), and the stopping one
    /// with its reaction.
    fn prediction(&self) -> Prediction {
        let stop = self
            .faults
            .iter()
            .enumerate()
            .find_map(|(i, p)| p.fault.reaction().map(|r| (i, r)));
        let applied = stop.map_or(self.faults.len(), |(i, _)| i);
        Prediction {
            applied: self.faults[..applied].to_vec(),
            stop: stop.map(|(i, r)| (self.faults[i], r)),
        }
    }

    fn describe(&self) -> String {
        let faults: Vec<String> = self
            .faults
            .iter()
            .map(|p| format!("{}@{}", p.fault.label(), p.start))
            .collect();
        format!("seed={} faults=[{}]", self.seed, faults.join(" "))
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Prediction {
    /// Benign faults, each before the stop.
    applied: Vec<Planned>,
    /// The stopping fault (`None`: the run completes).
    stop: Option<(Planned, Reaction)>,
}

/// A finished run: the daemon's exit code, recording and console, and
/// the emulator's console.
struct Observed {
    code: i32,
    rec: Recording,
    meta: BTreeMap<String, String>,
    out: String,
    emu: String,
}

/// The number after `key` in `line`.
fn number_after(line: &str, key: &str) -> Option<u64> {
    let s = line.split(key).nth(1)?;
    let digits: String = s.chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

/// Runs the daemon (2 s at 200 Hz) against drives with `plan`.
fn run(plan: &Plan) -> Observed {
    let (dir, cfg) = dir_with_config(&format!(
        "[run]\nrate_hz = {RATE}\nduration_s = {}\n[realtime]\nfifo_priority = {FIFO}\n\
         [drives]\nsource = \"external\"\n[watchdog]\nfeedback_timeout_periods = \
         {FEEDBACK_TIMEOUT}\nmax_frame_age_periods = {MAX_AGE}\nmax_consecutive_rejected = 3\n\
         stuck_force_periods = {STUCK}\n",
        STEPS as f64 * TS
    ));
    let names = unique(&format!("chaos{}", plan.seed));
    let out = dir.path().join("run.mcap");
    let emu = emulator_with_faults(&names, dir.path(), RATE, FIFO, &plan.toml());
    let mut d = daemon(&cfg, &names, &out, &[]);
    let code = d.exit_code();
    let rec = Recording::read(&out)
        .unwrap_or_else(|e| panic!("the recording does not read back: {e}\n{}", d.output()));
    let meta = daemon_metadata(&rec);
    Observed {
        code,
        rec,
        meta,
        out: d.output(),
        emu: emu.output(),
    }
}

/// What a run showed, for the summary.
#[derive(Debug, Clone, PartialEq)]
struct Outcome {
    reason: String,
    reaction: Option<Reacted>,
}

/// Periods from the stopping fault's first frame to the stop, with the
/// documented range (its `max` with the frames skipped under load).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Reacted {
    periods: i64,
    min: u64,
    max: u64,
}

/// Checks every invariant of `obs` against `expect`; the violations, each
/// a sentence, if any.
fn check(expect: &Prediction, obs: &Observed) -> Result<Outcome, Vec<String>> {
    let mut bad = Vec::new();
    let rec = &obs.rec;
    let meta = |k: &str| obs.meta.get(k).map_or("?", String::as_str);
    let count = |k: &str| obs.meta.get(k).and_then(|v| v.parse::<u64>().ok());
    // 4. No allocation in the loop.
    if count("loop_allocations") != Some(0) {
        bad.push(format!("loop_allocations = {}", meta("loop_allocations")));
    }
    // 3. The recording: every cycle, nothing dropped.
    if rec.joints.is_empty() || rec.task.is_empty() || rec.forces.is_empty() {
        bad.push(format!(
            "recording empty: {} /joints, {} /task, {} /forces",
            rec.joints.len(),
            rec.task.len(),
            rec.forces.len()
        ));
    }
    let n = rec.loop_stats.len();
    if rec.forces.len() != n || rec.controller.len() != n {
        bad.push(format!(
            "per-cycle topics differ: {} /loop, {} /forces, {} /controller",
            n,
            rec.forces.len(),
            rec.controller.len()
        ));
    }
    if rec
        .loop_stats
        .windows(2)
        .any(|w| w[1].cycle != w[0].cycle + 1)
        || rec.loop_stats.last().map(|l| l.cycle) != count("cycles")
    {
        bad.push(format!(
            "cycles missing from /loop ({n} samples, metadata cycles = {})",
            meta("cycles")
        ));
    }
    if count("dropped_records") != Some(0) {
        bad.push(format!("dropped_records = {}", meta("dropped_records")));
    }
    // 1. Every command finite; NaN ("none") only in a Running cycle
    // without feedback.
    for (f, c) in rec.forces.iter().zip(&rec.controller) {
        let cmd = [f.f1, f.f2, f.f3, f.f4];
        let meas = [f.f1_meas, f.f2_meas, f.f3_meas, f.f4_meas];
        let none = cmd.iter().all(|v| v.is_nan())
            && meas.iter().all(|v| v.is_nan())
            && c.state == "running";
        if !cmd.iter().all(|v| v.is_finite()) && !none {
            bad.push(format!(
                "non-finite command {cmd:?} at t = {} ({}, measured {meas:?})",
                f.t, c.state
            ));
            break;
        }
    }
    if count("drive_commands_rejected") != Some(0) {
        bad.push(format!(
            "the drives rejected {} commands",
            meta("drive_commands_rejected")
        ));
    }
    // 2. Outcome and reaction.
    let (code, state, reason) = expect.stop.map_or((0, "safe-stop", "completed"), |(_, r)| {
        (r.code, r.state, r.reason)
    });
    if obs.code != code || meta("state") != state || meta("reason") != reason {
        bad.push(format!(
            "ended exit {} {} ({}), expected exit {code} {state} ({reason})",
            obs.code,
            meta("state"),
            meta("reason")
        ));
    }
    let lines: Vec<&str> = obs.out.lines().collect();
    let start = lines
        .iter()
        .find(|l| l.contains("state: running"))
        .and_then(|l| number_after(l, "feedback sequence "));
    let release = obs
        .emu
        .lines()
        .find(|l| l.contains("event=release"))
        .and_then(|l| number_after(l, "seq="));
    let (Some(start), Some(release)) = (start, release) else {
        bad.push("no `state: running` or no `event=release`".into());
        return Err(bad);
    };
    // Each fault before the stop reached the drives at its frame.
    let mut events = obs.emu.lines().filter(|l| l.contains("event=fault"));
    let first_frame = |p: &Planned| release + 1 + p.start;
    let stop_fault = expect.stop.map(|(p, _)| p);
    for p in expect.applied.iter().chain(&stop_fault) {
        let seq = events.next().and_then(|l| number_after(l, "seq="));
        if seq != Some(first_frame(p)) {
            bad.push(format!(
                "{} at {}: its first frame {seq:?}, expected {}",
                p.fault.label(),
                p.start,
                first_frame(p)
            ));
        }
    }
    // Their rejections: exact in a completed run; in a stopped one, the
    // stopping fault and the frames until the brake may add some.
    let mut rejected: BTreeMap<&str, u64> = ["version", "not-finite", "out-of-stroke", "sequence"]
        .into_iter()
        .map(|k| (k, 0))
        .collect();
    let mut dropped = 0;
    for p in &expect.applied {
        if let Some((k, c)) = p.fault.rejections() {
            *rejected.get_mut(k).unwrap() += c;
        }
        if let Fault::Drop { count } = p.fault {
            dropped += count;
        }
    }
    for (k, want) in rejected {
        let got = count(&format!("rejected_{k}")).unwrap_or(u64::MAX);
        if got != want && (expect.stop.is_none() || got < want) {
            bad.push(format!("rejected_{k} = {got}, expected {want}"));
        }
    }
    if count("skipped_frames").is_none_or(|s| s < dropped) {
        bad.push(format!(
            "skipped_frames = {}, but {dropped} frames were dropped",
            meta("skipped_frames")
        ));
    }
    let mut reaction = None;
    if let Some((p, r)) = expect.stop
        && meta("reason") == r.reason
    {
        match stop_period(rec, &lines, first_frame(&p) - start, r.clock) {
            Ok((periods, slack)) => {
                let max = r.max + slack;
                if !(r.min as i64..=max as i64).contains(&periods) {
                    bad.push(format!(
                        "{} reacted after {periods} periods, documented {}–{} (+{slack} frames \
                         skipped)",
                        p.fault.label(),
                        r.min,
                        r.max
                    ));
                }
                reaction = Some(Reacted {
                    periods,
                    min: r.min,
                    max,
                });
            }
            Err(e) => bad.push(e),
        }
    }
    if bad.is_empty() {
        Ok(Outcome {
            reason: reason.into(),
            reaction,
        })
    } else {
        Err(bad)
    }
}

/// The period of the stop after the fault's first frame (`first`
/// periods after the run's first frame), and the frames in between the
/// daemon did not use (`clock`'s slack).
fn stop_period(
    rec: &Recording,
    lines: &[&str],
    first: u64,
    clock: Clock,
) -> Result<(i64, u64), String> {
    match clock {
        Clock::Recording { slack } => {
            let stopped = |s: &str| s.starts_with("safe-stop") || s.starts_with("fault");
            let stop = rec
                .controller
                .iter()
                .find(|c| stopped(&c.state))
                .ok_or("no stop in /controller")?;
            // The run's first step is at the lead-in's start (t < 0 for the
            // paper trajectory, `pm_sim::lead_in`).
            let t0 = rec
                .controller
                .iter()
                .find(|c| c.state.starts_with("running"))
                .map_or(0.0, |c| c.t);
            let t_fault = t0 + first as f64 * TS;
            let periods = ((stop.t - t_fault) / TS).round() as i64;
            let used = rec
                .joints
                .iter()
                .filter(|j| j.t > t_fault - TS / 4.0 && j.t < stop.t - TS / 4.0)
                .count() as i64;
            let skipped = if slack { (periods - used).max(0) } else { 0 };
            Ok((periods, skipped as u64))
        }
        Clock::Console { delay } => {
            let at = lines
                .iter()
                .position(|l| l.starts_with("state: safe-stop") || l.starts_with("state: fault"))
                .ok_or("no stop on the console")?;
            // The stop record's rejected frame, printed right after it.
            let seq = lines
                .get(at + 1)
                .filter(|l| l.starts_with("rejected feedback frame "))
                .and_then(|l| number_after(l, "rejected feedback frame "))
                .ok_or_else(|| format!("no rejected frame after {:?}", lines[at]))?;
            let start = lines
                .iter()
                .find(|l| l.contains("state: running"))
                .and_then(|l| number_after(l, "feedback sequence "))
                .ok_or("no `state: running`")?;
            Ok((seq as i64 - (start + first) as i64 + delay as i64, 0))
        }
    }
}

/// Runs and checks `plan`; a panic (a process that did not start, say)
/// is a violation too.
fn run_and_check(plan: &Plan) -> (Result<Outcome, Vec<String>>, f64) {
    let t0 = std::time::Instant::now();
    let result =
        std::panic::catch_unwind(|| check(&plan.prediction(), &run(plan))).unwrap_or_else(|e| {
            let why = e
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_default();
            Err(vec![format!("panicked: {why}")])
        });
    (result, t0.elapsed().as_secs_f64())
}

/// The per-plan line.
fn line(plan: &Plan, result: &Result<Outcome, Vec<String>>, secs: f64) -> String {
    let expect = plan
        .prediction()
        .stop
        .map_or("completed", |(_, r)| r.reason);
    match result {
        Ok(o) => format!(
            "chaos: {} expected={expect} got={} reaction={} ok ({secs:.1} s)",
            plan.describe(),
            o.reason,
            o.reaction.map_or("-".into(), |r| format!(
                "{} in {}–{}",
                r.periods, r.min, r.max
            ))
        ),
        Err(v) => format!(
            "chaos: {} expected={expect} FAIL: {} ({secs:.1} s)",
            plan.describe(),
            v.join("; ")
        ),
    }
}

#[test]
fn plans_are_deterministic_and_never_overlap() {
    let mut kinds = BTreeMap::new();
    for seed in 0..10_000 {
        let plan = Plan::new(seed);
        assert_eq!(plan, Plan::new(seed), "seed {seed}");
        assert!((1..=4).contains(&plan.faults.len()));
        for w in plan.faults.windows(2) {
            assert!(
                w[1].start >= w[0].start + w[0].fault.footprint() + 5,
                "{plan:?}"
            );
        }
        // Every fault before the stop, and the stop's bound, within the run.
        let p = plan.prediction();
        if let Some((s, r)) = p.stop {
            assert!(s.start + r.max + MARGIN < STEPS - 10, "{plan:?}");
        }
        for a in &p.applied {
            assert!(a.start + a.fault.footprint() < STEPS - 10, "{plan:?}");
        }
        for f in &plan.faults {
            *kinds.entry(f.fault.label()).or_insert(0) += 1;
        }
    }
    assert_eq!(kinds.len(), 12, "{kinds:?}");
}

#[test]
fn fixed_plans_hold_every_invariant() {
    let mut faults = 0;
    let mut reasons = BTreeMap::new();
    for seed in SUITE_SEEDS {
        let plan = Plan::new(seed);
        let (result, secs) = run_and_check(&plan);
        println!("{}", line(&plan, &result, secs));
        let outcome = result.unwrap_or_else(|v| panic!("{}:\n{}", plan.toml(), v.join("\n")));
        faults += plan.faults.len();
        *reasons.entry(outcome.reason).or_insert(0) += 1;
    }
    println!(
        "chaos: {} plans, {faults} faults checked, outcomes {reasons:?}",
        SUITE_SEEDS.len()
    );
    assert_eq!(faults, 15);
    assert_eq!(reasons.len(), 5, "{reasons:?}");
}

#[test]
fn the_checker_catches_a_wrong_prediction_and_a_bad_recording() {
    // Seed 25: a stuck force sensor after a drop.
    let plan = Plan::new(25);
    assert_eq!(plan.prediction().stop.unwrap().1.reason, "stuck-sensor");
    let expect = plan.prediction();
    let mut obs = run(&plan);
    check(&expect, &obs).unwrap();
    // The run completing, or the stuck sensor's bound one period tighter.
    let mut wrong = expect.clone();
    wrong.stop = None;
    assert!(check(&wrong, &obs).is_err());
    let mut tight = expect.clone();
    if let Some((_, r)) = &mut tight.stop {
        r.min = 0;
        r.max = STUCK / 2;
    }
    let why = check(&tight, &obs).unwrap_err().join("; ");
    assert!(why.contains("reacted after"), "{why}");
    // A NaN command in a stopped cycle, an allocation in the loop.
    let last = obs.rec.forces.len() - 1;
    obs.rec.forces[last].f2 = f64::NAN;
    obs.meta.insert("loop_allocations".into(), "1".into());
    let why = check(&expect, &obs).unwrap_err().join("; ");
    assert!(why.contains("non-finite command"), "{why}");
    assert!(why.contains("loop_allocations = 1"), "{why}");
}

/// The first seed of the fresh sample: the commit's hash (`git rev-parse
/// HEAD`) mixed by splitmix64, or the clock's nanoseconds without git, into
/// `2^20..2^40` (beyond the seeds `scripts/chaos.sh` runs by default); and
/// where it came from.
fn sample_first_seed() -> (u64, String) {
    let head = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned());
    let (source, what) = match head {
        Some(commit) => (
            u64::from_str_radix(commit.get(..16).unwrap_or("0"), 16).unwrap_or(0),
            format!("commit {commit}"),
        ),
        None => {
            let ns = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64);
            (ns, "the clock (no git here)".into())
        }
    };
    (
        (1 << 20) + Rng(source).next() % ((1 << 40) - (1 << 20)),
        what,
    )
}

/// A fresh sample of [`SAMPLE_PLANS`] plans each run (module docs).
#[test]
fn a_fresh_sample_of_plans_holds_every_invariant() {
    let (first, source) = sample_first_seed();
    // Straight to stderr, past libtest's capture: the seeds are always seen.
    let _ = writeln!(
        std::io::stderr(),
        "chaos sample: seeds {first}..={} from {source}; replay with CHAOS_SEED={first} \
         CHAOS_PLANS={SAMPLE_PLANS} cargo test -p pm-daemon --test chaos -- --ignored --nocapture \
         many_plans_hold_every_invariant",
        first + SAMPLE_PLANS - 1
    );
    run_plans(first, SAMPLE_PLANS);
}

/// `CHAOS_PLANS` plans (default 200) from seed `CHAOS_SEED` (default 1)
/// on ([`run_plans`]). `bash scripts/chaos.sh` runs it.
#[test]
#[ignore = "long: scripts/chaos.sh"]
fn many_plans_hold_every_invariant() {
    let env = |k: &str, default: u64| {
        std::env::var(k)
            .ok()
            .map_or(default, |v| v.parse().unwrap_or_else(|_| panic!("{k}={v}")))
    };
    run_plans(env("CHAOS_SEED", 1), env("CHAOS_PLANS", 200));
}

/// Runs `plans` plans from seed `first` on: one line each, then the
/// summary (faults by kind, outcomes, reactions, failed seeds with their
/// plans); fails if any plan violated an invariant.
fn run_plans(first: u64, plans: u64) {
    let mut kinds: BTreeMap<&str, (u64, u64)> = BTreeMap::new();
    let mut reasons: BTreeMap<String, u64> = BTreeMap::new();
    // Runs, periods lowest and highest, documented lowest and highest.
    let mut reactions: BTreeMap<&str, (u64, i64, i64, u64, u64)> = BTreeMap::new();
    let mut failures = Vec::new();
    let mut secs_total = 0.0;
    for seed in first..first + plans {
        let plan = Plan::new(seed);
        let (result, secs) = run_and_check(&plan);
        secs_total += secs;
        println!("{}", line(&plan, &result, secs));
        let p = plan.prediction();
        for f in &plan.faults {
            kinds.entry(f.fault.label()).or_default().0 += 1;
        }
        for f in p.applied.iter().chain(p.stop.as_ref().map(|(s, _)| s)) {
            kinds.entry(f.fault.label()).or_default().1 += 1;
        }
        match result {
            Ok(o) => {
                *reasons.entry(o.reason).or_default() += 1;
                if let (Some((s, _)), Some(c)) = (p.stop, o.reaction) {
                    let r = reactions.entry(s.fault.label()).or_insert((
                        0,
                        i64::MAX,
                        i64::MIN,
                        u64::MAX,
                        0,
                    ));
                    *r = (
                        r.0 + 1,
                        r.1.min(c.periods),
                        r.2.max(c.periods),
                        r.3.min(c.min),
                        r.4.max(c.max),
                    );
                }
            }
            Err(v) => failures.push((seed, plan.toml(), v)),
        }
    }
    println!("chaos summary: {plans} plans from seed {first}, {secs_total:.0} s");
    println!("chaos summary: faults by kind (generated / applied: before the stop, or the stop):");
    for (k, (g, a)) in &kinds {
        println!("chaos summary:   {k:<18} {g:>4} / {a:>4}");
    }
    println!("chaos summary: outcomes: {reasons:?}");
    println!(
        "chaos summary: reaction by stopping fault (runs, periods observed, documented; each \
         run within its own bound)"
    );
    for (k, (n, lo, hi, min, max)) in &reactions {
        println!("chaos summary:   {k:<18} {n:>4}  {lo}–{hi}  {min}–{max}");
    }
    println!("chaos summary: {} failures", failures.len());
    for (seed, toml, v) in &failures {
        println!(
            "chaos summary: FAIL seed {seed} (CHAOS_SEED={seed} CHAOS_PLANS=1): {}",
            v.join("; ")
        );
        for l in toml.lines() {
            println!("chaos summary:     {l}");
        }
    }
    assert!(failures.is_empty(), "{} plans failed", failures.len());
}
