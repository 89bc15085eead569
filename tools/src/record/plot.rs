//! `tita plot FILE.mcap`: the run figure (`run.png`'s, same code) from a recording, and the
//! figure of recorded vs replayed commands of `tita replay --config`.

use std::collections::HashMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use plotters::style::{BLUE, RED};
use recorder::replay::ReplayedAnswers;
use recorder::Recording;
use shared_types::msg::{PlannerStatus, TaskKind, WholeBodyCommand};

use crate::run::plot::{write_plot, write_series_plot, Series, SeriesPanel};
use crate::run::scenario::{joint_ranges, record, PLOT_POINTS};
use crate::run::trace::{CycleRecord, Decimated};

#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The recording.
    #[arg(value_name = "FILE.mcap")]
    file: PathBuf,
    /// The PNG to write (default: FILE with the extension `.png`).
    #[arg(long, value_name = "PNG")]
    out: Option<PathBuf>,
}

/// Every recorded state as the run's trace has it: with the command and status answering it,
/// or unanswered.
pub fn cycle_records(rec: &Recording, urdf: &str) -> Result<Vec<CycleRecord>> {
    let (legs, arm) = joint_ranges(urdf)?;
    let statuses: HashMap<u64, &PlannerStatus> = rec
        .statuses
        .iter()
        .map(|s| (s.answers_state_seq, s))
        .collect();
    let commands: HashMap<u64, &WholeBodyCommand> = rec
        .commands
        .iter()
        .map(|c| (c.answers_state_seq, c))
        .collect();
    let mut states: Vec<_> = rec.states.iter().collect();
    states.sort_by_key(|s| s.header.seq);
    Ok(states
        .into_iter()
        .map(|s| {
            let seq = s.header.seq;
            let v_plan = commands.get(&seq).map_or(f64::NAN, |c| c.forward_speed_mps);
            record(s, statuses.get(&seq).copied(), v_plan, &legs, &arm)
        })
        .collect())
}

pub fn plot(args: &PlotArgs) -> Result<()> {
    let rec = match Recording::read(&args.file) {
        Ok(r) => r,
        Err(e) => {
            let r = Recording::recover(&args.file)
                .with_context(|| format!("reading {}", args.file.display()))?;
            eprintln!(
                "tita plot: {}: {e:#}; plotting the {} states it holds",
                args.file.display(),
                r.states.len()
            );
            r
        }
    };
    let urdf = rec
        .robot_description
        .clone()
        .unwrap_or_else(|| tita_model::BUILTIN_URDF.to_owned());
    let mut plot = Decimated::new(PLOT_POINTS);
    for r in cycle_records(&rec, &urdf)? {
        plot.push(&r);
    }
    let target_m = rec
        .tasks
        .iter()
        .rev()
        .find(|t| TaskKind::from_u32(t.kind) == Some(TaskKind::Reach))
        .map(|t| t.target_m);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.file.with_extension("png"));
    write_plot(plot.points(), target_m, &out)?;
    println!(
        "{} states of {} plotted to {}",
        rec.states.len(),
        args.file.display(),
        out.display()
    );
    Ok(())
}

/// Recorded vs replayed commands over robot time: forward speed, yaw rate, body height and the
/// arm's J1..J3 targets.
pub fn write_command_plot(
    rec: &Recording,
    answers: &ReplayedAnswers,
    path: &std::path::Path,
) -> Result<()> {
    let time: HashMap<u64, f64> = rec
        .states
        .iter()
        .map(|s| (s.header.seq, s.time_s))
        .collect();
    // About 4000 points per line.
    let step = (answers.commands.len() / 4000).max(1);
    let line = |cmds: &mut dyn Iterator<Item = &WholeBodyCommand>,
                f: &dyn Fn(&WholeBodyCommand) -> f64|
     -> Vec<(f64, f64)> {
        cmds.step_by(step)
            .filter_map(|c| time.get(&c.answers_state_seq).map(|t| (*t, f(c))))
            .filter(|(t, v)| t.is_finite() && v.is_finite())
            .collect()
    };
    let both = |f: &dyn Fn(&WholeBodyCommand) -> f64| -> Vec<Series<'static>> {
        vec![
            ("recorded", BLUE, line(&mut answers.recorded.iter(), f)),
            (
                "replayed",
                RED,
                line(&mut answers.commands.iter().map(|(_, c)| c), f),
            ),
        ]
    };
    let mut panels = vec![
        SeriesPanel {
            title: "Forward speed command".into(),
            y_label: "speed (m/s)".into(),
            series: both(&|c| c.forward_speed_mps),
        },
        SeriesPanel {
            title: "Yaw rate command".into(),
            y_label: "yaw rate (rad/s)".into(),
            series: both(&|c| c.yaw_rate_radps),
        },
        SeriesPanel {
            title: "Body height command".into(),
            y_label: "height (m)".into(),
            series: both(&|c| c.body_height_m),
        },
    ];
    for j in 0..3 {
        panels.push(SeriesPanel {
            title: format!("Arm J{} target", j + 1),
            y_label: "angle (rad)".into(),
            series: both(&move |c| c.arm_q_rad[j]),
        });
    }
    write_series_plot(&panels, path)
}
