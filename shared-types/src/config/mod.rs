//! The stack's configuration.
//!
//! The defaults are `config/default.toml`, compiled in: that file is the one place where each
//! default is written and documented. A user file passed with `--config` is overlaid key by key
//! on the defaults, so it only holds what it changes; unknown keys and wrong types are errors
//! that name the key. [`Config::validate`] then checks the values.

mod bridge;
mod emulator;
mod sim;
mod verdict;

use std::path::Path;

use serde::Deserialize;

pub use bridge::{ArmBusConfig, BaseLinkConfig, BridgeConfig, MAX_DOMAIN_ID, MAX_FSM_MODE_LEN};
pub use emulator::EmulatorConfig;
pub use sim::{ObjectShape, SceneObject, SimConfig, OBJECT_MASS_MAX_KG, OBJECT_SIZE_MAX_M};
pub use verdict::VerdictConfig;

/// The defaults, `config/default.toml`.
pub const DEFAULT_TOML: &str = include_str!("../../../config/default.toml");

/// Errors loading or validating a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("config {origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("config: {key} = {value}: {reason}")]
    Invalid {
        key: &'static str,
        value: String,
        reason: String,
    },
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub model: ModelConfig,
    pub timing: TimingConfig,
    pub robot: RobotConfig,
    pub planner: PlannerConfig,
    pub contract: ContractConfig,
    pub sim: SimConfig,
    pub bridge: BridgeConfig,
    pub emulator: EmulatorConfig,
    pub task: TaskConfig,
    pub gateway: GatewayConfig,
    pub verdict: VerdictConfig,
}

/// `[gateway]`: the ROS 2 gateway (`ros-gateway`, `tita run --ros`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayConfig {
    /// ROS 2 domain id (`ROS_DOMAIN_ID` of the ROS side).
    pub domain_id: u16,
    /// Namespace of the topics without slashes; empty for the root.
    pub namespace: String,
    /// Discovery and traffic on 127.0.0.1 only.
    pub loopback_only: bool,
    /// Publication rates of `joint_states`, `/tf`, `ee/pose`, and of `ee/task_status`
    /// besides its changes, Hz.
    pub joint_states_hz: f64,
    pub tf_hz: f64,
    pub ee_pose_hz: f64,
    pub task_status_hz: f64,
    /// A stream of target poses quiet this long has ended: its newest pose goes as the last
    /// target, on which the EE settles, s (below `task.stream_timeout_s`, so a stream that
    /// pauses is ended rather than held).
    pub goal_quiet_s: f64,
}

/// `[task]`: what a task may ask.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// Farthest a reach's target may be from the end effector when the task arrives, m.
    pub max_target_distance_m: f64,
    /// A task whose `tolerance_m` is 0 has settled within this of its goal, m.
    pub tolerance_m: f64,
    /// ... and with the EE slower than this (low-passed over `settle_filter_s`), m/s.
    pub settle_speed_mps: f64,
    /// Time constant of the EE speed filter of the settling check, s.
    pub settle_filter_s: f64,
    /// A task with the tool's orientation has settled only with the measured orientation's
    /// error within this (about the axes its mask controls), rad.
    pub orientation_tolerance_rad: f64,
    /// A grip (`TaskKind::Grip`) whose `tolerance_m` is 0 has settled with the measured
    /// opening within this of its target, m.
    pub gripper_tolerance_m: f64,
    /// Largest jerk of an EE trajectory that starts from a moving reference (a new task while
    /// one runs): its duration is lengthened until it holds, m/s³.
    pub max_ee_jerk_mps3: f64,
    /// A streamed target (`TaskKind::Track`) unchanged this long holds the EE at its
    /// reference, s.
    pub stream_timeout_s: f64,
    /// Bandwidth of the streamed target's reference (a critically damped pull), Hz.
    pub stream_bandwidth_hz: f64,
    /// Largest EE speed and acceleration of a streamed target's reference, m/s, m/s² (its
    /// jerk is bounded by `max_ee_jerk_mps3`).
    pub stream_max_speed_mps: f64,
    pub stream_max_accel_mps2: f64,
}

/// `[contract]`: the validation tolerance and continuity margins of commands (see
/// [`crate::contract`]).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContractConfig {
    pub tolerance_rel: f64,
    pub continuity_margin_rad: f64,
    pub continuity_margin_m: f64,
    pub continuity_margin_mps: f64,
    pub continuity_margin_radps: f64,
}

/// `[model]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// URDF file; empty means the built-in `models/tita_piper.urdf`.
    pub urdf_path: String,
}

impl ModelConfig {
    /// The URDF path, `None` for the built-in model.
    pub fn urdf_path(&self) -> Option<&Path> {
        (!self.urdf_path.is_empty()).then(|| Path::new(&self.urdf_path))
    }
}

/// `[timing]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingConfig {
    /// Control period, s.
    pub dt_s: f64,
}

/// `[robot]`: limits and postures that a URDF does not hold.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    pub nominal_height_m: f64,
    pub height_range_m: [f64; 2],
    pub arm_home_rad: [f64; 3],
    pub arm_hold_j456_rad: [f64; 3],
    pub max_forward_speed_mps: f64,
    pub max_height_rate_mps: f64,
    pub max_yaw_rate_radps: f64,
    /// J1..J6 (the paper's problem plans J1..J3 and holds J4..J6), rad/s.
    pub max_arm_speed_radps: [f64; crate::N_ARM],
    pub max_forward_accel_mps2: f64,
    pub max_height_accel_mps2: f64,
    pub max_yaw_accel_radps2: f64,
    /// J1..J6, rad/s².
    pub max_arm_accel_radps2: [f64; crate::N_ARM],
    pub braking_fraction: f64,
}

/// Which problem the planner service solves, `planner.problem`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlannerProblem {
    /// The paper's: torso x, y, z, yaw and J1..J3, the tool's position; J4..J6 held.
    Paper,
    /// Beyond the paper: J1..J6 too, and the tool's orientation when a task asks for one.
    WholeArm,
}

impl PlannerProblem {
    /// Its name in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::WholeArm => "whole-arm",
        }
    }
}

/// EE-task formulation, `planner.mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EeTaskMode {
    Auto,
    Hard,
    Soft,
}

/// Rolling-constraint form, `planner.rolling`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RollingForm {
    /// No lateral slip on the predicted velocity (default).
    Velocity,
    /// The paper's eq. (12) on predicted positions, cross-multiplied.
    Paper,
}

/// `[planner]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    pub problem: PlannerProblem,
    pub mode: EeTaskMode,
    pub rolling: RollingForm,
    pub ee_kp: f64,
    pub ee_kd: f64,
    pub ee_error_max_m: f64,
    pub ee_feedback_accel_max_mps2: f64,
    pub epsilon: [f64; 3],
    pub height_approach_s: f64,
    /// Per coordinate x, y, z, yaw, J1..J6 (the paper's problem uses the first seven); likewise
    /// the posture gains and the redundancy weight.
    pub posture_weight: [f64; NQ_WHOLE_ARM],
    pub posture_kp: [f64; NQ_WHOLE_ARM],
    pub posture_kd: [f64; NQ_WHOLE_ARM],
    pub redundancy_weight: [f64; NQ_WHOLE_ARM],
    pub soft_ee_weight: f64,
    pub relaxed_ee_weight: f64,
    pub orientation: OrientationConfig,
    pub reference: ReferenceConfig,
    pub trajectory: TrajectoryConfig,
    pub solver: SolverConfig,
}

/// Generalized coordinates of the whole arm's problem: torso x, y, z, yaw and J1..J6.
pub const NQ_WHOLE_ARM: usize = 4 + crate::N_ARM;

/// How the orientation task enters the QP, `planner.orientation.mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OrientationMode {
    /// Equalities of the hard problem, relaxed with the position (their weight
    /// `relaxed_weight` relative to the position's).
    Hard,
    /// A cost of weight `weight` in every problem.
    Weighted,
}

/// `[planner.orientation]`: the tool's orientation task of the whole arm's problem.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrientationConfig {
    pub mode: OrientationMode,
    /// PD reference: stiffness 1/s², damping 1/s.
    pub kp: f64,
    pub kd: f64,
    /// Orientation error fed to the PD, at most, rad.
    pub error_max_rad: f64,
    /// Norm of the feedback angular acceleration, at most, rad/s².
    pub feedback_max_radps2: f64,
    /// Weight of the orientation rows when they are a cost: in `weighted` mode, and in a
    /// `hard` cycle whose orientation gave way (the position still an equality).
    pub weight: f64,
    /// Weight of the orientation rows relative to the position's in a relaxed cycle.
    pub relaxed_weight: f64,
    /// Mean angular speed of a turn when the task gives no duration, rad/s.
    pub mean_speed_radps: f64,
    /// Time constant of the arm joints' approach to their limits, s (0: none).
    pub joint_approach_s: f64,
}

impl OrientationConfig {
    fn validate(&self, dt_s: f64) -> Result<(), ConfigError> {
        positive("planner.orientation.kp", self.kp)?;
        positive("planner.orientation.kd", self.kd)?;
        sampled_loop(
            "planner.orientation.kp",
            self.kp,
            self.kd,
            dt_s,
            "with planner.orientation.kd, too fast for timing.dt_s: kp dt^2 + 2 kd dt must be \
             at most 2, half the sampled loop's stability limit",
        )?;
        positive("planner.orientation.error_max_rad", self.error_max_rad)?;
        positive(
            "planner.orientation.feedback_max_radps2",
            self.feedback_max_radps2,
        )?;
        positive("planner.orientation.weight", self.weight)?;
        positive("planner.orientation.relaxed_weight", self.relaxed_weight)?;
        positive(
            "planner.orientation.mean_speed_radps",
            self.mean_speed_radps,
        )?;
        if !(0.0..=10.0).contains(&self.joint_approach_s) {
            return invalid(
                "planner.orientation.joint_approach_s",
                self.joint_approach_s,
                "must be in [0, 10] s (0: no approach bound)",
            );
        }
        Ok(())
    }
}

/// What a planner cycle starts from, `planner.reference.source`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlanSource {
    /// The planner's own integrated references, re-seeded from the measurement on divergence.
    Reference,
    /// The measured state, every cycle.
    Measured,
}

/// `[planner.reference]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceConfig {
    pub source: PlanSource,
    /// Per coordinate x, y, z, yaw, J1..J6 (the paper's problem uses the first seven).
    pub max_divergence: [f64; NQ_WHOLE_ARM],
    pub ee_correction_gain: f64,
    pub ee_correction_max_m: f64,
    /// The orientation's counterpart of `ee_correction_max_m` (the whole arm's problem; same
    /// gain), rad.
    pub orientation_correction_max_rad: f64,
    pub arm_correction: bool,
    pub arm_correction_max_rad: f64,
    pub arm_correction_damping_m: f64,
    pub base_position_gain: f64,
    pub base_yaw_gain: f64,
    pub base_speed_correction_max_mps: f64,
    pub base_yaw_rate_correction_max_radps: f64,
    /// A lateral error of the base reference against the measured base beyond this is bled
    /// off (see `lateral_bleed_mps`), m.
    pub lateral_deadband_m: f64,
    /// Speed at which the base reference moves sideways toward the measured base beyond the
    /// deadband, m/s.
    pub lateral_bleed_mps: f64,
}

/// Slowest `planner.trajectory.mean_speed_mps` accepted, m/s.
pub const MEAN_SPEED_MIN_MPS: f64 = 1e-3;

/// `[planner.trajectory]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    pub mean_speed_mps: f64,
    pub min_duration_s: f64,
    pub reach_margin_m: f64,
    pub min_ee_height_m: f64,
    pub closest_reachable: bool,
}

impl TrajectoryConfig {
    /// How long a reach over `distance_m` takes when its task gives no duration: at the mean
    /// speed, and no shorter than the minimum, s.
    pub fn reach_duration_s(&self, distance_m: f64) -> f64 {
        (distance_m / self.mean_speed_mps).max(self.min_duration_s)
    }
}

/// The QP solver a planner cycle uses first, `planner.solver.backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolverBackend {
    /// The dense Goldfarb-Idnani dual active-set solver, with Clarabel as the fallback for any
    /// cycle it does not solve cleanly (default).
    ActiveSet,
    /// Clarabel's interior-point method alone.
    Clarabel,
}

/// How the Clarabel solver is equilibrated, `planner.solver.equilibrate`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Equilibration {
    /// No scaling.
    Off,
    /// Ruiz scaling computed once, at construction, from a representative problem (the robot
    /// standing at its home posture); in-place updates reuse it.
    Representative,
}

/// `[planner.solver]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    pub backend: SolverBackend,
    pub active_set_max_iter: u32,
    pub active_set_feas_tol: f64,
    pub max_iter: u32,
    pub tol_gap_abs: f64,
    pub tol_gap_rel: f64,
    pub tol_feas: f64,
    pub equilibrate: Equilibration,
    pub iterative_refinement: bool,
}

impl Default for Config {
    /// The compiled-in defaults.
    fn default() -> Self {
        // The defaults file is part of the build and covered by tests; failing to parse it is a
        // build defect, not a runtime condition.
        Self::from_toml_str("").expect("config/default.toml is valid")
    }
}

impl Config {
    /// Loads the defaults overlaid with `path` (if any) and validates the result.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            None => Self::from_toml_str(""),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|source| ConfigError::Read {
                    path: p.display().to_string(),
                    source,
                })?;
                Self::from_toml_str_with_origin(&text, &p.display().to_string())
            }
        }
    }

    /// The defaults overlaid with the TOML text `user`, validated.
    pub fn from_toml_str(user: &str) -> Result<Self, ConfigError> {
        Self::from_toml_str_with_origin(user, "<string>")
    }

    fn from_toml_str_with_origin(user: &str, origin: &str) -> Result<Self, ConfigError> {
        Self::from_overlays(&[(user, origin)])
    }

    /// The defaults overlaid with each `(text, origin)` in turn (a later overlay wins), validated;
    /// errors name the origin of the text that did not parse. A replay uses it: the recorded
    /// run's overlay, then the user's.
    pub fn from_overlays(overlays: &[(&str, &str)]) -> Result<Self, ConfigError> {
        let parse = |text: &str, origin: &str| -> Result<toml::Table, ConfigError> {
            text.parse::<toml::Table>().map_err(|e| ConfigError::Parse {
                origin: origin.to_owned(),
                message: e.to_string(),
            })
        };
        let mut merged = parse(DEFAULT_TOML, "config/default.toml")?;
        for (text, origin) in overlays {
            merge(&mut merged, parse(text, origin)?);
        }
        let origin = overlays.last().map_or("config/default.toml", |o| o.1);
        let cfg: Config = toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse {
                origin: origin.to_owned(),
                message: e.to_string(),
            })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks every value's range and the consistency between values. Each error names the key
    /// (and, for a relation between keys, the other keys in its reason).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let dt_s = self.timing.dt_s;
        self.timing.validate()?;
        self.robot.validate()?;
        self.planner.validate(dt_s)?;
        self.contract.validate()?;
        self.sim.validate(dt_s)?;
        self.bridge.validate()?;
        self.emulator.validate()?;
        let t = &self.task;
        positive("task.max_target_distance_m", t.max_target_distance_m)?;
        positive("task.tolerance_m", t.tolerance_m)?;
        positive("task.settle_speed_mps", t.settle_speed_mps)?;
        positive(
            "task.orientation_tolerance_rad",
            t.orientation_tolerance_rad,
        )?;
        positive("task.gripper_tolerance_m", t.gripper_tolerance_m)?;
        positive("task.settle_filter_s", t.settle_filter_s)?;
        positive("task.max_ee_jerk_mps3", t.max_ee_jerk_mps3)?;
        positive("task.stream_timeout_s", t.stream_timeout_s)?;
        positive("task.stream_bandwidth_hz", t.stream_bandwidth_hz)?;
        positive("task.stream_max_speed_mps", t.stream_max_speed_mps)?;
        positive("task.stream_max_accel_mps2", t.stream_max_accel_mps2)?;
        let g = &self.gateway;
        for (key, hz) in [
            ("gateway.joint_states_hz", g.joint_states_hz),
            ("gateway.tf_hz", g.tf_hz),
            ("gateway.ee_pose_hz", g.ee_pose_hz),
            ("gateway.task_status_hz", g.task_status_hz),
        ] {
            positive(key, hz)?;
        }
        positive("gateway.goal_quiet_s", g.goal_quiet_s)?;
        if g.goal_quiet_s >= t.stream_timeout_s {
            return invalid(
                "gateway.goal_quiet_s",
                g.goal_quiet_s,
                "must be below task.stream_timeout_s (a paused pose stream is ended, not held)",
            );
        }
        if g.namespace.contains(char::is_whitespace) {
            return invalid(
                "gateway.namespace",
                &g.namespace,
                "a ROS namespace has no white space",
            );
        }
        non_negative(
            "verdict.bad_traffic_per_s_max",
            self.verdict.bad_traffic_per_s_max,
        )?;
        let tol = self.verdict.steady_error_max_m;
        if !(tol.is_finite() && tol > 0.0) {
            return invalid(
                "verdict.steady_error_max_m",
                tol,
                "must be a positive distance, m",
            );
        }
        positive(
            "verdict.steady_orientation_error_max_rad",
            self.verdict.steady_orientation_error_max_rad,
        )?;
        // The planner bounds its commands to `[robot]`; the real base rejects what exceeds
        // `[bridge.base]`.
        let (r, b) = (&self.robot, &self.bridge.base);
        if r.max_forward_speed_mps > b.max_forward_speed_mps {
            return invalid(
                "robot.max_forward_speed_mps",
                r.max_forward_speed_mps,
                "must not exceed bridge.base.max_forward_speed_mps (what the base accepts)",
            );
        }
        if r.max_yaw_rate_radps > b.max_yaw_rate_radps {
            return invalid(
                "robot.max_yaw_rate_radps",
                r.max_yaw_rate_radps,
                "must not exceed bridge.base.max_yaw_rate_radps (what the base accepts)",
            );
        }
        Ok(())
    }
}

/// Shortest control period accepted, s: the paper's reach is as calm at 0.1 ms as at 1 ms
/// (measured, see [`DT_MAX_S`]).
pub const DT_MIN_S: f64 = 1e-4;

/// Longest control period accepted, s. Measured with the defaults otherwise: the paper's reach
/// (12 s) on the simulated robot, planner and robot side in one process in lockstep (test
/// `limits_sweep` of the `tests` crate, run on the commit before these limits). Up to 1.85 ms
/// the reach is as calm as at 1 ms (tracking error max 11.1 vs 10.6 mm, forward-speed error
/// 0.018 m/s, attitude 6e-5 rad, steady EE error 0.04 mm). At 1.9 ms the balance starts to
/// oscillate: tracking error 22 mm, attitude 5.5e-4 rad; at 2 ms the steady EE error is 3.3 mm
/// (the paper: 1 mm); at 2.25 ms the attitude reaches 0.027 rad (halving
/// `sim.pitch_bandwidth_hz` brings it down to 0.004: the torso pitch loop is the first to go);
/// at 3 ms the EE misses by 0.4 m; at 5 ms the robot falls. The limit keeps a fifth below the
/// onset.
pub const DT_MAX_S: f64 = 1.5e-3;

/// Largest EE-task weight (`planner.soft_ee_weight`, `planner.relaxed_ee_weight`) over the
/// smallest `planner.posture_weight` accepted.
pub const EE_WEIGHT_RATIO_MAX: f64 = 1e12;

/// Bound on `kp dt² + 2 kd dt` of a PD loop sampled at `dt`: half of its stability limit 4.
pub const SAMPLED_LOOP_MAX: f64 = 2.0;

impl TimingConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        positive("timing.dt_s", self.dt_s)?;
        if self.dt_s < DT_MIN_S {
            return invalid(
                "timing.dt_s",
                self.dt_s,
                "must be at least 0.0001 s (the shortest period the stack was measured at)",
            );
        }
        if self.dt_s > DT_MAX_S {
            return invalid(
                "timing.dt_s",
                self.dt_s,
                "must be at most 0.0015 s: from 1.9 ms on the simulated robot's balance \
                 oscillates (its torso pitch loop first), at 5 ms it falls",
            );
        }
        Ok(())
    }
}

impl RobotConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let r = self;
        ordered("robot.height_range_m", r.height_range_m)?;
        positive("robot.height_range_m", r.height_range_m[0])?;
        if !(r.height_range_m[0]..=r.height_range_m[1]).contains(&r.nominal_height_m) {
            return invalid(
                "robot.nominal_height_m",
                r.nominal_height_m,
                "must lie inside robot.height_range_m",
            );
        }
        finite_all("robot.arm_home_rad", &r.arm_home_rad)?;
        finite_all("robot.arm_hold_j456_rad", &r.arm_hold_j456_rad)?;
        positive("robot.max_forward_speed_mps", r.max_forward_speed_mps)?;
        positive("robot.max_height_rate_mps", r.max_height_rate_mps)?;
        positive("robot.max_yaw_rate_radps", r.max_yaw_rate_radps)?;
        positive_all("robot.max_arm_speed_radps", &r.max_arm_speed_radps)?;
        positive("robot.max_forward_accel_mps2", r.max_forward_accel_mps2)?;
        positive("robot.max_height_accel_mps2", r.max_height_accel_mps2)?;
        positive("robot.max_yaw_accel_radps2", r.max_yaw_accel_radps2)?;
        positive_all("robot.max_arm_accel_radps2", &r.max_arm_accel_radps2)?;
        if !(r.braking_fraction > 0.0 && r.braking_fraction <= 1.0) {
            return invalid(
                "robot.braking_fraction",
                r.braking_fraction,
                "must be in (0, 1]",
            );
        }
        Ok(())
    }
}

impl PlannerConfig {
    fn validate(&self, dt_s: f64) -> Result<(), ConfigError> {
        let p = self;
        positive("planner.ee_kp", p.ee_kp)?;
        non_negative("planner.ee_kd", p.ee_kd)?;
        sampled_loop(
            "planner.ee_kp",
            p.ee_kp,
            p.ee_kd,
            dt_s,
            "with planner.ee_kd, too fast for timing.dt_s: kp dt^2 + 2 kd dt must be at most \
             2, half the sampled loop's stability limit",
        )?;
        positive("planner.ee_error_max_m", p.ee_error_max_m)?;
        positive(
            "planner.ee_feedback_accel_max_mps2",
            p.ee_feedback_accel_max_mps2,
        )?;
        positive_all("planner.epsilon", &p.epsilon)?;
        if !(0.0..=10.0).contains(&p.height_approach_s) {
            return invalid(
                "planner.height_approach_s",
                p.height_approach_s,
                "must be in [0, 10] s (0: no approach bound)",
            );
        }
        positive_all("planner.posture_weight", &p.posture_weight)?;
        non_negative_all("planner.posture_kp", &p.posture_kp)?;
        non_negative_all("planner.posture_kd", &p.posture_kd)?;
        for (&kp, &kd) in p.posture_kp.iter().zip(&p.posture_kd) {
            sampled_loop(
                "planner.posture_kp",
                kp,
                kd,
                dt_s,
                "with planner.posture_kd, too fast for timing.dt_s: kp dt^2 + 2 kd dt must be \
                 at most 2, half the sampled loop's stability limit",
            )?;
        }
        non_negative_all("planner.redundancy_weight", &p.redundancy_weight)?;
        // The EE weight against the smallest posture weight spans the cost Hessian's
        // conditioning. Measured (soft mode, the reach, test `limits_sweep`): every cycle solves
        // at a ratio of 1e15, 98 % fail at 1e19 and all at 1e23.
        let posture_min = p
            .posture_weight
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        for (key, w) in [
            ("planner.soft_ee_weight", p.soft_ee_weight),
            ("planner.relaxed_ee_weight", p.relaxed_ee_weight),
            ("planner.orientation.weight", p.orientation.weight),
            (
                "planner.orientation.relaxed_weight",
                p.relaxed_ee_weight * p.orientation.relaxed_weight,
            ),
        ] {
            positive(key, w)?;
            if w / posture_min > EE_WEIGHT_RATIO_MAX {
                return invalid(
                    key,
                    w,
                    "divided by the smallest planner.posture_weight must be at most 1e12 (the \
                     QP solver fails beyond)",
                );
            }
        }
        p.orientation.validate(dt_s)?;
        p.reference.validate(dt_s)?;
        positive(
            "planner.trajectory.mean_speed_mps",
            p.trajectory.mean_speed_mps,
        )?;
        // A reach of task.max_target_distance_m takes distance / speed: at 1e-300 m/s that is
        // 1e300 s, and the minimum-jerk polynomial's powers of it overflow (the desired EE came
        // out NaN at the first cycle). At 1 mm/s a 50 m reach takes 14 h.
        if p.trajectory.mean_speed_mps < MEAN_SPEED_MIN_MPS {
            return invalid(
                "planner.trajectory.mean_speed_mps",
                p.trajectory.mean_speed_mps,
                "must be at least 0.001 m/s",
            );
        }
        positive(
            "planner.trajectory.min_duration_s",
            p.trajectory.min_duration_s,
        )?;
        non_negative(
            "planner.trajectory.reach_margin_m",
            p.trajectory.reach_margin_m,
        )?;
        if p.trajectory.reach_margin_m > 0.2 {
            return invalid(
                "planner.trajectory.reach_margin_m",
                p.trajectory.reach_margin_m,
                "must be at most 0.2 m (the band of reachable EE heights is about 1 m)",
            );
        }
        non_negative(
            "planner.trajectory.min_ee_height_m",
            p.trajectory.min_ee_height_m,
        )?;
        if p.trajectory.min_ee_height_m > 1.0 {
            return invalid(
                "planner.trajectory.min_ee_height_m",
                p.trajectory.min_ee_height_m,
                "must be at most 1 m (the arm reaches about 1.4 m high)",
            );
        }
        p.solver.validate()
    }
}

impl ReferenceConfig {
    fn validate(&self, dt_s: f64) -> Result<(), ConfigError> {
        positive_all("planner.reference.max_divergence", &self.max_divergence)?;
        for (key, gain) in [
            (
                "planner.reference.ee_correction_gain",
                self.ee_correction_gain,
            ),
            (
                "planner.reference.base_position_gain",
                self.base_position_gain,
            ),
            ("planner.reference.base_yaw_gain", self.base_yaw_gain),
        ] {
            non_negative(key, gain)?;
            per_period_gain(key, gain, dt_s)?;
        }
        non_negative(
            "planner.reference.ee_correction_max_m",
            self.ee_correction_max_m,
        )?;
        non_negative(
            "planner.reference.orientation_correction_max_rad",
            self.orientation_correction_max_rad,
        )?;
        non_negative(
            "planner.reference.arm_correction_max_rad",
            self.arm_correction_max_rad,
        )?;
        if self.arm_correction_max_rad > 0.5 {
            return invalid(
                "planner.reference.arm_correction_max_rad",
                self.arm_correction_max_rad,
                "must be at most 0.5 rad (a correction, not a second plan)",
            );
        }
        positive(
            "planner.reference.arm_correction_damping_m",
            self.arm_correction_damping_m,
        )?;
        non_negative(
            "planner.reference.base_speed_correction_max_mps",
            self.base_speed_correction_max_mps,
        )?;
        non_negative(
            "planner.reference.base_yaw_rate_correction_max_radps",
            self.base_yaw_rate_correction_max_radps,
        )?;
        non_negative(
            "planner.reference.lateral_deadband_m",
            self.lateral_deadband_m,
        )?;
        non_negative(
            "planner.reference.lateral_bleed_mps",
            self.lateral_bleed_mps,
        )
    }
}

impl SolverConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        if self.active_set_max_iter == 0 {
            return invalid(
                "planner.solver.active_set_max_iter",
                0,
                "must be at least 1",
            );
        }
        positive(
            "planner.solver.active_set_feas_tol",
            self.active_set_feas_tol,
        )?;
        if self.active_set_feas_tol > 1e-6 {
            return invalid(
                "planner.solver.active_set_feas_tol",
                self.active_set_feas_tol,
                "must be at most 1e-6",
            );
        }
        if self.max_iter == 0 {
            return invalid("planner.solver.max_iter", 0, "must be at least 1");
        }
        // Clarabel's defaults are 1e-8; it calls a point "almost solved" at 5e-5 (gaps) and
        // 1e-4 (feasibility). A looser tolerance would call such points solved.
        for (key, tol) in [
            ("planner.solver.tol_gap_abs", self.tol_gap_abs),
            ("planner.solver.tol_gap_rel", self.tol_gap_rel),
            ("planner.solver.tol_feas", self.tol_feas),
        ] {
            positive(key, tol)?;
            if tol > 1e-4 {
                return invalid(key, tol, "must be at most 1e-4");
            }
        }
        Ok(())
    }
}

impl ContractConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let c = self;
        non_negative("contract.tolerance_rel", c.tolerance_rel)?;
        if c.tolerance_rel > 0.01 {
            return invalid(
                "contract.tolerance_rel",
                c.tolerance_rel,
                "must be at most 0.01",
            );
        }
        non_negative("contract.continuity_margin_rad", c.continuity_margin_rad)?;
        non_negative("contract.continuity_margin_m", c.continuity_margin_m)?;
        non_negative("contract.continuity_margin_mps", c.continuity_margin_mps)?;
        non_negative(
            "contract.continuity_margin_radps",
            c.continuity_margin_radps,
        )
    }
}

/// Overlays `overlay` on `base`: tables merge key by key, every other value replaces.
fn merge(base: &mut toml::Table, overlay: toml::Table) {
    for (key, value) in overlay {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

pub(crate) fn invalid<T: std::fmt::Display>(
    key: &'static str,
    value: T,
    reason: impl Into<String>,
) -> Result<(), ConfigError> {
    Err(ConfigError::Invalid {
        key,
        value: value.to_string(),
        reason: reason.into(),
    })
}

pub(crate) fn positive(key: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        invalid(key, v, "must be finite and positive")
    }
}

pub(crate) fn non_negative(key: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        invalid(key, v, "must be finite and not negative")
    }
}

pub(crate) fn positive_all(key: &'static str, v: &[f64]) -> Result<(), ConfigError> {
    v.iter().try_for_each(|&x| positive(key, x))
}

pub(crate) fn non_negative_all(key: &'static str, v: &[f64]) -> Result<(), ConfigError> {
    v.iter().try_for_each(|&x| non_negative(key, x))
}

pub(crate) fn finite_all(key: &'static str, v: &[f64]) -> Result<(), ConfigError> {
    match v.iter().find(|x| !x.is_finite()) {
        Some(x) => invalid(key, x, "must be finite"),
        None => Ok(()),
    }
}

pub(crate) fn ordered(key: &'static str, v: [f64; 2]) -> Result<(), ConfigError> {
    if v[0].is_finite() && v[1].is_finite() && v[0] < v[1] {
        Ok(())
    } else {
        invalid(
            key,
            format!("{v:?}"),
            "must be [lower, upper] with lower < upper",
        )
    }
}

/// A PD loop `x'' = -kp x - kd x'` sampled at `dt_s` (the acceleration computed from the state
/// at the start of a period and held over it, semi-implicit Euler: what the planner's
/// prediction, eq. (7), and the simulator's torque loops do) is stable exactly when
/// `kp dt² + 2 kd dt < 4` and `kd dt < 2`; the margin is [`SAMPLED_LOOP_MAX`].
pub(crate) fn sampled_loop(
    key: &'static str,
    kp: f64,
    kd: f64,
    dt_s: f64,
    reason: &'static str,
) -> Result<(), ConfigError> {
    let m = kp * dt_s * dt_s + 2.0 * kd * dt_s;
    if m <= SAMPLED_LOOP_MAX {
        Ok(())
    } else {
        invalid(key, kp, format!("{reason} (it is {m:.3})"))
    }
}

/// A first-order correction `e' = -g e` applied once per period decays monotonically only if
/// `g dt <= 1` (beyond it, it overshoots every period; beyond 2, it diverges).
pub(crate) fn per_period_gain(
    key: &'static str,
    gain_per_s: f64,
    dt_s: f64,
) -> Result<(), ConfigError> {
    if gain_per_s * dt_s <= 1.0 {
        Ok(())
    } else {
        invalid(
            key,
            gain_per_s,
            "must be at most 1 / timing.dt_s (a larger gain overshoots every period)",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_parse_and_validate() {
        let cfg = Config::default();
        assert_eq!(cfg.timing.dt_s, 0.001);
        assert_eq!(cfg.planner.mode, EeTaskMode::Auto);
        assert_eq!(cfg.planner.rolling, RollingForm::Velocity);
        assert_eq!(cfg.planner.solver.backend, SolverBackend::ActiveSet);
        assert!(cfg.model.urdf_path().is_none());
    }

    #[test]
    fn the_whole_arm_preset_is_an_overlay_of_its_problem_and_the_lateral_bleed() {
        let text = include_str!("../../../config/whole-arm.toml");
        let cfg = Config::from_toml_str(text).expect("config/whole-arm.toml is valid");
        assert_eq!(cfg.planner.problem, PlannerProblem::WholeArm);
        assert!(cfg.planner.reference.lateral_bleed_mps > 0.0);
        let def = Config::default();
        assert_eq!((cfg.planner.mode, cfg.robot), (def.planner.mode, def.robot));
    }

    #[test]
    fn overlay_changes_only_given_keys() {
        let cfg = Config::from_toml_str("[planner]\nmode = \"hard\"\n[timing]\ndt_s = 0.0005\n")
            .expect("valid overlay");
        let def = Config::default();
        assert_eq!(cfg.planner.mode, EeTaskMode::Hard);
        assert_eq!(cfg.timing.dt_s, 0.0005);
        assert_eq!(cfg.planner.ee_kp, def.planner.ee_kp);
        assert_eq!(cfg.robot, def.robot);
    }

    #[test]
    fn unknown_key_is_named() {
        let err = Config::from_toml_str("[planner]\nee_kpp = 3.0\n").unwrap_err();
        assert!(err.to_string().contains("ee_kpp"), "{err}");
    }

    #[test]
    fn wrong_type_and_syntax_are_errors() {
        let err = Config::from_toml_str("[planner]\nee_kp = \"fast\"\n").unwrap_err();
        assert!(err.to_string().contains("ee_kp"), "{err}");
        assert!(Config::from_toml_str("[planner\n").is_err());
        let err = Config::from_toml_str("[planner]\nmode = \"sometimes\"\n").unwrap_err();
        assert!(err.to_string().contains("sometimes"), "{err}");
        let err = Config::from_toml_str("[planner.solver]\nbackend = \"simplex\"\n").unwrap_err();
        assert!(err.to_string().contains("simplex"), "{err}");
        let cfg = Config::from_toml_str("[planner.solver]\nbackend = \"clarabel\"\n")
            .expect("valid backend");
        assert_eq!(cfg.planner.solver.backend, SolverBackend::Clarabel);
    }

    #[test]
    fn out_of_range_values_are_named() {
        for (text, key) in [
            ("[timing]\ndt_s = -1.0\n", "timing.dt_s"),
            (
                "[robot]\nheight_range_m = [0.4, 0.3]\n",
                "robot.height_range_m",
            ),
            (
                "[robot]\nnominal_height_m = 0.9\n",
                "robot.nominal_height_m",
            ),
            ("[planner]\nepsilon = [0.0, 0.1, 0.1]\n", "planner.epsilon"),
            ("[planner]\nee_kp = nan\n", "planner.ee_kp"),
            (
                "[planner.solver]\nmax_iter = 0\n",
                "planner.solver.max_iter",
            ),
            (
                "[planner.solver]\nactive_set_max_iter = 0\n",
                "planner.solver.active_set_max_iter",
            ),
            (
                "[planner.solver]\nactive_set_feas_tol = 0.1\n",
                "planner.solver.active_set_feas_tol",
            ),
            (
                "[sim]\nwatchdog_timeout_s = 0.0\n",
                "sim.watchdog_timeout_s",
            ),
            (
                "[bridge.arm]\ncommand_rate_hz = 2000.0\n",
                "bridge.arm.command_rate_hz",
            ),
            (
                "[bridge.arm]\nspeed_percent = 0\n",
                "bridge.arm.speed_percent",
            ),
            (
                "[bridge.arm]\njoint_sign = [1, 1, 0, 1, 1, 1]\n",
                "bridge.arm.joint_sign",
            ),
            (
                "[bridge.arm]\njoint_offset_rad = [0.0, 0.0, 0.0, 4.0, 0.0, 0.0]\n",
                "bridge.arm.joint_offset_rad",
            ),
            (
                "[bridge.arm]\nenable_retry_s = 9.0\n",
                "bridge.arm.enable_retry_s",
            ),
            ("[bridge.arm]\ninterface = \"\"\n", "bridge.arm.interface"),
        ] {
            let err = Config::from_toml_str(text).unwrap_err();
            assert!(err.to_string().contains(key), "{text}: {err}");
        }
    }

    #[test]
    fn scene_objects_are_read_and_bad_ones_named() {
        let post = "[[sim.objects]]\nname = \"post\"\nshape = \"cylinder\"\n\
                    size_m = [0.02, 0.02, 0.5]\nposition_m = [1.0, 0.0, 0.25]\n";
        let cfg = Config::from_toml_str(post).expect("a fixed post");
        assert_eq!(cfg.sim.objects.len(), 1);
        let o = &cfg.sim.objects[0];
        assert_eq!(
            (o.shape, o.mass_kg, o.rpy_rad),
            (ObjectShape::Cylinder, 0.0, [0.0; 3])
        );
        assert!(Config::default().sim.objects.is_empty());
        let with = |extra: &str| format!("{post}{extra}");
        assert_refused(&[
            (
                &with("mass_kg = -1.0\n"),
                &["sim.objects.mass_kg", "\"post\""],
            ),
            (
                &with("rpy_rad = [0.0, nan, 0.0]\n"),
                &["sim.objects.rpy_rad", "\"post\""],
            ),
            (
                &post.replace("0.02, 0.02", "0.02, 0.03"),
                &["sim.objects.size_m", "diameter"],
            ),
            (
                &post.replace("0.5]", "0.0]"),
                &["sim.objects.size_m", "positive"],
            ),
            (&post.replace("\"cylinder\"", "\"cone\""), &["cone"]),
            (
                &post.replace("\"post\"", "\" \""),
                &["sim.objects.name", "empty"],
            ),
            (&format!("{post}{post}"), &["sim.objects.name", "unique"]),
            (&with("colour = \"red\"\n"), &["colour"]),
        ]);
    }

    /// Each overlay is refused, and its message names every key listed with it.
    fn assert_refused(cases: &[(&str, &[&str])]) {
        for (text, keys) in cases {
            let msg = match Config::from_toml_str(text) {
                Ok(_) => panic!("accepted:\n{text}"),
                Err(e) => e.to_string(),
            };
            for key in *keys {
                assert!(msg.contains(key), "{text}: {msg:?} does not name {key}");
            }
        }
    }

    #[test]
    fn non_finite_values_are_named() {
        assert_refused(&[
            ("[timing]\ndt_s = nan\n", &["timing.dt_s"]),
            (
                "[robot]\nmax_yaw_rate_radps = inf\n",
                &["robot.max_yaw_rate_radps"],
            ),
            (
                "[robot]\narm_home_rad = [nan, 1.2, -1.2]\n",
                &["robot.arm_home_rad"],
            ),
            (
                "[robot]\nnominal_height_m = nan\n",
                &["robot.nominal_height_m"],
            ),
            (
                "[planner.reference]\nee_correction_gain = nan\n",
                &["planner.reference.ee_correction_gain"],
            ),
            (
                "[planner.reference]\nmax_divergence = [0.15, 0.15, inf, 0.2, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3]\n",
                &["planner.reference.max_divergence"],
            ),
            (
                "[planner.trajectory]\nmin_duration_s = inf\n",
                &["planner.trajectory.min_duration_s"],
            ),
            ("[sim]\nground_friction = nan\n", &["sim.ground_friction"]),
            (
                "[sim]\nbalance_q = [400.0, -inf, 40000.0, 200.0]\n",
                &["sim.balance_q"],
            ),
            (
                "[contract]\ncontinuity_margin_m = inf\n",
                &["contract.continuity_margin_m"],
            ),
        ]);
    }

    #[test]
    fn negative_values_are_named() {
        assert_refused(&[
            // The case: a negative correction limit aborted the planner in its first
            // cycle.
            (
                "[planner.reference]\nee_correction_max_m = -0.01\n",
                &["planner.reference.ee_correction_max_m"],
            ),
            (
                "[task]\norientation_tolerance_rad = -0.001\n",
                &["task.orientation_tolerance_rad"],
            ),
            (
                "[task]\ngripper_tolerance_m = 0.0\n",
                &["task.gripper_tolerance_m"],
            ),
            (
                "[planner.trajectory]\nmean_speed_mps = 1e-300\n",
                &["planner.trajectory.mean_speed_mps"],
            ),
            (
                "[planner.reference]\norientation_correction_max_rad = -0.01\n",
                &["planner.reference.orientation_correction_max_rad"],
            ),
            (
                "[planner.reference]\nbase_speed_correction_max_mps = -0.1\n",
                &["planner.reference.base_speed_correction_max_mps"],
            ),
            (
                "[planner.reference]\nbase_yaw_rate_correction_max_radps = -0.2\n",
                &["planner.reference.base_yaw_rate_correction_max_radps"],
            ),
            (
                "[planner.reference]\nbase_position_gain = -2.0\n",
                &["planner.reference.base_position_gain"],
            ),
            (
                "[planner.reference]\nbase_yaw_gain = -2.0\n",
                &["planner.reference.base_yaw_gain"],
            ),
            (
                "[planner.reference]\nmax_divergence = [0.15, 0.15, 0.0, 0.2, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3]\n",
                &["planner.reference.max_divergence"],
            ),
            (
                "[planner]\nredundancy_weight = [1e-6, -1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6]\n",
                &["planner.redundancy_weight"],
            ),
            (
                "[planner]\nposture_weight = [1e-3, 1e-3, 0.0, 1e-3, 1e-2, 1e-2, 1e-2, 1e-2, 1e-2, 1e-2]\n",
                &["planner.posture_weight"],
            ),
            ("[planner]\nee_kd = -1.0\n", &["planner.ee_kd"]),
            (
                "[planner.orientation]\nkd = 1500.0\n",
                &["planner.orientation.kp", "planner.orientation.kd"],
            ),
            (
                "[planner.orientation]\nrelaxed_weight = 0.0\n",
                &["planner.orientation.relaxed_weight"],
            ),
            (
                "[planner.orientation]\nmode = \"firm\"\n",
                &["planner.orientation.mode"],
            ),
            (
                "[planner]\nposture_kp = [0.0, 0.0, 4.0, 0.0, 1.0, 1.0, 1.0]\n",
                &["planner.posture_kp"],
            ),
            (
                "[planner]\nsoft_ee_weight = 0.0\n",
                &["planner.soft_ee_weight"],
            ),
            (
                "[robot]\nmax_arm_accel_radps2 = [10.0, -10.0, 10.0, 10.0, 10.0, 10.0]\n",
                &["robot.max_arm_accel_radps2"],
            ),
            (
                "[sim]\njoint_damping_nms = -0.05\n",
                &["sim.joint_damping_nms"],
            ),
            (
                "[sim]\npitch_damping_ratio = 0.0\n",
                &["sim.pitch_damping_ratio"],
            ),
            (
                "[sim]\narm_torque_max_nm = [30.0, 30.0, 30.0, 10.0, -10.0, 10.0]\n",
                &["sim.arm_torque_max_nm"],
            ),
            (
                "[contract]\ncontinuity_margin_rad = -0.02\n",
                &["contract.continuity_margin_rad"],
            ),
            (
                "[bridge.base]\nstartup_timeout_s = -1.0\n",
                &["bridge.base.startup_timeout_s"],
            ),
        ]);
    }

    #[test]
    fn values_out_of_their_range_are_named() {
        assert_refused(&[
            // The case: at 0.1 s the physics diverged.
            ("[timing]\ndt_s = 0.1\n", &["timing.dt_s"]),
            ("[timing]\ndt_s = 0.002\n", &["timing.dt_s"]),
            ("[timing]\ndt_s = 0.00001\n", &["timing.dt_s"]),
            (
                "[robot]\nbraking_fraction = 1.5\n",
                &["robot.braking_fraction"],
            ),
            ("[sim]\nfallen_tilt_rad = 2.0\n", &["sim.fallen_tilt_rad"]),
            (
                "[sim]\nsolver_pgs_iterations = 0\n",
                &["sim.solver_pgs_iterations"],
            ),
            ("[sim]\nground_friction = 20.0\n", &["sim.ground_friction"]),
            (
                "[sim]\nwheel_damping_nms = 1.0\n",
                &["sim.wheel_damping_nms"],
            ),
            (
                "[sim]\njoint_damping_nms = 50.0\n",
                &["sim.joint_damping_nms"],
            ),
            ("[sim]\nbalance_r = 1e-9\n", &["sim.balance_r"]),
            (
                "[sim]\nbalance_q = [1e11, 1600.0, 40000.0, 200.0]\n",
                &["sim.balance_q", "sim.balance_r"],
            ),
            (
                "[sim]\nbalance_q = [0.0, 0.0, 1e-7, 0.0]\n",
                &["sim.balance_q", "sim.balance_r"],
            ),
            (
                "[planner]\nsoft_ee_weight = 1e10\n",
                &["planner.soft_ee_weight", "planner.posture_weight"],
            ),
            (
                "[planner]\nposture_weight = [1e-3, 1e-3, 1e-2, 1e-3, 1e-2, 1e-2, 1e-2, 1e-2, 1e-2, 1e-12]\n",
                &["planner.relaxed_ee_weight", "planner.posture_weight"],
            ),
            (
                "[contract]\ntolerance_rel = 0.1\n",
                &["contract.tolerance_rel"],
            ),
            (
                "[planner.solver]\ntol_feas = 0.1\n",
                &["planner.solver.tol_feas"],
            ),
            (
                "[planner.solver]\ntol_gap_rel = 1.0\n",
                &["planner.solver.tol_gap_rel"],
            ),
            (
                "[bridge.arm]\ninterface = \"can0 up\"\n",
                &["bridge.arm.interface"],
            ),
            (
                "[bridge.arm]\ninterface = \"a_very_long_can_name\"\n",
                &["bridge.arm.interface"],
            ),
            // Out of the integer type's range: a parse error that names the key.
            (
                "[bridge.arm]\nspeed_percent = 300\n",
                &["bridge.arm.speed_percent"],
            ),
            ("[sim]\nsolver_substeps = -1\n", &["sim.solver_substeps"]),
            // Wrong length.
            (
                "[robot]\nheight_range_m = [0.25, 0.3, 0.45]\n",
                &["robot.height_range_m"],
            ),
        ]);
        for dt in [DT_MIN_S, DT_MAX_S] {
            Config::from_toml_str(&format!("[timing]\ndt_s = {dt}\n")).expect("at the limit");
        }
    }

    #[test]
    fn min_max_pairs_must_be_ordered() {
        assert_refused(&[
            (
                "[robot]\nheight_range_m = [0.45, 0.25]\n",
                &["robot.height_range_m"],
            ),
            (
                "[robot]\nheight_range_m = [0.371, 0.371]\n",
                &["robot.height_range_m"],
            ),
            (
                "[bridge.base]\nbody_height_range_m = [0.3, 0.1]\n",
                &["bridge.base.body_height_range_m"],
            ),
            (
                "[bridge.base]\nbody_height_range_m = [0.1, nan]\n",
                &["bridge.base.body_height_range_m"],
            ),
        ]);
    }

    #[test]
    fn gains_and_bandwidths_must_suit_the_period() {
        assert_refused(&[
            // One command per period: a watchdog shorter than two periods holds the robot
            // between commands.
            (
                "[sim]\nwatchdog_timeout_s = 0.0015\n",
                &["sim.watchdog_timeout_s", "timing.dt_s"],
            ),
            (
                "[sim]\nbalance_gain_rate_hz = 2000.0\n",
                &["sim.balance_gain_rate_hz", "timing.dt_s"],
            ),
            // First-order corrections overshoot every period when g dt > 1.
            (
                "[sim]\nbase_speed_gain_per_s = 1500.0\n",
                &["sim.base_speed_gain_per_s", "timing.dt_s"],
            ),
            (
                "[planner.reference]\nee_correction_gain = 1500.0\n",
                &["planner.reference.ee_correction_gain", "timing.dt_s"],
            ),
            (
                "[sim]\nyaw_bandwidth_hz = 200.0\n",
                &["sim.yaw_bandwidth_hz", "timing.dt_s"],
            ),
            // PD loops: (w dt)^2 + 4 zeta w dt at most 2.
            (
                "[sim]\npitch_bandwidth_hz = 100.0\n",
                &[
                    "sim.pitch_bandwidth_hz",
                    "sim.pitch_damping_ratio",
                    "timing.dt_s",
                ],
            ),
            (
                "[sim]\narm_damping_ratio = 40.0\n",
                &["sim.arm_bandwidth_hz", "sim.arm_damping_ratio"],
            ),
            (
                "[sim]\ngripper_bandwidth_hz = 800.0\n",
                &["sim.gripper_bandwidth_hz", "timing.dt_s"],
            ),
            (
                "[sim]\ngripper_stall_time_s = 0.0001\n",
                &["sim.gripper_stall_time_s", "timing.dt_s"],
            ),
            (
                "[timing]\ndt_s = 0.0015\n[sim]\nleg_sync_bandwidth_hz = 80.0\n",
                &["sim.leg_sync_bandwidth_hz"],
            ),
            (
                "[planner]\nee_kd = 1500.0\n",
                &["planner.ee_kp", "planner.ee_kd", "timing.dt_s"],
            ),
            (
                "[planner]\nposture_kd = [1.0, 1.0, 4.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0, 1500.0]\n",
                &["planner.posture_kp", "planner.posture_kd"],
            ),
        ]);
        // The same loops are fine at a shorter period.
        Config::from_toml_str("[timing]\ndt_s = 0.0001\n[sim]\npitch_bandwidth_hz = 100.0\n")
            .expect("fast enough");
    }

    #[test]
    fn relations_between_keys_name_both() {
        assert_refused(&[
            (
                "[robot]\nmax_forward_speed_mps = 3.5\n",
                &[
                    "robot.max_forward_speed_mps",
                    "bridge.base.max_forward_speed_mps",
                ],
            ),
            (
                "[bridge.base]\nmax_yaw_rate_radps = 1.0\n",
                &["robot.max_yaw_rate_radps", "bridge.base.max_yaw_rate_radps"],
            ),
            (
                "[robot]\nheight_range_m = [0.4, 0.45]\n",
                &["robot.nominal_height_m", "robot.height_range_m"],
            ),
            (
                "[bridge.base]\nrobot_imu_rate_hz = 5.0\n",
                &[
                    "bridge.base.feedback_stale_s",
                    "bridge.base.robot_imu_rate_hz",
                ],
            ),
            (
                "[bridge.base]\ncommand_rate_hz = 10.0\n",
                &[
                    "bridge.base.command_timeout_s",
                    "bridge.base.command_rate_hz",
                ],
            ),
            (
                "[bridge.arm]\nenable_timeout_s = 0.05\n",
                &["bridge.arm.enable_retry_s", "bridge.arm.enable_timeout_s"],
            ),
        ]);
    }

    #[test]
    fn words_are_checked_with_the_accepted_ones_named() {
        assert_refused(&[
            (
                "[planner]\nmode = \"sometimes\"\n",
                &["planner.mode", "auto", "hard", "soft"],
            ),
            (
                "[planner]\nproblem = \"both\"\n",
                &["planner.problem", "paper", "whole-arm"],
            ),
            (
                "[planner]\nrolling = \"slide\"\n",
                &["planner.rolling", "velocity", "paper"],
            ),
            (
                "[planner.reference]\nsource = \"guess\"\n",
                &["planner.reference.source", "reference", "measured"],
            ),
            (
                "[planner.solver]\nbackend = \"simplex\"\n",
                &["planner.solver.backend", "active-set", "clarabel"],
            ),
            (
                "[planner.solver]\nequilibrate = \"ruiz\"\n",
                &["planner.solver.equilibrate", "off", "representative"],
            ),
            (
                "[bridge.base]\nready_fsm_modes = []\n",
                &["bridge.base.ready_fsm_modes"],
            ),
        ]);
    }

    #[test]
    fn missing_file_is_an_error() {
        let err = Config::load(Some(Path::new("/nonexistent/tita.toml"))).unwrap_err();
        assert!(matches!(err, ConfigError::Read { .. }));
    }
}
