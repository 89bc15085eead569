//! `ros-gateway`: a running domain's ROS 2 face (see the library's documentation). Wires the
//! gateway to the domain's iceoryx2 services, the configuration and the clock; runs until
//! SIGINT or SIGTERM.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;
use ros_gateway::{Gateway, GatewaySettings};
use shared_types::config::{Config, PlannerProblem};
use shared_types::msg::{PlannerStatus, RobotState, Task, TaskMode};
use tita_ipc::Domain;
use tracing::info;

#[derive(Debug, Parser)]
#[command(
    version,
    about = "PoseStamped goals into a running domain's planner; its joint \
    states, transforms, EE pose and task lifecycle out, over ROS 2 (DDS, no ROS installation)"
)]
struct Args {
    /// The iceoryx2 domain of the running planner and robot side.
    #[arg(long)]
    domain: String,
    /// Configuration overlay (TOML) over the defaults; `[gateway]` holds the ROS side.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// ROS namespace of the topics (default: `gateway.namespace`); `""` for the root.
    #[arg(long, value_name = "NS")]
    namespace: Option<String>,
    /// ROS 2 domain id (default: `gateway.domain_id`).
    #[arg(long, value_name = "ID")]
    ros_domain_id: Option<u16>,
    /// Discovery and traffic on 127.0.0.1 only (default: `gateway.loopback_only`).
    #[arg(long)]
    loopback_only: bool,
    /// The URDF (default: the built-in model).
    #[arg(long, value_name = "FILE")]
    urdf: Option<PathBuf>,
}

/// How often the domain's services and the DDS reader are looked at.
const POLL: Duration = Duration::from_millis(1);

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,rustdds=error".into()),
        )
        .init();
    let args = Args::parse();
    let cfg = Config::load(args.config.as_deref())?;
    let urdf = tita_model::urdf_text(args.urdf.as_deref())?;
    let g = &cfg.gateway;
    let namespace = args
        .namespace
        .clone()
        .unwrap_or_else(|| g.namespace.clone());
    let namespace = namespace.trim_matches('/').to_owned();
    let settings = GatewaySettings {
        domain_id: args.ros_domain_id.unwrap_or(g.domain_id),
        namespace: namespace.clone(),
        loopback_only: args.loopback_only || g.loopback_only,
        joint_states_period: Duration::from_secs_f64(1.0 / g.joint_states_hz),
        tf_period: Duration::from_secs_f64(1.0 / g.tf_hz),
        ee_pose_period: Duration::from_secs_f64(1.0 / g.ee_pose_hz),
        task_status_period: Duration::from_secs_f64(1.0 / g.task_status_hz),
        goal_quiet_s: g.goal_quiet_s,
        mode: TaskMode::from(cfg.planner.mode),
        first_task_id: first_task_id(),
        plans_orientation: cfg.planner.problem == PlannerProblem::WholeArm,
    };
    shared_types::service::validate_domain(&args.domain)
        .with_context(|| format!("--domain {:?}", args.domain))?;
    let domain = Domain::open(&args.domain, &format!("ros-gateway-{}", std::process::id()))?;
    let mut states = domain.inbox::<RobotState>()?;
    let mut statuses = domain.recorder::<PlannerStatus>()?;
    let mut tasks = domain.outbox::<Task>()?;
    let mut gateway = Gateway::open(settings.clone(), &urdf).context("joining ROS 2")?;
    info!(
        domain = args.domain,
        ros_domain_id = settings.domain_id,
        namespace = namespace,
        loopback_only = settings.loopback_only,
        "ros-gateway up"
    );
    let stop = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&stop))?;
    signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&stop))?;
    let t0 = Instant::now();
    let mut state: Option<RobotState> = None;
    let mut new_statuses: Vec<PlannerStatus> = Vec::with_capacity(64);
    while !stop.load(Ordering::Relaxed) {
        states.drain(|s| state = Some(s))?;
        new_statuses.clear();
        statuses.drain(|s| new_statuses.push(s))?;
        let now = Instant::now();
        gateway.step(
            now,
            (now - t0).as_secs_f64(),
            state.as_ref(),
            &new_statuses,
            |t| tasks.send(t).map(|_| ()),
        )?;
        std::thread::sleep(POLL);
    }
    let c = gateway.counters();
    info!(
        goals = c.goals,
        goals_refused = c.goals_refused,
        tasks_sent = c.tasks_sent,
        joint_states = c.published[0],
        tf = c.published[1],
        ee_pose = c.published[2],
        task_status = c.published[3],
        publish_failures = c.publish_failures,
        "ros-gateway stopped"
    );
    Ok(())
}

/// Task ids from the clock, clear of the small ids `tita run` gives and of other senders.
fn first_task_id() -> u64 {
    let ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(1);
    (ns >> 10).max(1 << 20)
}
