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
use std::os::unix::process::{CommandExt, ExitStatusExt};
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
    /// How long a run may take before its worker is killed as hung.
    pub timeout: RunTimeout,
}

/// The wall-clock limit of one run: `per_simulated_s` seconds per simulated second, and never
/// less than `min_s` (a healthy run takes a tenth of its simulated time on one core).
#[derive(Debug, Clone, Copy)]
pub struct RunTimeout {
    pub per_simulated_s: f64,
    pub min_s: f64,
}

impl RunTimeout {
    /// The sweep's: ten times the simulated time (a run a hundred times slower than usual),
    /// at least a minute.
    pub const SWEEP: Self = Self {
        per_simulated_s: 10.0,
        min_s: 60.0,
    };

    fn of(&self, job: &Job) -> Duration {
        Duration::from_secs_f64((self.per_simulated_s * job.duration_s).max(self.min_s))
    }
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
    /// The worker's stdout, line by line, from a reader thread (so that a hung run can time
    /// out).
    lines: mpsc::Receiver<std::io::Result<String>>,
    log: PathBuf,
}

/// Forwards `stdout`'s lines until it closes (the worker ended or was killed).
fn read_lines(stdout: ChildStdout) -> mpsc::Receiver<std::io::Result<String>> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut reader = BufReader::new(stdout);
        loop {
            let mut line = String::new();
            let got = reader.read_line(&mut line);
            let end = !matches!(got, Ok(n) if n > 0);
            if (!end || got.is_err()) && tx.send(got.map(|_| line)).is_err() {
                break;
            }
            if end {
                break;
            }
        }
    });
    rx
}

/// What a worker gave for a job.
enum Answer {
    Row(Box<Row>),
    /// It died (or answered something that is not the job's row, and was killed): why.
    Died(String),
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
            // Its own process group: a Ctrl-C at the terminal reaches the sweep, which lets
            // the job under way finish, not the worker.
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting a worker ({})", cmd.exe.display()))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            anyhow::bail!("a worker started without its pipes");
        };
        Ok(Self {
            child,
            stdin,
            lines: read_lines(stdout),
            log,
        })
    }

    /// Runs `job` on the worker: its row, or how the worker died over it. A worker that
    /// answers a cut line, or the row of another job, is killed.
    fn ask(&mut self, job: &Job, timeout: &RunTimeout) -> Answer {
        let log_start = std::fs::metadata(&self.log).map_or(0, |m| m.len());
        let sent = serde_json::to_string(job)
            .map_err(std::io::Error::other)
            .and_then(|line| writeln!(self.stdin, "{line}"))
            .and_then(|()| self.stdin.flush());
        let limit = timeout.of(job);
        let why = match sent.map(|()| self.lines.recv_timeout(limit)) {
            Ok(Ok(Ok(answer))) if answer.ends_with('\n') => match Row::from_csv_line(&answer) {
                Ok(row) if row.index == job.index && row.value == job.value => {
                    return Answer::Row(Box::new(row))
                }
                Ok(row) => format!("the worker answered the row of run {}", row.index),
                Err(e) => format!("the worker answered an unreadable row ({e})"),
            },
            Ok(Ok(Ok(_))) => "the worker's row was cut short".to_owned(),
            Ok(Err(mpsc::RecvTimeoutError::Timeout)) => format!(
                "the run took longer than {:.0} s of wall time ({} s simulated): killed as hung",
                limit.as_secs_f64(),
                job.duration_s
            ),
            _ => String::new(),
        };
        if !why.is_empty() {
            let _ = self.child.kill();
        }
        Answer::Died(self.death(log_start, &why))
    }

    /// How the worker ended, and the last line its log gained since `log_start` (a panic's
    /// message: `serve` prints it on one line).
    fn death(&mut self, log_start: u64, why: &str) -> String {
        let status = match self.child.wait() {
            Ok(s) => match (s.code(), s.signal()) {
                (_, Some(sig)) => format!("signal {sig}"),
                (Some(c), _) => format!("exit code {c}"),
                _ => s.to_string(),
            },
            Err(e) => format!("unknown ({e})"),
        };
        let tail = std::fs::read(&self.log)
            .ok()
            .and_then(|bytes| {
                let new = bytes.get(log_start as usize..)?;
                String::from_utf8_lossy(new)
                    .lines()
                    .rev()
                    .find(|l| !l.trim().is_empty())
                    .map(str::to_owned)
            })
            .unwrap_or_else(|| "(nothing)".into());
        let why = if why.is_empty() {
            String::new()
        } else {
            format!("{why}; ")
        };
        format!("{why}the worker died on this target ({status}); the last line of its log: {tail}")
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
                    let row = match w.ask(&job, &cmd.timeout) {
                        Answer::Row(row) => {
                            worker = Some(w);
                            *row
                        }
                        // Interrupted: the job is left for `--resume` (a worker that dies
                        // then may have been stopped with the sweep).
                        Answer::Died(_) if stop.load(Ordering::Relaxed) => break,
                        Answer::Died(why) => Row::failed(&job, &why),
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
    // A panic aborts (the release build): its message goes to the log on one line, the line
    // the sweep's row of this target quotes.
    std::panic::set_hook(Box::new(|info| {
        eprintln!("{}", info.to_string().replace('\n', " "));
    }));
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

#[cfg(test)]
mod tests {
    use super::*;

    fn job(index: u64) -> Job {
        Job {
            index,
            value: String::new(),
            target_m: [index as f64, 0.0, 0.8],
            duration_s: 1.0,
        }
    }

    /// The rows the pool gives for jobs 0 and 1 on one worker that runs `script` (sh).
    fn rows_of(script: &str, name: &str) -> Vec<Row> {
        let log_dir = std::env::temp_dir().join(format!("tita-pool-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&log_dir).expect("log dir");
        let cmd = WorkerCommand {
            exe: "/bin/sh".into(),
            args: vec!["-c".into(), script.into()],
            log_dir: log_dir.clone(),
            timeout: RunTimeout {
                per_simulated_s: 0.0,
                min_s: 0.5,
            },
        };
        let mut rows = Vec::new();
        run(
            vec![job(0), job(1)],
            1,
            &cmd,
            &AtomicBool::new(false),
            |d| {
                rows.push(d.row);
                Ok(())
            },
        )
        .expect("the pool runs");
        std::fs::remove_dir_all(&log_dir).ok();
        rows.sort_by_key(|r| r.index);
        rows
    }

    #[test]
    fn a_worker_that_dies_or_answers_wrong_costs_its_job_a_failed_row_and_no_more() {
        // A panic: its one-line message on stderr, then the abort's exit.
        let r = rows_of(
            "read job; echo 'panicked at src/x.rs:1:1: boom' >&2; exit 101",
            "panic",
        );
        assert_eq!(r.iter().map(|r| r.index).collect::<Vec<_>>(), [0, 1]);
        for row in &r {
            assert_eq!(row.verdict, "fail");
            assert!(
                row.problems
                    .contains("the worker died on this target (exit code 101)")
                    && row
                        .problems
                        .ends_with("the last line of its log: panicked at src/x.rs:1:1: boom"),
                "{row:?}"
            );
        }
        // The row of another job: the worker is killed, the job is a failed row.
        let other = Row::failed(&job(99), "").to_csv_line().expect("line");
        let r = rows_of(
            &format!("while read job; do printf '%s' '{other}'; done"),
            "other",
        );
        assert!(
            r.iter().all(|r| r
                .problems
                .starts_with("the worker answered the row of run 99")),
            "{r:?}"
        );
        // A line cut short (no newline): the same.
        let r = rows_of("read job; printf '0,,1.0'; exit 0", "cut");
        assert!(
            r.iter()
                .all(|r| r.problems.starts_with("the worker's row was cut short")),
            "{r:?}"
        );
        // A healthy worker's rows pass through as they are.
        let good = |i: u64| Row::failed(&job(i), "fine").to_csv_line().expect("line");
        let (g0, g1) = (good(0), good(1));
        let r = rows_of(
            &format!("read a; printf '%s' '{g0}'; read b; printf '%s' '{g1}'"),
            "good",
        );
        assert_eq!(
            r.iter().map(|r| r.problems.as_str()).collect::<Vec<_>>(),
            ["fine", "fine"]
        );
        // A run that hangs: its worker is killed at the run's limit (0.5 s here).
        let t0 = Instant::now();
        let r = rows_of("read job; sleep 30", "hung");
        assert!(t0.elapsed() < Duration::from_secs(20), "{:?}", t0.elapsed());
        assert!(
            r.iter().all(|r| r.problems.contains(
                "(1 s simulated): killed as hung; the worker died on this target (signal 9)"
            )),
            "{r:?}"
        );
    }
}
