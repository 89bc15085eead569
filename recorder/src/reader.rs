//! Reading a recording back: the payloads in order, and what the file says about itself.
//!
//! [`Recording::read`] wants a complete file (one [`crate::Recorder::finish`] closed);
//! [`Recording::recover`] reads what a killed recorder left: every complete chunk, then stops at
//! the torn end and says so ([`Recording::truncated`]). The JSON payloads decode to the very
//! bits that were recorded (shortest round-trip float formatting on write, exact parsing on
//! read), so a replay sees the recorded numbers exactly.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use foxglove::messages::FrameTransforms;
use foxglove::Decode;
use mcap::records::Record;
use serde::de::DeserializeOwned;
use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};
use shared_types::service::Service;

use crate::sequence::SequenceEvent;
use crate::topics::{self, RobotDescription};
use crate::RecorderError;

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema name (empty without a schema).
    pub schema_name: String,
    /// Schema encoding (`jsonschema`, `protobuf`).
    pub schema_encoding: String,
    /// Schema data (the JSON schema text for JSON channels).
    pub schema: Vec<u8>,
    /// Message encoding (`json`, `protobuf`).
    pub message_encoding: String,
    /// Channel metadata.
    pub metadata: BTreeMap<String, String>,
    /// Messages on the channel.
    pub messages: u64,
}

/// A recording, read back.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Tasks, in recorded order.
    pub tasks: Vec<Task>,
    /// Robot states, in recorded order.
    pub states: Vec<RobotState>,
    /// Commands, in recorded order.
    pub commands: Vec<WholeBodyCommand>,
    /// Planner statuses, in recorded order.
    pub statuses: Vec<PlannerStatus>,
    /// Sequence gaps and restarts.
    pub sequence_events: Vec<SequenceEvent>,
    /// The URDF of `/robot_description`.
    pub robot_description: Option<String>,
    /// Frames that `/tf` places (child frames of its transforms).
    pub framed_links: BTreeSet<String>,
    /// `/tf` messages.
    pub transform_messages: u64,
    /// Log time of each payload message equals its header's stamp (checked while reading).
    pub log_time_is_stamp: bool,
    /// Channels by topic.
    pub channels: BTreeMap<String, ChannelInfo>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// The file ended before its footer (a killed recorder); what precedes was read.
    pub truncated: bool,
}

fn decode<T: DeserializeOwned>(topic: &str, data: &[u8]) -> Result<T, RecorderError> {
    serde_json::from_slice(data).map_err(|e| RecorderError::Invalid {
        path: topic.to_owned(),
        reason: format!("message does not decode: {e}"),
    })
}

impl Recording {
    /// The configuration overlay the recording was made with (empty text: the defaults; `None`:
    /// the file does not say).
    pub fn config_overlay(&self) -> Option<crate::ConfigOverlay> {
        let m = self.metadata.get(crate::writer::CONFIG_METADATA)?;
        Some(crate::ConfigOverlay {
            origin: m.get("origin").cloned().unwrap_or_default(),
            toml: m.get("overlay_toml").cloned().unwrap_or_default(),
        })
    }

    /// Reads a complete recording.
    pub fn read(path: &Path) -> Result<Self, RecorderError> {
        let r = Self::parse(path, false)?;
        Ok(r)
    }

    /// Reads what a recording holds, even one whose recorder was killed.
    pub fn recover(path: &Path) -> Result<Self, RecorderError> {
        Self::parse(path, true)
    }

    fn parse(path: &Path, lenient: bool) -> Result<Self, RecorderError> {
        let bytes = std::fs::read(path).map_err(|source| RecorderError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let records = if lenient {
            mcap::read::ChunkFlattener::new_with_options(
                &bytes,
                mcap::read::Options::IgnoreEndMagic.into(),
            )?
        } else {
            mcap::read::ChunkFlattener::new(&bytes)?
        };
        let mut rec = Recording {
            log_time_is_stamp: true,
            ..Recording::default()
        };
        let mut schemas: HashMap<u16, (String, String, Vec<u8>)> = HashMap::new();
        let mut channel_topics: HashMap<u16, String> = HashMap::new();
        let mut footer = false;
        for record in records {
            let record = match record {
                Ok(r) => r,
                Err(_) if lenient => {
                    rec.truncated = true;
                    break;
                }
                Err(e) => {
                    return Err(RecorderError::Invalid {
                        path: path.display().to_string(),
                        reason: format!(
                            "{e}: the recording is damaged or was not finished \
                             (Recording::recover reads what it holds)"
                        ),
                    })
                }
            };
            match record {
                Record::Schema { header, data } => {
                    schemas.entry(header.id).or_insert((
                        header.name,
                        header.encoding,
                        data.into_owned(),
                    ));
                }
                Record::Channel(c) => {
                    let (schema_name, schema_encoding, schema) =
                        schemas.get(&c.schema_id).cloned().unwrap_or_default();
                    channel_topics.insert(c.id, c.topic.clone());
                    rec.channels.entry(c.topic.clone()).or_insert(ChannelInfo {
                        topic: c.topic,
                        schema_name,
                        schema_encoding,
                        schema,
                        message_encoding: c.message_encoding,
                        metadata: c.metadata,
                        messages: 0,
                    });
                }
                Record::Message { header, data } => {
                    let topic = channel_topics.get(&header.channel_id).ok_or_else(|| {
                        RecorderError::Invalid {
                            path: path.display().to_string(),
                            reason: format!("message on unknown channel {}", header.channel_id),
                        }
                    })?;
                    if let Some(info) = rec.channels.get_mut(topic) {
                        info.messages += 1;
                    }
                    rec.message(topic, header.log_time, &data)?;
                }
                Record::Metadata(m) => {
                    rec.metadata.insert(m.name, m.metadata);
                }
                Record::Footer(_) => footer = true,
                _ => {}
            }
        }
        if !footer {
            if lenient {
                rec.truncated = true;
            } else {
                return Err(RecorderError::Invalid {
                    path: path.display().to_string(),
                    reason: "no footer: the recording was not finished (Recording::recover \
                             reads what it holds)"
                        .to_owned(),
                });
            }
        }
        Ok(rec)
    }

    fn message(&mut self, topic: &str, log_time: u64, data: &[u8]) -> Result<(), RecorderError> {
        let stamp = match topics::service_of_topic(topic) {
            Some(Service::RobotState) => {
                let s: RobotState = decode(topic, data)?;
                self.states.push(s);
                s.header.stamp_ns
            }
            Some(Service::Command) => {
                let c: WholeBodyCommand = decode(topic, data)?;
                self.commands.push(c);
                c.header.stamp_ns
            }
            Some(Service::PlannerStatus) => {
                let s: PlannerStatus = decode(topic, data)?;
                self.statuses.push(s);
                s.header.stamp_ns
            }
            Some(Service::Task) => {
                let t: Task = decode(topic, data)?;
                self.tasks.push(t);
                t.header.stamp_ns
            }
            None => {
                match topic {
                    topics::GAP => self.sequence_events.push(decode(topic, data)?),
                    topics::ROBOT_DESCRIPTION => {
                        let d: RobotDescription = decode(topic, data)?;
                        self.robot_description = Some(d.data);
                    }
                    topics::TRANSFORMS => {
                        let tf =
                            FrameTransforms::decode(data).map_err(|e| RecorderError::Invalid {
                                path: topic.to_owned(),
                                reason: format!("FrameTransforms do not decode: {e}"),
                            })?;
                        self.transform_messages += 1;
                        for t in tf.transforms {
                            if !self.framed_links.contains(&t.child_frame_id) {
                                self.framed_links.insert(t.child_frame_id);
                            }
                        }
                    }
                    _ => {}
                }
                return Ok(());
            }
        };
        self.log_time_is_stamp &= stamp == log_time;
        Ok(())
    }
}
