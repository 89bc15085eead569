//! The arm's command side as a state machine: plain data in, frames out, time passed in.
//!
//! ```text
//!   Idle ──start──▶ Enabling ──every motor enabled, status normal, joint feedback──▶ Running
//!                      │ enable_timeout_s                                              │
//!                      ▼                                                               ▼
//!                   Faulted ◀───── arm status error, driver fault, motor disabled, silence
//!                      │ reset: 0x150 resume, then Enabling again
//!   any ──stop──▶ Stopped (nothing more sent; with `disable`, one 0x471 "all motors off")
//! ```
//!
//! * **Enabling**: 0x471 "all motors, enable" every `enable_retry_s` until every motor's
//!   low-speed feedback (0x261..0x266, received since the sequence began) has its enabled bit,
//!   the arm status (0x2A1) is normal and all three joint-feedback frames (0x2A5..0x2A7) have
//!   arrived; not within `enable_timeout_s` → [`ArmFaults::ENABLE_TIMEOUT`] (with the flags of
//!   whatever status was last seen).
//! * **Running**: 0x151 (CAN control, MOVE J, position-velocity mode, `speed_percent`) once on
//!   entry and again only while the arm's status reports another mode (at most every
//!   `enable_retry_s`); every period of `command_rate_hz` the three joint-target frames
//!   0x155..0x157: J1..J6 from the last command (until the first one: J1..J3 where the arm
//!   measures them, J4..J6 at their configured hold values); the gripper's command 0x159 after
//!   them whenever it changed, and again after each enable sequence. A target that has no bus
//!   representation (NaN, out of range) is rejected and counted; the previous one stays.
//! * **Faulted**: the arm's status errors (e-stop, target over limit, joint communication
//!   error, collision, any other non-normal status), a driver's fault bits, a motor that
//!   reports disabled, or no joint feedback for `feedback_timeout_s` latch [`ArmFaults`];
//!   nothing more is sent until [`Arm::reset`].
//! * **Stopped**: on exit the arm keeps holding its last target (MOVE J holds position); the
//!   motors are disabled only on explicit request, since the arm then drops.
//!
//! Angles: the model's (URDF) joint angles relate to the arm's by
//! `arm = sign * model + offset` per joint ([`Calibration`]).

use std::fmt;

use crate::codec::{
    self, ArmStatus, ArmStatusCode, CtrlMode, GripperCommand, GripperError, Message,
    MotionControl1, MotionMode, MotorEnable, MotorSelect, MoveMode,
};
use crate::frame::CanFrame;

/// Per-joint mapping between the model's angles and the arm's: `arm = sign * model + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// +1 or -1 per joint.
    pub sign: [f64; 6],
    pub offset_rad: [f64; 6],
}

impl Calibration {
    pub const IDENTITY: Calibration = Calibration {
        sign: [1.0; 6],
        offset_rad: [0.0; 6],
    };

    /// The arm's angle of joint `j` (0..=5) for the model's angle `model_rad`.
    pub fn to_arm(&self, j: usize, model_rad: f64) -> f64 {
        self.sign[j] * model_rad + self.offset_rad[j]
    }

    /// The model's angle of joint `j` (0..=5) for the arm's angle `arm_rad`.
    pub fn to_model(&self, j: usize, arm_rad: f64) -> f64 {
        (arm_rad - self.offset_rad[j]) * self.sign[j]
    }
}

/// What the state machine needs to know, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSettings {
    pub command_rate_hz: f64,
    pub speed_percent: u8,
    pub enable_timeout_s: f64,
    pub enable_retry_s: f64,
    pub feedback_timeout_s: f64,
    pub calibration: Calibration,
    /// J4..J6 targets, model angles, rad.
    pub hold_j456_rad: [f64; 3],
}

/// Settings that cannot drive the arm.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SettingsError {
    #[error("command rate {0} Hz must be finite and positive")]
    Rate(f64),
    #[error("speed {0} % must be in 1..=100")]
    Speed(u8),
    #[error("{name} = {value} s must be finite and positive")]
    Duration { name: &'static str, value: f64 },
    #[error(
        "joint {joint} calibration: sign {sign} must be 1 or -1 and offset {offset_rad} rad finite"
    )]
    Calibration {
        joint: usize,
        sign: f64,
        offset_rad: f64,
    },
    #[error("hold angle of J{joint} ({rad} rad) has no bus representation")]
    Hold { joint: usize, rad: f64 },
}

impl ArmSettings {
    /// From `[bridge.arm]` and `robot.arm_hold_j456_rad` of a validated configuration
    /// (feature `config`).
    #[cfg(feature = "config")]
    pub fn from_config(cfg: &shared_types::config::Config) -> Result<Self, SettingsError> {
        let a = &cfg.bridge.arm;
        Self::new(Self {
            command_rate_hz: a.command_rate_hz,
            speed_percent: a.speed_percent,
            enable_timeout_s: a.enable_timeout_s,
            enable_retry_s: a.enable_retry_s,
            feedback_timeout_s: a.feedback_timeout_s,
            calibration: Calibration {
                sign: a.joint_sign.map(f64::from),
                offset_rad: a.joint_offset_rad,
            },
            hold_j456_rad: cfg.robot.arm_hold_j456_rad,
        })
    }

    /// `settings` if they can drive the arm.
    pub fn new(settings: Self) -> Result<Self, SettingsError> {
        settings.check()?;
        Ok(settings)
    }

    fn check(&self) -> Result<(), SettingsError> {
        if !(self.command_rate_hz.is_finite() && self.command_rate_hz > 0.0) {
            return Err(SettingsError::Rate(self.command_rate_hz));
        }
        if !(1..=100).contains(&self.speed_percent) {
            return Err(SettingsError::Speed(self.speed_percent));
        }
        for (name, value) in [
            ("enable_timeout_s", self.enable_timeout_s),
            ("enable_retry_s", self.enable_retry_s),
            ("feedback_timeout_s", self.feedback_timeout_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SettingsError::Duration { name, value });
            }
        }
        for j in 0..6 {
            let (sign, offset_rad) = (self.calibration.sign[j], self.calibration.offset_rad[j]);
            if sign.abs() != 1.0 || !offset_rad.is_finite() {
                return Err(SettingsError::Calibration {
                    joint: j + 1,
                    sign,
                    offset_rad,
                });
            }
        }
        Ok(())
    }

    /// The command period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.command_rate_hz
    }
}

/// A deadline counts as reached this close before it, s: times computed in floating point
/// (`start + k * period`) must not slip a whole poll late by a rounding error.
const DEADLINE_SLACK_S: f64 = 1e-6;

/// Latched fault flags. The bridge maps them into `RobotState`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct ArmFaults(pub u32);

impl ArmFaults {
    pub const NONE: Self = Self(0);
    /// The arm reports an emergency stop (status 0x01).
    pub const EMERGENCY_STOP: Self = Self(1 << 0);
    /// A target or joint beyond its limit (status 0x04, or an angle-limit error bit).
    pub const JOINT_OVER_LIMIT: Self = Self(1 << 1);
    /// A joint's communication failed (status 0x05, or a communication error bit).
    pub const COMMUNICATION: Self = Self(1 << 2);
    /// A collision (status 0x07, or a driver's collision-protection bit).
    pub const COLLISION: Self = Self(1 << 3);
    /// Any other status than normal (no solution, singularity, brake, joint status error,
    /// over-temperature, teach modes, ...).
    pub const ARM_ERROR: Self = Self(1 << 4);
    /// A driver reports low voltage, over-temperature, over-current, a driver error or a stall.
    pub const DRIVER: Self = Self(1 << 5);
    /// A motor reports disabled while running.
    pub const MOTOR_DISABLED: Self = Self(1 << 6);
    /// The motors did not all report enabled within the enable timeout.
    pub const ENABLE_TIMEOUT: Self = Self(1 << 7);
    /// No joint feedback for longer than the feedback timeout.
    pub const FEEDBACK_TIMEOUT: Self = Self(1 << 8);

    const NAMES: [(ArmFaults, &'static str); 9] = [
        (Self::EMERGENCY_STOP, "emergency stop"),
        (Self::JOINT_OVER_LIMIT, "joint over limit"),
        (Self::COMMUNICATION, "joint communication error"),
        (Self::COLLISION, "collision"),
        (Self::ARM_ERROR, "arm error status"),
        (Self::DRIVER, "driver fault"),
        (Self::MOTOR_DISABLED, "motor disabled"),
        (Self::ENABLE_TIMEOUT, "enable timeout"),
        (Self::FEEDBACK_TIMEOUT, "no joint feedback"),
    ];

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// The names of the set flags.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES
            .into_iter()
            .filter(move |(f, _)| self.contains(*f))
            .map(|(_, n)| n)
    }

    /// The flags an arm status reports.
    pub fn from_status(s: &ArmStatus) -> Self {
        let mut f = match s.status {
            ArmStatusCode::NORMAL => Self::NONE,
            ArmStatusCode::EMERGENCY_STOP => Self::EMERGENCY_STOP,
            ArmStatusCode::TARGET_OVER_LIMIT => Self::JOINT_OVER_LIMIT,
            ArmStatusCode::JOINT_COMMUNICATION_ERROR => Self::COMMUNICATION,
            ArmStatusCode::COLLISION => Self::COLLISION,
            _ => Self::ARM_ERROR,
        };
        if s.errors.angle_limit_mask() != 0 {
            f |= Self::JOINT_OVER_LIMIT;
        }
        if s.errors.communication_error_mask() != 0 {
            f |= Self::COMMUNICATION;
        }
        f
    }
}

impl std::ops::BitOr for ArmFaults {
    type Output = Self;
    fn bitor(self, rhs: Self) -> Self {
        Self(self.0 | rhs.0)
    }
}

impl std::ops::BitOrAssign for ArmFaults {
    fn bitor_assign(&mut self, rhs: Self) {
        self.0 |= rhs.0;
    }
}

impl fmt::Display for ArmFaults {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("none");
        }
        for (i, n) in self.names().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            f.write_str(n)?;
        }
        Ok(())
    }
}

/// Where the state machine is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Idle,
    Enabling,
    Running,
    Faulted,
    Stopped,
}

/// Up to five frames to send now, in order (a mode, three joint-target and a gripper frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArmFrames {
    frames: [CanFrame; 5],
    len: usize,
}

impl ArmFrames {
    fn new() -> Self {
        // Placeholder contents past `len` are never exposed.
        let blank = codec::encode(&Message::MotionControl1(MotionControl1::resume()));
        Self {
            frames: [blank; 5],
            len: 0,
        }
    }

    fn push(&mut self, msg: &Message) {
        if self.len < self.frames.len() {
            self.frames[self.len] = codec::encode(msg);
            self.len += 1;
        }
    }

    pub fn as_slice(&self) -> &[CanFrame] {
        &self.frames[..self.len]
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// What the arm reported, in the model's angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmFeedback {
    /// Joint angles J1..J6 (model), rad, from 0x2A5..0x2A7.
    pub q_rad: [f64; 6],
    /// When each pair (J1/J2, J3/J4, J5/J6) last arrived, s (`None`: never).
    pub q_received_s: [Option<f64>; 3],
    /// Driver-reported motor speeds (0x251..0x256) with the calibration's sign, rad/s.
    pub motor_speed_radps: [f64; 6],
    /// Driver-reported motor currents, A.
    pub motor_current_a: [f64; 6],
    /// Bit `j` set when motor `j + 1` last reported enabled.
    pub enabled_mask: u8,
    /// The last arm status and when it arrived.
    pub status: Option<(ArmStatus, f64)>,
    /// The arm's own end pose (0x2A2..0x2A4, its firmware's forward kinematics in its base
    /// frame): X, Y, Z in m, RX, RY, RZ in rad; `None` until all three frames arrived.
    pub end_pose: Option<[f64; 6]>,
    /// The gripper's last feedback (0x2A8) and when it arrived.
    pub gripper: Option<(codec::GripperFeedback, f64)>,
    /// The end-pose values as they came (0.001 mm, 0.001 degree), and which frames arrived.
    end_pose_raw: [i32; 6],
    end_pose_parts: u8,
}

impl ArmFeedback {
    /// The oldest joint-angle pair's time, if every pair has arrived.
    pub fn q_oldest_s(&self) -> Option<f64> {
        self.q_received_s
            .iter()
            .try_fold(f64::INFINITY, |m, t| t.map(|t| m.min(t)))
    }
}

/// Counters of what came in and what was refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ArmCounters {
    /// PiPER feedback frames decoded.
    pub feedback_frames: u64,
    /// Frames with identifiers the codec does not know (other nodes on the bus), ignored.
    pub unknown_frames: u64,
    /// Frames with a known identifier that did not decode (short, invalid field), ignored.
    pub invalid_frames: u64,
    /// Decodable frames that do not belong on the arm's way back: commands to the arm (another
    /// controller on the bus, or an echo of our own), ignored.
    pub out_of_place_frames: u64,
    /// Commanded targets with no bus representation (non-finite, out of range), rejected.
    pub rejected_targets: u64,
    /// Command periods skipped because `poll` was called too late.
    pub late_periods: u64,
    /// Joint-target frame sets produced.
    pub target_sets: u64,
    /// Gripper commands with no bus representation, rejected.
    pub rejected_gripper_targets: u64,
    /// Gripper (0x159) frames produced.
    pub gripper_frames: u64,
    /// Motion-mode (0x151) frames produced.
    pub mode_frames: u64,
    /// Enable (0x471) frames produced.
    pub enable_frames: u64,
}

/// The PiPER arm's command state machine.
#[derive(Debug, Clone)]
pub struct Arm {
    settings: ArmSettings,
    hold_millideg: [i32; 3],
    phase: Phase,
    faults: ArmFaults,
    /// Start of the current enable sequence.
    enable_started_s: f64,
    next_enable_s: f64,
    next_command_s: f64,
    last_mode_s: f64,
    /// Low-speed feedback received since the enable sequence began, per motor.
    low_speed_since_enable: u8,
    /// Resume (0x150) to send before the next enable sequence.
    resume_pending: bool,
    /// J1..J6 targets on the bus; `None` until seeded (J1..J3 from the measurement, J4..J6
    /// at the hold angles) or commanded.
    target_millideg: Option<[i32; 6]>,
    commanded: bool,
    /// The gripper's last command, and whether it is still to be sent (a new one, or after an
    /// enable sequence).
    gripper: Option<GripperCommand>,
    gripper_pending: bool,
    /// Motors with a driver fault bit, and motors that reported disabled while running.
    driver_fault_mask: u8,
    feedback: ArmFeedback,
    counters: ArmCounters,
}

impl Arm {
    pub fn new(settings: ArmSettings) -> Result<Self, SettingsError> {
        settings.check()?;
        let mut hold_millideg = [0; 3];
        for (k, h) in hold_millideg.iter_mut().enumerate() {
            let j = 3 + k;
            let rad = settings.calibration.to_arm(j, settings.hold_j456_rad[k]);
            *h = codec::rad_to_millideg(rad)
                .map_err(|_| SettingsError::Hold { joint: j + 1, rad })?;
        }
        Ok(Self {
            settings,
            hold_millideg,
            phase: Phase::Idle,
            faults: ArmFaults::NONE,
            enable_started_s: 0.0,
            next_enable_s: 0.0,
            next_command_s: 0.0,
            last_mode_s: f64::NEG_INFINITY,
            low_speed_since_enable: 0,
            resume_pending: false,
            target_millideg: None,
            commanded: false,
            gripper: None,
            gripper_pending: false,
            driver_fault_mask: 0,
            feedback: ArmFeedback {
                q_rad: [0.0; 6],
                q_received_s: [None; 3],
                motor_speed_radps: [0.0; 6],
                motor_current_a: [0.0; 6],
                enabled_mask: 0,
                status: None,
                end_pose: None,
                gripper: None,
                end_pose_raw: [0; 6],
                end_pose_parts: 0,
            },
            counters: ArmCounters::default(),
        })
    }

    pub fn settings(&self) -> &ArmSettings {
        &self.settings
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The latched faults (empty unless [`Phase::Faulted`]).
    pub fn faults(&self) -> ArmFaults {
        self.faults
    }

    pub fn feedback(&self) -> &ArmFeedback {
        &self.feedback
    }

    pub fn counters(&self) -> &ArmCounters {
        &self.counters
    }

    /// The J1..J6 targets being sent (model angles), once running.
    pub fn target_rad(&self) -> Option<[f64; 6]> {
        let t = self.target_millideg?;
        let c = &self.settings.calibration;
        Some(std::array::from_fn(|j| {
            c.to_model(j, codec::millideg_to_rad(t[j]))
        }))
    }

    /// The gripper's last command (as sent, or to be sent), if any.
    pub fn gripper_target(&self) -> Option<&GripperCommand> {
        self.gripper.as_ref()
    }

    /// Begins the enable sequence (from `Idle` or `Stopped`).
    pub fn start(&mut self, now_s: f64) {
        if matches!(self.phase, Phase::Idle | Phase::Stopped) {
            self.begin_enabling(now_s);
        }
    }

    /// Clears the faults and enables again: a resume (0x150) first, then the enable sequence.
    /// Only from `Faulted`.
    pub fn reset(&mut self, now_s: f64) {
        if self.phase == Phase::Faulted {
            self.faults = ArmFaults::NONE;
            self.resume_pending = true;
            self.begin_enabling(now_s);
        }
    }

    /// Ends commanding. Without `disable` nothing more is sent and the arm holds its last
    /// target; with it, the returned frame disables every motor (the arm drops).
    pub fn stop(&mut self, disable: bool) -> ArmFrames {
        let mut out = ArmFrames::new();
        if disable {
            out.push(&Message::MotorEnable(MotorEnable {
                motors: MotorSelect::All,
                enable: false,
            }));
        }
        self.phase = Phase::Stopped;
        out
    }

    /// Sets the J1..J6 targets (model angles, rad) from the planner's command. Rejected (and
    /// counted, the previous targets kept) when one has no bus representation.
    pub fn command(&mut self, q_rad: [f64; 6]) -> Result<(), codec::AngleError> {
        let c = &self.settings.calibration;
        let mut t = [0; 6];
        for j in 0..6 {
            match codec::rad_to_millideg(c.to_arm(j, q_rad[j])) {
                Ok(v) => t[j] = v,
                Err(e) => {
                    self.counters.rejected_targets += 1;
                    return Err(e);
                }
            }
        }
        self.target_millideg = Some(t);
        self.commanded = true;
        Ok(())
    }

    /// Sets the gripper's target: an opening (m) and an effort (N·m), the motor enabled. Sent
    /// (0x159) with the next joint targets when it differs from the last one, and again after
    /// every enable sequence. Rejected (and counted, the previous one kept) when it has no bus
    /// representation.
    pub fn command_gripper(&mut self, width_m: f64, effort_nm: f64) -> Result<(), GripperError> {
        let command = GripperCommand::from_si(width_m, effort_nm, GripperCommand::ENABLE, false)
            .inspect_err(|_| self.counters.rejected_gripper_targets += 1)?;
        if self.gripper != Some(command) {
            self.gripper = Some(command);
            self.gripper_pending = true;
        }
        Ok(())
    }

    /// Takes in one received frame.
    pub fn on_frame(&mut self, now_s: f64, frame: &CanFrame) {
        let msg = match codec::decode(frame) {
            Ok(m) => m,
            Err(codec::DecodeError::UnknownId { .. } | codec::DecodeError::ExtendedId { .. }) => {
                self.counters.unknown_frames += 1;
                return;
            }
            Err(_) => {
                self.counters.invalid_frames += 1;
                return;
            }
        };
        let c = self.settings.calibration;
        match msg {
            Message::JointFeedback(j) => {
                let i = j.pair.first_index();
                for k in 0..2 {
                    self.feedback.q_rad[i + k] =
                        c.to_model(i + k, codec::millideg_to_rad(j.millideg[k]));
                }
                self.feedback.q_received_s[i / 2] = Some(now_s);
            }
            Message::ArmStatus(s) => {
                self.feedback.status = Some((s, now_s));
                if self.phase == Phase::Running {
                    self.latch(ArmFaults::from_status(&s));
                }
            }
            Message::MotorHighSpeed(m) => {
                let j = m.motor.index();
                self.feedback.motor_speed_radps[j] = c.sign[j] * m.speed_radps();
                self.feedback.motor_current_a[j] = m.current_a();
            }
            Message::MotorLowSpeed(m) => {
                let bit = 1u8 << m.motor.index();
                if m.status.enabled() {
                    self.feedback.enabled_mask |= bit;
                } else {
                    self.feedback.enabled_mask &= !bit;
                }
                if self.phase == Phase::Enabling {
                    self.low_speed_since_enable |= bit;
                }
                if m.status.fault() {
                    self.driver_fault_mask |= bit;
                } else {
                    self.driver_fault_mask &= !bit;
                }
                if self.phase == Phase::Running {
                    let mut f = ArmFaults::NONE;
                    if m.status.fault() {
                        f |= ArmFaults::DRIVER;
                    }
                    if m.status.collision() {
                        f |= ArmFaults::COLLISION;
                    }
                    if !m.status.enabled() {
                        f |= ArmFaults::MOTOR_DISABLED;
                    }
                    self.latch(f);
                }
            }
            Message::EndPose(e) => {
                let i = e.part.first_index();
                self.feedback.end_pose_raw[i..i + 2].copy_from_slice(&e.values);
                self.feedback.end_pose_parts |= 1 << (i / 2);
                if self.feedback.end_pose_parts == 0b111 {
                    let r = self.feedback.end_pose_raw;
                    let mm = |v: i32| f64::from(v) * 1e-6;
                    self.feedback.end_pose = Some([
                        mm(r[0]),
                        mm(r[1]),
                        mm(r[2]),
                        codec::millideg_to_rad(r[3]),
                        codec::millideg_to_rad(r[4]),
                        codec::millideg_to_rad(r[5]),
                    ]);
                }
            }
            Message::GripperFeedback(g) => {
                self.feedback.gripper = Some((g, now_s));
            }
            // Commands on the bus (another controller, or our own echoed): not feedback.
            _ => {
                self.counters.out_of_place_frames += 1;
                return;
            }
        }
        self.counters.feedback_frames += 1;
    }

    /// The frames to send at `now_s`. Call at least at the command rate.
    pub fn poll(&mut self, now_s: f64) -> ArmFrames {
        let mut out = ArmFrames::new();
        match self.phase {
            Phase::Idle | Phase::Faulted | Phase::Stopped => {}
            Phase::Enabling => self.poll_enabling(now_s, &mut out),
            Phase::Running => self.poll_running(now_s, &mut out),
        }
        out
    }

    fn begin_enabling(&mut self, now_s: f64) {
        self.phase = Phase::Enabling;
        self.enable_started_s = now_s;
        self.next_enable_s = now_s;
        self.low_speed_since_enable = 0;
        self.feedback.q_received_s = [None; 3];
        self.feedback.status = None;
        self.target_millideg = None;
        self.commanded = false;
        self.gripper_pending = self.gripper.is_some();
    }

    fn latch(&mut self, f: ArmFaults) {
        if !f.is_empty() {
            self.faults |= f;
            self.phase = Phase::Faulted;
        }
    }

    /// Every motor enabled (reported since the sequence began), status normal, all joint
    /// angles in.
    fn ready(&self) -> bool {
        let all = 0b11_1111;
        let status_ok = matches!(
            self.feedback.status,
            Some((s, t)) if t >= self.enable_started_s && ArmFaults::from_status(&s).is_empty()
        );
        self.low_speed_since_enable == all
            && self.feedback.enabled_mask == all
            && self.driver_fault_mask == 0
            && status_ok
            && self
                .feedback
                .q_received_s
                .iter()
                .all(|t| matches!(t, Some(t) if *t >= self.enable_started_s))
    }

    fn poll_enabling(&mut self, now_s: f64, out: &mut ArmFrames) {
        if self.resume_pending {
            out.push(&Message::MotionControl1(MotionControl1::resume()));
            self.resume_pending = false;
        }
        if self.ready() {
            self.phase = Phase::Running;
            if !self.commanded {
                // Hold where the arm is until the first command.
                let c = self.settings.calibration;
                let q = self.feedback.q_rad;
                let h = self.hold_millideg;
                let mut seed = [0, 0, 0, h[0], h[1], h[2]];
                for (j, s) in seed.iter_mut().take(3).enumerate() {
                    // The measurement came from millidegrees: always representable.
                    *s = codec::rad_to_millideg(c.to_arm(j, q[j])).unwrap_or(0);
                }
                self.target_millideg = Some(seed);
            }
            self.next_command_s = now_s;
            self.last_mode_s = f64::NEG_INFINITY;
            self.poll_running(now_s, out);
            return;
        }
        if now_s - self.enable_started_s >= self.settings.enable_timeout_s {
            let mut f = ArmFaults::ENABLE_TIMEOUT;
            if let Some((s, _)) = self.feedback.status {
                f |= ArmFaults::from_status(&s);
            }
            if self.driver_fault_mask != 0 {
                f |= ArmFaults::DRIVER;
            }
            self.latch(f);
            return;
        }
        if now_s >= self.next_enable_s - DEADLINE_SLACK_S {
            out.push(&Message::MotorEnable(MotorEnable {
                motors: MotorSelect::All,
                enable: true,
            }));
            self.counters.enable_frames += 1;
            self.next_enable_s += self.settings.enable_retry_s;
        }
    }

    fn poll_running(&mut self, now_s: f64, out: &mut ArmFrames) {
        match self.feedback.q_oldest_s() {
            Some(t) if now_s - t <= self.settings.feedback_timeout_s => {}
            _ => {
                self.latch(ArmFaults::FEEDBACK_TIMEOUT);
                return;
            }
        }
        if now_s < self.next_command_s - DEADLINE_SLACK_S {
            return;
        }
        let period = self.settings.period_s();
        self.next_command_s += period;
        if self.next_command_s <= now_s - DEADLINE_SLACK_S {
            // More than a period late: skip the missed ones rather than bursting.
            let missed = ((now_s - self.next_command_s) / period).floor() + 1.0;
            self.counters.late_periods += missed as u64;
            self.next_command_s += missed * period;
        }
        let mode_ok = matches!(
            self.feedback.status,
            Some((s, _)) if s.ctrl_mode == CtrlMode::CAN && s.mode_feed == MoveMode::MOVE_J
        );
        if !mode_ok && now_s - self.last_mode_s >= self.settings.enable_retry_s - DEADLINE_SLACK_S {
            out.push(&Message::MotionMode(MotionMode::move_j(
                self.settings.speed_percent,
            )));
            self.counters.mode_frames += 1;
            self.last_mode_s = now_s;
        }
        let Some(t) = self.target_millideg else {
            return;
        };
        for m in codec::joint_targets(t) {
            out.push(&m);
        }
        self.counters.target_sets += 1;
        if let Some(g) = self.gripper.filter(|_| self.gripper_pending) {
            out.push(&Message::Gripper(g));
            self.counters.gripper_frames += 1;
            self.gripper_pending = false;
        }
    }

    /// Whether a command has arrived since the current enable sequence began.
    pub fn commanded(&self) -> bool {
        self.commanded
    }
}
