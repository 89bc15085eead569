//! The MCAP recorder.
//!
//! Messages go into zstd-compressed chunks. Every [`RecordOptions::flush_period`] the open
//! chunk is closed and the file flushed, so a recorder that is killed leaves a file whose
//! complete chunks any MCAP reader recovers (`mcap recover`, [`crate::Recording::recover`]): at
//! most the last period is lost. [`Recorder::finish`] writes the per-service sequence counts as
//! an MCAP metadata record named [`SUMMARY_METADATA`], then the summary section and footer.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::{Context, McapCompression, McapWriteOptions, McapWriter, McapWriterHandle};
use serde::Serialize;

use crate::logger::{Logger, LoggerOptions};
use crate::sequence::SequenceCounts;
use crate::{RecorderError, Sample};

/// Name of the metadata record holding the sequence counts.
pub const SUMMARY_METADATA: &str = "tita.recording";
/// Name of the metadata record holding the configuration overlay of the recorded run (keys
/// `origin`, the file it came from, and `overlay_toml`, its text; empty: the defaults).
pub const CONFIG_METADATA: &str = "tita.config";

/// The configuration overlay a recording was made with (a replay starts from it).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ConfigOverlay {
    /// Where the text came from (a file name), for messages.
    pub origin: String,
    /// The overlay's TOML text (empty: the built-in defaults).
    pub toml: String,
}

/// How to record.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordOptions {
    /// Channels and derived messages.
    pub logger: LoggerOptions,
    /// Uncompressed chunk size target, bytes.
    pub chunk_size_bytes: u64,
    /// Wall time between two flushes (chunk closed, file flushed).
    pub flush_period: Duration,
    /// The configuration overlay of the recorded services, written as [`CONFIG_METADATA`].
    pub config: ConfigOverlay,
}

impl RecordOptions {
    /// 1 MiB chunks, flushed every second.
    pub fn new(domain: &str, urdf: &str) -> Self {
        Self {
            logger: LoggerOptions::new(domain, urdf),
            chunk_size_bytes: 1 << 20,
            flush_period: Duration::from_secs(1),
            config: ConfigOverlay::default(),
        }
    }
}

/// What a recording holds, per service.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordingSummary {
    /// The file.
    pub path: PathBuf,
    /// Sequence counts per service (`robot_state`, `command`, `task`, `planner_status`).
    pub services: BTreeMap<String, SequenceCounts>,
    /// Gaps and restarts written to `/recorder/gap`.
    pub sequence_events: u64,
    /// File size, bytes.
    pub bytes: u64,
}

/// An MCAP file being recorded.
pub struct Recorder {
    // Declared before the context: the writer unregisters from it when dropped.
    mcap: Option<McapWriterHandle<BufWriter<File>>>,
    logger: Logger,
    _context: Arc<Context>,
    path: PathBuf,
    flush_period: Duration,
    last_flush: Instant,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("logger", &self.logger)
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Creates (or truncates) `path` and its channels.
    pub fn create(path: &Path, opts: &RecordOptions) -> Result<Self, RecorderError> {
        let context = Context::new();
        let logger = Logger::new(&context, &opts.logger)?;
        let file = File::create(path).map_err(|source| RecorderError::Create {
            path: path.display().to_string(),
            source,
        })?;
        let options = McapWriteOptions::new()
            .compression(Some(McapCompression::Zstd))
            .chunk_size(Some(opts.chunk_size_bytes))
            // Compress in the recording thread: no pool of compression threads on a small
            // machine shared with the control loop.
            .compression_threads(0);
        let mcap = McapWriter::with_options(options)
            .context(&context)
            .create(BufWriter::new(file))?;
        mcap.write_metadata(
            CONFIG_METADATA,
            BTreeMap::from([
                ("origin".to_owned(), opts.config.origin.clone()),
                ("overlay_toml".to_owned(), opts.config.toml.clone()),
            ]),
        )?;
        Ok(Self {
            mcap: Some(mcap),
            logger,
            _context: context,
            path: path.to_owned(),
            flush_period: opts.flush_period,
            last_flush: Instant::now(),
        })
    }

    /// Records one sample (and flushes if a flush period passed).
    pub fn log(&mut self, sample: &Sample) -> Result<(), RecorderError> {
        self.logger.log(sample)?;
        self.tick()
    }

    /// Flushes if a flush period passed since the last flush (call it while idle, too).
    pub fn tick(&mut self) -> Result<(), RecorderError> {
        if self.last_flush.elapsed() >= self.flush_period {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk and flushes the file.
    pub fn flush(&mut self) -> Result<(), RecorderError> {
        if let Some(m) = &self.mcap {
            m.flush()?;
        }
        self.last_flush = Instant::now();
        Ok(())
    }

    /// The sequence counts so far.
    pub fn counts(&self) -> BTreeMap<String, SequenceCounts> {
        self.logger
            .counts()
            .into_iter()
            .map(|(s, c)| (s.leaf().to_owned(), c))
            .collect()
    }

    /// Writes the sequence counts, the summary section and the footer, and closes the file.
    pub fn finish(mut self) -> Result<RecordingSummary, RecorderError> {
        let services = self.counts();
        let mut meta = BTreeMap::new();
        for (name, c) in &services {
            meta.insert(format!("{name}.received"), c.received.to_string());
            meta.insert(format!("{name}.missing"), c.missing.to_string());
            meta.insert(format!("{name}.gaps"), c.gaps.to_string());
            meta.insert(format!("{name}.restarts"), c.restarts.to_string());
            if let (Some(first), Some(last)) = (c.first_seq, c.last_seq) {
                meta.insert(format!("{name}.first_seq"), first.to_string());
                meta.insert(format!("{name}.last_seq"), last.to_string());
            }
        }
        if let Some(m) = self.mcap.take() {
            m.write_metadata(SUMMARY_METADATA, meta)?;
            let mut file = m.close()?;
            file.flush().map_err(|source| RecorderError::Create {
                path: self.path.display().to_string(),
                source,
            })?;
        }
        let bytes = std::fs::metadata(&self.path)
            .map(|m| m.len())
            .map_err(|source| RecorderError::Read {
                path: self.path.display().to_string(),
                source,
            })?;
        Ok(RecordingSummary {
            path: self.path.clone(),
            services,
            sequence_events: self.logger.sequence_events(),
            bytes,
        })
    }
}

/// Topic of the replayed commands in a replay's MCAP file.
pub const REPLAY_COMMAND: &str = "/replay/command";
/// Topic of the replayed statuses in a replay's MCAP file.
pub const REPLAY_PLANNER_STATUS: &str = "/replay/planner_status";

/// Writes the answers of a replay to a new MCAP file: `/replay/command` and
/// `/replay/planner_status` (the schemas of `/command` and `/planner_status`), each message
/// logged at the stamp of the recorded state it answers, so that opened next to the recording
/// in Foxglove the two line up. Returns the file size, bytes.
pub fn write_replay(
    path: &Path,
    domain: &str,
    answers: &crate::replay::ReplayedAnswers,
) -> Result<u64, RecorderError> {
    use foxglove::{PartialMetadata, Schema};
    use shared_types::service::Service;

    use crate::topics;

    let context = Context::new();
    let channel = |topic: &str, service: Service| -> Result<_, RecorderError> {
        let schema = Schema::new(
            topics::schema_name(service),
            topics::JSON_SCHEMA_ENCODING,
            serde_json::to_vec(&topics::service_schema(service))?,
        );
        Ok(context
            .channel_builder(topic)
            .message_encoding(topics::JSON_ENCODING)
            .schema(schema)
            .metadata(topics::channel_metadata(domain, Some(service)))
            .build_raw()?)
    };
    let commands = channel(REPLAY_COMMAND, Service::Command)?;
    let statuses = channel(REPLAY_PLANNER_STATUS, Service::PlannerStatus)?;
    let file = File::create(path).map_err(|source| RecorderError::Create {
        path: path.display().to_string(),
        source,
    })?;
    let mcap = McapWriter::with_options(
        McapWriteOptions::new()
            .compression(Some(McapCompression::Zstd))
            .compression_threads(0),
    )
    .context(&context)
    .create(BufWriter::new(file))?;
    let mut buf = Vec::with_capacity(4096);
    for (stamp, c) in &answers.commands {
        buf.clear();
        serde_json::to_writer(&mut buf, c)?;
        commands.log_with_meta(&buf, PartialMetadata::with_log_time(*stamp));
    }
    for (stamp, s) in &answers.statuses {
        buf.clear();
        serde_json::to_writer(&mut buf, s)?;
        statuses.log_with_meta(&buf, PartialMetadata::with_log_time(*stamp));
    }
    let mut file = mcap.close()?;
    file.flush().map_err(|source| RecorderError::Create {
        path: path.display().to_string(),
        source,
    })?;
    std::fs::metadata(path)
        .map(|m| m.len())
        .map_err(|source| RecorderError::Read {
            path: path.display().to_string(),
            source,
        })
}
