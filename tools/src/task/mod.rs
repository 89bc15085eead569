//! `tita task send`: a task into a running domain, and its lifecycle as the planner reports it;
//! `tita task stream`: a stream of targets (see [`stream`]).
//!
//! The documented way: `tita run stand --pace realtime --duration 60 --domain D` in one shell,
//! `tita task send --domain D --target X,Y,Z` in another. The task goes over the domain's task
//! service like the run's own; the planner's statuses tell what became of it (accepted, active,
//! arrived, settled, or preempted, timed out, rejected with a reason), printed as they come.
//! The exit code says how it ended: 0 settled, 1 rejected, timed out, preempted or a grip
//! blocked, 3 no planner answered. `--gripper-width-m W` sends a grip (the gripper to an
//! opening, the EE held).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use recorder::tasks::{TaskRecord, TaskTimeline};
use serde::Serialize;
use shared_types::config::Config;
use shared_types::msg::{task_options, PlannerStatus, Task, TaskKind, TaskReason, TaskState};
use tita_ipc::{monotonic_ns, Domain};

use crate::run::scenario::{check_target_distance, parse_target, ModeArg};

pub mod lines;
pub mod orientation;
pub mod stream;

#[derive(Debug, Args)]
pub struct TaskArgs {
    #[command(subcommand)]
    command: TaskCommand,
}

#[derive(Debug, Subcommand)]
enum TaskCommand {
    /// Send one task to the planner of a running domain and follow it until it settles, fails
    /// or times out.
    Send(SendArgs),
    /// Stream targets to the planner of a running domain: lines `x,y,z` on stdin (or a file),
    /// or a CSV `t,x,y,z` sent at its times; the EE follows them, and settles on the last.
    Stream(stream::StreamArgs),
}

#[derive(Debug, Args)]
pub struct SendArgs {
    /// The iceoryx2 domain of the running planner (`tita run ... --domain D`).
    #[arg(long)]
    domain: String,
    /// EE target in the world, m (without it: a stand, the EE held where it is).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    target: Option<String>,
    /// The tool's orientation in the world, roll, pitch, yaw (the URDF's convention), rad
    /// (with `--target`; a planner of the whole arm's problem).
    #[arg(
        long,
        value_name = "R,P,Y",
        allow_hyphen_values = true,
        requires = "target"
    )]
    orientation: Option<String>,
    /// Which rotations of `--orientation` count: `all`, `point` (the approach axis, its roll
    /// free) or tool axes such as `xy` (default: all).
    #[arg(long, value_name = "MASK", requires = "orientation")]
    orientation_mask: Option<String>,
    /// Duration of the EE trajectory (0: the planner chooses from the distance), s.
    #[arg(long, default_value_t = 0.0)]
    duration: f64,
    /// EE-task mode (default: the configuration's `planner.mode`).
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Settled within this of the goal (default: the planner's `task.tolerance_m`), m.
    #[arg(long, value_name = "M")]
    tolerance_m: Option<f64>,
    /// The planner times the task out when it has not settled this long after starting, s.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    timeout_s: f64,
    /// A stand: settled after holding this long, s.
    #[arg(long, value_name = "S", conflicts_with = "target")]
    hold_s: Option<f64>,
    /// A grip: the gripper to this opening between its fingers (0..0.07 on the PiPER), the EE
    /// held where it is; settled at the opening (within `--tolerance-m`, default the planner's
    /// `task.gripper_tolerance_m`) or once the fingers stall (grasped closing, blocked
    /// opening), m.
    #[arg(long, value_name = "W", conflicts_with_all = ["target", "hold_s"])]
    gripper_width_m: Option<f64>,
    /// A grip's effort, the most the fingers push with (0..5, the PiPER's 0x159 unit), N m.
    #[arg(
        long,
        value_name = "E",
        default_value_t = crate::run::steps::DEFAULT_GRIP_EFFORT_NM,
        requires = "gripper_width_m"
    )]
    gripper_effort_nm: f64,
    /// Queue the task behind the running one instead of replacing it.
    #[arg(long)]
    queue: bool,
    /// Task id (default: one derived from the clock); a repeat of a running or waiting task's
    /// id is ignored by the planner.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    id: Option<u64>,
    /// Return once the planner has accepted (or rejected) the task.
    #[arg(long)]
    no_wait: bool,
    /// Also write the task's record (its transitions, latency, final error) here as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

/// How long a planner may take to show it is running, and to answer a task.
pub(crate) const ANSWER_TIMEOUT: Duration = Duration::from_secs(2);
/// A newest status older than this comes from a planner that is not running cycles.
const STATUS_STALE_NS: u64 = 1_000_000_000;

/// How `tita task send` ended, when not settled: its exit code.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct TaskEnd {
    pub message: String,
    pub code: u8,
}

/// What `--json` writes.
#[derive(Debug, Serialize)]
struct SendReport<'a> {
    domain: &'a str,
    task: &'a TaskRecord,
    /// From the send to the first status that ran the task (wall clock, monotonic), s.
    active_latency_s: Option<f64>,
    /// The same in control periods, count.
    active_latency_cycles: Option<f64>,
}

pub fn run(args: &TaskArgs, config: Option<&std::path::Path>) -> Result<()> {
    match &args.command {
        TaskCommand::Send(a) => send(a, config),
        TaskCommand::Stream(a) => stream::stream(a, config),
    }
}

fn send(args: &SendArgs, config: Option<&std::path::Path>) -> Result<()> {
    // Every argument checked before anything is sent.
    let cfg = Config::load(config)?;
    let target = args.target.as_deref().map(parse_target).transpose()?;
    let orientation = orientation::from_args(
        args.orientation.as_deref(),
        args.orientation_mask.as_deref(),
    )?;
    for (name, v) in [
        ("--duration", Some(args.duration)),
        ("--timeout-s", Some(args.timeout_s)),
        ("--tolerance-m", args.tolerance_m),
        ("--hold-s", args.hold_s),
        ("--gripper-width-m", args.gripper_width_m),
        ("--gripper-effort-nm", Some(args.gripper_effort_nm)),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v >= 0.0) {
                bail!("{name} must be a finite, non-negative number, got {v}");
            }
        }
    }
    if let Some(w) = args.gripper_width_m {
        crate::run::steps::check_grip(
            "--gripper-width-m",
            "--gripper-effort-nm",
            &cfg,
            w,
            args.gripper_effort_nm,
        )?;
    }
    if args.tolerance_m == Some(0.0) {
        bail!("--tolerance-m must be positive (leave it out for the planner's task.tolerance_m)");
    }
    if let Some(p) = &args.json {
        std::fs::File::create(p).with_context(|| format!("--json {}", p.display()))?;
    }
    let mode = ModeArg::task_mode(args.mode, &cfg);

    let node = format!("task-sender-{}", std::process::id());
    let domain = Domain::open(&args.domain, &node)?;
    let mut statuses = domain.recorder::<PlannerStatus>()?;
    let mut tasks = domain.outbox::<Task>()?;
    let newest = newest_status(&mut statuses, &args.domain)?;
    if let Some(t) = target {
        check_target_distance(&cfg, newest.ee_position_m, t).context("--target")?;
    }
    let task_id = args.id.unwrap_or_else(clock_id);
    let mut task = Task {
        task_id,
        target_m: target.unwrap_or(newest.ee_position_m),
        duration_s: args.duration,
        kind: if target.is_some() {
            TaskKind::Reach
        } else if args.gripper_width_m.is_some() {
            TaskKind::Grip
        } else {
            TaskKind::Stand
        } as u32,
        gripper_width_m: args.gripper_width_m.unwrap_or(0.0),
        gripper_effort_nm: if args.gripper_width_m.is_some() {
            args.gripper_effort_nm
        } else {
            0.0
        },
        mode: mode as u32,
        start_state_seq: 0,
        tolerance_m: args.tolerance_m.unwrap_or(0.0),
        timeout_s: args.timeout_s,
        hold_s: args.hold_s.unwrap_or(0.0),
        flags: if args.queue { task_options::QUEUE } else { 0 },
        ..Task::default()
    };
    if let Some(o) = &orientation {
        o.apply(&mut task);
    }
    let sent = tasks.send(&task)?;
    let t0 = Instant::now();
    println!(
        "task {task_id} sent to domain {} ({})",
        args.domain,
        match (target, args.gripper_width_m) {
            (Some(t), _) => format!("reach to {:.3}, {:.3}, {:.3} m", t[0], t[1], t[2]),
            (None, Some(w)) => format!(
                "grip to {:.1} mm at {} N m",
                w * 1e3,
                args.gripper_effort_nm
            ),
            (None, None) => "stand".to_owned(),
        }
    );

    let mut timeline = TaskTimeline::new();
    let mut latency_ns = None;
    // Once accepted, the wait is the task's own: its timeout, and its trajectory.
    let wait_limit = Duration::from_secs_f64(args.timeout_s + args.duration)
        + ANSWER_TIMEOUT
        + Duration::from_secs(if args.timeout_s == 0.0 { 86_400 } else { 0 });
    let end = loop {
        let mut finished = None;
        statuses.drain(|s| {
            if s.header.stamp_ns < sent.stamp_ns {
                return;
            }
            if latency_ns.is_none() && s.task_id == task_id {
                latency_ns = Some(s.header.stamp_ns - sent.stamp_ns);
            }
            for tr in timeline.observe(&s, t0.elapsed().as_secs_f64()) {
                if tr.task_id != task_id {
                    continue;
                }
                print_transition(&tr, &s);
                if tr.state.is_final() || (args.no_wait && tr.state == TaskState::Accepted) {
                    finished.get_or_insert(tr.state);
                }
            }
        })?;
        if let Some(state) = finished {
            break state;
        }
        let record = timeline.task(task_id);
        if record.is_none() && t0.elapsed() > ANSWER_TIMEOUT {
            return Err(TaskEnd {
                message: format!(
                    "task {task_id}: no answer from the planner of domain {} within {} s",
                    args.domain,
                    ANSWER_TIMEOUT.as_secs()
                ),
                code: 3,
            }
            .into());
        }
        if t0.elapsed() > wait_limit {
            break TaskState::None;
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    let record = timeline
        .task(task_id)
        .cloned()
        .context("the task's record")?;
    if let Some(p) = &args.json {
        let dt_ns = cfg.timing.dt_s * 1e9;
        let report = SendReport {
            domain: &args.domain,
            task: &record,
            active_latency_s: latency_ns.map(|n| n as f64 * 1e-9),
            active_latency_cycles: latency_ns.map(|n| n as f64 / dt_ns),
        };
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(n) = latency_ns {
        println!("  took effect {:.2} ms after it was sent", n as f64 * 1e-6);
    }
    match end {
        // A grip blocked on its way open is not where it was sent.
        TaskState::Settled if record.reason == TaskReason::Blocked.text() => Err(TaskEnd {
            message: format!("task {task_id} {}", record.outcome()),
            code: 1,
        }
        .into()),
        TaskState::Settled | TaskState::Accepted => Ok(()),
        TaskState::None => Err(TaskEnd {
            message: format!(
                "task {task_id} had not ended {:.0} s after it was sent",
                wait_limit.as_secs_f64()
            ),
            code: 1,
        }
        .into()),
        _ => Err(TaskEnd {
            message: format!("task {task_id} {}", record.outcome()),
            code: 1,
        }
        .into()),
    }
}

/// A task's transition as `tita task` prints it.
pub(crate) fn print_transition(tr: &recorder::tasks::Transition, s: &PlannerStatus) {
    let extra = if tr.reason.is_empty() {
        String::new()
    } else {
        format!(": {}", tr.reason)
    };
    let error = if s.task_id == tr.task_id && tr.state != TaskState::Accepted {
        format!(", EE {:.3} mm from the goal", s.task_error_m * 1e3)
    } else {
        String::new()
    };
    println!(
        "  {:>9} at +{:.3} s{extra}{error}",
        tr.state.name(),
        tr.time_s
    );
}

/// The newest status of the domain's planner; an error naming the domain when there is none,
/// or when it is old (the planner is not running cycles).
pub(crate) fn newest_status(
    statuses: &mut tita_ipc::Inbox<PlannerStatus>,
    domain: &str,
) -> Result<PlannerStatus> {
    let t0 = Instant::now();
    loop {
        let mut newest = None;
        statuses.drain(|s| newest = Some(s))?;
        if let Some(s) = newest {
            let age_ns = monotonic_ns().saturating_sub(s.header.stamp_ns);
            if age_ns > STATUS_STALE_NS {
                return Err(TaskEnd {
                    message: format!(
                        "task not sent: the planner of domain {domain} is not running cycles (its \
                         newest status is {:.1} s old: is its robot side running?)",
                        age_ns as f64 * 1e-9
                    ),
                    code: 3,
                }
                .into());
            }
            return Ok(s);
        }
        if t0.elapsed() > ANSWER_TIMEOUT {
            return Err(TaskEnd {
                message: format!(
                    "task not sent: no planner is running in domain {domain} (no status within {} s; \
                     start one with `tita run stand --pace realtime --domain {domain}`)",
                    ANSWER_TIMEOUT.as_secs()
                ),
                code: 3,
            }
            .into());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A task id from the clock: distinct between senders of one domain in practice.
pub(crate) fn clock_id() -> u64 {
    let ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(1);
    // Keep clear of the small ids `tita run` uses.
    (ns >> 10).max(1 << 20)
}
