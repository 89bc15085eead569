//! The arm state machine against a stand-in firmware on simulated time: enable sequence, MOVE J
//! streaming at the configured rate, faults, reset, stop, calibration.

mod support;

use piper_can::arm::{Arm, ArmFaults, ArmSettings, Calibration, Phase};
use piper_can::codec::{self, id, Message, MotorSelect, StopAction};
use piper_can::frame::CanFrame;
use shared_types::config::Config;
use support::FakeArm;

/// Simulated time in whole milliseconds, so periods are exact.
struct Sim {
    arm: Arm,
    fw: FakeArm,
    ms: u64,
    /// Every frame the arm sent, with its time in ms.
    sent: Vec<(u64, CanFrame)>,
    /// The firmware's feedback period, ms (the arm streams at ~200 Hz).
    feedback_every_ms: u64,
    feedback_on: bool,
}

impl Sim {
    fn new(settings: ArmSettings, fw: FakeArm) -> Self {
        Self {
            arm: Arm::new(settings).expect("valid settings"),
            fw,
            ms: 0,
            sent: Vec::new(),
            feedback_every_ms: 5,
            feedback_on: true,
        }
    }

    fn now_s(&self) -> f64 {
        self.ms as f64 * 1e-3
    }

    fn run_ms(&mut self, ms: u64) {
        for _ in 0..ms {
            self.ms += 1;
            self.fw.step(1e-3);
            if self.feedback_on && self.ms.is_multiple_of(self.feedback_every_ms) {
                let now = self.now_s();
                for f in self.fw.feedback() {
                    self.arm.on_frame(now, &f);
                }
            }
            let out = self.arm.poll(self.now_s());
            for f in out.as_slice() {
                self.sent.push((self.ms, *f));
                self.fw.on_frame(f);
            }
        }
    }

    fn sent_ids(&self, id: u16) -> Vec<u64> {
        self.sent
            .iter()
            .filter(|(_, f)| f.id() == u32::from(id))
            .map(|(t, _)| *t)
            .collect()
    }

    fn last_targets(&self) -> [i32; 6] {
        let mut t = [i32::MIN; 6];
        for (_, f) in &self.sent {
            if let Ok(Message::JointTarget(j)) = codec::decode(f) {
                let i = j.pair.first_index();
                t[i] = j.millideg[0];
                t[i + 1] = j.millideg[1];
            }
        }
        t
    }
}

fn settings() -> ArmSettings {
    ArmSettings::from_config(&Config::default()).expect("default settings")
}

fn start_q() -> [i32; 6] {
    [10_000, 60_000, -70_000, 5_000, -3_000, 2_000]
}

fn running_sim() -> Sim {
    let mut sim = Sim::new(settings(), FakeArm::new(start_q()));
    sim.arm.start(sim.now_s());
    sim.run_ms(100);
    assert_eq!(sim.arm.phase(), Phase::Running, "{:?}", sim.arm.faults());
    sim
}

#[test]
fn enable_sequence_then_move_j_streaming() {
    let mut fw = FakeArm::new(start_q());
    fw.enable_delay = 3; // the firmware ignores the first three enable commands
    let mut sim = Sim::new(settings(), fw);
    sim.run_ms(50);
    assert_eq!(sim.arm.phase(), Phase::Idle);
    assert!(sim.sent.is_empty(), "nothing is sent before start");

    sim.arm.start(sim.now_s());
    sim.run_ms(1000);
    assert_eq!(sim.arm.phase(), Phase::Running);
    // Enable at the first poll after start (t = 50 ms), repeated every enable_retry_s (0.1 s)
    // from the start until the motors report enabled (the fourth one enables them).
    let enables = sim.sent_ids(id::MOTOR_ENABLE);
    assert_eq!(enables, [51, 150, 250, 350]);
    for (_, f) in sim.sent.iter().filter(|(_, f)| f.id() == 0x471) {
        assert_eq!(f.data(), &[7, 2, 0, 0, 0, 0, 0, 0]);
    }
    // Then MOVE J at the configured speed, once (the status then confirms the mode).
    let modes = sim.sent_ids(id::MOTION_MODE);
    assert_eq!(modes.len(), 1, "{modes:?}");
    assert!(modes[0] > *enables.last().unwrap());
    let mode = sim.sent.iter().find(|(_, f)| f.id() == 0x151).unwrap().1;
    assert_eq!(mode.data(), &[0x01, 0x01, 100, 0x00, 0, 0, 0, 0]);
    // Targets at 200 Hz: one set of three frames every 5 ms, J1..J3 where the arm is, J4..J6 at
    // the configured hold values (0 by default).
    let t12 = sim.sent_ids(id::JOINT_TARGET_12);
    assert!(t12.len() > 100);
    assert!(t12.windows(2).all(|w| w[1] - w[0] == 5), "{t12:?}");
    assert_eq!(sim.sent_ids(id::JOINT_TARGET_34), t12);
    assert_eq!(sim.sent_ids(id::JOINT_TARGET_56), t12);
    assert!(t12[0] >= modes[0]);
    let q = start_q();
    assert_eq!(sim.last_targets(), [q[0], q[1], q[2], 0, 0, 0]);
    // The firmware stand-in took the arm to those targets; the feedback says so (model angles).
    let fb = sim.arm.feedback();
    assert!((fb.q_rad[0] - codec::millideg_to_rad(q[0])).abs() < 1e-9);
    assert!(fb.q_rad[3].abs() < 1e-9);
    assert_eq!(fb.enabled_mask, 0b11_1111);
    assert!(sim.arm.faults().is_empty());
}

#[test]
fn commands_drive_all_six_joints_and_bad_targets_are_rejected() {
    let mut sim = running_sim();
    let q = [0.5, 1.2, -1.0, 0.3, -0.4, 0.6];
    sim.arm.command(q).expect("representable");
    sim.run_ms(20);
    let t = sim.last_targets();
    assert_eq!(t, q.map(|r| codec::rad_to_millideg(r).unwrap()));
    for bad in [
        [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 1e9],
    ] {
        assert!(sim.arm.command(bad).is_err());
    }
    assert_eq!(sim.arm.counters().rejected_targets, 3);
    sim.run_ms(20);
    assert_eq!(sim.last_targets(), t, "the previous targets stay");
    sim.run_ms(2000);
    let fb = sim.arm.feedback().q_rad;
    for (j, (got, want)) in fb.iter().zip(q).enumerate() {
        assert!((got - want).abs() < 1e-4, "J{}: {fb:?}", j + 1);
    }
    assert!(sim.arm.faults().is_empty());
}

/// The gripper's command goes out once per change, after the joint targets of its period, and
/// again after an enable sequence; one the frame cannot carry is refused and counted.
#[test]
fn a_gripper_command_is_sent_once_per_change_and_after_re_enabling() {
    let mut sim = running_sim();
    let gripper_frames = |sim: &Sim| {
        sim.sent
            .iter()
            .filter_map(|(t, f)| match codec::decode(f) {
                Ok(Message::Gripper(g)) => Some((*t, g)),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    assert!(
        gripper_frames(&sim).is_empty(),
        "no gripper command before one is given"
    );
    sim.arm.command_gripper(0.035, 1.5).expect("representable");
    sim.run_ms(50);
    sim.arm.command_gripper(0.035, 1.5).expect("the same again");
    sim.run_ms(50);
    let sent = gripper_frames(&sim);
    assert_eq!(sent.len(), 1, "{sent:?}");
    let (t, g) = sent[0];
    assert_eq!(
        (g.stroke_um, g.effort_mnm, g.code, g.set_zero),
        (35_000, 1500, 0x01, false)
    );
    // In the period's burst, after its three joint-target frames.
    let burst: Vec<u32> = sim
        .sent
        .iter()
        .filter(|(at, _)| *at == t)
        .map(|(_, f)| f.id())
        .collect();
    assert_eq!(burst[burst.len() - 4..], [0x155, 0x156, 0x157, 0x159]);
    assert_eq!(sim.arm.gripper_target().map(|g| g.width_m()), Some(0.035));
    for (w, e) in [(-0.001, 1.0), (f64::NAN, 1.0), (0.02, 5.5)] {
        assert!(sim.arm.command_gripper(w, e).is_err(), "{w} {e}");
    }
    assert_eq!(sim.arm.counters().rejected_gripper_targets, 3);
    sim.arm.command_gripper(0.01, 4.0).expect("representable");
    sim.run_ms(20);
    assert_eq!(gripper_frames(&sim).len(), 2);
    assert_eq!(sim.arm.counters().gripper_frames, 2);
    // A fault and a reset: the enable sequence sends the last command again.
    sim.feedback_on = false;
    sim.run_ms(300);
    assert_eq!(sim.arm.phase(), Phase::Faulted);
    sim.feedback_on = true;
    sim.arm.reset(sim.now_s());
    sim.run_ms(500);
    assert_eq!(sim.arm.phase(), Phase::Running, "{:?}", sim.arm.faults());
    let sent = gripper_frames(&sim);
    assert_eq!(sent.len(), 3, "{sent:?}");
    assert_eq!(sent[2].1.stroke_um, 10_000);
}

#[test]
fn enable_timeout_is_a_fault_and_nothing_more_is_sent() {
    let mut fw = FakeArm::new(start_q());
    fw.refuse_enable = true;
    let mut sim = Sim::new(settings(), fw);
    sim.arm.start(sim.now_s());
    sim.run_ms(4900);
    assert_eq!(sim.arm.phase(), Phase::Enabling);
    sim.run_ms(200);
    assert_eq!(sim.arm.phase(), Phase::Faulted);
    assert!(sim.arm.faults().contains(ArmFaults::ENABLE_TIMEOUT));
    assert_eq!(sim.arm.faults().to_string(), "enable timeout");
    let n = sim.sent.len();
    assert!(sim.sent.iter().all(|(_, f)| f.id() == 0x471));
    sim.run_ms(1000);
    assert_eq!(sim.sent.len(), n, "nothing is sent while faulted");
}

#[test]
fn a_target_over_the_limit_faults_and_stops_sending() {
    let mut sim = running_sim();
    // J2's lower limit is 0 rad: the firmware reports "target over limit" with J2's bit.
    sim.arm
        .command([0.0, -0.2, -1.0, 0.0, 0.0, 0.0])
        .expect("representable");
    sim.run_ms(50);
    assert_eq!(sim.arm.phase(), Phase::Faulted);
    let f = sim.arm.faults();
    assert!(f.contains(ArmFaults::JOINT_OVER_LIMIT), "{f}");
    let (status, _) = sim.arm.feedback().status.expect("status");
    assert_eq!(status.errors.angle_limit_mask(), 0b10);
    let n = sim.sent.len();
    sim.arm
        .command([0.0, 1.0, -1.0, 0.0, 0.0, 0.0])
        .expect("representable");
    sim.run_ms(500);
    assert_eq!(sim.sent.len(), n, "nothing is sent until reset");

    // Reset: resume first, then the enable sequence again, then streaming.
    sim.arm.reset(sim.now_s());
    sim.run_ms(200);
    assert_eq!(sim.arm.phase(), Phase::Running, "{}", sim.arm.faults());
    let after: Vec<&CanFrame> = sim.sent[n..].iter().map(|(_, f)| f).collect();
    assert_eq!(
        codec::decode(after[0]),
        Ok(Message::MotionControl1(codec::MotionControl1::resume()))
    );
    assert_eq!(after[1].id(), 0x471);
    assert!(sim.arm.faults().is_empty());
}

#[test]
fn status_and_driver_errors_become_fault_flags() {
    type Inject = fn(&mut FakeArm);
    let cases: [(Inject, ArmFaults); 6] = [
        (
            |fw| fw.status = codec::ArmStatusCode::EMERGENCY_STOP,
            ArmFaults::EMERGENCY_STOP,
        ),
        (
            |fw| fw.status = codec::ArmStatusCode::COLLISION,
            ArmFaults::COLLISION,
        ),
        (
            |fw| fw.errors = codec::ArmErrorBits(1 << 4),
            ArmFaults::COMMUNICATION,
        ),
        (
            |fw| fw.status = codec::ArmStatusCode::JOINT_COMMUNICATION_ERROR,
            ArmFaults::COMMUNICATION,
        ),
        (
            |fw| fw.driver_bits = codec::DriverStatus::COLLISION_PROTECTION,
            ArmFaults::COLLISION,
        ),
        (|fw| fw.enabled[4] = false, ArmFaults::MOTOR_DISABLED),
    ];
    for (inject, expected) in cases {
        let mut sim = running_sim();
        inject(&mut sim.fw);
        sim.run_ms(20);
        assert_eq!(sim.arm.phase(), Phase::Faulted);
        assert!(
            sim.arm.faults().contains(expected),
            "{} should contain {expected}",
            sim.arm.faults()
        );
    }
}

#[test]
fn silent_feedback_is_a_fault() {
    let mut sim = running_sim();
    sim.feedback_on = false;
    sim.run_ms(90);
    assert_eq!(sim.arm.phase(), Phase::Running);
    sim.run_ms(30);
    assert_eq!(sim.arm.phase(), Phase::Faulted);
    assert_eq!(sim.arm.faults(), ArmFaults::FEEDBACK_TIMEOUT);
}

#[test]
fn mode_is_resent_only_when_the_arm_reports_another() {
    let mut sim = running_sim();
    assert_eq!(sim.sent_ids(id::MOTION_MODE).len(), 1);
    sim.run_ms(1000);
    assert_eq!(sim.sent_ids(id::MOTION_MODE).len(), 1);
    // Someone switched the arm to standby (teach pendant): MOVE J is requested again.
    sim.fw.ctrl_mode = codec::CtrlMode::STANDBY;
    sim.run_ms(50);
    assert_eq!(sim.sent_ids(id::MOTION_MODE).len(), 2);
    assert_eq!(sim.fw.ctrl_mode, codec::CtrlMode::CAN);
}

#[test]
fn stop_holds_unless_disabling_is_asked_for() {
    let mut sim = running_sim();
    let out = sim.arm.stop(false);
    assert!(out.is_empty());
    assert_eq!(sim.arm.phase(), Phase::Stopped);
    let n = sim.sent.len();
    sim.run_ms(200);
    assert_eq!(sim.sent.len(), n);
    assert!(sim.fw.enabled.iter().all(|&e| e), "the motors stay enabled");

    let mut sim = running_sim();
    sim.fw.status = codec::ArmStatusCode::COLLISION;
    sim.run_ms(10);
    assert_eq!(sim.arm.phase(), Phase::Faulted);
    let out = sim.arm.stop(true);
    assert_eq!(out.as_slice().len(), 1);
    assert_eq!(
        codec::decode(&out.as_slice()[0]),
        Ok(Message::MotorEnable(codec::MotorEnable {
            motors: MotorSelect::All,
            enable: false
        }))
    );
    assert_eq!(out.as_slice()[0].data(), &[7, 1, 0, 0, 0, 0, 0, 0]);
}

#[test]
fn calibration_maps_model_angles_to_the_arm() {
    let mut s = settings();
    s.calibration = Calibration {
        sign: [-1.0, 1.0, 1.0, 1.0, 1.0, -1.0],
        offset_rad: [0.1, 0.0, -0.05, 0.0, 0.0, 0.2],
    };
    s.hold_j456_rad = [0.3, 0.0, 0.1];
    let mut sim = Sim::new(s, FakeArm::new([100_000, 60_000, -70_000, 0, 0, 0]));
    sim.arm.start(0.0);
    sim.run_ms(100);
    assert_eq!(sim.arm.phase(), Phase::Running);
    // Model J1 = -(arm J1 - 0.1); model J3 = arm J3 + 0.05.
    let q = sim.arm.feedback().q_rad;
    assert!((q[0] + (codec::millideg_to_rad(100_000) - 0.1)).abs() < 1e-9);
    assert!((q[2] - (codec::millideg_to_rad(-70_000) + 0.05)).abs() < 1e-9);
    sim.arm.command([0.2, 1.0, -1.0, 0.3, 0.0, 0.1]).unwrap();
    sim.run_ms(10);
    let t = sim.last_targets();
    let md = |r: f64| codec::rad_to_millideg(r).unwrap();
    assert_eq!(
        t,
        [
            md(-0.2 + 0.1),
            md(1.0),
            md(-1.05),
            md(0.3),
            md(0.0),
            md(-0.1 + 0.2)
        ]
    );
    let back = sim.arm.target_rad().unwrap();
    for (b, want) in back.iter().zip([0.2, 1.0, -1.0, 0.3, 0.0, 0.1]) {
        assert!((b - want).abs() < 1e-5, "{back:?}");
    }
}

#[test]
fn foreign_and_broken_frames_are_counted_not_fatal() {
    let mut sim = running_sim();
    let now = sim.now_s();
    sim.arm
        .on_frame(now, &CanFrame::standard(0x7E0, [0; 8]).unwrap());
    sim.arm
        .on_frame(now, &CanFrame::new(0x2A5, false, &[1, 2]).unwrap());
    sim.arm
        .on_frame(now, &CanFrame::new(0x2A5, true, &[0; 8]).unwrap());
    assert_eq!(sim.arm.counters().unknown_frames, 2);
    assert_eq!(sim.arm.counters().invalid_frames, 1);
    sim.run_ms(50);
    assert_eq!(sim.arm.phase(), Phase::Running);
}

#[test]
fn e_stop_resume_frames() {
    assert_eq!(
        codec::encode(&Message::MotionControl1(codec::MotionControl1 {
            stop: StopAction::Resume,
            track_ctrl: 0,
            drag_teach_ctrl: 0
        }))
        .data(),
        &[2, 0, 0, 0, 0, 0, 0, 0]
    );
}
