//! `robot-emulator`: the simulated TITA-PiPER behind the robot's own interfaces.
//!
//! Wiring only: the configuration and the command line, the arm's CAN transport (cannelloni
//! UDP), the base's DDS side (`tita_ros::EmulatedBase`), the signals, and the real-time loop
//! running the [`robot_emulator::EmulatedRobot`] on absolute deadlines of the control period.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Parser;
use piper_can::transport::udp::UdpCan;
use piper_can::transport::CanTransport;
use robot_emulator::garbage::{self, BusGarbage};
use robot_emulator::{EmulatedRobot, Injection};
use shared_types::config::Config;
use tita_ipc::{monotonic_ns, sleep_until_ns};
use tita_ros::EmulatedBase;
use tracing::{info, warn};

#[derive(Debug, Parser)]
#[command(
    name = "robot-emulator",
    version,
    about = "The simulated TITA-PiPER behind the robot's own interfaces: the base's ROS 2 \
             topics and the arm's CAN frames (for rehearsing robot-bridge)",
    long_about = "The simulated TITA-PiPER (Rapier, with the robot's onboard control) behind \
        the real robot's own interfaces, in place of the robot for robot-bridge: the TITA \
        base's ROS 2 topics (LocomotionCmd in; joint states, IMU, odometry and the fsm mode out \
        at [bridge.base]'s robot_* rates) and the PiPER arm's CAN frames over UDP in \
        cannelloni's format (enable, motion mode and MOVE J targets in; status, joint angles \
        and motor feedback out at [bridge.arm]'s robot_* rates). Real time only.\n\n\
        The base stops (zero twist) after bridge.base.robot_command_silence_s without a \
        command; the arm holds its last target. After a fall the base reports the fsm mode \
        \"idle\" and the emulator exits non-zero.\n\n\
        Pair it with: robot-bridge --can-udp PEER,LOCAL --loopback-only (the same namespace and \
        ROS domain id)."
)]
struct Cli {
    /// Configuration file overlaid on the built-in defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The arm's frames over UDP in cannelloni's format: bind LOCAL, talk to PEER (the bridge's
    /// `--can-udp`, mirrored).
    #[arg(long, value_name = "LOCAL,PEER", value_parser = robot_side::cli::udp_pair)]
    can_udp: (SocketAddr, SocketAddr),
    /// ROS 2 domain id (default: bridge.base.domain_id).
    #[arg(long, value_name = "ID")]
    ros_domain_id: Option<u16>,
    /// The base's ROS namespace, without slashes (default: bridge.base.namespace).
    #[arg(long, value_name = "NS")]
    namespace: Option<String>,
    /// DDS discovery and traffic on 127.0.0.1 only (default: bridge.base.loopback_only).
    #[arg(long)]
    loopback_only: bool,
    /// Stop after this much time, s (default: until SIGINT / SIGTERM).
    #[arg(long, value_name = "S", value_parser = robot_side::cli::positive_seconds)]
    duration: Option<f64>,
    /// Inject a fault at a time on the robot's clock: KIND@SECONDS with KIND one of
    /// arm-over-limit[:J1..J6], arm-feedback-silence, joint-states-silence, imu-silence,
    /// odometry-silence, can-garbage (repeatable).
    #[arg(long, value_name = "KIND@S")]
    inject: Vec<Injection>,
    /// Write the emulator's report (periods, late wake-ups, frames, commands, stops, a fall,
    /// the injected faults) to FILE as JSON on exit.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    robot_side::cli::main("robot-emulator", "info,rustdds=error", || run(Cli::parse()))
}

/// What the emulator reports on exit.
#[derive(Debug, serde::Serialize)]
struct Report {
    periods: u64,
    time_s: f64,
    late_wakes: u64,
    can_frames_received: u64,
    can_frames_sent: u64,
    can_send_failures: u64,
    /// Junk datagrams sent on the arm's link (`--inject can-garbage@S`).
    can_garbage_sent: u64,
    arm_targets_received: u64,
    arm_targets_over_limit: u64,
    /// Gripper commands (0x159) the emulated arm took.
    gripper_commands_received: u64,
    locomotion_cmds_received: u64,
    locomotion_cmds_rejected: u64,
    base_commanded_periods: u64,
    base_silence_stops: u64,
    fell_at_s: Option<f64>,
    injected: Vec<String>,
    /// The newest LocomotionCmd received (forward speed, yaw rate, body height).
    last_locomotion_cmd: Option<[f64; 3]>,
    /// The simulated robot at the end (ground truth): torso position, forward speed along the
    /// heading, arm joints.
    final_torso_position_m: [f64; 3],
    final_forward_speed_mps: f64,
    final_arm_q_rad: [f64; 6],
    /// Base feedback samples lost on DDS on purpose (`emulator.dds_sample_loss`).
    dds_samples_lost: u64,
    /// The tool point's true position at the end, m (what the bridge reports is seen through
    /// the drifting odometry).
    final_tcp_position_m: [f64; 3],
    /// What the robot's imperfections (`[emulator]`) did: frames lost, the bus's delay, the
    /// odometry's error at the end.
    imperfections: robot_emulator::imperfections::ImperfectionReport,
}

/// Seed of the `can-garbage` junk (the same junk every run).
const GARBAGE_SEED: u64 = 0x7174_a0a0;

fn run(cli: Cli) -> Result<()> {
    let mut cfg = Config::load(cli.config.as_deref())?;
    let b = &mut cfg.bridge.base;
    if let Some(id) = cli.ros_domain_id {
        b.domain_id = id;
    }
    if let Some(ns) = &cli.namespace {
        b.namespace = ns.clone();
    }
    b.loopback_only |= cli.loopback_only;
    cfg.validate()
        .context("configuration with the command-line options")?;
    let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
    let mut robot =
        EmulatedRobot::new(&cfg, &urdf, cli.inject.clone()).context("building the robot")?;
    let (local, peer) = cli.can_udp;
    let mut can = UdpCan::connect(local, peer).context("--can-udp")?;
    let b = &cfg.bridge.base;
    let mut base = tita_ros::RobotSettings::from_config(b)
        .map(|s| tita_ros::RobotSettings {
            sample_loss: cfg.emulator.dds_sample_loss,
            loss_seed: cfg.emulator.seed,
            ..s
        })
        .and_then(|s| EmulatedBase::start(&s, robot.base_feedback()))
        .context("starting the base's DDS side")?;
    let stop = robot_side::service::stop_on_signals()?;
    info!(
        %local, %peer,
        ros_domain = b.domain_id,
        namespace = %b.namespace,
        loopback_only = b.loopback_only,
        injections = cli.inject.len(),
        "robot-emulator running"
    );

    let dt_ns = (cfg.timing.dt_s * 1e9).round() as u64;
    let mut next_ns = monotonic_ns() + dt_ns;
    let (mut periods, mut late_wakes, mut send_failures) = (0u64, 0u64, 0u64);
    let mut junk = BusGarbage::new(GARBAGE_SEED);
    let mut junk_buf = [0u8; garbage::DATAGRAM_MAX];
    let mut driving = false;
    let mut failure = None;
    while !stop.load(Ordering::Relaxed) {
        if cli.duration.is_some_and(|d| robot.time_s() >= d) {
            break;
        }
        sleep_until_ns(next_ns);
        let now_ns = monotonic_ns();
        next_ns = if now_ns > next_ns + dt_ns {
            // Do not catch up a burst of missed periods: restart the grid.
            late_wakes += 1;
            now_ns + dt_ns
        } else {
            next_ns + dt_ns
        };
        for _ in 0..256 {
            match can.try_recv().context("receiving CAN frames")? {
                Some(f) => robot.on_frame(&f),
                None => break,
            }
        }
        let command = base.active_command(Instant::now());
        if let Some(i) = robot.step(command.as_ref()) {
            warn!(fault = %i.kind, at_s = robot.time_s(), "fault injected");
        }
        if robot.bus_garbage_due() {
            for _ in 0..garbage::PER_PERIOD {
                let (_, n) = junk.next_datagram(&mut junk_buf);
                if can.send_raw(&junk_buf[..n]).is_err() {
                    send_failures += 1;
                }
            }
        }
        if let Some(batch) = robot.arm_feedback() {
            for f in batch.as_slice() {
                if can.send(f).is_err() {
                    send_failures += 1;
                }
            }
        }
        base.set_feedback(robot.base_feedback());
        periods += 1;
        if robot.base_driving() != driving {
            driving = robot.base_driving();
            if driving {
                info!(at_s = robot.time_s(), "base: commands flow");
            } else {
                warn!(
                    at_s = robot.time_s(),
                    silence_s = b.robot_command_silence_s,
                    "base: no command: stopped (zero twist at the last height)"
                );
            }
        }
        if failure.is_none() {
            if let Some(t) = robot.fallen_at_s() {
                warn!(at_s = t, "the simulated robot fell");
                failure = Some(t);
            }
        }
    }
    let inbox = *base.inbox();
    drop(base);
    let arm = robot.arm_counters();
    let report = Report {
        periods,
        time_s: robot.time_s(),
        late_wakes,
        can_frames_received: can.stats().received,
        can_frames_sent: can.stats().sent,
        can_send_failures: send_failures,
        can_garbage_sent: junk.sent(),
        arm_targets_received: arm.targets_received,
        arm_targets_over_limit: arm.targets_over_limit,
        gripper_commands_received: arm.gripper_commands_received,
        locomotion_cmds_received: inbox.received,
        locomotion_cmds_rejected: inbox.rejected,
        dds_samples_lost: inbox.lost.iter().sum(),
        base_commanded_periods: robot.base_counters().commanded_periods,
        base_silence_stops: robot.base_counters().silence_stops,
        fell_at_s: robot.fallen_at_s(),
        injected: robot
            .injected()
            .iter()
            .map(|i| format!("{}@{}", i.kind, i.at_s))
            .collect(),
        last_locomotion_cmd: inbox.newest.map(|c| {
            let c = c.value;
            [c.forward_speed_mps, c.yaw_rate_radps, c.body_height_m]
        }),
        final_torso_position_m: robot.state().torso_position_m,
        final_forward_speed_mps: {
            let s = robot.state();
            let (sin, cos) = s.torso_rpy_rad[2].sin_cos();
            cos * s.torso_velocity_mps[0] + sin * s.torso_velocity_mps[1]
        },
        final_arm_q_rad: robot.state().arm_q_rad,
        final_tcp_position_m: robot.state().tcp_position_m,
        imperfections: robot.imperfections(),
    };
    info!(?report, "robot-emulator stopped");
    if let Some(p) = &cli.report {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("--report {}", p.display()))?;
    }
    if let Some(t) = failure {
        anyhow::bail!("the simulated robot fell at {t:.3} s");
    }
    Ok(())
}
