//! `tita sweep`: the reachability and accuracy map. Every target of a grid or a list (and
//! every value of a `--set` parameter study) runs in lockstep in one process ([`job`]) and is
//! judged as `tita run` judges a run; `--jobs` worker processes share the targets ([`pool`]);
//! the rows go into `sweep.csv` and `sweep.json` ([`table`]) and the maps into PNGs ([`map`]).
//!
//! On a cluster each array task runs one shard (`--shard I/N`, or `--shard-count N` with the
//! index of a Kubernetes Indexed Job or a Slurm array); `tita sweep merge` joins the shards'
//! folders into the files of the whole sweep.

pub mod job;
pub mod map;
pub mod pool;
pub mod row;
pub mod study;
pub mod table;
pub mod targets;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use planner_svc::reach::paper_reach_target;

use crate::run::report::STEADY_WINDOW_S;
use crate::run::scenario::{check_target_distance, home_tcp_m, VerdictError};
use job::Job;
use map::Marks;
use row::Row;
use study::{config_with, Study};
use table::{Journal, Shard, Spec, SweepFile};

/// How long past its reach (and the steady-state window) a target runs by default, s.
const AUTO_MARGIN_S: f64 = 1.0;

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    action: Option<Action>,
    #[command(flatten)]
    sweep: RunSweep,
}

#[derive(Debug, Subcommand)]
enum Action {
    /// Redraw the maps from a sweep's table (sweep.csv).
    Plot {
        /// The table.
        csv: PathBuf,
        /// Where the maps go (default: the table's folder).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// Join the folders of a sweep's shards into the files of the whole sweep.
    Merge {
        /// The shards' folders (each one `tita sweep --shard` wrote).
        #[arg(required = true, value_name = "DIR")]
        dirs: Vec<PathBuf>,
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Overwrite a sweep already in `--out`.
        #[arg(long)]
        force: bool,
    },
    /// A worker process of a sweep (started by `tita sweep`): jobs on stdin, rows on stdout.
    #[command(hide = true)]
    Worker {
        #[arg(long)]
        set_key: Option<String>,
    },
}

#[derive(Debug, Args)]
struct RunSweep {
    /// A grid of EE targets in the world, m: each axis A:B:STEP (B included when it lies on
    /// the step) or a single value; x outermost, z innermost.
    #[arg(
        long,
        value_name = "x=A:B:STEP,y=...,z=...",
        allow_hyphen_values = true,
        conflicts_with = "targets"
    )]
    grid: Option<String>,
    /// The targets as a CSV file with the columns x, y, z (m) named in its header.
    #[arg(long, value_name = "FILE.csv")]
    targets: Option<PathBuf>,
    /// Worker processes (default: the machine's cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..1025))]
    jobs: Option<u64>,
    /// Simulated time of each target's run, s (default: its reach, the 2 s steady-state
    /// window and 1 s).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// A parameter study: every target once per value of one configuration key.
    #[arg(long, value_name = "KEY=V1,V2,...")]
    set: Option<String>,
    /// The sweep's folder.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Run one shard of the sweep: the rows whose index is I modulo N (0 <= I < N).
    #[arg(long, value_name = "I/N", conflicts_with = "shard_count")]
    shard: Option<String>,
    /// Run the shard of this array task in N: its index from JOB_COMPLETION_INDEX (a
    /// Kubernetes Indexed Job) or SLURM_ARRAY_TASK_ID (a Slurm array, --array=0-(N-1)).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    shard_count: Option<u64>,
    /// Continue the unfinished sweep in `--out` (the same arguments).
    #[arg(long)]
    resume: bool,
    /// Overwrite a sweep already in `--out`.
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// Run more than 100 000 targets.
    #[arg(long)]
    yes: bool,
}

pub fn run(args: &SweepArgs, config: Option<&Path>) -> Result<()> {
    match &args.action {
        Some(Action::Plot { csv, out }) => plot(csv, out.as_deref(), config),
        Some(Action::Merge { dirs, out, force }) => merge(dirs, out, *force),
        Some(Action::Worker { set_key }) => pool::serve(config, set_key.as_deref()),
        None => sweep(&args.sweep, config),
    }
}

/// The shard this process runs, if any.
fn shard_of(args: &RunSweep) -> Result<Option<Shard>> {
    let number = |what: &str, text: &str| -> Result<u64> {
        text.trim()
            .parse::<u64>()
            .with_context(|| format!("{what} {text:?} is not a whole number"))
    };
    let shard = if let Some(s) = &args.shard {
        let (i, n) = s
            .split_once('/')
            .with_context(|| format!("--shard {s:?}: expected I/N"))?;
        Shard {
            index: number("--shard index", i)?,
            count: number("--shard count", n)?,
        }
    } else if let Some(count) = args.shard_count {
        let (var, text) = ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"]
            .iter()
            .find_map(|v| std::env::var(v).ok().map(|t| (*v, t)))
            .context(
                "--shard-count needs the array task's index in JOB_COMPLETION_INDEX (a \
                 Kubernetes Indexed Job) or SLURM_ARRAY_TASK_ID (a Slurm array); neither is set",
            )?;
        Shard {
            index: number(var, &text)?,
            count,
        }
    } else {
        return Ok(None);
    };
    if shard.count == 0 || shard.index >= shard.count {
        bail!(
            "shard {}/{}: the index must lie in 0..{} (a Slurm array runs --array=0-{})",
            shard.index,
            shard.count,
            shard.count,
            shard.count.saturating_sub(1)
        );
    }
    Ok(Some(shard))
}

/// The `--config` overlay's text and origin.
pub(crate) fn base_overlay(config: Option<&Path>) -> Result<Option<(String, String)>> {
    config
        .map(|p| {
            std::fs::read_to_string(p)
                .with_context(|| format!("--config {}", p.display()))
                .map(|t| (t, p.display().to_string()))
        })
        .transpose()
}

/// Where the robot starts and the paper's target, for the maps, under the sweep's own
/// `--config` overlay (`spec.config`: a merge or a plot draws what the sweep drew).
fn marks(config_text: Option<&str>) -> Result<Marks> {
    let cfg = config_with(config_text.map(|t| (t, "the sweep's --config")), None)?;
    let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
    let start_m = home_tcp_m(&cfg, &urdf)?;
    Ok(Marks {
        start_m,
        paper_target_m: paper_reach_target(start_m),
    })
}

/// Draws the maps of a sweep's rows into `dir`: one set per `--set` value.
fn draw_maps(
    dir: &Path,
    rows: &[Row],
    study: Option<&Study>,
    marks: &Marks,
) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    match study {
        None => files.extend(map::draw(dir, rows, marks, "", "")?),
        Some(s) => {
            for (i, v) in s.values.iter().enumerate() {
                let these: Vec<Row> = rows.iter().filter(|r| r.value == *v).cloned().collect();
                files.extend(map::draw(
                    dir,
                    &these,
                    marks,
                    &format!("{} = {v}", s.key),
                    &format!("-v{i}"),
                )?);
            }
        }
    }
    Ok(files)
}

/// What a sweep runs: its jobs (this shard's), its spec and its shard.
struct Plan {
    jobs: Vec<Job>,
    spec: Spec,
    shard: Option<Shard>,
}

/// The jobs of a sweep from its arguments: every target read, every configuration built, every
/// run's duration set and every target checked against the workspace a task may ask for,
/// before anything runs.
fn plan(args: &RunSweep, config: Option<&Path>) -> Result<Plan> {
    let (targets, described, listed) = match (&args.grid, &args.targets) {
        (Some(g), None) => (
            targets::parse_grid(g, args.yes)?,
            format!("--grid {g}"),
            false,
        ),
        (None, Some(f)) => (
            targets::read_csv(f, args.yes)?,
            format!(
                "--targets {}",
                f.file_name()
                    .map_or(String::new(), |n| n.to_string_lossy().into_owned())
            ),
            true,
        ),
        _ => bail!(
            "tita sweep needs its targets: --grid x=A:B:STEP,y=...,z=... or --targets FILE.csv"
        ),
    };
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0 && d <= 3600.0) {
            bail!("--duration must be a positive number of seconds up to 3600, got {d}");
        }
    }
    let base = base_overlay(config)?;
    let base_ref = base.as_ref().map(|(t, o)| (t.as_str(), o.as_str()));
    let study = args.set.as_deref().map(Study::parse).transpose()?;
    let values: Vec<String> = study
        .as_ref()
        .map_or(vec![String::new()], |s| s.values.clone());
    let count = targets.len() as u64 * values.len() as u64;
    if count > targets::MAX_TARGETS_UNASKED && !args.yes {
        bail!(
            "{count} runs ({} targets × {} values), more than {}; pass --yes to run them all",
            targets.len(),
            values.len(),
            targets::MAX_TARGETS_UNASKED
        );
    }
    if count > targets::MAX_TARGETS {
        bail!(
            "{count} runs, more than a sweep holds ({}); split the study",
            targets::MAX_TARGETS
        );
    }
    let configs = match &study {
        Some(s) => s.configs(base_ref)?,
        None => vec![config_with(base_ref, None)?],
    };
    let shard = shard_of(args)?;
    let mut jobs = Vec::new();
    for (v, cfg) in configs.iter().enumerate() {
        let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
        tita_model::RobotModel::from_urdf_str(&urdf)?.check_postures(&cfg.robot)?;
        let home = home_tcp_m(cfg, &urdf)?;
        for (t, target) in targets.iter().enumerate() {
            let distance = check_target_distance(cfg, home, *target)
                .with_context(|| format!("target {} of the sweep", t + 1))?;
            let index = (t * values.len() + v) as u64;
            if shard.is_some_and(|s| !s.holds(index)) {
                continue;
            }
            let duration_s = args.duration.unwrap_or_else(|| {
                let s = cfg.planner.trajectory.reach_duration_s(distance)
                    + STEADY_WINDOW_S
                    + AUTO_MARGIN_S;
                (s * 1e3).ceil() / 1e3
            });
            jobs.push(Job {
                index,
                value: values[v].clone(),
                target_m: *target,
                duration_s,
            });
        }
    }
    // The longest runs first: the workers then finish together (longest-processing-time
    // order). The rows are written in index order whatever the order they finish in.
    jobs.sort_by(|a, b| {
        b.duration_s
            .total_cmp(&a.duration_s)
            .then(a.index.cmp(&b.index))
    });
    let spec = Spec {
        targets: described,
        target_count: targets.len() as u64,
        target_list: listed.then(|| targets.clone()),
        study: study.clone(),
        duration_s: args.duration,
        config: base.as_ref().map(|(t, _)| t.clone()),
        rows: count,
    };
    Ok(Plan { jobs, spec, shard })
}

/// How `tita sweep` starts its workers: itself, with the same `--config`.
fn worker_command(
    log_dir: &Path,
    config: Option<&Path>,
    study: Option<&Study>,
) -> Result<pool::WorkerCommand> {
    let mut args = Vec::new();
    if let Some(p) = config {
        args.push("--config".to_owned());
        args.push(p.display().to_string());
    }
    args.extend(["sweep".to_owned(), "worker".to_owned()]);
    if let Some(s) = study {
        args.extend(["--set-key".to_owned(), s.key.clone()]);
    }
    Ok(pool::WorkerCommand {
        exe: std::env::current_exe().context("the tita executable")?,
        args,
        log_dir: log_dir.to_owned(),
        timeout: pool::RunTimeout::SWEEP,
    })
}

fn sweep(args: &RunSweep, config: Option<&Path>) -> Result<()> {
    let Some(dir) = &args.out else {
        bail!("tita sweep needs --out DIR (the sweep's folder)");
    };
    let Plan {
        mut jobs,
        spec,
        shard,
    } = plan(args, config)?;
    let count = spec.rows;
    let marks = marks(spec.config.as_deref())?;
    // Ctrl-C or SIGTERM: no new jobs, the ones under way finish, the rows are kept; a second
    // one ends the sweep at once (its workers end at their next row, their stdin closed).
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(signal, 130, Arc::clone(&stop))?;
        signal_hook::flag::register(signal, Arc::clone(&stop))?;
    }
    let (mut journal, mut rows) = if args.resume {
        Journal::resume(dir, &spec, shard)?
    } else {
        (Journal::create(dir, &spec, shard, args.force)?, Vec::new())
    };
    let done: std::collections::HashSet<u64> = rows.iter().map(|r| r.index).collect();
    let total = jobs.len();
    jobs.retain(|j| !done.contains(&j.index));
    let workers = args.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |j| j as usize,
    );
    let workers = workers.min(jobs.len().max(1));
    let log_dir = dir.join("logs");
    std::fs::create_dir_all(&log_dir).with_context(|| format!("{}", log_dir.display()))?;
    let cmd = worker_command(&log_dir, config, spec.study.as_ref())?;
    println!(
        "tita sweep: {} runs{}{} on {workers} workers into {}",
        jobs.len(),
        shard.map_or(String::new(), |s| format!(
            " (shard {}/{} of {count})",
            s.index, s.count
        )),
        if done.is_empty() {
            String::new()
        } else {
            format!(" ({} done before)", done.len())
        },
        dir.display()
    );
    let mut progress = Progress::new(total as u64, rows.len() as u64);
    let wall = Instant::now();
    let (mut busy, mut simulated) = (Duration::ZERO, 0.0);
    let ran = jobs.len();
    pool::run(jobs, workers, &cmd, &stop, |d| {
        journal.append(&d.row)?;
        busy += d.busy;
        simulated += d.row.duration_s;
        progress.row(&d.row);
        rows.push(d.row);
        Ok(())
    })?;
    progress.finish();
    let wall_s = wall.elapsed().as_secs_f64();
    let finished: std::collections::HashSet<u64> = rows.iter().map(|r| r.index).collect();
    if finished.len() < total {
        return Err(VerdictError {
            verdict: "interrupted".into(),
            failures: vec![format!(
                "{} of {total} runs finished and kept in {}; `tita sweep ... --resume` with the \
                 same arguments continues",
                finished.len(),
                dir.display()
            )],
        }
        .into());
    }
    rows.sort_by_key(|r| r.index);
    rows.dedup_by_key(|r| r.index);
    let file = SweepFile { spec, shard, rows };
    table::write(dir, &file)?;
    let maps = draw_maps(dir, &file.rows, file.spec.study.as_ref(), &marks)?;
    journal.finish()?;
    remove_empty_logs(&log_dir);
    print_rows(&file.rows);
    if ran > 0 {
        let busy_s = busy.as_secs_f64();
        println!(
            "  {ran} runs in {wall_s:.1} s: {:.1} runs/min, {:.1}x real time per worker, \
             {:.2} workers busy on average ({simulated:.0} s simulated)",
            ran as f64 / wall_s * 60.0,
            if busy_s > 0.0 {
                simulated / busy_s
            } else {
                0.0
            },
            busy_s / wall_s,
        );
    }
    println!(
        "  {}/{}, {}/{}, {}",
        dir.display(),
        table::CSV,
        dir.display(),
        table::JSON,
        maps.iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// The verdicts of the rows, counted.
fn print_rows(rows: &[Row]) {
    let count = |f: &dyn Fn(&Row) -> bool| rows.iter().filter(|r| f(r)).count();
    println!(
        "tita sweep: {} rows: {} pass, {} fail, {} incomplete; {} out of reach, {} fell",
        rows.len(),
        count(&|r| r.verdict == "pass"),
        count(&|r| r.verdict == "fail"),
        count(&|r| r.verdict == "incomplete"),
        count(&|r| r.reachable == Some(false)),
        count(&|r| r.fell),
    );
}

/// Deletes the workers' logs that hold nothing (and the folder if it is then empty).
fn remove_empty_logs(dir: &Path) {
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            if e.metadata().is_ok_and(|m| m.len() == 0) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    let _ = std::fs::remove_dir(dir);
}

/// The progress of a sweep: a bar with an ETA on a terminal, a line every 10 s otherwise (a
/// cluster job's log).
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: u64,
    done: u64,
    started: Instant,
    first: u64,
    last_line: Instant,
}

impl Progress {
    fn new(total: u64, done: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(total);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{spinner} [{bar:40}] {pos}/{len} runs, {per_sec}, ETA {eta} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            bar.set_position(done);
            bar.reset_eta();
            bar
        });
        Self {
            bar,
            total,
            done,
            started: Instant::now(),
            first: done,
            last_line: Instant::now(),
        }
    }

    fn row(&mut self, row: &Row) {
        self.done += 1;
        let done = self.done;
        match &self.bar {
            Some(bar) => {
                bar.set_position(done);
                if row.verdict != "pass" {
                    bar.set_message(format!("(#{} {})", row.index, row.verdict));
                }
            }
            None if self.last_line.elapsed() >= Duration::from_secs(10) || done == self.total => {
                self.last_line = Instant::now();
                let rate = (done - self.first) as f64 / self.started.elapsed().as_secs_f64();
                let eta = (self.total - done) as f64 / rate.max(1e-9);
                eprintln!(
                    "tita sweep: {done}/{} runs, {:.1} runs/min, ETA {:.0} s",
                    self.total,
                    rate * 60.0,
                    eta
                );
            }
            None => {}
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

fn plot(csv: &Path, out: Option<&Path>, config: Option<&Path>) -> Result<()> {
    let rows = table::read_rows(csv)?;
    if rows.is_empty() {
        bail!("{}: no rows", csv.display());
    }
    let dir = match out {
        Some(d) => d.to_owned(),
        None => csv
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_owned),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("--out {}", dir.display()))?;
    // The study and the `--config` of the sweep, from its `sweep.json` beside the table; a
    // table alone is drawn under `--config`.
    let spec = std::fs::read_to_string(csv.with_file_name(table::JSON))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| serde_json::from_value::<Spec>(v["spec"].clone()).ok());
    let config_text = match &spec {
        Some(s) => s.config.clone(),
        None => base_overlay(config)?.map(|(t, _)| t),
    };
    let study = spec.and_then(|s| s.study);
    let files = draw_maps(&dir, &rows, study.as_ref(), &marks(config_text.as_deref())?)?;
    for f in files {
        println!("{}", f.display());
    }
    Ok(())
}

fn merge(dirs: &[PathBuf], out: &Path, force: bool) -> Result<()> {
    if !force && out.join(table::CSV).exists() {
        bail!(
            "--out {} holds a sweep already ({}): choose another folder, or pass --force",
            out.display(),
            table::CSV
        );
    }
    let parts = dirs
        .iter()
        .map(|d| table::read_dir(d))
        .collect::<Result<Vec<_>>>()?;
    let file = table::merge(parts)?;
    std::fs::create_dir_all(out).with_context(|| format!("--out {}", out.display()))?;
    table::write(out, &file)?;
    draw_maps(
        out,
        &file.rows,
        file.spec.study.as_ref(),
        &marks(file.spec.config.as_deref())?,
    )?;
    print_rows(&file.rows);
    println!("  merged {} shards into {}", dirs.len(), out.display());
    Ok(())
}
