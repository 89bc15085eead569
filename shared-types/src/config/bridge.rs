//! `[bridge]`: the real robot's native interfaces, as the hardware bridge and the emulated robot
//! use them.
//!
//! `[bridge.base]` is the TITA base's ROS 2 interface: the DDS domain, the robot's namespace and
//! topic names, the rate at which `LocomotionCmd` is published, the start-up and staleness rules
//! of the bridge, and the rates at which the robot (or the emulated robot) publishes its feedback.
//!
//! `[bridge.arm]` is the PiPER arm on its CAN bus. Its joint angles relate to the model's (the
//! URDF's, which the planner and the simulator use) per joint by
//! `arm_rad = sign * model_rad + offset_rad`, so a mounting or zero difference is configuration,
//! not code.

use serde::Deserialize;

use super::{finite_all, invalid, ordered, positive, ConfigError};
use crate::N_LEG;

/// Highest DDS domain id whose RTPS ports (7400 + 250 · domain + ...) fit in 16 bits.
pub const MAX_DOMAIN_ID: u16 = 232;

/// Longest fsm mode name carried through the fixed-size state (bytes).
pub const MAX_FSM_MODE_LEN: usize = 32;

/// `[bridge]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeConfig {
    /// The bridge's watchdog: no fresh valid command from the planner for this long (robot
    /// clock) holds the robot (zero twist, the arm's last target), s.
    pub watchdog_timeout_s: f64,
    pub base: BaseLinkConfig,
    pub arm: ArmBusConfig,
}

impl BridgeConfig {
    /// Checks the values' ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        super::positive("bridge.watchdog_timeout_s", self.watchdog_timeout_s)?;
        self.base.validate()?;
        self.arm.validate()
    }
}

/// `[bridge.arm]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmBusConfig {
    /// SocketCAN interface the arm is on.
    pub interface: String,
    /// Rate of the joint-target frames (0x155..0x157), Hz.
    pub command_rate_hz: f64,
    /// Speed of the firmware's MOVE J motion, percent of its maximum (1..=100).
    pub speed_percent: u8,
    /// Longest wait for every motor to report enabled after the enable command, s.
    pub enable_timeout_s: f64,
    /// Period at which the enable command is repeated until every motor reports enabled, s.
    pub enable_retry_s: f64,
    /// No joint feedback for this long is a fault, s.
    pub feedback_timeout_s: f64,
    /// Per joint J1..J6: +1 or -1, the sign of the arm's angle relative to the model's.
    pub joint_sign: [i8; 6],
    /// Per joint J1..J6: the arm's angle when the model's is zero, rad.
    pub joint_offset_rad: [f64; 6],
    /// On exit, disable the motors (the arm drops) instead of holding the last position.
    pub disable_on_exit: bool,
    /// The gripper's opening (0x2A8) changing slower than this counts as stopped, m/s.
    pub gripper_stall_speed_mps: f64,
    /// Stopped short of its target this long while pushing at 90 % of the commanded effort or
    /// more, the gripper has stalled (it holds something, or is blocked), s.
    pub gripper_stall_time_s: f64,
    /// The emulated arm: the firmware's joint speed cap at 100 % MOVE J speed, rad/s.
    pub robot_max_joint_speed_radps: f64,
    /// The emulated arm: natural frequency of the firmware's setpoint smoother (critically
    /// damped), Hz.
    pub robot_smoothing_hz: f64,
    /// The emulated arm's feedback rates, Hz: status 0x2A1, joint angles 0x2A5..0x2A7 and
    /// high-speed motor frames 0x251..0x256; low-speed motor frames 0x261..0x266.
    pub robot_feedback_rate_hz: f64,
    pub robot_motor_state_rate_hz: f64,
}

/// Highest joint-target rate accepted, Hz: at 1 kHz the targets alone take ~3000 frames/s,
/// which with the arm's ~3040 feedback frames/s loads the bus past 80 %.
pub const COMMAND_RATE_MAX_HZ: f64 = 1000.0;

impl ArmBusConfig {
    /// Checks the values' ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let a = self;
        // Linux's rule for interface names (dev_valid_name): 1 to 15 bytes, not "." or "..",
        // no '/', ':' or whitespace.
        if a.interface.is_empty()
            || a.interface.len() > 15
            || a.interface == "."
            || a.interface == ".."
            || a.interface
                .chars()
                .any(|c| c == '/' || c == ':' || c.is_whitespace())
        {
            return invalid(
                "bridge.arm.interface",
                format!("{:?}", a.interface),
                "must name a network interface: 1 to 15 characters, not \".\" or \"..\", no \
                 '/', ':' or whitespace",
            );
        }
        positive("bridge.arm.command_rate_hz", a.command_rate_hz)?;
        if a.command_rate_hz > COMMAND_RATE_MAX_HZ {
            return invalid(
                "bridge.arm.command_rate_hz",
                a.command_rate_hz,
                "must be at most 1000 Hz (bus load)",
            );
        }
        if !(1..=100).contains(&a.speed_percent) {
            return invalid(
                "bridge.arm.speed_percent",
                a.speed_percent,
                "must be in 1..=100",
            );
        }
        positive("bridge.arm.enable_timeout_s", a.enable_timeout_s)?;
        positive("bridge.arm.enable_retry_s", a.enable_retry_s)?;
        if a.enable_retry_s > a.enable_timeout_s {
            return invalid(
                "bridge.arm.enable_retry_s",
                a.enable_retry_s,
                "must not exceed bridge.arm.enable_timeout_s",
            );
        }
        positive("bridge.arm.feedback_timeout_s", a.feedback_timeout_s)?;
        positive(
            "bridge.arm.gripper_stall_speed_mps",
            a.gripper_stall_speed_mps,
        )?;
        positive("bridge.arm.gripper_stall_time_s", a.gripper_stall_time_s)?;
        if let Some(s) = a.joint_sign.iter().find(|s| s.abs() != 1) {
            return invalid("bridge.arm.joint_sign", s, "each must be 1 or -1");
        }
        finite_all("bridge.arm.joint_offset_rad", &a.joint_offset_rad)?;
        positive(
            "bridge.arm.robot_max_joint_speed_radps",
            a.robot_max_joint_speed_radps,
        )?;
        for (key, hz) in [
            (
                "bridge.arm.robot_feedback_rate_hz",
                a.robot_feedback_rate_hz,
            ),
            (
                "bridge.arm.robot_motor_state_rate_hz",
                a.robot_motor_state_rate_hz,
            ),
        ] {
            positive(key, hz)?;
            if hz > 1000.0 {
                return invalid(
                    key,
                    hz,
                    "must be at most 1000 Hz (one set per control period)",
                );
            }
        }
        if a.feedback_timeout_s <= 1.0 / a.robot_feedback_rate_hz {
            return invalid(
                "bridge.arm.feedback_timeout_s",
                a.feedback_timeout_s,
                "must be longer than the period of the arm's joint feedback \
                 (1 / bridge.arm.robot_feedback_rate_hz)",
            );
        }
        if let Some(o) = a
            .joint_offset_rad
            .iter()
            .find(|o| o.abs() > std::f64::consts::PI)
        {
            return invalid(
                "bridge.arm.joint_offset_rad",
                o,
                "each must be within [-pi, pi]",
            );
        }
        Ok(())
    }
}

/// `[bridge.base]`: the TITA base over ROS 2.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseLinkConfig {
    /// ROS 2 domain id (`ROS_DOMAIN_ID` on the robot).
    pub domain_id: u16,
    /// The robot's namespace, without slashes at either end (`tita` → `/tita/...`); empty for
    /// topics at the root.
    pub namespace: String,
    /// Discovery and traffic on 127.0.0.1 only: unicast discovery to the local host, no
    /// multicast (tests, the emulated robot on the same machine).
    pub loopback_only: bool,

    /// Topic of the locomotion command, relative to the namespace.
    pub command_topic: String,
    /// Feedback topics, relative to the namespace.
    pub joint_states_topic: String,
    pub imu_topic: String,
    pub odometry_topic: String,
    pub fsm_mode_topic: String,
    /// The robot's names of its 8 leg joints, in the order of `RobotState::leg_q_rad`
    /// (left leg_1..leg_4, right leg_1..leg_4). Joint states are matched by name.
    pub joint_names: Vec<String>,

    /// Rate at which `LocomotionCmd` is published, Hz.
    pub command_rate_hz: f64,
    /// `fsm_mode` sent with every command.
    pub command_fsm_mode: String,
    /// The robot's reported fsm modes in which it may be driven. Motion is sent only after the
    /// robot reported one of them, and a report of any other mode is a fault.
    pub ready_fsm_modes: Vec<String>,
    /// A feedback stream (joint states, IMU, odometry) silent for longer than this is stale: a
    /// fault, zero twist, height held, s.
    pub feedback_stale_s: f64,
    /// A control-loop command older than this is replaced by zero twist at the last height, s.
    pub command_timeout_s: f64,
    /// Longest wait at start-up for every feedback stream and a ready fsm mode, s.
    pub startup_timeout_s: f64,

    /// What the robot accepts: forward speed, yaw rate (magnitudes) and body height (wheel axle
    /// to body centre). Commands outside are rejected and counted.
    pub max_forward_speed_mps: f64,
    pub max_yaw_rate_radps: f64,
    pub body_height_range_m: [f64; 2],

    /// Publish rates of the robot's feedback (the emulated robot publishes at these), Hz.
    pub robot_joint_states_rate_hz: f64,
    pub robot_imu_rate_hz: f64,
    pub robot_odometry_rate_hz: f64,
    pub robot_fsm_mode_rate_hz: f64,
    /// The robot stops (zero twist) when no command arrived for this long, s.
    pub robot_command_silence_s: f64,
    /// Time constant of the base's response to its twist and height command, s: the bridge
    /// sends the plan's value plus this times its rate of change (speed + lead · acceleration,
    /// likewise yaw rate and height), so that a first-order response follows the plan instead
    /// of lagging it. 0 sends the plan's values unchanged.
    pub reference_lead_s: f64,
}

impl BaseLinkConfig {
    /// Checks the values' ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.domain_id > MAX_DOMAIN_ID {
            return invalid(
                "bridge.base.domain_id",
                self.domain_id,
                "must be at most 232 (RTPS port range)",
            );
        }
        if !self.namespace.is_empty() && !ros_name_ok(&self.namespace) {
            return invalid("bridge.base.namespace", &self.namespace, ROS_NAME_RULE);
        }
        for (key, topic) in [
            ("bridge.base.command_topic", &self.command_topic),
            ("bridge.base.joint_states_topic", &self.joint_states_topic),
            ("bridge.base.imu_topic", &self.imu_topic),
            ("bridge.base.odometry_topic", &self.odometry_topic),
            ("bridge.base.fsm_mode_topic", &self.fsm_mode_topic),
        ] {
            if !ros_name_ok(topic) {
                return invalid(key, topic, ROS_NAME_RULE);
            }
        }
        if self.joint_names.len() != N_LEG {
            return invalid(
                "bridge.base.joint_names",
                format!("{:?}", self.joint_names),
                "must name exactly 8 leg joints",
            );
        }
        for (i, name) in self.joint_names.iter().enumerate() {
            if name.is_empty() || self.joint_names[..i].contains(name) {
                return invalid(
                    "bridge.base.joint_names",
                    name,
                    "joint names must be non-empty and distinct",
                );
            }
        }
        rate("bridge.base.command_rate_hz", self.command_rate_hz)?;
        fsm_mode_ok("bridge.base.command_fsm_mode", &self.command_fsm_mode)?;
        if self.ready_fsm_modes.is_empty() {
            return invalid(
                "bridge.base.ready_fsm_modes",
                "[]",
                "must list at least one mode",
            );
        }
        for mode in &self.ready_fsm_modes {
            fsm_mode_ok("bridge.base.ready_fsm_modes", mode)?;
        }
        duration("bridge.base.feedback_stale_s", self.feedback_stale_s)?;
        duration("bridge.base.command_timeout_s", self.command_timeout_s)?;
        if !(self.reference_lead_s.is_finite() && (0.0..=1.0).contains(&self.reference_lead_s)) {
            return invalid(
                "bridge.base.reference_lead_s",
                self.reference_lead_s,
                "must be in [0, 1] s",
            );
        }
        duration("bridge.base.startup_timeout_s", self.startup_timeout_s)?;
        if self.command_timeout_s < 1.0 / self.command_rate_hz {
            return invalid(
                "bridge.base.command_timeout_s",
                self.command_timeout_s,
                "must be at least one command period (1 / bridge.base.command_rate_hz)",
            );
        }
        positive(
            "bridge.base.max_forward_speed_mps",
            self.max_forward_speed_mps,
        )?;
        positive("bridge.base.max_yaw_rate_radps", self.max_yaw_rate_radps)?;
        ordered("bridge.base.body_height_range_m", self.body_height_range_m)?;
        positive(
            "bridge.base.body_height_range_m",
            self.body_height_range_m[0],
        )?;
        rate(
            "bridge.base.robot_joint_states_rate_hz",
            self.robot_joint_states_rate_hz,
        )?;
        rate("bridge.base.robot_imu_rate_hz", self.robot_imu_rate_hz)?;
        rate(
            "bridge.base.robot_odometry_rate_hz",
            self.robot_odometry_rate_hz,
        )?;
        rate(
            "bridge.base.robot_fsm_mode_rate_hz",
            self.robot_fsm_mode_rate_hz,
        )?;
        duration(
            "bridge.base.robot_command_silence_s",
            self.robot_command_silence_s,
        )?;
        if self.robot_command_silence_s <= 1.0 / self.command_rate_hz {
            return invalid(
                "bridge.base.robot_command_silence_s",
                self.robot_command_silence_s,
                "must be longer than one command period (1 / bridge.base.command_rate_hz), or \
                 the robot stops between commands",
            );
        }
        let slowest_feedback_hz = self
            .robot_joint_states_rate_hz
            .min(self.robot_imu_rate_hz)
            .min(self.robot_odometry_rate_hz);
        if self.feedback_stale_s <= 1.0 / slowest_feedback_hz {
            return invalid(
                "bridge.base.feedback_stale_s",
                self.feedback_stale_s,
                "must be longer than the period of the slowest feedback stream \
                 (bridge.base.robot_joint_states_rate_hz, bridge.base.robot_imu_rate_hz, \
                 bridge.base.robot_odometry_rate_hz)",
            );
        }
        Ok(())
    }
}

const ROS_NAME_RULE: &str = "must be ROS name tokens separated by single '/' (letters, digits, \
     '_', not starting with a digit, no '__', no leading or trailing '/')";

/// A relative ROS 2 name: tokens of `[A-Za-z0-9_]`, each starting with a letter or `_`, no `__`,
/// separated by single slashes.
fn ros_name_ok(name: &str) -> bool {
    !name.is_empty()
        && name.split('/').all(|tok| {
            !tok.is_empty()
                && tok.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                && !tok.starts_with(|c: char| c.is_ascii_digit())
                && !tok.contains("__")
        })
}

fn fsm_mode_ok(key: &'static str, mode: &str) -> Result<(), ConfigError> {
    if mode.is_empty() || mode.len() > MAX_FSM_MODE_LEN || !mode.is_ascii() {
        invalid(key, mode, "an fsm mode must be 1 to 32 ASCII characters")
    } else {
        Ok(())
    }
}

/// Longest timeout accepted, s (the bridge turns them into `Duration`s).
pub const TIMEOUT_MAX_S: f64 = 3600.0;

fn duration(key: &'static str, s: f64) -> Result<(), ConfigError> {
    positive(key, s)?;
    if s > TIMEOUT_MAX_S {
        return invalid(key, s, "must be at most 3600 s");
    }
    Ok(())
}

fn rate(key: &'static str, hz: f64) -> Result<(), ConfigError> {
    positive(key, hz)?;
    if hz > 2000.0 {
        return invalid(key, hz, "must be at most 2000 Hz");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::config::Config;

    #[test]
    fn defaults_describe_the_tita() {
        let b = Config::default().bridge.base;
        assert_eq!(b.command_rate_hz, 100.0);
        assert_eq!(b.command_topic, "command/user/command");
        assert_eq!(b.joint_names.len(), 8);
        assert!(!b.loopback_only);
    }

    #[test]
    fn bad_values_are_named() {
        for (text, key) in [
            ("domain_id = 300", "bridge.base.domain_id"),
            ("namespace = \"/tita\"", "bridge.base.namespace"),
            ("namespace = \"ti ta\"", "bridge.base.namespace"),
            ("imu_topic = \"imu//data\"", "bridge.base.imu_topic"),
            ("command_topic = \"9cmd\"", "bridge.base.command_topic"),
            ("joint_names = [\"a\", \"b\"]", "bridge.base.joint_names"),
            (
                "joint_names = [\"a\", \"b\", \"c\", \"d\", \"e\", \"f\", \"g\", \"a\"]",
                "bridge.base.joint_names",
            ),
            ("command_rate_hz = 0.0", "bridge.base.command_rate_hz"),
            ("command_rate_hz = nan", "bridge.base.command_rate_hz"),
            ("ready_fsm_modes = []", "bridge.base.ready_fsm_modes"),
            ("command_fsm_mode = \"\"", "bridge.base.command_fsm_mode"),
            ("feedback_stale_s = 0.001", "bridge.base.feedback_stale_s"),
            ("command_timeout_s = 0.001", "bridge.base.command_timeout_s"),
            (
                "body_height_range_m = [0.3, 0.1]",
                "bridge.base.body_height_range_m",
            ),
            ("robot_imu_rate_hz = -5.0", "bridge.base.robot_imu_rate_hz"),
            ("startup_timeout_s = 1e300", "bridge.base.startup_timeout_s"),
            (
                "robot_command_silence_s = 0.005",
                "bridge.base.robot_command_silence_s",
            ),
        ] {
            let err = Config::from_toml_str(&format!("[bridge.base]\n{text}\n")).unwrap_err();
            assert!(err.to_string().contains(key), "{text}: {err}");
        }
    }

    #[test]
    fn unknown_key_is_named() {
        let err = Config::from_toml_str("[bridge.base]\nrate_hz = 100.0\n").unwrap_err();
        assert!(err.to_string().contains("rate_hz"), "{err}");
    }

    #[test]
    fn empty_namespace_is_allowed() {
        let cfg = Config::from_toml_str("[bridge.base]\nnamespace = \"\"\n").expect("valid");
        assert!(cfg.bridge.base.namespace.is_empty());
    }
}
