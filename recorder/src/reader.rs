//! Reading a recording back, as a stream in flat memory.
//!
//! [`RecordingReader`] yields the recorded messages in file order (the order the recorder
//! logged them), decoded: the stack's payloads as [`Sample`]s, sequence gaps, the URDF, the link
//! frames. It reads the file through `mcap`'s sans-I/O linear reader a piece at a time, so a
//! recording of any length is read in the memory of one chunk. [`RecordingReader::open`] wants a
//! complete file (one [`crate::Recorder::finish`] closed); [`RecordingReader::recover`] reads
//! what a killed recorder left: every complete chunk, then stops at the torn end and says so
//! ([`RecordingReader::truncated`]).
//!
//! The payloads are CDR ([`crate::cdr`]): every `f64` decodes to the very bits recorded. A
//! recording made before CDR (JSON payloads) is refused by name ([`RecorderError::JsonEra`]).
//!
//! [`Recording`] collects a whole (short) recording in memory, for tests and small tools.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use foxglove::messages::FrameTransforms;
use foxglove::Decode;
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde::de::DeserializeOwned;
use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};
use shared_types::service::Service;

use crate::cdr;
use crate::sequence::SequenceEvent;
use crate::topics::{self, RobotDescription};
use crate::{ConfigOverlay, RecorderError, Sample};

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema name (empty without a schema).
    pub schema_name: String,
    /// Schema encoding (`ros2msg`, `protobuf`).
    pub schema_encoding: String,
    /// Schema data (the `ros2msg` text for CDR channels).
    pub schema: Vec<u8>,
    /// Message encoding (`cdr`, `protobuf`).
    pub message_encoding: String,
    /// Channel metadata.
    pub metadata: BTreeMap<String, String>,
    /// Messages read on the channel so far.
    pub messages: u64,
}

/// What a recorded message holds. The payloads are held by value on purpose: nearly every
/// message is one, and boxing them would allocate each.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Entry {
    /// A payload of one of the stack's services.
    Sample(Sample),
    /// A break in a service's sequence numbers (`/recorder/gap`).
    Gap(SequenceEvent),
    /// The URDF (`/robot_description`).
    RobotDescription(String),
    /// The link frames (`/tf`).
    Transforms(FrameTransforms),
    /// A message of another channel (`/markers`, a user's), not decoded.
    Other,
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// The message's log time (for a payload: its header's stamp), ns.
    pub log_time_ns: u64,
    pub entry: Entry,
}

/// How a channel's messages are decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Service(Service),
    Gap,
    Description,
    Transforms,
    Other,
}

fn kind_of(topic: &str) -> Kind {
    if let Some(s) = topics::service_of_topic(topic) {
        return Kind::Service(s);
    }
    match topic {
        topics::GAP => Kind::Gap,
        topics::ROBOT_DESCRIPTION => Kind::Description,
        topics::TRANSFORMS => Kind::Transforms,
        _ => Kind::Other,
    }
}

/// The first bytes of every MCAP file.
const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Refuses a file that is not an MCAP file at all (empty, or some other format renamed), however
/// lenient the reading: nothing in it could be recovered. Leaves `file` at its start.
pub(crate) fn check_magic(path: &str, file: &mut File) -> Result<(), RecorderError> {
    let read_err = |source| RecorderError::Read {
        path: path.to_owned(),
        source,
    };
    let mut head = [0u8; 8];
    let mut n = 0;
    while n < head.len() {
        match file.read(&mut head[n..]).map_err(read_err)? {
            0 => break,
            k => n += k,
        }
    }
    file.seek(SeekFrom::Start(0)).map_err(read_err)?;
    let reason = match n {
        0 => "the file is empty: no recording".to_owned(),
        _ if head[..n] != MCAP_MAGIC[..n] || n < head.len() => format!(
            "not an MCAP file (it starts with {:?}, an MCAP file with \"\\x89MCAP0\\r\\n\")",
            String::from_utf8_lossy(&head[..n])
        ),
        _ => return Ok(()),
    };
    Err(RecorderError::Invalid {
        path: path.to_owned(),
        reason,
    })
}

/// Bytes asked of the file at a time at most (the linear reader asks for what it needs).
const READ_SIZE_MAX: usize = 1 << 20;

/// A recording read as a stream of [`Message`]s.
pub struct RecordingReader {
    path: String,
    file: File,
    linear: LinearReader,
    lenient: bool,
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    channels: HashMap<u16, (Kind, String)>,
    info: BTreeMap<String, ChannelInfo>,
    /// Messages per channel id so far (added to `info` when asked for).
    counts: HashMap<u16, u64>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    footer: bool,
    truncated: bool,
    done: bool,
    log_time_is_stamp: bool,
}

impl std::fmt::Debug for RecordingReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingReader")
            .field("path", &self.path)
            .field("channels", &self.info.len())
            .field("truncated", &self.truncated)
            .finish_non_exhaustive()
    }
}

impl RecordingReader {
    /// Opens a complete recording.
    pub fn open(path: &Path) -> Result<Self, RecorderError> {
        Self::new(path, false)
    }

    /// Opens a recording that may lack its end (a killed recorder): reading stops at the first
    /// damaged or missing piece and [`Self::truncated`] says so.
    pub fn recover(path: &Path) -> Result<Self, RecorderError> {
        Self::new(path, true)
    }

    fn new(path: &Path, lenient: bool) -> Result<Self, RecorderError> {
        let mut file = File::open(path).map_err(|source| RecorderError::Read {
            path: path.display().to_string(),
            source,
        })?;
        check_magic(&path.display().to_string(), &mut file)?;
        let options = LinearReaderOptions::default().with_skip_end_magic(lenient);
        Ok(Self {
            path: path.display().to_string(),
            file,
            linear: LinearReader::new_with_options(options),
            lenient,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            info: BTreeMap::new(),
            counts: HashMap::new(),
            metadata: BTreeMap::new(),
            footer: false,
            truncated: false,
            done: false,
            log_time_is_stamp: true,
        })
    }

    fn invalid(&self, reason: String) -> RecorderError {
        RecorderError::Invalid {
            path: self.path.clone(),
            reason,
        }
    }

    /// The next message, `None` at the end of the file.
    pub fn next_message(&mut self) -> Result<Option<Message>, RecorderError> {
        loop {
            if self.done {
                return Ok(None);
            }
            let event = match self.linear.next_event() {
                None => {
                    self.done = true;
                    continue;
                }
                Some(e) => e,
            };
            let record = match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let buf = self.linear.insert(need.clamp(1, READ_SIZE_MAX));
                    let n = self.file.read(buf).map_err(|source| RecorderError::Read {
                        path: self.path.clone(),
                        source,
                    })?;
                    self.linear.notify_read(n);
                    continue;
                }
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    match mcap::parse_record(opcode, data) {
                        // Messages are decoded where they lie (no copy of the record).
                        Ok(Record::Message { header, data }) => {
                            let Some((kind, topic)) = self.channels.get(&header.channel_id) else {
                                return Err(RecorderError::Invalid {
                                    path: self.path.clone(),
                                    reason: format!(
                                        "message on unknown channel {}",
                                        header.channel_id
                                    ),
                                });
                            };
                            let entry = decode(&self.path, *kind, topic, &data)?;
                            *self.counts.entry(header.channel_id).or_default() += 1;
                            if let Entry::Sample(s) = &entry {
                                self.log_time_is_stamp &= s.header().stamp_ns == header.log_time;
                            }
                            return Ok(Some(Message {
                                log_time_ns: header.log_time,
                                entry,
                            }));
                        }
                        r => r.map(|r| r.into_owned()).map_err(|e| e.to_string()),
                    }
                }
                Err(e) => Err(e.to_string()),
            };
            let record = match record {
                Ok(r) => r,
                Err(_) if self.lenient => {
                    self.truncated = true;
                    self.done = true;
                    continue;
                }
                Err(e) => {
                    return Err(self.invalid(format!(
                        "{e}: the recording is damaged or was not finished (`tita recover FILE` \
                         makes a complete copy of what it holds)"
                    )))
                }
            };
            self.take(record)?;
        }
    }

    /// Handles one record other than a message.
    fn take(&mut self, record: Record<'static>) -> Result<(), RecorderError> {
        match record {
            Record::Schema { header, data } => {
                self.schemas.entry(header.id).or_insert((
                    header.name,
                    header.encoding,
                    data.into_owned(),
                ));
            }
            Record::Channel(c) => {
                let kind = kind_of(&c.topic);
                if matches!(kind, Kind::Service(_)) && c.message_encoding == topics::JSON_ENCODING {
                    return Err(RecorderError::JsonEra {
                        path: self.path.clone(),
                    });
                }
                let (schema_name, schema_encoding, schema) =
                    self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                self.channels.insert(c.id, (kind, c.topic.clone()));
                self.info.entry(c.topic.clone()).or_insert(ChannelInfo {
                    topic: c.topic,
                    schema_name,
                    schema_encoding,
                    schema,
                    message_encoding: c.message_encoding,
                    metadata: c.metadata,
                    messages: 0,
                });
            }
            Record::Metadata(m) => {
                self.metadata.insert(m.name, m.metadata);
            }
            Record::Footer(_) => {
                self.footer = true;
                self.done = true;
            }
            _ => {}
        }
        Ok(())
    }

    /// Reads to the end (for what the file says at its end: the summary metadata, the footer).
    /// Returns the messages skipped.
    pub fn skip_to_end(&mut self) -> Result<u64, RecorderError> {
        let mut n = 0;
        while self.next_message()?.is_some() {
            n += 1;
        }
        Ok(n)
    }

    /// Whether the file ended before its footer (a killed recorder); only with
    /// [`Self::recover`], and only once the end was reached. A complete file without its
    /// footer is an error of [`Self::next_message`].
    pub fn truncated(&self) -> bool {
        self.truncated || (self.done && !self.footer && self.lenient)
    }

    /// Whether every payload's log time equaled its header's stamp so far.
    pub fn log_time_is_stamp(&self) -> bool {
        self.log_time_is_stamp
    }

    /// The channels seen so far, by topic, with the messages read on each.
    pub fn channels(&self) -> BTreeMap<String, ChannelInfo> {
        let mut info = self.info.clone();
        for (id, (_, topic)) in &self.channels {
            if let Some(c) = info.get_mut(topic) {
                c.messages += self.counts.get(id).copied().unwrap_or(0);
            }
        }
        info
    }

    /// The metadata records seen so far, by name.
    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    /// The configuration overlay the recording was made with (written at the start: known
    /// once the first message was read; empty text: the defaults; `None`: the file does not
    /// say).
    pub fn config_overlay(&self) -> Option<ConfigOverlay> {
        config_overlay(&self.metadata)
    }

    /// The domain the recording was made in (its channels' metadata), if it says.
    pub fn domain(&self) -> Option<String> {
        self.info
            .values()
            .find_map(|c| c.metadata.get("domain").cloned())
    }

    /// The file.
    pub fn path(&self) -> &str {
        &self.path
    }
}

/// Decodes a message of a channel of `kind`.
fn decode(path: &str, kind: Kind, topic: &str, data: &[u8]) -> Result<Entry, RecorderError> {
    fn payload<T: DeserializeOwned>(
        path: &str,
        topic: &str,
        data: &[u8],
    ) -> Result<T, RecorderError> {
        cdr::decode(data).map_err(|source| RecorderError::Decode {
            path: path.to_owned(),
            topic: topic.to_owned(),
            source,
        })
    }
    Ok(match kind {
        Kind::Service(Service::RobotState) => {
            Entry::Sample(Sample::State(payload::<RobotState>(path, topic, data)?))
        }
        Kind::Service(Service::Command) => {
            Entry::Sample(Sample::Command(payload::<WholeBodyCommand>(
                path, topic, data,
            )?))
        }
        Kind::Service(Service::PlannerStatus) => {
            Entry::Sample(Sample::Status(payload::<PlannerStatus>(path, topic, data)?))
        }
        Kind::Service(Service::Task) => {
            Entry::Sample(Sample::Task(payload::<Task>(path, topic, data)?))
        }
        Kind::Gap => Entry::Gap(payload(path, topic, data)?),
        Kind::Description => {
            Entry::RobotDescription(payload::<RobotDescription>(path, topic, data)?.data)
        }
        Kind::Transforms => Entry::Transforms(FrameTransforms::decode(data).map_err(|e| {
            RecorderError::Invalid {
                path: path.to_owned(),
                reason: format!("{topic}: FrameTransforms: {e}"),
            }
        })?),
        Kind::Other => Entry::Other,
    })
}

fn config_overlay(metadata: &BTreeMap<String, BTreeMap<String, String>>) -> Option<ConfigOverlay> {
    let m = metadata.get(topics::CONFIG_METADATA)?;
    Some(ConfigOverlay {
        origin: m.get("origin").cloned().unwrap_or_default(),
        toml: m.get("overlay_toml").cloned().unwrap_or_default(),
    })
}

/// A whole recording in memory: for tests and short recordings. Tools that must take a
/// recording of any length read it with [`RecordingReader`].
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
    /// Log time of each payload message equals its header's stamp.
    pub log_time_is_stamp: bool,
    /// Channels by topic.
    pub channels: BTreeMap<String, ChannelInfo>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// The file ended before its footer (a killed recorder); what precedes was read.
    pub truncated: bool,
}

impl Recording {
    /// Reads a complete recording.
    pub fn read(path: &Path) -> Result<Self, RecorderError> {
        Self::collect(RecordingReader::open(path)?)
    }

    /// Reads what a recording holds, even one whose recorder was killed.
    pub fn recover(path: &Path) -> Result<Self, RecorderError> {
        Self::collect(RecordingReader::recover(path)?)
    }

    fn collect(mut reader: RecordingReader) -> Result<Self, RecorderError> {
        let mut rec = Recording::default();
        while let Some(m) = reader.next_message()? {
            match m.entry {
                Entry::Sample(Sample::Task(t)) => rec.tasks.push(t),
                Entry::Sample(Sample::State(s)) => rec.states.push(s),
                Entry::Sample(Sample::Command(c)) => rec.commands.push(c),
                Entry::Sample(Sample::Status(s)) => rec.statuses.push(s),
                Entry::Gap(g) => rec.sequence_events.push(g),
                Entry::RobotDescription(d) => rec.robot_description = Some(d),
                Entry::Transforms(tf) => {
                    rec.transform_messages += 1;
                    for t in tf.transforms {
                        rec.framed_links.insert(t.child_frame_id);
                    }
                }
                Entry::Other => {}
            }
        }
        rec.truncated = reader.truncated();
        rec.log_time_is_stamp = reader.log_time_is_stamp();
        rec.channels = reader.channels();
        rec.metadata = reader.metadata;
        Ok(rec)
    }

    /// The configuration overlay the recording was made with (empty text: the defaults; `None`:
    /// the file does not say).
    pub fn config_overlay(&self) -> Option<ConfigOverlay> {
        config_overlay(&self.metadata)
    }
}
