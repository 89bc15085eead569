//! `robot-bridge`: the real TITA-PiPER behind the stack's iceoryx2 services.
//!
//! Wiring only: the configuration and the command line, the arm's bus, the base's ROS 2 link,
//! the start-up wait, the domain's services, the signals, and the [`robot_side::Driver`]
//! running the [`robot_bridge::BridgeRobot`] on real-time deadlines.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Parser, ValueEnum};
use piper_can::arm::{ArmSettings, Phase};
use piper_can::codec;
use piper_can::transport::udp::UdpCan;
use robot_bridge::bus::ArmBus;
use robot_bridge::dry_run::DryRunBus;
use robot_bridge::BridgeRobot;
use robot_side::service::{EventLog, ServiceLoop};
use robot_side::{Driver, Pace};
use shared_types::config::Config;
use shared_types::msg::{feedback_stream, robot_flags, RobotState, WholeBodyCommand};
use tita_ipc::SystemClock;
use tita_ipc::{Domain, Role};
use tita_ros::{BaseClient, BasePhase};
use tracing::{info, warn};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PaceArg {
    Realtime,
    Lockstep,
}

#[derive(Debug, Parser)]
#[command(
    name = "robot-bridge",
    version,
    about = "The real TITA-PiPER behind the stack's iceoryx2 services: the PiPER arm over CAN, \
             the TITA base over ROS 2",
    long_about = "The real TITA-PiPER behind the stack's iceoryx2 services, in place of sim-svc: \
        subscribes to WholeBodyCommand and publishes RobotState every control period \
        (timing.dt_s). The PiPER arm's J1..J6 targets go over CAN (MOVE J at \
        bridge.arm.command_rate_hz; J4..J6 at robot.arm_hold_j456_rad until the first \
        command), and the gripper's opening and effort (0x159) whenever they change; the TITA base's \
        forward speed, yaw rate and body height go out as LocomotionCmd over ROS 2 (DDS, no ROS \
        installation needed).\n\n\
        At start it enables the arm's motors and waits for the base's feedback and a ready fsm \
        mode; only then does it publish states. A fault (an arm status error, a base fault, \
        feedback older than its limit) is flagged in RobotState, stops the base (zero twist at \
        the held height) and freezes the arm until a reset (SIGUSR1). On exit (SIGINT, SIGTERM \
        or --duration) the base gets zero twist and the arm holds its position (its motors are \
        disabled only with --disable-on-exit: the arm then drops).\n\n\
        Options given here override the configuration's [bridge] keys."
)]
struct Cli {
    /// Configuration file overlaid on the built-in defaults (a partial file: only the keys it
    /// changes).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// iceoryx2 domain of the stack's services (isolates parallel runs).
    #[arg(long, default_value = shared_types::service::DEFAULT_DOMAIN)]
    domain: String,
    /// Pacing: real time only (the robot does not wait for the planner; lockstep is refused).
    #[arg(long, value_enum, default_value_t = PaceArg::Realtime)]
    pace: PaceArg,
    /// SocketCAN interface of the arm (default: bridge.arm.interface). Bring it up first:
    /// `ip link set can0 up type can bitrate 1000000`.
    #[arg(long, value_name = "NAME")]
    can_interface: Option<String>,
    /// Dry run of the arm: write the frames the bridge would send to FILE as a `candump -l` log
    /// instead of the bus, answered by an emulated arm (no CAN hardware needed).
    #[arg(long, value_name = "FILE", conflicts_with = "can_udp")]
    dry_run: Option<PathBuf>,
    /// The arm's frames over UDP in cannelloni's format instead of SocketCAN: bind LOCAL, talk to
    /// PEER (an emulated arm, or a CAN-to-UDP gateway such as cannelloni on a machine wired to
    /// the bus).
    #[arg(long, value_name = "LOCAL,PEER", value_parser = robot_side::cli::udp_pair)]
    can_udp: Option<(SocketAddr, SocketAddr)>,
    /// ROS 2 domain id of the base (ROS_DOMAIN_ID on the robot; default: bridge.base.domain_id).
    #[arg(long, value_name = "ID")]
    ros_domain_id: Option<u16>,
    /// The base's ROS namespace, without slashes ("" for topics at the root; default:
    /// bridge.base.namespace).
    #[arg(long, value_name = "NS")]
    namespace: Option<String>,
    /// DDS discovery and traffic on 127.0.0.1 only: unicast discovery, no multicast (an
    /// emulated base on this machine, tests; default: bridge.base.loopback_only).
    #[arg(long)]
    loopback_only: bool,
    /// On exit disable the arm's motors (the arm drops!) instead of holding its position
    /// (default: bridge.arm.disable_on_exit).
    #[arg(long)]
    disable_on_exit: bool,
    /// Stop after this many seconds of operation (default: run until SIGINT / SIGTERM).
    #[arg(long, value_name = "S", value_parser = robot_side::cli::positive_seconds)]
    duration: Option<f64>,
    /// Print, on exit, the per-period compute time (p50 / p99 / max), the latencies from a
    /// command's stamp to its CAN frames and to its LocomotionCmd on DDS, and the CAN and DDS
    /// traffic (frames/s, commands/s).
    #[arg(long)]
    stats: bool,
    /// Write the compute time and the latencies (count, p50, p99, p99.9, max in µs) to FILE
    /// as JSON on exit.
    #[arg(long, value_name = "FILE")]
    stats_json: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    robot_side::cli::main("robot-bridge", "info,rustdds=error", || run(Cli::parse()))
}

/// The configuration with the command line's overrides, validated.
fn configuration(cli: &Cli) -> Result<Config> {
    let mut cfg = Config::load(cli.config.as_deref())?;
    let (base, arm) = (&mut cfg.bridge.base, &mut cfg.bridge.arm);
    if let Some(id) = cli.ros_domain_id {
        base.domain_id = id;
    }
    if let Some(ns) = &cli.namespace {
        base.namespace = ns.clone();
    }
    base.loopback_only |= cli.loopback_only;
    if let Some(i) = &cli.can_interface {
        arm.interface = i.clone();
    }
    arm.disable_on_exit |= cli.disable_on_exit;
    cfg.validate()
        .context("configuration with the command-line options")?;
    Ok(cfg)
}

/// The arm's bus the command line asks for.
fn open_bus(cli: &Cli, cfg: &Config) -> Result<ArmBus> {
    let iface = &cfg.bridge.arm.interface;
    if let Some(path) = &cli.dry_run {
        // The emulated arm stands where the model's home posture puts it.
        let s = ArmSettings::from_config(cfg)?;
        let home: Vec<f64> = cfg
            .robot
            .arm_home_rad
            .iter()
            .chain(&cfg.robot.arm_hold_j456_rad)
            .copied()
            .collect();
        let mut q = [0; 6];
        for (j, v) in q.iter_mut().enumerate() {
            *v = codec::rad_to_millideg(s.calibration.to_arm(j, home[j]))
                .with_context(|| format!("home posture of J{}", j + 1))?;
        }
        let bus = DryRunBus::create(path, iface, q)
            .with_context(|| format!("--dry-run: cannot create {}", path.display()))?;
        info!(log = %path.display(), "dry run: arm frames go to a candump log, an emulated arm answers");
        return Ok(ArmBus::DryRun(Box::new(bus)));
    }
    if let Some((local, peer)) = cli.can_udp {
        let u = UdpCan::connect(local, peer).context("--can-udp")?;
        info!(%local, %peer, "arm frames over UDP (cannelloni)");
        return Ok(ArmBus::Udp(Box::new(u)));
    }
    #[cfg(target_os = "linux")]
    {
        let s = piper_can::transport::socketcan::SocketCan::open(iface)?;
        info!(interface = %iface, "arm on SocketCAN");
        Ok(ArmBus::SocketCan(s))
    }
    #[cfg(not(target_os = "linux"))]
    bail!("SocketCAN needs Linux: use --dry-run or --can-udp")
}

type RealRobot = BridgeRobot<ArmBus, BaseClient, SystemClock>;

/// Enables the arm and waits for the base, or fails naming what did not come.
fn start_up(robot: &mut RealRobot, cfg: &Config, stop: &AtomicBool) -> Result<bool> {
    let started = Instant::now();
    // Both sides time out on their own (latched faults); this only bounds a bug.
    let limit = Duration::from_secs_f64(
        cfg.bridge
            .arm
            .enable_timeout_s
            .max(cfg.bridge.base.startup_timeout_s)
            + 5.0,
    );
    let mut logged_arm = false;
    loop {
        if stop.load(Ordering::Relaxed) {
            return Ok(false);
        }
        let r = robot.startup_step()?;
        if r.ready() {
            info!(
                after_s = started.elapsed().as_secs_f64(),
                "arm enabled and base ready"
            );
            return Ok(true);
        }
        if r.arm == Phase::Running && !logged_arm {
            logged_arm = true;
            info!("arm enabled; waiting for the base's feedback and a ready fsm mode");
        }
        if r.arm == Phase::Faulted {
            bail!(
                "the arm did not enable: {} (is it powered, on {} and not e-stopped?)",
                robot.arm().faults(),
                if matches!(cfg.bridge.arm.interface.as_str(), "") {
                    "its bus"
                } else {
                    cfg.bridge.arm.interface.as_str()
                }
            );
        }
        if let BasePhase::Fault(f) = r.base {
            bail!(
                "{f} (ROS domain {}, namespace {:?}; is the robot on and in a ready fsm mode, {:?}?)",
                cfg.bridge.base.domain_id,
                cfg.bridge.base.namespace,
                cfg.bridge.base.ready_fsm_modes
            );
        }
        if started.elapsed() > limit {
            bail!(
                "start-up did not finish within {:.1} s",
                limit.as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Logs the changes of the fault flags (transitions only: nothing per period).
struct FaultLog {
    flags: u32,
}

impl FaultLog {
    fn update(&mut self, robot: &RealRobot) {
        let s = robot.state();
        let faults = s.flags & robot_flags::FAULTS;
        if faults == self.flags {
            return;
        }
        self.flags = faults;
        if faults == 0 {
            info!("faults cleared");
            return;
        }
        if faults & robot_flags::ARM_FAULT != 0 {
            warn!(faults = %robot.arm().faults(), "arm fault: nothing more is sent to the arm until a reset (SIGUSR1)");
        }
        if faults & robot_flags::BASE_FAULT != 0 {
            warn!("base fault: zero twist at the held height until a reset (SIGUSR1)");
        }
        if faults & robot_flags::FEEDBACK_STALE != 0 {
            for (i, age) in s.feedback_age_s.iter().enumerate() {
                warn!(
                    stream = feedback_stream::NAMES[i],
                    age_s = age,
                    "feedback age"
                );
            }
            warn!("stale feedback: the base is stopped, the arm frozen");
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    if cli.pace == PaceArg::Lockstep {
        bail!(
            "--pace lockstep is not possible with the real robot (it does not wait for the \
             planner); robot-bridge runs --pace realtime only"
        );
    }
    let cfg = configuration(&cli)?;
    let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
    robot_bridge::bridge::check_config(&cfg, &urdf)?;
    let bus = open_bus(&cli, &cfg)?;

    let domain = Domain::open_as(&cli.domain, Role::Robot)?;
    if domain.cleaned_at_open() > 0 {
        info!(
            cleaned = domain.cleaned_at_open(),
            "removed resources of dead processes"
        );
    }
    let stop = robot_side::service::stop_on_signals()?;
    let reset = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGUSR1, Arc::clone(&reset))?;

    let b = &cfg.bridge.base;
    let base = tita_ros::ClientSettings::from_config(b)
        .and_then(|s| BaseClient::start(&s))
        .context("starting the ROS 2 link to the base")?;
    info!(
        ros_domain = b.domain_id,
        namespace = %b.namespace,
        loopback_only = b.loopback_only,
        "ROS 2 link to the base started"
    );
    let mut robot =
        BridgeRobot::new(&cfg, &urdf, bus, base, SystemClock).context("building the bridge")?;
    if !start_up(&mut robot, &cfg, &stop)? {
        info!("stopped during start-up");
        return finish(robot, &cfg, None, false, 0.0);
    }
    robot.finish_startup();

    let mut states = domain.outbox::<RobotState>()?;
    let mut commands = domain.inbox::<WholeBodyCommand>()?;
    info!(domain = %cli.domain, dt_s = cfg.timing.dt_s, "robot-bridge running");
    // Real time only: the command timeout of lockstep does not apply.
    let mut driver = Driver::new(
        robot,
        Pace::Realtime,
        cfg.timing.dt_s,
        Duration::from_millis(200),
    );
    let histogram = || {
        hdrhistogram::Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).context("histogram")
    };
    let mut compute = histogram()?;
    let mut to_frame = histogram()?;
    let mut to_dds = histogram()?;
    let mut faults = FaultLog { flags: 0 };
    // Traffic is reported from here on (the start-up's enable sequence excluded).
    let baseline = Traffic::of(driver.robot_mut());
    let began = Instant::now();
    let result = ServiceLoop {
        stop: &stop,
        until_s: cli.duration,
        log: EventLog::new(Pace::Realtime, 200),
    }
    .run(&mut driver, &mut states, &mut commands, &SystemClock, |d| {
        if reset.swap(false, Ordering::Relaxed) {
            info!("reset requested (SIGUSR1): re-enabling the arm, clearing the base's fault");
            d.robot_mut().reset();
        }
        // In range by construction (1 ns .. 10 s): never allocates.
        let _ = compute.record(d.robot().last_compute_ns().max(1));
        let l = d.robot().last_latency();
        if let Some(ns) = l.command_to_frame_ns {
            let _ = to_frame.record(ns.clamp(1, 10_000_000_000));
        }
        if let Some(ns) = l.command_to_dds_publish_ns {
            let _ = to_dds.record(ns.clamp(1, 10_000_000_000));
        }
        faults.update(d.robot());
    });
    let elapsed_s = began.elapsed().as_secs_f64();
    let stats = driver.stats();
    let mut robot = driver.into_robot();
    let c = robot.supervisor().counters();
    info!(
        periods = stats.periods,
        accepted = c.commands_accepted,
        rejected = c.commands_rejected,
        discontinuous = c.commands_discontinuous,
        watchdog_trips = robot.supervisor().watchdog().trips(),
        hold_periods = c.hold_periods,
        late_wakes = stats.late_wakes,
        "robot-bridge stopped"
    );
    if cli.stats {
        for (what, h) in [
            ("command to CAN frame", &to_frame),
            ("command to DDS publish", &to_dds),
        ] {
            println!("  {what}: {}", LatencyStats::of(h).text());
        }
    }
    if let Some(p) = &cli.stats_json {
        let j = serde_json::json!({
            "periods": stats.periods,
            "compute_us": LatencyStats::of(&compute),
            "command_to_frame_us": LatencyStats::of(&to_frame),
            "command_to_dds_publish_us": LatencyStats::of(&to_dds),
            "can_feedback_frames": robot.arm().counters().feedback_frames,
            "bad_traffic": robot.bad_traffic(),
            "fault_periods": robot.counters().fault_periods,
            "elapsed_s": elapsed_s,
        });
        std::fs::write(p, serde_json::to_string_pretty(&j)?)
            .with_context(|| format!("--stats-json {}", p.display()))?;
    }
    let fin = finish(
        robot,
        &cfg,
        Some((&compute, baseline)),
        cli.stats,
        elapsed_s,
    );
    result?;
    fin
}

/// A histogram of nanoseconds summarised in µs.
#[derive(Debug, serde::Serialize)]
struct LatencyStats {
    count: u64,
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

impl LatencyStats {
    fn of(h: &hdrhistogram::Histogram<u64>) -> Self {
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1e3;
        Self {
            count: h.len(),
            p50: us(0.5),
            p99: us(0.99),
            p999: us(0.999),
            max: h.max() as f64 / 1e3,
        }
    }

    fn text(&self) -> String {
        format!(
            "p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs ({} samples)",
            self.p50, self.p99, self.p999, self.max, self.count
        )
    }
}

/// Frames and commands counted since start.
#[derive(Debug, Clone, Copy, Default)]
struct Traffic {
    can_sent: u64,
    can_received: u64,
    dds_published: u64,
}

impl Traffic {
    fn of(robot: &mut RealRobot) -> Self {
        let c = robot.counters();
        Self {
            can_sent: c.can_sent,
            can_received: c.can_received,
            dds_published: robot.base_feedback().stats.commands_published,
        }
    }
}

/// Stops commanding (zero twist, the arm holds or drops), lets the base link publish the stop,
/// closes a dry run's log and prints the statistics of the run since `baseline`.
fn finish(
    mut robot: RealRobot,
    cfg: &Config,
    run: Option<(&hdrhistogram::Histogram<u64>, Traffic)>,
    print_stats: bool,
    elapsed_s: f64,
) -> Result<()> {
    // Before the shutdown's own frames and commands.
    let end = Traffic::of(&mut robot);
    let disable = cfg.bridge.arm.disable_on_exit;
    robot.shutdown(disable);
    if disable {
        warn!("arm motors disabled (--disable-on-exit)");
    } else {
        info!("the arm holds its last position");
    }
    // Three publish periods of the base link: the zero twist goes out before the link closes.
    std::thread::sleep(Duration::from_secs_f64(
        3.0 / cfg.bridge.base.command_rate_hz,
    ));
    let base = robot.base_feedback();
    let counters = robot.counters();
    let can = robot.can_stats();
    let bad = robot.bad_traffic();
    let feedback_frames = robot.arm().counters().feedback_frames;
    let (bus, _base) = robot.into_parts();
    let can = match bus {
        ArmBus::DryRun(d) => d.finish().context("--dry-run: writing the candump log")?,
        _ => can,
    };
    if let (true, Some((h, baseline))) = (print_stats, run) {
        let per_s = |n: u64| {
            if elapsed_s > 0.0 {
                n as f64 / elapsed_s
            } else {
                0.0
            }
        };
        println!(
            "robot-bridge: {:.2} s, {} periods",
            elapsed_s, counters.periods
        );
        if !h.is_empty() {
            let us = |q: f64| h.value_at_quantile(q) as f64 / 1e3;
            println!(
                "  compute per period: p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
                us(0.5),
                us(0.99),
                us(0.999),
                h.max() as f64 / 1e3
            );
        }
        let sent = end.can_sent - baseline.can_sent;
        let received = end.can_received - baseline.can_received;
        let published = end.dds_published - baseline.dds_published;
        println!(
            "  CAN: sent {sent} frames ({:.0} frames/s), received {received} ({:.0} frames/s); \
             since start {} sent, {} send overflows, {} send failures",
            per_s(sent),
            per_s(received),
            can.sent,
            can.send_overflow,
            counters.can_send_failures
        );
        println!(
            "  CAN feedback frames from the arm {feedback_frames}; not the robot's traffic: {} \
             malformed, {} unknown identifiers, {} invalid, {} out of place (commands to the \
             arm); DDS feedback samples rejected {}",
            bad.can_malformed,
            bad.can_unknown_id,
            bad.can_invalid,
            bad.can_out_of_place,
            bad.dds_rejected
        );
        println!(
            "  DDS: LocomotionCmd published {published} ({:.0}/s), {} failed; base commands \
             rejected {}",
            per_s(published),
            base.stats.publish_failures,
            counters.base_commands_rejected
        );
        println!(
            "  faults: {} fault periods, {} resets",
            counters.fault_periods, counters.resets
        );
    }
    Ok(())
}
