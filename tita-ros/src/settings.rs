//! What the base's DDS link needs to know, typed: where its topics are, how the bridge's client
//! publishes and supervises, how the emulated robot publishes.
//!
//! The stack's configuration (`[bridge.base]` of `config/default.toml`) fills these with
//! [`ClientSettings::from_config`] and [`RobotSettings::from_config`] (feature `config`, which
//! the binaries turn on); without it the crate knows nothing of the stack.

use std::time::Duration;

use crate::fsm_mode::FsmMode;
use crate::supervision::{BaseLimits, LinkLimits};

/// Joints of the TITA's `joint_states` the link matches by name: 4 per leg.
pub const JOINTS: usize = 8;

/// The topics of the base's interface, relative to the robot's namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// `LocomotionCmd`, to the robot (`command/user/command`).
    pub command: String,
    /// `sensor_msgs/JointState`.
    pub joint_states: String,
    /// `sensor_msgs/Imu`.
    pub imu: String,
    /// `nav_msgs/Odometry`.
    pub odometry: String,
    /// `std_msgs/String`, the locomotion state machine's mode.
    pub fsm_mode: String,
}

/// Where the link is: the DDS domain, the robot's namespace, its topics and joint names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkSettings {
    /// ROS 2 domain id (`ROS_DOMAIN_ID` on the robot).
    pub domain_id: u16,
    /// The robot's namespace without slashes (`tita` → `/tita/...`); empty for the root.
    pub namespace: String,
    /// Discovery and traffic on 127.0.0.1 only (tests, an emulated robot on this host).
    pub loopback_only: bool,
    pub topics: Topics,
    /// The robot's names of its leg joints (left leg_1..leg_4, right leg_1..leg_4): the order
    /// of every joint array of this crate.
    pub joint_names: [String; JOINTS],
}

/// The bridge's client of the base.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientSettings {
    pub link: LinkSettings,
    /// Period of `LocomotionCmd`.
    pub command_period: Duration,
    /// `fsm_mode` sent with every command.
    pub command_fsm_mode: FsmMode,
    /// Start-up, staleness and command-timeout rules.
    pub supervision: LinkLimits,
    /// What the base accepts.
    pub limits: BaseLimits,
}

/// The emulated robot's side of the link.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSettings {
    pub link: LinkSettings,
    /// Publication period of each feedback stream, indexed like `Stream` (joint states, IMU,
    /// odometry, fsm mode).
    pub feedback_periods: [Duration; 4],
    /// No command for this long stops the base (zero twist), as the robot does.
    pub command_silence: Duration,
    /// Fraction of the feedback samples lost before they reach DDS (a rehearsal of a lossy
    /// link), drawn from a generator seeded with `loss_seed`; 0 loses none.
    pub sample_loss: f64,
    pub loss_seed: u64,
}

#[cfg(feature = "config")]
mod from_config {
    use super::*;
    use crate::error::LinkError;
    use shared_types::config::BaseLinkConfig;

    // The state's leg arrays and the link's joint arrays are the same 8 joints.
    const _: () = assert!(JOINTS == shared_types::N_LEG);
    const _: () = assert!(crate::fsm_mode::MAX_LEN == shared_types::config::MAX_FSM_MODE_LEN);

    fn config(e: crate::fsm_mode::FsmModeError) -> LinkError {
        LinkError::Config(e.to_string())
    }

    fn seconds(s: f64) -> Duration {
        Duration::from_secs_f64(s)
    }

    impl LinkSettings {
        /// From a validated `[bridge.base]`.
        pub fn from_config(b: &BaseLinkConfig) -> Result<Self, LinkError> {
            let joint_names: [String; JOINTS] = b.joint_names.clone().try_into().map_err(|_| {
                LinkError::Config("bridge.base.joint_names must name 8 joints".into())
            })?;
            Ok(Self {
                domain_id: b.domain_id,
                namespace: b.namespace.clone(),
                loopback_only: b.loopback_only,
                topics: Topics {
                    command: b.command_topic.clone(),
                    joint_states: b.joint_states_topic.clone(),
                    imu: b.imu_topic.clone(),
                    odometry: b.odometry_topic.clone(),
                    fsm_mode: b.fsm_mode_topic.clone(),
                },
                joint_names,
            })
        }
    }

    impl ClientSettings {
        /// From a validated `[bridge.base]`.
        pub fn from_config(b: &BaseLinkConfig) -> Result<Self, LinkError> {
            Ok(Self {
                link: LinkSettings::from_config(b)?,
                command_period: seconds(1.0 / b.command_rate_hz),
                command_fsm_mode: FsmMode::new(&b.command_fsm_mode).map_err(config)?,
                supervision: LinkLimits {
                    feedback_stale: seconds(b.feedback_stale_s),
                    command_timeout: seconds(b.command_timeout_s),
                    startup_timeout: seconds(b.startup_timeout_s),
                    ready_modes: crate::fsm_mode::FsmModeSet::new(&b.ready_fsm_modes)
                        .map_err(config)?,
                },
                limits: BaseLimits {
                    max_forward_speed_mps: b.max_forward_speed_mps,
                    max_yaw_rate_radps: b.max_yaw_rate_radps,
                    body_height_range_m: b.body_height_range_m,
                },
            })
        }
    }

    impl RobotSettings {
        /// From a validated `[bridge.base]` (its `robot_*` keys).
        pub fn from_config(b: &BaseLinkConfig) -> Result<Self, LinkError> {
            Ok(Self {
                link: LinkSettings::from_config(b)?,
                feedback_periods: [
                    b.robot_joint_states_rate_hz,
                    b.robot_imu_rate_hz,
                    b.robot_odometry_rate_hz,
                    b.robot_fsm_mode_rate_hz,
                ]
                .map(|hz| seconds(1.0 / hz)),
                command_silence: seconds(b.robot_command_silence_s),
                sample_loss: 0.0,
                loss_seed: 0,
            })
        }
    }
}
