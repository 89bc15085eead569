//! The AgileX PiPER arm over CAN, for the robot bridge and the emulated arm.
//!
//! * [`frame`]: a classic CAN frame.
//! * [`codec`]: typed PiPER messages ↔ frames (pure).
//! * [`transport`]: the [`transport::CanTransport`] trait and its implementations (SocketCAN,
//!   in-memory, candump log writer, cannelloni UDP).
//! * [`arm`]: the arm's command side as a state machine: enable sequence, MOVE J position
//!   targets at a fixed rate, faults from the arm's status (time passed in, no I/O).
//! * [`emulated`]: a stand-in for the arm's firmware at the frame level (tests, dry runs).
//! * [`bus_load`]: frames per second and the share of the 1 Mbit/s bus they take.
#![forbid(unsafe_code)]

pub mod arm;
pub mod bus_load;
pub mod codec;
pub mod emulated;
pub mod frame;
pub mod transport;

pub use frame::CanFrame;
