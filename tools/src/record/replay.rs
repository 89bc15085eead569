//! `tita replay FILE.mcap [--config OVERLAY] [--json OUT]`: the recorded tasks and robot states
//! through the planner node in this process, each answer compared with the recorded command.
//!
//! The configuration is the recording's own (its `tita.config` metadata: the defaults of this
//! build overlaid with the recorded run's overlay), then `--config` on top. Without `--config`
//! the replay must be bit-identical; with it, it writes the replayed commands to
//! `<FILE>.replay.mcap` and a figure of recorded vs replayed commands to `<FILE>.replay.png`
//! (or under `--out`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use std::sync::mpsc;

use recorder::{Entry, RecordingReader, ReplayWriter, Sample};
use serde::Serialize;
use shared_types::config::Config;
use tita_ipc::SystemClock;

use super::plot::{write_command_plot, CommandPoint};
use crate::cycles::Decimated;
use crate::replay::{Replay, ReplayOptions, ReplayReport, ReplayedCycle};

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording (`tita run` writes `run.mcap` in its folder; `tita record --out`).
    #[arg(value_name = "FILE.mcap")]
    file: PathBuf,
    /// Also write the report as JSON here.
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
    /// With `--config`: where the replayed commands (`replay.mcap`) and the figure
    /// (`replay.png`) go (default: next to FILE, as `<FILE>.replay.mcap` / `.png`).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// A robot side silent longer than this (between the planner's answer and the next state)
    /// counts as a silence, as `planner-svc --state-timeout-ms`.
    #[arg(long, value_name = "MS", default_value_t = 500)]
    state_timeout_ms: u64,
}

/// The report of `tita replay`.
#[derive(Debug, Serialize)]
struct ReplaySummary {
    file: String,
    /// `None`: the recording's own configuration; else the overlay applied on top.
    config_overlay: Option<String>,
    #[serde(flatten)]
    report: ReplayReport,
    wall_time_s: f64,
    cycles_per_s: f64,
    replay_mcap: Option<String>,
    plot: Option<String>,
}

/// `<file>` with its extension replaced by `suffix`, or `dir/name` under `--out`.
fn output_path(file: &Path, out: Option<&Path>, name: &str, suffix: &str) -> PathBuf {
    match out {
        Some(d) => d.join(name),
        None => file.with_extension(suffix),
    }
}

/// Points of the recorded-vs-replayed figure, whatever the recording's length.
const PLOT_POINTS: usize = 8192;
/// Samples per batch from the reader thread, and batches it may read ahead.
const BATCH: usize = 4096;
const READ_AHEAD: usize = 4;

/// Reads the recording's samples to its end and hands them over in batches; an error ends
/// the stream.
fn read_samples(mut reader: RecordingReader, out: mpsc::SyncSender<Result<Vec<(u64, Sample)>>>) {
    let mut batch = Vec::with_capacity(BATCH);
    loop {
        match reader.next_message() {
            Ok(Some(m)) => {
                if let Entry::Sample(s) = m.entry {
                    batch.push((m.log_time_ns, s));
                }
                if batch.len() < BATCH {
                    continue;
                }
            }
            Ok(None) => {
                if !batch.is_empty() {
                    let _ = out.send(Ok(batch));
                }
                return;
            }
            Err(e) => {
                let path = reader.path().to_owned();
                let _ = out.send(Err(anyhow::Error::new(e).context(format!("reading {path}"))));
                return;
            }
        }
        let full = std::mem::replace(&mut batch, Vec::with_capacity(BATCH));
        if out.send(Ok(full)).is_err() {
            return;
        }
    }
}

pub fn replay(args: &ReplayArgs, overlay: Option<&Path>) -> Result<()> {
    let path = &args.file;
    let mut reader = RecordingReader::open(path)?;
    // The configuration and the URDF come at the start of a recording, before the payloads.
    let mut first = Vec::new();
    let mut urdf = None;
    while let Some(m) = reader.next_message()? {
        match m.entry {
            Entry::RobotDescription(d) => {
                urdf = Some(d);
                break;
            }
            Entry::Sample(_) => {
                first.push(m);
                if first.len() > 64 {
                    break;
                }
            }
            _ => {}
        }
    }
    let recorded = reader.config_overlay().unwrap_or_default();
    let user = overlay
        .map(|p| {
            std::fs::read_to_string(p)
                .with_context(|| format!("--config {}", p.display()))
                .map(|t| (t, p.display().to_string()))
        })
        .transpose()?;
    let recorded_origin = format!("{} (recorded in {})", recorded.origin, path.display());
    let mut layers: Vec<(&str, &str)> = vec![(&recorded.toml, &recorded_origin)];
    if let Some((text, origin)) = &user {
        layers.push((text, origin));
    }
    let cfg = Config::from_overlays(&layers)?;
    let urdf = match urdf {
        Some(u) => u,
        None => tita_model::urdf_text(cfg.model.urdf_path())?,
    };
    let opts = ReplayOptions {
        state_timeout_ns: args.state_timeout_ms.saturating_mul(1_000_000),
        ..ReplayOptions::default()
    };
    let mut replay = Replay::new(&cfg, &urdf, opts)?;
    // With an overlay the answers differ: they go to a file of their own and a figure.
    let (mut writer, mut points, mcap_path, png) = if user.is_some() {
        if let Some(d) = &args.out {
            std::fs::create_dir_all(d).with_context(|| format!("--out {}", d.display()))?;
        }
        let mcap_path = output_path(path, args.out.as_deref(), "replay.mcap", "replay.mcap");
        let png = output_path(path, args.out.as_deref(), "replay.png", "replay.png");
        let w = ReplayWriter::create(&mcap_path, &reader.domain().unwrap_or_default())
            .with_context(|| format!("writing {}", mcap_path.display()))?;
        (
            Some(w),
            Some(Decimated::new(PLOT_POINTS)),
            Some(mcap_path),
            Some(png),
        )
    } else {
        (None, None, None, None)
    };
    let mut write_error = None;
    let mut on_cycle = |c: ReplayedCycle<'_>| {
        if let Some(w) = writer.as_mut() {
            if let Err(e) = w.log(c.state.header.stamp_ns, c.command, c.status) {
                write_error.get_or_insert(e);
            }
        }
        if let Some(p) = points.as_mut() {
            p.push(&CommandPoint {
                time_s: c.state.time_s,
                recorded: *c.recorded,
                replayed: *c.command,
            });
        }
    };
    let t0 = Instant::now();
    for m in first {
        if let Entry::Sample(s) = m.entry {
            replay.push(m.log_time_ns, &s, &SystemClock, &mut on_cycle)?;
        }
    }
    // The file is read and decoded on a thread of its own while this one replays (two cores:
    // about twice the speed), a bounded queue of batches between them (flat memory).
    let (batches, from_reader) = mpsc::sync_channel::<Result<Vec<(u64, Sample)>>>(READ_AHEAD);
    let reading = std::thread::Builder::new()
        .name("replay-reader".into())
        .spawn(move || read_samples(reader, batches))
        .context("starting the reader thread")?;
    for batch in from_reader {
        for (log_time_ns, s) in batch? {
            replay.push(log_time_ns, &s, &SystemClock, &mut on_cycle)?;
        }
    }
    reading
        .join()
        .map_err(|_| anyhow::anyhow!("the reader thread panicked"))?;
    let report = replay
        .finish(&SystemClock, &mut on_cycle)
        .with_context(|| format!("replaying {}", path.display()))?;
    let wall_time_s = t0.elapsed().as_secs_f64();
    if let Some(e) = write_error {
        return Err(e).context("writing the replayed commands");
    }
    let replay_mcap = match (writer, &mcap_path) {
        (Some(w), Some(p)) => {
            w.finish()
                .with_context(|| format!("writing {}", p.display()))?;
            Some(p.display().to_string())
        }
        _ => None,
    };
    let plot = match (&points, &png) {
        (Some(points), Some(png)) => {
            write_command_plot(points.points(), png)?;
            Some(png.display().to_string())
        }
        _ => None,
    };
    let summary = ReplaySummary {
        file: path.display().to_string(),
        config_overlay: user.map(|u| u.1),
        cycles_per_s: report.compared as f64 / wall_time_s.max(1e-9),
        report,
        wall_time_s,
        replay_mcap,
        plot,
    };
    print_summary(&summary);
    if let Some(p) = &args.json {
        std::fs::write(p, serde_json::to_string_pretty(&summary)?)
            .with_context(|| format!("--json {}", p.display()))?;
    }
    if summary.config_overlay.is_none() && !summary.report.identical {
        anyhow::bail!("the replay with the recorded configuration is not bit-identical");
    }
    Ok(())
}

fn print_summary(s: &ReplaySummary) {
    let r = &s.report;
    println!(
        "replay of {}{}: {} commands compared in {:.2} s ({:.0} cycles/s); {} tasks, {} states \
         not answered, {} silences",
        s.file,
        s.config_overlay
            .as_ref()
            .map_or(String::new(), |o| format!(" with --config {o}")),
        r.compared,
        s.wall_time_s,
        s.cycles_per_s,
        r.tasks,
        r.states_not_planned,
        r.silences
    );
    println!("  identical: {}", r.identical);
    if r.starts_mid_run && !r.identical {
        println!(
            "  note: the recording starts while the planner was already running (its first \
             status counts more than one cycle): the planner's state before the first recorded \
             cycle is not in the file, so its commands cannot be reproduced exactly"
        );
    }
    if let Some(d) = &r.first_divergence {
        println!(
            "  {} of {} commands differ; first at cycle {} (state {}, t = {:.3} s): {} recorded \
             {} replayed {} (fields differing there: {})",
            r.divergent_cycles,
            r.compared,
            d.cycle,
            d.state_seq,
            d.time_s,
            d.field,
            d.recorded,
            d.replayed,
            d.fields.join(", ")
        );
    }
    if let Some(m) = &s.replay_mcap {
        println!("  replayed commands in {m}");
    }
    if let Some(p) = &s.plot {
        println!("  recorded vs replayed commands: {p}");
    }
}
