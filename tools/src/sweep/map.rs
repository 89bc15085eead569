//! The sweep's maps: heatmaps of the steady error, the peak tracking error and the
//! reachability over an x-y slice (at the grid's height nearest the paper's target) and an x-z
//! slice (at the grid's y nearest the robot's start), with the start and the paper's target
//! drawn. One PNG per slice (and per `--set` value).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;

use super::row::Row;
use crate::figure::register_font;

/// Where the robot starts and what the paper asks, drawn on every map.
#[derive(Debug, Clone, Copy)]
pub struct Marks {
    /// The EE at the start, m.
    pub start_m: [f64; 3],
    /// The paper's reach target, m.
    pub paper_target_m: [f64; 3],
}

/// A slice of the workspace: the two axes drawn and the third held.
#[derive(Debug, Clone, Copy)]
struct Slice {
    name: &'static str,
    axes: (usize, usize),
    held: usize,
}

const SLICES: [Slice; 2] = [
    Slice {
        name: "xy",
        axes: (0, 1),
        held: 2,
    },
    Slice {
        name: "xz",
        axes: (0, 2),
        held: 1,
    },
];

const AXIS: [&str; 3] = ["x", "y", "z"];

/// The steady error's colour scale, log10 of mm: 1 µm to 10 mm.
const STEADY_LOG_MM: (f64, f64) = (-3.0, 1.0);
/// The peak tracking error's colour scale, mm.
const TRACKING_MM: (f64, f64) = (0.0, 2.0);

fn coord(r: &Row, k: usize) -> f64 {
    [r.x_m, r.y_m, r.z_m][k]
}

/// Sorted distinct values.
fn distinct(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    v
}

/// The smallest spacing between distinct values (a cell's width), 0.1 m for a single value.
fn cell(values: &[f64]) -> f64 {
    if values.len() < 2 {
        return 0.1;
    }
    values
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min)
}

/// What a panel shows of a row: a colour, or none (a missing figure is drawn grey).
type Shade = fn(&Row) -> Option<RGBColor>;

fn viridis(v: f64, (lo, hi): (f64, f64)) -> RGBColor {
    ViridisRGB::get_color_normalized(v.clamp(lo, hi), lo, hi)
}

fn steady(r: &Row) -> Option<RGBColor> {
    let e = if r.reachable == Some(true) {
        r.steady_error_max_m
    } else {
        r.steady_error_to_goal_max_m
    };
    e.is_finite()
        .then(|| viridis((e * 1e3).max(1e-9).log10(), STEADY_LOG_MM))
}

fn tracking(r: &Row) -> Option<RGBColor> {
    r.tracking_error_max_m
        .is_finite()
        .then(|| viridis(r.tracking_error_max_m * 1e3, TRACKING_MM))
}

/// Reached (pass) green, out of reach but settled at the closest point amber, failed red.
fn reach(r: &Row) -> Option<RGBColor> {
    Some(match (r.verdict.as_str(), r.reachable) {
        ("pass", Some(true)) => RGBColor(46, 160, 67),
        ("pass", _) => RGBColor(240, 170, 30),
        ("incomplete", _) => RGBColor(150, 150, 150),
        _ => RGBColor(210, 40, 40),
    })
}

const PANELS: [(&str, Shade, &str); 3] = [
    (
        "steady error (log10 mm)",
        steady,
        "-3 (1 µm, purple) … 1 (10 mm, yellow)",
    ),
    (
        "tracking error max (mm)",
        tracking,
        "0 (purple) … 2 mm (yellow)",
    ),
    (
        "reachability",
        reach,
        "green reached, amber closest point, red failed",
    ),
];

/// Draws the maps of `rows` into `dir`; returns the files written. `label` names the `--set`
/// value of these rows (empty without one), `suffix` goes into the file names.
pub fn draw(
    dir: &Path,
    rows: &[Row],
    marks: &Marks,
    label: &str,
    suffix: &str,
) -> Result<Vec<PathBuf>> {
    register_font()?;
    let mut files = Vec::new();
    for slice in SLICES {
        let held = slice.held;
        let values = distinct(rows.iter().map(|r| coord(r, held)).collect());
        // The slice through the paper's target height (x-y) or the start's y (x-z).
        let want = if held == 2 {
            marks.paper_target_m[2]
        } else {
            marks.start_m[1]
        };
        let Some(at) = values
            .iter()
            .copied()
            .min_by(|a, b| (a - want).abs().total_cmp(&(b - want).abs()))
        else {
            continue;
        };
        let in_slice: Vec<&Row> = rows
            .iter()
            .filter(|r| (coord(r, held) - at).abs() < 1e-9)
            .collect();
        let (a, b) = slice.axes;
        let (us, vs) = (
            distinct(in_slice.iter().map(|r| coord(r, a)).collect()),
            distinct(in_slice.iter().map(|r| coord(r, b)).collect()),
        );
        let (du, dv) = (cell(&us), cell(&vs));
        let span = |vals: &[f64], d: f64, mark: [f64; 2]| {
            let lo = vals
                .first()
                .copied()
                .unwrap_or(0.0)
                .min(mark[0])
                .min(mark[1])
                - d;
            let hi = vals
                .last()
                .copied()
                .unwrap_or(0.0)
                .max(mark[0])
                .max(mark[1])
                + d;
            lo..hi
        };
        let (xr, yr) = (
            span(&us, du, [marks.start_m[a], marks.paper_target_m[a]]),
            span(&vs, dv, [marks.start_m[b], marks.paper_target_m[b]]),
        );
        let path = dir.join(format!("map-{}{suffix}.png", slice.name));
        files.push(path.clone());
        let root = BitMapBackend::new(&path, (1800, 640)).into_drawing_area();
        let err = |e: &dyn std::fmt::Display| anyhow!("map {}: {e}", path.display());
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let title = format!(
            "{} slice at {} = {at} m ({} targets){}",
            slice.name,
            AXIS[held],
            in_slice.len(),
            if label.is_empty() {
                String::new()
            } else {
                format!(", {label}")
            }
        );
        let root = root
            .titled(&title, ("sans-serif", 26))
            .map_err(|e| err(&e))?;
        for (area, (name, shade, legend)) in root.split_evenly((1, 3)).iter().zip(PANELS) {
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{name}: {legend}"), ("sans-serif", 16))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(55)
                .build_cartesian_2d(xr.clone(), yr.clone())
                .map_err(|e| err(&e))?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(format!("{} (m)", AXIS[a]))
                .y_desc(format!("{} (m)", AXIS[b]))
                .draw()
                .map_err(|e| err(&e))?;
            chart
                .draw_series(in_slice.iter().map(|r| {
                    let (u, v) = (coord(r, a), coord(r, b));
                    let colour = shade(r).unwrap_or(RGBColor(200, 200, 200));
                    Rectangle::new(
                        [
                            (u - du * 0.48, v - dv * 0.48),
                            (u + du * 0.48, v + dv * 0.48),
                        ],
                        colour.filled(),
                    )
                }))
                .map_err(|e| err(&e))?;
            let start = (marks.start_m[a], marks.start_m[b]);
            let paper = (marks.paper_target_m[a], marks.paper_target_m[b]);
            chart
                .draw_series([Circle::new(start, 7, BLACK.filled())])
                .map_err(|e| err(&e))?
                .label("EE start")
                .legend(|(x, y)| Circle::new((x, y), 5, BLACK.filled()));
            chart
                .draw_series([Cross::new(paper, 9, RED.stroke_width(3))])
                .map_err(|e| err(&e))?
                .label("paper's target")
                .legend(|(x, y)| Cross::new((x, y), 5, RED.stroke_width(2)));
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerLeft)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .draw()
                .map_err(|e| err(&e))?;
        }
        root.present().map_err(|e| err(&e))?;
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_is_the_smallest_spacing() {
        assert_eq!(cell(&[0.0, 0.25, 0.75]), 0.25);
        assert_eq!(cell(&[1.0]), 0.1);
        assert_eq!(distinct(vec![0.3, 0.1, 0.3, 0.2]), [0.1, 0.2, 0.3]);
    }
}
