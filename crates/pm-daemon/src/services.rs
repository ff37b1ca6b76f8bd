//! The iceoryx2 services of one machine, all under `pm/<prefix>/`, and the
//! one place where their quality of service is set: every process (daemon,
//! emulator, tests) opens them through these functions, so the settings
//! agree (iceoryx2 refuses to open a service whose creator set other
//! limits).
//!
//! | service | pattern | payload | publisher | subscribers |
//! |---|---|---|---|---|
//! | `pm/<prefix>/feedback` | publish-subscribe | [`DriveFeedback`] | the drives (one) | **exactly one**: the daemon's loop |
//! | `pm/<prefix>/feedback` | event | — | the drives, after each frame | daemon's listener |
//! | `pm/<prefix>/pose` | publish-subscribe | [`PoseFeedback`] | the vision sensor (one) | **exactly one**: the daemon's loop |
//! | `pm/<prefix>/command` | publish-subscribe | [`DriveCommand`] | **exactly one**: the daemon's loop | **exactly one**: the drives |
//! | `pm/<prefix>/reference` | publish-subscribe | [`ReferenceInput`] | one planner | the daemon's relay |
//! | `pm/<prefix>/parameters` | publish-subscribe | [`ParameterUpdate`] | one steering client | the daemon's relay |
//! | `pm/<prefix>/request` | publish-subscribe | [`Request`] | one steering client | the daemon's relay |
//! | `pm/<prefix>/status` | publish-subscribe | [`DaemonStatus`] | the daemon's relay (one), history 1 | monitors |
//! | `pm/<prefix>/cycle` | publish-subscribe | [`CycleFrame`] | the daemon's relay (one), every cycle | monitors (buffer [`CYCLE_BUFFER`]) |
//! | `pm/<prefix>/monitor/feedback` | publish-subscribe | [`DriveFeedback`] | the daemon's relay: each frame the loop used | monitors |
//! | `pm/<prefix>/monitor/command` | publish-subscribe | [`DriveCommand`] | the daemon's relay: each command the loop sent, as sent | monitors |
//! | `pm/<prefix>/bus/status` | publish-subscribe | [`BusStatus`] | the EtherCAT gateway (one), every 100 bus cycles, history 1 | the daemon's relay (the recording's `bus_*` metadata), monitors |
//!
//! The command service admits one publisher (`max_publishers(1)`): while a
//! daemon runs, a second daemon, or any other process, fails to create a
//! command publisher and so cannot move the drives. Buffers are short
//! (16 frames, overflow drops the oldest): a control loop wants the freshest
//! frame, never a queue of old ones.
//!
//! **The loop talks only to the drives** ([`DaemonPorts`]). The drive-facing
//! services are point to point (`max_subscribers(1)`): a process that
//! connects to a port makes iceoryx2 set up the connection inside the
//! peer's next `send`/`receive`, which allocates (measured: 38 allocations
//! in the loop for a monitor of `cycle` and `command`, 231 for a monitor and
//! a steering client, before the relay). Everything monitors and steering
//! clients talk to is owned by the daemon's relay thread
//! ([`RelayPorts`], [`crate::relay`]), at normal priority, which exchanges
//! frames with the loop through preallocated lock-free queues; a monitor
//! that wants the drives' frames reads the relay's copies
//! (`monitor/feedback`, `monitor/command`). A stray subscriber of a
//! drive-facing service is refused by iceoryx2 (its service is full), so no
//! client can make the loop allocate.
//!
//! Nodes are created with iceoryx2's signal handling off (the daemon and the
//! emulator install their own SIGINT/SIGTERM handling). Resources of nodes
//! whose process died (a `kill -9`) are removed when a node is created
//! ([`create_node`]), which frees the single command-publisher slot a
//! killed daemon held.

use crate::frames::{
    AxesSetpoint, BusStatus, CycleFrame, DaemonStatus, DriveCommand, DriveFeedback,
    ParameterUpdate, PoseFeedback, ReferenceInput, Request,
};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

/// The iceoryx2 service type: inter-process, single-threaded ports.
pub type Ipc = ipc::Service;
/// A publisher of frame `T`.
pub type Pub<T> = Publisher<Ipc, T, ()>;
/// A subscriber of frame `T`.
pub type Sub<T> = Subscriber<Ipc, T, ()>;

/// Frames a subscriber buffers before the oldest is overwritten: enough
/// for a stall of a few periods, so that every frame is still checked.
pub const SUBSCRIBER_BUFFER: usize = 16;
/// Subscribers a service admits (daemon, monitors, tests).
pub const MAX_SUBSCRIBERS: usize = 8;
/// Frames a monitor of `pm/<prefix>/cycle` buffers: a quarter of a second
/// at 1 kHz, so that a reader that wakes at a few hertz loses nothing
/// (a slower one loses the oldest; the daemon never waits).
pub const CYCLE_BUFFER: usize = 256;

/// Why an iceoryx2 service or port could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServiceError {
    /// The prefix makes no valid service name.
    #[error("service name `{name}` is invalid")]
    Name {
        /// The name.
        name: String,
    },
    /// iceoryx2 refused to create or open something.
    #[error("{what}: {detail}")]
    Ipc {
        /// What was being made, with the service name.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// The command service already has its one publisher.
    #[error(
        "another process already commands the drives under prefix `{prefix}` \
         (service {service} admits exactly one publisher); stop that daemon first"
    )]
    AlreadyCommanded {
        /// The prefix.
        prefix: String,
        /// The command service's name.
        service: String,
    },
    /// A drive-facing service already has its one subscriber.
    #[error(
        "{service} is point to point (the daemon's loop and the drives) and already has \
         its subscriber; monitors read the relay's copies pm/<prefix>/monitor/feedback \
         and pm/<prefix>/monitor/command"
    )]
    DriveFacing {
        /// The service's name.
        service: String,
    },
    /// The feedback service already has its one publisher.
    #[error(
        "drives are already publishing under prefix `{prefix}` (service {service} \
         admits exactly one publisher)"
    )]
    AlreadyPublishing {
        /// The prefix.
        prefix: String,
        /// The feedback service's name.
        service: String,
    },
}

fn ipc_error(what: impl Into<String>, e: impl core::fmt::Debug) -> ServiceError {
    ServiceError::Ipc {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

/// The name `pm/<prefix>/<leaf>`.
#[must_use]
pub fn service_name(prefix: &str, leaf: &str) -> String {
    format!("pm/{prefix}/{leaf}")
}

fn name(prefix: &str, leaf: &str) -> Result<ServiceName, ServiceError> {
    let full = service_name(prefix, leaf);
    ServiceName::new(&full).map_err(|_| ServiceError::Name { name: full })
}

/// What [`create_node`] found of dead processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cleanup {
    /// Nodes of dead processes found before the node was made.
    pub dead_nodes: u64,
    /// Dead nodes whose resources were removed.
    pub removed: u64,
    /// Dead nodes that could not be removed (permissions, or another
    /// process is removing them).
    pub failed: u64,
}

/// The iceoryx2 configuration of `domain`: iceoryx2's defaults, with the
/// domain as the prefix of every file and shared-memory segment, so that
/// nodes and services of different domains never see each other (`None`:
/// iceoryx2's default prefix).
///
/// # Errors
/// [`ServiceError::Name`] if the domain is no valid file-name prefix.
pub fn domain_config(domain: Option<&str>) -> Result<Config, ServiceError> {
    let mut config = Config::global_config().clone();
    if let Some(d) = domain {
        config.global.prefix =
            FileName::new(d.as_bytes()).map_err(|_| ServiceError::Name { name: d.to_owned() })?;
    }
    Ok(config)
}

/// A node named `node_name` in `domain` ([`domain_config`]), after removing
/// the resources of every dead node of the domain (iceoryx2 does this on
/// node creation; the explicit pass counts them for the log).
///
/// # Errors
/// [`ServiceError::Ipc`] if the node cannot be created.
pub fn create_node(
    node_name: &str,
    domain: Option<&str>,
) -> Result<(Node<Ipc>, Cleanup), ServiceError> {
    let config = domain_config(domain)?;
    let mut dead_nodes = 0;
    // Best effort: a failed listing only loses the count.
    let _ = Node::<Ipc>::list(&config, |state| {
        if matches!(state, NodeState::Dead(_)) {
            dead_nodes += 1;
        }
        CallbackProgression::Continue
    });
    let node_name = NodeName::new(node_name).map_err(|e| ipc_error("node name", e))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .config(&config)
        .create::<Ipc>()
        .map_err(|e| ipc_error("node", e))?;
    let state = Node::<Ipc>::try_cleanup_dead_nodes(node.config());
    Ok((
        node,
        Cleanup {
            dead_nodes,
            removed: dead_nodes.saturating_sub(state.failed_cleanups),
            failed: state.failed_cleanups,
        },
    ))
}

/// Subscribers of a drive-facing service (`feedback`, `pose`, `command`):
/// the one peer of the point-to-point link (module docs).
pub const DRIVE_SUBSCRIBERS: usize = 1;

/// Opens (or creates) the publish-subscribe service `leaf` of `prefix`:
/// one publisher, `history` samples kept for late subscribers, a buffer
/// per subscriber, overflow dropping the oldest; drive-facing leaves admit
/// [`DRIVE_SUBSCRIBERS`], every other [`MAX_SUBSCRIBERS`].
macro_rules! pubsub {
    ($node:expr, $prefix:expr, $leaf:expr, $ty:ty, $history:expr) => {
        pubsub!($node, $prefix, $leaf, $ty, $history, SUBSCRIBER_BUFFER)
    };
    ($node:expr, $prefix:expr, $leaf:expr, $ty:ty, $history:expr, $buffer:expr) => {{
        let n = name($prefix, $leaf)?;
        $node
            .service_builder(&n)
            .publish_subscribe::<$ty>()
            .max_publishers(1)
            .max_subscribers(max_subscribers($leaf))
            .history_size($history)
            .subscriber_max_buffer_size($buffer)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| ipc_error(format!("service {}", service_name($prefix, $leaf)), e))?
    }};
}

/// Drive-facing services: point to point (module docs).
const DRIVE_FACING: [&str; 3] = ["feedback", "pose", "command"];

fn max_subscribers(leaf: &str) -> usize {
    if DRIVE_FACING.contains(&leaf) {
        DRIVE_SUBSCRIBERS
    } else {
        MAX_SUBSCRIBERS
    }
}

fn publisher<T: core::fmt::Debug + ZeroCopySend>(
    factory: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>,
    prefix: &str,
    leaf: &str,
) -> Result<Pub<T>, ServiceError> {
    factory.publisher_builder().create().map_err(|e| {
        let service = service_name(prefix, leaf);
        match e {
            iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers
                if leaf == "command" =>
            {
                ServiceError::AlreadyCommanded {
                    prefix: prefix.into(),
                    service,
                }
            }
            iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers
                if leaf == "feedback" =>
            {
                ServiceError::AlreadyPublishing {
                    prefix: prefix.into(),
                    service,
                }
            }
            e => ipc_error(format!("publisher of {service}"), e),
        }
    })
}

fn subscriber<T: core::fmt::Debug + ZeroCopySend>(
    factory: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>,
    prefix: &str,
    leaf: &str,
) -> Result<Sub<T>, ServiceError> {
    factory.subscriber_builder().create().map_err(|e| {
        let service = service_name(prefix, leaf);
        match e {
            iceoryx2::port::subscriber::SubscriberCreateError::ExceedsMaxSupportedSubscribers
                if DRIVE_FACING.contains(&leaf) =>
            {
                ServiceError::DriveFacing { service }
            }
            e => ipc_error(format!("subscriber of {service}"), e),
        }
    })
}

fn feedback_event(
    node: &Node<Ipc>,
    prefix: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, ServiceError> {
    node.service_builder(&name(prefix, "feedback")?)
        .event()
        .open_or_create()
        .map_err(|e| {
            ipc_error(
                format!("event service {}", service_name(prefix, "feedback")),
                e,
            )
        })
}

/// The daemon loop's ports: the drives' only (module docs). The command
/// publisher is created first, so a second daemon fails before it touches
/// anything else.
#[derive(Debug)]
pub struct DaemonPorts {
    /// Commands to the drives (the one publisher).
    pub command: Pub<DriveCommand>,
    /// Feedback from the drives (the one subscriber).
    pub feedback: Sub<DriveFeedback>,
    /// Wakes the daemon when a feedback frame was published.
    pub feedback_listener: Listener<Ipc>,
    /// Vision pose (the one subscriber).
    pub pose: Sub<PoseFeedback>,
}

impl DaemonPorts {
    /// Opens (or creates) the drive-facing services of `prefix` and the
    /// loop's ports.
    ///
    /// # Errors
    /// [`ServiceError::AlreadyCommanded`] if another process holds the
    /// command publisher; [`ServiceError::DriveFacing`] if another process
    /// subscribes to the feedback or the pose; [`ServiceError`] otherwise.
    pub fn open(node: &Node<Ipc>, prefix: &str) -> Result<Self, ServiceError> {
        let command = pubsub!(node, prefix, "command", DriveCommand, 0);
        let command = publisher(&command, prefix, "command")?;
        let feedback = pubsub!(node, prefix, "feedback", DriveFeedback, 0);
        let pose = pubsub!(node, prefix, "pose", PoseFeedback, 0);
        let event = feedback_event(node, prefix)?;
        Ok(Self {
            command,
            feedback: subscriber(&feedback, prefix, "feedback")?,
            feedback_listener: event
                .listener_builder()
                .create()
                .map_err(|e| ipc_error("feedback listener", e))?,
            pose: subscriber(&pose, prefix, "pose")?,
        })
    }
}

/// The relay thread's ports ([`crate::relay`]): everything monitors and
/// steering clients connect to.
#[derive(Debug)]
pub struct RelayPorts {
    /// The daemon's status (history 1).
    pub status: Pub<DaemonStatus>,
    /// One frame per cycle.
    pub cycle: Pub<CycleFrame>,
    /// Copies of the feedback frames the loop used.
    pub feedback: Pub<DriveFeedback>,
    /// Copies of the commands the loop sent.
    pub command: Pub<DriveCommand>,
    /// The X/Y axes' setpoints of a part program.
    pub axes: Pub<AxesSetpoint>,
    /// External reference stream.
    pub reference: Sub<ReferenceInput>,
    /// Parameter updates from a steering client.
    pub parameters: Sub<ParameterUpdate>,
    /// Requests from a steering client.
    pub request: Sub<Request>,
    /// The EtherCAT gateway's status, if a gateway runs the drives.
    pub bus: Sub<BusStatus>,
}

impl RelayPorts {
    /// Opens (or creates) the monitor- and steering-facing services of
    /// `prefix` and the relay's ports.
    ///
    /// # Errors
    /// [`ServiceError`]: a second daemon's relay (or any other process)
    /// holding one of the publishers makes it fail.
    pub fn open(node: &Node<Ipc>, prefix: &str) -> Result<Self, ServiceError> {
        let status = pubsub!(node, prefix, "status", DaemonStatus, 1);
        let cycle = pubsub!(node, prefix, "cycle", CycleFrame, 0, CYCLE_BUFFER);
        let feedback = pubsub!(node, prefix, MONITOR_FEEDBACK, DriveFeedback, 0);
        let command = pubsub!(node, prefix, MONITOR_COMMAND, DriveCommand, 0);
        let axes = pubsub!(node, prefix, AXES, AxesSetpoint, 0, CYCLE_BUFFER);
        let reference = pubsub!(node, prefix, "reference", ReferenceInput, 0);
        let parameters = pubsub!(node, prefix, "parameters", ParameterUpdate, 0);
        let request = pubsub!(node, prefix, "request", Request, 0);
        let bus = pubsub!(node, prefix, BUS_STATUS, BusStatus, 1);
        Ok(Self {
            status: publisher(&status, prefix, "status")?,
            cycle: publisher(&cycle, prefix, "cycle")?,
            feedback: publisher(&feedback, prefix, MONITOR_FEEDBACK)?,
            command: publisher(&command, prefix, MONITOR_COMMAND)?,
            axes: publisher(&axes, prefix, AXES)?,
            reference: subscriber(&reference, prefix, "reference")?,
            parameters: subscriber(&parameters, prefix, "parameters")?,
            request: subscriber(&request, prefix, "request")?,
            bus: subscriber(&bus, prefix, BUS_STATUS)?,
        })
    }
}

/// The leaf of the X/Y axes' setpoints ([`AxesSetpoint`]).
pub const AXES: &str = "axes";

/// The leaf of the EtherCAT gateway's status ([`BusStatus`]).
pub const BUS_STATUS: &str = "bus/status";

/// The EtherCAT gateway's port (`pm-ethercat gateway`): its status.
#[derive(Debug)]
pub struct BusPorts {
    /// The bus status (the one publisher, history 1).
    pub status: Pub<BusStatus>,
}

impl BusPorts {
    /// Opens (or creates) the bus status service of `prefix` and publishes.
    ///
    /// # Errors
    /// [`ServiceError`] (another gateway holds the publisher, say).
    pub fn open(node: &Node<Ipc>, prefix: &str) -> Result<Self, ServiceError> {
        let status = pubsub!(node, prefix, BUS_STATUS, BusStatus, 1);
        Ok(Self {
            status: publisher(&status, prefix, BUS_STATUS)?,
        })
    }
}

/// The leaf of the relay's copies of the feedback frames.
pub const MONITOR_FEEDBACK: &str = "monitor/feedback";
/// The leaf of the relay's copies of the commands.
pub const MONITOR_COMMAND: &str = "monitor/command";

/// The drives' (emulator's) ports.
#[derive(Debug)]
pub struct DrivePorts {
    /// Feedback frames (the one publisher).
    pub feedback: Pub<DriveFeedback>,
    /// Notifies the daemon after each feedback frame.
    pub feedback_notifier: Notifier<Ipc>,
    /// Vision pose frames.
    pub pose: Pub<PoseFeedback>,
    /// Commands from the daemon.
    pub command: Sub<DriveCommand>,
}

impl DrivePorts {
    /// Opens (or creates) the services of `prefix` and the drives' ports.
    ///
    /// # Errors
    /// [`ServiceError::AlreadyPublishing`] if other drives publish feedback
    /// under `prefix`; [`ServiceError`] otherwise.
    pub fn open(node: &Node<Ipc>, prefix: &str) -> Result<Self, ServiceError> {
        let feedback = pubsub!(node, prefix, "feedback", DriveFeedback, 0);
        let feedback = publisher(&feedback, prefix, "feedback")?;
        let pose = pubsub!(node, prefix, "pose", PoseFeedback, 0);
        let command = pubsub!(node, prefix, "command", DriveCommand, 0);
        let event = feedback_event(node, prefix)?;
        Ok(Self {
            feedback,
            feedback_notifier: event
                .notifier_builder()
                .create()
                .map_err(|e| ipc_error("feedback notifier", e))?,
            pose: publisher(&pose, prefix, "pose")?,
            command: subscriber(&command, prefix, "command")?,
        })
    }
}

/// A planner's port: the reference stream (the one publisher).
#[derive(Debug)]
pub struct PlannerPorts {
    /// Reference samples to the daemon.
    pub reference: Pub<ReferenceInput>,
}

impl PlannerPorts {
    /// Opens (or creates) the reference service of `prefix` and publishes.
    ///
    /// # Errors
    /// [`ServiceError`].
    pub fn open(node: &Node<Ipc>, prefix: &str) -> Result<Self, ServiceError> {
        let reference = pubsub!(node, prefix, "reference", ReferenceInput, 0);
        Ok(Self {
            reference: publisher(&reference, prefix, "reference")?,
        })
    }
}

/// A monitor's ports: read-only subscribers of the relay's services, for
/// tools and tests (they never connect to the loop: module docs).
#[derive(Debug)]
pub struct MonitorPorts {
    /// The feedback frames the loop used (`monitor/feedback`).
    pub feedback: Sub<DriveFeedback>,
    /// The commands the loop sent (`monitor/command`).
    pub command: Sub<DriveCommand>,
    /// Daemon status (history 1: the latest status at connection).
    pub status: Sub<DaemonStatus>,
    /// The daemon's cycle frames.
    pub cycle: Sub<CycleFrame>,
    /// A part program's X/Y axes' setpoints, one per cycle.
    pub axes: Sub<AxesSetpoint>,
    /// The cycle service, to see whether its publisher (the daemon) is there.
    cycle_service:
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, CycleFrame, ()>,
}

impl MonitorPorts {
    /// Opens (or creates) the services of `prefix` and subscribes.
    ///
    /// # Errors
    /// [`ServiceError`].
    pub fn open(node: &Node<Ipc>, prefix: &str) -> Result<Self, ServiceError> {
        let feedback = pubsub!(node, prefix, MONITOR_FEEDBACK, DriveFeedback, 0);
        let command = pubsub!(node, prefix, MONITOR_COMMAND, DriveCommand, 0);
        let status = pubsub!(node, prefix, "status", DaemonStatus, 1);
        let cycle = pubsub!(node, prefix, "cycle", CycleFrame, 0, CYCLE_BUFFER);
        let axes = pubsub!(node, prefix, AXES, AxesSetpoint, 0, CYCLE_BUFFER);
        Ok(Self {
            feedback: subscriber(&feedback, prefix, MONITOR_FEEDBACK)?,
            command: subscriber(&command, prefix, MONITOR_COMMAND)?,
            status: subscriber(&status, prefix, "status")?,
            cycle: subscriber(&cycle, prefix, "cycle")?,
            axes: subscriber(&axes, prefix, AXES)?,
            cycle_service: cycle,
        })
    }

    /// Whether a daemon publishes `pm/<prefix>/cycle` now (its relay is the
    /// service's publisher; the count is read from shared memory: it
    /// connects nothing). A
    /// daemon killed with `kill -9` still counts until a node's creation
    /// removes its resources ([`create_node`]).
    #[must_use]
    pub fn daemon_publishing(&self) -> bool {
        self.cycle_service.dynamic_config().number_of_publishers() > 0
    }
}

/// A steering client's ports (one client per prefix: each service admits
/// one publisher): the reference stream, parameter updates and requests.
#[derive(Debug)]
pub struct SteeringPorts {
    /// Reference samples to the daemon.
    pub reference: Pub<ReferenceInput>,
    /// Parameter updates to the daemon.
    pub parameters: Pub<ParameterUpdate>,
    /// Requests to the daemon.
    pub request: Pub<Request>,
}

impl SteeringPorts {
    /// Opens (or creates) the services of `prefix` and publishes.
    ///
    /// # Errors
    /// [`ServiceError`]; another steering client (or planner) of `prefix`
    /// makes the publisher creation fail.
    pub fn open(node: &Node<Ipc>, prefix: &str) -> Result<Self, ServiceError> {
        let reference = pubsub!(node, prefix, "reference", ReferenceInput, 0);
        let parameters = pubsub!(node, prefix, "parameters", ParameterUpdate, 0);
        let request = pubsub!(node, prefix, "request", Request, 0);
        Ok(Self {
            reference: publisher(&reference, prefix, "reference")?,
            parameters: publisher(&parameters, prefix, "parameters")?,
            request: publisher(&request, prefix, "request")?,
        })
    }
}

/// Sends `frame` on `publisher` (zero-copy loan, write, send).
///
/// # Errors
/// iceoryx2's loan or send error, as text.
pub fn send<T: core::fmt::Debug + ZeroCopySend + Copy>(
    publisher: &Pub<T>,
    frame: T,
) -> Result<(), &'static str> {
    let sample = publisher.loan_uninit().map_err(|_| "loan failed")?;
    sample
        .write_payload(frame)
        .send()
        .map(|_| ())
        .map_err(|_| "send failed")
}

/// Drains `subscriber`: the newest frame, and how many were received.
///
/// # Errors
/// iceoryx2's receive error, as text.
pub fn drain<T: core::fmt::Debug + ZeroCopySend + Copy>(
    subscriber: &Sub<T>,
) -> Result<(Option<T>, u64), &'static str> {
    let mut newest = None;
    let mut count = 0;
    while let Some(sample) = subscriber.receive().map_err(|_| "receive failed")? {
        newest = Some(*sample);
        count += 1;
    }
    Ok((newest, count))
}
