//! The recorded message types: one Rust struct per channel, from which the
//! channel's JSON Schema is derived ([`json_schema`]), so the schema, the
//! writer and the reader cannot disagree.
//!
//! All scalar fields are named (no arrays: Foxglove's plot panel draws arrays
//! poorly), SI units, frames as in SPEC §1–2. The one exception is `/scene`
//! ([`SceneUpdate`], Foxglove's well-known
//! `foxglove.SceneUpdate`), whose lists of entities, primitives and points
//! are arrays by Foxglove's definition: it is for the 3D panel, not for
//! plots.
//!
//! ## Missing and non-finite values
//! One rule, here, for both encodings and every writer (pm-sim's and the
//! daemon's recorder, the daemon's live view): a number (`f64`) that is
//! not finite — no value in this cycle (no command, no controller step, a
//! stopped or faulted loop), or a diverged run's NaN or infinity — is
//! *absent*.
//! * **JSON** has no NaN or infinity: an absent number is left out of the
//!   message, and the JSON Schema requires every field but the numbers
//!   ([`json_schema`]; their `"type"` stays `"number"`: Foxglove's schema
//!   parser refuses a list of types such as `["number", "null"]`, and
//!   plots a missing field as a gap). A number left out reads back as NaN
//!   (an infinity's sign is lost); so does a `null`, which files written
//!   before this rule hold.
//! * **Protobuf** (proto3) has NaN: an absent number is written as the
//!   double it is (NaN, ±∞), and NaN means "no value"; every value reads
//!   back bit for bit.
//!
//! So every message validates against the schema its channel registers,
//! in every kind of cycle.

use crate::metrics::ContourPoint;
use crate::path::run::PathPoint;
use crate::scenario::ControllerKind;
use pm_core::control::hybrid::Status;
use pm_core::regressor::{STRUCTURED_FRICTION_OFFSET, StructuredVector};
use pm_core::tool::{Tool, ToolTracking, tool_tracking};
use pm_core::{JointVector, TaskVector, Vec3, pose::Pose};

use super::SceneUpdate;
use schemars::{JsonSchema, generate::SchemaSettings};
use serde::{Deserialize, Deserializer, Serialize, de::DeserializeOwned};

/// Name of the base frame `B-xyz` in [`FrameTransform`]s (SPEC §1).
pub const BASE_FRAME: &str = "base";
/// Name of the moving platform's frame `A-uvw` in [`FrameTransform`]s (SPEC §1).
pub const PLATFORM_FRAME: &str = "platform";
/// Period of `/scene` (ns): 20 ms, 50 Hz, one scene every 20th sample at
/// the paper's 1 ms. The 3D panel needs no more, and a scene message
/// (about 7 kB of JSON) is 20 times a `/task` message: at 50 Hz it adds
/// 2.5 % to a recording (1.1 MB per minute, docs/foxglove.md).
pub const SCENE_PERIOD_NS: u64 = 20_000_000;

/// The channels of a recording, one per message type.
///
/// | topic | schema name | message |
/// |---|---|---|
/// | `/task` | `pm.Task` | [`TaskSample`] |
/// | `/joints` | `pm.Joints` | [`JointSample`] |
/// | `/forces` | `pm.Forces` | [`ForceSample`] |
/// | `/controller` | `pm.Controller` | [`ControllerSample`] |
/// | `/loop` | `pm.Loop` | [`LoopSample`] |
/// | `/tf` | `foxglove.FrameTransform` | [`FrameTransform`] |
/// | `/reference_rejections` | `pm.ReferenceRejection` | [`ReferenceRejectionSample`] |
/// | `/parameters` | `pm.Parameters` | [`ParameterSample`] |
/// | `/tcp` | `pm.Tcp` | [`TcpSample`] |
/// | `/contour` | `pm.Contour` | [`ContourSample`] |
/// | `/estimates` | `pm.Estimates` | [`EstimatesSample`] |
/// | `/scene` | `foxglove.SceneUpdate` | [`SceneUpdate`] |
/// | `/path` | `pm.Path` | [`PathSample`] |
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// Task-space pose, reference and error.
    Task,
    /// Limb lengths, references, errors and rates.
    Joints,
    /// Actuator forces: commanded, desired, measured.
    Forces,
    /// Controller identity, state and adaptive gains.
    Controller,
    /// Real-time loop statistics (the daemon).
    Loop,
    /// Platform pose for Foxglove's 3D panel.
    Tf,
    /// Reference samples a daemon refused (issue 13).
    ReferenceRejections,
    /// Parameter updates a daemon applied or refused (issue 13).
    Parameters,
    /// The tool tip: actual, desired, and the tool's errors (SPEC §7).
    Tcp,
    /// A machine-tool test's contour error (SPEC §7).
    Contour,
    /// The adaptive law's parameter estimates θ̂ (issue 20).
    Estimates,
    /// The mechanism drawn for Foxglove's 3D panel (issue 24), every
    /// [`SCENE_PERIOD_NS`].
    Scene,
    /// A CAM program's run (`pm-sim path`): path position, feed, the
    /// machine's X/Y axes, the tip's errors (SPEC §8).
    Path,
}

impl Topic {
    /// Number of topics.
    pub const COUNT: usize = 13;
    /// Every topic, in channel-registration order.
    pub const ALL: [Self; Self::COUNT] = [
        Self::Task,
        Self::Joints,
        Self::Forces,
        Self::Controller,
        Self::Loop,
        Self::Tf,
        Self::ReferenceRejections,
        Self::Parameters,
        Self::Tcp,
        Self::Contour,
        Self::Estimates,
        Self::Scene,
        Self::Path,
    ];

    /// The MCAP channel topic, e.g. `"/task"`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Task => "/task",
            Self::Joints => "/joints",
            Self::Forces => "/forces",
            Self::Controller => "/controller",
            Self::Loop => "/loop",
            Self::Tf => "/tf",
            Self::ReferenceRejections => "/reference_rejections",
            Self::Parameters => "/parameters",
            Self::Tcp => "/tcp",
            Self::Contour => "/contour",
            Self::Estimates => "/estimates",
            Self::Scene => "/scene",
            Self::Path => "/path",
        }
    }

    /// The MCAP schema name, e.g. `"pm.Task"`; Foxglove recognises
    /// `"foxglove.FrameTransform"` and `"foxglove.SceneUpdate"` by this
    /// name.
    #[must_use]
    pub const fn schema_name(self) -> &'static str {
        match self {
            Self::Task => "pm.Task",
            Self::Joints => "pm.Joints",
            Self::Forces => "pm.Forces",
            Self::Controller => "pm.Controller",
            Self::Loop => "pm.Loop",
            Self::Tf => "foxglove.FrameTransform",
            Self::ReferenceRejections => "pm.ReferenceRejection",
            Self::Parameters => "pm.Parameters",
            Self::Tcp => "pm.Tcp",
            Self::Contour => "pm.Contour",
            Self::Estimates => "pm.Estimates",
            Self::Scene => "foxglove.SceneUpdate",
            Self::Path => "pm.Path",
        }
    }

    /// The topic with this channel name, if any.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The JSON Schema of this topic's message type ([`json_schema`]).
    #[must_use]
    pub fn json_schema(self) -> serde_json::Value {
        match self {
            Self::Task => json_schema::<TaskSample>(),
            Self::Joints => json_schema::<JointSample>(),
            Self::Forces => json_schema::<ForceSample>(),
            Self::Controller => json_schema::<ControllerSample>(),
            Self::Loop => json_schema::<LoopSample>(),
            Self::Tf => json_schema::<FrameTransform>(),
            Self::ReferenceRejections => json_schema::<ReferenceRejectionSample>(),
            Self::Parameters => json_schema::<ParameterSample>(),
            Self::Tcp => json_schema::<TcpSample>(),
            Self::Contour => json_schema::<ContourSample>(),
            Self::Estimates => json_schema::<EstimatesSample>(),
            Self::Scene => json_schema::<SceneUpdate>(),
            Self::Path => json_schema::<PathSample>(),
        }
    }

    /// The least log time (ns) between two messages the writers put on
    /// this topic ([`Recorder::is_due`](super::Recorder::is_due)):
    /// [`SCENE_PERIOD_NS`] for `/scene`, 0 (every sample) for the others.
    #[must_use]
    pub const fn period_ns(self) -> u64 {
        match self {
            Self::Scene => SCENE_PERIOD_NS,
            _ => 0,
        }
    }

    /// Position in [`Topic::ALL`].
    pub(crate) const fn index(self) -> usize {
        self as usize
    }
}

/// A message type recorded on one channel.
pub trait Message: Serialize + DeserializeOwned + JsonSchema {
    /// The channel it is recorded on.
    const TOPIC: Topic;
}

/// The JSON Schema (draft 7) of message type `M`, as registered in MCAP files:
/// derived from the Rust struct, field docs as `description`s, every field
/// required but the numbers, which a message leaves out when they are
/// absent (module docs, *Missing and non-finite values*), no other field
/// allowed (`additionalProperties: false`), nested objects inlined (no `$ref`: Foxglove's JSON Schema parser resolves none), `title`
/// set to the schema name.
#[must_use]
pub fn json_schema<M: Message>() -> serde_json::Value {
    let generator = SchemaSettings::draft07()
        .with(|s| s.inline_subschemas = true)
        .into_generator();
    let mut schema = generator.into_root_schema_for::<M>();
    schema.insert("title".into(), M::TOPIC.schema_name().into());
    let mut value = schema.to_value();
    numbers_not_required(&mut value);
    value
}

/// Removes every `"type": "number"` property from its object's
/// `required`, and allows no property besides those listed, in `schema`
/// and the object schemas nested in it (properties and array items):
/// [`ReadField`]'s rule and the reader's, in the schema.
fn numbers_not_required(schema: &mut serde_json::Value) {
    let Some(object) = schema.as_object_mut() else {
        return;
    };
    if let Some(items) = object.get_mut("items") {
        numbers_not_required(items);
    }
    let Some(properties) = object.get_mut("properties").and_then(|p| p.as_object_mut()) else {
        return;
    };
    let numbers: Vec<String> = properties
        .iter()
        .filter(|(_, p)| p.get("type").and_then(|t| t.as_str()) == Some("number"))
        .map(|(name, _)| name.clone())
        .collect();
    for property in properties.values_mut() {
        numbers_not_required(property);
    }
    if let Some(required) = object.get_mut("required").and_then(|r| r.as_array_mut()) {
        required.retain(|name| {
            name.as_str()
                .is_none_or(|n| !numbers.iter().any(|m| m == n))
        });
    }
    object.insert("additionalProperties".into(), false.into());
}

/// How one field is written and read back: like `Serialize` and
/// `Deserialize`, plus the rule for a value that is missing (the module
/// docs, *Missing and non-finite values*): an `f64` that is not finite is
/// *absent* ([`ReadField::is_absent`]), left out of a JSON message, and a
/// field left out reads as [`ReadField::absent`], NaN for an `f64`; every
/// other field must be present.
pub(crate) trait ReadField: Sized {
    /// Reads the field's value.
    fn read<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error>;

    /// Whether this value is one a JSON message leaves out.
    fn is_absent(&self) -> bool {
        false
    }

    /// The value of a field a message left out, if it may be left out.
    fn absent() -> Option<Self> {
        None
    }
}

impl ReadField for f64 {
    /// A number, or `null` (older recordings wrote a non-finite value so)
    /// as NaN.
    fn read<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        Ok(Option::<Self>::deserialize(deserializer)?.unwrap_or(Self::NAN))
    }

    fn is_absent(&self) -> bool {
        !self.is_finite()
    }

    fn absent() -> Option<Self> {
        Some(Self::NAN)
    }
}

macro_rules! read_field_as_deserialize {
    ($($ty:ty),*) => {$(
        impl ReadField for $ty {
            fn read<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                <Self as Deserialize>::deserialize(deserializer)
            }
        }
    )*};
}
read_field_as_deserialize!(u32, i32, u64, i64, bool, String);

/// An array (of `/scene`'s entities, primitives, points) reads its elements
/// as they deserialize, which for message structs is field by field with
/// [`ReadField`].
impl<T: DeserializeOwned> ReadField for Vec<T> {
    fn read<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        <Self as Deserialize>::deserialize(deserializer)
    }
}

/// The serialized name of a field: its Rust name without a raw
/// identifier's `r#` (`r#type` is `type`), as serde's derive spells it.
pub(crate) const fn field_name(rust: &'static str) -> &'static str {
    match rust.as_bytes() {
        [b'r', b'#', rest @ ..] => match core::str::from_utf8(rest) {
            Ok(name) => name,
            Err(_) => rust,
        },
        _ => rust,
    }
}

/// A message key, as the one of `fields` it names (`None`: a key the
/// struct does not have, an error).
pub(crate) struct FieldKey(pub(crate) &'static [&'static str]);

impl<'de> serde::de::DeserializeSeed<'de> for FieldKey {
    type Value = Option<&'static str>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_identifier(self)
    }
}

impl serde::de::Visitor<'_> for FieldKey {
    type Value = Option<&'static str>;

    fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("a field name")
    }

    fn visit_str<E: serde::de::Error>(self, key: &str) -> Result<Self::Value, E> {
        Ok(self.0.iter().copied().find(|name| *name == key))
    }

    fn visit_bytes<E: serde::de::Error>(self, key: &[u8]) -> Result<Self::Value, E> {
        Ok(self.0.iter().copied().find(|name| name.as_bytes() == key))
    }
}

/// A field's value read with [`ReadField::read`].
pub(crate) struct FieldValue<T>(pub(crate) core::marker::PhantomData<T>);

impl<'de, T: ReadField> serde::de::DeserializeSeed<'de> for FieldValue<T> {
    type Value = T;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<T, D::Error> {
        T::read(deserializer)
    }
}

/// A message struct: the schemars derive, and serde's `Serialize` and
/// `Deserialize` written out so that every field follows [`ReadField`]'s
/// rule for absent values: a human-readable format (JSON) leaves an absent
/// value out, a compact one (protobuf) writes it as it is; a field left
/// out reads as [`ReadField::absent`] or is an error (`missing field`), and
/// so is a field the struct does not have (the schema's
/// `additionalProperties: false`).
/// The struct itself is a [`ReadField`] so it can nest.
macro_rules! json_struct {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$field_meta:meta])* pub $field:ident : $ty:ty ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Default, PartialEq, ::schemars::JsonSchema)]
        pub struct $name {
            $(
                $(#[$field_meta])*
                pub $field: $ty,
            )*
        }

        impl $name {
            /// The serialized field names, in order.
            const FIELD_NAMES: &'static [&'static str] =
                &[$($crate::recording::messages::field_name(stringify!($field))),*];
        }

        impl ::serde::Serialize for $name {
            fn serialize<S: ::serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                use ::serde::ser::SerializeStruct as _;
                use $crate::recording::messages::{ReadField as _, field_name};
                let leave_out = serializer.is_human_readable();
                let mut s = serializer.serialize_struct(stringify!($name), Self::FIELD_NAMES.len())?;
                $(
                    let name = field_name(stringify!($field));
                    if leave_out && self.$field.is_absent() {
                        s.skip_field(name)?;
                    } else {
                        s.serialize_field(name, &self.$field)?;
                    }
                )*
                s.end()
            }
        }

        impl<'de> ::serde::Deserialize<'de> for $name {
            fn deserialize<D: ::serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                struct Fields;

                impl<'de> ::serde::de::Visitor<'de> for Fields {
                    type Value = $name;

                    fn expecting(&self, f: &mut ::core::fmt::Formatter<'_>) -> ::core::fmt::Result {
                        f.write_str(concat!("a ", stringify!($name), " object"))
                    }

                    fn visit_map<A: ::serde::de::MapAccess<'de>>(
                        self,
                        mut map: A,
                    ) -> Result<$name, A::Error> {
                        use $crate::recording::messages::{FieldKey, FieldValue, ReadField, field_name};
                        $( let mut $field: Option<$ty> = None; )*
                        while let Some(key) = map.next_key_seed(FieldKey($name::FIELD_NAMES))? {
                            $(
                                if key == Some(field_name(stringify!($field))) {
                                    $field = Some(map.next_value_seed(FieldValue(::core::marker::PhantomData))?);
                                    continue;
                                }
                            )*
                            return Err(<A::Error as ::serde::de::Error>::custom(concat!(
                                "a field that ", stringify!($name), " does not have"
                            )));
                        }
                        Ok($name {
                            $(
                                $field: match $field.or_else(<$ty as ReadField>::absent) {
                                    Some(value) => value,
                                    None => {
                                        return Err(<A::Error as ::serde::de::Error>::missing_field(
                                            field_name(stringify!($field)),
                                        ))
                                    }
                                },
                            )*
                        })
                    }
                }

                deserializer.deserialize_struct(stringify!($name), $name::FIELD_NAMES, Fields)
            }
        }

        impl $crate::recording::messages::ReadField for $name {
            fn read<'de, D: ::serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                <Self as ::serde::Deserialize>::deserialize(deserializer)
            }
        }
    };
}
pub(crate) use json_struct;

json_struct! {
    /// `/task` (`pm.Task`): task coordinates `X = [z, α, β]` (SPEC §1), their
    /// reference and the tracking error.
    pub struct TaskSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// Platform height z (m).
        pub z: f64,
        /// Platform angle α about x (rad).
        pub alpha: f64,
        /// Platform angle β about v (rad).
        pub beta: f64,
        /// Desired height z_d (m).
        pub z_d: f64,
        /// Desired angle α_d (rad).
        pub alpha_d: f64,
        /// Desired angle β_d (rad).
        pub beta_d: f64,
        /// Height error z_d − z (m).
        pub e_z: f64,
        /// Angle error α_d − α (rad).
        pub e_alpha: f64,
        /// Angle error β_d − β (rad).
        pub e_beta: f64,
        /// Height rate ż (m/s).
        pub z_dot: f64,
        /// Angle rate α̇ (rad/s).
        pub alpha_dot: f64,
        /// Angle rate β̇ (rad/s).
        pub beta_dot: f64,
    }
}

impl TaskSample {
    /// The sample at time `t` (s) of pose `x`, reference `x_d` and velocity
    /// `x_dot` (`[z, α, β]` in m and rad, rates per s); errors `x_d − x`.
    #[must_use]
    pub fn new(t: f64, x: &TaskVector, x_d: &TaskVector, x_dot: &TaskVector) -> Self {
        let e = x_d - x;
        Self {
            t,
            z: x[0],
            alpha: x[1],
            beta: x[2],
            z_d: x_d[0],
            alpha_d: x_d[1],
            beta_d: x_d[2],
            e_z: e[0],
            e_alpha: e[1],
            e_beta: e[2],
            z_dot: x_dot[0],
            alpha_dot: x_dot[1],
            beta_dot: x_dot[2],
        }
    }
}

impl Message for TaskSample {
    const TOPIC: Topic = Topic::Task;
}

json_struct! {
    /// `/joints` (`pm.Joints`): limb lengths `d_i` (limb numbering of SPEC §2),
    /// their references, errors and rates.
    pub struct JointSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// Measured length of limb 1 (m).
        pub d1: f64,
        /// Measured length of limb 2 (m).
        pub d2: f64,
        /// Measured length of limb 3 (m).
        pub d3: f64,
        /// Measured length of limb 4 (m).
        pub d4: f64,
        /// Desired length of limb 1 (m).
        pub d1_d: f64,
        /// Desired length of limb 2 (m).
        pub d2_d: f64,
        /// Desired length of limb 3 (m).
        pub d3_d: f64,
        /// Desired length of limb 4 (m).
        pub d4_d: f64,
        /// Length error d1_d − d1 (m).
        pub e1: f64,
        /// Length error d2_d − d2 (m).
        pub e2: f64,
        /// Length error d3_d − d3 (m).
        pub e3: f64,
        /// Length error d4_d − d4 (m).
        pub e4: f64,
        /// Measured extension rate of limb 1 (m/s).
        pub v1: f64,
        /// Measured extension rate of limb 2 (m/s).
        pub v2: f64,
        /// Measured extension rate of limb 3 (m/s).
        pub v3: f64,
        /// Measured extension rate of limb 4 (m/s).
        pub v4: f64,
    }
}

impl JointSample {
    /// The sample at time `t` (s) of measured lengths `d`, desired lengths
    /// `d_d` (m) and rates `d_dot` (m/s), limbs 1–4; errors `d_d − d`.
    #[must_use]
    pub fn new(t: f64, d: &JointVector, d_d: &JointVector, d_dot: &JointVector) -> Self {
        let e = d_d - d;
        Self {
            t,
            d1: d[0],
            d2: d[1],
            d3: d[2],
            d4: d[3],
            d1_d: d_d[0],
            d2_d: d_d[1],
            d3_d: d_d[2],
            d4_d: d_d[3],
            e1: e[0],
            e2: e[1],
            e3: e[2],
            e4: e[3],
            v1: d_dot[0],
            v2: d_dot[1],
            v3: d_dot[2],
            v4: d_dot[3],
        }
    }
}

impl Message for JointSample {
    const TOPIC: Topic = Topic::Joints;
}

json_struct! {
    /// `/forces` (`pm.Forces`): actuator forces along each limb's unit
    /// direction `s_i`, positive pushing the platform away from the base
    /// (SPEC §2).
    pub struct ForceSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// Commanded force Γ of limb 1 (N).
        pub f1: f64,
        /// Commanded force Γ of limb 2 (N).
        pub f2: f64,
        /// Commanded force Γ of limb 3 (N).
        pub f3: f64,
        /// Commanded force Γ of limb 4 (N).
        pub f4: f64,
        /// Desired force τ_d of limb 1 (N).
        pub f1_d: f64,
        /// Desired force τ_d of limb 2 (N).
        pub f2_d: f64,
        /// Desired force τ_d of limb 3 (N).
        pub f3_d: f64,
        /// Desired force τ_d of limb 4 (N).
        pub f4_d: f64,
        /// Measured (simulated: delivered) force of limb 1 (N).
        pub f1_meas: f64,
        /// Measured (simulated: delivered) force of limb 2 (N).
        pub f2_meas: f64,
        /// Measured (simulated: delivered) force of limb 3 (N).
        pub f3_meas: f64,
        /// Measured force of limb 4, the force-controlled limb's sensor (N).
        pub f4_meas: f64,
    }
}

impl ForceSample {
    /// The sample at time `t` (s) of commanded forces Γ, desired forces τ_d
    /// and measured forces (N), limbs 1–4.
    #[must_use]
    pub fn new(
        t: f64,
        commanded: &JointVector,
        desired: &JointVector,
        measured: &JointVector,
    ) -> Self {
        Self {
            t,
            f1: commanded[0],
            f2: commanded[1],
            f3: commanded[2],
            f4: commanded[3],
            f1_d: desired[0],
            f2_d: desired[1],
            f3_d: desired[2],
            f4_d: desired[3],
            f1_meas: measured[0],
            f2_meas: measured[1],
            f3_meas: measured[2],
            f4_meas: measured[3],
        }
    }
}

impl Message for ForceSample {
    const TOPIC: Topic = Topic::Forces;
}

json_struct! {
    /// `/controller` (`pm.Controller`): which controller runs, in which state,
    /// and the BP network's current PID gains over (z, α, β) (paper eq 36),
    /// as the controller reports them; absent (NaN) for a controller without
    /// adaptive gains. Then the machine-tool compensations' terms of the
    /// controller's status (pm-core `control::hybrid::Status`): the friction
    /// feed-forward and the drive lead per limb (added to `Γ`), and the
    /// disturbance observer's task-force estimate (added to `u_p`); 0 when a
    /// compensation is off, absent (NaN) in a cycle without a controller
    /// step.
    pub struct ControllerSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// Controller name, e.g. `"bpnn"` or `"pid"`.
        pub controller: String,
        /// Hybrid position/force mode name.
        pub mode: String,
        /// Run state, e.g. `"running"`, or the daemon's state machine state.
        pub state: String,
        /// Proportional gain on z.
        pub kp_z: f64,
        /// Integral gain on z.
        pub ki_z: f64,
        /// Derivative gain on z.
        pub kd_z: f64,
        /// Proportional gain on α.
        pub kp_alpha: f64,
        /// Integral gain on α.
        pub ki_alpha: f64,
        /// Derivative gain on α.
        pub kd_alpha: f64,
        /// Proportional gain on β.
        pub kp_beta: f64,
        /// Integral gain on β.
        pub ki_beta: f64,
        /// Derivative gain on β.
        pub kd_beta: f64,
        /// Friction feed-forward `f̂_fr` of limb 1 (N).
        pub friction_f1: f64,
        /// Friction feed-forward `f̂_fr` of limb 2 (N).
        pub friction_f2: f64,
        /// Friction feed-forward `f̂_fr` of limb 3 (N).
        pub friction_f3: f64,
        /// Friction feed-forward `f̂_fr` of limb 4 (N).
        pub friction_f4: f64,
        /// Lead through the drives' lag and delay, limb 1 (N).
        pub drive_lead_f1: f64,
        /// Lead through the drives' lag and delay, limb 2 (N).
        pub drive_lead_f2: f64,
        /// Lead through the drives' lag and delay, limb 3 (N).
        pub drive_lead_f3: f64,
        /// Lead through the drives' lag and delay, limb 4 (N).
        pub drive_lead_f4: f64,
        /// Disturbance estimate `d̂` on z (N).
        pub disturbance_z: f64,
        /// Disturbance estimate `d̂` on α (N·m).
        pub disturbance_alpha: f64,
        /// Disturbance estimate `d̂` on β (N·m).
        pub disturbance_beta: f64,
    }
}

impl ControllerSample {
    /// A sample with the BP-network gains `[Kp, Ki, Kd]` per coordinate
    /// (z, α, β) of `controller` `"bpnn"` ([`ControllerKind::BpNetwork`]),
    /// NaN (absent, left out of JSON) without them or for another controller (whose
    /// status carries zeros); the compensations' terms NaN until
    /// [`Self::with_compensation`].
    ///
    /// [`ControllerKind::BpNetwork`]: crate::scenario::ControllerKind::BpNetwork
    #[must_use]
    pub fn new(
        t: f64,
        controller: &str,
        mode: &str,
        state: String,
        gains: Option<&[nalgebra::Vector3<f64>; 3]>,
    ) -> Self {
        let gains = gains.filter(|_| controller == ControllerKind::BpNetwork.name());
        let gain = |j: usize, k: usize| gains.map_or(f64::NAN, |g| g[j][k]);
        Self {
            t,
            controller: controller.into(),
            mode: mode.into(),
            state,
            kp_z: gain(0, 0),
            ki_z: gain(0, 1),
            kd_z: gain(0, 2),
            kp_alpha: gain(1, 0),
            ki_alpha: gain(1, 1),
            kd_alpha: gain(1, 2),
            kp_beta: gain(2, 0),
            ki_beta: gain(2, 1),
            kd_beta: gain(2, 2),
            friction_f1: f64::NAN,
            friction_f2: f64::NAN,
            friction_f3: f64::NAN,
            friction_f4: f64::NAN,
            drive_lead_f1: f64::NAN,
            drive_lead_f2: f64::NAN,
            drive_lead_f3: f64::NAN,
            drive_lead_f4: f64::NAN,
            disturbance_z: f64::NAN,
            disturbance_alpha: f64::NAN,
            disturbance_beta: f64::NAN,
        }
    }

    /// This sample with the friction feed-forward, the drive lead and the
    /// disturbance estimate of `status` (NaN without a status: a cycle in
    /// which the controller did not step).
    #[must_use]
    pub fn with_compensation(self, status: Option<&Status>) -> Self {
        let nan = JointVector::repeat(f64::NAN);
        self.with_terms(
            &status.map_or(nan, |s| s.friction_feed_forward),
            &status.map_or(nan, |s| s.drive_lead),
            &status.map_or(TaskVector::repeat(f64::NAN), |s| s.disturbance),
        )
    }

    /// This sample with the friction feed-forward `friction`, the drive
    /// lead `lead` (N per limb) and the disturbance estimate `d`.
    #[must_use]
    pub fn with_terms(self, friction: &JointVector, lead: &JointVector, d: &TaskVector) -> Self {
        Self {
            friction_f1: friction[0],
            friction_f2: friction[1],
            friction_f3: friction[2],
            friction_f4: friction[3],
            drive_lead_f1: lead[0],
            drive_lead_f2: lead[1],
            drive_lead_f3: lead[2],
            drive_lead_f4: lead[3],
            disturbance_z: d[0],
            disturbance_alpha: d[1],
            disturbance_beta: d[2],
            ..self
        }
    }
}

impl Message for ControllerSample {
    const TOPIC: Topic = Topic::Controller;
}

json_struct! {
    /// `/loop` (`pm.Loop`): statistics of one cycle of a real-time loop.
    pub struct LoopSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// Cycle number, from 0.
        pub cycle: u64,
        /// Time since the previous cycle's wake-up (ns).
        pub period_ns: u64,
        /// Period minus the nominal period (ns, signed).
        pub jitter_ns: i64,
        /// Time spent computing this cycle (ns).
        pub compute_ns: u64,
        /// Time from the feedback frame's arrival to the command it caused (ns).
        pub latency_ns: u64,
        /// Overruns so far (cycles that missed their deadline), cumulative.
        pub overruns: u64,
    }
}

impl Message for LoopSample {
    const TOPIC: Topic = Topic::Loop;
}

json_struct! {
    /// `/reference_rejections` (`pm.ReferenceRejection`): a reference sample
    /// the daemon refused (pm-daemon's `steering` module: the reasons, and
    /// what `index`, `value` and `limit` mean for each).
    pub struct ReferenceRejectionSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// The daemon's cycle at which it was refused.
        pub cycle: u64,
        /// `sequence` of the refused sample.
        pub sequence: u64,
        /// Why, e.g. `"velocity-limit"`.
        pub reason: String,
        /// The limb (1–4), coordinate (0–2) or value the reason is about.
        pub index: u32,
        /// The offending value (SI), absent (NaN) where it does not apply.
        pub value: f64,
        /// The limit it broke, absent (NaN) where it does not apply.
        pub limit: f64,
    }
}

impl Message for ReferenceRejectionSample {
    const TOPIC: Topic = Topic::ReferenceRejections;
}

json_struct! {
    /// `/parameters` (`pm.Parameters`): a parameter update a daemon applied
    /// (at the start of cycle `cycle`) or refused, with every value in effect
    /// after it (the groups it did not change keep their values).
    pub struct ParameterSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// The cycle at whose start it took effect (or was refused).
        pub cycle: u64,
        /// `sequence` of the update.
        pub sequence: u64,
        /// `"applied"`, or the refusal's reason, e.g. `"invalid-parameter"`.
        pub outcome: String,
        /// The update's group bits.
        pub groups: u32,
        /// The refused group bit (0 when applied).
        pub index: u32,
        /// Force law `K_v` (dimensionless).
        pub force_kv: f64,
        /// Force law `K_i` (1/s).
        pub force_ki: f64,
        /// Joint PID `Kp` of limb 1 (N/m).
        pub pid_kp_1: f64,
        /// Joint PID `Ki` of limb 1 (N/(m·s)).
        pub pid_ki_1: f64,
        /// Joint PID `Kd` of limb 1 (N·s/m).
        pub pid_kd_1: f64,
        /// Joint PID `Kp` of limb 2 (N/m).
        pub pid_kp_2: f64,
        /// Joint PID `Ki` of limb 2 (N/(m·s)).
        pub pid_ki_2: f64,
        /// Joint PID `Kd` of limb 2 (N·s/m).
        pub pid_kd_2: f64,
        /// Joint PID `Kp` of limb 3 (N/m).
        pub pid_kp_3: f64,
        /// Joint PID `Ki` of limb 3 (N/(m·s)).
        pub pid_ki_3: f64,
        /// Joint PID `Kd` of limb 3 (N·s/m).
        pub pid_kd_3: f64,
        /// BP-network learning rate η.
        pub learning_rate: f64,
        /// BP-network amplification of `kp` on z.
        pub amp_kp_z: f64,
        /// BP-network amplification of `ki` on z.
        pub amp_ki_z: f64,
        /// BP-network amplification of `kd` on z.
        pub amp_kd_z: f64,
        /// BP-network amplification of `kp` on alpha.
        pub amp_kp_alpha: f64,
        /// BP-network amplification of `ki` on alpha.
        pub amp_ki_alpha: f64,
        /// BP-network amplification of `kd` on alpha.
        pub amp_kd_alpha: f64,
        /// BP-network amplification of `kp` on beta.
        pub amp_kp_beta: f64,
        /// BP-network amplification of `ki` on beta.
        pub amp_ki_beta: f64,
        /// BP-network amplification of `kd` on beta.
        pub amp_kd_beta: f64,
        /// Lower force bound of limb 1 (N; 0 with force_max 0: minimum norm).
        pub force_min_1: f64,
        /// Lower force bound of limb 2 (N; 0 with force_max 0: minimum norm).
        pub force_min_2: f64,
        /// Lower force bound of limb 3 (N; 0 with force_max 0: minimum norm).
        pub force_min_3: f64,
        /// Lower force bound of limb 4 (N; 0 with force_max 0: minimum norm).
        pub force_min_4: f64,
        /// Upper force bound of limb 1 (N).
        pub force_max_1: f64,
        /// Upper force bound of limb 2 (N).
        pub force_max_2: f64,
        /// Upper force bound of limb 3 (N).
        pub force_max_3: f64,
        /// Upper force bound of limb 4 (N).
        pub force_max_4: f64,
        /// Command saturation of limb 1 (N).
        pub force_limit_1: f64,
        /// Command saturation of limb 2 (N).
        pub force_limit_2: f64,
        /// Command saturation of limb 3 (N).
        pub force_limit_3: f64,
        /// Command saturation of limb 4 (N).
        pub force_limit_4: f64,
        /// The friction feed-forward on (1) or off (0; its values absent).
        pub friction_enabled: u32,
        /// Viscous friction `c_v` of limb 1 (N·s/m).
        pub friction_viscous_1: f64,
        /// Viscous friction `c_v` of limb 2 (N·s/m).
        pub friction_viscous_2: f64,
        /// Viscous friction `c_v` of limb 3 (N·s/m).
        pub friction_viscous_3: f64,
        /// Viscous friction `c_v` of limb 4 (N·s/m).
        pub friction_viscous_4: f64,
        /// Coulomb friction `F_c` of limb 1 (N).
        pub friction_coulomb_1: f64,
        /// Coulomb friction `F_c` of limb 2 (N).
        pub friction_coulomb_2: f64,
        /// Coulomb friction `F_c` of limb 3 (N).
        pub friction_coulomb_3: f64,
        /// Coulomb friction `F_c` of limb 4 (N).
        pub friction_coulomb_4: f64,
        /// Force offset `f_0` of limb 1 (N).
        pub friction_offset_1: f64,
        /// Force offset `f_0` of limb 2 (N).
        pub friction_offset_2: f64,
        /// Force offset `f_0` of limb 3 (N).
        pub friction_offset_3: f64,
        /// Force offset `f_0` of limb 4 (N).
        pub friction_offset_4: f64,
        /// Coulomb smoothing velocity `v_s` (m/s).
        pub friction_smoothing: f64,
        /// Weight of the measured limb rate in the feed-forward (0–1).
        pub friction_measured_weight: f64,
        /// A part program's feed override (%; NaN without one).
        pub feed_override: f64,
    }
}

impl Message for ParameterSample {
    const TOPIC: Topic = Topic::Parameters;
}

json_struct! {
    /// `/tcp` (`pm.Tcp`): the tool tip `t = p + L R e_z` (B frame, SPEC §7)
    /// of the pose and of the reference, the tip error and the tool-axis
    /// error.
    pub struct TcpSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// Tool tip x (m).
        pub x: f64,
        /// Tool tip y (m).
        pub y: f64,
        /// Tool tip z (m).
        pub z: f64,
        /// Desired tool tip x (m).
        pub x_d: f64,
        /// Desired tool tip y (m).
        pub y_d: f64,
        /// Desired tool tip z (m).
        pub z_d: f64,
        /// Tip error |t − t_d| (m).
        pub tip_error: f64,
        /// Tool-axis error: angle between R e_z and R_d e_z (rad).
        pub axis_error: f64,
    }
}

impl TcpSample {
    /// The sample at time `t` (s) of the tip of `tool` at the pose `x` and
    /// at the reference `x_d` ([`tool_tracking`]); every value but `t` NaN
    /// (absent) if either is no pose (a diverged run).
    #[must_use]
    pub fn new(t: f64, tool: &Tool, x: &TaskVector, x_d: &TaskVector) -> Self {
        let nan = Vec3::repeat(f64::NAN);
        let tracking = tool_tracking(tool, x, x_d).unwrap_or(ToolTracking {
            tip: nan,
            tip_desired: nan,
            tip_error: f64::NAN,
            axis_error: f64::NAN,
        });
        let (p, d) = (tracking.tip, tracking.tip_desired);
        Self {
            t,
            x: p.x,
            y: p.y,
            z: p.z,
            x_d: d.x,
            y_d: d.y,
            z_d: d.z,
            tip_error: tracking.tip_error,
            axis_error: tracking.axis_error,
        }
    }
}

impl Message for TcpSample {
    const TOPIC: Topic = Topic::Tcp;
}

json_struct! {
    /// `/contour` (`pm.Contour`): a machine-tool test's tool tip against
    /// the reference tip path (SPEC §7, `pm_sim::machine_test`).
    pub struct ContourSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// Phase of the reference on the path, φ_d(t) (rad).
        pub phase_d: f64,
        /// Phase of the path point nearest the tip (rad).
        pub phase: f64,
        /// Contour error: distance from the tip to the path (m).
        pub contour: f64,
        /// Signed deviation along the path's outward normal (m).
        pub deviation: f64,
    }
}

impl From<&ContourPoint> for ContourSample {
    fn from(p: &ContourPoint) -> Self {
        Self {
            t: p.t,
            phase_d: p.phase_d,
            phase: p.phase,
            contour: p.contour,
            deviation: p.deviation,
        }
    }
}

impl Message for ContourSample {
    const TOPIC: Topic = Topic::Contour;
}

json_struct! {
    /// `/path` (`pm.Path`): a CAM program's run (`pm-sim path`, SPEC §8)
    /// on the run's time base.
    pub struct PathSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// The reference's path position `s_d` (m).
        pub s: f64,
        /// The reference's tip speed (m/s).
        pub feed: f64,
        /// The machine's X axis, the part frame's offset from the head's
        /// frame along x_B (m; an ideal kinematic axis).
        pub axis_x: f64,
        /// The machine's Y axis, along y_B (m).
        pub axis_y: f64,
        /// Tip tracking error `|t(X) − t(X_d)|` (m).
        pub tracking: f64,
        /// Contour deviation: the tip's distance to the planned tip path
        /// near `s_d` (m).
        pub contour: f64,
        /// The feed override asked for (%).
        pub feed_override: f64,
        /// The rate of plan time `r = dτ/dt` the override and the hold
        /// move it at (1: the plan's timing).
        pub feed_rate: f64,
        /// Feed hold: 0 none, 1 stopping, 2 held.
        pub hold: u32,
    }
}

impl From<&PathPoint> for PathSample {
    fn from(p: &PathPoint) -> Self {
        Self {
            t: p.t,
            s: p.s,
            feed: p.feed,
            axis_x: p.axes[0],
            axis_y: p.axes[1],
            tracking: p.tracking,
            contour: p.contour,
            feed_override: p.feed_override,
            feed_rate: p.feed_rate,
            hold: p.hold,
        }
    }
}

impl Message for PathSample {
    const TOPIC: Topic = Topic::Path;
}

json_struct! {
    /// A body's inertia about its reference point, in the structured
    /// parameters' layout (`pm_core::regressor::structured_index`).
    pub struct InertiaEstimate {
        /// `I_xx` (kg·m²).
        pub ixx: f64,
        /// `I_xy` (kg·m²).
        pub ixy: f64,
        /// `I_xz` (kg·m²).
        pub ixz: f64,
        /// `I_yy` (kg·m²).
        pub iyy: f64,
        /// `I_yz` (kg·m²).
        pub iyz: f64,
        /// `I_zz` (kg·m²).
        pub izz: f64,
    }
}

json_struct! {
    /// The platform's estimates: mass and inertia about A.
    pub struct PlatformEstimate {
        /// Mass (kg).
        pub m: f64,
        /// Inertia about A in `A-uvw`.
        pub inertia: InertiaEstimate,
    }
}

json_struct! {
    /// The lower sublimb's estimates (shared by the four limbs): first
    /// moment and inertia about `B_i`.
    pub struct LowerEstimate {
        /// First moment `m_1 e_1` (kg·m).
        pub mz: f64,
        /// Inertia about `B_i`, limb frame.
        pub inertia: InertiaEstimate,
    }
}

json_struct! {
    /// The upper sublimb's estimates (shared by the four limbs): mass,
    /// first moment and inertia about `A_i`.
    pub struct UpperEstimate {
        /// Mass `m_2` (kg).
        pub m: f64,
        /// First moment `m_2 c_z` (kg·m; `c_z = −e_2`).
        pub mz: f64,
        /// Inertia about `A_i`, limb frame.
        pub inertia: InertiaEstimate,
    }
}

json_struct! {
    /// One limb's friction estimates (`pm_core::friction`'s law).
    pub struct FrictionEstimate {
        /// Viscous coefficient `c_v` (N·s/m).
        pub viscous: f64,
        /// Coulomb force `F_c` (N).
        pub coulomb: f64,
        /// Offset `f_0` (N).
        pub offset: f64,
    }
}

json_struct! {
    /// `/estimates` (`pm.Estimates`): the adaptive law's estimates θ̂ after
    /// a sample's update (`pm_core::control::adaptive`), one message per
    /// controller sample of a run with that law. The field paths are the
    /// structured parameters' names (`pm_sim::identification::structured_names`
    /// with `.inertia.` before an inertia entry: `platform.inertia.ixx`).
    pub struct EstimatesSample {
        /// Time since the start of the run (s).
        pub t: f64,
        /// The platform.
        pub platform: PlatformEstimate,
        /// The lower sublimb.
        pub lower: LowerEstimate,
        /// The upper sublimb.
        pub upper: UpperEstimate,
        /// Limb 1's friction.
        pub limb1: FrictionEstimate,
        /// Limb 2's friction.
        pub limb2: FrictionEstimate,
        /// Limb 3's friction.
        pub limb3: FrictionEstimate,
        /// Limb 4's friction.
        pub limb4: FrictionEstimate,
    }
}

impl InertiaEstimate {
    fn new(t: &StructuredVector, at: usize) -> Self {
        Self {
            ixx: t[at],
            ixy: t[at + 1],
            ixz: t[at + 2],
            iyy: t[at + 3],
            iyz: t[at + 4],
            izz: t[at + 5],
        }
    }

    fn write(&self, t: &mut StructuredVector, at: usize) {
        let v = [self.ixx, self.ixy, self.ixz, self.iyy, self.iyz, self.izz];
        t.fixed_rows_mut::<6>(at).copy_from_slice(&v);
    }
}

impl FrictionEstimate {
    fn new(t: &StructuredVector, limb: usize) -> Self {
        let f = STRUCTURED_FRICTION_OFFSET + 3 * limb;
        Self {
            viscous: t[f],
            coulomb: t[f + 1],
            offset: t[f + 2],
        }
    }

    fn write(&self, t: &mut StructuredVector, limb: usize) {
        let f = STRUCTURED_FRICTION_OFFSET + 3 * limb;
        t.fixed_rows_mut::<3>(f)
            .copy_from_slice(&[self.viscous, self.coulomb, self.offset]);
    }
}

impl EstimatesSample {
    /// The sample at time `t` (s) of the estimates `theta`
    /// (`pm_core::regressor::structured_index`'s layout).
    #[must_use]
    pub fn new(t: f64, theta: &StructuredVector) -> Self {
        Self {
            t,
            platform: PlatformEstimate {
                m: theta[0],
                inertia: InertiaEstimate::new(theta, 1),
            },
            lower: LowerEstimate {
                mz: theta[7],
                inertia: InertiaEstimate::new(theta, 8),
            },
            upper: UpperEstimate {
                m: theta[14],
                mz: theta[15],
                inertia: InertiaEstimate::new(theta, 16),
            },
            limb1: FrictionEstimate::new(theta, 0),
            limb2: FrictionEstimate::new(theta, 1),
            limb3: FrictionEstimate::new(theta, 2),
            limb4: FrictionEstimate::new(theta, 3),
        }
    }

    /// The estimates θ̂ back in `structured_index`'s layout.
    #[must_use]
    pub fn theta(&self) -> StructuredVector {
        let mut t = StructuredVector::zeros();
        t[0] = self.platform.m;
        self.platform.inertia.write(&mut t, 1);
        t[7] = self.lower.mz;
        self.lower.inertia.write(&mut t, 8);
        t[14] = self.upper.m;
        t[15] = self.upper.mz;
        self.upper.inertia.write(&mut t, 16);
        for (i, f) in [&self.limb1, &self.limb2, &self.limb3, &self.limb4]
            .into_iter()
            .enumerate()
        {
            f.write(&mut t, i);
        }
        t
    }
}

impl Message for EstimatesSample {
    const TOPIC: Topic = Topic::Estimates;
}

json_struct! {
    /// A time stamp as Foxglove's `time` type: `sec` + `nsec` since the
    /// recording's time origin.
    pub struct Time {
        /// Whole seconds (s).
        pub sec: u32,
        /// Nanoseconds within the second, 0 to 999 999 999 (ns).
        #[schemars(range(max = 999_999_999))]
        pub nsec: u32,
    }
}

impl Time {
    /// Nanoseconds per second.
    const NANOS: u64 = 1_000_000_000;

    /// The time `nanos` ns after the origin (seconds saturate at `u32::MAX`).
    #[must_use]
    pub fn from_nanos(nanos: u64) -> Self {
        Self {
            sec: u32::try_from(nanos / Self::NANOS).unwrap_or(u32::MAX),
            nsec: u32::try_from(nanos % Self::NANOS).unwrap_or(0),
        }
    }

    /// The time `seconds` s after the origin, rounded to the nearest ns;
    /// negative or NaN gives 0, too large saturates.
    #[must_use]
    pub fn from_secs_f64(seconds: f64) -> Self {
        // `as` saturates and maps NaN to 0.
        Self::from_nanos((seconds * 1e9).round() as u64)
    }

    /// The log time of a sample at `t` (s, on the reference's clock,
    /// negative during a lead-in) in a run whose first sample is at
    /// `origin` (s; `min(first t, 0)`): `t − origin`, so that log times
    /// never go below zero (`t` itself for a run without lead-in).
    #[must_use]
    pub fn since(t: f64, origin: f64) -> Self {
        Self::from_secs_f64(t - origin)
    }

    /// Nanoseconds since the origin (an MCAP log time).
    #[must_use]
    pub fn as_nanos(&self) -> u64 {
        u64::from(self.sec) * Self::NANOS + u64::from(self.nsec)
    }
}

json_struct! {
    /// Foxglove's `foxglove.Vector3`.
    pub struct Vector3 {
        /// x component.
        pub x: f64,
        /// y component.
        pub y: f64,
        /// z component.
        pub z: f64,
    }
}

json_struct! {
    /// Foxglove's `foxglove.Quaternion`, a unit quaternion `w + x i + y j + z k`.
    pub struct Quaternion {
        /// x (i) component.
        pub x: f64,
        /// y (j) component.
        pub y: f64,
        /// z (k) component.
        pub z: f64,
        /// w (real) component.
        pub w: f64,
    }
}

json_struct! {
    /// `/tf` (`foxglove.FrameTransform`, Foxglove's well-known schema): the
    /// pose of a child frame in a parent frame, so a 3D panel shows the
    /// platform moving. A point `p_c` in the child frame is
    /// `translation + rotation · p_c` in the parent frame.
    pub struct FrameTransform {
        /// Time of the transform.
        pub timestamp: Time,
        /// Name of the parent frame.
        pub parent_frame_id: String,
        /// Name of the child frame.
        pub child_frame_id: String,
        /// Position of the child frame's origin in the parent frame (m).
        pub translation: Vector3,
        /// Orientation of the child frame in the parent frame.
        pub rotation: Quaternion,
    }
}

impl FrameTransform {
    /// The platform frame [`PLATFORM_FRAME`] in the base frame [`BASE_FRAME`]:
    /// translation `p`, rotation `R` of `pose` (SPEC §1, eq 1).
    #[must_use]
    pub fn platform_in_base(timestamp: Time, pose: &Pose) -> Self {
        let rotation = nalgebra::Rotation3::from_matrix_unchecked(pose.rotation);
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(&rotation);
        Self {
            timestamp,
            parent_frame_id: BASE_FRAME.into(),
            child_frame_id: PLATFORM_FRAME.into(),
            translation: Vector3 {
                x: pose.position[0],
                y: pose.position[1],
                z: pose.position[2],
            },
            rotation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }
}

impl Message for FrameTransform {
    const TOPIC: Topic = Topic::Tf;
}
