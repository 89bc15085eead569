//! Recording, live view and reading back of the stack's traffic, in the formats robotics tools
//! read: MCAP files and the Foxglove WebSocket protocol.
//!
//! * [`topics`]: the channels (one per service, plus the 3-D view's), their JSON schemas
//!   (derived from the payload types, so every field carries its unit) and metadata.
//! * [`sequence`]: per-service sequence accounting; a gap becomes an event, never hidden.
//! * [`frames`]: `foxglove.FrameTransforms` for every URDF link from a measured state.
//! * [`scene`]: `foxglove.SceneUpdate` markers: EE target, desired and actual EE path.
//! * [`logger`]: turns [`Sample`]s into messages on a Foxglove context's channels.
//! * [`writer`]: [`Recorder`], the MCAP file (chunked, flushed periodically, finished on close).
//! * [`live`]: [`LiveView`], the same channels over the Foxglove WebSocket protocol, with a
//!   viewer rate that drops when the viewer falls behind.
//! * [`cdr`]: the payloads' encoding (ROS 2 CDR) and `ros2msg` schemas, derived from the types.
//! * [`reader`]: [`RecordingReader`], a recording as a stream of decoded messages in flat
//!   memory; [`Recording`], a short one in memory (tests).
//! * [`join`]: [`join::CycleJoin`], states, commands and statuses joined into cycles.
//! * [`tasks`]: [`tasks::TaskTimeline`], every task's lifecycle from the statuses.
//!
//! Nothing here sits in a control loop: the samples come from recorder inboxes of other
//! processes' services (iceoryx2 never makes a publisher wait for a subscriber).

#![forbid(unsafe_code)]

pub mod cdr;
pub mod frames;
pub mod join;
pub mod live;
pub mod logger;
pub mod reader;
pub mod recover;
pub mod requests;
pub mod scene;
pub mod sequence;
pub mod tasks;
pub mod topics;
pub mod writer;

use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};

pub use live::{LiveOptions, LiveView};
pub use reader::{Entry, Message, Recording, RecordingReader};
pub use writer::{ConfigOverlay, RecordOptions, Recorder, RecordingSummary, ReplayWriter};

/// One sample taken from one of the stack's services.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sample {
    State(RobotState),
    Command(WholeBodyCommand),
    Status(PlannerStatus),
    Task(Task),
}

impl Sample {
    /// The sample's header.
    pub fn header(&self) -> &shared_types::msg::Header {
        match self {
            Sample::State(s) => &s.header,
            Sample::Command(c) => &c.header,
            Sample::Status(s) => &s.header,
            Sample::Task(t) => &t.header,
        }
    }

    /// The service the sample came from.
    pub fn service(&self) -> shared_types::service::Service {
        use shared_types::service::Service;
        match self {
            Sample::State(_) => Service::RobotState,
            Sample::Command(_) => Service::Command,
            Sample::Status(_) => Service::PlannerStatus,
            Sample::Task(_) => Service::Task,
        }
    }
}

/// Errors of recording, viewing and reading.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    #[error("cannot create {path}")]
    Create {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot read {path}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("MCAP")]
    Mcap(#[from] mcap::McapError),
    #[error("Foxglove SDK")]
    Foxglove(#[from] foxglove::FoxgloveError),
    #[error("robot model")]
    Model(#[from] tita_model::ModelError),
    #[error("CDR encoding")]
    Cdr(#[from] cdr_encoding::Error),
    #[error("payload layout")]
    Layout(#[from] cdr::LayoutError),
    #[error("{path}: a message on {topic} does not decode")]
    Decode {
        path: String,
        topic: String,
        #[source]
        source: cdr::DecodeError,
    },
    #[error(
        "{path} holds JSON payloads (a recording made before they were recorded as CDR); this \
         build reads CDR recordings only: read it with the build that recorded it"
    )]
    JsonEra { path: String },
    #[error("{path}: {reason}")]
    Invalid { path: String, reason: String },
    #[error("cannot start the WebSocket runtime")]
    Runtime(#[source] std::io::Error),
}
