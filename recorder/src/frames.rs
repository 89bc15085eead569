//! Link frames of the whole robot from a measured state, as `foxglove.FrameTransforms`.
//!
//! The joint tree (origins, axes) is the URDF's ([`tita_model::JointTree`]); the torso
//! pose in the world and every joint angle come from the [`RobotState`]: the legs from
//! `leg_q_rad` (order of [`LEG_JOINTS`]), the arm from `arm_q_rad` (order of [`ARM_JOINTS`]),
//! each of the gripper's fingers ([`GRIPPER_JOINTS`]) half of `gripper_width_m` (the PiPER
//! measures the opening only; its fingers move alike).
//! A viewer that loads the same URDF places every link's geometry on these frames.

use foxglove::messages::{FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use shared_types::joints::{ARM_JOINTS, GRIPPER_JOINTS, LEG_JOINTS};
use shared_types::msg::RobotState;
use tita_model::{JointTree, ModelError};

/// Name of the world frame (the fixed frame of a viewer).
pub const WORLD_FRAME: &str = "world";

/// Where a joint's angle comes from in a [`RobotState`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AngleSource {
    Leg(usize),
    Arm(usize),
    /// A finger: half the gripper's opening.
    Finger,
    /// Fixed joint, or a joint the state does not measure (held at 0).
    None,
}

/// The URDF joint tree with each joint's source of its angle.
#[derive(Debug, Clone)]
pub struct FrameModel {
    tree: JointTree,
    sources: Vec<AngleSource>,
}

/// Converts a monotonic stamp in nanoseconds to a Foxglove timestamp.
pub fn timestamp(stamp_ns: u64) -> Timestamp {
    let sec = u32::try_from(stamp_ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (stamp_ns % 1_000_000_000) as u32)
}

fn transform(parent: &str, child: &str, pose: &Isometry3<f64>, stamp_ns: u64) -> FrameTransform {
    let t = pose.translation.vector;
    let q = pose.rotation.into_inner();
    FrameTransform {
        timestamp: Some(timestamp(stamp_ns)),
        parent_frame_id: parent.to_owned(),
        child_frame_id: child.to_owned(),
        translation: Some(Vector3 {
            x: t.x,
            y: t.y,
            z: t.z,
        }),
        rotation: Some(Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

impl FrameModel {
    /// Builds the model from URDF text.
    pub fn from_urdf_str(urdf: &str) -> Result<Self, ModelError> {
        let tree = JointTree::from_urdf_str(urdf)?;
        let sources = tree
            .joints
            .iter()
            .map(|j| {
                if j.axis.is_none() {
                    AngleSource::None
                } else if let Some(i) = LEG_JOINTS.iter().position(|n| *n == j.name) {
                    AngleSource::Leg(i)
                } else if let Some(i) = ARM_JOINTS.iter().position(|n| *n == j.name) {
                    AngleSource::Arm(i)
                } else if GRIPPER_JOINTS.contains(&j.name.as_str()) {
                    AngleSource::Finger
                } else {
                    AngleSource::None
                }
            })
            .collect();
        Ok(Self { tree, sources })
    }

    /// Every link of the URDF.
    pub fn links(&self) -> impl Iterator<Item = &str> {
        self.tree.links.iter().map(String::as_str)
    }

    /// The root (torso) link.
    pub fn root_link(&self) -> &str {
        &self.tree.root_link
    }

    /// Torso pose in the world: position and roll, pitch, yaw (Z-Y-X intrinsic) of the state.
    pub fn torso_pose(state: &RobotState) -> Isometry3<f64> {
        let [x, y, z] = state.torso_position_m;
        let [roll, pitch, yaw] = state.torso_rpy_rad;
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        )
    }

    /// One transform per link: world → torso, then each joint's parent → child link, stamped
    /// with the state's header time.
    pub fn transforms(&self, state: &RobotState) -> FrameTransforms {
        let stamp = state.header.stamp_ns;
        let mut transforms = Vec::with_capacity(self.tree.joints.len() + 1);
        transforms.push(transform(
            WORLD_FRAME,
            &self.tree.root_link,
            &Self::torso_pose(state),
            stamp,
        ));
        for (j, src) in self.tree.joints.iter().zip(&self.sources) {
            let q = match *src {
                AngleSource::Leg(i) => state.leg_q_rad[i],
                AngleSource::Arm(i) => state.arm_q_rad[i],
                AngleSource::Finger => 0.5 * state.gripper_width_m,
                AngleSource::None => 0.0,
            };
            let q = if q.is_finite() { q } else { 0.0 };
            transforms.push(transform(
                &j.parent_link,
                &j.child_link,
                &j.child_pose(q),
                stamp,
            ));
        }
        FrameTransforms { transforms }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Quaternion as NQuaternion, Vector3 as NVector3};
    use std::collections::HashMap;

    fn iso(t: &FrameTransform) -> Isometry3<f64> {
        let p = t.translation.expect("translation");
        let r = t.rotation.expect("rotation");
        Isometry3::from_parts(
            Translation3::new(p.x, p.y, p.z),
            UnitQuaternion::from_quaternion(NQuaternion::new(r.w, r.x, r.y, r.z)),
        )
    }

    /// Composing the transforms from the world down to the tool gives the tool position the
    /// planner's own kinematics compute for the same state.
    #[test]
    fn every_link_has_a_frame_and_the_tool_lands_where_the_planner_says() {
        let urdf = tita_model::BUILTIN_URDF;
        let m = FrameModel::from_urdf_str(urdf).expect("model");
        let mut s = RobotState::default();
        s.header.stamp_ns = 5_000_000_123;
        s.torso_position_m = [1.0, -0.5, 0.37];
        s.torso_rpy_rad = [0.01, -0.02, 0.7];
        s.arm_q_rad = [0.2, 1.1, -1.3, 0.1, 0.3, -0.2];
        s.leg_q_rad = [0.0, 0.8, -1.6, 3.0, 0.0, 0.8, -1.6, -2.0];
        let tf = m.transforms(&s);
        let children: Vec<&str> = tf
            .transforms
            .iter()
            .map(|t| t.child_frame_id.as_str())
            .collect();
        let mut links: Vec<&str> = m.links().collect();
        links.sort_unstable();
        let mut sorted = children.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, links, "one transform per link");
        assert!(tf
            .transforms
            .iter()
            .all(|t| t.timestamp == Some(Timestamp::new(5, 123))));

        let by_child: HashMap<&str, &FrameTransform> = tf
            .transforms
            .iter()
            .map(|t| (t.child_frame_id.as_str(), t))
            .collect();
        let mut frame = tita_model::TCP_LINK;
        let mut pose = Isometry3::identity();
        while frame != WORLD_FRAME {
            let t = by_child[frame];
            pose = iso(t) * pose;
            frame = t.parent_frame_id.as_str();
        }
        let model = tita_model::RobotModel::from_urdf_str(urdf).expect("planner model");
        let in_torso = model
            .link_pose_in_torso(&s.arm_q_rad, "tcp_joint")
            .expect("tcp");
        let expected = FrameModel::torso_pose(&s) * in_torso;
        let err: NVector3<f64> = pose.translation.vector - expected.translation.vector;
        assert!(err.norm() < 1e-12, "{err}");
    }

    /// The fingers' frames open apart by the state's gripper opening, along the gripper's y.
    #[test]
    fn the_fingers_frames_are_the_openings_halves() {
        let m = FrameModel::from_urdf_str(tita_model::BUILTIN_URDF).expect("model");
        let s = RobotState {
            gripper_width_m: 0.046,
            ..RobotState::default()
        };
        let tf = m.transforms(&s);
        let finger = |name: &str| {
            let link = tita_model::JointTree::from_urdf_str(tita_model::BUILTIN_URDF)
                .expect("tree")
                .joint(name)
                .expect("finger")
                .child_link
                .clone();
            let t = tf
                .transforms
                .iter()
                .find(|t| t.child_frame_id == link)
                .expect("a finger frame");
            assert_eq!(t.parent_frame_id, "gripper_base");
            iso(t)
        };
        let [left, right] = GRIPPER_JOINTS.map(finger);
        let gap = left.translation.vector - right.translation.vector;
        assert!(
            (gap - NVector3::new(0.0, 0.046, 0.0)).norm() < 1e-12,
            "{gap}"
        );
    }
}
