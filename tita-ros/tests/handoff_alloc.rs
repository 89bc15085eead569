//! The control loop's calls on the base link allocate nothing: a counting global allocator
//! counts this thread's allocations in `feedback`, `command`, `reset` (bridge side) and
//! `set_feedback`, `inbox`, `active_command` (robot side) while both DDS threads run and exchange
//! real traffic over 127.0.0.1. The DDS threads allocate (deserialization): they are not counted.
//!
//! Run with `--nocapture` to see the counts.

use std::time::{Duration, Instant};

use shared_types::config::Config;
use tita_ros::{BaseClient, BaseCommand, EmulatedBase, FsmMode, RobotFeedback};

#[global_allocator]
static GLOBAL: tests::alloc::Counting = tests::alloc::Counting;

use tests::alloc::allocations_in as counted;

#[test]
fn loop_side_calls_do_not_allocate() {
    let mut cfg = Config::default().bridge.base;
    cfg.namespace = format!("t{}_alloc", std::process::id());
    cfg.domain_id = u16::try_from(100 + std::process::id() % 100).expect("below 232");
    cfg.loopback_only = true;
    cfg.startup_timeout_s = 600.0;
    let ready = FsmMode::new("transform_up").expect("valid");
    let mut robot = EmulatedBase::start(
        &tita_ros::RobotSettings::from_config(&cfg).expect("robot settings"),
        RobotFeedback::at_rest(ready),
    )
    .expect("robot");
    let mut client =
        BaseClient::start(&tita_ros::ClientSettings::from_config(&cfg).expect("client settings"))
            .expect("client");
    client
        .wait_until_ready(Duration::from_secs(60))
        .expect("robot seen");
    let cmd = BaseCommand {
        forward_speed_mps: 0.1,
        yaw_rate_radps: 0.0,
        body_height_m: 0.2,
    };
    let names = [
        "client.feedback",
        "client.command",
        "client.reset",
        "robot.set_feedback",
        "robot.inbox",
        "robot.active_command",
    ];
    let mut per_call = [0u64; 6];
    let mut fresh_reads = 0u64;
    let mut last_seen = None;
    // 2000 cycles at ~1 ms: hundreds of messages arrive in both directions meanwhile.
    for k in 0..2000u32 {
        let now = Instant::now();
        let (fb, n) = counted(|| *client.feedback());
        per_call[0] += n;
        if fb.joints.map(|j| j.at) != last_seen {
            fresh_reads += 1;
            last_seen = fb.joints.map(|j| j.at);
        }
        per_call[1] += counted(|| client.command(cmd, now).expect("valid")).1;
        if k % 500 == 0 {
            per_call[2] += counted(|| client.reset()).1;
        }
        let mut state = RobotFeedback::at_rest(ready);
        state.odometry.position_m[0] = f64::from(k) * 1e-3;
        per_call[3] += counted(|| robot.set_feedback(state)).1;
        per_call[4] += counted(|| robot.inbox().received).1;
        per_call[5] += counted(|| robot.active_command(now)).1;
        std::thread::sleep(Duration::from_millis(1));
    }
    for (name, n) in names.iter().zip(per_call) {
        println!("{name}: {n} allocations in 2000 cycles");
    }
    // The traffic was real: the loop saw new joint states and the robot got commands.
    assert!(fresh_reads > 10, "only {fresh_reads} new joint states seen");
    assert!(robot.inbox().received > 10);
    assert_eq!(per_call, [0; 6], "{names:?}");
}
