//! The bridge's per-period logic on simulated time: the in-memory CAN bus with the emulated arm
//! firmware, a fake base link, a manual clock. Start-up, commands passed on (arm targets on the
//! bus at the arm's rate, base commands), the assembled state, faults and the reset.

mod support;

use piper_can::arm::{ArmFaults, Phase};
use piper_can::codec::{self, id, ArmStatusCode, Message};
use robot_side::RobotSide;
use shared_types::config::Config;
use shared_types::msg::{feedback_stream, robot_flags, RobotState};
use support::{command, home_millideg, Rig};

fn mdeg(rad: f64) -> i32 {
    codec::rad_to_millideg(rad).expect("representable")
}

/// The body height the bridge measures for the nominal stance (legs kinematics).
fn standing_body_height(rig: &Rig) -> f64 {
    rig.bridge.state().torso_position_m[2] - 0.0925
}

#[test]
fn start_up_enables_the_arm_and_reports_the_measured_pose() {
    let mut rig = Rig::new(&Config::default());
    // The base is not ready yet: the arm enables, but start-up is not over.
    for _ in 0..200 {
        rig.tick_world();
        let r = rig.bridge.startup_step().expect("step");
        assert!(!r.ready());
    }
    assert_eq!(rig.bridge.arm().phase(), Phase::Running);
    let enables = rig
        .to_arm
        .iter()
        .filter(|(_, f)| f.id() == u32::from(id::MOTOR_ENABLE))
        .count();
    assert!(enables >= 1);
    rig.start();
    let s = rig.period(None);
    // Measured: the arm where the firmware is, the torso at the stance's height.
    let home = home_millideg();
    for (q, h) in s.arm_q_rad.iter().zip(home) {
        assert!((q - codec::millideg_to_rad(h)).abs() < 1e-12);
    }
    assert!(
        (s.torso_position_m[2] - 0.371).abs() < 1e-3,
        "{:?}",
        s.torso_position_m
    );
    assert_eq!(s.flags & robot_flags::FAULTS, 0, "{:#x}", s.flags);
    // Ages: the arm's feedback is at most 5 ms old, the base's as the fake publishes.
    assert!(s.feedback_age_s[feedback_stream::ARM_JOINTS] <= 0.005 + 1e-9);
    assert!(s.feedback_age_s[feedback_stream::ODOMETRY] <= 0.010 + 1e-9);
    // No command yet: nothing is sent to the base.
    assert!(rig.bridge.base_mut().commands.is_empty());
}

#[test]
fn commands_reach_the_arm_at_its_rate_and_the_base_every_period() {
    let mut rig = Rig::new(&Config::default());
    rig.start();
    let h = standing_body_height(&rig);
    let from_ms = rig.ms;
    // J1 ramps at 0.2 rad/s for 0.5 s, the base speeds up at 0.2 m/s².
    let mut last = command(0, 0.0, 0.0, h);
    for k in 1..=500u64 {
        let t = k as f64 * 1e-3;
        last = command(k, 0.2 * t, 0.2 * t, h);
        let s = rig.period(Some(&last));
        assert_eq!(s.flags & robot_flags::FAULTS, 0);
        assert_eq!(s.last_command_seq, k);
    }
    // Targets at 200 Hz (every 5 ms), J1 following the commands, J2/J3 and the held J4..J6.
    let targets = rig.targets_since(from_ms);
    assert!(
        targets.len() >= 99 && targets.len() <= 101,
        "{}",
        targets.len()
    );
    assert!(targets.windows(2).all(|w| w[1].0 - w[0].0 == 5));
    let (_, t_last) = *targets.last().expect("targets");
    // Sent at most one arm period (5 ms) before the last command, one control period of lag.
    let lag = (t_last[0] - mdeg(last.arm_q_rad[0])).abs();
    assert!(lag <= mdeg(0.2 * 0.006), "{lag} mdeg");
    assert_eq!(&t_last[1..], &[mdeg(1.2), mdeg(-1.2), 0, 0, 0]);
    // The motion mode once, before the first targets.
    let modes: Vec<u64> = rig
        .to_arm
        .iter()
        .filter(|(_, f)| f.id() == u32::from(id::MOTION_MODE))
        .map(|(ms, _)| *ms)
        .collect();
    assert_eq!(modes.len(), 1);
    // The base got each period's forward speed and the height.
    let base = &rig.bridge.base_mut().commands;
    assert_eq!(base.len(), 500);
    let (_, c) = base.last().expect("base command");
    assert_eq!(c.forward_speed_mps, last.forward_speed_mps);
    assert_eq!(c.body_height_m, h);
    // The firmware followed: the measured J1 is near the last target.
    let s = rig.period(Some(&command(501, last.arm_q_rad[0], 0.1, h)));
    assert!(
        (s.arm_q_rad[0] - last.arm_q_rad[0]).abs() < 0.01,
        "{:?}",
        s.arm_q_rad
    );
}

#[test]
fn an_arm_error_stops_the_base_and_the_arm_until_reset() {
    let mut rig = Rig::new(&Config::default());
    rig.start();
    let h = standing_body_height(&rig);
    for k in 1..=100u64 {
        rig.period(Some(&command(k, 0.0, 0.1, h)));
    }
    rig.fw.status = ArmStatusCode::COLLISION;
    let fault_ms = rig.ms;
    let mut flagged = None;
    for k in 101..=300u64 {
        let s = rig.period(Some(&command(k, 0.0, 0.1, h)));
        if flagged.is_none() && s.flags & robot_flags::ARM_FAULT != 0 {
            flagged = Some(rig.ms);
        }
    }
    let flagged = flagged.expect("arm fault flagged");
    assert!(flagged - fault_ms <= 5, "within one feedback period");
    assert!(rig.bridge.arm().faults().contains(ArmFaults::COLLISION));
    // Nothing more reached the arm after the fault was seen.
    assert!(
        rig.to_arm.iter().all(|(ms, _)| *ms <= flagged),
        "frames after the fault"
    );
    // The base got zero twist at the held height.
    let (_, c) = *rig.bridge.base_mut().commands.last().expect("command");
    assert_eq!((c.forward_speed_mps, c.yaw_rate_radps), (0.0, 0.0));
    assert_eq!(c.body_height_m, h);

    // Reset: resume, enable again, targets flow, the flag clears.
    rig.bridge.reset();
    let reset_ms = rig.ms;
    let mut cleared = false;
    for k in 301..=600u64 {
        let s = rig.period(Some(&command(k, 0.0, 0.1, h)));
        cleared |= s.flags & robot_flags::FAULTS == 0;
    }
    assert!(cleared, "{}", rig.bridge.arm().faults());
    let resumed = rig.to_arm.iter().any(|(ms, f)| {
        *ms > reset_ms
            && matches!(codec::decode(f), Ok(Message::MotionControl1(c)) if c == codec::MotionControl1::resume())
    });
    assert!(resumed, "resume (0x150) sent after the reset");
    assert!(!rig.targets_since(reset_ms).is_empty());
    assert_eq!(rig.bridge.base_mut().resets, 1);
    let (_, c) = *rig.bridge.base_mut().commands.last().expect("command");
    assert_eq!(c.forward_speed_mps, 0.1, "the base moves again");
}

#[test]
fn stale_base_feedback_is_flagged_and_holds_the_base() {
    let mut rig = Rig::new(&Config::default());
    rig.start();
    let h = standing_body_height(&rig);
    for k in 1..=50u64 {
        rig.period(Some(&command(k, 0.0, 0.1, h)));
    }
    // Odometry stops; the limit is bridge.base.feedback_stale_s = 0.1 s.
    rig.base_streams_on[2] = false;
    let mut first_stale = None;
    let mut last = None;
    for k in 51..=250u64 {
        let s = rig.period(Some(&command(k, 0.0, 0.1, h)));
        if s.flags & robot_flags::FEEDBACK_STALE != 0 && first_stale.is_none() {
            first_stale = Some(s);
            let (_, c) = *rig.bridge.base_mut().commands.last().expect("command");
            assert_eq!(c.forward_speed_mps, 0.0, "zero twist once stale");
        }
        last = Some(s);
    }
    let s = first_stale.expect("stale flagged");
    let age = s.feedback_age_s[feedback_stream::ODOMETRY];
    assert!(age > 0.1 && age <= 0.102, "{age}");
    assert!(s.feedback_age_s[feedback_stream::IMU] <= 0.002 + 1e-9);
    let last = last.expect("states");
    assert!(last.feedback_age_s[feedback_stream::ODOMETRY] > 0.19);
    // The arm is frozen but healthy: it holds its target.
    assert_eq!(rig.bridge.arm().phase(), Phase::Running);
    // Odometry back: the flag clears (the base link's own latch is its business).
    rig.base_streams_on[2] = true;
    let s = (0..20)
        .map(|k| rig.period(Some(&command(251 + k, 0.0, 0.1, h))))
        .last()
        .expect("states");
    assert_eq!(s.flags & robot_flags::FEEDBACK_STALE, 0);
}

#[test]
fn shutdown_holds_the_arm_or_disables_it_on_request() {
    for disable in [false, true] {
        let mut rig = Rig::new(&Config::default());
        rig.start();
        let h = standing_body_height(&rig);
        rig.period(Some(&command(1, 0.0, 0.2, h)));
        let before = rig.to_arm.len();
        rig.bridge.shutdown(disable);
        rig.tick_world();
        let sent: Vec<_> = rig.to_arm[before..].iter().map(|(_, f)| *f).collect();
        if disable {
            assert_eq!(sent.len(), 1);
            assert_eq!(sent[0].id(), u32::from(id::MOTOR_ENABLE));
            assert_eq!(sent[0].data()[..2], [7, 1]);
            assert!(rig.fw.enabled.iter().all(|e| !e));
        } else {
            assert!(sent.is_empty(), "{sent:?}");
            assert!(rig.fw.enabled.iter().all(|e| *e), "the arm holds");
        }
        assert_eq!(rig.bridge.arm().phase(), Phase::Stopped);
        let (_, c) = *rig.bridge.base_mut().commands.last().expect("command");
        assert_eq!((c.forward_speed_mps, c.body_height_m), (0.0, h));
    }
}

#[test]
fn latencies_are_taken_from_the_commands_stamp_to_the_frame_and_to_the_dds_publish() {
    let mut rig = Rig::new(&Config::default());
    rig.start();
    let h = standing_body_height(&rig);
    let mut frame_latencies = Vec::new();
    let mut publish_latencies = Vec::new();
    for k in 1..=40u64 {
        let mut c = command(k, 0.001 * k as f64, 0.0, h);
        // Stamped by the planner 300 µs before this period's world time.
        let now_ns = support::epoch_ns(rig.now() + std::time::Duration::from_millis(1));
        c.header.stamp_ns = now_ns - 300_000;
        // The base link publishes every 10 ms, 2 ms after the bridge handed the command over.
        if k % 10 == 3 {
            let handed = rig.bridge.base_mut().commands.last().map(|(at, _)| *at);
            let fb = &mut rig.bridge.base_mut().feedback;
            fb.last_published_command_at = handed;
            fb.last_published = handed.map(|at| tita_ros::Stamped {
                value: tita_ros::Setpoint {
                    forward_speed_mps: 0.0,
                    yaw_rate_radps: 0.0,
                    body_height_m: h,
                    motion: true,
                },
                at: at + std::time::Duration::from_millis(2),
            });
        }
        rig.period(Some(&c));
        let l = rig.bridge.last_latency();
        frame_latencies.extend(l.command_to_frame_ns);
        publish_latencies.extend(l.command_to_dds_publish_ns);
    }
    // Targets go out every 5 ms, each in the period its command came: 300 µs old.
    assert_eq!(frame_latencies.len(), 8, "{frame_latencies:?}");
    assert!(
        frame_latencies.iter().all(|l| *l == 300_000),
        "{frame_latencies:?}"
    );
    // Each publication found once: 300 µs at hand-over plus the 2 ms wait for the publish.
    assert_eq!(publish_latencies.len(), 4, "{publish_latencies:?}");
    assert!(
        publish_latencies.iter().all(|l| *l == 2_300_000),
        "{publish_latencies:?}"
    );
}

#[test]
fn base_references_are_led_by_the_bases_response_time() {
    let cfg = Config::default();
    let lead = robot_bridge::bridge::ReferenceLead::from_config(&cfg);
    let mut c = command(1, 0.0, 0.4, 0.25);
    c.forward_accel_mps2 = 0.6;
    c.yaw_rate_radps = 0.1;
    c.yaw_accel_radps2 = -0.3;
    c.body_height_rate_mps = 0.02;
    let b = lead.base_command(&c);
    let t = cfg.bridge.base.reference_lead_s;
    assert!((b.forward_speed_mps - (0.4 + t * 0.6)).abs() < 1e-12);
    assert!((b.yaw_rate_radps - (0.1 - t * 0.3)).abs() < 1e-12);
    assert!((b.body_height_m - (0.25 + t * 0.02)).abs() < 1e-12);
    // At the top of the height range only the plan's height is sent.
    c.body_height_m = cfg.bridge.base.body_height_range_m[1];
    assert_eq!(lead.base_command(&c).body_height_m, c.body_height_m);
}

/// A command above what the TITA takes (body height 0.3 m, the top of the planner's range too)
/// is rejected and counted, not clamped on its way, and the base keeps the last height it
/// accepted.
#[test]
fn a_body_height_beyond_the_bases_range_is_rejected_not_clamped() {
    let cfg = Config::default();
    let top = cfg.bridge.base.body_height_range_m[1];
    let mut rig = Rig::new(&cfg);
    rig.start();
    let h0 = standing_body_height(&rig);
    // Up at 0.2 m/s for 150 ms: from the stance to 0.03 m above it, past the base's top.
    let mut beyond = 0;
    for k in 1..=150u64 {
        let mut c = command(k, 0.0, 0.0, h0 + 0.2e-3 * k as f64);
        c.body_height_rate_mps = 0.2;
        rig.tick_world();
        let offered = rig.bridge.offer(&c);
        if c.body_height_m > top {
            beyond += 1;
            assert!(offered.is_err(), "{} m accepted", c.body_height_m);
        } else {
            offered.expect("a height the base takes is accepted");
        }
        rig.bridge.advance().expect("advance");
    }
    assert!(beyond > 20, "the ramp must pass the top: {beyond}");
    let mut last = RobotState::default();
    rig.bridge.fill_state(&mut last);
    assert_eq!(last.commands_rejected, beyond);
    let sent = &rig.bridge.base_mut().commands;
    assert!(
        sent.iter().all(|(_, c)| c.body_height_m <= top),
        "heights sent within the range"
    );
    let (_, c) = sent.last().expect("base commands");
    assert!(
        top - c.body_height_m < 1e-3,
        "the last accepted height: {}",
        c.body_height_m
    );
}
