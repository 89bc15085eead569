//! The PiPER arm's firmware as the emulated robot plays it: the CAN protocol (enable, motion
//! mode, resume, e-stop, joint targets, the limit check) is `piper_can`'s [`EmulatedArm`]; this
//! module adds the motion of MOVE J position mode on the simulated arm and the feedback frames
//! at the arm's rates, reporting the simulated joints.
//!
//! MOVE J here: each joint's setpoint follows the newest target through a critically damped
//! second-order smoother (`bridge.arm.robot_smoothing_hz`), its speed capped at
//! `speed_percent` of the firmware's joint speed limit; the arm's servos (the simulator's)
//! track the setpoint with its velocity and acceleration as feed-forward. Targets streamed at
//! `bridge.arm.command_rate_hz` thus become a smooth motion, whatever their timing jitter (a
//! late frame, a burst), at a lag of `2 / (2π f)` on a ramp (21 ms at 15 Hz). The vendor does
//! not document the firmware's own interpolation; this is the emulator's choice, and its lag
//! is part of what a run through the emulated robot measures.
//!
//! Pure: frames and times in, references and frames out; allocation-free.

use nalgebra::Isometry3;
use piper_can::arm::Calibration;
use piper_can::codec::{
    self, ArmErrorBits, ArmStatusCode, GripperCommand, GripperFeedback, GripperStatus, Message,
};
use piper_can::emulated::EmulatedArm;
use piper_can::frame::CanFrame;
use shared_types::contract::GripperTarget;
use shared_types::N_ARM;
use sim_svc::arm::JointRef;

/// Frames of the largest feedback burst: status, 3 end-pose and 3 joint frames, the gripper's,
/// 6 high- and 6 low-speed.
pub const MAX_FEEDBACK_FRAMES: usize = 20;

/// What the emulated firmware needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmFirmwareSettings {
    /// Arm angle = sign · model angle + offset (`[bridge.arm]`).
    pub calibration: Calibration,
    /// Joint speed at 100 % MOVE J speed, rad/s (`bridge.arm.robot_max_joint_speed_radps`).
    pub max_joint_speed_radps: f64,
    /// Natural frequency of the setpoint smoother, Hz (`bridge.arm.robot_smoothing_hz`).
    pub smoothing_hz: f64,
    /// Control periods between feedback sets (status, joints, high-speed motor frames) and
    /// between low-speed motor frames.
    pub feedback_every: u64,
    pub motor_state_every: u64,
}

impl ArmFirmwareSettings {
    /// From a validated configuration.
    pub fn from_config(cfg: &shared_types::config::Config) -> Result<Self, ArmFirmwareError> {
        let a = &cfg.bridge.arm;
        let every = |hz: f64| ((1.0 / (hz * cfg.timing.dt_s)).round() as u64).max(1);
        let calibration = piper_can::arm::ArmSettings::from_config(cfg)
            .map_err(ArmFirmwareError::Settings)?
            .calibration;
        Ok(Self {
            calibration,
            max_joint_speed_radps: a.robot_max_joint_speed_radps,
            smoothing_hz: a.robot_smoothing_hz,
            feedback_every: every(a.robot_feedback_rate_hz),
            motor_state_every: every(a.robot_motor_state_rate_hz),
        })
    }
}

/// Why the firmware cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum ArmFirmwareError {
    #[error("[bridge.arm] settings")]
    Settings(#[source] piper_can::arm::SettingsError),
    #[error("joint J{joint} at {rad} rad has no bus representation")]
    Angle { joint: usize, rad: f64 },
}

/// The end-pose frames (0x2A2..0x2A4) of a flange pose: X, Y, Z in 0.001 mm; RX, RY, RZ the
/// rotation's roll, pitch and yaw (fixed axes X, Y, Z) in 0.001 degree.
fn end_pose_messages(flange: &Isometry3<f64>) -> [Message; 3] {
    let um = |m: f64| {
        (m * 1e6)
            .round()
            .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    };
    let t = flange.translation.vector;
    let (roll, pitch, yaw) = flange.rotation.euler_angles();
    // Angles within ±π always fit the bus range.
    let md = |a: f64| codec::rad_to_millideg(a).unwrap_or(0);
    codec::end_pose_frames([um(t.x), um(t.y), um(t.z)], [md(roll), md(pitch), md(yaw)])
}

/// Frames due in one period (a fixed-capacity batch: no allocation).
#[derive(Debug, Clone, Copy)]
pub struct FeedbackBatch {
    frames: [CanFrame; MAX_FEEDBACK_FRAMES],
    len: usize,
}

impl FeedbackBatch {
    fn new(filler: CanFrame) -> Self {
        Self {
            frames: [filler; MAX_FEEDBACK_FRAMES],
            len: 0,
        }
    }

    fn extend(&mut self, frames: &[CanFrame]) {
        for f in frames {
            if self.len < MAX_FEEDBACK_FRAMES {
                self.frames[self.len] = *f;
                self.len += 1;
            }
        }
    }

    pub fn as_slice(&self) -> &[CanFrame] {
        &self.frames[..self.len]
    }

    /// The batch that comes out of `pass`, which is handed this batch's frames and writes the
    /// frames that go out instead (a lossy, delaying bus) into a batch's room, returning how
    /// many.
    pub fn passed_through(&self, pass: impl FnOnce(&[CanFrame], &mut [CanFrame]) -> usize) -> Self {
        let mut out = *self;
        out.len = pass(self.as_slice(), &mut out.frames).min(MAX_FEEDBACK_FRAMES);
        out
    }
}

/// Counters of the firmware.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FirmwareCounters {
    pub frames_received: u64,
    /// Frames that were no PiPER command.
    pub frames_ignored: u64,
    pub targets_received: u64,
    /// Target frames with a joint beyond its limit (status 0x04 "target over limit").
    pub targets_over_limit: u64,
    /// Gripper commands (0x159) taken.
    pub gripper_commands_received: u64,
    pub frames_sent: u64,
}

/// The emulated PiPER firmware.
#[derive(Debug, Clone)]
pub struct ArmFirmware {
    protocol: EmulatedArm,
    settings: ArmFirmwareSettings,
    /// The MOVE J setpoint, model angles, rad, and its velocity, rad/s.
    setpoint_rad: [f64; N_ARM],
    setpoint_radps: [f64; N_ARM],
    /// The gripper's last command (0x159), `None` before the first.
    gripper: Option<GripperCommand>,
    periods: u64,
    counters: FirmwareCounters,
}

impl ArmFirmware {
    /// The firmware of an arm standing at `q_model_rad`, motors disabled, in standby.
    pub fn new(
        settings: ArmFirmwareSettings,
        q_model_rad: [f64; N_ARM],
    ) -> Result<Self, ArmFirmwareError> {
        let mut q = [0; N_ARM];
        for (j, v) in q.iter_mut().enumerate() {
            *v = to_millideg(&settings.calibration, j, q_model_rad[j])?;
        }
        Ok(Self {
            protocol: EmulatedArm::new(q),
            settings,
            setpoint_rad: q_model_rad,
            setpoint_radps: [0.0; N_ARM],
            gripper: None,
            periods: 0,
            counters: FirmwareCounters::default(),
        })
    }

    /// The protocol state (enable, status, error bits), read-only.
    pub fn protocol(&self) -> &EmulatedArm {
        &self.protocol
    }

    pub fn counters(&self) -> FirmwareCounters {
        self.counters
    }

    /// Whether the firmware moves: every motor enabled and no error status.
    pub fn moving_allowed(&self) -> bool {
        self.protocol.enabled.iter().all(|e| *e) && self.protocol.status == ArmStatusCode::NORMAL
    }

    /// Takes in one frame sent to the arm.
    pub fn on_frame(&mut self, frame: &CanFrame) {
        self.counters.frames_received += 1;
        let before = self.protocol.errors;
        match self.protocol.on_frame(frame) {
            Some(Message::JointTarget(_)) => {
                self.counters.targets_received += 1;
                if self.protocol.errors != before {
                    self.counters.targets_over_limit += 1;
                }
            }
            Some(Message::Gripper(g)) => {
                self.counters.gripper_commands_received += 1;
                self.gripper = Some(g);
            }
            Some(_) => {}
            None => self.counters.frames_ignored += 1,
        }
    }

    fn cap_radps(&self) -> f64 {
        self.settings.max_joint_speed_radps * f64::from(self.protocol.speed_percent.clamp(1, 100))
            / 100.0
    }

    /// Joint `j`'s target, model angle, rad.
    fn target_rad(&self, j: usize) -> f64 {
        let arm = codec::millideg_to_rad(self.protocol.target_millideg[j]);
        self.settings.calibration.to_model(j, arm)
    }

    /// What the gripper is driven to: the last command's opening and effort while it enables
    /// the motor, a limp gripper (no effort) after a disabling one; `None` before any.
    pub fn gripper_target(&self) -> Option<GripperTarget> {
        self.gripper.map(|g| GripperTarget {
            width_m: g.width_m(),
            effort_nm: if g.enables() { g.effort_nm() } else { 0.0 },
        })
    }

    /// Injects the firmware's reaction to a target beyond joint `j`'s limit (status 0x04 and
    /// the joint's angle-limit bit): what the arm reports if its limits are narrower than the
    /// planner's.
    pub fn inject_over_limit(&mut self, j: usize) {
        self.protocol.status = ArmStatusCode::TARGET_OVER_LIMIT;
        self.protocol.errors = ArmErrorBits(self.protocol.errors.0 | 1 << (8 + j.min(5)));
    }

    /// Advances the setpoints by `dt_s` and returns the servos' references. A disabled or
    /// faulted arm holds its setpoint.
    pub fn step(&mut self, dt_s: f64) -> [JointRef; N_ARM] {
        let moving = self.moving_allowed();
        let w = 2.0 * std::f64::consts::PI * self.settings.smoothing_hz;
        let cap = self.cap_radps();
        std::array::from_fn(|j| {
            let mut qdd = 0.0;
            if moving {
                let gap = self.target_rad(j) - self.setpoint_rad[j];
                qdd = w * w * gap - 2.0 * w * self.setpoint_radps[j];
                let qd = (self.setpoint_radps[j] + qdd * dt_s).clamp(-cap, cap);
                qdd = (qd - self.setpoint_radps[j]) / dt_s;
                self.setpoint_radps[j] = qd;
                self.setpoint_rad[j] += qd * dt_s;
            } else {
                self.setpoint_radps[j] = 0.0;
            }
            JointRef {
                q_rad: self.setpoint_rad[j],
                qd_radps: self.setpoint_radps[j],
                qdd_radps2: qdd,
            }
        })
    }

    /// The feedback frames due this period, reporting the measured joints (model angles and
    /// speeds) and the flange's pose in the arm's base frame (`flange`, from the model's
    /// forward kinematics, as the firmware computes its own), quantised as the bus carries
    /// them (0.001 degree, 0.001 rad/s, 0.001 mm).
    pub fn feedback(
        &mut self,
        q_model_rad: &[f64; N_ARM],
        qd_radps: &[f64; N_ARM],
        flange: &Isometry3<f64>,
        gripper: &GripperMeasured,
    ) -> FeedbackBatch {
        let end_pose = end_pose_messages(flange);
        let s = &self.settings;
        let mut q = [0; N_ARM];
        let mut speed = [0i16; N_ARM];
        for j in 0..N_ARM {
            // Out of the bus range only if the physics blew up; report the range's end.
            let arm = s.calibration.to_arm(j, q_model_rad[j]);
            q[j] =
                codec::rad_to_millideg(arm).unwrap_or(if arm > 0.0 { i32::MAX } else { i32::MIN });
            let sign = s.calibration.to_arm(j, 1.0) - s.calibration.to_arm(j, 0.0);
            speed[j] = (qd_radps[j] * sign * 1e3)
                .round()
                .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
        }
        self.protocol.q_millideg = q;
        let mut batch = FeedbackBatch::new(self.protocol.status_frame());
        if self.periods.is_multiple_of(s.feedback_every) {
            batch.extend(&[self.protocol.status_frame()]);
            batch.extend(&end_pose.map(|m| codec::encode(&m)));
            batch.extend(&self.protocol.joint_frames(&q));
            batch.extend(&[self.gripper_frame(gripper)]);
            batch.extend(&self.protocol.high_speed_frames(&speed));
        }
        if self.periods.is_multiple_of(s.motor_state_every) {
            batch.extend(&self.protocol.low_speed_frames());
        }
        self.periods += 1;
        self.counters.frames_sent += batch.len as u64;
        batch
    }
}

/// What the simulated gripper measures, for its feedback frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GripperMeasured {
    /// Opening, m.
    pub width_m: f64,
    /// Effort, positive closing, N m.
    pub effort_nm: f64,
}

impl ArmFirmware {
    /// The gripper's feedback (0x2A8): the measured opening in 0.001 mm and effort in
    /// 0.001 N·m (saturated at the fields' ranges), enabled once a command enabled it, zeroed
    /// (the emulated gripper's zero is its closed stop).
    fn gripper_frame(&self, g: &GripperMeasured) -> CanFrame {
        let mut status = GripperStatus::ZEROED;
        if self.gripper.is_some_and(|c| c.enables()) {
            status |= GripperStatus::ENABLED;
        }
        let stroke_um = (g.width_m * 1e6)
            .round()
            .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        let effort_mnm = (g.effort_nm * 1e3)
            .round()
            .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
        codec::encode(&Message::GripperFeedback(GripperFeedback {
            stroke_um,
            effort_mnm,
            status: GripperStatus(status),
        }))
    }
}

fn to_millideg(c: &Calibration, j: usize, model_rad: f64) -> Result<i32, ArmFirmwareError> {
    codec::rad_to_millideg(c.to_arm(j, model_rad)).map_err(|_| ArmFirmwareError::Angle {
        joint: j + 1,
        rad: model_rad,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use piper_can::codec::{JointAngles, JointPair, MotorEnable, MotorSelect};
    use shared_types::config::Config;

    fn firmware() -> ArmFirmware {
        let cfg = Config::default();
        let s = ArmFirmwareSettings::from_config(&cfg).expect("settings");
        ArmFirmware::new(s, [0.0, 1.2, -1.2, 0.0, 0.0, 0.0]).expect("firmware")
    }

    fn enable(fw: &mut ArmFirmware) {
        let f = codec::encode(&Message::MotorEnable(MotorEnable {
            motors: MotorSelect::All,
            enable: true,
        }));
        fw.on_frame(&f);
    }

    fn target(fw: &mut ArmFirmware, j1_rad: f64) {
        let f = codec::encode(&Message::JointTarget(JointAngles {
            pair: JointPair::J12,
            millideg: [
                codec::rad_to_millideg(j1_rad).expect("angle"),
                codec::rad_to_millideg(1.2).expect("angle"),
            ],
        }));
        fw.on_frame(&f);
    }

    #[test]
    fn a_streamed_ramp_is_followed_smoothly_at_the_smoothers_lag() {
        let mut fw = firmware();
        enable(&mut fw);
        let dt = 0.001;
        // J1 ramps at 0.5 rad/s; targets every 5 ms.
        let mut qd = Vec::new();
        let mut last = 0.0;
        for k in 0..400 {
            let t = k as f64 * dt;
            if k % 5 == 0 {
                target(&mut fw, 0.5 * t);
            }
            let r = fw.step(dt);
            last = r[0].q_rad;
            if k > 150 {
                qd.push(r[0].qd_radps);
            }
        }
        // Behind the ramp (0.5 * 0.399 at the last step) by the smoother's 2 / ω (10.6 ms of
        // travel at 15 Hz) plus the half interval the targets are held for.
        let lag = 0.5 * 0.399 - last;
        let w = 2.0 * std::f64::consts::PI * 15.0;
        let want = 0.5 * (2.0 / w + 0.0025);
        assert!(
            (lag - want).abs() < 0.3 * want,
            "lag {lag}, expected about {want}"
        );
        // Never stopping in between: the setpoint's speed stays near the ramp's.
        assert!(qd.iter().all(|v| (0.45..=0.55).contains(v)), "{qd:?}");
    }

    #[test]
    fn a_late_target_followed_by_a_prompt_one_does_not_make_the_arm_lunge() {
        let mut fw = firmware();
        enable(&mut fw);
        let dt = 0.001;
        let mut peak = 0.0f64;
        for k in 0..400 {
            let t = k as f64 * dt;
            // Every 5 ms, but the target due at 200 ms comes 4 ms late, right before the next.
            let due = k % 5 == 0 && k != 200;
            if due || k == 204 {
                target(&mut fw, 0.5 * t);
            }
            let r = fw.step(dt);
            if k > 20 {
                peak = peak.max(r[0].qd_radps.abs());
            }
        }
        assert!(
            peak < 1.0,
            "setpoint speed peaked at {peak} rad/s on a 0.5 rad/s ramp"
        );
    }

    #[test]
    fn a_jump_is_capped_at_the_speed_limit() {
        let mut fw = firmware();
        enable(&mut fw);
        target(&mut fw, 1.0);
        let mut peak = 0.0f64;
        let mut q = 0.0;
        for _ in 0..1000 {
            let r = fw.step(0.001);
            peak = peak.max(r[0].qd_radps);
            q = r[0].q_rad;
        }
        assert!((peak - 3.0).abs() < 1e-12, "{peak}");
        assert!((q - 1.0).abs() < 1e-4, "{q}");
    }

    #[test]
    fn a_disabled_or_faulted_arm_holds_and_an_over_limit_target_is_flagged() {
        let mut fw = firmware();
        target(&mut fw, 0.3);
        assert_eq!(fw.step(0.001)[0].q_rad, 0.0, "disabled: no motion");
        enable(&mut fw);
        // J1 beyond its ±150°.
        target(&mut fw, 2.7);
        assert_eq!(fw.counters().targets_over_limit, 1);
        assert_eq!(fw.protocol().status, ArmStatusCode::TARGET_OVER_LIMIT);
        assert!(!fw.moving_allowed());
        assert_eq!(fw.step(0.001)[0].qd_radps, 0.0);
    }

    /// A gripper command (0x159) becomes the simulated gripper's target; a disabling one
    /// leaves the gripper limp; its feedback says enabled once a command enabled it.
    #[test]
    fn a_gripper_command_sets_the_gripper_target_and_its_feedback_says_enabled() {
        let mut fw = firmware();
        assert_eq!(fw.gripper_target(), None);
        let command = |code: u8| {
            codec::encode(&Message::Gripper(
                GripperCommand::from_si(0.04, 2.0, code, false).expect("representable"),
            ))
        };
        fw.on_frame(&command(GripperCommand::ENABLE));
        assert_eq!(
            fw.gripper_target(),
            Some(GripperTarget {
                width_m: 0.04,
                effort_nm: 2.0
            })
        );
        let frame = fw.gripper_frame(&GripperMeasured::default());
        let Ok(Message::GripperFeedback(g)) = codec::decode(&frame) else {
            panic!("a gripper feedback frame");
        };
        assert_eq!(g.status.0, GripperStatus::ZEROED | GripperStatus::ENABLED);
        fw.on_frame(&command(0x00));
        assert_eq!(fw.gripper_target().map(|t| t.effort_nm), Some(0.0));
        assert_eq!(fw.counters().gripper_commands_received, 2);
    }

    #[test]
    fn feedback_comes_at_the_configured_rates_and_reports_the_measured_joints() {
        let mut fw = firmware();
        let q = [0.1, 1.0, -1.1, 0.0, 0.2, 0.0];
        let mut ids = std::collections::BTreeMap::<u32, u32>::new();
        let mut joints = None;
        let mut z_rx = None;
        let mut gripper = None;
        let measured = GripperMeasured {
            width_m: 0.0321,
            effort_nm: 1.25,
        };
        for _ in 0..1000 {
            let flange = Isometry3::translation(0.05613, 0.0, 0.21327);
            for f in fw
                .feedback(&q, &[0.25, 0.0, 0.0, 0.0, 0.0, 0.0], &flange, &measured)
                .as_slice()
            {
                *ids.entry(f.id()).or_default() += 1;
                match codec::decode(f) {
                    Ok(Message::JointFeedback(j)) if j.pair == JointPair::J12 => {
                        joints = Some(j.millideg);
                    }
                    Ok(Message::EndPose(e)) if e.part == codec::EndPosePart::ZRx => {
                        z_rx = Some(e.values);
                    }
                    Ok(Message::GripperFeedback(g)) => gripper = Some(g),
                    _ => {}
                }
            }
        }
        // 1 s at 1 kHz: 200 status, end-pose, joint, gripper and high-speed sets, 40 low-speed
        // sets: 3040 frames/s, the vendor's figure.
        assert_eq!(ids[&0x2A1], 200);
        assert_eq!(ids[&0x2A2], 200);
        assert_eq!(ids[&0x2A5], 200);
        assert_eq!(ids[&0x2A8], 200);
        assert_eq!(ids[&0x251], 200);
        assert_eq!(ids[&0x261], 40);
        assert_eq!(ids.values().sum::<u32>(), 3040);
        // The gripper as measured, not yet enabled (no 0x159 came).
        let g = gripper.expect("gripper frames");
        assert_eq!((g.stroke_um, g.effort_mnm), (32_100, 1250));
        assert_eq!(g.status.0, GripperStatus::ZEROED);
        let j = joints.expect("joint frames");
        assert_eq!(j, [5730, 57296], "0.1 and 1.0 rad in 0.001 degree");
        assert_eq!(z_rx, Some([213_270, 0]), "Z 213.27 mm, RX 0");
    }
}
