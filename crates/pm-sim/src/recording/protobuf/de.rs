//! protobuf → serde: a `Deserializer` that reads a message's wire format
//! through its descriptor into a message struct.

use base64::Engine as _;
use serde::de::value::StrDeserializer;
use serde::de::{self, DeserializeSeed, IntoDeserializer, MapAccess, SeqAccess, Visitor};
use serde::forward_to_deserialize_any;

use super::ProtobufError;
use super::descriptor::{Codec, FieldTable, Kind};

type Result<T> = core::result::Result<T, ProtobufError>;

fn malformed(what: impl core::fmt::Display) -> ProtobufError {
    ProtobufError::Message(what.to_string())
}

/// One field's value as found on the wire.
#[derive(Debug, Clone, Copy)]
enum Raw<'de> {
    Varint(u64),
    Fixed64(u64),
    Fixed32(u32),
    Len(&'de [u8]),
}

/// Reads protobuf wire data front to back.
struct Cursor<'de> {
    bytes: &'de [u8],
}

impl<'de> Cursor<'de> {
    fn varint(&mut self) -> Result<u64> {
        let mut value = 0_u64;
        for (i, &b) in self.bytes.iter().enumerate().take(10) {
            value |= u64::from(b & 0x7f) << (7 * i);
            if b < 0x80 {
                self.bytes = self.bytes.get(i + 1..).unwrap_or_default();
                return Ok(value);
            }
        }
        Err(malformed("truncated or overlong varint"))
    }

    fn take(&mut self, n: usize) -> Result<&'de [u8]> {
        if n > self.bytes.len() {
            return Err(malformed(format!(
                "{n} bytes wanted, {} left",
                self.bytes.len()
            )));
        }
        let (head, tail) = self.bytes.split_at(n);
        self.bytes = tail;
        Ok(head)
    }

    fn fixed64(&mut self) -> Result<u64> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes(b.try_into().map_err(malformed)?))
    }

    fn fixed32(&mut self) -> Result<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes(b.try_into().map_err(malformed)?))
    }

    /// One value of a packed field of `kind`.
    fn packed(&mut self, kind: Kind) -> Result<Raw<'de>> {
        Ok(match wire_type(kind) {
            WireType::Fixed64 => Raw::Fixed64(self.fixed64()?),
            WireType::Fixed32 => Raw::Fixed32(self.fixed32()?),
            _ => Raw::Varint(self.varint()?),
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum WireType {
    Varint,
    Fixed64,
    Len,
    Fixed32,
}

fn wire_type(kind: Kind) -> WireType {
    match kind {
        Kind::Double | Kind::Fixed64 | Kind::SFixed64 => WireType::Fixed64,
        Kind::Float | Kind::Fixed32 | Kind::SFixed32 => WireType::Fixed32,
        Kind::String | Kind::Bytes | Kind::Message(_) => WireType::Len,
        _ => WireType::Varint,
    }
}

/// The fields of a message's bytes: (field index, value), sorted by field
/// index, in wire order within a field. Unknown field numbers are skipped.
fn parse<'de>(codec: &Codec, message: usize, bytes: &'de [u8]) -> Result<Vec<(usize, Raw<'de>)>> {
    let table = &codec.messages[message];
    let mut cursor = Cursor { bytes };
    let mut fields = Vec::with_capacity(table.fields.len());
    while !cursor.bytes.is_empty() {
        let tag = cursor.varint()?;
        let number = u32::try_from(tag >> 3).map_err(malformed)?;
        let raw = match tag & 7 {
            0 => Raw::Varint(cursor.varint()?),
            1 => Raw::Fixed64(cursor.fixed64()?),
            2 => {
                let len = usize::try_from(cursor.varint()?).map_err(malformed)?;
                Raw::Len(cursor.take(len)?)
            }
            5 => Raw::Fixed32(cursor.fixed32()?),
            w => return Err(malformed(format!("wire type {w} of field {number}"))),
        };
        if let Some(i) = table.field_numbered(number) {
            fields.push((i, raw));
        }
    }
    fields.sort_by_key(|&(i, _)| i);
    Ok(fields)
}

/// Reads a message: a struct (or, for `deserialize_any`, a map of every
/// field of the descriptor).
pub(super) struct MessageDeserializer<'de> {
    codec: &'de Codec,
    message: usize,
    bytes: &'de [u8],
}

impl<'de> MessageDeserializer<'de> {
    pub(super) fn new(codec: &'de Codec, message: usize, bytes: &'de [u8]) -> Self {
        Self {
            codec,
            message,
            bytes,
        }
    }

    fn fields<V: Visitor<'de>>(self, names: Names, visitor: V) -> Result<V::Value> {
        visitor.visit_map(FieldsAccess {
            codec: self.codec,
            message: self.message,
            raws: parse(self.codec, self.message, self.bytes)?,
            names,
            current: None,
        })
    }
}

impl<'de> de::Deserializer<'de> for MessageDeserializer<'de> {
    type Error = ProtobufError;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        let n = self.codec.messages[self.message].fields.len();
        self.fields(Names::All(0..n), visitor)
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value> {
        self.fields(Names::Rust(fields.iter()), visitor)
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        visitor.visit_some(self)
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        visitor: V,
    ) -> Result<V::Value> {
        visitor.visit_newtype_struct(self)
    }

    forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf unit unit_struct seq tuple tuple_struct map enum identifier ignored_any
    }
}

/// The fields a [`FieldsAccess`] hands out.
enum Names {
    /// The Rust struct's, looked up by name: every one of them must be in
    /// the descriptor (a field it lacks reads as its default otherwise).
    Rust(core::slice::Iter<'static, &'static str>),
    /// Every field of the descriptor, by index.
    All(core::ops::Range<usize>),
}

struct FieldsAccess<'de> {
    codec: &'de Codec,
    message: usize,
    raws: Vec<(usize, Raw<'de>)>,
    names: Names,
    current: Option<usize>,
}

impl<'de> MapAccess<'de> for FieldsAccess<'de> {
    type Error = ProtobufError;

    fn next_key_seed<K: DeserializeSeed<'de>>(&mut self, seed: K) -> Result<Option<K::Value>> {
        let codec = self.codec;
        let table = &codec.messages[self.message];
        let (index, name) = match &mut self.names {
            Names::Rust(names) => {
                let Some(&name) = names.next() else {
                    return Ok(None);
                };
                let index = table
                    .field_named(name, self.current.map_or(0, |i| i + 1))
                    .ok_or_else(|| malformed(format!("{} has no field {name}", table.full_name)))?;
                (index, name)
            }
            Names::All(indices) => {
                let Some(index) = indices.next() else {
                    return Ok(None);
                };
                (index, table.fields[index].name.as_str())
            }
        };
        self.current = Some(index);
        let key: StrDeserializer<'_, ProtobufError> = name.into_deserializer();
        seed.deserialize(key).map(Some)
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value> {
        let index = self
            .current
            .ok_or_else(|| malformed("a value asked for before its key"))?;
        let from = self.raws.partition_point(|&(i, _)| i < index);
        let to = self.raws.partition_point(|&(i, _)| i <= index);
        let raws: Vec<Raw<'de>> = self.raws[from..to].iter().map(|&(_, r)| r).collect();
        let codec = self.codec;
        seed.deserialize(FieldDeserializer {
            codec,
            field: &codec.messages[self.message].fields[index],
            raws,
        })
    }
}

/// Reads one field: its last value (singular) or all of them (repeated),
/// its default when absent.
struct FieldDeserializer<'de> {
    codec: &'de Codec,
    field: &'de FieldTable,
    raws: Vec<Raw<'de>>,
}

impl<'de> de::Deserializer<'de> for FieldDeserializer<'de> {
    type Error = ProtobufError;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        if self.field.repeated {
            return visitor.visit_seq(ElementsAccess {
                codec: self.codec,
                field: self.field,
                raws: self.raws.into_iter(),
                packed: None,
            });
        }
        value(self.codec, self.field, self.raws.last().copied()).deserialize_any(visitor)
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value> {
        if self.field.repeated {
            return self.deserialize_any(visitor);
        }
        value(self.codec, self.field, self.raws.last().copied())
            .deserialize_struct(name, fields, visitor)
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        visitor.visit_some(self)
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        visitor: V,
    ) -> Result<V::Value> {
        visitor.visit_newtype_struct(self)
    }

    forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf unit unit_struct seq tuple tuple_struct map enum identifier ignored_any
    }
}

fn value<'de>(
    codec: &'de Codec,
    field: &'de FieldTable,
    raw: Option<Raw<'de>>,
) -> ValueDeserializer<'de> {
    ValueDeserializer { codec, field, raw }
}

/// The elements of a repeated field, packed or not.
struct ElementsAccess<'de> {
    codec: &'de Codec,
    field: &'de FieldTable,
    raws: std::vec::IntoIter<Raw<'de>>,
    /// The rest of the packed run being read.
    packed: Option<Cursor<'de>>,
}

impl<'de> SeqAccess<'de> for ElementsAccess<'de> {
    type Error = ProtobufError;

    fn next_element_seed<T: DeserializeSeed<'de>>(&mut self, seed: T) -> Result<Option<T::Value>> {
        let kind = self.field.kind;
        loop {
            if let Some(cursor) = &mut self.packed {
                if !cursor.bytes.is_empty() {
                    let raw = cursor.packed(kind)?;
                    return seed
                        .deserialize(value(self.codec, self.field, Some(raw)))
                        .map(Some);
                }
                self.packed = None;
            }
            match self.raws.next() {
                None => return Ok(None),
                Some(Raw::Len(bytes)) if wire_type(kind) != WireType::Len => {
                    self.packed = Some(Cursor { bytes });
                }
                Some(raw) => {
                    return seed
                        .deserialize(value(self.codec, self.field, Some(raw)))
                        .map(Some);
                }
            }
        }
    }
}

/// Reads one value of a field (`None`: the field's default).
struct ValueDeserializer<'de> {
    codec: &'de Codec,
    field: &'de FieldTable,
    raw: Option<Raw<'de>>,
}

impl<'de> ValueDeserializer<'de> {
    fn wrong_wire_type(&self) -> ProtobufError {
        malformed(format!(
            "field {} ({:?}) has a value of another wire type",
            self.field.name, self.field.kind
        ))
    }

    fn message(&self, message: usize) -> Result<MessageDeserializer<'de>> {
        match self.raw {
            None => Ok(MessageDeserializer::new(self.codec, message, &[])),
            Some(Raw::Len(bytes)) => Ok(MessageDeserializer::new(self.codec, message, bytes)),
            Some(_) => Err(self.wrong_wire_type()),
        }
    }
}

impl<'de> de::Deserializer<'de> for ValueDeserializer<'de> {
    type Error = ProtobufError;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        let kind = self.field.kind;
        if let Kind::Message(m) = kind {
            return self.message(m)?.deserialize_any(visitor);
        }
        let raw = match self.raw {
            Some(raw) => raw,
            None => match wire_type(kind) {
                WireType::Fixed64 => Raw::Fixed64(0),
                WireType::Fixed32 => Raw::Fixed32(0),
                WireType::Len => Raw::Len(&[]),
                WireType::Varint => Raw::Varint(0),
            },
        };
        match (kind, raw) {
            (Kind::Double, Raw::Fixed64(b)) => visitor.visit_f64(f64::from_bits(b)),
            (Kind::Float, Raw::Fixed32(b)) => visitor.visit_f32(f32::from_bits(b)),
            (Kind::Fixed64, Raw::Fixed64(b)) => visitor.visit_u64(b),
            (Kind::SFixed64, Raw::Fixed64(b)) => visitor.visit_i64(b as i64),
            (Kind::Fixed32, Raw::Fixed32(b)) => visitor.visit_u32(b),
            (Kind::SFixed32, Raw::Fixed32(b)) => visitor.visit_i32(b as i32),
            (Kind::Int32 | Kind::Enum, Raw::Varint(v)) => visitor.visit_i32(v as i32),
            (Kind::Int64, Raw::Varint(v)) => visitor.visit_i64(v as i64),
            (Kind::UInt32, Raw::Varint(v)) => visitor.visit_u32(v as u32),
            (Kind::UInt64, Raw::Varint(v)) => visitor.visit_u64(v),
            (Kind::SInt32, Raw::Varint(v)) => {
                let v = v as u32;
                visitor.visit_i32((v >> 1) as i32 ^ -((v & 1) as i32))
            }
            (Kind::SInt64, Raw::Varint(v)) => {
                visitor.visit_i64((v >> 1) as i64 ^ -((v & 1) as i64))
            }
            (Kind::Bool, Raw::Varint(v)) => visitor.visit_bool(v != 0),
            (Kind::String, Raw::Len(b)) => visitor.visit_borrowed_str(
                core::str::from_utf8(b)
                    .map_err(|e| malformed(format!("field {}: {e}", self.field.name)))?,
            ),
            // The Rust (JSON) shape of a `bytes` field: base64.
            (Kind::Bytes, Raw::Len(b)) => {
                visitor.visit_string(base64::engine::general_purpose::STANDARD.encode(b))
            }
            _ => Err(self.wrong_wire_type()),
        }
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value> {
        match self.field.kind {
            Kind::Message(m) => self.message(m)?.deserialize_struct(name, fields, visitor),
            _ => self.deserialize_any(visitor),
        }
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        visitor.visit_some(self)
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        visitor: V,
    ) -> Result<V::Value> {
        visitor.visit_newtype_struct(self)
    }

    forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf unit unit_struct seq tuple tuple_struct map enum identifier ignored_any
    }
}
