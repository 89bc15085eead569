//! The simulated TITA-PiPER behind the real robot's own interfaces, for rehearsing the bridge
//! (`robot-bridge`) before anyone powers a robot: the TITA base's ROS 2 topics (LocomotionCmd
//! in; joint states, IMU, odometry, fsm mode out, at the robot's rates) and the PiPER arm's CAN
//! frames (enable, motion mode and joint targets in; status, joint angles and motor feedback
//! out), behaving as the robot's firmware does, with the Rapier simulation of `sim-svc` and its
//! onboard control as the robot.
//!
//! * [`arm`]: the arm's firmware: `piper_can`'s emulated protocol, MOVE J on the simulated arm,
//!   feedback at the arm's rates.
//! * [`base`]: the base's firmware: the newest command, the silence rule, the fsm mode.
//! * [`injection`]: faults on a schedule (`--inject`).
//! * [`robot`]: [`EmulatedRobot`], one control period of it all.
//!
//! The library is pure (frames, messages and the period in; references, frames and feedback
//! out); the `robot-emulator` binary moves the frames over a CAN transport, the messages over
//! DDS (`tita_ros::EmulatedBase`) and keeps real time.

#![forbid(unsafe_code)]

pub mod arm;
pub mod base;
pub mod garbage;
pub mod imperfections;
pub mod injection;
pub mod robot;

pub use injection::{FaultKind, Injection};
pub use robot::{EmulatedRobot, EmulatorError};
