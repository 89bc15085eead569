//! Turns [`Sample`]s into messages on the channels of one Foxglove [`Context`].
//!
//! The context's sinks decide where the messages go: an MCAP file ([`crate::Recorder`]) or a
//! WebSocket server ([`crate::LiveView`]). Per sample:
//!
//! * the payload, CDR-encoded ([`crate::cdr`]), on its service's topic with log time =
//!   `header.stamp_ns`;
//! * a [`SequenceEvent`] on `/recorder/gap` if its sequence number skipped or went back;
//! * before the first sample: the URDF on `/robot_description`;
//! * for a state, every [`LoggerOptions::frames_period_s`] of robot time: the link frames on
//!   `/tf`; every [`LoggerOptions::markers_period_s`]: the EE markers on `/markers`.
//!
//! A channel without a sink (a live view nobody subscribed to) costs no encoding.

use std::collections::BTreeMap;
use std::sync::Arc;

use foxglove::messages::{FrameTransforms, SceneUpdate};
use foxglove::{Channel, Context, PartialMetadata, RawChannel, Schema};
use serde::Serialize;
use shared_types::msg::{TaskKind, WholeBodyCommand};
use shared_types::service::Service;

use crate::cdr::{self, MessageLayout};
use crate::frames::FrameModel;
use crate::scene::EeMarkers;
use crate::sequence::{SequenceCounts, SequenceEvent, SequenceTracker};
use crate::topics::{self, RobotDescription};
use crate::{RecorderError, Sample};

/// What to log besides the payloads.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggerOptions {
    /// iceoryx2 domain the samples come from (channel metadata).
    pub domain: String,
    /// URDF text (`/robot_description`, and the joint tree of `/tf`).
    pub urdf: String,
    /// Robot time between two `/tf` messages, s (0: every state).
    pub frames_period_s: f64,
    /// Robot time between two `/markers` messages, s.
    pub markers_period_s: f64,
    /// Wall time between two repetitions of `/robot_description` (a live viewer that connects
    /// later needs it too), s; `None`: once.
    pub description_repeat_s: Option<f64>,
}

impl LoggerOptions {
    /// Defaults for `domain` and `urdf`: frames at 50 Hz and markers at 10 Hz of robot time,
    /// the description once.
    pub fn new(domain: &str, urdf: &str) -> Self {
        Self {
            domain: domain.to_owned(),
            urdf: urdf.to_owned(),
            frames_period_s: 0.02,
            markers_period_s: 0.1,
            description_repeat_s: None,
        }
    }
}

/// Index of a service in per-service arrays: the order of [`Service::ALL`].
fn index(service: Service) -> usize {
    match service {
        Service::RobotState => 0,
        Service::Command => 1,
        Service::Task => 2,
        Service::PlannerStatus => 3,
    }
}

/// Robot-time pacing of a periodic message.
#[derive(Debug, Clone, Copy)]
struct Throttle {
    period_s: f64,
    last_s: Option<f64>,
}

impl Throttle {
    fn new(period_s: f64) -> Self {
        Self {
            period_s,
            last_s: None,
        }
    }

    /// Whether a message is due at robot time `t_s` (a clock that went back restarts).
    fn due(&mut self, t_s: f64) -> bool {
        let due = match self.last_s {
            None => true,
            Some(last) => t_s - last >= self.period_s || t_s < last,
        };
        if due {
            self.last_s = Some(t_s);
        }
        due
    }
}

/// The channels of one context and the state behind the derived messages.
pub struct Logger {
    services: [Arc<RawChannel>; 4],
    gap: Arc<RawChannel>,
    description: Arc<RawChannel>,
    transforms: Channel<FrameTransforms>,
    markers: Channel<SceneUpdate>,
    trackers: [SequenceTracker; 4],
    events: u64,
    frames: FrameModel,
    ee: EeMarkers,
    frames_pace: Throttle,
    markers_pace: Throttle,
    urdf: String,
    description_repeat_s: Option<f64>,
    description_logged_at: Option<std::time::Instant>,
    /// Log every n-th state (and the commands and statuses answering it); tasks, gaps and the
    /// derived messages' pacing are unaffected. 1 logs everything.
    decimation: u64,
    buf: Vec<u8>,
}

impl std::fmt::Debug for Logger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Logger")
            .field("counts", &self.counts())
            .field("decimation", &self.decimation)
            .finish_non_exhaustive()
    }
}

/// A CDR channel on `ctx` with the `ros2msg` schema of `layout`.
pub fn cdr_channel(
    ctx: &Arc<Context>,
    topic: &str,
    layout: &MessageLayout,
    metadata: BTreeMap<String, String>,
) -> Result<Arc<RawChannel>, RecorderError> {
    let schema = Schema::new(
        layout.schema_name.as_str(),
        cdr::SCHEMA_ENCODING,
        layout.definition.as_bytes().to_vec(),
    );
    Ok(ctx
        .channel_builder(topic)
        .message_encoding(cdr::MESSAGE_ENCODING)
        .schema(schema)
        .metadata(metadata)
        .build_raw()?)
}

/// Logs `value` CDR-encoded on `channel` at `stamp_ns` (nothing when the channel has no sink).
pub fn log_cdr<T: Serialize>(
    buf: &mut Vec<u8>,
    channel: &RawChannel,
    value: &T,
    stamp_ns: u64,
) -> Result<(), RecorderError> {
    if !channel.has_sinks() {
        return Ok(());
    }
    cdr::encode(value, buf)?;
    channel.log_with_meta(buf, PartialMetadata::with_log_time(stamp_ns));
    Ok(())
}

impl Logger {
    /// Creates the channels on `ctx`.
    pub fn new(ctx: &Arc<Context>, opts: &LoggerOptions) -> Result<Self, RecorderError> {
        let frames = FrameModel::from_urdf_str(&opts.urdf)?;
        let meta = |s: Option<Service>| topics::channel_metadata(&opts.domain, s);
        let service_channel = |s: Service| -> Result<_, RecorderError> {
            cdr_channel(
                ctx,
                topics::topic(s),
                &topics::service_layout(s)?,
                meta(Some(s)),
            )
        };
        let services = [
            service_channel(Service::RobotState)?,
            service_channel(Service::Command)?,
            service_channel(Service::Task)?,
            service_channel(Service::PlannerStatus)?,
        ];
        let gap = cdr_channel(
            ctx,
            topics::GAP,
            &MessageLayout::of::<SequenceEvent>()?,
            meta(None),
        )?;
        let description = cdr_channel(
            ctx,
            topics::ROBOT_DESCRIPTION,
            &MessageLayout::of::<RobotDescription>()?.named(topics::ROBOT_DESCRIPTION_SCHEMA),
            meta(None),
        )?;
        let transforms = ctx
            .channel_builder(topics::TRANSFORMS)
            .metadata(meta(None))
            .build::<FrameTransforms>();
        let markers = ctx
            .channel_builder(topics::MARKERS)
            .metadata(meta(None))
            .build::<SceneUpdate>();
        Ok(Self {
            services,
            gap,
            description,
            transforms,
            markers,
            trackers: Service::ALL.map(SequenceTracker::new),
            events: 0,
            frames,
            ee: EeMarkers::default(),
            frames_pace: Throttle::new(opts.frames_period_s),
            markers_pace: Throttle::new(opts.markers_period_s),
            urdf: opts.urdf.clone(),
            description_repeat_s: opts.description_repeat_s,
            description_logged_at: None,
            decimation: 1,
            buf: Vec::with_capacity(4096),
        })
    }

    fn maybe_log_description(&mut self, stamp_ns: u64) -> Result<(), RecorderError> {
        let due = match (self.description_logged_at, self.description_repeat_s) {
            (None, _) => true,
            (Some(at), Some(every_s)) => at.elapsed().as_secs_f64() >= every_s,
            (Some(_), None) => false,
        };
        if due {
            let d = RobotDescription {
                data: self.urdf.clone(),
            };
            log_cdr(&mut self.buf, &self.description, &d, stamp_ns)?;
            self.description_logged_at = Some(std::time::Instant::now());
        }
        Ok(())
    }

    /// Logs every n-th state (and what answers it) from now on; `n` = 1 logs everything.
    pub fn set_decimation(&mut self, n: u64) {
        self.decimation = n.max(1);
    }

    /// The current decimation.
    pub fn decimation(&self) -> u64 {
        self.decimation
    }

    fn kept(&self, state_seq: u64) -> bool {
        state_seq.is_multiple_of(self.decimation)
    }

    /// Logs one sample and what it implies.
    pub fn log(&mut self, sample: &Sample) -> Result<(), RecorderError> {
        let h = *sample.header();
        self.maybe_log_description(h.stamp_ns)?;
        let service = sample.service();
        let i = index(service);
        if let Some(event) = self.trackers[i].observe(h.seq) {
            self.events += 1;
            log_cdr(&mut self.buf, &self.gap, &event, h.stamp_ns)?;
        }
        let channel = &self.services[i];
        match sample {
            Sample::State(s) => {
                self.ee.actual.push(s.tcp_position_m);
                if self.kept(h.seq) {
                    log_cdr(&mut self.buf, channel, s, h.stamp_ns)?;
                }
                if self.frames_pace.due(s.time_s) && self.transforms.has_sinks() {
                    self.transforms
                        .log_with_time(&self.frames.transforms(s), h.stamp_ns);
                }
                if self.markers_pace.due(s.time_s) && self.markers.has_sinks() {
                    self.markers
                        .log_with_time(&self.ee.update(h.stamp_ns), h.stamp_ns);
                }
            }
            Sample::Command(c) => {
                if self.kept(c.answers_state_seq) {
                    log_cdr::<WholeBodyCommand>(&mut self.buf, channel, c, h.stamp_ns)?;
                }
            }
            Sample::Status(s) => {
                self.ee.desired.push(s.ee_desired_m);
                if self.kept(s.answers_state_seq) {
                    log_cdr(&mut self.buf, channel, s, h.stamp_ns)?;
                }
            }
            Sample::Task(t) => {
                self.ee.target_m =
                    (TaskKind::from_u32(t.kind) == Some(TaskKind::Reach)).then_some(t.target_m);
                log_cdr(&mut self.buf, channel, t, h.stamp_ns)?;
            }
        }
        Ok(())
    }

    /// Sequence counts per service.
    pub fn counts(&self) -> [(Service, SequenceCounts); 4] {
        Service::ALL.map(|s| (s, self.trackers[index(s)].counts()))
    }

    /// Sequence events (gaps, restarts) logged so far.
    pub fn sequence_events(&self) -> u64 {
        self.events
    }

    /// Every URDF link (one frame each on `/tf`).
    pub fn links(&self) -> impl Iterator<Item = &str> {
        self.frames.links()
    }
}
