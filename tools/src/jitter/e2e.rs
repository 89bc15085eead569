//! `tita jitter e2e`: the two services as they run on the robot's computer. `sim-svc --pace
//! realtime` and `planner-svc` run on their own CPUs under SCHED_FIFO (set by `tita` from
//! outside, like `taskset` and `chrt`, right after each starts; their memory cannot be locked
//! from outside, so `rt.mlocked` reports what the kernel says, normally `false`); `tita` records every `RobotState`, `WholeBodyCommand` and `PlannerStatus` from shared memory
//! (a passive recorder, never in the loop, on whichever CPU the scheduler gives it) and judges
//! afterwards from the header stamps, which both services take from `CLOCK_MONOTONIC`:
//!
//! * `e2e`: command stamp − stamp of the state it answers (`answers_state_seq`);
//! * `compute`: the planner's own wake → publish time (`PlannerStatus::compute_ns`);
//! * `wake`: e2e − compute, i.e. delivery, wake-up and scheduling of the planner;
//! * both services' periods: successive state stamps, successive command stamps;
//! * misses: a state not answered before the next state. A late answer is attributed like a
//!   paced cycle (wake share of the interval to the next state). A state never answered was
//!   superseded before the planner took it: if the planner was still busy with an earlier,
//!   late state, the miss has that cycle's cause; if it was idle, its wake-up failed (`wake`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use hdrhistogram::Histogram;
use serde::Serialize;
use shared_types::config::Config;
use shared_types::msg::{Task, TaskKind, TaskMode};

use super::report::{finish, Summary};
use super::rt::{self, ProcessRt, RtFlags};
use super::stats::{histogram, record, Attribution, MissCause, Misses, Stats};
use super::{Length, MeasureArgs, DEFAULT_FIFO_PRIORITY};
use crate::run::launch::{wait_until_up, Ports, ServiceProcess, Session};
use crate::run::robot::RobotKind;
use shared_types::msg::feedback_stream;

/// planner-svc's wake-up modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WakeArg {
    Predict,
    Event,
    Poll,
}

#[derive(Debug, Args)]
pub struct E2eArgs {
    #[command(flatten)]
    measure: MeasureArgs,
    /// The robot side: sim-svc, or robot-bridge driving the emulated robot through the robot's
    /// own interfaces (then also measured: the bridge's command-to-CAN-frame and
    /// command-to-DDS-publish latencies, and the age of the feedback in each state).
    #[arg(long, value_enum, default_value_t = RobotKind::Sim)]
    robot: RobotKind,
    /// CPU of the robot side (sim-svc; robot-bridge and robot-emulator).
    #[arg(long, value_name = "N", default_value_t = 0)]
    sim_cpu: usize,
    /// CPU of planner-svc (default: the last online CPU).
    #[arg(long, value_name = "N")]
    planner_cpu: Option<usize>,
    /// SCHED_FIFO priority of both services; 0 = normal scheduler.
    #[arg(long, value_name = "P", default_value_t = DEFAULT_FIFO_PRIORITY,
          value_parser = clap::value_parser!(i32).range(0..=99))]
    fifo_priority: i32,
    /// planner-svc's wake-up (`planner-svc --wake`): predict (its default), event, or poll
    /// (spins on its state inbox, burning its CPU).
    #[arg(long, value_enum, value_name = "MODE", default_value_t = WakeArg::Predict)]
    wake: WakeArg,
    /// With `--wake predict`: planner-svc's `--wake-lead-us` (its default when not given).
    #[arg(long, value_name = "US")]
    wake_lead_us: Option<u64>,
    /// With `--wake predict`: planner-svc's `--wake-window-us` (its default when not given).
    #[arg(long, value_name = "US")]
    wake_window_us: Option<u64>,
    /// A miss whose wake latency exceeded this is blamed on the wake-up, µs (default: half the
    /// period).
    #[arg(long, value_name = "US")]
    wake_share_us: Option<u64>,
    /// Folder for the services' logs (default: a new folder in the temporary directory).
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
}

/// How long the services may take to come up (a debug build of the simulator is slow to build
/// its model).
const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);
/// Recorder drain interval: far below what the recorders' 256-sample buffers hold at 1 kHz.
const DRAIN_INTERVAL: Duration = Duration::from_millis(1);
/// Time given to the answers of the last recorded states before the services are stopped.
const TAIL: Duration = Duration::from_millis(20);

/// A state as recorded: its sequence number and stamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct SeqStamp {
    seq: u64,
    stamp_ns: u64,
}

/// Everything recorded, in arrival order.
#[derive(Debug, Default)]
struct Trace {
    states: Vec<SeqStamp>,
    /// Commands: the state sequence number they answer, and their own stamp.
    commands: Vec<SeqStamp>,
    /// Statuses: the state sequence number they answer, and the planner's compute time, ns.
    computes: Vec<(u64, u64)>,
}

/// What the analysis of a trace found.
struct Analysis {
    cycles: u64,
    e2e: Histogram<u64>,
    wake: Histogram<u64>,
    compute: Histogram<u64>,
    state_interval: Histogram<u64>,
    command_interval: Histogram<u64>,
    misses: Misses,
    /// States never answered.
    unanswered: u64,
    /// States answered after the next state.
    late: u64,
    /// Answered states whose status was not recorded (wake/compute split unknown: counted as
    /// all wake).
    without_status: u64,
    /// Consecutive recorded states whose sequence numbers are not consecutive (the recorder
    /// lost samples; such pairs are left out).
    recorder_gaps: u64,
}

/// Matches commands and statuses to the states they answer and measures every state that has
/// a successor.
fn analyze(trace: &Trace, attribution: Attribution) -> Result<Analysis> {
    let mut answers: HashMap<u64, u64> = HashMap::with_capacity(trace.commands.len());
    for c in &trace.commands {
        answers.entry(c.seq).or_insert(c.stamp_ns);
    }
    let computes: HashMap<u64, u64> = trace.computes.iter().copied().collect();
    let mut a = Analysis {
        cycles: 0,
        e2e: histogram()?,
        wake: histogram()?,
        compute: histogram()?,
        state_interval: histogram()?,
        command_interval: histogram()?,
        misses: Misses::default(),
        unanswered: 0,
        late: 0,
        without_status: 0,
        recorder_gaps: 0,
    };
    // The latest answered state so far: when its answer was stamped, and its miss.
    let mut last_answer: Option<(u64, Option<MissCause>)> = None;
    for w in trace.states.windows(2) {
        let (s, next) = (w[0], w[1]);
        if next.seq != s.seq + 1 {
            a.recorder_gaps += 1;
            continue;
        }
        a.cycles += 1;
        let budget_ns = next.stamp_ns.saturating_sub(s.stamp_ns);
        record(&mut a.state_interval, budget_ns);
        let miss = match answers.get(&s.seq) {
            Some(&answered_ns) => {
                let e2e_ns = answered_ns.saturating_sub(s.stamp_ns);
                record(&mut a.e2e, e2e_ns);
                let compute_ns = match computes.get(&s.seq) {
                    Some(&c) => {
                        record(&mut a.compute, c);
                        c.min(e2e_ns)
                    }
                    None => {
                        a.without_status += 1;
                        0
                    }
                };
                let wake_ns = e2e_ns - compute_ns;
                record(&mut a.wake, wake_ns);
                let miss = attribution.classify(wake_ns, compute_ns, budget_ns);
                if miss.is_some() {
                    a.late += 1;
                }
                last_answer = Some((answered_ns, miss));
                miss
            }
            None => {
                a.unanswered += 1;
                match last_answer {
                    Some((answered_ns, Some(cause))) if answered_ns > next.stamp_ns => Some(cause),
                    _ => Some(MissCause::Wake),
                }
            }
        };
        a.misses.count(miss);
    }
    for w in trace.commands.windows(2) {
        record(
            &mut a.command_interval,
            w[1].stamp_ns.saturating_sub(w[0].stamp_ns),
        );
    }
    Ok(a)
}

/// The real-time settings a service runs with, as the kernel reports them.
#[derive(Debug, Serialize)]
struct ServiceRt {
    cpu: usize,
    /// `None` when the process could not be found or read.
    process: Option<ProcessRt>,
}

impl ServiceRt {
    fn read(pid: Option<i32>, cpu: usize) -> Self {
        Self {
            cpu,
            process: pid.and_then(|p| ProcessRt::of(p).ok()),
        }
    }

    fn flags(&self) -> RtFlags {
        self.process
            .as_ref()
            .map_or(RtFlags::default(), |p| p.flags(Some(self.cpu)))
    }
}

#[derive(Debug, Serialize)]
struct Services {
    sim: ServiceRt,
    planner: ServiceRt,
}

/// What `e2e` reports beyond the common keys. `rt` holds for both services.
#[derive(Debug, Serialize)]
struct E2eDetails {
    state_interval_us: Option<Stats>,
    command_interval_us: Option<Stats>,
    unanswered_states: u64,
    late_answers: u64,
    answers_without_status: u64,
    recorder_gaps: u64,
    wake: WakeArg,
    /// CPU time over wall time of each service during the measurement (1.0: a whole core).
    planner_cpu_share: Option<f64>,
    sim_cpu_share: Option<f64>,
    wake_share_us: f64,
    services: Services,
    log_dir: String,
    /// `sim` or `bridge`.
    robot: String,
    /// With `--robot bridge`: the bridge's compute time and latencies, µs
    /// (`robot-bridge --stats-json`), and the age of each feedback stream in the states.
    #[serde(skip_serializing_if = "Option::is_none")]
    bridge: Option<serde_json::Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    feedback_age_us: Option<FeedbackAges>,
}

/// The age of each feedback stream in the recorded states, µs.
#[derive(Debug, Serialize)]
struct FeedbackAges {
    arm_joints: Option<Stats>,
    base_joints: Option<Stats>,
    imu: Option<Stats>,
    odometry: Option<Stats>,
}

pub fn run(args: &E2eArgs, config: Option<&Path>) -> Result<()> {
    let budget = args.measure.budget()?;
    let length = args
        .measure
        .length(Length::Duration(Duration::from_secs(10)))?;
    let cfg = Config::load(config)?;
    let period_ns = (cfg.timing.dt_s * 1e9).round() as u64;
    let attribution = match args.wake_share_us {
        Some(us) => Attribution {
            wake_share_ns: us.saturating_mul(1000),
        },
        None => Attribution::half_of(period_ns),
    };
    let planner_cpu = args.planner_cpu.unwrap_or(rt::online_cpus() - 1);
    let pid = std::process::id();
    let domain_name = format!("tita-jitter-{pid}");
    let Session {
        domain: _domain,
        stop,
        ports,
        launcher,
    } = Session::open(&domain_name, config, &cfg, args.robot)?;
    let Ports {
        mut tasks,
        mut states,
        mut commands,
        mut statuses,
        ..
    } = ports;
    let log_dir = args
        .log_dir
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("tita-jitter-e2e-{pid}")));
    std::fs::create_dir_all(&log_dir).with_context(|| format!("creating {}", log_dir.display()))?;

    let mut planner_args: Vec<String> = Vec::new();
    planner_args.push("--wake".into());
    planner_args.push(format!("{:?}", args.wake).to_lowercase());
    for (flag, value) in [
        ("--wake-lead-us", args.wake_lead_us),
        ("--wake-window-us", args.wake_window_us),
    ] {
        if let Some(us) = value {
            planner_args.push(flag.into());
            planner_args.push(us.to_string());
        }
    }
    let mut robot = launcher.start_robot(false, &[], &log_dir)?;
    let robot_pids: Vec<Option<i32>> = robot
        .pids()
        .into_iter()
        .map(|(_, p)| p.and_then(|p| i32::try_from(p).ok()))
        .collect();
    // The state source (sim-svc, robot-bridge); the emulated robot shares its CPU one priority
    // below it.
    let sim_pid = robot_pids[0];
    let mut planner = launcher.start_planner(&planner_args, &log_dir)?;
    let planner_pid = planner.pid().and_then(|p| i32::try_from(p).ok());
    let fifo_priority = (args.fifo_priority > 0).then_some(args.fifo_priority);
    // A busy-polling planner never sleeps: under SCHED_FIFO the kernel's real-time bandwidth
    // limit (`sched_rt_runtime_us`, 950 ms per 1 s by default) would stop it for the rest of
    // every second (measured: about 48 wake misses per second). It spins on the normal
    // scheduler instead, alone on its pinned core.
    let planner_fifo = if args.wake == WakeArg::Poll {
        None
    } else {
        fifo_priority
    };
    let set_rt = |pid: Option<i32>, cpu: usize, fifo: Option<i32>| {
        if let Some(pid) = pid {
            for why in rt::apply_to_process(pid, Some(cpu), fifo) {
                eprintln!("tita jitter: real-time setting refused (measuring anyway): {why}");
            }
        }
    };
    let below = fifo_priority.map(|p| (p - 1).max(1));
    // At once, so that the services' start-up already runs where it will run.
    set_rt(sim_pid, args.sim_cpu, fifo_priority);
    for pid in &robot_pids[1..] {
        set_rt(*pid, args.sim_cpu, below);
    }
    set_rt(planner_pid, planner_cpu, planner_fifo);

    // Both up: a state from the simulator, a status from the planner. Both apply their
    // real-time settings before they publish.
    let start = wait_until_up(
        robot.state_source(),
        &mut planner,
        &mut states,
        &mut statuses,
        &stop,
        STARTUP_TIMEOUT,
    )
    .with_context(|| format!("logs in {}", log_dir.display()))?;
    // Again for any thread started meanwhile (the settings are idempotent), then read back.
    set_rt(sim_pid, args.sim_cpu, fifo_priority);
    for pid in &robot_pids[1..] {
        set_rt(*pid, args.sim_cpu, below);
    }
    set_rt(planner_pid, planner_cpu, planner_fifo);
    let services = Services {
        sim: ServiceRt::read(sim_pid, args.sim_cpu),
        planner: ServiceRt::read(planner_pid, planner_cpu),
    };

    // The paper's reach, so that the planner works as it does in a run.
    tasks.send(&Task {
        task_id: u64::from(pid) << 8 | 1,
        target_m: planner_svc::reach::paper_reach_target(start.tcp_position_m),
        duration_s: 0.0,
        kind: TaskKind::Reach as u32,
        mode: TaskMode::Auto as u32,
        ..Task::default()
    })?;
    // Measure from here: what arrived before belongs to the start-up.
    states.drain(|_| {})?;
    commands.drain(|_| {})?;
    statuses.drain(|_| {})?;

    let expected = length.cycles_at(period_ns) as usize + 1000;
    let mut trace = Trace {
        states: Vec::with_capacity(expected),
        commands: Vec::with_capacity(expected),
        computes: Vec::with_capacity(expected),
    };
    let mut ages: [Histogram<u64>; feedback_stream::COUNT] =
        [histogram()?, histogram()?, histogram()?, histogram()?];
    let cpu_s = |pid: Option<i32>| pid.and_then(|p| rt::process_cpu_s(p).ok());
    let cpu0 = (cpu_s(planner_pid), cpu_s(sim_pid));
    let t0 = Instant::now();
    let mut cpu_share = (None, None);
    let mut tail_from: Option<Instant> = None;
    loop {
        {
            let mut all: Vec<&mut ServiceProcess> = std::iter::once(&mut planner)
                .chain(robot.services_mut())
                .collect();
            check_running(&mut all, &stop)?;
        }
        // Once the measured part is over, only answers are still taken.
        if tail_from.is_none() {
            states.drain(|s| {
                trace.states.push(SeqStamp {
                    seq: s.header.seq,
                    stamp_ns: s.header.stamp_ns,
                });
                for (h, age_s) in ages.iter_mut().zip(s.feedback_age_s) {
                    record(h, (age_s * 1e9) as u64);
                }
            })?;
        }
        commands.drain(|c| {
            trace.commands.push(SeqStamp {
                seq: c.answers_state_seq,
                stamp_ns: c.header.stamp_ns,
            })
        })?;
        statuses.drain(|s| trace.computes.push((s.answers_state_seq, s.compute_ns)))?;
        match tail_from {
            Some(t) if t.elapsed() >= TAIL => break,
            Some(_) => {}
            None => {
                let done = match length {
                    Length::Cycles(n) => trace.states.len() as u64 > n,
                    Length::Duration(d) => t0.elapsed() >= d,
                };
                if done {
                    let wall_s = t0.elapsed().as_secs_f64();
                    let share = |before: Option<f64>, pid| Some((cpu_s(pid)? - before?) / wall_s);
                    cpu_share = (share(cpu0.0, planner_pid), share(cpu0.1, sim_pid));
                    tail_from = Some(Instant::now());
                }
            }
        }
        std::thread::sleep(DRAIN_INTERVAL);
    }
    let recorder_seq_gaps = states.stats().seq_gaps + commands.stats().seq_gaps;
    planner.stop(Duration::from_secs(3))?;
    robot.stop(Duration::from_secs(3))?;
    let bridge = robot.bridge_stats();
    let feedback_age_us = (args.robot == RobotKind::Bridge).then(|| FeedbackAges {
        arm_joints: Stats::of(&ages[feedback_stream::ARM_JOINTS]),
        base_joints: Stats::of(&ages[feedback_stream::BASE_JOINTS]),
        imu: Stats::of(&ages[feedback_stream::IMU]),
        odometry: Stats::of(&ages[feedback_stream::ODOMETRY]),
    });

    let a = analyze(&trace, attribution)?;
    if a.cycles == 0 {
        bail!("no complete cycle recorded (logs in {})", log_dir.display());
    }
    let rt = services.sim.flags().and(services.planner.flags());
    let summary = Summary {
        mode: "e2e",
        cycles: a.cycles,
        period_us: period_ns / 1000,
        rt,
        wake_us: Stats::of(&a.wake),
        compute_us: Stats::of(&a.compute),
        e2e_us: Stats::of(&a.e2e),
        misses: a.misses,
        verdict: budget.verdict(a.misses.total, a.cycles),
        details: E2eDetails {
            state_interval_us: Stats::of(&a.state_interval),
            command_interval_us: Stats::of(&a.command_interval),
            unanswered_states: a.unanswered,
            late_answers: a.late,
            answers_without_status: a.without_status,
            recorder_gaps: a.recorder_gaps.max(recorder_seq_gaps),
            wake: args.wake,
            planner_cpu_share: cpu_share.0,
            sim_cpu_share: cpu_share.1,
            wake_share_us: attribution.wake_share_ns as f64 / 1000.0,
            services,
            log_dir: log_dir.display().to_string(),
            robot: format!("{:?}", args.robot).to_lowercase(),
            bridge,
            feedback_age_us,
        },
    };
    let percent = |v: Option<f64>| v.map_or("?".to_owned(), |v| format!("{:.1} %", v * 100.0));
    println!(
        "unanswered states {}, late answers {}; CPU of planner-svc ({:?} wake-up) {}, of \
         {} {}; service logs in {}",
        a.unanswered,
        a.late,
        args.wake,
        percent(cpu_share.0),
        robot.pids()[0].0,
        percent(cpu_share.1),
        log_dir.display()
    );
    if let Some(b) = &summary.details.bridge {
        let line = |key: &str| {
            let v = &b[key];
            format!(
                "p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
                v["p50"].as_f64().unwrap_or(f64::NAN),
                v["p99"].as_f64().unwrap_or(f64::NAN),
                v["max"].as_f64().unwrap_or(f64::NAN)
            )
        };
        println!(
            "bridge: command to CAN frame {}",
            line("command_to_frame_us")
        );
        println!(
            "bridge: command to DDS publish {}",
            line("command_to_dds_publish_us")
        );
    }
    if let Some(f) = &summary.details.feedback_age_us {
        for (name, st) in [
            ("arm joints", &f.arm_joints),
            ("base joints", &f.base_joints),
            ("IMU", &f.imu),
            ("odometry", &f.odometry),
        ] {
            if let Some(st) = st {
                println!(
                    "feedback age of the {name}: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
                    st.p50, st.p99, st.max
                );
            }
        }
    }
    finish(
        &summary,
        &[
            ("e2e", &a.e2e),
            ("wake", &a.wake),
            ("compute", &a.compute),
            ("state interval", &a.state_interval),
            ("command interval", &a.command_interval),
        ],
        budget,
        args.measure.json.as_deref(),
    )
}

/// Fails when a service exited or the user interrupted (the services are then stopped and
/// reaped by their guards).
fn check_running(services: &mut [&mut ServiceProcess], stop: &AtomicBool) -> Result<()> {
    for svc in services.iter_mut() {
        if let Some(status) = svc.exited()? {
            bail!("{} exited ({status}):\n{}", svc.name(), svc.log_tail(20));
        }
    }
    if stop.load(Ordering::Relaxed) {
        bail!("interrupted; stopping the services");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    fn st(seq: u64, stamp_ns: u64) -> SeqStamp {
        SeqStamp { seq, stamp_ns }
    }

    /// States every 1 ms from seq 1; `answers`: (state seq, command stamp, compute).
    fn trace(n: u64, answers: &[(u64, u64, u64)]) -> Trace {
        Trace {
            states: (1..=n).map(|k| st(k, k * P)).collect(),
            commands: answers.iter().map(|&(s, t, _)| st(s, t)).collect(),
            computes: answers.iter().map(|&(s, _, c)| (s, c)).collect(),
        }
    }

    #[test]
    fn prompt_answers_are_no_misses() {
        let answers: Vec<_> = (1..=5).map(|k| (k, k * P + 60_000, 45_000)).collect();
        let a = analyze(&trace(5, &answers), Attribution::half_of(P)).unwrap();
        assert_eq!(a.cycles, 4, "the last state has no successor");
        assert_eq!(a.misses, Misses::default());
        assert_eq!(a.e2e.len(), 4);
        assert!(a.e2e.equivalent(a.e2e.min(), a.e2e.max()));
        assert!((a.e2e.max() as f64 - 60_000.0).abs() < 100.0);
        assert!((a.wake.max() as f64 - 15_000.0).abs() < 20.0);
        assert_eq!(a.command_interval.len(), 4);
    }

    #[test]
    fn late_and_missing_answers_are_attributed() {
        let answers = [
            (1, P + 50_000, 40_000),
            // Woken 900 µs late: a wake miss.
            (2, 2 * P + 950_000 + 100_000, 50_000),
            // Woken at once, computed 2.09 ms: a compute miss ...
            (3, 3 * P + 2_100_000, 2_090_000),
            // ... state 4 was superseded while the planner was busy with 3: compute too.
            (5, 5 * P + 130_000, 20_000),
            // State 6 unanswered while the planner was idle: its wake-up failed.
            (7, 7 * P + 30_000, 20_000),
        ];
        let a = analyze(&trace(8, &answers), Attribution::half_of(P)).unwrap();
        assert_eq!(a.cycles, 7);
        assert_eq!(
            a.misses,
            Misses {
                total: 4,
                wake: 2,
                compute: 2
            }
        );
        assert_eq!((a.late, a.unanswered), (2, 2));
    }

    #[test]
    fn recorder_gaps_are_left_out() {
        let mut t = trace(6, &[]);
        t.states.remove(2);
        let a = analyze(&t, Attribution::half_of(P)).unwrap();
        assert_eq!(a.recorder_gaps, 1);
        assert_eq!(a.cycles, 3);
        assert_eq!(a.misses.total, 3);
        assert_eq!(a.misses.total, a.misses.wake + a.misses.compute);
    }
}
