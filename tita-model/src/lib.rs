//! The TITA-PiPER robot model, read from its URDF: one source of the robot's geometry for the
//! planner, the simulator, the bridge, the emulator, the recorder and the tools.
//!
//! * [`urdf`]: the built-in description (`models/tita_piper.urdf`) or a configured file, the
//!   torso and tool link names, URDF origins as rigid transforms.
//! * [`robot`]: [`RobotModel`], the arm chain from the torso to the tool centre point, the arm's
//!   joint ranges, the wheel radius; the measured tool point of the message contract.
//! * [`tree`]: [`JointTree`], every link and joint (frames of a viewer, joint ranges of a
//!   report).
//! * [`legs`]: [`Legs`], the TITA's leg chains: wheel centres and body height from the joint
//!   angles.
//! * [`kinematics`]: [`WholeBodyKinematics`], the end effector's position, Jacobian and J̇q̇
//!   over the planner's coordinates (paper eq. 1-3).
//! * [`home`]: the start configuration.
//!
//! Pure functions of the URDF text and plain data: no I/O but reading a configured URDF file
//! ([`urdf::urdf_text`]), no clocks.

#![forbid(unsafe_code)]

pub mod home;
pub mod kinematics;
pub mod legs;
pub mod robot;
pub mod tree;
pub mod urdf;

pub use home::home_configuration;
pub use kinematics::WholeBodyKinematics;
pub use legs::Legs;
pub use robot::{JointRange, RobotModel};
pub use tree::JointTree;
pub use urdf::{urdf_text, BUILTIN_URDF, TCP_LINK, TORSO_LINK};

/// What stops a model from being built from URDF text.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("URDF does not parse: {0}")]
    Parse(String),
    #[error("URDF has no link named {0:?}")]
    MissingLink(String),
    #[error("URDF has no joint {0:?}")]
    MissingJoint(String),
    #[error("URDF chain from {TORSO_LINK:?} to {TCP_LINK:?} is broken at link {0:?}")]
    BrokenChain(String),
    #[error(
        "URDF chain from {TORSO_LINK:?} to {TCP_LINK:?} must hold the revolute joints \
         joint1..joint6 in order, found {0:?}"
    )]
    UnexpectedArmJoints(Vec<String>),
    #[error("URDF leg joint {joint:?} is a child of link {parent:?}, expected {expected:?}")]
    LegChain {
        joint: String,
        parent: String,
        expected: String,
    },
    #[error("URDF joint {joint:?}: {reason}")]
    BadJoint { joint: String, reason: &'static str },
    #[error("URDF wheel link {0:?} needs a sphere or cylinder collision shape for its radius")]
    NoWheelRadius(String),
}
