//! The live view (issue 24): a monitor process (`pm-daemon monitor
//! --foxglove 127.0.0.1:8765`) that reads the daemon's `pm/<prefix>/cycle`
//! and `status` services over iceoryx2 and serves them to Foxglove through
//! the Foxglove SDK's WebSocket server, with the recording's topics,
//! schema names and JSON schemas ([`pm_sim::recording::Topic`]), so a
//! layout made for a recording works live.
//!
//! ## What is served
//! [`SERVED`]: `/task`, `/joints`, `/forces`, `/controller`, `/tcp`,
//! `/tf`, `/loop`, `/scene` (the mechanism, at most once per 20 ms of log
//! time, as the recorder writes it), and `/estimates` (advertised from the
//! first cycle frame carrying the adaptive law's θ̂). Each message is made
//! from a [`CycleFrame`] by the constructors the recorder uses
//! ([`cycle_messages`]), in the same cycles (none in Init and Ready;
//! `/joints` only with feedback; `/task`, `/tcp`, `/tf` only in Running
//! cycles with feedback, where the controller stepped), with the same log
//! time (the trajectory time `t` in ns, counted from the run's first
//! step when a lead-in starts it before `t = 0`) and the same values. Three come
//! from elsewhere: `/controller`'s `controller` and `mode` names are the
//! monitor's configuration's ([`MonitorConfig::labels`], the daemon's
//! `[controller]`), and two `/loop` fields are derived: `period_ns` is the
//! drives' nominal period (their latest feedback frame's) plus the frame's
//! jitter, and `overruns` is the latest status's count (published at about
//! 10 Hz). `/parameters` and `/reference_rejections` (steering events,
//! which the recorder writes from the loop's event queue) and `/contour`
//! (pm-sim's machine-tool tests) are not served.
//!
//! ## Rates
//! The monitor drains the cycle service every millisecond, so it reads
//! every frame of a 1 kHz loop (the service buffers [`CYCLE_BUFFER`]
//! frames); it sends one cycle in each [`MonitorConfig::send_rate_hz`]
//! period of trajectory time (default [`DEFAULT_SEND_RATE_HZ`]). The SDK
//! queues at most [`BACKLOG`] messages per client and drops the oldest
//! when a client is slow: nothing here waits on a client, and the daemon
//! never waits on this process (it is a monitor like any other).
//!
//! ## Lifecycle
//! The server starts first (a Foxglove client may connect before the
//! daemon runs); then the monitor opens the services, retrying with
//! back-off, and waits up to [`MonitorConfig::wait_s`] for the daemon to
//! publish. It ends when the daemon stops publishing the cycle service
//! (the daemon exited), when the status reported a stopped daemon and no
//! frame came for [`IDLE_AFTER_STOP`], or when `stop` is set (Ctrl-C).
//!
//! [`CYCLE_BUFFER`]: crate::services::CYCLE_BUFFER

use crate::frames::{CycleFrame, DaemonStatus};
use crate::services::{MonitorPorts, ServiceError, create_node, drain};
use crate::state::{State, StopReason, state_label};
use core::sync::atomic::{AtomicBool, Ordering};
use core::time::Duration;
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use pm_core::pose::pose;
use pm_core::regressor::StructuredVector;
use pm_core::tool::Tool;
use pm_core::{JointVector, Params, Real, TaskVector, Vec3};
use pm_sim::recording::{
    ControllerSample, EstimatesSample, ForceSample, FrameTransform, JointSample, LoopSample,
    MESSAGE_ENCODING, SCHEMA_ENCODING, SceneUpdate, TaskSample, TcpSample, Time, Topic,
};
use pm_sim::scenario::Labels;
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// The recording's topics the live view serves, in advertisement order
/// (`/estimates` only once the adaptive law's estimates appear).
pub const SERVED: [Topic; 9] = [
    Topic::Task,
    Topic::Joints,
    Topic::Forces,
    Topic::Controller,
    Topic::Tcp,
    Topic::Tf,
    Topic::Loop,
    Topic::Estimates,
    Topic::Scene,
];

/// Cycles sent per second of trajectory time by default (Hz).
pub const DEFAULT_SEND_RATE_HZ: f64 = 100.0;
/// Messages the WebSocket server queues per client before dropping the
/// oldest: a second of every served topic at the default rate.
pub const BACKLOG: usize = 1024;
/// How long a stopped daemon may stay silent before the monitor ends.
pub const IDLE_AFTER_STOP: Duration = Duration::from_secs(2);
/// Pause between two drains of the services.
const POLL: Duration = Duration::from_millis(1);

/// Why the live view could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LiveViewError {
    /// The WebSocket server did not start (address in use, not local).
    #[error("cannot serve ws://{address}: {detail}")]
    Server {
        /// `host:port`.
        address: String,
        /// The SDK's error.
        detail: String,
    },
    /// A channel could not be made.
    #[error("channel {topic}: {detail}")]
    Channel {
        /// The topic.
        topic: &'static str,
        /// The SDK's error.
        detail: String,
    },
    /// The iceoryx2 node or services.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// No daemon published within the wait.
    #[error("no daemon published pm/{prefix}/cycle within {wait_s} s")]
    NoDaemon {
        /// The prefix.
        prefix: String,
        /// [`MonitorConfig::wait_s`].
        wait_s: f64,
    },
}

/// What to serve, where.
#[derive(Debug, Clone)]
pub struct MonitorConfig {
    /// Service prefix of the daemon.
    pub prefix: String,
    /// iceoryx2 domain of the daemon (`None`: iceoryx2's default).
    pub domain: Option<String>,
    /// Address the WebSocket server binds (`127.0.0.1`: this machine only).
    pub host: String,
    /// Its port (0: any free port, reported to `on_listening`).
    pub port: u16,
    /// Cycles sent per second of trajectory time (Hz, > 0); at or above
    /// the loop's rate every cycle is sent.
    pub send_rate_hz: f64,
    /// The tool whose tip `/tcp` follows (the daemon's `[tool]`).
    pub tool: Tool,
    /// The controller's model (the daemon's `[controller] params` or the
    /// paper's): the geometry `/scene` draws.
    pub params: Params,
    /// The controller's and the hybrid mode's names `/controller` carries
    /// (the daemon's `[controller]`; of its labels only these two are
    /// used).
    pub labels: Labels,
    /// How long to wait for the daemon (s).
    pub wait_s: f64,
}

/// How a live view ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum MonitorEnd {
    /// The daemon stopped publishing (it exited), or stopped and fell silent.
    DaemonEnded,
    /// `stop` was set (SIGINT/SIGTERM).
    Signal,
}

/// What a live view did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MonitorOutcome {
    /// Why it ended.
    pub end: MonitorEnd,
    /// Cycle frames read.
    pub frames: u64,
    /// Cycles sent to the WebSocket server.
    pub sent: u64,
}

/// The recording's messages of one cycle frame ([`cycle_messages`]).
#[derive(Debug, Clone, PartialEq)]
pub struct CycleMessages {
    /// Log time (ns): the trajectory time, as the recorder's.
    pub log_time_ns: u64,
    /// `/task` (Running cycles with feedback).
    pub task: Option<TaskSample>,
    /// `/tcp` (as `/task`).
    pub tcp: Option<TcpSample>,
    /// `/tf` (as `/task`, and only for a valid pose).
    pub tf: Option<FrameTransform>,
    /// `/joints` (cycles with feedback).
    pub joints: Option<JointSample>,
    /// `/forces`.
    pub forces: ForceSample,
    /// `/controller`.
    pub controller: ControllerSample,
    /// `/estimates` (cycles whose θ̂ is not all NaN).
    pub estimates: Option<EstimatesSample>,
    /// `/scene` (as `/task`; sent at most once per `SCENE_PERIOD_NS` of
    /// log time, as the recorder writes it).
    pub scene: Option<SceneUpdate>,
    /// `/loop`.
    pub looped: LoopSample,
}

/// The messages the recorder writes for the cycle of `frame`
/// (`pm_daemon::record`), for the model `params`, the tool `tool` and
/// the controller's `labels`, with `nominal_period_ns` the drives' period
/// and `overruns` the daemon's count so far (the two values a cycle frame
/// lacks for `/loop`); `None` for a frame in Init or Ready, which the
/// recorder does not record (see the module docs).
#[must_use]
pub fn cycle_messages(
    frame: &CycleFrame,
    params: &Params,
    tool: &Tool,
    labels: &Labels,
    nominal_period_ns: u64,
    overruns: u64,
    origin: Real,
) -> Option<CycleMessages> {
    let state = State::from_wire(frame.state)?;
    if matches!(state, State::Init | State::Ready) {
        return None;
    }
    let t = frame.t;
    let ns = Time::since(t, origin).as_nanos();
    let has_feedback = frame.feedback_sequence != 0;
    let stepped = has_feedback && state == State::Running;
    let x = TaskVector::from(frame.task);
    let x_d = TaskVector::from(frame.reference_position);
    let theta = StructuredVector::from(frame.estimates);
    let g = &frame.gains;
    let gains = [0, 3, 6].map(|k| Vec3::new(g[k], g[k + 1], g[k + 2]));
    let period = i64::try_from(nominal_period_ns)
        .unwrap_or(i64::MAX)
        .saturating_add(frame.jitter_ns);
    Some(CycleMessages {
        log_time_ns: ns,
        task: stepped.then(|| TaskSample::new(t, &x, &x_d, &TaskVector::from(frame.task_rate))),
        tcp: stepped.then(|| TcpSample::new(t, tool, &x, &x_d)),
        tf: stepped
            .then(|| pose(&x).ok())
            .flatten()
            .map(|p| FrameTransform::platform_in_base(Time::from_nanos(ns), &p)),
        joints: has_feedback.then(|| {
            JointSample::new(
                t,
                &JointVector::from(frame.lengths),
                &JointVector::from(frame.reference_lengths),
                &JointVector::from(frame.rates),
            )
        }),
        forces: ForceSample::new(
            t,
            // No command: NaN, as the recorder writes it (the frame's zeros).
            &if frame.commanded == 1 {
                JointVector::from(frame.command_force)
            } else {
                JointVector::repeat(Real::NAN)
            },
            &JointVector::from(frame.desired_force),
            &JointVector::from(frame.measured_force),
        ),
        controller: ControllerSample::new(
            t,
            labels.controller,
            labels.mode,
            state_label(state, StopReason::from_wire(frame.reason)),
            Some(&gains),
        )
        .with_terms(
            &JointVector::from(frame.friction_feed_forward),
            &JointVector::from(frame.drive_lead),
            &TaskVector::from(frame.disturbance),
        ),
        estimates: (!theta.iter().all(|v| v.is_nan())).then(|| EstimatesSample::new(t, &theta)),
        scene: stepped
            .then(|| SceneUpdate::mechanism(Time::from_nanos(ns), params, tool, &x).ok())
            .flatten(),
        looped: LoopSample {
            t,
            cycle: frame.sequence,
            period_ns: u64::try_from(period).unwrap_or(0),
            jitter_ns: frame.jitter_ns,
            compute_ns: frame.compute_ns,
            latency_ns: frame.latency_ns,
            overruns,
        },
    })
}

/// A raw channel of the SDK for `topic`, with the recording's topic name,
/// schema name, schema encoding, JSON schema and message encoding.
///
/// # Errors
/// [`LiveViewError::Channel`] if the SDK refuses it.
pub fn channel(ctx: &Arc<Context>, topic: Topic) -> Result<Arc<RawChannel>, LiveViewError> {
    let error = |detail: String| LiveViewError::Channel {
        topic: topic.name(),
        detail,
    };
    let schema = serde_json::to_vec(&topic.json_schema()).map_err(|e| error(e.to_string()))?;
    ChannelBuilder::new(topic.name())
        .context(ctx)
        .message_encoding(MESSAGE_ENCODING)
        .schema(Schema::new(topic.schema_name(), SCHEMA_ENCODING, schema))
        .build_raw()
        .map_err(|e| error(e.to_string()))
}

/// The served channels; `/estimates` is made on its first message.
struct Channels {
    ctx: Arc<Context>,
    task: Arc<RawChannel>,
    joints: Arc<RawChannel>,
    forces: Arc<RawChannel>,
    controller: Arc<RawChannel>,
    tcp: Arc<RawChannel>,
    tf: Arc<RawChannel>,
    looped: Arc<RawChannel>,
    scene: Arc<RawChannel>,
    /// The `Topic::Scene.period_ns()` slot of the last `/scene` sent.
    scene_slot: Option<u64>,
    estimates: Option<Arc<RawChannel>>,
    buffer: Vec<u8>,
}

impl Channels {
    fn new(ctx: &Arc<Context>) -> Result<Self, LiveViewError> {
        Ok(Self {
            ctx: Arc::clone(ctx),
            task: channel(ctx, Topic::Task)?,
            joints: channel(ctx, Topic::Joints)?,
            forces: channel(ctx, Topic::Forces)?,
            controller: channel(ctx, Topic::Controller)?,
            tcp: channel(ctx, Topic::Tcp)?,
            tf: channel(ctx, Topic::Tf)?,
            looped: channel(ctx, Topic::Loop)?,
            scene: channel(ctx, Topic::Scene)?,
            scene_slot: None,
            estimates: None,
            buffer: Vec::with_capacity(1024),
        })
    }

    /// Serialises `message` as the recorder does (`serde_json`, a
    /// non-finite number as `null`) and logs it at `ns`.
    fn log<M: Serialize>(buffer: &mut Vec<u8>, channel: &RawChannel, ns: u64, message: &M) {
        buffer.clear();
        // Plain numbers and strings: serialising cannot fail.
        if serde_json::to_writer(&mut *buffer, message).is_ok() {
            channel.log_with_meta(buffer, PartialMetadata { log_time: Some(ns) });
        }
    }

    fn send(&mut self, m: &CycleMessages) -> Result<(), LiveViewError> {
        let ns = m.log_time_ns;
        let b = &mut self.buffer;
        if let Some(s) = &m.task {
            Self::log(b, &self.task, ns, s);
        }
        if let Some(s) = &m.joints {
            Self::log(b, &self.joints, ns, s);
        }
        Self::log(b, &self.forces, ns, &m.forces);
        Self::log(b, &self.controller, ns, &m.controller);
        if let Some(s) = &m.tcp {
            Self::log(b, &self.tcp, ns, s);
        }
        if let Some(s) = &m.tf {
            Self::log(b, &self.tf, ns, s);
        }
        Self::log(b, &self.looped, ns, &m.looped);
        // The recorder's rate (`Recorder::is_due`): one per period slot.
        let slot = ns / Topic::Scene.period_ns();
        if let Some(s) = &m.scene
            && self.scene_slot != Some(slot)
        {
            self.scene_slot = Some(slot);
            Self::log(b, &self.scene, ns, s);
        }
        if let Some(s) = &m.estimates {
            if self.estimates.is_none() {
                self.estimates = Some(channel(&self.ctx, Topic::Estimates)?);
            }
            if let Some(c) = &self.estimates {
                Self::log(b, c, ns, s);
            }
        }
        Ok(())
    }
}

/// Opens the monitor's ports, retrying with back-off (the daemon may be
/// creating the services) until `deadline`.
fn open_ports(
    node: &iceoryx2::prelude::Node<crate::services::Ipc>,
    config: &MonitorConfig,
    deadline: Instant,
    stop: &AtomicBool,
) -> Result<Option<MonitorPorts>, LiveViewError> {
    let mut pause = Duration::from_millis(10);
    loop {
        match MonitorPorts::open(node, &config.prefix) {
            Ok(p) => return Ok(Some(p)),
            Err(e) if Instant::now() > deadline => return Err(e.into()),
            Err(_) if stop.load(Ordering::Relaxed) => return Ok(None),
            Err(_) => {
                std::thread::sleep(pause);
                pause = (pause * 2).min(Duration::from_millis(500));
            }
        }
    }
}

/// Runs the live view until the daemon ends or `stop` is set (module
/// docs); `on_listening` is told the server's port once it listens.
///
/// # Errors
/// [`LiveViewError::Server`] if the server does not start,
/// [`LiveViewError::Service`] if the services cannot be opened,
/// [`LiveViewError::NoDaemon`] if no daemon appears within the wait.
pub fn run_monitor(
    config: &MonitorConfig,
    stop: &AtomicBool,
    on_listening: impl FnOnce(u16),
) -> Result<MonitorOutcome, LiveViewError> {
    let ctx = Context::new();
    let address = format!("{}:{}", config.host, config.port);
    let server = WebSocketServer::new()
        .name("pm-daemon monitor")
        .context(&ctx)
        .message_backlog_size(BACKLOG)
        .bind(config.host.clone(), config.port)
        .start_blocking()
        .map_err(|e| LiveViewError::Server {
            address,
            detail: e.to_string(),
        })?;
    on_listening(server.port());
    let result = serve(config, &ctx, stop);
    server.stop().wait_blocking();
    result
}

fn serve(
    config: &MonitorConfig,
    ctx: &Arc<Context>,
    stop: &AtomicBool,
) -> Result<MonitorOutcome, LiveViewError> {
    let mut channels = Channels::new(ctx)?;
    let (node, _) = create_node("pm-monitor", config.domain.as_deref())?;
    let deadline = Instant::now() + Duration::from_secs_f64(config.wait_s.max(0.0));
    let mut outcome = MonitorOutcome {
        end: MonitorEnd::Signal,
        frames: 0,
        sent: 0,
    };
    let Some(ports) = open_ports(&node, config, deadline, stop)? else {
        return Ok(outcome);
    };
    while !ports.daemon_publishing() {
        if stop.load(Ordering::Relaxed) {
            return Ok(outcome);
        }
        if Instant::now() > deadline {
            return Err(LiveViewError::NoDaemon {
                prefix: config.prefix.clone(),
                wait_s: config.wait_s,
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let send_period = 1.0 / config.send_rate_hz;
    let mut next_t = Real::NEG_INFINITY;
    let mut origin: Option<Real> = None;
    let mut status = DaemonStatus::default();
    let mut nominal_period_ns = 0;
    let mut last_frame = Instant::now();
    loop {
        if stop.load(Ordering::Relaxed) {
            outcome.end = MonitorEnd::Signal;
            return Ok(outcome);
        }
        if let Ok((Some(s), _)) = drain(&ports.status) {
            status = s;
        }
        if let Ok((Some(f), _)) = drain(&ports.feedback) {
            nominal_period_ns = f.period_ns;
        }
        // The command stream is not served; drain it so it costs nothing.
        let _ = drain(&ports.command);
        while let Ok(Some(sample)) = ports.cycle.receive() {
            let frame: CycleFrame = *sample;
            outcome.frames += 1;
            last_frame = Instant::now();
            // Within a microsecond of the slot: the trajectory time is a
            // sum of periods, so it may fall just short of it.
            if frame.t + 1e-6 < next_t {
                continue;
            }
            // The first recorded frame's time, if negative (a lead-in):
            // log times count from it, as the recorder's do from the run's
            // first step.
            let origin = *origin.get_or_insert(frame.t.min(0.0));
            if let Some(m) = cycle_messages(
                &frame,
                &config.params,
                &config.tool,
                &config.labels,
                nominal_period_ns,
                status.overruns,
                origin,
            ) {
                channels.send(&m)?;
                outcome.sent += 1;
                next_t = frame.t + send_period;
            }
        }
        let stopped = State::from_wire(status.state).is_some_and(State::stopped);
        if !ports.daemon_publishing() || (stopped && last_frame.elapsed() > IDLE_AFTER_STOP) {
            outcome.end = MonitorEnd::DaemonEnded;
            return Ok(outcome);
        }
        std::thread::sleep(POLL);
    }
}
