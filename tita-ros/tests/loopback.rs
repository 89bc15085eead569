//! Base client and emulated base in one process, over real DDS (RustDDS) restricted to
//! 127.0.0.1. Each test uses its own namespace (and domain), so parallel runs on one machine
//! never see each other's topics.
//!
//! Discovery takes a variable time: every wait below polls until the data is seen, with a
//! generous deadline that only bounds a failure.

use std::time::{Duration, Instant};

use shared_types::config::{BaseLinkConfig, Config};
use tita_ros::attitude::quaternion_from_roll_pitch_yaw;
use tita_ros::feedback::{ImuSample, JointSample, OdometrySample};
use tita_ros::{
    BaseClient, BaseCommand, BaseFault, BasePhase, EmulatedBase, FsmMode, RobotFeedback, Stream,
};

const DISCOVERY_LIMIT: Duration = Duration::from_secs(60);

/// A configuration private to this test: unique namespace, a domain of its own, loopback only.
fn private_config(tag: &str) -> BaseLinkConfig {
    let mut cfg = Config::default().bridge.base;
    let pid = std::process::id();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    cfg.namespace = format!("t{pid}_{nanos}_{tag}");
    cfg.domain_id = u16::try_from(100 + pid % 100).expect("below 232");
    cfg.loopback_only = true;
    // Discovery time varies by machine: never let the start-up timeout decide a test.
    cfg.startup_timeout_s = 600.0;
    cfg
}

/// The emulated robot and the bridge's client on `cfg`, the robot publishing `state`.
fn start_pair(cfg: &BaseLinkConfig, state: RobotFeedback) -> (EmulatedBase, BaseClient) {
    let robot = EmulatedBase::start(
        &tita_ros::RobotSettings::from_config(cfg).expect("robot settings"),
        state,
    )
    .expect("emulated base starts");
    let client =
        BaseClient::start(&tita_ros::ClientSettings::from_config(cfg).expect("client settings"))
            .expect("client starts");
    (robot, client)
}

fn mode(name: &str) -> FsmMode {
    FsmMode::new(name).expect("valid fsm mode")
}

fn robot_state() -> RobotFeedback {
    RobotFeedback {
        joints: JointSample {
            position_rad: [0.0, 0.8, -1.6, 12.5, 0.0, 0.8, -1.6, -3.25],
            velocity_radps: [0.0, 0.1, -0.2, 4.0, 0.0, 0.1, -0.2, 4.0],
            effort_nm: [1.0, 2.0, 3.0, 4.0, -1.0, -2.0, -3.0, -4.0],
            ..JointSample::default()
        },
        imu: ImuSample {
            orientation_xyzw: quaternion_from_roll_pitch_yaw(0.002, -0.001, 0.4),
            angular_velocity_radps: [0.01, -0.02, 0.3],
            linear_acceleration_mps2: [0.1, 0.0, 9.8],
            ..ImuSample::default()
        },
        odometry: OdometrySample {
            position_m: [1.25, -0.5, 0.0],
            orientation_xyzw: quaternion_from_roll_pitch_yaw(0.0, 0.0, 0.4),
            linear_velocity_mps: [0.3, 0.0, 0.0],
            angular_velocity_radps: [0.0, 0.0, 0.3],
            ..OdometrySample::default()
        },
        ..RobotFeedback::at_rest(mode("transform_up"))
    }
}

/// Polls `f` every millisecond until it returns `Some`, or panics with `what` at the limit.
fn eventually<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(start.elapsed() < DISCOVERY_LIMIT, "timed out: {what}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Keeps commanding `cmd` (as a 1 kHz control loop would, at a coarser pace) until `until`.
fn drive_until<T>(
    client: &mut BaseClient,
    cmd: BaseCommand,
    what: &str,
    mut until: impl FnMut(&mut BaseClient) -> Option<T>,
) -> T {
    eventually(what, || {
        client.command(cmd, Instant::now()).expect("valid command");
        until(client)
    })
}

const CMD: BaseCommand = BaseCommand {
    forward_speed_mps: 0.4,
    yaw_rate_radps: -0.25,
    body_height_m: 0.22,
};

#[test]
fn client_and_emulated_base_exchange_commands_and_feedback() {
    let cfg = private_config("exchange");
    let state = robot_state();
    let (mut robot, mut client) = start_pair(&cfg, state);

    // Start-up: every stream arrives with the robot's values, then the phase is Ready.
    client
        .wait_until_ready(DISCOVERY_LIMIT)
        .expect("robot seen with a ready fsm mode");
    let fb = *client.feedback();
    let joints = fb.joints.expect("joint states").value;
    assert_eq!(joints.position_rad, state.joints.position_rad);
    assert_eq!(joints.velocity_radps, state.joints.velocity_radps);
    assert_eq!(joints.effort_nm, state.joints.effort_nm);
    let imu = fb.imu.expect("imu").value;
    assert!((imu.roll_rad - 0.002).abs() < 1e-12, "{}", imu.roll_rad);
    assert!((imu.pitch_rad + 0.001).abs() < 1e-12, "{}", imu.pitch_rad);
    assert_eq!(imu.angular_velocity_radps, state.imu.angular_velocity_radps);
    let odom = fb.odometry.expect("odometry").value;
    assert_eq!(odom.position_m, state.odometry.position_m);
    assert!((odom.yaw_rad - 0.4).abs() < 1e-12);
    assert_eq!(fb.fsm_mode.expect("fsm mode").value, mode("transform_up"));
    let now = Instant::now();
    for s in Stream::ALL {
        assert!(fb.age(s, now).is_some(), "{s} never received");
    }
    assert_eq!(fb.stats.rejected, [0; 4]);

    // The command reaches the robot with its values and the configured fsm mode.
    let got = drive_until(&mut client, CMD, "command at the robot", |_| {
        robot
            .inbox()
            .newest
            .filter(|c| c.value.forward_speed_mps == CMD.forward_speed_mps)
    });
    assert_eq!(got.value.yaw_rate_radps, CMD.yaw_rate_radps);
    assert_eq!(got.value.body_height_m, CMD.body_height_m);
    assert_eq!(got.value.fsm_mode, mode("transform_up"));
    assert!(robot.active_command(Instant::now()).is_some());
    assert_eq!(robot.inbox().rejected, 0);

    // Feedback changes travel too (the newest value wins).
    let mut moved = state;
    moved.odometry.position_m = [2.0, -0.5, 0.0];
    robot.set_feedback(moved);
    drive_until(&mut client, CMD, "updated odometry", |c| {
        c.feedback()
            .odometry
            .filter(|o| o.value.position_m[0] == 2.0)
    });

    // The bridge falls silent: the robot's silence rule stops it.
    drop(client);
    eventually("robot notices the silence", || {
        robot.active_command(Instant::now()).is_none().then_some(())
    });
    assert!(robot.silence(Instant::now()).expect("had commands") >= Duration::from_millis(200));
}

#[test]
fn no_motion_before_a_ready_fsm_mode() {
    let cfg = private_config("startup");
    let mut robot = EmulatedBase::start(
        &tita_ros::RobotSettings::from_config(&cfg).expect("robot settings"),
        RobotFeedback::at_rest(mode("passive")),
    )
    .expect("emulated base starts");
    let mut client =
        BaseClient::start(&tita_ros::ClientSettings::from_config(&cfg).expect("client settings"))
            .expect("client starts");
    // All feedback arrives, but the robot reports a mode that is not ready.
    let fb = drive_until(&mut client, CMD, "all feedback", |c| {
        let fb = *c.feedback();
        Stream::ALL
            .iter()
            .all(|&s| fb.received_at(s).is_some())
            .then_some(fb)
    });
    assert_eq!(fb.fsm_mode.expect("fsm mode").value, mode("passive"));
    // Keep commanding for a while: the phase stays WaitingForRobot and nothing is published
    // (never any command to hold, so not even a hold).
    let until = Instant::now() + Duration::from_millis(500);
    while Instant::now() < until {
        client.command(CMD, Instant::now()).expect("valid command");
        std::thread::sleep(Duration::from_millis(1));
    }
    let fb = *client.feedback();
    assert_eq!(fb.phase, BasePhase::WaitingForRobot);
    assert_eq!(fb.stats.commands_published, 0);
    assert_eq!(robot.inbox().received, 0);

    // The robot stands up: motion goes out.
    robot.set_feedback(RobotFeedback::at_rest(mode("transform_up")));
    drive_until(&mut client, CMD, "command after ready", |_| {
        robot.inbox().newest.map(|c| c.value)
    });
    assert_eq!(client.feedback().phase, BasePhase::Ready);
}

#[test]
fn stale_odometry_faults_zeroes_the_twist_and_holds_until_reset() {
    let cfg = private_config("stale");
    let state = robot_state();
    let (mut robot, mut client) = start_pair(&cfg, state);
    client
        .wait_until_ready(DISCOVERY_LIMIT)
        .expect("robot seen with a ready fsm mode");
    drive_until(&mut client, CMD, "motion at the robot", |_| {
        robot
            .inbox()
            .newest
            .filter(|c| c.value.forward_speed_mps == CMD.forward_speed_mps)
    });

    // Odometry stops; the other streams go on.
    let mut silent = state;
    silent.publishing[Stream::Odometry.index()] = false;
    robot.set_feedback(silent);
    let phase = drive_until(&mut client, CMD, "stale fault", |c| {
        let p = c.feedback().phase;
        matches!(p, BasePhase::Fault(_)).then_some(p)
    });
    assert_eq!(phase, BasePhase::Fault(BaseFault::Stale(Stream::Odometry)));
    // The robot receives zero twist at the held height, although the loop still commands motion.
    let hold = drive_until(&mut client, CMD, "hold at the robot", |_| {
        robot
            .inbox()
            .newest
            .filter(|c| c.value.forward_speed_mps == 0.0)
    });
    assert_eq!(hold.value.yaw_rate_radps, 0.0);
    assert_eq!(hold.value.body_height_m, CMD.body_height_m);
    let fb = *client.feedback();
    assert!(!fb.last_published.expect("published").value.motion);
    assert!(
        fb.age(Stream::Odometry, Instant::now())
            .expect("had odometry")
            > Duration::from_millis(100)
    );

    // Odometry returns: the fault stays latched until the loop resets it.
    robot.set_feedback(state);
    drive_until(&mut client, CMD, "odometry back", |c| {
        c.feedback()
            .age(Stream::Odometry, Instant::now())
            .filter(|a| *a < Duration::from_millis(50))
    });
    assert!(matches!(client.feedback().phase, BasePhase::Fault(_)));
    client.reset();
    drive_until(&mut client, CMD, "motion after reset", |_| {
        robot
            .inbox()
            .newest
            .filter(|c| c.value.forward_speed_mps == CMD.forward_speed_mps)
    });
    assert_eq!(client.feedback().phase, BasePhase::Ready);
}

#[test]
fn commands_the_robot_would_refuse_are_rejected_and_counted() {
    let cfg = private_config("reject");
    let mut client =
        BaseClient::start(&tita_ros::ClientSettings::from_config(&cfg).expect("client settings"))
            .expect("client starts");
    let now = Instant::now();
    for bad in [
        BaseCommand {
            forward_speed_mps: f64::NAN,
            ..CMD
        },
        BaseCommand {
            forward_speed_mps: 3.5,
            ..CMD
        },
        BaseCommand {
            body_height_m: 0.371,
            ..CMD
        },
    ] {
        assert!(client.command(bad, now).is_err(), "{bad:?}");
    }
    assert_eq!(client.rejected_commands(), 3);
}

/// Feedback samples with invalid content (a NaN joint angle, a non-unit IMU quaternion) are
/// counted as rejected, apart from the valid traffic, and the last valid values stay in force.
#[test]
fn malformed_feedback_samples_are_counted_and_ignored() {
    let cfg = private_config("malformed");
    let state = robot_state();
    let (mut robot, mut client) = start_pair(&cfg, state);
    client
        .wait_until_ready(DISCOVERY_LIMIT)
        .expect("robot seen with a ready fsm mode");
    let valid = client.feedback().joints.expect("joint states").value;
    let mut bad = state;
    bad.joints.position_rad[1] = f64::NAN;
    bad.imu.orientation_xyzw = [0.0; 4];
    robot.set_feedback(bad);
    let stats = drive_until(&mut client, CMD, "rejected samples counted", |c| {
        let s = c.feedback().stats;
        (s.rejected[Stream::JointStates.index()] >= 10 && s.rejected[Stream::Imu.index()] >= 10)
            .then_some(s)
    });
    // The odometry and fsm mode samples stayed valid and kept coming.
    assert_eq!(stats.rejected[Stream::Odometry.index()], 0);
    assert_eq!(stats.rejected[Stream::FsmMode.index()], 0);
    let fb = client.feedback();
    assert_eq!(
        fb.joints.expect("joint states").value.position_rad,
        valid.position_rad
    );
}
