//! The whole-body QP planner of the TITA-PiPER robot.
//!
//! Pure math, no I/O and no clocks: the service loop in the `planner-svc` binary wires it to
//! iceoryx2 and time. The robot model and the kinematics of the paper's eq. (1)-(3) are
//! `tita_model`'s.
//!
//! * [`trajectory`]: the minimum-jerk EE trajectory and the PD reference (eq. 5/10).
//! * [`orientation`]: the tool's orientation task (beyond the paper): its error on SO(3) with a
//!   per-axis mask, the minimum-jerk reference between orientations, the PD reference.
//! * [`qp`]: the QP (eq. 6-13), its bounds, its solvers (dense active set, Clarabel as reference
//!   and fallback), a KKT check, a serialisable instance record.
//! * [`planner`]: one cycle from state to command, with modes and the braking fallback.
//! * [`lifecycle`]: a task's life (accepted, active, arrived, settled, preempted, timed out,
//!   rejected) and the queue of tasks behind the running one.
//! * [`node`]: the planner node: tasks and robot states in, commands and statuses out.
//! * [`plant`]: a kinematic plant that applies the planned accelerations exactly (benchmarks,
//!   `tita jitter qp`, tests); the planner itself never calls it.
//! * [`reach`]: the EE heights the robot can reach; unreachable targets become the closest
//!   reachable goal; the paper's reach target.
//! * [`stream`]: the EE reference of a streamed target (speed, acceleration and jerk bounded;
//!   held when the stream is silent).
//! * [`reference`]: integrated references and the measured-EE correction for a real robot side.
//! * [`wake`]: when the service looks for the next robot state (predictive wake-up).

pub mod lifecycle;
pub mod node;
pub mod orientation;
pub mod planner;
pub mod plant;
pub mod qp;
pub mod reach;
pub mod reference;
pub mod stream;
pub mod trajectory;
pub mod wake;

pub use node::PlannerNode;
pub use planner::{CycleOutput, Planner, PlannerError, PlannerInput, StreamTarget, TaskRequest};
