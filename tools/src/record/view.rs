//! `tita view`: the recording's channels live over the Foxglove WebSocket protocol.

use std::io::IsTerminal;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Args;
use recorder::live::ViewerBacklog;
use recorder::{LiveOptions, LiveView, Sample};
use tracing_subscriber::filter::{LevelFilter, Targets};
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::Layer;

use super::{check_duration, open_domain, tap::Tap, urdf, IDLE_SLEEP};

#[derive(Debug, Args)]
pub struct ViewArgs {
    /// iceoryx2 domain of the running services.
    #[arg(long, default_value = shared_types::service::DEFAULT_DOMAIN)]
    domain: String,
    /// TCP port of the WebSocket server (0: any free port).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Address to bind (loopback by default; another address exposes the robot's data).
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Messages queued per viewer before the oldest are dropped (and the rate lowered).
    #[arg(long, default_value_t = 1024)]
    backlog: usize,
}

/// Logs warnings of every crate to stderr and counts the WebSocket server's queue-full events.
fn install_logging() -> ViewerBacklog {
    let backlog = ViewerBacklog::default();
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_filter(LevelFilter::WARN);
    let full = backlog
        .clone()
        .with_filter(Targets::new().with_target("foxglove::websocket", LevelFilter::INFO));
    // A second installation (tests calling twice) keeps the first: nothing to report.
    let _ = tracing_subscriber::registry()
        .with(fmt)
        .with(full)
        .try_init();
    backlog
}

/// The live view's options.
pub fn view_options(
    domain: &str,
    urdf: &str,
    host: &str,
    port: u16,
    backlog: usize,
) -> LiveOptions {
    let mut opts = LiveOptions::new(domain, urdf);
    opts.host = host.to_owned();
    opts.port = port;
    opts.backlog_messages = backlog;
    opts
}

/// Starts the server, saying where it listens.
fn start_live(opts: &LiveOptions) -> Result<LiveView> {
    let backlog = install_logging();
    let live = LiveView::start(opts, backlog)
        .with_context(|| format!("serving on {}:{}", opts.host, opts.port))?;
    println!(
        "serving domain {:?} on ws://{}:{} (Foxglove: Open connection → Foxglove WebSocket → \
         this URL)",
        opts.logger.domain,
        opts.host,
        live.port()
    );
    Ok(live)
}

/// Samples queued for the live view of a run before newer ones are dropped (the view then
/// shows a gap event; the run's own recording is unaffected).
const VIEW_QUEUE: usize = 8192;

/// The live view of a run (`tita run --live`) on its own thread: [`ViewThread::send`] never
/// blocks; a sample the view's queue has no room for is dropped and counted.
pub struct ViewThread {
    tx: Option<mpsc::SyncSender<Sample>>,
    dropped: Arc<AtomicU64>,
    handle: Option<std::thread::JoinHandle<Result<()>>>,
}

impl ViewThread {
    /// Starts the server and its thread.
    pub fn start(opts: &LiveOptions) -> Result<Self> {
        let mut live = start_live(opts)?;
        let (tx, rx) = mpsc::sync_channel::<Sample>(VIEW_QUEUE);
        let handle =
            std::thread::Builder::new()
                .name("tita-live".into())
                .spawn(move || -> Result<()> {
                    let mut last_check = Instant::now();
                    loop {
                        match rx.recv_timeout(Duration::from_millis(100)) {
                            Ok(s) => live.log(&s)?,
                            Err(mpsc::RecvTimeoutError::Timeout) => {}
                            Err(mpsc::RecvTimeoutError::Disconnected) => break,
                        }
                        if last_check.elapsed() >= Duration::from_millis(100) {
                            last_check = Instant::now();
                            if let Some(change) = live.adapt_rate() {
                                eprintln!("tita run --live: {change}");
                            }
                        }
                    }
                    live.stop();
                    Ok(())
                })?;
        Ok(Self {
            tx: Some(tx),
            dropped: Arc::new(AtomicU64::new(0)),
            handle: Some(handle),
        })
    }

    /// Queues one sample for the viewers; drops it when the view is behind.
    pub fn send(&self, sample: Sample) {
        if let Some(tx) = &self.tx {
            if tx.try_send(sample).is_err() {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Samples the view had no room for.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Stops the server.
    pub fn finish(mut self) -> Result<()> {
        self.tx.take();
        match self.handle.take() {
            Some(h) => h
                .join()
                .map_err(|_| anyhow::anyhow!("the live view's thread panicked"))?,
            None => Ok(()),
        }
    }
}

pub fn view(args: &ViewArgs, config: Option<&Path>) -> Result<()> {
    let duration = check_duration(args.duration)?;
    if args.backlog == 0 {
        anyhow::bail!("--backlog must be at least 1");
    }
    let urdf = urdf(config)?;
    let (domain, stop) = open_domain(&args.domain, "tita-view")?;
    let mut tap = Tap::open(&domain)?;
    let opts = view_options(&args.domain, &urdf, &args.host, args.port, args.backlog);
    let mut live = start_live(&opts)?;
    eprintln!("tita view: Ctrl-C stops");
    let t0 = Instant::now();
    let mut last_check = Instant::now();
    let mut clients = 0;
    let mut result = Ok(());
    while !stop.load(Ordering::Relaxed) && duration.is_none_or(|d| t0.elapsed() < d) {
        let mut log_error = None;
        let n = tap.drain(|s| {
            if let Err(e) = live.log(&s) {
                log_error.get_or_insert(e);
            }
        });
        match (n, log_error) {
            (Err(e), _) => {
                result = Err(e.context("reading the services"));
                break;
            }
            (_, Some(e)) => {
                result = Err(anyhow::Error::from(e).context("sending to the viewers"));
                break;
            }
            (Ok(0), None) => std::thread::sleep(IDLE_SLEEP),
            (Ok(_), None) => {}
        }
        if last_check.elapsed() >= Duration::from_millis(100) {
            last_check = Instant::now();
            if let Some(change) = live.adapt_rate() {
                eprintln!("tita view: {change}");
            }
            let now = live.clients();
            if now != clients {
                eprintln!("tita view: {now} viewer(s) connected");
                clients = now;
            }
        }
    }
    live.stop();
    result
}
