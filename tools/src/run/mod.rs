//! `tita run <scenario>`: launch the planner and the simulator, send the task, record, judge.
//!
//! Both services are started as child processes (the sibling binaries of `tita`), in their own
//! iceoryx2 domain. `tita` itself is a third, passive participant: it sends the [`Task`] and
//! records every `RobotState`, `WholeBodyCommand` and `PlannerStatus` from shared memory; it
//! never sits in the control loop. At the end (or on an error or Ctrl-C) it stops and reaps the
//! children, then writes the result JSON, a CSV of the per-cycle signals and a plot.
//!
//! The run's tasks are its steps ([`steps`]): one for a reach or a stand, a scenario file's for
//! `tita run scenario FILE.toml`. Tasks sent into the run's domain by others (`tita task send`)
//! are followed and judged like its own.
//!
//! The robot side ([`robot`]) is `sim-svc`, or with `--robot bridge` the real-robot chain:
//! `robot-bridge` driving `robot-emulator` through the robot's own interfaces.

pub mod launch;
pub mod live_tasks;
pub mod report;
pub mod robot;
pub mod scenario;
pub mod steps;
pub mod trace;

pub use scenario::{run, RunArgs};
