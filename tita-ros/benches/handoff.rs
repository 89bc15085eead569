//! Cost of the control loop's calls on the base link while both DDS threads exchange real
//! traffic over 127.0.0.1: reading the newest feedback, handing over a command, and on the robot
//! side handing over the state and reading the newest command.
//!
//! `cargo bench -p tita-ros --bench handoff`

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use shared_types::config::Config;
use tita_ros::{BaseClient, BaseCommand, EmulatedBase, FsmMode, RobotFeedback};

fn handoff(c: &mut Criterion) {
    let mut cfg = Config::default().bridge.base;
    cfg.namespace = format!("bench{}", std::process::id());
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
    let mut g = c.benchmark_group("handoff");
    // The newest feedback snapshot, copied out.
    g.bench_function("client_feedback", |b| {
        b.iter(|| std::hint::black_box(*client.feedback()))
    });
    g.bench_function("client_command", |b| {
        b.iter(|| client.command(std::hint::black_box(cmd), Instant::now()))
    });
    let state = RobotFeedback::at_rest(ready);
    g.bench_function("robot_set_feedback", |b| {
        b.iter(|| robot.set_feedback(std::hint::black_box(state)))
    });
    g.bench_function("robot_active_command", |b| {
        b.iter(|| std::hint::black_box(robot.active_command(Instant::now())))
    });
    g.finish();
    let fb = *client.feedback();
    println!(
        "link while benchmarking: {} commands published, received {:?}",
        fb.stats.commands_published, fb.stats.received
    );
}

criterion_group!(benches, handoff);
criterion_main!(benches);
