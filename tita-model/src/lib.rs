//! The TITA-PiPER robot model, read from its URDF: one source of the robot's geometry for the
//! planner, the simulator, the bridge, the emulator, the recorder and the tools.
//!
//! * [`urdf`]: the built-in description (`models/tita_piper.urdf`) or a configured file, URDF
//!   origins as rigid transforms; [`links`]: the torso and tool link names.
//! * [`robot`]: [`RobotModel`], the arm chain from the torso to the tool centre point, the arm's
//!   joint ranges, the wheel radius; the measured tool point of the message contract.
//! * [`tree`]: [`JointTree`], every link and joint (frames of a viewer, joint ranges of a
//!   report).
//! * [`legs`]: [`Legs`], the TITA's leg chains: wheel centres and body height from the joint
//!   angles.
//! * [`kinematics`]: [`WholeBodyKinematics`], the end effector's position, Jacobian and J̇q̇
//!   over the planner's coordinates (paper eq. 1-3).
//! * [`pose`]: [`PoseKinematics`], the tool's full pose, its 6 × 10 Jacobian and J̇q̇ over the
//!   torso and all six arm joints, the torso's measured pitch and roll included.
//! * [`home`]: the start configuration.
//!
//! Pure functions of the URDF text and plain data: no I/O but reading a configured URDF file
//! ([`urdf::urdf_text`]), no clocks.

#![forbid(unsafe_code)]

pub mod error;
pub mod home;
pub mod kinematics;
pub mod legs;
pub mod links;
pub mod pose;
pub mod robot;
pub mod tree;
pub mod urdf;

pub use error::ModelError;
pub use home::home_configuration;
pub use kinematics::WholeBodyKinematics;
pub use legs::Legs;
pub use links::{TCP_LINK, TORSO_LINK};
pub use pose::{PoseKinematics, Tilt};
pub use robot::{JointRange, RobotModel};
pub use tree::{JointKind, JointTravel, JointTree};
pub use urdf::{urdf_text, BUILTIN_URDF};
