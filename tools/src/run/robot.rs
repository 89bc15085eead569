//! What stands in for the robot in a run: `sim-svc` (the simulator on the stack's services), or
//! `robot-bridge` in front of `robot-emulator` (the simulator behind the robot's own
//! interfaces: the whole real-robot chain, CAN frames over UDP and DDS on 127.0.0.1).

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::ValueEnum;
use robot_emulator::Injection;
use shared_types::config::Config;

use super::launch::{sibling_binary, ServiceProcess};
use super::report::RobotSideSummary;

/// The robot side of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RobotKind {
    /// `sim-svc`: the simulator on the stack's services (lockstep or real time).
    Sim,
    /// `robot-bridge` driving `robot-emulator` through the robot's own interfaces (the TITA's
    /// ROS 2 topics, the PiPER's CAN frames): the real-robot chain, real time only.
    Bridge,
}

/// The running robot side.
pub struct RobotProcesses {
    kind: RobotKind,
    services: Vec<ServiceProcess>,
    emulator_report: Option<PathBuf>,
    bridge_stats: Option<PathBuf>,
}

/// Two free UDP ports on 127.0.0.1 (the bridge's and the emulator's ends of the arm's bus).
fn free_udp_ports() -> Result<(u16, u16)> {
    let a = UdpSocket::bind("127.0.0.1:0").context("finding a free UDP port")?;
    let b = UdpSocket::bind("127.0.0.1:0").context("finding a free UDP port")?;
    Ok((a.local_addr()?.port(), b.local_addr()?.port()))
}

impl RobotProcesses {
    /// Checks the binaries, and what the robot side would refuse of `cfg`, before anything
    /// starts.
    pub fn check(kind: RobotKind, cfg: &Config) -> Result<()> {
        match kind {
            RobotKind::Sim => sibling_binary("sim-svc").map(drop),
            RobotKind::Bridge => {
                sibling_binary("robot-emulator")?;
                sibling_binary("robot-bridge")?;
                let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
                robot_bridge::bridge::check_config(cfg, &urdf)?;
                Ok(())
            }
        }
    }

    /// Starts the robot side on the run's `common` service arguments (domain, configuration),
    /// logging into `dir`.
    pub fn start(
        kind: RobotKind,
        lockstep: bool,
        common: &[String],
        inject: &[Injection],
        dir: &Path,
    ) -> Result<Self> {
        match kind {
            RobotKind::Sim => {
                let mut args = common.to_vec();
                args.push("--pace".into());
                args.push(if lockstep { "lockstep" } else { "realtime" }.into());
                let sim = ServiceProcess::start(
                    "sim-svc",
                    &sibling_binary("sim-svc")?,
                    &args,
                    &dir.join("sim-svc.log"),
                )?;
                Ok(Self {
                    kind,
                    services: vec![sim],
                    emulator_report: None,
                    bridge_stats: None,
                })
            }
            RobotKind::Bridge => {
                if lockstep {
                    bail!(
                        "the robot's interfaces have no lockstep: --robot bridge runs in real time"
                    );
                }
                let (bridge_port, emulator_port) = free_udp_ports()?;
                let bridge_addr = format!("127.0.0.1:{bridge_port}");
                let emulator_addr = format!("127.0.0.1:{emulator_port}");
                // A namespace of its own: parallel runs on one machine do not hear each other.
                let namespace = format!("tita_run_{}", std::process::id());
                let config: Vec<String> = common
                    .iter()
                    .position(|a| a == "--config")
                    .map(|i| common[i..i + 2].to_vec())
                    .unwrap_or_default();
                let report = dir.join("robot-emulator.json");
                let mut emulator_args = config.clone();
                emulator_args.extend([
                    "--can-udp".into(),
                    format!("{emulator_addr},{bridge_addr}"),
                    "--namespace".into(),
                    namespace.clone(),
                    "--loopback-only".into(),
                    "--report".into(),
                    report.display().to_string(),
                ]);
                for i in inject {
                    emulator_args.push("--inject".into());
                    emulator_args.push(format!("{}@{}", i.kind, i.at_s));
                }
                let emulator = ServiceProcess::start(
                    "robot-emulator",
                    &sibling_binary("robot-emulator")?,
                    &emulator_args,
                    &dir.join("robot-emulator.log"),
                )?;
                let bridge_stats = dir.join("robot-bridge.json");
                let mut bridge_args = common.to_vec();
                bridge_args.extend([
                    "--stats-json".into(),
                    bridge_stats.display().to_string(),
                    "--can-udp".into(),
                    format!("{bridge_addr},{emulator_addr}"),
                    "--namespace".into(),
                    namespace,
                    "--loopback-only".into(),
                    "--stats".into(),
                ]);
                let bridge = ServiceProcess::start(
                    "robot-bridge",
                    &sibling_binary("robot-bridge")?,
                    &bridge_args,
                    &dir.join("robot-bridge.log"),
                )?;
                // Stopped in this order: the bridge first (it stops the base and holds the
                // arm), then the robot.
                Ok(Self {
                    kind,
                    services: vec![bridge, emulator],
                    emulator_report: Some(report),
                    bridge_stats: Some(bridge_stats),
                })
            }
        }
    }

    /// The service that publishes the robot's states.
    pub fn state_source(&mut self) -> &mut ServiceProcess {
        &mut self.services[0]
    }

    pub fn services_mut(&mut self) -> impl Iterator<Item = &mut ServiceProcess> {
        self.services.iter_mut()
    }

    /// Process ids for the start-up line.
    pub fn describe(&self) -> String {
        self.services
            .iter()
            .map(|s| format!("{} (pid {})", s.name(), s.pid().unwrap_or(0)))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Stops every service in order; their exits, by name.
    pub fn stop(
        &mut self,
        grace: Duration,
    ) -> Result<Vec<(String, Option<std::process::ExitStatus>)>> {
        let mut out = Vec::with_capacity(self.services.len());
        for s in &mut self.services {
            out.push((s.name().to_owned(), s.stop(grace)?));
        }
        Ok(out)
    }

    /// The last lines of a service's log.
    pub fn log_tail(&self, name: &str, lines: usize) -> String {
        self.services
            .iter()
            .find(|s| s.name() == name)
            .map_or(String::new(), |s| s.log_tail(lines))
    }

    /// What the report says of the robot side (after [`Self::stop`]).
    pub fn summary(&self) -> RobotSideSummary {
        RobotSideSummary {
            kind: format!("{:?}", self.kind).to_lowercase(),
            services: self.services.iter().map(|s| s.name().to_owned()).collect(),
            emulator: read_json(self.emulator_report.as_deref()),
            bridge: self.bridge_stats(),
        }
    }

    /// The bridge's compute time and latencies (`robot-bridge --stats-json`), after
    /// [`Self::stop`].
    pub fn bridge_stats(&self) -> Option<serde_json::Value> {
        read_json(self.bridge_stats.as_deref())
    }

    /// The robot side's services with their process ids, the state source first.
    pub fn pids(&self) -> Vec<(String, Option<u32>)> {
        self.services
            .iter()
            .map(|s| (s.name().to_owned(), s.pid()))
            .collect()
    }
}

fn read_json(path: Option<&Path>) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(path?).ok()?;
    serde_json::from_str(&text).ok()
}
