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
//! * [`reader`]: [`Recording::read`], the recorded tasks, states, commands and statuses in
//!   order (replay, tests).
//! * [`replay`]: the recorded tasks and states through the planner node, each answer compared
//!   with the recorded command bit for bit.
//!
//! Nothing here sits in a control loop: the samples come from recorder inboxes of other
//! processes' services (iceoryx2 never makes a publisher wait for a subscriber).

#![forbid(unsafe_code)]

pub mod frames;
pub mod live;
pub mod logger;
pub mod reader;
pub mod replay;
pub mod scene;
pub mod sequence;
pub mod topics;
pub mod writer;

use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};

pub use live::{LiveOptions, LiveView};
pub use reader::Recording;
pub use writer::{ConfigOverlay, RecordOptions, Recorder, RecordingSummary};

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
    #[error("cannot create {path}: {source}")]
    Create {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("Foxglove SDK: {0}")]
    Foxglove(#[from] foxglove::FoxgloveError),
    #[error("robot model: {0}")]
    Model(#[from] tita_model::ModelError),
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    #[error("{path}: {reason}")]
    Invalid { path: String, reason: String },
    #[error("cannot start the WebSocket runtime: {0}")]
    Runtime(std::io::Error),
}
