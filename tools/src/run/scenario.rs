//! The scenarios and the run loop.

use std::fs::File;
use std::io::{BufRead, BufReader, IsTerminal};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use planner_svc::qp::record::QpRecord;
use planner_svc::reach::paper_reach_target;
use shared_types::config::Config;
use shared_types::joints::{ARM_JOINTS, LEG_JOINTS};
use shared_types::msg::{PlannerStatus, RobotState, Task, TaskKind, TaskMode};
use tita_model::JointRange;

use super::launch::{deliver_task, Ports, ServiceProcess, Session};
use super::live_tasks::LiveTasks;
use super::report::{
    Ending, PlannerCounters, Problem, QpDumpSummary, RecordingArtifact, RobotSideSummary,
    RobotSummary, RunContext, RunEnd, RunStats, RunSummary, STEADY_WINDOW_S,
};
use super::robot::RobotKind;
use super::steps::{self, Step};
use super::trace::TraceWriter;
use crate::cycles::{record, CycleRecord, Decimated, PLOT_POINTS};
use crate::figure::write_plot;
use crate::record::{view_options, ViewThread, WriterThread};
use crate::task::orientation as task_orientation;
use recorder::join::{Cycle, CycleJoin};
use recorder::tasks::{TaskTimeline, Transition};
use recorder::{RecordOptions, Sample};

/// What to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Scenario {
    /// The paper's experiment: the EE from its start to world x = 2.0, z = 0.8 (y of the start).
    Reach,
    /// No task: the robot stands.
    Stand,
    /// The steps of a scenario file (`tita run scenario FILE.toml`; see `scenarios/`).
    #[value(name = "scenario")]
    File,
}

impl Scenario {
    /// As on the command line (and in `result.json`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Reach => "reach",
            Self::Stand => "stand",
            Self::File => "scenario",
        }
    }
}

/// Pacing of the robot side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PaceArg {
    /// State k, then wait for the command answering k, then step: deterministic, fast.
    Lockstep,
    /// Steps on absolute 1 ms deadlines, holds the last command.
    Realtime,
}

/// EE-task formulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    Auto,
    Hard,
    Soft,
}

impl ModeArg {
    /// The wire mode of `arg`; without one, the configuration's `planner.mode`.
    pub fn task_mode(arg: Option<Self>, cfg: &Config) -> TaskMode {
        match arg {
            Some(Self::Auto) => TaskMode::Auto,
            Some(Self::Hard) => TaskMode::Hard,
            Some(Self::Soft) => TaskMode::Soft,
            None => TaskMode::from(cfg.planner.mode),
        }
    }
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The scenario.
    #[arg(value_enum, default_value_t = Scenario::Reach)]
    scenario: Scenario,
    /// The scenario file (with `scenario`): `[[step]]` tables of `reach`, `hold`, `home`,
    /// `waypoints`.
    #[arg(value_name = "FILE.toml")]
    file: Option<PathBuf>,
    /// EE target in the world, m (reach only; default x = 2.0, z = 0.8, y of the start).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    target: Option<String>,
    /// The tool's orientation in the world, roll, pitch, yaw (the URDF's convention), rad
    /// (reach only; needs `planner.problem = "whole-arm"`). Tool down: `0,3.14159,0`.
    #[arg(long, value_name = "R,P,Y", allow_hyphen_values = true)]
    orientation: Option<String>,
    /// Which rotations of `--orientation` count: `all`, `point` (the tool's approach axis, its
    /// roll free) or tool axes such as `xy` (default: all).
    #[arg(long, value_name = "MASK")]
    orientation_mask: Option<String>,
    /// Simulated duration after the task starts, s (default 12; a scenario ends once its last
    /// step has settled and held for the steady-state window, at most after this, default
    /// 600).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Pacing of the robot side (default: lockstep with `--robot sim`, real time with
    /// `--robot bridge`, which has no lockstep).
    #[arg(long, value_enum)]
    pace: Option<PaceArg>,
    /// What stands in for the robot: the simulator on the stack's services, or the bridge to
    /// the real robot driving the emulated robot through the robot's own interfaces (ROS 2 on
    /// 127.0.0.1, CAN frames over UDP).
    #[arg(long, value_enum, default_value_t = RobotKind::Sim)]
    robot: RobotKind,
    /// With `--robot bridge`: have the emulated robot inject a fault at a time on its clock,
    /// KIND@SECONDS (`robot-emulator --inject`: arm-over-limit[:J1..J6], arm-feedback-silence,
    /// joint-states-silence, imu-silence, odometry-silence, can-garbage; repeatable). The robot starts its
    /// clock before the run's first cycle (the bridge's start-up comes first).
    #[arg(long, value_name = "KIND@S")]
    inject: Vec<robot_emulator::Injection>,
    /// EE-task mode (default: the configuration's `planner.mode`).
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// iceoryx2 domain of this run (default: a new one per run).
    #[arg(long)]
    domain: Option<String>,
    /// Overwrite the run already in `--out`.
    #[arg(long)]
    force: bool,
    /// Output folder (default: a new folder under `runs/`; one that holds a run already is
    /// refused without `--force`).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Also write the result JSON here.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Have the planner write the QPs it solved to FILE, one JSON object per line (keys
    /// `cycle`, `kind`, `P`, `q`, `A_eq`, `b_eq`, `C`, `l`, `u`, `solver`, `status`, `x`), to
    /// re-solve a cycle with any QP solver.
    #[arg(long, value_name = "FILE")]
    dump_qp: Option<PathBuf>,
    /// With `--dump-qp`: every Nth cycle only.
    #[arg(long, value_name = "N", default_value_t = 1, requires = "dump_qp",
          value_parser = clap::value_parser!(u64).range(1..))]
    dump_qp_every: u64,
    /// Record every task, state, command and status as MCAP here (default: `run.mcap` in the
    /// run's folder); `tita replay` and `tita plot` read it, Foxglove opens it.
    #[arg(long, value_name = "FILE.mcap", conflicts_with = "no_record")]
    record: Option<PathBuf>,
    /// Do not record the run as MCAP.
    #[arg(long)]
    no_record: bool,
    /// Serve the run live to Foxglove over WebSocket (`ws://127.0.0.1:PORT`) while it runs.
    #[arg(long)]
    live: bool,
    /// Port of `--live` (0: any free port).
    #[arg(long, default_value_t = 8765, requires = "live")]
    live_port: u16,
    /// Address `--live` listens on (a viewer on another machine: that machine's side of this
    /// host's address, or 0.0.0.0 for every interface).
    #[arg(
        long,
        default_value = "127.0.0.1",
        value_name = "ADDRESS",
        requires = "live"
    )]
    live_host: std::net::IpAddr,
    /// Take targets from the viewer: `--live` advertises the client channel `/task_request`
    /// (JSON `{"target": [x, y, z]}`, schema `tita.TaskRequest`) for Foxglove's Publish panel;
    /// each request becomes a reach task of the run.
    #[arg(long, requires = "live")]
    live_tasks: bool,
    /// Start the ROS 2 gateway (`ros-gateway`) beside the services: PoseStamped goals on
    /// `<ns>/ee/target_pose`; joint states, `/tf`, the EE pose and the task status out
    /// (`[gateway]` of the configuration).
    #[arg(long)]
    ros: bool,
    /// The gateway's ROS namespace (default: `gateway.namespace`).
    #[arg(long, value_name = "NS", requires = "ros")]
    namespace: Option<String>,
}

/// `X,Y,Z` as three finite numbers.
pub fn parse_target(text: &str) -> Result<[f64; 3]> {
    parse_three(text, "--target", "values X,Y,Z")
}

/// Three comma-separated finite numbers, the argument `what` of the form `form` (named in the
/// errors).
pub fn parse_three(text: &str, what: &str, form: &str) -> Result<[f64; 3]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        bail!("{what} needs 3 comma-separated {form}, got {}", parts.len());
    }
    let mut v = [0.0; 3];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .with_context(|| format!("{what} value {} ({p:?}) is not a finite number", i + 1))?;
    }
    Ok(v)
}

/// How long both services may take to come up.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);
/// A robot side that has published and then publishes nothing for this long has stopped.
const STATE_SILENCE_LIMIT: Duration = Duration::from_secs(5);
/// How much longer than the base's silence rule (`bridge.base.robot_command_silence_s`) the
/// emulated robot lives on after its bridge died, s: long enough to brake from the reach's
/// 0.5 m/s (a 0.5 s linger left it at 0.06 m/s).
const BRIDGE_DEATH_LINGER_S: f64 = 1.5;
/// Longest run `tita run` accepts, s. Memory stays flat; `run.csv` and `timing.csv` grow by
/// about 190 B per cycle (0.7 GB per hour at 1 kHz): a day of recording is about 16 GB.
const MAX_DURATION_S: f64 = 86_400.0;
/// States waiting for their answer, and recent commands and statuses (4 s at 1 kHz). A state
/// left unanswered this long is recorded as unanswered.
const PENDING_STATES: usize = 4096;
/// Longest a scenario runs without `--duration`, s.
const SCENARIO_MAX_DURATION_S: f64 = 600.0;

/// The run's folder, refused if it holds a run already (unless `--force`); created later, once
/// every check has passed.
fn out_dir(args: &RunArgs) -> Result<PathBuf> {
    let dir = match &args.out {
        Some(d) => d.clone(),
        None => {
            let secs = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            PathBuf::from("runs").join(format!(
                "{}-{secs}-{}",
                args.scenario.name(),
                std::process::id()
            ))
        }
    };
    if !args.force {
        if let Some(f) = ["result.json", "run.csv", "run.mcap"]
            .iter()
            .find(|f| dir.join(f).exists())
        {
            bail!(
                "--out {} holds a run already ({f}): choose another folder, or pass --force to \
                 overwrite it",
                dir.display()
            );
        }
    }
    Ok(dir)
}

pub fn run(args: &RunArgs, config: Option<&Path>) -> Result<()> {
    let duration = args.duration.unwrap_or(match args.scenario {
        Scenario::File => SCENARIO_MAX_DURATION_S,
        _ => 12.0,
    });
    if !(duration.is_finite() && duration > 0.0) {
        bail!("--duration must be a positive number of seconds, got {duration}");
    }
    // The trace is streamed to disk (about 190 B per cycle).
    if duration > MAX_DURATION_S {
        bail!(
            "--duration {duration} s is longer than a run records ({MAX_DURATION_S} s, about 16 \
             GB of trace at 1 kHz); for longer soak tests run the services directly \
             (planner-svc, sim-svc) and watch them with `tita jitter e2e`"
        );
    }
    match (args.scenario, &args.file) {
        (Scenario::File, None) => bail!("`tita run scenario` needs the scenario file: FILE.toml"),
        (Scenario::File, Some(_)) | (_, None) => {}
        (_, Some(f)) => bail!(
            "{} given to the {} scenario: a file goes with `tita run scenario FILE.toml`",
            f.display(),
            args.scenario.name()
        ),
    }
    let dir = out_dir(args)?;
    // Refuse an unwritable --json before anything starts.
    if let Some(p) = &args.json {
        std::fs::File::create(p).with_context(|| format!("--json {}", p.display()))?;
    }
    // The planner writes the dump; the path it gets is absolute.
    let dump_path = match &args.dump_qp {
        Some(p) => {
            std::fs::File::create(p).with_context(|| format!("--dump-qp {}", p.display()))?;
            Some(std::path::absolute(p).with_context(|| format!("--dump-qp {}", p.display()))?)
        }
        None => None,
    };
    let pace = args.pace.unwrap_or(match args.robot {
        RobotKind::Sim => PaceArg::Lockstep,
        RobotKind::Bridge => PaceArg::Realtime,
    });
    if args.robot == RobotKind::Bridge && pace == PaceArg::Lockstep {
        bail!(
            "--pace lockstep is not possible with --robot bridge: the robot's interfaces do not \
             wait for the planner (use --pace realtime, the default there)"
        );
    }
    if !args.inject.is_empty() && args.robot != RobotKind::Bridge {
        bail!("--inject needs --robot bridge (the emulated robot injects the faults)");
    }
    let target_arg = args.target.as_deref().map(parse_target).transpose()?;
    if args.scenario != Scenario::Reach && target_arg.is_some() {
        bail!("--target applies to the reach scenario only");
    }
    let cfg = Config::load(config)?;
    let orientation = task_orientation::from_args(
        args.orientation.as_deref(),
        args.orientation_mask.as_deref(),
    )?;
    if args.scenario != Scenario::Reach && orientation.is_some() {
        bail!("--orientation applies to the reach scenario only (a scenario file's reach steps take `orientation`)");
    }
    let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
    let tree = tita_model::JointTree::from_urdf_str(&urdf)?;
    let (leg_ranges, arm_ranges) = (tree.ranges_of(&LEG_JOINTS), tree.ranges_of(&ARM_JOINTS));
    // The postures the planner and the robot side check against the URDF, before either starts.
    let model = tita_model::RobotModel::from_urdf_str(&urdf)?;
    model.check_postures(&cfg.robot)?;
    let home_tcp = home_tcp_m(&cfg, &urdf)?;
    let mode = ModeArg::task_mode(args.mode, &cfg);
    // The run's steps: a reach or a stand is one; a scenario file's are checked before
    // anything starts.
    let mut steps = match (args.scenario, &args.file) {
        (Scenario::File, Some(file)) => steps::load(
            file,
            &steps::StepLimits {
                home_m: home_tcp,
                max_target_distance_m: cfg.task.max_target_distance_m,
                mode,
                gripper_stroke_m: model.gripper_stroke_m,
            },
        )?,
        _ => {
            let (kind, target_m) = match args.scenario {
                Scenario::Stand => (TaskKind::Stand, home_tcp),
                _ => (
                    TaskKind::Reach,
                    target_arg.unwrap_or_else(|| paper_reach_target(home_tcp)),
                ),
            };
            // The workspace a task may ask for: refused before anything starts (the planner
            // would refuse it too).
            check_target_distance(&cfg, home_tcp, target_m).context("--target")?;
            let mut task = reach_task(0, kind, target_m, mode);
            if let Some(o) = &orientation {
                o.apply(&mut task);
            }
            vec![Step {
                kind: if kind == TaskKind::Reach {
                    "reach"
                } else {
                    "stand"
                },
                tasks: vec![task],
            }]
        }
    };
    if let Some(n) = steps
        .iter()
        .position(|s| s.tasks.iter().any(|t| t.orientation_mask != 0))
    {
        let what = match args.scenario {
            Scenario::File => format!("step {} asks for an orientation", n + 1),
            _ => "--orientation".to_owned(),
        };
        task_orientation::check_problem(&cfg, &what)?;
    }
    steps::assign_tasks(&mut steps, 1);
    let step_tasks: Vec<Task> = steps.iter().flat_map(|s| s.tasks.clone()).collect();
    let task = step_tasks[0];
    let target_m = task.target_m;

    let domain_name = args
        .domain
        .clone()
        .unwrap_or_else(|| format!("tita-run-{}", std::process::id()));
    let gateway_bin = args
        .ros
        .then(|| super::launch::sibling_binary("ros-gateway"))
        .transpose()?;
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let Session {
        domain: _domain,
        stop,
        ports,
        launcher,
    } = Session::open(&domain_name, config, &cfg, args.robot)?;
    let Ports {
        mut tasks,
        mut sent_tasks,
        mut states,
        mut commands,
        mut statuses,
    } = ports;

    // The recording and the live view get every sample on their own threads: the run's
    // draining never waits for them.
    let record_path =
        (!args.no_record).then(|| args.record.clone().unwrap_or_else(|| dir.join("run.mcap")));
    let recording = match &record_path {
        Some(p) => {
            let mut opts = RecordOptions::new(&domain_name, &urdf);
            opts.config = crate::record::config_overlay(config)?;
            Some(
                WriterThread::start(p, &opts)
                    .with_context(|| format!("--record {}", p.display()))?,
            )
        }
        None => None,
    };
    let mut live_tasks = args
        .live_tasks
        .then(|| LiveTasks::new(TaskMode::from(cfg.planner.mode)));
    let live = if args.live {
        let host = args.live_host.to_string();
        let mut opts = view_options(&domain_name, &urdf, &host, args.live_port, 1024);
        opts.task_requests = live_tasks.as_ref().map(|l| l.requests.clone());
        Some(ViewThread::start(&opts)?)
    } else {
        None
    };
    let forward = |s: Sample| {
        if let Some(r) = &recording {
            r.send(s);
        }
        if let Some(l) = &live {
            l.send(s);
        }
    };

    // The planner first, the task handed over, then the robot side.
    let mut planner_args = Vec::new();
    if let Some(p) = &dump_path {
        planner_args.push("--dump-qp".into());
        planner_args.push(p.display().to_string());
        planner_args.push("--dump-qp-every".into());
        planner_args.push(args.dump_qp_every.to_string());
    }
    let mut planner = launcher.start_planner(&planner_args, &dir)?;
    // Every copy sent (until the planner took one) is recorded, as sent, from the domain's
    // task service (with the tasks of other senders).
    deliver_task(
        &mut tasks,
        &task,
        &mut planner,
        &stop,
        STARTUP_TIMEOUT,
        |_| {},
    )?;
    // The later steps queued behind the first, before the robot side starts.
    for t in &step_tasks[1..] {
        tasks.send(t)?;
    }
    let mut robot_side = launcher.start_robot(pace == PaceArg::Lockstep, &args.inject, &dir)?;
    let mut gateway = match &gateway_bin {
        Some(bin) => {
            let mut gateway_args = launcher.service_args().to_vec();
            if let Some(ns) = &args.namespace {
                gateway_args.extend(["--namespace".to_owned(), ns.clone()]);
            }
            Some(ServiceProcess::start(
                "ros-gateway",
                bin,
                &gateway_args,
                &dir.join("ros-gateway.log"),
            )?)
        }
        None => None,
    };
    println!(
        "tita run: domain {domain_name}: planner-svc (pid {}), {}{}",
        planner.pid().unwrap_or(0),
        robot_side.describe(),
        gateway.as_ref().map_or(String::new(), |g| format!(
            ", ros-gateway (pid {})",
            g.pid().unwrap_or(0)
        ))
    );

    let progress = std::io::stdout().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new((duration * 1000.0) as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {msg} [{bar:40}] {pos}/{len} ms sim time",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message(args.scenario.name());
        bar
    });

    let csv_path = dir.join("run.csv");
    let plot_path = dir.join("run.png");
    let mut ctx = RunContext::new(
        &cfg,
        args.scenario.name(),
        &format!("{pace:?}").to_lowercase(),
        &format!("{mode:?}").to_lowercase(),
        // A stand holds the EE where it is at the first cycle.
        (task.kind == TaskKind::Reach as u32).then_some(target_m),
        // The watchdog of the robot side that runs: the simulator's or the bridge's.
        match args.robot {
            RobotKind::Sim => cfg.sim.watchdog_timeout_s,
            RobotKind::Bridge => cfg.bridge.watchdog_timeout_s,
        },
    );
    ctx.plot_path = plot_path.display().to_string();
    ctx.csv_path = csv_path.display().to_string();
    let mut sink = Sink {
        trace: TraceWriter::create(&csv_path, &dir.join("timing.csv"))?,
        stats: RunStats::new(&ctx)?,
        plot: Decimated::new(PLOT_POINTS),
        tasks: TaskTimeline::new(),
        transitions: Vec::new(),
    };

    // Record: every robot state is a cycle, joined with the command and status answering it
    // (recorder::join). Memory is fixed: the join's queues are bounded rings.
    let mut join = CycleJoin::new(PENDING_STATES);
    let mut first_state: Option<RobotState> = None;
    let mut last_state: Option<RobotState> = None;
    let mut last_status: Option<PlannerStatus> = None;
    // The task's first cycle, then one per period for the duration.
    let cycles_wanted = (duration / cfg.timing.dt_s).round() as u64 + 1;
    // A scenario ends this long after its last step ended (the steady-state window).
    let mut steps_done_at: Option<f64> = None;
    let mut last_progress = Instant::now();
    let mut last_state_wall = Instant::now();
    let run_wall = Instant::now();
    // How the loop ended, and what the launcher saw go wrong.
    let mut ending = Ending::Completed;
    let mut found: Vec<Problem> = Vec::new();
    // The service that died, if one did.
    let mut died: Option<String> = None;
    let mut gateway_died = false;
    // The first error of writing a cycle out, from inside the join's callbacks.
    let mut sink_error: Option<anyhow::Error> = None;
    // Robot time since the first state, s (what the report's times count from).
    let robot_time = |first: &Option<RobotState>, last: &Option<RobotState>| match (first, last) {
        (Some(f), Some(l)) => l.time_s - f.time_s,
        _ => 0.0,
    };
    while sink.stats.cycles() < cycles_wanted {
        if stop.load(Ordering::Relaxed) {
            ending = Ending::Interrupted;
            found.push(Problem::reported(
                format!(
                    "interrupted (SIGINT or SIGTERM) at {:.3} s of robot time",
                    robot_time(&first_state, &last_state)
                ),
                false,
            ));
            break;
        }
        let mut exited = None;
        for svc in std::iter::once(&mut planner).chain(robot_side.services_mut()) {
            if let Some(status) = svc.exited()? {
                exited = Some((svc.name().to_owned(), status, svc.log_tail(1)));
                break;
            }
        }
        // The gateway is the run's ROS 2 face, not part of its loop: its death is a fault
        // named when it happens, and the run goes on.
        if let Some(g) = gateway.as_mut().filter(|_| !gateway_died) {
            if let Some(status) = g.exited()? {
                found.push(Problem::failing(format!(
                    "{} died at {:.3} s of robot time ({status}); the last line of its log: {}",
                    g.name(),
                    robot_time(&first_state, &last_state),
                    g.log_tail(1)
                )));
                gateway_died = true;
            }
        }
        if let Some((name, status, tail)) = exited {
            ending = Ending::Cut;
            found.push(Problem::failing(format!(
                "{name} died at {:.3} s of robot time ({status}); the last line of its log: {}",
                robot_time(&first_state, &last_state),
                if tail.is_empty() { "(empty)" } else { &tail }
            )));
            died = Some(name);
            break;
        }
        sent_tasks.drain(|t| forward(Sample::Task(t)))?;
        statuses.drain(|s| {
            forward(Sample::Status(s));
            last_status = Some(s);
            join.status(s);
        })?;
        if let Some(l) = live_tasks.as_mut() {
            let ee_m = last_status.map_or(home_tcp, |s| s.ee_position_m);
            for t in l.take(|r| {
                check_target_distance(&cfg, ee_m, r.target)
                    .map(|_| ())
                    .map_err(|e| format!("{e:#}"))
            }) {
                tasks.send(&t)?;
                println!(
                    "  task {}: requested by the live view: reach to {:.3}, {:.3}, {:.3} m",
                    t.task_id, t.target_m[0], t.target_m[1], t.target_m[2]
                );
            }
        }
        let got = states.drain(|s| {
            forward(Sample::State(s));
            first_state.get_or_insert(s);
            last_state = Some(s);
            join.state(s, &mut |c| {
                sink.add_cycle(&c, &leg_ranges, &arm_ranges, &mut sink_error)
            });
        })?;
        commands.drain(|c| {
            forward(Sample::Command(c));
            join.command(c);
        })?;
        let left = cycles_wanted.saturating_sub(sink.stats.cycles());
        join.drain(left, &mut |c| {
            sink.add_cycle(&c, &leg_ranges, &arm_ranges, &mut sink_error)
        });
        if let Some(e) = sink_error.take() {
            return Err(e);
        }
        if args.scenario == Scenario::File {
            let done = step_tasks.iter().all(|t| {
                sink.tasks
                    .task(t.task_id)
                    .is_some_and(|r| r.state.is_final())
            });
            let now = last_state.map_or(0.0, |s| s.time_s);
            match steps_done_at {
                None if done => steps_done_at = Some(now),
                Some(t) if now - t >= STEADY_WINDOW_S => break,
                _ => {}
            }
        }
        for tr in sink.transitions.drain(..) {
            let line = format!(
                "  task {}: {} at {:.3} s{}",
                tr.task_id,
                tr.state.name(),
                tr.time_s - first_state.map_or(0.0, |f| f.time_s),
                if tr.reason.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", tr.reason)
                }
            );
            match &progress {
                Some(bar) => bar.println(line),
                None => println!("{line}"),
            }
        }
        if got > 0 {
            last_state_wall = Instant::now();
        } else {
            let (limit, when) = if first_state.is_none() {
                (STARTUP_TIMEOUT, "of the start")
            } else {
                (STATE_SILENCE_LIMIT, "of its last state")
            };
            if last_state_wall.elapsed() > limit {
                let source = robot_side.state_source();
                ending = Ending::Cut;
                found.push(Problem::failing(format!(
                    "no state from {} within {} s {when}; the last line of its log: {}",
                    source.name(),
                    limit.as_secs(),
                    source.log_tail(1)
                )));
                break;
            }
        }
        if let Some(bar) = &progress {
            if last_progress.elapsed() > Duration::from_millis(100) {
                let sim_elapsed_s = sink.stats.cycles() as f64 * cfg.timing.dt_s;
                bar.set_position((sim_elapsed_s * 1000.0) as u64);
                last_progress = Instant::now();
            }
        }
        if got == 0 {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
    let wall_time_s = run_wall.elapsed().as_secs_f64();
    if let Some(bar) = &progress {
        bar.finish_and_clear();
    }
    // The cycles already joined are the run; what is still pending answers nothing more.
    let left = cycles_wanted.saturating_sub(sink.stats.cycles());
    if ending != Ending::Completed {
        join.flush(left, &mut |c| {
            sink.add_cycle(&c, &leg_ranges, &arm_ranges, &mut sink_error)
        });
    }
    if died.as_deref() == Some("robot-bridge") {
        // The robot outlives its bridge: let the base's own silence rule act (and the report
        // say what the robot did) before the emulated robot is stopped.
        std::thread::sleep(Duration::from_secs_f64(
            cfg.bridge.base.robot_command_silence_s + BRIDGE_DEATH_LINGER_S,
        ));
    }
    let planner_exit = planner.stop(Duration::from_secs(3))?;
    let mut exits = vec![(planner.name().to_owned(), planner_exit)];
    exits.extend(robot_side.stop(Duration::from_secs(3))?);
    if let Some(g) = gateway.as_mut() {
        exits.push((g.name().to_owned(), g.stop(Duration::from_secs(3))?));
    }
    // What the services published before they stopped goes into the recording too.
    sent_tasks.drain(|t| forward(Sample::Task(t)))?;
    statuses.drain(|s| forward(Sample::Status(s)))?;
    states.drain(|s| forward(Sample::State(s)))?;
    commands.drain(|c| forward(Sample::Command(c)))?;
    if let Some(l) = live {
        let dropped = l.dropped();
        l.finish()?;
        if dropped > 0 {
            eprintln!(
                "tita run --live: {dropped} samples were dropped for the viewer (it fell behind)"
            );
        }
    }
    let recording = recording
        .map(|r| -> Result<RecordingArtifact> {
            let s = r.finish()?;
            Ok(RecordingArtifact {
                file: s.path.display().to_string(),
                bytes: s.bytes,
                messages: s
                    .services
                    .iter()
                    .map(|(k, c)| (k.clone(), c.received))
                    .collect(),
                missing: s.services.values().map(|c| c.missing).sum(),
            })
        })
        .transpose()?;

    let robot = last_state.map_or(RobotSummary::default(), |s| RobotSummary::from_state(&s));
    let planner_counters = last_status.map_or(PlannerCounters::default(), |s| {
        PlannerCounters::from_status(&s)
    });
    for (name, exit) in &exits {
        let gateway_name = gateway.as_ref().map(|g| g.name());
        if died.as_deref() == Some(name.as_str())
            || (gateway_died && gateway_name == Some(name.as_str()))
        {
            continue;
        }
        let tail = if name == planner.name() {
            planner.log_tail(1)
        } else if let Some(g) = gateway.as_ref().filter(|g| g.name() == name) {
            g.log_tail(1)
        } else {
            robot_side.log_tail(name, 1)
        };
        match exit {
            Some(status) if status.success() => {}
            Some(status) => found.push(Problem::failing(format!(
                "{name} did not stop cleanly ({status}): {tail}"
            ))),
            None => found.push(Problem::failing(format!("{name} was gone at the end"))),
        }
    }
    let robot_side_summary = robot_side.summary();
    found.extend(injections_not_fired(&args.inject, &robot_side_summary));
    found.extend(bad_traffic(
        &robot_side_summary,
        cfg.verdict.bad_traffic_per_s_max,
    ));
    if died.as_deref() == Some("robot-bridge") {
        found.extend(robot_after_bridge_death(&robot_side_summary));
    }
    let qp_dump = dump_path
        .map(|p| qp_dump_summary(&p, args.dump_qp_every))
        .transpose()?;
    if let Some(l) = &live_tasks {
        if l.refused > 0 {
            found.push(Problem::failing(format!(
                "task requests from the live view refused: {} (the first: {})",
                l.refused,
                l.first_refusal.as_deref().unwrap_or("")
            )));
        }
        let dropped = l.requests.dropped();
        if dropped > 0 {
            found.push(Problem::failing(format!(
                "task requests from the live view dropped: {dropped} (more than the run took \
                 between two looks)"
            )));
        }
    }
    if sink.tasks.lost() > 0 {
        found.push(Problem::reported(
            format!(
                "{} task lifecycle events not carried by the statuses (more than {} in one \
                 cycle); the tasks' records hold what the statuses showed",
                sink.tasks.lost(),
                shared_types::msg::TASK_EVENTS_KEPT
            ),
            false,
        ));
    }
    let t0 = first_state.map_or(0.0, |f| f.time_s);
    // In the order of their ids (the run's own count from 1; `tita task send`'s come from
    // the clock), not of the statuses that first named them.
    let mut tasks_seen: Vec<_> = sink
        .tasks
        .tasks()
        .iter()
        .map(|r| r.relative_to(t0))
        .collect();
    tasks_seen.sort_by_key(|r| r.task_id);
    let Sink {
        trace, stats, plot, ..
    } = sink;
    trace.finish()?;
    write_plot(plot.points(), ctx.target_m, &plot_path)?;
    let summary = stats.finish(&RunEnd {
        wall_time_s,
        robot,
        planner: planner_counters,
        problems: found,
        ending,
        qp_dump,
        robot_side: robot_side_summary,
        recording,
        steps: steps::report(&steps, &tasks_seen),
        tasks: tasks_seen,
    })?;
    let text = serde_json::to_string_pretty(&summary)?;
    std::fs::write(dir.join("result.json"), &text)?;
    if let Some(p) = &args.json {
        std::fs::write(p, &text).with_context(|| format!("writing {}", p.display()))?;
    }
    print_summary(&summary, &dir);
    if summary.verdict != "pass" {
        return Err(VerdictError {
            verdict: summary.verdict.clone(),
            failures: summary.failures.clone(),
        }
        .into());
    }
    Ok(())
}

/// Injections asked for (`--inject`) that the emulated robot never fired: a fault the run did
/// not exercise fails it, by name.
fn injections_not_fired(
    asked: &[robot_emulator::Injection],
    side: &RobotSideSummary,
) -> Vec<Problem> {
    let fired: Vec<String> = side
        .emulator
        .as_ref()
        .and_then(|e| e["injected"].as_array())
        .map(|a| {
            a.iter()
                .filter_map(|v| v.as_str().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default();
    let robot_time_s = side
        .emulator
        .as_ref()
        .and_then(|e| e["time_s"].as_f64())
        .unwrap_or(0.0);
    asked
        .iter()
        .map(|i| format!("{}@{}", i.kind, i.at_s))
        .filter(|i| !fired.contains(i))
        .map(|i| {
            Problem::failing(format!(
                "injection {i} never fired (the robot's clock ended at {robot_time_s:.3} s)"
            ))
        })
        .collect()
}

/// The bridge's count of what came in on the robot's interfaces that was not the robot's
/// traffic (`robot-bridge --stats-json`, `bad_traffic`): reported when there is any, failing
/// above `max_per_s` over the bridge's run (`verdict.bad_traffic_per_s_max`).
fn bad_traffic(side: &RobotSideSummary, max_per_s: f64) -> Option<Problem> {
    let stats = side.bridge.as_ref()?;
    let bad: robot_bridge::BadTraffic =
        serde_json::from_value(stats["bad_traffic"].clone()).ok()?;
    if bad.total() == 0 {
        return None;
    }
    let elapsed_s = stats["elapsed_s"].as_f64().unwrap_or(f64::NAN);
    let rate = bad.total() as f64 / elapsed_s;
    Some(Problem::reported(
        format!(
            "bad traffic on the robot's interfaces: {} malformed, {} unknown-id, {} invalid and \
             {} out-of-place CAN frames, {} rejected DDS samples ({rate:.1} per s over {elapsed_s:.1} s; \
             verdict.bad_traffic_per_s_max = {max_per_s})",
            bad.can_malformed, bad.can_unknown_id, bad.can_invalid, bad.can_out_of_place, bad.dds_rejected,
        ),
        // Without the bridge's run time the rate is unknown: judged as too high.
        rate.is_nan() || rate > max_per_s,
    ))
}

/// A base slower than this has stopped, m/s.
const STOPPED_SPEED_MPS: f64 = 0.05;

/// What the emulated robot did after its bridge died (its own report): the base's silence
/// stop, its final speed. A base that did not stop by its own rule fails the run besides the
/// death.
fn robot_after_bridge_death(side: &RobotSideSummary) -> Vec<Problem> {
    let Some(e) = &side.emulator else {
        return vec![Problem::failing(
            "robot-bridge died and the emulated robot left no report",
        )];
    };
    let stops = e["base_silence_stops"].as_u64().unwrap_or(0);
    let speed = e["final_forward_speed_mps"].as_f64().unwrap_or(f64::NAN);
    vec![Problem::reported(
        format!(
            "after robot-bridge died the base {} by its own silence rule ({stops} silence stops), \
             final forward speed {speed:.3} m/s",
            match (stops > 0, speed.abs() <= STOPPED_SPEED_MPS) {
                (true, true) => "stopped",
                (true, false) => "braked but was still rolling",
                (false, _) => "did not stop",
            }
        ),
        stops == 0 || speed.abs() > STOPPED_SPEED_MPS,
    )]
}

/// A run that did not pass: its verdict and what failed it; `tita` exits with
/// [`VerdictError::exit_code`].
#[derive(Debug, thiserror::Error)]
#[error("verdict {verdict}{}", if failures.is_empty() { String::new() } else { format!(": {}", failures.join(", ")) })]
pub struct VerdictError {
    pub verdict: String,
    pub failures: Vec<String>,
}

impl VerdictError {
    /// `fail` 1, `incomplete` 3, `interrupted` 130 (as a shell reports SIGINT).
    pub fn exit_code(&self) -> u8 {
        match self.verdict.as_str() {
            "incomplete" => 3,
            "interrupted" => 130,
            _ => 1,
        }
    }
}

/// Counts the cycles and problems of a QP dump, checking that every line is a record.
fn qp_dump_summary(path: &Path, every: u64) -> Result<QpDumpSummary> {
    let file =
        File::open(path).with_context(|| format!("reading the QP dump {}", path.display()))?;
    let mut summary = QpDumpSummary {
        file: path.display().to_string(),
        every,
        ..QpDumpSummary::default()
    };
    let mut last_cycle = None;
    for (i, line) in BufReader::new(file).lines().enumerate() {
        let line = line.with_context(|| format!("reading the QP dump {}", path.display()))?;
        let record = QpRecord::from_json_line(&line)
            .with_context(|| format!("QP dump {} line {}", path.display(), i + 1))?;
        summary.records += 1;
        if last_cycle != Some(record.cycle) {
            summary.cycles += 1;
            last_cycle = Some(record.cycle);
        }
    }
    Ok(summary)
}

/// Where each recorded cycle goes: the files, the summary, the plot.
struct Sink {
    trace: TraceWriter,
    stats: RunStats,
    plot: Decimated,
    /// Every task's lifecycle, from the statuses of the joined cycles (robot time).
    tasks: TaskTimeline,
    /// Transitions not printed yet.
    transitions: Vec<Transition>,
}

impl Sink {
    fn add(&mut self, r: &CycleRecord) -> Result<()> {
        self.trace.write(r)?;
        self.stats.add(r);
        self.plot.push(r);
        Ok(())
    }

    /// Adds a joined cycle; the first error is kept in `error` (the join's callbacks cannot
    /// return one).
    fn add_cycle(
        &mut self,
        c: &Cycle,
        leg_ranges: &[(usize, JointRange)],
        arm_ranges: &[(usize, JointRange)],
        error: &mut Option<anyhow::Error>,
    ) {
        let v_plan = c.command.map_or(f64::NAN, |c| c.forward_speed_mps);
        if let Some(s) = &c.status {
            let seen = self.tasks.observe(s, c.state.time_s);
            self.transitions.extend(seen);
        }
        let r = record(&c.state, c.status.as_ref(), v_plan, leg_ranges, arm_ranges);
        if let Err(e) = self.add(&r) {
            error.get_or_insert(e);
        }
    }
}

fn print_summary(s: &RunSummary, dir: &Path) {
    println!(
        "{} ({}, {}): {:.2} s simulated in {:.2} s wall ({:.1}x real time), {} cycles{}",
        s.scenario,
        s.pace,
        s.mode,
        s.sim_time_s,
        s.wall_time_s,
        s.realtime_factor,
        s.cycles,
        if s.fell { ", FELL" } else { "" }
    );
    let e = &s.ee;
    println!(
        "  EE final error  x {:+.2} mm  y {:+.2} mm  z {:+.2} mm; steady max x {:.2} z {:.2} mm; tracking rms {:.2} mm, max {:.2} mm",
        e.final_error_m[0] * 1e3,
        e.final_error_m[1] * 1e3,
        e.final_error_m[2] * 1e3,
        e.steady_error_max_m[0] * 1e3,
        e.steady_error_max_m[2] * 1e3,
        e.tracking_error_rms_m * 1e3,
        e.tracking_error_max_m * 1e3
    );
    if let Some(o) = &e.orientation {
        println!(
            "  tool orientation final error {:.3} mrad; steady max {:.3} mrad; tracking max {:.3} mrad",
            o.final_error_rad * 1e3,
            o.steady_error_max_rad * 1e3,
            o.tracking_error_max_rad * 1e3
        );
    }
    let t = &s.torso;
    println!(
        "  torso travel {:.3} m, speed error max {:.4} m/s, pitch max {:.5} rad, roll max {:.5} rad, lateral slip max {:.4} m/s",
        t.travel_m, t.velocity_error_max_mps, t.pitch_max_rad, t.roll_max_rad, t.lateral_slip_max_mps
    );
    let p = &s.planner;
    println!(
        "  planner compute p50 {:.1} µs p99 {:.1} µs max {:.1} µs; solved {} relaxed {} failed {}; deadline misses {}; joint-limit violations {}",
        p.compute_us.p50,
        p.compute_us.p99,
        p.compute_us.max,
        p.status_counts.solved,
        p.status_counts.relaxed,
        p.status_counts.failed,
        p.deadline_misses,
        s.limits.joint_limit_violations
    );
    let c = &p.counters;
    println!(
        "  planner: {} reference re-seeds, {} solver fallbacks{}",
        c.reference_reseeds,
        c.solver_fallbacks,
        if c.target_unreachable {
            "; target out of reach: drove to the closest reachable point"
        } else {
            ""
        }
    );
    let r = &s.robot;
    println!(
        "  robot: {} commands rejected ({} discontinuous), {} watchdog trips, {} hold cycles, {} states unanswered; planner silence max {:.0} ms",
        r.commands_rejected,
        r.commands_discontinuous,
        r.watchdog_trips,
        r.hold_cycles,
        r.states_unanswered,
        s.planner_silence_max_ms
    );
    if let Some(e) = &s.robot_side.emulator {
        print_emulated_robot(e, s.ee.goal_m.unwrap_or(s.target_m));
    }
    if let Some(r) = &s.artifacts.recording {
        let count = |k: &str| r.messages.get(k).copied().unwrap_or(0);
        println!(
            "  recording: {} ({:.1} MB): {} states, {} commands, {} statuses, {} tasks; {} missing",
            r.file,
            r.bytes as f64 / 1e6,
            count("robot_state"),
            count("command"),
            count("planner_status"),
            count("task"),
            r.missing
        );
    }
    if let Some(d) = &s.artifacts.qp_dump {
        println!(
            "  QP dump: {} cycles ({} problems, every {} cycles) in {}",
            d.cycles, d.records, d.every, d.file
        );
    }
    let reported: Vec<&String> = s
        .problems
        .iter()
        .filter(|p| !s.failures.contains(p))
        .collect();
    if !reported.is_empty() {
        println!(
            "  reported: {}",
            reported
                .iter()
                .map(|p| p.as_str())
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    if s.failures.is_empty() {
        println!("  verdict: {}", s.verdict);
    } else {
        println!("  verdict: FAIL: {}", s.failures.join("; "));
    }
    println!("  artifacts in {}", dir.display());
}

/// What the emulated robot's imperfections did (its report, `[emulator]`), and where its EE
/// truly ended: the run's figures are measured through the robot's drifting odometry.
fn print_emulated_robot(e: &serde_json::Value, goal_m: [f64; 3]) {
    let imp = &e["imperfections"];
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let tcp: Vec<f64> = (0..3).map(|k| f(&e["final_tcp_position_m"][k])).collect();
    let true_error_m = (0..3)
        .map(|k| (tcp[k] - goal_m[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    println!(
        "  emulated robot: odometry off by {:.1} mm and {:.2} mrad at the end, the EE truly \
         {:.1} mm from its goal; {} CAN frames lost (delay {} periods), {} DDS samples lost",
        f(&imp["odometry_error_m"]) * 1e3,
        f(&imp["odometry_yaw_error_rad"]) * 1e3,
        true_error_m * 1e3,
        imp["can_frames_lost"].as_u64().unwrap_or(0),
        imp["can_delay_periods"].as_u64().unwrap_or(0),
        e["dds_samples_lost"].as_u64().unwrap_or(0),
    );
}

/// The task of a run: to `target_m` (a reach) or holding (a stand), starting at the robot
/// side's first state so that the run starts at a defined state.
pub fn reach_task(task_id: u64, kind: TaskKind, target_m: [f64; 3], mode: TaskMode) -> Task {
    Task {
        task_id,
        target_m,
        duration_s: 0.0,
        kind: kind as u32,
        mode: mode as u32,
        start_state_seq: 1,
        ..Task::default()
    }
}

/// Refuses a target farther than `task.max_target_distance_m` from the EE's start `home_tcp`
/// (the planner would refuse it too); the distance, m.
pub fn check_target_distance(cfg: &Config, home_tcp: [f64; 3], target_m: [f64; 3]) -> Result<f64> {
    let distance_m = (0..3)
        .map(|k| (target_m[k] - home_tcp[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    if distance_m > cfg.task.max_target_distance_m {
        bail!(
            "target {:?} is {distance_m:.3} m from the end effector's start {:?}, beyond \
             task.max_target_distance_m = {} m",
            target_m,
            home_tcp.map(|x| (x * 1e3).round() / 1e3),
            cfg.task.max_target_distance_m
        );
    }
    Ok(distance_m)
}

/// The EE at the start of a run: the home configuration (torso at the origin, nominal height,
/// arm at home) through the planner's model of the URDF. The simulator starts there.
pub fn home_tcp_m(cfg: &Config, urdf: &str) -> Result<[f64; 3]> {
    let model = tita_model::RobotModel::from_urdf_str(urdf)?;
    let kin = tita_model::kinematics::WholeBodyKinematics::new(model, cfg.robot.arm_hold_j456_rad);
    Ok(kin
        .ee_position(&tita_model::home_configuration(&cfg.robot))
        .into())
}
