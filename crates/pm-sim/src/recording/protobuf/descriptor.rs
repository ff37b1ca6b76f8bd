//! The channels' protobuf descriptors: derived from the JSON Schema of the
//! project's own messages, Foxglove's for `foxglove.*`; and [`Codec`], a
//! descriptor compiled for encoding and decoding.

use std::collections::HashMap;

use foxglove::Encode;
use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};
use serde_json::Value;

use super::ProtobufError;
use crate::recording::messages::Topic;

/// The serialized `google.protobuf.FileDescriptorSet` of `topic`'s message,
/// the schema data of a protobuf channel (Foxglove's convention: the set
/// holds the message's file and every file it imports).
///
/// * `foxglove.FrameTransform` and `foxglove.SceneUpdate`: Foxglove's own
///   descriptors, as the `foxglove` crate ships them (its published
///   `.proto` files compiled), so names and field numbers are Foxglove's.
/// * Every `pm.*` message: [`pm_descriptor_set`] of its JSON Schema.
///
/// # Errors
/// [`ProtobufError::Schema`] if the JSON Schema holds a type without a
/// protobuf counterpart.
pub fn file_descriptor_set(topic: Topic) -> Result<Vec<u8>, ProtobufError> {
    let foxglove = match topic {
        Topic::Tf => foxglove::schemas::FrameTransform::get_schema(),
        Topic::Scene => foxglove::schemas::SceneUpdate::get_schema(),
        _ => return Ok(pm_descriptor_set(topic)?.encode_to_vec()),
    };
    foxglove
        .map(|schema| schema.data.into_owned())
        .ok_or_else(|| ProtobufError::Schema(format!("no protobuf schema for {}", topic.name())))
}

/// The descriptor set of a `pm.*` topic, derived from its JSON Schema
/// ([`Topic::json_schema`]) so that the two cannot disagree: one proto3
/// file `pm/<Name>.proto` in package `pm` with one message named after the
/// schema, whose fields are the schema's properties in their order,
/// numbered from 1:
///
/// | JSON Schema | protobuf |
/// |---|---|
/// | `number` | `double` |
/// | `integer`, `format` `uint32` (`uint8`, `uint16`) | `uint32` |
/// | `integer`, `format` `int32` (`int8`, `int16`) | `int32` |
/// | `integer`, `format` `uint64` (`uint`) | `uint64` |
/// | `integer`, other or no `format` | `int64` |
/// | `boolean` | `bool` |
/// | `string` (`contentEncoding` `base64`: `bytes`) | `string` |
/// | `object` | a nested message named after the property (`platform` → `Platform`) |
/// | `array` | `repeated` of its `items` |
///
/// Field numbers follow the struct's field order: each file carries its
/// own descriptor, so a reader never depends on them staying the same.
///
/// # Errors
/// [`ProtobufError::Schema`] for any other JSON Schema type.
pub fn pm_descriptor_set(topic: Topic) -> Result<FileDescriptorSet, ProtobufError> {
    let full_name = topic.schema_name();
    let (package, name) = full_name.rsplit_once('.').unwrap_or(("", full_name));
    let message = message_from_schema(&format!(".{package}"), name, &topic.json_schema())?;
    Ok(FileDescriptorSet {
        file: vec![FileDescriptorProto {
            name: Some(format!("{}.proto", full_name.replace('.', "/"))),
            package: Some(package.into()),
            message_type: vec![message],
            syntax: Some("proto3".into()),
            ..FileDescriptorProto::default()
        }],
    })
}

/// The message `name` in `scope` (the package or enclosing message's full
/// name, with its leading dot) of an object `schema`.
fn message_from_schema(
    scope: &str,
    name: &str,
    schema: &Value,
) -> Result<DescriptorProto, ProtobufError> {
    let full_name = format!("{scope}.{name}");
    let bad = |what: &str| ProtobufError::Schema(format!("{full_name}: {what}"));
    let properties = schema
        .get("properties")
        .and_then(Value::as_object)
        .ok_or_else(|| bad("an object schema without properties"))?;
    let mut message = DescriptorProto {
        name: Some(name.into()),
        ..DescriptorProto::default()
    };
    for (number, (property, field_schema)) in (1..).zip(properties) {
        let (label, items) = if field_schema.get("type").and_then(Value::as_str) == Some("array") {
            let items = field_schema
                .get("items")
                .ok_or_else(|| bad(&format!("array {property} without items")))?;
            (Label::Repeated, items)
        } else {
            (Label::Optional, field_schema)
        };
        let (r#type, type_name) = match field_type(items) {
            Some(Type::Message) => {
                let nested = message_from_schema(&full_name, &upper_camel_case(property), items)?;
                let type_name = format!("{full_name}.{}", nested.name());
                message.nested_type.push(nested);
                (Type::Message, Some(type_name))
            }
            Some(t) => (t, None),
            None => return Err(bad(&format!("{property}: no protobuf type for {items}"))),
        };
        message.field.push(FieldDescriptorProto {
            name: Some(property.clone()),
            number: Some(number),
            label: Some(label.into()),
            r#type: Some(r#type.into()),
            type_name,
            ..FieldDescriptorProto::default()
        });
    }
    Ok(message)
}

/// The protobuf type of a non-array JSON Schema (see [`pm_descriptor_set`]).
fn field_type(schema: &Value) -> Option<Type> {
    let format = schema.get("format").and_then(Value::as_str);
    Some(match schema.get("type")?.as_str()? {
        "number" => Type::Double,
        "integer" => match format {
            Some("uint8" | "uint16" | "uint32") => Type::Uint32,
            Some("int8" | "int16" | "int32") => Type::Int32,
            Some("uint64" | "uint") => Type::Uint64,
            _ => Type::Int64,
        },
        "boolean" => Type::Bool,
        "string" if schema.get("contentEncoding").and_then(Value::as_str) == Some("base64") => {
            Type::Bytes
        }
        "string" => Type::String,
        "object" => Type::Message,
        _ => return None,
    })
}

fn upper_camel_case(snake: &str) -> String {
    snake
        .split('_')
        .flat_map(|word| {
            let mut chars = word.chars();
            chars
                .next()
                .map(|c| c.to_ascii_uppercase())
                .into_iter()
                .chain(chars)
        })
        .collect()
}

/// How a field's values are written on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Double,
    Float,
    Int32,
    Int64,
    UInt32,
    UInt64,
    SInt32,
    SInt64,
    Fixed32,
    Fixed64,
    SFixed32,
    SFixed64,
    Bool,
    /// An enum, written as its `int32` number.
    Enum,
    String,
    Bytes,
    /// A message: an index into [`Codec::messages`].
    Message(usize),
}

/// One field of a [`MessageTable`].
#[derive(Debug, Clone)]
pub(crate) struct FieldTable {
    /// The name the Rust message (and the JSON encoding) gives the field.
    pub(crate) name: String,
    pub(crate) number: u32,
    pub(crate) kind: Kind,
    pub(crate) repeated: bool,
}

/// One message type of a [`Codec`].
#[derive(Debug, Clone)]
pub(crate) struct MessageTable {
    pub(crate) full_name: String,
    pub(crate) fields: Vec<FieldTable>,
}

impl MessageTable {
    /// The field the Rust message calls `name`: the one at `hint` (the
    /// next in order, as serde writes them) or else by search.
    pub(crate) fn field_named(&self, name: &str, hint: usize) -> Option<usize> {
        match self.fields.get(hint) {
            Some(f) if f.name == name => Some(hint),
            _ => self.fields.iter().position(|f| f.name == name),
        }
    }

    /// The field numbered `number`.
    pub(crate) fn field_numbered(&self, number: u32) -> Option<usize> {
        self.fields.iter().position(|f| f.number == number)
    }
}

/// A channel's descriptor set compiled for encoding and decoding one root
/// message type.
#[derive(Debug, Clone)]
pub struct Codec {
    pub(crate) messages: Vec<MessageTable>,
    pub(crate) root: usize,
}

/// Field names of Foxglove's time types: its JSON Schemas (and so the Rust
/// [`Time`](crate::recording::Time) and scene `Duration`) spell
/// `google.protobuf.Timestamp` and `google.protobuf.Duration` as
/// `{sec, nsec}`, protobuf as `{seconds, nanos}`.
fn json_name(message: &str, field: &str) -> String {
    match (message, field) {
        ("google.protobuf.Timestamp" | "google.protobuf.Duration", "seconds") => "sec".into(),
        ("google.protobuf.Timestamp" | "google.protobuf.Duration", "nanos") => "nsec".into(),
        _ => field.into(),
    }
}

impl Codec {
    /// Compiles the message `message` (full name, e.g. `pm.Task`) of the
    /// serialized `FileDescriptorSet` `descriptor_set`.
    ///
    /// # Errors
    /// [`ProtobufError::Schema`] if the set does not decode, lacks the
    /// message or a type it refers to, or uses groups.
    pub fn new(descriptor_set: &[u8], message: &str) -> Result<Self, ProtobufError> {
        let set = FileDescriptorSet::decode(descriptor_set)
            .map_err(|e| ProtobufError::Schema(format!("not a FileDescriptorSet: {e}")))?;
        let mut protos = Vec::new();
        for file in &set.file {
            let package = file.package();
            for m in &file.message_type {
                collect(package, m, &mut protos);
            }
        }
        let index: HashMap<&str, usize> = protos
            .iter()
            .enumerate()
            .map(|(i, (name, _))| (name.as_str(), i))
            .collect();
        let mut messages = Vec::with_capacity(protos.len());
        for (full_name, proto) in &protos {
            let mut fields = Vec::with_capacity(proto.field.len());
            for f in &proto.field {
                let bad =
                    |what: &str| ProtobufError::Schema(format!("{full_name}.{}: {what}", f.name()));
                let number = u32::try_from(f.number()).map_err(|_| bad("negative number"))?;
                let resolve = || {
                    let name = f.type_name().trim_start_matches('.');
                    index
                        .get(name)
                        .copied()
                        .ok_or_else(|| bad(&format!("unknown type {name}")))
                };
                let kind = match f.r#type() {
                    Type::Double => Kind::Double,
                    Type::Float => Kind::Float,
                    Type::Int32 => Kind::Int32,
                    Type::Int64 => Kind::Int64,
                    Type::Uint32 => Kind::UInt32,
                    Type::Uint64 => Kind::UInt64,
                    Type::Sint32 => Kind::SInt32,
                    Type::Sint64 => Kind::SInt64,
                    Type::Fixed32 => Kind::Fixed32,
                    Type::Fixed64 => Kind::Fixed64,
                    Type::Sfixed32 => Kind::SFixed32,
                    Type::Sfixed64 => Kind::SFixed64,
                    Type::Bool => Kind::Bool,
                    Type::Enum => Kind::Enum,
                    Type::String => Kind::String,
                    Type::Bytes => Kind::Bytes,
                    Type::Message => Kind::Message(resolve()?),
                    Type::Group => return Err(bad("groups are not supported")),
                };
                fields.push(FieldTable {
                    name: json_name(full_name, f.name()),
                    number,
                    kind,
                    repeated: f.label() == Label::Repeated,
                });
            }
            messages.push(MessageTable {
                full_name: full_name.clone(),
                fields,
            });
        }
        let root = index
            .get(message)
            .copied()
            .ok_or_else(|| ProtobufError::Schema(format!("no message {message} in the set")))?;
        Ok(Self { messages, root })
    }
}

/// Every message of `m` (itself and its nested types), full names without
/// the leading dot.
fn collect<'a>(scope: &str, m: &'a DescriptorProto, out: &mut Vec<(String, &'a DescriptorProto)>) {
    let name = if scope.is_empty() {
        m.name().to_owned()
    } else {
        format!("{scope}.{}", m.name())
    };
    for nested in &m.nested_type {
        collect(&name, nested, out);
    }
    out.push((name, m));
}
