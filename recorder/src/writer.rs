//! The MCAP recorder.
//!
//! Messages go into zstd-compressed chunks. Every [`RecordOptions::flush_period`] the open
//! chunk is closed and the file flushed, so a recorder that is killed leaves a file whose
//! complete chunks any MCAP reader recovers (`mcap recover`, [`crate::Recording::recover`]): at
//! most the last period is lost. [`Recorder::finish`] writes the per-service sequence counts as
//! an MCAP metadata record named [`topics::SUMMARY_METADATA`], then the summary section and
//! footer.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::{Context, McapCompression, McapWriteOptions, McapWriter, McapWriterHandle};
use serde::Serialize;
use shared_types::msg::{PlannerStatus, WholeBodyCommand};
use shared_types::service::Service;

use crate::logger::{cdr_channel, log_cdr, Logger, LoggerOptions};
use crate::sequence::SequenceCounts;
use crate::topics::{self, CONFIG_METADATA, SUMMARY_METADATA};
use crate::{RecorderError, Sample};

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
    /// The configuration overlay of the recorded services, written as
    /// [`topics::CONFIG_METADATA`].
    pub config: ConfigOverlay,
}

impl RecordOptions {
    /// 4 MiB chunks, flushed every 2 s: a killed recorder loses at most the last 2 s. Each
    /// closed chunk leaves an index in memory for the file's summary (about 550 bytes with the
    /// allocator's share, measured): at a stand's 1.2 MB/s of payloads that is one chunk per
    /// flush, 0.25 kB/s, about 0.9 MB per hour (1 MiB chunks flushed every second made two per
    /// second: 4 MB per hour).
    pub fn new(domain: &str, urdf: &str) -> Self {
        Self {
            logger: LoggerOptions::new(domain, urdf),
            chunk_size_bytes: 4 << 20,
            flush_period: Duration::from_secs(2),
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

/// The answers of a replay, written as they are made to a new MCAP file: `/replay/command` and
/// `/replay/planner_status` (the schemas of `/command` and `/planner_status`), each message
/// logged at the stamp of the recorded state it answers, so that opened next to the recording
/// in Foxglove the two line up.
pub struct ReplayWriter {
    // Declared before the context: the writer unregisters from it when dropped.
    mcap: McapWriterHandle<BufWriter<File>>,
    commands: Arc<foxglove::RawChannel>,
    statuses: Arc<foxglove::RawChannel>,
    _context: Arc<Context>,
    buf: Vec<u8>,
    path: PathBuf,
}

impl std::fmt::Debug for ReplayWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReplayWriter")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl ReplayWriter {
    /// Creates (or truncates) `path`; `domain` goes into the channels' metadata.
    pub fn create(path: &Path, domain: &str) -> Result<Self, RecorderError> {
        let context = Context::new();
        let channel = |topic: &str, service: Service| -> Result<_, RecorderError> {
            cdr_channel(
                &context,
                topic,
                &topics::service_layout(service)?,
                topics::channel_metadata(domain, Some(service)),
            )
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
        Ok(Self {
            mcap,
            commands,
            statuses,
            _context: context,
            buf: Vec::with_capacity(1024),
            path: path.to_owned(),
        })
    }

    /// Logs one replayed cycle at `stamp_ns`, the stamp of the state it answers.
    pub fn log(
        &mut self,
        stamp_ns: u64,
        command: &WholeBodyCommand,
        status: &PlannerStatus,
    ) -> Result<(), RecorderError> {
        log_cdr(&mut self.buf, &self.commands, command, stamp_ns)?;
        log_cdr(&mut self.buf, &self.statuses, status, stamp_ns)
    }

    /// Closes the file; returns its size, bytes.
    pub fn finish(self) -> Result<u64, RecorderError> {
        let mut file = self.mcap.close()?;
        file.flush().map_err(|source| RecorderError::Create {
            path: self.path.display().to_string(),
            source,
        })?;
        std::fs::metadata(&self.path)
            .map(|m| m.len())
            .map_err(|source| RecorderError::Read {
                path: self.path.display().to_string(),
                source,
            })
    }
}
