//! The real TITA-PiPER as a robot side of the stack: the PiPER arm over CAN (`piper-can`), the
//! TITA base over ROS 2 (`tita-ros`), behind the same iceoryx2 services the simulator offers.
//!
//! * [`bridge`]: [`BridgeRobot`], the `robot_side::RobotSide` that exchanges with both each
//!   control period (validation, watchdog and the driver loop are `robot_side`'s).
//! * [`assembly`]: one `RobotState` per period from streams at different rates, with their ages
//!   and fault flags (pure).
//! * [`dry_run`]: the dry run's CAN transport (candump log and an emulated arm).
//! * [`bus`]: the transport the binary chose.
#![forbid(unsafe_code)]

pub mod assembly;
pub mod bridge;
pub mod bus;
pub mod dry_run;

pub use bridge::{
    BadTraffic, BaseLink, BridgeClock, BridgeCounters, BridgeError, BridgeRobot, Readiness,
};
