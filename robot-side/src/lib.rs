//! What every robot side does, whatever robot it stands for.
//!
//! A robot side (the Rapier simulator, the bridge to the real robot, the kinematic robot of
//! the tests) subscribes to `WholeBodyCommand`s and publishes a `RobotState` every control period.
//! This crate holds the parts they share; it depends on no physics engine and no hardware.
//!
//! * [`supervisor`]: command validation (ranges from [`shared_types::contract`], duplicates,
//!   continuity), the [`watchdog`], and the counters every `RobotState` reports.
//! * [`shaping`]: the onboard shaping of the base references (bounded acceleration and jerk).
//! * [`side`]: the [`RobotSide`] trait: what a robot side does each period.
//! * [`ipc`]: the driver's ports over the iceoryx2 services.
//! * [`service`]: the loop around the driver that every robot side's binary runs (signals,
//!   rate-limited event log).
//! * [`driver`]: the loop that runs a [`RobotSide`] against its ports, in lockstep or on
//!   real-time deadlines, and detects a silent planner.
//! * [`kinematic`]: [`KinematicRobot`], a robot side that follows its commands exactly.
//! * [`gripper`]: a gripper's stall told from its feedback (the real PiPER reports none).
#![forbid(unsafe_code)]

pub mod cli;
pub mod driver;
pub mod gripper;
pub mod ipc;
pub mod kinematic;
pub mod service;
pub mod shaping;
pub mod side;
pub mod supervisor;
pub mod watchdog;

pub use driver::{CommandPort, Driver, DriverError, Pace, PeriodEvent, Received, StatePort};
pub use kinematic::KinematicRobot;
pub use shaping::{BaseReference, BaseTarget, ShapingLimits};
pub use shared_types::contract::{CommandLimits, CommandRejection};
pub use side::RobotSide;
pub use supervisor::{Directive, Supervisor};
pub use watchdog::{Supervision, Watchdog};
