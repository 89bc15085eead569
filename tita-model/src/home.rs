//! The start configuration of every run: the robot standing at the world origin.

use shared_types::config::RobotConfig;
use shared_types::NQ;

/// The start configuration of the experiments in the planner's coordinates (torso x, y, z, yaw,
/// J1..J3): torso at the world origin at its nominal height (`robot.nominal_height_m`), heading
/// along +x, arm J1..J3 at the configured home posture (`robot.arm_home_rad`; J4..J6 at
/// `robot.arm_hold_j456_rad`). The simulator starts its robot there, the planner plans from it.
pub fn home_configuration(robot: &RobotConfig) -> [f64; NQ] {
    [
        0.0,
        0.0,
        robot.nominal_height_m,
        0.0,
        robot.arm_home_rad[0],
        robot.arm_home_rad[1],
        robot.arm_home_rad[2],
    ]
}
