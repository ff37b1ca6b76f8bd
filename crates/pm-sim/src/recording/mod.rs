//! MCAP recording for Foxglove, with the message schemas defined once.
//!
//! A recording is an [MCAP](https://mcap.dev) file with one channel per
//! signal group. Messages are JSON (`json` message encoding) described by a
//! JSON Schema (`jsonschema` schema encoding) derived from the Rust message
//! struct ([`json_schema`]), so Foxglove plots every field without plug-ins
//! and the simulator and the daemon, which both record through this module,
//! write files that read the same. [`Encoding::Protobuf`] writes the same
//! fields as protobuf instead ([`protobuf`]: descriptors derived from the
//! same structs, Foxglove's own for `/tf` and `/scene`), which Foxglove
//! reads without plug-ins too, with messages 3.2× smaller (the file a
//! quarter smaller with zstd);
//! [`Recording`] reads either.
//!
//! | topic | schema | message | fields |
//! |---|---|---|---|
//! | `/task` | `pm.Task` | [`TaskSample`] | `t`, `z`, `alpha`, `beta`, `*_d`, `e_*`, `*_dot` |
//! | `/joints` | `pm.Joints` | [`JointSample`] | `t`, `d1`…`d4`, `d1_d`…`d4_d`, `e1`…`e4`, `v1`…`v4` |
//! | `/forces` | `pm.Forces` | [`ForceSample`] | `t`, `f1`…`f4` (Γ), `f1_d`…`f4_d` (τ_d), `f1_meas`…`f4_meas` |
//! | `/controller` | `pm.Controller` | [`ControllerSample`] | `t`, `controller`, `mode`, `state`, `kp_z` … `kd_beta`, `friction_f1` … `f4`, `drive_lead_f1` … `f4`, `disturbance_z`, `_alpha`, `_beta` |
//! | `/loop` | `pm.Loop` | [`LoopSample`] | `t`, `cycle`, `period_ns`, `jitter_ns`, `compute_ns`, `latency_ns`, `overruns` |
//! | `/tf` | `foxglove.FrameTransform` | [`FrameTransform`] | `base` → `platform` pose |
//! | `/reference_rejections` | `pm.ReferenceRejection` | [`ReferenceRejectionSample`] | `t`, `cycle`, `sequence`, `reason`, `index`, `value`, `limit` (pm-daemon only) |
//! | `/parameters` | `pm.Parameters` | [`ParameterSample`] | `t`, `cycle`, `sequence`, `outcome`, `groups`, every tunable value, the friction table in effect (pm-daemon only) |
//! | `/tcp` | `pm.Tcp` | [`TcpSample`] | `t`, `x`, `y`, `z`, `x_d`, `y_d`, `z_d` (tool tip, B frame), `tip_error`, `axis_error` |
//! | `/contour` | `pm.Contour` | [`ContourSample`] | `t`, `phase_d`, `phase`, `contour`, `deviation` (pm-sim machine-tool tests only) |
//! | `/estimates` | `pm.Estimates` | [`EstimatesSample`] | `t`, the adaptive law's θ̂ by structured parameter name (runs of that law only) |
//! | `/scene` | `foxglove.SceneUpdate` | [`SceneUpdate`] | base, platform, tool and limbs for the 3D panel ([`mechanism`]), every [`SCENE_PERIOD_NS`] (50 Hz) |
//! | `/path` | `pm.Path` | [`PathSample`] | `t`, `s`, `feed`, `axis_x`, `axis_y` (the machine's X/Y axes), `tracking`, `contour`, `feed_override` (%), `feed_rate`, `hold` (`pm-sim path` only) |
//!
//! * Every message carries its time: `t` (s since the start of the run) or,
//!   for `/tf`, Foxglove's `timestamp {sec, nsec}`. The MCAP log time of a
//!   message is chosen by the writer (simulation time in ns in pm-sim; the
//!   daemon's clock there).
//! * Fields are named scalars, never arrays (Foxglove's plot panel draws
//!   arrays poorly); units are SI and documented on each field, and appear as
//!   the schema's `description`s. The exception is `/scene`, whose lists of
//!   entities and primitives are arrays by Foxglove's definition.
//! * `/tf` and `/scene` use Foxglove's well-known `foxglove.FrameTransform`
//!   and `foxglove.SceneUpdate` schema names and layouts, so a 3D panel
//!   shows the platform frame moving in the base frame, and the mechanism
//!   drawn in them ([`mechanism`]).
//! * `/scene` is decimated ([`Topic::period_ns`], [`Recorder::is_due`]):
//!   both writers record it once per [`SCENE_PERIOD_NS`] of log time (20 ms,
//!   every 20th sample at 1 kHz), every other channel once per sample.
//! * Run-level facts (parameters, final metrics) go into MCAP metadata
//!   records ([`Recorder::write_metadata`]).
//! * A number without a value in a cycle, or not finite, is *absent*: left
//!   out of a JSON message (the schema requires every field but the
//!   numbers), NaN in protobuf, NaN when read back — one rule for every
//!   writer and both encodings ([`messages`], *Missing and non-finite
//!   values*).
//!
//! [`Recorder`] writes (chunked, flushed regularly, finished on drop);
//! [`Recording`] reads a file back into per-channel vectors, and
//! [`Recording::salvage`] reads what a killed writer left.

mod error;
pub mod mechanism;
pub mod messages;
pub mod protobuf;
mod reader;
mod recorder;
pub mod scene;

pub use error::RecordingError;
pub use messages::{
    BASE_FRAME, ContourSample, ControllerSample, EstimatesSample, ForceSample, FrameTransform,
    JointSample, LoopSample, Message, PLATFORM_FRAME, ParameterSample, PathSample, Quaternion,
    ReferenceRejectionSample, SCENE_PERIOD_NS, TaskSample, TcpSample, Time, Topic, Vector3,
    json_schema,
};
pub use protobuf::ProtobufError;
pub use reader::{MetadataRecord, Recording, Salvaged};
pub use recorder::{
    Compression, Encoding, FileSummary, MESSAGE_ENCODING, Recorder, RecorderOptions,
    SCHEMA_ENCODING,
};
pub use scene::SceneUpdate;
