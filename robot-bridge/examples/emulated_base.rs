//! An emulated TITA base on this machine, for a rehearsal of `robot-bridge` without the robot:
//! it publishes the robot's joint states (the nominal stance), IMU, odometry and the fsm mode
//! `transform_up` at the configured rates on 127.0.0.1 only, and prints the LocomotionCmd it
//! receives once a second.
//!
//! ```sh
//! cargo run --release -p robot-bridge --example emulated_base -- [SECONDS] [NAMESPACE] [DOMAIN_ID]
//! robot-bridge --dry-run arm.log --loopback-only --namespace NAMESPACE --ros-domain-id DOMAIN_ID --stats
//! ```

use std::time::{Duration, Instant};

use shared_types::config::Config;
use tita_ros::feedback::JointSample;
use tita_ros::{EmulatedBase, FsmMode, RobotFeedback};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args.next().map_or(Ok(60.0), |s| s.parse())?;
    let mut cfg = Config::default().bridge.base;
    if let Some(ns) = args.next() {
        cfg.namespace = ns;
    }
    if let Some(id) = args.next() {
        cfg.domain_id = id.parse()?;
    }
    cfg.loopback_only = true;
    cfg.validate()?;
    let feedback = RobotFeedback {
        joints: JointSample {
            position_rad: [0.0, 0.8, -1.6, 0.0, 0.0, 0.8, -1.6, 0.0],
            ..JointSample::default()
        },
        ..RobotFeedback::at_rest(FsmMode::new("transform_up")?)
    };
    let mut base = EmulatedBase::start(&tita_ros::RobotSettings::from_config(&cfg)?, feedback)?;
    println!(
        "emulated base: ROS domain {}, namespace {:?}, 127.0.0.1 only, for {seconds} s",
        cfg.domain_id, cfg.namespace
    );
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < seconds {
        std::thread::sleep(Duration::from_secs(1));
        let inbox = *base.inbox();
        match inbox.newest {
            Some(c) => println!(
                "{:6.1} s: {} commands; newest v {:+.3} m/s, yaw rate {:+.3} rad/s, height {:.4} m, {}",
                start.elapsed().as_secs_f64(),
                inbox.received,
                c.value.forward_speed_mps,
                c.value.yaw_rate_radps,
                c.value.body_height_m,
                c.value.fsm_mode.as_str()
            ),
            None => println!("{:6.1} s: no command yet", start.elapsed().as_secs_f64()),
        }
    }
    Ok(())
}
