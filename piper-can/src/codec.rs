//! The PiPER arm's CAN messages and their frames.
//!
//! Pure functions between typed [`Message`]s and 8-byte standard frames, for every message the
//! stack sends to the arm or reads from it. The protocol (AgileX PiPER, protocol V2 of the
//! vendor's SDK): classic CAN at 1 Mbit/s, 11-bit identifiers, always 8 data bytes, multi-byte
//! fields big-endian, signed fields two's complement.
//!
//! Code fields whose value set belongs to the firmware (control mode, arm status, driver status
//! bits, ...) are newtypes over the raw byte with named constants: any byte decodes, and every
//! decoded message encodes back to the same frame. Fields with a fixed meaning for the stack
//! (motor selection and enable flag of 0x471, the e-stop action of 0x150, the speed percentage,
//! the gripper's effort range and set-zero marker) are checked: an invalid value is a
//! [`DecodeError::InvalidField`]. Reserved bytes are written as zero and ignored when read.

use serde::Serialize;

use crate::frame::CanFrame;

/// Joint angles on the bus are in 0.001 degree: this many units per radian (180000 / pi).
pub const MILLIDEG_PER_RAD: f64 = 180_000.0 / std::f64::consts::PI;

/// CAN identifiers of the messages this codec knows.
pub mod id {
    /// Motor enable / disable (to the arm).
    pub const MOTOR_ENABLE: u16 = 0x471;
    /// Motion control 1: emergency stop / resume, trajectory and drag-teach control (to the arm).
    pub const MOTION_CONTROL_1: u16 = 0x150;
    /// Motion control 2: control mode, move mode, speed percentage (to the arm).
    pub const MOTION_MODE: u16 = 0x151;
    /// Joint targets J1/J2, J3/J4, J5/J6 (to the arm).
    pub const JOINT_TARGET_12: u16 = 0x155;
    pub const JOINT_TARGET_34: u16 = 0x156;
    pub const JOINT_TARGET_56: u16 = 0x157;
    /// Gripper command (to the arm).
    pub const GRIPPER: u16 = 0x159;
    /// Arm status (from the arm).
    pub const ARM_STATUS: u16 = 0x2A1;
    /// End-pose feedback X/Y, Z/RX, RY/RZ (from the arm).
    pub const END_POSE_XY: u16 = 0x2A2;
    pub const END_POSE_ZRX: u16 = 0x2A3;
    pub const END_POSE_RYRZ: u16 = 0x2A4;
    /// Joint angle feedback J1/J2, J3/J4, J5/J6 (from the arm).
    pub const JOINT_FEEDBACK_12: u16 = 0x2A5;
    pub const JOINT_FEEDBACK_34: u16 = 0x2A6;
    pub const JOINT_FEEDBACK_56: u16 = 0x2A7;
    /// Gripper feedback: stroke, effort, status (from the arm).
    pub const GRIPPER_FEEDBACK: u16 = 0x2A8;
    /// High-speed driver feedback of motor 1 (0x251) .. motor 6 (0x256) (from the arm).
    pub const MOTOR_HIGH_SPEED_1: u16 = 0x251;
    /// Low-speed driver feedback of motor 1 (0x261) .. motor 6 (0x266) (from the arm).
    pub const MOTOR_LOW_SPEED_1: u16 = 0x261;
}

/// A frame this codec cannot turn into a [`Message`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("CAN id 0x{id:03X} is not a PiPER message this codec knows")]
    UnknownId { id: u32 },
    #[error("extended CAN id 0x{id:08X}: the PiPER uses 11-bit identifiers only")]
    ExtendedId { id: u32 },
    #[error("frame 0x{id:03X} has {len} data bytes, PiPER frames have 8")]
    ShortFrame { id: u16, len: usize },
    #[error("frame 0x{id:03X}: {field} = 0x{value:02X} is invalid (expected {expected})")]
    InvalidField {
        id: u16,
        field: &'static str,
        value: u32,
        expected: &'static str,
    },
}

/// A joint angle that has no bus representation.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum AngleError {
    #[error("joint angle {rad} rad is not finite")]
    NotFinite { rad: f64 },
    #[error("joint angle {rad} rad does not fit the bus's int32 of 0.001 degree")]
    OutOfRange { rad: f64 },
}

/// Radians to the bus unit, 0.001 degree, rounded to nearest.
pub fn rad_to_millideg(rad: f64) -> Result<i32, AngleError> {
    if !rad.is_finite() {
        return Err(AngleError::NotFinite { rad });
    }
    let units = (rad * MILLIDEG_PER_RAD).round();
    if units < f64::from(i32::MIN) || units > f64::from(i32::MAX) {
        return Err(AngleError::OutOfRange { rad });
    }
    // In range, checked above.
    Ok(units as i32)
}

/// The bus unit, 0.001 degree, to radians.
pub fn millideg_to_rad(millideg: i32) -> f64 {
    f64::from(millideg) / MILLIDEG_PER_RAD
}

/// One of the arm's six joint motors, numbered 1..=6 as on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(transparent)]
pub struct Motor(u8);

impl Motor {
    /// Motor `n`, 1..=6.
    pub fn new(n: u8) -> Option<Self> {
        (1..=6).contains(&n).then_some(Self(n))
    }

    /// Its number, 1..=6.
    pub fn number(self) -> u8 {
        self.0
    }

    /// Its zero-based joint index, 0..=5.
    pub fn index(self) -> usize {
        usize::from(self.0 - 1)
    }

    /// All six motors in order.
    pub fn all() -> impl Iterator<Item = Motor> {
        Self::ALL.into_iter()
    }

    /// All six motors in order, as an array.
    pub const ALL: [Motor; 6] = [Motor(1), Motor(2), Motor(3), Motor(4), Motor(5), Motor(6)];
}

/// Which motors a 0x471 command addresses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MotorSelect {
    One(Motor),
    /// All six (byte value 7).
    All,
}

/// 0x471: enable or disable motors. Disabling lets the arm drop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MotorEnable {
    pub motors: MotorSelect,
    pub enable: bool,
}

/// The emergency-stop byte of 0x150.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopAction {
    /// 0x00: no stop action (the frame carries trajectory or drag-teach control only).
    None,
    /// 0x01: emergency stop.
    EmergencyStop,
    /// 0x02: resume (clears the emergency stop and the arm's error state).
    Resume,
}

/// 0x150: emergency stop / resume, with the trajectory and drag-teach control bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MotionControl1 {
    pub stop: StopAction,
    /// Offline-trajectory control byte (0 = none).
    pub track_ctrl: u8,
    /// Drag-teach control byte (0 = none).
    pub drag_teach_ctrl: u8,
}

impl MotionControl1 {
    pub fn emergency_stop() -> Self {
        Self {
            stop: StopAction::EmergencyStop,
            track_ctrl: 0,
            drag_teach_ctrl: 0,
        }
    }

    pub fn resume() -> Self {
        Self {
            stop: StopAction::Resume,
            track_ctrl: 0,
            drag_teach_ctrl: 0,
        }
    }
}

/// Control mode byte (0x151 byte 0 and 0x2A1 byte 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct CtrlMode(pub u8);

impl CtrlMode {
    pub const STANDBY: Self = Self(0x00);
    pub const CAN: Self = Self(0x01);
    pub const TEACHING: Self = Self(0x02);
    pub const ETHERNET: Self = Self(0x03);
    pub const WIFI: Self = Self(0x04);
    pub const REMOTE: Self = Self(0x05);
    pub const LINKAGE_TEACHING: Self = Self(0x06);
    pub const OFFLINE_TRAJECTORY: Self = Self(0x07);
}

/// Move mode byte (0x151 byte 1 and the mode feedback, 0x2A1 byte 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct MoveMode(pub u8);

impl MoveMode {
    pub const MOVE_P: Self = Self(0x00);
    pub const MOVE_J: Self = Self(0x01);
    pub const MOVE_L: Self = Self(0x02);
    pub const MOVE_C: Self = Self(0x03);
    /// MIT mode (per-joint impedance), "MOVE M".
    pub const MOVE_M: Self = Self(0x04);
    pub const MOVE_CPV: Self = Self(0x05);
}

/// 0x151: control mode, move mode and speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MotionMode {
    pub ctrl_mode: CtrlMode,
    pub move_mode: MoveMode,
    /// Speed of the firmware's motion as a percentage of its maximum, 0..=100.
    pub speed_percent: u8,
    /// 0x00 position-velocity mode, 0xAD MIT mode.
    pub mit_mode: u8,
    /// Dwell at offline-trajectory points, s.
    pub residence_time_s: u8,
    /// Installation position (0 = unchanged, 1 upright, 2 side left, 3 side right).
    pub installation: u8,
}

impl MotionMode {
    /// Position-velocity mode byte.
    pub const POSITION_VELOCITY: u8 = 0x00;
    /// MIT mode byte.
    pub const MIT: u8 = 0xAD;

    /// CAN control, MOVE J, position-velocity mode at `speed_percent` (the stack's mode).
    pub fn move_j(speed_percent: u8) -> Self {
        Self {
            ctrl_mode: CtrlMode::CAN,
            move_mode: MoveMode::MOVE_J,
            speed_percent,
            mit_mode: Self::POSITION_VELOCITY,
            residence_time_s: 0,
            installation: 0,
        }
    }
}

/// Which pair of joints a 0x155..0x157 or 0x2A5..0x2A7 frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JointPair {
    J12,
    J34,
    J56,
}

impl JointPair {
    pub const ALL: [JointPair; 3] = [JointPair::J12, JointPair::J34, JointPair::J56];

    /// Zero-based index of the pair's first joint (0, 2, 4).
    pub fn first_index(self) -> usize {
        match self {
            JointPair::J12 => 0,
            JointPair::J34 => 2,
            JointPair::J56 => 4,
        }
    }

    fn offset(self) -> u16 {
        match self {
            JointPair::J12 => 0,
            JointPair::J34 => 1,
            JointPair::J56 => 2,
        }
    }
}

/// Two joint angles, 0.001 degree each (a 0x155..0x157 target or a 0x2A5..0x2A7 feedback).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct JointAngles {
    pub pair: JointPair,
    pub millideg: [i32; 2],
}

/// Which two of the end pose's six values a 0x2A2..0x2A4 frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum EndPosePart {
    /// 0x2A2: X, Y (0.001 mm).
    XY,
    /// 0x2A3: Z (0.001 mm), RX (0.001 degree).
    ZRx,
    /// 0x2A4: RY, RZ (0.001 degree).
    RyRz,
}

impl EndPosePart {
    pub const ALL: [Self; 3] = [Self::XY, Self::ZRx, Self::RyRz];

    /// Index of the first of the pair in X, Y, Z, RX, RY, RZ.
    pub fn first_index(self) -> usize {
        match self {
            Self::XY => 0,
            Self::ZRx => 2,
            Self::RyRz => 4,
        }
    }
}

/// 0x2A2..0x2A4: the arm's own end pose (its firmware's forward kinematics, in the arm's base
/// frame): X, Y, Z in 0.001 mm, RX, RY, RZ in 0.001 degree, two per frame, big-endian int32.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct EndPose {
    pub part: EndPosePart,
    pub values: [i32; 2],
}

/// The three end-pose frames for a pose `[X, Y, Z]` in 0.001 mm and `[RX, RY, RZ]` in 0.001
/// degree.
pub fn end_pose_frames(xyz_um: [i32; 3], rxyz_millideg: [i32; 3]) -> [Message; 3] {
    let all = [
        xyz_um[0],
        xyz_um[1],
        xyz_um[2],
        rxyz_millideg[0],
        rxyz_millideg[1],
        rxyz_millideg[2],
    ];
    EndPosePart::ALL.map(|part| {
        let i = part.first_index();
        Message::EndPose(EndPose {
            part,
            values: [all[i], all[i + 1]],
        })
    })
}

/// 0x159: gripper command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct GripperCommand {
    /// Stroke (opening), 0.001 mm.
    pub stroke_um: i32,
    /// Effort, 0.001 N·m, 0..=5000.
    pub effort_mnm: u16,
    /// 0x00 disable, 0x01 enable, 0x02 disable and clear error, 0x03 enable and clear error.
    pub code: u8,
    /// Set the current position as the gripper's zero (byte value 0xAE).
    pub set_zero: bool,
}

impl GripperCommand {
    pub const EFFORT_MAX_MNM: u16 = 5000;
    const SET_ZERO: u8 = 0xAE;
    /// Code byte: enable the gripper's motor.
    pub const ENABLE: u8 = 0x01;

    /// The command for an opening `width_m` (m) and an effort `effort_nm` (N·m) in SI units,
    /// rounded to the bus's 0.001 mm and 0.001 N·m; an error names the value that has no bus
    /// representation.
    pub fn from_si(
        width_m: f64,
        effort_nm: f64,
        code: u8,
        set_zero: bool,
    ) -> Result<Self, GripperError> {
        let stroke_um = (width_m * 1e6).round();
        if !(width_m >= 0.0 && stroke_um <= f64::from(i32::MAX)) {
            return Err(GripperError::Width { width_m });
        }
        let max_nm = f64::from(Self::EFFORT_MAX_MNM) * 1e-3;
        if !(0.0..=max_nm).contains(&effort_nm) {
            return Err(GripperError::Effort { effort_nm, max_nm });
        }
        // Both in range, checked above.
        Ok(Self {
            stroke_um: stroke_um as i32,
            effort_mnm: (effort_nm * 1e3).round() as u16,
            code,
            set_zero,
        })
    }

    /// The opening, m.
    pub fn width_m(&self) -> f64 {
        f64::from(self.stroke_um) / 1e6
    }

    /// The effort, N·m.
    pub fn effort_nm(&self) -> f64 {
        f64::from(self.effort_mnm) / 1e3
    }

    /// The code enables the motor (0x01, or 0x03 with the error cleared).
    pub fn enables(&self) -> bool {
        self.code & 0x01 != 0
    }
}

/// A gripper command value the bus cannot carry (the caller names the value).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GripperError {
    #[error("must be a finite, non-negative opening the frame can carry (up to 2147.483 m), m")]
    Width { width_m: f64 },
    #[error("must be within 0..={max_nm} N·m")]
    Effort { effort_nm: f64, max_nm: f64 },
}

/// Status byte of the gripper's feedback (0x2A8 byte 6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(transparent)]
pub struct GripperStatus(pub u8);

impl GripperStatus {
    pub const VOLTAGE_LOW: u8 = 1 << 0;
    pub const MOTOR_OVER_TEMPERATURE: u8 = 1 << 1;
    pub const DRIVER_OVER_CURRENT: u8 = 1 << 2;
    pub const DRIVER_OVER_TEMPERATURE: u8 = 1 << 3;
    pub const SENSOR_FAULT: u8 = 1 << 4;
    pub const DRIVER_ERROR: u8 = 1 << 5;
    pub const ENABLED: u8 = 1 << 6;
    /// The gripper has been zeroed (now or before).
    pub const ZEROED: u8 = 1 << 7;
    /// Every bit that reports a fault.
    pub const FAULT_BITS: u8 = 0x3F;
    /// The bits by name, in bit order.
    pub const NAMES: [(u8, &'static str); 8] = [
        (Self::VOLTAGE_LOW, "voltage_low"),
        (Self::MOTOR_OVER_TEMPERATURE, "motor_over_temperature"),
        (Self::DRIVER_OVER_CURRENT, "driver_over_current"),
        (Self::DRIVER_OVER_TEMPERATURE, "driver_over_temperature"),
        (Self::SENSOR_FAULT, "sensor_fault"),
        (Self::DRIVER_ERROR, "driver_error"),
        (Self::ENABLED, "enabled"),
        (Self::ZEROED, "zeroed"),
    ];

    pub fn enabled(self) -> bool {
        self.0 & Self::ENABLED != 0
    }

    /// Any fault bit set (voltage, temperature, current, sensor, driver error).
    pub fn fault(self) -> bool {
        self.0 & Self::FAULT_BITS != 0
    }

    /// The names of the bits set, in bit order.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES
            .into_iter()
            .filter(move |(bit, _)| self.0 & bit != 0)
            .map(|(_, name)| name)
    }
}

/// 0x2A8: the gripper's feedback.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct GripperFeedback {
    /// Stroke (opening), 0.001 mm.
    pub stroke_um: i32,
    /// Effort, 0.001 N·m (signed: the feedback reports the direction).
    pub effort_mnm: i16,
    pub status: GripperStatus,
}

impl GripperFeedback {
    /// The opening, m.
    pub fn width_m(&self) -> f64 {
        f64::from(self.stroke_um) / 1e6
    }

    /// The effort, N·m.
    pub fn effort_nm(&self) -> f64 {
        f64::from(self.effort_mnm) / 1e3
    }
}

/// Arm status byte of 0x2A1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct ArmStatusCode(pub u8);

impl ArmStatusCode {
    pub const NORMAL: Self = Self(0x00);
    pub const EMERGENCY_STOP: Self = Self(0x01);
    pub const NO_SOLUTION: Self = Self(0x02);
    pub const SINGULARITY: Self = Self(0x03);
    pub const TARGET_OVER_LIMIT: Self = Self(0x04);
    pub const JOINT_COMMUNICATION_ERROR: Self = Self(0x05);
    pub const JOINT_BRAKE_NOT_RELEASED: Self = Self(0x06);
    pub const COLLISION: Self = Self(0x07);
    pub const TEACH_DRAG_OVERSPEED: Self = Self(0x08);
    pub const JOINT_STATUS_ERROR: Self = Self(0x09);
    pub const OTHER_ERROR: Self = Self(0x0A);
    pub const TEACH_RECORD: Self = Self(0x0B);
    pub const TEACH_EXECUTION: Self = Self(0x0C);
    pub const TEACH_PAUSE: Self = Self(0x0D);
    pub const CONTROLLER_OVER_TEMPERATURE: Self = Self(0x0E);
    pub const RESISTOR_OVER_TEMPERATURE: Self = Self(0x0F);

    /// The vendor's name of the code, if it has one.
    pub fn name(self) -> Option<&'static str> {
        Some(match self.0 {
            0x00 => "normal",
            0x01 => "emergency stop",
            0x02 => "no solution",
            0x03 => "singularity",
            0x04 => "target over limit",
            0x05 => "joint communication error",
            0x06 => "joint brake not released",
            0x07 => "collision",
            0x08 => "overspeed in drag teaching",
            0x09 => "joint status error",
            0x0A => "other error",
            0x0B => "teach record",
            0x0C => "teach execution",
            0x0D => "teach pause",
            0x0E => "main controller over temperature",
            0x0F => "release resistor over temperature",
            _ => return None,
        })
    }
}

/// The u16 error bits of 0x2A1 (bytes 6-7): angle limit of J1..J6 in bits 8..13 (byte 6),
/// communication error of J1..J6 in bits 0..5 (byte 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(transparent)]
pub struct ArmErrorBits(pub u16);

impl ArmErrorBits {
    /// Joint `index` (0..=5) is beyond its angle limit.
    pub fn angle_limit(self, index: usize) -> bool {
        index < 6 && self.0 & (1 << (8 + index)) != 0
    }

    /// Joint `index` (0..=5) has a communication error.
    pub fn communication_error(self, index: usize) -> bool {
        index < 6 && self.0 & (1 << index) != 0
    }

    /// Bit `index` of the mask is set when joint `index` is beyond its angle limit.
    pub fn angle_limit_mask(self) -> u8 {
        ((self.0 >> 8) & 0x3F) as u8
    }

    /// Bit `index` of the mask is set when joint `index` has a communication error.
    pub fn communication_error_mask(self) -> u8 {
        (self.0 & 0x3F) as u8
    }
}

/// 0x2A1: arm status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ArmStatus {
    pub ctrl_mode: CtrlMode,
    pub status: ArmStatusCode,
    /// The move mode the arm runs in.
    pub mode_feed: MoveMode,
    pub teach_status: u8,
    /// 0x00 target reached, 0x01 not reached.
    pub motion_status: u8,
    pub trajectory_number: u8,
    pub errors: ArmErrorBits,
}

/// Status byte of a driver's low-speed feedback (0x261..0x266 byte 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(transparent)]
pub struct DriverStatus(pub u8);

impl DriverStatus {
    pub const VOLTAGE_LOW: u8 = 1 << 0;
    pub const MOTOR_OVER_TEMPERATURE: u8 = 1 << 1;
    pub const DRIVER_OVER_CURRENT: u8 = 1 << 2;
    pub const DRIVER_OVER_TEMPERATURE: u8 = 1 << 3;
    pub const COLLISION_PROTECTION: u8 = 1 << 4;
    pub const DRIVER_ERROR: u8 = 1 << 5;
    pub const ENABLED: u8 = 1 << 6;
    pub const STALL_PROTECTION: u8 = 1 << 7;
    /// Every bit that reports a driver fault (all but "enabled").
    pub const FAULT_BITS: u8 = !Self::ENABLED;

    pub fn enabled(self) -> bool {
        self.0 & Self::ENABLED != 0
    }

    pub fn collision(self) -> bool {
        self.0 & Self::COLLISION_PROTECTION != 0
    }

    /// Any fault bit set (voltage, temperature, current, collision, driver error, stall).
    pub fn fault(self) -> bool {
        self.0 & Self::FAULT_BITS != 0
    }
}

/// 0x251..0x256: a driver's high-speed feedback.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MotorHighSpeed {
    pub motor: Motor,
    /// Motor speed, 0.001 rad/s.
    pub speed_mradps: i16,
    /// Motor current, 0.001 A.
    pub current_ma: i16,
    /// Motor position in the driver's own raw unit (not documented reliably by the vendor; the
    /// joint angle comes from 0x2A5..0x2A7).
    pub position_raw: i32,
}

impl MotorHighSpeed {
    pub fn speed_radps(&self) -> f64 {
        f64::from(self.speed_mradps) * 1e-3
    }

    pub fn current_a(&self) -> f64 {
        f64::from(self.current_ma) * 1e-3
    }
}

/// 0x261..0x266: a driver's low-speed feedback.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MotorLowSpeed {
    pub motor: Motor,
    /// Driver supply voltage, 0.1 V.
    pub voltage_dv: u16,
    /// Driver temperature, °C.
    pub driver_temp_c: i16,
    /// Motor temperature, °C.
    pub motor_temp_c: i8,
    pub status: DriverStatus,
    /// Bus current, 0.001 A.
    pub bus_current_ma: u16,
}

impl MotorLowSpeed {
    pub fn voltage_v(&self) -> f64 {
        f64::from(self.voltage_dv) * 0.1
    }
}

/// Every PiPER message this stack sends or reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Message {
    /// 0x471, to the arm.
    MotorEnable(MotorEnable),
    /// 0x150, to the arm.
    MotionControl1(MotionControl1),
    /// 0x151, to the arm.
    MotionMode(MotionMode),
    /// 0x155..0x157, to the arm.
    JointTarget(JointAngles),
    /// 0x159, to the arm.
    Gripper(GripperCommand),
    /// 0x2A1, from the arm.
    ArmStatus(ArmStatus),
    /// 0x2A2..0x2A4, from the arm.
    EndPose(EndPose),
    /// 0x2A5..0x2A7, from the arm.
    JointFeedback(JointAngles),
    /// 0x2A8, from the arm.
    GripperFeedback(GripperFeedback),
    /// 0x251..0x256, from the arm.
    MotorHighSpeed(MotorHighSpeed),
    /// 0x261..0x266, from the arm.
    MotorLowSpeed(MotorLowSpeed),
}

impl Message {
    /// The message's CAN identifier.
    pub fn id(&self) -> u16 {
        match self {
            Message::MotorEnable(_) => id::MOTOR_ENABLE,
            Message::MotionControl1(_) => id::MOTION_CONTROL_1,
            Message::MotionMode(_) => id::MOTION_MODE,
            Message::JointTarget(j) => id::JOINT_TARGET_12 + j.pair.offset(),
            Message::Gripper(_) => id::GRIPPER,
            Message::ArmStatus(_) => id::ARM_STATUS,
            Message::EndPose(e) => id::END_POSE_XY + e.part.first_index() as u16 / 2,
            Message::JointFeedback(j) => id::JOINT_FEEDBACK_12 + j.pair.offset(),
            Message::GripperFeedback(_) => id::GRIPPER_FEEDBACK,
            Message::MotorHighSpeed(m) => id::MOTOR_HIGH_SPEED_1 + u16::from(m.motor.0 - 1),
            Message::MotorLowSpeed(m) => id::MOTOR_LOW_SPEED_1 + u16::from(m.motor.0 - 1),
        }
    }

    /// Whether the arm sends this message (feedback) rather than receives it (command).
    pub fn is_feedback(&self) -> bool {
        matches!(
            self,
            Message::ArmStatus(_)
                | Message::EndPose(_)
                | Message::JointFeedback(_)
                | Message::MotorHighSpeed(_)
                | Message::MotorLowSpeed(_)
        )
    }
}

/// The three joint-target frames for six joint angles in 0.001 degree.
pub fn joint_targets(millideg: [i32; 6]) -> [Message; 3] {
    JointPair::ALL.map(|pair| {
        let i = pair.first_index();
        Message::JointTarget(JointAngles {
            pair,
            millideg: [millideg[i], millideg[i + 1]],
        })
    })
}

/// The message's frame.
pub fn encode(msg: &Message) -> CanFrame {
    let mut d = [0u8; 8];
    match msg {
        Message::MotorEnable(m) => {
            d[0] = match m.motors {
                MotorSelect::One(motor) => motor.0,
                MotorSelect::All => 7,
            };
            d[1] = if m.enable { 0x02 } else { 0x01 };
        }
        Message::MotionControl1(m) => {
            d[0] = match m.stop {
                StopAction::None => 0x00,
                StopAction::EmergencyStop => 0x01,
                StopAction::Resume => 0x02,
            };
            d[1] = m.track_ctrl;
            d[2] = m.drag_teach_ctrl;
        }
        Message::MotionMode(m) => {
            d[..6].copy_from_slice(&[
                m.ctrl_mode.0,
                m.move_mode.0,
                m.speed_percent,
                m.mit_mode,
                m.residence_time_s,
                m.installation,
            ]);
        }
        Message::JointTarget(j) | Message::JointFeedback(j) => {
            d[..4].copy_from_slice(&j.millideg[0].to_be_bytes());
            d[4..].copy_from_slice(&j.millideg[1].to_be_bytes());
        }
        Message::EndPose(e) => {
            d[..4].copy_from_slice(&e.values[0].to_be_bytes());
            d[4..].copy_from_slice(&e.values[1].to_be_bytes());
        }
        Message::Gripper(g) => {
            d[..4].copy_from_slice(&g.stroke_um.to_be_bytes());
            d[4..6].copy_from_slice(&g.effort_mnm.to_be_bytes());
            d[6] = g.code;
            d[7] = if g.set_zero {
                GripperCommand::SET_ZERO
            } else {
                0
            };
        }
        Message::GripperFeedback(g) => {
            d[..4].copy_from_slice(&g.stroke_um.to_be_bytes());
            d[4..6].copy_from_slice(&g.effort_mnm.to_be_bytes());
            d[6] = g.status.0;
        }
        Message::ArmStatus(s) => {
            d[..6].copy_from_slice(&[
                s.ctrl_mode.0,
                s.status.0,
                s.mode_feed.0,
                s.teach_status,
                s.motion_status,
                s.trajectory_number,
            ]);
            d[6..].copy_from_slice(&s.errors.0.to_be_bytes());
        }
        Message::MotorHighSpeed(m) => {
            d[..2].copy_from_slice(&m.speed_mradps.to_be_bytes());
            d[2..4].copy_from_slice(&m.current_ma.to_be_bytes());
            d[4..].copy_from_slice(&m.position_raw.to_be_bytes());
        }
        Message::MotorLowSpeed(m) => {
            d[..2].copy_from_slice(&m.voltage_dv.to_be_bytes());
            d[2..4].copy_from_slice(&m.driver_temp_c.to_be_bytes());
            d[4..5].copy_from_slice(&m.motor_temp_c.to_be_bytes());
            d[5] = m.status.0;
            d[6..].copy_from_slice(&m.bus_current_ma.to_be_bytes());
        }
    }
    // Every id above is a constant below 0x800.
    CanFrame::standard(msg.id(), d).expect("PiPER ids are 11-bit")
}

/// The message a received frame carries.
pub fn decode(frame: &CanFrame) -> Result<Message, DecodeError> {
    if frame.is_extended() {
        return Err(DecodeError::ExtendedId { id: frame.id() });
    }
    decode_parts(frame.id(), frame.data())
}

/// The message of a standard frame with identifier `id` and data `data`.
pub fn decode_parts(id: u32, data: &[u8]) -> Result<Message, DecodeError> {
    let id16 = u16::try_from(id)
        .ok()
        .filter(|&i| known(i))
        .ok_or(DecodeError::UnknownId { id })?;
    let d: &[u8; 8] = data.try_into().map_err(|_| DecodeError::ShortFrame {
        id: id16,
        len: data.len(),
    })?;
    let invalid = |field, value: u8, expected| DecodeError::InvalidField {
        id: id16,
        field,
        value: value.into(),
        expected,
    };
    let i32_at = |i: usize| i32::from_be_bytes([d[i], d[i + 1], d[i + 2], d[i + 3]]);
    let i16_at = |i: usize| i16::from_be_bytes([d[i], d[i + 1]]);
    let u16_at = |i: usize| u16::from_be_bytes([d[i], d[i + 1]]);
    Ok(match id16 {
        id::MOTOR_ENABLE => Message::MotorEnable(MotorEnable {
            motors: match d[0] {
                7 => MotorSelect::All,
                n => MotorSelect::One(Motor::new(n).ok_or(invalid(
                    "motor",
                    n,
                    "1..=6, or 7 for all",
                ))?),
            },
            enable: match d[1] {
                0x01 => false,
                0x02 => true,
                v => return Err(invalid("enable flag", v, "0x01 disable or 0x02 enable")),
            },
        }),
        id::MOTION_CONTROL_1 => Message::MotionControl1(MotionControl1 {
            stop: match d[0] {
                0x00 => StopAction::None,
                0x01 => StopAction::EmergencyStop,
                0x02 => StopAction::Resume,
                v => {
                    return Err(invalid(
                        "emergency stop",
                        v,
                        "0x00 none, 0x01 stop or 0x02 resume",
                    ))
                }
            },
            track_ctrl: d[1],
            drag_teach_ctrl: d[2],
        }),
        id::MOTION_MODE => {
            if d[2] > 100 {
                return Err(invalid("speed percent", d[2], "0..=100"));
            }
            Message::MotionMode(MotionMode {
                ctrl_mode: CtrlMode(d[0]),
                move_mode: MoveMode(d[1]),
                speed_percent: d[2],
                mit_mode: d[3],
                residence_time_s: d[4],
                installation: d[5],
            })
        }
        id::JOINT_TARGET_12..=id::JOINT_TARGET_56 => Message::JointTarget(JointAngles {
            pair: JointPair::ALL[usize::from(id16 - id::JOINT_TARGET_12)],
            millideg: [i32_at(0), i32_at(4)],
        }),
        id::GRIPPER => {
            let effort_mnm = u16_at(4);
            if effort_mnm > GripperCommand::EFFORT_MAX_MNM {
                return Err(DecodeError::InvalidField {
                    id: id16,
                    field: "gripper effort",
                    value: effort_mnm.into(),
                    expected: "0..=5000 (0.001 N·m)",
                });
            }
            Message::Gripper(GripperCommand {
                stroke_um: i32_at(0),
                effort_mnm,
                code: d[6],
                set_zero: match d[7] {
                    0 => false,
                    GripperCommand::SET_ZERO => true,
                    v => return Err(invalid("gripper set-zero", v, "0x00 or 0xAE")),
                },
            })
        }
        id::ARM_STATUS => Message::ArmStatus(ArmStatus {
            ctrl_mode: CtrlMode(d[0]),
            status: ArmStatusCode(d[1]),
            mode_feed: MoveMode(d[2]),
            teach_status: d[3],
            motion_status: d[4],
            trajectory_number: d[5],
            errors: ArmErrorBits(u16_at(6)),
        }),
        id::END_POSE_XY..=id::END_POSE_RYRZ => Message::EndPose(EndPose {
            part: EndPosePart::ALL[usize::from(id16 - id::END_POSE_XY)],
            values: [i32_at(0), i32_at(4)],
        }),
        id::JOINT_FEEDBACK_12..=id::JOINT_FEEDBACK_56 => Message::JointFeedback(JointAngles {
            pair: JointPair::ALL[usize::from(id16 - id::JOINT_FEEDBACK_12)],
            millideg: [i32_at(0), i32_at(4)],
        }),
        id::GRIPPER_FEEDBACK => Message::GripperFeedback(GripperFeedback {
            stroke_um: i32_at(0),
            effort_mnm: i16_at(4),
            status: GripperStatus(d[6]),
        }),
        0x251..=0x256 => Message::MotorHighSpeed(MotorHighSpeed {
            motor: Motor((id16 - id::MOTOR_HIGH_SPEED_1 + 1) as u8),
            speed_mradps: i16_at(0),
            current_ma: i16_at(2),
            position_raw: i32_at(4),
        }),
        0x261..=0x266 => Message::MotorLowSpeed(MotorLowSpeed {
            motor: Motor((id16 - id::MOTOR_LOW_SPEED_1 + 1) as u8),
            voltage_dv: u16_at(0),
            driver_temp_c: i16_at(2),
            motor_temp_c: i8::from_be_bytes([d[4]]),
            status: DriverStatus(d[5]),
            bus_current_ma: u16_at(6),
        }),
        // `known` admitted only the ids above.
        other => return Err(DecodeError::UnknownId { id: other.into() }),
    })
}

/// Whether `id` is one of the codec's identifiers.
pub fn known(id: u16) -> bool {
    matches!(
        id,
        id::MOTOR_ENABLE
            | id::MOTION_CONTROL_1
            | id::MOTION_MODE
            | id::JOINT_TARGET_12..=id::JOINT_TARGET_56
            | id::GRIPPER
            | id::ARM_STATUS
            | id::END_POSE_XY..=id::END_POSE_RYRZ
            | id::JOINT_FEEDBACK_12..=id::JOINT_FEEDBACK_56
            | id::GRIPPER_FEEDBACK
            | 0x251..=0x256
            | 0x261..=0x266
    )
}

/// The data bytes of frame `id` that carry no field (written as zero, ignored when read).
pub fn reserved_mask(id: u16) -> [u8; 8] {
    match id {
        id::MOTOR_ENABLE => [0, 0, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF],
        id::MOTION_CONTROL_1 => [0, 0, 0, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF],
        id::MOTION_MODE => [0, 0, 0, 0, 0, 0, 0xFF, 0xFF],
        id::GRIPPER_FEEDBACK => [0, 0, 0, 0, 0, 0, 0, 0xFF],
        _ => [0; 8],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(id: u16, data: [u8; 8]) -> CanFrame {
        CanFrame::standard(id, data).unwrap()
    }

    #[test]
    fn worked_examples() {
        // J1 = 12.345 deg, J2 = -90 deg.
        let m = Message::JointTarget(JointAngles {
            pair: JointPair::J12,
            millideg: [12345, -90000],
        });
        assert_eq!(
            encode(&m),
            frame(0x155, [0x00, 0x00, 0x30, 0x39, 0xFF, 0xFE, 0xA0, 0x70])
        );
        // J1 = 0.5 rad, J2 = -0.3 rad.
        let t = joint_targets([
            rad_to_millideg(0.5).unwrap(),
            rad_to_millideg(-0.3).unwrap(),
            0,
            0,
            0,
            0,
        ]);
        assert_eq!(
            encode(&t[0]),
            frame(0x155, [0x00, 0x00, 0x6F, 0xE8, 0xFF, 0xFF, 0xBC, 0xDB])
        );
        assert_eq!(
            decode(&frame(
                0x2A5,
                [0x00, 0x00, 0x30, 0x39, 0xFF, 0xFE, 0xA0, 0x70]
            )),
            Ok(Message::JointFeedback(JointAngles {
                pair: JointPair::J12,
                millideg: [12345, -90000]
            }))
        );
        let enable = Message::MotorEnable(MotorEnable {
            motors: MotorSelect::All,
            enable: true,
        });
        assert_eq!(encode(&enable), frame(0x471, [7, 2, 0, 0, 0, 0, 0, 0]));
        assert_eq!(
            encode(&Message::MotionMode(MotionMode::move_j(100))),
            frame(0x151, [1, 1, 0x64, 0, 0, 0, 0, 0])
        );
        assert_eq!(
            encode(&Message::MotionControl1(MotionControl1::emergency_stop())),
            frame(0x150, [1, 0, 0, 0, 0, 0, 0, 0])
        );
    }

    #[test]
    fn status_bits() {
        let m = decode(&frame(0x2A1, [1, 4, 1, 0, 1, 0, 0b0000_0100, 0b0010_0000])).unwrap();
        let Message::ArmStatus(s) = m else {
            panic!("{m:?}")
        };
        assert_eq!(s.status, ArmStatusCode::TARGET_OVER_LIMIT);
        assert!(s.errors.angle_limit(2) && !s.errors.angle_limit(0));
        assert!(s.errors.communication_error(5) && !s.errors.communication_error(2));
        assert_eq!(s.errors.angle_limit_mask(), 0b100);
        assert_eq!(s.errors.communication_error_mask(), 0b10_0000);
        let low = decode(&frame(0x263, [0x01, 0xE0, 0, 35, 0xFE, 0x40, 0, 10])).unwrap();
        let Message::MotorLowSpeed(l) = low else {
            panic!("{low:?}")
        };
        assert_eq!(l.motor.number(), 3);
        assert!(l.status.enabled() && !l.status.fault());
        assert_eq!(l.motor_temp_c, -2);
        assert!((l.voltage_v() - 48.0).abs() < 1e-9);
    }

    #[test]
    fn bad_frames_are_errors() {
        assert_eq!(
            decode_parts(0x123, &[0; 8]),
            Err(DecodeError::UnknownId { id: 0x123 })
        );
        assert_eq!(
            decode_parts(0x10155, &[0; 8]),
            Err(DecodeError::UnknownId { id: 0x10155 })
        );
        assert_eq!(
            decode_parts(0x155, &[0; 3]),
            Err(DecodeError::ShortFrame { id: 0x155, len: 3 })
        );
        let ext = CanFrame::new(0x155, true, &[0; 8]).unwrap();
        assert!(matches!(decode(&ext), Err(DecodeError::ExtendedId { .. })));
        for (id, data, field) in [
            (0x471, [8, 2, 0, 0, 0, 0, 0, 0], "motor"),
            (0x471, [7, 3, 0, 0, 0, 0, 0, 0], "enable flag"),
            (0x150, [3, 0, 0, 0, 0, 0, 0, 0], "emergency stop"),
            (0x151, [1, 1, 101, 0, 0, 0, 0, 0], "speed percent"),
            (0x159, [0, 0, 0, 0, 0x13, 0x89, 0, 0], "gripper effort"),
            (0x159, [0, 0, 0, 0, 0, 0, 0, 1], "gripper set-zero"),
        ] {
            match decode_parts(id, &data) {
                Err(DecodeError::InvalidField { field: f, .. }) => assert_eq!(f, field),
                other => panic!("0x{id:X}: {other:?}"),
            }
        }
        let msg = decode_parts(0x155, &[1]).unwrap_err().to_string();
        assert!(
            msg.contains("0x155") && msg.contains("1 data bytes"),
            "{msg}"
        );
    }

    #[test]
    fn angle_conversion() {
        assert_eq!(rad_to_millideg(std::f64::consts::PI), Ok(180_000));
        assert_eq!(rad_to_millideg(-std::f64::consts::FRAC_PI_2), Ok(-90_000));
        assert!(matches!(
            rad_to_millideg(f64::NAN),
            Err(AngleError::NotFinite { .. })
        ));
        assert!(matches!(
            rad_to_millideg(1e6),
            Err(AngleError::OutOfRange { .. })
        ));
        assert!((millideg_to_rad(90_000) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
