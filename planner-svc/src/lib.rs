//! The whole-body QP planner of the TITA-PiPER robot.
//!
//! Pure math, no I/O and no clocks: the service loop in the `planner-svc` binary wires it to
//! iceoryx2 and time.
//!
//! * [`model`]: what the planner reads from the URDF.
//! * [`kinematics`]: EE position, Jacobian and J̇q̇ (paper eq. 1-3).

pub mod kinematics;
pub mod model;
