//! What the gateway publishes, from the domain's newest robot state and planner status: plain
//! data in, messages out.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Serialize;
use shared_types::joints::{ARM_JOINTS, LEG_JOINTS};
use shared_types::msg::{PlannerStatus, RobotState, TaskReason, TaskState};
use tita_model::RobotModel;
use tita_ros::msg::{Header, JointState, Point, Pose, Quaternion, Time, Vector3};

use crate::msg::{PoseStamped, TfMessage, Transform, TransformStamped};

/// The planner's world frame, the parent of every published pose.
pub const WORLD_FRAME: &str = recorder::frames::WORLD_FRAME;
/// The joint whose child frame is the tool centre point (the URDF's `tcp`).
const TCP_JOINT: &str = "tcp_joint";

/// Every joint the state measures: the legs (wheels included) then the arm, by the URDF's
/// names.
pub fn joint_state(state: &RobotState, stamp: Time) -> JointState {
    JointState {
        header: Header {
            stamp,
            frame_id: String::new(),
        },
        name: LEG_JOINTS
            .iter()
            .chain(ARM_JOINTS.iter())
            .map(|n| (*n).to_owned())
            .collect(),
        position: state
            .leg_q_rad
            .iter()
            .chain(&state.arm_q_rad)
            .copied()
            .collect(),
        velocity: state
            .leg_qd_radps
            .iter()
            .chain(&state.arm_qd_radps)
            .copied()
            .collect(),
        effort: Vec::new(),
    }
}

/// World → torso and every joint's parent → child link of the state (the frames the
/// recording's `/tf` holds), stamped `stamp`.
pub fn transforms(
    frames: &recorder::frames::FrameModel,
    state: &RobotState,
    stamp: Time,
) -> TfMessage {
    let transforms = frames
        .transforms(state)
        .transforms
        .into_iter()
        .map(|t| {
            let p = t.translation.unwrap_or_default();
            let q = t
                .rotation
                .map_or([0.0, 0.0, 0.0, 1.0], |q| [q.x, q.y, q.z, q.w]);
            TransformStamped {
                header: Header {
                    stamp,
                    frame_id: t.parent_frame_id,
                },
                child_frame_id: t.child_frame_id,
                transform: Transform {
                    translation: Vector3::from_array([p.x, p.y, p.z]),
                    rotation: Quaternion::from_xyzw(q),
                },
            }
        })
        .collect();
    TfMessage { transforms }
}

/// The tool centre point's pose in the world: the state's torso pose and arm angles through
/// the URDF's chain.
pub fn ee_pose(model: &RobotModel, state: &RobotState, stamp: Time) -> PoseStamped {
    let [x, y, z] = state.torso_position_m;
    let [roll, pitch, yaw] = state.torso_rpy_rad;
    let torso = Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    );
    let tcp = torso
        * model
            .link_pose_in_torso(&state.arm_q_rad, TCP_JOINT)
            .unwrap_or_default();
    let p = tcp.translation.vector;
    let q = tcp.rotation.into_inner();
    PoseStamped {
        header: Header {
            stamp,
            frame_id: WORLD_FRAME.to_owned(),
        },
        pose: Pose {
            position: Point {
                x: p.x,
                y: p.y,
                z: p.z,
            },
            orientation: Quaternion::from_xyzw([q.i, q.j, q.k, q.w]),
        },
    }
}

/// The task lifecycle as `<ns>/ee/task_status` carries it (JSON in a `std_msgs/String`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskStatusReport {
    /// The task's id (0: a goal the gateway refused before it became a task).
    pub task_id: u64,
    /// `accepted`, `active`, `arrived`, `settled`, `preempted`, `timed_out`, `rejected`.
    pub state: &'static str,
    /// Why, in words (empty for nothing to add).
    pub reason: String,
    /// Measured EE to the goal, m.
    pub error_m: f64,
    /// What the task asked for, and the goal planned (the closest reachable point), m.
    pub target_m: [f64; 3],
    pub goal_m: [f64; 3],
    /// Tasks waiting behind it.
    pub tasks_waiting: u32,
    /// The stamp of the pose that started the task, when it came through this gateway.
    pub goal_stamp: Option<Time>,
    /// That pose gave an orientation, which the position-only planner ignores.
    pub orientation_ignored: bool,
}

impl TaskStatusReport {
    /// The running task of `status`.
    pub fn of(status: &PlannerStatus, goal_stamp: Option<Time>, orientation_ignored: bool) -> Self {
        Self {
            task_id: status.task_id,
            state: TaskState::from_u32(status.task_state).map_or("unknown", TaskState::name),
            reason: TaskReason::from_u32(status.task_reason)
                .map_or("", TaskReason::text)
                .to_owned(),
            error_m: status.task_error_m,
            target_m: status.task_target_m,
            goal_m: status.task_goal_m,
            tasks_waiting: status.tasks_waiting,
            goal_stamp,
            orientation_ignored,
        }
    }

    /// A goal refused by the gateway: `why` in words.
    pub fn refused(target_m: [f64; 3], why: String, goal_stamp: Time) -> Self {
        Self {
            task_id: 0,
            state: TaskState::Rejected.name(),
            reason: why,
            error_m: f64::NAN,
            target_m,
            goal_m: target_m,
            tasks_waiting: 0,
            goal_stamp: Some(goal_stamp),
            orientation_ignored: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tita_model::BUILTIN_URDF;

    fn home_state() -> RobotState {
        let cfg = shared_types::config::Config::default();
        let q = tita_model::home_configuration(&cfg.robot);
        let mut s = RobotState {
            torso_position_m: [q[0] + 0.4, q[1] - 0.2, q[2]],
            torso_rpy_rad: [0.0, 0.0, q[3] + 0.3],
            ..RobotState::default()
        };
        s.arm_q_rad[..3].copy_from_slice(&q[4..7]);
        s.arm_q_rad[3..].copy_from_slice(&cfg.robot.arm_hold_j456_rad);
        s.leg_q_rad[3] = 12.5;
        s
    }

    #[test]
    fn the_ee_pose_is_the_models_tool_point() {
        let model = RobotModel::from_urdf_str(BUILTIN_URDF).expect("model");
        let s = home_state();
        let pose = ee_pose(&model, &s, Time::default());
        let tcp = model.tcp_in_world(&s.torso_position_m, &s.torso_rpy_rad, &s.arm_q_rad);
        let p = &pose.pose.position;
        assert!((nalgebra::Vector3::new(p.x, p.y, p.z) - tcp).norm() < 1e-12);
        let q = pose.pose.orientation.to_xyzw();
        assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(pose.header.frame_id, "world");
    }

    #[test]
    fn joint_states_name_every_joint_wheels_included() {
        let js = joint_state(&home_state(), Time::default());
        assert_eq!(js.name.len(), 14);
        assert_eq!(js.position.len(), 14);
        assert_eq!(js.velocity.len(), 14);
        let wheel = js
            .name
            .iter()
            .position(|n| n == LEG_JOINTS[3])
            .expect("wheel");
        assert_eq!(js.position[wheel], 12.5);
        assert_eq!(js.name[8], ARM_JOINTS[0]);
    }

    #[test]
    fn transforms_start_at_the_world() {
        let frames = recorder::frames::FrameModel::from_urdf_str(BUILTIN_URDF).expect("frames");
        let tf = transforms(&frames, &home_state(), Time::default());
        assert_eq!(tf.transforms[0].header.frame_id, "world");
        assert_eq!(tf.transforms[0].child_frame_id, frames.root_link());
        assert!(tf.transforms.iter().any(|t| t.child_frame_id == "tcp"));
    }
}
