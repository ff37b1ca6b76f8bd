//! serde → protobuf: a `Serializer` that writes a message struct as the
//! wire format of its descriptor.

use base64::Engine as _;
use serde::Serialize;
use serde::ser::{self, Impossible, SerializeSeq, SerializeStruct};

use super::ProtobufError;
use super::descriptor::{Codec, FieldTable, Kind};

type Result<T> = core::result::Result<T, ProtobufError>;

/// Protobuf wire types.
const VARINT: u64 = 0;
const FIXED64: u64 = 1;
const LEN: u64 = 2;
const FIXED32: u64 = 5;

/// Appends `value` as a base-128 varint.
pub(super) fn write_varint(out: &mut Vec<u8>, mut value: u64) {
    while value >= 0x80 {
        out.push((value as u8) | 0x80);
        value >>= 7;
    }
    out.push(value as u8);
}

fn write_tag(out: &mut Vec<u8>, number: u32, wire_type: u64) {
    write_varint(out, (u64::from(number) << 3) | wire_type);
}

/// Inserts the length of `out[start..]` as a varint at `start`.
fn prefix_length(out: &mut Vec<u8>, start: usize) {
    let mut len = Vec::with_capacity(10);
    write_varint(&mut len, (out.len() - start) as u64);
    out.splice(start..start, len);
}

fn mismatch(field: &FieldTable, what: &str) -> ProtobufError {
    ProtobufError::Message(format!(
        "field {} ({:?}{}) cannot hold {what}",
        field.name,
        field.kind,
        if field.repeated { ", repeated" } else { "" }
    ))
}

/// Writes a message: accepts only a struct.
pub(super) struct MessageSerializer<'a> {
    codec: &'a Codec,
    message: usize,
    out: &'a mut Vec<u8>,
}

impl<'a> MessageSerializer<'a> {
    pub(super) fn new(codec: &'a Codec, message: usize, out: &'a mut Vec<u8>) -> Self {
        Self {
            codec,
            message,
            out,
        }
    }

    fn not_a_struct(&self) -> ProtobufError {
        ProtobufError::Message(format!(
            "{} must be written from a struct",
            self.codec.messages[self.message].full_name
        ))
    }
}

/// The serializer methods a serializer refuses: `$($name($arg: $ty))*`.
macro_rules! refuse {
    ($why:ident; $($name:ident($($arg:ident: $ty:ty),*))*) => {$(
        fn $name(self, $(_: $ty),*) -> Result<Self::Ok> {
            Err(self.$why())
        }
    )*};
}

/// The compound serializer methods a serializer refuses.
macro_rules! refuse_compounds {
    ($why:ident) => {
        type SerializeTuple = Impossible<(), ProtobufError>;
        type SerializeTupleStruct = Impossible<(), ProtobufError>;
        type SerializeTupleVariant = Impossible<(), ProtobufError>;
        type SerializeMap = Impossible<(), ProtobufError>;
        type SerializeStructVariant = Impossible<(), ProtobufError>;

        fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<()> {
            Err(self.$why())
        }
        fn serialize_newtype_variant<T: ?Sized + Serialize>(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: &T,
        ) -> Result<()> {
            Err(self.$why())
        }
        fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple> {
            Err(self.$why())
        }
        fn serialize_tuple_struct(
            self,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeTupleStruct> {
            Err(self.$why())
        }
        fn serialize_tuple_variant(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeTupleVariant> {
            Err(self.$why())
        }
        fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap> {
            Err(self.$why())
        }
        fn serialize_struct_variant(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeStructVariant> {
            Err(self.$why())
        }
    };
}

impl<'a> ser::Serializer for MessageSerializer<'a> {
    type Ok = ();
    type Error = ProtobufError;
    type SerializeSeq = Impossible<(), ProtobufError>;
    type SerializeStruct = StructWriter<'a>;

    /// Protobuf is a compact format: an absent number is written as it is
    /// (NaN), not left out as JSON leaves it (`messages`, *Missing and
    /// non-finite values*).
    fn is_human_readable(&self) -> bool {
        false
    }

    refuse_compounds!(not_a_struct);
    refuse! { not_a_struct;
        serialize_bool(v: bool) serialize_i8(v: i8) serialize_i16(v: i16) serialize_i32(v: i32)
        serialize_i64(v: i64) serialize_u8(v: u8) serialize_u16(v: u16) serialize_u32(v: u32)
        serialize_u64(v: u64) serialize_f32(v: f32) serialize_f64(v: f64) serialize_char(v: char)
        serialize_str(v: &str) serialize_bytes(v: &[u8]) serialize_none() serialize_unit()
        serialize_unit_struct(v: &'static str)
    }

    fn serialize_some<T: ?Sized + Serialize>(self, value: &T) -> Result<()> {
        value.serialize(self)
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<()> {
        value.serialize(self)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq> {
        Err(self.not_a_struct())
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<StructWriter<'a>> {
        Ok(StructWriter {
            codec: self.codec,
            message: self.message,
            out: self.out,
            next: 0,
            length_at: None,
        })
    }
}

/// Writes the fields of one message, looked up by name.
pub(super) struct StructWriter<'a> {
    codec: &'a Codec,
    message: usize,
    out: &'a mut Vec<u8>,
    /// The field after the last one written (serde writes them in order).
    next: usize,
    /// Where the length prefix goes (a nested message), if any.
    length_at: Option<usize>,
}

impl SerializeStruct for StructWriter<'_> {
    type Ok = ();
    type Error = ProtobufError;

    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<()> {
        let codec = self.codec;
        let table = &codec.messages[self.message];
        let i = table.field_named(key, self.next).ok_or_else(|| {
            ProtobufError::Message(format!("{} has no field {key}", table.full_name))
        })?;
        self.next = i + 1;
        value.serialize(FieldSerializer {
            codec,
            field: &table.fields[i],
            out: &mut *self.out,
            mode: Mode::Single,
        })
    }

    fn end(self) -> Result<()> {
        if let Some(start) = self.length_at {
            prefix_length(self.out, start);
        }
        Ok(())
    }
}

/// How a [`FieldSerializer`] writes a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// A singular field: tagged, left out at its default (proto3).
    Single,
    /// An element of a repeated field of messages, strings or bytes:
    /// tagged, always written.
    Element,
    /// An element of a packed repeated scalar field: untagged.
    Packed,
}

/// A scalar value as serde hands it over.
#[derive(Debug, Clone, Copy)]
enum Scalar {
    Bool(bool),
    Int(i128),
    Float(f64),
}

/// Writes one value of `field`.
struct FieldSerializer<'a> {
    codec: &'a Codec,
    field: &'a FieldTable,
    out: &'a mut Vec<u8>,
    mode: Mode,
}

impl FieldSerializer<'_> {
    fn unsupported(&self) -> ProtobufError {
        mismatch(self.field, "this value")
    }

    fn scalar(self, value: Scalar) -> Result<()> {
        let f = self.field;
        let int = |what: &str| match value {
            Scalar::Int(i) => Ok(i),
            _ => Err(mismatch(f, what)),
        };
        let range = |_| mismatch(f, &format!("{value:?} (out of range)"));
        let (wire_type, bits) = match f.kind {
            Kind::Double => match value {
                Scalar::Float(v) => (FIXED64, v.to_bits()),
                _ => return Err(mismatch(f, &format!("{value:?}"))),
            },
            Kind::Float => match value {
                // Only a value that a float holds exactly: no silent rounding.
                Scalar::Float(v) if v.is_nan() || f64::from(v as f32) == v => {
                    (FIXED32, u64::from((v as f32).to_bits()))
                }
                _ => return Err(mismatch(f, &format!("{value:?}"))),
            },
            Kind::Bool => match value {
                Scalar::Bool(b) => (VARINT, u64::from(b)),
                _ => return Err(mismatch(f, &format!("{value:?}"))),
            },
            Kind::Int32 | Kind::Enum => {
                let v = i32::try_from(int("a non-integer")?).map_err(range)?;
                (VARINT, i64::from(v) as u64)
            }
            Kind::Int64 => (
                VARINT,
                i64::try_from(int("a non-integer")?).map_err(range)? as u64,
            ),
            Kind::UInt32 => (
                VARINT,
                u64::from(u32::try_from(int("a non-integer")?).map_err(range)?),
            ),
            Kind::UInt64 => (VARINT, u64::try_from(int("a non-integer")?).map_err(range)?),
            Kind::SInt32 => {
                let v = i32::try_from(int("a non-integer")?).map_err(range)?;
                (VARINT, u64::from(((v << 1) ^ (v >> 31)) as u32))
            }
            Kind::SInt64 => {
                let v = i64::try_from(int("a non-integer")?).map_err(range)?;
                (VARINT, ((v << 1) ^ (v >> 63)) as u64)
            }
            Kind::Fixed32 => (
                FIXED32,
                u64::from(u32::try_from(int("a non-integer")?).map_err(range)?),
            ),
            Kind::SFixed32 => (
                FIXED32,
                u64::from(i32::try_from(int("a non-integer")?).map_err(range)? as u32),
            ),
            Kind::Fixed64 => (
                FIXED64,
                u64::try_from(int("a non-integer")?).map_err(range)?,
            ),
            Kind::SFixed64 => (
                FIXED64,
                i64::try_from(int("a non-integer")?).map_err(range)? as u64,
            ),
            Kind::String | Kind::Bytes | Kind::Message(_) => {
                return Err(mismatch(f, &format!("{value:?}")));
            }
        };
        // The default is all-zero bits for every scalar type (+0.0 for a
        // double: -0.0 is written).
        if self.mode == Mode::Single && bits == 0 {
            return Ok(());
        }
        if self.mode != Mode::Packed {
            write_tag(self.out, f.number, wire_type);
        }
        match wire_type {
            FIXED64 => self.out.extend_from_slice(&bits.to_le_bytes()),
            FIXED32 => self.out.extend_from_slice(&(bits as u32).to_le_bytes()),
            _ => write_varint(self.out, bits),
        }
        Ok(())
    }

    fn length_delimited(self, bytes: &[u8]) -> Result<()> {
        if self.mode == Mode::Packed {
            return Err(self.unsupported());
        }
        if self.mode == Mode::Single && bytes.is_empty() {
            return Ok(());
        }
        write_tag(self.out, self.field.number, LEN);
        write_varint(self.out, bytes.len() as u64);
        self.out.extend_from_slice(bytes);
        Ok(())
    }
}

impl<'a> ser::Serializer for FieldSerializer<'a> {
    type Ok = ();
    type Error = ProtobufError;
    type SerializeSeq = SeqWriter<'a>;
    type SerializeStruct = StructWriter<'a>;

    /// As [`MessageSerializer`]'s: compact.
    fn is_human_readable(&self) -> bool {
        false
    }

    refuse_compounds!(unsupported);
    refuse! { unsupported;
        serialize_char(v: char) serialize_unit() serialize_unit_struct(v: &'static str)
    }

    fn serialize_bool(self, v: bool) -> Result<()> {
        self.scalar(Scalar::Bool(v))
    }
    fn serialize_i8(self, v: i8) -> Result<()> {
        self.scalar(Scalar::Int(v.into()))
    }
    fn serialize_i16(self, v: i16) -> Result<()> {
        self.scalar(Scalar::Int(v.into()))
    }
    fn serialize_i32(self, v: i32) -> Result<()> {
        self.scalar(Scalar::Int(v.into()))
    }
    fn serialize_i64(self, v: i64) -> Result<()> {
        self.scalar(Scalar::Int(v.into()))
    }
    fn serialize_u8(self, v: u8) -> Result<()> {
        self.scalar(Scalar::Int(v.into()))
    }
    fn serialize_u16(self, v: u16) -> Result<()> {
        self.scalar(Scalar::Int(v.into()))
    }
    fn serialize_u32(self, v: u32) -> Result<()> {
        self.scalar(Scalar::Int(v.into()))
    }
    fn serialize_u64(self, v: u64) -> Result<()> {
        self.scalar(Scalar::Int(v.into()))
    }
    fn serialize_f32(self, v: f32) -> Result<()> {
        self.scalar(Scalar::Float(v.into()))
    }
    fn serialize_f64(self, v: f64) -> Result<()> {
        self.scalar(Scalar::Float(v))
    }
    fn serialize_str(self, v: &str) -> Result<()> {
        match self.field.kind {
            Kind::String => self.length_delimited(v.as_bytes()),
            // Foxglove's JSON shape of a `bytes` field: base64.
            Kind::Bytes => {
                let bytes = base64::engine::general_purpose::STANDARD
                    .decode(v)
                    .map_err(|e| {
                        mismatch(self.field, &format!("a string that is not base64 ({e})"))
                    })?;
                self.length_delimited(&bytes)
            }
            _ => Err(mismatch(self.field, "a string")),
        }
    }
    fn serialize_bytes(self, v: &[u8]) -> Result<()> {
        match self.field.kind {
            Kind::Bytes => self.length_delimited(v),
            _ => Err(mismatch(self.field, "bytes")),
        }
    }
    /// An absent value: the field is left out (it reads back as its
    /// default).
    fn serialize_none(self) -> Result<()> {
        Ok(())
    }
    fn serialize_some<T: ?Sized + Serialize>(self, value: &T) -> Result<()> {
        value.serialize(self)
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<()> {
        value.serialize(self)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<SeqWriter<'a>> {
        let f = self.field;
        if !f.repeated || self.mode != Mode::Single {
            return Err(mismatch(f, "a sequence"));
        }
        let packed = !matches!(f.kind, Kind::String | Kind::Bytes | Kind::Message(_));
        let tag_at = self.out.len();
        let packed_at = if packed {
            write_tag(self.out, f.number, LEN);
            Some((tag_at, self.out.len()))
        } else {
            None
        };
        Ok(SeqWriter {
            codec: self.codec,
            field: f,
            out: self.out,
            packed_at,
        })
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<StructWriter<'a>> {
        let Kind::Message(message) = self.field.kind else {
            return Err(mismatch(self.field, "a struct"));
        };
        if self.field.repeated && self.mode == Mode::Single {
            return Err(mismatch(self.field, "a single struct"));
        }
        write_tag(self.out, self.field.number, LEN);
        let start = self.out.len();
        Ok(StructWriter {
            codec: self.codec,
            message,
            out: self.out,
            next: 0,
            length_at: Some(start),
        })
    }
}

/// Writes the elements of a repeated field.
pub(super) struct SeqWriter<'a> {
    codec: &'a Codec,
    field: &'a FieldTable,
    out: &'a mut Vec<u8>,
    /// For a packed field: where its tag and its contents start.
    packed_at: Option<(usize, usize)>,
}

impl SerializeSeq for SeqWriter<'_> {
    type Ok = ();
    type Error = ProtobufError;

    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<()> {
        value.serialize(FieldSerializer {
            codec: self.codec,
            field: self.field,
            out: &mut *self.out,
            mode: if self.packed_at.is_some() {
                Mode::Packed
            } else {
                Mode::Element
            },
        })
    }

    fn end(self) -> Result<()> {
        if let Some((tag_at, start)) = self.packed_at {
            if self.out.len() == start {
                // An empty packed field is left out.
                self.out.truncate(tag_at);
            } else {
                prefix_length(self.out, start);
            }
        }
        Ok(())
    }
}
