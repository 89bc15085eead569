//! The links the model is built around, by their URDF names.

/// Name of the torso (root) link, whose frame is the torso frame.
pub const TORSO_LINK: &str = "base_link";
/// Name of the tool-centre-point link (gripper centre).
pub const TCP_LINK: &str = "tcp";
