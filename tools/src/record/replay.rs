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
use recorder::replay::{ReplayOptions, ReplayReport};
use recorder::Recording;
use serde::Serialize;
use shared_types::clock::MonotonicClock;
use shared_types::config::Config;

use super::plot::write_command_plot;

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

/// The planner's clock for the statuses' timing fields.
struct SystemClock;

impl MonotonicClock for SystemClock {
    fn now_ns(&self) -> u64 {
        tita_ipc::monotonic_ns()
    }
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

pub fn replay(args: &ReplayArgs, overlay: Option<&Path>) -> Result<()> {
    let rec =
        Recording::read(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let recorded = rec.config_overlay().unwrap_or_default();
    let user = overlay
        .map(|p| {
            std::fs::read_to_string(p)
                .with_context(|| format!("--config {}", p.display()))
                .map(|t| (t, p.display().to_string()))
        })
        .transpose()?;
    let recorded_origin = format!("{} (recorded in {})", recorded.origin, args.file.display());
    let mut layers: Vec<(&str, &str)> = vec![(&recorded.toml, &recorded_origin)];
    if let Some((text, origin)) = &user {
        layers.push((text, origin));
    }
    let cfg = Config::from_overlays(&layers)?;
    let urdf = match &rec.robot_description {
        Some(u) => u.clone(),
        None => tita_model::urdf_text(cfg.model.urdf_path())?,
    };
    let opts = ReplayOptions {
        state_timeout_ns: args.state_timeout_ms.saturating_mul(1_000_000),
        keep_answers: user.is_some(),
    };
    let t0 = Instant::now();
    let (report, answers) = recorder::replay::replay(&rec, &cfg, &urdf, &SystemClock, opts)
        .with_context(|| format!("replaying {}", args.file.display()))?;
    let wall_time_s = t0.elapsed().as_secs_f64();

    let (mut replay_mcap, mut plot) = (None, None);
    if user.is_some() {
        if let Some(d) = &args.out {
            std::fs::create_dir_all(d).with_context(|| format!("--out {}", d.display()))?;
        }
        let domain = rec
            .channels
            .values()
            .find_map(|c| c.metadata.get("domain").cloned())
            .unwrap_or_default();
        let mcap_path = output_path(
            &args.file,
            args.out.as_deref(),
            "replay.mcap",
            "replay.mcap",
        );
        recorder::writer::write_replay(&mcap_path, &domain, &answers)
            .with_context(|| format!("writing {}", mcap_path.display()))?;
        let png = output_path(&args.file, args.out.as_deref(), "replay.png", "replay.png");
        write_command_plot(&rec, &answers, &png)?;
        replay_mcap = Some(mcap_path.display().to_string());
        plot = Some(png.display().to_string());
    }
    let summary = ReplaySummary {
        file: args.file.display().to_string(),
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
