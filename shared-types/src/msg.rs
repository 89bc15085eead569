//! The shared-memory payloads.
//!
//! Every payload is `#[repr(C)]`, made of fixed-size fields only (no pointers, no heap), and
//! starts with a [`Header`]: a sequence number and a `CLOCK_MONOTONIC` timestamp, so latency is
//! measurable and stale data detectable across processes. A [`WholeBodyCommand`] and a
//! [`PlannerStatus`] name the [`RobotState`] sequence they answer.
//!
//! Units are SI and radians; the world frame is Z up, x forward. Vectors are `[x, y, z]`.
//!
//! Every field's doc comment ends with its unit (`, m.`, `, rad/s.`, `, count.`, ...): the
//! comments become the descriptions of the payloads' JSON schemas (`serde` + `schemars`), which
//! recordings carry, so every payload is recorded with its units by construction. The derives
//! add no field and change no layout (`layouts_are_pinned`).

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::{NQ, N_ARM, N_LEG, PROTOCOL_VERSION};

/// Common header of every payload.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct Header {
    /// Sequence number, incremented by the publisher for every sample it sends (from 1), count.
    pub seq: u64,
    /// Send time, `CLOCK_MONOTONIC` (comparable across processes of one host), ns.
    pub stamp_ns: u64,
    /// `PROTOCOL_VERSION` of the publisher, dimensionless.
    pub protocol: u32,
    /// Reserved, zero, dimensionless.
    pub reserved: u32,
}

impl Default for Header {
    /// Sequence 0, stamp 0, this build's [`PROTOCOL_VERSION`].
    fn default() -> Self {
        Self::new(0, 0)
    }
}

impl Header {
    /// A header of this protocol version.
    pub fn new(seq: u64, stamp_ns: u64) -> Self {
        Self {
            seq,
            stamp_ns,
            protocol: PROTOCOL_VERSION,
            reserved: 0,
        }
    }
}

/// Bits of [`RobotState::flags`].
pub mod robot_flags {
    /// The watchdog holds the robot: no fresh command arrived within the timeout.
    pub const WATCHDOG_HOLD: u32 = 1 << 0;
    /// The torso tilted beyond recovery or touched the ground.
    pub const FALLEN: u32 = 1 << 1;
    /// The left wheel touches the ground.
    pub const LEFT_WHEEL_CONTACT: u32 = 1 << 2;
    /// The right wheel touches the ground.
    pub const RIGHT_WHEEL_CONTACT: u32 = 1 << 3;
    /// The arm reported an error (e-stop, joint over limit, communication, collision) or failed
    /// to enable: nothing is sent to it until the user resets; the base is stopped.
    pub const ARM_FAULT: u32 = 1 << 4;
    /// The base reported an error or is not in a mode that accepts motion; the base is stopped.
    pub const BASE_FAULT: u32 = 1 << 5;
    /// A feedback stream is older than its limit: the state is partly stale; the base is stopped.
    pub const FEEDBACK_STALE: u32 = 1 << 6;
    /// An arm link touches the torso, a leg, a wheel or the ground ([`RobotState::arm_contact`]
    /// says which). The robot goes on following commands: a fault of the run, not of the robot.
    pub const ARM_CONTACT: u32 = 1 << 7;

    /// Every fault bit: a state with any of them set comes from a robot that is not following
    /// commands.
    pub const FAULTS: u32 = FALLEN | ARM_FAULT | BASE_FAULT | FEEDBACK_STALE;
}

/// Bits of [`RobotState::gripper_status`].
pub mod gripper_flags {
    /// The gripper's drive is on: it holds or moves the fingers.
    pub const ENABLED: u32 = 1 << 0;
    /// The fingers stopped short of their target with the drive pushing at its effort: they
    /// hold something (or are blocked).
    pub const STALLED: u32 = 1 << 1;
    /// The gripper reports a fault.
    pub const FAULT: u32 = 1 << 2;
}

/// The most effort a gripper command may ask for: the PiPER's 0x159 range (0..5000 in
/// 0.001 N m), N m.
pub const GRIPPER_EFFORT_MAX_NM: f64 = 5.0;

/// What a command asks of the gripper. Stored as `u32` in [`WholeBodyCommand::gripper_mode`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum GripperMode {
    /// Keep the gripper's last target: a command of a planner with no gripper task.
    #[default]
    Keep = 0,
    /// Drive the fingers to the command's opening with at most its effort.
    Drive = 1,
}

impl GripperMode {
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::Keep,
            1 => Self::Drive,
            _ => return None,
        })
    }
}

/// Indices of [`RobotState::feedback_age_s`]: the feedback streams a robot side assembles its
/// state from.
pub mod feedback_stream {
    /// The arm's joint angles (PiPER 0x2A5..0x2A7; the oldest of the three frames).
    pub const ARM_JOINTS: usize = 0;
    /// The base's joint states (TITA `joint_states`).
    pub const BASE_JOINTS: usize = 1;
    /// The base's IMU (torso roll, pitch, angular velocity, acceleration).
    pub const IMU: usize = 2;
    /// The base's odometry (torso position, heading, velocity).
    pub const ODOMETRY: usize = 3;
    /// Number of streams.
    pub const COUNT: usize = 4;
    /// Their names, by index.
    pub const NAMES: [&str; COUNT] = ["arm joints", "base joint states", "IMU", "odometry"];
}

/// What the robot side (simulator or hardware bridge) reports every control period.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("tita::RobotState.v7")]
pub struct RobotState {
    /// Sequence number, send time and protocol version of this sample, see `Header`, dimensionless.
    pub header: Header,
    /// Robot clock (simulation time or the robot's own clock), s.
    pub time_s: f64,
    /// Leg joint positions in the order of `model::LEG_JOINTS`, rad.
    pub leg_q_rad: [f64; N_LEG],
    /// Leg joint velocities, rad/s.
    pub leg_qd_radps: [f64; N_LEG],
    /// Arm joint positions J1..J6, rad.
    pub arm_q_rad: [f64; N_ARM],
    /// Arm joint velocities J1..J6, rad/s.
    pub arm_qd_radps: [f64; N_ARM],
    /// Torso frame origin in the world, m.
    pub torso_position_m: [f64; 3],
    /// Torso orientation as roll, pitch, yaw (Z-Y-X intrinsic), rad.
    pub torso_rpy_rad: [f64; 3],
    /// Torso origin velocity in the world frame, m/s.
    pub torso_velocity_mps: [f64; 3],
    /// Torso angular velocity in the world frame, rad/s.
    pub torso_angular_velocity_radps: [f64; 3],
    /// IMU angular velocity in the torso frame, rad/s.
    pub imu_angular_velocity_radps: [f64; 3],
    /// IMU specific force (acceleration minus gravity) in the torso frame, m/s².
    pub imu_linear_acceleration_mps2: [f64; 3],
    /// Tool centre point in the world as the robot side measures it. Informational: the
    /// planner computes the measured EE itself, from `torso_position_m`, `torso_rpy_rad` and
    /// `arm_q_rad` with the URDF (see `contract`), so a simulator and a real robot are treated
    /// alike. The simulator reports its physics ground truth here, the bridge the URDF's
    /// forward kinematics of what it measured; reports compare the two, m.
    pub tcp_position_m: [f64; 3],
    /// Orientation of the tool frame in the world as the robot side measures it, a unit
    /// quaternion [x, y, z, w] (the simulator's physics ground truth, the bridge's forward
    /// kinematics; informational like `tcp_position_m`), dimensionless.
    pub tcp_orientation_xyzw: [f64; 4],
    /// The gripper's opening between its fingers as measured (the simulator's fingers, the
    /// PiPER's 0x2A8 stroke), m.
    pub gripper_width_m: f64,
    /// The gripper's effort as measured: what its drive pushes the fingers with (positive
    /// closing), in the unit of the PiPER's 0x2A8, N m.
    pub gripper_effort_nm: f64,
    /// The opening the robot side drives the gripper to now (its last gripper target; a
    /// stall in `gripper_status` is a stall on the way there), m.
    pub gripper_target_width_m: f64,
    /// Sequence number of the last command accepted, count.
    pub last_command_seq: u64,
    /// Commands accepted since start, count.
    pub commands_accepted: u64,
    /// Commands rejected (non-finite or out of range) since start, count.
    pub commands_rejected: u64,
    /// Times the watchdog engaged the safe hold since start, count.
    pub watchdog_trips: u64,
    /// Control periods spent in the watchdog's safe hold since start, count.
    pub hold_periods: u64,
    /// States published for which no answering command arrived in time (lockstep: within the
    /// command timeout; real time: before the next period) since start, count.
    pub states_unanswered: u64,
    /// Commands rejected because a target jumped further than the joint or base can move in
    /// the elapsed time (a subset of `commands_rejected`), count.
    pub commands_discontinuous: u64,
    /// Age of the newest sample of each feedback stream when the state was assembled, indexed by
    /// `feedback_stream` (arm joints, base joint states, IMU, odometry; a stream never received
    /// counts from the robot side's start). A simulator measures everything in the period itself
    /// and reports zeros; the hardware bridge reports how old the arm's and the base's feedback
    /// is, and flags `FEEDBACK_STALE` when an age exceeds its configured limit, s.
    pub feedback_age_s: [f64; feedback_stream::COUNT],
    /// `robot_flags` bits: 1 watchdog hold, 2 fallen, 4 left wheel contact, 8 right wheel
    /// contact, 16 arm fault, 32 base fault, 64 feedback stale, 128 arm contact, bit set.
    pub flags: u32,
    /// Which arm link touched what, see `ArmContact::to_wire`: 0 none; else the low 16 bits are
    /// 1 + the arm link's index in the URDF's links (file order), the high 16 bits 1 + the index
    /// of the link it touched, 0 for the ground, dimensionless.
    pub arm_contact: u32,
    /// `gripper_flags` bits: 1 enabled, 2 stalled, 4 fault, bit set.
    pub gripper_status: u32,
    /// Reserved, zero, dimensionless.
    pub reserved: u32,
}

/// What an arm link touched: [`RobotState::arm_contact`] decoded. Links are indices into the
/// URDF's `<link>` elements in file order (`tita_model::JointTree::links`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArmContact {
    /// The arm link in contact.
    pub arm_link: u16,
    /// The robot link it touched; `None` for the ground.
    pub touched_link: Option<u16>,
}

impl ArmContact {
    /// The wire value; `None` when an index does not fit (65535 links or more).
    pub fn to_wire(self) -> Option<u32> {
        let arm = u32::from(self.arm_link.checked_add(1)?);
        let touched = match self.touched_link {
            Some(l) => u32::from(l.checked_add(1)?),
            None => 0,
        };
        Some(arm | touched << 16)
    }

    /// Decodes [`RobotState::arm_contact`]; `None` for no contact (0) and for a value whose
    /// arm link is missing (a malformed state).
    pub fn from_wire(v: u32) -> Option<Self> {
        let arm = (v & 0xFFFF) as u16;
        let touched = (v >> 16) as u16;
        Some(Self {
            arm_link: arm.checked_sub(1)?,
            touched_link: touched.checked_sub(1),
        })
    }
}

/// How the planner solved a cycle. Stored as `u32` in the payloads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum CycleMode {
    /// No cycle has run yet.
    #[default]
    Idle = 0,
    /// The EE task held as an equality (paper section 4.2).
    Hard = 1,
    /// The EE task as a weighted cost (paper section 4.1).
    Soft = 2,
    /// The hard problem was infeasible and a task row was relaxed (degraded): in `auto`, the EE
    /// rows; with the whole arm, first its orientation rows (in `hard` mode too).
    Relaxed = 3,
    /// The solve failed: a braking command with bounded deceleration was sent instead.
    Fallback = 4,
}

impl CycleMode {
    /// Decodes the `u32` wire value; unknown values are `None`.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::Idle,
            1 => Self::Hard,
            2 => Self::Soft,
            3 => Self::Relaxed,
            4 => Self::Fallback,
            _ => return None,
        })
    }
}

/// Which EE-task formulation the planner uses. Stored as `u32` in [`Task::mode`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum TaskMode {
    /// Hard while feasible, relaxed through weighted slacks when not (reported as degraded).
    #[default]
    Auto = 0,
    /// The EE task as an equality; an infeasible cycle falls back to braking.
    Hard = 1,
    /// The EE task as a weighted cost.
    Soft = 2,
}

impl From<crate::config::EeTaskMode> for TaskMode {
    /// The configured default formulation (`planner.mode`) as a task's mode.
    fn from(m: crate::config::EeTaskMode) -> Self {
        match m {
            crate::config::EeTaskMode::Auto => Self::Auto,
            crate::config::EeTaskMode::Hard => Self::Hard,
            crate::config::EeTaskMode::Soft => Self::Soft,
        }
    }
}

impl TaskMode {
    /// Decodes the `u32` wire value; unknown values are `None`.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::Auto,
            1 => Self::Hard,
            2 => Self::Soft,
            _ => return None,
        })
    }
}

/// What the planner publishes to the robot side every cycle.
///
/// It carries the integrated whole-body references (q, q̇, q̈ of the 7 planned coordinates) and
/// what the robot's own controllers accept: forward speed, yaw rate and body height with their
/// rates for the TITA base (its `LocomotionCmd`), joint targets for the PiPER arm.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("tita::WholeBodyCommand.v7")]
pub struct WholeBodyCommand {
    /// Sequence number, send time and protocol version of this sample, see `Header`, dimensionless.
    pub header: Header,
    /// `header.seq` of the `RobotState` this command answers, count.
    pub answers_state_seq: u64,
    /// Planned coordinates x, y, z, yaw, J1, J2, J3 (the whole arm's problem plans J4..J6 too:
    /// all six joints are in `arm_q_rad`, `arm_qd_radps` and `arm_qdd_radps2`), m and rad.
    pub q: [f64; NQ],
    /// Their velocities, m/s and rad/s.
    pub qd: [f64; NQ],
    /// Their accelerations (the QP's solution), m/s² and rad/s².
    pub qdd: [f64; NQ],
    /// Forward speed along the torso heading, m/s.
    pub forward_speed_mps: f64,
    /// Forward acceleration, m/s².
    pub forward_accel_mps2: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: f64,
    /// Yaw acceleration, rad/s².
    pub yaw_accel_radps2: f64,
    /// Body height: wheel axle to torso centre, m.
    pub body_height_m: f64,
    /// Body height rate, m/s.
    pub body_height_rate_mps: f64,
    /// Arm joint targets J1..J6, rad.
    pub arm_q_rad: [f64; N_ARM],
    /// Arm joint velocity feed-forward, rad/s.
    pub arm_qd_radps: [f64; N_ARM],
    /// Arm joint acceleration feed-forward, rad/s².
    pub arm_qdd_radps2: [f64; N_ARM],
    /// The gripper's target opening between its fingers (with `gripper_mode` drive), m.
    pub gripper_width_m: f64,
    /// The most the gripper may push its fingers with on the way (with `gripper_mode` drive),
    /// in the unit of the PiPER's 0x159, 0..`GRIPPER_EFFORT_MAX_NM`, N m.
    pub gripper_effort_nm: f64,
    /// `CycleMode` of the cycle that produced this command: 0 idle, 1 hard, 2 soft, 3 relaxed,
    /// 4 fallback, enum.
    pub mode: u32,
    /// `GripperMode`: 0 keep the gripper's last target (the two gripper fields are ignored),
    /// 1 drive it to `gripper_width_m` with at most `gripper_effort_nm`, enum.
    pub gripper_mode: u32,
}

/// Kind of [`Task`]. Stored as `u32`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum TaskKind {
    /// Hold the end effector where it is (for `Task::hold_s`, or until the next task).
    #[default]
    Stand = 0,
    /// Drive the end effector to `target_m`.
    Reach = 1,
    /// Follow a streamed target: the first task of an id starts it, each later one of the same
    /// id moves its target (see `task_options::LAST`); the reference follows within
    /// `task.stream_*` limits and holds when the stream is silent.
    Track = 2,
    /// Drive the gripper to `Task::gripper_width_m` with at most `Task::gripper_effort_nm`,
    /// the end effector held where it is (as a stand). Settled once the measured opening is
    /// within the tolerance of the target, or once the fingers stall on the way (reason
    /// `Grasped` closing, `Blocked` opening).
    Grip = 3,
}

impl TaskKind {
    /// Decodes the `u32` wire value; unknown values are `None`.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::Stand,
            1 => Self::Reach,
            2 => Self::Track,
            3 => Self::Grip,
            _ => return None,
        })
    }
}

/// Bits of [`Task::flags`].
pub mod task_options {
    /// Queue the task behind the running one (and those queued before it): it starts when they
    /// have ended (settled, held their time, timed out). Without it a task replaces the running
    /// one at once and clears the queue (the replaced tasks are preempted).
    pub const QUEUE: u32 = 1 << 0;
    /// A `Track` task's last target: the stream ends, the EE comes to rest on it and the task
    /// settles like a reach.
    pub const LAST: u32 = 1 << 1;
}

/// An operator's order to the planner.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("tita::Task.v7")]
pub struct Task {
    /// Sequence number, send time and protocol version of this sample, see `Header`, dimensionless.
    pub header: Header,
    /// Caller-chosen id, echoed in `PlannerStatus::task_id` and `event_task_id`; a task whose id
    /// is already running, waiting or queued is a repeat and ignored, dimensionless.
    pub task_id: u64,
    /// End-effector (tool centre point) target in the world, m.
    pub target_m: [f64; 3],
    /// Duration of the EE trajectory (0 lets the planner choose from the distance), s.
    pub duration_s: f64,
    /// `TaskKind`: 0 stand, 1 reach, 2 track, 3 grip, enum.
    pub kind: u32,
    /// `TaskMode`: 0 auto, 1 hard, 2 soft, enum.
    pub mode: u32,
    /// The task takes effect at the first robot state whose `header.seq` is at least this
    /// (0: at the next state). Makes a run reproducible: the task starts at a defined state,
    /// not whenever it happens to arrive, count.
    pub start_state_seq: u64,
    /// The task has settled once the EE is within this of its goal and at rest (0: the
    /// configured `task.tolerance_m`), m.
    pub tolerance_m: f64,
    /// The task has timed out when it has not settled this long after it became active (0: no
    /// limit), s.
    pub timeout_s: f64,
    /// A stand holds for this long, then has settled (0: until the next task), s.
    pub hold_s: f64,
    /// A grip's target opening between the fingers, m.
    pub gripper_width_m: f64,
    /// A grip's effort: the most the gripper pushes its fingers with, in the unit of the
    /// PiPER's 0x159 (0..`GRIPPER_EFFORT_MAX_NM`), N m.
    pub gripper_effort_nm: f64,
    /// The tool frame's orientation asked for in the world, a unit quaternion [x, y, z, w]
    /// (used when `orientation_mask` is not 0; the whole arm's problem only), dimensionless.
    pub orientation_xyzw: [f64; 4],
    /// `task_options` bits: 1 queue behind the running task, 2 a stream's last target, bit set.
    pub flags: u32,
    /// Which rotations about the tool's own axes the orientation asks for: 1 about x, 2 about
    /// y, 4 about z (the roll about the approach axis); 0 no orientation (the tool's orientation
    /// free), bit set.
    pub orientation_mask: u32,
}

/// A quaternion of a task or a goal may be off unit norm by this (a sender's rounding, single
/// precision): it is normalised; beyond it the orientation is refused.
pub const UNIT_QUATERNION_TOLERANCE: f64 = 1e-3;

/// Where a task is in its life. Stored as `u32` in [`PlannerStatus::task_state`] and
/// [`PlannerStatus::event_state`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
#[repr(u32)]
pub enum TaskState {
    /// No task.
    #[default]
    None = 0,
    /// Accepted; waiting for its start state or queued behind the running task.
    Accepted = 1,
    /// Running: its EE trajectory is under way.
    Active = 2,
    /// The planned trajectory is at its end (the EE may still be settling).
    Arrived = 3,
    /// The EE is within the task's tolerance of its goal and at rest (a stand: has held its
    /// time). Final, the EE is held there until the next task.
    Settled = 4,
    /// Replaced by a newer task before it settled. Final.
    Preempted = 5,
    /// Not settled within its `timeout_s`. Final: the queue moves on, the EE is held on its
    /// trajectory's goal until the next task.
    TimedOut = 6,
    /// Refused; `reason` says why. Final, the robot never saw it.
    Rejected = 7,
}

impl TaskState {
    /// Decodes the `u32` wire value; unknown values are `None`.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::None,
            1 => Self::Accepted,
            2 => Self::Active,
            3 => Self::Arrived,
            4 => Self::Settled,
            5 => Self::Preempted,
            6 => Self::TimedOut,
            7 => Self::Rejected,
            _ => return None,
        })
    }

    /// A state a task never leaves.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            Self::Settled | Self::Preempted | Self::TimedOut | Self::Rejected
        )
    }

    /// The state's name, as `tita` prints it and `result.json` holds it.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Accepted => "accepted",
            Self::Active => "active",
            Self::Arrived => "arrived",
            Self::Settled => "settled",
            Self::Preempted => "preempted",
            Self::TimedOut => "timed_out",
            Self::Rejected => "rejected",
        }
    }
}

/// Why a task is in its state. Stored as `u32` in [`PlannerStatus::task_reason`] and
/// [`PlannerStatus::event_reason`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum TaskReason {
    /// Nothing to add.
    #[default]
    None = 0,
    /// Unknown `kind`.
    UnknownKind = 1,
    /// Unknown `mode`.
    UnknownMode = 2,
    /// A target, duration, tolerance, timeout or hold time is not finite or out of range.
    InvalidValue = 3,
    /// The target is farther from the EE than `task.max_target_distance_m`.
    TooFar = 4,
    /// The target is out of reach: the planner drives to the closest reachable goal
    /// (`task_goal_m`) instead. Not a refusal.
    Unreachable = 5,
    /// The target's frame is not one the planner plans in (a gateway's refusal).
    UnknownFrame = 6,
    /// The queue is full (`planner_svc`'s queue capacity).
    QueueFull = 7,
    /// A newer task replaced it.
    Replaced = 8,
    /// A streamed target's stream went silent (`task.stream_timeout_s`): the EE is held at its
    /// reference until the stream resumes.
    StreamSilent = 9,
    /// A grip closing on something: the fingers stalled short of the target opening. Settled.
    Grasped = 10,
    /// A grip opening against something: the fingers stalled short of the target opening.
    /// Settled, but the gripper is not where it was sent.
    Blocked = 11,
}

impl TaskReason {
    /// Decodes the `u32` wire value; unknown values are `None`.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::None,
            1 => Self::UnknownKind,
            2 => Self::UnknownMode,
            3 => Self::InvalidValue,
            4 => Self::TooFar,
            5 => Self::Unreachable,
            6 => Self::UnknownFrame,
            7 => Self::QueueFull,
            8 => Self::Replaced,
            9 => Self::StreamSilent,
            10 => Self::Grasped,
            11 => Self::Blocked,
            _ => return None,
        })
    }

    /// The reason in words.
    pub fn text(self) -> &'static str {
        match self {
            Self::None => "",
            Self::UnknownKind => "unknown kind",
            Self::UnknownMode => "unknown mode",
            Self::InvalidValue => "a value is not finite or out of range",
            Self::TooFar => "target beyond task.max_target_distance_m",
            Self::Unreachable => "target out of reach: driving to the closest reachable goal",
            Self::UnknownFrame => "unknown frame",
            Self::QueueFull => "task queue full",
            Self::StreamSilent => "stream silent: holding the EE at its reference",
            Self::Replaced => "replaced by a newer task",
            Self::Grasped => "the fingers stalled closing: holding something",
            Self::Blocked => "the fingers stalled opening: blocked",
        }
    }
}

/// Solver outcome of a cycle. Stored as `u32` in [`PlannerStatus::solver_status`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum SolverOutcome {
    #[default]
    NotRun = 0,
    Solved = 1,
    AlmostSolved = 2,
    PrimalInfeasible = 3,
    DualInfeasible = 4,
    MaxIterations = 5,
    NumericalError = 6,
    /// Any other solver failure, or a non-finite solution.
    Other = 7,
}

impl SolverOutcome {
    /// Decodes the `u32` wire value; unknown values are `None`.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::NotRun,
            1 => Self::Solved,
            2 => Self::AlmostSolved,
            3 => Self::PrimalInfeasible,
            4 => Self::DualInfeasible,
            5 => Self::MaxIterations,
            6 => Self::NumericalError,
            7 => Self::Other,
            _ => return None,
        })
    }

    /// Solved or almost solved: the only outcomes whose solution may be used.
    pub fn is_success(self) -> bool {
        matches!(self, Self::Solved | Self::AlmostSolved)
    }
}

/// Bit index of each bounded direction in [`PlannerStatus::active_lower`] /
/// [`PlannerStatus::active_upper`] / [`PlannerStatus::bound_conflicts`].
pub mod bound_bits {
    /// Forward acceleration of the torso along its heading.
    pub const FORWARD: u32 = 1 << 0;
    /// Torso height.
    pub const HEIGHT: u32 = 1 << 1;
    /// Torso yaw.
    pub const YAW: u32 = 1 << 2;
    /// Arm J1.
    pub const J1: u32 = 1 << 3;
    /// Arm J2.
    pub const J2: u32 = 1 << 4;
    /// Arm J3.
    pub const J3: u32 = 1 << 5;
    /// Arm J4 (the whole arm's problem only; J(k) is bit 2 + k).
    pub const J4: u32 = 1 << 6;
    /// Arm J5 (the whole arm's problem only).
    pub const J5: u32 = 1 << 7;
    /// Arm J6 (the whole arm's problem only).
    pub const J6: u32 = 1 << 8;
}

/// What the planner reports about every cycle.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("tita::PlannerStatus.v7")]
pub struct PlannerStatus {
    /// Sequence number, send time and protocol version of this sample, see `Header`, dimensionless.
    pub header: Header,
    /// `header.seq` of the `RobotState` the cycle answered, count.
    pub answers_state_seq: u64,
    /// `Task::task_id` of the task being executed (0 before any task), dimensionless.
    pub task_id: u64,
    /// Whole cycle: build + solve + integrate, ns.
    pub compute_ns: u64,
    /// Solver time alone (all solves of the cycle), ns.
    pub solve_ns: u64,
    /// Solver iterations, all solves of the cycle (interior-point iterations, or active-set
    /// constraint additions and removals), count.
    pub iterations: u32,
    /// `SolverOutcome` of the solve whose result was used (or the last one tried): 0 not run,
    /// 1 solved, 2 almost solved, 3 primal infeasible, 4 dual infeasible, 5 max iterations,
    /// 6 numerical error, 7 other, enum.
    pub solver_status: u32,
    /// `CycleMode` actually used: 0 idle, 1 hard, 2 soft, 3 relaxed, 4 fallback, enum.
    pub mode_used: u32,
    /// `bound_bits` of the directions whose lower acceleration bound is active (1 forward,
    /// 2 height, 4 yaw, 8 J1, 16 J2, 32 J3), bit set.
    pub active_lower: u32,
    /// `bound_bits` of the directions whose upper acceleration bound is active, bit set.
    pub active_upper: u32,
    /// `bound_bits` of the directions whose bounds contradicted each other and were resolved
    /// by priority (limits and braking over the balance-continuity bound), bit set.
    pub bound_conflicts: u32,
    /// Desired EE position of the trajectory at this cycle, m.
    pub ee_desired_m: [f64; 3],
    /// EE position of the state the cycle started from, m.
    pub ee_position_m: [f64; 3],
    /// Progress along the EE trajectory, from 0 to 1, dimensionless.
    pub progress: f64,
    /// Cycles solved in hard or soft mode since start, count.
    pub solved_cycles: u64,
    /// Cycles solved relaxed since start, count.
    pub relaxed_cycles: u64,
    /// Cycles that fell back to braking since start, count.
    pub failed_cycles: u64,
    /// Cycles the primary solver did not solve cleanly and the reference solver (Clarabel)
    /// solved instead, since start, count.
    pub solver_fallbacks: u64,
    /// Times the integrated references were re-seeded from the measured state since start, count.
    pub reference_reseeds: u64,
    /// Robot states skipped because they held a non-finite value, since start, count.
    pub non_finite_states: u64,
    /// Tasks refused (unknown kind or mode, invalid target) since start, count.
    pub tasks_rejected: u64,
    /// `task_flags` bits of the current task: 1 target unreachable, bit set.
    pub task_flags: u32,
    /// `TaskState` of `task_id`: 0 none, 1 accepted, 2 active, 3 arrived, 4 settled,
    /// 5 preempted, 6 timed out, 7 rejected, enum.
    pub task_state: u32,
    /// `TaskReason` of `task_state`: 0 none, 1 unknown kind, 2 unknown mode, 3 invalid value,
    /// 4 too far, 5 unreachable, 6 unknown frame, 7 queue full, 8 replaced, enum.
    pub task_reason: u32,
    /// Tasks accepted and waiting behind `task_id` (start state or queue), count.
    pub tasks_waiting: u32,
    /// The target `task_id` asked for (a stand: the EE where it started), m.
    pub task_target_m: [f64; 3],
    /// The goal the planner drives to: the target, or its closest reachable point, m.
    pub task_goal_m: [f64; 3],
    /// Distance of the measured EE from `task_goal_m`, m.
    pub task_error_m: f64,
    /// Desired tool orientation of the trajectory at this cycle, a unit quaternion [x, y, z, w]
    /// (all zero without an orientation task), dimensionless.
    pub ee_desired_orientation_xyzw: [f64; 4],
    /// The orientation `task_id` asked for, a unit quaternion [x, y, z, w] (all zero without
    /// one), dimensionless.
    pub task_orientation_xyzw: [f64; 4],
    /// The orientation's error of the measured tool against `task_orientation_xyzw` about the
    /// axes its mask controls (0 without an orientation), rad.
    pub task_orientation_error_rad: f64,
    /// `Task::orientation_mask` of `task_id` (0: no orientation), bit set.
    pub task_orientation_mask: u32,
    /// Reserved, zero, dimensionless.
    pub reserved: u32,
    /// Lifecycle transitions of any task since start (acceptances, rejections, preemptions,
    /// the running task's own), count.
    pub task_events: u64,
    /// The newest transitions, newest first: entry k is transition number `task_events - k`
    /// (unused entries zero). A reader that saw `task_events` = c before reads the
    /// `task_events - c` newest; beyond `TASK_EVENTS_KEPT` per cycle some are lost (and that
    /// count says how many), see `TaskEvent`, dimensionless.
    pub recent_events: [TaskEvent; TASK_EVENTS_KEPT],
}

/// Transitions a [`PlannerStatus`] carries: more than one can happen in a cycle (a task accepted
/// and started, the running one preempted).
pub const TASK_EVENTS_KEPT: usize = 4;

/// One transition of a task's lifecycle.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
pub struct TaskEvent {
    /// The task, `Task::task_id`, dimensionless.
    pub task_id: u64,
    /// `TaskState` it entered, enum.
    pub state: u32,
    /// `TaskReason` of the transition, enum.
    pub reason: u32,
}

/// Bits of [`PlannerStatus::task_flags`].
pub mod task_flags {
    /// The target lies beyond what the robot can reach: the planner drives to the closest
    /// reachable point instead (a degraded, reported outcome).
    pub const TARGET_UNREACHABLE: u32 = 1 << 0;
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, size_of};

    #[test]
    fn arm_contact_round_trips_and_zero_is_none() {
        assert_eq!(ArmContact::from_wire(0), None);
        for (arm_link, touched_link) in [(0, None), (12, Some(0)), (65534, Some(65534))] {
            let c = ArmContact {
                arm_link,
                touched_link,
            };
            let wire = c.to_wire().expect("fits");
            assert_ne!(wire, 0);
            assert_eq!(ArmContact::from_wire(wire), Some(c));
        }
        let too_many = ArmContact {
            arm_link: u16::MAX,
            touched_link: None,
        };
        assert_eq!(too_many.to_wire(), None);
        // A touched link without an arm link is malformed.
        assert_eq!(ArmContact::from_wire(5 << 16), None);
    }

    /// A layout change must be deliberate: update these numbers together with
    /// `PROTOCOL_VERSION` and the type names.
    #[test]
    fn layouts_are_pinned() {
        assert_eq!(PROTOCOL_VERSION, 7);
        assert_eq!((size_of::<Header>(), align_of::<Header>()), (24, 8));
        assert_eq!(
            (size_of::<RobotState>(), align_of::<RobotState>()),
            (584, 8)
        );
        assert_eq!(
            (
                size_of::<WholeBodyCommand>(),
                align_of::<WholeBodyCommand>()
            ),
            (416, 8)
        );
        assert_eq!((size_of::<Task>(), align_of::<Task>()), (160, 8));
        assert_eq!(
            (size_of::<PlannerStatus>(), align_of::<PlannerStatus>()),
            (416, 8)
        );
    }

    #[test]
    fn enums_round_trip() {
        for m in [
            CycleMode::Idle,
            CycleMode::Hard,
            CycleMode::Soft,
            CycleMode::Relaxed,
            CycleMode::Fallback,
        ] {
            assert_eq!(CycleMode::from_u32(m as u32), Some(m));
        }
        assert_eq!(CycleMode::from_u32(99), None);
        for m in [TaskMode::Auto, TaskMode::Hard, TaskMode::Soft] {
            assert_eq!(TaskMode::from_u32(m as u32), Some(m));
        }
        assert_eq!(TaskMode::from_u32(3), None);
        for k in [
            TaskKind::Stand,
            TaskKind::Reach,
            TaskKind::Track,
            TaskKind::Grip,
        ] {
            assert_eq!(TaskKind::from_u32(k as u32), Some(k));
        }
        for v in 0..8 {
            let state = TaskState::from_u32(v).map(|s| s as u32);
            assert_eq!(state, Some(v));
        }
        assert_eq!(TaskState::from_u32(8), None);
        for v in 0..12 {
            assert_eq!(TaskReason::from_u32(v).map(|r| r as u32), Some(v));
        }
        assert_eq!(TaskReason::from_u32(12), None);
        assert_eq!(TaskKind::from_u32(4), None);
        for m in [GripperMode::Keep, GripperMode::Drive] {
            assert_eq!(GripperMode::from_u32(m as u32), Some(m));
        }
        assert_eq!(GripperMode::from_u32(2), None);
        for s in 0..8 {
            assert_eq!(SolverOutcome::from_u32(s).map(|o| o as u32), Some(s));
        }
        assert!(SolverOutcome::Solved.is_success() && !SolverOutcome::MaxIterations.is_success());
    }
}
