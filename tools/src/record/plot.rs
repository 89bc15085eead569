//! `tita plot FILE.mcap`: the run figure (`run.png`'s, same code) from a recording, and the
//! figure of recorded vs replayed commands of `tita replay --config`.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use plotters::style::{BLUE, RED};
use recorder::join::{Cycle, CycleJoin};
use recorder::{Entry, RecordingReader, Sample};
use shared_types::joints::{ARM_JOINTS, LEG_JOINTS};
use shared_types::msg::{TaskKind, WholeBodyCommand};

use crate::cycles::{record, Decimated, PLOT_POINTS};
use crate::figure::{write_plot, write_series_plot, Series, SeriesPanel};

#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The recording.
    #[arg(value_name = "FILE.mcap")]
    file: PathBuf,
    /// The PNG to write (default: FILE with the extension `.png`).
    #[arg(long, value_name = "PNG")]
    out: Option<PathBuf>,
}

/// States a recording's join holds while it waits for their answers (a recorder's drain batch
/// is far shorter).
const JOIN_CAPACITY: usize = 4096;

pub fn plot(args: &PlotArgs) -> Result<()> {
    let path = &args.file;
    // A recording whose recorder was killed is plotted as far as it goes. The reader's errors
    // name the file.
    let mut reader = RecordingReader::recover(path)?;
    let mut urdf = None;
    let mut ranges = None;
    let mut join = CycleJoin::new(JOIN_CAPACITY);
    let mut plot = Decimated::new(PLOT_POINTS);
    let mut target_m = None;
    let mut states = 0u64;
    let add = |c: Cycle, ranges: &(Vec<_>, Vec<_>), plot: &mut Decimated| {
        let v_plan = c.command.map_or(f64::NAN, |c| c.forward_speed_mps);
        plot.push(&record(
            &c.state,
            c.status.as_ref(),
            v_plan,
            &ranges.0,
            &ranges.1,
        ));
    };
    while let Some(m) = reader.next_message()? {
        let sample = match m.entry {
            Entry::RobotDescription(d) => {
                urdf.get_or_insert(d);
                continue;
            }
            Entry::Sample(s) => s,
            _ => continue,
        };
        if ranges.is_none() {
            // The recorded URDF comes before the payloads; without one, the built-in robot.
            let text = urdf.as_deref().unwrap_or(tita_model::BUILTIN_URDF);
            let tree = tita_model::JointTree::from_urdf_str(text)?;
            ranges = Some((tree.ranges_of(&LEG_JOINTS), tree.ranges_of(&ARM_JOINTS)));
        }
        let Some(ranges) = ranges.as_ref() else {
            continue;
        };
        match sample {
            Sample::State(s) => {
                states += 1;
                join.state(s, &mut |c| add(c, ranges, &mut plot));
            }
            Sample::Command(c) => join.command(c),
            Sample::Status(s) => join.status(s),
            Sample::Task(t) => {
                if TaskKind::from_u32(t.kind) == Some(TaskKind::Reach) {
                    target_m = Some(t.target_m);
                }
            }
        }
        join.drain(u64::MAX, &mut |c| add(c, ranges, &mut plot));
    }
    if let Some(ranges) = &ranges {
        join.flush(u64::MAX, &mut |c| add(c, ranges, &mut plot));
    }
    if reader.truncated() {
        eprintln!(
            "tita plot: {} ends before its footer (the recorder did not finish it); plotting \
             the {states} states it holds",
            path.display()
        );
    }
    if states == 0 {
        bail!(
            "{} holds no robot state: nothing to plot (is it a recording of the stack's \
             services?)",
            path.display()
        );
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.file.with_extension("png"));
    write_plot(plot.points(), target_m, &out)?;
    println!(
        "{states} states of {} plotted to {}",
        args.file.display(),
        out.display()
    );
    Ok(())
}

/// One point of the recorded-vs-replayed figure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandPoint {
    /// Robot time of the state the commands answer, s.
    pub time_s: f64,
    pub recorded: WholeBodyCommand,
    pub replayed: WholeBodyCommand,
}

/// Recorded vs replayed commands over robot time: forward speed, yaw rate, body height and the
/// arm's J1..J3 targets.
pub fn write_command_plot(points: &[CommandPoint], path: &std::path::Path) -> Result<()> {
    let line = |f: &dyn Fn(&CommandPoint) -> f64| -> Vec<(f64, f64)> {
        points
            .iter()
            .map(|p| (p.time_s, f(p)))
            .filter(|(t, v)| t.is_finite() && v.is_finite())
            .collect()
    };
    let both = |f: &dyn Fn(&WholeBodyCommand) -> f64| -> Vec<Series<'static>> {
        vec![
            ("recorded", BLUE, line(&|p| f(&p.recorded))),
            ("replayed", RED, line(&|p| f(&p.replayed))),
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
