//! `tita task stream`: targets streamed to the planner of a running domain.
//!
//! Rows come from stdin (or `--file`) as [`super::lines`] reads them. The first target starts a
//! `Track` task, every later one moves its target; after the input ends the newest target is
//! sent once more as the stream's last, on which the EE comes to rest and the task settles.
//! Rows without a time are sent as they arrive; rows with one at their time after the first.
//! Either way no faster than `--max-rate-hz`: a row that comes sooner is coalesced into the
//! next (untimed: the newest is sent when the interval has passed) or skipped (timed), and
//! counted. A bad row (not a target, too far from the EE) is counted, named and not sent; the
//! stream goes on. The exit code: 0 when the task settled and every row was a target the
//! planner took, 1 otherwise, 3 when no planner answered.

use std::io::BufRead;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use recorder::tasks::TaskTimeline;
use serde::Serialize;
use shared_types::config::Config;
use shared_types::msg::{task_options, PlannerStatus, Task, TaskKind, TaskState};
use tita_ipc::Domain;

use super::lines::{LineParser, StreamRow};
use super::{clock_id, newest_status, print_transition, TaskEnd, ANSWER_TIMEOUT};
use crate::run::scenario::{check_target_distance, ModeArg};

#[derive(Debug, Args)]
pub struct StreamArgs {
    /// The iceoryx2 domain of the running planner (`tita run ... --domain D`).
    #[arg(long)]
    domain: String,
    /// Read the rows from this file instead of stdin.
    #[arg(long, value_name = "FILE")]
    file: Option<PathBuf>,
    /// Send no faster than this, Hz (the planner takes one target per cycle).
    #[arg(long, default_value_t = 200.0, value_name = "HZ")]
    max_rate_hz: f64,
    /// EE-task mode (default: the configuration's `planner.mode`).
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Settled on the last target within this (default: the planner's `task.tolerance_m`), m.
    #[arg(long, value_name = "M")]
    tolerance_m: Option<f64>,
    /// How long to wait for the EE to settle on the last target, s.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    settle_timeout_s: f64,
    /// Task id (default: one derived from the clock).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    id: Option<u64>,
    /// Also write the stream's report (counts, tracking, the task's record) here as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

/// Bad rows named in the output; the rest are only counted.
const BAD_ROWS_NAMED: usize = 5;

/// What `--json` writes.
#[derive(Debug, Default, Serialize)]
struct StreamReport {
    domain: String,
    task_id: u64,
    /// Rows read that were targets.
    rows: u64,
    /// Targets sent (the last one twice: once more as the stream's last).
    sent: u64,
    /// Lines that were not targets, or targets too far from the EE: not sent.
    bad_rows: u64,
    /// Rows faster than `--max-rate-hz`: coalesced into the next or skipped.
    too_fast: u64,
    /// Tasks the planner refused while the stream ran (its `tasks_rejected` count).
    refused: u64,
    /// From the first target sent to the last, s.
    duration_s: f64,
    /// The EE (the planner's measure) from the planner's newest target while it followed the
    /// stream, m.
    ee_error_rms_m: Option<f64>,
    ee_error_max_m: Option<f64>,
    /// The task's record (its transitions, final error).
    task: Option<recorder::tasks::TaskRecord>,
}

/// The input read on a thread of its own: (line number, text), then the end.
fn read_lines(file: Option<&PathBuf>) -> Result<mpsc::Receiver<(usize, String)>> {
    let reader: Box<dyn BufRead + Send> = match file {
        Some(p) => Box::new(std::io::BufReader::new(
            std::fs::File::open(p).with_context(|| format!("--file {}", p.display()))?,
        )),
        None => Box::new(std::io::BufReader::new(std::io::stdin())),
    };
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for (i, line) in reader.lines().enumerate() {
            match line {
                Ok(text) => {
                    if tx.send((i + 1, text)).is_err() {
                        return;
                    }
                }
                Err(_) => return,
            }
        }
    });
    Ok(rx)
}

pub fn stream(args: &StreamArgs, config: Option<&std::path::Path>) -> Result<()> {
    let cfg = Config::load(config)?;
    if !(args.max_rate_hz.is_finite() && args.max_rate_hz > 0.0) {
        bail!(
            "--max-rate-hz must be a positive number, got {}",
            args.max_rate_hz
        );
    }
    let loop_hz = 1.0 / cfg.timing.dt_s;
    if args.max_rate_hz > loop_hz {
        bail!(
            "--max-rate-hz {} is faster than the planner's loop ({loop_hz} Hz, timing.dt_s): \
             targets between two cycles would only overtake each other",
            args.max_rate_hz
        );
    }
    for (name, v) in [
        ("--tolerance-m", args.tolerance_m),
        ("--settle-timeout-s", Some(args.settle_timeout_s)),
    ] {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
            bail!("{name} must be a positive number, got {v}");
        }
    }
    if let Some(p) = &args.json {
        std::fs::File::create(p).with_context(|| format!("--json {}", p.display()))?;
    }
    let mode = ModeArg::task_mode(args.mode, &cfg);
    let lines = read_lines(args.file.as_ref())?;

    let node = format!("task-streamer-{}", std::process::id());
    let domain = Domain::open(&args.domain, &node)?;
    let mut statuses = domain.recorder::<PlannerStatus>()?;
    let mut tasks = domain.outbox::<Task>()?;
    let newest = newest_status(&mut statuses, &args.domain)?;
    let task_id = args.id.unwrap_or_else(clock_id);
    let task = |target_m: [f64; 3], flags: u32| Task {
        task_id,
        target_m,
        kind: TaskKind::Track as u32,
        mode: mode as u32,
        tolerance_m: args.tolerance_m.unwrap_or(0.0),
        flags,
        ..Task::default()
    };
    println!(
        "streaming targets as task {task_id} to domain {}",
        args.domain
    );

    let mut report = StreamReport {
        domain: args.domain.clone(),
        task_id,
        ..StreamReport::default()
    };
    let rejected_at_start = newest.tasks_rejected;
    let mut ee_m = newest.ee_position_m;
    let mut parser = LineParser::default();
    let min_interval = Duration::from_secs_f64(1.0 / args.max_rate_hz);
    let t0 = Instant::now();
    // Untimed: the newest row not sent yet. Timed: rows waiting for their time.
    let mut pending: Option<StreamRow> = None;
    let mut timed: std::collections::VecDeque<StreamRow> = Default::default();
    let mut first_time: Option<(f64, Instant)> = None;
    let mut last_sent: Option<(Instant, [f64; 3], Option<f64>)> = None;
    let mut first_sent: Option<Instant> = None;
    let mut input_open = true;
    let mut timeline = TaskTimeline::new();
    let (mut err_sq, mut err_n, mut err_max) = (0.0f64, 0u64, 0.0f64);
    let mut last_flag_sent = false;
    let mut finished: Option<TaskState> = None;
    let mut settle_deadline: Option<Instant> = None;
    loop {
        // The input.
        loop {
            match lines.try_recv() {
                Ok((line, text)) => match parser.parse(line, &text) {
                    None => {}
                    Some(Err(e)) => bad_row(&mut report, line, &e.to_string()),
                    Some(Ok(row)) => {
                        if let Err(e) = check_target_distance(&cfg, ee_m, row.target_m) {
                            bad_row(&mut report, line, &format!("{e:#}"));
                            continue;
                        }
                        report.rows += 1;
                        if row.time_s.is_some() {
                            timed.push_back(row);
                        } else if pending.replace(row).is_some() {
                            report.too_fast += 1;
                        }
                    }
                },
                Err(mpsc::TryRecvError::Empty) => break,
                Err(mpsc::TryRecvError::Disconnected) => {
                    input_open = false;
                    break;
                }
            }
        }
        // The next target due.
        let now = Instant::now();
        let interval_passed = last_sent.is_none_or(|(at, _, _)| now - at >= min_interval);
        let due = if let Some(row) = timed.front().copied() {
            let time_s = row.time_s.unwrap_or(0.0);
            let (t_first, at_first) = *first_time.get_or_insert((time_s, now));
            let due_at = at_first + Duration::from_secs_f64(time_s - t_first);
            if now < due_at {
                None
            } else {
                timed.pop_front();
                let too_soon = last_sent
                    .and_then(|(_, _, t)| t)
                    .is_some_and(|t| time_s - t < min_interval.as_secs_f64());
                if too_soon {
                    report.too_fast += 1;
                    None
                } else {
                    Some(row)
                }
            }
        } else if interval_passed {
            pending.take()
        } else {
            None
        };
        if let Some(row) = due {
            tasks.send(&task(row.target_m, 0))?;
            report.sent += 1;
            first_sent.get_or_insert(now);
            last_sent = Some((now, row.target_m, row.time_s));
        }
        let input_done = !input_open && timed.is_empty() && pending.is_none();
        if input_done && !last_flag_sent {
            let Some((at, target_m, _)) = last_sent else {
                return Err(TaskEnd {
                    message: format!(
                        "no target in the input ({} bad rows): nothing was sent",
                        report.bad_rows
                    ),
                    code: 1,
                }
                .into());
            };
            tasks.send(&task(target_m, task_options::LAST))?;
            report.sent += 1;
            report.duration_s = first_sent.map_or(0.0, |f| (at - f).as_secs_f64());
            last_flag_sent = true;
            settle_deadline = Some(Instant::now() + Duration::from_secs_f64(args.settle_timeout_s));
        }
        // The planner's answers.
        statuses.drain(|s| {
            ee_m = s.ee_position_m;
            report.refused = s.tasks_rejected.saturating_sub(rejected_at_start);
            if s.task_id == task_id && s.task_state == TaskState::Active as u32 && !last_flag_sent {
                let e = (0..3)
                    .map(|i| (s.ee_position_m[i] - s.task_target_m[i]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                err_sq += e * e;
                err_n += 1;
                err_max = err_max.max(e);
            }
            for tr in timeline.observe(&s, t0.elapsed().as_secs_f64()) {
                if tr.task_id != task_id {
                    continue;
                }
                print_transition(&tr, &s);
                if tr.state.is_final() {
                    finished.get_or_insert(tr.state);
                }
            }
        })?;
        if finished.is_some() {
            break;
        }
        if report.sent > 0 && timeline.task(task_id).is_none() && t0.elapsed() > ANSWER_TIMEOUT {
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
        if settle_deadline.is_some_and(|d| Instant::now() > d) {
            break;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    if err_n > 0 {
        report.ee_error_rms_m = Some((err_sq / err_n as f64).sqrt());
        report.ee_error_max_m = Some(err_max);
    }
    report.task = timeline.task(task_id).cloned();
    println!(
        "stream: {} targets sent over {:.2} s, {} bad rows, {} faster than {} Hz, {} refused by \
         the planner{}",
        report.sent,
        report.duration_s,
        report.bad_rows,
        report.too_fast,
        args.max_rate_hz,
        report.refused,
        match (report.ee_error_rms_m, report.ee_error_max_m) {
            (Some(rms), Some(max)) => format!(
                "; EE from the newest target while following: rms {:.2} mm, max {:.2} mm",
                rms * 1e3,
                max * 1e3
            ),
            _ => String::new(),
        }
    );
    if let Some(p) = &args.json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    let outcome = report.task.as_ref().map(|r| r.outcome());
    match finished {
        Some(TaskState::Settled) if report.bad_rows == 0 && report.refused == 0 => Ok(()),
        Some(TaskState::Settled) => Err(TaskEnd {
            message: format!(
                "task {task_id} settled, but {} rows were bad and {} refused by the planner",
                report.bad_rows, report.refused
            ),
            code: 1,
        }
        .into()),
        None => Err(TaskEnd {
            message: format!(
                "task {task_id} had not settled {} s after the stream's last target",
                args.settle_timeout_s
            ),
            code: 1,
        }
        .into()),
        Some(_) => Err(TaskEnd {
            message: format!(
                "task {task_id} {}",
                outcome.unwrap_or_else(|| "ended".to_owned())
            ),
            code: 1,
        }
        .into()),
    }
}

fn bad_row(report: &mut StreamReport, line: usize, why: &str) {
    report.bad_rows += 1;
    if report.bad_rows as usize <= BAD_ROWS_NAMED {
        eprintln!("line {line}: {why}: not sent");
    } else if report.bad_rows as usize == BAD_ROWS_NAMED + 1 {
        eprintln!("more bad rows: counted, not named");
    }
}
