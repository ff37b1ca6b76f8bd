//! [`Recording`]: an MCAP file read back into typed, per-channel vectors.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::read::LinearReader;
use mcap::records::Record;
use mcap::{McapError, MessageStream};
use serde::de::DeserializeOwned;

use super::error::RecordingError;
use super::messages::{
    ContourSample, ControllerSample, EstimatesSample, ForceSample, FrameTransform, JointSample,
    LoopSample, ParameterSample, PathSample, ReferenceRejectionSample, TaskSample, TcpSample,
    Topic,
};
use super::protobuf::{self, Codec};
use super::recorder::Encoding;
use super::scene::SceneUpdate;

/// One MCAP metadata record.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MetadataRecord {
    /// The record's name.
    pub name: String,
    /// Its entries.
    pub entries: BTreeMap<String, String>,
}

/// The messages of a recording, per channel, in file order, whichever its
/// [`Encoding`] (per channel, from its MCAP schema and message encodings).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    /// `/task` messages.
    pub task: Vec<TaskSample>,
    /// `/joints` messages.
    pub joints: Vec<JointSample>,
    /// `/forces` messages.
    pub forces: Vec<ForceSample>,
    /// `/controller` messages.
    pub controller: Vec<ControllerSample>,
    /// `/loop` messages.
    pub loop_stats: Vec<LoopSample>,
    /// `/tf` messages.
    pub tf: Vec<FrameTransform>,
    /// `/reference_rejections` messages (pm-daemon).
    pub reference_rejections: Vec<ReferenceRejectionSample>,
    /// `/parameters` messages (pm-daemon).
    pub parameters: Vec<ParameterSample>,
    /// `/tcp` messages.
    pub tcp: Vec<TcpSample>,
    /// `/contour` messages (pm-sim machine-tool tests).
    pub contour: Vec<ContourSample>,
    /// `/estimates` messages (a run of the adaptive law).
    pub estimates: Vec<EstimatesSample>,
    /// `/scene` messages (decimated, [`Topic::period_ns`]).
    pub scene: Vec<SceneUpdate>,
    /// `/path` messages (`pm-sim path`).
    pub path: Vec<PathSample>,
    /// Metadata records, in file order.
    pub metadata: Vec<MetadataRecord>,
    /// Message counts of channels whose topic is not a [`Topic`] (skipped).
    pub other_topics: BTreeMap<String, u64>,
}

/// What [`Recording::salvage`] recovered from a possibly damaged file.
#[derive(Debug)]
pub struct Salvaged {
    /// Every message before the first damaged record.
    pub recording: Recording,
    /// The damage that ended reading (`None`: the file was complete). A
    /// killed writer's file ends with an MCAP end-of-file error here.
    pub damage: Option<RecordingError>,
}

impl Recording {
    /// Reads a complete MCAP file.
    ///
    /// # Errors
    /// [`RecordingError::Io`] if the file cannot be read;
    /// [`RecordingError::Mcap`] if it is damaged or truncated (see
    /// [`Recording::salvage`]); [`RecordingError::ChannelMismatch`],
    /// [`RecordingError::Json`] or [`RecordingError::Protobuf`] if a known
    /// topic holds something else than its message type.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, RecordingError> {
        Self::from_bytes(&read_file(path.as_ref())?)
    }

    /// [`Recording::read`] of an MCAP file in memory.
    ///
    /// # Errors
    /// As [`Recording::read`], less the I/O.
    pub fn from_bytes(mcap: &[u8]) -> Result<Self, RecordingError> {
        let salvaged = Self::salvage_bytes(mcap)?;
        match salvaged.damage {
            None => Ok(salvaged.recording),
            Some(damage) => Err(damage),
        }
    }

    /// Reads what can be read of a possibly truncated file (a killed
    /// writer's): every message up to the first damaged record, which for a
    /// [`Recorder`](super::Recorder)'s file is the end of its last complete
    /// chunk. Metadata records are read up to the same point.
    ///
    /// # Errors
    /// [`RecordingError::Io`] if the file cannot be read;
    /// [`RecordingError::ChannelMismatch`], [`RecordingError::Json`] or
    /// [`RecordingError::Protobuf`] as in [`Recording::read`]; [`RecordingError::Mcap`] if the data do not start
    /// like an MCAP file. Later damage of the MCAP structure is no error here
    /// but [`Salvaged::damage`].
    pub fn salvage(path: impl AsRef<Path>) -> Result<Salvaged, RecordingError> {
        Self::salvage_bytes(&read_file(path.as_ref())?)
    }

    /// [`Recording::salvage`] of an MCAP file in memory.
    ///
    /// # Errors
    /// As [`Recording::salvage`], less the I/O.
    pub fn salvage_bytes(mcap: &[u8]) -> Result<Salvaged, RecordingError> {
        let mut recording = Self::default();
        let mut damage: Option<McapError> = None;
        // Per protobuf channel, its schema compiled (once).
        let mut codecs: BTreeMap<u16, Codec> = BTreeMap::new();
        for message in MessageStream::new(mcap)? {
            let message = match message {
                Ok(message) => message,
                Err(e) => {
                    damage = Some(e);
                    break;
                }
            };
            let channel = &message.channel;
            let Some(topic) = Topic::from_name(&channel.topic) else {
                *recording
                    .other_topics
                    .entry(channel.topic.clone())
                    .or_insert(0) += 1;
                continue;
            };
            let (schema, schema_encoding, schema_data) = channel
                .schema
                .as_ref()
                .map(|s| (s.name.as_str(), s.encoding.as_str(), &s.data[..]))
                .unwrap_or_default();
            let encoding = Encoding::of_channel(schema_encoding, &channel.message_encoding)
                .filter(|_| schema == topic.schema_name());
            let codec = match encoding {
                None => {
                    return Err(RecordingError::ChannelMismatch {
                        topic: channel.topic.clone(),
                        expected: topic.schema_name(),
                        schema: schema.into(),
                        schema_encoding: schema_encoding.into(),
                        message_encoding: channel.message_encoding.clone(),
                    });
                }
                Some(Encoding::Json) => None,
                Some(Encoding::Protobuf) => Some(match codecs.entry(channel.id) {
                    std::collections::btree_map::Entry::Occupied(e) => &*e.into_mut(),
                    std::collections::btree_map::Entry::Vacant(e) => {
                        &*e.insert(Codec::new(schema_data, schema).map_err(|source| {
                            RecordingError::Protobuf {
                                topic: channel.topic.clone(),
                                source,
                            }
                        })?)
                    }
                }),
            };
            let d = Decoder {
                topic,
                codec,
                data: &message.data,
            };
            match topic {
                Topic::Task => d.push(&mut recording.task)?,
                Topic::Joints => d.push(&mut recording.joints)?,
                Topic::Forces => d.push(&mut recording.forces)?,
                Topic::Controller => d.push(&mut recording.controller)?,
                Topic::Loop => d.push(&mut recording.loop_stats)?,
                Topic::Tf => d.push(&mut recording.tf)?,
                Topic::ReferenceRejections => d.push(&mut recording.reference_rejections)?,
                Topic::Parameters => d.push(&mut recording.parameters)?,
                Topic::Tcp => d.push(&mut recording.tcp)?,
                Topic::Contour => d.push(&mut recording.contour)?,
                Topic::Estimates => d.push(&mut recording.estimates)?,
                Topic::Scene => d.push(&mut recording.scene)?,
                Topic::Path => d.push(&mut recording.path)?,
            }
        }
        // Metadata records sit between chunks; read them up to the damage.
        for record in LinearReader::new(mcap)? {
            match record {
                Ok(Record::Metadata(m)) => recording.metadata.push(MetadataRecord {
                    name: m.name,
                    entries: m.metadata,
                }),
                Ok(_) => {}
                Err(e) => {
                    damage.get_or_insert(e);
                    break;
                }
            }
        }
        Ok(Salvaged {
            recording,
            damage: damage.map(RecordingError::Mcap),
        })
    }

    /// Number of messages read on `topic`.
    #[must_use]
    pub fn len(&self, topic: Topic) -> usize {
        match topic {
            Topic::Task => self.task.len(),
            Topic::Joints => self.joints.len(),
            Topic::Forces => self.forces.len(),
            Topic::Controller => self.controller.len(),
            Topic::Loop => self.loop_stats.len(),
            Topic::Tf => self.tf.len(),
            Topic::ReferenceRejections => self.reference_rejections.len(),
            Topic::Parameters => self.parameters.len(),
            Topic::Tcp => self.tcp.len(),
            Topic::Contour => self.contour.len(),
            Topic::Estimates => self.estimates.len(),
            Topic::Scene => self.scene.len(),
            Topic::Path => self.path.len(),
        }
    }

    /// Whether no message was read on any known topic.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        Topic::ALL.into_iter().all(|t| self.len(t) == 0)
    }
}

/// One recorded message and how to decode it.
struct Decoder<'a> {
    topic: Topic,
    /// The channel's protobuf codec; `None`: JSON.
    codec: Option<&'a Codec>,
    data: &'a [u8],
}

impl Decoder<'_> {
    fn push<M: DeserializeOwned>(&self, out: &mut Vec<M>) -> Result<(), RecordingError> {
        let topic = self.topic.name().into();
        let message = match self.codec {
            None => serde_json::from_slice(self.data)
                .map_err(|source| RecordingError::Json { topic, source })?,
            Some(codec) => protobuf::decode(codec, self.data)
                .map_err(|source| RecordingError::Protobuf { topic, source })?,
        };
        out.push(message);
        Ok(())
    }
}

fn read_file(path: &Path) -> Result<Vec<u8>, RecordingError> {
    std::fs::read(path).map_err(|source| RecordingError::Io {
        path: path.to_path_buf(),
        source,
    })
}
