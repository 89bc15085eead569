//! The sweep's workers: one process each (`tita sweep worker`), jobs as JSON lines on its
//! stdin, rows as CSV lines on its stdout.
//!
//! A process per worker, not a thread: the release build aborts on a panic (the services must
//! never unwind through shared memory), and a worker that dies — a panic, the OOM killer —
//! takes only its own target with it. That target becomes a row saying how the worker died;
//! the next target gets a new worker. Processes also share no allocator, so two workers on two
//! cores scale as two runs do.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use super::job::{Bench, Job};
use super::row::Row;
use super::study::config_with;

/// How to start a worker.
#[derive(Debug, Clone)]
pub struct WorkerCommand {
    /// The `tita` executable.
    pub exe: PathBuf,
    /// Its arguments (`[--config FILE] sweep worker [--set-key KEY]`).
    pub args: Vec<String>,
    /// Where each worker's stderr goes (`worker-K.log`).
    pub log_dir: PathBuf,
}

/// A finished job: its row and how long the worker took over it.
#[derive(Debug)]
pub struct Done {
    pub row: Row,
    pub busy: Duration,
}

struct Worker {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    log: PathBuf,
}

impl Worker {
    fn start(cmd: &WorkerCommand, k: usize) -> Result<Self> {
        let log = cmd.log_dir.join(format!("worker-{k}.log"));
        let err = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .with_context(|| format!("worker log {}", log.display()))?;
        let mut child = Command::new(&cmd.exe)
            .args(&cmd.args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(err)
            .spawn()
            .with_context(|| format!("starting a worker ({})", cmd.exe.display()))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            anyhow::bail!("a worker started without its pipes");
        };
        Ok(Self {
            child,
            stdin,
            stdout: BufReader::new(stdout),
            log,
        })
    }

    /// The row of `job`, or `None` if the worker died over it.
    fn ask(&mut self, job: &Job) -> Option<String> {
        let line = serde_json::to_string(job).ok()?;
        writeln!(self.stdin, "{line}").ok()?;
        self.stdin.flush().ok()?;
        let mut answer = String::new();
        match self.stdout.read_line(&mut answer) {
            Ok(n) if n > 0 => Some(answer),
            _ => None,
        }
    }

    /// How the worker ended, and the last line of its log.
    fn death(mut self) -> String {
        drop(self.stdin);
        let status = match self.child.wait() {
            Ok(s) => match (s.code(), s.signal()) {
                (_, Some(sig)) => format!("signal {sig}"),
                (Some(c), _) => format!("exit code {c}"),
                _ => s.to_string(),
            },
            Err(e) => format!("unknown ({e})"),
        };
        let tail = std::fs::read_to_string(&self.log)
            .ok()
            .and_then(|t| {
                t.lines()
                    .rev()
                    .find(|l| !l.trim().is_empty())
                    .map(str::to_owned)
            })
            .unwrap_or_else(|| "(empty)".into());
        format!("the worker died on this target ({status}); the last line of its log: {tail}")
    }

    fn finish(mut self) {
        drop(self.stdin);
        let _ = self.child.wait();
    }
}

/// Runs `jobs` on `workers` worker processes, handing each finished one to `done` (in the
/// order they finish). Stops handing out jobs once `stop` is set; the jobs under way finish.
pub fn run(
    jobs: Vec<Job>,
    workers: usize,
    cmd: &WorkerCommand,
    stop: &AtomicBool,
    mut done: impl FnMut(Done) -> Result<()>,
) -> Result<()> {
    let queue = Mutex::new(VecDeque::from(jobs));
    let (tx, rx) = mpsc::channel::<Result<Done>>();
    std::thread::scope(|scope| -> Result<()> {
        for k in 0..workers.max(1) {
            let (tx, queue) = (tx.clone(), &queue);
            scope.spawn(move || {
                let mut worker: Option<Worker> = None;
                loop {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let job = match queue.lock() {
                        Ok(mut q) => q.pop_front(),
                        Err(_) => None,
                    };
                    let Some(job) = job else { break };
                    let mut w = match worker.take() {
                        Some(w) => w,
                        None => match Worker::start(cmd, k) {
                            Ok(w) => w,
                            Err(e) => {
                                let _ = tx.send(Err(e));
                                break;
                            }
                        },
                    };
                    let t0 = Instant::now();
                    let row = match w.ask(&job) {
                        Some(line) => {
                            worker = Some(w);
                            Row::from_csv_line(&line).unwrap_or_else(|e| {
                                Row::failed(
                                    &job,
                                    &format!("the worker answered an unreadable row ({e})"),
                                )
                            })
                        }
                        None => Row::failed(&job, &w.death()),
                    };
                    let busy = t0.elapsed();
                    if tx.send(Ok(Done { row, busy })).is_err() {
                        break;
                    }
                }
                if let Some(w) = worker {
                    w.finish();
                }
            });
        }
        drop(tx);
        let mut first_error = None;
        for d in rx {
            match d.and_then(&mut done) {
                Ok(()) => {}
                Err(e) => {
                    // Stop handing out jobs; the ones under way finish.
                    if let Ok(mut q) = queue.lock() {
                        q.clear();
                    }
                    first_error.get_or_insert(e);
                }
            }
        }
        first_error.map_or(Ok(()), Err)
    })
}

/// The worker's side: jobs from stdin, rows to stdout, until stdin closes. The configuration
/// of each `--set` value is built once. SIGINT and SIGTERM are left to the sweep, which stops
/// handing out jobs and closes this worker's stdin when its job is done.
pub fn serve(base: Option<&Path>, set_key: Option<&str>) -> Result<()> {
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGINT, std::sync::Arc::clone(&stop))?;
    signal_hook::flag::register(signal_hook::consts::SIGTERM, stop)?;
    let base_text = super::base_overlay(base)?;
    let mut benches: Vec<(String, Bench)> = Vec::new();
    let stdin = std::io::stdin();
    let mut out = std::io::stdout().lock();
    for line in stdin.lock().lines() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let job: Job = serde_json::from_str(&line).context("a job from the sweep")?;
        let at = match benches.iter().position(|(v, _)| *v == job.value) {
            Some(i) => i,
            None => {
                let cfg = config_with(
                    base_text.as_ref().map(|(t, o)| (t.as_str(), o.as_str())),
                    set_key.map(|k| (k, job.value.as_str())),
                )?;
                benches.push((job.value.clone(), Bench::new(cfg)?));
                benches.len() - 1
            }
        };
        let row = benches[at].1.run(&job);
        out.write_all(row.to_csv_line()?.as_bytes())?;
        out.flush()?;
    }
    Ok(())
}
