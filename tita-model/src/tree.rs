//! Every link and joint of the URDF, for what shows or checks the whole robot: a viewer's frame
//! transforms, the joint ranges a run's report checks the measured joints against.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, UnitVector3};

use crate::error::ModelError;
use crate::links::TORSO_LINK;
use crate::robot::{unit_axis, JointRange};
use crate::urdf::{parse, urdf_pose};

/// How a joint of the tree moves its child link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    Fixed,
    /// About its axis, within a range.
    Revolute,
    /// About its axis, without end (the wheels).
    Continuous,
    /// Along its axis, within a travel (the gripper's fingers).
    Prismatic,
}

/// Travel of a prismatic joint, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTravel {
    pub lower_m: f64,
    pub upper_m: f64,
    /// URDF `<limit velocity>`, m/s.
    pub velocity_mps: f64,
    /// URDF `<limit effort>`, N.
    pub effort_n: f64,
}

/// One joint of the whole URDF tree (legs, wheels, arm, gripper, fixed mounts).
#[derive(Debug, Clone, PartialEq)]
pub struct TreeJoint {
    /// The URDF joint's name.
    pub name: String,
    /// Parent link.
    pub parent_link: String,
    /// Child link.
    pub child_link: String,
    /// Joint origin in the parent link's frame.
    pub origin: Isometry3<f64>,
    pub kind: JointKind,
    /// Rotation axis (revolute, continuous) or direction of travel (prismatic) in the joint
    /// frame; `None` for a fixed joint.
    pub axis: Option<UnitVector3<f64>>,
    /// The URDF `<limit>` of a revolute joint; `None` for the others.
    pub range: Option<JointRange>,
    /// The URDF `<limit>` of a prismatic joint; `None` for the others.
    pub travel: Option<JointTravel>,
}

impl TreeJoint {
    /// Pose of the child link's frame in the parent link's frame at joint position `q` (rad
    /// about the axis, or m along it for a prismatic joint; ignored for a fixed joint): the
    /// origin, then the joint's motion, as in [`crate::robot::RobotModel::link_pose_in_torso`].
    pub fn child_pose(&self, q: f64) -> Isometry3<f64> {
        match (self.kind, &self.axis) {
            (JointKind::Prismatic, Some(axis)) => {
                self.origin * Translation3::from(axis.into_inner() * q)
            }
            (JointKind::Revolute | JointKind::Continuous, Some(axis)) => {
                self.origin * UnitQuaternion::from_axis_angle(axis, q)
            }
            _ => self.origin,
        }
    }
}

/// The URDF's links and joints.
#[derive(Debug, Clone, PartialEq)]
pub struct JointTree {
    /// The root link (the torso, [`TORSO_LINK`]).
    pub root_link: String,
    /// Every link of the URDF, in file order.
    pub links: Vec<String>,
    /// Every joint of the URDF, in file order.
    pub joints: Vec<TreeJoint>,
}

impl JointTree {
    /// Reads the tree from URDF text. Joints must be revolute, continuous, prismatic or fixed;
    /// the root must be [`TORSO_LINK`] and every other link must hang from exactly one joint.
    pub fn from_urdf_str(urdf: &str) -> Result<Self, ModelError> {
        let robot = parse(urdf)?;
        let links: Vec<String> = robot.links.iter().map(|l| l.name.clone()).collect();
        if !links.iter().any(|l| l == TORSO_LINK) {
            return Err(ModelError::MissingLink(TORSO_LINK.to_owned()));
        }
        let mut joints = Vec::with_capacity(robot.joints.len());
        for j in &robot.joints {
            let (kind, range, travel) = match j.joint_type {
                urdf_rs::JointType::Fixed => (JointKind::Fixed, None, None),
                urdf_rs::JointType::Revolute => {
                    (JointKind::Revolute, Some(JointRange::of(&j.limit)), None)
                }
                urdf_rs::JointType::Continuous => (JointKind::Continuous, None, None),
                urdf_rs::JointType::Prismatic => {
                    let l = &j.limit;
                    if !(l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper) {
                        return Err(ModelError::BadJoint {
                            joint: j.name.clone(),
                            reason: "a prismatic joint needs a finite, non-empty travel",
                        });
                    }
                    let travel = JointTravel {
                        lower_m: l.lower,
                        upper_m: l.upper,
                        velocity_mps: l.velocity,
                        effort_n: l.effort,
                    };
                    (JointKind::Prismatic, None, Some(travel))
                }
                _ => {
                    return Err(ModelError::BadJoint {
                        joint: j.name.clone(),
                        reason: "joints must be revolute, continuous, prismatic or fixed",
                    })
                }
            };
            let axis = match kind {
                JointKind::Fixed => None,
                _ => Some(unit_axis(j)?),
            };
            for link in [&j.parent.link, &j.child.link] {
                if !links.contains(link) {
                    return Err(ModelError::MissingLink(link.clone()));
                }
            }
            joints.push(TreeJoint {
                name: j.name.clone(),
                parent_link: j.parent.link.clone(),
                child_link: j.child.link.clone(),
                origin: urdf_pose(&j.origin),
                kind,
                axis,
                range,
                travel,
            });
        }
        for link in &links {
            let parents = joints.iter().filter(|j| &j.child_link == link).count();
            let expected = usize::from(link != TORSO_LINK);
            if parents != expected {
                return Err(ModelError::BrokenChain(link.clone()));
            }
        }
        Ok(Self {
            root_link: TORSO_LINK.to_owned(),
            links,
            joints,
        })
    }

    /// The joint named `name`.
    pub fn joint(&self, name: &str) -> Option<&TreeJoint> {
        self.joints.iter().find(|j| j.name == name)
    }

    /// For each of `names` that is a revolute joint: its index in `names` and its range (the
    /// index into a `RobotState` joint array when `names` is `LEG_JOINTS` or `ARM_JOINTS`).
    pub fn ranges_of(&self, names: &[&str]) -> Vec<(usize, JointRange)> {
        names
            .iter()
            .enumerate()
            .filter_map(|(i, n)| self.joint(n).and_then(|j| j.range).map(|r| (i, r)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::links::TCP_LINK;
    use crate::urdf::BUILTIN_URDF;
    use crate::RobotModel;
    use shared_types::joints::{ARM_JOINTS, LEG_JOINTS};

    /// The whole tree composed from the torso to the tool agrees with the arm chain.
    #[test]
    fn joint_tree_agrees_with_the_arm_chain() {
        let m = RobotModel::builtin().expect("built-in URDF");
        let tree = JointTree::from_urdf_str(BUILTIN_URDF).expect("tree");
        assert_eq!(tree.links.len(), tree.joints.len() + 1);
        let q = [0.3, 1.1, -1.4, 0.2, -0.5, 0.7];
        let mut link = TCP_LINK.to_owned();
        let mut pose = Isometry3::identity();
        while link != TORSO_LINK {
            let j = tree
                .joints
                .iter()
                .find(|j| j.child_link == link)
                .expect("parent joint");
            let angle = ARM_JOINTS
                .iter()
                .position(|n| *n == j.name)
                .map_or(0.0, |i| q[i]);
            pose = j.child_pose(angle) * pose;
            link = j.parent_link.clone();
        }
        let chain = m.link_pose_in_torso(&q, "tcp_joint").expect("tcp");
        assert!((pose.translation.vector - chain.translation.vector).norm() < 1e-12);
        assert!(pose.rotation.angle_to(&chain.rotation) < 1e-12);
    }

    /// The fingers slide apart along the gripper's y axis; their opening is the sum of their
    /// travels, up to the PiPER's 70 mm.
    #[test]
    fn the_fingers_are_prismatic_and_open_symmetrically() {
        use shared_types::joints::GRIPPER_JOINTS;
        let tree = JointTree::from_urdf_str(BUILTIN_URDF).expect("tree");
        let [left, right] = GRIPPER_JOINTS.map(|n| tree.joint(n).expect("finger joint"));
        let mut stroke_m = 0.0;
        for f in [left, right] {
            assert_eq!(f.kind, JointKind::Prismatic, "{}", f.name);
            assert!(f.range.is_none());
            let t = f.travel.expect("travel");
            assert_eq!(t.lower_m, 0.0);
            stroke_m += t.upper_m;
        }
        assert!((stroke_m - 0.07).abs() < 1e-12, "{stroke_m}");
        let q_m = 0.02;
        let (l, r) = (left.child_pose(q_m), right.child_pose(q_m));
        let gap = l.translation.vector - r.translation.vector;
        assert!(
            (gap - nalgebra::Vector3::new(0.0, 2.0 * q_m, 0.0)).norm() < 1e-12,
            "{gap}"
        );
        assert_eq!(l.rotation, left.origin.rotation);
        assert!(
            (left.child_pose(0.0).translation.vector - left.origin.translation.vector).norm()
                == 0.0
        );
    }

    #[test]
    fn ranges_cover_the_revolute_joints_only() {
        let tree = JointTree::from_urdf_str(BUILTIN_URDF).expect("tree");
        // The wheels (leg_4) are continuous: no range.
        let legs: Vec<usize> = tree.ranges_of(&LEG_JOINTS).iter().map(|r| r.0).collect();
        assert_eq!(legs, [0, 1, 2, 4, 5, 6]);
        let arm = tree.ranges_of(&ARM_JOINTS);
        assert_eq!(arm.len(), 6);
        assert!((arm[0].1.upper_rad - 2.6179939).abs() < 1e-9);
    }
}
