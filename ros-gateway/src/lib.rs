//! A running domain's ROS 2 face, without a ROS installation (DDS through `ros2-client`, as
//! the base's link in `tita_ros`).
//!
//! * in: `geometry_msgs/PoseStamped` on `<ns>/ee/target_pose` (frame `world` or `odom`), a goal
//!   or a stream of them, as the planner's `Track` tasks ([`goal`]);
//! * out: `sensor_msgs/JointState` on `<ns>/joint_states` (legs, wheels, arm),
//!   `tf2_msgs/TFMessage` on `/tf` (world → the torso → every link), the EE pose on
//!   `<ns>/ee/pose`, the task lifecycle on `<ns>/ee/task_status` (JSON in `std_msgs/String`)
//!   ([`feedback`]).
//!
//! [`gateway::Gateway`] is the object that steps; the `ros-gateway` binary wires it to the
//! domain's iceoryx2 services and the clock.

#![forbid(unsafe_code)]

pub mod feedback;
pub mod gateway;
pub mod goal;
pub mod msg;

pub use gateway::{Gateway, GatewayCounters, GatewaySettings};
