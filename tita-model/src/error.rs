//! What stops a model from being built.

use crate::links::{TCP_LINK, TORSO_LINK};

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
