//! The one error type of recording and reading.

use std::path::PathBuf;

/// Why writing or reading a recording failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordingError {
    /// Creating, opening or reading the file failed.
    #[error("cannot access {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP layer failed: an I/O error while writing, or a damaged or
    /// truncated file while reading.
    #[error(transparent)]
    Mcap(#[from] mcap::McapError),
    /// A message could not be encoded, or a recorded message does not decode
    /// as its topic's type.
    #[error("message on {topic} is not valid JSON of its type")]
    Json {
        /// The channel topic.
        topic: String,
        /// serde_json's error.
        #[source]
        source: serde_json::Error,
    },
    /// A message could not be encoded as protobuf, a recorded protobuf
    /// message does not decode as its topic's type, or a channel's protobuf
    /// schema cannot be compiled.
    #[error("message on {topic} is not protobuf of its type")]
    Protobuf {
        /// The channel topic.
        topic: String,
        /// What did not fit.
        #[source]
        source: super::protobuf::ProtobufError,
    },
    /// A known topic was recorded with another schema or encoding than the
    /// ones this crate defines for it.
    #[error(
        "channel {topic}: expected schema {expected:?} with jsonschema and json messages \
         or protobuf and protobuf messages, \
         found schema {schema:?} ({schema_encoding:?}) and {message_encoding:?} messages"
    )]
    ChannelMismatch {
        /// The channel topic.
        topic: String,
        /// The schema name this crate uses for the topic.
        expected: &'static str,
        /// The recorded schema name (empty if none).
        schema: String,
        /// The recorded schema encoding (empty if none).
        schema_encoding: String,
        /// The recorded message encoding.
        message_encoding: String,
    },
}
