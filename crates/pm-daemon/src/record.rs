//! The recording thread: the loop hands it [`Record`]s through a bounded
//! queue (`std::sync::mpsc::sync_channel`, whose buffer is allocated when
//! it is made; the loop only ever `try_send`s, and counts what does not fit
//! as dropped), and this thread turns them into pm-sim's MCAP messages, so a
//! daemon recording reads like a simulator recording.
//!
//! Per recorded cycle: `/task` (the controller's estimate of X against
//! X_d), `/tcp` (the tool tip of that estimate against the reference's,
//! for the scenario's tool), `/joints` (measured lengths and rates against `IK(X_d)`), `/forces`
//! (commanded Γ, desired τ_d, the drives' reported forces), `/controller`
//! (state machine state, BP-network gains, the compensations' terms), `/loop` (period, jitter,
//! compute, latency, overruns) and `/tf`; every 20 ms of trajectory time
//! (pm-sim's `SCENE_PERIOD_NS`), `/scene` (the mechanism of the
//! controller's parameters at that estimate); and, in the cycle they happen,
//! `/reference_rejections` (a refused reference sample) and `/parameters`
//! (a parameter update applied or refused). A cycle without feedback (a
//! watchdog wake-up) records `/forces`, `/controller` and `/loop` only;
//! `/joints` is written exactly for the cycles that had feedback.
//! At the end, metadata records `metrics` (pm-sim's [`Metrics`] JSON, as
//! the simulator writes it) and `daemon` (the run's loop statistics).
//!
//! The thread also prints every state transition and every refusal, so the
//! loop never does I/O itself; it prints through a [`Console`] (a thread and
//! a queue of [`CONSOLE_LINES`] lines of its own), so a stdout that nobody
//! reads holds up neither this thread nor, through the record queue, the
//! loop: lines that do not fit are left out and counted
//! (`console_lines_dropped` in the `daemon` metadata).
//!
//! The MCAP file is written in chunks at least once per second
//! of log time (pm-sim's recorder), so a killed daemon leaves a file that
//! reads up to its last complete chunk.

use crate::frames::{
    DriveCommand, DriveFeedback, FrameError, ParameterUpdate, Rejection, RejectionReason,
};
use crate::state::{State, StopReason, state_label};
use pm_core::control::hybrid::Status;
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::pose::pose;
use pm_core::trajectory::Reference;
use pm_core::{JointVector, Real};
use pm_sim::console::Console;
use pm_sim::metrics::{Metrics, MetricsAccumulator};
use pm_sim::recording::{
    ControllerSample, Encoding, EstimatesSample, FileSummary, ForceSample, FrameTransform,
    JointSample, LoopSample, ParameterSample, Recorder, RecorderOptions, RecordingError,
    ReferenceRejectionSample, SceneUpdate, TaskSample, TcpSample, Time, Topic,
};
use pm_sim::scenario::{Sample, Scenario};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

/// Console lines queued for a slow console before more are left out.
pub const CONSOLE_LINES: usize = 1024;

/// The loop's timing of one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleTiming {
    /// Since the previous wake-up (ns).
    pub period_ns: u64,
    /// Period minus nominal (ns).
    pub jitter_ns: i64,
    /// Wake-up to command sent (ns).
    pub compute_ns: u64,
    /// Feedback timestamp to command sent (ns).
    pub latency_ns: u64,
    /// Overruns so far.
    pub overruns: u64,
}

/// One loop cycle, as the loop saw it. `Copy` and fixed-size: sending it
/// allocates nothing.
#[derive(Debug, Clone, Copy)]
pub struct Record {
    /// Loop cycle number.
    pub cycle: u64,
    /// Trajectory time (s): `(sequence − start) · T_s` from the feedback
    /// sequence, continued by the watchdog's count when feedback is missing.
    pub t: Real,
    /// State after this cycle.
    pub state: State,
    /// Why stopped, once stopped.
    pub reason: Option<StopReason>,
    /// The feedback frame used (`None`: no frame, a watchdog wake-up).
    pub feedback: Option<DriveFeedback>,
    /// A frame rejected this cycle, with its error.
    pub rejected: Option<(u64, FrameError)>,
    /// The reference of this cycle.
    pub reference: Reference,
    /// The command sent (`None`: none sent).
    pub command: Option<DriveCommand>,
    /// The controller's status if it stepped.
    pub status: Option<Status>,
    /// The controller's fault, if it returned one.
    pub fault: Option<pm_core::control::hybrid::Fault>,
    /// Timing.
    pub timing: CycleTiming,
    /// A part program's feed in this cycle's step.
    pub path: Option<pm_sim::path::feed::FeedSample>,
}

/// One thing a steering client caused (issue 13). The loop queues each as
/// it happens ([`RecordSender::try_send_event`]), however many a cycle
/// has; the writer prints it and records it (`/reference_rejections`,
/// `/parameters`) with the cycle and time of the cycle's record, which
/// follows it in the queue.
#[derive(Debug, Clone, Copy, PartialEq)]
#[expect(
    clippy::large_enum_variant,
    reason = "an event travels by value: boxing it would allocate in the loop"
)]
pub enum SteeringEvent {
    /// A reference sample refused.
    ReferenceRefused(Rejection),
    /// A parameter update applied (`refused: None`) or refused.
    Parameters {
        /// The update's sequence.
        sequence: u64,
        /// Why it was refused.
        refused: Option<Rejection>,
        /// Every tunable value in effect after it.
        in_effect: ParameterUpdate,
    },
    /// A request accepted (`refused: None`) or refused.
    Request {
        /// The request's sequence.
        sequence: u64,
        /// [`crate::frames::Request::kind`].
        kind: u32,
        /// Why it was refused.
        refused: Option<Rejection>,
    },
}

/// What the loop sends.
#[derive(Debug)]
#[expect(
    clippy::large_enum_variant,
    reason = "a record travels by value: boxing it would allocate in the loop"
)]
pub enum Message {
    /// A cycle.
    Cycle(Record),
    /// A steering event of the cycle whose record comes next.
    Steering(SteeringEvent),
    /// The end: run-level metadata, then finish the file.
    Finish(BTreeMap<String, String>),
}

/// The loop's end of the queue.
#[derive(Debug)]
pub struct RecordSender {
    sender: SyncSender<Message>,
    dropped: u64,
}

impl RecordSender {
    /// Queues `record` without blocking; counts it as dropped if the queue
    /// is full or the writer has gone. (With the test-only feature
    /// `alloc-probe`, an armed `alloc_count::probe` allocates here,
    /// on the loop thread.)
    pub fn try_send(&mut self, record: &Record) {
        #[cfg(feature = "alloc-probe")]
        crate::alloc_count::probe::allocate();
        if self.sender.try_send(Message::Cycle(*record)).is_err() {
            self.dropped += 1;
        }
    }

    /// Queues a steering event without blocking (counted as dropped if it
    /// does not fit); the loop then sends this cycle's record whatever
    /// the recording's decimation.
    pub fn try_send_event(&mut self, event: SteeringEvent) {
        if self.sender.try_send(Message::Steering(event)).is_err() {
            self.dropped += 1;
        }
    }

    /// Records and steering events dropped so far.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Sends the run-level metadata and ends the queue (blocking: the loop
    /// is over).
    pub fn finish(self, metadata: BTreeMap<String, String>) {
        let _ = self.sender.send(Message::Finish(metadata));
    }
}

/// What the writer produced.
#[derive(Debug)]
pub struct WriterResult {
    /// The file's summary, or why writing failed.
    pub file: Result<FileSummary, RecordingError>,
    /// Tracking metrics of the Running cycles (pm-sim's definition).
    pub metrics: Metrics,
    /// Console lines left out because the console did not keep up.
    pub console_dropped: u64,
    /// A part program's contour deviation.
    pub path: Option<PathSummary>,
}

/// Where and what to record.
#[derive(Debug, Clone)]
pub struct WriterConfig {
    /// The MCAP file (`None`: metrics and state printing only).
    pub path: Option<PathBuf>,
    /// The scenario the run corresponds to (controller parameters,
    /// labels, sample time) for the metrics.
    pub scenario: Scenario,
    /// Records the queue holds.
    pub capacity: usize,
    /// The recording's message and schema encoding.
    pub encoding: Encoding,
    /// A part program's plan (`[reference] source = "path"`): `/path` per
    /// cycle and the contour deviation at the tip.
    pub program: Option<std::sync::Arc<crate::config::Program>>,
    /// The run's first trajectory time (s): `−t_L` with a lead-in, else 0;
    /// log times are counted from it (`pm_sim::recording::Time::since`),
    /// as in pm-sim's recordings.
    pub origin: Real,
}

/// A part program's run as the daemon saw it: the tip of the
/// controller's pose estimate (forward kinematics of the measured
/// lengths) against the planned tip path, over the Running cycles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathSummary {
    /// Cycles with a step.
    pub samples: u64,
    /// Contour deviation at the tip, RMS (m).
    pub contour_rms: Real,
    /// Contour deviation at the tip, max (m).
    pub contour_max: Real,
    /// Tip tracking error, RMS (m).
    pub tracking_rms: Real,
    /// Tip tracking error, max (m).
    pub tracking_max: Real,
    /// Cycles the reference stood in a feed hold.
    pub held: u64,
}

/// [`PathSummary`] as the cycles come.
struct PathAccumulator {
    program: std::sync::Arc<crate::config::Program>,
    table: pm_sim::path::run::ContourTable,
    sums: [Real; 2],
    summary: PathSummary,
}

impl PathAccumulator {
    fn new(program: std::sync::Arc<crate::config::Program>) -> Self {
        let table = pm_sim::path::run::ContourTable::new(&program.plan);
        Self {
            program,
            table,
            sums: [0.0; 2],
            summary: PathSummary::default(),
        }
    }

    fn push(&mut self, r: &Record) -> Option<pm_sim::path::run::PathPoint> {
        let (f, s) = (r.path.as_ref()?, r.status.as_ref()?);
        let p = self.table.point(&self.program.plan, r.t, f, &s.task);
        let m = &mut self.summary;
        m.samples += 1;
        m.held += u64::from(p.hold == pm_sim::path::feed::HOLD_HELD);
        self.sums[0] += p.contour * p.contour;
        self.sums[1] += p.tracking * p.tracking;
        m.contour_max = m.contour_max.max(p.contour);
        m.tracking_max = m.tracking_max.max(p.tracking);
        Some(p)
    }

    fn finish(mut self) -> PathSummary {
        let n = self.summary.samples.max(1) as Real;
        self.summary.contour_rms = (self.sums[0] / n).sqrt();
        self.summary.tracking_rms = (self.sums[1] / n).sqrt();
        self.summary
    }
}

/// Spawns the writer thread. The queue's buffer is allocated here, before
/// the loop starts.
///
/// # Errors
/// [`RecordingError::Io`] if the file cannot be created.
pub fn spawn(
    config: WriterConfig,
) -> Result<(RecordSender, JoinHandle<WriterResult>), RecordingError> {
    let options = RecorderOptions {
        encoding: config.encoding,
        ..RecorderOptions::default()
    };
    let recorder = config
        .path
        .as_ref()
        .map(|path| Recorder::create_with_options(path, &options))
        .transpose()?;
    let thread_error = |what: &str| {
        let path = PathBuf::from(format!("<{what} thread>"));
        move |source| RecordingError::Io { path, source }
    };
    let console = Console::spawn(CONSOLE_LINES).map_err(thread_error("console"))?;
    let (sender, receiver) = sync_channel::<Message>(config.capacity);
    let handle = std::thread::Builder::new()
        .name("pm-recorder".into())
        .spawn(move || write_all(&config, recorder, &receiver, console))
        .map_err(thread_error("recording"))?;
    Ok((RecordSender { sender, dropped: 0 }, handle))
}

fn describe(r: &Record) -> String {
    let mut s = format!("state: {} at cycle {} (t = {:.4} s", r.state, r.cycle, r.t);
    if let Some(f) = &r.feedback {
        s += &format!(", feedback sequence {}", f.sequence);
    }
    s += ")";
    if let Some(reason) = r.reason {
        s += &format!(" reason: {reason}");
    }
    if let Some(fault) = r.fault {
        s += &format!(" ({fault})");
    }
    s
}

/// Prints and records the steering events queued since the last record,
/// with `record`'s cycle and time; the first write error is kept.
fn flush_events(
    pending: &mut Vec<SteeringEvent>,
    record: &Record,
    console: &mut Console,
    recorder: &mut Option<Recorder>,
    error: &mut Option<RecordingError>,
    origin: Real,
) {
    for e in pending.drain(..) {
        print_event(console, record, &e);
        if let Some(r) = recorder.as_mut()
            && error.is_none()
            && let Err(e) = write_event(r, record, &e, origin)
        {
            *error = Some(e);
        }
    }
}

fn write_all(
    config: &WriterConfig,
    mut recorder: Option<Recorder>,
    receiver: &Receiver<Message>,
    mut console: Console,
) -> WriterResult {
    let mut previous_state = State::Init;
    let mut error: Option<RecordingError> = None;
    // Bounded memory however long the run (issue: the soak's growth).
    let mut metrics = MetricsAccumulator::new(&config.scenario);
    let mut completed = false;
    let mut rejected_printed = 0;
    let mut metadata = BTreeMap::new();
    let mut pending: Vec<SteeringEvent> = Vec::new();
    let mut last: Option<Record> = None;
    let mut path = config.program.clone().map(PathAccumulator::new);
    for message in receiver {
        let record = match message {
            Message::Cycle(r) => r,
            Message::Steering(e) => {
                pending.push(e);
                continue;
            }
            Message::Finish(m) => {
                metadata = m;
                break;
            }
        };
        if record.state != previous_state {
            pm_sim::say_to!(console, "{}", describe(&record));
            previous_state = record.state;
        }
        if let Some((sequence, e)) = record.rejected
            && rejected_printed < 20
        {
            pm_sim::say_to!(console, "rejected feedback frame {sequence}: {e}");
            rejected_printed += 1;
        }
        flush_events(
            &mut pending,
            &record,
            &mut console,
            &mut recorder,
            &mut error,
            config.origin,
        );
        completed |= record.reason == Some(StopReason::Completed);
        if record.state != State::Init && record.state != State::Ready {
            if let (Some(f), Some(s)) = (&record.feedback, &record.status) {
                metrics.push(&sample(&config.scenario, &record, f, s));
            }
            let point = path.as_mut().and_then(|p| p.push(&record));
            if let Some(r) = recorder.as_mut()
                && error.is_none()
                && let Err(e) = write(r, &record, &config.scenario, config.origin).and_then(|()| {
                    point.map_or(Ok(()), |p| {
                        let ns = Time::since(record.t, config.origin).as_nanos();
                        r.write(ns, &pm_sim::recording::PathSample::from(&p))
                    })
                })
            {
                error = Some(e);
            }
        }
        last = Some(record);
    }
    // Events after the last record (the loop ended in between): with the
    // last record's cycle and time.
    if let Some(record) = &last {
        flush_events(
            &mut pending,
            record,
            &mut console,
            &mut recorder,
            &mut error,
            config.origin,
        );
    }
    let metrics = metrics.finish(completed);
    let path = path.map(PathAccumulator::finish);
    if let Some(p) = &path {
        for (key, value) in [
            ("path_contour_rms_m", p.contour_rms),
            ("path_contour_max_m", p.contour_max),
            ("path_tracking_rms_m", p.tracking_rms),
            ("path_tracking_max_m", p.tracking_max),
        ] {
            metadata.insert(key.to_owned(), value.to_string());
        }
        metadata.insert("path_samples".to_owned(), p.samples.to_string());
        metadata.insert("path_held_cycles".to_owned(), p.held.to_string());
    }
    let console_dropped = console.dropped();
    metadata.insert(
        "console_lines_dropped".to_owned(),
        console_dropped.to_string(),
    );
    let file = match recorder {
        None => Err(RecordingError::Io {
            path: PathBuf::from("<recording disabled>"),
            source: std::io::Error::other("recording disabled"),
        }),
        Some(mut r) => match error {
            Some(e) => Err(e),
            None => {
                // Metrics holds plain numbers and strings: this cannot fail.
                let json = serde_json::to_string(&metrics).unwrap_or_default();
                r.write_metadata("metrics", [("json".to_owned(), json)])
                    .and_then(|()| r.write_metadata("daemon", metadata))
                    .and_then(|()| r.finish())
            }
        },
    };
    // The file is complete; now wait for the console's last lines.
    drop(console);
    WriterResult {
        file,
        metrics,
        console_dropped,
        path,
    }
}

/// Prints one steering event of the cycle of `r`.
fn print_event(console: &mut Console, r: &Record, e: &SteeringEvent) {
    match *e {
        SteeringEvent::ReferenceRefused(e) => pm_sim::say_to!(
            console,
            "refused reference sample {}: {} (index {}, value {}, limit {})",
            e.sequence,
            reason_name(e.reason),
            e.index,
            e.value,
            e.limit
        ),
        SteeringEvent::Parameters {
            sequence,
            refused: None,
            ..
        } => pm_sim::say_to!(
            console,
            "parameter update {sequence} applied at cycle {}",
            r.cycle
        ),
        SteeringEvent::Parameters {
            sequence,
            refused: Some(e),
            ..
        } => pm_sim::say_to!(
            console,
            "refused parameter update {sequence}: {} (group {})",
            reason_name(e.reason),
            e.index
        ),
        SteeringEvent::Request {
            sequence,
            kind,
            refused: None,
        } => pm_sim::say_to!(console, "request {sequence} (kind {kind}) accepted"),
        SteeringEvent::Request {
            sequence,
            kind,
            refused: Some(e),
        } => pm_sim::say_to!(
            console,
            "refused request {sequence} (kind {kind}): {}",
            reason_name(e.reason)
        ),
    }
}

/// Records one steering event with the cycle and time of `r` (a request
/// is printed only).
fn write_event(
    rec: &mut Recorder,
    r: &Record,
    e: &SteeringEvent,
    origin: Real,
) -> Result<(), RecordingError> {
    let ns = Time::since(r.t, origin).as_nanos();
    match e {
        SteeringEvent::ReferenceRefused(e) => rec.write(
            ns,
            &ReferenceRejectionSample {
                t: r.t,
                cycle: r.cycle,
                sequence: e.sequence,
                reason: reason_name(e.reason).to_owned(),
                index: e.index,
                value: e.value,
                limit: e.limit,
            },
        ),
        SteeringEvent::Parameters {
            sequence,
            refused,
            in_effect,
        } => rec.write(ns, &parameter_sample(r, *sequence, *refused, in_effect)),
        SteeringEvent::Request { .. } => Ok(()),
    }
}

/// The `/parameters` message of a handled update, `p` the values in effect.
fn parameter_sample(
    r: &Record,
    sequence: u64,
    refused: Option<Rejection>,
    p: &ParameterUpdate,
) -> ParameterSample {
    let g = &p.pid_gains;
    let a = &p.amplification;
    let f = &p.friction;
    ParameterSample {
        t: r.t,
        cycle: r.cycle,
        sequence,
        outcome: refused
            .map_or("applied", |e| reason_name(e.reason))
            .to_owned(),
        groups: p.groups,
        index: refused.map_or(0, |e| e.index),
        force_kv: p.force_kv,
        force_ki: p.force_ki,
        pid_kp_1: g[0][0],
        pid_ki_1: g[0][1],
        pid_kd_1: g[0][2],
        pid_kp_2: g[1][0],
        pid_ki_2: g[1][1],
        pid_kd_2: g[1][2],
        pid_kp_3: g[2][0],
        pid_ki_3: g[2][1],
        pid_kd_3: g[2][2],
        learning_rate: p.learning_rate,
        amp_kp_z: a[0][0],
        amp_ki_z: a[0][1],
        amp_kd_z: a[0][2],
        amp_kp_alpha: a[1][0],
        amp_ki_alpha: a[1][1],
        amp_kd_alpha: a[1][2],
        amp_kp_beta: a[2][0],
        amp_ki_beta: a[2][1],
        amp_kd_beta: a[2][2],
        force_min_1: p.force_min[0],
        force_min_2: p.force_min[1],
        force_min_3: p.force_min[2],
        force_min_4: p.force_min[3],
        force_max_1: p.force_max[0],
        force_max_2: p.force_max[1],
        force_max_3: p.force_max[2],
        force_max_4: p.force_max[3],
        force_limit_1: p.force_limit[0],
        force_limit_2: p.force_limit[1],
        force_limit_3: p.force_limit[2],
        force_limit_4: p.force_limit[3],
        friction_enabled: p.friction_enabled,
        friction_viscous_1: f[0][0],
        friction_viscous_2: f[1][0],
        friction_viscous_3: f[2][0],
        friction_viscous_4: f[3][0],
        friction_coulomb_1: f[0][1],
        friction_coulomb_2: f[1][1],
        friction_coulomb_3: f[2][1],
        friction_coulomb_4: f[3][1],
        friction_offset_1: f[0][2],
        friction_offset_2: f[1][2],
        friction_offset_3: f[2][2],
        friction_offset_4: f[3][2],
        friction_smoothing: p.friction_smoothing,
        friction_measured_weight: p.friction_measured_weight,
        feed_override: p.feed_override,
    }
}

/// The name of a [`crate::frames::RejectionReason`] wire value.
fn reason_name(reason: u32) -> &'static str {
    RejectionReason::from_wire(reason).map_or("unknown", RejectionReason::name)
}

fn desired_lengths(scenario: &Scenario, reference: &Reference) -> JointVector {
    inverse_kinematics(&scenario.controller.params, &reference.position)
        .map_or(JointVector::repeat(Real::NAN), |l| l.lengths)
}

fn sample(scenario: &Scenario, r: &Record, f: &DriveFeedback, s: &Status) -> Sample {
    Sample {
        t: r.t,
        task: s.task,
        task_rate: s.task_rate,
        reference: r.reference,
        lengths: JointVector::from(f.length),
        rates: JointVector::from(f.rate),
        lengths_d: desired_lengths(scenario, &r.reference),
        command: r.command.map_or(JointVector::repeat(Real::NAN), |c| {
            JointVector::from(c.force)
        }),
        desired_forces: s.desired_forces,
        transmitted: JointVector::from(f.force),
        measured_force: f.force[3],
        status: *s,
    }
}

fn write(
    rec: &mut Recorder,
    r: &Record,
    scenario: &Scenario,
    origin: Real,
) -> Result<(), RecordingError> {
    let ns = Time::since(r.t, origin).as_nanos();
    let nan = JointVector::repeat(Real::NAN);
    if let Some(s) = &r.status {
        rec.write(
            ns,
            &TaskSample::new(r.t, &s.task, &r.reference.position, &s.task_rate),
        )?;
        rec.write(
            ns,
            &TcpSample::new(r.t, &scenario.tool, &s.task, &r.reference.position),
        )?;
    }
    if let Some(f) = &r.feedback {
        rec.write(
            ns,
            &JointSample::new(
                r.t,
                &JointVector::from(f.length),
                &desired_lengths(scenario, &r.reference),
                &JointVector::from(f.rate),
            ),
        )?;
    }
    let command = r.command.map_or(nan, |c| JointVector::from(c.force));
    let desired = r.status.map_or(nan, |s| s.desired_forces);
    let measured = r.feedback.map_or(nan, |f| JointVector::from(f.force));
    rec.write(ns, &ForceSample::new(r.t, &command, &desired, &measured))?;
    let gains = r.status.map(|s| s.network_gains);
    rec.write(
        ns,
        &ControllerSample::new(
            r.t,
            scenario.labels.controller,
            scenario.labels.mode,
            state_label(r.state, r.reason),
            gains.as_ref(),
        )
        .with_compensation(r.status.as_ref()),
    )?;
    if let Some(theta) = r.status.as_ref().and_then(|s| s.estimates.as_ref()) {
        rec.write(ns, &EstimatesSample::new(r.t, theta))?;
    }
    let t = &r.timing;
    rec.write(
        ns,
        &LoopSample {
            t: r.t,
            cycle: r.cycle,
            period_ns: t.period_ns,
            jitter_ns: t.jitter_ns,
            compute_ns: t.compute_ns,
            latency_ns: t.latency_ns,
            overruns: t.overruns,
        },
    )?;
    if let Some(s) = &r.status
        && let Ok(p) = pose(&s.task)
    {
        rec.write(
            ns,
            &FrameTransform::platform_in_base(Time::from_nanos(ns), &p),
        )?;
    }
    if let Some(s) = &r.status
        && rec.is_due(Topic::Scene, ns)
        && let Ok(scene) = SceneUpdate::mechanism(
            Time::from_nanos(ns),
            &scenario.controller.params,
            &scenario.tool,
            &s.task,
        )
    {
        rec.write(ns, &scene)?;
    }
    Ok(())
}
