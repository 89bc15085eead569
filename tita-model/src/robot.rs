//! The arm chain from the torso to the tool, the arm's joint ranges and the wheel radius: what
//! the planner, the bridge and the tools read from the URDF. Nothing here is a second copy of
//! the URDF's numbers.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, UnitVector3, Vector3};
use shared_types::config::RobotConfig;
use shared_types::contract::{ArmJointLimits, RobotBounds};
use shared_types::joints::{ARM_JOINTS, GRIPPER_JOINTS};
use shared_types::N_ARM;

use crate::error::ModelError;
use crate::links::{TCP_LINK, TORSO_LINK};
use crate::urdf::{parse, urdf_pose, BUILTIN_URDF};

/// The wheel link whose collision shape gives the wheel radius.
const WHEEL_LINK: &str = "left_wheel";

/// A configured posture that does not fit the model (names the key).
#[derive(Debug, thiserror::Error)]
#[error("config: {key}: {reason}")]
pub struct PostureMismatch {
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

    /// The range of a URDF `<limit>`.
    pub(crate) fn of(limit: &urdf_rs::JointLimit) -> Self {
        Self {
            lower_rad: limit.lower,
            upper_rad: limit.upper,
            velocity_radps: limit.velocity,
        }
    }
}

/// The arm chain, the arm's ranges and the wheel radius.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    /// Chain from the torso frame to the tool centre point.
    pub chain: Vec<ChainLink>,
    /// Arm joint ranges J1..J6 (URDF `<limit>`).
    pub arm_ranges: [JointRange; N_ARM],
    /// Wheel radius (from the left wheel's collision shape), m.
    pub wheel_radius_m: f64,
    /// The gripper's widest opening: its fingers' (`GRIPPER_JOINTS`) travels added, m.
    pub gripper_stroke_m: f64,
}

impl RobotModel {
    /// Builds the model from URDF text.
    pub fn from_urdf_str(urdf: &str) -> Result<Self, ModelError> {
        let robot = parse(urdf)?;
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
                    let axis = unit_axis(j)?;
                    if j.limit.lower.partial_cmp(&j.limit.upper) != Some(std::cmp::Ordering::Less) {
                        return Err(ModelError::BadJoint {
                            joint: j.name.clone(),
                            reason: "limit lower must be below upper",
                        });
                    }
                    arm_ranges[arm_index] = JointRange::of(&j.limit);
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

        let wheel = robot
            .links
            .iter()
            .find(|l| l.name == WHEEL_LINK)
            .ok_or_else(|| ModelError::MissingLink(WHEEL_LINK.to_owned()))?;
        let wheel_radius_m = wheel
            .collision
            .iter()
            .find_map(|c| match c.geometry {
                urdf_rs::Geometry::Sphere { radius } => Some(radius),
                urdf_rs::Geometry::Cylinder { radius, .. } => Some(radius),
                _ => None,
            })
            .filter(|r| *r > 0.0)
            .ok_or_else(|| ModelError::NoWheelRadius(WHEEL_LINK.to_owned()))?;

        let mut gripper_stroke_m = 0.0;
        for name in GRIPPER_JOINTS {
            let j = robot
                .joints
                .iter()
                .find(|j| j.name == name)
                .ok_or_else(|| ModelError::MissingJoint(name.to_owned()))?;
            let l = &j.limit;
            if j.joint_type != urdf_rs::JointType::Prismatic
                || l.lower != 0.0
                || !(l.upper.is_finite() && l.upper > 0.0)
            {
                return Err(ModelError::BadJoint {
                    joint: name.to_owned(),
                    reason: "a gripper finger must be prismatic, closed at 0 and opening to a \
                             finite positive travel",
                });
            }
            gripper_stroke_m += l.upper;
        }

        Ok(Self {
            chain,
            arm_ranges,
            wheel_radius_m,
            gripper_stroke_m,
        })
    }

    /// The built-in model (`models/tita_piper.urdf`).
    pub fn builtin() -> Result<Self, ModelError> {
        Self::from_urdf_str(BUILTIN_URDF)
    }

    /// Checks the configured arm postures (`robot.arm_home_rad` for J1..J3,
    /// `robot.arm_hold_j456_rad` for J4..J6) against the URDF's joint ranges.
    pub fn check_postures(&self, robot: &RobotConfig) -> Result<(), PostureMismatch> {
        let postures = robot.arm_home_rad.iter().chain(&robot.arm_hold_j456_rad);
        for (i, (&q, range)) in postures.zip(&self.arm_ranges).enumerate() {
            if !range.contains(q) {
                return Err(PostureMismatch {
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

    /// The arm joints', the wheels' and the gripper's bounds as the command contract takes
    /// them.
    pub fn bounds(&self) -> RobotBounds {
        RobotBounds {
            arm: self.arm_ranges.map(|r| ArmJointLimits {
                lower_rad: r.lower_rad,
                upper_rad: r.upper_rad,
                velocity_radps: r.velocity_radps,
            }),
            wheel_radius_m: self.wheel_radius_m,
            gripper_stroke_m: self.gripper_stroke_m,
        }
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
        self.tcp_pose_in_world(torso_position_m, torso_rpy_rad, arm_q)
            .translation
            .vector
    }

    /// The measured tool frame in the world (position and orientation), as
    /// [`RobotModel::tcp_in_world`] takes it.
    pub fn tcp_pose_in_world(
        &self,
        torso_position_m: &[f64; 3],
        torso_rpy_rad: &[f64; 3],
        arm_q: &[f64; N_ARM],
    ) -> Isometry3<f64> {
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
        pose
    }

    /// The flange (the child frame of `joint6`, where a tool mounts) in the arm's base frame
    /// (the child frame of `arm_mount`) for the arm angles `arm_q`: what the PiPER's firmware
    /// reports as its end pose (0x2A2..0x2A4). `None` if the chain lacks either joint.
    pub fn flange_in_arm_base(&self, arm_q: &[f64; N_ARM]) -> Option<Isometry3<f64>> {
        let mount = self.link_pose_in_torso(arm_q, "arm_mount")?;
        let flange = self.link_pose_in_torso(arm_q, "joint6")?;
        Some(mount.inverse() * flange)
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

/// The unit rotation axis of a URDF joint.
pub(crate) fn unit_axis(j: &urdf_rs::Joint) -> Result<UnitVector3<f64>, ModelError> {
    UnitVector3::try_new(Vector3::from(*j.axis.xyz), 1e-9).ok_or(ModelError::BadJoint {
        joint: j.name.clone(),
        reason: "axis has zero length",
    })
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
        assert!(
            (m.gripper_stroke_m - 0.07).abs() < 1e-12,
            "the PiPER's 70 mm"
        );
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
        let p = m.flange_in_arm_base(&q).expect("flange").translation.vector * 1000.0;
        assert!((p.x - 56.13).abs() < 0.1, "x = {} mm", p.x);
        assert!(p.y.abs() < 0.1, "y = {} mm", p.y);
        assert!((p.z - 213.27).abs() < 0.1, "z = {} mm", p.z);
    }

    #[test]
    fn broken_urdfs_are_reported() {
        assert!(matches!(
            RobotModel::from_urdf_str("<robot"),
            Err(ModelError::Parse(_))
        ));
        let no_tcp = BUILTIN_URDF.replace("\"tcp\"", "\"tool\"");
        assert!(matches!(
            RobotModel::from_urdf_str(&no_tcp),
            Err(ModelError::MissingLink(_))
        ));
        let renamed = BUILTIN_URDF.replace("\"joint3\"", "\"elbow\"");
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
