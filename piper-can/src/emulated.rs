//! A minimal stand-in for the PiPER firmware's CAN side: it reads the command frames (enable,
//! resume, e-stop, motion mode, joint targets), moves its joints toward the targets at a fixed
//! speed, flags targets beyond its limits as the firmware does (status 0x04 and the joint's
//! angle-limit bit), and writes the feedback frames (0x2A1, 0x2A5..0x2A7, 0x251..0x256,
//! 0x261..0x266). No physics.
//!
//! Used by the tests of the arm state machine, by the bridge's dry run, where it answers the
//! frames that are written to a log instead of a bus, and by the emulated robot, which keeps
//! the protocol here and moves a simulated arm instead of [`EmulatedArm::step`] (it builds the
//! feedback groups from the simulated joints: [`EmulatedArm::joint_frames`] and the others).
//! Allocation-free after construction.

use crate::codec::{
    self, ArmErrorBits, ArmStatus, ArmStatusCode, CtrlMode, DriverStatus, JointAngles, Message,
    MotorHighSpeed, MotorLowSpeed, MotorSelect, MoveMode, StopAction,
};
use crate::frame::CanFrame;

/// The vendor's joint limits, 0.001 degree (J1 ±150°, J2 0..180°, J3 -170..0°, J4 ±100°,
/// J5 ±70°, J6 ±120°).
pub const LIMITS_MILLIDEG: [(i32, i32); 6] = [
    (-150_000, 150_000),
    (0, 180_000),
    (-170_000, 0),
    (-100_000, 100_000),
    (-70_000, 70_000),
    (-120_000, 120_000),
];

/// Frames of one full feedback set: status, three joint pairs, six high- and six low-speed
/// motor frames.
pub const FEEDBACK_FRAMES: usize = 16;

/// The emulated firmware's state. Fields are public so that tests can inject faults.
#[derive(Debug, Clone)]
pub struct EmulatedArm {
    pub q_millideg: [i32; 6],
    pub target_millideg: [i32; 6],
    pub enabled: [bool; 6],
    /// Enable commands to ignore before enabling (0 = enable on the first).
    pub enable_delay: u32,
    /// Never enable (a powered-down or braked arm).
    pub refuse_enable: bool,
    pub ctrl_mode: CtrlMode,
    pub move_mode: MoveMode,
    pub status: ArmStatusCode,
    pub errors: ArmErrorBits,
    /// Extra bits in every driver's low-speed status (faults to inject).
    pub driver_bits: u8,
    /// Joint speed, 0.001 degree per second.
    pub speed_millideg_per_s: f64,
    /// The MOVE J speed of the last motion-mode frame (0x151), percent of the maximum.
    pub speed_percent: u8,
}

impl EmulatedArm {
    /// An arm at `q_millideg`, motors disabled, in standby.
    pub fn new(q_millideg: [i32; 6]) -> Self {
        Self {
            q_millideg,
            target_millideg: q_millideg,
            enabled: [false; 6],
            enable_delay: 0,
            refuse_enable: false,
            ctrl_mode: CtrlMode::STANDBY,
            move_mode: MoveMode::MOVE_P,
            status: ArmStatusCode::NORMAL,
            errors: ArmErrorBits(0),
            driver_bits: 0,
            speed_millideg_per_s: 180_000.0,
            speed_percent: 100,
        }
    }

    /// Takes in one frame sent to the arm; returns the decoded message (`None`: not a PiPER
    /// frame).
    pub fn on_frame(&mut self, f: &CanFrame) -> Option<Message> {
        let m = codec::decode(f).ok()?;
        match m {
            Message::MotorEnable(e) => {
                if self.refuse_enable {
                    return Some(m);
                }
                if e.enable && self.enable_delay > 0 {
                    self.enable_delay -= 1;
                    return Some(m);
                }
                match e.motors {
                    MotorSelect::All => self.enabled = [e.enable; 6],
                    MotorSelect::One(m) => self.enabled[m.index()] = e.enable,
                }
            }
            Message::MotionControl1(c) => {
                if c.stop == StopAction::Resume {
                    self.status = ArmStatusCode::NORMAL;
                    self.errors = ArmErrorBits(0);
                } else if c.stop == StopAction::EmergencyStop {
                    self.status = ArmStatusCode::EMERGENCY_STOP;
                }
            }
            Message::MotionMode(mm) => {
                self.ctrl_mode = mm.ctrl_mode;
                self.move_mode = mm.move_mode;
                self.speed_percent = mm.speed_percent;
            }
            Message::JointTarget(j) => {
                let i = j.pair.first_index();
                for k in 0..2 {
                    let (lo, hi) = LIMITS_MILLIDEG[i + k];
                    let t = j.millideg[k];
                    if t < lo || t > hi {
                        self.status = ArmStatusCode::TARGET_OVER_LIMIT;
                        self.errors.0 |= 1 << (8 + i + k);
                    } else if self.enabled[i + k] {
                        self.target_millideg[i + k] = t;
                    }
                }
            }
            _ => {}
        }
        Some(m)
    }

    /// Moves the joints for `dt_s`.
    pub fn step(&mut self, dt_s: f64) {
        let max = (self.speed_millideg_per_s * dt_s).round() as i64;
        for j in 0..6 {
            if !self.enabled[j] {
                continue;
            }
            let d = i64::from(self.target_millideg[j]) - i64::from(self.q_millideg[j]);
            self.q_millideg[j] += d.clamp(-max, max) as i32;
        }
    }

    /// The status frame 0x2A1.
    pub fn status_frame(&self) -> CanFrame {
        codec::encode(&Message::ArmStatus(ArmStatus {
            ctrl_mode: self.ctrl_mode,
            status: self.status,
            mode_feed: self.move_mode,
            teach_status: 0,
            motion_status: u8::from(self.q_millideg != self.target_millideg),
            trajectory_number: 0,
            errors: self.errors,
        }))
    }

    /// The joint-angle frames 0x2A5..0x2A7 reporting `q_millideg`.
    pub fn joint_frames(&self, q_millideg: &[i32; 6]) -> [CanFrame; 3] {
        codec::JointPair::ALL.map(|pair| {
            let i = pair.first_index();
            codec::encode(&Message::JointFeedback(JointAngles {
                pair,
                millideg: [q_millideg[i], q_millideg[i + 1]],
            }))
        })
    }

    /// The high-speed motor frames 0x251..0x256 reporting `speed_mradps` (0.001 rad/s).
    pub fn high_speed_frames(&self, speed_mradps: &[i16; 6]) -> [CanFrame; 6] {
        codec::Motor::ALL.map(|motor| {
            codec::encode(&Message::MotorHighSpeed(MotorHighSpeed {
                motor,
                speed_mradps: speed_mradps[motor.index()],
                current_ma: 100,
                position_raw: 0,
            }))
        })
    }

    /// The low-speed motor frames 0x261..0x266 (enabled bit, injected driver bits).
    pub fn low_speed_frames(&self) -> [CanFrame; 6] {
        codec::Motor::ALL.map(|motor| {
            let enabled = if self.enabled[motor.index()] {
                DriverStatus::ENABLED
            } else {
                0
            };
            codec::encode(&Message::MotorLowSpeed(MotorLowSpeed {
                motor,
                voltage_dv: 480,
                driver_temp_c: 30,
                motor_temp_c: 30,
                status: DriverStatus(enabled | self.driver_bits),
                bus_current_ma: 200,
            }))
        })
    }

    /// One full set of feedback frames (status, joints, high- and low-speed of every motor)
    /// reporting the emulator's own joints at rest.
    pub fn feedback(&self) -> [CanFrame; FEEDBACK_FRAMES] {
        let mut out = [self.status_frame(); FEEDBACK_FRAMES];
        let groups = [
            &self.joint_frames(&self.q_millideg)[..],
            &self.high_speed_frames(&[0; 6])[..],
            &self.low_speed_frames()[..],
        ];
        for (n, f) in (1..).zip(groups.into_iter().flatten()) {
            out[n] = *f;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feedback_is_a_full_set_that_decodes() {
        let arm = EmulatedArm::new([1_000, 60_000, -60_000, 0, 0, 0]);
        let fb = arm.feedback();
        let mut ids: Vec<u32> = fb.iter().map(|f| f.id()).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), FEEDBACK_FRAMES);
        assert!(fb.iter().all(|f| codec::decode(f).is_ok()));
    }
}
