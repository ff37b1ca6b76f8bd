//! The `protobuf` encoding of a recording ([`Encoding::Protobuf`]): the
//! message structs written and read as protobuf, guided by the channel's
//! descriptor, with the same serde derives the JSON encoding uses.
//!
//! * Schema: MCAP schema encoding `protobuf`, data a serialized
//!   `google.protobuf.FileDescriptorSet` ([`file_descriptor_set`]);
//!   Foxglove's own descriptors for `foxglove.FrameTransform` and
//!   `foxglove.SceneUpdate`, for the `pm.*` messages one derived from their
//!   JSON Schema ([`pm_descriptor_set`]), so both encodings come from the
//!   same struct.
//! * Messages: MCAP message encoding `protobuf`, proto3 wire format. A
//!   field at its default (`+0.0`, 0, `false`, `""`, empty) is left out as
//!   proto3 does; `-0.0`, NaN and the infinities are written as they are
//!   (8 bytes), so every value reads back bit for bit; NaN means "no
//!   value" (JSON leaves such a number out: `messages`, *Missing and
//!   non-finite values*).
//! * Mapping from the Rust (JSON) shape: a field by its name; Foxglove's
//!   time `{sec, nsec}` is `google.protobuf.Timestamp` / `Duration`
//!   `{seconds, nanos}`; a base64 string is a `bytes` field; an integer is
//!   an enum's number.
//!
//! [`Encoding::Protobuf`]: super::Encoding::Protobuf

mod de;
mod descriptor;
mod ser;

pub use descriptor::{Codec, file_descriptor_set, pm_descriptor_set};

use serde::Serialize;
use serde::de::DeserializeOwned;

/// Why a message or a descriptor could not be encoded or decoded as
/// protobuf.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ProtobufError {
    /// A descriptor cannot be built or compiled.
    #[error("protobuf schema: {0}")]
    Schema(String),
    /// A message does not fit its descriptor, or its bytes are not valid
    /// protobuf of it.
    #[error("protobuf message: {0}")]
    Message(String),
}

impl serde::ser::Error for ProtobufError {
    fn custom<T: core::fmt::Display>(msg: T) -> Self {
        Self::Message(msg.to_string())
    }
}

impl serde::de::Error for ProtobufError {
    fn custom<T: core::fmt::Display>(msg: T) -> Self {
        Self::Message(msg.to_string())
    }
}

/// Appends `message` encoded as `codec`'s root message to `out`.
///
/// # Errors
/// [`ProtobufError::Message`] if a field of `message` has no field of that
/// name in the descriptor or a value does not fit its field's type.
pub fn encode<M: Serialize + ?Sized>(
    codec: &Codec,
    message: &M,
    out: &mut Vec<u8>,
) -> Result<(), ProtobufError> {
    message.serialize(ser::MessageSerializer::new(codec, codec.root, out))
}

/// Decodes `bytes` as `codec`'s root message into `M`.
///
/// # Errors
/// [`ProtobufError::Message`] if the bytes are not valid protobuf of the
/// descriptor, or `M` has a field the descriptor lacks.
pub fn decode<M: DeserializeOwned>(codec: &Codec, bytes: &[u8]) -> Result<M, ProtobufError> {
    M::deserialize(de::MessageDeserializer::new(codec, codec.root, bytes))
}
