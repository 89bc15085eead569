//! `tita record`: attaches to the services of a running domain and records them as MCAP;
//! `tita view`: serves them live to Foxglove; `tita replay`: feeds a recording through the
//! planner node; `tita plot`: the run figure from a recording; `tita recover`: a complete copy of
//! a recording whose recorder was killed.
//!
//! `record` and `view` read through recorder inboxes ([`tap::Tap`]) in this process: the
//! services never wait for them. `record` hands the samples to a writer thread
//! ([`WriterThread`], also used by `tita run --record`): encoding, compression and disk writes
//! never delay the draining; Ctrl-C or `--duration` ends it and closes the file properly.

mod plot;
mod recover;
mod replay;
pub mod tap;
mod view;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use recorder::{ConfigOverlay, RecordOptions, Recorder, RecordingSummary, Sample};
use shared_types::config::Config;
use tita_ipc::Domain;

pub use plot::{plot, PlotArgs};
pub use recover::{recover, RecoverArgs};
pub use replay::{replay, ReplayArgs};
pub use view::{view, view_options, ViewArgs, ViewThread};

/// Pause of the drain loop when nothing was pending.
const IDLE_SLEEP: Duration = Duration::from_micros(500);

#[derive(Debug, Args)]
pub struct RecordArgs {
    /// iceoryx2 domain of the running services.
    #[arg(long, default_value = shared_types::service::DEFAULT_DOMAIN)]
    domain: String,
    /// The MCAP file to write (created or truncated).
    #[arg(long, value_name = "FILE.mcap")]
    out: PathBuf,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Robot time between two link-frame messages (/tf), s.
    #[arg(long, default_value_t = 0.02, value_name = "S")]
    frames_period: f64,
}

/// Checks a `--duration`.
fn check_duration(d: Option<f64>) -> Result<Option<Duration>> {
    match d {
        None => Ok(None),
        Some(s) if s.is_finite() && s > 0.0 => Ok(Some(Duration::from_secs_f64(s))),
        Some(s) => bail!("--duration must be a positive number of seconds, got {s}"),
    }
}

/// Opens the domain and installs the stop flag (after the domain: see `tita_ipc::domain`).
fn open_domain(name: &str, node: &str) -> Result<(Domain, Arc<AtomicBool>)> {
    shared_types::service::validate_domain(name).with_context(|| format!("--domain {name:?}"))?;
    let domain = Domain::open(name, node)?;
    let stop = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&stop))?;
    signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&stop))?;
    Ok((domain, stop))
}

fn urdf(config: Option<&Path>) -> Result<String> {
    let cfg = Config::load(config)?;
    Ok(tita_model::urdf_text(cfg.model.urdf_path())?)
}

/// The text of the `--config` overlay, recorded with the data (a replay starts from it).
pub fn config_overlay(config: Option<&Path>) -> Result<ConfigOverlay> {
    match config {
        None => Ok(ConfigOverlay::default()),
        Some(p) => Ok(ConfigOverlay {
            origin: p.display().to_string(),
            toml: std::fs::read_to_string(p)
                .with_context(|| format!("--config {}", p.display()))?,
        }),
    }
}

/// A recording on its own thread: [`WriterThread::send`] never blocks (an unbounded queue; the
/// writer encodes, compresses and writes), [`WriterThread::finish`] closes the file.
pub struct WriterThread {
    tx: mpsc::Sender<Sample>,
    handle: std::thread::JoinHandle<Result<RecordingSummary>>,
}

impl WriterThread {
    /// Creates the file and starts the writer.
    pub fn start(path: &Path, opts: &RecordOptions) -> Result<Self> {
        let recorder = Recorder::create(path, opts)
            .with_context(|| format!("recording {}", path.display()))?;
        let (tx, rx) = mpsc::channel::<Sample>();
        let handle = std::thread::Builder::new()
            .name("tita-record-writer".into())
            .spawn(move || write_all(recorder, rx))?;
        Ok(Self { tx, handle })
    }

    /// Queues one sample (a writer that failed reports it from [`WriterThread::finish`]).
    pub fn send(&self, sample: Sample) {
        let _ = self.tx.send(sample);
    }

    /// Writes what is queued, closes the file and returns what it holds.
    pub fn finish(self) -> Result<RecordingSummary> {
        drop(self.tx);
        self.handle
            .join()
            .map_err(|_| anyhow::anyhow!("the recording's writer thread panicked"))?
    }
}

pub fn record(args: &RecordArgs, config: Option<&Path>) -> Result<()> {
    let duration = check_duration(args.duration)?;
    if !(args.frames_period.is_finite() && args.frames_period >= 0.0) {
        bail!(
            "--frames-period must be a non-negative number of seconds, got {}",
            args.frames_period
        );
    }
    let urdf = urdf(config)?;
    let mut opts = RecordOptions::new(&args.domain, &urdf);
    opts.logger.frames_period_s = args.frames_period;
    opts.config = config_overlay(config)?;
    let (domain, stop) = open_domain(&args.domain, "tita-record")?;
    let mut tap = tap::Tap::open(&domain)?;
    let writer = WriterThread::start(&args.out, &opts)
        .with_context(|| format!("--out {}", args.out.display()))?;

    eprintln!(
        "recording domain {:?} to {} ({}); Ctrl-C stops",
        args.domain,
        args.out.display(),
        duration.map_or("until stopped".to_owned(), |d| format!(
            "for {:.1} s",
            d.as_secs_f64()
        ))
    );
    let t0 = Instant::now();
    let mut drain_error = None;
    while !stop.load(Ordering::Relaxed) && duration.is_none_or(|d| t0.elapsed() < d) {
        match tap.drain(|s| writer.send(s)) {
            Ok(0) => std::thread::sleep(IDLE_SLEEP),
            Ok(_) => {}
            Err(e) => {
                drain_error = Some(e);
                break;
            }
        }
    }
    let summary = writer.finish()?;
    print_summary(&summary, t0.elapsed());
    if let Some(e) = drain_error {
        return Err(e.context("reading the services"));
    }
    Ok(())
}

/// The writer thread: records every sample until the channel closes, then finishes the file.
fn write_all(mut recorder: Recorder, rx: mpsc::Receiver<Sample>) -> Result<RecordingSummary> {
    loop {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(s) => recorder.log(&s)?,
            Err(mpsc::RecvTimeoutError::Timeout) => recorder.tick()?,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    Ok(recorder.finish()?)
}

pub fn print_summary(s: &RecordingSummary, wall: Duration) {
    println!(
        "recorded {:.1} s to {} ({:.2} MB)",
        wall.as_secs_f64(),
        s.path.display(),
        s.bytes as f64 / 1e6
    );
    for (name, c) in &s.services {
        let range = match (c.first_seq, c.last_seq) {
            (Some(a), Some(b)) => format!("seq {a}..{b}"),
            _ => "nothing".to_owned(),
        };
        println!(
            "  {name:<15} {:>8} messages, {range}, {} missing in {} gaps, {} restarts",
            c.received, c.missing, c.gaps, c.restarts
        );
    }
    if s.sequence_events > 0 {
        println!(
            "  {} sequence events written to /recorder/gap",
            s.sequence_events
        );
    }
}
