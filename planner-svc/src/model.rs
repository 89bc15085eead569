//! The robot model the planner needs, read from the URDF.
//!
//! The planner plans the torso (x, y, z, yaw) and arm J1..J3; J4..J6 are held at a configured
//! posture. From the URDF it takes the kinematic chain from the torso (`base_link`) to the tool
//! centre point (`tcp`), the arm's joint ranges and the wheel radius. Nothing here is a second
//! copy of the URDF's numbers.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, UnitVector3, Vector3};
use shared_types::config::RobotConfig;
use shared_types::contract::ArmJointLimits;
use shared_types::model::{ARM_JOINTS, TCP_LINK, TORSO_LINK};
use shared_types::N_ARM;

/// Errors building the model from a URDF.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("URDF does not parse: {0}")]
    Parse(String),
    #[error("URDF has no link named {0:?}")]
    MissingLink(String),
    #[error("URDF chain from {TORSO_LINK:?} to {TCP_LINK:?} is broken at link {0:?}")]
    BrokenChain(String),
    #[error(
        "URDF chain from {TORSO_LINK:?} to {TCP_LINK:?} must hold the revolute joints \
         joint1..joint6 in order, found {0:?}"
    )]
    UnexpectedArmJoints(Vec<String>),
    #[error("URDF joint {joint:?}: {reason}")]
    BadJoint { joint: String, reason: &'static str },
    #[error("URDF wheel link {0:?} needs a sphere or cylinder collision shape for its radius")]
    NoWheelRadius(String),
}

/// A configured value that does not fit the model (names the key).
#[derive(Debug, thiserror::Error)]
#[error("config: {key}: {reason}")]
pub struct ConfigMismatch {
    pub key: &'static str,
    pub reason: String,
}

/// One element of the torso-to-tool chain: a fixed transform, then (for an arm joint) a rotation
/// about `axis` by the joint angle.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainLink {
    /// The URDF joint's name.
    pub joint: String,
    /// Joint origin in the parent link's frame.
    pub origin: Isometry3<f64>,
    /// Rotation axis in the joint frame, and the arm joint's index (0 = J1), for revolute
    /// joints; `None` for fixed joints.
    pub revolute: Option<(UnitVector3<f64>, usize)>,
}

/// Position range of a joint, rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointRange {
    pub lower_rad: f64,
    pub upper_rad: f64,
    /// URDF `<limit velocity>`, rad/s.
    pub velocity_radps: f64,
}

impl JointRange {
    /// Whether `q` lies inside the range (inclusive).
    pub fn contains(&self, q: f64) -> bool {
        (self.lower_rad..=self.upper_rad).contains(&q)
    }
}

/// What the planner knows of the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    /// Chain from the torso frame to the tool centre point.
    pub chain: Vec<ChainLink>,
    /// Arm joint ranges J1..J6 (URDF `<limit>`).
    pub arm_ranges: [JointRange; N_ARM],
    /// Wheel radius (from the left wheel's collision shape), m.
    pub wheel_radius_m: f64,
}

/// Rigid transform of a URDF `<origin>`: translation, then fixed-axis roll-pitch-yaw.
pub fn urdf_pose(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = *pose.xyz;
    let [roll, pitch, yaw] = *pose.rpy;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

impl RobotModel {
    /// Builds the model from URDF text.
    pub fn from_urdf_str(urdf: &str) -> Result<Self, ModelError> {
        let robot =
            urdf_rs::read_from_string(urdf).map_err(|e| ModelError::Parse(e.to_string()))?;
        for name in [TORSO_LINK, TCP_LINK] {
            if !robot.links.iter().any(|l| l.name == name) {
                return Err(ModelError::MissingLink(name.to_owned()));
            }
        }

        // Walk from the tool up to the torso through each link's parent joint.
        let mut joints_rev = Vec::new();
        let mut link = TCP_LINK.to_owned();
        while link != TORSO_LINK {
            let joint = robot
                .joints
                .iter()
                .find(|j| j.child.link == link)
                .ok_or_else(|| ModelError::BrokenChain(link.clone()))?;
            if joints_rev.len() > robot.joints.len() {
                return Err(ModelError::BrokenChain(link));
            }
            joints_rev.push(joint);
            link = joint.parent.link.clone();
        }
        joints_rev.reverse();

        let revolute_names: Vec<String> = joints_rev
            .iter()
            .filter(|j| j.joint_type != urdf_rs::JointType::Fixed)
            .map(|j| j.name.clone())
            .collect();
        if revolute_names != ARM_JOINTS {
            return Err(ModelError::UnexpectedArmJoints(revolute_names));
        }

        let mut chain = Vec::with_capacity(joints_rev.len());
        let mut arm_ranges = [JointRange {
            lower_rad: 0.0,
            upper_rad: 0.0,
            velocity_radps: 0.0,
        }; N_ARM];
        let mut arm_index = 0;
        for j in joints_rev {
            let revolute = match j.joint_type {
                urdf_rs::JointType::Fixed => None,
                urdf_rs::JointType::Revolute => {
                    let axis = Vector3::from(*j.axis.xyz);
                    let axis = UnitVector3::try_new(axis, 1e-9).ok_or(ModelError::BadJoint {
                        joint: j.name.clone(),
                        reason: "axis has zero length",
                    })?;
                    if j.limit.lower.partial_cmp(&j.limit.upper) != Some(std::cmp::Ordering::Less) {
                        return Err(ModelError::BadJoint {
                            joint: j.name.clone(),
                            reason: "limit lower must be below upper",
                        });
                    }
                    arm_ranges[arm_index] = JointRange {
                        lower_rad: j.limit.lower,
                        upper_rad: j.limit.upper,
                        velocity_radps: j.limit.velocity,
                    };
                    arm_index += 1;
                    Some((axis, arm_index - 1))
                }
                _ => {
                    return Err(ModelError::BadJoint {
                        joint: j.name.clone(),
                        reason: "arm chain joints must be revolute or fixed",
                    })
                }
            };
            chain.push(ChainLink {
                joint: j.name.clone(),
                origin: urdf_pose(&j.origin),
                revolute,
            });
        }

        let wheel_link = "left_wheel";
        let wheel = robot
            .links
            .iter()
            .find(|l| l.name == wheel_link)
            .ok_or_else(|| ModelError::MissingLink(wheel_link.to_owned()))?;
        let wheel_radius_m = wheel
            .collision
            .iter()
            .find_map(|c| match c.geometry {
                urdf_rs::Geometry::Sphere { radius } => Some(radius),
                urdf_rs::Geometry::Cylinder { radius, .. } => Some(radius),
                _ => None,
            })
            .filter(|r| *r > 0.0)
            .ok_or_else(|| ModelError::NoWheelRadius(wheel_link.to_owned()))?;

        Ok(Self {
            chain,
            arm_ranges,
            wheel_radius_m,
        })
    }

    /// The built-in model (`models/tita_piper.urdf`).
    pub fn builtin() -> Result<Self, ModelError> {
        Self::from_urdf_str(shared_types::model::BUILTIN_URDF)
    }

    /// Checks the configured arm postures (`robot.arm_home_rad` for J1..J3,
    /// `robot.arm_hold_j456_rad` for J4..J6) against the URDF's joint ranges.
    pub fn check_postures(&self, robot: &RobotConfig) -> Result<(), ConfigMismatch> {
        let postures = robot.arm_home_rad.iter().chain(&robot.arm_hold_j456_rad);
        for (i, (&q, range)) in postures.zip(&self.arm_ranges).enumerate() {
            if !range.contains(q) {
                return Err(ConfigMismatch {
                    key: if i < 3 {
                        "robot.arm_home_rad"
                    } else {
                        "robot.arm_hold_j456_rad"
                    },
                    reason: format!(
                        "{q} outside the range [{}, {}] of {} (URDF)",
                        range.lower_rad, range.upper_rad, ARM_JOINTS[i]
                    ),
                });
            }
        }
        Ok(())
    }

    /// The arm joints' limits as the command contract takes them.
    pub fn arm_limits(&self) -> [ArmJointLimits; N_ARM] {
        self.arm_ranges.map(|r| ArmJointLimits {
            lower_rad: r.lower_rad,
            upper_rad: r.upper_rad,
            velocity_radps: r.velocity_radps,
        })
    }

    /// The measured tool centre point in the world: the torso pose as reported (position and
    /// roll, pitch, yaw, Z-Y-X intrinsic) and all six measured arm angles through the chain.
    /// This is the measured EE of the message contract ([`shared_types::contract`]).
    pub fn tcp_in_world(
        &self,
        torso_position_m: &[f64; 3],
        torso_rpy_rad: &[f64; 3],
        arm_q: &[f64; N_ARM],
    ) -> Vector3<f64> {
        let [roll, pitch, yaw] = *torso_rpy_rad;
        let mut pose = Isometry3::from_parts(
            Translation3::from(Vector3::from(*torso_position_m)),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        );
        for link in &self.chain {
            pose *= link.origin;
            if let Some((axis, i)) = link.revolute {
                pose *= UnitQuaternion::from_axis_angle(&axis, arm_q[i]);
            }
        }
        pose.translation.vector
    }

    /// Pose of the chain link after `joint_name` (its child link frame) relative to the torso
    /// frame, for the arm angles `arm_q` (J1..J6). `None` if there is no such joint.
    pub fn link_pose_in_torso(
        &self,
        arm_q: &[f64; N_ARM],
        joint_name: &str,
    ) -> Option<Isometry3<f64>> {
        let mut pose = Isometry3::identity();
        for link in &self.chain {
            pose *= link.origin;
            if let Some((axis, i)) = link.revolute {
                pose *= UnitQuaternion::from_axis_angle(&axis, arm_q[i]);
            }
            if link.joint == joint_name {
                return Some(pose);
            }
        }
        None
    }
}

/// One joint of the whole URDF tree (legs, wheels, arm, fixed mounts).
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
    /// Rotation axis in the joint frame for revolute and continuous joints; `None` for fixed.
    pub axis: Option<UnitVector3<f64>>,
}

impl TreeJoint {
    /// Pose of the child link's frame in the parent link's frame at joint angle `q_rad` (ignored
    /// for a fixed joint): the origin, then the rotation about the axis, as in
    /// [`RobotModel::link_pose_in_torso`].
    pub fn child_pose(&self, q_rad: f64) -> Isometry3<f64> {
        match &self.axis {
            Some(axis) => self.origin * UnitQuaternion::from_axis_angle(axis, q_rad),
            None => self.origin,
        }
    }
}

/// Every link and joint of the URDF, for tools that show the whole robot (frame transforms of a
/// viewer). The planner itself needs only [`RobotModel`]'s arm chain.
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
    /// Reads the tree from URDF text. Joints must be revolute, continuous or fixed; the root must
    /// be [`TORSO_LINK`] and every other link must hang from exactly one joint.
    pub fn from_urdf_str(urdf: &str) -> Result<Self, ModelError> {
        let robot =
            urdf_rs::read_from_string(urdf).map_err(|e| ModelError::Parse(e.to_string()))?;
        let links: Vec<String> = robot.links.iter().map(|l| l.name.clone()).collect();
        if !links.iter().any(|l| l == TORSO_LINK) {
            return Err(ModelError::MissingLink(TORSO_LINK.to_owned()));
        }
        let mut joints = Vec::with_capacity(robot.joints.len());
        for j in &robot.joints {
            let axis = match j.joint_type {
                urdf_rs::JointType::Fixed => None,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let axis = Vector3::from(*j.axis.xyz);
                    Some(
                        UnitVector3::try_new(axis, 1e-9).ok_or(ModelError::BadJoint {
                            joint: j.name.clone(),
                            reason: "axis has zero length",
                        })?,
                    )
                }
                _ => {
                    return Err(ModelError::BadJoint {
                        joint: j.name.clone(),
                        reason: "joints must be revolute, continuous or fixed",
                    })
                }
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
                axis,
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_model_has_the_arm_chain() {
        let m = RobotModel::builtin().expect("built-in URDF");
        let revolute = m.chain.iter().filter(|l| l.revolute.is_some()).count();
        assert_eq!(revolute, 6);
        assert_eq!(m.chain.first().map(|l| l.joint.as_str()), Some("arm_mount"));
        assert_eq!(m.chain.last().map(|l| l.joint.as_str()), Some("tcp_joint"));
        assert!((m.wheel_radius_m - 0.0925).abs() < 1e-12);
        // Vendor limits (tighter than the paper's) are the ones in the URDF.
        assert!((m.arm_ranges[0].upper_rad - 2.6179939).abs() < 1e-9);
        assert!((m.arm_ranges[2].lower_rad + 2.9670597).abs() < 1e-9);
    }

    /// The PiPER flange (link6 origin) at q = 0 is at (56.13, 0, 213.27) mm in the arm base
    /// frame according to the vendor's forward kinematics.
    #[test]
    fn flange_at_zero_matches_vendor() {
        let m = RobotModel::builtin().expect("built-in URDF");
        let q = [0.0; N_ARM];
        let mount = m.link_pose_in_torso(&q, "arm_mount").expect("mount");
        let flange = m.link_pose_in_torso(&q, "joint6").expect("flange");
        let p = (mount.inverse() * flange).translation.vector * 1000.0;
        assert!((p.x - 56.13).abs() < 0.1, "x = {} mm", p.x);
        assert!(p.y.abs() < 0.1, "y = {} mm", p.y);
        assert!((p.z - 213.27).abs() < 0.1, "z = {} mm", p.z);
    }

    /// The whole tree composed from the torso to the tool agrees with the planner's chain.
    #[test]
    fn joint_tree_agrees_with_the_arm_chain() {
        let m = RobotModel::builtin().expect("built-in URDF");
        let tree = JointTree::from_urdf_str(shared_types::model::BUILTIN_URDF).expect("tree");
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

    #[test]
    fn broken_urdfs_are_reported() {
        assert!(matches!(
            RobotModel::from_urdf_str("<robot"),
            Err(ModelError::Parse(_))
        ));
        let no_tcp = shared_types::model::BUILTIN_URDF.replace("\"tcp\"", "\"tool\"");
        assert!(matches!(
            RobotModel::from_urdf_str(&no_tcp),
            Err(ModelError::MissingLink(_))
        ));
        let renamed = shared_types::model::BUILTIN_URDF.replace("\"joint3\"", "\"elbow\"");
        assert!(matches!(
            RobotModel::from_urdf_str(&renamed),
            Err(ModelError::UnexpectedArmJoints(_))
        ));
    }

    #[test]
    fn postures_outside_the_joint_ranges_are_named() {
        let m = RobotModel::builtin().expect("built-in URDF");
        let cfg = shared_types::config::Config::default();
        m.check_postures(&cfg.robot).expect("the defaults fit");
        for (text, key, joint) in [
            (
                "[robot]\narm_home_rad = [0.0, -0.5, -1.2]\n",
                "robot.arm_home_rad",
                "joint2",
            ),
            (
                "[robot]\narm_hold_j456_rad = [0.0, 3.0, 0.0]\n",
                "robot.arm_hold_j456_rad",
                "joint5",
            ),
        ] {
            let cfg = shared_types::config::Config::from_toml_str(text).expect("valid alone");
            let err = m.check_postures(&cfg.robot).unwrap_err();
            assert_eq!(err.key, key);
            assert!(err.to_string().contains(joint), "{err}");
        }
    }
}
