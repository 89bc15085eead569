//! The `tita` command-line tool's parts, as a library: the binary (`src/main.rs`) parses the
//! command line and calls them; the end-to-end tests reuse the launch session.
//!
//! * [`run`]: launch the services, run a scenario, judge and report it ([`run::launch`] is the
//!   one launch session: children, their pids, the start-up handshake).
//! * [`cycles`]: one control cycle seen from outside the services, and a bounded subset of
//!   them for a figure; [`figure`]: the run figure and other plots.
//! * [`kin`]: query the planner's kinematics.
//! * [`jitter`]: timing of the planner cycle against its deadline.
//! * [`can`]: encode and decode the PiPER arm's CAN frames.
//! * [`record`]: record a running domain as MCAP (`tita record`), serve it live to Foxglove
//!   (`tita view`), replay a recording through the planner (`tita replay`), plot it
//!   (`tita plot`).
//! * [`sweep`]: `tita sweep`, the reachability and accuracy map over many targets, in worker
//!   processes and shards.
//! * [`task`]: `tita task send`, a task into a running domain, followed through its lifecycle.
//! * [`sim`]: `tita sim dynamics`, the simulator's dynamics at a state.
//! * [`replay`]: a recording streamed through the planner node, each answer compared with the
//!   recorded command.

pub mod can;
pub mod cycles;
pub mod figure;
pub mod jitter;
pub mod kin;
pub mod record;
pub mod replay;
pub mod run;
pub mod sim;
pub mod sweep;
pub mod task;
