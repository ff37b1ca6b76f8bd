//! Watching and steering a running `pm-daemon` (issue 13): `pmech.Live`.
//!
//! ## Watching
//! [`PyLive`] opens an iceoryx2 node and pm-daemon's `MonitorPorts` (the
//! daemon's own schema and service definitions, [`pm_daemon::frames`] and
//! [`pm_daemon::services`]) on a background Rust thread that never takes
//! the GIL. The thread drains the four subscribers (`cycle`, `feedback`,
//! `command`, `status`) every [`DRAIN_PERIOD_NS`] into fixed-capacity ring
//! buffers and counts the frames it never saw (sequence gaps). The
//! subscribers are iceoryx2 safe-overflow queues: a Python reader that
//! never calls `latest` only lets the ring (and, if this thread stalls, the
//! subscriber queue) overwrite its oldest frames; the daemon never waits.
//!
//! ## Steering
//! On the first steering call a second thread opens pm-daemon's
//! `SteeringPorts` (one publisher per service, so one steering client per
//! prefix) and serves requests from Python over a channel: parameter
//! updates and requests are sent at once; a reference trajectory is
//! streamed sample by sample, linearly interpolated at the daemon's period,
//! on absolute deadlines of the one clock ([`pm_daemon::clock`]). The
//! daemon checks every frame; its verdict comes back on the status service
//! and is raised here as `ReferenceRejected`, `ParameterRejected` or
//! `RequestRejected`.
//!
//! Sequences of the three steering streams start at the client's
//! `CLOCK_MONOTONIC` time in ns (as the daemon's commands do), so a later
//! client's frames are always newer than an earlier client's.

use core::time::Duration;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, SyncSender, TryRecvError};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Instant;

use iceoryx2::prelude::ZeroCopySend;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pm_core::control::friction::FrictionCompensation;
use pm_daemon::clock::{monotonic_ns, sleep_until};
use pm_daemon::frames::{
    CycleFrame, DaemonStatus, DriveCommand, DriveFeedback, PARAM_BP_NETWORK, PARAM_DISTRIBUTION,
    PARAM_FEED_OVERRIDE, PARAM_FORCE_LAW, PARAM_FORCE_LIMIT, PARAM_FRICTION, PARAM_PID_GAINS,
    ParameterUpdate, REJECTION_NAMES, REQUEST_CLEAR_FAULT, REQUEST_ENABLE, REQUEST_FEED_HOLD,
    REQUEST_FEED_RESUME, REQUEST_STOP, ReferenceInput, Rejection, RejectionReason, Request,
    WIRE_VERSION,
};
use pm_daemon::services::{MonitorPorts, SteeringPorts, Sub, create_node, send};
use pm_daemon::state::{State, StopReason};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::array::{read, read_one, read_scalars};
use crate::errors::PmechError;

pyo3::create_exception!(
    pmech,
    LiveError,
    PmechError,
    "A live connection to pm-daemon failed (pmech.Live): the services cannot be opened,\n\
     the connection is closed, a wait timed out, or another steering client holds the\n\
     steering services of the prefix."
);
pyo3::create_exception!(
    pmech,
    ReferenceRejected,
    LiveError,
    "The daemon (or the local check) refused a reference sample. Attributes: reason (the\n\
     daemon's RejectionReason name: 'not-finite', 'out-of-stroke', 'velocity-limit', ...),\n\
     index (limb 1-4 or coordinate 0-2), value, limit, sequence (the refused frame's) and\n\
     t (the trajectory time of the refused sample)."
);
pyo3::create_exception!(
    pmech,
    ParameterRejected,
    LiveError,
    "The daemon refused a parameter update. Attributes: reason ('invalid-parameter', ...),\n\
     index (the PARAM_* group bit), value, limit, sequence."
);
pyo3::create_exception!(
    pmech,
    RequestRejected,
    LiveError,
    "The daemon refused a request (enable, clear fault, stop). Attributes: reason\n\
     ('not-allowed': the daemon's [remote] configuration forbids it; 'wrong-state'),\n\
     index, value, limit, sequence."
);

/// How often the drain thread empties the subscribers (ns): 0.5 ms, so
/// that at 1 kHz each wake-up takes about one frame per service, far
/// inside the subscribers' buffers (16 frames, 256 for `cycle`).
pub(crate) const DRAIN_PERIOD_NS: u64 = 500_000;
/// Largest ring capacity (frames per stream).
const MAX_CAPACITY: usize = 10_000_000;
/// The status ring's capacity at most (the status comes at about 10 Hz).
const STATUS_CAPACITY: usize = 1024;

/// A fixed-capacity ring of frames, oldest overwritten first.
struct Ring<T> {
    buf: Vec<T>,
    capacity: usize,
    /// Frames pushed so far; frame `k` (absolute) is at `buf[k % capacity]`.
    written: u64,
    /// Frames the publisher sent that never arrived (sequence gaps).
    lost: u64,
    last_sequence: Option<u64>,
}

impl<T: Copy> Ring<T> {
    fn new(capacity: usize) -> Self {
        Self {
            buf: Vec::with_capacity(capacity),
            capacity,
            written: 0,
            lost: 0,
            last_sequence: None,
        }
    }

    fn push(&mut self, frame: T, sequence: u64) {
        if let Some(last) = self.last_sequence
            && sequence > last
        {
            self.lost += sequence - last - 1;
        }
        self.last_sequence = Some(sequence);
        if self.buf.len() < self.capacity {
            self.buf.push(frame);
        } else {
            let slot = usize::try_from(self.written % self.capacity as u64).unwrap_or(0);
            self.buf[slot] = frame;
        }
        self.written += 1;
    }

    /// Absolute index of the oldest frame held.
    fn first(&self) -> u64 {
        self.written - self.buf.len() as u64
    }

    /// The frames from absolute index `from` (clamped to the oldest held)
    /// to the newest, oldest first, and how many before them were already
    /// overwritten.
    fn since(&self, from: u64) -> (Vec<T>, u64) {
        let start = from.max(self.first());
        (
            self.held_since(from).copied().collect(),
            start - from.min(start),
        )
    }

    /// The frames held from absolute index `from` on, oldest first.
    fn held_since(&self, from: u64) -> impl Iterator<Item = &T> {
        (from.max(self.first())..self.written)
            .map(|k| &self.buf[usize::try_from(k % self.capacity as u64).unwrap_or(0)])
    }

    /// The newest `n` frames (all held if `None`), oldest first.
    fn last(&self, n: Option<usize>) -> Vec<T> {
        let held = self.buf.len();
        let n = n.map_or(held, |n| n.min(held));
        self.since(self.written - n as u64).0
    }

    fn newest(&self) -> Option<T> {
        (self.written > 0).then(|| self.last(Some(1))[0])
    }
}

/// Everything the drain thread fills.
struct Rings {
    cycle: Ring<CycleFrame>,
    feedback: Ring<DriveFeedback>,
    command: Ring<DriveCommand>,
    status: Ring<DaemonStatus>,
    /// Why the drain thread stopped, if it failed.
    error: Option<String>,
    /// The drain thread has stopped (closed or failed).
    stopped: bool,
}

/// The rings, shared by the drain thread, the streaming thread and Python.
struct Shared {
    rings: Mutex<Rings>,
    /// Notified after every drain that brought a frame, and on stop.
    changed: Condvar,
    stop: core::sync::atomic::AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Rings> {
        // A panic while holding the lock leaves plain frames behind: usable.
        self.rings
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Waits until `ready` holds or `timeout` passes; the last value of
    /// `ready` (None when timed out or the drain thread stopped first).
    fn wait_for<R>(
        &self,
        timeout: Option<Duration>,
        mut ready: impl FnMut(&Rings) -> Option<R>,
    ) -> Result<Option<R>, String> {
        let until = timeout.map(|t| Instant::now() + t);
        let mut rings = self.lock();
        loop {
            if let Some(r) = ready(&rings) {
                return Ok(Some(r));
            }
            if rings.stopped {
                return Err(rings
                    .error
                    .clone()
                    .unwrap_or_else(|| "the connection is closed".to_owned()));
            }
            let wait = match until {
                Some(u) => match u.checked_duration_since(Instant::now()) {
                    Some(d) if !d.is_zero() => d,
                    _ => return Ok(None),
                },
                None => Duration::from_millis(100),
            };
            rings = self
                .changed
                .wait_timeout(rings, wait)
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .0;
        }
    }
}

/// Receives everything waiting on `sub` into `ring`.
fn take<T: core::fmt::Debug + Copy + ZeroCopySend>(
    sub: &Sub<T>,
    ring: &mut Ring<T>,
    sequence: impl Fn(&T) -> u64,
) -> Result<bool, String> {
    let mut any = false;
    while let Some(sample) = sub
        .receive()
        .map_err(|e| format!("receive failed: {e:?}"))?
    {
        let frame = *sample;
        ring.push(frame, sequence(&frame));
        any = true;
    }
    Ok(any)
}

fn drain_once(ports: &MonitorPorts, rings: &mut Rings) -> Result<bool, String> {
    let a = take(&ports.cycle, &mut rings.cycle, |f| f.sequence)?;
    let b = take(&ports.feedback, &mut rings.feedback, |f| f.sequence)?;
    let c = take(&ports.command, &mut rings.command, |f| f.sequence)?;
    let d = take(&ports.status, &mut rings.status, |f| f.sequence)?;
    Ok(a || b || c || d)
}

/// The drain thread: owns the node and the monitor ports (iceoryx2 ports
/// stay on the thread that made them).
fn drain(
    shared: &Shared,
    prefix: &str,
    domain: Option<&str>,
    ready: &SyncSender<Result<(), String>>,
) {
    use core::sync::atomic::Ordering;
    let opened = create_node("pmech-live", domain).and_then(|(node, _)| {
        let ports = MonitorPorts::open(&node, prefix)?;
        Ok((node, ports))
    });
    let (_node, ports) = match opened {
        Ok(p) => p,
        Err(e) => {
            let _ = ready.send(Err(e.to_string()));
            return;
        }
    };
    let _ = ready.send(Ok(()));
    let mut deadline = monotonic_ns();
    let error = loop {
        if shared.stop.load(Ordering::Relaxed) {
            break None;
        }
        let got = drain_once(&ports, &mut shared.lock());
        match got {
            Ok(true) => shared.changed.notify_all(),
            Ok(false) => {}
            Err(e) => break Some(e),
        }
        deadline += DRAIN_PERIOD_NS;
        let now = monotonic_ns();
        if deadline < now {
            deadline = now;
        }
        sleep_until(deadline);
    };
    let mut rings = shared.lock();
    rings.error = error;
    rings.stopped = true;
    drop(rings);
    shared.changed.notify_all();
}

/// One reference trajectory to stream: samples at times `t` (s,
/// increasing), sent at `period_ns`, linearly interpolated.
struct Trajectory {
    t: Vec<f64>,
    position: Vec<[f64; 3]>,
    velocity: Vec<[f64; 3]>,
    acceleration: Vec<[f64; 3]>,
    period_ns: u64,
}

impl Trajectory {
    /// Ticks of the stream: `t0 + k·period` up to the last sample, plus the
    /// last sample itself if it falls between two ticks.
    fn ticks(&self) -> u64 {
        let span = self.t[self.t.len() - 1] - self.t[0];
        let period = self.period_ns as f64 * 1e-9;
        // Floating-point guard: a span of exactly k periods gives k + 1 ticks.
        let whole = (span / period + 1e-9).floor();
        let n = whole as u64 + 1;
        if (span - whole * period).abs() > 1e-12 {
            n + 1
        } else {
            n
        }
    }

    /// Trajectory time of tick `k`.
    fn time(&self, k: u64) -> f64 {
        let last = self.t[self.t.len() - 1];
        (self.t[0] + k as f64 * self.period_ns as f64 * 1e-9).min(last)
    }

    /// `(X_d, Ẋ_d, Ẍ_d)` at time `time`, linear between samples.
    fn at(&self, time: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let i = self.t.partition_point(|&s| s <= time).max(1) - 1;
        if i + 1 >= self.t.len() {
            return (self.position[i], self.velocity[i], self.acceleration[i]);
        }
        let w = (time - self.t[i]) / (self.t[i + 1] - self.t[i]);
        let lerp = |a: &[[f64; 3]]| -> [f64; 3] {
            core::array::from_fn(|c| a[i][c] + w * (a[i + 1][c] - a[i][c]))
        };
        (
            lerp(&self.position),
            lerp(&self.velocity),
            lerp(&self.acceleration),
        )
    }
}

/// Finite-difference derivative of `values` over `t` (central inside,
/// one-sided at the ends; zero for one sample).
fn derivative(t: &[f64], values: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let n = t.len();
    (0..n)
        .map(|i| {
            if n < 2 {
                return [0.0; 3];
            }
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            core::array::from_fn(|c| (values[b][c] - values[a][c]) / (t[b] - t[a]))
        })
        .collect()
}

/// What the streaming thread reports about the current (or last) stream.
#[derive(Default)]
struct StreamState {
    active: bool,
    /// Sequence of the stream's first frame (0: no stream yet).
    first_sequence: u64,
    /// Sequence of the last frame sent (`first_sequence - 1` before any).
    last_sequence: u64,
    /// Frames sent.
    sent: u64,
    /// Samples skipped because the stream woke more than a period after
    /// their time.
    skipped: u64,
    /// When the last frame was sent (ns).
    end_ns: u64,
    t0: f64,
    period_s: f64,
    t_last: f64,
    /// The daemon's rejection of one of this stream's frames.
    rejection: Option<Rejection>,
    /// Statuses received before the stream started (absolute ring index).
    status_from: u64,
    /// A send that failed.
    error: Option<String>,
}

impl StreamState {
    fn time_of(&self, sequence: u64) -> f64 {
        let k = sequence.saturating_sub(self.first_sequence);
        (self.t0 + k as f64 * self.period_s).min(self.t_last)
    }

    fn owns(&self, r: &Rejection) -> bool {
        r.reason != 0
            && self.first_sequence != 0
            && (self.first_sequence..=self.last_sequence).contains(&r.sequence)
    }

    /// The first refusal of this stream in the statuses received since it
    /// started. The daemon latches the first refusal of a cycle and
    /// publishes the status at once, so the stream's first refusal is in
    /// one of them even when later samples were refused before the client
    /// looked (the newest status may hold a later one).
    fn first_refusal(&self, status: &Ring<DaemonStatus>) -> Option<Rejection> {
        status
            .held_since(self.status_from)
            .map(|st| st.reference_rejection)
            .filter(|r| self.owns(r))
            .min_by_key(|r| r.sequence)
    }
}

/// Work for the steering thread (an update boxed: the frame is 408 bytes).
enum Job {
    Parameters(Box<ParameterUpdate>, SyncSender<Result<(), String>>),
    Request(u32, SyncSender<Result<u64, String>>),
    Reference(Trajectory, SyncSender<u64>),
}

struct Steering {
    jobs: Sender<Job>,
    thread: Option<JoinHandle<()>>,
    stream: Arc<Mutex<StreamState>>,
    parameter_sequence: u64,
}

fn lock_stream(s: &Mutex<StreamState>) -> MutexGuard<'_, StreamState> {
    s.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The steering thread: owns the steering ports; sends parameter updates
/// and requests at once and streams a reference on absolute deadlines.
fn steer(
    shared: &Shared,
    stream_state: &Mutex<StreamState>,
    ports: &SteeringPorts,
    jobs: &Receiver<Job>,
    base: u64,
) {
    let mut reference_sequence = base;
    let mut request_sequence = base;
    let mut stream: Option<(Trajectory, u64, u64, u64)> = None; // (trajectory, tick, ticks, start_ns)
    loop {
        let job = if stream.is_some() {
            match jobs.try_recv() {
                Ok(j) => Some(j),
                Err(TryRecvError::Empty) => None,
                Err(TryRecvError::Disconnected) => return,
            }
        } else {
            match jobs.recv_timeout(Duration::from_millis(50)) {
                Ok(j) => Some(j),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => return,
            }
        };
        match job {
            Some(Job::Parameters(mut update, reply)) => {
                update.timestamp_ns = monotonic_ns();
                let _ = reply.send(send(&ports.parameters, *update).map_err(str::to_owned));
            }
            Some(Job::Request(kind, reply)) => {
                request_sequence += 1;
                let frame = Request {
                    version: WIRE_VERSION,
                    kind,
                    sequence: request_sequence,
                    timestamp_ns: monotonic_ns(),
                };
                let sent = send(&ports.request, frame)
                    .map(|()| request_sequence)
                    .map_err(str::to_owned);
                let _ = reply.send(sent);
            }
            Some(Job::Reference(trajectory, reply)) => {
                let ticks = trajectory.ticks();
                let first = reference_sequence + 1;
                let status_from = shared.lock().status.written;
                {
                    let mut s = lock_stream(stream_state);
                    *s = StreamState {
                        active: true,
                        first_sequence: first,
                        last_sequence: first - 1,
                        t0: trajectory.t[0],
                        period_s: trajectory.period_ns as f64 * 1e-9,
                        t_last: trajectory.t[trajectory.t.len() - 1],
                        status_from,
                        ..StreamState::default()
                    };
                }
                let _ = reply.send(first);
                stream = Some((trajectory, 0, ticks, monotonic_ns()));
            }
            None => {}
        }
        let Some((trajectory, tick, ticks, start_ns)) = stream.as_mut() else {
            continue;
        };
        let period = trajectory.period_ns;
        sleep_until(*start_ns + *tick * period);
        // Woken more than a period late (a stalled client): skip to the
        // newest sample due (never past the last). A burst of stale samples
        // would only overflow the daemon's 16-frame buffer, which takes the
        // newest anyway; the sequence skips with the ticks, so that a
        // sequence still names its sample's time.
        let late = monotonic_ns().saturating_sub(*start_ns + *tick * period);
        if late > period && *tick + 1 < *ticks {
            let skip = (late / period).min(*ticks - 1 - *tick);
            *tick += skip;
            reference_sequence += skip;
            lock_stream(stream_state).skipped += skip;
        }
        let deadline = *start_ns + *tick * period;
        // Stop at the daemon's first refusal of this stream: after it the
        // daemon holds its last accepted sample, and what follows would
        // only be refused as discontinuous.
        let refused = {
            let rings = shared.lock();
            lock_stream(stream_state).first_refusal(&rings.status)
        };
        let mut s = lock_stream(stream_state);
        if let Some(r) = refused {
            s.rejection = Some(r);
            s.active = false;
            stream = None;
            continue;
        }
        let (position, velocity, acceleration) = trajectory.at(trajectory.time(*tick));
        reference_sequence += 1;
        let now = monotonic_ns();
        let frame = ReferenceInput {
            version: WIRE_VERSION,
            reserved: 0,
            sequence: reference_sequence,
            // The sample's time, not the send's: a stalled stream catching up
            // must not widen the daemon's continuity allowance.
            timestamp_ns: deadline,
            position,
            velocity,
            acceleration,
        };
        if let Err(e) = send(&ports.reference, frame) {
            s.error = Some(e.to_owned());
            s.active = false;
            stream = None;
            continue;
        }
        s.last_sequence = reference_sequence;
        s.sent += 1;
        s.end_ns = now;
        *tick += 1;
        if *tick >= *ticks {
            s.active = false;
            stream = None;
        }
    }
}

/// The state name of a [`State`] wire value (`"unknown"` if undefined).
fn state_name(code: u32) -> &'static str {
    [
        State::Init,
        State::Ready,
        State::Running,
        State::SafeStop,
        State::Fault,
    ]
    .into_iter()
    .find(|s| *s as u32 == code)
    .map_or("unknown", State::name)
}

fn stop_reason_name(code: u32) -> Option<&'static str> {
    StopReason::from_wire(code).map(StopReason::name)
}

/// The name of a [`RejectionReason`] wire value (None for 0, nothing).
fn reason_name(code: u32) -> Option<String> {
    if code == 0 {
        return None;
    }
    Some(
        RejectionReason::from_wire(code)
            .map_or_else(|| format!("unknown({code})"), |r| r.name().to_owned()),
    )
}

fn rejection_dict<'py>(py: Python<'py>, r: &Rejection) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("sequence", r.sequence)?;
    d.set_item("reason", reason_name(r.reason))?;
    d.set_item("index", r.index)?;
    d.set_item("value", r.value)?;
    d.set_item("limit", r.limit)?;
    Ok(d)
}

fn status_dict<'py>(py: Python<'py>, s: &DaemonStatus) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("version", s.version)?;
    d.set_item("state", state_name(s.state))?;
    d.set_item("sequence", s.sequence)?;
    d.set_item("timestamp_ns", s.timestamp_ns)?;
    d.set_item("reason", stop_reason_name(s.reason))?;
    d.set_item("cycles", s.cycles)?;
    d.set_item("feedback_sequence", s.feedback_sequence)?;
    d.set_item("overruns", s.overruns)?;
    d.set_item("skipped_frames", s.skipped_frames)?;
    let rejected = PyDict::new(py);
    for (name, count) in REJECTION_NAMES.iter().zip(s.rejected) {
        rejected.set_item(*name, count)?;
    }
    d.set_item("rejected", rejected)?;
    d.set_item("dropped_records", s.dropped_records)?;
    d.set_item("loop_allocations", s.loop_allocations)?;
    d.set_item("jitter_ns", PyTuple::new(py, s.jitter_ns)?)?;
    d.set_item("compute_ns", PyTuple::new(py, s.compute_ns)?)?;
    d.set_item("latency_ns", PyTuple::new(py, s.latency_ns)?)?;
    d.set_item("reference_accepted", s.reference_accepted)?;
    d.set_item("reference_rejected", s.reference_rejected)?;
    d.set_item("reference_lost", s.reference_lost)?;
    d.set_item("relay_dropped", s.relay_dropped)?;
    d.set_item("steering_dropped", s.steering_dropped)?;
    d.set_item(
        "reference_rejection",
        rejection_dict(py, &s.reference_rejection)?,
    )?;
    d.set_item("parameter_sequence", s.parameter_sequence)?;
    d.set_item("parameter_cycle", s.parameter_cycle)?;
    d.set_item("parameter_rejected", s.parameter_rejected)?;
    d.set_item(
        "parameter_rejection",
        rejection_dict(py, &s.parameter_rejection)?,
    )?;
    d.set_item("request_sequence", s.request_sequence)?;
    d.set_item(
        "request_rejection",
        rejection_dict(py, &s.request_rejection)?,
    )?;
    Ok(d)
}

/// The exception `E` for `r`, with its attributes set.
fn rejected(
    py: Python<'_>,
    what: &str,
    r: &Rejection,
    t: Option<f64>,
    new: impl Fn(String) -> PyErr,
) -> PyErr {
    let reason = reason_name(r.reason).unwrap_or_else(|| "none".to_owned());
    let mut message = format!(
        "the daemon refused {what} {} ({reason}, index {}, value {}, limit {})",
        r.sequence, r.index, r.value, r.limit
    );
    if let Some(t) = t {
        message.push_str(&format!(" at t = {t} s"));
    }
    let err = new(message);
    let set = || -> PyResult<()> {
        let v = err.value(py);
        v.setattr("reason", &reason)?;
        v.setattr("index", r.index)?;
        v.setattr("value", r.value)?;
        v.setattr("limit", r.limit)?;
        v.setattr("sequence", r.sequence)?;
        v.setattr("t", t)?;
        Ok(())
    };
    match set() {
        Ok(()) => err,
        Err(e) => e,
    }
}

/// One numpy column of `frames`.
fn column<'py, T, E: numpy::Element>(
    py: Python<'py>,
    frames: &[T],
    f: impl Fn(&T) -> E,
) -> Bound<'py, PyAny> {
    PyArray1::from_vec(py, frames.iter().map(f).collect()).into_any()
}

/// An `(n, K)` column of `frames`.
fn matrix<'py, T, E: numpy::Element, const K: usize>(
    py: Python<'py>,
    frames: &[T],
    f: impl Fn(&T) -> [E; K],
) -> PyResult<Bound<'py, PyAny>> {
    let data: Vec<E> = frames.iter().flat_map(f).collect();
    Array2::from_shape_vec((frames.len(), K), data)
        .map(|a| a.into_pyarray(py).into_any())
        .map_err(|e| PmechError::new_err(format!("internal error in pm-py (a bug): {e}")))
}

fn cycle_columns<'py>(py: Python<'py>, f: &[CycleFrame]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("sequence", column(py, f, |c| c.sequence))?;
    d.set_item("timestamp_ns", column(py, f, |c| c.timestamp_ns))?;
    d.set_item("state", column(py, f, |c| c.state))?;
    d.set_item("t", column(py, f, |c| c.t))?;
    d.set_item("feedback_sequence", column(py, f, |c| c.feedback_sequence))?;
    d.set_item("command_sequence", column(py, f, |c| c.command_sequence))?;
    d.set_item(
        "parameter_sequence",
        column(py, f, |c| c.parameter_sequence),
    )?;
    d.set_item("lengths", matrix(py, f, |c| c.lengths)?)?;
    d.set_item("rates", matrix(py, f, |c| c.rates)?)?;
    d.set_item("measured_force", matrix(py, f, |c| c.measured_force)?)?;
    d.set_item("command_force", matrix(py, f, |c| c.command_force)?)?;
    d.set_item("reference_lengths", matrix(py, f, |c| c.reference_lengths)?)?;
    d.set_item(
        "reference_position",
        matrix(py, f, |c| c.reference_position)?,
    )?;
    d.set_item(
        "reference_velocity",
        matrix(py, f, |c| c.reference_velocity)?,
    )?;
    d.set_item(
        "reference_acceleration",
        matrix(py, f, |c| c.reference_acceleration)?,
    )?;
    d.set_item("task", matrix(py, f, |c| c.task)?)?;
    d.set_item("jitter_ns", column(py, f, |c| c.jitter_ns))?;
    d.set_item("compute_ns", column(py, f, |c| c.compute_ns))?;
    d.set_item("latency_ns", column(py, f, |c| c.latency_ns))?;
    d.set_item("estimates", matrix(py, f, |c| c.estimates)?)?;
    d.set_item("commanded", column(py, f, |c| c.commanded))?;
    d.set_item("reason", column(py, f, |c| c.reason))?;
    d.set_item("task_rate", matrix(py, f, |c| c.task_rate)?)?;
    d.set_item("desired_force", matrix(py, f, |c| c.desired_force)?)?;
    d.set_item("gains", matrix(py, f, |c| c.gains)?)?;
    d.set_item(
        "friction_feed_forward",
        matrix(py, f, |c| c.friction_feed_forward)?,
    )?;
    d.set_item("drive_lead", matrix(py, f, |c| c.drive_lead)?)?;
    d.set_item("disturbance", matrix(py, f, |c| c.disturbance)?)?;
    Ok(d)
}

fn feedback_columns<'py>(py: Python<'py>, f: &[DriveFeedback]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("sequence", column(py, f, |c| c.sequence))?;
    d.set_item("timestamp_ns", column(py, f, |c| c.timestamp_ns))?;
    d.set_item("period_ns", column(py, f, |c| c.period_ns))?;
    d.set_item("command_sequence", column(py, f, |c| c.command_sequence))?;
    d.set_item("commands_missed", column(py, f, |c| c.commands_missed))?;
    d.set_item("commands_rejected", column(py, f, |c| c.commands_rejected))?;
    d.set_item("lengths", matrix(py, f, |c| c.length)?)?;
    d.set_item("rates", matrix(py, f, |c| c.rate)?)?;
    d.set_item("force", matrix(py, f, |c| c.force)?)?;
    d.set_item("status", matrix(py, f, |c| c.status)?)?;
    Ok(d)
}

fn command_columns<'py>(py: Python<'py>, f: &[DriveCommand]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("sequence", column(py, f, |c| c.sequence))?;
    d.set_item("reply_to", column(py, f, |c| c.reply_to))?;
    d.set_item("timestamp_ns", column(py, f, |c| c.timestamp_ns))?;
    d.set_item("enable", column(py, f, |c| c.enable))?;
    d.set_item("force", matrix(py, f, |c| c.force)?)?;
    d.set_item("mode", matrix(py, f, |c| c.mode)?)?;
    Ok(d)
}

fn timeout_of(seconds: Option<f64>) -> PyResult<Option<Duration>> {
    seconds
        .map(|s| {
            Duration::try_from_secs_f64(s).map_err(|_| {
                PyValueError::new_err(format!(
                    "timeout must be a finite number of seconds >= 0, got {s}"
                ))
            })
        })
        .transpose()
}

/// A live connection to a running ``pm-daemon`` (issue 13): watch every
/// cycle, and steer what is safe to steer.
///
/// ``Live(prefix, domain=None, capacity=10000)`` subscribes to the daemon's
/// services ``pm/<prefix>/{cycle,feedback,command,status}`` in the iceoryx2
/// domain ``domain`` (None: iceoryx2's default) and starts a background
/// thread (no GIL) that keeps the last ``capacity`` frames of each in a
/// ring buffer (the status: at most 1024). The daemon never waits for this
/// reader: frames a stalled reader did not take are overwritten, and
/// counted in ``counts()``.
///
/// Steering (``send_reference``, ``set_parameters``, ``enable``,
/// ``clear_fault``, ``stop``) opens the steering services on first use;
/// only one client per prefix may steer. Use as a context manager, or call
/// ``close()``.
///
/// Raises:
///     LiveError: the prefix or domain is invalid, or the services cannot
///         be opened.
#[pyclass(module = "pmech", name = "Live")]
pub(crate) struct PyLive {
    prefix: String,
    domain: Option<String>,
    capacity: usize,
    shared: Arc<Shared>,
    drain: Mutex<Option<JoinHandle<()>>>,
    steering: Mutex<Option<Steering>>,
}

impl PyLive {
    fn check_open(&self) -> PyResult<()> {
        let rings = self.shared.lock();
        if rings.stopped {
            return Err(LiveError::new_err(rings.error.clone().map_or_else(
                || "the connection is closed".to_owned(),
                |e| format!("the connection failed: {e}"),
            )));
        }
        Ok(())
    }

    fn wait(
        &self,
        py: Python<'_>,
        timeout: Option<Duration>,
        ready: impl FnMut(&Rings) -> Option<u64> + Send,
    ) -> PyResult<Option<u64>> {
        self.check_open()?;
        let shared = Arc::clone(&self.shared);
        py.detach(move || shared.wait_for(timeout, ready))
            .map_err(LiveError::new_err)
    }

    /// `f` of the current (or last) reference stream's state (of a
    /// default one before any stream).
    fn stream_state<R>(&self, f: impl FnOnce(&StreamState) -> R) -> R {
        let guard = self
            .steering
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        match guard.as_ref() {
            Some(s) => f(&lock_stream(&s.stream)),
            None => f(&StreamState::default()),
        }
    }

    /// The steering thread, started on first use.
    fn steering(&self, py: Python<'_>) -> PyResult<MutexGuard<'_, Option<Steering>>> {
        self.check_open()?;
        let mut guard = self
            .steering
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if guard.is_some() {
            return Ok(guard);
        }
        let (jobs, rx) = std::sync::mpsc::channel();
        let (ready, opened) = std::sync::mpsc::sync_channel(1);
        let stream = Arc::new(Mutex::new(StreamState::default()));
        let shared = Arc::clone(&self.shared);
        let thread_stream = Arc::clone(&stream);
        let prefix = self.prefix.clone();
        let domain = self.domain.clone();
        let base = monotonic_ns();
        let thread = std::thread::Builder::new()
            .name("pmech-live-steer".into())
            .spawn(move || {
                let opened = create_node("pmech-steer", domain.as_deref()).and_then(|(n, _)| {
                    let ports = SteeringPorts::open(&n, &prefix)?;
                    Ok((n, ports))
                });
                match opened {
                    Ok((_node, ports)) => {
                        let _ = ready.send(Ok(()));
                        steer(&shared, &thread_stream, &ports, &rx, base);
                    }
                    Err(e) => {
                        let _ = ready.send(Err(e));
                    }
                }
            })
            .map_err(|e| LiveError::new_err(format!("cannot start the steering thread: {e}")))?;
        let outcome = py.detach(move || opened.recv());
        match outcome {
            Ok(Ok(())) => {
                *guard = Some(Steering {
                    jobs,
                    thread: Some(thread),
                    stream,
                    parameter_sequence: base,
                });
                Ok(guard)
            }
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(LiveError::new_err(format!(
                    "cannot steer pm/{}: {e} (only one steering client per prefix: another \
                     pmech.Live that steers, or a planner, holds the steering services)",
                    self.prefix
                )))
            }
            Err(_) => {
                let _ = thread.join();
                Err(LiveError::new_err("the steering thread stopped"))
            }
        }
    }

    fn request(&self, py: Python<'_>, kind: u32, timeout: Option<f64>) -> PyResult<()> {
        let timeout = timeout_of(timeout)?;
        let guard = self.steering(py)?;
        let Some(steering) = guard.as_ref() else {
            return Err(LiveError::new_err("the steering thread stopped"));
        };
        let (reply, answer) = std::sync::mpsc::sync_channel(1);
        steering
            .jobs
            .send(Job::Request(kind, reply))
            .map_err(|_| LiveError::new_err("the steering thread stopped"))?;
        drop(guard);
        let sequence = py
            .detach(move || answer.recv())
            .map_err(|_| LiveError::new_err("the steering thread stopped"))?
            .map_err(|e| LiveError::new_err(format!("cannot send the request: {e}")))?;
        let handled = self.wait(py, timeout, move |rings| {
            rings
                .status
                .newest()
                .filter(|s| s.request_sequence >= sequence)
                .map(|s| s.request_sequence)
        })?;
        if handled.is_none() {
            return Err(LiveError::new_err(format!(
                "no status answered request {sequence} within the timeout"
            )));
        }
        let status = self.shared.lock().status.newest();
        if let Some(r) = status.map(|s| s.request_rejection)
            && r.sequence == sequence
            && r.reason != 0
        {
            return Err(rejected(py, "request", &r, None, RequestRejected::new_err));
        }
        Ok(())
    }
}

/// `name` as a finite float.
fn finite(name: &str, value: f64) -> PyResult<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be finite, got {value}"
        )))
    }
}

fn finite_all<const N: usize>(name: &str, values: [f64; N]) -> PyResult<[f64; N]> {
    for v in values {
        finite(name, v)?;
    }
    Ok(values)
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> [[f64; C]; R] {
    core::array::from_fn(|r| core::array::from_fn(|c| m[(r, c)]))
}

/// `set_parameters`' `friction`: not given (the group is not sent), `None`
/// (the feed-forward off) or an array (on with these values).
enum FrictionArg<'py> {
    NotGiven,
    Off,
    On(Bound<'py, PyAny>),
}

impl<'a, 'py> FromPyObject<'a, 'py> for FrictionArg<'py> {
    type Error = PyErr;

    fn extract(obj: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        Ok(if obj.is_none() {
            Self::Off
        } else {
            Self::On(obj.to_owned())
        })
    }
}

#[pymethods]
impl PyLive {
    #[new]
    #[pyo3(signature = (prefix, *, domain=None, capacity=10_000))]
    fn new(py: Python<'_>, prefix: &str, domain: Option<&str>, capacity: usize) -> PyResult<Self> {
        if !pm_daemon::config::valid_prefix(prefix) {
            return Err(LiveError::new_err(format!(
                "prefix {prefix:?} is not a valid service prefix"
            )));
        }
        if let Some(d) = domain
            && !(pm_daemon::config::valid_prefix(d) && d.len() <= 32)
        {
            return Err(LiveError::new_err(format!(
                "domain {d:?} is not a valid iceoryx2 domain (at most 32 characters of a prefix)"
            )));
        }
        if !(1..=MAX_CAPACITY).contains(&capacity) {
            return Err(PyValueError::new_err(format!(
                "capacity must be 1..={MAX_CAPACITY}, got {capacity}"
            )));
        }
        let shared = Arc::new(Shared {
            rings: Mutex::new(Rings {
                cycle: Ring::new(capacity),
                feedback: Ring::new(capacity),
                command: Ring::new(capacity),
                status: Ring::new(capacity.min(STATUS_CAPACITY)),
                error: None,
                stopped: false,
            }),
            changed: Condvar::new(),
            stop: core::sync::atomic::AtomicBool::new(false),
        });
        let (ready, opened) = std::sync::mpsc::sync_channel(1);
        let thread_shared = Arc::clone(&shared);
        let thread_prefix = prefix.to_owned();
        let thread_domain = domain.map(str::to_owned);
        let thread = std::thread::Builder::new()
            .name("pmech-live-drain".into())
            .spawn(move || {
                drain(
                    &thread_shared,
                    &thread_prefix,
                    thread_domain.as_deref(),
                    &ready,
                );
            })
            .map_err(|e| LiveError::new_err(format!("cannot start the drain thread: {e}")))?;
        match py.detach(move || opened.recv()) {
            Ok(Ok(())) => Ok(Self {
                prefix: prefix.to_owned(),
                domain: domain.map(str::to_owned),
                capacity,
                shared,
                drain: Mutex::new(Some(thread)),
                steering: Mutex::new(None),
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(LiveError::new_err(format!(
                    "cannot connect to pm/{prefix}: {e}"
                )))
            }
            Err(_) => {
                let _ = thread.join();
                Err(LiveError::new_err("the drain thread stopped"))
            }
        }
    }

    /// The service prefix (``pm/<prefix>/...``).
    #[getter]
    fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The iceoryx2 domain (None: the default).
    #[getter]
    fn domain(&self) -> Option<&str> {
        self.domain.as_deref()
    }

    /// Frames each ring holds at most. (After ``close()``, ``latest`` still
    /// returns what the rings held; the waiting calls raise LiveError.)
    #[getter]
    fn capacity(&self) -> usize {
        self.capacity
    }

    /// Whether the connection is closed (by ``close()`` or a failure).
    #[getter]
    fn closed(&self) -> bool {
        self.shared.lock().stopped
    }

    /// The newest ``n`` frames (all held if None) of one stream as a dict
    /// of numpy arrays, oldest first, one row per frame.
    ///
    /// ``source="cycle"`` (the daemon's CycleFrame, one per loop cycle):
    /// ``sequence`` (the cycle number), ``timestamp_ns``, ``state`` (wire
    /// code, ``Live.state_name``), ``t``, ``feedback_sequence``,
    /// ``command_sequence``, ``parameter_sequence``, ``lengths``, ``rates``,
    /// ``measured_force``, ``command_force``, ``reference_lengths`` (n, 4),
    /// ``reference_position``, ``reference_velocity``,
    /// ``reference_acceleration``, ``task`` (n, 3), ``jitter_ns`` (signed),
    /// ``compute_ns``, ``latency_ns`` (a watchdog wake-up without feedback
    /// has ``feedback_sequence`` 0 and NaN measurements), ``estimates``
    /// (n, 34: the adaptive law's θ̂ in ``pmech.structured_parameters``'
    /// layout, NaN with another law), ``commanded`` (1 if the cycle sent a
    /// command; 0: a wake-up without feedback, whose ``command_force`` is
    /// zero), ``reason`` (the stop reason's wire code once stopped, else
    /// 0), and the controller's ``task_rate`` (n, 3), ``desired_force``
    /// (n, 4: τ_d), ``gains`` (n, 9: the BP networks' Kp, Ki, Kd of z, α,
    /// β; zero with another law), ``friction_feed_forward``,
    /// ``drive_lead`` (n, 4) and ``disturbance`` (n, 3), NaN in a cycle
    /// without a control step. ``"feedback"`` (DriveFeedback):
    /// ``sequence``, ``timestamp_ns``, ``period_ns``, ``command_sequence``,
    /// ``commands_missed``, ``commands_rejected``, ``lengths``, ``rates``,
    /// ``force``, ``status`` (n, 4). ``"command"`` (DriveCommand):
    /// ``sequence``, ``reply_to``, ``timestamp_ns``, ``enable``, ``force``,
    /// ``mode`` (n, 4).
    #[pyo3(signature = (n=None, source="cycle"))]
    fn latest<'py>(
        &self,
        py: Python<'py>,
        n: Option<usize>,
        source: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let shared = Arc::clone(&self.shared);
        match source {
            "cycle" => {
                let f = py.detach(|| shared.lock().cycle.last(n));
                cycle_columns(py, &f)
            }
            "feedback" => {
                let f = py.detach(|| shared.lock().feedback.last(n));
                feedback_columns(py, &f)
            }
            "command" => {
                let f = py.detach(|| shared.lock().command.last(n));
                command_columns(py, &f)
            }
            other => Err(PyValueError::new_err(format!(
                "source must be \"cycle\", \"feedback\" or \"command\", got {other:?}"
            ))),
        }
    }

    /// Frames received and lost per stream: ``{"cycle": {"received": ...,
    /// "lost": ...}, "feedback": ..., "command": ..., "status": ...}``.
    /// ``lost`` counts sequence gaps: frames the publisher sent that this
    /// connection never saw (its drain thread fell more than a subscriber
    /// buffer behind). Frames overwritten in the ring are not lost.
    fn counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let rings = self.shared.lock();
        let entries = [
            ("cycle", rings.cycle.written, rings.cycle.lost),
            ("feedback", rings.feedback.written, rings.feedback.lost),
            ("command", rings.command.written, rings.command.lost),
            ("status", rings.status.written, rings.status.lost),
        ];
        drop(rings);
        for (name, received, lost) in entries {
            let e = PyDict::new(py);
            e.set_item("received", received)?;
            e.set_item("lost", lost)?;
            d.set_item(name, e)?;
        }
        Ok(d)
    }

    /// The daemon's latest status as a dict: ``state`` and ``reason``
    /// (names), ``cycles``, ``overruns``, ``jitter_ns`` / ``compute_ns`` /
    /// ``latency_ns`` (p50, p99, max), ``rejected`` (per counter name),
    /// ``reference_accepted`` / ``reference_rejected`` / ``reference_lost``
    /// (samples the buffer dropped, from sequence gaps), ``relay_dropped``
    /// / ``steering_dropped`` (frames the daemon's relay queues could not
    /// take, out and in), the latched
    /// rejections ``reference_rejection``, ``parameter_rejection``,
    /// ``request_rejection`` (dicts: ``sequence``, ``reason`` — the
    /// daemon's RejectionReason name or None —, ``index``, ``value``,
    /// ``limit``), ``parameter_sequence`` / ``parameter_cycle``,
    /// ``request_sequence``, and the rest of DaemonStatus. Waits up to
    /// ``timeout`` s for the first status (the service keeps the latest one
    /// for a new subscriber, so it is normally there at once).
    ///
    /// Raises:
    ///     LiveError: no status within ``timeout``, or the connection is
    ///         closed.
    #[pyo3(signature = (timeout=2.0))]
    fn status<'py>(&self, py: Python<'py>, timeout: Option<f64>) -> PyResult<Bound<'py, PyDict>> {
        let timeout = timeout_of(timeout)?;
        self.wait(py, timeout, |r| r.status.newest().map(|s| s.sequence))?;
        match self.shared.lock().status.newest() {
            Some(s) => status_dict(py, &s),
            None => Err(LiveError::new_err(format!(
                "no status on pm/{}/status within the timeout (is the daemon running?)",
                self.prefix
            ))),
        }
    }

    /// Waits (GIL released) until a status newer than sequence ``after``
    /// arrives and returns it (as ``status()``).
    ///
    /// Raises:
    ///     LiveError: none within ``timeout``.
    #[pyo3(signature = (after, timeout=2.0))]
    fn next_status<'py>(
        &self,
        py: Python<'py>,
        after: u64,
        timeout: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let timeout = timeout_of(timeout)?;
        let got = self.wait(py, timeout, move |r| {
            r.status
                .newest()
                .filter(|s| s.sequence > after)
                .map(|s| s.sequence)
        })?;
        match got.and_then(|_| self.shared.lock().status.newest()) {
            Some(s) => status_dict(py, &s),
            None => Err(LiveError::new_err(format!(
                "no status after sequence {after} within the timeout"
            ))),
        }
    }

    /// An iterator over new cycle frames: each step waits (GIL released) up
    /// to ``timeout`` s for frames newer than the previous step's and
    /// returns all of them as one batch (a dict of arrays as ``latest``,
    /// at least one row). It stops when no frame came within ``timeout`` or
    /// the connection closes. The first batch starts with the frames that
    /// arrive after the call (``from_start=True``: with the oldest held).
    /// Frames overwritten before a slow loop got to them are counted in the
    /// iterator's ``skipped``.
    #[pyo3(signature = (timeout=1.0, *, from_start=false))]
    fn frames(&self, timeout: f64, from_start: bool) -> PyResult<PyLiveFrames> {
        let timeout = timeout_of(Some(timeout))?.unwrap_or_default();
        let rings = self.shared.lock();
        let cursor = if from_start {
            rings.cycle.first()
        } else {
            rings.cycle.written
        };
        drop(rings);
        Ok(PyLiveFrames {
            shared: Arc::clone(&self.shared),
            cursor,
            timeout,
            skipped: 0,
        })
    }

    /// Streams a reference trajectory to the daemon (``[reference] source =
    /// "external"``) from a Rust thread: ``position`` (n, 3) ``X_d`` at the
    /// times ``t`` (n,) (s, strictly increasing; only differences matter),
    /// ``velocity`` / ``acceleration`` (n, 3) (None: finite differences of
    /// ``position`` / of the velocity over ``t``). The stream starts at
    /// once and sends one sample per period of ``rate`` Hz (None: the
    /// drives' period from the feedback), linearly interpolated between
    /// the given samples, the last sample last (the daemon then holds it).
    /// Returns the sequence of the stream's first frame; it runs in the
    /// background (``wait_reference``). A new call replaces a running
    /// stream.
    ///
    /// The daemon checks every sample and is the authority; it reports a
    /// refusal on its status, and the stream stops at the first.
    ///
    /// Raises:
    ///     ValueError: wrong shapes, fewer than one sample, ``t`` not
    ///         increasing, a rate that is not positive.
    ///     ReferenceRejected: a sample is not finite (checked here, reason
    ///         'not-finite', nothing sent).
    ///     LiveError: steering is held by another client, no feedback
    ///         within 2 s to take the period from.
    #[pyo3(signature = (t, position, velocity=None, acceleration=None, *, rate=None))]
    fn send_reference(
        &self,
        py: Python<'_>,
        t: &Bound<'_, PyAny>,
        position: &Bound<'_, PyAny>,
        velocity: Option<&Bound<'_, PyAny>>,
        acceleration: Option<&Bound<'_, PyAny>>,
        rate: Option<f64>,
    ) -> PyResult<u64> {
        let pos = read::<3, 1>("position", position)?;
        if !pos.batched || pos.items.is_empty() {
            return Err(PyValueError::new_err(
                "position must have shape (n, 3) with n >= 1",
            ));
        }
        let times = read_scalars("t", t, "position", &pos)?;
        let to_rows = |b: &[nalgebra::SVector<f64, 3>]| -> Vec<[f64; 3]> {
            b.iter().map(|v| [v[0], v[1], v[2]]).collect()
        };
        let position = to_rows(&pos.items);
        let given =
            |name: &str, obj: Option<&Bound<'_, PyAny>>| -> PyResult<Option<Vec<[f64; 3]>>> {
                obj.map(|o| {
                    crate::array::read_like::<3, 1, _>(name, o, "position", &pos)
                        .map(|b| to_rows(&b.items))
                })
                .transpose()
            };
        let velocity = given("velocity", velocity)?;
        let acceleration = given("acceleration", acceleration)?;
        for (i, w) in times.windows(2).enumerate() {
            if !(w[1] > w[0]) {
                return Err(PyValueError::new_err(format!(
                    "t must be strictly increasing: t[{}] = {} is not after t[{i}] = {}",
                    i + 1,
                    w[1],
                    w[0]
                )));
            }
        }
        // Non-finite samples: refused here with the daemon's reason name.
        // Index as the daemon's: field·3 + coordinate (position 0–2,
        // velocity 3–5, acceleration 6–8).
        let check = |name: &str, field: usize, values: &[[f64; 3]]| -> PyResult<()> {
            for (i, row) in values.iter().enumerate() {
                if let Some(c) = row.iter().position(|v| !v.is_finite()) {
                    let r = Rejection {
                        sequence: 0,
                        reason: RejectionReason::NotFinite as u32,
                        index: u32::try_from(field * 3 + c).unwrap_or(0),
                        value: row[c],
                        limit: f64::NAN,
                    };
                    return Err(rejected(
                        py,
                        &format!("{name}[{i}] of the reference (checked locally, nothing sent):"),
                        &r,
                        times.get(i).copied(),
                        ReferenceRejected::new_err,
                    ));
                }
            }
            Ok(())
        };
        if let Some(i) = times.iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "t must be finite, t[{i}] = {}",
                times[i]
            )));
        }
        check("position", 0, &position)?;
        let velocity = velocity.unwrap_or_else(|| derivative(&times, &position));
        check("velocity", 1, &velocity)?;
        let acceleration = acceleration.unwrap_or_else(|| derivative(&times, &velocity));
        check("acceleration", 2, &acceleration)?;
        // Steering first: a busy prefix is the error to report.
        drop(self.steering(py)?);
        let period_ns = match rate {
            Some(r) if r.is_finite() && r > 0.0 && r <= 1e6 => (1e9 / r).round() as u64,
            Some(r) => {
                return Err(PyValueError::new_err(format!(
                    "rate must be in (0, 1e6] Hz, got {r}"
                )));
            }
            None => {
                // A fresh connection may not have its first feedback frame yet.
                let period = self.wait(py, Some(Duration::from_secs(2)), |r| {
                    r.feedback.newest().map(|f| f.period_ns).filter(|p| *p > 0)
                })?;
                period.ok_or_else(|| {
                    LiveError::new_err(
                        "no feedback frame within 2 s to take the drives' period from: pass rate=",
                    )
                })?
            }
        };
        let trajectory = Trajectory {
            t: times,
            position,
            velocity,
            acceleration,
            period_ns,
        };
        let guard = self.steering(py)?;
        let Some(steering) = guard.as_ref() else {
            return Err(LiveError::new_err("the steering thread stopped"));
        };
        let (reply, answer) = std::sync::mpsc::sync_channel(1);
        steering
            .jobs
            .send(Job::Reference(trajectory, reply))
            .map_err(|_| LiveError::new_err("the steering thread stopped"))?;
        drop(guard);
        py.detach(move || answer.recv())
            .map_err(|_| LiveError::new_err("the steering thread stopped"))
    }

    /// Waits until the reference stream has been sent and the daemon's
    /// status covers its last sample, and returns the number of samples
    /// sent. The daemon's verdict is final: a refused sample raises.
    ///
    /// Raises:
    ///     ReferenceRejected: the daemon refused a sample of the stream
    ///         (attributes reason, index, value, limit, sequence, t).
    ///     LiveError: no stream was sent, a send failed, or the timeout
    ///         passed first.
    #[pyo3(signature = (timeout=None))]
    fn wait_reference(&self, py: Python<'_>, timeout: Option<f64>) -> PyResult<u64> {
        let timeout = timeout_of(timeout)?;
        let stream = {
            let guard = self
                .steering
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            match guard.as_ref() {
                Some(s) => Arc::clone(&s.stream),
                None => return Err(LiveError::new_err("no reference stream was sent")),
            }
        };
        let until = timeout.map(|t| Instant::now() + t);
        let left = || until.map(|u| u.saturating_duration_since(Instant::now()));
        // 1. The stream finishes (or stops at a refusal).
        loop {
            let s = lock_stream(&stream);
            if !s.active {
                break;
            }
            drop(s);
            if left().is_some_and(|d| d.is_zero()) {
                return Err(LiveError::new_err(
                    "the reference stream did not finish within the timeout",
                ));
            }
            py.detach(|| std::thread::sleep(Duration::from_millis(5)));
            py.check_signals()?;
        }
        let end_ns = {
            let s = lock_stream(&stream);
            if let Some(e) = &s.error {
                return Err(LiveError::new_err(format!(
                    "sending the reference failed: {e}"
                )));
            }
            if s.first_sequence == 0 {
                return Err(LiveError::new_err("no reference stream was sent"));
            }
            s.end_ns
        };
        // 2. A status made after the last sample (the daemon has seen it).
        let rejected_early = lock_stream(&stream).rejection;
        if rejected_early.is_none() {
            let stream_w = Arc::clone(&stream);
            let got = self.wait(py, left().or(Some(Duration::from_secs(5))), move |r| {
                let st = r.status.newest()?;
                let s = lock_stream(&stream_w);
                (s.owns(&st.reference_rejection) || st.timestamp_ns > end_ns).then_some(st.sequence)
            })?;
            if got.is_none() {
                return Err(LiveError::new_err(
                    "no daemon status after the end of the reference stream within the timeout",
                ));
            }
        }
        let rings = self.shared.lock();
        let s = lock_stream(&stream);
        // The streaming thread's is already the first: statuses come in
        // the order the daemon refused the samples.
        let refusal = rejected_early.or_else(|| s.first_refusal(&rings.status));
        drop(rings);
        if let Some(r) = refusal {
            return Err(rejected(
                py,
                "reference sample",
                &r,
                Some(s.time_of(r.sequence)),
                ReferenceRejected::new_err,
            ));
        }
        Ok(s.sent)
    }

    /// Whether a reference stream is being sent.
    #[getter]
    fn reference_active(&self) -> bool {
        self.stream_state(|s| s.active)
    }

    /// Samples of the current (or last) reference stream that were not
    /// sent because the streaming thread woke more than a period after
    /// their time (a stalled client, a starved machine): it sends the
    /// sample due now instead of a burst of stale ones. Samples sent plus
    /// skipped is the stream's length until it finished or was refused.
    #[getter]
    fn reference_skipped(&self) -> u64 {
        self.stream_state(|s| s.skipped)
    }

    /// Sends one parameter update (pm-daemon's ParameterUpdate) with the
    /// groups of the arguments given, and returns its sequence. Groups:
    /// ``force_kv`` + ``force_ki`` (the force law of limb 4; both),
    /// ``pid_gains`` (3, 3) (joint PID, rows limbs 1–3: Kp, Ki, Kd),
    /// ``learning_rate`` + ``amplification`` (3, 3) (the BP network; both),
    /// ``force_bounds`` (2, 4) (rows min, max per limb; all zero: minimum
    /// norm), ``force_limit`` (4,), ``friction`` (the friction feed-forward:
    /// a (4, 3) array, rows limbs 1–4, columns viscous c_v (N·s/m), Coulomb
    /// F_c (N), offset f_0 (N), with ``friction_smoothing`` v_s (m/s,
    /// default 1 mm/s) and ``friction_measured_weight`` w (0–1, default 0),
    /// as ``HybridConfig.friction``; or None to switch it off),
    /// ``feed_override`` (%, 0–150: a part program's feed override, applied
    /// along the path within the planner's limits; refused with 'no-path'
    /// without one). The daemon
    /// validates the whole update with the controller's own checks and
    /// applies it at a cycle boundary or refuses all of it
    /// (``wait_parameters``).
    ///
    /// Raises:
    ///     ValueError: no group given, half a group, wrong shapes, a value
    ///         that is not finite, ``friction_smoothing`` or
    ///         ``friction_measured_weight`` without a ``friction`` array.
    ///     LiveError: steering is held by another client.
    #[pyo3(signature = (*, force_kv=None, force_ki=None, pid_gains=None, learning_rate=None,
                        amplification=None, force_bounds=None, force_limit=None,
                        friction=FrictionArg::NotGiven, friction_smoothing=None,
                        friction_measured_weight=None, feed_override=None))]
    #[allow(clippy::too_many_arguments, reason = "one keyword per parameter")]
    fn set_parameters(
        &self,
        py: Python<'_>,
        force_kv: Option<f64>,
        force_ki: Option<f64>,
        pid_gains: Option<&Bound<'_, PyAny>>,
        learning_rate: Option<f64>,
        amplification: Option<&Bound<'_, PyAny>>,
        force_bounds: Option<&Bound<'_, PyAny>>,
        force_limit: Option<&Bound<'_, PyAny>>,
        friction: FrictionArg<'_>,
        friction_smoothing: Option<f64>,
        friction_measured_weight: Option<f64>,
        feed_override: Option<f64>,
    ) -> PyResult<u64> {
        let mut update = ParameterUpdate::new(0, 0, 0);
        match (force_kv, force_ki) {
            (Some(kv), Some(ki)) => {
                update.force_kv = finite("force_kv", kv)?;
                update.force_ki = finite("force_ki", ki)?;
                update.groups |= PARAM_FORCE_LAW;
            }
            (None, None) => {}
            _ => {
                return Err(PyValueError::new_err(
                    "force_kv and force_ki form one group: give both",
                ));
            }
        }
        if let Some(g) = pid_gains {
            let m = read_one::<3, 3>("pid_gains", g)?;
            for r in rows(&m) {
                finite_all("pid_gains", r)?;
            }
            update.pid_gains = rows(&m);
            update.groups |= PARAM_PID_GAINS;
        }
        match (learning_rate, amplification) {
            (Some(eta), Some(a)) => {
                update.learning_rate = finite("learning_rate", eta)?;
                let m = read_one::<3, 3>("amplification", a)?;
                for r in rows(&m) {
                    finite_all("amplification", r)?;
                }
                update.amplification = rows(&m);
                update.groups |= PARAM_BP_NETWORK;
            }
            (None, None) => {}
            _ => {
                return Err(PyValueError::new_err(
                    "learning_rate and amplification form one group: give both",
                ));
            }
        }
        if let Some(b) = force_bounds {
            let m = read_one::<2, 4>("force_bounds", b)?;
            let [min, max] = rows(&m);
            update.force_min = finite_all("force_bounds", min)?;
            update.force_max = finite_all("force_bounds", max)?;
            update.groups |= PARAM_DISTRIBUTION;
        }
        if let Some(l) = force_limit {
            let m = read_one::<4, 1>("force_limit", l)?;
            update.force_limit = finite_all("force_limit", [m[0], m[1], m[2], m[3]])?;
            update.groups |= PARAM_FORCE_LIMIT;
        }
        let settings = friction_smoothing.is_some() || friction_measured_weight.is_some();
        match friction {
            FrictionArg::On(f) => {
                let m = read_one::<4, 3>("friction", &f)?;
                for r in rows(&m) {
                    finite_all("friction", r)?;
                }
                let defaults = FrictionCompensation::new(Default::default());
                update.friction = rows(&m);
                update.friction_smoothing = finite(
                    "friction_smoothing",
                    friction_smoothing.unwrap_or(defaults.smoothing_velocity),
                )?;
                update.friction_measured_weight = finite(
                    "friction_measured_weight",
                    friction_measured_weight.unwrap_or(defaults.measured_weight),
                )?;
                update.friction_enabled = 1;
                update.groups |= PARAM_FRICTION;
            }
            _ if settings => {
                return Err(PyValueError::new_err(
                    "friction_smoothing and friction_measured_weight configure the friction \
                     feed-forward: give them with a friction array",
                ));
            }
            FrictionArg::Off => update.groups |= PARAM_FRICTION,
            FrictionArg::NotGiven => {}
        }
        if let Some(percent) = feed_override {
            update.feed_override = finite("feed_override", percent)?;
            update.groups |= PARAM_FEED_OVERRIDE;
        }
        if update.groups == 0 {
            return Err(PyValueError::new_err(
                "set_parameters needs at least one group",
            ));
        }
        let mut guard = self.steering(py)?;
        let Some(steering) = guard.as_mut() else {
            return Err(LiveError::new_err("the steering thread stopped"));
        };
        steering.parameter_sequence += 1;
        update.sequence = steering.parameter_sequence;
        let (reply, answer) = std::sync::mpsc::sync_channel(1);
        steering
            .jobs
            .send(Job::Parameters(Box::new(update), reply))
            .map_err(|_| LiveError::new_err("the steering thread stopped"))?;
        drop(guard);
        py.detach(move || answer.recv())
            .map_err(|_| LiveError::new_err("the steering thread stopped"))?
            .map_err(|e| LiveError::new_err(format!("cannot send the parameters: {e}")))?;
        Ok(update.sequence)
    }

    /// Waits until the daemon has applied parameter update ``sequence`` and
    /// returns the cycle at whose start it took effect (the status'
    /// ``parameter_cycle``).
    ///
    /// Raises:
    ///     ParameterRejected: the daemon refused it (attributes reason,
    ///         index = the group bit, value, limit, sequence).
    ///     LiveError: no answer within ``timeout``.
    #[pyo3(signature = (sequence, timeout=5.0))]
    fn wait_parameters(
        &self,
        py: Python<'_>,
        sequence: u64,
        timeout: Option<f64>,
    ) -> PyResult<u64> {
        let timeout = timeout_of(timeout)?;
        let got = self.wait(py, timeout, move |r| {
            let st = r.status.newest()?;
            (st.parameter_sequence >= sequence || st.parameter_rejection.sequence == sequence)
                .then_some(st.sequence)
        })?;
        let status = got.and_then(|_| self.shared.lock().status.newest());
        let Some(st) = status else {
            return Err(LiveError::new_err(format!(
                "no status answered parameter update {sequence} within the timeout"
            )));
        };
        if st.parameter_rejection.sequence == sequence && st.parameter_rejection.reason != 0 {
            return Err(rejected(
                py,
                "parameter update",
                &st.parameter_rejection,
                None,
                ParameterRejected::new_err,
            ));
        }
        if st.parameter_sequence != sequence {
            return Err(LiveError::new_err(format!(
                "parameter update {sequence} was superseded by {}",
                st.parameter_sequence
            )));
        }
        Ok(st.parameter_cycle)
    }

    /// Asks the daemon to enable the drives (leave Ready for Running;
    /// ``[remote] start = "on-request"``), and waits for its answer.
    ///
    /// Raises:
    ///     RequestRejected: refused: 'not-allowed' (``[remote]
    ///         allow_enable = false``) or 'wrong-state'.
    ///     LiveError: no answer within ``timeout``.
    #[pyo3(signature = (timeout=5.0))]
    fn enable(&self, py: Python<'_>, timeout: Option<f64>) -> PyResult<()> {
        self.request(py, REQUEST_ENABLE, timeout)
    }

    /// Asks the daemon to clear a latched SafeStop or Fault (back to
    /// Ready), and waits for its answer.
    ///
    /// Raises:
    ///     RequestRejected: 'not-allowed' (``[remote] allow_clear_fault =
    ///         false``) or 'wrong-state'.
    ///     LiveError: no answer within ``timeout``.
    #[pyo3(signature = (timeout=5.0))]
    fn clear_fault(&self, py: Python<'_>, timeout: Option<f64>) -> PyResult<()> {
        self.request(py, REQUEST_CLEAR_FAULT, timeout)
    }

    /// Asks the daemon to stop (SafeStop; always allowed), and waits for
    /// its answer.
    ///
    /// Raises:
    ///     RequestRejected: refused (e.g. 'wrong-state').
    ///     LiveError: no answer within ``timeout``.
    #[pyo3(signature = (timeout=5.0))]
    fn stop(&self, py: Python<'_>, timeout: Option<f64>) -> PyResult<()> {
        self.request(py, REQUEST_STOP, timeout)
    }

    /// Feed hold: asks the daemon to stop a part program's motion on the
    /// path (jerk-limited, the drives stay enabled) and hold there, and
    /// waits for its answer.
    ///
    /// Raises:
    ///     RequestRejected: 'no-path' (the reference is not a part
    ///         program).
    ///     LiveError: no answer within ``timeout``.
    #[pyo3(signature = (timeout=5.0))]
    fn feed_hold(&self, py: Python<'_>, timeout: Option<f64>) -> PyResult<()> {
        self.request(py, REQUEST_FEED_HOLD, timeout)
    }

    /// Resumes a part program from a feed hold, and waits for the answer.
    ///
    /// Raises:
    ///     RequestRejected: 'no-path'.
    ///     LiveError: no answer within ``timeout``.
    #[pyo3(signature = (timeout=5.0))]
    fn feed_resume(&self, py: Python<'_>, timeout: Option<f64>) -> PyResult<()> {
        self.request(py, REQUEST_FEED_RESUME, timeout)
    }

    /// The name of a state wire code (as in ``latest()["state"]``).
    #[staticmethod]
    fn state_name(code: u32) -> &'static str {
        state_name(code)
    }

    /// Stops the threads and closes the services (idempotent). The daemon
    /// goes on.
    fn close(&self, py: Python<'_>) {
        let steering = self
            .steering
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        let drain = self
            .drain
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        let shared = Arc::clone(&self.shared);
        py.detach(move || {
            if let Some(mut s) = steering {
                drop(s.jobs);
                if let Some(t) = s.thread.take() {
                    let _ = t.join();
                }
            }
            shared
                .stop
                .store(true, core::sync::atomic::Ordering::Relaxed);
            if let Some(t) = drain {
                let _ = t.join();
            }
        });
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&self, py: Python<'_>, _args: &Bound<'_, PyTuple>) -> bool {
        self.close(py);
        false
    }

    fn __repr__(&self) -> String {
        format!(
            "Live(prefix={:?}, domain={:?}, capacity={}, closed={})",
            self.prefix,
            self.domain,
            self.capacity,
            self.closed()
        )
    }
}

impl Drop for PyLive {
    fn drop(&mut self) {
        if let Some(mut s) = self
            .steering
            .get_mut()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take()
        {
            drop(s.jobs);
            if let Some(t) = s.thread.take() {
                let _ = t.join();
            }
        }
        self.shared
            .stop
            .store(true, core::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self
            .drain
            .get_mut()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take()
        {
            let _ = t.join();
        }
    }
}

/// Iterator over new cycle frames (``Live.frames``): each item is a batch,
/// a dict of arrays as ``Live.latest()``.
#[pyclass(module = "pmech", name = "LiveFrames")]
pub(crate) struct PyLiveFrames {
    shared: Arc<Shared>,
    cursor: u64,
    timeout: Duration,
    skipped: u64,
}

#[pymethods]
impl PyLiveFrames {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let shared = Arc::clone(&self.shared);
        let cursor = self.cursor;
        let timeout = self.timeout;
        let got = py.detach(move || {
            // A closed connection ends the iteration like a timeout.
            shared
                .wait_for(Some(timeout), |r| {
                    (r.cycle.written > cursor).then(|| r.cycle.since(cursor))
                })
                .ok()
                .flatten()
        });
        let Some((frames, skipped)) = got else {
            return Ok(None);
        };
        self.skipped += skipped;
        self.cursor += skipped + frames.len() as u64;
        cycle_columns(py, &frames).map(Some)
    }

    /// Frames overwritten in the ring before this iterator took them.
    #[getter]
    fn skipped(&self) -> u64 {
        self.skipped
    }
}

/// Adds ``Live``, ``LiveFrames`` and the live exceptions.
/// The daemon's wire frames as a client in another language mirrors them
/// (pm_daemon::frames::wire_layouts): one dict per frame with ``name``
/// (``"CycleFrame"``), ``type_name`` (iceoryx2's, ``"pm::CycleFrame::v2"``),
/// ``size``, ``alignment`` (bytes) and ``fields``, a list of ``(name,
/// offset)`` in declaration order. docs/clients.md's ctypes mirrors are
/// tested against it.
#[pyfunction]
fn wire_layouts(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    pm_daemon::frames::wire_layouts()
        .iter()
        .map(|l| {
            let d = PyDict::new(py);
            d.set_item("name", l.name)?;
            d.set_item("type_name", l.type_name)?;
            d.set_item("size", l.size)?;
            d.set_item("alignment", l.alignment)?;
            d.set_item("fields", l.fields.to_vec())?;
            Ok(d)
        })
        .collect()
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_function(wrap_pyfunction!(wire_layouts, m)?)?;
    m.add_class::<PyLive>()?;
    m.add_class::<PyLiveFrames>()?;
    m.add("LiveError", py.get_type::<LiveError>())?;
    m.add("ReferenceRejected", py.get_type::<ReferenceRejected>())?;
    m.add("ParameterRejected", py.get_type::<ParameterRejected>())?;
    m.add("RequestRejected", py.get_type::<RequestRejected>())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    /// The ring against a plain bounded queue (the obvious second
    /// formulation), through several wrap-arounds, with sequence gaps.
    #[test]
    fn ring_keeps_the_newest_and_counts_gaps() {
        let capacity = 7;
        let mut ring = Ring::new(capacity);
        let mut model: VecDeque<u64> = VecDeque::new();
        let mut sequence = 10_u64;
        let mut gaps = 0;
        for k in 0..40_u64 {
            let step = if k % 9 == 4 { 3 } else { 1 };
            gaps += step - 1;
            sequence += step;
            ring.push(sequence, sequence);
            model.push_back(sequence);
            if model.len() > capacity {
                model.pop_front();
            }
            let held: Vec<u64> = model.iter().copied().collect();
            assert_eq!(ring.last(None), held);
            assert_eq!(ring.last(Some(3)), held[held.len().saturating_sub(3)..]);
            assert_eq!(ring.newest(), held.last().copied());
        }
        assert_eq!(ring.lost, gaps);
        assert_eq!(ring.written, 40);
        // A reader at absolute index 30 gets frames 33.. and is told 3 were overwritten.
        let (frames, skipped) = ring.since(30);
        assert_eq!(skipped, 3);
        assert_eq!(frames, ring.last(None));
        let (frames, skipped) = ring.since(38);
        assert_eq!((frames.len(), skipped), (2, 0));
        // An older sequence (a restarted publisher) is no loss.
        ring.push(1, 1);
        assert_eq!(ring.lost, gaps);
    }

    fn line(t: Vec<f64>, period_ns: u64) -> Trajectory {
        // X(t) = a + b t, Ẋ = b, Ẍ = 0: linear interpolation is exact.
        let p = |t: f64| [0.7 + 0.01 * t, -0.2 * t, 0.05 + 0.3 * t];
        Trajectory {
            position: t.iter().map(|&s| p(s)).collect(),
            velocity: t.iter().map(|_| [0.01, -0.2, 0.3]).collect(),
            acceleration: t.iter().map(|_| [0.0; 3]).collect(),
            t,
            period_ns,
        }
    }

    #[test]
    fn trajectory_ticks_at_the_period_and_ends_on_the_last_sample() {
        // 0.1 s at 1 ms: ticks at 0, 1, ..., 100 ms.
        let tr = line(vec![0.0, 0.03, 0.1], 1_000_000);
        assert_eq!(tr.ticks(), 101);
        assert!((tr.time(100) - 0.1).abs() < 1e-15);
        // 0.1005 s: the last sample gets a tick of its own.
        let tr = line(vec![1.0, 1.1005], 1_000_000);
        assert_eq!(tr.ticks(), 102);
        assert_eq!(tr.time(101), 1.1005);
        assert_eq!(line(vec![2.0], 1_000_000).ticks(), 1);
        // Interpolated samples lie on the line (exact for a linear X(t)).
        let tr = line(vec![0.0, 0.013, 0.02, 0.1], 2_000_000);
        for k in 0..tr.ticks() {
            let s = tr.time(k);
            let (x, v, a) = tr.at(s);
            let want = [0.7 + 0.01 * s, -0.2 * s, 0.05 + 0.3 * s];
            for c in 0..3 {
                assert!((x[c] - want[c]).abs() < 1e-14, "tick {k}");
            }
            assert_eq!((v, a), ([0.01, -0.2, 0.3], [0.0; 3]));
        }
    }

    #[test]
    fn finite_differences_of_a_quadratic() {
        // x = t²: central differences are exact inside, one-sided at the ends.
        let t: Vec<f64> = (0..6).map(|i| 0.1 * f64::from(i)).collect();
        let x: Vec<[f64; 3]> = t.iter().map(|&s| [s * s, 0.0, 1.0]).collect();
        let v = derivative(&t, &x);
        for i in 1..5 {
            assert!((v[i][0] - 2.0 * t[i]).abs() < 1e-12);
        }
        assert!((v[0][0] - 0.1).abs() < 1e-12 && (v[5][0] - 0.9).abs() < 1e-12);
        assert_eq!(v[2][2], 0.0);
        assert_eq!(derivative(&[0.0], &[[1.0; 3]]), vec![[0.0; 3]]);
    }
}
