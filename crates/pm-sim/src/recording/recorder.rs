//! [`Recorder`]: writes typed messages to an MCAP file.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{WriteOptions, Writer};

use super::error::RecordingError;
use super::messages::{Message, Topic};
use super::protobuf::{self, Codec};

/// MCAP message encoding of every channel of the JSON encoding (and of
/// pm-daemon's live view).
pub const MESSAGE_ENCODING: &str = "json";
/// MCAP schema encoding of every channel of the JSON encoding (and of
/// pm-daemon's live view).
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// How a recording's messages and schemas are encoded. Read from its name
/// ([`Encoding::name`], with serde as with [`str::parse`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Deserialize)]
#[serde(try_from = "String")]
#[non_exhaustive]
pub enum Encoding {
    /// JSON messages (`json`) with JSON Schemas (`jsonschema`,
    /// [`Topic::json_schema`]): readable as text; an absent (non-finite)
    /// number is left out of its message.
    #[default]
    Json,
    /// Protobuf messages (`protobuf`) with `FileDescriptorSet` schemas
    /// (`protobuf`, [`protobuf::file_descriptor_set`]): the same fields,
    /// every value kept bit for bit (NaN and the infinities too); the
    /// messages 3.2× smaller than JSON's, the file with zstd chunks a
    /// quarter smaller (docs/foxglove.md, *Compact encoding*).
    Protobuf,
}

impl Encoding {
    /// Both encodings.
    pub const ALL: [Self; 2] = [Self::Json, Self::Protobuf];

    /// The MCAP message encoding of its channels: `json` or `protobuf`.
    #[must_use]
    pub const fn message_encoding(self) -> &'static str {
        match self {
            Self::Json => MESSAGE_ENCODING,
            Self::Protobuf => "protobuf",
        }
    }

    /// The MCAP schema encoding of its channels: `jsonschema` or `protobuf`.
    #[must_use]
    pub const fn schema_encoding(self) -> &'static str {
        match self {
            Self::Json => SCHEMA_ENCODING,
            Self::Protobuf => "protobuf",
        }
    }

    /// The name of the option: `json` or `protobuf` (as in the daemon's
    /// `[recording] encoding` and pm-sim's `--encoding`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Json => "json",
            Self::Protobuf => "protobuf",
        }
    }

    /// The encoding of the channel with these MCAP schema and message
    /// encodings, if it is one of this crate's.
    #[must_use]
    pub fn of_channel(schema_encoding: &str, message_encoding: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| {
            e.schema_encoding() == schema_encoding && e.message_encoding() == message_encoding
        })
    }
}

impl core::fmt::Display for Encoding {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl TryFrom<String> for Encoding {
    type Error = String;

    /// As [`str::parse`].
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl core::str::FromStr for Encoding {
    type Err = String;

    /// `json` or `protobuf`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|e| e.name() == s)
            .ok_or_else(|| format!("unknown encoding {s:?}: expected \"json\" or \"protobuf\""))
    }
}

/// Compression of the MCAP chunks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
pub enum Compression {
    /// Uncompressed chunks.
    None,
    /// Zstandard, single-threaded (Foxglove's default).
    #[default]
    Zstd,
}

/// Settings of a [`Recorder`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecorderOptions {
    /// Uncompressed size (bytes) at which a chunk is closed and written out.
    pub chunk_size: u64,
    /// Log time (ns) after which the open chunk is closed and written out
    /// even if it is smaller than `chunk_size`, bounding what a killed
    /// process loses; 0 writes every message in a chunk of its own.
    pub flush_interval_ns: u64,
    /// Chunk compression.
    pub compression: Compression,
    /// Message and schema encoding.
    pub encoding: Encoding,
}

impl Default for RecorderOptions {
    /// 1 MiB chunks, written out at least every second of log time, zstd,
    /// JSON.
    fn default() -> Self {
        Self {
            chunk_size: 1 << 20,
            flush_interval_ns: 1_000_000_000,
            compression: Compression::Zstd,
            encoding: Encoding::Json,
        }
    }
}

/// What [`Recorder::finish`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileSummary {
    /// Messages over all channels.
    pub messages: u64,
    /// Messages per channel, in [`Topic::ALL`] order.
    pub messages_per_topic: [u64; Topic::COUNT],
    /// Chunks in the data section.
    pub chunks: u32,
    /// Metadata records.
    pub metadata: u32,
}

/// Writes the channels of [`Topic::ALL`] to an MCAP file.
///
/// * Every topic's schema and channel, in the options'
///   [`Encoding`] (JSON Schema derived from its message type and JSON
///   messages, or a protobuf descriptor and protobuf messages), are
///   registered once, when the file is created,
///   and written out at once, so even a file cut short right away names its
///   channels.
/// * Messages go into chunks built in memory; a chunk reaches the file whole
///   when it is full ([`RecorderOptions::chunk_size`]), when
///   [`RecorderOptions::flush_interval_ns`] of log time has passed, or on
///   [`Recorder::flush`]. A killed process therefore leaves a file that MCAP
///   readers read up to its last complete chunk (without a summary; see
///   [`Recording::salvage`](super::Recording::salvage)).
/// * [`Recorder::finish`] writes the last chunk, the summary and the footer.
///   Dropping an unfinished recorder finishes it too, ignoring errors: call
///   `finish` to see them.
///
/// ```
/// use pm_sim::recording::{Recorder, Recording, TaskSample};
/// let dir = tempfile::tempdir()?;
/// let path = dir.path().join("run.mcap");
/// let mut recorder = Recorder::create(&path)?;
/// let sample = TaskSample { t: 0.5, z: 0.7, ..TaskSample::default() };
/// recorder.write(500_000_000, &sample)?;
/// recorder.finish()?;
/// assert_eq!(Recording::read(&path)?.task, vec![sample]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Recorder {
    writer: Writer<File>,
    path: PathBuf,
    channels: [u16; Topic::COUNT],
    sequences: [u32; Topic::COUNT],
    /// Log time of the last message per topic (for [`Recorder::is_due`]).
    last_log_time_ns: [Option<u64>; Topic::COUNT],
    /// Per topic, the protobuf codec ([`Encoding::Protobuf`]; `None`:
    /// JSON).
    codecs: [Option<Codec>; Topic::COUNT],
    buffer: Vec<u8>,
    flush_interval_ns: u64,
    next_flush_ns: Option<u64>,
}

impl core::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("sequences", &self.sequences)
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Creates (or truncates) the file at `path` with the default options.
    ///
    /// # Errors
    /// [`RecordingError::Io`] if the file cannot be created,
    /// [`RecordingError::Mcap`] if writing its header fails.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordingError> {
        Self::create_with_options(path, &RecorderOptions::default())
    }

    /// Creates (or truncates) the file at `path`.
    ///
    /// # Errors
    /// As [`Recorder::create`].
    pub fn create_with_options(
        path: impl AsRef<Path>,
        options: &RecorderOptions,
    ) -> Result<Self, RecordingError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| RecordingError::Io {
            path: path.clone(),
            source,
        })?;
        let compression = match options.compression {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
        };
        // Buffered chunks (no seeking): a chunk reaches the file whole or not
        // at all, so a killed writer never leaves half a chunk behind except
        // when killed inside that one write. One compression thread: no
        // worker threads beside a real-time loop.
        let mut writer = WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(options.chunk_size))
            .disable_seeking(true)
            .compression_threads(0)
            .create(file)?;
        let encoding = options.encoding;
        let mut channels = [0; Topic::COUNT];
        let mut codecs = [const { None }; Topic::COUNT];
        for ((id, codec), topic) in channels.iter_mut().zip(&mut codecs).zip(Topic::ALL) {
            let schema = match encoding {
                Encoding::Json => serde_json::to_vec(&topic.json_schema()).map_err(|source| {
                    RecordingError::Json {
                        topic: topic.name().into(),
                        source,
                    }
                })?,
                Encoding::Protobuf => {
                    let protobuf_error = |source| RecordingError::Protobuf {
                        topic: topic.name().into(),
                        source,
                    };
                    let set = protobuf::file_descriptor_set(topic).map_err(protobuf_error)?;
                    *codec = Some(Codec::new(&set, topic.schema_name()).map_err(protobuf_error)?);
                    set
                }
            };
            let schema_id =
                writer.add_schema(topic.schema_name(), encoding.schema_encoding(), &schema)?;
            *id = writer.add_channel(
                schema_id,
                topic.name(),
                encoding.message_encoding(),
                &BTreeMap::new(),
            )?;
        }
        writer.flush()?;
        Ok(Self {
            writer,
            path,
            channels,
            sequences: [0; Topic::COUNT],
            last_log_time_ns: [None; Topic::COUNT],
            codecs,
            buffer: Vec::with_capacity(1024),
            flush_interval_ns: options.flush_interval_ns,
            next_flush_ns: None,
        })
    }

    /// The file being written.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `message` on its topic's channel with MCAP log (and publish)
    /// time `log_time_ns`: the simulation time, or the daemon's clock, in ns
    /// (see [`Time::as_nanos`](super::Time::as_nanos)). Each channel numbers
    /// its messages from 0.
    ///
    /// # Errors
    /// [`RecordingError::Json`] or [`RecordingError::Protobuf`] if the
    /// message cannot be encoded, [`RecordingError::Mcap`] if writing a
    /// chunk fails (the recorder then rejects every further write).
    pub fn write<M: Message>(
        &mut self,
        log_time_ns: u64,
        message: &M,
    ) -> Result<(), RecordingError> {
        let topic = M::TOPIC;
        let i = topic.index();
        self.buffer.clear();
        match &self.codecs[i] {
            None => serde_json::to_writer(&mut self.buffer, message).map_err(|source| {
                RecordingError::Json {
                    topic: topic.name().into(),
                    source,
                }
            })?,
            Some(codec) => {
                protobuf::encode(codec, message, &mut self.buffer).map_err(|source| {
                    RecordingError::Protobuf {
                        topic: topic.name().into(),
                        source,
                    }
                })?
            }
        }
        let header = MessageHeader {
            channel_id: self.channels[i],
            sequence: self.sequences[i],
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.sequences[i] = self.sequences[i].wrapping_add(1);
        self.last_log_time_ns[i] = Some(log_time_ns);
        self.writer.write_to_known_channel(&header, &self.buffer)?;
        match self.next_flush_ns {
            Some(next) if log_time_ns < next => {}
            Some(_) => {
                self.writer.flush()?;
                self.next_flush_ns = Some(log_time_ns.saturating_add(self.flush_interval_ns));
            }
            None if self.flush_interval_ns == 0 => self.writer.flush()?,
            None => {
                self.next_flush_ns = Some(log_time_ns.saturating_add(self.flush_interval_ns));
            }
        }
        Ok(())
    }

    /// Whether a message on `topic` at log time `log_time_ns` keeps the
    /// topic's rate ([`Topic::period_ns`]): always for a topic without a
    /// period and for a topic's first message; otherwise when
    /// `log_time_ns` falls in another period (`log_time_ns / period`) than
    /// the last message written on it. Aligned to the periods of log time
    /// rather than to the last message, so a writer that records a sample
    /// every 1 ms writes `/scene` exactly every 20th sample, and one whose
    /// samples come irregularly (a daemon dropping records) still averages
    /// one per period. Writers check it; [`Recorder::write`] writes
    /// whatever it is given.
    #[must_use]
    pub fn is_due(&self, topic: Topic, log_time_ns: u64) -> bool {
        let period = topic.period_ns();
        match self.last_log_time_ns[topic.index()] {
            Some(last) if period > 0 => last / period != log_time_ns / period,
            _ => true,
        }
    }

    /// Writes an MCAP metadata record `name` with string entries (e.g. the
    /// run's parameters at the start, its metrics at the end). The open chunk
    /// is written out first.
    ///
    /// # Errors
    /// [`RecordingError::Mcap`] if writing fails.
    pub fn write_metadata<K, V>(
        &mut self,
        name: &str,
        entries: impl IntoIterator<Item = (K, V)>,
    ) -> Result<(), RecordingError>
    where
        K: Into<String>,
        V: Into<String>,
    {
        let metadata = Metadata {
            name: name.into(),
            metadata: entries
                .into_iter()
                .map(|(k, v)| (k.into(), v.into()))
                .collect(),
        };
        self.writer.write_metadata(&metadata)?;
        Ok(())
    }

    /// Writes the open chunk out to the file now.
    ///
    /// # Errors
    /// [`RecordingError::Mcap`] if writing fails.
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        self.writer.flush()?;
        Ok(())
    }

    /// Writes the last chunk, the summary (schemas, channels, statistics,
    /// chunk and metadata indexes) and the footer, and closes the file.
    ///
    /// # Errors
    /// [`RecordingError::Mcap`] if writing fails.
    pub fn finish(mut self) -> Result<FileSummary, RecordingError> {
        let summary = self.writer.finish()?;
        let stats = summary.stats.unwrap_or_default();
        let mut messages_per_topic = [0; Topic::COUNT];
        for (count, id) in messages_per_topic.iter_mut().zip(&self.channels) {
            *count = stats.channel_message_counts.get(id).copied().unwrap_or(0);
        }
        Ok(FileSummary {
            messages: stats.message_count,
            messages_per_topic,
            chunks: stats.chunk_count,
            metadata: stats.metadata_count,
        })
    }
}

impl Drop for Recorder {
    /// Finishes the file if [`Recorder::finish`] was not called (a no-op if
    /// it was); errors are ignored.
    fn drop(&mut self) {
        // mcap's `finish` is idempotent and never panics on a failed writer.
        let _ = self.writer.finish();
    }
}
