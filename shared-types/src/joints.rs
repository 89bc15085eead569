//! The joints of the payloads' joint arrays, by their URDF names, in array order.

/// Joint names of the TITA legs in the order of `RobotState::leg_q_rad`.
pub const LEG_JOINTS: [&str; crate::N_LEG] = [
    "left_leg_1",
    "left_leg_2",
    "left_leg_3",
    "left_leg_4",
    "right_leg_1",
    "right_leg_2",
    "right_leg_3",
    "right_leg_4",
];

/// Joint names of the PiPER arm in the order of `RobotState::arm_q_rad`.
pub const ARM_JOINTS: [&str; crate::N_ARM] =
    ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"];

/// Joint names of the PiPER gripper's fingers in the order of `RobotState::gripper_finger_m`:
/// prismatic, each opening from 0 (closed, on the tool's axis) outwards along the gripper's +y
/// and -y; the gripper's opening is their sum.
pub const GRIPPER_JOINTS: [&str; crate::N_FINGER] = ["joint7", "joint8"];
