//! Types shared by every process of the TITA-PiPER stack.
//!
//! * [`msg`]: the `#[repr(C)]` payloads exchanged over iceoryx2 shared memory.
//! * [`joints`]: the joints of the payloads' joint arrays, in order.
//! * [`contract`]: what a robot side must obey in a command, and the one set of limits both
//!   the planner's output and the robot side's validation use.
//! * [`service`]: the service names, under a per-run domain prefix.
//! * [`config`]: the one TOML configuration every binary reads, with documented defaults.
//! * [`clock`]: the clock traits the libraries take instead of reading a clock.
//!
//! Plain data: no I/O but reading a configuration file, no clock, no iceoryx2 runtime. The
//! payloads only derive iceoryx2's `ZeroCopySend` marker (from its small trait and derive
//! crates); the runtime that sends them is `tita-ipc`.
//!
//! The wire protocol is versioned by [`PROTOCOL_VERSION`]. It is part of every payload's iceoryx2
//! type name, so two builds with different layouts refuse to connect (iceoryx2 reports
//! `IncompatibleTypes`) instead of misreading each other's memory.

pub mod clock;
pub mod config;
pub mod contract;
pub mod joints;
pub mod msg;
pub mod service;

/// Version of the shared-memory protocol. Bump it with every layout or meaning change of a
/// payload in [`msg`]; it is embedded in the payloads' iceoryx2 type names.
pub const PROTOCOL_VERSION: u32 = 7;

/// Number of generalized coordinates the planner controls: torso x, y, z, yaw and arm J1..J3.
pub const NQ: usize = 7;
/// Number of PiPER arm joints.
pub const N_ARM: usize = 6;
/// Number of PiPER gripper fingers.
pub const N_FINGER: usize = 2;
/// Number of TITA leg joints (4 per side: hip abduction, hip pitch, knee, wheel).
pub const N_LEG: usize = 8;
