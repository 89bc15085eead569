//! The TITA base's ROS 2 interface, spoken over DDS directly (RustDDS through `ros2-client`),
//! without a ROS installation.
//!
//! * [`client`]: the bridge side. [`BaseClient`] publishes `LocomotionCmd` on
//!   `/<ns>/command/user/command` at the configured rate and keeps the newest joint states,
//!   IMU, odometry and fsm mode with their receive instants; start-up wait, stale-feedback fault
//!   and hold by [`supervision`].
//! * [`emulated`]: the robot side. [`EmulatedBase`] subscribes to `LocomotionCmd` and publishes
//!   the feedback at the robot's rates from values its caller supplies (a simulator).
//! * Pure parts, plain data in, no I/O, no clocks: [`msg`] (the ROS messages in CDR layout),
//!   [`feedback`] and [`command`] (per-message conversions), [`attitude`] (torso pitch and roll
//!   from the IMU quaternion), [`supervision`], [`fsm_mode`].
//! * [`settings`]: what the link is told (topics, rates, limits); the stack's configuration
//!   fills them with feature `config`.
//!
//! Both sides do their DDS work on a thread of their own and talk to their caller through
//! wait-free triple buffers: the caller's loop never blocks on DDS, never takes a lock, never
//! allocates to read the newest feedback or to hand over a command.

#![forbid(unsafe_code)]

pub mod attitude;
pub mod client;
pub mod command;
pub mod emulated;
pub mod error;
pub mod feedback;
pub mod fsm_mode;
pub mod msg;
pub mod participant;
pub mod settings;
pub mod supervision;

pub use client::{BaseClient, BaseFeedback, LinkStats, Stamped};
pub use command::ReceivedCommand;
pub use emulated::{CommandInbox, EmulatedBase, RobotFeedback};
pub use error::LinkError;
pub use fsm_mode::FsmMode;
pub use settings::{ClientSettings, LinkSettings, RobotSettings, Topics};
pub use supervision::{BaseCommand, BaseFault, BasePhase, Setpoint, Stream};
