//! The emulated robot's period allocates nothing of its own: the arm's frames in, the firmware,
//! the base's rules, the fault schedule, the feedback out. Rapier allocates inside the
//! simulator's step (sim-svc's allocation test measures it: about 20 small allocations per
//! step); the whole period is counted and reported, the emulator's own parts must be zero.

use piper_can::codec::{self, JointAngles, JointPair, Message, MotorEnable, MotorSelect};
use robot_emulator::{EmulatedRobot, Injection};
use shared_types::config::Config;
use tita_model::BUILTIN_URDF;
use tita_ros::{FsmMode, ReceivedCommand};

#[global_allocator]
static GLOBAL: tests::alloc::Counting = tests::alloc::Counting;

#[test]
fn the_emulators_own_work_allocates_nothing_and_rapiers_is_reported() {
    let cfg = Config::default();
    let injections: Vec<Injection> = vec![
        "odometry-silence@1.5".parse().expect("injection"),
        "arm-over-limit:J3@1.8".parse().expect("injection"),
    ];
    let mut robot = EmulatedRobot::new(&cfg, BUILTIN_URDF, injections).expect("robot");
    let enable = codec::encode(&Message::MotorEnable(MotorEnable {
        motors: MotorSelect::All,
        enable: true,
    }));
    robot.on_frame(&enable);
    let base = robot.base_feedback();
    let cmd = ReceivedCommand {
        forward_speed_mps: 0.3,
        yaw_rate_radps: 0.2,
        body_height_m: 0.27,
        fsm_mode: FsmMode::new("transform_up").expect("mode"),
        stamp: Default::default(),
    };
    let period = |robot: &mut EmulatedRobot, k: u64| {
        if k.is_multiple_of(5) {
            let j1 = codec::rad_to_millideg(0.3 * (k as f64 * 1e-3).sin()).expect("angle");
            let f = codec::encode(&Message::JointTarget(JointAngles {
                pair: JointPair::J12,
                millideg: [j1, codec::rad_to_millideg(1.2).expect("angle")],
            }));
            robot.on_frame(&f);
        }
        let command = (k < 1200).then_some(&cmd);
        robot.step(command);
        let frames = robot.arm_feedback().map_or(0, |b| b.as_slice().len());
        let fb = robot.base_feedback();
        frames + usize::from(fb.publishing[0])
    };
    // Warm up (Rapier's first steps size its buffers).
    for k in 0..500 {
        period(&mut robot, k);
    }
    let (frames, whole) = tests::alloc::counting(|| {
        let mut frames = 0;
        for k in 500..2000 {
            frames += period(&mut robot, k);
        }
        frames
    });
    println!(
        "whole period (Rapier's step included): {:.1} allocations per period",
        whole.allocations as f64 / 1500.0
    );
    // The emulator's own parts around the step.
    let target = codec::encode(&Message::JointTarget(JointAngles {
        pair: JointPair::J34,
        millideg: [codec::rad_to_millideg(-1.2).expect("angle"), 0],
    }));
    let ((), own) = tests::alloc::counting(|| {
        for _ in 0..1500 {
            robot.on_frame(&target);
            let _ = robot.arm_feedback();
            let _ = robot.base_feedback();
        }
    });
    assert_eq!(own.allocations, 0, "frames in, feedback out: {own:?}");
    let s = robot_emulator::arm::ArmFirmwareSettings::from_config(&cfg).expect("settings");
    let mut arm = robot_emulator::arm::ArmFirmware::new(s, [0.0, 1.2, -1.2, 0.0, 0.0, 0.0])
        .expect("firmware");
    let mut fw_base = robot_emulator::base::BaseFirmware::new(
        FsmMode::new("transform_up").expect("mode"),
        0.27,
        1.5,
        3.0,
    )
    .expect("base");
    let mut schedule =
        robot_emulator::injection::Schedule::new(vec!["imu-silence@0.5".parse().expect("ok")]);
    let ((), own) = tests::alloc::counting(|| {
        for k in 0..1500u64 {
            arm.on_frame(&enable);
            arm.on_frame(&target);
            let _ = arm.step(1e-3);
            let _ = fw_base.update((k < 700).then_some(&cmd));
            let _ = schedule.next_due(k as f64 * 1e-3);
        }
    });
    assert_eq!(
        own.allocations, 0,
        "firmware, base rules, schedule: {own:?}"
    );
    assert_eq!(schedule.fired().len(), 1);
    // The periods did what they should: feedback went out, both faults fired, the silence
    // rule stopped the base.
    assert!(frames > 1500 * 2, "{frames}");
    assert_eq!(robot.injected().len(), 2);
    assert!(!robot.base_driving());
    assert_ne!(base, robot.base_feedback());
}
