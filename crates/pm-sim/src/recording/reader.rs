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
    LoopSample, ParameterSample, ReferenceRejectionSample, TaskSample, TcpSample, Topic,
};
use super::recorder::{MESSAGE_ENCODING, SCHEMA_ENCODING};
use super::scene::SceneUpdate;

/// One MCAP metadata record.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MetadataRecord {
    /// The record's name.
    pub name: String,
    /// Its entries.
    pub entries: BTreeMap<String, String>,
}

/// The messages of a recording, per channel, in file order.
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
    /// [`Recording::salvage`]); [`RecordingError::ChannelMismatch`] or
    /// [`RecordingError::Json`] if a known topic holds something else than
    /// its message type.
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
    /// [`RecordingError::ChannelMismatch`] or [`RecordingError::Json`] as in
    /// [`Recording::read`]; [`RecordingError::Mcap`] if the data do not start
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
            let (schema, schema_encoding) = channel
                .schema
                .as_ref()
                .map(|s| (s.name.as_str(), s.encoding.as_str()))
                .unwrap_or_default();
            if schema != topic.schema_name()
                || schema_encoding != SCHEMA_ENCODING
                || channel.message_encoding != MESSAGE_ENCODING
            {
                return Err(RecordingError::ChannelMismatch {
                    topic: channel.topic.clone(),
                    expected: topic.schema_name(),
                    schema: schema.into(),
                    schema_encoding: schema_encoding.into(),
                    message_encoding: channel.message_encoding.clone(),
                });
            }
            let data = &message.data;
            match topic {
                Topic::Task => push(&mut recording.task, topic, data)?,
                Topic::Joints => push(&mut recording.joints, topic, data)?,
                Topic::Forces => push(&mut recording.forces, topic, data)?,
                Topic::Controller => push(&mut recording.controller, topic, data)?,
                Topic::Loop => push(&mut recording.loop_stats, topic, data)?,
                Topic::Tf => push(&mut recording.tf, topic, data)?,
                Topic::ReferenceRejections => {
                    push(&mut recording.reference_rejections, topic, data)?;
                }
                Topic::Parameters => push(&mut recording.parameters, topic, data)?,
                Topic::Tcp => push(&mut recording.tcp, topic, data)?,
                Topic::Contour => push(&mut recording.contour, topic, data)?,
                Topic::Estimates => push(&mut recording.estimates, topic, data)?,
                Topic::Scene => push(&mut recording.scene, topic, data)?,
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
        }
    }

    /// Whether no message was read on any known topic.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        Topic::ALL.into_iter().all(|t| self.len(t) == 0)
    }
}

fn push<M: DeserializeOwned>(
    out: &mut Vec<M>,
    topic: Topic,
    data: &[u8],
) -> Result<(), RecordingError> {
    let message = serde_json::from_slice(data).map_err(|source| RecordingError::Json {
        topic: topic.name().into(),
        source,
    })?;
    out.push(message);
    Ok(())
}

fn read_file(path: &Path) -> Result<Vec<u8>, RecordingError> {
    std::fs::read(path).map_err(|source| RecordingError::Io {
        path: path.to_path_buf(),
        source,
    })
}
